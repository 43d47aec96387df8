//! Survey of `initialize_from_markers` on every CMU ASF/AMC sequence of ../shared/data: every
//! `--step`-th frame (default 20), the CMU 41 markers with N(0, σ²) noise (σ = 1 mm) for
//! `--seeds` seeds (default 3), `marker_std = σ` and library defaults otherwise. Per sequence:
//! frames, worst RMS of the initial pose's markers against the TRUE markers, frames above 1.5σ,
//! worst fit RMS against the noisy markers beside the noise-only RMS (the true pose's fit), worst
//! orientation error of a link with ≥ 2 markers, the slowest and mean init time (fastest of
//! `--repeat` identical solves, default 3) and the mean Levenberg–Marquardt iterations.
//!
//! `--euler` runs the same on the Euler form of the skeletons.
//!
//! `cargo run --release -p lgekf-experiments --bin init_survey [-- --step 20 --seeds 3 --repeat 3]`

use std::sync::Arc;
use std::time::Instant;

use lgekf_core::filter::{Filter, FilterConfig};
use lgekf_core::kinematics::{forward_kinematics, marker_positions, Data};
use lgekf_core::lie::Mat3;
use lgekf_core::model::Model;
use lgekf_experiments::cmu::{simulate_markers, SEQUENCES};

fn rms(a: &[f64], b: &[f64]) -> f64 {
    let s: f64 = a.iter().zip(b).map(|(x, y)| (x - y).powi(2)).sum();
    (s / (a.len() / 3) as f64).sqrt()
}

fn angle(a: &Mat3, b: &Mat3) -> f64 {
    let c = ((a.transpose() * b).trace() - 1.0) / 2.0;
    c.clamp(-1.0, 1.0).acos()
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let arg = |name: &str, default: usize| -> usize {
        args.iter()
            .position(|a| a == name)
            .and_then(|i| args.get(i + 1))
            .and_then(|v| v.parse().ok())
            .unwrap_or(default)
    };
    let (step, seeds, repeat) = (
        arg("--step", 20),
        arg("--seeds", 3) as u64,
        arg("--repeat", 3),
    );
    let euler = args.iter().any(|a| a == "--euler");
    let sigma = 0.001;
    let root = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../../shared/data/cmu_asf_amc"
    );
    let config = FilterConfig {
        marker_std: sigma,
        ..FilterConfig::default()
    };
    println!(
        "| sequence | inits | worst RMS vs truth (mm) | > 1.5σ | worst fit / noise-only (mm) | worst link angle (°) | slowest / mean (ms) | mean iterations |"
    );
    println!("|---|---|---|---|---|---|---|---|");
    let (mut all_worst_ms, mut all_ms, mut all_n) = (0.0f64, 0.0, 0usize);
    for (_, asf, amc) in SEQUENCES {
        let skel = lgekf_io::read_asf(format!("{root}/{asf}"))?;
        let motion = lgekf_io::read_amc(format!("{root}/{amc}"), &skel)?;
        let layout = lgekf_io::cmu_marker_layout(&skel)?;
        let model = if euler {
            skel.euler_model()?
        } else {
            skel.lie_model()?
        };
        let lie: Arc<Model> = Arc::new(model.with_layout(&layout)?);
        let frames: Vec<usize> = (0..motion.frames).step_by(step).collect();
        let truth: Vec<_> = frames
            .iter()
            .map(|&k| motion.configuration(&lie, k))
            .collect::<Result<_, _>>()?;
        let checked: Vec<usize> = (1..lie.links.len())
            .filter(|&l| lie.link_markers[l].len() >= 2)
            .collect();
        let mut data = Data::new(&lie);
        let mut truth_r = Vec::new();
        for q in &truth {
            forward_kinematics(&lie, &mut data, q);
            truth_r.push(data.world_R_link.clone());
        }
        let (mut n, mut above) = (0usize, 0usize);
        let (mut worst, mut worst_at) = (0.0f64, (0usize, 0u64));
        let (mut worst_fit, mut worst_noise) = (0.0f64, 0.0f64);
        let (mut worst_angle, mut worst_link) = (0.0f64, 0usize);
        let (mut slowest, mut total_ms, mut iters) = (0.0f64, 0.0, 0usize);
        for seed in 0..seeds {
            let (t_all, z_all) = simulate_markers(&lie, &truth, sigma, seed)?;
            for (i, (t, z)) in t_all.iter().zip(&z_all).enumerate() {
                let mut f = Filter::new(lie.clone(), config.clone())?;
                // The fastest of `repeat` identical solves: the machine's load only adds.
                let mut ms = f64::INFINITY;
                let mut report = None;
                for _ in 0..repeat {
                    let start = Instant::now();
                    report = Some(f.initialize_from_markers(z)?);
                    ms = ms.min(start.elapsed().as_secs_f64() * 1e3);
                }
                let report = report.ok_or("--repeat must be at least 1")?;
                slowest = slowest.max(ms);
                total_ms += ms;
                iters += report.iterations;
                forward_kinematics(&lie, &mut data, f.configuration());
                marker_positions(&lie, &mut data);
                let h: Vec<f64> = data
                    .marker_world
                    .iter()
                    .flat_map(|p| [p.x, p.y, p.z])
                    .collect();
                let e = rms(&h, t);
                n += 1;
                if e > 1.5 * sigma {
                    above += 1;
                }
                if e > worst {
                    worst = e;
                    worst_at = (frames[i], seed);
                    worst_fit = report.rms;
                    worst_noise = rms(z, t);
                }
                for &l in &checked {
                    let a = angle(&data.world_R_link[l], &truth_r[i][l]);
                    if a > worst_angle {
                        worst_angle = a;
                        worst_link = l;
                    }
                }
            }
        }
        all_worst_ms = all_worst_ms.max(slowest);
        all_ms += total_ms;
        all_n += n;
        let name = amc.rsplit('/').next().unwrap_or(amc);
        println!(
            "| {name} | {n} | {:.2} (frame {}, seed {}) | {above} | {:.2} / {:.2} | {:.1} ({}) | {slowest:.1} / {:.2} | {:.0} |",
            1e3 * worst,
            worst_at.0,
            worst_at.1,
            1e3 * worst_fit,
            1e3 * worst_noise,
            worst_angle.to_degrees(),
            lie.links[worst_link].name,
            total_ms / n as f64,
            iters as f64 / n as f64,
        );
    }
    println!(
        "all: {all_n} inits, slowest {all_worst_ms:.1} ms, mean {:.2} ms ({} build)",
        all_ms / all_n as f64,
        if cfg!(debug_assertions) {
            "debug"
        } else {
            "optimised"
        }
    );
    Ok(())
}
