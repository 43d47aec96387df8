//! Transactional calls: every state-changing call (`predict`, `update_markers`, `update_imu`,
//! `set_state`, `initialize_from_markers`) runs on the live state after a copy of it into a
//! preallocated backup; if the call fails, or leaves a state that is not finite or a covariance
//! whose diagonal is not positive, the backup is copied back (bit-identical) and the call
//! returns an error ([`FilterError::NumericalFailure`] for a breakdown). The per-frame check is
//! O(n²) (every entry of `P` finite, its diagonal > 0), the full positive-definiteness check
//! (a Cholesky factorisation, O(n³)) runs where a covariance comes from outside (`set_state`).
//! No allocation: the backup has the filter's shapes from the start.

use nalgebra::{DMatrix, DVector};

use super::adapt::Adapt;
use super::outlier::Screen;
use super::state::MarkerStats;
use super::{Filter, FilterError};
use crate::lie::{Element, Mat6};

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
    /// finite, the diagonal of `P` positive. (The plausibility bounds apply to inputs; a state
    /// may legitimately move fast while it converges.)
    pub(super) fn state_ok(&self) -> bool {
        self.q.iter().all(|e| element_ok(e, f64::MAX))
            && self
                .omega
                .iter()
                .chain(self.alpha.iter())
                .chain(self.gyro_bias.iter())
                .all(|v| v.is_finite())
            && all_finite(self.P.as_slice())
            && (0..self.P.nrows()).all(|i| self.P[(i, i)] > 0.0)
            && self.settled_diagonal_ok()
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

    /// Runs `call` as a transaction (see the module docs).
    pub(super) fn transaction<T>(
        &mut self,
        call: impl FnOnce(&mut Filter) -> Result<T, FilterError>,
    ) -> Result<T, FilterError> {
        self.save();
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
