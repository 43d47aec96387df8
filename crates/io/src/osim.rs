//! OpenSim `.osim` models (format 4.x: `BodySet`, `JointSet` with `PhysicalOffsetFrame`s,
//! `MarkerSet`; format 3.x/2.x with joints inside bodies, see `v3`) and OpenSim marker-set files, as an lgekf [`Model`] plus the table of OpenSim
//! coordinates. See `docs/opensim.md` for what is read, the approximations and the conventions.
//!
//! Frames: link `B` of the lgekf model is the joint's child frame `M` (the body's
//! `PhysicalOffsetFrame` of its parent joint; the body frame itself when the joint has no child
//! offset). Markers and child joints are re-expressed in it: `M_T_B = (B_T_M)⁻¹` (eq. O1).
//! A joint's motion is OpenSim's `X_PM = [R₁(θ₁)·R₂(θ₂)·R₃(θ₃), Σ tᵢ·bᵢ]` (eq. O2: body-fixed
//! rotations, translations in the parent frame `P`), built as prismatic parts, then revolute
//! parts (a revolute whose coordinate also drives translations gets them as a coupled
//! translation, eq. C1 of the core), then fused: 3 prismatic + 3 revolute → floating, three
//! orthogonal revolutes → spherical, as for URDF revolute triples.

use std::collections::HashMap;
use std::path::Path;

use lgekf_core::lie::{Element, Mat3, Vec3, SE3, SO2, SO3};
use lgekf_core::model::{
    CoupledTranslation, CouplingFunction, CubicSpline, EulerOrder, JointKind, Limits, Marker,
    Model, ModelError,
};
use roxmltree::{Document, Node};

mod v3;

use super::asf::{ChainBuilder, Part};
use super::{read_file_text, IoError};

/// One OpenSim generalised coordinate and where it lives in the lgekf model.
#[derive(Clone, Debug, PartialEq)]
pub struct OsimCoordinate {
    /// OpenSim name (`knee_angle_r`).
    pub name: String,
    /// Whether it is a translation (m); otherwise an angle (rad).
    pub translational: bool,
    /// `range` (rad or m).
    pub range: Limits,
    /// `default_value`.
    pub default: f64,
    /// `locked`: the coordinate is fixed at its default in the lgekf model.
    pub locked: bool,
    /// The one-dof joint of the Euler form ([`OsimModel::euler`]) that carries it (named after
    /// the coordinate), `None` when locked or not driving any axis.
    pub joint: Option<String>,
    /// The joint's angle (distance) is `slope·value + intercept` (OpenSim `LinearFunction`).
    pub slope: f64,
    /// See `slope`.
    pub intercept: f64,
}

/// An `.osim` model read into lgekf.
#[derive(Clone, Debug)]
pub struct OsimModel {
    /// The Lie form (fused SO(3)/SE(3) joints), with the model's markers.
    pub model: Model,
    /// Its Euler form (one joint per coordinate; the coordinates' names).
    pub euler: Model,
    /// The OpenSim coordinates in file order.
    pub coordinates: Vec<OsimCoordinate>,
    /// What is approximated, one line each, with the size over the coordinate's range.
    pub warnings: Vec<String>,
    /// Per body (link) name: `M_T_B`, the body frame in its link frame (eq. O1).
    pub body_offsets: HashMap<String, SE3>,
    /// Markers marked `<fixed>true</fixed>` (not moved by [`OsimModel::place_markers`]).
    pub fixed_markers: Vec<String>,
}

/// A marker of an OpenSim marker set: body name and location in the body frame (m).
#[derive(Clone, Debug, PartialEq)]
pub struct OsimMarker {
    /// Marker name.
    pub name: String,
    /// Body (or frame) name.
    pub body: String,
    /// Location in the body frame (m).
    pub location: Vec3,
    /// `<fixed>`: kept where it is by marker placement.
    pub fixed: bool,
}

/// `Model::from_osim_file` and friends (the core crate cannot read OpenSim files itself).
pub trait FromOsim: Sized {
    /// Reads an `.osim` file into the Lie form of the model (see [`read_osim`]).
    fn from_osim_file(path: impl AsRef<Path>) -> Result<Self, IoError>;
}

impl FromOsim for Model {
    fn from_osim_file(path: impl AsRef<Path>) -> Result<Model, IoError> {
        Ok(read_osim(path)?.model)
    }
}

/// Reads an `.osim` file (see the module docs and `docs/opensim.md`).
pub fn read_osim(path: impl AsRef<Path>) -> Result<OsimModel, IoError> {
    let path = path.as_ref();
    let text = read_file_text(path)?;
    read_osim_str(&text).map_err(|e| e.in_file(path))
}

/// Reads an OpenSim marker-set file (`<MarkerSet>` of `<Marker>` with `<body>` or
/// `<socket_parent_frame>` and `<location>`), e.g. `gait2392_Scale_MarkerSet.xml`.
pub fn read_marker_set(path: impl AsRef<Path>) -> Result<Vec<OsimMarker>, IoError> {
    let path = path.as_ref();
    let text = read_file_text(path)?;
    let doc = Document::parse(&text).map_err(|e| xml_err(e).in_file(path))?;
    markers_of(doc.root_element()).map_err(|e| e.in_file(path))
}

fn xml_err(e: roxmltree::Error) -> IoError {
    IoError::new(format!("malformed XML: {e}"))
}

fn model_err(e: ModelError) -> IoError {
    IoError::new(format!(
        "the OpenSim model does not make a valid lgekf model: {e}"
    ))
}

fn child<'a, 'i>(n: Node<'a, 'i>, tag: &str) -> Option<Node<'a, 'i>> {
    n.children().find(|c| c.is_element() && c.has_tag_name(tag))
}

fn text_of(n: Node, tag: &str) -> Option<String> {
    child(n, tag).map(|c| c.text().unwrap_or("").trim().to_string())
}

fn numbers(n: Node, tag: &str, what: &str) -> Result<Vec<f64>, IoError> {
    let Some(t) = text_of(n, tag) else {
        return Ok(Vec::new());
    };
    t.split_whitespace()
        .map(|s| {
            s.parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| {
                    IoError::new(format!("{what}: <{tag}> holds '{s}', not a finite number"))
                })
        })
        .collect()
}

fn vec3(n: Node, tag: &str, what: &str) -> Result<Vec3, IoError> {
    let v = numbers(n, tag, what)?;
    match v.len() {
        0 => Ok(Vec3::zeros()),
        3 => Ok(Vec3::new(v[0], v[1], v[2])),
        k => Err(IoError::new(format!(
            "{what}: <{tag}> holds {k} numbers, expected 3"
        ))),
    }
}

/// OpenSim `orientation`: body-fixed X-Y-Z angles, `R = Rx(a)·Ry(b)·Rz(c)`.
fn xyz_rotation(v: &Vec3) -> Mat3 {
    let r = |axis: Vec3, a: f64| *SO3::exp(&(axis * a)).matrix();
    r(Vec3::x(), v.x) * r(Vec3::y(), v.y) * r(Vec3::z(), v.z)
}

fn pose(rot: Mat3, t: Vec3) -> SE3 {
    SE3::new(SO3::from_matrix_unchecked(rot), t)
}

fn name_of(n: Node) -> String {
    n.attribute("name").unwrap_or("").to_string()
}

/// Last segment of an OpenSim component path (`/bodyset/femur_r` → `femur_r`).
fn last_segment(p: &str) -> &str {
    p.trim()
        .trim_end_matches('/')
        .rsplit('/')
        .next()
        .unwrap_or("")
}

/// A function of one coordinate (or a constant).
#[derive(Clone, Debug)]
enum Func {
    Constant(f64),
    Linear(f64, f64),
    Spline(CubicSpline),
    /// A function lgekf does not model, sampled into a spline over the coordinate's range.
    Other,
}

