//! The paper's full-body experiment (V.A, Tables I–IV) on real CMU motion: every sequence of
//! `../shared/data/cmu_asf_amc` (soccer kicks 10_01–03, pirouette, charleston1, walk 02_01)
//! drives its ASF skeleton (exact ground truth), the CMU 41 markers get 1 mm noise, and the
//! LG-EKF and the Euler EKF (ASF dof order) run at 120, 60, 40, 30, 20 and 15 Hz. The protocol
//! (filter settings, prior on unobserved joints, start, regions, divergence) is documented in
//! `lgekf_experiments::cmu`; `cargo run --release -p lgekf-experiments --bin cmu_experiment` prints the same tables
//! (`--nocapture` shows them here too).
//!
//! This test runs the full protocol — all six sequences, all frames, all six rates, the same
//! seeds as the example — so its numbers are the README's (about 20 s in the test profile on two
//! cores; the sequences are shared by the tests through a `OnceLock`).
//!
//! What is asserted, and why that and not more:
//! - Table I: the LG-EKF diverges at the same or a lower rate than the Euler EKF on all 6
//!   sequences (as docs/paper-experiments.md states; 6 of 6 with the README's seeds and with every
//!   other seed and prior strength tried; the rates are often equal because both filters meet the
//!   same limit of the constant-acceleration model on a kick or a spin).
//! - Tables III–IV: inside gimbal-lock regions the LG-EKF's marker MAE (markers the locked joint
//!   moves, pooled over the sequence's regions) is lower than the Euler EKF's on every sequence
//!   with a region, at 120 Hz and at 40 Hz — except where both filters have diverged at that rate
//!   (the pirouette at 40 Hz), where the two numbers are both hundreds of millimetres and say
//!   nothing about the representation; they are printed, not compared. Only the pirouette (root
//!   and right shoulder) and charleston1 (root: the dancer faces sideways for 3 s) have regions:
//!   the kicks and the walk never bring a shoulder or the pelvis within 9° of the lock, so they
//!   cannot show it (asserted, so that the test cannot pass vacuously).
//! - Sanity of the setup: both filters track every sequence at 120 Hz (MAE < 2.5 mm with 1 mm
//!   noise); the prior goes to exactly the joints no marker sees and the compared joints are the
//!   observable 3-dof ones.
//!
//! CMU data: data obtained from mocap.cs.cmu.edu, created with funding from NSF EIA-0196217.

mod common;

use std::sync::{Arc, OnceLock};

use lgekf_experiments::cmu::{
    markdown_tables, run_sequence, ExperimentConfig, SequenceReport, SEQUENCES, TABLE_STEP,
};
use lgekf_io::{cmu_marker_layout, read_amc, read_asf};

const DATA: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/data/cmu_asf_amc");

fn run(k: usize) -> SequenceReport {
    let (name, asf, amc) = SEQUENCES[k];
    let skel = read_asf(format!("{DATA}/{asf}")).unwrap_or_else(|e| panic!("{e}"));
    let motion = read_amc(format!("{DATA}/{amc}"), &skel).unwrap_or_else(|e| panic!("{e}"));
    let layout = cmu_marker_layout(&skel).unwrap();
    let lie = Arc::new(skel.lie_model().unwrap().with_layout(&layout).unwrap());
    let euler = Arc::new(skel.euler_model().unwrap().with_layout(&layout).unwrap());
    let truth: Vec<_> = (0..motion.frames)
        .map(|f| motion.configuration(&lie, f).unwrap())
        .collect();
    let cfg = ExperimentConfig {
        seed: 1 + k as u64,
        ..ExperimentConfig::default()
    };
    run_sequence(name, &lie, &euler, &truth, motion.rate, &cfg)
        .unwrap_or_else(|e| panic!("{name}: {e}"))
}

