//! Forward kinematics and the measurement functions (markers, gyroscopes, accelerometers) with
//! their analytic Jacobians, evaluated into a [`Data`] workspace allocated once from the model.
//!
//! Algorithms take the model first, then the workspace, then the inputs (as in Pinocchio):
//! `forward_kinematics(model, data, q)`. Nothing here allocates.
//!
//! Jacobians are with respect to right perturbations of each joint, `q_j·Exp(ε_j)` (see the crate
//! docs). Each perturbation of joint `j` moves its subtree rigidly: a world translation
//! `δc = Tc·ε` of the moving-frame origin `c_j` and a world rotation `δφ = Tφ·ε` about it, where
//! `(Tc, Tφ)` = `(0, u)` revolute, `(u, 0)` prismatic, `(0, world_R_moving)` spherical and
//! `([world_R_moving, 0], [0, world_R_moving])` floating. See [`joint_motion_axes`].
//!
//! Sparsity: a sensor on link `L` depends only on the joints of `model.link_path[L]`. Jacobian
//! rows are written only in those columns; all other entries stay zero from allocation, so the
//! filter may read the dense matrices or iterate `link_path` to skip zero blocks.

#![allow(non_snake_case)]

mod imu;
mod markers;

pub use imu::{imu_jacobians, imu_predictions};
pub use markers::{marker_jacobians, marker_positions, marker_selector};

use nalgebra::{DMatrix, Matrix6xX, Vector6};

use crate::lie::{Element, Mat3, Vec3, SO3};
use crate::model::{JointKind, Model};

/// Mutable workspace for one model: poses, velocities, sensor predictions and Jacobians.
///
/// All vectors are expressed in the world frame unless the name says otherwise.
#[derive(Clone, Debug)]
pub struct Data {
    /// `world_R_link` per link.
    pub world_R_link: Vec<Mat3>,
    /// Origin of each link in the world (m).
    pub world_p_link: Vec<Vec3>,
    /// `world_R_moving` per joint: rotation of the joint's moving frame (before `post`).
    pub world_R_moving: Vec<Mat3>,
    /// Angular velocity of each link (rad/s).
    pub link_w: Vec<Vec3>,
    /// Angular acceleration of each link (rad/s²).
    pub link_dw: Vec<Vec3>,
    /// Linear velocity of each link origin (m/s).
    pub link_v: Vec<Vec3>,
    /// Linear acceleration of each link origin (m/s²).
    pub link_a: Vec<Vec3>,
    /// Angular velocity of each joint's child relative to its parent, `w_child − w_parent`.
    pub joint_rel_w: Vec<Vec3>,
    /// Linear velocity of each joint's moving-frame origin relative to its parent frame.
    pub joint_rel_v: Vec<Vec3>,
    /// Per joint: `world_R_joint·t′(q)`, the world velocity of the moving-frame origin per unit
    /// angle of a revolute joint with a coupled translation (eq. C2; zero for every other joint).
    /// Set by [`forward_kinematics`].
    pub joint_coupled_tc: Vec<Vec3>,
    /// Per joint: `world_R_joint·t″(q)` and `world_R_joint·t‴(q)` of a coupled translation (the
    /// IMU Jacobian's extra terms; zero for every other joint). Set by [`forward_kinematics`].
    pub joint_coupled_dd: Vec<(Vec3, Vec3)>,
    /// Spatial twist of every position-tangent column in the world frame (Pinocchio's `data.J`):
    /// column `c` of joint `j` is `[Tc − Tφ × c_j; Tφ]` (see [`joint_motion_axes`]), so a point
    /// `p` below `j` moves by `[I, −[p]×]·column` per unit of that coordinate. Filled by
    /// [`joint_twists`].
    pub twists: Matrix6xX<f64>,
    /// World position of each marker (m).
    pub marker_world: Vec<Vec3>,
    /// Marker Jacobian, `3·markers × dof` (position block only; rows of marker `i` are `3i..3i+3`).
    pub marker_jac: DMatrix<f64>,
    /// Gyroscope prediction per IMU in the sensor frame (rad/s).
    pub gyro: Vec<Vec3>,
    /// Accelerometer prediction per IMU in the sensor frame (m/s²): acceleration minus gravity.
    pub accel: Vec<Vec3>,
    /// IMU Jacobian, `6·imus × 3·dof`: rows `6i..6i+3` gyro, `6i+3..6i+6` accelerometer; columns
    /// `[θ (dof) | ω (dof) | α (dof)]`.
    pub imu_jac: DMatrix<f64>,
}

