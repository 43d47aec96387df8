//! Bad input gets a clear error and changes nothing; occluded markers are normal input.

mod common;

use std::sync::Arc;

use common::*;
use lgekf_core::filter::{Filter, FilterConfig, FilterError};

/// Everything observable about a filter's state, for before/after comparison.
fn snapshot(f: &Filter) -> (Vec<lgekf_core::lie::Element>, Vec<f64>, Vec<f64>, Vec<f64>) {
    (
        f.configuration().to_vec(),
        f.velocities().iter().copied().collect(),
        f.accelerations().iter().copied().collect(),
        covariance_of(f).iter().copied().collect(),
    )
}

fn moving_filter() -> (Arc<lgekf_core::model::Model>, Filter, Vec<f64>) {
    let model = Arc::new(arm_model());
    let mut f = filter(&model, FilterConfig::default());
    let z = markers_at(&model, &model.zero_configuration());
    for _ in 0..5 {
        f.predict(0.01).unwrap();
        f.update_markers(&z).unwrap();
    }
    (model, f, z)
}

#[test]
fn bad_time_steps_are_errors_and_change_nothing() {
    let (_, mut f, _) = moving_filter();
    let before = snapshot(&f);
    for dt in [0.0, -0.01, f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
        let err = f.predict(dt).unwrap_err();
        assert!(matches!(err, FilterError::InvalidDt(_)), "{err}");
        println!("predict({dt}) -> {err}");
    }
    assert_eq!(snapshot(&f), before);
}

#[test]
fn bad_marker_frames_are_errors_and_change_nothing() {
    let (_, mut f, z) = moving_filter();
    let before = snapshot(&f);
    let err = f.update_markers(&z[..z.len() - 1]).unwrap_err();
    assert!(
        matches!(
            err,
            FilterError::SizeMismatch {
                expected: 18,
                got: 17,
                ..
            }
        ),
        "{err}"
    );
    let mut bad = z.clone();
    bad[4] = f64::INFINITY;
    let err2 = f.update_markers(&bad).unwrap_err();
    assert_eq!(
        err2,
        FilterError::NonFinite {
            what: "marker positions"
        }
    );
    assert!(f.initialize_from_markers(&bad).is_err());
    let all_occluded = vec![f64::NAN; z.len()];
    assert_eq!(
        f.update_markers(&all_occluded).unwrap(),
        0,
        "occlusion is normal input"
    );
    let err3 = f.initialize_from_markers(&all_occluded).unwrap_err();
    assert_eq!(err3, FilterError::NotEnoughMarkers { visible: 0 });
    println!("{err}\n{err2}\n{err3}");
    assert_eq!(snapshot(&f), before);
}

#[test]
fn bad_imu_samples_and_states_are_errors_and_change_nothing() {
    let (model, mut f, _) = moving_filter();
    let before = snapshot(&f);
    // The arm has no IMU: any non-empty sample is the wrong length.
    let err = f.update_imu(&[0.0; 3], &[]).unwrap_err();
    assert!(
        matches!(
            err,
            FilterError::SizeMismatch {
                what: "gyroscope samples",
                ..
            }
        ),
        "{err}"
    );
    let q = model.zero_configuration();
    let p = model.dof;
    assert!(matches!(
        f.set_state(&q[..1], &vec![0.0; p], &vec![0.0; p], None),
        Err(FilterError::SizeMismatch { .. })
    ));
    assert!(matches!(
        f.set_state(&q, &vec![f64::NAN; p], &vec![0.0; p], None),
        Err(FilterError::NonFinite { .. })
    ));
    let not_pd = nalgebra::DMatrix::from_element(3 * p, 3 * p, 1.0);
    assert_eq!(
        f.set_state(&q, &vec![0.0; p], &vec![0.0; p], Some(&not_pd)),
        Err(FilterError::NotPositiveDefinite)
    );
    assert_eq!(snapshot(&f), before);
}

#[test]
fn invalid_configurations_are_refused_with_the_field_named() {
    let model = Arc::new(arm_model());
    let cases = [
        FilterConfig {
            marker_std: -1.0,
            ..FilterConfig::default()
        },
        FilterConfig {
            jerk_rotation: f64::NAN,
            ..FilterConfig::default()
        },
        FilterConfig {
            marker_iterations: 0,
            ..FilterConfig::default()
        },
        FilterConfig {
            joint_jerk: vec![("no_such_joint".into(), 1.0)],
            ..FilterConfig::default()
        },
    ];
    for (config, field) in cases.into_iter().zip([
        "marker_std",
        "jerk_rotation",
        "marker_iterations",
        "no_such_joint",
    ]) {
        let msg = Filter::new(model.clone(), config).unwrap_err().to_string();
        println!("{msg}");
        assert!(msg.contains(field), "{msg}");
    }
}
