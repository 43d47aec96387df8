//! URDF loading: links and joints through `urdf-rs`; a strict `quick-xml` pass before it checks
//! the document and every number that `urdf-rs` reads for us (it drops unparsable tokens and
//! accepts `NaN`), reads the `<limit>` bounds and the `<sensor>` elements `urdf-rs` does not read,
//! and hands `urdf-rs` only the kinematic skeleton; then revolute-triple → SO(3) fusion.
//!
//! The reading rules are documented on [`Model::from_urdf_str`].

use std::collections::{HashMap, HashSet};
use std::path::Path;

use quick_xml::events::{BytesStart, Event};
use quick_xml::Reader;

use super::build::{
    build, check_vec, common_prefix_name, fold_chain, orthogonal, unique_name, Parts,
    ZERO_TRANSLATION,
};
use super::{
    CoupledTranslation, CouplingFunction, CubicSpline, EulerSpec, FusedLink, Imu, Joint, JointKind,
    Limits, Link, Marker, Model, ModelError, Representation,
};
use crate::lie::{Mat3, Vec3, SE3, SO3};

/// How to read a URDF.
#[derive(Clone, Debug)]
pub struct UrdfOptions {
    /// Put a virtual root link `world` and a floating joint `world_to_<root>` above the URDF
    /// root (human URDFs start at a fixed pelvis). Default `false`.
    pub floating_base: bool,
    /// Fuse revolute triples into spherical joints (and a 3-prismatic + 3-revolute root chain
    /// into a floating joint). Default `true`.
    pub fuse: bool,
}

impl Default for UrdfOptions {
    fn default() -> Self {
        UrdfOptions {
            floating_base: false,
            fuse: true,
        }
    }
}

impl Model {
    /// Loads a URDF document.
    ///
    /// What is read, and how:
    /// - The root element must be `<robot>` (its `name` is optional). Its `<link name>` and
    ///   `<joint name type>` children are read, with the joint's `<parent link>`, `<child link>`,
    ///   `<origin xyz rpy>`, `<axis xyz>` and `<limit lower upper>`; everything else (link
    ///   geometry and inertia, joint dynamics, `<gazebo>`, `<transmission>`, …) is skipped.
    ///   Malformed XML, a missing required attribute or element, or a repeated joint child
    ///   element is a [`ModelError::Xml`].
    /// - Joint types: `fixed`; `revolute` and `continuous` → [`JointKind::Revolute`] (limits kept
    ///   for `revolute` when a `<limit>` element gives them); `prismatic` (limits kept);
    ///   `floating`; `spherical`; `planar` and any other type are an error.
    /// - A missing `<origin>` is the identity, a missing `xyz` or `rpy` is zero. A `<limit>`
    ///   without `lower` (`upper`) has 0 there; its `effort` and `velocity` are not read.
    /// - Axes are normalised; a zero axis on a revolute/prismatic joint is an error. A missing
    ///   `<axis>` means `1 0 0` (URDF default).
    /// - Every `xyz`/`rpy`/axis/limit attribute must hold exactly the expected count of finite
    ///   numbers (`NaN`, `inf` and unparsable text are errors, never dropped).
    /// - Who reads what: `urdf-rs` reads the links (names) and the joints (name, type, parent,
    ///   child, origin, axis; a `quat_xyzw` origin from URDF version 1.1 on). It is given the
    ///   skeleton only (the `<robot>`, `<link>` and `<joint>` tags and the joint's `<parent>`,
    ///   `<child>`, `<origin>` and `<axis>`): link geometry, inertia, materials and the joint's
    ///   other elements are not read, so they cannot fail the load. The strict pass reads the
    ///   `<limit>` bounds (`urdf-rs` cannot tell an absent bound from 0 and requires `effort` and
    ///   `velocity`, which are not used here) and the sensors.
    /// - Sensors: top-level `<sensor name type>` with `<parent link>` and `<origin xyz rpy>`; only
    ///   the types `gyroscope` and `accelerometer` are read, others (cameras, …) are ignored, as are
    ///   `<sensor>` elements inside `<gazebo>`. A gyroscope and an accelerometer on the same link
    ///   with the same origin become one [`Imu`] named by their common name with the `_gyro` /
    ///   `_accelerometer` suffix stripped (`Pelvis_gyro` + `Pelvis_accelerometer` → `Pelvis`). An
    ///   unpaired sensor still becomes an IMU, under its full name. `link_T_sensor` is the origin.
    /// - Fusion ([`UrdfOptions::fuse`]): three revolute joints in a row whose intermediate links
    ///   have one child joint and no sensor, with zero translation in the 2nd and 3rd origins and
    ///   mutually orthogonal axes (after folding the intermediate origin rotations into the axes)
    ///   become one spherical joint named by the common prefix of the three names
    ///   (`jRightShoulder_rotx/roty/rotz` → `jRightShoulder`, else the first name), with the first
    ///   origin, `post = O₂·O₃` and an [`EulerSpec`] holding the folded axes, the three names and
    ///   limits. Chains are matched greedily from the root down, so four revolute joints in a row
    ///   fuse the first three. Three prismatic then three revolute joints hanging from the root
    ///   become one floating joint. Pairs stay revolute pairs. The removed links are listed in
    ///   [`Model::fused_links`].
    /// - [`UrdfOptions::floating_base`] adds the link `world` above the URDF root, unless the
    ///   root's only joint is already floating (the base floats: nothing to add); otherwise a
    ///   URDF that already has a link of that name is a duplicate-name error.
    /// - lgekf's extensions (written by [`Model::to_urdf`], ignored by other URDF readers):
    ///   `<lgekf_coupling axis="x y z" knots="…" values="…"/>` (or `slope="k" intercept="b"`)
    ///   inside a revolute joint, one per term of its coupled translation (eq. C1; a cubic spline
    ///   of the angle, eq. C3, or a line); `<lgekf_fused name="…"/>` inside the first part of a
    ///   fused chain names the fused joint. A joint with a coupled translation is never fused.
    pub fn from_urdf_str(text: &str, opts: &UrdfOptions) -> Result<Model, ModelError> {
        let scan = scan_xml(text)?;
        for j in &scan.joints {
            check_joint(j)?;
        }
        let robot =
            urdf_rs::read_from_string(&scan.skeleton(text)).map_err(|e| ModelError::Xml {
                message: format!("urdf-rs: {e}"),
            })?;
        if robot.joints.len() != scan.joints.len() {
            return Err(xml_error(format!(
                "urdf-rs read {} joints where the document has {}",
                robot.joints.len(),
                scan.joints.len()
            )));
        }
        let links: Vec<Link> = robot
            .links
            .iter()
            .map(|l| Link {
                name: l.name.clone(),
                parent_joint: None,
            })
            .collect();
        let mut link_of: HashMap<&str, usize> = HashMap::new();
        for (i, l) in robot.links.iter().enumerate() {
            link_of.entry(l.name.as_str()).or_insert(i);
        }
        let joints = robot
            .joints
            .iter()
            .zip(&scan.joints)
            .enumerate()
            .map(|(i, (uj, j))| {
                let mut joint = convert_joint(uj, j.limit, i, &link_of)?;
                if !j.coupling.is_empty() {
                    joint.coupling = Some(CoupledTranslation {
                        terms: j.coupling.clone(),
                    });
                }
                Ok(joint)
            })
            .collect::<Result<Vec<_>, ModelError>>()?;
        let fused_names: HashMap<String, String> = scan
            .joints
            .iter()
            .filter_map(|j| Some((j.name.clone(), j.fused_name.clone()?)))
            .collect();
        let imus = pair_sensors(&scan.sensors, &link_of)?;
        let mut model = build(Parts {
            name: robot.name,
            links,
            joints,
            markers: Vec::new(),
            imus,
            representation: Representation::Lie,
            lie_names: None,
            fused_links: Vec::new(),
        })?;
        if opts.floating_base {
            model = add_floating_base(model)?;
        }
        if opts.fuse {
            model = fuse_urdf(model, &fused_names)?;
        }
        Ok(model)
    }

