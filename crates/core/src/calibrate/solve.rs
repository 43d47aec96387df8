//! The joint Levenberg–Marquardt solve of [`super::calibrate`]: poses per frame, joint origins and
//! marker positions shared, normal equations reduced by the Schur complement of the pose blocks.

use std::sync::Arc;

use nalgebra::{DMatrix, DVector};

use super::pelvis::{self, HipPrior};
use super::{Calibration, CalibrationError, CalibrationOptions};
use crate::filter::{Filter, FilterConfig};
use crate::kinematics::{forward_kinematics, marker_jacobians, marker_positions, Data};
use crate::lie::{Element, Mat3, Vec3};
use crate::model::{JointKind, Model};

/// Where the shared unknowns sit: 3 columns per calibrated marker and per calibrated joint.
struct Shared {
    marker_col: Vec<Option<usize>>,
    joint_col: Vec<Option<usize>>,
    /// Per joint with a coupled translation: the column of its scale (a 3-wide block whose
    /// last two columns only carry a prior, so that every block is 3 wide).
    coupled_col: Vec<Option<usize>>,
    /// Per marker: the calibrated joints above its link (their origins move it).
    above: Vec<Vec<usize>>,
    /// Per marker: the coupled joints above its link (their translation scale moves it).
    above_coupled: Vec<Vec<usize>>,
    /// Per link with three or more calibrated markers not on one line: `(marker, M_i)` with
    /// `ω = Σ M_i·(r_i − r̄_i)` the cluster's mean rotation off the template (eq. K1).
    clusters: Vec<Vec<(usize, Mat3)>>,
    /// The pelvis markers and hips of eq. K2, where the model has them.
    hip_prior: Option<HipPrior>,
    dim: usize,
}

/// The rotation of each link's marker cluster off its template placement (eq. K1):
/// `ω = P·J⁻¹·Σ aᵢ × (rᵢ − r̄ᵢ)`, `aᵢ = r̄ᵢ − c̄`, `J = Σ (‖aᵢ‖²I − aᵢaᵢᵀ)`, the least-squares
/// small rotation about the cluster's centroid that the markers' displacements make, projected
/// by `P` ([`k1_projector`]) on the turns of the link frame that its joint centres leave free.
fn clusters(model: &Model, marker_col: &[Option<usize>]) -> Vec<Vec<(usize, Mat3)>> {
    let marked: Vec<bool> = (0..model.links.len())
        .map(|l| {
            (0..model.markers.len()).any(|i| model.markers[i].link == l && marker_col[i].is_some())
        })
        .collect();
    let mut out = Vec::new();
    for link in 0..model.links.len() {
        let members: Vec<usize> = (0..model.markers.len())
            .filter(|&i| model.markers[i].link == link && marker_col[i].is_some())
            .collect();
        if members.len() < 3 {
            continue;
        }
        let c = members
            .iter()
            .map(|&i| model.markers[i].position)
            .sum::<Vec3>()
            / members.len() as f64;
        let a: Vec<Vec3> = members
            .iter()
            .map(|&i| model.markers[i].position - c)
            .collect();
        let j: Mat3 = a
            .iter()
            .map(|v| Mat3::identity() * v.norm_squared() - v * v.transpose())
            .sum();
        // Markers on one line (or nearly) leave the rotation about that line undefined.
        let smallest = j.symmetric_eigenvalues().min();
        let Some(j_inv) = (smallest > 1e-4).then(|| j.try_inverse()).flatten() else {
            continue;
        };
        let p = k1_projector(model, &marked, link);
        if p.norm() < 1e-9 {
            continue;
        }
        out.push(
            members
                .iter()
                .zip(&a)
                .map(|(&i, v)| (i, p * j_inv * v.cross_matrix()))
                .collect(),
        );
    }
    out
}

