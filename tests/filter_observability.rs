//! DESIGN §5.2 (paper IV.B, Figs. 6–7): a three-joint SO(3) chain converging from the zero pose
//! to a static pose; with the link-2 marker on the joint 2–3 axis, joint 2 is unobservable.

mod common;

use std::sync::Arc;

use common::*;
use lgekf_core::analysis::{frobenius_rotation_error, marker_mae_mm, observability};
use lgekf_core::filter::FilterConfig;
use lgekf_core::lie::{Element, Mat3};
use lgekf_experiments::paper::chain3_model;

/// A random static pose (joint 2 twisted by `twist` about the joint 2–3 axis): the paper
/// module's draws.
fn pose(seed: u64, twist: f64) -> Vec<Element> {
    lgekf_experiments::paper::chain3_pose(seed, twist)
}

/// Runs 30 s at 100 Hz; returns (D_F per joint, final marker MAE in mm against clean markers).
///
/// The paper's "marker noise 0.01" is the filter's marker σ (0.01 m). The simulated camera noise
/// is 1 mm, as a Vicon system delivers: with 10 mm simulated noise the weakest direction of this
/// marker set (smallest singular value of eq. 24 ≈ 6e-3 at these poses) would need ~10⁵ frames
/// to reach D_F < 0.01 (Cramér–Rao), so no estimator could show convergence in a test.
fn converge(second_on_axis: bool, q_true: &[Element], iterations: usize) -> (Vec<f64>, f64) {
    let model = Arc::new(chain3_model(second_on_axis));
    let config = FilterConfig {
        marker_std: 0.01,
        jerk_rotation: 1e-5,
        initial_position_std: 1.0,
        initial_velocity_std: 1.0,
        initial_acceleration_std: 1.0,
        marker_iterations: iterations,
        // The paper's noise is the experiment: fixed (σ 10 mm against 1 mm camera noise, jerk
        // 1e-5), so no noise adaptation. The outlier screen and the re-initialisation are the
        // defaults: from the zero pose every marker starts far off, outside the χ² gate, and the
        // screen must use them (no consensus without a marker inside the gate; no "swap" without
        // a last frame), as the paper's gate-free filter does.
        adapt_noise: false,
        ..FilterConfig::default()
    };
    let mut f = filter(&model, config);
    let clean = markers_at(&model, q_true);
    let mut noise = rng(7);
    let mut mae = 0.0;
    let mut est = vec![0.0; clean.len()];
    for _ in 0..3000 {
        let mut z = clean.clone();
        add_noise(&mut z, 0.001, &mut noise);
        f.predict(0.01).unwrap();
        f.update_markers(&z).unwrap();
        f.predicted_markers(&mut est).unwrap();
        mae = marker_mae_mm(&est, &clean);
    }
    let r = rotations(&f);
    let truth: Vec<Mat3> = q_true
        .iter()
        .map(|e| {
            if let Element::SO3(s) = e {
                *s.matrix()
            } else {
                unreachable!()
            }
        })
        .collect();
    (
        r.iter()
            .zip(&truth)
            .map(|(a, b)| frobenius_rotation_error(a, b))
            .collect(),
        mae,
    )
}

/// From the zero pose with covariance I, over ten random poses. This marker set has a weak
/// direction (σ_min of eq. 24 between 1.7e-3 and 2.7e-2 at these poses) and, for some poses, a
/// second configuration that fits all four markers. The plain EKF (one iteration) falls into
/// wrong configurations; the iterated EKF with step halving (3 iterations) fits the markers at
/// every pose and reaches D_F < 0.01 on 8/10; the other two sit at the noise floor of their weak
/// direction (D_F 0.02–0.12 with a marker MAE of 0.2 mm).
#[test]
fn observable_marker_set_converges_to_random_static_poses() {
    for iterations in [3, 1] {
        let mut converged = 0;
        for seed in 1..=10 {
            let q = pose(seed, 0.0);
            let (df, mae) = converge(false, &q, iterations);
            let ok = df.iter().all(|&d| d < 0.01);
            let sigma_min = *observability(&chain3_model(false), &q, None)
                .singular_values
                .last()
                .unwrap();
            converged += ok as usize;
            println!(
                "observable, {iterations} iteration(s), seed {seed}: D_F per joint {}, marker MAE vs clean {mae:.2} mm, σ_min {sigma_min:.1e}{}",
                fmt(&df),
                if ok { "" } else { "  (not converged)" }
            );
            if iterations == 3 {
                assert!(
                    mae < 1.0,
                    "iterated EKF left marker MAE {mae} mm at seed {seed}"
                );
            }
        }
        println!("observable, {iterations} iteration(s): {converged}/10 poses converged to D_F < 0.01 on every joint");
        let floor = if iterations == 3 { 8 } else { 2 };
        assert!(
            converged >= floor,
            "only {converged}/10 converged with {iterations} iteration(s)"
        );
    }
}

