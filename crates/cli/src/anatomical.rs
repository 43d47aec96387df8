//! `joint_angles_anatomical.csv`: the built-in skeleton's joint angles as a biomechanist reads
//! them — flexion/extension, ab/adduction, internal/external rotation, each with its sign in the
//! column name — for the built-in model and models calibrated from it (same joint names, link
//! frames parallel at the zero pose: x forward, y left, z up).
//!
//! Ball joints are decomposed as `R = R_y(a)·R_x(b)·R_z(c)` in the parent frame (flexion about
//! the medio-lateral axis first, then ab/adduction about the floating forward axis, then rotation
//! about the segment's long axis: the joint-coordinate-system order of ISB for the hip, used for
//! every ball joint here). Signs (left/right mirrored so that both sides read alike):
//!
//! | joint | column 1 | column 2 | column 3 |
//! |---|---|---|---|
//! | pelvis (in the world, `R = R_z(c)·R_x(b)·R_y(a)`: heading first) | anterior tilt `+a` | obliquity, right side up `−b` | rotation to the left `+c` |
//! | lumbar, neck | flexion `+a` | lateral bending to the left `−b` | axial rotation to the left `+c` |
//! | hip, shoulder | flexion `−a` | adduction (`−b` left, `+b` right) | internal rotation (`−c` left, `+c` right) |
//!
//! Hinges: knee, elbow, wrist flexion and ankle dorsiflexion are the hinge angle itself (the
//! built-in axes make flexion positive). Degrees.

use std::io::Write;

use lgekf_core::lie::{Mat3, Vec3};
use lgekf_core::model::{JointKind, Model};

use super::CliResult;

