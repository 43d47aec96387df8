//! The paper's simulations (IV.A gimbal lock, Figs. 3–5 and 10; IV.B observability, Figs. 6–7),
//! each with the paper's settings ([`Setting::Paper`]) and the project's ([`Setting::Project`]).
//! `src/bin/paper.rs` prints and plots them; `tests/filter_gimbal_lock.rs` and
//! `tests/filter_observability.rs` assert on them.
//!
//! Paper settings, where the paper states them: 100 Hz, noise-free markers, marker noise 0.01
//! read as σ = 0.01 m (IV.B), identity initial covariance, a textbook filter (fixed noise, no
//! gate, no re-initialisation, one update step), the UKF with `2n + 1` sigma points. The
//! observability run reads η = 1 as the white-jerk intensity ([`PAPER_OBSERVABILITY_JERK`]); the
//! gimbal-lock run's is not stated and uses [`PAPER_GIMBAL_JERK`] (the one tuning of 20 tried
//! in issue 21 where a baseline loses track).

use std::sync::Arc;

use nalgebra::DMatrix;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rand_distr::{Distribution, Normal};

use lgekf_core::analysis::{frobenius_rotation_error, marker_mae_mm};
use lgekf_core::filter::{Filter, FilterConfig, MarkerUpdate};
use lgekf_core::kinematics::{forward_kinematics, marker_jacobians, marker_positions, Data};
use lgekf_core::lie::{Element, Mat3, Vec3, SO3};
use lgekf_core::model::{EulerOrder, Model, SensorLayout, UrdfOptions};

/// Which settings a run uses (see the module docs).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Setting {
    /// The paper's settings where it states them.
    Paper,
    /// The project's settings (the ones `tests/` used before issue 21).
    Project,
}

/// The paper's three filters (the UKF in both sigma-point sets).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Baseline {
    /// LG-EKF on SO(3).
    LieEkf,
    /// EKF on XYZ Euler angles.
    EulerEkf,
    /// UKF on XYZ Euler angles, spherical cubature (`2n` points, the project's default).
    EulerUkf2n,
    /// UKF on XYZ Euler angles, `2n + 1` points (κ = [`PAPER_UKF_KAPPA`]).
    EulerUkf2n1,
}

impl Baseline {
    /// All four, in table order.
    pub const ALL: [Baseline; 4] = [
        Baseline::LieEkf,
        Baseline::EulerEkf,
        Baseline::EulerUkf2n,
        Baseline::EulerUkf2n1,
    ];

    /// Short name for tables and legends.
    pub fn name(self) -> &'static str {
        match self {
            Baseline::LieEkf => "LG-EKF",
            Baseline::EulerEkf => "Euler EKF",
            Baseline::EulerUkf2n => "UKF 2n",
            Baseline::EulerUkf2n1 => "UKF 2n+1",
        }
    }

    fn euler(self) -> bool {
        self != Baseline::LieEkf
    }
}

/// κ of the paper-mode UKF (`2n + 1` points) on the gimbal joint's Euler state (n = 9): κ = n/2,
/// so `n + κ = 3n/2` and the centre weighs 1/3 (the paper does not state its κ).
pub const PAPER_UKF_KAPPA: f64 = 4.5;
/// Rotational white-jerk intensity of the paper-mode gimbal run ((rad/s³)²·s).
pub const PAPER_GIMBAL_JERK: f64 = 1e6;
/// η, the rotational white-jerk intensity of the paper-mode observability run ((rad/s³)²·s).
pub const PAPER_OBSERVABILITY_JERK: f64 = 1.0;
/// Sampling rate of both simulations (Hz).
pub const SIM_RATE: f64 = 100.0;

fn model_from(urdf: &str, layout: &str) -> Model {
    let model = Model::from_urdf_str(urdf, &UrdfOptions::default()).expect("urdf");
    let layout = SensorLayout::from_json_str(layout).expect("layout");
    model.with_layout(&layout).expect("layout applies")
}

/// Quintic 0 → 1 over τ ∈ [0, 1], zero end velocity and acceleration.
pub fn quintic(tau: f64) -> f64 {
    let t = tau.clamp(0.0, 1.0);
    t * t * t * (10.0 - 15.0 * t + 6.0 * t * t)
}

