//! Marker update (eqs. 9–12) in information form on the position block.
//!
//! With `H = [H_θ 0 0]`, `R = σ²I` and `B = P[:,θ]`:
//! `A = H_θᵀR⁻¹H_θ`, `b = H_θᵀR⁻¹y`, `P_θθ = L·Lᵀ`, `M = I + LᵀAL`,
//! `Γ = (I + A·P_θθ)⁻¹·A = A − (AL)·M⁻¹·(AL)ᵀ` (Woodbury), `ν = B·(I + A·P_θθ)⁻¹·b`,
//! `P⁺ = J_r(ν)·(P − B·Γ·Bᵀ)·J_r(ν)ᵀ`. Products are written as `Xᵀ·Y` (nalgebra's `gemm_tr`,
//! column dot products, no packing buffers) using the symmetry of `A`, `Γ` and `P`. Only `p×p` systems are factored, never a measurement-sized one.

use nalgebra::{Matrix3, Vector3};

use super::linalg::{
    axpy, axpy_columns, axpy_columns_of, cholesky_in_place, col, col_mut, dot, mirror_lower,
    symmetrize,
};
use super::{Filter, FilterError, MarkerStatus, MarkerUpdate};
use crate::kinematics::{forward_kinematics, marker_jacobians, marker_positions};
use crate::lie::product::rjac;

impl Filter {
    /// Updates with one frame of marker positions, `3·markers` world coordinates in model marker
    /// order. A marker with any NaN coordinate is occluded and skipped; an infinite value is an
    /// error. Returns the number of markers used.
    pub fn update_markers(&mut self, z: &[f64]) -> Result<usize, FilterError> {
        self.check_marker_frame(z)?;
        match self.config.marker_update {
            MarkerUpdate::Ekf => self.update_markers_ekf(z),
            MarkerUpdate::Ukf => self.update_markers_ukf(z),
        }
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
        visible - rejected
    }

    /// Innovation covariance of marker `i`: `H_i·P_θθ·H_iᵀ + σ²I` over its path columns only.
    fn marker_innovation_cov(&self, i: usize) -> Matrix3<f64> {
        let sigma2 = self.config.marker_std.powi(2);
        let H = &self.data.marker_jac;
        let cols = &self.ws.marker_cols[i];
        // T = H_i·P[cols, cols] (3×k), then S = T·H_iᵀ + σ²I; marker i's rows of column c of H
        // are contiguous.
        let (hs, hr) = (H.as_slice(), H.nrows());
        let h = |c: usize| &hs[c * hr + 3 * i..c * hr + 3 * i + 3];
        let mut s = Matrix3::identity() * sigma2;
        for &b in cols {
            let pb = col(&self.P, b);
            let mut t = [0.0; 3];
            for &a in cols {
                let (ha, pab) = (h(a), pb[a]);
                t[0] += ha[0] * pab;
                t[1] += ha[1] * pab;
                t[2] += ha[2] * pab;
            }
            let hb = h(b);
            for e in 0..3 {
                for f in 0..3 {
                    s[(e, f)] += t[e] * hb[f];
                }
            }
        }
        s
    }

    fn update_markers_ekf(&mut self, z: &[f64]) -> Result<usize, FilterError> {
        let model = self.model.clone();
        let p = model.dof;
        let n = 3 * p;
        forward_kinematics(&model, &mut self.data, &self.q);
        marker_positions(&model, &mut self.data);
        marker_jacobians(&model, &mut self.data);
        let used = self.gate_markers(z, Filter::marker_innovation_cov);
        if used == 0 {
            return Ok(0);
        }
        // L = chol(P_θθ), shared by every iteration.
        self.ws.L.copy_from(&self.P.view((0, 0), (p, p)));
        if !cholesky_in_place(&mut self.ws.L, p) {
            return Err(FilterError::NotPositiveDefinite);
        }
        // Iterated EKF (Gauss–Newton on the MAP cost with step halving): relinearise at
        // x_i = μ⁻·Exp(δ_i) with H̃ = H(x_i)·J_r(δ_i) and y = z − h(x_i) + H̃·δ_i; a step that
        // raises the cost is halved. One iteration is the plain EKF. The covariance comes from the
        // linearisation at the accepted δ.
        let iterations = self.config.marker_iterations.max(1);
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
        symmetrize(&mut self.P, n);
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
        let inv_s2 = 1.0 / self.config.marker_std.powi(2);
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
        marker_jacobians(&model, &mut self.data);
        let H = &mut self.data.marker_jac;
        for (i, mk) in model.markers.iter().enumerate() {
            if self.stats.status[i] != MarkerStatus::Used {
                continue;
            }
            for &j in &model.link_path[mk.link] {
                let (o, d) = (model.joints[j].offset, model.joints[j].dof());
                if d > 1 {
                    let jr = self.ws.jr[j];
                    let mut tmp = [[0.0f64; 6]; 3];
                    for r in 0..3 {
                        for c in 0..d {
                            tmp[r][c] = (0..d).map(|k| H[(3 * i + r, o + k)] * jr[(k, c)]).sum();
                        }
                    }
                    for r in 0..3 {
                        for c in 0..d {
                            H[(3 * i + r, o + c)] = tmp[r][c];
                        }
                    }
                }
            }
            let h = self.data.marker_world[i];
            for r in 0..3 {
                let mut y = z[3 * i + r] - h[r];
                for &c in &self.ws.marker_cols[i] {
                    y += H[(3 * i + r, c)] * self.ws.nu[c];
                }
                self.ws.y[3 * i + r] = y;
            }
        }
    }

