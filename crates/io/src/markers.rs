//! Marker trajectories in memory: labelled 3-D points sampled at a fixed rate.

use super::IoError;

/// Labelled marker positions sampled at a fixed rate.
///
/// `xyz` holds `frames × labels.len() × 3` values, frame-major: the position of marker `i` at
/// frame `k` is `xyz[3 * (k * labels.len() + i) ..][..3]`. Positions are in metres in the frame
/// of the recording (no axis change is made by the readers). An occluded sample is `NaN` in all
/// three coordinates. Frame `k` is at time `k / rate` seconds from the first frame.
///
/// The fields are public; the methods assume they are consistent
/// (`xyz.len() == 3 * frames * labels.len()`, `rate` finite and positive), which every reader
/// guarantees and [`MarkerTrajectory::new`] / [`MarkerTrajectory::check`] verify.
#[derive(Debug, Clone, PartialEq)]
pub struct MarkerTrajectory {
    /// Marker names, one per column.
    pub labels: Vec<String>,
    /// Sampling rate in Hz.
    pub rate: f64,
    /// Number of frames.
    pub frames: usize,
    /// Positions in metres, `frames × labels × 3`, `NaN` = occluded.
    pub xyz: Vec<f64>,
}

impl MarkerTrajectory {
    /// Builds a trajectory after checking that the parts fit together (see [`Self::check`]).
    pub fn new(
        labels: Vec<String>,
        rate: f64,
        frames: usize,
        xyz: Vec<f64>,
    ) -> Result<Self, IoError> {
        let t = MarkerTrajectory {
            labels,
            rate,
            frames,
            xyz,
        };
        t.check()?;
        Ok(t)
    }

    /// Checks the invariants the methods rely on: `xyz.len() == 3 · frames · labels.len()`
    /// and a finite, positive `rate`.
    pub fn check(&self) -> Result<(), IoError> {
        if !(self.rate.is_finite() && self.rate > 0.0) {
            return Err(IoError::new(format!(
                "marker trajectory rate {} Hz is not a positive number",
                self.rate
            )));
        }
        let want = self
            .frames
            .checked_mul(self.labels.len())
            .and_then(|n| n.checked_mul(3));
        if want != Some(self.xyz.len()) {
            return Err(IoError::new(format!(
                "marker trajectory holds {} values but {} frames × {} markers × 3 were declared",
                self.xyz.len(),
                self.frames,
                self.labels.len()
            )));
        }
        Ok(())
    }

    /// Number of markers (columns).
    pub fn markers(&self) -> usize {
        self.labels.len()
    }

    /// Time of frame `k` in seconds from the first frame (`k / rate`).
    pub fn time(&self, k: usize) -> f64 {
        k as f64 / self.rate
    }

    /// Duration from the first to the last frame in seconds (0 for fewer than two frames).
    pub fn duration(&self) -> f64 {
        self.frames.saturating_sub(1) as f64 / self.rate
    }

    /// The `3 · labels.len()` coordinates of frame `k`: `[x0, y0, z0, x1, y1, z1, …]`.
    ///
    /// # Panics
    /// If `k >= frames` (like slice indexing); [`Self::get_frame`] does not panic.
    pub fn frame(&self, k: usize) -> &[f64] {
        match self.get_frame(k) {
            Some(f) => f,
            None => panic!(
                "frame index {k} out of range for a trajectory of {} frames",
                self.frames
            ),
        }
    }

    /// The coordinates of frame `k`, or `None` when `k` is out of range.
    pub fn get_frame(&self, k: usize) -> Option<&[f64]> {
        if k >= self.frames {
            return None;
        }
        let n = 3 * self.labels.len();
        self.xyz.get(k * n..(k + 1) * n)
    }

    /// Position of marker `i` at frame `k` (`NaN`s when occluded), or `None` when either index is
    /// out of range.
    pub fn point(&self, k: usize, i: usize) -> Option<[f64; 3]> {
        if i >= self.labels.len() {
            return None;
        }
        let f = self.get_frame(k)?;
        Some([f[3 * i], f[3 * i + 1], f[3 * i + 2]])
    }

    /// Whether marker `i` is seen (all three coordinates finite) at frame `k`; `false` when out of
    /// range.
    pub fn is_visible(&self, k: usize, i: usize) -> bool {
        self.point(k, i)
            .is_some_and(|p| p.iter().all(|v| v.is_finite()))
    }

