//! Bounded fuzz tests of the text readers: the URDF reader (`Model::from_urdf_str`, both option
//! sets), the JSON sensor layout (`SensorLayout::from_json_str`, then applied to the built-in
//! skeleton), TRC, ASF (then its Euler and Lie models), AMC (against its skeleton, then frame 0 as a
//! configuration) and bioMod (then its Euler and Lie models). Each target mutates its corpus seeds
//! (the project's assets and `../shared/data`, `../shared/peers/biorbd`; big recordings cut to a
//! few frames) 100 000 times in process ([`fuzz_support::mutate`]: byte edits, numbers replaced by
//! NaN/±inf/1e309/2⁶⁴/…, lines deleted, repeated, swapped, spliced from other seeds, truncation),
//! each case under `catch_unwind` with a watchdog (a case over 10 s ends the process, naming it),
//! and checks: no panic, no case over 2 s, an error is one readable line, and what reads is usable:
//! a model's forward kinematics at the zero pose is finite, a trajectory is consistent.
//! `LGEKF_FUZZ_CASES=N` changes the count per target:
//! `cargo test --release --test fuzz_readers -- --nocapture`.

mod common;
mod fuzz_support;

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use fuzz_support::{check_message, mutate, run_case, Rng, Watchdog};
use lgekf_core::kinematics::{forward_kinematics, marker_positions, Data};
use lgekf_core::model::{builtin, Model, SensorLayout, UrdfOptions};
use lgekf_io::amc::read_amc_str;
use lgekf_io::asf::{read_asf_str, AsfSkeleton};
use lgekf_io::biomod::read_biomod_str;
use lgekf_io::trc::read_trc_str;

/// What one case did: read, refused with an error message, or broke a rule.
enum Outcome {
    Read,
    Refused(String),
    Bad(String),
}

/// Files under `dir` (recursively) whose extension is `ext`, sorted.
fn files(dir: &Path, ext: &str) -> Vec<PathBuf> {
    fn walk(dir: &Path, ext: &str, out: &mut Vec<PathBuf>) {
        let Ok(entries) = std::fs::read_dir(dir) else {
            return;
        };
        for e in entries.flatten() {
            let p = e.path();
            if p.is_dir() {
                walk(&p, ext, out);
            } else if p.extension().is_some_and(|x| x.eq_ignore_ascii_case(ext)) {
                out.push(p);
            }
        }
    }
    let mut out = Vec::new();
    walk(dir, ext, &mut out);
    out.sort();
    out
}

