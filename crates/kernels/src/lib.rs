//! The filter's dense product kernels, chosen at run time, with all of their `unsafe` here.
//!
//! Two products carry most of the arithmetic of a frame: `C += α·A·Bᵀ` on column-major blocks
//! ([`add_product_nt`]: the covariance downdates `P − W·Wᵀ`, the `p×p` chain of the marker
//! update, the panels of a blocked Cholesky) and the IMU's `P·Hᵀ` over the columns of one
//! kinematic path ([`add_columns_times_rows6`]). Both run in register tiles (no packing, no
//! allocation) in one of three forms ([`Kernel`]):
//! - [`Kernel::Avx512`]: eight-lane registers, masked loads and stores on ragged edges;
//! - [`Kernel::Avx2`]: the portable tile body compiled inside `#[target_feature(enable =
//!   "avx2,fma")]` functions (four-lane fused multiply-adds);
//! - [`Kernel::Portable`]: the same body without target features (any CPU).
//!
//! The best form the CPU has is chosen once ([`selected`]); `LGEKF_KERNEL=portable|avx2|avx512`
//! in the environment forces one (for benchmarks), [`with_kernel`] forces one on the calling
//! thread (for tests). Every public function is safe: it checks once that every entry it will
//! touch is inside its slices, then runs the chosen form.

use std::cell::Cell;
use std::sync::OnceLock;

mod portable;
#[cfg(target_arch = "x86_64")]
mod x86;

/// One form of the kernels.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Kernel {
    /// Plain arrays the compiler vectorises for the build's baseline target (SSE2 on x86-64).
    Portable,
    /// Four lanes with fused multiply-adds (x86-64 with AVX2 and FMA).
    Avx2,
    /// Eight lanes with masks (x86-64 with AVX-512F, AVX2 and FMA).
    Avx512,
}

impl Kernel {
    /// Every form, from the most portable.
    pub const ALL: [Kernel; 3] = [Kernel::Portable, Kernel::Avx2, Kernel::Avx512];

    /// Whether this CPU can run the form.
    pub fn available(self) -> bool {
        match self {
            Kernel::Portable => true,
            #[cfg(target_arch = "x86_64")]
            Kernel::Avx2 => {
                std::arch::is_x86_feature_detected!("avx2")
                    && std::arch::is_x86_feature_detected!("fma")
            }
            #[cfg(target_arch = "x86_64")]
            Kernel::Avx512 => {
                // The copies of this form are the four-lane ones (every AVX-512F CPU has them).
                std::arch::is_x86_feature_detected!("avx512f") && Kernel::Avx2.available()
            }
            #[cfg(not(target_arch = "x86_64"))]
            _ => false,
        }
    }

    /// The fastest form this CPU can run.
    pub fn best() -> Kernel {
        [Kernel::Avx512, Kernel::Avx2]
            .into_iter()
            .find(|k| k.available())
            .unwrap_or(Kernel::Portable)
    }

    /// The form named `portable`, `avx2` or `avx512` (the values of `LGEKF_KERNEL`).
    pub fn from_name(name: &str) -> Option<Kernel> {
        match name.trim().to_ascii_lowercase().as_str() {
            "portable" => Some(Kernel::Portable),
            "avx2" => Some(Kernel::Avx2),
            "avx512" => Some(Kernel::Avx512),
            _ => None,
        }
    }

    /// The name [`Kernel::from_name`] reads.
    pub fn name(self) -> &'static str {
        match self {
            Kernel::Portable => "portable",
            Kernel::Avx2 => "avx2",
            Kernel::Avx512 => "avx512",
        }
    }
}

