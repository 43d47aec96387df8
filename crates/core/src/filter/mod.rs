//! The LG-EKF on `X = (θ, ω, α)` with a constant-acceleration model (eqs. 5–12), and its
//! baselines: the Euler-angle EKF is this same filter over [`Model::euler`](crate::model::Model)
//! (only SO(2)/R factors), and the UKF baseline is [`MarkerUpdate::Ukf`].
//!
//! Symbols keep their names from the paper: `P` state covariance (`n×n`, `n = 3p + 3k`, order
//! `[θ; ω; α; b]`, `b` the gyroscope biases of the `k` IMUs when
//! [`FilterConfig::estimate_gyro_bias`] is on, else `k = 0`), `F` state transition, `Q` process noise, `H` measurement Jacobian, `R` measurement
//! noise, `K` gain, `ν` tangent correction, `Ω` the motion increment of eq. (6).
//!
//! Structure exploited (no dense `n×n` product with `F` and no measurement-sized inverse for
//! markers): `F` is block diagonal per joint after grouping `(θⱼ, ωⱼ, αⱼ)`; marker `H` has only
//! position columns, so the marker update works in information form on the `p×p` position block
//! (Woodbury). One filter is used by one thread at a time; the model is shared read-only.
#![allow(non_snake_case)]

mod adapt;
mod bias;
mod config;
mod heading;
mod imu_update;
mod init;
pub(crate) mod linalg;
mod marker_update;
mod outlier;
mod predict;
mod recovery;
mod reset;
mod singer;
mod state;
mod transaction;
mod ukf;
mod weights;
mod workspace;

pub use bias::{
    find_still_window, STILL_ACCEL_NORM_OFFSET, STILL_ACCEL_NORM_STD, STILL_BIAS_STD_FLOOR,
    STILL_GYRO_MAGNITUDE, STILL_GYRO_STD, STILL_WINDOW,
};
pub use config::{FilterConfig, MarkerUpdate, CONFIG_RANGES};
pub use init::InitReport;
pub use predict::{DIAGONAL_LOADING, ROTATION_CEILING, TRANSLATION_CEILING};
pub use state::MarkerStatus;
pub use weights::MAX_MARKER_WEIGHT;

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
    /// The call produced a non-finite state or a covariance that is not positive definite; the
    /// filter was left as it was before the call.
    NumericalFailure,
    /// An input is beyond its plausibility bound ([`FilterConfig::max_abs_coordinate`] and
    /// friends): `what` names it, `bound` is the bound.
    OutOfRange { what: &'static str, bound: f64 },
    /// The model is too large for a filter: its `dof` and the memory the filter would need.
    ModelTooLarge { dof: usize, bytes: usize },
}

/// Largest model a filter accepts (dof; the filter needs `O(dof²)` memory, 9·dof² values for `P`).
pub const MAX_DOF: usize = 1000;
/// Largest memory a filter may allocate (bytes, 4 GiB).
pub const MAX_FILTER_BYTES: usize = 1 << 32;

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
            FilterError::InvalidDt(dt) => {
                write!(f, "dt must be finite, > 0 and <= max_dt, got {dt}")
            }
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
            FilterError::NumericalFailure => write!(
                f,
                "numerical failure: the result was not finite or the covariance not positive \
                 definite; the filter is unchanged"
            ),
            FilterError::OutOfRange { what, bound } => {
                write!(
                    f,
                    "{what}: a value exceeds the plausibility bound {bound:e}"
                )
            }
            FilterError::ModelTooLarge { dof, bytes } => write!(
                f,
                "model too large for a filter: {dof} dof would need {:.1} GB (at most {MAX_DOF} \
                 dof and {:.1} GB)",
                *bytes as f64 / 1e9,
                MAX_FILTER_BYTES as f64 / 1e9
            ),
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
    /// Gyroscope bias `b` per IMU in its sensor frame (length 3k, empty without bias state).
    gyro_bias: DVector<f64>,
    /// Tangent covariance (n×n, order `[θ; ω; α; b]`) at the mean, or, while `reset_pending`, at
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
    /// Weight per marker (eq. W1; 1 unless [`Filter::set_marker_weights`]).
    marker_weight: Vec<f64>,
    /// Whether a weight is 0 (those markers read as occluded, `weights.rs`).
    ignores_markers: bool,
    /// Scratch frame of `weights.rs` (3·markers).
    masked_frame: Vec<f64>,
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
    /// Outlier screen of the marker update (`outlier.rs`).
    screen: outlier::Screen,
    /// Divergence detection and re-initialisation (`recovery.rs`).
    recovery: recovery::Recovery,
    /// The state before the running call (`transaction.rs`).
    backup: Box<transaction::Backup>,
    /// The positive-definiteness check of every call (`transaction.rs`).
    pd: transaction::PdCheck,
}