impl Func {
    fn scaled(self, k: f64) -> Func {
        match self {
            Func::Constant(v) => Func::Constant(k * v),
            Func::Linear(a, b) => Func::Linear(k * a, k * b),
            Func::Spline(s) => Func::Spline(s.scaled(k)),
            o => o,
        }
    }
    fn eval(&self, q: f64) -> f64 {
        match self {
            Func::Constant(v) => *v,
            Func::Linear(a, b) => a * q + b,
            Func::Spline(s) => s.eval(q).0,
            Func::Other => 0.0,
        }
    }
    fn coupling(&self) -> Option<CouplingFunction> {
        match self {
            Func::Constant(v) => Some(CouplingFunction::Linear {
                slope: 0.0,
                intercept: *v,
            }),
            Func::Linear(a, b) => Some(CouplingFunction::Linear {
                slope: *a,
                intercept: *b,
            }),
            Func::Spline(s) => Some(CouplingFunction::Spline(s.clone())),
            Func::Other => None,
        }
    }
}

fn parse_function(n: Node, what: &str) -> Result<Func, IoError> {
    let tag = n.tag_name().name();
    Ok(match tag {
        "Constant" => Func::Constant(numbers(n, "value", what)?.first().copied().unwrap_or(0.0)),
        "LinearFunction" => {
            let c = numbers(n, "coefficients", what)?;
            if c.len() != 2 {
                return Err(IoError::new(format!(
                    "{what}: LinearFunction needs 2 coefficients, has {}",
                    c.len()
                )));
            }
            Func::Linear(c[0], c[1])
        }
        "SimmSpline" | "NaturalCubicSpline" | "GCVSpline" => {
            let (x, y) = (numbers(n, "x", what)?, numbers(n, "y", what)?);
            if x.len() == 1 && y.len() == 1 {
                Func::Constant(y[0])
            } else {
                Func::Spline(
                    CubicSpline::new(x, y).map_err(|m| IoError::new(format!("{what}: {m}")))?,
                )
            }
        }
        "MultiplierFunction" => {
            let inner = child(n, "function")
                .and_then(|f| f.children().find(|c| c.is_element()))
                .ok_or_else(|| {
                    IoError::new(format!("{what}: MultiplierFunction without a function"))
                })?;
            let scale = numbers(n, "scale", what)?.first().copied().unwrap_or(1.0);
            parse_function(inner, what)?.scaled(scale)
        }
        _ => Func::Other,
    })
}

/// One axis of a `SpatialTransform` (or of a standard joint).
#[derive(Clone, Debug)]
struct Axis {
    rotation: bool,
    axis: Vec3,
    coordinate: Option<String>,
    func: Func,
}

/// A joint in OpenSim's terms, before it becomes lgekf parts.
struct RawJoint {
    name: String,
    parent: String,
    parent_offset: SE3,
    child: String,
    child_offset: SE3,
    axes: Vec<Axis>,
}

fn ident_axis(rotation: bool, axis: Vec3, c: Option<&OsimCoordinate>) -> Axis {
    Axis {
        rotation,
        axis,
        coordinate: c.map(|c| c.name.clone()),
        func: Func::Linear(1.0, 0.0),
    }
}

fn parse_coordinate(n: Node, translational_hint: Option<bool>) -> Result<OsimCoordinate, IoError> {
    let name = name_of(n);
    let what = format!("coordinate '{name}'");
    let range = numbers(n, "range", &what)?;
    let default = numbers(n, "default_value", &what)?
        .first()
        .copied()
        .unwrap_or(0.0);
    let locked = text_of(n, "locked").is_some_and(|t| t.eq_ignore_ascii_case("true"));
    let mt = text_of(n, "motion_type").unwrap_or_default();
    let range = match range.as_slice() {
        [a, b] if a <= b => Limits {
            lower: *a,
            upper: *b,
        },
        _ => Limits {
            lower: -std::f64::consts::PI,
            upper: std::f64::consts::PI,
        },
    };
    Ok(OsimCoordinate {
        name,
        translational: translational_hint.unwrap_or(mt == "translational"),
        range,
        default,
        locked,
        joint: None,
        slope: 1.0,
        intercept: 0.0,
    })
}

/// Offset frames: name → (parent path, `parent_T_frame`).
fn offset_frames(n: Node) -> Result<HashMap<String, (String, SE3)>, IoError> {
    let mut out = HashMap::new();
    for f in n
        .descendants()
        .filter(|d| d.has_tag_name("PhysicalOffsetFrame"))
    {
        let name = name_of(f);
        let what = format!("frame '{name}'");
        let parent = text_of(f, "socket_parent").unwrap_or_default();
        let t = vec3(f, "translation", &what)?;
        let o = vec3(f, "orientation", &what)?;
        out.insert(name, (parent, pose(xyz_rotation(&o), t)));
    }
    Ok(out)
}

/// `(body, body_T_frame)` of a frame path: a body, the ground or an offset frame (recursively).
fn resolve(
    path: &str,
    local: &HashMap<String, (String, SE3)>,
    global: &HashMap<String, (String, SE3)>,
    bodies: &[String],
) -> Result<(String, SE3), IoError> {
    let mut name = last_segment(path).to_string();
    let mut acc = SE3::identity();
    for _ in 0..32 {
        if let Some((parent, t)) = local.get(&name).or_else(|| global.get(&name)) {
            acc = t.compose(&acc);
            name = last_segment(parent).to_string();
            continue;
        }
        if bodies.contains(&name) {
            return Ok((name, acc));
        }
        return Err(IoError::new(format!(
            "frame '{path}' names no body, ground or offset frame"
        )));
    }
    Err(IoError::new(format!(
        "frame '{path}': offset frames nest too deeply or form a loop"
    )))
}

