//! The Euler representation (the paper's baseline, §II): every SO(3) joint as three revolute
//! joints, the SE(3) base as three prismatic + three revolute joints; the conversions between
//! the two forms of a model and of a configuration.
//!
//! A spherical joint with motion `R` becomes `R = R_{a0}(q0)·R_{a1}(q1)·R_{a2}(q2)`: the first
//! revolute part carries the spherical joint's origin, the others identity origins, the last
//! its `post`. A floating joint with motion `(R, t)` becomes prismatic parts with
//! `t = Σ d_k·a_k` followed by revolute parts for `R`. The expansion is reversible:
//! [`Model::lie`] of [`Model::euler`] is the model it came from.

use std::collections::HashSet;

use super::build::{build, fold_chain, unique_name, Parts};
use super::urdf::{fuse_groups, FuseGroup};
use super::{
    EulerOrder, EulerSpec, Joint, JointKind, Limits, Link, Model, ModelError, Representation,
};
use crate::lie::{Element, Mat3, Vec3, SE3, SO2, SO3};

/// `|cos q1|` below which Euler angles are treated as gimbal-locked (q2 is set to 0).
const GIMBAL_TOL: f64 = 1e-9;

impl EulerOrder {
    /// Every order.
    ///
    /// cbindgen:ignore
    pub const ALL: [EulerOrder; 6] = [
        EulerOrder::XYZ,
        EulerOrder::XZY,
        EulerOrder::YXZ,
        EulerOrder::YZX,
        EulerOrder::ZXY,
        EulerOrder::ZYX,
    ];

    /// The three unit axes, in application order (`XYZ` → x, y, z).
    pub fn axes(self) -> [Vec3; 3] {
        let (x, y, z) = (Vec3::x(), Vec3::y(), Vec3::z());
        match self {
            EulerOrder::XYZ => [x, y, z],
            EulerOrder::XZY => [x, z, y],
            EulerOrder::YXZ => [y, x, z],
            EulerOrder::YZX => [y, z, x],
            EulerOrder::ZXY => [z, x, y],
            EulerOrder::ZYX => [z, y, x],
        }
    }
}

impl EulerSpec {
    /// The rotation axes: all three of a spherical joint's, the last three of a floating one's.
    pub fn rotation_axes(&self) -> &[Vec3] {
        &self.axes[self.axes.len().saturating_sub(3)..]
    }

    /// The translation axes of a floating joint's decomposition (empty for a spherical one).
    pub fn translation_axes(&self) -> &[Vec3] {
        if self.axes.len() == 6 {
            &self.axes[..3]
        } else {
            &[]
        }
    }

    /// `R = R_{a0}(q0)·R_{a1}(q1)·R_{a2}(q2)` over [`EulerSpec::rotation_axes`].
    pub fn rotation_from_angles(&self, q: &[f64; 3]) -> Mat3 {
        rotation_from_axes(self.rotation_axes(), q)
    }

    /// The angles `q` with `rotation_from_angles(q) = r`, for mutually orthogonal unit axes of
    /// either handedness. `q1 ∈ [−π/2, π/2]`, `q0, q2 ∈ (−π, π]`; at gimbal lock
    /// (`|cos q1| < 1e-9`) the solution with `q2 = 0` is returned. A decomposition with fewer
    /// than three axes gives zeros.
    pub fn angles_from_rotation(&self, r: &Mat3) -> [f64; 3] {
        match self.rotation_axes() {
            [a0, a1, a2] => angles_from_axes(&[*a0, *a1, *a2], r),
            _ => [0.0; 3],
        }
    }
}

/// `R_{a0}(q0)·R_{a1}(q1)·R_{a2}(q2)`.
fn rotation_from_axes(axes: &[Vec3], q: &[f64; 3]) -> Mat3 {
    axes.iter().zip(q).fold(Mat3::identity(), |r, (a, &qk)| {
        r * SO3::from_axis_angle(a, qk).matrix()
    })
}

