//! `lgekf inspect` on every shared C3D/TRC recording, and `lgekf track` as a batch over the CMU
//! C3D trials (one summary table, the same figures with 1 and 2 jobs, failed trials named in a
//! non-zero exit).
//!
//! CMU data: data obtained from mocap.cs.cmu.edu, created with funding from NSF EIA-0196217.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

const BIN: &str = env!("CARGO_BIN_EXE_lgekf");

fn data() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data")
}

fn scratch(name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("cli_{name}"));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn run(args: &[&str]) -> Output {
    Command::new(BIN).args(args).output().expect("run lgekf")
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

/// Every `.c3d` and `.trc` under `dir`, sorted.
fn recordings(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            out.extend(recordings(&p));
        } else if p
            .extension()
            .and_then(|e| e.to_str())
            .is_some_and(|e| e.eq_ignore_ascii_case("c3d") || e.eq_ignore_ascii_case("trc"))
        {
            out.push(p);
        }
    }
    out.sort();
    out
}

#[test]
fn inspect_every_shared_recording() {
    let files = recordings(&data());
    assert!(files.len() >= 35, "{} recordings", files.len());
    let args: Vec<String> = files.iter().map(|p| p.display().to_string()).collect();
    let mut json_args = vec!["inspect", "--json"];
    json_args.extend(args.iter().map(String::as_str));
    let out = run(&json_args);
    // The empty file cannot be read: exit 1, named on standard error, after all the others.
    assert!(!out.status.success());
    let err = text(&out.stderr);
    assert!(
        err.contains("1 of") && err.contains("Empty.c3d") && err.lines().count() == 1,
        "{err}"
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    let list = v.as_array().unwrap();
    assert_eq!(list.len(), files.len());
    for (f, o) in files.iter().zip(list) {
        let name = f.display().to_string();
        assert_eq!(o["file"], name.as_str());
        if name.ends_with("Empty.c3d") {
            assert!(o["error"].as_str().unwrap().contains("empty input"), "{o}");
            continue;
        }
        assert!(o.get("error").is_none(), "{name}: {o}");
        let (m, k) = (
            o["markers"].as_u64().unwrap(),
            o["frames"].as_u64().unwrap(),
        );
        assert!(m > 0 && k > 0, "{name}");
        assert!(o["rate_hz"].as_f64().unwrap() > 0.0, "{name}");
        assert_eq!(o["marker_occlusion"].as_array().unwrap().len() as u64, m);
        let grouped: usize = o["label_groups"]
            .as_array()
            .unwrap()
            .iter()
            .map(|g| g["labels"].as_array().unwrap().len())
            .sum();
        assert_eq!(grouped as u64, m, "{name}: every label in one group");
        if name.to_ascii_lowercase().ends_with(".c3d") {
            assert!(o["analog"]["channels"].is_array() && o["force_plates"].is_array());
            assert!(o["processor"].is_string() && o["warnings"].is_array());
        }
    }
    // What the figures say on known files.
    let find = |suffix: &str| {
        list.iter()
            .find(|o| o["file"].as_str().unwrap().ends_with(suffix))
            .unwrap()
    };
    let cmu = find("cmu_c3d/01_01.c3d");
    assert_eq!(cmu["preset"]["model"], "builtin:cmu");
    assert_eq!(cmu["preset"]["found"], 41);
    assert_eq!(
        (cmu["markers"].as_u64(), cmu["frames"].as_u64()),
        (Some(42), Some(2751))
    );
    let rbac1 = cmu["marker_occlusion"]
        .as_array()
        .unwrap()
        .iter()
        .find(|m| m["label"] == "RBAC-1")
        .unwrap();
    assert!(rbac1["occluded_fraction"].as_f64().unwrap() > 0.99);
    let running = find("subject02_running.trc");
    assert_eq!(running["preset"]["model"], "builtin:opensim");
    assert_eq!(running["units"], "mm");
    let eb = find("sample01/Eb015pi.c3d");
    assert_eq!(eb["analog"]["channels"].as_array().unwrap().len(), 16);
    assert_eq!(eb["force_plates"].as_array().unwrap().len(), 2);
    assert_eq!(
        eb["force_plates"][0]["channels"],
        serde_json::json!([1, 2, 3, 4, 5, 6])
    );
    let bts = find("sample28/dynamic.C3D");
    assert!(bts["warnings"]
        .as_array()
        .unwrap()
        .iter()
        .any(|w| w.as_str().unwrap().contains("POINT:LABELS repeats")));

    // Text form: a section per file.
    let mut text_args = vec!["inspect"];
    text_args.extend(args.iter().map(String::as_str));
    let out = run(&text_args);
    let s = text(&out.stdout);
    for a in &args {
        assert!(s.contains(&format!("== {a}\n")), "{a}");
    }
    assert!(s.contains("marker set: CMU 41-marker set (--model builtin:cmu): 41 of its 41"));
    assert!(s.contains("force plates: 2\n  #1: type 2, analog channels 1 2 3 4 5 6"));
}

/// The batch table as rows of fields (header first).
fn read_table(path: &Path) -> Vec<Vec<String>> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .map(|l| l.split(',').map(str::to_string).collect())
        .collect()
}

