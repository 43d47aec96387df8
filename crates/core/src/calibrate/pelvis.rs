//! The pelvis-marker hip-joint-centre prior (eq. K2): where a link carries both ASIS markers and
//! either both PSIS markers or a sacral marker, each hip centre gets a soft prior at the
//! regression of Harrington et al. (2007, J Biomech 40:595–602, eq. for PW and PD):
//!
//! `HJC = o + R·(−0.24·PD − 9.9 mm, −0.30·PW − 10.9 mm, ±(0.33·PW + 7.3 mm))`
//!
//! in the pelvis frame of the *calibrated* pelvis markers (`o` the ASIS midpoint, `z` from the left
//! to the right ASIS, `x` anterior in the plane of the ASIS and the PSIS midpoint or sacrum, `y = z × x`
//! superior), `PW` the inter-ASIS distance and `PD` the distance from `o` to the PSIS midpoint (or
//! the sacral marker); `+` for the right hip. The factor `½‖t_hip − HJC(r)‖²/σ²` ties the hip
//! origin `t_hip` to the pelvis markers `r`, so a range of motion (functional evidence) and the
//! regression combine by their information.

use crate::lie::{Mat3, Vec3};
use crate::model::Model;

/// An anatomical role of a pelvis marker, from its name.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Role {
    Asis(Side),
    Psis(Side),
    Sacrum,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Side {
    Left,
    Right,
}

/// The role of a marker named `name`: ASIS (`LASI`, `R.ASIS`, `L_IAS`), PSIS (`RPSI`,
/// `L.PSIS`, `R_IPS`) with the side as the rest of the name (`L`, `R`, `LEFT`, `RIGHT`), or a
/// sacral marker (`SACR`, `V.Sacral`, `SACRUM`). Case and punctuation are ignored.
fn role(name: &str) -> Option<Role> {
    let n: String = name
        .chars()
        .filter(char::is_ascii_alphanumeric)
        .map(|c| c.to_ascii_uppercase())
        .collect();
    if n.contains("SACR") {
        return Some(Role::Sacrum);
    }
    let side_of = |rest: String| match rest.as_str() {
        "L" | "LEFT" => Some(Side::Left),
        "R" | "RIGHT" => Some(Side::Right),
        _ => None,
    };
    for (token, anterior) in [
        ("ASIS", true),
        ("ASI", true),
        ("IAS", true),
        ("PSIS", false),
        ("PSI", false),
        ("IPS", false),
    ] {
        if let Some(at) = n.find(token) {
            let rest = format!("{}{}", &n[..at], &n[at + token.len()..]);
            if let Some(side) = side_of(rest) {
                return Some(if anterior {
                    Role::Asis(side)
                } else {
                    Role::Psis(side)
                });
            }
        }
    }
    None
}

/// The pelvis markers and hip joints eq. K2 applies to.
#[derive(Clone, Debug)]
pub(super) struct HipPrior {
    /// Markers `[right ASIS, left ASIS, back…]`: the back point is the mean of the rest (both
    /// PSIS, or the sacral marker).
    pub markers: Vec<usize>,
    /// `(joint, +1 right / −1 left)`: the hip joints whose origins get the prior.
    pub hips: Vec<(usize, f64)>,
}

/// Harrington's hip centre of side `s` (+1 right) from the pelvis markers `p = [RASI, LASI,
/// back…]` (eq. K2), in their frame.
pub(super) fn regression(p: &[Vec3], s: f64) -> Vec3 {
    let (ra, la) = (p[0], p[1]);
    let back = p[2..].iter().sum::<Vec3>() / (p.len() - 2) as f64;
    let o = (ra + la) / 2.0;
    let pw = (ra - la).norm();
    let z = (ra - la) / pw;
    let fwd = o - back;
    let pd = fwd.norm();
    let x = (fwd - z * fwd.dot(&z)).normalize();
    let y = z.cross(&x);
    o + x * (-0.24 * pd - 0.0099) + y * (-0.30 * pw - 0.0109) + z * (s * (0.33 * pw + 0.0073))
}

/// `∂HJC/∂p_m` for each pelvis marker `m` (central differences, 3×3 each).
pub(super) fn regression_jacobian(p: &[Vec3], s: f64) -> Vec<Mat3> {
    let h = 1e-6;
    let mut q = p.to_vec();
    (0..p.len())
        .map(|m| {
            let mut jac = Mat3::zeros();
            for a in 0..3 {
                q[m][a] = p[m][a] + h;
                let plus = regression(&q, s);
                q[m][a] = p[m][a] - h;
                let minus = regression(&q, s);
                q[m][a] = p[m][a];
                jac.set_column(a, &((plus - minus) / (2.0 * h)));
            }
            jac
        })
        .collect()
}

