//! OpenSim `.mot` / `.sto` tables (e.g. inverse-kinematics coordinates over time).
//!
//! Layout: a free-form header of `key=value` and text lines ended by a line `endheader`, then
//! a line of column names (tab separated; whitespace when the line has no tab), the first of
//! which must be `time`, then one row of numbers per instant. Recognised header keys:
//! `inDegrees=yes|no` (absent means `no`), and `nRows` / `nColumns` (when present, the table
//! must match them; `nColumns` counts the time column). `nan` / `NaN` values are kept as `NaN`.

use super::{read_file_text, IoError, Location};
use std::path::Path;

/// A table of generalised coordinates (joint angles and translations) over time.
#[derive(Debug, Clone, PartialEq)]
pub struct JointAngleTable {
    /// Column names without the time column, e.g. `pelvis_tilt`, `knee_angle_r`.
    pub columns: Vec<String>,
    /// Time of each row in seconds.
    pub time: Vec<f64>,
    /// Values, `rows × columns`, row-major: row `r`, column `c` is `values[r * columns.len() + c]`.
    pub values: Vec<f64>,
    /// Whether rotational values are in degrees (`inDegrees=yes`). Translations are in metres
    /// either way.
    pub in_degrees: bool,
}

impl JointAngleTable {
    /// Number of rows (time instants).
    pub fn rows(&self) -> usize {
        self.time.len()
    }

    /// Index of the column named `name`, if present (not counting time).
    pub fn column_index(&self, name: &str) -> Option<usize> {
        self.columns.iter().position(|c| c == name)
    }

    /// The values of column `name` over all rows, in the table's units; `time` gives the time
    /// column. `None` when there is no such column.
    pub fn column(&self, name: &str) -> Option<Vec<f64>> {
        if name == "time" && self.column_index(name).is_none() {
            return Some(self.time.clone());
        }
        let c = self.column_index(name)?;
        let n = self.columns.len();
        Some(self.values.chunks_exact(n).map(|row| row[c]).collect())
    }

    /// Row `r` (one value per column), or `None` when out of range.
    pub fn row(&self, r: usize) -> Option<&[f64]> {
        let n = self.columns.len();
        let start = r.checked_mul(n)?;
        self.values.get(start..start.checked_add(n)?)
    }

    /// The table with angles in radians.
    ///
    /// The file does not say which columns are angles; this converts every column except
    /// translations, recognised by name: `tx`, `ty`, `tz` or a name ending in `_tx`, `_ty`, `_tz`
    /// (OpenSim's convention, e.g. `pelvis_tx`). Use [`Self::to_radians_where`] for any other
    /// model. A table already in radians is returned unchanged.
    pub fn to_radians(&self) -> JointAngleTable {
        self.to_radians_where(|name| !is_translation(name))
    }

    /// The table with the columns for which `is_angle(name)` holds converted from degrees to
    /// radians (only when `in_degrees`; otherwise an unchanged copy). The result has
    /// `in_degrees == false`.
    pub fn to_radians_where(&self, is_angle: impl Fn(&str) -> bool) -> JointAngleTable {
        let mut t = self.clone();
        if !self.in_degrees {
            return t;
        }
        let angle: Vec<bool> = self.columns.iter().map(|c| is_angle(c)).collect();
        let n = self.columns.len();
        if n > 0 {
            for row in t.values.chunks_exact_mut(n) {
                for (v, a) in row.iter_mut().zip(&angle) {
                    if *a {
                        *v = v.to_radians();
                    }
                }
            }
        }
        t.in_degrees = false;
        t
    }
}

/// Whether an OpenSim coordinate name denotes a translation (`tx`/`ty`/`tz`, `*_tx`/`_ty`/`_tz`).
pub fn is_translation(name: &str) -> bool {
    let n = name.to_ascii_lowercase();
    matches!(n.as_str(), "tx" | "ty" | "tz")
        || n.ends_with("_tx")
        || n.ends_with("_ty")
        || n.ends_with("_tz")
}

