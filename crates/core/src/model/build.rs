//! [`Model::new`]: validation, topological ordering and the derived indices (offsets, paths,
//! the Lie-joint mapping). Every other constructor (URDF loading, fusion, Euler expansion,
//! sensor layouts) ends here, so the invariants documented on [`Model`] hold for every model.

use std::collections::{HashMap, HashSet};

use super::{
    EulerSpec, FusedLink, Imu, Joint, JointKind, Link, Marker, Model, ModelError, Representation,
    MAX_MODEL_LENGTH,
};
use crate::lie::{Mat3, Vec3};

/// Tolerance on `|‖axis‖ − 1|` for a unit axis.
pub(crate) const UNIT_TOL: f64 = 1e-9;
/// Tolerance on `|RᵀR − I|` (largest entry) for a rotation matrix.
const ROT_TOL: f64 = 1e-6;
/// Tolerance on `|aᵢ·aⱼ|` for orthogonal axes.
pub(crate) const ORTHO_TOL: f64 = 1e-6;
/// Translations at most this long count as zero (fusion, Euler parts).
pub(crate) const ZERO_TRANSLATION: f64 = 1e-12;

/// Everything a model is built from; [`build`] validates and orders it.
pub(crate) struct Parts {
    pub name: String,
    pub links: Vec<Link>,
    pub joints: Vec<Joint>,
    pub markers: Vec<Marker>,
    pub imus: Vec<Imu>,
    pub representation: Representation,
    /// Euler models only: names of the Lie joints, indexed by the input `lie_joint.0`.
    /// `None`: derive them (a whole joint keeps its name, an expanded one gets the common
    /// prefix of its parts' names).
    pub lie_names: Option<Vec<String>>,
    pub fused_links: Vec<FusedLink>,
}

impl Model {
    /// Validates and assembles a model.
    ///
    /// Checks: at least one link; unique link, joint, marker and IMU names; joint parent/child
    /// indices in range; finite numbers, translations within ±[`MAX_MODEL_LENGTH`]; unit revolute/prismatic axes (the loaders normalise,
    /// this does not); rotations that are rotations; `lower ≤ upper` limits; Euler
    /// decompositions that fit their joints; one parent joint per link; exactly one root; no
    /// cycle; sensors on existing links.
    ///
    /// Then reorders: `links[0]` is the root, joints are in depth-first order from the root
    /// (siblings keep their input order), and `links[i + 1]` is the child of `joints[i]`; all
    /// indices are renumbered and `Link::parent_joint`, `Joint::offset`, `dof`, `link_path` and
    /// the Lie-joint mapping are set.
    ///
    /// The Lie-joint mapping: in a Lie model every joint is its own Lie joint (`lie_joint` is
    /// overwritten with `(index, 0)`). In an Euler model, a joint with `lie_joint.1 == 0` starts
    /// a Lie joint; a joint with part `k > 0` must directly follow part `k − 1` of the same
    /// `lie_joint.0` as its only child; a Lie joint has 1 part (whole joint), 3 revolute parts
    /// (spherical) or 3 prismatic + 3 revolute parts (floating). `lie_joint.0` is renumbered in
    /// order of appearance, and `lie_joint_names` gets the whole joint's name or the common
    /// prefix of the parts' names (see [`Model::lie`]).
    pub fn new(
        name: String,
        links: Vec<Link>,
        joints: Vec<Joint>,
        markers: Vec<Marker>,
        imus: Vec<Imu>,
        representation: Representation,
    ) -> Result<Model, ModelError> {
        build(Parts {
            name,
            links,
            joints,
            markers,
            imus,
            representation,
            lie_names: None,
            fused_links: Vec::new(),
        })
    }

