//! OpenSim TRC marker files (tab-separated text).
//!
//! Layout, as OpenSim writes it:
//!
//! ```text
//! PathFileType  4  (X/Y/Z)  walk.trc
//! DataRate  CameraRate  NumFrames  NumMarkers  Units  OrigDataRate  OrigDataStartFrame  OrigNumFrames
//! 60.00     60.00       151        41          mm     60.00         1                   151
//! Frame#  Time  R.ASIS        L.ASIS        …
//!               X1  Y1  Z1    X2  Y2  Z2    …
//! (blank line)
//! 1       0.000 617.2 1055.3 170.8 …
//! ```
//!
//! Reading: the header keys on line 2 are matched to the values on line 3 by position;
//! `DataRate` (or `CameraRate` when `DataRate` is absent), `NumFrames`, `NumMarkers` and `Units`
//! (`mm`, `cm`, `m`, `in`) are required. Marker names are the non-empty fields after `Time` on
//! line 4 and must number `NumMarkers`. Line 5 (axis names) is skipped, as are blank lines.
//! Each data row holds the frame number, the time and three values per marker; an empty field
//! means occluded (the whole marker becomes `NaN` at that frame), extra empty fields at the end
//! of a row (trailing tabs) are ignored. A row with fewer fields, a field that is not a number,
//! or a number of rows other than `NumFrames` is an error. The time column is checked to be a
//! number but not used: frame `k` is at `k / DataRate`, since OpenSim rounds the time column
//! (to 0.001 s in the shipped files). A `(0, 0, 0)` marker is kept as a position; see
//! [`MarkerTrajectory::occlude_exact_zeros`].

use super::{read_file_text, unit_to_metres, IoError, Location, MarkerTrajectory};
use std::collections::HashMap;
use std::path::Path;

/// Reads an OpenSim TRC file as a marker trajectory in metres.
pub fn read_trc(path: impl AsRef<Path>) -> Result<MarkerTrajectory, IoError> {
    let path = path.as_ref();
    let text = read_file_text(path)?;
    read_trc_str(&text).map_err(|e| e.in_file(path))
}

fn err_line(line: usize, problem: String) -> IoError {
    IoError::new(problem).at(Location::Line(line))
}

fn split_fields(line: &str) -> Vec<&str> {
    if line.contains('\t') {
        line.split('\t').map(str::trim).collect()
    } else {
        line.split_whitespace().collect()
    }
}

