//! Online adaptation of the noise levels ([`FilterConfig::adapt_noise`](super::FilterConfig)).
//!
//! Two log-scale factors multiply the configured noise: `R = σ²·e^c·I` and `q = q_cfg·e^(a+c)`
//! (every dof's white-jerk intensity, rotation and translation alike). Scaling `R` and `Q`
//! together by `e^c` leaves the gain unchanged and scales `P` and every innovation covariance
//! `S` by `e^c` (exactly in a linear steady state), so the two factors have separate jobs:
//!
//! - `a` sets the gain (the ratio `q/σ²`, all the mean depends on) by the whiteness of the
//!   innovations (Mehra): the innovations of the optimal gain are uncorrelated in time. A gain
//!   too low lets the filter lag, and its innovations stay positively correlated over the
//!   motion's time scale; a gain too high makes it follow the noise, and consecutive
//!   innovations anticorrelate over the filter's own (short) time scale. The statistic is the
//!   innovations' correlation with their own recent past under exponential weights,
//!   `g_k = Σᵢ ỹᵢₖ·eᵢ,ₖ₋₁ / Σᵢ |ỹᵢₖ|²` with `eᵢₖ = λ·eᵢ,ₖ₋₁ + ỹᵢₖ`, `λ = e^(−Δt/T_W)`, that is
//!   `Σ_l λ^(l−1)·ρ_l` (the lag-`l` autocorrelations over a window of `T_W` seconds); with
//!   `ỹ = y/√(tr S/3)` the innovations normalised by their predicted spread. It is the
//!   prediction-error gradient `∂E|ν|²/∂a ∝ −Σ_l w_l·C_l` of a steady-state filter (the
//!   weights `w_l` being the closed loop's impulse response, which decays within tens of
//!   milliseconds at marker rates), with the loop's response replaced by one exponential. A
//!   lag-1 test alone (`T_W → 0`) stops at a gain 4–5 times too low on smooth motion, whose lag
//!   shows at longer lags than the noise's anticorrelation. Then
//!   `a ← a + Δt·min(1, N_k/30)·g_k/τ_G` (`N_k` markers in the sum), an integral controller
//!   towards `g = 0`, that stops raising `a` where `e^(a+c)` reaches [`JERK_CAP`].
//! - `c` keeps the innovations consistent, so that the χ² gate and `P` mean what they say: with
//!   `m_k` the mean NIS per coordinate of the used markers, `c ← c + Δt·ln(m_k)/τ_C`, which in
//!   the linear steady state converges as `e^(−t/τ_C)` to `E[NIS] = 3`. The `c` in use moves
//!   in steps of at least [`SCALE_STEP`], and `P` is scaled with it, so that `R`, `Q` and `P`
//!   move together and the gain does not jump.
//!
//! - `cᵢ ≥ 0` per marker (eq. A3) lets one marker be noisier than the rest: a marker placed a
//!   few centimetres off on the subject, or one on skin that slides (soft-tissue artefact), has a
//!   residual no pose removes. With `nᵢ = min(‖rᵢ‖²/σᵢ², gate_chi2)`, `rᵢ = yᵢ − Hᵢν` the
//!   post-fit residual of a used marker whose NIS passed the gate (a lagging limb is explained by
//!   the fit, so its `rᵢ` is small, and one far behind does not pass the gate), `cᵢ ← clamp(cᵢ + Δt·ln(nᵢ/3)/τ_M, 0, ln` [`MARKER_VAR_CAP`]`)` and
//!   `Rᵢ = σ²·e^(c + cᵢ)/wᵢ·I`. So such a marker is weighed as much as it deserves instead of
//!   flickering between used and rejected (the gate's verdicts set the pose by turns).
//!   `E‖rᵢ‖² < 3σᵢ²` (the fit takes up part of the noise), so a consistent marker stays at
//!   `cᵢ = 0`; rejected markers never feed it, and the cap keeps `σᵢ ≤ 3σ`.
//!
//! Only markers the update used and the gate passed feed the statistics (occluded, rejected and
//! gate-released markers do not, nor does a frame whose gate was suspended); a marker's past
//! sum restarts after it was left out. The statistics of a frame are staged by the gate and
//! committed only when the update succeeds, so an error leaves the adaptation unchanged.
//! Cost: O(markers) per frame, no allocation.

use nalgebra::{Matrix3, Vector3};

