//! Initialisation from the first marker frame: Kabsch for a floating base, then
//! Levenberg–Marquardt on the group over the same marker Jacobians.

use nalgebra::{DMatrix, DVector, Matrix3, Vector3};

use super::linalg::{cholesky_in_place, solve_lower_in_place, solve_lower_transpose_in_place};
use super::{Filter, FilterError};
use crate::kinematics::{forward_kinematics, marker_jacobians, marker_positions};
use crate::lie::{Element, Vec3, SE3, SO2, SO3};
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
        self.check_marker_frame(z)?;
        self.transaction(|f| f.initialize_inner(z, None))
    }

    /// [`Filter::initialize_from_markers`] without the transaction; with `start`, the solve from
    /// the zero pose is compared with one from `start` (its floating base re-aligned), and the
    /// better fit is kept.
    pub(super) fn initialize_inner(
        &mut self,
        z: &[f64],
        start: Option<&[Element]>,
    ) -> Result<InitReport, FilterError> {
        let model = self.model.clone();
        let (p, m) = (model.dof, model.markers.len());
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
        let (mut cost, mut iterations) = self.levenberg_marquardt(&mut q, z, &visible, None, 100);
        // A residual above the marker noise may mean a local minimum (a limb turned the wrong way):
        // rebuild the pose joint by joint from the root, each joint from a few starting rotations
        // fitted to the markers below it, then refine everything again and keep the better pose.
        // Only joints above a marker whose residual exceeds 3σ are rebuilt (noise alone rarely
        // does that), so noisy but correct fits stay cheap. σ is the configured one or, when the
        // markers are noisier than configured, the fit's own robust scale (median squared
        // residual / 2.366, the χ²₃ median), at most 3× the configured σ: a limb turned the wrong
        // way moves a minority of the markers and leaves the median alone.
        forward_kinematics(&model, &mut self.data, &q);
        marker_positions(&model, &mut self.data);
        let residual2 = |i: usize| -> f64 {
            let h = self.data.marker_world[i];
            (0..3).map(|e| (z[3 * i + e] - h[e]).powi(2)).sum()
        };
        let mut r2: Vec<f64> = visible.iter().map(|&i| residual2(i)).collect();
        let mid = r2.len() / 2;
        let median = *r2.select_nth_unstable_by(mid, f64::total_cmp).1;
        let configured = self.config.marker_std;
        let sigma = (median / 2.366).sqrt().clamp(configured, 3.0 * configured);
        let tolerance = visible.len() as f64 * sigma.powi(2);
        let outlying: Vec<bool> = (0..m).map(|i| residual2(i) > 9.0 * sigma * sigma).collect();
        if cost > tolerance {
            let mut qh = model.zero_configuration();
            self.align_floating_base(&mut qh, z, &visible);
            for j in model.moving_joints() {
                let joint = &model.joints[j];
                if joint.kind == JointKind::Floating {
                    continue;
                }
                let below: Vec<usize> = visible
                    .iter()
                    .copied()
                    .filter(|&i| model.link_path[model.markers[i].link].contains(&j))
                    .collect();
                if below.is_empty() || !below.iter().any(|&i| outlying[i]) {
                    continue;
                }
                let mut best: Option<(f64, Element)> = None;
                for start in starting_rotations(&joint.kind) {
                    let mut qs = qh.clone();
                    qs[j] = start;
                    let (c, it) = self.levenberg_marquardt(&mut qs, z, &below, Some(j), 15);
                    iterations += it;
                    if best.as_ref().is_none_or(|(bc, _)| c < *bc) {
                        best = Some((c, qs[j]));
                    }
                }
                if let Some((_, e)) = best {
                    qh[j] = e;
                }
            }
            let (c2, it2) = self.levenberg_marquardt(&mut qh, z, &visible, None, 100);
            iterations += it2;
            if c2 < cost {
                q = qh;
                cost = c2;
            }
        }
        if let Some(start) = start {
            let mut qs = start.to_vec();
            self.align_floating_base(&mut qs, z, &visible);
            let (c3, it3) = self.levenberg_marquardt(&mut qs, z, &visible, None, 100);
            iterations += it3;
            if c3 < cost {
                q = qs;
                cost = c3;
            }
        }
        let mut jtj = DMatrix::zeros(p, p);
        let mut jty = DVector::zeros(p);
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
        self.set_state_inner(&q, &zeros, &zeros, Some(&P))?;
        self.adapt.reset();
        self.screen.reset();
        let rms = (cost / visible.len() as f64).sqrt();
        Ok(InitReport {
            iterations,
            visible: visible.len(),
            rms,
        })
    }

    /// Levenberg–Marquardt on the group over the markers `visible`, on every joint or `only` one;
    /// updates `q`, returns (final cost, iterations).
    fn levenberg_marquardt(
        &mut self,
        q: &mut [Element],
        z: &[f64],
        visible: &[usize],
        only: Option<usize>,
        max_iterations: usize,
    ) -> (f64, usize) {
        let model = self.model.clone();
        let p = model.dof;
        let free = |c: usize| {
            only.is_none_or(|j| {
                (model.joints[j].offset..model.joints[j].offset + model.joints[j].dof())
                    .contains(&c)
            })
        };
        let mut jtj = DMatrix::zeros(p, p);
        let mut jty = DVector::zeros(p);
        let mut lambda = 1e-3;
        let mut cost = self.marker_cost(q, z, visible);
        let mut iterations = 0;
        let mut trial = q.to_vec();
        for _ in 0..max_iterations {
            iterations += 1;
            self.normal_equations(q, z, visible, &mut jtj, &mut jty);
            let mut a = jtj.clone();
            for r in 0..p {
                for c in 0..p {
                    if !(free(r) && free(c)) {
                        a[(r, c)] = if r == c { 1.0 } else { 0.0 };
                    }
                }
                if !free(r) {
                    jty[r] = 0.0;
                }
                a[(r, r)] += lambda * (jtj[(r, r)] + 1e-6);
            }
            if !cholesky_in_place(&mut a, p) {
                lambda *= 10.0;
                continue;
            }
            let mut d = DMatrix::from_column_slice(p, 1, jty.as_slice());
            solve_lower_in_place(&a, &mut d, p, 1);
            solve_lower_transpose_in_place(&a, &mut d, p, 1);
            trial.copy_from_slice(q);
            for (j, joint) in model.joints.iter().enumerate() {
                let (o, dof) = (joint.offset, joint.dof());
                if dof > 0 {
                    trial[j].rplus_mut(&d.as_slice()[o..o + dof]);
                }
            }
            let new_cost = self.marker_cost(&trial, z, visible);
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
        (cost, iterations)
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
            let cols = &model.path_columns[model.markers[i].link];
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
        // world_T_child = origin·T must become (r, t)·origin·T (T = I in the zero pose).
        let origin = model.joints[j].origin;
        let current = match q[j] {
            Element::SE3(t) => t,
            _ => SE3::identity(),
        };
        let target = SE3::new(SO3::from_matrix_unchecked(r), t)
            .compose(&origin)
            .compose(&current);
        q[j] = Element::SE3(origin.inverse().compose(&target));
    }
}

/// Starting values tried for one joint when rebuilding a pose: the identity and the half turns
/// about each axis (a limb the wrong way round is the typical local minimum).
fn starting_rotations(kind: &JointKind) -> Vec<Element> {
    let pi = std::f64::consts::PI;
    match kind {
        JointKind::Spherical => std::iter::once(Vec3::zeros())
            .chain((0..3).map(|a| Vec3::ith(a, pi)))
            .map(|v| Element::SO3(SO3::exp(&v)))
            .collect(),
        JointKind::Revolute { .. } => vec![Element::SO2(SO2::exp(0.0)), Element::SO2(SO2::exp(pi))],
        JointKind::Prismatic { .. } => vec![Element::R(0.0)],
        _ => Vec::new(),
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
