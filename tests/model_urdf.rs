//! Loading the robotology human URDFs (Xsens-style, 48 and 66 dof), revolute-triple fusion, the
//! floating base, the Euler ↔ Lie round trips and sensor layouts.

mod common;

use std::collections::HashMap;

use lgekf_core::lie::{Element, Mat3, Vec3, SE3, SO2, SO3};
use lgekf_core::model::{
    EulerOrder, EulerSpec, JointKind, Model, Representation, SensorLayout, UrdfOptions,
};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

const URDF_48: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../shared/data/human_urdf_robotology/humanSubject01_48dof.urdf"
);
const URDF_66: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../shared/data/human_urdf_robotology/humanSubject01_66dof.urdf"
);

fn load(path: &str, fuse: bool, floating_base: bool) -> Model {
    Model::from_urdf_file(
        path,
        &UrdfOptions {
            fuse,
            floating_base,
        },
    )
    .unwrap_or_else(|e| panic!("{path}: {e}"))
}

fn count(m: &Model, kind: &str) -> usize {
    m.joints.iter().filter(|j| j.kind.name() == kind).count()
}

fn print_joints(title: &str, m: &Model) {
    println!(
        "{title}: {} joints, {} links, dof {}",
        m.joints.len(),
        m.links.len(),
        m.dof
    );
    for j in &m.joints {
        println!("  {:<24} {:<10} dof {}", j.name, j.kind.name(), j.dof());
    }
}

/// `world_T_link` for every link (independent of the kinematics module):
/// `parent_T_child = origin · motion(q) · post`.
fn link_poses(m: &Model, q: &[Element]) -> Vec<SE3> {
    let mut poses = vec![SE3::identity(); m.links.len()];
    for (j, e) in m.joints.iter().zip(q) {
        let motion = match (&j.kind, e) {
            (JointKind::Revolute { axis }, Element::SO2(r)) => {
                SE3::new(SO3::from_axis_angle(axis, r.angle()), Vec3::zeros())
            }
            (JointKind::Prismatic { axis }, Element::R(d)) => SE3::new(SO3::identity(), axis * *d),
            (JointKind::Spherical, Element::SO3(r)) => SE3::new(*r, Vec3::zeros()),
            (JointKind::Floating, Element::SE3(x)) => *x,
            (JointKind::Fixed, _) => SE3::identity(),
            (k, e) => panic!("joint {} ({}) got {e:?}", j.name, k.name()),
        };
        let post = SE3::new(SO3::from_matrix_unchecked(j.post), Vec3::zeros());
        poses[j.child] = poses[j.parent]
            .compose(&j.origin)
            .compose(&motion)
            .compose(&post);
    }
    poses
}

/// A configuration keyed by joint name.
fn by_joint_name<'a>(m: &'a Model, q: &[Element]) -> HashMap<&'a str, Element> {
    m.joints
        .iter()
        .zip(q)
        .map(|(j, q)| (j.name.as_str(), *q))
        .collect()
}

fn assert_pose_eq(a: &SE3, b: &SE3, tol: f64, what: &str) {
    let dr = (a.rot.matrix() - b.rot.matrix()).amax();
    let dt = (a.t - b.t).amax();
    assert!(
        dr < tol && dt < tol,
        "{what}: rotation error {dr:e}, translation error {dt:e}"
    );
}

fn random_rotation(rng: &mut StdRng) -> SO3 {
    let v = Vec3::new(
        rng.gen_range(-1.0..1.0),
        rng.gen_range(-1.0..1.0),
        rng.gen_range(-1.0..1.0),
    );
    SO3::exp(&(v * 2.5))
}

fn random_lie_configuration(m: &Model, rng: &mut StdRng) -> Vec<Element> {
    m.joints
        .iter()
        .map(|j| match j.kind {
            JointKind::Fixed => Element::R(0.0),
            JointKind::Revolute { .. } => Element::SO2(SO2::exp(rng.gen_range(-3.0..3.0))),
            JointKind::Prismatic { .. } => Element::R(rng.gen_range(-1.0..1.0)),
            JointKind::Spherical => Element::SO3(random_rotation(rng)),
            JointKind::Floating => Element::SE3(SE3::new(
                random_rotation(rng),
                Vec3::new(
                    rng.gen_range(-2.0..2.0),
                    rng.gen_range(-2.0..2.0),
                    rng.gen_range(0.0..2.0),
                ),
            )),
        })
        .collect()
}

