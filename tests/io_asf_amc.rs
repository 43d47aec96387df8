//! Acclaim ASF/AMC reading and the models built from them, on the real CMU files in
//! `../shared/data/cmu_asf_amc` and on malformed input.
//!
//! CMU data: data obtained from mocap.cs.cmu.edu, created with funding from NSF EIA-0196217.

use lgekf_core::analysis::observability;
use lgekf_core::kinematics::{forward_kinematics, marker_positions, Data};
use lgekf_core::lie::{Element, Mat3, Vec3, SO3};
use lgekf_core::model::{JointKind, Model, Representation};
use lgekf_io::asf::{joint_name, world_R_asf, AsfDof, CMU_MARKERS};
use lgekf_io::{cmu_marker_layout, read_amc, read_amc_str, read_asf, read_asf_str, AsfSkeleton};

const DATA: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/data/cmu_asf_amc");

fn data(rel: &str) -> String {
    format!("{DATA}/{rel}")
}

/// Every skeleton with its motions and their frame counts (SOURCE.txt).
const SETS: [(&str, &[(&str, usize)]); 4] = [
    (
        "terryum_athletic/10.asf",
        &[
            ("terryum_athletic/10_01.amc", 801),
            ("terryum_athletic/10_02.amc", 590),
            ("terryum_athletic/10_03.amc", 362),
        ],
    ),
    (
        "gsimchoni_mocap/pirouette.asf",
        &[("gsimchoni_mocap/pirouette.amc", 591)],
    ),
    (
        "gsimchoni_mocap/charleston.asf",
        &[("gsimchoni_mocap/charleston1.amc", 506)],
    ),
    (
        "taiyoshoe_motioncapturepy/02.asf",
        &[("taiyoshoe_motioncapturepy/02_01.amc", 343)],
    ),
];

fn skeleton(rel: &str) -> AsfSkeleton {
    read_asf(data(rel)).unwrap_or_else(|e| panic!("{e}"))
}

fn link_positions(model: &Model, q: &[Element]) -> Vec<(String, Vec3)> {
    let mut d = Data::new(model);
    forward_kinematics(model, &mut d, q);
    model
        .links
        .iter()
        .zip(&d.world_p_link)
        .map(|(l, p)| (l.name.clone(), *p))
        .collect()
}

// ---------------------------------------------------------------- ASF

#[test]
fn every_cmu_skeleton_loads_with_62_dofs() {
    for (asf, _) in SETS {
        let s = skeleton(asf);
        assert_eq!(s.bones.len(), 30, "{asf}: bones");
        assert_eq!(s.dof(), 62, "{asf}: dofs");
        assert_eq!(
            s.root.order,
            [
                AsfDof::Tx,
                AsfDof::Ty,
                AsfDof::Tz,
                AsfDof::Rx,
                AsfDof::Ry,
                AsfDof::Rz
            ],
            "{asf}: root order"
        );
        assert_eq!(s.units.length, 0.45);
        assert!(s.units.degrees);
        assert_eq!(s.name.as_deref(), Some("VICON"));
        // 28 bones move (the hip joints are fixed), 10 of them with 3 rotations.
        assert_eq!(s.bones.iter().filter(|b| !b.dofs.is_empty()).count(), 28);
        assert_eq!(s.bones.iter().filter(|b| b.dofs.len() == 3).count(), 10);
        let lfemur = &s.bones[s.bone_index("lfemur").unwrap()];
        assert_eq!(lfemur.dofs, [AsfDof::Rx, AsfDof::Ry, AsfDof::Rz]);
        assert_eq!(lfemur.parent, s.bone_index("lhipjoint"));
        let lim = lfemur.limits[0].unwrap();
        assert!((lim.lower + 160f64.to_radians()).abs() < 1e-12);
        assert!((lim.upper - 20f64.to_radians()).abs() < 1e-12);
        assert!((lfemur.axis.z - 20f64.to_radians()).abs() < 1e-12);
        assert_eq!(s.bones[s.bone_index("lhipjoint").unwrap()].parent, None);
        assert!((lfemur.direction.norm() - 1.0).abs() < 1e-12);
    }
}

