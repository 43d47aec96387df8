//! Divergence detection and automatic re-initialisation ([`FilterConfig::auto_reinit`]).
//!
//! The EKF cannot come back from a state far from the truth: after a total occlusion of
//! `reinit_occlusion` seconds or more its prediction (constant acceleration for that long) and
//! its covariance (white jerk grows it as `t⁵`) are meaningless, and when the visible markers'
//! NIS stays far above its expectation the linearisation no longer holds. Then the marker update
//! re-initialises from the current frame instead ([`Filter::initialize_from_markers`]'s
//! Levenberg–Marquardt fit, started from the last pose that tracked and, unless that fit passes
//! its χ² test, from the zero pose and a branch-by-branch rebuild), counts it
//! ([`Filter::reinit_count`]) and flags the frame
//! ([`Filter::reinitialized`]).
//!
//! Divergence statistic: `m̄_k`, the mean NIS per coordinate of the visible markers that the
//! outlier screen did not identify as wrong (swaps, stuck markers; `E[m̄] = 1` for a consistent
//! filter). The filter is declared lost when `m̄_k > reinit_nis` on every frame for
//! `reinit_nis_time` seconds and more than half of those markers are above the gate (a lagging
//! limb or a few wrong markers never are).
//!
//! One limb can be lost while the rest tracks (its markers rejected or occluded for a while, then
//! the limb caught in a wrong configuration, e.g. the shoulder turned half round, that one EKF
//! step cannot leave). The same statistic over the markers below each moving joint `j` (eq. R1)
//! declares limb `j` lost after `reinit_nis_time` seconds; the topmost lost limb is then re-fitted
//! from the current frame alone (Levenberg–Marquardt on the limb's joints over its visible
//! markers from the starts of the branch rebuild, eq. I2), its rates set to zero and its rows of
//! `P` to the initial covariance, uncorrelated with the rest (eq. R2). It counts in
//! [`Filter::reinit_count`].
//!
//! [`FilterConfig::auto_reinit`]: super::FilterConfig::auto_reinit
//! [`Filter::initialize_from_markers`]: super::Filter::initialize_from_markers

use super::{Filter, MarkerStatus};
use crate::lie::Element;

/// State of the recovery logic (part of the filter state, copied by the transactions).
#[derive(Clone, Debug)]
pub(crate) struct Recovery {
    /// Time predicted since the last frame with a visible marker (s).
    pub occluded_for: f64,
    /// Time the divergence statistic has been above `reinit_nis` on every frame (s).
    pub lost_for: f64,
    /// Time predicted since the last marker update (s).
    pub since_update: f64,
    /// Re-initialisations so far.
    pub count: u64,
    /// Whether the last marker update re-initialised.
    pub last: bool,
    /// The configuration of the last frame that tracked (none before the first).
    pub last_good: Vec<Element>,
    /// Whether `last_good` holds a pose.
    pub has_good: bool,
    /// Per joint: time its limb's statistic (eq. R1) has been lost on every frame (s).
    pub limb_lost_for: Vec<f64>,
}

impl Recovery {
    pub fn new(q: &[Element]) -> Recovery {
        Recovery {
            occluded_for: 0.0,
            lost_for: 0.0,
            since_update: 0.0,
            count: 0,
            last: false,
            last_good: q.to_vec(),
            has_good: false,
            limb_lost_for: vec![0.0; q.len()],
        }
    }

    /// Copies `other` into `self` without allocating.
    pub fn copy_from(&mut self, other: &Recovery) {
        self.occluded_for = other.occluded_for;
        self.lost_for = other.lost_for;
        self.since_update = other.since_update;
        self.count = other.count;
        self.last = other.last;
        self.last_good.copy_from_slice(&other.last_good);
        self.has_good = other.has_good;
        self.limb_lost_for.copy_from_slice(&other.limb_lost_for);
    }
}

impl Filter {
    /// Credits a prediction of `dt` s to the recovery clocks.
    pub(super) fn recovery_predicted(&mut self, dt: f64) {
        self.recovery.since_update += dt;
        self.recovery.occluded_for += dt;
    }

    /// Before a marker update: whether to re-initialise from `z` instead (see the module docs).
    /// Needs nothing but `z`; the NIS part is decided by [`Filter::recovery_after_gate`].
    pub(super) fn recovery_wants_reinit_before(&self, z: &[f64]) -> bool {
        if !self.config.auto_reinit || !self.recovery.has_good {
            return false;
        }
        let visible = z
            .chunks_exact(3)
            .filter(|c| c.iter().all(|v| !v.is_nan()))
            .count();
        visible >= 3 && self.recovery.occluded_for >= self.config.reinit_occlusion
    }

