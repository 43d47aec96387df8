//! Biovision hierarchy (BVH) export of estimated motion, so it opens in Blender, MotionBuilder or
//! a game engine, and a small BVH reader (hierarchy, frames and forward kinematics) to check it.
//!
//! # What is written
//! - `HIERARCHY`: one `JOINT` per link of the model's Lie form, named after the link. The `ROOT`
//!   is the child of a floating joint hanging from the fixed root link (the pelvis of a
//!   floating-base human; the fixed `world` link is left out), or the fixed root link itself.
//!   `OFFSET` is the joint origin's translation in the parent link frame; a leaf link ends in an
//!   `End Site` at the mean of its markers (or 5 cm along the parent-to-link direction when it
//!   has none), so every bone has a length.
//! - Channels: the root has `Xposition Yposition Zposition` and three rotations, every other
//!   joint three rotations (a prismatic or floating joint below the root adds position channels,
//!   whose values are added to its `OFFSET`). Rotations are `Zrotation Xrotation Yrotation`
//!   ([`BvhOrder::ZXY`], the common convention) or `Xrotation Yrotation Zrotation`, in degrees,
//!   applied in the listed order: `R = R_Z(a)·R_X(b)·R_Y(c)` for ZXY.
//! - `MOTION`: each frame holds, per joint, the link's rotation relative to its parent link
//!   (`parent_R_child`, including fixed URDF origin rotations) and the root's world position;
//!   forward kinematics of the BVH therefore reproduces the model's link origins exactly. Angles
//!   are continuous across frames (of the two Euler solutions of a rotation the one nearer the
//!   previous frame, unwrapped by whole turns) so that interpolating players stay smooth.
//! - Axes and units ([`BvhOptions`]): by default the z-up world of lgekf is turned into the
//!   y-up frame BVH tools expect (`x_bvh = y`, `y_bvh = z`, `z_bvh = x`: a subject facing +x
//!   faces +z in the file) and lengths are written in centimetres (import into Blender with
//!   scale 0.01 for metres).

use std::io::Write;
use std::path::Path;

use super::csv::{write_err, LieForm};
use super::{read_file_text, IoError, Location};
use lgekf_core::kinematics::{forward_kinematics, Data};
use lgekf_core::lie::{Element, Mat3, Vec3};
use lgekf_core::model::{EulerSpec, JointKind, Model};

/// Rotation channel order of a BVH file.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BvhOrder {
    /// `Zrotation Xrotation Yrotation`: `R = R_Z·R_X·R_Y` (most BVH files, e.g. CMU's).
    ZXY,
    /// `Xrotation Yrotation Zrotation`: `R = R_X·R_Y·R_Z`.
    XYZ,
}

impl BvhOrder {
    fn axes(self) -> [(Vec3, &'static str); 3] {
        let (x, y, z) = (
            (Vec3::x(), "Xrotation"),
            (Vec3::y(), "Yrotation"),
            (Vec3::z(), "Zrotation"),
        );
        match self {
            BvhOrder::ZXY => [z, x, y],
            BvhOrder::XYZ => [x, y, z],
        }
    }
}

/// How [`BvhWriter`] writes a file.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BvhOptions {
    /// Rotation channel order. Default [`BvhOrder::ZXY`].
    pub order: BvhOrder,
    /// File length units per metre. Default 100 (centimetres).
    pub units_per_metre: f64,
    /// Turn lgekf's z-up world into the y-up frame of BVH tools. Default `true`.
    pub y_up: bool,
}

impl Default for BvhOptions {
    fn default() -> Self {
        BvhOptions {
            order: BvhOrder::ZXY,
            units_per_metre: 100.0,
            y_up: true,
        }
    }
}

/// One BVH joint of the writer: a link of the Lie model.
#[derive(Clone, Debug)]
struct Node {
    link: usize,
    parent: Option<usize>,
    offset: Vec3,
    position_channels: bool,
    end_site: Option<Vec3>,
}

