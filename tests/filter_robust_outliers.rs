//! The outlier screen (`crates/core/src/filter/outlier.rs`) with the library defaults: a limb the
//! filter lags is used (the kick of CMU 10_03 at 120 Hz, where the old χ² gate lost the leg; the
//! 10_02 kick at 40 Hz, where the jerk adaptation ran away), and
//! what the gate exists for is still rejected: a label swap of two single-marker hands 0.5 m
//! apart with noise adaptation on, one-frame ghosts of 5 cm–1 m, a stuck marker.
//!
//! CMU data: data obtained from mocap.cs.cmu.edu, created with funding from NSF EIA-0196217.

mod common;

use std::sync::Arc;

use common::*;
use lgekf_core::filter::{Filter, FilterConfig, MarkerStatus};
use lgekf_core::lie::{Element, Vec3, SO2, SO3};
use lgekf_core::model::Model;
use lgekf_experiments::cmu::{run_markers_only, simulate_markers, start_velocity};
use rand::Rng;

const DIR: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/data/cmu_asf_amc");

fn defaults() -> FilterConfig {
    FilterConfig {
        marker_std: 0.001,
        ..FilterConfig::default()
    }
}

/// A CMU sequence: the model, its truth, the start velocity and the capture rate.
fn sequence(asf: &str, amc: &str) -> (Arc<Model>, Vec<Vec<Element>>, Vec<f64>, f64) {
    let (motion, lie) = cmu_sequence(&format!("{DIR}/{asf}"), &format!("{DIR}/{amc}"));
    let truth: Vec<_> = (0..motion.frames)
        .map(|k| motion.configuration(&lie, k).unwrap())
        .collect();
    let w0 = start_velocity(&lie, &truth, motion.rate);
    (lie, truth, w0, motion.rate)
}

#[test]
fn the_kick_of_10_03_is_tracked_at_120_hz_with_the_defaults() {
    let (lie, truth, w0, rate) = sequence("terryum_athletic/10.asf", "terryum_athletic/10_03.amc");
    for seed in 0..3 {
        let (t, z) = simulate_markers(&lie, &truth, 0.001, seed).unwrap();
        let run = run_markers_only(&lie, &defaults(), &truth[0], &w0, &z, &t, rate, 1).unwrap();
        let mae = run.mae(None);
        let worst = run.mae_per_frame().into_iter().fold(0.0, f64::max);
        println!("10_03, 120 Hz, seed {seed}: MAE {mae:.2} mm, worst frame {worst:.2} mm");
        assert!(run.failure.is_none());
        // The gate-off filter gives 1.1–1.2 mm; the old gate 1.5–12.5 mm (a leg lost).
        assert!(mae <= 1.5, "seed {seed}: MAE {mae} mm");
        assert!(worst <= 15.0, "seed {seed}: worst frame {worst} mm");
    }
}

/// Regression (docs/tuning.md): CMU 10_02 at 40 Hz, noise seed 7, defaults + `marker_std` 1 mm
/// gave 26.95 mm (the gate-free filter 1.85 mm): the left arm lagged, then the whole state
/// diverged while the adaptation drove the jerk to ×170, until the NIS re-initialisation. With
/// the jerk factor capped at ×5 it tracks.
#[test]
fn the_10_02_kick_at_40_hz_seed_7_does_not_diverge() {
    if shared_data_or_skip("cmu_asf_amc/terryum_athletic/10_02.amc").is_none() {
        return;
    }
    let (lie, truth, w0, rate) = sequence("terryum_athletic/10.asf", "terryum_athletic/10_02.amc");
    let (t, z) = simulate_markers(&lie, &truth, 0.001, 7).unwrap();
    let run = run_markers_only(&lie, &defaults(), &truth[0], &w0, &z, &t, rate, 3).unwrap();
    let mae = run.mae(None);
    let worst = run.mae_per_frame().into_iter().fold(0.0, f64::max);
    println!("10_02, 40 Hz, seed 7: MAE {mae:.2} mm, worst frame {worst:.1} mm");
    assert!(run.failure.is_none());
    assert!(mae <= 2.5, "MAE {mae} mm (was 26.95 before the jerk cap)");
    assert!(worst <= 100.0, "worst frame {worst} mm (was above 1 m)");
}

