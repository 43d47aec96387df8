//! Observability of a sensor layout (markers: paper III.C–D, eq. 24; with IMUs: the Lie
//! derivatives of gyroscope and accelerometer) and error metrics (eq. 33).

mod metrics;
mod naming;
mod observability;

pub use metrics::{frobenius_rotation_error, marker_mae_mm};
pub use observability::{
    observability, sensor_observability, ObservabilityOptions, ObservabilityReport,
    UnobservableDirection, DEFAULT_GRAVITY,
};
