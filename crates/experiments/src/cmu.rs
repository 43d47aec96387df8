//! The paper's full-body experiment (V.A, Tables I–IV) on motion with an exact ground truth:
//! a skeleton driven by a known joint trajectory (e.g. a CMU ASF skeleton with its AMC motion),
//! virtual markers on it with Gaussian noise, the LG-EKF and the Euler-angle EKF run at the
//! capture rate and at every n-th frame, and the errors the paper reports.
//!
//! This module knows nothing about files: the caller reads the skeleton and the motion (see
//! `src/bin/cmu_experiment.rs`, which uses [`lgekf_io`]) and hands over the two forms of the
//! model and the true configurations.
//!
//! # Protocol ([`run_sequence`])
//!
//! - **Truth.** `truth[k]` is the Lie-form configuration at frame `k` of the capture rate; the
//!   true marker positions come from forward kinematics of the Lie model. Markers get
//!   N(0, σ²) noise per coordinate from a seeded generator, once at the capture rate; a lower
//!   rate keeps every n-th frame of the same noisy recording (frame 0 included).
//! - **Filter settings** ([`experiment_filter_config`]): [`FilterConfig::default`] except
//!   `marker_std = max(σ_noise, 1 mm)` (the known noise level, floored at 1 mm because no real
//!   marker is better than that), the library's default outlier handling (the χ² gate with its
//!   post-fit test, `crates/core/src/filter/outlier.rs`, which uses a limb the filter lags),
//!   no automatic re-initialisation (`auto_reinit = false`: Table I measures when the filter
//!   itself diverges, which a re-initialisation would hide) and a prior on the joints no marker
//!   sees ([`prior_joints`]). The same settings at every rate and for both filters. `--no-gate`
//!   in the example switches the outlier handling off (`gate_chi2 = ∞`, the paper's eqs. 9–12).
//! - **Unobserved joints** ([`prior_joints`]): the rank test ([`observability`], eq. 24) at the
//!   first true pose names the joints the null space touches. Of those, the ones whose own link
//!   carries no marker get the white-jerk intensity [`PRIOR_JERK`] (a prior "this joint moves
//!   little"): on a CMU skeleton with the CMU 41 markers these are the toes, fingers, thumbs and
//!   the inner spine and neck bones (lowerback, upperback, lowerneck, upperneck), while the
//!   thorax and head, which carry markers, keep the default and take the motion the markers see.
//!   No marker depends on the toes, fingers and thumbs at all, so for them the prior changes
//!   nothing but the covariance; for the three-bone spine and neck it keeps the 3-dimensional null
//!   space of each from wandering freely (its covariance would grow like `q·t⁵`), which the marker
//!   update otherwise couples into the observed directions as the null space turns with the pose
//!   (without the prior both filters track worse and diverge at higher rates; the comparison of
//!   the two keeps its direction, see the README). The compared joints are the 3-dof joints the
//!   null space does not touch ([`observable_rotation_joints`]).
//! - **Start.** Both filters start from the same state: the true configuration of frame 0 (the
//!   Euler filter gets it through [`Model::configuration_to_euler`]), the true velocity over the
//!   first capture interval in each form's own coordinates (`(q₁ ⊖ q₀)·rate`: the body twist of
//!   each joint for the LG-EKF, the angle and translation rates for the Euler EKF, its frame-1
//!   angles taken on the branch nearest frame 0's), zero acceleration, and the configuration's
//!   initial diagonal covariance (`initial_*_std`). Starting at rest would make a low rate fail in
//!   its first frames on a sequence that starts mid-motion (the pirouette spins from frame 0),
//!   which measures the start, not the tracking. Not [`Filter::initialize_from_markers`]: on
//!   these skeletons its Levenberg–Marquardt from the zero pose ends in a local minimum on many real frames (e.g. the
//!   left humerus turned 180° on frame 0 of CMU 02_01, 9 mm RMS), which neither filter can leave
//!   and which has nothing to do with the representation. Then every frame (frame 0 included) is
//!   `predict(dt)` (not before frame 0) and `update_markers(z)`.
//! - **Errors** (after each update): marker error = distance between the filter's predicted
//!   markers and the *true* (noise-free) ones, in mm; D_F (eq. 33) of every observable 3-dof joint
//!   (spherical joints and the floating root's rotation that the rank test does not touch), from
//!   [`Filter::joint_rotations`] of both forms against the truth.
//! - **Marker groups** ([`MarkerGroup`], the paper's Table II): arms, legs, torso, head, end
//!   effectors (hands and feet), all; disjoint.
//! - **Gimbal-lock regions** ([`gimbal_lock_frames`], Tables III–IV): frames where the true
//!   second Euler angle of a joint, in the order of the Euler model's decomposition (the ASF `dof`
//!   order for a CMU skeleton), is within [`GIMBAL_MARGIN_DEG`] of ±90°. Inside a region the errors
//!   are the D_F of that joint and the error of the markers it moves (every marker whose link
//!   lies below the joint).
//! - **Divergence** ([`divergence_onset`], Table I): a run has diverged when its per-frame marker
//!   MAE stays above twice the same filter's mean MAE at the capture rate from some frame to the
//!   end, for at least [`DIVERGENCE_MIN_TAIL_S`] (a filter error also counts). The lowest rate
//!   before divergence is the lowest rate such that neither it nor any higher rate diverged.

use std::sync::Arc;
use std::time::Instant;

use rand::rngs::StdRng;
use rand::SeedableRng;
use rand_distr::{Distribution, Normal};

use lgekf_core::analysis::{frobenius_rotation_error, observability};
use lgekf_core::filter::{Filter, FilterConfig};
use lgekf_core::kinematics::{forward_kinematics, marker_positions, Data};
use lgekf_core::lie::{Element, Mat3};
use lgekf_core::model::{JointKind, Model, Representation};

