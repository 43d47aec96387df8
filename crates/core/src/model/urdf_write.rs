//! Writing a model as URDF + sensor layout, from its Lie form:
//! - link frames are the joints' moving frames: a fixed rotation a joint applies after its motion
//!   (`post`, e.g. an ASF bone's axis frame) is folded into the child's link frame, its child
//!   joints' origins and its sensors, so the kinematics (marker and IMU poses at every
//!   configuration) are exactly those of the source;
//! - a spherical joint becomes three `continuous` (or `revolute`, with limits) joints about its
//!   Euler axes (its own decomposition, else XYZ) named `<joint>_rx/_ry/_rz` (or the
//!   decomposition's names), with massless intermediate links `<joint>_link1/2`: the standard
//!   URDF every tool reads (KDL, ROS, Pinocchio), which the loader fuses back into one SO(3)
//!   joint;
//! - a floating joint at the root with a six-part Euler decomposition (an OpenSim pelvis) becomes
//!   its three prismatic and three revolute parts, which the loader fuses back (3P3R at the
//!   root); any other floating joint stays a URDF `floating` joint;
//! - a fused joint's own name goes in an `<lgekf_fused name="..."/>` element inside its first part
//!   (the loader names the fused joint by it instead of the parts' common prefix);
//! - a coupled translation (an OpenSim knee, eq. C1) goes in `<lgekf_coupling>` elements inside its
//!   revolute joint, one per term: `axis="x y z"` (joint frame) and either `knots="x…" values="y…"`
//!   (a cubic spline, eq. C3) or `slope="k" intercept="b"` (a line); URDF readers ignore them;
//! - the layout holds the markers and IMUs (IMU orientation as `quaternion_wxyz`).
//!
//! Numbers are written in Rust's shortest round-trip form, so the text loads back exactly.

use std::fmt::Write as _;

use super::{
    CoupledTranslation, CouplingFunction, ImuSpec, JointKind, Limits, MarkerSpec, Model,
    SensorLayout,
};
use crate::lie::{Mat3, Vec3, SE3, SO3};

/// URDF roll, pitch, yaw of `r` (`R = Rz(y)·Ry(p)·Rx(r)`).
fn rpy(r: &Mat3) -> [f64; 3] {
    let sp = (-r[(2, 0)]).clamp(-1.0, 1.0);
    let p = sp.asin();
    if sp.abs() < 1.0 - 1e-12 {
        [r[(2, 1)].atan2(r[(2, 2)]), p, r[(1, 0)].atan2(r[(0, 0)])]
    } else {
        // Pitch ±90°: only roll ∓ yaw is defined; put it all in yaw.
        [0.0, p, (-r[(0, 1)]).atan2(r[(1, 1)])]
    }
}

fn origin_xml(x: &SE3) -> String {
    let t = x.translation();
    let a = rpy(x.rotation());
    let z = |v: f64| if v.abs() < 1e-15 { 0.0 } else { v };
    format!(
        "<origin xyz=\"{} {} {}\" rpy=\"{} {} {}\"/>",
        z(t.x),
        z(t.y),
        z(t.z),
        z(a[0]),
        z(a[1]),
        z(a[2])
    )
}

fn axis_xml(a: &Vec3) -> String {
    format!("<axis xyz=\"{} {} {}\"/>", a.x, a.y, a.z)
}

/// The `<lgekf_coupling>` elements of a coupled translation (module docs).
fn coupling_xml(c: &CoupledTranslation) -> String {
    let list = |v: &[f64]| {
        v.iter()
            .map(|x| format!("{x}"))
            .collect::<Vec<_>>()
            .join(" ")
    };
    let mut out = String::new();
    for (axis, f) in &c.terms {
        let a = format!("{} {} {}", axis.x, axis.y, axis.z);
        match f {
            CouplingFunction::Linear { slope, intercept } => {
                let _ = write!(
                    out,
                    "\n    <lgekf_coupling axis=\"{a}\" slope=\"{slope}\" intercept=\"{intercept}\"/>"
                );
            }
            CouplingFunction::Spline(s) => {
                let _ = write!(
                    out,
                    "\n    <lgekf_coupling axis=\"{a}\" knots=\"{}\" values=\"{}\"/>",
                    list(&s.x),
                    list(&s.y)
                );
            }
        }
    }
    out
}

