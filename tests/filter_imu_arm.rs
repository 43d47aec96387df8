//! DESIGN §5.4 (paper V.B): IMU-only arm (shoulder SO(3), elbow flexion + pronation) with IMUs on
//! the upper arm and forearm, 100 Hz, 60 s of figure-eights through the shoulder's Euler gimbal
//! lock (30 passes), realistic gyro/accelerometer noise.
//!
//! Both filters start alike: from the true pose with zero rates, or with the true rates (the
//! Euler rates solved from the Lie rates), exactly at the lock or 0.5 s off it, in three noise
//! seeds. What holds in every case is the covariance result: the LG-EKF's shoulder covariance
//! stays smooth (det max/min ≈ 1.5) where the Euler EKF's swings by 30× and more. The paper's
//! accuracy advantage does not reproduce here: off the lock the Euler EKF is as accurate or more
//! (docs/imu.md has the table); the test pins the measured order so a change shows.

mod common;

use std::sync::Arc;

use common::*;
use lgekf_core::analysis::frobenius_rotation_error;
use lgekf_core::filter::FilterConfig;
use lgekf_core::kinematics::{
    forward_kinematics, forward_velocities, imu_predictions, joint_twists, Data,
};
use lgekf_core::lie::{Element, Mat3, Vec3, SO2, SO3};
use lgekf_core::model::{EulerOrder, Model};
use nalgebra::{DMatrix, DVector};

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

/// How both filters start.
#[derive(Clone, Copy, Debug)]
enum Start {
    /// True pose, zero rates.
    ZeroRates,
    /// True pose and velocities, zero accelerations (the Euler accelerations are undefined at the
    /// lock, so neither filter gets them).
    TrueRates,
}

/// The map from rates of `m` to the stacked world spatial velocities of the links named `links`
/// (`6·links × dof`) at the configuration in `data` (after FK and joint twists):
/// `Σ_{c ∈ path(L)} twist_c·w_c`.
fn link_twists(m: &Model, data: &Data, links: &[String]) -> DMatrix<f64> {
    let mut a = DMatrix::zeros(6 * links.len(), m.dof);
    for (r, name) in links.iter().enumerate() {
        let l = m.link_index(name).unwrap();
        for &c in &m.path_columns[l] {
            a.view_mut((6 * r, c), (6, 1))
                .copy_from(&data.twists.column(c));
        }
    }
    a
}

/// Euler rates with the same link velocities as the Lie rates `w` at `q` (least squares, minimum
/// norm: exact off the lock, the smallest Euler rates that fit at it).
fn euler_rates(lie: &Model, euler: &Model, q: &[Element], w: &[f64]) -> DVector<f64> {
    let mut dl = Data::new(lie);
    forward_kinematics(lie, &mut dl, q);
    joint_twists(lie, &mut dl);
    let links: Vec<String> = lie.links.iter().map(|l| l.name.clone()).collect();
    let target = link_twists(lie, &dl, &links) * DVector::from_column_slice(w);
    let qe = lie.configuration_to_euler(euler, q);
    let mut de = Data::new(euler);
    forward_kinematics(euler, &mut de, &qe);
    joint_twists(euler, &mut de);
    link_twists(euler, &de, &links)
        .svd(true, true)
        .solve(&target, 1e-9)
        .unwrap()
}

/// Runs one filter over 60 s from `t0` with noise `seed`.
fn run(euler: bool, start: Start, t0: f64, seed: u64) -> Outcome {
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
        // The paper's textbook LG-EKF: the shoulder is an SO(3) root, whose heading step
        // (filter_imu_heading.rs) changes these figures (docs/imu.md, Heading consistency).
        heading_consistent: false,
        // The paper's V.B model: unbiased gyroscopes and no bias state (with it, the shoulder's
        // covariance also moves while the IMU-only filter learns the bias: det max/min 7.1).
        estimate_gyro_bias: false,
        ..FilterConfig::default()
    };
    let mut f = filter(&model, config.clone());
    let (q0, w0, _) = state(t0);
    let zeros = vec![0.0; model.dof];
    match (euler, start) {
        (false, Start::ZeroRates) => f.set_state(&q0, &zeros, &zeros, None).unwrap(),
        (false, Start::TrueRates) => f.set_state(&q0, &w0, &zeros, None).unwrap(),
        (true, start) => {
            let qe = lie.configuration_to_euler(&model, &q0);
            let (we, ae) = match start {
                Start::ZeroRates => (zeros.clone(), zeros.clone()),
                Start::TrueRates => {
                    let w = euler_rates(&lie, &model, &q0, &w0);
                    (w.as_slice().to_vec(), zeros.clone())
                }
            };
            f.set_state(&qe, &we, &ae, None).unwrap();
        }
    }
    let mut data = Data::new(&lie);
    let mut noise = rng(21 + seed);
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
        let t = t0 + k as f64 * dt;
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
        if k as f64 * dt >= 1.0 {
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
fn figure_eight_started_alike() {
    for start in [Start::ZeroRates, Start::TrueRates] {
        for (at_lock, t0) in [(true, 0.0), (false, 0.5)] {
            for seed in 0..3 {
                let lie = run(false, start, t0, seed);
                let euler = run(true, start, t0, seed);
                let ratio = euler.shoulder_rms / lie.shoulder_rms;
                let case = format!(
                    "{start:?} {} seed {seed}",
                    if at_lock {
                        "at the lock"
                    } else {
                        "off the lock"
                    }
                );
                println!(
                    "{case}: shoulder RMS D_F LG-EKF {:.2e} Euler {:.2e} (Euler/LG {ratio:.2}); heading RMS LG-EKF {:.2e} Euler {:.2e} rad; det max/min LG-EKF {:.2} Euler {:.1}",
                    lie.shoulder_rms, euler.shoulder_rms, lie.heading_drift, euler.heading_drift,
                    lie.det_ratio, euler.det_ratio
                );
                // What holds in every case: the covariance (measured 1.53–1.54 vs 29–41).
                assert!(lie.det_ratio < 2.0, "{case}: {}", lie.det_ratio);
                assert!(euler.det_ratio > 20.0, "{case}: {}", euler.det_ratio);
                assert!(lie.shoulder_rms < 0.02, "{case}: {}", lie.shoulder_rms);
                // Accuracy, as measured (docs/imu.md): started at the lock the Euler EKF is 1.9–9×
                // worse; started 0.5 s off it, 1.3–3× better. A change here means the docs change.
                if at_lock {
                    assert!(ratio > 1.5, "{case}: Euler/LG {ratio}");
                } else {
                    assert!(ratio < 1.0, "{case}: Euler/LG {ratio} (update docs/imu.md)");
                }
            }
        }
    }
}
