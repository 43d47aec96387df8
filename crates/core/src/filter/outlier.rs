//! Outlier handling of the marker update: tells a lagging limb from a wrong marker.
//!
//! The χ² gate on the innovation alone cannot: a limb the filter lags (fast motion the
//! constant-acceleration model did not predict) has large innovations exactly like a wrong
//! marker, and rejecting it lets the lag grow until the limb is lost. The innovation only makes a
//! marker a *suspect*; a suspect is rejected only on evidence that the marker, not the state, is
//! wrong (detection–identification, in the spirit of Teunissen's DIA procedure for Kalman filters):
//!
//! 1. **Suspect**: `NIS_i = y_iᵀS_i⁻¹y_i > gate_chi2` (eq. 11's `S_i`). A NIS that is not finite
//!    is an outlier outright (it never passes a gate).
//! 2. **Label swap / ghost of another marker**: a suspect that was seen inside the gate in the
//!    last frame (not at a start or after an occlusion, when gates are wide) now lies inside the gate of another visible marker `j`'s prediction, `(z_i − h_j)ᵀS_j⁻¹(z_i − h_j) ≤ gate_chi2`,
//!    or it and another marker jumped onto each other's tracks (`‖z_i − z_j⁻‖ < ‖z_i − z_i⁻‖/4`
//!    and `‖z_j − z_i⁻‖ < ‖z_j − z_j⁻‖/4`, `⁻` the last frame): it is that marker's position, so it is rejected (both markers of a swap are), and
//!    stays latched as swapped while above the gate, for at most [`SWAP_LATCH`] seconds.
//! 3. **Stuck marker**: any visible marker whose three coordinates repeat the previous frame's
//!    bit for bit while some other visible marker changed (a real, noisy marker never does).
//! 4. **Post-fit consensus**: one trial update with every visible marker but those of 1–3
//!    (eqs. 9–11 in information form, the covariance not committed), then the linearised post-fit
//!    residual `r_i = y_i − H_i·ν` of each remaining suspect. A limb the filter lags is explained
//!    by the fit, its markers moving together with their joints: `‖r_i‖²/σ² ≤ gate_chi2` (σ² the
//!    marker variance in use, the upper bound of `Cov(r_i) = R − H_iP⁺H_iᵀ`), and the suspect is
//!    used. A marker that no pose near the prediction explains together with the others on its
//!    limb (a ghost, a teleport, a marker stuck while its limb moves) keeps a residual of its own
//!    and is rejected. The final update then runs on the accepted markers. When this would leave
//!    out as many suspects as it keeps markers, or more, the filter is far off, not the markers wrong, and
//!    every suspect is used.
//!
//! Why this cannot starve a limb: a marker is left out only when its own residual survives a fit
//! in which it took part, so a limb whose markers all move together is fitted and used however far
//! it lags; and a rejected marker's branch accumulates process noise every frame (`S_i` grows),
//! so the fit reaches it more easily in the next frame.
//!
//! Cost: steps 1–3 are O(markers) (step 2 O(suspects × markers)); step 4 runs only on frames
//! with a suspect left, one uncommitted correction (the `p×p` factorisations, no `n×n` work).
//! No allocation.

use nalgebra::Vector3;

use super::{Filter, FilterError, MarkerStatus};
use crate::model::Model;

/// Prior inflation of the trial fit of step 4 (a power of two, so that scaling `P` there and back
/// is exact): the trial trusts the prediction 2¹³ ≈ 8000 times less (σ ≈ 90 times wider).
const TRIAL_INFLATION: f64 = 8192.0;
/// Longest a label swap stays latched (s): a marker latched longer is judged afresh (a false
/// latch cannot starve its limb for more than this).
const SWAP_LATCH: f64 = 2.0;
/// Tolerance of step 4: the post-fit residual may keep this fraction of the innovation (the
/// fit is a Gauss–Newton step; a limb lagging by 0.2 rad leaves a few per cent). A ghost keeps
/// `1 − h_ii` of its innovation (`h_ii` its leverage in the fit: about 0.5 for a marker among
/// four on a rigid link).
const TIGHT_TOLERANCE: f64 = 0.2;
/// Above this fraction after one linear step the suspect is an outlier outright; between the
/// two, a second (relinearised) step decides.
const LOOSE_TOLERANCE: f64 = 0.6;

