//! The covariance reset of eq. (12), `P ← J·P·Jᵀ` with `J = blockdiag(J_r(ν_j))` on the position
//! blocks, kept pending after an update and folded into the next prediction's `F` (`F·J` changes
//! only the `Ad(Exp(−Ω))` blocks), so a predict–update loop never pays for it separately.

use super::linalg::{copy_block_transposed, fmadd, symmetrize_slice};
use super::Filter;
use crate::lie::Mat6;
use crate::model::Model;

impl Filter {
    /// Applies a pending covariance reset to `P` (before anything reads `P` other than the
    /// prediction, which folds it into `F`).
    pub(super) fn settle_covariance(&mut self) {
        if self.reset_pending {
            let n = self.P.nrows();
            reset_tangent(self.P.as_mut_slice(), n, &self.model, &self.ws.jr_reset);
            self.reset_pending = false;
        }
    }

    /// Writes the covariance with any pending reset applied into `out` (`n×n`, symmetric, so
    /// row- and column-major alike); `out.len()` must be `n²`.
    pub(super) fn settled_covariance_into(&self, out: &mut [f64]) {
        let n = self.P.nrows();
        out.copy_from_slice(self.P.as_slice());
        if self.reset_pending {
            reset_tangent(out, n, &self.model, &self.ws.jr_reset);
        }
    }
}

/// `x·y` on a joint's `d×d` block (the rest zero): `Ad·J` folds a pending reset into the
/// prediction's `F`, `J_new·J` composes a second correction onto a pending reset.
pub(super) fn block_product(x: &Mat6, y: &Mat6, d: usize) -> Mat6 {
    let mut out = Mat6::zeros();
    for r in 0..d {
        for k in 0..d {
            out[(r, k)] = (0..d).fold(0.0, |v, t| fmadd(x[(r, t)], y[(t, k)], v));
        }
    }
    out
}

/// `v_θ ← J·v_θ` joint by joint on the first `p` entries of `v`: a correction solved against an
/// un-reset P into the tangent at the mean, or the row pass of [`reset_tangent`] on one column.
pub(super) fn to_reset_coordinates(nu: &mut [f64], model: &Model, jr: &[Mat6]) {
    for (j, joint) in model.joints.iter().enumerate() {
        let o = joint.offset;
        match joint.dof() {
            3 => left_multiply_segment::<3>(&mut nu[o..o + 3], &jr[j]),
            6 => left_multiply_segment::<6>(&mut nu[o..o + 6], &jr[j]),
            _ => {}
        }
    }
}

/// `H·J` on the `d` columns of one joint of a Jacobian stored step-major (`h[6t + e]`, six rows):
/// the update of a P whose reset `J` is still pending uses `H̃ = H·J` and corrects by `J·ν̃`.
pub(super) fn right_multiply_rows6(h: &mut [f64], j: &Mat6, d: usize) {
    let mut old = [[0.0f64; 6]; 6];
    for (k, col) in old.iter_mut().enumerate().take(d) {
        col.copy_from_slice(&h[6 * k..6 * k + 6]);
    }
    for k in 0..d {
        for e in 0..6 {
            h[6 * k + e] = (0..d).fold(0.0, |v, t| fmadd(old[t][e], j[(t, k)], v));
        }
    }
}

/// `P ← J·P·Jᵀ` on a symmetric column-major `n×n` `P` (`n = 3p`): `P = [Pθθ Pθr; Prθ Prr]`
/// (r = ω, α) becomes `[J·Pθθ·Jᵀ, J·Pθr; Prθ·Jᵀ, Prr]`. Columns θ_j ← ·J_rᵀ over all rows,
/// rows θ_j ← J_r· over the θ columns only, `Pθr` mirrored from `Prθ`. SO(2) and R joints have
/// `J = 1` and are skipped.
pub(super) fn reset_tangent(ps: &mut [f64], n: usize, model: &Model, jr: &[Mat6]) {
    let p = model.dof;
    for (j, joint) in model.joints.iter().enumerate() {
        match joint.dof() {
            3 => right_multiply_columns::<3>(ps, n, joint.offset, &jr[j]),
            6 => right_multiply_columns::<6>(ps, n, joint.offset, &jr[j]),
            _ => {}
        }
    }
    for column in ps.chunks_exact_mut(n).take(p) {
        to_reset_coordinates(column, model, jr);
    }
    copy_block_transposed(ps, n, p, 0, 2 * p, p);
    symmetrize_slice(ps, n, p);
}

/// `P[:, o..o+D] ← P[:, o..o+D]·Jᵀ` in place, eight rows at a time (each output row needs only the
/// same row of the block).
fn right_multiply_columns<const D: usize>(ps: &mut [f64], n: usize, o: usize, jr: &Mat6) {
    let block = &mut ps[o * n..(o + D) * n];
    let mut i = 0;
    while i + 8 <= n {
        right_multiply_rows::<D, 8>(block, n, i, jr);
        i += 8;
    }
    while i < n {
        right_multiply_rows::<D, 1>(block, n, i, jr);
        i += 1;
    }
}

/// Rows `i..i+H` of [`right_multiply_columns`] (fixed sizes, so the copies stay in registers).
#[inline(always)]
fn right_multiply_rows<const D: usize, const H: usize>(
    block: &mut [f64],
    n: usize,
    i: usize,
    jr: &Mat6,
) {
    let mut x = [[0.0f64; H]; D];
    for (k, xk) in x.iter_mut().enumerate() {
        xk.copy_from_slice(&block[k * n + i..k * n + i + H]);
    }
    for r in 0..D {
        let mut out = [0.0f64; H];
        for (k, xk) in x.iter().enumerate() {
            let w = jr[(r, k)];
            for e in 0..H {
                out[e] = fmadd(w, xk[e], out[e]);
            }
        }
        block[r * n + i..r * n + i + H].copy_from_slice(&out);
    }
}

/// `seg ← J·seg` for one joint's `D` entries of a column.
#[inline(always)]
fn left_multiply_segment<const D: usize>(seg: &mut [f64], jr: &Mat6) {
    let mut x = [0.0f64; D];
    x.copy_from_slice(&seg[..D]);
    for (r, v) in seg[..D].iter_mut().enumerate() {
        *v = (0..D).fold(0.0, |acc, k| fmadd(jr[(r, k)], x[k], acc));
    }
}