/// How one Lie joint's rotation becomes anatomical angles.
enum Rule {
    /// Ball joint: signs of `(a, b, c)` of `R_y(a)·R_x(b)·R_z(c)`, and the column names.
    Ball([f64; 3], [&'static str; 3]),
    /// The base in the world: signs of `(a, b, c)` of `R_z(c)·R_x(b)·R_y(a)` (heading first, so
    /// that tilt and obliquity do not depend on the walking direction), and the column names.
    Base([f64; 3], [&'static str; 3]),
    /// Hinge: the angle about its axis, and the column name.
    Hinge(Vec3, &'static str),
}

/// Writes `joint_angles_anatomical.csv` for the built-in skeleton.
pub struct AnatomicalCsv<W: Write> {
    out: W,
    /// Per Lie joint (index into `lie_joint_names`): its rule, if it has one.
    rules: Vec<(usize, Rule)>,
    rotations: Vec<Mat3>,
}

/// Sign and columns of each built-in joint; `None` for another model.
fn rule(model: &Model, name: &str) -> Option<Rule> {
    let side = |l: f64| if name.ends_with("_l") { l } else { -l };
    let joint = &model.joints[model.joint_index(name)?];
    match (&joint.kind, name) {
        (JointKind::Floating, "pelvis") => Some(Rule::Base(
            [1.0, -1.0, 1.0],
            [
                "pelvis_tilt_anterior",
                "pelvis_obliquity_right_up",
                "pelvis_rotation_left",
            ],
        )),
        (JointKind::Spherical, "lumbar") => Some(Rule::Ball(
            [1.0, -1.0, 1.0],
            [
                "lumbar_flexion",
                "lumbar_bending_left",
                "lumbar_rotation_left",
            ],
        )),
        (JointKind::Spherical, "neck") => Some(Rule::Ball(
            [1.0, -1.0, 1.0],
            ["neck_flexion", "neck_bending_left", "neck_rotation_left"],
        )),
        (JointKind::Spherical, "hip_l" | "hip_r" | "shoulder_l" | "shoulder_r") => {
            let cols: [&'static str; 3] = match name {
                "hip_l" => [
                    "hip_l_flexion",
                    "hip_l_adduction",
                    "hip_l_internal_rotation",
                ],
                "hip_r" => [
                    "hip_r_flexion",
                    "hip_r_adduction",
                    "hip_r_internal_rotation",
                ],
                "shoulder_l" => [
                    "shoulder_l_flexion",
                    "shoulder_l_adduction",
                    "shoulder_l_internal_rotation",
                ],
                _ => [
                    "shoulder_r_flexion",
                    "shoulder_r_adduction",
                    "shoulder_r_internal_rotation",
                ],
            };
            Some(Rule::Ball([-1.0, side(-1.0), side(-1.0)], cols))
        }
        (JointKind::Revolute { axis }, _) => {
            let col: &'static str = match name {
                "knee_l" => "knee_l_flexion",
                "knee_r" => "knee_r_flexion",
                "elbow_l" => "elbow_l_flexion",
                "elbow_r" => "elbow_r_flexion",
                "wrist_l" => "wrist_l_flexion",
                "wrist_r" => "wrist_r_flexion",
                "ankle_l" => "ankle_l_dorsiflexion",
                "ankle_r" => "ankle_r_dorsiflexion",
                _ => return None,
            };
            Some(Rule::Hinge(*axis, col))
        }
        _ => None,
    }
}

const BUILTIN_JOINTS: [&str; 15] = [
    "pelvis",
    "lumbar",
    "neck",
    "shoulder_l",
    "elbow_l",
    "wrist_l",
    "shoulder_r",
    "elbow_r",
    "wrist_r",
    "hip_l",
    "knee_l",
    "ankle_l",
    "hip_r",
    "knee_r",
    "ankle_r",
];

/// Whether `lie` is the built-in skeleton (or calibrated from it): the writer applies.
pub fn applies(lie: &Model) -> bool {
    rules_for(lie).is_some()
}

fn rules_for(lie: &Model) -> Option<Vec<(usize, Rule)>> {
    let parallel = lie.joints.iter().all(|j| {
        (j.origin.rotation() - Mat3::identity()).amax() < 1e-9
            && (j.post - Mat3::identity()).amax() < 1e-9
    });
    if !parallel {
        return None;
    }
    BUILTIN_JOINTS
        .iter()
        .map(|name| {
            let i = lie.lie_joint_names.iter().position(|n| n == name)?;
            Some((i, rule(lie, name)?))
        })
        .collect()
}

impl<W: Write> AnatomicalCsv<W> {
    /// A writer for `lie` (the Lie form of the tracked model), or `None` when it is not the
    /// built-in skeleton (other joint names, or link frames not parallel at the zero pose).
    pub fn new(lie: &Model, out: W) -> CliResult<Option<AnatomicalCsv<W>>> {
        let Some(rules) = rules_for(lie) else {
            return Ok(None);
        };
        let mut w = AnatomicalCsv {
            out,
            rotations: vec![Mat3::identity(); lie.lie_joint_names.len()],
            rules,
        };
        let mut header = String::from("time");
        for (_, r) in &w.rules {
            match r {
                Rule::Ball(_, cols) | Rule::Base(_, cols) => {
                    cols.iter().for_each(|c| header += &format!(",{c}_deg"))
                }
                Rule::Hinge(_, c) => header += &format!(",{c}_deg"),
            }
        }
        writeln!(w.out, "{header}")?;
        Ok(Some(w))
    }

    /// The buffer `Filter::joint_rotations` fills (one rotation per Lie joint).
    pub fn rotations_mut(&mut self) -> &mut [Mat3] {
        &mut self.rotations
    }

    /// Writes one row at time `t` from the rotations in [`Self::rotations_mut`].
    pub fn write_row(&mut self, t: f64) -> CliResult<()> {
        let mut row = format!("{t:.6}");
        for (i, r) in &self.rules {
            let m = &self.rotations[*i];
            match r {
                Rule::Ball(s, _) => {
                    let b = (-m[(1, 2)]).clamp(-1.0, 1.0).asin();
                    let a = m[(0, 2)].atan2(m[(2, 2)]);
                    let c = m[(1, 0)].atan2(m[(1, 1)]);
                    for (v, sign) in [a, b, c].iter().zip(s) {
                        row += &format!(",{:.4}", (v * sign).to_degrees());
                    }
                }
                Rule::Base(s, _) => {
                    let b = m[(2, 1)].clamp(-1.0, 1.0).asin();
                    let a = (-m[(2, 0)]).atan2(m[(2, 2)]);
                    let c = (-m[(0, 1)]).atan2(m[(1, 1)]);
                    for (v, sign) in [a, b, c].iter().zip(s) {
                        row += &format!(",{:.4}", (v * sign).to_degrees());
                    }
                }
                Rule::Hinge(axis, _) => {
                    let w = Vec3::new(
                        m[(2, 1)] - m[(1, 2)],
                        m[(0, 2)] - m[(2, 0)],
                        m[(1, 0)] - m[(0, 1)],
                    );
                    let angle = (0.5 * w.dot(axis)).atan2(0.5 * (m.trace() - 1.0));
                    row += &format!(",{:.4}", angle.to_degrees());
                }
            }
        }
        writeln!(self.out, "{row}")?;
        Ok(())
    }

    /// Flushes the file.
    pub fn finish(mut self) -> CliResult<()> {
        self.out.flush()?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use lgekf_core::lie::SO3;
    use lgekf_core::model::builtin;

    /// The anatomical row for one Lie joint set to `r` (the others at identity).
    fn row_with(joint: &str, r: Mat3) -> Vec<(String, f64)> {
        let m = builtin::full_body();
        let mut w = AnatomicalCsv::new(&m, Vec::new())
            .unwrap()
            .expect("built-in applies");
        let i = m.lie_joint_names.iter().position(|n| n == joint).unwrap();
        w.rotations_mut()[i] = r;
        w.write_row(0.0).unwrap();
        let text = String::from_utf8(w.out.clone()).unwrap();
        let mut lines = text.lines();
        let header: Vec<String> = lines.next().unwrap().split(',').map(String::from).collect();
        let values: Vec<f64> = lines
            .next()
            .unwrap()
            .split(',')
            .map(|v| v.parse().unwrap())
            .collect();
        header.into_iter().zip(values).collect()
    }

    fn value(row: &[(String, f64)], col: &str) -> f64 {
        row.iter().find(|(c, _)| c == col).unwrap().1
    }

    /// Where the distal end of a segment pointing along `dir` goes under `r`.
    fn moved(r: &Mat3, dir: Vec3) -> Vec3 {
        r * dir
    }

    #[test]
    fn signs_follow_the_anatomy_on_both_sides() {
        let rot = |axis: Vec3, deg: f64| *SO3::exp(&(axis * deg.to_radians())).matrix();
        let down = -Vec3::z();
        // Left hip: the knee forward (+x) is flexion; outward (+y) abduction; the thigh's front
        // turned inward (towards −y) internal rotation.
        for (joint, lateral) in [
            ("hip_l", 1.0),
            ("hip_r", -1.0),
            ("shoulder_l", 1.0),
            ("shoulder_r", -1.0),
        ] {
            let flex = rot(-Vec3::y(), 30.0);
            assert!(moved(&flex, down).x > 0.0);
            assert!(
                (value(&row_with(joint, flex), &format!("{joint}_flexion_deg")) - 30.0).abs()
                    < 1e-3
            );
            let abd = rot(Vec3::x() * lateral, 20.0);
            assert!(
                moved(&abd, down).y * lateral > 0.0,
                "{joint} abducts outward"
            );
            assert!(
                (value(&row_with(joint, abd), &format!("{joint}_adduction_deg")) + 20.0).abs()
                    < 1e-3
            );
            let internal = rot(Vec3::z() * -lateral, 15.0);
            assert!(
                moved(&internal, Vec3::x()).y * lateral < 0.0,
                "{joint}: the front turns inward"
            );
            assert!(
                (value(
                    &row_with(joint, internal),
                    &format!("{joint}_internal_rotation_deg")
                ) - 15.0)
                    .abs()
                    < 1e-3
            );
        }
        // Trunk: forward bending is flexion; the head over the left side is bending to the left.
        let up = Vec3::z();
        let flex = rot(Vec3::y(), 25.0);
        assert!(moved(&flex, up).x > 0.0);
        assert!((value(&row_with("lumbar", flex), "lumbar_flexion_deg") - 25.0).abs() < 1e-3);
        let left = rot(-Vec3::x(), 10.0);
        assert!(moved(&left, up).y > 0.0);
        assert!((value(&row_with("neck", left), "neck_bending_left_deg") - 10.0).abs() < 1e-3);
        // Pelvis: anterior tilt with any heading reads the same (heading first).
        let tilt = rot(Vec3::z(), 90.0) * rot(Vec3::y(), 12.0);
        let row = row_with("pelvis", tilt);
        assert!((value(&row, "pelvis_tilt_anterior_deg") - 12.0).abs() < 1e-3);
        assert!((value(&row, "pelvis_rotation_left_deg") - 90.0).abs() < 1e-3);
        assert!(value(&row, "pelvis_obliquity_right_up_deg").abs() < 1e-3);
        // Hinges: the built-in axes make flexion positive.
        let knee = rot(Vec3::y(), 40.0);
        assert!((value(&row_with("knee_l", knee), "knee_l_flexion_deg") - 40.0).abs() < 1e-3);
    }

    #[test]
    fn other_models_get_no_anatomical_file() {
        let mut m = builtin::full_body();
        m.joints[1].name = "spine".into();
        m.lie_joint_names[1] = "spine".into();
        assert!(!applies(&m));
    }
}