/// `(name, ASF skeleton, AMC motion)` of the experiment's six sequences, relative to
/// `../shared/data/cmu_asf_amc` (the order fixes each run's noise seed, 1 + index).
pub const SEQUENCES: [(&str, &str, &str); 6] = [
    (
        "10_01 kick",
        "terryum_athletic/10.asf",
        "terryum_athletic/10_01.amc",
    ),
    (
        "10_02 kick",
        "terryum_athletic/10.asf",
        "terryum_athletic/10_02.amc",
    ),
    (
        "10_03 kick",
        "terryum_athletic/10.asf",
        "terryum_athletic/10_03.amc",
    ),
    (
        "pirouette",
        "gsimchoni_mocap/pirouette.asf",
        "gsimchoni_mocap/pirouette.amc",
    ),
    (
        "charleston1",
        "gsimchoni_mocap/charleston.asf",
        "gsimchoni_mocap/charleston1.amc",
    ),
    (
        "02_01 walk",
        "taiyoshoe_motioncapturepy/02.asf",
        "taiyoshoe_motioncapturepy/02_01.amc",
    ),
];

/// Half-width of a gimbal-lock region around ±90° of the second Euler angle (degrees; paper
/// Tables III–IV).
pub const GIMBAL_MARGIN_DEG: f64 = 9.0;

/// Frame steps of the experiment: 120 Hz capture kept whole and resampled to 60, 40, 30, 20 and
/// 15 Hz (every n-th frame).
pub const RATE_STEPS: [usize; 6] = [1, 2, 3, 4, 6, 8];

/// Minimum duration of a divergence tail (s), so that the last frames of a sequence alone never
/// count as a divergence.
pub const DIVERGENCE_MIN_TAIL_S: f64 = 0.5;

/// White-jerk intensity given to the joints of [`prior_joints`] ((rad/s³)²·s): 1 % of the
/// default rotational intensity, i.e. a jerk standard deviation ten times smaller.
pub const PRIOR_JERK: f64 = 1e2;

/// Floor of the marker standard deviation of [`experiment_filter_config`] (m).
pub const MIN_MARKER_STD: f64 = 0.001;

/// Marker groups of the paper's Table II (disjoint).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum MarkerGroup {
    /// Shoulder, upper arm, elbow and forearm markers (SHO, UPA, ELB, FRM).
    Arms,
    /// Thigh, knee, shank and ankle markers (THI, KNE, SHN, ANK).
    Legs,
    /// Trunk and pelvis markers (C7, T10, CLAV, STRN, RBAC, FWT, BWT).
    Torso,
    /// Head markers (FHD, BHD).
    Head,
    /// Hand and foot markers (WRA, WRB, FIN, HEE, TOE, MT5).
    EndEffectors,
}

impl MarkerGroup {
    /// Every group, in the column order of Table II.
    ///
    /// cbindgen:ignore
    pub const ALL: [MarkerGroup; 5] = [
        MarkerGroup::Arms,
        MarkerGroup::Legs,
        MarkerGroup::Torso,
        MarkerGroup::Head,
        MarkerGroup::EndEffectors,
    ];

    /// Column title.
    pub fn name(self) -> &'static str {
        match self {
            MarkerGroup::Arms => "arms",
            MarkerGroup::Legs => "legs",
            MarkerGroup::Torso => "torso",
            MarkerGroup::Head => "head",
            MarkerGroup::EndEffectors => "end eff.",
        }
    }

    /// The group of a CMU 41-set label (`LSHO`, `RFWT`, `C7`, …); `None` for other labels.
    pub fn of_cmu_marker(label: &str) -> Option<MarkerGroup> {
        let bare = match label {
            "C7" | "T10" | "CLAV" | "STRN" | "RBAC" => return Some(MarkerGroup::Torso),
            l if l.len() > 1 && (l.starts_with('L') || l.starts_with('R')) => &l[1..],
            _ => return None,
        };
        Some(match bare {
            "SHO" | "UPA" | "ELB" | "FRM" => MarkerGroup::Arms,
            "THI" | "KNE" | "SHN" | "ANK" => MarkerGroup::Legs,
            "FWT" | "BWT" => MarkerGroup::Torso,
            "FHD" | "BHD" => MarkerGroup::Head,
            "WRA" | "WRB" | "FIN" | "HEE" | "TOE" | "MT5" => MarkerGroup::EndEffectors,
            _ => return None,
        })
    }
}

/// The rotation of joint `j` of a Lie model in configuration `q` (spherical: its own; floating:
/// its rotation part), `None` for other joints.
fn joint_rotation(model: &Model, q: &[Element], j: usize) -> Option<Mat3> {
    match (&model.joints[j].kind, &q[j]) {
        (JointKind::Spherical, Element::SO3(r)) => Some(*r.matrix()),
        (JointKind::Floating, Element::SE3(t)) => Some(*t.rotation()),
        _ => None,
    }
}

/// Second Euler angle (rad, in `[−π/2, π/2]`) of the spherical or floating joint `j` of a Lie
/// model at `q`, in the order of the joint's Euler decomposition (the Euler model's chain; for
/// an ASF bone with `dof rx ry rz` that is `ry`). `None` for a joint without a 3-axis
/// decomposition.
pub fn second_euler_angle(model: &Model, q: &[Element], j: usize) -> Option<f64> {
    let spec = model.joints.get(j)?.euler.as_ref()?;
    if spec.rotation_axes().len() != 3 {
        return None;
    }
    let r = joint_rotation(model, q, j)?;
    Some(spec.angles_from_rotation(&r)[1])
}

/// Whether a second Euler angle is within `margin` (rad) of ±90°.
pub fn in_gimbal_lock(angle: f64, margin: f64) -> bool {
    (angle.abs() - std::f64::consts::FRAC_PI_2).abs() <= margin
}

/// Per frame of `truth`: whether joint `j` of the Lie model is inside its gimbal-lock region
/// (second Euler angle within `margin` rad of ±90°). All false for a joint without an Euler
/// decomposition.
pub fn gimbal_lock_frames(
    model: &Model,
    truth: &[Vec<Element>],
    j: usize,
    margin: f64,
) -> Vec<bool> {
    truth
        .iter()
        .map(|q| second_euler_angle(model, q, j).is_some_and(|a| in_gimbal_lock(a, margin)))
        .collect()
}