/// Eq. K2's markers and hips in `model`, if a link holds both ASIS markers and both PSIS or a
/// sacral marker (all `calibrated`), and each side's regression (on the template markers) lies
/// within 10 cm of a distinct calibrated joint (`joint_calibrated`) of that link.
pub(super) fn find(
    model: &Model,
    calibrated: &[bool],
    joint_calibrated: &[bool],
) -> Option<HipPrior> {
    let with = |r: Role| {
        (0..model.markers.len()).find(|&i| calibrated[i] && role(&model.markers[i].name) == Some(r))
    };
    let ra = with(Role::Asis(Side::Right))?;
    let la = with(Role::Asis(Side::Left))?;
    let link = model.markers[ra].link;
    let on_link = |i: Option<usize>| i.filter(|&i| model.markers[i].link == link);
    let back = match (
        on_link(with(Role::Psis(Side::Right))),
        on_link(with(Role::Psis(Side::Left))),
        on_link(with(Role::Sacrum)),
    ) {
        (Some(rp), Some(lp), _) => vec![rp, lp],
        (_, _, Some(sa)) => vec![sa],
        _ => return None,
    };
    if model.markers[la].link != link {
        return None;
    }
    let markers: Vec<usize> = [ra, la].into_iter().chain(back).collect();
    let p: Vec<Vec3> = markers.iter().map(|&i| model.markers[i].position).collect();
    let mut hips = Vec::new();
    for s in [1.0, -1.0] {
        let target = regression(&p, s);
        let best = (0..model.joints.len())
            .filter(|&j| model.joints[j].parent == link && joint_calibrated[j])
            .filter(|j| hips.iter().all(|(h, _)| h != j))
            .map(|j| (j, (model.joints[j].origin.t - target).norm()))
            .min_by(|a, b| a.1.total_cmp(&b.1))?;
        if best.1 > 0.10 {
            return None;
        }
        hips.push((best.0, s));
    }
    Some(HipPrior { markers, hips })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn roles_from_the_usual_marker_names() {
        assert_eq!(role("LASI"), Some(Role::Asis(Side::Left)));
        assert_eq!(role("R.ASIS"), Some(Role::Asis(Side::Right)));
        assert_eq!(role("L_IAS"), Some(Role::Asis(Side::Left)));
        assert_eq!(role("RPSI"), Some(Role::Psis(Side::Right)));
        assert_eq!(role("ASIS_left"), Some(Role::Asis(Side::Left)));
        assert_eq!(role("V.Sacral"), Some(Role::Sacrum));
        assert_eq!(role("SACR"), Some(Role::Sacrum));
        assert_eq!(role("LFWT"), None);
        assert_eq!(role("BASIC"), None);
        assert_eq!(role("LKNE"), None);
    }

    #[test]
    fn the_builtin_plug_in_gait_pelvis_gets_the_prior_and_cmu_does_not() {
        use crate::model::builtin;
        let pig = builtin::skeleton()
            .with_layout(&builtin::pig_layout())
            .unwrap();
        let all_m = vec![true; pig.markers.len()];
        let all_j = vec![true; pig.joints.len()];
        let hp = find(&pig, &all_m, &all_j).expect("LASI/RASI/LPSI/RPSI found");
        assert_eq!(hp.markers.len(), 4);
        let names: Vec<&str> = hp
            .hips
            .iter()
            .map(|&(j, _)| pig.joints[j].name.as_str())
            .collect();
        assert_eq!(hp.hips[0].1, 1.0);
        assert!(
            names
                .iter()
                .all(|n| n.contains("hip") || n.contains("femur")),
            "{names:?}"
        );
        assert_ne!(hp.hips[0].0, hp.hips[1].0);
        // Without both PSIS and without a sacral marker there is no prior.
        let mut seen = all_m.clone();
        seen[pig.marker_index("LPSI").unwrap()] = false;
        for (i, m) in pig.markers.iter().enumerate() {
            if role(&m.name) == Some(Role::Sacrum) {
                seen[i] = false;
            }
        }
        assert!(find(&pig, &seen, &all_j).is_none());
        let cmu = builtin::skeleton()
            .with_layout(&builtin::cmu_layout())
            .unwrap();
        assert!(find(
            &cmu,
            &vec![true; cmu.markers.len()],
            &vec![true; cmu.joints.len()]
        )
        .is_none());
    }

    #[test]
    fn regression_matches_harrington_in_the_pelvis_frame() {
        // x anterior, y up, z right; PW 0.25 m, PD 0.16 m.
        let p = [
            Vec3::new(0.0, 0.0, 0.125),
            Vec3::new(0.0, 0.0, -0.125),
            Vec3::new(-0.16, 0.0, 0.0),
        ];
        let r = regression(&p, 1.0);
        let want = Vec3::new(
            -0.24 * 0.16 - 0.0099,
            -0.30 * 0.25 - 0.0109,
            0.33 * 0.25 + 0.0073,
        );
        assert!((r - want).norm() < 1e-12, "{r}");
        let l = regression(&p, -1.0);
        assert!((l.z + want.z).abs() < 1e-12 && (l.x - want.x).abs() < 1e-12);
        // Two PSIS markers average to the same back point.
        let q = [
            p[0],
            p[1],
            Vec3::new(-0.16, 0.0, 0.04),
            Vec3::new(-0.16, 0.0, -0.04),
        ];
        assert!((regression(&q, 1.0) - r).norm() < 1e-12);
        // The Jacobian against a finite step.
        let jac = regression_jacobian(&p, 1.0);
        let d = Vec3::new(1e-4, -2e-4, 3e-4);
        let mut moved = p;
        moved[2] += d;
        let lin = r + jac[2] * d;
        assert!((regression(&moved, 1.0) - lin).norm() < 1e-7);
    }
}