/// Inverse of [`rotation_from_axes`] for orthonormal axes.
///
/// With `B = [a0 a1 a2]` and `s = det B = ±1`, `R_{ak}(q) = B·R_{ek}(s·q)·Bᵀ`, so
/// `M = Bᵀ·R·B = Rx(s·q0)·Ry(s·q1)·Rz(s·q2)`: read the XYZ angles off `M` and scale by `s`.
fn angles_from_axes(axes: &[Vec3; 3], r: &Mat3) -> [f64; 3] {
    let b = Mat3::from_columns(axes);
    let s = if b.determinant() < 0.0 { -1.0 } else { 1.0 };
    let m = b.transpose() * r * b;
    // Rx(x)·Ry(y)·Rz(z) = [[cy·cz, −cy·sz, sy], [·, ·, −sx·cy], [·, ·, cx·cy]].
    let cy = m[(0, 0)].hypot(m[(0, 1)]);
    let y = m[(0, 2)].atan2(cy);
    let (x, z) = if cy > GIMBAL_TOL {
        ((-m[(1, 2)]).atan2(m[(2, 2)]), (-m[(0, 1)]).atan2(m[(0, 0)]))
    } else {
        // Gimbal lock: z = 0, M = Rx(x)·Ry(±π/2), whose row 1 is [sx·sy, cx, −sx·cy].
        let sy = if m[(0, 2)] >= 0.0 { 1.0 } else { -1.0 };
        ((m[(1, 0)] * sy).atan2(m[(1, 1)]), 0.0)
    };
    [s * x, s * y, s * z]
}

impl Model {
    /// The Euler form of this model: every spherical joint as three revolute joints (its
    /// [`EulerSpec`] if it has one, else the axes of `order`, named `<joint>_0/1/2`), every
    /// floating joint as three prismatic (x, y, z, or its spec's) and three revolute (`order`,
    /// or its spec's) joints named `<joint>_0 … _5`. Intermediate links are `<joint>_link0, …`
    /// (suffixed `_2`, `_3`, … on a name clash). `lie_joint` maps each joint to the joint of
    /// `self` it comes from. An Euler model is returned unchanged.
    ///
    /// Never fails on a model built by this crate; if its public fields were edited into an
    /// inconsistent state, returns a clone of `self` (check `representation`). See
    /// [`Model::try_euler`].
    pub fn euler(&self, order: EulerOrder) -> Model {
        self.try_euler(order).unwrap_or_else(|_| self.clone())
    }

    /// [`Model::euler`], reporting a model whose fields were edited into an invalid state.
    pub fn try_euler(&self, order: EulerOrder) -> Result<Model, ModelError> {
        if self.representation == Representation::Euler {
            return Ok(self.clone());
        }
        let m = &revalidated(self)?;
        let mut links: Vec<Link> = m.links.clone();
        let mut taken_links: HashSet<String> = links.iter().map(|l| l.name.clone()).collect();
        let mut taken_joints: HashSet<String> = m
            .joints
            .iter()
            .filter(|j| !matches!(j.kind, JointKind::Spherical | JointKind::Floating))
            .map(|j| j.name.clone())
            .collect();
        let mut joints = Vec::with_capacity(3 * m.joints.len());
        for (i, j) in m.joints.iter().enumerate() {
            let n = match j.kind {
                JointKind::Spherical => 3,
                JointKind::Floating => 6,
                _ => {
                    joints.push(Joint {
                        lie_joint: (i, 0),
                        ..j.clone()
                    });
                    continue;
                }
            };
            let (axes, names, limits) = parts_of(j, n, order);
            let mut chain = vec![j.parent];
            for k in 0..n - 1 {
                let name = unique_name(&format!("{}_link{k}", j.name), &taken_links);
                taken_links.insert(name.clone());
                links.push(Link {
                    name,
                    parent_joint: None,
                });
                chain.push(links.len() - 1);
            }
            chain.push(j.child);
            for k in 0..n {
                let name = unique_name(&names[k], &taken_joints);
                taken_joints.insert(name.clone());
                let axis = axes[k];
                joints.push(Joint {
                    name,
                    kind: if n == 6 && k < 3 {
                        JointKind::Prismatic { axis }
                    } else {
                        JointKind::Revolute { axis }
                    },
                    parent: chain[k],
                    child: chain[k + 1],
                    origin: if k == 0 { j.origin } else { SE3::identity() },
                    post: if k == n - 1 { j.post } else { Mat3::identity() },
                    limits: limits[k],
                    euler: if k == 0 { j.euler.clone() } else { None },
                    offset: 0,
                    lie_joint: (i, k),
                    coupling: None,
                });
            }
        }
        build(Parts {
            name: m.name.clone(),
            links,
            joints,
            markers: m.markers.clone(),
            imus: m.imus.clone(),
            representation: Representation::Euler,
            lie_names: Some(m.joints.iter().map(|j| j.name.clone()).collect()),
            fused_links: m.fused_links.clone(),
        })
    }

    /// The Lie form of this model: every expanded joint of an Euler model (its parts share
    /// `lie_joint.0`) fused back into one spherical or floating joint named
    /// `lie_joint_names[lie_joint.0]`, with the Euler decomposition its first part carries. A
    /// Lie model is returned unchanged. Same failure policy as [`Model::euler`].
    pub fn lie(&self) -> Model {
        self.try_lie().unwrap_or_else(|_| self.clone())
    }

