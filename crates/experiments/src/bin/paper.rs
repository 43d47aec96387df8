//! The paper's simulations and the CMU protocol, each with the paper's settings and the project's
//! (`lgekf_experiments::paper`): `cargo run --release -p lgekf-experiments --bin paper` prints
//! Markdown tables (docs/paper-experiments.md quotes them) and writes one SVG per figure.
//!
//! Options: `--out DIR` (default `docs/paper`, where the docs link the figures), `--seeds N` (gimbal-lock marker layouts,
//! default 20), `--poses N` (observability poses, default 30), `--no-cmu` (skip Fig. 8 and
//! Tables I, III–IV, which need `../shared/data/cmu_asf_amc`).
//!
//! CMU data: data obtained from mocap.cs.cmu.edu, created with funding from NSF EIA-0196217.

#[path = "../../../cli/src/plot.rs"]
mod plot;

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use plot::{Panel, Series, C_BLUE, C_ORANGE, C_RED};
use plotters::style::RGBColor;

use lgekf_core::lie::Element;
use lgekf_core::model::Model;
use lgekf_experiments::cmu::{
    divergence_onset, experiment_filter_config, prior_joints, resample, run_markers_only,
    run_sequence, simulate_markers, start_state, ExperimentConfig, SequenceReport,
    DIVERGENCE_MIN_TAIL_S, PRIOR_JERK, SEQUENCES,
};
use lgekf_experiments::paper::*;
use lgekf_experiments::{arg_value, CMU_DATA};
use lgekf_io::{cmu_marker_layout, read_amc, read_asf};

/// The error type `plot` expects from its parent module.
pub type CliResult<T> = Result<T, Box<dyn std::error::Error>>;

const C_GREEN: RGBColor = RGBColor(44, 160, 44);
const COLORS: [RGBColor; 4] = [C_BLUE, C_ORANGE, C_RED, C_GREEN];

/// Frame steps of the fine rate grid: 120/n Hz for n = 1…8 (120, 60, 40, 30, 24, 20, 17.1, 15).
const FINE_STEPS: [usize; 8] = [1, 2, 3, 4, 5, 6, 7, 8];

fn main() -> CliResult<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let out = PathBuf::from(arg_value(&args, "--out").unwrap_or_else(|| "docs/paper".into()));
    let seeds: u64 = arg_value(&args, "--seeds").map_or(20, |s| s.parse().expect("--seeds N"));
    let poses: u64 = arg_value(&args, "--poses").map_or(30, |s| s.parse().expect("--poses N"));
    std::fs::create_dir_all(&out)?;
    let t0 = Instant::now();
    gimbal(&out, seeds)?;
    fig5(&out)?;
    fig10(&out)?;
    observability_figs(&out, poses)?;
    if !args.iter().any(|a| a == "--no-cmu") {
        if Path::new(CMU_DATA).exists() {
            cmu(&out)?;
        } else {
            println!("\n(skipped Fig. 8 and Tables I, III–IV: {CMU_DATA} missing)");
        }
    }
    println!(
        "\nfigures in {}; total {:.1} s",
        out.display(),
        t0.elapsed().as_secs_f64()
    );
    Ok(())
}

fn series(name: &str, color: RGBColor, points: Vec<(f64, f64)>) -> Series {
    Series {
        name: name.into(),
        color,
        dashed: false,
        points,
    }
}

fn sorted(mut v: Vec<f64>) -> Vec<f64> {
    v.sort_by(f64::total_cmp);
    v
}

