//! What C cannot provoke: a panic inside an extern body must come back as `LGEKF_PANIC` and
//! poison the filter it was changing (and only that); the version constants match Cargo.toml; the
//! C configuration carries every Rust setting.

use std::ptr::null_mut;

use super::error::lgekf_status::*;
use super::filter::filter_mut;
use super::*;
use lgekf_core::filter::FilterConfig;

const URDF: &std::ffi::CStr = c"<robot name=\"ball\"><link name=\"base\"/><link name=\"body\"/>
  <joint name=\"ball\" type=\"spherical\"><parent link=\"base\"/><child link=\"body\"/></joint></robot>";
const LAYOUT: &std::ffi::CStr = c"{\"markers\": [
  {\"name\": \"a\", \"link\": \"body\", \"position\": [0.3, 0.0, 0.1]},
  {\"name\": \"b\", \"link\": \"body\", \"position\": [0.0, 0.2, 0.25]}]}";

fn last_error() -> String {
    c_arg!(str lgekf_last_error_message(), "message")
        .unwrap()
        .to_owned()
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
        let _f = filter_mut(c_arg!(mut filter, "filter")?)?;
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
    let v = c_arg!(str lgekf_version(), "version").unwrap();
    assert_eq!(v, env!("CARGO_PKG_VERSION"));
    assert_eq!(lgekf_abi_version(), LGEKF_ABI_VERSION);
}

#[test]
fn a_panic_in_a_const_getter_changes_nothing_and_poisons_nothing() {
    let mut model = null_mut();
    let s = lgekf_model_from_urdf_string(URDF.as_ptr(), LAYOUT.as_ptr(), 0, &mut model);
    assert_eq!(s, LGEKF_OK);
    let mut filter = null_mut();
    assert_eq!(lgekf_create(model, std::ptr::null(), &mut filter), LGEKF_OK);
    let const_filter: *const lgekf_filter = filter;
    let status = ffi_guard!({
        let _f = filter_ref(c_arg!(ref const_filter, "filter")?)?;
        panic!("deliberate test panic");
    });
    assert_eq!(status, LGEKF_PANIC);
    assert_eq!(lgekf_predict(filter, 0.01), LGEKF_OK, "{}", last_error());
    lgekf_destroy(filter);
    lgekf_model_destroy(model);
}

#[test]
fn rotation_getters_fill_every_joint_and_agree() {
    let mut model = null_mut();
    let s = lgekf_model_from_urdf_string(URDF.as_ptr(), LAYOUT.as_ptr(), 0, &mut model);
    assert_eq!(s, LGEKF_OK);
    let mut filter = null_mut();
    assert_eq!(lgekf_create(model, std::ptr::null(), &mut filter), LGEKF_OK);
    let mut n = 0usize;
    assert_eq!(lgekf_model_lie_joint_count(model, &mut n), LGEKF_OK);
    // A rotation of 0.5 rad about z at the ball joint.
    let q = [0.0, 0.0, 0.5];
    let zeros = [0.0; 3];
    let s = lgekf_set_state(
        filter,
        q.as_ptr(),
        3,
        zeros.as_ptr(),
        3,
        zeros.as_ptr(),
        3,
        std::ptr::null(),
        0,
    );
    assert_eq!(s, LGEKF_OK);
    let mut r = vec![f64::NAN; 9 * n];
    let mut w = vec![f64::NAN; 4 * n];
    let f: *const lgekf_filter = filter;
    assert_eq!(
        lgekf_get_joint_rotations(f, r.as_mut_ptr(), r.len()),
        LGEKF_OK
    );
    assert_eq!(
        lgekf_get_joint_quaternions(f, w.as_mut_ptr(), w.len()),
        LGEKF_OK
    );
    let (c, s) = (0.5f64.cos(), 0.5f64.sin());
    let expected = [c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0];
    for (a, b) in r.iter().zip(&expected) {
        assert!((a - b).abs() < 1e-12, "{r:?}");
    }
    let half = [0.25f64.cos(), 0.0, 0.0, 0.25f64.sin()];
    for (a, b) in w.iter().zip(&half) {
        assert!((a - b).abs() < 1e-12, "{w:?}");
    }
    // A wrong length is refused and leaves the array untouched.
    let mut short = vec![7.0; 9 * n - 1];
    assert_eq!(
        lgekf_get_joint_rotations(f, short.as_mut_ptr(), short.len()),
        LGEKF_SIZE_MISMATCH
    );
    assert!(short.iter().all(|&v| v == 7.0));
    lgekf_destroy(filter);
    lgekf_model_destroy(model);
}

#[test]
fn success_clears_the_last_error() {
    assert_eq!(lgekf_config_default(null_mut()), LGEKF_NULL_POINTER);
    assert_eq!(last_error(), "out_config is NULL");
    let mut c = std::mem::MaybeUninit::<lgekf_config>::uninit();
    assert_eq!(lgekf_config_default(c.as_mut_ptr()), LGEKF_OK);
    assert_eq!(last_error(), "");
}

#[test]
fn config_round_trips_every_field_through_c() {
    let rust = FilterConfig {
        max_abs_coordinate: 50.0,
        max_abs_rate: 200.0,
        max_abs_accel: 300.0,
        max_dt: 0.1,
        auto_reinit: false,
        reinit_occlusion: 2.0,
        reinit_nis: 40.0,
        reinit_nis_time: 1.5,
        ukf_kappa: 2.0,
        heading_consistent: false,
        estimate_gyro_bias: false,
        gyro_bias_walk: 2e-3,
        initial_gyro_bias_std: 0.05,
        base_accel_time_constant: 0.5,
        base_velocity_time_constant: 7.0,
        ..FilterConfig::default()
    };
    let c = crate::filter::lgekf_config::from_rust(&rust);
    assert_eq!((c.auto_reinit, c.heading_consistent), (0, 0));
    assert_eq!(c.estimate_gyro_bias, 0);
    let (back, _, _) = c.to_rust().unwrap();
    assert_eq!(back, rust);
}

#[test]
fn sensor_observability_names_the_heading_of_an_imu_only_ball() {
    let layout =
        c"{\"imus\": [{\"name\": \"i\", \"link\": \"body\", \"position\": [0.1, 0.0, 0.0]}]}";
    let mut model = null_mut();
    let s = lgekf_model_from_urdf_string(URDF.as_ptr(), layout.as_ptr(), 0, &mut model);
    assert_eq!(s, LGEKF_OK, "{}", last_error());
    let q = [0.0; 3];
    let call = |text: &mut [libc::c_char], rank: &mut usize, needed: &mut usize| {
        let mut state_rank = 0;
        let mut sv = [0.0; 9];
        lgekf_model_sensor_observability(
            model,
            q.as_ptr(),
            3,
            std::ptr::null(),
            0,
            std::ptr::null(),
            0,
            std::ptr::null(),
            0,
            std::ptr::null(),
            0,
            std::ptr::null(),
            0,
            rank,
            &mut state_rank,
            sv.as_mut_ptr(),
            9,
            null_mut(),
            0,
            if text.is_empty() {
                null_mut()
            } else {
                text.as_mut_ptr()
            },
            text.len(),
            needed,
        )
    };
    let (mut rank, mut needed) = (99, 0);
    assert_eq!(call(&mut [], &mut rank, &mut needed), LGEKF_OK);
    assert_eq!(rank, 2);
    let heading = "whole-body heading (rotation about the vertical)";
    assert_eq!(needed, heading.len() + 1);
    // Too small: an error, nothing written.
    let mut small = [7 as libc::c_char; 8];
    rank = 99;
    assert_eq!(
        call(&mut small, &mut rank, &mut needed),
        LGEKF_SIZE_MISMATCH
    );
    assert!(last_error().contains("needs"), "{}", last_error());
    assert_eq!((rank, small[0]), (99, 7));
    let mut text = vec![0 as libc::c_char; needed];
    assert_eq!(call(&mut text, &mut rank, &mut needed), LGEKF_OK);
    let text = c_arg!(str text.as_ptr(), "text").unwrap();
    assert_eq!(text, heading);
}

#[test]
fn an_osim_model_loads_through_the_c_api_and_bad_paths_are_io_errors() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../shared/data/opensim_gait2392_walk");
    let mut model = null_mut();
    let missing = c"/nonexistent/model.osim";
    assert_eq!(
        lgekf_model_from_osim_file(missing.as_ptr(), std::ptr::null(), &mut model),
        LGEKF_IO_ERROR
    );
    assert!(model.is_null());
    let bad = std::ffi::CString::new(file!()).unwrap();
    let s = lgekf_model_from_osim_file(bad.as_ptr(), std::ptr::null(), &mut model);
    assert_ne!(s, LGEKF_OK);
    if !dir.exists() {
        return;
    }
    let osim =
        std::ffi::CString::new(dir.join("subject01_simbody.osim").to_str().unwrap()).unwrap();
    let set =
        std::ffi::CString::new(dir.join("gait2392_Scale_MarkerSet.xml").to_str().unwrap()).unwrap();
    assert_eq!(
        lgekf_model_from_osim_file(osim.as_ptr(), set.as_ptr(), &mut model),
        LGEKF_OK
    );
    let mut dof = 0;
    assert_eq!(lgekf_model_dof(model, &mut dof), LGEKF_OK);
    assert_eq!(dof, 23);
    lgekf_model_destroy(model);
}
