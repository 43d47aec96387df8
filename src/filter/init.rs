//! Initialisation from the first marker frame: Kabsch for a floating base, then
//! Levenberg–Marquardt on the group over the same marker Jacobians.

use nalgebra::{DMatrix, DVector, Matrix3, Vector3};

use super::linalg::{cholesky_in_place, solve_lower_in_place, solve_lower_transpose_in_place};
use super::{Filter, FilterError};
use crate::kinematics::{forward_kinematics, marker_jacobians, marker_positions};
use crate::lie::{Element, SE3, SO3};
use crate::model::JointKind;

/// What [`Filter::initialize_from_markers`] did.
#[derive(Clone, Debug, PartialEq)]
pub struct InitReport {
    /// Levenberg–Marquardt iterations run.
    pub iterations: usize,
    /// Visible markers used.
    pub visible: usize,
    /// RMS marker residual after the solve (m).
    pub rms: f64,
}

impl Filter {
    /// Solves for the pose that best explains one marker frame (`3·markers` values, NaN triple =
    /// occluded) and resets the state to it with zero velocity and acceleration. The position
    /// covariance is the solve's posterior `(HᵀH/σ² + I/σ₀²)⁻¹` (σ₀ = `initial_position_std`), so
    /// directions no marker sees keep the prior. On error the filter is unchanged. On the 54-dof
    /// human with 105 markers: 7–8 iterations, about 2 ms (optimised build).
    pub fn initialize_from_markers(&mut self, z: &[f64]) -> Result<InitReport, FilterError> {
        let model = self.model.clone();
        let (p, m) = (model.dof, model.markers.len());
        self.check_marker_frame(z)?;
        let visible: Vec<usize> = (0..m)
            .filter(|&i| z[3 * i..3 * i + 3].iter().all(|v| v.is_finite()))
            .collect();
        if visible.len() < 3 {
            return Err(FilterError::NotEnoughMarkers {
                visible: visible.len(),
            });
        }
        let mut q = model.zero_configuration();
        self.align_floating_base(&mut q, z, &visible);
        let sigma0_2 = self.config.initial_position_std.powi(2);
        let mut jtj = DMatrix::zeros(p, p);
        let mut jty = DVector::zeros(p);
        let mut lambda = 1e-3;
        let mut cost = self.marker_cost(&q, z, &visible);
        let mut iterations = 0;
        let mut trial = q.clone();
        for _ in 0..100 {
            iterations += 1;
            self.normal_equations(&q, z, &visible, &mut jtj, &mut jty);
            let mut a = jtj.clone();
            for i in 0..p {
                a[(i, i)] += lambda * (jtj[(i, i)] + 1e-6);
            }
            if !cholesky_in_place(&mut a, p) {
                lambda *= 10.0;
                continue;
            }
            let mut d = DMatrix::from_column_slice(p, 1, jty.as_slice());
            solve_lower_in_place(&a, &mut d, p, 1);
            solve_lower_transpose_in_place(&a, &mut d, p, 1);
            trial.copy_from_slice(&q);
            for (j, joint) in model.joints.iter().enumerate() {
                let (o, dof) = (joint.offset, joint.dof());
                if dof > 0 {
                    trial[j].rplus_mut(&d.as_slice()[o..o + dof]);
                }
            }
            let new_cost = self.marker_cost(&trial, z, &visible);
            if new_cost < cost {
                let gain = cost - new_cost;
                q.copy_from_slice(&trial);
                cost = new_cost;
                lambda = (lambda / 3.0).max(1e-9);
                if gain < 1e-14 * (1.0 + cost) || d.norm() < 1e-10 {
                    break;
                }
            } else {
                lambda *= 4.0;
                if lambda > 1e8 {
                    break;
                }
            }
        }
        // Posterior position covariance (HᵀH/σ² + I/σ₀²)⁻¹ at the solution.
        self.normal_equations(&q, z, &visible, &mut jtj, &mut jty);
        let inv_s2 = 1.0 / self.config.marker_std.powi(2);
        let mut info = jtj * inv_s2;
        for i in 0..p {
            info[(i, i)] += 1.0 / sigma0_2;
        }
        if !cholesky_in_place(&mut info, p) {
            return Err(FilterError::NotPositiveDefinite);
        }
        let mut cov = DMatrix::identity(p, p);
        solve_lower_in_place(&info, &mut cov, p, p);
        solve_lower_transpose_in_place(&info, &mut cov, p, p);
        let n = 3 * p;
        let mut P = DMatrix::zeros(n, n);
        P.view_mut((0, 0), (p, p)).copy_from(&cov);
        for i in 0..p {
            P[(p + i, p + i)] = self.config.initial_velocity_std.powi(2);
            P[(2 * p + i, 2 * p + i)] = self.config.initial_acceleration_std.powi(2);
        }
        let zeros = vec![0.0; p];
        self.set_state(&q, &zeros, &zeros, Some(&P))?;
        let rms = (cost / visible.len() as f64).sqrt();
        Ok(InitReport {
            iterations,
            visible: visible.len(),
            rms,
        })
    }

