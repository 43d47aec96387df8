//! Automatic stillness detection (`find_still_window`, `Filter::initialize_gyro_bias_from_first_still`,
//! `crates/core/src/filter/bias.rs`): synthetic streams of two IMUs at 100 Hz with a constant
//! gyro bias (σ 0.02 rad/s per axis), white noise (gyro 0.01 rad/s, accelerometer 0.1 m/s²),
//! gravity in the sensor frame of a tilted, swaying (standing) or moving (turning, walking-like
//! bouncing) body; the detected window must lie inside the still period, the bias come out
//! within 4.6 mrad/s (the sway's mean is 2.5 mrad/s), and a stream without a still period must
//! change nothing; on the shared real recordings the detector agrees with `real_imu::still_bias`.

mod common;

use std::sync::Arc;

use common::*;
use lgekf_core::filter::{find_still_window, FilterConfig};
use lgekf_core::lie::{Mat3, Vec3};
use rand::rngs::StdRng;
use rand_distr::{Distribution, Normal};

const DT: f64 = 0.01;
const G: f64 = 9.81;
const IMUS: usize = 2;

/// What the body does in a stretch of the stream.
#[derive(Clone, Copy)]
enum Phase {
    /// Standing: 0.005 rad/s, 0.05 m/s² sway at 0.3 Hz (quiet stance).
    Still,
    /// Turning at `rate` rad/s about the vertical, no translation.
    Turn(f64),
    /// Walking-like: 1.5 rad/s swings at 1 Hz, ±3 m/s² vertical bounce at 2 Hz.
    Walk,
}

/// `(gyro, accel)` streams, `frames × 3·IMUS` each, over the phases `(phase, seconds)`.
fn streams(phases: &[(Phase, f64)], bias: &[f64], rng: &mut StdRng) -> (Vec<f64>, Vec<f64>) {
    let gyro_noise = Normal::new(0.0, 0.01).unwrap();
    let accel_noise = Normal::new(0.0, 0.1).unwrap();
    let (mut gyro, mut accel) = (Vec::new(), Vec::new());
    let mut t = 0.0;
    for &(phase, secs) in phases {
        for _ in 0..(secs / DT).round() as usize {
            let (w, a_world): (Vec3, Vec3) = match phase {
                Phase::Still => {
                    let s = (2.0 * std::f64::consts::PI * 0.3 * t).sin();
                    (
                        Vec3::new(0.005 * s, 0.0, 0.0),
                        Vec3::new(0.05 * s, 0.0, 0.0),
                    )
                }
                Phase::Turn(rate) => (Vec3::new(0.0, 0.0, rate), Vec3::zeros()),
                Phase::Walk => {
                    let s = (2.0 * std::f64::consts::PI * t).sin();
                    let b = (4.0 * std::f64::consts::PI * t).sin();
                    (
                        Vec3::new(1.5 * s, 0.3 * s, 0.2),
                        Vec3::new(0.0, 0.0, 3.0 * b),
                    )
                }
            };
            for i in 0..IMUS {
                // Each sensor tilted differently against the world.
                let sensor_r_world: Mat3 = rot([1.0, 0.0, 0.0], 0.3 + 0.4 * i as f64).transpose();
                let f = sensor_r_world * (a_world + Vec3::new(0.0, 0.0, G));
                let g = sensor_r_world * w;
                for e in 0..3 {
                    gyro.push(g[e] + bias[3 * i + e] + gyro_noise.sample(rng));
                    accel.push(f[e] + accel_noise.sample(rng));
                }
            }
            t += DT;
        }
    }
    (gyro, accel)
}

fn bias(rng: &mut StdRng) -> Vec<f64> {
    let n = Normal::new(0.0, 0.02).unwrap();
    (0..3 * IMUS).map(|_| n.sample(rng)).collect()
}

/// Two IMUs on a floating body, with the bias state.
fn two_imu_filter() -> lgekf_core::filter::Filter {
    let urdf = r#"<robot name="body"><link name="world"/><link name="body"/>
        <joint name="root" type="floating"><parent link="world"/><child link="body"/></joint></robot>"#;
    let layout = r#"{"imus": [{"name": "a", "link": "body", "position": [0.05, 0.0, 0.0]},
        {"name": "b", "link": "body", "position": [-0.05, 0.0, 0.1]}]}"#;
    filter(&Arc::new(model_from(urdf, layout)), FilterConfig::default())
}

#[test]
fn a_still_start_is_found_and_gives_the_bias() {
    for seed in 1..=5 {
        let mut r = rng(seed);
        let b = bias(&mut r);
        let (gyro, accel) = streams(&[(Phase::Still, 2.0), (Phase::Walk, 5.0)], &b, &mut r);
        let window = find_still_window(&gyro, &accel, IMUS, DT, G).expect("a still start");
        println!("seed {seed}: still frames {window:?} (truth 0..200)");
        assert_eq!(window.start, 0);
        assert!((150..=215).contains(&window.end), "{window:?}");
        let mut f = two_imu_filter();
        let got = f
            .initialize_gyro_bias_from_first_still(&gyro, &accel, DT)
            .unwrap();
        assert_eq!(got, Some(window));
        let err = f
            .gyro_bias()
            .iter()
            .zip(&b)
            .map(|(e, t)| (e - t).abs())
            .fold(0.0, f64::max);
        println!("  largest bias error {err:.2e} rad/s");
        // The sway's mean over the window (2.5e-3 on x, which no gyroscope can tell from a bias)
        // plus three σ of the noise's mean (0.01/√198 = 7e-4).
        assert!(err < 4.6e-3, "{err}");
    }
}