#[test]
fn units_are_inches_over_length_unit() {
    // terryum 10.asf: lfemur length 7.14567 → × (1/0.45) × 0.0254 m.
    let s = skeleton("terryum_athletic/10.asf");
    let lfemur = &s.bones[s.bone_index("lfemur").unwrap()];
    assert!((lfemur.length - 7.14567 / 0.45 * 0.0254).abs() < 1e-12);
    assert!((lfemur.length - 0.4033).abs() < 1e-3);
}

#[test]
fn euler_and_lie_models_have_the_expected_joints() {
    let s = skeleton("terryum_athletic/10.asf");
    let euler = s.euler_model().unwrap();
    let lie = s.lie_model().unwrap();
    assert_eq!(euler.representation, Representation::Euler);
    assert_eq!(lie.representation, Representation::Lie);
    assert_eq!(euler.dof, 62);
    assert_eq!(lie.dof, 62);
    // Euler: 62 one-dof joints + 2 fixed hip joints.
    assert_eq!(euler.joints.len(), 64);
    assert!(euler.joints.iter().all(|j| j.dof() <= 1));
    // Lie: floating root, 10 spherical bones (spine ×3, neck ×3, femurs, humeri), 26 SO(2)
    // joints (10 one-dof bones, 8 two-dof bones), 2 fixed hip joints.
    let count = |k: &str| lie.joints.iter().filter(|j| j.kind.name() == k).count();
    assert_eq!(count("floating"), 1);
    assert_eq!(count("spherical"), 10);
    assert_eq!(count("revolute"), 26);
    assert_eq!(count("fixed"), 2);
    assert_eq!(lie.joints.len(), 39);
    let root = &lie.joints[lie.joint_index("root").unwrap()];
    assert!(matches!(root.kind, JointKind::Floating));
    assert!(matches!(
        lie.joints[lie.joint_index("lfemur").unwrap()].kind,
        JointKind::Spherical
    ));
    assert!(lie.joint_index("ltibia_rx").is_some());
    // Root Euler chain: rotations last listed first (M = Rz·Ry·Rx).
    let names: Vec<&str> = euler.joints[..6].iter().map(|j| j.name.as_str()).collect();
    assert_eq!(
        names,
        ["root_tx", "root_ty", "root_tz", "root_rz", "root_ry", "root_rx"]
    );
    // Every bone is a link of both forms.
    for b in &s.bones {
        assert!(euler.link_index(&b.name).is_some(), "{}", b.name);
        assert!(lie.link_index(&b.name).is_some(), "{}", b.name);
    }
    // Round trip Lie → Euler keeps the joint names and axes.
    let back = lie.euler(lgekf_core::model::EulerOrder::XYZ);
    assert_eq!(back.joints.len(), euler.joints.len());
    for (a, b) in back.joints.iter().zip(&euler.joints) {
        assert_eq!(a.name, b.name);
        assert_eq!(a.kind, b.kind);
    }
    assert_eq!(back.lie().joints.len(), lie.joints.len());
}

