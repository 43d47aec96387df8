//! Acclaim ASF skeletons (the CMU motion-capture database's format) and the lgekf models built
//! from them; the CMU 41-marker set placed on such a skeleton.
//!
//! # The file
//!
//! ```text
//! :version 1.10
//! :name VICON
//! :units
//!   mass 1.0
//!   length 0.45
//!   angle deg
//! :root
//!   order TX TY TZ RX RY RZ
//!   axis XYZ
//!   position 0 0 0
//!   orientation 0 0 0
//! :bonedata
//!   begin
//!     id 2
//!     name lfemur
//!     direction 0.34202 -0.939693 0
//!     length 7.14567
//!     axis 0 0 20 XYZ
//!     dof rx ry rz
//!     limits (-160.0 20.0)
//!            (-70.0 70.0)
//!            (-60.0 70.0)
//!   end
//! :hierarchy
//!   begin
//!     root lhipjoint rhipjoint lowerback
//!     lhipjoint lfemur
//!   end
//! ```
//!
//! Read here: `:version`, `:name`, `:units` (`mass`, `length`, `angle deg|rad`), `:root`
//! (`order`, `axis`, `position`, `orientation`), `:bonedata` (`id`, `name`, `direction`,
//! `length`, `axis` + its order, `dof` among `rx ry rz tx ty tz l`, `limits` with one
//! `(lower upper)` pair per dof, possibly over several lines; `inf` is allowed) and `:hierarchy`.
//! `:documentation`, `:skin` and other sections, `bodymass`, `cofmass` and other bone keys are
//! skipped; `#` starts a comment. Lines may end in CRLF.
//!
//! # Units
//!
//! Lengths are inches scaled by the `length` unit: metres = value / `length` × 0.0254 (CMU's
//! `length 0.45`: value × (1/0.45) × 0.0254 = value × 0.05644 m). Angles are degrees unless
//! `angle rad`. Everything in [`AsfSkeleton`] is already in metres and radians.
//!
//! # Rotation semantics (measured on real CMU data, see `../shared/data/README.md`)
//!
//! A bone's rotation relative to its parent is `L = C·M·C⁻¹`:
//! - `C` comes from the bone's `axis a_x a_y a_z ORDER` line: the values are the angles about x,
//!   y and z, and `ORDER` lists them first applied first, so `axis .. XYZ` is
//!   `C = Rz(a_z)·Ry(a_y)·Rx(a_x)`;
//! - `M` is the product of the dof rotations (the AMC values), again first listed applied first:
//!   `dof rx ry rz` is `M = Rz(rz)·Ry(ry)·Rx(rx)`.
//!
//! The root follows the same rule with its `orientation` and `axis` for `C` and its `order` for
//! `M`. Each bone's frame is parallel to the ASF world at the rest pose (zero angles), its origin
//! at the bone's start; the bone ends at `direction × length` in its own frame, where its children
//! start. Children of the root start at the root's origin.
//!
//! # The model ([`AsfSkeleton::euler_model`], [`AsfSkeleton::lie_model`])
//!
//! - Links: `world` (index 0), `root`, one link per bone named after it; the extra links between
//!   the one-dof joints of a bone are `<bone>_link0`, `<bone>_link1`, ….
//! - World frame: the crate's world is z-up, the ASF world y-up (CMU). The root joint's origin
//!   carries the fixed rotation [`world_R_asf`] = `Rx(+90°)`: ASF `(x, y, z)` is world
//!   `(x, −z, y)`. Link frames and marker positions stay in ASF axes.
//! - Root: one prismatic joint per translation of `order` along the ASF world axes, named
//!   `root_tx`…, then one revolute joint per rotation, in the chain order of `M`
//!   (`order .. RX RY RZ` gives `root_rz`, `root_ry`, `root_rx`, axes the columns of `C`). AMC
//!   root translations are absolute positions (CMU's are); the ASF `position` only places a root
//!   that has no translation dof.
//! - A bone with dofs: joint origin `(C, parent's direction × length)`, then its translations
//!   (prismatic along `C`'s axes, in listed order) and rotations (revolute, chain order of `M`,
//!   named `<bone>_rz`, `<bone>_ry`, `<bone>_rx` for `dof rx ry rz`), and `post = C⁻¹` on the last
//!   part, so the bone's rotation is exactly `C·M·C⁻¹`. ASF limits become joint limits. A bone
//!   without dofs is a fixed joint named after the bone. The bone-length dof `l` is not modelled
//!   ([`ModelError::UnsupportedJoint`]).
//! - The Lie form fuses every bone with three rotation dofs into a spherical joint named after
//!   the bone, and a root with three translations and three rotations into a floating joint
//!   `root`; bones with one or two dofs keep their revolute joints. Both forms give the same
//!   link poses for the same motion (see [`super::amc::AmcMotion::configuration`]).

use std::collections::{HashMap, HashSet};
use std::path::Path;

use super::{read_file_text, IoError, Location};
use lgekf_core::lie::{Mat3, Vec3, SE3, SO3};
use lgekf_core::model::{
    EulerOrder, EulerSpec, Joint, JointKind, Limits, Link, MarkerSpec, Model, ModelError,
    Representation, SensorLayout,
};

/// One inch in metres: ASF lengths are inches divided by the `:units length` factor.
pub const INCH: f64 = 0.0254;

/// `world_R_asf`: the fixed rotation from the ASF world (y-up) to the crate's z-up world,
/// `Rx(+90°)`, so that ASF `(x, y, z)` is world `(x, −z, y)`.
#[allow(non_snake_case)] // frame name (crate conventions)
pub fn world_R_asf() -> Mat3 {
    Mat3::new(1.0, 0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 1.0, 0.0)
}

