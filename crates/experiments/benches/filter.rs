//! Per-frame cost of the filter (predict, marker update, IMU update, a whole marker frame) for
//! chains of growing size and for full-body models. `scripts/bench_table.py` prints the scaling
//! table from criterion's results.

use std::sync::Arc;

use lgekf_experiments::support;

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use lgekf_core::filter::{Filter, FilterConfig};
use lgekf_core::model::{Model, SensorLayout, UrdfOptions};

/// A chain of `dof` degrees of freedom: spherical joints (plus one revolute for the remainder),
/// links 0.1 m, two markers and one IMU per link.
fn chain(dof: usize) -> Model {
    let (spherical, revolute) = (dof / 3, dof % 3);
    let mut urdf = String::from(r#"<robot name="chain"><link name="l0"/>"#);
    let mut layout = Vec::new();
    let mut imus = Vec::new();
    for j in 0..spherical + revolute {
        let (kind, axis) = if j < spherical {
            ("spherical", "")
        } else {
            ("continuous", r#"<axis xyz="0 1 0"/>"#)
        };
        urdf.push_str(&format!(
            r#"<link name="l{c}"/><joint name="j{j}" type="{kind}">{axis}<origin xyz="0 0 0.1"/><parent link="l{j}"/><child link="l{c}"/></joint>"#,
            c = j + 1
        ));
        layout.push(format!(
            r#"{{"name": "a{j}", "link": "l{c}", "position": [0.03, 0.0, 0.05]}}"#,
            c = j + 1
        ));
        layout.push(format!(
            r#"{{"name": "b{j}", "link": "l{c}", "position": [0.0, 0.03, 0.08]}}"#,
            c = j + 1
        ));
        imus.push(format!(
            r#"{{"name": "i{j}", "link": "l{c}", "position": [0.02, 0.0, 0.05]}}"#,
            c = j + 1
        ));
    }
    urdf.push_str("</robot>");
    let model = Model::from_urdf_str(&urdf, &UrdfOptions::default()).expect("chain URDF");
    let layout = SensorLayout::from_json_str(&format!(
        r#"{{"markers": [{}], "imus": [{}]}}"#,
        layout.join(","),
        imus.join(",")
    ))
    .unwrap();
    model.with_layout(&layout).unwrap()
}

/// The 48-dof robotology human with a floating base (54 dof), its 17 IMUs, two markers per link.
fn human48() -> Model {
    let model = support::human48_floating();
    let markers: Vec<String> = model
        .links
        .iter()
        .skip(1)
        .flat_map(|l| {
            [
                format!(
                    r#"{{"name": "{0}_a", "link": "{0}", "position": [0.05, 0.0, 0.03]}}"#,
                    l.name
                ),
                format!(
                    r#"{{"name": "{0}_b", "link": "{0}", "position": [0.0, 0.05, 0.06]}}"#,
                    l.name
                ),
            ]
        })
        .collect();
    let layout =
        SensorLayout::from_json_str(&format!(r#"{{"markers": [{}]}}"#, markers.join(","))).unwrap();
    model.with_layout(&layout).unwrap()
}

/// A filter at a steady state with a marker frame and an IMU sample to feed it.
fn setup(model: &Arc<Model>) -> (Filter, Vec<f64>, Vec<f64>, Vec<f64>) {
    let (z, gyro, accel) = support::steady_frame(model);
    let mut f = Filter::new(model.clone(), FilterConfig::default()).unwrap();
    for _ in 0..20 {
        f.predict(0.01).unwrap();
        f.update_markers(&z).unwrap();
    }
    (f, z, gyro, accel)
}

/// predict, update_markers and frame (predict + update_markers) of `model`; with IMUs also
/// update_imu and predict_update_imu (an IMU-only frame).
fn bench_model(c: &mut Criterion, group: &str, label: &str, model: Model) {
    let model = Arc::new(model);
    let mut g = c.benchmark_group(group);
    let id = |op: &str| BenchmarkId::new(op, label);
    let (mut f, z, gyro, accel) = setup(&model);
    g.bench_function(id("predict"), |b| b.iter(|| f.predict(0.01).unwrap()));
    let (mut f, ..) = setup(&model);
    g.bench_function(id("update_markers"), |b| {
        b.iter(|| f.update_markers(&z).unwrap())
    });
    if !model.imus.is_empty() {
        let (mut f, ..) = setup(&model);
        g.bench_function(id("update_imu"), |b| {
            b.iter(|| f.update_imu(&gyro, &accel).unwrap())
        });
        let (mut f, ..) = setup(&model);
        g.bench_function(id("predict_update_imu"), |b| {
            b.iter(|| {
                f.predict(0.01).unwrap();
                f.update_imu(&gyro, &accel).unwrap()
            })
        });
    }
    let (mut f, ..) = setup(&model);
    g.bench_function(id("frame"), |b| {
        b.iter(|| {
            f.predict(0.01).unwrap();
            f.update_markers(&z).unwrap()
        })
    });
    g.finish();
}

fn chains(c: &mut Criterion) {
    for dof in [3, 10, 30, 60, 100] {
        bench_model(c, "chain", &format!("{dof:03}dof"), chain(dof));
    }
}

/// biorbd's fullbody3d (34 dof, 52 markers, 13 IMUs), read from its .bioMod.
fn fullbody3d() -> lgekf_io::BioMod {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../../shared/peers/biorbd/models/fullbody3d.bioMod"
    );
    lgekf_io::read_biomod(path).expect("fullbody3d.bioMod")
}

/// The 62-dof CMU skeleton (02.asf) with the CMU 41 markers and 15 IMUs
/// ([`support::cmu_with_imus`], the layout of `tests/filter_imu_bias.rs`; issue 20: the IMU
/// update ≤ 150 µs).
fn cmu62() -> Model {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../../shared/data/cmu_asf_amc/taiyoshoe_motioncapturepy/02.asf"
    );
    support::cmu_with_imus(&lgekf_io::read_asf(path).expect("02.asf"))
}

fn full_body(c: &mut Criterion) {
    bench_model(c, "fullbody", "cmu62_imu15", cmu62());
    bench_model(
        c,
        "fullbody",
        "fullbody3d_lie",
        fullbody3d().lie_model().unwrap(),
    );
    bench_model(
        c,
        "fullbody",
        "fullbody3d_euler",
        fullbody3d().euler_model().unwrap(),
    );
    bench_model(
        c,
        "fullbody",
        "builtin_lie",
        lgekf_core::model::builtin::full_body(),
    );
    bench_model(c, "fullbody", "human48_lie", human48());
    bench_model(
        c,
        "fullbody",
        "human48_euler",
        human48().euler(lgekf_core::model::EulerOrder::XYZ),
    );
}

/// The IMU update and a predict + IMU update frame of the 54-dof human with its 17 IMUs and of
/// the 62-dof CMU skeleton with 15, with and without the gyroscope bias state
/// (`FilterConfig::estimate_gyro_bias`; docs/imu.md reports the ratio).
fn imu_bias(c: &mut Criterion) {
    let mut g = c.benchmark_group("imu_bias");
    for (name, model) in [("human48", human48()), ("cmu62", cmu62())] {
        let model = Arc::new(model);
        let (_, gyro, accel) = support::steady_frame(&model);
        for on in [true, false] {
            let config = FilterConfig {
                estimate_gyro_bias: on,
                ..FilterConfig::default()
            };
            let label = format!("{name}_{}", if on { "bias_state" } else { "no_bias_state" });
            let mut f = Filter::new(model.clone(), config.clone()).unwrap();
            g.bench_function(BenchmarkId::new("update_imu", &label), |b| {
                b.iter(|| f.update_imu(&gyro, &accel).unwrap())
            });
            let mut f = Filter::new(model.clone(), config).unwrap();
            g.bench_function(BenchmarkId::new("predict_update_imu", &label), |b| {
                b.iter(|| {
                    f.predict(1.0 / 120.0).unwrap();
                    f.update_imu(&gyro, &accel).unwrap()
                })
            });
        }
    }
    g.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(30).measurement_time(std::time::Duration::from_secs(2)).warm_up_time(std::time::Duration::from_millis(500));
    targets = chains, full_body, imu_bias
}
criterion_main!(benches);