    /// Σ‖z_i − h_i(q)‖² over visible markers.
    fn marker_cost(&mut self, q: &[Element], z: &[f64], visible: &[usize]) -> f64 {
        forward_kinematics(&self.model, &mut self.data, q);
        marker_positions(&self.model, &mut self.data);
        visible
            .iter()
            .map(|&i| {
                (Vector3::from_column_slice(&z[3 * i..3 * i + 3]) - self.data.marker_world[i])
                    .norm_squared()
            })
            .sum()
    }

    /// `JᵀJ` and `Jᵀy` of the visible markers at `q`.
    fn normal_equations(
        &mut self,
        q: &[Element],
        z: &[f64],
        visible: &[usize],
        jtj: &mut DMatrix<f64>,
        jty: &mut DVector<f64>,
    ) {
        let model = self.model.clone();
        forward_kinematics(&model, &mut self.data, q);
        marker_positions(&model, &mut self.data);
        marker_jacobians(&model, &mut self.data);
        jtj.fill(0.0);
        jty.fill(0.0);
        let H = &self.data.marker_jac;
        for &i in visible {
            let y = Vector3::from_column_slice(&z[3 * i..3 * i + 3]) - self.data.marker_world[i];
            let cols = &self.ws.marker_cols[i];
            for &a in cols {
                let ha = H.fixed_view::<3, 1>(3 * i, a);
                jty[a] += ha.dot(&y);
                for &c in cols {
                    jtj[(a, c)] += ha.dot(&H.fixed_view::<3, 1>(3 * i, c));
                }
            }
        }
    }

    /// For a floating root joint, places the base by Kabsch on the markers of the base link
    /// (all visible markers if the base link has fewer than three).
    fn align_floating_base(&mut self, q: &mut [Element], z: &[f64], visible: &[usize]) {
        let model = self.model.clone();
        let Some(j) = model
            .joints
            .iter()
            .position(|jt| jt.parent == 0 && jt.kind == JointKind::Floating)
        else {
            return;
        };
        let base_link = model.joints[j].child;
        let on_base: Vec<usize> = visible
            .iter()
            .copied()
            .filter(|&i| model.markers[i].link == base_link)
            .collect();
        let set = if on_base.len() >= 3 {
            on_base
        } else {
            visible.to_vec()
        };
        forward_kinematics(&model, &mut self.data, q);
        marker_positions(&model, &mut self.data);
        let src: Vec<Vector3<f64>> = set.iter().map(|&i| self.data.marker_world[i]).collect();
        let dst: Vec<Vector3<f64>> = set
            .iter()
            .map(|&i| Vector3::from_column_slice(&z[3 * i..3 * i + 3]))
            .collect();
        let (r, t) = kabsch(&src, &dst);
        // world_T_child = origin·T must become (r, t)·origin (the zero pose has T = I).
        let origin = model.joints[j].origin;
        let target = SE3::new(SO3::from_matrix_unchecked(r), t).compose(&origin);
        q[j] = Element::SE3(origin.inverse().compose(&target));
    }
}

/// Rigid transform `(R, t)` minimising Σ‖R·src + t − dst‖² (Kabsch, with reflection guard).
fn kabsch(src: &[Vector3<f64>], dst: &[Vector3<f64>]) -> (Matrix3<f64>, Vector3<f64>) {
    let n = src.len() as f64;
    let cs = src.iter().sum::<Vector3<f64>>() / n;
    let cd = dst.iter().sum::<Vector3<f64>>() / n;
    let mut h = Matrix3::zeros();
    for (s, d) in src.iter().zip(dst) {
        h += (s - cs) * (d - cd).transpose();
    }
    let svd = h.svd(true, true);
    let (u, vt) = (svd.u.unwrap(), svd.v_t.unwrap());
    let mut d = Matrix3::identity();
    if (vt.transpose() * u.transpose()).determinant() < 0.0 {
        d[(2, 2)] = -1.0;
    }
    let r = vt.transpose() * d * u.transpose();
    (r, cd - r * cs)
}
