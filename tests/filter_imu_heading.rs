//! Heading consistency of IMU-only tracking (issue 20, `FilterConfig::heading_consistent`,
//! `crates/core/src/filter/heading.rs`): gyroscopes and accelerometers never see the whole-body
//! heading, so its σ must never decrease, and the NEES of the base orientation must sit in the
//! 95 % χ² band (the tilt thanks to the mean-reverting base translation, eqs. M1–M4 of
//! `crates/core/src/filter/singer.rs`). The textbook right-error EKF (flag off) shrinks the heading σ and is
//! overconfident. Synthetic IMUs from the model's own measurement model (exact), gyro σ 0.01
//! rad/s, accelerometer σ 0.1 m/s², 100 Hz, 60 s, the initial error drawn from the initial
//! covariance (heading σ 1 rad, every other position σ 0.1). Numbers: docs/imu.md.

#![allow(non_snake_case)]

mod common;

use std::sync::Arc;

use common::*;
use lgekf_core::filter::{Filter, FilterConfig};
use lgekf_core::kinematics::{forward_kinematics, forward_velocities, imu_predictions, Data};
use lgekf_core::lie::{Element, Mat3, Vec3};
use lgekf_core::model::{builtin, Model};
use nalgebra::{DMatrix, DVector, Matrix3};
use rand::rngs::StdRng;
use rand_distr::{Distribution, StandardNormal};

const DT: f64 = 0.01;
const GYRO_STD: f64 = 0.01;
const ACCEL_STD: f64 = 0.1;
/// Initial σ of the heading (rad) and of every other position coordinate (rad or m).
const HEADING_STD: f64 = 1.0;
const POSITION_STD: f64 = 0.1;
const RATE_STD: f64 = 0.1;
const ACCEL_STATE_STD: f64 = 1.0;

/// The base: the spherical or floating joint from the world link.
fn base(model: &Model) -> usize {
    model
        .joints
        .iter()
        .position(|j| j.dof() >= 3 && model.links[j.parent].parent_joint.is_none())
        .expect("a base joint")
}

/// One floating body with one IMU 5 cm off its origin.
fn floating_body() -> Model {
    let urdf = r#"<robot name="body"><link name="world"/><link name="body"/>
        <joint name="root" type="floating"><parent link="world"/><child link="body"/></joint></robot>"#;
    model_from(
        urdf,
        r#"{"imus": [{"name": "imu", "link": "body", "position": [0.05, 0.02, 0.01]}]}"#,
    )
}

/// A known motion: `q(t) = q0 ⊕ φ(t)` per joint with `φ_c(t) = A_c·(sin(w_c·t + s_c) − sin s_c)`
/// (all zero at rest), rates by central differences on the group.
struct Motion {
    q0: Vec<Element>,
    amp: Vec<f64>,
    freq: Vec<f64>,
    phase: Vec<f64>,
}

impl Motion {
    /// At rest (`moving = false`) or moving: every rotation 0.3 rad, the base's heading 0.8 rad
    /// and its translation 0.2 m, at 0.4–1.6 rad/s. The base starts turned by 0.4 rad about the
    /// vertical and slightly tilted; the limbs start off the zero pose.
    fn new(model: &Model, moving: bool, rng: &mut StdRng) -> Motion {
        let p = model.dof;
        let b = base(model);
        let mut q0 = model.zero_configuration();
        let mut tau = [0.0; 6];
        let mut amp = vec![0.0; p];
        for (j, joint) in model.joints.iter().enumerate() {
            let (o, d) = (joint.offset, joint.dof());
            for k in 0..d {
                let translational = d == 6 && k < 3;
                tau[k] = if j == b {
                    [0.0, 0.0, 1.0, 0.05, -0.03, 0.4][k + 6 - d]
                } else if translational {
                    0.0
                } else {
                    0.2 * uniform(rng)
                };
                amp[o + k] = match (moving, j == b, translational) {
                    (false, ..) => 0.0,
                    (true, true, true) => 0.2,
                    (true, true, false) if k + 1 == d => 0.8,
                    _ => 0.3,
                };
            }
            if d > 0 {
                q0[j].rplus_mut(&tau[..d]);
            }
        }
        let freq = (0..p)
            .map(|_| 0.4 + 1.2 * (0.5 + 0.5 * uniform(rng)))
            .collect();
        let phase = (0..p)
            .map(|_| std::f64::consts::PI * uniform(rng))
            .collect();
        Motion {
            q0,
            amp,
            freq,
            phase,
        }
    }