fn models_equal(a: &Model, b: &Model) {
    assert_eq!(a.name, b.name);
    assert_eq!(a.representation, b.representation);
    assert_eq!(a.links, b.links);
    assert_eq!(a.joints.len(), b.joints.len());
    for (x, y) in a.joints.iter().zip(&b.joints) {
        assert_eq!(x.name, y.name);
        assert_eq!(x.kind, y.kind, "{}", x.name);
        assert_eq!(
            (x.parent, x.child, x.offset, x.lie_joint),
            (y.parent, y.child, y.offset, y.lie_joint)
        );
        assert_eq!(x.limits, y.limits, "{}", x.name);
        assert_eq!(x.euler, y.euler, "{}", x.name);
        assert_pose_eq(&x.origin, &y.origin, 1e-12, &x.name);
        assert!((x.post - y.post).amax() < 1e-12, "{}", x.name);
    }
    assert_eq!(a.markers, b.markers);
    assert_eq!(a.imus, b.imus);
    assert_eq!(a.dof, b.dof);
    assert_eq!(a.link_path, b.link_path);
    assert_eq!(a.lie_joint_names, b.lie_joint_names);
    assert_eq!(a.fused_links, b.fused_links);
}

#[test]
fn human_48dof_fused() {
    let Some(_) = common::shared_or_skip("data/human_urdf_robotology") else {
        return;
    };
    let m = load(URDF_48, true, false);
    print_joints("humanSubject01_48dof, fused", &m);
    assert_eq!(m.representation, Representation::Lie);
    assert_eq!(m.name, "XSensStyleModel_template");
    assert_eq!(m.links[0].name, "Pelvis");
    assert_eq!(m.joints.len(), 34);
    assert_eq!(m.dof, 48);
    assert_eq!(count(&m, "spherical"), 8);
    assert_eq!(count(&m, "revolute"), 24);
    assert_eq!(count(&m, "fixed"), 2);
    assert_eq!(m.links.len(), 51 - 16);
    assert_eq!(m.fused_links.len(), 16);
    for name in [
        "jT9T8",
        "jT1C7",
        "jRightShoulder",
        "jLeftShoulder",
        "jRightHip",
        "jLeftHip",
        "jRightAnkle",
        "jLeftAnkle",
    ] {
        let j = &m.joints[m.require_joint(name).unwrap()];
        assert_eq!(j.kind, JointKind::Spherical, "{name}");
        let spec = j.euler.as_ref().unwrap();
        assert_eq!(
            spec.names,
            [
                format!("{name}_rotx"),
                format!("{name}_roty"),
                format!("{name}_rotz")
            ]
        );
        assert_eq!(spec.axes, [Vec3::x(), Vec3::y(), Vec3::z()]);
        assert!(spec.limits.iter().all(|l| l.is_some()));
    }
    // Pairs and singles stay revolute.
    for name in [
        "jL5S1_rotx",
        "jL5S1_roty",
        "jRightElbow_roty",
        "jRightC7Shoulder_rotx",
        "jLeftBallFoot_roty",
    ] {
        assert!(
            matches!(
                m.joints[m.require_joint(name).unwrap()].kind,
                JointKind::Revolute { .. }
            ),
            "{name}"
        );
    }
    // 34 sensors → 17 IMUs, named by their link.
    assert_eq!(m.imus.len(), 17);
    for imu in &m.imus {
        assert_eq!(imu.name, m.links[imu.link].name);
    }
    let pelvis = &m.imus[m.imu_index("Pelvis").unwrap()];
    let expected = SE3::from_xyz_rpy(
        &[-0.056756, -5.6944e-06, 0.097055],
        &[-0.3247, 0.95826, 2.4984],
    );
    assert_pose_eq(&pelvis.link_T_sensor, &expected, 1e-15, "Pelvis IMU");
    // Invariants.
    for (i, j) in m.joints.iter().enumerate() {
        assert_eq!(j.child, i + 1);
        assert_eq!(m.links[j.child].parent_joint, Some(i));
        assert!(j.parent <= i);
        assert_eq!(j.lie_joint, (i, 0));
    }
    assert_eq!(m.lie_joint_names.len(), 34);
    let hand = m.require_link("RightHand").unwrap();
    let path: Vec<&str> = m.link_path[hand]
        .iter()
        .map(|&j| m.joints[j].name.as_str())
        .collect();
    assert_eq!(
        path,
        [
            "jL5S1_rotx",
            "jL5S1_roty",
            "jL4L3_rotx",
            "jL4L3_roty",
            "jL1T12_rotx",
            "jL1T12_roty",
            "jT9T8",
            "jRightC7Shoulder_rotx",
            "jRightShoulder",
            "jRightElbow_roty",
            "jRightElbow_rotz",
            "jRightWrist_rotx",
            "jRightWrist_rotz"
        ]
    );
}

