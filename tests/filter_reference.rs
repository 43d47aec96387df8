//! The structured filter equals the textbook dense EKF: predict (eqs. 6–8 with a dense `F`),
//! marker update and IMU update (eqs. 9–12 with `K = P·Hᵀ·S⁻¹` and the `J_r(ν)` reset), on
//! biorbd's fullbody3d (SE(3) pelvis, SO(3) and SO(2) joints; 52 markers, 13 IMUs) in Lie form and
//! on its Euler form. Guards every blocked / information-form shortcut of `src/filter`.

#![allow(non_snake_case)]

mod common;

use std::sync::Arc;

use nalgebra::{DMatrix, DVector, Matrix3};
use rand::Rng;

use common::*;
use lgekf_core::filter::{Filter, FilterConfig};
use lgekf_core::kinematics::*;
use lgekf_core::lie::product::{adj_exp_neg, rjac};
use lgekf_core::lie::Element;
use lgekf_core::model::Model;

fn fullbody3d() -> lgekf_io::BioMod {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../shared/peers/biorbd/models/fullbody3d.bioMod"
    );
    lgekf_io::read_biomod(path).expect("fullbody3d.bioMod")
}

/// A random state near the zero pose and a random SPD covariance over `n` (`3p`, or `3p + 3k` with
/// the gyroscope biases).
fn random_state(
    model: &Model,
    n: usize,
    seed: u64,
) -> (Vec<Element>, Vec<f64>, Vec<f64>, DMatrix<f64>) {
    let mut rng = rng(seed);
    let p = model.dof;
    let q: Vec<Element> = model
        .zero_configuration()
        .into_iter()
        .zip(&model.joints)
        .map(|(e, j)| {
            let tau: Vec<f64> = (0..j.dof()).map(|_| rng.gen_range(-0.6..0.6)).collect();
            e.rplus(&tau)
        })
        .collect();
    let omega: Vec<f64> = (0..p).map(|_| rng.gen_range(-2.0..2.0)).collect();
    let alpha: Vec<f64> = (0..p).map(|_| rng.gen_range(-5.0..5.0)).collect();
    let a = DMatrix::from_fn(n, n, |_, _| rng.gen_range(-1.0..1.0));
    let mut P = &a * a.transpose() * (1e-3 / n as f64);
    for i in 0..n {
        P[(i, i)] += 1e-4;
    }
    (q, omega, alpha, P)
}

fn config() -> FilterConfig {
    FilterConfig {
        // Tested both ways (`check_model`).
        estimate_gyro_bias: true,
        gate_chi2: f64::INFINITY,
        jerk_rotation: 50.0,
        jerk_translation: 50.0,
        // The textbook reference has fixed noise and no heading step (filter_imu_heading.rs).
        adapt_noise: false,
        heading_consistent: false,
        ..FilterConfig::default()
    }
}

/// `J = blockdiag(J_r(ν_θj))` on the θ block, identity on ω, α and b.
fn reset_jacobian(model: &Model, nu: &DVector<f64>) -> DMatrix<f64> {
    let n = nu.len();
    let mut J = DMatrix::identity(n, n);
    for joint in &model.joints {
        if let Some(kind) = joint.kind.factor() {
            let (o, d) = (joint.offset, joint.dof());
            let jr = rjac(kind, &nu.as_slice()[o..o + d]);
            for r in 0..d {
                for c in 0..d {
                    J[(o + r, o + c)] = jr[(r, c)];
                }
            }
        }
    }
    J
}

/// The dense update `ν = K·y`, `P⁺ = J·(P − K·H·P)·Jᵀ` for `H` (rows × n) and diagonal `R`.
fn dense_update(
    model: &Model,
    P: &DMatrix<f64>,
    H: &DMatrix<f64>,
    r: &DVector<f64>,
    y: &DVector<f64>,
) -> (DVector<f64>, DMatrix<f64>) {
    let S = H * P * H.transpose() + DMatrix::from_diagonal(r);
    let K = P * H.transpose() * S.try_inverse().expect("S invertible");
    let nu = &K * y;
    let Pc = P - &K * H * P;
    let J = reset_jacobian(model, &nu);
    (nu.clone(), &J * Pc * J.transpose())
}

