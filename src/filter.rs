//! `lgekf_config_default`, `lgekf_create`, `lgekf_destroy`, predict/update and the state getters.

use std::ops::{Deref, DerefMut};
use std::sync::Arc;

use libc::{c_double, size_t};
use nalgebra::DMatrix;

use super::error::{lgekf_status, lgekf_status::*, Error, Result};
use super::model::{
    configuration_from_log, configuration_to_log, lgekf_model, lgekf_representation,
};
use super::ptr;
use lgekf_core::filter::{Filter, FilterConfig, MarkerStatus, MarkerUpdate};
use lgekf_core::lie::{Vec3, SO3};
use lgekf_core::model::{EulerOrder, Representation};

/// Axis order of the three revolute joints an SO(3) joint becomes in the Euler representation:
/// `LGEKF_EULER_XYZ` means R = Rx(a)·Ry(b)·Rz(c) (joints declared as revolute triples in the URDF
/// keep their own axes).
#[repr(i32)]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum lgekf_euler_order {
    LGEKF_EULER_XYZ = 0,
    LGEKF_EULER_XZY = 1,
    LGEKF_EULER_YXZ = 2,
    LGEKF_EULER_YZX = 3,
    LGEKF_EULER_ZXY = 4,
    LGEKF_EULER_ZYX = 5,
}

/// How the marker update linearises.
#[repr(i32)]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum lgekf_marker_update {
    /// Extended Kalman filter (analytic Jacobian; iterated when `marker_iterations` > 1).
    LGEKF_MARKER_UPDATE_EKF = 0,
    /// Unscented transform over sigma points (the paper's UKF baseline).
    LGEKF_MARKER_UPDATE_UKF = 1,
}

/// What the last marker update did with one marker (`lgekf_get_marker_status`).
#[repr(i32)]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum lgekf_marker_status {
    /// Used in the update (accepted).
    LGEKF_MARKER_USED = 0,
    /// Occluded (a NaN in its triple) or not measured yet.
    LGEKF_MARKER_OCCLUDED = 1,
    /// Rejected by the chi-square gate.
    LGEKF_MARKER_REJECTED = 2,
}

/// Filter settings, SI units. Fill it with `lgekf_config_default`, then change fields.
/// Enum-valued fields are `int32_t` holding the enum's value; an unknown value is
/// `LGEKF_INVALID_CONFIG`.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct lgekf_config {
    /// An `lgekf_representation`: LIE (LG-EKF, default) or EULER (Euler-angle EKF baseline).
    pub representation: i32,
    /// An `lgekf_euler_order`, used when `representation` is EULER and the model is in Lie form
    /// (a model already in Euler form keeps its axes). Default XYZ.
    pub euler_order: i32,
    /// An `lgekf_marker_update`. Default EKF.
    pub marker_update: i32,
    /// Gauss–Newton iterations of the EKF marker update, 1..=50 (1 = plain EKF, default).
    pub marker_iterations: u32,
    /// Marker noise standard deviation, m (> 0). Default 0.005.
    pub marker_std: c_double,
    /// Gyroscope noise standard deviation, rad/s (> 0). Default 0.01.
    pub gyro_std: c_double,
    /// Accelerometer noise standard deviation, m/s² (> 0). Default 0.1.
    pub accel_std: c_double,
    /// White-jerk intensity of rotational dofs, (rad/s³)²·s (≥ 0). Default 1e4.
    pub jerk_rotation: c_double,
    /// White-jerk intensity of translational dofs, (m/s³)²·s (≥ 0). Default 1e3.
    pub jerk_translation: c_double,
    /// Initial standard deviation of every position coordinate, rad or m (> 0). Default 1.
    pub initial_position_std: c_double,
    /// Initial standard deviation of every velocity coordinate (> 0). Default 1.
    pub initial_velocity_std: c_double,
    /// Initial standard deviation of every acceleration coordinate (> 0). Default 10.
    pub initial_acceleration_std: c_double,
    /// Chi-square gate on a marker's normalised innovation squared (3 dof), > 0; INFINITY
    /// disables gating. Default 16.27 (99.9 %).
    pub gate_chi2: c_double,
    /// Gravity in the world frame, m/s². Default (0, 0, −9.81).
    pub gravity: [c_double; 3],
    /// 1 (default): adapt the jerk intensities and the marker σ online (innovation whiteness and
    /// consistency, see `FilterConfig::adapt_noise`); 0: keep the configured noise fixed.
    pub adapt_noise: u32,
    /// Plausibility bound on marker coordinates and on `lgekf_set_state` translations, m.
    /// Default 1e4; a frame beyond it is `LGEKF_OUT_OF_RANGE` and changes nothing.
    pub max_abs_coordinate: c_double,
    /// Plausibility bound on gyroscope samples and `lgekf_set_state` rates, rad/s or m/s.
    /// Default 1e5.
    pub max_abs_rate: c_double,
    /// Plausibility bound on accelerometer samples, m/s². Default 1e4.
    pub max_abs_accel: c_double,
    /// Longest `dt` that `lgekf_predict` accepts, s. Default 1 (a longer one is `LGEKF_INVALID_DT`).
    pub max_dt: c_double,
    /// 1 (default): re-initialise from the markers when the filter is lost (see
    /// `lgekf_get_reinitialized`); 0: never (the textbook EKF).
    pub auto_reinit: u32,
    /// Total occlusion after which the next frame re-initialises, s (0–3600). Default 0.5.
    pub reinit_occlusion: c_double,
    /// Mean NIS per coordinate of the visible markers above which the filter counts as lost
    /// (1–1e12). Default 100.
    pub reinit_nis: c_double,
    /// How long the NIS must stay above `reinit_nis` before re-initialising, s (0–3600). Default 0.25.
    pub reinit_nis_time: c_double,
    /// UKF sigma points: 0 (default) the 2n cubature points; κ > 0 adds the centre point with
    /// weight κ/(n+κ) (2n+1 points, the paper's UKF), 0–1e6.
    pub ukf_kappa: c_double,
    /// 1 (default): IMU updates keep the variance of the whole-body heading, which gyroscopes and
    /// accelerometers cannot see (a Schmidt update, see `FilterConfig::heading_consistent`);
    /// 0: the textbook EKF, whose heading σ shrinks without a heading measurement.
    pub heading_consistent: u32,
    /// 1 (default): estimate a gyroscope bias per IMU as state (`lgekf_get_gyro_bias`; the state
    /// dimension becomes 3·dof + 3·imus); 0: none. No effect on a model without IMUs.
    pub estimate_gyro_bias: u32,
    /// Random-walk intensity of the gyroscope bias, rad/s/√s (0–1). Default 1e-3.
    pub gyro_bias_walk: c_double,
    /// Initial standard deviation of every gyroscope bias coordinate, rad/s (1e-9–10). Default 0.02.
    pub initial_gyro_bias_std: c_double,
    /// Correlation time of the floating base's linear acceleration, s (1e-3–INFINITY): a
    /// mean-reverting (Singer) model that makes the base tilt observable from IMUs (see
    /// `FilterConfig::base_accel_time_constant`); INFINITY is the white-jerk model. Default 0.1.
    pub base_accel_time_constant: c_double,
    /// Correlation time of the floating base's linear velocity, s (1e-3–INFINITY; see
    /// `FilterConfig::base_velocity_time_constant`); INFINITY: constant velocity. Default 2.
    pub base_velocity_time_constant: c_double,
}

