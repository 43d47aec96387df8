//! IMU update (gyroscope + accelerometer, eqs. 9–12) and the shared square-root tail of the
//! general (non-position-only) update.

use nalgebra::{
    DMatrixView, DMatrixViewMut, Dyn, Matrix, Matrix6, RawStorage, RowVector6, Vector6,
};

use super::linalg::{
    add_columns_times_rows6, add_columns_times_rows6_slices, add_gram_lower, add_product_nt_slices,
    cholesky_in_place, mirror_lower, solve_lower_in_place, symmetrize,
};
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
        let (gb, ab) = (self.config.max_abs_rate, self.config.max_abs_accel);
        if gyro.iter().any(|v| v.abs() > gb) {
            return Err(FilterError::OutOfRange {
                what: "gyroscope samples",
                bound: gb,
            });
        }
        if accel.iter().any(|v| v.abs() > ab) {
            return Err(FilterError::OutOfRange {
                what: "accelerometer samples",
                bound: ab,
            });
        }
        self.transaction(|f| f.update_imu_inner(gyro, accel))
    }

    fn update_imu_inner(&mut self, gyro: &[f64], accel: &[f64]) -> Result<usize, FilterError> {
        let k = self.model.imus.len();
        let model = self.model.clone();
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
        // Sequential processing, one IMU (6 rows) at a time at the same linearisation point: exact
        // for independent noises (the block Cholesky of the stacked S). Each IMU's gain touches
        // only its path columns when forming P·Hᵀ; the rank-6 downdates of P are applied
        // together, one symmetric rank-6·used product (one pass over P) at the end.
        self.save_heading_block(); // the base block of P before the update (heading.rs, H1)
        self.nu.fill(0.0);
        let mut nis = 0.0;
        let (mut used, mut pending) = (0, 0);
        for i in 0..k {
            let (gi, ai) = (&gyro[3 * i..3 * i + 3], &accel[3 * i..3 * i + 3]);
            if gi.iter().chain(ai).any(|v| v.is_nan()) {
                continue;
            }
            used += 1;
            // On failure the transaction restores P (nothing has been written to it yet).
            nis += self.imu_gain(i, pending, gi, ai, sg, sa)?;
            pending += 1;
            if pending == self.imu_ws.batch {
                self.downdate_imus(pending);
                pending = 0;
            }
        }
        if used == 0 {
            return Ok(0);
        }
        self.downdate_imus(pending);
        let heading = self.heading_consider(); // heading.rs: Schmidt update of the heading (H1)
        if self.reset_pending {
            // The correction was solved in the coordinates of the un-reset P: ν = J·ν̃.
            let nu = self.nu.as_mut_slice();
            super::reset::to_reset_coordinates(nu, &model, &self.J_reset);
        }
        self.apply_correction();
        self.heading_reset(heading); // (H2)
        self.imu_nis = nis;
        Ok(used)
    }

    /// One IMU's gain into columns `6·slot..6·slot+6` of `imu_ws.V`, with P = the stored P less
    /// the `slot` pending downdates `V_<·V_<ᵀ` before it: `PHᵀ = P[:, cols]·Hᵀ − V_<·(H·V_<)ᵀ`
    /// over the IMU's path columns, `S = H·PHᵀ + R = Ls·Lsᵀ`, `V = PHᵀ·Ls⁻ᵀ`,
    /// `w = Ls⁻¹·(y − H·ν)`, `ν += V·w`. Returns `‖w‖²`.
    fn imu_gain(
        &mut self,
        i: usize,
        slot: usize,
        gi: &[f64],
        ai: &[f64],
        sg: f64,
        sa: f64,
    ) -> Result<f64, FilterError> {
        let (model, p, n) = (&self.model, self.model.dof, self.P.nrows());
        let ws = &mut self.imu_ws;
        let H = &self.data.imu_jac;
        // The IMU's state columns: θ, ω of the joints on its path, its own bias columns (with
        // bias state), α of the path (last: the gyroscope rows are zero there).
        let path = &model.path_columns[model.imus[i].link];
        let nb = if n > 3 * p { 3 } else { 0 };
        ws.cols.clear();
        ws.cols
            .extend((0..2).flat_map(|b| path.iter().map(move |c| b * p + c)));
        ws.cols.extend(3 * p + 3 * i..3 * p + 3 * i + nb);
        ws.cols.extend(path.iter().map(|c| 2 * p + c));
        let cols = &ws.cols;
        // H_i's six rows over its path columns, step-major (hi[6t + e] = H[6i + e, cols[t]]).
        let k = cols.len();
        let (hs, hr) = (H.as_slice(), H.nrows());
        for (t, &c) in cols.iter().enumerate() {
            if c >= 3 * p {
                super::bias::gyro_bias_rows(c - 3 * p - 3 * i, &mut ws.H[6 * t..6 * t + 6]);
            } else {
                ws.H[6 * t..6 * t + 6].copy_from_slice(&hs[c * hr + 6 * i..c * hr + 6 * i + 6]);
            }
        }
        if self.reset_pending {
            // H̃ = H·J on the θ columns (the first of `cols`, joint by joint along the path).
            let mut t = 0;
            for &j in &self.model.link_path[self.model.imus[i].link] {
                let d = self.model.joints[j].dof();
                if d >= 3 {
                    super::reset::right_multiply_rows6(&mut ws.H[6 * t..], &self.J_reset[j], d);
                }
                t += d;
            }
        }
        // P·Hᵀ = P[:, cols]·H_iᵀ (P is symmetric between batches; the gyroscope rows are zero on
        // the α columns, the last `path` of `cols`), less the pending downdates:
        // PHᵀ −= V_<·Dᵀ with D = H_i·V_<[cols, :] (6 × 6·slot), V_< the earlier gains of the batch.
        let (done, u) = ws.V.as_mut_slice().split_at_mut(6 * slot * n);
        let u = &mut u[..6 * n];
        u.fill(0.0);
        let alpha_from = k - path.len();
        add_columns_times_rows6(&self.P, n, cols, &ws.H[..6 * k], alpha_from, u);
        if slot > 0 {
            // Dᵀ = V_<ᵀ[:, cols]·H_iᵀ from the rows of V kept as columns of Vᵀ (contiguous).
            let (m, ld) = (6 * slot, ws.Vt.nrows());
            let dt = &mut ws.Dt[..6 * m];
            dt.fill(0.0);
            add_columns_times_rows6_slices(
                (ws.Vt.as_slice(), ld),
                m,
                cols,
                &ws.H[..6 * k],
                alpha_from,
                (dt, m),
            );
            let d = &mut ws.D[..6 * m];
            for (f, column) in d.chunks_exact_mut(6).enumerate() {
                for (e, v) in column.iter_mut().enumerate() {
                    *v = dt[e * m + f];
                }
            }
            add_product_nt_slices(u, n, n, 6, -1.0, (done, n), (d, 6), m);
        }
        // S = H_i·(P·Hᵀ) + R over the path rows of P·Hᵀ.
        let mut S = path_product(&ws.H, cols, &DMatrixView::from_slice(u, n, 6));
        let mut u = DMatrixViewMut::from_slice(u, n, 6);
        let mut hnu = Vector6::<f64>::zeros();
        for (t, &c) in cols.iter().enumerate() {
            hnu += Vector6::from_column_slice(&ws.H[6 * t..6 * t + 6]) * self.nu[c];
        }
        let mut y = Vector6::<f64>::zeros();
        for e in 0..6 {
            let (meas, pred, var) = if e < 3 {
                let bias = if nb > 0 {
                    self.gyro_bias[3 * i + e]
                } else {
                    0.0
                };
                (gi[e], self.data.gyro[i][e] + bias, sg)
            } else {
                (ai[e - 3], self.data.accel[i][e - 3], sa)
            };
            S[(e, e)] += var;
            y[e] = meas - pred - hnu[e];
        }
        // The conditioning indicator tr(R^-½·H·P·Hᵀ·R^-½) ≥ λ_max, summed over the IMUs
        // (`transaction.rs`).
        let gain = (0..3)
            .map(|e| (S[(e, e)] - sg) / sg + (S[(e + 3, e + 3)] - sa) / sa)
            .sum::<f64>();
        self.pd.risk = if self.pd.risk.is_nan() {
            f64::NAN
        } else {
            self.pd.risk + gain
        };
        let Some(chol) = S.cholesky() else {
            return Err(FilterError::NotPositiveDefinite);
        };
        let ls = chol.l();
        let w = ls.solve_lower_triangular(&y).unwrap_or_else(Vector6::zeros);
        // U ← U·Ls⁻ᵀ column by column, then ν += U·w.
        for e in 0..6 {
            let (left, mut right) = u.columns_range_pair_mut(0..e, e);
            for f in 0..e {
                right.axpy(-ls[(e, f)], &left.column(f), 1.0);
            }
            right /= ls[(e, e)];
        }
        self.nu.gemv(1.0, &u, &w, 1.0);
        // Vᵀ keeps this IMU's gain as six rows, for the next IMUs' D (contiguous per state column).
        let (vt, ld) = (ws.Vt.as_mut_slice(), 6 * ws.batch);
        for (r, row) in vt.chunks_exact_mut(ld).enumerate() {
            for (e, x) in row[6 * slot..6 * slot + 6].iter_mut().enumerate() {
                *x = u[(r, e)];
            }
        }
        Ok(w.norm_squared())
    }

    /// `P −= V·Vᵀ` over the first `6·imus` columns of `imu_ws.V` (on the lower triangle,
    /// mirrored).
    fn downdate_imus(&mut self, imus: usize) {
        if imus == 0 {
            return;
        }
        let n = self.P.nrows();
        add_gram_lower(&mut self.P, n, -1.0, &self.imu_ws.V, 6 * imus);
        mirror_lower(&mut self.P, n);
    }

    /// Tail of a general update: expects `S` (r×r innovation covariance), `W = Cov(z, x)` (rows
    /// `0..r`, `= H·P` for an EKF) and the residual `yg[0..r]`. With `S = Ls·Lsᵀ`:
    /// `W ← Ls⁻¹·W`, `P ← P − WᵀW`, `ν = Wᵀ·Ls⁻¹·y`, then the correction (eq. 12).
    /// Returns the NIS `yᵀS⁻¹y`. On failure nothing has changed.
    pub(super) fn finish_update(&mut self, r: usize) -> Result<f64, FilterError> {
        let n = self.P.nrows();
        let ws = &mut self.ukf_ws;
        if !cholesky_in_place(&mut ws.S, r) {
            return Err(FilterError::NotPositiveDefinite);
        }
        solve_lower_in_place(&ws.S, &mut ws.W, r, n);
        ws.S.view((0, 0), (r, r))
            .solve_lower_triangular_mut(&mut ws.y.rows_mut(0, r));
        let nis = ws.y.rows(0, r).norm_squared();
        self.nu
            .gemv_tr(1.0, &ws.W.rows(0, r), &ws.y.rows(0, r), 0.0);
        self.P
            .gemm_tr(-1.0, &ws.W.rows(0, r), &ws.W.rows(0, r), 1.0);
        symmetrize(&mut self.P, n);
        self.apply_correction();
        Ok(nis)
    }
}