    fn at(&self, model: &Model, t: f64) -> Vec<Element> {
        let mut q = self.q0.clone();
        let mut tau = [0.0; 6];
        for (j, joint) in model.joints.iter().enumerate() {
            let (o, d) = (joint.offset, joint.dof());
            for (k, tk) in tau.iter_mut().enumerate().take(d) {
                let c = o + k;
                *tk =
                    self.amp[c] * ((self.freq[c] * t + self.phase[c]).sin() - self.phase[c].sin());
            }
            if d > 0 {
                q[j].rplus_mut(&tau[..d]);
            }
        }
        q
    }

    /// Body-frame velocity `Log(q(t−h)⁻¹·q(t+h))/2h` (length `dof`).
    fn velocity(&self, model: &Model, t: f64) -> DVector<f64> {
        let h = 1e-5;
        let (a, b) = (self.at(model, t - h), self.at(model, t + h));
        let mut v = DVector::zeros(model.dof);
        for (j, joint) in model.joints.iter().enumerate() {
            let (o, d) = (joint.offset, joint.dof());
            if d > 0 {
                b[j].rminus(&a[j], &mut v.as_mut_slice()[o..o + d]);
            }
        }
        v / (2.0 * h)
    }

    /// `(q, ω, α)` at `t`.
    fn state(&self, model: &Model, t: f64) -> (Vec<Element>, DVector<f64>, DVector<f64>) {
        let h = 1e-4;
        let dv = (self.velocity(model, t + h) - self.velocity(model, t - h)) / (2.0 * h);
        (self.at(model, t), self.velocity(model, t), dv)
    }
}

fn uniform(rng: &mut StdRng) -> f64 {
    2.0 * rand::Rng::gen::<f64>(rng) - 1.0
}

fn config(heading_consistent: bool) -> FilterConfig {
    FilterConfig {
        gyro_std: GYRO_STD,
        accel_std: ACCEL_STD,
        adapt_noise: false,
        auto_reinit: false,
        heading_consistent,
        // The gyroscopes here are unbiased: the bias state's vertical component would only add
        // heading variance (conservative, heading NEES 0.54 at rest) and hide the mechanism.
        estimate_gyro_bias: false,
        ..FilterConfig::default()
    }
}

/// The base-frame up vector of the base's moving frame at configuration `q`.
fn base_up(model: &Model, data: &mut Data, q: &[Element]) -> Vec3 {
    forward_kinematics(model, data, q);
    data.world_R_moving[base(model)].transpose() * Vec3::z()
}

/// The heading direction `u` in the filter's state tangent (length `state_dim`) at its mean.
fn heading_direction(f: &Filter, data: &mut Data) -> DVector<f64> {
    let model = f.model();
    let j = &model.joints[base(model)];
    let mut u = DVector::zeros(f.state_dim());
    let r = j.offset + j.dof() - 3;
    u.rows_mut(r, 3)
        .copy_from(&base_up(model, data, f.configuration()));
    u
}