/// The process-wide form: `LGEKF_KERNEL` when set to an available form, else [`Kernel::best`]
/// (an unknown or unavailable name is reported once on stderr). Decided on the first call.
fn process_kernel() -> Kernel {
    static SELECTED: OnceLock<Kernel> = OnceLock::new();
    *SELECTED.get_or_init(|| match std::env::var("LGEKF_KERNEL") {
        Ok(name) => match Kernel::from_name(&name) {
            Some(k) if k.available() => k,
            _ => {
                let best = Kernel::best();
                eprintln!(
                    "LGEKF_KERNEL={name}: not a form this CPU runs (portable|avx2|avx512); using {}",
                    best.name()
                );
                best
            }
        },
        Err(_) => Kernel::best(),
    })
}

thread_local! {
    /// The form [`with_kernel`] forces on this thread.
    static FORCED: Cell<Option<Kernel>> = const { Cell::new(None) };
}

/// The form the kernels run on this thread: the one [`with_kernel`] forces, else the process's.
pub fn selected() -> Kernel {
    FORCED.with(Cell::get).unwrap_or_else(process_kernel)
}

/// Runs `f` with every kernel call of this thread in form `kernel` (restored afterwards, also on
/// panic). Panics when the CPU cannot run `kernel` ([`Kernel::available`]).
pub fn with_kernel<R>(kernel: Kernel, f: impl FnOnce() -> R) -> R {
    assert!(
        kernel.available(),
        "kernel {} is not available on this CPU",
        kernel.name()
    );
    struct Restore(Option<Kernel>);
    impl Drop for Restore {
        fn drop(&mut self) {
            FORCED.with(|c| c.set(self.0));
        }
    }
    let _restore = Restore(FORCED.with(|c| c.replace(Some(kernel))));
    f()
}

/// An operand of [`add_product_nt`]: a column-major block, entry `(r, t)` at `data[t·ld + r]`,
/// general or upper triangular.
#[derive(Clone, Copy, Debug)]
pub struct Operand<'a> {
    /// Column-major entries from the block's first one.
    pub data: &'a [f64],
    /// Leading dimension (distance between columns).
    pub ld: usize,
    /// Upper triangular: `(r, t)` is zero for `t < r`, so products skip those steps.
    pub upper: bool,
}

impl<'a> Operand<'a> {
    /// A general block.
    pub fn new(data: &'a [f64], ld: usize) -> Operand<'a> {
        Operand {
            data,
            ld,
            upper: false,
        }
    }

    /// An upper triangular block.
    pub fn upper(data: &'a [f64], ld: usize) -> Operand<'a> {
        Operand {
            data,
            ld,
            upper: true,
        }
    }

    /// Panics unless rows `..rows` of columns `..k` are inside `data` (`rows ≤ ld`).
    fn check(&self, rows: usize, k: usize, what: &str) {
        assert!(
            rows <= self.ld,
            "{what}: {rows} rows over leading dimension {}",
            self.ld
        );
        assert!(
            (k - 1) * self.ld + rows <= self.data.len(),
            "{what}: {rows}×{k} block outside {} entries (ld {})",
            self.data.len(),
            self.ld
        );
    }
}

/// `C[i, j] += α·Σ_{t<k} A[i, t]·B[j, t]` for `i < rows`, `j < cols` (eq. `C += α·A·Bᵀ`), `c`
/// column-major with leading dimension `ldc`. Steps where a triangular operand is zero for a
/// whole tile are skipped. With `lower`, only tiles reaching the diagonal or below are computed:
/// entries with `i ≥ j` are exact, some just above the diagonal (inside the diagonal tiles) are
/// also updated, the rest are untouched (callers mirror the lower triangle afterwards).
///
/// Panics when a block is outside its slice or a leading dimension is below its block's rows.
#[allow(clippy::too_many_arguments)]
pub fn add_product_nt(
    c: &mut [f64],
    ldc: usize,
    rows: usize,
    cols: usize,
    alpha: f64,
    a: Operand,
    b: Operand,
    k: usize,
    lower: bool,
) {
    if rows == 0 || cols == 0 || k == 0 {
        return;
    }
    assert!(
        rows <= ldc && (cols - 1) * ldc + rows <= c.len(),
        "C: {rows}×{cols} block outside {} entries (ld {ldc})",
        c.len()
    );
    a.check(rows, k, "A");
    b.check(cols, k, "B");
    let p = Product {
        ldc,
        rows,
        cols,
        alpha,
        a,
        b,
        k,
        lower,
    };
    match selected() {
        Kernel::Portable => portable::add_product_nt(c, &p),
        #[cfg(target_arch = "x86_64")]
        Kernel::Avx2 => {
            // SAFETY: `selected` returns a form only if `Kernel::available` (the CPU has AVX2
            // and FMA); the bounds of every access were checked above.
            unsafe { x86::add_product_nt_avx2(c, &p) }
        }
        #[cfg(target_arch = "x86_64")]
        Kernel::Avx512 => {
            // SAFETY: the CPU has AVX-512F (`Kernel::available`); bounds checked above.
            unsafe { x86::add_product_nt_avx512(c, &p) }
        }
        #[cfg(not(target_arch = "x86_64"))]
        _ => unreachable!("only the portable form is available off x86-64"),
    }
}

/// The arguments of [`add_product_nt`], bounds checked.
#[derive(Clone, Copy)]
struct Product<'a> {
    ldc: usize,
    rows: usize,
    cols: usize,
    alpha: f64,
    a: Operand<'a>,
    b: Operand<'a>,
    k: usize,
    lower: bool,
}

impl Product<'_> {
    /// The first step of the tile at `(i, j)`: before it a triangular operand is zero on the
    /// whole tile.
    #[inline(always)]
    fn first_step(&self, i: usize, j: usize) -> usize {
        (if self.a.upper { i } else { 0 }).max(if self.b.upper { j } else { 0 })
    }
}

