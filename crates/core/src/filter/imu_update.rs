//! IMU update (gyroscope + accelerometer, eqs. 9–12) and the shared square-root tail of the
//! general (non-position-only) update.

use nalgebra::{Matrix6, Vector6};

use super::gemm::{gemm_nt, View};
use super::linalg::{
    cholesky_in_place, copy, fmadd, mirror_lower, solve_lower_in_place,
    symmetric_columns_times_rows6, symmetrize,
};
use super::simd::{load_partial, store_partial, F4};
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
        // Sequential processing, one IMU (6 rows) at a time at the same linearisation point: exact
        // for independent noises. Each IMU's gain touches only its path columns when forming
        // P·Hᵀ; the rank-6 downdates of P are applied IMU_BATCH at a time.
        copy(&mut self.ws.nn, &self.P); // restored if a step fails
        self.ws.nu.as_mut_slice().fill(0.0);
        let mut nis = 0.0;
        let (mut used, mut pending) = (0, 0);
        for i in 0..k {
            let (gi, ai) = (&gyro[3 * i..3 * i + 3], &accel[3 * i..3 * i + 3]);
            if gi.iter().chain(ai).any(|v| v.is_nan()) {
                continue;
            }
            used += 1;
            match self.imu_gain(i, pending, gi, ai, sg, sa) {
                Ok(v) => nis += v,
                Err(e) => {
                    std::mem::swap(&mut self.P, &mut self.ws.nn);
                    return Err(e);
                }
            }
            pending += 1;
            if pending == IMU_BATCH {
                self.downdate_imus(pending);
                pending = 0;
            }
        }
        if used == 0 {
            return Ok(0);
        }
        self.downdate_imus(pending);
        mirror_lower(&mut self.P, n);
        if self.reset_pending {
            // The correction was solved in the coordinates of the un-reset P: ν = J·ν̃.
            let nu = self.ws.nu.as_mut_slice();
            super::reset::to_reset_coordinates(nu, &model, &self.ws.jr_reset);
        }
        self.apply_correction();
        self.imu_nis = nis;
        Ok(used)
    }

    /// One IMU's gain into columns `6·slot..6·slot+6` of `ws.U`, with P = the stored P less the
    /// `slot` pending downdates `U_s·U_sᵀ` before it: `PHᵀ = P·Hᵀ − Σ_s U_s·(H·U_s)ᵀ` over the
    /// IMU's path columns, `S = H·PHᵀ + R = Ls·Lsᵀ`, `U = PHᵀ·Ls⁻ᵀ`, `w = Ls⁻¹·(y − H·ν)`,
    /// `ν += U·w`. Returns `‖w‖²`.
    fn imu_gain(
        &mut self,
        i: usize,
        slot: usize,
        gi: &[f64],
        ai: &[f64],
        sg: f64,
        sa: f64,
    ) -> Result<f64, FilterError> {
        let n = 3 * self.model.dof;
        let ws = &mut self.ws;
        let H = &self.data.imu_jac;
        let cols = &ws.imu_cols[i];
        // H_i's six rows over its path columns, step-major (hi[6t + e] = H[6i + e, cols[t]]).
        let k = cols.len();
        let (hs, hr) = (H.as_slice(), H.nrows());
        for (t, &c) in cols.iter().enumerate() {
            ws.hi[6 * t..6 * t + 6].copy_from_slice(&hs[c * hr + 6 * i..c * hr + 6 * i + 6]);
        }
        if self.reset_pending {
            // H̃ = H·J on the θ columns (the first of `cols`, joint by joint along the path).
            let mut t = 0;
            for &j in &self.model.link_path[self.model.imus[i].link] {
                let d = self.model.joints[j].dof();
                if d >= 3 {
                    super::reset::right_multiply_rows6(&mut ws.hi[6 * t..], &ws.jr_reset[j], d);
                }
                t += d;
            }
        }
        // P·Hᵀ = P[:, cols]·H_iᵀ from P's lower triangle (the gyroscope rows are zero on the α
        // columns, the last third of `cols`), less the pending downdates.
        let (done, u) = ws.U.as_mut_slice().split_at_mut(6 * slot * n);
        let u = &mut u[..6 * n];
        symmetric_columns_times_rows6(self.P.as_slice(), n, cols, &ws.hi, 2 * k / 3, u);
        // The pending downdates: PHᵀ −= V_s·D_sᵀ with D_s = H_i·V_s[cols, :], so S = H_i·PHᵀ + R
        // loses D_s·D_sᵀ; the columns are corrected in the whitening pass below.
        let mut S = path_product(&ws.hi, cols, u, n);
        let mut d = [[[0.0f64; 6]; 6]; IMU_BATCH];
        for (s_, ds) in d.iter_mut().enumerate().take(slot) {
            let dm = path_product(&ws.hi, cols, &done[6 * s_ * n..], n);
            S -= dm * dm.transpose();
            *ds = std::array::from_fn(|e| std::array::from_fn(|f| dm[(e, f)]));
        }
        let mut hnu = [0.0f64; 6];
        for (t, &c) in cols.iter().enumerate() {
            for (e, acc) in hnu.iter_mut().enumerate() {
                *acc = fmadd(ws.hi[6 * t + e], ws.nu[c], *acc);
            }
        }
        let mut y = Vector6::<f64>::zeros();
        for e in 0..6 {
            let (meas, pred, var) = if e < 3 {
                (gi[e], self.data.gyro[i][e], sg)
            } else {
                (ai[e - 3], self.data.accel[i][e - 3], sa)
            };
            S[(e, e)] += var;
            y[e] = meas - pred - hnu[e];
        }
        let Some(chol) = S.cholesky() else {
            return Err(FilterError::NotPositiveDefinite);
        };
        let ls = chol.l();
        let w = ls.solve_lower_triangular(&y).unwrap_or_else(Vector6::zeros);
        let whitening = Whitening {
            v: done,
            d: &d[..slot],
            l: std::array::from_fn(|e| std::array::from_fn(|f| ls[(e, f)])),
            inv: std::array::from_fn(|e| 1.0 / ls[(e, e)]),
            w: std::array::from_fn(|e| w[e]),
        };
        whitening.apply(u, n, ws.nu.as_mut_slice());
        Ok(w.norm_squared())
    }

    /// `P −= U·Uᵀ` over the first `6·imus` columns of `ws.U`, lower triangle only (the caller
    /// mirrors once after the last IMU).
    fn downdate_imus(&mut self, imus: usize) {
        if imus == 0 {
            return;
        }
        let n = 3 * self.model.dof;
        let u = View::of(&self.ws.U, 0, 0);
        gemm_nt(self.P.as_mut_slice(), n, n, n, u, u, 6 * imus, -1.0, true);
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

/// IMUs whose rank-6 downdates of P are applied together (one rank-`6·IMU_BATCH` product).
pub(super) const IMU_BATCH: usize = 2;

/// The pass `U ← (U − Σ_s V_s·D_sᵀ)·Ls⁻ᵀ`, `ν += U·w` over the six columns of one IMU's `U`.
struct Whitening<'a> {
    /// The pending `V_s`, six columns of `n` each, back to back.
    v: &'a [f64],
    /// `D_s = H_i·V_s[cols, :]`, row-major.
    d: &'a [[[f64; 6]; 6]],
    /// `Ls`, row-major.
    l: [[f64; 6]; 6],
    /// `1/Ls[e, e]`.
    inv: [f64; 6],
    /// `Ls⁻¹·(y − H·ν)`.
    w: [f64; 6],
}

