//! Writers of `lgekf_io::{csv, bvh}`: column counts and values of the CSV files, the BVH
//! hierarchy/frames read back and its forward kinematics against the model's, the IMU-sample CSV
//! round trip, and errors (never panics) on malformed input.

mod common;

use lgekf_core::filter::MarkerStatus;
use lgekf_core::kinematics::{forward_kinematics, Data};
use lgekf_core::lie::{Element, Mat3, Vec3, SE3, SO2, SO3};
use lgekf_core::model::builtin;
use lgekf_core::model::{EulerOrder, Model};
use lgekf_io::bvh::{read_bvh_str, BvhOptions, BvhOrder, BvhWriter};
use lgekf_io::csv::{
    marker_residual_mm, read_imu_csv_str, ImuCsv, JointAngleCsv, MarkerFrame, MarkerResidualCsv,
    RotationCsv,
};
use rand::Rng;

fn rows(text: &str) -> Vec<Vec<&str>> {
    text.lines().map(|l| l.split(',').collect()).collect()
}

/// A configuration of the built-in model: lumbar `Rx(10°)·Ry(20°)·Rz(30°)`, left knee 45°,
/// base at (0.1, 0.2, 1.0).
fn sample_configuration(m: &Model) -> Vec<Element> {
    let mut q = m.zero_configuration();
    let d = f64::to_radians;
    q[0] = Element::SE3(SE3::new(SO3::identity(), Vec3::new(0.1, 0.2, 1.0)));
    let lumbar = m.joint_index("lumbar").unwrap();
    let r = SO3::from_axis_angle(&Vec3::x(), d(10.0))
        .compose(&SO3::from_axis_angle(&Vec3::y(), d(20.0)))
        .compose(&SO3::from_axis_angle(&Vec3::z(), d(30.0)));
    q[lumbar] = Element::SO3(r);
    q[m.joint_index("knee_l").unwrap()] = Element::SO2(SO2::exp(d(45.0)));
    q
}

/// A smooth random motion of the built-in model, `n` frames.
fn random_motion(m: &Model, n: usize, seed: u64) -> Vec<Vec<Element>> {
    let mut rng = common::rng(seed);
    let p = m.dof;
    let w0: Vec<f64> = (0..p).map(|_| rng.gen_range(-1.0..1.0)).collect();
    let w1: Vec<f64> = (0..p).map(|_| rng.gen_range(-3.0..3.0)).collect();
    (0..n)
        .map(|k| {
            let t = k as f64 / 30.0;
            let tau: Vec<f64> = (0..p).map(|i| w0[i] * 1.5 + w1[i] * t * 0.3).collect();
            let mut q = m.zero_configuration();
            for (j, joint) in m.joints.iter().enumerate() {
                let (o, d) = (joint.offset, joint.dof());
                if let Some(kind) = joint.kind.factor() {
                    q[j] = Element::exp(kind, &tau[o..o + d]);
                }
            }
            q
        })
        .collect()
}

