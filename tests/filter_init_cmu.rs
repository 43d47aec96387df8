//! Regression: `initialize_from_markers` used to end in local minima on real CMU poses (e.g. 02_01
//! frame 0 at 9.4 mm RMS with the left humerus turned 180°; 30 of 35 sampled walk frames above
//! 0.1 mm). The start is now the limbs aligned to their markers from the root outward, and a fit
//! that fails the χ² test triggers a branch-by-branch rebuild from several starts per joint; the
//! noisy version over every CMU sequence is `tests/filter_init_all_cmu.rs`.

mod common;

use common::cmu_sequence;
use std::time::Instant;

use lgekf_core::filter::{Filter, FilterConfig};
use lgekf_core::kinematics::{forward_kinematics, marker_positions, Data};

const DATA: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/data/cmu_asf_amc");

#[test]
fn first_frame_initialisation_finds_real_cmu_poses() {
    let Some(_) = common::shared_or_skip("data/cmu_asf_amc") else {
        return;
    };
    let sets = [
        (
            "taiyoshoe_motioncapturepy/02.asf",
            "taiyoshoe_motioncapturepy/02_01.amc",
        ),
        ("terryum_athletic/10.asf", "terryum_athletic/10_01.amc"),
        (
            "gsimchoni_mocap/pirouette.asf",
            "gsimchoni_mocap/pirouette.amc",
        ),
        (
            "gsimchoni_mocap/charleston.asf",
            "gsimchoni_mocap/charleston1.amc",
        ),
    ];
    let (mut total, mut fits, mut worst_ms) = (0, 0, 0.0f64);
    for (asf, amc) in sets {
        let (motion, lie) = cmu_sequence(&format!("{DATA}/{asf}"), &format!("{DATA}/{amc}"));
        let mut data = Data::new(&lie);
        let mut bad = 0;
        for k in (0..motion.frames).step_by(40) {
            forward_kinematics(&lie, &mut data, &motion.configuration(&lie, k).unwrap());
            marker_positions(&lie, &mut data);
            let z: Vec<f64> = data
                .marker_world
                .iter()
                .flat_map(|p| [p.x, p.y, p.z])
                .collect();
            let mut f = Filter::new(lie.clone(), FilterConfig::default()).unwrap();
            let start = Instant::now();
            let report = f.initialize_from_markers(&z).unwrap();
            worst_ms = worst_ms.max(start.elapsed().as_secs_f64() * 1e3);
            total += 1;
            if report.rms < 1e-4 {
                fits += 1;
            } else {
                bad += 1;
                println!(
                    "{amc} frame {k}: RMS {:.2} mm after {} iterations",
                    1e3 * report.rms,
                    report.iterations
                );
            }
        }
        println!("{amc}: {bad} sampled noise-free frames not fitted to 0.1 mm");
    }
    println!("{fits}/{total} sampled CMU frames fitted to 0.1 mm RMS; slowest {worst_ms:.1} ms ({} build)", if cfg!(debug_assertions) { "debug" } else { "optimised" });
    assert!(
        fits as f64 >= 0.9 * total as f64,
        "only {fits}/{total} fitted"
    );
}
