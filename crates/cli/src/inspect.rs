//! `lgekf inspect FILE…`: what a C3D or TRC recording holds, before choosing a model and
//! mapping: labels grouped by subject prefix (`Subject:LASI`) with the built-in marker set they
//! match best, rate, frames, duration, units, occlusion per marker, analog channels, force plates
//! and the reader's warnings. `--json` prints one JSON array (an object per file) instead.
//! A file that cannot be read is reported (`"error"` in JSON) and the command exits with an
//! error naming it, after the other files.

use std::path::Path;

use lgekf_io::c3d::{read_c3d_file, C3dFile};
use lgekf_io::{read_trc, MarkerTrajectory};
use serde_json::{json, Value};

use super::stats::fmt;
use super::{CliResult, InspectArgs};

/// A built-in marker set a recording can be matched against.
struct Preset {
    spec: &'static str,
    what: &'static str,
    names: Vec<String>,
}

fn presets() -> Vec<Preset> {
    super::markerset::PRESETS
        .iter()
        .map(|p| Preset {
            spec: p.spec,
            what: p.what,
            names: (p.layout)().markers.into_iter().map(|m| m.name).collect(),
        })
        .collect()
}

/// What the command reports of one readable file.
struct Info {
    format: &'static str,
    /// Labels as stored (with subject prefixes).
    raw_labels: Vec<String>,
    traj: MarkerTrajectory,
    units: String,
    c3d: Option<C3dFile>,
}

fn read(path: &Path) -> CliResult<Info> {
    let lower = path.to_string_lossy().to_ascii_lowercase();
    if lower.ends_with(".c3d") {
        let mut f = read_c3d_file(path)?;
        let traj = std::mem::replace(
            &mut f.markers,
            MarkerTrajectory {
                labels: Vec::new(),
                rate: 1.0,
                frames: 0,
                xyz: Vec::new(),
            },
        );
        Ok(Info {
            format: "C3D",
            raw_labels: f.raw_labels.clone(),
            traj,
            units: f.units.clone(),
            c3d: Some(f),
        })
    } else if lower.ends_with(".trc") {
        let traj = read_trc(path)?;
        Ok(Info {
            format: "TRC",
            raw_labels: traj.labels.clone(),
            units: trc_units(path).unwrap_or_else(|| "?".into()),
            traj,
            c3d: None,
        })
    } else {
        Err(format!(
            "cannot tell the format of {}: expected .c3d or .trc",
            path.display()
        )
        .into())
    }
}

/// The `Units` entry of a TRC header (line 2 keys, line 3 values), as stored.
fn trc_units(path: &Path) -> Option<String> {
    let text = std::fs::read(path).ok()?;
    let text = String::from_utf8_lossy(&text);
    let mut lines = text.lines().skip(1);
    let (keys, values) = (lines.next()?, lines.next()?);
    let i = keys
        .split('\t')
        .position(|k| k.trim().eq_ignore_ascii_case("units"))?;
    values.split('\t').nth(i).map(|v| v.trim().to_string())
}

/// Subject prefix of a label (`Subject` of `Subject:LASI`), `""` when none.
fn prefix(label: &str) -> &str {
    label.rfind(':').map_or("", |i| label[..i].trim())
}

/// Labels grouped by subject prefix, in order of first appearance.
fn groups(raw: &[String]) -> Vec<(String, Vec<String>)> {
    let mut out: Vec<(String, Vec<String>)> = Vec::new();
    for l in raw {
        let p = prefix(l).to_string();
        let bare = l[l.rfind(':').map_or(0, |i| i + 1)..].trim().to_string();
        match out.iter_mut().find(|g| g.0 == p) {
            Some(g) => g.1.push(bare),
            None => out.push((p, vec![bare])),
        }
    }
    out
}

/// The built-in set with the most labels found (at least half of the set), with the count.
fn best_preset<'p>(labels: &[String], presets: &'p [Preset]) -> Option<(&'p Preset, usize)> {
    presets
        .iter()
        .map(|p| {
            let n = p
                .names
                .iter()
                .filter(|m| labels.iter().any(|l| l.eq_ignore_ascii_case(m)))
                .count();
            (p, n)
        })
        .filter(|(p, n)| 2 * n >= p.names.len())
        .max_by_key(|(_, n)| *n)
}

