//! AVX-512 forms of the two kernels that carry most of the arithmetic (`gemm::gemm_nt` and
//! `linalg::symmetric_columns_times_rows6`), chosen at run time when the CPU has AVX-512F: eight
//! lanes, 32 registers, masked loads and stores for ragged edges, gathers for P's upper triangle.
//! `LGEKF_NO_AVX512=1` in the environment keeps the four-lane kernels (for comparisons).
//! Each kernel checks once that every lane it will touch is inside its slices, then runs on raw
//! pointers.

use super::gemm::View;

/// Whether the AVX-512 kernels run: the CPU has AVX-512F and `LGEKF_NO_AVX512` is unset or `0`.
pub fn available() -> bool {
    static ON: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    *ON.get_or_init(|| {
        let off = std::env::var("LGEKF_NO_AVX512").is_ok_and(|v| v != "0");
        detected() && !off
    })
}

#[cfg(target_arch = "x86_64")]
fn detected() -> bool {
    std::arch::is_x86_feature_detected!("avx512f")
}

#[cfg(not(target_arch = "x86_64"))]
fn detected() -> bool {
    false
}

/// `gemm::gemm_nt` in eight lanes. Panics unless [`available`].
#[allow(clippy::too_many_arguments)]
#[cfg_attr(not(target_arch = "x86_64"), allow(unused_variables))]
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
    assert!(available());
    #[cfg(target_arch = "x86_64")]
    // SAFETY: the CPU has AVX-512F (checked by `available`).
    unsafe {
        x86::gemm_nt(c, ldc, m, cols, a, b, k, alpha, lower)
    }
}

/// `linalg::symmetric_columns_times_rows6` in eight lanes. Panics unless [`available`].
#[cfg_attr(not(target_arch = "x86_64"), allow(unused_variables))]
pub fn symmetric_columns_times_rows6(
    ps: &[f64],
    n: usize,
    cols: &[usize],
    h: &[f64],
    top_zero_from: usize,
    u: &mut [f64],
) {
    assert!(available());
    #[cfg(target_arch = "x86_64")]
    // SAFETY: the CPU has AVX-512F (checked by `available`).
    unsafe {
        x86::symmetric_columns_times_rows6(ps, n, cols, h, top_zero_from, u)
    }
}

#[cfg(target_arch = "x86_64")]
mod x86 {
    //! The helpers are `#[inline(always)] unsafe fn`s without their own target features: they
    //! run only inlined into the `#[target_feature(enable = "avx512f")]` entry points.

    use std::arch::x86_64::{
        __m512d, __m512i, _mm512_fmadd_pd, _mm512_mask_i64gather_pd, _mm512_mask_storeu_pd,
        _mm512_maskz_loadu_pd, _mm512_set1_pd, _mm512_set_epi64, _mm512_setzero_pd,
    };

    use super::super::gemm::{for_each_tile, widest};
    use super::View;