/// Parses an `.osim` document (see [`read_osim`]).
pub fn read_osim_str(text: &str) -> Result<OsimModel, IoError> {
    let doc = Document::parse(text).map_err(xml_err)?;
    let root = doc.root_element();
    let model_node = if root.has_tag_name("Model") {
        root
    } else {
        child(root, "Model").ok_or_else(|| IoError::new("no <Model> element"))?
    };
    let mname = name_of(model_node);
    let mut ground = child(model_node, "Ground")
        .map(name_of)
        .filter(|n| !n.is_empty())
        .unwrap_or_else(|| "ground".to_string());
    let mut bodies = vec![ground.clone()];
    if let Some(bs) = child(model_node, "BodySet") {
        for b in bs.descendants().filter(|d| d.has_tag_name("Body")) {
            bodies.push(name_of(b));
        }
    }
    let global = offset_frames(model_node)?;
    let sources = match child(model_node, "JointSet") {
        Some(js) => joints_v4(js, &global, &bodies)?,
        None => {
            let (g, b, s) = v3::joints(model_node)?;
            (ground, bodies) = (g, b);
            s
        }
    };
    let mut coordinates: Vec<OsimCoordinate> = Vec::new();
    let mut raw = Vec::new();
    let mut warnings = Vec::new();
    for src in sources {
        let mut coords = Vec::new();
        for c in &src.coordinates {
            coords.push(parse_coordinate(*c, None)?);
        }
        let axes = joint_axes(src.node, &src.name, &mut coords)?;
        coordinates.extend(coords);
        raw.push(RawJoint {
            name: src.name,
            parent: src.parent,
            parent_offset: src.parent_offset,
            child: src.child,
            child_offset: src.child_offset,
            axes,
        });
    }
    let coord_index: HashMap<String, usize> = coordinates
        .iter()
        .enumerate()
        .map(|(i, c)| (c.name.clone(), i))
        .collect();
    for cons in model_node
        .descendants()
        .filter(|d| d.has_tag_name("CoordinateCouplerConstraint"))
    {
        // OpenSim 4 `isEnforced`, OpenSim 3 `isDisabled`.
        let off = text_of(cons, "isEnforced").is_some_and(|t| t.eq_ignore_ascii_case("false"))
            || text_of(cons, "isDisabled").is_some_and(|t| t.eq_ignore_ascii_case("true"));
        if off {
            continue;
        }
        let dep = text_of(cons, "dependent_coordinate_name").unwrap_or_default();
        let ind = text_of(cons, "independent_coordinate_names").unwrap_or_default();
        let size = child(cons, "coupled_coordinates_function")
            .and_then(|f| f.children().find(|c| c.is_element()))
            .and_then(|f| parse_function(f, "constraint").ok())
            .zip(coord_index.get(ind.trim()).map(|&i| coordinates[i].range))
            .map(|(f, r)| {
                let v: Vec<f64> = (0..=100)
                    .map(|k| f.eval(r.lower + (r.upper - r.lower) * k as f64 / 100.0))
                    .collect();
                v.iter().cloned().fold(f64::NEG_INFINITY, f64::max)
                    - v.iter().cloned().fold(f64::INFINITY, f64::min)
            });
        warnings.push(format!(
            "CoordinateCouplerConstraint '{}': '{dep}' follows '{}' in OpenSim (over a range of {}); \
             lgekf estimates '{dep}' as a free coordinate",
            name_of(cons),
            ind.trim(),
            size.map_or("unknown size".into(), |s| format!("{s:.4}")),
        ));
    }
    for b in &bodies {
        if b.to_ascii_lowercase().contains("patella") {
            warnings.push(format!(
                "body '{b}': the patella is kept as a body on its own joint (its constraint to \
                 the knee is not modelled)"
            ));
        }
    }

    // Build the Euler model: every joint a chain of parts.
    let mut builder = ChainBuilder::default();
    let mut link_of: HashMap<String, (usize, SE3)> = HashMap::new(); // body → (link, M_T_B)
    let g = builder.add_link(ground.clone());
    link_of.insert(ground.clone(), (g, SE3::identity()));
    let mut lie_names: Vec<(usize, String)> = Vec::new();
    let mut pending: Vec<&RawJoint> = raw.iter().collect();
    let mut progress = true;
    while !pending.is_empty() && progress {
        progress = false;
        let mut rest = Vec::new();
        for rj in pending {
            let Some(&(plink, m_t_b)) = link_of.get(&rj.parent) else {
                rest.push(rj);
                continue;
            };
            progress = true;
            let origin = m_t_b.compose(&rj.parent_offset);
            let (parts, groups, origin) =
                joint_parts(rj, origin, &mut coordinates, &coord_index, &mut warnings)?;
            let first_lie = builder_next_lie(&builder);
            let end = builder.chain(
                plink,
                &rj.child,
                &rj.name,
                origin,
                Mat3::identity(),
                parts,
                &groups,
            );
            for &(start, len) in &groups {
                if len > 1 {
                    lie_names.push((first_lie + start_to_lie(&groups, start), rj.name.clone()));
                }
            }
            if link_of
                .insert(rj.child.clone(), (end, rj.child_offset.inverse()))
                .is_some()
            {
                return Err(IoError::new(format!(
                    "body '{}' is the child of two joints (closed loops are not supported)",
                    rj.child
                )));
            }
        }
        pending = rest;
    }
    if let Some(rj) = pending.first() {
        return Err(IoError::new(format!(
            "joint '{}': parent body '{}' is not connected to the ground",
            rj.name, rj.parent
        )));
    }
    let mut markers = Vec::new();
    let mut fixed_markers = Vec::new();
    let set = model_node.children().find(|c| c.has_tag_name("MarkerSet"));
    if let Some(set) = set {
        for m in markers_of(set)? {
            if m.fixed {
                fixed_markers.push(m.name.clone());
            }
            markers.push(place_marker(&m, &link_of, &global, &bodies)?);
        }
    }
    let mut euler = builder
        .finish(mname, markers, Vec::new())
        .map_err(model_err)?;
    for (lie, name) in lie_names {
        if let Some(slot) = euler.lie_joint_names.get_mut(lie) {
            *slot = name;
        }
    }
    let model = euler.try_lie().map_err(model_err)?;
    let euler = model.try_euler(EulerOrder::XYZ).map_err(model_err)?;
    let body_offsets = link_of.into_iter().map(|(b, (_, t))| (b, t)).collect();
    Ok(OsimModel {
        model,
        euler,
        coordinates,
        warnings,
        body_offsets,
        fixed_markers,
    })
}

/// A joint element with its frames resolved: from a 4.x `JointSet` or a 3.x `Body`'s `Joint`.
pub(crate) struct JointSource<'a, 'i> {
    /// The joint element (`CustomJoint`, `PinJoint`, ...).
    pub node: Node<'a, 'i>,
    /// Joint name.
    pub name: String,
    /// Parent body and `P_body_T_joint-parent-frame`.
    pub parent: String,
    /// See `parent`.
    pub parent_offset: SE3,
    /// Child body and `B_T_M`.
    pub child: String,
    /// See `child`.
    pub child_offset: SE3,
    /// The joint's `Coordinate` elements in file order.
    pub coordinates: Vec<Node<'a, 'i>>,
}

/// The joints of a 4.x `JointSet` (frames through `PhysicalOffsetFrame`s).
fn joints_v4<'a, 'i>(
    js: Node<'a, 'i>,
    global: &HashMap<String, (String, SE3)>,
    bodies: &[String],
) -> Result<Vec<JointSource<'a, 'i>>, IoError> {
    let jobjs = child(js, "objects").unwrap_or(js);
    let mut out = Vec::new();
    for j in jobjs.children().filter(|c| c.is_element()) {
        let name = name_of(j);
        let local = child(j, "frames")
            .map(offset_frames)
            .transpose()?
            .unwrap_or_default();
        let pf = text_of(j, "socket_parent_frame").unwrap_or_default();
        let cf = text_of(j, "socket_child_frame").unwrap_or_default();
        let (parent, parent_offset) = resolve(&pf, &local, global, bodies)
            .map_err(|e| IoError::new(format!("joint '{name}': {}", e.problem())))?;
        let (child_b, child_offset) = resolve(&cf, &local, global, bodies)
            .map_err(|e| IoError::new(format!("joint '{name}': {}", e.problem())))?;
        let coordinates = child(j, "coordinates")
            .map(|cs| {
                cs.children()
                    .filter(|c| c.has_tag_name("Coordinate"))
                    .collect()
            })
            .unwrap_or_default();
        out.push(JointSource {
            node: j,
            name,
            parent,
            parent_offset,
            child: child_b,
            child_offset,
            coordinates,
        });
    }
    Ok(out)
}

/// The axes of joint element `j` (its `SpatialTransform`, or those of a standard joint type, eq.
/// O2), marking coordinates that only drive translations as translational.
fn joint_axes(j: Node, name: &str, coords: &mut [OsimCoordinate]) -> Result<Vec<Axis>, IoError> {
    let kind = j.tag_name().name().to_string();
    let z = Vec3::z();
    let (x, y) = (Vec3::x(), Vec3::y());
    let c = |k: usize| coords.get(k);
    let axes: Vec<Axis> = match kind.as_str() {
        "CustomJoint" => {
            let st = child(j, "SpatialTransform").ok_or_else(|| {
                IoError::new(format!(
                    "joint '{name}': CustomJoint without SpatialTransform"
                ))
            })?;
            let mut axes = Vec::new();
            for ta in st.children().filter(|c| c.has_tag_name("TransformAxis")) {
                let an = name_of(ta);
                let what = format!("joint '{name}' axis '{an}'");
                let axis = vec3(ta, "axis", &what)?;
                let cn: Vec<String> = text_of(ta, "coordinates")
                    .unwrap_or_default()
                    .split_whitespace()
                    .map(str::to_string)
                    .collect();
                if cn.len() > 1 {
                    return Err(IoError::new(format!(
                        "{what}: a function of {} coordinates is not supported",
                        cn.len()
                    )));
                }
                let func = match ta
                    .children()
                    .find(|c| c.is_element() && c.attribute("name") == Some("function"))
                {
                    Some(f) => parse_function(f, &what)?,
                    None => match ta.children().find(|c| c.has_tag_name("function")) {
                        Some(f) => match f.children().find(|c| c.is_element()) {
                            Some(g) => parse_function(g, &what)?,
                            None => Func::Constant(0.0),
                        },
                        None => Func::Linear(1.0, 0.0),
                    },
                };
                let (func, coordinate) = match (cn.first(), func) {
                    (None, Func::Linear(_, b)) => (Func::Constant(b), None),
                    (None, Func::Spline(s)) => (Func::Constant(s.eval(0.0).0), None),
                    (None, f) => (f, None),
                    (Some(c), f) => (f, Some(c.clone())),
                };
                let norm = axis.norm();
                if norm == 0.0 {
                    if matches!(func, Func::Constant(v) if v == 0.0) {
                        continue;
                    }
                    return Err(IoError::new(format!("{what}: zero axis")));
                }
                axes.push(Axis {
                    rotation: an.starts_with("rotation"),
                    axis: axis / norm,
                    coordinate,
                    func,
                });
            }
            axes
        }
        "PinJoint" => vec![ident_axis(true, z, c(0))],
        "SliderJoint" => vec![ident_axis(false, x, c(0))],
        "UniversalJoint" => vec![ident_axis(true, x, c(0)), ident_axis(true, y, c(1))],
        "BallJoint" | "GimbalJoint" => vec![
            ident_axis(true, x, c(0)),
            ident_axis(true, y, c(1)),
            ident_axis(true, z, c(2)),
        ],
        "PlanarJoint" => vec![
            ident_axis(true, z, c(0)),
            ident_axis(false, x, c(1)),
            ident_axis(false, y, c(2)),
        ],
        "FreeJoint" => vec![
            ident_axis(true, x, c(0)),
            ident_axis(true, y, c(1)),
            ident_axis(true, z, c(2)),
            ident_axis(false, x, c(3)),
            ident_axis(false, y, c(4)),
            ident_axis(false, z, c(5)),
        ],
        "WeldJoint" => Vec::new(),
        other => {
            return Err(IoError::new(format!(
                "joint '{name}': unsupported joint type {other}"
            )))
        }
    };
    for a in &axes {
        if let Some(cn) = &a.coordinate {
            if let Some(c) = coords.iter_mut().find(|c| &c.name == cn) {
                if !a.rotation && a.func.coupling().is_some() {
                    // A coordinate that only drives translations is a translation.
                    c.translational |= !axes
                        .iter()
                        .any(|b| b.rotation && b.coordinate.as_ref() == Some(cn));
                }
            } else {
                return Err(IoError::new(format!(
                    "joint '{name}': an axis names coordinate '{cn}' of another joint"
                )));
            }
        }
    }
    Ok(axes)
}