/// Collects frames of a model's configuration and writes them as BVH (see the
/// [module docs](self)).
#[derive(Clone, Debug)]
pub struct BvhWriter {
    form: LieForm,
    options: BvhOptions,
    /// `bvh_R_world`: the axis change.
    c: Mat3,
    nodes: Vec<Node>,
    data: Data,
    spec: EulerSpec,
    /// Channel values, `frames × channels`.
    values: Vec<f64>,
    channels: usize,
}

impl BvhWriter {
    /// A writer for configurations of `model` (Lie or Euler form).
    ///
    /// Errors: `units_per_metre` not finite and positive; a model whose Lie form cannot be built.
    pub fn new(model: &Model, options: BvhOptions) -> Result<BvhWriter, IoError> {
        if !(options.units_per_metre.is_finite() && options.units_per_metre > 0.0) {
            return Err(IoError::new(format!(
                "BVH units per metre must be finite and positive, got {}",
                options.units_per_metre
            )));
        }
        let form = LieForm::new(model)?;
        let m = &form.lie;
        // Root: skip a fixed root link whose only child joint is floating.
        let root_children: Vec<usize> = m.child_joints(0).collect();
        let root_link = match root_children.as_slice() {
            [j] if matches!(m.joints[*j].kind, JointKind::Floating) => m.joints[*j].child,
            _ => 0,
        };
        let mut nodes: Vec<Node> = Vec::with_capacity(m.links.len());
        let mut node_of = vec![usize::MAX; m.links.len()];
        // Depth-first from the root link, children in model order.
        let mut stack = vec![(root_link, None::<usize>)];
        while let Some((link, parent)) = stack.pop() {
            let (offset, position_channels) = match (parent, m.links[link].parent_joint) {
                (Some(_), Some(j)) => (
                    m.joints[j].origin.t,
                    matches!(
                        m.joints[j].kind,
                        JointKind::Prismatic { .. } | JointKind::Floating
                    ),
                ),
                _ => (Vec3::zeros(), true),
            };
            let children: Vec<usize> = m.child_joints(link).map(|j| m.joints[j].child).collect();
            let end_site = if children.is_empty() {
                let on: Vec<Vec3> = m
                    .markers
                    .iter()
                    .filter(|mk| mk.link == link)
                    .map(|mk| mk.position)
                    .collect();
                let tip = if on.is_empty() {
                    offset.try_normalize(1e-9).unwrap_or(-Vec3::z()) * 0.05
                } else {
                    on.iter().sum::<Vec3>() / on.len() as f64
                };
                Some(if tip.norm() < 1e-3 {
                    -Vec3::z() * 0.05
                } else {
                    tip
                })
            } else {
                None
            };
            node_of[link] = nodes.len();
            nodes.push(Node {
                link,
                parent,
                offset,
                position_channels,
                end_site,
            });
            let me = nodes.len() - 1;
            for &c in children.iter().rev() {
                stack.push((c, Some(me)));
            }
        }
        let c = if options.y_up {
            // x_bvh = y, y_bvh = z, z_bvh = x (a proper rotation).
            Mat3::new(0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 1.0, 0.0, 0.0)
        } else {
            Mat3::identity()
        };
        let spec = EulerSpec {
            axes: options.order.axes().iter().map(|(a, _)| *a).collect(),
            names: options
                .order
                .axes()
                .iter()
                .map(|(_, n)| n.to_string())
                .collect(),
            limits: Vec::new(),
        };
        let channels = nodes
            .iter()
            .map(|n| 3 + if n.position_channels { 3 } else { 0 })
            .sum();
        let data = Data::new(m);
        Ok(BvhWriter {
            form,
            options,
            c,
            nodes,
            data,
            spec,
            values: Vec::new(),
            channels,
        })
    }

    /// Number of BVH joints (`ROOT` + `JOINT`s).
    pub fn joints(&self) -> usize {
        self.nodes.len()
    }

    /// Channel values per frame.
    pub fn channels(&self) -> usize {
        self.channels
    }

    /// Frames collected so far.
    pub fn frames(&self) -> usize {
        self.values.len().checked_div(self.channels).unwrap_or(0)
    }

