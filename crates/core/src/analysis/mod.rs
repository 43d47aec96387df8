//! Observability of a marker set (paper III.C–D, eq. 24) and error metrics (eq. 33).

mod metrics;
mod observability;

pub use metrics::{frobenius_rotation_error, marker_mae_mm};
pub use observability::{observability, ObservabilityReport};
