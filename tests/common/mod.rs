//! Shared helpers of the integration tests: small models, noise, rotations.
#![allow(dead_code)]

use std::sync::Arc;

use lgekf_core::filter::{Filter, FilterConfig};
use lgekf_core::lie::{Element, Mat3, Vec3, SO3};
use lgekf_core::model::{Model, SensorLayout, UrdfOptions};
use rand::rngs::StdRng;
use rand::SeedableRng;
use rand_distr::{Distribution, Normal};

/// The workspace root (the folder with Cargo.lock), from any member's tests.
pub fn workspace_root() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .ancestors()
        .find(|p| p.join("Cargo.lock").exists())
        .expect("the workspace root")
        .to_path_buf()
}

/// Path of a file in ../shared/data (beside the checkout). Tests call [`shared_data_or_skip`]
/// first, so that a lone clone skips them instead of failing.
pub fn data_path(rel: &str) -> String {
    format!("{}/../shared/data/{rel}", workspace_root().display())
}

/// True on the CI machine (the environment variable `CI` is set, and not to `false` or `0`):
/// there a missing input of a test is a failure, never a skip, so CI runs every test.
pub fn on_ci() -> bool {
    std::env::var("CI").is_ok_and(|v| !v.is_empty() && v != "false" && v != "0")
}

/// `../shared/<rel>` beside the checkout (`rel` under `data/` or `peers/`), if it exists.
/// Otherwise prints `skipped: <test>: ../shared/<rel> missing` ([`skipped`]) and returns `None` (the
/// test then returns early: `let Some(p) = common::shared_or_skip("data/x") else { return };`),
/// or panics when [`on_ci`].
#[track_caller]
pub fn shared_or_skip(rel: &str) -> Option<std::path::PathBuf> {
    let path = workspace_root().join("../shared").join(rel);
    if path.exists() {
        return Some(path);
    }
    let caller = std::panic::Location::caller();
    let thread = std::thread::current();
    let test = match thread.name() {
        Some(name) if name != "main" => name.to_string(),
        _ => format!("{}:{}", caller.file(), caller.line()),
    };
    assert!(
        !on_ci(),
        "{test}: ../shared/{rel} missing ({}), and CI is set: on CI every test must run",
        path.display()
    );
    skipped(&format!("{test}: ../shared/{rel} missing"));
    None
}

/// Prints `skipped: <what>` to stderr past the test harness's output capture (which holds back
/// `eprintln!` of passing tests), so a plain `cargo test` lists every skip.
pub fn skipped(what: &str) {
    use std::io::Write;
    let _ = writeln!(std::io::stderr(), "skipped: {what}");
}

/// [`shared_or_skip`] for `../shared/data/<rel>` (the recordings and URDFs).
#[track_caller]
pub fn shared_data_or_skip(rel: &str) -> Option<std::path::PathBuf> {
    shared_or_skip(&format!("data/{rel}"))
}

/// A model from URDF text and a JSON sensor layout, with fusion on.
pub fn model_from(urdf: &str, layout_json: &str) -> Model {
    let model = Model::from_urdf_str(urdf, &UrdfOptions::default()).expect("urdf");
    let layout = SensorLayout::from_json_str(layout_json).expect("layout");
    model.with_layout(&layout).expect("layout applies")
}

/// One spherical joint with two markers (the gimbal-lock scenario of DESIGN §5.1).
pub fn gimbal_model() -> Model {
    let urdf = r#"<robot name="gimbal">
      <link name="base"/><link name="body"/>
      <joint name="ball" type="spherical"><origin xyz="0 0 0" rpy="0 0 0"/>
        <parent link="base"/><child link="body"/></joint>
    </robot>"#;
    let layout = r#"{"markers": [
        {"name": "m1", "link": "body", "position": [0.3, 0.0, 0.1]},
        {"name": "m2", "link": "body", "position": [0.0, 0.2, 0.25]}]}"#;
    model_from(urdf, layout)
}

/// Seeded random generator.
pub fn rng(seed: u64) -> StdRng {
    StdRng::seed_from_u64(seed)
}

/// Adds N(0, σ²) to every finite value.
pub fn add_noise(values: &mut [f64], sigma: f64, rng: &mut StdRng) {
    if sigma > 0.0 {
        let normal = Normal::new(0.0, sigma).unwrap();
        for v in values.iter_mut().filter(|v| v.is_finite()) {
            *v += normal.sample(rng);
        }
    }
}

/// Rotation about a world axis.
pub fn rot(axis: [f64; 3], angle: f64) -> Mat3 {
    *SO3::from_axis_angle(&Vec3::from(axis), angle).matrix()
}

