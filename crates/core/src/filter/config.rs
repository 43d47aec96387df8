//! Filter settings with defaults for human motion in SI units.

use crate::lie::Vec3;

/// How the marker update linearises the measurement.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MarkerUpdate {
    /// Extended Kalman filter: analytic Jacobian at the prediction (eqs. 10–12).
    Ekf,
    /// Unscented transform over sigma points `μ ⊕ σᵢ` (the paper's UKF baseline).
    Ukf,
}

/// Filter settings. Every field has a default tuned for human motion in general (see
/// [`FilterConfig::default`]); the docs of each field say how to tune it.
#[derive(Clone, Debug, PartialEq)]
pub struct FilterConfig {
    /// Marker noise standard deviation (m). Include soft-tissue and model mismatch, not only the
    /// camera noise: 1–3 mm for a calibrated model, 5–10 mm for a template skeleton.
    pub marker_std: f64,
    /// Gyroscope noise standard deviation (rad/s).
    pub gyro_std: f64,
    /// Accelerometer noise standard deviation (m/s²).
    pub accel_std: f64,
    /// White-jerk intensity of rotational dofs, `q` in `Q = q·[[dt⁵/20 …]]` ((rad/s³)²·s).
    /// Larger follows faster motion and trusts the measurements more.
    pub jerk_rotation: f64,
    /// White-jerk intensity of translational dofs ((m/s³)²·s).
    pub jerk_translation: f64,
    /// Per-joint overrides of the jerk intensity, by joint name (Lie-form name or own name).
    pub joint_jerk: Vec<(String, f64)>,
    /// Initial standard deviation of every position coordinate (rad or m).
    pub initial_position_std: f64,
    /// Initial standard deviation of every velocity coordinate (rad/s or m/s).
    pub initial_velocity_std: f64,
    /// Initial standard deviation of every acceleration coordinate (rad/s² or m/s²).
    pub initial_acceleration_std: f64,
    /// Chi-square gate on a marker's normalised innovation squared (3 dof); a marker above it is
    /// rejected for the frame. `f64::INFINITY` disables gating. Default 16.27 (99.9 %).
    pub gate_chi2: f64,
    /// Gravity in the world frame (m/s²).
    pub gravity: Vec3,
    /// EKF or UKF marker update.
    pub marker_update: MarkerUpdate,
    /// Gauss–Newton iterations of the EKF marker update (iterated EKF); 1 is the plain EKF of the
    /// paper. 2–3 help at low frame rates and when converging from far away, at 2–3× the cost.
    pub marker_iterations: usize,
    /// Adapt the noise online (default `true`; see `crates/core/src/filter/adapt.rs`). A factor on every
    /// jerk intensity is driven by the whiteness of the marker innovations (their correlation
    /// with the last 0.1 s of innovations: positive = the filter lags, raise the jerk; negative =
    /// it follows the noise, lower it), within ×1/100…×10 of the configured jerk; a common factor
    /// on `marker_std²` and the jerk keeps the mean NIS of the used markers at 3 (σ within
    /// ×1/10…×10), so that the gate and `P` stay meaningful. Occluded and rejected markers do not
    /// count. Both settle within 1–3 s from the configured values, which stay the starting point
    /// (and come back with `initialize_from_markers`); [`Filter::noise_factors`] reports them.
    /// `false` keeps the configured noise fixed (a textbook EKF, reproducible tuning).
    ///
    /// [`Filter::noise_factors`]: super::Filter::noise_factors
    pub adapt_noise: bool,
}

impl Default for FilterConfig {
    /// Defaults for human motion captured at 30–120 Hz: marker σ 5 mm, gyro σ 0.01 rad/s,
    /// accelerometer σ 0.1 m/s², rotational jerk 1e4 (rad/s³)²·s, translational 1e3, initial
    /// σ 1 (position), 1 (velocity), 10 (acceleration), gate 16.27, g = (0, 0, −9.81), noise
    /// adaptation on.
    fn default() -> Self {
        FilterConfig {
            marker_std: 0.005,
            gyro_std: 0.01,
            accel_std: 0.1,
            jerk_rotation: 1e4,
            jerk_translation: 1e3,
            joint_jerk: Vec::new(),
            initial_position_std: 1.0,
            initial_velocity_std: 1.0,
            initial_acceleration_std: 10.0,
            gate_chi2: 16.27,
            gravity: Vec3::new(0.0, 0.0, -9.81),
            marker_update: MarkerUpdate::Ekf,
            marker_iterations: 1,
            adapt_noise: true,
        }
    }
}

impl FilterConfig {
    /// Checks every number is finite and positive where it must be; names the first bad field.
    pub fn validate(&self) -> Result<(), String> {
        let positive = [
            ("marker_std", self.marker_std),
            ("gyro_std", self.gyro_std),
            ("accel_std", self.accel_std),
            ("initial_position_std", self.initial_position_std),
            ("initial_velocity_std", self.initial_velocity_std),
            ("initial_acceleration_std", self.initial_acceleration_std),
        ];
        for (name, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("{name} must be finite and > 0, got {v}"));
            }
        }
        let non_negative = [
            ("jerk_rotation", self.jerk_rotation),
            ("jerk_translation", self.jerk_translation),
        ];
        for (name, v) in non_negative {
            if !(v.is_finite() && v >= 0.0) {
                return Err(format!("{name} must be finite and >= 0, got {v}"));
            }
        }
        for (name, v) in &self.joint_jerk {
            if !(v.is_finite() && *v >= 0.0) {
                return Err(format!(
                    "joint_jerk for {name} must be finite and >= 0, got {v}"
                ));
            }
        }
        if self.marker_iterations == 0 || self.marker_iterations > 50 {
            return Err(format!(
                "marker_iterations must be 1..=50, got {}",
                self.marker_iterations
            ));
        }
        if self.gate_chi2.is_nan() || self.gate_chi2 <= 0.0 {
            return Err(format!(
                "gate_chi2 must be > 0 (or infinity), got {}",
                self.gate_chi2
            ));
        }
        if !self.gravity.iter().all(|g| g.is_finite()) {
            return Err("gravity must be finite".into());
        }
        Ok(())
    }
}