/// The initial covariance: heading σ `HEADING_STD`, every other position `POSITION_STD`, rates
/// and accelerations `RATE_STD`, `ACCEL_STATE_STD`.
/// The filter's own initial covariance keeps any state beyond `[θ; ω; α]`.
fn initial_covariance(f: &Filter, up: &Vec3) -> DMatrix<f64> {
    let model = f.model();
    let p = model.dof;
    let mut P = covariance_of(f);
    P.view_mut((0, 0), (3 * p, 3 * p)).fill(0.0);
    for i in 0..p {
        P[(i, i)] = POSITION_STD.powi(2);
        P[(p + i, p + i)] = RATE_STD.powi(2);
        P[(2 * p + i, 2 * p + i)] = ACCEL_STATE_STD.powi(2);
    }
    let j = &model.joints[base(model)];
    let r = j.offset + j.dof() - 3;
    let block = Matrix3::identity() * POSITION_STD.powi(2)
        + up * up.transpose() * (HEADING_STD.powi(2) - POSITION_STD.powi(2));
    P.view_mut((r, r), (3, 3)).copy_from(&block);
    P
}

/// The filter's start: the truth less an error drawn from `P0` (truth = mean ⊕ ε).
fn start(model: &Arc<Model>, motion: &Motion, cfg: FilterConfig, rng: &mut StdRng) -> Filter {
    let p = model.dof;
    let (q, w, a) = motion.state(model, 0.0);
    let up = base_up(model, &mut Data::new(model), &q);
    let mut f = filter(model, cfg);
    let P0 = initial_covariance(&f, &up);
    let z = DVector::from_fn(3 * p, |_, _| StandardNormal.sample(rng));
    let eps = P0
        .view((0, 0), (3 * p, 3 * p))
        .into_owned()
        .cholesky()
        .unwrap()
        .l()
        * z;
    let mut mean = q.clone();
    for (j, joint) in model.joints.iter().enumerate() {
        let (o, d) = (joint.offset, joint.dof());
        if d > 0 {
            let minus: Vec<f64> = eps.rows(o, d).iter().map(|v| -v).collect();
            mean[j].rplus_mut(&minus);
        }
    }
    let w = w - eps.rows(p, p);
    let a = a - eps.rows(2 * p, p);
    f.set_state(&mean, w.as_slice(), a.as_slice(), Some(&P0))
        .unwrap();
    f
}

/// Noisy gyroscope and accelerometer samples of the true state.
fn imu_samples(
    model: &Model,
    data: &mut Data,
    state: &(Vec<Element>, DVector<f64>, DVector<f64>),
    rng: &mut StdRng,
) -> (Vec<f64>, Vec<f64>) {
    let (q, w, a) = state;
    forward_kinematics(model, data, q);
    forward_velocities(model, data, q, w.as_slice(), a.as_slice());
    imu_predictions(model, data, &Vec3::new(0.0, 0.0, -9.81));
    let mut gyro: Vec<f64> = data.gyro.iter().flat_map(|g| [g.x, g.y, g.z]).collect();
    let mut accel: Vec<f64> = data.accel.iter().flat_map(|g| [g.x, g.y, g.z]).collect();
    add_noise(&mut gyro, GYRO_STD, rng);
    add_noise(&mut accel, ACCEL_STD, rng);
    (gyro, accel)
}

/// One IMU-only run: per frame, the NEES of the base orientation and the heading σ.
struct Run {
    nees: Vec<f64>,
    /// NEES of the heading part `uᵀe` of the same error against `uᵀPu` (1 dof).
    heading_nees: Vec<f64>,
    heading_std: Vec<f64>,
    /// Smallest `σ_k / σ_{k−1}` over the frames (after each update, and after each prediction).
    min_ratio: f64,
    /// Final heading error (rad, absolute).
    final_heading_error: f64,
    /// Final tilt error (the base rotation error less its heading part, rad) and the filter's
    /// tilt σ (square root of the trace of the tilt block).
    final_tilt: (f64, f64),
}