    /// [`Model::lie`], reporting a model whose fields were edited into an invalid state.
    pub fn try_lie(&self) -> Result<Model, ModelError> {
        if self.representation == Representation::Lie {
            return Ok(self.clone());
        }
        let m = &revalidated(self)?;
        let groups: Vec<FuseGroup> = lie_groups(m)
            .into_iter()
            .enumerate()
            .filter(|(_, g)| g.len() > 1)
            .map(|(k, g)| FuseGroup {
                name: m
                    .lie_joint_names
                    .get(k)
                    .cloned()
                    .unwrap_or_else(|| m.joints[g[0]].name.clone()),
                spec: m.joints[g[0]].euler.clone(),
                joints: g,
            })
            .collect();
        fuse_groups(m, &groups, m.fused_links.clone())
    }

    /// Converts a configuration of this (Lie) model into one of `euler` (its Euler form).
    /// Rotations become angles by [`EulerSpec::angles_from_rotation`] over the parts' axes
    /// (gimbal lock: last angle 0). Returns `euler`'s zero configuration if the models or the
    /// configuration do not match; see [`Model::try_configuration_to_euler`].
    pub fn configuration_to_euler(&self, euler: &Model, q_lie: &[Element]) -> Vec<Element> {
        self.try_configuration_to_euler(euler, q_lie)
            .unwrap_or_else(|_| euler.zero_configuration())
    }

    /// [`Model::configuration_to_euler`], reporting a mismatch.
    pub fn try_configuration_to_euler(
        &self,
        euler: &Model,
        q_lie: &[Element],
    ) -> Result<Vec<Element>, ModelError> {
        let groups = matched_groups(euler, self)?;
        check_configuration(self, q_lie)?;
        let mut out = euler.zero_configuration();
        for (k, g) in groups.iter().enumerate() {
            let parts: Vec<&Joint> = g.iter().map(|&i| &euler.joints[i]).collect();
            let (axes, _) = fold_chain(&parts);
            let n = axes.len();
            let rot_axes = || [axes[n - 3], axes[n - 2], axes[n - 1]];
            match (&q_lie[k], n) {
                (Element::SO3(r), 3) => {
                    let q = angles_from_axes(&rot_axes(), r.matrix());
                    for (p, &i) in g.iter().enumerate() {
                        out[i] = Element::SO2(SO2::exp(q[p]));
                    }
                }
                (Element::SE3(x), 6) => {
                    for p in 0..3 {
                        out[g[p]] = Element::R(axes[p].dot(&x.t));
                    }
                    let q = angles_from_axes(&rot_axes(), x.rot.matrix());
                    for p in 0..3 {
                        out[g[3 + p]] = Element::SO2(SO2::exp(q[p]));
                    }
                }
                (e, 1) => {
                    if euler.joints[g[0]].kind.factor().is_some() {
                        out[g[0]] = *e;
                    }
                }
                _ => unreachable_mismatch(&self.joints[k].name)?,
            }
        }
        Ok(out)
    }

    /// Converts a configuration of this (Euler) model into one of `lie` (its Lie form):
    /// `R = R_{a0}(q0)·R_{a1}(q1)·R_{a2}(q2)`, `t = Σ d_k·a_k`. Returns `lie`'s zero
    /// configuration on a mismatch; see [`Model::try_configuration_to_lie`].
    pub fn configuration_to_lie(&self, lie: &Model, q_euler: &[Element]) -> Vec<Element> {
        self.try_configuration_to_lie(lie, q_euler)
            .unwrap_or_else(|_| lie.zero_configuration())
    }

    /// [`Model::configuration_to_lie`], reporting a mismatch.
    pub fn try_configuration_to_lie(
        &self,
        lie: &Model,
        q_euler: &[Element],
    ) -> Result<Vec<Element>, ModelError> {
        let groups = matched_groups(self, lie)?;
        check_configuration(self, q_euler)?;
        let mut out = lie.zero_configuration();
        let angle = |i: usize| match q_euler[i] {
            Element::SO2(r) => r.angle(),
            _ => 0.0,
        };
        for (k, g) in groups.iter().enumerate() {
            let parts: Vec<&Joint> = g.iter().map(|&i| &self.joints[i]).collect();
            let (axes, _) = fold_chain(&parts);
            let n = g.len();
            if n == 1 {
                if lie.joints[k].kind.factor().is_some() {
                    out[k] = q_euler[g[0]];
                }
                continue;
            }
            let q = [angle(g[n - 3]), angle(g[n - 2]), angle(g[n - 1])];
            let r = SO3::from_matrix_unchecked(rotation_from_axes(&axes[n - 3..], &q));
            out[k] = if n == 6 {
                let t = (0..3).fold(Vec3::zeros(), |t, p| match q_euler[g[p]] {
                    Element::R(d) => t + axes[p] * d,
                    _ => t,
                });
                Element::SE3(SE3::new(r, t))
            } else {
                Element::SO3(r)
            };
        }
        Ok(out)
    }
}

