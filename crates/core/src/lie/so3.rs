//! SO(3), the group of 3-D rotations, stored as a rotation matrix.
//!
//! Tangent vectors are rotation vectors `φ = θ·a` (axis `a`, angle `θ`). Perturbations are on the
//! right (`R ⊕ φ = R·Exp(φ)`), and all Jacobians are right Jacobians
//! (Solà, Deray, Atchuthan, *A micro Lie theory for state estimation in robotics*, 2018).

use super::{LieGroup, Mat3, Vec3};

/// Below this angle (rad) the trigonometric coefficients are evaluated by their Taylor series.
///
/// With series carried to `θ⁶` the truncation error at this threshold is below `1e-21`.
pub(crate) const SMALL_ANGLE: f64 = 1e-2;

/// Skew-symmetric matrix `[v]×` such that `[v]× w = v × w` (Solà eq. 9).
#[inline]
pub fn hat(v: &Vec3) -> Mat3 {
    Mat3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

/// Inverse of [`hat`]: the vector of the skew-symmetric part of `m` (exact when `m` is skew).
#[inline]
pub fn vee(m: &Mat3) -> Vec3 {
    Vec3::new(
        0.5 * (m[(2, 1)] - m[(1, 2)]),
        0.5 * (m[(0, 2)] - m[(2, 0)]),
        0.5 * (m[(1, 0)] - m[(0, 1)]),
    )
}

/// Coefficients `(sin θ/θ, (1 − cos θ)/θ², (θ − sin θ)/θ³)` of the Rodrigues-type formulas.
#[inline]
pub(crate) fn rodrigues_coeffs(theta: f64) -> (f64, f64, f64) {
    if theta < SMALL_ANGLE {
        // Small angle approximation (Taylor series):
        //   sin θ/θ        = 1 − θ²/6 + θ⁴/120 − θ⁶/5040
        //   (1 − cos θ)/θ² = 1/2 − θ²/24 + θ⁴/720 − θ⁶/40320
        //   (θ − sin θ)/θ³ = 1/6 − θ²/120 + θ⁴/5040 − θ⁶/362880
        let t2 = theta * theta;
        let a = 1.0 - t2 / 6.0 * (1.0 - t2 / 20.0 * (1.0 - t2 / 42.0));
        let b = 0.5 - t2 / 24.0 * (1.0 - t2 / 30.0 * (1.0 - t2 / 56.0));
        let c = 1.0 / 6.0 - t2 / 120.0 * (1.0 - t2 / 42.0 * (1.0 - t2 / 72.0));
        (a, b, c)
    } else {
        let (s, _) = theta.sin_cos();
        let h = (0.5 * theta).sin();
        let t2 = theta * theta;
        // 1 − cos θ = 2 sin²(θ/2) avoids cancellation.
        (s / theta, 2.0 * h * h / t2, (theta - s) / (t2 * theta))
    }
}

/// Coefficient `1/θ² − (1 + cos θ)/(2θ sin θ)` of `[φ]×²` in the inverse Jacobians.
#[inline]
pub(crate) fn jacinv_coeff(theta: f64) -> f64 {
    if theta < SMALL_ANGLE {
        // Small angle approximation: 1/12 + θ²/720 + θ⁴/30240 + θ⁶/1209600.
        let t2 = theta * theta;
        1.0 / 12.0 + t2 / 720.0 * (1.0 + t2 / 42.0 * (1.0 + t2 / 40.0))
    } else {
        // (1 + cos θ)/sin θ = cot(θ/2): no 0/0 as θ → π (the coefficient tends to 1/π²).
        1.0 / (theta * theta) - 1.0 / (2.0 * theta * (0.5 * theta).tan())
    }
}

/// Right Jacobian of SO(3): `J_r(φ) = I − (1−cos θ)/θ² [φ]× + (θ−sin θ)/θ³ [φ]×²` (Solà eq. 143).
#[inline]
pub fn rjac(phi: &Vec3) -> Mat3 {
    let (_, b, c) = rodrigues_coeffs(phi.norm());
    let k = hat(phi);
    Mat3::identity() - k * b + k * k * c
}

/// Left Jacobian of SO(3): `J_l(φ) = J_r(−φ) = I + (1−cos θ)/θ² [φ]× + (θ−sin θ)/θ³ [φ]×²` (Solà eq. 145).
#[inline]
pub fn ljac(phi: &Vec3) -> Mat3 {
    rjac(&-phi)
}

/// Inverse right Jacobian: `J_r⁻¹(φ) = I + ½[φ]× + (1/θ² − (1+cos θ)/(2θ sin θ)) [φ]×²` (Solà eq. 144).
#[inline]
pub fn rjacinv(phi: &Vec3) -> Mat3 {
    let d = jacinv_coeff(phi.norm());
    let k = hat(phi);
    Mat3::identity() + k * 0.5 + k * k * d
}

/// Inverse left Jacobian: `J_l⁻¹(φ) = J_r⁻¹(−φ) = I − ½[φ]× + (1/θ² − (1+cos θ)/(2θ sin θ)) [φ]×²` (Solà eq. 146).
#[inline]
pub fn ljacinv(phi: &Vec3) -> Mat3 {
    rjacinv(&-phi)
}

/// A rotation in SO(3), stored as an orthonormal 3×3 matrix with determinant +1.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SO3 {
    r: Mat3,
}