impl Whitening<'_> {
    /// Runs the pass over `u` (six columns of `n`), four rows at a time.
    fn apply(&self, u: &mut [f64], n: usize, nu: &mut [f64]) {
        let full = n - n % 4;
        for r0 in (0..full).step_by(4) {
            self.rows::<true>(u, n, r0, 4, nu);
        }
        if full < n {
            self.rows::<false>(u, n, full, n - full, nu);
        }
    }

    /// Rows `r0..r0 + len` (`len ≤ 4`, `FULL` when 4), every intermediate in registers.
    #[inline(always)]
    fn rows<const FULL: bool>(
        &self,
        u: &mut [f64],
        n: usize,
        r0: usize,
        len: usize,
        nu: &mut [f64],
    ) {
        let load = |s: &[f64]| {
            if FULL {
                F4::load(s)
            } else {
                load_partial(s, len)
            }
        };
        let mut x = [F4::default(); 6];
        for (e, xe) in x.iter_mut().enumerate() {
            *xe = load(&u[e * n + r0..]);
        }
        for (s, ds) in self.d.iter().enumerate() {
            #[allow(clippy::needless_range_loop)] // the index runs over several arrays at once
            for f in 0..6 {
                let vf = load(&self.v[(6 * s + f) * n + r0..]);
                for e in 0..6 {
                    x[e] = F4::splat(-ds[e][f]).mul_add(vf, x[e]);
                }
            }
        }
        for e in 0..6 {
            for f in 0..e {
                x[e] = F4::splat(-self.l[e][f]).mul_add(x[f], x[e]);
            }
            x[e] = x[e].mul(F4::splat(self.inv[e]));
        }
        let store = |v: F4, s: &mut [f64]| {
            if FULL {
                v.store(s)
            } else {
                store_partial(v, s, len)
            }
        };
        let mut acc = load(&nu[r0..]);
        for (e, &xe) in x.iter().enumerate() {
            store(xe, &mut u[e * n + r0..]);
            acc = F4::splat(self.w[e]).mul_add(xe, acc);
        }
        store(acc, &mut nu[r0..]);
    }
}

/// `H_i·X[cols, :]` (6×6) for `h[6t + e] = H_i[e, cols[t]]` and the six columns of `x` (`n` rows
/// each), as a sum of outer products over the path columns (36 independent accumulators).
fn path_product(h: &[f64], cols: &[usize], x: &[f64], n: usize) -> Matrix6<f64> {
    let mut m = [[0.0f64; 6]; 6];
    for (t, &c) in cols.iter().enumerate() {
        let ht: &[f64; 6] = h[6 * t..6 * t + 6].try_into().unwrap();
        for (f, mf) in m.iter_mut().enumerate() {
            let v = x[f * n + c];
            for e in 0..6 {
                mf[e] = fmadd(ht[e], v, mf[e]);
            }
        }
    }
    Matrix6::from_fn(|e, f| m[f][e])
}
