//! Rank test of the stacked marker Jacobian (eq. 24), markers on joint axes (III.D), and the
//! observability of a layout with gyroscopes and accelerometers from their Lie derivatives.
//!
//! With IMUs the measurement depends on the rates, so the position block alone says nothing:
//! [`sensor_observability`] stacks the differentials of the Lie derivatives `dLᵏ_f h` of every
//! marker, gyroscope and accelerometer along the constant-acceleration model (eq. 6) over the
//! whole state `[θ | ω | α]` (eq. 24 generalised), and names what its null space moves
//! ([`UnobservableDirection`]).

use nalgebra::{DMatrix, DVector};

use super::naming::name_directions;
use crate::kinematics::{
    forward_kinematics, forward_velocities, imu_jacobians, joint_twists, marker_jacobians,
    marker_positions, Data,
};
use crate::lie::product::{adj_exp_neg, rjac};
use crate::lie::{Element, Vec3};
use crate::model::Model;

/// A direction of the state that the sensor layout cannot see, named.
#[derive(Clone, Debug, PartialEq)]
pub struct UnobservableDirection {
    /// In words: "whole-body heading (rotation about the vertical)", "lumbar twist (rotation
    /// about the vertical)", "elbow_l (rotation about its axis)", "coupled: hip_l, knee_l".
    pub description: String,
    /// Names of the joints the direction moves.
    pub joints: Vec<String>,
    /// The direction in state coordinates `[θ | ω | α]` (length `3·dof`, unit norm).
    pub direction: Vec<f64>,
}

/// Result of [`observability`] at one state.
#[derive(Clone, Debug, PartialEq)]
pub struct ObservabilityReport {
    /// Position dimension `p` (the full rank).
    pub dof: usize,
    /// Numerical rank of the stacked marker Jacobian.
    pub rank: usize,
    /// Singular values, descending.
    pub singular_values: Vec<f64>,
    /// Unit null-space directions (length `p` each), one per missing rank.
    pub null_space: Vec<Vec<f64>>,
    /// Names of the joints the null space touches (a component above 0.05 in some direction).
    pub unobservable_joints: Vec<String>,
    /// Markers lying on the axis from their link's parent joint to a child joint (III.D),
    /// as `(marker name, joint name)`.
    pub markers_on_axes: Vec<(String, String)>,
    /// Dimension of the whole state `[θ | ω | α]` (`3·dof`).
    pub state_dim: usize,
    /// Rank over the whole state (markers only: `3·rank`, the block-triangular form of eq. 24).
    pub state_rank: usize,
    /// What the null space moves, named (whole-body directions first, then single joints, then
    /// coupled remainders).
    pub directions: Vec<UnobservableDirection>,
}

impl ObservabilityReport {
    /// Whether every position coordinate is observable.
    pub fn is_full_rank(&self) -> bool {
        self.rank == self.dof
    }
}