#[test]
fn human_48dof_unfused() {
    let Some(_) = common::shared_or_skip("data/human_urdf_robotology") else {
        return;
    };
    let m = load(URDF_48, false, false);
    assert_eq!(m.joints.len(), 50);
    assert_eq!(m.links.len(), 51);
    assert_eq!(m.dof, 48);
    assert_eq!(count(&m, "revolute"), 48);
    assert_eq!(count(&m, "spherical"), 0);
    assert_eq!(m.imus.len(), 17);
    assert!(m.fused_links.is_empty());
    let j = &m.joints[m.require_joint("jRightShoulder_roty").unwrap()];
    let l = j.limits.unwrap();
    assert!(l.lower < 0.0 && l.upper > 0.0);
}

#[test]
fn human_66dof_fused_and_unfused() {
    let Some(_) = common::shared_or_skip("data/human_urdf_robotology") else {
        return;
    };
    let m = load(URDF_66, true, false);
    print_joints("humanSubject01_66dof, fused", &m);
    assert_eq!(m.joints.len(), 24);
    assert_eq!(m.dof, 66);
    assert_eq!(count(&m, "spherical"), 22);
    assert_eq!(count(&m, "revolute"), 0);
    assert_eq!(m.links.len(), 69 - 44);
    assert_eq!(m.imus.len(), 17);
    let u = load(URDF_66, false, false);
    assert_eq!(
        (u.joints.len(), u.dof, count(&u, "revolute"), u.links.len()),
        (68, 66, 66, 69)
    );
}

#[test]
fn floating_base() {
    let Some(_) = common::shared_or_skip("data/human_urdf_robotology") else {
        return;
    };
    let m = load(URDF_48, true, true);
    assert_eq!(m.links[0].name, "world");
    assert_eq!(m.joints[0].name, "world_to_Pelvis");
    assert_eq!(m.joints[0].kind, JointKind::Floating);
    assert_eq!(m.joints[0].offset, 0);
    assert_eq!(m.joints.len(), 35);
    assert_eq!(m.dof, 54);
    assert_eq!(m.imus.len(), 17);
    let u = load(URDF_48, false, true);
    assert_eq!((u.joints.len(), u.dof), (51, 54));

    let e = m.euler(EulerOrder::ZYX);
    assert_eq!(e.dof, 54);
    assert_eq!(count(&e, "prismatic"), 3);
    assert_eq!(count(&e, "revolute"), 51);
    assert_eq!(e.joints[0].name, "world_to_Pelvis_0");
    assert_eq!(e.joints[5].kind, JointKind::Revolute { axis: Vec3::x() });
    models_equal(&e.lie(), &m);
}

#[test]
fn euler_round_trip_48dof() {
    let Some(_) = common::shared_or_skip("data/human_urdf_robotology") else {
        return;
    };
    let m = load(URDF_48, true, false);
    let u = load(URDF_48, false, false);
    for order in EulerOrder::ALL {
        let e = m.euler(order);
        assert_eq!(e.representation, Representation::Euler);
        assert_eq!(e.dof, m.dof);
        assert_eq!(count(&e, "revolute"), 48);
        assert_eq!(count(&e, "spherical"), 0);
        assert_eq!(e.joints.len(), u.joints.len());
        // The expanded joints carry the URDF names, in URDF order.
        let names: Vec<&str> = e.joints.iter().map(|j| j.name.as_str()).collect();
        let urdf_names: Vec<&str> = u.joints.iter().map(|j| j.name.as_str()).collect();
        assert_eq!(names, urdf_names);
        assert_eq!(e.lie_joint_names, m.lie_joint_names);
        let shoulder = e.require_joint("jRightShoulder_roty").unwrap();
        assert_eq!(
            e.joints[shoulder].lie_joint,
            (m.require_joint("jRightShoulder").unwrap(), 1)
        );
        assert_eq!(
            e.link_index("jRightShoulder_link0")
                .map(|l| e.links[l].parent_joint),
            Some(Some(shoulder - 1))
        );
        models_equal(&e.lie(), &m);
        models_equal(&e.euler(order), &e);
        models_equal(&m.lie(), &m);
    }
}