/// Figs. 3–4: D_F over time through the lock, both settings, four filters, `seeds` layouts.
fn gimbal(out: &Path, seeds: u64) -> CliResult<()> {
    println!(
        "### Figs. 3–4: gimbal lock (IV.A), max D_F over 2 s at 100 Hz, {seeds} marker layouts\n"
    );
    println!("| setting | filter | lost (D_F > {LOST_DF}) | max D_F min / median / max | final D_F median |");
    println!("|---|---|---|---|---|");
    for setting in [Setting::Paper, Setting::Project] {
        let mut panels = Vec::new();
        let mut curves = Vec::new();
        for (b, color) in Baseline::ALL.into_iter().zip(COLORS) {
            let runs: Vec<GimbalRun> = (0..seeds).map(|s| run_gimbal(setting, b, s)).collect();
            let max = sorted(runs.iter().map(|r| r.max_df).collect());
            let fin = sorted(runs.iter().map(|r| r.final_df).collect());
            let lost = max.iter().filter(|&&d| d > LOST_DF).count();
            println!(
                "| {setting:?} | {} | {lost}/{seeds} | {:.2e} / {:.2e} / {:.2e} | {:.2e} |",
                b.name(),
                max[0],
                max[max.len() / 2],
                max[max.len() - 1],
                fin[fin.len() / 2]
            );
            let r = &runs[0];
            curves.push(series(
                b.name(),
                color,
                r.t.iter().zip(&r.df).map(|(&t, &d)| (t, d)).collect(),
            ));
            if b == Baseline::LieEkf {
                let lock: Vec<(f64, f64)> =
                    r.t.iter()
                        .zip(&r.second_angle)
                        .map(|(&t, &a)| (t, a.to_degrees()))
                        .collect();
                panels.push(Panel {
                    title: "true second XYZ Euler angle (90° = gimbal lock)".into(),
                    y_label: "deg".into(),
                    log_y: false,
                    series: vec![series("β", C_BLUE, lock)],
                    bands: Vec::new(),
                });
            }
        }
        panels.insert(
            0,
            Panel {
                title: format!("Figs. 3–4, {setting:?} settings, layout 0: D_F = ‖I − R̂ᵀR‖_F"),
                y_label: "D_F".into(),
                log_y: true,
                series: curves,
                bands: Vec::new(),
            },
        );
        let name = format!(
            "fig3_4_gimbal_{}.svg",
            format!("{setting:?}").to_lowercase()
        );
        plot::write_svg(&out.join(name), "time (s)", &panels)?;
    }
    println!(
        "\nPaper: σ 0.01 m, P₀ = I, jerk {PAPER_GIMBAL_JERK:e}, fixed noise, no gate; UKF 2n+1 with κ = {PAPER_UKF_KAPPA}. \
         Project: σ 0.1 mm, jerk 1e4, P₀ = 1e-6·I, the library's adaptation, gate and re-initialisation."
    );
    Ok(())
}

/// Fig. 5: marker noise (σ 1 mm) seen through the Euler angles and the Lie tangent.
fn fig5(out: &Path) -> CliResult<()> {
    let deg = [0.0, 30.0, 60.0, 80.0, 85.0, 88.0, 89.0, 89.5, 89.9];
    let rows = marker_noise_through_angles(
        &deg.iter().map(|d: &f64| d.to_radians()).collect::<Vec<_>>(),
        0.001,
        2000,
        5,
    );
    println!(
        "\n### Fig. 5: 1 mm marker noise seen through the angles (first-order fit, 2000 draws)\n"
    );
    println!("| second Euler angle | worst Euler-angle σ (deg) | worst Lie-tangent σ (deg) |");
    println!("|---|---|---|");
    for (b, e, l) in &rows {
        println!(
            "| {:.1}° | {:.3} | {:.3} |",
            b.to_degrees(),
            e.to_degrees(),
            l.to_degrees()
        );
    }
    let grid: Vec<f64> = (0..=179).map(|k| (k as f64 * 0.5).to_radians()).collect();
    let dense = marker_noise_through_angles(&grid, 0.001, 400, 5);
    let pts = |f: fn(&(f64, f64, f64)) -> f64| {
        dense
            .iter()
            .map(|r| (r.0.to_degrees(), f(r).to_degrees()))
            .collect::<Vec<_>>()
    };
    plot::write_svg(
        &out.join("fig5_marker_noise_through_angles.svg"),
        "second XYZ Euler angle (deg)",
        &[Panel {
            title: "Fig. 5: σ of the angles from 1 mm marker noise".into(),
            y_label: "σ (deg)".into(),
            log_y: true,
            series: vec![
                series("Euler angles (worst)", C_ORANGE, pts(|r| r.1)),
                series("Lie tangent (worst)", C_BLUE, pts(|r| r.2)),
            ],
            bands: Vec::new(),
        }],
    )?;
    Ok(())
}