impl lgekf_config {
    pub(crate) fn from_rust(c: &FilterConfig) -> lgekf_config {
        lgekf_config {
            representation: lgekf_representation::LGEKF_REPRESENTATION_LIE as i32,
            euler_order: lgekf_euler_order::LGEKF_EULER_XYZ as i32,
            marker_update: match c.marker_update {
                MarkerUpdate::Ekf => lgekf_marker_update::LGEKF_MARKER_UPDATE_EKF as i32,
                MarkerUpdate::Ukf => lgekf_marker_update::LGEKF_MARKER_UPDATE_UKF as i32,
            },
            marker_iterations: u32::try_from(c.marker_iterations).unwrap_or(1),
            marker_std: c.marker_std,
            gyro_std: c.gyro_std,
            accel_std: c.accel_std,
            jerk_rotation: c.jerk_rotation,
            jerk_translation: c.jerk_translation,
            initial_position_std: c.initial_position_std,
            initial_velocity_std: c.initial_velocity_std,
            initial_acceleration_std: c.initial_acceleration_std,
            gate_chi2: c.gate_chi2,
            gravity: [c.gravity.x, c.gravity.y, c.gravity.z],
            adapt_noise: u32::from(c.adapt_noise),
            max_abs_coordinate: c.max_abs_coordinate,
            max_abs_rate: c.max_abs_rate,
            max_abs_accel: c.max_abs_accel,
            max_dt: c.max_dt,
            auto_reinit: u32::from(c.auto_reinit),
            reinit_occlusion: c.reinit_occlusion,
            reinit_nis: c.reinit_nis,
            reinit_nis_time: c.reinit_nis_time,
            ukf_kappa: c.ukf_kappa,
            heading_consistent: u32::from(c.heading_consistent),
            estimate_gyro_bias: u32::from(c.estimate_gyro_bias),
            gyro_bias_walk: c.gyro_bias_walk,
            initial_gyro_bias_std: c.initial_gyro_bias_std,
            base_accel_time_constant: c.base_accel_time_constant,
            base_velocity_time_constant: c.base_velocity_time_constant,
        }
    }

