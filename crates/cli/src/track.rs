//! `lgekf track`: a marker recording (and optional IMU samples) through the LG-EKF, the Euler EKF
//! or the UKF; writes joint angles, rotations, marker residuals (CSV), the motion (BVH), a
//! residual plot (SVG), the model's markers and the gap-filled measured markers (TRC, with a
//! fill-flag CSV), for an `.osim` model its coordinates (`coordinates.mot`), and prints a
//! summary. [`trial`] is one recording, used once here and
//! per recording by the batch form ([`super::batch`]), which shares one [`Setup`].
//!
//! Steps:
//! 1. the model (`--model`, `--layout`), in Lie form, or its Euler form for `euler`/`ukf`;
//! 2. the markers (`.c3d`, `.trc`; the C3D reader's warnings are printed; samples exactly at (0, 0, 0) count as occluded, as some
//!    writers store gaps that way), mapped to the model's markers by name (exact, else ignoring
//!    case): model markers the file lacks are occluded throughout, file labels the model lacks
//!    are ignored; both are reported;
//! 3. the vertical axis (`--up`, or detected from the model: the direction from its lowest to its
//!    highest markers at the zero pose, matched on the first frame where they are seen) rotated
//!    to +z; resampling to `--rate`;
//! 4. initialisation ([`Filter::initialize_from_markers`]) on the first frame where at least 60 %
//!    of the matched markers are seen (the best of the first 30 such frames if none fits within
//!    5 cm RMS); frames before it are skipped;
//! 5. per frame: predict, IMU updates at their sample times (`--imu`), marker update; a filter
//!    error re-initialises from that frame (counted in the summary);
//! 6. residuals `‖measured − estimated‖` after the update, over every seen marker (used or
//!    rejected by the gate).

use std::io::BufWriter;
use std::path::Path;
use std::sync::Arc;
use std::time::Instant;

use indicatif::{ProgressBar, ProgressStyle};
use lgekf_core::filter::{Filter, FilterConfig, MarkerStatus, MarkerUpdate};
use lgekf_core::kinematics::{forward_kinematics, marker_positions, Data};
use lgekf_core::lie::{Mat3, Vec3, SO3};
use lgekf_core::model::Model;
use lgekf_io::bvh::{BvhOptions, BvhWriter};
use lgekf_io::csv::{
    marker_residual_mm, read_imu_csv, JointAngleCsv, MarkerFrame, MarkerResidualCsv, RotationCsv,
};
use lgekf_io::{read_c3d_file, read_trc, MarkerTrajectory};
use lgekf_io::{write_fill_flags, write_mot, write_trc};

use super::anatomical::{self, AnatomicalCsv};
use super::markerset;
use super::models::{describe, load_for};
use super::plot::{self, Panel, Series};
use super::stats::{fmt, mean, quantile, table};
use super::{create_dir, CliResult, FilterKind, TrackArgs, Up};

/// Reads a marker file by extension, with the reader's warnings (C3D).
pub fn read_markers(path: &Path) -> CliResult<(MarkerTrajectory, Vec<String>)> {
    let lower = path.to_string_lossy().to_ascii_lowercase();
    if lower.ends_with(".c3d") {
        let f = read_c3d_file(path)?;
        Ok((f.markers, f.warnings))
    } else if lower.ends_with(".trc") {
        Ok((read_trc(path)?, Vec::new()))
    } else {
        Err(format!(
            "cannot tell the format of {}: expected .c3d or .trc",
            path.display()
        )
        .into())
    }
}

/// Rotation taking the unit axis `up` to +z (the shortest one; 180° about x for −z).
pub(crate) fn rotation_to_z(up: Vec3) -> Mat3 {
    let z = Vec3::z();
    let c = up.dot(&z);
    if c < -1.0 + 1e-12 {
        return *SO3::from_axis_angle(&Vec3::x(), std::f64::consts::PI).matrix();
    }
    let axis = up.cross(&z);
    match axis.try_normalize(1e-12) {
        Some(a) => *SO3::from_axis_angle(&a, axis.norm().atan2(c)).matrix(),
        None => Mat3::identity(),
    }
}