/// Observability of `model`'s marker set at configuration `q` (eq. 24): SVD of the stacked
/// position Jacobian of the markers in `use_marker` (all when `None`). A singular value below
/// `1e-9·σ_max` counts as zero. Markers on joint axes are found within 1e-6 m.
pub fn observability(
    model: &Model,
    q: &[Element],
    use_marker: Option<&[bool]>,
) -> ObservabilityReport {
    let mut data = Data::new(model);
    forward_kinematics(model, &mut data, q);
    marker_positions(model, &mut data);
    marker_jacobians(model, &mut data);
    let p = model.dof;
    let m = model.markers.len();
    let used: Vec<usize> = (0..m)
        .filter(|&i| use_marker.is_none_or(|u| u.get(i).copied().unwrap_or(false)))
        .collect();
    // Rows of used markers, padded to at least p rows so the SVD yields all p right vectors.
    let rows = (3 * used.len()).max(p);
    let mut h = DMatrix::zeros(rows, p);
    for (r, &i) in used.iter().enumerate() {
        h.rows_mut(3 * r, 3)
            .copy_from(&data.marker_jac.rows(3 * i, 3));
    }
    let svd = h.svd(false, true);
    let mut order: Vec<usize> = (0..svd.singular_values.len()).collect();
    order.sort_by(|&a, &b| svd.singular_values[b].total_cmp(&svd.singular_values[a]));
    let singular_values: Vec<f64> = order.iter().map(|&i| svd.singular_values[i]).collect();
    let smax = singular_values.first().copied().unwrap_or(0.0);
    let tol = 1e-9 * smax.max(1e-300);
    let rank = singular_values.iter().filter(|&&s| s > tol).count();
    let null_space: Vec<Vec<f64>> = match &svd.v_t {
        Some(vt) => order[rank..]
            .iter()
            .map(|&i| vt.row(i).iter().copied().collect())
            .collect(),
        None => Vec::new(),
    };
    let theta_null = DMatrix::from_fn(p, null_space.len(), |r, c| null_space[c][r]);
    let directions = name_directions(model, &data, &theta_null, None, &DEFAULT_GRAVITY);
    ObservabilityReport {
        dof: p,
        rank,
        singular_values,
        unobservable_joints: touched_joints(model, &null_space),
        null_space,
        markers_on_axes: markers_on_axes(model, &data),
        state_dim: 3 * p,
        state_rank: 3 * rank,
        directions,
    }
}

/// Gravity of the default filter configuration (z up), m/s².
pub const DEFAULT_GRAVITY: Vec3 = Vec3::new(0.0, 0.0, -9.81);

/// Settings of [`sensor_observability`].
#[derive(Clone, Debug, PartialEq)]
pub struct ObservabilityOptions {
    /// Gravity in the world frame (m/s²), as in the filter configuration.
    pub gravity: Vec3,
    /// Number of Lie-derivative orders sampled (`K + 1`, at least 3; see [`sensor_observability`]).
    pub samples: usize,
    /// Time between samples along the motion model (s).
    pub step: f64,
}

impl Default for ObservabilityOptions {
    fn default() -> Self {
        ObservabilityOptions {
            gravity: DEFAULT_GRAVITY,
            samples: 12,
            step: 0.02,
        }
    }
}

