//! The UKF marker update (the paper's third filter): sigma points `μ ⊕ ±√(n+κ)·Lₖ` through
//! forward kinematics, weights `1/(2(n+κ))`, plus the centre `μ` with weight `κ/(n+κ)` when
//! `ukf_kappa` = κ > 0 (Julier's unscented transform, `2n + 1` points as in the paper); κ = 0 is
//! the spherical cubature set (`2n` points, equal weights `1/2n`). Same gate, same tail as the
//! EKF and the same covariance reset. It is a reference baseline, not a production path: it
//! costs `2n (+1)` forward kinematics per frame and allocates a few small buffers per frame.

use nalgebra::{Matrix3, Vector3};

use super::linalg::cholesky_in_place;
use super::{Filter, FilterError, MarkerStatus};
use crate::kinematics::{forward_kinematics, marker_positions};
use crate::lie::Element;

impl Filter {
    pub(super) fn update_markers_ukf(&mut self, z: &[f64]) -> Result<usize, FilterError> {
        let model = self.model.clone();
        let (m, n) = (model.markers.len(), self.P.nrows());
        let kappa = self.config.ukf_kappa;
        let scale = (n as f64 + kappa).sqrt();
        let w = 0.5 / (n as f64 + kappa);
        // The centre point (column 2n of Z) and its weight, when κ > 0.
        let w0 = kappa / (n as f64 + kappa);
        let cols = if kappa > 0.0 { 2 * n + 1 } else { 2 * n };
        // Sigma points from L = chol(P) (in nn).
        self.ukf_ws.L.copy_from(&self.P);
        if !cholesky_in_place(&mut self.ukf_ws.L, n) {
            return Err(FilterError::NotPositiveDefinite);
        }
        let mut qs: Vec<Element> = self.q.clone();
        let mut mean = vec![Vector3::zeros(); m];
        for s in 0..2 * n {
            let (k, sign) = (s / 2, if s % 2 == 0 { 1.0 } else { -1.0 });
            qs.copy_from_slice(&self.q);
            for (j, joint) in model.joints.iter().enumerate() {
                let (o, d) = (joint.offset, joint.dof());
                if d == 0 {
                    continue;
                }
                let mut tau = [0.0; 6];
                for (e, t) in tau.iter_mut().enumerate().take(d) {
                    *t = sign * scale * self.ukf_ws.L[(o + e, k)];
                }
                qs[j].rplus_mut(&tau[..d]);
            }
            forward_kinematics(&model, &mut self.data, &qs);
            marker_positions(&model, &mut self.data);
            for (i, mi) in mean.iter_mut().enumerate() {
                let pm = self.data.marker_world[i];
                self.ukf_ws
                    .Z
                    .fixed_view_mut::<3, 1>(3 * i, s)
                    .copy_from(&pm);
                *mi += pm * w;
            }
        }
        if cols > 2 * n {
            forward_kinematics(&model, &mut self.data, &self.q);
            marker_positions(&model, &mut self.data);
            for (i, mi) in mean.iter_mut().enumerate() {
                let pm = self.data.marker_world[i];
                self.ukf_ws
                    .Z
                    .fixed_view_mut::<3, 1>(3 * i, 2 * n)
                    .copy_from(&pm);
                *mi += pm * w0;
            }
        }
        // Weight of column c of Z.
        let wc = |c: usize| if c < 2 * n { w } else { w0 };
        for s in 0..cols {
            for (i, mi) in mean.iter().enumerate() {
                let c = self.ukf_ws.Z.fixed_view::<3, 1>(3 * i, s) - mi;
                self.ukf_ws.Z.fixed_view_mut::<3, 1>(3 * i, s).copy_from(&c);
            }
        }
        for (i, mi) in mean.iter().enumerate() {
            self.data.marker_world[i] = *mi;
        }
        let used = self.gate_markers(z, |f, i| {
            let mut s = Matrix3::identity() * f.marker_var_of(i);
            for c in 0..cols {
                let d = f.ukf_ws.Z.fixed_view::<3, 1>(3 * i, c);
                s += d * d.transpose() * wc(c);
            }
            s
        });
        // The UKF baseline has no post-fit test: its suspects are used (rules 1–3 still apply).
        let mut used = used;
        for i in 0..m {
            if self.screen.suspect[i] {
                self.stats.status[i] = MarkerStatus::Used;
                used += 1;
            }
        }
        self.stage_adaptation();
        if used == 0 {
            return Ok(0);
        }
        // Used rows: S = Σw·ZZᵀ + R, W = Cov(z, x) = Σw·Z·δᵀ with δ = ±√(n+κ)·Lₖ (the centre
        // has δ = 0), residual z − z̄.
        let rows: Vec<usize> = (0..m)
            .filter(|&i| self.stats.status[i] == MarkerStatus::Used)
            .flat_map(|i| 3 * i..3 * i + 3)
            .collect();
        let r = rows.len();
        let sigma2: Vec<f64> = (0..m).map(|i| self.marker_var_of(i)).collect();
        let (ws, y) = (&mut self.ukf_ws, &self.marker_ws.y);
        for (a, &ra) in rows.iter().enumerate() {
            ws.y[a] = y[ra];
            for (b, &rb) in rows.iter().enumerate() {
                let mut acc = 0.0;
                for c in 0..2 * n {
                    acc += ws.Z[(ra, c)] * ws.Z[(rb, c)];
                }
                let centre = if cols > 2 * n {
                    w0 * ws.Z[(ra, 2 * n)] * ws.Z[(rb, 2 * n)]
                } else {
                    0.0
                };
                ws.S[(a, b)] = acc * w + centre + if a == b { sigma2[ra / 3] } else { 0.0 };
            }
            for x in 0..n {
                let mut acc = 0.0;
                for k in 0..n {
                    acc += (ws.Z[(ra, 2 * k)] - ws.Z[(ra, 2 * k + 1)]) * scale * ws.L[(x, k)];
                }
                ws.W[(a, x)] = acc * w;
            }
        }
        self.finish_update(r)?;
        Ok(used)
    }
}