/// The Lie-joint index of the group starting at part `start` relative to the chain's first.
fn start_to_lie(groups: &[(usize, usize)], start: usize) -> usize {
    // Parts before `start` outside groups count one Lie joint each, groups one each.
    let mut lie = 0;
    let mut k = 0;
    while k < start {
        match groups.iter().find(|g| g.0 == k) {
            Some(&(_, len)) => k += len,
            None => k += 1,
        }
        lie += 1;
    }
    lie
}

fn builder_next_lie(b: &ChainBuilder) -> usize {
    b.next_lie()
}

fn place_marker(
    m: &OsimMarker,
    link_of: &HashMap<String, (usize, SE3)>,
    global: &HashMap<String, (String, SE3)>,
    bodies: &[String],
) -> Result<Marker, IoError> {
    let (body, b_t_f) = resolve(&m.body, &HashMap::new(), global, bodies)
        .map_err(|e| IoError::new(format!("marker '{}': {}", m.name, e.problem())))?;
    let (link, m_t_b) = link_of.get(&body).copied().ok_or_else(|| {
        IoError::new(format!(
            "marker '{}': body '{body}' is not connected to the ground",
            m.name
        ))
    })?;
    Ok(Marker {
        name: m.name.clone(),
        link,
        position: m_t_b.compose(&b_t_f).act(&m.location),
    })
}

fn markers_of(set: Node) -> Result<Vec<OsimMarker>, IoError> {
    let mut out = Vec::new();
    for m in set.descendants().filter(|d| d.has_tag_name("Marker")) {
        let name = name_of(m);
        let what = format!("marker '{name}'");
        let body = text_of(m, "socket_parent_frame")
            .or_else(|| text_of(m, "body"))
            .ok_or_else(|| IoError::new(format!("{what}: no parent frame or body")))?;
        out.push(OsimMarker {
            name,
            body: last_segment(&body).to_string(),
            location: vec3(m, "location", &what)?,
            fixed: text_of(m, "fixed").is_some_and(|t| t.eq_ignore_ascii_case("true")),
        });
    }
    Ok(out)
}

/// Parts, fusion groups `(start, len)` and origin of one joint.
type JointParts = (Vec<Part>, Vec<(usize, usize)>, SE3);

/// The parts of one joint (eq. O2), the groups to fuse, and the origin with constant
/// translations folded in.
fn joint_parts(
    rj: &RawJoint,
    mut origin: SE3,
    coordinates: &mut [OsimCoordinate],
    coord_index: &HashMap<String, usize>,
    warnings: &mut Vec<String>,
) -> Result<JointParts, IoError> {
    // A coordinate is "free" when unlocked; locked ones and constant axes are evaluated.
    let value = |c: &Option<String>, coords: &[OsimCoordinate]| -> Option<f64> {
        match c {
            None => Some(0.0),
            Some(n) => {
                let co = &coords[coord_index[n]];
                co.locked.then_some(co.default)
            }
        }
    };
    // The rotation coordinate that carries each coupled translation.
    let rot_coord = |n: &str| {
        rj.axes
            .iter()
            .filter(|a| a.rotation && a.coordinate.as_deref() == Some(n))
            .count()
    };
    let mut parts: Vec<Part> = Vec::new();
    let mut const_t = Vec3::zeros();
    let mut coupled: HashMap<String, Vec<(Vec3, CouplingFunction)>> = HashMap::new();
    let mut n_trans = 0;
    for a in rj.axes.iter().filter(|a| !a.rotation) {
        if let Some(v) = value(&a.coordinate, coordinates) {
            const_t += a.axis * a.func.eval(v);
            continue;
        }
        let cn = a.coordinate.clone().unwrap_or_default();
        let ci = coord_index[&cn];
        match &a.func {
            Func::Linear(k, b) if rot_coord(&cn) == 0 && *k != 0.0 => {
                parts.push(Part::new(
                    cn.clone(),
                    JointKind::Prismatic { axis: a.axis },
                    Some(limits_of(&coordinates[ci], *k, *b)),
                ));
                let c = &mut coordinates[ci];
                c.joint = Some(cn.clone());
                (c.slope, c.intercept) = (*k, *b);
                c.translational = true;
                n_trans += 1;
            }
            f if rot_coord(&cn) > 0 && f.coupling().is_some() => {
                coupled.entry(cn.clone()).or_default().push((
                    a.axis,
                    f.coupling().unwrap_or(CouplingFunction::Linear {
                        slope: 0.0,
                        intercept: 0.0,
                    }),
                ));
            }
            f => {
                let co = &coordinates[ci];
                let (lo, hi) = (f.eval(co.range.lower), f.eval(co.range.upper));
                warnings.push(format!(
                    "joint '{}': translation along {:?} as {:?} of '{cn}' is evaluated at its \
                     default {} (varies by {:.4} m over the range)",
                    rj.name,
                    a.axis.as_slice(),
                    f,
                    co.default,
                    (hi - lo).abs()
                ));
                const_t += a.axis * f.eval(co.default);
            }
        }
    }
    origin = SE3::new(origin.rot, origin.t + origin.rotation() * const_t);
    let mut pre = Mat3::identity();
    let mut first_rot = true;
    let mut n_rot = 0;
    let mut rot_parts_start = parts.len();
    let mut post_rot = Mat3::identity();
    let rev = std::env::var("OSIM_REV").is_ok();
    let mut rots: Vec<&Axis> = rj.axes.iter().filter(|a| a.rotation).collect();
    if rev {
        rots.reverse();
    }
    for a in rots {
        let fixed_angle = value(&a.coordinate, coordinates).map(|v| a.func.eval(v));
        let cn = a.coordinate.clone().unwrap_or_default();
        let (k, b) = match (&a.func, fixed_angle) {
            (_, Some(angle)) => {
                pre *= rot(&a.axis, angle);
                continue;
            }
            (Func::Linear(k, b), None) if *k != 0.0 => (*k, *b),
            (f, None) => {
                let co = &coordinates[coord_index[&cn]];
                let d = f.eval(co.default);
                warnings.push(format!(
                    "joint '{}': rotation {:?} of '{cn}' is not linear; fixed at {d:.4} rad",
                    rj.name, f
                ));
                pre *= rot(&a.axis, d);
                continue;
            }
        };
        let ci = coord_index[&cn];
        if coordinates[ci].joint.is_some() {
            warnings.push(format!(
                "joint '{}': coordinate '{cn}' drives two rotation axes; the second is fixed at \
                 its default",
                rj.name
            ));
            pre *= rot(&a.axis, a.func.eval(coordinates[ci].default));
            continue;
        }
        let mut part = Part::new(
            cn.clone(),
            JointKind::Revolute { axis: a.axis },
            Some(limits_of(&coordinates[ci], k, b)),
        );
        part.pre = pre;
        pre = Mat3::identity();
        if let Some(terms) = coupled.remove(&cn) {
            if first_rot && (k - 1.0).abs() < 1e-12 && b == 0.0 {
                part.coupling = Some(CoupledTranslation { terms });
            } else {
                let co = &coordinates[ci];
                warnings.push(format!(
                    "joint '{}': translations that follow '{cn}' are fixed at its default {} \
                     (it is not the first rotation or not the identity function)",
                    rj.name, co.default
                ));
                let t: Vec3 = terms.iter().map(|(ax, f)| ax * f.eval(co.default).0).sum();
                origin = SE3::new(origin.rot, origin.t + origin.rotation() * t);
            }
        }
        if first_rot {
            rot_parts_start = parts.len();
        }
        first_rot = false;
        let c = &mut coordinates[ci];
        c.joint = Some(cn.clone());
        (c.slope, c.intercept) = (k, b);
        c.translational = false;
        parts.push(part);
        n_rot += 1;
    }
    post_rot *= pre;
    for (cn, terms) in coupled {
        let co = &coordinates[coord_index[&cn]];
        let t: Vec3 = terms.iter().map(|(ax, f)| ax * f.eval(co.default).0).sum();
        origin = SE3::new(origin.rot, origin.t + origin.rotation() * t);
    }
    if let Some(last) = parts.last_mut() {
        last.post = post_rot;
    } else {
        origin = SE3::new(
            SO3::from_matrix_unchecked(origin.rotation() * post_rot),
            origin.t,
        );
    }
    // Groups to fuse: 3 prismatic + 3 orthogonal revolutes (floating) or 3 orthogonal
    // revolutes without coupling (spherical).
    let rot_ok = n_rot == 3
        && parts[rot_parts_start..]
            .iter()
            .all(|p| p.coupling.is_none())
        && orthogonal_chain(&parts[rot_parts_start..]);
    let groups = if rot_ok && n_trans == 3 && rot_parts_start == 3 {
        vec![(0, 6)]
    } else if rot_ok {
        vec![(rot_parts_start, 3)]
    } else {
        Vec::new()
    };
    Ok((parts, groups, origin))
}