impl Default for SO3 {
    #[inline]
    fn default() -> Self {
        Self::identity()
    }
}

impl SO3 {
    /// The identity rotation.
    #[inline]
    pub fn identity() -> SO3 {
        SO3 {
            r: Mat3::identity(),
        }
    }

    /// Wraps a matrix assumed to be a rotation, without checking or projecting it.
    #[inline]
    pub fn from_matrix_unchecked(r: Mat3) -> SO3 {
        SO3 { r }
    }

    /// The rotation nearest to `m` in the Frobenius norm (polar decomposition via SVD).
    pub fn from_matrix(m: &Mat3) -> SO3 {
        let svd = m.svd(true, true);
        let (u, v_t) = match (svd.u, svd.v_t) {
            (Some(u), Some(v_t)) => (u, v_t),
            _ => return SO3::identity(),
        };
        let mut r = u * v_t;
        if r.determinant() < 0.0 {
            // Reflection: flip the direction of the smallest singular value (R = U·diag(1,1,−1)·Vᵀ).
            let s = svd.singular_values;
            let k = if s[0] <= s[1] && s[0] <= s[2] {
                0
            } else if s[1] <= s[2] {
                1
            } else {
                2
            };
            let mut u2 = u;
            u2.column_mut(k).neg_mut();
            r = u2 * v_t;
        }
        SO3 { r }
    }

    /// The rotation matrix `R`.
    #[inline]
    pub fn matrix(&self) -> &Mat3 {
        &self.r
    }

    /// Exponential map, Rodrigues' formula (see [`LieGroup::exp`] for the Jacobian).
    #[inline]
    pub fn exp(phi: &Vec3) -> SO3 {
        LieGroup::exp(phi, None)
    }

    /// Logarithmic map, a rotation vector with angle in `[0, π]` (see [`LieGroup::log`]).
    #[inline]
    pub fn log(&self) -> Vec3 {
        LieGroup::log(self, None)
    }

    /// Group composition `self·other`.
    #[inline]
    pub fn compose(&self, other: &SO3) -> SO3 {
        LieGroup::compose(self, other, None, None)
    }

    /// Inverse rotation `Rᵀ`.
    #[inline]
    pub fn inverse(&self) -> SO3 {
        LieGroup::inverse(self, None)
    }

    /// Rotates a vector: `R·v`.
    #[inline]
    pub fn act(&self, v: &Vec3) -> Vec3 {
        LieGroup::act(self, v, None, None)
    }

    /// Adjoint matrix `Ad_R = R` (Solà eq. 141).
    #[inline]
    pub fn adj(&self) -> Mat3 {
        self.adjoint()
    }

    /// Right plus `R ⊕ τ = R·Exp(τ)`.
    #[inline]
    pub fn rplus(&self, tau: &Vec3) -> SO3 {
        LieGroup::rplus(self, tau, None, None)
    }

    /// Right minus `self ⊖ other = Log(other⁻¹·self)`.
    #[inline]
    pub fn rminus(&self, other: &SO3) -> Vec3 {
        LieGroup::rminus(self, other, None, None)
    }

    /// Rotation of `angle` radians about `axis` (normalised here; a zero axis gives the identity).
    #[inline]
    pub fn from_axis_angle(axis: &Vec3, angle: f64) -> SO3 {
        let n = axis.norm();
        if n == 0.0 {
            return SO3::identity();
        }
        SO3::exp(&(axis * (angle / n)))
    }

