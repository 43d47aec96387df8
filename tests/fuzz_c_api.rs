//! Bounded fuzz test of the C API: random call sequences through the `lgekf_*` functions, on a
//! small chain (floating base, spherical, revolute and prismatic joints, 8 markers, an IMU) and
//! on the built-in 41-marker full body, Lie and Euler filters with random (sometimes invalid)
//! configurations. Each sequence creates a filter, makes 1–64 calls (predict, marker and IMU
//! updates, set/get state, initialisation from markers, every getter, the model's FK and
//! observability), each with a random mix of good values, NaN, ±inf, 1e300, DBL_MAX, denormals,
//! −0, wrong lengths and NULL pointers, and dt of every sign and size; then a good frame and the
//! destroy. Rules checked at every call (under `catch_unwind`, with a watchdog):
//! - no panic (`LGEKF_PANIC`), no poisoned handle, no call over 2 s;
//! - an error has a one-line message and leaves the filter bit-identical (state, velocities,
//!   accelerations, covariance, NIS, marker status, flags: issue 16 item 4) and every output
//!   array and out-parameter untouched;
//! - a getter changes nothing; after a successful call the state is finite and `P` is symmetric
//!   and positive definite (a full Cholesky factorisation succeeds: issue 16 item 4);
//! - after every sequence the filter takes a good frame (`initialize_from_markers`, `predict`,
//!   `update_markers` at the zero pose) with `LGEKF_OK`.
//!
//! 100 000 calls by default (`LGEKF_FUZZ_CASES=N` changes it, `LGEKF_FUZZ_SEED=S` draws other
//! sequences, `LGEKF_FUZZ_TRACE_SEQ=K` prints sequence K's calls with whole inputs and stops):
//! `cargo test --release --test fuzz_c_api -- --nocapture`.

mod fuzz_support;

use std::ffi::{CStr, CString};
use std::ptr::{null, null_mut};
use std::time::{Duration, Instant};

use fuzz_support::{check_message, run_case, Rng, Watchdog};
use lgekf::lgekf_status::{self, *};
use lgekf::*;
use lgekf_core::model::builtin;

const CHAIN_URDF: &str = r#"<robot name="chain">
  <link name="pelvis"/><link name="upper"/><link name="lower"/><link name="tip"/>
  <joint name="hip" type="spherical"><parent link="pelvis"/><child link="upper"/>
    <origin xyz="0 0.1 -0.05"/></joint>
  <joint name="knee" type="revolute"><parent link="upper"/><child link="lower"/>
    <origin xyz="0 0 -0.4"/><axis xyz="0 1 0"/>
    <limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
  <joint name="slide" type="prismatic"><parent link="lower"/><child link="tip"/>
    <origin xyz="0 0 -0.4"/><axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
</robot>"#;

const CHAIN_LAYOUT: &str = r#"{"markers": [
  {"name": "p1", "link": "pelvis", "position": [0.1, 0.0, 0.0]},
  {"name": "p2", "link": "pelvis", "position": [-0.1, 0.1, 0.0]},
  {"name": "p3", "link": "pelvis", "position": [0.0, -0.1, 0.1]},
  {"name": "u1", "link": "upper", "position": [0.05, 0.0, -0.2]},
  {"name": "u2", "link": "upper", "position": [0.0, 0.05, -0.3]},
  {"name": "l1", "link": "lower", "position": [0.05, 0.0, -0.2]},
  {"name": "l2", "link": "lower", "position": [-0.03, 0.04, -0.1]},
  {"name": "t1", "link": "tip", "position": [0.02, 0.01, -0.05]}],
 "imus": [{"name": "shank", "link": "lower", "position": [0.0, 0.05, -0.2],
           "rpy": [0.1, 0.2, 0.3]}]}"#;

/// Values the fuzzer puts where a number goes.
const SPECIAL: &[f64] = &[
    f64::NAN,
    f64::INFINITY,
    f64::NEG_INFINITY,
    1e300,
    -1e300,
    f64::MAX,
    f64::MIN,
    f64::MIN_POSITIVE / 3.0,
    -f64::MIN_POSITIVE / 3.0,
    f64::MIN_POSITIVE,
    5e-324,
    0.0,
    -0.0,
    1e20,
    -1e20,
    1e4,
    1e-20,
    1e308,
];

/// A model handle with what the fuzzer needs to know of it.
struct Model {
    handle: *mut lgekf_model,
    name: &'static str,
    dof: usize,
    links: usize,
    markers: usize,
    imus: usize,
    /// Marker positions at the zero pose (the good frame).
    zero_frame: Vec<f64>,
}