/// Fig. 10: eigenvalues of the projected marker covariance along the IV.A trajectory.
fn fig10(out: &Path) -> CliResult<()> {
    let sigma = 0.01;
    let ts: Vec<f64> = (0..=200).map(|k| k as f64 * 0.01).collect();
    let eig: Vec<_> = ts
        .iter()
        .map(|&t| projected_covariance_eigenvalues(t, sigma))
        .collect();
    println!(
        "\n### Fig. 10: eigenvalues of σ²(HᵀH)⁻¹, σ = 0.01 m, along the IV.A trajectory (rad²)\n"
    );
    println!("| t (s) | Euler: λ_min / λ_max | Lie: λ_min / λ_max |");
    println!("|---|---|---|");
    for &k in &[0usize, 50, 90, 99, 100, 101, 110, 150, 200] {
        let (e, l) = eig[k];
        // At the exact lock HᵀH is singular (eigenvalue ≈ 1e-300, clamped): no finite variance.
        let big = |v: f64| {
            if v > 1e100 {
                "∞".to_string()
            } else {
                format!("{v:.2e}")
            }
        };
        println!(
            "| {:.2} | {:.2e} / {} | {:.2e} / {} |",
            ts[k],
            e[0],
            big(e[2]),
            l[0],
            big(l[2])
        );
    }
    let cap = 1e6;
    let mut s = Vec::new();
    for (i, (name, color)) in [
        ("Euler λ_max", C_ORANGE),
        ("Euler λ_min", C_RED),
        ("Lie λ_max", C_BLUE),
        ("Lie λ_min", C_GREEN),
    ]
    .into_iter()
    .enumerate()
    {
        let pts = ts
            .iter()
            .zip(&eig)
            .map(|(&t, (e, l))| {
                let v = match i {
                    0 => e[2],
                    1 => e[0],
                    2 => l[2],
                    _ => l[0],
                };
                (t, v.min(cap))
            })
            .collect();
        s.push(series(name, color, pts));
    }
    plot::write_svg(
        &out.join("fig10_projected_covariance.svg"),
        "time (s)",
        &[Panel {
            title: format!("Fig. 10: eigenvalues of σ²(HᵀH)⁻¹ (capped at {cap:e})"),
            y_label: "rad²".into(),
            log_y: true,
            series: s,
            bands: vec![(0.9, 1.1)],
        }],
    )?;
    Ok(())
}

