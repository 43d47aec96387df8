//! Small in-place dense kernels on the leading block of preallocated buffers (no allocation).

use nalgebra::DMatrix;

use super::gemm::{gemm_nt, View};
use super::simd::F4;

/// Cholesky factor `A = L·Lᵀ` of the leading `n×n` block, written into its lower triangle
/// (the strict upper triangle is zeroed). Reads only the lower triangle. Returns `false` when `A`
/// is not positive definite. Left-looking by panels of [`CHOLESKY_BLOCK`] columns: each panel
/// first takes `−L[j0.., ..j0]·L[j0..j1, ..j0]ᵀ` through the product kernel (all earlier columns
/// at once), then is factored column by column.
pub fn cholesky_in_place(a: &mut DMatrix<f64>, n: usize) -> bool {
    factor_in_place(a, n, None)
}

/// The factorisation of [`cholesky_in_place`]; with `zero_below`, pivots up to it give zero
/// columns instead of failing.
fn factor_in_place(a: &mut DMatrix<f64>, n: usize, zero_below: Option<f64>) -> bool {
    let r = a.nrows();
    let s = a.as_mut_slice();
    let mut j0 = 0;
    while j0 < n {
        let j1 = (j0 + CHOLESKY_BLOCK).min(n);
        let (head, panel) = s.split_at_mut(j0 * r);
        if j0 > 0 {
            let l = View::new(&head[j0..], r);
            gemm_nt(&mut panel[j0..], r, n - j0, j1 - j0, l, l, j0, -1.0, false);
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
                axpy(&mut rest[at + c2..at + n], -column[c2], &column[c2..n]);
            }
        }
        j0 = j1;
    }
    for (j, column) in s.chunks_exact_mut(r).take(n).enumerate() {
        column[..j].fill(0.0);
    }
    true
}

/// [`cholesky_in_place`] for a positive semidefinite `A` (a sum of outer products): a pivot at or
/// below `64·ε·max A_jj` (rounding in a direction `A` does not see) gives a zero column, so
/// `A = L·Lᵀ` to rounding. Returns `false` only on a non-finite pivot.
pub fn cholesky_semidefinite_in_place(a: &mut DMatrix<f64>, n: usize) -> bool {
    let largest = (0..n).map(|j| a[(j, j)]).fold(0.0, f64::max);
    factor_in_place(a, n, Some(64.0 * f64::EPSILON * largest))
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
    symmetrize_slice(a.as_mut_slice(), r, n);
}

/// [`symmetrize`] on a column-major slice with `r` rows, in 4×4 tiles (pairs of tiles either side
/// of the diagonal, transposed in registers), the diagonal tiles and the ragged edge entry-wise.
pub fn symmetrize_slice(s: &mut [f64], r: usize, n: usize) {
    let n4 = n - n % tile::EDGE;
    for j0 in (0..n4).step_by(tile::EDGE) {
        for i0 in (j0 + tile::EDGE..n4).step_by(tile::EDGE) {
            let lower = tile::load(s, r, i0, j0);
            let upper = tile::transpose(&tile::load(s, r, j0, i0));
            let m = tile::average(&upper, &lower);
            tile::store(s, r, i0, j0, &m);
            tile::store(s, r, j0, i0, &tile::transpose(&m));
        }
    }
    for_remaining_pairs(n, n4, |i, j| {
        let v = 0.5 * (s[i * r + j] + s[j * r + i]);
        s[i * r + j] = v;
        s[j * r + i] = v;
    });
}

/// Copies the strict lower triangle of the leading `n×n` block onto the upper one (4×4 tiles as
/// in [`symmetrize_slice`]).
pub fn mirror_lower(a: &mut DMatrix<f64>, n: usize) {
    let r = a.nrows();
    let s = a.as_mut_slice();
    let n4 = n - n % tile::EDGE;
    for j0 in (0..n4).step_by(tile::EDGE) {
        for i0 in (j0 + tile::EDGE..n4).step_by(tile::EDGE) {
            let upper = tile::transpose(&tile::load(s, r, i0, j0));
            tile::store(s, r, j0, i0, &upper);
        }
    }
    for_remaining_pairs(n, n4, |i, j| s[i * r + j] = s[j * r + i]);
}

