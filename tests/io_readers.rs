//! Readers on the real recordings in `../shared/data` and on malformed input.
//!
//! CMU data: data obtained from mocap.cs.cmu.edu, created with funding from NSF EIA-0196217.
//! OpenSim data: opensim-models (Gait2392 and Hamner pipelines).

mod common;

use lgekf_io::{
    read_c3d, read_c3d_bytes, read_mot, read_mot_str, read_trc, read_trc_str, write_trc,
    write_trc_string, IoError, Location, MarkerTrajectory,
};

const DATA: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/data");

fn data(rel: &str) -> String {
    format!("{DATA}/{rel}")
}

/// The 41-marker CMU set (SOURCE.txt).
const CMU41: [&str; 41] = [
    "LFHD", "RFHD", "LBHD", "RBHD", "C7", "T10", "CLAV", "STRN", "RBAC", "LSHO", "LUPA", "LELB",
    "LFRM", "LWRA", "LWRB", "LFIN", "RSHO", "RUPA", "RELB", "RFRM", "RWRA", "RWRB", "RFIN", "LFWT",
    "RFWT", "LBWT", "RBWT", "LTHI", "LKNE", "LSHN", "LANK", "LHEE", "LTOE", "LMT5", "RTHI", "RKNE",
    "RSHN", "RANK", "RHEE", "RTOE", "RMT5",
];

fn sorted(v: &[&str]) -> Vec<String> {
    let mut v: Vec<String> = v.iter().map(|s| s.to_string()).collect();
    v.sort();
    v
}

fn occluded_samples(t: &MarkerTrajectory, i: usize) -> usize {
    (0..t.frames).filter(|&k| !t.is_visible(k, i)).count()
}

fn z_range(t: &MarkerTrajectory, i: usize) -> (f64, f64) {
    (0..t.frames)
        .filter_map(|k| t.point(k, i))
        .filter(|p| p[2].is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
            (lo.min(p[2]), hi.max(p[2]))
        })
}

fn assert_close(a: f64, b: f64, tol: f64, what: &str) {
    assert!((a - b).abs() <= tol, "{what}: {a} vs {b} (tol {tol})");
}

// ---------------------------------------------------------------- C3D

#[test]
fn c3d_cmu_01_01_jumps() {
    let Some(_) = common::shared_or_skip("data/cmu_c3d") else {
        return;
    };
    let t = read_c3d(data("cmu_c3d/01_01.c3d")).unwrap();
    t.check().unwrap();
    assert_eq!(t.rate, 120.0);
    assert_eq!(t.frames, 2751);
    assert_eq!(t.labels.len(), 42);
    // File order as listed in SOURCE.txt; the extra track keeps its own label `RBAC-1`.
    assert_eq!(t.labels[0], "LBWT");
    assert_eq!(t.labels[35], "RBAC");
    assert_eq!(t.labels[41], "RBAC-1");
    let without_extra: Vec<&str> = t
        .labels
        .iter()
        .map(String::as_str)
        .filter(|l| *l != "RBAC-1")
        .collect();
    assert_eq!(sorted(&without_extra), sorted(&CMU41));

    // 2773 occluded samples of 2751 × 42 = 2.40 %, all on RBAC (30 frames) and RBAC-1 (2743).
    let f = t.occluded_fraction();
    assert!((0.0235..0.0245).contains(&f), "occluded fraction {f}");
    assert_eq!(t.xyz.iter().filter(|v| v.is_nan()).count(), 3 * 2773);
    let rbac = t.label_index("RBAC").unwrap();
    let rbac1 = t.label_index("RBAC-1").unwrap();
    assert_eq!(occluded_samples(&t, rbac), 30);
    assert_eq!(occluded_samples(&t, rbac1), 2743);
    for i in 0..t.labels.len() {
        if i != rbac && i != rbac1 {
            assert_eq!(occluded_samples(&t, i), 0, "{}", t.labels[i]);
        }
    }
    // RBAC-1 is seen in 8 frames, all while RBAC is seen too, and is then the RBAC marker
    // again (within 5 mm): a ghost duplicate, not a gap filler.
    let both: Vec<usize> = (0..t.frames).filter(|&k| t.is_visible(k, rbac1)).collect();
    assert_eq!(both.len(), 8);
    for &k in &both {
        assert!(t.is_visible(k, rbac), "frame {k}");
        let (a, b) = (t.point(k, rbac).unwrap(), t.point(k, rbac1).unwrap());
        let d = ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt();
        assert!(d < 0.005, "frame {k}: RBAC-1 is {d} m from RBAC");
    }

    // mm → m: LBWT at the first frame is (−1071.98, 587.95, 1037.33) mm in the file.
    let p = t.point(0, 0).unwrap();
    assert_close(p[0], -1.0719846, 1e-6, "LBWT x");
    assert_close(p[1], 0.5879506, 1e-6, "LBWT y");
    assert_close(p[2], 1.0373342, 1e-6, "LBWT z");
    // Z is up; the subject stands, crouches and jumps: front-head height 1.32–2.00 m.
    let (lo, hi) = z_range(&t, t.label_index("LFHD").unwrap());
    assert!(
        lo > 1.2 && hi < 2.1 && hi - lo > 0.5,
        "LFHD height {lo}..{hi} m"
    );
}