/// Reads an OpenSim `.mot` or `.sto` file.
pub fn read_mot(path: impl AsRef<Path>) -> Result<JointAngleTable, IoError> {
    let path = path.as_ref();
    let text = read_file_text(path)?;
    read_mot_str(&text).map_err(|e| e.in_file(path))
}

fn err_line(line: usize, problem: String) -> IoError {
    IoError::new(problem).at(Location::Line(line))
}

/// Reads `.mot` / `.sto` text held in memory (see [`read_mot`]).
pub fn read_mot_str(text: &str) -> Result<JointAngleTable, IoError> {
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let mut lines = text.lines().enumerate().map(|(i, l)| (i + 1, l));
    let mut in_degrees = None;
    let mut n_rows: Option<(usize, usize)> = None;
    let mut n_cols: Option<(usize, usize)> = None;
    let mut ended = false;
    for (n, line) in lines.by_ref() {
        let l = line.trim();
        if l.eq_ignore_ascii_case("endheader") {
            ended = true;
            break;
        }
        let Some((key, value)) = l.split_once('=') else {
            continue;
        };
        let (key, value) = (key.trim(), value.trim());
        let whole = |v: &str| {
            v.parse::<usize>()
                .map_err(|_| err_line(n, format!("`{key}={v}` is not a whole number")))
        };
        if key.eq_ignore_ascii_case("inDegrees") {
            in_degrees = Some(match value.to_ascii_lowercase().as_str() {
                "yes" | "true" => true,
                "no" | "false" => false,
                _ => {
                    return Err(err_line(
                        n,
                        format!("`inDegrees={value}`: expected yes or no"),
                    ))
                }
            });
        } else if key.eq_ignore_ascii_case("nRows") {
            n_rows = Some((whole(value)?, n));
        } else if key.eq_ignore_ascii_case("nColumns") {
            n_cols = Some((whole(value)?, n));
        }
    }
    if !ended {
        return Err(IoError::new(
            "not an OpenSim .mot/.sto file: no `endheader` line",
        ));
    }
    let (hn, header) = lines
        .by_ref()
        .find(|(_, l)| !l.trim().is_empty())
        .ok_or_else(|| {
            IoError::new("truncated .mot/.sto file: no column names after `endheader`")
        })?;
    let split = |l: &str| -> Vec<String> {
        if l.contains('\t') {
            l.split('\t')
                .map(|s| s.trim().to_string())
                .filter(|s| !s.is_empty())
                .collect()
        } else {
            l.split_whitespace().map(str::to_string).collect()
        }
    };
    let mut names = split(header);
    if names.first().map(|s| s.eq_ignore_ascii_case("time")) != Some(true) {
        return Err(err_line(
            hn,
            format!(
                "the first column is {:?}, expected `time`",
                names.first().map_or("", |s| s)
            ),
        ));
    }
    names.remove(0);
    let width = names.len() + 1;
    if let Some((c, cn)) = n_cols {
        if c != width {
            return Err(err_line(
                cn,
                format!("header says nColumns={c} but line {hn} names {width} columns (with time)"),
            ));
        }
    }
    let mut time = Vec::new();
    let mut values = Vec::new();
    let mut last_line = hn;
    for (n, line) in lines {
        if line.trim().is_empty() {
            continue;
        }
        last_line = n;
        let mut count = 0;
        for (i, field) in line.split_whitespace().enumerate() {
            if i >= width {
                return Err(err_line(
                    n,
                    format!("row has more than the {width} values of the column header"),
                ));
            }
            let v: f64 = field.parse().map_err(|_| {
                let col = if i == 0 { "time" } else { &names[i - 1] };
                err_line(
                    n,
                    format!("value {field:?} in column {col} is not a number"),
                )
            })?;
            if i == 0 {
                time.push(v);
            } else {
                values.push(v);
            }
            count += 1;
        }
        if count < width {
            return Err(err_line(
                n,
                format!("row has {count} values, expected {width}"),
            ));
        }
    }
    if let Some((r, rn)) = n_rows {
        if r != time.len() {
            return Err(err_line(
                if time.len() < r { last_line } else { rn },
                format!(
                    "header says nRows={r} (line {rn}) but the table has {} rows",
                    time.len()
                ),
            ));
        }
    }
    Ok(JointAngleTable {
        columns: names,
        time,
        values,
        in_degrees: in_degrees.unwrap_or(false),
    })
}

