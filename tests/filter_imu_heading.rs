//! Heading consistency of IMU-only tracking (issue 20, `FilterConfig::heading_consistent`,
//! `crates/core/src/filter/heading.rs`): gyroscopes and accelerometers never see the whole-body
//! heading, so its σ must never decrease, and the NEES of the base orientation must sit in the
//! 95 % χ² band. The textbook right-error EKF (flag off) shrinks the heading σ and is
//! overconfident. Synthetic IMUs from the model's own measurement model (exact), gyro σ 0.01
//! rad/s, accelerometer σ 0.1 m/s², 100 Hz, 60 s, the initial error drawn from the initial
//! covariance (heading σ 1 rad, every other position σ 0.1). Numbers: docs/imu.md.

mod common;

use std::sync::Arc;

use common::*;
use lgekf_core::filter::{Filter, FilterConfig};
use lgekf_core::kinematics::{
    forward_kinematics, forward_velocities, imu_predictions, marker_positions, Data,
};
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
            for k in 0..d {
                let c = o + k;
                tau[k] =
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
        ..FilterConfig::default()
    }
}

/// The base-frame up vector of the base's moving frame at configuration `q`.
fn base_up(model: &Model, data: &mut Data, q: &[Element]) -> Vec3 {
    forward_kinematics(model, data, q);
    data.world_R_moving[base(model)].transpose() * Vec3::z()
}

/// The heading direction `u` in the state tangent (length `3·dof`) at `q`.
fn heading_direction(model: &Model, data: &mut Data, q: &[Element]) -> DVector<f64> {
    let j = &model.joints[base(model)];
    let mut u = DVector::zeros(3 * model.dof);
    let r = j.offset + j.dof() - 3;
    u.rows_mut(r, 3).copy_from(&base_up(model, data, q));
    u
}

/// The initial covariance: heading σ `HEADING_STD`, every other position `POSITION_STD`, rates
/// and accelerations `RATE_STD`, `ACCEL_STATE_STD`.
fn initial_covariance(model: &Model, up: &Vec3) -> DMatrix<f64> {
    let p = model.dof;
    let mut P = DMatrix::zeros(3 * p, 3 * p);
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
    let P0 = initial_covariance(model, &up);
    let z = DVector::from_fn(3 * p, |_, _| StandardNormal.sample(rng));
    let eps = P0.clone().cholesky().unwrap().l() * z;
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
    let mut f = filter(model, cfg);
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
    heading_std: Vec<f64>,
    /// Smallest `σ_k / σ_{k−1}` over the frames (after each update, and after each prediction).
    min_ratio: f64,
    /// Final heading error (rad, absolute).
    final_heading_error: f64,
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
        let u = heading_direction(model, data, f.configuration());
        u.dot(&(&*P * &u))
    };
    let mut last = heading_var(&f, &mut P, &mut est_data).sqrt();
    let mut out = Run {
        nees: Vec::new(),
        heading_std: Vec::new(),
        min_ratio: f64::INFINITY,
        final_heading_error: 0.0,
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
        if std::env::var("HEADING_DEBUG").is_ok()
            && (predicted / last < 1.0 - 1e-9 || sigma / predicted < 1.0 - 1e-9)
            && k < 50
        {
            println!(
                "k {k}: predict ratio {:.12} update ratio {:.12}",
                predicted / last,
                sigma / predicted
            );
        }
        last = sigma;
        // NEES of the base rotation error log(R̂ᵀR) against its 3×3 block.
        let mut e = [0.0; 6];
        let d = model.joints[b].dof();
        state.0[b].rminus(&f.configuration()[b], &mut e[..d]);
        let e = nalgebra::Vector3::from_column_slice(&e[d - 3..d]);
        let block: Matrix3<f64> = P.fixed_view::<3, 3>(rot, rot).into_owned();
        out.nees.push(e.dot(&(block.try_inverse().unwrap() * e)));
        out.heading_std.push(sigma);
        if std::env::var("HEADING_DEBUG").is_ok() && k % 1000 == 0 {
            let u = base_up(model, &mut est_data, f.configuration());
            let h = u.dot(&e);
            let tilt = e - u * h;
            let pt = (Matrix3::identity() - u * u.transpose())
                * block
                * (Matrix3::identity() - u * u.transpose());
            println!("k {k}: heading err {h:.4} σ {sigma:.4}; tilt err {:.4} tilt σ (trace^½) {:.4}; nees {:.1}", tilt.norm(), pt.trace().sqrt(), out.nees.last().unwrap());
        }
        if k == frames {
            let up_true = base_up(model, &mut truth_data, &state.0);
            let r_est: Mat3 = est_data.world_R_moving[b];
            forward_kinematics(model, &mut truth_data, &state.0);
            let r_true: Mat3 = truth_data.world_R_moving[b];
            // The heading part of the world-frame error Log(R·R̂ᵀ).
            let err = lgekf_core::lie::SO3::from_matrix(&(r_true * r_est.transpose())).log();
            let _ = up_true;
            out.final_heading_error = err.z.abs();
        }
    }
    out
}

