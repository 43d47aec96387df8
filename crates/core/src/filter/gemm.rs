//! The filter's one dense product kernel, `C += α·A·Bᵀ` on column-major slices, register-blocked
//! in 8×4 tiles so the accumulators stay in registers (no packing, no allocation; 24×8 tiles of
//! eight lanes in `avx512` where the CPU has AVX-512F). It carries the covariance updates
//! `P − W·Wᵀ` (`W = P_θ·L_γ`), the `p×p` chain of the marker update and the IMU's `P − U·Uᵀ`.

use super::linalg::fmadd;

/// A column-major matrix: element `(i, j)` at `data[j·ld + i]` (a sub-block starts at an offset).
#[derive(Clone, Copy, Debug)]
pub struct View<'a> {
    /// Column-major storage from the block's first element.
    pub data: &'a [f64],
    /// Leading dimension (distance between columns).
    pub ld: usize,
    /// Upper triangular: `(i, t)` is zero for `t < i`, so products skip those steps.
    pub upper: bool,
}

impl<'a> View<'a> {
    /// A general (not triangular) view of column-major `data` with leading dimension `ld`.
    pub fn new(data: &'a [f64], ld: usize) -> View<'a> {
        View {
            data,
            ld,
            upper: false,
        }
    }

    /// The block of `m` starting at `(row, col)`.
    pub fn of(m: &'a nalgebra::DMatrix<f64>, row: usize, col: usize) -> View<'a> {
        let ld = m.nrows();
        View::new(&m.as_slice()[col * ld + row..], ld)
    }

    /// [`View::of`] for an upper triangular block.
    pub fn upper_of(m: &'a nalgebra::DMatrix<f64>, row: usize, col: usize) -> View<'a> {
        View {
            upper: true,
            ..View::of(m, row, col)
        }
    }
}

/// `C[i, j] += α·Σ_{t<k} A[i, t]·B[j, t]` for `i < m`, `j < cols` (`c` column-major with `ldc`).
/// With `lower`, only tiles reaching the diagonal or below are computed: entries with `i ≥ j` are
/// exact, a few just above the diagonal are also written, and the caller mirrors the lower
/// triangle afterwards. Runs the eight-lane form of `avx512` where the CPU has AVX-512F.
#[allow(clippy::too_many_arguments)]
pub fn gemm_nt(
    c: &mut [f64],
    ldc: usize,
    m: usize,
    cols: usize,
    a: View,
    b: View,
    k: usize,
    alpha: f64,
    lower: bool,
) {
    if k == 0 {
        return;
    }
    if super::avx512::available() {
        super::avx512::gemm_nt(c, ldc, m, cols, a, b, k, alpha, lower);
    } else {
        gemm_nt_lanes(c, ldc, m, cols, a, b, k, alpha, lower);
    }
}

/// [`gemm_nt`] in 8×4 tiles of scalars the compiler vectorises (four lanes with AVX2).
#[allow(clippy::too_many_arguments)]
pub(super) fn gemm_nt_lanes(
    c: &mut [f64],
    ldc: usize,
    m: usize,
    cols: usize,
    a: View,
    b: View,
    k: usize,
    alpha: f64,
    lower: bool,
) {
    let mr = |r| widest(r, &[8, 4, 2, 1]);
    let nr = |r| widest(r, &[4, 2, 1]);
    for_each_tile(m, cols, lower, mr, nr, |i, j, mr, nr| {
        let at = Tile {
            c: &mut *c,
            ldc,
            i,
            j,
            a,
            b,
            k,
            alpha,
        };
        match (mr, nr) {
            (8, 4) => at.run::<8, 4>(),
            (8, 2) => at.run::<8, 2>(),
            (8, _) => at.run::<8, 1>(),
            (4, 4) => at.run::<4, 4>(),
            (4, 2) => at.run::<4, 2>(),
            (4, _) => at.run::<4, 1>(),
            (2, 4) => at.run::<2, 4>(),
            (2, 2) => at.run::<2, 2>(),
            (2, _) => at.run::<2, 1>(),
            (_, 4) => at.run::<1, 4>(),
            (_, 2) => at.run::<1, 2>(),
            (_, _) => at.run::<1, 1>(),
        }
    });
}

/// Calls `tile(i, j, rows, width)` over the tiles of an `m × cols` output: column blocks
/// `nr(cols − j)` wide, in each of them row blocks `mr(m − i)` high from row 0, or from row `j`
/// with `lower` (the tiles reaching the diagonal or below).
#[inline(always)]
pub(super) fn for_each_tile(
    m: usize,
    cols: usize,
    lower: bool,
    mr: impl Fn(usize) -> usize,
    nr: impl Fn(usize) -> usize,
    mut tile: impl FnMut(usize, usize, usize, usize),
) {
    let mut j = 0;
    while j < cols {
        let width = nr(cols - j);
        let mut i = if lower { j } else { 0 };
        while i < m {
            let rows = mr(m - i);
            tile(i, j, rows, width);
            i += rows;
        }
        j += width;
    }
}

/// The first of `widths` (descending, ending in 1) that is at most `r`.
#[inline(always)]
pub(super) fn widest(r: usize, widths: &[usize]) -> usize {
    widths.iter().copied().find(|&w| w <= r).unwrap_or(1)
}

/// One output tile at `(i, j)`.
struct Tile<'c, 'a> {
    c: &'c mut [f64],
    ldc: usize,
    i: usize,
    j: usize,
    a: View<'a>,
    b: View<'a>,
    k: usize,
    alpha: f64,
}

impl Tile<'_, '_> {
    #[inline(always)]
    fn run<const MR: usize, const NR: usize>(self) {
        let mut acc = [[0.0f64; MR]; NR];
        let (a, b) = (self.a, self.b);
        // Steps where a triangular operand is zero for every row (column) of the tile are skipped.
        let first = (if a.upper { self.i } else { 0 }).max(if b.upper { self.j } else { 0 });
        for t in first..self.k {
            let at = &a.data[t * a.ld + self.i..][..MR];
            let bt = &b.data[t * b.ld + self.j..][..NR];
            for q in 0..NR {
                for r in 0..MR {
                    acc[q][r] = fmadd(bt[q], at[r], acc[q][r]);
                }
            }
        }
        for (q, acc_q) in acc.iter().enumerate() {
            let out = &mut self.c[(self.j + q) * self.ldc + self.i..][..MR];
            for r in 0..MR {
                out[r] = fmadd(self.alpha, acc_q[r], out[r]);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::linalg::uniform;
    use super::*;
    use nalgebra::DMatrix;

    #[test]
    fn triangular_operands_skip_only_zero_steps() {
        let mut seed = 3;
        let n = 21;
        let l = DMatrix::from_fn(n, n, |i, t| if t < i { 0.0 } else { uniform(&mut seed) });
        let b = DMatrix::from_fn(n, n, |_, _| uniform(&mut seed));
        for (a_upper, b_upper) in [(true, false), (false, true)] {
            let (a, bb) = if a_upper { (&l, &b) } else { (&b, &l) };
            let av = View {
                upper: a_upper,
                ..View::of(a, 0, 0)
            };
            let bv = View {
                upper: b_upper,
                ..View::of(bb, 0, 0)
            };
            for kernel in [gemm_nt, gemm_nt_lanes] {
                let mut c = DMatrix::zeros(n, n);
                kernel(c.as_mut_slice(), n, n, n, av, bv, n, 1.0, false);
                let want = a * bb.transpose();
                assert!((c - want).amax() < 1e-13);
            }
        }
    }

    #[test]
    fn matches_the_naive_product_on_every_tile_shape() {
        let mut seed = 7;
        for &(m, cols, k) in &[
            (1, 1, 1),
            (3, 5, 2),
            (13, 7, 9),
            (30, 17, 5),
            (102, 102, 34),
            (9, 3, 6),
        ] {
            for lower in [false, true] {
                let a = DMatrix::from_fn(m + 2, k, |_, _| uniform(&mut seed));
                let b = DMatrix::from_fn(cols + 1, k + 1, |_, _| uniform(&mut seed));
                let c0 = DMatrix::from_fn(m, cols, |_, _| uniform(&mut seed));
                // The dispatching kernel (AVX-512 where the CPU has it) and the four-lane one.
                for kernel in [gemm_nt, gemm_nt_lanes] {
                    let mut c = c0.clone();
                    let (av, bv) = (View::of(&a, 1, 0), View::of(&b, 1, 1));
                    kernel(c.as_mut_slice(), m, m, cols, av, bv, k, -0.5, lower);
                    for i in 0..m {
                        for j in 0..cols {
                            if lower && i < j {
                                continue;
                            }
                            let s: f64 = (0..k).map(|t| a[(i + 1, t)] * b[(j + 1, t + 1)]).sum();
                            let want = c0[(i, j)] - 0.5 * s;
                            assert!(
                                (c[(i, j)] - want).abs() < 1e-13,
                                "{m}×{cols}×{k} at ({i},{j})"
                            );
                        }
                    }
                }
            }
        }
    }
}
