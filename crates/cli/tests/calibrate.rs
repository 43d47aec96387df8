//! `lgekf calibrate` + `lgekf track` on the real CMU C3D trials (issue 19): the subject
//! calibrated from the trial itself, then tracked at 40 Hz (the paper's Table II rate) with the
//! defaults; the mean marker residual must fall from the template's ~30 mm to ≤ 15 mm (the
//! paper's 14.74 mm) and to ≤ 10 mm on 01_01.
//!
//! CMU data: data obtained from mocap.cs.cmu.edu, created with funding from NSF EIA-0196217.

use std::path::{Path, PathBuf};
use std::process::Command;

const BIN: &str = env!("CARGO_BIN_EXE_lgekf");

fn scratch(name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("cal_{name}"));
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

fn calibrated_residual(trial: &str) -> (f64, f64, f64) {
    let c3d = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join(format!("../../../shared/data/cmu_c3d/{trial}.c3d"));
    assert!(c3d.exists(), "{} is missing", c3d.display());
    let c3d = c3d.to_str().unwrap();
    let dir = scratch(trial);
    let cal = dir.join("cal");
    let report = run(&[
        "calibrate",
        "--model",
        "builtin",
        "--markers",
        c3d,
        "--out",
        cal.to_str().unwrap(),
    ]);
    let before = number_after(&report, "mean marker residual:");
    let urdf = cal.join("model.urdf");
    let layout = cal.join("layout.json");
    let tracked = run(&[
        "track",
        "--model",
        urdf.to_str().unwrap(),
        "--layout",
        layout.to_str().unwrap(),
        "--markers",
        c3d,
        "--rate",
        "40",
        "--out",
        dir.join("track").to_str().unwrap(),
    ]);
    let template = run(&[
        "track",
        "--model",
        "builtin",
        "--markers",
        c3d,
        "--rate",
        "40",
        "--out",
        dir.join("template").to_str().unwrap(),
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