/// Projector on the turns of `link`'s frame that eq. K1 holds: those its bone lines (from its
/// joint centre to each child joint centre with markers below, through unmarked links) leave
/// free. A line fixes every turn but the one about it, so eq. K1 holds all three turns of a link
/// without one (the root, whose origin is no joint centre; a foot, a hand, the head: the markers
/// orient it), the turn about the bone of a thigh or a shank (the joint centres orient the rest,
/// as OpenSim's knee and ankle landmarks do), and none of a link with two lines apart (the lines
/// count as one within about 30°).
fn k1_projector(model: &Model, marked: &[bool], link: usize) -> Mat3 {
    let has_centre = model.links[link]
        .parent_joint
        .is_some_and(|j| !matches!(model.joints[j].kind, JointKind::Floating));
    let mut lines: Vec<Vec3> = Vec::new();
    // Every path down to a marked link through unmarked ones: its first joint's placement.
    let mut stack: Vec<(usize, Option<Vec3>)> = vec![(link, None)];
    while let Some((at, first)) = stack.pop() {
        for joint in model.joints.iter().filter(|j| j.parent == at) {
            let t = first.unwrap_or(joint.origin.t);
            if marked[joint.child] {
                if has_centre && t.norm() > 0.01 {
                    lines.push(t / t.norm());
                }
            } else {
                stack.push((joint.child, Some(t)));
            }
        }
    }
    if lines.is_empty() {
        return Mat3::identity();
    }
    // The turns every line leaves free: where Σ (I − uuᵀ) is small (1 − cos 30°).
    let m: Mat3 = lines
        .iter()
        .map(|u| Mat3::identity() - u * u.transpose())
        .sum();
    let eig = m.symmetric_eigen();
    let mut out = Mat3::zeros();
    for k in 0..3 {
        if eig.eigenvalues[k] < 0.134 {
            let v = eig.eigenvectors.column(k);
            out += v * v.transpose();
        }
    }
    out
}

/// `ω` of eq. K1 of one cluster at `x`.
fn cluster_rotation(template: &Model, cluster: &[(usize, Mat3)], x: &Params) -> Vec3 {
    cluster
        .iter()
        .map(|(i, m)| m * (x.positions[*i] - template.markers[*i].position))
        .sum()
}

/// The unknowns: poses of the chosen frames, joint origins `t_j`, marker positions `r_i`.
#[derive(Clone)]
struct Params {
    poses: Vec<Vec<Element>>,
    origins: Vec<Vec3>,
    positions: Vec<Vec3>,
    /// Per joint: the factor on its coupled translation `t(q)` (1 without one).
    coupled_scale: Vec<f64>,
}

/// Per-frame blocks of the normal equations: `A_k` (p×p), `B_k` (p×S), `g_k` (p).
struct FrameBlocks {
    a: DMatrix<f64>,
    b: DMatrix<f64>,
    g: DVector<f64>,
}