/// Torso fixed; two arms (spherical shoulder, revolute elbow) 0.5 m apart, one marker on each
/// upper arm and a single marker on each hand.
fn two_hands() -> Model {
    let urdf = r#"<robot name="two_hands">
      <link name="torso"/><link name="lupper"/><link name="lhand"/><link name="rupper"/><link name="rhand"/>
      <joint name="lsho" type="spherical"><origin xyz="0 0.25 0"/><parent link="torso"/><child link="lupper"/></joint>
      <joint name="lelb" type="continuous"><origin xyz="0 0 -0.3"/><axis xyz="0 1 0"/><parent link="lupper"/><child link="lhand"/></joint>
      <joint name="rsho" type="spherical"><origin xyz="0 -0.25 0"/><parent link="torso"/><child link="rupper"/></joint>
      <joint name="relb" type="continuous"><origin xyz="0 0 -0.3"/><axis xyz="0 1 0"/><parent link="rupper"/><child link="rhand"/></joint>
    </robot>"#;
    let layout = r#"{"markers": [
        {"name": "lu", "link": "lupper", "position": [0.04, 0.0, -0.15]},
        {"name": "lh", "link": "lhand", "position": [0.0, 0.0, -0.3]},
        {"name": "ru", "link": "rupper", "position": [0.04, 0.0, -0.15]},
        {"name": "rh", "link": "rhand", "position": [0.0, 0.0, -0.3]}]}"#;
    model_from(urdf, layout)
}

fn two_hands_truth(t: f64) -> Vec<Element> {
    let arm = |a: f64| {
        [
            Element::SO3(SO3::exp(&Vec3::new(
                0.3 * (1.1 * t + a).sin(),
                0.5 * (0.8 * t + a).sin(),
                0.2 * (0.6 * t).sin(),
            ))),
            Element::SO2(SO2::exp(0.8 + 0.4 * (1.5 * t + a).sin())),
        ]
    };
    let (l, r) = (arm(0.0), arm(1.0));
    vec![l[0], l[1], r[0], r[1]]
}

/// Both hands' labels swapped for 1 s: rejected on every swap frame, and tracked again 0.5 s after,
/// over 12 noise seeds. Before the limb recovery (eq. R2 in `recovery.rs`) 3 of the 12 seeds kept
/// one arm 25–45 mm off, its shoulder caught in a wrong turn after the coast.
#[test]
fn a_swap_of_two_single_marker_hands_is_rejected_with_adaptation_on() {
    let model = Arc::new(two_hands());
    let (lh, rh) = (
        model.marker_index("lh").unwrap(),
        model.marker_index("rh").unwrap(),
    );
    for seed in 1..=12 {
        let mut f = filter(&model, defaults());
        assert!(f.config().adapt_noise);
        let mut r = rng(seed);
        let dt = 0.01;
        let (mut swapped, mut rejected, mut worst_after) = (0, 0, 0.0f64);
        for k in 0..800 {
            let t = k as f64 * dt;
            let truth = markers_at(&model, &two_hands_truth(t));
            let mut z = truth.clone();
            add_noise(&mut z, 0.001, &mut r);
            let swap = (3.0..4.0).contains(&t);
            if swap {
                for e in 0..3 {
                    z.swap(3 * lh + e, 3 * rh + e);
                }
            }
            if k == 0 {
                f.set_state(&two_hands_truth(0.0), &[0.0; 8], &[0.0; 8], None)
                    .unwrap();
            } else {
                f.predict(dt).unwrap();
            }
            f.update_markers(&z).unwrap();
            if swap {
                swapped += 1;
                let s = f.marker_status();
                rejected +=
                    usize::from(s[lh] == MarkerStatus::Rejected && s[rh] == MarkerStatus::Rejected);
            }
            if t >= 4.5 {
                let mut pred = vec![0.0; 12];
                f.predicted_markers(&mut pred).unwrap();
                worst_after = worst_after.max(lgekf_core::analysis::marker_mae_mm(&pred, &truth));
            }
        }
        let frac = rejected as f64 / swapped as f64;
        println!(
            "seed {seed}: both hands rejected in {:.0} % of the swap frames; worst MAE after \
             {worst_after:.2} mm, {} re-fits",
            100.0 * frac,
            f.reinit_count()
        );
        assert!(
            frac >= 0.99,
            "seed {seed}: swap rejected in {frac} of its frames"
        );
        assert!(
            worst_after < 5.0,
            "seed {seed}: {worst_after} mm after the swap"
        );
    }
}

