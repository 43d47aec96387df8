//! Which model for one IMU on a freely moving rigid body (docs/imu.md): a rotation-only SO(3)
//! body cannot explain the translation of the sensor, so its accelerometer innovations grow with
//! the motion (median NIS 7–718) and its heading is lost; a floating SE(3) body absorbs the
//! translation in its linear acceleration (NIS 0.3) and keeps the orientation closer, but its tilt
//! is weak (7–20°). 20 s at 100 Hz, gyro σ 0.01 rad/s, accelerometer σ 0.1 m/s², true start.

mod common;

use std::sync::Arc;

use common::*;
use lgekf_core::analysis::frobenius_rotation_error;
use lgekf_core::filter::FilterConfig;
use lgekf_core::kinematics::{forward_kinematics, forward_velocities, imu_predictions, Data};
use lgekf_core::lie::{Element, Mat3, Vec3, SE3, SO3};
use lgekf_core::model::Model;

const LAYOUT: &str =
    r#"{"imus": [{"name": "imu", "link": "body", "position": [0.05, 0.02, 0.01]}]}"#;

fn body(joint: &str) -> Model {
    let urdf = format!(
        r#"<robot name="body"><link name="world"/><link name="body"/>
        <joint name="root" type="{joint}"><parent link="world"/><child link="body"/></joint></robot>"#
    );
    model_from(&urdf, LAYOUT)
}

/// A hand-held motion: a smooth tumble and a Lissajous excursion of `amp` metres, at `speed`
/// times the base frequencies (0.7–2.1 rad/s).
#[derive(Clone, Copy, Debug)]
struct Motion {
    amp: f64,
    speed: f64,
}

/// The true pose of `m` at `t`.
fn pose(m: Motion, t: f64) -> SE3 {
    let (amp, t) = (m.amp, t * m.speed);
    let phi = Vec3::new(
        0.6 * (1.1 * t).sin(),
        0.5 * (0.7 * t).cos() - 0.5,
        0.8 * (0.9 * t).sin(),
    );
    let p = Vec3::new(
        amp * (1.3 * t).sin(),
        amp * (0.9 * t).cos(),
        1.0 + 0.5 * amp * (2.1 * t).sin(),
    );
    SE3::new(SO3::exp(&phi), p)
}

/// Body twist `[v; w]` and its derivative by central differences (h = 1e-5).
fn rates(m: Motion, t: f64) -> ([f64; 6], [f64; 6]) {
    let h = 1e-5;
    let tw = |t: f64| pose(m, t + h).rminus(&pose(m, t - h)) / (2.0 * h);
    let (v, dv) = (tw(t), (tw(t + h) - tw(t - h)) / (2.0 * h));
    (v.into(), dv.into())
}

struct Outcome {
    nis_median: f64,
    rotation_rms: f64,
    tilt_rms_deg: f64,
}

fn run(motion: Motion, floating: bool, jerk_translation: f64) -> Outcome {
    let truth = body("floating");
    let model = Arc::new(body(if floating { "floating" } else { "spherical" }));
    let config = FilterConfig {
        gyro_std: 0.01,
        accel_std: 0.1,
        jerk_translation,
        // The textbook EKF of the table in docs/imu.md; with `heading_consistent` the SO(3) body
        // keeps its heading (docs/imu.md, Heading consistency).
        heading_consistent: false,
        // Unbiased gyroscopes, and the model choice alone under test (no bias state).
        estimate_gyro_bias: false,
        ..FilterConfig::default()
    };
    let mut f = filter(&model, config.clone());
    let (v0, dv0) = rates(motion, 0.0);
    if floating {
        f.set_state(&[Element::SE3(pose(motion, 0.0))], &v0, &dv0, None)
            .unwrap();
    } else {
        let r = Element::SO3(SO3::from_matrix(pose(motion, 0.0).rotation()));
        f.set_state(&[r], &v0[3..], &dv0[3..], None).unwrap();
    }
    let mut data = Data::new(&truth);
    let mut noise = rng(3);
    let (mut nis, mut rot, mut tilt) = (Vec::new(), 0.0, 0.0);
    let n = 2000;
    for k in 1..=n {
        let t = k as f64 * 0.01;
        let (v, dv) = rates(motion, t);
        let q = [Element::SE3(pose(motion, t))];
        forward_kinematics(&truth, &mut data, &q);
        forward_velocities(&truth, &mut data, &q, &v, &dv);
        imu_predictions(&truth, &mut data, &config.gravity);
        let mut gyro: Vec<f64> = data.gyro[0].iter().copied().collect();
        let mut accel: Vec<f64> = data.accel[0].iter().copied().collect();
        add_noise(&mut gyro, 0.01, &mut noise);
        add_noise(&mut accel, 0.1, &mut noise);
        f.predict(0.01).unwrap();
        f.update_imu(&gyro, &accel).unwrap();
        nis.push(f.imu_nis());
        let r_est = rotations(&f)[0];
        let r_true: Mat3 = *pose(motion, t).rotation();
        rot += frobenius_rotation_error(&r_est, &r_true).powi(2);
        // Tilt: the angle between the estimated and true body-frame up vectors.
        let (ue, ut) = (
            r_est.transpose() * Vec3::z(),
            r_true.transpose() * Vec3::z(),
        );
        tilt += ue.angle(&ut).powi(2);
    }
    nis.sort_by(f64::total_cmp);
    Outcome {
        nis_median: nis[n / 2],
        rotation_rms: (rot / n as f64).sqrt(),
        tilt_rms_deg: (tilt / n as f64).sqrt().to_degrees(),
    }
}

#[test]
fn a_floating_body_absorbs_what_a_rotation_only_body_cannot() {
    for (amp, speed) in [(0.2, 1.0), (0.2, 2.0), (0.5, 2.0)] {
        let m = Motion { amp, speed };
        let so3 = run(m, false, 1e3);
        let se3 = run(m, true, 1e3);
        let soft = run(m, true, 10.0);
        println!(
            "{m:?}: median IMU NIS SO(3) {:.1} / floating {:.1} / floating, jerk_translation 10: {:.1}; rotation RMS D_F {:.2} / {:.2} / {:.2}; tilt RMS {:.1}° / {:.1}° / {:.1}°",
            so3.nis_median, se3.nis_median, soft.nis_median, so3.rotation_rms, se3.rotation_rms,
            soft.rotation_rms, so3.tilt_rms_deg, se3.tilt_rms_deg, soft.tilt_rms_deg
        );
        // The floating body explains the accelerometer (measured NIS 0.3) and keeps the
        // orientation closer (D_F 0.23–0.53 against 2.0–2.8 for SO(3), whose heading is lost).
        assert!(se3.nis_median < 2.0, "{m:?}: {}", se3.nis_median);
        assert!(se3.rotation_rms < 0.5 * so3.rotation_rms, "{m:?}");
        if speed > 1.0 {
            // The rotation-only body: innovations far beyond the 3 + 3 dof expected (117, 718).
            assert!(so3.nis_median > 50.0, "{m:?}: {}", so3.nis_median);
        }
        // Known limit: the floating body's tilt is weak (7–20°), the free linear acceleration
        // trades against it (docs/imu.md); the test pins that it stays below 30°.
        assert!(se3.tilt_rms_deg < 30.0, "{m:?}: {}", se3.tilt_rms_deg);
    }
}
