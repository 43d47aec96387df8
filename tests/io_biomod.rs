//! biorbd `.bioMod` reading, on the real models in `../shared/peers/biorbd/models` (counts from
//! that folder's README.md / RESULTS.md and make_models.py) and on malformed input.
//!
//! pyomecaman*.bioMod and arm26.bioMod come from biorbd's test models (MIT).

use lgekf_core::kinematics::{forward_kinematics, marker_positions, Data};
use lgekf_core::lie::{Element, Vec3, SO2, SO3};
use lgekf_core::model::{JointKind, Model, Representation};
use lgekf_io::biomod::BioMod;
use lgekf_io::{read_biomod, read_biomod_str};

const MODELS: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/peers/biorbd/models");

fn load(name: &str) -> BioMod {
    read_biomod(format!("{MODELS}/{name}.bioMod")).unwrap_or_else(|e| panic!("{e}"))
}

/// (file, segments, dof, markers, IMUs, spherical joints, floating joints in the Lie form)
const COUNTS: [(&str, usize, usize, usize, usize, usize, usize); 6] = [
    ("arm26", 11, 2, 5, 0, 0, 0),
    ("arm7_3d", 4, 7, 16, 3, 1, 0),
    ("fullbody3d", 13, 34, 52, 13, 6, 1),
    ("pyomecaman", 11, 13, 97, 0, 0, 0),
    ("pyomecaman_withIMUs", 11, 13, 97, 4, 0, 0),
    ("quat_test", 1, 3, 4, 0, 1, 0),
];

#[test]
fn every_peer_model_loads_with_its_counts() {
    let mut seen = std::fs::read_dir(MODELS)
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.path().extension().is_some_and(|x| x == "bioMod"))
        .count();
    for (name, segments, dof, markers, imus, spherical, floating) in COUNTS {
        let b = load(name);
        assert_eq!(b.name, name);
        assert_eq!(b.segments.len(), segments, "{name}: segments");
        assert_eq!(b.dof(), dof, "{name}: dof");
        assert_eq!(b.markers.len(), markers, "{name}: markers");
        assert_eq!(b.imus.len(), imus, "{name}: IMUs");
        let euler = b.euler_model().unwrap_or_else(|e| panic!("{name}: {e}"));
        let lie = b.lie_model().unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(euler.representation, Representation::Euler);
        assert_eq!(euler.dof, dof, "{name}");
        assert_eq!(lie.dof, dof, "{name}");
        assert_eq!(euler.markers.len(), markers);
        assert_eq!(lie.markers.len(), markers);
        assert_eq!(lie.imus.len(), imus);
        let count = |k: &str| lie.joints.iter().filter(|j| j.kind.name() == k).count();
        assert_eq!(count("spherical"), spherical, "{name}: spherical");
        assert_eq!(count("floating"), floating, "{name}: floating");
        // Every segment is a link of both forms.
        for s in &b.segments {
            assert!(euler.link_index(&s.name).is_some());
            assert!(lie.link_index(&s.name).is_some());
        }
        seen -= 1;
    }
    assert_eq!(seen, 0, "a model in {MODELS} is not in COUNTS");
}

#[test]
fn fullbody3d_structure() {
    let b = load("fullbody3d");
    assert_eq!(b.version, 4);
    assert_eq!(b.gravity, Some(Vec3::new(0.0, 0.0, -9.81)));
    let euler = b.euler_model().unwrap();
    let names: Vec<&str> = euler.joints[..6].iter().map(|j| j.name.as_str()).collect();
    assert_eq!(
        names,
        [
            "Pelvis_TransX",
            "Pelvis_TransY",
            "Pelvis_TransZ",
            "Pelvis_RotX",
            "Pelvis_RotY",
            "Pelvis_RotZ"
        ]
    );
    let lie = b.lie_model().unwrap();
    let pelvis = &lie.joints[lie.joint_index("Pelvis").unwrap()];
    assert!(matches!(pelvis.kind, JointKind::Floating));
    assert!((pelvis.origin.t - Vec3::new(0.0, 0.0, 1.0)).norm() < 1e-12);
    for s in [
        "Thorax",
        "Head",
        "RUpperArm",
        "LUpperArm",
        "RThigh",
        "LThigh",
    ] {
        assert!(
            matches!(
                lie.joints[lie.joint_index(s).unwrap()].kind,
                JointKind::Spherical
            ),
            "{s}"
        );
    }
    // Knees are single revolute joints, elbows two.
    assert!(lie.joint_index("RShank_RotX").is_some());
    assert!(
        lie.joint_index("RForearm_RotX").is_some() && lie.joint_index("RForearm_RotZ").is_some()
    );
    let imu = &lie.imus[lie.imu_index("RThigh_imu").unwrap()];
    assert_eq!(lie.links[imu.link].name, "RThigh");
    assert!((imu.link_T_sensor.t - Vec3::new(0.028, -0.028, -0.21)).norm() < 1e-12);
}