    /// The Rust settings and the representation (with its Euler order) they ask for.
    pub(crate) fn to_rust(self) -> Result<(FilterConfig, Representation, EulerOrder)> {
        let bad = |field: &str, v: i32| {
            Error::new(
                LGEKF_INVALID_CONFIG,
                format!("invalid filter configuration: {field} has no value {v}"),
            )
        };
        let representation = match self.representation {
            0 => Representation::Lie,
            1 => Representation::Euler,
            v => return Err(bad("representation", v)),
        };
        use EulerOrder::*;
        let order = *[XYZ, XZY, YXZ, YZX, ZXY, ZYX]
            .get(usize::try_from(self.euler_order).unwrap_or(usize::MAX))
            .ok_or_else(|| bad("euler_order", self.euler_order))?;
        let marker_update = match self.marker_update {
            0 => MarkerUpdate::Ekf,
            1 => MarkerUpdate::Ukf,
            v => return Err(bad("marker_update", v)),
        };
        let flag = |field: &str, v: u32| match v {
            0 => Ok(false),
            1 => Ok(true),
            v => Err(Error::new(
                LGEKF_INVALID_CONFIG,
                format!("invalid filter configuration: {field} must be 0 or 1, got {v}"),
            )),
        };
        let adapt_noise = flag("adapt_noise", self.adapt_noise)?;
        let auto_reinit = flag("auto_reinit", self.auto_reinit)?;
        let heading_consistent = flag("heading_consistent", self.heading_consistent)?;
        let estimate_gyro_bias = flag("estimate_gyro_bias", self.estimate_gyro_bias)?;
        let config = FilterConfig {
            marker_std: self.marker_std,
            gyro_std: self.gyro_std,
            accel_std: self.accel_std,
            jerk_rotation: self.jerk_rotation,
            jerk_translation: self.jerk_translation,
            joint_jerk: Vec::new(),
            initial_position_std: self.initial_position_std,
            initial_velocity_std: self.initial_velocity_std,
            initial_acceleration_std: self.initial_acceleration_std,
            gate_chi2: self.gate_chi2,
            gravity: Vec3::from(self.gravity),
            marker_update,
            marker_iterations: self.marker_iterations as usize,
            adapt_noise,
            max_abs_coordinate: self.max_abs_coordinate,
            max_abs_rate: self.max_abs_rate,
            max_abs_accel: self.max_abs_accel,
            max_dt: self.max_dt,
            auto_reinit,
            reinit_occlusion: self.reinit_occlusion,
            reinit_nis: self.reinit_nis,
            reinit_nis_time: self.reinit_nis_time,
            ukf_kappa: self.ukf_kappa,
            heading_consistent,
            estimate_gyro_bias,
            gyro_bias_walk: self.gyro_bias_walk,
            initial_gyro_bias_std: self.initial_gyro_bias_std,
            base_accel_time_constant: self.base_accel_time_constant,
            base_velocity_time_constant: self.base_velocity_time_constant,
        };
        Ok((config, representation, order))
    }
}

/// One filter over a model. Opaque. Created by `lgekf_create`, freed by `lgekf_destroy`.
///
/// Not thread-safe: use one filter from one thread at a time (it may move between threads).
/// After a call that changes the filter returned `LGEKF_PANIC` the handle is poisoned: every
/// later call returns `LGEKF_POISONED` except `lgekf_destroy`.
///
/// No interior mutability: the getters that take `const lgekf_filter *` read it through `&`
/// and change nothing, not even scratch space (they write straight into the caller's arrays).
pub struct lgekf_filter {
    filter: Filter,
    /// Set when a panic unwound through a call holding the filter for changing.
    poisoned: bool,
}

/// A filter held for changing, which poisons the handle if a panic unwinds past it (the filter
/// may be half-way through an update). Read-only access needs no such guard: it changes nothing.
pub(crate) struct Checked<'a>(&'a mut lgekf_filter);

impl Drop for Checked<'_> {
    fn drop(&mut self) {
        if std::thread::panicking() {
            self.0.poisoned = true;
        }
    }
}

impl Deref for Checked<'_> {
    type Target = lgekf_filter;
    fn deref(&self) -> &lgekf_filter {
        self.0
    }
}

impl DerefMut for Checked<'_> {
    fn deref_mut(&mut self) -> &mut lgekf_filter {
        self.0
    }
}

fn not_poisoned(f: &lgekf_filter) -> Result<()> {
    if f.poisoned {
        Err(Error::new(
            LGEKF_POISONED,
            "the filter is poisoned by an earlier internal error; destroy it",
        ))
    } else {
        Ok(())
    }
}

/// The filter `f` (from `c_arg!(ref filter, …)`), for reading: `LGEKF_POISONED` if poisoned.
pub(crate) fn filter_ref(f: &lgekf_filter) -> Result<&lgekf_filter> {
    not_poisoned(f)?;
    Ok(f)
}

/// The filter `f` (from `c_arg!(mut filter, …)`), for changing: `LGEKF_POISONED` if poisoned,
/// else a guard that poisons it if the call panics.
pub(crate) fn filter_mut(f: &mut lgekf_filter) -> Result<Checked<'_>> {
    not_poisoned(f)?;
    Ok(Checked(f))
}

/// Fills `*out_config` with the defaults (human motion at 30–120 Hz; see each field).
#[no_mangle]
pub extern "C" fn lgekf_config_default(out_config: *mut lgekf_config) -> lgekf_status {
    ffi_guard!({
        let out = c_arg!(mut out_config, "out_config")?;
        *out = lgekf_config::from_rust(&FilterConfig::default());
        Ok(())
    })
}