#[test]
fn euler_expansion_without_spec_uses_order() {
    let Some(_) = common::shared_or_skip("data/human_urdf_robotology") else {
        return;
    };
    let mut m = load(URDF_66, true, false);
    let k = m.require_joint("jRightShoulder").unwrap();
    m.joints[k].euler = None;
    let m = Model::new(
        m.name.clone(),
        m.links.clone(),
        m.joints.clone(),
        vec![],
        m.imus.clone(),
        Representation::Lie,
    )
    .unwrap();
    let e = m.euler(EulerOrder::ZXY);
    let parts: Vec<_> = ["jRightShoulder_0", "jRightShoulder_1", "jRightShoulder_2"]
        .iter()
        .map(|n| e.joints[e.require_joint(n).unwrap()].kind.clone())
        .collect();
    assert_eq!(
        parts,
        [
            JointKind::Revolute { axis: Vec3::z() },
            JointKind::Revolute { axis: Vec3::x() },
            JointKind::Revolute { axis: Vec3::y() }
        ]
    );
    let back = e.lie();
    assert_eq!(back.joints[k].euler, None);
    assert_eq!(back.joints[k].name, "jRightShoulder");
    assert_eq!(e.euler(EulerOrder::XYZ).joints.len(), e.joints.len());
}

/// The fused model moves exactly like the URDF: same link poses for the same joint angles.
#[test]
fn fused_model_matches_urdf_kinematics() {
    let Some(_) = common::shared_or_skip("data/human_urdf_robotology") else {
        return;
    };
    let mut rng = StdRng::seed_from_u64(7);
    for (path, floating) in [(URDF_48, false), (URDF_66, false), (URDF_48, true)] {
        let u = load(path, false, floating);
        let m = load(path, true, floating);
        let e = m.euler(EulerOrder::XYZ);
        for _ in 0..5 {
            let q_u = random_lie_configuration(&u, &mut rng);
            let by_name = by_joint_name(&u, &q_u);
            let mut q_e = e.zero_configuration();
            for (j, q) in e.joints.iter().zip(q_e.iter_mut()) {
                if let Some(v) = by_name.get(j.name.as_str()) {
                    *q = *v;
                } else {
                    // The floating base of the URDF model stays floating; expanded here.
                    assert!(j.name.starts_with("world_to_"), "{}", j.name);
                }
            }
            if floating {
                let mut base = m.zero_configuration();
                base[0] = q_u[0];
                let q_base = m.try_configuration_to_euler(&e, &base).unwrap();
                q_e[..6].copy_from_slice(&q_base[..6]);
            }
            let q_m = e.configuration_to_lie(&m, &q_e);
            let (pu, pm, pe) = (
                link_poses(&u, &q_u),
                link_poses(&m, &q_m),
                link_poses(&e, &q_e),
            );
            for (i, l) in m.links.iter().enumerate() {
                let k = u.require_link(&l.name).unwrap();
                assert_pose_eq(&pm[i], &pu[k], 1e-9, &l.name);
                let k = e.require_link(&l.name).unwrap();
                assert_pose_eq(&pm[i], &pe[k], 1e-9, &l.name);
            }
        }
    }
}