/// `U[r, e] += Σ_t P[r, cols[t]]·h[6t + e]` for `r < rows`, `e < 6` (eq. `U += P[:, cols]·Hᵀ`,
/// `h` the six-row `H` column by column), `p` and `u` column-major with leading dimensions `ldp`
/// and `ldu`. Steps from `top_zero_from` on have `h[6t..6t + 3] = 0` and update only `e ≥ 3`
/// (the gyroscope rows of an IMU's `H` on the α columns).
///
/// Panics when a column index, `h` or `U` is outside its slice, or a leading dimension is below
/// `rows`.
#[allow(clippy::too_many_arguments)]
pub fn add_columns_times_rows6(
    p: &[f64],
    ldp: usize,
    rows: usize,
    cols: &[usize],
    h: &[f64],
    top_zero_from: usize,
    u: &mut [f64],
    ldu: usize,
) {
    if rows == 0 || cols.is_empty() {
        return;
    }
    assert!(
        rows <= ldp && rows <= ldu,
        "U += P·Hᵀ: leading dimensions below {rows} rows"
    );
    assert!(
        h.len() >= 6 * cols.len(),
        "U += P·Hᵀ: h holds {} of {} entries",
        h.len(),
        6 * cols.len()
    );
    assert!(
        5 * ldu + rows <= u.len(),
        "U += P·Hᵀ: U outside {} entries",
        u.len()
    );
    assert!(
        cols.iter().all(|&c| c * ldp + rows <= p.len()),
        "U += P·Hᵀ: a column of P outside {} entries",
        p.len()
    );
    let g = Gathered {
        p,
        ldp,
        rows,
        cols,
        h,
        split: top_zero_from.min(cols.len()),
        ldu,
    };
    match selected() {
        Kernel::Portable => portable::add_columns_times_rows6(u, &g),
        #[cfg(target_arch = "x86_64")]
        Kernel::Avx2 => {
            // SAFETY: the CPU has AVX2 and FMA (`Kernel::available`); bounds checked above.
            unsafe { x86::add_columns_times_rows6_avx2(u, &g) }
        }
        #[cfg(target_arch = "x86_64")]
        Kernel::Avx512 => {
            // SAFETY: the CPU has AVX-512F (`Kernel::available`); bounds checked above.
            unsafe { x86::add_columns_times_rows6_avx512(u, &g) }
        }
        #[cfg(not(target_arch = "x86_64"))]
        _ => unreachable!("only the portable form is available off x86-64"),
    }
}

