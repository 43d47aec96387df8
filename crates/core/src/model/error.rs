//! Why a model could not be built: every variant names the offending element.

use std::fmt;

/// An error while loading, validating or converting a [`Model`](super::Model).
///
/// `what` fields name the kind of element (`"joint"`, `"link"`, `"marker"`, `"IMU"`,
/// `"sensor"`); `name` fields its name, `field` the attribute or member at fault.
#[derive(Debug, Clone, PartialEq)]
pub enum ModelError {
    /// The XML could not be parsed; the parser's message.
    Xml { message: String },
    /// A joint names a parent link that does not exist.
    MissingParentLink { joint: String, link: String },
    /// A joint names a child link that does not exist.
    MissingChildLink { joint: String, link: String },
    /// The joints form a cycle through these links.
    Cycle { links: Vec<String> },
    /// More than one link is not the child of any joint.
    MultipleRoots { roots: Vec<String> },
    /// The model has no link at all.
    NoLinks,
    /// A link is the child of two or more joints.
    MultipleParents { link: String, joints: Vec<String> },
    /// A sensor, marker or IMU is attached to a link that does not exist.
    UnknownSensorLink {
        what: &'static str,
        sensor: String,
        link: String,
    },
    /// A sensor, marker or IMU is attached to a link that only exists in the other
    /// representation: an intermediate link of a revolute triple that was fused into `joint`
    /// (or, in an Euler model, one of the links an expanded `joint` introduced).
    SensorOnRemovedLink {
        what: &'static str,
        sensor: String,
        link: String,
        joint: String,
    },
    /// A revolute or prismatic joint has a zero axis.
    ZeroAxis { joint: String },
    /// A revolute or prismatic joint's axis is not of unit length (loaders normalise axes; this
    /// is raised for hand-built models).
    NonUnitAxis { joint: String },
    /// A rotation (joint origin, `post`, sensor frame) is not orthonormal with determinant +1.
    InvalidRotation {
        what: &'static str,
        name: String,
        field: String,
    },
    /// A number is NaN or infinite.
    NonFinite {
        what: &'static str,
        name: String,
        field: String,
    },
    /// A translation (joint origin, marker or IMU position) is longer than
    /// [`MAX_MODEL_LENGTH`] in one coordinate.
    OutOfRange {
        what: &'static str,
        name: String,
        field: String,
        value: f64,
    },
    /// A number could not be parsed, or a vector has the wrong number of components.
    BadNumber {
        what: &'static str,
        name: String,
        field: String,
        value: String,
    },
    /// Joint limits with `lower > upper`.
    InvalidLimits {
        joint: String,
        lower: f64,
        upper: f64,
    },
    /// Two elements of one kind share a name.
    Duplicate { what: &'static str, name: String },
    /// A `<sensor>` element that cannot be read (missing name or parent link, bad origin).
    InvalidSensor { sensor: String, message: String },
    /// A sensor layout that cannot be read or applied (the serde message, or the problem).
    Layout { message: String },
    /// A file could not be read.
    Io { path: String, message: String },
    /// An API call named a joint, link, marker or IMU that does not exist.
    UnknownName { what: &'static str, name: String },
    /// A URDF joint type this crate does not model (planar, or a type URDF does not define).
    UnsupportedJoint { joint: String, joint_type: String },
    /// An [`EulerSpec`](super::EulerSpec) that does not fit its joint.
    InvalidEulerSpec { joint: String, message: String },
    /// The joint kind is not allowed in the model's representation (spherical or floating joint
    /// in an Euler model).
    WrongRepresentation { joint: String, kind: &'static str },
    /// `Joint::lie_joint` of an Euler model does not describe a valid expansion.
    InvalidLieMapping { joint: String, message: String },
    /// A configuration does not match the model(s) it is converted between.
    ConfigurationMismatch { message: String },
}

/// One line: a line break quoted from the input (a name, an XML or JSON excerpt) is written as
/// `\n` (`\r`), so that a message is always one line.
impl fmt::Display for ModelError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let text = Raw(self).to_string();
        if text.contains(['\n', '\r']) {
            f.write_str(&text.replace('\n', "\\n").replace('\r', "\\r"))
        } else {
            f.write_str(&text)
        }
    }
}

/// The message as composed, before line breaks are escaped.
struct Raw<'a>(&'a ModelError);