/// First index from which every value of `mae` is above `threshold` (non-finite counts as
/// above), provided that tail has at least `min_len` values; `None` if there is no such tail.
pub fn divergence_onset(mae: &[f64], threshold: f64, min_len: usize) -> Option<usize> {
    let above = |v: f64| v > threshold || v.is_nan();
    let mut start = mae.len();
    while start > 0 && above(mae[start - 1]) {
        start -= 1;
    }
    let tail = mae.len() - start;
    (tail > 0 && tail >= min_len.max(1)).then_some(start)
}

/// The joints that get a prior: those the rank test (eq. 24) at `q` puts in the null space of
/// the marker Jacobian and whose own (child) link carries no marker. See the module docs.
pub fn prior_joints(model: &Model, q: &[Element]) -> Vec<String> {
    let rep = observability(model, q, None);
    rep.unobservable_joints
        .iter()
        .filter(|name| {
            model.joint_index(name).is_some_and(|j| {
                let child = model.joints[j].child;
                !model.markers.iter().any(|m| m.link == child)
            })
        })
        .cloned()
        .collect()
}

/// The observable 3-dof joints of a Lie model at `q`: spherical joints and a floating root that
/// the rank test's null space does not touch (indices into `model.joints`).
pub fn observable_rotation_joints(model: &Model, q: &[Element]) -> Vec<usize> {
    let rep = observability(model, q, None);
    (0..model.joints.len())
        .filter(|&j| {
            matches!(
                model.joints[j].kind,
                JointKind::Spherical | JointKind::Floating
            ) && !rep.unobservable_joints.contains(&model.joints[j].name)
        })
        .collect()
}

/// Filter settings of the experiment: [`FilterConfig::default`] with
/// `marker_std = max(noise_std, MIN_MARKER_STD)` and the jerk intensity `prior_jerk` (the
/// experiment uses [`PRIOR_JERK`]) on the `prior` joints.
pub fn experiment_filter_config(noise_std: f64, prior: &[String], prior_jerk: f64) -> FilterConfig {
    FilterConfig {
        marker_std: noise_std.max(MIN_MARKER_STD),
        auto_reinit: false,
        joint_jerk: prior.iter().map(|n| (n.clone(), prior_jerk)).collect(),
        ..FilterConfig::default()
    }
}

/// Settings of [`run_sequence`].
#[derive(Clone, Debug)]
pub struct ExperimentConfig {
    /// Marker noise standard deviation (m), per coordinate.
    pub noise_std: f64,
    /// Seed of the noise generator.
    pub seed: u64,
    /// Frame steps to run (1 = the capture rate, which is always run first for the divergence
    /// threshold even if absent).
    pub steps: Vec<usize>,
    /// Use only the first `frames` frames of the truth (all when `None`).
    pub frames: Option<usize>,
    /// Half-width of the gimbal-lock regions (rad).
    pub gimbal_margin: f64,
    /// Jerk intensity of the [`prior_joints`]; `None` leaves them at the default.
    pub prior_jerk: Option<f64>,
    /// Keep the library's default outlier handling (`false`: no gate, as in the paper's
    /// eqs. 9–12).
    pub gate: bool,
}

impl Default for ExperimentConfig {
    /// 1 mm noise, seed 1, [`RATE_STEPS`], all frames, ±9°, [`PRIOR_JERK`], default outlier
    /// handling.
    fn default() -> Self {
        ExperimentConfig {
            noise_std: 0.001,
            seed: 1,
            steps: RATE_STEPS.to_vec(),
            frames: None,
            gimbal_margin: GIMBAL_MARGIN_DEG.to_radians(),
            prior_jerk: Some(PRIOR_JERK),
            gate: true,
        }
    }
}

/// One filter over one rate.
#[derive(Clone, Debug)]
pub struct Run {
    /// Which filter: `Lie` (LG-EKF) or `Euler` (Euler EKF).
    pub representation: Representation,
    /// Frame step (1 = capture rate).
    pub step: usize,
    /// Rate (Hz).
    pub rate: f64,
    /// Capture-rate frame index of each evaluated frame.
    pub frames: Vec<usize>,
    /// Per evaluated frame, per marker: error to the true marker (mm; infinite after a failure).
    pub marker_err: Vec<Vec<f64>>,
    /// Per evaluated frame, per joint of [`SequenceReport::compared_joints`]: D_F (infinite after
    /// a failure).
    pub rot_err: Vec<Vec<f64>>,
    /// The filter error that stopped the run, with the evaluated frame it happened at.
    pub failure: Option<(usize, String)>,
    /// Mean wall time of `predict + update_markers` (µs).
    pub us_per_frame: f64,
}

impl Run {
    /// Per evaluated frame: marker MAE over all markers (mm).
    pub fn mae_per_frame(&self) -> Vec<f64> {
        self.marker_err
            .iter()
            .map(|e| mean(e.iter().copied()))
            .collect()
    }

    /// Mean marker error over all frames and the markers in `use_marker` (all when `None`), mm.
    pub fn mae(&self, use_marker: Option<&[bool]>) -> f64 {
        mean(self.marker_err.iter().flat_map(|e| {
            e.iter()
                .enumerate()
                .filter(|(i, _)| use_marker.is_none_or(|u| u[*i]))
                .map(|(_, &v)| v)
        }))
    }

    /// Mean and max of D_F over all frames and compared joints.
    pub fn rot_err_mean_max(&self) -> (f64, f64) {
        let all = || self.rot_err.iter().flatten().copied();
        (
            mean(all()),
            all().fold(0.0, |m: f64, v| if v > m || v.is_nan() { v } else { m }),
        )
    }
}

/// Mean of an iterator (NaN when empty).
fn mean(values: impl Iterator<Item = f64>) -> f64 {
    let (s, n) = values.fold((0.0, 0usize), |(s, n), v| (s + v, n + 1));
    if n == 0 {
        f64::NAN
    } else {
        s / n as f64
    }
}

