//! The x86-64 forms: the portable tile bodies instantiated inside `avx2,fma` functions, and the
//! eight-lane AVX-512F kernels on intrinsics (masked loads and stores for ragged edges).
//!
//! The AVX-512 helpers are `#[inline(always)] unsafe fn`s without target features of their own:
//! they run only inlined into the `#[target_feature(enable = "avx512f")]` entry points. Every
//! pointer access stays inside the bounds the public functions in `lib.rs` checked.

use std::arch::x86_64::{
    __m512d, _mm256_loadu_pd, _mm256_permute2f128_pd, _mm256_storeu_pd, _mm256_unpackhi_pd,
    _mm256_unpacklo_pd, _mm512_fmadd_pd, _mm512_mask_storeu_pd, _mm512_maskz_loadu_pd,
    _mm512_set1_pd, _mm512_setzero_pd,
};

use super::{for_each_tile, portable, widest, Gathered, Product};

/// [`portable::product_tiles`] with fused multiply-adds on four-lane registers.
///
/// # Safety
/// The CPU must have AVX2 and FMA.
#[target_feature(enable = "avx2,fma")]
pub(crate) unsafe fn add_product_nt_avx2(c: &mut [f64], p: &Product) {
    portable::product_tiles::<true>(c, p);
}

/// [`portable::gathered_blocks`] with fused multiply-adds on four-lane registers.
///
/// # Safety
/// The CPU must have AVX2 and FMA.
#[target_feature(enable = "avx2,fma")]
pub(crate) unsafe fn add_columns_times_rows6_avx2(u: &mut [f64], g: &Gathered) {
    portable::gathered_blocks::<true>(u, g);
}

/// `super::mirror_lower`: each 4×4 tile strictly below the diagonal loaded as four columns,
/// transposed in registers (unpacks within the 128-bit halves, then half permutes) and stored as
/// four columns of its mirror; the rest as [`portable::mirror_rest`].
///
/// # Safety
/// The CPU must have AVX2 and FMA; the `n×n` block is inside `a` and `n ≤ ld` (checked by
/// `super::mirror_lower`).
#[target_feature(enable = "avx2,fma")]
pub(crate) unsafe fn mirror_lower_avx2(a: &mut [f64], ld: usize, n: usize) {
    let n4 = n - n % 4;
    let base = a.as_mut_ptr();
    for j in (0..n4).step_by(4) {
        for i in (j + 4..n4).step_by(4) {
            // SAFETY: rows i..i + 4 of columns j..j + 4, and rows j..j + 4 of columns i..i + 4,
            // are inside the checked `n×n` block (i + 4 ≤ n, j + 4 ≤ n, n ≤ ld); AVX.
            unsafe { transpose_tile(base, ld, (i, j), (j, i)) }
        }
    }
    portable::mirror_rest(a, ld, n);
}

/// Writes the transpose of the 4×4 tile at rows `from.0..`, columns `from.1..` to rows
/// `to.0..`, columns `to.1..` (four columns loaded, unpacks within the 128-bit halves, half
/// permutes, four columns stored).
///
/// # Safety
/// AVX; both tiles inside the allocation of `base` (leading dimension `ld`, rows + 4 ≤ ld).
#[inline(always)]
unsafe fn transpose_tile(base: *mut f64, ld: usize, from: (usize, usize), to: (usize, usize)) {
    // SAFETY: the caller's contract.
    unsafe {
        let col = |q: usize| _mm256_loadu_pd(base.add((from.1 + q) * ld + from.0));
        let (c0, c1, c2, c3) = (col(0), col(1), col(2), col(3));
        let (t0, t1) = (_mm256_unpacklo_pd(c0, c1), _mm256_unpackhi_pd(c0, c1));
        let (t2, t3) = (_mm256_unpacklo_pd(c2, c3), _mm256_unpackhi_pd(c2, c3));
        let rows = [
            _mm256_permute2f128_pd::<0x20>(t0, t2),
            _mm256_permute2f128_pd::<0x20>(t1, t3),
            _mm256_permute2f128_pd::<0x31>(t0, t2),
            _mm256_permute2f128_pd::<0x31>(t1, t3),
        ];
        for (r, &row) in rows.iter().enumerate() {
            _mm256_storeu_pd(base.add((to.1 + r) * ld + to.0), row);
        }
    }
}

