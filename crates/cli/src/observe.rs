//! `lgekf observability`: the rank test of eq. (24) on a model's marker set at the zero pose and
//! at random poses, naming unobservable joints and markers on joint axes (paper III.C–D); with
//! IMUs, the Lie-derivative test of all sensors at rest and at random moving states, naming the
//! directions the layout cannot see (whole-body heading, joint twists, ...).

use std::collections::BTreeMap;

use lgekf_core::analysis::{
    observability, sensor_observability, ObservabilityOptions, ObservabilityReport,
};
use lgekf_core::lie::{Element, FactorKind, Vec3, SE3, SO3};
use lgekf_core::model::Model;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

use super::models::{describe, load};
use super::{CliResult, ObservabilityArgs};

/// A random configuration: each rotation up to `max_angle` about a random axis, each hinge or
/// slider within ±`max_angle` (rad or m/10), the base anywhere within 1 m.
pub fn random_configuration(m: &Model, rng: &mut StdRng, max_angle: f64) -> Vec<Element> {
    let axis = |rng: &mut StdRng| {
        let v = Vec3::new(
            rng.gen_range(-1.0..1.0),
            rng.gen_range(-1.0..1.0),
            rng.gen_range(-1.0..1.0),
        );
        v.try_normalize(1e-6).unwrap_or_else(Vec3::z)
    };
    m.joints
        .iter()
        .map(|j| match j.kind.factor() {
            Some(FactorKind::SO3) => {
                let a = axis(rng);
                Element::SO3(SO3::exp(&(a * rng.gen_range(-max_angle..=max_angle))))
            }
            Some(FactorKind::SE3) => {
                let a = axis(rng);
                let r = SO3::exp(&(a * rng.gen_range(-3.1..3.1)));
                let t = Vec3::new(
                    rng.gen_range(-1.0..1.0),
                    rng.gen_range(-1.0..1.0),
                    rng.gen_range(0.0..1.5),
                );
                Element::SE3(SE3::new(r, t))
            }
            Some(FactorKind::SO2) => {
                Element::exp(FactorKind::SO2, &[rng.gen_range(-max_angle..=max_angle)])
            }
            Some(FactorKind::R) => Element::exp(
                FactorKind::R,
                &[0.1 * rng.gen_range(-max_angle..=max_angle)],
            ),
            None => Element::R(0.0),
        })
        .collect()
}

fn print_report(what: &str, r: &ObservabilityReport) {
    let smax = r.singular_values.first().copied().unwrap_or(0.0);
    let smin_nonzero = r
        .singular_values
        .get(r.rank.saturating_sub(1))
        .copied()
        .unwrap_or(0.0);
    outln!(
        "{what}: rank {}/{}{}, σ_max {:.3e}, smallest non-zero σ {:.3e} (condition {:.1e})",
        r.rank,
        r.dof,
        if r.is_full_rank() { " (full)" } else { "" },
        smax,
        smin_nonzero,
        smax / smin_nonzero.max(1e-300)
    );
    if !r.unobservable_joints.is_empty() {
        outln!(
            "  unobservable joints: {}",
            r.unobservable_joints.join(", ")
        );
    }
    for (m, j) in &r.markers_on_axes {
        outln!("  marker {m} lies on the axis of joint {j} (III.D)");
    }
}

/// The directions the layout cannot see, from every sensor by Lie derivatives
/// ([`sensor_observability`]), as a sentence.
fn print_sensor_report(what: &str, r: &ObservabilityReport) {
    outln!(
        "{what}: rank {}/{} over the positions, {}/{} over the whole state",
        r.rank,
        r.dof,
        r.state_rank,
        r.state_dim
    );
    if r.directions.is_empty() {
        outln!("  every direction observable");
    } else {
        let d: Vec<&str> = r
            .directions
            .iter()
            .map(|d| d.description.as_str())
            .collect();
        outln!("  cannot see: {}", d.join("; "));
    }
}

/// Random joint rates (rad/s, m/s, within ±1) and accelerations (within ±2).
fn random_rates(m: &Model, rng: &mut StdRng) -> (Vec<f64>, Vec<f64>) {
    let omega = (0..m.dof).map(|_| rng.gen_range(-1.0..1.0)).collect();
    let alpha = (0..m.dof).map(|_| rng.gen_range(-2.0..2.0)).collect();
    (omega, alpha)
}

