//! Checked access to what C hands us: NULL becomes `LGEKF_NULL_POINTER`, a wrong length
//! `LGEKF_SIZE_MISMATCH`, bad UTF-8 `LGEKF_INVALID_ARGUMENT`. Nothing here panics.
//!
//! Every pointer an extern function receives is read through [`c_arg!`], the one place that
//! states why the access is sound; the `unsafe fn`s below are its primitives and are called
//! nowhere else.

use std::ffi::CStr;

use libc::{c_char, size_t};

use super::error::{lgekf_status::*, Error, Result};

/// Checked access to one pointer argument of an `extern "C"` function of this crate:
///
/// | form | yields |
/// |---|---|
/// | `c_arg!(ref p, "what")` | `Result<&T>` (handle, read) |
/// | `c_arg!(mut p, "what")` | `Result<&mut T>` (handle, changed, or an out-parameter) |
/// | `c_arg!(opt_ref p)`, `c_arg!(opt_mut p)` | `Option<&T>`, `Option<&mut T>` (NULL = absent) |
/// | `c_arg!(slice p, len, "what")` | `Result<&[T]>` (input array; NULL only with `len` 0) |
/// | `c_arg!(out_slice p, len, expected, "what")` | `Result<&mut [T]>` (output array, `len == expected`) |
/// | `c_arg!(str p, "what")`, `c_arg!(opt_str p, "what")` | `Result<&str>`, `Result<Option<&str>>` |
/// | `c_arg!(take p)` | `Option<Box<T>>` (destroy: the caller gives the handle back) |
///
/// The arguments are evaluated outside the `unsafe` block, so no other code runs unchecked.
///
/// SAFETY (the contract of every use, written once here): `p` is a pointer argument of an
/// `extern "C"` function of this crate, passed on unchanged, and the caller of the C API upholds
/// what `include/lgekf.h` says of it (the C type system cannot, and nothing in Rust can check it):
/// - it is NULL, or it points to memory valid for the whole call: a live handle created by this
///   library and not yet destroyed (`lgekf_model*`, `lgekf_filter*`), a NUL-terminated string,
///   one `T` for an out-parameter, or `len` elements of `T` for an array with its length;
/// - what is written (`mut`, `opt_mut`, `out_slice`) is not read or written by anyone else during
///   the call (a filter is used by one thread at a time; a model is never written after creation,
///   so shared `ref` access from many threads is sound);
/// - `take` receives a handle this library returned through `Box::into_raw`, given up by the
///   caller (no use after the destroy call).
///
/// NULL and wrong lengths are checked before any access, so they are errors, not undefined
/// behaviour; the lifetimes the primitives return end with the extern body (the references never
/// leave it, except names and messages whose storage the header says the library owns).
macro_rules! c_arg {
    (ref $p:expr, $what:expr) => {{
        let (p, what) = ($p, $what);
        unsafe { $crate::ptr::as_ref(p, what) }
    }};
    (mut $p:expr, $what:expr) => {{
        let (p, what) = ($p, $what);
        unsafe { $crate::ptr::as_mut(p, what) }
    }};
    (opt_ref $p:expr) => {{
        let p = $p;
        unsafe { p.as_ref() }
    }};
    (opt_mut $p:expr) => {{
        let p = $p;
        unsafe { p.as_mut() }
    }};
    (slice $p:expr, $len:expr, $what:expr) => {{
        let (p, len, what) = ($p, $len, $what);
        unsafe { $crate::ptr::slice(p, len, what) }
    }};
    (out_slice $p:expr, $len:expr, $expected:expr, $what:expr) => {{
        let (p, len, expected, what) = ($p, $len, $expected, $what);
        unsafe { $crate::ptr::out_slice(p, len, expected, what) }
    }};
    (str $p:expr, $what:expr) => {{
        let (p, what) = ($p, $what);
        unsafe { $crate::ptr::string(p, what) }
    }};
    (opt_str $p:expr, $what:expr) => {{
        let (p, what) = ($p, $what);
        unsafe { $crate::ptr::opt_string(p, what) }
    }};
    (take $p:expr) => {{
        let p = $p;
        (!p.is_null()).then(|| unsafe { Box::from_raw(p) })
    }};
}

/// Shared reference behind a pointer (primitive of `c_arg!(ref …)`).
///
/// Safety: `p` is NULL or points to a live `T` (the contract of [`c_arg!`]).
pub(crate) unsafe fn as_ref<'a, T>(p: *const T, what: &str) -> Result<&'a T> {
    // SAFETY: forwarded contract: a non-NULL `p` points to a live `T`.
    unsafe { p.as_ref() }.ok_or_else(|| null(what))
}

/// Exclusive reference behind a pointer (primitive of `c_arg!(mut …)`).
///
/// Safety: `p` is NULL or points to a live `T` nobody else uses during the call.
pub(crate) unsafe fn as_mut<'a, T>(p: *mut T, what: &str) -> Result<&'a mut T> {
    // SAFETY: forwarded contract: a non-NULL `p` points to a live, unaliased `T`.
    unsafe { p.as_mut() }.ok_or_else(|| null(what))
}

/// The NULL-pointer error naming the argument.
pub(crate) fn null(what: &str) -> Error {
    Error::new(LGEKF_NULL_POINTER, format!("{what} is NULL"))
}

/// An input array of `len` elements; NULL is accepted only with `len == 0` (the empty array)
/// (primitive of `c_arg!(slice …)`).
///
/// Safety: a non-NULL `p` points to `len` readable elements.
pub(crate) unsafe fn slice<'a, T>(p: *const T, len: size_t, what: &str) -> Result<&'a [T]> {
    if p.is_null() {
        return if len == 0 { Ok(&[]) } else { Err(null(what)) };
    }
    // SAFETY: non-NULL, and the forwarded contract gives `len` readable elements.
    Ok(unsafe { std::slice::from_raw_parts(p, len) })
}

/// An output array of `len` elements, checked to hold exactly `expected` of them. NULL is
/// accepted only when `len == expected == 0` (primitive of `c_arg!(out_slice …)`).
///
/// Safety: a non-NULL `p` points to `len` writable elements.
pub(crate) unsafe fn out_slice<'a, T>(
    p: *mut T,
    len: size_t,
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
    // SAFETY: non-NULL, and the forwarded contract gives `len` writable, unaliased elements.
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

/// A NUL-terminated UTF-8 string argument (primitive of `c_arg!(str …)`).
///
/// Safety: a non-NULL `p` points to a NUL-terminated string.
pub(crate) unsafe fn string<'a>(p: *const c_char, what: &str) -> Result<&'a str> {
    if p.is_null() {
        return Err(null(what));
    }
    // SAFETY: non-NULL, and NUL-terminated by the forwarded contract.
    unsafe { CStr::from_ptr(p) }.to_str().map_err(|e| {
        Error::new(
            LGEKF_INVALID_ARGUMENT,
            format!("{what} is not valid UTF-8: {e}"),
        )
    })
}

/// An optional string argument, NULL = absent (primitive of `c_arg!(opt_str …)`).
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