/// The recording's up axis as a signed unit axis, from the model: markers in the top and bottom
/// quarters of the model's zero pose, their centroids on the first frame seeing most of them.
pub(crate) fn detect_up(model: &Model, traj: &MarkerTrajectory) -> Option<(Vec3, usize)> {
    let mut data = Data::new(model);
    forward_kinematics(model, &mut data, &model.zero_configuration());
    marker_positions(model, &mut data);
    // Only markers the recording has: a lower-body or partial set has no head markers.
    let mut order: Vec<usize> = (0..model.markers.len())
        .filter(|&i| (0..traj.frames).any(|k| traj.is_visible(k, i)))
        .collect();
    if order.len() < 2 {
        return None;
    }
    order.sort_by(|&a, &b| data.marker_world[a].z.total_cmp(&data.marker_world[b].z));
    let q = (order.len() / 4).max(1);
    let (low, high) = (&order[..q], &order[order.len() - q..]);
    for k in 0..traj.frames {
        let centroid = |set: &[usize]| {
            let pts: Vec<Vec3> = set
                .iter()
                .filter_map(|&i| traj.point(k, i))
                .filter(|p| p.iter().all(|v| v.is_finite()))
                .map(Vec3::from)
                .collect();
            (2 * pts.len() >= set.len() && !pts.is_empty())
                .then(|| pts.iter().sum::<Vec3>() / pts.len() as f64)
        };
        if let (Some(lo), Some(hi)) = (centroid(low), centroid(high)) {
            let d = hi - lo;
            let i = d.iamax();
            if d[i].abs() < 0.2 {
                continue;
            }
            let mut axis = Vec3::zeros();
            axis[i] = d[i].signum();
            return Some((axis, k));
        }
    }
    None
}

/// The recording's vertical axis and how it was found (for the report): `--up` as given; with
/// `auto`, the file's own axes for an OpenSim model (ground = lab frame), else detected from the
/// model's markers ([`detect_up`]), else +z.
pub(crate) fn up_axis(
    up: Up,
    model: &Model,
    traj: &MarkerTrajectory,
    opensim: bool,
) -> (Vec3, String) {
    let given = |u: Vec3| {
        let how = format!("{} (given)", axis_name(&u));
        (u, how)
    };
    match up {
        Up::Auto if opensim => (
            Vec3::z(),
            "the file's own (OpenSim model: ground = lab frame)".into(),
        ),
        Up::Auto => match detect_up(model, traj) {
            Some((u, k)) => (u, format!("{} (detected on frame {k})", axis_name(&u))),
            None => (Vec3::z(), "+z (not detected: too few markers seen)".into()),
        },
        Up::PosX => given(Vec3::x()),
        Up::NegX => given(-Vec3::x()),
        Up::PosY => given(Vec3::y()),
        Up::NegY => given(-Vec3::y()),
        Up::PosZ => given(Vec3::z()),
        Up::NegZ => given(-Vec3::z()),
    }
}

pub(crate) fn axis_name(v: &Vec3) -> String {
    let i = v.iamax();
    format!(
        "{}{}",
        if v[i] > 0.0 { "+" } else { "-" },
        ["x", "y", "z"][i]
    )
}

/// Where a trial's report goes: standard output as it runs (one trial), or a buffer (a batch,
/// whose trials run in parallel).
pub enum Log {
    /// Print each line at once.
    Live,
    /// Collect the lines.
    Buffer(String),
}

impl Log {
    /// One line of the report.
    pub fn line(&mut self, s: &str) {
        match self {
            Log::Live => outln!("{s}"),
            Log::Buffer(b) => {
                b.push_str(s);
                b.push('\n');
            }
        }
    }
}

/// `outln!` into a [`Log`].
macro_rules! logln {
    ($log:expr, $($arg:tt)*) => { $log.line(&format!($($arg)*)) };
}

/// What every trial of a run shares: the arguments and the model in both forms.
pub struct Setup<'a> {
    /// The command's arguments.
    pub args: &'a TrackArgs,
    /// The model in Lie form (marker names, links, up-axis detection).
    pub lie: Arc<Model>,
    /// The model the filter runs on (Lie form, or its Euler form).
    pub model: Arc<Model>,
    /// Marker noise σ in mm.
    pub marker_std_mm: f64,
    /// Where the model came from and what it is (one line).
    pub description: String,
    /// `--marker-map`: recording label → model marker.
    pub marker_map: Vec<(String, String)>,
    /// An OpenSim model's coordinates (`.mot` output) and approximation warnings.
    pub osim: Option<lgekf_io::OsimModel>,
}