    /// Column of the marker named exactly `name` (first match), if present.
    pub fn label_index(&self, name: &str) -> Option<usize> {
        self.labels.iter().position(|l| l == name)
    }

    /// Fraction of marker samples (frame × marker) that are occluded, i.e. have any non-finite
    /// coordinate. 0 for an empty trajectory.
    pub fn occluded_fraction(&self) -> f64 {
        let samples = self.xyz.len() / 3;
        if samples == 0 {
            return 0.0;
        }
        let occluded = self
            .xyz
            .chunks_exact(3)
            .filter(|p| p.iter().any(|v| !v.is_finite()))
            .count();
        occluded as f64 / samples as f64
    }

    /// Marks samples whose three coordinates are exactly 0 as occluded (sets them to `NaN`) and
    /// returns how many there were. Some writers store a missing marker as `(0, 0, 0)` instead of
    /// leaving it empty (e.g. `L.Bicep` in the Hamner running TRC); the readers do not guess this.
    pub fn occlude_exact_zeros(&mut self) -> usize {
        let mut n = 0;
        for p in self.xyz.chunks_exact_mut(3) {
            if p.iter().all(|&v| v == 0.0) {
                p.fill(f64::NAN);
                n += 1;
            }
        }
        n
    }

    /// The trajectory sampled at `rate` Hz, starting at the same first frame (time 0).
    ///
    /// - When `self.rate / rate` is a whole number `n` (within 1e-9 relative), this takes every
    ///   `n`-th frame exactly: frames `0, n, 2n, …`, i.e. `ceil(frames / n)` frames, values copied
    ///   bit for bit (`n = 1` returns a copy).
    /// - Otherwise (a non-integer ratio, or upsampling) it interpolates linearly between the two
    ///   neighbouring source frames at the times `j / rate` that do not pass the last source frame,
    ///   so the result has `floor((frames − 1) · rate / self.rate) + 1` frames. A sample whose
    ///   neighbour is occluded (`NaN`) is `NaN`: occlusion spreads to every output instant that
    ///   touches it and is never bridged. An output instant that falls on a source frame (within
    ///   1e-9 frame) copies that frame.
    ///
    /// # Panics
    /// If `rate` or `self.rate` is not finite and positive (a programming error, not bad input).
    pub fn resample(&self, rate: f64) -> MarkerTrajectory {
        assert!(
            rate.is_finite() && rate > 0.0,
            "resample: target rate {rate} Hz must be finite and positive"
        );
        assert!(
            self.rate.is_finite() && self.rate > 0.0,
            "resample: source rate {} Hz must be finite and positive",
            self.rate
        );
        let n = 3 * self.labels.len();
        let ratio = self.rate / rate;
        let step = ratio.round();
        if step >= 1.0 && (ratio - step).abs() <= 1e-9 * ratio {
            let step = step as usize;
            let frames = self.frames.div_ceil(step);
            let mut xyz = Vec::with_capacity(frames * n);
            for k in (0..self.frames).step_by(step) {
                xyz.extend_from_slice(&self.xyz[k * n..(k + 1) * n]);
            }
            return MarkerTrajectory {
                labels: self.labels.clone(),
                rate,
                frames,
                xyz,
            };
        }
        if self.frames == 0 {
            return MarkerTrajectory {
                labels: self.labels.clone(),
                rate,
                frames: 0,
                xyz: Vec::new(),
            };
        }
        let last = (self.frames - 1) as f64;
        // Number of output instants j with j·ratio ≤ last (tolerant to rounding).
        let frames = ((last / ratio) + 1e-9).floor() as usize + 1;
        let mut xyz = Vec::with_capacity(frames * n);
        for j in 0..frames {
            let s = (j as f64 * ratio).min(last);
            let mut k0 = s.floor();
            let mut w = s - k0;
            if w > 1.0 - 1e-9 {
                k0 += 1.0;
                w = 0.0;
            }
            let k0 = (k0 as usize).min(self.frames - 1);
            let a = &self.xyz[k0 * n..(k0 + 1) * n];
            if w <= 1e-9 || k0 + 1 >= self.frames {
                xyz.extend_from_slice(a);
            } else {
                let b = &self.xyz[(k0 + 1) * n..(k0 + 2) * n];
                xyz.extend(a.iter().zip(b).map(|(&a, &b)| a + w * (b - a)));
            }
        }
        MarkerTrajectory {
            labels: self.labels.clone(),
            rate,
            frames,
            xyz,
        }
    }