/// Creates a filter over `model` at the zero pose with zero velocity and acceleration and the
/// configured initial covariance.
///
/// `config` may be NULL for the defaults. With `representation` EULER the filter runs on the
/// Euler form of the model (see `lgekf_filter_model` for its joints). On success `*out_filter`
/// receives a new filter owned by the caller, to be freed with `lgekf_destroy`. The filter keeps
/// its own reference to the model: `lgekf_model_destroy(model)` may follow at once.
///
/// Errors: `LGEKF_NULL_POINTER`, `LGEKF_INVALID_CONFIG` (the message names the field).
#[no_mangle]
pub extern "C" fn lgekf_create(
    model: *const lgekf_model,
    config: *const lgekf_config,
    out_filter: *mut *mut lgekf_filter,
) -> lgekf_status {
    ffi_guard!({
        let m = c_arg!(ref model, "model")?;
        let out = c_arg!(mut out_filter, "out_filter")?;
        let c = match c_arg!(opt_ref config) {
            Some(c) => *c,
            None => lgekf_config::from_rust(&FilterConfig::default()),
        };
        let (config, representation, order) = c.to_rust()?;
        let model =
            if m.model.representation == representation {
                m.model.clone()
            } else {
                let converted = match representation {
                    Representation::Lie => m.model.try_lie(),
                    Representation::Euler => m.model.try_euler(order),
                };
                Arc::new(converted.map_err(|e| {
                    Error::new(LGEKF_INVALID_CONFIG, format!("representation: {e}"))
                })?)
            };
        let filter = Filter::new(model, config)?;
        *out = Box::into_raw(Box::new(lgekf_filter {
            filter,
            poisoned: false,
        }));
        Ok(())
    })
}

/// Frees a filter. NULL is a no-op. Allowed on a poisoned filter.
#[no_mangle]
pub extern "C" fn lgekf_destroy(filter: *mut lgekf_filter) {
    ffi_guard!(or () => { drop(c_arg!(take filter)) })
}

/// The model the filter runs on (the Euler form for an EULER filter): a new handle owned by the
/// caller, freed with `lgekf_model_destroy`. Its joints define the state layout.
#[no_mangle]
pub extern "C" fn lgekf_filter_model(
    filter: *const lgekf_filter,
    out_model: *mut *mut lgekf_model,
) -> lgekf_status {
    ffi_guard!({
        let f = filter_ref(c_arg!(ref filter, "filter")?)?;
        let out = c_arg!(mut out_model, "out_model")?;
        let handle = lgekf_model::new(f.filter.model().clone())?;
        *out = Box::into_raw(Box::new(handle));
        Ok(())
    })
}

/// Number of position coordinates `p` of the filter's model (length of the position, velocity
/// and acceleration arrays).
#[no_mangle]
pub extern "C" fn lgekf_filter_dof(
    filter: *const lgekf_filter,
    out_dof: *mut size_t,
) -> lgekf_status {
    ffi_guard!({
        let f = filter_ref(c_arg!(ref filter, "filter")?)?;
        *c_arg!(mut out_dof, "out_dof")? = f.filter.model().dof;
        Ok(())
    })
}

/// State dimension `n = 3·p` (the covariance is `n × n`).
#[no_mangle]
pub extern "C" fn lgekf_filter_state_dim(
    filter: *const lgekf_filter,
    out_dim: *mut size_t,
) -> lgekf_status {
    ffi_guard!({
        let f = filter_ref(c_arg!(ref filter, "filter")?)?;
        *c_arg!(mut out_dim, "out_dim")? = f.filter.state_dim();
        Ok(())
    })
}

/// Propagates the state by `dt` seconds with the constant-acceleration model (paper eqs. 6–8).
/// Errors: `LGEKF_INVALID_DT` unless `dt` is finite and > 0.
#[no_mangle]
pub extern "C" fn lgekf_predict(filter: *mut lgekf_filter, dt: c_double) -> lgekf_status {
    ffi_guard!({
        let mut f = filter_mut(c_arg!(mut filter, "filter")?)?;
        f.filter.predict(dt)?;
        Ok(())
    })
}

/// Updates with one frame of markers: `xyz` holds `3 · markers` world coordinates (m), x, y, z
/// per marker in model order; a marker with a NaN coordinate is occluded and skipped. Infinity
/// is `LGEKF_NON_FINITE`. `out_used` (may be NULL) receives the number of markers used (not
/// occluded, not rejected by the gate).
#[no_mangle]
pub extern "C" fn lgekf_update_markers(
    filter: *mut lgekf_filter,
    xyz: *const c_double,
    xyz_len: size_t,
    out_used: *mut size_t,
) -> lgekf_status {
    ffi_guard!({
        let mut f = filter_mut(c_arg!(mut filter, "filter")?)?;
        let z = c_arg!(slice xyz, xyz_len, "xyz")?;
        let used = f.filter.update_markers(z)?;
        if let Some(u) = c_arg!(opt_mut out_used) {
            *u = used; // optional out-parameter, written only on success
        }
        Ok(())
    })
}

