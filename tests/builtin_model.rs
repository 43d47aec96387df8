//! The built-in full-body model (`lgekf_core::model::builtin`): it loads, has the documented joints,
//! markers and IMUs, its marker set observes every dof (zero pose and random poses, no marker on
//! a joint axis), its anatomy is plausible, and its Euler form predicts the same markers.

mod common;

use lgekf_core::analysis::observability;
use lgekf_core::lie::{Element, FactorKind, Vec3, SE3, SO3};
use lgekf_core::model::builtin::{self, CMU_MARKERS};
use lgekf_core::model::{EulerOrder, JointKind, Model};
use rand::Rng;

fn count(m: &Model, kind: &str) -> usize {
    m.joints.iter().filter(|j| j.kind.name() == kind).count()
}

/// A random configuration: uniform rotations for SO(3) joints (angles up to `max_angle`), hinge
/// angles in ±`max_angle`, the base anywhere within 2 m.
fn random_configuration(m: &Model, rng: &mut impl Rng, max_angle: f64) -> Vec<Element> {
    m.joints
        .iter()
        .map(|j| match j.kind.factor() {
            Some(FactorKind::SO3) => {
                let axis = Vec3::new(rng.gen(), rng.gen(), rng.gen()) - Vec3::repeat(0.5);
                let angle = rng.gen_range(-max_angle..max_angle);
                Element::SO3(SO3::exp(&(axis.normalize() * angle)))
            }
            Some(FactorKind::SE3) => {
                let axis = Vec3::new(rng.gen(), rng.gen(), rng.gen()) - Vec3::repeat(0.5);
                let angle = rng.gen_range(-3.1..3.1);
                let t = Vec3::new(rng.gen(), rng.gen(), rng.gen()) * 4.0 - Vec3::repeat(2.0);
                Element::SE3(SE3::new(SO3::exp(&(axis.normalize() * angle)), t))
            }
            Some(kind) => {
                let a = rng.gen_range(-max_angle..max_angle);
                Element::exp(kind, &[a])
            }
            None => Element::R(0.0),
        })
        .collect()
}

#[test]
fn loads_with_the_documented_structure() {
    let m = builtin::full_body();
    assert_eq!(m.name, "lgekf_fullbody");
    assert_eq!(m.links.len(), 16, "world + 15 segments");
    assert_eq!(m.joints.len(), 15);
    assert_eq!(m.dof, 32, "6 + 6·3 + 8·1");
    assert_eq!(count(&m, "floating"), 1);
    assert_eq!(count(&m, "spherical"), 6);
    assert_eq!(count(&m, "revolute"), 8);
    assert!(matches!(m.joints[0].kind, JointKind::Floating));
    assert_eq!(m.joints[0].name, "pelvis");
    for name in [
        "lumbar",
        "neck",
        "shoulder_l",
        "shoulder_r",
        "hip_l",
        "hip_r",
    ] {
        let j = &m.joints[m.joint_index(name).unwrap()];
        assert!(matches!(j.kind, JointKind::Spherical), "{name}");
    }
    for name in [
        "elbow_l", "elbow_r", "wrist_l", "wrist_r", "knee_l", "knee_r", "ankle_l", "ankle_r",
    ] {
        let j = &m.joints[m.joint_index(name).unwrap()];
        assert!(matches!(j.kind, JointKind::Revolute { .. }), "{name}");
    }
    let names: Vec<&str> = m.markers.iter().map(|mk| mk.name.as_str()).collect();
    assert_eq!(names, CMU_MARKERS, "the CMU 41-marker set in CMU order");
    assert_eq!(m.imus.len(), 15, "one IMU per segment");
    for link in 1..m.links.len() {
        let on = m.imus.iter().filter(|i| i.link == link).count();
        assert_eq!(on, 1, "IMUs on {}", m.links[link].name);
    }
    // The skeleton alone, and the OpenSim layout on it.
    assert!(builtin::skeleton().markers.is_empty());
    let os = builtin::full_body_opensim();
    assert_eq!(os.markers.len(), 41);
    assert_eq!(os.imus.len(), 15);
    // Plug-in Gait: 39 markers and SACR; the lower-body set is pelvis and legs (5 + 2 × 6).
    let pig = builtin::skeleton()
        .with_layout(&builtin::pig_layout())
        .unwrap();
    assert_eq!(pig.markers.len(), 40);
    for name in [
        "LASI", "RASI", "LPSI", "RPSI", "SACR", "LTIB", "RTIB", "RBAK",
    ] {
        assert!(pig.marker_index(name).is_some(), "{name}");
    }
    let lower = builtin::pig_lower_layout();
    assert_eq!(lower.markers.len(), 17);
    assert!(lower
        .markers
        .iter()
        .all(|m| !m.link.contains("arm") && m.link != "torso"));
    // The embedded URDF is the file in assets/.
    let file = Model::from_urdf_file(
        concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/crates/core/assets/fullbody.urdf"
        ),
        &Default::default(),
    )
    .unwrap();
    assert_eq!(file.joints, builtin::skeleton().joints);
}