/// A gimbal-lock region of one joint.
#[derive(Clone, Debug)]
pub struct Region {
    /// Joint name (Lie form).
    pub joint: String,
    /// Index of the joint in [`SequenceReport::compared_joints`], if it is compared.
    pub compared: Option<usize>,
    /// Per capture-rate frame: inside the region.
    pub inside: Vec<bool>,
    /// Per marker: moved by the joint (its link is below the joint).
    pub markers: Vec<bool>,
}

/// Errors of one filter inside one region at one rate.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RegionErrors {
    /// Evaluated frames inside the region.
    pub frames: usize,
    /// Mean error of the markers the joint moves (mm).
    pub mae: f64,
    /// Mean D_F of the joint.
    pub df_mean: f64,
    /// Max D_F of the joint.
    pub df_max: f64,
}

/// Everything measured on one sequence.
#[derive(Clone, Debug)]
pub struct SequenceReport {
    /// Sequence name.
    pub name: String,
    /// Capture rate (Hz).
    pub rate: f64,
    /// Capture-rate frames used.
    pub frames: usize,
    /// Marker names.
    pub markers: Vec<String>,
    /// The joints given a prior ([`prior_joints`]).
    pub prior_joints: Vec<String>,
    /// Names of the observable 3-dof joints compared by D_F.
    pub compared_joints: Vec<String>,
    /// Gimbal-lock regions (every compared joint; a joint never in lock has an empty region).
    pub regions: Vec<Region>,
    /// `(LG-EKF, Euler EKF)` runs per step, in the order of the configured steps (step 1 first).
    pub runs: Vec<(Run, Run)>,
}

impl SequenceReport {
    /// The runs at `step`.
    pub fn at(&self, step: usize) -> Option<&(Run, Run)> {
        self.runs.iter().find(|r| r.0.step == step)
    }

    /// Per marker: in group `g` (by CMU label).
    pub fn group_mask(&self, g: MarkerGroup) -> Vec<bool> {
        self.markers
            .iter()
            .map(|m| MarkerGroup::of_cmu_marker(m) == Some(g))
            .collect()
    }

    /// Errors of `run` inside `region`.
    pub fn region_errors(&self, run: &Run, region: &Region) -> RegionErrors {
        let rows: Vec<usize> = (0..run.frames.len())
            .filter(|&i| region.inside[run.frames[i]])
            .collect();
        let mae = mean(rows.iter().flat_map(|&i| {
            run.marker_err[i]
                .iter()
                .zip(&region.markers)
                .filter(|(_, &m)| m)
                .map(|(&v, _)| v)
        }));
        let df: Vec<f64> = match region.compared {
            Some(c) => rows.iter().map(|&i| run.rot_err[i][c]).collect(),
            None => Vec::new(),
        };
        RegionErrors {
            frames: rows.len(),
            mae,
            df_mean: mean(df.iter().copied()),
            df_max: df.iter().copied().fold(f64::NAN, f64::max),
        }
    }

    /// Pooled mean error of the moved markers over every region of `run` (each (frame, marker)
    /// pair inside a region counts once per region); `None` when no region has a frame.
    pub fn pooled_region_mae(&self, run: &Run) -> Option<f64> {
        let (mut s, mut n) = (0.0, 0usize);
        for region in &self.regions {
            for i in 0..run.frames.len() {
                if region.inside[run.frames[i]] {
                    for (v, &m) in run.marker_err[i].iter().zip(&region.markers) {
                        if m {
                            s += v;
                            n += 1;
                        }
                    }
                }
            }
        }
        (n > 0).then(|| s / n as f64)
    }

    /// The capture-rate run of the same filter as `run`.
    fn base_of(&self, run: &Run) -> Option<&Run> {
        self.at(1).map(|(l, e)| {
            if run.representation == Representation::Lie {
                l
            } else {
                e
            }
        })
    }

    /// Divergence onset (evaluated frame) of `run` against twice the mean MAE of the same filter
    /// at the capture rate, with a tail of at least [`DIVERGENCE_MIN_TAIL_S`]; a filter failure
    /// diverges where it happened. See [`divergence_onset`].
    pub fn divergence(&self, run: &Run) -> Option<usize> {
        if let Some((frame, _)) = run.failure {
            return Some(frame);
        }
        let threshold = 2.0 * self.base_of(run)?.mae(None);
        let min_len = (DIVERGENCE_MIN_TAIL_S * run.rate).ceil() as usize;
        divergence_onset(&run.mae_per_frame(), threshold, min_len)
    }

    /// Table I for the LG-EKF (`lie = true`) or the Euler EKF: over the steps run, in ascending
    /// order, the lowest rate such that neither it nor a higher rate diverged (`None` if the
    /// capture rate diverged) and the first rate that diverged (`None` if none did).
    pub fn lowest_rate_before_divergence(&self, lie: bool) -> (Option<f64>, Option<f64>) {
        let mut runs: Vec<&Run> = self
            .runs
            .iter()
            .map(|(l, e)| if lie { l } else { e })
            .collect();
        runs.sort_by_key(|r| r.step);
        let mut lowest = None;
        for run in runs {
            if self.divergence(run).is_some() {
                return (lowest, Some(run.rate));
            }
            lowest = Some(run.rate);
        }
        (lowest, None)
    }
}

