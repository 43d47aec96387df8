//! The LG-EKF on `X = (θ, ω, α)` with a constant-acceleration model (eqs. 5–12), and its
//! baselines: the Euler-angle EKF is this same filter over [`Model::euler`](crate::model::Model)
//! (only SO(2)/R factors), and the UKF baseline is [`MarkerUpdate::Ukf`].
//!
//! Symbols keep their names from the paper: `P` state covariance (`n×n`, `n = 3p`, order
//! `[θ; ω; α]`), `F` state transition, `Q` process noise, `H` measurement Jacobian, `R` measurement
//! noise, `K` gain, `ν` tangent correction, `Ω` the motion increment of eq. (6).
//!
//! Structure exploited (no dense `n×n` product with `F` and no measurement-sized inverse for
//! markers): `F` is block diagonal per joint after grouping `(θⱼ, ωⱼ, αⱼ)`; marker `H` has only
//! position columns, so the marker update works in information form on the `p×p` position block
//! (Woodbury). One filter is used by one thread at a time; the model is shared read-only.
#![allow(non_snake_case)]

mod adapt;
mod config;
mod imu_update;
mod init;
pub(crate) mod linalg;
mod marker_update;
mod predict;
mod reset;
mod state;
mod ukf;

pub use config::{FilterConfig, MarkerUpdate};
pub use init::InitReport;
pub use state::MarkerStatus;

use std::sync::Arc;

use nalgebra::{DMatrix, DVector};

use crate::kinematics::Data;
use crate::lie::{Element, Mat6};
use crate::model::{JointKind, Model};

/// Why a filter call failed. The filter is unchanged after any error.
#[derive(Clone, Debug, PartialEq)]
pub enum FilterError {
    /// An input slice has the wrong length.
    SizeMismatch {
        what: &'static str,
        expected: usize,
        got: usize,
    },
    /// An input holds an infinite number (or NaN where NaN does not mean "missing").
    NonFinite { what: &'static str },
    /// The time step is not finite and positive.
    InvalidDt(f64),
    /// A configuration value is invalid.
    InvalidConfig(String),
    /// The covariance lost positive definiteness (numerical breakdown).
    NotPositiveDefinite,
    /// Not enough visible markers to initialise.
    NotEnoughMarkers { visible: usize },
}

impl std::fmt::Display for FilterError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            FilterError::SizeMismatch {
                what,
                expected,
                got,
            } => {
                write!(f, "{what}: expected {expected} values, got {got}")
            }
            FilterError::NonFinite { what } => write!(f, "{what}: contains a non-finite number"),
            FilterError::InvalidDt(dt) => write!(f, "dt must be finite and > 0, got {dt}"),
            FilterError::InvalidConfig(m) => write!(f, "invalid filter configuration: {m}"),
            FilterError::NotPositiveDefinite => {
                write!(
                    f,
                    "covariance is not positive definite (numerical breakdown)"
                )
            }
            FilterError::NotEnoughMarkers { visible } => {
                write!(f, "not enough visible markers to initialise ({visible})")
            }
        }
    }
}

impl std::error::Error for FilterError {}

