//! biorbd `.bioMod` models (pyomeca) as lgekf models, so that biorbd users can bring theirs.
//!
//! # The file
//!
//! ```text
//! version 4
//! gravity 0 0 -9.81
//! variables
//!     $thigh 0.42
//! endvariables
//! segment Pelvis
//!     rt 0 0 0 xyz 0 0 1.0        // rx ry rz (rad), their sequence, translation (m)
//!     translations xyz
//!     rotations xyz
//!     ranges -1 1  -1 1  0 2  -pi pi  -pi/2 pi/2  -pi pi
//! endsegment
//! segment Thigh
//!     parent Pelvis
//!     RTinMatrix 1
//!     RT
//!         1 0 0 0.09
//!         0 1 0 0
//!         0 0 1 -0.05
//!         0 0 0 1
//!     rotations xyz
//! endsegment
//! marker Knee
//!     parent Thigh
//!     position 0.04 0 -$thigh
//! endmarker
//! imu ThighImu
//!     parent Thigh
//!     rt 0 0 0 xyz 0.03 -0.03 -0.2
//! endimu
//! ```
//!
//! The reader follows biorbd's own (`ModelReader.cpp`): whitespace-separated words, keywords in
//! any case, `//` and `/* … */` comments. A number may be an expression of numbers, `pi`,
//! `$variables` (from `variables … endvariables`), `+ − * /` and parentheses, written without
//! spaces (`-pi/2-pi/6`). Read: `version` (1–4, first), `gravity`, `variables`, `segment`
//! (`parent`, `rt`/`RT` as a 4×4 matrix when `RTinMatrix 1` — the default before version 3 —
//! else `rx ry rz seq tx ty tz` with `R = R_seq[0](rx)·R_seq[1](ry)·R_seq[2](rz)`,
//! `translations`, `rotations` (letters of `xyz`, or `q` for a quaternion ball joint),
//! `ranges`/`rangesQ`), `marker` (`parent`, `position`, `technical`, `anatomical`) and `imu`
//! (`parent`, `rt`/`RT`, `RTinMatrix`, `technical`, `anatomical`). Mass, inertia, meshes and
//! the like are read and dropped; muscles, via points, contacts, loop constraints, actuators
//! and other `X … endX` blocks are skipped whole, and unknown words inside a segment are
//! ignored, as biorbd does. A parent must be defined before it is used; `root` (the default)
//! is the ground.
//!
//! # The model ([`BioMod::euler_model`], [`BioMod::lie_model`])
//!
//! biorbd places a segment at `parent_T_segment = RT · T(translations) · R(rotations)`: the
//! translations are along the axes of the `RT` frame, then the rotations follow in sequence,
//! each about the axis of the frame the previous one produced (`rotations xyz` is
//! `Rx(q0)·Ry(q1)·Rz(q2)`). The Euler model is exactly that: link `root` (index 0) is the ground,
//! each segment is a chain of prismatic then revolute joints named as biorbd names its dofs
//! (`Pelvis_TransX`, `Pelvis_RotZ`, …) whose first joint carries `RT` (a segment without dofs is
//! a fixed joint named after the segment), the segment's link is named after it and the links
//! between its joints `<segment>_link0`, …. `ranges` become joint limits.
//!
//! The Lie form fuses a segment's three rotations about distinct axes into a spherical joint
//! named after the segment, and three distinct translations followed by three such rotations
//! (a free segment, e.g. the pelvis) into a floating joint. `rotations q` (biorbd's quaternion
//! joint, 4 coordinates) is a spherical joint in the Lie form and the rotations `x, y, z` in the
//! Euler form; it counts 3 dofs here. IMUs are placed at their `RT`
//! (`link_T_sensor`); the `fromMarkers` IMU definition is not supported (an error).

use std::collections::HashMap;
use std::path::Path;

use super::asf::{ChainBuilder, Part};
use super::{read_file_text, IoError, Location};
use lgekf_core::lie::{Mat3, Vec3, SE3, SO3};
use lgekf_core::model::{Imu, JointKind, Limits, Marker, Model, ModelError};

