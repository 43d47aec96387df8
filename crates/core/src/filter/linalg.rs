//! The filter's dense linear algebra over preallocated buffers (nothing here allocates).
//!
//! The products that carry most of a frame's arithmetic (`C += α·A·Bᵀ`: `P − W·Wᵀ`, the `p×p`
//! chain of the marker update, predict's `P·Fᵀ`, the Cholesky panels, the long matrix-vector
//! products; the IMU's `P[:, cols]·Hᵀ`; the mirror of a lower triangle) run in `lgekf-kernels`,
//! which holds their raw-pointer code and picks AVX-512F, AVX2+FMA or portable code at run time
//! (this crate has none; nalgebra's `gemm` would call matrixmultiply, which
//! allocates its packing buffers on every call). The rest uses nalgebra (`gemv_tr`, triangular
//! solves). The structure savings (only the lower triangle of a symmetric result, steps where a
//! triangular factor is zero) are chosen by the caller.

use lgekf_kernels::{self as kernels, Operand};
use nalgebra::{DMatrix, DMatrixViewMut, DVector, Dyn, Matrix, RawStorage, RawStorageMut};

/// Cholesky factor `A = L·Lᵀ` of the leading `n×n` block, written into its lower triangle (the
/// strict upper triangle is zeroed). Reads only the lower triangle. Returns `false` when `A` is
/// not positive definite (the block is then partly overwritten).
pub fn cholesky_in_place(a: &mut DMatrix<f64>, n: usize) -> bool {
    factor_in_place(a, n, None)
}

/// [`cholesky_in_place`] for a positive semidefinite `A` (a sum of outer products): a pivot at or
/// below `64·ε·max A_jj` (rounding in a direction `A` does not see) gives a zero column, so
/// `A = L·Lᵀ` to rounding. Returns `false` only on a non-finite pivot.
pub fn cholesky_semidefinite_in_place(a: &mut DMatrix<f64>, n: usize) -> bool {
    let largest = (0..n).map(|j| a[(j, j)]).fold(0.0, f64::max);
    factor_in_place(a, n, Some(64.0 * f64::EPSILON * largest))
}

/// Left-looking Cholesky by panels of [`CHOLESKY_PANEL`] columns: each panel first takes
/// `−L[j0.., ..j0]·L[j0..j1, ..j0]ᵀ` (all earlier columns at once, one [`kernels::add_product_nt`]
/// on the lower tiles), then is factored column by column. With `zero_below`, pivots up to it
/// give zero columns instead of failing.
fn factor_in_place(a: &mut DMatrix<f64>, n: usize, zero_below: Option<f64>) -> bool {
    let r = a.nrows();
    assert!(
        n <= r && n <= a.ncols(),
        "Cholesky: {n}×{n} block outside the matrix"
    );
    let s = a.as_mut_slice();
    let mut j0 = 0;
    while j0 < n {
        let j1 = (j0 + CHOLESKY_PANEL).min(n);
        let (head, panel) = s.split_at_mut(j0 * r);
        if j0 > 0 {
            let l = Operand::new(&head[j0..], r);
            kernels::add_product_nt(&mut panel[j0..], r, n - j0, j1 - j0, -1.0, l, l, j0, true);
        }
        for c in j0..j1 {
            let (done, rest) = panel.split_at_mut((c - j0 + 1) * r);
            let column = &mut done[(c - j0) * r..];
            let d = column[c];
            if !d.is_finite() {
                return false;
            }
            match zero_below {
                Some(tol) if d <= tol => {
                    column[c..n].fill(0.0);
                    continue;
                }
                None if d <= 0.0 => return false,
                _ => {}
            }
            let d = d.sqrt();
            column[c] = d;
            let inv = 1.0 / d;
            column[c + 1..n].iter_mut().for_each(|v| *v *= inv);
            for c2 in c + 1..j1 {
                let at = (c2 - c - 1) * r;
                let f = column[c2];
                for (y, x) in rest[at + c2..at + n].iter_mut().zip(&column[c2..n]) {
                    *y -= f * x;
                }
            }
        }
        j0 = j1;
    }
    for (j, column) in s.chunks_exact_mut(r).take(n).enumerate() {
        column[..j].fill(0.0);
    }
    true
}

/// Panel width of [`factor_in_place`].
const CHOLESKY_PANEL: usize = 8;

/// Solves `L·X = B` in place for the leading `n×cols` block of `b`, `L` lower triangular `n×n`.
pub fn solve_lower_in_place(l: &DMatrix<f64>, b: &mut DMatrix<f64>, n: usize, cols: usize) {
    l.view((0, 0), (n, n))
        .solve_lower_triangular_mut(&mut b.view_mut((0, 0), (n, cols)));
}