#[test]
fn bone_rotation_is_c_m_c_inverse() {
    // A single 3-dof bone with a non-trivial axis: the model's parent_R_child must equal
    // C·Rz·Ry·Rx·C⁻¹ for `dof rx ry rz` and `axis 10 -30 45 XYZ` (C = Rz·Ry·Rx of the axis).
    let text = ":units\n length 1.0\n angle deg\n:root\n order TX TY TZ RX RY RZ\n axis XYZ\n \
                position 0 0 0\n orientation 0 0 0\n:bonedata\n begin\n id 1\n name b\n \
                direction 0 1 0\n length 10\n axis 10 -30 45 XYZ\n dof rx ry rz\n end\n \
                begin\n id 2\n name c\n direction 1 0 0\n length 5\n axis 0 0 0 XYZ\n end\n\
                :hierarchy\n begin\n root b\n b c\n end\n";
    let s = read_asf_str(text).unwrap();
    let rot = |axis: Vec3, deg: f64| *SO3::from_axis_angle(&axis, deg.to_radians()).matrix();
    let c = rot(Vec3::z(), 45.0) * rot(Vec3::y(), -30.0) * rot(Vec3::x(), 10.0);
    assert!((s.bones[0].c_matrix() - c).amax() < 1e-12);
    let (rx, ry, rz) = (20.0, -35.0, 70.0);
    let m = rot(Vec3::z(), rz) * rot(Vec3::y(), ry) * rot(Vec3::x(), rx);
    let l = c * m * c.transpose();
    let amc = format!(":DEGREES\n1\nroot 0 0 0 0 0 0\nb {rx} {ry} {rz}\n");
    let motion = read_amc_str(&amc, &s).unwrap();
    for model in [s.euler_model().unwrap(), s.lie_model().unwrap()] {
        let q = motion.configuration(&model, 0).unwrap();
        let mut d = Data::new(&model);
        forward_kinematics(&model, &mut d, &q);
        let world_r_b = d.world_R_link[model.link_index("b").unwrap()];
        let asf_r_b = world_R_asf().transpose() * world_r_b;
        assert!((asf_r_b - l).amax() < 1e-12, "{:?}", model.representation);
        // Bone c starts at b's end: b's direction × length rotated by L (inches → m).
        let pc = d.world_p_link[model.link_index("c").unwrap()];
        let expect = world_R_asf() * l * Vec3::new(0.0, 10.0 * 0.0254, 0.0);
        assert!((pc - expect).norm() < 1e-12);
    }
}

// ---------------------------------------------------------------- AMC

#[test]
fn every_cmu_motion_loads() {
    for (asf, motions) in SETS {
        let s = skeleton(asf);
        for &(amc, frames) in motions {
            let m = read_amc(data(amc), &s).unwrap_or_else(|e| panic!("{e}"));
            assert_eq!(m.frames, frames, "{amc}");
            assert_eq!(m.width(), 62, "{amc}");
            assert_eq!(m.values.len(), frames * 62);
            assert_eq!(m.rate, 120.0);
            assert_eq!(m.first_frame, 1);
            assert!(m.values.iter().all(|v| v.is_finite()));
            assert_eq!(m.channels.len(), 29, "{amc}: root + 28 moving bones");
        }
    }
}

#[test]
fn amc_values_are_converted() {
    // 10_01.amc frame 1: `root 9.5234 17.7534 -14.1142 3.52634 -37.477 -5.55485`,
    // `lfemur -7.02189 -0.137161 -17.2171`.
    let s = skeleton("terryum_athletic/10.asf");
    let m = read_amc(data("terryum_athletic/10_01.amc"), &s).unwrap();
    let scale = 0.0254 / 0.45;
    assert!((m.value(0, "root", AsfDof::Tx).unwrap() - 9.5234 * scale).abs() < 1e-12);
    assert!((m.value(0, "root", AsfDof::Ry).unwrap() + 37.477f64.to_radians()).abs() < 1e-12);
    assert!((m.value(0, "lfemur", AsfDof::Rz).unwrap() + 17.2171f64.to_radians()).abs() < 1e-12);
    assert!((m.duration() - 800.0 / 120.0).abs() < 1e-12);
}

/// Euler and Lie forms give the same link positions for real frames (every 25th frame of every
/// motion), within 1e-9 m.
#[test]
fn euler_and_lie_forms_agree_on_real_motion() {
    for (asf, motions) in SETS {
        let s = skeleton(asf);
        let euler = s.euler_model().unwrap();
        let lie = s.lie_model().unwrap();
        for &(amc, _) in motions {
            let m = read_amc(data(amc), &s).unwrap();
            let mut worst: f64 = 0.0;
            for k in (0..m.frames).step_by(25) {
                let pe = link_positions(&euler, &m.configuration(&euler, k).unwrap());
                let pl = link_positions(&lie, &m.configuration(&lie, k).unwrap());
                for (name, p) in &pl {
                    let q = pe.iter().find(|(n, _)| n == name).unwrap().1;
                    worst = worst.max((p - q).norm());
                }
            }
            assert!(worst <= 1e-9, "{amc}: links differ by {worst} m");
        }
    }
}

