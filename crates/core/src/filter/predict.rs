//! Prediction with the constant-acceleration model on the group (eqs. 6–8).

use nalgebra::DMatrix;

use super::linalg::fmadd;
use super::simd::F4;

use super::{Filter, FilterError};
use crate::lie::product::{adj_exp_neg, rjac};
use crate::lie::Mat6;

impl Filter {
    /// Propagates the state by `dt` seconds (eqs. 6–8): `μ⁻ = μ·Exp(Ω(μ))`,
    /// `P⁻ = F·P·Fᵀ + Φ(Ω)·Q·Φ(Ω)ᵀ`, with `F` built per joint block (times a pending reset).
    /// `dt` must be in `(0, max_dt]`. Transactional (see [`Filter::update_markers`]).
    pub fn predict(&mut self, dt: f64) -> Result<(), FilterError> {
        if !(dt.is_finite() && dt > 0.0 && dt <= self.config.max_dt) {
            return Err(FilterError::InvalidDt(dt));
        }
        self.transaction(|f| f.predict_inner(dt))
    }

    fn predict_inner(&mut self, dt: f64) -> Result<(), FilterError> {
        self.recovery_predicted(dt);
        let model = self.model.clone();
        let p = model.dof;
        // Ω_θ = ω·dt + α·dt²/2 per joint (eq. 6), and the blocks Ad(Exp(−Ω)), J_r(Ω) of eq. (8).
        for (j, joint) in model.joints.iter().enumerate() {
            let Some(kind) = joint.kind.factor() else {
                continue;
            };
            let (o, d) = (joint.offset, joint.dof());
            let mut tau = [0.0; 6];
            #[allow(clippy::needless_range_loop)] // the index runs over several arrays at once
            for k in 0..d {
                tau[k] = self.omega[o + k] * dt + 0.5 * self.alpha[o + k] * dt * dt;
                self.ws.step[o + k] = tau[k];
            }
            let mut ad = adj_exp_neg(kind, &tau[..d]);
            self.ws.jr[j] = rjac(kind, &tau[..d]);
            if self.reset_pending {
                // F·J_r(ν): the last update's covariance reset (eq. 12) rides on this product.
                ad = super::reset::block_product(&ad, &self.ws.jr_reset[j], d);
            }
            self.ws.f_theta[j] = theta_row_coefficients(&ad, &self.ws.jr[j], d, dt);
        }
        self.reset_pending = false;
        // P⁻ = F·P·Fᵀ by blocks, with F = [[A, B, C], [0, I, dt·I], [0, 0, I]] over (θ, ω, α):
        // M = P·Fᵀ[:, θ] (n×p, column operations), P⁻[:, θ] = F·M (row operations per column),
        // P⁻_rr = E·P_rr·Eᵀ entry-wise (r = ω, α; exactly symmetric), P⁻_θr = (P⁻_rθ)ᵀ.
        let n = 3 * p;
        let coef = &self.ws.f_theta;
        theta_columns_times_ft(&model, coef, &self.P, &mut self.ws.BG);
        propagate_rate_blocks(&mut self.P, p, dt);
        f_times_theta_columns(&model, coef, dt, &self.ws.BG, &mut self.P);
        super::linalg::copy_block_transposed(self.P.as_mut_slice(), n, p, 0, 2 * p, p);
        super::linalg::symmetrize(&mut self.P, p);
        self.add_process_noise(dt, self.adapt.jerk_factor());
        // Mean: θ ← θ·Exp(Ω), ω ← ω + α·dt.
        for (j, joint) in model.joints.iter().enumerate() {
            if joint.dof() > 0 {
                let (o, d) = (joint.offset, joint.dof());
                self.q[j].rplus_mut(&self.ws.step.as_slice()[o..o + d]);
            }
        }
        for i in 0..p {
            self.omega[i] += self.alpha[i] * dt;
        }
        self.adapt.predicted(dt);
        Ok(())
    }