    /// After the gate of a marker update: updates the divergence clock from the NIS of the
    /// visible markers; returns whether the filter is lost.
    pub(super) fn recovery_after_gate(&mut self) -> bool {
        let dt = std::mem::take(&mut self.recovery.since_update);
        let (lost, visible) = self.lost_statistic(0..self.model.markers.len());
        if visible == 0 {
            return false;
        }
        self.recovery.occluded_for = 0.0;
        if lost {
            self.recovery.lost_for += dt;
        } else {
            self.recovery.lost_for = 0.0;
        }
        self.limb_clocks(dt);
        self.config.auto_reinit
            && self.recovery.has_good
            && self.recovery.lost_for >= self.config.reinit_nis_time
    }

    /// The divergence statistic over `markers` (see the module docs): whether it says lost, and
    /// how many of them count (visible, not identified as wrong).
    fn lost_statistic(&self, markers: impl Iterator<Item = usize>) -> (bool, usize) {
        let (mut sum, mut visible, mut above) = (0.0, 0usize, 0usize);
        for i in markers {
            let (nis, status) = (self.stats.nis[i], self.stats.status[i]);
            // Markers identified as wrong (swaps, stuck) say nothing about the filter.
            let identified = status == MarkerStatus::Rejected && !self.screen.suspect[i];
            if status == MarkerStatus::Occluded || (identified && nis.is_finite()) {
                continue;
            }
            visible += 1;
            sum += if nis.is_finite() { nis } else { 1e300 };
            if nis.is_nan() || nis > self.config.gate_chi2 {
                above += 1;
            }
        }
        let lost = visible > 0
            && sum / (3.0 * visible as f64) > self.config.reinit_nis
            && 2 * above > visible;
        (lost, visible)
    }

    /// Eq. R1: advances each limb's lost clock by `dt` (the whole-body statistic over the
    /// markers below each moving joint that does not carry every marker).
    fn limb_clocks(&mut self, dt: f64) {
        let model = self.model.clone();
        let m = model.markers.len();
        for j in 0..model.joints.len() {
            let below = &model.subtree_markers[j];
            if model.joints[j].dof() == 0 || below.len() == m {
                self.recovery.limb_lost_for[j] = 0.0;
                continue;
            }
            let (lost, _) = self.lost_statistic(below.iter().copied());
            self.recovery.limb_lost_for[j] = if lost {
                self.recovery.limb_lost_for[j] + dt
            } else {
                0.0
            };
        }
    }

    /// Eq. R2: after a committed correction, re-fits the topmost limb lost for
    /// `reinit_nis_time` from `z` (see the module docs). Returns whether one was re-fitted.
    pub(super) fn recover_lost_limb(&mut self, z: &[f64]) -> bool {
        if !self.config.auto_reinit {
            return false;
        }
        let model = self.model.clone();
        let Some(j) = (0..model.joints.len())
            .find(|&j| self.recovery.limb_lost_for[j] >= self.config.reinit_nis_time)
        else {
            return false;
        };
        for k in 0..model.joints.len() {
            if model.link_path[model.joints[k].child].contains(&j) {
                self.recovery.limb_lost_for[k] = 0.0;
            }
        }
        if !self.refit_branch(j, z) {
            return false;
        }
        self.recovery.count += 1;
        true
    }

    /// After a successful marker update that tracked: remember the pose.
    pub(super) fn recovery_tracked(&mut self) {
        if self.recovery.lost_for == 0.0 {
            self.recovery.last_good.copy_from_slice(&self.q);
            self.recovery.has_good = true;
        }
    }

    /// Re-initialises from `z` (the last-good start first, see [`Filter::initialize_from_markers`])
    /// and records it. Returns the number of visible markers used.
    pub(super) fn reinitialize(&mut self, z: &[f64]) -> Result<usize, super::FilterError> {
        let start = self.recovery.last_good.clone();
        let report = self.initialize_inner(z, Some(&start))?;
        self.recovery.count += 1;
        self.recovery.last = true;
        self.recovery.lost_for = 0.0;
        self.recovery.occluded_for = 0.0;
        self.recovery.since_update = 0.0;
        let m = self.model.markers.len();
        for i in 0..m {
            let seen = z[3 * i..3 * i + 3].iter().all(|v| !v.is_nan());
            self.stats.status[i] = if seen {
                MarkerStatus::Used
            } else {
                MarkerStatus::Occluded
            };
            self.stats.nis[i] = f64::NAN;
        }
        self.stats.gate_suspended = false;
        Ok(report.visible)
    }

    /// Re-initialisations the filter did by itself ([`super::FilterConfig::auto_reinit`]).
    pub fn reinit_count(&self) -> u64 {
        self.recovery.count
    }

    /// Whether the last marker update re-initialised the filter from its frame instead of
    /// updating it.
    pub fn reinitialized(&self) -> bool {
        self.recovery.last
    }
}
