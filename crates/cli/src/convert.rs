//! `lgekf convert`: a model (built-in, URDF, bioMod, ASF, OpenSim) written as URDF +
//! sensor-layout JSON.
//!
//! What is written: [`Model::to_urdf`] (standard URDF, `post` rotations folded into the link
//! frames, spherical joints as revolute triples, lgekf's extension elements for coupled
//! translations; an `.osim` model's coordinate table too) and its sensor layout.
//!
//! After writing, the files are loaded back and their marker and IMU poses compared with the
//! source's at random configurations; the largest difference is printed.

use lgekf_core::kinematics::{forward_kinematics, marker_positions, Data};
use lgekf_core::lie::{Element, Vec3};
use lgekf_core::model::{Model, UrdfOptions};
use rand::rngs::StdRng;
use rand::SeedableRng;

use super::models::{describe, load};
use super::observe::random_configuration;
use super::{create_dir, CliResult, ConvertArgs};

/// World positions of the markers and IMU origins of `m` at `q`.
fn sensor_points(m: &Model, q: &[Element]) -> Vec<Vec3> {
    let mut data = Data::new(m);
    forward_kinematics(m, &mut data, q);
    marker_positions(m, &mut data);
    let mut out = data.marker_world.clone();
    for imu in &m.imus {
        let r = data.world_R_link[imu.link];
        let p = data.world_p_link[imu.link];
        let x = p + r * imu.link_T_sensor.t;
        // Two points per IMU: its origin and a point 0.1 m along its x axis (orientation check).
        out.push(x);
        out.push(x + r * imu.link_T_sensor.rotation() * Vec3::x() * 0.1);
    }
    out
}

pub fn run(a: &ConvertArgs) -> CliResult<()> {
    let loaded = load(&a.model)?;
    let m = &loaded.model;
    outln!("model: {} — {}", loaded.source, describe(m));
    // An OpenSim model keeps its coordinate table (the `.mot` of `track` on the URDF).
    let (urdf, layout) = match &loaded.osim {
        Some(o) => o.calibrated_urdf(m),
        None => m.to_urdf(),
    };
    create_dir(&a.out)?;
    let stem: String = m
        .name
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '_' || c == '-' {
                c
            } else {
                '_'
            }
        })
        .collect();
    let stem = if stem.is_empty() {
        "model".to_string()
    } else {
        stem
    };
    let urdf_path = a.out.join(format!("{stem}.urdf"));
    let layout_path = a.out.join(format!("{stem}_layout.json"));
    std::fs::write(&urdf_path, &urdf)
        .map_err(|e| format!("cannot write {}: {e}", urdf_path.display()))?;
    std::fs::write(&layout_path, layout.to_json_string())
        .map_err(|e| format!("cannot write {}: {e}", layout_path.display()))?;
    outln!(
        "wrote {} and {}",
        urdf_path.display(),
        layout_path.display()
    );

    // Load back and compare.
    let back = Model::from_urdf_str(
        &urdf,
        &UrdfOptions {
            floating_base: false,
            fuse: true,
        },
    )?
    .with_layout(&layout)?;
    outln!("reloaded: {}", describe(&back));
    if back.dof != m.dof || back.joints.len() != m.joints.len() {
        return Err(format!(
            "the written URDF reloads with {} joints / {} dof, the source has {} / {}",
            back.joints.len(),
            back.dof,
            m.joints.len(),
            m.dof
        )
        .into());
    }
    let mut rng = StdRng::seed_from_u64(1);
    let mut worst: f64 = 0.0;
    for _ in 0..20 {
        let q = random_configuration(m, &mut rng, 1.5);
        // Same joint order (depth-first from the root, siblings in order): configurations carry over.
        let a = sensor_points(m, &q);
        let b = sensor_points(&back, &q);
        for (x, y) in a.iter().zip(&b) {
            worst = worst.max((x - y).norm());
        }
    }
    outln!(
        "check: markers and IMUs of the reloaded files match the source within {worst:.1e} m \
         at 20 random configurations"
    );
    if worst > 1e-9 {
        return Err(format!("the written model differs from the source by {worst:.3e} m").into());
    }
    Ok(())
}