    /// Reads and loads a URDF file; see [`Model::from_urdf_str`].
    pub fn from_urdf_file(path: impl AsRef<Path>, opts: &UrdfOptions) -> Result<Model, ModelError> {
        let path = path.as_ref();
        let text = super::error::read_model_file(path)?;
        Model::from_urdf_str(&text, opts)
    }
}

/// The checks of a joint that must come before `urdf-rs` sees it, so that their messages name the
/// joint: a `<parent>` and a `<child>`, and a type this crate reads.
fn check_joint(j: &JointScan) -> Result<(), ModelError> {
    for (tag, seen) in [("parent", j.has_parent), ("child", j.has_child)] {
        if !seen {
            return Err(xml_error(format!(
                "joint '{}' has no <{tag} link=\"...\"/> element",
                j.name
            )));
        }
    }
    // The types `urdf_rs::JointType` has; `planar` is read but not supported (`convert_joint`).
    const TYPES: [&str; 7] = [
        "fixed",
        "revolute",
        "continuous",
        "prismatic",
        "floating",
        "planar",
        "spherical",
    ];
    if !TYPES.contains(&j.kind.as_str()) {
        return Err(ModelError::UnsupportedJoint {
            joint: j.name.clone(),
            joint_type: j.kind.clone(),
        });
    }
    Ok(())
}