fn model(name: &'static str, urdf: &str, layout: &str, flags: u32) -> Model {
    let (u, l) = (CString::new(urdf).unwrap(), CString::new(layout).unwrap());
    let mut handle = null_mut();
    let s = lgekf_model_from_urdf_string(u.as_ptr(), l.as_ptr(), flags, &mut handle);
    assert_eq!(s, LGEKF_OK, "{name}: {}", last_error());
    let count = |f: extern "C" fn(*const lgekf_model, *mut usize) -> lgekf_status| {
        let mut n = 0;
        assert_eq!(f(handle, &mut n), LGEKF_OK);
        n
    };
    let (dof, links, markers, imus) = (
        count(lgekf_model_dof),
        count(lgekf_model_link_count),
        count(lgekf_model_marker_count),
        count(lgekf_model_imu_count),
    );
    let mut zero_frame = vec![0.0; 3 * markers];
    let q = vec![0.0; dof];
    let s = lgekf_model_marker_positions(
        handle,
        q.as_ptr(),
        dof,
        zero_frame.as_mut_ptr(),
        3 * markers,
    );
    assert_eq!(s, LGEKF_OK);
    Model {
        handle,
        name,
        dof,
        links,
        markers,
        imus,
        zero_frame,
    }
}

fn last_error() -> String {
    let p = lgekf_last_error_message();
    if p.is_null() {
        return "(NULL)".into();
    }
    // SAFETY: the library returns a NUL-terminated thread-local string, valid until the next call.
    unsafe { CStr::from_ptr(p) }.to_string_lossy().into_owned()
}

/// The filters' state dimension: `[θ; ω; α]` and the gyroscope biases (on in every config here).
fn state_dim(m: &Model) -> usize {
    3 * m.dof + 3 * m.imus
}

/// Everything the C API shows of a filter, as bits (so NaN compares equal to itself).
#[derive(PartialEq, Clone)]
struct Snapshot(Vec<u64>);

fn snapshot(f: *mut lgekf_filter, m: &Model) -> Snapshot {
    let (p, n) = (m.dof, state_dim(m));
    let (mut q, mut w, mut a) = (vec![0.0; p], vec![0.0; p], vec![0.0; p]);
    let mut cov = vec![0.0; n * n];
    let mut nis = vec![0.0; m.markers];
    let mut status = vec![0i32; m.markers];
    let (mut imu_nis, mut suspended, mut count, mut reinit) = (0.0, 0u8, 0u64, 0u8);
    let ok = [
        lgekf_get_state(f, q.as_mut_ptr(), p, w.as_mut_ptr(), p, a.as_mut_ptr(), p),
        lgekf_get_covariance(f, cov.as_mut_ptr(), n * n),
        lgekf_get_marker_nis(f, nis.as_mut_ptr(), m.markers),
        lgekf_get_marker_status(f, status.as_mut_ptr(), m.markers),
        lgekf_get_imu_nis(f, &mut imu_nis),
        lgekf_get_gate_suspended(f, &mut suspended),
        lgekf_get_reinit_count(f, &mut count),
        lgekf_get_reinitialized(f, &mut reinit),
    ];
    assert!(
        ok.iter().all(|s| *s == LGEKF_OK),
        "snapshot getters: {ok:?}"
    );
    let mut bits: Vec<u64> = [q, w, a, cov, nis, vec![imu_nis]]
        .iter()
        .flatten()
        .map(|v| v.to_bits())
        .collect();
    bits.extend(status.iter().map(|s| *s as u64));
    bits.extend([suspended as u64, count, reinit as u64]);
    Snapshot(bits)
}

/// The state is finite and `P` symmetric positive definite (nalgebra's Cholesky succeeds).
fn healthy(s: &Snapshot, m: &Model) -> Result<(), String> {
    let (p, n) = (m.dof, state_dim(m));
    let vals: Vec<f64> = s.0[..3 * p + n * n]
        .iter()
        .map(|b| f64::from_bits(*b))
        .collect();
    if let Some(i) = vals.iter().position(|v| !v.is_finite()) {
        return Err(format!("state value {i} is {}", vals[i]));
    }
    let cov = &vals[3 * p..];
    if let Some(i) = (0..n).find(|&i| cov[i * n + i] <= 0.0) {
        return Err(format!("P[{i},{i}] = {}", cov[i * n + i]));
    }
    let cov = nalgebra::DMatrix::from_row_slice(n, n, cov);
    if cov != cov.transpose() {
        return Err("P is not symmetric".into());
    }
    let d: Vec<f64> = (0..n).map(|i| cov[(i, i)]).collect();
    if cov.cholesky().is_none() {
        let (lo, hi) = (
            d.iter().cloned().fold(f64::INFINITY, f64::min),
            d.iter().cloned().fold(0.0, f64::max),
        );
        return Err(format!(
            "P fails a Cholesky factorisation (diagonal {lo:.3e}…{hi:.3e})"
        ));
    }
    Ok(())
}

