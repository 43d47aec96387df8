//! Writing a model back as URDF (the dialect [`Model::from_urdf_str`] reads: `spherical` and
//! `floating` joints as they are, a fused joint's fixed `post` rotation as a fixed joint).

use std::fmt::Write as _;

use super::{JointKind, Model};
use crate::lie::{Mat3, Vec3};

impl Model {
    /// The skeleton as URDF text (links and joints; sensors belong in a layout, see
    /// [`Model::sensor_layout`]). Reading it back with fusion gives the same joints, origins and
    /// link frames; a joint whose `post` rotation is not the identity gets an extra link
    /// `<child>__moving` and a fixed joint `<joint>__post`.
    pub fn to_urdf_string(&self) -> String {
        let mut s = String::new();
        let _ = writeln!(s, "<?xml version=\"1.0\"?>");
        let _ = writeln!(s, "<robot name=\"{}\">", escape(&self.name));
        for link in &self.links {
            let _ = writeln!(s, "  <link name=\"{}\"/>", escape(&link.name));
        }
        for j in &self.joints {
            let (rotation, translation) = (j.origin.rotation(), j.origin.t);
            let child = &self.links[j.child].name;
            let post = !is_identity(&j.post);
            let moving = if post {
                let m = format!("{child}__moving");
                let _ = writeln!(s, "  <link name=\"{}\"/>", escape(&m));
                m
            } else {
                child.clone()
            };
            let kind = match &j.kind {
                JointKind::Fixed => "fixed",
                JointKind::Revolute { .. } if j.limits.is_none() => "continuous",
                JointKind::Revolute { .. } => "revolute",
                JointKind::Prismatic { .. } => "prismatic",
                JointKind::Spherical => "spherical",
                JointKind::Floating => "floating",
            };
            let _ = writeln!(s, "  <joint name=\"{}\" type=\"{kind}\">", escape(&j.name));
            let _ = writeln!(
                s,
                "    <parent link=\"{}\"/>\n    <child link=\"{}\"/>",
                escape(&self.links[j.parent].name),
                escape(&moving)
            );
            let _ = writeln!(
                s,
                "    <origin xyz=\"{}\" rpy=\"{}\"/>",
                triple(&translation),
                triple(&rpy(rotation))
            );
            if let JointKind::Revolute { axis } | JointKind::Prismatic { axis } = &j.kind {
                let _ = writeln!(s, "    <axis xyz=\"{}\"/>", triple(axis));
            }
            if let Some(l) = j.limits {
                if matches!(
                    j.kind,
                    JointKind::Revolute { .. } | JointKind::Prismatic { .. }
                ) {
                    let _ = writeln!(
                        s,
                        "    <limit lower=\"{:e}\" upper=\"{:e}\" effort=\"0\" velocity=\"0\"/>",
                        l.lower, l.upper
                    );
                }
            }
            let _ = writeln!(s, "  </joint>");
            if post {
                let _ = writeln!(
                    s,
                    "  <joint name=\"{}__post\" type=\"fixed\">\n    <parent link=\"{}\"/>\n    \
                     <child link=\"{}\"/>\n    <origin xyz=\"0 0 0\" rpy=\"{}\"/>\n  </joint>",
                    escape(&j.name),
                    escape(&moving),
                    escape(child),
                    triple(&rpy(&j.post))
                );
            }
        }
        let _ = writeln!(s, "</robot>");
        s
    }
}

/// URDF roll, pitch, yaw of `r = Rz(y)·Ry(p)·Rx(r)`.
fn rpy(r: &Mat3) -> Vec3 {
    let sp = (-r[(2, 0)]).clamp(-1.0, 1.0);
    if sp.abs() < 1.0 - 1e-12 {
        Vec3::new(
            r[(2, 1)].atan2(r[(2, 2)]),
            sp.asin(),
            r[(1, 0)].atan2(r[(0, 0)]),
        )
    } else {
        // Gimbal lock of the rpy triple itself: only y − r (or y + r) is defined; take r = 0.
        Vec3::new(0.0, sp.asin(), (-r[(0, 1)]).atan2(r[(1, 1)]))
    }
}

fn is_identity(r: &Mat3) -> bool {
    (r - Mat3::identity()).amax() < 1e-15
}

/// Three numbers with every significant digit (`{:e}` prints the shortest exact form).
fn triple(v: &Vec3) -> String {
    format!("{:e} {:e} {:e}", v.x, v.y, v.z)
}

fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('"', "&quot;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

impl Model {
    /// The model's markers and IMUs as a sensor layout (the inverse of [`Model::with_layout`]).
    pub fn sensor_layout(&self) -> super::SensorLayout {
        let link = |l: usize| self.links[l].name.clone();
        super::SensorLayout {
            markers: self
                .markers
                .iter()
                .map(|m| super::MarkerSpec {
                    name: m.name.clone(),
                    link: link(m.link),
                    position: [m.position.x, m.position.y, m.position.z],
                })
                .collect(),
            imus: self
                .imus
                .iter()
                .map(|i| super::ImuSpec {
                    name: i.name.clone(),
                    link: link(i.link),
                    position: [
                        i.link_T_sensor.t.x,
                        i.link_T_sensor.t.y,
                        i.link_T_sensor.t.z,
                    ],
                    rpy: None,
                    quaternion_wxyz: Some(i.link_T_sensor.rot.to_quaternion_wxyz()),
                })
                .collect(),
        }
    }
}