/// Compares the filter's state with the reference `(q ⊕ ν, ω + ν_ω, α + ν_α, b + ν_b, P)`.
#[allow(clippy::too_many_arguments)] // the reference state, part by part
fn assert_state(
    f: &Filter,
    model: &Model,
    (q, omega, alpha, bias): (&[Element], &[f64], &[f64], &[f64]),
    nu: &DVector<f64>,
    P: &DMatrix<f64>,
    what: &str,
) {
    let p = model.dof;
    let scale = P.amax();
    let dp = (covariance_of(f) - P).amax() / scale;
    assert!(dp < 1e-9, "{what}: covariance differs by {dp:e} (relative)");
    let mut worst = 0.0f64;
    for (j, joint) in model.joints.iter().enumerate() {
        let d = joint.dof();
        if d == 0 {
            continue;
        }
        let want = q[j].rplus(&nu.as_slice()[joint.offset..joint.offset + d]);
        let mut diff = [0.0; 6];
        f.configuration()[j].rminus(&want, &mut diff[..d]);
        worst = worst.max(diff.iter().fold(0.0, |m: f64, v| m.max(v.abs())));
    }
    for i in 0..p {
        worst = worst.max((f.velocities()[i] - (omega[i] + nu[p + i])).abs());
        worst = worst.max((f.accelerations()[i] - (alpha[i] + nu[2 * p + i])).abs());
    }
    assert_eq!(f.gyro_bias().len(), nu.len() - 3 * p);
    for (i, b) in bias.iter().enumerate() {
        worst = worst.max((f.gyro_bias()[i] - (b + nu[3 * p + i])).abs());
    }
    assert!(worst < 1e-9, "{what}: mean differs by {worst:e}");
    println!("{what}: covariance {dp:.1e} (relative), mean {worst:.1e}");
}

/// The floating base's translation dofs (the 6-dof joint from a root link; in the Euler form
/// the prismatic parts of the one joint expanded into six), if any.
fn base_translation(model: &Model) -> std::ops::Range<usize> {
    let bases: Vec<_> = model
        .joints
        .iter()
        .filter(|j| j.dof() >= 3 && model.links[j.parent].parent_joint.is_none())
        .collect();
    let parts = |i: usize| model.joints.iter().filter(|k| k.lie_joint.0 == i).count();
    let prismatic: Vec<_> = model
        .joints
        .iter()
        .filter(|j| {
            matches!(j.kind, lgekf_core::model::JointKind::Prismatic { .. })
                && parts(j.lie_joint.0) == 6
        })
        .collect();
    match (&bases[..], &prismatic[..]) {
        ([j], _) if j.dof() == 6 => j.offset..j.offset + 3,
        ([], [x, _, _]) if model.representation == lgekf_core::model::Representation::Euler => {
            x.offset..x.offset + 3
        }
        _ => 0..0,
    }
}

/// The mean-reverting base model (eqs. M1–M3 of `singer.rs`) per unit jerk, independently:
/// `F = exp(A·dt)` and Van Loan's `Q = F·[exp(M·dt)]₁₂`, `M = [[−A, e₃e₃ᵀ], [0, Aᵀ]]`.
fn reverting_model(dt: f64) -> (Matrix3<f64>, Matrix3<f64>) {
    let c = config();
    let (bv, ba) = (
        1.0 / c.base_velocity_time_constant,
        1.0 / c.base_accel_time_constant,
    );
    let a = Matrix3::new(0.0, 1.0, 0.0, 0.0, -bv, 1.0, 0.0, 0.0, -ba);
    let mut m = nalgebra::Matrix6::zeros();
    m.fixed_view_mut::<3, 3>(0, 0).copy_from(&(-a));
    m[(2, 5)] = 1.0;
    m.fixed_view_mut::<3, 3>(3, 3).copy_from(&a.transpose());
    let e = (m * dt).exp();
    let f = e.fixed_view::<3, 3>(3, 3).transpose();
    let q = f * e.fixed_view::<3, 3>(0, 3);
    (f, 0.5 * (q + q.transpose()))
}