impl fmt::Display for Raw<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        use ModelError::*;
        match self.0 {
            Xml { message } => write!(f, "malformed XML: {message}"),
            MissingParentLink { joint, link } => {
                write!(f, "joint '{joint}': parent link '{link}' does not exist")
            }
            MissingChildLink { joint, link } => {
                write!(f, "joint '{joint}': child link '{link}' does not exist")
            }
            Cycle { links } => write!(f, "the joints form a cycle through links {}", list(links)),
            MultipleRoots { roots } => write!(
                f,
                "the tree has {} roots (links that are no joint's child): {}; exactly one is required",
                roots.len(),
                list(roots)
            ),
            NoLinks => write!(f, "the model has no links"),
            MultipleParents { link, joints } => write!(
                f,
                "link '{link}' is the child of more than one joint: {}",
                list(joints)
            ),
            UnknownSensorLink { what, sensor, link } => {
                write!(f, "{what} '{sensor}' is attached to unknown link '{link}'")
            }
            SensorOnRemovedLink { what, sensor, link, joint } => write!(
                f,
                "{what} '{sensor}' is attached to link '{link}', an intermediate link of the chain \
                 of one-dof joints fused into joint '{joint}'; the fused (Lie) model has no such \
                 link: attach the sensor to the child link of '{joint}', or load without fusion"
            ),
            ZeroAxis { joint } => write!(f, "joint '{joint}' has a zero axis"),
            NonUnitAxis { joint } => write!(f, "joint '{joint}' has an axis of non-unit length"),
            InvalidRotation { what, name, field } => write!(
                f,
                "{what} '{name}': {field} is not a rotation (orthonormal, determinant +1)"
            ),
            NonFinite { what, name, field } => {
                write!(f, "{what} '{name}': {field} is not a finite number (NaN or infinite)")
            }
            OutOfRange { what, name, field, value } => write!(
                f,
                "{what} '{name}': {field} has a coordinate of {value:e} m, beyond the plausible \
                 ±{MAX_MODEL_LENGTH:e} m"
            ),
            BadNumber { what, name, field, value } => {
                write!(f, "{what} '{name}': {field} = \"{value}\" is not a valid number list")
            }
            InvalidLimits { joint, lower, upper } => write!(
                f,
                "joint '{joint}': lower limit {lower} is greater than upper limit {upper}"
            ),
            Duplicate { what, name } => write!(f, "duplicate {what} name '{name}'"),
            InvalidSensor { sensor, message } => write!(f, "sensor '{sensor}': {message}"),
            Layout { message } => write!(f, "malformed sensor layout: {message}"),
            Io { path, message } => write!(f, "cannot read '{path}': {message}"),
            UnknownName { what, name } => write!(f, "unknown {what} '{name}'"),
            UnsupportedJoint { joint, joint_type } => {
                write!(f, "joint '{joint}': unsupported joint type '{joint_type}'")
            }
            InvalidEulerSpec { joint, message } => {
                write!(f, "joint '{joint}': invalid Euler decomposition: {message}")
            }
            WrongRepresentation { joint, kind } => write!(
                f,
                "joint '{joint}' is {kind}, which an Euler-representation model cannot hold"
            ),
            InvalidLieMapping { joint, message } => {
                write!(f, "joint '{joint}': invalid Lie-joint mapping: {message}")
            }
            ConfigurationMismatch { message } => write!(f, "configuration mismatch: {message}"),
        }
    }
}

impl std::error::Error for ModelError {}

/// `'a', 'b', 'c'`.
fn list(names: &[String]) -> String {
    names
        .iter()
        .map(|n| format!("'{n}'"))
        .collect::<Vec<_>>()
        .join(", ")
}

/// Largest coordinate of a joint origin, marker or IMU position in a model: 10 km (a body is
/// metres; a model in millimetres by mistake is 10³ m). Beyond it the forward kinematics can
/// overflow, so that every update would fail.
pub const MAX_MODEL_LENGTH: f64 = 1e4;

/// Largest URDF or sensor-layout file read: 64 MiB (a full-body URDF is tens of kilobytes).
pub const MAX_MODEL_FILE_BYTES: u64 = 64 << 20;

/// Reads a URDF or layout file as text, refusing a directory and anything over
/// [`MAX_MODEL_FILE_BYTES`] (by size, or by a capped read for a pipe or device).
pub(crate) fn read_model_file(path: &std::path::Path) -> Result<String, ModelError> {
    use std::io::Read as _;
    let io = |message: String| ModelError::Io {
        path: path.display().to_string(),
        message,
    };
    let file = std::fs::File::open(path).map_err(|e| io(e.to_string()))?;
    let meta = file.metadata().map_err(|e| io(e.to_string()))?;
    if meta.is_dir() {
        return Err(io("is a directory".into()));
    }
    let too_big = || {
        io(format!(
            "larger than the limit of {MAX_MODEL_FILE_BYTES} bytes"
        ))
    };
    if meta.is_file() && meta.len() > MAX_MODEL_FILE_BYTES {
        return Err(too_big());
    }
    let mut bytes = Vec::new();
    file.take(MAX_MODEL_FILE_BYTES + 1)
        .read_to_end(&mut bytes)
        .map_err(|e| io(e.to_string()))?;
    if bytes.len() as u64 > MAX_MODEL_FILE_BYTES {
        return Err(too_big());
    }
    String::from_utf8(bytes).map_err(|e| io(format!("not UTF-8 text: {e}")))
}
