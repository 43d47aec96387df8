//! Names for the null space of an observability test: whole-body directions of the root (heading,
//! tilt, position, velocity), single-joint directions (a hinge, a ball joint's twist about the
//! vertical), and coupled remainders.

use nalgebra::{DMatrix, DVector, Matrix6xX, Vector6};

use super::observability::{distance_to_span, orthonormal_basis, UnobservableDirection};
use crate::kinematics::Data;
use crate::lie::Vec3;
use crate::model::{JointKind, Model};

/// A direction counts as unobservable when it lies within this distance of the null space.
const IN_SPAN: f64 = 1e-5;

/// Names the θ null space `theta_null` (orthonormal columns, length `dof`) and, when given, the
/// whole-state null space `null` (`3·dof` rows; used for the whole-body velocity). `data` holds
/// the kinematics and joint twists at the configuration tested.
pub(crate) fn name_directions(
    model: &Model,
    data: &Data,
    theta_null: &DMatrix<f64>,
    null: Option<&DMatrix<f64>>,
    gravity: &Vec3,
) -> Vec<UnobservableDirection> {
    let p = model.dof;
    let mut out = Vec::new();
    if theta_null.ncols() == 0 && null.is_none_or(|n| n.ncols() == 0) {
        return out;
    }
    let mut named: Vec<DVector<f64>> = Vec::new();
    let up = (-gravity).try_normalize(1e-12).unwrap_or_else(Vec3::z);
    let h1 = up
        .cross(&Vec3::x())
        .try_normalize(1e-6)
        .unwrap_or_else(|| up.cross(&Vec3::y()).normalize());
    let h2 = up.cross(&h1);
    let root = root_link(model);
    let c = data.world_p_link[root];
    let cols = &model.path_columns[root];
    let twists = Matrix6xX::from_fn(cols.len(), |r, k| data.twists[(r, cols[k])]);
    // Coordinates of the root's path that move the root link by the world twist `[v; w]`.
    let solve = |v: Vec3, w: Vec3| -> Option<DVector<f64>> {
        if cols.is_empty() {
            return None;
        }
        let t = Vector6::new(v.x, v.y, v.z, w.x, w.y, w.z);
        let svd = twists.clone().svd(true, true);
        let x = svd.solve(&t, 1e-12).ok()?;
        if (&twists * &x - t).norm() > 1e-9 * t.norm() {
            return None;
        }
        let mut d = DVector::zeros(p);
        for (k, &col) in cols.iter().enumerate() {
            d[col] = x[k];
        }
        Some(d.normalize())
    };
    let unseen = |d: &DVector<f64>| distance_to_span(theta_null, d) < IN_SPAN;
    let whole: [(&str, Vec<(Vec3, Vec3)>); 3] = [
        (
            "whole-body heading (rotation about the vertical)",
            vec![(c.cross(&up), up)],
        ),
        (
            "whole-body tilt (rotation about a horizontal axis)",
            vec![(c.cross(&h1), h1), (c.cross(&h2), h2)],
        ),
        (
            "whole-body position",
            vec![
                (Vec3::x(), Vec3::zeros()),
                (Vec3::y(), Vec3::zeros()),
                (Vec3::z(), Vec3::zeros()),
            ],
        ),
    ];
    for (what, twists) in whole {
        let dirs: Vec<DVector<f64>> = twists.iter().filter_map(|&(v, w)| solve(v, w)).collect();
        let hidden: Vec<&DVector<f64>> = dirs.iter().filter(|d| unseen(d)).collect();
        if hidden.is_empty() {
            continue;
        }
        let what = if hidden.len() < dirs.len() {
            format!("{what}, {} of {} axes", hidden.len(), dirs.len())
        } else {
            what.to_string()
        };
        for d in &hidden {
            named.push((*d).clone());
        }
        out.push(direction(model, what, hidden[0]));
    }
    // The root's linear velocity: a pure-rate null direction (θ part zero).
    if let Some(null) = null {
        let dirs: Vec<DVector<f64>> = [Vec3::x(), Vec3::y(), Vec3::z()]
            .iter()
            .filter_map(|&e| solve(e, Vec3::zeros()))
            .collect();
        let lifted: Vec<DVector<f64>> = dirs
            .iter()
            .map(|d| {
                let mut s = DVector::zeros(3 * p);
                s.rows_mut(p, p).copy_from(d);
                s
            })
            .filter(|s| distance_to_span(null, s) < IN_SPAN)
            .collect();
        if !lifted.is_empty() {
            let what = if lifted.len() < dirs.len() {
                format!(
                    "whole-body velocity, {} of {} axes",
                    lifted.len(),
                    dirs.len()
                )
            } else {
                "whole-body velocity".to_string()
            };
            let joints = joints_of(model, &lifted[0].rows(p, p).into_owned());
            out.push(UnobservableDirection {
                description: what,
                joints,
                direction: lifted[0].iter().copied().collect(),
            });
        }
    }
    let mut rest = remove(theta_null, &named);
    // Single-joint directions: the part of the null space that moves joint j alone.
    for (j, joint) in model.joints.iter().enumerate() {
        let (o, d) = (joint.offset, joint.dof());
        if d == 0 || rest.ncols() == 0 {
            continue;
        }
        let k = rest.ncols();
        let mut outside = DMatrix::zeros((p - d).max(k), k);
        for (r, row) in (0..p).filter(|&r| r < o || r >= o + d).enumerate() {
            outside.row_mut(r).copy_from(&rest.row(row));
        }
        let svd = outside.svd(false, true);
        let Some(vt) = svd.v_t else { continue };
        let mut found = Vec::new();
        for (s, coef) in svd.singular_values.iter().zip(vt.row_iter()) {
            if *s < 1e-6 {
                let x = &rest * coef.transpose();
                if x.norm() > 0.5 {
                    found.push(x.normalize());
                }
            }
        }
        if found.is_empty() {
            continue;
        }
        if found.len() == d && d > 1 {
            out.push(direction(
                model,
                format!("{} (every direction)", joint.name),
                &found[0],
            ));
        } else {
            for x in &found {
                let local: Vec<f64> = (o..o + d).map(|c| x[c]).collect();
                let what = describe_joint(model, data, j, &local, &up);
                out.push(direction(model, what, x));
            }
        }
        named.extend(found);
        rest = remove(theta_null, &named);
    }
    for x in rest.column_iter() {
        let x = x.into_owned();
        let joints = joints_of(model, &x);
        out.push(UnobservableDirection {
            description: format!("coupled: {}", joints.join(", ")),
            joints,
            direction: lift(&x, p),
        });
    }
    out
}