    /// The trajectory with its columns reordered to `labels`: column `j` of the result is the
    /// marker named `labels[j]` (first match), or all-`NaN` (never seen) when this trajectory has
    /// no such marker. A name may be asked for more than once. Rate and frames are unchanged.
    pub fn select(&self, labels: &[&str]) -> MarkerTrajectory {
        let n = 3 * self.labels.len();
        let src: Vec<Option<usize>> = labels.iter().map(|l| self.label_index(l)).collect();
        let mut xyz = Vec::with_capacity(self.frames * 3 * labels.len());
        for k in 0..self.frames {
            let f = &self.xyz[k * n..(k + 1) * n];
            for s in &src {
                match s {
                    Some(i) => xyz.extend_from_slice(&f[3 * i..3 * i + 3]),
                    None => xyz.extend_from_slice(&[f64::NAN; 3]),
                }
            }
        }
        MarkerTrajectory {
            labels: labels.iter().map(|l| l.to_string()).collect(),
            rate: self.rate,
            frames: self.frames,
            xyz,
        }
    }

    /// Names in `labels` that this trajectory does not have (what [`Self::select`] fills with
    /// `NaN`).
    pub fn missing_labels(&self, labels: &[&str]) -> Vec<String> {
        labels
            .iter()
            .filter(|l| self.label_index(l).is_none())
            .map(|l| l.to_string())
            .collect()
    }

    /// Gap filling: this (measured) trajectory with every occluded sample replaced by the same
    /// sample of `predicted` (same labels, rate and frames, e.g. a filter's estimates) plus the
    /// measured − predicted offset at the gap's edges, linearly interpolated across the gap
    /// (eq. G1: `p̂ₖ = predₖ + (1−s)·r_a + s·r_b`, `s` the fraction of the gap elapsed, `r_a`/`r_b`
    /// the offsets on the last seen frame before / first after; one edge: its offset; none:
    /// zero), so a model marker placed a little off its measured marker does not jump at the
    /// gap. Returns per sample (`frames × labels`, frame-major) whether it was filled. Samples
    /// occluded in both stay `NaN` and are not flagged.
    pub fn gap_filled(
        &self,
        predicted: &MarkerTrajectory,
    ) -> Result<(MarkerTrajectory, Vec<bool>), IoError> {
        self.gap_filled_in_frames(predicted, None)
    }

    /// [`Self::gap_filled`] with the edge offsets carried in each marker's own (segment) frame:
    /// `rotations[k · labels + i]` is the world rotation of the body marker `i` sits on at frame
    /// `k` (e.g. `world_R_link` from the filter's estimate), and eq. G1 becomes
    /// `p̂ₖ = predₖ + Rₖ·((1−s)·R_aᵀ·r_a + s·R_bᵀ·r_b)`, so the offset turns with the segment.
    pub fn gap_filled_in_frames(
        &self,
        predicted: &MarkerTrajectory,
        rotations: Option<&[lgekf_core::lie::Mat3]>,
    ) -> Result<(MarkerTrajectory, Vec<bool>), IoError> {
        self.fill(predicted, None, rotations, None)
    }

    /// Two-way gap filling from a forward pass and a backward pass (a filter run over
    /// [`Self::reversed`], its output reversed back), each with optional segment rotations:
    /// `p̂ₖ = (1−s)·(fwdₖ + R^f_k·r^f_a) + s·(bwdₖ + R^b_k·r^b_b)` (eq. G2), each pass corrected
    /// by its own offset at the edge it starts from, blended by the fraction `s` of the gap
    /// elapsed; a gap open at one end uses the pass that reaches it from the other.
    pub fn gap_filled_two_way(
        &self,
        forward: &MarkerTrajectory,
        backward: &MarkerTrajectory,
        rotations: Option<(&[lgekf_core::lie::Mat3], &[lgekf_core::lie::Mat3])>,
    ) -> Result<(MarkerTrajectory, Vec<bool>), IoError> {
        self.fill(
            forward,
            Some(backward),
            rotations.map(|r| r.0),
            rotations.map(|r| r.1),
        )
    }