pub(super) fn run(
    template: &Model,
    frames: &[Vec<f64>],
    chosen: &[usize],
    o: &CalibrationOptions,
) -> Result<Calibration, CalibrationError> {
    let start = start_poses(template, frames, chosen)?;
    let z: Vec<&[f64]> = chosen.iter().map(|&k| frames[k].as_slice()).collect();
    let shared = shared_layout(template, &z);
    let mut x = Params {
        poses: start,
        origins: template.joints.iter().map(|j| j.origin.t).collect(),
        positions: template.markers.iter().map(|m| m.position).collect(),
        coupled_scale: vec![1.0; template.joints.len()],
    };
    let mut model = template.clone();
    let mut data = Data::new(template);
    let before = marker_stats(&model, &mut data, &x.poses, &z);
    let mut cost = total_cost(template, &mut model, &mut data, &x, &z, &shared, o);
    let mut lambda = 1e-3;
    let mut iterations = 0;
    'outer: for _ in 0..o.iterations {
        iterations += 1;
        apply(template, &mut model, &x);
        let (blocks, c, gs) = normal_equations(template, &model, &mut data, &x, &z, &shared, o);
        loop {
            let Some((dq, ds)) = solve_damped(&blocks, &c, &gs, lambda) else {
                lambda *= 10.0;
                if lambda > 1e10 {
                    break 'outer;
                }
                continue;
            };
            let trial = step(template, &x, &dq, &ds, &shared);
            let new_cost = total_cost(template, &mut model, &mut data, &trial, &z, &shared, o);
            if new_cost < cost {
                let gain = cost - new_cost;
                x = trial;
                cost = new_cost;
                lambda = (lambda / 3.0).max(1e-9);
                if gain < 1e-10 * cost {
                    break 'outer;
                }
                break;
            }
            lambda *= 4.0;
            if lambda > 1e10 {
                break 'outer;
            }
        }
    }
    apply(template, &mut model, &x);
    let after = marker_stats(&model, &mut data, &x.poses, &z);
    let scales = template
        .joints
        .iter()
        .enumerate()
        .filter(|(j, _)| shared.joint_col[*j].is_some())
        .map(|(j, joint)| {
            (
                joint.name.clone(),
                x.origins[j].norm() / joint.origin.t.norm(),
            )
        })
        .chain(
            template
                .joints
                .iter()
                .enumerate()
                .filter(|(j, _)| shared.coupled_col[*j].is_some())
                .map(|(j, joint)| {
                    (
                        format!("{} (coupled translation)", joint.name),
                        x.coupled_scale[j],
                    )
                }),
        )
        .collect();
    let marker_rms_after = MarkerStats::rms(&after);
    let hip_prior = match shared
        .hip_prior
        .as_ref()
        .filter(|_| o.hip_centre_prior.is_finite())
    {
        Some(hp) => {
            let p: Vec<Vec3> = hp.markers.iter().map(|&i| x.positions[i]).collect();
            hp.hips
                .iter()
                .map(|&(j, s)| {
                    let off = (x.origins[j] - pelvis::regression(&p, s)).norm();
                    (template.joints[j].name.clone(), off)
                })
                .collect()
        }
        None => Vec::new(),
    };
    let poorly_fitting = template
        .markers
        .iter()
        .zip(&marker_rms_after)
        .filter(|(_, r)| **r > o.warn_residual)
        .map(|(mk, _)| mk.name.clone())
        .collect();
    Ok(Calibration {
        model,
        frames: chosen.to_vec(),
        marker_rms_before: MarkerStats::rms(&before),
        marker_rms_after,
        mean_before: MarkerStats::mean(&before),
        mean_after: MarkerStats::mean(&after),
        scales,
        poorly_fitting,
        hip_prior,
        iterations,
    })
}

/// Each chosen frame's pose fitted on the template (the filter's robust multi-start fit).
fn start_poses(
    template: &Model,
    frames: &[Vec<f64>],
    chosen: &[usize],
) -> Result<Vec<Vec<Element>>, CalibrationError> {
    let config = FilterConfig {
        // A template differs from the subject by about a centimetre per marker.
        marker_std: 0.01,
        ..FilterConfig::default()
    };
    let mut filter = Filter::new(Arc::new(template.clone()), config)
        .map_err(|e| CalibrationError::Start(e.to_string()))?;
    chosen
        .iter()
        .map(|&k| {
            filter
                .initialize_from_markers(&frames[k])
                .map_err(|e| CalibrationError::Start(format!("frame {k}: {e}")))?;
            Ok(filter.configuration().to_vec())
        })
        .collect()
}

fn visible(z: &[f64], i: usize) -> bool {
    z[3 * i..3 * i + 3].iter().all(|v| v.is_finite())
}