/// A degree of freedom of an ASF bone or root.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum AsfDof {
    /// Rotation about x.
    Rx,
    /// Rotation about y.
    Ry,
    /// Rotation about z.
    Rz,
    /// Translation along x.
    Tx,
    /// Translation along y.
    Ty,
    /// Translation along z.
    Tz,
    /// Change of bone length (parsed, not modelled).
    L,
}

impl AsfDof {
    /// Parses `rx`, `RX`, `tx`, `l`, … (case-insensitive).
    pub fn parse(s: &str) -> Option<AsfDof> {
        Some(match s.to_ascii_lowercase().as_str() {
            "rx" => AsfDof::Rx,
            "ry" => AsfDof::Ry,
            "rz" => AsfDof::Rz,
            "tx" => AsfDof::Tx,
            "ty" => AsfDof::Ty,
            "tz" => AsfDof::Tz,
            "l" => AsfDof::L,
            _ => return None,
        })
    }

    /// The lower-case name as in a `dof` line: `rx`, `ty`, `l`, ….
    pub fn name(self) -> &'static str {
        match self {
            AsfDof::Rx => "rx",
            AsfDof::Ry => "ry",
            AsfDof::Rz => "rz",
            AsfDof::Tx => "tx",
            AsfDof::Ty => "ty",
            AsfDof::Tz => "tz",
            AsfDof::L => "l",
        }
    }

    /// Whether this is a rotation.
    pub fn is_rotation(self) -> bool {
        matches!(self, AsfDof::Rx | AsfDof::Ry | AsfDof::Rz)
    }

    /// Whether this is a translation (`tx`, `ty`, `tz`).
    pub fn is_translation(self) -> bool {
        matches!(self, AsfDof::Tx | AsfDof::Ty | AsfDof::Tz)
    }

    /// The unit axis of a rotation or translation (`None` for `l`).
    pub fn axis(self) -> Option<Vec3> {
        match self {
            AsfDof::Rx | AsfDof::Tx => Some(Vec3::x()),
            AsfDof::Ry | AsfDof::Ty => Some(Vec3::y()),
            AsfDof::Rz | AsfDof::Tz => Some(Vec3::z()),
            AsfDof::L => None,
        }
    }
}

/// The name of the model joint of one bone dof: `<bone>_<dof>`, e.g. `lfemur_rx`, `root_tx`.
pub fn joint_name(bone: &str, dof: AsfDof) -> String {
    format!("{bone}_{}", dof.name())
}

/// The `:units` section.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AsfUnits {
    /// `mass` (kept, unused).
    pub mass: f64,
    /// `length`: ASF length units per inch (CMU: 0.45).
    pub length: f64,
    /// `angle deg` (true, the default) or `angle rad`.
    pub degrees: bool,
}

impl Default for AsfUnits {
    fn default() -> Self {
        AsfUnits {
            mass: 1.0,
            length: 1.0,
            degrees: true,
        }
    }
}

impl AsfUnits {
    /// Metres per ASF length unit: `0.0254 / length`.
    pub fn metres_per_unit(&self) -> f64 {
        INCH / self.length
    }

    /// Radians per ASF angle unit.
    pub fn radians_per_unit(&self) -> f64 {
        if self.degrees {
            std::f64::consts::PI / 180.0
        } else {
            1.0
        }
    }
}

/// The `:root` section, in metres and radians.
#[derive(Clone, Debug, PartialEq)]
pub struct AsfRoot {
    /// The root's dofs in AMC column order, e.g. `TX TY TZ RX RY RZ`.
    pub order: Vec<AsfDof>,
    /// Order of the `orientation` angles, first applied first (see the module docs).
    pub axis_order: EulerOrder,
    /// Rest position in the ASF world (m).
    pub position: Vec3,
    /// Angles about x, y, z (rad) of the root's axis rotation `C`.
    pub orientation: Vec3,
}

impl AsfRoot {
    /// The root's `C` (see the module docs).
    pub fn c_matrix(&self) -> Mat3 {
        axis_rotation(&self.orientation, self.axis_order)
    }
}

/// One bone of `:bonedata`, in metres and radians.
#[derive(Clone, Debug, PartialEq)]
pub struct AsfBone {
    /// `id`, when given.
    pub id: Option<i64>,
    /// Unique name (the AMC line label).
    pub name: String,
    /// Unit direction from the bone's start to its end, ASF world axes at the rest pose.
    pub direction: Vec3,
    /// Length (m).
    pub length: f64,
    /// Angles about x, y, z (rad) of the bone's axis rotation `C`.
    pub axis: Vec3,
    /// Order of the `axis` angles, first applied first.
    pub axis_order: EulerOrder,
    /// Degrees of freedom in AMC column order.
    pub dofs: Vec<AsfDof>,
    /// Limits per dof (rad or m); `None` where not given or infinite.
    pub limits: Vec<Option<Limits>>,
    /// Parent bone index; `None` for a child of the root.
    pub parent: Option<usize>,
}

impl AsfBone {
    /// The bone's `C` (see the module docs).
    pub fn c_matrix(&self) -> Mat3 {
        axis_rotation(&self.axis, self.axis_order)
    }

    /// `direction × length`: the bone's end in its own frame (m), where its children start.
    pub fn offset(&self) -> Vec3 {
        self.direction * self.length
    }
}

/// An Acclaim skeleton in metres and radians (see the module docs).
#[derive(Clone, Debug, PartialEq)]
pub struct AsfSkeleton {
    /// `:version`, when given.
    pub version: Option<String>,
    /// `:name`, when given.
    pub name: Option<String>,
    /// `:units` as read (values below are already converted).
    pub units: AsfUnits,
    /// The root.
    pub root: AsfRoot,
    /// The bones, in file order; every bone's parent is the root or another bone.
    pub bones: Vec<AsfBone>,
}