    /// Adds `Φ(Ω)·Q·Φ(Ω)ᵀ` with `Q` the white-jerk noise per dof (times `scale`) and
    /// `Φ = diag(J_r(Ω), I, I)`.
    fn add_process_noise(&mut self, dt: f64, scale: f64) {
        let model = &self.model;
        let (p, n) = (model.dof, 3 * model.dof);
        let (dt2, dt3, dt4, dt5) = (dt * dt, dt.powi(3), dt.powi(4), dt.powi(5));
        let ps = self.P.as_mut_slice();
        for (j, joint) in model.joints.iter().enumerate() {
            let (o, d) = (joint.offset, joint.dof());
            let jr = &self.ws.jr[j];
            let mut q = [0.0; 6];
            for (k, qk) in q.iter_mut().enumerate().take(d) {
                *qk = self.jerk[o + k] * scale;
            }
            for r in 0..d {
                for c in 0..d {
                    let tt: f64 = (0..d).map(|k| jr[(r, k)] * jr[(c, k)] * q[k]).sum();
                    ps[(o + c) * n + o + r] += tt * dt5 / 20.0;
                }
                for (k, &qk) in q.iter().enumerate().take(d) {
                    let (w, a) = (p + o + k, 2 * p + o + k);
                    let tw = jr[(r, k)] * qk * dt4 / 8.0;
                    let ta = jr[(r, k)] * qk * dt3 / 6.0;
                    ps[w * n + o + r] += tw;
                    ps[(o + r) * n + w] += tw;
                    ps[a * n + o + r] += ta;
                    ps[(o + r) * n + a] += ta;
                }
            }
            for (k, &qk) in q.iter().enumerate().take(d) {
                let (w, a) = (p + o + k, 2 * p + o + k);
                ps[w * n + w] += qk * dt3 / 3.0;
                ps[a * n + w] += qk * dt2 / 2.0;
                ps[w * n + a] += qk * dt2 / 2.0;
                ps[a * n + a] += qk * dt;
            }
        }
    }
}

/// The θ rows of `F` of eq. (8) for one joint: `coef[r][t]` weighs source `t` (θ_j, then ω_j,
/// then α_j) in output θ_j[r]: `[A_j, dt·J_r(Ω), dt²/2·J_r(Ω)]`.
fn theta_row_coefficients(ad: &Mat6, jr: &Mat6, d: usize, dt: f64) -> [[f64; 18]; 6] {
    let half_dt2 = 0.5 * dt * dt;
    let mut coef = [[0.0; 18]; 6];
    for (r, row) in coef.iter_mut().enumerate().take(d) {
        for k in 0..d {
            row[k] = ad[(r, k)];
            row[d + k] = jr[(r, k)] * dt;
            row[2 * d + k] = jr[(r, k)] * half_dt2;
        }
    }
    coef
}

/// `dst = (src·Fᵀ)[:, θ]` (`n×p`) as whole-column combinations: per joint
/// `dst[:,θ_j] = src[:,θ_j]·A_jᵀ + (dt·src[:,ω_j] + dt²/2·src[:,α_j])·J_r(Ω)ᵀ`.
fn theta_columns_times_ft(
    model: &crate::model::Model,
    coef: &[[[f64; 18]; 6]],
    src: &DMatrix<f64>,
    dst: &mut DMatrix<f64>,
) {
    let p = model.dof;
    for (joint, coef) in model.joints.iter().zip(coef) {
        let o = joint.offset;
        match joint.dof() {
            0 => {}
            1 => block_columns::<1, 3>(dst, src, o, p, coef),
            3 => block_columns::<3, 9>(dst, src, o, p, coef),
            6 => block_columns::<6, 18>(dst, src, o, p, coef),
            _ => unreachable!("joints have 1, 3 or 6 dof"),
        }
    }
}

/// `dst[:, θ] = F·m` column by column (`m` is `n×p`): θ_j rows `A_j·m_θj + dt·J_r·m_ωj +
/// dt²/2·J_r·m_αj`, ω rows `m_ω + dt·m_α`, α rows `m_α`.
fn f_times_theta_columns(
    model: &crate::model::Model,
    coef: &[[[f64; 18]; 6]],
    dt: f64,
    m: &DMatrix<f64>,
    dst: &mut DMatrix<f64>,
) {
    let (p, n) = (model.dof, 3 * model.dof);
    let (ms, ds) = (m.as_slice(), dst.as_mut_slice());
    for (mc, out) in ms.chunks_exact(n).zip(ds.chunks_exact_mut(n)).take(p) {
        let (w, a) = (&mc[p..2 * p], &mc[2 * p..]);
        for ((v, &x), &y) in out[p..2 * p].iter_mut().zip(w).zip(a) {
            *v = fmadd(dt, y, x);
        }
        out[2 * p..].copy_from_slice(a);
    }
    for (joint, coef) in model.joints.iter().zip(coef) {
        let o = joint.offset;
        match joint.dof() {
            0 => {}
            1 => theta_rows::<1, 1>(ms, ds, n, o, p, coef),
            3 => theta_rows::<3, 1>(ms, ds, n, o, p, coef),
            6 => theta_rows::<6, 2>(ms, ds, n, o, p, coef),
            _ => unreachable!("joints have 1, 3 or 6 dof"),
        }
    }
}

