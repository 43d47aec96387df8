//! Gyroscope bias as filter state (`FilterConfig::estimate_gyro_bias`, docs/imu.md "Gyroscope
//! bias"):
//! - the IMU Jacobian the update uses, bias columns included, equals central differences on the
//!   group of the predicted IMU samples (`Filter::imu_jacobian` vs `Filter::predicted_imu`);
//! - IMU-only at rest, the bias estimate reaches the true bias within 3σ of its covariance in
//!   10 s, and the directions the accelerometer sees (world-horizontal axes) converge;
//! - a still window initialises the bias (`initialize_gyro_bias_from_still`), a moving one is
//!   refused and changes nothing;
//! - on the shared CMU motions (62 dof, 120 Hz) with 15 IMUs whose gyroscope and accelerometer
//!   signals come from the true motion (the library's own `imu_predictions` at the true state,
//!   ω and α by central differences on the group, checked against finite differences of the
//!   sensor poses), a constant gyroscope bias per IMU (σ 0.01 rad/s), white noise (gyro 0.01
//!   rad/s, accelerometer 0.1 m/s²) and 1 mm marker noise: fusing the IMUs with the markers is
//!   never worse than the markers alone, on every sequence and seed (mean D_F and marker MAE),
//!   and with markers at every 4th frame the IMUs help. Without the bias state fusing is worse
//!   (printed).
//!
//! `cargo test --test filter_imu_bias -- --nocapture` prints the table; with
//! `LGEKF_BIAS_FULL=1` it runs all six sequences and five seeds (the table of docs/imu.md).
//!
//! CMU data: data obtained from mocap.cs.cmu.edu, created with funding from NSF EIA-0196217.

#![allow(non_snake_case)] // the math names P, H, world_R_sensor

mod common;

use std::sync::Arc;

use common::*;
use lgekf_core::analysis::frobenius_rotation_error;
use lgekf_core::filter::{Filter, FilterConfig, FilterError};
use lgekf_core::kinematics::{forward_kinematics, forward_velocities, imu_predictions, Data};
use lgekf_core::lie::{Element, Mat3, Vec3, SO3};
use lgekf_core::model::Model;
use lgekf_experiments::cmu::{
    experiment_filter_config, observable_rotation_joints, prior_joints, simulate_markers,
    PRIOR_JERK, SEQUENCES,
};
use nalgebra::DMatrix;
use rand_distr::{Distribution, Normal};

const GYRO_STD: f64 = 0.01;
const ACCEL_STD: f64 = 0.1;
const BIAS_STD: f64 = 0.01;
const MARKER_STD: f64 = 0.001;

/// One CMU sequence: the markers-only model, the same with IMUs, the truth (frames 1..N−1 of the
/// AMC, where the central differences exist), its ω and α, and the true IMU signals.
struct Sequence {
    name: &'static str,
    markers_only: Arc<Model>,
    fused: Arc<Model>,
    truth: Vec<Vec<Element>>,
    omega: Vec<Vec<f64>>,
    alpha: Vec<Vec<f64>>,
    /// True gyro and accelerometer per frame (3·imus each).
    imu: Vec<(Vec<f64>, Vec<f64>)>,
    rate: f64,
    compared: Vec<usize>,
    prior: Vec<String>,
}

/// `b ⊖ a` joint by joint.
fn diff(model: &Model, b: &[Element], a: &[Element]) -> Vec<f64> {
    let mut out = vec![0.0; model.dof];
    for (j, joint) in model.joints.iter().enumerate() {
        let (o, d) = (joint.offset, joint.dof());
        if d > 0 {
            b[j].rminus(&a[j], &mut out[o..o + d]);
        }
    }
    out
}

/// Width (frames, Gaussian σ) of the smoothing that defines the true motion.
const SMOOTHING_FRAMES: f64 = 2.0;