/// Reads TRC text held in memory (see [`read_trc`]).
pub fn read_trc_str(text: &str) -> Result<MarkerTrajectory, IoError> {
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let mut lines = text.lines().enumerate().map(|(i, l)| (i + 1, l));
    let mut seen = 0;
    let mut next_header = |what: &str| match lines.next() {
        Some(line) => {
            seen += 1;
            Ok(line)
        }
        None => Err(err_line(
            seen + 1,
            format!("truncated TRC header: the file ends before the {what} line"),
        )),
    };

    let (n1, first) = next_header("PathFileType")?;
    if !first.trim_start().starts_with("PathFileType") {
        return Err(err_line(
            n1,
            "not a TRC file: the first line does not start with `PathFileType`".into(),
        ));
    }
    let (_, keys_line) = next_header("header-names")?;
    let (n3, values_line) = next_header("header-values")?;
    let (n4, names_line) = next_header("marker-names")?;
    let (_, _axes_line) = next_header("X1 Y1 Z1")?;

    let keys = split_fields(keys_line);
    let values = split_fields(values_line);
    let header: HashMap<&str, &str> = keys.iter().copied().zip(values.iter().copied()).collect();
    let get = |key: &str| header.get(key).copied().filter(|v| !v.is_empty());
    let need = |key: &str| {
        get(key).ok_or_else(|| err_line(n3, format!("TRC header has no value for `{key}`")))
    };

    let rate_text = get("DataRate")
        .or_else(|| get("CameraRate"))
        .ok_or_else(|| {
            err_line(
                n3,
                "TRC header has no value for `DataRate` (nor `CameraRate`)".into(),
            )
        })?;
    let rate: f64 = rate_text
        .parse()
        .ok()
        .filter(|r: &f64| r.is_finite() && *r > 0.0)
        .ok_or_else(|| {
            err_line(
                n3,
                format!("TRC DataRate {rate_text:?} is not a positive number"),
            )
        })?;
    let frames_text = need("NumFrames")?;
    let frames: usize = frames_text.parse().map_err(|_| {
        err_line(
            n3,
            format!("TRC NumFrames {frames_text:?} is not a whole number"),
        )
    })?;
    let markers_text = need("NumMarkers")?;
    let markers: usize = markers_text.parse().map_err(|_| {
        err_line(
            n3,
            format!("TRC NumMarkers {markers_text:?} is not a whole number"),
        )
    })?;
    let units_text = need("Units")?;
    let unit = unit_to_metres(units_text).ok_or_else(|| {
        err_line(
            n3,
            format!("unsupported TRC Units {units_text:?} (expected mm, cm, m or in)"),
        )
    })?;

    let name_fields = split_fields(names_line);
    if name_fields.len() < 2 {
        return Err(err_line(
            n4,
            "TRC marker-name line must start with `Frame#` and `Time`".into(),
        ));
    }
    let labels: Vec<String> = name_fields[2..]
        .iter()
        .filter(|s| !s.is_empty())
        .map(|s| s.to_string())
        .collect();
    if labels.len() != markers {
        return Err(err_line(
            n4,
            format!(
                "TRC header says NumMarkers = {markers} but line {n4} names {} markers",
                labels.len()
            ),
        ));
    }

    let width = 2 + 3 * markers;
    // Guard the allocation against an absurd NumFrames: a row needs at least `width` bytes.
    let mut xyz = Vec::with_capacity(frames.min(text.len() / width.max(1) + 1) * 3 * markers);
    let mut rows = 0usize;
    let mut last_line = n4;
    for (n, line) in lines {
        if line.trim().is_empty() {
            continue;
        }
        last_line = n;
        if rows == frames {
            return Err(err_line(
                n,
                format!("TRC file has more data rows than NumFrames = {frames}"),
            ));
        }
        let f = split_fields(line);
        if f.len() < width {
            return Err(err_line(
                n,
                format!("TRC row has {} fields, expected {width} (frame, time, 3 × {markers} coordinates)", f.len()),
            ));
        }
        if let Some(extra) = f[width..].iter().find(|s| !s.is_empty()) {
            return Err(err_line(
                n,
                format!("TRC row has a value {extra:?} past the last marker's Z"),
            ));
        }
        for (col, what) in [(0, "frame number"), (1, "time")] {
            if f[col].parse::<f64>().is_err() {
                return Err(err_line(
                    n,
                    format!("TRC {what} {:?} is not a number", f[col]),
                ));
            }
        }
        for (i, label) in labels.iter().enumerate() {
            let mut p = [0.0; 3];
            for (a, v) in p.iter_mut().enumerate() {
                let s = f[2 + 3 * i + a];
                *v = if s.is_empty() {
                    f64::NAN
                } else {
                    s.parse::<f64>().map_err(|_| {
                        err_line(
                            n,
                            format!(
                                "TRC value {s:?} for marker {label} {} is not a number",
                                ["X", "Y", "Z"][a]
                            ),
                        )
                    })?
                };
            }
            if p.iter().all(|v| v.is_finite()) {
                xyz.extend(p.iter().map(|v| v * unit));
            } else {
                xyz.extend_from_slice(&[f64::NAN; 3]);
            }
        }
        rows += 1;
    }
    if rows < frames {
        return Err(err_line(
            last_line,
            format!(
                "truncated TRC file: NumFrames = {frames} but the file ends after {rows} data rows"
            ),
        ));
    }
    MarkerTrajectory::new(labels, rate, frames, xyz)
}

