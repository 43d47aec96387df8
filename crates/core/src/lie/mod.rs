//! Matrix Lie groups used by the state: SO(2), SO(3), SE(3), Rⁿ, and their product.
//!
//! Vocabulary (as in manif), stated once by the [`LieGroup`] trait: `exp`, `log`, `compose`,
//! `inverse`, `act`, `adjoint`, `rplus` (X·Exp(τ)), `rminus` (Log(Y⁻¹X)), `rjac`, `rjacinv`, each
//! with optional right-Jacobian outputs. The types also keep Jacobian-free inherent methods of the
//! same names (`SO3::exp(&φ)`, `x.compose(&y)`, `x.adj()`), which call the trait.

pub mod group;
pub mod product;
pub mod rn;
pub mod se3;
pub mod so2;
pub mod so3;

pub use group::LieGroup;
pub use product::{Element, FactorKind};
pub use rn::Rn;
pub use se3::SE3;
pub use so2::SO2;
pub use so3::SO3;

/// 3-vector of `f64`.
pub type Vec3 = nalgebra::Vector3<f64>;
/// 6-vector of `f64` (an SE(3) tangent `[ρ; φ]`).
pub type Vec6 = nalgebra::Vector6<f64>;
/// 3×3 matrix of `f64`.
pub type Mat3 = nalgebra::Matrix3<f64>;
/// 6×6 matrix of `f64`.
pub type Mat6 = nalgebra::Matrix6<f64>;