/// Observability of the markers and IMUs of `model` at the state `(q, omega, alpha)` from the
/// Lie derivatives of every measurement along the constant-acceleration model (eq. 6, paper
/// III.C with gyroscopes and accelerometers added to eq. 24).
///
/// `y(t) = h(φ_t(X))` has the series `Σ tᵏ/k!·Lᵏ_f h(X)`, so the rows of `∂y(t_i)/∂X` over
/// `samples` times `t_i = i·step` span the differentials `dLᵏ_f h`, `k < samples`; each is the
/// analytic `H(X_i)` (markers, eq. 11; gyro/accel, [`imu_jacobians`]) times the product of the
/// filter's transition blocks `F` of eq. (8). The rank is taken from the SVD of that stack
/// (a singular value below `1e-9·σ_max` counts as zero); `rank`/`null_space` are those of the
/// null space projected on the positions θ (the configurations the layout cannot tell apart,
/// whatever the rates), `state_rank` that of the whole state. Sensors are used where the masks
/// say so (all when `None`). `omega`, `alpha`: length `dof`, body-frame as in the filter.
pub fn sensor_observability(
    model: &Model,
    q: &[Element],
    omega: &[f64],
    alpha: &[f64],
    use_marker: Option<&[bool]>,
    use_imu: Option<&[bool]>,
    options: &ObservabilityOptions,
) -> ObservabilityReport {
    let p = model.dof;
    let n = 3 * p;
    let used = |mask: Option<&[bool]>, count: usize| -> Vec<usize> {
        (0..count)
            .filter(|&i| mask.is_none_or(|u| u.get(i).copied().unwrap_or(false)))
            .collect()
    };
    let markers = used(use_marker, model.markers.len());
    let imus = used(use_imu, model.imus.len());
    let rows = 3 * markers.len() + 6 * imus.len();
    let g = options.gravity;
    let dt = options.step;
    let mut data = Data::new(model);
    let mut state = (q.to_vec(), omega.to_vec(), alpha.to_vec());
    // Ψ = ∂X(t_i)/∂X(0) in tangent coordinates; R accumulates the triangular factor of the stack.
    let mut psi = DMatrix::<f64>::identity(n, n);
    let mut next = DMatrix::<f64>::zeros(n, n);
    let mut h = DMatrix::<f64>::zeros(rows, n);
    let mut r_acc = DMatrix::<f64>::zeros(0, n);
    for i in 0..options.samples.max(3) {
        let (qi, wi, ai) = (&state.0, &state.1, &state.2);
        forward_kinematics(model, &mut data, qi);
        marker_positions(model, &mut data);
        marker_jacobians(model, &mut data);
        forward_velocities(model, &mut data, qi, wi, ai);
        imu_jacobians(model, &mut data, &g);
        for (r, &k) in markers.iter().enumerate() {
            h.view_mut((3 * r, 0), (3, p))
                .copy_from(&data.marker_jac.rows(3 * k, 3));
        }
        let o = 3 * markers.len();
        for (r, &k) in imus.iter().enumerate() {
            h.rows_mut(o + 6 * r, 6)
                .copy_from(&data.imu_jac.rows(6 * k, 6));
        }
        if rows == 0 {
            break;
        }
        let block = &h * &psi;
        let mut stacked = DMatrix::zeros(r_acc.nrows() + rows, n);
        stacked.rows_mut(0, r_acc.nrows()).copy_from(&r_acc);
        stacked.rows_mut(r_acc.nrows(), rows).copy_from(&block);
        r_acc = stacked.qr().r();
        if i + 1 < options.samples.max(3) {
            step_transition(model, &mut state, &psi, &mut next, dt);
            std::mem::swap(&mut psi, &mut next);
        }
    }
    let mut padded = DMatrix::zeros(n.max(r_acc.nrows()), n);
    padded.rows_mut(0, r_acc.nrows()).copy_from(&r_acc);
    let svd = padded.svd(false, true);
    let mut order: Vec<usize> = (0..svd.singular_values.len()).collect();
    order.sort_by(|&a, &b| svd.singular_values[b].total_cmp(&svd.singular_values[a]));
    let singular_values: Vec<f64> = order.iter().map(|&k| svd.singular_values[k]).collect();
    let smax = singular_values.first().copied().unwrap_or(0.0);
    let tol = 1e-9 * smax.max(1e-300);
    let state_rank = singular_values.iter().filter(|&&s| s > tol).count();
    let vt = svd.v_t.unwrap_or_else(|| DMatrix::zeros(0, n));
    let null = DMatrix::from_fn(n, order.len() - state_rank, |r, c| {
        vt[(order[state_rank + c], r)]
    });
    // The θ projection of the null space, orthonormalised.
    let theta_null = orthonormal_basis(&null.rows(0, p).into_owned(), 1e-6);
    let null_space: Vec<Vec<f64>> = theta_null
        .column_iter()
        .map(|c| c.iter().copied().collect())
        .collect();
    forward_kinematics(model, &mut data, q);
    joint_twists(model, &mut data);
    marker_positions(model, &mut data);
    let directions = name_directions(model, &data, &theta_null, Some(&null), &g);
    ObservabilityReport {
        dof: p,
        rank: p - null_space.len(),
        singular_values,
        unobservable_joints: touched_joints(model, &null_space),
        null_space,
        markers_on_axes: markers_on_axes(model, &data),
        state_dim: n,
        state_rank,
        directions,
    }
}