/// The joint `index` as `urdf-rs` read it, with its links resolved, its type mapped to a kind and
/// the `<limit>` bounds of the strict pass.
fn convert_joint(
    uj: &urdf_rs::Joint,
    limit: Option<[Option<f64>; 2]>,
    index: usize,
    link_of: &HashMap<&str, usize>,
) -> Result<Joint, ModelError> {
    let name = &uj.name;
    let parent =
        *link_of
            .get(uj.parent.link.as_str())
            .ok_or_else(|| ModelError::MissingParentLink {
                joint: name.clone(),
                link: uj.parent.link.clone(),
            })?;
    let child =
        *link_of
            .get(uj.child.link.as_str())
            .ok_or_else(|| ModelError::MissingChildLink {
                joint: name.clone(),
                link: uj.child.link.clone(),
            })?;
    let axis = || -> Result<Vec3, ModelError> {
        let a = Vec3::from(uj.axis.xyz.0);
        let n = a.norm();
        if n == 0.0 {
            return Err(ModelError::ZeroAxis {
                joint: name.clone(),
            });
        }
        Ok(a / n)
    };
    let limits = limit
        .filter(|[lower, upper]| lower.is_some() || upper.is_some())
        .map(|[lower, upper]| Limits {
            lower: lower.unwrap_or(0.0),
            upper: upper.unwrap_or(0.0),
        });
    use urdf_rs::JointType as T;
    let (kind, limits) = match uj.joint_type {
        T::Fixed => (JointKind::Fixed, None),
        T::Revolute => (JointKind::Revolute { axis: axis()? }, limits),
        T::Continuous => (JointKind::Revolute { axis: axis()? }, None),
        T::Prismatic => (JointKind::Prismatic { axis: axis()? }, limits),
        T::Floating => (JointKind::Floating, None),
        T::Spherical => (JointKind::Spherical, None),
        T::Planar => {
            return Err(ModelError::UnsupportedJoint {
                joint: name.clone(),
                joint_type: "planar".into(),
            })
        }
    };
    // `urdf-rs` turns a URDF 1.1 `quat_xyzw` into `rpy`; the strict pass has checked both.
    let (xyz, rpy) = (uj.origin.xyz.0, uj.origin.rpy.0);
    check_vec("joint", name, "origin xyz", &Vec3::from(xyz))?;
    check_vec("joint", name, "origin rpy", &Vec3::from(rpy))?;
    Ok(Joint {
        name: name.clone(),
        kind,
        parent,
        child,
        origin: SE3::from_xyz_rpy(&xyz, &rpy),
        post: Mat3::identity(),
        limits,
        euler: None,
        offset: 0,
        lie_joint: (index, 0),
        coupling: None,
    })
}

/// What the strict pass found, each list in document order.
#[derive(Default)]
struct Scan {
    /// Whether the root `<robot>` element has been seen.
    has_root: bool,
    /// The `<robot ...>` start tag as written.
    robot_tag: String,
    /// The top-level `<link ...>` start tags as written, made empty-element tags.
    links: Vec<String>,
    /// Top-level `<joint>` elements.
    joints: Vec<JointScan>,
    /// Top-level gyroscope and accelerometer `<sensor>` elements.
    sensors: Vec<SensorScan>,
}

impl Scan {
    /// The kinematic skeleton for `urdf-rs`: the tags it reads, as written in `text`, nothing else.
    fn skeleton(&self, text: &str) -> String {
        let mut out = String::with_capacity(text.len() / 2);
        out.push_str(&self.robot_tag);
        for l in &self.links {
            out.push_str(l);
        }
        for j in &self.joints {
            out.push_str(&j.tags);
            out.push_str("</joint>");
        }
        out.push_str("</robot>");
        out
    }
}

/// One top-level `<joint>` element as the strict pass saw it (its numbers already checked).
struct JointScan {
    name: String,
    /// The `type` attribute.
    kind: String,
    /// Whether it has a `<parent link>` / `<child link>`.
    has_parent: bool,
    has_child: bool,
    /// `<limit>` lower and upper (`None` = absent).
    limit: Option<[Option<f64>; 2]>,
    /// Its start tag and the `<parent>`, `<child>`, `<origin>`, `<axis>` tags, as written (made
    /// empty-element tags), for [`Scan::skeleton`].
    tags: String,
    /// Which of `origin`, `axis` it has (each may appear once).
    seen: [bool; 2],
    /// Its `<lgekf_coupling>` terms (axis normalised, function).
    coupling: Vec<(Vec3, CouplingFunction)>,
    /// Its `<lgekf_fused name>`: the name of the fused joint this joint starts.
    fused_name: Option<String>,
}

#[derive(Clone, Copy, PartialEq, Eq)]
enum SensorType {
    Gyroscope,
    Accelerometer,
}

struct SensorScan {
    name: String,
    kind: SensorType,
    link: Option<String>,
    xyz: [f64; 3],
    rpy: [f64; 3],
    quat_xyzw: Option<[f64; 4]>,
}

/// Where in the document the scanner is.
enum Context {
    Joint,
    Sensor,
    /// A sensor of a type that is not read.
    IgnoredSensor,
    Other,
}