/// Failures after which a run stops (`LGEKF_FUZZ_MAX_FAILURES` raises it, to count them all).
static FAILURE_CAP: std::sync::LazyLock<usize> = std::sync::LazyLock::new(|| {
    std::env::var("LGEKF_FUZZ_MAX_FAILURES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(50)
});

/// Sentinel for untouched outputs: a NaN with a payload no computation makes.
const MARK: f64 = f64::from_bits(0x7ff8_dead_beef_0001);

/// A random length near `want`: mostly right, sometimes off by one, zero or large.
fn length(rng: &mut Rng, want: usize) -> usize {
    match rng.below(20) {
        0 => 0,
        1 => want + 1,
        2 => want.saturating_sub(1),
        3 => want * 2 + 3,
        _ => want,
    }
}

/// A value for a coordinate near `good`: mostly `good`, else a special value or a wild scale.
fn value(rng: &mut Rng, good: f64, spoil: usize) -> f64 {
    if spoil == 0 || !rng.one_in(spoil) {
        return good;
    }
    match rng.below(4) {
        0 => good * rng.pick(&[1e3, -1.0, 1e-300, 1e10]),
        1 => good + (rng.unit() - 0.5),
        _ => *rng.pick(SPECIAL),
    }
}

/// An input array: `len` values near `base` (repeated), spoiled one in `spoil` (0: none).
fn array(rng: &mut Rng, base: &[f64], len: usize, spoil: usize) -> Vec<f64> {
    (0..len)
        .map(|i| {
            let b = if base.is_empty() {
                0.0
            } else {
                base[i % base.len()]
            };
            value(rng, b, spoil)
        })
        .collect()
}

/// How often an input is spoiled: never, rarely, often, always.
fn spoil_rate(rng: &mut Rng) -> usize {
    *rng.pick(&[0, 0, 0, 50, 10, 3, 1])
}

/// A pointer to `v`, or NULL one time in `null_in`.
fn ptr(rng: &mut Rng, v: &[f64], null_in: usize) -> *const f64 {
    if rng.one_in(null_in) {
        null()
    } else {
        v.as_ptr()
    }
}

fn random_config(rng: &mut Rng) -> lgekf_config {
    let mut c = unsafe_default_config();
    c.marker_std = 0.001;
    if rng.one_in(2) {
        c.representation = *rng.pick(&[0, 0, 1, 1, 2, -1]);
        c.euler_order = *rng.pick(&[0, 1, 2, 3, 4, 5, 6, -1]);
        c.marker_update = *rng.pick(&[0, 0, 0, 1, 2]);
        c.marker_iterations = *rng.pick(&[1, 1, 3, 10, 50, 0, 51, u32::MAX]);
        c.adapt_noise = *rng.pick(&[0, 1, 1, 2]);
    }
    if rng.one_in(3) {
        let f: [&mut f64; 10] = [
            &mut c.marker_std,
            &mut c.gyro_std,
            &mut c.accel_std,
            &mut c.jerk_rotation,
            &mut c.jerk_translation,
            &mut c.initial_position_std,
            &mut c.initial_velocity_std,
            &mut c.initial_acceleration_std,
            &mut c.gate_chi2,
            &mut c.gravity[rng.below(3)],
        ];
        let k = rng.below(10);
        let v = *f[k];
        *f.into_iter().nth(k).unwrap() = value(rng, v, 1);
    }
    c
}

fn unsafe_default_config() -> lgekf_config {
    let mut c = std::mem::MaybeUninit::<lgekf_config>::zeroed();
    assert_eq!(lgekf_config_default(c.as_mut_ptr()), LGEKF_OK);
    // SAFETY: lgekf_config_default filled every field (and the zeroed bytes are a valid config).
    unsafe { c.assume_init() }
}

/// One fuzz run: what went wrong, and counters.
#[derive(Default)]
struct Tally {
    /// (OK, error) per [`Call`], in its declaration order.
    by_call: [(usize, usize); 7],
    calls: usize,
    ok: usize,
    errors: usize,
    failures: Vec<String>,
    slowest: Duration,
}

/// Which calls change the filter (and so must be transactional).
#[derive(Clone, Copy, PartialEq, Debug)]
enum Call {
    Predict,
    UpdateMarkers,
    UpdateImu,
    SetState,
    Initialize,
    Getter,
    ModelQuery,
}

/// Makes one random call on `f`; returns the call, its status and a description, after checking
/// that outputs were untouched on error.
fn random_call(
    rng: &mut Rng,
    dog: &Watchdog,
    f: *mut lgekf_filter,
    m: &Model,
    current: &Snapshot,
    forced_dt: Option<f64>,
) -> (Call, lgekf_status, String, Option<String>) {
    let (p, n, nm, ni) = (m.dof, state_dim(m), m.markers, m.imus);
    let spoil = spoil_rate(rng);
    let filter = if rng.one_in(100) { null_mut() } else { f };
    let state: Vec<f64> = current.0[..3 * p + n * n]
        .iter()
        .map(|b| f64::from_bits(*b))
        .collect();
    let mut untouched = None;
    let branch = if forced_dt.is_some() {
        0
    } else {
        rng.below(16)
    };
    let (call, status, what) = match branch {
        0..=2 => {
            let dt = if let Some(dt) = forced_dt {
                dt
            } else if rng.one_in(3) {
                *rng.pick(&[
                    0.0,
                    -0.0,
                    -0.01,
                    1.0,
                    1.5,
                    100.0,
                    1e300,
                    f64::MAX,
                    f64::NAN,
                    f64::INFINITY,
                    f64::NEG_INFINITY,
                    f64::MIN_POSITIVE / 3.0,
                    1e-12,
                    0.5,
                ])
            } else {
                *rng.pick(&[1.0 / 120.0, 0.01, 1.0 / 30.0, 0.1])
            };
            let what = format!("predict({dt:e})");
            dog.note(&what);
            (Call::Predict, lgekf_predict(filter, dt), what)
        }
        3..=6 => {
            let base = if rng.one_in(2) {
                predicted(f, m)
            } else {
                m.zero_frame.clone()
            };
            let noisy: Vec<f64> = base
                .iter()
                .map(|v| v + 0.001 * (rng.unit() - 0.5))
                .collect();
            let len = length(rng, 3 * nm);
            let mut z = array(rng, &noisy, len, spoil);
            if rng.one_in(8) {
                // Occlusion: whole markers NaN (legal input).
                for k in 0..nm {
                    if rng.one_in(3) && 3 * k + 3 <= z.len() {
                        z[3 * k..3 * k + 3].fill(f64::NAN);
                    }
                }
            }
            let mut used = usize::MAX;
            let out: *mut usize = if rng.one_in(4) { null_mut() } else { &mut used };
            let what = format!("update_markers({})", brief(&z));
            dog.note(&what);
            let s = lgekf_update_markers(filter, ptr(rng, &z, 50), z.len(), out);
            if s != LGEKF_OK && used != usize::MAX {
                untouched = Some("out_used written on error".to_string());
            }
            (Call::UpdateMarkers, s, what)
        }
        7 => {
            let g_len = length(rng, 3 * ni);
            let a_len = length(rng, 3 * ni);
            let g = array(rng, &[0.1, -0.2, 0.05], g_len, spoil);
            let a = array(rng, &[0.3, 0.1, 9.81], a_len, spoil);
            let mut used = usize::MAX;
            let what = format!("update_imu({}, {})", brief(&g), brief(&a));
            dog.note(&what);
            let s = lgekf_update_imu(
                filter,
                ptr(rng, &g, 50),
                g.len(),
                ptr(rng, &a, 50),
                a.len(),
                &mut used,
            );
            if s != LGEKF_OK && used != usize::MAX {
                untouched = Some("out_used written on error".to_string());
            }
            (Call::UpdateImu, s, what)
        }
        8 | 9 => {
            let perturb = |rng: &mut Rng, x: &[f64]| -> Vec<f64> {
                x.iter().map(|v| v + 0.1 * (rng.unit() - 0.5)).collect()
            };
            let q0 = perturb(rng, &state[..p]);
            let (ql, wl, al) = (length(rng, p), length(rng, p), length(rng, p));
            let q = array(rng, &q0, ql, spoil);
            let w = array(rng, &state[p..2 * p], wl, spoil);
            let a = array(rng, &state[2 * p..3 * p], al, spoil);
            let cov: Option<Vec<f64>> = match rng.below(6) {
                0 | 1 => None,
                2 => Some(state[3 * p..].to_vec()),
                3 => {
                    // Not symmetric, or indefinite, or spoiled.
                    let mut c = state[3 * p..].to_vec();
                    let (i, j) = (rng.below(n), rng.below(n));
                    c[i * n + j] += rng.pick(&[1.0, -1.0, 1e3, 1e-9]);
                    Some(c)
                }
                4 => {
                    let s = *rng.pick(&[1e-300, 1e300, -1.0, 0.0, 1e-12, 1e12]);
                    Some(
                        (0..n * n)
                            .map(|k| if k % (n + 1) == 0 { s } else { 0.0 })
                            .collect(),
                    )
                }
                _ => {
                    let len = length(rng, n * n);
                    Some(array(rng, &state[3 * p..], len, spoil.max(1)))
                }
            };
            let (cp, cl) = match &cov {
                None => (null(), if rng.one_in(10) { n * n } else { 0 }),
                Some(c) => (c.as_ptr(), c.len()),
            };
            let what = format!(
                "set_state(q {}, ω {}, α {}, P {})",
                brief(&q),
                brief(&w),
                brief(&a),
                cov.as_deref().map_or("NULL".into(), brief)
            );
            dog.note(&what);
            let s = lgekf_set_state(
                filter,
                ptr(rng, &q, 50),
                q.len(),
                ptr(rng, &w, 50),
                w.len(),
                ptr(rng, &a, 50),
                a.len(),
                cp,
                cl,
            );
            (Call::SetState, s, what)
        }
        10 => {
            let len = length(rng, 3 * nm);
            let base = if rng.one_in(2) {
                m.zero_frame.clone()
            } else {
                predicted(f, m)
            };
            let z = array(rng, &base, len, spoil);
            let what = format!("initialize_from_markers({})", brief(&z));
            dog.note(&what);
            let s = lgekf_initialize_from_markers(filter, ptr(rng, &z, 50), z.len());
            (Call::Initialize, s, what)
        }
        11..=13 => {
            let (s, what, bad) = random_getter(rng, filter, m);
            if s != LGEKF_OK && bad {
                untouched = Some(format!("{what}: output written on error"));
            }
            (Call::Getter, s, what)
        }
        _ => {
            let len = length(rng, p);
            let q0: Vec<f64> = (0..p).map(|_| rng.unit() * 4.0 - 2.0).collect();
            let q = array(rng, &q0, len, spoil);
            let handle = if rng.one_in(100) {
                null()
            } else {
                m.handle as *const _
            };
            dog.note(&format!("a model query at q {q:?}"));
            let (s, what, bad) = match rng.below(3) {
                0 => {
                    let ol = length(rng, 16 * m.links);
                    let mut out = vec![MARK; ol];
                    let s = lgekf_model_forward_kinematics(
                        handle,
                        ptr(rng, &q, 50),
                        q.len(),
                        out.as_mut_ptr(),
                        ol,
                    );
                    (
                        s,
                        format!("model_forward_kinematics({})", brief(&q)),
                        out.iter().any(|v| v.to_bits() != MARK.to_bits()),
                    )
                }
                1 => {
                    let ol = length(rng, 3 * nm);
                    let mut out = vec![MARK; ol];
                    let s = lgekf_model_marker_positions(
                        handle,
                        ptr(rng, &q, 50),
                        q.len(),
                        out.as_mut_ptr(),
                        ol,
                    );
                    (
                        s,
                        format!("model_marker_positions({})", brief(&q)),
                        out.iter().any(|v| v.to_bits() != MARK.to_bits()),
                    )
                }
                _ => {
                    let mut rank = usize::MAX;
                    let svl = if rng.one_in(2) { 0 } else { length(rng, p) };
                    let mut sv = vec![MARK; svl];
                    let s = lgekf_model_observability(
                        handle,
                        ptr(rng, &q, 50),
                        q.len(),
                        null(),
                        0,
                        &mut rank,
                        if svl == 0 {
                            null_mut()
                        } else {
                            sv.as_mut_ptr()
                        },
                        svl,
                        null_mut(),
                        0,
                        null_mut(),
                        0,
                    );
                    let bad =
                        rank != usize::MAX || sv.iter().any(|v| v.to_bits() != MARK.to_bits());
                    (s, format!("model_observability({})", brief(&q)), bad)
                }
            };
            if s != LGEKF_OK && bad {
                untouched = Some(format!("{what}: output written on error"));
            }
            (Call::ModelQuery, s, what)
        }
    };
    (call, status, what, untouched)
}

/// One random getter with random lengths and NULLs: (status, name, output written).
fn random_getter(rng: &mut Rng, f: *mut lgekf_filter, m: &Model) -> (lgekf_status, String, bool) {
    let (p, n, nm) = (m.dof, state_dim(m), m.markers);
    let lie = lie_joint_count(f);
    let which = rng.below(9);
    let want = match which {
        0 => p,
        1 => n * n,
        2 | 3 => nm,
        4 => 9 * lie,
        5 => 4 * lie,
        6 => 3 * nm,
        7 => p,
        _ => p,
    };
    let len = length(rng, want);
    let mut out = vec![MARK; len];
    let null_out = rng.one_in(30);
    let o = if null_out {
        null_mut()
    } else {
        out.as_mut_ptr()
    };
    let fc = f as *const lgekf_filter;
    let (s, name) = match which {
        0 => {
            let (mut w, mut a) = (vec![MARK; len], vec![MARK; len]);
            let s = lgekf_get_state(fc, o, len, w.as_mut_ptr(), len, a.as_mut_ptr(), len);
            let touched = w.iter().chain(&a).any(|v| v.to_bits() != MARK.to_bits());
            if s != LGEKF_OK && touched {
                return (s, "get_state".into(), true);
            }
            (s, "get_state")
        }
        1 => (lgekf_get_covariance(fc, o, len), "get_covariance"),
        2 => (lgekf_get_marker_nis(fc, o, len), "get_marker_nis"),
        3 => {
            let mut st = vec![-7i32; len];
            let so = if null_out {
                null_mut()
            } else {
                st.as_mut_ptr()
            };
            let s = lgekf_get_marker_status(fc, so, len);
            return (s, "get_marker_status".into(), st.iter().any(|v| *v != -7));
        }
        4 => (lgekf_get_joint_rotations(fc, o, len), "get_joint_rotations"),
        5 => (
            lgekf_get_joint_quaternions(fc, o, len),
            "get_joint_quaternions",
        ),
        6 => (
            lgekf_get_predicted_markers(f, o, len),
            "get_predicted_markers",
        ),
        7 => (lgekf_get_velocities(fc, o, len), "get_velocities"),
        _ => (lgekf_get_accelerations(fc, o, len), "get_accelerations"),
    };
    let touched = out.iter().any(|v| v.to_bits() != MARK.to_bits());
    (
        s,
        format!("{name}(len {len}{})", if null_out { ", NULL" } else { "" }),
        touched,
    )
}

fn lie_joint_count(f: *mut lgekf_filter) -> usize {
    let mut model = null_mut();
    if f.is_null() || lgekf_filter_model(f, &mut model) != LGEKF_OK {
        return 0;
    }
    let mut n = 0;
    let _ = lgekf_model_lie_joint_count(model, &mut n);
    lgekf_model_destroy(model);
    n
}

/// Marker positions at the filter's mean (the zero frame if they cannot be had).
fn predicted(f: *mut lgekf_filter, m: &Model) -> Vec<f64> {
    let mut z = vec![0.0; 3 * m.markers];
    if lgekf_get_predicted_markers(f, z.as_mut_ptr(), z.len()) == LGEKF_OK
        && z.iter().all(|v| v.is_finite() && v.abs() < 1e3)
    {
        z
    } else {
        m.zero_frame.clone()
    }
}

/// Set for the sequence named by `LGEKF_FUZZ_TRACE_SEQ`: inputs print whole, calls as they go.
static TRACE: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

/// A short description of an input array: its length and its unusual values (all of it when
/// tracing).
fn brief(v: &[f64]) -> String {
    if TRACE.load(std::sync::atomic::Ordering::Relaxed) {
        return format!("{v:?}");
    }
    let odd: Vec<String> = v
        .iter()
        .enumerate()
        .filter(|(_, x)| !x.is_finite() || x.abs() > 1e3 || (**x != 0.0 && x.abs() < 1e-200))
        .take(4)
        .map(|(i, x)| format!("[{i}]={x:e}"))
        .collect();
    format!(
        "len {}{}{}",
        v.len(),
        if odd.is_empty() { "" } else { " " },
        odd.join(" ")
    )
}

/// One sequence: create, `calls` random calls (after 300 long predicts one time in 40), the good
/// frame, destroy.
fn sequence(rng: &mut Rng, m: &Model, calls: usize, t: &mut Tally, dog: &Watchdog, seq: usize) {
    let config = random_config(rng);
    let mut f = null_mut();
    let cp: *const lgekf_config = if rng.one_in(5) { null() } else { &config };
    let s = lgekf_create(m.handle, cp, &mut f);
    if TRACE.load(std::sync::atomic::Ordering::Relaxed) {
        println!(
            "TRACE create({}, {config:?}) -> {s:?}",
            if cp.is_null() { "NULL" } else { "config" }
        );
    }
    if s != LGEKF_OK {
        if let Err(e) = check_message(&last_error()) {
            t.failures.push(format!("seq {seq}: create: {e}"));
        }
        if !f.is_null() {
            t.failures
                .push(format!("seq {seq}: create failed but wrote out_filter"));
        }
        let s = lgekf_create(m.handle, null(), &mut f);
        assert_eq!(s, LGEKF_OK, "create with defaults: {}", last_error());
    }
    let mut history: Vec<String> = Vec::new();
    let mut current = snapshot(f, m);
    // One sequence in 40 starts with 300 predicts of a long step (no measurement): P grows.
    let burst = if rng.one_in(40) { 300 } else { 0 };
    let burst_dt = *rng.pick(&[1.0, 0.5, 0.1]);
    for i in 0..calls + burst {
        let forced = (i < burst).then_some(burst_dt);
        t.calls += 1;
        dog.start(|| format!("sequence {seq} on {} after {history:?}", m.name));
        let t0 = Instant::now();
        let result = run_case(|| random_call(rng, dog, f, m, &current, forced));
        let dt = t0.elapsed();
        dog.stop();
        // Read before any other call (a successful one clears it).
        let message = last_error();
        t.slowest = t.slowest.max(dt);
        let (call, status, what, untouched) = match result {
            Ok(r) => r,
            Err(p) => {
                t.failures.push(format!(
                    "seq {seq} on {}: panicked in the test: {p} after {history:?}",
                    m.name
                ));
                break;
            }
        };
        history.push(format!("{what} -> {status:?}"));
        if TRACE.load(std::sync::atomic::Ordering::Relaxed) {
            println!("TRACE {what} -> {status:?} {message}");
        }
        let after = snapshot(f, m);
        let fail = |t: &mut Tally, e: String| {
            let recent = &history[history.len().saturating_sub(6)..history.len() - 1];
            t.failures
                .push(format!("seq {seq} on {}: {e}; after {recent:?}", m.name));
        };
        if dt > Duration::from_secs(2) {
            fail(t, format!("{what} took {dt:?}"));
        }
        if matches!(status, LGEKF_PANIC | LGEKF_POISONED) {
            fail(t, format!("{what} -> {status:?}: {message}"));
            break;
        }
        if let Some(e) = untouched {
            fail(t, e);
        }
        let slot = &mut t.by_call[call as usize];
        if status == LGEKF_OK {
            slot.0 += 1;
        } else {
            slot.1 += 1;
        }
        if status == LGEKF_OK {
            t.ok += 1;
            if call == Call::Getter || call == Call::ModelQuery {
                if after != current {
                    fail(t, format!("{what}: a getter changed the filter"));
                }
            } else if let Err(e) = healthy(&after, m) {
                fail(t, format!("{what} returned OK but {e}"));
            }
        } else {
            t.errors += 1;
            if let Err(e) = check_message(&message) {
                fail(t, format!("{what} -> {status:?}: {e}"));
            }
            if after != current {
                fail(
                    t,
                    format!("{what} -> {status:?} ({message}) changed the filter"),
                );
            }
        }
        if t.failures.len() > *FAILURE_CAP {
            break;
        }
        current = after;
    }
    // The good frame: the filter works again.
    let z = &m.zero_frame;
    let mut used = 0;
    let steps = [
        (
            "initialize_from_markers",
            lgekf_initialize_from_markers(f, z.as_ptr(), z.len()),
        ),
        ("predict", lgekf_predict(f, 0.01)),
        (
            "update_markers",
            lgekf_update_markers(f, z.as_ptr(), z.len(), &mut used),
        ),
    ];
    for (what, s) in steps {
        if s != LGEKF_OK {
            t.failures.push(format!(
                "seq {seq} on {}: good frame: {what} -> {s:?} ({}); calls: {history:?}",
                m.name,
                last_error()
            ));
        }
    }
    if let Err(e) = healthy(&snapshot(f, m), m) {
        t.failures
            .push(format!("seq {seq} on {}: after the good frame {e}", m.name));
    }
    lgekf_destroy(f);
}

#[test]
fn fuzz_c_api_call_sequences() {
    let total = fuzz_support::cases(100_000);
    let chain = model("chain", CHAIN_URDF, CHAIN_LAYOUT, LGEKF_MODEL_FLOATING_BASE);
    let body = model(
        "fullbody",
        builtin::FULL_BODY_URDF,
        builtin::FULL_BODY_LAYOUT_JSON,
        0,
    );
    let dog = Watchdog::new("fuzz_c_api_call_sequences", Duration::from_secs(10));
    let mut rng = Rng::new(0x5EED_CA91_0001);
    let mut t = Tally::default();
    let started = Instant::now();
    let mut seq = 0;
    while t.calls < total && t.failures.len() <= *FAILURE_CAP {
        // One sequence in ten on the full body (its updates cost 20× the chain's).
        let m = if rng.one_in(10) { &body } else { &chain };
        let calls = 1 + rng.below(64);
        let trace = std::env::var("LGEKF_FUZZ_TRACE_SEQ").is_ok_and(|v| v == seq.to_string());
        TRACE.store(trace, std::sync::atomic::Ordering::Relaxed);
        sequence(&mut rng, m, calls, &mut t, &dog, seq);
        if trace {
            return;
        }
        seq += 1;
    }
    let secs = started.elapsed().as_secs_f64();
    println!(
        "fuzz_c_api_call_sequences: {} calls in {seq} sequences in {secs:.1} s ({:.1} µs each, \
         slowest {:.1} ms): {} OK, {} errors, {} failures",
        t.calls,
        1e6 * secs / t.calls.max(1) as f64,
        t.slowest.as_secs_f64() * 1e3,
        t.ok,
        t.errors,
        t.failures.len()
    );
    let names = [
        "predict",
        "update_markers",
        "update_imu",
        "set_state",
        "initialize",
        "getters",
        "model queries",
    ];
    for (name, (ok, err)) in names.iter().zip(t.by_call) {
        println!("  {name}: {ok} OK, {err} errors");
    }
    lgekf_model_destroy(chain.handle);
    lgekf_model_destroy(body.handle);
    for f in &t.failures {
        eprintln!("FAILURE {f}");
    }
    assert!(
        t.failures.is_empty(),
        "{} failures, first:\n{}",
        t.failures.len(),
        t.failures[..t.failures.len().min(5)].join("\n")
    );
}

/// Found by this test: the observability SVD never returned at a configuration whose spherical
/// rotation vector (1e300) has no finite exponential; now `LGEKF_NON_FINITE` at once.
#[test]
fn fuzz_c_api_regression_observability_at_huge_q() {
    let chain = model("chain", CHAIN_URDF, CHAIN_LAYOUT, LGEKF_MODEL_FLOATING_BASE);
    let dog = Watchdog::new(
        "fuzz_c_api_regression_observability_at_huge_q",
        Duration::from_secs(10),
    );
    let q = [
        2.2250738585072014e-308,
        0.13641904979772357,
        -0.0,
        1.7356309337104059,
        1048.9362651188867,
        -7.41691286169067e-309,
        -0.05100662311198578,
        -1477.590915126323,
        1e300,
        -1e300,
        2.2250738585072014e-308,
    ];
    assert_eq!(q.len(), chain.dof);
    dog.start(|| "observability at the huge q".into());
    let mut rank = usize::MAX;
    let s = lgekf_model_observability(
        chain.handle,
        q.as_ptr(),
        q.len(),
        null(),
        0,
        &mut rank,
        null_mut(),
        0,
        null_mut(),
        0,
        null_mut(),
        0,
    );
    dog.stop();
    assert_eq!(s, LGEKF_NON_FINITE, "{}", last_error());
    assert_eq!(rank, usize::MAX, "out_rank untouched");
    println!("observability at |φ| = 1e300: {s:?}: {}", last_error());
    // The same rotation vector through FK and the marker positions: the same status.
    let mut out = vec![MARK; 16 * chain.links];
    let s = lgekf_model_forward_kinematics(
        chain.handle,
        q.as_ptr(),
        q.len(),
        out.as_mut_ptr(),
        out.len(),
    );
    assert_eq!(s, LGEKF_NON_FINITE, "{}", last_error());
    assert!(out.iter().all(|v| v.to_bits() == MARK.to_bits()));
    lgekf_model_destroy(chain.handle);
}

/// Found by this test (`LGEKF_FUZZ_SEED=7`, sequence 4325; what changed the state, replayed):
/// after 29.6 s of predicts without a measurement (P ~ 1e10) and one IMU sample, a marker update
/// returned OK with an indefinite covariance: positive diagonal, but `P[1,1] = −1.7e−7` once the
/// pending reset `J·P·Jᵀ` is applied. Now the update is refused (`LGEKF_NUMERICAL_FAILURE`, the
/// filter unchanged) or leaves a healthy state, and the filter takes the next good frame.
#[test]
fn fuzz_c_api_regression_update_after_long_coast() {
    let chain = model("chain", CHAIN_URDF, CHAIN_LAYOUT, LGEKF_MODEL_FLOATING_BASE);
    let mut config = unsafe_default_config();
    config.marker_std = 0.001;
    let mut f = null_mut();
    assert_eq!(lgekf_create(chain.handle, &config, &mut f), LGEKF_OK);
    // 300 in the fuzz sequence, 4 of them with a NULL filter.
    for _ in 0..296 {
        assert_eq!(lgekf_predict(f, 0.1), LGEKF_OK, "{}", last_error());
    }
    let (g, a) = ([0.1, -0.2, 0.05], [0.3, 0.1, 9.81]);
    assert_eq!(
        lgekf_update_imu(f, g.as_ptr(), 3, a.as_ptr(), 3, null_mut()),
        LGEKF_OK
    );
    assert_eq!(lgekf_predict(f, 0.01), LGEKF_OK);
    let z = [
        0.20460343653816032,
        -1.4041980296126513,
        -1.9223577647078363,
        0.004954113404149965,
        -1.374682448244599,
        -2.017891527000063,
        0.10469371979804191,
        -1.3398217992056443,
        -1.7963094450797186,
        0.15626684320962045,
        -1.4240053014949003,
        -2.232469114026521,
        0.10664335384912038,
        -1.3762299759558672,
        -2.3330776719352624,
        0.1744568249692927,
        -1.428961492983308,
        -2.6276563905226893,
        0.08539741202364834,
        -1.3892142136921486,
        -2.53531965317072,
        0.16642972854018667,
        -1.4221186939679828,
        -2.8788947583418616,
    ];
    let before = snapshot(f, &chain);
    let s = lgekf_update_markers(f, z.as_ptr(), z.len(), null_mut());
    let message = last_error();
    let after = snapshot(f, &chain);
    println!("update after the coast: {s:?} {message}");
    match s {
        LGEKF_OK => healthy(&after, &chain).unwrap(),
        _ => assert!(after == before, "{s:?} changed the filter"),
    }
    let zero = &chain.zero_frame;
    assert_eq!(
        lgekf_initialize_from_markers(f, zero.as_ptr(), zero.len()),
        LGEKF_OK
    );
    assert_eq!(lgekf_predict(f, 0.01), LGEKF_OK);
    assert_eq!(
        lgekf_update_markers(f, zero.as_ptr(), zero.len(), null_mut()),
        LGEKF_OK
    );
    healthy(&snapshot(f, &chain), &chain).unwrap();
    lgekf_destroy(f);
    lgekf_model_destroy(chain.handle);
}