/// At most this many IMUs' rank-6 downdates of P are applied together (one rank-`6·IMU_BATCH`
/// product and one mirror per batch). Each pending gain costs the later IMUs of its batch an
/// `n×6×6` correction, each batch a pass over P: 4–5 is fastest for 15 IMUs on n = 231 (2 is
/// 8 % slower, 15 10 %; docs/imu.md).
pub(super) const IMU_BATCH: usize = 5;

/// `H_i·X[cols, :]` (6×6) for `h[6t + e] = H_i[e, cols[t]]` and the six columns of `x` (`n` rows
/// each), as a sum of outer products over the path columns (36 independent accumulators).
fn path_product<S: RawStorage<f64, Dyn, Dyn>>(
    h: &[f64],
    cols: &[usize],
    x: &Matrix<f64, Dyn, Dyn, S>,
) -> Matrix6<f64> {
    let mut m = Matrix6::zeros();
    for (t, &c) in cols.iter().enumerate() {
        let ht = Vector6::from_column_slice(&h[6 * t..6 * t + 6]);
        m += ht * RowVector6::from_fn(|_, f| x[(c, f)]);
    }
    m
}

#[cfg(test)]
mod tests {
    use std::sync::Arc;

    use nalgebra::{DMatrix, DVector};

    use super::super::{Filter, FilterConfig};
    use crate::kinematics::{
        forward_kinematics, forward_velocities, imu_jacobians, imu_predictions, Data,
    };