impl Data {
    /// Allocates a workspace sized for `model` (the only allocation of this module).
    pub fn new(model: &Model) -> Data {
        let nl = model.links.len();
        let nj = model.joints.len();
        let p = model.dof;
        Data {
            world_R_link: vec![Mat3::identity(); nl],
            world_p_link: vec![Vec3::zeros(); nl],
            world_R_moving: vec![Mat3::identity(); nj],
            link_w: vec![Vec3::zeros(); nl],
            link_dw: vec![Vec3::zeros(); nl],
            link_v: vec![Vec3::zeros(); nl],
            link_a: vec![Vec3::zeros(); nl],
            joint_rel_w: vec![Vec3::zeros(); nj],
            joint_rel_v: vec![Vec3::zeros(); nj],
            joint_coupled_tc: vec![Vec3::zeros(); nj],
            joint_coupled_dd: vec![(Vec3::zeros(), Vec3::zeros()); nj],
            twists: Matrix6xX::zeros(p),
            marker_world: vec![Vec3::zeros(); model.markers.len()],
            marker_jac: DMatrix::zeros(3 * model.markers.len(), p),
            gyro: vec![Vec3::zeros(); model.imus.len()],
            accel: vec![Vec3::zeros(); model.imus.len()],
            imu_jac: DMatrix::zeros(6 * model.imus.len(), 3 * p),
        }
    }
}

/// Rotation by `angle` about the unit `axis`, from its cosine and sine (Rodrigues).
#[inline]
pub(crate) fn axis_rotation(axis: &Vec3, c: f64, s: f64) -> Mat3 {
    let k = crate::lie::so3::hat(axis);
    Mat3::identity() + k * s + k * k * (1.0 - c)
}

/// Joint motion `joint_T_moving` as (rotation, translation) for configuration element `q`.
#[inline]
fn joint_motion(kind: &JointKind, q: &Element) -> (Mat3, Vec3) {
    match (kind, q) {
        (JointKind::Revolute { axis }, Element::SO2(r)) => {
            (axis_rotation(axis, r.cos(), r.sin()), Vec3::zeros())
        }
        (JointKind::Prismatic { axis }, Element::R(d)) => (Mat3::identity(), axis * *d),
        (JointKind::Spherical, Element::SO3(r)) => (*r.matrix(), Vec3::zeros()),
        (JointKind::Floating, Element::SE3(t)) => (*t.rotation(), t.t),
        _ => (Mat3::identity(), Vec3::zeros()),
    }
}

/// World poses of every link and joint moving frame (FK). `q` holds one element per joint.
pub fn forward_kinematics(model: &Model, data: &mut Data, q: &[Element]) {
    debug_assert_eq!(q.len(), model.joints.len());
    data.world_R_link[0] = Mat3::identity();
    data.world_p_link[0] = Vec3::zeros();
    for (j, joint) in model.joints.iter().enumerate() {
        let (pr, pp) = (
            data.world_R_link[joint.parent],
            data.world_p_link[joint.parent],
        );
        let world_R_joint = pr * joint.origin.rotation();
        let world_p_joint = pp + pr * joint.origin.t;
        let (m_r, mut m_t) = joint_motion(&joint.kind, &q[j]);
        if let (Some(c), Element::SO2(r)) = (&joint.coupling, &q[j]) {
            // Eq. C1: the moving frame slides by t(q) in the joint frame.
            let (t, dt, ddt) = c.eval(r.angle());
            m_t = t;
            data.joint_coupled_tc[j] = world_R_joint * dt;
            data.joint_coupled_dd[j] = (world_R_joint * ddt, world_R_joint * c.third(r.angle()));
        }
        let world_R_moving = world_R_joint * m_r;
        data.world_R_moving[j] = world_R_moving;
        data.world_R_link[joint.child] = world_R_moving * joint.post;
        data.world_p_link[joint.child] = world_p_joint + world_R_joint * m_t;
    }
}

/// World-frame `(Tc, Tφ)` columns of dof `k` of joint `j`: a unit change of that coordinate
/// translates the moving-frame origin by `Tc` and rotates the subtree by `Tφ` about that origin.
/// Valid after [`forward_kinematics`].
#[inline]
pub fn joint_motion_axes(model: &Model, data: &Data, j: usize, k: usize) -> (Vec3, Vec3) {
    let joint = &model.joints[j];
    let parent_R = data.world_R_link[joint.parent] * joint.origin.rotation();
    match &joint.kind {
        // Eq. C2: a coupled translation adds t′(q) (zero without coupling).
        JointKind::Revolute { axis } => (data.joint_coupled_tc[j], parent_R * axis),
        JointKind::Prismatic { axis } => (parent_R * axis, Vec3::zeros()),
        JointKind::Spherical => (Vec3::zeros(), data.world_R_moving[j].column(k).into()),
        JointKind::Floating => {
            let col: Vec3 = data.world_R_moving[j].column(k % 3).into();
            if k < 3 {
                (col, Vec3::zeros())
            } else {
                (Vec3::zeros(), col)
            }
        }
        JointKind::Fixed => (Vec3::zeros(), Vec3::zeros()),
    }
}

