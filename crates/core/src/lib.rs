//! # lgekf — an Extended Kalman Filter on matrix Lie groups for human motion
//!
//! Estimates joint pose, velocity and acceleration of a skeleton from optical markers and IMUs,
//! following Joukov, Ćesić et al., *Estimation and observability analysis of human motion on Lie
//! groups* (IEEE Trans. Cybernetics 2020). Equation numbers in the docs refer to that paper.
//!
//! ## Conventions (stated once, used everywhere)
//! - Perturbations are on the right: `X ⊕ ε = X·Exp(ε)`, `X ⊖ Y = Log(Y⁻¹·X)`. Covariances live in
//!   the tangent space at the mean. Jacobians are right Jacobians: `J_r(τ)` with
//!   `Exp(τ + δ) ≈ Exp(τ)·Exp(J_r(τ)·δ)`.
//! - Jacobians of a function `f(X)` are taken with respect to right perturbations:
//!   `∂f(X·Exp(ε))/∂ε` at `ε = 0`. Optional Jacobian outputs are named output-then-input
//!   (`j_out_self`, `j_out_t`).
//! - The SE(3) tangent is ordered `[ρ (translation); φ (rotation)]`.
//! - Frames are named `a_T_b`, `a_R_b`, with `p_a = a_T_b · p_b` (e.g. `world_T_pelvis`).
//! - Units: metre, second, radian. The world is z-up with gravity `g = (0, 0, −9.81)` m/s²
//!   unless configured. File readers convert millimetres to metres.
//! - State (eq. 5): `X = (θ, ω, α)` with `θ ∈ G_pos = SE(3) × SO(3)^a × SO(2)^b × R^c` and
//!   `ω, α ∈ R^p`, `p = dim G_pos`; `ω` and `α` are body-frame (right-trivialised) velocity and
//!   acceleration of each joint. The flat tangent is ordered `[θ; ω; α]`, joints in model order.
//! - Layers point one way: [`lie`] → [`model`] → [`kinematics`] → [`filter`] / [`analysis`] →
//!   [`calibrate`].
//!
//! ## Example
//! ```
//! use std::sync::Arc;
//! use lgekf_core::filter::{Filter, FilterConfig};
//! use lgekf_core::model::{Model, SensorLayout, UrdfOptions};
//!
//! let urdf = r#"<robot name="ball"><link name="base"/><link name="body"/>
//!   <joint name="ball" type="spherical"><parent link="base"/><child link="body"/></joint></robot>"#;
//! let layout = SensorLayout::from_json_str(r#"{"markers": [
//!   {"name": "a", "link": "body", "position": [0.3, 0.0, 0.1]},
//!   {"name": "b", "link": "body", "position": [0.0, 0.2, 0.25]}]}"#).unwrap();
//! let model = Arc::new(Model::from_urdf_str(urdf, &UrdfOptions::default()).unwrap().with_layout(&layout).unwrap());
//! let mut filter = Filter::new(model, FilterConfig::default()).unwrap();
//! let frame = [0.3, 0.0, 0.1, 0.0, 0.2, 0.25]; // x, y, z per marker; NaN = occluded
//! filter.predict(0.01).unwrap();
//! assert_eq!(filter.update_markers(&frame).unwrap(), 2);
//! ```
// Raw-pointer code lives only in the C ABI (the root package) and in lgekf-kernels (the dense
// products, chosen at run time); this crate forbids it.
#![forbid(unsafe_code)]

pub mod analysis;
pub mod calibrate;
pub mod filter;
pub mod kinematics;
pub mod lie;
pub mod model;