/// `m` rebuilt through the validating constructor: the invariants the expansion and fusion rely
/// on hold even if `m`'s public fields were edited.
fn revalidated(m: &Model) -> Result<Model, ModelError> {
    build(Parts {
        name: m.name.clone(),
        links: m.links.clone(),
        joints: m.joints.clone(),
        markers: m.markers.clone(),
        imus: m.imus.clone(),
        representation: m.representation,
        lie_names: Some(m.lie_joint_names.clone()),
        fused_links: m.fused_links.clone(),
    })
}

/// The Euler parts of a spherical (`n = 3`) or floating (`n = 6`) joint: axes, names, limits.
fn parts_of(
    j: &Joint,
    n: usize,
    order: EulerOrder,
) -> (Vec<Vec3>, Vec<String>, Vec<Option<Limits>>) {
    if let Some(spec) = j
        .euler
        .as_ref()
        .filter(|s| s.axes.len() == n && s.names.len() == n)
    {
        let mut limits = spec.limits.clone();
        limits.resize(n, None);
        return (spec.axes.clone(), spec.names.clone(), limits);
    }
    let mut axes: Vec<Vec3> = if n == 6 {
        vec![Vec3::x(), Vec3::y(), Vec3::z()]
    } else {
        Vec::new()
    };
    axes.extend(order.axes());
    let names = (0..n).map(|k| format!("{}_{k}", j.name)).collect();
    (axes, names, vec![None; n])
}

/// The joints of an Euler model grouped by Lie joint (`lie_joint.0`), parts in order.
fn lie_groups(euler: &Model) -> Vec<Vec<usize>> {
    let mut groups: Vec<Vec<usize>> = vec![Vec::new(); euler.lie_joint_names.len()];
    for (i, j) in euler.joints.iter().enumerate() {
        if let Some(g) = groups.get_mut(j.lie_joint.0) {
            g.push(i);
        }
    }
    groups
}

/// [`lie_groups`] of `euler`, checked against the Lie model `lie` (names and kinds).
fn matched_groups(euler: &Model, lie: &Model) -> Result<Vec<Vec<usize>>, ModelError> {
    let mismatch = |message: String| ModelError::ConfigurationMismatch { message };
    if euler.lie_joint_names.len() != lie.joints.len() {
        return Err(mismatch(format!(
            "the Euler model '{}' has {} Lie joints, the Lie model '{}' has {} joints",
            euler.name,
            euler.lie_joint_names.len(),
            lie.name,
            lie.joints.len()
        )));
    }
    let groups = lie_groups(euler);
    for (k, (g, lj)) in groups.iter().zip(&lie.joints).enumerate() {
        let fits = match lj.kind {
            JointKind::Spherical => g.len() == 3,
            JointKind::Floating => g.len() == 6,
            _ => g.len() == 1 && euler.joints[g[0]].kind.name() == lj.kind.name(),
        };
        if euler.lie_joint_names[k] != lj.name || !fits {
            return Err(mismatch(format!(
                "Lie joint {k} is '{}' in the Euler model and {} joint '{}' in the Lie model",
                euler.lie_joint_names[k],
                lj.kind.name(),
                lj.name
            )));
        }
    }
    Ok(groups)
}

/// Checks that `q` has one element of the right kind per joint of `m` (fixed joints: any).
fn check_configuration(m: &Model, q: &[Element]) -> Result<(), ModelError> {
    if q.len() != m.joints.len() {
        return Err(ModelError::ConfigurationMismatch {
            message: format!(
                "the configuration has {} elements, model '{}' has {} joints",
                q.len(),
                m.name,
                m.joints.len()
            ),
        });
    }
    for (j, e) in m.joints.iter().zip(q) {
        if let Some(kind) = j.kind.factor() {
            if e.kind() != kind {
                return Err(ModelError::ConfigurationMismatch {
                    message: format!(
                        "joint '{}' is {} but its element is {:?}",
                        j.name,
                        j.kind.name(),
                        e.kind()
                    ),
                });
            }
        }
    }
    Ok(())
}

fn unreachable_mismatch(joint: &str) -> Result<(), ModelError> {
    Err(ModelError::ConfigurationMismatch {
        message: format!("joint '{joint}' does not match its Euler parts"),
    })
}
