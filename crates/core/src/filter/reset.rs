//! The covariance reset of eq. (12), `P ← J·P·Jᵀ` with `J = blockdiag(J_r(ν_j))` on the position
//! blocks, kept pending after an update and folded into the next prediction's `F` (`F·J` changes
//! only the `Ad(Exp(−Ω))` blocks), so a predict–update loop never pays for it separately.

use nalgebra::{DMatrixViewMut, SMatrix, SVector};

use super::linalg::{copy_block_transposed, square_view_mut, symmetrize_view};
use super::Filter;
use crate::lie::Mat6;
use crate::model::Model;

impl Filter {
    /// Applies a pending covariance reset to `P` (before anything reads `P` other than the
    /// prediction, which folds it into `F`).
    pub(super) fn settle_covariance(&mut self) {
        if self.reset_pending {
            let n = self.P.nrows();
            reset_tangent(self.P.as_mut_slice(), n, &self.model, &self.J_reset);
            self.reset_pending = false;
        }
    }

    /// Writes the covariance with any pending reset applied into `out` (`n×n`, symmetric, so
    /// row- and column-major alike); `out.len()` must be `n²`.
    pub(super) fn settled_covariance_into(&self, out: &mut [f64]) {
        let n = self.P.nrows();
        out.copy_from_slice(self.P.as_slice());
        if self.reset_pending {
            reset_tangent(out, n, &self.model, &self.J_reset);
        }
    }
}

/// `x·y` on a joint's `d×d` block (the rest zero): `Ad·J` folds a pending reset into the
/// prediction's `F`, `J_new·J` composes a second correction onto a pending reset.
pub(super) fn block_product(x: &Mat6, y: &Mat6, d: usize) -> Mat6 {
    fn fixed<const D: usize>(x: &Mat6, y: &Mat6) -> Mat6 {
        let mut out = Mat6::zeros();
        out.fixed_view_mut::<D, D>(0, 0)
            .copy_from(&(x.fixed_view::<D, D>(0, 0) * y.fixed_view::<D, D>(0, 0)));
        out
    }
    match d {
        1 => fixed::<1>(x, y),
        3 => fixed::<3>(x, y),
        6 => fixed::<6>(x, y),
        _ => Mat6::zeros(),
    }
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
    fn fixed<const D: usize>(h: &mut [f64], j: &Mat6) {
        let mut m = nalgebra::MatrixViewMut::<f64, nalgebra::U6, nalgebra::Const<D>>::from_slice(
            &mut h[..6 * D],
        );
        let product = m.clone_owned() * j.fixed_view::<D, D>(0, 0);
        m.copy_from(&product);
    }
    match d {
        3 => fixed::<3>(h, j),
        6 => fixed::<6>(h, j),
        _ => {}
    }
}

/// `P ← J·P·Jᵀ` on a symmetric column-major `n×n` `P` (`n = 3p + 3k`): `P = [Pθθ Pθr; Prθ Prr]`
/// (r = ω, α and the Euclidean gyroscope biases b, whose `J = I`) becomes `[J·Pθθ·Jᵀ, J·Pθr; Prθ·Jᵀ, Prr]`. Columns θ_j ← ·J_rᵀ over all rows,
/// rows θ_j ← J_r· over the θ columns only, `Pθr` mirrored from `Prθ`. SO(2) and R joints have
/// `J = 1` and are skipped.
pub(super) fn reset_tangent(ps: &mut [f64], n: usize, model: &Model, jr: &[Mat6]) {
    let p = model.dof;
    let mut P = square_view_mut(ps, n);
    for (j, joint) in model.joints.iter().enumerate() {
        match joint.dof() {
            3 => right_multiply_columns::<3>(&mut P, joint.offset, &jr[j]),
            6 => right_multiply_columns::<6>(&mut P, joint.offset, &jr[j]),
            _ => {}
        }
    }
    for mut column in P.column_iter_mut().take(p) {
        to_reset_coordinates(column.as_mut_slice(), model, jr);
    }
    copy_block_transposed(&mut P, p, 0, n - p, p);
    symmetrize_view(&mut P.view_mut((0, 0), (p, p)));
}

/// `P[:, o..o+D] ← P[:, o..o+D]·Jᵀ` in place, eight rows at a time (fixed-size products; each
/// output row needs only the same row of the block).
fn right_multiply_columns<const D: usize>(P: &mut DMatrixViewMut<f64>, o: usize, jr: &Mat6) {
    let jt: SMatrix<f64, D, D> = jr.fixed_view::<D, D>(0, 0).transpose();
    let n = P.nrows();
    let mut i = 0;
    while i + 8 <= n {
        let rows = P.fixed_view::<8, D>(i, o) * jt;
        P.fixed_view_mut::<8, D>(i, o).copy_from(&rows);
        i += 8;
    }
    while i < n {
        let row = P.fixed_view::<1, D>(i, o) * jt;
        P.fixed_view_mut::<1, D>(i, o).copy_from(&row);
        i += 1;
    }
}

/// `seg ← J·seg` for one joint's `D` entries of a column.
#[inline(always)]
fn left_multiply_segment<const D: usize>(seg: &mut [f64], jr: &Mat6) {
    let x = SVector::<f64, D>::from_column_slice(&seg[..D]);
    let y = jr.fixed_view::<D, D>(0, 0) * x;
    seg[..D].copy_from_slice(y.as_slice());
}
