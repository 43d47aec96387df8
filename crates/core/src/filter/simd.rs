//! Four `f64` lanes for the small fused kernels and the 4×4 tiles of `linalg`: an AVX register with FMA when the build targets
//! them (`.cargo/config.toml`), a plain array otherwise.

#[cfg(all(target_arch = "x86_64", target_feature = "avx", target_feature = "fma"))]
mod lanes {
    use safe_arch::{
        add_m256d, fused_mul_add_m256d, load_unaligned_m256d, m256d, mul_m256d, permute2z_m256d,
        set_splat_m256d, store_unaligned_m256d, unpack_hi_m256d, unpack_lo_m256d,
    };

    /// The transpose of four columns of four lanes: pairs within the 128-bit halves by unpacks,
    /// then the halves by lane permutes.
    #[inline(always)]
    pub fn transpose4(c: [F4; 4]) -> [F4; 4] {
        let [a, b, x, y] = [c[0].0, c[1].0, c[2].0, c[3].0];
        let (t0, t1) = (unpack_lo_m256d(a, b), unpack_hi_m256d(a, b));
        let (t2, t3) = (unpack_lo_m256d(x, y), unpack_hi_m256d(x, y));
        [
            F4(permute2z_m256d::<0x20>(t0, t2)),
            F4(permute2z_m256d::<0x20>(t1, t3)),
            F4(permute2z_m256d::<0x31>(t0, t2)),
            F4(permute2z_m256d::<0x31>(t1, t3)),
        ]
    }

    /// Four lanes.
    #[derive(Clone, Copy, Debug, Default)]
    pub struct F4(m256d);

    impl F4 {
        /// The lanes `v`.
        #[inline(always)]
        pub fn new(v: [f64; 4]) -> F4 {
            F4(m256d::from_array(v))
        }

        /// `s[0..4]`.
        #[inline(always)]
        pub fn load(s: &[f64]) -> F4 {
            F4(load_unaligned_m256d(s[..4].try_into().unwrap()))
        }

        /// Writes the lanes to `s[0..4]`.
        #[inline(always)]
        pub fn store(self, s: &mut [f64]) {
            store_unaligned_m256d((&mut s[..4]).try_into().unwrap(), self.0);
        }

        /// `x` in every lane.
        #[inline(always)]
        pub fn splat(x: f64) -> F4 {
            F4(set_splat_m256d(x))
        }

        /// `self·a + b`, fused.
        #[inline(always)]
        pub fn mul_add(self, a: F4, b: F4) -> F4 {
            F4(fused_mul_add_m256d(self.0, a.0, b.0))
        }

        /// `self·a`.
        #[inline(always)]
        pub fn mul(self, a: F4) -> F4 {
            F4(mul_m256d(self.0, a.0))
        }

        /// `self + a`.
        #[inline(always)]
        pub fn add(self, a: F4) -> F4 {
            F4(add_m256d(self.0, a.0))
        }

        /// The lanes.
        #[inline(always)]
        pub fn to_array(self) -> [f64; 4] {
            self.0.to_array()
        }
    }
}

#[cfg(not(all(target_arch = "x86_64", target_feature = "avx", target_feature = "fma")))]
mod lanes {
    /// The transpose of four columns of four lanes.
    #[inline(always)]
    pub fn transpose4(c: [F4; 4]) -> [F4; 4] {
        let mut t = [F4::default(); 4];
        for (k, tk) in t.iter_mut().enumerate() {
            for (e, v) in tk.0.iter_mut().enumerate() {
                *v = c[e].0[k];
            }
        }
        t
    }

    /// Four lanes.
    #[derive(Clone, Copy, Debug, Default)]
    pub struct F4([f64; 4]);

    impl F4 {
        /// The lanes `v`.
        #[inline(always)]
        pub fn new(v: [f64; 4]) -> F4 {
            F4(v)
        }

        /// `s[0..4]`.
        #[inline(always)]
        pub fn load(s: &[f64]) -> F4 {
            F4(s[..4].try_into().unwrap())
        }

        /// Writes the lanes to `s[0..4]`.
        #[inline(always)]
        pub fn store(self, s: &mut [f64]) {
            s[..4].copy_from_slice(&self.0);
        }

        /// `x` in every lane.
        #[inline(always)]
        pub fn splat(x: f64) -> F4 {
            F4([x; 4])
        }

        /// `self·a + b`.
        #[inline(always)]
        pub fn mul_add(self, a: F4, b: F4) -> F4 {
            F4(std::array::from_fn(|i| self.0[i] * a.0[i] + b.0[i]))
        }

        /// `self·a`.
        #[inline(always)]
        pub fn mul(self, a: F4) -> F4 {
            F4(std::array::from_fn(|i| self.0[i] * a.0[i]))
        }

        /// `self + a`.
        #[inline(always)]
        pub fn add(self, a: F4) -> F4 {
            F4(std::array::from_fn(|i| self.0[i] + a.0[i]))
        }

        /// The lanes.
        #[inline(always)]
        pub fn to_array(self) -> [f64; 4] {
            self.0
        }
    }
}

pub use lanes::{transpose4, F4};

/// `s[..len]` (`len ≤ 4`) in the first lanes, zeros after.
#[inline(always)]
pub fn load_partial(s: &[f64], len: usize) -> F4 {
    if len == 4 {
        return F4::load(s);
    }
    let mut v = [0.0; 4];
    v[..len].copy_from_slice(&s[..len]);
    F4::new(v)
}

/// Writes the first `len` lanes (`len ≤ 4`) to `s[..len]`.
#[inline(always)]
pub fn store_partial(v: F4, s: &mut [f64], len: usize) {
    if len == 4 {
        v.store(s);
    } else {
        s[..len].copy_from_slice(&v.to_array()[..len]);
    }
}
