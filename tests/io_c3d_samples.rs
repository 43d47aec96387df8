//! The C3D reader on the conventional test set `../shared/data/c3d_samples_btk` (c3d.org samples
//! in every processor format, header-pointer tests, vendor files with broken parameter sections):
//! same points across formats, every file read with its warnings or a one-line error naming the
//! field, never a panic, a hang or a Rust debug name.

use lgekf_io::c3d::{read_c3d_file, C3dFile, Processor};
use lgekf_io::MarkerTrajectory;
use std::path::Path;
use std::time::{Duration, Instant};

const DATA: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../shared/data/c3d_samples_btk"
);

fn read(rel: &str) -> C3dFile {
    read_c3d_file(format!("{DATA}/{rel}")).unwrap_or_else(|e| panic!("{rel}: {e}"))
}

/// Compares two trajectories: labels, frames, rate and occlusion exactly; returns the largest
/// |a − b| / max(|a|, |b|) and the largest |a − b| (m) over the coordinates, and how many
/// coordinates differ by more than 1e-6 relative.
fn diff(a: &MarkerTrajectory, b: &MarkerTrajectory, what: &str) -> (f64, f64, usize) {
    assert_eq!(a.labels, b.labels, "{what}: labels");
    assert_eq!(
        (a.frames, a.rate),
        (b.frames, b.rate),
        "{what}: frames, rate"
    );
    let (mut rel, mut abs, mut over) = (0.0f64, 0.0f64, 0);
    for (i, (x, y)) in a.xyz.iter().zip(&b.xyz).enumerate() {
        assert_eq!(
            x.is_nan(),
            y.is_nan(),
            "{what}: occlusion differs at value {i}"
        );
        if x.is_finite() {
            let d = (x - y).abs();
            let r = if d == 0.0 {
                0.0
            } else {
                d / x.abs().max(y.abs())
            };
            rel = rel.max(r);
            abs = abs.max(d);
            over += usize::from(r > 1e-6);
        }
    }
    (rel, abs, over)
}

fn max_rel_diff(a: &MarkerTrajectory, b: &MarkerTrajectory, what: &str) -> f64 {
    diff(a, b, what).0
}

/// The six files of one data set give the same points (≤ 1e-6 relative, every pair). Where
/// the files themselves were written with different rounding (c3d.org sample02: `pc_int` and
/// `sgi_int` are one INT step off the three others at some samples, which agree to 1e-7), a
/// pair with an INT file may differ by one INT step (|POINT:SCALE|); REAL pairs stay ≤ 1e-6.
fn same_points(files: &[&str], processors: &[Processor], int_within_one_step: bool) {
    let all: Vec<C3dFile> = files.iter().map(|f| read(f)).collect();
    for ((f, c), &p) in files.iter().zip(&all).zip(processors) {
        assert_eq!(c.processor, p, "{f}");
        assert_eq!(c.residuals.len(), c.frames() * c.markers.markers(), "{f}");
        assert_eq!(
            c.analog.channels.len(),
            all[0].analog.channels.len(),
            "{f}: analog"
        );
        assert_eq!(
            c.force_plates.len(),
            all[0].force_plates.len(),
            "{f}: plates"
        );
        for (g, d) in files.iter().zip(&all) {
            let (rel, abs, over) = diff(&c.markers, &d.markers, &format!("{f} vs {g}"));
            if (c.float && d.float) || !int_within_one_step {
                assert!(rel <= 1e-6, "{f} vs {g}: relative difference {rel:e}");
            } else {
                let step = c.scale.abs().max(d.scale.abs()) * 1e-3;
                assert!(
                    abs <= step * (1.0 + 1e-6),
                    "{f} vs {g}: {abs} m, step {step} m"
                );
                if over > 0 && f < g {
                    println!("{f} vs {g}: {over} coordinates differ by one INT step ({step} m)");
                }
            }
        }
    }
}

#[test]
fn sample01_six_processor_formats_give_the_same_points() {
    use Processor::*;
    same_points(
        &[
            "c3d.org/sample01/Eb015pi.c3d",
            "c3d.org/sample01/Eb015pr.c3d",
            "c3d.org/sample01/Eb015si.c3d",
            "c3d.org/sample01/Eb015sr.c3d",
            "c3d.org/sample01/Eb015vi.c3d",
            "c3d.org/sample01/Eb015vr.c3d",
        ],
        &[Intel, Intel, Mips, Mips, Dec, Dec],
        false,
    );
    let f = read("c3d.org/sample01/Eb015pr.c3d");
    assert!(f.float && f.units == "mm");
    assert_eq!((f.frames(), f.markers.markers(), f.rate()), (450, 26, 50.0));
    assert_eq!(f.analog.channels.len(), 16);
    assert_eq!(f.force_plates.len(), 2);
}