fn run(model: &Arc<Model>, moving: bool, heading_consistent: bool, seed: u64, secs: f64) -> Run {
    let mut rng = rng(seed);
    let motion = Motion::new(model, moving, &mut rng);
    let mut f = start(model, &motion, config(heading_consistent), &mut rng);
    let (mut truth_data, mut est_data) = (Data::new(model), Data::new(model));
    let n = f.state_dim();
    let mut P = DMatrix::zeros(n, n);
    let b = base(model);
    let rot = model.joints[b].offset + model.joints[b].dof() - 3;
    let heading_var = |f: &Filter, P: &mut DMatrix<f64>, data: &mut Data| {
        f.covariance_into(P.as_mut_slice()).unwrap();
        let u = heading_direction(f, data);
        u.dot(&(&*P * &u))
    };
    let mut last = heading_var(&f, &mut P, &mut est_data).sqrt();
    let mut out = Run {
        nees: Vec::new(),
        heading_nees: Vec::new(),
        heading_std: Vec::new(),
        min_ratio: f64::INFINITY,
        final_heading_error: 0.0,
        final_tilt: (0.0, 0.0),
    };
    let frames = (secs / DT).round() as usize;
    for k in 1..=frames {
        let state = motion.state(model, k as f64 * DT);
        let (gyro, accel) = imu_samples(model, &mut truth_data, &state, &mut rng);
        f.predict(DT).unwrap();
        let predicted = heading_var(&f, &mut P, &mut est_data).sqrt();
        f.update_imu(&gyro, &accel).unwrap();
        let sigma = heading_var(&f, &mut P, &mut est_data).sqrt();
        out.min_ratio = out.min_ratio.min(predicted / last).min(sigma / predicted);
        last = sigma;
        // NEES of the base rotation error log(R̂ᵀR) against its 3×3 block.
        let mut e = [0.0; 6];
        let d = model.joints[b].dof();
        state.0[b].rminus(&f.configuration()[b], &mut e[..d]);
        let e = nalgebra::Vector3::from_column_slice(&e[d - 3..d]);
        let block: Matrix3<f64> = P.fixed_view::<3, 3>(rot, rot).into_owned();
        out.nees.push(e.dot(&(block.try_inverse().unwrap() * e)));
        let up = base_up(model, &mut est_data, f.configuration());
        out.heading_nees
            .push(up.dot(&e).powi(2) / up.dot(&(block * up)));
        out.heading_std.push(sigma);
        if k == frames {
            let h = up.dot(&e);
            let tilt = Matrix3::identity() - up * up.transpose();
            out.final_heading_error = h.abs();
            out.final_tilt = ((e - up * h).norm(), (tilt * block * tilt).trace().sqrt());
        }
    }
    out
}

/// NEES summary over seeds: the per-frame average over `N` runs, its time mean, and the share
/// of frames inside the two-sided 95 % band of a `dof·N`-dof χ² divided by `N`.
#[derive(Debug)]
struct Nees {
    mean: f64,
    in_band: f64,
    band: (f64, f64),
}

impl Nees {
    fn of(runs: &[Run], dof: f64, pick: fn(&Run) -> &Vec<f64>) -> Nees {
        let n = runs.len() as f64;
        let band = (
            chi2_quantile(dof * n, -1.959964) / n,
            chi2_quantile(dof * n, 1.959964) / n,
        );
        let frames = pick(&runs[0]).len();
        let avg: Vec<f64> = (0..frames)
            .map(|k| runs.iter().map(|r| pick(r)[k]).sum::<f64>() / n)
            .collect();
        let inside = avg.iter().filter(|&&v| v >= band.0 && v <= band.1).count();
        Nees {
            mean: avg.iter().sum::<f64>() / frames as f64,
            in_band: inside as f64 / frames as f64,
            band,
        }
    }

    fn inside(&self) -> bool {
        self.mean >= self.band.0 && self.mean <= self.band.1
    }
}

