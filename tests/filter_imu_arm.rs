//! DESIGN §5.4 (paper V.B): IMU-only arm (shoulder SO(3), elbow flexion + pronation) with IMUs on
//! the upper arm and forearm, 100 Hz, 60 s of figure-eights through the shoulder's Euler gimbal
//! lock, realistic gyro/accelerometer noise. The Euler EKF accumulates more error, in particular
//! about world z; LG-EKF's shoulder covariance stays smooth.

mod common;

use std::sync::Arc;

use common::*;
use lgekf_core::analysis::frobenius_rotation_error;
use lgekf_core::filter::FilterConfig;
use lgekf_core::kinematics::{forward_kinematics, forward_velocities, imu_predictions, Data};
use lgekf_core::lie::{Element, Mat3, Vec3, SO2, SO3};
use lgekf_core::model::{EulerOrder, Model};

const GYRO_STD: f64 = 0.01;
const ACCEL_STD: f64 = 0.05;

fn imu_arm() -> Model {
    let urdf = r#"<robot name="imu_arm">
      <link name="torso"/><link name="upper"/><link name="elbow_link"/><link name="fore"/>
      <joint name="shoulder" type="spherical"><origin xyz="0 0 0"/><parent link="torso"/><child link="upper"/></joint>
      <joint name="elbow_flex" type="continuous"><origin xyz="0 0 -0.3"/><axis xyz="0 1 0"/><parent link="upper"/><child link="elbow_link"/></joint>
      <joint name="elbow_pron" type="continuous"><origin xyz="0 0 0"/><axis xyz="0 0 1"/><parent link="elbow_link"/><child link="fore"/></joint>
    </robot>"#;
    let layout = r#"{"imus": [
        {"name": "upper_imu", "link": "upper", "position": [0.03, 0.0, -0.15], "rpy": [0.1, -0.2, 0.3]},
        {"name": "fore_imu", "link": "fore", "position": [0.0, 0.03, -0.18], "rpy": [-0.2, 0.1, 0.4]}]}"#;
    model_from(urdf, layout)
}

/// Shoulder: a figure-eight of small rotations about the Euler-XYZ lock `Ry(π/2)`, passing through
/// it twice per 4 s period; elbow flexion and pronation oscillate.
fn shoulder(t: f64) -> SO3 {
    let w = std::f64::consts::TAU / 4.0;
    let phi = Vec3::new(0.5 * (w * t).sin(), 0.0, 0.35 * (2.0 * w * t).sin());
    SO3::exp(&phi).compose(&SO3::exp(&Vec3::new(0.0, std::f64::consts::FRAC_PI_2, 0.0)))
}

fn elbow(t: f64) -> [f64; 2] {
    [1.0 + 0.4 * (1.1 * t).sin(), 0.5 * (0.8 * t).sin()]
}

/// Exact Lie-form state at `t` (body velocities and accelerations by central differences, h = 1e-5).
fn state(t: f64) -> (Vec<Element>, Vec<f64>, Vec<f64>) {
    let h = 1e-5;
    let wb = |t: f64| shoulder(t + h).rminus(&shoulder(t - h)) / (2.0 * h);
    let (w, dw) = (wb(t), (wb(t + h) - wb(t - h)) / (2.0 * h));
    let e = elbow(t);
    let de = |t: f64| {
        let (a, b) = (elbow(t + h), elbow(t - h));
        [(a[0] - b[0]) / (2.0 * h), (a[1] - b[1]) / (2.0 * h)]
    };
    let (ve, ae) = (de(t), {
        let (a, b) = (de(t + h), de(t - h));
        [(a[0] - b[0]) / (2.0 * h), (a[1] - b[1]) / (2.0 * h)]
    });
    let q = vec![
        Element::SO3(shoulder(t)),
        Element::SO2(SO2::exp(e[0])),
        Element::SO2(SO2::exp(e[1])),
    ];
    (
        q,
        vec![w.x, w.y, w.z, ve[0], ve[1]],
        vec![dw.x, dw.y, dw.z, ae[0], ae[1]],
    )
}

