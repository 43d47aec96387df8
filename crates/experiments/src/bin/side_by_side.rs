//! lgekf half of the side-by-side benchmark against biorbd's `KalmanReconsMarkers`
//! (`bench/side_by_side.sh` runs both; see issue 7).
//!
//! ```text
//! side_by_side <model.bioMod> <dir> [freq_hz=120] [skip_s=1]
//! ```
//!
//! Environment `LGEKF_JERK_ROTATION`, `LGEKF_JERK_TRANSLATION`, `LGEKF_MARKER_STD` (SI units)
//! override the defaults for a tuning run (`LGEKF_JERK_ROTATION=5e2 bash bench/side_by_side.sh`);
//! `LGEKF_ADAPT_NOISE=0` turns the noise adaptation off (`noise_factors_end` in the JSON: the
//! adapted jerk and marker-σ factors at the end), `LGEKF_TRACE=1` prints them every 0.1 s on stderr.
//!
//! `<dir>` holds the files written by `bench/side_by_side.py`:
//! - `q_true.csv`: header = biorbd dof names, one row per frame (rad / m);
//! - `markers_noisy.csv`, `markers_true.csv`: header = `<marker>_x,<marker>_y,<marker>_z,…`
//!   (biorbd's technical marker order), one row per frame (m).
//!
//! The filter is lgekf at its defaults (`FilterConfig::default()`), initialised from the first
//! frame with `initialize_from_markers`, then `predict(1/freq)` + `update_markers` per frame,
//! each frame timed with `Instant`. Each estimate is converted to the Euler form of the same
//! bioMod (biorbd's coordinates) and compared with `q_true` as `bench_kalman.py`'s `q_errors`
//! does (angle differences wrapped to (−π, π]). Writes `<dir>/q_est_lgekf.csv` (biorbd dof order)
//! and prints one JSON object on stdout.

use std::collections::HashMap;
use std::error::Error;
use std::fs;
use std::path::Path;
use std::sync::Arc;
use std::time::Instant;

use lgekf_core::filter::{Filter, FilterConfig, MarkerStatus};
use lgekf_core::lie::Element;
use serde_json::json;

type Res<T> = Result<T, Box<dyn Error>>;

/// A CSV with a header row and numeric rows.
struct Table {
    header: Vec<String>,
    rows: Vec<Vec<f64>>,
}

fn read_csv(path: &Path) -> Res<Table> {
    let text = fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let mut lines = text.lines().filter(|l| !l.trim().is_empty());
    let header: Vec<String> = lines
        .next()
        .ok_or_else(|| format!("{}: empty", path.display()))?
        .split(',')
        .map(|s| s.trim().to_string())
        .collect();
    let mut rows = Vec::new();
    for (i, l) in lines.enumerate() {
        let row: Vec<f64> = l
            .split(',')
            .map(|s| s.trim().parse::<f64>())
            .collect::<Result<_, _>>()
            .map_err(|e| format!("{} row {}: {e}", path.display(), i + 1))?;
        if row.len() != header.len() {
            return Err(format!("{} row {}: {} values", path.display(), i + 1, row.len()).into());
        }
        rows.push(row);
    }
    Ok(Table { header, rows })
}

/// Reorders marker columns (`<name>_x/_y/_z`) into the model's marker order.
fn marker_frames(t: &Table, names: &[String]) -> Res<Vec<Vec<f64>>> {
    let col: HashMap<&str, usize> = t
        .header
        .iter()
        .enumerate()
        .map(|(i, h)| (h.as_str(), i))
        .collect();
    let mut idx = Vec::with_capacity(3 * names.len());
    for n in names {
        for ax in ["x", "y", "z"] {
            let key = format!("{n}_{ax}");
            idx.push(
                *col.get(key.as_str())
                    .ok_or_else(|| format!("marker column {key} missing"))?,
            );
        }
    }
    Ok(t.rows
        .iter()
        .map(|r| idx.iter().map(|&i| r[i]).collect())
        .collect())
}