fn marker_world(model: &Model, q: &[Element]) -> Vec<Vec3> {
    let mut d = Data::new(model);
    forward_kinematics(model, &mut d, q);
    marker_positions(model, &mut d);
    d.marker_world.clone()
}

/// At the zero pose the markers are where make_models.py put them: the segment offsets summed
/// plus the marker's position (the fullbody3d model stands with the pelvis at 1 m).
#[test]
fn fullbody3d_markers_at_zero_pose() {
    let b = load("fullbody3d");
    let model = b.euler_model().unwrap();
    let p = marker_world(&model, &model.zero_configuration());
    let at = |n: &str| p[model.marker_index(n).unwrap()];
    assert!((at("Pelvis_m1") - Vec3::new(0.04, 0.0, 1.0375)).norm() < 1e-12);
    // Head: pelvis 1.0 + thorax 0.12 + head 0.50, marker m4 at (0.028, -0.028, 0.22).
    assert!((at("Head_m4") - Vec3::new(0.028, -0.028, 1.84)).norm() < 1e-12);
    // Right foot: 1.0 − 0.05 − 0.42 − 0.42 = 0.11 m, marker m3 at (−0.04, 0.15, 0).
    assert!((at("RFoot_m3") - Vec3::new(0.09 - 0.04, 0.15, 0.11)).norm() < 1e-12);
    // Every marker of a standing human between the floor and 2 m.
    for (i, x) in p.iter().enumerate() {
        assert!(x.z > 0.0 && x.z < 2.0, "{} at {x:?}", model.markers[i].name);
    }
}

/// pyomecaman (biorbd's test model, RT matrices): markers at the zero pose within a human's
/// reach of the pelvis, and the real RT offsets composed (the hand is below the shoulder).
#[test]
fn pyomecaman_markers_at_zero_pose_are_plausible() {
    let b = load("pyomecaman_withIMUs");
    let model = b.lie_model().unwrap();
    let p = marker_world(&model, &model.zero_configuration());
    for (i, x) in p.iter().enumerate() {
        assert!(x.norm() < 1.5, "{} at {x:?}", model.markers[i].name);
    }
    let bras = model.link_index("BrasD").unwrap();
    assert_eq!(model.links[bras].name, "BrasD");
    let imu = &model.imus[model.imu_index("rightHand").unwrap()];
    assert_eq!(model.links[imu.link].name, "BrasD");
    // rt 0.1 0.1 0.1 xyz: R = Rx(0.1)·Ry(0.1)·Rz(0.1).
    let r = SO3::from_axis_angle(&Vec3::x(), 0.1).matrix()
        * SO3::from_axis_angle(&Vec3::y(), 0.1).matrix()
        * SO3::from_axis_angle(&Vec3::z(), 0.1).matrix();
    assert!((imu.link_T_sensor.rotation() - r).amax() < 1e-12);
    // pyomecaman (without IMUs) has ranges. Pelvis: translations yz, rotations x with ranges
    // −10..10, −10..10, −π..π; the thigh −π/12..π/2+π/3.
    let euler = load("pyomecaman").euler_model().unwrap();
    let rot = &euler.joints[euler.joint_index("Pelvis_RotX").unwrap()];
    let lim = rot.limits.unwrap();
    assert!((lim.upper - std::f64::consts::PI).abs() < 1e-12 && lim.lower == -lim.upper);
    let ty = euler.joints[euler.joint_index("Pelvis_TransY").unwrap()]
        .limits
        .unwrap();
    assert_eq!((ty.lower, ty.upper), (-10.0, 10.0));
    let thigh = &euler.joints[euler.joint_index("CuisseD_RotX").unwrap()];
    let lim = thigh.limits.unwrap();
    assert!((lim.lower + std::f64::consts::PI / 12.0).abs() < 1e-12);
    assert!((lim.upper - (std::f64::consts::FRAC_PI_2 + std::f64::consts::PI / 3.0)).abs() < 1e-12);
}