/// Window of the lagged correlations (s).
const T_W: f64 = 0.1;
/// Integrator time constant of the gain factor (s per unit of `g`).
const TAU_G: f64 = 0.05;
/// Markers per frame of a full-body set (30): with fewer, `g_k` is noisier (its variance goes as
/// 1/markers) and the gain step is scaled by `markers/FULL_SET`, each marker counting as one
/// sample of the correlation, so that the factor does not wander on a small marker set.
const FULL_SET: f64 = 30.0;
/// Time constant of the consistency factor (s).
const TAU_C: f64 = 1.0;
/// Range of `a` (jerk factor `e^a` at a fixed σ): ×1/100 (noise up to 10× the configured σ,
/// or motion much smoother than the configured jerk) to ×10 (motion faster than the configured
/// jerk); the default jerk is chosen for fast motion, so more room below than above.
const GAIN_RANGE: (f64, f64) = (-4.605170185988091, std::f64::consts::LN_10);
/// Largest jerk factor `e^(a+c)` the gain integrator drives to (×5 of the configured jerk,
/// whatever `c`): a plausibility bound on the motion. A diverging branch inflates both factors
/// (its NIS raises `c`, its lagging innovations `a`), and a jerk ×100 above the configured one
/// lets one bad frame throw the whole body off at low frame rates (CMU 10_02 at 40 Hz: ×170,
/// then a 1 m divergence; docs/tuning.md).
const JERK_CAP: f64 = 5.0;
/// Range of `c` (σ² factor): σ from 1/10 to 10 times the configured one.
const SCALE_RANGE: (f64, f64) = (-4.605170185988091, 4.605170185988091);
/// Smallest change of `c` applied (`P` is rescaled then, O(n²), so not every frame).
const SCALE_STEP: f64 = 0.02;
/// Time constant of the per-marker factors `cᵢ` (s, eq. A3).
const TAU_M: f64 = 2.0;
/// Largest per-marker variance factor `e^cᵢ` (σᵢ at most 3 times the common σ, eq. A3).
pub const MARKER_VAR_CAP: f64 = 9.0;
/// Longest time step credited to one update (s): a gap in the data is not evidence.
const MAX_STEP: f64 = 0.1;

/// State of the adaptation; part of the filter state, reset by
/// [`Filter::initialize_from_markers`](super::Filter::initialize_from_markers).
#[derive(Clone, Debug)]
pub(crate) struct Adapt {
    enabled: bool,
    /// `a`: `ln` of the gain factor on the jerk intensities.
    log_gain: f64,
    /// `c`: `ln` of the common factor on σ² and the jerk intensities (the estimate).
    log_scale: f64,
    /// The `c` in use by `R`, `Q` and `P`; follows `log_scale` in steps of [`SCALE_STEP`].
    applied_scale: f64,
    /// Time predicted since the last committed marker update (s).
    elapsed: f64,
    /// Per marker: exponentially weighted sum of its past normalised innovations, and whether
    /// it holds any (the marker was used in the last committed update).
    past: Vec<Vector3<f64>>,
    past_ok: Vec<bool>,
    /// Normalised innovations of the staged update, and whether each feeds the statistics.
    cur: Vec<Vector3<f64>>,
    cur_ok: Vec<bool>,
    /// Per marker: `cᵢ` (eq. A3), and the staged `ln(nᵢ/3)` (NaN: the marker was not seen).
    marker_log: Vec<f64>,
    cur_marker: Vec<f64>,
    /// Staged frame statistics: `Σ ỹ·e`, `Σ |ỹ|²` and the number of markers with a past, then
    /// `Σ NIS` and the number of markers used.
    staged: Option<(f64, f64, usize, f64, usize)>,
}

impl Adapt {
    pub fn new(markers: usize, enabled: bool) -> Adapt {
        Adapt {
            enabled,
            log_gain: 0.0,
            log_scale: 0.0,
            applied_scale: 0.0,
            elapsed: 0.0,
            past: vec![Vector3::zeros(); markers],
            past_ok: vec![false; markers],
            cur: vec![Vector3::zeros(); markers],
            cur_ok: vec![false; markers],
            marker_log: vec![0.0; markers],
            cur_marker: vec![f64::NAN; markers],
            staged: None,
        }
    }

    /// Copies `other` (same model) into `self` without allocating.
    pub fn copy_from(&mut self, other: &Adapt) {
        self.enabled = other.enabled;
        self.log_gain = other.log_gain;
        self.log_scale = other.log_scale;
        self.applied_scale = other.applied_scale;
        self.elapsed = other.elapsed;
        self.past.copy_from_slice(&other.past);
        self.past_ok.copy_from_slice(&other.past_ok);
        self.cur.copy_from_slice(&other.cur);
        self.cur_ok.copy_from_slice(&other.cur_ok);
        self.marker_log.copy_from_slice(&other.marker_log);
        self.cur_marker.copy_from_slice(&other.cur_marker);
        self.staged = other.staged;
    }

    /// Back to the configured noise (re-initialisation).
    pub fn reset(&mut self) {
        self.log_gain = 0.0;
        self.log_scale = 0.0;
        self.applied_scale = 0.0;
        self.elapsed = 0.0;
        self.past_ok.fill(false);
        self.marker_log.fill(0.0);
        self.staged = None;
    }

