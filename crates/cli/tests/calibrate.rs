//! `lgekf calibrate` + `lgekf track` on the real CMU C3D trials (issue 19): the subject
//! calibrated from the trial itself, then tracked at 40 Hz (the paper's Table II rate) with the
//! defaults; the mean marker residual must fall from the template's ~30 mm to ≤ 15 mm (the
//! paper's 14.74 mm) and to ≤ 10 mm on 01_01.
//!
//! CMU data: data obtained from mocap.cs.cmu.edu, created with funding from NSF EIA-0196217.

use std::path::{Path, PathBuf};
use std::process::Command;

const BIN: &str = env!("CARGO_BIN_EXE_lgekf");

/// The scratch folder of `name` (see [`scratch`]).
fn scratch_dir(name: &str) -> PathBuf {
    Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("cal_{name}"))
}

fn scratch(name: &str) -> PathBuf {
    let dir = scratch_dir(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn run(args: &[&str]) -> String {
    let out = Command::new(BIN).args(args).output().expect("run lgekf");
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(
        out.status.success(),
        "lgekf {args:?} failed:\n{text}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    text
}

/// The number after `key` in `text`, e.g. `mean 11.1` → 11.1.
fn number_after(text: &str, key: &str) -> f64 {
    let at = text
        .find(key)
        .unwrap_or_else(|| panic!("no '{key}' in:\n{text}"))
        + key.len();
    text[at..]
        .trim_start()
        .split(|c: char| !(c.is_ascii_digit() || c == '.'))
        .next()
        .and_then(|s| s.parse().ok())
        .unwrap_or_else(|| panic!("no number after '{key}' in:\n{text}"))
}

/// `lgekf calibrate <cal_args> --markers stat`, then `lgekf track` of `trial` with the calibrated
/// model and `track_args`, in the scratch folder `name`; returns both reports.
fn calibrate_then_track(
    name: &str,
    cal_args: &[&str],
    stat: &Path,
    trial: &Path,
    track_args: &[&str],
) -> (String, String) {
    let dir = scratch(name);
    let cal = dir.join("cal");
    let (cal_s, out) = (cal.to_str().unwrap(), dir.join("track"));
    let mut args = vec!["calibrate"];
    args.extend_from_slice(cal_args);
    args.extend(["--markers", stat.to_str().unwrap(), "--out", cal_s]);
    let report = run(&args);
    let (urdf, layout) = (cal.join("model.urdf"), cal.join("layout.json"));
    let mut args = vec!["track", "--model", urdf.to_str().unwrap()];
    args.extend(["--layout", layout.to_str().unwrap()]);
    args.extend_from_slice(track_args);
    args.extend([
        "--markers",
        trial.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    (report, run(&args))
}

fn calibrated_residual(trial: &str) -> (f64, f64, f64) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join(format!("../../../shared/data/cmu_c3d/{trial}.c3d"));
    assert!(path.exists(), "{} is missing", path.display());
    let (report, tracked) = calibrate_then_track(
        trial,
        &["--model", "builtin"],
        &path,
        &path,
        &["--rate", "40"],
    );
    let before = number_after(&report, "mean marker residual:");
    let c3d = path.to_str().unwrap();
    let dir = scratch(&format!("{trial}_template"));
    let template = run(&[
        "track",
        "--model",
        "builtin",
        "--markers",
        c3d,
        "--rate",
        "40",
        "--out",
        dir.to_str().unwrap(),
    ]);
    let after = number_after(&tracked, "seen samples): mean");
    let template = number_after(&template, "seen samples): mean");
    println!("{trial}: calibration fit {before:.1} mm on the template; tracked at 40 Hz: template {template:.1} mm, calibrated {after:.1} mm");
    (before, template, after)
}

#[test]
fn cmu_01_01_calibrated_from_the_trial_tracks_within_10_mm_at_40_hz() {
    let (_, template, after) = calibrated_residual("01_01");
    assert!(
        template > 20.0,
        "the template itself tracks at {template} mm: the test lost its point"
    );
    assert!(
        after <= 10.0,
        "calibrated 01_01 at 40 Hz: mean residual {after} mm > 10 mm"
    );
}

#[test]
fn cmu_85_02_calibrated_from_the_trial_tracks_within_15_mm_at_40_hz() {
    let (_, template, after) = calibrated_residual("85_02");
    assert!(
        template > 20.0,
        "the template itself tracks at {template} mm: the test lost its point"
    );
    assert!(
        after <= 15.0,
        "calibrated 85_02 at 40 Hz: mean residual {after} mm > 15 mm"
    );
}

/// A BTS/Davis static + dynamic pair (c3d.org sample28) through `--model builtin:pig` and a
/// marker map: calibrated on the static trial, the dynamic trial tracks within 15 mm (mean),
/// the y-up recording is detected from the markers it has, and the skipped start is reported.
#[test]
fn bts_static_and_dynamic_pair_runs_end_to_end_with_a_marker_map() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let s = root.join("../shared/data/c3d_samples_btk/c3d.org/sample28");
    let map = root.join("docs/examples/bts_davis_to_pig.map");
    let map = map.to_str().unwrap();
    let (report, tracked) = calibrate_then_track(
        "sample28",
        &["--model", "builtin:pig", "--marker-map", map],
        &s.join("standing.C3D"),
        &s.join("dynamic.C3D"),
        &["--marker-map", map],
    );
    assert!(
        report.contains("16 of the model's 40 markers found"),
        "{report}"
    );
    println!("{tracked}");
    assert!(tracked.contains("up axis: +y (detected"), "{tracked}");
    assert!(
        tracked.contains("start: skipped the first 27 frames"),
        "{tracked}"
    );
    assert!(
        tracked.contains("not observed"),
        "the arms are reported unobserved:\n{tracked}"
    );
    let mean = number_after(&tracked, "seen samples): mean");
    assert!(mean <= 15.0, "sample28 dynamic: mean residual {mean} mm");
}

/// The Neura Vicon trial, calibrated from itself on `builtin` with the joint-centre layout and
/// tracked (defaults) into the scratch folder `name`: the trial's path and `track`'s output.
fn calibrate_then_track_neura(name: &str) -> (PathBuf, String) {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let c3d = root
        .join("../shared/data/imu_vicon_neura_sparse_gaittoolbox/vicon/S02-Trial-Walk-1-vicon.c3d");
    let layout = root.join("docs/examples/neura_vicon_layout.json");
    let cal_args = ["--model", "builtin", "--layout", layout.to_str().unwrap()];
    let (_, tracked) = calibrate_then_track(name, &cal_args, &c3d, &c3d, &[]);
    (c3d, tracked)
}

/// The Vicon trial of the Neura sparse-IMU set holds Plug-in Gait joint centres (`LFEP`,
/// `LFEO`, `LTIO`, …), placed by `docs/examples/neura_vicon_layout.json`: calibrated and
/// tracked, the lower body follows within 5 mm (mean) and the upper body is reported unobserved.
#[test]
fn neura_vicon_joint_centres_run_end_to_end_with_a_layout() {
    let (_, tracked) = calibrate_then_track_neura("neura");
    assert!(
        tracked.contains("9 of the model's 9 markers found"),
        "{tracked}"
    );
    assert!(
        tracked.contains("not observed, estimated from the prior only): lumbar neck"),
        "{tracked}"
    );
    let mean = number_after(&tracked, "seen samples): mean");
    println!("neura vicon: mean residual {mean} mm");
    assert!(mean <= 5.0, "neura vicon: mean residual {mean} mm");
}

/// `builtin` picks the marker set from the labels: CMU for a CMU trial, Plug-in Gait lower
/// body for a trial whose labels are that set's (written here as a TRC).
#[test]
fn builtin_detects_the_marker_set_from_the_labels() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let dir = scratch("detect");
    let cmu = root.join("../shared/data/cmu_c3d/85_02.c3d");
    let out = run(&[
        "track",
        "--model",
        "builtin",
        "--markers",
        cmu.to_str().unwrap(),
        "--max-frames",
        "20",
        "--out",
        dir.join("cmu").to_str().unwrap(),
    ]);
    assert!(
        out.contains("CMU 41-marker set (--model builtin:cmu) (detected: 41 of its 41"),
        "{out}"
    );
    // A lower-body Plug-in Gait TRC: the 17 marker names at a standing pose, 10 frames.
    let names = [
        "LASI", "RASI", "LPSI", "RPSI", "SACR", "LTHI", "LKNE", "LTIB", "LANK", "LHEE", "LTOE",
        "RTHI", "RKNE", "RTIB", "RANK", "RHEE", "RTOE",
    ];
    let model = lgekf_core::model::builtin::skeleton()
        .with_layout(&lgekf_core::model::builtin::pig_layout())
        .unwrap();
    let mut data = lgekf_core::kinematics::Data::new(&model);
    lgekf_core::kinematics::forward_kinematics(&model, &mut data, &model.zero_configuration());
    lgekf_core::kinematics::marker_positions(&model, &mut data);
    let mut trc = format!(
        "PathFileType\t4\t(X/Y/Z)\tlower.trc\nDataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\tOrigDataStartFrame\tOrigNumFrames\n100\t100\t10\t{n}\tmm\t100\t1\t10\nFrame#\tTime\t{}\n\t\t{}\n",
        names.join("\t\t\t"),
        (1..=names.len()).map(|i| format!("X{i}\tY{i}\tZ{i}")).collect::<Vec<_>>().join("\t"),
        n = names.len()
    );
    for k in 0..10 {
        trc.push_str(&format!("{}\t{:.3}", k + 1, k as f64 / 100.0));
        for n in names {
            let p = data.marker_world[model.marker_index(n).unwrap()] * 1000.0;
            trc.push_str(&format!("\t{:.2}\t{:.2}\t{:.2}", p.x, p.y, p.z));
        }
        trc.push('\n');
    }
    let path = dir.join("lower.trc");
    std::fs::write(&path, trc).unwrap();
    let out = run(&[
        "track",
        "--model",
        "builtin",
        "--markers",
        path.to_str().unwrap(),
        "--out",
        dir.join("lower").to_str().unwrap(),
    ]);
    assert!(
        out.contains("Plug-in Gait lower body (--model builtin:pig-lower) (detected: 17 of its 17"),
        "{out}"
    );
    assert!(
        out.contains("not observed, estimated from the prior only): lumbar neck shoulder_l"),
        "{out}"
    );
}

/// RMS (deg) of each of `columns` of `ours` against `theirs` over the rows whose times match
/// (within a quarter of a 60 Hz frame), and the number of rows compared.
fn mot_rms(
    ours: &lgekf_io::JointAngleTable,
    theirs: &lgekf_io::JointAngleTable,
    columns: &[&str],
) -> (Vec<f64>, usize) {
    let mut sums = vec![0.0; columns.len()];
    let mut n = 0;
    for (r, t) in ours.time.iter().enumerate() {
        let Some(s) = theirs.time.iter().position(|x| (x - t).abs() < 0.004) else {
            continue;
        };
        n += 1;
        for (c, name) in columns.iter().enumerate() {
            let a = ours.row(r).unwrap()[ours.column_index(name).expect(name)];
            let b = theirs.row(s).unwrap()[theirs.column_index(name).expect(name)];
            sums[c] += (a - b) * (a - b);
        }
    }
    (
        sums.iter().map(|s| (s / n.max(1) as f64).sqrt()).collect(),
        n,
    )
}

/// Issue 19: the *generic* OpenSim model calibrated from the static trial plus the motion trial
/// (`lgekf calibrate --model generic.osim --markers static.trc --motion trial.trc`), then the
/// motion trial tracked with the calibrated URDF + layout (defaults): the URDF carries the coupled
/// knee translations and the OpenSim coordinates, so `track` writes `coordinates.mot`. Returns
/// (mean residual mm, RMS in degrees of each [`FLEXION`] coordinate against OpenSim's IK over the
/// overlap); empty without the data.
fn generic_osim_calibrated_and_tracked(
    name: &str,
    dir: &str,
    generic: &str,
    marker_set: Option<&str>,
    stat: &str,
    trial: &str,
    ik: &str,
) -> (f64, Vec<f64>) {
    let d = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../../shared/data")
        .join(dir);
    if !d.exists() {
        assert!(
            std::env::var("CI").is_err(),
            "{} is missing and CI is set",
            d.display()
        );
        println!("skipped: {} is missing", d.display());
        return (0.0, Vec::new());
    }
    let model = d.join(generic);
    let set = marker_set.map(|s| d.join(s));
    let motion = d.join(trial);
    let mut cal_args = vec!["--model", model.to_str().unwrap()];
    if let Some(s) = &set {
        cal_args.extend(["--layout", s.to_str().unwrap()]);
    }
    cal_args.extend(["--motion", motion.to_str().unwrap()]);
    let (report, tracked) =
        calibrate_then_track(name, &cal_args, &d.join(stat), &d.join(trial), &[]);
    println!("{report}\n{tracked}");
    assert!(
        report.contains("hip centres from the pelvis markers"),
        "eq. K2 did not apply:\n{report}"
    );
    let residual = number_after(&tracked, "seen samples): mean");
    let out = scratch_dir(name).join("track");
    let ours = lgekf_io::read_mot(out.join("coordinates.mot")).expect("track wrote a .mot");
    let theirs = lgekf_io::read_mot(d.join(ik)).unwrap();
    let (rms, rows) = mot_rms(&ours, &theirs, &FLEXION);
    println!(
        "{name}: calibrated generic model, mean residual {residual:.1} mm; flexion RMS vs OpenSim IK over {rows} rows (deg): {}",
        FLEXION
            .iter()
            .zip(&rms)
            .map(|(c, r)| format!("{c} {r:.2}"))
            .collect::<Vec<_>>()
            .join(", ")
    );
    assert!(rows > 50, "only {rows} rows overlap");
    (residual, rms)
}

/// The flexion coordinates compared with OpenSim's IK.
const FLEXION: [&str; 6] = [
    "hip_flexion_r",
    "hip_flexion_l",
    "knee_angle_r",
    "knee_angle_l",
    "ankle_angle_r",
    "ankle_angle_l",
];

#[test]
fn generic_gait2392_calibrated_from_static_and_walk_tracks_like_opensim_ik() {
    let (residual, rms) = generic_osim_calibrated_and_tracked(
        "gait2392",
        "opensim_gait2392_walk",
        "gait2392_thelen2003muscle.osim",
        Some("gait2392_Scale_MarkerSet.xml"),
        "subject01_static.trc",
        "subject01_walk1.trc",
        "subject01_walk1_ik.mot",
    );
    if rms.is_empty() {
        return;
    }
    // Measured: 8.4 mm; hip 2.4/2.3°, knee 4.3/4.5°, ankle 1.5/2.3° (r/l), with eq. K1 holding
    // only the turns the bone lines leave free (before: knees 6.5/5.2°, the shank frame turned
    // with its cluster markers).
    assert!(residual <= 12.0, "mean residual {residual} mm");
    for (c, r) in FLEXION.iter().zip(&rms) {
        assert!(*r <= 5.0, "{c}: {r:.2}° RMS vs OpenSim IK");
    }
}

#[test]
fn generic_hamner_calibrated_from_static_and_run_tracks_like_opensim_ik() {
    let (residual, rms) = generic_osim_calibrated_and_tracked(
        "hamner",
        "opensim_hamner_run",
        "FullBodyModel_Hamner2010_v2_0.osim",
        None,
        "subject02_static.trc",
        "subject02_running.trc",
        "subject02_running_ik.mot",
    );
    if rms.is_empty() {
        return;
    }
    // Measured: 7.2 mm; hip 4.0/4.6°, knee 2.4/2.3°, ankle 3.2/4.4° (r/l) (before eq. K1's
    // projection: the right ankle 6.9°, the foot frame turned with the shank's cluster).
    assert!(residual <= 12.0, "mean residual {residual} mm");
    for (c, r) in FLEXION.iter().zip(&rms) {
        assert!(*r <= 5.0, "{c}: {r:.2}° RMS vs OpenSim IK");
    }
}

/// The Neura Vicon trial also holds Vicon's own Plug-in Gait angles (`LKneeAngles`, … stored as
/// points, degrees; the y component is flexion / dorsiflexion). Calibrated and tracked from the
/// nine joint centres alone, lgekf's sagittal angles (`joint_angles_anatomical.csv`) against the
/// vendor's over the whole 25 s. Measured: right knee 1.1° RMS, right ankle 1.1° without its
/// constant offset (21.9°, the foot frames differ); the left leg turns half round about the thigh
/// at about 15 s (with joint centres only a thigh's twist is unobservable at a straight knee), and
/// hips and pelvis differ by 46–47° (docs/calibration.md). Asserted: the right leg.
#[test]
fn neura_vicon_sagittal_angles_against_plug_in_gait() {
    let (c3d, _) = calibrate_then_track_neura("neura_vendor");
    let csv = std::fs::read_to_string(
        scratch_dir("neura_vendor").join("track/joint_angles_anatomical.csv"),
    )
    .unwrap();
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let rows: Vec<Vec<f64>> = lines
        .map(|l| {
            l.split(',')
                .map(|v| v.parse().unwrap_or(f64::NAN))
                .collect()
        })
        .collect();
    let vicon = lgekf_io::read_c3d(&c3d).unwrap();
    // (RMS, RMS about the mean difference) of ours against the vendor's y component.
    let compare = |ours: &str, theirs: &str| {
        let c = header.iter().position(|h| *h == ours).unwrap();
        let v = vicon.label_index(theirs).unwrap();
        let (mut d, mut d2, mut n) = (0.0, 0.0, 0usize);
        for r in &rows {
            let k = ((r[0] - vicon.time(0)) * vicon.rate).round();
            if k < 0.0 || k as usize >= vicon.frames {
                continue;
            }
            // The reader scales points from mm to m; the angle "points" are degrees.
            let Some(p) = vicon.point(k as usize, v) else {
                continue;
            };
            let e = r[c] - p[1] * 1000.0;
            if e.is_finite() {
                d += e;
                d2 += e * e;
                n += 1;
            }
        }
        let (mean, ms) = (d / n as f64, d2 / n as f64);
        let (rms, dynamic) = (ms.sqrt(), (ms - mean * mean).max(0.0).sqrt());
        println!(
            "{ours} vs {theirs}.y over {n} frames: RMS {rms:.1}°, offset {mean:.1}°, RMS about \
             it {dynamic:.1}°"
        );
        (rms, dynamic)
    };
    for (ours, theirs) in [
        ("pelvis_tilt_anterior_deg", "PelvisAngles"),
        ("hip_l_flexion_deg", "LHipAngles"),
        ("hip_r_flexion_deg", "RHipAngles"),
        ("knee_l_flexion_deg", "LKneeAngles"),
        ("ankle_l_dorsiflexion_deg", "LAnkleAngles"),
    ] {
        compare(ours, theirs);
    }
    let (knee, _) = compare("knee_r_flexion_deg", "RKneeAngles");
    let (_, ankle) = compare("ankle_r_dorsiflexion_deg", "RAnkleAngles");
    assert!(knee <= 3.0, "right knee {knee}° RMS of Plug-in Gait");
    assert!(ankle <= 3.0, "right ankle {ankle}° RMS about its offset");
}