    /// Indices of the joints whose parent is `link`, in model order.
    pub fn child_joints(&self, link: usize) -> impl Iterator<Item = usize> + '_ {
        (0..self.joints.len()).filter(move |&j| self.joints[j].parent == link)
    }

    /// Index of a joint by name, or [`ModelError::UnknownName`].
    pub fn require_joint(&self, name: &str) -> Result<usize, ModelError> {
        found("joint", name, self.joint_index(name))
    }

    /// Index of a link by name, or [`ModelError::UnknownName`].
    pub fn require_link(&self, name: &str) -> Result<usize, ModelError> {
        found("link", name, self.link_index(name))
    }
}

fn found(what: &'static str, name: &str, index: Option<usize>) -> Result<usize, ModelError> {
    index.ok_or_else(|| ModelError::UnknownName {
        what,
        name: name.to_string(),
    })
}

/// Validates, orders and indexes `p` (see [`Model::new`]).
pub(crate) fn build(p: Parts) -> Result<Model, ModelError> {
    let Parts {
        name,
        links,
        joints,
        markers,
        imus,
        representation,
        lie_names,
        fused_links,
    } = p;
    if links.is_empty() {
        return Err(ModelError::NoLinks);
    }
    check_unique("link", links.iter().map(|l| l.name.as_str()))?;
    check_unique("joint", joints.iter().map(|j| j.name.as_str()))?;
    check_unique("marker", markers.iter().map(|m| m.name.as_str()))?;
    check_unique("IMU", imus.iter().map(|m| m.name.as_str()))?;

    let nl = links.len();
    for j in &joints {
        if j.parent >= nl {
            return Err(ModelError::MissingParentLink {
                joint: j.name.clone(),
                link: format!("#{}", j.parent),
            });
        }
        if j.child >= nl {
            return Err(ModelError::MissingChildLink {
                joint: j.name.clone(),
                link: format!("#{}", j.child),
            });
        }
        validate_joint(j, representation)?;
    }
    for m in &markers {
        check_sensor_link("marker", &m.name, m.link, nl)?;
        check_length("marker", &m.name, "position", &m.position)?;
    }
    for m in &imus {
        check_sensor_link("IMU", &m.name, m.link, nl)?;
        check_length("IMU", &m.name, "position", &m.link_T_sensor.t)?;
        check_rotation("IMU", &m.name, "orientation", m.link_T_sensor.rot.matrix())?;
    }

    // Tree structure: one parent per link, one root, everything reachable.
    let mut parent_of: Vec<Option<usize>> = vec![None; nl];
    for (ji, j) in joints.iter().enumerate() {
        if j.parent == j.child {
            return Err(ModelError::Cycle {
                links: vec![links[j.child].name.clone()],
            });
        }
        if parent_of[j.child].is_some() {
            let names = joints
                .iter()
                .filter(|k| k.child == j.child)
                .map(|k| k.name.clone())
                .collect();
            return Err(ModelError::MultipleParents {
                link: links[j.child].name.clone(),
                joints: names,
            });
        }
        parent_of[j.child] = Some(ji);
    }
    let roots: Vec<usize> = (0..nl).filter(|&l| parent_of[l].is_none()).collect();
    if roots.len() > 1 {
        return Err(ModelError::MultipleRoots {
            roots: roots.iter().map(|&l| links[l].name.clone()).collect(),
        });
    }
    let Some(&root) = roots.first() else {
        return Err(ModelError::Cycle {
            links: find_cycle(0, &parent_of, &joints, &links),
        });
    };
    let mut children: Vec<Vec<usize>> = vec![Vec::new(); nl];
    for (ji, j) in joints.iter().enumerate() {
        children[j.parent].push(ji);
    }
    // Depth-first preorder, siblings in input order (explicit stack: no recursion limit).
    let mut joint_order = Vec::with_capacity(joints.len());
    let mut stack: Vec<usize> = children[root].iter().rev().copied().collect();
    while let Some(ji) = stack.pop() {
        joint_order.push(ji);
        stack.extend(children[joints[ji].child].iter().rev());
    }
    if joint_order.len() < joints.len() {
        let mut seen = vec![false; nl];
        seen[root] = true;
        for &ji in &joint_order {
            seen[joints[ji].child] = true;
        }
        let start = (0..nl).find(|&l| !seen[l]).unwrap_or(0);
        return Err(ModelError::Cycle {
            links: find_cycle(start, &parent_of, &joints, &links),
        });
    }

    // Renumber.
    let mut new_link = vec![0usize; nl];
    new_link[root] = 0;
    for (i, &ji) in joint_order.iter().enumerate() {
        new_link[joints[ji].child] = i + 1;
    }
    let mut old_links: Vec<Option<Link>> = links.into_iter().map(Some).collect();
    let mut old_joints: Vec<Option<Joint>> = joints.into_iter().map(Some).collect();
    let mut links = Vec::with_capacity(nl);
    links.push(take_link(&mut old_links[root], None));
    let mut joints = Vec::with_capacity(joint_order.len());
    for (i, &ji) in joint_order.iter().enumerate() {
        let Some(mut j) = old_joints[ji].take() else {
            continue;
        };
        links.push(take_link(&mut old_links[j.child], Some(i)));
        j.parent = new_link[j.parent];
        j.child = new_link[j.child];
        joints.push(j);
    }
    let mut markers = markers;
    for m in &mut markers {
        m.link = new_link[m.link];
    }
    let mut imus = imus;
    for m in &mut imus {
        m.link = new_link[m.link];
    }

    let lie_joint_names = match representation {
        Representation::Lie => {
            for (i, j) in joints.iter_mut().enumerate() {
                j.lie_joint = (i, 0);
            }
            joints.iter().map(|j| j.name.clone()).collect()
        }
        Representation::Euler => {
            map_euler_groups(&mut joints, &links, &markers, &imus, lie_names.as_deref())?
        }
    };

    let mut dof = 0;
    for j in &mut joints {
        j.offset = dof;
        dof += j.dof();
    }
    let mut link_path: Vec<Vec<usize>> = Vec::with_capacity(links.len());
    link_path.push(Vec::new());
    for (i, j) in joints.iter().enumerate() {
        let mut path = link_path[j.parent].clone();
        if j.dof() > 0 {
            path.push(i);
        }
        link_path.push(path);
    }
    let path_columns = link_path
        .iter()
        .map(|path| {
            let mut cols: Vec<usize> = path
                .iter()
                .flat_map(|&j| joints[j].offset..joints[j].offset + joints[j].dof())
                .collect();
            cols.sort_unstable();
            cols
        })
        .collect();
    let mut link_markers = vec![Vec::new(); links.len()];
    for (i, m) in markers.iter().enumerate() {
        link_markers[m.link].push(i);
    }
    let subtree_markers = (0..joints.len())
        .map(|j| {
            (0..markers.len())
                .filter(|&i| link_path[markers[i].link].contains(&j))
                .collect()
        })
        .collect();

    Ok(Model {
        name,
        links,
        joints,
        markers,
        imus,
        representation,
        dof,
        link_path,
        path_columns,
        link_markers,
        subtree_markers,
        lie_joint_names,
        fused_links,
    })
}

