//! `lgekf calibrate`: fits the model's joint centres (segment lengths) and marker positions to a
//! subject from a static or motion recording ([`lgekf_core::calibrate`]), writes the calibrated
//! model as `model.urdf` + `layout.json` (what `track --model DIR/model.urdf --layout
//! DIR/layout.json` loads) and `calibration.csv` (per-marker residual before/after, mm). An
//! OpenSim model's coupled knee translations and coordinate table go into the URDF as lgekf
//! extension elements, so that `track` on it writes the `.mot` of the OpenSim coordinates.

use std::fmt::Write as _;
use std::path::Path;

use lgekf_core::calibrate::{calibrate_trials, CalibrationOptions};
use lgekf_core::lie::{Mat3, Vec3};

use super::markerset;
use super::models::load_for;
use super::track::{read_markers, rotation_to_z, up_axis};
use super::{create_dir, CalibrateArgs, CliResult};

pub fn run(a: &CalibrateArgs) -> CliResult<()> {
    if !(a.hip_prior >= 0.0 && a.hip_prior.is_finite()) {
        return Err(format!("--hip-prior must be ≥ 0 mm (0: none), got {}", a.hip_prior).into());
    }
    let (mut traj, warnings) = read_markers(&a.markers)?;
    let loaded = load_for(&a.model, Some(&traj.labels))?;
    let model = loaded.model.clone();
    outln!("model: {}", loaded.source);
    let map = match &a.model.marker_map {
        Some(p) => markerset::read_marker_map(p)?,
        None => Vec::new(),
    };
    markerset::check_map(&model, &map)?;
    traj.occlude_exact_zeros();
    for w in &warnings {
        outln!("  reader warning: {w}");
    }
    let matched = markerset::match_labels(&model, &traj, &map);
    let n_matched = matched.iter().filter(|m| m.is_some()).count();
    outln!(
        "markers: {} — {} of the model's {} markers found, {} frames at {} Hz",
        a.markers.display(),
        n_matched,
        model.markers.len(),
        traj.frames,
        traj.rate
    );
    if n_matched < 4 {
        return Err(format!(
            "only {n_matched} of the model's markers are in the file: wrong model or layout?"
        )
        .into());
    }
    let names: Vec<&str> = matched
        .iter()
        .zip(&model.markers)
        .map(|(m, mk)| m.as_deref().unwrap_or(mk.name.as_str()))
        .collect();
    let mut traj = traj.select(&names);
    traj.labels = model.markers.iter().map(|m| m.name.clone()).collect();
    let (up, how) = up_axis(a.up, &model, &traj, loaded.osim.is_some());
    outln!("up axis: {how}");
    let r_up: Mat3 = rotation_to_z(up);
    let first = (a.from.max(0.0) * traj.rate).round() as usize;
    let last = a.to.map_or(traj.frames, |t| {
        ((t * traj.rate).round() as usize).min(traj.frames)
    });
    if first >= last {
        return Err(format!("--from/--to select no frame of the {} frames", traj.frames).into());
    }
    let lab = |t: &lgekf_io::MarkerTrajectory, k: usize| -> Vec<f64> {
        t.frame(k)
            .chunks_exact(3)
            .flat_map(|p| {
                let v = r_up * Vec3::new(p[0], p[1], p[2]);
                [v.x, v.y, v.z]
            })
            .collect()
    };
    let frames: Vec<Vec<f64>> = (first..last).map(|k| lab(&traj, k)).collect();
    let mut motion_frames: Vec<Vec<f64>> = Vec::new();
    // --motion: the frames of a motion trial join (its range of motion places the joint centres).
    if let Some(path) = &a.motion {
        let (mut motion, _) = read_markers(path)?;
        motion.occlude_exact_zeros();
        let matched = markerset::match_labels(&model, &motion, &map);
        let names: Vec<&str> = matched
            .iter()
            .zip(&model.markers)
            .map(|(m, mk)| m.as_deref().unwrap_or(mk.name.as_str()))
            .collect();
        let motion = motion.select(&names);
        outln!(
            "motion: {} — {} of the model's markers found, {} frames",
            path.display(),
            matched.iter().filter(|m| m.is_some()).count(),
            motion.frames
        );
        motion_frames.extend((0..motion.frames).map(|k| lab(&motion, k)));
    }
    let options = CalibrationOptions {
        max_frames: a.frames,
        // OpenSim's convention: a segment's frame is where the generic markers put it.
        cluster_rotation_prior: match a.segment_rotation_prior {
            Some(d) if d > 0.0 => d.to_radians(),
            Some(_) => f64::INFINITY,
            None if loaded.osim.is_some() => 2f64.to_radians(),
            None => f64::INFINITY,
        },
        hip_centre_prior: if a.hip_prior > 0.0 {
            a.hip_prior * 1e-3
        } else {
            f64::INFINITY
        },
        ..CalibrationOptions::default()
    };
    let started = std::time::Instant::now();
    let mut trials: Vec<&[Vec<f64>]> = vec![&frames];
    if !motion_frames.is_empty() {
        trials.push(&motion_frames);
    }
    let c = calibrate_trials(&model, &trials, &options)?;
    outln!(
        "calibrated on {} frames (of {}) in {:.2} s, {} iterations",
        c.frames.len(),
        frames.len() + motion_frames.len(),
        started.elapsed().as_secs_f64(),
        c.iterations
    );
    outln!(
        "mean marker residual: {:.1} mm with the template → {:.1} mm calibrated",
        c.mean_before * 1e3,
        c.mean_after * 1e3
    );
    let mut scales = String::new();
    for (name, s) in &c.scales {
        let _ = write!(scales, " {name} {s:.2}");
    }
    outln!("segment length to each joint (× template):{scales}");
    if !c.hip_prior.is_empty() {
        let mut hips = String::new();
        for (name, d) in &c.hip_prior {
            let _ = write!(hips, " {name} {:.1} mm", d * 1e3);
        }
        outln!("hip centres from the pelvis markers (Harrington regression, σ {:.0} mm), off it:{hips}", a.hip_prior);
    }
    if !c.poorly_fitting.is_empty() {
        outln!(
            "warning: {} markers fit no segment within {:.0} mm (wrong link in the layout, a \
             loose or mislabelled marker): {}",
            c.poorly_fitting.len(),
            options.warn_residual * 1e3,
            c.poorly_fitting.join(" ")
        );
    }
    create_dir(&a.out)?;
    let urdf = a.out.join("model.urdf");
    let layout = a.out.join("layout.json");
    // An OpenSim model keeps its coordinate table (the `.mot` columns of `track`) in the URDF.
    let (urdf_text, layout_json) = match &loaded.osim {
        Some(o) => o.calibrated_urdf(&c.model),
        None => c.model.to_urdf(),
    };
    write(&urdf, &urdf_text)?;
    write(&layout, &layout_json.to_json_string())?;
    let mut csv = String::from("marker,link,seen,rms_before_mm,rms_after_mm\n");
    for (i, mk) in c.model.markers.iter().enumerate() {
        let _ = writeln!(
            csv,
            "{},{},{},{:.2},{:.2}",
            mk.name,
            c.model.links[mk.link].name,
            u8::from(c.marker_rms_after[i].is_finite()),
            c.marker_rms_before[i] * 1e3,
            c.marker_rms_after[i] * 1e3
        );
    }
    write(&a.out.join("calibration.csv"), &csv)?;
    outln!(
        "wrote {} and {} (track with --model {} --layout {}), calibration.csv",
        urdf.display(),
        layout.display(),
        urdf.display(),
        layout.display()
    );
    Ok(())
}

fn write(path: &Path, text: &str) -> CliResult<()> {
    std::fs::write(path, text).map_err(|e| format!("cannot write {}: {e}", path.display()).into())
}
