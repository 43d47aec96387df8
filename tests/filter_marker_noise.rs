//! Per-marker noise: the adapted factor of a marker placed off on the subject (eq. A3 in
//! `adapt.rs`) and the marker weights (eq. W1 in `weights.rs`).

mod common;

use std::sync::Arc;

use common::*;
use lgekf_core::filter::{FilterConfig, MarkerStatus};
use lgekf_core::model::builtin;

/// The built-in body standing still, 1 mm noise, σ 1 mm, one marker 4 mm (4σ) off where the model
/// puts it. Returns the misplaced marker's index and the filter after `seconds` at 100 Hz.
fn standing_with_a_misplaced_marker(
    config: FilterConfig,
    weights: Option<&[f64]>,
    seed: u64,
) -> (usize, lgekf_core::filter::Filter, f64) {
    let model = Arc::new(builtin::full_body());
    let q = model.zero_configuration();
    let truth = markers_at(&model, &q);
    let bad = model.markers.len() / 2;
    let mut f = filter(&model, config);
    if let Some(w) = weights {
        f.set_marker_weights(w).unwrap();
    }
    let mut r = rng(seed);
    let mut used_late = 0;
    for k in 0..500 {
        let mut z = truth.clone();
        add_noise(&mut z, 0.001, &mut r);
        z[3 * bad] += 0.004;
        if k == 0 {
            f.initialize_from_markers(&z).unwrap();
        } else {
            f.predict(0.01).unwrap();
            f.update_markers(&z).unwrap();
        }
        if k >= 400 && f.marker_status()[bad] == MarkerStatus::Used {
            used_late += 1;
        }
    }
    (bad, f, used_late as f64 / 100.0)
}

#[test]
fn a_misplaced_marker_gets_its_own_noise_and_the_others_keep_theirs() {
    let config = FilterConfig {
        marker_std: 0.001,
        ..FilterConfig::default()
    };
    for seed in 0..3 {
        let (bad, f, used) = standing_with_a_misplaced_marker(config.clone(), None, seed);
        let m = f.model().markers.len();
        let others: Vec<f64> = (0..m)
            .filter(|&i| i != bad)
            .map(|i| f.marker_noise_factor(i))
            .collect();
        let worst_other = others.iter().copied().fold(0.0, f64::max);
        let mean_other = others.iter().sum::<f64>() / others.len() as f64;
        println!(
            "seed {seed}: misplaced marker σ factor {:.2}, used in {:.0} % of the last second; \
             others mean {mean_other:.3}, worst {worst_other:.2}",
            f.marker_noise_factor(bad),
            100.0 * used
        );
        assert!(f.marker_noise_factor(bad) >= 2.0 && used >= 0.9);
        assert!(f.marker_noise_factor(bad) <= 3.0 + 1e-12);
        assert!(mean_other <= 1.05 && worst_other <= 1.5);
    }
    // Without the adaptation nothing moves.
    let fixed = FilterConfig {
        adapt_noise: false,
        ..config
    };
    let (bad, f, _) = standing_with_a_misplaced_marker(fixed, None, 0);
    assert_eq!(f.marker_noise_factor(bad), 1.0);
}

#[test]
fn a_weight_of_zero_ignores_a_marker_and_a_high_weight_pulls_the_fit() {
    let config = FilterConfig {
        marker_std: 0.001,
        adapt_noise: false,
        ..FilterConfig::default()
    };
    let model = builtin::full_body();
    let m = model.markers.len();
    let mut w = vec![1.0; m];
    let (bad, f, used) = standing_with_a_misplaced_marker(config.clone(), Some(&w), 1);
    let pred = |f: &mut lgekf_core::filter::Filter| {
        let mut p = vec![0.0; 3 * m];
        f.predicted_markers(&mut p).unwrap();
        p
    };
    let truth = markers_at(&model, &model.zero_configuration());
    let offset = |p: &[f64]| p[3 * bad] - truth[3 * bad];
    let mut f = f;
    let plain = offset(&pred(&mut f));
    w[bad] = 0.0;
    let (_, mut f0, used0) = standing_with_a_misplaced_marker(config.clone(), Some(&w), 1);
    assert_eq!(used0, 0.0);
    assert_eq!(f0.marker_status()[bad], MarkerStatus::Occluded);
    let ignored = offset(&pred(&mut f0));
    w[bad] = 100.0;
    let (_, mut f100, _) = standing_with_a_misplaced_marker(config, Some(&w), 1);
    let heavy = offset(&pred(&mut f100));
    println!(
        "misplaced marker's fitted x offset (mm): weight 1 {:.2} (used {:.0} %), weight 0 {:.2}, \
         weight 100 {:.2}",
        plain * 1e3,
        used * 100.0,
        ignored * 1e3,
        heavy * 1e3
    );
    assert!(ignored.abs() < 0.001);
    assert!(heavy > plain.max(0.0) + 0.002, "{heavy} vs {plain}");
}
