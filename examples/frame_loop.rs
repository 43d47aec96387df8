//! Runs N frames (predict + marker update + IMU update) of the 54-dof human for profiling, e.g.
//! `valgrind --tool=callgrind target/release/examples/frame_loop 200`.

use std::sync::Arc;

use lgekf::filter::{Filter, FilterConfig};
use lgekf::kinematics::{forward_kinematics, marker_positions, Data};
use lgekf::model::{Model, SensorLayout, UrdfOptions};

fn main() {
    let frames: usize = std::env::args()
        .nth(1)
        .and_then(|a| a.parse().ok())
        .unwrap_or(200);
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../shared/data/human_urdf_robotology/humanSubject01_48dof.urdf"
    );
    let model = Model::from_urdf_file(
        path,
        &UrdfOptions {
            floating_base: true,
            fuse: true,
        },
    )
    .expect("URDF");
    let markers: Vec<String> = model
        .links
        .iter()
        .skip(1)
        .map(|l| {
            format!(
                r#"{{"name": "{0}_a", "link": "{0}", "position": [0.05, 0.02, 0.03]}}"#,
                l.name
            )
        })
        .collect();
    let layout =
        SensorLayout::from_json_str(&format!(r#"{{"markers": [{}]}}"#, markers.join(","))).unwrap();
    let model = Arc::new(model.with_layout(&layout).unwrap());
    let mut data = Data::new(&model);
    forward_kinematics(&model, &mut data, &model.zero_configuration());
    marker_positions(&model, &mut data);
    let z: Vec<f64> = data
        .marker_world
        .iter()
        .flat_map(|p| [p.x + 0.001, p.y, p.z])
        .collect();
    let gyro = vec![0.0; 3 * model.imus.len()];
    let accel: Vec<f64> = (0..model.imus.len())
        .flat_map(|_| [0.0, 0.0, 9.81])
        .collect();
    let mut f = Filter::new(model.clone(), FilterConfig::default()).unwrap();
    let start = std::time::Instant::now();
    for _ in 0..frames {
        f.predict(0.01).unwrap();
        f.update_markers(&z).unwrap();
        f.update_imu(&gyro, &accel).unwrap();
    }
    println!(
        "{} dof, {} markers, {} IMUs: {:.1} µs per frame",
        model.dof,
        model.markers.len(),
        model.imus.len(),
        start.elapsed().as_secs_f64() * 1e6 / frames as f64
    );
}
