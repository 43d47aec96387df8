//! Gyroscope bias as state ([`FilterConfig::estimate_gyro_bias`]): `b_i ∈ R³` per IMU in its
//! sensor frame, a random walk (`ḃ = w`, `Q_b = gyro_bias_walk²·dt·I`, `F = I` on b), measured as
//! `gyro_i = h_gyro,i(θ, ω) + b_i + m` (so `H = I` on the IMU's own three bias columns, zero on the
//! other IMUs' and for markers and accelerometers). `b` is Euclidean: the reset of eq. (12) has
//! `J = I` on it. The state is `[θ; ω; α; b]`, `n = 3p + 3k`.
//!
//! [`FilterConfig::estimate_gyro_bias`]: super::FilterConfig::estimate_gyro_bias

use nalgebra::DMatrix;

use super::{Filter, FilterError};
use crate::kinematics::{forward_kinematics, forward_velocities, imu_jacobians, imu_predictions};

/// Largest per-axis standard deviation of the gyroscope over a still window (rad/s):
/// [`Filter::initialize_gyro_bias_from_still`] refuses a window that moves more.
pub const STILL_GYRO_STD: f64 = 0.05;

/// Smallest bias standard deviation after [`Filter::initialize_gyro_bias_from_still`] (rad/s): the
/// micro-motion of a person standing still, which the mean over the window cannot tell from bias.
pub const STILL_BIAS_STD_FLOOR: f64 = 1e-3;

/// Length of the window [`find_still_window`] tests (s): long enough that the mean of the gyro
/// noise (σ 0.01 rad/s at 100 Hz: 1.4e-3 rad/s over 0.5 s) is below the standing micro-motion
/// floor [`STILL_BIAS_STD_FLOOR`], short enough to fit the pause before a trial.
pub const STILL_WINDOW: f64 = 0.5;

/// Largest mean gyroscope magnitude of a still window (rad/s): above the bias of uncalibrated
/// MEMS gyros (≤ 0.05 rad/s) plus noise, below the slowest deliberate turn (≈ 6°/s); standing
/// sway stays under 0.05 rad/s.
pub const STILL_GYRO_MAGNITUDE: f64 = 0.1;

/// Largest standard deviation of the accelerometer norm over a still window (m/s²): twice a
/// MEMS accelerometer's noise (0.1 m/s²) plus standing sway (≤ 0.05 m/s²); walking moves the
/// norm by 2–5 m/s².
pub const STILL_ACCEL_NORM_STD: f64 = 0.25;

/// Largest difference between the mean accelerometer norm of a still window and `|g|` (m/s²):
/// rules out a steady acceleration (a lift, a vehicle) that the variance alone would accept.
pub const STILL_ACCEL_NORM_OFFSET: f64 = 0.5;

