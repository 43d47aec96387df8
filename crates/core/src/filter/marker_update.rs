//! Marker update (eqs. 9–12) in information form on the position block.
//!
//! With `H = [H_θ 0 0]`, `R = σ²I` and `B = P[:,θ]`: `A = H_θᵀR⁻¹H_θ = R_A·R_Aᵀ`,
//! `b = H_θᵀR⁻¹y`, `Q = I + R_Aᵀ·P_θθ·R_A = U·Uᵀ` (U upper triangular),
//! `Γ = (I + A·P_θθ)⁻¹·A = R_A·Q⁻¹·R_Aᵀ = L_γ·L_γᵀ` (Woodbury, `L_γ = R_A·U⁻ᵀ` lower triangular),
//! `ν = B·(I + A·P_θθ)⁻¹·b = B·(b − Γ·P_θθ·b)`, `P⁺ = J_r(ν)·(P − (B·L_γ)·(B·L_γ)ᵀ)·J_r(ν)ᵀ`.
//! Only `p×p` systems are factored, never a measurement-sized one, and no difference of large
//! terms is formed (`Q ≥ I`).

use nalgebra::{Matrix3, Matrix6, Vector3, Vector6};

use super::linalg::{
    add_gram_lower, add_matrix_vector, add_product_nt, cholesky_in_place,
    cholesky_semidefinite_in_place, mirror_lower, Factor,
};
use super::{Filter, FilterError, MarkerStatus, MarkerUpdate};
use crate::kinematics::{forward_kinematics, joint_twists, marker_positions, marker_selector};
use crate::lie::product::rjac;

impl Filter {
    /// Updates with one frame of marker positions, `3·markers` world coordinates in model marker
    /// order. A marker with any NaN coordinate is occluded and skipped; an infinite value is an
    /// error. Returns the number of markers used.
    ///
    /// Transactional: on any error (a bad frame, [`FilterError::NumericalFailure`], …) the
    /// filter, including the per-marker NIS and status of the last frame, is unchanged. With
    /// [`FilterConfig::auto_reinit`](super::FilterConfig::auto_reinit) the update may
    /// re-initialise from the frame instead ([`Filter::reinitialized`]).
    pub fn update_markers(&mut self, z: &[f64]) -> Result<usize, FilterError> {
        self.check_marker_frame(z)?;
        self.with_weighted_frame(z, |f, z| f.transaction(|f| f.update_markers_inner(z)))
    }

    fn update_markers_inner(&mut self, z: &[f64]) -> Result<usize, FilterError> {
        self.recovery.last = false;
        if self.recovery_wants_reinit_before(z) {
            return self.reinitialize(z);
        }
        self.settle_covariance();
        let used = match self.config.marker_update {
            MarkerUpdate::Ekf => self.update_markers_ekf(z),
            MarkerUpdate::Ukf => {
                // The UKF baseline's covariance gets the full check (`transaction.rs`).
                self.pd.raise(f64::INFINITY);
                self.update_markers_ukf(z)
            }
        }?;
        if self.recovery_after_gate() {
            return self.reinitialize(z);
        }
        self.recover_lost_limb(z);
        if let Some(f) = self.adapt.commit() {
            self.scale_motion_covariance(f);
        }
        self.screen.commit();
        if used > 0 {
            self.recovery_tracked();
        }
        Ok(used)
    }

    /// A marker frame must hold `3·markers` values, NaN allowed (occluded), infinities not.
    pub(super) fn check_marker_frame(&self, z: &[f64]) -> Result<(), FilterError> {
        let m = self.model.markers.len();
        if z.len() != 3 * m {
            return Err(FilterError::SizeMismatch {
                what: "marker positions",
                expected: 3 * m,
                got: z.len(),
            });
        }
        if z.iter().any(|v| v.is_infinite()) {
            return Err(FilterError::NonFinite {
                what: "marker positions",
            });
        }
        let bound = self.config.max_abs_coordinate;
        if z.iter().any(|v| v.abs() > bound) {
            return Err(FilterError::OutOfRange {
                what: "marker positions",
                bound,
            });
        }
        Ok(())
    }

