//! Small in-place dense kernels on the leading block of preallocated buffers (no allocation).

use nalgebra::DMatrix;

use super::gemm::{gemm_nt, View};

/// Cholesky factor `A = L·Lᵀ` of the leading `n×n` block, written into its lower triangle
/// (the strict upper triangle is zeroed). Reads only the lower triangle. Returns `false` when `A`
/// is not positive definite. Blocked right-looking: each panel of [`CHOLESKY_BLOCK`] columns is
/// factored left-looking inside the panel, then the trailing block takes `−L₂₁·L₂₁ᵀ` through the
/// product kernel.
pub fn cholesky_in_place(a: &mut DMatrix<f64>, n: usize) -> bool {
    let r = a.nrows();
    let s = a.as_mut_slice();
    let mut j0 = 0;
    while j0 < n {
        let j1 = (j0 + CHOLESKY_BLOCK).min(n);
        for j in j0..j1 {
            let (left, right) = s.split_at_mut(j * r);
            let (above, y) = right[..r].split_at_mut(j);
            // The strict upper part of column j holds −L[j, j0..j] while column j is formed.
            let coef = &mut above[j0..];
            for (k, c) in coef.iter_mut().enumerate() {
                *c = -left[(j0 + k) * r + j];
            }
            let y = &mut y[..n - j];
            axpy_columns_of(y, coef, left, r, j0, j..n);
            let d = y[0];
            if !(d > 0.0) || !d.is_finite() {
                return false;
            }
            let d = d.sqrt();
            y[0] = d;
            let inv = 1.0 / d;
            y[1..].iter_mut().for_each(|v| *v *= inv);
        }
        if j1 < n {
            let (head, tail) = s.split_at_mut(j1 * r);
            let l21 = View::new(&head[j0 * r + j1..], r);
            gemm_nt(
                &mut tail[j1..],
                r,
                n - j1,
                n - j1,
                l21,
                l21,
                j1 - j0,
                -1.0,
                true,
            );
        }
        j0 = j1;
    }
    for (j, column) in s.chunks_exact_mut(r).take(n).enumerate() {
        column[..j].fill(0.0);
    }
    true
}

/// Panel width of [`cholesky_in_place`].
const CHOLESKY_BLOCK: usize = 8;

/// Solves `L·X = B` in place for the leading `n×cols` block of `b`, `L` lower triangular `n×n`.
pub fn solve_lower_in_place(l: &DMatrix<f64>, b: &mut DMatrix<f64>, n: usize, cols: usize) {
    for c in 0..cols {
        for i in 0..n {
            let mut s = b[(i, c)];
            for k in 0..i {
                s -= l[(i, k)] * b[(k, c)];
            }
            b[(i, c)] = s / l[(i, i)];
        }
    }
}

/// Solves `Lᵀ·X = B` in place for the leading `n×cols` block of `b`, `L` lower triangular.
pub fn solve_lower_transpose_in_place(
    l: &DMatrix<f64>,
    b: &mut DMatrix<f64>,
    n: usize,
    cols: usize,
) {
    for c in 0..cols {
        for i in (0..n).rev() {
            let mut s = b[(i, c)];
            for k in (i + 1)..n {
                s -= l[(k, i)] * b[(k, c)];
            }
            b[(i, c)] = s / l[(i, i)];
        }
    }
}

/// Makes the leading `n×n` block exactly symmetric by averaging it with its transpose.
pub fn symmetrize(a: &mut DMatrix<f64>, n: usize) {
    let r = a.nrows();
    let s = a.as_mut_slice();
    for i in 1..n {
        // Column i above the diagonal pairs with row i left of the diagonal.
        let (left, right) = s.split_at_mut(i * r);
        for (upper, column) in right[..i].iter_mut().zip(left.chunks_exact_mut(r)) {
            let m = 0.5 * (*upper + column[i]);
            *upper = m;
            column[i] = m;
        }
    }
}

/// Copies the strict lower triangle of the leading `n×n` block onto the upper one.
pub fn mirror_lower(a: &mut DMatrix<f64>, n: usize) {
    let r = a.nrows();
    let s = a.as_mut_slice();
    for i in 1..n {
        let (left, right) = s.split_at_mut(i * r);
        for (upper, column) in right[..i].iter_mut().zip(left.chunks_exact(r)) {
            *upper = column[i];
        }
    }
}

