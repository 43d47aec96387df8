//! IMU update (gyroscope + accelerometer, eqs. 9–12) and the shared square-root tail of the
//! general (non-position-only) update.

use super::linalg::{cholesky_in_place, solve_lower_in_place, symmetrize};
use super::{Filter, FilterError};
use crate::kinematics::{forward_kinematics, forward_velocities, imu_jacobians, imu_predictions};

impl Filter {
    /// Updates with one sample of every IMU: `gyro` and `accel` hold `3·imus` values each
    /// (sensor frame, rad/s and m/s²), in model IMU order. An IMU with any NaN in either triple is
    /// skipped (dropout); an infinite value is an error. Returns the number of IMUs used.
    pub fn update_imu(&mut self, gyro: &[f64], accel: &[f64]) -> Result<usize, FilterError> {
        let k = self.model.imus.len();
        if gyro.len() != 3 * k {
            return Err(FilterError::SizeMismatch {
                what: "gyroscope samples",
                expected: 3 * k,
                got: gyro.len(),
            });
        }
        if accel.len() != 3 * k {
            return Err(FilterError::SizeMismatch {
                what: "accelerometer samples",
                expected: 3 * k,
                got: accel.len(),
            });
        }
        if gyro.iter().chain(accel).any(|v| v.is_infinite()) {
            return Err(FilterError::NonFinite {
                what: "IMU samples",
            });
        }
        let model = self.model.clone();
        let n = 3 * model.dof;
        let g = self.config.gravity;
        forward_kinematics(&model, &mut self.data, &self.q);
        forward_velocities(
            &model,
            &mut self.data,
            &self.q,
            self.omega.as_slice(),
            self.alpha.as_slice(),
        );
        imu_predictions(&model, &mut self.data, &g);
        imu_jacobians(&model, &mut self.data, &g);
        let (sg, sa) = (self.config.gyro_std.powi(2), self.config.accel_std.powi(2));
        let mut r = 0;
        let mut used = 0;
        for i in 0..k {
            let (gi, ai) = (&gyro[3 * i..3 * i + 3], &accel[3 * i..3 * i + 3]);
            if gi.iter().chain(ai).any(|v| v.is_nan()) {
                continue;
            }
            used += 1;
            for e in 0..6 {
                let (meas, pred, var) = if e < 3 {
                    (gi[e], self.data.gyro[i][e], sg)
                } else {
                    (ai[e - 3], self.data.accel[i][e - 3], sa)
                };
                self.ws.yg[r] = meas - pred;
                self.ws.rg[r] = var;
                for c in 0..n {
                    self.ws.HgT[(c, r)] = self.data.imu_jac[(6 * i + e, c)];
                }
                r += 1;
            }
        }
        if r == 0 {
            return Ok(0);
        }
        // P·Hᵀ = Pᵀ·Hᵀ (n×r); S = H·(P·Hᵀ) + R; W = H·P = (P·Hᵀ)ᵀ.
        let ws = &mut self.ws;
        ws.PHt
            .columns_mut(0, r)
            .gemm_tr(1.0, &self.P, &ws.HgT.columns(0, r), 0.0);
        ws.S.view_mut((0, 0), (r, r)).gemm_tr(
            1.0,
            &ws.HgT.columns(0, r),
            &ws.PHt.columns(0, r),
            0.0,
        );
        ws.PHt.columns(0, r).transpose_to(&mut ws.W.rows_mut(0, r));
        for a in 0..r {
            ws.S[(a, a)] += ws.rg[a];
        }
        self.imu_nis = self.finish_update(r)?;
        Ok(used)
    }

    /// Tail of a general update: expects `S` (r×r innovation covariance), `W = Cov(z, x)` (rows
    /// `0..r`, `= H·P` for an EKF) and the residual `yg[0..r]`. With `S = Ls·Lsᵀ`:
    /// `W ← Ls⁻¹·W`, `P ← P − WᵀW`, `ν = Wᵀ·Ls⁻¹·y`, then the correction (eq. 12).
    /// Returns the NIS `yᵀS⁻¹y`. On failure nothing has changed.
    pub(super) fn finish_update(&mut self, r: usize) -> Result<f64, FilterError> {
        let n = 3 * self.model.dof;
        let ws = &mut self.ws;
        if !cholesky_in_place(&mut ws.S, r) {
            return Err(FilterError::NotPositiveDefinite);
        }
        solve_lower_in_place(&ws.S, &mut ws.W, r, n);
        let mut nis = 0.0;
        for i in 0..r {
            let mut s = ws.yg[i];
            for kk in 0..i {
                s -= ws.S[(i, kk)] * ws.yg[kk];
            }
            ws.yg[i] = s / ws.S[(i, i)];
            nis += ws.yg[i] * ws.yg[i];
        }
        ws.nu.gemv_tr(1.0, &ws.W.rows(0, r), &ws.yg.rows(0, r), 0.0);
        self.P
            .gemm_tr(-1.0, &ws.W.rows(0, r), &ws.W.rows(0, r), 1.0);
        symmetrize(&mut self.P, n);
        self.apply_correction();
        Ok(nis)
    }
}