    /// The batched, path-column update equals the dense textbook update `K = P·Hᵀ·S⁻¹`,
    /// `ν = K·y`, `P⁺ = P − K·S·Kᵀ` over the used rows, with dropouts inside the batches (15 IMUs,
    /// 3 dropped: batches of 5, 5, 2), and leaves `P` exactly symmetric.
    #[test]
    fn batched_update_with_dropouts_equals_the_dense_update() {
        let model = Arc::new(crate::model::builtin::full_body());
        let config = FilterConfig {
            heading_consistent: false,
            ..FilterConfig::default()
        };
        let mut f = Filter::new(model.clone(), config).unwrap();
        let (p, k, n) = (model.dof, model.imus.len(), f.P.nrows());
        assert!(k - 3 > 2 * super::IMU_BATCH, "the test needs three batches");
        let mut seed = 3u64;
        let mut next = || super::super::linalg::uniform(&mut seed);
        for i in 0..p {
            f.omega[i] = 0.5 * next();
            f.alpha[i] = 2.0 * next();
        }
        f.predict(0.01).unwrap();
        f.predict(0.01).unwrap();
        assert!(!f.reset_pending);
        let mut data = Data::new(&model);
        let g = f.config.gravity;
        forward_kinematics(&model, &mut data, &f.q);
        forward_velocities(
            &model,
            &mut data,
            &f.q,
            f.omega.as_slice(),
            f.alpha.as_slice(),
        );
        imu_predictions(&model, &mut data, &g);
        imu_jacobians(&model, &mut data, &g);
        let dropped = [2, 6, 7];
        let (mut gyro, mut accel) = (vec![0.0; 3 * k], vec![0.0; 3 * k]);
        let used: Vec<usize> = (0..k).filter(|i| !dropped.contains(i)).collect();
        let rows = 6 * used.len();
        let mut H = DMatrix::zeros(rows, n);
        let mut y = DVector::zeros(rows);
        let mut R = DMatrix::zeros(rows, rows);
        let (sg, sa) = (f.config.gyro_std.powi(2), f.config.accel_std.powi(2));
        for i in 0..k {
            for e in 0..3 {
                gyro[3 * i + e] = data.gyro[i][e] + f.gyro_bias[3 * i + e] + 0.02 * next();
                accel[3 * i + e] = data.accel[i][e] + 0.2 * next();
            }
            if dropped.contains(&i) {
                gyro[3 * i] = f64::NAN;
            }
        }
        for (u, &i) in used.iter().enumerate() {
            H.view_mut((6 * u, 0), (6, 3 * p))
                .copy_from(&data.imu_jac.view((6 * i, 0), (6, 3 * p)));
            for e in 0..3 {
                H[(6 * u + e, 3 * p + 3 * i + e)] = 1.0;
                y[6 * u + e] = gyro[3 * i + e] - data.gyro[i][e] - f.gyro_bias[3 * i + e];
                y[6 * u + 3 + e] = accel[3 * i + e] - data.accel[i][e];
                R[(6 * u + e, 6 * u + e)] = sg;
                R[(6 * u + 3 + e, 6 * u + 3 + e)] = sa;
            }
        }
        let P = f.P.clone();
        let S = &H * &P * H.transpose() + R;
        let Si = S.clone().cholesky().unwrap().inverse();
        let K = &P * H.transpose() * &Si;
        let nu = &K * &y;
        let P_plus = &P - &K * &S * K.transpose();
        assert_eq!(f.update_imu(&gyro, &accel).unwrap(), used.len());
        let scale = P.amax();
        let dp = (&f.P - &P_plus).amax() / scale;
        let dn = (&f.nu - &nu).amax() / nu.amax();
        assert!(dp < 1e-10, "covariance differs by {dp:e} (relative)");
        assert!(dn < 1e-9, "correction differs by {dn:e} (relative)");
        assert_eq!(f.P, f.P.transpose(), "P not exactly symmetric");
        let nis = y.dot(&(&Si * &y));
        assert!(
            (f.imu_nis - nis).abs() < 1e-9 * nis,
            "NIS {} vs {nis}",
            f.imu_nis
        );
    }
}
