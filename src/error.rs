//! Status codes, the thread-local last-error message, and the guard every extern body runs in.

use std::any::Any;
use std::cell::RefCell;
use std::ffi::{CStr, CString};
use std::panic::{catch_unwind, AssertUnwindSafe};

use libc::c_char;

use lgekf_core::filter::FilterError;
use lgekf_core::model::ModelError;

/// The result of every fallible call. `LGEKF_OK` (0) is success; any other value is an error,
/// described in words by `lgekf_last_error_message()` and named by `lgekf_status_string()`.
/// On error no out-parameter was written and no handle changed.
#[repr(i32)]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum lgekf_status {
    /// Success.
    LGEKF_OK = 0,
    /// A required pointer argument was NULL (or an array pointer was NULL with a length > 0).
    LGEKF_NULL_POINTER = 1,
    /// An array has the wrong length for this model; the message gives the expected length.
    LGEKF_SIZE_MISMATCH = 2,
    /// A number that must be finite is NaN or infinite (NaN is allowed only where it means
    /// "missing": an occluded marker or a dropped IMU sample).
    LGEKF_NON_FINITE = 3,
    /// The time step is not finite and > 0.
    LGEKF_INVALID_DT = 4,
    /// A configuration field is out of range (the message names it).
    LGEKF_INVALID_CONFIG = 5,
    /// No joint, link, marker or IMU has this name.
    LGEKF_UNKNOWN_NAME = 6,
    /// An index is not below the corresponding count.
    LGEKF_INDEX_OUT_OF_RANGE = 7,
    /// The URDF text (or OpenSim model) is malformed or describes an invalid tree (the message
    /// says where).
    LGEKF_INVALID_URDF = 8,
    /// The sensor-layout JSON is malformed or does not fit the model (unknown link, duplicate
    /// name, …).
    LGEKF_INVALID_LAYOUT = 9,
    /// A file could not be read.
    LGEKF_IO_ERROR = 10,
    /// An argument is invalid in another way: a string that is not UTF-8, unknown flag bits, a
    /// value beyond the filter's plausibility bounds (e.g. a marker coordinate above 1e4 m), a
    /// model too large for a filter.
    LGEKF_INVALID_ARGUMENT = 11,
    /// A covariance is not symmetric positive definite (given, or after a numerical breakdown).
    LGEKF_NOT_POSITIVE_DEFINITE = 12,
    /// Too few visible markers to initialise from a frame (at least 3 are needed).
    LGEKF_NOT_ENOUGH_MARKERS = 13,
    /// The filter handle was poisoned by an earlier internal error; only `lgekf_destroy` is
    /// allowed on it.
    LGEKF_POISONED = 14,
    /// An internal error (a Rust panic) was caught at the boundary; please report it. A filter
    /// the call was changing (passed as `lgekf_filter *`) is poisoned; a `const` getter changes
    /// nothing and poisons nothing.
    LGEKF_PANIC = 15,
    /// The call produced a non-finite state or a covariance that is not positive definite
    /// (numerical breakdown); the filter is unchanged and no output was written.
    LGEKF_NUMERICAL_FAILURE = 16,
}

use lgekf_status::*;

/// An error on its way to C: the status and its message.
#[derive(Debug)]
pub(crate) struct Error {
    pub status: lgekf_status,
    pub message: String,
}

impl Error {
    pub fn new(status: lgekf_status, message: impl Into<String>) -> Error {
        Error {
            status,
            message: message.into(),
        }
    }

    /// A model error from loading URDF text or a URDF file.
    pub fn urdf(e: ModelError) -> Error {
        match e {
            ModelError::Io { .. } => Error::new(LGEKF_IO_ERROR, e.to_string()),
            _ => Error::new(LGEKF_INVALID_URDF, format!("URDF: {e}")),
        }
    }

    /// A model error from reading or applying a sensor layout.
    pub fn layout(e: ModelError) -> Error {
        match e {
            ModelError::Io { .. } => Error::new(LGEKF_IO_ERROR, e.to_string()),
            _ => Error::new(LGEKF_INVALID_LAYOUT, format!("sensor layout: {e}")),
        }
    }
}

impl From<FilterError> for Error {
    fn from(e: FilterError) -> Error {
        let status = match e {
            FilterError::SizeMismatch { .. } => LGEKF_SIZE_MISMATCH,
            FilterError::NonFinite { .. } => LGEKF_NON_FINITE,
            FilterError::InvalidDt(_) => LGEKF_INVALID_DT,
            FilterError::InvalidConfig(_) => LGEKF_INVALID_CONFIG,
            FilterError::NotPositiveDefinite => LGEKF_NOT_POSITIVE_DEFINITE,
            FilterError::NotEnoughMarkers { .. } => LGEKF_NOT_ENOUGH_MARKERS,
            FilterError::NumericalFailure => LGEKF_NUMERICAL_FAILURE,
            FilterError::OutOfRange { .. } | FilterError::ModelTooLarge { .. } => {
                LGEKF_INVALID_ARGUMENT
            }
        };
        Error::new(status, e.to_string())
    }
}

