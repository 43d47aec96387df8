//! The paper's full-body experiment (V.A, Tables I–IV) on real CMU motion:
//! `cargo run --release -p lgekf-experiments --bin cmu_experiment` prints the tables of the README section
//! "The paper's full-body experiment on CMU motion" as Markdown.
//!
//! Each CMU ASF skeleton in `../shared/data/cmu_asf_amc` is driven by its AMC motion (exact
//! ground truth), the CMU 41 markers are placed on it ([`lgekf_io::cmu_marker_layout`]), 1 mm
//! Gaussian noise is added (seed 1 + sequence index), and the LG-EKF (Lie form) and the Euler EKF
//! (the ASF's own dof order, [`lgekf_io::AsfSkeleton::euler_model`]) run at 120 Hz and at every
//! n-th frame (60, 40, 30, 20, 15 Hz). The protocol is in [`lgekf_experiments::cmu`].
//!
//! Options (for exploration; the README tables use none): `--frames N` (first N frames only),
//! `--steps 1,3,8` (frame steps), `--no-prior` (no prior on unobserved joints), `--prior-jerk Q`
//! (another jerk intensity for them), `--gate` (keep the library's default marker gate),
//! `--seed S` (noise seed of the first sequence, default 1), `--only NAME` (one sequence, by name).
//!
//! CMU data: data obtained from mocap.cs.cmu.edu, created with funding from NSF EIA-0196217.

use std::sync::Arc;
use std::time::Instant;

use lgekf_experiments::cmu::{
    markdown_tables, run_sequence, ExperimentConfig, SequenceReport, SEQUENCES,
};
use lgekf_io::{cmu_marker_layout, read_amc, read_asf};

const DATA: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../../../shared/data/cmu_asf_amc"
);

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let arg = |name: &str| {
        args.iter()
            .position(|a| a == name)
            .and_then(|i| args.get(i + 1).cloned())
    };
    let mut cfg = ExperimentConfig::default();
    if let Some(n) = arg("--frames") {
        cfg.frames = Some(n.parse().expect("--frames N"));
    }
    if let Some(s) = arg("--steps") {
        cfg.steps = s
            .split(',')
            .map(|x| x.parse().expect("--steps 1,2,3"))
            .collect();
    }
    if args.iter().any(|a| a == "--no-prior") {
        cfg.prior_jerk = None;
    }
    if let Some(seed) = arg("--seed") {
        cfg.seed = seed.parse().expect("--seed S");
    }
    if let Some(q) = arg("--prior-jerk") {
        cfg.prior_jerk = Some(q.parse().expect("--prior-jerk Q"));
    }
    if args.iter().any(|a| a == "--gate") {
        cfg.gate = true;
    }
    let only = arg("--only");

    let t0 = Instant::now();
    let mut reports = Vec::new();
    for (k, (name, asf, amc)) in SEQUENCES.iter().enumerate() {
        if only.as_deref().is_some_and(|o| o != *name) {
            continue;
        }
        let report = run(
            name,
            asf,
            amc,
            &ExperimentConfig {
                seed: cfg.seed + k as u64,
                ..cfg.clone()
            },
        );
        eprintln!("{name}: done ({:.1} s)", t0.elapsed().as_secs_f64());
        reports.push(report);
    }
    print!("{}", markdown_tables(&reports));
    println!(
        "\nTotal run time {:.1} s (release build, both filters, all rates).",
        t0.elapsed().as_secs_f64()
    );
}

fn run(name: &str, asf: &str, amc: &str, cfg: &ExperimentConfig) -> SequenceReport {
    let skel = read_asf(format!("{DATA}/{asf}")).unwrap_or_else(|e| panic!("{e}"));
    let motion = read_amc(format!("{DATA}/{amc}"), &skel).unwrap_or_else(|e| panic!("{e}"));
    let layout = cmu_marker_layout(&skel).expect("CMU layout");
    let lie = Arc::new(skel.lie_model().unwrap().with_layout(&layout).unwrap());
    let euler = Arc::new(skel.euler_model().unwrap().with_layout(&layout).unwrap());
    let truth: Vec<_> = (0..motion.frames)
        .map(|k| motion.configuration(&lie, k).expect("configuration"))
        .collect();
    run_sequence(name, &lie, &euler, &truth, motion.rate, cfg)
        .unwrap_or_else(|e| panic!("{name}: {e}"))
}