/// The textbook prediction (eqs. 6–8) with a dense `F` (identity on the biases) and the
/// white-jerk `Q` mapped by `Φ = diag(J_r(Ω), I, I)` at jerk 50 (the floating base's
/// translation with the mean-reverting `F_m`, `Q_m` of [`reverting_model`]), plus the bias
/// random walk `gyro_bias_walk²·dt·I`, the diagonal loaded by `1 + δ` (eq. V2): returns `P⁻` and the mean's change `ν = (Ω, α·dt, 0, 0)`
/// (base translation: `(F_m·(ω, α) − (ω, α))`).
fn dense_predict(
    model: &Model,
    omega0: &[f64],
    alpha0: &[f64],
    P0: &DMatrix<f64>,
    dt: f64,
) -> (DMatrix<f64>, DVector<f64>) {
    let (p, n) = (model.dof, P0.nrows());
    let jerk = 50.0;
    let mut F = DMatrix::identity(n, n);
    let mut Phi = DMatrix::identity(n, n);
    let mut step = DVector::zeros(n);
    let base = base_translation(model);
    let (fm, qm) = reverting_model(dt);
    let white = Matrix3::new(1.0, dt, 0.5 * dt * dt, 0.0, 1.0, dt, 0.0, 0.0, 1.0);
    let fm_of = |i: usize| if base.contains(&i) { fm } else { white };
    for joint in &model.joints {
        let (o, d) = (joint.offset, joint.dof());
        let Some(kind) = joint.kind.factor() else {
            continue;
        };
        let tau: Vec<f64> = (0..d)
            .map(|k| {
                let f = fm_of(o + k);
                omega0[o + k] * f[(0, 1)] + alpha0[o + k] * f[(0, 2)]
            })
            .collect();
        let (ad, jr) = (adj_exp_neg(kind, &tau), rjac(kind, &tau));
        for r in 0..d {
            step[o + r] = tau[r];
            for c in 0..d {
                F[(o + r, o + c)] = ad[(r, c)];
                F[(o + r, p + o + c)] = fm_of(o + c)[(0, 1)] * jr[(r, c)];
                F[(o + r, 2 * p + o + c)] = fm_of(o + c)[(0, 2)] * jr[(r, c)];
                Phi[(o + r, o + c)] = jr[(r, c)];
            }
            let f = fm_of(o + r);
            F[(p + o + r, p + o + r)] = f[(1, 1)];
            F[(p + o + r, 2 * p + o + r)] = f[(1, 2)];
            F[(2 * p + o + r, 2 * p + o + r)] = f[(2, 2)];
        }
    }
    let mut Q = DMatrix::zeros(n, n);
    for i in 0..p {
        let (t, w, a) = (i, p + i, 2 * p + i);
        let qd = |k: i32, c: f64| jerk * dt.powi(k) / c;
        Q[(t, t)] = qd(5, 20.0);
        Q[(t, w)] = qd(4, 8.0);
        Q[(w, t)] = qd(4, 8.0);
        Q[(t, a)] = qd(3, 6.0);
        Q[(a, t)] = qd(3, 6.0);
        Q[(w, w)] = qd(3, 3.0);
        Q[(w, a)] = qd(2, 2.0);
        Q[(a, w)] = qd(2, 2.0);
        Q[(a, a)] = qd(1, 1.0);
        if base.contains(&i) {
            for (r, x) in [t, w, a].into_iter().enumerate() {
                for (c, y) in [t, w, a].into_iter().enumerate() {
                    Q[(x, y)] = jerk * qm[(r, c)];
                }
            }
        }
    }
    for i in 3 * p..n {
        Q[(i, i)] = config().gyro_bias_walk.powi(2) * dt;
    }
    let mut P1 = &F * P0 * F.transpose() + &Phi * Q * Phi.transpose();
    // Eq. V2: the diagonal loading of every prediction.
    for i in 0..n {
        P1[(i, i)] *= 1.0 + lgekf_core::filter::DIAGONAL_LOADING;
    }
    let mut nu = DVector::zeros(n);
    nu.rows_mut(0, p).copy_from(&step.rows(0, p));
    for i in 0..p {
        let f = fm_of(i);
        nu[p + i] = (f[(1, 1)] - 1.0) * omega0[i] + f[(1, 2)] * alpha0[i];
        nu[2 * p + i] = (f[(2, 2)] - 1.0) * alpha0[i];
    }
    (P1, nu)
}