fn rot(axis: [f64; 3], angle: f64) -> Mat3 {
    *SO3::from_axis_angle(&Vec3::from(axis), angle).matrix()
}

/// The gimbal-lock scenario's marker offsets on the body: seed 0 is the project's fixed pair,
/// other seeds draw two offsets with coordinates in ±0.3 m and norm ≥ 0.1 m, not collinear with
/// the joint (so the rotation stays observable).
pub fn gimbal_markers(seed: u64) -> [[f64; 3]; 2] {
    if seed == 0 {
        return [[0.3, 0.0, 0.1], [0.0, 0.2, 0.25]];
    }
    let mut r = StdRng::seed_from_u64(seed);
    loop {
        let mut draw = || {
            Vec3::new(
                r.gen_range(-0.3..0.3),
                r.gen_range(-0.3..0.3),
                r.gen_range(-0.3..0.3),
            )
        };
        let (a, b) = (draw(), draw());
        if a.norm() >= 0.1 && b.norm() >= 0.1 && a.cross(&b).norm() >= 0.3 * a.norm() * b.norm() {
            return [a.into(), b.into()];
        }
    }
}

/// One spherical joint with two markers at `offsets` (IV.A).
pub fn gimbal_model(offsets: &[[f64; 3]; 2]) -> Model {
    let urdf = r#"<robot name="gimbal">
      <link name="base"/><link name="body"/>
      <joint name="ball" type="spherical"><origin xyz="0 0 0" rpy="0 0 0"/>
        <parent link="base"/><child link="body"/></joint>
    </robot>"#;
    let [a, b] = offsets;
    let layout = format!(
        r#"{{"markers": [
        {{"name": "m1", "link": "body", "position": [{}, {}, {}]}},
        {{"name": "m2", "link": "body", "position": [{}, {}, {}]}}]}}"#,
        a[0], a[1], a[2], b[0], b[1], b[2]
    );
    model_from(urdf, &layout)
}

/// The truth of IV.A: quintic 0 → π/2 about world y in 1 s, then 0 → π/2 about world z in 1 s.
pub fn gimbal_truth(t: f64) -> Mat3 {
    let half_pi = std::f64::consts::FRAC_PI_2;
    rot([0.0, 0.0, 1.0], half_pi * quintic(t - 1.0)) * rot([0.0, 1.0, 0.0], half_pi * quintic(t))
}

/// The gimbal-lock run's filter settings.
pub fn gimbal_config(setting: Setting, baseline: Baseline) -> FilterConfig {
    let update = if matches!(baseline, Baseline::EulerUkf2n | Baseline::EulerUkf2n1) {
        MarkerUpdate::Ukf
    } else {
        MarkerUpdate::Ekf
    };
    let kappa = if baseline == Baseline::EulerUkf2n1 {
        PAPER_UKF_KAPPA
    } else {
        0.0
    };
    match setting {
        Setting::Paper => FilterConfig {
            marker_std: 0.01,
            jerk_rotation: PAPER_GIMBAL_JERK,
            initial_position_std: 1.0,
            initial_velocity_std: 1.0,
            initial_acceleration_std: 1.0,
            marker_update: update,
            ukf_kappa: kappa,
            adapt_noise: false,
            gate_chi2: f64::INFINITY,
            auto_reinit: false,
            ..FilterConfig::default()
        },
        Setting::Project => FilterConfig {
            marker_std: 1e-4,
            jerk_rotation: 1e4,
            initial_position_std: 1e-3,
            initial_velocity_std: 1e-3,
            initial_acceleration_std: 1e-3,
            marker_update: update,
            ukf_kappa: kappa,
            ..FilterConfig::default()
        },
    }
}

/// One gimbal-lock run (Figs. 3–4): per step at [`SIM_RATE`] over 2 s.
#[derive(Clone, Debug)]
pub struct GimbalRun {
    /// Time of each step (s).
    pub t: Vec<f64>,
    /// D_F (eq. 33) of the estimate against the truth at each step.
    pub df: Vec<f64>,
    /// The true second XYZ Euler angle at each step (rad; ±π/2 is the lock).
    pub second_angle: Vec<f64>,
    /// Max of `df`.
    pub max_df: f64,
    /// D_F at the last step.
    pub final_df: f64,
}

