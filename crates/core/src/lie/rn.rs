//! Rⁿ as a Lie group under addition: `x ⊕ τ = x + τ`, `x ⊖ y = x − y`, acting on points by
//! translation.
//!
//! Every Jacobian is `±I`: `J_r = J_l = I`, `Ad = I`.

use nalgebra::{SMatrix, SVector};

use super::LieGroup;

/// A point of Rⁿ, as a group element.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rn<const N: usize>(pub SVector<f64, N>);

impl<const N: usize> Default for Rn<N> {
    #[inline]
    fn default() -> Self {
        Rn(SVector::zeros())
    }
}

impl<const N: usize> LieGroup for Rn<N> {
    const DOF: usize = N;
    type Tangent = SVector<f64, N>;
    type Jac = SMatrix<f64, N, N>;
    type Point = SVector<f64, N>;
    type ActJacSelf = SMatrix<f64, N, N>;
    type ActJacPoint = SMatrix<f64, N, N>;

    #[inline]
    fn identity() -> Self {
        Rn(SVector::zeros())
    }

    /// `Exp(τ) = τ`; `j_out_t = I`.
    #[inline]
    fn exp(tau: &SVector<f64, N>, j_out_t: Option<&mut SMatrix<f64, N, N>>) -> Self {
        set_eye(j_out_t, 1.0);
        Rn(*tau)
    }

    /// `Log(x) = x`; `j_out_self = I`.
    #[inline]
    fn log(&self, j_out_self: Option<&mut SMatrix<f64, N, N>>) -> SVector<f64, N> {
        set_eye(j_out_self, 1.0);
        self.0
    }

    /// `x + y`; both Jacobians `I`.
    #[inline]
    fn compose(
        &self,
        other: &Self,
        j_out_self: Option<&mut SMatrix<f64, N, N>>,
        j_out_other: Option<&mut SMatrix<f64, N, N>>,
    ) -> Self {
        set_eye(j_out_self, 1.0);
        set_eye(j_out_other, 1.0);
        Rn(self.0 + other.0)
    }

    /// `−x`; `j_out_self = −I`.
    #[inline]
    fn inverse(&self, j_out_self: Option<&mut SMatrix<f64, N, N>>) -> Self {
        set_eye(j_out_self, -1.0);
        Rn(-self.0)
    }

    /// Translation `p + x`; both Jacobians `I`.
    #[inline]
    fn act(
        &self,
        p: &SVector<f64, N>,
        j_out_self: Option<&mut SMatrix<f64, N, N>>,
        j_out_p: Option<&mut SMatrix<f64, N, N>>,
    ) -> SVector<f64, N> {
        set_eye(j_out_self, 1.0);
        set_eye(j_out_p, 1.0);
        p + self.0
    }

    /// `Ad = I`.
    #[inline]
    fn adjoint(&self) -> SMatrix<f64, N, N> {
        SMatrix::identity()
    }

    /// `J_r = I`.
    #[inline]
    fn rjac(_tau: &SVector<f64, N>) -> SMatrix<f64, N, N> {
        SMatrix::identity()
    }

    /// `J_r⁻¹ = I`.
    #[inline]
    fn rjacinv(_tau: &SVector<f64, N>) -> SMatrix<f64, N, N> {
        SMatrix::identity()
    }
}

/// Writes `s·I` into `j` when it is requested.
#[inline]
fn set_eye<const N: usize>(j: Option<&mut SMatrix<f64, N, N>>, s: f64) {
    if let Some(j) = j {
        *j = SMatrix::identity() * s;
    }
}