/// `super::copy_block_transposed` by 4×4 tiles in registers, the ragged edges entry by entry.
///
/// # Safety
/// The CPU must have AVX2 and FMA; both blocks inside `a`, their rows within `ld`, and the row
/// ranges `r0..r0 + rows`, `c0..c0 + cols` disjoint (checked by `super::copy_block_transposed`).
#[target_feature(enable = "avx2,fma")]
pub(crate) unsafe fn copy_block_transposed_avx2(
    a: &mut [f64],
    ld: usize,
    (r0, c0): (usize, usize),
    (rows, cols): (usize, usize),
) {
    let (rows4, cols4) = (rows - rows % 4, cols - cols % 4);
    let base = a.as_mut_ptr();
    for b in (0..cols4).step_by(4) {
        for i in (0..rows4).step_by(4) {
            // SAFETY: the tile at (r0 + i, c0 + b) lies in the source block and its mirror at
            // (c0 + b, r0 + i) in the destination block, both checked; AVX.
            unsafe { transpose_tile(base, ld, (r0 + i, c0 + b), (c0 + b, r0 + i)) }
        }
    }
    portable::copy_transposed_rest(a, ld, (r0, c0), (rows, cols));
}

/// The mask of the first `len` lanes (`1 ≤ len ≤ 8`).
#[inline(always)]
fn mask(len: usize) -> u8 {
    (0xffu16 >> (8 - len)) as u8
}

/// The first `len` lanes (`len ≤ 8`) from `p`, zeros after.
///
/// # Safety
/// AVX-512F; `p[..len]` readable.
#[inline(always)]
unsafe fn load(p: *const f64, len: usize) -> __m512d {
    // SAFETY: the caller's contract (masked lanes are not read).
    unsafe { _mm512_maskz_loadu_pd(mask(len), p) }
}

/// Writes the first `len` lanes (`len ≤ 8`) to `p`.
///
/// # Safety
/// AVX-512F; `p[..len]` writable.
#[inline(always)]
unsafe fn store(v: __m512d, p: *mut f64, len: usize) {
    // SAFETY: the caller's contract (masked lanes are not written).
    unsafe { _mm512_mask_storeu_pd(p, mask(len), v) }
}

/// `x` in every lane.
///
/// # Safety
/// AVX-512F.
#[inline(always)]
unsafe fn splat(x: f64) -> __m512d {
    // SAFETY: AVX-512F (the caller's contract).
    unsafe { _mm512_set1_pd(x) }
}

/// `a·b + c`, fused.
///
/// # Safety
/// AVX-512F.
#[inline(always)]
unsafe fn fma(a: __m512d, b: __m512d, c: __m512d) -> __m512d {
    // SAFETY: AVX-512F (the caller's contract).
    unsafe { _mm512_fmadd_pd(a, b, c) }
}

/// Eight zero lanes.
///
/// # Safety
/// AVX-512F.
#[inline(always)]
unsafe fn zero() -> __m512d {
    // SAFETY: AVX-512F (the caller's contract).
    unsafe { _mm512_setzero_pd() }
}

/// `super::add_product_nt` in tiles of up to 24 rows (three registers) by eight columns.
///
/// # Safety
/// The CPU must have AVX-512F; `p`'s blocks inside `c`, `p.a.data`, `p.b.data` (checked by
/// `super::add_product_nt`).
#[target_feature(enable = "avx512f")]
pub(crate) unsafe fn add_product_nt_avx512(c: &mut [f64], p: &Product) {
    for_each_tile(
        p.rows,
        p.cols,
        p.lower,
        |r| r.min(24),
        |r| widest(r, 8),
        |i, j, rows, nr| {
            let t = Tile { p, i, j, rows };
            // SAFETY: AVX-512F (the enclosing function's feature); the tile is inside the
            // checked `rows × cols` block.
            unsafe {
                match (rows.div_ceil(8), nr) {
                    (3, 8) => t.run::<3, 8>(c),
                    (3, 4) => t.run::<3, 4>(c),
                    (3, 2) => t.run::<3, 2>(c),
                    (3, _) => t.run::<3, 1>(c),
                    (2, 8) => t.run::<2, 8>(c),
                    (2, 4) => t.run::<2, 4>(c),
                    (2, 2) => t.run::<2, 2>(c),
                    (2, _) => t.run::<2, 1>(c),
                    (_, 8) => t.run::<1, 8>(c),
                    (_, 4) => t.run::<1, 4>(c),
                    (_, 2) => t.run::<1, 2>(c),
                    (_, _) => t.run::<1, 1>(c),
                }
            }
        },
    );
}

/// One output tile: `rows` rows from `i` (`MV` registers, the last one partial) by `NR` columns
/// from `j`.
struct Tile<'p, 'a> {
    p: &'p Product<'a>,
    i: usize,
    j: usize,
    rows: usize,
}

impl Tile<'_, '_> {
    /// Rows in register `q`.
    #[inline(always)]
    fn len(&self, q: usize) -> usize {
        (self.rows - 8 * q).min(8)
    }