/// NEES summary over seeds: the per-frame average over `N` runs, its time mean, and the share
/// of frames inside the two-sided 95 % band of a `3N`-dof χ² divided by `N`.
struct Nees {
    mean: f64,
    in_band: f64,
    band: (f64, f64),
}

fn summarise(runs: &[Run]) -> Nees {
    let n = runs.len() as f64;
    let band = (
        chi2_quantile(3.0 * n, -1.959964) / n,
        chi2_quantile(3.0 * n, 1.959964) / n,
    );
    let frames = runs[0].nees.len();
    let avg: Vec<f64> = (0..frames)
        .map(|k| runs.iter().map(|r| r.nees[k]).sum::<f64>() / n)
        .collect();
    let inside = avg.iter().filter(|&&v| v >= band.0 && v <= band.1).count();
    Nees {
        mean: avg.iter().sum::<f64>() / frames as f64,
        in_band: inside as f64 / frames as f64,
        band,
    }
}

const SEEDS: [u64; 4] = [1, 2, 3, 4];

fn check(name: &str, model: Model, secs: f64) {
    let model = Arc::new(model);
    for moving in [false, true] {
        let on: Vec<Run> = SEEDS
            .iter()
            .map(|&s| run(&model, moving, true, s, secs))
            .collect();
        let off: Vec<Run> = SEEDS
            .iter()
            .map(|&s| run(&model, moving, false, s, secs))
            .collect();
        let (son, soff) = (summarise(&on), summarise(&off));
        let what = if moving { "moving" } else { "at rest" };
        let min_on = on.iter().map(|r| r.min_ratio).fold(f64::INFINITY, f64::min);
        let min_off = off
            .iter()
            .map(|r| r.min_ratio)
            .fold(f64::INFINITY, f64::min);
        let last = |rs: &[Run]| {
            rs.iter()
                .map(|r| *r.heading_std.last().unwrap())
                .fold(f64::INFINITY, f64::min)
        };
        let herr = |rs: &[Run]| rs.iter().map(|r| r.final_heading_error).fold(0.0, f64::max);
        println!(
            "{name}, {what}, {secs} s, {} seeds: NEES band [{:.2}, {:.2}]; heading_consistent: mean NEES {:.2}, {:.0} % of frames in band, heading σ min ratio {:.12}, final σ ≥ {:.3}, |heading error| ≤ {:.3}; textbook: mean NEES {:.1}, {:.0} % in band, min ratio {:.6}, final σ ≥ {:.3}, |heading error| ≤ {:.3}",
            SEEDS.len(),
            son.band.0,
            son.band.1,
            son.mean,
            100.0 * son.in_band,
            min_on,
            last(&on),
            herr(&on),
            soff.mean,
            100.0 * soff.in_band,
            min_off,
            last(&off),
            herr(&off),
        );
    }
}

#[test]
fn probe() {
    if let Ok(s) = std::env::var("HEADING_DEBUG") {
        let m = Arc::new(if s == "b" {
            builtin::full_body()
        } else {
            floating_body()
        });
        for on in [true, false] {
            println!("on = {on}");
            run(&m, false, on, 1, 20.0);
        }
        return;
    }
    check("floating body", floating_body(), 60.0);
    check("built-in skeleton", builtin::full_body(), 60.0);
}

#[allow(dead_code)]
fn unused(_: &mut Data) {
    let _ = marker_positions;
}