/// The model's configuration conversion (Euler angles read back from the Lie rotations)
/// reproduces the same poses even though AMC angles wind past ±180°.
#[test]
fn lie_configuration_converts_back_to_euler() {
    let s = skeleton("gsimchoni_mocap/pirouette.asf");
    let euler = s.euler_model().unwrap();
    let lie = s.lie_model().unwrap();
    let m = read_amc(data("gsimchoni_mocap/pirouette.amc"), &s).unwrap();
    for k in (0..m.frames).step_by(50) {
        let ql = m.configuration(&lie, k).unwrap();
        let qe = lie.configuration_to_euler(&euler, &ql);
        let pe = link_positions(&euler, &qe);
        let pl = link_positions(&lie, &ql);
        for (name, p) in &pl {
            let q = pe.iter().find(|(n, _)| n == name).unwrap().1;
            assert!((p - q).norm() < 1e-9, "frame {k} link {name}");
        }
    }
}

/// Units sanity on the walk 02_01, frame 1: the subject stands 1.5–2.0 m tall (top of the head
/// above the lowest toe), upright in the z-up world.
#[test]
fn walking_subject_has_human_height() {
    let s = skeleton("taiyoshoe_motioncapturepy/02.asf");
    let model = s.lie_model().unwrap();
    let m = read_amc(data("taiyoshoe_motioncapturepy/02_01.amc"), &s).unwrap();
    let q = m.configuration(&model, 0).unwrap();
    let mut d = Data::new(&model);
    forward_kinematics(&model, &mut d, &q);
    let head = model.link_index("head").unwrap();
    let head_bone = &s.bones[s.bone_index("head").unwrap()];
    let top = d.world_p_link[head] + d.world_R_link[head] * head_bone.offset();
    let z_of = |name: &str| {
        let i = model.link_index(name).unwrap();
        let b = &s.bones[s.bone_index(name).unwrap()];
        (d.world_p_link[i] + d.world_R_link[i] * b.offset()).z
    };
    let floor = z_of("ltoes")
        .min(z_of("rtoes"))
        .min(z_of("lfoot"))
        .min(z_of("rfoot"));
    let height = top.z - floor;
    assert!((1.5..=2.0).contains(&height), "height {height} m");
    let pelvis = d.world_p_link[model.link_index("root").unwrap()].z;
    assert!(
        pelvis > floor + 0.7 && pelvis < top.z - 0.5,
        "pelvis at {pelvis}"
    );
}

// ---------------------------------------------------------------- CMU marker set

#[test]
fn cmu_marker_set_observes_48_of_62_dofs() {
    // What the data README says: fingers, thumbs and toes unseen, the 3-bone spine and neck
    // seen only as a whole (3 of their 9 dofs each lost) — 62 − 8 − 3 − 3 = 48.
    let unseen = [
        "ltoes_rx",
        "rtoes_rx",
        "lowerback",
        "upperback",
        "thorax",
        "lowerneck",
        "upperneck",
        "head",
        "lfingers_rx",
        "lthumb_rz",
        "lthumb_rx",
        "rfingers_rx",
        "rthumb_rz",
        "rthumb_rx",
    ];
    for (asf, motions) in SETS {
        let s = skeleton(asf);
        let layout = cmu_marker_layout(&s).unwrap();
        assert_eq!(layout.markers.len(), 41);
        let names: Vec<&str> = layout.markers.iter().map(|m| m.name.as_str()).collect();
        assert_eq!(names, CMU_MARKERS);
        let m = read_amc(data(motions[0].0), &s).unwrap();
        for model in [s.euler_model().unwrap(), s.lie_model().unwrap()] {
            let model = model.with_layout(&layout).unwrap();
            let mut poses = vec![model.zero_configuration()];
            for k in [0, m.frames / 2, m.frames - 1] {
                poses.push(m.configuration(&model, k).unwrap());
            }
            for q in &poses {
                let rep = observability(&model, q, None);
                assert!(rep.markers_on_axes.is_empty(), "{:?}", rep.markers_on_axes);
                assert_eq!(rep.dof, 62);
                assert_eq!(rep.rank, 48, "{asf} {:?}", model.representation);
                if model.representation == Representation::Lie {
                    let mut got = rep.unobservable_joints.clone();
                    got.sort();
                    let mut want: Vec<String> = unseen.iter().map(|s| s.to_string()).collect();
                    want.sort();
                    assert_eq!(got, want, "{asf}");
                }
            }
        }
    }
}

