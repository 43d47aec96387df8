//! Marker update (eqs. 9–12) in information form on the position block.
//!
//! With `H = [H_θ 0 0]`, `R = σ²I` and `B = P[:,θ]`: `A = H_θᵀR⁻¹H_θ = R_A·R_Aᵀ`,
//! `b = H_θᵀR⁻¹y`, `Q = I + R_Aᵀ·P_θθ·R_A = U·Uᵀ` (U upper triangular),
//! `Γ = (I + A·P_θθ)⁻¹·A = R_A·Q⁻¹·R_Aᵀ = L_γ·L_γᵀ` (Woodbury, `L_γ = R_A·U⁻ᵀ` lower triangular),
//! `ν = B·(I + A·P_θθ)⁻¹·b = B·(b − Γ·P_θθ·b)`, `P⁺ = J_r(ν)·(P − (B·L_γ)·(B·L_γ)ᵀ)·J_r(ν)ᵀ`.
//! Only `p×p` systems are factored, never a measurement-sized one, and no difference of large
//! terms is formed (`Q ≥ I`).

use nalgebra::{DVectorView, Matrix3, Matrix6, Vector3, Vector6};

use super::linalg::{
    add_gram_lower, cholesky_in_place, cholesky_semidefinite_in_place, mirror_lower, strided_vector,
};
use super::{Filter, FilterError, MarkerStatus, MarkerUpdate};
use crate::kinematics::{forward_kinematics, joint_motion_axes, marker_positions};
use crate::lie::product::rjac;