    /// Factor on every white-jerk intensity.
    #[inline]
    pub fn jerk_factor(&self) -> f64 {
        (self.log_gain + self.applied_scale).exp()
    }

    /// Factor on the marker variance σ².
    #[inline]
    pub fn marker_var_factor(&self) -> f64 {
        self.applied_scale.exp()
    }

    /// Factor `e^cᵢ` on marker `i`'s variance (eq. A3).
    #[inline]
    pub fn marker_factor(&self, i: usize) -> f64 {
        self.marker_log[i].exp()
    }

    /// Credits a prediction of `dt` seconds.
    #[inline]
    pub fn predicted(&mut self, dt: f64) {
        if self.enabled {
            self.elapsed = (self.elapsed + dt).min(MAX_STEP);
        }
    }

    /// Gate: marker `i`'s innovation `y` with covariance `s`.
    #[inline]
    pub fn record(&mut self, i: usize, y: &Vector3<f64>, s: &Matrix3<f64>) {
        if self.enabled {
            let t = s.trace() / 3.0;
            self.cur[i] = if t > 0.0 && t.is_finite() {
                y / t.sqrt()
            } else {
                Vector3::zeros()
            };
        }
    }

    /// After the correction: marker `i`'s post-fit residual `‖rᵢ‖²/σᵢ²` (eq. A3), clipped at
    /// `gate`, staged for its factor.
    #[inline]
    pub fn stage_marker_fit(&mut self, i: usize, r2: f64, gate: f64) {
        if self.enabled && r2.is_finite() {
            self.cur_marker[i] = (r2.min(gate).max(1e-12) / 3.0).ln();
        }
    }

    /// End of the gate: `ok(i)` says whether marker `i` was used with its NIS inside the gate.
    /// Stages the frame's statistics (nothing of the state changes until [`Adapt::commit`]);
    /// the per-marker factors wait for [`Adapt::stage_marker_fit`].
    pub fn stage(&mut self, nis: &[f64], ok: impl Fn(usize) -> bool) {
        if !self.enabled {
            return;
        }
        self.cur_marker.fill(f64::NAN);
        let (mut num, mut den, mut pairs, mut nis_sum, mut count) = (0.0, 0.0, 0, 0.0, 0);
        #[allow(clippy::needless_range_loop)] // the index runs over several arrays at once
        for i in 0..self.cur.len() {
            self.cur_ok[i] = ok(i) && nis[i].is_finite();
            if !self.cur_ok[i] {
                continue;
            }
            nis_sum += nis[i];
            count += 1;
            if self.past_ok[i] {
                num += self.cur[i].dot(&self.past[i]);
                den += self.cur[i].norm_squared();
                pairs += 1;
            }
        }
        self.staged = Some((num, den, pairs, nis_sum, count));
    }

    /// The update succeeded: applies the staged statistics. Returns the factor by which `P`
    /// must be scaled when the applied noise scale moved (`R`, `Q` and `P` move together, so the
    /// gain does not jump).
    pub fn commit(&mut self) -> Option<f64> {
        let (num, den, pairs, nis_sum, count) = self.staged.take()?;
        let dt = std::mem::take(&mut self.elapsed);
        if den > 0.0 {
            let weight = (pairs as f64 / FULL_SET).min(1.0);
            // The gain integrator stops where the jerk factor e^(a+c) reaches JERK_CAP.
            let hi = GAIN_RANGE
                .1
                .min(JERK_CAP.ln() - self.applied_scale)
                .max(GAIN_RANGE.0);
            self.log_gain =
                (self.log_gain + dt * weight * (num / den) / TAU_G).clamp(GAIN_RANGE.0, hi);
        }
        if count > 0 && nis_sum > 0.0 {
            let m = nis_sum / (3.0 * count as f64);
            self.log_scale =
                (self.log_scale + dt * m.ln() / TAU_C).clamp(SCALE_RANGE.0, SCALE_RANGE.1);
        }
        let cap = MARKER_VAR_CAP.ln();
        for (c, n) in self.marker_log.iter_mut().zip(&self.cur_marker) {
            if n.is_finite() {
                *c = (*c + dt * n / TAU_M).clamp(0.0, cap);
            }
        }
        let lambda = (-dt / T_W).exp();
        for i in 0..self.cur.len() {
            if self.cur_ok[i] {
                let decayed = if self.past_ok[i] {
                    self.past[i] * lambda
                } else {
                    Vector3::zeros()
                };
                self.past[i] = decayed + self.cur[i];
            }
            self.past_ok[i] = self.cur_ok[i];
        }
        let step = self.log_scale - self.applied_scale;
        if step.abs() >= SCALE_STEP {
            self.applied_scale = self.log_scale;
            Some(step.exp())
        } else {
            None
        }
    }
}
