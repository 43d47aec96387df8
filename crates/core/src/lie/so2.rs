//! SO(2), planar rotations (revolute joints about a fixed axis), stored as `(cos θ, sin θ)`.
//!
//! The group is abelian: `Ad = 1` and `J_r = J_l = 1`, so `X ⊖ Y` is simply the wrapped angle difference.

use nalgebra::{Matrix2, Vector2};

/// Right Jacobian of SO(2): `J_r(τ) = 1` (Solà eq. 154).
#[inline]
pub fn rjac(_tau: f64) -> f64 {
    1.0
}

/// Inverse right Jacobian of SO(2): `J_r⁻¹(τ) = 1`.
#[inline]
pub fn rjacinv(_tau: f64) -> f64 {
    1.0
}

/// A planar rotation stored as its cosine and sine.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SO2 {
    c: f64,
    s: f64,
}

impl Default for SO2 {
    #[inline]
    fn default() -> Self {
        Self::identity()
    }
}

impl SO2 {
    /// The identity rotation (angle 0).
    #[inline]
    pub fn identity() -> SO2 {
        SO2 { c: 1.0, s: 0.0 }
    }

    /// Exponential map: the rotation by `theta` radians.
    #[inline]
    pub fn exp(theta: f64) -> SO2 {
        let (s, c) = theta.sin_cos();
        SO2 { c, s }
    }

    /// Logarithmic map: the angle in `(−π, π]`.
    #[inline]
    pub fn log(&self) -> f64 {
        let a = self.s.atan2(self.c);
        // atan2(−0, −1) = −π; fold it onto π so the range is (−π, π].
        if a <= -std::f64::consts::PI {
            std::f64::consts::PI
        } else {
            a
        }
    }

    /// The angle in `(−π, π]` (same as [`SO2::log`]).
    #[inline]
    pub fn angle(&self) -> f64 {
        self.log()
    }

    /// `cos θ`.
    #[inline]
    pub fn cos(&self) -> f64 {
        self.c
    }

    /// `sin θ`.
    #[inline]
    pub fn sin(&self) -> f64 {
        self.s
    }

    /// Group composition `self·other` (angle addition).
    #[inline]
    pub fn compose(&self, other: &SO2) -> SO2 {
        SO2 {
            c: self.c * other.c - self.s * other.s,
            s: self.s * other.c + self.c * other.s,
        }
    }

    /// Inverse rotation (angle negation).
    #[inline]
    pub fn inverse(&self) -> SO2 {
        SO2 {
            c: self.c,
            s: -self.s,
        }
    }

    /// Rotates a planar vector: `R(θ)·v`.
    #[inline]
    pub fn act(&self, v: &Vector2<f64>) -> Vector2<f64> {
        Vector2::new(self.c * v.x - self.s * v.y, self.s * v.x + self.c * v.y)
    }

    /// The 2×2 rotation matrix.
    #[inline]
    pub fn matrix(&self) -> Matrix2<f64> {
        Matrix2::new(self.c, -self.s, self.s, self.c)
    }

    /// Right plus `X ⊕ τ = X·Exp(τ)`.
    #[inline]
    pub fn rplus(&self, tau: f64) -> SO2 {
        self.compose(&SO2::exp(tau))
    }

    /// Right minus `self ⊖ other = Log(other⁻¹·self)`, in `(−π, π]`.
    #[inline]
    pub fn rminus(&self, other: &SO2) -> f64 {
        other.inverse().compose(self).log()
    }

    /// Adjoint `Ad = 1` (the group is abelian).
    #[inline]
    pub fn adj(&self) -> f64 {
        1.0
    }
}