#[test]
fn configuration_round_trip() {
    let Some(_) = common::shared_or_skip("data/human_urdf_robotology") else {
        return;
    };
    let mut rng = StdRng::seed_from_u64(11);
    let m = load(URDF_48, true, true);
    let e = m.euler(EulerOrder::YZX);
    for _ in 0..50 {
        let q = random_lie_configuration(&m, &mut rng);
        let q_e = m.try_configuration_to_euler(&e, &q).unwrap();
        let back = e.try_configuration_to_lie(&m, &q_e).unwrap();
        for ((a, b), j) in q.iter().zip(&back).zip(&m.joints) {
            match (a, b) {
                (Element::SO3(x), Element::SO3(y)) => {
                    assert!((x.matrix() - y.matrix()).amax() < 1e-9, "{}", j.name)
                }
                (Element::SE3(x), Element::SE3(y)) => assert_pose_eq(x, y, 1e-9, &j.name),
                (Element::SO2(x), Element::SO2(y)) => {
                    assert!((x.angle() - y.angle()).abs() < 1e-12)
                }
                (Element::R(x), Element::R(y)) => assert_eq!(x, y),
                _ => panic!("{}: {a:?} vs {b:?}", j.name),
            }
        }
        // Euler → Lie → Euler returns the same angles (within the principal ranges).
        let again = m.configuration_to_euler(&e, &back);
        for ((a, b), j) in q_e.iter().zip(&again).zip(&e.joints) {
            match (a, b) {
                (Element::SO2(x), Element::SO2(y)) => {
                    assert!((x.angle() - y.angle()).abs() < 1e-8, "{}", j.name)
                }
                (Element::R(x), Element::R(y)) => assert!((x - y).abs() < 1e-12),
                _ => panic!(),
            }
        }
    }
    // Mismatches are reported by the try_ forms and answered with the zero configuration.
    let q = m.zero_configuration();
    assert!(m.try_configuration_to_euler(&e, &q[1..]).is_err());
    assert!(e.try_configuration_to_lie(&m, &q).is_err());
    let u = load(URDF_48, false, false);
    assert!(m
        .try_configuration_to_euler(&u.euler(EulerOrder::XYZ), &q)
        .is_err());
    assert_eq!(m.configuration_to_euler(&e, &q[1..]).len(), e.joints.len());
}

fn orthonormal_axes(rng: &mut StdRng, left_handed: bool) -> Vec<Vec3> {
    let r = random_rotation(rng);
    let m: Mat3 = *r.matrix();
    let mut axes = vec![
        m.column(0).into_owned(),
        m.column(1).into_owned(),
        m.column(2).into_owned(),
    ];
    if left_handed {
        axes[2] = -axes[2];
    }
    axes
}

fn spec(axes: Vec<Vec3>) -> EulerSpec {
    EulerSpec {
        names: vec!["a".into(), "b".into(), "c".into()],
        limits: vec![None; 3],
        axes,
    }
}

#[test]
fn euler_spec_angle_round_trip() {
    let mut rng = StdRng::seed_from_u64(3);
    let mut specs: Vec<EulerSpec> = EulerOrder::ALL
        .iter()
        .map(|o| spec(o.axes().to_vec()))
        .collect();
    for k in 0..20 {
        specs.push(spec(orthonormal_axes(&mut rng, k % 2 == 1)));
    }
    for s in &specs {
        for _ in 0..200 {
            let q = [
                rng.gen_range(-3.1..3.1),
                rng.gen_range(-1.45..1.45),
                rng.gen_range(-3.1..3.1),
            ];
            let r = s.rotation_from_angles(&q);
            let p = s.angles_from_rotation(&r);
            for k in 0..3 {
                assert!(
                    (p[k] - q[k]).abs() < 1e-9,
                    "axes {:?}: {q:?} → {p:?}",
                    s.axes
                );
            }
        }
        // Gimbal lock: middle angle ±π/2; the returned angles have q2 = 0 and give the rotation.
        for sign in [1.0, -1.0] {
            for _ in 0..50 {
                let q = [
                    rng.gen_range(-3.1..3.1),
                    sign * std::f64::consts::FRAC_PI_2,
                    rng.gen_range(-3.1..3.1),
                ];
                let r = s.rotation_from_angles(&q);
                let p = s.angles_from_rotation(&r);
                assert_eq!(p[2], 0.0);
                assert!(
                    (s.rotation_from_angles(&p) - r).amax() < 1e-9,
                    "{q:?} → {p:?}"
                );
            }
        }
    }
    // The floating base decomposition uses its last three axes.
    let mut axes = vec![Vec3::x(), Vec3::y(), Vec3::z()];
    axes.extend(EulerOrder::ZYX.axes());
    let f = EulerSpec {
        names: (0..6).map(|k| k.to_string()).collect(),
        limits: vec![],
        axes,
    };
    let r = f.rotation_from_angles(&[0.3, -0.2, 0.1]);
    let expected = SO3::from_rpy(0.1, -0.2, 0.3);
    assert!((r - expected.matrix()).amax() < 1e-12);
    assert_eq!(f.translation_axes().len(), 3);
}