    /// Classifies markers from the prediction and Jacobian in `self.data`: occluded, used
    /// (NIS inside the gate) or rejected; a rejected marker that is not already an outlier by the
    /// rules of [`super::outlier`] (non-finite NIS, label swap, stuck) is a suspect for the
    /// post-fit test. Fills `stats`, `screen` and `marker_ws.y`. Returns the number used so far.
    pub(super) fn gate_markers(
        &mut self,
        z: &[f64],
        innovation_cov: impl Fn(&Filter, usize) -> Matrix3<f64>,
    ) -> usize {
        let m = self.model.markers.len();
        for i in 0..m {
            let zi = &z[3 * i..3 * i + 3];
            if zi.iter().any(|v| v.is_nan()) {
                self.stats.status[i] = MarkerStatus::Occluded;
                self.stats.nis[i] = f64::NAN;
                continue;
            }
            let h = self.data.marker_world[i];
            let y = Vector3::new(zi[0] - h.x, zi[1] - h.y, zi[2] - h.z);
            self.marker_ws.y.fixed_rows_mut::<3>(3 * i).copy_from(&y);
            let s = innovation_cov(self, i);
            self.adapt.record(i, &y, &s);
            let nis = s.try_inverse().map_or(f64::INFINITY, |si| y.dot(&(si * y)));
            self.stats.nis[i] = nis;
            // A NaN NIS never passes.
            if nis.is_nan() || nis > self.config.gate_chi2 {
                self.stats.status[i] = MarkerStatus::Rejected;
            } else {
                self.stats.status[i] = MarkerStatus::Used;
            }
        }
        self.stats.gate_suspended = false;
        self.screen_hard_outliers(z);
        self.stats
            .status
            .iter()
            .filter(|s| **s == MarkerStatus::Used)
            .count()
    }

    /// Stages the noise adaptation's statistics of this frame over the markers finally used.
    pub(super) fn stage_adaptation(&mut self) {
        let (status, nis) = (&self.stats.status, &self.stats.nis);
        self.adapt.stage(nis, |i| {
            status[i] == MarkerStatus::Used && nis[i].is_finite()
        });
    }

    /// Stages the post-fit residual `‖y_i − H_i·ν‖²/σᵢ²` (current linearisation and `ν`) of each
    /// used marker whose NIS passed the gate, for its noise factor (eq. A3 in `adapt.rs`).
    fn stage_marker_fits(&mut self) {
        let gate = self.config.gate_chi2;
        for i in 0..self.model.markers.len() {
            if self.stats.status[i] == MarkerStatus::Used && self.stats.nis[i] <= gate {
                let r2 = self.post_fit_residual2(i) / self.marker_var_of(i);
                self.adapt.stage_marker_fit(i, r2, gate);
            }
        }
    }

    /// Innovation covariance of marker `i` (from [`Filter::marker_innovation_covs`]).
    fn marker_innovation_cov(&self, i: usize) -> Matrix3<f64> {
        self.marker_ws.S[i]
    }

    /// The twists of the linearisation into `marker_ws.G` from `data.twists` (Pinocchio's
    /// `data.J`, filled here by [`joint_twists`]): marker `i` on link `ℓ` has
    /// `H_i = E(p_i)·G[:, path(ℓ)]`, the same product [`marker_jacobians`] forms (and the
    /// finite-difference tests check). With `relinearised`, each joint block is right-multiplied
    /// by `J_r(δ)` (`H̃ = H·J_r(δ)` of the iterated update). Valid after forward kinematics.
    ///
    /// [`marker_jacobians`]: crate::kinematics::marker_jacobians
    pub(super) fn link_jacobians(&mut self, relinearised: bool) {
        joint_twists(&self.model, &mut self.data);
        let ws = &mut self.marker_ws;
        ws.G.copy_from(&self.data.twists);
        if !relinearised {
            return;
        }
        let twists = &self.data.twists;
        for (joint, jr) in self.model.joints.iter().zip(&ws.Jr_delta) {
            let o = joint.offset;
            match joint.dof() {
                3 => {
                    ws.G.fixed_columns_mut::<3>(o)
                        .copy_from(&(twists.fixed_columns::<3>(o) * jr.fixed_view::<3, 3>(0, 0)))
                }
                6 => {
                    ws.G.fixed_columns_mut::<6>(o)
                        .copy_from(&(twists.fixed_columns::<6>(o) * jr))
                }
                _ => {} // J_r = 1 for SO(2) and R
            }
        }
    }