/// Figs. 6–7: convergence from the zero pose, observable and unobservable marker sets.
fn observability_figs(out: &Path, poses: u64) -> CliResult<()> {
    println!("\n### Figs. 6–7: observability (IV.B), converged = D_F < 0.01 on every joint at the end (paper settings 10 s, project 30 s at 100 Hz)\n");
    println!("| setting | filter | converged | of seeds 1–10 |");
    println!("|---|---|---|---|");
    for setting in [Setting::Paper, Setting::Project] {
        for iterations in [1, 3] {
            let (config, noise) = observability_config(setting, iterations);
            let (mut all, mut first) = (0, 0);
            for seed in 1..=poses {
                let secs = observation_seconds(setting);
                let r =
                    run_observability(config.clone(), noise, false, &chain3_pose(seed, 0.0), secs);
                let ok = r.converged(0.01);
                all += ok as usize;
                first += (ok && seed <= 10) as usize;
            }
            println!(
                "| {setting:?} | {} | {all}/{poses} | {first}/10 |",
                if iterations == 1 {
                    "plain LG-EKF (1 step)".to_string()
                } else {
                    format!("iterated LG-EKF ({iterations} steps)")
                }
            );
        }
    }
    let (config, noise) = observability_config(Setting::Paper, 1);
    let mut panels = Vec::new();
    for (second_on_axis, seed, twist, title) in [
        (false, 1, 0.0, "Fig. 6: observable marker set, pose 1"),
        (
            true,
            4,
            0.6,
            "Fig. 7: marker 2 on the joint 2–3 axis, pose 4 (+0.6 rad twist)",
        ),
    ] {
        let r = run_observability(
            config.clone(),
            noise,
            second_on_axis,
            &chain3_pose(seed, twist),
            10.0,
        );
        println!(
            "\n{title}: final D_F per joint {:.2e} {:.2e} {:.2e}, marker MAE {:.3} mm",
            r.final_df[0], r.final_df[1], r.final_df[2], r.final_mae_mm
        );
        let curves = (0..3)
            .map(|j| {
                series(
                    &format!("joint {}", j + 1),
                    COLORS[j],
                    r.df.iter()
                        .enumerate()
                        .map(|(k, d)| (0.1 * (k + 1) as f64, d[j]))
                        .collect(),
                )
            })
            .collect();
        panels.push(Panel {
            title: format!("{title}, paper settings"),
            y_label: "D_F".into(),
            log_y: true,
            series: curves,
            bands: Vec::new(),
        });
    }
    plot::write_svg(&out.join("fig6_7_observability.svg"), "time (s)", &panels)?;
    Ok(())
}

/// Length of an observability run: 10 s with the paper's settings, 30 s with the project's (its
/// 1 mm camera noise and jerk 1e-5 converge more slowly; `tests/filter_observability.rs`).
fn observation_seconds(setting: Setting) -> f64 {
    match setting {
        Setting::Paper => 10.0,
        Setting::Project => 30.0,
    }
}

/// Fig. 8 (MAE over time at 30 Hz) and Tables I, III–IV on the fine grid with peak columns.
fn cmu(out: &Path) -> CliResult<()> {
    let cfg = ExperimentConfig {
        steps: FINE_STEPS.to_vec(),
        ..ExperimentConfig::default()
    };
    let mut reports = Vec::new();
    let mut inputs = Vec::new();
    for (k, (name, asf, amc)) in SEQUENCES.iter().enumerate() {
        let skel = read_asf(format!("{CMU_DATA}/{asf}"))?;
        let motion = read_amc(format!("{CMU_DATA}/{amc}"), &skel)?;
        let layout = cmu_marker_layout(&skel)?;
        let lie = Arc::new(skel.lie_model()?.with_layout(&layout)?);
        let euler = Arc::new(skel.euler_model()?.with_layout(&layout)?);
        let truth = (0..motion.frames)
            .map(|f| motion.configuration(&lie, f))
            .collect::<Result<Vec<_>, _>>()?;
        let c = ExperimentConfig {
            seed: cfg.seed + k as u64,
            ..cfg.clone()
        };
        reports.push(run_sequence(name, &lie, &euler, &truth, motion.rate, &c)?);
        inputs.push((lie, euler, truth, motion.rate, c.seed));
    }
    table1(&reports);
    fine_grid(&reports, &inputs)?;
    tables3_4(&reports);
    // Fig. 8: per-frame MAE at 30 Hz (step 4), one panel per sequence.
    let panels: Vec<Panel> = reports
        .iter()
        .map(|r| {
            let (l, e) = r.at(4).expect("step 4");
            let pts = |run: &lgekf_experiments::cmu::Run| {
                run.frames
                    .iter()
                    .zip(run.mae_per_frame())
                    .map(|(&f, m)| (f as f64 / r.rate, m))
                    .collect::<Vec<_>>()
            };
            Panel {
                title: format!(
                    "Fig. 8: {} at 30 Hz, marker MAE against the true markers",
                    r.name
                ),
                y_label: "mm".into(),
                log_y: true,
                series: vec![
                    series("LG-EKF", C_BLUE, pts(l)),
                    series("Euler EKF", C_ORANGE, pts(e)),
                ],
                bands: Vec::new(),
            }
        })
        .collect();
    plot::write_svg(&out.join("fig8_mae_30hz.svg"), "time (s)", &panels)?;
    Ok(())
}