#[test]
fn batch_track_over_the_cmu_trials() {
    let cmu = data().join("cmu_c3d");
    let cmu = cmu.to_str().unwrap();
    let mut tables = Vec::new();
    for jobs in ["1", "2"] {
        let out_dir = scratch(&format!("batch_{jobs}"));
        let out = run(&[
            "track",
            "--model",
            "builtin",
            "--markers",
            cmu,
            "--max-frames",
            "400",
            "--jobs",
            jobs,
            "--out",
            out_dir.to_str().unwrap(),
        ]);
        let stdout = text(&out.stdout);
        assert!(out.status.success(), "{stdout}\n{}", text(&out.stderr));
        println!("--jobs {jobs}:\n{stdout}");
        assert!(stdout.contains("batch: 2 recordings"), "{stdout}");
        assert!(
            stdout.contains("× the time of one after another"),
            "{stdout}"
        );
        for t in ["01_01", "85_02"] {
            for f in [
                "joint_angles.csv",
                "marker_residuals.csv",
                "motion.bvh",
                "summary.txt",
                "track.log",
            ] {
                assert!(out_dir.join(t).join(f).is_file(), "{t}/{f}");
            }
        }
        let rows = read_table(&out_dir.join("batch_summary.csv"));
        assert_eq!(rows.len(), 3);
        let col = |name: &str| rows[0].iter().position(|c| c == name).unwrap();
        for r in &rows[1..] {
            assert_eq!(r[col("status")], "ok");
            assert_eq!(r[col("tracked")], "400");
            assert_eq!(r[col("markers_found")], "41");
            let mean: f64 = r[col("residual_mean_mm")].parse().unwrap();
            assert!(mean > 1.0 && mean < 60.0, "{r:?}");
            let _: usize = r[col("reinit_after_filter_error")].parse().unwrap();
            let _: u64 = r[col("reinit_auto")].parse().unwrap();
            let _: usize = r[col("gate_rejected_samples")].parse().unwrap();
        }
        // The figures, without the timings.
        let keep: Vec<usize> = (0..rows[0].len())
            .filter(|&i| !["seconds", "filter_us_per_frame"].contains(&rows[0][i].as_str()))
            .collect();
        tables.push(
            rows.iter()
                .map(|r| keep.iter().map(|&i| r[i].clone()).collect::<Vec<_>>())
                .collect::<Vec<_>>(),
        );
    }
    assert_eq!(tables[0], tables[1], "1 and 2 jobs give the same figures");
}

#[test]
fn batch_names_the_trials_that_failed() {
    let out_dir = scratch("batch_failed");
    let good = data().join("cmu_c3d/85_02.c3d");
    let empty = data().join("c3d_samples_btk/others/Empty.c3d");
    let nomatch = data().join("c3d_samples_btk/c3d.org/sample01/Eb015pi.c3d");
    let out = run(&[
        "track",
        "--model",
        "builtin",
        "--markers",
        good.to_str().unwrap(),
        empty.to_str().unwrap(),
        nomatch.to_str().unwrap(),
        "--max-frames",
        "50",
        "--out",
        out_dir.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(1));
    let err = text(&out.stderr);
    assert!(err.starts_with("lgekf: 2 of 3 trials failed: "), "{err}");
    assert!(err.contains("Empty.c3d: empty input"), "{err}");
    assert!(
        err.contains("Eb015pi.c3d: only 0 of the model's markers"),
        "{err}"
    );
    let rows = read_table(&out_dir.join("batch_summary.csv"));
    let status: Vec<&str> = rows[1..].iter().map(|r| r[2].as_str()).collect();
    assert_eq!(status, ["ok", "failed", "failed"]);
    // A folder with no recordings is an error before anything runs.
    let empty_dir = scratch("batch_empty_dir");
    let out = run(&[
        "track",
        "--model",
        "builtin",
        "--markers",
        empty_dir.to_str().unwrap(),
    ]);
    assert!(text(&out.stderr).contains("holds no .c3d or .trc file"));
}
