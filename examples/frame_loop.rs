//! Runs N frames (predict + marker update + IMU update) of the 54-dof human for profiling, e.g.
//! `cargo build --profile profiling --example frame_loop` (release with line tables), then
//! `valgrind --tool=callgrind target/profiling/examples/frame_loop 200 [model.bioMod]` (default:
//! the 54-dof robotology human with one marker per link and its 17 IMUs).

mod support;

use std::sync::Arc;

use lgekf::filter::{Filter, FilterConfig};
use lgekf::model::{Model, SensorLayout, UrdfOptions};

fn main() {
    let frames: usize = std::env::args()
        .nth(1)
        .and_then(|a| a.parse().ok())
        .unwrap_or(200);
    if let Some(biomod) = std::env::args().nth(2) {
        let model = lgekf::io::read_biomod(&biomod)
            .expect("bioMod")
            .lie_model()
            .expect("Lie model");
        return run(Arc::new(model), frames);
    }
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
    run(Arc::new(model.with_layout(&layout).unwrap()), frames);
}

fn run(model: Arc<Model>, frames: usize) {
    let (z, gyro, accel) = support::steady_frame(&model);
    let mut f = Filter::new(model.clone(), FilterConfig::default()).unwrap();
    let mut t = [0.0f64; 3];
    for _ in 0..frames {
        let t0 = std::time::Instant::now();
        f.predict(0.01).unwrap();
        let t1 = std::time::Instant::now();
        f.update_markers(&z).unwrap();
        let t2 = std::time::Instant::now();
        f.update_imu(&gyro, &accel).unwrap();
        let t3 = std::time::Instant::now();
        t[0] += (t1 - t0).as_secs_f64();
        t[1] += (t2 - t1).as_secs_f64();
        t[2] += (t3 - t2).as_secs_f64();
    }
    let us = |x: f64| x * 1e6 / frames as f64;
    println!(
        "{} dof, {} markers, {} IMUs: predict {:.1} µs, marker update {:.1} µs, IMU update {:.1} µs (mean of {frames} frames)",
        model.dof,
        model.markers.len(),
        model.imus.len(),
        us(t[0]),
        us(t[1]),
        us(t[2])
    );
}
