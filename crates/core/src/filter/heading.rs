//! Heading-consistent IMU update ([`FilterConfig::heading_consistent`], issue 20).
//!
//! Gyroscopes and accelerometers cannot see the *whole-body heading*, the rotation of the base
//! about world gravity: with the base's moving frame `world_R_base` and `e_up = −g/|g|`, the base
//! tangent direction `u = [0; world_R_baseᵀ·e_up]` (SE(3), `[ρ; φ]`) or `world_R_baseᵀ·e_up`
//! (SO(3)) satisfies `H·u = 0` at every linearisation point. The textbook right-error EKF still
//! shrinks `uᵀPu` through second-order effects (its cross-covariances, the reset `J_r(ν)` of
//! eq. 12), the known heading inconsistency of body-frame EKFs. Three changes keep `uᵀPu` from decreasing:
//!
//! - **Schmidt (consider) update** of the heading: gain `K_s = Π·K` with `Π = I − b·aᵀ`, which
//!   in Joseph form gives (H1) `ν_s = ν − b·(aᵀν)`, `P⁺ = P_std⁺ + (aᵀ(P − P_std⁺)a)·b·bᵀ` from
//!   the standard update's `ν`, `P_std⁺`. Without a pending reset `a = b = u`; while the reset
//!   `J` of the last correction is pending (the stored `P̃` with `P = J·P̃·Jᵀ`), `a = Jᵀu` and
//!   `b = J⁻¹u` (`aᵀb = 1`), the same update in the coordinates of `P̃`. `aᵀP⁺a = aᵀPa`, and the
//!   added term is rank one and PSD, so `P⁺` stays positive definite. O(d²) work on the base block.
//! - **Heading-preserving reset**: the reset of eq. (12) maps the heading functional `uᵀ` at the
//!   old mean to `u⁺ᵀ·J_r(ν)` at the new one (`u⁺ = Exp(−φ_ν)·u`), which differs from `uᵀ` at
//!   second order (tilt error × tilt correction). The base's reset block becomes (H2)
//!   `J' = J_r(ν) + u⁺·(u − J_r(ν)ᵀu⁺)ᵀ`, so that `u⁺ᵀJ' = uᵀ`.
//!
//! - **Heading floor in the prediction** (H3): `Ad(Exp(−Ω))ᵀ` maps the heading direction at the
//!   prediction to the one at the posterior exactly (eq. 8), but the heading–rate
//!   cross-covariance can still lower the predicted `uᵀPu` slightly; it is floored at its value
//!   before the prediction.
//!
//! Marker updates observe the heading and are left
//! alone. Only a model whose world link carries exactly one spherical or floating joint (the
//! base) has such a direction; other models are unchanged.
//!
//! [`FilterConfig::heading_consistent`]: super::FilterConfig::heading_consistent

use nalgebra::{DMatrix, Vector6};

use super::Filter;
use crate::lie::product::rjac;
use crate::lie::{Element, Mat6, Vec3, SO3};
use crate::model::Model;

/// What the heading step of one IMU update carries from the update to the reset.
#[derive(Clone, Copy, Debug)]
pub(super) struct HeadingStep {
    /// The base joint.
    joint: usize,
    /// `world_R_baseᵀ·e_up` at the linearisation point (base frame).
    up: Vec3,
    /// The base's pending reset block before the update (identity when none was pending).
    j_old: Mat6,
}

/// The base joint: the only spherical or floating joint whose parent is a root link (a link
/// without a parent joint, e.g. `world`); `None` when there is none or more than one.
pub(super) fn heading_base(model: &Model) -> Option<usize> {
    let mut base = None;
    for (j, joint) in model.joints.iter().enumerate() {
        if joint.dof() >= 3 && model.links[joint.parent].parent_joint.is_none() {
            if base.is_some() {
                return None;
            }
            base = Some(j);
        }
    }
    base
}

impl Filter {
    /// The base joint's block of the stored `P` into `imu_ws.P_base`, before an IMU update (for
    /// [`Filter::heading_consider`]; nothing when the flag is off or the model has no base).
    pub(super) fn save_heading_block(&mut self) {
        if !self.config.heading_consistent {
            return;
        }
        let Some(j) = heading_base(&self.model) else {
            return;
        };
        let (o, d) = (self.model.joints[j].offset, self.model.joints[j].dof());
        let block = &mut self.imu_ws.P_base;
        for c in 0..d {
            for r in 0..d {
                block[(r, c)] = self.P[(o + r, o + c)];
            }
        }
    }

    /// The Schmidt update (H1) on the result of the standard IMU update: `imu_ws.P_base` holds
    /// the base block of the stored `P` before it ([`Filter::save_heading_block`]), `self.P` and `self.nu` the standard result (in the coordinates
    /// of the stored `P`, before the pending reset is applied to `ν`), `self.q` the linearisation
    /// point. `None` (nothing done) when the flag is off or the model has no base.
    pub(super) fn heading_consider(&mut self) -> Option<HeadingStep> {
        if !self.config.heading_consistent {
            return None;
        }
        let j = heading_base(&self.model)?;
        let up = self.base_up(j)?;
        let j_old = if self.reset_pending {
            self.J_reset[j]
        } else {
            Mat6::identity()
        };
        let (o, d) = (self.model.joints[j].offset, self.model.joints[j].dof());
        let step = HeadingStep {
            joint: j,
            up,
            j_old,
        };
        let u = direction(&up, d);
        let jo = padded(&j_old, d);
        let a = jo.transpose() * u;
        // J is a product of right Jacobians of small corrections, so invertible; without a
        // solution the textbook update stands.
        let b = jo.lu().solve(&u)?;
        let c =
            (quadratic_block(&self.imu_ws.P_base, d, &a) - quadratic(&self.P, o, d, &a)).max(0.0);
        let along: f64 = (0..d).map(|r| a[r] * self.nu[o + r]).sum();
        add_rank_one_symmetric(&mut self.P, o, d, c, b.as_slice());
        for r in 0..d {
            self.nu[o + r] -= along * b[r];
        }
        Some(step)
    }