/// Per-frame memory of the outlier screen (the stuck-marker test), staged like the noise
/// adaptation: only a successful update moves it on.
#[derive(Clone, Debug)]
pub(crate) struct Screen {
    /// The last committed frame's measurements (`3·markers`, NaN = none).
    prev_z: Vec<f64>,
    /// This frame's measurements, staged until the update succeeds.
    cur_z: Vec<f64>,
    /// Per marker: a suspect of this frame (step 1) that steps 2–3 did not already reject.
    pub suspect: Vec<bool>,
    /// Per marker: it was above the gate in the last committed frame (step 5).
    prev_above: Vec<bool>,
    /// This frame's `prev_above`, staged.
    cur_above: Vec<bool>,
    /// Per marker: how long (s) it has been latched as a label swap (0 = not latched).
    swapped: Vec<f64>,
    /// This frame's `swapped`, staged.
    cur_swapped: Vec<f64>,
    /// Per marker: index into the moving joints of the joint nearest above its link (its
    /// support is the markers below that joint); `usize::MAX` for a marker on the root.
    support_of: Vec<usize>,
    /// Markers the χ² gate alone would have rejected but the post-fit test accepted (last frame).
    pub released: usize,
    /// Per suspect: `‖y_i‖` at the prediction (scratch of step 4).
    y_norm: Vec<f64>,
    /// Per suspect: step 4's verdict (scratch).
    verdict: Vec<Verdict>,
}

impl Screen {
    pub fn new(model: &Model) -> Screen {
        let markers = model.markers.len();
        let moving: Vec<usize> = model.moving_joints().collect();
        let support_of = model
            .markers
            .iter()
            .map(|mk| {
                model.link_path[mk.link]
                    .last()
                    .and_then(|j| moving.iter().position(|m| m == j))
                    .unwrap_or(usize::MAX)
            })
            .collect();
        Screen {
            prev_z: vec![f64::NAN; 3 * markers],
            cur_z: vec![f64::NAN; 3 * markers],
            suspect: vec![false; markers],
            prev_above: vec![false; markers],
            cur_above: vec![false; markers],
            swapped: vec![0.0; markers],
            cur_swapped: vec![0.0; markers],
            support_of,
            released: 0,
            y_norm: vec![0.0; markers],
            verdict: vec![Verdict::Outlier; markers],
        }
    }

    /// A screen for no markers (placeholder).
    pub fn empty() -> Screen {
        Screen {
            prev_z: Vec::new(),
            cur_z: Vec::new(),
            suspect: Vec::new(),
            prev_above: Vec::new(),
            cur_above: Vec::new(),
            swapped: Vec::new(),
            cur_swapped: Vec::new(),
            support_of: Vec::new(),
            released: 0,
            y_norm: Vec::new(),
            verdict: Vec::new(),
        }
    }

    /// Copies `other` (same model) into `self` without allocating.
    pub fn copy_from(&mut self, other: &Screen) {
        self.prev_z.copy_from_slice(&other.prev_z);
        self.cur_z.copy_from_slice(&other.cur_z);
        self.suspect.copy_from_slice(&other.suspect);
        self.prev_above.copy_from_slice(&other.prev_above);
        self.cur_above.copy_from_slice(&other.cur_above);
        self.swapped.copy_from_slice(&other.swapped);
        self.cur_swapped.copy_from_slice(&other.cur_swapped);
        self.support_of.copy_from_slice(&other.support_of);
        self.released = other.released;
        self.y_norm.copy_from_slice(&other.y_norm);
        self.verdict.copy_from_slice(&other.verdict);
    }

