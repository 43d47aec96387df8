//! The filter's dense linear algebra on nalgebra, over preallocated buffers (nothing here
//! allocates).
//!
//! Products of a dynamically sized matrix with every dimension above 5 would make nalgebra's
//! `gemm` call matrixmultiply, which allocates its packing buffers on every call; the filter
//! allocates nothing per frame, so the `n×n` products ([`add_product_nt`]) accumulate nalgebra
//! fixed-size 4×4 blocks, and the rest uses `gemv`/`gemv_tr`/`axpy` and nalgebra's triangular
//! solves. The structure savings (only the lower triangle of a symmetric result, steps where a
//! triangular factor is zero) are chosen by the caller.

use nalgebra::{
    DMatrix, DMatrixView, DMatrixViewMut, DVectorView, DVectorViewMut, Dim, Dyn, Matrix,
    RawStorage, RawStorageMut, SMatrix, SVector, Storage, StorageMut, U1,
};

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

/// Left-looking Cholesky by columns: `A[j.., j] −= L[j.., ..j]·L[j, ..j]ᵀ` (one `gemv`), then
/// the pivot. With `zero_below`, pivots up to it give zero columns instead of failing.
fn factor_in_place(a: &mut DMatrix<f64>, n: usize, zero_below: Option<f64>) -> bool {
    let r = a.nrows();
    let s = a.as_mut_slice();
    for j in 0..n {
        let (done, rest) = s.split_at_mut(j * r);
        let column = &mut rest[..r];
        if j > 0 {
            let l = DMatrixView::from_slice(done, r, j);
            let row_j = strided_vector(&done[j..], j, r);
            DVectorViewMut::from_slice(&mut column[j..n], n - j).gemv(
                -1.0,
                &l.rows(j, n - j),
                &row_j,
                1.0,
            );
        }
        column[..j].fill(0.0);
        let d = column[j];
        if !d.is_finite() {
            return false;
        }
        match zero_below {
            Some(tol) if d <= tol => {
                column[j..n].fill(0.0);
                continue;
            }
            None if d <= 0.0 => return false,
            _ => {}
        }
        let d = d.sqrt();
        column[j] = d;
        let inv = 1.0 / d;
        column[j + 1..n].iter_mut().for_each(|v| *v *= inv);
    }
    true
}

/// `len` entries of `s` spaced `stride` apart, as a column vector (a row of a column-major matrix).
pub fn strided_vector(s: &[f64], len: usize, stride: usize) -> DVectorView<'_, f64, Dyn, Dyn> {
    DVectorView::from_slice_with_strides_generic(s, Dyn(len), U1, Dyn(stride), Dyn(stride))
}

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

/// `C ← β·C + α·A·B`, one nalgebra `gemv` per column of `C` (never matrixmultiply, which
/// allocates).
pub fn gemm<R1, C1, S1, R2, C2, S2, R3, C3, S3>(
    c: &mut Matrix<f64, R1, C1, S1>,
    alpha: f64,
    a: &Matrix<f64, R2, C2, S2>,
    b: &Matrix<f64, R3, C3, S3>,
    beta: f64,
) where
    R1: Dim,
    C1: Dim,
    R2: Dim,
    C2: Dim,
    R3: Dim,
    C3: Dim,
    S1: StorageMut<f64, R1, C1>,
    S2: Storage<f64, R2, C2>,
    S3: Storage<f64, R3, C3>,
    nalgebra::constraint::ShapeConstraint:
        nalgebra::constraint::DimEq<R1, R2> + nalgebra::constraint::AreMultipliable<R2, C2, R3, U1>,
{
    assert_eq!(c.ncols(), b.ncols(), "gemm: dimensions mismatch");
    for j in 0..c.ncols() {
        c.column_mut(j).gemv(alpha, a, &b.column(j), beta);
    }
}

/// A factor of [`add_product_nt`]: the leading block of a column-major matrix, upper triangular
/// (`(r, t)` zero for `t < r`) or general.
#[derive(Clone, Copy)]
pub struct Factor<'a> {
    /// Column-major entries.
    data: &'a [f64],
    /// Rows of the stored matrix (distance between columns).
    ld: usize,
    /// Whether `(r, t)` is zero for `t < r` (those steps are skipped).
    upper: bool,
}

