//! `lgekf track` over many recordings: `--markers` names several files and/or folders (every
//! `.c3d` and `.trc` in a folder, not recursive, sorted; `--batch` makes one file a batch too).
//! The model is loaded once; the trials run in parallel on `--jobs` threads (rayon; default: all
//! cores), each into `OUT/<trial>/` with the files of a single `track` run and its printed report
//! as `track.log`. One table, printed and written as `OUT/batch_summary.csv`, gives per trial:
//! frames, residual (mean, median, 95th percentile, max), occlusion, gate rejections and
//! frames with lagging markers used past the gate, and re-initialisations (`reinit_auto`: the
//! filter's own, when it was lost; `reinit_after_filter_error`: a restart after a failed call). Trials that fail are listed with their error,
//! the others still run; the command then exits with an error naming them.
//!
//! The wall time is printed beside the sum of the trials' own times: their ratio is the speed-up
//! over running the same trials one after another (`--jobs 1`).

use std::collections::HashSet;
use std::path::{Path, PathBuf};
use std::time::Instant;

use rayon::prelude::*;

use super::stats::{fmt, table};
use super::track::{trial, Log, Setup, TrialSummary};
use super::{create_dir, CliResult, TrackArgs};

/// The recordings named by `--markers`: files as given, folders expanded to their `.c3d` and
/// `.trc` files (sorted); duplicates dropped.
pub fn expand_inputs(items: &[PathBuf]) -> CliResult<Vec<PathBuf>> {
    let mut out = Vec::new();
    for item in items {
        if item.is_dir() {
            let rd = std::fs::read_dir(item)
                .map_err(|e| format!("cannot list the folder {}: {e}", item.display()))?;
            let mut found: Vec<PathBuf> = rd
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| p.is_file() && is_recording(p))
                .collect();
            found.sort();
            if found.is_empty() {
                return Err(
                    format!("the folder {} holds no .c3d or .trc file", item.display()).into(),
                );
            }
            out.extend(found);
        } else {
            out.push(item.clone());
        }
    }
    let mut seen = HashSet::new();
    out.retain(|p| seen.insert(p.clone()));
    Ok(out)
}

fn is_recording(p: &Path) -> bool {
    p.extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| e.eq_ignore_ascii_case("c3d") || e.eq_ignore_ascii_case("trc"))
}

/// Output folder names: the file stems, made unique with `-2`, `-3`, ….
fn trial_names(inputs: &[PathBuf]) -> Vec<String> {
    let mut used = HashSet::new();
    inputs
        .iter()
        .map(|p| {
            let stem = p
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_else(|| "trial".into());
            let mut name = stem.clone();
            let mut k = 1;
            while !used.insert(name.to_ascii_lowercase()) {
                k += 1;
                name = format!("{stem}-{k}");
            }
            name
        })
        .collect()
}

/// One row of the batch table: the trial, its time, and its figures or its error.
struct Row {
    name: String,
    file: PathBuf,
    seconds: f64,
    result: Result<TrialSummary, String>,
}

const COLUMNS: [&str; 23] = [
    "trial",
    "file",
    "status",
    "frames",
    "tracked",
    "first_tracked_frame",
    "rate_hz",
    "markers_found",
    "markers_model",
    "residual_mean_mm",
    "residual_median_mm",
    "residual_p95_mm",
    "residual_max_mm",
    "occluded_pct",
    "gate_rejected_samples",
    "gate_rejected_pct",
    "gate_suspended_frames",
    "reinit_after_filter_error",
    "reinit_auto",
    "filter_us_per_frame",
    "reader_warnings",
    "seconds",
    "error",
];

fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

impl Row {
    fn fields(&self) -> Vec<String> {
        let mut v = vec![self.name.clone(), self.file.display().to_string()];
        match &self.result {
            Ok(s) => {
                v.push("ok".into());
                v.extend([
                    s.frames.to_string(),
                    s.tracked.to_string(),
                    s.first_frame.to_string(),
                    fmt(s.rate, 3),
                    s.matched.to_string(),
                    s.model_markers.to_string(),
                ]);
                v.extend(s.residual_mm.iter().map(|&r| fmt(r, 2)));
                v.extend([
                    fmt(s.occluded_pct, 2),
                    s.rejected.to_string(),
                    fmt(s.rejected_pct, 3),
                    s.gate_suspended.to_string(),
                    s.reinit_after_error.to_string(),
                    s.reinit_auto.to_string(),
                    fmt(s.us_per_frame, 1),
                    s.warnings.to_string(),
                    fmt(self.seconds, 2),
                    String::new(),
                ]);
            }
            Err(e) => {
                v.push("failed".into());
                v.extend(std::iter::repeat_n(String::new(), 18));
                v.push(fmt(self.seconds, 2));
                v.push(e.clone());
            }
        }
        v
    }
}