/// The world-frame spatial twists of every joint coordinate into `data.twists` (Pinocchio's
/// `computeJointJacobians`), once per configuration: the one source of the marker Jacobians
/// ([`marker_jacobians`]) and of the filter's marker update. Valid after [`forward_kinematics`].
pub fn joint_twists(model: &Model, data: &mut Data) {
    for j in model.moving_joints() {
        let joint = &model.joints[j];
        let c = data.world_p_link[joint.child];
        for k in 0..joint.dof() {
            let (tc, tphi) = joint_motion_axes(model, data, j, k);
            let v = tc - tphi.cross(&c);
            data.twists.set_column(
                joint.offset + k,
                &Vector6::new(v.x, v.y, v.z, tphi.x, tphi.y, tphi.z),
            );
        }
    }
}

/// Velocities and accelerations of every link (world frame) from joint velocities `omega` and
/// accelerations `alpha` (body-frame, length `dof`). Valid after [`forward_kinematics`].
///
/// Recursion over the tree (DESIGN §4): `w_c = w_p + Ω_j`, `ẇ_c = ẇ_p + Ω̇_j + w_p × Ω_j`,
/// `v_c = v_p + w_p × r + V_j`, `a_c = a_p + ẇ_p × r + w_p × (w_p × r) + 2 w_p × V_j + A_j`,
/// with `r` from the parent origin to the child origin and `(Ω_j, V_j, A_j)` the joint's own
/// relative angular velocity, linear velocity and linear acceleration.
pub fn forward_velocities(
    model: &Model,
    data: &mut Data,
    q: &[Element],
    omega: &[f64],
    alpha: &[f64],
) {
    debug_assert_eq!(omega.len(), model.dof);
    debug_assert_eq!(alpha.len(), model.dof);
    data.link_w[0] = Vec3::zeros();
    data.link_dw[0] = Vec3::zeros();
    data.link_v[0] = Vec3::zeros();
    data.link_a[0] = Vec3::zeros();
    for (j, joint) in model.joints.iter().enumerate() {
        let (p, c) = (joint.parent, joint.child);
        let (wp, dwp, vp, ap) = (
            data.link_w[p],
            data.link_dw[p],
            data.link_v[p],
            data.link_a[p],
        );
        let r = data.world_p_link[c] - data.world_p_link[p];
        let o = joint.offset;
        let parent_R = data.world_R_link[p] * joint.origin.rotation();
        let rm = data.world_R_moving[j];
        let (rel_w, rel_dw, rel_v, rel_a) = match (&joint.kind, &q[j]) {
            (JointKind::Revolute { axis }, q_j) => {
                let u = parent_R * axis;
                let (v, a) = match (&joint.coupling, q_j) {
                    // d/dt t(q) = t′·q̇, d²/dt² t(q) = t″·q̇² + t′·q̈ (eq. C2).
                    (Some(c), Element::SO2(r)) => {
                        let (_, dt, ddt) = c.eval(r.angle());
                        let (dt, ddt) = (parent_R * dt, parent_R * ddt);
                        (dt * omega[o], ddt * (omega[o] * omega[o]) + dt * alpha[o])
                    }
                    _ => (Vec3::zeros(), Vec3::zeros()),
                };
                (u * omega[o], u * alpha[o], v, a)
            }
            (JointKind::Prismatic { axis }, _) => {
                let u = parent_R * axis;
                (Vec3::zeros(), Vec3::zeros(), u * omega[o], u * alpha[o])
            }
            (JointKind::Spherical, _) => {
                let w = Vec3::new(omega[o], omega[o + 1], omega[o + 2]);
                let dw = Vec3::new(alpha[o], alpha[o + 1], alpha[o + 2]);
                (rm * w, rm * dw, Vec3::zeros(), Vec3::zeros())
            }
            (JointKind::Floating, _) => {
                let vb = Vec3::new(omega[o], omega[o + 1], omega[o + 2]);
                let wb = Vec3::new(omega[o + 3], omega[o + 4], omega[o + 5]);
                let dvb = Vec3::new(alpha[o], alpha[o + 1], alpha[o + 2]);
                let dwb = Vec3::new(alpha[o + 3], alpha[o + 4], alpha[o + 5]);
                // Body twist [v; w]: the origin accelerates by v̇ + w × v in the body frame.
                (rm * wb, rm * dwb, rm * vb, rm * (dvb + wb.cross(&vb)))
            }
            (JointKind::Fixed, _) => (Vec3::zeros(), Vec3::zeros(), Vec3::zeros(), Vec3::zeros()),
        };
        data.joint_rel_w[j] = rel_w;
        data.joint_rel_v[j] = rel_v;
        data.link_w[c] = wp + rel_w;
        data.link_dw[c] = dwp + rel_dw + wp.cross(&rel_w);
        data.link_v[c] = vp + wp.cross(&r) + rel_v;
        data.link_a[c] =
            ap + dwp.cross(&r) + wp.cross(&wp.cross(&r)) + 2.0 * wp.cross(&rel_v) + rel_a;
    }
}

/// World rotation of a link (`world_R_link`) as an [`SO3`]. Valid after [`forward_kinematics`].
pub fn link_rotation(data: &Data, link: usize) -> SO3 {
    SO3::from_matrix_unchecked(data.world_R_link[link])
}
