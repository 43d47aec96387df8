//! Small in-place dense kernels on the leading block of preallocated buffers (no allocation).

use nalgebra::DMatrix;

/// Cholesky factor `A = L·Lᵀ` of the leading `n×n` block, written into its lower triangle
/// (the strict upper triangle is zeroed). Returns `false` when `A` is not positive definite.
pub fn cholesky_in_place(a: &mut DMatrix<f64>, n: usize) -> bool {
    for j in 0..n {
        let mut d = a[(j, j)];
        for k in 0..j {
            d -= a[(j, k)] * a[(j, k)];
        }
        if !(d > 0.0) || !d.is_finite() {
            return false;
        }
        let d = d.sqrt();
        a[(j, j)] = d;
        for i in (j + 1)..n {
            let mut s = a[(i, j)];
            for k in 0..j {
                s -= a[(i, k)] * a[(j, k)];
            }
            a[(i, j)] = s / d;
        }
        for i in 0..j {
            a[(i, j)] = 0.0;
        }
    }
    true
}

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
    for j in 0..n {
        for i in (j + 1)..n {
            let m = 0.5 * (a[(i, j)] + a[(j, i)]);
            a[(i, j)] = m;
            a[(j, i)] = m;
        }
    }
}