    /// One information-form correction from `data.marker_jac` and `ws.y` over the used markers:
    /// writes `ν` into `ws.nu`; when `commit`, also `P ← P − B·Γ·Bᵀ`. Needs `ws.L = chol(P_θθ)`.
    fn information_correction(&mut self, commit: bool) -> Result<(), FilterError> {
        let model = &self.model;
        let p = model.dof;
        // A = Σ H_iᵀH_i/σ², b = Σ H_iᵀy_i/σ² over used markers, path columns only.
        let inv_s2 = 1.0 / self.config.marker_std.powi(2);
        let ws = &mut self.ws;
        ws.A.fill(0.0);
        ws.b.fill(0.0);
        let H = &self.data.marker_jac;
        for i in 0..model.markers.len() {
            if self.stats.status[i] != MarkerStatus::Used {
                continue;
            }
            // Gather H_i (3×k) into rows of hm; A[cols, cols] += H_iᵀH_i/σ² (lower triangle).
            let cols = &ws.marker_cols[i];
            let k = cols.len();
            for (t, &c) in cols.iter().enumerate() {
                for e in 0..3 {
                    ws.hm[e * p + t] = H[(3 * i + e, c)];
                }
            }
            let (h0, rest) = ws.hm.split_at(p);
            let (h1, h2) = rest.split_at(p);
            let y = [ws.y[3 * i], ws.y[3 * i + 1], ws.y[3 * i + 2]];
            for (t, &c) in cols.iter().enumerate() {
                ws.b[c] += inv_s2 * (h0[t] * y[0] + h1[t] * y[1] + h2[t] * y[2]);
                let (g0, g1, g2) = (inv_s2 * h0[t], inv_s2 * h1[t], inv_s2 * h2[t]);
                let acol = col_mut(&mut ws.A, c);
                for s in t..k {
                    acol[cols[s]] += g0 * h0[s] + g1 * h1[s] + g2 * h2[s];
                }
            }
        }
        mirror_lower(&mut ws.A, p);
        // AL = A·L (L lower triangular: column j combines columns j.. of A).
        for j in 0..p {
            let out = col_mut(&mut ws.AL, j);
            out.fill(0.0);
            axpy_columns_of(out, &col(&ws.L, j)[j..p], ws.A.as_slice(), p, j, 0..p);
        }
        // M = I + Lᵀ·AL (symmetric; L's column i is zero above row i) = Lm·Lmᵀ.
        for j in 0..p {
            for i in j..p {
                ws.M[(i, j)] = dot(&col(&ws.L, i)[i..p], &col(&ws.AL, j)[i..p])
                    + if i == j { 1.0 } else { 0.0 };
            }
        }
        mirror_lower(&mut ws.M, p);
        if !cholesky_in_place(&mut ws.M, p) {
            return Err(FilterError::NotPositiveDefinite);
        }
        // u = Lm⁻¹·Lᵀ·b.
        for i in 0..p {
            let mut s = dot(&col(&ws.L, i)[i..p], &ws.b.as_slice()[i..p]);
            for k in 0..i {
                s -= ws.M[(i, k)] * ws.u[k];
            }
            ws.u[i] = s / ws.M[(i, i)];
        }
        // Xt = AL·Lm⁻ᵀ (= Xᵀ with X = Lm⁻¹·(AL)ᵀ), column by column into G.
        ws.G.copy_from(&ws.AL);
        for e in 0..p {
            for f in 0..e {
                ws.u2[f] = -ws.M[(e, f)];
            }
            let (left, right) = ws.G.as_mut_slice().split_at_mut(e * p);
            axpy_columns_of(&mut right[..p], &ws.u2.as_slice()[..e], left, p, 0, 0..p);
            let d = 1.0 / ws.M[(e, e)];
            right[..p].iter_mut().for_each(|v| *v *= d);
        }
        // (I + A·P_θθ)⁻¹·b = b − Xt·u; Γ = A − Xt·Xtᵀ (into AL).
        for e in 0..p {
            ws.u2[e] = -ws.u[e];
        }
        axpy_columns(ws.b.as_mut_slice(), ws.u2.as_slice(), &ws.G, 0..p);
        for j in 0..p {
            for e in 0..p {
                ws.u2[e] = -ws.G[(j, e)];
            }
            let out = col_mut(&mut ws.AL, j);
            out.copy_from_slice(&ws.A.as_slice()[j * p..(j + 1) * p]);
            axpy_columns(out, ws.u2.as_slice(), &ws.G, 0..p);
        }
        // ν = P[:,θ]·b.
        ws.nu.fill(0.0);
        axpy_columns(ws.nu.as_mut_slice(), ws.b.as_slice(), &self.P, 0..3 * p);
        if commit {
            // GBt = Γ·P[θ,:] (p×n); P⁺ = P − P[:,θ]·GBt, lower triangle then mirrored.
            let n = 3 * p;
            for j in 0..n {
                let out = col_mut(&mut ws.GBt, j);
                out.fill(0.0);
                axpy_columns(out, &col(&self.P, j)[..p], &ws.AL, 0..p);
            }
            for j in 0..n {
                let out = &mut col_mut(&mut ws.nn, j)[j..n];
                out.copy_from_slice(&col(&self.P, j)[j..n]);
                for (k, g) in col(&ws.GBt, j).iter().enumerate() {
                    ws.u2[k] = -g;
                }
                axpy_columns(out, &ws.u2.as_slice()[..p], &self.P, j..n);
            }
            mirror_lower(&mut ws.nn, n);
            std::mem::swap(&mut self.P, &mut ws.nn);
        }
        Ok(())
    }