/// Updates with one sample of every IMU: `gyro` (rad/s) and `accel` (m/s², specific force:
/// acceleration minus gravity) hold `3 · imus` values each, in the sensor frames, IMU order of the
/// model. An IMU with a NaN in either triple is skipped (dropout); infinity is
/// `LGEKF_NON_FINITE`. `out_used` (may be NULL) receives the number of IMUs used.
#[no_mangle]
pub extern "C" fn lgekf_update_imu(
    filter: *mut lgekf_filter,
    gyro: *const c_double,
    gyro_len: size_t,
    accel: *const c_double,
    accel_len: size_t,
    out_used: *mut size_t,
) -> lgekf_status {
    ffi_guard!({
        let mut f = filter_mut(c_arg!(mut filter, "filter")?)?;
        let g = c_arg!(slice gyro, gyro_len, "gyro")?;
        let a = c_arg!(slice accel, accel_len, "accel")?;
        let used = f.filter.update_imu(g, a)?;
        if let Some(u) = c_arg!(opt_mut out_used) {
            *u = used; // optional out-parameter, written only on success
        }
        Ok(())
    })
}

/// Resets the state to the pose that best explains one marker frame (layout as
/// `lgekf_update_markers`), with zero velocity and acceleration; the position covariance is the
/// solve's posterior. Errors: `LGEKF_SIZE_MISMATCH`, `LGEKF_NON_FINITE`,
/// `LGEKF_NOT_ENOUGH_MARKERS` (fewer than 3 visible).
#[no_mangle]
pub extern "C" fn lgekf_initialize_from_markers(
    filter: *mut lgekf_filter,
    xyz: *const c_double,
    xyz_len: size_t,
) -> lgekf_status {
    ffi_guard!({
        let mut f = filter_mut(c_arg!(mut filter, "filter")?)?;
        let z = c_arg!(slice xyz, xyz_len, "xyz")?;
        f.filter.initialize_from_markers(z)?;
        Ok(())
    })
}

/// The state mean `X = (θ, ω, α)` as three arrays of `dof` doubles each, joints in the order of
/// the filter's model (`lgekf_filter_model`) at their offsets (`lgekf_model_joint_offset`).
///
/// `q`: the per-joint tangent log of θ, so that joint j's element is `Exp(q[offset..offset+dof])`:
/// revolute angle (rad), prismatic displacement (m), spherical rotation vector (rad, axis·angle),
/// floating SE(3) log `[rho; phi]` (rho is not the translation; read link poses with
/// `lgekf_model_forward_kinematics`). `omega`, `alpha`: body-frame (right-trivialised) joint
/// velocities and accelerations, the same order and units per second (squared).
#[no_mangle]
pub extern "C" fn lgekf_get_state(
    filter: *const lgekf_filter,
    q: *mut c_double,
    q_len: size_t,
    omega: *mut c_double,
    omega_len: size_t,
    alpha: *mut c_double,
    alpha_len: size_t,
) -> lgekf_status {
    ffi_guard!({
        let f = filter_ref(c_arg!(ref filter, "filter")?)?;
        let p = f.filter.model().dof;
        let q = c_arg!(out_slice q, q_len, p, "q")?;
        let omega = c_arg!(out_slice omega, omega_len, p, "omega")?;
        let alpha = c_arg!(out_slice alpha, alpha_len, p, "alpha")?;
        configuration_to_log(f.filter.model(), f.filter.configuration(), q);
        omega.copy_from_slice(f.filter.velocities().as_slice());
        alpha.copy_from_slice(f.filter.accelerations().as_slice());
        Ok(())
    })
}

/// Replaces the state mean (layout as `lgekf_get_state`) and, when `covariance` is not NULL,
/// the covariance (`n × n` row-major, `n = lgekf_filter_state_dim`, order `[θ; ω; α; b]`,
/// symmetric positive definite; NULL with length 0 keeps the current one). The gyroscope bias
/// mean `b` is kept (`lgekf_set_gyro_bias` sets it). Every value must be finite. Nothing
/// changes on error (`LGEKF_SIZE_MISMATCH`, `LGEKF_NON_FINITE`, `LGEKF_NOT_POSITIVE_DEFINITE`).
#[no_mangle]
pub extern "C" fn lgekf_set_state(
    filter: *mut lgekf_filter,
    q: *const c_double,
    q_len: size_t,
    omega: *const c_double,
    omega_len: size_t,
    alpha: *const c_double,
    alpha_len: size_t,
    covariance: *const c_double,
    covariance_len: size_t,
) -> lgekf_status {
    ffi_guard!({
        let mut f = filter_mut(c_arg!(mut filter, "filter")?)?;
        let q = c_arg!(slice q, q_len, "q")?;
        let omega = c_arg!(slice omega, omega_len, "omega")?;
        let alpha = c_arg!(slice alpha, alpha_len, "alpha")?;
        let cov = c_arg!(slice covariance, covariance_len, "covariance")?;
        let config = configuration_from_log(f.filter.model(), q, "q")?;
        let n = f.filter.state_dim();
        let P = if covariance.is_null() {
            None
        } else {
            ptr::expect_len(cov.len(), n * n, "covariance")?;
            Some(DMatrix::from_row_slice(n, n, cov))
        };
        f.filter.set_state(&config, omega, alpha, P.as_ref())?;
        Ok(())
    })
}

