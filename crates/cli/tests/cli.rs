//! The `lgekf` binary end to end: `demo`, `observability`, `track` on real recordings (CMU C3D
//! 85_02 and 01_01 on the built-in model, the OpenSim/Hamner running TRC on the built-in skeleton
//! with the OpenSim marker set) and on a synthetic TRC + IMU CSV, and `convert` (built-in,
//! bioMod, ASF) checked by reloading. Each run asserts exit 0, the files written and the
//! printed summary, and prints the summary lines it checked.
//!
//! CMU data: data obtained from mocap.cs.cmu.edu, created with funding from NSF EIA-0196217.

#[path = "../../../tests/common/mod.rs"]
mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

use lgekf_core::kinematics::{forward_kinematics, marker_positions, Data};
use lgekf_core::lie::{Element, Vec3, SE3, SO3};
use lgekf_core::model::{builtin, Model, SensorLayout, UrdfOptions};
use lgekf_io::csv::ImuCsv;
use lgekf_io::{write_trc, MarkerTrajectory};

const BIN: &str = env!("CARGO_BIN_EXE_lgekf");

/// A fresh empty directory under the target directory.
fn scratch(name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("cli_{name}"));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Runs the binary; returns stdout, asserting exit 0.
fn run_ok(args: &[&str]) -> String {
    let out = Command::new(BIN).args(args).output().expect("run lgekf");
    let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(
        out.status.success(),
        "lgekf {args:?} failed ({:?})\nstdout:\n{stdout}\nstderr:\n{stderr}",
        out.status
    );
    stdout
}

/// Runs the binary; returns stderr, asserting exit 1 without a panic.
fn run_err(args: &[&str]) -> String {
    let out = Command::new(BIN).args(args).output().expect("run lgekf");
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert_eq!(out.status.code(), Some(1), "{args:?}: {stderr}");
    assert!(!stderr.contains("panicked"), "{args:?}: {stderr}");
    stderr
}

/// The number after `key` on the line holding `line_key` (e.g. `mean 19.0`).
fn number_after(text: &str, line_key: &str, key: &str) -> f64 {
    let line = text
        .lines()
        .find(|l| l.contains(line_key))
        .unwrap_or_else(|| panic!("no line with {line_key:?} in\n{text}"));
    let rest = &line[line
        .find(key)
        .unwrap_or_else(|| panic!("no {key:?} in {line}"))
        + key.len()..];
    rest.trim_start()
        .split(|c: char| !(c.is_ascii_digit() || c == '.' || c == '-'))
        .next()
        .and_then(|s| s.parse().ok())
        .unwrap_or_else(|| panic!("no number after {key:?} in {line}"))
}

fn csv_shape(path: &Path) -> (usize, Vec<usize>) {
    let text = std::fs::read_to_string(path).unwrap();
    let widths: Vec<usize> = text.lines().map(|l| l.split(',').count()).collect();
    (widths.len(), widths)
}

/// Checks the files of a `track` run: every CSV has one header + `frames` rows of constant
/// width, the BVH declares `frames` frames, the plot exists. Returns the frames tracked.
fn check_track_outputs(dir: &Path, stdout: &str, markers: usize) -> usize {
    let frames = number_after(stdout, "frames:", "frames:") as usize;
    for (name, width) in [
        ("joint_angles.csv", 1 + 6 + 18 + 8),
        ("joint_rotations.csv", 1 + 4 * 15),
        ("marker_residuals.csv", 1 + 3 * markers + 5),
    ] {
        let (rows, widths) = csv_shape(&dir.join(name));
        assert_eq!(rows, frames + 1, "{name}");
        assert!(widths.iter().all(|&w| w == width), "{name}: width {width}");
    }
    let bvh = lgekf_io::bvh::read_bvh(dir.join("motion.bvh")).unwrap();
    assert_eq!(bvh.frames, frames);
    assert_eq!(bvh.joints.len(), 15);
    for f in ["residuals.svg", "summary.txt"] {
        let len = std::fs::metadata(dir.join(f)).unwrap().len();
        assert!(len > 100, "{f}");
    }
    frames
}

