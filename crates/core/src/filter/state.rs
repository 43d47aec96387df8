//! State access: joint rotations, velocities, accelerations, covariance, sensor predictions and
//! per-frame innovation statistics.

use nalgebra::{DMatrix, DVector};

use super::{Filter, FilterError};
use crate::kinematics::{forward_kinematics, marker_positions};
use crate::lie::{Element, Mat3, SO3};
use crate::model::JointKind;

/// What the last marker update did with one marker.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MarkerStatus {
    /// Used in the update.
    Used,
    /// Occluded (any NaN in its triple) or not yet measured.
    Occluded,
    /// Rejected as an outlier (above the χ² gate and identified as wrong by the outlier screen:
    /// a label swap, a stuck marker, or a residual no pose near the prediction explains).
    Rejected,
}

/// Per-frame statistics of the marker update.
#[derive(Clone, Debug)]
pub(crate) struct MarkerStats {
    /// Normalised innovation squared per marker (NaN when occluded).
    pub nis: Vec<f64>,
    /// Status per marker.
    pub status: Vec<MarkerStatus>,
    /// Whether the outlier screen used markers above the gate this frame (see `gate_suspended`).
    pub gate_suspended: bool,
}

impl MarkerStats {
    pub fn new(m: usize) -> MarkerStats {
        MarkerStats {
            nis: vec![f64::NAN; m],
            status: vec![MarkerStatus::Occluded; m],
            gate_suspended: false,
        }
    }

    /// Copies `other` (same model) into `self` without allocating.
    pub fn copy_from(&mut self, other: &MarkerStats) {
        self.nis.copy_from_slice(&other.nis);
        self.status.copy_from_slice(&other.status);
        self.gate_suspended = other.gate_suspended;
    }
}

impl Filter {
    /// Position part θ: one element per joint of the model (fixed joints hold `R(0)`).
    pub fn configuration(&self) -> &[Element] {
        &self.q
    }

    /// Body-frame joint velocities ω (length `dof`).
    pub fn velocities(&self) -> &DVector<f64> {
        &self.omega
    }

    /// Body-frame joint accelerations α (length `dof`).
    pub fn accelerations(&self) -> &DVector<f64> {
        &self.alpha
    }

    /// Tangent covariance `P` at the mean (`n×n`, order `[θ; ω; α; b]`, see [`Filter::state_dim`]). Takes `&mut self` because
    /// an update leaves the reset to the new tangent space (eq. 12) for the next prediction to
    /// fold in; reading the covariance applies it. [`Filter::covariance_into`] reads without it.
    pub fn covariance(&mut self) -> &DMatrix<f64> {
        self.settle_covariance();
        &self.P
    }

    /// Writes the covariance of [`Filter::covariance`] into `out` (`n²` values; `P` is symmetric,
    /// so row- and column-major alike) without changing the filter.
    pub fn covariance_into(&self, out: &mut [f64]) -> Result<(), FilterError> {
        let n = self.state_dim();
        if out.len() != n * n {
            return Err(FilterError::SizeMismatch {
                what: "covariance",
                expected: n * n,
                got: out.len(),
            });
        }
        self.settled_covariance_into(out);
        Ok(())
    }

    /// Replaces the state `(θ, ω, α)` and, when given, the whole covariance (`n×n`,
    /// [`Filter::state_dim`]; the gyroscope bias mean is set by [`Filter::set_gyro_bias`] and kept
    /// here). Lengths, finiteness and the plausibility bounds are checked (joint
    /// translations within `max_abs_coordinate`, `|ω|`, `|α|` within `max_abs_rate`); a given
    /// `P` must be symmetric (to 1e-9 of its largest entry) and what is stored, `(P + Pᵀ)/2`,
    /// positive definite. On error nothing changes.
    pub fn set_state(
        &mut self,
        q: &[Element],
        omega: &[f64],
        alpha: &[f64],
        P: Option<&DMatrix<f64>>,
    ) -> Result<(), FilterError> {
        self.transaction(|f| f.set_state_inner(q, omega, alpha, P))
    }