/// The first link below the world that branches or carries a sensor: the whole body hangs from it.
fn root_link(model: &Model) -> usize {
    let mut link = 0;
    loop {
        let children: Vec<usize> = (0..model.joints.len())
            .filter(|&j| model.joints[j].parent == link)
            .collect();
        let sensed =
            !model.link_markers[link].is_empty() || model.imus.iter().any(|i| i.link == link);
        if children.len() != 1 || sensed {
            return link;
        }
        link = model.joints[children[0]].child;
    }
}

/// One joint's coordinates `local` in words.
fn describe_joint(model: &Model, data: &Data, j: usize, local: &[f64], up: &Vec3) -> String {
    let joint = &model.joints[j];
    let name = &joint.name;
    let axis_word = |v: &Vec3| -> String {
        let world = data.world_R_moving[j] * v;
        if world.dot(up).abs() > 0.95 {
            return "twist (rotation about the vertical)".into();
        }
        let k = v.iamax();
        if v[k].abs() > 0.95 {
            return format!("rotation about its local {} axis", ["x", "y", "z"][k]);
        }
        format!(
            "rotation about world ({:.2}, {:.2}, {:.2})",
            world.x, world.y, world.z
        )
    };
    match &joint.kind {
        JointKind::Revolute { .. } => format!("{name} (rotation about its axis)"),
        JointKind::Prismatic { .. } => format!("{name} (translation along its axis)"),
        JointKind::Spherical => {
            let v = Vec3::new(local[0], local[1], local[2]).normalize();
            format!("{name} {}", axis_word(&v))
        }
        JointKind::Floating => {
            let t = Vec3::new(local[0], local[1], local[2]);
            let r = Vec3::new(local[3], local[4], local[5]);
            if r.norm() > t.norm() {
                format!("{name} {}", axis_word(&r.normalize()))
            } else {
                format!("{name} (translation)")
            }
        }
        JointKind::Fixed => name.clone(),
    }
}

/// An orthonormal basis of the part of `span(basis)` orthogonal to the (unit) vectors `named`.
fn remove(basis: &DMatrix<f64>, named: &[DVector<f64>]) -> DMatrix<f64> {
    if named.is_empty() {
        return basis.clone();
    }
    let d = orthonormal_basis(&DMatrix::from_columns(named), 1e-6);
    let projected = basis - &d * (d.transpose() * basis);
    orthonormal_basis(&projected, 1e-6)
}

/// Names of the joints with a component above 0.05 in `x` (length `dof`).
fn joints_of(model: &Model, x: &DVector<f64>) -> Vec<String> {
    model
        .joints
        .iter()
        .filter(|j| {
            let (o, d) = (j.offset, j.dof());
            d > 0 && x.rows(o, d).norm() > 0.05
        })
        .map(|j| j.name.clone())
        .collect()
}

/// `x` (length `dof`) as a whole-state vector `[x | 0 | 0]`.
fn lift(x: &DVector<f64>, p: usize) -> Vec<f64> {
    let mut v = vec![0.0; 3 * p];
    v[..p].copy_from_slice(x.as_slice());
    v
}

/// A named θ direction.
fn direction(model: &Model, description: String, x: &DVector<f64>) -> UnobservableDirection {
    UnobservableDirection {
        description,
        joints: joints_of(model, x),
        direction: lift(x, model.dof),
    }
}
