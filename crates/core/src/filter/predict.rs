//! Prediction with the constant-acceleration model on the group (eqs. 6–8).

use nalgebra::{DMatrix, SMatrix};

use super::linalg::add_product_nt_slices;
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
        let heading = self.heading_variance(); // heading.rs (H3)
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
            for (k, t) in tau.iter_mut().enumerate().take(d) {
                *t = self.omega[o + k] * dt + 0.5 * self.alpha[o + k] * dt * dt;
                self.predict_ws.Omega[o + k] = *t;
            }
            let mut ad = adj_exp_neg(kind, &tau[..d]);
            self.predict_ws.Jr[j] = rjac(kind, &tau[..d]);
            if self.reset_pending {
                // F·J_r(ν): the last update's covariance reset (eq. 12) rides on this product.
                ad = super::reset::block_product(&ad, &self.J_reset[j], d);
            }
            self.predict_ws.F_theta[j] = theta_row_blocks(&ad, &self.predict_ws.Jr[j], dt);
        }
        self.reset_pending = false;
        for (s, i) in self.predict_ws.sqrt_diag.iter_mut().zip(0..3 * p) {
            *s = self.P[(i, i)].max(0.0).sqrt();
        }
        // P⁻ = F·P·Fᵀ by blocks, with F = [[A, B, C, 0], [0, I, dt·I, 0], [0, 0, I, 0],
        // [0, 0, 0, I]] over (θ, ω, α, b): M = P·Fᵀ[:, θ] (n×p, column operations), P⁻[:, θ] =
        // F·M (row operations per column), P⁻_rr = E·P_rr·Eᵀ entry-wise (r = ω, α, b; exactly
        // symmetric), P⁻_θr = (P⁻_rθ)ᵀ.
        let n = self.P.nrows();
        let coef = &self.predict_ws.F_theta;
        theta_columns_times_ft(&model, coef, &self.P, &mut self.predict_ws.PFt);
        propagate_rate_blocks(&mut self.P, p, dt);
        f_times_theta_columns(&model, coef, dt, &self.predict_ws.PFt, &mut self.P);
        super::linalg::copy_block_transposed_tiled(&mut self.P, p, 0, n - p, p);
        super::linalg::symmetrize(&mut self.P, p);
        self.add_process_noise(dt, self.adapt.jerk_factor());
        let kappa = self.predict_cancellation(dt);
        self.pd.raise(kappa);
        // Mean: θ ← θ·Exp(Ω), ω ← ω + α·dt.
        for (j, joint) in model.joints.iter().enumerate() {
            if joint.dof() > 0 {
                let (o, d) = (joint.offset, joint.dof());
                self.q[j].rplus_mut(&self.predict_ws.Omega.as_slice()[o..o + d]);
            }
        }
        for i in 0..p {
            self.omega[i] += self.alpha[i] * dt;
        }
        self.heading_floor(heading);
        self.adapt.predicted(dt);
        Ok(())
    }

    /// The conditioning indicator of the prediction (`transaction.rs`): the largest cancellation
    /// of a diagonal entry of `F·P·Fᵀ`, `(Σ_k |F_ik|·√P_kk)² / P⁻_ii` (≥ 1 up to the process
    /// noise), from the `√P_kk` before the prediction. O(Σ d²).
    fn predict_cancellation(&self, dt: f64) -> f64 {
        let p = self.model.dof;
        let s = self.predict_ws.sqrt_diag.as_slice();
        let mut worst = 0.0f64;
        let mut raise = |bound: f64, now: f64| {
            let k = bound * bound / now;
            super::transaction::raise_to(&mut worst, k);
        };
        for (j, joint) in self.model.joints.iter().enumerate() {
            if joint.kind.factor().is_none() {
                continue;
            }
            let (o, d) = (joint.offset, joint.dof());
            let f = &self.predict_ws.F_theta[j];
            for r in 0..d {
                let mut b = 0.0;
                for k in 0..d {
                    b += f[0][(r, k)].abs() * s[o + k]
                        + f[1][(r, k)].abs() * s[p + o + k]
                        + f[2][(r, k)].abs() * s[2 * p + o + k];
                }
                raise(b, self.P[(o + r, o + r)]);
            }
        }
        for i in 0..p {
            raise(s[p + i] + dt * s[2 * p + i], self.P[(p + i, p + i)]);
        }
        worst
    }

    /// Adds `Φ(Ω)·Q·Φ(Ω)ᵀ` with `Q` the white-jerk noise per dof (times `scale`) and
    /// `Φ = diag(J_r(Ω), I, I)`, and the bias random walk `Q_b = gyro_bias_walk²·dt·I`.
    fn add_process_noise(&mut self, dt: f64, scale: f64) {
        let model = &self.model;
        let (p, n) = (model.dof, self.P.nrows());
        let qb = self.config.gyro_bias_walk.powi(2) * dt;
        for i in 3 * p..n {
            self.P[(i, i)] += qb;
        }
        let (dt2, dt3, dt4, dt5) = (dt * dt, dt.powi(3), dt.powi(4), dt.powi(5));
        let ps = self.P.as_mut_slice();
        for (j, joint) in model.joints.iter().enumerate() {
            let (o, d) = (joint.offset, joint.dof());
            let jr = &self.predict_ws.Jr[j];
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

/// The θ rows of `F` of eq. (8) for one joint, as the blocks over its sources θ_j, ω_j, α_j:
/// `[A_j, dt·J_r(Ω), dt²/2·J_r(Ω)]` (leading `d×d` of each).
fn theta_row_blocks(ad: &Mat6, jr: &Mat6, dt: f64) -> [Mat6; 3] {
    [*ad, jr * dt, jr * (0.5 * dt * dt)]
}

/// `dst = (src·Fᵀ)[:, θ]` (`n×p`) by joints: `dst[:,θ_j] = src[:,θ_j]·A_jᵀ + src[:,ω_j]·(dt·J_r)ᵀ
/// + src[:,α_j]·(dt²/2·J_r)ᵀ`, three `C += A·Bᵀ` products with `B` the `d×d` blocks.
fn theta_columns_times_ft(
    model: &crate::model::Model,
    blocks: &[[Mat6; 3]],
    src: &DMatrix<f64>,
    dst: &mut DMatrix<f64>,
) {
    let (p, n) = (model.dof, src.nrows());
    let (s, ldd) = (src.as_slice(), dst.nrows());
    for (joint, f) in model.joints.iter().zip(blocks) {
        let (o, d) = (joint.offset, joint.dof());
        if d == 0 {
            continue;
        }
        let out = &mut dst.as_mut_slice()[o * ldd..];
        out[..d * ldd].fill(0.0);
        for (b, fb) in f.iter().enumerate() {
            let a = &s[(b * p + o) * n..];
            add_product_nt_slices(out, ldd, n, d, 1.0, (a, n), (fb.as_slice(), 6), d);
        }
    }
}

/// `dst[:, θ] = F·m` column by column (`m` is `n×p`): θ_j rows `A_j·m_θj + dt·J_r·m_ωj +
/// dt²/2·J_r·m_αj`, ω rows `m_ω + dt·m_α`, α rows `m_α`, bias rows `m_b`.
fn f_times_theta_columns(
    model: &crate::model::Model,
    blocks: &[[Mat6; 3]],
    dt: f64,
    m: &DMatrix<f64>,
    dst: &mut DMatrix<f64>,
) {
    let p = model.dof;
    for c in 0..p {
        let mut out = dst.column_mut(c);
        let mc = m.column(c);
        let (w, a) = (mc.rows(p, p), mc.rows(2 * p, p));
        out.rows_mut(p, p).copy_from(&w);
        out.rows_mut(p, p).axpy(dt, &a, 1.0);
        out.rows_mut(2 * p, p).copy_from(&a);
        let nb = mc.nrows() - 3 * p;
        out.rows_mut(3 * p, nb).copy_from(&mc.rows(3 * p, nb));
    }
    for (joint, f) in model.joints.iter().zip(blocks) {
        let o = joint.offset;
        match joint.dof() {
            0 => {}
            1 => theta_rows::<1>(m, dst, o, p, f),
            3 => theta_rows::<3>(m, dst, o, p, f),
            6 => theta_rows::<6>(m, dst, o, p, f),
            _ => unreachable!("joints have 1, 3 or 6 dof"),
        }
    }
}

/// Rows `θ_j = o..o+D` of [`f_times_theta_columns`] in each of the `p` columns (fixed-size
/// products of the `D×D` blocks).
fn theta_rows<const D: usize>(
    m: &DMatrix<f64>,
    dst: &mut DMatrix<f64>,
    o: usize,
    p: usize,
    f: &[Mat6; 3],
) {
    let f: [SMatrix<f64, D, D>; 3] = std::array::from_fn(|s| f[s].fixed_view::<D, D>(0, 0).into());
    for c in 0..p {
        let v = f[0] * m.fixed_view::<D, 1>(o, c)
            + f[1] * m.fixed_view::<D, 1>(p + o, c)
            + f[2] * m.fixed_view::<D, 1>(2 * p + o, c);
        dst.fixed_view_mut::<D, 1>(o, c).copy_from(&v);
    }
}

/// `P_rr ← E·P_rr·Eᵀ` in place for the rate blocks (`E = [[I, dt·I, 0], [0, I, 0], [0, 0, I]]`
/// over ω, α, b): `ωω += dt·(αω + ωα) + dt²·αα`, `αω += dt·αα`, `ωα += dt·αα`, `bω += dt·bα`,
/// `ωb += dt·αb` (`bb`, `αb` unchanged); symmetric input stays exactly symmetric.
fn propagate_rate_blocks(P: &mut DMatrix<f64>, p: usize, dt: f64) {
    let n = P.nrows();
    let dt2 = dt * dt;
    let (_, rates) = P.as_mut_slice().split_at_mut(p * n);
    let (w_cols, rest) = rates.split_at_mut(p * n);
    let (a_cols, b_cols) = rest.split_at_mut(p * n);
    for (wc, ac) in w_cols.chunks_exact_mut(n).zip(a_cols.chunks_exact_mut(n)) {
        let (ww, aw) = wc[p..3 * p].split_at_mut(p);
        let (wa, aa) = ac[p..3 * p].split_at_mut(p);
        for i in 0..p {
            ww[i] += dt * (aw[i] + wa[i]) + dt2 * aa[i];
            aw[i] += dt * aa[i];
            wa[i] += dt * aa[i];
        }
        for (bw, ba) in wc[3 * p..].iter_mut().zip(&ac[3 * p..]) {
            *bw += dt * ba;
        }
    }
    for bc in b_cols.chunks_exact_mut(n) {
        let (w, a) = bc[p..3 * p].split_at_mut(p);
        for (wi, ai) in w.iter_mut().zip(a.iter()) {
            *wi += dt * ai;
        }
    }
}
