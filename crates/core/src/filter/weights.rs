//! Per-marker weights (eq. W1): marker `i` has noise `σᵢ² = σ²/wᵢ` with `σ²` the marker
//! variance in use (`marker_std²` times the adapted factor), as OpenSim's IK weighs marker `i`'s
//! squared error by `wᵢ`. A weight of 0 ignores the marker: every part of the filter reads it as
//! occluded.

use super::{Filter, FilterError};

/// Largest marker weight accepted (`σᵢ ≥ 10⁻³·σ`).
pub const MAX_MARKER_WEIGHT: f64 = 1e6;

impl Filter {
    /// Sets the weight of each marker (model marker order; default 1): marker `i`'s noise σ
    /// becomes `marker_std/√wᵢ` (eq. W1), and a weight of 0 ignores the marker. Weights must be
    /// finite and in `[0, MAX_MARKER_WEIGHT]`; on an error nothing changes.
    pub fn set_marker_weights(&mut self, weights: &[f64]) -> Result<(), FilterError> {
        let m = self.model.markers.len();
        if weights.len() != m {
            return Err(FilterError::SizeMismatch {
                what: "marker weights",
                expected: m,
                got: weights.len(),
            });
        }
        if weights.iter().any(|w| !w.is_finite()) {
            return Err(FilterError::NonFinite {
                what: "marker weights",
            });
        }
        if weights
            .iter()
            .any(|w| !(0.0..=MAX_MARKER_WEIGHT).contains(w))
        {
            return Err(FilterError::OutOfRange {
                what: "marker weights",
                bound: MAX_MARKER_WEIGHT,
            });
        }
        self.marker_weight.copy_from_slice(weights);
        self.ignores_markers = weights.contains(&0.0);
        Ok(())
    }

    /// The weight of each marker (model marker order).
    pub fn marker_weights(&self) -> &[f64] {
        &self.marker_weight
    }

    /// Runs `f` on the frame `z` with every marker of weight 0 read as occluded (NaN), in a
    /// buffer the filter owns (no allocation); `z` itself when no weight is 0.
    pub(super) fn with_weighted_frame<T>(
        &mut self,
        z: &[f64],
        f: impl FnOnce(&mut Filter, &[f64]) -> T,
    ) -> T {
        if !self.ignores_markers {
            return f(self, z);
        }
        let mut masked = std::mem::take(&mut self.masked_frame);
        masked.copy_from_slice(z);
        for (i, w) in self.marker_weight.iter().enumerate() {
            if *w == 0.0 {
                masked[3 * i..3 * i + 3].fill(f64::NAN);
            }
        }
        let out = f(self, &masked);
        self.masked_frame = masked;
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::filter::FilterConfig;
    use crate::model::builtin;
    use std::sync::Arc;

    fn filter() -> Filter {
        Filter::new(Arc::new(builtin::full_body()), FilterConfig::default()).unwrap()
    }

    #[test]
    fn bad_weights_are_refused_and_change_nothing() {
        let mut f = filter();
        let m = f.model().markers.len();
        let mut w = vec![1.0; m];
        assert!(matches!(
            f.set_marker_weights(&w[1..]),
            Err(FilterError::SizeMismatch { .. })
        ));
        w[2] = f64::NAN;
        assert!(matches!(
            f.set_marker_weights(&w),
            Err(FilterError::NonFinite { .. })
        ));
        w[2] = -1.0;
        assert!(matches!(
            f.set_marker_weights(&w),
            Err(FilterError::OutOfRange { .. })
        ));
        w[2] = 2.0 * MAX_MARKER_WEIGHT;
        assert!(f.set_marker_weights(&w).is_err());
        assert!(f.marker_weights().iter().all(|v| *v == 1.0));
    }
}