/// arm26 (OpenSim-converted, 4×4 RT matrices with rotations between intermediate segments):
/// the Euler and Lie forms agree and the elbow moves the hand marker but not the humerus's.
#[test]
fn arm26_kinematics() {
    let b = load("arm26");
    let model = b.euler_model().unwrap();
    assert_eq!(model.dof, 2);
    let zero = marker_world(&model, &model.zero_configuration());
    let mut q = model.zero_configuration();
    let elbow = model
        .joint_index("r_ulna_radius_hand_rotation1_RotZ")
        .unwrap();
    q[elbow] = Element::SO2(SO2::exp(1.0));
    let bent = marker_world(&model, &q);
    let i = model.marker_index("r_radius_styloid").unwrap();
    let j = model.marker_index("r_humerus_epicondyle").unwrap();
    assert!((bent[i] - zero[i]).norm() > 0.1);
    assert!((bent[j] - zero[j]).norm() < 1e-12);
    // The hand hangs below the shoulder at the zero pose.
    let acromion = zero[model.marker_index("r_acromion").unwrap()];
    assert!(
        zero[i].y < acromion.y - 0.3,
        "{:?} vs {acromion:?}",
        zero[i]
    );
}

/// Euler and Lie forms place every marker identically at random poses.
#[test]
fn euler_and_lie_forms_agree() {
    for (name, ..) in COUNTS {
        let b = load(name);
        let euler = b.euler_model().unwrap();
        let lie = b.lie_model().unwrap();
        for seed in 0..5u32 {
            let mut k = 0u32;
            let mut next = || {
                k += 1;
                (((seed * 7919 + k * 104_729) % 2000) as f64 / 1000.0 - 1.0) * 1.2
            };
            let qe: Vec<Element> = euler
                .joints
                .iter()
                .map(|j| match j.kind {
                    JointKind::Revolute { .. } => Element::SO2(SO2::exp(next())),
                    JointKind::Prismatic { .. } => Element::R(next() * 0.2),
                    _ => Element::R(0.0),
                })
                .collect();
            let ql = euler.configuration_to_lie(&lie, &qe);
            let pe = marker_world(&euler, &qe);
            let pl = marker_world(&lie, &ql);
            for (a, b) in pe.iter().zip(&pl) {
                assert!((a - b).norm() < 1e-9, "{name}: {a:?} vs {b:?}");
            }
        }
    }
}

// ---------------------------------------------------------------- syntax

#[test]
fn variables_expressions_comments_and_skipped_blocks() {
    let text = r#"version 4
        /* a block
           comment */
        variables
            $len 0.3
            $half $len/2
        endvariables
        musclegroup g
            OriginParent root
            InsertionParent Arm
        endmusclegroup
        segment Arm // the arm
            RT -pi/2 0 0 xyz 0 0 $len
            rotations zyx
            ranges -pi pi  -(pi/2) pi/2  -1e-1 2.5e+0
            mesh 0 0 0
            meshfile arm.vtp
            somethingunknown
        endsegment
        marker tip
            parent Arm
            position 0 0 -$half*2
            technical 0
        endmarker
        marker floor
            position 1 2 3
        endmarker
    "#;
    let b = read_biomod_str(text).unwrap();
    assert_eq!(b.name, "biomod");
    let s = &b.segments[0];
    assert!((s.rt.t.z - 0.3).abs() < 1e-15);
    let rx = SO3::from_axis_angle(&Vec3::x(), -std::f64::consts::FRAC_PI_2);
    assert!((s.rt.rotation() - rx.matrix()).amax() < 1e-15);
    assert_eq!(s.rotations, "zyx");
    assert!((s.ranges[2].lower + 0.1).abs() < 1e-15 && s.ranges[2].upper == 2.5);
    assert!((b.markers[0].position.z + 0.3).abs() < 1e-15);
    assert!(!b.markers[0].technical);
    assert_eq!(b.markers[1].parent, None);
    let lie = b.lie_model().unwrap();
    assert!(matches!(lie.joints[0].kind, JointKind::Spherical));
    // The euler decomposition keeps biorbd's order: R = Rz·Ry·Rx.
    let spec = lie.joints[0].euler.as_ref().unwrap();
    assert_eq!(spec.names, ["Arm_RotZ", "Arm_RotY", "Arm_RotX"]);
    assert_eq!(lie.links[lie.markers[1].link].name, "root");
}

