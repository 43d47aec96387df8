//! OpenSim 3.x models (joints inside bodies, `<body>` markers, no offset frames): the shared 4.0
//! models rewritten as 3.x XML read to the same joints, coordinates and marker positions, and a
//! hand-written 3.x model puts its markers where a hand computation does.

mod common;

use std::collections::HashMap;

use lgekf_core::kinematics::{forward_kinematics, marker_positions, Data};
use lgekf_io::{read_mot, read_osim, read_osim_str, OsimModel};
use roxmltree::{Document, Node};

fn el<'a, 'i>(n: Node<'a, 'i>, tag: &str) -> Option<Node<'a, 'i>> {
    n.children().find(|c| c.is_element() && c.has_tag_name(tag))
}

fn txt(n: Node, tag: &str) -> String {
    el(n, tag)
        .and_then(|c| c.text())
        .unwrap_or("")
        .trim()
        .to_string()
}

fn last(p: &str) -> String {
    p.trim()
        .trim_end_matches('/')
        .rsplit('/')
        .next()
        .unwrap_or("")
        .to_string()
}

/// Rewrites an OpenSim 4.0 model as OpenSim 3.x XML: every joint moves into its child `<Body>`
/// as `<Joint><Kind>` with `parent_body`, `location_in_parent`/`orientation_in_parent` and
/// `location`/`orientation` (the joint's one-level `PhysicalOffsetFrame`s), a `CoordinateSet`
/// and a `SpatialTransform` whose functions sit in `<function>` elements; markers get `<body>`.
fn to_v3(text: &str) -> String {
    let doc = Document::parse(text).unwrap();
    let src = |n: Node| text[n.range()].to_string();
    let model = doc.descendants().find(|n| n.has_tag_name("Model")).unwrap();
    let mut joint_of: HashMap<String, String> = HashMap::new();
    let jobjs = el(el(model, "JointSet").unwrap(), "objects").unwrap();
    for j in jobjs.children().filter(|c| c.is_element()) {
        let kind = j.tag_name().name();
        let name = j.attribute("name").unwrap();
        let mut frames = HashMap::new();
        if let Some(fs) = el(j, "frames") {
            for f in fs
                .children()
                .filter(|c| c.has_tag_name("PhysicalOffsetFrame"))
            {
                frames.insert(
                    f.attribute("name").unwrap().to_string(),
                    (
                        last(&txt(f, "socket_parent")),
                        txt(f, "translation"),
                        txt(f, "orientation"),
                    ),
                );
            }
        }
        let resolve = |path: &str| match frames.get(&last(path)) {
            Some((body, t, o)) => {
                assert!(
                    !frames.contains_key(body),
                    "{name}: nested offset frames are not rewritten"
                );
                (body.clone(), t.clone(), o.clone())
            }
            None => (last(path), "0 0 0".into(), "0 0 0".into()),
        };
        let (pb, pt, po) = resolve(&txt(j, "socket_parent_frame"));
        let (cb, ct, co) = resolve(&txt(j, "socket_child_frame"));
        let mut st = String::new();
        if let Some(s) = el(j, "SpatialTransform") {
            st.push_str("<SpatialTransform>");
            for ta in s.children().filter(|c| c.has_tag_name("TransformAxis")) {
                let f = ta
                    .children()
                    .find(|c| c.is_element() && c.attribute("name") == Some("function"))
                    .map(|f| src(f).replacen(" name=\"function\"", "", 1))
                    .unwrap_or_default();
                st.push_str(&format!(
                    "<TransformAxis name=\"{}\"><coordinates>{}</coordinates><axis>{}</axis>\
                     <function>{f}</function></TransformAxis>",
                    ta.attribute("name").unwrap(),
                    txt(ta, "coordinates"),
                    txt(ta, "axis"),
                ));
            }
            st.push_str("</SpatialTransform>");
        }
        let coords: String = el(j, "coordinates")
            .map(|cs| {
                cs.children()
                    .filter(|c| c.has_tag_name("Coordinate"))
                    .map(src)
                    .collect()
            })
            .unwrap_or_default();
        let xml = format!(
            "<{kind} name=\"{name}\">{st}<parent_body>{pb}</parent_body>\
             <location_in_parent>{pt}</location_in_parent>\
             <orientation_in_parent>{po}</orientation_in_parent>\
             <location>{ct}</location><orientation>{co}</orientation>\
             <CoordinateSet><objects>{coords}</objects></CoordinateSet>\
             <reverse>false</reverse></{kind}>"
        );
        assert!(joint_of.insert(cb, xml).is_none());
    }
    let mut out = String::from("<?xml version=\"1.0\" encoding=\"UTF-8\" ?>\n");
    out.push_str(&format!(
        "<OpenSimDocument Version=\"30000\"><Model name=\"{}\"><BodySet><objects>\
         <Body name=\"ground\"><mass>0</mass><Joint /></Body>",
        model.attribute("name").unwrap()
    ));
    let bobjs = el(el(model, "BodySet").unwrap(), "objects").unwrap();
    for b in bobjs.children().filter(|c| c.has_tag_name("Body")) {
        let name = b.attribute("name").unwrap();
        out.push_str(&format!(
            "<Body name=\"{name}\"><mass>{}</mass><Joint>{}</Joint></Body>",
            txt(b, "mass"),
            joint_of.remove(name).unwrap_or_default()
        ));
    }
    assert!(
        joint_of.is_empty(),
        "joints of unknown bodies: {joint_of:?}"
    );
    out.push_str("</objects></BodySet><MarkerSet><objects>");
    if let Some(ms) = el(model, "MarkerSet").and_then(|m| el(m, "objects")) {
        for m in ms.children().filter(|c| c.has_tag_name("Marker")) {
            out.push_str(&format!(
                "<Marker name=\"{}\"><body>{}</body><location>{}</location><fixed>{}</fixed></Marker>",
                m.attribute("name").unwrap(),
                last(&txt(m, "socket_parent_frame")),
                txt(m, "location"),
                txt(m, "fixed"),
            ));
        }
    }
    out.push_str("</objects></MarkerSet></Model></OpenSimDocument>\n");
    out
}

