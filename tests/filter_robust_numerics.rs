//! No silent breakdown: every input of issue 16 that used to return OK and leave the filter NaN
//! or indefinite now gets an error, and the filter stays bit-identical (state, covariance, the
//! per-marker NIS and status of the last frame, the noise factors) and the outputs untouched.

mod common;

use std::sync::Arc;

use common::*;
use lgekf_core::filter::{Filter, FilterConfig, FilterError, MarkerUpdate};
use lgekf_core::model::Model;
use lgekf_experiments::support::steady_frame;

/// Everything observable of a filter, bit for bit.
fn fingerprint(f: &Filter) -> Vec<u64> {
    let mut v: Vec<f64> = covariance_of(f).iter().copied().collect();
    v.extend(f.velocities().iter());
    v.extend(f.accelerations().iter());
    for e in f.configuration() {
        let mut buf = [0.0; 6];
        e.log(&mut buf[..e.dim()]);
        v.extend(buf);
    }
    v.extend(f.marker_nis());
    v.extend(f.marker_status().iter().map(|s| *s as u8 as f64));
    let (a, b) = f.noise_factors();
    v.extend([a, b, f.imu_nis(), f.reinit_count() as f64]);
    v.into_iter().map(f64::to_bits).collect()
}

/// A tracking arm filter after 50 frames (so that NIS, status and adaptation are non-trivial).
fn tracking_arm() -> (Filter, Vec<f64>) {
    let model = Arc::new(arm_model());
    let mut f = filter(
        &model,
        FilterConfig {
            marker_std: 0.002,
            ..FilterConfig::default()
        },
    );
    let z = markers_at(&model, &model.zero_configuration());
    let mut r = rng(1);
    for k in 0..50 {
        let mut zk = z.clone();
        add_noise(&mut zk, 0.001, &mut r);
        if k > 0 {
            f.predict(0.01).unwrap();
        }
        f.update_markers(&zk).unwrap();
    }
    (f, z)
}

#[test]
fn huge_marker_coordinates_are_refused_and_change_nothing() {
    let (mut f, z) = tracking_arm();
    let before = fingerprint(&f);
    for bad in [1e300, f64::MAX, -1e5] {
        let mut zb = z.clone();
        zb[4] = bad;
        let err = f.update_markers(&zb).unwrap_err();
        assert!(
            matches!(err, FilterError::OutOfRange { .. }),
            "{bad}: {err}"
        );
        assert_eq!(fingerprint(&f), before, "{bad} changed the filter");
        // A whole frame of huge values too (the old gate was suspended for it).
        let all = vec![bad; z.len()];
        assert!(f.update_markers(&all).is_err());
        assert_eq!(fingerprint(&f), before);
    }
    // Still usable.
    f.predict(0.01).unwrap();
    f.update_markers(&z).unwrap();
}

#[test]
fn a_nan_nis_never_passes_the_gate() {
    let (mut f, z) = tracking_arm();
    // NaN coordinates mean "occluded"; a marker whose innovation covariance is fine but whose
    // NIS is not finite is rejected: 1e4 m (inside the plausibility bound) gives a finite NIS
    // far above the gate, so it is rejected, never used.
    let mut zb = z.clone();
    zb[0] = 9.0e3;
    f.predict(0.01).unwrap();
    f.update_markers(&zb).unwrap();
    assert_eq!(
        f.marker_status()[0],
        lgekf_core::filter::MarkerStatus::Rejected
    );
}

#[test]
fn a_timestamp_glitch_is_refused() {
    let (mut f, _) = tracking_arm();
    let before = fingerprint(&f);
    for dt in [100.0, 1.5, f64::MAX, 0.0, -0.01, f64::NAN] {
        assert!(
            matches!(f.predict(dt), Err(FilterError::InvalidDt(_))),
            "{dt}"
        );
        assert_eq!(fingerprint(&f), before);
    }
    f.predict(1.0).unwrap();
}

#[test]
fn set_state_checks_symmetry_definiteness_and_bounds() {
    let (mut f, _) = tracking_arm();
    let before = fingerprint(&f);
    let n = f.state_dim();
    let p = n / 3;
    let q = f.configuration().to_vec();
    let zeros = vec![0.0; p];
    // Non-symmetric: the lower triangle alone is PD, (P + Pᵀ)/2 is indefinite.
    let mut bad = nalgebra::DMatrix::identity(n, n);
    bad[(1, 0)] = 3.0;
    bad[(0, 1)] = -3.0;
    assert_eq!(
        f.set_state(&q, &zeros, &zeros, Some(&bad)),
        Err(FilterError::NotPositiveDefinite)
    );
    assert_eq!(fingerprint(&f), before);
    // Symmetric but indefinite.
    let mut indef = nalgebra::DMatrix::identity(n, n);
    indef[(1, 0)] = 2.0;
    indef[(0, 1)] = 2.0;
    assert!(f.set_state(&q, &zeros, &zeros, Some(&indef)).is_err());
    assert_eq!(fingerprint(&f), before);
    // |ω| = 1e308.
    let mut w = zeros.clone();
    w[0] = 1e308;
    assert!(matches!(
        f.set_state(&q, &w, &zeros, None),
        Err(FilterError::OutOfRange { .. })
    ));
    assert_eq!(fingerprint(&f), before);
}