/// `C` from angles about x, y, z applied in `order`, first listed first:
/// `XYZ` → `Rz(a_z)·Ry(a_y)·Rx(a_x)`.
fn axis_rotation(angles: &Vec3, order: EulerOrder) -> Mat3 {
    order.axes().iter().fold(Mat3::identity(), |c, a| {
        let k = if a.x != 0.0 {
            0
        } else if a.y != 0.0 {
            1
        } else {
            2
        };
        SO3::from_axis_angle(a, angles[k]).matrix() * c
    })
}

impl AsfSkeleton {
    /// Index of a bone by name.
    pub fn bone_index(&self, name: &str) -> Option<usize> {
        self.bones.iter().position(|b| b.name == name)
    }

    /// Degrees of freedom: the root's plus every bone's (62 for CMU skeletons).
    pub fn dof(&self) -> usize {
        self.root.order.len() + self.bones.iter().map(|b| b.dofs.len()).sum::<usize>()
    }

    /// Bones in an order where every parent comes before its children (breadth first from the
    /// root, siblings in file order).
    pub fn topological_order(&self) -> Vec<usize> {
        let mut order: Vec<usize> = Vec::with_capacity(self.bones.len());
        let mut frontier: Vec<Option<usize>> = vec![None];
        while !frontier.is_empty() {
            let mut next = Vec::new();
            for p in frontier {
                for (i, b) in self.bones.iter().enumerate() {
                    if b.parent == p {
                        order.push(i);
                        next.push(Some(i));
                    }
                }
            }
            frontier = next;
        }
        order
    }

    /// Start of each bone at the rest pose, in the root frame (ASF axes, m).
    pub fn rest_starts(&self) -> Vec<Vec3> {
        let mut start = vec![Vec3::zeros(); self.bones.len()];
        for i in self.topological_order() {
            start[i] = match self.bones[i].parent {
                Some(p) => start[p] + self.bones[p].offset(),
                None => Vec3::zeros(),
            };
        }
        start
    }

    /// The Euler-angle model (revolute and prismatic joints only), exact for the ASF semantics;
    /// see the module docs for names and frames.
    pub fn euler_model(&self) -> Result<Model, ModelError> {
        let mut b = ChainBuilder::default();
        let world = b.add_link("world".into());

        // Root: translations along the ASF world axes, then the rotations of M in chain order.
        let c = self.root.c_matrix();
        let w = world_R_asf();
        let mut parts = Vec::new();
        for &d in self.root.order.iter().filter(|d| d.is_translation()) {
            let axis = c.transpose() * d.axis().unwrap_or_else(Vec3::x);
            parts.push(Part::new(
                joint_name("root", d),
                JointKind::Prismatic { axis },
                None,
            ));
        }
        let n_trans = parts.len();
        let rotations =
            rotation_parts("root", &self.root.order, &vec![None; self.root.order.len()]);
        let n_rot = rotations.len();
        parts.extend(rotations);
        if self.root.order.contains(&AsfDof::L) {
            return Err(unsupported_length_dof("root"));
        }
        let groups = match (n_trans, n_rot) {
            (3, 3) if distinct(&self.root.order) => vec![(0, 6)],
            (_, 3) if distinct(&self.root.order) => vec![(n_trans, 3)],
            _ => Vec::new(),
        };
        let t0 = if n_trans == 0 {
            w * self.root.position
        } else {
            Vec3::zeros()
        };
        let origin = SE3::new(SO3::from_matrix_unchecked(w * c), t0);
        let root = b.chain(world, "root", "root", origin, c.transpose(), parts, &groups);

        let mut link_of = vec![usize::MAX; self.bones.len()];
        for i in self.topological_order() {
            let bone = &self.bones[i];
            if bone.dofs.contains(&AsfDof::L) {
                return Err(unsupported_length_dof(&bone.name));
            }
            let (parent, t) = match bone.parent {
                Some(p) => (link_of[p], self.bones[p].offset()),
                None => (root, Vec3::zeros()),
            };
            let c = bone.c_matrix();
            let limits = |d: AsfDof| {
                bone.dofs
                    .iter()
                    .position(|&x| x == d)
                    .and_then(|k| bone.limits.get(k).copied().flatten())
            };
            let mut parts: Vec<Part> = bone
                .dofs
                .iter()
                .filter(|d| d.is_translation())
                .map(|&d| {
                    let axis = d.axis().unwrap_or_else(Vec3::x);
                    Part::new(
                        joint_name(&bone.name, d),
                        JointKind::Prismatic { axis },
                        limits(d),
                    )
                })
                .collect();
            let n_trans = parts.len();
            let rotations = rotation_parts(&bone.name, &bone.dofs, &bone.limits);
            let groups = if rotations.len() == 3 && distinct(&bone.dofs) {
                vec![(n_trans, 3)]
            } else {
                Vec::new()
            };
            parts.extend(rotations);
            let origin = SE3::new(SO3::from_matrix_unchecked(c), t);
            link_of[i] = b.chain(
                parent,
                &bone.name,
                &bone.name,
                origin,
                c.transpose(),
                parts,
                &groups,
            );
        }
        let name = self.name.clone().unwrap_or_else(|| "asf".into());
        b.finish(name, Vec::new(), Vec::new())
    }

    /// The Lie form: [`AsfSkeleton::euler_model`] with 3-rotation bones fused into spherical
    /// joints and a 6-dof root into a floating joint.
    pub fn lie_model(&self) -> Result<Model, ModelError> {
        self.euler_model()?.try_lie()
    }
}

fn unsupported_length_dof(bone: &str) -> ModelError {
    ModelError::UnsupportedJoint {
        joint: bone.to_string(),
        joint_type: "ASF bone-length dof `l`".into(),
    }
}

/// Whether no dof appears twice.
fn distinct(dofs: &[AsfDof]) -> bool {
    let set: HashSet<&AsfDof> = dofs.iter().collect();
    set.len() == dofs.len()
}

