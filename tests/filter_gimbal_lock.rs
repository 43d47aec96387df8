//! DESIGN §5.1 (paper IV.A, Figs. 3–4): one spherical joint driven through gimbal lock.
//! LG-EKF stays on the truth; the Euler EKF (and the UKF) lose track near the lock.

mod common;

use std::sync::Arc;

use common::*;
use lgekf_core::analysis::frobenius_rotation_error;
use lgekf_core::filter::{FilterConfig, MarkerUpdate};
use lgekf_core::lie::{Element, Mat3, SO3};
use lgekf_core::model::EulerOrder;

/// Truth: quintic 0 → π/2 about world y in 1 s, then 0 → π/2 about world z in 1 s.
fn truth(t: f64) -> Mat3 {
    let half_pi = std::f64::consts::FRAC_PI_2;
    let ry = rot([0.0, 1.0, 0.0], half_pi * quintic(t));
    let rz = rot([0.0, 0.0, 1.0], half_pi * quintic(t - 1.0));
    rz * ry
}

fn config(update: MarkerUpdate) -> FilterConfig {
    FilterConfig {
        marker_std: 1e-4,
        jerk_rotation: 1e4,
        initial_position_std: 1e-3,
        initial_velocity_std: 1e-3,
        initial_acceleration_std: 1e-3,
        marker_update: update,
        ..FilterConfig::default()
    }
}

/// Max D_F over the 2 s at 100 Hz, noise-free markers.
fn run(euler: bool, update: MarkerUpdate) -> f64 {
    let lie = gimbal_model();
    let model = Arc::new(if euler {
        lie.euler(EulerOrder::XYZ)
    } else {
        lie.clone()
    });
    let mut f = filter(&model, config(update));
    let dt = 0.01;
    let mut max_df: f64 = 0.0;
    for k in 1..=200 {
        let t = k as f64 * dt;
        let q_true = vec![Element::SO3(SO3::from_matrix_unchecked(truth(t)))];
        let z = markers_at(&lie, &q_true);
        f.predict(dt).unwrap();
        f.update_markers(&z).unwrap();
        let r = rotations(&f)[0];
        max_df = max_df.max(frobenius_rotation_error(&r, &truth(t)));
    }
    max_df
}

#[test]
fn lie_ekf_stays_on_the_truth_through_gimbal_lock_and_euler_ekf_does_not() {
    let lie = run(false, MarkerUpdate::Ekf);
    let euler = run(true, MarkerUpdate::Ekf);
    let ukf = run(true, MarkerUpdate::Ukf);
    println!("gimbal lock, max D_F over 2 s: LG-EKF {lie:.3e}, Euler EKF {euler:.3e}, Euler UKF {ukf:.3e}");
    assert!(lie <= 1e-3, "LG-EKF max D_F {lie}");
    assert!(
        euler >= 10.0 * lie,
        "Euler EKF max D_F {euler} not 10x LG-EKF {lie}"
    );
}