/// Copies a per-dof vector of the filter into a checked output array.
fn get_vector(
    filter: *const lgekf_filter,
    out: *mut c_double,
    len: size_t,
    what: &str,
    get: impl FnOnce(&Filter) -> &[f64],
) -> lgekf_status {
    ffi_guard!({
        let f = filter_ref(c_arg!(ref filter, "filter")?)?;
        let v = get(&f.filter);
        let out = c_arg!(out_slice out, len, v.len(), what)?;
        out.copy_from_slice(v);
        Ok(())
    })
}

/// Body-frame joint velocities ω, `dof` doubles (rad/s, m/s), layout as `lgekf_get_state`.
#[no_mangle]
pub extern "C" fn lgekf_get_velocities(
    filter: *const lgekf_filter,
    omega: *mut c_double,
    omega_len: size_t,
) -> lgekf_status {
    get_vector(filter, omega, omega_len, "omega", |f| {
        f.velocities().as_slice()
    })
}

/// Body-frame joint accelerations α, `dof` doubles (rad/s², m/s²), layout as `lgekf_get_state`.
#[no_mangle]
pub extern "C" fn lgekf_get_accelerations(
    filter: *const lgekf_filter,
    alpha: *mut c_double,
    alpha_len: size_t,
) -> lgekf_status {
    get_vector(filter, alpha, alpha_len, "alpha", |f| {
        f.accelerations().as_slice()
    })
}

/// Normalised innovation squared of each marker in the last marker update, `markers` doubles
/// (NaN for an occluded marker). Compare with χ²(3): 7.81 at 95 %.
#[no_mangle]
pub extern "C" fn lgekf_get_marker_nis(
    filter: *const lgekf_filter,
    nis: *mut c_double,
    nis_len: size_t,
) -> lgekf_status {
    get_vector(filter, nis, nis_len, "nis", Filter::marker_nis)
}

/// The covariance `P` in the tangent space at the mean: `n × n` doubles, row-major,
/// `n = lgekf_filter_state_dim` (3·dof, plus 3·imus with `estimate_gyro_bias`), order
/// `[θ; ω; α; b]` (θ, ω, α in the joint layout of `lgekf_get_state`, b as `lgekf_get_gyro_bias`).
#[no_mangle]
pub extern "C" fn lgekf_get_covariance(
    filter: *const lgekf_filter,
    covariance: *mut c_double,
    covariance_len: size_t,
) -> lgekf_status {
    ffi_guard!({
        let f = filter_ref(c_arg!(ref filter, "filter")?)?;
        let n = f.filter.state_dim();
        let out = c_arg!(out_slice covariance, covariance_len, n * n, "covariance")?;
        // P is symmetric: its column-major storage is also its row-major layout.
        f.filter.covariance_into(out).map_err(Into::into)
    })
}

/// The rotation of every joint of the Lie form (`lgekf_model_lie_joint_count`/`_name`): 9
/// doubles per joint, row-major 3×3 `joint_R_moving` (the joint's own motion, after its URDF
/// origin). An Euler filter reports the product of an expanded joint's three rotations, so both
/// representations answer in the same terms; fixed and prismatic joints report the identity.
#[no_mangle]
pub extern "C" fn lgekf_get_joint_rotations(
    filter: *const lgekf_filter,
    rotations: *mut c_double,
    rotations_len: size_t,
) -> lgekf_status {
    ffi_guard!({
        let f = filter_ref(c_arg!(ref filter, "filter")?)?;
        let nl = f.filter.model().lie_joint_names.len();
        let out = c_arg!(out_slice rotations, rotations_len, 9 * nl, "rotations")?;
        for o in out.chunks_exact_mut(9) {
            o.copy_from_slice(&[1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]);
        }
        f.filter.for_each_lie_rotation(|i, r| {
            for (k, o) in out[9 * i..9 * i + 9].iter_mut().enumerate() {
                *o = r[(k / 3, k % 3)];
            }
        });
        Ok(())
    })
}

/// The joint rotations of `lgekf_get_joint_rotations` as unit quaternions, 4 doubles per joint
/// in the order (w, x, y, z).
#[no_mangle]
pub extern "C" fn lgekf_get_joint_quaternions(
    filter: *const lgekf_filter,
    quaternions: *mut c_double,
    quaternions_len: size_t,
) -> lgekf_status {
    ffi_guard!({
        let f = filter_ref(c_arg!(ref filter, "filter")?)?;
        let nl = f.filter.model().lie_joint_names.len();
        let out = c_arg!(out_slice quaternions, quaternions_len, 4 * nl, "quaternions")?;
        for o in out.chunks_exact_mut(4) {
            o.copy_from_slice(&[1.0, 0.0, 0.0, 0.0]);
        }
        f.filter.for_each_lie_rotation(|i, r| {
            out[4 * i..4 * i + 4]
                .copy_from_slice(&SO3::from_matrix_unchecked(*r).to_quaternion_wxyz());
        });
        Ok(())
    })
}

