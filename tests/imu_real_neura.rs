//! Issue 20 item 4, the Neura-sparse Xsens + Vicon walk (S02-Trial-Walk-1, 9 IMUs, 9.55 s at
//! 100 Hz; docs/imu.md "Real recordings"): time and sensor-to-segment alignment estimated, the
//! lower body built from the Vicon joint centres, the LG-EKF IMU-only and IMU + joint centres.
//! Pins the measured figures with a small margin. The floor (5° relative, 8° absolute,
//! IMU-only) is NOT met: IMU-only 14.9° relative RMS; see docs/imu.md for why.

mod common;

use lgekf_core::lie::Vec3;
use lgekf_experiments::real_imu::{
    hinge_floor, neura_model, read_neura, run, vendor_spread, RunOptions,
};

#[test]
fn neura_walk_imu_only_and_with_joint_centres_against_vicon() {
    let Some(dir) = common::shared_data_or_skip("imu_vicon_neura_sparse_gaittoolbox") else {
        return;
    };
    let rec = read_neura(&dir, "S02-Trial-Walk-1").expect("the trial reads");
    assert_eq!(
        (rec.imus.len(), rec.imu_samples(), rec.optical_frames()),
        (9, 955, 955)
    );
    let setup = neura_model(&rec, 5.0, false).expect("model");
    // The file is time-aligned by the vendor's trigger: the estimate is within 3 samples (−22.5 ms
    // measured) and raises the correlation above 0.9.
    assert!(setup.time.lag.abs() <= 0.03, "lag {}", setup.time.lag);
    assert!(
        setup.time.correlation > 0.9 && setup.time.correlation >= setup.time.correlation_at_zero
    );
    // Segment lengths from the joint centres: thighs and shanks 0.39–0.42 m, hips 0.14 m.
    for (name, v, spread) in &setup.offsets {
        let expected = match &name[2..] {
            "hip" => 0.10..0.20,
            "knee" | "ankle" => 0.35..0.45,
            _ => 0.12..0.22,
        };
        assert!(expected.contains(&v.norm()), "{name}: {}", v.norm());
        assert!(*spread < 0.01, "{name}: spread {spread}");
    }
    // Lever arms of the IMUs: within 0.35 m of their segment origin.
    for a in &setup.alignment {
        assert!(a.position.expect("lever arm").norm() < 0.35);
    }
    let imu = run(&rec, &setup, &RunOptions::new(false)).expect("IMU-only run");
    let fused = run(&rec, &setup, &RunOptions::new(true)).expect("IMU + joint centres run");
    println!("IMU-only {imu:?}\nIMU + joint centres {fused:?}");
    assert!(imu.frames > 900);
    // Measured with the library defaults (gyro-bias state and heading-consistent update on):
    // IMU-only relative joints RMS 17.8° (max 24.5°, left knee), absolute segments ≤ 20.1° after
    // one heading alignment; IMU + joint centres 10.9°, ≤ 12.0°. Without the bias state the
    // IMU-only run is 14.9° (docs/imu.md, "Real recordings").
    assert!(imu.joint_rms() < 19.5, "{}", imu.joint_rms());
    assert!(imu.joint_max() < 27.0, "{}", imu.joint_max());
    assert!(imu.segment_max() < 22.5, "{}", imu.segment_max());
    assert!(fused.joint_rms() < 11.5, "{}", fused.joint_rms());
    assert!(fused.segment_max() < 13.0, "{}", fused.segment_max());
    assert!(fused.joint_rms() < imu.joint_rms());
    // The pelvis (three joint centres see it whole) within 4° when fused.
    assert!(fused.segments[0].1 < 4.0, "{:?}", fused.segments[0]);

    // Why the 5° is out of reach against this truth: the vendor's own orientation moves
    // on the Vicon shanks by 10.0–18.9° RMS (pelvis 3.8°), and the Vicon knee is 6.2°/4.9° RMS
    // off its best fitted hinge axis.
    let spread: Vec<f64> = (0..rec.imus.len())
        .map(|k| vendor_spread(&rec, k, setup.time.lag).expect("vendor orientation"))
        .collect();
    assert!(
        spread[0] < 5.0 && spread[3..7].iter().all(|s| *s > 9.0),
        "{spread:?}"
    );
    let hinge = neura_model(&rec, 5.0, true).expect("hinge-knee model");
    let framed = hinge.framed(&rec);
    for (p, c) in [(1, 3), (2, 4)] {
        let floor = hinge_floor(&framed, p, c, &Vec3::y());
        assert!((4.0..7.0).contains(&floor), "knee hinge floor {floor}");
    }
    // Hinge knees: the fused knees 8.2° and 6.1° (SO(3) knees 11.4°, 9.6°).
    let fused_hinge = run(&rec, &hinge, &RunOptions::new(true)).expect("hinge-knee fused run");
    assert!(
        fused_hinge.joints[2].1 < 9.0 && fused_hinge.joints[3].1 < 7.0,
        "{fused_hinge:?}"
    );
}
