//! `lgekf observability`: the rank test of eq. (24) on a model's marker set at the zero pose and
//! at random poses, naming unobservable joints and markers on joint axes (paper III.C–D).

use std::collections::BTreeMap;

use lgekf_core::analysis::{observability, ObservabilityReport};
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

pub fn run(a: &ObservabilityArgs) -> CliResult<()> {
    let loaded = load(&a.model)?;
    let m = &loaded.model;
    outln!("model: {} — {}", loaded.source, describe(m));
    if m.markers.is_empty() {
        return Err("the model has no markers: give a sensor layout with --layout".into());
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
    Ok(())
}