#[test]
fn c3d_cmu_85_02_flips() {
    let Some(_) = common::shared_or_skip("data/cmu_c3d") else {
        return;
    };
    let t = read_c3d(data("cmu_c3d/85_02.c3d")).unwrap();
    assert_eq!(t.rate, 120.0);
    assert_eq!(t.frames, 810);
    assert_eq!(t.labels.len(), 41);
    // `Male:LFHD` → `LFHD`.
    assert_eq!(t.labels[0], "LFWT");
    let names: Vec<&str> = t.labels.iter().map(String::as_str).collect();
    assert_eq!(sorted(&names), sorted(&CMU41));
    assert!(t.labels.iter().all(|l| !l.contains(':')));
    assert_eq!(t.occluded_fraction(), 0.0);
    assert!(t.xyz.iter().all(|v| v.is_finite()));
    // Z is up here; the head goes from 0.38 m (flip) to 1.64 m: metres, not millimetres.
    for head in ["LFHD", "RFHD", "LBHD", "RBHD"] {
        let (lo, hi) = z_range(&t, t.label_index(head).unwrap());
        assert!(
            lo > 0.3 && hi < 1.7 && hi - lo > 0.8,
            "{head} z {lo}..{hi} m"
        );
    }
    let toe = z_range(&t, t.label_index("LTOE").unwrap());
    assert!(
        toe.1 > 1.8 && toe.1 < 2.3,
        "LTOE up to {} m during the flip",
        toe.1
    );
    let p = t.point(0, 0).unwrap();
    assert_close(p[0], 0.11639798, 1e-6, "LFWT x");
    assert_close(p[2], 0.99190796, 1e-6, "LFWT z");
}

#[test]
fn c3d_from_bytes_matches_file() {
    let Some(_) = common::shared_or_skip("data/cmu_c3d") else {
        return;
    };
    let path = data("cmu_c3d/85_02.c3d");
    let bytes = std::fs::read(&path).unwrap();
    assert_eq!(read_c3d_bytes(&bytes).unwrap(), read_c3d(&path).unwrap());
}

fn expect_err<T: std::fmt::Debug>(r: Result<T, IoError>, what: &str) -> IoError {
    match r {
        Ok(v) => panic!("{what}: expected an error, got {v:?}"),
        Err(e) => {
            let msg = e.to_string();
            assert!(
                !e.problem().is_empty() && msg.contains(e.problem()),
                "{what}: {msg}"
            );
            e
        }
    }
}