/// World marker positions by name at OpenSim coordinate values `values`.
fn markers_at(m: &OsimModel, values: &HashMap<String, f64>) -> HashMap<String, [f64; 3]> {
    let q = m.configuration_at(values);
    let mut data = Data::new(&m.model);
    forward_kinematics(&m.model, &mut data, &q);
    marker_positions(&m.model, &mut data);
    m.model
        .markers
        .iter()
        .zip(&data.marker_world)
        .map(|(mk, p)| (mk.name.clone(), [p.x, p.y, p.z]))
        .collect()
}

/// Compares the 4.0 read of `osim` with the read of its 3.x rewrite at the rows of `mot`.
fn same_as_v4(osim: &std::path::Path, mot: &std::path::Path) {
    let text = std::fs::read_to_string(osim).unwrap();
    let v4 = read_osim(osim).unwrap();
    let v3 = read_osim_str(&to_v3(&text)).expect("3.x rewrite loads");
    assert_eq!(v3.coordinates, v4.coordinates);
    assert_eq!(v3.warnings, v4.warnings);
    assert_eq!(v3.model.dof, v4.model.dof);
    let names = |m: &OsimModel| {
        let mut n: Vec<String> = m.euler.joints.iter().map(|j| j.name.clone()).collect();
        n.sort();
        n
    };
    assert_eq!(names(&v3), names(&v4));
    let mut kinds4: Vec<String> = v4
        .model
        .joints
        .iter()
        .map(|j| format!("{} {:?}", j.name, j.kind))
        .collect();
    let mut kinds3: Vec<String> = v3
        .model
        .joints
        .iter()
        .map(|j| format!("{} {:?}", j.name, j.kind))
        .collect();
    kinds4.sort();
    kinds3.sort();
    assert_eq!(kinds3, kinds4);
    assert_eq!(v3.model.markers.len(), v4.model.markers.len());
    assert_eq!(v3.fixed_markers, v4.fixed_markers);
    let table = read_mot(mot).unwrap();
    let rows = table.rows();
    let mut worst: f64 = 0.0;
    for r in [0, rows / 3, 2 * rows / 3, rows - 1] {
        let row = table.row(r).unwrap();
        let mut values = HashMap::new();
        for c in &v4.coordinates {
            if let Some(k) = table.column_index(&c.name) {
                let v = if c.translational {
                    row[k]
                } else {
                    row[k].to_radians()
                };
                values.insert(c.name.clone(), v);
            }
        }
        let (a, b) = (markers_at(&v4, &values), markers_at(&v3, &values));
        assert_eq!(a.len(), b.len());
        for (name, p) in &a {
            let q = b[name];
            let d = (0..3).map(|e| (p[e] - q[e]).powi(2)).sum::<f64>().sqrt();
            worst = worst.max(d);
        }
    }
    println!(
        "{}: 3.x rewrite, {} coordinates, {} markers, largest marker difference {worst:.2e} m",
        osim.display(),
        v3.coordinates.len(),
        v3.model.markers.len()
    );
    assert!(worst < 1e-12, "3.x and 4.0 reads differ by {worst:e} m");
}