/// Runs the experiment on one sequence (see the module docs). `lie` and `euler` are the two forms
/// of one skeleton with the same markers (`euler.lie_joint_names` naming `lie`'s joints); `truth`
/// holds Lie-form configurations at `rate` Hz.
///
/// Errors: a model mismatch (the configuration cannot be converted) or a first frame the
/// initialisation cannot use; filter failures during a run are recorded in [`Run::failure`].
pub fn run_sequence(
    name: &str,
    lie: &Arc<Model>,
    euler: &Arc<Model>,
    truth: &[Vec<Element>],
    rate: f64,
    cfg: &ExperimentConfig,
) -> Result<SequenceReport, String> {
    let frames = cfg.frames.map_or(truth.len(), |f| f.min(truth.len()));
    if frames == 0 {
        return Err("no frames".into());
    }
    let truth = &truth[..frames];

    // True and noisy markers at the capture rate.
    let (true_markers, noisy) = simulate_markers(lie, truth, cfg.noise_std, cfg.seed)?;

    let prior = match cfg.prior_jerk {
        Some(_) => prior_joints(lie, &truth[0]),
        None => Vec::new(),
    };
    let compared = observable_rotation_joints(lie, &truth[0]);
    let mut fcfg = experiment_filter_config(cfg.noise_std, &prior, cfg.prior_jerk.unwrap_or(0.0));
    if !cfg.gate {
        fcfg.gate_chi2 = f64::INFINITY;
    }

    // Regions: every 3-dof joint with an Euler decomposition that is compared.
    let regions: Vec<Region> = compared
        .iter()
        .enumerate()
        .map(|(c, &j)| Region {
            joint: lie.joints[j].name.clone(),
            compared: Some(c),
            inside: gimbal_lock_frames(lie, truth, j, cfg.gimbal_margin),
            markers: lie
                .markers
                .iter()
                .map(|mk| lie.link_path[mk.link].contains(&j))
                .collect(),
        })
        .collect();

    // Common start: the true first frame and the true velocity over the first capture interval.
    let StartState {
        q0_lie,
        w0_lie,
        q0_euler,
        w0_euler,
    } = start_state(lie, euler, truth, rate)?;

    // Truth rotations of the compared joints and their slots in `joint_rotations` of each form.
    let slot = |model: &Model, name: &str| -> Result<usize, String> {
        model
            .lie_joint_names
            .iter()
            .position(|n| n == name)
            .ok_or_else(|| format!("model '{}' has no Lie joint '{name}'", model.name))
    };
    let names: Vec<String> = compared
        .iter()
        .map(|&j| lie.joints[j].name.clone())
        .collect();
    let lie_slots: Vec<usize> = names
        .iter()
        .map(|n| slot(lie, n))
        .collect::<Result<_, _>>()?;
    let euler_slots: Vec<usize> = names
        .iter()
        .map(|n| slot(euler, n))
        .collect::<Result<_, _>>()?;
    let truth_rot: Vec<Vec<Mat3>> = truth
        .iter()
        .map(|q| {
            compared
                .iter()
                .map(|&j| joint_rotation(lie, q, j).unwrap_or_else(Mat3::identity))
                .collect()
        })
        .collect();

    let mut steps = vec![1usize];
    steps.extend(cfg.steps.iter().copied().filter(|&s| s > 1));
    steps.dedup();
    let mut runs = Vec::with_capacity(steps.len());
    for &step in &steps {
        let mut pair = Vec::with_capacity(2);
        for (model, q0, w0, slots) in [
            (lie, &q0_lie, &w0_lie, &lie_slots),
            (euler, &q0_euler, &w0_euler, &euler_slots),
        ] {
            pair.push(run_one(
                model,
                &fcfg,
                q0,
                w0,
                slots,
                &noisy,
                &true_markers,
                &truth_rot,
                rate,
                step,
            )?);
        }
        let euler_run = pair.pop().unwrap_or_else(|| unreachable!());
        let lie_run = pair.pop().unwrap_or_else(|| unreachable!());
        runs.push((lie_run, euler_run));
    }
    Ok(SequenceReport {
        name: name.to_string(),
        rate,
        frames,
        markers: lie.markers.iter().map(|mk| mk.name.clone()).collect(),
        prior_joints: prior,
        compared_joints: names,
        regions,
        runs,
    })
}

/// The protocol's common start of both filters (see the module docs).
#[derive(Clone, Debug)]
pub struct StartState {
    /// The true frame 0, Lie form.
    pub q0_lie: Vec<Element>,
    /// `(q₁ ⊖ q₀)·rate` in the Lie form (body twists).
    pub w0_lie: Vec<f64>,
    /// The true frame 0, Euler form.
    pub q0_euler: Vec<Element>,
    /// The angle and translation rates over the first interval (frame 1 on frame 0's branch).
    pub w0_euler: Vec<f64>,
}

/// [`StartState`] of `truth` (Lie form, at `rate` Hz) for both forms.
pub fn start_state(
    lie: &Model,
    euler: &Model,
    truth: &[Vec<Element>],
    rate: f64,
) -> Result<StartState, String> {
    let q0_lie = truth.first().ok_or("no frames")?.clone();
    let q0_euler = lie
        .try_configuration_to_euler(euler, &q0_lie)
        .map_err(|e| e.to_string())?;
    let q1_lie = truth.get(1).unwrap_or(&truth[0]);
    let mut q1_euler = lie
        .try_configuration_to_euler(euler, q1_lie)
        .map_err(|e| e.to_string())?;
    nearest_euler_branch(euler, &q0_euler, &mut q1_euler);
    let w0_lie = finite_difference(lie, &q0_lie, q1_lie, rate);
    let w0_euler = finite_difference(euler, &q0_euler, &q1_euler, rate);
    Ok(StartState {
        q0_lie,
        w0_lie,
        q0_euler,
        w0_euler,
    })
}

/// `truth` (Lie form at `rate` Hz) resampled to `new_rate` Hz: joint by joint on the group,
/// `q(t) = q_k·Exp(s·(q_{k+1} ⊖ q_k))` between the frames around `t` (`s` ∈ [0, 1)), over the
/// same time span. For the paper's rate grid (15–49 Hz) from a 120 Hz capture.
pub fn resample(truth: &[Vec<Element>], rate: f64, new_rate: f64) -> Vec<Vec<Element>> {
    let Some(last) = truth.len().checked_sub(1) else {
        return Vec::new();
    };
    let span = last as f64 / rate;
    let n = (span * new_rate).floor() as usize + 1;
    let mut tau = [0.0; 6];
    (0..n)
        .map(|k| {
            let x = k as f64 / new_rate * rate;
            let i = (x.floor() as usize).min(last);
            let s = x - i as f64;
            if i == last || s <= 0.0 {
                return truth[i].clone();
            }
            truth[i]
                .iter()
                .zip(&truth[i + 1])
                .map(|(a, b)| {
                    let d = a.dim();
                    b.rminus(a, &mut tau[..d]);
                    tau[..d].iter_mut().for_each(|v| *v *= s);
                    a.rplus(&tau[..d])
                })
                .collect()
        })
        .collect()
}

