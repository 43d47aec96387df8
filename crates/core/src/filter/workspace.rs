//! The filter's preallocated scratch, one struct per step, sized once from the model. Fields
//! carry the symbols of the step's equations (module docs of `predict`, `marker_update`,
//! `imu_update`, `ukf`) and hold one quantity each.

use nalgebra::{DMatrix, DVector, Matrix3, Matrix6, Matrix6xX, Vector6};

use super::{imu_update, MarkerUpdate};
use crate::lie::{Element, Mat6};
use crate::model::Model;

/// Prediction (eqs. 6–8).
#[derive(Clone, Debug)]
pub(super) struct PredictStep {
    /// Motion increment `Ω_θ = ω·dt + α·dt²/2` of eq. (6) (length p).
    pub Omega: DVector<f64>,
    /// Per joint: `J_r(Ω_j)` (eq. 8).
    pub Jr: Vec<Mat6>,
    /// Per joint: its θ rows of `F` (eq. 8), the blocks `[Ad(Exp(−Ω))·J, dt·J_r(Ω),
    /// dt²/2·J_r(Ω)]` over the sources θ_j, ω_j, α_j (`J` a pending reset, else `I`).
    pub F_theta: Vec<[Mat6; 3]>,
    /// `(P·Fᵀ)[:, θ]` (n×p).
    pub PFt: DMatrix<f64>,
    /// `√P_ii` before the prediction (length n), for its conditioning indicator.
    pub sqrt_diag: DVector<f64>,
}

impl PredictStep {
    pub fn new(model: &Model, n: usize) -> PredictStep {
        let (p, joints) = (model.dof, model.joints.len());
        PredictStep {
            Omega: DVector::zeros(p),
            Jr: vec![Mat6::identity(); joints],
            F_theta: vec![[Mat6::zeros(); 3]; joints],
            PFt: DMatrix::zeros(n, p),
            sqrt_diag: DVector::zeros(3 * p),
        }
    }
}

/// Marker update (eqs. 9–12) in information form on the position block.
#[derive(Clone, Debug)]
pub(super) struct MarkerStep {
    /// Residuals `y = z − h` (3m), shifted by `H̃·δ` while iterating.
    pub y: DVector<f64>,
    /// The twists of the linearisation, `G̃ = data.twists·blockdiag(J_r(δ))` (6×p; the joints'
    /// twists themselves for the plain EKF): `H_i = E(p_i)·G̃[:, path]`.
    pub G: Matrix6xX<f64>,
    /// Per joint: `J_r(δ_j)` of the iterate (iterated update).
    pub Jr_delta: Vec<Mat6>,
    /// The iterate's configuration `μ⁻·Exp(δ)`.
    pub q_iter: Vec<Element>,
    /// The previous iterate's correction (length n).
    pub nu_prev: DVector<f64>,
    /// `L_θ`, the Cholesky factor of `P_θθ` (p×p, the MAP cost of the iterated update).
    pub L_theta: DMatrix<f64>,
    /// `L_θ⁻¹·δ_θ` (length p, the prior term of the MAP cost).
    pub whitened_delta: DVector<f64>,
    /// Per link: `C_ℓ = G_ℓ·P[path, path]·G_ℓᵀ` (6×6).
    pub C: Vec<Matrix6<f64>>,
    /// Per link: `W̄_ℓ = Σ E_iᵀE_i` over the used markers of its subtree.
    pub W_bar: Vec<Matrix6<f64>>,
    /// Per link: `r̄_ℓ = Σ E_iᵀy_i` over the used markers of its subtree.
    pub r_bar: Vec<Vector6<f64>>,
    /// Per marker: innovation covariance `S_i = H_i·P_θθ·H_iᵀ + σ²I`.
    pub S: Vec<Matrix3<f64>>,
    /// `R` with `R·Rᵀ = A = Σ H_iᵀH_i/σ²` (p×p; `A` is assembled here and factored in place).
    pub R: DMatrix<f64>,
    /// `X = Rᵀ·P_θθ` (p×p).
    pub X: DMatrix<f64>,
    /// `Q = I + Rᵀ·P_θθ·R` (p×p, lower triangle).
    pub Q: DMatrix<f64>,
    /// The Cholesky factor of `J·Q·J` (`J` the reversal; p×p lower).
    pub L_rev: DMatrix<f64>,
    /// `U = J·L_rev·J`, upper triangular with `Q = U·Uᵀ` (p×p).
    pub U: DMatrix<f64>,
    /// `L_γᵀ = U⁻¹·Rᵀ`, upper triangular with `Γ = L_γ·L_γᵀ` (p×p).
    pub L_gamma_T: DMatrix<f64>,
    /// `b = Σ H_iᵀy_i/σ²` (length p).
    pub b: DVector<f64>,
    /// `P_θθ·b` (length p).
    pub Pb: DVector<f64>,
    /// `L_γᵀ·P_θθ·b` (length p).
    pub w: DVector<f64>,
    /// `(I + A·P_θθ)⁻¹·b = b − L_γ·L_γᵀ·P_θθ·b` (length p).
    pub v: DVector<f64>,
    /// `W = P[:, θ]·L_γ` (n×p), so that `P⁺ = P − W·Wᵀ`.
    pub W: DMatrix<f64>,
}