/// One pass over the document with quick-xml: checks its structure and every number of the joints
/// and sensors, reads the sensors and the limit bounds, and keeps the skeleton's tags.
fn scan_xml(text: &str) -> Result<Scan, ModelError> {
    let mut reader = Reader::from_str(text);
    let mut depth = 0usize;
    let mut context = Context::Other;
    let mut scan = Scan::default();
    loop {
        let at = reader.buffer_position();
        let event = reader
            .read_event()
            .map_err(|e| xml_error(format!("at byte {}: {e}", reader.error_position())))?;
        // The element's tag as written (a start or empty-element tag for the events visited).
        let raw = text
            .get(at as usize..reader.buffer_position() as usize)
            .unwrap_or_default();
        let tag = Tag { at, raw };
        match event {
            Event::Eof => break,
            Event::Start(e) => {
                visit(&e, tag, depth, &mut context, &mut scan)?;
                depth += 1;
            }
            Event::Empty(e) => {
                visit(&e, tag, depth, &mut context, &mut scan)?;
                if depth == 1 {
                    context = Context::Other;
                }
            }
            Event::End(_) => {
                depth = depth.saturating_sub(1);
                if depth <= 1 {
                    context = Context::Other;
                }
            }
            Event::Text(t) if depth == 0 && !t.iter().all(u8::is_ascii_whitespace) => {
                return Err(xml_error(format!(
                    "at byte {at}: text outside the <robot> element"
                )));
            }
            _ => {}
        }
    }
    if depth != 0 {
        return Err(xml_error(
            "unexpected end of document (unclosed element)".into(),
        ));
    }
    if !scan.has_root {
        return Err(xml_error("the document has no <robot> element".into()));
    }
    Ok(scan)
}

/// Where an element starts in the document, and its tag as written.
#[derive(Clone, Copy)]
struct Tag<'a> {
    /// Byte offset of the `<`.
    at: u64,
    /// `<name attr="...">` or `<name attr="..."/>`.
    raw: &'a str,
}

impl Tag<'_> {
    /// The tag as an empty-element tag `<name attr="..."/>` (its content is not for `urdf-rs`).
    fn empty(&self) -> String {
        match self.raw.strip_suffix("/>") {
            Some(_) => self.raw.to_string(),
            None => format!("{}/>", self.raw.strip_suffix('>').unwrap_or(self.raw)),
        }
    }

    /// The tag as a start tag `<name attr="...">`.
    fn start(&self) -> String {
        match self.raw.strip_suffix("/>") {
            Some(open) => format!("{open}>"),
            None => self.raw.to_string(),
        }
    }
}

/// Handles one element, at `depth` (0 = `<robot>`).
fn visit(
    e: &BytesStart<'_>,
    tag: Tag<'_>,
    depth: usize,
    context: &mut Context,
    scan: &mut Scan,
) -> Result<(), ModelError> {
    match (depth, &*context) {
        (0, _) => root(e, tag, scan),
        (1, _) => {
            *context = top_level(e, tag, scan)?;
            Ok(())
        }
        (2, Context::Joint) => match scan.joints.last_mut() {
            Some(j) => joint_child(e, tag, j),
            None => Ok(()),
        },
        (2, Context::Sensor) => match scan.sensors.last_mut() {
            Some(s) => sensor_child(e, s),
            None => Ok(()),
        },
        _ => Ok(()),
    }
}

/// Checks that the root element is the one `<robot>`, and keeps its tag.
fn root(e: &BytesStart<'_>, tag: Tag<'_>, scan: &mut Scan) -> Result<(), ModelError> {
    let at = tag.at;
    if scan.has_root {
        return Err(xml_error(format!(
            "at byte {at}: a second root element after <robot>"
        )));
    }
    if e.local_name().as_ref() != b"robot" {
        let tag = String::from_utf8_lossy(e.name().as_ref()).into_owned();
        return Err(xml_error(format!(
            "at byte {at}: the root element is <{tag}>, not <robot>"
        )));
    }
    scan.has_root = true;
    attr(e, "name")?;
    scan.robot_tag = tag.start();
    Ok(())
}

/// Reads a child element of `<robot>` and says what its children are.
fn top_level(e: &BytesStart<'_>, tag: Tag<'_>, scan: &mut Scan) -> Result<Context, ModelError> {
    let at = tag.at;
    match e.local_name().as_ref() {
        b"link" => {
            required(e, "name", &format!("the <link> at byte {at}"))?;
            scan.links.push(tag.empty());
            Ok(Context::Other)
        }
        b"joint" => {
            let name = required(e, "name", &format!("the <joint> at byte {at}"))?;
            let kind = required(e, "type", &format!("joint '{name}'"))?;
            scan.joints.push(JointScan {
                name,
                kind,
                has_parent: false,
                has_child: false,
                limit: None,
                tags: tag.start(),
                seen: [false; 2],
                coupling: Vec::new(),
                fused_name: None,
            });
            Ok(Context::Joint)
        }
        b"sensor" => sensor(e, scan),
        _ => Ok(Context::Other),
    }
}

/// Reads a top-level `<sensor>` element if it is a gyroscope or an accelerometer.
fn sensor(e: &BytesStart<'_>, scan: &mut Scan) -> Result<Context, ModelError> {
    let name = attr(e, "name")?;
    let kind = attr(e, "type")?.unwrap_or_default().to_ascii_lowercase();
    let kind = match kind.as_str() {
        "gyroscope" | "gyro" => SensorType::Gyroscope,
        "accelerometer" | "accel" => SensorType::Accelerometer,
        _ => return Ok(Context::IgnoredSensor),
    };
    let name = name.ok_or_else(|| ModelError::InvalidSensor {
        sensor: format!("#{}", scan.sensors.len()),
        message: "the <sensor> element has no name".into(),
    })?;
    scan.sensors.push(SensorScan {
        name,
        kind,
        link: None,
        xyz: [0.0; 3],
        rpy: [0.0; 3],
        quat_xyzw: None,
    });
    Ok(Context::Sensor)
}