fn rot(axis: &Vec3, angle: f64) -> Mat3 {
    *SO3::exp(&(axis * angle)).matrix()
}

/// Whether the revolute parts' axes, folded through their `pre` rotations, are orthogonal.
fn orthogonal_chain(parts: &[Part]) -> bool {
    let mut c = Mat3::identity();
    let mut axes = Vec::new();
    for (k, p) in parts.iter().enumerate() {
        if k > 0 {
            c *= p.pre;
        }
        if let JointKind::Revolute { axis } = &p.kind {
            axes.push(c * axis);
        }
        c *= p.post;
    }
    (0..axes.len()).all(|i| (i + 1..axes.len()).all(|k| axes[i].dot(&axes[k]).abs() < 1e-6))
}

/// The joint limits for `angle = k·coordinate + b` over the coordinate's range.
fn limits_of(c: &OsimCoordinate, k: f64, b: f64) -> Limits {
    let (x, y) = (k * c.range.lower + b, k * c.range.upper + b);
    Limits {
        lower: x.min(y),
        upper: x.max(y),
    }
}

impl OsimModel {
    /// OpenSim coordinate values (rad, m; file order) of a configuration of [`Self::model`].
    /// Locked coordinates report their default.
    pub fn coordinates_of(&self, q: &[Element]) -> Vec<f64> {
        let qe = self.model.configuration_to_euler(&self.euler, q);
        self.coordinates
            .iter()
            .map(
                |c| match c.joint.as_deref().and_then(|j| self.euler.joint_index(j)) {
                    Some(j) => {
                        let v = match &qe[j] {
                            Element::SO2(r) => r.angle(),
                            Element::R(d) => *d,
                            _ => 0.0,
                        };
                        (v - c.intercept) / c.slope
                    }
                    None => c.default,
                },
            )
            .collect()
    }

    /// An empty `.mot` table with one column per coordinate (OpenSim names, `inDegrees=yes`),
    /// to fill with [`Self::push_mot_row`] and write with [`crate::mot::write_mot`].
    pub fn mot_table(&self) -> crate::JointAngleTable {
        crate::JointAngleTable {
            columns: self.coordinates.iter().map(|c| c.name.clone()).collect(),
            time: Vec::new(),
            values: Vec::new(),
            in_degrees: true,
        }
    }

    /// Appends the coordinates of configuration `q` at `time` to `table` (degrees for angles,
    /// metres for translations).
    pub fn push_mot_row(&self, table: &mut crate::JointAngleTable, time: f64, q: &[Element]) {
        table.time.push(time);
        for (v, c) in self.coordinates_of(q).into_iter().zip(&self.coordinates) {
            table
                .values
                .push(if c.translational { v } else { v.to_degrees() });
        }
    }

    /// The configuration of [`Self::model`] at OpenSim coordinate values `values` (rad, m),
    /// given by name; coordinates not named take their default.
    pub fn configuration_at(&self, values: &HashMap<String, f64>) -> Vec<Element> {
        let mut qe = self.euler.zero_configuration();
        for c in &self.coordinates {
            let Some(j) = c.joint.as_deref().and_then(|j| self.euler.joint_index(j)) else {
                continue;
            };
            let v = values.get(&c.name).copied().unwrap_or(c.default);
            let x = c.slope * v + c.intercept;
            qe[j] = match self.euler.joints[j].kind {
                JointKind::Revolute { .. } => Element::SO2(SO2::exp(x)),
                _ => Element::R(x),
            };
        }
        self.euler.configuration_to_lie(&self.model, &qe)
    }

    /// This model with the markers of a marker set (e.g. `gait2392_Scale_MarkerSet.xml`) added;
    /// a marker whose name the model already has is replaced.
    pub fn with_marker_set(self, set: &[OsimMarker]) -> Result<OsimModel, IoError> {
        let mut layout = lgekf_core::model::SensorLayout::default();
        for s in set {
            let m_t_b = self.body_offsets.get(&s.body).ok_or_else(|| {
                IoError::new(format!("marker '{}': unknown body '{}'", s.name, s.body))
            })?;
            // Eq. O1: body-frame location into the link (joint child) frame.
            let p = m_t_b.act(&s.location);
            layout.markers.push(lgekf_core::model::MarkerSpec {
                name: s.name.clone(),
                link: s.body.clone(),
                position: [p.x, p.y, p.z],
            });
        }
        let mut model = self.model;
        model
            .markers
            .retain(|m| !set.iter().any(|s| s.name == m.name));
        let mut fixed_markers = self.fixed_markers.clone();
        fixed_markers.retain(|f| !set.iter().any(|s| &s.name == f));
        fixed_markers.extend(set.iter().filter(|s| s.fixed).map(|s| s.name.clone()));
        let model = model.with_layout(&layout).map_err(model_err)?;
        let euler = model.try_euler(EulerOrder::XYZ).map_err(model_err)?;
        Ok(OsimModel {
            model,
            euler,
            fixed_markers,
            ..self
        })
    }
}