fn take_link(slot: &mut Option<Link>, parent_joint: Option<usize>) -> Link {
    let name = slot.take().map(|l| l.name).unwrap_or_default();
    Link { name, parent_joint }
}

/// Groups the joints of an Euler model into Lie joints (see [`Model::new`]), checks each group
/// and renumbers `lie_joint`; returns the Lie joint names.
fn map_euler_groups(
    joints: &mut [Joint],
    links: &[Link],
    markers: &[Marker],
    imus: &[Imu],
    given_names: Option<&[String]>,
) -> Result<Vec<String>, ModelError> {
    let mut groups: Vec<Vec<usize>> = Vec::new();
    for i in 0..joints.len() {
        let (id, part) = joints[i].lie_joint;
        if part == 0 {
            groups.push(vec![i]);
            continue;
        }
        let follows = i > 0
            && joints[i - 1].lie_joint == (id, part - 1)
            && joints[i].parent == joints[i - 1].child;
        match groups.last_mut() {
            Some(g) if follows => g.push(i),
            _ => {
                return Err(ModelError::InvalidLieMapping {
                    joint: joints[i].name.clone(),
                    message: format!(
                        "part {part} of Lie joint #{id} does not directly follow part {} as the \
                         child of its link",
                        part - 1
                    ),
                })
            }
        }
    }
    let mut n_children = vec![0usize; links.len()];
    for j in joints.iter() {
        n_children[j.parent] += 1;
    }
    let mut names = Vec::with_capacity(groups.len());
    let mut taken = HashSet::new();
    for (g, members) in groups.iter().enumerate() {
        let first = &joints[members[0]];
        let given = given_names.and_then(|n| n.get(first.lie_joint.0)).cloned();
        let name = if members.len() == 1 {
            if first.euler.is_some() {
                return Err(ModelError::InvalidEulerSpec {
                    joint: first.name.clone(),
                    message: "a revolute or prismatic joint that is not the first part of an \
                              expanded joint cannot carry an Euler decomposition"
                        .into(),
                });
            }
            given.unwrap_or_else(|| first.name.clone())
        } else {
            let parts: Vec<&Joint> = members.iter().map(|&k| &joints[k]).collect();
            let name = given.unwrap_or_else(|| {
                let part_names: Vec<&str> = parts.iter().map(|j| j.name.as_str()).collect();
                common_prefix_name(&part_names).unwrap_or_else(|| first.name.clone())
            });
            check_euler_group(&parts, &name, links, &n_children, markers, imus)?;
            name
        };
        let name = unique_name(&name, &taken);
        taken.insert(name.clone());
        names.push(name);
        for (part, &k) in members.iter().enumerate() {
            joints[k].lie_joint = (g, part);
        }
    }
    Ok(names)
}

