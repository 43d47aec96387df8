//! Every malformed input is an error whose message names the problem and the element.

mod common;

use lgekf_core::lie::{Mat3, Vec3, SE3};
use lgekf_core::model::{
    ImuSpec, Joint, JointKind, Link, MarkerSpec, Model, ModelError, Representation, SensorLayout,
    UrdfOptions,
};

const URDF_48: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../shared/data/human_urdf_robotology/humanSubject01_48dof.urdf"
);

/// A two-joint chain `a → b → c` with the given joint bodies.
fn chain(j1: &str, j2: &str, extra: &str) -> String {
    format!(
        r#"<robot name="r">
          <link name="a"/><link name="b"/><link name="c"/>
          <joint name="j1" type="revolute">{j1}<limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
          <joint name="j2" type="revolute">{j2}<limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
          {extra}
        </robot>"#
    )
}

const J1: &str = r#"<parent link="a"/><child link="b"/><axis xyz="1 0 0"/>"#;
const J2: &str = r#"<parent link="b"/><child link="c"/><axis xyz="0 1 0"/>"#;

fn load_err(text: &str) -> ModelError {
    match Model::from_urdf_str(text, &UrdfOptions::default()) {
        Ok(m) => panic!(
            "expected an error, got a model with {} joints",
            m.joints.len()
        ),
        Err(e) => {
            println!("{e}");
            e
        }
    }
}

fn contains_all(e: &ModelError, words: &[&str]) {
    let msg = e.to_string();
    for w in words {
        assert!(
            msg.contains(w),
            "message \"{msg}\" does not mention \"{w}\""
        );
    }
}

#[test]
fn valid_chain_loads() {
    let m = Model::from_urdf_str(&chain(J1, J2, ""), &UrdfOptions::default()).unwrap();
    assert_eq!(m.joints.len(), 2);
}