/// All six reports, computed once (two threads) and shared by the tests.
fn reports() -> &'static [SequenceReport] {
    static REPORTS: OnceLock<Vec<SequenceReport>> = OnceLock::new();
    REPORTS.get_or_init(|| {
        let t0 = std::time::Instant::now();
        let mut out: Vec<Option<SequenceReport>> = vec![None; SEQUENCES.len()];
        std::thread::scope(|s| {
            let halves: Vec<_> = (0..2)
                .map(|h| {
                    s.spawn(move || {
                        (0..SEQUENCES.len())
                            .filter(|k| k % 2 == h)
                            .map(|k| (k, run(k)))
                            .collect::<Vec<_>>()
                    })
                })
                .collect();
            for h in halves {
                for (k, r) in h.join().expect("sequence thread") {
                    out[k] = Some(r);
                }
            }
        });
        let reports: Vec<SequenceReport> = out.into_iter().map(Option::unwrap).collect();
        println!(
            "{}\n(all six sequences in {:.1} s)",
            markdown_tables(&reports),
            t0.elapsed().as_secs_f64()
        );
        reports
    })
}

#[test]
fn prior_and_comparison_follow_the_rank_test() {
    let Some(_) = common::shared_or_skip("data/cmu_asf_amc") else {
        return;
    };
    let mut prior = vec![
        "lowerback",
        "upperback",
        "lowerneck",
        "upperneck",
        "ltoes_rx",
        "rtoes_rx",
        "lfingers_rx",
        "rfingers_rx",
        "lthumb_rx",
        "lthumb_rz",
        "rthumb_rx",
        "rthumb_rz",
    ];
    prior.sort_unstable();
    for r in reports() {
        let mut got: Vec<&str> = r.prior_joints.iter().map(String::as_str).collect();
        got.sort_unstable();
        assert_eq!(got, prior, "{}", r.name);
        assert_eq!(
            r.compared_joints,
            ["root", "lfemur", "rfemur", "lhumerus", "rhumerus"],
            "{}",
            r.name
        );
        assert_eq!(r.runs.len(), 6, "{}: six rates", r.name);
    }
}

#[test]
fn both_filters_track_every_sequence_at_120_hz() {
    let Some(_) = common::shared_or_skip("data/cmu_asf_amc") else {
        return;
    };
    for r in reports() {
        let (lie, euler) = r.at(1).unwrap();
        for run in [lie, euler] {
            let mae = run.mae(None);
            assert!(
                mae < 2.5,
                "{} {:?}: 120 Hz MAE {mae:.2} mm",
                r.name,
                run.representation
            );
            assert!(r.divergence(run).is_none(), "{}", r.name);
        }
    }
}

#[test]
fn lg_ekf_diverges_at_the_same_or_a_lower_rate_on_every_sequence() {
    let Some(_) = common::shared_or_skip("data/cmu_asf_amc") else {
        return;
    };
    let mut holds = 0;
    for r in reports() {
        let (lie, _) = r.lowest_rate_before_divergence(true);
        let (euler, _) = r.lowest_rate_before_divergence(false);
        let (lie, euler) = (lie.unwrap_or(f64::INFINITY), euler.unwrap_or(f64::INFINITY));
        println!(
            "{}: lowest rate before divergence LG-EKF {lie} Hz, Euler EKF {euler} Hz",
            r.name
        );
        if lie <= euler {
            holds += 1;
        }
    }
    assert_eq!(holds, 6, "holds on {holds} of 6 sequences");
}

#[test]
fn lg_ekf_is_more_accurate_inside_gimbal_lock_regions() {
    let Some(_) = common::shared_or_skip("data/cmu_asf_amc") else {
        return;
    };
    let mut with_regions = Vec::new();
    for r in reports() {
        for step in [1, TABLE_STEP] {
            let (lie, euler) = r.at(step).unwrap();
            let (Some(a), Some(b)) = (r.pooled_region_mae(lie), r.pooled_region_mae(euler)) else {
                continue;
            };
            let both_diverged = r.divergence(lie).is_some() && r.divergence(euler).is_some();
            println!(
                "{} at {} Hz: MAE inside gimbal-lock regions LG-EKF {a:.2} mm, Euler EKF {b:.2} mm{}",
                r.name,
                lie.rate,
                if both_diverged {
                    " (both diverged: not compared)"
                } else {
                    ""
                }
            );
            if !both_diverged {
                assert!(a < b, "{} at {} Hz: {a:.2} vs {b:.2} mm", r.name, lie.rate);
            }
            if step == 1 {
                with_regions.push(r.name.as_str());
            }
        }
    }
    assert_eq!(with_regions, ["pirouette", "charleston1"]);
}