    /// Gap filling from the marker's own segment (what commercial "rigid body" fills do), with
    /// [`Self::gap_filled_in_frames`] where that is impossible: `segments[i]` names the segment
    /// (link) of marker `i`. At a gap frame `f`, the segment's other markers seen both at `f` and
    /// at an edge frame `e` (the last seen before the gap, the first after) carry the marker from
    /// `e` to `f` rigidly: `p̂_f = R·(p_e − c_e) + c_f` (eq. G3), `c` their centroids, `R` their
    /// best rotation (Kabsch, SVD) when there are three or more not on one line, else the
    /// segment's rotation `R_f·R_eᵀ` from `rotations` (one or two such markers); the estimates
    /// from both edges are blended by the fraction `s` of the gap elapsed, `(1−s)·p̂^a + s·p̂^b`.
    /// A sample with no such marker at either edge takes the filter's fill (eq. G1).
    pub fn gap_filled_by_segments(
        &self,
        predicted: &MarkerTrajectory,
        rotations: Option<&[lgekf_core::lie::Mat3]>,
        segments: &[usize],
    ) -> Result<(MarkerTrajectory, Vec<bool>), IoError> {
        use lgekf_core::lie::{Mat3, Vec3, SO3};
        let m = self.labels.len();
        if segments.len() != m {
            return Err(IoError::new(format!(
                "gap filling: {} segment indices for {m} markers",
                segments.len()
            )));
        }
        let (mut out, filled) = self.fill(predicted, None, rotations, None)?;
        let at = |k: usize, i: usize| -> Option<Vec3> {
            let p = &self.xyz[3 * (k * m + i)..3 * (k * m + i) + 3];
            p.iter()
                .all(|v| v.is_finite())
                .then(|| Vec3::new(p[0], p[1], p[2]))
        };
        // Eq. G3 from edge `e` to frame `f` for marker `i`.
        let carry = |i: usize, e: usize, f: usize| -> Option<Vec3> {
            let pe = at(e, i)?;
            let pairs: Vec<(Vec3, Vec3)> = (0..m)
                .filter(|&j| j != i && segments[j] == segments[i])
                .filter_map(|j| Some((at(e, j)?, at(f, j)?)))
                .collect();
            if pairs.is_empty() {
                return None;
            }
            let n = pairs.len() as f64;
            let ce = pairs.iter().map(|p| p.0).sum::<Vec3>() / n;
            let cf = pairs.iter().map(|p| p.1).sum::<Vec3>() / n;
            let mut h = Mat3::zeros();
            for (a, b) in &pairs {
                h += (b - cf) * (a - ce).transpose();
            }
            let spread = h.singular_values();
            let mut sorted = [spread[0], spread[1], spread[2]];
            sorted.sort_by(|a, b| b.total_cmp(a));
            // Three or more markers spanning a plane (second singular value above (5 mm)²): the
            // rotation of the segment's markers (Wahba: the rotation nearest to `h`).
            let r = if pairs.len() >= 3 && sorted[1] > 25e-6 {
                *SO3::from_matrix(&h).matrix()
            } else {
                let r = rotations?;
                r[f * m + i] * r[e * m + i].transpose()
            };
            Some(r * (pe - ce) + cf)
        };
        for i in 0..m {
            let mut k = 0;
            while k < self.frames {
                if at(k, i).is_some() {
                    k += 1;
                    continue;
                }
                let start = k;
                while k < self.frames && at(k, i).is_none() {
                    k += 1;
                }
                let (edge_a, edge_b) = (start.checked_sub(1), (k < self.frames).then_some(k));
                let len = (k - start + 1) as f64;
                for f in start..k {
                    let s = (f - start + 1) as f64 / len;
                    let a = edge_a.and_then(|e| carry(i, e, f));
                    let b = edge_b.and_then(|e| carry(i, e, f));
                    let v = match (a, b) {
                        (Some(a), Some(b)) => a * (1.0 - s) + b * s,
                        (Some(a), None) | (None, Some(a)) => a,
                        (None, None) => continue,
                    };
                    out.xyz[3 * (f * m + i)..3 * (f * m + i) + 3].copy_from_slice(v.as_slice());
                }
            }
        }
        let filled = filled
            .iter()
            .enumerate()
            .map(|(n, &f)| f || (at(n / m, n % m).is_none() && out.xyz[3 * n].is_finite()))
            .collect();
        Ok((out, filled))
    }