/// What [`OsimModel::place_markers`] did.
#[derive(Clone, Debug, PartialEq)]
pub struct PlacementReport {
    /// Markers moved (seen in the static trial, not `fixed`).
    pub moved: usize,
    /// RMS marker fit (m) of the static pose with the model's markers as they were: of the
    /// initial fit (the filter's, unweighted), then weighted by the marker weights at the solved
    /// pose (eq. O3).
    pub rms: Vec<f64>,
    /// Levenberg–Marquardt iterations of the weighted solve.
    pub iterations: usize,
    /// Largest distance (m) a marker moved.
    pub largest_move: f64,
    /// The static pose (OpenSim coordinate values, rad/m, file order).
    pub pose: Vec<f64>,
}

/// How [`OsimModel::place_markers`] weighs the static pose (OpenSim's marker-placer task set).
#[derive(Clone, Debug, PartialEq)]
pub struct PlacementOptions {
    /// Marker weights by name (OpenSim `IKMarkerTask` weights, see [`read_ik_tasks`]); weight 0
    /// leaves a marker out of the pose (it is still moved).
    pub weights: HashMap<String, f64>,
    /// Weight of a marker `weights` does not name.
    pub default_weight: f64,
    /// Weight (per rad², against marker weights per m²) pulling every unlocked rotational
    /// coordinate outside the floating base to its `default_value` (the placer's coordinate
    /// tasks; a standing subject is near the default pose). 0 turns it off.
    pub prior_weight: f64,
    /// OpenSim `IKCoordinateTask`s by coordinate name: `(weight, value)`, value in rad/m,
    /// `None` for the coordinate's default. A named coordinate takes its task instead of
    /// `prior_weight` (any coordinate, the floating base's included).
    pub coordinate_tasks: HashMap<String, (f64, Option<f64>)>,
    /// Huber threshold (m) of the marker residuals: beyond it a marker counts linearly, so that
    /// a generic marker far from its subject's place does not tilt the pose. `INFINITY` = plain
    /// least squares.
    pub huber: f64,
}

/// Iteration cap of the weighted static solve (eq. O3).
const MAX_ITERATIONS: usize = 500;

/// A floating-base rotation whose axis is within 25° of the vertical is the heading (eq. O3).
const HEADING_COS: f64 = 0.906_307_787_036_649_9;

impl Default for PlacementOptions {
    /// Every marker weight 1, prior weight 1 (the scale of the coordinate tasks of OpenSim's
    /// shipped scale setups: 1–10 per rad² against marker weights 1–100 per m²), Huber
    /// threshold 5 cm.
    fn default() -> Self {
        PlacementOptions {
            weights: HashMap::new(),
            default_weight: 1.0,
            prior_weight: 1.0,
            coordinate_tasks: HashMap::new(),
            huber: 0.05,
        }
    }
}

/// The tasks of an OpenSim IK task set (`Tasks_IK.xml`, or the `IKTaskSet` of a scale setup's
/// `MarkerPlacer`), as [`PlacementOptions`] wants them.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct IkTasks {
    /// `IKMarkerTask` name → `weight`, 0 where `apply` is false.
    pub markers: HashMap<String, f64>,
    /// Applied `IKCoordinateTask`s: name → `(weight, value)`, value `None` for
    /// `default_value`, `value` (rad/m) for `manual_value`.
    pub coordinates: HashMap<String, (f64, Option<f64>)>,
}

impl IkTasks {
    /// Filter marker weights ([`Filter::set_marker_weights`], eq. W1) in the order of `markers`:
    /// each task's weight over the median weight of the applied marker tasks, so a typical marker
    /// keeps `marker_std`; a marker without a task gets OpenSim's default weight 1 (relative to
    /// the same median), one whose task is not applied 0 (ignored).
    ///
    /// [`Filter::set_marker_weights`]: lgekf_core::filter::Filter::set_marker_weights
    pub fn marker_weights<'a>(&self, markers: impl IntoIterator<Item = &'a str>) -> Vec<f64> {
        let mut applied: Vec<f64> = self
            .markers
            .values()
            .copied()
            .filter(|w| *w > 0.0)
            .collect();
        applied.sort_by(f64::total_cmp);
        let median = applied.get(applied.len() / 2).copied().unwrap_or(1.0);
        markers
            .into_iter()
            .map(|m| self.markers.get(m).copied().unwrap_or(1.0) / median)
            .collect()
    }
}

/// Reads an OpenSim IK task set (see [`IkTasks`]); a `from_file` coordinate task is an error.
pub fn read_ik_tasks(path: impl AsRef<Path>) -> Result<IkTasks, IoError> {
    let path = path.as_ref();
    let text = read_file_text(path)?;
    let doc = Document::parse(&text).map_err(|e| xml_err(e).in_file(path))?;
    let mut out = IkTasks::default();
    for t in doc
        .descendants()
        .filter(|d| d.has_tag_name("IKMarkerTask") || d.has_tag_name("IKCoordinateTask"))
    {
        let name = name_of(t);
        let kind = t.tag_name().name();
        let what = format!("{kind} '{name}'");
        let apply = text_of(t, "apply").is_none_or(|a| !a.eq_ignore_ascii_case("false"));
        let w = numbers(t, "weight", &what)
            .map_err(|e| e.in_file(path))?
            .first()
            .copied()
            .unwrap_or(1.0);
        if w < 0.0 {
            return Err(IoError::new(format!("{what}: negative weight {w}")).in_file(path));
        }
        if kind == "IKMarkerTask" {
            out.markers.insert(name, if apply { w } else { 0.0 });
            continue;
        }
        if !apply {
            continue;
        }
        let value = match text_of(t, "value_type")
            .as_deref()
            .unwrap_or("default_value")
        {
            "default_value" => None,
            "manual_value" => Some(
                numbers(t, "value", &what)
                    .map_err(|e| e.in_file(path))?
                    .first()
                    .copied()
                    .unwrap_or(0.0),
            ),
            other => {
                return Err(IoError::new(format!(
                    "{what}: value_type '{other}' is not supported (default_value, manual_value)"
                ))
                .in_file(path))
            }
        };
        out.coordinates.insert(name, (w, value));
    }
    if out.markers.is_empty() && out.coordinates.is_empty() {
        return Err(IoError::new("no <IKMarkerTask> or <IKCoordinateTask> elements").in_file(path));
    }
    Ok(out)
}

