//! SE(3), rigid transforms `T = (R, t)` acting as `p ↦ R·p + t`.
//!
//! Tangent vectors are ordered `[ρ (translation); φ (rotation)]`. Perturbations are on the right
//! (`T ⊕ τ = T·Exp(τ)`) and Jacobians are right Jacobians. The closed-form Jacobians use Barfoot's
//! `Q` matrix (Barfoot & Furgale, *Associating uncertainty with three-dimensional poses*, 2014, eq. 102).

use nalgebra::{Matrix3x6, Matrix4};

use super::so3::{self, SO3};
use super::{LieGroup, Mat3, Mat6, Vec3, Vec6};

/// Splits a tangent `[ρ; φ]` into `(ρ, φ)`.
#[inline]
fn split(tau: &Vec6) -> (Vec3, Vec3) {
    (
        tau.fixed_rows::<3>(0).into_owned(),
        tau.fixed_rows::<3>(3).into_owned(),
    )
}

/// Assembles the block matrix `[[a, b], [0, c]]`.
#[inline]
fn upper_blocks(a: &Mat3, b: &Mat3, c: &Mat3) -> Mat6 {
    let mut m = Mat6::zeros();
    m.fixed_view_mut::<3, 3>(0, 0).copy_from(a);
    m.fixed_view_mut::<3, 3>(0, 3).copy_from(b);
    m.fixed_view_mut::<3, 3>(3, 3).copy_from(c);
    m
}

/// The 4×4 matrix `[[φ×, ρ], [0, 0]]` of a tangent `[ρ; φ]`.
#[inline]
pub fn hat(tau: &Vec6) -> Matrix4<f64> {
    let (rho, phi) = split(tau);
    let mut m = Matrix4::zeros();
    m.fixed_view_mut::<3, 3>(0, 0).copy_from(&so3::hat(&phi));
    m.fixed_view_mut::<3, 1>(0, 3).copy_from(&rho);
    m
}

/// Inverse of [`hat`]: `[ρ; φ]` from a 4×4 twist matrix (skew part of the rotation block).
#[inline]
pub fn vee(m: &Matrix4<f64>) -> Vec6 {
    let phi = so3::vee(&m.fixed_view::<3, 3>(0, 0).into_owned());
    Vec6::new(m[(0, 3)], m[(1, 3)], m[(2, 3)], phi.x, phi.y, phi.z)
}

/// Small adjoint `ad(τ) = [[φ×, ρ×], [0, φ×]]` for `τ = [ρ; φ]`, so that `ad(a)·b = [a, b]`.
#[inline]
pub fn ad(tau: &Vec6) -> Mat6 {
    let (rho, phi) = split(tau);
    let p = so3::hat(&phi);
    upper_blocks(&p, &so3::hat(&rho), &p)
}

/// Below this angle (rad) the coefficients of `Q` use their series: the closed forms cancel
/// like `ε/θ⁴`, so this threshold is larger than [`so3::SMALL_ANGLE`].
const Q_SERIES_ANGLE: f64 = 0.5;

/// Barfoot's `Q_l(ρ, φ)`, the top-right block of the left Jacobian (Barfoot & Furgale 2014, eq. 102).
fn q_left(rho: &Vec3, phi: &Vec3) -> Mat3 {
    let theta = phi.norm();
    let (_, _, c1) = so3::rodrigues_coeffs(theta);
    let (c2, c3) = if theta < Q_SERIES_ANGLE {
        // Small angle approximation (Taylor series, 8 terms; truncation error < 1e-20 below 0.5):
        //   (θ² + 2cos θ − 2)/(2θ⁴)       = Σ_k (−1)^k θ^{2k} / (2k+4)!
        //                                 = 1/24 − θ²/720 + θ⁴/40320 − …
        //   (2θ − 3sin θ + θ cos θ)/(2θ⁵) = Σ_k (−1)^k (k+1) θ^{2k} / (2k+5)!
        //                                 = 1/120 − θ²/2520 + θ⁴/120960 − …
        let t2 = theta * theta;
        let (mut c2, mut c3) = (0.0, 0.0);
        // term = (−1)^k θ^{2k} / (2k+4)!
        let mut term = 1.0 / 24.0;
        for k in 0..8 {
            let kf = k as f64;
            c2 += term;
            c3 += term * (kf + 1.0) / (2.0 * kf + 5.0);
            term *= -t2 / ((2.0 * kf + 5.0) * (2.0 * kf + 6.0));
        }
        (c2, c3)
    } else {
        let (s, c) = theta.sin_cos();
        let t2 = theta * theta;
        let t4 = t2 * t2;
        (
            (t2 + 2.0 * c - 2.0) / (2.0 * t4),
            (2.0 * theta - 3.0 * s + theta * c) / (2.0 * t4 * theta),
        )
    };
    let r = so3::hat(rho);
    let p = so3::hat(phi);
    let pr = p * r;
    let rp = r * p;
    let prp = pr * p;
    let pp = p * p;
    r * 0.5 + (pr + rp + prp) * c1 + (pp * r + rp * p - prp * 3.0) * c2 + (prp * p + p * prp) * c3
}

