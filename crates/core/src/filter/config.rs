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
    /// Weight κ of the UKF's centre sigma point (Julier's unscented transform, `n` = state size):
    /// points `μ` and `μ ⊕ ±√(n+κ)·Lₖ`, weights `κ/(n+κ)` and `1/(2(n+κ))`. Default 0: the
    /// spherical cubature set (`2n` points, no centre); κ > 0 gives the paper's `2n + 1` points
    /// (181 forward kinematics per frame for its 90-dimensional state). Range 0–1e6.
    pub ukf_kappa: f64,
    /// Gauss–Newton iterations of the EKF marker update (iterated EKF); 1 is the plain EKF of the
    /// paper. 2–3 help at low frame rates and when converging from far away, at 2–3× the cost.
    pub marker_iterations: usize,
    /// Adapt the noise online (default `true`; see `crates/core/src/filter/adapt.rs`). A factor on every
    /// jerk intensity is driven by the whiteness of the marker innovations (their correlation
    /// with the last 0.1 s of innovations: positive = the filter lags, raise the jerk; negative =
    /// it follows the noise, lower it), within ×1/100…×10 of the configured jerk; a common factor
    /// on `marker_std²` and the jerk keeps the mean NIS of the used markers at 3 (σ within
    /// ×1/10…×10), so that the gate and `P` stay meaningful; the adapted jerk stays at most ×5 of
    /// the configured one. Occluded and rejected markers do not
    /// count. Both settle within 1–3 s from the configured values, which stay the starting point
    /// (and come back with `initialize_from_markers`); [`Filter::noise_factors`] reports them.
    /// `false` keeps the configured noise fixed (a textbook EKF, reproducible tuning).
    ///
    /// [`Filter::noise_factors`]: super::Filter::noise_factors
    pub adapt_noise: bool,
    /// Plausibility bound on every marker coordinate and on the translations of
    /// [`Filter::set_state`] (m, default 1e4): a frame beyond it is refused with
    /// [`FilterError::OutOfRange`] and changes nothing.
    ///
    /// [`Filter::set_state`]: super::Filter::set_state
    /// [`FilterError::OutOfRange`]: super::FilterError::OutOfRange
    pub max_abs_coordinate: f64,
    /// Plausibility bound on gyroscope samples and on the velocities and accelerations of
    /// `set_state` (rad/s, m/s, rad/s², m/s²; default 1e5).
    pub max_abs_rate: f64,
    /// Plausibility bound on accelerometer samples (m/s², default 1e4 ≈ 1000 g).
    pub max_abs_accel: f64,
    /// Longest time step `predict` accepts (s, default 1): a larger one is a timestamp glitch or
    /// a gap to bridge with [`Filter::initialize_from_markers`], refused with
    /// [`FilterError::InvalidDt`].
    ///
    /// [`Filter::initialize_from_markers`]: super::Filter::initialize_from_markers
    /// [`FilterError::InvalidDt`]: super::FilterError::InvalidDt
    pub max_dt: f64,
    /// Re-initialise automatically when the filter is lost (default `true`; see
    /// `crates/core/src/filter/recovery.rs`): after a total occlusion of `reinit_occlusion`
    /// seconds, or when the visible markers' mean NIS per coordinate stays above `reinit_nis`
    /// for `reinit_nis_time` seconds with half of them above the gate, the marker update fits
    /// the frame ([`Filter::initialize_from_markers`]) instead. `false` keeps the textbook EKF.
    ///
    /// [`Filter::initialize_from_markers`]: super::Filter::initialize_from_markers
    pub auto_reinit: bool,
    /// Total occlusion after which the next frame re-initialises (s, default 0.5, range 0–3600).
    pub reinit_occlusion: f64,
    /// Mean NIS per coordinate above which the visible markers say the filter is lost
    /// (default 100, i.e. innovations ten times their predicted spread; range 1–1e12).
    pub reinit_nis: f64,
    /// How long the NIS must stay above `reinit_nis` (s, default 0.25, range 0–3600).
    pub reinit_nis_time: f64,
    /// Keep the whole-body heading's covariance in IMU updates (default `true`; see
    /// `crates/core/src/filter/heading.rs`): gyroscopes and accelerometers cannot see the
    /// rotation of the base about gravity, and a Schmidt update leaves its variance unchanged
    /// instead of letting it shrink (the textbook EKF's inconsistency). Marker updates, which see
    /// the heading, are unaffected. `false` is the textbook EKF.
    pub heading_consistent: bool,
    /// Estimate a constant-plus-random-walk gyroscope bias per IMU as state (default `true`; no-op
    /// for a model without IMUs): the state becomes `[θ; ω; α; b]` with `b` 3 values per IMU in
    /// its sensor frame, measured as `gyro = h_gyro(θ, ω) + b` (see `docs/imu.md`).
    pub estimate_gyro_bias: bool,
    /// Random-walk intensity of the gyroscope bias (rad/s/√s, default 1e-3: a MEMS bias drifts by
    /// about 0.06 rad/s in an hour), `Q_b = gyro_bias_walk²·dt·I`. Range 0–1.
    pub gyro_bias_walk: f64,
    /// Initial standard deviation of every gyroscope bias coordinate (rad/s, default 0.02, a few
    /// times the spread of uncalibrated MEMS gyros). Range 1e-9–10.
    pub initial_gyro_bias_std: f64,
    /// Correlation time τ_a of the floating base's linear acceleration (s, default 0.1; range
    /// 1e-3–∞): the base's translational acceleration follows the mean-reverting (Singer) model
    /// `α̇ = −α/τ_a + w` (eq. M1 of `crates/core/src/filter/singer.rs`, intensity
    /// `jerk_translation`) instead of a random walk. A person's pelvis acceleration reverses
    /// with every step (≈ 2 steps/s in walking, its autocorrelation falls to zero within a
    /// quarter step, 0.1–0.15 s) and is bounded (a few m/s², `Var(α) = q·τ_a/2` = (7 m/s²)² with
    /// the default jerk): a constant world acceleration `g × δ`, which would hide a base tilt
    /// `δ` from the accelerometers, is then implausible and the tilt observable (`docs/imu.md`).
    /// `f64::INFINITY` (with `base_velocity_time_constant` ∞) is the white-jerk model of every
    /// other dof. Only the SE(3) base's translation (of a model whose world link carries exactly
    /// one floating joint) is affected.
    pub base_accel_time_constant: f64,
    /// Correlation time τ_v of the floating base's linear velocity (s, default 2; range
    /// 1e-3–∞): `ω̇ = −ω/τ_v + α` on the base's translation (eq. M1): the pelvis velocity of a
    /// person decorrelates within a couple of strides (a stride ≈ 1 s: its vertical and lateral
    /// parts reverse every step, the forward one with starts, stops and turns). IMU-only, the base velocity is
    /// unobservable: without the reversion its estimate drifts (50 m/s after a minute at rest)
    /// and its cross-terms in the accelerometer model (`ω × v`) make the tilt spuriously
    /// certain; with it an IMU-only walk's mean speed is pulled toward zero (it is not
    /// observable anyway). With markers it is a pull of `dt/τ_v` per step that they override.
    /// `f64::INFINITY` is the constant-velocity limit.
    pub base_velocity_time_constant: f64,
}