/// Flag on and off over `seeds`, 60 s; prints the numbers of docs/imu.md and asserts them.
fn check(name: &str, model: Model, moving: bool, seeds: &[u64]) {
    let model = Arc::new(model);
    let runs = |on: bool| -> Vec<Run> {
        seeds
            .iter()
            .map(|&s| run(&model, moving, on, s, 60.0))
            .collect()
    };
    let (on, off) = (runs(true), runs(false));
    let what = if moving { "moving" } else { "at rest" };
    let min_ratio = |rs: &[Run]| rs.iter().map(|r| r.min_ratio).fold(f64::INFINITY, f64::min);
    let mean = |rs: &[Run], f: fn(&Run) -> f64| {
        (rs.iter().map(|r| f(r).powi(2)).sum::<f64>() / rs.len() as f64).sqrt()
    };
    let (nees_on, nees_off) = (
        Nees::of(&on, 3.0, |r| &r.nees),
        Nees::of(&off, 3.0, |r| &r.nees),
    );
    let (hn_on, hn_off) = (
        Nees::of(&on, 1.0, |r| &r.heading_nees),
        Nees::of(&off, 1.0, |r| &r.heading_nees),
    );
    for (label, rs, nees, hn) in [
        ("heading_consistent", &on, &nees_on, &hn_on),
        ("textbook", &off, &nees_off, &hn_off),
    ] {
        println!(
            "{name}, {what}, 60 s, {} seeds, {label}: heading σ min step ratio {:.12}, final \
             heading σ {:.3} / error {:.3} (RMS over seeds), final tilt σ {:.3} / error {:.3}; \
             heading NEES {:.2} (band [{:.2}, {:.2}], {:.0} % of frames in it); base \
             orientation NEES {:.1} (band [{:.2}, {:.2}], {:.0} % in it)",
            seeds.len(),
            min_ratio(rs),
            mean(rs, |r| *r.heading_std.last().unwrap()),
            mean(rs, |r| r.final_heading_error),
            mean(rs, |r| r.final_tilt.1),
            mean(rs, |r| r.final_tilt.0),
            hn.mean,
            hn.band.0,
            hn.band.1,
            100.0 * hn.in_band,
            nees.mean,
            nees.band.0,
            nees.band.1,
            100.0 * nees.in_band,
        );
    }
    // The heading σ never decreases with the flag (1e-9 relative) and does without it.
    assert!(min_ratio(&on) >= 1.0 - 1e-9, "{}", min_ratio(&on));
    assert!(min_ratio(&off) < 0.99, "{}", min_ratio(&off));
    // The heading part of the error is consistent with the flag, more overconfident without it
    // (above the band for the skeleton; the floating body's textbook heading NEES is in it since
    // the base motion model reverts, docs/imu.md, although its σ shrinks).
    assert!(hn_on.inside() && hn_on.in_band > 0.9, "{hn_on:?}");
    assert!(hn_off.mean > hn_on.mean, "{hn_off:?} {hn_on:?}");
    // The whole base orientation (tilt included) is consistent with the mean-reverting base
    // translation (eqs. M1–M4): the 3-dof NEES in its band on average and in most (≥ 55 %) of
    // the frames (docs/imu.md; 6–15 % with the white-jerk base, NEES 180–630).
    assert!(nees_on.inside() && nees_on.in_band >= 0.55, "{nees_on:?}");
}

const SEEDS: [u64; 8] = [1, 2, 3, 4, 5, 6, 7, 8];

#[test]
fn floating_body_at_rest() {
    check("floating body", floating_body(), false, &SEEDS);
}

#[test]
fn floating_body_moving() {
    check("floating body", floating_body(), true, &SEEDS);
}

// The built-in skeleton costs about 6 s per 60 s run in the test profile: two seeds.
#[test]
fn builtin_skeleton_at_rest() {
    check(
        "built-in skeleton",
        builtin::full_body(),
        false,
        &SEEDS[..2],
    );
}

#[test]
fn builtin_skeleton_moving() {
    check("built-in skeleton", builtin::full_body(), true, &SEEDS[..2]);
}

