//! Readers and writers of recordings and models.
//!
//! Every reader returns data in SI units (metres, seconds; joint angles as stored, with
//! [`JointAngleTable::to_radians`] to convert) and never panics on bad input: a malformed, truncated
//! or unsupported file gives an [`IoError`] that names the file, the line, frame or byte where
//! the problem was found, and the problem.
//!
//! | module | format | result |
//! |---|---|---|
//! | [`c3d`] | C3D motion capture (points; parameters, analog and force-plate descriptions) | [`MarkerTrajectory`], [`C3dFile`] |
//! | [`trc`] | OpenSim TRC marker trajectories (read and write) | [`MarkerTrajectory`] |
//! | [`mot`] | OpenSim `.mot` / `.sto` tables (e.g. inverse-kinematics results; read and write) | [`JointAngleTable`] |
//! | [`osim`] | OpenSim `.osim` models and marker sets | [`OsimModel`] |
//! | [`markers`] | the in-memory marker trajectory, resampling and label selection | |
//! | [`csv`] | joint angles, rotations, marker residuals/NIS (write); IMU samples (read and write) | CSV text |
//! | [`bvh`] | Biovision hierarchy of an estimated motion (write; read back for checks) | BVH text |
//!
//! Occluded marker samples are stored as `NaN` in all three coordinates.

pub mod amc;
pub mod asf;
pub mod biomod;
pub mod bvh;
pub mod c3d;
pub mod csv;
pub mod markers;
pub mod mot;
pub mod osim;
pub mod trc;

pub use amc::{read_amc, read_amc_str, AmcMotion};
pub use asf::{cmu_marker_layout, read_asf, read_asf_str, AsfSkeleton};
pub use biomod::{read_biomod, read_biomod_str, BioMod};
pub use c3d::{read_c3d, read_c3d_bytes, read_c3d_file, C3dFile};
pub use markers::MarkerTrajectory;
pub use mot::{read_mot, read_mot_str, write_mot, write_mot_string, JointAngleTable};
pub use osim::{
    osim_from_urdf_str, read_marker_set, read_osim, read_osim_str, FromOsim, OsimCoordinate,
    OsimModel,
};
pub use trc::{read_trc, read_trc_str, write_fill_flags, write_trc, write_trc_string};

use std::fmt;
use std::path::{Path, PathBuf};

/// Where in the input a problem was found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum Location {
    /// A text line, 1-based as an editor shows it.
    Line(usize),
    /// A frame (sample instant), 0-based index into the recording.
    Frame(usize),
    /// A byte offset from the start of the file, 0-based.
    Byte(usize),
}

impl fmt::Display for Location {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Location::Line(n) => write!(f, "line {n}"),
            Location::Frame(k) => write!(f, "frame {k} (0-based)"),
            Location::Byte(b) => write!(f, "byte {b}"),
        }
    }
}

/// Error from a reader or writer in [`crate::io`].
///
/// Displays as `FILE: LOCATION: PROBLEM`, e.g.
/// `../shared/data/x.trc: line 7: expected 125 values, found 98`; `FILE` is `<input>` for
/// in-memory input and the location is left out when it does not apply.
#[derive(Debug)]
pub struct IoError {
    file: Option<PathBuf>,
    location: Option<Location>,
    problem: String,
    source: Option<std::io::Error>,
}

impl IoError {
    /// A new error with a problem description and neither file nor location.
    pub fn new(problem: impl Into<String>) -> Self {
        IoError {
            file: None,
            location: None,
            problem: problem.into(),
            source: None,
        }
    }

    /// The same error, located at `location` (keeps an earlier location).
    pub fn at(mut self, location: Location) -> Self {
        if self.location.is_none() {
            self.location = Some(location);
        }
        self
    }

    /// The same error, attributed to `path` (keeps an earlier file).
    pub fn in_file(mut self, path: &Path) -> Self {
        if self.file.is_none() {
            self.file = Some(path.to_path_buf());
        }
        self
    }

    /// An operating-system error while opening, reading or writing `path`.
    pub fn from_io(path: &Path, what: &str, err: std::io::Error) -> Self {
        IoError {
            file: Some(path.to_path_buf()),
            location: None,
            problem: format!("cannot {what}: {err}"),
            source: Some(err),
        }
    }

