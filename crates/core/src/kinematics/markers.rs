//! Marker positions and their Jacobian (position block only).

use nalgebra::Matrix3x6;

use super::{joint_twists, Data};
use crate::lie::Vec3;
use crate::model::Model;

/// World position of every marker, `p = world_T_link · r`. Valid after
/// [`forward_kinematics`](super::forward_kinematics).
pub fn marker_positions(model: &Model, data: &mut Data) {
    for (i, m) in model.markers.iter().enumerate() {
        data.marker_world[i] = data.world_p_link[m.link] + data.world_R_link[m.link] * m.position;
    }
}

/// Marker Jacobian `∂p_m/∂ε` into `data.marker_jac` (rows `3i..3i+3` for marker `i`), only in the
/// columns of the joints on the marker's path: `H_i = E(p_i)·G_ℓ` with `E` the
/// [`marker_selector`] and `G_ℓ` the path columns of `data.twists`, i.e. `Tc + Tφ × (p_m − c_j)`
/// per column: `−world_R_moving·[r]×` for SO(3), `world_R·(a × r)` for SO(2) and
/// `[world_R, −world_R·[r]×]` for SE(3) (DESIGN §4). Fills the twists ([`joint_twists`]) first.
/// Valid after [`marker_positions`].
pub fn marker_jacobians(model: &Model, data: &mut Data) {
    joint_twists(model, data);
    for (i, m) in model.markers.iter().enumerate() {
        let e = marker_selector(&data.marker_world[i]);
        for &c in &model.path_columns[m.link] {
            let col = e * data.twists.column(c);
            data.marker_jac
                .fixed_view_mut::<3, 1>(3 * i, c)
                .copy_from(&col);
        }
    }
}

/// `E(p) = [I, −[p]×]` (3×6): maps a world-frame spatial twist `[v; ω]` to the velocity
/// `v + ω × p` of the point `p`.
pub fn marker_selector(p: &Vec3) -> Matrix3x6<f64> {
    let mut e = Matrix3x6::zeros();
    e.fixed_view_mut::<3, 3>(0, 0)
        .copy_from(&nalgebra::Matrix3::identity());
    e.fixed_view_mut::<3, 3>(0, 3)
        .copy_from(&(-crate::lie::so3::hat(p)));
    e
}