/// A `segment … endsegment` block.
#[derive(Clone, Debug, PartialEq)]
pub struct BioSegment {
    /// Name.
    pub name: String,
    /// Parent segment; `None` for the ground (`root`).
    pub parent: Option<String>,
    /// `parent_T_segment` before the dofs (`RT`).
    pub rt: SE3,
    /// Translation dofs, letters of `xyz` in order (empty: none).
    pub translations: String,
    /// Rotation dofs, letters of `xyz` in order, `q` for a quaternion (empty: none).
    pub rotations: String,
    /// `ranges` as given, one per coordinate (translations, then rotations; 4 for `q`).
    pub ranges: Vec<Limits>,
    /// Line of the `segment` keyword.
    pub line: usize,
}

impl BioSegment {
    /// Degrees of freedom (a quaternion counts 3).
    pub fn dof(&self) -> usize {
        self.translations.len()
            + if self.rotations == "q" {
                3
            } else {
                self.rotations.len()
            }
    }
}

/// A `marker … endmarker` block.
#[derive(Clone, Debug, PartialEq)]
pub struct BioMarker {
    /// Name.
    pub name: String,
    /// Segment; `None` for the ground.
    pub parent: Option<String>,
    /// Position in the segment frame (m).
    pub position: Vec3,
    /// `technical` (default true).
    pub technical: bool,
    /// `anatomical` (default false).
    pub anatomical: bool,
}

/// An `imu … endimu` block.
#[derive(Clone, Debug, PartialEq)]
pub struct BioImu {
    /// Name.
    pub name: String,
    /// Segment; `None` for the ground.
    pub parent: Option<String>,
    /// `segment_T_sensor`.
    pub rt: SE3,
    /// `technical` (default true).
    pub technical: bool,
    /// `anatomical` (default false).
    pub anatomical: bool,
}

/// A bioMod file's kinematic content (see the module docs).
#[derive(Clone, Debug, PartialEq)]
pub struct BioMod {
    /// Model name: the file stem, `biomod` for in-memory text.
    pub name: String,
    /// `version`.
    pub version: u32,
    /// `gravity`, when given (m/s², model frame).
    pub gravity: Option<Vec3>,
    /// Segments in file order (parents first).
    pub segments: Vec<BioSegment>,
    /// Markers in file order.
    pub markers: Vec<BioMarker>,
    /// IMUs in file order.
    pub imus: Vec<BioImu>,
}

impl BioMod {
    /// Degrees of freedom of all segments.
    pub fn dof(&self) -> usize {
        self.segments.iter().map(BioSegment::dof).sum()
    }

    /// The Euler model (revolute and prismatic joints only), exactly biorbd's kinematics; see the
    /// module docs for names and frames.
    pub fn euler_model(&self) -> Result<Model, ModelError> {
        let mut b = ChainBuilder::default();
        let mut link_of: HashMap<&str, usize> = HashMap::new();
        let ground = b.add_link("root".into());
        let link = |parent: &Option<String>, links: &HashMap<&str, usize>, what, name: &str| {
            match parent {
                None => Ok(ground),
                Some(p) => {
                    links
                        .get(p.as_str())
                        .copied()
                        .ok_or_else(|| ModelError::UnknownSensorLink {
                            what,
                            sensor: name.to_string(),
                            link: p.clone(),
                        })
                }
            }
        };
        for s in &self.segments {
            let parent = link(&s.parent, &link_of, "segment", &s.name)?;
            let quaternion = s.rotations == "q";
            let rot_axes = if quaternion {
                "xyz"
            } else {
                s.rotations.as_str()
            };
            let n_trans = s.translations.len();
            let mut parts: Vec<Part> = Vec::new();
            let mut used: Vec<String> = Vec::new();
            let mut unique = |base: String| {
                let mut name = base.clone();
                let mut k = 2;
                while used.contains(&name) {
                    name = format!("{base}{k}");
                    k += 1;
                }
                used.push(name.clone());
                name
            };
            for (k, c) in s.translations.chars().enumerate() {
                let axis = axis_of(c);
                let name = unique(format!("{}_Trans{}", s.name, c.to_ascii_uppercase()));
                let limits = s.ranges.get(k).copied();
                parts.push(Part::new(name, JointKind::Prismatic { axis }, limits));
            }
            for (k, c) in rot_axes.chars().enumerate() {
                let axis = axis_of(c);
                let name = unique(format!("{}_Rot{}", s.name, c.to_ascii_uppercase()));
                let limits = if quaternion {
                    None
                } else {
                    s.ranges.get(n_trans + k).copied()
                };
                parts.push(Part::new(name, JointKind::Revolute { axis }, limits));
            }
            let rot_distinct = rot_axes.len() == 3 && all_distinct(rot_axes);
            let groups = if rot_distinct && n_trans == 3 && all_distinct(&s.translations) {
                vec![(0, 6)]
            } else if rot_distinct {
                vec![(n_trans, 3)]
            } else {
                Vec::new()
            };
            let end = b.chain(
                parent,
                &s.name,
                &s.name,
                s.rt,
                Mat3::identity(),
                parts,
                &groups,
            );
            link_of.insert(s.name.as_str(), end);
        }
        let mut markers = Vec::with_capacity(self.markers.len());
        for m in &self.markers {
            markers.push(Marker {
                name: m.name.clone(),
                link: link(&m.parent, &link_of, "marker", &m.name)?,
                position: m.position,
            });
        }
        let mut imus = Vec::with_capacity(self.imus.len());
        for m in &self.imus {
            imus.push(Imu {
                name: m.name.clone(),
                link: link(&m.parent, &link_of, "IMU", &m.name)?,
                link_T_sensor: m.rt,
            });
        }
        b.finish(self.name.clone(), markers, imus)
    }