impl Filter {
    /// A filter at the zero pose with the configured initial covariance.
    pub fn new(model: Arc<Model>, config: FilterConfig) -> Result<Filter, FilterError> {
        config.validate().map_err(FilterError::InvalidConfig)?;
        let p = model.dof;
        let n = 3 * p + bias_dim(&model, &config);
        // n×n: P, its backup, the scratch and the PD check; n×p: BG; rows×n: W, rows²: S; UKF
        // 3m×(2n+1).
        let m3 = 3 * model.markers.len();
        let rows = m3.max(6 * model.imus.len());
        let values = (4 * n * n + n * p + rows * n + rows * rows + 6 * n).saturating_add(
            if config.marker_update == MarkerUpdate::Ukf {
                m3 * (2 * n + 1)
            } else {
                0
            },
        );
        let bytes = values.saturating_mul(8);
        if p > MAX_DOF || bytes > MAX_FILTER_BYTES {
            return Err(FilterError::ModelTooLarge { dof: p, bytes });
        }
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
        for i in 3 * p..n {
            P[(i, i)] = config.initial_gyro_bias_std.powi(2);
        }
        let mut filter = Filter {
            q: model.zero_configuration(),
            omega: DVector::zeros(p),
            alpha: DVector::zeros(p),
            gyro_bias: DVector::zeros(n - 3 * p),
            P,
            reset_pending: false,
            J_reset: vec![Mat6::identity(); model.joints.len()],
            nu: DVector::zeros(n),
            jerk,
            marker_weight: vec![1.0; m],
            ignores_markers: false,
            masked_frame: vec![0.0; 3 * m],
            data: Data::new(&model),
            predict_ws: workspace::PredictStep::new(&model, n),
            marker_ws: workspace::MarkerStep::new(&model, n),
            imu_ws: workspace::ImuStep::new(&model, n),
            ukf_ws: workspace::UkfStep::new(&model, n, config.marker_update),
            stats: state::MarkerStats::new(m),
            imu_nis: 0.0,
            adapt: adapt::Adapt::new(m, config.adapt_noise),
            screen: outlier::Screen::new(&model),
            recovery: recovery::Recovery::new(&model.zero_configuration()),
            backup: Box::new(transaction::Backup::empty()),
            pd: transaction::PdCheck::new(n),
            config,
            model,
        };
        filter.backup = Box::new(transaction::Backup::of(&filter));
        Ok(filter)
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

    /// Marker `i`'s own adapted σ factor (eq. A3 in `adapt.rs`; 1 to 3, on top of
    /// [`Filter::noise_factors`]); panics if `i` is not a marker index.
    pub fn marker_noise_factor(&self, i: usize) -> f64 {
        self.adapt.marker_factor(i).sqrt()
    }

    /// Marker variance in use: `marker_std²` times the adapted factor.
    #[inline]
    pub(crate) fn marker_var(&self) -> f64 {
        self.config.marker_std.powi(2) * self.adapt.marker_var_factor()
    }

    /// Variance of marker `i` in use (eqs. W1, A3): [`Filter::marker_var`] times the marker's
    /// adapted factor over its weight.
    #[inline]
    pub(crate) fn marker_var_of(&self, i: usize) -> f64 {
        self.marker_var() * self.adapt.marker_factor(i) / self.marker_weight[i]
    }

    /// Marker `i`'s information relative to [`Filter::marker_var`]: `marker_var / marker_var_of(i)`.
    #[inline]
    pub(crate) fn marker_info_weight(&self, i: usize) -> f64 {
        self.marker_weight[i] / self.adapt.marker_factor(i)
    }

    /// State dimension `n = 3p + 3k`: `[θ; ω; α]` and, with
    /// [`FilterConfig::estimate_gyro_bias`], the gyroscope bias `b` of each of the `k` IMUs.
    pub fn state_dim(&self) -> usize {
        self.P.nrows()
    }
}

/// Length of the gyroscope-bias part of the state: `3·imus` with
/// [`FilterConfig::estimate_gyro_bias`], else 0.
fn bias_dim(model: &Model, config: &FilterConfig) -> usize {
    if config.estimate_gyro_bias {
        3 * model.imus.len()
    } else {
        0
    }
}
