//! Subject calibration: the subject's joint centres (segment lengths, hip centres) and marker
//! offsets from marker frames of a static or a motion trial.
//!
//! Over `K` frames chosen from the trial, jointly in the poses `q_k`, the joint origins `t_j`
//! (each joint's placement in its parent link, i.e. the parent segment's length and the joint
//! centre) and the marker positions `r_i` in their links, Levenberg–Marquardt minimises
//!
//! `Σ_k Σ_i ρ(‖z_ki − h_i(q_k; t, r)‖)/σ² + Σ_i ‖r_i − r̄_i‖²/2σ_m² + Σ_j ½(t_j − t̄_j)ᵀW_j(t_j − t̄_j)`
//!
//! with `ρ` the Huber loss, `σ` the marker σ, `r̄, t̄` the template, and `W_j` the prior information of a joint
//! centre: `σ = length_prior·‖t̄_j‖` along the bone, `centre_prior_std` across it. The poses are
//! retracted on the group (`q ⊕ δ`, the filter's right perturbation); the normal equations are
//! solved by the Schur complement of the per-frame pose blocks (`K` factorisations of `p × p`
//! and one of the shared block), so the cost grows linearly with `K`. A joint centre with a range
//! of motion in the chosen frames is a functional estimate (the point its child markers rotate
//! about, as a sphere fit); without one the prior keeps it at the template. A last prior holds
//! each segment's marker cluster from turning as a whole off the template (eq. K1), which fixes
//! the segment frame's orientation (a gauge) as the template markers define it, on the turns its
//! bone lines (joint centre to child joint centre) leave free. Where the pelvis carries ASIS and
//! PSIS or sacral markers, each hip centre gets a prior at the Harrington regression from them
//! (eq. K2, `pelvis`), combined with the functional evidence by their information.

mod pelvis;
mod solve;

use crate::model::Model;

/// Settings of [`calibrate`]. SI units.
#[derive(Clone, Debug, PartialEq)]
pub struct CalibrationOptions {
    /// Frames used, spread evenly over the frames where most markers are seen (default 40).
    pub max_frames: usize,
    /// σ of a marker about its calibrated place (noise and soft tissue), m (0.005): weighs the
    /// marker residuals against the priors.
    pub marker_std: f64,
    /// Prior σ of a marker's position on its link around the template placement, m (0.05).
    pub marker_prior_std: f64,
    /// Prior σ of the mean rotation of a segment's marker cluster off its template placement
    /// (eq. K1), rad (default `f64::INFINITY`: none; `lgekf calibrate` uses 2° for OpenSim
    /// models): ties the segment frame to the template markers, as OpenSim's marker placement
    /// does, where the data cannot orient it (a gauge: turning a link frame with its markers and
    /// child joints changes no marker). Only the turns the link's bone lines leave free are held:
    /// all three for the root and end segments, the turn about the bone for a thigh or a shank.
    pub cluster_rotation_prior: f64,
    /// Prior σ of each hip centre about the pelvis-marker regression (eq. K2, Harrington 2007),
    /// m (0.01, the regression's error; `f64::INFINITY`: none). Applies where a link holds both
    /// ASIS markers and both PSIS or a sacral marker (recognised by name: `LASI`, `R.ASIS`,
    /// `L_IAS`, `RPSI`, `SACR`, `V.Sacral`, …).
    pub hip_centre_prior: f64,
    /// Prior σ of a joint centre along its bone, as a fraction of the bone length (0.15).
    pub length_prior: f64,
    /// Prior σ of a joint centre across its bone, m (0.02).
    pub centre_prior_std: f64,
    /// Huber threshold of the marker residual, m (0.01): a farther marker counts linearly.
    pub huber: f64,
    /// Levenberg–Marquardt iterations at most (60).
    pub iterations: usize,
    /// A marker whose RMS residual after calibration exceeds this is reported (m, 0.02).
    pub warn_residual: f64,
}