/// `dst = srcᵀ` for square `n×n` matrices (4×4 tiles).
pub fn transpose_into(src: &DMatrix<f64>, dst: &mut DMatrix<f64>) {
    let n = src.nrows();
    debug_assert!(src.ncols() == n && dst.nrows() == n && dst.ncols() == n);
    let (s, d) = (src.as_slice(), dst.as_mut_slice());
    let n4 = n - n % tile::EDGE;
    for j0 in (0..n4).step_by(tile::EDGE) {
        for i0 in (0..n4).step_by(tile::EDGE) {
            tile::store(d, n, j0, i0, &tile::transpose(&tile::load(s, n, i0, j0)));
        }
    }
    for j in 0..n {
        let rows = if j < n4 { n4..n } else { 0..n };
        for i in rows {
            d[i * n + j] = s[j * n + i];
        }
    }
}

/// Writes the transpose of the `rows×cols` block at `(r0, c0)` to the block at `(c0, r0)` of a
/// column-major slice with `ld` rows (the two blocks must not overlap), in 4×4 tiles.
pub fn copy_block_transposed(
    s: &mut [f64],
    ld: usize,
    r0: usize,
    c0: usize,
    rows: usize,
    cols: usize,
) {
    let (rows4, cols4) = (rows - rows % tile::EDGE, cols - cols % tile::EDGE);
    for b in (0..cols4).step_by(tile::EDGE) {
        for a in (0..rows4).step_by(tile::EDGE) {
            let t = tile::transpose(&tile::load(s, ld, r0 + a, c0 + b));
            tile::store(s, ld, c0 + b, r0 + a, &t);
        }
    }
    for b in 0..cols {
        let first = if b < cols4 { rows4 } else { 0 };
        for a in first..rows {
            s[(r0 + a) * ld + c0 + b] = s[(c0 + b) * ld + r0 + a];
        }
    }
}

/// `u[e·n + r] = Σ_t P[r, cols[t]]·h[6t + e]` (`r < n`, `e < 6`, `u` overwritten) from the lower
/// triangle of a symmetric column-major `n×n` `P`, without forming `P[:, cols]`: rows from
/// `cols[t]` down are read down its column, rows above along its row. Steps from `top_zero_from`
/// on have `h[6t..6t + 3] = 0` and update only `e ≥ 3`. Runs the eight-lane form of `avx512`
/// where the CPU has AVX-512F.
pub fn symmetric_columns_times_rows6(
    ps: &[f64],
    n: usize,
    cols: &[usize],
    h: &[f64],
    top_zero_from: usize,
    u: &mut [f64],
) {
    if super::avx512::available() {
        super::avx512::symmetric_columns_times_rows6(ps, n, cols, h, top_zero_from, u);
    } else {
        symmetric_columns_times_rows6_lanes(ps, n, cols, h, top_zero_from, u);
    }
}

/// [`symmetric_columns_times_rows6`] in blocks of eight rows, four lanes at a time.
pub(super) fn symmetric_columns_times_rows6_lanes(
    ps: &[f64],
    n: usize,
    cols: &[usize],
    h: &[f64],
    top_zero_from: usize,
    u: &mut [f64],
) {
    let split = top_zero_from.min(cols.len());
    let mut r0 = 0;
    while r0 + 8 <= n {
        store_block(u, n, r0, &symmetric_block::<2>(ps, n, r0, cols, h, split));
        r0 += 8;
    }
    if r0 + 4 <= n {
        store_block(u, n, r0, &symmetric_block::<1>(ps, n, r0, cols, h, split));
        r0 += 4;
    }
    for r in r0..n {
        for e in 0..6 {
            u[e * n + r] = cols
                .iter()
                .enumerate()
                .filter(|&(t, _)| e >= 3 || t < split)
                .map(|(t, &c)| symmetric_rows::<1>(ps, n, r, c)[0] * h[6 * t + e])
                .sum();
        }
    }
}