    /// Forgets the previous frame (re-initialisation).
    pub fn reset(&mut self) {
        self.prev_z.fill(f64::NAN);
        self.prev_above.fill(false);
        self.swapped.fill(0.0);
    }

    /// The update succeeded: this frame becomes the previous one.
    pub fn commit(&mut self) {
        std::mem::swap(&mut self.prev_z, &mut self.cur_z);
        std::mem::swap(&mut self.prev_above, &mut self.cur_above);
        std::mem::swap(&mut self.swapped, &mut self.cur_swapped);
    }
}

impl Filter {
    /// Steps 1–3 on the statuses the gate left (`Rejected` = NIS above the gate): non-finite
    /// NIS, label swaps and stuck markers stay rejected; the other suspects are marked in
    /// `screen.suspect` (status `Rejected` until step 4 decides). Needs `ws.s3`, `ws.y` and the
    /// predictions in `data.marker_world`.
    pub(super) fn screen_hard_outliers(&mut self, z: &[f64]) {
        let m = self.model.markers.len();
        let gate = self.config.gate_chi2;
        self.screen.cur_z.copy_from_slice(z);
        self.screen.released = 0;
        let prev = &self.screen.prev_z;
        let frame_moved =
            (0..3 * m).any(|k| z[k].is_finite() && prev[k].is_finite() && z[k] != prev[k]);
        let dt = self.recovery.since_update;
        for i in 0..m {
            self.screen.suspect[i] = false;
            let status = self.stats.status[i];
            self.screen.cur_above[i] = status == MarkerStatus::Rejected;
            self.screen.cur_swapped[i] = 0.0;
            if status == MarkerStatus::Occluded {
                continue;
            }
            let zi = Vector3::new(z[3 * i], z[3 * i + 1], z[3 * i + 2]);
            // Step 3 for every visible marker: a used stuck marker would pull its limb back.
            let stuck =
                frame_moved && (0..3).all(|e| z[3 * i + e] == self.screen.prev_z[3 * i + e]);
            if stuck {
                self.stats.status[i] = MarkerStatus::Rejected;
                continue;
            }
            // Step 2: a label swap starts where z_i jumps onto another marker's last track; it
            // stays latched (at most SWAP_LATCH seconds, whatever the NIS: the limb drifts
            // while its marker is out) until z_i jumps back.
            let above = status == MarkerStatus::Rejected;
            let latched = self.screen.swapped[i] > 0.0 && self.screen.swapped[i] + dt <= SWAP_LATCH;
            // An onset needs a last frame in which the marker was seen inside the gate (at a
            // start or after an occlusion there is none: a far-off start would otherwise see
            // its markers inside each other's wide gates, "swapped").
            let seen_before = self.screen.prev_z[3 * i].is_finite();
            let onset =
                above && seen_before && self.stats.nis[i].is_finite() && !self.screen.prev_above[i];
            // Latched: until the labels jump back. A new latch only on a mutual jump; a
            // measurement inside another marker's gate is rejected for this frame only (an
            // onset: a filter that has been off for a while, e.g. in a mirrored pose, sees its
            // markers "swapped"). The O(m) searches run only for these markers.
            let (swap, latch) = if latched {
                let jumped = self.jumped_onto_another(i, &zi);
                (!jumped, !jumped)
            } else if onset && self.jumped_onto_another(i, &zi) {
                (true, true)
            } else {
                (onset && self.is_another_markers(i, &zi, gate), false)
            };
            if swap {
                self.screen.cur_swapped[i] = match (latch, latched) {
                    (true, true) => self.screen.swapped[i] + dt,
                    (true, false) => dt.max(f64::MIN_POSITIVE),
                    _ => 0.0,
                };
                self.stats.status[i] = MarkerStatus::Rejected;
                continue;
            }
            if !above || !self.stats.nis[i].is_finite() {
                continue;
            }
            self.screen.suspect[i] = true;
        }
    }

