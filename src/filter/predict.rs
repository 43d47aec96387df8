//! Prediction with the constant-acceleration model on the group (eqs. 6–8).

use nalgebra::DMatrix;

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
        // P⁻ = F·(F·P)ᵀ: two block row operations, each followed by a transpose.
        for _ in 0..2 {
            apply_f_rows(
                &model,
                &self.ws.ad,
                &self.ws.jr,
                dt,
                &self.P,
                &mut self.ws.nn,
            );
            self.ws.nn.transpose_to(&mut self.P);
        }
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

/// `dst = F·src` for the block structure of eq. (8): per joint,
/// `θ' = Ad(Exp(−Ω))·θ + J_r(Ω)·dt·ω + J_r(Ω)·dt²/2·α`, `ω' = ω + dt·α`, `α' = α`.
fn apply_f_rows(
    model: &crate::model::Model,
    ad: &[Mat6],
    jr: &[Mat6],
    dt: f64,
    src: &DMatrix<f64>,
    dst: &mut DMatrix<f64>,
) {
    let p = model.dof;
    let n = 3 * p;
    let half_dt2 = 0.5 * dt * dt;
    let s_all = src.as_slice();
    let d_all = dst.as_mut_slice();
    for c in 0..n {
        let s = &s_all[c * n..(c + 1) * n];
        let d_col = &mut d_all[c * n..(c + 1) * n];
        for (j, joint) in model.joints.iter().enumerate() {
            let (o, d) = (joint.offset, joint.dof());
            if d == 0 {
                continue;
            }
            let (a, b) = (&ad[j], &jr[j]);
            for r in 0..d {
                let mut acc = 0.0;
                for k in 0..d {
                    acc += a[(r, k)] * s[o + k]
                        + b[(r, k)] * (dt * s[p + o + k] + half_dt2 * s[2 * p + o + k]);
                }
                d_col[o + r] = acc;
                d_col[p + o + r] = s[p + o + r] + dt * s[2 * p + o + r];
                d_col[2 * p + o + r] = s[2 * p + o + r];
            }
        }
    }
}