/// Solves `Lᵀ·X = B` in place for the leading `n×cols` block of `b`, `L` lower triangular.
pub fn solve_lower_transpose_in_place(
    l: &DMatrix<f64>,
    b: &mut DMatrix<f64>,
    n: usize,
    cols: usize,
) {
    l.view((0, 0), (n, n))
        .tr_solve_lower_triangular_mut(&mut b.view_mut((0, 0), (n, cols)));
}

/// A factor of [`add_product_nt`]: the leading block of a column-major matrix, upper triangular
/// (`(r, t)` zero for `t < r`) or general.
#[derive(Clone, Copy)]
pub struct Factor<'a>(Operand<'a>);

impl<'a> Factor<'a> {
    /// The matrix `m` (its leading rows and columns are used).
    pub fn of(m: &'a DMatrix<f64>) -> Factor<'a> {
        Factor(Operand::new(m.as_slice(), m.nrows()))
    }

    /// The upper triangular matrix `m`.
    pub fn upper(m: &'a DMatrix<f64>) -> Factor<'a> {
        Factor(Operand::upper(m.as_slice(), m.nrows()))
    }
}

/// `C[..rows, ..cols] += α·A[..rows, ..k]·B[..cols, ..k]ᵀ` in register tiles
/// ([`lgekf_kernels::add_product_nt`], the form the CPU runs best); steps where a triangular
/// factor is zero for the whole tile are skipped. With `lower`, only the tiles on or below the
/// diagonal are computed: the lower triangle is exact, entries just above the diagonal inside
/// the diagonal tiles are also updated, and callers mirror afterwards ([`mirror_lower`]).
#[allow(clippy::too_many_arguments)]
pub fn add_product_nt(
    c: &mut DMatrix<f64>,
    rows: usize,
    cols: usize,
    alpha: f64,
    a: Factor,
    b: Factor,
    k: usize,
    lower: bool,
) {
    assert!(
        rows <= c.nrows() && cols <= c.ncols(),
        "add_product_nt: C too small"
    );
    let ldc = c.nrows();
    kernels::add_product_nt(c.as_mut_slice(), ldc, rows, cols, alpha, a.0, b.0, k, lower);
}

/// `C ← C + α·W·Wᵀ` on the lower triangle of the leading `n×n` block for the leading `n×k` block
/// of `w` (see [`add_product_nt`] for the entries just above the diagonal).
pub fn add_gram_lower(c: &mut DMatrix<f64>, n: usize, alpha: f64, w: &DMatrix<f64>, k: usize) {
    add_product_nt(c, n, n, alpha, Factor::of(w), Factor::of(w), k, true);
}

/// `C[..rows, ..cols] += α·A[..rows, ..k]·B[..cols, ..k]ᵀ` for general column-major slices given
/// with their leading dimensions (`(data, ld)`), as [`add_product_nt`].
#[allow(clippy::too_many_arguments)]
pub fn add_product_nt_slices(
    c: &mut [f64],
    ldc: usize,
    rows: usize,
    cols: usize,
    alpha: f64,
    a: (&[f64], usize),
    b: (&[f64], usize),
    k: usize,
) {
    let (a, b) = (Operand::new(a.0, a.1), Operand::new(b.0, b.1));
    kernels::add_product_nt(c, ldc, rows, cols, alpha, a, b, k, false);
}

/// `y[..rows] += α·A[..rows, ..k]·x[..k]` (a product with one column; steps where an upper
/// triangular `A` is zero skipped).
pub fn add_matrix_vector(
    y: &mut DVector<f64>,
    rows: usize,
    alpha: f64,
    a: Factor,
    x: &DVector<f64>,
    k: usize,
) {
    assert!(
        rows <= y.len() && k <= x.len(),
        "add_matrix_vector: vectors too short"
    );
    let x = Operand::new(x.as_slice(), 1);
    kernels::add_product_nt(y.as_mut_slice(), rows, rows, 1, alpha, a.0, x, k, false);
}

/// `U[r, e] += Σ_t P[r, cols[t]]·h[6t + e]` for `r < n` (`U` the `n×6` column-major `u`): the
/// IMU's `P·Hᵀ` over its path columns, steps from `top_zero_from` on only for `e ≥ 3`
/// ([`lgekf_kernels::add_columns_times_rows6`]).
pub fn add_columns_times_rows6(
    p: &DMatrix<f64>,
    n: usize,
    cols: &[usize],
    h: &[f64],
    top_zero_from: usize,
    u: &mut [f64],
) {
    kernels::add_columns_times_rows6(p.as_slice(), p.nrows(), n, cols, h, top_zero_from, u, n);
}

/// [`add_columns_times_rows6`] for column-major slices with their leading dimensions
/// (`(data, ld)`): `U[r, e] += Σ_t A[r, cols[t]]·h[6t + e]` for `r < rows`.
pub fn add_columns_times_rows6_slices(
    a: (&[f64], usize),
    rows: usize,
    cols: &[usize],
    h: &[f64],
    top_zero_from: usize,
    u: (&mut [f64], usize),
) {
    kernels::add_columns_times_rows6(a.0, a.1, rows, cols, h, top_zero_from, u.0, u.1);
}

/// Copies the strict lower triangle of the leading `n×n` block onto the upper one, by 4×4 tiles
/// ([`lgekf_kernels::mirror_lower`]).
pub fn mirror_lower(a: &mut DMatrix<f64>, n: usize) {
    assert!(
        n <= a.ncols(),
        "mirror_lower: {n} columns over {}",
        a.ncols()
    );
    let ld = a.nrows();
    kernels::mirror_lower(a.as_mut_slice(), ld, n);
}

/// Makes the leading `n×n` block exactly symmetric by averaging it with its transpose.
pub fn symmetrize(a: &mut DMatrix<f64>, n: usize) {
    symmetrize_view(&mut a.view_mut((0, 0), (n, n)));
}

/// [`symmetrize`] on a square view.
pub fn symmetrize_view<S: RawStorageMut<f64, Dyn, Dyn>>(a: &mut Matrix<f64, Dyn, Dyn, S>) {
    for j in 0..a.ncols() {
        for i in j + 1..a.nrows() {
            let v = 0.5 * (a[(i, j)] + a[(j, i)]);
            a[(i, j)] = v;
            a[(j, i)] = v;
        }
    }
}

/// [`copy_block_transposed`] on a matrix, by 4×4 tiles ([`lgekf_kernels::copy_block_transposed`]).
pub fn copy_block_transposed_tiled(
    a: &mut DMatrix<f64>,
    r0: usize,
    c0: usize,
    rows: usize,
    cols: usize,
) {
    let ld = a.nrows();
    kernels::copy_block_transposed(a.as_mut_slice(), ld, r0, c0, rows, cols);
}

/// Writes the transpose of the `rows×cols` block at `(r0, c0)` to the block at `(c0, r0)` (the two
/// blocks must not overlap).
pub fn copy_block_transposed<S: RawStorageMut<f64, Dyn, Dyn> + RawStorage<f64, Dyn, Dyn>>(
    a: &mut Matrix<f64, Dyn, Dyn, S>,
    r0: usize,
    c0: usize,
    rows: usize,
    cols: usize,
) {
    for i in 0..rows {
        for j in 0..cols {
            a[(c0 + j, r0 + i)] = a[(r0 + i, c0 + j)];
        }
    }
}

/// A square column-major `n×n` slice as a matrix view.
pub fn square_view_mut(s: &mut [f64], n: usize) -> DMatrixViewMut<'_, f64> {
    DMatrixViewMut::from_slice(s, n, n)
}

/// A uniform draw in [−0.5, 0.5) from a 64-bit LCG (reproducible test matrices).
#[cfg(test)]
pub(super) fn uniform(seed: &mut u64) -> f64 {
    *seed = seed
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    ((*seed >> 11) as f64) / ((1u64 << 53) as f64) - 0.5
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn products_and_copies_match_their_definitions() {
        let mut seed = 5u64;
        let mut next = || uniform(&mut seed);
        for (n, k) in [(1, 1), (5, 3), (13, 7), (40, 12)] {
            let w = DMatrix::from_fn(n + 2, k + 1, |_, _| next());
            let c0 = DMatrix::from_fn(n + 1, n + 1, |_, _| next());
            let mut c = c0.clone();
            add_gram_lower(&mut c, n, -0.5, &w, k);
            let wk = w.view((0, 0), (n, k));
            let want = c0.view((0, 0), (n, n)) - wk * wk.transpose() * 0.5;
            for j in 0..n + 1 {
                for i in 0..n + 1 {
                    // Inside the 4×4 diagonal blocks the upper entries are updated too.
                    let expect = if i < n && j < n && (i >= j || i / 4 == j / 4) {
                        want[(i, j)]
                    } else {
                        c0[(i, j)]
                    };
                    assert!((c[(i, j)] - expect).abs() < 1e-13, "gram {n}×{k} ({i},{j})");
                }
            }
            // A general times an upper triangular factor, and the reverse.
            let u = DMatrix::from_fn(n + 1, n, |r, t| if t < r { 0.0 } else { next() });
            let g = DMatrix::from_fn(n + 2, n, |_, _| next());
            for (a, b, au) in [(&u, &g, true), (&g, &u, false)] {
                let c0 = DMatrix::from_fn(n, n, |_, _| next());
                let mut c = c0.clone();
                let (fa, fb) = if au {
                    (Factor::upper(a), Factor::of(b))
                } else {
                    (Factor::of(a), Factor::upper(b))
                };
                add_product_nt(&mut c, n, n, 2.0, fa, fb, n, false);
                let want = &c0 + a.rows(0, n) * b.rows(0, n).transpose() * 2.0;
                assert!((c - want).amax() < 1e-13, "triangular {n}");
            }
        }
        for n in [1, 4, 5, 8, 11, 13] {
            let a = DMatrix::from_fn(n + 2, n + 2, |_, _| next());
            let mut m = a.clone();
            mirror_lower(&mut m, n);
            for i in 0..n + 2 {
                for j in 0..n + 2 {
                    let want = if i < j && j < n { a[(j, i)] } else { a[(i, j)] };
                    assert_eq!(m[(i, j)], want, "mirror n = {n} ({i}, {j})");
                }
            }
        }
        let a = DMatrix::from_fn(9, 9, |_, _| next());
        let mut m = a.clone();
        mirror_lower(&mut m, 7);
        let mut s = a.clone();
        symmetrize(&mut s, 7);
        let mut t = a.clone();
        copy_block_transposed(&mut t, 4, 0, 5, 3);
        for i in 0..9 {
            for j in 0..9 {
                let inside = i < 7 && j < 7;
                let mir = if inside && i < j {
                    a[(j, i)]
                } else {
                    a[(i, j)]
                };
                let sym = if inside && i != j {
                    0.5 * (a[(i, j)] + a[(j, i)])
                } else {
                    a[(i, j)]
                };
                let tr = if i < 3 && (4..9).contains(&j) {
                    a[(j, i)]
                } else {
                    a[(i, j)]
                };
                assert_eq!(m[(i, j)], mir);
                assert_eq!(s[(i, j)], sym);
                assert_eq!(t[(i, j)], tr);
            }
        }
    }

    #[test]
    fn cholesky_matches_nalgebra_and_factors_semidefinite_matrices() {
        let mut seed = 11u64;
        let mut next = || uniform(&mut seed);
        for n in [1, 2, 7, 8, 9, 16, 17, 34, 41] {
            let b = DMatrix::from_fn(n, n, |_, _| next());
            let spd = &b * b.transpose() + DMatrix::identity(n, n) * 0.1;
            // Leading block of a larger buffer, with junk in the upper triangle.
            let mut a = DMatrix::from_fn(n + 3, n + 1, |_, _| next());
            for j in 0..n {
                for i in j..n {
                    a[(i, j)] = spd[(i, j)];
                }
            }
            assert!(cholesky_in_place(&mut a, n));
            let want = spd.clone().cholesky().unwrap().l();
            let got = a.view((0, 0), (n, n));
            assert!((got - &want).amax() < 1e-12, "n = {n}");
            let mut bad = spd.clone();
            bad[(n - 1, n - 1)] = -1.0;
            assert!(!cholesky_in_place(&mut bad, n), "n = {n}");
            // Positive semidefinite: rank about n/3, plus a zero row and column (a direction no
            // marker sees); the factor reproduces it and has a zero column there.
            let thin = DMatrix::from_fn(n, n.div_ceil(3), |_, _| next());
            let mut psd = &thin * thin.transpose();
            psd.row_mut(n / 2).fill(0.0);
            psd.column_mut(n / 2).fill(0.0);
            let mut l = psd.clone();
            assert!(cholesky_semidefinite_in_place(&mut l, n), "n = {n}");
            let err = (&l * l.transpose() - &psd).amax();
            assert!(
                err < 1e-13 * psd.amax().max(1.0),
                "semidefinite n = {n}: {err:e}"
            );
            assert!(l.column(n / 2).iter().all(|&v| v == 0.0), "n = {n}");
            let mut nan = psd.clone();
            nan[(0, 0)] = f64::NAN;
            assert!(!cholesky_semidefinite_in_place(&mut nan, n), "n = {n}");
        }
    }
}