    /// Adds one frame: `q` is a configuration of the model given to [`BvhWriter::new`].
    pub fn push_frame(&mut self, q: &[Element]) -> Result<(), IoError> {
        let q = self.form.configuration(q)?;
        let m = &self.form.lie;
        if let Some((j, _)) = m
            .joints
            .iter()
            .zip(q.iter())
            .find(|(j, e)| j.kind.factor().is_some_and(|k| e.kind() != k))
        {
            return Err(IoError::new(format!(
                "configuration element of joint '{}' has the wrong kind",
                j.name
            )));
        }
        forward_kinematics(m, &mut self.data, &q);
        let prev = self
            .values
            .len()
            .checked_sub(self.channels)
            .map(|s| self.values[s..].to_vec());
        let start = self.values.len();
        let s = self.options.units_per_metre;
        for n in &self.nodes {
            let r = &self.data.world_R_link[n.link];
            let p = self.data.world_p_link[n.link];
            let (local_r, local_p) = match n.parent {
                None => (*r, p),
                Some(pi) => {
                    let pl = self.nodes[pi].link;
                    let pr = self.data.world_R_link[pl];
                    let d = pr.transpose() * (p - self.data.world_p_link[pl]) - n.offset;
                    (pr.transpose() * r, d)
                }
            };
            if n.position_channels {
                let v = self.c * local_p * s;
                self.values.extend([v.x, v.y, v.z]);
            }
            let rb = self.c * local_r * self.c.transpose();
            for a in self.spec.angles_from_rotation(&rb) {
                self.values.push(a.to_degrees());
            }
        }
        if let Some(prev) = prev {
            // Continuity: of the two Euler solutions (a, b, c) and (a + 180°, 180° − b,
            // c + 180°) of the same rotation, keep the one nearer the previous frame, then
            // unwrap each angle by whole turns towards it.
            let near = |v: f64, p: f64| v + 360.0 * ((p - v) / 360.0).round();
            let mut k = 0;
            for n in &self.nodes {
                if n.position_channels {
                    k += 3;
                }
                let v = &mut self.values[start + k..start + k + 3];
                let p = &prev[k..k + 3];
                let first = [near(v[0], p[0]), near(v[1], p[1]), near(v[2], p[2])];
                let second = [
                    near(v[0] + 180.0, p[0]),
                    near(180.0 - v[1], p[1]),
                    near(v[2] + 180.0, p[2]),
                ];
                let dist = |s: &[f64; 3]| (0..3).map(|i| (s[i] - p[i]).abs()).sum::<f64>();
                let best = if dist(&second) < dist(&first) {
                    second
                } else {
                    first
                };
                v.copy_from_slice(&best);
                k += 3;
            }
        }
        Ok(())
    }

    /// Writes the file: hierarchy, then every frame collected, `frame_time` seconds apart.
    pub fn write<W: Write>(&self, mut out: W, frame_time: f64) -> Result<(), IoError> {
        if !(frame_time.is_finite() && frame_time > 0.0) {
            return Err(IoError::new(format!(
                "BVH frame time must be finite and positive, got {frame_time}"
            )));
        }
        let text = self.hierarchy();
        out.write_all(text.as_bytes()).map_err(write_err)?;
        let head = format!(
            "MOTION\nFrames: {}\nFrame Time: {frame_time:.8}\n",
            self.frames()
        );
        out.write_all(head.as_bytes()).map_err(write_err)?;
        for row in self.values.chunks(self.channels.max(1)) {
            let mut line = String::with_capacity(12 * row.len());
            for (i, v) in row.iter().enumerate() {
                if i > 0 {
                    line.push(' ');
                }
                line.push_str(&format!("{v:.6}"));
            }
            line.push('\n');
            out.write_all(line.as_bytes()).map_err(write_err)?;
        }
        out.flush().map_err(write_err)
    }

