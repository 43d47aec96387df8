//! Runs N frames (predict + marker update + IMU update) of the 54-dof human for profiling, e.g.
//! `cargo build --profile profiling -p lgekf-experiments --bin frame_loop` (release with line tables), then
//! `valgrind --tool=callgrind target/profiling/frame_loop 200 [model.bioMod | skeleton.asf]`
//! (default: the 54-dof robotology human with one marker per link and its 17 IMUs; an `.asf`
//! is a CMU skeleton with the experiment's marker layout, e.g. the 62-dof
//! `../shared/data/cmu_asf_amc/terryum_athletic/10.asf`).

use lgekf_experiments::support;

use std::sync::Arc;

use lgekf_core::filter::{Filter, FilterConfig};
use lgekf_core::model::{Model, SensorLayout};

fn main() {
    let frames: usize = std::env::args()
        .nth(1)
        .and_then(|a| a.parse().ok())
        .unwrap_or(200);
    if let Some(asf) = std::env::args().nth(2).filter(|a| a.ends_with(".asf")) {
        let skeleton = lgekf_io::read_asf(&asf).expect("ASF");
        let layout = lgekf_io::cmu_marker_layout(&skeleton).expect("CMU layout");
        let model = skeleton.lie_model().expect("Lie model");
        return run(
            Arc::new(model.with_layout(&layout).expect("layout")),
            frames,
        );
    }
    if let Some(biomod) = std::env::args().nth(2) {
        let model = lgekf_io::read_biomod(&biomod)
            .expect("bioMod")
            .lie_model()
            .expect("Lie model");
        return run(Arc::new(model), frames);
    }
    let model = support::human48_floating();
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
    let mut t = vec![[0.0f64; 3]; frames];
    for tk in t.iter_mut() {
        let t0 = std::time::Instant::now();
        f.predict(0.01).unwrap();
        let t1 = std::time::Instant::now();
        f.update_markers(&z).unwrap();
        let t2 = std::time::Instant::now();
        f.update_imu(&gyro, &accel).unwrap();
        let t3 = std::time::Instant::now();
        *tk = [t1 - t0, t2 - t1, t3 - t2].map(|d| d.as_secs_f64() * 1e6);
    }
    let mean = |p: usize| t.iter().map(|x| x[p]).sum::<f64>() / frames as f64;
    // Median and 95th percentile per frame, for one phase or predict + marker update.
    let quantiles = |phase: &dyn Fn(&[f64; 3]) -> f64| {
        let mut v: Vec<f64> = t.iter().map(phase).collect();
        v.sort_by(f64::total_cmp);
        (v[v.len() / 2], v[(v.len() * 95 / 100).min(v.len() - 1)])
    };
    let (pm, pm95) = quantiles(&|x| x[0] + x[1]);
    let (imu, imu95) = quantiles(&|x| x[2]);
    println!(
        "{} dof, {} markers, {} IMUs: median (p95) predict + marker update {pm:.1} ({pm95:.1}) µs, IMU update {imu:.1} ({imu95:.1}) µs",
        model.dof,
        model.markers.len(),
        model.imus.len(),
    );
    println!(
        "{} dof, {} markers, {} IMUs: predict {:.1} µs, marker update {:.1} µs, IMU update {:.1} µs (mean of {frames} frames)",
        model.dof,
        model.markers.len(),
        model.imus.len(),
        mean(0),
        mean(1),
        mean(2)
    );
}
