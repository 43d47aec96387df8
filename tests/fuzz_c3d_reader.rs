//! Bounded fuzz test of the C3D reader: `fuzz_c3d_reader_mutations` mutates the bytes of every
//! sample file (`../shared/data/c3d_samples_btk`, `../shared/data/cmu_c3d`) 100 000 times in
//! process, under `catch_unwind`, and checks that each case returns (no panic, no hang: every
//! case under 2 s), that a result is consistent, and that an error is one readable line.
//! Nine cases in ten run on copies cut to 20 frames (header word 5), so that the time goes to the
//! header and parameter section. `LGEKF_FUZZ_CASES=N` changes the count. Takes about 20 s in
//! release on one core:
//! `cargo test --release --test fuzz_c3d_reader -- --nocapture`.

use lgekf_io::c3d::{C3dFile, Processor};
use rand::rngs::StdRng;
use rand::{Rng as _, SeedableRng};
use std::time::{Duration, Instant};

const DATA: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/data");

/// Deterministic (seeded), so that a failing case reproduces from its number.
struct Rng(StdRng);
impl Rng {
    fn next(&mut self) -> u64 {
        self.0.gen()
    }
    fn below(&mut self, n: usize) -> usize {
        self.0.gen_range(0..n.max(1))
    }
}

fn sample_files() -> Vec<(String, Vec<u8>)> {
    fn walk(dir: &std::path::Path, out: &mut Vec<std::path::PathBuf>) {
        for e in std::fs::read_dir(dir).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                walk(&p, out);
            } else if p.extension().is_some_and(|x| x.eq_ignore_ascii_case("c3d")) {
                out.push(p);
            }
        }
    }
    let mut paths = Vec::new();
    walk(
        &std::path::Path::new(DATA).join("c3d_samples_btk"),
        &mut paths,
    );
    walk(&std::path::Path::new(DATA).join("cmu_c3d"), &mut paths);
    paths.sort();
    let mut out = Vec::new();
    for p in paths {
        let bytes = std::fs::read(&p).unwrap();
        if bytes.len() < 512 {
            continue;
        }
        // Also a copy cut to 20 frames (header word 5), so that most cases spend their time on
        // the header and parameters rather than on decoding thousands of frames.
        if let Ok(f) = C3dFile::from_bytes(&bytes) {
            if f.frames() > 20 {
                let mut short = bytes.clone();
                let last = (f.first_frame + 19) as u16;
                let b = if f.processor == Processor::Mips {
                    last.to_be_bytes()
                } else {
                    last.to_le_bytes()
                };
                short[8..10].copy_from_slice(&b);
                assert_eq!(C3dFile::from_bytes(&short).unwrap().frames(), 20);
                out.push((format!("{} (20 frames)", p.display()), short));
            }
        }
        out.push((p.display().to_string(), bytes));
    }
    out
}

fn check_message(msg: &str) -> Result<(), String> {
    if msg.contains('\n') {
        return Err(format!("multi-line error: {msg}"));
    }
    for bad in ["Err(", "Some(", "Invalid", "NotFound", "{ ", "Vec<"] {
        if msg.contains(bad) {
            return Err(format!("Rust debug name {bad:?} in: {msg}"));
        }
    }
    Ok(())
}

#[test]
fn fuzz_c3d_reader_mutations() {
    let cases: usize = std::env::var("LGEKF_FUZZ_CASES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(100_000);
    let mut files = sample_files();
    assert!(files.len() >= 2 * 27, "sample files missing");
    let mut rng = Rng(StdRng::seed_from_u64(0x5EED_C3D0_F022_0001));
    let (mut ok, mut errors, mut failures) = (0usize, 0usize, Vec::<String>::new());
    let started = Instant::now();
    let mut slowest = Duration::ZERO;
    for case in 0..cases {
        // One case in ten on a whole file, the others on the 20-frame copies.
        let fi = loop {
            let i = rng.below(files.len());
            if files[i].0.ends_with("(20 frames)") || rng.below(10) == 0 {
                break i;
            }
        };
        let (name, bytes) = &mut files[fi];
        let len = bytes.len();
        // Where the structure lives: header, parameter header and records (up to the data).
        let structure = (bytes[16] as usize | (bytes[17] as usize) << 8).clamp(2, 64) * 512;
        let hot = structure.min(len);
        let mut saved: Vec<(usize, u8)> = Vec::new();
        let mut cut = len;
        match rng.below(5) {
            // A few random bytes in the header or parameter section.
            0 | 1 => {
                for _ in 0..1 + rng.below(8) {
                    let i = rng.below(hot);
                    saved.push((i, bytes[i]));
                    bytes[i] = rng.next() as u8;
                }
            }
            // A 16-bit word set to an extreme value.
            2 => {
                let i = rng.below(hot - 1);
                let v: [u8; 2] =
                    [[0, 0], [0xff, 0xff], [0xff, 0x7f], [0, 0x80], [1, 0]][rng.below(5)];
                for (j, b) in v.into_iter().enumerate() {
                    saved.push((i + j, bytes[i + j]));
                    bytes[i + j] = b;
                }
            }
            // Bytes anywhere, data included.
            3 => {
                for _ in 0..1 + rng.below(32) {
                    let i = rng.below(len);
                    saved.push((i, bytes[i]));
                    bytes[i] = rng.next() as u8;
                }
            }
            // Truncation, plus a flip.
            _ => {
                cut = rng.below(len + 1);
                let i = rng.below(hot);
                saved.push((i, bytes[i]));
                bytes[i] ^= 1 << rng.below(8);
            }
        }
        let t0 = Instant::now();
        let input = &bytes[..cut];
        let result = std::panic::catch_unwind(|| C3dFile::from_bytes(input));
        let dt = t0.elapsed();
        slowest = slowest.max(dt);
        let what = format!("case {case} ({name}, cut {cut}, changed {saved:?})");
        match result {
            Err(_) => failures.push(format!("{what}: panicked")),
            Ok(Ok(f)) => {
                ok += 1;
                if let Err(e) = f.markers.check() {
                    failures.push(format!("{what}: inconsistent result: {e}"));
                }
                if f.residuals.len() != f.frames() * f.markers.markers() {
                    failures.push(format!("{what}: residuals length"));
                }
                for w in &f.warnings {
                    if let Err(e) = check_message(w) {
                        failures.push(format!("{what}: warning: {e}"));
                    }
                }
            }
            Ok(Err(e)) => {
                errors += 1;
                if let Err(m) = check_message(&e.to_string()) {
                    failures.push(format!("{what}: {m}"));
                }
            }
        }
        if dt > Duration::from_secs(2) {
            failures.push(format!("{what}: took {dt:?}"));
        }
        for (i, b) in saved.into_iter().rev() {
            bytes[i] = b;
        }
    }
    let total = started.elapsed();
    println!(
        "fuzz_c3d_reader_mutations: {cases} cases in {:.1} s ({:.1} µs each, slowest {:.1} ms): \
         {ok} read, {errors} errors, {} failures",
        total.as_secs_f64(),
        1e6 * total.as_secs_f64() / cases.max(1) as f64,
        slowest.as_secs_f64() * 1e3,
        failures.len()
    );
    assert!(
        failures.is_empty(),
        "{} failures, first: {}",
        failures.len(),
        failures[..failures.len().min(5)].join("\n")
    );
}
