//! `initialize_from_markers` on every 62-dof CMU ASF/AMC sequence of ../shared/data (kicks
//! 10_01–03, dance pirouette and charleston, walk 02_01): every 20th frame, the CMU 41 markers
//! with 1 mm noise for 3 seeds, `marker_std = 1 mm`. Every start must explain the TRUE markers
//! within 1.5 σ RMS (the global minimum gives ≈ 1.1 σ: 48 observed dofs over 41 markers); before
//! the aligned branch build and the χ²-accepted rebuild, 48 of 492 starts ended up to 18 mm off with
//! a humerus, femur, foot or clavicle turned 145–175°. Plus the flipped-limb regression: a
//! re-initialisation started from both humeri turned 155° (the kind of minimum
//! `initialize_from_markers` used to stop in on a held-out dance, 10.7 mm; Levenberg–Marquardt
//! from this start alone ends at 9.1 and 12.3 mm RMS on these two dances) finds the pose.
//!
//! CMU data: data obtained from mocap.cs.cmu.edu, created with funding from NSF EIA-0196217.

mod common;

use std::sync::Arc;
use std::time::Instant;

use common::cmu_sequence;
use lgekf_core::filter::{Filter, FilterConfig};
use lgekf_core::lie::{Element, Vec3, SO3};
use lgekf_core::model::Model;
use lgekf_experiments::cmu::{simulate_markers, SEQUENCES};

const DATA: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/data/cmu_asf_amc");
const SIGMA: f64 = 0.001;

fn config() -> FilterConfig {
    FilterConfig {
        marker_std: SIGMA,
        ..FilterConfig::default()
    }
}

/// RMS over markers of the 3-D distance between two marker frames (m).
fn rms(a: &[f64], b: &[f64]) -> f64 {
    let s: f64 = a.iter().zip(b).map(|(x, y)| (x - y).powi(2)).sum();
    (s / (a.len() / 3) as f64).sqrt()
}

/// The filter's configuration, as marker positions.
fn markers_of(f: &Filter) -> Vec<f64> {
    common::markers_at(f.model(), f.configuration())
}

#[test]
fn every_cmu_skeleton_starts_within_one_and_a_half_sigma() {
    let Some(_) = common::shared_or_skip("data/cmu_asf_amc") else {
        return;
    };
    let (mut total, mut failures, mut slowest) = (0, Vec::new(), 0.0f64);
    for (_, asf, amc) in SEQUENCES {
        let (motion, lie) = cmu_sequence(&format!("{DATA}/{asf}"), &format!("{DATA}/{amc}"));
        let frames: Vec<usize> = (0..motion.frames).step_by(20).collect();
        let truth: Vec<_> = frames
            .iter()
            .map(|&k| motion.configuration(&lie, k).unwrap())
            .collect();
        let mut worst = 0.0f64;
        for seed in 0..3 {
            let (t, z) = simulate_markers(&lie, &truth, SIGMA, seed).unwrap();
            for (i, (t, z)) in t.iter().zip(&z).enumerate() {
                let mut f = Filter::new(lie.clone(), config()).unwrap();
                let start = Instant::now();
                let report = f.initialize_from_markers(z).unwrap();
                slowest = slowest.max(start.elapsed().as_secs_f64());
                let e = rms(&markers_of(&f), t);
                worst = worst.max(e);
                total += 1;
                // The fit to the noisy markers is at most the true pose's (it is the minimum).
                assert!(report.rms <= rms(z, t) + 1e-9, "{amc} frame {}", frames[i]);
                if e > 1.5 * SIGMA {
                    failures.push(format!(
                        "{amc} frame {} seed {seed}: {:.2} mm",
                        frames[i],
                        1e3 * e
                    ));
                }
            }
        }
        println!(
            "{amc}: worst start {:.2} mm from the true markers",
            1e3 * worst
        );
    }
    println!(
        "{total} starts, slowest {:.1} ms ({} build)",
        1e3 * slowest,
        if cfg!(debug_assertions) {
            "debug"
        } else {
            "optimised"
        }
    );
    assert!(failures.is_empty(), "above 1.5 σ: {failures:#?}");
}

/// `q` with both humeri turned by 155° about the x axis of their moving frame.
fn flipped_humeri(lie: &Model, q: &[Element]) -> Vec<Element> {
    let mut out = q.to_vec();
    for name in ["lhumerus", "rhumerus"] {
        let j = lie.joint_index(name).expect("a CMU humerus");
        let Element::SO3(r) = q[j] else {
            panic!("{name} is not spherical")
        };
        out[j] = Element::SO3(r.compose(&SO3::exp(&Vec3::new(155f64.to_radians(), 0.0, 0.0))));
    }
    out
}

#[test]
fn a_start_with_both_humeri_turned_155_degrees_comes_back() {
    let Some(_) = common::shared_or_skip("data/cmu_asf_amc") else {
        return;
    };
    for (_, asf, amc) in [SEQUENCES[3], SEQUENCES[4]] {
        let (motion, lie): (_, Arc<Model>) =
            cmu_sequence(&format!("{DATA}/{asf}"), &format!("{DATA}/{amc}"));
        let k = motion.frames / 2;
        let truth = vec![motion.configuration(&lie, k).unwrap()];
        let (t, z) = simulate_markers(&lie, &truth, SIGMA, 7).unwrap();
        let flipped = flipped_humeri(&lie, &truth[0]);
        let off = rms(&common::markers_at(&lie, &flipped), &t[0]);
        assert!(off > 0.05, "the flip moves the arms: {off} m");
        // Track the flipped pose (so that it is the last pose that tracked), lose every marker
        // for 1 s, then see the true pose: the re-initialisation starts from the flipped arms.
        let mut f = Filter::new(lie.clone(), config()).unwrap();
        let zeros = vec![0.0; lie.dof];
        f.set_state(&flipped, &zeros, &zeros, None).unwrap();
        f.update_markers(&common::markers_at(&lie, &flipped))
            .unwrap();
        let nan = vec![f64::NAN; z[0].len()];
        for _ in 0..120 {
            f.predict(1.0 / 120.0).unwrap();
            f.update_markers(&nan).unwrap();
        }
        f.predict(1.0 / 120.0).unwrap();
        f.update_markers(&z[0]).unwrap();
        assert!(f.reinitialized(), "{amc}: the return re-initialises");
        let e = rms(&markers_of(&f), &t[0]);
        println!(
            "{amc} frame {k}: start {:.1} mm off, re-initialised to {:.2} mm",
            1e3 * off,
            1e3 * e
        );
        assert!(
            e <= 1.5 * SIGMA,
            "{amc}: {:.2} mm from the true markers",
            1e3 * e
        );
        // The first-frame solve of the same markers agrees.
        let mut g = Filter::new(lie.clone(), config()).unwrap();
        g.initialize_from_markers(&z[0]).unwrap();
        assert!(rms(&markers_of(&g), &t[0]) <= 1.5 * SIGMA);
    }
}