/// Writes a table as an OpenSim `.mot` file (header as OpenSim writes it: the table name,
/// `version=1`, `nRows`, `nColumns` with time, `inDegrees`, `endheader`; tab-separated columns).
///
/// Numbers are written in Rust's shortest round-trip form, so [`read_mot`] gives back exactly
/// the same table. Column names must be non-empty and free of whitespace.
pub fn write_mot(table: &JointAngleTable, path: impl AsRef<Path>) -> Result<(), IoError> {
    let path = path.as_ref();
    let text = write_mot_string(table).map_err(|e| e.in_file(path))?;
    std::fs::write(path, text).map_err(|e| IoError::from_io(path, "write the file", e))
}

/// The text [`write_mot`] writes.
pub fn write_mot_string(table: &JointAngleTable) -> Result<String, IoError> {
    use std::fmt::Write;
    let n = table.columns.len();
    if table.values.len() != n * table.time.len() {
        return Err(IoError::new(format!(
            "a .mot table of {} rows and {n} columns needs {} values, has {}",
            table.time.len(),
            n * table.time.len(),
            table.values.len()
        )));
    }
    for c in &table.columns {
        if c.is_empty() || c.chars().any(char::is_whitespace) || c == "time" {
            return Err(IoError::new(format!(
                "cannot write column name {c:?} to .mot (empty, `time`, or has whitespace)"
            )));
        }
    }
    let mut s = String::with_capacity(256 + table.values.len() * 12);
    let _ = writeln!(
        s,
        "Coordinates\nversion=1\nnRows={}\nnColumns={}",
        table.rows(),
        n + 1
    );
    let _ = writeln!(
        s,
        "inDegrees={}\n\nUnits are S.I. units (second, meters, Newtons, ...)\n{}\n\nendheader",
        if table.in_degrees { "yes" } else { "no" },
        if table.in_degrees {
            "Angles are in degrees."
        } else {
            "Angles are in radians."
        }
    );
    s.push_str("time");
    for c in &table.columns {
        let _ = write!(s, "\t{c}");
    }
    s.push('\n');
    for (r, t) in table.time.iter().enumerate() {
        let _ = write!(s, "{t:?}");
        for v in &table.values[r * n..(r + 1) * n] {
            if v.is_finite() {
                let _ = write!(s, "\t{v:?}");
            } else {
                s.push_str("\tnan");
            }
        }
        s.push('\n');
    }
    Ok(s)
}

#[cfg(test)]
mod write_tests {
    use super::*;

    #[test]
    fn written_tables_read_back_and_bad_tables_are_refused() {
        let t = JointAngleTable {
            columns: vec!["knee_angle_r".into(), "pelvis_tx".into()],
            time: vec![0.0, 1.0 / 60.0],
            values: vec![-12.345678901234567, 0.1, f64::NAN, 1e-9],
            in_degrees: true,
        };
        let back = read_mot_str(&write_mot_string(&t).unwrap()).unwrap();
        assert_eq!(back.columns, t.columns);
        assert_eq!(back.time, t.time);
        assert_eq!(back.values[0], t.values[0]);
        assert!(back.values[2].is_nan());
        let mut bad = t.clone();
        bad.columns[0] = "knee angle".into();
        assert!(write_mot_string(&bad).is_err());
        bad = t.clone();
        bad.values.pop();
        assert!(write_mot_string(&bad).is_err());
    }
}
