//! The outlier-handling table of `docs/tuning.md`: marker MAE (mm, estimated vs true markers)
//! of the LG-EKF with the library defaults except `marker_std = 1 mm` on every sequence of
//! `../shared/data/cmu_asf_amc`, the CMU 41 markers with 1 mm noise, started at the true pose
//! with the true velocity, over several noise seeds, at 120 Hz and 40 Hz; min / median / max
//! over seeds, max/min, and the same filter with the outlier handling switched off
//! (`gate_chi2 = ∞`) for comparison.
//!
//! `cargo run --release -p lgekf-experiments --bin robust_table [-- --seeds 10 --steps 1,3
//! --only NAME --no-reference]`. Prints Markdown.
//!
//! CMU data: data obtained from mocap.cs.cmu.edu, created with funding from NSF EIA-0196217.

use std::sync::Arc;
use std::time::Instant;

use lgekf_core::filter::FilterConfig;
use lgekf_experiments::cmu::{run_markers_only, simulate_markers, start_velocity, SEQUENCES};
use lgekf_io::{cmu_marker_layout, read_amc, read_asf};

use lgekf_experiments::{arg_value, CMU_DATA as DATA};

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let arg = |name: &str| arg_value(&args, name);
    let seeds: u64 = arg("--seeds").map_or(10, |s| s.parse().expect("--seeds N"));
    let steps: Vec<usize> = arg("--steps").map_or(vec![1, 3], |s| {
        s.split(',')
            .map(|x| x.parse().expect("--steps 1,3"))
            .collect()
    });
    let only = arg("--only");
    let reference = !args.iter().any(|a| a == "--no-reference");
    let t0 = Instant::now();
    println!(
        "Marker MAE (mm) over {seeds} noise seeds, defaults + marker_std 1 mm, 1 mm noise; \
         \"off\" = the same with gate_chi2 = ∞ (min / median / max); µs = mean predict + marker \
         update per frame; \"fail\" = a filter error:\n"
    );
    println!(
        "| sequence | rate | min | median | max | max/min | µs | off | µs off |\n\
         |---|---|---|---|---|---|---|---|---|"
    );
    for (name, asf, amc) in SEQUENCES {
        if only.as_deref().is_some_and(|o| o != name) {
            continue;
        }
        let skel = read_asf(format!("{DATA}/{asf}")).unwrap_or_else(|e| panic!("{e}"));
        let motion = read_amc(format!("{DATA}/{amc}"), &skel).unwrap_or_else(|e| panic!("{e}"));
        let layout = cmu_marker_layout(&skel).expect("CMU layout");
        let lie = Arc::new(skel.lie_model().unwrap().with_layout(&layout).unwrap());
        let truth: Vec<_> = (0..motion.frames)
            .map(|k| motion.configuration(&lie, k).expect("configuration"))
            .collect();
        let w0 = start_velocity(&lie, &truth, motion.rate);
        let on = FilterConfig {
            marker_std: 0.001,
            ..FilterConfig::default()
        };
        let off = FilterConfig {
            gate_chi2: f64::INFINITY,
            ..on.clone()
        };
        let sims: Vec<_> = (0..seeds)
            .map(|s| simulate_markers(&lie, &truth, 0.001, s).expect("noise"))
            .collect();
        for &step in &steps {
            // (sorted MAE per seed, mean µs per frame)
            let mae = |cfg: &FilterConfig| -> (Vec<f64>, f64) {
                let mut us = 0.0;
                let mut v: Vec<f64> = sims
                    .iter()
                    .map(|(t, z)| {
                        let r =
                            run_markers_only(&lie, cfg, &truth[0], &w0, z, t, motion.rate, step)
                                .expect("start");
                        us += r.us_per_frame / sims.len() as f64;
                        if r.failure.is_some() {
                            f64::INFINITY
                        } else {
                            r.mae(None)
                        }
                    })
                    .collect();
                v.sort_by(f64::total_cmp);
                (v, us)
            };
            let (v, us) = mae(&on);
            let off_cols = if reference {
                let (w, us_off) = mae(&off);
                format!(
                    "{} / {} / {} | {us_off:.0} |",
                    fmt(w[0]),
                    fmt(w[w.len() / 2]),
                    fmt(w[w.len() - 1])
                )
            } else {
                "– | – |".into()
            };
            println!(
                "| {name} | {:.0} Hz | {} | {} | {} | {:.2} | {us:.0} | {off_cols}",
                motion.rate / step as f64,
                fmt(v[0]),
                fmt(v[v.len() / 2]),
                fmt(v[v.len() - 1]),
                v[v.len() - 1] / v[0]
            );
            eprintln!("{name} step {step}: {:.1} s", t0.elapsed().as_secs_f64());
        }
    }
}

fn fmt(v: f64) -> String {
    if v.is_finite() {
        format!("{v:.2}")
    } else {
        "fail".into()
    }
}