impl Filter {
    /// Updates with one frame of marker positions, `3·markers` world coordinates in model marker
    /// order. A marker with any NaN coordinate is occluded and skipped; an infinite value is an
    /// error. Returns the number of markers used.
    pub fn update_markers(&mut self, z: &[f64]) -> Result<usize, FilterError> {
        self.check_marker_frame(z)?;
        self.settle_covariance();
        let used = match self.config.marker_update {
            MarkerUpdate::Ekf => self.update_markers_ekf(z),
            MarkerUpdate::Ukf => self.update_markers_ukf(z),
        }?;
        if let Some(f) = self.adapt.commit() {
            self.P *= f;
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
        Ok(())
    }

    /// Classifies markers (occluded / gated) from the prediction and Jacobian in `self.data`;
    /// fills `stats` and `ws.y`. Returns the number used.
    pub(super) fn gate_markers(
        &mut self,
        z: &[f64],
        innovation_cov: impl Fn(&Filter, usize) -> Matrix3<f64>,
    ) -> usize {
        let m = self.model.markers.len();
        let (mut visible, mut rejected) = (0, 0);
        for i in 0..m {
            let zi = &z[3 * i..3 * i + 3];
            if zi.iter().any(|v| v.is_nan()) {
                self.stats.status[i] = MarkerStatus::Occluded;
                self.stats.nis[i] = f64::NAN;
                continue;
            }
            visible += 1;
            let h = self.data.marker_world[i];
            let y = Vector3::new(zi[0] - h.x, zi[1] - h.y, zi[2] - h.z);
            self.ws.y.fixed_rows_mut::<3>(3 * i).copy_from(&y);
            let s = innovation_cov(self, i);
            self.adapt.record(i, &y, &s);
            let nis = s.try_inverse().map_or(f64::INFINITY, |si| y.dot(&(si * y)));
            self.stats.nis[i] = nis;
            if nis > self.config.gate_chi2 {
                self.stats.status[i] = MarkerStatus::Rejected;
                rejected += 1;
            } else {
                self.stats.status[i] = MarkerStatus::Used;
            }
        }
        // A gate that rejects half the markers or more says the filter is lost, not that the markers are
        // wrong: suspend it for this frame so the filter can recover.
        self.stats.gate_suspended = visible > 0 && 2 * rejected >= visible;
        if self.stats.gate_suspended {
            for s in self.stats.status.iter_mut() {
                if *s == MarkerStatus::Rejected {
                    *s = MarkerStatus::Used;
                }
            }
            rejected = 0;
        }
        // Likewise per branch: when every visible marker below a joint (two or more) is rejected,
        // the filter has lost that limb; rejecting them all would lock it out for good.
        for branch in &self.ws.branch_markers {
            let mut seen = 0;
            let mut all_rejected = true;
            for &i in branch {
                match self.stats.status[i] {
                    MarkerStatus::Occluded => {}
                    MarkerStatus::Rejected => seen += 1,
                    MarkerStatus::Used => {
                        all_rejected = false;
                        break;
                    }
                }
            }
            if all_rejected && seen >= 2 {
                for &i in branch {
                    if self.stats.status[i] == MarkerStatus::Rejected {
                        self.stats.status[i] = MarkerStatus::Used;
                        rejected -= 1;
                    }
                }
            }
        }
        let (gate, suspended) = (self.config.gate_chi2, self.stats.gate_suspended);
        let (status, nis) = (&self.stats.status, &self.stats.nis);
        self.adapt.stage(nis, |i| {
            !suspended && status[i] == MarkerStatus::Used && nis[i] <= gate
        });
        visible - rejected
    }

    /// Innovation covariance of marker `i` (from [`Filter::marker_innovation_covs`]).
    fn marker_innovation_cov(&self, i: usize) -> Matrix3<f64> {
        self.ws.s3[i]
    }

    /// `G_ℓ = [Tc − Tφ × c_j; Tφ]` (6×k, one column per path column) of every marker link, so
    /// that marker `i` on link `ℓ` has `H_i = [I, −[p_i]×]·G_ℓ`; the columns are the joints'
    /// spatial twists (`ws.twists`), shared by every link below. With `relinearised`, each joint
    /// block is right-multiplied by `ws.jr` (`H̃ = H·J_r(δ)` of the iterated update). Valid after
    /// forward kinematics.
    fn link_jacobians(&mut self, relinearised: bool) {
        let model = &self.model;
        let ws = &mut self.ws;
        for j in model.moving_joints() {
            let joint = &model.joints[j];
            let (o, d) = (joint.offset, joint.dof());
            let c = self.data.world_p_link[joint.child];
            let mut block = [[0.0f64; 6]; 6];
            for (k, column) in block.iter_mut().enumerate().take(d) {
                let (tc, tphi) = joint_motion_axes(model, &self.data, j, k);
                let a = tc - tphi.cross(&c);
                *column = [a.x, a.y, a.z, tphi.x, tphi.y, tphi.z];
            }
            for k in 0..d {
                let column = if relinearised && d > 1 {
                    let jr = &ws.jr[j];
                    std::array::from_fn(|e| (0..d).map(|kk| block[kk][e] * jr[(kk, k)]).sum())
                } else {
                    block[k]
                };
                ws.twists[6 * (o + k)..6 * (o + k) + 6].copy_from_slice(&column);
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
        let n = 3 * model.dof;
        let ws = &mut self.ws;
        let (ps, tw) = (self.P.as_slice(), &ws.twists);
        for &l in &ws.link_order {
            let Some(j) = model.links[l].parent_joint else {
                ws.link_c[l] = nalgebra::Matrix6::zeros();
                continue;
            };
            let joint = &model.joints[j];
            let mut c = ws.link_c[joint.parent];
            let (o, d) = (joint.offset, joint.dof());
            if d > 0 {
                // y_r = G_ℓ·P[path, o + r] and t_r = T_o·P[o..o+d, o + r] (P symmetric: read
                // down column o + r).
                let twist = |c: usize| Vector6::from_column_slice(&tw[6 * c..6 * c + 6]);
                let mut zw = Matrix6::<f64>::zeros();
                let mut w = Matrix6::<f64>::zeros();
                for r in 0..d {
                    let column = &ps[(o + r) * n..(o + r + 1) * n];
                    let mut y = Vector6::zeros();
                    for &c2 in &ws.link_cols[l] {
                        y += twist(c2) * column[c2];
                    }
                    let mut t = Vector6::zeros();
                    for c2 in o..o + d {
                        t += twist(c2) * column[c2];
                    }
                    let g = twist(o + r);
                    zw += g * y.transpose();
                    w += g * t.transpose();
                }
                c += zw + zw.transpose() - w;
            }
            ws.link_c[l] = c;
        }
        for group in &ws.marker_groups {
            let c6 = ws.link_c[group.link];
            for &i in &group.markers {
                if z[3 * i..3 * i + 3].iter().any(|v| v.is_nan()) {
                    continue;
                }
                ws.s3[i] = marker_covariance(&c6, &self.data.marker_world[i])
                    + Matrix3::identity() * sigma2;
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
        if used == 0 {
            return Ok(0);
        }
        let iterations = self.config.marker_iterations.max(1);
        if iterations > 1 {
            // L = chol(P_θθ) for the MAP cost, shared by every iteration.
            self.ws.L.copy_from(&self.P.view((0, 0), (p, p)));
            if !cholesky_in_place(&mut self.ws.L, p) {
                return Err(FilterError::NotPositiveDefinite);
            }
        }
        // Iterated EKF (Gauss–Newton on the MAP cost with step halving): relinearise at
        // x_i = μ⁻·Exp(δ_i) with H̃ = H(x_i)·J_r(δ_i) and y = z − h(x_i) + H̃·δ_i; a step that
        // raises the cost is halved. One iteration is the plain EKF. The covariance comes from the
        // linearisation at the accepted δ.
        self.ws.nu.fill(0.0);
        if iterations == 1 {
            self.information_correction(true)?;
        } else {
            let mut cost = self.map_cost(z);
            for it in 0..iterations {
                if it > 0 {
                    self.relinearise_markers(z);
                }
                self.ws.nu_prev.copy_from(&self.ws.nu);
                self.information_correction(false)?;
                let mut trial = self.map_cost(z);
                let mut halvings = 0;
                while trial > cost && halvings < 6 {
                    // ν ← (ν_prev + ν)/2
                    self.ws.nu += &self.ws.nu_prev;
                    self.ws.nu *= 0.5;
                    trial = self.map_cost(z);
                    halvings += 1;
                }
                if trial > cost {
                    self.ws.nu.copy_from(&self.ws.nu_prev);
                    break;
                }
                let gain = cost - trial;
                cost = trial;
                if gain <= 1e-12 * (1.0 + cost) {
                    break;
                }
            }
            self.relinearise_markers(z);
            self.ws.nu_prev.copy_from(&self.ws.nu);
            self.information_correction(true)?;
            self.ws.nu.copy_from(&self.ws.nu_prev);
        }
        self.apply_correction();
        Ok(used)
    }

    /// MAP cost of the correction `δ = ws.nu` over the used markers:
    /// `Σ‖z_i − h_i(μ⁻·Exp(δ))‖²/σ² + δ_θᵀ·P_θθ⁻¹·δ_θ` (needs `ws.L = chol(P_θθ)`).
    fn map_cost(&mut self, z: &[f64]) -> f64 {
        let model = self.model.clone();
        let p = model.dof;
        for (j, joint) in model.joints.iter().enumerate() {
            self.ws.q_iter[j] = self.q[j];
            if joint.dof() > 0 {
                self.ws.q_iter[j]
                    .rplus_mut(&self.ws.nu.as_slice()[joint.offset..joint.offset + joint.dof()]);
            }
        }
        forward_kinematics(&model, &mut self.data, &self.ws.q_iter);
        marker_positions(&model, &mut self.data);
        let inv_s2 = 1.0 / self.marker_var();
        let mut cost = 0.0;
        for i in 0..model.markers.len() {
            if self.stats.status[i] == MarkerStatus::Used {
                let h = self.data.marker_world[i];
                cost += inv_s2 * (0..3).map(|r| (z[3 * i + r] - h[r]).powi(2)).sum::<f64>();
            }
        }
        // ‖L⁻¹·δ_θ‖² by forward substitution into ws.u.
        for i in 0..p {
            let mut v = self.ws.nu[i];
            for k in 0..i {
                v -= self.ws.L[(i, k)] * self.ws.u[k];
            }
            self.ws.u[i] = v / self.ws.L[(i, i)];
            cost += self.ws.u[i] * self.ws.u[i];
        }
        cost
    }

    /// FK, marker positions and Jacobian at `μ⁻·Exp(δ)` (`δ` = current `ws.nu`), with the Jacobian
    /// mapped to the tangent at `μ⁻` and the residual shifted: `y = z − h + H̃·δ_θ`.
    fn relinearise_markers(&mut self, z: &[f64]) {
        let model = self.model.clone();
        for (j, joint) in model.joints.iter().enumerate() {
            let d = joint.dof();
            self.ws.q_iter[j] = self.q[j];
            if let Some(kind) = joint.kind.factor() {
                let delta = &self.ws.nu.as_slice()[joint.offset..joint.offset + d];
                self.ws.q_iter[j].rplus_mut(delta);
                self.ws.jr[j] = rjac(kind, delta);
            }
        }
        forward_kinematics(&model, &mut self.data, &self.ws.q_iter);
        marker_positions(&model, &mut self.data);
        self.link_jacobians(true);
        let ws = &mut self.ws;
        for group in &ws.marker_groups {
            // G̃·δ over the link's path columns (their twists), then y_i = z_i − h_i + E_i·(G̃·δ).
            let mut gd = nalgebra::Vector6::zeros();
            for &c in &group.cols {
                for e in 0..6 {
                    gd[e] += ws.twists[6 * c + e] * ws.nu[c];
                }
            }
            for &i in &group.markers {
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

    /// One information-form correction from `data.marker_jac` and `ws.y` over the used markers:
    /// writes `ν` into `ws.nu`; when `commit`, also `P ← P − B·Γ·Bᵀ`.
    fn information_correction(&mut self, commit: bool) -> Result<(), FilterError> {
        let model = &self.model;
        let p = model.dof;
        // A = Σ H_iᵀH_i/σ², b = Σ H_iᵀy_i/σ² over used markers. Per link W_ℓ = Σ E_iᵀE_i and
        // r_ℓ = Σ E_iᵀy_i (E_i = [I, −[p_i]×]), summed over each subtree (W̄, r̄); then with the
        // twists T: A[c, c'] = T_cᵀ·W̄_ℓ·T_c'/σ² for c on the joint above ℓ and c' on ℓ's path,
        // b[c] = T_cᵀ·r̄_ℓ/σ² (columns on different branches share no marker).
        let inv_s2 = 1.0 / self.marker_var();
        let ws = &mut self.ws;
        ws.wbar.fill(nalgebra::Matrix6::zeros());
        ws.rbar.fill(nalgebra::Vector6::zeros());
        for group in &ws.marker_groups {
            for &i in &group.markers {
                if self.stats.status[i] != MarkerStatus::Used {
                    continue;
                }
                let y = Vector3::new(ws.y[3 * i], ws.y[3 * i + 1], ws.y[3 * i + 2]);
                let (w, r) = (&mut ws.wbar[group.link], &mut ws.rbar[group.link]);
                add_marker_information(w, r, &self.data.marker_world[i], &y);
            }
        }
        for &l in ws.link_order.iter().rev() {
            if let Some(j) = model.links[l].parent_joint {
                let parent = model.joints[j].parent;
                let (w, r) = (ws.wbar[l], ws.rbar[l]);
                ws.wbar[parent] += w;
                ws.rbar[parent] += r;
            }
        }
        ws.A.fill(0.0);
        ws.b.as_mut_slice().fill(0.0);
        let tw = &ws.twists;
        let twist = |c: usize| nalgebra::Vector6::from_column_slice(&tw[6 * c..6 * c + 6]);
        for (l, link) in model.links.iter().enumerate() {
            let Some(j) = link.parent_joint else {
                continue;
            };
            let (o, d) = (model.joints[j].offset, model.joints[j].dof());
            let w = ws.wbar[l];
            if d == 0 || w == nalgebra::Matrix6::zeros() {
                continue;
            }
            for c in o..o + d {
                let t = twist(c);
                let wt = w * t;
                ws.b[c] = inv_s2 * t.dot(&ws.rbar[l]);
                for &c2 in &ws.link_cols[l] {
                    if (o..o + d).contains(&c2) && c2 > c {
                        continue;
                    }
                    ws.A[(c.max(c2), c.min(c2))] = inv_s2 * twist(c2).dot(&wt);
                }
            }
        }
        // A = R·Rᵀ (semidefinite: directions no marker sees have zero pivots); Q = I + Rᵀ·P_θθ·R
        // = U·Uᵀ with U upper triangular (the Cholesky factor of J·Q·J reversed, J the reversal),
        // so that Γ = R·Q⁻¹·Rᵀ = L_γ·L_γᵀ with L_γ = R·U⁻ᵀ lower triangular.
        if !cholesky_semidefinite_in_place(&mut ws.A, p) {
            return Err(FilterError::NotPositiveDefinite);
        }
        // X = P_θθ·R, column i from P's columns i.. (R is lower triangular).
        let rs = ws.A.as_slice();
        for i in 0..p {
            let r = DVectorView::from_slice(&rs[i * p + i..(i + 1) * p], p - i);
            let pc = self.P.view((0, i), (p, p - i));
            ws.X.column_mut(i).gemv(1.0, &pc, &r, 0.0);
        }
        // Q = I + Rᵀ·X on the lower triangle: Q[j.., j] = R[j.., j..]ᵀ·X[j.., j].
        for j in 0..p {
            let x = DVectorView::from_slice(&ws.X.as_slice()[j * p + j..(j + 1) * p], p - j);
            let mut q = ws.M.view_mut((j, j), (p - j, 1));
            q.column_mut(0)
                .gemv_tr(1.0, &ws.A.view((j, j), (p - j, p - j)), &x, 0.0);
            ws.M[(j, j)] += 1.0;
        }
        for j in 0..p {
            for i in j..p {
                ws.G[(i, j)] = ws.M[(p - 1 - j, p - 1 - i)];
            }
        }
        if !cholesky_in_place(&mut ws.G, p) {
            return Err(FilterError::NotPositiveDefinite);
        }
        // U = J·G·J (upper) into AL; L_γᵀ = U⁻¹·Rᵀ into LT, column j on rows 0..=j only (Rᵀ and
        // L_γᵀ are upper triangular).
        for j in 0..p {
            for i in 0..p {
                ws.AL[(i, j)] = ws.G[(p - 1 - i, p - 1 - j)];
                ws.LT[(i, j)] = ws.A[(j, i)];
            }
        }
        for j in 0..p {
            ws.AL
                .view((0, 0), (j + 1, j + 1))
                .solve_upper_triangular_mut(&mut ws.LT.view_mut((0, j), (j + 1, 1)));
        }
        // (I + A·P_θθ)⁻¹·b = b − L_γ·L_γᵀ·P_θθ·b, then ν = P[:,θ]·that.
        let ptt = self.P.view((0, 0), (p, p));
        ws.u.gemv(1.0, &ptt, &ws.b, 0.0);
        ws.step.gemv(1.0, &ws.LT, &ws.u, 0.0);
        ws.b.gemv_tr(-1.0, &ws.LT, &ws.step, 1.0);
        ws.nu.gemv(1.0, &self.P.columns(0, p), &ws.b, 0.0);
        if commit {
            // W = P[:,θ]·L_γ (column j from P's columns j.., L_γ is lower triangular) into BG,
            // P⁺ = P − W·Wᵀ on the lower triangle, mirrored.
            let n = 3 * p;
            let lt = ws.LT.as_slice();
            for j in 0..p {
                let l = strided_vector(&lt[j * p + j..], p - j, p);
                let pc = self.P.columns(j, p - j);
                ws.BG.column_mut(j).gemv(1.0, &pc, &l, 0.0);
            }
            add_gram_lower(&mut self.P, n, -1.0, &ws.BG, p);
            mirror_lower(&mut self.P, n);
        }
        Ok(())
    }

    /// Applies `ws.nu` to the mean (`μ⁺ = μ⁻·Exp(ν)`) and leaves the covariance reset to the new
    /// tangent space, `P ← J_r(ν)·P·J_r(ν)ᵀ` (eq. 12), pending with `J_r(ν)` in `ws.jr_reset`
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
            let nu = &self.ws.nu.as_slice()[o..o + d];
            let jr = rjac(kind, nu);
            self.ws.jr_reset[j] = if compose && d >= 3 {
                super::reset::block_product(&jr, &self.ws.jr_reset[j], d)
            } else {
                jr
            };
            self.q[j].rplus_mut(nu);
        }
        for i in 0..p {
            self.omega[i] += self.ws.nu[p + i];
            self.alpha[i] += self.ws.nu[2 * p + i];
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

/// Adds one marker's `EᵀE` and `Eᵀy` (`E = [I, −[p]×]`) to a link's information:
/// `EᵀE = [[I, −[p]×], [[p]×, ‖p‖²I − p·pᵀ]]`, `Eᵀy = [y; p × y]`.
fn add_marker_information(
    w: &mut nalgebra::Matrix6<f64>,
    r: &mut nalgebra::Vector6<f64>,
    p: &Vector3<f64>,
    y: &Vector3<f64>,
) {
    let hat = crate::lie::so3::hat(p);
    let pp = p.norm_squared();
    for i in 0..3 {
        w[(i, i)] += 1.0;
        for j in 0..3 {
            w[(i, 3 + j)] -= hat[(i, j)];
            w[(3 + i, j)] += hat[(i, j)];
            w[(3 + i, 3 + j)] -= p[i] * p[j];
        }
        w[(3 + i, 3 + i)] += pp;
    }
    let py = p.cross(y);
    for i in 0..3 {
        r[i] += y[i];
        r[3 + i] += py[i];
    }
}

/// `E = [I, −[p]×]` (3×6): maps a link's `[Tc − Tφ × c; Tφ]` column to the marker at `p`.
fn marker_selector(p: &Vector3<f64>) -> nalgebra::Matrix3x6<f64> {
    let mut e = nalgebra::Matrix3x6::zeros();
    e.fixed_view_mut::<3, 3>(0, 0)
        .copy_from(&Matrix3::identity());
    e.fixed_view_mut::<3, 3>(0, 3)
        .copy_from(&(-crate::lie::so3::hat(p)));
    e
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
        add_marker_information(&mut w, &mut r, &p, &y);
        let w_want = nalgebra::Matrix6::identity() + e.transpose() * e;
        let r_want = nalgebra::Vector6::repeat(1.0) + e.transpose() * y;
        assert!((w - w_want).amax() < 1e-14);
        assert!((r - r_want).amax() < 1e-14);
    }
}
