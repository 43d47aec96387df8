//! IMU predictions (gyroscope, accelerometer) and their Jacobians with respect to θ, ω and α.

use super::{joint_motion_axes, Data};
use crate::lie::Vec3;
use crate::model::Model;

/// World position, rotation, velocity and acceleration of an IMU's origin.
struct SensorPoint {
    p: Vec3,
    world_R_sensor: crate::lie::Mat3,
    v: Vec3,
    a: Vec3,
}

fn sensor_point(model: &Model, data: &Data, i: usize) -> SensorPoint {
    let imu = &model.imus[i];
    let l = imu.link;
    let world_R_link = data.world_R_link[l];
    let d = world_R_link * imu.link_T_sensor.t;
    let (w, dw) = (data.link_w[l], data.link_dw[l]);
    SensorPoint {
        p: data.world_p_link[l] + d,
        world_R_sensor: world_R_link * imu.link_T_sensor.rotation(),
        v: data.link_v[l] + w.cross(&d),
        a: data.link_a[l] + dw.cross(&d) + w.cross(&w.cross(&d)),
    }
}

/// Gyroscope and accelerometer predictions in the sensor frame:
/// `gyro = world_R_sensorᵀ·w_L`, `accel = world_R_sensorᵀ·(a_s − g)` with tangential and
/// centripetal terms (DESIGN §4). Valid after [`forward_velocities`](super::forward_velocities).
pub fn imu_predictions(model: &Model, data: &mut Data, gravity: &Vec3) {
    for i in 0..model.imus.len() {
        let s = sensor_point(model, data, i);
        let rt = s.world_R_sensor.transpose();
        data.gyro[i] = rt * data.link_w[model.imus[i].link];
        data.accel[i] = rt * (s.a - gravity);
    }
}