#[test]
fn shared_models_rewritten_as_opensim3_read_identically() {
    let (Some(h), Some(g)) = (
        common::shared_or_skip("data/opensim_hamner_run"),
        common::shared_or_skip("data/opensim_gait2392_walk"),
    ) else {
        return;
    };
    same_as_v4(
        &g.join("subject01_simbody.osim"),
        &g.join("subject01_walk1_ik.mot"),
    );
    same_as_v4(
        &h.join("subject02_scaled.osim"),
        &h.join("subject02_running_ik.mot"),
    );
}

/// Ground → thigh (CustomJoint: flexion about z, a locked adduction about x) → shank (PinJoint,
/// joint frame 5 cm above the shank origin) → foot (WeldJoint turned 90° about y).
const HAND: &str = r#"<?xml version="1.0" encoding="UTF-8" ?>
<OpenSimDocument Version="30500"><Model name="leg">
  <BodySet><objects>
    <Body name="ground"><Joint /></Body>
    <Body name="thigh"><Joint><CustomJoint name="hip">
      <parent_body>ground</parent_body>
      <location_in_parent>0 1 0</location_in_parent><orientation_in_parent>0 0 0</orientation_in_parent>
      <location>0 0 0</location><orientation>0 0 0</orientation>
      <CoordinateSet><objects>
        <Coordinate name="hip_flexion"><motion_type>rotational</motion_type><range>-1 2</range></Coordinate>
        <Coordinate name="hip_adduction"><default_value>0</default_value><locked>true</locked></Coordinate>
      </objects></CoordinateSet>
      <SpatialTransform>
        <TransformAxis name="rotation1"><coordinates>hip_flexion</coordinates><axis>0 0 1</axis>
          <function><LinearFunction><coefficients>1 0</coefficients></LinearFunction></function></TransformAxis>
        <TransformAxis name="rotation2"><coordinates>hip_adduction</coordinates><axis>1 0 0</axis>
          <function><LinearFunction><coefficients>1 0</coefficients></LinearFunction></function></TransformAxis>
        <TransformAxis name="rotation3"><coordinates></coordinates><axis>0 1 0</axis>
          <function><Constant><value>0</value></Constant></function></TransformAxis>
        <TransformAxis name="translation1"><coordinates></coordinates><axis>1 0 0</axis>
          <function><Constant><value>0</value></Constant></function></TransformAxis>
        <TransformAxis name="translation2"><coordinates></coordinates><axis>0 1 0</axis>
          <function><Constant><value>0</value></Constant></function></TransformAxis>
        <TransformAxis name="translation3"><coordinates></coordinates><axis>0 0 1</axis>
          <function><Constant><value>0</value></Constant></function></TransformAxis>
      </SpatialTransform>
      <reverse>false</reverse>
    </CustomJoint></Joint></Body>
    <Body name="shank"><Joint><PinJoint name="knee">
      <parent_body>thigh</parent_body>
      <location_in_parent>0 -0.4 0</location_in_parent><orientation_in_parent>0 0 0</orientation_in_parent>
      <location>0 0.05 0</location><orientation>0 0 0</orientation>
      <CoordinateSet><objects><Coordinate name="knee_angle"><range>-2 0</range></Coordinate></objects></CoordinateSet>
    </PinJoint></Joint></Body>
    <Body name="foot"><Joint><WeldJoint name="ankle">
      <parent_body>shank</parent_body>
      <location_in_parent>0 -0.4 0</location_in_parent>
      <orientation_in_parent>0 1.5707963267948966 0</orientation_in_parent>
      <location>0 0 0</location><orientation>0 0 0</orientation>
    </WeldJoint></Joint></Body>
  </objects></BodySet>
  <MarkerSet><objects>
    <Marker name="THI"><body>thigh</body><location>0.05 -0.2 0</location><fixed>false</fixed></Marker>
    <Marker name="TOE"><body>foot</body><location>0.1 0 0</location><fixed>true</fixed></Marker>
  </objects></MarkerSet>