impl MarkerStep {
    pub fn new(model: &Model, n: usize) -> MarkerStep {
        let (p, m, links) = (model.dof, model.markers.len(), model.links.len());
        MarkerStep {
            y: DVector::zeros(3 * m),
            G: Matrix6xX::zeros(p),
            Jr_delta: vec![Mat6::identity(); model.joints.len()],
            q_iter: model.zero_configuration(),
            nu_prev: DVector::zeros(n),
            L_theta: DMatrix::zeros(p, p),
            whitened_delta: DVector::zeros(p),
            C: vec![Matrix6::zeros(); links],
            W_bar: vec![Matrix6::zeros(); links],
            r_bar: vec![Vector6::zeros(); links],
            S: vec![Matrix3::zeros(); m],
            R: DMatrix::zeros(p, p),
            X: DMatrix::zeros(p, p),
            Q: DMatrix::zeros(p, p),
            L_rev: DMatrix::zeros(p, p),
            U: DMatrix::zeros(p, p),
            L_gamma_T: DMatrix::zeros(p, p),
            b: DVector::zeros(p),
            Pb: DVector::zeros(p),
            w: DVector::zeros(p),
            v: DVector::zeros(p),
            W: DMatrix::zeros(n, p),
        }
    }
}

/// IMU update (eqs. 9–12), one IMU (six rows) at a time.
#[derive(Clone, Debug)]
pub(super) struct ImuStep {
    /// The base joint's block of `P` before the update (the heading step H1, `heading.rs`).
    pub P_base: Mat6,
    /// IMUs whose downdates are applied together: `min(imus, IMU_BATCH)`.
    pub batch: usize,
    /// `V = P·Hᵀ·Ls⁻ᵀ` of the IMUs whose downdates `P −= V·Vᵀ` are pending (n × 6·`batch`).
    pub V: DMatrix<f64>,
    /// `Vᵀ` (6·`batch` × n): the pending gains as rows, contiguous per state column.
    pub Vt: DMatrix<f64>,
    /// `Dᵀ = V_<ᵀ[:, cols]·H_iᵀ` (6·`slot` × 6, column-major).
    pub Dt: Vec<f64>,
    /// `D = H_i·V_<[cols, :]`, one IMU's rows against the pending gains (6 × 6·`slot`).
    pub D: Vec<f64>,
    /// One IMU's six Jacobian rows over its path state columns, step-major (`6t + e`).
    pub H: Vec<f64>,
    /// The IMU's state columns: θ, then ω of the joints on its path, its own three bias
    /// columns (with bias state), then α of the path.
    pub cols: Vec<usize>,
}

impl ImuStep {
    pub fn new(model: &Model, n: usize) -> ImuStep {
        let batch = model.imus.len().clamp(1, imu_update::IMU_BATCH);
        ImuStep {
            P_base: Mat6::zeros(),
            batch,
            V: DMatrix::zeros(n, 6 * batch),
            Vt: DMatrix::zeros(6 * batch, n),
            Dt: vec![0.0; 36 * batch],
            D: vec![0.0; 36 * batch],
            H: vec![0.0; 6 * n],
            cols: Vec::with_capacity(n),
        }
    }
}

/// The UKF marker update and the general update tail (`finish_update`).
#[derive(Clone, Debug)]
pub(super) struct UkfStep {
    /// `L`, the Cholesky factor of `P` (n×n; sigma points `μ ⊕ ±√n·L_k`).
    pub L: DMatrix<f64>,
    /// Centred sigma-point predictions of the marker rows (3m × (2n + 1); the last column is the
    /// centre point, used when `ukf_kappa > 0`).
    pub Z: DMatrix<f64>,
    /// Innovation covariance `S` of the used rows (rows × rows), factored in place to `Ls`.
    pub S: DMatrix<f64>,
    /// `Cov(z, x)` of the used rows (rows × n), then `Ls⁻¹·Cov(z, x)`.
    pub W: DMatrix<f64>,
    /// Residual of the used rows, then `Ls⁻¹·` it.
    pub y: DVector<f64>,
}

impl UkfStep {
    pub fn new(model: &Model, n: usize, update: MarkerUpdate) -> UkfStep {
        let m = model.markers.len();
        if update != MarkerUpdate::Ukf {
            return UkfStep {
                L: DMatrix::zeros(0, 0),
                Z: DMatrix::zeros(0, 0),
                S: DMatrix::zeros(0, 0),
                W: DMatrix::zeros(0, 0),
                y: DVector::zeros(0),
            };
        }
        UkfStep {
            L: DMatrix::zeros(n, n),
            Z: DMatrix::zeros(3 * m, 2 * n + 1),
            S: DMatrix::zeros(3 * m, 3 * m),
            W: DMatrix::zeros(3 * m, n),
            y: DVector::zeros(3 * m),
        }
    }
}