/// Mean joint rotation error D_F (eq. 33) of markers (σ 5 mm) + IMUs over 10 s of the moving
/// motion after the first second, and the final base heading σ.
fn fused(model: &Arc<Model>, heading_consistent: bool, seed: u64) -> (f64, f64) {
    let mut rng = rng(seed);
    let motion = Motion::new(model, true, &mut rng);
    let cfg = FilterConfig {
        adapt_noise: true,
        auto_reinit: true,
        ..config(heading_consistent)
    };
    // Started at the truth: the steady state, not the convergence from an initial error.
    let (q, w, a) = motion.state(model, 0.0);
    let mut data = Data::new(model);
    let mut f = filter(model, cfg);
    let P0 = initial_covariance(&f, &base_up(model, &mut data, &q));
    f.set_state(&q, w.as_slice(), a.as_slice(), Some(&P0))
        .unwrap();
    let (mut sum, mut count) = (0.0, 0);
    let nl = model.lie_joint_names.len();
    let mut truth_rot = vec![Mat3::identity(); nl];
    for k in 1..=1000 {
        let t = k as f64 * DT;
        let state = motion.state(model, t);
        let (gyro, accel) = imu_samples(model, &mut data, &state, &mut rng);
        let mut z = markers_at(model, &state.0);
        add_noise(&mut z, 0.005, &mut rng);
        f.predict(DT).unwrap();
        f.update_markers(&z).unwrap();
        f.update_imu(&gyro, &accel).unwrap();
        if t > 1.0 {
            let mut truth = filter(model, FilterConfig::default());
            truth
                .set_state(&state.0, state.1.as_slice(), state.2.as_slice(), None)
                .unwrap();
            truth.joint_rotations(&mut truth_rot).unwrap();
            for (e, g) in rotations(&f).iter().zip(&truth_rot) {
                sum += lgekf_core::analysis::frobenius_rotation_error(e, g);
                count += 1;
            }
        }
    }
    let n = f.state_dim();
    let mut P = DMatrix::zeros(n, n);
    f.covariance_into(P.as_mut_slice()).unwrap();
    let u = heading_direction(&f, &mut data);
    (sum / count as f64, u.dot(&(&P * &u)).sqrt())
}

/// With markers, which see the heading, the flag leaves the tracking error unchanged (2 %).
#[test]
fn markers_and_imus_track_alike_with_and_without_the_flag() {
    let model = Arc::new(builtin::full_body());
    for seed in [1, 2] {
        let (on, sigma_on) = fused(&model, true, seed);
        let (off, sigma_off) = fused(&model, false, seed);
        println!(
            "built-in skeleton, 41 markers + 15 IMUs, moving, seed {seed}: mean D_F {on:.5} \
             (heading_consistent) vs {off:.5} (textbook); final heading σ {sigma_on:.5} vs \
             {sigma_off:.5}"
        );
        assert!((on - off).abs() <= 0.02 * off, "{on} vs {off}");
        assert!(sigma_on < 0.05, "the markers fix the heading: σ {sigma_on}");
    }
}