impl OsimModel {
    /// Marker placement from a static trial, as OpenSim's ScaleTool marker placer: (1) the
    /// static pose is solved with the model's markers as they are, from the mean of the static
    /// frames, by the filter's initial fit and then weighted Levenberg–Marquardt on the Euler
    /// form (eq. O3: `min Σᵢ wᵢ·ρ(‖zᵢ − hᵢ(q)‖) + λ·Σ_c (q_c − q̄_c)²`, ρ Huber, `q̄` the
    /// defaults, `options`); (2) every seen marker that is not `fixed` is moved to where it was
    /// measured at that pose, in its link frame (eq. O5: `r = R_Lᵀ·(z − p_L)`).
    pub fn place_markers(
        &self,
        static_trial: &crate::MarkerTrajectory,
        options: &PlacementOptions,
    ) -> Result<(OsimModel, PlacementReport), IoError> {
        use lgekf_core::filter::{Filter, FilterConfig};
        use lgekf_core::kinematics::{
            forward_kinematics, marker_jacobians, marker_positions, Data,
        };
        let bad = |m: String| IoError::new(format!("marker placement: {m}"));
        if !(options.prior_weight >= 0.0 && options.default_weight >= 0.0 && options.huber > 0.0)
            || options
                .weights
                .values()
                .any(|w| !(*w >= 0.0 && w.is_finite()))
            || options
                .coordinate_tasks
                .values()
                .any(|(w, v)| !(*w >= 0.0 && w.is_finite()) || v.is_some_and(|v| !v.is_finite()))
        {
            return Err(bad(
                "weights must be finite and ≥ 0, the Huber threshold > 0".into(),
            ));
        }
        let names: Vec<&str> = self.model.markers.iter().map(|m| m.name.as_str()).collect();
        let t = static_trial.select(&names);
        let n = names.len();
        let mut mean = vec![f64::NAN; 3 * n];
        for i in 0..n {
            let seen: Vec<[f64; 3]> = (0..t.frames)
                .filter_map(|k| t.point(k, i))
                .filter(|p| p.iter().all(|v| v.is_finite()))
                .collect();
            if !seen.is_empty() {
                for e in 0..3 {
                    mean[3 * i + e] = seen.iter().map(|p| p[e]).sum::<f64>() / seen.len() as f64;
                }
            }
        }
        let weight: Vec<f64> = (0..n)
            .map(|i| {
                if mean[3 * i].is_finite() {
                    options
                        .weights
                        .get(names[i])
                        .copied()
                        .unwrap_or(options.default_weight)
                } else {
                    0.0
                }
            })
            .collect();
        // (1a) the filter's initial fit: a robust start for the floating base and the limbs.
        let model = &self.model;
        let mut filter = Filter::new(std::sync::Arc::new(model.clone()), FilterConfig::default())
            .map_err(|e| bad(e.to_string()))?;
        let fit = filter
            .initialize_from_markers(&mean)
            .map_err(|e| bad(format!("static pose: {e}")))?;
        let euler = &self.euler;
        if euler.markers.len() != n {
            return Err(bad("the Euler form lost markers".into()));
        }
        let mut qe = model.configuration_to_euler(euler, filter.configuration());
        // (1b) weighted LM on the Euler form (one scalar per joint).
        let dof = euler.dof;
        // (joint, column, target joint value, weight per joint-unit²)
        let mut prior: Vec<(usize, usize, f64, f64)> = Vec::new();
        for name in options.coordinate_tasks.keys() {
            if !self.coordinates.iter().any(|c| &c.name == name) {
                return Err(bad(format!(
                    "a coordinate task names '{name}', not a coordinate"
                )));
            }
        }
        {
            // World axes at the zero pose: the heading (a floating-base rotation about OpenSim's
            // vertical y) has no neutral value.
            let mut zero = Data::new(euler);
            forward_kinematics(euler, &mut zero, &euler.zero_configuration());
            for c in &self.coordinates {
                let Some(j) = c.joint.as_deref().and_then(|j| euler.joint_index(j)) else {
                    continue;
                };
                let lie = euler.joints[j].lie_joint.0;
                let heading = matches!(model.joints[lie].kind, JointKind::Floating)
                    && match &euler.joints[j].kind {
                        JointKind::Revolute { axis } => {
                            (zero.world_R_moving[j] * axis).y.abs() > HEADING_COS
                        }
                        _ => true,
                    };
                let col = euler.joints[j].offset;
                let target = |v: f64| c.slope * v + c.intercept;
                if let Some(&(w, v)) = options.coordinate_tasks.get(&c.name) {
                    let v = v.unwrap_or(c.default);
                    prior.push((j, col, target(v), w / (c.slope * c.slope)));
                } else if options.prior_weight > 0.0 && !c.translational && !heading {
                    let w = options.prior_weight / (c.slope * c.slope);
                    prior.push((j, col, target(c.default), w));
                }
            }
        }
        let value = |q: &Element| match q {
            Element::SO2(r) => r.angle(),
            Element::R(d) => *d,
            _ => 0.0,
        };
        let mut data = Data::new(euler);
        // Cost, gradient system (JᵀWJ, JᵀWr) at qe; Huber as IRLS weights.
        let system = |qe: &[Element], data: &mut Data, want_jac: bool| {
            forward_kinematics(euler, data, qe);
            marker_positions(euler, data);
            if want_jac {
                marker_jacobians(euler, data);
            }
            let mut cost = 0.0;
            let mut a = nalgebra::DMatrix::<f64>::zeros(dof, dof);
            let mut g = nalgebra::DVector::<f64>::zeros(dof);
            for i in 0..n {
                if weight[i] == 0.0 {
                    continue;
                }
                let z = Vec3::new(mean[3 * i], mean[3 * i + 1], mean[3 * i + 2]);
                let r = z - data.marker_world[i];
                let d = r.norm();
                let (rho, w) = if d <= options.huber {
                    (d * d, 1.0)
                } else {
                    (options.huber * (2.0 * d - options.huber), options.huber / d)
                };
                cost += weight[i] * rho;
                if want_jac {
                    let h = data.marker_jac.rows(3 * i, 3);
                    let wi = weight[i] * w;
                    a += wi * h.transpose() * h;
                    g += wi * h.transpose() * r;
                }
            }
            for &(j, col, target, w) in &prior {
                let mut e = target - value(&qe[j]);
                if matches!(qe[j], Element::SO2(_)) {
                    e = (e + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU)
                        - std::f64::consts::PI;
                }
                cost += w * e * e;
                if want_jac {
                    a[(col, col)] += w;
                    g[col] += w * e;
                }
            }
            (cost, a, g)
        };
        let wsum: f64 = weight.iter().sum::<f64>().max(f64::MIN_POSITIVE);
        let step = |qe: &[Element], dx: &nalgebra::DVector<f64>| -> Vec<Element> {
            qe.iter()
                .zip(&euler.joints)
                .map(|(q, j)| match q {
                    _ if j.kind.dof() == 0 => *q,
                    Element::SO2(r) => Element::SO2(SO2::exp(r.angle() + dx[j.offset])),
                    Element::R(d) => Element::R(d + dx[j.offset]),
                    other => *other,
                })
                .collect()
        };
        let (mut cost, mut a, mut g) = system(&qe, &mut data, true);
        let mut mu = 1e-3;
        let mut iterations = 0;
        for _ in 0..MAX_ITERATIONS {
            iterations += 1;
            let mut m = a.clone();
            for k in 0..dof {
                m[(k, k)] += mu * (a[(k, k)] + 1e-9);
            }
            let Some(ch) = m.cholesky() else {
                mu *= 10.0;
                continue;
            };
            let dx = ch.solve(&g);
            let trial = step(&qe, &dx);
            let (c2, _, _) = system(&trial, &mut data, false);
            if c2 < cost {
                let done = cost - c2 < 1e-10 * cost.max(1e-12) || dx.amax() < 1e-9;
                qe = trial;
                (cost, a, g) = system(&qe, &mut data, true);
                mu = (mu / 3.0).max(1e-9);
                if done {
                    break;
                }
            } else {
                mu *= 4.0;
                if mu > 1e8 {
                    break;
                }
            }
        }
        let mut data_e = data;
        // (2) move the markers at the solved pose (eq. O5), in the Lie form's link frames.
        let q = euler.configuration_to_lie(model, &qe);
        let mut out = model.clone();
        let mut data = Data::new(&out);
        forward_kinematics(&out, &mut data, &q);
        let mut moved = 0;
        let mut largest_move: f64 = 0.0;
        for (i, m) in out.markers.iter_mut().enumerate() {
            let z = Vec3::new(mean[3 * i], mean[3 * i + 1], mean[3 * i + 2]);
            if !z.iter().all(|v| v.is_finite()) || self.fixed_markers.contains(&m.name) {
                continue;
            }
            let r = data.world_R_link[m.link].transpose() * (z - data.world_p_link[m.link]);
            largest_move = largest_move.max((r - m.position).norm());
            m.position = r;
            moved += 1;
        }
        let pose = self.coordinates_of(&q);
        let euler_out = out.try_euler(EulerOrder::XYZ).map_err(model_err)?;
        let wfit = {
            forward_kinematics(euler, &mut data_e, &qe);
            marker_positions(euler, &mut data_e);
            let s: f64 = (0..n)
                .filter(|&i| weight[i] > 0.0)
                .map(|i| {
                    let z = Vec3::new(mean[3 * i], mean[3 * i + 1], mean[3 * i + 2]);
                    weight[i] * (z - data_e.marker_world[i]).norm_squared()
                })
                .sum();
            (s / wsum).sqrt()
        };
        Ok((
            OsimModel {
                model: out,
                euler: euler_out,
                ..self.clone()
            },
            PlacementReport {
                moved,
                rms: vec![fit.rms, wfit],
                iterations,
                largest_move,
                pose,
            },
        ))
    }
}

// ---------------------------------------------------------------- coordinates in a URDF

/// `true`/`false` for an attribute.
fn flag(b: bool) -> &'static str {
    if b {
        "true"
    } else {
        "false"
    }
}