#[test]
fn joint_angle_csv_columns_and_values() {
    let m = builtin::full_body();
    let mut w = JointAngleCsv::new(Vec::new(), &m, EulerOrder::XYZ).unwrap();
    // time + base 6 + 6 balls × 3 + 8 hinges.
    assert_eq!(w.width(), 1 + 6 + 18 + 8);
    let q = sample_configuration(&m);
    w.write_frame(0.0, &q).unwrap();
    w.write_frame(1.0 / 120.0, &m.zero_configuration()).unwrap();
    let text = String::from_utf8(w.finish().unwrap()).unwrap();
    let r = rows(&text);
    assert_eq!(r.len(), 3);
    assert!(r.iter().all(|row| row.len() == 33), "{:?}", r[0]);
    assert_eq!(r[0][0], "time");
    assert_eq!(
        &r[0][1..7],
        [
            "pelvis_tx_m",
            "pelvis_ty_m",
            "pelvis_tz_m",
            "pelvis_rx_deg",
            "pelvis_ry_deg",
            "pelvis_rz_deg"
        ]
    );
    let col = |name: &str| r[0].iter().position(|c| *c == name).unwrap();
    let val = |row: usize, name: &str| r[row][col(name)].parse::<f64>().unwrap();
    assert!((val(1, "lumbar_rx_deg") - 10.0).abs() < 1e-6);
    assert!((val(1, "lumbar_ry_deg") - 20.0).abs() < 1e-6);
    assert!((val(1, "lumbar_rz_deg") - 30.0).abs() < 1e-6);
    assert!((val(1, "knee_l_deg") - 45.0).abs() < 1e-6);
    assert!((val(1, "pelvis_tz_m") - 1.0).abs() < 1e-9);
    assert_eq!(val(2, "knee_l_deg"), 0.0);

    // The Euler form of the same motion writes the same file.
    let e = m.euler(EulerOrder::XYZ);
    let mut we = JointAngleCsv::new(Vec::new(), &e, EulerOrder::XYZ).unwrap();
    we.write_frame(0.0, &m.configuration_to_euler(&e, &q))
        .unwrap();
    we.write_frame(1.0 / 120.0, &e.zero_configuration())
        .unwrap();
    assert_eq!(String::from_utf8(we.finish().unwrap()).unwrap(), text);

    // A configuration of the wrong size is an error, not a panic.
    let mut w = JointAngleCsv::new(Vec::new(), &m, EulerOrder::XYZ).unwrap();
    assert!(w.write_frame(0.0, &q[..3]).is_err());
}

#[test]
fn rotation_csv_columns_and_continuity() {
    let m = builtin::full_body();
    let mut w = RotationCsv::new(Vec::new(), &m).unwrap();
    assert_eq!(
        w.width(),
        1 + 4 * 15,
        "every joint of the built-in model rotates"
    );
    let knee = m.joint_index("knee_l").unwrap();
    let mut q = m.zero_configuration();
    // The knee turns past 180°: the quaternion keeps its hemisphere instead of flipping.
    for k in 0..40 {
        q[knee] = Element::SO2(SO2::exp(0.1 * k as f64));
        w.write_frame(k as f64, &q).unwrap();
    }
    let text = String::from_utf8(w.finish().unwrap()).unwrap();
    let r = rows(&text);
    assert_eq!(r.len(), 41);
    assert!(r.iter().all(|row| row.len() == 61));
    let c = r[0].iter().position(|c| *c == "knee_l_qw").unwrap();
    let quat =
        |row: &Vec<&str>| -> [f64; 4] { [0, 1, 2, 3].map(|i| row[c + i].parse::<f64>().unwrap()) };
    // Row 11 is 1 rad about the knee axis +y: (cos ½, 0, sin ½, 0).
    let q1 = quat(&r[11]);
    assert!((q1[0] - 0.5f64.cos()).abs() < 1e-8 && (q1[2] - 0.5f64.sin()).abs() < 1e-8);
    for k in 2..r.len() {
        let (a, b) = (quat(&r[k - 1]), quat(&r[k]));
        let dot: f64 = a.iter().zip(&b).map(|(x, y)| x * y).sum();
        assert!(dot > 0.9, "row {k}: {a:?} → {b:?}");
    }
}