/// An SO(3) root (the arm's shoulder, from the world-fixed torso) has a heading too: its σ never
/// decreases with the flag; a chain without a free root (the elbow alone) is unchanged by it.
#[test]
fn an_so3_root_keeps_its_heading_and_a_hinge_root_is_unchanged() {
    let layout = r#"{"imus": [
        {"name": "iu", "link": "upper", "position": [0.03, 0.0, -0.15]},
        {"name": "if", "link": "fore", "position": [0.03, 0.0, -0.15]}]}"#;
    let arm = r#"<robot name="arm">
      <link name="torso"/><link name="upper"/><link name="fore"/>
      <joint name="shoulder" type="spherical"><parent link="torso"/><child link="upper"/></joint>
      <joint name="elbow" type="continuous"><origin xyz="0 0 -0.3"/><axis xyz="0 1 0"/><parent link="upper"/><child link="fore"/></joint>
    </robot>"#;
    let model = Arc::new(model_from(arm, layout));
    for moving in [false, true] {
        let on = run(&model, moving, true, 1, 20.0);
        let off = run(&model, moving, false, 1, 20.0);
        println!(
            "arm (SO(3) shoulder), moving {moving}: heading σ min step ratio {:.12} \
             (textbook {:.6}), final σ {:.3} (textbook {:.3})",
            on.min_ratio,
            off.min_ratio,
            on.heading_std.last().unwrap(),
            off.heading_std.last().unwrap()
        );
        assert!(on.min_ratio >= 1.0 - 1e-9, "{}", on.min_ratio);
        assert!(off.min_ratio < 0.999, "{}", off.min_ratio);
    }
    let hinge = r#"<robot name="hinge"><link name="base"/><link name="fore"/>
      <joint name="elbow" type="continuous"><axis xyz="0 1 0"/><parent link="base"/><child link="fore"/></joint>
    </robot>"#;
    let model = Arc::new(model_from(
        hinge,
        r#"{"imus": [{"name": "i", "link": "fore", "position": [0.0, 0.0, -0.2]}]}"#,
    ));
    let track = |on: bool| {
        let mut f = filter(&model, config(on));
        let mut noise = rng(5);
        let mut data = Data::new(&model);
        let mut q = model.zero_configuration();
        for k in 1..=300 {
            let t = k as f64 * DT;
            q[0] = Element::exp(lgekf_core::lie::FactorKind::SO2, &[0.5 * t.sin()]);
            let w = [0.5 * t.cos()];
            let a = [-0.5 * t.sin()];
            let state = (
                q.clone(),
                DVector::from_row_slice(&w),
                DVector::from_row_slice(&a),
            );
            let (gyro, accel) = imu_samples(&model, &mut data, &state, &mut noise);
            f.predict(DT).unwrap();
            f.update_imu(&gyro, &accel).unwrap();
        }
        (f.configuration().to_vec(), covariance_of(&f))
    };
    assert_eq!(track(true), track(false));
}

/// The heading step on a covariance whose reset (eq. 12) is still pending after a marker update
/// (`a = Jᵀu`, `b = J⁻¹u`) equals the step on the settled covariance, keeps `uᵀPu` of the
/// linearisation point (to 1e-12 relative) and corrects nothing along it.
#[test]
fn the_heading_step_through_a_pending_reset_equals_the_settled_one() {
    let model = Arc::new(builtin::full_body());
    let mut rng = rng(9);
    let motion = Motion::new(&model, true, &mut rng);
    let mut f = start(&model, &motion, config(true), &mut rng);
    let mut data = Data::new(&model);
    for k in 1..=20 {
        let state = motion.state(&model, k as f64 * DT);
        let (gyro, accel) = imu_samples(&model, &mut data, &state, &mut rng);
        let mut z = markers_at(&model, &state.0);
        add_noise(&mut z, 0.005, &mut rng);
        f.predict(DT).unwrap();
        f.update_markers(&z).unwrap();
        // `f` keeps the reset pending; `settled` applies it before the IMU update.
        let mut settled = f.clone();
        let before = settled.covariance().clone();
        let u = heading_direction(&settled, &mut data);
        let q_before = settled.configuration().to_vec();
        f.update_imu(&gyro, &accel).unwrap();
        settled.update_imu(&gyro, &accel).unwrap();
        let (a, b) = (covariance_of(&f), covariance_of(&settled));
        let scale = b.amax();
        assert!((&a - &b).amax() <= 1e-10 * scale, "{}", (&a - &b).amax());
        // The correction has no heading component: uᵀ·(q⁺ ⊖ q⁻) = 0 on the base.
        let j = base(&model);
        let mut nu = [0.0; 6];
        f.configuration()[j].rminus(&q_before[j], &mut nu);
        let u6 = u.rows(model.joints[j].offset, 6);
        let along: f64 = (0..6).map(|i| u6[i] * nu[i]).sum();
        assert!(along.abs() < 1e-12, "{along}");
        // uᵀPu is kept through the update and the reset, with u at the new mean.
        let u_new = heading_direction(&f, &mut data);
        let (v0, v1) = (u.dot(&(&before * &u)), u_new.dot(&(&a * &u_new)));
        assert!((v1 - v0).abs() <= 1e-12 * v0, "{v0} -> {v1}");
    }
}