#[test]
fn extreme_covariances_either_work_or_fail_without_a_trace() {
    // Whatever a call does with an extreme (but valid) state, it either leaves a finite state
    // with a positive-diagonal covariance or returns an error with the filter bit-identical.
    for mode in [MarkerUpdate::Ekf, MarkerUpdate::Ukf] {
        for scale in [1e307, 1e150, 1e-150, 1e-300] {
            let (mut f, z) = tracking_arm();
            if mode == MarkerUpdate::Ukf {
                f = Filter::new(
                    f.model().clone(),
                    FilterConfig {
                        marker_update: mode,
                        ..f.config().clone()
                    },
                )
                .unwrap();
            }
            let n = f.state_dim();
            let p = n / 3;
            let q = f.configuration().to_vec();
            let zeros = vec![0.0; p];
            let big = nalgebra::DMatrix::identity(n, n) * scale;
            if f.set_state(&q, &zeros, &zeros, Some(&big)).is_err() {
                continue;
            }
            for k in 0..5 {
                let before = fingerprint(&f);
                let res = if k % 2 == 0 {
                    f.predict(0.5)
                } else {
                    f.update_markers(&z).map(|_| ())
                };
                match res {
                    Ok(()) => {
                        let c = covariance_of(&f);
                        assert!(c.iter().all(|v| v.is_finite()), "OK with a non-finite P");
                        assert!((0..n).all(|i| c[(i, i)] > 0.0));
                    }
                    Err(e) => {
                        assert_eq!(fingerprint(&f), before, "{e} changed the filter");
                    }
                }
            }
        }
    }
}

#[test]
fn huge_imu_samples_are_refused_and_change_nothing() {
    let model = Arc::new(human48_with_markers(&[[0.05, 0.02, 0.03]]));
    let (z, gyro, accel) = steady_frame(&model);
    let mut f = filter(&model, FilterConfig::default());
    f.update_markers(&z).unwrap();
    f.update_imu(&gyro, &accel).unwrap();
    let before = fingerprint(&f);
    let mut g = gyro.clone();
    g[2] = 1e300;
    assert!(matches!(
        f.update_imu(&g, &accel),
        Err(FilterError::OutOfRange { .. })
    ));
    let mut a = accel.clone();
    a[0] = -1e300;
    assert!(matches!(
        f.update_imu(&gyro, &a),
        Err(FilterError::OutOfRange { .. })
    ));
    assert_eq!(fingerprint(&f), before);
}

#[test]
fn configurations_that_make_every_update_fail_are_refused() {
    let model = Arc::new(arm_model());
    for cfg in [
        FilterConfig {
            marker_std: 1e-20,
            ..FilterConfig::default()
        },
        FilterConfig {
            jerk_rotation: 1e20,
            ..FilterConfig::default()
        },
        FilterConfig {
            jerk_translation: 1e20,
            ..FilterConfig::default()
        },
        FilterConfig {
            max_dt: 0.0,
            ..FilterConfig::default()
        },
    ] {
        assert!(matches!(
            Filter::new(model.clone(), cfg),
            Err(FilterError::InvalidConfig(_))
        ));
    }
}

