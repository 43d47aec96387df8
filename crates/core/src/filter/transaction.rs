//! Transactional calls: every state-changing call (`predict`, `update_markers`, `update_imu`,
//! `set_state`, `initialize_from_markers`) runs on the live state after a copy of it into a
//! preallocated backup; if the call fails, or leaves a state that is not finite or a covariance
//! that is not symmetric positive definite, the backup is copied back (bit-identical) and the
//! call returns an error ([`FilterError::NumericalFailure`] for a breakdown).
//!
//! Positive definiteness, in two tiers (a full Cholesky of the 186-dimensional full-body `P`
//! would double a frame's cost):
//! - every call, O(n²): every entry finite, `P_ii > 0`, and every 2×2 principal minor positive,
//!   `|P_ij| < √P_ii·√P_jj` (necessary conditions);
//! - a full Cholesky factorisation of the settled covariance (`J·P·Jᵀ` of eq. 12), O(n³), whose
//!   pivots must be at least [`PIVOT_MARGIN`]`·n·ε` of their diagonal entries, whenever the
//!   call's conditioning indicator `κ` exceeds [`RISK_FULL_CHECK`], and after `set_state`,
//!   an initialisation and a UKF update. Rounding perturbs the computed `P` by about
//!   `n·ε·κ` relative to its diagonal scale, so below the threshold it cannot reach a
//!   covariance whose correlation matrix is farther than that from singular.
//!   `κ` is the largest of: for a prediction, `max_i (Σ_k |F_ik|·√P_kk)² / P⁻_ii` (cancellation
//!   in `F·P·Fᵀ`, eq. 8); for a marker update, `tr Q − p ≥ λ_max(Q) − 1` with
//!   `Q = I + R_Aᵀ·P_θθ·R_A` of the information form (the largest prior-to-posterior variance
//!   ratio along any direction is `λ_max(Q)`, so `P − W·Wᵀ` cancels at most that much); for an
//!   IMU update, `Σ tr(R^-½·H·P·Hᵀ·R^-½)` over the IMUs (the same bound, eqs. 9–12).
//!   In tracking `κ` stays in 1–10³; a first update after a long coast, a huge `P` from
//!   `set_state` or an initialisation exceed it.
//!
//! No allocation: the backup and the factorisation scratch have the filter's shapes from the
//! start.

use nalgebra::{DMatrix, DVector};

use super::adapt::Adapt;
use super::outlier::Screen;
use super::state::MarkerStats;
use super::{Filter, FilterError};
use crate::lie::{Element, Mat6};

/// The conditioning indicator above which a call runs the full Cholesky check (module docs).
pub(crate) const RISK_FULL_CHECK: f64 = 1e6;
/// The Cholesky pivots of an accepted covariance are at least `PIVOT_MARGIN·n·ε` times their
/// diagonal entries, so that any other factorisation (rounding differently) succeeds too.
pub(crate) const PIVOT_MARGIN: f64 = 16.0;

/// Scratch and bookkeeping of the positive-definiteness check (module docs).
#[derive(Clone, Debug)]
pub(crate) struct PdCheck {
    /// The settled covariance, factored in place (`n×n`).
    L: DMatrix<f64>,
    /// Its diagonal before factoring, then `√P_ii` for the 2×2 test (length n).
    diag: DVector<f64>,
    /// Conditioning indicator `κ` of the running call (0 at its start, NaN counts as large).
    pub risk: f64,
    /// Calls that ran the full factorisation (a diagnostic, not restored on failure).
    pub full_checks: u64,
}

impl PdCheck {
    /// Scratch for an `n×n` covariance.
    pub fn new(n: usize) -> PdCheck {
        PdCheck {
            L: DMatrix::zeros(n, n),
            diag: DVector::zeros(n),
            risk: 0.0,
            full_checks: 0,
        }
    }

    /// Raises the call's indicator to `k` (a NaN `k` makes it NaN, which forces the check).
    pub fn raise(&mut self, k: f64) {
        raise_to(&mut self.risk, k);
    }
}

/// `slot ← max(slot, k)`, where a NaN (in either) wins and stays.
pub(crate) fn raise_to(slot: &mut f64, k: f64) {
    if k.is_nan() || k > *slot {
        *slot = k;
    }
}

/// Whether the symmetric `a` (its lower triangle) is positive definite with pivots of at least
/// [`PIVOT_MARGIN`]`·n·ε` of their diagonal entries; `a` is overwritten by its factor, `diag`
/// (length ≥ n) by its diagonal.
pub(crate) fn positive_definite(a: &mut DMatrix<f64>, n: usize, diag: &mut DVector<f64>) -> bool {
    for i in 0..n {
        diag[i] = a[(i, i)];
    }
    if !super::linalg::cholesky_in_place(a, n) {
        return false;
    }
    let tol = PIVOT_MARGIN * n as f64 * f64::EPSILON;
    (0..n).all(|i| a[(i, i)] * a[(i, i)] >= tol * diag[i])
}