#[test]
fn sample02_six_processor_formats_give_the_same_points() {
    use Processor::*;
    same_points(
        &[
            "c3d.org/sample02/pc_int.c3d",
            "c3d.org/sample02/pc_real.c3d",
            "c3d.org/sample02/sgi_int.c3d",
            "c3d.org/sample02/sgi_real.c3d",
            "c3d.org/sample02/DEC_INT.C3D",
            "c3d.org/sample02/Dec_real.c3d",
        ],
        &[Intel, Intel, Mips, Mips, Dec, Dec],
        true,
    );
}

#[test]
fn sample08_header_pointers_are_honoured() {
    let a = read("c3d.org/sample08/TESTAPI.c3d");
    assert_eq!((a.frames(), a.markers.markers()), (450, 26));
    for f in ["TESTBPI", "TESTCPI", "TESTDPI"] {
        let c = read(&format!("c3d.org/sample08/{f}.c3d"));
        assert_eq!(
            format!("{:?}", c.markers),
            format!("{:?}", a.markers),
            "{f}: points differ from TESTAPI"
        );
    }
    // And the same as the sample01 original.
    let o = read("c3d.org/sample01/Eb015pi.c3d");
    assert_eq!(
        max_rel_diff(&o.markers, &a.markers, "TESTAPI vs Eb015pi"),
        0.0
    );
}

/// Expected outcome per file: (path, points, frames, a warning that must appear) or an error.
type Outcome = Result<(usize, usize, &'static str), &'static str>;

const EXPECTED: &[(&str, Outcome)] = &[
    ("c3d.org/sample01/Eb015pi.c3d", Ok((26, 450, ""))),
    ("c3d.org/sample01/Eb015pr.c3d", Ok((26, 450, ""))),
    ("c3d.org/sample01/Eb015si.c3d", Ok((26, 450, ""))),
    ("c3d.org/sample01/Eb015sr.c3d", Ok((26, 450, ""))),
    ("c3d.org/sample01/Eb015vi.c3d", Ok((26, 450, ""))),
    ("c3d.org/sample01/Eb015vr.c3d", Ok((26, 450, ""))),
    ("c3d.org/sample02/DEC_INT.C3D", Ok((36, 89, ""))),
    ("c3d.org/sample02/Dec_real.c3d", Ok((36, 89, ""))),
    ("c3d.org/sample02/pc_int.c3d", Ok((36, 89, ""))),
    ("c3d.org/sample02/pc_real.c3d", Ok((36, 89, ""))),
    ("c3d.org/sample02/sgi_int.c3d", Ok((36, 89, "offset 16129"))),
    (
        "c3d.org/sample02/sgi_real.c3d",
        Ok((36, 89, "offset 16129")),
    ),
    ("c3d.org/sample08/TESTAPI.c3d", Ok((26, 450, ""))),
    ("c3d.org/sample08/TESTBPI.c3d", Ok((26, 450, ""))),
    ("c3d.org/sample08/TESTCPI.c3d", Ok((26, 450, ""))),
    ("c3d.org/sample08/TESTDPI.c3d", Ok((26, 450, ""))),
    (
        "c3d.org/sample13/Dance.c3d",
        Ok((40, 499, "POINT:DATA_START is 0")),
    ),
    (
        "c3d.org/sample13/golfswing.c3d",
        Ok((29, 514, "DESCRIPTIONS has strings of length 0")),
    ),
    (
        "c3d.org/sample18/bad_parameter_section.c3d",
        Ok((45, 332, "declares 12 blocks")),
    ),
    (
        "c3d.org/sample28/dynamic.C3D",
        Ok((34, 296, "POINT:LABELS repeats")),
    ),
    (
        "c3d.org/sample28/standing.C3D",
        Ok((38, 200, "POINT:RATE is missing")),
    ),
    ("c3d.org/sample28/type1.C3D", Ok((28, 296, ""))),
    ("others/Empty.c3d", Err("empty input")),
    (
        "others/Gait.c3d",
        Ok((33, 487, "POINT:LABELS repeats RKNE")),
    ),
    ("others/MyCube.c3d", Ok((14, 1, ""))),
    (
        "others/badParameterOffset.c3d",
        Ok((41, 111, "shorter than the record")),
    ),
    ("others/mocap36.c3d", Ok((36, 1380, ""))),
    (
        "others/parameterOverflow.c3d",
        Ok((142, 101, "past the parameter section")),
    ),
];

/// A message a user can read: one line, no Rust type or enum names.
fn assert_readable(msg: &str, what: &str) {
    assert!(!msg.contains('\n'), "{what}: more than one line: {msg}");
    for bad in [
        "Err(", "Some(", "None", "Invalid", "NotFound", "{ ", "Vec<", "\")",
    ] {
        assert!(
            !msg.contains(bad),
            "{what}: looks like a Rust debug name ({bad}): {msg}"
        );
    }
}

#[test]
fn every_sample_file_reads_or_names_the_field() {
    let mut found: Vec<String> = walk(DATA);
    found.retain(|p| p.to_ascii_lowercase().ends_with(".c3d"));
    assert_eq!(found.len(), 28, "the sample set has 28 C3D files");
    for p in &found {
        let rel = &p[DATA.len() + 1..];
        let want = EXPECTED
            .iter()
            .find(|e| e.0 == rel)
            .unwrap_or_else(|| panic!("{rel} has no expected outcome"));
        let t0 = Instant::now();
        let got = std::panic::catch_unwind(|| read_c3d_file(p))
            .unwrap_or_else(|_| panic!("{rel}: the reader panicked"));
        assert!(t0.elapsed() < Duration::from_secs(5), "{rel}: too slow");
        match (&want.1, got) {
            (Ok((points, frames, warning)), Ok(f)) => {
                assert_eq!(
                    (f.markers.markers(), f.frames()),
                    (*points, *frames),
                    "{rel}"
                );
                f.markers.check().unwrap();
                assert!(
                    warning.is_empty() || f.warnings.iter().any(|w| w.contains(warning)),
                    "{rel}: no warning containing {warning:?} in {:?}",
                    f.warnings
                );
                for w in &f.warnings {
                    assert_readable(w, rel);
                }
                // Coordinates in metres, within a lab.
                let max = f
                    .markers
                    .xyz
                    .iter()
                    .filter(|v| v.is_finite())
                    .fold(0.0f64, |m, v| m.max(v.abs()));
                assert!(max < 50.0, "{rel}: coordinate {max} m");
                assert!(
                    f.markers.xyz.iter().any(|v| v.is_finite()),
                    "{rel}: nothing seen"
                );
            }
            (Err(text), Err(e)) => {
                let msg = e.to_string();
                assert!(msg.contains(text), "{rel}: {msg}");
                assert!(msg.contains(rel), "{rel}: the file is named: {msg}");
                assert_readable(&msg, rel);
            }
            (w, g) => panic!("{rel}: expected {w:?}, got {:?}", g.map(|f| f.warnings)),
        }
    }
}

#[test]
fn sample_units_rates_analog_and_force_plates() {
    let f = read("c3d.org/sample28/type1.C3D");
    assert_eq!((f.rate(), f.units.as_str()), (100.0, "mm"));
    assert_eq!(f.force_plates.len(), 1);
    assert_eq!(f.force_plates[0].kind, 1);
    assert_eq!(f.analog.channels.len(), 6);
    let g = read("others/Gait.c3d");
    assert_eq!(g.force_plates.len(), 2);
    assert_eq!(g.analog.channels.len(), 28);
    assert!(g
        .force_plates
        .iter()
        .all(|p| p.corners.len() == 4 && p.channels.len() >= 6));
    // Residuals: valid samples have a finite, non-negative residual; invalid ones NaN.
    for (r, x) in g.residuals.iter().zip(g.markers.xyz.chunks_exact(3)) {
        assert_eq!(r.is_nan(), x[0].is_nan());
        assert!(r.is_nan() || *r >= 0.0);
    }
    // The PhoeniX file's REAL ANALOG:OFFSET reads as numbers.
    let d = read("c3d.org/sample13/Dance.c3d");
    assert_eq!(d.analog.channels.len(), 8);
    assert!(d.analog.channels.iter().all(|c| c.offset == 0.0));
}

fn walk(dir: &str) -> Vec<String> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        let s = p.to_string_lossy().into_owned();
        if p.is_dir() {
            out.extend(walk(&s));
        } else {
            out.push(s);
        }
    }
    out.sort();
    out
}