/// The filter's mean `(θ, ω, α, b)`.
fn mean_of(f: &Filter) -> (Vec<Element>, Vec<f64>, Vec<f64>, Vec<f64>) {
    (
        f.configuration().to_vec(),
        f.velocities().as_slice().to_vec(),
        f.accelerations().as_slice().to_vec(),
        f.gyro_bias().to_vec(),
    )
}

/// A mean as the tuple [`assert_state`] takes.
type Mean = (Vec<Element>, Vec<f64>, Vec<f64>, Vec<f64>);
fn parts(m: &Mean) -> (&[Element], &[f64], &[f64], &[f64]) {
    (&m.0, &m.1, &m.2, &m.3)
}

/// The reference checks on `model`, with the gyroscope biases as state (`bias`) or without.
fn check_model(model: Model, label: &str, bias: bool) {
    let model = Arc::new(model);
    let label = &format!("{label}{}", if bias { " +bias" } else { "" });
    let k = model.imus.len();
    assert!(k > 0, "the reference needs IMUs");
    let nb = if bias { 3 * k } else { 0 };
    let (p, n) = (model.dof, 3 * model.dof + nb);
    let (q0, omega0, alpha0, P0) = random_state(&model, n, 11);
    let cfg = FilterConfig {
        estimate_gyro_bias: bias,
        ..config()
    };
    let mut f = Filter::new(model.clone(), cfg).unwrap();
    assert_eq!(f.state_dim(), n);
    f.set_state(&q0, &omega0, &alpha0, Some(&P0)).unwrap();
    let b0: Vec<f64> = (0..nb).map(|i| 0.01 * (i as f64 * 0.7).sin()).collect();
    f.set_gyro_bias(&b0, None).unwrap();

    // Predict: dense F (eq. 8) and the white-jerk Q mapped by Φ = diag(J_r(Ω), I, I).
    let dt = 1.0 / 60.0;
    let (P1, nu) = dense_predict(&model, &omega0, &alpha0, &P0, dt);
    f.predict(dt).unwrap();
    // The mean after predict: θ·Exp(Ω), ω + α·dt, α (ν_α = 0).
    assert_state(
        &f,
        &model,
        (&q0, &omega0, &alpha0, &b0),
        &nu,
        &P1,
        &format!("{label} predict"),
    );

    // Marker update with three occluded markers, measurements off the prediction by ~5 mm.
    let m1 = mean_of(&f);
    let q1 = m1.0.clone();
    let mut data = Data::new(&model);
    forward_kinematics(&model, &mut data, &q1);
    marker_positions(&model, &mut data);
    marker_jacobians(&model, &mut data);
    let m = model.markers.len();
    let mut rng = rng(5);
    let mut z: Vec<f64> = data
        .marker_world
        .iter()
        .flat_map(|v| [v.x, v.y, v.z])
        .collect();
    z.iter_mut()
        .for_each(|v| *v += rng.gen_range(-0.008..0.008));
    let occluded = [1, m / 2, m - 1];
    for &i in &occluded {
        z[3 * i] = f64::NAN;
    }
    let visible: Vec<usize> = (0..m).filter(|i| !occluded.contains(i)).collect();
    let rows = 3 * visible.len();
    let mut H = DMatrix::zeros(rows, n);
    let mut y = DVector::zeros(rows);
    for (v, &i) in visible.iter().enumerate() {
        for e in 0..3 {
            y[3 * v + e] = z[3 * i + e] - data.marker_world[i][e];
            for c in 0..p {
                H[(3 * v + e, c)] = data.marker_jac[(3 * i + e, c)];
            }
        }
    }
    let r = DVector::from_element(rows, config().marker_std.powi(2));
    // Per-marker NIS yᵢᵀ·Sᵢ⁻¹·yᵢ with Sᵢ = Hᵢ·P·Hᵢᵀ + σ²I (what the gate tests).
    let nis_ref: Vec<f64> = (0..visible.len())
        .map(|v| {
            let hv = H.rows(3 * v, 3).into_owned();
            let s = &hv * f.covariance() * hv.transpose()
                + DMatrix::identity(3, 3) * config().marker_std.powi(2);
            let yv = y.rows(3 * v, 3).into_owned();
            (yv.transpose() * s.try_inverse().unwrap() * &yv)[(0, 0)]
        })
        .collect();
    let (nu, P2) = dense_update(&model, f.covariance(), &H, &r, &y);
    assert_eq!(f.update_markers(&z).unwrap(), visible.len());
    for (v, &i) in visible.iter().enumerate() {
        let (got, want) = (f.marker_nis()[i], nis_ref[v]);
        assert!(
            (got - want).abs() <= 1e-9 * want.max(1.0),
            "{label}: NIS of marker {i}: {got} vs {want}"
        );
    }
    assert!(occluded.iter().all(|&i| f.marker_nis()[i].is_nan()));
    assert_state(
        &f,
        &model,
        parts(&m1),
        &nu,
        &P2,
        &format!("{label} marker update"),
    );

    // IMU update (all IMUs), samples off the prediction.
    let m2 = mean_of(&f);
    let (q2, omega2, alpha2, b2) = (&m2.0, &m2.1, &m2.2, &m2.3);
    let g = config().gravity;
    forward_kinematics(&model, &mut data, q2);
    forward_velocities(&model, &mut data, q2, omega2, alpha2);
    imu_predictions(&model, &mut data, &g);
    imu_jacobians(&model, &mut data, &g);
    let mut gyro = vec![0.0; 3 * k];
    let mut accel = vec![0.0; 3 * k];
    let mut y = DVector::zeros(6 * k);
    let mut r = DVector::zeros(6 * k);
    for i in 0..k {
        for e in 0..3 {
            gyro[3 * i + e] = data.gyro[i][e] + rng.gen_range(-0.05..0.05);
            accel[3 * i + e] = data.accel[i][e] + rng.gen_range(-0.5..0.5);
            let b = if bias { b2[3 * i + e] } else { 0.0 };
            y[6 * i + e] = gyro[3 * i + e] - data.gyro[i][e] - b;
            y[6 * i + 3 + e] = accel[3 * i + e] - data.accel[i][e];
            r[6 * i + e] = config().gyro_std.powi(2);
            r[6 * i + 3 + e] = config().accel_std.powi(2);
        }
    }
    // The marker update's covariance reset is still pending: one copy reads (settles) P first,
    // the other runs the IMU update with H̃ = H·J on the un-reset P.
    let mut unsettled = f.clone();
    // H = [imu_jac | I on each IMU's gyroscope rows over its own bias columns].
    let mut H = DMatrix::zeros(6 * k, n);
    H.columns_mut(0, 3 * p).copy_from(&data.imu_jac);
    for c in 0..nb {
        H[(6 * (c / 3) + c % 3, 3 * p + c)] = 1.0;
    }
    let (nu, P3) = dense_update(&model, f.covariance(), &H, &r, &y);
    for (g, what) in [
        (&mut f, "IMU update"),
        (&mut unsettled, "IMU update before the reset"),
    ] {
        assert_eq!(g.update_imu(&gyro, &accel).unwrap(), k);
        assert_state(g, &model, parts(&m2), &nu, &P3, &format!("{label} {what}"));
    }

    // Predict again: the update's covariance reset (eq. 12), still pending, rides on F.
    let m3 = mean_of(&f);
    let (P4, nu) = dense_predict(&model, &m3.1, &m3.2, &P3, dt);
    f.predict(dt).unwrap();
    assert_state(
        &f,
        &model,
        parts(&m3),
        &nu,
        &P4,
        &format!("{label} predict after an update"),
    );
}

#[test]
fn structured_filter_equals_the_dense_textbook_ekf_in_lie_form() {
    let Some(_) = common::shared_or_skip("peers/biorbd/models") else {
        return;
    };
    check_model(fullbody3d().lie_model().unwrap(), "fullbody3d Lie", true);
    check_model(fullbody3d().lie_model().unwrap(), "fullbody3d Lie", false);
}

#[test]
fn structured_filter_equals_the_dense_textbook_ekf_in_euler_form() {
    let Some(_) = common::shared_or_skip("peers/biorbd/models") else {
        return;
    };
    check_model(
        fullbody3d().euler_model().unwrap(),
        "fullbody3d Euler",
        true,
    );
    check_model(
        fullbody3d().euler_model().unwrap(),
        "fullbody3d Euler",
        false,
    );
}
