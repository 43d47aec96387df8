//! Shared by `src/bin/frame_loop.rs` and `benches/filter.rs`: a steady-state input frame.

use lgekf_core::kinematics::{forward_kinematics, marker_positions, Data};
use lgekf_core::model::{Model, UrdfOptions};

/// Markers at the zero pose shifted 1 mm along x, gyroscopes at rest, accelerometers reading
/// gravity: `(markers, gyro, accel)` in the model's sensor order.
pub fn steady_frame(model: &Model) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    let mut data = Data::new(model);
    forward_kinematics(model, &mut data, &model.zero_configuration());
    marker_positions(model, &mut data);
    let z = data
        .marker_world
        .iter()
        .flat_map(|p| [p.x + 0.001, p.y, p.z])
        .collect();
    let gyro = vec![0.0; 3 * model.imus.len()];
    let accel = (0..model.imus.len())
        .flat_map(|_| [0.0, 0.0, 9.81])
        .collect();
    (z, gyro, accel)
}

/// The 48-dof robotology human of ../shared/data with a floating base (54 dof) and its 17 IMUs,
/// no markers.
pub fn human48_floating() -> Model {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../../shared/data/human_urdf_robotology/humanSubject01_48dof.urdf"
    );
    Model::from_urdf_file(
        path,
        &UrdfOptions {
            floating_base: true,
            fuse: true,
        },
    )
    .expect("48-dof URDF")
}