    /// [`BvhWriter::write`] to a file.
    pub fn write_file(&self, path: impl AsRef<Path>, frame_time: f64) -> Result<(), IoError> {
        let path = path.as_ref();
        let f = std::fs::File::create(path)
            .map_err(|e| IoError::from_io(path, "create the file", e))?;
        self.write(std::io::BufWriter::new(f), frame_time)
            .map_err(|e| e.in_file(path))
    }

    fn hierarchy(&self) -> String {
        let s = self.options.units_per_metre;
        let rot: Vec<&str> = self.options.order.axes().iter().map(|(_, n)| *n).collect();
        let mut out = String::from("HIERARCHY\n");
        let depth = |mut i: usize| {
            let mut d = 0;
            while let Some(p) = self.nodes[i].parent {
                d += 1;
                i = p;
            }
            d
        };
        let v = |p: Vec3| {
            let q = self.c * p * s;
            format!("{:.6} {:.6} {:.6}", q.x, q.y, q.z)
        };
        for (i, n) in self.nodes.iter().enumerate() {
            let d = depth(i);
            let pad = "\t".repeat(d);
            let name = &self.form.lie.links[n.link].name;
            let kw = if n.parent.is_none() { "ROOT" } else { "JOINT" };
            out.push_str(&format!("{pad}{kw} {}\n{pad}{{\n", bvh_name(name)));
            out.push_str(&format!("{pad}\tOFFSET {}\n", v(n.offset)));
            let mut ch: Vec<&str> = Vec::new();
            if n.position_channels {
                ch.extend(["Xposition", "Yposition", "Zposition"]);
            }
            ch.extend(&rot);
            out.push_str(&format!("{pad}\tCHANNELS {} {}\n", ch.len(), ch.join(" ")));
            if let Some(e) = n.end_site {
                out.push_str(&format!(
                    "{pad}\tEnd Site\n{pad}\t{{\n{pad}\t\tOFFSET {}\n{pad}\t}}\n",
                    v(e)
                ));
            }
            // Close this joint and every ancestor whose last child this is.
            let next_depth = if i + 1 < self.nodes.len() {
                depth(i + 1)
            } else {
                0
            };
            for k in (next_depth..=d).rev() {
                out.push_str(&format!("{}}}\n", "\t".repeat(k)));
            }
        }
        out
    }
}

/// A link name usable as a BVH joint name (no whitespace or braces).
fn bvh_name(name: &str) -> String {
    let s: String = name
        .chars()
        .map(|c| {
            if c.is_whitespace() || c == '{' || c == '}' {
                '_'
            } else {
                c
            }
        })
        .collect();
    if s.is_empty() {
        "joint".into()
    } else {
        s
    }
}

/// A joint of a BVH file read by [`read_bvh_str`].
#[derive(Clone, Debug, PartialEq)]
pub struct BvhJoint {
    /// Name.
    pub name: String,
    /// Parent joint index (`None` for a root).
    pub parent: Option<usize>,
    /// Offset from the parent, file units.
    pub offset: [f64; 3],
    /// Channel names in order.
    pub channels: Vec<String>,
    /// Offset of the end site, if the joint has one.
    pub end_site: Option<[f64; 3]>,
}

/// A BVH file: hierarchy and motion.
#[derive(Clone, Debug, PartialEq)]
pub struct Bvh {
    /// Joints in file order (parents before children).
    pub joints: Vec<BvhJoint>,
    /// Frame time (s).
    pub frame_time: f64,
    /// Number of frames.
    pub frames: usize,
    /// Channel values, `frames × channels`, in joint and channel order.
    pub values: Vec<f64>,
}

impl Bvh {
    /// Channel values per frame.
    pub fn channels(&self) -> usize {
        self.joints.iter().map(|j| j.channels.len()).sum()
    }