    /// `S_i = H_i·P_θθ·H_iᵀ + σ²I` of every marker seen in `z`: `C_ℓ = G_ℓ·P[path, path]·G_ℓᵀ`
    /// (6×6) down the tree, `C_ℓ = C_parent + Z + Zᵀ − W` with the own joint's twists `T_o`,
    /// `Z = T_o·P[o, path]·G_ℓᵀ` and `W = T_o·P[o, o]·T_oᵀ`, then `S_i = E_i·C_ℓ·E_iᵀ` with
    /// `E_i = [I, −[p_i]×]`. Needs [`Self::link_jacobians`] and a symmetric P.
    fn marker_innovation_covs(&mut self, z: &[f64]) {
        let model = &self.model;
        let sigma2 = self.marker_var();
        let (weight, adapt) = (&self.marker_weight, &self.adapt);
        let ws = &mut self.marker_ws;
        let G = &ws.G;
        // Links are in topological order (parents first).
        for (l, link) in model.links.iter().enumerate() {
            let Some(j) = link.parent_joint else {
                ws.C[l] = Matrix6::zeros();
                continue;
            };
            let joint = &model.joints[j];
            let mut c = ws.C[joint.parent];
            let (o, d) = (joint.offset, joint.dof());
            if d > 0 {
                // y_r = G_ℓ·P[path, o + r] and t_r = T_o·P[o..o+d, o + r] (P symmetric: read
                // down column o + r).
                let mut zw = Matrix6::<f64>::zeros();
                let mut w = Matrix6::<f64>::zeros();
                for r in 0..d {
                    let column = self.P.column(o + r);
                    let mut y = Vector6::zeros();
                    for &c2 in &model.path_columns[l] {
                        y += G.column(c2) * column[c2];
                    }
                    let mut t = Vector6::zeros();
                    for c2 in o..o + d {
                        t += G.column(c2) * column[c2];
                    }
                    let g = G.column(o + r);
                    zw += g * y.transpose();
                    w += g * t.transpose();
                }
                c += zw + zw.transpose() - w;
            }
            ws.C[l] = c;
        }
        for (l, markers) in model.link_markers.iter().enumerate() {
            for &i in markers {
                if z[3 * i..3 * i + 3].iter().any(|v| v.is_nan()) {
                    continue;
                }
                // Weight 0 reads as occluded (`weights.rs`), so `weight[i] > 0` here.
                ws.S[i] = marker_covariance(&ws.C[l], &self.data.marker_world[i])
                    + Matrix3::identity() * (sigma2 * adapt.marker_factor(i) / weight[i]);
            }
        }
    }

    fn update_markers_ekf(&mut self, z: &[f64]) -> Result<usize, FilterError> {
        let model = self.model.clone();
        let p = model.dof;
        forward_kinematics(&model, &mut self.data, &self.q);
        marker_positions(&model, &mut self.data);
        self.link_jacobians(false);
        self.marker_innovation_covs(z);
        let used = self.gate_markers(z, Filter::marker_innovation_cov);
        let used = self.screen_post_fit(z, used)?;
        self.stage_adaptation();
        if used == 0 {
            return Ok(0);
        }
        let iterations = self.config.marker_iterations.max(1);
        if iterations > 1 {
            // L_θ = chol(P_θθ) for the MAP cost, shared by every iteration.
            self.marker_ws
                .L_theta
                .copy_from(&self.P.view((0, 0), (p, p)));
            if !cholesky_in_place(&mut self.marker_ws.L_theta, p) {
                return Err(FilterError::NotPositiveDefinite);
            }
        }
        // Iterated EKF (Gauss–Newton on the MAP cost with step halving): relinearise at
        // x_i = μ⁻·Exp(δ_i) with H̃ = H(x_i)·J_r(δ_i) and y = z − h(x_i) + H̃·δ_i; a step that
        // raises the cost is halved. One iteration is the plain EKF. The covariance comes from the
        // linearisation at the accepted δ.
        self.nu.fill(0.0);
        if iterations == 1 {
            self.information_correction(true)?;
            self.stage_marker_fits();
        } else {
            let mut cost = self.map_cost(z);
            for it in 0..iterations {
                if it > 0 {
                    self.relinearise_markers(z);
                }
                self.marker_ws.nu_prev.copy_from(&self.nu);
                self.information_correction(false)?;
                let mut trial = self.map_cost(z);
                let mut halvings = 0;
                while trial > cost && halvings < 6 {
                    // ν ← (ν_prev + ν)/2
                    self.nu += &self.marker_ws.nu_prev;
                    self.nu *= 0.5;
                    trial = self.map_cost(z);
                    halvings += 1;
                }
                if trial > cost {
                    self.nu.copy_from(&self.marker_ws.nu_prev);
                    break;
                }
                let gain = cost - trial;
                cost = trial;
                if gain <= 1e-12 * (1.0 + cost) {
                    break;
                }
            }
            self.relinearise_markers(z);
            self.stage_marker_fits();
            self.marker_ws.nu_prev.copy_from(&self.nu);
            self.information_correction(true)?;
            self.nu.copy_from(&self.marker_ws.nu_prev);
        }
        self.apply_correction();
        Ok(used)
    }