#[test]
fn malformed_xml() {
    let e = load_err(r#"<robot name="r"><link name="a"></robot>"#);
    assert!(matches!(e, ModelError::Xml { .. }), "{e:?}");
    contains_all(&e, &["malformed XML"]);
}

#[test]
fn root_must_be_one_robot() {
    for (text, words) in [
        ("", &["no <robot> element"][..]),
        (
            r#"<model name="r"><link name="a"/></model>"#,
            &["root element is <model>"],
        ),
        (
            r#"<robot name="r"><link name="a"/></robot><robot/>"#,
            &["second root element"],
        ),
        (
            r#"<robot name="r"><link name="a"/></robot>junk"#,
            &["text outside the <robot>"],
        ),
    ] {
        let e = load_err(text);
        assert!(matches!(e, ModelError::Xml { .. }), "{e:?}");
        contains_all(&e, words);
    }
}

#[test]
fn missing_required_attribute_or_element() {
    let joint =
        |body: &str| format!(r#"<robot name="r"><link name="a"/><link name="b"/>{body}</robot>"#);
    let pc = r#"<parent link="a"/><child link="b"/>"#;
    for (text, words) in [
        (
            joint(&format!(r#"<joint type="fixed">{pc}</joint>"#)),
            &["<joint> at byte 48", "no 'name' attribute"][..],
        ),
        (
            joint(&format!(r#"<joint name="j">{pc}</joint>"#)),
            &["joint 'j'", "no 'type' attribute"],
        ),
        (
            joint(r#"<joint name="j" type="fixed"><child link="b"/></joint>"#),
            &["joint 'j'", "no <parent link="],
        ),
        (
            joint(r#"<joint name="j" type="fixed"><parent link="a"/></joint>"#),
            &["joint 'j'", "no <child link="],
        ),
        (
            joint(r#"<joint name="j" type="fixed"><parent/><child link="b"/></joint>"#),
            &["<parent> of joint 'j'", "no 'link' attribute"],
        ),
        (
            joint(&format!(
                r#"<joint name="j" type="revolute">{pc}<axis/></joint>"#
            )),
            &["<axis> of joint 'j'", "no 'xyz' attribute"],
        ),
        (
            joint(&format!(
                r#"<joint name="j" type="fixed">{pc}<origin/><origin/></joint>"#
            )),
            &["joint 'j'", "more than one <origin>"],
        ),
        (
            r#"<robot name="r"><link/></robot>"#.to_string(),
            &["<link> at byte 16", "no 'name' attribute"],
        ),
    ] {
        let e = load_err(&text);
        assert!(matches!(e, ModelError::Xml { .. }), "{e:?}");
        contains_all(&e, words);
    }
}

#[test]
fn unknown_joint_type() {
    let e = load_err(&chain(J1, J2, "").replacen(r#"type="revolute""#, r#"type="hinge""#, 1));
    assert!(matches!(e, ModelError::UnsupportedJoint { .. }), "{e:?}");
    contains_all(&e, &["j1", "unsupported joint type", "hinge"]);
}

#[test]
fn missing_parent_link() {
    let e = load_err(&chain(
        r#"<parent link="nope"/><child link="b"/><axis xyz="1 0 0"/>"#,
        J2,
        "",
    ));
    assert!(matches!(e, ModelError::MissingParentLink { .. }), "{e:?}");
    contains_all(&e, &["j1", "parent link", "nope"]);
}

#[test]
fn missing_child_link() {
    let e = load_err(&chain(
        J1,
        r#"<parent link="b"/><child link="nope"/><axis xyz="0 1 0"/>"#,
        "",
    ));
    assert!(matches!(e, ModelError::MissingChildLink { .. }), "{e:?}");
    contains_all(&e, &["j2", "child link", "nope"]);
}

#[test]
fn cycle() {
    // a → b → c → b would give b two parents; a true cycle: b → c → b with a alone is two
    // roots, so close the loop at the root: a → b → c → a.
    let e = load_err(&chain(
        J1,
        J2,
        r#"<joint name="j3" type="fixed"><parent link="c"/><child link="a"/></joint>"#,
    ));
    assert!(matches!(e, ModelError::Cycle { .. }), "{e:?}");
    contains_all(&e, &["cycle", "'a'", "'b'", "'c'"]);
}

#[test]
fn cycle_below_a_root() {
    let text = r#"<robot name="r">
      <link name="a"/><link name="b"/><link name="c"/><link name="d"/>
      <joint name="j1" type="fixed"><parent link="a"/><child link="b"/></joint>
      <joint name="j2" type="fixed"><parent link="c"/><child link="d"/></joint>
      <joint name="j3" type="fixed"><parent link="d"/><child link="c"/></joint>
    </robot>"#;
    let e = load_err(text);
    assert!(matches!(e, ModelError::Cycle { .. }), "{e:?}");
    contains_all(&e, &["cycle", "'c'", "'d'"]);
}

#[test]
fn two_roots() {
    let e = load_err(&chain(
        J1,
        r#"<parent link="x"/><child link="c"/><axis xyz="0 1 0"/>"#,
        r#"<link name="x"/>"#,
    ));
    assert!(matches!(e, ModelError::MultipleRoots { .. }), "{e:?}");
    contains_all(&e, &["2 roots", "'a'", "'x'"]);
}

#[test]
fn link_with_two_parents() {
    let e = load_err(&chain(
        J1,
        J2,
        r#"<joint name="j3" type="fixed"><parent link="a"/><child link="c"/></joint>"#,
    ));
    assert!(matches!(e, ModelError::MultipleParents { .. }), "{e:?}");
    contains_all(&e, &["'c'", "'j2'", "'j3'"]);
}

#[test]
fn sensor_on_unknown_link() {
    let e = load_err(&chain(
        J1,
        J2,
        r#"<sensor name="s_gyro" type="gyroscope"><parent link="ghost"/><origin xyz="0 0 0" rpy="0 0 0"/></sensor>"#,
    ));
    assert!(matches!(e, ModelError::UnknownSensorLink { .. }), "{e:?}");
    contains_all(&e, &["s_gyro", "unknown link", "ghost"]);
}

#[test]
fn sensor_without_parent() {
    let e = load_err(&chain(
        J1,
        J2,
        r#"<sensor name="s_acc" type="accelerometer"/>"#,
    ));
    assert!(matches!(e, ModelError::InvalidSensor { .. }), "{e:?}");
    contains_all(&e, &["s_acc", "parent"]);
}

#[test]
fn zero_axis() {
    let e = load_err(&chain(
        J1,
        r#"<parent link="b"/><child link="c"/><axis xyz="0 0 0"/>"#,
        "",
    ));
    assert_eq!(e, ModelError::ZeroAxis { joint: "j2".into() });
    contains_all(&e, &["j2", "zero axis"]);
}

#[test]
fn nan_in_origin() {
    let e = load_err(&chain(
        &format!(r#"<origin xyz="0 NaN 0" rpy="0 0 0"/>{J1}"#),
        J2,
        "",
    ));
    assert!(matches!(e, ModelError::NonFinite { .. }), "{e:?}");
    contains_all(&e, &["j1", "origin xyz", "not a finite number"]);
}

#[test]
fn infinity_in_origin_rpy() {
    let e = load_err(&chain(
        &format!(r#"<origin xyz="0 0 0" rpy="inf 0 0"/>{J1}"#),
        J2,
        "",
    ));
    contains_all(&e, &["j1", "origin rpy", "not a finite number"]);
}

#[test]
fn nan_in_axis() {
    let e = load_err(&chain(
        J1,
        r#"<parent link="b"/><child link="c"/><axis xyz="0 nan 1"/>"#,
        "",
    ));
    assert!(matches!(e, ModelError::NonFinite { .. }), "{e:?}");
    contains_all(&e, &["j2", "axis xyz", "not a finite number"]);
}

#[test]
fn nan_in_limit() {
    let text = chain(J1, J2, "").replacen(r#"lower="-1""#, r#"lower="NaN""#, 1);
    let e = load_err(&text);
    assert!(matches!(e, ModelError::NonFinite { .. }), "{e:?}");
    contains_all(&e, &["j1", "limit lower", "not a finite number"]);
}

#[test]
fn limits_out_of_order() {
    let text = chain(J1, J2, "").replacen(r#"lower="-1""#, r#"lower="2""#, 1);
    let e = load_err(&text);
    contains_all(&e, &["j1", "lower limit 2", "upper limit 1"]);
}

#[test]
fn garbage_number_that_urdf_rs_would_drop() {
    let e = load_err(&chain(
        &format!(r#"<origin xyz="0 0 0 x" rpy="0 0 0"/>{J1}"#),
        J2,
        "",
    ));
    assert!(matches!(e, ModelError::BadNumber { .. }), "{e:?}");
    contains_all(&e, &["j1", "origin xyz", "0 0 0 x"]);
}

#[test]
fn wrong_number_count() {
    let e = load_err(&chain(
        J1,
        r#"<parent link="b"/><child link="c"/><axis xyz="0 1"/>"#,
        "",
    ));
    contains_all(&e, &["j2", "axis xyz", "\"0 1\""]);
}

#[test]
fn nan_in_sensor_origin() {
    let e = load_err(&chain(
        J1,
        J2,
        r#"<sensor name="s_gyro" type="gyroscope"><parent link="c"/><origin xyz="0 0 NaN" rpy="0 0 0"/></sensor>"#,
    ));
    contains_all(
        &e,
        &["sensor 's_gyro'", "origin xyz", "not a finite number"],
    );
}

#[test]
fn duplicate_joint_names() {
    let e = load_err(&chain(J1, J2, "").replace("\"j2\"", "\"j1\""));
    assert_eq!(
        e,
        ModelError::Duplicate {
            what: "joint",
            name: "j1".into()
        }
    );
    contains_all(&e, &["duplicate joint name", "j1"]);
}

#[test]
fn duplicate_link_names() {
    let e = load_err(&chain(J1, J2, r#"<link name="b"/>"#));
    contains_all(&e, &["duplicate link name", "'b'"]);
}

#[test]
fn duplicate_imu_names_in_layout() {
    let m = Model::from_urdf_str(&chain(J1, J2, ""), &UrdfOptions::default()).unwrap();
    let imu = ImuSpec {
        name: "i".into(),
        link: "c".into(),
        position: [0.0; 3],
        rpy: None,
        quaternion_wxyz: None,
    };
    let layout = SensorLayout {
        markers: vec![],
        imus: vec![imu.clone(), imu],
    };
    let e = m.with_layout(&layout).unwrap_err();
    contains_all(&e, &["duplicate IMU name", "'i'"]);
}

#[test]
fn planar_is_unsupported() {
    let e = load_err(&chain(J1, J2, "").replacen(
        r#"name="j2" type="revolute""#,
        r#"name="j2" type="planar""#,
        1,
    ));
    contains_all(&e, &["j2", "unsupported joint type", "planar"]);
}

#[test]
fn missing_file() {
    let e = Model::from_urdf_file("/nonexistent/robot.urdf", &UrdfOptions::default()).unwrap_err();
    assert!(matches!(e, ModelError::Io { .. }), "{e:?}");
    contains_all(&e, &["/nonexistent/robot.urdf"]);
    let e = SensorLayout::from_json_file("/nonexistent/layout.json").unwrap_err();
    contains_all(&e, &["/nonexistent/layout.json"]);
}

#[test]
fn layout_with_unknown_field() {
    let e = SensorLayout::from_json_str(
        r#"{"markers": [{"name": "m", "link": "c", "position": [0, 0, 0], "size": 0.01}]}"#,
    )
    .unwrap_err();
    assert!(matches!(e, ModelError::Layout { .. }), "{e:?}");
    contains_all(&e, &["malformed sensor layout", "unknown field", "size"]);
    let e = SensorLayout::from_json_str(r#"{"markers": [], "cameras": []}"#).unwrap_err();
    contains_all(&e, &["unknown field", "cameras"]);
}

#[test]
fn nan_in_layout() {
    let m = Model::from_urdf_str(&chain(J1, J2, ""), &UrdfOptions::default()).unwrap();
    let layout = SensorLayout {
        markers: vec![MarkerSpec {
            name: "m1".into(),
            link: "c".into(),
            position: [0.0, f64::NAN, 0.0],
        }],
        imus: vec![],
    };
    let e = m.clone().with_layout(&layout).unwrap_err();
    assert!(matches!(e, ModelError::NonFinite { .. }), "{e:?}");
    contains_all(&e, &["marker 'm1'", "position", "not a finite number"]);
    let layout = SensorLayout {
        markers: vec![],
        imus: vec![ImuSpec {
            name: "i1".into(),
            link: "c".into(),
            position: [0.0; 3],
            rpy: Some([0.0, f64::INFINITY, 0.0]),
            quaternion_wxyz: None,
        }],
    };
    contains_all(
        &m.with_layout(&layout).unwrap_err(),
        &["IMU 'i1'", "rpy", "not a finite number"],
    );
    // JSON has no NaN; the parser's message says where.
    let e = SensorLayout::from_json_str(
        r#"{"markers": [{"name": "m", "link": "c", "position": [NaN, 0, 0]}]}"#,
    )
    .unwrap_err();
    contains_all(&e, &["malformed sensor layout", "line 1"]);
}

#[test]
fn layout_on_unknown_link() {
    let m = Model::from_urdf_str(&chain(J1, J2, ""), &UrdfOptions::default()).unwrap();
    let layout = SensorLayout::from_json_str(
        r#"{"markers": [{"name": "m", "link": "zz", "position": [0, 0, 0]}]}"#,
    )
    .unwrap();
    let e = m.with_layout(&layout).unwrap_err();
    assert!(matches!(e, ModelError::UnknownSensorLink { .. }), "{e:?}");
    contains_all(&e, &["marker 'm'", "unknown link 'zz'"]);
}

#[test]
fn layout_on_link_removed_by_fusion() {
    let Some(_) = common::shared_or_skip("data/human_urdf_robotology") else {
        return;
    };
    let m = Model::from_urdf_file(URDF_48, &UrdfOptions::default()).unwrap();
    let layout = SensorLayout::from_json_str(
        r#"{"markers": [{"name": "RSHO", "link": "RightUpperArm_f1", "position": [0, 0, 0]}]}"#,
    )
    .unwrap();
    let e = m.clone().with_layout(&layout).unwrap_err();
    assert!(matches!(e, ModelError::SensorOnRemovedLink { .. }), "{e:?}");
    contains_all(&e, &["RSHO", "RightUpperArm_f1", "jRightShoulder", "fused"]);
    // The Euler form names its intermediate links `<joint>_link0/1`; they cannot hold sensors.
    let e = m.euler(lgekf_core::model::EulerOrder::XYZ);
    let layout =
        SensorLayout::from_json_str(r#"{"imus": [{"name": "x", "link": "jRightShoulder_link0"}]}"#)
            .unwrap();
    let err = e.with_layout(&layout).unwrap_err();
    contains_all(&err, &["IMU 'x'", "jRightShoulder_link0", "jRightShoulder"]);
}

#[test]
fn layout_with_both_orientations() {
    let m = Model::from_urdf_str(&chain(J1, J2, ""), &UrdfOptions::default()).unwrap();
    let layout = SensorLayout::from_json_str(
        r#"{"imus": [{"name": "i", "link": "c", "rpy": [0, 0, 0], "quaternion_wxyz": [1, 0, 0, 0]}]}"#,
    )
    .unwrap();
    contains_all(
        &m.with_layout(&layout).unwrap_err(),
        &["IMU 'i'", "both rpy and quaternion_wxyz"],
    );
}

fn joint(name: &str, kind: JointKind, parent: usize, child: usize) -> Joint {
    Joint {
        name: name.into(),
        kind,
        parent,
        child,
        origin: SE3::identity(),
        post: Mat3::identity(),
        limits: None,
        euler: None,
        offset: 0,
        lie_joint: (0, 0),
        coupling: None,
    }
}

fn links(names: &[&str]) -> Vec<Link> {
    names
        .iter()
        .map(|n| Link {
            name: n.to_string(),
            parent_joint: None,
        })
        .collect()
}

#[test]
fn model_new_checks() {
    let new = |joints: Vec<Joint>, rep| {
        Model::new("t".into(), links(&["a", "b"]), joints, vec![], vec![], rep)
    };
    let e = new(
        vec![joint(
            "j",
            JointKind::Revolute {
                axis: Vec3::new(0.0, 2.0, 0.0),
            },
            0,
            1,
        )],
        Representation::Lie,
    )
    .unwrap_err();
    contains_all(&e, &["'j'", "non-unit"]);
    let e = new(
        vec![joint("j", JointKind::Revolute { axis: Vec3::y() }, 0, 5)],
        Representation::Lie,
    )
    .unwrap_err();
    contains_all(&e, &["'j'", "child link '#5'"]);
    let e = new(
        vec![joint("j", JointKind::Spherical, 0, 1)],
        Representation::Euler,
    )
    .unwrap_err();
    contains_all(&e, &["'j'", "spherical", "Euler"]);
    let mut j = joint("j", JointKind::Fixed, 0, 1);
    j.post = Mat3::identity() * 2.0;
    contains_all(
        &new(vec![j], Representation::Lie).unwrap_err(),
        &["'j'", "post rotation", "not a rotation"],
    );
    let e = Model::new(
        "t".into(),
        vec![],
        vec![],
        vec![],
        vec![],
        Representation::Lie,
    )
    .unwrap_err();
    assert_eq!(e, ModelError::NoLinks);
    // Hand-built models in any order are reordered: root first, joints depth-first.
    let m = Model::new(
        "t".into(),
        links(&["c", "b", "a"]),
        vec![
            joint("bc", JointKind::Revolute { axis: Vec3::x() }, 1, 0),
            joint("ab", JointKind::Spherical, 2, 1),
        ],
        vec![],
        vec![],
        Representation::Lie,
    )
    .unwrap();
    assert_eq!(
        m.links.iter().map(|l| l.name.as_str()).collect::<Vec<_>>(),
        ["a", "b", "c"]
    );
    assert_eq!(
        m.joints
            .iter()
            .map(|j| (j.name.as_str(), j.offset))
            .collect::<Vec<_>>(),
        [("ab", 0), ("bc", 3)]
    );
    assert_eq!(m.link_path, [vec![], vec![0], vec![0, 1]]);
    assert_eq!(
        m.require_joint("zz").unwrap_err().to_string(),
        "unknown joint 'zz'"
    );
    assert_eq!(
        m.require_link("zz").unwrap_err().to_string(),
        "unknown link 'zz'"
    );
}

#[test]
fn euler_model_with_inconsistent_lie_mapping() {
    let mut j0 = joint("p0", JointKind::Revolute { axis: Vec3::x() }, 0, 1);
    let mut j1 = joint("p1", JointKind::Revolute { axis: Vec3::y() }, 1, 2);
    j0.lie_joint = (0, 0);
    j1.lie_joint = (0, 2);
    let e = Model::new(
        "t".into(),
        links(&["a", "b", "c"]),
        vec![j0.clone(), j1.clone()],
        vec![],
        vec![],
        Representation::Euler,
    )
    .unwrap_err();
    contains_all(&e, &["'p1'", "Lie-joint mapping", "part 2"]);
    // Two parts only: not a spherical joint.
    j1.lie_joint = (0, 1);
    let e = Model::new(
        "t".into(),
        links(&["a", "b", "c"]),
        vec![j0, j1],
        vec![],
        vec![],
        Representation::Euler,
    )
    .unwrap_err();
    contains_all(&e, &["'p0'", "3 revolute parts"]);
}

#[test]
fn edited_model_is_reported_not_panicked_on() {
    let Some(_) = common::shared_or_skip("data/human_urdf_robotology") else {
        return;
    };
    let mut m = Model::from_urdf_file(URDF_48, &UrdfOptions::default()).unwrap();
    m.joints[3].parent = 999;
    let e = m.try_euler(lgekf_core::model::EulerOrder::XYZ).unwrap_err();
    contains_all(&e, &["parent link '#999'"]);
    assert_eq!(
        m.euler(lgekf_core::model::EulerOrder::XYZ).representation,
        Representation::Lie
    );
    let mut e = Model::from_urdf_file(URDF_48, &UrdfOptions::default())
        .unwrap()
        .euler(lgekf_core::model::EulerOrder::XYZ);
    e.joints[7].lie_joint = (0, 2);
    assert!(e.try_lie().is_err());
    assert_eq!(e.lie().representation, Representation::Euler);
}

/// lgekf's `<lgekf_coupling>` extension (docs/urdf.md): read into the joint's coupled
/// translation; a zero axis, half a spline, knots that do not increase, a non-number or a
/// coupling on a prismatic joint is an error naming the joint.
#[test]
fn lgekf_coupling_extension_reads_and_rejects_bad_terms() {
    let with = |c: &str| {
        chain(
            &format!(r#"<parent link="a"/><child link="b"/><axis xyz="0 0 1"/>{c}"#),
            J2,
            "",
        )
    };
    let m = Model::from_urdf_str(
        &with(
            r#"<lgekf_coupling axis="2 0 0" knots="-1 0 1 2" values="0 0.01 0.03 0.02"/>
               <lgekf_coupling axis="0 1 0" slope="0.5" intercept="0.1"/>"#,
        ),
        &UrdfOptions::default(),
    )
    .unwrap();
    let c = m.joints[m.joint_index("j1").unwrap()]
        .coupling
        .as_ref()
        .expect("coupling read");
    let (t, _, _) = c.eval(1.0);
    assert!((t - Vec3::new(0.03, 0.6, 0.0)).norm() < 1e-12, "{t}");
    for (bad, words) in [
        (
            r#"<lgekf_coupling axis="0 0 0" slope="1" intercept="0"/>"#,
            &["j1", "zero axis"][..],
        ),
        (
            r#"<lgekf_coupling axis="1 0 0" knots="0 1"/>"#,
            &["j1", "knots", "values"],
        ),
        (
            r#"<lgekf_coupling axis="1 0 0" knots="0 0" values="1 2"/>"#,
            &["j1", "increase"],
        ),
        (
            r#"<lgekf_coupling axis="1 0 0" slope="x" intercept="0"/>"#,
            &["j1", "slope"],
        ),
        (
            r#"<lgekf_coupling axis="1 0 0" intercept="0"/>"#,
            &["j1", "slope"],
        ),
        (
            r#"<lgekf_coupling slope="1" intercept="0"/>"#,
            &["j1", "axis"],
        ),
    ] {
        contains_all(&load_err(&with(bad)), words);
    }
    let prismatic = with(r#"<lgekf_coupling axis="1 0 0" slope="1" intercept="0"/>"#).replacen(
        r#"name="j1" type="revolute""#,
        r#"name="j1" type="prismatic""#,
        1,
    );
    contains_all(&load_err(&prismatic), &["j1", "coupled translation"]);
}
