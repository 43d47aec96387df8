//! Prediction with the constant-acceleration model on the group (eqs. 6–8); the floating
//! base's translation uses the mean-reverting model instead (eqs. M1–M4, `singer.rs`): per dof
//! the discrete `F` (3×3 over `(θ, ω, α)`) and `Q/q` of [`singer::Discrete`], white jerk
//! (`F = [[1, dt, dt²/2], [0, 1, dt], [0, 0, 1]]`) everywhere else.

use nalgebra::{DMatrix, SMatrix};

use super::linalg::add_product_nt_slices;
use super::singer::{self, Discrete};
use super::{Filter, FilterError};
use crate::lie::product::{adj_exp_neg, rjac};
use crate::lie::Mat6;
use crate::model::JointKind;

/// Variance ceilings of a rotation dof's `(θ, ω, α)` (eq. V1): σ ≈ 10π rad, 1000 rad/s,
/// 10⁵ rad/s², ten times beyond anything a human joint does, so that they guard the numerics
/// and leave the estimate alone.
pub const ROTATION_CEILING: [f64; 3] = [1e3, 1e6, 1e10];
/// Variance ceilings of a translation dof's `(θ, ω, α)` (eq. V1): σ ≈ 30 m, 1000 m/s, 10⁵ m/s².
pub const TRANSLATION_CEILING: [f64; 3] = [1e3, 1e6, 1e10];
/// Relative diagonal loading of each prediction (eq. V2).
pub const DIAGONAL_LOADING: f64 = 1e-7;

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
        let rates = self.rate_models(dt);
        // Ω_θ = ω·dt + α·dt²/2 per joint (eq. 6), and the blocks Ad(Exp(−Ω)), J_r(Ω) of eq. (8).
        for (j, joint) in model.joints.iter().enumerate() {
            let Some(kind) = joint.kind.factor() else {
                continue;
            };
            let (o, d) = (joint.offset, joint.dof());
            let (mut tau, mut cw, mut ca) = ([0.0; 6], [0.0; 6], [0.0; 6]);
            for (k, t) in tau.iter_mut().enumerate().take(d) {
                let f = &rates.of(o + k).f;
                (cw[k], ca[k]) = (f[(0, 1)], f[(0, 2)]);
                *t = cw[k] * self.omega[o + k] + ca[k] * self.alpha[o + k];
                self.predict_ws.Omega[o + k] = *t;
            }
            let mut ad = adj_exp_neg(kind, &tau[..d]);
            self.predict_ws.Jr[j] = rjac(kind, &tau[..d]);
            if self.reset_pending {
                // F·J_r(ν): the last update's covariance reset (eq. 12) rides on this product.
                ad = super::reset::block_product(&ad, &self.J_reset[j], d);
            }
            self.predict_ws.F_theta[j] = theta_row_blocks(&ad, &self.predict_ws.Jr[j], &cw, &ca);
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
        propagate_rate_blocks(&mut self.P, p, &rates);
        f_times_theta_columns(&model, coef, &rates, &self.predict_ws.PFt, &mut self.P);
        super::linalg::copy_block_transposed_tiled(&mut self.P, p, 0, n - p, p);
        super::linalg::symmetrize(&mut self.P, p);
        self.add_process_noise(&rates, self.adapt.jerk_factor());
        self.load_diagonal();
        self.cap_unseen_variances();
        let kappa = self.predict_cancellation(&rates);
        self.pd.raise(kappa);
        // Mean: θ ← θ·Exp(Ω), (ω, α) ← F_rr·(ω, α) (eq. M2; ω + dt·α for white jerk).
        for (j, joint) in model.joints.iter().enumerate() {
            if joint.dof() > 0 {
                let (o, d) = (joint.offset, joint.dof());
                self.q[j].rplus_mut(&self.predict_ws.Omega.as_slice()[o..o + d]);
            }
        }
        for i in 0..p {
            let f = &rates.of(i).f;
            self.omega[i] = f[(1, 1)] * self.omega[i] + f[(1, 2)] * self.alpha[i];
            self.alpha[i] *= f[(2, 2)];
        }
        self.heading_floor(heading);
        self.adapt.predicted(dt);
        Ok(())
    }

    /// The conditioning indicator of the prediction (`transaction.rs`): the largest cancellation
    /// of a diagonal entry of `F·P·Fᵀ`, `(Σ_k |F_ik|·√P_kk)² / P⁻_ii` (≥ 1 up to the process
    /// noise), from the `√P_kk` before the prediction. O(Σ d²).
    fn predict_cancellation(&self, rates: &RateModels) -> f64 {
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
            let f = &rates.of(i).f;
            let b = f[(1, 1)].abs() * s[p + i] + f[(1, 2)].abs() * s[2 * p + i];
            raise(b, self.P[(p + i, p + i)]);
        }
        worst
    }

    /// The discrete model of every dof for a step `dt`: white jerk, the mean-reverting model
    /// (eqs. M1–M4) on the floating base's translation when `base_velocity_time_constant` or
    /// `base_accel_time_constant` is finite.
    fn rate_models(&self, dt: f64) -> RateModels {
        let (tv, ta) = (
            self.config.base_velocity_time_constant,
            self.config.base_accel_time_constant,
        );
        let reverting = tv.is_finite() || ta.is_finite();
        let singer_dofs = if reverting {
            base_translation_dofs(&self.model)
        } else {
            0..0
        };
        let (dt2, dt3) = (dt * dt, dt.powi(3));
        let white = Discrete {
            f: nalgebra::Matrix3::new(1.0, dt, 0.5 * dt2, 0.0, 1.0, dt, 0.0, 0.0, 1.0),
            q: [
                dt.powi(5) / 20.0,
                dt.powi(4) / 8.0,
                dt3 / 6.0,
                dt3 / 3.0,
                dt2 / 2.0,
                dt,
            ],
        };
        RateModels {
            dt,
            white,
            singer: if singer_dofs.is_empty() {
                white
            } else {
                singer::discrete(dt, tv, ta)
            },
            singer_dofs,
        }
    }

    /// Adds `Φ(Ω)·Q·Φ(Ω)ᵀ` with `Q` the discrete noise per dof (white jerk, or Singer on the
    /// base translation, eq. M3; times `scale`) and `Φ = diag(J_r(Ω), I, I)`, and the bias
    /// random walk `Q_b = gyro_bias_walk²·dt·I`.
    /// Eq. (V1): a dof no measurement has seen for long (an unmarked finger, an occluded limb)
    /// has a variance growing as `q·t⁵/20` (eq. 8) without bound: 6·10⁹ rad² after 40 s, where
    /// `F·P·Fᵀ` loses definiteness to round-off. Each entry `P_ii` above its ceiling
    /// ([`ROTATION_CEILING`], [`TRANSLATION_CEILING`]: nothing is known beyond them) is brought
    /// down to it by the congruence `P ← D·P·D`, `D = diag(1, …, √(c/P_ii), …, 1)`, which keeps the
    /// correlations, positive definiteness and exact symmetry. O(n) per capped entry.
    fn cap_unseen_variances(&mut self) {
        let model = &self.model;
        let (p, n) = (model.dof, self.P.nrows());
        for joint in &model.joints {
            for k in 0..joint.dof() {
                let translation = match joint.kind {
                    JointKind::Prismatic { .. } => true,
                    JointKind::Floating => k < 3,
                    _ => false,
                };
                let ceiling = if translation {
                    TRANSLATION_CEILING
                } else {
                    ROTATION_CEILING
                };
                for (order, c) in ceiling.iter().enumerate() {
                    let i = order * p + joint.offset + k;
                    let v = self.P[(i, i)];
                    if v > *c {
                        let s = (c / v).sqrt();
                        for j in 0..n {
                            self.P[(i, j)] *= s;
                            self.P[(j, i)] *= s;
                        }
                        self.P[(i, i)] = *c;
                    }
                }
            }
        }
    }

    /// Eq. (V2), before the ceilings of eq. V1: `P⁻ ← P⁻ + δ·diag(P⁻)`, [`DIAGONAL_LOADING`] `δ`. A dof that no measurement sees
    /// for long has its `(θ, ω, α)` correlated ever closer to 1 (white jerk drives them together;
    /// the ceilings of eq. V1 keep the correlations), until `P⁻` is singular to round-off while
    /// every test the call's conditioning indicator sees still passes (the C-API fuzz found
    /// predict-only chains that did). The loading keeps the correlation matrix's smallest
    /// eigenvalue at least `δ/(1 + δ)`, above the round-off `n·ε·κ` of a call the full check
    /// skips (`κ ≤ 10⁶`, `n ≤ 450`); it is process noise of `δ` of a variance per step. O(n).
    fn load_diagonal(&mut self) {
        let n = self.P.nrows();
        for i in 0..n {
            self.P[(i, i)] *= 1.0 + DIAGONAL_LOADING;
        }
    }

    fn add_process_noise(&mut self, rates: &RateModels, scale: f64) {
        let model = &self.model;
        let (p, n) = (model.dof, self.P.nrows());
        let qb = self.config.gyro_bias_walk.powi(2) * rates.dt;
        for i in 3 * p..n {
            self.P[(i, i)] += qb;
        }
        let ps = self.P.as_mut_slice();
        for (j, joint) in model.joints.iter().enumerate() {
            let (o, d) = (joint.offset, joint.dof());
            let jr = &self.predict_ws.Jr[j];
            // Per dof k: q_k·[θθ, θω, θα, ωω, ωα, αα] of eq. (M3).
            let mut q = [[0.0; 6]; 6];
            for (k, qk) in q.iter_mut().enumerate().take(d) {
                let (jerk, model) = (self.jerk[o + k] * scale, rates.of(o + k));
                *qk = model.q.map(|v| v * jerk);
            }
            for r in 0..d {
                for c in 0..d {
                    let tt: f64 = (0..d).map(|k| jr[(r, k)] * jr[(c, k)] * q[k][0]).sum();
                    ps[(o + c) * n + o + r] += tt;
                }
                for (k, qk) in q.iter().enumerate().take(d) {
                    let (w, a) = (p + o + k, 2 * p + o + k);
                    let tw = jr[(r, k)] * qk[1];
                    let ta = jr[(r, k)] * qk[2];
                    ps[w * n + o + r] += tw;
                    ps[(o + r) * n + w] += tw;
                    ps[a * n + o + r] += ta;
                    ps[(o + r) * n + a] += ta;
                }
            }
            for (k, qk) in q.iter().enumerate().take(d) {
                let (w, a) = (p + o + k, 2 * p + o + k);
                ps[w * n + w] += qk[3];
                ps[a * n + w] += qk[4];
                ps[w * n + a] += qk[4];
                ps[a * n + a] += qk[5];
            }
        }
    }
}