    /// MAP cost of the correction `δ = ν` over the used markers:
    /// `Σ‖z_i − h_i(μ⁻·Exp(δ))‖²/σ² + δ_θᵀ·P_θθ⁻¹·δ_θ` (needs `L_θ = chol(P_θθ)`).
    fn map_cost(&mut self, z: &[f64]) -> f64 {
        let model = self.model.clone();
        let p = model.dof;
        let ws = &mut self.marker_ws;
        for (j, joint) in model.joints.iter().enumerate() {
            ws.q_iter[j] = self.q[j];
            if joint.dof() > 0 {
                ws.q_iter[j]
                    .rplus_mut(&self.nu.as_slice()[joint.offset..joint.offset + joint.dof()]);
            }
        }
        forward_kinematics(&model, &mut self.data, &ws.q_iter);
        marker_positions(&model, &mut self.data);
        let inv_s2 = 1.0 / self.marker_var();
        let mut cost = 0.0;
        for i in 0..model.markers.len() {
            if self.stats.status[i] == MarkerStatus::Used {
                let h = self.data.marker_world[i];
                cost += inv_s2
                    * self.marker_info_weight(i)
                    * (0..3).map(|r| (z[3 * i + r] - h[r]).powi(2)).sum::<f64>();
            }
        }
        // ‖L_θ⁻¹·δ_θ‖².
        let ws = &mut self.marker_ws;
        ws.whitened_delta.copy_from(&self.nu.rows(0, p));
        ws.L_theta
            .solve_lower_triangular_mut(&mut ws.whitened_delta);
        cost + ws.whitened_delta.norm_squared()
    }

    /// FK, marker positions and Jacobian at `μ⁻·Exp(δ)` (`δ` = current `ν`), with the Jacobian
    /// mapped to the tangent at `μ⁻` and the residual shifted: `y = z − h + H̃·δ_θ`.
    pub(super) fn relinearise_markers(&mut self, z: &[f64]) {
        let model = self.model.clone();
        let ws = &mut self.marker_ws;
        for (j, joint) in model.joints.iter().enumerate() {
            let d = joint.dof();
            ws.q_iter[j] = self.q[j];
            if let Some(kind) = joint.kind.factor() {
                let delta = &self.nu.as_slice()[joint.offset..joint.offset + d];
                ws.q_iter[j].rplus_mut(delta);
                ws.Jr_delta[j] = rjac(kind, delta);
            }
        }
        forward_kinematics(&model, &mut self.data, &self.marker_ws.q_iter);
        marker_positions(&model, &mut self.data);
        self.link_jacobians(true);
        let ws = &mut self.marker_ws;
        for (l, markers) in model.link_markers.iter().enumerate() {
            if markers.is_empty() {
                continue;
            }
            // G̃·δ over the link's path columns, then y_i = z_i − h_i + E_i·(G̃·δ).
            let mut gd = Vector6::zeros();
            for &c in &model.path_columns[l] {
                gd += ws.G.column(c) * self.nu[c];
            }
            for &i in markers {
                if self.stats.status[i] != MarkerStatus::Used {
                    continue;
                }
                let h = self.data.marker_world[i];
                let shift = marker_selector(&h) * gd;
                for r in 0..3 {
                    ws.y[3 * i + r] = z[3 * i + r] - h[r] + shift[r];
                }
            }
        }
    }