/// The true motion: the AMC frames smoothed on the group, `q̃_k = q_k·Exp(Σ_j w_j·(q_{k+j} ⊖ q_k))`
/// with Gaussian weights (σ [`SMOOTHING_FRAMES`] at 120 Hz, i.e. content above ~10 Hz removed).
/// Central differences of the raw 120 Hz mocap are not the rates of any smooth motion (the hands
/// and the kicking foot jump by 2–10 % of their acceleration against the sensor poses'
/// finite differences); an IMU measures a continuous motion, so the truth here is one.
fn smooth(model: &Model, raw: &[Vec<Element>]) -> Vec<Vec<Element>> {
    let w = (3.0 * SMOOTHING_FRAMES).ceil() as isize;
    let weights: Vec<f64> = (-w..=w)
        .map(|j| (-(j as f64).powi(2) / (2.0 * SMOOTHING_FRAMES.powi(2))).exp())
        .collect();
    let last = raw.len() as isize - 1;
    (0..raw.len())
        .map(|k| {
            let mut tau = vec![0.0; model.dof];
            let mut total = 0.0;
            for (j, wj) in (-w..=w).zip(&weights) {
                let i = k as isize + j;
                if i < 0 || i > last {
                    continue;
                }
                total += wj;
                let d = diff(model, &raw[i as usize], &raw[k]);
                tau.iter_mut().zip(&d).for_each(|(t, v)| *t += wj * v);
            }
            tau.iter_mut().for_each(|t| *t /= total);
            raw[k]
                .iter()
                .zip(&model.joints)
                .map(|(e, joint)| {
                    let (o, d) = (joint.offset, joint.dof());
                    if d == 0 {
                        *e
                    } else {
                        e.rplus(&tau[o..o + d])
                    }
                })
                .collect()
        })
        .collect()
}

/// Loads sequence `k`, its first `frames` frames (all with `None`).
fn load(k: usize, frames: Option<usize>) -> Sequence {
    let (name, asf, amc) = SEQUENCES[k];
    let skel = lgekf_io::read_asf(data_path(&format!("cmu_asf_amc/{asf}"))).unwrap();
    let motion = lgekf_io::read_amc(data_path(&format!("cmu_asf_amc/{amc}")), &skel).unwrap();
    let layout = lgekf_io::cmu_marker_layout(&skel).unwrap();
    let markers_only = Arc::new(skel.lie_model().unwrap().with_layout(&layout).unwrap());
    let fused = Arc::new(lgekf_experiments::support::cmu_with_imus(&skel));
    let raw: Vec<Vec<Element>> = (0..frames.map_or(motion.frames, |f| f.min(motion.frames)))
        .map(|f| motion.configuration(&fused, f).unwrap())
        .collect();
    let all = smooth(&fused, &raw);
    let rate = motion.rate;
    let (mut truth, mut omega, mut alpha, mut imu) = (vec![], vec![], vec![], vec![]);
    let mut data = Data::new(&fused);
    let g = FilterConfig::default().gravity;
    for w in all.windows(3) {
        let (plus, minus) = (diff(&fused, &w[2], &w[1]), diff(&fused, &w[0], &w[1]));
        let om: Vec<f64> = plus
            .iter()
            .zip(&minus)
            .map(|(a, b)| (a - b) * rate / 2.0)
            .collect();
        let al: Vec<f64> = plus
            .iter()
            .zip(&minus)
            .map(|(a, b)| (a + b) * rate * rate)
            .collect();
        forward_kinematics(&fused, &mut data, &w[1]);
        forward_velocities(&fused, &mut data, &w[1], &om, &al);
        imu_predictions(&fused, &mut data, &g);
        let gyro: Vec<f64> = data.gyro.iter().flat_map(|v| [v.x, v.y, v.z]).collect();
        let accel: Vec<f64> = data.accel.iter().flat_map(|v| [v.x, v.y, v.z]).collect();
        truth.push(w[1].clone());
        omega.push(om);
        alpha.push(al);
        imu.push((gyro, accel));
    }
    let compared = observable_rotation_joints(&markers_only, &truth[0]);
    let prior = prior_joints(&markers_only, &truth[0]);
    Sequence {
        name,
        markers_only,
        fused,
        truth,
        omega,
        alpha,
        imu,
        rate,
        compared,
        prior,
    }
}