    /// Applies `ws.nu` to the mean (`μ⁺ = μ⁻·Exp(ν)`) and resets the covariance to the new tangent
    /// space, `P ← J_r(ν)·P·J_r(ν)ᵀ` on the position blocks (eq. 12).
    pub(super) fn apply_correction(&mut self) {
        let model = self.model.clone();
        let p = model.dof;
        let n = 3 * p;
        for (j, joint) in model.joints.iter().enumerate() {
            let Some(kind) = joint.kind.factor() else {
                continue;
            };
            let (o, d) = (joint.offset, joint.dof());
            let nu = &self.ws.nu.as_slice()[o..o + d];
            self.ws.jr[j] = rjac(kind, nu);
            self.q[j].rplus_mut(nu);
        }
        for i in 0..p {
            self.omega[i] += self.ws.nu[p + i];
            self.alpha[i] += self.ws.nu[2 * p + i];
        }
        // Columns then rows of each SO(3)/SE(3) position block (J_r = 1 for SO(2) and R).
        for (j, joint) in model.joints.iter().enumerate() {
            let (o, d) = (joint.offset, joint.dof());
            if d <= 1 {
                continue;
            }
            let jr = self.ws.jr[j];
            // P[:, θ_j] ← P[:, θ_j]·J_rᵀ: combinations of whole columns, via the scratch columns of U.
            for r in 0..d {
                let out = col_mut(&mut self.ws.U, r % 6);
                out.fill(0.0);
                for k in 0..d {
                    axpy(out, jr[(r, k)], col(&self.P, o + k));
                }
                if r == d - 1 || r % 6 == 5 {
                    for rr in (r - r % 6)..=r {
                        col_mut(&mut self.P, o + rr).copy_from_slice(col(&self.ws.U, rr % 6));
                    }
                }
            }
            // P[θ_j, :] ← J_r·P[θ_j, :]: d strided rows.
            let ps = self.P.as_mut_slice();
            let mut tmp = [0.0f64; 6];
            for c in 0..n {
                let column = &mut ps[c * n + o..c * n + o + d];
                for (r, t) in tmp.iter_mut().enumerate().take(d) {
                    *t = (0..d).fold(0.0, |acc, k| acc + jr[(r, k)] * column[k]);
                }
                column.copy_from_slice(&tmp[..d]);
            }
        }
        symmetrize(&mut self.P, n);
    }
}
