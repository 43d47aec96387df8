//! Observability of layouts with IMUs (gyroscope and accelerometer Lie derivatives, issue 20 item
//! 3): an IMU-only layout cannot see the whole-body heading and position (nor, at rest, the tilt,
//! the velocity and the twists about the vertical: rank 20/32 at rest, 28/32 in motion); markers
//! on the pelvis restore the whole body; the Lie-derivative test agrees with eq. (24) on markers.

mod common;

use lgekf_core::analysis::{
    observability, sensor_observability, ObservabilityOptions, ObservabilityReport,
};
use lgekf_core::lie::{Element, FactorKind, Vec3, SE3, SO3};
use lgekf_core::model::builtin;
use lgekf_core::model::{Model, SensorLayout};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

/// The built-in skeleton with its 15 IMUs and the markers named in `markers` only.
fn layout(markers: &[&str]) -> Model {
    let full = builtin::cmu_layout();
    let layout = SensorLayout {
        markers: full
            .markers
            .into_iter()
            .filter(|m| markers.contains(&m.name.as_str()))
            .collect(),
        imus: full.imus,
    };
    builtin::skeleton().with_layout(&layout).unwrap()
}

fn at_rest(m: &Model) -> ObservabilityReport {
    let z = vec![0.0; m.dof];
    let opts = ObservabilityOptions::default();
    sensor_observability(m, &m.zero_configuration(), &z, &z, None, None, &opts)
}

/// A random moving state: rotations up to 0.6 rad, rates and accelerations of order 1.
fn moving(m: &Model, seed: u64) -> (Vec<Element>, Vec<f64>, Vec<f64>) {
    let mut rng = StdRng::seed_from_u64(seed);
    let mut axis = || Vec3::new(rng.gen(), rng.gen(), rng.gen()) - Vec3::repeat(0.5);
    let q = m
        .joints
        .iter()
        .map(|j| match j.kind.factor() {
            Some(FactorKind::SO3) => Element::SO3(SO3::exp(&(axis().normalize() * 0.6))),
            Some(FactorKind::SE3) => {
                Element::SE3(SE3::new(SO3::exp(&(axis().normalize() * 2.0)), axis()))
            }
            Some(kind) => Element::exp(kind, &[0.3]),
            None => Element::R(0.0),
        })
        .collect();
    let mut rng = StdRng::seed_from_u64(seed + 1000);
    let omega = (0..m.dof).map(|_| rng.gen_range(-1.0..1.0)).collect();
    let alpha = (0..m.dof).map(|_| rng.gen_range(-2.0..2.0)).collect();
    (q, omega, alpha)
}

fn names(r: &ObservabilityReport) -> Vec<&str> {
    r.directions
        .iter()
        .map(|d| d.description.as_str())
        .collect()
}

#[test]
fn imu_only_at_rest_hides_the_whole_body_and_the_twists() {
    let m = layout(&[]);
    let r = at_rest(&m);
    let n = names(&r);
    assert!(n[0].starts_with("whole-body heading"), "{n:?}");
    assert!(n.iter().any(|d| d.starts_with("whole-body tilt")), "{n:?}");
    assert!(
        n.contains(&"whole-body position") && n.contains(&"whole-body velocity"),
        "{n:?}"
    );
    for j in [
        "lumbar",
        "neck",
        "shoulder_l",
        "shoulder_r",
        "hip_l",
        "hip_r",
    ] {
        let twist = format!("{j} twist (rotation about the vertical)");
        assert!(n.contains(&twist.as_str()), "{twist} missing from {n:?}");
    }
    // 32 − heading − 2 tilt − 3 position − 6 twists; the hinges are seen through gravity.
    assert_eq!((r.rank, r.dof), (20, 32), "{n:?}");
    assert_eq!(r.null_space.len(), 12);
    assert!(!r
        .unobservable_joints
        .iter()
        .any(|j| j.starts_with("knee") || j.starts_with("elbow")));
}

#[test]
fn imu_only_in_motion_still_hides_the_heading() {
    let m = layout(&[]);
    for seed in 0..3 {
        let (q, w, a) = moving(&m, seed);
        let r = sensor_observability(&m, &q, &w, &a, None, None, &ObservabilityOptions::default());
        let n = names(&r);
        assert!(n[0].starts_with("whole-body heading"), "seed {seed}: {n:?}");
        assert!(n.contains(&"whole-body position"), "seed {seed}: {n:?}");
        assert!(
            !n.iter().any(|d| d.contains(" twist")),
            "seed {seed}: {n:?}"
        );
        println!(
            "seed {seed}: rank {}/{}, state {}/{}: {n:?}",
            r.rank, r.dof, r.state_rank, r.state_dim
        );
    }
}

#[test]
fn markers_on_the_pelvis_show_the_whole_body() {
    let m = layout(&["LFWT", "RFWT", "LBWT", "RBWT"]);
    let r = at_rest(&m);
    let n = names(&r);
    assert!(!n.iter().any(|d| d.starts_with("whole-body")), "{n:?}");
    assert!(
        !r.unobservable_joints.contains(&"pelvis".to_string()),
        "{n:?}"
    );
    let (q, w, a) = moving(&m, 7);
    let r = sensor_observability(&m, &q, &w, &a, None, None, &ObservabilityOptions::default());
    assert!(
        r.directions.is_empty() && r.is_full_rank(),
        "{:?}",
        names(&r)
    );
    assert_eq!(r.state_rank, r.state_dim);
}

#[test]
fn markers_only_agrees_with_eq_24() {
    let m = builtin::full_body();
    let none = vec![false; m.imus.len()];
    let z = vec![0.0; m.dof];
    let opts = ObservabilityOptions::default();
    let r = sensor_observability(
        &m,
        &m.zero_configuration(),
        &z,
        &z,
        None,
        Some(&none),
        &opts,
    );
    let eq24 = observability(&m, &m.zero_configuration(), None);
    assert_eq!((r.rank, r.state_rank), (eq24.rank, 3 * eq24.rank));
    assert!(r.directions.is_empty() && eq24.directions.is_empty());
    // Only the thigh markers of the left leg: the knee and ankle below them are unseen.
    let keep: Vec<bool> = m
        .markers
        .iter()
        .map(|mk| {
            mk.name != "LKNE"
                && !mk.name.starts_with("LSHN")
                && mk.name != "LANK"
                && mk.name != "LHEE"
                && mk.name != "LTOE"
                && mk.name != "LMT5"
        })
        .collect();
    let r = sensor_observability(
        &m,
        &m.zero_configuration(),
        &z,
        &z,
        Some(&keep),
        Some(&none),
        &opts,
    );
    let eq24 = observability(&m, &m.zero_configuration(), Some(&keep));
    assert_eq!(r.rank, eq24.rank);
    assert_eq!(r.unobservable_joints, eq24.unobservable_joints);
    println!("{:?} / {:?}", names(&r), names(&eq24));
}

#[test]
fn the_euler_form_names_the_same_whole_body_directions() {
    let m = layout(&[]).euler(lgekf_core::model::EulerOrder::XYZ);
    let r = at_rest(&m);
    let n = names(&r);
    assert!(n[0].starts_with("whole-body heading"), "{n:?}");
    assert!(n.contains(&"whole-body position"), "{n:?}");
    assert_eq!((r.rank, r.dof), (20, 32), "{n:?}");
}
