//! Marker sets: the built-in presets, their detection from a recording's labels, `--marker-map`
//! files (label → model marker), and the per-segment report of what a recording's labels cover.

use std::path::Path;

use lgekf_core::model::{builtin, Model, SensorLayout};
use lgekf_io::MarkerTrajectory;

use super::CliResult;

/// A built-in marker set on the built-in skeleton.
pub struct Preset {
    /// The `--model` value that selects it.
    pub spec: &'static str,
    /// What it is, for reports.
    pub what: &'static str,
    /// Its layout (markers and the built-in IMUs).
    pub layout: fn() -> SensorLayout,
}

/// Every built-in marker set, the default (`builtin`, CMU) first.
pub const PRESETS: [Preset; 4] = [
    Preset {
        spec: "builtin:cmu",
        what: "CMU 41-marker set",
        layout: builtin::cmu_layout,
    },
    Preset {
        spec: "builtin:pig",
        what: "Vicon Plug-in Gait full body",
        layout: builtin::pig_layout,
    },
    Preset {
        spec: "builtin:pig-lower",
        what: "Vicon Plug-in Gait lower body",
        layout: builtin::pig_lower_layout,
    },
    Preset {
        spec: "builtin:opensim",
        what: "OpenSim full-body running set",
        layout: builtin::opensim_layout,
    },
];

/// The preset named by `spec` (case-insensitive), if any.
pub fn preset(spec: &str) -> Option<&'static Preset> {
    PRESETS.iter().find(|p| p.spec.eq_ignore_ascii_case(spec))
}

/// The preset most of whose markers `labels` name (case-insensitive): `(preset, found, size)`;
/// on a tie the smaller set (a lower-body trial is not a full-body one with half missing).
pub fn detect(labels: &[String]) -> Option<(&'static Preset, usize, usize)> {
    PRESETS
        .iter()
        .map(|p| {
            let names: Vec<String> = (p.layout)().markers.into_iter().map(|m| m.name).collect();
            let found = names
                .iter()
                .filter(|n| labels.iter().any(|l| l.eq_ignore_ascii_case(n)))
                .count();
            (p, found, names.len())
        })
        .filter(|(_, found, _)| *found > 0)
        .max_by(|a, b| {
            let share = |x: &(&Preset, usize, usize)| x.1 as f64 / x.2 as f64;
            a.1.cmp(&b.1).then(share(a).total_cmp(&share(b)))
        })
}

/// A `--marker-map` file: recording label → model marker, many labels to one marker allowed
/// (the first label of a marker that the recording has is used). Either a JSON object
/// `{"LABEL": "MARKER", …}` or text lines `LABEL MARKER` (also `LABEL,MARKER`, `LABEL = MARKER`;
/// a label may hold spaces, the marker is the last word; `#` starts a comment).
/// Marker weights from an OpenSim IK task set (`.xml`) or lines `MARKER WEIGHT` (`,`, `=` or
/// tabs also separate; `#` starts a comment), as OpenSim task weights.
pub fn read_marker_weights(path: &Path) -> CliResult<lgekf_io::osim::IkTasks> {
    let is_xml = path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("xml"));
    if is_xml {
        return Ok(lgekf_io::osim::read_ik_tasks(path)?);
    }
    let text = std::fs::read_to_string(path)
        .map_err(|e| format!("cannot read marker weights {}: {e}", path.display()))?;
    let mut tasks = lgekf_io::osim::IkTasks::default();
    for (n, line) in text.lines().enumerate() {
        let line = line.split('#').next().unwrap_or("").trim();
        if line.is_empty() {
            continue;
        }
        let bad = || {
            format!(
                "marker weights {} line {}: expected 'MARKER WEIGHT' with a weight >= 0, got \
                 '{line}'",
                path.display(),
                n + 1
            )
        };
        // `MARKER,WEIGHT`, `MARKER = WEIGHT`, `MARKER<tab>WEIGHT`, or else the last word.
        let (name, w) = line
            .find([',', '=', '\t'])
            .map(|at| (line[..at].trim(), line[at + 1..].trim()))
            .or_else(|| line.rsplit_once(' ').map(|(m, w)| (m.trim(), w.trim())))
            .ok_or_else(bad)?;
        let w: f64 = w.parse().map_err(|_| bad())?;
        if name.is_empty() || !w.is_finite() || w < 0.0 {
            return Err(bad().into());
        }
        tasks.markers.insert(name.to_string(), w);
    }
    if tasks.markers.is_empty() {
        return Err(format!("marker weights {}: no 'MARKER WEIGHT' line", path.display()).into());
    }
    Ok(tasks)
}

