//! Calibration of a *generic* OpenSim model from its static trial (issue 19): gait2392 with the
//! Scale marker set, calibrated on `subject01_static.trc`, against OpenSim's own scaled model of
//! the same subject (`subject01_simbody.osim`, from ScaleTool): the thigh (the knee's coupled
//! translation), shank (the ankle's placement) and pelvis (the distance between the hip centres)
//! lengths; and the Hamner full-body model on its static and running trials against
//! `subject02_scaled.osim`.

mod common;

use lgekf_core::calibrate::{calibrate_trials, CalibrationOptions};
use lgekf_core::model::Model;

/// The joints whose segments are compared (the same names in both OpenSim models); the hips as
/// the distance between the two hip centres (the pelvis width: independent of where the pelvis
/// frame's origin sits, a gauge of the problem that no marker pins).
const LOWER_LIMB: [&str; 5] = [
    "hips",
    "knee_angle_r",
    "knee_angle_l",
    "ankle_angle_r",
    "ankle_angle_l",
];

/// The length of the segment ending at joint `name`: its placement, or for a joint with a coupled
/// translation (the knee) that translation at the zero angle.
fn length(m: &Model, name: &str) -> f64 {
    if name == "hips" {
        let at = |n: &str| m.joints[m.joint_index(n).unwrap()].origin.t;
        return (at("hip_r") - at("hip_l")).norm();
    }
    let j = &m.joints[m
        .joint_index(name)
        .unwrap_or_else(|| panic!("no joint {name}"))];
    let coupled = j.coupling.as_ref().map_or(0.0, |c| c.eval(0.0).0.norm());
    j.origin.t.norm().max(coupled)
}

/// Calibrates the generic model on the static trial (and a motion trial's frames) and compares
/// five segment lengths with OpenSim's scaled model; returns the relative difference of the
/// hips and the worst one of the thighs and shanks.
fn compare(
    dir: &std::path::Path,
    generic: &str,
    marker_set: Option<&str>,
    stat: &str,
    motion: Option<&str>,
    scaled: &str,
) -> (f64, f64) {
    let mut osim = lgekf_io::read_osim(dir.join(generic)).unwrap();
    if let Some(set) = marker_set {
        osim = osim
            .with_marker_set(&lgekf_io::read_marker_set(dir.join(set)).unwrap())
            .unwrap();
    }
    let generic = osim.model;
    let scaled = lgekf_io::read_osim(dir.join(scaled)).unwrap().model;
    let names: Vec<&str> = generic.markers.iter().map(|m| m.name.as_str()).collect();
    let trials: Vec<Vec<Vec<f64>>> = std::iter::once(stat)
        .chain(motion)
        .map(|file| {
            let mut trc = lgekf_io::read_trc(dir.join(file)).unwrap();
            trc.occlude_exact_zeros();
            let traj = trc.select(&names);
            (0..traj.frames).map(|k| traj.frame(k).to_vec()).collect()
        })
        .collect();
    let trials: Vec<&[Vec<f64>]> = trials.iter().map(Vec::as_slice).collect();
    // `lgekf calibrate`'s defaults for an `.osim` model: eq. K1 at 2°, eq. K2 at 10 mm.
    let options = CalibrationOptions {
        cluster_rotation_prior: 2f64.to_radians(),
        ..CalibrationOptions::default()
    };
    let c = calibrate_trials(&generic, &trials, &options).unwrap();
    println!(
        "hip centres off the pelvis regression (eq. K2): {:?}",
        c.hip_prior
    );
    assert_eq!(
        c.hip_prior.len(),
        2,
        "eq. K2 found no pelvis (ASIS + sacrum)"
    );
    println!(
        "{stat}: residual {:.1} → {:.1} mm",
        c.mean_before * 1e3,
        c.mean_after * 1e3
    );
    assert!(c.mean_after < 0.01, "fit {} m", c.mean_after);
    let (mut hips, mut worst) = (0.0, 0.0f64);
    for joint in LOWER_LIMB {
        let (g, ours, theirs) = (
            length(&generic, joint),
            length(&c.model, joint),
            length(&scaled, joint),
        );
        println!(
            "  {joint}: generic {g:.4} m ({:+.1} %), calibrated {ours:.4} m ({:+.1} %), OpenSim scaled {theirs:.4} m",
            100.0 * (g - theirs) / theirs,
            100.0 * (ours - theirs) / theirs
        );
        let off = (ours - theirs).abs() / theirs;
        if joint == "hips" {
            hips = off;
        } else {
            worst = worst.max(off);
        }
    }
    (hips, worst)
}

#[test]
fn generic_gait2392_calibrated_from_the_static_trial_matches_opensims_scaled_model() {
    let Some(dir) = common::shared_or_skip("data/opensim_gait2392_walk") else {
        return;
    };
    let (hips, worst) = compare(
        &dir,
        "gait2392_thelen2003muscle.osim",
        Some("gait2392_Scale_MarkerSet.xml"),
        "subject01_static.trc",
        None,
        "subject01_simbody.osim",
    );
    // Measured (K1 2°, K2 10 mm): thighs +4.8 / +1.6 %, shanks +1.2 / −1.0 %, hips +14.8 %.
    // Harrington's regression itself puts the hips 9.8 % wider apart than
    // OpenSim's scaled model (which scales the generic ones): issue 19's 5 % holds for thighs
    // and shanks, not the pelvis width.
    assert!(
        worst <= 0.05,
        "a thigh or shank is {:.1} % off OpenSim's",
        100.0 * worst
    );
    assert!(
        hips <= 0.18,
        "hip centres {:.1} % off OpenSim's",
        100.0 * hips
    );
}

#[test]
fn generic_hamner_calibrated_from_the_static_and_running_trials_against_opensims_scaled_model() {
    let Some(dir) = common::shared_or_skip("data/opensim_hamner_run") else {
        return;
    };
    let (hips, worst) = compare(
        &dir,
        "FullBodyModel_Hamner2010_v2_0.osim",
        None,
        "subject02_static.trc",
        Some("subject02_running.trc"),
        "subject02_scaled.osim",
    );
    // Measured (K1 2°, K2 10 mm; 20 frames of the running trial joining 20 of the static one):
    // thighs +4.2 / +2.3 %, shanks −3.7 / −4.7 %, hips +13.1 % (Harrington's
    // regression itself +9.9 %): issue 19's 5 % holds for thighs and
    // shanks, not the pelvis width.
    assert!(
        worst <= 0.05,
        "a thigh or shank is {:.1} % off OpenSim's",
        100.0 * worst
    );
    assert!(
        hips <= 0.14,
        "hip centres {:.1} % off OpenSim's",
        100.0 * hips
    );
}