/// The revolute parts of `M` for the rotation dofs of `dofs`, in chain order (last listed
/// first): `dof rx ry rz` → `rz, ry, rx`, so that the chain product is `Rz·Ry·Rx`.
fn rotation_parts(bone: &str, dofs: &[AsfDof], limits: &[Option<Limits>]) -> Vec<Part> {
    dofs.iter()
        .enumerate()
        .rev()
        .filter(|(_, d)| d.is_rotation())
        .map(|(k, &d)| {
            let axis = d.axis().unwrap_or_else(Vec3::x);
            Part::new(
                joint_name(bone, d),
                JointKind::Revolute { axis },
                limits.get(k).copied().flatten(),
            )
        })
        .collect()
}

// ---------------------------------------------------------------- model assembly

/// One one-dof joint of a chain (shared with the bioMod reader).
pub(crate) struct Part {
    pub name: String,
    pub kind: JointKind,
    pub limits: Option<Limits>,
    /// Fixed rotation before this part's motion (its origin rotation; identity by default).
    pub pre: Mat3,
    /// Fixed rotation after this part's motion (identity by default).
    pub post: Mat3,
    /// Coupled translation of a revolute part (the `.osim` knee), `None` by default.
    pub coupling: Option<lgekf_core::model::CoupledTranslation>,
}

impl Part {
    pub(crate) fn new(name: String, kind: JointKind, limits: Option<Limits>) -> Part {
        Part {
            name,
            kind,
            limits,
            pre: Mat3::identity(),
            post: Mat3::identity(),
            coupling: None,
        }
    }
}

/// Builds an Euler model from chains of one-dof joints, one chain per segment, with the groups
/// that [`Model::lie`] fuses (shared with the bioMod reader).
#[derive(Default)]
pub(crate) struct ChainBuilder {
    links: Vec<Link>,
    joints: Vec<Joint>,
    next_lie: usize,
}

impl ChainBuilder {
    /// Adds a link and returns its index.
    pub(crate) fn add_link(&mut self, name: String) -> usize {
        self.links.push(Link {
            name,
            parent_joint: None,
        });
        self.links.len() - 1
    }

    /// Adds the joints `parts` from link `parent` to a new link `end` (intermediate links
    /// `<end>_link<k>`): the first carries `origin`, the last `post`; with no parts, one fixed
    /// joint `fixed_name` carries both. `groups` are `(start, len)` runs of parts that form one
    /// Lie joint (3 revolute: spherical; 3 prismatic + 3 revolute: floating); their first part
    /// carries the Euler decomposition. Returns the index of `end`.
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn chain(
        &mut self,
        parent: usize,
        end: &str,
        fixed_name: &str,
        origin: SE3,
        post: Mat3,
        parts: Vec<Part>,
        groups: &[(usize, usize)],
    ) -> usize {
        if parts.is_empty() {
            let child = self.add_link(end.to_string());
            self.joints.push(Joint {
                name: fixed_name.to_string(),
                kind: JointKind::Fixed,
                parent,
                child,
                origin,
                post,
                limits: None,
                euler: None,
                offset: 0,
                lie_joint: (self.next_lie, 0),
                coupling: None,
            });
            self.next_lie += 1;
            return child;
        }
        let n = parts.len();
        let mut lie = vec![(0usize, 0usize); n];
        let mut spec_at = vec![None; n];
        let mut k = 0;
        while k < n {
            match groups
                .iter()
                .find(|g| g.0 == k && g.1 > 0 && g.0 + g.1 <= n)
            {
                Some(&(start, len)) => {
                    for p in 0..len {
                        lie[start + p] = (self.next_lie, p);
                    }
                    let members = &parts[start..start + len];
                    // Axes in the first part's frame, through the fixed rotations between.
                    let mut c = Mat3::identity();
                    let mut axes = Vec::with_capacity(len);
                    for (i, p) in members.iter().enumerate() {
                        if i > 0 {
                            c *= p.pre;
                        }
                        axes.push(c * part_axis(&p.kind));
                        c *= p.post;
                    }
                    spec_at[start] = Some(EulerSpec {
                        axes,
                        names: members.iter().map(|p| p.name.clone()).collect(),
                        limits: members.iter().map(|p| p.limits).collect(),
                    });
                    k += len;
                }
                None => {
                    lie[k] = (self.next_lie, 0);
                    k += 1;
                }
            }
            self.next_lie += 1;
        }
        let mut prev = parent;
        for (k, part) in parts.into_iter().enumerate() {
            let child = if k + 1 == n {
                self.add_link(end.to_string())
            } else {
                self.add_link(format!("{end}_link{k}"))
            };
            self.joints.push(Joint {
                name: part.name,
                kind: part.kind,
                parent: prev,
                child,
                origin: if k == 0 {
                    SE3::new(
                        lgekf_core::lie::SO3::from_matrix_unchecked(origin.rotation() * part.pre),
                        origin.t,
                    )
                } else {
                    SE3::new(
                        lgekf_core::lie::SO3::from_matrix_unchecked(part.pre),
                        Vec3::zeros(),
                    )
                },
                post: if k + 1 == n {
                    part.post * post
                } else {
                    part.post
                },
                limits: part.limits,
                euler: spec_at[k].take(),
                offset: 0,
                lie_joint: lie[k],
                coupling: part.coupling,
            });
            prev = child;
        }
        prev
    }

    /// The index the next chain's first Lie joint gets.
    pub(crate) fn next_lie(&self) -> usize {
        self.next_lie
    }

    /// The Euler model (validated by [`Model::new`]).
    pub(crate) fn finish(
        self,
        name: String,
        markers: Vec<lgekf_core::model::Marker>,
        imus: Vec<lgekf_core::model::Imu>,
    ) -> Result<Model, ModelError> {
        Model::new(
            name,
            self.links,
            self.joints,
            markers,
            imus,
            Representation::Euler,
        )
    }
}