/// Runs every trial, writes and prints the table; an error names the failed trials.
pub fn run(a: &TrackArgs) -> CliResult<()> {
    let started = Instant::now();
    let inputs = expand_inputs(&a.markers)?;
    if inputs.is_empty() {
        return Err("no recordings given".into());
    }
    let setup = Setup::new(a)?;
    create_dir(&a.out)?;
    let jobs = match a.jobs {
        Some(0) => return Err("--jobs must be at least 1".into()),
        Some(n) => n,
        None => std::thread::available_parallelism().map_or(1, |n| n.get()),
    };
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(jobs)
        .build()
        .map_err(|e| format!("cannot start {jobs} worker threads: {e}"))?;
    outln!("model: {}", setup.description);
    outln!(
        "batch: {} recordings on {jobs} thread{} into {}/",
        inputs.len(),
        if jobs == 1 { "" } else { "s" },
        a.out.display()
    );
    let names = trial_names(&inputs);
    let done = std::sync::atomic::AtomicUsize::new(0);
    let total = inputs.len();
    let rows: Vec<Row> = pool.install(|| {
        inputs
            .par_iter()
            .zip(names.par_iter())
            .map(|(file, name)| {
                let t0 = Instant::now();
                let mut log = Log::Buffer(String::new());
                let dir = a.out.join(name);
                let result = trial(&setup, file, &dir, &mut log, t0)
                    .map_err(|e| e.to_string().replace('\n', " "));
                // The trial's report, as a single `track` prints it.
                if let (Log::Buffer(text), Ok(())) = (&log, std::fs::create_dir_all(&dir)) {
                    let _ = std::fs::write(dir.join("track.log"), text);
                }
                let seconds = t0.elapsed().as_secs_f64();
                let k = 1 + done.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                match &result {
                    Ok(s) => outln!(
                        "[{k}/{total}] {name}: {} frames, mean residual {} mm ({seconds:.1} s)",
                        s.tracked,
                        fmt(s.residual_mm[0], 1)
                    ),
                    Err(e) => outln!("[{k}/{total}] {name}: FAILED: {e}"),
                }
                Row {
                    name: name.clone(),
                    file: file.clone(),
                    seconds,
                    result,
                }
            })
            .collect()
    });
    let wall = started.elapsed().as_secs_f64();
    let trial_time: f64 = rows.iter().map(|r| r.seconds).sum();

    let mut csv = COLUMNS.join(",");
    csv.push('\n');
    for r in &rows {
        let f: Vec<String> = r.fields().iter().map(|s| csv_field(s)).collect();
        csv.push_str(&f.join(","));
        csv.push('\n');
    }
    let csv_path = a.out.join("batch_summary.csv");
    std::fs::write(&csv_path, csv)
        .map_err(|e| format!("cannot write {}: {e}", csv_path.display()))?;

    let printed: Vec<Vec<String>> = rows
        .iter()
        .map(|r| match &r.result {
            Ok(s) => vec![
                r.name.clone(),
                format!("{}", s.tracked),
                fmt(s.residual_mm[0], 1),
                fmt(s.residual_mm[2], 1),
                fmt(s.occluded_pct, 1),
                fmt(s.rejected_pct, 2),
                s.gate_suspended.to_string(),
                (s.reinit_after_error as u64 + s.reinit_auto).to_string(),
                fmt(r.seconds, 1),
            ],
            Err(_) => {
                let mut v = vec![r.name.clone(), "FAILED".into()];
                v.extend(std::iter::repeat_n("-".to_string(), 6));
                v.push(fmt(r.seconds, 1));
                v
            }
        })
        .collect();
    out!(
        "\n{}",
        table(
            &[
                "trial",
                "frames",
                "mean mm",
                "95th mm",
                "occl %",
                "rejected %",
                "past gate",
                "reinit",
                "s",
            ],
            &printed,
        )
    );
    outln!(
        "wall time {wall:.2} s for {trial_time:.2} s of trial time on {jobs} thread{}: {:.2}× \
         the time of one after another",
        if jobs == 1 { "" } else { "s" },
        trial_time / wall.max(1e-9)
    );
    outln!("wrote {}", csv_path.display());
    let failed: Vec<String> = rows
        .iter()
        .filter_map(|r| {
            let file = r.file.display().to_string();
            r.result.as_ref().err().map(|e| {
                if e.contains(&file) {
                    e.clone()
                } else {
                    format!("{file}: {e}")
                }
            })
        })
        .collect();
    if failed.is_empty() {
        Ok(())
    } else {
        Err(format!(
            "{} of {} trials failed: {}",
            failed.len(),
            rows.len(),
            failed.join("; ")
        )
        .into())
    }
}