/// Occluded fraction of each marker over the frames.
fn occlusion(t: &MarkerTrajectory) -> Vec<f64> {
    (0..t.markers())
        .map(|i| {
            let hidden = (0..t.frames).filter(|&k| !t.is_visible(k, i)).count();
            hidden as f64 / t.frames.max(1) as f64
        })
        .collect()
}

fn to_json(path: &Path, info: &Info, presets: &[Preset]) -> Value {
    let t = &info.traj;
    let occ = occlusion(t);
    let preset = best_preset(&t.labels, presets);
    let groups: Vec<Value> = groups(&info.raw_labels)
        .into_iter()
        .map(|(p, l)| json!({ "prefix": p, "labels": l }))
        .collect();
    let markers: Vec<Value> = t
        .labels
        .iter()
        .zip(&info.raw_labels)
        .zip(&occ)
        .map(|((l, r), o)| json!({ "label": l, "raw_label": r, "occluded_fraction": o }))
        .collect();
    let mut v = json!({
        "file": path.display().to_string(),
        "format": info.format,
        "markers": t.markers(),
        "frames": t.frames,
        "rate_hz": t.rate,
        "duration_s": t.duration(),
        "units": info.units,
        "occluded_fraction": t.occluded_fraction(),
        "preset": preset.map(|(p, n)| json!({
            "model": p.spec, "name": p.what, "found": n, "of": p.names.len()
        })),
        "label_groups": groups,
        "marker_occlusion": markers,
    });
    if let Some(f) = &info.c3d {
        v["processor"] = json!(f.processor.name());
        v["storage"] = json!(if f.float { "REAL" } else { "INT" });
        v["first_frame"] = json!(f.first_frame);
        v["analog"] = json!({
            "rate_hz": f.analog.rate,
            "samples_per_frame": f.analog.samples_per_frame,
            "channels": f.analog.channels.iter().map(|c| json!({
                "label": c.label, "units": c.units, "scale": c.scale, "offset": c.offset,
                "description": c.description,
            })).collect::<Vec<_>>(),
        });
        v["force_plates"] = json!(f
            .force_plates
            .iter()
            .map(|p| json!({
                "type": p.kind, "channels": p.channels, "corners_m": p.corners, "origin_m": p.origin,
            }))
            .collect::<Vec<_>>());
        v["warnings"] = json!(f.warnings);
    } else {
        v["warnings"] = json!([]);
    }
    v
}

/// `words` joined with spaces and wrapped at about 100 columns, each line indented.
fn wrap(words: &[String], indent: &str) -> String {
    let mut out = String::new();
    let mut line = String::from(indent);
    for w in words {
        if line.len() > indent.len() && line.len() + w.len() + 1 > 100 {
            out.push_str(&line);
            out.push('\n');
            line = String::from(indent);
        }
        if line.len() > indent.len() {
            line.push(' ');
        }
        line.push_str(w);
    }
    if line.len() > indent.len() {
        out.push_str(&line);
        out.push('\n');
    }
    out
}