/// Per dof: `(q1 ⊖ q0)·rate`, the body-frame velocity (Lie form) or the angle and
/// translation rates (Euler form) over one frame.
fn finite_difference(model: &Model, q0: &[Element], q1: &[Element], rate: f64) -> Vec<f64> {
    let mut w = vec![0.0; model.dof];
    for (j, joint) in model.joints.iter().enumerate() {
        let (o, d) = (joint.offset, joint.dof());
        if d > 0 {
            q1[j].rminus(&q0[j], &mut w[o..o + d]);
        }
    }
    w.iter_mut().for_each(|v| *v *= rate);
    w
}

/// Moves every rotation triple of the Euler configuration `q` to the branch of its Euler angles
/// nearest to `prev`: `(x, y, z)` and `(x + π, π − y, z + π)` give the same rotation for any
/// orthonormal axes, and the canonical conversion always picks `|y| ≤ π/2`, which jumps when a
/// motion crosses the lock. Rates taken across the jump would be meaningless.
fn nearest_euler_branch(euler: &Model, prev: &[Element], q: &mut [Element]) {
    use lgekf_core::lie::SO2;
    use std::f64::consts::PI;
    let angle = |e: &Element| match e {
        Element::SO2(r) => r.angle(),
        _ => 0.0,
    };
    let wrap = |a: f64| (a + PI).rem_euclid(2.0 * PI) - PI;
    let mut start = 0;
    while start < euler.joints.len() {
        let g = euler.joints[start].lie_joint.0;
        let mut end = start;
        while end < euler.joints.len() && euler.joints[end].lie_joint.0 == g {
            end += 1;
        }
        let rot: Vec<usize> = (start..end)
            .filter(|&i| matches!(euler.joints[i].kind, JointKind::Revolute { .. }))
            .collect();
        if end - start >= 3 && rot.len() == 3 && rot[2] + 1 == end {
            let [x, y, z] = [angle(&q[rot[0]]), angle(&q[rot[1]]), angle(&q[rot[2]])];
            let p = [
                angle(&prev[rot[0]]),
                angle(&prev[rot[1]]),
                angle(&prev[rot[2]]),
            ];
            let alt = [x + PI, PI - y, z + PI];
            let dist = |a: [f64; 3]| (0..3).map(|k| wrap(a[k] - p[k]).abs()).sum::<f64>();
            if dist(alt) < dist([x, y, z]) {
                for (k, &i) in rot.iter().enumerate() {
                    q[i] = Element::SO2(SO2::exp(wrap(alt[k])));
                }
            }
        }
        start = end;
    }
}

#[allow(clippy::too_many_arguments)]
fn run_one(
    model: &Arc<Model>,
    fcfg: &FilterConfig,
    q0: &[Element],
    w0: &[f64],
    slots: &[usize],
    noisy: &[Vec<f64>],
    true_markers: &[Vec<f64>],
    truth_rot: &[Vec<Mat3>],
    rate: f64,
    step: usize,
) -> Result<Run, String> {
    let mut f = Filter::new(model.clone(), fcfg.clone()).map_err(|e| e.to_string())?;
    let p = model.dof;
    f.set_state(q0, w0, &vec![0.0; p], None)
        .map_err(|e| e.to_string())?;
    let m = model.markers.len();
    let dt = step as f64 / rate;
    let mut pred = vec![0.0; 3 * m];
    let mut rots = vec![Mat3::identity(); model.lie_joint_names.len()];
    let mut run = Run {
        representation: model.representation,
        step,
        rate: rate / step as f64,
        frames: Vec::new(),
        marker_err: Vec::new(),
        rot_err: Vec::new(),
        failure: None,
        us_per_frame: 0.0,
    };
    let mut elapsed = 0.0;
    let mut timed = 0usize;
    for k in (0..noisy.len()).step_by(step) {
        run.frames.push(k);
        if run.failure.is_none() {
            let t0 = Instant::now();
            let res = if k > 0 { f.predict(dt) } else { Ok(()) }
                .and_then(|_| f.update_markers(&noisy[k]).map(|_| ()));
            elapsed += t0.elapsed().as_secs_f64();
            timed += 1;
            if let Err(e) = res {
                run.failure = Some((run.frames.len() - 1, e.to_string()));
            } else if f.predicted_markers(&mut pred).is_err()
                || f.joint_rotations(&mut rots).is_err()
                || !pred.iter().all(|v| v.is_finite())
            {
                run.failure = Some((run.frames.len() - 1, "non-finite state".into()));
            }
        }
        if run.failure.is_some() {
            run.marker_err.push(vec![f64::INFINITY; m]);
            run.rot_err.push(vec![f64::INFINITY; slots.len()]);
            continue;
        }
        let t = &true_markers[k];
        run.marker_err.push(
            (0..m)
                .map(|i| {
                    1000.0
                        * ((pred[3 * i] - t[3 * i]).powi(2)
                            + (pred[3 * i + 1] - t[3 * i + 1]).powi(2)
                            + (pred[3 * i + 2] - t[3 * i + 2]).powi(2))
                        .sqrt()
                })
                .collect(),
        );
        run.rot_err.push(
            slots
                .iter()
                .zip(&truth_rot[k])
                .map(|(&s, gt)| frobenius_rotation_error(&rots[s], gt))
                .collect(),
        );
    }
    run.us_per_frame = 1e6 * elapsed / timed.max(1) as f64;
    Ok(run)
}

/// Marker frames, one `Vec` of x, y, z per marker for each frame.
pub type MarkerFrames = Vec<Vec<f64>>;