#[test]
fn anatomy_is_plausible_at_the_zero_pose() {
    let m = builtin::full_body();
    let mut q = m.zero_configuration();
    // Standing: the pelvis origin 1.00 m above the floor.
    q[0] = Element::SE3(SE3::new(SO3::identity(), Vec3::new(0.0, 0.0, 1.0)));
    let xyz = common::markers_at(&m, &q);
    let z = |name: &str| xyz[3 * m.marker_index(name).unwrap() + 2];
    for name in ["LFHD", "RFHD", "LBHD", "RBHD"] {
        assert!((1.6..1.72).contains(&z(name)), "{name} at {}", z(name));
    }
    for name in ["LHEE", "LTOE", "LMT5", "RHEE", "RTOE", "RMT5"] {
        assert!((0.0..0.06).contains(&z(name)), "{name} at {}", z(name));
    }
    assert!((1.4..1.5).contains(&z("LSHO")) && (1.45..1.6).contains(&z("C7")));
    assert!((0.95..1.1).contains(&z("LFWT")) && (0.4..0.6).contains(&z("LKNE")));
    // Left markers on +y, right on −y; front markers ahead of back ones.
    for (i, mk) in m.markers.iter().enumerate() {
        let y = xyz[3 * i + 1];
        if mk.name.starts_with('L') {
            assert!(y > 0.0, "{} y = {y}", mk.name);
        } else if mk.name.starts_with('R') && mk.name != "RBAC" {
            assert!(y < 0.0, "{} y = {y}", mk.name);
        }
    }
    let x = |name: &str| xyz[3 * m.marker_index(name).unwrap()];
    assert!(x("CLAV") > x("C7") && x("STRN") > x("T10") && x("LFWT") > x("LBWT"));
    assert!(x("LTOE") > x("LHEE") && x("LFHD") > x("LBHD"));
}

#[test]
fn the_cmu_set_observes_every_dof() {
    let m = builtin::full_body();
    let zero = observability(&m, &m.zero_configuration(), None);
    println!(
        "zero pose: rank {}/{}, σ_min {:.3e}, σ_max {:.3e}",
        zero.rank,
        zero.dof,
        zero.singular_values.last().unwrap(),
        zero.singular_values[0]
    );
    assert!(zero.is_full_rank(), "{:?}", zero.unobservable_joints);
    assert!(
        zero.markers_on_axes.is_empty(),
        "{:?}",
        zero.markers_on_axes
    );
    let mut rng = common::rng(6);
    let mut smin = f64::INFINITY;
    for _ in 0..50 {
        let q = random_configuration(&m, &mut rng, 2.0);
        let r = observability(&m, &q, None);
        assert!(r.is_full_rank(), "{:?}", r.unobservable_joints);
        assert!(r.markers_on_axes.is_empty(), "{:?}", r.markers_on_axes);
        smin = smin.min(*r.singular_values.last().unwrap());
    }
    println!("50 random poses: all rank 32/32, smallest σ_min {smin:.3e}");
    // The relative conditioning is far from the rank threshold (1e-9·σ_max).
    assert!(smin > 1e-3, "σ_min {smin}");
}

#[test]
fn the_opensim_set_sees_everything_but_the_wrists() {
    // The running set has no hand marker: only the two wrist hinges are unobservable.
    let m = builtin::full_body_opensim();
    let r = observability(&m, &m.zero_configuration(), None);
    println!("OpenSim set, zero pose: rank {}/{}", r.rank, r.dof);
    assert_eq!(r.rank, 30);
    let mut unobs = r.unobservable_joints.clone();
    unobs.sort();
    assert_eq!(unobs, ["wrist_l", "wrist_r"]);
    assert!(r.markers_on_axes.is_empty());
}

#[test]
fn euler_form_predicts_the_same_markers() {
    let lie = builtin::full_body();
    let euler = lie.euler(EulerOrder::XYZ);
    assert_eq!(euler.dof, lie.dof);
    assert_eq!(
        euler.joints.len(),
        15 + 5 + 6 * 2,
        "6 parts for the base, 3 per ball"
    );
    assert_eq!(euler.lie_joint_names, lie.lie_joint_names);
    let mut rng = common::rng(7);
    let mut worst: f64 = 0.0;
    for _ in 0..50 {
        let q = random_configuration(&lie, &mut rng, 3.0);
        let qe = lie.try_configuration_to_euler(&euler, &q).unwrap();
        let a = common::markers_at(&lie, &q);
        let b = common::markers_at(&euler, &qe);
        for (x, y) in a.iter().zip(&b) {
            worst = worst.max((x - y).abs());
        }
    }
    println!("Lie vs Euler XYZ markers: max difference {worst:.2e} m");
    assert!(worst < 1e-12, "{worst}");
    // The Euler form observes everything too, away from gimbal lock.
    let r = observability(&euler, &euler.zero_configuration(), None);
    assert!(r.is_full_rank());
}