/// RMS of the difference between the IMU signals of `s` and finite differences of the sensor
/// poses (gyro: `Log(R_kᵀR_{k+1}) − Log(R_kᵀR_{k−1})` over 2·dt; accelerometer: the second
/// difference of the sensor origin less gravity, in the sensor frame), relative to the RMS signal.
fn finite_difference_mismatch(s: &Sequence) -> (f64, f64) {
    let model = &s.fused;
    let g = FilterConfig::default().gravity;
    let mut data = Data::new(model);
    let poses: Vec<Vec<(Mat3, Vec3)>> = s
        .truth
        .iter()
        .map(|q| {
            forward_kinematics(model, &mut data, q);
            model
                .imus
                .iter()
                .map(|imu| {
                    let (r, p) = (data.world_R_link[imu.link], data.world_p_link[imu.link]);
                    let ls = &imu.link_T_sensor;
                    (r * ls.rotation(), p + r * ls.translation())
                })
                .collect()
        })
        .collect();
    let (mut eg, mut sg, mut ea, mut sa) = (0.0, 0.0, 0.0, 0.0);
    for k in 1..poses.len() - 1 {
        for i in 0..model.imus.len() {
            let (r0, p0) = poses[k - 1][i];
            let (r1, p1) = poses[k][i];
            let (r2, p2) = poses[k + 1][i];
            let log = |m: Mat3| SO3::from_matrix(&m).log();
            let w = (log(r1.transpose() * r2) - log(r1.transpose() * r0)) * (s.rate / 2.0);
            let a = r1.transpose() * ((p2 - 2.0 * p1 + p0) * s.rate * s.rate - g);
            let (gyro, accel) = &s.imu[k];
            let gm = Vec3::from_column_slice(&gyro[3 * i..3 * i + 3]);
            let am = Vec3::from_column_slice(&accel[3 * i..3 * i + 3]);
            eg += (gm - w).norm_squared();
            sg += gm.norm_squared();
            ea += (am - a).norm_squared();
            sa += am.norm_squared();
        }
    }
    ((eg / sg).sqrt(), (ea / sa).sqrt())
}

/// Mean D_F over the compared joints and frames, marker MAE (mm) against the true markers.
#[derive(Clone, Copy, Debug)]
struct Score {
    df: f64,
    mae: f64,
}

#[derive(Clone, Copy, PartialEq, Eq)]
enum Mode {
    MarkersOnly,
    FusedBias,
    FusedNoBias,
}