/// The arguments of [`add_columns_times_rows6`], bounds checked.
#[derive(Clone, Copy)]
struct Gathered<'a> {
    p: &'a [f64],
    ldp: usize,
    rows: usize,
    cols: &'a [usize],
    h: &'a [f64],
    split: usize,
    ldu: usize,
}

/// Copies the strict lower triangle of the leading `n×n` block of the column-major `a` (leading
/// dimension `ld`) onto its upper triangle, by 4×4 tiles transposed in registers.
///
/// Panics when the block is outside `a` or `ld < n`.
pub fn mirror_lower(a: &mut [f64], ld: usize, n: usize) {
    if n == 0 {
        return;
    }
    assert!(
        n <= ld && (n - 1) * ld + n <= a.len(),
        "mirror: {n}×{n} block outside {} entries (ld {ld})",
        a.len()
    );
    match selected() {
        Kernel::Portable => portable::mirror_lower(a, ld, n),
        #[cfg(target_arch = "x86_64")]
        Kernel::Avx2 | Kernel::Avx512 => {
            // SAFETY: the CPU has AVX2 and FMA (`Kernel::available` of either form).
            unsafe { x86::mirror_lower_avx2(a, ld, n) }
        }
        #[cfg(not(target_arch = "x86_64"))]
        _ => unreachable!("only the portable form is available off x86-64"),
    }
}

/// Writes the transpose of the `rows×cols` block at `(r0, c0)` of the column-major `a` (leading
/// dimension `ld`) to the block at `(c0, r0)`, by 4×4 tiles transposed in registers.
///
/// Panics when a block is outside `a` or the two blocks overlap (`r0..r0 + rows` and
/// `c0..c0 + cols` intersect).
pub fn copy_block_transposed(
    a: &mut [f64],
    ld: usize,
    r0: usize,
    c0: usize,
    rows: usize,
    cols: usize,
) {
    if rows == 0 || cols == 0 {
        return;
    }
    assert!(
        r0 + rows <= c0 || c0 + cols <= r0,
        "copy_block_transposed: the blocks overlap"
    );
    let inside =
        |r: usize, c: usize, h: usize, w: usize| r + h <= ld && (c + w - 1) * ld + r + h <= a.len();
    assert!(
        inside(r0, c0, rows, cols) && inside(c0, r0, cols, rows),
        "copy_block_transposed: a block outside {} entries (ld {ld})",
        a.len()
    );
    match selected() {
        Kernel::Portable => portable::copy_block_transposed(a, ld, (r0, c0), (rows, cols)),
        #[cfg(target_arch = "x86_64")]
        Kernel::Avx2 | Kernel::Avx512 => {
            // SAFETY: the CPU has AVX2 and FMA (`Kernel::available` of either form); bounds and
            // disjointness checked above.
            unsafe { x86::copy_block_transposed_avx2(a, ld, (r0, c0), (rows, cols)) }
        }
        #[cfg(not(target_arch = "x86_64"))]
        _ => unreachable!("only the portable form is available off x86-64"),
    }
}

/// Calls `tile(i, j, height, width)` over the tiles of a `rows × cols` output: column blocks
/// `nr(cols − j)` wide, in each of them row blocks `mr(rows − i)` high from row 0, or from row `j`
/// with `lower` (the tiles reaching the diagonal or below).
#[inline(always)]
fn for_each_tile(
    rows: usize,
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
        while i < rows {
            let height = mr(rows - i);
            tile(i, j, height, width);
            i += height;
        }
        j += width;
    }
}

/// The largest power of two up to `max` that is at most `r` (`r ≥ 1`).
#[inline(always)]
fn widest(r: usize, max: usize) -> usize {
    let mut w = max;
    while w > r {
        w /= 2;
    }
    w
}