/// Right Jacobian of SE(3): `[[J_r(φ), Q_r(ρ,φ)], [0, J_r(φ)]]` with `Q_r(ρ,φ) = Q_l(−ρ,−φ)`.
#[inline]
pub fn rjac(tau: &Vec6) -> Mat6 {
    let (rho, phi) = split(tau);
    let j = so3::rjac(&phi);
    upper_blocks(&j, &q_left(&-rho, &-phi), &j)
}

/// Inverse right Jacobian of SE(3): `[[J_r⁻¹, −J_r⁻¹·Q_r·J_r⁻¹], [0, J_r⁻¹]]`.
#[inline]
pub fn rjacinv(tau: &Vec6) -> Mat6 {
    let (rho, phi) = split(tau);
    let ji = so3::rjacinv(&phi);
    let q = q_left(&-rho, &-phi);
    upper_blocks(&ji, &(-ji * q * ji), &ji)
}

/// Left Jacobian of SE(3): `J_l(τ) = J_r(−τ) = [[J_l(φ), Q_l(ρ,φ)], [0, J_l(φ)]]` (Barfoot & Furgale 2014, eq. 100).
#[inline]
pub fn ljac(tau: &Vec6) -> Mat6 {
    rjac(&-tau)
}

/// Inverse left Jacobian of SE(3): `J_l⁻¹(τ) = J_r⁻¹(−τ)` (Barfoot & Furgale 2014, eq. 103).
#[inline]
pub fn ljacinv(tau: &Vec6) -> Mat6 {
    rjacinv(&-tau)
}

/// A rigid transform `p ↦ rot·p + t`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SE3 {
    /// Rotation part `R`.
    pub rot: SO3,
    /// Translation part `t`.
    pub t: Vec3,
}

impl Default for SE3 {
    #[inline]
    fn default() -> Self {
        Self::identity()
    }
}

impl SE3 {
    /// The identity transform.
    #[inline]
    pub fn identity() -> SE3 {
        SE3 {
            rot: SO3::identity(),
            t: Vec3::zeros(),
        }
    }

    /// The transform with rotation `rot` and translation `t`.
    #[inline]
    pub fn new(rot: SO3, t: Vec3) -> SE3 {
        SE3 { rot, t }
    }

    /// A URDF `<origin xyz rpy>`: translation `xyz`, rotation `Rz(yaw)·Ry(pitch)·Rx(roll)`.
    #[inline]
    pub fn from_xyz_rpy(xyz: &[f64; 3], rpy: &[f64; 3]) -> SE3 {
        SE3 {
            rot: SO3::from_rpy(rpy[0], rpy[1], rpy[2]),
            t: Vec3::new(xyz[0], xyz[1], xyz[2]),
        }
    }

    /// The rotation matrix `R`.
    #[inline]
    pub fn rotation(&self) -> &Mat3 {
        self.rot.matrix()
    }

    /// The translation `t`.
    #[inline]
    pub fn translation(&self) -> &Vec3 {
        &self.t
    }

    /// The homogeneous 4×4 matrix `[[R, t], [0, 1]]`.
    #[inline]
    pub fn matrix(&self) -> Matrix4<f64> {
        let mut m = Matrix4::identity();
        m.fixed_view_mut::<3, 3>(0, 0).copy_from(self.rot.matrix());
        m.fixed_view_mut::<3, 1>(0, 3).copy_from(&self.t);
        m
    }

    /// Exponential map `Exp([ρ; φ]) = (Exp(φ), J_l(φ)·ρ)` (see [`LieGroup::exp`]).
    #[inline]
    pub fn exp(tau: &Vec6) -> SE3 {
        LieGroup::exp(tau, None)
    }

    /// Logarithmic map `[ρ; φ]` with `|φ| ∈ [0, π]` (see [`LieGroup::log`]).
    #[inline]
    pub fn log(&self) -> Vec6 {
        LieGroup::log(self, None)
    }

    /// Group composition `self·other = (R₁R₂, R₁t₂ + t₁)`.
    #[inline]
    pub fn compose(&self, other: &SE3) -> SE3 {
        LieGroup::compose(self, other, None, None)
    }

    /// Inverse transform `(Rᵀ, −Rᵀt)`.
    #[inline]
    pub fn inverse(&self) -> SE3 {
        LieGroup::inverse(self, None)
    }