    /// The recording played backwards (frame `k` becomes frame `frames − 1 − k`).
    pub fn reversed(&self) -> MarkerTrajectory {
        let n = 3 * self.labels.len();
        let mut xyz = Vec::with_capacity(self.xyz.len());
        for k in (0..self.frames).rev() {
            xyz.extend_from_slice(&self.xyz[k * n..(k + 1) * n]);
        }
        MarkerTrajectory {
            xyz,
            ..self.clone()
        }
    }

    fn fill(
        &self,
        predicted: &MarkerTrajectory,
        backward: Option<&MarkerTrajectory>,
        rotations: Option<&[lgekf_core::lie::Mat3]>,
        back_rotations: Option<&[lgekf_core::lie::Mat3]>,
    ) -> Result<(MarkerTrajectory, Vec<bool>), IoError> {
        use lgekf_core::lie::{Mat3, Vec3};
        let n = self.frames * self.labels.len();
        if rotations.is_some_and(|r| r.len() != n) || back_rotations.is_some_and(|r| r.len() != n) {
            return Err(IoError::new(
                "gap filling: one rotation per marker sample is needed",
            ));
        }
        for p in std::iter::once(predicted).chain(backward) {
            if p.labels != self.labels || p.frames != self.frames {
                return Err(IoError::new(format!(
                    "gap filling needs predictions for the same {} markers × {} frames (got {} × \
                     {})",
                    self.labels.len(),
                    self.frames,
                    p.labels.len(),
                    p.frames
                )));
            }
        }
        let m = self.labels.len();
        let rot = |r: Option<&[Mat3]>, k: usize, i: usize| -> Mat3 {
            r.map_or(Mat3::identity(), |r| r[k * m + i])
        };
        let at = |t: &MarkerTrajectory, k: usize, i: usize| -> Option<Vec3> {
            let p = &t.xyz[3 * (k * m + i)..3 * (k * m + i) + 3];
            p.iter()
                .all(|v| v.is_finite())
                .then(|| Vec3::new(p[0], p[1], p[2]))
        };
        // Offset of a pass at an edge frame, in the marker's segment frame.
        let offset = |t: &MarkerTrajectory, r: Option<&[Mat3]>, k: usize, i: usize| {
            Some(rot(r, k, i).transpose() * (at(self, k, i)? - at(t, k, i)?))
        };
        let mut out = self.clone();
        let mut filled = vec![false; n];
        for i in 0..m {
            let mut k = 0;
            while k < self.frames {
                if at(self, k, i).is_some() {
                    k += 1;
                    continue;
                }
                let start = k;
                while k < self.frames && at(self, k, i).is_none() {
                    k += 1;
                }
                let edge_a = start.checked_sub(1);
                let edge_b = (k < self.frames).then_some(k);
                let len = (k - start + 1) as f64;
                for f in start..k {
                    let s = (f - start + 1) as f64 / len;
                    let fwd = at(predicted, f, i).map(|p| {
                        let ra = edge_a.and_then(|e| offset(predicted, rotations, e, i));
                        let rb = edge_b.and_then(|e| offset(predicted, rotations, e, i));
                        let r = match (ra, rb, backward) {
                            (Some(a), _, Some(_)) => a,
                            (Some(a), Some(b), None) => a * (1.0 - s) + b * s,
                            (Some(a), None, None) | (None, Some(a), None) => a,
                            _ => Vec3::zeros(),
                        };
                        p + rot(rotations, f, i) * r
                    });
                    let bwd = backward.and_then(|bp| {
                        let p = at(bp, f, i)?;
                        let r = edge_b
                            .and_then(|e| offset(bp, back_rotations, e, i))
                            .unwrap_or_else(Vec3::zeros);
                        Some(p + rot(back_rotations, f, i) * r)
                    });
                    let v = match (fwd, bwd, edge_a, edge_b) {
                        (Some(a), Some(b), Some(_), Some(_)) => a * (1.0 - s) + b * s,
                        (Some(a), _, Some(_), None) | (Some(a), None, _, _) => a,
                        (_, Some(b), _, _) => b,
                        (None, None, _, _) => continue,
                    };
                    out.xyz[3 * (f * m + i)..3 * (f * m + i) + 3].copy_from_slice(v.as_slice());
                    filled[f * m + i] = true;
                }
            }
        }
        Ok((out, filled))
    }
}