/// A copy of everything a call may change (not the workspaces, which are rewritten before use).
#[derive(Clone, Debug)]
pub(crate) struct Backup {
    q: Vec<Element>,
    omega: DVector<f64>,
    alpha: DVector<f64>,
    gyro_bias: DVector<f64>,
    P: DMatrix<f64>,
    reset_pending: bool,
    jr_reset: Vec<Mat6>,
    stats: MarkerStats,
    imu_nis: f64,
    adapt: Adapt,
    screen: Screen,
    recovery: super::recovery::Recovery,
}

impl Backup {
    /// A placeholder (replaced by [`Backup::of`] as soon as the filter exists).
    pub fn empty() -> Backup {
        Backup {
            q: Vec::new(),
            omega: DVector::zeros(0),
            alpha: DVector::zeros(0),
            gyro_bias: DVector::zeros(0),
            P: DMatrix::zeros(0, 0),
            reset_pending: false,
            jr_reset: Vec::new(),
            stats: MarkerStats::new(0),
            imu_nis: 0.0,
            adapt: Adapt::new(0, false),
            screen: Screen::empty(),
            recovery: super::recovery::Recovery::new(&[]),
        }
    }

    /// A backup with the shapes of `f`.
    pub fn of(f: &Filter) -> Backup {
        Backup {
            q: f.q.clone(),
            omega: f.omega.clone(),
            alpha: f.alpha.clone(),
            gyro_bias: f.gyro_bias.clone(),
            P: f.P.clone(),
            reset_pending: f.reset_pending,
            jr_reset: f.J_reset.clone(),
            stats: f.stats.clone(),
            imu_nis: f.imu_nis,
            adapt: f.adapt.clone(),
            screen: f.screen.clone(),
            recovery: f.recovery.clone(),
        }
    }
}

/// Whether a configuration element is finite (translations within `bound`).
pub(super) fn element_ok(e: &Element, bound: f64) -> bool {
    match e {
        Element::SE3(t) => {
            t.rotation().iter().all(|v| v.is_finite())
                && t.translation().iter().all(|v| v.abs() <= bound)
        }
        Element::SO3(r) => r.matrix().iter().all(|v| v.is_finite()),
        Element::SO2(r) => r.cos().is_finite() && r.sin().is_finite(),
        Element::R(v) => v.abs() <= bound,
    }
}

impl Filter {
    /// Copies the state into the backup (no allocation).
    fn save(&mut self) {
        let b = &mut self.backup;
        b.q.copy_from_slice(&self.q);
        b.omega.copy_from(&self.omega);
        b.alpha.copy_from(&self.alpha);
        b.gyro_bias.copy_from(&self.gyro_bias);
        b.P.copy_from(&self.P);
        b.reset_pending = self.reset_pending;
        b.jr_reset.copy_from_slice(&self.J_reset);
        b.stats.copy_from(&self.stats);
        b.imu_nis = self.imu_nis;
        b.adapt.copy_from(&self.adapt);
        b.screen.copy_from(&self.screen);
        b.recovery.copy_from(&self.recovery);
    }

    /// Copies the backup back (the state of the last [`Filter::save`], bit for bit).
    fn restore(&mut self) {
        let b = &self.backup;
        self.q.copy_from_slice(&b.q);
        self.omega.copy_from(&b.omega);
        self.alpha.copy_from(&b.alpha);
        self.gyro_bias.copy_from(&b.gyro_bias);
        self.P.copy_from(&b.P);
        self.reset_pending = b.reset_pending;
        self.J_reset.copy_from_slice(&b.jr_reset);
        self.stats.copy_from(&b.stats);
        self.imu_nis = b.imu_nis;
        self.adapt.copy_from(&b.adapt);
        self.screen.copy_from(&b.screen);
        self.recovery.copy_from(&b.recovery);
    }

    /// The state is usable: configuration, velocities, accelerations and every entry of `P`
    /// finite, `P` positive definite (the two tiers of the module docs). (The plausibility
    /// bounds apply to inputs; a state may legitimately move fast while it converges.)
    pub(super) fn state_ok(&mut self) -> bool {
        let cheap = self.q.iter().all(|e| element_ok(e, f64::MAX))
            && self
                .omega
                .iter()
                .chain(self.alpha.iter())
                .chain(self.gyro_bias.iter())
                .all(|v| v.is_finite())
            && all_finite(self.P.as_slice())
            && self.minors_ok()
            && self.settled_diagonal_ok();
        if !cheap {
            return false;
        }
        if self.reset_pending {
            let k = self.reset_conditioning();
            self.pd.risk *= k;
        }
        if self.pd.risk <= RISK_FULL_CHECK {
            return true;
        }
        self.pd.full_checks += 1;
        let n = self.P.nrows();
        let mut l = std::mem::replace(&mut self.pd.L, DMatrix::zeros(0, 0));
        self.settled_covariance_into(l.as_mut_slice());
        let ok = positive_definite(&mut l, n, &mut self.pd.diag);
        self.pd.L = l;
        ok
    }