/// True and noisy marker frames of `truth` on the Lie model `lie`: N(0, `noise_std`²) per
/// coordinate from `StdRng::seed_from_u64(seed)`, drawn frame by frame (as [`run_sequence`]).
pub fn simulate_markers(
    lie: &Model,
    truth: &[Vec<Element>],
    noise_std: f64,
    seed: u64,
) -> Result<(MarkerFrames, MarkerFrames), String> {
    let mut data = Data::new(lie);
    let mut rng = StdRng::seed_from_u64(seed);
    let normal = Normal::new(0.0, noise_std.max(0.0)).map_err(|e| e.to_string())?;
    let (mut t_all, mut z_all) = (Vec::new(), Vec::new());
    for q in truth {
        forward_kinematics(lie, &mut data, q);
        marker_positions(lie, &mut data);
        let t: Vec<f64> = data
            .marker_world
            .iter()
            .flat_map(|p| [p.x, p.y, p.z])
            .collect();
        let z = t
            .iter()
            .map(|v| {
                v + if noise_std > 0.0 {
                    normal.sample(&mut rng)
                } else {
                    0.0
                }
            })
            .collect();
        t_all.push(t);
        z_all.push(z);
    }
    Ok((t_all, z_all))
}

/// One LG-EKF (or Euler EKF, by `model`) run of the protocol at every `step`-th frame of
/// `noisy`, started at `q0` with velocity `w0` (see the module docs); no rotation errors.
#[allow(clippy::too_many_arguments)]
pub fn run_markers_only(
    model: &Arc<Model>,
    fcfg: &FilterConfig,
    q0: &[Element],
    w0: &[f64],
    noisy: &[Vec<f64>],
    true_markers: &[Vec<f64>],
    rate: f64,
    step: usize,
) -> Result<Run, String> {
    let empty = vec![Vec::new(); noisy.len()];
    run_one(
        model,
        fcfg,
        q0,
        w0,
        &[],
        noisy,
        true_markers,
        &empty,
        rate,
        step,
    )
}

/// The true body velocity of the Lie model over the first capture interval, `(q₁ ⊖ q₀)·rate`
/// (the protocol's start).
pub fn start_velocity(lie: &Model, truth: &[Vec<Element>], rate: f64) -> Vec<f64> {
    finite_difference(lie, &truth[0], truth.get(1).unwrap_or(&truth[0]), rate)
}

/// Step of the paper's Table II rate (40 Hz at a 120 Hz capture).
pub const TABLE_STEP: usize = 3;

fn mm(v: f64) -> String {
    if v.is_finite() {
        format!("{v:.2}")
    } else if v.is_nan() {
        "–".into()
    } else {
        "∞".into()
    }
}

fn df(v: f64) -> String {
    if v.is_finite() {
        format!("{v:.3}")
    } else if v.is_nan() {
        "–".into()
    } else {
        "∞".into()
    }
}

fn hz(v: f64) -> String {
    format!("{v:.0}")
}