/// Preallocated buffers of the filter; sized once from the model.
#[derive(Clone, Debug)]
struct Workspace {
    /// `n×n` scratch for `F·P` and covariance updates.
    nn: DMatrix<f64>,
    /// Per joint: its θ rows of `F` (eq. 8), the blocks `[Ad(Exp(−Ω))·J, dt·J_r(Ω),
    /// dt²/2·J_r(Ω)]` over the sources θ_j, ω_j, α_j (`J` a pending reset, else `I`).
    f_theta: Vec<[Mat6; 3]>,
    /// Per joint: `J_r(Ω)` (eq. 8) or `J_r(δ)` (iterated update).
    jr: Vec<Mat6>,
    /// Per joint: `J_r(ν)` of the last correction (the covariance reset of eq. 12).
    jr_reset: Vec<Mat6>,
    /// Motion increment `Ω_θ` (length p) or correction `ν` scratch.
    step: DVector<f64>,
    /// `p×p` information matrix `A = HᵀR⁻¹H`, then its factor `R_A` (marker update).
    A: DMatrix<f64>,
    /// `p×p` Cholesky factor of `P_θθ` (the iterated update's MAP cost).
    L: DMatrix<f64>,
    /// `p×p` `L_γ`, the lower triangular factor of `Γ`.
    AL: DMatrix<f64>,
    /// `p×p` `Q = I + R_Aᵀ·P_θθ·R_A`.
    M: DMatrix<f64>,
    /// `p×p` Cholesky factor of `J·Q·J`.
    G: DMatrix<f64>,
    /// `n×p` `W = P[:,θ]·L_γ` (marker update), `(P·Fᵀ)[:, θ]` (prediction).
    BG: DMatrix<f64>,
    /// `p×p` `R_Aᵀ`, then `L_γᵀ`.
    LT: DMatrix<f64>,
    /// `p×p` `R_Aᵀ·P_θθ`.
    X: DMatrix<f64>,
    /// Length-p information vector `b = HᵀR⁻¹y`, then `(I + A P_θθ)⁻¹ b`.
    b: DVector<f64>,
    /// Length-p scratch.
    u: DVector<f64>,
    /// Length-n correction ν.
    nu: DVector<f64>,
    /// Iterated update: the previous iterate's correction.
    nu_prev: DVector<f64>,
    /// Marker residuals `z − h` (3m).
    y: DVector<f64>,
    /// General update: `Cov(z, x)` (rows × n), then `Ls⁻¹·Cov(z, x)`.
    W: DMatrix<f64>,
    /// UKF: centred sigma-point predictions of the used marker rows (rows × 2n).
    Zs: DMatrix<f64>,
    /// General update: innovation covariance (rows × rows).
    S: DMatrix<f64>,
    /// General update: residual.
    yg: DVector<f64>,
    /// Iterated update: the configuration `μ⁻·Exp(δ_i)` being linearised at.
    q_iter: Vec<Element>,
    /// IMU update: `P·Hᵀ` then `U = P·Hᵀ·Ls⁻ᵀ` of the IMUs whose downdates are pending
    /// (n × 6·[`imu_update::IMU_BATCH`]).
    U: DMatrix<f64>,
    /// IMU update: one IMU's six Jacobian rows over its path columns, step-major (`6t + e`).
    hi: Vec<f64>,
    /// Per IMU: state columns (θ, ω and α) of the joints on its path.
    imu_cols: Vec<Vec<usize>>,
    /// Per moving joint: the markers on links below it (the gate's branch-release rule).
    branch_markers: Vec<Vec<usize>>,
    /// Per marker: state columns (θ offsets) of the joints on its path.
    marker_cols: Vec<Vec<usize>>,
    /// Markers grouped by link, with the link's path columns.
    marker_groups: Vec<MarkerGroup>,
    /// Spatial twist `[Tc − Tφ × c; Tφ]` of every state column at the current linearisation
    /// (6 per θ column); `G_ℓ` is its columns on the path to `ℓ`.
    twists: Vec<f64>,
    /// Links ordered parents first.
    link_order: Vec<usize>,
    /// Per link: θ columns of the joints on its path, ascending.
    link_cols: Vec<Vec<usize>>,
    /// Per link: `G_ℓ·P[path, path]·G_ℓᵀ` (6×6) of the current frame.
    link_c: Vec<nalgebra::Matrix6<f64>>,
    /// Per link: `Σ E_iᵀE_i` over the used markers of its subtree (information matrix build).
    wbar: Vec<nalgebra::Matrix6<f64>>,
    /// Per link: `Σ E_iᵀy_i` over the used markers of its subtree.
    rbar: Vec<nalgebra::Vector6<f64>>,
    /// Per marker: innovation covariance `S_i` of the current frame.
    s3: Vec<nalgebra::Matrix3<f64>>,
}

/// θ columns of the joints on the path to `link`, ascending.
fn marker_cols_of(model: &Model, link: usize) -> Vec<usize> {
    let mut cols: Vec<usize> = model.link_path[link]
        .iter()
        .flat_map(|&j| {
            let jt = &model.joints[j];
            jt.offset..jt.offset + jt.dof()
        })
        .collect();
    cols.sort_unstable();
    cols
}

