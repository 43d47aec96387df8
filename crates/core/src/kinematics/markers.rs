//! Marker positions and their Jacobian (position block only).

use super::{joint_motion_axes, Data};
use crate::model::Model;

/// World position of every marker, `p = world_T_link · r`. Valid after
/// [`forward_kinematics`](super::forward_kinematics).
pub fn marker_positions(model: &Model, data: &mut Data) {
    for (i, m) in model.markers.iter().enumerate() {
        data.marker_world[i] = data.world_p_link[m.link] + data.world_R_link[m.link] * m.position;
    }
}

/// Marker Jacobian `∂p_m/∂ε` into `data.marker_jac` (rows `3i..3i+3` for marker `i`), only in the
/// columns of the joints on the marker's path: `Tc + Tφ × (p_m − c_j)`, which is
/// `−world_R_moving·[r]×` for SO(3), `world_R·(a × r)` for SO(2) and `[world_R, −world_R·[r]×]` for
/// SE(3) (DESIGN §4). Valid after [`marker_positions`].
pub fn marker_jacobians(model: &Model, data: &mut Data) {
    for (i, m) in model.markers.iter().enumerate() {
        let p = data.marker_world[i];
        for &j in &model.link_path[m.link] {
            let joint = &model.joints[j];
            let r = p - data.world_p_link[joint.child];
            for k in 0..joint.dof() {
                let (tc, tphi) = joint_motion_axes(model, data, j, k);
                let col = tc + tphi.cross(&r);
                let c = joint.offset + k;
                data.marker_jac[(3 * i, c)] = col.x;
                data.marker_jac[(3 * i + 1, c)] = col.y;
                data.marker_jac[(3 * i + 2, c)] = col.z;
            }
        }
    }
}
