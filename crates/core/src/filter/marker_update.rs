//! Marker update (eqs. 9–12) in information form on the position block.
//!
//! With `H = [H_θ 0 0]`, `R = σ²I` and `B = P[:,θ]`: `A = H_θᵀR⁻¹H_θ = R_A·R_Aᵀ`,
//! `b = H_θᵀR⁻¹y`, `Q = I + R_Aᵀ·P_θθ·R_A = U·Uᵀ` (U upper triangular),
//! `Γ = (I + A·P_θθ)⁻¹·A = R_A·Q⁻¹·R_Aᵀ = L_γ·L_γᵀ` (Woodbury, `L_γ = R_A·U⁻ᵀ` lower triangular),
//! `ν = B·(I + A·P_θθ)⁻¹·b = B·(b − Γ·P_θθ·b)`, `P⁺ = J_r(ν)·(P − (B·L_γ)·(B·L_γ)ᵀ)·J_r(ν)ᵀ`.
//! Only `p×p` systems are factored, never a measurement-sized one, and no difference of large
//! terms is formed (`Q ≥ I`).

use nalgebra::{Matrix3, Vector3};

use super::gemm::{gemm_nt, View};
use super::linalg::fmadd;
use super::linalg::{
    axpy, axpy_columns, axpy_columns_of, cholesky_in_place, cholesky_semidefinite_in_place, col,
    col_mut, copy, dot, mirror_lower, transpose_into, zero,
};
use super::{Filter, FilterError, MarkerStatus, MarkerUpdate};
use crate::kinematics::{forward_kinematics, joint_motion_axes, marker_positions};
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
        self.transaction(|f| f.update_markers_inner(z))
    }

    fn update_markers_inner(&mut self, z: &[f64]) -> Result<usize, FilterError> {
        self.recovery.last = false;
        if self.recovery_wants_reinit_before(z) {
            return self.reinitialize(z);
        }
        self.settle_covariance();
        let used = match self.config.marker_update {
            MarkerUpdate::Ekf => self.update_markers_ekf(z),
            MarkerUpdate::Ukf => self.update_markers_ukf(z),
        }?;
        if self.recovery_after_gate() {
            return self.reinitialize(z);
        }
        if let Some(f) = self.adapt.commit() {
            self.P *= f;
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
    /// post-fit test. Fills `stats`, `screen` and `ws.y`. Returns the number used so far.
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
            self.ws.y.fixed_rows_mut::<3>(3 * i).copy_from(&y);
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

    /// Innovation covariance of marker `i` (from [`Filter::marker_innovation_covs`]).
    fn marker_innovation_cov(&self, i: usize) -> Matrix3<f64> {
        self.ws.s3[i]
    }

    /// `G_ℓ = [Tc − Tφ × c_j; Tφ]` (6×k, one column per path column) of every marker link, so
    /// that marker `i` on link `ℓ` has `H_i = [I, −[p_i]×]·G_ℓ`; the columns are the joints'
    /// spatial twists (`ws.twists`), shared by every link below. With `relinearised`, each joint
    /// block is right-multiplied by `ws.jr` (`H̃ = H·J_r(δ)` of the iterated update). Valid after
    /// forward kinematics.
    pub(super) fn link_jacobians(&mut self, relinearised: bool) {
        let model = &self.model;
        let ws = &mut self.ws;
        for j in model.moving_joints() {
            let joint = &model.joints[j];
            let (o, d) = (joint.offset, joint.dof());
            let c = self.data.world_p_link[joint.child];
            let mut block: Vec6x6 = [[0.0; 6]; 6];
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
                // y[r] = P[o + r, path]·G_ℓᵀ and t[r] = P[o + r, o..o+d]·T_oᵀ (6 each).
                let y = rows_times_twists(ps, n, o, d, ws.link_cols[l].iter().copied(), tw);
                let t = rows_times_twists(ps, n, o, d, o..o + d, tw);
                let mut zw = nalgebra::Matrix6::<f64>::zeros();
                let mut w = nalgebra::Matrix6::<f64>::zeros();
                for r in 0..d {
                    let g = &tw[6 * (o + r)..6 * (o + r) + 6];
                    for f in 0..6 {
                        for e in 0..6 {
                            zw[(e, f)] = fmadd(g[e], y[r][f], zw[(e, f)]);
                            w[(e, f)] = fmadd(g[e], t[r][f], w[(e, f)]);
                        }
                    }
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
        let used = self.screen_post_fit(z, used)?;
        self.stage_adaptation();
        if used == 0 {
            return Ok(0);
        }
        let iterations = self.config.marker_iterations.max(1);
        if iterations > 1 {
            // L = chol(P_θθ) for the MAP cost, shared by every iteration.
            for j in 0..p {
                col_mut(&mut self.ws.L, j).copy_from_slice(&col(&self.P, j)[..p]);
            }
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
    pub(super) fn relinearise_markers(&mut self, z: &[f64]) {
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
    pub(super) fn information_correction(&mut self, commit: bool) -> Result<(), FilterError> {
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
        zero(&mut ws.A);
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
        transpose_into(&ws.A, &mut ws.LT);
        let rt = View::upper_of(&ws.LT, 0, 0);
        zero(&mut ws.X);
        gemm_nt(
            ws.X.as_mut_slice(),
            p,
            p,
            p,
            rt,
            View::of(&self.P, 0, 0),
            p,
            1.0,
            false,
        );
        zero(&mut ws.M);
        for i in 0..p {
            ws.M[(i, i)] = 1.0;
        }
        gemm_nt(
            ws.M.as_mut_slice(),
            p,
            p,
            p,
            View::of(&ws.X, 0, 0),
            rt,
            p,
            1.0,
            true,
        );
        for j in 0..p {
            for i in j..p {
                ws.G[(i, j)] = ws.M[(p - 1 - j, p - 1 - i)];
            }
        }
        if !cholesky_in_place(&mut ws.G, p) {
            return Err(FilterError::NotPositiveDefinite);
        }
        // L_γ·Uᵀ = R_A with Uᵀ = J·Gᵀ·J lower triangular (Uᵀ[k, j] = G[p−1−j, p−1−k]), column by
        // column from the last (L_γ and R_A are lower triangular), then L_γᵀ into LT.
        copy(&mut ws.AL, &ws.A);
        for j in (0..p).rev() {
            let coef = &mut ws.u.as_mut_slice()[..p - 1 - j];
            for (k, c) in coef.iter_mut().enumerate() {
                *c = -ws.G[(p - 1 - j, p - 2 - j - k)];
            }
            let (head, later) = ws.AL.as_mut_slice().split_at_mut((j + 1) * p);
            let column = &mut head[j * p + j..(j + 1) * p];
            axpy_columns_of(column, coef, later, p, 0, j..p);
            let inv = 1.0 / ws.G[(p - 1 - j, p - 1 - j)];
            column.iter_mut().for_each(|v| *v *= inv);
        }
        transpose_into(&ws.AL, &mut ws.LT);
        // (I + A·P_θθ)⁻¹·b = b − L_γ·L_γᵀ·P_θθ·b, then ν = P[:,θ]·that.
        ws.u.as_mut_slice().fill(0.0);
        axpy_columns(ws.u.as_mut_slice(), ws.b.as_slice(), &self.P, 0..p);
        for j in 0..p {
            let w = dot(col(&ws.AL, j), ws.u.as_slice());
            axpy(ws.b.as_mut_slice(), -w, col(&ws.AL, j));
        }
        ws.nu.as_mut_slice().fill(0.0);
        axpy_columns(ws.nu.as_mut_slice(), ws.b.as_slice(), &self.P, 0..3 * p);
        if commit {
            // W = P[:,θ]·L_γ (triangular: half the steps) into BG, P⁺ = P − W·Wᵀ on the lower
            // triangle, mirrored.
            let n = 3 * p;
            let (pt, lg) = (View::of(&self.P, 0, 0), View::upper_of(&ws.LT, 0, 0));
            zero(&mut ws.BG);
            gemm_nt(ws.BG.as_mut_slice(), n, n, p, pt, lg, p, 1.0, false);
            let w = View::of(&ws.BG, 0, 0);
            gemm_nt(self.P.as_mut_slice(), n, n, n, w, w, p, -1.0, true);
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

/// `out[r] = Σ_c P[o + r, c]·T_c` over the columns `cols` (`r < d`; `T_c` = twist `c`, six
/// values at `tw[6c..]`): rows `o..o+d` of P times the twists, read down P's columns.
fn rows_times_twists(
    ps: &[f64],
    n: usize,
    o: usize,
    d: usize,
    cols: impl Iterator<Item = usize>,
    tw: &[f64],
) -> Vec6x6 {
    let mut out = [[0.0f64; 6]; 6];
    for c in cols {
        let pc = &ps[c * n + o..c * n + o + d];
        let g = &tw[6 * c..6 * c + 6];
        for (row, &v) in out.iter_mut().zip(pc) {
            for e in 0..6 {
                row[e] = fmadd(v, g[e], row[e]);
            }
        }
    }
    out
}

/// A 6×6 block as columns.
type Vec6x6 = [[f64; 6]; 6];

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
pub(super) fn marker_selector(p: &Vector3<f64>) -> nalgebra::Matrix3x6<f64> {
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
