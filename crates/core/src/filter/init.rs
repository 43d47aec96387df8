//! Initialisation from one marker frame: Kabsch for a floating base, a geometric build of the
//! limbs, Levenberg–Marquardt on the group over the same marker Jacobians, a χ² test of the fit
//! and, when it fails, a branch-by-branch rebuild with several starts per joint.
//!
//! Notation: `V` the visible markers, `zᵢ` measured, `hᵢ(q)` predicted, cost
//! `C(q) = Σ_{i∈V} wᵢ‖zᵢ − hᵢ(q)‖²` (`wᵢ` the marker weights, eq. W1), σ the noise scale of [`Filter::fit_scale`].
//!
//! - (I1) acceptance: a fit is as good as the true pose would be iff
//!   `C ≤ σ²·χ²_ν(0.999)` with `ν = 3|V| − (columns the visible markers touch)` (Wilson–Hilferty
//!   quantile) and `max_i ‖zᵢ − hᵢ‖² ≤ 25σ²`.
//! - (I2) branch rebuild: for each spherical/revolute joint `j` from the root outward whose subtree
//!   holds a marker with `‖zᵢ − hᵢ‖² > χ²₃(0.999)·σ² = 16.27σ²` and whose own segment does not fit,
//!   `min C_j(q_sub(j))` over the subtree's joints and markers (ancestors fixed) from each start of
//!   [`Filter::branch_starts`], the joints below each start re-aligned by (I3); the best subtree
//!   fit replaces the current one if lower. Then a global refinement; at most two rounds.
//! - (I3) alignment of joint `j` about its centre `c` (ancestors fixed), `aᵢ = hᵢ − c`,
//!   `bᵢ = zᵢ − c` over the nearest markers that fix it: spherical `R* = argmax tr(R·Σ aᵢbᵢᵀ)`
//!   (Wahba, by SVD), applied as `Q ← Q·(Mᵀ R* M)` with `M = world_R_moving`; revolute about the
//!   world axis `k`: `θ* = atan2(Σ bᵢ·(k×aᵢ), Σ bᵢ·(aᵢ − k(k·aᵢ)))`.
//!
//! Starts, in order, until one passes (I1): the caller's pose (recovery: the last pose that
//! tracked), the zero pose built by (I3) from the root outward, the plain zero pose; then (I2).
//! On the six 62-dof CMU ASF/AMC sequences of ../shared/data (every 20th frame, 1 mm noise, 3
//! seeds, 492 starts: `cargo run --release -p lgekf-experiments --bin init_survey`) every start is
//! within 1.40 mm RMS of the true markers, 15–18 iterations and 1.3 ms on average, 12 ms at worst
//! (optimised build); the zero-pose solve alone ended 8–18 mm off (a limb turned 145–175°) on 48.

use nalgebra::{DMatrix, DVector, Matrix3, Vector3};