/// One step of [`symmetric_block`]: `acc[e] += P[r0.., c]·h[e]` for `e ≥ FIRST`.
#[inline(always)]
fn add_step<const V: usize, const FIRST: usize>(
    acc: &mut [[F4; V]; 6],
    ps: &[f64],
    n: usize,
    r0: usize,
    c: usize,
    h: &[f64],
) {
    let mut v = [F4::default(); V];
    for (q, vq) in v.iter_mut().enumerate() {
        *vq = F4::new(symmetric_rows::<4>(ps, n, r0 + 4 * q, c));
    }
    for e in FIRST..6 {
        let s = F4::splat(h[e]);
        for q in 0..V {
            acc[e][q] = s.mul_add(v[q], acc[e][q]);
        }
    }
}

/// Writes a block of sums at rows `r0..` of the six columns of `u` (`n` rows each).
#[inline(always)]
fn store_block<const V: usize>(u: &mut [f64], n: usize, r0: usize, acc: &[[F4; V]; 6]) {
    for (e, acc_e) in acc.iter().enumerate() {
        for (q, v) in acc_e.iter().enumerate() {
            v.store(&mut u[e * n + r0 + 4 * q..]);
        }
    }
}

/// `P[r0..r0 + R, c]` from the lower triangle: down column `c` when the rows are at or below the
/// diagonal, along row `c` (one entry per column) when above it, entry by entry across it.
#[inline(always)]
fn symmetric_rows<const R: usize>(ps: &[f64], n: usize, r0: usize, c: usize) -> [f64; R] {
    let mut v = [0.0; R];
    if c <= r0 {
        v.copy_from_slice(&ps[c * n + r0..][..R]);
    } else if c + 1 >= r0 + R {
        for (i, vi) in v.iter_mut().enumerate() {
            *vi = ps[(r0 + i) * n + c];
        }
    } else {
        for (i, vi) in v.iter_mut().enumerate() {
            let r = r0 + i;
            *vi = if r >= c { ps[c * n + r] } else { ps[r * n + c] };
        }
    }
    v
}

/// The sums of rows `r0..r0 + 4·V` of [`symmetric_columns_times_rows6`] over every step, in
/// `6·V` registers.
#[inline(always)]
fn symmetric_block<const V: usize>(
    ps: &[f64],
    n: usize,
    r0: usize,
    cols: &[usize],
    h: &[f64],
    split: usize,
) -> [[F4; V]; 6] {
    let mut acc = [[F4::default(); V]; 6];
    for (t, &c) in cols.iter().enumerate().take(split) {
        add_step::<V, 0>(&mut acc, ps, n, r0, c, &h[6 * t..6 * t + 6]);
    }
    for (t, &c) in cols.iter().enumerate().skip(split) {
        add_step::<V, 3>(&mut acc, ps, n, r0, c, &h[6 * t..6 * t + 6]);
    }
    acc
}

/// Calls `f(i, j)` (column `i`, row `j` of the upper entry; `j < i < n`) for the pairs the 4×4
/// tiles below `n4` do not cover: inside the diagonal tiles and in the ragged last rows.
fn for_remaining_pairs(n: usize, n4: usize, mut f: impl FnMut(usize, usize)) {
    for i in 1..n {
        let first = if i < n4 { i - i % tile::EDGE } else { 0 };
        for j in first..i {
            f(i, j);
        }
    }
}

/// 4×4 tiles of a column-major matrix in four-lane registers ([`F4`], one per column).
mod tile {
    use super::super::simd::{transpose4, F4};

    /// Tile edge.
    pub(in crate::filter) const EDGE: usize = 4;

    /// Four columns of four rows.
    pub struct Tile([F4; 4]);

    /// The tile at rows `r0..`, columns `c0..` of a column-major slice with `ld` rows.
    #[inline(always)]
    pub fn load(s: &[f64], ld: usize, r0: usize, c0: usize) -> Tile {
        let mut t = [F4::default(); 4];
        for (k, c) in t.iter_mut().enumerate() {
            *c = F4::load(&s[(c0 + k) * ld + r0..]);
        }
        Tile(t)
    }

    /// Writes `t` at rows `r0..`, columns `c0..`.
    #[inline(always)]
    pub fn store(s: &mut [f64], ld: usize, r0: usize, c0: usize, t: &Tile) {
        for (k, c) in t.0.iter().enumerate() {
            c.store(&mut s[(c0 + k) * ld + r0..]);
        }
    }