    /// The Lie form: [`BioMod::euler_model`] with 3-rotation segments fused into spherical
    /// joints and free segments into floating joints.
    pub fn lie_model(&self) -> Result<Model, ModelError> {
        self.euler_model()?.try_lie()
    }
}

fn axis_of(c: char) -> Vec3 {
    match c.to_ascii_lowercase() {
        'x' => Vec3::x(),
        'y' => Vec3::y(),
        _ => Vec3::z(),
    }
}

fn all_distinct(s: &str) -> bool {
    let b = s.as_bytes();
    (0..b.len()).all(|i| (i + 1..b.len()).all(|k| b[i] != b[k]))
}

// ---------------------------------------------------------------- tokens

struct Token<'a> {
    text: &'a str,
    line: usize,
}

/// Words of `text` with their lines, comments (`//`, `/* */`) removed.
fn tokenize(text: &str) -> Result<Vec<Token<'_>>, IoError> {
    let mut out = Vec::new();
    let mut in_block: Option<usize> = None;
    for (i, raw) in text.lines().enumerate() {
        let ln = i + 1;
        let mut rest = raw;
        loop {
            if in_block.is_some() {
                match rest.find("*/") {
                    Some(p) => {
                        in_block = None;
                        rest = &rest[p + 2..];
                    }
                    None => break,
                }
            }
            let line_comment = rest.find("//");
            let block = rest.find("/*");
            let cut = match (line_comment, block) {
                (Some(a), Some(b)) => a.min(b),
                (Some(a), None) => a,
                (None, Some(b)) => b,
                (None, None) => rest.len(),
            };
            for w in rest[..cut].split_whitespace() {
                out.push(Token { text: w, line: ln });
            }
            if block == Some(cut) && line_comment != Some(cut) {
                in_block = Some(ln);
                rest = &rest[cut + 2..];
                continue;
            }
            break;
        }
    }
    if let Some(ln) = in_block {
        return Err(err(ln, "a `/*` comment is never closed"));
    }
    Ok(out)
}

fn err(line: usize, problem: impl Into<String>) -> IoError {
    IoError::new(problem).at(Location::Line(line))
}

struct Cursor<'a> {
    toks: Vec<Token<'a>>,
    pos: usize,
    vars: HashMap<String, f64>,
}

impl<'a> Cursor<'a> {
    fn next(&mut self) -> Option<(&'a str, usize)> {
        let t = self.toks.get(self.pos)?;
        self.pos += 1;
        Some((t.text, t.line))
    }

    fn last_line(&self) -> usize {
        self.toks
            .get(self.pos.saturating_sub(1))
            .or_else(|| self.toks.last())
            .map_or(1, |t| t.line)
    }

