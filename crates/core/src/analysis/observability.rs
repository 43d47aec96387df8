//! Rank test of the stacked marker Jacobian (eq. 24) and markers on joint axes (III.D).

use nalgebra::DMatrix;

use crate::kinematics::{forward_kinematics, marker_jacobians, marker_positions, Data};
use crate::lie::Element;
use crate::model::Model;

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
    let mut unobservable_joints = Vec::new();
    for joint in &model.joints {
        let (o, d) = (joint.offset, joint.dof());
        let touched = null_space
            .iter()
            .any(|v| (o..o + d).map(|c| v[c] * v[c]).sum::<f64>().sqrt() > 0.05);
        if d > 0 && touched {
            unobservable_joints.push(joint.name.clone());
        }
    }
    ObservabilityReport {
        dof: p,
        rank,
        singular_values,
        null_space,
        unobservable_joints,
        markers_on_axes: markers_on_axes(model, &data),
    }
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