/// World positions of every marker at the current mean, `3 · markers` doubles (m). The filter is
/// not `const` here: the forward kinematics runs in the filter's own buffers (no allocation); the
/// state does not change.
#[no_mangle]
pub extern "C" fn lgekf_get_predicted_markers(
    filter: *mut lgekf_filter,
    xyz: *mut c_double,
    xyz_len: size_t,
) -> lgekf_status {
    ffi_guard!({
        let mut f = filter_mut(c_arg!(mut filter, "filter")?)?;
        let m = f.filter.model().markers.len();
        let out = c_arg!(out_slice xyz, xyz_len, 3 * m, "xyz")?;
        f.filter.predicted_markers(out)?;
        Ok(())
    })
}

/// What the last marker update did with each marker: `markers` values of
/// `lgekf_marker_status` (USED = accepted, OCCLUDED, REJECTED by the gate).
#[no_mangle]
pub extern "C" fn lgekf_get_marker_status(
    filter: *const lgekf_filter,
    status: *mut i32,
    status_len: size_t,
) -> lgekf_status {
    use lgekf_marker_status::*;
    ffi_guard!({
        let f = filter_ref(c_arg!(ref filter, "filter")?)?;
        let s = f.filter.marker_status();
        let out = c_arg!(out_slice status, status_len, s.len(), "status")?;
        for (o, s) in out.iter_mut().zip(s) {
            *o = match s {
                MarkerStatus::Used => LGEKF_MARKER_USED,
                MarkerStatus::Occluded => LGEKF_MARKER_OCCLUDED,
                MarkerStatus::Rejected => LGEKF_MARKER_REJECTED,
            } as i32;
        }
        Ok(())
    })
}

/// 1 if the last marker update used markers the χ² gate alone would have rejected (its
/// post-fit test found the filter lagging, not the markers wrong), else 0.
#[no_mangle]
pub extern "C" fn lgekf_get_gate_suspended(
    filter: *const lgekf_filter,
    out_suspended: *mut u8,
) -> lgekf_status {
    ffi_guard!({
        let f = filter_ref(c_arg!(ref filter, "filter")?)?;
        *c_arg!(mut out_suspended, "out_suspended")? = u8::from(f.filter.gate_suspended());
        Ok(())
    })
}

/// Number of automatic re-initialisations of the filter so far (`lgekf_config.auto_reinit`).
#[no_mangle]
pub extern "C" fn lgekf_get_reinit_count(
    filter: *const lgekf_filter,
    out_count: *mut u64,
) -> lgekf_status {
    ffi_guard!({
        let f = filter_ref(c_arg!(ref filter, "filter")?)?;
        *c_arg!(mut out_count, "out_count")? = f.filter.reinit_count();
        Ok(())
    })
}

/// 1 if the last marker update re-initialised the filter from its frame (the filter was lost:
/// a long total occlusion or a NIS far above its expectation), else 0.
#[no_mangle]
pub extern "C" fn lgekf_get_reinitialized(
    filter: *const lgekf_filter,
    out_reinitialized: *mut u8,
) -> lgekf_status {
    ffi_guard!({
        let f = filter_ref(c_arg!(ref filter, "filter")?)?;
        *c_arg!(mut out_reinitialized, "out_reinitialized")? = u8::from(f.filter.reinitialized());
        Ok(())
    })
}

/// Normalised innovation squared of the last IMU update (all used channels together).
#[no_mangle]
pub extern "C" fn lgekf_get_imu_nis(
    filter: *const lgekf_filter,
    out_nis: *mut c_double,
) -> lgekf_status {
    ffi_guard!({
        let f = filter_ref(c_arg!(ref filter, "filter")?)?;
        *c_arg!(mut out_nis, "out_nis")? = f.filter.imu_nis();
        Ok(())
    })
}

/// Sets each marker's weight, `weights_len` = markers doubles in model marker order (default 1):
/// marker `i`'s noise becomes `marker_std/√wᵢ`, as OpenSim's IK weighs its squared error by `wᵢ`;
/// a weight of 0 ignores the marker (it reads as occluded). Weights must be finite and in
/// `[0, 1e6]`; nothing changes on error (`LGEKF_SIZE_MISMATCH`, `LGEKF_NON_FINITE`,
/// `LGEKF_INVALID_ARGUMENT`).
#[no_mangle]
pub extern "C" fn lgekf_set_marker_weights(
    filter: *mut lgekf_filter,
    weights: *const c_double,
    weights_len: size_t,
) -> lgekf_status {
    ffi_guard!({
        let mut f = filter_mut(c_arg!(mut filter, "filter")?)?;
        let w = c_arg!(slice weights, weights_len, "weights")?;
        f.filter.set_marker_weights(w)?;
        Ok(())
    })
}

