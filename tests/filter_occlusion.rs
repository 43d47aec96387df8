//! Occlusion and outliers: with 20 % of markers randomly NaN the error rises by less than 2×; a
//! marker swapped with its neighbour for 1 s is rejected by the gate and the pose error stays
//! within 2× of the clean run.

mod common;

use std::sync::Arc;

use common::*;
use lgekf_core::analysis::frobenius_rotation_error;
use lgekf_core::filter::{FilterConfig, MarkerStatus};
use lgekf_core::lie::{Element, Mat3, Vec3, SO2, SO3};
use rand::Rng;

/// Smooth arm motion: shoulder swings about two axes, elbow flexes.
fn truth(t: f64) -> Vec<Element> {
    let phi = Vec3::new(
        0.8 * (1.3 * t).sin(),
        0.6 * (0.9 * t + 0.5).sin(),
        0.4 * (0.7 * t).sin(),
    );
    vec![
        Element::SO3(SO3::exp(&phi)),
        Element::SO2(SO2::exp(1.0 + 0.6 * (1.7 * t).sin())),
    ]
}

/// What to do to each frame's markers.
#[derive(Clone, Copy)]
enum Corruption {
    None,
    Occlude(f64),
    /// Swap markers `u2` and `u3` between 2 s and 3 s.
    Swap,
}

/// RMS joint D_F over 6 s at 100 Hz with 1 mm noise, and the fraction of swapped-marker frames in
/// which both swapped markers were rejected.
fn run(c: Corruption) -> (f64, f64) {
    let model = Arc::new(arm_model());
    let mut f = filter(
        &model,
        FilterConfig {
            marker_std: 0.002,
            ..FilterConfig::default()
        },
    );
    let mut r = rng(3);
    let dt = 0.01;
    let (mut sum, mut count, mut swapped, mut rejected) = (0.0, 0, 0, 0);
    let (u2, u3) = (
        model.marker_index("u2").unwrap(),
        model.marker_index("u3").unwrap(),
    );
    for k in 0..600 {
        let t = k as f64 * dt;
        let q = truth(t);
        let mut z = markers_at(&model, &q);
        add_noise(&mut z, 0.001, &mut r);
        let swap_now = matches!(c, Corruption::Swap) && (2.0..3.0).contains(&t);
        match c {
            Corruption::Occlude(frac) => {
                for i in 0..model.markers.len() {
                    if r.gen_bool(frac) {
                        z[3 * i..3 * i + 3].fill(f64::NAN);
                    }
                }
            }
            Corruption::Swap if swap_now => {
                for e in 0..3 {
                    z.swap(3 * u2 + e, 3 * u3 + e);
                }
            }
            _ => {}
        }
        if k == 0 {
            f.initialize_from_markers(&z).unwrap();
            continue;
        }
        f.predict(dt).unwrap();
        f.update_markers(&z).unwrap();
        if swap_now {
            swapped += 1;
            let s = f.marker_status();
            if s[u2] == MarkerStatus::Rejected && s[u3] == MarkerStatus::Rejected {
                rejected += 1;
            }
        }
        if t >= 0.5 {
            let est = rotations(&f);
            let gt: Vec<Mat3> = q
                .iter()
                .zip(&model.joints)
                .map(|(e, j)| match (e, &j.kind) {
                    (Element::SO3(s), _) => *s.matrix(),
                    (Element::SO2(s), lgekf_core::model::JointKind::Revolute { axis }) => {
                        *SO3::from_axis_angle(axis, s.angle()).matrix()
                    }
                    _ => Mat3::identity(),
                })
                .collect();
            for (a, b) in est.iter().zip(&gt) {
                sum += frobenius_rotation_error(a, b).powi(2);
                count += 1;
            }
        }
    }
    (
        (sum / count as f64).sqrt(),
        if swapped > 0 {
            rejected as f64 / swapped as f64
        } else {
            0.0
        },
    )
}

#[test]
fn twenty_percent_occlusion_raises_the_error_by_less_than_two_times() {
    let (clean, _) = run(Corruption::None);
    let (occluded, _) = run(Corruption::Occlude(0.2));
    println!(
        "RMS D_F: clean {clean:.3e}, 20 % occluded {occluded:.3e} (ratio {:.2})",
        occluded / clean
    );
    assert!(occluded < 2.0 * clean);
}

#[test]
fn a_swapped_marker_pair_is_rejected_and_the_pose_holds() {
    let (clean, _) = run(Corruption::None);
    let (swapped, rejected) = run(Corruption::Swap);
    println!(
        "RMS D_F: clean {clean:.3e}, 1 s swap {swapped:.3e} (ratio {:.2}); both swapped markers rejected in {:.0} % of the swap frames",
        swapped / clean,
        100.0 * rejected
    );
    assert!(
        rejected >= 0.95,
        "gate rejected the swap in only {rejected} of frames"
    );
    assert!(swapped < 2.0 * clean);
}