/// The discrete model of every dof for one step (eq. M2): white jerk except the Singer dofs.
struct RateModels {
    /// The step (s).
    dt: f64,
    /// White jerk (eqs. 7–8).
    white: Discrete,
    /// The mean-reverting model (eqs. M1–M4) of the base translation.
    singer: Discrete,
    /// The base translation's dofs (empty when the model has no floating base or τ = ∞).
    singer_dofs: std::ops::Range<usize>,
}

impl RateModels {
    /// The model of dof `i`.
    fn of(&self, i: usize) -> &Discrete {
        if self.singer_dofs.contains(&i) {
            &self.singer
        } else {
            &self.white
        }
    }
}

/// The θ rows of `F` of eq. (8) for one joint, as the blocks over its sources θ_j, ω_j, α_j:
/// `[A_j, J_r(Ω)·diag(F_θω), J_r(Ω)·diag(F_θα)]` (leading `d×d` of each; `F_θω = dt`,
/// `F_θα = dt²/2` for white jerk, eq. M2 for the base translation).
fn theta_row_blocks(ad: &Mat6, jr: &Mat6, cw: &[f64; 6], ca: &[f64; 6]) -> [Mat6; 3] {
    let (mut w, mut a) = (*jr, *jr);
    for k in 0..6 {
        w.column_mut(k).scale_mut(cw[k]);
        a.column_mut(k).scale_mut(ca[k]);
    }
    [*ad, w, a]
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

/// `dst[:, θ] = F·m` column by column (`m` is `n×p`): θ_j rows `A_j·m_θj + J_r·diag(F_θω)·m_ωj
/// + J_r·diag(F_θα)·m_αj`, ω rows `m_ω + dt·m_α`, α rows `m_α` (the base translation's with its
/// `F_rr`, eq. M2), bias rows `m_b`.
fn f_times_theta_columns(
    model: &crate::model::Model,
    blocks: &[[Mat6; 3]],
    rates: &RateModels,
    m: &DMatrix<f64>,
    dst: &mut DMatrix<f64>,
) {
    let p = model.dof;
    let dt = rates.dt;
    for c in 0..p {
        let mut out = dst.column_mut(c);
        let mc = m.column(c);
        let (w, a) = (mc.rows(p, p), mc.rows(2 * p, p));
        out.rows_mut(p, p).copy_from(&w);
        out.rows_mut(p, p).axpy(dt, &a, 1.0);
        out.rows_mut(2 * p, p).copy_from(&a);
        for i in rates.singer_dofs.clone() {
            let f = &rates.singer.f;
            out[p + i] = f[(1, 1)] * mc[p + i] + f[(1, 2)] * mc[2 * p + i];
            out[2 * p + i] = f[(2, 2)] * mc[2 * p + i];
        }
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
/// `ωb += dt·αb` (`bb`, `αb` unchanged), after the base translation's rows and columns got
/// their own `F_rr` (eq. M2, [`singer_rate_rows`]); symmetric input stays exactly symmetric.
fn propagate_rate_blocks(P: &mut DMatrix<f64>, p: usize, rates: &RateModels) {
    if !rates.singer_dofs.is_empty() {
        singer_rate_rows(P, p, rates);
    }
    let n = P.nrows();
    let dt = rates.dt;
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

/// The base translation's part of [`propagate_rate_blocks`], applied first: `E = E_w·D` with
/// `E_w` the white-jerk map and `D = I` except, per such dof `i`, the 2×2 block over
/// `(ω_i, α_i)` `D = E_w⁻¹·F_rr = [[F_ωω, F_ωα − dt·F_αα], [0, F_αα]]`. `P_rr ← D·P_rr·Dᵀ` touches
/// only these dofs' ω and α rows and columns of the rate block: O(n) per dof; the θ rows and
/// columns are rewritten by the caller.
fn singer_rate_rows(P: &mut DMatrix<f64>, p: usize, rates: &RateModels) {
    let f = &rates.singer.f;
    let (d, g, e) = (f[(1, 1)], f[(1, 2)] - rates.dt * f[(2, 2)], f[(2, 2)]);
    let n = P.nrows();
    for i in rates.singer_dofs.clone() {
        let (w, a) = (p + i, 2 * p + i);
        // Rows: ω_i ← d·ω_i + g·α_i, α_i ← e·α_i (D·P); then the same on columns (·Dᵀ).
        for c in p..n {
            let (pw, pa) = (P[(w, c)], P[(a, c)]);
            P[(w, c)] = d * pw + g * pa;
            P[(a, c)] = e * pa;
        }
        for r in p..n {
            let (pw, pa) = (P[(r, w)], P[(r, a)]);
            P[(r, w)] = d * pw + g * pa;
            P[(r, a)] = e * pa;
        }
        // The 2×2 block's two orders of rounding: keep it exactly symmetric.
        P[(a, w)] = P[(w, a)];
    }
}

/// The dofs of the base's translation, which follow the mean-reverting model (eqs. M1–M4): the
/// first three of the floating base (the body-frame translation of the SE(3) tangent) in the
/// Lie form, its three root prismatic joints (world-frame translations) in the Euler form, so
/// that the two forms are compared on the same motion model. Empty without a floating base.
fn base_translation_dofs(model: &crate::model::Model) -> std::ops::Range<usize> {
    use crate::model::JointKind;
    if let Some(j) = super::heading::heading_base(model) {
        let joint = &model.joints[j];
        return if joint.dof() == 6 {
            joint.offset..joint.offset + 3
        } else {
            0..0
        };
    }
    let js = &model.joints;
    for j in 0..js.len().saturating_sub(2) {
        let part = |k: usize| {
            let q = &js[j + k];
            matches!(q.kind, JointKind::Prismatic { .. })
                && q.lie_joint == (js[j].lie_joint.0, k)
                && q.offset == js[j].offset + k
        };
        if model.links[js[j].parent].parent_joint.is_none() && (0..3).all(part) {
            return js[j].offset..js[j].offset + 3;
        }
    }
    0..0
}