fn table1(reports: &[SequenceReport]) {
    println!("\n### Table I on the fine grid (120/n Hz, n = 1…8): marker MAE (mm), LG-EKF / Euler EKF; div. = diverged\n");
    let mut head = "| sequence |".to_string();
    for s in FINE_STEPS {
        head += &format!(" {:.1} Hz |", 120.0 / s as f64);
    }
    println!("{head} lowest LG-EKF | lowest EKF |");
    println!("|---|{}---|---|", "---|".repeat(FINE_STEPS.len()));
    let mut holds = 0;
    for r in reports {
        let mut line = format!("| {} |", r.name);
        for s in FINE_STEPS {
            let (l, e) = r.at(s).expect("step");
            let cell = |run: &lgekf_experiments::cmu::Run| {
                format!(
                    "{:.2}{}",
                    run.mae(None),
                    if r.divergence(run).is_some() {
                        " div."
                    } else {
                        ""
                    }
                )
            };
            line += &format!(" {} / {} |", cell(l), cell(e));
        }
        let hz = |v: Option<f64>| v.map_or("none".into(), |x| format!("{x:.1} Hz"));
        let (lo_l, lo_e) = (
            r.lowest_rate_before_divergence(true).0,
            r.lowest_rate_before_divergence(false).0,
        );
        holds += (lo_l.unwrap_or(f64::INFINITY) <= lo_e.unwrap_or(f64::INFINITY)) as usize;
        println!("{line} {} | {} |", hz(lo_l), hz(lo_e));
    }
    println!(
        "\nLG-EKF diverges at the same or a lower rate on {holds} of {} sequences.",
        reports.len()
    );
}

/// One sequence's models, Lie-form truth, capture rate and noise seed.
type Input = (Arc<Model>, Arc<Model>, Vec<Vec<Element>>, f64, u64);