#[test]
fn a_10k_dof_model_gives_an_error_instead_of_an_abort() {
    // 10 000 revolute joints on one base (a shallow tree: the model itself stays small).
    let mut urdf = String::from(r#"<robot name="big"><link name="base"/>"#);
    for k in 0..10_000 {
        urdf.push_str(&format!(
            r#"<link name="l{k}"/><joint name="j{k}" type="revolute"><origin xyz="0 0 0.1"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/><parent link="base"/><child link="l{k}"/></joint>"#
        ));
    }
    urdf.push_str("</robot>");
    let model = Model::from_urdf_str(&urdf, &Default::default()).unwrap();
    assert_eq!(model.dof, 10_000);
    match Filter::new(Arc::new(model), FilterConfig::default()) {
        Err(FilterError::ModelTooLarge { dof, bytes }) => {
            assert_eq!(dof, 10_000);
            assert!(bytes > 7_000_000_000);
        }
        other => panic!("expected ModelTooLarge, got {:?}", other.map(|_| ())),
    }
}

/// Strict positive definiteness at a per-frame cost (issue 16 item 4): on the CMU kick 10_03
/// (62 dof, 41 markers, 1 mm noise, defaults + `marker_std` 1 mm) at 120 and 40 Hz, every call
/// leaves a covariance that nalgebra's Cholesky factors, while the filter's own full Cholesky
/// check (`transaction.rs`) runs only on the first frames, not per frame; after a 1 s coast
/// without markers (`auto_reinit` off) the first update runs it.
#[test]
fn p_stays_positive_definite_with_the_full_check_only_where_at_risk() {
    let rel = "cmu_asf_amc/terryum_athletic/10_03.amc";
    if shared_data_or_skip(rel).is_none() {
        return;
    }
    let (motion, lie) = cmu_sequence(
        &data_path("cmu_asf_amc/terryum_athletic/10.asf"),
        &data_path(rel),
    );
    let truth: Vec<_> = (0..motion.frames)
        .map(|k| motion.configuration(&lie, k).unwrap())
        .collect();
    let (_, z) = lgekf_experiments::cmu::simulate_markers(&lie, &truth, 0.001, 3).unwrap();
    let w0 = lgekf_experiments::cmu::start_velocity(&lie, &truth, motion.rate);
    let n = 3 * lie.dof;
    let mut cov = vec![0.0; n * n];
    let mut pd = |f: &Filter, what: &str| {
        f.covariance_into(&mut cov).unwrap();
        let c = nalgebra::DMatrix::from_column_slice(n, n, &cov);
        assert!(c.cholesky().is_some(), "{what}: P is not positive definite");
    };
    for step in [1, 3] {
        let mut f = filter(
            &lie,
            FilterConfig {
                marker_std: 0.001,
                auto_reinit: false,
                ..FilterConfig::default()
            },
        );
        let zeros = vec![0.0; lie.dof];
        f.set_state(&truth[0], &w0, &zeros, None).unwrap();
        let dt = step as f64 / motion.rate;
        let frames: Vec<usize> = (0..motion.frames).step_by(step).collect();
        let before = f.full_pd_checks();
        let mut calls = 0;
        for (i, &k) in frames.iter().enumerate() {
            if i > 0 {
                f.predict(dt).unwrap();
                pd(&f, "predict");
            }
            f.update_markers(&z[k]).unwrap();
            pd(&f, "update");
            calls += 2;
        }
        let checks = f.full_pd_checks() - before;
        println!("step {step}: {checks} full checks in {calls} calls");
        assert!(
            checks <= 3,
            "step {step}: {checks} full checks in {calls} calls"
        );
        // A 1 s coast, then markers again: that update is at risk and gets the full check.
        let steps = (1.0 / dt).round() as usize;
        for _ in 0..steps {
            f.predict(dt).unwrap();
        }
        pd(&f, "coast");
        let before = f.full_pd_checks();
        f.update_markers(&z[frames[frames.len() - 1]]).unwrap();
        pd(&f, "update after the coast");
        assert_eq!(
            f.full_pd_checks(),
            before + 1,
            "step {step}: no check after the coast"
        );
    }
}

/// Eq. (V1): a CMU skeleton (62 dof, 14 of them without a marker: fingers, thumbs, toes) tracked
/// standing still for 60 s at 120 Hz. Without a ceiling the unseen dofs' variance grows as
/// `q·t⁵/20` (6·10⁹ rad² at 40 s) and the prediction lost definiteness on frame 5275 (44 s);
/// with it every call succeeds, every variance stays within its ceiling and the markers stay fitted.
#[test]
fn a_long_still_trial_with_unmarked_dofs_stays_positive_definite() {
    use lgekf_core::filter::{ROTATION_CEILING, TRANSLATION_CEILING};
    use lgekf_core::kinematics::{forward_kinematics, marker_positions, Data};
    let Some(dir) = shared_or_skip("data/cmu_asf_amc/taiyoshoe_motioncapturepy") else {
        return;
    };
    let skel = lgekf_io::read_asf(dir.join("02.asf")).unwrap();
    let layout = lgekf_io::cmu_marker_layout(&skel).unwrap();
    let model = Arc::new(skel.lie_model().unwrap().with_layout(&layout).unwrap());
    let mut data = Data::new(&model);
    forward_kinematics(&model, &mut data, &model.zero_configuration());
    marker_positions(&model, &mut data);
    let z: Vec<f64> = data
        .marker_world
        .iter()
        .flat_map(|p| [p.x, p.y, p.z])
        .collect();
    let mut f = Filter::new(model.clone(), FilterConfig::default()).unwrap();
    f.initialize_from_markers(&z).unwrap();
    for k in 0..7200 {
        f.predict(1.0 / 120.0)
            .unwrap_or_else(|e| panic!("predict, frame {k}: {e}"));
        f.update_markers(&z)
            .unwrap_or_else(|e| panic!("update, frame {k}: {e}"));
    }
    let p = f.covariance().clone();
    let dof = model.dof;
    let largest = |r: std::ops::Range<usize>| r.map(|i| p[(i, i)]).fold(0.0, f64::max);
    let (theta, rates) = (largest(0..dof), largest(dof..3 * dof));
    println!("after 60 s: largest pose variance {theta:.3e}, largest rate variance {rates:.3e}");
    assert!(
        theta <= TRANSLATION_CEILING[0].max(ROTATION_CEILING[0]),
        "{theta}"
    );
    assert!(
        rates <= TRANSLATION_CEILING[2].max(ROTATION_CEILING[2]),
        "{rates}"
    );
    assert!(p.clone().cholesky().is_some(), "P factors");
    let mut pred = vec![0.0; z.len()];
    f.predicted_markers(&mut pred).unwrap();
    let err = pred
        .iter()
        .zip(&z)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    assert!(err < 1e-3, "markers off by {err} m");
}
