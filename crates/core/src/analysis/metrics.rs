//! Error metrics of the paper.

use crate::lie::Mat3;

/// `D_F = ‖I − R_eᵀ·R_gt‖_F` (eq. 33): 0 for equal rotations, `2√2·sin(θ/2)` for an error angle θ.
pub fn frobenius_rotation_error(r_est: &Mat3, r_gt: &Mat3) -> f64 {
    (Mat3::identity() - r_est.transpose() * r_gt).norm()
}

/// Mean absolute marker error in millimetres over markers visible in both (NaN skipped):
/// mean of `‖p_est − p_meas‖`. Returns NaN when no marker is visible.
pub fn marker_mae_mm(estimated: &[f64], measured: &[f64]) -> f64 {
    let (mut sum, mut count) = (0.0, 0usize);
    for (e, z) in estimated.chunks_exact(3).zip(measured.chunks_exact(3)) {
        if e.iter().chain(z).all(|v| v.is_finite()) {
            let d = ((e[0] - z[0]).powi(2) + (e[1] - z[1]).powi(2) + (e[2] - z[2]).powi(2)).sqrt();
            sum += d;
            count += 1;
        }
    }
    if count == 0 {
        f64::NAN
    } else {
        1000.0 * sum / count as f64
    }
}