impl OsimModel {
    /// `model` (this model's Lie form or a calibration of it, with the same joints) as URDF +
    /// layout ([`Model::to_urdf`]) with the coordinate table added as top-level
    /// `<lgekf_coordinate name joint translational lower upper default locked slope intercept/>`
    /// elements (file order; `joint` absent for a locked coordinate), which URDF readers ignore
    /// and [`osim_from_urdf_str`] reads back, so that `track` on the URDF writes the same `.mot`.
    pub fn calibrated_urdf(&self, model: &Model) -> (String, lgekf_core::model::SensorLayout) {
        let (mut urdf, layout) = model.to_urdf();
        let mut table = String::new();
        for c in &self.coordinates {
            let esc = |s: &str| {
                s.replace('&', "&amp;")
                    .replace('"', "&quot;")
                    .replace('<', "&lt;")
            };
            let joint = c
                .joint
                .as_deref()
                .map(|j| format!(" joint=\"{}\"", esc(j)))
                .unwrap_or_default();
            table.push_str(&format!(
                "  <lgekf_coordinate name=\"{}\"{joint} translational=\"{}\" lower=\"{}\" \
                 upper=\"{}\" default=\"{}\" locked=\"{}\" slope=\"{}\" intercept=\"{}\"/>\n",
                esc(&c.name),
                flag(c.translational),
                c.range.lower,
                c.range.upper,
                c.default,
                flag(c.locked),
                c.slope,
                c.intercept
            ));
        }
        if let Some(at) = urdf.rfind("</robot>") {
            urdf.insert_str(at, &table);
        }
        (urdf, layout)
    }
}

/// The OpenSim coordinates a URDF written by [`OsimModel::calibrated_urdf`] carries, attached to
/// `model` (that URDF loaded, in Lie form): `None` when the URDF has no `<lgekf_coordinate>`.
/// An error when an element lacks a field or names a joint the model's Euler form lacks.
pub fn osim_from_urdf_str(text: &str, model: Model) -> Result<Option<OsimModel>, IoError> {
    if !text.contains("<lgekf_coordinate") {
        return Ok(None);
    }
    let doc = Document::parse(text).map_err(xml_err)?;
    let euler = model.try_euler(EulerOrder::XYZ).map_err(model_err)?;
    let mut coordinates = Vec::new();
    for n in doc
        .root_element()
        .children()
        .filter(|c| c.has_tag_name("lgekf_coordinate"))
    {
        let name = n
            .attribute("name")
            .ok_or_else(|| IoError::new("an <lgekf_coordinate> has no name"))?
            .to_string();
        let bad = |key: &str| {
            IoError::new(format!(
                "<lgekf_coordinate name=\"{name}\">: '{key}' missing or not a finite number / \
                 true / false"
            ))
        };
        let num = |key: &str| -> Result<f64, IoError> {
            n.attribute(key)
                .and_then(|v| v.trim().parse::<f64>().ok())
                .filter(|v| v.is_finite())
                .ok_or_else(|| bad(key))
        };
        let boolean = |key: &str| -> Result<bool, IoError> {
            match n.attribute(key) {
                Some("true") => Ok(true),
                Some("false") => Ok(false),
                _ => Err(bad(key)),
            }
        };
        let joint = n.attribute("joint").map(str::to_string);
        if let Some(j) = &joint {
            if euler.joint_index(j).is_none() {
                return Err(IoError::new(format!(
                    "<lgekf_coordinate name=\"{name}\">: the model has no joint '{j}'"
                )));
            }
        }
        let slope = num("slope")?;
        if slope == 0.0 {
            return Err(bad("slope"));
        }
        coordinates.push(OsimCoordinate {
            translational: boolean("translational")?,
            range: Limits {
                lower: num("lower")?,
                upper: num("upper")?,
            },
            default: num("default")?,
            locked: boolean("locked")?,
            joint,
            slope,
            intercept: num("intercept")?,
            name,
        });
    }
    Ok(Some(OsimModel {
        model,
        euler,
        coordinates,
        warnings: Vec::new(),
        body_offsets: HashMap::new(),
        fixed_markers: Vec::new(),
    }))
}

#[cfg(test)]
mod tests {
    use super::*;

    const TWO_LINK: &str = r#"<OpenSimDocument Version="40000"><Model name="m">
      <Ground name="ground"/>
      <BodySet><objects><Body name="a"/><Body name="b"/></objects></BodySet>
      <JointSet><objects>
        <FreeJoint name="free"><socket_parent_frame>/ground</socket_parent_frame>
          <socket_child_frame>a</socket_child_frame>
          <coordinates><Coordinate name="rx"/><Coordinate name="ry"/><Coordinate name="rz"/>
            <Coordinate name="tx"/><Coordinate name="ty"/><Coordinate name="tz"/></coordinates>
        </FreeJoint>
        <PinJoint name="pin"><socket_parent_frame>a_off</socket_parent_frame>
          <socket_child_frame>b</socket_child_frame>
          <coordinates><Coordinate name="elbow"><range>-1 2</range></Coordinate></coordinates>
          <frames><PhysicalOffsetFrame name="a_off"><socket_parent>/bodyset/a</socket_parent>
            <translation>0 -0.3 0</translation><orientation>0 0 0</orientation></PhysicalOffsetFrame></frames>
        </PinJoint>
      </objects></JointSet>
      <MarkerSet><objects><Marker name="M"><socket_parent_frame>/bodyset/b</socket_parent_frame>
        <location>0.1 0 0</location></Marker></objects></MarkerSet>
    </Model></OpenSimDocument>"#;

    #[test]
    fn standard_joints_and_offset_frames_build_the_expected_tree() {
        let m = read_osim_str(TWO_LINK).unwrap();
        assert_eq!(m.model.dof, 7);
        let pin = m.model.require_joint("elbow").unwrap();
        assert!((m.model.joints[pin].origin.t - Vec3::new(0.0, -0.3, 0.0)).norm() < 1e-12);
        assert_eq!(
            m.model.joints[pin].limits,
            Some(Limits {
                lower: -1.0,
                upper: 2.0
            })
        );
        assert_eq!(m.model.markers.len(), 1);
        let q = m.configuration_at(&HashMap::from([("elbow".to_string(), 0.5)]));
        let c = m.coordinates_of(&q);
        let k = m
            .coordinates
            .iter()
            .position(|c| c.name == "elbow")
            .unwrap();
        assert!((c[k] - 0.5).abs() < 1e-12);
    }

    #[test]
    fn coupler_constraints_are_listed_with_their_size() {
        let text = TWO_LINK.replace(
            "<MarkerSet>",
            "<ConstraintSet><objects><CoordinateCouplerConstraint name=\"c\">\
             <coupled_coordinates_function><LinearFunction><coefficients>0.5 0</coefficients>\
             </LinearFunction></coupled_coordinates_function>\
             <independent_coordinate_names>elbow</independent_coordinate_names>\
             <dependent_coordinate_name>rx</dependent_coordinate_name>\
             </CoordinateCouplerConstraint></objects></ConstraintSet><MarkerSet>",
        );
        let m = read_osim_str(&text).unwrap();
        assert_eq!(m.warnings.len(), 1);
        assert!(
            m.warnings[0].contains("'rx' follows 'elbow'"),
            "{}",
            m.warnings[0]
        );
        assert!(m.warnings[0].contains("1.5000"), "{}", m.warnings[0]);
    }

    #[test]
    fn bad_documents_are_clear_errors() {
        let bad = |text: &str, needle: &str| {
            let e = read_osim_str(text).unwrap_err().to_string();
            assert!(e.contains(needle), "{e}");
        };
        bad("<OpenSimDocument><Model", "malformed XML");
        bad(
            &TWO_LINK.replace("PinJoint", "EllipsoidJoint"),
            "unsupported joint type",
        );
        bad(
            &TWO_LINK.replace("<range>-1 2</range>", "<range>-1 x</range>"),
            "not a finite number",
        );
        bad(
            &TWO_LINK.replace("/bodyset/a</socket_parent>", "/bodyset/zz</socket_parent>"),
            "names no body",
        );
        bad(
            &TWO_LINK
                .replace("<JointSet>", "<Nope>")
                .replace("</JointSet>", "</Nope>"),
            "no <JointSet>",
        );
    }
}