#[test]
fn malformed_biomod_is_an_error() {
    let good = std::fs::read_to_string(format!("{MODELS}/fullbody3d.bioMod")).unwrap();
    assert!(read_biomod_str(&good).is_ok());
    // Truncations anywhere inside a block.
    for frac in [0.05, 0.2, 0.5, 0.8, 0.995] {
        let mut cut = (good.len() as f64 * frac) as usize;
        while !good.is_char_boundary(cut) {
            cut += 1;
        }
        assert!(read_biomod_str(&good[..cut]).is_err(), "cut at {cut}");
    }
    let cases = [
        ("version 4", "version 7"),
        ("version 4", "segments 4"),
        ("parent Pelvis", "parent Nowhere"),
        ("rotations xyz", "rotations xyw"),
        ("translations xyz", "translations xxz"),
        (
            "rt 0 0 0 xyz 0.0000 0.0000 1.0000",
            "rt 0 0 0 xyz 0.0000 abc 1.0000",
        ),
        (
            "rt 0 0 0 xyz 0.0000 0.0000 1.0000",
            "rt 0 0 0 0 0.0000 0.0000 1.0000",
        ),
        (
            "position 0.0400 0.0000 0.0375",
            "position 0.0400 0.0000 pi/",
        ),
        ("endsegment", ""),
        ("endmarker", ""),
        ("segment Thorax", "segment Pelvis"),
    ];
    for (from, to) in cases {
        let bad = good.replacen(from, to, 1);
        assert_ne!(bad, good, "{from}");
        match read_biomod_str(&bad) {
            Ok(_) => panic!("accepted: {from} → {to}"),
            Err(e) => {
                assert!(e.location().is_some(), "{e}");
                eprintln!("{e}");
            }
        }
    }
    // A matrix RT that is not a rotation, and one whose last row is wrong.
    let m = |rows: &str| format!("version 4\nsegment S\n RTinMatrix 1\n RT {rows}\nendsegment\n");
    assert!(read_biomod_str(&m("1 0 0 0  0 1 0 0  0 0 1 0  0 0 0 1")).is_ok());
    assert!(read_biomod_str(&m("2 0 0 0  0 1 0 0  0 0 1 0  0 0 0 1")).is_err());
    assert!(read_biomod_str(&m("1 0 0 0  0 1 0 0  0 0 -1 0  0 0 0 1")).is_err());
    assert!(read_biomod_str(&m("1 0 0 0  0 1 0 0  0 0 1 0  0 0 1 1")).is_err());
    assert!(read_biomod_str(&m("1 0 0 0  0 1 0 0  0 0 1 0")).is_err());
    // Ranges that do not match the dofs, or inverted.
    let r = |ranges: &str| {
        format!("version 4\nsegment S\n rotations xy\n ranges {ranges}\nendsegment\n")
    };
    assert!(read_biomod_str(&r("-1 1 -1 1")).is_ok());
    assert!(read_biomod_str(&r("-1 1")).is_err());
    assert!(read_biomod_str(&r("1 -1 -1 1")).is_err());
    // Unknown variable, unterminated comment, empty input, IMU from markers, missing file.
    assert!(
        read_biomod_str("version 4\nsegment S\n RT 0 0 0 xyz 0 0 $nope\nendsegment\n").is_err()
    );
    assert!(read_biomod_str("version 4\n/* never closed\n").is_err());
    assert!(read_biomod_str("").is_err());
    assert!(read_biomod_str("version 4\nimu I\n fromMarkers\nendimu\n").is_err());
    assert!(read_biomod(format!("{MODELS}/missing.bioMod")).is_err());
    // Deeply nested parentheses are an error, not a stack overflow.
    let deep = format!(
        "version 4\ngravity {}1{} 0 0\n",
        "(".repeat(10_000),
        ")".repeat(10_000)
    );
    assert!(read_biomod_str(&deep).is_err());
}