/// Markers seen in two chosen frames or more are calibrated, and every joint below the root
/// link with a placement (`‖t̄‖ > 0`) and a calibrated marker below it.
fn shared_layout(model: &Model, z: &[&[f64]]) -> Shared {
    let m = model.markers.len();
    let mut dim = 0;
    let mut col = || {
        dim += 3;
        Some(dim - 3)
    };
    let marker_col: Vec<Option<usize>> = (0..m)
        .map(|i| {
            if z.iter().filter(|f| visible(f, i)).count() >= 2 {
                col()
            } else {
                None
            }
        })
        .collect();
    // Every joint (fixed ones too) above each link.
    let chain = |link: usize| {
        let mut out = Vec::new();
        let mut l = link;
        while let Some(j) = model.links[l].parent_joint {
            out.push(j);
            l = model.joints[j].parent;
        }
        out
    };
    let has_marker_below: Vec<bool> = (0..model.joints.len())
        .map(|j| {
            (0..m).any(|i| marker_col[i].is_some() && chain(model.markers[i].link).contains(&j))
        })
        .collect();
    let joint_col: Vec<Option<usize>> = model
        .joints
        .iter()
        .enumerate()
        .map(|(j, joint)| {
            let placed = joint.origin.t.norm() > 1e-9;
            let below_root = joint.parent != 0;
            let base = matches!(joint.kind, JointKind::Floating);
            if placed && below_root && !base && has_marker_below[j] {
                col()
            } else {
                None
            }
        })
        .collect();
    let coupled_col: Vec<Option<usize>> = model
        .joints
        .iter()
        .enumerate()
        .map(|(j, joint)| {
            if joint.coupling.is_some() && has_marker_below[j] {
                col()
            } else {
                None
            }
        })
        .collect();
    let above_of = |cols: &[Option<usize>]| -> Vec<Vec<usize>> {
        (0..m)
            .map(|i| {
                chain(model.markers[i].link)
                    .into_iter()
                    .filter(|&j| cols[j].is_some())
                    .collect()
            })
            .collect()
    };
    let above = above_of(&joint_col);
    let above_coupled = above_of(&coupled_col);
    let flags = |cols: &[Option<usize>]| cols.iter().map(Option::is_some).collect::<Vec<_>>();
    let hip_prior = pelvis::find(model, &flags(&marker_col), &flags(&joint_col));
    Shared {
        hip_prior,
        clusters: clusters(model, &marker_col),
        marker_col,
        joint_col,
        coupled_col,
        above,
        above_coupled,
        dim,
    }
}

/// Writes the origins and marker positions of `x` into `model` (a clone of `template`).
fn apply(template: &Model, model: &mut Model, x: &Params) {
    for (j, joint) in model.joints.iter_mut().enumerate() {
        joint.origin.t = x.origins[j];
        debug_assert_eq!(joint.name, template.joints[j].name);
        if let Some(c) = &template.joints[j].coupling {
            let mut scaled = c.clone();
            for (_, f) in scaled.terms.iter_mut() {
                *f = f.scaled(x.coupled_scale[j]);
            }
            joint.coupling = Some(scaled);
        }
    }
    for (i, marker) in model.markers.iter_mut().enumerate() {
        marker.position = x.positions[i];
    }
}

fn huber(r: f64, delta: f64) -> f64 {
    if r <= delta {
        0.5 * r * r
    } else {
        delta * (r - 0.5 * delta)
    }
}

/// Prior information of joint `j`'s origin: `uuᵀ/σ_along² + (I − uuᵀ)/σ_across²`, `u` along
/// the template bone.
fn joint_prior(template: &Model, j: usize, o: &CalibrationOptions) -> Mat3 {
    let t = template.joints[j].origin.t;
    let u = t / t.norm();
    let along = (o.length_prior * t.norm()).max(1e-3);
    let uu = u * u.transpose();
    uu / (along * along) + (Mat3::identity() - uu) / (o.centre_prior_std * o.centre_prior_std)
}