/// Checks that the parts of one expanded joint form a spherical (3 revolute) or floating
/// (3 prismatic + 3 revolute) joint that [`Model::lie`] can fuse.
fn check_euler_group(
    parts: &[&Joint],
    lie_name: &str,
    links: &[Link],
    n_children: &[usize],
    markers: &[Marker],
    imus: &[Imu],
) -> Result<(), ModelError> {
    let bad = |j: &Joint, message: String| ModelError::InvalidLieMapping {
        joint: j.name.clone(),
        message,
    };
    let kinds_ok = match parts.len() {
        3 => parts
            .iter()
            .all(|j| matches!(j.kind, JointKind::Revolute { .. })),
        6 => {
            parts[..3]
                .iter()
                .all(|j| matches!(j.kind, JointKind::Prismatic { .. }))
                && parts[3..]
                    .iter()
                    .all(|j| matches!(j.kind, JointKind::Revolute { .. }))
        }
        _ => false,
    };
    if !kinds_ok {
        return Err(bad(
            parts[0],
            format!(
                "an expanded joint has 3 revolute parts (spherical) or 3 prismatic then 3 \
                 revolute parts (floating); '{lie_name}' has {} parts of kinds {}",
                parts.len(),
                parts
                    .iter()
                    .map(|j| j.kind.name())
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
        ));
    }
    for (k, j) in parts.iter().enumerate() {
        if j.coupling.is_some() {
            return Err(bad(
                j,
                "a joint with a coupled translation cannot be part of an expanded joint".into(),
            ));
        }
        if k > 0 && j.origin.t.norm() > ZERO_TRANSLATION {
            return Err(bad(
                j,
                "a part after the first must have a zero origin translation".into(),
            ));
        }
        if k > 0 && j.euler.is_some() {
            return Err(bad(
                j,
                "only the first part may carry the Euler decomposition".into(),
            ));
        }
        if k + 1 < parts.len() {
            let link = j.child;
            if n_children[link] != 1 {
                return Err(bad(
                    j,
                    format!(
                        "intermediate link '{}' of '{lie_name}' must have exactly one child joint",
                        links[link].name
                    ),
                ));
            }
            let on_link = markers
                .iter()
                .map(|m| ("marker", &m.name, m.link))
                .chain(imus.iter().map(|m| ("IMU", &m.name, m.link)))
                .find(|s| s.2 == link);
            if let Some((what, sensor, _)) = on_link {
                return Err(ModelError::SensorOnRemovedLink {
                    what,
                    sensor: sensor.clone(),
                    link: links[link].name.clone(),
                    joint: lie_name.to_string(),
                });
            }
        }
    }
    let (axes, _) = fold_chain(parts);
    let n = parts.len();
    if !orthogonal(&axes[n - 3..]) || (n == 6 && !orthogonal(&axes[..3])) {
        return Err(bad(
            parts[0],
            format!("the axes of '{lie_name}' are not mutually orthogonal"),
        ));
    }
    if let Some(spec) = &parts[0].euler {
        let matches = spec.axes.len() == n
            && spec
                .axes
                .iter()
                .zip(&axes)
                .all(|(a, b)| (a - b).amax() <= 1e-9);
        if !matches {
            return Err(ModelError::InvalidEulerSpec {
                joint: parts[0].name.clone(),
                message: format!(
                    "the decomposition carried for '{lie_name}' does not match its parts' axes"
                ),
            });
        }
    }
    Ok(())
}

/// Axes of a chain of one-dof joints expressed in the first joint's frame, and the fixed
/// rotation left after the last motion.
///
/// `O₁·X₁(q₁)·P₁·O₂·X₂(q₂)·P₂ ⋯ = O₁·X'₁(q₁)·X'₂(q₂) ⋯ X'ₙ(qₙ)·post` with `Cₖ = P₁·O₂·P₂ ⋯ Oₖ`
/// (rotations only; the origins after the first have zero translation), `a'ₖ = Cₖ·aₖ`,
/// `post = Cₙ·Pₙ`.
pub(crate) fn fold_chain(parts: &[&Joint]) -> (Vec<Vec3>, Mat3) {
    let mut c = Mat3::identity();
    let mut axes = Vec::with_capacity(parts.len());
    for (k, j) in parts.iter().enumerate() {
        if k > 0 {
            c *= j.origin.rot.matrix();
        }
        let a = match &j.kind {
            JointKind::Revolute { axis } | JointKind::Prismatic { axis } => c * axis,
            _ => Vec3::zeros(),
        };
        let n = a.norm();
        axes.push(if n > 0.0 { a / n } else { a });
        c *= j.post;
    }
    (axes, c)
}

/// Whether the vectors are mutually orthogonal (within [`ORTHO_TOL`]).
pub(crate) fn orthogonal(axes: &[Vec3]) -> bool {
    (0..axes.len()).all(|i| (i + 1..axes.len()).all(|k| axes[i].dot(&axes[k]).abs() <= ORTHO_TOL))
}

fn validate_joint(j: &Joint, representation: Representation) -> Result<(), ModelError> {
    check_length("joint", &j.name, "origin translation", &j.origin.t)?;
    check_rotation("joint", &j.name, "origin rotation", j.origin.rot.matrix())?;
    check_rotation("joint", &j.name, "post rotation", &j.post)?;
    if let Some(c) = &j.coupling {
        if !matches!(j.kind, JointKind::Revolute { .. }) {
            return Err(ModelError::InvalidLieMapping {
                joint: j.name.clone(),
                message: format!(
                    "a {} joint cannot carry a coupled translation",
                    j.kind.name()
                ),
            });
        }
        for (axis, _) in &c.terms {
            check_vec("joint", &j.name, "coupled translation axis", axis)?;
        }
    }
    match &j.kind {
        JointKind::Revolute { axis } | JointKind::Prismatic { axis } => {
            check_vec("joint", &j.name, "axis", axis)?;
            let n = axis.norm();
            if n == 0.0 {
                return Err(ModelError::ZeroAxis {
                    joint: j.name.clone(),
                });
            }
            if (n - 1.0).abs() > UNIT_TOL {
                return Err(ModelError::NonUnitAxis {
                    joint: j.name.clone(),
                });
            }
        }
        JointKind::Spherical | JointKind::Floating => {
            if representation == Representation::Euler {
                return Err(ModelError::WrongRepresentation {
                    joint: j.name.clone(),
                    kind: j.kind.name(),
                });
            }
        }
        JointKind::Fixed => {}
    }
    if let Some(l) = &j.limits {
        check_num("joint", &j.name, "lower limit", l.lower)?;
        check_num("joint", &j.name, "upper limit", l.upper)?;
        if l.lower > l.upper {
            return Err(ModelError::InvalidLimits {
                joint: j.name.clone(),
                lower: l.lower,
                upper: l.upper,
            });
        }
    }
    if let Some(spec) = &j.euler {
        let n = match (&j.kind, representation) {
            (JointKind::Spherical, _) => 3,
            (JointKind::Floating, _) => 6,
            // In an Euler model the first part carries its Lie joint's spec; the group check
            // compares it with the parts.
            (_, Representation::Euler) => spec.axes.len(),
            _ => {
                return Err(ModelError::InvalidEulerSpec {
                    joint: j.name.clone(),
                    message: format!("a {} joint has no Euler decomposition", j.kind.name()),
                })
            }
        };
        validate_spec(&j.name, spec, n)?;
    }
    Ok(())
}

/// Checks an Euler decomposition with `n` (3 or 6) axes.
pub(crate) fn validate_spec(joint: &str, spec: &EulerSpec, n: usize) -> Result<(), ModelError> {
    let bad = |message: String| ModelError::InvalidEulerSpec {
        joint: joint.to_string(),
        message,
    };
    if n != 3 && n != 6 {
        return Err(bad(format!("{n} axes; expected 3 or 6")));
    }
    if spec.axes.len() != n {
        return Err(bad(format!("{} axes; expected {n}", spec.axes.len())));
    }
    if spec.names.len() != n {
        return Err(bad(format!("{} names; expected {n}", spec.names.len())));
    }
    if !spec.limits.is_empty() && spec.limits.len() != n {
        return Err(bad(format!(
            "{} limits; expected {n} or none",
            spec.limits.len()
        )));
    }
    for (k, a) in spec.axes.iter().enumerate() {
        check_vec("joint", joint, &format!("Euler axis {k}"), a)?;
        if (a.norm() - 1.0).abs() > UNIT_TOL {
            return Err(bad(format!("axis {k} is not a unit vector")));
        }
    }
    if !orthogonal(&spec.axes[n - 3..]) || (n == 6 && !orthogonal(&spec.axes[..3])) {
        return Err(bad("axes are not mutually orthogonal".into()));
    }
    for (k, l) in spec.limits.iter().enumerate() {
        if let Some(l) = l {
            check_num("joint", joint, &format!("Euler limit {k} lower"), l.lower)?;
            check_num("joint", joint, &format!("Euler limit {k} upper"), l.upper)?;
            if l.lower > l.upper {
                return Err(bad(format!("limit {k} has lower > upper")));
            }
        }
    }
    Ok(())
}

fn check_sensor_link(
    what: &'static str,
    name: &str,
    link: usize,
    nl: usize,
) -> Result<(), ModelError> {
    if link >= nl {
        return Err(ModelError::UnknownSensorLink {
            what,
            sensor: name.to_string(),
            link: format!("#{link}"),
        });
    }
    Ok(())
}

pub(crate) fn check_num(
    what: &'static str,
    name: &str,
    field: &str,
    x: f64,
) -> Result<(), ModelError> {
    if x.is_finite() {
        Ok(())
    } else {
        Err(ModelError::NonFinite {
            what,
            name: name.to_string(),
            field: field.to_string(),
        })
    }
}

pub(crate) fn check_vec(
    what: &'static str,
    name: &str,
    field: &str,
    v: &Vec3,
) -> Result<(), ModelError> {
    v.iter().try_for_each(|&x| check_num(what, name, field, x))
}

/// [`check_vec`], and every coordinate within ±[`MAX_MODEL_LENGTH`].
fn check_length(what: &'static str, name: &str, field: &str, v: &Vec3) -> Result<(), ModelError> {
    check_vec(what, name, field, v)?;
    match v.iter().find(|x| x.abs() > MAX_MODEL_LENGTH) {
        Some(&value) => Err(ModelError::OutOfRange {
            what,
            name: name.to_string(),
            field: field.to_string(),
            value,
        }),
        None => Ok(()),
    }
}

fn check_rotation(what: &'static str, name: &str, field: &str, r: &Mat3) -> Result<(), ModelError> {
    r.iter()
        .try_for_each(|&x| check_num(what, name, field, x))?;
    let err = (r.transpose() * r - Mat3::identity()).amax();
    if err > ROT_TOL || r.determinant() <= 0.0 {
        return Err(ModelError::InvalidRotation {
            what,
            name: name.to_string(),
            field: field.to_string(),
        });
    }
    Ok(())
}

fn check_unique<'a>(
    what: &'static str,
    names: impl Iterator<Item = &'a str>,
) -> Result<(), ModelError> {
    let mut seen = HashSet::new();
    for n in names {
        if !seen.insert(n) {
            return Err(ModelError::Duplicate {
                what,
                name: n.to_string(),
            });
        }
    }
    Ok(())
}