    /// `P_ii > 0` and `|P_ij| < √P_ii·√P_jj` for `i > j` (every 2×2 principal minor positive),
    /// on the lower triangle (`P` is kept exactly symmetric). O(n²), no allocation, no overflow.
    fn minors_ok(&mut self) -> bool {
        let n = self.P.nrows();
        let s = &mut self.pd.diag;
        for i in 0..n {
            let d = self.P[(i, i)];
            if d.is_nan() || d <= 0.0 {
                return false;
            }
            s[i] = d.sqrt();
        }
        let (ps, s) = (self.P.as_slice(), s.as_slice());
        // Four running maxima, so that the reduction vectorises (one is a serial chain).
        let mut worst = [f64::NEG_INFINITY; 4];
        for (j, column) in ps.chunks_exact(n).enumerate() {
            let sj = s[j];
            let (xs, ss) = (&column[j + 1..], &s[j + 1..]);
            let (xc, sc) = (xs.chunks_exact(4), ss.chunks_exact(4));
            for (x, si) in xc.remainder().iter().zip(sc.remainder()) {
                worst[0] = worst[0].max(x.abs() - si * sj);
            }
            for (x, si) in xc.zip(sc) {
                for l in 0..4 {
                    worst[l] = worst[l].max(x[l].abs() - si[l] * sj);
                }
            }
        }
        worst.iter().all(|&w| w < 0.0)
    }

    /// A bound on `κ(J)²` over the pending reset blocks `J` (eq. 12): the Frobenius condition
    /// number `‖J‖_F·‖J⁻¹‖_F ≥ κ₂(J)` of each 3×3 or 6×6 block (3 or 6 at `J = I`), squared,
    /// the largest over the joints; ∞ for a singular block (a rotation correction near 2π).
    /// O(Σ d³) with fixed-size inverses, well under a microsecond for the full body.
    fn reset_conditioning(&self) -> f64 {
        fn kappa<const D: usize>(j: &Mat6) -> f64 {
            let b: nalgebra::SMatrix<f64, D, D> = j.fixed_view::<D, D>(0, 0).into();
            match b.try_inverse() {
                Some(inv) => (b.norm() * inv.norm()).powi(2),
                None => f64::INFINITY,
            }
        }
        let mut worst = 1.0f64;
        for (joint, jr) in self.model.joints.iter().zip(&self.J_reset) {
            let k = match joint.dof() {
                3 => kappa::<3>(jr),
                6 => kappa::<6>(jr),
                _ => continue,
            };
            raise_to(&mut worst, k);
        }
        worst
    }

    /// While a reset `J·P·Jᵀ` is pending, the diagonal of the reset position blocks is positive
    /// too (`jᵢᵀ·P_jj·jᵢ` per row `jᵢ` of a joint's `J_r`; an update on an ill-conditioned P can
    /// leave P with a positive diagonal and these negative). O(Σ d³), no allocation.
    fn settled_diagonal_ok(&self) -> bool {
        if !self.reset_pending {
            return true;
        }
        self.model.joints.iter().enumerate().all(|(j, joint)| {
            let (o, d) = (joint.offset, joint.dof());
            if d < 3 {
                return true;
            }
            let jr = &self.J_reset[j];
            (0..d).all(|i| {
                let mut s = 0.0;
                for a in 0..d {
                    for b in 0..d {
                        s += jr[(i, a)] * self.P[(o + a, o + b)] * jr[(i, b)];
                    }
                }
                s > 0.0
            })
        })
    }

    /// How many calls ran the full Cholesky check of `P` (module docs of `transaction.rs`): a
    /// diagnostic of the conditioning indicator, counted also for calls that then failed.
    pub fn full_pd_checks(&self) -> u64 {
        self.pd.full_checks
    }

    /// Runs `call` as a transaction (see the module docs).
    pub(super) fn transaction<T>(
        &mut self,
        call: impl FnOnce(&mut Filter) -> Result<T, FilterError>,
    ) -> Result<T, FilterError> {
        self.save();
        self.pd.risk = 0.0;
        let result = call(self).and_then(|v| {
            if self.state_ok() {
                Ok(v)
            } else {
                Err(FilterError::NumericalFailure)
            }
        });
        if result.is_err() {
            self.restore();
        }
        result
    }
}

/// Whether every value is finite, without an early exit so that it vectorises: `v·0` is 0 for a
/// finite `v` and NaN for ±∞ or NaN, and NaN survives the sum.
fn all_finite(values: &[f64]) -> bool {
    let mut acc = [0.0f64; 4];
    let chunks = values.chunks_exact(4);
    let rest = chunks.remainder();
    for c in chunks {
        for k in 0..4 {
            acc[k] += c[k] * 0.0;
        }
    }
    let tail: f64 = rest.iter().map(|v| v * 0.0).sum();
    (acc[0] + acc[1] + acc[2] + acc[3] + tail) == 0.0
}