    /// World positions (file units and axes) of every joint at frame `k`, by the BVH rules:
    /// `p = p_parent + R_parent·(offset + position channels)`, `R = R_parent·Π rotations` in
    /// channel order. `None` when `k` is out of range.
    pub fn joint_positions(&self, k: usize) -> Option<Vec<[f64; 3]>> {
        let nc = self.channels();
        let row = self.values.get(k * nc..(k + 1) * nc)?;
        let mut rots: Vec<Mat3> = Vec::with_capacity(self.joints.len());
        let mut pos: Vec<Vec3> = Vec::with_capacity(self.joints.len());
        let mut c = 0;
        for j in &self.joints {
            let mut t = Vec3::from(j.offset);
            let mut r = Mat3::identity();
            for ch in &j.channels {
                let v = row[c];
                c += 1;
                match ch.as_str() {
                    "Xposition" => t.x += v,
                    "Yposition" => t.y += v,
                    "Zposition" => t.z += v,
                    "Xrotation" | "Yrotation" | "Zrotation" => {
                        let axis = match ch.as_bytes()[0] {
                            b'X' => Vec3::x(),
                            b'Y' => Vec3::y(),
                            _ => Vec3::z(),
                        };
                        r *= lgekf_core::lie::SO3::from_axis_angle(&axis, v.to_radians()).matrix();
                    }
                    _ => {}
                }
            }
            let (pr, pp) = match j.parent {
                Some(p) => (rots[p], pos[p]),
                None => (Mat3::identity(), Vec3::zeros()),
            };
            pos.push(pp + pr * t);
            rots.push(pr * r);
        }
        Some(pos.iter().map(|p| [p.x, p.y, p.z]).collect())
    }
}

/// Reads a BVH file; see [`read_bvh_str`].
pub fn read_bvh(path: impl AsRef<Path>) -> Result<Bvh, IoError> {
    let path = path.as_ref();
    let text = read_file_text(path)?;
    read_bvh_str(&text).map_err(|e| e.in_file(path))
}

/// Parses BVH text: `HIERARCHY` (`ROOT`/`JOINT` with `OFFSET`, `CHANNELS`, `End Site`), then
/// `MOTION` with `Frames:`, `Frame Time:` and exactly that many rows of one value per channel.
/// Malformed or truncated input is an error (with its line), never a panic.
pub fn read_bvh_str(text: &str) -> Result<Bvh, IoError> {
    let mut toks = Tokens::new(text);
    toks.expect("HIERARCHY")?;
    let mut joints: Vec<BvhJoint> = Vec::new();
    let mut stack: Vec<Option<usize>> = Vec::new();
    loop {
        let (line, t) = toks.next_tok("a joint or MOTION")?;
        match t {
            "ROOT" | "JOINT" => {
                if t == "JOINT" && stack.last().copied().flatten().is_none() {
                    return Err(IoError::new("JOINT outside a joint").at(Location::Line(line)));
                }
                let (_, name) = toks.next_tok("a joint name")?;
                toks.expect("{")?;
                joints.push(BvhJoint {
                    name: name.to_string(),
                    parent: stack.last().copied().flatten(),
                    offset: [0.0; 3],
                    channels: Vec::new(),
                    end_site: None,
                });
                stack.push(Some(joints.len() - 1));
            }
            "OFFSET" => {
                let o = [toks.number()?, toks.number()?, toks.number()?];
                match stack.last() {
                    Some(Some(j)) => joints[*j].offset = o,
                    Some(None) => {
                        let Some(j) = stack.iter().rev().find_map(|s| *s) else {
                            return Err(
                                IoError::new("End Site outside a joint").at(Location::Line(line))
                            );
                        };
                        joints[j].end_site = Some(o);
                    }
                    None => {
                        return Err(IoError::new("OFFSET outside a joint").at(Location::Line(line)))
                    }
                }
            }
            "CHANNELS" => {
                let n = toks.number()?;
                if !(0.0..=6.0).contains(&n) || n.fract() != 0.0 {
                    return Err(
                        IoError::new(format!("bad channel count {n}")).at(Location::Line(line))
                    );
                }
                let Some(Some(j)) = stack.last().copied() else {
                    return Err(IoError::new("CHANNELS outside a joint").at(Location::Line(line)));
                };
                for _ in 0..n as usize {
                    let (l, c) = toks.next_tok("a channel name")?;
                    if !matches!(
                        c,
                        "Xposition"
                            | "Yposition"
                            | "Zposition"
                            | "Xrotation"
                            | "Yrotation"
                            | "Zrotation"
                    ) {
                        return Err(
                            IoError::new(format!("unknown channel `{c}`")).at(Location::Line(l))
                        );
                    }
                    joints[j].channels.push(c.to_string());
                }
            }
            "End" => {
                toks.expect("Site")?;
                toks.expect("{")?;
                stack.push(None);
            }
            "}" => {
                if stack.pop().is_none() {
                    return Err(IoError::new("unbalanced `}`").at(Location::Line(line)));
                }
            }
            "MOTION" => {
                if !stack.is_empty() {
                    return Err(
                        IoError::new("MOTION inside an open joint").at(Location::Line(line))
                    );
                }
                break;
            }
            other => {
                return Err(IoError::new(format!("unexpected `{other}` in HIERARCHY"))
                    .at(Location::Line(line)))
            }
        }
    }
    if joints.is_empty() {
        return Err(IoError::new("BVH hierarchy has no joint"));
    }
    toks.expect("Frames:")?;
    let frames_f = toks.number()?;
    if frames_f < 0.0 || frames_f.fract() != 0.0 || frames_f > 1e8 {
        return Err(IoError::new(format!("bad frame count {frames_f}")));
    }
    let frames = frames_f as usize;
    toks.expect("Frame")?;
    toks.expect("Time:")?;
    let frame_time = toks.number()?;
    if !(frame_time.is_finite() && frame_time > 0.0) {
        return Err(IoError::new(format!("bad frame time {frame_time}")));
    }
    let nc: usize = joints.iter().map(|j| j.channels.len()).sum();
    let mut values = Vec::with_capacity(frames.saturating_mul(nc).min(1 << 24));
    for k in 0..frames {
        for _ in 0..nc {
            let v = toks.number().map_err(|e| {
                IoError::new(format!("frame {k}: {}", e.problem())).at(Location::Frame(k))
            })?;
            values.push(v);
        }
    }
    if let Some((line, t)) = toks.peek() {
        return Err(IoError::new(format!(
            "`{t}` after the {frames} frames the header declares"
        ))
        .at(Location::Line(line)));
    }
    Ok(Bvh {
        joints,
        frame_time,
        frames,
        values,
    })
}