/// Writes a marker trajectory as an OpenSim TRC file in millimetres (`NaN` → empty fields).
///
/// Values are written with 6 decimals in mm, so a round trip through [`read_trc`] reproduces
/// positions to 1e-9 m. Labels must be non-empty and free of tabs and line breaks.
pub fn write_trc(traj: &MarkerTrajectory, path: impl AsRef<Path>) -> Result<(), IoError> {
    let path = path.as_ref();
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let text = format_trc(traj, &name).map_err(|e| e.in_file(path))?;
    std::fs::write(path, text).map_err(|e| IoError::from_io(path, "write the file", e))
}

/// Writes the side file of a gap-filled TRC ([`MarkerTrajectory::gap_filled`]): CSV with
/// `frame,time` and one column per marker, `1` where the sample was filled (predicted), `0`
/// where it was measured (or occluded in both).
pub fn write_fill_flags(
    traj: &MarkerTrajectory,
    filled: &[bool],
    path: impl AsRef<Path>,
) -> Result<(), IoError> {
    use std::fmt::Write;
    let path = path.as_ref();
    let m = traj.labels.len();
    if filled.len() != traj.frames * m {
        return Err(IoError::new(format!(
            "{} fill flags for {} frames × {m} markers",
            filled.len(),
            traj.frames
        ))
        .in_file(path));
    }
    let mut s = String::from("frame,time");
    for l in &traj.labels {
        let _ = write!(s, ",{}", l.replace(',', "_"));
    }
    s.push('\n');
    for k in 0..traj.frames {
        let _ = write!(s, "{},{:.6}", k + 1, traj.time(k));
        for f in &filled[k * m..(k + 1) * m] {
            s.push_str(if *f { ",1" } else { ",0" });
        }
        s.push('\n');
    }
    std::fs::write(path, s).map_err(|e| IoError::from_io(path, "write the file", e))
}

/// The TRC text [`write_trc`] would write (with `trajectory.trc` as the file name on line 1).
pub fn write_trc_string(traj: &MarkerTrajectory) -> Result<String, IoError> {
    format_trc(traj, "trajectory.trc")
}

fn format_trc(traj: &MarkerTrajectory, file_name: &str) -> Result<String, IoError> {
    use std::fmt::Write;
    traj.check()?;
    for l in &traj.labels {
        if l.trim().is_empty() || l.contains(['\t', '\n', '\r']) || l.trim() != l {
            return Err(IoError::new(format!("cannot write marker label {l:?} to TRC (empty, padded, or has a tab or line break)")));
        }
    }
    let m = traj.labels.len();
    let mut s = String::with_capacity(64 + traj.frames * (16 + m * 36));
    let r = traj.rate;
    let n = traj.frames;
    // `write!` to a String cannot fail.
    let _ = writeln!(s, "PathFileType\t4\t(X/Y/Z)\t{file_name}");
    let _ = writeln!(s, "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\tOrigDataStartFrame\tOrigNumFrames");
    let _ = writeln!(s, "{r}\t{r}\t{n}\t{m}\tmm\t{r}\t1\t{n}");
    s.push_str("Frame#\tTime");
    for l in &traj.labels {
        let _ = write!(s, "\t{l}\t\t");
    }
    s.push_str("\n\t");
    for i in 1..=m {
        let _ = write!(s, "\tX{i}\tY{i}\tZ{i}");
    }
    s.push_str("\n\n");
    for k in 0..n {
        let _ = write!(s, "{}\t{:.6}", k + 1, traj.time(k));
        for p in traj.frame(k).chunks_exact(3) {
            if p.iter().all(|v| v.is_finite()) {
                for v in p {
                    let _ = write!(s, "\t{:.6}", v * 1000.0);
                }
            } else {
                s.push_str("\t\t\t");
            }
        }
        s.push('\n');
    }
    Ok(s)
}