    fn word(&mut self, what: &str) -> Result<(&'a str, usize), IoError> {
        let line = self.last_line();
        self.next().ok_or_else(|| {
            err(
                line,
                format!("truncated bioMod: the file ends where {what} was expected"),
            )
        })
    }

    fn number(&mut self, what: &str) -> Result<f64, IoError> {
        let (w, line) = self.word(what)?;
        let x = eval(w, &self.vars).map_err(|e| err(line, format!("{what}: `{w}`: {e}")))?;
        if !x.is_finite() {
            return Err(err(line, format!("{what}: `{w}` is not finite")));
        }
        Ok(x)
    }

    fn vec3(&mut self, what: &str) -> Result<Vec3, IoError> {
        Ok(Vec3::new(
            self.number(what)?,
            self.number(what)?,
            self.number(what)?,
        ))
    }

    fn numbers(&mut self, n: usize, what: &str) -> Result<Vec<f64>, IoError> {
        (0..n).map(|_| self.number(what)).collect()
    }

    fn boolean(&mut self, what: &str) -> Result<bool, IoError> {
        let (w, line) = self.word(what)?;
        match w.to_ascii_lowercase().as_str() {
            "1" | "true" => Ok(true),
            "0" | "false" => Ok(false),
            _ => Err(err(line, format!("{what}: `{w}` is not 0/1/true/false"))),
        }
    }

    /// `RT`: a 4×4 matrix (row-major) or `rx ry rz seq tx ty tz`.
    fn rt(&mut self, in_matrix: bool, what: &str) -> Result<SE3, IoError> {
        let line = self.last_line();
        if in_matrix {
            let m = self.numbers(16, what)?;
            let r = Mat3::new(m[0], m[1], m[2], m[4], m[5], m[6], m[8], m[9], m[10]);
            let last = [m[12], m[13], m[14], m[15]];
            if (last[0].abs() + last[1].abs() + last[2].abs() + (last[3] - 1.0).abs()) > 1e-6 {
                return Err(err(
                    line,
                    format!("{what}: the last row of the RT matrix is {last:?}, not 0 0 0 1"),
                ));
            }
            // biorbd accepts a rotation within 1e-4 (squared norm); project it onto SO(3).
            if (r.transpose() * r - Mat3::identity()).amax() > 1e-4 || r.determinant() <= 0.0 {
                return Err(err(
                    line,
                    format!("{what}: the RT matrix's 3×3 block is not a rotation"),
                ));
            }
            Ok(SE3::new(SO3::from_matrix(&r), Vec3::new(m[3], m[7], m[11])))
        } else {
            let angles = self.vec3(what)?;
            let (seq, sl) = self.word(what)?;
            let lower = seq.to_ascii_lowercase();
            if lower.len() != 3 || !lower.chars().all(|c| matches!(c, 'x' | 'y' | 'z')) {
                let hint = if eval(seq, &self.vars).is_ok() {
                    " (a 4×4 matrix needs `RTinMatrix 1` before it)"
                } else {
                    ""
                };
                return Err(err(
                    sl,
                    format!("{what}: `{seq}` is not a sequence of three axes such as `xyz`{hint}"),
                ));
            }
            let t = self.vec3(what)?;
            let r = lower
                .chars()
                .zip(angles.iter())
                .fold(Mat3::identity(), |r, (c, &a)| {
                    r * SO3::from_axis_angle(&axis_of(c), a).matrix()
                });
            Ok(SE3::new(SO3::from_matrix_unchecked(r), t))
        }
    }
}

// ---------------------------------------------------------------- expressions

/// Evaluates a biorbd number: an expression of numbers, `pi`, `$variables`, `+ − * /` and
/// parentheses.
fn eval(s: &str, vars: &HashMap<String, f64>) -> Result<f64, String> {
    let mut p = Expr {
        b: s.as_bytes(),
        s,
        i: 0,
        vars,
        depth: 0,
    };
    let v = p.sum()?;
    if p.i != p.b.len() {
        return Err(format!("unexpected `{}`", &s[p.i..]));
    }
    Ok(v)
}

struct Expr<'a> {
    b: &'a [u8],
    s: &'a str,
    i: usize,
    vars: &'a HashMap<String, f64>,
    depth: usize,
}

