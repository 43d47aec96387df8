//! The immutable skeleton: links, joints, sensors; URDF and sensor-layout loading; the Lie and
//! Euler representations of one skeleton.
//!
//! A [`Model`] is built once and shared (`Arc<Model>`); every mutable buffer lives in a
//! workspace sized from it (model/data split, as in Pinocchio).
//!
//! Frames: each link has a frame; a joint connects `parent` to `child` link with
//! `parent_T_child = origin · motion(q) · Rot(post)`, where `origin` is the URDF `<origin>`
//! (`parent_T_joint`), `motion(q)` the joint's own motion (rotation about / translation along
//! `axis` expressed in the joint frame, a free rotation for spherical, a free pose for floating),
//! and `post` a fixed rotation (identity except where fusion folded intermediate origins into it).
//! The frame `world_T_parent · origin · motion(q)` is the joint's *moving frame*; its origin is the
//! child link's origin.

mod build;
pub mod builtin;
mod coupling;
mod error;
mod euler;
mod layout;
mod urdf;
mod urdf_write;

pub use coupling::{CoupledTranslation, CouplingFunction, CubicSpline};
pub use error::{ModelError, MAX_MODEL_FILE_BYTES, MAX_MODEL_LENGTH};
pub use layout::{ImuSpec, MarkerSpec, SensorLayout};
pub use urdf::UrdfOptions;

use crate::lie::{Element, FactorKind, Mat3, Vec3, SE3};

/// Which parametrisation of the skeleton's joints a model uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Representation {
    /// SE(3) base, SO(3) spherical joints, SO(2) revolute joints, R prismatic joints.
    Lie,
    /// Only revolute (SO(2)) and prismatic (R) joints: each SO(3) joint is three revolute joints.
    Euler,
}

/// An order of three rotation axes for Euler angles, e.g. `XYZ` means `R = Rx(a)·Ry(b)·Rz(c)`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EulerOrder {
    XYZ,
    XZY,
    YXZ,
    YZX,
    ZXY,
    ZYX,
}

/// Position limits of a one-degree-of-freedom joint (rad or m).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Limits {
    /// Lower bound.
    pub lower: f64,
    /// Upper bound.
    pub upper: f64,
}

/// The three revolute joints (axes in the joint frame, original names, limits) that make up a
/// spherical joint, or the three prismatic + three revolute joints of a floating base.
#[derive(Clone, Debug, PartialEq)]
pub struct EulerSpec {
    /// Unit axes in the joint frame, applied left to right: `R = R_{a0}(q0)·R_{a1}(q1)·R_{a2}(q2)`.
    /// For a floating joint: first the three prismatic axes, then the three revolute axes.
    pub axes: Vec<Vec3>,
    /// Names of the one-degree-of-freedom joints (from the URDF when fused, generated otherwise).
    pub names: Vec<String>,
    /// Limits of each one-degree-of-freedom joint, where known.
    pub limits: Vec<Option<Limits>>,
}

/// What a joint does.
#[derive(Clone, Debug, PartialEq)]
pub enum JointKind {
    /// No motion (0 dof).
    Fixed,
    /// Rotation about a unit axis of the joint frame: SO(2), 1 dof.
    Revolute { axis: Vec3 },
    /// Translation along a unit axis of the joint frame: R, 1 dof.
    Prismatic { axis: Vec3 },
    /// Free rotation: SO(3), 3 dof.
    Spherical,
    /// Free pose: SE(3), 6 dof, tangent `[ρ; φ]`.
    Floating,
}

impl JointKind {
    /// The Lie group factor of this joint, `None` for a fixed joint.
    pub fn factor(&self) -> Option<FactorKind> {
        match self {
            JointKind::Fixed => None,
            JointKind::Revolute { .. } => Some(FactorKind::SO2),
            JointKind::Prismatic { .. } => Some(FactorKind::R),
            JointKind::Spherical => Some(FactorKind::SO3),
            JointKind::Floating => Some(FactorKind::SE3),
        }
    }

    /// Degrees of freedom (tangent dimension).
    pub fn dof(&self) -> usize {
        self.factor().map_or(0, FactorKind::dim)
    }

    /// Short name used in listings and the C API: `fixed`, `revolute`, `prismatic`, `spherical`,
    /// `floating`.
    pub fn name(&self) -> &'static str {
        match self {
            JointKind::Fixed => "fixed",
            JointKind::Revolute { .. } => "revolute",
            JointKind::Prismatic { .. } => "prismatic",
            JointKind::Spherical => "spherical",
            JointKind::Floating => "floating",
        }
    }
}

/// A link (rigid body) of the tree.
#[derive(Clone, Debug, PartialEq)]
pub struct Link {
    /// Unique name.
    pub name: String,
    /// Index of the joint whose child this link is; `None` for the root (fixed to the world).
    pub parent_joint: Option<usize>,
}