impl<'a> Setup<'a> {
    /// Loads `--model` and checks the options shared by all trials.
    pub fn new(a: &'a TrackArgs) -> CliResult<Setup<'a>> {
        // `builtin` picks its marker set from the labels of the first recording.
        let labels = if a.model.model.eq_ignore_ascii_case("builtin") && a.model.layout.is_none() {
            first_recording(&a.markers)
                .and_then(|p| read_markers(&p).ok())
                .map(|(t, _)| t.labels)
        } else {
            None
        };
        let loaded = load_for(&a.model, labels.as_deref())?;
        let marker_std_mm = a
            .marker_std_mm
            .unwrap_or(if loaded.template { 20.0 } else { 5.0 });
        if !(marker_std_mm.is_finite() && marker_std_mm > 0.0) {
            return Err(format!("--marker-std-mm must be > 0, got {marker_std_mm}").into());
        }
        if let Some(rate) = a.rate {
            if !(rate.is_finite() && rate > 0.0) {
                return Err(format!("--rate must be > 0 Hz, got {rate}").into());
            }
        }
        let lie = Arc::new(loaded.model);
        if lie.markers.is_empty() {
            return Err("the model has no markers: give a sensor layout with --layout".into());
        }
        let model = match a.filter {
            FilterKind::Lie => lie.clone(),
            FilterKind::Euler | FilterKind::Ukf => Arc::new(lie.euler(a.euler_order.euler())),
        };
        let mut description = format!("{} — {}", loaded.source, describe(&lie));
        let osim = loaded.osim;
        if let Some(o) = &osim {
            for w in &o.warnings {
                description.push_str(&format!("\n  approximation: {w}"));
            }
        }
        let marker_map = match &a.model.marker_map {
            Some(p) => markerset::read_marker_map(p)?,
            None => Vec::new(),
        };
        markerset::check_map(&lie, &marker_map)?;
        Ok(Setup {
            args: a,
            lie,
            model,
            marker_std_mm,
            description,
            marker_map,
            osim,
        })
    }
}

/// The figures of one tracked trial (a row of the batch summary).
#[derive(Debug, Clone, Default)]
pub struct TrialSummary {
    /// Frames in the recording (after resampling).
    pub frames: usize,
    /// Frames tracked (from the initialisation frame on, at most `--max-frames`).
    pub tracked: usize,
    /// Initialisation frame.
    pub first_frame: usize,
    /// Frame rate (Hz) tracked at.
    pub rate: f64,
    /// Model markers found in the file.
    pub matched: usize,
    /// Model markers.
    pub model_markers: usize,
    /// Residual statistics over seen samples (mm): mean, median, 95th percentile, max.
    pub residual_mm: [f64; 4],
    /// Occluded model-marker samples over tracked frames, %.
    pub occluded_pct: f64,
    /// Samples rejected by the gate.
    pub rejected: usize,
    /// Rejected samples, % of tracked model-marker samples.
    pub rejected_pct: f64,
    /// Frames on which lagging markers were used past the gate (the outlier screen kept them).
    pub gate_suspended: usize,
    /// Re-initialisations of the command after a filter error.
    pub reinit_after_error: usize,
    /// The filter's own automatic re-initialisations (lost: long occlusion or NIS far too high).
    pub reinit_auto: u64,
    /// Filter time per frame (µs).
    pub us_per_frame: f64,
    /// Warnings of the reader (C3D).
    pub warnings: usize,
}

/// `lgekf track`: one trial into `--out`, or a batch when `--markers` names several files or a
/// folder (see [`super::batch`]).
pub fn run(a: &TrackArgs) -> CliResult<()> {
    if a.markers.len() == 1 && !a.markers[0].is_dir() && !a.batch {
        let started = Instant::now();
        let setup = Setup::new(a)?;
        outln!("model: {}", setup.description);
        trial(&setup, &a.markers[0], &a.out, &mut Log::Live, started).map(|_| ())
    } else {
        super::batch::run(a)
    }
}

/// Tracks the recording `path` into the directory `out`, reporting to `log`; returns the
/// trial's figures.
pub fn trial(
    setup: &Setup,
    path: &Path,
    out: &Path,
    log: &mut Log,
    started: Instant,
) -> CliResult<TrialSummary> {
    let a = setup.args;
    let lie = &setup.lie;
    let model = &setup.model;
    let marker_std_mm = setup.marker_std_mm;
    let order = a.euler_order.euler();

    // Markers: read, map, orient, resample.
    let (mut traj, warnings) = read_markers(path)?;
    let zeros = traj.occlude_exact_zeros();
    logln!(
        log,
        "markers: {} — {} labels, {} frames at {} Hz ({:.2} s){}",
        path.display(),
        traj.labels.len(),
        traj.frames,
        traj.rate,
        traj.duration(),
        if zeros > 0 {
            format!(", {zeros} samples at exactly (0, 0, 0) taken as occluded")
        } else {
            String::new()
        }
    );
    for w in &warnings {
        logln!(log, "  reader warning: {w}");
    }
    let matched = markerset::match_labels(lie, &traj, &setup.marker_map);
    let names: Vec<&str> = matched
        .iter()
        .zip(&lie.markers)
        .map(|(m, mk)| m.as_deref().unwrap_or(mk.name.as_str()))
        .collect();
    let missing: Vec<&str> = lie
        .markers
        .iter()
        .zip(&matched)
        .filter(|(_, m)| m.is_none())
        .map(|(mk, _)| mk.name.as_str())
        .collect();
    let ignored: Vec<&str> = traj
        .labels
        .iter()
        .filter(|l| !matched.iter().any(|m| m.as_deref() == Some(l.as_str())))
        .map(String::as_str)
        .collect();
    let n_matched = lie.markers.len() - missing.len();
    logln!(
        log,
        "labels: {n_matched} of the model's {} markers found in the file",
        lie.markers.len()
    );
    if !missing.is_empty() {
        logln!(
            log,
            "  not in the file (occluded throughout): {}",
            missing.join(" ")
        );
    }
    if !ignored.is_empty() {
        logln!(
            log,
            "  file labels the model does not have (ignored): {}",
            ignored.join(" ")
        );
    }
    for (link, found, total, missing) in markerset::per_segment(lie, &matched) {
        if found < total && found < 3 {
            logln!(
                log,
                "  warning: segment {link} has {found} of its {total} markers in the file \
                 (missing: {}){}",
                missing.join(" "),
                if found == 0 {
                    ": it is not observed"
                } else {
                    ""
                }
            );
        }
    }
    if n_matched * 5 < lie.markers.len() * 4 && n_matched >= 3 {
        logln!(
            log,
            "  warning: the labels match only {n_matched} of the model's {} markers: a \
             different preset (--model builtin:cmu|pig|pig-lower|opensim), --layout or \
             --marker-map may fit better",
            lie.markers.len()
        );
    }
    let unobserved = markerset::unobserved_joints(lie, &matched);
    if !unobserved.is_empty() && n_matched >= 3 {
        logln!(
            log,
            "  joints no marker of the file is below (not observed, estimated from the prior \
             only): {}",
            unobserved.join(" ")
        );
    }
    if n_matched < 3 {
        return Err(format!(
            "only {n_matched} of the model's markers are in the file: wrong model or layout?"
        )
        .into());
    }
    let mut traj = traj.select(&names);
    traj.labels = lie.markers.iter().map(|m| m.name.clone()).collect();
    let (up, how) = up_axis(a.up, lie, &traj, setup.osim.is_some());
    logln!(log, "up axis: {how}");
    let r_up = rotation_to_z(up);
    if (r_up - Mat3::identity()).amax() > 0.0 {
        for p in traj.xyz.chunks_exact_mut(3) {
            let v = r_up * Vec3::new(p[0], p[1], p[2]);
            p.copy_from_slice(v.as_slice());
        }
    }
    if let Some(rate) = a.rate {
        if (rate - traj.rate).abs() > 1e-9 * rate {
            let from = traj.rate;
            traj = traj.resample(rate);
            logln!(
                log,
                "resampled {from} Hz → {rate} Hz: {} frames",
                traj.frames
            );
        }
    }
    let frames = a.max_frames.map_or(traj.frames, |m| m.min(traj.frames));
    if frames == 0 {
        return Err("the recording has no frames".into());
    }
    let dt = 1.0 / traj.rate;

    // IMU samples.
    let imu = match &a.imu {
        Some(p) => {
            let names: Vec<&str> = model.imus.iter().map(|i| i.name.as_str()).collect();
            let s = read_imu_csv(p, &names)?;
            logln!(
                log,
                "IMUs: {} — {} samples for {} of the model's {} IMUs",
                p.display(),
                s.time.len(),
                names.len() - s.missing.len(),
                names.len()
            );
            if !s.missing.is_empty() {
                logln!(log, "  not in the file: {}", s.missing.join(" "));
            }
            let seen: Vec<bool> = matched.iter().map(Option::is_some).collect();
            let imus: Vec<bool> = lie
                .imus
                .iter()
                .map(|i| !s.missing.contains(&i.name))
                .collect();
            if let Some(w) = super::observe::unobservable_warning(lie, &seen, &imus) {
                logln!(log, "{w}");
            }
            Some(s)
        }
        None => None,
    };

    // Filter and initialisation.
    let config = FilterConfig {
        marker_std: marker_std_mm * 1e-3,
        marker_update: if a.filter == FilterKind::Ukf {
            MarkerUpdate::Ukf
        } else {
            MarkerUpdate::Ekf
        },
        marker_iterations: a.iterations,
        jerk_rotation: a.jerk_rotation,
        jerk_translation: a.jerk_translation,
        gate_chi2: a.gate_chi2,
        ..FilterConfig::default()
    };
    let mut filter = Filter::new(model.clone(), config)?;
    if let Some(path) = &a.marker_weights {
        let tasks = markerset::read_marker_weights(path)?;
        let names: Vec<&str> = lie.markers.iter().map(|m| m.name.as_str()).collect();
        let weights = tasks.marker_weights(names.iter().copied());
        filter.set_marker_weights(&weights)?;
        let listed = names
            .iter()
            .filter(|n| tasks.markers.contains_key(**n))
            .count();
        let ignored: Vec<&str> = names
            .iter()
            .zip(&weights)
            .filter(|(_, w)| **w == 0.0)
            .map(|(n, _)| *n)
            .collect();
        logln!(
            log,
            "marker weights: {} — {listed} of the model's {} markers listed, weights {:.2}–{:.2} \
             relative to the median{}",
            path.display(),
            names.len(),
            weights.iter().copied().fold(f64::INFINITY, f64::min),
            weights.iter().copied().fold(0.0, f64::max),
            if ignored.is_empty() {
                String::new()
            } else {
                format!("; ignored: {}", ignored.join(" "))
            }
        );
        let mut unknown: Vec<&str> = tasks
            .markers
            .keys()
            .map(String::as_str)
            .filter(|k| !names.contains(k))
            .collect();
        if !unknown.is_empty() {
            unknown.sort_unstable();
            logln!(log, "  not markers of the model: {}", unknown.join(" "));
        }
    }
    let need = (n_matched * 3).div_ceil(5).max(3);
    let visible = |k: usize| {
        (0..lie.markers.len())
            .filter(|&i| traj.is_visible(k, i))
            .count()
    };
    let mut start = None;
    let mut best: Option<(usize, f64)> = None;
    let mut tried = 0;
    let mut too_few = 0;
    for k in 0..frames {
        if visible(k) < need {
            too_few += 1;
            continue;
        }
        tried += 1;
        if let Ok(r) = filter.initialize_from_markers(traj.frame(k)) {
            if r.rms < 0.05 {
                start = Some((k, r.rms));
                break;
            }
            if best.is_none_or(|b| r.rms < b.1) {
                best = Some((k, r.rms));
            }
        }
        if tried >= 30 {
            break;
        }
    }
    let (k0, init_rms) = match (start, best) {
        (Some(s), _) => s,
        (None, Some(b)) => {
            filter.initialize_from_markers(traj.frame(b.0))?;
            b
        }
        (None, None) => {
            return Err(format!(
                "no frame has {need} of the {n_matched} matched markers seen: cannot initialise"
            )
            .into())
        }
    };
    if k0 > 0 {
        let too_few = too_few.min(k0);
        let poor = k0 - too_few;
        let mut why = Vec::new();
        if too_few > 0 {
            why.push(format!(
                "{too_few} had fewer than {need} of the {n_matched} matched markers seen"
            ));
        }
        if poor > 0 {
            why.push(format!("{poor} fitted worse than 50 mm RMS"));
        }
        logln!(
            log,
            "start: skipped the first {k0} frames ({:.3} s): {}; the outputs start at t = {:.3} s \
             (the recording's time base)",
            k0 as f64 * dt,
            why.join(", "),
            k0 as f64 * dt
        );
    }
    logln!(
        log,
        "filter: {} with marker σ {marker_std_mm} mm — initialised on frame {k0} (t = {:.3} s), \
         RMS marker fit {:.1} mm",
        match a.filter {
            FilterKind::Lie => "LG-EKF (Lie form)",
            FilterKind::Euler => "EKF on the Euler form",
            FilterKind::Ukf => "UKF on the Euler form",
        },
        k0 as f64 * dt,
        init_rms * 1e3
    );
    if let Some(s) = &imu {
        still_gyro_bias(&mut filter, s, log)?;
    }

    // Outputs.
    create_dir(out)?;
    let file = |name: &str| -> CliResult<BufWriter<std::fs::File>> {
        let p = out.join(name);
        Ok(BufWriter::new(std::fs::File::create(&p).map_err(|e| {
            format!("cannot create {}: {e}", p.display())
        })?))
    };
    let mut angles = JointAngleCsv::new(file("joint_angles.csv")?, model, order)?;
    let mut rotations = RotationCsv::new(file("joint_rotations.csv")?, model)?;
    let mut anatomical = if anatomical::applies(lie) {
        AnatomicalCsv::new(lie, file("joint_angles_anatomical.csv")?)?
    } else {
        None
    };
    let mut residuals_csv = MarkerResidualCsv::new(file("marker_residuals.csv")?, model)?;
    let mut bvh = BvhWriter::new(model, BvhOptions::default())?;
    // OpenSim outputs: coordinates (.mot), model markers and gap-filled markers (.trc, in the
    // file's axes), the segment rotation of every marker sample for the gap filling.
    let mut mot = setup.osim.as_ref().map(|o| o.mot_table());
    let mut model_markers = traj.clone();
    model_markers.xyz.fill(f64::NAN);
    let mut marker_rot = vec![Mat3::identity(); traj.frames * lie.markers.len()];
    let mut kin = Data::new(model);

    let nm = lie.markers.len();
    let mut est = vec![0.0; 3 * nm];
    let mut all_res: Vec<f64> = Vec::new();
    let mut per_marker: Vec<Vec<f64>> = vec![Vec::new(); nm];
    let (mut occluded, mut rejected, mut seen, mut suspended, mut reinit) = (0, 0, 0, 0, 0);
    let mut curve_mean = Vec::with_capacity(frames);
    let mut curve_p95 = Vec::with_capacity(frames);
    let mut curve_rejected = Vec::with_capacity(frames);
    let mut imu_next = 0usize;
    let mut t_filter = k0 as f64 * dt;
    if let Some(s) = &imu {
        while imu_next < s.time.len() && s.time[imu_next] < t_filter {
            imu_next += 1;
        }
    }
    let bar = (frames - k0 > 2000 && !a.no_progress && matches!(log, Log::Live)).then(|| {
        let b = ProgressBar::new((frames - k0) as u64);
        if let Ok(style) =
            ProgressStyle::with_template("{bar:40} {pos}/{len} frames {elapsed}/{eta}")
        {
            b.set_style(style);
        }
        b
    });
    let mut filter_time = 0.0;
    let mut first_error: Option<String> = None;
    for k in k0..frames {
        let z = traj.frame(k);
        let t = k as f64 * dt;
        let t0 = Instant::now();
        let step = (|| -> Result<(), lgekf_core::filter::FilterError> {
            if let Some(s) = &imu {
                while imu_next < s.time.len() && s.time[imu_next] <= t {
                    let ts = s.time[imu_next];
                    if ts - t_filter > 1e-9 {
                        filter.predict(ts - t_filter)?;
                        t_filter = ts;
                    }
                    if let Some((g, acc)) = s.row(imu_next) {
                        filter.update_imu(g, acc)?;
                    }
                    imu_next += 1;
                }
            }
            if t - t_filter > 1e-9 {
                filter.predict(t - t_filter)?;
                t_filter = t;
            }
            // The initialisation frame is updated too, so that its statistics (NIS, flags) are
            // those of any frame; its information then counts twice, a small overconfidence that
            // the first predictions wash out.
            filter.update_markers(z)?;
            Ok(())
        })();
        filter_time += t0.elapsed().as_secs_f64();
        if let Err(e) = step {
            // A failed call leaves the filter as it was; start again from this frame when it
            // has enough markers, else carry on from the old state.
            reinit += 1;
            first_error.get_or_insert_with(|| format!("frame {k}: {e}"));
            if filter.initialize_from_markers(z).is_ok() {
                t_filter = t;
                let _ = filter.update_markers(z);
            }
        }
        filter.predicted_markers(&mut est)?;
        let status = filter.marker_status();
        let mut frame_res = Vec::with_capacity(nm);
        let mut frame_rejected = 0;
        for i in 0..nm {
            match status[i] {
                MarkerStatus::Occluded => occluded += 1,
                MarkerStatus::Rejected => {
                    rejected += 1;
                    frame_rejected += 1;
                }
                MarkerStatus::Used => {}
            }
            let r = marker_residual_mm(z, &est, i);
            if r.is_finite() {
                seen += 1;
                all_res.push(r);
                per_marker[i].push(r);
                frame_res.push(r);
            }
        }
        if filter.gate_suspended() {
            suspended += 1;
        }
        curve_mean.push((t, mean(&frame_res)));
        curve_p95.push((t, quantile(&frame_res, 0.95)));
        curve_rejected.push((t, frame_rejected as f64));
        residuals_csv.write_frame(&MarkerFrame {
            time: t,
            measured: z,
            estimated: &est,
            nis: filter.marker_nis(),
            status,
            gate_suspended: filter.gate_suspended(),
        })?;
        angles.write_frame(t, filter.configuration())?;
        rotations.write_frame(t, filter.configuration())?;
        if let Some(w) = anatomical.as_mut() {
            filter.joint_rotations(w.rotations_mut())?;
            w.write_row(t)?;
        }
        if let (Some(o), Some(table)) = (&setup.osim, mot.as_mut()) {
            if model.representation == lie.representation {
                o.push_mot_row(table, t, filter.configuration());
            } else {
                o.push_mot_row(
                    table,
                    t,
                    &model.configuration_to_lie(lie, filter.configuration()),
                );
            }
        }
        forward_kinematics(model, &mut kin, filter.configuration());
        let nmk = lie.markers.len();
        for (i, m) in model.markers.iter().enumerate().take(nmk) {
            marker_rot[k * nmk + i] = r_up.transpose() * kin.world_R_link[m.link];
            let p = r_up.transpose() * Vec3::new(est[3 * i], est[3 * i + 1], est[3 * i + 2]);
            model_markers.xyz[3 * (k * nmk + i)..3 * (k * nmk + i) + 3]
                .copy_from_slice(p.as_slice());
        }
        bvh.push_frame(filter.configuration())?;
        if let Some(b) = &bar {
            b.inc(1);
        }
    }
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    angles.finish()?;
    rotations.finish()?;
    let wrote_anatomical = match anatomical {
        Some(w) => {
            w.finish()?;
            true
        }
        None => false,
    };
    residuals_csv.finish()?;
    bvh.write_file(out.join("motion.bvh"), dt)?;
    let mut measured = traj.clone();
    for p in measured.xyz.chunks_exact_mut(3) {
        let v = r_up.transpose() * Vec3::new(p[0], p[1], p[2]);
        p.copy_from_slice(v.as_slice());
    }
    let mut opensim_files =
        String::from("markers_model.trc, markers_filled.trc, markers_filled_flags.csv");
    write_trc(&model_markers, out.join("markers_model.trc"))?;
    // Gaps filled from each marker's segment (eq. G3), else from the filter's predictions.
    let segments: Vec<usize> = model.markers.iter().take(nm).map(|m| m.link).collect();
    let (filled, flags) =
        measured.gap_filled_by_segments(&model_markers, Some(&marker_rot), &segments)?;
    write_trc(&filled, out.join("markers_filled.trc"))?;
    write_fill_flags(&filled, &flags, out.join("markers_filled_flags.csv"))?;
    if let Some(table) = &mot {
        write_mot(table, out.join("coordinates.mot"))?;
        opensim_files.push_str(", coordinates.mot");
    }
    let tracked = frames - k0;
    let samples = tracked * nm;
    let pct = |n: usize| 100.0 * n as f64 / samples.max(1) as f64;
    plot::write_svg(
        &out.join("residuals.svg"),
        "time (s)",
        &[
            Panel {
                title: "marker residual after the update (all seen markers)".into(),
                y_label: "mm".into(),
                log_y: false,
                series: vec![
                    Series {
                        name: "mean".into(),
                        color: plot::C_BLUE,
                        dashed: false,
                        points: curve_mean,
                    },
                    Series {
                        name: "95th percentile".into(),
                        color: plot::C_ORANGE,
                        dashed: true,
                        points: curve_p95,
                    },
                ],
                bands: Vec::new(),
            },
            Panel {
                title: "markers rejected by the gate".into(),
                y_label: "markers".into(),
                log_y: false,
                series: vec![Series {
                    name: "rejected".into(),
                    color: plot::C_RED,
                    dashed: false,
                    points: curve_rejected,
                }],
                bands: Vec::new(),
            },
        ],
    )?;

    // Summary.
    let mut s = String::new();
    s.push_str(&format!(
        "\nframes: {tracked} tracked of {} (from frame {k0}), {:.1} µs per frame\n",
        traj.frames,
        1e6 * filter_time / tracked.max(1) as f64
    ));
    s.push_str(&format!(
        "occlusions: {occluded} of {samples} marker samples ({:.1} %), {} markers never in the file\n",
        pct(occluded),
        missing.len()
    ));
    s.push_str(&format!(
        "rejected markers: {rejected} samples ({:.2} %), lagging markers used past the gate on \
         {suspended} frames, {reinit} re-initialisations after a filter error\n",
        pct(rejected)
    ));
    s.push_str(&format!(
        "automatic re-initialisations (filter lost: long occlusion or NIS far above its \
         expectation): {}\n",
        filter.reinit_count()
    ));
    if let Some(e) = &first_error {
        s.push_str(&format!("first filter error (re-initialised): {e}\n"));
    }
    s.push_str(&format!(
        "marker residual (mm, {seen} seen samples): mean {}, median {}, 95th percentile {}, max {}\n",
        fmt(mean(&all_res), 1),
        fmt(quantile(&all_res, 0.5), 1),
        fmt(quantile(&all_res, 0.95), 1),
        fmt(quantile(&all_res, 1.0), 1)
    ));
    let mut worst: Vec<(usize, f64)> = per_marker
        .iter()
        .enumerate()
        .filter(|(_, v)| !v.is_empty())
        .map(|(i, v)| (i, mean(v)))
        .collect();
    worst.sort_by(|x, y| y.1.total_cmp(&x.1));
    let rows: Vec<Vec<String>> = worst
        .iter()
        .take(8)
        .map(|&(i, m)| {
            vec![
                lie.markers[i].name.clone(),
                lie.links[lie.markers[i].link].name.clone(),
                fmt(m, 1),
                fmt(quantile(&per_marker[i], 0.95), 1),
            ]
        })
        .collect();
    s.push_str("largest mean residuals:\n");
    s.push_str(&table(&["marker", "link", "mean mm", "95th mm"], &rows));
    s.push_str(&format!(
        "wrote {}/: joint_angles.csv{}, joint_rotations.csv, marker_residuals.csv, motion.bvh, \
         residuals.svg, {opensim_files}, summary.txt ({:.2} s)\n",
        out.display(),
        if wrote_anatomical {
            ", joint_angles_anatomical.csv"
        } else {
            ""
        },
        started.elapsed().as_secs_f64()
    ));
    for l in s.lines() {
        log.line(l);
    }
    std::fs::write(out.join("summary.txt"), &s)
        .map_err(|e| format!("cannot write the summary: {e}"))?;
    Ok(TrialSummary {
        frames: traj.frames,
        tracked,
        first_frame: k0,
        rate: traj.rate,
        matched: n_matched,
        model_markers: nm,
        residual_mm: [
            mean(&all_res),
            quantile(&all_res, 0.5),
            quantile(&all_res, 0.95),
            quantile(&all_res, 1.0),
        ],
        occluded_pct: pct(occluded),
        rejected,
        rejected_pct: pct(rejected),
        gate_suspended: suspended,
        reinit_after_error: reinit,
        reinit_auto: filter.reinit_count(),
        us_per_frame: 1e6 * filter_time / tracked.max(1) as f64,
        warnings: warnings.len(),
    })
}

/// Initialises the gyroscope biases from the first still period of the IMU recording, when the
/// filter has bias state and the recording has such a period (`find_still_window`), and says
/// which; the sample interval is the median spacing of the IMU times.
fn still_gyro_bias(
    filter: &mut Filter,
    s: &lgekf_io::csv::ImuSamples,
    log: &mut Log,
) -> CliResult<()> {
    if !filter.config().estimate_gyro_bias || s.time.len() < 2 {
        return Ok(());
    }
    let mut steps: Vec<f64> = s.time.windows(2).map(|w| w[1] - w[0]).collect();
    steps.sort_by(f64::total_cmp);
    let dt = steps[steps.len() / 2];
    match filter.initialize_gyro_bias_from_first_still(&s.gyro, &s.accel, dt)? {
        Some(r) => logln!(
            log,
            "gyro bias: initialised from the still period t = {:.2}–{:.2} s",
            s.time[r.start],
            s.time[r.end - 1]
        ),
        None => logln!(
            log,
            "gyro bias: no still period in the IMU recording; the biases start at 0 (σ {} rad/s)",
            filter.config().initial_gyro_bias_std
        ),
    }
    Ok(())
}

/// The first `.c3d`/`.trc` of `--markers` (a file, or the first such file of a folder).
fn first_recording(paths: &[std::path::PathBuf]) -> Option<std::path::PathBuf> {
    let is_rec = |p: &Path| {
        let l = p.to_string_lossy().to_ascii_lowercase();
        l.ends_with(".c3d") || l.ends_with(".trc")
    };
    for p in paths {
        if p.is_dir() {
            let mut files: Vec<_> = std::fs::read_dir(p)
                .ok()?
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|f| is_rec(f))
                .collect();
            files.sort();
            if let Some(f) = files.into_iter().next() {
                return Some(f);
            }
        } else if is_rec(p) {
            return Some(p.clone());
        }
    }
    None
}