    /// `tᵀ`.
    #[inline(always)]
    pub fn transpose(t: &Tile) -> Tile {
        Tile(transpose4(t.0))
    }

    /// `(a + b)/2` entry-wise.
    #[inline(always)]
    pub fn average(a: &Tile, b: &Tile) -> Tile {
        let half = F4::splat(0.5);
        let mut t = [F4::default(); 4];
        for (k, c) in t.iter_mut().enumerate() {
            *c = half.mul(a.0[k].add(b.0[k]));
        }
        Tile(t)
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

/// A uniform draw in [−0.5, 0.5) from a 64-bit LCG (reproducible test matrices of the kernels).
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
    fn tiled_transposes_match_the_entrywise_definitions() {
        let mut seed = 5u64;
        let mut next = || uniform(&mut seed);
        for n in [1, 2, 3, 4, 5, 7, 8, 9, 13, 34, 102] {
            for extra in [0, 3] {
                let a = DMatrix::from_fn(n + extra, n + extra, |_, _| next());
                let mut sym = a.clone();
                symmetrize(&mut sym, n);
                let mut mir = a.clone();
                mirror_lower(&mut mir, n);
                for i in 0..n + extra {
                    for j in 0..n + extra {
                        let inside = i < n && j < n;
                        let want_sym = if inside && i != j {
                            0.5 * (a[(i, j)] + a[(j, i)])
                        } else {
                            a[(i, j)]
                        };
                        let want_mir = if inside && i < j {
                            a[(j, i)]
                        } else {
                            a[(i, j)]
                        };
                        assert_eq!(sym[(i, j)], want_sym, "symmetrize n = {n} ({i}, {j})");
                        assert_eq!(mir[(i, j)], want_mir, "mirror n = {n} ({i}, {j})");
                    }
                }
            }
            let a = DMatrix::from_fn(n, n, |_, _| next());
            let mut t = DMatrix::zeros(n, n);
            transpose_into(&a, &mut t);
            assert_eq!(t, a.transpose(), "transpose n = {n}");
            let mut sym = DMatrix::from_fn(n + 5, n + 5, |_, _| next());
            sym = &sym + sym.transpose();
            let mut lower_only = sym.clone();
            for j in 0..n + 5 {
                for i in 0..j {
                    lower_only[(i, j)] = f64::NAN;
                }
            }
            let m = n + 5;
            let cols: Vec<usize> = [0, 1, 2, 3, 4, 6, 7, 8, m - 4, m - 3, m - 2, m - 1]
                .into_iter()
                .filter(|&c| c < m)
                .collect();
            let h: Vec<f64> = (0..6 * cols.len())
                .map(|i| if i / 6 >= 7 && i % 6 < 3 { 0.0 } else { next() })
                .collect();
            // The dispatching kernel (AVX-512 where the CPU has it) and the four-lane one.
            for kernel in [
                symmetric_columns_times_rows6,
                symmetric_columns_times_rows6_lanes,
            ] {
                let mut u = vec![f64::NAN; 6 * m];
                kernel(lower_only.as_slice(), m, &cols, &h, 7, &mut u);
                for e in 0..6 {
                    for r in 0..m {
                        let want: f64 = (0..cols.len())
                            .map(|t| sym[(r, cols[t])] * h[6 * t + e])
                            .sum();
                        assert!(
                            (u[e * m + r] - want).abs() < 1e-14,
                            "symmetric product n = {n} row {r} column {e}"
                        );
                    }
                }
            }
            let mut b = DMatrix::from_fn(3 * n, 3 * n, |_, _| next());
            let before = b.clone();
            copy_block_transposed(b.as_mut_slice(), 3 * n, n, 0, 2 * n, n);
            for i in 0..3 * n {
                for j in 0..3 * n {
                    let want = if i < n && j >= n {
                        before[(j, i)]
                    } else {
                        before[(i, j)]
                    };
                    assert_eq!(b[(i, j)], want, "block transpose n = {n} ({i}, {j})");
                }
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