/// Markers on one link and that link's path columns (ascending θ offsets).
#[derive(Clone, Debug)]
struct MarkerGroup {
    markers: Vec<usize>,
    cols: Vec<usize>,
    /// The link.
    link: usize,
}

/// One LG-EKF (or Euler EKF / UKF) over a shared model.
#[derive(Clone, Debug)]
pub struct Filter {
    model: Arc<Model>,
    config: FilterConfig,
    /// Position part θ, one element per joint.
    q: Vec<Element>,
    /// Body-frame joint velocities ω (length p).
    omega: DVector<f64>,
    /// Body-frame joint accelerations α (length p).
    alpha: DVector<f64>,
    /// Tangent covariance (n×n, order `[θ; ω; α]`) at the mean, or, while `reset_pending`, at
    /// the mean before the last correction (the reset `J_r(ν)·P·J_r(ν)ᵀ` still to apply).
    P: DMatrix<f64>,
    /// Whether `P` still needs the reset of eq. (12) with `ws.jr_reset` (see `reset`).
    reset_pending: bool,
    /// White-jerk intensity per dof (length p).
    jerk: Vec<f64>,
    /// Kinematics workspace.
    data: Data,
    ws: Workspace,
    /// Per-frame marker statistics.
    stats: state::MarkerStats,
    /// Normalised innovation squared of the last IMU update.
    imu_nis: f64,
    /// Online noise adaptation ([`FilterConfig::adapt_noise`]).
    adapt: adapt::Adapt,
}