impl Default for CalibrationOptions {
    fn default() -> Self {
        CalibrationOptions {
            max_frames: 40,
            marker_std: 0.005,
            marker_prior_std: 0.05,
            cluster_rotation_prior: f64::INFINITY,
            hip_centre_prior: 0.01,
            length_prior: 0.15,
            centre_prior_std: 0.02,
            huber: 0.01,
            iterations: 60,
            warn_residual: 0.02,
        }
    }
}

/// What [`calibrate`] found.
#[derive(Clone, Debug)]
pub struct Calibration {
    /// The calibrated model (the template's joints and names; new origins and marker positions).
    pub model: Model,
    /// Indices of the frames used.
    pub frames: Vec<usize>,
    /// Per marker: RMS residual (m) over the chosen frames with the template, each pose fitted
    /// ([`crate::filter::Filter::initialize_from_markers`]); NaN if never seen.
    pub marker_rms_before: Vec<f64>,
    /// Per marker: RMS residual (m) after calibration; NaN if never seen.
    pub marker_rms_after: Vec<f64>,
    /// Mean marker residual (m) over every seen marker of the chosen frames, before.
    pub mean_before: f64,
    /// Mean marker residual (m), after.
    pub mean_after: f64,
    /// Per joint with a placement (`‖t̄_j‖ > 0`): its name and `‖t_j‖ / ‖t̄_j‖`, the length of
    /// the parent segment up to this joint relative to the template.
    pub scales: Vec<(String, f64)>,
    /// Markers whose residual after calibration exceeds `warn_residual` (they fit no segment:
    /// wrong link in the layout, a loose marker, or a mislabelled one).
    pub poorly_fitting: Vec<String>,
    /// Per hip centre given eq. K2's prior: its joint and its distance (m) from the regression
    /// after calibration; empty where the pelvis markers are not all there.
    pub hip_prior: Vec<(String, f64)>,
    /// Levenberg–Marquardt iterations run.
    pub iterations: usize,
}

/// Why [`calibrate`] failed.
#[derive(Clone, Debug, PartialEq)]
pub enum CalibrationError {
    /// A frame's length is not `3 × markers`.
    SizeMismatch {
        /// Index of the frame.
        frame: usize,
        /// Its length.
        len: usize,
        /// `3 × markers`.
        expected: usize,
    },
    /// A frame holds ±inf (NaN marks an occluded marker and is fine).
    NonFinite {
        /// Index of the frame.
        frame: usize,
    },
    /// No frame shows enough markers to fit a pose.
    NotEnoughFrames {
        /// Frames with at least `need` markers seen.
        usable: usize,
        /// Markers a usable frame needs.
        need: usize,
    },
    /// A setting is out of its range.
    InvalidOptions(String),
    /// The start poses could not be fitted (a filter error).
    Start(String),
}

impl std::fmt::Display for CalibrationError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            CalibrationError::SizeMismatch {
                frame,
                len,
                expected,
            } => write!(
                f,
                "calibration frame {frame}: expected {expected} values (3 per marker), got {len}"
            ),
            CalibrationError::NonFinite { frame } => write!(
                f,
                "calibration frame {frame}: contains ±inf (use NaN for an occluded marker)"
            ),
            CalibrationError::NotEnoughFrames { usable, need } => write!(
                f,
                "calibration: {usable} frames show {need} or more of the model's markers; need at \
                 least 1 (is the layout right for these labels?)"
            ),
            CalibrationError::InvalidOptions(m) => write!(f, "calibration options: {m}"),
            CalibrationError::Start(m) => write!(f, "calibration: fitting the start poses: {m}"),
        }
    }
}

impl std::error::Error for CalibrationError {}

/// Calibrates `template` to the subject seen in `frames` (each `3 × markers` values, world
/// frame, m; NaN = occluded). See the module documentation for the problem solved.
pub fn calibrate(
    template: &Model,
    frames: &[Vec<f64>],
    options: &CalibrationOptions,
) -> Result<Calibration, CalibrationError> {
    calibrate_trials(template, &[frames], options)
}