/// Runs IV.A with `baseline` under `setting` on the markers of `seed` ([`gimbal_markers`]).
/// A filter error ends the run with D_F 2√2 (180°) from there on.
pub fn run_gimbal(setting: Setting, baseline: Baseline, seed: u64) -> GimbalRun {
    run_gimbal_with(gimbal_config(setting, baseline), baseline, seed)
}

/// [`run_gimbal`] with an explicit configuration.
pub fn run_gimbal_with(config: FilterConfig, baseline: Baseline, seed: u64) -> GimbalRun {
    let lie = gimbal_model(&gimbal_markers(seed));
    let euler_model = lie.euler(EulerOrder::XYZ);
    let model = Arc::new(if baseline.euler() {
        euler_model
    } else {
        lie.clone()
    });
    let mut f = Filter::new(model, config).expect("filter");
    let mut data = Data::new(&lie);
    let dt = 1.0 / SIM_RATE;
    let steps = (2.0 * SIM_RATE).round() as usize;
    let mut run = GimbalRun {
        t: Vec::with_capacity(steps),
        df: Vec::with_capacity(steps),
        second_angle: Vec::with_capacity(steps),
        max_df: 0.0,
        final_df: 0.0,
    };
    let mut r = [Mat3::identity()];
    let mut failed = false;
    for k in 1..=steps {
        let t = k as f64 * dt;
        let truth = gimbal_truth(t);
        let q = [Element::SO3(SO3::from_matrix_unchecked(truth))];
        let z = markers(&lie, &mut data, &q);
        if !failed {
            failed = f.predict(dt).is_err()
                || f.update_markers(&z).is_err()
                || f.joint_rotations(&mut r).is_err();
        }
        let d = if failed {
            8f64.sqrt()
        } else {
            frobenius_rotation_error(&r[0], &truth)
        };
        run.t.push(t);
        run.df.push(d);
        // R = R_x(a)·R_y(b)·R_z(c) has R₀₂ = sin b.
        run.second_angle.push(truth[(0, 2)].clamp(-1.0, 1.0).asin());
    }
    run.max_df = run.df.iter().copied().fold(0.0, f64::max);
    run.final_df = *run.df.last().unwrap_or(&0.0);
    run
}

fn markers(model: &Model, data: &mut Data, q: &[Element]) -> Vec<f64> {
    forward_kinematics(model, data, q);
    marker_positions(model, data);
    data.marker_world
        .iter()
        .flat_map(|p| [p.x, p.y, p.z])
        .collect()
}

/// A run "lost track" when its D_F exceeds this at some step (0.5 ≈ 20°).
pub const LOST_DF: f64 = 0.5;

/// Fig. 5: `samples` draws of marker noise (σ `sigma` m) at each of `angles` (the second XYZ
/// Euler angle, the others 0.3 and 0.2 rad), seen through the first-order least-squares fit
/// `δθ = H⁺·δz` of the Euler model and of the Lie model; returns, per angle, the standard
/// deviation (rad) of the worst Euler coordinate and of the worst Lie tangent coordinate.
pub fn marker_noise_through_angles(
    angles: &[f64],
    sigma: f64,
    samples: usize,
    seed: u64,
) -> Vec<(f64, f64, f64)> {
    let lie = gimbal_model(&gimbal_markers(0));
    let euler = lie.euler(EulerOrder::XYZ);
    let mut r = StdRng::seed_from_u64(seed);
    let normal = Normal::new(0.0, sigma).expect("σ > 0");
    angles
        .iter()
        .map(|&b| {
            let rot =
                rot([1.0, 0.0, 0.0], 0.3) * rot([0.0, 1.0, 0.0], b) * rot([0.0, 0.0, 1.0], 0.2);
            let q_lie = [Element::SO3(SO3::from_matrix_unchecked(rot))];
            let q_euler = lie.configuration_to_euler(&euler, &q_lie);
            let pinv_e = pinv(&jacobian(&euler, &q_euler));
            let pinv_l = pinv(&jacobian(&lie, &q_lie));
            let mut sum_e = [0.0; 3];
            let mut sum_l = [0.0; 3];
            for _ in 0..samples {
                let dz = DMatrix::from_fn(6, 1, |_, _| normal.sample(&mut r));
                let de = &pinv_e * &dz;
                let dl = &pinv_l * &dz;
                for c in 0..3 {
                    sum_e[c] += de[c] * de[c];
                    sum_l[c] += dl[c] * dl[c];
                }
            }
            let sd = |s: [f64; 3]| {
                s.iter()
                    .map(|v| (v / samples as f64).sqrt())
                    .fold(0.0, f64::max)
            };
            (b, sd(sum_e), sd(sum_l))
        })
        .collect()
}