/// Checks a child element of a `<joint>` (each kind may appear once), reads its limit bounds and
/// keeps the tags `urdf-rs` reads.
fn joint_child(e: &BytesStart<'_>, tag: Tag<'_>, j: &mut JointScan) -> Result<(), ModelError> {
    let name = j.name.clone();
    let owner = |tag: &str| format!("the <{tag}> of joint '{name}'");
    let once = |tag: &str, seen: &mut bool| {
        if std::mem::replace(seen, true) {
            return Err(xml_error(format!(
                "joint '{name}' has more than one <{tag}> element"
            )));
        }
        Ok(())
    };
    match e.local_name().as_ref() {
        b"parent" => {
            once("parent", &mut j.has_parent)?;
            required(e, "link", &owner("parent"))?;
        }
        b"child" => {
            once("child", &mut j.has_child)?;
            required(e, "link", &owner("child"))?;
        }
        b"origin" => {
            once("origin", &mut j.seen[0])?;
            numbers::<3>(e, "xyz", "joint", &name, "origin xyz")?;
            numbers::<3>(e, "rpy", "joint", &name, "origin rpy")?;
            numbers::<4>(e, "quat_xyzw", "joint", &name, "origin quat_xyzw")?;
        }
        b"axis" => {
            once("axis", &mut j.seen[1])?;
            let xyz = numbers::<3>(e, "xyz", "joint", &name, "axis xyz")?;
            if xyz.is_none() {
                return Err(xml_error(format!(
                    "{} has no 'xyz' attribute",
                    owner("axis")
                )));
            }
        }
        b"limit" => {
            let mut seen = j.limit.is_some();
            once("limit", &mut seen)?;
            let lower = numbers::<1>(e, "lower", "joint", &name, "limit lower")?;
            let upper = numbers::<1>(e, "upper", "joint", &name, "limit upper")?;
            j.limit = Some([lower.map(|[x]| x), upper.map(|[x]| x)]);
            return Ok(());
        }
        b"lgekf_coupling" => {
            j.coupling.push(coupling_term(e, &name)?);
            return Ok(());
        }
        b"lgekf_fused" => {
            let mut seen = j.fused_name.is_some();
            once("lgekf_fused", &mut seen)?;
            j.fused_name = Some(required(e, "name", &owner("lgekf_fused"))?);
            return Ok(());
        }
        _ => return Ok(()),
    }
    j.tags.push_str(&tag.empty());
    Ok(())
}

/// One `<lgekf_coupling>` term of joint `joint`: its axis (normalised) and function.
fn coupling_term(e: &BytesStart<'_>, joint: &str) -> Result<(Vec3, CouplingFunction), ModelError> {
    let owner = format!("the <lgekf_coupling> of joint '{joint}'");
    let axis = numbers::<3>(e, "axis", "joint", joint, "lgekf_coupling axis")?
        .ok_or_else(|| xml_error(format!("{owner} has no 'axis' attribute")))?;
    let axis = Vec3::from(axis);
    let norm = axis.norm();
    if norm == 0.0 {
        return Err(xml_error(format!("{owner} has a zero axis")));
    }
    let list = |key: &str| -> Result<Option<Vec<f64>>, ModelError> {
        let Some(text) = attr(e, key)? else {
            return Ok(None);
        };
        text.split_whitespace()
            .map(|t| t.parse::<f64>().ok().filter(|x| x.is_finite()))
            .collect::<Option<Vec<f64>>>()
            .map(Some)
            .ok_or_else(|| ModelError::BadNumber {
                what: "joint",
                name: joint.to_string(),
                field: format!("lgekf_coupling {key}"),
                value: text.clone(),
            })
    };
    let f = match (list("knots")?, list("values")?) {
        (Some(x), Some(y)) => CouplingFunction::Spline(
            CubicSpline::new(x, y).map_err(|m| xml_error(format!("{owner}: {m}")))?,
        ),
        (None, None) => {
            let one = |key: &str| -> Result<f64, ModelError> {
                numbers::<1>(e, key, "joint", joint, &format!("lgekf_coupling {key}"))?
                    .map(|[x]| x)
                    .ok_or_else(|| {
                        xml_error(format!(
                            "{owner} has neither 'knots' + 'values' nor '{key}'"
                        ))
                    })
            };
            CouplingFunction::Linear {
                slope: one("slope")?,
                intercept: one("intercept")?,
            }
        }
        _ => {
            return Err(xml_error(format!(
                "{owner} needs both 'knots' and 'values'"
            )))
        }
    };
    Ok((axis / norm, f))
}