    /// The mask of the first `len` lanes (`len ≤ 8`).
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
        unsafe { _mm512_maskz_loadu_pd(mask(len), p) }
    }

    /// Writes the first `len` lanes (`len ≤ 8`) to `p`.
    ///
    /// # Safety
    /// AVX-512F; `p[..len]` writable.
    #[inline(always)]
    unsafe fn store(v: __m512d, p: *mut f64, len: usize) {
        unsafe { _mm512_mask_storeu_pd(p, mask(len), v) }
    }

    /// `x` in every lane.
    ///
    /// # Safety
    /// AVX-512F.
    #[inline(always)]
    unsafe fn splat(x: f64) -> __m512d {
        unsafe { _mm512_set1_pd(x) }
    }

    /// `a·b + c`, fused.
    ///
    /// # Safety
    /// AVX-512F.
    #[inline(always)]
    unsafe fn fma(a: __m512d, b: __m512d, c: __m512d) -> __m512d {
        unsafe { _mm512_fmadd_pd(a, b, c) }
    }

    /// Eight zero lanes.
    ///
    /// # Safety
    /// AVX-512F.
    #[inline(always)]
    unsafe fn zero() -> __m512d {
        unsafe { _mm512_setzero_pd() }
    }

    /// See `super::gemm_nt`: tiles of up to 24 rows (three registers) by eight columns.
    ///
    /// # Safety
    /// The CPU must have AVX-512F.
    #[allow(clippy::too_many_arguments)]
    #[target_feature(enable = "avx512f")]
    pub(super) unsafe fn gemm_nt(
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
        let mr = |r: usize| r.min(24);
        let nr = |r| widest(r, &[8, 4, 2, 1]);
        for_each_tile(m, cols, lower, mr, nr, |i, j, rows, nr| {
            let t = Tile {
                ldc,
                i,
                j,
                a,
                b,
                k,
                alpha,
                rows,
            };
            // SAFETY: AVX-512F (the caller's feature; the closure inherits it).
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
        });
    }

    /// One output tile: `rows` rows from `i` (`MV` registers, the last one partial) by `NR`
    /// columns from `j`.
    #[derive(Clone, Copy)]
    struct Tile<'a> {
        ldc: usize,
        i: usize,
        j: usize,
        a: View<'a>,
        b: View<'a>,
        k: usize,
        alpha: f64,
        rows: usize,
    }

    impl Tile<'_> {
        /// # Safety
        /// AVX-512F.
        #[inline(always)]
        unsafe fn run<const MV: usize, const NR: usize>(self, c: &mut [f64]) {
            let (a, b) = (self.a, self.b);
            let (i, j, rows) = (self.i, self.j, self.rows);
            let len = |q: usize| (rows - 8 * q).min(8);
            let first = (if a.upper { i } else { 0 }).max(if b.upper { j } else { 0 });
            // Every access below is inside these bounds.
            if first < self.k {
                assert!((self.k - 1) * a.ld + i + rows <= a.data.len());
                assert!((self.k - 1) * b.ld + j + NR <= b.data.len());
            }
            assert!((j + NR - 1) * self.ldc + i + rows <= c.len());
            unsafe {
                let mut acc = [[zero(); MV]; NR];
                for t in first..self.k {
                    let at = a.data.as_ptr().add(t * a.ld + i);
                    let bt = b.data.as_ptr().add(t * b.ld + j);
                    let mut av = [zero(); MV];
                    for (q, v) in av.iter_mut().enumerate() {
                        *v = load(at.add(8 * q), len(q));
                    }
                    for (p, acc_p) in acc.iter_mut().enumerate() {
                        let s = splat(*bt.add(p));
                        for q in 0..MV {
                            acc_p[q] = fma(s, av[q], acc_p[q]);
                        }
                    }
                }
                let alpha = splat(self.alpha);
                for (p, acc_p) in acc.iter().enumerate() {
                    let out = c.as_mut_ptr().add((j + p) * self.ldc + i);
                    for (q, &v) in acc_p.iter().enumerate() {
                        let o = out.add(8 * q);
                        store(fma(alpha, v, load(o, len(q))), o, len(q));
                    }
                }
            }
        }
    }

    /// See `super::symmetric_columns_times_rows6`: blocks of up to 24 rows, six outputs each.
    ///
    /// # Safety
    /// The CPU must have AVX-512F.
    #[target_feature(enable = "avx512f")]
    pub(super) unsafe fn symmetric_columns_times_rows6(
        ps: &[f64],
        n: usize,
        cols: &[usize],
        h: &[f64],
        top_zero_from: usize,
        u: &mut [f64],
    ) {
        assert!(ps.len() >= n * n && u.len() >= 6 * n && h.len() >= 6 * cols.len());
        assert!(cols.iter().all(|&c| c < n));
        let split = top_zero_from.min(cols.len());
        let stride = n as i64;
        let b = Block {
            ps,
            n,
            r0: 0,
            rows: 0,
            cols,
            h,
            split,
            down_rows: _mm512_set_epi64(
                7 * stride,
                6 * stride,
                5 * stride,
                4 * stride,
                3 * stride,
                2 * stride,
                stride,
                0,
            ),
        };
        let mut r0 = 0;
        while r0 < n {
            let rows = (n - r0).min(24);
            let b = Block { r0, rows, ..b };
            // SAFETY: AVX-512F; the asserts above bound every access (rows < n, cols < n).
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
    #[derive(Clone, Copy)]
    struct Block<'a> {
        ps: &'a [f64],
        n: usize,
        r0: usize,
        rows: usize,
        cols: &'a [usize],
        h: &'a [f64],
        split: usize,
        /// `8·i·n` bytes: the offsets of eight consecutive rows along a row of P.
        down_rows: __m512i,
    }

    impl Block<'_> {
        /// # Safety
        /// AVX-512F; `ps` holds `n²`, `u` `6·n`, `h` `6·cols.len()` values and every column is
        /// below `n`.
        #[inline(always)]
        unsafe fn run<const MV: usize>(self, u: &mut [f64]) {
            unsafe {
                let mut acc = [[zero(); MV]; 6];
                for (t, &c) in self.cols.iter().enumerate() {
                    let mut v = [zero(); MV];
                    for (q, vq) in v.iter_mut().enumerate() {
                        *vq = self.rows_of(c, self.r0 + 8 * q, self.len(q));
                    }
                    let ht = self.h.as_ptr().add(6 * t);
                    let first = if t < self.split { 0 } else { 3 };
                    for (e, acc_e) in acc.iter_mut().enumerate().skip(first) {
                        let s = splat(*ht.add(e));
                        for q in 0..MV {
                            acc_e[q] = fma(s, v[q], acc_e[q]);
                        }
                    }
                }
                for (e, acc_e) in acc.iter().enumerate() {
                    for (q, &v) in acc_e.iter().enumerate() {
                        store(
                            v,
                            u.as_mut_ptr().add(e * self.n + self.r0 + 8 * q),
                            self.len(q),
                        );
                    }
                }
            }
        }

        /// Rows in register `q`.
        #[inline(always)]
        fn len(&self, q: usize) -> usize {
            (self.rows - 8 * q).min(8)
        }

        /// `P[r..r + len, c]` from the lower triangle: down column `c` at or below the diagonal,
        /// gathered along row `c` above it, entry by entry across it.
        ///
        /// # Safety
        /// AVX-512F; `r + len ≤ n`, `c < n`, `ps` holds `n²` values.
        #[inline(always)]
        unsafe fn rows_of(&self, c: usize, r: usize, len: usize) -> __m512d {
            let (ps, n) = (self.ps.as_ptr(), self.n);
            unsafe {
                if c <= r {
                    load(ps.add(c * n + r), len)
                } else if c + 1 >= r + len {
                    _mm512_mask_i64gather_pd::<8>(
                        zero(),
                        mask(len),
                        self.down_rows,
                        ps.add(r * n + c),
                    )
                } else {
                    let mut v = [0.0; 8];
                    for (i, vi) in v.iter_mut().enumerate().take(len) {
                        let ri = r + i;
                        *vi = if ri >= c {
                            *ps.add(c * n + ri)
                        } else {
                            *ps.add(ri * n + c)
                        };
                    }
                    load(v.as_ptr(), len)
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::gemm::{gemm_nt_lanes, View};
    use super::super::linalg::{symmetric_columns_times_rows6_lanes, uniform};
    use super::*;
    use nalgebra::DMatrix;

    fn view(x: &DMatrix<f64>, upper: bool) -> View<'_> {
        View {
            upper,
            ..View::of(x, 0, 0)
        }
    }

    /// On a CPU without AVX-512 there is nothing to compare; the four-lane kernels' own tests
    /// still run.
    fn skip() -> bool {
        if !available() {
            eprintln!(
                "no AVX-512 on this CPU (or LGEKF_NO_AVX512 set): eight-lane kernels not run"
            );
            return true;
        }
        false
    }

    #[test]
    fn eight_lane_product_matches_the_four_lane_one() {
        if skip() {
            return;
        }
        let mut seed = 5;
        for &(m, cols, k) in &[(1, 1, 1), (7, 3, 2), (9, 5, 12), (25, 6, 7), (102, 102, 12)] {
            for (lower, a_upper, b_upper) in [
                (false, false, false),
                (true, false, false),
                (false, true, false),
                (false, false, true),
            ] {
                let a = DMatrix::from_fn(m + 3, k.max(m) + 1, |r, t| {
                    if a_upper && t < r {
                        0.0
                    } else {
                        uniform(&mut seed)
                    }
                });
                let b = DMatrix::from_fn(cols + 2, k.max(cols) + 1, |r, t| {
                    if b_upper && t < r {
                        0.0
                    } else {
                        uniform(&mut seed)
                    }
                });
                let c0 = DMatrix::from_fn(m + 1, cols, |_, _| uniform(&mut seed));
                let (mut want, mut got) = (c0.clone(), c0.clone());
                let args = (m + 1, m, cols, view(&a, a_upper), view(&b, b_upper), k);
                gemm_nt_lanes(
                    want.as_mut_slice(),
                    args.0,
                    args.1,
                    args.2,
                    args.3,
                    args.4,
                    args.5,
                    -0.7,
                    lower,
                );
                gemm_nt(
                    got.as_mut_slice(),
                    args.0,
                    args.1,
                    args.2,
                    args.3,
                    args.4,
                    args.5,
                    -0.7,
                    lower,
                );
                for j in 0..cols {
                    for i in 0..=m {
                        let exact = !lower || i >= j;
                        if exact || i == m {
                            assert!(
                                (got[(i, j)] - want[(i, j)]).abs() < 1e-13,
                                "{m}×{cols}×{k} lower {lower} at ({i},{j})"
                            );
                        }
                    }
                }
                // The row past `m` belongs to the caller and must be untouched.
                assert_eq!(got.row(m), c0.row(m));
            }
        }
    }

    #[test]
    fn eight_lane_symmetric_product_matches_the_four_lane_one() {
        if skip() {
            return;
        }
        let mut seed = 9;
        for n in [1, 5, 8, 13, 24, 31, 102] {
            let full = DMatrix::from_fn(n, n, |_, _| uniform(&mut seed));
            let lower_only =
                DMatrix::from_fn(n, n, |i, j| if i >= j { full[(i, j)] } else { f64::NAN });
            let cols: Vec<usize> = (0..n).filter(|c| c % 3 != 1).collect();
            let h: Vec<f64> = (0..6 * cols.len()).map(|_| uniform(&mut seed)).collect();
            let split = 2 * cols.len() / 3;
            let (mut want, mut got) = (vec![0.0; 6 * n], vec![1.0; 6 * n]);
            symmetric_columns_times_rows6_lanes(
                lower_only.as_slice(),
                n,
                &cols,
                &h,
                split,
                &mut want,
            );
            symmetric_columns_times_rows6(lower_only.as_slice(), n, &cols, &h, split, &mut got);
            for (g, w) in got.iter().zip(&want) {
                assert!((g - w).abs() < 1e-13, "n = {n}: {g} vs {w}");
            }
        }
    }
}