#[test]
fn a_pause_after_motion_is_found() {
    let mut r = rng(7);
    let b = bias(&mut r);
    let phases = [(Phase::Walk, 3.0), (Phase::Still, 1.5), (Phase::Walk, 2.0)];
    let (gyro, accel) = streams(&phases, &b, &mut r);
    let window = find_still_window(&gyro, &accel, IMUS, DT, G).expect("the pause");
    println!("pause frames {window:?} (truth 300..450)");
    // The walk's swing passes zero at the boundaries: a few frames of slack.
    assert!(window.start >= 290 && window.end <= 465, "{window:?}");
    assert!(window.len() >= 100, "{window:?}");
}

#[test]
fn motion_without_a_pause_finds_nothing_and_changes_nothing() {
    let mut r = rng(11);
    let b = bias(&mut r);
    // Walking, and a slow steady turn (0.3 rad/s, which the gyroscope alone cannot tell from a
    // bias but the magnitude threshold refuses).
    for phases in [vec![(Phase::Walk, 6.0)], vec![(Phase::Turn(0.3), 3.0)]] {
        let (gyro, accel) = streams(&phases, &b, &mut r);
        assert_eq!(find_still_window(&gyro, &accel, IMUS, DT, G), None);
        let mut f = two_imu_filter();
        let before = (f.gyro_bias().to_vec(), covariance_of(&f));
        let got = f
            .initialize_gyro_bias_from_first_still(&gyro, &accel, DT)
            .unwrap();
        assert_eq!(got, None);
        assert_eq!((f.gyro_bias().to_vec(), covariance_of(&f)), before);
    }
}

#[test]
fn bad_sizes_are_refused_and_dropouts_tolerated() {
    let mut r = rng(3);
    let b = bias(&mut r);
    let (mut gyro, accel) = streams(&[(Phase::Still, 1.0)], &b, &mut r);
    let mut f = two_imu_filter();
    assert!(f
        .initialize_gyro_bias_from_first_still(&gyro[1..], &accel[1..], DT)
        .is_err());
    assert!(f
        .initialize_gyro_bias_from_first_still(&gyro, &accel[..accel.len() - 6], DT)
        .is_err());
    assert_eq!(find_still_window(&gyro, &accel, IMUS, 0.0, G), None);
    for dt in [0.0, -DT, f64::NAN] {
        assert!(matches!(
            f.initialize_gyro_bias_from_first_still(&gyro, &accel, dt),
            Err(lgekf_core::filter::FilterError::InvalidDt(_))
        ));
    }
    // A dropout (NaN) in one IMU's frame is skipped, not fatal.
    gyro[6 * 10] = f64::NAN;
    assert_eq!(find_still_window(&gyro, &accel, IMUS, DT, G), Some(0..100));
}

/// The real recordings (`../shared/data`, skipped outside CI when absent): the detector's first
/// still period against `real_imu::still_bias` (the longest period with every gyroscope below
/// 0.1 rad/s, no accelerometer test); printed, and the detected biases within 5 mrad/s of it
/// when both find one (a still period is a still period).
#[test]
fn real_recordings_still_periods() {
    use lgekf_experiments::real_imu::{read_neura, read_ring, read_x_xy, still_bias, Recording};
    let check = |rec: &Recording| {
        let (k, n) = (rec.imus.len(), rec.imu_samples());
        let flat = |pick: fn(&lgekf_experiments::real_imu::ImuSignal) -> &Vec<Vec3>| {
            (0..n)
                .flat_map(|i| {
                    rec.imus
                        .iter()
                        .flat_map(move |m| pick(m)[i].iter().copied())
                })
                .collect::<Vec<f64>>()
        };
        let (gyro, accel) = (flat(|m| &m.gyro), flat(|m| &m.accel));
        let dt = 1.0 / rec.imu_rate;
        let window = find_still_window(&gyro, &accel, k, dt, G);
        let (theirs, len) = still_bias(rec);
        println!(
            "{}: detected still frames {window:?} ({:.2} s), still_bias period {len:.2} s",
            rec.name,
            window.as_ref().map_or(0.0, |w| w.len() as f64 * dt)
        );
        if let (Some(w), true) = (window, len > 0.0) {
            for (i, b) in theirs.iter().enumerate() {
                let mine: Vec3 = (w.clone())
                    .map(|f| Vec3::from_column_slice(&gyro[(f * k + i) * 3..][..3]))
                    .sum::<Vec3>()
                    / w.len() as f64;
                println!(
                    "  IMU {i}: bias {:.4?} vs {:.4?}",
                    mine.as_slice(),
                    b.as_slice()
                );
                assert!((mine - b).norm() < 5e-3, "IMU {i}: {mine:?} vs {b:?}");
            }
        }
    };
    if let Some(dir) = shared_data_or_skip("imu_vicon_neura_sparse_gaittoolbox") {
        check(&read_neura(&dir, "S02-Trial-Walk-1").expect("the trial reads"));
    }
    if let Some(dir) = shared_data_or_skip("imu_omc_ring_chain") {
        let xml = std::fs::read_to_string(dir.join("arm.xml")).expect("arm.xml");
        let chain = read_x_xy(&xml).expect("arm.xml parses");
        check(&read_ring(&dir, &chain, false).expect("trial1 reads"));
    }
}