/// Reads a child element of a gyroscope or accelerometer `<sensor>`.
fn sensor_child(e: &BytesStart<'_>, s: &mut SensorScan) -> Result<(), ModelError> {
    let name = s.name.clone();
    match e.local_name().as_ref() {
        b"parent" => s.link = attr(e, "link")?,
        b"origin" => {
            if let Some(v) = numbers::<3>(e, "xyz", "sensor", &name, "origin xyz")? {
                s.xyz = v;
            }
            if let Some(v) = numbers::<3>(e, "rpy", "sensor", &name, "origin rpy")? {
                s.rpy = v;
            }
            s.quat_xyzw = numbers::<4>(e, "quat_xyzw", "sensor", &name, "origin quat_xyzw")?;
        }
        _ => {}
    }
    Ok(())
}

/// A [`ModelError::Xml`] with this message.
fn xml_error(message: String) -> ModelError {
    ModelError::Xml { message }
}

/// The unescaped value of attribute `key`, if present.
fn attr(e: &BytesStart<'_>, key: &str) -> Result<Option<String>, ModelError> {
    let bad = |err: &dyn std::fmt::Display| xml_error(format!("attribute '{key}': {err}"));
    match e.try_get_attribute(key) {
        Ok(Some(a)) => a
            .unescape_value()
            .map(|v| Some(v.into_owned()))
            .map_err(|err| bad(&err)),
        Ok(None) => Ok(None),
        Err(err) => Err(bad(&err)),
    }
}

/// Attribute `key`, which `owner` (named so in the message) must have.
fn required(e: &BytesStart<'_>, key: &str, owner: &str) -> Result<String, ModelError> {
    attr(e, key)?.ok_or_else(|| xml_error(format!("{owner} has no '{key}' attribute")))
}

/// Attribute `key` read as exactly `N` finite numbers separated by whitespace.
fn numbers<const N: usize>(
    e: &BytesStart<'_>,
    key: &str,
    what: &'static str,
    name: &str,
    field: &str,
) -> Result<Option<[f64; N]>, ModelError> {
    let Some(text) = attr(e, key)? else {
        return Ok(None);
    };
    let bad = || ModelError::BadNumber {
        what,
        name: name.to_string(),
        field: field.to_string(),
        value: text.clone(),
    };
    let mut out = [0.0; N];
    let mut count = 0;
    for token in text.split_whitespace() {
        let x: f64 = token.parse().map_err(|_| bad())?;
        if count < N {
            out[count] = x;
        }
        count += 1;
    }
    if count != N {
        return Err(bad());
    }
    if out.iter().any(|x| !x.is_finite()) {
        return Err(ModelError::NonFinite {
            what,
            name: name.to_string(),
            field: field.to_string(),
        });
    }
    Ok(Some(out))
}

/// The sensor name without its `_gyro` / `_accelerometer` suffix.
fn strip_sensor_suffix(name: &str) -> &str {
    for suffix in ["_gyroscope", "_gyro", "_accelerometer", "_accel", "_acc"] {
        if let Some(p) = name.strip_suffix(suffix) {
            if !p.is_empty() {
                return p;
            }
        }
    }
    name
}

/// Pairs gyroscopes with accelerometers (same link, same origin) into IMUs.
fn pair_sensors(
    sensors: &[SensorScan],
    link_of: &HashMap<&str, usize>,
) -> Result<Vec<Imu>, ModelError> {
    let mut links = Vec::with_capacity(sensors.len());
    for s in sensors {
        let link_name = s.link.as_deref().ok_or_else(|| ModelError::InvalidSensor {
            sensor: s.name.clone(),
            message: "no <parent link=\"...\"/>".into(),
        })?;
        let link = *link_of
            .get(link_name)
            .ok_or_else(|| ModelError::UnknownSensorLink {
                what: "sensor",
                sensor: s.name.clone(),
                link: link_name.to_string(),
            })?;
        if s.quat_xyzw.is_some() && s.rpy != [0.0; 3] {
            return Err(ModelError::InvalidSensor {
                sensor: s.name.clone(),
                message: "origin has both rpy and quat_xyzw".into(),
            });
        }
        links.push(link);
    }
    let same_place = |a: &SensorScan, b: &SensorScan| {
        let close = |x: &[f64], y: &[f64]| x.iter().zip(y).all(|(p, q)| (p - q).abs() <= 1e-12);
        close(&a.xyz, &b.xyz)
            && close(&a.rpy, &b.rpy)
            && match (a.quat_xyzw, b.quat_xyzw) {
                (None, None) => true,
                (Some(p), Some(q)) => close(&p, &q),
                _ => false,
            }
    };
    let mut used = vec![false; sensors.len()];
    let mut imus = Vec::new();
    for i in 0..sensors.len() {
        if used[i] {
            continue;
        }
        used[i] = true;
        let s = &sensors[i];
        let stem = strip_sensor_suffix(&s.name);
        let candidates: Vec<usize> = (i + 1..sensors.len())
            .filter(|&k| {
                !used[k]
                    && sensors[k].kind != s.kind
                    && links[k] == links[i]
                    && same_place(s, &sensors[k])
            })
            .collect();
        let partner = candidates
            .iter()
            .copied()
            .find(|&k| strip_sensor_suffix(&sensors[k].name) == stem)
            .or(candidates.first().copied());
        let name = match partner {
            Some(k) => {
                used[k] = true;
                let other = strip_sensor_suffix(&sensors[k].name);
                if other == stem {
                    stem.to_string()
                } else {
                    common_prefix_name(&[&s.name, &sensors[k].name])
                        .unwrap_or_else(|| s.name.clone())
                }
            }
            None => s.name.clone(),
        };
        let rot = match s.quat_xyzw {
            Some([x, y, z, w]) => {
                let n = (x * x + y * y + z * z + w * w).sqrt();
                if n == 0.0 {
                    return Err(ModelError::InvalidSensor {
                        sensor: s.name.clone(),
                        message: "zero quaternion".into(),
                    });
                }
                SO3::from_quaternion_wxyz(&[w / n, x / n, y / n, z / n])
            }
            None => SO3::from_rpy(s.rpy[0], s.rpy[1], s.rpy[2]),
        };
        imus.push(Imu {
            name,
            link: links[i],
            link_T_sensor: SE3::new(rot, Vec3::from(s.xyz)),
        });
    }
    Ok(imus)
}