#[test]
fn marker_residual_csv_columns_flags_and_values() {
    let m = builtin::full_body();
    let n = m.markers.len();
    let mut w = MarkerResidualCsv::new(Vec::new(), &m).unwrap();
    assert_eq!(w.width(), 1 + 3 * 41 + 5);
    let estimated = vec![0.0; 3 * n];
    let mut measured = vec![0.0; 3 * n];
    measured[0] = 0.003; // marker 0: 3 mm off, used
    measured[3..6].fill(f64::NAN); // marker 1 occluded
    measured[6 + 2] = 0.05; // marker 2: 50 mm off, rejected
    let mut status = vec![MarkerStatus::Used; n];
    status[1] = MarkerStatus::Occluded;
    status[2] = MarkerStatus::Rejected;
    let mut nis = vec![0.5; n];
    nis[1] = f64::NAN;
    nis[2] = 100.0;
    let f = MarkerFrame {
        time: 0.25,
        measured: &measured,
        estimated: &estimated,
        nis: &nis,
        status: &status,
        gate_suspended: false,
    };
    w.write_frame(&f).unwrap();
    let text = String::from_utf8(w.finish().unwrap()).unwrap();
    let r = rows(&text);
    assert_eq!(r.len(), 2);
    assert_eq!(r[0].len(), 129);
    assert_eq!(r[1].len(), 129);
    assert_eq!(&r[0][1..4], ["LFHD_res_mm", "LFHD_nis", "LFHD_flag"]);
    assert_eq!(
        &r[1][1..10],
        ["3.000", "0.5000", "0", "nan", "nan", "1", "50.000", "100.0000", "2"]
    );
    let tail = &r[1][124..];
    assert_eq!(&tail[..4], ["39", "1", "1", "0"]);
    let mean: f64 = tail[4].parse().unwrap();
    assert!((mean - 53.0 / 40.0).abs() < 1e-3, "{mean}");
    assert!((marker_residual_mm(&measured, &estimated, 0) - 3.0).abs() < 1e-12);
    // Wrong sizes are an error.
    let mut w = MarkerResidualCsv::new(Vec::new(), &m).unwrap();
    let short = MarkerFrame {
        measured: &measured[..3],
        ..f
    };
    assert!(w.write_frame(&short).is_err());
}

/// Link origins of `m` at `q` in the BVH file frame (y up, centimetres).
fn link_origins_bvh(m: &Model, q: &[Element]) -> Vec<Vec3> {
    let mut data = Data::new(m);
    forward_kinematics(m, &mut data, q);
    let c = Mat3::new(0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 1.0, 0.0, 0.0);
    data.world_p_link.iter().map(|p| c * p * 100.0).collect()
}

#[test]
fn bvh_round_trip_hierarchy_frames_and_kinematics() {
    let m = builtin::full_body();
    let motion = random_motion(&m, 90, 3);
    let mut w = BvhWriter::new(&m, BvhOptions::default()).unwrap();
    for q in &motion {
        w.push_frame(q).unwrap();
    }
    assert_eq!(w.joints(), 15, "the world link is left out");
    assert_eq!(w.channels(), 6 + 14 * 3);
    let mut buf = Vec::new();
    w.write(&mut buf, 1.0 / 120.0).unwrap();
    let text = String::from_utf8(buf).unwrap();
    assert!(text.starts_with("HIERARCHY\nROOT pelvis\n{\n\tOFFSET 0.000000 0.000000 0.000000\n\tCHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n"));
    let bvh = read_bvh_str(&text).unwrap();
    assert_eq!(bvh.frames, 90);
    assert_eq!(bvh.joints.len(), 15);
    assert_eq!(bvh.channels(), 48);
    assert!((bvh.frame_time - 1.0 / 120.0).abs() < 1e-8);
    let names: Vec<&str> = bvh.joints.iter().map(|j| j.name.as_str()).collect();
    assert_eq!(names[..4], ["pelvis", "torso", "head", "upperarm_l"]);
    let leaves = bvh.joints.iter().filter(|j| j.end_site.is_some()).count();
    assert_eq!(leaves, 5, "head, hands, feet");
    // Knee offset: 43 cm down the thigh (−z in the model, −y in the file).
    let knee = bvh.joints.iter().find(|j| j.name == "shank_l").unwrap();
    assert_eq!(knee.offset, [0.0, -43.0, 0.0]);
    // Forward kinematics of the file reproduces every link origin of the model.
    let mut worst: f64 = 0.0;
    for (k, q) in motion.iter().enumerate() {
        let want = link_origins_bvh(&m, q);
        let got = bvh.joint_positions(k).unwrap();
        for (j, p) in bvh.joints.iter().zip(&got) {
            let link = m.link_index(&j.name).unwrap();
            worst = worst.max((Vec3::from(*p) - want[link]).amax());
        }
    }
    println!("BVH forward kinematics vs model: max {worst:.2e} cm");
    assert!(worst < 1e-3, "{worst}");
    // No rotation channel jumps by more than 180° between frames (unwrapped).
    let nc = bvh.channels();
    for k in 1..bvh.frames {
        for c in 0..nc {
            let d = (bvh.values[k * nc + c] - bvh.values[(k - 1) * nc + c]).abs();
            assert!(d < 180.0, "frame {k} channel {c} jumps {d}");
        }
    }
}