/// The first still period in IMU streams (`gyro`, `accel`: `frames × 3·imus` values each,
/// frame-major, NaN = dropout; `dt` the sample interval; `gravity` = `|g|`): the frames
/// `start..end` of the first window of [`STILL_WINDOW`] seconds in which every IMU with samples
/// (at least half of the window) has a mean gyro magnitude ≤ [`STILL_GYRO_MAGNITUDE`], a per-axis
/// gyro spread ≤ [`STILL_GYRO_STD`], an accelerometer-norm spread ≤ [`STILL_ACCEL_NORM_STD`] and
/// mean norm within [`STILL_ACCEL_NORM_OFFSET`] of `gravity`, extended frame by frame while the
/// window ending there stays still (the whole still period, for the best mean), less a tenth
/// of a window at an edge where motion starts or ends. `None` when the
/// streams have no such window (or sizes that do not fit `imus`). O(frames·imus).
pub fn find_still_window(
    gyro: &[f64],
    accel: &[f64],
    imus: usize,
    dt: f64,
    gravity: f64,
) -> Option<std::ops::Range<usize>> {
    let row = 3 * imus;
    if imus == 0 || gyro.len() != accel.len() || !gyro.len().is_multiple_of(row) {
        return None;
    }
    if !(dt.is_finite() && dt > 0.0) {
        return None;
    }
    let frames = gyro.len() / row;
    let w = ((STILL_WINDOW / dt).round() as usize).max(2);
    if frames < w {
        return None;
    }
    // Prefix sums per IMU over frames: count, |gyro|, gyro, gyro², |accel|, |accel|² (10 values).
    const S: usize = 10;
    let mut prefix = vec![0.0; (frames + 1) * imus * S];
    for f in 0..frames {
        for i in 0..imus {
            let (g, a) = (
                &gyro[f * row + 3 * i..][..3],
                &accel[f * row + 3 * i..][..3],
            );
            let (src, dst) = prefix.split_at_mut((f + 1) * imus * S);
            let (prev, cur) = (&src[(f * imus + i) * S..][..S], &mut dst[i * S..][..S]);
            cur.copy_from_slice(prev);
            if g.iter().chain(a).any(|v| !v.is_finite()) {
                continue;
            }
            let an = (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt();
            cur[0] += 1.0;
            cur[1] += (g[0] * g[0] + g[1] * g[1] + g[2] * g[2]).sqrt();
            for e in 0..3 {
                cur[2 + e] += g[e];
                cur[5 + e] += g[e] * g[e];
            }
            cur[8] += an;
            cur[9] += an * an;
        }
    }
    let still = |start: usize, end: usize| {
        let mut seen = 0;
        for i in 0..imus {
            let (a, b) = (
                &prefix[(start * imus + i) * S..][..S],
                &prefix[(end * imus + i) * S..][..S],
            );
            let d: [f64; S] = std::array::from_fn(|k| b[k] - a[k]);
            let n = d[0];
            if n < 0.5 * (end - start) as f64 {
                continue;
            }
            seen += 1;
            let spread = |sum: f64, sq: f64| (sq / n - (sum / n).powi(2)).max(0.0).sqrt();
            let quiet = d[1] / n <= STILL_GYRO_MAGNITUDE
                && (0..3).all(|e| spread(d[2 + e], d[5 + e]) <= STILL_GYRO_STD)
                && spread(d[8], d[9]) <= STILL_ACCEL_NORM_STD
                && (d[8] / n - gravity).abs() <= STILL_ACCEL_NORM_OFFSET;
            if !quiet {
                return false;
            }
        }
        seen > 0
    };
    let start = (0..=frames - w).find(|&s| still(s, s + w))?;
    let mut end = start + w;
    while end < frames && still(end + 1 - w, end + 1) {
        end += 1;
    }
    // A window statistic tolerates a few frames of the motion that starts (or ends) the
    // period: trim a tenth of a window at a moving edge.
    let trim = w / 10;
    let start = if start > 0 { start + trim } else { start };
    let end = if end < frames { end - trim } else { end };
    Some(start..end)
}

/// The six IMU rows (gyro, accelerometer) of the bias column `axis` (0–2) of the IMU's own bias:
/// `∂gyro/∂b = I`, `∂accel/∂b = 0`.
pub(super) fn gyro_bias_rows(axis: usize, h: &mut [f64]) {
    h[..6].fill(0.0);
    h[axis] = 1.0;
}

impl Filter {
    /// Gyroscope bias estimates `b` (rad/s, sensor frame), 3 per IMU in model IMU order; empty
    /// when [`FilterConfig::estimate_gyro_bias`](super::FilterConfig::estimate_gyro_bias) is off.
    pub fn gyro_bias(&self) -> &[f64] {
        self.gyro_bias.as_slice()
    }

    /// Replaces the bias mean (3 per IMU, as [`Filter::gyro_bias`]) and, with `std`, its
    /// covariance: `P_bb = std²·I`, no correlation with the rest of the state. Transactional; the
    /// values must be finite and within `max_abs_rate`, `std` finite and > 0.
    pub fn set_gyro_bias(&mut self, b: &[f64], std: Option<f64>) -> Result<(), FilterError> {
        let nb = self.gyro_bias.len();
        if b.len() != nb {
            return Err(FilterError::SizeMismatch {
                what: "gyroscope bias",
                expected: nb,
                got: b.len(),
            });
        }
        if !b.iter().all(|v| v.is_finite()) {
            return Err(FilterError::NonFinite {
                what: "gyroscope bias",
            });
        }
        let rate = self.config.max_abs_rate;
        if b.iter().any(|v| v.abs() > rate) {
            return Err(FilterError::OutOfRange {
                what: "gyroscope bias",
                bound: rate,
            });
        }
        if let Some(s) = std {
            if !(s.is_finite() && s > 0.0) {
                return Err(FilterError::InvalidConfig(format!(
                    "gyroscope bias std must be finite and > 0, got {s}"
                )));
            }
        }
        self.transaction(|f| {
            f.gyro_bias.as_mut_slice().copy_from_slice(b);
            if let Some(s) = std {
                f.settle_covariance();
                for k in 0..nb {
                    f.isolate_bias(k, s * s);
                }
            }
            Ok(())
        })
    }

    /// Sets each IMU's bias to its mean gyroscope reading over a window in which the subject
    /// stands still (`gyro`: `frames × 3·imus` values, frame-major, NaN = dropout), with
    /// covariance `max(var/N, STILL_BIAS_STD_FLOOR²)` per axis and no correlation with the rest
    /// of the state. Refuses (changing nothing) a window whose per-axis spread exceeds
    /// [`STILL_GYRO_STD`] (the subject moved: [`FilterError::OutOfRange`]), a length that is not
    /// a multiple of `3·imus`, and infinite values. An IMU without samples keeps its estimate.
    /// Returns the number of IMUs set. Without bias state it is an error.
    pub fn initialize_gyro_bias_from_still(&mut self, gyro: &[f64]) -> Result<usize, FilterError> {
        let k = self.model.imus.len();
        if self.gyro_bias.is_empty() {
            return Err(FilterError::InvalidConfig(
                "the filter has no gyroscope bias state (estimate_gyro_bias off or no IMUs)".into(),
            ));
        }
        let row = 3 * k;
        if gyro.is_empty() || !gyro.len().is_multiple_of(row) {
            return Err(FilterError::SizeMismatch {
                what: "still gyroscope samples (frames × 3·imus)",
                expected: row * (gyro.len() / row).max(1),
                got: gyro.len(),
            });
        }
        if gyro.iter().any(|v| v.is_infinite()) {
            return Err(FilterError::NonFinite {
                what: "still gyroscope samples",
            });
        }
        // Per IMU axis: count, mean and spread of the non-dropout samples (two passes).
        let mut stats = vec![(0usize, 0.0f64, 0.0f64); row];
        for (i, s) in seen_samples(gyro, k) {
            for e in 0..3 {
                stats[3 * i + e].0 += 1;
                stats[3 * i + e].1 += s[e];
            }
        }
        for st in &mut stats {
            if st.0 > 0 {
                st.1 /= st.0 as f64;
            }
        }
        for (i, s) in seen_samples(gyro, k) {
            for e in 0..3 {
                stats[3 * i + e].2 += (s[e] - stats[3 * i + e].1).powi(2);
            }
        }
        let spread = |st: &(usize, f64, f64)| (st.2 / st.0.max(1) as f64).sqrt();
        if stats
            .iter()
            .any(|st| st.0 > 0 && spread(st) > STILL_GYRO_STD)
        {
            return Err(FilterError::OutOfRange {
                what: "still gyroscope samples (per-axis spread: the subject moved)",
                bound: STILL_GYRO_STD,
            });
        }
        let rate = self.config.max_abs_rate;
        if stats.iter().any(|st| st.1.abs() > rate) {
            return Err(FilterError::OutOfRange {
                what: "gyroscope bias",
                bound: rate,
            });
        }
        self.transaction(|f| {
            f.settle_covariance();
            let mut set = 0;
            for i in 0..k {
                if stats[3 * i].0 == 0 {
                    continue;
                }
                set += 1;
                for e in 0..3 {
                    let st = &stats[3 * i + e];
                    let var = (st.2 / st.0 as f64) / st.0 as f64;
                    f.gyro_bias[3 * i + e] = st.1;
                    f.isolate_bias(3 * i + e, var.max(STILL_BIAS_STD_FLOOR.powi(2)));
                }
            }
            Ok(set)
        })
    }

    /// Initialises the gyroscope bias from the first still period of IMU streams, when there is
    /// one ([`find_still_window`] with the filter's `|gravity|`; `dt` the sample interval):
    /// [`Filter::initialize_gyro_bias_from_still`] on the frames of that period. Returns the
    /// period (frames) or `None` (nothing changed: no still period, or the filter has no bias
    /// state). Sizes that do not fit the model are a [`FilterError::SizeMismatch`], a `dt` that is
    /// not finite and positive a [`FilterError::InvalidDt`].
    pub fn initialize_gyro_bias_from_first_still(
        &mut self,
        gyro: &[f64],
        accel: &[f64],
        dt: f64,
    ) -> Result<Option<std::ops::Range<usize>>, FilterError> {
        let k = self.model.imus.len();
        if gyro.len() != accel.len() || k == 0 || !gyro.len().is_multiple_of(3 * k) {
            return Err(FilterError::SizeMismatch {
                what: "IMU streams (gyro and accel, frames × 3·imus each)",
                expected: gyro.len().max(3 * k),
                got: accel.len(),
            });
        }
        if !(dt.is_finite() && dt > 0.0) {
            return Err(FilterError::InvalidDt(dt));
        }
        if self.gyro_bias.is_empty() {
            return Ok(None);
        }
        let g = self.config.gravity.norm();
        let Some(range) = find_still_window(gyro, accel, k, dt, g) else {
            return Ok(None);
        };
        let row = 3 * k;
        self.initialize_gyro_bias_from_still(&gyro[range.start * row..range.end * row])?;
        Ok(Some(range))
    }

    /// Bias coordinate `k` gets variance `var` and no correlation with anything else (`P` stays
    /// positive definite: a principal block and an independent entry).
    fn isolate_bias(&mut self, k: usize, var: f64) {
        let c = 3 * self.model.dof + k;
        self.P.column_mut(c).fill(0.0);
        self.P.row_mut(c).fill(0.0);
        self.P[(c, c)] = var;
    }

    /// IMU predictions at the mean with the bias: `6·imus` values, per IMU the gyroscope
    /// (`h_gyro + b`, rad/s) then the accelerometer (m/s²), sensor frame; the `h(μ)` the IMU
    /// update compares the samples with.
    pub fn predicted_imu(&mut self, out: &mut [f64]) -> Result<(), FilterError> {
        let k = self.model.imus.len();
        if out.len() != 6 * k {
            return Err(FilterError::SizeMismatch {
                what: "predicted IMU samples",
                expected: 6 * k,
                got: out.len(),
            });
        }
        self.imu_kinematics(false);
        for i in 0..k {
            for e in 0..3 {
                let b = self.gyro_bias.get(3 * i + e).copied().unwrap_or(0.0);
                out[6 * i + e] = self.data.gyro[i][e] + b;
                out[6 * i + 3 + e] = self.data.accel[i][e];
            }
        }
        Ok(())
    }

    /// The IMU measurement Jacobian `H = ∂h(μ ⊕ ε)/∂ε` (eq. 11) the IMU update uses:
    /// `6·imus × n` (`n` = [`Filter::state_dim`]), rows as [`Filter::predicted_imu`], columns
    /// `[θ; ω; α; b]`.
    pub fn imu_jacobian(&mut self, out: &mut DMatrix<f64>) -> Result<(), FilterError> {
        let (k, n, p) = (self.model.imus.len(), self.state_dim(), self.model.dof);
        if out.nrows() != 6 * k || out.ncols() != n {
            return Err(FilterError::SizeMismatch {
                what: "IMU Jacobian",
                expected: 6 * k * n,
                got: out.len(),
            });
        }
        self.imu_kinematics(true);
        out.fill(0.0);
        out.columns_mut(0, 3 * p).copy_from(&self.data.imu_jac);
        let mut col = [0.0; 6];
        for c in 3 * p..n {
            let i = (c - 3 * p) / 3;
            gyro_bias_rows((c - 3 * p) % 3, &mut col);
            for (e, v) in col.iter().enumerate() {
                out[(6 * i + e, c)] = *v;
            }
        }
        Ok(())
    }

    /// Forward kinematics, velocities and IMU predictions (and Jacobians) at the mean.
    fn imu_kinematics(&mut self, jacobians: bool) {
        let g = self.config.gravity;
        forward_kinematics(&self.model, &mut self.data, &self.q);
        forward_velocities(
            &self.model,
            &mut self.data,
            &self.q,
            self.omega.as_slice(),
            self.alpha.as_slice(),
        );
        imu_predictions(&self.model, &mut self.data, &g);
        if jacobians {
            imu_jacobians(&self.model, &mut self.data, &g);
        }
    }

    /// `P ← D·P·D` with `D = diag(√f·I, I)` over `([θ; ω; α], b)`: the noise adaptation's rescale
    /// of the motion covariance by `f` (`R` and `Q` of the motion move with it), which leaves the
    /// bias variance alone (its noise `gyro_std` and walk are not adapted).
    pub(super) fn scale_motion_covariance(&mut self, f: f64) {
        let n = self.P.nrows();
        let m = 3 * self.model.dof;
        let r = f.sqrt();
        for (c, col) in self.P.as_mut_slice().chunks_exact_mut(n).enumerate() {
            let (motion, bias) = col.split_at_mut(m);
            let (a, b) = if c < m { (f, r) } else { (r, 1.0) };
            motion.iter_mut().for_each(|v| *v *= a);
            if b != 1.0 {
                bias.iter_mut().for_each(|v| *v *= b);
            }
        }
    }
}

/// `(imu, sample)` for every IMU triple of every frame (`3·k` values each) without a dropout.
fn seen_samples(gyro: &[f64], k: usize) -> impl Iterator<Item = (usize, &[f64])> {
    gyro.chunks_exact(3 * k)
        .flat_map(move |frame| (0..k).map(move |i| (i, &frame[3 * i..3 * i + 3])))
        .filter(|(_, s)| !s.iter().any(|v| v.is_nan()))
}