impl Filter {
    /// A filter at the zero pose with the configured initial covariance.
    pub fn new(model: Arc<Model>, config: FilterConfig) -> Result<Filter, FilterError> {
        config.validate().map_err(FilterError::InvalidConfig)?;
        let p = model.dof;
        let n = 3 * p;
        let mut jerk = vec![0.0; p];
        for joint in &model.joints {
            let lie_name = model
                .lie_joint_names
                .get(joint.lie_joint.0)
                .map(String::as_str);
            let over = config
                .joint_jerk
                .iter()
                .find(|(name, _)| name == &joint.name || Some(name.as_str()) == lie_name)
                .map(|(_, v)| *v);
            for k in 0..joint.dof() {
                let translational = match joint.kind {
                    JointKind::Prismatic { .. } => true,
                    JointKind::Floating => k < 3,
                    _ => false,
                };
                let default = if translational {
                    config.jerk_translation
                } else {
                    config.jerk_rotation
                };
                jerk[joint.offset + k] = over.unwrap_or(default);
            }
        }
        for (name, _) in &config.joint_jerk {
            let known = model.joints.iter().any(|j| &j.name == name)
                || model.lie_joint_names.iter().any(|j| j == name);
            if !known {
                return Err(FilterError::InvalidConfig(format!(
                    "joint_jerk names an unknown joint '{name}'"
                )));
            }
        }
        let m = model.markers.len();
        let rows = (3 * m).max(6 * model.imus.len());
        let marker_cols = model
            .markers
            .iter()
            .map(|mk| marker_cols_of(&model, mk.link))
            .collect();
        let ws = Workspace {
            nn: DMatrix::zeros(n, n),
            f_theta: vec![[Mat6::zeros(); 3]; model.joints.len()],
            jr: vec![Mat6::identity(); model.joints.len()],
            jr_reset: vec![Mat6::identity(); model.joints.len()],
            step: DVector::zeros(p),
            A: DMatrix::zeros(p, p),
            L: DMatrix::zeros(p, p),
            AL: DMatrix::zeros(p, p),
            M: DMatrix::zeros(p, p),
            G: DMatrix::zeros(p, p),
            BG: DMatrix::zeros(n, p),
            LT: DMatrix::zeros(p, p),
            X: DMatrix::zeros(p, p),
            b: DVector::zeros(p),
            u: DVector::zeros(p),
            nu: DVector::zeros(n),
            nu_prev: DVector::zeros(n),
            y: DVector::zeros(3 * m),
            W: DMatrix::zeros(rows, n),
            Zs: if config.marker_update == MarkerUpdate::Ukf {
                DMatrix::zeros(3 * m, 2 * n)
            } else {
                DMatrix::zeros(0, 0)
            },
            S: DMatrix::zeros(rows, rows),
            yg: DVector::zeros(rows),
            marker_groups: (0..model.links.len())
                .filter_map(|l| {
                    let markers: Vec<usize> =
                        (0..m).filter(|&i| model.markers[i].link == l).collect();
                    (!markers.is_empty()).then(|| MarkerGroup {
                        cols: marker_cols_of(&model, l),
                        link: l,
                        markers,
                    })
                })
                .collect(),
            twists: vec![0.0; 6 * p],
            link_order: {
                let mut order: Vec<usize> = (0..model.links.len()).collect();
                order.sort_by_key(|&l| model.link_path[l].len());
                order
            },
            link_cols: (0..model.links.len())
                .map(|l| marker_cols_of(&model, l))
                .collect(),
            link_c: vec![nalgebra::Matrix6::zeros(); model.links.len()],
            wbar: vec![nalgebra::Matrix6::zeros(); model.links.len()],
            rbar: vec![nalgebra::Vector6::zeros(); model.links.len()],
            s3: vec![nalgebra::Matrix3::zeros(); m],
            marker_cols,
            q_iter: model.zero_configuration(),
            branch_markers: model
                .moving_joints()
                .map(|j| {
                    (0..m)
                        .filter(|&i| model.link_path[model.markers[i].link].contains(&j))
                        .collect()
                })
                .collect(),
            U: DMatrix::zeros(n, 6 * imu_update::IMU_BATCH),
            hi: vec![0.0; 6 * n],
            imu_cols: model
                .imus
                .iter()
                .map(|imu| {
                    let pos: Vec<usize> = model.link_path[imu.link]
                        .iter()
                        .flat_map(|&j| {
                            model.joints[j].offset..model.joints[j].offset + model.joints[j].dof()
                        })
                        .collect();
                    (0..3)
                        .flat_map(|b| pos.iter().map(move |c| b * p + c))
                        .collect()
                })
                .collect(),
        };
        let mut P = DMatrix::zeros(n, n);
        for i in 0..p {
            P[(i, i)] = config.initial_position_std.powi(2);
            P[(p + i, p + i)] = config.initial_velocity_std.powi(2);
            P[(2 * p + i, 2 * p + i)] = config.initial_acceleration_std.powi(2);
        }
        Ok(Filter {
            q: model.zero_configuration(),
            omega: DVector::zeros(p),
            alpha: DVector::zeros(p),
            P,
            reset_pending: false,
            jerk,
            data: Data::new(&model),
            ws,
            stats: state::MarkerStats::new(m),
            imu_nis: 0.0,
            adapt: adapt::Adapt::new(m, config.adapt_noise),
            config,
            model,
        })
    }

    /// The shared model.
    pub fn model(&self) -> &Arc<Model> {
        &self.model
    }

    /// The configuration in use.
    pub fn config(&self) -> &FilterConfig {
        &self.config
    }

    /// Factors the noise adaptation applies to the configured noise, `(jerk, marker_std)`: every
    /// white-jerk intensity is multiplied by the first, the marker σ by the second (both 1 without
    /// [`FilterConfig::adapt_noise`] and after [`Filter::initialize_from_markers`]).
    pub fn noise_factors(&self) -> (f64, f64) {
        (
            self.adapt.jerk_factor(),
            self.adapt.marker_var_factor().sqrt(),
        )
    }

    /// Marker variance in use: `marker_std²` times the adapted factor.
    #[inline]
    pub(crate) fn marker_var(&self) -> f64 {
        self.config.marker_std.powi(2) * self.adapt.marker_var_factor()
    }

    /// State dimension `n = 3p`.
    pub fn state_dim(&self) -> usize {
        3 * self.model.dof
    }
}