    /// One information-form correction from the twists `marker_ws.G` and residuals `marker_ws.y`
    /// over the used markers: writes `ν`; when `commit`, also `P ← P − W·Wᵀ` (`W = P[:,θ]·L_γ`).
    pub(super) fn information_correction(&mut self, commit: bool) -> Result<(), FilterError> {
        let model = &self.model;
        let p = model.dof;
        // A = Σ H_iᵀH_i/σ², b = Σ H_iᵀy_i/σ² over used markers. Per link W_ℓ = Σ E_iᵀE_i and
        // r_ℓ = Σ E_iᵀy_i (E_i = [I, −[p_i]×]), summed over each subtree (W̄, r̄); then with the
        // twists T: A[c, c'] = T_cᵀ·W̄_ℓ·T_c'/σ² for c on the joint above ℓ and c' on ℓ's path,
        // b[c] = T_cᵀ·r̄_ℓ/σ² (columns on different branches share no marker).
        let inv_s2 = 1.0 / self.marker_var();
        let ws = &mut self.marker_ws;
        ws.W_bar.fill(Matrix6::zeros());
        ws.r_bar.fill(Vector6::zeros());
        for (l, markers) in model.link_markers.iter().enumerate() {
            for &i in markers {
                if self.stats.status[i] != MarkerStatus::Used {
                    continue;
                }
                let y = ws.y.fixed_rows::<3>(3 * i).into_owned();
                let (w, r) = (&mut ws.W_bar[l], &mut ws.r_bar[l]);
                let wi = self.marker_weight[i] / self.adapt.marker_factor(i);
                add_marker_information(w, r, &self.data.marker_world[i], &y, wi);
            }
        }
        // Children before parents (links are in topological order).
        for (l, link) in model.links.iter().enumerate().rev() {
            if let Some(j) = link.parent_joint {
                let parent = model.joints[j].parent;
                let (w, r) = (ws.W_bar[l], ws.r_bar[l]);
                ws.W_bar[parent] += w;
                ws.r_bar[parent] += r;
            }
        }
        ws.R.as_mut_slice().fill(0.0);
        ws.b.fill(0.0);
        let G = &ws.G;
        for (l, link) in model.links.iter().enumerate() {
            let Some(j) = link.parent_joint else {
                continue;
            };
            let (o, d) = (model.joints[j].offset, model.joints[j].dof());
            let w = ws.W_bar[l];
            if d == 0 || w == Matrix6::zeros() {
                continue;
            }
            for c in o..o + d {
                let t = G.column(c);
                let wt = w * t;
                ws.b[c] = inv_s2 * t.dot(&ws.r_bar[l]);
                for &c2 in &model.path_columns[l] {
                    if (o..o + d).contains(&c2) && c2 > c {
                        continue;
                    }
                    ws.R[(c.max(c2), c.min(c2))] = inv_s2 * G.column(c2).dot(&wt);
                }
            }
        }
        // A = R·Rᵀ (semidefinite: directions no marker sees have zero pivots); Q = I + Rᵀ·P_θθ·R
        // = U·Uᵀ with U upper triangular (the Cholesky factor of J·Q·J reversed, J the reversal),
        // so that Γ = R·Q⁻¹·Rᵀ = L_γ·L_γᵀ with L_γ = R·U⁻ᵀ lower triangular.
        if !cholesky_semidefinite_in_place(&mut ws.R, p) {
            return Err(FilterError::NotPositiveDefinite);
        }
        // Rᵀ into L_gamma_T (solved into L_γᵀ below); X = Rᵀ·P_θθ; Q = I + X·R on the lower
        // triangle (steps where the triangular factor is zero skipped).
        ws.L_gamma_T.tr_copy_from(&ws.R);
        ws.X.as_mut_slice().fill(0.0);
        let (rt, ptt) = (Factor::upper(&ws.L_gamma_T), Factor::of(&self.P));
        add_product_nt(&mut ws.X, p, p, 1.0, rt, ptt, p, false);
        ws.Q.as_mut_slice().fill(0.0);
        ws.Q.fill_diagonal(1.0);
        add_product_nt(&mut ws.Q, p, p, 1.0, Factor::of(&ws.X), rt, p, true);
        if commit {
            // The conditioning indicator tr Q − p ≥ λ_max(Q) − 1 (`transaction.rs`).
            let gain: f64 = (0..p).map(|i| ws.Q[(i, i)] - 1.0).sum();
            self.pd.raise(gain);
        }
        for j in 0..p {
            for i in j..p {
                ws.L_rev[(i, j)] = ws.Q[(p - 1 - j, p - 1 - i)];
            }
        }
        if !cholesky_in_place(&mut ws.L_rev, p) {
            return Err(FilterError::NotPositiveDefinite);
        }
        // U = J·L_rev·J; L_γᵀ = U⁻¹·Rᵀ, column j on rows 0..=j only (Rᵀ and L_γᵀ are upper
        // triangular).
        for j in 0..p {
            for i in 0..p {
                ws.U[(i, j)] = ws.L_rev[(p - 1 - i, p - 1 - j)];
            }
        }
        let (u, lu) = (ws.U.as_slice(), ws.U.nrows());
        let ll = ws.L_gamma_T.nrows();
        for (j, x) in ws
            .L_gamma_T
            .as_mut_slice()
            .chunks_exact_mut(ll)
            .take(p)
            .enumerate()
        {
            // Back substitution on rows 0..=j, by columns of U.
            for i in (0..=j).rev() {
                let ui = &u[i * lu..i * lu + i + 1];
                let xi = x[i] / ui[i];
                x[i] = xi;
                for (xr, ur) in x[..i].iter_mut().zip(&ui[..i]) {
                    *xr -= xi * ur;
                }
            }
        }
        // v = (I + A·P_θθ)⁻¹·b = b − L_γ·L_γᵀ·P_θθ·b, then ν = P[:,θ]·v.
        ws.Pb.fill(0.0);
        add_matrix_vector(&mut ws.Pb, p, 1.0, Factor::of(&self.P), &ws.b, p);
        ws.w.fill(0.0);
        add_matrix_vector(&mut ws.w, p, 1.0, Factor::upper(&ws.L_gamma_T), &ws.Pb, p);
        ws.v.copy_from(&ws.b);
        ws.v.gemv_tr(-1.0, &ws.L_gamma_T, &ws.w, 1.0);
        self.nu.fill(0.0);
        let n = self.P.nrows();
        add_matrix_vector(&mut self.nu, n, 1.0, Factor::of(&self.P), &ws.v, p);
        if commit {
            // W = P[:,θ]·L_γ = P[:,θ]·(L_γᵀ)ᵀ (L_γᵀ upper triangular: half the steps),
            // P⁺ = P − W·Wᵀ on the lower triangle, mirrored.
            ws.W.as_mut_slice().fill(0.0);
            let (pt, lg) = (Factor::of(&self.P), Factor::upper(&ws.L_gamma_T));
            add_product_nt(&mut ws.W, n, p, 1.0, pt, lg, p, false);
            add_gram_lower(&mut self.P, n, -1.0, &ws.W, p);
            mirror_lower(&mut self.P, n);
        }
        Ok(())
    }