fn total_cost(
    template: &Model,
    model: &mut Model,
    data: &mut Data,
    x: &Params,
    z: &[&[f64]],
    shared: &Shared,
    o: &CalibrationOptions,
) -> f64 {
    apply(template, model, x);
    let mut cost = 0.0;
    for (q, zk) in x.poses.iter().zip(z) {
        forward_kinematics(model, data, q);
        marker_positions(model, data);
        for i in 0..model.markers.len() {
            if visible(zk, i) {
                let e = Vec3::new(zk[3 * i], zk[3 * i + 1], zk[3 * i + 2]) - data.marker_world[i];
                cost += huber(e.norm(), o.huber) / (o.marker_std * o.marker_std);
            }
        }
    }
    let s2 = o.marker_prior_std * o.marker_prior_std;
    for (i, m) in template.markers.iter().enumerate() {
        if shared.marker_col[i].is_some() {
            cost += 0.5 * (x.positions[i] - m.position).norm_squared() / s2;
        }
    }
    let w2 = o.cluster_rotation_prior * o.cluster_rotation_prior;
    for cl in &shared.clusters {
        cost += 0.5 * cluster_rotation(template, cl, x).norm_squared() / w2;
    }
    if let Some(hp) = shared
        .hip_prior
        .as_ref()
        .filter(|_| o.hip_centre_prior.is_finite())
    {
        let p: Vec<Vec3> = hp.markers.iter().map(|&i| x.positions[i]).collect();
        for &(j, s) in &hp.hips {
            let e = x.origins[j] - pelvis::regression(&p, s);
            cost += 0.5 * e.norm_squared() / (o.hip_centre_prior * o.hip_centre_prior);
        }
    }
    for (j, joint) in template.joints.iter().enumerate() {
        if shared.joint_col[j].is_some() {
            let d = x.origins[j] - joint.origin.t;
            cost += 0.5 * (d.transpose() * joint_prior(template, j, o) * d)[(0, 0)];
        }
        if shared.coupled_col[j].is_some() {
            cost += 0.5 * ((x.coupled_scale[j] - 1.0) / o.length_prior).powi(2);
        }
    }
    cost
}