    /// URDF roll-pitch-yaw: `R = Rz(yaw)·Ry(pitch)·Rx(roll)`.
    pub fn from_rpy(roll: f64, pitch: f64, yaw: f64) -> SO3 {
        let (sr, cr) = roll.sin_cos();
        let (sp, cp) = pitch.sin_cos();
        let (sy, cy) = yaw.sin_cos();
        SO3 {
            r: Mat3::new(
                cy * cp,
                cy * sp * sr - sy * cr,
                cy * sp * cr + sy * sr,
                sy * cp,
                sy * sp * sr + cy * cr,
                sy * sp * cr - cy * sr,
                -sp,
                cp * sr,
                cp * cr,
            ),
        }
    }

    /// Unit quaternion `[w, x, y, z]` with `w ≥ 0` (Shepperd's method, stable at every angle).
    pub fn to_quaternion_wxyz(&self) -> [f64; 4] {
        let m = &self.r;
        let tr = m[(0, 0)] + m[(1, 1)] + m[(2, 2)];
        // Shepperd: take the square root of the largest of 4w², 4x², 4y², 4z² to avoid
        // dividing by a small number; near θ = π this is the x/y/z branch (w ≈ 0).
        let q = if tr >= m[(0, 0)] && tr >= m[(1, 1)] && tr >= m[(2, 2)] {
            let s = 2.0 * (1.0 + tr).sqrt(); // s = 4w
            [
                0.25 * s,
                (m[(2, 1)] - m[(1, 2)]) / s,
                (m[(0, 2)] - m[(2, 0)]) / s,
                (m[(1, 0)] - m[(0, 1)]) / s,
            ]
        } else if m[(0, 0)] >= m[(1, 1)] && m[(0, 0)] >= m[(2, 2)] {
            let s = 2.0 * (1.0 + m[(0, 0)] - m[(1, 1)] - m[(2, 2)]).max(0.0).sqrt(); // s = 4x
            [
                (m[(2, 1)] - m[(1, 2)]) / s,
                0.25 * s,
                (m[(0, 1)] + m[(1, 0)]) / s,
                (m[(0, 2)] + m[(2, 0)]) / s,
            ]
        } else if m[(1, 1)] >= m[(2, 2)] {
            let s = 2.0 * (1.0 - m[(0, 0)] + m[(1, 1)] - m[(2, 2)]).max(0.0).sqrt(); // s = 4y
            [
                (m[(0, 2)] - m[(2, 0)]) / s,
                (m[(0, 1)] + m[(1, 0)]) / s,
                0.25 * s,
                (m[(1, 2)] + m[(2, 1)]) / s,
            ]
        } else {
            let s = 2.0 * (1.0 - m[(0, 0)] - m[(1, 1)] + m[(2, 2)]).max(0.0).sqrt(); // s = 4z
            [
                (m[(1, 0)] - m[(0, 1)]) / s,
                (m[(0, 2)] + m[(2, 0)]) / s,
                (m[(1, 2)] + m[(2, 1)]) / s,
                0.25 * s,
            ]
        };
        let n = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
        let k = if q[0] < 0.0 { -1.0 / n } else { 1.0 / n };
        [q[0] * k, q[1] * k, q[2] * k, q[3] * k]
    }

    /// Rotation of the quaternion `[w, x, y, z]`, normalised first (a zero quaternion gives the identity).
    pub fn from_quaternion_wxyz(q: &[f64; 4]) -> SO3 {
        let n = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
        if n == 0.0 || !n.is_finite() {
            return SO3::identity();
        }
        let (w, x, y, z) = (q[0] / n, q[1] / n, q[2] / n, q[3] / n);
        SO3 {
            r: Mat3::new(
                1.0 - 2.0 * (y * y + z * z),
                2.0 * (x * y - w * z),
                2.0 * (x * z + w * y),
                2.0 * (x * y + w * z),
                1.0 - 2.0 * (x * x + z * z),
                2.0 * (y * z - w * x),
                2.0 * (x * z - w * y),
                2.0 * (y * z + w * x),
                1.0 - 2.0 * (x * x + y * y),
            ),
        }
    }