    /// Transforms a point: `R·p + t`.
    #[inline]
    pub fn act(&self, p: &Vec3) -> Vec3 {
        LieGroup::act(self, p, None, None)
    }

    /// Adjoint matrix `Ad_T = [[R, [t]×R], [0, R]]` for tangents `[ρ; φ]` (Solà eq. 178).
    #[inline]
    pub fn adj(&self) -> Mat6 {
        self.adjoint()
    }

    /// Right plus `T ⊕ τ = T·Exp(τ)`.
    #[inline]
    pub fn rplus(&self, tau: &Vec6) -> SE3 {
        LieGroup::rplus(self, tau, None, None)
    }

    /// Right minus `self ⊖ other = Log(other⁻¹·self)`.
    #[inline]
    pub fn rminus(&self, other: &SE3) -> Vec6 {
        LieGroup::rminus(self, other, None, None)
    }
}

impl LieGroup for SE3 {
    const DOF: usize = 6;
    type Tangent = Vec6;
    type Jac = Mat6;
    type Point = Vec3;
    type ActJacSelf = Matrix3x6<f64>;
    type ActJacPoint = Mat3;

    #[inline]
    fn identity() -> SE3 {
        SE3::identity()
    }

    /// `Exp([ρ; φ]) = (Exp(φ), J_l(φ)·ρ)` (Solà eq. 172); `j_out_t = J_r(τ)`.
    #[inline]
    fn exp(tau: &Vec6, j_out_t: Option<&mut Mat6>) -> SE3 {
        if let Some(j) = j_out_t {
            *j = rjac(tau);
        }
        let (rho, phi) = split(tau);
        SE3 {
            rot: SO3::exp(&phi),
            t: so3::ljac(&phi) * rho,
        }
    }

    /// `Log(T) = [J_l⁻¹(φ)·t; φ]` with `φ = Log(R)` (Solà eq. 173); `j_out_self = J_r⁻¹(Log T)`.
    #[inline]
    fn log(&self, j_out_self: Option<&mut Mat6>) -> Vec6 {
        let phi = self.rot.log();
        let rho = so3::ljacinv(&phi) * self.t;
        let tau = Vec6::new(rho.x, rho.y, rho.z, phi.x, phi.y, phi.z);
        if let Some(j) = j_out_self {
            *j = rjacinv(&tau);
        }
        tau
    }

    /// `(R₁R₂, R₁t₂ + t₁)`; `j_out_self = Ad(T₂)⁻¹ = Ad(T₂⁻¹)`, `j_out_other = I`.
    #[inline]
    fn compose(
        &self,
        other: &SE3,
        j_out_self: Option<&mut Mat6>,
        j_out_other: Option<&mut Mat6>,
    ) -> SE3 {
        if let Some(j) = j_out_self {
            *j = other.inverse().adjoint();
        }
        if let Some(j) = j_out_other {
            *j = Mat6::identity();
        }
        SE3 {
            rot: self.rot.compose(&other.rot),
            t: self.rot.act(&other.t) + self.t,
        }
    }

    /// `(Rᵀ, −Rᵀt)`; `j_out_self = −Ad_T` (Solà eq. 161).
    #[inline]
    fn inverse(&self, j_out_self: Option<&mut Mat6>) -> SE3 {
        if let Some(j) = j_out_self {
            *j = -self.adjoint();
        }
        let ri = self.rot.inverse();
        SE3 {
            rot: ri,
            t: -ri.act(&self.t),
        }
    }

    /// `R·p + t`; `j_out_self = [R, −R[p]×]`, `j_out_p = R` (Solà eqs. 180–181).
    #[inline]
    fn act(
        &self,
        p: &Vec3,
        j_out_self: Option<&mut Matrix3x6<f64>>,
        j_out_p: Option<&mut Mat3>,
    ) -> Vec3 {
        let r = self.rot.matrix();
        if let Some(j) = j_out_self {
            j.fixed_view_mut::<3, 3>(0, 0).copy_from(r);
            j.fixed_view_mut::<3, 3>(0, 3)
                .copy_from(&(-r * so3::hat(p)));
        }
        if let Some(j) = j_out_p {
            *j = *r;
        }
        r * p + self.t
    }

    /// `Ad_T = [[R, [t]×R], [0, R]]` for tangents `[ρ; φ]` (Solà eq. 178).
    #[inline]
    fn adjoint(&self) -> Mat6 {
        let r = self.rot.matrix();
        upper_blocks(r, &(so3::hat(&self.t) * r), r)
    }

    #[inline]
    fn rjac(tau: &Vec6) -> Mat6 {
        rjac(tau)
    }

    #[inline]
    fn rjacinv(tau: &Vec6) -> Mat6 {
        rjacinv(tau)
    }
}