/// Result of an extern body.
pub(crate) type Result<T> = std::result::Result<T, Error>;

thread_local! {
    static LAST_ERROR: RefCell<CString> = RefCell::new(CString::default());
}

fn set_last_error(message: &str) {
    let c = CString::new(message.replace('\0', " ")).unwrap_or_default();
    LAST_ERROR.with(|slot| *slot.borrow_mut() = c);
}

/// Empties the message after a successful call (without allocating: the per-frame path stays
/// allocation-free).
fn clear_last_error() {
    LAST_ERROR.with(|slot| {
        if !slot.borrow().is_empty() {
            *slot.borrow_mut() = CString::default();
        }
    });
}

/// Text of a caught panic payload.
fn panic_text(payload: &(dyn Any + Send)) -> &str {
    if let Some(s) = payload.downcast_ref::<&str>() {
        s
    } else if let Some(s) = payload.downcast_ref::<String>() {
        s
    } else {
        "unknown panic payload"
    }
}

/// Runs a status-returning extern body: catches any panic, records the message of an error (or
/// clears it on success) and returns the status. Used through `ffi_guard!`.
pub(crate) fn guard(body: impl FnOnce() -> Result<()>) -> lgekf_status {
    match catch_unwind(AssertUnwindSafe(body)) {
        Ok(Ok(())) => {
            clear_last_error();
            LGEKF_OK
        }
        Ok(Err(e)) => {
            set_last_error(&e.message);
            e.status
        }
        Err(payload) => {
            set_last_error(&format!(
                "internal error (caught panic: {}); a filter the call was changing is poisoned",
                panic_text(payload.as_ref())
            ));
            LGEKF_PANIC
        }
    }
}

/// The one guard around every extern body.
///
/// `ffi_guard!({ ...; Ok(()) })` runs a body returning `Result<()>` and yields an `lgekf_status`
/// (a panic becomes `LGEKF_PANIC`); `ffi_guard!(or DEFAULT => { ... })` runs an infallible body
/// (destroy, version, message getters) and yields `DEFAULT` if it panics.
macro_rules! ffi_guard {
    (or $default:expr => $body:block) => {
        match ::std::panic::catch_unwind(::std::panic::AssertUnwindSafe(|| $body)) {
            Ok(v) => v,
            Err(_) => $default,
        }
    };
    ($body:block) => {
        $crate::error::guard(|| -> $crate::error::Result<()> { $body })
    };
}

/// The message of the last failed call on this thread, in English, UTF-8, NUL-terminated; the
/// empty string after a successful call. Never NULL. The text is owned by the library and stays
/// valid until the next `lgekf_*` call on the same thread: copy it if you need it longer.
#[no_mangle]
pub extern "C" fn lgekf_last_error_message() -> *const c_char {
    ffi_guard!(or c"".as_ptr() => {
        LAST_ERROR.with(|slot| slot.borrow().as_ptr())
    })
}

/// The name of a status, e.g. `"LGEKF_SIZE_MISMATCH"` (static storage, never NULL;
/// `"LGEKF_UNKNOWN_STATUS"` for a value that is not an `lgekf_status`).
#[no_mangle]
pub extern "C" fn lgekf_status_string(status: i32) -> *const c_char {
    ffi_guard!(or c"".as_ptr() => { status_name(status).as_ptr() })
}

fn status_name(status: i32) -> &'static CStr {
    const NAMES: [&CStr; 17] = [
        c"LGEKF_OK",
        c"LGEKF_NULL_POINTER",
        c"LGEKF_SIZE_MISMATCH",
        c"LGEKF_NON_FINITE",
        c"LGEKF_INVALID_DT",
        c"LGEKF_INVALID_CONFIG",
        c"LGEKF_UNKNOWN_NAME",
        c"LGEKF_INDEX_OUT_OF_RANGE",
        c"LGEKF_INVALID_URDF",
        c"LGEKF_INVALID_LAYOUT",
        c"LGEKF_IO_ERROR",
        c"LGEKF_INVALID_ARGUMENT",
        c"LGEKF_NOT_POSITIVE_DEFINITE",
        c"LGEKF_NOT_ENOUGH_MARKERS",
        c"LGEKF_POISONED",
        c"LGEKF_PANIC",
        c"LGEKF_NUMERICAL_FAILURE",
    ];
    usize::try_from(status)
        .ok()
        .and_then(|i| NAMES.get(i).copied())
        .unwrap_or(c"LGEKF_UNKNOWN_STATUS")
}

#[cfg(test)]
mod status_tests {
    use super::*;

    #[test]
    fn every_status_has_its_own_name() {
        for s in 0..=LGEKF_NUMERICAL_FAILURE as i32 {
            let name = status_name(s).to_str().unwrap();
            assert!(name.starts_with("LGEKF_") && name != "LGEKF_UNKNOWN_STATUS");
        }
        assert_eq!(status_name(LGEKF_POISONED as i32), c"LGEKF_POISONED");
        assert_eq!(status_name(-1), c"LGEKF_UNKNOWN_STATUS");
        assert_eq!(status_name(17), c"LGEKF_UNKNOWN_STATUS");
    }
}
