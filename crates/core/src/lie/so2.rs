//! SO(2), planar rotations (revolute joints about a fixed axis), stored as `(cos θ, sin θ)`.
//!
//! The group is abelian: `Ad = 1` and `J_r = J_l = 1`, so `X ⊖ Y` is simply the wrapped angle difference.

use nalgebra::{Matrix1, Matrix2, Matrix2x1, Vector1, Vector2};

use super::LieGroup;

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

    /// Exponential map: the rotation by `theta` radians (see [`LieGroup::exp`]).
    #[inline]
    pub fn exp(theta: f64) -> SO2 {
        LieGroup::exp(&Vector1::new(theta), None)
    }

    /// Logarithmic map: the angle in `(−π, π]` (see [`LieGroup::log`]).
    #[inline]
    pub fn log(&self) -> f64 {
        LieGroup::log(self, None).x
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
        LieGroup::compose(self, other, None, None)
    }

    /// Inverse rotation (angle negation).
    #[inline]
    pub fn inverse(&self) -> SO2 {
        LieGroup::inverse(self, None)
    }

    /// Rotates a planar vector: `R(θ)·v`.
    #[inline]
    pub fn act(&self, v: &Vector2<f64>) -> Vector2<f64> {
        LieGroup::act(self, v, None, None)
    }

    /// The 2×2 rotation matrix.
    #[inline]
    pub fn matrix(&self) -> Matrix2<f64> {
        Matrix2::new(self.c, -self.s, self.s, self.c)
    }

    /// Right plus `X ⊕ τ = X·Exp(τ)`.
    #[inline]
    pub fn rplus(&self, tau: f64) -> SO2 {
        LieGroup::rplus(self, &Vector1::new(tau), None, None)
    }

    /// Right minus `self ⊖ other = Log(other⁻¹·self)`, in `(−π, π]`.
    #[inline]
    pub fn rminus(&self, other: &SO2) -> f64 {
        LieGroup::rminus(self, other, None, None).x
    }

    /// Adjoint `Ad = 1` (the group is abelian).
    #[inline]
    pub fn adj(&self) -> f64 {
        self.adjoint().x
    }
}

/// SO(2) as a [`LieGroup`]: tangent `[θ]`, every tangent-to-tangent Jacobian is `±1`.
impl LieGroup for SO2 {
    const DOF: usize = 1;
    type Tangent = Vector1<f64>;
    type Jac = Matrix1<f64>;
    type Point = Vector2<f64>;
    type ActJacSelf = Matrix2x1<f64>;
    type ActJacPoint = Matrix2<f64>;

    #[inline]
    fn identity() -> SO2 {
        SO2::identity()
    }

    /// `(cos θ, sin θ)`; `j_out_t = J_r = 1`.
    #[inline]
    fn exp(theta: &Vector1<f64>, j_out_t: Option<&mut Matrix1<f64>>) -> SO2 {
        if let Some(j) = j_out_t {
            *j = Matrix1::new(rjac(theta.x));
        }
        let (s, c) = theta.x.sin_cos();
        SO2 { c, s }
    }

    /// `atan2(sin θ, cos θ)` in `(−π, π]`; `j_out_self = J_r⁻¹ = 1`.
    #[inline]
    fn log(&self, j_out_self: Option<&mut Matrix1<f64>>) -> Vector1<f64> {
        if let Some(j) = j_out_self {
            *j = Matrix1::new(1.0);
        }
        let a = self.s.atan2(self.c);
        // Near π (the cut locus): atan2(−0, −1) = −π; fold it onto π so the range is (−π, π].
        Vector1::new(if a <= -std::f64::consts::PI {
            std::f64::consts::PI
        } else {
            a
        })
    }

    /// Angle addition; `j_out_self = j_out_other = 1` (abelian: `Ad = 1`).
    #[inline]
    fn compose(
        &self,
        other: &SO2,
        j_out_self: Option<&mut Matrix1<f64>>,
        j_out_other: Option<&mut Matrix1<f64>>,
    ) -> SO2 {
        for j in [j_out_self, j_out_other].into_iter().flatten() {
            *j = Matrix1::new(1.0);
        }
        SO2 {
            c: self.c * other.c - self.s * other.s,
            s: self.s * other.c + self.c * other.s,
        }
    }

    /// Angle negation; `j_out_self = −Ad = −1`.
    #[inline]
    fn inverse(&self, j_out_self: Option<&mut Matrix1<f64>>) -> SO2 {
        if let Some(j) = j_out_self {
            *j = Matrix1::new(-1.0);
        }
        SO2 {
            c: self.c,
            s: -self.s,
        }
    }

    /// `R(θ)·v`; `j_out_self = R·[0 −1; 1 0]·v`, `j_out_p = R`.
    #[inline]
    fn act(
        &self,
        v: &Vector2<f64>,
        j_out_self: Option<&mut Matrix2x1<f64>>,
        j_out_p: Option<&mut Matrix2<f64>>,
    ) -> Vector2<f64> {
        let r = self.matrix();
        if let Some(j) = j_out_self {
            *j = r * Vector2::new(-v.y, v.x);
        }
        if let Some(j) = j_out_p {
            *j = r;
        }
        r * v
    }

    /// `Ad = 1`.
    #[inline]
    fn adjoint(&self) -> Matrix1<f64> {
        Matrix1::new(1.0)
    }

    #[inline]
    fn rjac(theta: &Vector1<f64>) -> Matrix1<f64> {
        Matrix1::new(rjac(theta.x))
    }

    #[inline]
    fn rjacinv(theta: &Vector1<f64>) -> Matrix1<f64> {
        Matrix1::new(rjacinv(theta.x))
    }
}