impl<'a> Factor<'a> {
    /// The matrix `m` (its leading rows and columns are used).
    pub fn of(m: &'a DMatrix<f64>) -> Factor<'a> {
        Factor {
            data: m.as_slice(),
            ld: m.nrows(),
            upper: false,
        }
    }

    /// The upper triangular matrix `m`.
    pub fn upper(m: &'a DMatrix<f64>) -> Factor<'a> {
        Factor {
            upper: true,
            ..Factor::of(m)
        }
    }
}

/// `C[..rows, ..cols] += α·A[..rows, ..k]·B[..cols, ..k]ᵀ` by 4×4 blocks (nalgebra fixed-size
/// outer products accumulated over the `k` steps, so each block of `C` is read and written once);
/// steps where a triangular factor is zero for the whole block are skipped. With `lower`, only
/// the blocks on or below the diagonal are computed: the lower triangle is exact, entries just
/// above the diagonal inside the diagonal blocks are also updated, and callers mirror afterwards
/// ([`mirror_lower`]).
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
    let mut j = 0;
    while j < cols {
        let width = (cols - j).min(BLOCK);
        let mut i = if lower { j } else { 0 };
        while i < rows {
            let height = (rows - i).min(BLOCK);
            let at = Block {
                i,
                j,
                alpha,
                a,
                b,
                k,
            };
            match (height, width) {
                (4, 4) => at.add::<4, 4>(c),
                (4, 3) => at.add::<4, 3>(c),
                (4, 2) => at.add::<4, 2>(c),
                (4, _) => at.add::<4, 1>(c),
                (3, 4) => at.add::<3, 4>(c),
                (3, 3) => at.add::<3, 3>(c),
                (3, 2) => at.add::<3, 2>(c),
                (3, _) => at.add::<3, 1>(c),
                (2, 4) => at.add::<2, 4>(c),
                (2, 3) => at.add::<2, 3>(c),
                (2, 2) => at.add::<2, 2>(c),
                (2, _) => at.add::<2, 1>(c),
                (_, 4) => at.add::<1, 4>(c),
                (_, 3) => at.add::<1, 3>(c),
                (_, 2) => at.add::<1, 2>(c),
                (_, _) => at.add::<1, 1>(c),
            }
            i += height;
        }
        j += width;
    }
}

/// `C ← C + α·W·Wᵀ` on the lower triangle of the leading `n×n` block for the leading `n×k` block
/// of `w` (see [`add_product_nt`] for the entries just above the diagonal).
pub fn add_gram_lower(c: &mut DMatrix<f64>, n: usize, alpha: f64, w: &DMatrix<f64>, k: usize) {
    add_product_nt(c, n, n, alpha, Factor::of(w), Factor::of(w), k, true);
}

/// Block edge of [`add_product_nt`] (a 4×4 accumulator fits the registers of any x86-64).
const BLOCK: usize = 4;

/// One block of [`add_product_nt`] at `(i, j)`.
struct Block<'a> {
    i: usize,
    j: usize,
    alpha: f64,
    a: Factor<'a>,
    b: Factor<'a>,
    k: usize,
}

impl Block<'_> {
    /// `C[i..i+R, j..j+C] += α·Σ_t A[i..i+R, t]·B[j..j+C, t]ᵀ`.
    #[inline(always)]
    fn add<const R: usize, const C: usize>(&self, c: &mut DMatrix<f64>) {
        let (i, j, a, b) = (self.i, self.j, self.a, self.b);
        let first = (if a.upper { i } else { 0 }).max(if b.upper { j } else { 0 });
        let mut acc = SMatrix::<f64, R, C>::zeros();
        for t in first..self.k {
            let at = SVector::<f64, R>::from_column_slice(&a.data[t * a.ld + i..][..R]);
            let bt = SVector::<f64, C>::from_column_slice(&b.data[t * b.ld + j..][..C]);
            acc += at * bt.transpose();
        }
        let mut out = c.fixed_view_mut::<R, C>(i, j);
        out += acc * self.alpha;
    }
}

/// Copies the strict lower triangle of the leading `n×n` block onto the upper one, by 4×4 blocks
/// (fixed-size transposes: whole column segments read and written).
pub fn mirror_lower(a: &mut DMatrix<f64>, n: usize) {
    let n4 = n - n % BLOCK;
    for j in (0..n4).step_by(BLOCK) {
        for i in (j + BLOCK..n4).step_by(BLOCK) {
            let t = a.fixed_view::<4, 4>(i, j).transpose();
            a.fixed_view_mut::<4, 4>(j, i).copy_from(&t);
        }
    }
    // Inside the diagonal blocks, and the last columns.
    for j in 0..n {
        let from = if j < n4 { j - j % BLOCK } else { 0 };
        for i in from..j {
            a[(i, j)] = a[(j, i)];
        }
    }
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
            let a = DMatrix::from_fn(n, k, |_, _| next());
            let b = DMatrix::from_fn(k, n + 3, |_, _| next());
            let mut c = DMatrix::from_fn(n, n + 3, |_, _| next());
            let want = &c * 0.25 + &a * &b * 2.0;
            gemm(&mut c, 2.0, &a, &b, 0.25);
            assert!((c - want).amax() < 1e-13, "gemm {n}×{k}");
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
