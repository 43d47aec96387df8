//! The tile bodies on plain arrays (safe code), written once: [`add_product_nt`] and
//! [`add_columns_times_rows6`] run them for the build's baseline target, and `x86` instantiates
//! them inside `#[target_feature(enable = "avx2,fma")]` functions with `FUSED` (fused
//! multiply-adds), where LLVM keeps the accumulators in ymm registers.

use super::{for_each_tile, widest, Gathered, Product};

/// `a·x + y`: fused with `FUSED` (one instruction where the caller enables FMA), else a product
/// and a sum (a software fused multiply-add would be far slower).
#[inline(always)]
fn fmadd<const FUSED: bool>(a: f64, x: f64, y: f64) -> f64 {
    if FUSED {
        a.mul_add(x, y)
    } else {
        a * x + y
    }
}

/// Tiles of up to 8 rows by 4 columns (8 accumulators of four lanes).
pub(crate) fn add_product_nt(c: &mut [f64], p: &Product) {
    product_tiles::<false>(c, p);
}

/// The tiling of [`add_product_nt`], for either kind of multiply-add.
#[inline(always)]
pub(crate) fn product_tiles<const FUSED: bool>(c: &mut [f64], p: &Product) {
    for_each_tile(
        p.rows,
        p.cols,
        p.lower,
        |r| widest(r, 8),
        |r| widest(r, 4),
        |i, j, mr, nr| match (mr, nr) {
            (8, 4) => product_tile::<8, 4, FUSED>(c, p, i, j),
            (8, 2) => product_tile::<8, 2, FUSED>(c, p, i, j),
            (8, _) => product_tile::<8, 1, FUSED>(c, p, i, j),
            (4, 4) => product_tile::<4, 4, FUSED>(c, p, i, j),
            (4, 2) => product_tile::<4, 2, FUSED>(c, p, i, j),
            (4, _) => product_tile::<4, 1, FUSED>(c, p, i, j),
            (2, 4) => product_tile::<2, 4, FUSED>(c, p, i, j),
            (2, 2) => product_tile::<2, 2, FUSED>(c, p, i, j),
            (2, _) => product_tile::<2, 1, FUSED>(c, p, i, j),
            (_, 4) => product_tile::<1, 4, FUSED>(c, p, i, j),
            (_, 2) => product_tile::<1, 2, FUSED>(c, p, i, j),
            (_, _) => product_tile::<1, 1, FUSED>(c, p, i, j),
        },
    );
}

/// `C[i..i+MR, j..j+NR] += α·Σ_t A[i..i+MR, t]·B[j..j+NR, t]ᵀ`, the sums in registers.
#[inline(always)]
fn product_tile<const MR: usize, const NR: usize, const FUSED: bool>(
    c: &mut [f64],
    p: &Product,
    i: usize,
    j: usize,
) {
    let (a, b) = (p.a, p.b);
    let mut acc = [[0.0f64; MR]; NR];
    for t in p.first_step(i, j)..p.k {
        let at: &[f64; MR] = a.data[t * a.ld + i..][..MR].try_into().unwrap();
        let bt: &[f64; NR] = b.data[t * b.ld + j..][..NR].try_into().unwrap();
        for q in 0..NR {
            for r in 0..MR {
                acc[q][r] = fmadd::<FUSED>(bt[q], at[r], acc[q][r]);
            }
        }
    }
    for (q, acc_q) in acc.iter().enumerate() {
        let out: &mut [f64; MR] = (&mut c[(j + q) * p.ldc + i..][..MR]).try_into().unwrap();
        for r in 0..MR {
            out[r] = fmadd::<FUSED>(p.alpha, acc_q[r], out[r]);
        }
    }
}

/// Blocks of up to 8 rows, six outputs each (12 accumulators of four lanes).
pub(crate) fn add_columns_times_rows6(u: &mut [f64], g: &Gathered) {
    gathered_blocks::<false>(u, g);
}

/// The blocking of [`add_columns_times_rows6`], for either kind of multiply-add.
#[inline(always)]
pub(crate) fn gathered_blocks<const FUSED: bool>(u: &mut [f64], g: &Gathered) {
    let mut r0 = 0;
    while r0 < g.rows {
        let mr = widest(g.rows - r0, 8);
        match mr {
            8 => gathered_block::<8, FUSED>(u, g, r0),
            4 => gathered_block::<4, FUSED>(u, g, r0),
            2 => gathered_block::<2, FUSED>(u, g, r0),
            _ => gathered_block::<1, FUSED>(u, g, r0),
        }
        r0 += mr;
    }
}