/// The Gauss–Newton normal equations (IRLS weights of the Huber loss) at `x`: per-frame blocks,
/// the shared block `C` and its gradient `g_s` (priors included).
fn normal_equations(
    template: &Model,
    model: &Model,
    data: &mut Data,
    x: &Params,
    z: &[&[f64]],
    shared: &Shared,
    o: &CalibrationOptions,
) -> (Vec<FrameBlocks>, DMatrix<f64>, DVector<f64>) {
    let (p, s) = (model.dof, shared.dim);
    let mut c = DMatrix::zeros(s, s);
    let mut gs = DVector::zeros(s);
    let mut blocks = Vec::with_capacity(z.len());
    let mut cols: Vec<(usize, Mat3)> = Vec::new();
    for (q, zk) in x.poses.iter().zip(z) {
        forward_kinematics(model, data, q);
        marker_positions(model, data);
        marker_jacobians(model, data);
        let mut fb = FrameBlocks {
            a: DMatrix::zeros(p, p),
            b: DMatrix::zeros(p, s),
            g: DVector::zeros(p),
        };
        for i in 0..model.markers.len() {
            if !visible(zk, i) {
                continue;
            }
            let link = model.markers[i].link;
            let e = Vec3::new(zk[3 * i], zk[3 * i + 1], zk[3 * i + 2]) - data.marker_world[i];
            let n = e.norm();
            let w = if n <= o.huber { 1.0 } else { o.huber / n } / (o.marker_std * o.marker_std);
            let path = &model.path_columns[link];
            let jq = data.marker_jac.rows(3 * i, 3);
            for &r in path {
                let jr = jq.column(r);
                fb.g[r] += w * jr.dot(&e);
                for &cc in path {
                    fb.a[(r, cc)] += w * jr.dot(&jq.column(cc));
                }
            }
            cols.clear();
            if let Some(col) = shared.marker_col[i] {
                cols.push((col, data.world_R_link[link]));
            }
            for &j in &shared.above[i] {
                let col = shared.joint_col[j].expect("calibrated joint");
                cols.push((col, data.world_R_link[template.joints[j].parent]));
            }
            for &j in &shared.above_coupled[i] {
                // ∂p/∂κ = world_R_joint·t̄(q): the template's translation at this angle.
                let col = shared.coupled_col[j].expect("coupled joint");
                let joint = &template.joints[j];
                let angle = match &q[j] {
                    Element::SO2(r) => r.angle(),
                    _ => 0.0,
                };
                let t = joint
                    .coupling
                    .as_ref()
                    .map_or(Vec3::zeros(), |c| c.eval(angle).0);
                let g = data.world_R_link[joint.parent] * joint.origin.rotation() * t;
                let mut block = Mat3::zeros();
                block.set_column(0, &g);
                cols.push((col, block));
            }
            for &(c1, m1) in &cols {
                let g1 = m1.transpose() * e * w;
                for a in 0..3 {
                    gs[c1 + a] += g1[a];
                }
                for &r in path {
                    let row = m1.transpose() * jq.column(r) * w;
                    for a in 0..3 {
                        fb.b[(r, c1 + a)] += row[a];
                    }
                }
                for &(c2, m2) in &cols {
                    let blk = m1.transpose() * m2 * w;
                    for a in 0..3 {
                        for b in 0..3 {
                            c[(c1 + a, c2 + b)] += blk[(a, b)];
                        }
                    }
                }
            }
        }
        blocks.push(fb);
    }
    let s2 = o.marker_prior_std * o.marker_prior_std;
    for (i, mk) in template.markers.iter().enumerate() {
        if let Some(col) = shared.marker_col[i] {
            let d = x.positions[i] - mk.position;
            for a in 0..3 {
                c[(col + a, col + a)] += 1.0 / s2;
                gs[col + a] -= d[a] / s2;
            }
        }
    }
    let w2 = o.cluster_rotation_prior * o.cluster_rotation_prior;
    for cl in &shared.clusters {
        let omega = cluster_rotation(template, cl, x);
        for (i1, m1) in cl {
            let c1 = shared.marker_col[*i1].expect("calibrated marker");
            let g = m1.transpose() * omega / w2;
            for (i2, m2) in cl {
                let c2 = shared.marker_col[*i2].expect("calibrated marker");
                let blk = m1.transpose() * m2 / w2;
                for a in 0..3 {
                    for b in 0..3 {
                        c[(c1 + a, c2 + b)] += blk[(a, b)];
                    }
                }
            }
            for a in 0..3 {
                gs[c1 + a] -= g[a];
            }
        }
    }
    if let Some(hp) = shared
        .hip_prior
        .as_ref()
        .filter(|_| o.hip_centre_prior.is_finite())
    {
        // Eq. K2: e = t_hip − HJC(r), J = [I, −∂HJC/∂r].
        let inv = 1.0 / (o.hip_centre_prior * o.hip_centre_prior);
        let p: Vec<Vec3> = hp.markers.iter().map(|&i| x.positions[i]).collect();
        for &(j, s) in &hp.hips {
            let e = x.origins[j] - pelvis::regression(&p, s);
            let mut jac: Vec<(usize, Mat3)> = vec![(
                shared.joint_col[j].expect("calibrated hip"),
                Mat3::identity(),
            )];
            for (&i, d) in hp.markers.iter().zip(pelvis::regression_jacobian(&p, s)) {
                jac.push((shared.marker_col[i].expect("calibrated marker"), -d));
            }
            for &(c1, m1) in &jac {
                let g = m1.transpose() * e * inv;
                for a in 0..3 {
                    gs[c1 + a] -= g[a];
                }
                for &(c2, m2) in &jac {
                    let blk = m1.transpose() * m2 * inv;
                    for a in 0..3 {
                        for b in 0..3 {
                            c[(c1 + a, c2 + b)] += blk[(a, b)];
                        }
                    }
                }
            }
        }
    }
    for (j, scale) in x.coupled_scale.iter().enumerate() {
        if let Some(col) = shared.coupled_col[j] {
            let inv = 1.0 / (o.length_prior * o.length_prior);
            c[(col, col)] += inv;
            gs[col] -= (scale - 1.0) * inv;
            // The two padding columns of the block: a unit prior keeps them at zero.
            c[(col + 1, col + 1)] += 1.0;
            c[(col + 2, col + 2)] += 1.0;
        }
    }
    for (j, joint) in template.joints.iter().enumerate() {
        if let Some(col) = shared.joint_col[j] {
            let w = joint_prior(template, j, o);
            let g = w * (x.origins[j] - joint.origin.t);
            for a in 0..3 {
                gs[col + a] -= g[a];
                for b in 0..3 {
                    c[(col + a, col + b)] += w[(a, b)];
                }
            }
        }
    }
    (blocks, c, gs)
}