/// Rows `θ_j = o..o+D` of [`f_times_theta_columns`] in each of the `p` columns, the `D` outputs
/// as lanes of `V = ⌈D/4⌉` registers (one fused step per source entry instead of `D`).
fn theta_rows<const D: usize, const V: usize>(
    ms: &[f64],
    ds: &mut [f64],
    n: usize,
    o: usize,
    p: usize,
    coef: &[[f64; 18]; 6],
) {
    // lanes[t][q] = coef[4q..4q + 4][t], zero past D.
    let mut lanes = [[F4::default(); V]; 18];
    for (t, lane) in lanes.iter_mut().enumerate().take(3 * D) {
        for (q, l) in lane.iter_mut().enumerate() {
            let mut v = [0.0; 4];
            for (e, ve) in v.iter_mut().enumerate() {
                if 4 * q + e < D {
                    *ve = coef[4 * q + e][t];
                }
            }
            *l = F4::new(v);
        }
    }
    for (mc, out) in ms.chunks_exact(n).zip(ds.chunks_exact_mut(n)).take(p) {
        let mut acc = [F4::default(); V];
        for k in 0..D {
            let (x, w, a) = (
                F4::splat(mc[o + k]),
                F4::splat(mc[p + o + k]),
                F4::splat(mc[2 * p + o + k]),
            );
            for q in 0..V {
                acc[q] = lanes[k][q].mul_add(x, acc[q]);
                acc[q] = lanes[D + k][q].mul_add(w, acc[q]);
                acc[q] = lanes[2 * D + k][q].mul_add(a, acc[q]);
            }
        }
        let mut rows = [0.0; 8];
        for (q, &v) in acc.iter().enumerate() {
            v.store(&mut rows[4 * q..]);
        }
        out[o..o + D].copy_from_slice(&rows[..D]);
    }
}

/// `P_rr ← E·P_rr·Eᵀ` in place for the rate blocks (`E = [[I, dt·I], [0, I]]` over ω, α):
/// `ωω += dt·(αω + ωα) + dt²·αα`, `αω += dt·αα`, `ωα += dt·αα`; symmetric input stays exactly
/// symmetric.
fn propagate_rate_blocks(P: &mut DMatrix<f64>, p: usize, dt: f64) {
    let n = 3 * p;
    let dt2 = dt * dt;
    let (_, rates) = P.as_mut_slice().split_at_mut(p * n);
    let (w_cols, a_cols) = rates.split_at_mut(p * n);
    for (wc, ac) in w_cols.chunks_exact_mut(n).zip(a_cols.chunks_exact_mut(n)) {
        let (ww, aw) = wc[p..].split_at_mut(p);
        let (wa, aa) = ac[p..].split_at_mut(p);
        for i in 0..p {
            ww[i] = fmadd(dt2, aa[i], fmadd(dt, aw[i] + wa[i], ww[i]));
            aw[i] = fmadd(dt, aa[i], aw[i]);
            wa[i] = fmadd(dt, aa[i], wa[i]);
        }
    }
}

/// `dst[:, o + r] = Σ_t coef[r][t]·src[:, c_t]` for `r < D` over the `T = 3D` source columns
/// `θ_j, ω_j, α_j` (offsets `o`, `p + o`, `2p + o`), eight rows at a time with the `D` outputs in
/// registers: one load of each source element per joint instead of one per output column.
fn block_columns<const D: usize, const T: usize>(
    dst: &mut DMatrix<f64>,
    src: &DMatrix<f64>,
    o: usize,
    p: usize,
    coef: &[[f64; 18]; 6],
) {
    let n = src.nrows();
    let s = src.as_slice();
    let source: [&[f64]; T] = std::array::from_fn(|t| {
        let c = (t / D) * p + o + t % D;
        &s[c * n..(c + 1) * n]
    });
    let out = &mut dst.as_mut_slice()[o * n..(o + D) * n];
    const R: usize = 8;
    let mut i = 0;
    while i + R <= n {
        let mut acc = [[0.0f64; R]; D];
        for (t, x) in source.iter().enumerate() {
            let x = &x[i..i + R];
            for (r, acc_r) in acc.iter_mut().enumerate() {
                let w = coef[r][t];
                for e in 0..R {
                    acc_r[e] = fmadd(w, x[e], acc_r[e]);
                }
            }
        }
        for (r, acc_r) in acc.iter().enumerate() {
            out[r * n + i..r * n + i + R].copy_from_slice(acc_r);
        }
        i += R;
    }
    for e in i..n {
        for r in 0..D {
            out[r * n + e] = (0..T).fold(0.0, |v, t| fmadd(coef[r][t], source[t][e], v));
        }
    }
}