fn to_text(path: &Path, info: &Info, presets: &[Preset]) -> String {
    let t = &info.traj;
    let mut s = format!("== {}\n", path.display());
    let storage = info.c3d.as_ref().map_or(String::new(), |f| {
        format!(
            " ({}, {})",
            f.processor.name(),
            if f.float { "REAL" } else { "INT" }
        )
    });
    s.push_str(&format!(
        "{}{storage}: {} markers, {} frames at {} Hz ({:.2} s), units {}{}\n",
        info.format,
        t.markers(),
        t.frames,
        t.rate,
        t.duration(),
        info.units,
        info.c3d.as_ref().map_or(String::new(), |f| format!(
            ", first frame {}",
            f.first_frame
        ))
    ));
    match best_preset(&t.labels, presets) {
        Some((p, n)) => {
            let missing: Vec<String> = p
                .names
                .iter()
                .filter(|m| !t.labels.iter().any(|l| l.eq_ignore_ascii_case(m)))
                .cloned()
                .collect();
            s.push_str(&format!(
                "marker set: {} (--model {}): {n} of its {} markers found{}\n",
                p.what,
                p.spec,
                p.names.len(),
                if missing.is_empty() {
                    String::new()
                } else {
                    format!("; missing {}", missing.join(" "))
                }
            ));
            let extra: Vec<String> = t
                .labels
                .iter()
                .filter(|l| !p.names.iter().any(|m| m.eq_ignore_ascii_case(l)))
                .cloned()
                .collect();
            if !extra.is_empty() {
                s.push_str(&format!("  labels not in the set: {}\n", extra.join(" ")));
            }
        }
        None => s.push_str("marker set: none of the built-in sets (give a layout with --layout)\n"),
    }
    s.push_str("labels:\n");
    for (p, labels) in groups(&info.raw_labels) {
        let head = if p.is_empty() {
            "(no prefix)".to_string()
        } else {
            format!("{p}:")
        };
        s.push_str(&format!("  {head} {} labels\n", labels.len()));
        s.push_str(&wrap(&labels, "    "));
    }
    let occ = occlusion(t);
    s.push_str(&format!(
        "occlusion: {:.1} % of samples; per marker (% of frames):\n",
        100.0 * t.occluded_fraction()
    ));
    let per: Vec<String> = t
        .labels
        .iter()
        .zip(&occ)
        .map(|(l, o)| format!("{l} {}", fmt(100.0 * o, 1)))
        .collect();
    s.push_str(&wrap(&per, "  "));
    if let Some(f) = &info.c3d {
        let a = &f.analog;
        if a.channels.is_empty() {
            s.push_str("analog: none\n");
        } else {
            s.push_str(&format!(
                "analog: {} channels at {} Hz ({} samples per frame):\n",
                a.channels.len(),
                a.rate,
                a.samples_per_frame
            ));
            let ch: Vec<String> = a
                .channels
                .iter()
                .map(|c| {
                    if c.units.is_empty() {
                        c.label.clone()
                    } else {
                        format!("{} ({})", c.label, c.units)
                    }
                })
                .collect();
            s.push_str(&wrap(&ch, "  "));
        }
        if f.force_plates.is_empty() {
            s.push_str("force plates: none\n");
        } else {
            s.push_str(&format!("force plates: {}\n", f.force_plates.len()));
            for (i, p) in f.force_plates.iter().enumerate() {
                let centre = if p.corners.len() == 4 {
                    let c: Vec<String> = (0..3)
                        .map(|j| fmt(p.corners.iter().map(|c| c[j]).sum::<f64>() / 4.0, 3))
                        .collect();
                    format!(", centre ({}) m", c.join(", "))
                } else {
                    String::new()
                };
                let ch: Vec<String> = p.channels.iter().map(|c| c.to_string()).collect();
                s.push_str(&format!(
                    "  #{}: type {}, analog channels {}{centre}\n",
                    i + 1,
                    p.kind,
                    ch.join(" ")
                ));
            }
        }
        if !f.warnings.is_empty() {
            s.push_str(&format!("warnings ({}):\n", f.warnings.len()));
            for w in &f.warnings {
                s.push_str(&format!("  - {w}\n"));
            }
        }
    }
    s
}

/// Inspects every file; an error at the end names those that could not be read.
pub fn run(a: &InspectArgs) -> CliResult<()> {
    let presets = presets();
    let mut failed = Vec::new();
    let mut all = Vec::new();
    for path in &a.files {
        match read(path) {
            Ok(info) => {
                if a.json {
                    all.push(to_json(path, &info, &presets));
                } else {
                    out!("{}", to_text(path, &info, &presets));
                }
            }
            Err(e) => {
                let msg = e.to_string();
                if a.json {
                    all.push(json!({ "file": path.display().to_string(), "error": msg }));
                } else {
                    outln!("== {}\nerror: {msg}", path.display());
                }
                failed.push(path.display().to_string());
            }
        }
    }
    if a.json {
        outln!("{}", serde_json::to_string_pretty(&Value::Array(all))?);
    }
    if failed.is_empty() {
        Ok(())
    } else {
        Err(format!(
            "{} of {} files could not be read: {}",
            failed.len(),
            a.files.len(),
            failed.join(", ")
        )
        .into())
    }
}