/// Solves the damped normal equations by the Schur complement of the pose blocks; `None` when
/// a block is not positive definite.
fn solve_damped(
    blocks: &[FrameBlocks],
    c: &DMatrix<f64>,
    gs: &DVector<f64>,
    lambda: f64,
) -> Option<(Vec<DVector<f64>>, DVector<f64>)> {
    let damp = |m: &DMatrix<f64>| {
        let mut d = m.clone();
        for r in 0..d.nrows() {
            d[(r, r)] += lambda * m[(r, r)] + 1e-6;
        }
        d
    };
    let mut schur = damp(c);
    let mut rhs = gs.clone();
    let mut factors = Vec::with_capacity(blocks.len());
    for fb in blocks {
        let chol = damp(&fb.a).cholesky()?;
        let ainv_b = chol.solve(&fb.b);
        let ainv_g = chol.solve(&fb.g);
        schur -= fb.b.transpose() * &ainv_b;
        rhs -= fb.b.transpose() * &ainv_g;
        factors.push((ainv_b, ainv_g));
    }
    let ds = schur.cholesky()?.solve(&rhs);
    let dq = factors
        .iter()
        .map(|(ainv_b, ainv_g)| ainv_g - ainv_b * &ds)
        .collect();
    Some((dq, ds))
}

fn step(
    model: &Model,
    x: &Params,
    dq: &[DVector<f64>],
    ds: &DVector<f64>,
    shared: &Shared,
) -> Params {
    let mut t = x.clone();
    for (q, d) in t.poses.iter_mut().zip(dq) {
        for (j, joint) in model.joints.iter().enumerate() {
            let (o, n) = (joint.offset, joint.dof());
            if n > 0 {
                q[j].rplus_mut(&d.as_slice()[o..o + n]);
            }
        }
    }
    for (i, col) in shared.marker_col.iter().enumerate() {
        if let Some(c) = col {
            t.positions[i] += Vec3::new(ds[*c], ds[c + 1], ds[c + 2]);
        }
    }
    for (j, col) in shared.joint_col.iter().enumerate() {
        if let Some(c) = col {
            t.origins[j] += Vec3::new(ds[*c], ds[c + 1], ds[c + 2]);
        }
    }
    for (j, col) in shared.coupled_col.iter().enumerate() {
        if let Some(c) = col {
            t.coupled_scale[j] += ds[*c];
        }
    }
    t
}

/// Residual sums of one marker over the chosen frames.
#[derive(Clone, Copy, Default)]
struct MarkerStats {
    sum_sq: f64,
    sum_abs: f64,
    seen: usize,
}

impl MarkerStats {
    /// Per marker: RMS residual (m), NaN if never seen.
    fn rms(stats: &[MarkerStats]) -> Vec<f64> {
        stats
            .iter()
            .map(|s| {
                if s.seen > 0 {
                    (s.sum_sq / s.seen as f64).sqrt()
                } else {
                    f64::NAN
                }
            })
            .collect()
    }

    /// Mean residual (m) over every seen sample of every marker.
    fn mean(stats: &[MarkerStats]) -> f64 {
        let (sum, n) = stats
            .iter()
            .fold((0.0, 0), |(s, n), m| (s + m.sum_abs, n + m.seen));
        sum / n.max(1) as f64
    }
}

fn marker_stats(
    model: &Model,
    data: &mut Data,
    poses: &[Vec<Element>],
    z: &[&[f64]],
) -> Vec<MarkerStats> {
    let mut stats = vec![MarkerStats::default(); model.markers.len()];
    for (q, zk) in poses.iter().zip(z) {
        forward_kinematics(model, data, q);
        marker_positions(model, data);
        for (i, s) in stats.iter_mut().enumerate() {
            if visible(zk, i) {
                let e = Vec3::new(zk[3 * i], zk[3 * i + 1], zk[3 * i + 2]) - data.marker_world[i];
                s.sum_sq += e.norm_squared();
                s.sum_abs += e.norm();
                s.seen += 1;
            }
        }
    }
    stats
}