/// Rows `r0..r0 + MR` of the six output columns.
#[inline(always)]
fn gathered_block<const MR: usize, const FUSED: bool>(u: &mut [f64], g: &Gathered, r0: usize) {
    let mut acc = [[0.0f64; MR]; 6];
    for t in 0..g.split {
        gathered_step::<MR, 0, FUSED>(&mut acc, g, r0, t);
    }
    for t in g.split..g.cols.len() {
        gathered_step::<MR, 3, FUSED>(&mut acc, g, r0, t);
    }
    for (e, acc_e) in acc.iter().enumerate() {
        let out: &mut [f64; MR] = (&mut u[e * g.ldu + r0..][..MR]).try_into().unwrap();
        for r in 0..MR {
            out[r] += acc_e[r];
        }
    }
}

/// One step of [`gathered_block`]: `acc[e] += P[r0.., cols[t]]·h[6t + e]` for `e ≥ FIRST`.
#[inline(always)]
fn gathered_step<const MR: usize, const FIRST: usize, const FUSED: bool>(
    acc: &mut [[f64; MR]; 6],
    g: &Gathered,
    r0: usize,
    t: usize,
) {
    let c = g.cols[t];
    let v: &[f64; MR] = g.p[c * g.ldp + r0..][..MR].try_into().unwrap();
    let ht: &[f64; 6] = g.h[6 * t..6 * t + 6].try_into().unwrap();
    for e in FIRST..6 {
        for r in 0..MR {
            acc[e][r] = fmadd::<FUSED>(ht[e], v[r], acc[e][r]);
        }
    }
}

/// Tile edge of [`mirror_lower`].
const EDGE: usize = 4;

/// `super::mirror_lower` for the build's baseline target.
pub(crate) fn mirror_lower(a: &mut [f64], ld: usize, n: usize) {
    mirror_tiles(a, ld, n);
}

/// The tiles of `super::mirror_lower`: every 4×4 tile strictly below the diagonal, transposed
/// onto its mirror, then the entries inside the diagonal tiles and of the ragged last rows.
#[inline(always)]
pub(crate) fn mirror_tiles(a: &mut [f64], ld: usize, n: usize) {
    let n4 = n - n % EDGE;
    for j in (0..n4).step_by(EDGE) {
        for i in (j + EDGE..n4).step_by(EDGE) {
            let mut t = [[0.0f64; EDGE]; EDGE];
            for q in 0..EDGE {
                let col: &[f64; EDGE] = a[(j + q) * ld + i..][..EDGE].try_into().unwrap();
                for r in 0..EDGE {
                    t[r][q] = col[r];
                }
            }
            for (r, row) in t.iter().enumerate() {
                a[(i + r) * ld + j..][..EDGE].copy_from_slice(row);
            }
        }
    }
    mirror_rest(a, ld, n);
}

/// The entries of `super::mirror_lower` outside the 4×4 tiles strictly below the diagonal:
/// inside the diagonal tiles and in the ragged last rows.
#[inline(always)]
pub(crate) fn mirror_rest(a: &mut [f64], ld: usize, n: usize) {
    let n4 = n - n % EDGE;
    for j in 0..n {
        let from = if j < n4 { j - j % EDGE } else { 0 };
        for i in from..j {
            a[j * ld + i] = a[i * ld + j];
        }
    }
}

/// `super::copy_block_transposed` entry by entry.
pub(crate) fn copy_block_transposed(
    a: &mut [f64],
    ld: usize,
    (r0, c0): (usize, usize),
    (rows, cols): (usize, usize),
) {
    for b in 0..cols {
        for i in 0..rows {
            a[(r0 + i) * ld + c0 + b] = a[(c0 + b) * ld + r0 + i];
        }
    }
}

/// The entries of `super::copy_block_transposed` outside its whole 4×4 tiles.
#[inline(always)]
pub(crate) fn copy_transposed_rest(
    a: &mut [f64],
    ld: usize,
    (r0, c0): (usize, usize),
    (rows, cols): (usize, usize),
) {
    let (rows4, cols4) = (rows - rows % EDGE, cols - cols % EDGE);
    for b in 0..cols {
        let first = if b < cols4 { rows4 } else { 0 };
        for i in first..rows {
            a[(r0 + i) * ld + c0 + b] = a[(c0 + b) * ld + r0 + i];
        }
    }
}