impl Expr<'_> {
    fn peek(&self) -> Option<u8> {
        self.b.get(self.i).copied()
    }

    fn sum(&mut self) -> Result<f64, String> {
        let mut v = self.product()?;
        while let Some(c @ (b'+' | b'-')) = self.peek() {
            self.i += 1;
            let r = self.product()?;
            v = if c == b'+' { v + r } else { v - r };
        }
        Ok(v)
    }

    fn product(&mut self) -> Result<f64, String> {
        let mut v = self.factor()?;
        while let Some(c @ (b'*' | b'/')) = self.peek() {
            self.i += 1;
            let r = self.factor()?;
            v = if c == b'*' { v * r } else { v / r };
        }
        Ok(v)
    }

    fn factor(&mut self) -> Result<f64, String> {
        self.depth += 1;
        if self.depth > 200 {
            return Err("expression nested too deeply".into());
        }
        let v = match self.peek() {
            None => Err("missing a number".into()),
            Some(b'-') => {
                self.i += 1;
                self.factor().map(|x| -x)
            }
            Some(b'+') => {
                self.i += 1;
                self.factor()
            }
            Some(b'(') => {
                self.i += 1;
                let v = self.sum()?;
                if self.peek() != Some(b')') {
                    return Err("missing `)`".into());
                }
                self.i += 1;
                Ok(v)
            }
            Some(c) if c.is_ascii_digit() || c == b'.' => {
                let start = self.i;
                while let Some(c) = self.peek() {
                    let exp_sign = (c == b'+' || c == b'-')
                        && self.i > start
                        && matches!(self.b[self.i - 1], b'e' | b'E');
                    if c.is_ascii_digit() || c == b'.' || c == b'e' || c == b'E' || exp_sign {
                        self.i += 1;
                    } else {
                        break;
                    }
                }
                let t = &self.s[start..self.i];
                t.parse::<f64>()
                    .map_err(|_| format!("`{t}` is not a number"))
            }
            Some(c) if c.is_ascii_alphabetic() || c == b'$' || c == b'_' => {
                let start = self.i;
                self.i += 1;
                while let Some(c) = self.peek() {
                    if c.is_ascii_alphanumeric() || c == b'_' {
                        self.i += 1;
                    } else {
                        break;
                    }
                }
                let name = &self.s[start..self.i];
                if name.eq_ignore_ascii_case("pi") {
                    Ok(std::f64::consts::PI)
                } else {
                    self.vars
                        .get(name)
                        .copied()
                        .ok_or_else(|| format!("unknown name `{name}`"))
                }
            }
            Some(_) => Err(format!("unexpected `{}`", &self.s[self.i..])),
        };
        self.depth -= 1;
        v
    }
}

// ---------------------------------------------------------------- parsing

/// Reads a bioMod file (see the module docs). The model is named after the file stem.
pub fn read_biomod(path: impl AsRef<Path>) -> Result<BioMod, IoError> {
    let path = path.as_ref();
    let text = read_file_text(path)?;
    let mut m = read_biomod_str(&text).map_err(|e| e.in_file(path))?;
    if let Some(stem) = path.file_stem().and_then(|s| s.to_str()) {
        m.name = stem.to_string();
    }
    Ok(m)
}

/// Words that start a top-level block: met inside another block they mean its end is missing.
const MAIN_TAGS: [&str; 6] = ["segment", "marker", "imu", "mimu", "variables", "version"];

fn check_not_main(tag: &str, line: usize, block: &str, name: &str) -> Result<(), IoError> {
    if MAIN_TAGS.contains(&tag) {
        return Err(err(
            line,
            format!("`{tag}` inside {block} `{name}`: its `end{block}` is missing"),
        ));
    }
    Ok(())
}