#[test]
fn layout_on_fused_model() {
    let Some(_) = common::shared_or_skip("data/human_urdf_robotology") else {
        return;
    };
    let json = r#"{
        "markers": [
            {"name": "RSHO", "link": "RightUpperArm", "position": [0.0, -0.02, 0.05]},
            {"name": "LSHO", "link": "LeftUpperArm", "position": [0.0, 0.02, 0.05]}
        ],
        "imus": [
            {"name": "wrist", "link": "RightForeArm", "position": [0.0, -0.2, 0.0], "rpy": [0.0, 0.0, 1.5707963267948966]},
            {"name": "chest", "link": "T8", "quaternion_wxyz": [2.0, 0.0, 0.0, 0.0]}
        ]
    }"#;
    let layout = SensorLayout::from_json_str(json).unwrap();
    assert_eq!(
        SensorLayout::from_json_str(&layout.to_json_string()).unwrap(),
        layout
    );
    let m = load(URDF_48, true, true).with_layout(&layout).unwrap();
    assert_eq!(m.markers.len(), 2);
    assert_eq!(m.imus.len(), 19);
    let r = &m.markers[m.marker_index("RSHO").unwrap()];
    assert_eq!(m.links[r.link].name, "RightUpperArm");
    assert_eq!(r.position, Vec3::new(0.0, -0.02, 0.05));
    let chest = &m.imus[m.imu_index("chest").unwrap()];
    assert!((chest.link_T_sensor.rot.matrix() - Mat3::identity()).amax() < 1e-15);
    // Works on the Euler form too, and survives the round trip.
    let e = load(URDF_48, true, false)
        .euler(EulerOrder::XYZ)
        .with_layout(&layout)
        .unwrap();
    assert_eq!(e.markers.len(), 2);
    assert_eq!(e.lie().markers.len(), 2);
    let empty = SensorLayout::from_json_str("{}").unwrap();
    assert_eq!(empty, SensorLayout::default());
}

#[test]
fn unpaired_sensor_and_options() {
    let urdf = r#"<robot name="r">
      <link name="a"/><link name="b"/>
      <joint name="j" type="continuous"><parent link="a"/><child link="b"/><axis xyz="0 0 2"/></joint>
      <sensor name="b_gyro" type="gyroscope"><parent link="b"/><origin xyz="0 0 1" rpy="0 0 0"/></sensor>
      <sensor name="b_accelerometer" type="accelerometer"><parent link="b"/><origin xyz="0 0 2" rpy="0 0 0"/></sensor>
      <sensor name="cam" type="camera"><parent link="b"/></sensor>
      <gazebo reference="b"><sensor name="g" type="imu"/></gazebo>
    </robot>"#;
    let m = Model::from_urdf_str(urdf, &UrdfOptions::default()).unwrap();
    let names: Vec<&str> = m.imus.iter().map(|i| i.name.as_str()).collect();
    assert_eq!(names, ["b_gyro", "b_accelerometer"]);
    assert_eq!(m.joints[0].kind, JointKind::Revolute { axis: Vec3::z() });
    assert_eq!(m.joints[0].limits, None);
    let d = UrdfOptions::default();
    assert!(d.fuse && !d.floating_base);
}

