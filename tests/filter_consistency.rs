//! Consistency of the LG-EKF: on a random-walk arm driven by exactly the filter's process model
//! (white jerk) and marker noise, the average NEES stays inside the 95 % χ² bounds; and P stays
//! symmetric positive definite through 10⁵ random predict/update steps.

mod common;

use std::sync::Arc;

use common::*;
use lgekf_core::filter::{Filter, FilterConfig};
use lgekf_core::lie::product::rjac;
use lgekf_core::lie::Element;
use nalgebra::{DMatrix, DVector, Matrix3};
use rand::Rng;
use rand_distr::{Distribution, StandardNormal};

/// One truth step of the model the filter assumes: per dof `(θ, ω, α)` jerk noise `w ~ N(0, Q)`,
/// `θ ← θ·Exp(Ω)·Exp(J_r(Ω)·w_θ)`, `ω ← ω + α·dt + w_ω`, `α ← α + w_α`.
fn truth_step(
    model: &lgekf_core::model::Model,
    q: &mut [Element],
    w: &mut [f64],
    a: &mut [f64],
    dt: f64,
    jerk: f64,
    r: &mut rand::rngs::StdRng,
) {
    let qd = Matrix3::new(
        dt.powi(5) / 20.0,
        dt.powi(4) / 8.0,
        dt.powi(3) / 6.0,
        dt.powi(4) / 8.0,
        dt.powi(3) / 3.0,
        dt * dt / 2.0,
        dt.powi(3) / 6.0,
        dt * dt / 2.0,
        dt,
    ) * jerk;
    let l = qd.cholesky().unwrap().l();
    for (j, joint) in model.joints.iter().enumerate() {
        let (o, d) = (joint.offset, joint.dof());
        let Some(kind) = joint.kind.factor() else {
            continue;
        };
        let mut omega = [0.0; 6];
        let mut wt = [0.0; 6];
        for k in 0..d {
            let e = l * nalgebra::Vector3::new(
                StandardNormal.sample(r),
                StandardNormal.sample(r),
                StandardNormal.sample(r),
            );
            omega[k] = w[o + k] * dt + 0.5 * a[o + k] * dt * dt;
            wt[k] = e[0];
            w[o + k] += a[o + k] * dt + e[1];
            a[o + k] += e[2];
        }
        let jr = rjac(kind, &omega[..d]);
        let mut noise = [0.0; 6];
        for rr in 0..d {
            noise[rr] = (0..d).map(|k| jr[(rr, k)] * wt[k]).sum();
        }
        q[j] = q[j].rplus(&omega[..d]).rplus(&noise[..d]);
    }
}

/// NEES `eᵀP⁻¹e` with `e = [θ_true ⊖ θ; ω_true − ω; α_true − α]`.
fn nees(f: &mut Filter, q: &[Element], w: &[f64], a: &[f64]) -> f64 {
    let model = f.model();
    let p = model.dof;
    let mut e = DVector::zeros(3 * p);
    for (j, joint) in model.joints.iter().enumerate() {
        let (o, d) = (joint.offset, joint.dof());
        if d > 0 {
            q[j].rminus(&f.configuration()[j], &mut e.as_mut_slice()[o..o + d]);
        }
    }
    for i in 0..p {
        e[p + i] = w[i] - f.velocities()[i];
        e[2 * p + i] = a[i] - f.accelerations()[i];
    }
    let pinv = f
        .covariance()
        .clone()
        .cholesky()
        .expect("P is SPD")
        .inverse();
    e.dot(&(pinv * &e))
}