    /// Whether markers `i` and some `j` exchanged labels since the last frame: each now lies
    /// much nearer (a quarter of the distance or less) to the other's last measurement than to
    /// its own (one marker alone passing another's old position is fast motion, not a swap).
    fn jumped_onto_another(&self, i: usize, zi: &Vector3<f64>) -> bool {
        let (prev, cur) = (&self.screen.prev_z, &self.screen.cur_z);
        let at = |v: &[f64], k: usize| Vector3::new(v[3 * k], v[3 * k + 1], v[3 * k + 2]);
        let finite = |v: &Vector3<f64>| v.iter().all(|x| x.is_finite());
        let own = at(prev, i);
        if !finite(&own) {
            return false;
        }
        let d_own = (zi - own).norm();
        (0..self.model.markers.len()).any(|j| {
            let (pj, zj) = (at(prev, j), at(cur, j));
            j != i
                && finite(&pj)
                && finite(&zj)
                && 4.0 * (zi - pj).norm() < d_own
                && 4.0 * (zj - own).norm() < (zj - pj).norm()
        })
    }

    /// Whether `zi` (marker `i`'s measurement) lies inside the gate of another visible marker's
    /// prediction (step 2).
    fn is_another_markers(&self, i: usize, zi: &Vector3<f64>, gate: f64) -> bool {
        (0..self.model.markers.len()).any(|j| {
            if j == i || self.stats.status[j] == MarkerStatus::Occluded {
                return false;
            }
            let s = &self.marker_ws.S[j];
            let d = zi - self.data.marker_world[j];
            // ‖d‖² ≤ gate·λ_max(S_j) is necessary; tr(S_j) bounds λ_max.
            if d.norm_squared() > gate * s.trace() {
                return false;
            }
            s.try_inverse().is_some_and(|si| d.dot(&(si * d)) <= gate)
        })
    }

    /// Steps 4–5 (EKF marker update): when suspects remain, a trial correction with them under
    /// a prior inflated by [`TRIAL_INFLATION`], then their post-fit residuals and support decide
    /// (a second, relinearised trial step for residuals between the two tolerances). Needs the
    /// linearisation at the prediction (twists, `data.marker_world`, `ws.y`) and leaves it so.
    /// Returns the number of markers used.
    pub(super) fn screen_post_fit(&mut self, z: &[f64], used: usize) -> Result<usize, FilterError> {
        let m = self.model.markers.len();
        if !self.screen.suspect.iter().any(|&s| s) {
            return Ok(used);
        }
        for i in 0..m {
            if self.screen.suspect[i] {
                self.stats.status[i] = MarkerStatus::Used;
                self.screen.y_norm[i] = Vector3::new(
                    self.marker_ws.y[3 * i],
                    self.marker_ws.y[3 * i + 1],
                    self.marker_ws.y[3 * i + 2],
                )
                .norm();
            }
        }
        self.inflated_trial()?;
        let mut ambiguous = false;
        for i in 0..m {
            if self.screen.suspect[i] {
                let r2 = self.post_fit_residual2(i);
                self.screen.verdict[i] = self.verdict(i, r2, false);
                ambiguous |= self.screen.verdict[i] == Verdict::Ambiguous;
            }
        }
        if ambiguous {
            // Gauss–Newton step 2 of the trial from μ⁻·Exp(ν₁), then back to the prediction.
            self.relinearise_markers(z);
            let second = self.inflated_trial();
            if second.is_ok() {
                for i in 0..m {
                    if self.screen.suspect[i] && self.screen.verdict[i] == Verdict::Ambiguous {
                        let r2 = self.post_fit_residual2(i);
                        self.screen.verdict[i] = self.verdict(i, r2, true);
                    }
                }
            }
            self.linearise_at_prediction(z);
            second?;
        }
        let mut accepted = 0;
        for i in 0..m {
            if !self.screen.suspect[i] {
                continue;
            }
            // Step 5: a marker without a second visible marker below its joint is always
            // explained by the fit; it is used when it was above the gate last frame too.
            let supported = self.screen.support_of[i] != usize::MAX
                && self.model.subtree_markers[self.screen.support_of[i]]
                    .iter()
                    .any(|&k| k != i && self.stats.status[k] != MarkerStatus::Occluded);
            if self.screen.verdict[i] == Verdict::Explained
                && (supported || self.screen.prev_above[i])
            {
                accepted += 1;
            } else {
                self.stats.status[i] = MarkerStatus::Rejected;
            }
        }
        // Outliers are a minority: when the post-fit test would leave out as many suspects as
        // the markers it keeps, or more (inliers and accepted suspects), the filter is far off (a start
        // from far away, a recovery), not the markers wrong; use them all.
        let suspects = self.screen.suspect.iter().filter(|&&s| s).count();
        if suspects - accepted >= used + accepted {
            for i in 0..m {
                if self.screen.suspect[i] {
                    self.stats.status[i] = MarkerStatus::Used;
                }
            }
            accepted = suspects;
        }
        self.screen.released = accepted;
        self.stats.gate_suspended = accepted > 0;
        Ok(used + accepted)
    }

