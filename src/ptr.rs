//! Checked access to what C hands us: NULL becomes `LGEKF_NULL_POINTER`, a wrong length
//! `LGEKF_SIZE_MISMATCH`, bad UTF-8 `LGEKF_INVALID_ARGUMENT`. Nothing here panics.

use std::ffi::{c_char, CStr};

use super::error::{lgekf_status::*, Error, Result};

/// Shared reference behind a handle pointer.
///
/// Safety: `p` is NULL or points to a live `T` created by this library.
pub(crate) unsafe fn as_ref<'a, T>(p: *const T, what: &str) -> Result<&'a T> {
    // SAFETY: the caller guarantees a non-NULL `p` points to a live `T`.
    unsafe { p.as_ref() }.ok_or_else(|| null(what))
}

/// Exclusive reference behind a handle pointer.
///
/// Safety: `p` is NULL or points to a live `T` created by this library, used by one thread.
pub(crate) unsafe fn as_mut<'a, T>(p: *mut T, what: &str) -> Result<&'a mut T> {
    // SAFETY: as for `as_ref`, plus the one-thread-at-a-time rule documented in the header.
    unsafe { p.as_mut() }.ok_or_else(|| null(what))
}

/// The NULL-pointer error naming the argument.
pub(crate) fn null(what: &str) -> Error {
    Error::new(LGEKF_NULL_POINTER, format!("{what} is NULL"))
}

/// An input array of `len` doubles; NULL is accepted only with `len == 0` (the empty array).
///
/// Safety: a non-NULL `p` points to `len` readable doubles.
pub(crate) unsafe fn slice<'a>(p: *const f64, len: usize, what: &str) -> Result<&'a [f64]> {
    if p.is_null() {
        return if len == 0 { Ok(&[]) } else { Err(null(what)) };
    }
    // SAFETY: non-NULL and the caller guarantees `len` readable doubles.
    Ok(unsafe { std::slice::from_raw_parts(p, len) })
}

/// An output array of `len` elements, checked to hold exactly `expected` of them. NULL is
/// accepted only when `len == expected == 0`.
///
/// Safety: a non-NULL `p` points to `len` writable elements.
pub(crate) unsafe fn out_slice<'a, T>(
    p: *mut T,
    len: usize,
    expected: usize,
    what: &str,
) -> Result<&'a mut [T]> {
    if p.is_null() && len != 0 {
        return Err(null(what));
    }
    expect_len(len, expected, what)?;
    if p.is_null() {
        return Ok(&mut []);
    }
    // SAFETY: non-NULL and the caller guarantees `len` writable elements.
    Ok(unsafe { std::slice::from_raw_parts_mut(p, len) })
}

/// `LGEKF_SIZE_MISMATCH` unless `len == expected`.
pub(crate) fn expect_len(len: usize, expected: usize, what: &str) -> Result<()> {
    if len == expected {
        Ok(())
    } else {
        Err(Error::new(
            LGEKF_SIZE_MISMATCH,
            format!("{what}: expected {expected} values, got {len}"),
        ))
    }
}

/// A NUL-terminated UTF-8 string argument.
///
/// Safety: a non-NULL `p` points to a NUL-terminated string.
pub(crate) unsafe fn string<'a>(p: *const c_char, what: &str) -> Result<&'a str> {
    if p.is_null() {
        return Err(null(what));
    }
    // SAFETY: non-NULL and NUL-terminated by the caller's contract.
    unsafe { CStr::from_ptr(p) }.to_str().map_err(|e| {
        Error::new(
            LGEKF_INVALID_ARGUMENT,
            format!("{what} is not valid UTF-8: {e}"),
        )
    })
}

/// An optional string argument (NULL = absent).
///
/// Safety: as for [`string`].
pub(crate) unsafe fn opt_string<'a>(p: *const c_char, what: &str) -> Result<Option<&'a str>> {
    if p.is_null() {
        Ok(None)
    } else {
        // SAFETY: forwarded contract.
        unsafe { string(p, what) }.map(Some)
    }
}

/// Checked out-parameter: returns the place to write once the call has succeeded.
///
/// Safety: a non-NULL `p` points to a writable `T`.
pub(crate) unsafe fn out<'a, T>(p: *mut T, what: &str) -> Result<&'a mut T> {
    // SAFETY: forwarded contract.
    unsafe { as_mut(p, what) }
}

/// `LGEKF_NON_FINITE` unless every value is finite.
pub(crate) fn finite(values: &[f64], what: &str) -> Result<()> {
    if values.iter().all(|v| v.is_finite()) {
        Ok(())
    } else {
        Err(Error::new(
            LGEKF_NON_FINITE,
            format!("{what}: contains a non-finite number"),
        ))
    }
}