#[test]
fn bvh_options_and_euler_input() {
    let m = builtin::full_body();
    let e = m.euler(EulerOrder::XYZ);
    let motion = random_motion(&m, 5, 4);
    let opts = BvhOptions {
        order: BvhOrder::XYZ,
        units_per_metre: 1.0,
        y_up: false,
    };
    let mut wl = BvhWriter::new(&m, opts).unwrap();
    let mut we = BvhWriter::new(&e, opts).unwrap();
    for q in &motion {
        wl.push_frame(q).unwrap();
        we.push_frame(&m.configuration_to_euler(&e, q)).unwrap();
    }
    let (mut a, mut b) = (Vec::new(), Vec::new());
    wl.write(&mut a, 0.01).unwrap();
    we.write(&mut b, 0.01).unwrap();
    let (a, b) = (
        read_bvh_str(&String::from_utf8(a).unwrap()).unwrap(),
        read_bvh_str(&String::from_utf8(b).unwrap()).unwrap(),
    );
    assert_eq!(a.joints, b.joints);
    assert_eq!(
        a.joints[0].channels[3..],
        ["Xrotation", "Yrotation", "Zrotation"]
    );
    let mut data = Data::new(&m);
    for (k, q) in motion.iter().enumerate() {
        forward_kinematics(&m, &mut data, q);
        for (pa, pb) in a
            .joint_positions(k)
            .unwrap()
            .iter()
            .zip(&b.joint_positions(k).unwrap())
        {
            assert!((Vec3::from(*pa) - Vec3::from(*pb)).amax() < 1e-5);
        }
        // z-up metres: the file is the model's world.
        let head = a.joints.iter().position(|j| j.name == "head").unwrap();
        let p = a.joint_positions(k).unwrap()[head];
        let want = data.world_p_link[m.link_index("head").unwrap()];
        assert!((Vec3::from(p) - want).amax() < 1e-5);
    }
    assert!(BvhWriter::new(
        &m,
        BvhOptions {
            units_per_metre: 0.0,
            ..opts
        }
    )
    .is_err());
    assert!(wl.write(Vec::new(), 0.0).is_err());
}

#[test]
fn bvh_of_a_fixed_base_model() {
    // No floating joint: the root is the fixed base link, its position channels stay at zero.
    let m = lgekf_experiments::paper::chain3_model(false);
    let mut w = BvhWriter::new(&m, BvhOptions::default()).unwrap();
    let mut q = m.zero_configuration();
    q[1] = Element::SO3(SO3::exp(&Vec3::new(0.3, -0.2, 0.5)));
    w.push_frame(&q).unwrap();
    let mut buf = Vec::new();
    w.write(&mut buf, 0.01).unwrap();
    let bvh = read_bvh_str(&String::from_utf8(buf).unwrap()).unwrap();
    assert_eq!(bvh.joints.len(), 4);
    assert_eq!(bvh.joints[0].name, "base");
    assert_eq!(bvh.values[..3], [0.0, 0.0, 0.0]);
    let want = link_origins_bvh(&m, &q);
    for (j, p) in bvh.joints.iter().zip(bvh.joint_positions(0).unwrap()) {
        let link = m.link_index(&j.name).unwrap();
        assert!((Vec3::from(p) - want[link]).amax() < 1e-4, "{}", j.name);
    }
}

