//! The online noise adaptation (`FilterConfig::adapt_noise`): the marker σ factor finds the true
//! noise, the factors are part of the state (reset by `initialize_from_markers`, unchanged by a
//! failed call), and `adapt_noise = false` keeps the configured noise.

mod common;

use std::sync::Arc;

use common::*;
use lgekf_core::filter::{Filter, FilterConfig};
use lgekf_core::lie::{Element, Vec3, SO2, SO3};

/// The arm at time `t`: shoulder and elbow on slow sines.
fn arm_pose(t: f64) -> Vec<Element> {
    let s = Vec3::new(
        0.4 * (1.1 * t).sin(),
        0.3 * (0.7 * t + 1.0).sin(),
        0.2 * (0.5 * t).sin(),
    );
    vec![
        Element::SO3(SO3::exp(&s)),
        Element::SO2(SO2::exp(0.8 + 0.5 * (0.9 * t).sin())),
    ]
}

/// Runs `seconds` at 100 Hz with 1 mm marker noise from `initialize_from_markers`.
fn run(f: &mut Filter, seconds: f64, seed: u64) {
    let model = f.model().clone();
    let mut r = rng(seed);
    let mut z = markers_at(&model, &arm_pose(0.0));
    add_noise(&mut z, 0.001, &mut r);
    f.initialize_from_markers(&z).unwrap();
    for k in 1..=(seconds * 100.0) as usize {
        let mut z = markers_at(&model, &arm_pose(k as f64 * 0.01));
        add_noise(&mut z, 0.001, &mut r);
        f.predict(0.01).unwrap();
        f.update_markers(&z).unwrap();
    }
}

#[test]
fn marker_sigma_factor_finds_the_true_noise_and_resets() {
    let model = Arc::new(arm_model());
    let mut f = filter(&model, FilterConfig::default());
    assert_eq!(f.noise_factors(), (1.0, 1.0));
    run(&mut f, 8.0, 3);
    let (jerk, sigma) = f.noise_factors();
    println!("after 8 s at 1 mm noise (σ configured 5 mm): jerk ×{jerk:.3}, σ ×{sigma:.3}");
    // True σ 1 mm against 5 mm configured: factor 0.2, plus what the motion model misses.
    assert!((0.15..0.3).contains(&sigma), "σ factor {sigma}");
    assert!(jerk > 0.0 && jerk.is_finite());

    // A failed call changes nothing, the factors included.
    let before = f.noise_factors();
    assert!(f.update_markers(&[0.0; 3]).is_err());
    assert!(f.predict(-1.0).is_err());
    assert_eq!(f.noise_factors(), before);

    // Re-initialisation starts again from the configured noise.
    let z = markers_at(&model, &arm_pose(0.0));
    f.initialize_from_markers(&z).unwrap();
    assert_eq!(f.noise_factors(), (1.0, 1.0));
}

#[test]
fn occluded_markers_do_not_feed_the_statistics() {
    let model = Arc::new(arm_model());
    let mut f = filter(&model, FilterConfig::default());
    let z = markers_at(&model, &arm_pose(0.0));
    f.initialize_from_markers(&z).unwrap();
    for _ in 0..100 {
        f.predict(0.01).unwrap();
        f.update_markers(&vec![f64::NAN; z.len()]).unwrap();
    }
    assert_eq!(f.noise_factors(), (1.0, 1.0));
}

#[test]
fn fixed_noise_when_adaptation_is_off() {
    let model = Arc::new(arm_model());
    let config = FilterConfig {
        adapt_noise: false,
        ..FilterConfig::default()
    };
    let mut f = filter(&model, config);
    run(&mut f, 2.0, 4);
    assert_eq!(f.noise_factors(), (1.0, 1.0));
}