    /// One information-form correction into `ν` over the used markers with `P[:, θ]`
    /// inflated by [`TRIAL_INFLATION`] (only these columns enter ν; exact both ways).
    fn inflated_trial(&mut self) -> Result<(), FilterError> {
        let (p, n) = (self.model.dof, self.P.nrows());
        self.P.as_mut_slice()[..n * p]
            .iter_mut()
            .for_each(|v| *v *= TRIAL_INFLATION);
        self.nu.fill(0.0);
        let trial = self.information_correction(false);
        self.P.as_mut_slice()[..n * p]
            .iter_mut()
            .for_each(|v| *v *= 1.0 / TRIAL_INFLATION);
        trial
    }

    /// `‖r_i‖²` with `r_i = y_i − E_i·(G·ν)`, the linearised post-fit residual of marker `i` at
    /// the current linearisation.
    pub(super) fn post_fit_residual2(&self, i: usize) -> f64 {
        let ws = &self.marker_ws;
        let l = self.model.markers[i].link;
        let mut gn = nalgebra::Vector6::zeros();
        for &c in &self.model.path_columns[l] {
            gn += ws.G.column(c) * self.nu[c];
        }
        let fitted = crate::kinematics::marker_selector(&self.data.marker_world[i]) * gn;
        (0..3).map(|e| (ws.y[3 * i + e] - fitted[e]).powi(2)).sum()
    }

    /// Step 4's verdict on a squared post-fit residual `r2` of marker `i`.
    fn verdict(&self, i: usize, r2: f64, last: bool) -> Verdict {
        let noise = self.config.gate_chi2 * self.marker_var_of(i);
        let y = self.screen.y_norm[i];
        if r2 <= noise + (TIGHT_TOLERANCE * y).powi(2) {
            Verdict::Explained
        } else if !last && r2 <= noise + (LOOSE_TOLERANCE * y).powi(2) {
            Verdict::Ambiguous
        } else {
            Verdict::Outlier
        }
    }

    /// Forward kinematics, marker positions, twists and residuals `y = z − h` at the prediction.
    fn linearise_at_prediction(&mut self, z: &[f64]) {
        let model = self.model.clone();
        crate::kinematics::forward_kinematics(&model, &mut self.data, &self.q);
        crate::kinematics::marker_positions(&model, &mut self.data);
        self.link_jacobians(false);
        for i in 0..model.markers.len() {
            if self.stats.status[i] != MarkerStatus::Occluded {
                let h = self.data.marker_world[i];
                for e in 0..3 {
                    self.marker_ws.y[3 * i + e] = z[3 * i + e] - h[e];
                }
            }
        }
    }
}

/// Step 4's decision on one suspect.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Verdict {
    /// The fit explains it (a lagging limb).
    Explained,
    /// Between the tolerances after one linear step: decided by a relinearised second step.
    Ambiguous,
    /// A residual of its own (a wrong marker).
    Outlier,
}