/// The marker weights in use, `weights_len` = markers doubles (see `lgekf_set_marker_weights`).
#[no_mangle]
pub extern "C" fn lgekf_get_marker_weights(
    filter: *const lgekf_filter,
    weights: *mut c_double,
    weights_len: size_t,
) -> lgekf_status {
    get_vector(
        filter,
        weights,
        weights_len,
        "weights",
        Filter::marker_weights,
    )
}

/// The gyroscope bias estimates, 3 doubles per IMU (rad/s, sensor frame, model IMU order):
/// `bias_len` must be 3·imus, or 0 when the filter has no bias state (`estimate_gyro_bias` 0 or
/// no IMUs).
#[no_mangle]
pub extern "C" fn lgekf_get_gyro_bias(
    filter: *const lgekf_filter,
    bias: *mut c_double,
    bias_len: size_t,
) -> lgekf_status {
    get_vector(filter, bias, bias_len, "bias", Filter::gyro_bias)
}

/// Replaces the gyroscope bias mean (layout as `lgekf_get_gyro_bias`) and, when `std` > 0, its
/// covariance (`std²·I`, uncorrelated with the rest of the state); `std` = 0 keeps the covariance.
/// Nothing changes on error (`LGEKF_SIZE_MISMATCH`, `LGEKF_NON_FINITE`, `LGEKF_INVALID_ARGUMENT`
/// beyond `max_abs_rate`, `LGEKF_INVALID_CONFIG` for a negative or non-finite `std`).
#[no_mangle]
pub extern "C" fn lgekf_set_gyro_bias(
    filter: *mut lgekf_filter,
    bias: *const c_double,
    bias_len: size_t,
    std: c_double,
) -> lgekf_status {
    ffi_guard!({
        let mut f = filter_mut(c_arg!(mut filter, "filter")?)?;
        let b = c_arg!(slice bias, bias_len, "bias")?;
        let std = (std != 0.0).then_some(std);
        f.filter.set_gyro_bias(b, std)?;
        Ok(())
    })
}

/// Sets each IMU's gyroscope bias to its mean over a window recorded while the subject stands
/// still: `gyro` holds `frames × 3·imus` doubles, frame-major (NaN = dropout). The bias variance
/// becomes that of the mean (at least (1e-3 rad/s)²). A window whose per-axis spread exceeds
/// 0.05 rad/s is `LGEKF_INVALID_ARGUMENT` (the subject moved) and changes nothing; a filter without
/// bias state is `LGEKF_INVALID_CONFIG`. `*out_imus` (may be NULL) receives the number of IMUs set.
#[no_mangle]
pub extern "C" fn lgekf_initialize_gyro_bias_from_still(
    filter: *mut lgekf_filter,
    gyro: *const c_double,
    gyro_len: size_t,
    out_imus: *mut size_t,
) -> lgekf_status {
    ffi_guard!({
        let mut f = filter_mut(c_arg!(mut filter, "filter")?)?;
        let g = c_arg!(slice gyro, gyro_len, "gyro")?;
        let set = f.filter.initialize_gyro_bias_from_still(g)?;
        if !out_imus.is_null() {
            *c_arg!(mut out_imus, "out_imus")? = set;
        }
        Ok(())
    })
}

/// Finds the first still period in whole IMU recordings and initialises the gyroscope biases from
/// it (`lgekf_initialize_gyro_bias_from_still` on those frames): `gyro` and `accel` hold
/// `frames × 3·imus` doubles each, frame-major (NaN = dropout), `dt` the sample interval (s). A
/// still period is at least 0.5 s in which every IMU's mean gyro magnitude is ≤ 0.1 rad/s, its
/// per-axis spread ≤ 0.05 rad/s and its accelerometer norm within 0.5 m/s² of |g| with a spread
/// ≤ 0.25 m/s² (docs/imu.md). `*out_start` / `*out_end` (may be NULL) receive its frames
/// `start..end`, both 0 when there is none or the filter has no bias state (then nothing changes).
/// Lengths that are not equal multiples of `3·imus` are `LGEKF_SIZE_MISMATCH`, a `dt` that is not
/// finite and positive `LGEKF_INVALID_DT`.
#[no_mangle]
pub extern "C" fn lgekf_initialize_gyro_bias_from_first_still(
    filter: *mut lgekf_filter,
    gyro: *const c_double,
    accel: *const c_double,
    len: size_t,
    dt: c_double,
    out_start: *mut size_t,
    out_end: *mut size_t,
) -> lgekf_status {
    ffi_guard!({
        let mut f = filter_mut(c_arg!(mut filter, "filter")?)?;
        let g = c_arg!(slice gyro, len, "gyro")?;
        let a = c_arg!(slice accel, len, "accel")?;
        let range = f
            .filter
            .initialize_gyro_bias_from_first_still(g, a, dt)?
            .unwrap_or(0..0);
        if !out_start.is_null() {
            *c_arg!(mut out_start, "out_start")? = range.start;
        }
        if !out_end.is_null() {
            *c_arg!(mut out_end, "out_end")? = range.end;
        }
        Ok(())
    })
}