    /// Applies `ν` to the mean (`μ⁺ = μ⁻·Exp(ν)`) and leaves the covariance reset to the new
    /// tangent space, `P ← J_r(ν)·P·J_r(ν)ᵀ` (eq. 12), pending with `J_r(ν)` in `J_reset`
    /// (`J_r(ν)·J` when an update ran on a P with a reset `J` still pending, see `reset`).
    pub(super) fn apply_correction(&mut self) {
        let compose = self.reset_pending;
        let model = self.model.clone();
        let p = model.dof;
        for (j, joint) in model.joints.iter().enumerate() {
            let Some(kind) = joint.kind.factor() else {
                continue;
            };
            let (o, d) = (joint.offset, joint.dof());
            let nu = &self.nu.as_slice()[o..o + d];
            let jr = rjac(kind, nu);
            self.J_reset[j] = if compose && d >= 3 {
                super::reset::block_product(&jr, &self.J_reset[j], d)
            } else {
                jr
            };
            self.q[j].rplus_mut(nu);
        }
        for i in 0..p {
            self.omega[i] += self.nu[p + i];
            self.alpha[i] += self.nu[2 * p + i];
        }
        for (b, nu) in self.gyro_bias.iter_mut().zip(&self.nu.as_slice()[3 * p..]) {
            *b += nu;
        }
        // The reset P ← J_r(ν)·P·J_r(ν)ᵀ (eq. 12) waits for the next prediction (see `reset`).
        self.reset_pending = model.joints.iter().any(|j| j.dof() >= 3);
    }
}