    /// # Safety
    /// AVX-512F; rows `i..i + rows` (`rows ≤ 8·MV`), columns `j..j + NR` inside the checked
    /// block.
    #[inline(always)]
    unsafe fn run<const MV: usize, const NR: usize>(&self, c: &mut [f64]) {
        let (p, i, j) = (self.p, self.i, self.j);
        let (a, b) = (p.a, p.b);
        debug_assert!((j + NR - 1) * p.ldc + i + self.rows <= c.len());
        // SAFETY: for t < k, A's rows i..i + rows and B's rows j..j + NR of column t are inside
        // the slices (`Operand::check` with rows, cols ≥ these), and so is C's tile (checked
        // against `ldc`, `rows`, `cols`); AVX-512F by the caller.
        unsafe {
            let mut acc = [[zero(); MV]; NR];
            for t in p.first_step(i, j)..p.k {
                let at = a.data.as_ptr().add(t * a.ld + i);
                let bt = b.data.as_ptr().add(t * b.ld + j);
                let mut av = [zero(); MV];
                for (q, v) in av.iter_mut().enumerate() {
                    *v = load(at.add(8 * q), self.len(q));
                }
                for (s, acc_s) in acc.iter_mut().enumerate() {
                    let bs = splat(*bt.add(s));
                    for q in 0..MV {
                        acc_s[q] = fma(bs, av[q], acc_s[q]);
                    }
                }
            }
            let alpha = splat(p.alpha);
            for (s, acc_s) in acc.iter().enumerate() {
                let out = c.as_mut_ptr().add((j + s) * p.ldc + i);
                for (q, &v) in acc_s.iter().enumerate() {
                    let o = out.add(8 * q);
                    store(fma(alpha, v, load(o, self.len(q))), o, self.len(q));
                }
            }
        }
    }
}

/// `super::add_columns_times_rows6` in blocks of up to 24 rows (three registers), six outputs.
///
/// # Safety
/// The CPU must have AVX-512F; every column of `g.p`, `g.h` and the six columns of `u` inside
/// their slices (checked by `super::add_columns_times_rows6`).
#[target_feature(enable = "avx512f")]
pub(crate) unsafe fn add_columns_times_rows6_avx512(u: &mut [f64], g: &Gathered) {
    let mut r0 = 0;
    while r0 < g.rows {
        let rows = (g.rows - r0).min(24);
        let b = Block { g, r0, rows };
        // SAFETY: AVX-512F (this function's feature); rows r0..r0 + rows < g.rows.
        unsafe {
            match rows.div_ceil(8) {
                3 => b.run::<3>(u),
                2 => b.run::<2>(u),
                _ => b.run::<1>(u),
            }
        }
        r0 += rows;
    }
}

/// Rows `r0..r0 + rows` of the six output columns.
struct Block<'g, 'a> {
    g: &'g Gathered<'a>,
    r0: usize,
    rows: usize,
}

impl Block<'_, '_> {
    /// Rows in register `q`.
    #[inline(always)]
    fn len(&self, q: usize) -> usize {
        (self.rows - 8 * q).min(8)
    }

    /// # Safety
    /// AVX-512F; `r0 + rows ≤ g.rows`, `rows ≤ 8·MV`.
    #[inline(always)]
    unsafe fn run<const MV: usize>(&self, u: &mut [f64]) {
        let g = self.g;
        // SAFETY: `cols[t]·ldp + rows ≤ p.len()` for every t, `6·len(cols) ≤ h.len()`,
        // `5·ldu + rows ≤ u.len()` (checked by the caller); AVX-512F.
        unsafe {
            let mut acc = [[zero(); MV]; 6];
            for (t, &c) in g.cols.iter().enumerate() {
                let col = g.p.as_ptr().add(c * g.ldp + self.r0);
                let mut v = [zero(); MV];
                for (q, vq) in v.iter_mut().enumerate() {
                    *vq = load(col.add(8 * q), self.len(q));
                }
                let ht = g.h.as_ptr().add(6 * t);
                let first = if t < g.split { 0 } else { 3 };
                for (e, acc_e) in acc.iter_mut().enumerate().skip(first) {
                    let s = splat(*ht.add(e));
                    for q in 0..MV {
                        acc_e[q] = fma(s, v[q], acc_e[q]);
                    }
                }
            }
            let one = splat(1.0);
            for (e, acc_e) in acc.iter().enumerate() {
                let out = u.as_mut_ptr().add(e * g.ldu + self.r0);
                for (q, &v) in acc_e.iter().enumerate() {
                    let o = out.add(8 * q);
                    store(fma(one, v, load(o, self.len(q))), o, self.len(q));
                }
            }
        }
    }
}