/// Angle difference wrapped to (−π, π].
fn wrap(d: f64) -> f64 {
    let pi = std::f64::consts::PI;
    let mut x = (d + pi).rem_euclid(2.0 * pi) - pi;
    if x <= -pi {
        x += 2.0 * pi;
    }
    x
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(|a, b| a.partial_cmp(b).unwrap());
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// numpy's default (linear) percentile.
fn percentile(sorted: &[f64], p: f64) -> f64 {
    let x = p / 100.0 * (sorted.len() - 1) as f64;
    let (lo, hi) = (x.floor() as usize, x.ceil() as usize);
    sorted[lo] + (sorted[hi] - sorted[lo]) * (x - lo as f64)
}

fn rms(v: impl Iterator<Item = f64>) -> Option<f64> {
    let (mut s, mut n) = (0.0, 0usize);
    for x in v {
        s += x * x;
        n += 1;
    }
    (n > 0).then(|| (s / n as f64).sqrt())
}

fn main() -> Res<()> {
    let args: Vec<String> = std::env::args().collect();
    if args.len() < 3 {
        return Err("usage: side_by_side <model.bioMod> <dir> [freq_hz=120] [skip_s=1]".into());
    }
    let dir = Path::new(&args[2]);
    let fs_hz: f64 = args.get(3).map_or(Ok(120.0), |s| s.parse())?;
    let skip_s: f64 = args.get(4).map_or(Ok(1.0), |s| s.parse())?;

    let biomod = lgekf_io::read_biomod(&args[1])?;
    let lie_model = biomod.lie_model()?;
    let euler_model = biomod.euler_model()?;
    let marker_names: Vec<String> = lie_model.markers.iter().map(|m| m.name.clone()).collect();

    let q_true = read_csv(&dir.join("q_true.csv"))?;
    let z_noisy = marker_frames(&read_csv(&dir.join("markers_noisy.csv"))?, &marker_names)?;
    let z_true = marker_frames(&read_csv(&dir.join("markers_true.csv"))?, &marker_names)?;
    let n_frames = z_noisy.len();
    if q_true.rows.len() != n_frames || z_true.len() != n_frames || n_frames < 2 {
        return Err("q_true / markers frame counts differ (or < 2 frames)".into());
    }

    // biorbd dof name -> Euler joint index; the bioMod reader names Euler joints as biorbd
    // names its dofs (`Pelvis_TransX`, `Thorax_RotY`, …).
    let mut dof_joint = Vec::with_capacity(q_true.header.len());
    let mut unmatched = Vec::new();
    for name in &q_true.header {
        match euler_model.joint_index(name) {
            Some(j) if euler_model.joints[j].dof() == 1 => dof_joint.push(Some(j)),
            _ => {
                unmatched.push(name.clone());
                dof_joint.push(None);
            }
        }
    }
    let euler_moving = euler_model.moving_joints().count();
    if !unmatched.is_empty() || euler_moving != q_true.header.len() {
        return Err(format!(
            "dof-name mapping failed: unmatched {unmatched:?}; Euler model has {euler_moving} moving joints, biorbd {} dofs",
            q_true.header.len()
        )
        .into());
    }
    let is_rot: Vec<bool> = q_true.header.iter().map(|n| !n.contains("Trans")).collect();

    let model = Arc::new(lie_model);
    // Defaults, unless overridden for a tuning run (LGEKF_JERK_ROTATION, LGEKF_JERK_TRANSLATION,
    // LGEKF_MARKER_STD, SI units).
    let mut config = FilterConfig::default();
    for (var, field) in [
        ("LGEKF_JERK_ROTATION", &mut config.jerk_rotation),
        ("LGEKF_JERK_TRANSLATION", &mut config.jerk_translation),
        ("LGEKF_MARKER_STD", &mut config.marker_std),
    ] {
        if let Ok(v) = std::env::var(var) {
            *field = v.parse().map_err(|e| format!("{var}={v}: {e}"))?;
        }
    }
    if let Ok(v) = std::env::var("LGEKF_ADAPT_NOISE") {
        config.adapt_noise = v != "0";
    }
    let mut filter = Filter::new(model.clone(), config.clone())?;
    let dt = 1.0 / fs_hz;
    let nq = q_true.header.len();
    let mut q_est = vec![vec![0.0; nq]; n_frames];
    let mut pred = vec![0.0; 3 * marker_names.len()];
    let mut marker_dist = Vec::with_capacity(n_frames);
    let mut frame_s = Vec::with_capacity(n_frames);
    let mut used_total = 0usize;
    let mut rejected_total = 0usize;
    let mut gate_suspended_frames = 0usize;
    let mut init_report = None;

    for k in 0..n_frames {
        let z = &z_noisy[k];
        let t0 = Instant::now();
        if k == 0 {
            init_report = Some(filter.initialize_from_markers(z)?);
        } else {
            filter.predict(dt)?;
            used_total += filter.update_markers(z)?;
        }
        frame_s.push(t0.elapsed().as_secs_f64());
        if std::env::var_os("LGEKF_TRACE").is_some() && k % 12 == 0 {
            let (fj, fs) = filter.noise_factors();
            eprintln!("{:.2} {fj:.4} {fs:.4}", k as f64 * dt);
        }
        if k > 0 {
            rejected_total += filter
                .marker_status()
                .iter()
                .filter(|s| **s == MarkerStatus::Rejected)
                .count();
            gate_suspended_frames += filter.gate_suspended() as usize;
        }
        // Outside the timed region: Euler form, and marker error with lgekf's own FK.
        let qe = model.configuration_to_euler(&euler_model, filter.configuration());
        for (d, j) in dof_joint.iter().enumerate() {
            q_est[k][d] = match qe[j.unwrap()] {
                Element::SO2(r) => r.angle(),
                Element::R(x) => x,
                _ => f64::NAN,
            };
        }
        filter.predicted_markers(&mut pred)?;
        let zt = &z_true[k];
        let d: f64 = (0..marker_names.len())
            .map(|i| {
                let (a, b) = (&pred[3 * i..3 * i + 3], &zt[3 * i..3 * i + 3]);
                ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
            })
            .sum::<f64>()
            / marker_names.len() as f64;
        marker_dist.push(d * 1e3);
    }

    // Errors as bench_kalman.py's q_errors (rotations in deg, translations in mm).
    let k0 = (skip_s * fs_hz).round() as usize;
    let err: Vec<Vec<f64>> = (0..n_frames)
        .map(|k| {
            (0..nq)
                .map(|d| {
                    let e = q_est[k][d] - q_true.rows[k][d];
                    if is_rot[d] {
                        wrap(e)
                    } else {
                        e
                    }
                })
                .collect()
        })
        .collect();
    let cols = |rot: bool, from: usize| {
        let err = &err;
        let is_rot = &is_rot;
        (from..n_frames).flat_map(move |k| {
            (0..nq)
                .filter(move |&d| is_rot[d] == rot)
                .map(move |d| err[k][d])
        })
    };
    let deg = 180.0 / std::f64::consts::PI;
    let rot_max_deg_ss = cols(true, k0).fold(0.0f64, |m, e| m.max(e.abs())) * deg;
    let per_dof: serde_json::Map<String, serde_json::Value> = (0..nq)
        .map(|d| {
            let r = rms((k0..n_frames).map(|k| err[k][d])).unwrap_or(f64::NAN);
            let v = if is_rot[d] { r * deg } else { r * 1e3 };
            (q_true.header[d].clone(), json!(v))
        })
        .collect();
    let frame0_rot = rms((0..nq).filter(|&d| is_rot[d]).map(|d| err[0][d])).map(|x| x * deg);

    let first_frame_ms = frame_s[0] * 1e3;
    let mut rest: Vec<f64> = frame_s[1..].iter().map(|s| s * 1e3).collect();
    let mean_ms = rest.iter().sum::<f64>() / rest.len() as f64;
    let median_ms = median(&mut rest);
    let p95_ms = percentile(&rest, 95.0);
    let mean_dist =
        |from: usize| marker_dist[from..].iter().sum::<f64>() / (n_frames - from) as f64;

    // q estimates for the Python side (marker error through biorbd's FK, cross-check).
    let mut csv = q_true.header.join(",");
    csv.push('\n');
    for row in &q_est {
        let line: Vec<String> = row.iter().map(|v| format!("{v:.17e}")).collect();
        csv.push_str(&line.join(","));
        csv.push('\n');
    }
    fs::write(dir.join("q_est_lgekf.csv"), csv)?;

    let init = init_report.unwrap();
    let out = json!({
        "filter": "lgekf",
        "config": format!("{config:?}"),
        "noise_factors_end": filter.noise_factors(),
        "model": args[1],
        "nq": nq,
        "lie_dof": model.dof,
        "lie_joints": model.moving_joints().count(),
        "n_markers": marker_names.len(),
        "frames": n_frames,
        "freq": fs_hz,
        "init": {"iterations": init.iterations, "visible": init.visible, "rms_mm": init.rms * 1e3},
        "rot_rms_deg_all": rms(cols(true, 0)).map(|x| x * deg),
        "rot_rms_deg_ss": rms(cols(true, k0)).map(|x| x * deg),
        "trans_rms_mm_all": rms(cols(false, 0)).map(|x| x * 1e3),
        "trans_rms_mm_ss": rms(cols(false, k0)).map(|x| x * 1e3),
        "rot_max_deg_ss": rot_max_deg_ss,
        "per_dof_rms_ss": per_dof,
        "frame0_rot_rms_deg": frame0_rot,
        "marker_mean_dist_mm_all_lgekf_fk": mean_dist(0),
        "marker_mean_dist_mm_ss_lgekf_fk": mean_dist(k0),
        "markers_used_per_frame": used_total as f64 / (n_frames - 1) as f64,
        "markers_rejected_total": rejected_total,
        "gate_suspended_frames": gate_suspended_frames,
        "first_frame_ms": first_frame_ms,
        "median_ms": median_ms,
        "mean_ms": mean_ms,
        "p95_ms": p95_ms,
    });
    println!("{}", serde_json::to_string(&out)?);
    Ok(())
}