/// Runs one filter over the sequence (markers at every `step`-th frame, IMUs at every frame
/// when fused) from the true frame with its true velocity; errors after every frame.
fn run(s: &Sequence, mode: Mode, step: usize, seed: u64) -> Score {
    let (true_markers, noisy) =
        simulate_markers(&s.markers_only, &s.truth, MARKER_STD, seed).expect("markers");
    let mut rng = rng(1000 + seed);
    let k = s.fused.imus.len();
    let bias_dist = Normal::new(0.0, BIAS_STD).unwrap();
    let bias: Vec<f64> = (0..3 * k).map(|_| bias_dist.sample(&mut rng)).collect();
    let config = FilterConfig {
        estimate_gyro_bias: mode == Mode::FusedBias,
        gyro_std: GYRO_STD,
        accel_std: ACCEL_STD,
        ..experiment_filter_config(MARKER_STD, &s.prior, PRIOR_JERK)
    };
    let model = if mode == Mode::MarkersOnly {
        &s.markers_only
    } else {
        &s.fused
    };
    let mut f = Filter::new(model.clone(), config).unwrap();
    let zeros = vec![0.0; model.dof];
    f.set_state(&s.truth[0], &s.omega[0], &zeros, None).unwrap();
    let dt = 1.0 / s.rate;
    let mut pred = vec![0.0; 3 * model.markers.len()];
    let (mut df_sum, mut df_n, mut mae_sum, mut mae_n) = (0.0, 0usize, 0.0, 0usize);
    let (mut gyro, mut accel) = (vec![0.0; 3 * k], vec![0.0; 3 * k]);
    for (t, q_true) in s.truth.iter().enumerate() {
        if t > 0 && f.predict(dt).is_err() {
            return Score {
                df: f64::INFINITY,
                mae: f64::INFINITY,
            };
        }
        let mut ok = true;
        if t % step == 0 {
            ok &= f.update_markers(&noisy[t]).is_ok();
        }
        if mode != Mode::MarkersOnly {
            gyro.copy_from_slice(&s.imu[t].0);
            accel.copy_from_slice(&s.imu[t].1);
            for (g, b) in gyro.iter_mut().zip(&bias) {
                *g += b;
            }
            add_noise(&mut gyro, GYRO_STD, &mut rng);
            add_noise(&mut accel, ACCEL_STD, &mut rng);
            ok &= f.update_imu(&gyro, &accel).is_ok();
        }
        if !ok {
            return Score {
                df: f64::INFINITY,
                mae: f64::INFINITY,
            };
        }
        for &j in &s.compared {
            let rot = |e: &Element| match e {
                Element::SO3(r) => *r.matrix(),
                Element::SE3(x) => *x.rotation(),
                _ => Mat3::identity(),
            };
            df_sum += frobenius_rotation_error(&rot(&f.configuration()[j]), &rot(&q_true[j]));
            df_n += 1;
        }
        f.predicted_markers(&mut pred).unwrap();
        for (p, m) in pred.chunks_exact(3).zip(true_markers[t].chunks_exact(3)) {
            mae_sum +=
                1e3 * Vec3::from_column_slice(p).metric_distance(&Vec3::from_column_slice(m));
            mae_n += 1;
        }
    }
    Score {
        df: df_sum / df_n as f64,
        mae: mae_sum / mae_n as f64,
    }
}