</Model></OpenSimDocument>"#;

#[test]
fn hand_written_opensim3_model_puts_markers_where_computed() {
    let m = read_osim_str(HAND).unwrap();
    assert_eq!(m.model.dof, 2);
    let names: Vec<&str> = m.coordinates.iter().map(|c| c.name.as_str()).collect();
    assert_eq!(names, ["hip_flexion", "hip_adduction", "knee_angle"]);
    assert!(m.coordinates[1].locked && m.coordinates[1].joint.is_none());
    let knee = m.model.require_joint("knee_angle").unwrap();
    let lim = m.model.joints[knee].limits.unwrap();
    assert_eq!((lim.lower, lim.upper), (-2.0, 0.0));
    assert_eq!(m.fixed_markers, ["TOE"]);
    for (a, b) in [(0.0, 0.0), (0.3, -0.7), (-0.8, -1.9), (1.7, -0.2)] {
        let p = markers_at(
            &m,
            &HashMap::from([
                ("hip_flexion".to_string(), a),
                ("knee_angle".to_string(), b),
            ]),
        );
        // Eq. O4: thigh at (0,1,0) turned Rz(a); shank origin 0.4 + 0.05 below along Rz(a+b);
        // the foot turned Ry(π/2), so its x = 0.1 lands on −0.1 z.
        let (s, c) = (f64::sin, f64::cos);
        let thi = [
            0.05 * c(a) + 0.2 * s(a),
            1.0 + 0.05 * s(a) - 0.2 * c(a),
            0.0,
        ];
        let toe = [
            0.4 * s(a) + 0.45 * s(a + b),
            1.0 - 0.4 * c(a) - 0.45 * c(a + b),
            -0.1,
        ];
        for (name, want) in [("THI", thi), ("TOE", toe)] {
            let got = p[name];
            let d = (0..3).map(|e| (got[e] - want[e]).abs()).fold(0.0, f64::max);
            assert!(d < 1e-12, "{name} at ({a}, {b}): {got:?} vs {want:?}");
        }
    }
}

#[test]
fn bad_opensim3_models_are_clear_errors() {
    let bad = |text: String, needle: &str| {
        let e = read_osim_str(&text).unwrap_err().to_string();
        assert!(e.contains(needle), "{e}");
    };
    bad(
        HAND.replace(
            "<parent_body>thigh</parent_body>",
            "<parent_body>femur</parent_body>",
        ),
        "parent body 'femur' is not in the BodySet",
    );
    bad(
        HAND.replace("<parent_body>thigh</parent_body>", ""),
        "no <parent_body>",
    );
    bad(
        HAND.replace("PinJoint", "EllipsoidJoint"),
        "unsupported joint type EllipsoidJoint",
    );
    bad(
        HAND.replace("<reverse>false</reverse>", "<reverse>true</reverse>"),
        "reversed joints",
    );
    bad(
        HAND.replace(
            "<Body name=\"foot\"><Joint><WeldJoint",
            "<Body name=\"extra\"><Joint /></Body><Body name=\"foot\"><Joint><WeldJoint",
        ),
        "bodies [\"extra\"] have no joint",
    );
    bad(
        HAND.replace("<body>foot</body>", "<body>hand</body>"),
        "hand",
    );
    bad(
        HAND.replace(
            "<location_in_parent>0 -0.4 0</location_in_parent><orientation_in_parent>0 0 0",
            "<location_in_parent>0 -0.4</location_in_parent><orientation_in_parent>0 0 0",
        ),
        "holds 2 numbers",
    );
}