impl Default for FilterConfig {
    /// Defaults for human motion captured at 30–120 Hz: marker σ 5 mm, gyro σ 0.01 rad/s,
    /// accelerometer σ 0.1 m/s², rotational jerk 1e4 (rad/s³)²·s, translational 1e3, initial
    /// σ 1 (position), 1 (velocity), 10 (acceleration), gate 16.27, g = (0, 0, −9.81), noise
    /// adaptation on, plausibility bounds 1e4 m, 1e5 rad/s, 1e4 m/s², dt ≤ 1 s, automatic re-initialisation
    /// after 0.5 s of total occlusion or 0.25 s with a mean NIS per coordinate above 100,
    /// heading-consistent IMU updates, gyroscope bias estimated (random walk 1e-3 rad/s/√s, initial σ 0.02 rad/s),
    /// base acceleration and velocity correlation times 0.1 s and 2 s.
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
            ukf_kappa: 0.0,
            marker_iterations: 1,
            adapt_noise: true,
            max_abs_coordinate: 1e4,
            max_abs_rate: 1e5,
            max_abs_accel: 1e4,
            max_dt: 1.0,
            auto_reinit: true,
            reinit_occlusion: 0.5,
            reinit_nis: 100.0,
            reinit_nis_time: 0.25,
            heading_consistent: true,
            estimate_gyro_bias: true,
            gyro_bias_walk: 1e-3,
            initial_gyro_bias_std: 0.02,
            base_accel_time_constant: 0.1,
            base_velocity_time_constant: 2.0,
        }
    }
}