fn xml_escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('"', "&quot;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

impl Model {
    /// The model (Lie form) as standard URDF text and the matching sensor layout (module docs):
    /// loaded back with fusion, the markers and IMUs move exactly as the source's.
    pub fn to_urdf(&self) -> (String, SensorLayout) {
        to_urdf(self)
    }
}

fn to_urdf(m: &Model) -> (String, SensorLayout) {
    // moving_R_link per link: the post rotation of its parent joint (identity at the root).
    let s: Vec<Mat3> = m
        .links
        .iter()
        .map(|l| {
            l.parent_joint
                .map_or(Mat3::identity(), |j| m.joints[j].post)
        })
        .collect();
    let mut links: Vec<String> = m.links.iter().map(|l| l.name.clone()).collect();
    let mut joints = String::new();
    let mut taken: std::collections::HashSet<String> = links.iter().cloned().collect();
    let fresh = |base: String, taken: &mut std::collections::HashSet<String>| {
        let mut name = base.clone();
        let mut k = 2;
        while taken.contains(&name) {
            name = format!("{base}_{k}");
            k += 1;
        }
        taken.insert(name.clone());
        name
    };
    for j in &m.joints {
        let sp = s[j.parent];
        let origin = SE3::new(
            SO3::from_matrix_unchecked(sp * j.origin.rotation()),
            sp * j.origin.t,
        );
        let parent = xml_escape(&m.links[j.parent].name);
        let child = xml_escape(&m.links[j.child].name);
        let name = xml_escape(&j.name);
        let limit = |l: Option<Limits>| match l {
            Some(l) => format!(
                "\n    <limit lower=\"{}\" upper=\"{}\" effort=\"0\" velocity=\"0\"/>",
                l.lower, l.upper
            ),
            None => String::new(),
        };
        let one = |out: &mut String,
                   name: &str,
                   kind: &str,
                   parent: &str,
                   child: &str,
                   o: &str,
                   extra: &str| {
            let _ = write!(
                out,
                "  <joint name=\"{name}\" type=\"{kind}\">\n    <parent link=\"{parent}\"/>\n    \
                 <child link=\"{child}\"/>\n    {o}{extra}\n  </joint>\n"
            );
        };
        match &j.kind {
            JointKind::Fixed => one(
                &mut joints,
                &name,
                "fixed",
                &parent,
                &child,
                &origin_xml(&origin),
                "",
            ),
            JointKind::Floating
                if j.parent != 0
                    || !j
                        .euler
                        .as_ref()
                        .is_some_and(|e| e.axes.len() == 6 && e.names.len() == 6) =>
            {
                one(
                    &mut joints,
                    &name,
                    "floating",
                    &parent,
                    &child,
                    &origin_xml(&origin),
                    "",
                )
            }
            JointKind::Revolute { axis } => {
                let kind = if j.limits.is_some() {
                    "revolute"
                } else {
                    "continuous"
                };
                let coupling = j.coupling.as_ref().map(coupling_xml).unwrap_or_default();
                let extra = format!("\n    {}{}{coupling}", axis_xml(axis), limit(j.limits));
                one(
                    &mut joints,
                    &name,
                    kind,
                    &parent,
                    &child,
                    &origin_xml(&origin),
                    &extra,
                )
            }
            JointKind::Prismatic { axis } => {
                let l = j.limits.or(Some(Limits {
                    lower: -1e3,
                    upper: 1e3,
                }));
                let extra = format!("\n    {}{}", axis_xml(axis), limit(l));
                one(
                    &mut joints,
                    &name,
                    "prismatic",
                    &parent,
                    &child,
                    &origin_xml(&origin),
                    &extra,
                )
            }
            JointKind::Spherical | JointKind::Floating => {
                // Spherical: 3 revolute parts; floating (with its 6-part decomposition, at the
                // root): 3 prismatic then 3 revolute parts.
                let n = if j.kind == JointKind::Floating { 6 } else { 3 };
                let spec = j
                    .euler
                    .as_ref()
                    .filter(|e| e.axes.len() == n && e.names.len() == n);
                let axes: Vec<Vec3> = match spec {
                    Some(e) => e.axes.clone(),
                    None => vec![Vec3::x(), Vec3::y(), Vec3::z()],
                };
                let names: Vec<String> = match spec {
                    Some(e) => e.names.clone(),
                    None => ["rx", "ry", "rz"]
                        .iter()
                        .map(|a| format!("{}_{a}", j.name))
                        .collect(),
                };
                let lims: Vec<Option<Limits>> = (0..n)
                    .map(|k| spec.and_then(|e| e.limits.get(k).copied().flatten()))
                    .collect();
                let mut chain = vec![m.links[j.parent].name.clone()];
                for k in 1..n {
                    let l = fresh(format!("{}_link{k}", j.name), &mut taken);
                    links.push(l.clone());
                    chain.push(l);
                }
                chain.push(m.links[j.child].name.clone());
                for k in 0..n {
                    let o = if k == 0 { origin } else { SE3::identity() };
                    let prismatic = n == 6 && k < 3;
                    let kind = if prismatic {
                        "prismatic"
                    } else if lims[k].is_some() {
                        "revolute"
                    } else {
                        "continuous"
                    };
                    let lim = if prismatic {
                        lims[k].or(Some(Limits {
                            lower: -1e3,
                            upper: 1e3,
                        }))
                    } else {
                        lims[k]
                    };
                    let fused = if k == 0 {
                        format!("\n    <lgekf_fused name=\"{name}\"/>")
                    } else {
                        String::new()
                    };
                    let extra = format!("\n    {}{}{fused}", axis_xml(&axes[k]), limit(lim));
                    one(
                        &mut joints,
                        &xml_escape(&names[k]),
                        kind,
                        &xml_escape(&chain[k]),
                        &xml_escape(&chain[k + 1]),
                        &origin_xml(&o),
                        &extra,
                    );
                }
            }
        }
    }
    let mut urdf = format!(
        "<?xml version=\"1.0\"?>\n<!-- Written by lgekf from model '{}'. -->\n<robot name=\"{}\">\n",
        xml_escape(&m.name).replace("--", "- -"),
        xml_escape(&m.name)
    );
    for l in &links {
        let _ = writeln!(urdf, "  <link name=\"{}\"/>", xml_escape(l));
    }
    urdf.push_str(&joints);
    urdf.push_str("</robot>\n");

    let layout = SensorLayout {
        markers: m
            .markers
            .iter()
            .map(|mk| {
                let p = s[mk.link] * mk.position;
                MarkerSpec {
                    name: mk.name.clone(),
                    link: m.links[mk.link].name.clone(),
                    position: [p.x, p.y, p.z],
                }
            })
            .collect(),
        imus: m
            .imus
            .iter()
            .map(|imu| {
                let sl = s[imu.link];
                let p = sl * imu.link_T_sensor.t;
                let r = SO3::from_matrix_unchecked(sl * imu.link_T_sensor.rotation());
                ImuSpec {
                    name: imu.name.clone(),
                    link: m.links[imu.link].name.clone(),
                    position: [p.x, p.y, p.z],
                    rpy: None,
                    quaternion_wxyz: Some(r.to_quaternion_wxyz()),
                }
            })
            .collect(),
    };
    (urdf, layout)
}
