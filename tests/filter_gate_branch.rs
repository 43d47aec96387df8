//! Regression: the χ² gate used to lock a whole leg out for good on CMU 10_03 (a kick) at 120 Hz
//! with the default configuration — five shank/foot markers rejected together, fewer than half of
//! all markers, so the global suspension never fired and nothing corrected that leg again (MAE
//! 72 mm by frame 150). The gate now lifts itself for a branch whose visible markers it would
//! all reject.

mod common;

use common::cmu_sequence;

use lgekf_core::analysis::marker_mae_mm;
use lgekf_core::filter::{Filter, FilterConfig};
use lgekf_core::kinematics::{forward_kinematics, marker_positions, Data};

const DIR: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../shared/data/cmu_asf_amc/terryum_athletic"
);

/// Worst and mean per-frame marker MAE (mm) over 10_03 at 120 Hz, noise-free, default config
/// with the given gate.
fn run(gate_chi2: f64) -> (f64, f64) {
    let (motion, lie) = cmu_sequence(&format!("{DIR}/10.asf"), &format!("{DIR}/10_03.amc"));
    let mut data = Data::new(&lie);
    let mut f = Filter::new(
        lie.clone(),
        FilterConfig {
            gate_chi2,
            ..FilterConfig::default()
        },
    )
    .unwrap();
    let zeros = vec![0.0; lie.dof];
    f.set_state(
        &motion.configuration(&lie, 0).unwrap(),
        &zeros,
        &zeros,
        None,
    )
    .unwrap();
    let mut pred = vec![0.0; 3 * lie.markers.len()];
    let (mut worst, mut sum): (f64, f64) = (0.0, 0.0);
    for k in 0..motion.frames {
        forward_kinematics(&lie, &mut data, &motion.configuration(&lie, k).unwrap());
        marker_positions(&lie, &mut data);
        let z: Vec<f64> = data
            .marker_world
            .iter()
            .flat_map(|p| [p.x, p.y, p.z])
            .collect();
        if k > 0 {
            f.predict(1.0 / 120.0).unwrap();
        }
        f.update_markers(&z).unwrap();
        f.predicted_markers(&mut pred).unwrap();
        let mae = marker_mae_mm(&pred, &z);
        worst = worst.max(mae);
        sum += mae;
    }
    (worst, sum / motion.frames as f64)
}

#[test]
fn the_gate_does_not_lock_out_a_limb_during_a_kick() {
    let Some(_) = common::shared_or_skip("data/cmu_asf_amc") else {
        return;
    };
    let (gated_worst, gated_mean) = run(FilterConfig::default().gate_chi2);
    let (free_worst, free_mean) = run(f64::INFINITY);
    println!(
        "CMU 10_03 at 120 Hz, default config: marker MAE worst/mean {gated_worst:.2}/{gated_mean:.2} mm with the gate, {free_worst:.2}/{free_mean:.2} mm without"
    );
    assert!(
        gated_worst < 2.0 * free_worst,
        "gate costs too much at the kick: {gated_worst} vs {free_worst} mm"
    );
    assert!(
        gated_mean < 1.5 * free_mean,
        "gated mean {gated_mean} vs {free_mean} mm"
    );
}