fn part_axis(kind: &JointKind) -> Vec3 {
    match kind {
        JointKind::Revolute { axis } | JointKind::Prismatic { axis } => *axis,
        _ => Vec3::x(),
    }
}

// ---------------------------------------------------------------- parsing

/// Reads an ASF skeleton file (see the module docs).
pub fn read_asf(path: impl AsRef<Path>) -> Result<AsfSkeleton, IoError> {
    let path = path.as_ref();
    let text = read_file_text(path)?;
    read_asf_str(&text).map_err(|e| e.in_file(path))
}

fn err(line: usize, problem: impl Into<String>) -> IoError {
    IoError::new(problem).at(Location::Line(line))
}

fn number(line: usize, what: &str, s: &str) -> Result<f64, IoError> {
    s.parse::<f64>()
        .ok()
        .filter(|x| !x.is_nan())
        .ok_or_else(|| err(line, format!("{what}: `{s}` is not a number")))
}

fn vec3(line: usize, what: &str, args: &[&str]) -> Result<Vec3, IoError> {
    if args.len() < 3 {
        return Err(err(
            line,
            format!("{what}: expected 3 numbers, found {}", args.len()),
        ));
    }
    let mut v = Vec3::zeros();
    for k in 0..3 {
        v[k] = number(line, what, args[k])?;
        if !v[k].is_finite() {
            return Err(err(line, format!("{what}: `{}` is not finite", args[k])));
        }
    }
    Ok(v)
}

fn euler_order(line: usize, s: &str) -> Result<EulerOrder, IoError> {
    Ok(match s.to_ascii_uppercase().as_str() {
        "XYZ" => EulerOrder::XYZ,
        "XZY" => EulerOrder::XZY,
        "YXZ" => EulerOrder::YXZ,
        "YZX" => EulerOrder::YZX,
        "ZXY" => EulerOrder::ZXY,
        "ZYX" => EulerOrder::ZYX,
        _ => {
            return Err(err(
                line,
                format!("axis order `{s}` is not a permutation of XYZ"),
            ))
        }
    })
}

fn dofs(line: usize, args: &[&str]) -> Result<Vec<AsfDof>, IoError> {
    args.iter()
        .map(|s| {
            AsfDof::parse(s).ok_or_else(|| {
                err(
                    line,
                    format!("unknown dof `{s}` (expected rx ry rz tx ty tz l)"),
                )
            })
        })
        .collect()
}

/// Numbers of a `limits` line: parentheses removed, `inf` allowed.
fn limit_numbers(line: usize, rest: &str, out: &mut Vec<f64>) -> Result<(), IoError> {
    let cleaned: String = rest
        .chars()
        .map(|c| if c == '(' || c == ')' { ' ' } else { c })
        .collect();
    for s in cleaned.split_whitespace() {
        out.push(number(line, "limits", s)?);
    }
    Ok(())
}

#[derive(Clone, Copy, PartialEq, Eq)]
enum Section {
    Preamble,
    Units,
    Root,
    BoneData,
    Hierarchy,
    Skipped,
}

struct RawBone {
    line: usize,
    id: Option<i64>,
    name: Option<String>,
    direction: Option<Vec3>,
    length: Option<f64>,
    axis: Vec3,
    axis_order: EulerOrder,
    dofs: Vec<AsfDof>,
    limits: Vec<f64>,
    limits_line: usize,
}

impl RawBone {
    fn new(line: usize) -> RawBone {
        RawBone {
            line,
            id: None,
            name: None,
            direction: None,
            length: None,
            axis: Vec3::zeros(),
            axis_order: EulerOrder::XYZ,
            dofs: Vec::new(),
            limits: Vec::new(),
            limits_line: line,
        }
    }
}