/// The defaults the URDF reader fills in: no `<origin>` is the identity, no `<axis>` is x, and
/// limits are kept only from a `<limit>` with `lower` or `upper` on a revolute/prismatic joint.
#[test]
fn urdf_defaults() {
    let urdf = r#"<?xml version="1.0"?>
    <!-- link geometry, dynamics, gazebo and transmission elements are skipped -->
    <robot name="r">
      <link name="a"><visual><origin xyz="not read"/></visual></link>
      <link name="b"/><link name="c"/><link name="d"/><link name="e"/>
      <joint name="rev" type="revolute"><parent link="a"/><child link="b"/>
        <limit upper="1" effort="1" velocity="1"/><dynamics damping="0.1"/></joint>
      <joint name="pri" type="prismatic"><origin rpy="0 0 1.5"/><parent link="b"/><child link="c"/>
        <axis xyz="0 0 -2"/><limit effort="1" velocity="1"/></joint>
      <joint name="con" type="continuous"><origin xyz="0 0 0.5"/><parent link="c"/><child link="d"/>
        <limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
      <joint name="fix" type="fixed"><parent link="d"/><child link="e"/></joint>
      <gazebo><joint name="ghost" type="hinge"/></gazebo>
      <transmission name="t"><joint name="rev"/></transmission>
    </robot>"#;
    let opts = UrdfOptions {
        fuse: false,
        ..UrdfOptions::default()
    };
    let m = Model::from_urdf_str(urdf, &opts).unwrap();
    assert_eq!(m.name, "r");
    let j: Vec<_> = m
        .joints
        .iter()
        .map(|j| (j.name.as_str(), &j.kind, j.limits))
        .collect();
    let limits = |lower, upper| Some(lgekf_core::model::Limits { lower, upper });
    assert_eq!(
        j,
        [
            (
                "rev",
                &JointKind::Revolute { axis: Vec3::x() },
                limits(0.0, 1.0)
            ),
            ("pri", &JointKind::Prismatic { axis: -Vec3::z() }, None),
            ("con", &JointKind::Revolute { axis: Vec3::x() }, None),
            ("fix", &JointKind::Fixed, None),
        ]
    );
    assert_eq!(m.joints[0].origin, SE3::identity());
    assert_eq!(
        m.joints[1].origin,
        SE3::from_xyz_rpy(&[0.0; 3], &[0.0, 0.0, 1.5])
    );
    assert_eq!(
        m.joints[2].origin,
        SE3::from_xyz_rpy(&[0.0, 0.0, 0.5], &[0.0; 3])
    );
}