fn print_summary(what: &str, stdout: &str) {
    println!("{what}:");
    for l in stdout.lines().filter(|l| {
        l.starts_with("frames:")
            || l.starts_with("occlusions:")
            || l.starts_with("rejected")
            || l.starts_with("marker residual")
            || l.starts_with("filter:")
            || l.starts_with("up axis")
            || l.starts_with("labels")
    }) {
        println!("  {l}");
    }
}

/// Runs `lgekf track --model MODEL --markers FILE --out <scratch NAME> EXTRA…`; returns the
/// output directory and stdout.
fn track(name: &str, model: &str, markers: &str, extra: &[&str]) -> (PathBuf, String) {
    let dir = scratch(name);
    let mut args = vec!["track", "--model", model, "--markers", markers, "--out"];
    let out_dir = dir.to_string_lossy().into_owned();
    args.push(&out_dir);
    args.extend_from_slice(extra);
    let out = run_ok(&args);
    (dir, out)
}

#[test]
fn demo_prints_the_table_and_writes_the_plot() {
    let dir = scratch("demo");
    let out = run_ok(&["demo", "--duration", "2.5", "--out", dir.to_str().unwrap()]);
    print!("{out}");
    for key in [
        "LG-EKF max",
        "Euler max in lock",
        "shoulder_l",
        "pelvis",
        "marker MAE (mm)",
        "µs per frame",
        "lower frame rates",
    ] {
        assert!(out.contains(key), "{key}");
    }
    // LG-EKF tracks the 2.5 s (shoulders through the lock) at 120 Hz to well under 0.1.
    let lie_max = number_after(&out, "shoulder_l", "shoulder_l");
    assert!(lie_max < 0.1, "{lie_max}");
    let mae = number_after(&out, "marker MAE (mm)", "marker MAE (mm)");
    assert!(mae < 2.0, "{mae}");
    for f in ["demo_error.svg", "demo_lgekf.bvh", "demo_euler_ekf.bvh"] {
        assert!(dir.join(f).exists(), "{f}");
    }
    let svg = std::fs::read_to_string(dir.join("demo_error.svg")).unwrap();
    assert!(svg.starts_with("<svg") && svg.contains("LG-EKF"));
    let bvh = lgekf_io::bvh::read_bvh(dir.join("demo_lgekf.bvh")).unwrap();
    assert_eq!(bvh.frames, 301);
}

#[test]
fn a_closed_pipe_ends_the_command_quietly() {
    use std::io::{BufRead, BufReader};
    use std::process::{Command, Stdio};
    // `lgekf demo | head -1`: the reader goes away after one line.
    let mut child = Command::new(BIN)
        .args([
            "demo",
            "--duration",
            "0.5",
            "--out",
            scratch("pipe").to_str().unwrap(),
        ])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut first = String::new();
    BufReader::new(child.stdout.take().unwrap())
        .read_line(&mut first)
        .unwrap();
    assert!(first.starts_with("lgekf demo"), "{first}");
    let out = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        out.status.success(),
        "status {:?}, stderr {stderr}",
        out.status
    );
    assert!(!stderr.contains("panicked"), "{stderr}");
}

