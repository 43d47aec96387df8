//! The [`LieGroup`] trait: manif's vocabulary, with optional Jacobian outputs on every operation.
//!
//! Conventions (crate root): perturbations on the right, `X ⊕ τ = X·Exp(τ)`,
//! `X ⊖ Y = Log(Y⁻¹·X)`; the Jacobian of `f` at `X` is `∂(f(X·Exp(ε)) ⊖ f(X))/∂ε` at `ε = 0`
//! (Solà, Deray, Atchuthan 2018, §III). Outputs are named output-then-input: `j_out_self` is
//! `∂out/∂self`, `j_out_t` is `∂out/∂τ`. Passing `None` skips the Jacobian (no cost once inlined).
//!
//! The Jacobians of every operation, for right perturbations (Solà §IV-B "elementary Jacobian
//! blocks", and the per-group closed forms in its appendices):
//!
//! | operation       | `j_out_self` / `j_out_t`          | `j_out_other` / `j_out_p`      |
//! |-----------------|-----------------------------------|--------------------------------|
//! | `exp(τ)`        | `J_r(τ)`                          |                                |
//! | `log(X)`        | `J_r⁻¹(Log X)`                    |                                |
//! | `compose(X, Y)` | `Ad(Y)⁻¹`                         | `I`                            |
//! | `inverse(X)`    | `−Ad(X)`                          |                                |
//! | `act(X, p)`     | `−R[p]×` (SO(3)), `[R, −R[p]×]` (SE(3)) | `R`                      |
//! | `rplus(X, τ)`   | `Ad(Exp τ)⁻¹`, and `J_r(τ)` in `τ` |                               |
//! | `rminus(X, Y)`  | `J_r⁻¹(τ)`                        | `−J_l⁻¹(τ)`                    |
//!
//! `adjoint`, `rjac` and `rjacinv` are themselves Jacobians and have no Jacobian outputs.

use std::fmt::Debug;
use std::ops::{Mul, Neg};

/// A matrix Lie group: `exp`, `log`, `compose`, `inverse`, `act`, `adjoint`, `rplus`, `rminus`,
/// `rjac`, `rjacinv`, each with optional right Jacobians (module docs).
pub trait LieGroup: Copy + Debug + PartialEq {
    /// Degrees of freedom: the tangent dimension.
    const DOF: usize;
    /// Tangent vector `τ ∈ R^DOF` (coordinates of the Lie algebra).
    type Tangent: Copy + Debug + Neg<Output = Self::Tangent>;
    /// `DOF × DOF` matrix: the adjoint and the Jacobians between tangents.
    type Jac: Copy + Debug + Neg<Output = Self::Jac> + Mul<Output = Self::Jac>;
    /// The points the group acts on.
    type Point: Copy + Debug;
    /// Jacobian of [`LieGroup::act`] with respect to the element (`point dim × DOF`).
    type ActJacSelf: Copy + Debug;
    /// Jacobian of [`LieGroup::act`] with respect to the point (`point dim × point dim`).
    type ActJacPoint: Copy + Debug;

    /// The identity element.
    fn identity() -> Self;

    /// `Exp(τ)`; `j_out_t = J_r(τ)`.
    fn exp(tau: &Self::Tangent, j_out_t: Option<&mut Self::Jac>) -> Self;

    /// `Log(X)`; `j_out_self = J_r⁻¹(Log X)`.
    fn log(&self, j_out_self: Option<&mut Self::Jac>) -> Self::Tangent;

    /// `X·Y`; `j_out_self = Ad(Y)⁻¹`, `j_out_other = I`.
    fn compose(
        &self,
        other: &Self,
        j_out_self: Option<&mut Self::Jac>,
        j_out_other: Option<&mut Self::Jac>,
    ) -> Self;

    /// `X⁻¹`; `j_out_self = −Ad(X)`.
    fn inverse(&self, j_out_self: Option<&mut Self::Jac>) -> Self;

    /// The action `X·p` on a point, with its Jacobians in the element and in the point.
    fn act(
        &self,
        p: &Self::Point,
        j_out_self: Option<&mut Self::ActJacSelf>,
        j_out_p: Option<&mut Self::ActJacPoint>,
    ) -> Self::Point;

    /// Adjoint matrix `Ad(X)`: `X·Exp(τ) = Exp(Ad(X)·τ)·X` (Solà §III).
    fn adjoint(&self) -> Self::Jac;

    /// Right Jacobian `J_r(τ)`: `Exp(τ + δ) ≈ Exp(τ)·Exp(J_r(τ)·δ)` (Solà §IV).
    fn rjac(tau: &Self::Tangent) -> Self::Jac;

    /// Inverse right Jacobian `J_r⁻¹(τ)`: `Log(Exp(τ)·Exp(δ)) ≈ τ + J_r⁻¹(τ)·δ` (Solà §IV).
    fn rjacinv(tau: &Self::Tangent) -> Self::Jac;

    /// Left Jacobian `J_l(τ) = J_r(−τ)` (Solà §IV).
    #[inline]
    fn ljac(tau: &Self::Tangent) -> Self::Jac {
        Self::rjac(&-*tau)
    }

    /// Inverse left Jacobian `J_l⁻¹(τ) = J_r⁻¹(−τ)`.
    #[inline]
    fn ljacinv(tau: &Self::Tangent) -> Self::Jac {
        Self::rjacinv(&-*tau)
    }

    /// Right plus `X ⊕ τ = X·Exp(τ)`; `j_out_self = Ad(Exp τ)⁻¹`, `j_out_t = J_r(τ)` (table above).
    #[inline]
    fn rplus(
        &self,
        tau: &Self::Tangent,
        j_out_self: Option<&mut Self::Jac>,
        j_out_t: Option<&mut Self::Jac>,
    ) -> Self {
        // ∂(X·E)/∂X = Ad(E)⁻¹ is compose's own `j_out_self`; ∂/∂τ = I·J_r(τ).
        self.compose(&Self::exp(tau, j_out_t), j_out_self, None)
    }

    /// Right minus `τ = X ⊖ Y = Log(Y⁻¹·X)`; `j_out_self = J_r⁻¹(τ)`, `j_out_other = −J_l⁻¹(τ)`
    /// (table above).
    #[inline]
    fn rminus(
        &self,
        other: &Self,
        j_out_self: Option<&mut Self::Jac>,
        j_out_other: Option<&mut Self::Jac>,
    ) -> Self::Tangent {
        let tau = other
            .inverse(None)
            .compose(self, None, None)
            .log(j_out_self);
        if let Some(j) = j_out_other {
            *j = -Self::ljacinv(&tau);
        }
        tau
    }
}