/// Documented ranges of the numeric settings (inclusive): outside them every update would fail
/// or lose all precision (e.g. `marker_std = 1e-20` makes `R⁻¹` overflow the information matrix,
/// `jerk = 1e20` makes `Q` swamp `P` in one step).
pub const CONFIG_RANGES: [(&str, f64, f64); 19] = [
    ("marker_std", 1e-6, 10.0),
    ("gyro_std", 1e-9, 1e3),
    ("accel_std", 1e-9, 1e4),
    ("jerk_rotation", 0.0, 1e12),
    ("jerk_translation", 0.0, 1e12),
    ("initial_position_std", 1e-9, 1e4),
    ("initial_velocity_std", 1e-9, 1e5),
    ("initial_acceleration_std", 1e-9, 1e6),
    ("max_abs_coordinate", 1.0, 1e8),
    ("max_abs_rate", 1.0, 1e10),
    ("max_abs_accel", 1.0, 1e10),
    ("max_dt", 1e-6, 3600.0),
    ("reinit_occlusion", 0.0, 3600.0),
    ("reinit_nis", 1.0, 1e12),
    ("reinit_nis_time", 0.0, 3600.0),
    ("gyro_bias_walk", 0.0, 1.0),
    ("initial_gyro_bias_std", 1e-9, 10.0),
    ("base_accel_time_constant", 1e-3, f64::INFINITY),
    ("base_velocity_time_constant", 1e-3, f64::INFINITY),
];

impl FilterConfig {
    /// Checks every number is inside [`CONFIG_RANGES`] (finite, except the base time constants' `∞`); names the first bad field.
    pub fn validate(&self) -> Result<(), String> {
        let values = [
            self.marker_std,
            self.gyro_std,
            self.accel_std,
            self.jerk_rotation,
            self.jerk_translation,
            self.initial_position_std,
            self.initial_velocity_std,
            self.initial_acceleration_std,
            self.max_abs_coordinate,
            self.max_abs_rate,
            self.max_abs_accel,
            self.max_dt,
            self.reinit_occlusion,
            self.reinit_nis,
            self.reinit_nis_time,
            self.gyro_bias_walk,
            self.initial_gyro_bias_std,
            self.base_accel_time_constant,
            self.base_velocity_time_constant,
        ];
        for ((name, lo, hi), v) in CONFIG_RANGES.iter().zip(values) {
            if !(v >= *lo && v <= *hi) {
                return Err(format!("{name} must be in [{lo:e}, {hi:e}], got {v}"));
            }
        }
        for (name, v) in &self.joint_jerk {
            if !(*v >= 0.0 && *v <= 1e12) {
                return Err(format!(
                    "joint_jerk for {name} must be in [0, 1e12], got {v}"
                ));
            }
        }
        if self.marker_iterations == 0 || self.marker_iterations > 50 {
            return Err(format!(
                "marker_iterations must be 1..=50, got {}",
                self.marker_iterations
            ));
        }
        if !(self.ukf_kappa >= 0.0 && self.ukf_kappa <= 1e6) {
            return Err(format!(
                "ukf_kappa must be in [0, 1e6], got {}",
                self.ukf_kappa
            ));
        }
        if self.gate_chi2.is_nan() || self.gate_chi2 <= 0.0 {
            return Err(format!(
                "gate_chi2 must be > 0 (or infinity), got {}",
                self.gate_chi2
            ));
        }
        if !self.gravity.iter().all(|g| g.is_finite() && g.abs() <= 1e3) {
            return Err("gravity must be finite with |g| <= 1e3".into());
        }
        Ok(())
    }
}