    /// Re-orthonormalises `R` cheaply (symmetric Gram–Schmidt of the first two columns, third by cross product).
    pub fn renormalize(&mut self) {
        let x0 = self.r.column(0).into_owned();
        let y0 = self.r.column(1).into_owned();
        // Split the orthogonality error between the two columns, then remove the O(e²) rest.
        let e = 0.5 * x0.dot(&y0);
        let x = (x0 - y0 * e).normalize();
        let y = y0 - x0 * e;
        let y = (y - x * x.dot(&y)).normalize();
        let z = x.cross(&y);
        self.r = Mat3::from_columns(&[x, y, z]);
    }
}

impl LieGroup for SO3 {
    const DOF: usize = 3;
    type Tangent = Vec3;
    type Jac = Mat3;
    type Point = Vec3;
    type ActJacSelf = Mat3;
    type ActJacPoint = Mat3;

    #[inline]
    fn identity() -> SO3 {
        SO3::identity()
    }

    /// Rodrigues' formula `Exp(φ) = I + sin θ/θ [φ]× + (1−cos θ)/θ² [φ]×²` (Solà eq. 77);
    /// `j_out_t = J_r(φ)`.
    #[inline]
    fn exp(phi: &Vec3, j_out_t: Option<&mut Mat3>) -> SO3 {
        if let Some(j) = j_out_t {
            *j = rjac(phi);
        }
        let (a, b, _) = rodrigues_coeffs(phi.norm());
        let k = hat(phi);
        SO3 {
            r: Mat3::identity() + k * a + k * k * b,
        }
    }

    /// Through the unit quaternion, so that it stays accurate near `θ = 0` and `θ = π`
    /// (Solà eq. 105 applied to the quaternion); `j_out_self = J_r⁻¹(φ)`.
    fn log(&self, j_out_self: Option<&mut Mat3>) -> Vec3 {
        let [w, x, y, z] = self.to_quaternion_wxyz();
        let v = Vec3::new(x, y, z);
        let n2 = v.norm_squared();
        // θ = 2·atan2(|v|, w), φ = θ·v/|v|; w ≥ 0 so θ ∈ [0, π].
        let scale = if n2 < 1e-12 {
            // Small angle approximation: 2·atan2(n, w)/n = (2/w)·(1 − n²/(3w²) + n⁴/(5w⁴)),
            // the series of atan(n/w); w ≈ 1 here.
            let r2 = n2 / (w * w);
            2.0 / w * (1.0 - r2 / 3.0 + r2 * r2 / 5.0)
        } else {
            // Near π, w → 0 and atan2 stays well conditioned; the axis v/|v| comes from the
            // largest quaternion component chosen in `to_quaternion_wxyz` (Shepperd's method).
            let n = n2.sqrt();
            2.0 * n.atan2(w) / n
        };
        let phi = v * scale;
        if let Some(j) = j_out_self {
            *j = rjacinv(&phi);
        }
        phi
    }

    /// `R₁R₂`; `j_out_self = Ad(R₂)⁻¹ = R₂ᵀ`, `j_out_other = I`.
    #[inline]
    fn compose(
        &self,
        other: &SO3,
        j_out_self: Option<&mut Mat3>,
        j_out_other: Option<&mut Mat3>,
    ) -> SO3 {
        if let Some(j) = j_out_self {
            *j = other.r.transpose();
        }
        if let Some(j) = j_out_other {
            *j = Mat3::identity();
        }
        SO3 {
            r: self.r * other.r,
        }
    }

    /// `Rᵀ`; `j_out_self = −Ad_R = −R` (Solà eq. 161).
    #[inline]
    fn inverse(&self, j_out_self: Option<&mut Mat3>) -> SO3 {
        if let Some(j) = j_out_self {
            *j = -self.r;
        }
        SO3 {
            r: self.r.transpose(),
        }
    }

    /// `R·v`; `j_out_self = −R[v]×`, `j_out_p = R` (Solà eqs. 174–175).
    #[inline]
    fn act(&self, v: &Vec3, j_out_self: Option<&mut Mat3>, j_out_p: Option<&mut Mat3>) -> Vec3 {
        if let Some(j) = j_out_self {
            *j = -self.r * hat(v);
        }
        if let Some(j) = j_out_p {
            *j = self.r;
        }
        self.r * v
    }

    /// `Ad_R = R` (Solà eq. 141).
    #[inline]
    fn adjoint(&self) -> Mat3 {
        self.r
    }

    #[inline]
    fn rjac(phi: &Vec3) -> Mat3 {
        rjac(phi)
    }

    #[inline]
    fn rjacinv(phi: &Vec3) -> Mat3 {
        rjacinv(phi)
    }
}