/// Whitespace-separated tokens with their line numbers.
struct Tokens<'a> {
    it: std::iter::Peekable<Box<dyn Iterator<Item = (usize, &'a str)> + 'a>>,
    line: usize,
}

impl<'a> Tokens<'a> {
    fn new(text: &'a str) -> Tokens<'a> {
        let it: Box<dyn Iterator<Item = (usize, &'a str)> + 'a> = Box::new(
            text.lines()
                .enumerate()
                .flat_map(|(i, l)| l.split_whitespace().map(move |t| (i + 1, t))),
        );
        Tokens {
            it: it.peekable(),
            line: 1,
        }
    }

    fn next_tok(&mut self, what: &str) -> Result<(usize, &'a str), IoError> {
        match self.it.next() {
            Some((l, t)) => {
                self.line = l;
                Ok((l, t))
            }
            None => Err(IoError::new(format!("truncated BVH: expected {what}"))
                .at(Location::Line(self.line))),
        }
    }

    fn peek(&mut self) -> Option<(usize, &'a str)> {
        self.it.peek().copied()
    }

    fn expect(&mut self, word: &str) -> Result<(), IoError> {
        let (l, t) = self.next_tok(&format!("`{word}`"))?;
        if t == word {
            Ok(())
        } else {
            Err(IoError::new(format!("expected `{word}`, found `{t}`")).at(Location::Line(l)))
        }
    }

    fn number(&mut self) -> Result<f64, IoError> {
        let (l, t) = self.next_tok("a number")?;
        match t.parse::<f64>() {
            Ok(v) if v.is_finite() => Ok(v),
            _ => Err(IoError::new(format!("`{t}` is not a finite number")).at(Location::Line(l))),
        }
    }
}