/// One step of the filter's motion model (eqs. 6–8) on `state`, and `next = F·psi` with `F` by
/// joint blocks: θ rows `Ad(Exp(−Ω))·ψ_θ + dt·J_r(Ω)·ψ_ω + dt²/2·J_r(Ω)·ψ_α`, ω rows
/// `ψ_ω + dt·ψ_α`, α rows `ψ_α`.
fn step_transition(
    model: &Model,
    state: &mut (Vec<Element>, Vec<f64>, Vec<f64>),
    psi: &DMatrix<f64>,
    next: &mut DMatrix<f64>,
    dt: f64,
) {
    let p = model.dof;
    let (q, omega, alpha) = state;
    next.copy_from(psi);
    for (j, joint) in model.joints.iter().enumerate() {
        let Some(kind) = joint.kind.factor() else {
            continue;
        };
        let (o, d) = (joint.offset, joint.dof());
        let tau: Vec<f64> = (o..o + d)
            .map(|c| omega[c] * dt + 0.5 * alpha[c] * dt * dt)
            .collect();
        let ad = adj_exp_neg(kind, &tau);
        let jr = rjac(kind, &tau);
        let a = ad.view((0, 0), (d, d));
        let b = jr.view((0, 0), (d, d));
        let rows = a * psi.rows(o, d)
            + b * (psi.rows(p + o, d) * dt + psi.rows(2 * p + o, d) * (0.5 * dt * dt));
        next.rows_mut(o, d).copy_from(&rows);
        q[j].rplus_mut(&tau);
    }
    let rates = psi.rows(p, p) + psi.rows(2 * p, p) * dt;
    next.rows_mut(p, p).copy_from(&rates);
    for c in 0..p {
        omega[c] += alpha[c] * dt;
    }
}

/// An orthonormal basis (columns) of the column space of `m`, dropping singular values below
/// `tol` (relative to 1).
pub(crate) fn orthonormal_basis(m: &DMatrix<f64>, tol: f64) -> DMatrix<f64> {
    if m.ncols() == 0 || m.nrows() == 0 {
        return DMatrix::zeros(m.nrows(), 0);
    }
    let svd = m.clone().svd(true, false);
    let u = svd.u.unwrap_or_else(|| DMatrix::zeros(m.nrows(), 0));
    let keep: Vec<usize> = (0..svd.singular_values.len())
        .filter(|&k| svd.singular_values[k] > tol)
        .collect();
    DMatrix::from_fn(m.nrows(), keep.len(), |r, c| u[(r, keep[c])])
}

/// Distance of the unit vector `x` from the span of the orthonormal columns of `basis`.
pub(crate) fn distance_to_span(basis: &DMatrix<f64>, x: &DVector<f64>) -> f64 {
    let coef = basis.transpose() * x;
    (x - basis * coef).norm()
}

/// Joints with a component above 0.05 in some null-space direction.
fn touched_joints(model: &Model, null_space: &[Vec<f64>]) -> Vec<String> {
    let mut out = Vec::new();
    for joint in &model.joints {
        let (o, d) = (joint.offset, joint.dof());
        let touched = null_space
            .iter()
            .any(|v| (o..o + d).map(|c| v[c] * v[c]).sum::<f64>().sqrt() > 0.05);
        if d > 0 && touched {
            out.push(joint.name.clone());
        }
    }
    out
}

/// Markers on the line from the origin of their link to the origin of one of its child joints.
fn markers_on_axes(model: &Model, data: &Data) -> Vec<(String, String)> {
    let mut out = Vec::new();
    for (i, mk) in model.markers.iter().enumerate() {
        let Some(pj) = model.links[mk.link].parent_joint else {
            continue;
        };
        if model.joints[pj].dof() == 0 {
            continue;
        }
        let c = data.world_p_link[mk.link];
        for child in model.joints.iter().filter(|j| j.parent == mk.link) {
            let next = data.world_p_link[child.child];
            let axis = next - c;
            if axis.norm() < 1e-9 {
                continue;
            }
            let u = axis.normalize();
            let r = data.marker_world[i] - c;
            if (r - u * r.dot(&u)).norm() < 1e-6 {
                out.push((mk.name.clone(), model.joints[pj].name.clone()));
            }
        }
    }
    out
}
