//! Loading the model named by `--model` (and `--layout`).

use std::path::Path;

use lgekf_core::model::{builtin, JointKind, Model, SensorLayout, UrdfOptions};
use lgekf_io::{
    cmu_marker_layout, osim_from_urdf_str, read_asf, read_biomod, read_marker_set, read_osim,
    OsimModel,
};

use super::{markerset, CliResult, FloatingBase, ModelArgs};

/// A loaded model in Lie form and a one-line description of where it came from.
pub struct Loaded {
    pub model: Model,
    pub source: String,
    /// Whether the skeleton is the built-in template (not fitted to the subject).
    pub template: bool,
    /// For an OpenSim `.osim` model: its coordinates (for the `.mot` output) and warnings.
    pub osim: Option<OsimModel>,
}

/// Loads `--model` in Lie form and applies `--layout`.
///
/// `builtin:<set>`: the built-in skeleton with a preset marker set ([`markerset::PRESETS`]) and
/// IMUs; `builtin`: the CMU set, or with [`load_for`] the preset the labels match best. A layout
/// replaces the built-in sensors. Files by extension:
/// `.urdf` (revolute triples fused, floating base per `--floating-base`), `.biomod` (biorbd),
/// `.asf` (Acclaim; the CMU 41-marker set is placed when the skeleton has the CMU bones);
/// `.osim` (OpenSim 4 or 3.x; its `MarkerSet`, and with a `--layout` ending in `.xml` an OpenSim
/// marker-set file instead); a layout adds to their sensors.
pub fn load(args: &ModelArgs) -> CliResult<Loaded> {
    load_for(args, None)
}

/// [`load`], with `builtin` choosing its marker set from `labels` (a recording's), if given.
pub fn load_for(args: &ModelArgs, labels: Option<&[String]>) -> CliResult<Loaded> {
    let spec = args.model.as_str();
    let marker_set = args
        .layout
        .as_ref()
        .filter(|p| p.extension().is_some_and(|e| e.eq_ignore_ascii_case("xml")));
    if spec.to_ascii_lowercase().ends_with(".osim") {
        let mut osim = read_osim(spec)?;
        let mut source = format!("OpenSim {spec}");
        if let Some(p) = marker_set {
            osim = osim.with_marker_set(&read_marker_set(p)?)?;
            source.push_str(&format!(" + marker set {}", p.display()));
        } else if let Some(p) = &args.layout {
            let l = SensorLayout::from_json_file(p)?;
            osim.model = osim.model.with_layout(&l)?;
            source.push_str(&format!(" + layout {}", p.display()));
        }
        return Ok(Loaded {
            model: osim.model.clone(),
            source,
            template: false,
            osim: Some(osim),
        });
    }
    if let Some(p) = marker_set {
        return Err(format!(
            "an OpenSim marker set ({}) goes with an .osim model only",
            p.display()
        )
        .into());
    }
    let layout = match &args.layout {
        Some(p) => Some(SensorLayout::from_json_file(p)?),
        None => None,
    };
    let lower_spec = spec.to_ascii_lowercase();
    let chosen = match (lower_spec.as_str(), labels) {
        ("builtin", Some(labels)) if layout.is_none() => {
            markerset::detect(labels).map(|(p, found, size)| {
                (
                    p,
                    format!(" (detected: {found} of its {size} markers in the recording)"),
                )
            })
        }
        ("builtin", _) => markerset::preset("builtin:cmu").map(|p| (p, String::new())),
        (s, _) => markerset::preset(s).map(|p| (p, String::new())),
    };
    let mut osim = None;
    let (model, mut source) = match (chosen, lower_spec.as_str()) {
        (Some((preset, note)), _) => match &layout {
            Some(l) => (
                builtin::skeleton().with_layout(l)?,
                "built-in skeleton".to_string(),
            ),
            None => (
                builtin::skeleton().with_layout(&(preset.layout)())?,
                format!(
                    "built-in full body, {} (--model {}){note}",
                    preset.what, preset.spec
                ),
            ),
        },
        (None, "builtin") => (
            builtin::full_body(),
            "built-in full body, CMU 41-marker set (no preset matches the labels)".into(),
        ),
        (None, lower) => {
            let path = Path::new(spec);
            let (m, what) = if lower.ends_with(".urdf") {
                let m = load_urdf(path, args.floating_base)?;
                // A URDF written by `calibrate` from an .osim model: its OpenSim coordinates.
                let text = std::fs::read_to_string(path)
                    .map_err(|e| format!("cannot read {}: {e}", path.display()))?;
                osim = osim_from_urdf_str(&text, m.clone())
                    .map_err(|e| format!("{}: {e}", path.display()))?;
                (m, "URDF")
            } else if lower.ends_with(".biomod") {
                (read_biomod(path)?.lie_model()?, "bioMod")
            } else if lower.ends_with(".asf") {
                let asf = read_asf(path)?;
                let m = asf.lie_model()?;
                let m = match cmu_marker_layout(&asf) {
                    Ok(l) if layout.is_none() => m.with_layout(&l)?,
                    _ => m,
                };
                (m, "ASF")
            } else if lower.starts_with("builtin") {
                let names: Vec<&str> = markerset::PRESETS.iter().map(|p| p.spec).collect();
                return Err(format!(
                    "unknown built-in model '{spec}' (builtin, {})",
                    names.join(", ")
                )
                .into());
            } else {
                return Err(format!(
                    "cannot tell the format of model '{spec}': use builtin, builtin:opensim, or a \
                     .urdf, .bioMod, .asf or .osim file"
                )
                .into());
            };
            let m = match &layout {
                Some(l) => m.with_layout(l)?,
                None => m,
            };
            if let Some(o) = osim.as_mut() {
                o.model = m.clone();
                o.euler = m.euler(lgekf_core::model::EulerOrder::XYZ);
            }
            (m, format!("{what} {}", path.display()))
        }
    };
    if let Some(p) = &args.layout {
        source.push_str(&format!(" + layout {}", p.display()));
    }
    let template = spec.to_ascii_lowercase().starts_with("builtin");
    Ok(Loaded {
        model,
        source,
        template,
        osim,
    })
}

fn load_urdf(path: &Path, floating: FloatingBase) -> CliResult<Model> {
    let opts = |floating_base| UrdfOptions {
        floating_base,
        fuse: true,
    };
    let m = Model::from_urdf_file(path, &opts(floating == FloatingBase::Yes))?;
    let has_floating = m
        .joints
        .iter()
        .any(|j| matches!(j.kind, JointKind::Floating));
    if floating == FloatingBase::Auto && !has_floating {
        return Ok(Model::from_urdf_file(path, &opts(true))?);
    }
    Ok(m)
}

/// `dof` split by joint kind, e.g. `32 dof: SE(3) base, 6 × SO(3), 8 × SO(2)`.
pub fn describe(m: &Model) -> String {
    let count = |k: &str| m.joints.iter().filter(|j| j.kind.name() == k).count();
    let mut parts = Vec::new();
    if count("floating") > 0 {
        parts.push(format!("{} × SE(3)", count("floating")));
    }
    for (k, g) in [
        ("spherical", "SO(3)"),
        ("revolute", "SO(2)"),
        ("prismatic", "R"),
    ] {
        if count(k) > 0 {
            parts.push(format!("{} × {g}", count(k)));
        }
    }
    format!(
        "'{}': {} dof ({}), {} links, {} markers, {} IMUs",
        m.name,
        m.dof,
        parts.join(", "),
        m.links.len(),
        m.markers.len(),
        m.imus.len()
    )
}
