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
mod workspace;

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
    /// Whether `P` still needs the reset of eq. (12) with `J_reset` (see `reset`).
    reset_pending: bool,
    /// Per joint: `J_r(ν)` of the last correction (the covariance reset of eq. 12), composed
    /// with an earlier one still pending.
    J_reset: Vec<Mat6>,
    /// The tangent correction `ν` of the last update (length n).
    nu: DVector<f64>,
    /// White-jerk intensity per dof (length p).
    jerk: Vec<f64>,
    /// Kinematics workspace.
    data: Data,
    /// Scratch of the prediction.
    predict_ws: workspace::PredictStep,
    /// Scratch of the marker update.
    marker_ws: workspace::MarkerStep,
    /// Scratch of the IMU update.
    imu_ws: workspace::ImuStep,
    /// Scratch of the UKF marker update (empty unless configured).
    ukf_ws: workspace::UkfStep,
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
            J_reset: vec![Mat6::identity(); model.joints.len()],
            nu: DVector::zeros(n),
            jerk,
            data: Data::new(&model),
            predict_ws: workspace::PredictStep::new(&model),
            marker_ws: workspace::MarkerStep::new(&model),
            imu_ws: workspace::ImuStep::new(&model),
            ukf_ws: workspace::UkfStep::new(&model, config.marker_update),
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