/// Adds the virtual root `world` and the floating joint `world_to_<root>`; a model whose root
/// hangs its only joint on a floating one already has its floating base and is returned as is.
fn add_floating_base(m: Model) -> Result<Model, ModelError> {
    let mut root_joints = m.joints.iter().filter(|j| j.parent == 0);
    if let (Some(j), None) = (root_joints.next(), root_joints.next()) {
        if j.kind == JointKind::Floating {
            return Ok(m);
        }
    }
    let root = m.links[0].name.clone();
    let world = m.links.len();
    let mut links = m.links;
    links.push(Link {
        name: "world".into(),
        parent_joint: None,
    });
    let mut joints = Vec::with_capacity(m.joints.len() + 1);
    joints.push(Joint {
        name: format!("world_to_{root}"),
        kind: JointKind::Floating,
        parent: world,
        child: 0,
        origin: SE3::identity(),
        post: Mat3::identity(),
        limits: None,
        euler: None,
        offset: 0,
        lie_joint: (0, 0),
        coupling: None,
    });
    joints.extend(m.joints);
    build(Parts {
        name: m.name,
        links,
        joints,
        markers: m.markers,
        imus: m.imus,
        representation: Representation::Lie,
        lie_names: None,
        fused_links: m.fused_links,
    })
}

/// A chain of joints to replace by one spherical (3) or floating (6) joint.
pub(crate) struct FuseGroup {
    /// Joint indices, parent first; each joint's child is the next joint's parent.
    pub joints: Vec<usize>,
    pub name: String,
    pub spec: Option<EulerSpec>,
}

/// Finds the revolute triples (and a 3P3R chain at the root) and fuses them; a chain whose first
/// joint has an entry in `fused_names` (its `<lgekf_fused>`) takes that name.
fn fuse_urdf(m: Model, fused_names: &HashMap<String, String>) -> Result<Model, ModelError> {
    let nl = m.links.len();
    let mut n_children = vec![0usize; nl];
    let mut only_child = vec![usize::MAX; nl];
    for (i, j) in m.joints.iter().enumerate() {
        n_children[j.parent] += 1;
        only_child[j.parent] = i;
    }
    let mut has_sensor = vec![false; nl];
    for l in m
        .markers
        .iter()
        .map(|s| s.link)
        .chain(m.imus.iter().map(|s| s.link))
    {
        has_sensor[l] = true;
    }
    // The chain of `len` joints starting at `start`, if every intermediate link has exactly one
    // child joint and no sensor.
    let chain = |start: usize, len: usize| -> Option<Vec<usize>> {
        let mut c = vec![start];
        while c.len() < len {
            let link = m.joints[*c.last()?].child;
            if n_children[link] != 1 || has_sensor[link] {
                return None;
            }
            c.push(only_child[link]);
        }
        Some(c)
    };
    let is_rev = |j: usize| {
        matches!(m.joints[j].kind, JointKind::Revolute { .. }) && m.joints[j].coupling.is_none()
    };
    let is_pri = |j: usize| matches!(m.joints[j].kind, JointKind::Prismatic { .. });
    let fusable = |c: &[usize]| -> Option<Vec<Vec3>> {
        if c[1..]
            .iter()
            .any(|&j| m.joints[j].origin.t.norm() > ZERO_TRANSLATION)
        {
            return None;
        }
        let parts: Vec<&Joint> = c.iter().map(|&j| &m.joints[j]).collect();
        let (axes, _) = fold_chain(&parts);
        let n = axes.len();
        let ok = orthogonal(&axes[n - 3..]) && (n == 3 || orthogonal(&axes[..3]));
        ok.then_some(axes)
    };

    let mut used = vec![false; m.joints.len()];
    let mut found: Vec<(Vec<usize>, Vec<Vec3>)> = Vec::new();
    for start in 0..m.joints.len() {
        if m.joints[start].parent != 0 {
            continue;
        }
        let Some(c) = chain(start, 6) else { continue };
        let kinds = c[..3].iter().all(|&j| is_pri(j)) && c[3..].iter().all(|&j| is_rev(j));
        if !kinds {
            continue;
        }
        if let Some(axes) = fusable(&c) {
            c.iter().for_each(|&j| used[j] = true);
            found.push((c, axes));
            break;
        }
    }
    for start in 0..m.joints.len() {
        if used[start] || !is_rev(start) {
            continue;
        }
        let Some(c) = chain(start, 3) else { continue };
        if c.iter().any(|&j| used[j] || !is_rev(j)) {
            continue;
        }
        if let Some(axes) = fusable(&c) {
            c.iter().for_each(|&j| used[j] = true);
            found.push((c, axes));
        }
    }
    if found.is_empty() {
        return Ok(m);
    }

    let mut taken: HashSet<String> = m
        .joints
        .iter()
        .enumerate()
        .filter(|(i, _)| !used[*i])
        .map(|(_, j)| j.name.clone())
        .collect();
    let mut groups = Vec::with_capacity(found.len());
    let mut fused_links = m.fused_links.clone();
    for (c, axes) in found {
        let names: Vec<&str> = c.iter().map(|&j| m.joints[j].name.as_str()).collect();
        let base = fused_names
            .get(names[0])
            .cloned()
            .or_else(|| common_prefix_name(&names))
            .filter(|n| !taken.contains(n))
            .unwrap_or_else(|| names[0].to_string());
        let name = unique_name(&base, &taken);
        taken.insert(name.clone());
        for &j in &c[..c.len() - 1] {
            fused_links.push(FusedLink {
                link: m.links[m.joints[j].child].name.clone(),
                joint: name.clone(),
            });
        }
        let spec = EulerSpec {
            axes,
            names: names.iter().map(|n| n.to_string()).collect(),
            limits: c.iter().map(|&j| m.joints[j].limits).collect(),
        };
        groups.push(FuseGroup {
            joints: c,
            name,
            spec: Some(spec),
        });
    }
    fuse_groups(&m, &groups, fused_links)
}