/// [`calibrate`] from several recordings of the subject (e.g. a static trial and a motion trial,
/// whose range of motion places the joint centres): `max_frames` is shared evenly between them,
/// each recording's frames chosen by its own visibility (a motion trial usually shows fewer
/// markers than the static one). `Calibration::frames` indexes the recordings concatenated.
pub fn calibrate_trials(
    template: &Model,
    trials: &[&[Vec<f64>]],
    options: &CalibrationOptions,
) -> Result<Calibration, CalibrationError> {
    check_options(options)?;
    let m = template.markers.len();
    let mut all: Vec<Vec<f64>> = Vec::new();
    let mut chosen = Vec::new();
    let per = options.max_frames.div_ceil(trials.len().max(1)).max(1);
    let mut first_error = None;
    for frames in trials {
        for (k, z) in frames.iter().enumerate() {
            if z.len() != 3 * m {
                return Err(CalibrationError::SizeMismatch {
                    frame: all.len() + k,
                    len: z.len(),
                    expected: 3 * m,
                });
            }
            if z.iter().any(|v| v.is_infinite()) {
                return Err(CalibrationError::NonFinite {
                    frame: all.len() + k,
                });
            }
        }
        match choose_frames(template, frames, per) {
            Ok(c) => chosen.extend(c.into_iter().map(|k| k + all.len())),
            Err(e) => {
                first_error.get_or_insert(e);
            }
        }
        all.extend(frames.iter().cloned());
    }
    if chosen.is_empty() {
        return Err(first_error.unwrap_or(CalibrationError::NotEnoughFrames { usable: 0, need: 4 }));
    }
    solve::run(template, &all, &chosen, options)
}

fn check_options(o: &CalibrationOptions) -> Result<(), CalibrationError> {
    if o.cluster_rotation_prior.is_nan() || o.cluster_rotation_prior <= 0.0 {
        return Err(CalibrationError::InvalidOptions(format!(
            "cluster_rotation_prior must be > 0 (infinity: none), got {}",
            o.cluster_rotation_prior
        )));
    }
    if o.hip_centre_prior.is_nan() || o.hip_centre_prior <= 0.0 {
        return Err(CalibrationError::InvalidOptions(format!(
            "hip_centre_prior must be > 0 (infinity: none), got {}",
            o.hip_centre_prior
        )));
    }
    let positive = [
        ("marker_std", o.marker_std),
        ("marker_prior_std", o.marker_prior_std),
        ("length_prior", o.length_prior),
        ("centre_prior_std", o.centre_prior_std),
        ("huber", o.huber),
        ("warn_residual", o.warn_residual),
    ];
    for (name, v) in positive {
        if !(v.is_finite() && v > 0.0) {
            return Err(CalibrationError::InvalidOptions(format!(
                "{name} must be finite and > 0, got {v}"
            )));
        }
    }
    if o.max_frames == 0 || o.max_frames > 10_000 {
        return Err(CalibrationError::InvalidOptions(format!(
            "max_frames must be in 1..=10000, got {}",
            o.max_frames
        )));
    }
    if o.iterations > 1000 {
        return Err(CalibrationError::InvalidOptions(format!(
            "iterations must be at most 1000, got {}",
            o.iterations
        )));
    }
    Ok(())
}

/// Up to `max` frames spread evenly over those where at least 80 % of the best frame's markers
/// are seen.
fn choose_frames(
    model: &Model,
    frames: &[Vec<f64>],
    max: usize,
) -> Result<Vec<usize>, CalibrationError> {
    let seen = |z: &Vec<f64>| {
        (0..model.markers.len())
            .filter(|&i| z[3 * i..3 * i + 3].iter().all(|v| v.is_finite()))
            .count()
    };
    let counts: Vec<usize> = frames.iter().map(seen).collect();
    let best = counts.iter().copied().max().unwrap_or(0);
    let need = ((best * 4).div_ceil(5)).max(4);
    let usable: Vec<usize> = (0..frames.len()).filter(|&k| counts[k] >= need).collect();
    if usable.is_empty() {
        return Err(CalibrationError::NotEnoughFrames { usable: 0, need });
    }
    let n = usable.len().min(max);
    Ok((0..n).map(|i| usable[i * usable.len() / n]).collect())
}