/// The comparison on the CMU motions; asserts fused ≤ markers-only on every sequence and seed,
/// and that the IMUs help with sparse markers.
#[test]
fn fused_biased_imus_are_never_worse_than_markers_alone_on_cmu_motion() {
    let Some(_) = shared_data_or_skip("cmu_asf_amc") else {
        return;
    };
    let full = std::env::var("LGEKF_BIAS_FULL").is_ok_and(|v| v == "1");
    // In CI: the walk, a kick and the pirouette (the fastest), two seeds each.
    // LGEKF_BIAS_SEQUENCES=3,4 picks sequences (indices into SEQUENCES) for a partial full run.
    let picked: Option<Vec<usize>> = std::env::var("LGEKF_BIAS_SEQUENCES")
        .ok()
        .map(|v| v.split(',').filter_map(|k| k.trim().parse().ok()).collect());
    let sequences: Vec<usize> = match picked {
        Some(p) => p,
        None if full => (0..SEQUENCES.len()).collect(),
        None => vec![5, 0, 3],
    };
    let seeds: Vec<u64> = if full { (1..=5).collect() } else { vec![1, 2] };
    println!(
        "| sequence | seed | markers | mean D_F markers-only / +IMU bias state / +IMU no bias \
         | marker MAE mm markers-only / +IMU bias / +IMU no bias |\n|---|---|---|---|---|"
    );
    let mut totals = [[0.0f64; 2]; 3];
    // In CI the first 2 s of each (all frames with LGEKF_BIAS_FULL=1).
    let frames = if full { None } else { Some(240) };
    for &k in &sequences {
        let s = load(k, frames);
        let (g_rel, a_rel) = finite_difference_mismatch(&s);
        println!(
            "<!-- {}: IMU signals vs finite differences of the sensor poses: gyro {:.1e}, accel \
             {:.1e} (relative RMS) -->",
            s.name, g_rel, a_rel
        );
        assert!(
            g_rel < 0.01 && a_rel < 0.01,
            "{}: IMU signals disagree with the sensor poses: gyro {g_rel:.2e}, accel {a_rel:.2e}",
            s.name
        );
        for &seed in &seeds {
            for (step, label) in [(1, "every frame"), (4, "every 4th")] {
                let (m, (b, nb)) = std::thread::scope(|scope| {
                    let m = scope.spawn(|| run(&s, Mode::MarkersOnly, step, seed));
                    let b = run(&s, Mode::FusedBias, step, seed);
                    let nb = run(&s, Mode::FusedNoBias, step, seed);
                    (m.join().expect("markers-only run"), (b, nb))
                });
                println!(
                    "| {} | {seed} | {label} | {:.4} / {:.4} / {:.4} | {:.2} / {:.2} / {:.2} |",
                    s.name, m.df, b.df, nb.df, m.mae, b.mae, nb.mae
                );
                for (t, sc) in totals.iter_mut().zip([m, b, nb]) {
                    t[0] += sc.df;
                    t[1] += sc.mae;
                }
                assert!(
                    b.df <= m.df && b.mae <= m.mae,
                    "{} seed {seed} markers {label}: fused with bias state ({:.4}, {:.2} mm) is \
                     worse than markers alone ({:.4}, {:.2} mm)",
                    s.name,
                    b.df,
                    b.mae,
                    m.df,
                    m.mae
                );
                if step > 1 {
                    assert!(
                        b.df < 0.8 * m.df && b.mae < 0.8 * m.mae,
                        "{} seed {seed}: with sparse markers the IMUs do not help ({:.4} vs {:.4})",
                        s.name,
                        b.df,
                        m.df
                    );
                }
            }
        }
    }
    // The bias state is what makes the fusion safe: without it the biased gyroscopes cost
    // accuracy on average.
    assert!(
        totals[1][0] < totals[2][0],
        "the bias state does not improve D_F on average: {totals:?}"
    );
}

/// One spherical body with one tilted IMU at rest: gyro = bias + noise, accelerometer = the
/// reaction to gravity + noise, 100 Hz for 10 s, IMU only. Returns the filter.
fn at_rest(bias: [f64; 3], seed: u64) -> (Filter, Mat3) {
    let model = Arc::new(model_from(
        r#"<robot name="body"><link name="world"/><link name="body"/>
        <joint name="root" type="spherical"><parent link="world"/><child link="body"/></joint></robot>"#,
        r#"{"imus": [{"name": "imu", "link": "body", "position": [0.05, 0.02, 0.01], "rpy": [0.2, -0.1, 0.4]}]}"#,
    ));
    let config = FilterConfig {
        gyro_std: GYRO_STD,
        accel_std: ACCEL_STD,
        initial_position_std: 0.1,
        initial_velocity_std: 0.05,
        initial_acceleration_std: 0.5,
        jerk_rotation: 1.0,
        ..FilterConfig::default()
    };
    let mut f = Filter::new(model.clone(), config.clone()).unwrap();
    let pose = SO3::exp(&Vec3::new(0.4, -0.3, 0.8));
    f.set_state(&[Element::SO3(pose)], &[0.0; 3], &[0.0; 3], None)
        .unwrap();
    let mut data = Data::new(&model);
    let q = [Element::SO3(pose)];
    forward_kinematics(&model, &mut data, &q);
    forward_velocities(&model, &mut data, &q, &[0.0; 3], &[0.0; 3]);
    imu_predictions(&model, &mut data, &config.gravity);
    let accel0 = data.accel[0];
    let sensor = data.world_R_link[model.imus[0].link] * model.imus[0].link_T_sensor.rotation();
    let mut rng = rng(seed);
    for t in 0..1000 {
        if t > 0 {
            f.predict(0.01).unwrap();
        }
        let mut g = bias.to_vec();
        let mut a = accel0.as_slice().to_vec();
        add_noise(&mut g, GYRO_STD, &mut rng);
        add_noise(&mut a, ACCEL_STD, &mut rng);
        assert_eq!(f.update_imu(&g, &a).unwrap(), 1);
    }
    (f, sensor)
}