/// Reads ASF text held in memory (see [`read_asf`]).
pub fn read_asf_str(text: &str) -> Result<AsfSkeleton, IoError> {
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let mut section = Section::Preamble;
    let mut version = None;
    let mut name = None;
    let mut units = AsfUnits::default();
    let mut seen_root = false;
    let mut root_order: Vec<AsfDof> = Vec::new();
    let mut root_axis = EulerOrder::XYZ;
    let mut root_position = Vec3::zeros();
    let mut root_orientation = Vec3::zeros();
    let mut bones: Vec<RawBone> = Vec::new();
    let mut bone: Option<RawBone> = None;
    let mut last_key_limits = false;
    // (line, parent, children)
    let mut hierarchy: Vec<(usize, String, Vec<String>)> = Vec::new();
    let mut hierarchy_state = 0u8; // 0 none, 1 open, 2 closed
    let mut hierarchy_line = 0;

    for (i, raw) in text.lines().enumerate() {
        let ln = i + 1;
        let line = raw.split('#').next().unwrap_or("");
        let tokens: Vec<&str> = line.split_whitespace().collect();
        let Some(&first) = tokens.first() else {
            continue;
        };
        let args = &tokens[1..];
        if let Some(key) = first.strip_prefix(':') {
            if bone.is_some() {
                return Err(err(
                    ln,
                    format!("section `:{key}` starts inside a bone block (missing `end`)"),
                ));
            }
            if hierarchy_state == 1 {
                return Err(err(
                    ln,
                    format!("section `:{key}` starts inside the hierarchy (missing `end`)"),
                ));
            }
            section = match key.to_ascii_lowercase().as_str() {
                "version" => {
                    version = Some(args.join(" "));
                    Section::Preamble
                }
                "name" => {
                    name = Some(args.join(" "));
                    Section::Preamble
                }
                "units" => Section::Units,
                "root" => {
                    seen_root = true;
                    Section::Root
                }
                "bonedata" => Section::BoneData,
                "hierarchy" => Section::Hierarchy,
                _ => Section::Skipped,
            };
            continue;
        }
        let key = first.to_ascii_lowercase();
        match section {
            Section::Preamble | Section::Skipped => {}
            Section::Units => match key.as_str() {
                "mass" => units.mass = number(ln, "mass unit", args.first().unwrap_or(&""))?,
                "length" => {
                    let l = number(ln, "length unit", args.first().unwrap_or(&""))?;
                    if !(l.is_finite() && l > 0.0) {
                        return Err(err(ln, format!("length unit {l} is not positive")));
                    }
                    units.length = l;
                }
                "angle" => {
                    units.degrees = match args.first().map(|s| s.to_ascii_lowercase()) {
                        Some(s) if s.starts_with("deg") => true,
                        Some(s) if s.starts_with("rad") => false,
                        other => {
                            return Err(err(
                                ln,
                                format!(
                                    "angle unit `{}` is neither deg nor rad",
                                    other.unwrap_or_default()
                                ),
                            ))
                        }
                    }
                }
                _ => {}
            },
            Section::Root => match key.as_str() {
                "order" => {
                    root_order = dofs(ln, args)?;
                    if root_order.contains(&AsfDof::L) {
                        return Err(err(ln, "the root cannot have the length dof `l`"));
                    }
                }
                "axis" => {
                    root_axis = euler_order(ln, args.first().unwrap_or(&""))?;
                }
                "position" => root_position = vec3(ln, "root position", args)?,
                "orientation" => root_orientation = vec3(ln, "root orientation", args)?,
                _ => {}
            },
            Section::BoneData => {
                if key == "begin" {
                    if bone.is_some() {
                        return Err(err(ln, "`begin` inside a bone block (missing `end`)"));
                    }
                    bone = Some(RawBone::new(ln));
                    last_key_limits = false;
                    continue;
                }
                if key == "end" {
                    match bone.take() {
                        Some(b) => bones.push(b),
                        None => return Err(err(ln, "`end` without `begin` in :bonedata")),
                    }
                    continue;
                }
                let Some(b) = bone.as_mut() else {
                    return Err(err(
                        ln,
                        format!("`{first}` outside a bone block in :bonedata"),
                    ));
                };
                if first.starts_with('(') && last_key_limits {
                    limit_numbers(ln, line, &mut b.limits)?;
                    continue;
                }
                last_key_limits = false;
                match key.as_str() {
                    "id" => {
                        b.id = Some(args.first().and_then(|s| s.parse().ok()).ok_or_else(|| {
                            err(
                                ln,
                                format!("bone id `{}` is not an integer", args.join(" ")),
                            )
                        })?)
                    }
                    "name" => {
                        let Some(n) = args.first() else {
                            return Err(err(ln, "`name` without a value"));
                        };
                        b.name = Some(n.to_string());
                    }
                    "direction" => b.direction = Some(vec3(ln, "direction", args)?),
                    "length" => {
                        let l = number(ln, "length", args.first().unwrap_or(&""))?;
                        if !(l.is_finite() && l >= 0.0) {
                            return Err(err(
                                ln,
                                format!("bone length {l} is negative or infinite"),
                            ));
                        }
                        b.length = Some(l);
                    }
                    "axis" => {
                        b.axis = vec3(ln, "axis", args)?;
                        b.axis_order = match args.get(3) {
                            Some(o) => euler_order(ln, o)?,
                            None => EulerOrder::XYZ,
                        };
                    }
                    "dof" => b.dofs = dofs(ln, args)?,
                    "limits" => {
                        let rest = line.trim_start();
                        let rest = &rest[first.len().min(rest.len())..];
                        b.limits.clear();
                        b.limits_line = ln;
                        limit_numbers(ln, rest, &mut b.limits)?;
                        last_key_limits = true;
                    }
                    _ => {}
                }
            }
            Section::Hierarchy => match (key.as_str(), hierarchy_state) {
                ("begin", 0) => {
                    hierarchy_state = 1;
                    hierarchy_line = ln;
                }
                ("end", 1) => hierarchy_state = 2,
                (_, 1) => hierarchy.push((
                    ln,
                    first.to_string(),
                    args.iter().map(|s| s.to_string()).collect(),
                )),
                _ => {
                    return Err(err(
                        ln,
                        format!("`{first}` outside the hierarchy's begin … end"),
                    ))
                }
            },
        }
    }
    let end_line = text.lines().count().max(1);
    if let Some(b) = bone {
        return Err(err(
            end_line,
            format!(
                "truncated ASF: the bone block begun at line {} has no `end`",
                b.line
            ),
        ));
    }
    if hierarchy_state == 1 {
        return Err(err(
            end_line,
            format!("truncated ASF: the hierarchy begun at line {hierarchy_line} has no `end`"),
        ));
    }
    if !seen_root {
        return Err(err(end_line, "not an ASF skeleton: no `:root` section"));
    }
    if hierarchy_state == 0 && !bones.is_empty() {
        return Err(err(end_line, "truncated ASF: no `:hierarchy` section"));
    }

    // Units and bones.
    let m = units.metres_per_unit();
    let rad = units.radians_per_unit();
    let mut out: Vec<AsfBone> = Vec::with_capacity(bones.len());
    let mut index: HashMap<String, usize> = HashMap::new();
    for b in bones {
        let Some(name) = b.name else {
            return Err(err(b.line, "bone without a `name`"));
        };
        if name.eq_ignore_ascii_case("root") {
            return Err(err(b.line, "a bone cannot be named `root`"));
        }
        let direction = b
            .direction
            .ok_or_else(|| err(b.line, format!("bone `{name}` has no `direction`")))?;
        let length = b
            .length
            .ok_or_else(|| err(b.line, format!("bone `{name}` has no `length`")))?;
        let n = direction.norm();
        let direction = if n > 0.0 {
            direction / n
        } else if length == 0.0 {
            direction
        } else {
            return Err(err(b.line, format!("bone `{name}` has a zero direction")));
        };
        if !b.limits.is_empty() && b.limits.len() != 2 * b.dofs.len() {
            return Err(err(
                b.limits_line,
                format!(
                    "bone `{name}` has {} dofs but {} limit values (expected {})",
                    b.dofs.len(),
                    b.limits.len(),
                    2 * b.dofs.len()
                ),
            ));
        }
        let limits = if b.limits.is_empty() {
            vec![None; b.dofs.len()]
        } else {
            b.dofs
                .iter()
                .enumerate()
                .map(|(k, d)| {
                    let s = if d.is_rotation() { rad } else { m };
                    let (lo, hi) = (b.limits[2 * k] * s, b.limits[2 * k + 1] * s);
                    (lo.is_finite() && hi.is_finite()).then_some(Limits {
                        lower: lo,
                        upper: hi,
                    })
                })
                .collect()
        };
        if let Some(l) = limits.iter().flatten().find(|l| l.lower > l.upper) {
            return Err(err(
                b.limits_line,
                format!(
                    "bone `{name}` has a limit with lower {} > upper {}",
                    l.lower, l.upper
                ),
            ));
        }
        if index.insert(name.clone(), out.len()).is_some() {
            return Err(err(b.line, format!("bone `{name}` is defined twice")));
        }
        out.push(AsfBone {
            id: b.id,
            name,
            direction,
            length: length * m,
            axis: b.axis * rad,
            axis_order: b.axis_order,
            dofs: b.dofs,
            limits,
            parent: None,
        });
    }

    // Hierarchy.
    let mut has_parent = vec![false; out.len()];
    for (ln, parent, children) in &hierarchy {
        let p =
            if parent.eq_ignore_ascii_case("root") {
                None
            } else {
                Some(*index.get(parent).ok_or_else(|| {
                    err(*ln, format!("hierarchy: unknown parent bone `{parent}`"))
                })?)
            };
        for c in children {
            let &ci = index
                .get(c)
                .ok_or_else(|| err(*ln, format!("hierarchy: unknown bone `{c}`")))?;
            if has_parent[ci] {
                return Err(err(
                    *ln,
                    format!("hierarchy: bone `{c}` has more than one parent"),
                ));
            }
            has_parent[ci] = true;
            out[ci].parent = p;
        }
    }
    if let Some(i) = (0..out.len()).find(|&i| !has_parent[i]) {
        return Err(err(
            hierarchy_line.max(1),
            format!("hierarchy: bone `{}` has no parent", out[i].name),
        ));
    }
    for i in 0..out.len() {
        let mut p = out[i].parent;
        let mut steps = 0;
        while let Some(k) = p {
            steps += 1;
            if steps > out.len() {
                return Err(err(
                    hierarchy_line.max(1),
                    format!("hierarchy: bone `{}` is on a cycle", out[i].name),
                ));
            }
            p = out[k].parent;
        }
    }

    Ok(AsfSkeleton {
        version,
        name,
        units,
        root: AsfRoot {
            order: root_order,
            axis_order: root_axis,
            position: root_position * m,
            orientation: root_orientation * rad,
        },
        bones: out,
    })
}