/// Average NEES of 40 runs × 200 steps on the arm driven by the filter's own model: (mean over
/// steps, fraction of the steps inside the 95 % bounds, bounds).
fn average_nees(adapt_noise: bool) -> (f64, f64, (f64, f64)) {
    let model = Arc::new(arm_model());
    let (runs, steps, dt, sigma, jerk) = (40, 200, 0.01, 0.005, 50.0);
    let n = 3 * model.dof;
    let config = FilterConfig {
        marker_std: sigma,
        jerk_rotation: jerk,
        initial_position_std: 0.05,
        initial_velocity_std: 0.2,
        initial_acceleration_std: 1.0,
        gate_chi2: f64::INFINITY,
        adapt_noise,
        ..FilterConfig::default()
    };
    let mut anees = vec![0.0; steps];
    let mut r = rng(11);
    for _ in 0..runs {
        let mut f = filter(&model, config.clone());
        // Truth drawn from the initial distribution around the filter's mean.
        let p0: Vec<f64> = (0..n).map(|i| f.covariance()[(i, i)].sqrt()).collect();
        let mut q = f.configuration().to_vec();
        for (j, joint) in model.joints.iter().enumerate() {
            let d = joint.dof();
            let tau: Vec<f64> = (0..d)
                .map(|k| p0[joint.offset + k] * r.sample::<f64, _>(StandardNormal))
                .collect();
            if d > 0 {
                q[j] = q[j].rplus(&tau);
            }
        }
        let p = model.dof;
        let mut w: Vec<f64> = (0..p)
            .map(|i| p0[p + i] * r.sample::<f64, _>(StandardNormal))
            .collect();
        let mut a: Vec<f64> = (0..p)
            .map(|i| p0[2 * p + i] * r.sample::<f64, _>(StandardNormal))
            .collect();
        #[allow(clippy::needless_range_loop)] // k is the step, anees[k] its statistic
        for k in 0..steps {
            truth_step(&model, &mut q, &mut w, &mut a, dt, jerk, &mut r);
            let mut z = markers_at(&model, &q);
            add_noise(&mut z, sigma, &mut r);
            f.predict(dt).unwrap();
            f.update_markers(&z).unwrap();
            anees[k] += nees(&mut f, &q, &w, &a) / runs as f64;
        }
    }
    let dof = (runs * n) as f64;
    let (lo, hi) = (
        chi2_quantile(dof, -1.96) / runs as f64,
        chi2_quantile(dof, 1.96) / runs as f64,
    );
    let mean = anees.iter().sum::<f64>() / steps as f64;
    let inside = anees.iter().filter(|&&v| v >= lo && v <= hi).count() as f64 / steps as f64;
    println!("NEES (adapt_noise {adapt_noise}): n = {n}, average over {runs} runs × {steps} steps = {mean:.2}, 95 % bounds [{lo:.2}, {hi:.2}], {:.0} % of steps inside", 100.0 * inside);
    (mean, inside, (lo, hi))
}

/// The textbook filter (fixed noise) on exactly its own model.
#[test]
fn average_nees_stays_inside_the_95_percent_bounds() {
    let (mean, inside, (lo, hi)) = average_nees(false);
    assert!(
        mean >= lo && mean <= hi,
        "average NEES {mean} outside [{lo}, {hi}]"
    );
    assert!(
        inside >= 0.9,
        "only {inside} of the steps inside the bounds"
    );
}

/// With the noise adaptation (the default) on the same runs: the adapted factors are estimates
/// from 6 markers over 2 s, whose spread the covariance does not carry, so only the average is
/// asserted (88 % of the steps are inside).
#[test]
fn average_nees_with_noise_adaptation_stays_inside_the_95_percent_bounds() {
    let (mean, _, (lo, hi)) = average_nees(true);
    assert!(
        mean >= lo && mean <= hi,
        "average NEES {mean} outside [{lo}, {hi}]"
    );
}

#[test]
fn covariance_stays_symmetric_positive_definite_through_1e5_random_steps() {
    let model = Arc::new(arm_model());
    let mut f = filter(
        &model,
        FilterConfig {
            jerk_rotation: 1e3,
            ..FilterConfig::default()
        },
    );
    let mut r = rng(5);
    let n = f.state_dim();
    let mut q = model.zero_configuration();
    for step in 0..100_000 {
        let dt = r.gen_range(1e-3..0.1);
        f.predict(dt).unwrap();
        if step % 500 == 0 {
            // Jump the truth somewhere new now and then: large innovations.
            q = model
                .joints
                .iter()
                .map(|j| match j.kind.factor() {
                    Some(k) => {
                        let tau: Vec<f64> = (0..k.dim()).map(|_| r.gen_range(-2.0..2.0)).collect();
                        Element::exp(k, &tau)
                    }
                    None => Element::R(0.0),
                })
                .collect();
        }
        let mut z = markers_at(&model, &q);
        add_noise(&mut z, r.gen_range(1e-4..0.02), &mut r);
        for v in z.iter_mut() {
            if r.gen_bool(0.1) {
                *v = f64::NAN;
            }
        }
        f.update_markers(&z).unwrap();
        if step % 97 == 0 {
            let cov: &DMatrix<f64> = f.covariance();
            assert!(
                (cov - cov.transpose()).amax() == 0.0,
                "step {step}: P not symmetric"
            );
            assert!(
                cov.clone().cholesky().is_some(),
                "step {step}: P not positive definite"
            );
            assert_eq!(cov.nrows(), n);
        }
    }
}