/// Reads bioMod text held in memory (see [`read_biomod`]).
pub fn read_biomod_str(text: &str) -> Result<BioMod, IoError> {
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let toks = tokenize(text)?;
    let mut c = Cursor {
        toks,
        pos: 0,
        vars: HashMap::new(),
    };
    let version = match c.next() {
        Some((w, _)) if w.eq_ignore_ascii_case("version") => {
            let (v, line) = c.word("the version number")?;
            match v.parse::<u32>() {
                Ok(n @ 1..=4) => n,
                _ => return Err(err(line, format!("bioMod version `{v}` is not 1 to 4"))),
            }
        }
        Some((w, line)) => {
            return Err(err(
                line,
                format!("not a bioMod file: it starts with `{w}`, not `version`"),
            ))
        }
        None => return Err(IoError::new("not a bioMod file: it is empty")),
    };
    let mut model = BioMod {
        name: "biomod".into(),
        version,
        gravity: None,
        segments: Vec::new(),
        markers: Vec::new(),
        imus: Vec::new(),
    };
    let defined = |m: &BioMod, parent: &str| m.segments.iter().any(|s| s.name == parent);

    while let Some((tag, line)) = c.next() {
        let lower = tag.to_ascii_lowercase();
        match lower.as_str() {
            "segment" => {
                let (name, _) = c.word("a segment name")?;
                if defined(&model, name) || name.eq_ignore_ascii_case("root") {
                    return Err(err(
                        line,
                        format!("segment `{name}` is defined twice or named root"),
                    ));
                }
                let s = read_segment(&mut c, &model, name, line, version)?;
                model.segments.push(s);
            }
            "marker" => {
                let (name, _) = c.word("a marker name")?;
                let mut m = BioMarker {
                    name: name.to_string(),
                    parent: None,
                    position: Vec3::zeros(),
                    technical: true,
                    anatomical: false,
                };
                loop {
                    let (t, tl) = c.word(&format!("`endmarker` of marker `{name}`"))?;
                    let t = t.to_ascii_lowercase();
                    match t.as_str() {
                        "endmarker" => break,
                        "parent" => m.parent = parent_of(&mut c, &model, name)?,
                        "position" => m.position = c.vec3("marker position")?,
                        "technical" => m.technical = c.boolean("technical")?,
                        "anatomical" => m.anatomical = c.boolean("anatomical")?,
                        "axestoremove" => {
                            c.word("axestoremove")?;
                        }
                        _ => check_not_main(&t, tl, "marker", name)?,
                    }
                }
                model.markers.push(m);
            }
            "imu" | "mimu" => {
                if lower == "mimu" && version >= 4 {
                    return Err(err(line, "`mimu` is `imu` since bioMod version 4"));
                }
                let (name, _) = c.word("an IMU name")?;
                let mut in_matrix = version < 3;
                let mut imu = BioImu {
                    name: name.to_string(),
                    parent: None,
                    rt: SE3::identity(),
                    technical: true,
                    anatomical: false,
                };
                loop {
                    let (t, tl) = c.word(&format!("`endimu` of IMU `{name}`"))?;
                    let t = t.to_ascii_lowercase();
                    match t.as_str() {
                        "endimu" | "endmimu" => break,
                        "parent" => imu.parent = parent_of(&mut c, &model, name)?,
                        "rtinmatrix" => in_matrix = c.boolean("RTinMatrix")?,
                        "rt" => imu.rt = c.rt(in_matrix, "IMU RT")?,
                        "technical" => imu.technical = c.boolean("technical")?,
                        "anatomical" => imu.anatomical = c.boolean("anatomical")?,
                        "frommarkers" => {
                            return Err(err(
                                tl,
                                format!("IMU `{name}`: `fromMarkers` is not supported"),
                            ))
                        }
                        _ => check_not_main(&t, tl, "imu", name)?,
                    }
                }
                model.imus.push(imu);
            }
            "gravity" => model.gravity = Some(c.vec3("gravity")?),
            "variables" => loop {
                let (v, vl) = c.word("`endvariables`")?;
                if v.eq_ignore_ascii_case("endvariables") {
                    break;
                }
                if v.starts_with('$') {
                    let x = c.number(&format!("variable {v}"))?;
                    if c.vars.insert(v.to_string(), x).is_some() {
                        return Err(err(vl, format!("variable `{v}` is defined twice")));
                    }
                }
            },
            "version" => return Err(err(line, "a second `version`")),
            _ => {
                // Another block (muscle, viapoint, contact, …): skip to its end tag when there
                // is one, else skip the word (biorbd ignores unknown words).
                let end = format!("end{lower}");
                if let Some(k) =
                    (c.pos..c.toks.len()).find(|&k| c.toks[k].text.eq_ignore_ascii_case(&end))
                {
                    c.pos = k + 1;
                }
            }
        }
    }
    Ok(model)
}