/// The links of a cycle reached by walking up from `start`, parent first.
fn find_cycle(
    start: usize,
    parent_of: &[Option<usize>],
    joints: &[Joint],
    links: &[Link],
) -> Vec<String> {
    let mut pos: HashMap<usize, usize> = HashMap::new();
    let mut walk = Vec::new();
    let mut l = start;
    loop {
        if let Some(&p) = pos.get(&l) {
            let mut cycle: Vec<String> = walk[p..]
                .iter()
                .map(|&k: &usize| links[k].name.clone())
                .collect();
            cycle.reverse();
            return cycle;
        }
        pos.insert(l, walk.len());
        walk.push(l);
        match parent_of[l] {
            Some(j) => l = joints[j].parent,
            // Not on a cycle after all (cannot happen when called on an unreachable link).
            None => return walk.iter().map(|&k| links[k].name.clone()).collect(),
        }
    }
}

/// A name for a joint made of the joints `names`: their common prefix, cut back to the last
/// separator (`_`, `-`, `.`, `:`, space) when it ends inside a word, trailing separators
/// removed — `jRightShoulder_rotx/roty/rotz` → `jRightShoulder`, `hipX/hipY/hipZ` → `hip`.
/// `None` when nothing is left.
pub(crate) fn common_prefix_name(names: &[&str]) -> Option<String> {
    let first = *names.first()?;
    let mut len = first.len();
    for n in &names[1..] {
        len = first
            .char_indices()
            .zip(n.chars())
            .take_while(|((_, a), b)| a == b)
            .last()
            .map_or(0, |((i, a), _)| i + a.len_utf8())
            .min(len);
    }
    let is_sep = |c: char| matches!(c, '_' | '-' | '.' | ':' | ' ');
    let prefix = &first[..len];
    let at_boundary = names
        .iter()
        .all(|n| n[len..].chars().next().is_none_or(is_sep));
    let cut = if at_boundary {
        prefix
    } else {
        match prefix.rfind(is_sep) {
            Some(i) if !prefix[..i].trim_end_matches(is_sep).is_empty() => &prefix[..i],
            _ => prefix,
        }
    };
    let cut = cut.trim_end_matches(is_sep);
    (!cut.is_empty()).then(|| cut.to_string())
}

/// `base`, or `base_2`, `base_3`, … — the first not in `taken`.
pub(crate) fn unique_name(base: &str, taken: &HashSet<String>) -> String {
    if !taken.contains(base) {
        return base.to_string();
    }
    (2..)
        .map(|k| format!("{base}_{k}"))
        .find(|n| !taken.contains(n))
        .unwrap_or_else(|| base.to_string())
}