#[test]
fn bad_arguments_fail_cleanly() {
    for args in [
        vec!["demo", "--duration=-1"],
        vec!["observability", "--model", "nosuch.xyz"],
        vec!["observability", "--model", "builtin:nosuch"],
        vec![
            "track",
            "--model",
            "builtin",
            "--markers",
            "/nonexistent/file.c3d",
        ],
        vec!["track", "--model", "builtin", "--markers", "notes.txt"],
        vec!["convert", "--model", "/nonexistent.urdf"],
    ] {
        let out = Command::new(BIN).args(&args).output().unwrap();
        assert_eq!(out.status.code(), Some(1), "{args:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.starts_with("lgekf: "), "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{args:?}: {err}");
    }
}

#[test]
fn observability_of_the_builtin_sets() {
    let out = run_ok(&["observability", "--model", "builtin"]);
    print!("{out}");
    assert!(out.contains("zero pose: rank 32/32 (full)"));
    assert!(out.contains("100 random poses (rotations up to 90°): 100 full rank"));
    assert!(!out.contains("on the axis"));
    let out = run_ok(&[
        "observability",
        "--model",
        "builtin:opensim",
        "--random",
        "20",
    ]);
    print!("{out}");
    assert!(out.contains("zero pose: rank 30/32"));
    assert!(out.contains("unobservable joints: wrist_l, wrist_r"));
    assert!(out.contains("links without markers: hand_l, hand_r"));
}

/// A layout with the built-in IMUs and only the markers named in `keep`, written to `dir`.
fn imu_layout(dir: &Path, keep: &[&str]) -> PathBuf {
    let mut layout = builtin::cmu_layout();
    layout.markers.retain(|m| keep.contains(&m.name.as_str()));
    let path = dir.join(format!("imus_{}.json", keep.len()));
    std::fs::write(&path, layout.to_json_string()).unwrap();
    path
}

#[test]
fn observability_with_imus_names_the_heading() {
    let dir = scratch("observability_imus");
    let only = imu_layout(&dir, &[]);
    let out = run_ok(&[
        "observability",
        "--model",
        "builtin",
        "--layout",
        only.to_str().unwrap(),
        "--random",
        "3",
    ]);
    print!("{out}");
    assert!(!out.contains("no markers"), "{out}");
    assert!(out.contains("zero pose at rest: rank 20/32"), "{out}");
    assert!(out.contains("cannot see: whole-body heading"), "{out}");
    assert!(
        out.contains("lumbar twist (rotation about the vertical)"),
        "{out}"
    );
    assert!(
        out.contains(
            "cannot see whole-body heading (rotation about the vertical) at 3 of 3 states"
        ),
        "{out}"
    );
    let pelvis = imu_layout(&dir, &["LFWT", "RFWT", "LBWT", "RBWT"]);
    let out = run_ok(&[
        "observability",
        "--model",
        "builtin",
        "--layout",
        pelvis.to_str().unwrap(),
        "--random",
        "3",
    ]);
    print!("{out}");
    assert!(
        out.contains("4 markers alone, positions (eq. 24):"),
        "{out}"
    );
    assert!(!out.contains("whole-body"), "{out}");
    assert!(
        out.contains(
            "3 random moving states (rates within ±1, accelerations within ±2): lowest rank 32/32"
        ),
        "{out}"
    );
}

#[test]
fn track_cmu_85_02_flips() {
    let Some(_) = common::shared_or_skip("data/cmu_c3d") else {
        return;
    };
    let c3d = common::data_path("cmu_c3d/85_02.c3d");
    let (dir, out) = track("track_85_02", "builtin", &c3d, &[]);
    print_summary("85_02 (flips), built-in template", &out);
    assert!(out.contains("labels: 41 of the model's 41 markers found in the file"));
    assert!(out.contains("up axis: +z"));
    assert_eq!(check_track_outputs(&dir, &out, 41), 810);
    assert!(out.contains("occlusions: 0 of 33210"));
    let mean = number_after(&out, "marker residual", "mean");
    let median = number_after(&out, "marker residual", "median");
    let p95 = number_after(&out, "marker residual", "95th percentile");
    // A template skeleton on a real subject: centimetres, not millimetres (see the README).
    assert!(
        mean < 50.0 && median < 40.0 && p95 < 150.0,
        "{mean} {median} {p95}"
    );
}

#[test]
fn track_cmu_01_01_with_occlusions() {
    let Some(_) = common::shared_or_skip("data/cmu_c3d") else {
        return;
    };
    let c3d = common::data_path("cmu_c3d/01_01.c3d");
    let (dir, out) = track("track_01_01", "builtin", &c3d, &[]);
    print_summary("01_01 (jumps, 2.4 % occluded), built-in template", &out);
    assert!(out.contains("file labels the model does not have (ignored): RBAC-1"));
    assert_eq!(check_track_outputs(&dir, &out, 41), 2751);
    // 2.4 % of the file's samples are occluded, nearly all of them in the duplicate RBAC-1 track;
    // the 41 markers themselves have a few gaps.
    let occluded = number_after(&out, "occlusions:", "occlusions:");
    assert!(occluded > 0.0, "{occluded}");
    // The residual CSV flags those samples as occluded (1) with no residual.
    let text = std::fs::read_to_string(dir.join("marker_residuals.csv")).unwrap();
    let header: Vec<&str> = text.lines().next().unwrap().split(',').collect();
    let occ_col = header.iter().position(|c| *c == "occluded").unwrap();
    let total: f64 = text
        .lines()
        .skip(1)
        .map(|l| l.split(',').nth(occ_col).unwrap().parse::<f64>().unwrap())
        .sum();
    assert_eq!(total, occluded);
    let mean = number_after(&out, "marker residual", "mean");
    let p95 = number_after(&out, "marker residual", "95th percentile");
    assert!(mean < 45.0 && p95 < 120.0, "{mean} {p95}");
}

#[test]
fn track_opensim_running_trc() {
    let Some(_) = common::shared_or_skip("data/opensim_hamner_run") else {
        return;
    };
    let trc = common::data_path("opensim_hamner_run/subject02_running.trc");
    let (dir, out) = track("track_hamner", "builtin:opensim", &trc, &[]);
    print_summary(
        "Hamner subject02 running (TRC, y up), built-in skeleton + OpenSim set",
        &out,
    );
    assert!(out.contains("labels: 41 of the model's 41 markers found in the file"));
    assert!(out.contains("up axis: +y (detected"));
    assert!(
        out.contains("600 samples at exactly (0, 0, 0) taken as occluded"),
        "L.Bicep"
    );
    assert_eq!(check_track_outputs(&dir, &out, 41), 600);
    let mean = number_after(&out, "marker residual", "mean");
    let p95 = number_after(&out, "marker residual", "95th percentile");
    assert!(mean < 30.0 && p95 < 60.0, "{mean} {p95}");
}

#[test]
fn track_with_the_euler_ekf_ukf_and_resampling() {
    let Some(_) = common::shared_or_skip("data/cmu_c3d") else {
        return;
    };
    let c3d = common::data_path("cmu_c3d/85_02.c3d");
    let (dir, out) = track(
        "track_euler",
        "builtin",
        &c3d,
        &["--filter", "euler", "--rate", "60"],
    );
    print_summary("85_02 at 60 Hz, Euler EKF", &out);
    assert!(out.contains("resampled 120 Hz → 60 Hz: 405 frames"));
    assert_eq!(check_track_outputs(&dir, &out, 41), 405);
    let extra = ["--filter", "ukf", "--max-frames", "60"];
    let (dir, out) = track("track_ukf", "builtin", &c3d, &extra);
    assert!(out.contains("UKF on the Euler form"));
    assert_eq!(check_track_outputs(&dir, &out, 41), 60);
}

/// Standing still on the built-in model: markers (TRC, z up, mm) and IMUs at rest.
fn synthetic_static_inputs(dir: &Path) -> (PathBuf, PathBuf) {
    let m = builtin::full_body();
    let mut q = m.zero_configuration();
    q[0] = Element::SE3(SE3::new(
        SO3::from_axis_angle(&Vec3::z(), 0.4),
        Vec3::new(0.3, -0.2, 1.0),
    ));
    let knee = m.joint_index("knee_l").unwrap();
    q[knee] = Element::exp(lgekf_core::lie::FactorKind::SO2, &[0.3]);
    let mut data = Data::new(&m);
    forward_kinematics(&m, &mut data, &q);
    marker_positions(&m, &mut data);
    let frame: Vec<f64> = data
        .marker_world
        .iter()
        .flat_map(|p| [p.x, p.y, p.z])
        .collect();
    let frames = 120;
    let traj = MarkerTrajectory::new(
        m.markers.iter().map(|x| x.name.clone()).collect(),
        60.0,
        frames,
        frame.repeat(frames),
    )
    .unwrap();
    let trc = dir.join("static.trc");
    write_trc(&traj, &trc).unwrap();
    // At rest: gyro 0, accelerometer = −gravity in the sensor frame (+9.81 along world up).
    let mut gyro = Vec::new();
    let mut acc = Vec::new();
    for imu in &m.imus {
        let r = data.world_R_link[imu.link] * imu.link_T_sensor.rotation();
        let f = r.transpose() * Vec3::new(0.0, 0.0, 9.81);
        gyro.extend([0.0; 3]);
        acc.extend([f.x, f.y, f.z]);
    }
    let path = dir.join("imu.csv");
    let mut w = ImuCsv::new(std::fs::File::create(&path).unwrap(), &m).unwrap();
    for k in 0..2 * frames {
        w.write_frame(k as f64 / 120.0, &gyro, &acc).unwrap();
    }
    w.finish().unwrap();
    (trc, path)
}

#[test]
fn track_with_imu_samples() {
    let inputs = scratch("track_imu_inputs");
    let (trc, imu) = synthetic_static_inputs(&inputs);
    let extra = ["--imu", imu.to_str().unwrap(), "--marker-std-mm", "2"];
    let (dir, out) = track("track_imu", "builtin", trc.to_str().unwrap(), &extra);
    print_summary("synthetic static pose, markers + IMUs", &out);
    assert!(out.contains("240 samples for 15 of the model's 15 IMUs"));
    // The recording stands still throughout: the biases start from all of it.
    assert!(
        out.contains("gyro bias: initialised from the still period t = 0.00–1.99 s"),
        "{out}"
    );
    assert_eq!(check_track_outputs(&dir, &out, 41), 120);
    // The template is the truth here: the residuals vanish.
    let mean = number_after(&out, "marker residual", "mean");
    assert!(mean < 1.0, "{mean}");
}

#[test]
fn track_warns_when_markers_and_imus_cannot_see_a_direction() {
    let inputs = scratch("track_imu_pelvis_inputs");
    let (trc, imu) = synthetic_static_inputs(&inputs);
    // All 41 markers and the 15 IMUs see everything: no warning.
    let extra = ["--imu", imu.to_str().unwrap(), "--max-frames", "5"];
    let (_, out) = track("track_imu_all", "builtin", trc.to_str().unwrap(), &extra);
    assert!(!out.contains("cannot see"), "{out}");
    // The pelvis markers only: at rest, the IMUs cannot see the twists about the vertical.
    let pelvis = lgekf_io::read_trc(&trc)
        .unwrap()
        .select(&["LFWT", "RFWT", "LBWT", "RBWT"]);
    let trc4 = inputs.join("pelvis.trc");
    write_trc(&pelvis, &trc4).unwrap();
    let (_, out) = track(
        "track_imu_pelvis",
        "builtin",
        trc4.to_str().unwrap(),
        &extra,
    );
    assert!(
        out.contains("warning: at rest these sensors cannot see (rank 26/32"),
        "{out}"
    );
    assert!(
        out.contains("lumbar twist (rotation about the vertical)"),
        "{out}"
    );
    assert!(!out.contains("whole-body"), "{out}");
}

/// Marker world positions of `m` at its zero configuration with the base moved and one joint per
/// kind turned, so that frames and origins all matter.
fn markers_at_test_pose(m: &Model) -> Vec<f64> {
    let mut rng = common::rng(5);
    use rand::Rng;
    let q: Vec<Element> = m
        .joints
        .iter()
        .map(|j| match j.kind.factor() {
            Some(k) => {
                let tau: Vec<f64> = (0..k.dim()).map(|_| rng.gen_range(-0.8..0.8)).collect();
                Element::exp(k, &tau)
            }
            None => Element::R(0.0),
        })
        .collect();
    common::markers_at(m, &q)
}

#[test]
fn convert_round_trips() {
    // Built-in → URDF + layout; the library reads it back to the same model.
    let dir = scratch("convert");
    let out = run_ok(&[
        "convert",
        "--model",
        "builtin",
        "--out",
        dir.to_str().unwrap(),
    ]);
    print!("{out}");
    assert!(out.contains("check: markers and IMUs of the reloaded files match the source"));
    let urdf = dir.join("lgekf_fullbody.urdf");
    let layout = dir.join("lgekf_fullbody_layout.json");
    let back = Model::from_urdf_file(&urdf, &UrdfOptions::default())
        .unwrap()
        .with_layout(&SensorLayout::from_json_file(&layout).unwrap())
        .unwrap();
    let src = builtin::full_body();
    assert_eq!(back.dof, src.dof);
    assert_eq!(
        back.lie_joint_names, src.lie_joint_names,
        "spherical joints fuse back under their names"
    );
    let (a, b) = (markers_at_test_pose(&src), markers_at_test_pose(&back));
    let worst = a
        .iter()
        .zip(&b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max);
    assert!(worst < 1e-12, "{worst}");
    // The converted files are a model the other commands take.
    let out = run_ok(&[
        "observability",
        "--model",
        urdf.to_str().unwrap(),
        "--layout",
        layout.to_str().unwrap(),
        "--random",
        "5",
    ]);
    assert!(out.contains("zero pose: rank 32/32 (full)"), "{out}");

    // bioMod and ASF (with the CMU markers placed), each checked by the command itself.
    let biomod = common::shared_or_skip("peers/biorbd/models")
        .map(|d| d.join("pyomecaman_withIMUs.bioMod").display().to_string());
    let asf = common::shared_or_skip("data/cmu_asf_amc")
        .map(|_| common::data_path("cmu_asf_amc/taiyoshoe_motioncapturepy/02.asf"));
    for (what, path) in [("bioMod", biomod), ("ASF", asf)] {
        let Some(path) = path else { continue };
        let d = scratch(&format!("convert_{what}"));
        let out = run_ok(&["convert", "--model", &path, "--out", d.to_str().unwrap()]);
        println!(
            "{what}: {}",
            out.lines()
                .filter(|l| l.starts_with("check") || l.starts_with("model"))
                .collect::<Vec<_>>()
                .join("\n  ")
        );
        assert!(
            out.contains("check: markers and IMUs of the reloaded files match the source"),
            "{out}"
        );
    }
}

/// Cells of a Markdown table row `| a | b |` or of a printed row (columns 2+ spaces apart).
fn row_cells(line: &str) -> Vec<String> {
    let line = line.trim();
    if let Some(inner) = line.strip_prefix('|') {
        inner
            .trim_end_matches('|')
            .split('|')
            .map(|c| c.trim().to_string())
            .collect()
    } else {
        line.split("  ")
            .map(str::trim)
            .filter(|c| !c.is_empty())
            .map(str::to_string)
            .collect()
    }
}

/// Two cells agree: equal text, or numbers equal to 1.5 units of the last printed digit (so a
/// last-digit rounding difference between machines passes, a changed result does not).
fn cells_agree(a: &str, b: &str) -> bool {
    if a == b {
        return true;
    }
    let num = |s: &str| {
        s.split_whitespace()
            .next()
            .and_then(|x| x.parse::<f64>().ok())
    };
    let (Some(x), Some(y)) = (num(a), num(b)) else {
        return false;
    };
    let decimals = a
        .split_whitespace()
        .next()
        .and_then(|t| t.split('.').nth(1))
        .map_or(0, str::len);
    let tail = |s: &str| s.split_whitespace().skip(1).collect::<Vec<_>>().join(" ");
    tail(a) == tail(b) && (x - y).abs() <= 1.5 * 10f64.powi(-(decimals as i32))
}

/// The demo tables quoted in docs/cli.md are this build's: `lgekf demo` with its defaults is rerun
/// and every row of its D_F table and of its frame-rate table must appear in the docs with the
/// same numbers (issue 21: the docs' numbers dated from the demo's first commit).
#[test]
fn docs_demo_tables_match_a_fresh_run() {
    let dir = scratch("demo_docs");
    let out = run_ok(&["demo", "--out", dir.to_str().unwrap()]);
    // The lower-rate plot is a different run, never a copy of the main one.
    let main_svg = std::fs::read(dir.join("demo_error.svg")).unwrap();
    let mut low = 0;
    for e in std::fs::read_dir(&dir).unwrap() {
        let p = e.unwrap().path();
        let name = p.file_name().unwrap().to_string_lossy().into_owned();
        if name.starts_with("demo_error_") && name.ends_with("hz.svg") {
            assert_ne!(
                std::fs::read(&p).unwrap(),
                main_svg,
                "{name} is a copy of demo_error.svg"
            );
            assert_ne!(
                name, "demo_error_120hz.svg",
                "the capture rate has no extra plot"
            );
            low += 1;
        }
    }
    assert_eq!(
        low, 1,
        "one lower-rate plot (the Euler EKF is lost at 20 Hz)"
    );
    let docs = std::fs::read_to_string(common::workspace_root().join("docs/cli.md")).unwrap();
    let section = &docs[docs
        .find("The demo, as printed by")
        .expect("demo section in docs/cli.md")..];
    let section = &section[..section.find("**Real markers").unwrap_or(section.len())];
    let doc_rows: Vec<Vec<String>> = section
        .lines()
        .filter(|l| l.starts_with('|') && !l.starts_with("|---"))
        .map(row_cells)
        .collect();
    let lines: Vec<&str> = out.lines().collect();
    let mut checked = 0;
    for header in ["joint ", "rate (Hz)"] {
        let start = lines
            .iter()
            .position(|l| l.starts_with(header))
            .unwrap_or_else(|| panic!("no {header:?} table in\n{out}"));
        for line in lines[start + 2..]
            .iter()
            .take_while(|l| !l.trim().is_empty() && !l.starts_with("tracks at"))
        {
            let fresh = row_cells(line);
            let doc = doc_rows
                .iter()
                .find(|r| r.first() == fresh.first())
                .unwrap_or_else(|| panic!("docs/cli.md has no demo row {:?}", fresh[0]));
            // A lost filter's error is chaotic (debug and release builds differ by mm): in a row
            // that says "(lost)", the lost filter's MAE only has to be lost in both (≥ 5 mm).
            let lost = fresh.last().is_some_and(|c| c.contains("(lost)"));
            let agree = |(c, (a, b)): (usize, (&String, &String))| {
                if lost && c == 3 {
                    let mm = |s: &str| s.parse::<f64>().unwrap_or(f64::NAN);
                    mm(a) >= 5.0 && mm(b) >= 5.0
                } else {
                    cells_agree(a, b)
                }
            };
            assert!(
                doc.len() == fresh.len() && doc.iter().zip(&fresh).enumerate().all(agree),
                "docs/cli.md demo row differs from a fresh run:\n docs:  {doc:?}\n fresh: {fresh:?}\n(paste the new demo tables into docs/cli.md)"
            );
            checked += 1;
        }
    }
    println!("{checked} demo rows of docs/cli.md match a fresh run");
    assert_eq!(checked, 12, "7 joints + 5 rates");
}

/// `track --model subject.osim`: the OpenSim outputs (`coordinates.mot` in the model's
/// coordinates, model and gap-filled TRC with the fill flags) are written and read back, with the
/// gait2392 marker-set file as the layout.
#[test]
fn track_with_an_osim_model_writes_mot_and_trc() {
    let Some(dir) = common::shared_or_skip("data/opensim_gait2392_walk") else {
        return;
    };
    let out = scratch("osim");
    let (model, trc, set) = (
        dir.join("subject01_simbody.osim"),
        dir.join("subject01_walk1.trc"),
        dir.join("gait2392_Scale_MarkerSet.xml"),
    );
    let text = run_ok(&[
        "track",
        "--model",
        model.to_str().unwrap(),
        "--layout",
        set.to_str().unwrap(),
        "--markers",
        trc.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--max-frames",
        "40",
    ]);
    println!("{}", text.lines().next().unwrap_or(""));
    assert!(text.contains("coordinates.mot"));
    let mot = lgekf_io::read_mot(out.join("coordinates.mot")).unwrap();
    assert!(mot.in_degrees);
    assert_eq!(mot.rows(), 40);
    assert!(mot.column_index("knee_angle_r").is_some());
    assert!(mot.column_index("pelvis_ty").is_some());
    let filled = lgekf_io::read_trc(out.join("markers_filled.trc")).unwrap();
    let model_markers = lgekf_io::read_trc(out.join("markers_model.trc")).unwrap();
    assert_eq!(filled.labels, model_markers.labels);
    let flags = std::fs::read_to_string(out.join("markers_filled_flags.csv")).unwrap();
    assert!(flags.starts_with("frame,time,"));
    // The knee markers are in the marker set, not in the trial: filled from the model.
    let k = filled.label_index("R.Knee.Lat").unwrap();
    assert!(filled.is_visible(10, k));
}

/// `track --marker-weights`: an OpenSim IK setup (its `IKMarkerTask`s) and a `MARKER WEIGHT`
/// file are taken and reported; a malformed line and a negative weight are clear errors.
#[test]
fn track_takes_marker_weights_from_an_ik_setup_or_a_list() {
    let Some(dir) = common::shared_or_skip("data/opensim_gait2392_walk") else {
        return;
    };
    let out = scratch("weights");
    let (model, trc) = (
        dir.join("subject01_simbody.osim"),
        dir.join("subject01_walk1.trc"),
    );
    let list = out.join("weights.txt");
    let track = |weights: &std::path::Path| {
        vec![
            "track".to_string(),
            "--model".into(),
            model.to_str().unwrap().into(),
            "--markers".into(),
            trc.to_str().unwrap().into(),
            "--out".into(),
            out.to_str().unwrap().into(),
            "--max-frames".into(),
            "20".into(),
            "--marker-weights".into(),
            weights.to_str().unwrap().into(),
        ]
    };
    let setup = dir.join("subject01_Setup_IK.xml");
    let args = track(&setup);
    let text = run_ok(&args.iter().map(String::as_str).collect::<Vec<_>>());
    let line = text
        .lines()
        .find(|l| l.starts_with("marker weights:"))
        .expect("the weights are reported");
    println!("{line}");
    assert!(line.contains("markers listed"), "{line}");
    std::fs::write(
        &list,
        "# bony landmarks first\nR.ASIS 50\nL.ASIS, 50\nV.Sacral\t50\nSternum 0\nNoSuchMarker 3\n",
    )
    .unwrap();
    let args = track(&list);
    let text = run_ok(&args.iter().map(String::as_str).collect::<Vec<_>>());
    assert!(text.contains("ignored: Sternum"), "{text}");
    assert!(
        text.contains("not markers of the model: NoSuchMarker"),
        "{text}"
    );
    std::fs::write(&list, "R.ASIS fifty\n").unwrap();
    let args = track(&list);
    let err = run_err(&args.iter().map(String::as_str).collect::<Vec<_>>());
    assert!(
        err.contains("line 1") && err.contains("MARKER WEIGHT"),
        "{err}"
    );
    std::fs::write(&list, "R.ASIS -1\n").unwrap();
    let args = track(&list);
    let err = run_err(&args.iter().map(String::as_str).collect::<Vec<_>>());
    assert!(err.contains("weight >= 0"), "{err}");
}