// ---------------------------------------------------------------- CMU marker set

/// The 41 markers of the CMU set, in the order of `../shared/data/cmu_c3d/SOURCE.txt`.
pub const CMU_MARKERS: [&str; 41] = [
    "LFHD", "RFHD", "LBHD", "RBHD", "C7", "T10", "CLAV", "STRN", "RBAC", "LSHO", "LUPA", "LELB",
    "LFRM", "LWRA", "LWRB", "LFIN", "RSHO", "RUPA", "RELB", "RFRM", "RWRA", "RWRB", "RFIN", "LFWT",
    "RFWT", "LBWT", "RBWT", "LTHI", "LKNE", "LSHN", "LANK", "LHEE", "LTOE", "LMT5", "RTHI", "RKNE",
    "RSHN", "RANK", "RHEE", "RTOE", "RMT5",
];

/// The CMU 41-marker set placed on a CMU ASF skeleton by anatomical meaning, as a layout for
/// [`AsfSkeleton::euler_model`] or [`AsfSkeleton::lie_model`] (links are bone names; positions
/// in the bone's frame, ASF axes, metres).
///
/// Body axes are taken from the skeleton at rest: up along the spine (lowerback + upperback +
/// thorax), left from the right to the left hip joint, forward = left × up. Every marker sits a
/// few centimetres off its bone's axis, so none lies on a joint axis (paper III.D):
/// - head (bone `head`): LFHD/RFHD 10 cm forward, LBHD/RBHD 7 cm back, ±6 cm to the side, near
///   the top of the head bone;
/// - trunk (bone `thorax`, the rib cage; T10 is a thoracic vertebra so it moves with it): C7 6 cm
///   behind the neck base, CLAV 7 cm in front of and 3 cm below it, T10 9 cm behind and 10 cm below
///   the thorax bone's start, STRN 9 cm in front of and 5 cm below it, RBAC on the right
///   scapula;
/// - pelvis (bone `root`): LFWT/RFWT (ASIS) 7 cm above, 5 cm in front of and 3 cm lateral to
///   the hip joint centres, LBWT/RBWT (PSIS) 4.5 cm from the midline, 10 cm behind the hips;
/// - arms: SHO on the clavicle 4 cm above the shoulder joint; UPA mid upper arm and ELB at the
///   elbow on the humerus, FRM on the radius, WRA/WRB on the `wrist` bone's end 3 cm to either
///   side (the `wrist` bone carries the forearm twist), FIN on the hand 2 cm above its end;
/// - legs: THI (60 % down) and KNE (at the knee, 5 cm lateral) on the femur, SHN (mid shank) and
///   ANK (at the ankle, 4 cm lateral) on the tibia, HEE behind and below the ankle, TOE above and
///   MT5 lateral to the foot's end (the toe joint) on the foot.
///
/// The toes, fingers and thumbs carry no marker, and the spine (lowerback, upperback, thorax)
/// and neck (lowerneck, upperneck, head) are seen only through the thorax and the head: the set
/// observes 48 of the 62 dofs (`../shared/data/README.md`, checked in `tests/io_asf_amc.rs`).
///
/// Errors: [`ModelError::UnknownName`] when a bone of the CMU skeleton is missing.
pub fn cmu_marker_layout(asf: &AsfSkeleton) -> Result<SensorLayout, ModelError> {
    let bone = |name: &str| -> Result<&AsfBone, ModelError> {
        asf.bone_index(name)
            .map(|i| &asf.bones[i])
            .ok_or_else(|| ModelError::UnknownName {
                what: "ASF bone",
                name: name.to_string(),
            })
    };
    let spine =
        bone("lowerback")?.offset() + bone("upperback")?.offset() + bone("thorax")?.offset();
    let up = spine
        .try_normalize(1e-9)
        .ok_or_else(|| ModelError::Layout {
            message: "the ASF spine has zero length: no up direction".into(),
        })?;
    let hips = bone("lhipjoint")?.offset() - bone("rhipjoint")?.offset();
    let left = (hips - up * hips.dot(&up))
        .try_normalize(1e-9)
        .ok_or_else(|| ModelError::Layout {
            message: "the ASF hip joints coincide: no left direction".into(),
        })?;
    let fwd = left.cross(&up);
    // (left, up, forward) components → ASF vector.
    let v = |l: f64, u: f64, f: f64| left * l + up * u + fwd * f;

    let mut markers: Vec<(String, String, Vec3)> = Vec::new();
    let mut put = |label: &str, link: &str, p: Vec3| {
        markers.push((label.to_string(), link.to_string(), p));
    };

    let head = bone("head")?.offset();
    let thorax = bone("thorax")?.offset();
    let top = head * 0.8;
    put("LFHD", "head", top + v(0.06, 0.02, 0.10));
    put("RFHD", "head", top + v(-0.06, 0.02, 0.10));
    put("LBHD", "head", top + v(0.06, 0.0, -0.07));
    put("RBHD", "head", top + v(-0.06, 0.0, -0.07));
    put("C7", "thorax", thorax + v(0.0, 0.0, -0.06));
    put("T10", "thorax", v(0.0, -0.10, -0.09));
    put("CLAV", "thorax", thorax + v(0.0, -0.03, 0.07));
    put("STRN", "thorax", v(0.0, -0.05, 0.09));
    put("RBAC", "thorax", thorax * 0.5 + v(-0.09, 0.0, -0.08));

    for (s, p) in [(1.0, "L"), (-1.0, "R")] {
        let b = |name: &str| bone(&format!("{}{name}", p.to_ascii_lowercase()));
        let m = |label: &str| format!("{p}{label}");
        let side = |name: &str| format!("{}{name}", p.to_ascii_lowercase());
        // Arm.
        put(
            &m("SHO"),
            &side("clavicle"),
            b("clavicle")?.offset() + v(0.01 * s, 0.04, 0.0),
        );
        let hum = b("humerus")?.offset();
        put(&m("UPA"), &side("humerus"), hum * 0.5 + v(0.0, 0.04, -0.03));
        put(&m("ELB"), &side("humerus"), hum + v(0.0, 0.035, -0.02));
        put(
            &m("FRM"),
            &side("radius"),
            b("radius")?.offset() * 0.6 + v(0.0, 0.035, 0.0),
        );
        let wrist = b("wrist")?.offset();
        put(&m("WRA"), &side("wrist"), wrist + v(0.0, 0.0, 0.03));
        put(&m("WRB"), &side("wrist"), wrist + v(0.0, 0.0, -0.03));
        put(
            &m("FIN"),
            &side("hand"),
            b("hand")?.offset() + v(0.0, 0.02, 0.0),
        );
        // Pelvis.
        let hip = b("hipjoint")?.offset();
        put(&m("FWT"), "root", hip + v(0.03 * s, 0.07, 0.05));
        put(
            &m("BWT"),
            "root",
            v(0.045 * s, hip.dot(&up) + 0.07, hip.dot(&fwd) - 0.10),
        );
        // Leg.
        let femur = b("femur")?.offset();
        put(
            &m("THI"),
            &side("femur"),
            femur * 0.6 + v(0.07 * s, 0.0, 0.0),
        );
        put(&m("KNE"), &side("femur"), femur + v(0.05 * s, 0.0, 0.0));
        let tibia = b("tibia")?.offset();
        put(
            &m("SHN"),
            &side("tibia"),
            tibia * 0.5 + v(0.05 * s, 0.0, 0.02),
        );
        put(&m("ANK"), &side("tibia"), tibia + v(0.04 * s, 0.0, 0.0));
        let foot = b("foot")?.offset();
        put(&m("HEE"), &side("foot"), v(0.0, -0.045, -0.065));
        put(&m("TOE"), &side("foot"), foot + v(0.0, 0.02, 0.0));
        put(&m("MT5"), &side("foot"), foot + v(0.04 * s, 0.0, -0.02));
    }

    // In the order of the CMU label list.
    let mut specs = Vec::with_capacity(CMU_MARKERS.len());
    for label in CMU_MARKERS {
        if let Some((name, link, p)) = markers.iter().find(|m| m.0 == label) {
            specs.push(MarkerSpec {
                name: name.clone(),
                link: link.clone(),
                position: [p.x, p.y, p.z],
            });
        }
    }
    Ok(SensorLayout {
        markers: specs,
        imus: Vec::new(),
    })
}