    pub(super) fn set_state_inner(
        &mut self,
        q: &[Element],
        omega: &[f64],
        alpha: &[f64],
        P: Option<&DMatrix<f64>>,
    ) -> Result<(), FilterError> {
        let (p, n) = (self.model.dof, self.state_dim());
        // What is stored gets the full Cholesky check (`transaction.rs`).
        self.pd.raise(f64::INFINITY);
        if q.len() != self.model.joints.len() {
            return Err(FilterError::SizeMismatch {
                what: "configuration",
                expected: self.model.joints.len(),
                got: q.len(),
            });
        }
        for (e, joint) in q.iter().zip(&self.model.joints) {
            let ok_kind = match joint.kind.factor() {
                Some(k) => e.kind() == k,
                None => true,
            };
            if !ok_kind {
                return Err(FilterError::InvalidConfig(format!(
                    "configuration element of joint '{}' has the wrong kind",
                    joint.name
                )));
            }
            let mut buf = [0.0; 6];
            e.log(&mut buf[..e.dim()]);
            if !buf.iter().all(|v| v.is_finite()) {
                return Err(FilterError::NonFinite {
                    what: "configuration",
                });
            }
        }
        if omega.len() != p {
            return Err(FilterError::SizeMismatch {
                what: "velocities",
                expected: p,
                got: omega.len(),
            });
        }
        if alpha.len() != p {
            return Err(FilterError::SizeMismatch {
                what: "accelerations",
                expected: p,
                got: alpha.len(),
            });
        }
        if !omega.iter().chain(alpha).all(|v| v.is_finite()) {
            return Err(FilterError::NonFinite {
                what: "velocities/accelerations",
            });
        }
        let bound = self.config.max_abs_coordinate;
        if !q.iter().all(|e| super::transaction::element_ok(e, bound)) {
            return Err(FilterError::OutOfRange {
                what: "configuration",
                bound,
            });
        }
        let rate = self.config.max_abs_rate;
        if omega.iter().chain(alpha).any(|v| v.abs() > rate) {
            return Err(FilterError::OutOfRange {
                what: "velocities/accelerations",
                bound: rate,
            });
        }
        if let Some(P) = P {
            if P.nrows() != n || P.ncols() != n {
                return Err(FilterError::SizeMismatch {
                    what: "covariance",
                    expected: n * n,
                    got: P.len(),
                });
            }
            if !P.iter().all(|v| v.is_finite()) {
                return Err(FilterError::NonFinite { what: "covariance" });
            }
            let scale = P.amax();
            for j in 0..n {
                for i in j + 1..n {
                    if (P[(i, j)] - P[(j, i)]).abs() > 1e-9 * scale {
                        return Err(FilterError::NotPositiveDefinite);
                    }
                }
            }
            let mut l = P.clone();
            super::linalg::symmetrize(&mut l, n);
            let stored = l.clone();
            let mut diag = nalgebra::DVector::zeros(n);
            if !super::transaction::positive_definite(&mut l, n, &mut diag) {
                return Err(FilterError::NotPositiveDefinite);
            }
            self.P.copy_from(&stored);
            self.reset_pending = false;
        } else {
            self.settle_covariance();
        }
        self.q.copy_from_slice(q);
        self.omega.copy_from_slice(omega);
        self.alpha.copy_from_slice(alpha);
        Ok(())
    }

    /// Calls `f(lie_joint, R)` with the motion rotation (`joint_R_moving`) of every joint of the
    /// Lie form; the pieces of an expanded joint are consecutive in model order and multiplied.
    pub fn for_each_lie_rotation(&self, mut f: impl FnMut(usize, &Mat3)) {
        let mut current: Option<(usize, Mat3)> = None;
        for (joint, e) in self.model.joints.iter().zip(&self.q) {
            let r = match (&joint.kind, e) {
                (JointKind::Revolute { axis }, Element::SO2(s)) => {
                    crate::kinematics::axis_rotation(axis, s.cos(), s.sin())
                }
                (JointKind::Spherical, Element::SO3(s)) => *s.matrix(),
                (JointKind::Floating, Element::SE3(t)) => *t.rotation(),
                _ => Mat3::identity(),
            };
            current = match current {
                Some((idx, acc)) if idx == joint.lie_joint.0 => Some((idx, acc * r)),
                Some((idx, acc)) => {
                    f(idx, &acc);
                    Some((joint.lie_joint.0, r))
                }
                None => Some((joint.lie_joint.0, r)),
            };
        }
        if let Some((idx, acc)) = current {
            f(idx, &acc);
        }
    }

    /// Motion rotation (`joint_R_moving`) of every joint of the Lie form of the skeleton, indexed as
    /// `model.lie_joint_names`: an SO(3) joint of the Lie form and the three revolute joints of
    /// the Euler form report the same rotation; prismatic parts report the identity.
    pub fn joint_rotations(&self, out: &mut [Mat3]) -> Result<(), FilterError> {
        let nl = self.model.lie_joint_names.len();
        if out.len() != nl {
            return Err(FilterError::SizeMismatch {
                what: "joint rotations",
                expected: nl,
                got: out.len(),
            });
        }
        self.for_each_lie_rotation(|i, r| out[i] = *r);
        Ok(())
    }

    /// Joint rotations as unit quaternions `(w, x, y, z)`, as [`Filter::joint_rotations`].
    pub fn joint_quaternions(&self, out: &mut [[f64; 4]]) -> Result<(), FilterError> {
        let nl = self.model.lie_joint_names.len();
        if out.len() != nl {
            return Err(FilterError::SizeMismatch {
                what: "joint quaternions",
                expected: nl,
                got: out.len(),
            });
        }
        self.for_each_lie_rotation(|i, r| {
            out[i] = SO3::from_matrix_unchecked(*r).to_quaternion_wxyz()
        });
        Ok(())
    }

    /// World positions of all markers at the current mean, `3·markers` values (x, y, z per marker).
    pub fn predicted_markers(&mut self, out: &mut [f64]) -> Result<(), FilterError> {
        let m = self.model.markers.len();
        if out.len() != 3 * m {
            return Err(FilterError::SizeMismatch {
                what: "predicted markers",
                expected: 3 * m,
                got: out.len(),
            });
        }
        forward_kinematics(&self.model, &mut self.data, &self.q);
        marker_positions(&self.model, &mut self.data);
        for (i, p) in self.data.marker_world.iter().enumerate() {
            out[3 * i..3 * i + 3].copy_from_slice(p.as_slice());
        }
        Ok(())
    }

    /// Normalised innovation squared per marker from the last marker update (NaN if occluded).
    pub fn marker_nis(&self) -> &[f64] {
        &self.stats.nis
    }

    /// Status per marker from the last marker update.
    pub fn marker_status(&self) -> &[MarkerStatus] {
        &self.stats.status
    }

    /// Whether the last marker update used markers the χ² gate alone would have rejected: the
    /// post-fit test of the outlier screen (`crates/core/src/filter/outlier.rs`) found that the
    /// filter lags them, not that they are wrong.
    pub fn gate_suspended(&self) -> bool {
        self.stats.gate_suspended
    }

    /// Normalised innovation squared of the last IMU update (all used IMU channels together).
    pub fn imu_nis(&self) -> f64 {
        self.imu_nis
    }
}
