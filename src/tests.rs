//! What C cannot provoke: a panic inside an extern body must come back as `LGEKF_PANIC` and
//! poison the filter it held; the version constants match Cargo.toml.

use std::ffi::CStr;
use std::ptr::null_mut;

use super::error::lgekf_status::*;
use super::filter::filter_mut;
use super::*;

const URDF: &std::ffi::CStr = c"<robot name=\"ball\"><link name=\"base\"/><link name=\"body\"/>
  <joint name=\"ball\" type=\"spherical\"><parent link=\"base\"/><child link=\"body\"/></joint></robot>";
const LAYOUT: &std::ffi::CStr = c"{\"markers\": [
  {\"name\": \"a\", \"link\": \"body\", \"position\": [0.3, 0.0, 0.1]},
  {\"name\": \"b\", \"link\": \"body\", \"position\": [0.0, 0.2, 0.25]}]}";

fn last_error() -> String {
    // SAFETY: the library returns a valid NUL-terminated string.
    unsafe { CStr::from_ptr(lgekf_last_error_message()) }
        .to_string_lossy()
        .into_owned()
}

#[test]
fn a_caught_panic_returns_lgekf_panic_and_poisons_the_filter() {
    let mut model = null_mut();
    let s = lgekf_model_from_urdf_string(URDF.as_ptr(), LAYOUT.as_ptr(), 0, &mut model);
    assert_eq!(s, LGEKF_OK);
    let mut filter = null_mut();
    assert_eq!(lgekf_create(model, std::ptr::null(), &mut filter), LGEKF_OK);
    assert_eq!(lgekf_predict(filter, 0.01), LGEKF_OK);

    let status = ffi_guard!({
        let _f = unsafe { filter_mut(filter) }?;
        panic!("deliberate test panic");
    });
    assert_eq!(status, LGEKF_PANIC);
    assert!(
        last_error().contains("deliberate test panic"),
        "{}",
        last_error()
    );

    assert_eq!(lgekf_predict(filter, 0.01), LGEKF_POISONED);
    assert!(last_error().contains("poisoned"), "{}", last_error());
    let mut dof = 0usize;
    assert_eq!(lgekf_filter_dof(filter, &mut dof), LGEKF_POISONED);
    assert_eq!(dof, 0, "out-parameter untouched on error");
    lgekf_destroy(filter);
    lgekf_model_destroy(model);
}

#[test]
fn a_panic_in_an_infallible_body_yields_the_default() {
    let v: i32 = ffi_guard!(or -1 => { panic!("deliberate test panic") });
    assert_eq!(v, -1);
}

#[test]
fn version_constants_match_cargo_toml() {
    assert_eq!(
        format!("{LGEKF_VERSION_MAJOR}.{LGEKF_VERSION_MINOR}.{LGEKF_VERSION_PATCH}"),
        env!("CARGO_PKG_VERSION")
    );
    // SAFETY: static NUL-terminated string.
    let v = unsafe { CStr::from_ptr(lgekf_version()) };
    assert_eq!(v.to_str().unwrap(), env!("CARGO_PKG_VERSION"));
}

#[test]
fn success_clears_the_last_error() {
    assert_eq!(lgekf_config_default(null_mut()), LGEKF_NULL_POINTER);
    assert_eq!(last_error(), "out_config is NULL");
    let mut c = std::mem::MaybeUninit::<lgekf_config>::uninit();
    assert_eq!(lgekf_config_default(c.as_mut_ptr()), LGEKF_OK);
    assert_eq!(last_error(), "");
}