struct Outcome {
    shoulder_rms: f64,
    heading_drift: f64,
    det_ratio: f64,
}

fn run(euler: bool) -> Outcome {
    let lie = imu_arm();
    let model = Arc::new(if euler {
        lie.euler(EulerOrder::XYZ)
    } else {
        lie.clone()
    });
    let config = FilterConfig {
        gyro_std: GYRO_STD,
        accel_std: ACCEL_STD,
        jerk_rotation: 100.0,
        initial_position_std: 0.01,
        initial_velocity_std: 0.01,
        initial_acceleration_std: 0.1,
        ..FilterConfig::default()
    };
    let mut f = filter(&model, config.clone());
    // Start both filters at the truth.
    let (q0, w0, a0) = state(0.0);
    if euler {
        let qe = lie.configuration_to_euler(&model, &q0);
        let zeros = vec![0.0; model.dof];
        f.set_state(&qe, &zeros, &zeros, None).unwrap();
    } else {
        f.set_state(&q0, &w0, &a0, None).unwrap();
    }
    let mut data = Data::new(&lie);
    let mut noise = rng(21);
    let g = config.gravity;
    let (mut sum, mut count) = (0.0, 0);
    let (mut det_min, mut det_max) = (f64::INFINITY, 0.0f64);
    let mut heading = 0.0;
    let dt = 0.01;
    let shoulder_dofs: Vec<usize> = (0..model.joints.len())
        .filter(|&j| model.joints[j].lie_joint.0 == 0)
        .flat_map(|j| model.joints[j].offset..model.joints[j].offset + model.joints[j].dof())
        .collect();
    for k in 1..=6000 {
        let t = k as f64 * dt;
        let (q, w, a) = state(t);
        forward_kinematics(&lie, &mut data, &q);
        forward_velocities(&lie, &mut data, &q, &w, &a);
        imu_predictions(&lie, &mut data, &g);
        let mut gyro: Vec<f64> = data.gyro.iter().flat_map(|v| [v.x, v.y, v.z]).collect();
        let mut accel: Vec<f64> = data.accel.iter().flat_map(|v| [v.x, v.y, v.z]).collect();
        add_noise(&mut gyro, GYRO_STD, &mut noise);
        add_noise(&mut accel, ACCEL_STD, &mut noise);
        f.predict(dt).unwrap();
        f.update_imu(&gyro, &accel).unwrap();
        let r_est = rotations(&f)[0];
        let r_true: Mat3 = *shoulder(t).matrix();
        sum += frobenius_rotation_error(&r_est, &r_true).powi(2);
        count += 1;
        // Heading: the world-z component of the world-frame error rotation.
        heading += SO3::from_matrix(&(r_est * r_true.transpose()))
            .log()
            .z
            .powi(2);
        if t >= 1.0 {
            let cov = f.covariance();
            let block = Mat3::from_fn(|r, c| cov[(shoulder_dofs[r], shoulder_dofs[c])]);
            let det = block.determinant();
            det_min = det_min.min(det);
            det_max = det_max.max(det);
        }
    }
    Outcome {
        shoulder_rms: (sum / count as f64).sqrt(),
        heading_drift: (heading / count as f64).sqrt(),
        det_ratio: det_max / det_min,
    }
}

#[test]
fn lie_ekf_drifts_less_than_euler_ekf_through_the_shoulder_lock() {
    let lie = run(false);
    let euler = run(true);
    println!(
        "IMU-only arm, 60 s: shoulder RMS D_F LG-EKF {:.3e} vs Euler {:.3e}; RMS heading error about world z LG-EKF {:.3e} rad vs Euler {:.3e} rad; shoulder covariance det max/min LG-EKF {:.3e} vs Euler {:.3e}",
        lie.shoulder_rms, euler.shoulder_rms, lie.heading_drift, euler.heading_drift, lie.det_ratio, euler.det_ratio
    );
    assert!(lie.shoulder_rms < euler.shoulder_rms);
    assert!(lie.heading_drift < euler.heading_drift);
    assert!(lie.det_ratio < euler.det_ratio);
}
