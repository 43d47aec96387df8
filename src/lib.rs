//! The C ABI (DESIGN §6): opaque handles, one status enum, thread-local error text, a panic guard.
//!
//! This is the only crate with `unsafe`, and in it every pointer access goes through one macro,
//! `c_arg!` (src/ptr.rs), whose definition states the safety contract once; the layers it wraps
//! (lie → model → kinematics → filter) never see a raw pointer. The header `include/lgekf.h` is generated from this module by
//! cbindgen (pinned version, see `cbindgen.toml`) and committed; `tests/header.rs` fails when it
//! is stale. Item docs are copied into the header, so they speak C.
//!
//! Layout: `error` (status codes, last error, the `ffi_guard!` macro), `ptr` (the `c_arg!`
//! macro: checked pointer and slice access, with the one SAFETY argument of every pointer
//! access), `model` (`lgekf_model_*`), `filter` (`lgekf_config_default`, `lgekf_create`, … ).
//!
//! C types come from `libc` (`size_t`, `c_char`, `c_double`); the fixed-width integers are Rust's
//! own (`i32` = `int32_t`, `u32`, `u8`: libc deprecates its aliases of them).
#![allow(unsafe_code)]
#![allow(non_camel_case_types)]
#![allow(non_snake_case)]
// frame and matrix names: world_T_link, P
// The extern functions are safe to call from C under the header's contract (see `c_arg!`).
#![allow(clippy::not_unsafe_ptr_arg_deref)]

#[macro_use]
mod error;
#[macro_use]
mod ptr;
mod calibrate;
mod filter;
mod model;
#[cfg(test)]
mod tests;

pub use calibrate::*;
pub use error::{lgekf_last_error_message, lgekf_status, lgekf_status_string};
pub use filter::*;
pub use model::*;

use std::ffi::CStr;

use libc::c_char;

/// Major version of the library (semantic versioning; equals Cargo.toml's version).
pub const LGEKF_VERSION_MAJOR: u32 = 0;
/// Minor version of the library.
pub const LGEKF_VERSION_MINOR: u32 = 1;
/// Patch version of the library.
pub const LGEKF_VERSION_PATCH: u32 = 0;
/// Version of the C ABI: bumped on any incompatible change of a signature, struct or enum value.
pub const LGEKF_ABI_VERSION: u32 = 3;

const VERSION: &CStr =
    match CStr::from_bytes_with_nul(concat!(env!("CARGO_PKG_VERSION"), "\0").as_bytes()) {
        Ok(v) => v,
        Err(_) => panic!("the crate version contains a NUL"),
    };

/// The library version as text, e.g. `"0.1.0"` (static storage, never NULL). Compare it with
/// `LGEKF_VERSION_MAJOR/MINOR/PATCH` to detect a header/library mismatch.
#[no_mangle]
pub extern "C" fn lgekf_version() -> *const c_char {
    ffi_guard!(or c"".as_ptr() => { VERSION.as_ptr() })
}

/// The C ABI version of the loaded library: the `LGEKF_ABI_VERSION` of the header it was built
/// with. A program or binding compares it with the `LGEKF_ABI_VERSION` it was written against when
/// it loads the library, and stops on a mismatch (the Python and C# bindings do).
#[no_mangle]
pub extern "C" fn lgekf_abi_version() -> u32 {
    LGEKF_ABI_VERSION
}

/// The README's Rust snippet, run as a doc test (the C, Python and shell ones run in
/// `scripts/readme_snippets.sh`).
#[cfg(doctest)]
#[doc = include_str!("../README.md")]
struct ReadmeSnippets;