    /// The file the error is about, if the input came from a file.
    pub fn file(&self) -> Option<&Path> {
        self.file.as_deref()
    }

    /// Where in the input the problem was found, when that is known.
    pub fn location(&self) -> Option<Location> {
        self.location
    }

    /// The problem, without file and location.
    pub fn problem(&self) -> &str {
        &self.problem
    }
}

impl fmt::Display for IoError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match &self.file {
            Some(p) => write!(f, "{}", p.display())?,
            None => write!(f, "<input>")?,
        }
        if let Some(loc) = &self.location {
            write!(f, ": {loc}")?;
        }
        write!(f, ": {}", self.problem)
    }
}

impl std::error::Error for IoError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        self.source
            .as_ref()
            .map(|e| e as &(dyn std::error::Error + 'static))
    }
}

/// Largest file the text readers (TRC, MOT, ASF/AMC, bioMod, CSV) read: 1 GiB.
pub const MAX_TEXT_BYTES: u64 = 1 << 30;

/// Reads a whole file as bytes, refusing a directory and anything over [`MAX_TEXT_BYTES`]
/// (by its size for a regular file, by a capped read for a pipe or device such as /dev/zero).
pub(crate) fn read_file_bytes(path: &Path) -> Result<Vec<u8>, IoError> {
    read_file_capped(path, MAX_TEXT_BYTES, "the readers'", 0, |_| Ok(()))
}

/// Reads `path` whole, refusing a directory and files over `max` bytes (`reader` names whose
/// limit it is in the message): by `stat` for a regular file, by a capped read otherwise. The
/// first `head` bytes are read and passed to `check_head` first, so that a stream that is not of
/// the format (e.g. /dev/zero) is not read on.
pub(crate) fn read_file_capped(
    path: &Path,
    max: u64,
    reader: &str,
    head: usize,
    check_head: impl Fn(&[u8]) -> Result<(), IoError>,
) -> Result<Vec<u8>, IoError> {
    use std::io::Read as _;
    let file = std::fs::File::open(path).map_err(|e| IoError::from_io(path, "open the file", e))?;
    let meta = file
        .metadata()
        .map_err(|e| IoError::from_io(path, "stat the file", e))?;
    if meta.is_dir() {
        return Err(IoError::new("is a directory, not a file").in_file(path));
    }
    let too_big = |n: u64| {
        IoError::new(format!(
            "file is {n} bytes or more, larger than {reader} limit of {max} bytes"
        ))
        .in_file(path)
    };
    if meta.is_file() && meta.len() > max {
        return Err(too_big(meta.len()));
    }
    let read_err = |e| IoError::from_io(path, "read the file", e);
    let mut bytes = Vec::new();
    let mut r = file.take(max + 1);
    (&mut r)
        .take(head as u64)
        .read_to_end(&mut bytes)
        .map_err(read_err)?;
    if head > 0 && bytes.len() == head {
        check_head(&bytes).map_err(|e| e.in_file(path))?;
    }
    r.read_to_end(&mut bytes).map_err(read_err)?;
    if bytes.len() as u64 > max {
        return Err(too_big(bytes.len() as u64));
    }
    Ok(bytes)
}

/// Reads a whole file as text. Bytes that are not UTF-8 (e.g. a Windows-1252 path in a TRC
/// header) become U+FFFD rather than an error: the formats read here are ASCII where it matters.
pub(crate) fn read_file_text(path: &Path) -> Result<String, IoError> {
    let bytes = read_file_bytes(path)?;
    Ok(match String::from_utf8(bytes) {
        Ok(s) => s,
        Err(e) => String::from_utf8_lossy(e.as_bytes()).into_owned(),
    })
}

/// Length unit name (as in C3D `POINT:UNITS` or TRC `Units`) to its size in metres.
pub(crate) fn unit_to_metres(unit: &str) -> Option<f64> {
    match unit.trim().to_ascii_lowercase().as_str() {
        "mm" | "millimeter" | "millimeters" | "millimetre" | "millimetres" => Some(1e-3),
        "cm" | "centimeter" | "centimeters" | "centimetre" | "centimetres" => Some(1e-2),
        "dm" => Some(0.1),
        "m" | "meter" | "meters" | "metre" | "metres" => Some(1.0),
        "in" | "inch" | "inches" => Some(0.0254),
        _ => None,
    }
}