#[test]
fn imu_only_at_rest_the_bias_converges_to_the_truth_within_three_sigma() {
    for (seed, bias) in [
        (1, [0.012, -0.007, 0.004]),
        (2, [-0.015, 0.009, -0.011]),
        (3, [0.003, 0.018, 0.008]),
    ] {
        let (mut f, world_R_sensor) = at_rest(bias, seed);
        let est = f.gyro_bias().to_vec();
        let n = f.state_dim();
        let P = f.covariance().clone();
        let Pb = P.view((n - 3, n - 3), (3, 3)).into_owned();
        for e in 0..3 {
            let sigma = Pb[(e, e)].sqrt();
            let err = est[e] - bias[e];
            println!(
                "seed {seed} axis {e}: bias {:.4}, estimate {:.4}, σ {sigma:.1e}",
                bias[e], est[e]
            );
            assert!(
                err.abs() <= 3.0 * sigma,
                "seed {seed} axis {e}: error {err:.2e} > 3σ {sigma:.2e}"
            );
        }
        // The world-horizontal bias components (which tilt the sensor against gravity) are
        // observable: their σ is far below the initial 0.02 rad/s and their error small. The
        // vertical one (heading rate) is not, IMU-only: it keeps its σ (consistency above).
        let err = nalgebra::Vector3::from_iterator((0..3).map(|e| est[e] - bias[e]));
        let world_err = world_R_sensor * err;
        let world_P = world_R_sensor * Pb * world_R_sensor.transpose();
        for e in 0..2 {
            let sigma = world_P[(e, e)].sqrt();
            println!(
                "seed {seed} world axis {e}: error {:.1e}, σ {sigma:.1e}",
                world_err[e]
            );
            assert!(
                sigma < 0.1 * 0.02,
                "world axis {e}: σ {sigma:.1e} did not converge"
            );
            assert!(
                world_err[e].abs() < 3e-3,
                "world axis {e}: error {:.1e}",
                world_err[e]
            );
        }
    }
}