/// `dst = srcᵀ` for square `n×n` matrices.
pub fn transpose_into(src: &DMatrix<f64>, dst: &mut DMatrix<f64>) {
    let n = src.nrows();
    debug_assert!(src.ncols() == n && dst.nrows() == n && dst.ncols() == n);
    for (i, out) in dst.as_mut_slice().chunks_exact_mut(n).enumerate() {
        for (v, column) in out.iter_mut().zip(src.as_slice().chunks_exact(n)) {
            *v = column[i];
        }
    }
}

/// Sets every entry to zero.
#[inline]
pub fn zero(m: &mut DMatrix<f64>) {
    m.as_mut_slice().fill(0.0);
}

/// `dst = src` for matrices of the same shape.
#[inline]
pub fn copy(dst: &mut DMatrix<f64>, src: &DMatrix<f64>) {
    dst.as_mut_slice().copy_from_slice(src.as_slice());
}

/// Column `j` of a column-major matrix.
#[inline]
pub fn col(m: &DMatrix<f64>, j: usize) -> &[f64] {
    let r = m.nrows();
    &m.as_slice()[j * r..(j + 1) * r]
}

/// Mutable column `j` of a column-major matrix.
#[inline]
pub fn col_mut(m: &mut DMatrix<f64>, j: usize) -> &mut [f64] {
    let r = m.nrows();
    &mut m.as_mut_slice()[j * r..(j + 1) * r]
}

/// `a·x + y`, fused where the target has FMA (x86-64-v3, see .cargo/config.toml), plain otherwise
/// (a software fused multiply-add would be far slower).
#[inline(always)]
pub(crate) fn fmadd(a: f64, x: f64, y: f64) -> f64 {
    if cfg!(target_feature = "fma") {
        a.mul_add(x, y)
    } else {
        a * x + y
    }
}

/// `y += a·x` (vectorises).
#[inline]
pub fn axpy(y: &mut [f64], a: f64, x: &[f64]) {
    for (yi, xi) in y.iter_mut().zip(x) {
        *yi = fmadd(a, *xi, *yi);
    }
}

/// `xᵀy` with four independent accumulators.
#[inline]
pub fn dot(x: &[f64], y: &[f64]) -> f64 {
    let n = x.len().min(y.len());
    let (xs, ys) = (&x[..n], &y[..n]);
    let mut acc = [0.0; 4];
    let chunks = n / 4;
    for c in 0..chunks {
        for l in 0..4 {
            acc[l] += xs[4 * c + l] * ys[4 * c + l];
        }
    }
    let mut s = (acc[0] + acc[1]) + (acc[2] + acc[3]);
    for i in 4 * chunks..n {
        s += xs[i] * ys[i];
    }
    s
}

/// `y += Σ_k a[k]·x_k` over four vectors in one pass (one load/store of `y` per element).
#[inline]
pub fn axpy4(y: &mut [f64], a: [f64; 4], x: [&[f64]; 4]) {
    let n = y.len();
    let (x0, x1, x2, x3) = (&x[0][..n], &x[1][..n], &x[2][..n], &x[3][..n]);
    for i in 0..n {
        y[i] = fmadd(
            a[3],
            x3[i],
            fmadd(a[2], x2[i], fmadd(a[1], x1[i], fmadd(a[0], x0[i], y[i]))),
        );
    }
}

/// `y += Σ_k a[k]·column(m, k)[rows]` over the columns `0..a.len()` of `m`, four at a time.
#[inline]
pub fn axpy_columns(y: &mut [f64], a: &[f64], m: &DMatrix<f64>, rows: std::ops::Range<usize>) {
    axpy_columns_of(y, a, m.as_slice(), m.nrows(), 0, rows);
}

/// `y += Σ_k a[k]·column(first + k)[rows]` for a column-major slice `s` with `r` rows.
#[inline]
pub fn axpy_columns_of(
    y: &mut [f64],
    a: &[f64],
    s: &[f64],
    r: usize,
    first: usize,
    rows: std::ops::Range<usize>,
) {
    let c = |k: usize| &s[(first + k) * r + rows.start..(first + k) * r + rows.end];
    let mut k = 0;
    while k + 4 <= a.len() {
        axpy4(
            y,
            [a[k], a[k + 1], a[k + 2], a[k + 3]],
            [c(k), c(k + 1), c(k + 2), c(k + 3)],
        );
        k += 4;
    }
    while k < a.len() {
        axpy(y, a[k], c(k));
        k += 1;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn blocked_cholesky_matches_nalgebra_on_every_panel_shape() {
        let mut seed = 11u64;
        let mut next = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((seed >> 11) as f64) / ((1u64 << 53) as f64) - 0.5
        };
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
        }
    }
}