/// Replaces each group's chain by one spherical or floating joint (origin of the first,
/// folded `post`), dropping the intermediate links, and builds the Lie model.
pub(crate) fn fuse_groups(
    m: &Model,
    groups: &[FuseGroup],
    fused_links: Vec<FusedLink>,
) -> Result<Model, ModelError> {
    let nl = m.links.len();
    let nj = m.joints.len();
    let mut removed = vec![false; nl];
    let mut group_of_first = vec![None; nj];
    let mut inner = vec![false; nj];
    for (g, grp) in groups.iter().enumerate() {
        let Some(&first) = grp.joints.first() else {
            continue;
        };
        group_of_first[first] = Some(g);
        for &j in &grp.joints[1..] {
            inner[j] = true;
        }
        for &j in &grp.joints[..grp.joints.len() - 1] {
            removed[m.joints[j].child] = true;
        }
    }
    let mut new_link = vec![usize::MAX; nl];
    let mut links = Vec::with_capacity(nl);
    for (i, l) in m.links.iter().enumerate() {
        if !removed[i] {
            new_link[i] = links.len();
            links.push(Link {
                name: l.name.clone(),
                parent_joint: None,
            });
        }
    }
    let mut joints = Vec::with_capacity(nj);
    for (i, j) in m.joints.iter().enumerate() {
        if inner[i] {
            continue;
        }
        let Some(g) = group_of_first[i] else {
            let mut j = j.clone();
            j.parent = new_link[j.parent];
            j.child = new_link[j.child];
            joints.push(j);
            continue;
        };
        let grp = &groups[g];
        let parts: Vec<&Joint> = grp.joints.iter().map(|&k| &m.joints[k]).collect();
        let (_, post) = fold_chain(&parts);
        let last = parts[parts.len() - 1];
        joints.push(Joint {
            name: grp.name.clone(),
            kind: if parts.len() == 6 {
                JointKind::Floating
            } else {
                JointKind::Spherical
            },
            parent: new_link[j.parent],
            child: new_link[last.child],
            origin: j.origin,
            post,
            limits: None,
            euler: grp.spec.clone(),
            offset: 0,
            lie_joint: (0, 0),
            coupling: None,
        });
    }
    let sensor_link = |what: &'static str, name: &str, l: usize| -> Result<usize, ModelError> {
        if removed[l] {
            let joint = groups
                .iter()
                .find(|g| g.joints.iter().any(|&k| m.joints[k].child == l))
                .map(|g| g.name.clone())
                .unwrap_or_default();
            return Err(ModelError::SensorOnRemovedLink {
                what,
                sensor: name.to_string(),
                link: m.links[l].name.clone(),
                joint,
            });
        }
        Ok(new_link[l])
    };
    let mut markers = Vec::with_capacity(m.markers.len());
    for s in &m.markers {
        markers.push(Marker {
            link: sensor_link("marker", &s.name, s.link)?,
            ..s.clone()
        });
    }
    let mut imus = Vec::with_capacity(m.imus.len());
    for s in &m.imus {
        imus.push(Imu {
            link: sensor_link("IMU", &s.name, s.link)?,
            ..s.clone()
        });
    }
    build(Parts {
        name: m.name.clone(),
        links,
        joints,
        markers,
        imus,
        representation: Representation::Lie,
        lie_names: None,
        fused_links,
    })
}