pub fn read_marker_map(path: &Path) -> CliResult<Vec<(String, String)>> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| format!("cannot read marker map {}: {e}", path.display()))?;
    if text.trim_start().starts_with('{') {
        let v: serde_json::Map<String, serde_json::Value> = serde_json::from_str(&text)
            .map_err(|e| format!("marker map {}: {e}", path.display()))?;
        return v
            .into_iter()
            .map(|(label, m)| match m {
                serde_json::Value::String(s) => Ok((label, s)),
                other => Err(format!(
                    "marker map {}: '{label}' maps to {other}, expected a marker name",
                    path.display()
                )
                .into()),
            })
            .collect();
    }
    let mut out = Vec::new();
    for (n, line) in text.lines().enumerate() {
        let line = line.split('#').next().unwrap_or("").trim();
        if line.is_empty() {
            continue;
        }
        // `LABEL,MARKER`, `LABEL = MARKER`, `LABEL<tab>MARKER`, or else the last word is the
        // marker and the words before it the label (labels may hold spaces: `r knee 1 RKNE`).
        let split = line
            .find([',', '=', '\t'])
            .map(|at| (line[..at].trim(), line[at + 1..].trim()))
            .or_else(|| line.rsplit_once(' ').map(|(l, m)| (l.trim(), m.trim())));
        match split {
            Some((label, marker))
                if !label.is_empty() && !marker.is_empty() && !marker.contains(' ') =>
            {
                out.push((label.to_string(), marker.to_string()))
            }
            _ => {
                return Err(format!(
                    "marker map {} line {}: expected 'LABEL MARKER', got '{line}'",
                    path.display(),
                    n + 1
                )
                .into())
            }
        }
    }
    Ok(out)
}

/// Checks that every marker a map names exists in `model`.
pub fn check_map(model: &Model, map: &[(String, String)]) -> CliResult<()> {
    for (label, marker) in map {
        if model.marker_index(marker).is_none() {
            return Err(format!(
                "marker map: '{label}' maps to '{marker}', which the model does not have"
            )
            .into());
        }
    }
    Ok(())
}

/// The recording label of each model marker, `None` where the recording has none: through the
/// map first (its first listed label the recording has), then by name (exact, else ignoring
/// case).
pub fn match_labels(
    model: &Model,
    traj: &MarkerTrajectory,
    map: &[(String, String)],
) -> Vec<Option<String>> {
    model
        .markers
        .iter()
        .map(|mk| {
            let mapped = map
                .iter()
                .filter(|(_, m)| *m == mk.name)
                .find(|(l, _)| traj.label_index(l).is_some())
                .map(|(l, _)| l.clone());
            if mapped.is_some() {
                return mapped;
            }
            if map.iter().any(|(_, m)| *m == mk.name) {
                return None;
            }
            if traj.label_index(&mk.name).is_some() {
                return Some(mk.name.clone());
            }
            traj.labels
                .iter()
                .find(|l| l.eq_ignore_ascii_case(&mk.name))
                .cloned()
        })
        .collect()
}

/// Per link with markers: `(link, found, total, missing names)`, in model order.
pub fn per_segment(
    model: &Model,
    matched: &[Option<String>],
) -> Vec<(String, usize, usize, Vec<String>)> {
    model
        .links
        .iter()
        .enumerate()
        .filter(|(l, _)| !model.link_markers[*l].is_empty())
        .map(|(l, link)| {
            let ids = &model.link_markers[l];
            let missing: Vec<String> = ids
                .iter()
                .filter(|&&i| matched[i].is_none())
                .map(|&i| model.markers[i].name.clone())
                .collect();
            (
                link.name.clone(),
                ids.len() - missing.len(),
                ids.len(),
                missing,
            )
        })
        .collect()
}

/// Moving joints that no matched marker is below: the recording cannot observe them (e.g. the
/// upper body of a lower-body marker set).
pub fn unobserved_joints(model: &Model, matched: &[Option<String>]) -> Vec<String> {
    model
        .moving_joints()
        .filter(|&j| {
            model.subtree_markers[j]
                .iter()
                .all(|&i| matched[i].is_none())
        })
        .map(|j| model.joints[j].name.clone())
        .collect()
}
