//! Four `f64` lanes for the small fused kernels: an AVX register with FMA when the build targets
//! them (`.cargo/config.toml`), a plain array otherwise.

#[cfg(all(target_arch = "x86_64", target_feature = "avx", target_feature = "fma"))]
mod lanes {
    use safe_arch::{
        fused_mul_add_m256d, load_unaligned_m256d, m256d, mul_m256d, set_splat_m256d,
        store_unaligned_m256d,
    };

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

        /// The lanes.
        #[inline(always)]
        pub fn to_array(self) -> [f64; 4] {
            self.0.to_array()
        }
    }
}

#[cfg(not(all(target_arch = "x86_64", target_feature = "avx", target_feature = "fma")))]
mod lanes {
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

        /// The lanes.
        #[inline(always)]
        pub fn to_array(self) -> [f64; 4] {
            self.0
        }
    }
}

pub use lanes::F4;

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