use super::linalg::{cholesky_in_place, solve_lower_in_place, solve_lower_transpose_in_place};
use super::{Filter, FilterError};
use crate::kinematics::{forward_kinematics, marker_jacobians, marker_positions};
use crate::lie::{Element, Vec3, SE3, SO2, SO3};
use crate::model::{JointKind, Model};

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
    /// directions no marker sees keep the prior. On error the filter is unchanged. The pose is
    /// the first start whose fit passes a χ² test against `marker_std`, or the branch-by-branch
    /// rebuild of the best one (module docs, eqs. I1–I3). On the 62-dof CMU skeletons with their
    /// 41 markers: 15–18 iterations, about 1.3 ms, at worst 12 ms (optimised build).
    pub fn initialize_from_markers(&mut self, z: &[f64]) -> Result<InitReport, FilterError> {
        self.check_marker_frame(z)?;
        self.with_weighted_frame(z, |f, z| f.transaction(|f| f.initialize_inner(z, None)))
    }

    /// [`Filter::initialize_from_markers`] without the transaction; with `start`, the solve from
    /// `start` (its floating base re-aligned) is the first candidate, kept if it passes (I1).
    pub(super) fn initialize_inner(
        &mut self,
        z: &[f64],
        start: Option<&[Element]>,
    ) -> Result<InitReport, FilterError> {
        // The new covariance gets the full Cholesky check (`transaction.rs`).
        self.pd.raise(f64::INFINITY);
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
        let sigma0_2 = self.config.initial_position_std.powi(2);
        // Candidate starts, each refined by Levenberg–Marquardt on every joint, the floating base
        // placed by Kabsch first: the caller's pose (recovery: the last pose that tracked), the
        // zero pose with every joint aligned to its markers from the root outward (eq. I3), the
        // plain zero pose. The first fit that passes the χ² test (eq. I1) ends the search.
        let seen: Vec<bool> = (0..m).map(|i| visible.binary_search(&i).is_ok()).collect();
        let mut candidates: Vec<(Vec<Element>, bool)> = Vec::with_capacity(3);
        if let Some(start) = start {
            candidates.push((start.to_vec(), false));
        }
        candidates.push((model.zero_configuration(), true));
        candidates.push((model.zero_configuration(), false));
        let mut best: Option<(f64, Vec<Element>)> = None;
        let mut iterations = 0;
        for (mut qc, aligned) in candidates {
            self.align_floating_base(&mut qc, z, &visible);
            if aligned {
                self.align_descendants(None, &mut qc, z, &seen);
            }
            let (c, it) = self.levenberg_marquardt(&mut qc, z, &visible, None, 100);
            iterations += it;
            if best.as_ref().is_none_or(|(bc, _)| c < *bc) {
                best = Some((c, qc));
            }
            let (bc, bq) = best.as_ref().expect("set above");
            if self.fit_accepted(bq, *bc, z, &visible) {
                break;
            }
        }
        let (mut cost, mut q) = best.expect("at least one candidate");
        // A fit the χ² test rejects is a local minimum (a limb turned the wrong way) or noisier
        // markers than configured: rebuild it branch by branch from the root outward (eq. I2)
        // and refine everything again, at most twice, keeping the best pose.
        for _ in 0..2 {
            if self.fit_accepted(&q, cost, z, &visible) {
                break;
            }
            let mut qh = q.clone();
            iterations += self.rebuild_branches(&mut qh, z, &visible);
            let (c2, it2) = self.levenberg_marquardt(&mut qh, z, &visible, None, 100);
            iterations += it2;
            if c2 < cost * (1.0 - 1e-9) {
                q = qh;
                cost = c2;
            } else {
                break;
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
        // The gyroscope biases are not seen by markers: their mean stays, and so does each
        // variance (uncorrelated now; one that is not finite or beyond the configured initial
        // variance, e.g. after a wild `set_state`, restarts at the initial variance).
        let n = self.P.nrows();
        let mut P = DMatrix::zeros(n, n);
        P.view_mut((0, 0), (p, p)).copy_from(&cov);
        let b0 = self.config.initial_gyro_bias_std.powi(2);
        for i in 3 * p..n {
            let v = self.P[(i, i)];
            P[(i, i)] = if v.is_finite() && v > 0.0 && v <= b0 {
                v
            } else {
                b0
            };
        }
        for i in 0..p {
            P[(p + i, p + i)] = self.config.initial_velocity_std.powi(2);
            P[(2 * p + i, 2 * p + i)] = self.config.initial_acceleration_std.powi(2);
        }
        let zeros = vec![0.0; p];
        self.set_state_inner(&q, &zeros, &zeros, Some(&P))?;
        self.adapt.reset();
        self.screen.reset();
        // The report's RMS is the plain one (`cost` is weighted).
        forward_kinematics(&model, &mut self.data, &q);
        marker_positions(&model, &mut self.data);
        let plain: f64 = visible
            .iter()
            .map(|&i| self.residual2(z, i) / self.marker_weight[i])
            .sum();
        let rms = (plain / visible.len() as f64).sqrt();
        Ok(InitReport {
            iterations,
            visible: visible.len(),
            rms,
        })
    }

    /// Whether the fit `q` (cost `cost`) is as good as the true pose would be (eq. I1): the cost
    /// within the 99.9 % quantile of `σ²·χ²_ν`, `ν = 3·|visible| − (columns the visible markers
    /// touch)`, and no marker residual above `5σ`; `σ` is [`Filter::fit_scale`].
    fn fit_accepted(&mut self, q: &[Element], cost: f64, z: &[f64], visible: &[usize]) -> bool {
        let sigma = self.fit_scale(q, z, visible);
        let model = self.model.clone();
        let mut touched = vec![false; model.dof];
        for &i in visible {
            for &c in &model.path_columns[model.markers[i].link] {
                touched[c] = true;
            }
        }
        let nu = (3 * visible.len()).saturating_sub(touched.iter().filter(|&&t| t).count());
        let bound = chi2_quantile(nu.max(1) as f64, 3.09) * sigma * sigma;
        let worst = visible
            .iter()
            .map(|&i| self.residual2(z, i))
            .fold(0.0, f64::max);
        cost <= bound && worst <= 25.0 * sigma * sigma
    }

    /// The noise scale the fit `q` is judged by: the configured `marker_std` or, when the markers
    /// are noisier than configured, the fit's robust scale (median squared residual / 2.366, the
    /// χ²₃ median), at most 3× `marker_std`: a limb turned the wrong way moves a minority of the
    /// markers and leaves the median alone. Leaves `self.data` at `q`.
    fn fit_scale(&mut self, q: &[Element], z: &[f64], visible: &[usize]) -> f64 {
        forward_kinematics(&self.model, &mut self.data, q);
        marker_positions(&self.model, &mut self.data);
        let mut r2: Vec<f64> = visible.iter().map(|&i| self.residual2(z, i)).collect();
        let mid = r2.len() / 2;
        let median = *r2.select_nth_unstable_by(mid, f64::total_cmp).1;
        let configured = self.config.marker_std;
        (median / 2.366).sqrt().clamp(configured, 3.0 * configured)
    }

    /// `wᵢ·‖z_i − h_i‖²` (eq. W1) at the pose last passed to `marker_positions`.
    fn residual2(&self, z: &[f64], i: usize) -> f64 {
        self.marker_weight[i]
            * (Vector3::from_column_slice(&z[3 * i..3 * i + 3]) - self.data.marker_world[i])
                .norm_squared()
    }

    /// Branch-by-branch rebuild of `q` (eq. I2): for each joint from the root outward whose
    /// subtree holds a marker with a residual above `√χ²₃(0.999)·σ` (σ from
    /// [`Filter::fit_scale`]), the subtree is re-solved (Levenberg–Marquardt on the subtree's
    /// joints over the subtree's markers, ancestors fixed) from each of [`branch_starts`] and the
    /// best subtree fit is kept if it beats the current one. Returns the iterations run.
    fn rebuild_branches(&mut self, q: &mut [Element], z: &[f64], visible: &[usize]) -> usize {
        let model = self.model.clone();
        let sigma = self.fit_scale(q, z, visible);
        let threshold = 16.27 * sigma * sigma;
        let mut outlying = vec![false; model.markers.len()];
        for &i in visible {
            outlying[i] = self.residual2(z, i) > threshold;
        }
        let seen: Vec<bool> = (0..model.markers.len())
            .map(|i| visible.binary_search(&i).is_ok())
            .collect();
        let mut iterations = 0;
        for j in model.moving_joints() {
            if !matches!(
                model.joints[j].kind,
                JointKind::Spherical | JointKind::Revolute { .. }
            ) {
                continue;
            }
            let sub: Vec<usize> = model.subtree_markers[j]
                .iter()
                .copied()
                .filter(|&i| seen[i])
                .collect();
            // A joint whose own segment fits (the markers of the first marked link below it) and
            // whose outlying markers lie further down is left to the joints below.
            let segment = segment_markers(&model, j);
            let confirmed = segment.iter().any(|&i| seen[i])
                && segment.iter().all(|&i| !seen[i] || !outlying[i]);
            if confirmed || !sub.iter().any(|&i| outlying[i]) {
                continue;
            }
            let cols = branch_columns(&model, j);
            let current = self.marker_cost(q, z, &sub);
            let starts = self.branch_starts(j, q, z, &seen);
            let mut best: Option<(f64, Vec<Element>)> = None;
            for s in starts {
                let mut qs = q.to_vec();
                qs[j] = s;
                self.align_descendants(Some(j), &mut qs, z, &seen);
                let (c, it) = self.levenberg_marquardt(&mut qs, z, &sub, Some(&cols), 30);
                iterations += it;
                if c < current && best.as_ref().is_none_or(|(bc, _)| c < *bc) {
                    best = Some((c, qs));
                }
            }
            if let Some((_, qs)) = best {
                q.copy_from_slice(&qs);
                forward_kinematics(&model, &mut self.data, q);
                marker_positions(&model, &mut self.data);
                for &i in &sub {
                    outlying[i] = self.residual2(z, i) > threshold;
                }
            }
        }
        iterations
    }

    /// Eq. R2: re-fits the limb below joint `j` to the frame `z` alone and resets its part of the
    /// state: the best of the current pose and the branch starts of [`Filter::rebuild_branches`],
    /// each refined by Levenberg–Marquardt on the limb's joints over its visible markers; the
    /// limb's rates become zero and its rows of `P` the initial covariance. Returns whether the
    /// limb had a visible marker.
    pub(super) fn refit_branch(&mut self, j: usize, z: &[f64]) -> bool {
        let model = self.model.clone();
        let seen: Vec<bool> = z
            .chunks_exact(3)
            .map(|c| c.iter().all(|v| v.is_finite()))
            .collect();
        let sub: Vec<usize> = model.subtree_markers[j]
            .iter()
            .copied()
            .filter(|&i| seen[i])
            .collect();
        if sub.is_empty() {
            return false;
        }
        let cols = branch_columns(&model, j);
        let mut best = self.q.clone();
        let (mut cost, _) = self.levenberg_marquardt(&mut best, z, &sub, Some(&cols), 30);
        let q = self.q.clone();
        for s in self.branch_starts(j, &q, z, &seen) {
            let mut qs = q.clone();
            qs[j] = s;
            self.align_descendants(Some(j), &mut qs, z, &seen);
            let (c, _) = self.levenberg_marquardt(&mut qs, z, &sub, Some(&cols), 30);
            if c < cost {
                cost = c;
                best = qs;
            }
        }
        self.q = best;
        // The new covariance gets the full Cholesky check (`transaction.rs`).
        self.pd.raise(f64::INFINITY);
        self.settle_covariance();
        let p = model.dof;
        let n = self.P.nrows();
        let initial = [
            self.config.initial_position_std.powi(2),
            self.config.initial_velocity_std.powi(2),
            self.config.initial_acceleration_std.powi(2),
        ];
        for &c in &cols {
            self.omega[c] = 0.0;
            self.alpha[c] = 0.0;
            for (b, v) in initial.iter().enumerate() {
                let r = b * p + c;
                for k in 0..n {
                    self.P[(r, k)] = 0.0;
                    self.P[(k, r)] = 0.0;
                }
                self.P[(r, r)] = *v;
            }
        }
        true
    }

    /// Sets every joint below `j` (in model order, parents first) to its aligned rotation
    /// ([`Filter::aligned_rotation`]) given the pose above it: the geometric branch build that
    /// gives each start of `j` a consistent limb below it before the subtree refinement.
    fn align_descendants(&mut self, j: Option<usize>, q: &mut [Element], z: &[f64], seen: &[bool]) {
        let model = self.model.clone();
        for k in j.map_or(0, |j| j + 1)..model.joints.len() {
            let joint = &model.joints[k];
            if j.is_some_and(|j| !model.link_path[joint.child].contains(&j))
                || !model.subtree_markers[k].iter().any(|&i| seen[i])
            {
                continue;
            }
            if let Some(e) = self.aligned_rotation(k, q, z, seen) {
                q[k] = e;
            }
        }
    }

    /// The rotation of joint `j` about its centre that best aligns the predicted markers with
    /// the measured ones, the rest of `q` fixed (eq. I3: Wahba/Kabsch with the centre fixed for
    /// a spherical joint, its closed form about the axis for a revolute one); on the child
    /// link's visible markers when it has two or more, else on the visible markers of the
    /// subtree. A prismatic joint (the Euler form's base) moves the subtree's markers' centroid
    /// onto theirs along its axis. `None` for a floating joint or without a visible marker.
    fn aligned_rotation(
        &mut self,
        j: usize,
        q: &[Element],
        z: &[f64],
        seen: &[bool],
    ) -> Option<Element> {
        let model = self.model.clone();
        let joint = &model.joints[j];
        forward_kinematics(&model, &mut self.data, q);
        marker_positions(&model, &mut self.data);
        // The nearest markers that fix the rotation: the child link's, else the segment's,
        // else the subtree's (two needed for a spherical joint, one for a revolute joint).
        let need = if joint.kind == JointKind::Spherical {
            2
        } else {
            1
        };
        let count = |set: &[usize]| set.iter().filter(|&&i| seen[i]).count();
        let set = [
            &model.link_markers[joint.child][..],
            segment_markers(&model, j),
        ]
        .into_iter()
        .find(|set| count(set) >= need && !matches!(joint.kind, JointKind::Prismatic { .. }))
        .unwrap_or(&model.subtree_markers[j]);
        let centre = self.data.world_p_link[joint.child];
        let m = self.data.world_R_moving[j];
        let (mut h, mut c, mut s, mut n) = (Matrix3::zeros(), 0.0, 0.0, 0);
        let mut shift = Vec3::zeros();
        let axis = match &joint.kind {
            JointKind::Revolute { axis } | JointKind::Prismatic { axis } => m * axis,
            _ => Vec3::zeros(),
        };
        for &i in set.iter().filter(|&&i| seen[i]) {
            let a = self.data.marker_world[i] - centre;
            let b = Vector3::from_column_slice(&z[3 * i..3 * i + 3]) - centre;
            h += a * b.transpose();
            c += b.dot(&(a - axis * axis.dot(&a)));
            s += b.dot(&axis.cross(&a));
            shift += b - a;
            n += 1;
        }
        if n == 0 {
            return None;
        }
        match (&joint.kind, &q[j]) {
            (JointKind::Spherical, Element::SO3(r)) => {
                let turn = SO3::from_matrix_unchecked(m.transpose() * wahba(&h) * m);
                Some(Element::SO3(r.compose(&turn)))
            }
            (JointKind::Revolute { .. }, Element::SO2(r)) => {
                Some(Element::SO2(SO2::exp(r.angle() + s.atan2(c))))
            }
            (JointKind::Prismatic { .. }, Element::R(d)) => {
                Some(Element::R(d + axis.dot(&shift) / n as f64))
            }
            _ => None,
        }
    }

    /// Starting values of joint `j` for [`Filter::rebuild_branches`], given the pose `q`: its
    /// aligned rotation ([`Filter::aligned_rotation`]), the identity, and the current rotation
    /// turned by a half turn (about each axis of the moving frame for a spherical joint, about
    /// the axis for a revolute one), and for a revolute joint the aligned angle plus a half turn.
    fn branch_starts(&mut self, j: usize, q: &[Element], z: &[f64], seen: &[bool]) -> Vec<Element> {
        let pi = std::f64::consts::PI;
        let aligned = self.aligned_rotation(j, q, z, seen);
        let mut out = Vec::with_capacity(5);
        match &q[j] {
            Element::SO3(r) => {
                out.extend((0..3).map(|a| Element::SO3(r.compose(&SO3::exp(&Vec3::ith(a, pi))))));
                out.push(Element::SO3(SO3::identity()));
            }
            Element::SO2(r) => {
                out.push(Element::SO2(SO2::exp(r.angle() + pi)));
                out.push(Element::SO2(SO2::identity()));
                if let Some(Element::SO2(b)) = &aligned {
                    out.push(Element::SO2(SO2::exp(b.angle() + pi)));
                }
            }
            _ => {}
        }
        out.extend(aligned);
        out
    }

    /// Levenberg–Marquardt on the group over the markers `visible`, on every column or on the
    /// columns `cols` only (the others fixed); updates `q`, returns (final cost, iterations).
    fn levenberg_marquardt(
        &mut self,
        q: &mut [Element],
        z: &[f64],
        visible: &[usize],
        cols: Option<&[usize]>,
        max_iterations: usize,
    ) -> (f64, usize) {
        let model = self.model.clone();
        let p = model.dof;
        let all: Vec<usize>;
        let cols = match cols {
            Some(c) => c,
            None => {
                all = (0..p).collect();
                &all
            }
        };
        let k = cols.len();
        let mut jtj = DMatrix::zeros(p, p);
        let mut jty = DVector::zeros(p);
        let mut a = DMatrix::zeros(k, k);
        let mut d = DMatrix::zeros(k, 1);
        let mut delta = vec![0.0; p];
        let mut lambda = 1e-3;
        // A cost decrease below 10⁻⁶·σ² is a χ² change nobody can see: converged.
        let tolerance = 1e-6 * self.config.marker_std.powi(2);
        let mut cost = self.marker_cost(q, z, visible);
        let mut iterations = 0;
        let mut trial = q.to_vec();
        let mut fresh = true;
        for _ in 0..max_iterations {
            iterations += 1;
            if fresh {
                self.normal_equations(q, z, visible, &mut jtj, &mut jty);
                fresh = false;
            }
            for (r, &cr) in cols.iter().enumerate() {
                for (c, &cc) in cols.iter().enumerate() {
                    a[(r, c)] = jtj[(cr, cc)];
                }
                a[(r, r)] += lambda * (jtj[(cr, cr)] + 1e-6);
                d[r] = jty[cr];
            }
            if !cholesky_in_place(&mut a, k) {
                lambda *= 10.0;
                continue;
            }
            solve_lower_in_place(&a, &mut d, k, 1);
            solve_lower_transpose_in_place(&a, &mut d, k, 1);
            for (r, &cr) in cols.iter().enumerate() {
                delta[cr] = d[r];
            }
            trial.copy_from_slice(q);
            for (j, joint) in model.joints.iter().enumerate() {
                let (o, dof) = (joint.offset, joint.dof());
                if dof > 0 && delta[o..o + dof].iter().any(|v| *v != 0.0) {
                    trial[j].rplus_mut(&delta[o..o + dof]);
                }
            }
            let step = d.norm();
            let new_cost = self.marker_cost(&trial, z, visible);
            if new_cost < cost {
                let gain = cost - new_cost;
                q.copy_from_slice(&trial);
                cost = new_cost;
                fresh = true;
                lambda = (lambda / 3.0).max(1e-9);
                if gain < tolerance || step < 1e-10 {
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

    /// Σ wᵢ·‖z_i − h_i(q)‖² over visible markers (eq. W1).
    fn marker_cost(&mut self, q: &[Element], z: &[f64], visible: &[usize]) -> f64 {
        forward_kinematics(&self.model, &mut self.data, q);
        marker_positions(&self.model, &mut self.data);
        visible.iter().map(|&i| self.residual2(z, i)).sum()
    }

    /// `JᵀWJ` and `JᵀWy` of the visible markers at `q` (`W` the marker weights, eq. W1).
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
            let w = self.marker_weight[i];
            let y = Vector3::from_column_slice(&z[3 * i..3 * i + 3]) - self.data.marker_world[i];
            let cols = &model.path_columns[model.markers[i].link];
            for &a in cols {
                let ha = H.fixed_view::<3, 1>(3 * i, a);
                jty[a] += w * ha.dot(&y);
                for &c in cols {
                    jtj[(a, c)] += w * ha.dot(&H.fixed_view::<3, 1>(3 * i, c));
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

/// The markers of the first link with markers below joint `j`, following the chain of links
/// with one child joint (empty when the chain branches or ends first).
fn segment_markers(model: &Model, j: usize) -> &[usize] {
    let mut link = model.joints[j].child;
    loop {
        if !model.link_markers[link].is_empty() {
            return &model.link_markers[link];
        }
        let mut children = model.joints.iter().filter(|k| k.parent == link);
        match (children.next(), children.next()) {
            (Some(k), None) => link = k.child,
            _ => return &[],
        }
    }
}

/// The rotation `R` maximising `tr(R·H)`, `H = Σ aᵢ·bᵢᵀ`: the minimiser of `Σ‖R·aᵢ − bᵢ‖²`
/// (Wahba's problem, by SVD with the reflection guard).
fn wahba(h: &Matrix3<f64>) -> Matrix3<f64> {
    let svd = h.svd(true, true);
    let (Some(u), Some(vt)) = (svd.u, svd.v_t) else {
        return Matrix3::identity();
    };
    let mut d = Matrix3::identity();
    if (vt.transpose() * u.transpose()).determinant() < 0.0 {
        d[(2, 2)] = -1.0;
    }
    vt.transpose() * d * u.transpose()
}

/// Upper quantile of χ²_ν at the standard normal quantile `z` (Wilson–Hilferty).
fn chi2_quantile(nu: f64, z: f64) -> f64 {
    let a = 2.0 / (9.0 * nu);
    nu * (1.0 - a + z * a.sqrt()).powi(3)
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
    let r = wahba(&h);
    (r, cd - r * cs)
}

/// The tangent columns of joint `j` and every joint below it (the limb of eq. I2).
fn branch_columns(model: &Model, j: usize) -> Vec<usize> {
    model
        .joints
        .iter()
        .filter(|k| k.dof() > 0 && model.link_path[k.child].contains(&j))
        .flat_map(|k| k.offset..k.offset + k.dof())
        .collect()
}