#[test]
fn endless_or_huge_inputs_are_refused_without_reading_them() {
    use lgekf_io::c3d::MAX_C3D_BYTES;
    // A device that never ends: the first block is not a C3D header, nothing more is read.
    if Path::new("/dev/zero").exists() {
        let t0 = Instant::now();
        let e = read_c3d_file("/dev/zero").unwrap_err().to_string();
        assert!(e.contains("not a C3D file: header byte 2 is 0x00"), "{e}");
        assert!(t0.elapsed() < Duration::from_secs(1));
    }
    // A folder.
    let e = read_c3d_file(DATA).unwrap_err().to_string();
    assert!(e.contains("is a directory"), "{e}");
    // A (sparse) file over the limit: refused from its size.
    let dir = std::env::temp_dir().join(format!("lgekf_c3d_cap_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join("huge.c3d");
    let f = std::fs::File::create(&p).unwrap();
    f.set_len(MAX_C3D_BYTES + 1).unwrap();
    drop(f);
    let t0 = Instant::now();
    let e = read_c3d_file(&p).unwrap_err().to_string();
    assert!(e.contains("larger than the C3D reader's limit"), "{e}");
    assert!(t0.elapsed() < Duration::from_secs(1));
    let _ = std::fs::remove_dir_all(&dir);
}
