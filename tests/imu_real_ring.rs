//! Issue 20 item 4, the RING chain (trial1: 5 segments, free + spherical + 3 hinges, IMUs at
//! 40 Hz, OMC at 30 Hz, 66 s; docs/imu.md "Real recordings"): the chain read from arm.xml, the
//! OMC quaternion convention, the clock lag, the IMU rotations and the joint centres estimated,
//! then the LG-EKF IMU-only and IMU + the 20 markers. Pins the measured figures with a small
//! margin. With markers the joints are 2.5° RMS (the 3°), but the first hinge stays at
//! 3.5°: the OMC frames are 4.0° RMS off its nominal axis, 2.9° off the fitted one (the floor).

mod common;

use lgekf_core::lie::Vec3;
use lgekf_experiments::real_imu::{
    choose_quaternion_convention, hinge_floor, read_ring, read_x_xy, ring_model, run, RunOptions,
};

#[test]
fn ring_chain_imu_only_and_with_markers_against_omc() {
    let Some(dir) = common::shared_data_or_skip("imu_omc_ring_chain") else {
        return;
    };
    let xml = std::fs::read_to_string(dir.join("arm.xml")).expect("arm.xml");
    let chain = read_x_xy(&xml).expect("arm.xml parses");
    let joints: Vec<&str> = chain.iter().map(|b| b.joint.as_str()).collect();
    assert_eq!(
        joints,
        [
            "free",
            "frozen",
            "spherical",
            "frozen",
            "rx",
            "frozen",
            "ry",
            "frozen",
            "rz",
            "frozen"
        ]
    );
    let direct = read_ring(&dir, &chain, false).expect("trial1 reads");
    // The quaternions are world_R_segment: the gyroscopes fit 4× better that way.
    let (transpose, used, other) = choose_quaternion_convention(&direct, 10.0);
    assert!(!transpose && used * 3.0 < other, "{used} vs {other}");
    let rec = direct;
    let setup = ring_model(&rec, &chain, 10.0).expect("model");
    // Measured lag +15 ms (optical clock ahead), correlation 0.972.
    assert!(
        (0.0..=0.05).contains(&setup.time.lag),
        "lag {}",
        setup.time.lag
    );
    assert!(setup.time.correlation > 0.95);
    // Up from the accelerometers: the OMC world is z-up.
    assert!(setup.up.dot(&Vec3::z()) > 0.99, "{:?}", setup.up);
    // The IMU rotations explain the gyroscopes to < 0.1 rad/s (rates 1–2.5 rad/s RMS).
    for a in &setup.alignment {
        assert!(a.gyro_rms < 0.1 && a.rate_rms > 1.0, "{a:?}");
    }
    // Joint centres 0.23–0.30 m apart, inside the XML's pos_min/pos_max (0.15–0.35 m).
    for (name, v, _) in setup.offsets.iter().filter(|o| o.0.contains("joint")) {
        assert!(
            (0.15..0.35).contains(&v.x) && v.yz().norm() < 0.01,
            "{name}: {v:?}"
        );
    }
    let floor = hinge_floor(&rec, 1, 2, &Vec3::x());
    assert!((3.5..4.5).contains(&floor), "seg3 hinge floor {floor}");
    let imu = run(&rec, &setup, &RunOptions::new(false)).expect("IMU-only run");
    let fused = run(&rec, &setup, &RunOptions::new(true)).expect("IMU + markers run");
    println!("IMU-only {imu:?}\nIMU + markers {fused:?}");
    // Measured: IMU-only joints 5.0, 5.1, 1.8, 0.9° (RMS 3.7°), segments ≤ 4.2°;
    // IMU + markers 4.2, 4.4, 2.0, 1.4° (RMS 3.3°), segments ≤ 3.1°.
    // With the library defaults (gyro-bias state on): IMU-only 6.3, 4.9, 2.0, 1.1° (RMS 4.2°),
    // segments ≤ 5.7°; IMU + markers 3.3, 3.7, 1.3, 1.1° (RMS 2.6°), ≤ 2.5°. Without the bias
    // state (the still-period bias removed by hand either way) IMU-only is 4.9, 4.4, 1.9, 1.0°.
    assert!(imu.joint_rms() < 4.6 && imu.joint_max() < 7.0, "{imu:?}");
    assert!(imu.segment_max() < 6.3, "{imu:?}");
    assert!(
        fused.joint_rms() < 3.6 && fused.joint_max() < 4.9,
        "{fused:?}"
    );
    assert!(fused.segment_max() < 3.5, "{fused:?}");
    // The outer hinges meet the 3° in both runs.
    for m in [&imu, &fused] {
        assert!(m.joints[2].1 < 3.0 && m.joints[3].1 < 3.0, "{m:?}");
    }
}