/// `E·C·Eᵀ` for `E = [I, −[p]×]` and a symmetric 6×6 `C = [[C₁₁, C₁₂], [C₁₂ᵀ, C₂₂]]`:
/// `C₁₁ + K + Kᵀ + [p]×·C₂₂·[p]×ᵀ` with `K = C₁₂·[p]×` (rows `C₁₂[i,:] × p`), by cross products.
fn marker_covariance(c: &nalgebra::Matrix6<f64>, p: &Vector3<f64>) -> Matrix3<f64> {
    let c11 = c.fixed_view::<3, 3>(0, 0);
    let c12 = c.fixed_view::<3, 3>(0, 3);
    let c22 = c.fixed_view::<3, 3>(3, 3);
    let mut k = Matrix3::zeros();
    let mut t = Matrix3::zeros();
    for i in 0..3 {
        k.set_row(i, &c12.row(i).transpose().cross(p).transpose());
        // T = −[p]×·C₂₂: column i is C₂₂[:, i] × p.
        t.set_column(i, &c22.column(i).cross(p));
    }
    // [p]×·C₂₂·[p]×ᵀ = T·[p]× (T = −[p]×·C₂₂, [p]×ᵀ = −[p]×): rows T[i,:] × p.
    let mut z = Matrix3::zeros();
    for i in 0..3 {
        z.set_row(i, &t.row(i).transpose().cross(p).transpose());
    }
    c11 + k + k.transpose() + z
}

/// Adds one marker's `w·EᵀE` and `w·Eᵀy` (`E = [I, −[p]×]`, `w` its weight, eq. W1) to a link's
/// information: `EᵀE = [[I, −[p]×], [[p]×, ‖p‖²I − p·pᵀ]]`, `Eᵀy = [y; p × y]`.
fn add_marker_information(
    w: &mut nalgebra::Matrix6<f64>,
    r: &mut nalgebra::Vector6<f64>,
    p: &Vector3<f64>,
    y: &Vector3<f64>,
    weight: f64,
) {
    let hat = crate::lie::so3::hat(p) * weight;
    let pp = p.norm_squared() * weight;
    for i in 0..3 {
        w[(i, i)] += weight;
        for j in 0..3 {
            w[(i, 3 + j)] -= hat[(i, j)];
            w[(3 + i, j)] += hat[(i, j)];
            w[(3 + i, 3 + j)] -= weight * p[i] * p[j];
        }
        w[(3 + i, 3 + i)] += pp;
    }
    let py = p.cross(y) * weight;
    for i in 0..3 {
        r[i] += weight * y[i];
        r[3 + i] += py[i];
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn closed_forms_equal_the_selector_products() {
        let p = Vector3::new(0.3, -1.2, 0.7);
        let g = nalgebra::Matrix6::from_fn(|i, j| ((3 * i + 5 * j) % 7) as f64 - 2.5);
        let c = g * g.transpose();
        let e = marker_selector(&p);
        assert!((marker_covariance(&c, &p) - e * c * e.transpose()).amax() < 1e-12);
        let y = Vector3::new(-0.4, 0.2, 1.1);
        let (mut w, mut r) = (
            nalgebra::Matrix6::identity(),
            nalgebra::Vector6::repeat(1.0),
        );
        add_marker_information(&mut w, &mut r, &p, &y, 2.5);
        let w_want = nalgebra::Matrix6::identity() + e.transpose() * e * 2.5;
        let r_want = nalgebra::Vector6::repeat(1.0) + e.transpose() * y * 2.5;
        assert!((w - w_want).amax() < 1e-14);
        assert!((r - r_want).amax() < 1e-14);
    }
}