    /// `world_R_baseᵀ·e_up` of the base joint `j` at the current mean (the base's parent is the
    /// world link, whose frame is the world's); `None` without gravity.
    fn base_up(&self, j: usize) -> Option<Vec3> {
        let up = (-self.config.gravity).try_normalize(1e-12)?;
        let motion = match &self.q[j] {
            Element::SE3(t) => *t.rotation(),
            Element::SO3(r) => *r.matrix(),
            _ => return None,
        };
        Some((self.model.joints[j].origin.rotation() * motion).transpose() * up)
    }

    /// The heading variance `uᵀPu` at the current mean before a prediction (through a pending
    /// reset: `(Jᵀu)ᵀP̃(Jᵀu)`), for [`Filter::heading_floor`]; `None` when off or without a base.
    pub(super) fn heading_variance(&self) -> Option<(usize, f64)> {
        if !self.config.heading_consistent {
            return None;
        }
        let j = heading_base(&self.model)?;
        let d = self.model.joints[j].dof();
        let mut a = direction(&self.base_up(j)?, d);
        if self.reset_pending {
            a = padded(&self.J_reset[j], d).transpose() * a;
        }
        Some((j, quadratic(&self.P, self.model.joints[j].offset, d, &a)))
    }

    /// (H3) after a prediction: `P⁻ += max(0, uᵀPu − u⁻ᵀP⁻u⁻)·u⁻u⁻ᵀ`. `F` maps the heading
    /// exactly (eq. 8), but the heading–rate cross-covariance can lower `u⁻ᵀP⁻u⁻` (by up to
    /// 3e-6 relative in the first frames from a diagonal `P`); the floor keeps the heading σ from
    /// decreasing without a heading measurement, conservatively (a PSD rank-one term).
    pub(super) fn heading_floor(&mut self, before: Option<(usize, f64)>) {
        let Some((j, var)) = before else {
            return;
        };
        let Some(up) = self.base_up(j) else {
            return;
        };
        let (o, d) = (self.model.joints[j].offset, self.model.joints[j].dof());
        let u = direction(&up, d);
        let c = var - quadratic(&self.P, o, d, &u);
        if c > 0.0 {
            add_rank_one_symmetric(&mut self.P, o, d, c, u.as_slice());
        }
    }

    /// The heading-preserving reset (H2), after `apply_correction` has moved the mean and set
    /// the pending reset `J_reset[base] = J_r(ν)·J_old`.
    pub(super) fn heading_reset(&mut self, step: Option<HeadingStep>) {
        let Some(step) = step else {
            return;
        };
        let joint = &self.model.joints[step.joint];
        let (o, d) = (joint.offset, joint.dof());
        let Some(kind) = joint.kind.factor() else {
            return;
        };
        let nu = &self.nu.as_slice()[o..o + d];
        let phi = Vec3::from_column_slice(&nu[d - 3..d]);
        let up_new = SO3::exp(&phi).matrix().transpose() * step.up;
        let jr = padded(&rjac(kind, nu), d);
        let (u, u_new) = (direction(&step.up, d), direction(&up_new, d));
        let fixed = jr + u_new * (u - jr.transpose() * u_new).transpose();
        let mut out = fixed * padded(&step.j_old, d);
        // Back to the storage of J_reset: the leading d×d block, the rest zero.
        for r in 0..6 {
            for c in 0..6 {
                if r >= d || c >= d {
                    out[(r, c)] = 0.0;
                }
            }
        }
        self.J_reset[step.joint] = out;
    }
}

/// `aᵀ·P[o..o+d, o..o+d]·a` over the first `d` entries of `a`.
fn quadratic(P: &DMatrix<f64>, o: usize, d: usize, a: &Vector6<f64>) -> f64 {
    (0..d)
        .map(|r| a[r] * (0..d).map(|c| P[(o + r, o + c)] * a[c]).sum::<f64>())
        .sum()
}

/// `aᵀ·B[..d, ..d]·a` over the first `d` entries of `a`, in the order of [`quadratic`].
fn quadratic_block(B: &Mat6, d: usize, a: &Vector6<f64>) -> f64 {
    (0..d)
        .map(|r| a[r] * (0..d).map(|c| B[(r, c)] * a[c]).sum::<f64>())
        .sum()
}

/// `u` of a `d`-dof base (rotation in the last three of its `d` coordinates, zero beyond `d`)
/// from its base-frame `up`.
fn direction(up: &Vec3, d: usize) -> Vector6<f64> {
    let mut u = Vector6::zeros();
    u.fixed_rows_mut::<3>(d - 3).copy_from(up);
    u
}

/// The leading `d×d` block of `m`, padded with the identity to 6×6 (invertible as the block is).
fn padded(m: &Mat6, d: usize) -> Mat6 {
    Mat6::from_fn(|r, c| {
        if r < d && c < d {
            m[(r, c)]
        } else if r == c {
            1.0
        } else {
            0.0
        }
    })
}

/// `P[o.., o..] += c·v·vᵀ` over `d×d`, each product formed once and mirrored, so that a symmetric
/// `P` stays exactly symmetric.
fn add_rank_one_symmetric(P: &mut nalgebra::DMatrix<f64>, o: usize, d: usize, c: f64, v: &[f64]) {
    for r in 0..d {
        for k in 0..=r {
            let x = c * v[r] * v[k];
            P[(o + r, o + k)] += x;
            if k != r {
                P[(o + k, o + r)] += x;
            }
        }
    }
}
