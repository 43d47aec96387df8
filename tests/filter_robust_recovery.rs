//! Automatic re-initialisation (`FilterConfig::auto_reinit`): after a 10 s total occlusion the
//! filter re-initialises on the markers' return and is within 5 mm within 0.5 s; the textbook
//! mode (`auto_reinit = false`) never re-initialises.
//!
//! CMU data: data obtained from mocap.cs.cmu.edu, created with funding from NSF EIA-0196217.

mod common;

use common::*;
use lgekf_core::analysis::marker_mae_mm;
use lgekf_core::filter::{Filter, FilterConfig};
use lgekf_experiments::cmu::{simulate_markers, start_velocity};

const DIR: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/data/cmu_asf_amc");

/// CMU 02_01 at 120 Hz, 1 mm noise: frames 0–119 tracked, 10 s of total occlusion, then the rest
/// of the walk. Returns the MAE (mm) per frame after the return and the re-init count.
fn occluded_walk(auto_reinit: bool) -> (Vec<f64>, u64, Vec<bool>) {
    let (motion, lie) = cmu_sequence(
        &format!("{DIR}/taiyoshoe_motioncapturepy/02.asf"),
        &format!("{DIR}/taiyoshoe_motioncapturepy/02_01.amc"),
    );
    let truth: Vec<_> = (0..motion.frames)
        .map(|k| motion.configuration(&lie, k).unwrap())
        .collect();
    let w0 = start_velocity(&lie, &truth, motion.rate);
    let (t, z) = simulate_markers(&lie, &truth, 0.001, 5).unwrap();
    let mut f = Filter::new(
        lie.clone(),
        FilterConfig {
            marker_std: 0.001,
            auto_reinit,
            ..FilterConfig::default()
        },
    )
    .unwrap();
    f.set_state(&truth[0], &w0, &vec![0.0; lie.dof], None)
        .unwrap();
    let dt = 1.0 / motion.rate;
    let nan = vec![f64::NAN; z[0].len()];
    let mut pred = vec![0.0; z[0].len()];
    let (mut after, mut flags) = (Vec::new(), Vec::new());
    for (k, frame) in z.iter().take(120).enumerate() {
        if k > 0 {
            f.predict(dt).unwrap();
        }
        f.update_markers(frame).unwrap();
    }
    for _ in 0..(10.0 * motion.rate) as usize {
        f.predict(dt).unwrap();
        assert_eq!(f.update_markers(&nan).unwrap(), 0);
    }
    for k in 120..motion.frames {
        // The textbook EKF may now report its breakdown (NumericalFailure, filter unchanged)
        // instead of going NaN; the recovering filter never fails.
        let res = f.predict(dt).and_then(|_| f.update_markers(&z[k]));
        assert!(res.is_ok() || !auto_reinit, "{res:?}");
        flags.push(f.reinitialized());
        f.predicted_markers(&mut pred).unwrap();
        after.push(marker_mae_mm(&pred, &t[k]));
    }
    (after, f.reinit_count(), flags)
}

#[test]
fn the_filter_comes_back_after_a_10_s_total_occlusion() {
    let (after, count, flags) = occluded_walk(true);
    let half_second = 60;
    let tail = &after[half_second..];
    let worst = tail.iter().copied().fold(0.0, f64::max);
    println!(
        "re-inits {count}; MAE on return {:.1} mm, worst after 0.5 s {worst:.2} mm",
        after[0]
    );
    assert_eq!(count, 1);
    assert!(flags[0], "the first frame back is flagged");
    assert!(flags[1..].iter().all(|f| !f));
    assert!(worst <= 5.0, "worst MAE after 0.5 s: {worst} mm");
}

#[test]
fn the_textbook_mode_never_reinitialises() {
    let (after, count, flags) = occluded_walk(false);
    assert_eq!(count, 0);
    assert!(flags.iter().all(|f| !f));
    println!(
        "textbook EKF after 10 s occlusion: MAE on return {:.0} mm",
        after[0]
    );
}
