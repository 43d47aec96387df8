//! Prediction with the constant-acceleration model on the group (eqs. 6–8).

use nalgebra::DMatrix;

use super::linalg::{col, col_mut, fmadd};

use super::{Filter, FilterError};
use crate::lie::product::{adj_exp_neg, rjac};
use crate::lie::Mat6;

impl Filter {
    /// Propagates the state by `dt` seconds (eqs. 6–8): `μ⁻ = μ·Exp(Ω(μ))`,
    /// `P⁻ = F·P·Fᵀ + Φ(Ω)·Q·Φ(Ω)ᵀ`, with `F` built per joint block.
    pub fn predict(&mut self, dt: f64) -> Result<(), FilterError> {
        if !(dt.is_finite() && dt > 0.0) {
            return Err(FilterError::InvalidDt(dt));
        }
        let model = self.model.clone();
        let p = model.dof;
        // Ω_θ = ω·dt + α·dt²/2 per joint (eq. 6), and the blocks Ad(Exp(−Ω)), J_r(Ω) of eq. (8).
        for (j, joint) in model.joints.iter().enumerate() {
            let Some(kind) = joint.kind.factor() else {
                continue;
            };
            let (o, d) = (joint.offset, joint.dof());
            let mut tau = [0.0; 6];
            for k in 0..d {
                tau[k] = self.omega[o + k] * dt + 0.5 * self.alpha[o + k] * dt * dt;
                self.ws.step[o + k] = tau[k];
            }
            self.ws.ad[j] = adj_exp_neg(kind, &tau[..d]);
            self.ws.jr[j] = rjac(kind, &tau[..d]);
        }
        // P⁻ = F·P·Fᵀ: M = P·Fᵀ by block column operations, then the same on Mᵀ = F·P (P is
        // symmetric), since F·P·Fᵀ = (F·P)·Fᵀ = Mᵀ·Fᵀ.
        let (ad, jr) = (&self.ws.ad, &self.ws.jr);
        apply_f_columns(&model, ad, jr, dt, &self.P, &mut self.ws.nn);
        super::linalg::transpose_into(&self.ws.nn, &mut self.P);
        apply_f_columns(&model, ad, jr, dt, &self.P, &mut self.ws.nn);
        std::mem::swap(&mut self.P, &mut self.ws.nn);
        self.add_process_noise(dt);
        super::linalg::symmetrize(&mut self.P, 3 * p);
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
        Ok(())
    }

    /// Adds `Φ(Ω)·Q·Φ(Ω)ᵀ` with `Q` the white-jerk noise per dof and `Φ = diag(J_r(Ω), I, I)`.
    fn add_process_noise(&mut self, dt: f64) {
        let model = &self.model;
        let p = model.dof;
        let (dt2, dt3, dt4, dt5) = (dt * dt, dt.powi(3), dt.powi(4), dt.powi(5));
        for (j, joint) in model.joints.iter().enumerate() {
            let (o, d) = (joint.offset, joint.dof());
            let jr = &self.ws.jr[j];
            for r in 0..d {
                for c in 0..d {
                    let mut tt = 0.0;
                    for k in 0..d {
                        tt += jr[(r, k)] * jr[(c, k)] * self.jerk[o + k];
                    }
                    self.P[(o + r, o + c)] += tt * dt5 / 20.0;
                }
                for k in 0..d {
                    let qk = self.jerk[o + k];
                    let tw = jr[(r, k)] * qk * dt4 / 8.0;
                    let ta = jr[(r, k)] * qk * dt3 / 6.0;
                    self.P[(o + r, p + o + k)] += tw;
                    self.P[(p + o + k, o + r)] += tw;
                    self.P[(o + r, 2 * p + o + k)] += ta;
                    self.P[(2 * p + o + k, o + r)] += ta;
                }
            }
            for k in 0..d {
                let qk = self.jerk[o + k];
                let (w, a) = (p + o + k, 2 * p + o + k);
                self.P[(w, w)] += qk * dt3 / 3.0;
                self.P[(w, a)] += qk * dt2 / 2.0;
                self.P[(a, w)] += qk * dt2 / 2.0;
                self.P[(a, a)] += qk * dt;
            }
        }
    }
}

/// `dst = src·Fᵀ` for the block structure of eq. (8), as whole-column combinations: per joint,
/// `dst[:,θ] = src[:,θ]·Ad(Exp(−Ω))ᵀ + (dt·src[:,ω] + dt²/2·src[:,α])·J_r(Ω)ᵀ`,
/// `dst[:,ω] = src[:,ω] + dt·src[:,α]`, `dst[:,α] = src[:,α]`.
fn apply_f_columns(
    model: &crate::model::Model,
    ad: &[Mat6],
    jr: &[Mat6],
    dt: f64,
    src: &DMatrix<f64>,
    dst: &mut DMatrix<f64>,
) {
    let p = model.dof;
    let half_dt2 = 0.5 * dt * dt;
    for (j, joint) in model.joints.iter().enumerate() {
        let (o, d) = (joint.offset, joint.dof());
        if d == 0 {
            continue;
        }
        // coef[r][t]: weight of source column t (θ_j, then ω_j, then α_j) in output column θ_j[r].
        let (a, b) = (&ad[j], &jr[j]);
        let mut coef = [[0.0; 18]; 6];
        for (r, row) in coef.iter_mut().enumerate().take(d) {
            for k in 0..d {
                row[k] = a[(r, k)];
                row[d + k] = b[(r, k)] * dt;
                row[2 * d + k] = b[(r, k)] * half_dt2;
            }
        }
        match d {
            1 => block_columns::<1, 3>(dst, src, o, p, &coef),
            3 => block_columns::<3, 9>(dst, src, o, p, &coef),
            6 => block_columns::<6, 18>(dst, src, o, p, &coef),
            _ => unreachable!("joints have 1, 3 or 6 dof"),
        }
        for r in 0..d {
            let (w, a) = (p + o + r, 2 * p + o + r);
            let (sw, sa) = (col(src, w), col(src, a));
            for ((v, x), y) in col_mut(dst, w).iter_mut().zip(sw).zip(sa) {
                *v = fmadd(dt, *y, *x);
            }
            col_mut(dst, 2 * p + o + r).copy_from_slice(col(src, 2 * p + o + r));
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