#[test]
fn prismatic_root_chain_fuses_to_floating() {
    let mut urdf = String::from(r#"<robot name="r"><link name="w"/>"#);
    let kinds = [
        "prismatic",
        "prismatic",
        "prismatic",
        "revolute",
        "revolute",
        "revolute",
    ];
    let axes = ["1 0 0", "0 1 0", "0 0 1", "0 0 1", "0 1 0", "1 0 0"];
    let names = [
        "base_x",
        "base_y",
        "base_z",
        "base_yaw",
        "base_pitch",
        "base_roll",
    ];
    for k in 0..6 {
        urdf += &format!(
            r#"<link name="l{k}"/><joint name="{}" type="{}"><parent link="{}"/><child link="l{k}"/>
               <axis xyz="{}"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>"#,
            names[k],
            kinds[k],
            if k == 0 {
                "w".to_string()
            } else {
                format!("l{}", k - 1)
            },
            axes[k]
        );
    }
    urdf += r#"<link name="arm"/><joint name="elbow" type="revolute"><origin xyz="0 0 0.3"/><parent link="l5"/><child link="arm"/><axis xyz="0 1 0"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint></robot>"#;
    let m = Model::from_urdf_str(&urdf, &UrdfOptions::default()).unwrap();
    assert_eq!(m.joints.len(), 2);
    assert_eq!(m.joints[0].name, "base");
    assert_eq!(m.joints[0].kind, JointKind::Floating);
    assert_eq!(m.dof, 7);
    let spec = m.joints[0].euler.as_ref().unwrap();
    assert_eq!(spec.names, names);
    let e = m.euler(EulerOrder::XYZ);
    assert_eq!(e.joints.len(), 7);
    assert_eq!(e.joints[3].kind, JointKind::Revolute { axis: Vec3::z() });
    models_equal(&e.lie(), &m);
}

/// A revolute triple with rotated 2nd/3rd origins fuses into a spherical joint with the
/// rotations folded into its axes and `post`, and moves exactly like the URDF.
#[test]
fn fusion_folds_intermediate_rotations() {
    let urdf = r#"<robot name="r">
      <link name="base"/><link name="f1"/><link name="f2"/><link name="arm"/><link name="hand"/>
      <link name="g1"/><link name="g2"/><link name="leg"/>
      <link name="h1"/><link name="h2"/><link name="h3"/><link name="foot"/>
      <joint name="sh_a" type="revolute"><origin xyz="0.1 0.2 0.3" rpy="0.3 0.2 0.1"/>
        <parent link="base"/><child link="f1"/><axis xyz="2 0 0"/>
        <limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
      <joint name="sh_b" type="continuous"><origin rpy="0 0 1.5707963267948966"/>
        <parent link="f1"/><child link="f2"/><axis xyz="1 0 0"/></joint>
      <joint name="sh_c" type="revolute"><origin xyz="0 0 0" rpy="0 0 0.7"/>
        <parent link="f2"/><child link="arm"/><axis xyz="0 0 1"/>
        <limit lower="-2" upper="2" effort="1" velocity="1"/></joint>
      <joint name="wrist" type="revolute"><origin xyz="0 0 -0.3"/>
        <parent link="arm"/><child link="hand"/><axis xyz="0 1 0"/>
        <limit lower="-2" upper="2" effort="1" velocity="1"/></joint>
      <joint name="hip1" type="continuous"><parent link="base"/><child link="g1"/><axis xyz="1 0 0"/></joint>
      <joint name="hip2" type="continuous"><parent link="g1"/><child link="g2"/><axis xyz="0 1 0"/></joint>
      <joint name="hip3" type="continuous"><parent link="g2"/><child link="leg"/><axis xyz="1 0 0"/></joint>
      <joint name="k1" type="continuous"><origin xyz="0 0 -0.4"/><parent link="leg"/><child link="h1"/><axis xyz="1 0 0"/></joint>
      <joint name="k2" type="continuous"><parent link="h1"/><child link="h2"/><axis xyz="0 1 0"/></joint>
      <joint name="k3" type="continuous"><parent link="h2"/><child link="h3"/><axis xyz="0 0 1"/></joint>
      <joint name="k4" type="continuous"><parent link="h3"/><child link="foot"/><axis xyz="1 0 0"/></joint>
    </robot>"#;
    let u = Model::from_urdf_str(
        urdf,
        &UrdfOptions {
            fuse: false,
            floating_base: false,
        },
    )
    .unwrap();
    let m = Model::from_urdf_str(urdf, &UrdfOptions::default()).unwrap();
    print_joints("synthetic, fused", &m);
    let names: Vec<&str> = m.joints.iter().map(|j| j.name.as_str()).collect();
    // hip1-3 have parallel axes (x, y, x): not fused; k1..k3 fused, k4 stays.
    assert_eq!(names, ["sh", "wrist", "hip1", "hip2", "hip3", "k", "k4"]);
    let sh = &m.joints[0];
    assert_eq!(sh.kind, JointKind::Spherical);
    let spec = sh.euler.as_ref().unwrap();
    assert!((spec.axes[1] - Vec3::y()).amax() < 1e-15);
    assert_eq!(spec.limits[1], None);
    assert_eq!(spec.limits[2].map(|l| l.upper), Some(2.0));
    let post = SO3::from_rpy(0.0, 0.0, std::f64::consts::FRAC_PI_2 + 0.7);
    assert!((sh.post - post.matrix()).amax() < 1e-12);
    assert_eq!(sh.origin.t, Vec3::new(0.1, 0.2, 0.3));
    assert_eq!(
        m.fused_links
            .iter()
            .map(|f| f.link.as_str())
            .collect::<Vec<_>>(),
        ["f1", "f2", "h1", "h2"]
    );

    let e = m.euler(EulerOrder::XYZ);
    let mut rng = StdRng::seed_from_u64(5);
    for _ in 0..20 {
        let q_u = random_lie_configuration(&u, &mut rng);
        let by_name = by_joint_name(&u, &q_u);
        let q_e: Vec<Element> = e.joints.iter().map(|j| by_name[j.name.as_str()]).collect();
        let q_m = e.configuration_to_lie(&m, &q_e);
        let (pu, pm) = (link_poses(&u, &q_u), link_poses(&m, &q_m));
        for (i, l) in m.links.iter().enumerate() {
            assert_pose_eq(
                &pm[i],
                &pu[u.require_link(&l.name).unwrap()],
                1e-12,
                &l.name,
            );
        }
    }
    models_equal(&e.lie(), &m);
}