/// Table I on the paper's grid, every integer rate 15–49 Hz: the truth resampled on the group
/// (`cmu::resample`), fresh 1 mm noise (the sequence's seed), the protocol's start (velocity of
/// the first 120 Hz interval) and settings; diverged = per-frame MAE above twice the same
/// filter's 120 Hz MAE to the end, for at least 0.5 s (as `cmu`).
fn fine_grid(reports: &[SequenceReport], inputs: &[Input]) -> CliResult<()> {
    println!(
        "\n### Table I on the paper's grid, 15–49 Hz (every integer rate, resampled motion)\n"
    );
    println!("| sequence | lowest rate LG-EKF | lowest rate EKF | rates 15–49 Hz diverged, LG-EKF / EKF |");
    println!("|---|---|---|---|");
    let mut holds = 0;
    for (r, (lie, euler, truth, rate, seed)) in reports.iter().zip(inputs) {
        let (base_l, base_e) = r.at(1).expect("step 1");
        let start = start_state(lie, euler, truth, *rate)?;
        let prior = prior_joints(lie, &truth[0]);
        let fcfg = experiment_filter_config(0.001, &prior, PRIOR_JERK);
        let mut diverged = [Vec::new(), Vec::new()];
        for hz in (15..=49).rev() {
            let f = hz as f64;
            let t = resample(truth, *rate, f);
            let (clean, noisy) = simulate_markers(lie, &t, 0.001, *seed)?;
            for (i, (model, q0, w0, base)) in [
                (lie, &start.q0_lie, &start.w0_lie, base_l),
                (euler, &start.q0_euler, &start.w0_euler, base_e),
            ]
            .into_iter()
            .enumerate()
            {
                let run = run_markers_only(model, &fcfg, q0, w0, &noisy, &clean, f, 1)?;
                let min_len = (DIVERGENCE_MIN_TAIL_S * f).ceil() as usize;
                if run.failure.is_some()
                    || divergence_onset(&run.mae_per_frame(), 2.0 * base.mae(None), min_len)
                        .is_some()
                {
                    diverged[i].push(hz);
                }
            }
        }
        // Lowest rate such that neither it nor a higher rate of the grid diverged.
        let lowest = |d: &[u32]| -> Option<u32> {
            let first = d.iter().copied().max();
            match first {
                None => Some(15),
                Some(49) => None,
                Some(x) => Some(x + 1),
            }
        };
        let (l, e) = (lowest(&diverged[0]), lowest(&diverged[1]));
        holds += (l.unwrap_or(u32::MAX) <= e.unwrap_or(u32::MAX)) as usize;
        // The diverged rates as descending ranges, e.g. `33, 31–15`.
        let list = |d: &[u32]| {
            if d.is_empty() {
                return "none".to_string();
            }
            let mut parts: Vec<String> = Vec::new();
            let mut i = 0;
            while i < d.len() {
                let mut j = i;
                while j + 1 < d.len() && d[j + 1] + 1 == d[j] {
                    j += 1;
                }
                parts.push(if j == i {
                    format!("{}", d[i])
                } else {
                    format!("{}–{}", d[i], d[j])
                });
                i = j + 1;
            }
            parts.join(", ")
        };
        let hz = |v: Option<u32>| v.map_or("above 49 Hz".to_string(), |x| format!("{x} Hz"));
        println!(
            "| {} | {} | {} | {} / {} |",
            r.name,
            hz(l),
            hz(e),
            list(&diverged[0]),
            list(&diverged[1])
        );
    }
    println!(
        "\nLG-EKF diverges at the same or a lower rate on {holds} of {} sequences (15–49 Hz).",
        reports.len()
    );
    Ok(())
}

fn tables3_4(reports: &[SequenceReport]) {
    println!("\n### Tables III–IV with peak columns: inside gimbal-lock regions (second ASF angle within 9° of ±90°)\n");
    println!("| sequence | rate | joint | frames | MAE LG-EKF | MAE EKF | peak LG-EKF | peak EKF | D_F max LG-EKF | D_F max EKF |");
    println!("|---|---|---|---|---|---|---|---|---|---|");
    for r in reports {
        for step in [1, 3, 4] {
            let (l, e) = r.at(step).expect("step");
            for region in &r.regions {
                let (a, b) = (r.region_errors(l, region), r.region_errors(e, region));
                if a.frames == 0 {
                    continue;
                }
                // Peak: the worst per-frame mean error of the moved markers inside the region.
                let peak = |run: &lgekf_experiments::cmu::Run| {
                    (0..run.frames.len())
                        .filter(|&i| region.inside[run.frames[i]])
                        .map(|i| {
                            let v: Vec<f64> = run.marker_err[i]
                                .iter()
                                .zip(&region.markers)
                                .filter(|(_, &m)| m)
                                .map(|(&x, _)| x)
                                .collect();
                            v.iter().sum::<f64>() / v.len().max(1) as f64
                        })
                        .fold(0.0, f64::max)
                };
                println!(
                    "| {} | {:.0} Hz | {} | {} | {:.2} | {:.2} | {:.2} | {:.2} | {:.3} | {:.3} |",
                    r.name,
                    l.rate,
                    region.joint,
                    a.frames,
                    a.mae,
                    b.mae,
                    peak(l),
                    peak(e),
                    a.df_max,
                    b.df_max
                );
            }
        }
    }
}