/// Runs CMU 02_01 (walk) at 120 Hz with `corrupt(frame, z)` applied to the noisy frames; returns
/// the filter's statuses per frame and the marker MAE per frame against the truth (mm).
fn walk_with(
    corrupt: impl Fn(usize, &mut [f64]),
    exclude: Option<usize>,
) -> (Vec<Vec<MarkerStatus>>, Vec<f64>, Arc<Model>) {
    let (lie, truth, w0, rate) = sequence(
        "taiyoshoe_motioncapturepy/02.asf",
        "taiyoshoe_motioncapturepy/02_01.amc",
    );
    let (t, mut z) = simulate_markers(&lie, &truth, 0.001, 3).unwrap();
    let mut f = Filter::new(lie.clone(), defaults()).unwrap();
    f.set_state(&truth[0], &w0, &vec![0.0; lie.dof], None)
        .unwrap();
    let m = lie.markers.len();
    let mut pred = vec![0.0; 3 * m];
    let (mut statuses, mut mae) = (Vec::new(), Vec::new());
    for (k, zk) in z.iter_mut().enumerate() {
        corrupt(k, zk);
        if k > 0 {
            f.predict(1.0 / rate).unwrap();
        }
        f.update_markers(zk).unwrap();
        statuses.push(f.marker_status().to_vec());
        f.predicted_markers(&mut pred).unwrap();
        let (mut s, mut c) = (0.0, 0);
        for i in (0..m).filter(|&i| Some(i) != exclude) {
            s += 1000.0
                * (0..3)
                    .map(|e| (pred[3 * i + e] - t[k][3 * i + e]).powi(2))
                    .sum::<f64>()
                    .sqrt();
            c += 1;
        }
        mae.push(s / c as f64);
    }
    (statuses, mae, lie)
}

#[test]
fn one_frame_ghosts_of_5_cm_to_1_m_are_rejected() {
    // Marker i jumps on frame 40 + 7i by 5 cm, 20 cm or 1 m (in turn) in a random direction.
    let ghost = |k: usize| -> Option<(usize, f64)> {
        (k >= 40 && (k - 40).is_multiple_of(7) && (k - 40) / 7 < 41)
            .then(|| ((k - 40) / 7, [0.05, 0.2, 1.0][((k - 40) / 7) % 3]))
    };
    let (statuses, mae, lie) = walk_with(
        |k, z| {
            if let Some((i, d)) = ghost(k) {
                let mut r = rng(k as u64);
                let dir = Vec3::new(
                    r.gen_range(-1.0..1.0),
                    r.gen_range(-1.0..1.0),
                    r.gen_range(-1.0..1.0),
                )
                .normalize();
                for e in 0..3 {
                    z[3 * i + e] += d * dir[e];
                }
            }
        },
        None,
    );
    let mut missed = Vec::new();
    for (k, s) in statuses.iter().enumerate() {
        if let Some((i, d)) = ghost(k) {
            if s[i] != MarkerStatus::Rejected {
                missed.push(format!("{} {d} m", lie.markers[i].name));
            }
        }
    }
    let mean = mae.iter().sum::<f64>() / mae.len() as f64;
    println!("41 ghosts, missed: {missed:?}; MAE {mean:.2} mm");
    assert!(missed.is_empty(), "ghosts used: {missed:?}");
    assert!(mean <= 1.5, "MAE {mean} mm with the ghosts");
}

#[test]
fn a_stuck_marker_is_rejected_and_does_not_pull_its_limb() {
    // RANK (right ankle) freezes at its frame-100 value from frame 100 to 250.
    let (lie, ..) = sequence(
        "taiyoshoe_motioncapturepy/02.asf",
        "taiyoshoe_motioncapturepy/02_01.amc",
    );
    let i = lie.marker_index("RANK").unwrap();
    let frozen = std::cell::RefCell::new([0.0; 3]);
    let (statuses, mae, _) = walk_with(
        |k, z| {
            if k == 100 {
                frozen.borrow_mut().copy_from_slice(&z[3 * i..3 * i + 3]);
            }
            if (100..250).contains(&k) {
                z[3 * i..3 * i + 3].copy_from_slice(&*frozen.borrow());
            }
        },
        Some(i),
    );
    let used_far = (101..250)
        .filter(|&k| statuses[k][i] == MarkerStatus::Used)
        .count();
    let worst = mae[100..260].iter().copied().fold(0.0, f64::max);
    println!("stuck RANK used on {used_far} of 149 frames; worst MAE of the others {worst:.2} mm");
    assert!(used_far <= 5, "stuck marker used on {used_far} frames");
    assert!(worst <= 4.0, "worst MAE {worst} mm");
}