/// Fig. 10: eigenvalues (ascending) of the marker covariance `σ²·I` projected into the joint
/// coordinates, `σ²·(HᵀH)⁻¹`, for the Euler and the Lie model at the truth of IV.A at time `t`.
/// Near the lock the Euler form's largest eigenvalue grows without bound; the Lie form's do not.
pub fn projected_covariance_eigenvalues(t: f64, sigma: f64) -> ([f64; 3], [f64; 3]) {
    let lie = gimbal_model(&gimbal_markers(0));
    let euler = lie.euler(EulerOrder::XYZ);
    let q_lie = [Element::SO3(SO3::from_matrix_unchecked(gimbal_truth(t)))];
    let q_euler = lie.configuration_to_euler(&euler, &q_lie);
    let eig = |h: DMatrix<f64>| {
        let info = h.transpose() * h;
        let mut e: Vec<f64> = info
            .symmetric_eigen()
            .eigenvalues
            .iter()
            .map(|&l| sigma * sigma / l.max(1e-300))
            .collect();
        e.sort_by(f64::total_cmp);
        [e[0], e[1], e[2]]
    };
    (eig(jacobian(&euler, &q_euler)), eig(jacobian(&lie, &q_lie)))
}

fn jacobian(model: &Model, q: &[Element]) -> DMatrix<f64> {
    let mut data = Data::new(model);
    forward_kinematics(model, &mut data, q);
    marker_positions(model, &mut data);
    marker_jacobians(model, &mut data);
    data.marker_jac.clone()
}

fn pinv(h: &DMatrix<f64>) -> DMatrix<f64> {
    h.clone().pseudo_inverse(1e-12).expect("SVD")
}

/// Three SO(3) joints stacked upright, links 0.5 m (IV.B); `second_on_axis` moves the link-2
/// marker onto the joint 2–3 axis.
pub fn chain3_model(second_on_axis: bool) -> Model {
    let urdf = r#"<robot name="chain3">
      <link name="base"/><link name="l1"/><link name="l2"/><link name="l3"/>
      <joint name="j1" type="spherical"><origin xyz="0 0 0"/><parent link="base"/><child link="l1"/></joint>
      <joint name="j2" type="spherical"><origin xyz="0 0 0.5"/><parent link="l1"/><child link="l2"/></joint>
      <joint name="j3" type="spherical"><origin xyz="0 0 0.5"/><parent link="l2"/><child link="l3"/></joint>
    </robot>"#;
    let m2 = if second_on_axis {
        "[0.0, 0.0, 0.25]"
    } else {
        "[0.1, 0.0, 0.25]"
    };
    let layout = format!(
        r#"{{"markers": [
        {{"name": "m1", "link": "l1", "position": [0.1, 0.0, 0.3]}},
        {{"name": "m2", "link": "l2", "position": {m2}}},
        {{"name": "m3", "link": "l3", "position": [0.1, 0.0, 0.2]}},
        {{"name": "m4", "link": "l3", "position": [-0.1, 0.0, 0.2]}}]}}"#
    );
    model_from(urdf, &layout)
}