/// Central differences on the group of `Filter::predicted_imu` against `Filter::imu_jacobian`,
/// every column (θ, ω, α, b), at a CMU pose in motion with a nonzero bias.
#[test]
fn imu_jacobian_bias_columns_equal_central_differences() {
    let Some(_) = shared_data_or_skip("cmu_asf_amc") else {
        return;
    };
    let s = load(5, Some(60));
    let t = 40;
    let mut f = Filter::new(s.fused.clone(), FilterConfig::default()).unwrap();
    let (p, k, n) = (s.fused.dof, s.fused.imus.len(), f.state_dim());
    assert_eq!(n, 3 * p + 3 * k);
    let b0: Vec<f64> = (0..3 * k)
        .map(|i| 0.02 * ((i as f64) * 1.3).cos())
        .collect();
    let (q0, w0, a0) = (&s.truth[t], &s.omega[t], &s.alpha[t]);
    f.set_state(q0, w0, a0, None).unwrap();
    f.set_gyro_bias(&b0, None).unwrap();
    let mut H = DMatrix::zeros(6 * k, n);
    f.imu_jacobian(&mut H).unwrap();
    let eval = |f: &mut Filter, c: usize, h: f64| -> Vec<f64> {
        let (mut q, mut w, mut a, mut b) = (q0.clone(), w0.clone(), a0.clone(), b0.clone());
        if c < p {
            let joint = s
                .fused
                .joints
                .iter()
                .position(|j| (j.offset..j.offset + j.dof()).contains(&c))
                .unwrap();
            let o = s.fused.joints[joint].offset;
            let mut tau = vec![0.0; s.fused.joints[joint].dof()];
            tau[c - o] = h;
            q[joint] = q[joint].rplus(&tau);
        } else if c < 2 * p {
            w[c - p] += h;
        } else if c < 3 * p {
            a[c - 2 * p] += h;
        } else {
            b[c - 3 * p] += h;
        }
        f.set_state(&q, &w, &a, None).unwrap();
        f.set_gyro_bias(&b, None).unwrap();
        let mut out = vec![0.0; 6 * k];
        f.predicted_imu(&mut out).unwrap();
        out
    };
    let h = 1e-6;
    let (mut worst_bias, mut worst, mut scale) = (0.0f64, 0.0f64, 0.0f64);
    for c in 0..n {
        let (plus, minus) = (eval(&mut f, c, h), eval(&mut f, c, -h));
        for r in 0..6 * k {
            let fd = (plus[r] - minus[r]) / (2.0 * h);
            let e = (fd - H[(r, c)]).abs();
            scale = scale.max(H[(r, c)].abs());
            if c >= 3 * p {
                worst_bias = worst_bias.max(e);
            } else {
                worst = worst.max(e);
            }
        }
    }
    println!(
        "bias columns: max |FD − H| {worst_bias:.1e}; others {worst:.1e} (max |H| {scale:.1e})"
    );
    assert!(worst_bias < 1e-7, "bias columns differ by {worst_bias:e}");
    assert!(worst < 1e-5 * scale, "motion columns differ by {worst:e}");
    // Each bias column is I on its own IMU's gyroscope rows and zero elsewhere.
    for c in 3 * p..n {
        let (imu, axis) = ((c - 3 * p) / 3, (c - 3 * p) % 3);
        for r in 0..6 * k {
            let want = if r == 6 * imu + axis { 1.0 } else { 0.0 };
            assert_eq!(H[(r, c)], want, "H[{r}, {c}]");
        }
    }
}

#[test]
fn a_still_window_initialises_the_bias_and_a_moving_one_is_refused() {
    let (mut f, _) = at_rest([0.0; 3], 9);
    let before = (f.gyro_bias().to_vec(), covariance_of(&f));
    let mut rng = rng(4);
    let truth = [0.011, -0.006, 0.009];
    let mut window: Vec<f64> = (0..50).flat_map(|_| truth).collect();
    add_noise(&mut window, GYRO_STD, &mut rng);
    // A turn of 0.5 rad/s in the middle: refused, nothing changes.
    let mut moving = window.clone();
    for v in moving[60..90].iter_mut() {
        *v += 0.5;
    }
    assert!(matches!(
        f.initialize_gyro_bias_from_still(&moving),
        Err(FilterError::OutOfRange { .. })
    ));
    assert!(matches!(
        f.initialize_gyro_bias_from_still(&window[..10]),
        Err(FilterError::SizeMismatch { .. })
    ));
    assert_eq!(f.gyro_bias(), &before.0[..]);
    assert_eq!(covariance_of(&f), before.1);
    assert_eq!(f.initialize_gyro_bias_from_still(&window).unwrap(), 1);
    let n = f.state_dim();
    let cov = covariance_of(&f);
    for e in 0..3 {
        let sigma = cov[(n - 3 + e, n - 3 + e)].sqrt();
        assert!((f.gyro_bias()[e] - truth[e]).abs() < 3.0 * sigma.max(GYRO_STD / 50f64.sqrt()));
        assert!(sigma < 0.003, "σ {sigma}");
        // Uncorrelated with the motion state.
        assert!((0..n - 3).all(|c| cov[(n - 3 + e, c)] == 0.0));
    }
    // Without bias state the call is an error.
    let model = f.model().clone();
    let mut off = Filter::new(
        model,
        FilterConfig {
            estimate_gyro_bias: false,
            ..FilterConfig::default()
        },
    )
    .unwrap();
    assert_eq!(off.state_dim(), 9);
    assert!(off.gyro_bias().is_empty());
    assert!(matches!(
        off.initialize_gyro_bias_from_still(&window),
        Err(FilterError::InvalidConfig(_))
    ));
}