fn read(p: &Path) -> Vec<u8> {
    std::fs::read(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// The forward kinematics of `model` at its zero pose: every link and marker finite.
fn check_model(model: &Model) -> Result<(), String> {
    let mut data = Data::new(model);
    forward_kinematics(model, &mut data, &model.zero_configuration());
    marker_positions(model, &mut data);
    let finite = data
        .world_p_link
        .iter()
        .all(|p| p.iter().all(|v| v.is_finite()))
        && data
            .world_R_link
            .iter()
            .all(|r| r.iter().all(|v| v.is_finite()))
        && data
            .marker_world
            .iter()
            .all(|p| p.iter().all(|v| v.is_finite()));
    if finite {
        Ok(())
    } else {
        Err(format!(
            "model {:?} read without error, but its zero pose is not finite",
            model.name
        ))
    }
}

fn refused(e: impl std::fmt::Display) -> Outcome {
    let msg = e.to_string();
    match check_message(&msg) {
        Ok(()) => Outcome::Refused(msg),
        Err(m) => Outcome::Bad(m),
    }
}

fn model_outcome(m: Result<Model, impl std::fmt::Display>) -> Outcome {
    match m {
        Ok(m) => match check_model(&m) {
            Ok(()) => Outcome::Read,
            Err(e) => Outcome::Bad(e),
        },
        Err(e) => refused(e),
    }
}

/// Runs `cases` mutations of `seeds` through `target` and asserts that none broke a rule.
fn fuzz(
    name: &'static str,
    seed: u64,
    seeds: &[(String, Vec<u8>)],
    cases: usize,
    regressions: &[&str],
    target: impl Fn(&str) -> Outcome,
) {
    assert!(!seeds.is_empty(), "{name}: no corpus seeds");
    let dog = Watchdog::new(name, Duration::from_secs(10));
    let bodies: Vec<Vec<u8>> = seeds.iter().map(|s| s.1.clone()).collect();
    let mut failures = Vec::new();
    // The seeds themselves must read, and every regression input must not panic.
    for (label, text) in seeds {
        let text = String::from_utf8_lossy(text);
        match run_case(|| target(&text)) {
            Ok(Outcome::Read) => {}
            Ok(Outcome::Refused(e)) => failures.push(format!("seed {label} refused: {e}")),
            Ok(Outcome::Bad(e)) => failures.push(format!("seed {label}: {e}")),
            Err(p) => failures.push(format!("seed {label} panicked: {p}")),
        }
    }
    for (i, text) in regressions.iter().enumerate() {
        match run_case(|| target(text)) {
            Ok(Outcome::Read | Outcome::Refused(_)) => {}
            Ok(Outcome::Bad(e)) => failures.push(format!("regression {i}: {e}")),
            Err(p) => failures.push(format!("regression {i} panicked: {p}")),
        }
    }
    let mut rng = Rng::new(seed);
    let (mut ok, mut errors) = (0usize, 0usize);
    let started = Instant::now();
    let mut slowest = Duration::ZERO;
    for case in 0..cases {
        let si = rng.below(seeds.len());
        let bytes = mutate(&mut rng, &bodies[si], &bodies);
        let text = String::from_utf8_lossy(&bytes);
        dog.start(|| format!("case {case} (seed {})", seeds[si].0));
        let t0 = Instant::now();
        let result = run_case(|| target(&text));
        let dt = t0.elapsed();
        dog.stop();
        slowest = slowest.max(dt);
        let mut fail = |why: String| {
            let file = keep(name, case, &bytes);
            failures.push(format!(
                "case {case} (seed {}, input {file}): {why}",
                seeds[si].0
            ));
        };
        match result {
            Ok(Outcome::Read) => ok += 1,
            Ok(Outcome::Refused(_)) => errors += 1,
            Ok(Outcome::Bad(e)) => fail(e),
            Err(p) => fail(format!("panicked: {p}")),
        }
        if dt > Duration::from_secs(2) {
            fail(format!("took {dt:?}"));
        }
    }
    let total = started.elapsed();
    println!(
        "{name}: {cases} cases on {} seeds in {:.1} s ({:.1} µs each, slowest {:.1} ms): {ok} read, \
         {errors} errors, {} failures",
        seeds.len(),
        total.as_secs_f64(),
        1e6 * total.as_secs_f64() / cases.max(1) as f64,
        slowest.as_secs_f64() * 1e3,
        failures.len()
    );
    assert!(
        failures.is_empty(),
        "{name}: {} failures, first:\n{}",
        failures.len(),
        failures[..failures.len().min(5)].join("\n")
    );
}

/// Keeps a failing input in the target's temporary directory; returns its path.
fn keep(name: &str, case: usize, bytes: &[u8]) -> String {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("fuzz-failures");
    let _ = std::fs::create_dir_all(&dir);
    let file = dir.join(format!("{}-{case}", name.replace([' ', '(', ')'], "_")));
    match std::fs::write(&file, bytes) {
        Ok(()) => file.display().to_string(),
        Err(e) => format!("(not kept: {e})"),
    }
}

fn seed(label: impl Into<String>, bytes: Vec<u8>) -> (String, Vec<u8>) {
    (label.into(), bytes)
}

fn label(p: &Path) -> String {
    p.file_name().unwrap().to_string_lossy().into_owned()
}

const BALL_URDF: &str = "<robot name=\"ball\"><link name=\"base\"/><link name=\"body\"/>
  <joint name=\"ball\" type=\"spherical\"><parent link=\"base\"/><child link=\"body\"/></joint></robot>";

#[test]
fn fuzz_urdf_reader() {
    let mut seeds = vec![
        seed("fullbody.urdf", builtin::FULL_BODY_URDF.as_bytes().to_vec()),
        seed("ball", BALL_URDF.as_bytes().to_vec()),
    ];
    if let Some(dir) = common::shared_data_or_skip("human_urdf_robotology") {
        for p in files(&dir, "urdf") {
            seeds.push(seed(label(&p), read(&p)));
        }
    }
    // The human URDFs are 10× the size of the built-in one: one case in twenty goes to them.
    let big: Vec<bool> = seeds.iter().map(|s| s.1.len() > 20_000).collect();
    let cases = fuzz_support::cases(100_000);
    let (small, large): (Vec<_>, Vec<_>) = seeds.into_iter().zip(big).partition(|(_, b)| !b);
    let small: Vec<_> = small.into_iter().map(|s| s.0).collect();
    let large: Vec<_> = large.into_iter().map(|s| s.0).collect();
    let target = |text: &str| {
        let floating = text.len().is_multiple_of(2);
        let opts = UrdfOptions {
            floating_base: floating,
            fuse: !text.len().is_multiple_of(3),
        };
        model_outcome(Model::from_urdf_str(text, &opts))
    };
    // Found by this test: an XML error quoting a line break was a multi-line message; origins
    // of 1.8e308 and 1e308 in a row read, and the zero pose was infinite.
    let regressions = [
        "<robot name=\"r\"><link name=\"a\"></linkx\n</robot>",
        r#"<robot name="r"><link name="a"/><link name="b"/><link name="c"/>
          <joint name="j1" type="fixed"><parent link="a"/><child link="b"/>
            <origin xyz="1.7976931348623157e308 0 0"/></joint>
          <joint name="j2" type="fixed"><parent link="b"/><child link="c"/>
            <origin xyz="1e308 0 0"/></joint></robot>"#,
    ];
    fuzz(
        "fuzz_urdf_reader",
        0x5EED_0DF0_0001,
        &small,
        cases - cases / 20,
        &regressions,
        target,
    );
    if !large.is_empty() {
        fuzz(
            "fuzz_urdf_reader (human URDFs)",
            0x5EED_0DF0_0002,
            &large,
            cases / 20,
            &[],
            target,
        );
    }
}

#[test]
fn fuzz_layout_reader() {
    let seeds = vec![
        seed(
            "fullbody_layout.json",
            builtin::FULL_BODY_LAYOUT_JSON.as_bytes().to_vec(),
        ),
        seed(
            "fullbody_opensim_layout.json",
            builtin::OPENSIM_LAYOUT_JSON.as_bytes().to_vec(),
        ),
    ];
    let skeleton = builtin::skeleton();
    fuzz(
        "fuzz_layout_reader",
        0x5EED_1A70_0001,
        &seeds,
        fuzz_support::cases(100_000),
        // Found by this test: a JSON key with an escaped line break made a multi-line message.
        &[r#"{"markers": [{"name": "a", "link": "pelvis", "positi\n": [0, 0, 0]}]}"#],
        |text| match SensorLayout::from_json_str(text) {
            Ok(layout) => model_outcome(skeleton.clone().with_layout(&layout)),
            Err(e) => refused(e),
        },
    );
}

/// A TRC seed: the header and the first `rows` data rows, with NumFrames set to match.
fn cut_trc(bytes: &[u8], rows: usize) -> Vec<u8> {
    let text = String::from_utf8_lossy(bytes);
    let lines: Vec<&str> = text.lines().collect();
    let keys: Vec<&str> = lines[1].split('\t').collect();
    let mut values: Vec<String> = lines[2].split('\t').map(str::to_string).collect();
    for (i, k) in keys.iter().enumerate() {
        if matches!(k.trim(), "NumFrames" | "OrigNumFrames") && i < values.len() {
            values[i] = rows.to_string();
        }
    }
    let mut out = vec![
        lines[0].to_string(),
        lines[1].to_string(),
        values.join("\t"),
    ];
    out.extend(lines[3..5].iter().map(|s| s.to_string()));
    out.extend(
        lines[5..]
            .iter()
            .filter(|l| !l.trim().is_empty())
            .take(rows)
            .map(|s| s.to_string()),
    );
    (out.join("\n") + "\n").into_bytes()
}

#[test]
fn fuzz_trc_reader() {
    let mut seeds = Vec::new();
    for dir in ["opensim_hamner_run", "opensim_gait2392_walk"] {
        let Some(dir) = common::shared_data_or_skip(dir) else {
            return;
        };
        for p in files(&dir, "trc") {
            seeds.push(seed(
                format!("{} (6 rows)", label(&p)),
                cut_trc(&read(&p), 6),
            ));
        }
    }
    fuzz(
        "fuzz_trc_reader",
        0x5EED_07C0_0001,
        &seeds,
        fuzz_support::cases(100_000),
        &[],
        |text| match read_trc_str(text) {
            Ok(t) => match t.check() {
                Ok(()) => Outcome::Read,
                Err(e) => Outcome::Bad(format!("inconsistent trajectory: {e}")),
            },
            Err(e) => refused(e),
        },
    );
}

/// The ASF skeletons of `../shared/data/cmu_asf_amc` with their AMC files, if present.
fn cmu_files() -> Option<Vec<(PathBuf, Vec<PathBuf>)>> {
    let dir = common::shared_data_or_skip("cmu_asf_amc")?;
    let amcs = files(&dir, "amc");
    Some(
        files(&dir, "asf")
            .into_iter()
            .map(|asf| {
                let folder = asf.parent().unwrap().to_path_buf();
                let own = amcs.iter().filter(|a| a.parent() == Some(&folder)).cloned();
                let stem = asf.file_stem().unwrap().to_string_lossy().into_owned();
                // A folder with several skeletons pairs each with the motions named after it.
                let own: Vec<PathBuf> = own
                    .filter(|a| {
                        let s = a.file_stem().unwrap().to_string_lossy();
                        s.starts_with(&stem) || files(&folder, "asf").len() == 1
                    })
                    .collect();
                (asf, own)
            })
            .collect(),
    )
}

#[test]
fn fuzz_asf_reader() {
    let Some(cmu) = cmu_files() else {
        return;
    };
    let seeds: Vec<_> = cmu.iter().map(|(p, _)| seed(label(p), read(p))).collect();
    fuzz(
        "fuzz_asf_reader",
        0x5EED_0A5F_0001,
        &seeds,
        fuzz_support::cases(100_000),
        &[],
        |text| match read_asf_str(text) {
            Ok(asf) => {
                // Both models are what the readers' users build from a skeleton.
                match model_outcome(asf.euler_model()) {
                    Outcome::Read => model_outcome(asf.lie_model()),
                    other => other,
                }
            }
            Err(e) => refused(e),
        },
    );
}

/// An AMC seed: the header and the first `frames` frames.
fn cut_amc(bytes: &[u8], frames: usize) -> Vec<u8> {
    let text = String::from_utf8_lossy(bytes);
    let mut out = String::new();
    let mut seen = 0;
    for line in text.lines() {
        if line.trim().parse::<u64>().is_ok() {
            seen += 1;
            if seen > frames {
                break;
            }
        }
        out.push_str(line);
        out.push('\n');
    }
    out.into_bytes()
}

#[test]
fn fuzz_amc_reader() {
    let Some(cmu) = cmu_files() else {
        return;
    };
    // One target per skeleton (the AMC reader reads against it).
    let cases = fuzz_support::cases(100_000);
    let with_motion: Vec<_> = cmu.iter().filter(|(_, a)| !a.is_empty()).collect();
    assert!(!with_motion.is_empty(), "no AMC files");
    let per = cases.div_ceil(with_motion.len());
    for (k, (asf_path, amcs)) in with_motion.into_iter().enumerate() {
        let asf: AsfSkeleton =
            read_asf_str(&String::from_utf8_lossy(&read(asf_path))).expect("seed skeleton");
        let model = asf.euler_model().expect("seed model");
        let seeds: Vec<_> = amcs
            .iter()
            .map(|p| seed(format!("{} (4 frames)", label(p)), cut_amc(&read(p), 4)))
            .collect();
        fuzz(
            "fuzz_amc_reader",
            0x5EED_0A3C_0000 + k as u64,
            &seeds,
            per,
            // Found by this test: frame i64::MAX then another frame overflowed `frame + 1`.
            &[":FULLY-SPECIFIED\n:DEGREES\n9223372036854775807\nroot 0 0 0 0 0 0\n1\n"],
            |text| match read_amc_str(text, &asf) {
                Ok(motion) if motion.frames == 0 => Outcome::Read,
                Ok(motion) => match motion.configuration(&model, 0) {
                    Ok(_) => Outcome::Read,
                    Err(e) => refused(e),
                },
                Err(e) => refused(e),
            },
        );
    }
}

#[test]
fn fuzz_biomod_reader() {
    let Some(dir) = common::shared_or_skip("peers/biorbd") else {
        return;
    };
    let seeds: Vec<_> = files(&dir, "bioMod")
        .iter()
        .map(|p| seed(label(p), read(p)))
        .collect();
    fuzz(
        "fuzz_biomod_reader",
        0x5EED_0B10_0001,
        &seeds,
        fuzz_support::cases(100_000),
        &[],
        |text| match read_biomod_str(text) {
            Ok(b) => match model_outcome(b.euler_model()) {
                Outcome::Read => model_outcome(b.lie_model()),
                other => other,
            },
            Err(e) => refused(e),
        },
    );
}
