//! Sensor layouts: where the markers and IMUs sit on the skeleton, as JSON (schema and example
//! in `docs/sensor_layout.md`).

use std::path::Path;

use serde::{Deserialize, Serialize};

use super::build::{build, check_num, Parts};
use super::{Imu, Marker, Model, ModelError};
use crate::lie::{Vec3, SE3, SO3};

/// Markers and IMUs to add to a model. Unknown fields are errors; both lists may be omitted.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SensorLayout {
    /// Markers.
    pub markers: Vec<MarkerSpec>,
    /// IMUs.
    pub imus: Vec<ImuSpec>,
}

/// A marker: a point fixed on a link.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MarkerSpec {
    /// Unique marker name (the C3D/TRC label).
    pub name: String,
    /// Link name.
    pub link: String,
    /// Position in the link frame (m).
    pub position: [f64; 3],
}

/// An IMU fixed on a link. Orientation: `rpy` (URDF convention `Rz(y)·Ry(p)·Rx(r)`) or
/// `quaternion_wxyz` (normalised here), not both; neither means aligned with the link.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ImuSpec {
    /// Unique IMU name.
    pub name: String,
    /// Link name.
    pub link: String,
    /// Sensor origin in the link frame (m), default zero.
    #[serde(default)]
    pub position: [f64; 3],
    /// `link_R_sensor` as roll, pitch, yaw (rad).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rpy: Option<[f64; 3]>,
    /// `link_R_sensor` as a quaternion `(w, x, y, z)`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub quaternion_wxyz: Option<[f64; 4]>,
}

impl SensorLayout {
    /// Parses a JSON layout.
    pub fn from_json_str(text: &str) -> Result<SensorLayout, ModelError> {
        serde_json::from_str(text).map_err(|e| ModelError::Layout {
            message: e.to_string(),
        })
    }

    /// Reads and parses a JSON layout file.
    pub fn from_json_file(path: impl AsRef<Path>) -> Result<SensorLayout, ModelError> {
        let path = path.as_ref();
        let text = super::error::read_model_file(path)?;
        SensorLayout::from_json_str(&text)
    }

    /// Pretty-printed JSON (non-finite numbers print as `null`, which does not read back).
    pub fn to_json_string(&self) -> String {
        serde_json::to_string_pretty(self).unwrap_or_default()
    }
}

impl Model {
    /// This model with the layout's markers and IMUs appended.
    ///
    /// Errors: a sensor on an unknown link; on a link that fusion removed (an intermediate link
    /// of a revolute triple, reported with the joint that absorbed it); a non-finite number;
    /// both `rpy` and `quaternion_wxyz`, or a zero quaternion; a name already used by another
    /// marker (IMU).
    pub fn with_layout(self, layout: &SensorLayout) -> Result<Model, ModelError> {
        let mut markers = self.markers;
        for s in &layout.markers {
            let link = sensor_link(&self.links, &self.fused_links, "marker", &s.name, &s.link)?;
            check_array("marker", &s.name, "position", &s.position)?;
            markers.push(Marker {
                name: s.name.clone(),
                link,
                position: Vec3::from(s.position),
            });
        }
        let mut imus = self.imus;
        for s in &layout.imus {
            let link = sensor_link(&self.links, &self.fused_links, "IMU", &s.name, &s.link)?;
            check_array("IMU", &s.name, "position", &s.position)?;
            let rot = match (s.rpy, s.quaternion_wxyz) {
                (Some(_), Some(_)) => {
                    return Err(ModelError::Layout {
                        message: format!("IMU '{}' gives both rpy and quaternion_wxyz", s.name),
                    })
                }
                (Some(rpy), None) => {
                    check_array("IMU", &s.name, "rpy", &rpy)?;
                    SO3::from_rpy(rpy[0], rpy[1], rpy[2])
                }
                (None, Some(q)) => {
                    check_array("IMU", &s.name, "quaternion_wxyz", &q)?;
                    let n = q.iter().map(|x| x * x).sum::<f64>().sqrt();
                    if n == 0.0 {
                        return Err(ModelError::Layout {
                            message: format!("IMU '{}' has a zero quaternion_wxyz", s.name),
                        });
                    }
                    SO3::from_quaternion_wxyz(&[q[0] / n, q[1] / n, q[2] / n, q[3] / n])
                }
                (None, None) => SO3::identity(),
            };
            imus.push(Imu {
                name: s.name.clone(),
                link,
                link_T_sensor: SE3::new(rot, Vec3::from(s.position)),
            });
        }
        let lie_names =
            (self.representation == super::Representation::Euler).then_some(self.lie_joint_names);
        build(Parts {
            name: self.name,
            links: self.links,
            joints: self.joints,
            markers,
            imus,
            representation: self.representation,
            lie_names,
            fused_links: self.fused_links,
        })
    }
}

fn sensor_link(
    links: &[super::Link],
    fused: &[super::FusedLink],
    what: &'static str,
    sensor: &str,
    link: &str,
) -> Result<usize, ModelError> {
    if let Some(i) = links.iter().position(|l| l.name == link) {
        return Ok(i);
    }
    if let Some(f) = fused.iter().find(|f| f.link == link) {
        return Err(ModelError::SensorOnRemovedLink {
            what,
            sensor: sensor.to_string(),
            link: link.to_string(),
            joint: f.joint.clone(),
        });
    }
    Err(ModelError::UnknownSensorLink {
        what,
        sensor: sensor.to_string(),
        link: link.to_string(),
    })
}

fn check_array(what: &'static str, name: &str, field: &str, v: &[f64]) -> Result<(), ModelError> {
    v.iter().try_for_each(|&x| check_num(what, name, field, x))
}
