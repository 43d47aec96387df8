//! `lgekf_calibrate` (subject calibration, `lgekf_core::calibrate`) and the text forms of a model
//! that save it: `lgekf_model_to_urdf`, `lgekf_model_layout_json`.

use std::sync::Arc;

use libc::{c_char, c_double, size_t};

use super::error::{lgekf_status, lgekf_status::*, Error, Result};
use super::model::lgekf_model;
use lgekf_core::calibrate::{calibrate, CalibrationError, CalibrationOptions};

/// What `lgekf_calibrate` found.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct lgekf_calibration_report {
    /// Frames the solve used (spread evenly over the frames where most markers are seen).
    pub frames_used: size_t,
    /// Levenberg–Marquardt iterations run.
    pub iterations: size_t,
    /// Mean marker residual (m) over the used frames with the template, each pose fitted.
    pub mean_before: c_double,
    /// Mean marker residual (m) after calibration.
    pub mean_after: c_double,
    /// Markers whose RMS residual after calibration exceeds 20 mm (they fit no segment).
    pub poorly_fitting: size_t,
}

fn status_of(e: CalibrationError) -> Error {
    let status = match e {
        CalibrationError::SizeMismatch { .. } => LGEKF_SIZE_MISMATCH,
        CalibrationError::NonFinite { .. } => LGEKF_NON_FINITE,
        CalibrationError::NotEnoughFrames { .. } => LGEKF_NOT_ENOUGH_MARKERS,
        CalibrationError::InvalidOptions(_) => LGEKF_INVALID_ARGUMENT,
        CalibrationError::Start(_) => LGEKF_NUMERICAL_FAILURE,
    };
    Error::new(status, e.to_string())
}

/// Calibrates `model` (the template) to the subject seen in `frames`: `n_frames` frames of
/// `3 × markers` world positions each (m, model marker order, NaN = occluded), `frames_len =
/// n_frames × 3 × markers` values in all. Fits every joint centre (segment lengths, hip centres)
/// and marker position jointly with the poses of up to `max_frames` frames (0: 40); see
/// `docs/calibration.md`. On success `*out_model` receives the calibrated model (same joints and
/// names; free it with `lgekf_model_destroy`) and `*out_report`, if not NULL, the figures.
///
/// Errors: `LGEKF_NULL_POINTER`, `LGEKF_SIZE_MISMATCH` (`frames_len`), `LGEKF_NON_FINITE` (±inf),
/// `LGEKF_NOT_ENOUGH_MARKERS` (no frame shows enough markers), `LGEKF_NUMERICAL_FAILURE` (a
/// start pose could not be fitted). Nothing is written on an error.
#[no_mangle]
pub extern "C" fn lgekf_calibrate(
    model: *const lgekf_model,
    frames: *const c_double,
    frames_len: size_t,
    n_frames: size_t,
    max_frames: u32,
    out_model: *mut *mut lgekf_model,
    out_report: *mut lgekf_calibration_report,
) -> lgekf_status {
    ffi_guard!({
        let m = c_arg!(ref model, "model")?;
        let out = c_arg!(mut out_model, "out_model")?;
        let per_frame = 3 * m.model.markers.len();
        let expected = n_frames.checked_mul(per_frame).ok_or_else(|| {
            Error::new(
                LGEKF_SIZE_MISMATCH,
                format!("{n_frames} frames overflow the size"),
            )
        })?;
        let values = c_arg!(slice frames, frames_len, "frames")?;
        super::ptr::expect_len(values.len(), expected, "frames")?;
        if per_frame == 0 {
            return Err(Error::new(
                LGEKF_NOT_ENOUGH_MARKERS,
                "the model has no markers",
            ));
        }
        let frames: Vec<Vec<f64>> = values
            .chunks_exact(per_frame)
            .map(<[f64]>::to_vec)
            .collect();
        let options = CalibrationOptions {
            max_frames: if max_frames == 0 {
                CalibrationOptions::default().max_frames
            } else {
                max_frames as usize
            },
            ..CalibrationOptions::default()
        };
        let c = calibrate(&m.model, &frames, &options).map_err(status_of)?;
        let report = lgekf_calibration_report {
            frames_used: c.frames.len(),
            iterations: c.iterations,
            mean_before: c.mean_before,
            mean_after: c.mean_after,
            poorly_fitting: c.poorly_fitting.len(),
        };
        let handle = Box::new(lgekf_model::new(Arc::new(c.model))?);
        *out = Box::into_raw(handle);
        if let Some(r) = c_arg!(opt_mut out_report) {
            *r = report;
        }
        Ok(())
    })
}

/// Copies `text` and a NUL into `buf` (`capacity` bytes) and its length with the NUL into
/// `*out_needed`; `buf` may be NULL with `capacity` 0 to ask for the size.
fn write_text(
    text: &str,
    buf: *mut c_char,
    capacity: size_t,
    out_needed: *mut size_t,
) -> Result<()> {
    let needed = c_arg!(mut out_needed, "out_needed")?;
    let n = text.len() + 1;
    *needed = n;
    if capacity == 0 && buf.is_null() {
        return Ok(());
    }
    if capacity < n {
        return Err(Error::new(
            LGEKF_SIZE_MISMATCH,
            format!("buf: {capacity} bytes, the text needs {n} (with its NUL)"),
        ));
    }
    let out = c_arg!(out_slice buf, capacity, capacity, "buf")?;
    for (o, b) in out.iter_mut().zip(text.bytes()) {
        *o = b as c_char;
    }
    out[n - 1] = 0;
    Ok(())
}

/// The model's skeleton as URDF text (what `lgekf_model_from_urdf_string` reads back: same
/// joints, origins and link frames; sensors are in `lgekf_model_layout_json`). Writes the text
/// and a NUL into `buf` if `capacity` is large enough and sets `*out_needed` to the size needed
/// (bytes with the NUL); call with `buf = NULL, capacity = 0` to ask for the size.
///
/// Errors: `LGEKF_NULL_POINTER`, `LGEKF_SIZE_MISMATCH` (`capacity` too small: `*out_needed` is
/// set, `buf` untouched).
#[no_mangle]
pub extern "C" fn lgekf_model_to_urdf(
    model: *const lgekf_model,
    buf: *mut c_char,
    capacity: size_t,
    out_needed: *mut size_t,
) -> lgekf_status {
    ffi_guard!({
        let m = c_arg!(ref model, "model")?;
        write_text(&m.model.to_urdf().0, buf, capacity, out_needed)
    })
}

/// The model's markers and IMUs as a JSON sensor layout (the `layout_json` of
/// `lgekf_model_from_urdf_string`). Same buffer protocol and errors as `lgekf_model_to_urdf`.
#[no_mangle]
pub extern "C" fn lgekf_model_layout_json(
    model: *const lgekf_model,
    buf: *mut c_char,
    capacity: size_t,
    out_needed: *mut size_t,
) -> lgekf_status {
    ffi_guard!({
        let m = c_arg!(ref model, "model")?;
        write_text(
            &m.model.to_urdf().1.to_json_string(),
            buf,
            capacity,
            out_needed,
        )
    })
}