/// A joint between two links.
#[derive(Clone, Debug, PartialEq)]
pub struct Joint {
    /// Unique name.
    pub name: String,
    /// What the joint does.
    pub kind: JointKind,
    /// Parent link index.
    pub parent: usize,
    /// Child link index.
    pub child: usize,
    /// `parent_T_joint`: the fixed placement of the joint frame in the parent link frame.
    pub origin: SE3,
    /// Fixed rotation after the joint motion: `moving_R_child` (identity unless fused).
    pub post: Mat3,
    /// Position limits for one-dof joints, where known.
    pub limits: Option<Limits>,
    /// For spherical and floating joints: their one-dof Euler decomposition. In an Euler model,
    /// the first part of an expanded joint carries the decomposition of the joint it came from
    /// (`None` if that joint had none), so that [`Model::lie`] restores it exactly.
    pub euler: Option<EulerSpec>,
    /// Offset of this joint's coordinates in the position tangent (and in ω and α); its length
    /// is `kind.dof()`.
    pub offset: usize,
    /// Which joint of the Lie form this joint is (part of), and which part (0 for whole joints,
    /// 0..3 or 0..6 for the pieces of an expanded spherical/floating joint).
    pub lie_joint: (usize, usize),
    /// Revolute joints only: a translation of the moving frame that follows the angle,
    /// `joint_T_moving(q) = [Rot(axis, q), t(q)]` (OpenSim's knee; eq. C1 in `coupling.rs`).
    /// `None` everywhere else.
    pub coupling: Option<CoupledTranslation>,
}

impl Joint {
    /// Degrees of freedom.
    pub fn dof(&self) -> usize {
        self.kind.dof()
    }
}

/// A marker: a point fixed on a link.
#[derive(Clone, Debug, PartialEq)]
pub struct Marker {
    /// Unique name (the label in C3D/TRC files).
    pub name: String,
    /// Link index.
    pub link: usize,
    /// Position in the link frame (m).
    pub position: Vec3,
}

/// An IMU (gyroscope + accelerometer) fixed on a link.
#[derive(Clone, Debug, PartialEq)]
#[allow(non_snake_case)] // frame names `a_T_b` (crate conventions)
pub struct Imu {
    /// Unique name.
    pub name: String,
    /// Link index.
    pub link: usize,
    /// `link_T_sensor`: the sensor frame in the link frame.
    pub link_T_sensor: SE3,
}

/// A URDF link that fusion removed: an intermediate link of a revolute triple (or of the
/// prismatic/revolute chain of a floating base) now inside one spherical (floating) joint.
#[derive(Clone, Debug, PartialEq)]
pub struct FusedLink {
    /// The URDF link name.
    pub link: String,
    /// The name of the fused joint that absorbed it.
    pub joint: String,
}

/// An immutable skeleton with its sensors, in one representation.
///
/// Invariants (checked by the constructors): joints are in topological order (a joint's parent
/// link is the root or the child of an earlier joint); every link but the root (index 0) is the
/// child of exactly one joint; names are unique; axes are unit; all numbers are finite. Link
/// `i + 1` is the child of joint `i`, so links too are in topological order (parents first).
#[derive(Clone, Debug)]
pub struct Model {
    /// Model name (URDF robot name).
    pub name: String,
    /// Links; index 0 is the root, fixed to the world.
    pub links: Vec<Link>,
    /// Joints in topological order.
    pub joints: Vec<Joint>,
    /// Markers.
    pub markers: Vec<Marker>,
    /// IMUs.
    pub imus: Vec<Imu>,
    /// Which representation the joints use.
    pub representation: Representation,
    /// Position tangent dimension `p`.
    pub dof: usize,
    /// For each link: indices of the moving joints (dof > 0) from the root down to the link
    /// (Pinocchio's `supports`).
    pub link_path: Vec<Vec<usize>>,
    /// For each link: the position-tangent columns of the joints on its path, ascending (the
    /// only columns of a Jacobian of a sensor on that link that can be nonzero).
    pub path_columns: Vec<Vec<usize>>,
    /// For each link: the markers on it, ascending.
    pub link_markers: Vec<Vec<usize>>,
    /// For each joint: the markers on the links of its subtree, ascending (empty for a fixed
    /// joint; Pinocchio's `subtrees`, over markers).
    pub subtree_markers: Vec<Vec<usize>>,
    /// Names of the joints of the Lie form, indexed by `Joint::lie_joint.0`.
    pub lie_joint_names: Vec<String>,
    /// URDF links removed by fusion (empty unless loaded with fusion); a sensor placed on one of
    /// them is reported as such instead of as an unknown link.
    pub fused_links: Vec<FusedLink>,
}

impl Model {
    /// Indices of the joints with at least one degree of freedom, in model order.
    pub fn moving_joints(&self) -> impl Iterator<Item = usize> + '_ {
        (0..self.joints.len()).filter(move |&j| self.joints[j].dof() > 0)
    }

    /// The identity (zero) configuration: one element per joint (fixed joints hold `R(0)`).
    pub fn zero_configuration(&self) -> Vec<Element> {
        self.joints
            .iter()
            .map(|j| match j.kind.factor() {
                Some(k) => Element::identity(k),
                None => Element::R(0.0),
            })
            .collect()
    }

    /// Index of a link by name.
    pub fn link_index(&self, name: &str) -> Option<usize> {
        self.links.iter().position(|l| l.name == name)
    }

    /// Index of a joint by name.
    pub fn joint_index(&self, name: &str) -> Option<usize> {
        self.joints.iter().position(|j| j.name == name)
    }

    /// Index of a marker by name.
    pub fn marker_index(&self, name: &str) -> Option<usize> {
        self.markers.iter().position(|m| m.name == name)
    }

    /// Index of an IMU by name.
    pub fn imu_index(&self, name: &str) -> Option<usize> {
        self.imus.iter().position(|m| m.name == name)
    }
}