/// Reads a `parent` value: `root` (the ground) or an already defined segment.
fn parent_of(c: &mut Cursor<'_>, m: &BioMod, of: &str) -> Result<Option<String>, IoError> {
    let (p, line) = c.word("a parent name")?;
    if p.eq_ignore_ascii_case("root") {
        return Ok(None);
    }
    if !m.segments.iter().any(|s| s.name == p) {
        return Err(err(
            line,
            format!("`{of}`: parent segment `{p}` is not defined before it"),
        ));
    }
    Ok(Some(p.to_string()))
}

fn read_segment(
    c: &mut Cursor<'_>,
    model: &BioMod,
    name: &str,
    line: usize,
    version: u32,
) -> Result<BioSegment, IoError> {
    let mut s = BioSegment {
        name: name.to_string(),
        parent: None,
        rt: SE3::identity(),
        translations: String::new(),
        rotations: String::new(),
        ranges: Vec::new(),
        line,
    };
    let mut in_matrix = version < 3;
    let n_q = |s: &BioSegment, quat_len: usize| {
        s.translations.len()
            + if s.rotations == "q" {
                quat_len
            } else {
                s.rotations.len()
            }
    };
    loop {
        let (t, tl) = c.word(&format!("`endsegment` of segment `{name}`"))?;
        let t = t.to_ascii_lowercase();
        match t.as_str() {
            "endsegment" => break,
            "parent" => s.parent = parent_of(c, model, name)?,
            "translations" => {
                let (w, wl) = c.word("translations")?;
                let w = w.to_ascii_lowercase();
                if w.is_empty()
                    || !w.chars().all(|ch| matches!(ch, 'x' | 'y' | 'z'))
                    || !all_distinct(&w)
                {
                    return Err(err(
                        wl,
                        format!(
                            "segment `{name}`: translations `{w}` are not distinct letters of xyz"
                        ),
                    ));
                }
                s.translations = w;
            }
            "rotations" => {
                let (w, wl) = c.word("rotations")?;
                let w = w.to_ascii_lowercase();
                if w != "q" && (w.is_empty() || !w.chars().all(|ch| matches!(ch, 'x' | 'y' | 'z')))
                {
                    return Err(err(
                        wl,
                        format!(
                            "segment `{name}`: rotations `{w}` are neither letters of xyz nor q"
                        ),
                    ));
                }
                s.rotations = w;
            }
            "ranges" | "rangesq" => {
                let n = n_q(&s, 4);
                let v = c.numbers(2 * n, "ranges")?;
                s.ranges = v
                    .chunks(2)
                    .map(|p| Limits {
                        lower: p[0],
                        upper: p[1],
                    })
                    .collect();
                if let Some(l) = s.ranges.iter().find(|l| l.lower > l.upper) {
                    return Err(err(
                        tl,
                        format!("segment `{name}`: range {} > {}", l.lower, l.upper),
                    ));
                }
            }
            "rangesqdot" | "rangesqddot" => {
                let n = n_q(&s, 3);
                c.numbers(2 * n, &t)?;
            }
            "mass" | "forceplate" | "externalforceindex" => {
                c.number(&t)?;
            }
            "inertia" | "inertiamatrix" => {
                c.numbers(9, "inertia")?;
            }
            "inertia_xxyyzz" | "com" | "centerofmass" | "mesh" | "patch" | "meshscale"
            | "meshcolor" => {
                c.numbers(3, &t)?;
            }
            "meshfile" => {
                c.word("a mesh file")?;
            }
            "meshrt" => {
                c.rt(false, "meshrt")?;
            }
            "rtinmatrix" => in_matrix = c.boolean("RTinMatrix")?,
            "rt" => s.rt = c.rt(in_matrix, "segment RT")?,
            _ => check_not_main(&t, tl, "segment", name)?,
        }
    }
    if !s.ranges.is_empty() && s.ranges.len() != n_q(&s, 4) {
        return Err(err(
            line,
            format!(
                "segment `{name}`: {} ranges for {} coordinates (ranges must follow translations \
                 and rotations)",
                s.ranges.len(),
                n_q(&s, 4)
            ),
        ));
    }
    Ok(s)
}
