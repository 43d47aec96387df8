//! Initialisation from the first marker frame on a full body (the 48-dof robotology human with a
//! floating base, three markers per segment): Kabsch on the pelvis, then Levenberg–Marquardt.

mod common;

use std::sync::Arc;
use std::time::Instant;

use common::*;
use lgekf_core::filter::FilterConfig;
use lgekf_core::lie::{Element, Vec3, SE3, SO2, SO3};
use lgekf_core::model::{JointKind, Model};
use rand::Rng;

fn human_three_markers_per_link() -> Model {
    human48_with_markers(&[[0.06, 0.0, 0.03], [0.0, 0.06, 0.08], [-0.05, -0.03, 0.05]])
}

#[test]
fn first_frame_initialisation_recovers_a_random_full_body_pose() {
    let Some(_) = common::shared_or_skip("data/human_urdf_robotology") else {
        return;
    };
    let model = Arc::new(human_three_markers_per_link());
    let mut r = rng(8);
    for trial in 0..3 {
        let q: Vec<Element> = model
            .joints
            .iter()
            .map(|j| match j.kind {
                JointKind::Floating => {
                    let yaw = r.gen_range(-3.0..3.0);
                    Element::SE3(SE3::new(
                        SO3::exp(&Vec3::new(0.0, 0.0, yaw)),
                        Vec3::new(r.gen_range(-2.0..2.0), r.gen_range(-2.0..2.0), 1.0),
                    ))
                }
                JointKind::Spherical => Element::SO3(SO3::exp(&Vec3::new(
                    r.gen_range(-0.4..0.4),
                    r.gen_range(-0.4..0.4),
                    r.gen_range(-0.4..0.4),
                ))),
                JointKind::Revolute { .. } => Element::SO2(SO2::exp(r.gen_range(-0.4..0.4))),
                _ => Element::R(0.0),
            })
            .collect();
        let mut z = markers_at(&model, &q);
        add_noise(&mut z, 0.001, &mut r);
        let mut f = filter(
            &model,
            FilterConfig {
                marker_std: 0.002,
                ..FilterConfig::default()
            },
        );
        let start = Instant::now();
        let report = f.initialize_from_markers(&z).unwrap();
        let elapsed = start.elapsed();
        println!(
            "trial {trial}: {} dof, {} markers: {} LM iterations, RMS residual {:.2} mm, {:.2} ms ({} build)",
            model.dof,
            report.visible,
            report.iterations,
            1000.0 * report.rms,
            elapsed.as_secs_f64() * 1e3,
            if cfg!(debug_assertions) { "debug" } else { "optimised" }
        );
        assert!(report.rms < 0.002, "RMS residual {} m", report.rms);
    }
}