#[test]
fn marker_on_the_joint_axis_leaves_joint_2_wrong_while_residuals_vanish() {
    let q = pose(4, 0.6);
    let (df, mae) = converge(true, &q, 3);
    println!(
        "unobservable: D_F per joint {}, marker MAE vs clean {mae:.2} mm (camera noise σ 1 mm)",
        fmt(&df)
    );
    assert!(df[1] > 0.1, "joint 2 D_F {}", df[1]);
    assert!(
        mae < 1.0,
        "residuals should fall below the 1 mm noise level, MAE {mae} mm"
    );
}

#[test]
fn rank_test_names_the_unobservable_joint_and_the_marker_on_its_axis() {
    let q = pose(5, 0.4);
    let good = observability(&chain3_model(false), &q, None);
    println!(
        "observable set: rank {}/{}, σ = {}",
        good.rank,
        good.dof,
        fmt(&good.singular_values)
    );
    assert!(good.is_full_rank());
    assert!(good.markers_on_axes.is_empty());
    let bad = observability(&chain3_model(true), &q, None);
    println!(
        "marker 2 on axis: rank {}/{}, σ = {}, joints {:?}, markers on axes {:?}",
        bad.rank,
        bad.dof,
        fmt(&bad.singular_values),
        bad.unobservable_joints,
        bad.markers_on_axes
    );
    assert_eq!(bad.rank, bad.dof - 1);
    assert!(bad.unobservable_joints.iter().any(|j| j == "j2"));
    assert_eq!(
        bad.markers_on_axes,
        vec![("m2".to_string(), "j2".to_string())]
    );
}

fn fmt(v: &[f64]) -> String {
    v.iter()
        .map(|x| format!("{x:.3e}"))
        .collect::<Vec<_>>()
        .join(" ")
}

/// The paper's setting (noise-free markers, η = jerk 1, σ 0.01, P₀ = I, plain EKF with one
/// step): from the zero pose over 10 s at 100 Hz the plain LG-EKF reaches D_F < 0.01 on every
/// joint from 26 of 30 random poses (9 of the first 10; `cargo run --release -p
/// lgekf-experiments --bin paper` prints them). The bounds (≥ 24/30, ≥ 8/10) fail when the
/// covariance reset of eq. (12) is removed (see docs/paper-experiments.md).
#[test]
fn paper_setting_plain_lie_ekf_converges_from_most_random_starts() {
    use lgekf_experiments::paper::{chain3_pose, observability_config, run_observability, Setting};
    let (config, noise) = observability_config(Setting::Paper, 1);
    let (mut all, mut first10) = (0, 0);
    for seed in 1..=30u64 {
        let run = run_observability(config.clone(), noise, false, &chain3_pose(seed, 0.0), 10.0);
        let ok = run.converged(0.01);
        all += ok as usize;
        first10 += (ok && seed <= 10) as usize;
        println!(
            "paper setting, seed {seed}: D_F per joint {}{}",
            fmt(&run.final_df),
            if ok { "" } else { "  (not converged)" }
        );
    }
    println!("paper setting, plain LG-EKF: {all}/30 converged ({first10}/10 of seeds 1–10)");
    assert!(all >= 24, "only {all}/30 converged (measured 26)");
    assert!(
        first10 >= 8,
        "only {first10}/10 of seeds 1–10 converged (measured 9)"
    );
}
