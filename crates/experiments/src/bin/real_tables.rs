//! The paper's Tables I–II on **real** markers (issue 19): the CMU C3D trials of
//! `../shared/data/cmu_c3d`, the built-in skeleton calibrated from each trial itself
//! (`lgekf_core::calibrate`), then the LG-EKF and the Euler-angle EKF with the library defaults
//! (default outlier handling, noise adaptation, automatic re-initialisation), started from the
//! markers of the first frame, at 120 Hz and on the paper's fine grid 15–49 Hz (the recording
//! resampled).
//!
//! - Table II: marker MAE (mm, ‖measured − estimated‖ after the update, every seen marker) per
//!   marker group at 40 Hz; the "IK" column is a per-frame inverse kinematics of the same
//!   calibrated model (the multi-start Levenberg–Marquardt fit of every 4th frame), the
//!   reference of the divergence criterion.
//! - Table I: per filter, the lowest rate of the grid above which no rate diverges, with the
//!   paper's criterion: the MAE over the last second above twice the IK MAE. Also the share of
//!   frames above that bound (lost for a while, then re-initialised).
//!
//! `cargo run --release -p lgekf-experiments --bin real_tables [-- --trials 01_01,85_02]`.
//! Prints Markdown. CMU data: data obtained from mocap.cs.cmu.edu, created with funding from
//! NSF EIA-0196217.

use std::sync::Arc;
use std::time::Instant;

use lgekf_core::calibrate::{calibrate, CalibrationOptions};
use lgekf_core::filter::{Filter, FilterConfig};
use lgekf_core::model::{builtin, EulerOrder, Model};
use lgekf_experiments::arg_value;
use lgekf_experiments::cmu::MarkerGroup;
use lgekf_io::{read_c3d_file, MarkerTrajectory};

const DATA: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared/data/cmu_c3d");

/// One filter run: per frame, per marker, the residual (mm; NaN where not seen).
struct RunResult {
    residual: Vec<Vec<f64>>,
}

impl RunResult {
    fn mae(&self, mask: Option<&[bool]>) -> f64 {
        let (mut s, mut n) = (0.0, 0usize);
        for row in &self.residual {
            for (i, v) in row.iter().enumerate() {
                if v.is_finite() && mask.is_none_or(|m| m[i]) {
                    s += v;
                    n += 1;
                }
            }
        }
        s / n.max(1) as f64
    }

    fn mae_per_frame(&self) -> Vec<f64> {
        self.residual
            .iter()
            .map(|row| {
                let seen: Vec<f64> = row.iter().copied().filter(|v| v.is_finite()).collect();
                seen.iter().sum::<f64>() / seen.len().max(1) as f64
            })
            .collect()
    }
}

fn frames_of(traj: &MarkerTrajectory) -> Vec<Vec<f64>> {
    (0..traj.frames).map(|k| traj.frame(k).to_vec()).collect()
}

fn run(model: &Arc<Model>, frames: &[Vec<f64>], rate: f64) -> RunResult {
    let config = FilterConfig::default();
    let mut f = Filter::new(model.clone(), config).expect("filter");
    let m = model.markers.len();
    let mut est = vec![0.0; 3 * m];
    let mut residual = Vec::with_capacity(frames.len());
    let mut started = false;
    for z in frames {
        if !started {
            started = f.initialize_from_markers(z).is_ok();
        } else {
            // A failed call changes nothing; the next frame carries on.
            let _ = f.predict(1.0 / rate).and_then(|_| f.update_markers(z));
        }
        let row = if started && f.predicted_markers(&mut est).is_ok() {
            (0..m)
                .map(|i| {
                    let d: f64 = (0..3)
                        .map(|c| (z[3 * i + c] - est[3 * i + c]).powi(2))
                        .sum();
                    1e3 * d.sqrt()
                })
                .collect()
        } else {
            vec![f64::NAN; m]
        };
        residual.push(row);
    }
    RunResult { residual }
}