/// A random static pose of the chain: every joint a rotation of 0.3–1 rad about a random axis;
/// joint 2 gets an extra `twist` about its link axis (z, the joint 2–3 axis). The same draws as
/// `tests/filter_observability.rs` made before issue 21.
pub fn chain3_pose(seed: u64, twist: f64) -> Vec<Element> {
    let mut r = StdRng::seed_from_u64(seed);
    (0..3)
        .map(|j| {
            let axis = Vec3::new(
                r.gen_range(-1.0..1.0),
                r.gen_range(-1.0..1.0),
                r.gen_range(-1.0..1.0),
            )
            .normalize();
            let mut rot = SO3::exp(&(axis * r.gen_range(0.3..1.0)));
            if j == 1 {
                rot = rot.compose(&SO3::exp(&Vec3::new(0.0, 0.0, twist)));
            }
            Element::SO3(rot)
        })
        .collect()
}

/// The observability run's filter settings and simulated camera noise σ (m).
pub fn observability_config(setting: Setting, iterations: usize) -> (FilterConfig, f64) {
    let base = FilterConfig {
        marker_std: 0.01,
        initial_position_std: 1.0,
        initial_velocity_std: 1.0,
        initial_acceleration_std: 1.0,
        marker_iterations: iterations,
        adapt_noise: false,
        gate_chi2: f64::INFINITY,
        auto_reinit: false,
        ..FilterConfig::default()
    };
    match setting {
        // Noise-free markers, η = 1 (the white-jerk intensity).
        Setting::Paper => (
            FilterConfig {
                jerk_rotation: PAPER_OBSERVABILITY_JERK,
                ..base
            },
            0.0,
        ),
        Setting::Project => (
            FilterConfig {
                jerk_rotation: 1e-5,
                ..base
            },
            0.001,
        ),
    }
}

/// One observability run (Figs. 6–7).
#[derive(Clone, Debug)]
pub struct ObservabilityRun {
    /// D_F of each joint every 0.1 s (`[j1, j2, j3]`).
    pub df: Vec<[f64; 3]>,
    /// D_F of each joint at the end.
    pub final_df: [f64; 3],
    /// Marker MAE against the clean markers at the end (mm).
    pub final_mae_mm: f64,
}

impl ObservabilityRun {
    /// Every joint ends with D_F below `tol`.
    pub fn converged(&self, tol: f64) -> bool {
        self.final_df.iter().all(|&d| d < tol)
    }
}

/// Converges the chain from the zero pose (covariance per `setting`) to the static pose `q_true`
/// over `seconds` at [`SIM_RATE`]; camera noise from seed 7.
pub fn run_observability(
    config: FilterConfig,
    noise_std: f64,
    second_on_axis: bool,
    q_true: &[Element],
    seconds: f64,
) -> ObservabilityRun {
    let model = Arc::new(chain3_model(second_on_axis));
    let mut f = Filter::new(model.clone(), config).expect("filter");
    let mut data = Data::new(&model);
    let clean = markers(&model, &mut data, q_true);
    let truth: Vec<Mat3> = q_true
        .iter()
        .map(|e| match e {
            Element::SO3(s) => *s.matrix(),
            _ => Mat3::identity(),
        })
        .collect();
    let mut noise = StdRng::seed_from_u64(7);
    let normal = Normal::new(0.0, noise_std.max(1e-300)).expect("σ");
    let mut est = vec![0.0; clean.len()];
    let mut r = vec![Mat3::identity(); 3];
    let steps = (seconds * SIM_RATE).round() as usize;
    let mut run = ObservabilityRun {
        df: Vec::new(),
        final_df: [0.0; 3],
        final_mae_mm: 0.0,
    };
    let mut failed = false;
    for k in 0..steps {
        let mut z = clean.clone();
        if noise_std > 0.0 {
            for v in &mut z {
                *v += normal.sample(&mut noise);
            }
        }
        if !failed {
            failed = f.predict(1.0 / SIM_RATE).is_err()
                || f.update_markers(&z).is_err()
                || f.joint_rotations(&mut r).is_err();
        }
        let df = if failed {
            [8f64.sqrt(); 3]
        } else {
            [0, 1, 2].map(|j| frobenius_rotation_error(&r[j], &truth[j]))
        };
        if k % 10 == 9 || k + 1 == steps {
            run.df.push(df);
        }
        run.final_df = df;
    }
    run.final_mae_mm = if failed || f.predicted_markers(&mut est).is_err() {
        f64::INFINITY
    } else {
        marker_mae_mm(&est, &clean)
    };
    run
}