/// IMU Jacobians into `data.imu_jac` (rows `6i..6i+6`: gyro then accelerometer; columns
/// `[θ | ω | α]`), written only in the columns of the joints on the IMU's path.
///
/// For joint `j` with parent link `P`, moving-frame origin `c`, sensor point `S`, `r = S − c`,
/// and a dof with world axes `(Tc, Tφ)`:
/// - θ: `δS = Tc + Tφ × r`; the relative motion below `j` rotates by `Tφ`, so
///   `δa_S = ẇ_P × δS + w_P × (w_P × δS) + 2 w_P × (Tφ × v_rel) + Tφ × a_rel` (relative to the
///   parent frame) and `δaccel = Rᵀ(δa_S + (a_S − g) × Tφ)`, `δgyro = Rᵀ(w_P × Tφ)`.
/// - ω: `δgyro = Rᵀ Tφ`; `δaccel = Rᵀ(w_P × J + w_P × Tc + (w_P × Tφ) × r + Tφ × (v_S − v_c)
///   + Ω_j × (Tφ × r) + Tφ × v_below)` (+ `Tφ × V_j + Ω_j × Tc` for floating joints), with
///   `J = Tc + Tφ × r` and `v_below` the velocity of `S` relative to the moving frame.
/// - a revolute with a coupled translation (eq. C2, `u₂ = R·t″`, `u₃ = R·t‴`) adds
///   `Rᵀ(u₃ω² + u₂α + 2 w_P × u₂ω − 2 w_P × (Tφ × Tc ω) − Tφ × (u₂ω² + Tc α))` to the θ column
///   (the origin's own relative motion does not turn with the joint) and `Rᵀ·2u₂ω` to the ω
///   column.
/// - α: `δaccel = Rᵀ J`, `δgyro = 0`.
pub fn imu_jacobians(model: &Model, data: &mut Data, gravity: &Vec3) {
    let p = model.dof;
    for i in 0..model.imus.len() {
        let s = sensor_point(model, data, i);
        let rt = s.world_R_sensor.transpose();
        let a_minus_g = s.a - gravity;
        let link = model.imus[i].link;
        for &j in &model.link_path[link] {
            let joint = &model.joints[j];
            let (pl, cl) = (joint.parent, joint.child);
            let (wp, dwp, vp, ap) = (
                data.link_w[pl],
                data.link_dw[pl],
                data.link_v[pl],
                data.link_a[pl],
            );
            let rp = s.p - data.world_p_link[pl];
            let v_rel = s.v - vp - wp.cross(&rp);
            let a_rel =
                s.a - ap - dwp.cross(&rp) - wp.cross(&wp.cross(&rp)) - 2.0 * wp.cross(&v_rel);
            let c = data.world_p_link[cl];
            let r = s.p - c;
            let (wc, vc) = (data.link_w[cl], data.link_v[cl]);
            let v_below = s.v - vc - wc.cross(&r);
            let (rel_w, rel_v) = (data.joint_rel_w[j], data.joint_rel_v[j]);
            let floating = matches!(joint.kind, crate::model::JointKind::Floating);
            for k in 0..joint.dof() {
                let (tc, tphi) = joint_motion_axes(model, data, j, k);
                let jac = tc + tphi.cross(&r);
                // θ column.
                let ds = jac;
                let da = dwp.cross(&ds)
                    + wp.cross(&wp.cross(&ds))
                    + 2.0 * wp.cross(&tphi.cross(&v_rel))
                    + tphi.cross(&a_rel);
                let mut d_acc_theta = rt * (da + a_minus_g.cross(&tphi));
                let d_gyro_theta = rt * wp.cross(&tphi);
                // ω column.
                let mut da_w = wp.cross(&jac)
                    + wp.cross(&tc)
                    + wp.cross(&tphi).cross(&r)
                    + tphi.cross(&(s.v - vc))
                    + rel_w.cross(&tphi.cross(&r))
                    + tphi.cross(&v_below);
                if floating {
                    da_w += tphi.cross(&rel_v) + rel_w.cross(&tc);
                }
                let d_acc_w = rt * da_w;
                let d_gyro_w = rt * tphi;
                // A coupled translation (eq. C2): rel_v = t′·ω and rel_a = t″·ω² + t′·α change
                // with θ through t″ and t‴, and rel_a with ω through 2·t″·ω.
                let mut d_acc_w = d_acc_w;
                if joint.coupling.is_some() {
                    let (u2, u3) = data.joint_coupled_dd[j];
                    // The joint's rate and acceleration from the link motion: rel_w = u·ω,
                    // ẇ_C − ẇ_P − w_P × rel_w = u·α (u = Tφ, unit).
                    let w = tphi.dot(&rel_w);
                    let al = tphi.dot(&(data.link_dw[cl] - dwp - wp.cross(&rel_w)));
                    // The origin's own relative velocity and acceleration (t′ω, t″ω² + t′α) do
                    // not turn with the joint: take them out of the rotated relative motion.
                    let (cv, ca) = (tc * w, u2 * (w * w) + tc * al);
                    d_acc_theta += rt
                        * (u3 * (w * w) + u2 * al + 2.0 * wp.cross(&(u2 * w))
                            - 2.0 * wp.cross(&tphi.cross(&cv))
                            - tphi.cross(&ca));
                    d_acc_w += rt * (u2 * (2.0 * w));
                }
                // α column.
                let d_acc_a = rt * jac;
                let col = joint.offset + k;
                for e in 0..3 {
                    data.imu_jac[(6 * i + e, col)] = d_gyro_theta[e];
                    data.imu_jac[(6 * i + 3 + e, col)] = d_acc_theta[e];
                    data.imu_jac[(6 * i + e, p + col)] = d_gyro_w[e];
                    data.imu_jac[(6 * i + 3 + e, p + col)] = d_acc_w[e];
                    data.imu_jac[(6 * i + 3 + e, 2 * p + col)] = d_acc_a[e];
                }
            }
        }
    }
}