/// Per-frame IK of every 4th frame: the mean residual (mm) of the multi-start LM fit.
fn ik_mae(model: &Arc<Model>, frames: &[Vec<f64>], mask: Option<&[bool]>) -> f64 {
    let mut f = Filter::new(model.clone(), FilterConfig::default()).expect("filter");
    let m = model.markers.len();
    let mut est = vec![0.0; 3 * m];
    let (mut s, mut n) = (0.0, 0usize);
    for z in frames.iter().step_by(4) {
        if f.initialize_from_markers(z).is_err() || f.predicted_markers(&mut est).is_err() {
            continue;
        }
        for i in 0..m {
            let d: f64 = (0..3)
                .map(|c| (z[3 * i + c] - est[3 * i + c]).powi(2))
                .sum();
            if d.is_finite() && mask.is_none_or(|mk| mk[i]) {
                s += 1e3 * d.sqrt();
                n += 1;
            }
        }
    }
    s / n.max(1) as f64
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let trials = arg_value(&args, "--trials").unwrap_or_else(|| "01_01,85_02".into());
    let t0 = Instant::now();
    let grid: Vec<f64> = (15..=49).step_by(2).map(f64::from).collect();
    let mut table1 = String::from(
        "| trial | filter | lowest rate not diverged (Hz) | rates diverged | frames above 2×IK, 15–49 Hz |\n|---|---|---|---|---|\n",
    );
    let mut table2 = String::from("| trial | filter | all |");
    for g in MarkerGroup::ALL {
        table2 += &format!(" {} |", g.name());
    }
    table2 += "\n|---|---|---|---|---|---|---|---|\n";
    let mut per_rate = String::from("| trial | filter | 120 Hz |");
    for r in &grid {
        per_rate += &format!(" {r:.0} |");
    }
    per_rate += &format!("\n|---|---|---|{}\n", "---|".repeat(grid.len()));
    for trial in trials.split(',') {
        let file = read_c3d_file(format!("{DATA}/{trial}.c3d")).unwrap_or_else(|e| panic!("{e}"));
        let template = builtin::full_body();
        let names: Vec<&str> = template.markers.iter().map(|m| m.name.as_str()).collect();
        let mut traj = file.markers.select(&names);
        traj.occlude_exact_zeros();
        let all = frames_of(&traj);
        let cal = calibrate(&template, &all, &CalibrationOptions::default()).expect("calibrate");
        eprintln!(
            "{trial}: calibrated {:.1} → {:.1} mm ({:.1} s)",
            cal.mean_before * 1e3,
            cal.mean_after * 1e3,
            t0.elapsed().as_secs_f64()
        );
        let lie = Arc::new(cal.model);
        let euler = Arc::new(lie.euler(EulerOrder::XYZ));
        let masks: Vec<Vec<bool>> = MarkerGroup::ALL
            .iter()
            .map(|&g| {
                lie.markers
                    .iter()
                    .map(|m| MarkerGroup::of_cmu_marker(&m.name) == Some(g))
                    .collect()
            })
            .collect();
        let ik = ik_mae(&lie, &all, None);
        let bound = 2.0 * ik;
        let at40 = traj.resample(40.0);
        let f40 = frames_of(&at40);
        let mut row = format!("| {trial} | IK (per frame) | {ik:.2} |");
        for mk in &masks {
            row += &format!(" {:.2} |", ik_mae(&lie, &f40, Some(mk)));
        }
        table2 += &(row + "\n");
        for (name, model) in [("LG-EKF", &lie), ("Euler EKF", &euler)] {
            let r40 = run(model, &f40, 40.0);
            let mut row = format!("| {trial} | {name} | {:.2} |", r40.mae(None));
            for mk in &masks {
                row += &format!(" {:.2} |", r40.mae(Some(mk)));
            }
            table2 += &(row + "\n");
            let full = run(model, &all, traj.rate);
            let mut rates_row = format!("| {trial} | {name} | {:.2} |", full.mae(None));
            let (mut diverged, mut above, mut total) = (Vec::new(), 0usize, 0usize);
            for &rate in &grid {
                let frames = frames_of(&traj.resample(rate));
                let r = run(model, &frames, rate);
                let per = r.mae_per_frame();
                above += per.iter().filter(|v| v.is_nan() || **v > bound).count();
                total += per.len();
                let tail = (rate as usize).min(per.len());
                let tail_mae = per[per.len() - tail..].iter().sum::<f64>() / tail.max(1) as f64;
                if tail_mae.is_nan() || tail_mae > bound {
                    diverged.push(rate);
                }
                rates_row += &format!(" {:.1} |", r.mae(None));
            }
            per_rate += &(rates_row + "\n");
            let lowest = grid
                .iter()
                .rev()
                .take_while(|r| !diverged.contains(r))
                .last()
                .map_or("none".to_string(), |r| format!("{r:.0}"));
            let list = if diverged.is_empty() {
                "–".to_string()
            } else {
                diverged
                    .iter()
                    .map(|r| format!("{r:.0}"))
                    .collect::<Vec<_>>()
                    .join(" ")
            };
            table1 += &format!(
                "| {trial} | {name} | {lowest} | {list} | {:.1} % |\n",
                100.0 * above as f64 / total.max(1) as f64
            );
            eprintln!("{trial} {name}: {:.1} s", t0.elapsed().as_secs_f64());
        }
    }
    println!("Table II on real markers: marker MAE (mm) at 40 Hz, calibrated from the trial, defaults:\n");
    println!("{table2}");
    println!("Table I on real markers: divergence = MAE of the last second above 2 × the per-frame IK MAE:\n");
    println!("{table1}");
    println!("Marker MAE (mm) per rate:\n");
    println!("{per_rate}");
}
