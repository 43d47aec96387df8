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

/// The 15 IMU links on a CMU ASF skeleton: pelvis, thorax, head, both humeri, radii, hands,
/// femurs, tibias, feet.
pub const CMU_IMU_LINKS: [&str; 15] = [
    "root", "thorax", "head", "lhumerus", "rhumerus", "lradius", "rradius", "lhand", "rhand",
    "lfemur", "rfemur", "ltibia", "rtibia", "lfoot", "rfoot",
];

/// A CMU ASF skeleton with the CMU 41 markers plus 15 IMUs on [`CMU_IMU_LINKS`], each 2–4 cm off
/// its bone and turned against it (so that the lever-arm terms and the sensor rotation are
/// exercised): the layout of the IMU tests and benchmarks of issue 20.
pub fn cmu_with_imus(skel: &lgekf_io::AsfSkeleton) -> Model {
    let mut layout = lgekf_io::cmu_marker_layout(skel).expect("CMU markers");
    for (i, link) in CMU_IMU_LINKS.iter().enumerate() {
        let s = i as f64;
        layout.imus.push(lgekf_core::model::ImuSpec {
            name: format!("imu_{link}"),
            link: link.to_string(),
            position: [0.02 + 0.001 * s, -0.03, 0.04 - 0.002 * s],
            rpy: Some([0.3 - 0.04 * s, -0.2, 0.5 + 0.1 * s]),
            quaternion_wxyz: None,
        });
    }
    skel.lie_model()
        .expect("Lie form")
        .with_layout(&layout)
        .expect("layout")
}