/// The IMU part of the command: all sensors at rest at the zero pose, then at up to 20 random
/// moving states.
fn run_imus(a: &ObservabilityArgs, m: &Model) {
    let opts = ObservabilityOptions::default();
    let z = vec![0.0; m.dof];
    let what = if m.markers.is_empty() {
        format!("{} IMUs", m.imus.len())
    } else {
        format!("{} IMUs + {} markers", m.imus.len(), m.markers.len())
    };
    outln!("{what}, Lie derivatives of gyroscope, accelerometer and marker measurements:");
    let rest = sensor_observability(m, &m.zero_configuration(), &z, &z, None, None, &opts);
    print_sensor_report("zero pose at rest", &rest);
    let count = a.random.min(20);
    if count == 0 {
        return;
    }
    let mut rng = StdRng::seed_from_u64(a.seed.wrapping_add(1));
    let max_angle = a.max_angle_deg.to_radians();
    let mut hidden: BTreeMap<String, usize> = BTreeMap::new();
    let mut min_rank = usize::MAX;
    for _ in 0..count {
        let q = random_configuration(m, &mut rng, max_angle);
        let (w, al) = random_rates(m, &mut rng);
        let r = sensor_observability(m, &q, &w, &al, None, None, &opts);
        min_rank = min_rank.min(r.rank);
        for d in r.directions {
            *hidden.entry(d.description).or_default() += 1;
        }
    }
    outln!(
        "{count} random moving states (rates within ±1, accelerations within ±2): lowest rank {min_rank}/{}",
        m.dof
    );
    for (d, c) in &hidden {
        outln!("  cannot see {d} at {c} of {count} states");
    }
}

/// The warning of `lgekf track` when its sensors (the markers found in the recording, the IMUs in
/// the IMU file) cannot see some direction at rest at the zero pose; `None` when they see all.
pub fn unobservable_warning(m: &Model, markers: &[bool], imus: &[bool]) -> Option<String> {
    let z = vec![0.0; m.dof];
    let opts = ObservabilityOptions::default();
    let q = m.zero_configuration();
    let r = sensor_observability(m, &q, &z, &z, Some(markers), Some(imus), &opts);
    if r.directions.is_empty() {
        return None;
    }
    let d: Vec<&str> = r
        .directions
        .iter()
        .map(|d| d.description.as_str())
        .collect();
    Some(format!(
        "warning: at rest these sensors cannot see (rank {}/{}, `lgekf observability`): {}",
        r.rank,
        r.dof,
        d.join("; ")
    ))
}

pub fn run(a: &ObservabilityArgs) -> CliResult<()> {
    let loaded = load(&a.model)?;
    let m = &loaded.model;
    outln!("model: {} — {}", loaded.source, describe(m));
    if m.markers.is_empty() && m.imus.is_empty() {
        return Err(
            "the model has no markers and no IMUs: give a sensor layout with --layout".into(),
        );
    }
    if m.markers.is_empty() {
        run_imus(a, m);
        return Ok(());
    }
    if !m.imus.is_empty() {
        outln!("{} markers alone, positions (eq. 24):", m.markers.len());
    }
    let zero = observability(m, &m.zero_configuration(), None);
    print_report("zero pose", &zero);
    // Which links carry no marker: their joints are seen only through their children.
    let bare: Vec<&str> = (1..m.links.len())
        .filter(|&l| !m.markers.iter().any(|mk| mk.link == l))
        .map(|l| m.links[l].name.as_str())
        .collect();
    if !bare.is_empty() {
        outln!("  links without markers: {}", bare.join(", "));
    }
    if a.random > 0 {
        let mut rng = StdRng::seed_from_u64(a.seed);
        let max_angle = a.max_angle_deg.to_radians();
        let mut full = 0;
        let mut min_rank = usize::MAX;
        let mut worst_cond: f64 = 0.0;
        let mut unobs: BTreeMap<String, usize> = BTreeMap::new();
        let mut on_axes: BTreeMap<(String, String), usize> = BTreeMap::new();
        for _ in 0..a.random {
            let q = random_configuration(m, &mut rng, max_angle);
            let r = observability(m, &q, None);
            if r.is_full_rank() {
                full += 1;
                let smax = r.singular_values.first().copied().unwrap_or(0.0);
                let smin = r.singular_values.last().copied().unwrap_or(0.0);
                worst_cond = worst_cond.max(smax / smin.max(1e-300));
            }
            min_rank = min_rank.min(r.rank);
            for j in r.unobservable_joints {
                *unobs.entry(j).or_default() += 1;
            }
            for p in r.markers_on_axes {
                *on_axes.entry(p).or_default() += 1;
            }
        }
        let cond = if full > 0 {
            format!(", worst condition among full-rank poses {worst_cond:.1e}")
        } else {
            String::new()
        };
        outln!(
            "{} random poses (rotations up to {}°): {full} full rank, lowest rank {min_rank}/{}{cond}",
            a.random, a.max_angle_deg, m.dof
        );
        for (j, c) in &unobs {
            outln!("  {j} unobservable at {c} of {} poses", a.random);
        }
        for ((mk, j), c) in &on_axes {
            outln!("  marker {mk} on the axis of {j} at {c} poses");
        }
    }
    if !m.imus.is_empty() {
        run_imus(a, m);
    }
    Ok(())
}
