//! The UKF's two sigma-point sets (`FilterConfig::ukf_kappa`): the spherical cubature set (2n
//! points, κ = 0, the default) and Julier's 2n + 1 points with the centre weighted κ/(n+κ)
//! (the paper's UKF, 181 forward kinematics per frame on its 90-dimensional state).

mod common;

use std::sync::Arc;

use common::*;
use lgekf_core::filter::{FilterConfig, MarkerUpdate};

/// Three prismatic joints (x, y, z) carrying two markers: the markers are linear in the state,
/// so the unscented transform is exact for every κ and must equal the EKF.
fn slider() -> lgekf_core::model::Model {
    let urdf = r#"<robot name="slider">
      <link name="base"/><link name="a"/><link name="b"/><link name="c"/>
      <joint name="x" type="prismatic"><axis xyz="1 0 0"/><parent link="base"/><child link="a"/><limit lower="-9" upper="9" effort="1" velocity="1"/></joint>
      <joint name="y" type="prismatic"><axis xyz="0 1 0"/><parent link="a"/><child link="b"/><limit lower="-9" upper="9" effort="1" velocity="1"/></joint>
      <joint name="z" type="prismatic"><axis xyz="0 0 1"/><parent link="b"/><child link="c"/><limit lower="-9" upper="9" effort="1" velocity="1"/></joint>
    </robot>"#;
    let layout = r#"{"markers": [
        {"name": "m1", "link": "c", "position": [0.1, 0.0, 0.0]},
        {"name": "m2", "link": "c", "position": [0.0, 0.2, 0.1]}]}"#;
    model_from(urdf, layout)
}

fn config(update: MarkerUpdate, kappa: f64) -> FilterConfig {
    FilterConfig {
        marker_std: 0.01,
        marker_update: update,
        ukf_kappa: kappa,
        adapt_noise: false,
        gate_chi2: f64::INFINITY,
        auto_reinit: false,
        ..FilterConfig::default()
    }
}

/// Predicted markers and covariance after 30 frames of a noisy ramp.
fn run(model: &Arc<lgekf_core::model::Model>, c: FilterConfig) -> (Vec<f64>, Vec<f64>) {
    let mut f = filter(model, c);
    let mut noise = rng(3);
    let mut est = vec![0.0; 3 * model.markers.len()];
    for k in 0..30 {
        let s = 0.02 * k as f64;
        let mut z = vec![0.1 + s, 0.0, s, s, 0.2, 0.1 + s];
        add_noise(&mut z, 0.005, &mut noise);
        f.predict(0.01).unwrap();
        f.update_markers(&z).unwrap();
    }
    f.predicted_markers(&mut est).unwrap();
    (est, covariance_of(&f).as_slice().to_vec())
}

fn max_diff(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

#[test]
fn both_sigma_point_sets_equal_the_ekf_on_a_linear_measurement() {
    let model = Arc::new(slider());
    let (z_ekf, p_ekf) = run(&model, config(MarkerUpdate::Ekf, 0.0));
    for kappa in [0.0, 1.0, 4.5, 100.0] {
        let (z, p) = run(&model, config(MarkerUpdate::Ukf, kappa));
        let (dz, dp) = (max_diff(&z, &z_ekf), max_diff(&p, &p_ekf));
        println!("κ = {kappa}: |Δ markers| {dz:.1e} m, |Δ P| {dp:.1e}");
        assert!(dz < 1e-9 && dp < 1e-9, "κ = {kappa}: {dz:e} {dp:e}");
    }
}

#[test]
fn the_centre_point_changes_the_estimate_on_a_nonlinear_measurement() {
    let model = Arc::new(gimbal_model().euler(lgekf_core::model::EulerOrder::XYZ));
    let q = [lgekf_core::lie::Element::SO3(
        lgekf_core::lie::SO3::from_matrix_unchecked(rot([0.0, 1.0, 0.0], 1.2)),
    )];
    let z = markers_at(&gimbal_model(), &q);
    let mut est = [vec![0.0; z.len()], vec![0.0; z.len()]];
    for (kappa, out) in [0.0, 4.5].into_iter().zip(est.iter_mut()) {
        let mut f = filter(&model, config(MarkerUpdate::Ukf, kappa));
        f.predict(0.01).unwrap();
        f.update_markers(&z).unwrap();
        f.predicted_markers(out).unwrap();
    }
    let d = max_diff(&est[0], &est[1]);
    println!("one update from the zero pose, κ 0 vs 4.5: |Δ markers| {d:.2e} m");
    assert!(d > 1e-6, "κ has no effect ({d:e})");
}

#[test]
fn negative_or_non_finite_kappa_is_refused() {
    for kappa in [-1.0, f64::NAN, f64::INFINITY, 2e6] {
        let c = config(MarkerUpdate::Ukf, kappa);
        let err = c.validate().expect_err("bad κ accepted");
        assert!(err.contains("ukf_kappa"), "{err}");
    }
}