#[test]
fn malformed_bvh_is_an_error() {
    let m = builtin::full_body();
    let mut w = BvhWriter::new(&m, BvhOptions::default()).unwrap();
    w.push_frame(&m.zero_configuration()).unwrap();
    w.push_frame(&m.zero_configuration()).unwrap();
    let mut buf = Vec::new();
    w.write(&mut buf, 0.01).unwrap();
    let text = String::from_utf8(buf).unwrap();
    // Every truncation fails cleanly (line-aligned and mid-token cuts).
    for cut in (0..text.len() - 1).step_by(97) {
        let t = &text[..cut];
        assert!(read_bvh_str(t).is_err(), "cut at {cut} parsed");
    }
    let bad = [
        text.replace("Frames: 2", "Frames: 3"),
        text.replace("Frames: 2", "Frames: 1"),
        text.replace("CHANNELS 3", "CHANNELS 9"),
        text.replace("Zrotation", "Wrotation"),
        text.replacen("{", "", 1),
        text.replace("OFFSET 0.000000", "OFFSET nan"),
        "HIERARCHY\nMOTION\nFrames: 0\nFrame Time: 0.1\n".to_string(),
        String::new(),
    ];
    for (i, t) in bad.iter().enumerate() {
        let e = read_bvh_str(t);
        assert!(e.is_err(), "case {i} parsed");
    }
}

#[test]
fn imu_csv_round_trip_and_errors() {
    let m = builtin::full_body();
    let k = m.imus.len();
    let mut w = ImuCsv::new(Vec::new(), &m).unwrap();
    let gyro: Vec<f64> = (0..3 * k).map(|i| i as f64 * 0.01).collect();
    let accel: Vec<f64> = (0..3 * k).map(|i| 9.81 - i as f64 * 0.1).collect();
    w.write_frame(0.0, &gyro, &accel).unwrap();
    w.write_frame(0.01, &accel, &gyro).unwrap();
    assert!(w.write_frame(0.02, &gyro[..3], &accel).is_err());
    let text = String::from_utf8(w.finish().unwrap()).unwrap();
    let names: Vec<&str> = m
        .imus
        .iter()
        .map(|i| i.name.as_str())
        .chain(["nowhere_imu"])
        .collect();
    let s = read_imu_csv_str(&text, &names).unwrap();
    assert_eq!(s.time, [0.0, 0.01]);
    assert_eq!(s.missing, ["nowhere_imu"]);
    let (g0, a0) = s.row(0).unwrap();
    assert_eq!(g0.len(), 3 * (k + 1));
    for i in 0..3 * k {
        assert!((g0[i] - gyro[i]).abs() < 1e-9 && (a0[i] - accel[i]).abs() < 1e-9);
    }
    assert!(g0[3 * k..].iter().all(|v| v.is_nan()));
    let (g1, _) = s.row(1).unwrap();
    assert!((g1[5] - accel[5]).abs() < 1e-9);
    // Errors.
    let header = text.lines().next().unwrap();
    assert!(read_imu_csv_str("", &names).is_err());
    assert!(
        read_imu_csv_str("t,a\n1,2\n", &names).is_err(),
        "no time column"
    );
    assert!(
        read_imu_csv_str("time,x_gx\n0,1\n", &["x"]).is_err(),
        "partial IMU"
    );
    assert!(
        read_imu_csv_str(&format!("{header}\n0,1\n"), &names).is_err(),
        "short row"
    );
    let row = text.lines().nth(1).unwrap();
    assert!(read_imu_csv_str(
        &format!("{header}\n{}\n", row.replacen(",0.0", ",abc", 1)),
        &names
    )
    .is_err());
    let back = format!("{header}\n{row}\n{}\n", row.replacen("0.000000", "-1.0", 1));
    assert!(read_imu_csv_str(&back, &names).is_err(), "time decreases");
}