#[test]
fn c3d_truncated_is_an_error() {
    let Some(_) = common::shared_or_skip("data/cmu_c3d") else {
        return;
    };
    let bytes = std::fs::read(data("cmu_c3d/01_01.c3d")).unwrap();
    for n in [
        0,
        1,
        100,
        511,
        512,
        1000,
        1024,
        3000,
        6144,
        6145,
        10_000,
        bytes.len() / 2,
        bytes.len() - 1,
    ] {
        let e = expect_err(read_c3d_bytes(&bytes[..n]), &format!("first {n} bytes"));
        if n > 6144 {
            // Parameters complete, data short: the first incomplete frame is named.
            assert!(e.problem().contains("truncated C3D data"), "{n}: {e}");
            assert!(matches!(e.location(), Some(Location::Frame(_))), "{n}: {e}");
        }
    }
    // The file name appears in the message.
    let dir = std::env::temp_dir().join(format!("lgekf_io_test_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join("cut.c3d");
    std::fs::write(&p, &bytes[..1000]).unwrap();
    let e = read_c3d(&p).unwrap_err();
    assert!(e.to_string().starts_with(&p.display().to_string()), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
    let e = read_c3d(data("cmu_c3d/no_such_file.c3d")).unwrap_err();
    assert!(e.to_string().contains("no_such_file.c3d"), "{e}");
}

/// Small deterministic generator (xorshift64*), so failures reproduce.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    fn bytes(&mut self, n: usize) -> Vec<u8> {
        (0..n).map(|_| self.next() as u8).collect()
    }
}

#[test]
fn c3d_garbage_is_an_error() {
    let Some(_) = common::shared_or_skip("data/cmu_c3d") else {
        return;
    };
    let mut rng = Rng(0x9E37_79B9_7F4A_7C15);
    for n in [10, 512, 513, 1024, 4096, 20_000] {
        for _ in 0..20 {
            let b = rng.bytes(n);
            expect_err(read_c3d_bytes(&b), "random bytes");
        }
    }
    // Random bytes behind a plausible header and parameter-block start (reach the parameter parser).
    let real = std::fs::read(data("cmu_c3d/85_02.c3d")).unwrap();
    for _ in 0..50 {
        let mut b = real[..12 * 512].to_vec();
        b[512 + 4..].copy_from_slice(&rng.bytes(12 * 512 - 516));
        b.extend(rng.bytes(40_000));
        let _ = read_c3d_bytes(&b); // must return, error or not
    }
}

#[test]
fn c3d_mutated_real_file_never_panics() {
    let Some(_) = common::shared_or_skip("data/cmu_c3d") else {
        return;
    };
    let real = std::fs::read(data("cmu_c3d/85_02.c3d")).unwrap();
    let mut rng = Rng(42);
    let param_end = 18 * 512;
    for round in 0..300 {
        let mut b = real.clone();
        let flips = 1 + (rng.next() % 8) as usize;
        for _ in 0..flips {
            // Mostly header and parameters, where the structure lives.
            let i = if round % 4 == 0 {
                rng.next() as usize % 512
            } else {
                rng.next() as usize % param_end
            };
            b[i] = rng.next() as u8;
        }
        if let Ok(t) = read_c3d_bytes(&b) {
            t.check().unwrap();
        }
    }
    // Header counts that promise far more data than the file holds.
    let mut b = real.clone();
    b[2] = 0xff; // 65 535 + … points
    b[3] = 0xff;
    let e = expect_err(read_c3d_bytes(&b), "huge point count");
    assert!(e.problem().contains("truncated"), "{e}");
    let mut b = real.clone();
    b[8] = 0xfe; // last frame 65534
    b[9] = 0xff;
    expect_err(read_c3d_bytes(&b), "huge frame count");
    // 65535 is the header's "more frames than fit": TRIAL:ACTUAL_END_FIELD (810 here) is used.
    b[8] = 0xff;
    assert_eq!(read_c3d_bytes(&b).unwrap().frames, 810);
    let mut b = real;
    b[6] = 0xff; // first frame after last: the TRIAL fields are used, with a warning
    b[7] = 0xff;
    let f = lgekf_io::C3dFile::from_bytes(&b).unwrap();
    assert_eq!(f.frames(), 810);
    assert!(
        f.warnings.iter().any(|w| w.contains("reversed")),
        "{:?}",
        f.warnings
    );
    // Without the TRIAL fields, an error.
    let trial = b
        .windows(18)
        .position(|w| w == b"ACTUAL_START_FIELD")
        .unwrap();
    b[trial] = b'X';
    expect_err(read_c3d_bytes(&b), "first frame after last");
}

// ---------------------------------------------------------------- TRC

const WALK_MARKERS: [&str; 41] = [
    "R.ASIS",
    "L.ASIS",
    "V.Sacral",
    "R.Thigh.Upper",
    "R.Thigh.Front",
    "R.Thigh.Rear",
    "L.Thigh.Upper",
    "L.Thigh.Front",
    "L.Thigh.Rear",
    "R.Shank.Upper",
    "R.Shank.Front",
    "R.Shank.Rear",
    "L.Shank.Upper",
    "L.Shank.Front",
    "L.Shank.Rear",
    "R.Heel",
    "R.Midfoot.Sup",
    "R.Midfoot.Lat",
    "R.Toe.Tip",
    "L.Heel",
    "L.Midfoot.Sup",
    "L.Midfoot.Lat",
    "L.Toe.Tip",
    "Sternum",
    "R.Acromium",
    "L.Acromium",
    "R.Bicep",
    "L.Bicep",
    "R.Elbow",
    "L.Elbow",
    "R.Wrist.Med",
    "R.Wrist.Lat",
    "L.Wrist.Med",
    "L.Wrist.Lat",
    "R.Toe.Lat",
    "R.Toe.Med",
    "L.Toe.Lat",
    "L.Toe.Med",
    "R.Temple",
    "L.Temple",
    "Top.Head",
];
const STATIC_EXTRA: [&str; 8] = [
    "R.Knee.Lat",
    "R.Knee.Med",
    "L.Knee.Lat",
    "L.Knee.Med",
    "R.Ankle.Lat",
    "R.Ankle.Med",
    "L.Ankle.Lat",
    "L.Ankle.Med",
];

fn check_static(t: &MarkerTrajectory) {
    assert_eq!(t.rate, 60.0);
    assert_eq!(t.frames, 300);
    assert_eq!(t.labels.len(), 49);
    let mut want: Vec<&str> = WALK_MARKERS.to_vec();
    want.extend(STATIC_EXTRA);
    let names: Vec<&str> = t.labels.iter().map(String::as_str).collect();
    assert_eq!(sorted(&names), sorted(&want));
    assert_eq!(t.labels[9], "R.Knee.Lat");
    assert_eq!(t.occluded_fraction(), 0.0);
    // Standing: the head top is 1.5–2.0 m up (y up in these files).
    let top = t.label_index("Top.Head").unwrap();
    for k in 0..t.frames {
        let y = t.point(k, top).unwrap()[1];
        assert!((1.5..2.0).contains(&y), "frame {k}: Top.Head y = {y} m");
    }
}

#[test]
fn trc_hamner_running() {
    let Some(_) = common::shared_or_skip("data/opensim_hamner_run") else {
        return;
    };
    let t = read_trc(data("opensim_hamner_run/subject02_running.trc")).unwrap();
    assert_eq!(t.rate, 60.0);
    assert_eq!(t.frames, 600);
    assert_eq!(t.labels, WALK_MARKERS);
    assert_close(t.duration(), 9.983333333, 1e-6, "duration");
    assert_eq!(t.occluded_fraction(), 0.0);
    // mm → m: first value 809.009400 mm.
    let p = t.point(0, 0).unwrap();
    assert_close(p[0], 0.8090094, 1e-12, "R.ASIS x");
    assert_close(p[1], 1.03451831, 1e-12, "R.ASIS y");
    assert_close(p[2], -0.06461081, 1e-12, "R.ASIS z");
    // L.Bicep is written as (0, 0, 0) in every frame: a missing marker, not a position.
    let mut t2 = t.clone();
    assert_eq!(t2.occlude_exact_zeros(), 600);
    assert!(!t2.is_visible(0, t2.label_index("L.Bicep").unwrap()));
    assert_close(
        t2.occluded_fraction(),
        1.0 / 41.0,
        1e-12,
        "after occluding zeros",
    );
}

#[test]
fn trc_hamner_static() {
    let Some(_) = common::shared_or_skip("data/opensim_hamner_run") else {
        return;
    };
    let t = read_trc(data("opensim_hamner_run/subject02_static.trc")).unwrap();
    check_static(&t);
    assert_close(t.point(0, 0).unwrap()[0], 0.62399579, 1e-12, "R.ASIS x");
}

#[test]
fn trc_gait2392_walk() {
    let Some(_) = common::shared_or_skip("data/opensim_gait2392_walk") else {
        return;
    };
    let t = read_trc(data("opensim_gait2392_walk/subject01_walk1.trc")).unwrap();
    assert_eq!(t.rate, 60.0);
    assert_eq!(t.frames, 151);
    assert_eq!(t.labels, WALK_MARKERS);
    assert_close(t.duration(), 2.5, 1e-12, "duration");
    assert_eq!(t.occluded_fraction(), 0.0);
    let p = t.point(0, 0).unwrap();
    assert_close(p[0], 0.61724762, 1e-12, "R.ASIS x");
    assert_close(p[2], 0.17078198, 1e-12, "R.ASIS z");
    // Pelvis height ~1 m throughout the walk.
    let asis = t.label_index("V.Sacral").unwrap();
    for k in 0..t.frames {
        let y = t.point(k, asis).unwrap()[1];
        assert!((0.8..1.2).contains(&y), "frame {k}: V.Sacral y = {y}");
    }
}

#[test]
fn trc_gait2392_static() {
    let Some(_) = common::shared_or_skip("data/opensim_gait2392_walk") else {
        return;
    };
    let t = read_trc(data("opensim_gait2392_walk/subject01_static.trc")).unwrap();
    check_static(&t);
    assert_close(t.point(0, 0).unwrap()[0], 0.60866431, 1e-12, "R.ASIS x");
}

#[test]
fn trc_round_trip() {
    let Some(_) = common::shared_or_skip("data/opensim_gait2392_walk") else {
        return;
    };
    let t = read_trc(data("opensim_gait2392_walk/subject01_walk1.trc")).unwrap();
    let mut t = t.select(&["R.ASIS", "L.ASIS", "Top.Head"]);
    t.xyz[4] = f64::NAN; // occlude L.ASIS at frame 0
    t.xyz[3] = f64::NAN;
    t.xyz[5] = f64::NAN;
    let dir = std::env::temp_dir().join(format!("lgekf_trc_rt_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("rt.trc");
    write_trc(&t, &path).unwrap();
    let back = read_trc(&path).unwrap();
    let _ = std::fs::remove_dir_all(&dir);
    assert_eq!(back.labels, t.labels);
    assert_eq!(back.rate, t.rate);
    assert_eq!(back.frames, t.frames);
    for (a, b) in back.xyz.iter().zip(&t.xyz) {
        assert!(
            (a.is_nan() && b.is_nan()) || (a - b).abs() < 1e-9,
            "{a} vs {b}"
        );
    }
    assert!(!back.is_visible(0, 1) && back.is_visible(1, 1));
    // In memory, and a trajectory whose parts do not fit is refused.
    assert_eq!(
        read_trc_str(&write_trc_string(&t).unwrap()).unwrap().frames,
        151
    );
    let mut bad = t.clone();
    bad.xyz.pop();
    expect_err(write_trc_string(&bad), "inconsistent trajectory");
    let mut bad = t;
    bad.labels[0] = "a\tb".into();
    expect_err(write_trc_string(&bad), "tab in label");
}

const SMALL_TRC: &str = "PathFileType\t4\t(X/Y/Z)\tsmall.trc\n\
DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\tOrigDataStartFrame\tOrigNumFrames\n\
100\t100\t3\t2\tm\t100\t1\t3\n\
Frame#\tTime\tA\t\t\tB\t\t\n\
\t\tX1\tY1\tZ1\tX2\tY2\tZ2\n\
\n\
1\t0.00\t1\t2\t3\t4\t5\t6\n\
2\t0.01\t1.5\t2.5\t\t4\t5\t6\t\n\
3\t0.02\t2\t3\t4\t4\t5\t6\n";

#[test]
fn trc_small_synthetic() {
    let t = read_trc_str(SMALL_TRC).unwrap();
    assert_eq!(t.labels, ["A", "B"]);
    assert_eq!((t.rate, t.frames), (100.0, 3));
    assert_eq!(t.frame(0), &[1.0, 2.0, 3.0, 4.0, 5.0, 6.0]);
    // One empty field occludes the whole marker.
    assert!(t.frame(1)[..3].iter().all(|v| v.is_nan()));
    assert_eq!(&t.frame(1)[3..], &[4.0, 5.0, 6.0]);
    assert_close(t.occluded_fraction(), 1.0 / 6.0, 1e-15, "occluded");
    // CRLF line ends read the same.
    assert_eq!(
        format!(
            "{:?}",
            read_trc_str(&SMALL_TRC.replace('\n', "\r\n")).unwrap()
        ),
        format!("{t:?}")
    );
    // cm are converted.
    let cm = read_trc_str(&SMALL_TRC.replace("\tm\t100", "\tcm\t100")).unwrap();
    assert_close(cm.frame(0)[2], 0.03, 1e-15, "cm");
}

#[test]
fn trc_malformed_is_an_error() {
    let Some(_) = common::shared_or_skip("data/opensim_gait2392_walk") else {
        return;
    };
    let cases: Vec<(String, &str)> = vec![
        (String::new(), "empty"),
        ("hello\nworld\n".into(), "not a TRC"),
        (
            SMALL_TRC.lines().take(3).collect::<Vec<_>>().join("\n"),
            "header cut",
        ),
        (SMALL_TRC.replace("\tm\t100", "\tfurlong\t100"), "bad units"),
        (SMALL_TRC.replace("100\t100\t3", "x\t100\t3"), "bad rate"),
        (
            SMALL_TRC.replace("100\t100\t3", "-5\t-5\t3"),
            "negative rate",
        ),
        (
            SMALL_TRC.replace("\t3\t2\tm", "\t3\t3\tm"),
            "NumMarkers ≠ names",
        ),
        (
            SMALL_TRC.replace("\t3\t2\tm", "\t4\t2\tm"),
            "fewer rows than NumFrames",
        ),
        (
            SMALL_TRC.replace("\t3\t2\tm", "\t2\t2\tm"),
            "more rows than NumFrames",
        ),
        (
            SMALL_TRC.replace("\t3\t2\tm", "\tmany\t2\tm"),
            "bad NumFrames",
        ),
        (SMALL_TRC.replace("2.5\t", "2.5x\t"), "bad number"),
        (SMALL_TRC.replace("4\t5\t6\n", "4\t5\n"), "short row"),
        (
            SMALL_TRC.replace(
                "3\t0.02\t2\t3\t4\t4\t5\t6\n",
                "3\t0.02\t2\t3\t4\t4\t5\t6\t7\n",
            ),
            "long row",
        ),
        (SMALL_TRC[..SMALL_TRC.len() - 10].to_string(), "cut mid-row"),
        (
            SMALL_TRC
                .replace("DataRate\t", "Rate\t")
                .replace("CameraRate", "Cam"),
            "no DataRate",
        ),
    ];
    for (text, what) in &cases {
        let e = expect_err(read_trc_str(text), what);
        if !text.is_empty() {
            assert!(e.location().is_some(), "{what}: {e} has no line");
        }
    }
    let e = read_trc_str(&SMALL_TRC.replace("2.5\t", "2.5x\t")).unwrap_err();
    assert_eq!(e.location(), Some(Location::Line(8)), "{e}");
    assert!(e.to_string().starts_with("<input>: line 8: "), "{e}");
    // Cut at every byte of a real header and first rows: an error or a valid trajectory.
    let real = std::fs::read_to_string(data("opensim_gait2392_walk/subject01_walk1.trc")).unwrap();
    for n in (0..6000).step_by(7) {
        expect_err(read_trc_str(&real[..n]), "cut real TRC");
    }
    expect_err(
        read_trc(data("opensim_gait2392_walk/none.trc")),
        "missing file",
    );
}

// ---------------------------------------------------------------- MOT

#[test]
fn mot_gait2392_walk_ik() {
    let Some(_) = common::shared_or_skip("data/opensim_gait2392_walk") else {
        return;
    };
    let m = read_mot(data("opensim_gait2392_walk/subject01_walk1_ik.mot")).unwrap();
    assert!(m.in_degrees);
    assert_eq!(m.columns.len(), 23); // nColumns=24 with time
    assert_eq!(m.rows(), 211);
    assert_eq!(m.values.len(), 211 * 23);
    assert_eq!(m.columns[0], "pelvis_tilt");
    assert_eq!(m.columns[22], "lumbar_rotation");
    assert_close(m.time[0], 0.5, 1e-12, "t0");
    assert_close(*m.time.last().unwrap(), 4.0, 1e-12, "t end");
    assert_close(m.time[1] - m.time[0], 1.0 / 60.0, 1e-7, "dt");
    let knee = m.column("knee_angle_r").unwrap();
    assert_close(knee[0], -19.85408256, 1e-9, "knee_angle_r[0]");
    assert_eq!(m.column("time").unwrap(), m.time);
    assert!(m.column("nope").is_none());
    // Radians: angles converted, pelvis translations untouched.
    let r = m.to_radians();
    assert!(!r.in_degrees);
    assert_close(
        r.column("knee_angle_r").unwrap()[0],
        (-19.85408256f64).to_radians(),
        1e-12,
        "rad",
    );
    assert_eq!(
        r.column("pelvis_ty").unwrap(),
        m.column("pelvis_ty").unwrap()
    );
    assert_close(
        m.column("pelvis_ty").unwrap()[0],
        1.03324624,
        1e-9,
        "pelvis_ty",
    );
    assert_eq!(r.to_radians(), r);
}

#[test]
fn mot_hamner_running_ik() {
    let Some(_) = common::shared_or_skip("data/opensim_hamner_run") else {
        return;
    };
    let m = read_mot(data("opensim_hamner_run/subject02_running_ik.mot")).unwrap();
    assert!(m.in_degrees);
    assert_eq!(m.columns.len(), 37);
    assert_eq!(m.rows(), 599);
    assert_close(m.time[0], 0.0, 1e-12, "t0");
    assert_close(*m.time.last().unwrap(), 9.96666667, 1e-7, "t end");
    assert!(m.columns.iter().any(|c| c == "elbow_flex_r"));
    assert_eq!(m.columns.last().unwrap(), "wrist_dev_l");
    assert!(m.values.iter().all(|v| v.is_finite()));
    // The IK covers the same 10 s as the TRC (600 frames), one row short at the end.
    let trc = read_trc(data("opensim_hamner_run/subject02_running.trc")).unwrap();
    assert_eq!(trc.frames, m.rows() + 1);
}

const SMALL_MOT: &str = "Coordinates\nversion=1\nnRows=2\nnColumns=3\ninDegrees=yes\nendheader\n\
time\ta_tx\tknee\n0.0\t0.5\t90\n0.1\t0.6\t-180\n";

#[test]
fn mot_malformed_is_an_error() {
    let Some(_) = common::shared_or_skip("data/opensim_gait2392_walk") else {
        return;
    };
    let m = read_mot_str(SMALL_MOT).unwrap();
    assert_eq!(m.columns, ["a_tx", "knee"]);
    let r = m.to_radians();
    assert_eq!(
        r.values,
        vec![0.5, std::f64::consts::FRAC_PI_2, 0.6, -std::f64::consts::PI]
    );
    assert_eq!(m.to_radians_where(|_| true).values[0], 0.5f64.to_radians());
    // inDegrees=no and a space-separated header.
    let m = read_mot_str(
        &SMALL_MOT
            .replace("yes", "no")
            .replace("time\ta_tx\tknee", "time a_tx knee"),
    )
    .unwrap();
    assert!(!m.in_degrees);
    assert_eq!(m.to_radians(), m);

    let cases: Vec<(String, &str)> = vec![
        (String::new(), "empty"),
        (SMALL_MOT.replace("endheader", "end"), "no endheader"),
        (
            SMALL_MOT.replace("inDegrees=yes", "inDegrees=maybe"),
            "bad inDegrees",
        ),
        (SMALL_MOT.replace("nRows=2", "nRows=3"), "nRows too big"),
        (SMALL_MOT.replace("nRows=2", "nRows=1"), "nRows too small"),
        (SMALL_MOT.replace("nRows=2", "nRows=two"), "bad nRows"),
        (SMALL_MOT.replace("nColumns=3", "nColumns=4"), "nColumns"),
        (SMALL_MOT.replace("\t-180", ""), "short row"),
        (SMALL_MOT.replace("\t-180", "\t-180\t7"), "long row"),
        (SMALL_MOT.replace("-180", "-1z80"), "bad number"),
        (SMALL_MOT.replace("time\t", "t\t"), "no time column"),
        (
            SMALL_MOT.split("time").next().unwrap().to_string(),
            "no column line",
        ),
    ];
    for (text, what) in &cases {
        expect_err(read_mot_str(text), what);
    }
    let e = read_mot_str(&SMALL_MOT.replace("-180", "-1z80")).unwrap_err();
    assert_eq!(e.location(), Some(Location::Line(9)), "{e}");
    let real =
        std::fs::read_to_string(data("opensim_gait2392_walk/subject01_walk1_ik.mot")).unwrap();
    for n in (0..3000).step_by(5) {
        // Cut anywhere in the header or first rows: an error (nRows no longer matches).
        expect_err(read_mot_str(&real[..n]), "cut real MOT");
    }
}

// ---------------------------------------------------------------- MarkerTrajectory

#[test]
fn resample_120_to_40_takes_every_third_frame() {
    let Some(_) = common::shared_or_skip("data/cmu_c3d") else {
        return;
    };
    let t = read_c3d(data("cmu_c3d/01_01.c3d")).unwrap();
    let r = t.resample(40.0);
    assert_eq!(r.rate, 40.0);
    assert_eq!(r.frames, t.frames.div_ceil(3)); // 917
    assert_eq!(r.frames, 917);
    assert_eq!(r.labels, t.labels);
    for j in 0..r.frames {
        let (a, b) = (r.frame(j), t.frame(3 * j));
        assert!(
            a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits()),
            "frame {j}"
        );
    }
    // Same rate: a copy.
    assert_eq!(format!("{:?}", t.resample(120.0)), format!("{t:?}"));
}

fn ramp(frames: usize, rate: f64) -> MarkerTrajectory {
    // One marker moving x = k (frame index), y = 2k, z = −k; frame 4 occluded.
    let mut xyz = Vec::new();
    for k in 0..frames {
        let k = k as f64;
        xyz.extend([k, 2.0 * k, -k]);
    }
    xyz[12..15].fill(f64::NAN);
    MarkerTrajectory::new(vec!["M".into()], rate, frames, xyz).unwrap()
}

#[test]
fn resample_interpolates_and_spreads_occlusion() {
    let t = ramp(11, 100.0); // t = 0 … 0.1 s
    let r = t.resample(40.0); // ratio 2.5: source frames 0, 2.5, 5, 7.5, 10
    assert_eq!(r.frames, 5);
    assert_eq!(r.frame(0), &[0.0, 0.0, -0.0]);
    assert_eq!(r.frame(1), &[2.5, 5.0, -2.5]);
    assert!(r.frame(2).iter().all(|v| !v.is_nan()), "frame 5 is seen");
    assert_eq!(r.frame(4), &[10.0, 20.0, -10.0]);
    // Upsampling 100 → 200 Hz: 21 frames; the instants next to occluded frame 4 are NaN.
    let u = t.resample(200.0);
    assert_eq!(u.frames, 21);
    assert_eq!(u.frame(1), &[0.5, 1.0, -0.5]);
    for j in [7, 8, 9] {
        assert!(u.frame(j).iter().all(|v| v.is_nan()), "instant {j}");
    }
    assert_eq!(u.frame(10), &[5.0, 10.0, -5.0]);
    assert_eq!(u.frame(20), &[10.0, 20.0, -10.0]);
    // Empty trajectory.
    let e = MarkerTrajectory::new(vec!["M".into()], 100.0, 0, vec![]).unwrap();
    assert_eq!(e.resample(30.0).frames, 0);
    assert_eq!(e.resample(50.0).frames, 0);
    assert_eq!(e.occluded_fraction(), 0.0);
}

#[test]
fn select_reorders_and_fills_missing() {
    let Some(_) = common::shared_or_skip("data/cmu_c3d") else {
        return;
    };
    let t = read_c3d(data("cmu_c3d/85_02.c3d")).unwrap();
    let s = t.select(&["RFHD", "NOPE", "LFHD", "RFHD"]);
    assert_eq!(s.labels, ["RFHD", "NOPE", "LFHD", "RFHD"]);
    assert_eq!((s.frames, s.rate), (t.frames, t.rate));
    let (rf, lf) = (
        t.label_index("RFHD").unwrap(),
        t.label_index("LFHD").unwrap(),
    );
    for k in [0, 400, 809] {
        assert_eq!(s.point(k, 0), t.point(k, rf));
        assert!(s.point(k, 1).unwrap().iter().all(|v| v.is_nan()));
        assert_eq!(s.point(k, 2), t.point(k, lf));
        assert_eq!(s.point(k, 3), t.point(k, rf));
    }
    assert_close(
        s.occluded_fraction(),
        0.25,
        1e-15,
        "one of four columns missing",
    );
    assert_eq!(t.missing_labels(&["LFHD", "NOPE"]), ["NOPE"]);
    assert!(t.get_frame(810).is_none() && t.point(0, 41).is_none());
    expect_err(
        MarkerTrajectory::new(vec!["A".into()], 100.0, 2, vec![0.0; 5]),
        "xyz length",
    );
    expect_err(
        MarkerTrajectory::new(vec!["A".into()], 0.0, 0, vec![]),
        "zero rate",
    );
}

// ---------------------------------------------------------------- property tests

mod fuzz {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #![proptest_config(ProptestConfig { cases: 200, ..ProptestConfig::default() })]

        #[test]
        fn c3d_arbitrary_bytes(bytes in proptest::collection::vec(any::<u8>(), 0..4000)) {
            let _ = read_c3d_bytes(&bytes);
        }

        #[test]
        fn c3d_with_valid_magic(mut bytes in proptest::collection::vec(any::<u8>(), 1024..8000), p in 2u8..6) {
            bytes[0] = p;
            bytes[1] = 0x50;
            let i = (p as usize - 1) * 512 + 3;
            if i < bytes.len() { bytes[i] = 0x54; }
            if let Ok(t) = read_c3d_bytes(&bytes) { t.check().unwrap(); }
        }

        #[test]
        fn trc_arbitrary_text(s in "\\PC{0,400}") {
            let _ = read_trc_str(&s);
        }

        #[test]
        fn trc_mutated(i in 0usize..SMALL_TRC.len(), c in proptest::char::any()) {
            let mut s: Vec<char> = SMALL_TRC.chars().collect();
            let i = i % s.len();
            s[i] = c;
            let s: String = s.into_iter().collect();
            if let Ok(t) = read_trc_str(&s) { t.check().unwrap(); }
        }

        #[test]
        fn mot_mutated(i in 0usize..SMALL_MOT.len(), c in proptest::char::any()) {
            let mut s: Vec<char> = SMALL_MOT.chars().collect();
            let i = i % s.len();
            s[i] = c;
            let s: String = s.into_iter().collect();
            if let Ok(m) = read_mot_str(&s) {
                prop_assert_eq!(m.values.len(), m.rows() * m.columns.len());
            }
        }

        #[test]
        fn resample_frame_count(frames in 0usize..300, src in 1u32..500, dst in 1u32..500) {
            let t = MarkerTrajectory::new(vec!["A".into()], src as f64, frames, (0..3 * frames).map(|v| v as f64).collect()).unwrap();
            let r = t.resample(dst as f64);
            r.check().unwrap();
            if frames > 0 {
                // Never past the last source frame, and reaching within one output step of it.
                prop_assert!(r.duration() <= t.duration() + 1e-9);
                prop_assert!(t.duration() - r.duration() < 1.0 / dst as f64 + 1e-9);
            }
        }
    }
}