/// Quintic 0 → 1 over τ ∈ [0, 1] with zero end velocity and acceleration.
pub fn quintic(tau: f64) -> f64 {
    let t = tau.clamp(0.0, 1.0);
    t * t * t * (10.0 - 15.0 * t + 6.0 * t * t)
}

/// Marker world positions of `model` at configuration `q`.
pub fn markers_at(model: &Model, q: &[Element]) -> Vec<f64> {
    let mut data = lgekf_core::kinematics::Data::new(model);
    lgekf_core::kinematics::forward_kinematics(model, &mut data, q);
    lgekf_core::kinematics::marker_positions(model, &mut data);
    data.marker_world
        .iter()
        .flat_map(|p| [p.x, p.y, p.z])
        .collect()
}

/// The filter's covariance read through `&Filter` ([`Filter::covariance_into`]).
#[allow(dead_code)]
pub fn covariance_of(f: &Filter) -> nalgebra::DMatrix<f64> {
    let n = f.state_dim();
    let mut out = nalgebra::DMatrix::zeros(n, n);
    f.covariance_into(out.as_mut_slice()).unwrap();
    out
}

/// A filter over a shared model.
pub fn filter(model: &Arc<Model>, config: FilterConfig) -> Filter {
    Filter::new(model.clone(), config).expect("filter")
}

/// Joint rotations of the Lie form from a filter.
pub fn rotations(f: &Filter) -> Vec<Mat3> {
    let mut out = vec![Mat3::identity(); f.model().lie_joint_names.len()];
    f.joint_rotations(&mut out).unwrap();
    out
}

/// A two-segment arm: shoulder SO(3), elbow SO(2) about y, upper arm and forearm 0.3 m, three
/// markers per segment.
pub fn arm_model() -> Model {
    let urdf = r#"<robot name="arm">
      <link name="torso"/><link name="upper"/><link name="fore"/>
      <joint name="shoulder" type="spherical"><origin xyz="0 0 0"/><parent link="torso"/><child link="upper"/></joint>
      <joint name="elbow" type="continuous"><origin xyz="0 0 -0.3"/><axis xyz="0 1 0"/><parent link="upper"/><child link="fore"/></joint>
    </robot>"#;
    let layout = r#"{"markers": [
        {"name": "u1", "link": "upper", "position": [0.04, 0.0, -0.05]},
        {"name": "u2", "link": "upper", "position": [0.0, 0.05, -0.15]},
        {"name": "u3", "link": "upper", "position": [-0.04, 0.0, -0.25]},
        {"name": "f1", "link": "fore", "position": [0.04, 0.0, -0.05]},
        {"name": "f2", "link": "fore", "position": [0.0, 0.04, -0.15]},
        {"name": "f3", "link": "fore", "position": [-0.03, 0.0, -0.28]}]}"#;
    model_from(urdf, layout)
}

/// Chi-square quantile (Wilson–Hilferty), for bounds on NEES; `z` is the normal quantile.
pub fn chi2_quantile(dof: f64, z: f64) -> f64 {
    let a = 2.0 / (9.0 * dof);
    dof * (1.0 - a + z * a.sqrt()).powi(3)
}

/// The 48-dof robotology human, fused, with a floating base, its 17 IMUs, and one marker per
/// link at each of `offsets` (link frame, m), named `<link>_<k>`.
/// Call [`shared_data_or_skip`] on `human_urdf_robotology` first.
pub fn human48_with_markers(offsets: &[[f64; 3]]) -> Model {
    let path = data_path("human_urdf_robotology/humanSubject01_48dof.urdf");
    let model = Model::from_urdf_file(
        &path,
        &UrdfOptions {
            floating_base: true,
            fuse: true,
        },
    )
    .unwrap();
    let mut markers = Vec::new();
    for l in model.links.iter().skip(1) {
        for (k, p) in offsets.iter().enumerate() {
            markers.push(format!(
                r#"{{"name": "{}_{k}", "link": "{}", "position": [{}, {}, {}]}}"#,
                l.name, l.name, p[0], p[1], p[2]
            ));
        }
    }
    let layout =
        SensorLayout::from_json_str(&format!(r#"{{"markers": [{}]}}"#, markers.join(","))).unwrap();
    model.with_layout(&layout).unwrap()
}

/// A CMU ASF skeleton driven by its AMC motion, as the Lie model with the CMU 41-marker set.
pub fn cmu_sequence(asf: &str, amc: &str) -> (lgekf_io::AmcMotion, Arc<Model>) {
    let skel = lgekf_io::read_asf(asf).unwrap();
    let motion = lgekf_io::read_amc(amc, &skel).unwrap();
    let layout = lgekf_io::cmu_marker_layout(&skel).unwrap();
    (
        motion,
        Arc::new(skel.lie_model().unwrap().with_layout(&layout).unwrap()),
    )
}