#[test]
fn cmu_markers_sit_near_their_bones() {
    let s = skeleton("terryum_athletic/10.asf");
    let layout = cmu_marker_layout(&s).unwrap();
    let model = s.lie_model().unwrap().with_layout(&layout).unwrap();
    let m = read_amc(data("terryum_athletic/10_01.amc"), &s).unwrap();
    let q = m.configuration(&model, 0).unwrap();
    let mut d = Data::new(&model);
    forward_kinematics(&model, &mut d, &q);
    marker_positions(&model, &mut d);
    let at = |label: &str| d.marker_world[model.marker_index(label).unwrap()];
    let link = |name: &str| d.world_p_link[model.link_index(name).unwrap()];
    // Head markers above the shoulders, heel markers below the knees, left markers on the left.
    assert!(at("LFHD").z > at("LSHO").z && at("RFHD").z > at("RSHO").z);
    assert!(at("LHEE").z < at("LKNE").z && at("RHEE").z < at("RKNE").z);
    // Each marker within 13 cm of its bone (the segment from the bone's start to its end), and
    // at least 1.5 cm off it.
    for (i, mk) in model.markers.iter().enumerate() {
        let p = d.marker_world[i];
        let a = d.world_p_link[mk.link];
        let b = match s.bone_index(&model.links[mk.link].name) {
            Some(k) => a + d.world_R_link[mk.link] * s.bones[k].offset(),
            None => a, // the root: distance to the pelvis centre
        };
        let ab = b - a;
        let t = if ab.norm() > 0.0 {
            ((p - a).dot(&ab) / ab.norm_squared()).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let dist = (p - (a + ab * t)).norm();
        // T10 rides on the thorax (rib cage) but sits below the thorax bone's start.
        // The pelvis markers are measured from the root (pelvis centre).
        let max = match mk.name.as_str() {
            "T10" => 0.15,
            "LFWT" | "RFWT" | "LBWT" | "RBWT" => 0.2,
            _ => 0.13,
        };
        assert!(dist < max, "{} is {dist} m from its bone", mk.name);
        assert!(dist > 0.015, "{} is {dist} m from its bone", mk.name);
    }
    // Left/right symmetry of the knee markers about the pelvis.
    let mid = link("root");
    let l = (at("LKNE") - mid).norm();
    let r = (at("RKNE") - mid).norm();
    assert!((l - r).abs() < 0.05, "{l} vs {r}");
}

#[test]
fn marker_layout_needs_cmu_bones() {
    let text = ":root\n order RX RY RZ\n axis XYZ\n:bonedata\n begin\n name a\n direction 0 1 0\n \
                length 1\n axis 0 0 0 XYZ\n end\n:hierarchy\n begin\n root a\n end\n";
    let s = read_asf_str(text).unwrap();
    assert!(cmu_marker_layout(&s).is_err());
    // A root without translations is a spherical joint in the Lie form.
    let lie = s.lie_model().unwrap();
    assert!(matches!(lie.joints[0].kind, JointKind::Spherical));
    assert_eq!(lie.dof, 3);
}

// ---------------------------------------------------------------- malformed input

fn cmu_asf_text() -> String {
    std::fs::read_to_string(data("taiyoshoe_motioncapturepy/02.asf")).unwrap()
}

#[test]
fn truncated_or_malformed_asf_is_an_error() {
    let text = cmu_asf_text();
    // Cut anywhere inside the bone data or the hierarchy.
    let bonedata = text.find(":bonedata").unwrap();
    for frac in [0.1, 0.3, 0.5, 0.7, 0.9, 0.97] {
        let cut = bonedata + ((text.len() - bonedata) as f64 * frac) as usize;
        let cut = (cut..text.len())
            .find(|&c| text.is_char_boundary(c))
            .unwrap();
        assert!(
            read_asf_str(&text[..cut]).is_err(),
            "cut at {cut} of {}",
            text.len()
        );
    }
    let cases = [
        ("length 7.", "length abc"),
        ("dof rx ry rz", "dof rx ry qq"),
        ("axis 0 0 20", "axis 0 0"),
        ("root lhipjoint", "root lhipjoint nobone"),
        ("lfemur ltibia", "lfemur ltibia\n    ltibia lfemur"),
        ("angle deg", "angle grad"),
    ];
    for (from, to) in cases {
        let bad = text.replacen(from, to, 1);
        assert_ne!(bad, text, "{from}");
        let e = read_asf_str(&bad).unwrap_err();
        assert!(e.location().is_some(), "{e}");
        eprintln!("{e}");
    }
    // Limits that do not match the dofs.
    let bad = text.replacen("(-70.0 70.0)", "", 1);
    assert!(read_asf_str(&bad).is_err());
    assert!(read_asf_str("").is_err());
    assert!(read_asf_str("garbage\n\u{0}\u{1}").is_err());
    assert!(read_asf(data("missing.asf")).is_err());
}

#[test]
fn truncated_or_malformed_amc_is_an_error() {
    let s = skeleton("taiyoshoe_motioncapturepy/02.asf");
    let text = std::fs::read_to_string(data("taiyoshoe_motioncapturepy/02_01.amc")).unwrap();
    // Cut mid-frame (not on a frame boundary).
    for frac in [0.001, 0.25, 0.5, 0.999] {
        let cut = (text.len() as f64 * frac) as usize;
        let mut cut = (cut..text.len())
            .find(|&c| text.is_char_boundary(c))
            .unwrap();
        // Move off a line end that would end a frame cleanly.
        while text[cut..].starts_with(char::is_whitespace) || text[..cut].ends_with('\n') {
            cut += 1;
        }
        let r = read_amc_str(&text[..cut], &s);
        assert!(r.is_err(), "cut at {cut}: {:?}", r.map(|m| m.frames));
    }
    let cases = [
        ("ltibia 2", "ltibia 2 3"),
        ("lfemur ", "lfemurx "),
        ("\n2\n", "\n7\n"),
        ("root 10.4194", "root nan"),
    ];
    for (from, to) in cases {
        let bad = text.replacen(from, to, 1);
        assert_ne!(bad, text, "{from}");
        let e = read_amc_str(&bad, &s).unwrap_err();
        assert!(e.location().is_some(), "{e}");
        eprintln!("{e}");
    }
    assert!(read_amc_str(":FULLY-SPECIFIED\n:DEGREES\n", &s).is_err());
    assert!(read_amc_str("root 1 2 3 4 5 6\n", &s).is_err());
    // A configuration for a model that is not the skeleton's is an error, not a panic.
    let m = read_amc_str(&text, &s).unwrap();
    let other = lgekf_core::model::Model::from_urdf_str(
        r#"<robot name="r"><link name="a"/><link name="b"/><joint name="j" type="revolute">
           <parent link="a"/><child link="b"/><axis xyz="0 0 1"/>
           <limit lower="-1" upper="1" effort="1" velocity="1"/></joint></robot>"#,
        &Default::default(),
    )
    .unwrap();
    assert!(m.configuration(&other, 0).is_err());
    assert!(m.configuration(&s.lie_model().unwrap(), m.frames).is_err());
    let _ = joint_name("lfemur", AsfDof::Rx);
    let _: Mat3 = world_R_asf();
}