/// The experiment's tables in Markdown, as in the README: Table II (marker MAE per group at
/// [`TABLE_STEP`]), MAE per rate with Table I (lowest rate before divergence), D_F of the
/// observable 3-dof joints, and the errors inside gimbal-lock regions (Tables III–IV), at the
/// capture rate and at [`TABLE_STEP`]. Every cell is "LG-EKF / Euler EKF" where two filters share
/// it.
pub fn markdown_tables(reports: &[SequenceReport]) -> String {
    use std::fmt::Write;
    let mut o = String::new();
    let mut steps: Vec<usize> = reports
        .first()
        .map(|r| r.runs.iter().map(|x| x.0.step).collect())
        .unwrap_or_default();
    steps.sort_unstable();
    let rate0 = reports.first().map_or(120.0, |r| r.rate);
    let shown: Vec<usize> = [1, TABLE_STEP]
        .into_iter()
        .filter(|s| steps.contains(s))
        .collect();

    // Table II.
    let _ = writeln!(
        o,
        "Marker MAE at {} Hz (mm, estimated vs true markers; LG-EKF / Euler EKF):\n",
        hz(rate0 / TABLE_STEP as f64)
    );
    let _ = write!(o, "| sequence | frames |");
    for g in MarkerGroup::ALL {
        let _ = write!(o, " {} |", g.name());
    }
    let _ = writeln!(
        o,
        " all |\n|---|---|{}---|",
        "---|".repeat(MarkerGroup::ALL.len())
    );
    for r in reports {
        let Some((l, e)) = r.at(TABLE_STEP) else {
            continue;
        };
        let _ = write!(o, "| {} | {} |", r.name, r.frames);
        for g in MarkerGroup::ALL {
            let mask = r.group_mask(g);
            let _ = write!(
                o,
                " {} / {} |",
                mm(l.mae(Some(&mask))),
                mm(e.mae(Some(&mask)))
            );
        }
        let _ = writeln!(o, " {} / {} |", mm(l.mae(None)), mm(e.mae(None)));
    }

    // MAE per rate and Table I.
    let _ = writeln!(
        o,
        "\nMarker MAE per rate (mm, all markers; LG-EKF / Euler EKF; \"div.\" = diverged: MAE above \
         twice the same filter's {} Hz MAE to the end, for at least {DIVERGENCE_MIN_TAIL_S} s) and \
         the lowest rate before divergence (Table I):\n",
        hz(rate0)
    );
    let _ = write!(o, "| sequence |");
    for &s in &steps {
        let _ = write!(o, " {} Hz |", hz(rate0 / s as f64));
    }
    let _ = writeln!(
        o,
        " lowest rate LG-EKF | lowest rate EKF |\n|---|{}---|---|",
        "---|".repeat(steps.len())
    );
    for r in reports {
        let _ = write!(o, "| {} |", r.name);
        let mark = |run: &Run| {
            if r.divergence(run).is_some() {
                " div."
            } else {
                ""
            }
        };
        for &s in &steps {
            let Some((l, e)) = r.at(s) else {
                let _ = write!(o, " |");
                continue;
            };
            let _ = write!(
                o,
                " {}{} / {}{} |",
                mm(l.mae(None)),
                mark(l),
                mm(e.mae(None)),
                mark(e)
            );
        }
        for lie in [true, false] {
            let text = match r.lowest_rate_before_divergence(lie) {
                (Some(low), Some(_)) => format!("{} Hz", hz(low)),
                (Some(low), None) => format!("≤ {} Hz (none diverged)", hz(low)),
                (None, _) => format!("diverged at {} Hz", hz(rate0)),
            };
            let _ = write!(o, " {text} |");
        }
        let _ = writeln!(o);
    }

    // D_F.
    let _ =
        writeln!(
        o,
        "\nJoint-rotation error D_F = ‖I − R_eᵀR_gt‖_F (eq. 33; 2.83 = 180°) over the observable \
         3-dof joints ({}), mean / max over frames and joints (LG-EKF; Euler EKF):\n",
        reports.first().map_or(String::new(), |r| r.compared_joints.join(", "))
    );
    let _ = write!(o, "| sequence |");
    for &s in &shown {
        let h = hz(rate0 / s as f64);
        let _ = write!(o, " LG-EKF {h} Hz | EKF {h} Hz |");
    }
    let _ = writeln!(o, "\n|---|{}", "---|---|".repeat(shown.len()));
    for r in reports {
        let _ = write!(o, "| {} |", r.name);
        for &s in &shown {
            let Some((l, e)) = r.at(s) else {
                continue;
            };
            let ((lm, lx), (em, ex)) = (l.rot_err_mean_max(), e.rot_err_mean_max());
            let _ = write!(o, " {} / {} | {} / {} |", df(lm), df(lx), df(em), df(ex));
        }
        let _ = writeln!(o);
    }

    // Gimbal-lock regions.
    let _ = writeln!(
        o,
        "\nInside gimbal-lock regions (true second ASF Euler angle of the joint within \
         {GIMBAL_MARGIN_DEG}° of ±90°; Tables III–IV): frames inside, error of the markers the \
         joint moves (mm) and the joint's D_F (mean / max); \"pooled\" = every (frame, marker) \
         pair of every region. Sequences not listed have no region.\n"
    );
    let _ = writeln!(
        o,
        "| sequence | rate | joint | frames | MAE LG-EKF | MAE EKF | D_F LG-EKF | D_F EKF |\n\
         |---|---|---|---|---|---|---|---|"
    );
    for r in reports {
        for &s in &shown {
            let Some((l, e)) = r.at(s) else {
                continue;
            };
            let rate = format!("{} Hz", hz(r.rate / s as f64));
            for region in &r.regions {
                let (a, b) = (r.region_errors(l, region), r.region_errors(e, region));
                if a.frames > 0 {
                    let _ = writeln!(
                        o,
                        "| {} | {rate} | {} | {} | {} | {} | {} / {} | {} / {} |",
                        r.name,
                        region.joint,
                        a.frames,
                        mm(a.mae),
                        mm(b.mae),
                        df(a.df_mean),
                        df(a.df_max),
                        df(b.df_mean),
                        df(b.df_max)
                    );
                }
            }
            if let (Some(a), Some(b)) = (r.pooled_region_mae(l), r.pooled_region_mae(e)) {
                let _ = writeln!(
                    o,
                    "| {} | {rate} | pooled | | {} | {} | | |",
                    r.name,
                    mm(a),
                    mm(b)
                );
            }
        }
    }

    // Setup facts.
    let _ = writeln!(
        o,
        "\nCost per frame (predict + marker update, {} Hz run, µs, LG-EKF / Euler EKF): {}.",
        hz(rate0),
        reports
            .iter()
            .filter_map(|r| r
                .at(1)
                .map(|(l, e)| format!("{} {:.0} / {:.0}", r.name, l.us_per_frame, e.us_per_frame)))
            .collect::<Vec<_>>()
            .join(", ")
    );
    if let Some(r) = reports.first() {
        let _ = writeln!(
            o,
            "Joints given the prior (rank-test null space, no marker on their link): {}.",
            r.prior_joints.join(", ")
        );
    }
    o
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn groups_cover_the_cmu_set() {
        let labels = [
            "LFHD", "RFHD", "LBHD", "RBHD", "C7", "T10", "CLAV", "STRN", "RBAC", "LSHO", "LUPA",
            "LELB", "LFRM", "LWRA", "LWRB", "LFIN", "RSHO", "RUPA", "RELB", "RFRM", "RWRA", "RWRB",
            "RFIN", "LFWT", "RFWT", "LBWT", "RBWT", "LTHI", "LKNE", "LSHN", "LANK", "LHEE", "LTOE",
            "LMT5", "RTHI", "RKNE", "RSHN", "RANK", "RHEE", "RTOE", "RMT5",
        ];
        let count = |g| {
            labels
                .iter()
                .filter(|l| MarkerGroup::of_cmu_marker(l) == Some(g))
                .count()
        };
        assert!(labels
            .iter()
            .all(|l| MarkerGroup::of_cmu_marker(l).is_some()));
        assert_eq!(count(MarkerGroup::Arms), 8);
        assert_eq!(count(MarkerGroup::Legs), 8);
        assert_eq!(count(MarkerGroup::Torso), 9);
        assert_eq!(count(MarkerGroup::Head), 4);
        assert_eq!(count(MarkerGroup::EndEffectors), 12);
        assert_eq!(MarkerGroup::of_cmu_marker("XYZ"), None);
    }

    #[test]
    fn divergence_needs_a_tail_that_never_comes_back() {
        let t = 10.0;
        assert_eq!(divergence_onset(&[1.0, 30.0, 1.0, 1.0], t, 1), None);
        assert_eq!(divergence_onset(&[1.0, 1.0, 30.0, 40.0], t, 2), Some(2));
        assert_eq!(divergence_onset(&[1.0, 1.0, 1.0, 40.0], t, 2), None);
        assert_eq!(
            divergence_onset(&[1.0, f64::INFINITY, f64::NAN], t, 2),
            Some(1)
        );
        assert_eq!(divergence_onset(&[], t, 1), None);
    }

    #[test]
    fn gimbal_lock_margin() {
        let m = 9f64.to_radians();
        assert!(in_gimbal_lock(85f64.to_radians(), m));
        assert!(in_gimbal_lock(-89f64.to_radians(), m));
        assert!(!in_gimbal_lock(80f64.to_radians(), m));
        assert!(!in_gimbal_lock(0.0, m));
    }
}
