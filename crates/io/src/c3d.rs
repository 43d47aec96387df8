//! C3D motion-capture files: 3-D point trajectories, with the parameter section, analog channel
//! and force-plate descriptions.
//!
//! # What is read
//! [`read_c3d`] / [`read_c3d_bytes`] return the points as a [`MarkerTrajectory`] in metres with
//! occluded samples as `NaN`; [`read_c3d_file`] / [`C3dFile::from_bytes`] return a [`C3dFile`]
//! that also holds the residuals and camera masks, the raw labels, the analog channels (labels,
//! units, scales, rate; the analog samples themselves are skipped), the force plates
//! (`FORCE_PLATFORM` group), every parameter, and the warnings about faults that were tolerated.
//!
//! - **Processors**: Intel (little endian), DEC (little-endian words, VAX F-floats) and
//!   SGI/MIPS (big endian), from the parameter header's fourth byte; INT and REAL storage, from
//!   the sign of `POINT:SCALE` (the header's scale when the parameter is missing).
//! - **Layout**: the header's pointers are honoured (parameter block, data start block, point
//!   count, analog words per frame, frame range: c3d.org sample08 B–D); `POINT:DATA_START` is
//!   used only when the header's data block is unusable. `TRIAL:ACTUAL_START_FIELD` /
//!   `ACTUAL_END_FIELD` extend the frame range past the header's 65 535.
//! - **Units**: `POINT:UNITS` (`mm`, `cm`, `m`, `in`; missing or blank = mm) is converted to
//!   metres. Integer data are multiplied by `|POINT:SCALE|` first.
//! - **Labels**: `POINT:LABELS` (continued by `LABELS2`, …), trimmed. A label repeated in the
//!   file (BTS sample28) gets `#2`, `#3`, … with a warning. In the [`MarkerTrajectory`] a subject
//!   prefix is dropped (`Male:LFHD` → `LFHD`, everything up to the last `:`) unless two labels
//!   would then be equal; [`C3dFile::raw_labels`] keeps the prefixes. A point without a label is
//!   called `POINT<n>` (1-based).
//! - **Occlusion**: a sample is invalid (`NaN`) when its fourth word is negative (the C3D
//!   "invalid point" flag, usually −1) or a coordinate is not finite. Otherwise the low byte of
//!   the fourth word × `|POINT:SCALE|` is the residual and the high byte (7 bits) the camera
//!   mask; in REAL files the fourth word is a float holding that integer.
//! - **Tolerated faults** (each gives a line in [`C3dFile::warnings`]): `POINT:DATA_START` 0 or
//!   wrong (PhoeniX), zero-length description strings, numeric parameters of an unexpected type
//!   (REAL `ANALOG:OFFSET`), missing `POINT:RATE`/`SCALE`/`UNITS` (BTS; the header's values are
//!   used), duplicate labels, `POINT:USED` or `ANALOG:USED` disagreeing with the header, a
//!   parameter past the section's block count, a wrong or backward record offset, and a header
//!   scale whose sign contradicts `POINT:SCALE` (the one the file size fits is used). See
//!   `params.rs` for the parameter-record faults.
//! - **Errors** name the field that cannot be read (`header word 9 (data start block)`,
//!   `POINT:UNITS`, …) and never show a Rust type name. A data section too short for the frames
//!   is an error, never a silent truncation. Files larger than [`MAX_C3D_BYTES`] are refused
//!   before reading; a non-regular file (pipe, device) is read no further than that.
//!
//! The CMU "analog-rate quirk" of `01_01.c3d` (1 analog sample per frame with no channels,
//! `ANALOG:RATE` = 600 at 120 Hz) does not matter: only the header's analog word count per frame
//! (0 there) enters the frame layout.

mod params;

pub use params::{Group, Parameter, ParameterData, Parameters};

use super::{unit_to_metres, IoError, Location, MarkerTrajectory};
use std::collections::{HashMap, HashSet};
use std::path::Path;

const BLOCK: usize = 512;

/// Largest C3D file the readers accept (1 GiB): a 65 535-frame trial of 1 000 REAL points is
/// about 1 GB.
pub const MAX_C3D_BYTES: u64 = 1 << 30;

/// Reads the 3-D points of a C3D file as a marker trajectory in metres (see the [module
/// docs](self) for units, labels and occlusion). Warnings are dropped; [`read_c3d_file`] keeps
/// them.
pub fn read_c3d(path: impl AsRef<Path>) -> Result<MarkerTrajectory, IoError> {
    let path = path.as_ref();
    let bytes = read_capped(path)?;
    read_c3d_bytes(&bytes).map_err(|e| e.in_file(path))
}

/// Reads the 3-D points of a C3D file held in memory (see [`read_c3d`]); a file without points
/// is an error.
pub fn read_c3d_bytes(bytes: &[u8]) -> Result<MarkerTrajectory, IoError> {
    let f = C3dFile::from_bytes(bytes)?;
    if f.markers.labels.is_empty() {
        return Err(IoError::new(
            "C3D header word 2 (number of 3-D points) is 0: the file holds no 3-D points",
        )
        .at(Location::Byte(2)));
    }
    Ok(f.markers)
}

/// Reads a whole C3D file with its parameters, analog and force-plate descriptions and warnings.
pub fn read_c3d_file(path: impl AsRef<Path>) -> Result<C3dFile, IoError> {
    let path = path.as_ref();
    let bytes = read_capped(path)?;
    C3dFile::from_bytes(&bytes).map_err(|e| e.in_file(path))
}

/// Reads `path` whole, refusing files over [`MAX_C3D_BYTES`] and streams whose first block is
/// not a C3D header.
fn read_capped(path: &Path) -> Result<Vec<u8>, IoError> {
    crate::read_file_capped(path, MAX_C3D_BYTES, "the C3D reader's", BLOCK, |h| {
        if h[1] == 0x50 {
            Ok(())
        } else {
            Err(bad_magic(h[1]))
        }
    })
}

fn bad_magic(b: u8) -> IoError {
    IoError::new(format!(
        "not a C3D file: header byte 2 is 0x{b:02x}, a C3D file has 0x50"
    ))
    .at(Location::Byte(1))
}

/// Processor (number format) of a C3D file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Processor {
    /// Intel: little-endian integers, IEEE floats.
    Intel,
    /// DEC: little-endian integers, VAX F-floats.
    Dec,
    /// SGI/MIPS: big-endian integers and IEEE floats.
    Mips,
}

impl Processor {
    /// The name C3D documentation uses (`Intel`, `DEC`, `MIPS`).
    pub fn name(self) -> &'static str {
        match self {
            Processor::Intel => "Intel",
            Processor::Dec => "DEC",
            Processor::Mips => "MIPS",
        }
    }

    fn u16(self, b: [u8; 2]) -> u16 {
        match self {
            Processor::Intel | Processor::Dec => u16::from_le_bytes(b),
            Processor::Mips => u16::from_be_bytes(b),
        }
    }

    fn i16(self, b: [u8; 2]) -> i16 {
        self.u16(b) as i16
    }

    fn f32(self, b: [u8; 4]) -> f32 {
        match self {
            Processor::Intel => f32::from_le_bytes(b),
            Processor::Mips => f32::from_be_bytes(b),
            Processor::Dec => vax_f32([b[2], b[3], b[0], b[1]]),
        }
    }
}

/// VAX F-float (16-bit words swapped into IEEE order) to IEEE: same layout, exponent bias 129
/// instead of 127 with the mantissa in [0.5, 1), i.e. the IEEE reading divided by 4. Exponent 0
/// is zero (or the reserved operand, read as NaN when the sign is set).
fn vax_f32(swapped_le: [u8; 4]) -> f32 {
    let bits = u32::from_le_bytes(swapped_le);
    let exp = (bits >> 23) & 0xff;
    match exp {
        0 if bits >> 31 == 1 => f32::NAN,
        0 => 0.0,
        // Lower the exponent by 2 exactly; no IEEE overflow for VAX exponent 255.
        3.. => f32::from_bits(bits - (2 << 23)),
        // Would be subnormal in IEEE: let the division round.
        _ => f32::from_bits(bits) / 4.0,
    }
}

/// An analog channel's description (its samples are not read).
#[derive(Debug, Clone, PartialEq)]
pub struct AnalogChannel {
    /// `ANALOG:LABELS` entry (`ANALOG<n>` when missing).
    pub label: String,
    /// `ANALOG:DESCRIPTIONS` entry.
    pub description: String,
    /// `ANALOG:UNITS` entry (`""` when missing).
    pub units: String,
    /// `ANALOG:SCALE` entry (1 when missing).
    pub scale: f64,
    /// `ANALOG:OFFSET` entry (0 when missing).
    pub offset: f64,
}

/// The analog block of a C3D file.
#[derive(Debug, Clone, PartialEq)]
pub struct AnalogInfo {
    /// Channels, `ANALOG:USED` of them.
    pub channels: Vec<AnalogChannel>,
    /// Sampling rate in Hz (`ANALOG:RATE`, else samples per frame × point rate).
    pub rate: f64,
    /// Analog samples per channel and 3-D frame (header word 10).
    pub samples_per_frame: usize,
    /// `ANALOG:GEN_SCALE` (1 when missing).
    pub gen_scale: f64,
}

/// A force plate from the `FORCE_PLATFORM` group.
#[derive(Debug, Clone, PartialEq)]
pub struct ForcePlate {
    /// `FORCE_PLATFORM:TYPE` (1–4, or 0 when missing).
    pub kind: i32,
    /// Its analog channels, 1-based as in `FORCE_PLATFORM:CHANNEL`.
    pub channels: Vec<usize>,
    /// The four corners in metres in the lab frame (`FORCE_PLATFORM:CORNERS`), empty if missing.
    pub corners: Vec<[f64; 3]>,
    /// `FORCE_PLATFORM:ORIGIN` in metres (plate frame), zero if missing.
    pub origin: [f64; 3],
}

/// A whole C3D file: points with residuals, descriptions, parameters, warnings.
#[derive(Debug, Clone, PartialEq)]
pub struct C3dFile {
    /// Number format of the file.
    pub processor: Processor,
    /// REAL (float) storage; INT otherwise.
    pub float: bool,
    /// The points in metres, labels without subject prefixes (see the module docs).
    pub markers: MarkerTrajectory,
    /// Labels as in the file (trimmed, repeated ones numbered), one per point.
    pub raw_labels: Vec<String>,
    /// Residual of each sample in metres, `frames × points`, `NaN` where invalid.
    pub residuals: Vec<f64>,
    /// Camera mask of each sample (7 bits), `frames × points`, 0 where invalid.
    pub camera_masks: Vec<u8>,
    /// `POINT:UNITS` as stored (`mm` when missing).
    pub units: String,
    /// `POINT:SCALE` (negative = REAL storage).
    pub scale: f64,
    /// Number of the first frame (1-based, from the header).
    pub first_frame: usize,
    /// The analog block.
    pub analog: AnalogInfo,
    /// Force plates.
    pub force_plates: Vec<ForcePlate>,
    /// Every parameter of the file.
    pub parameters: Parameters,
    /// Faults that were tolerated, one line each.
    pub warnings: Vec<String>,
}

fn err_at(problem: String, byte: usize) -> IoError {
    IoError::new(problem).at(Location::Byte(byte))
}

impl C3dFile {
    /// Parses a C3D file held in memory (see the [module docs](self)).
    pub fn from_bytes(bytes: &[u8]) -> Result<C3dFile, IoError> {
        if bytes.is_empty() {
            return Err(IoError::new("empty input: not a C3D file"));
        }
        if bytes.len() < BLOCK {
            return Err(IoError::new(format!(
                "not a C3D file or truncated: {} bytes, shorter than the 512-byte header",
                bytes.len()
            )));
        }
        if bytes[1] != 0x50 {
            return Err(bad_magic(bytes[1]));
        }
        let mut warnings = Vec::new();
        let parameter_block = bytes[0] as usize;
        if parameter_block < 2 {
            return Err(err_at(
                format!("C3D header byte 1 (parameter block) is {parameter_block}: it must be 2 or more"),
                0,
            ));
        }
        let pstart = (parameter_block - 1) * BLOCK;
        if bytes.len() < pstart + 4 {
            return Err(err_at(
                format!(
                    "truncated C3D file: header byte 1 puts the parameter section at block \
                     {parameter_block} (byte {pstart}), past the end ({} bytes)",
                    bytes.len()
                ),
                pstart,
            ));
        }
        let p = match bytes[pstart + 3] {
            0x54 => Processor::Intel,
            0x55 => Processor::Dec,
            0x56 => Processor::Mips,
            other => {
                return Err(err_at(
                    format!(
                        "C3D parameter header byte 4 (processor type) is 0x{other:02x}: \
                         expected 0x54 (Intel), 0x55 (DEC) or 0x56 (MIPS)"
                    ),
                    pstart + 3,
                ))
            }
        };
        let word = |i: usize| p.u16([bytes[2 * i - 2], bytes[2 * i - 1]]) as usize;
        let hfloat = |i: usize| {
            let b = 2 * i - 2;
            p.f32([bytes[b], bytes[b + 1], bytes[b + 2], bytes[b + 3]]) as f64
        };
        let points = word(2);
        let header_analog_words = word(3);
        let (first, last) = (word(4), word(5));
        let header_scale = hfloat(7);
        let header_data_block = word(9);
        let header_analog_per_frame = word(10);
        let header_rate = hfloat(11);

        let usable_block = |b: usize| b > parameter_block && (b - 1) * BLOCK <= bytes.len();
        let limit = if usable_block(header_data_block) {
            (header_data_block - 1) * BLOCK
        } else {
            bytes.len()
        };
        let par = params::parse(bytes, pstart, limit, p, &mut warnings);

        // Data start: the header, else POINT:DATA_START.
        let param_data_start = par
            .get("POINT", "DATA_START")
            .and_then(|q| q.unsigned().first().copied())
            .map(|v| v as usize);
        let data_block = if usable_block(header_data_block) {
            if let Some(d) = param_data_start.filter(|&d| d != header_data_block) {
                warnings.push(format!(
                    "POINT:DATA_START is {d}: the header's data start block {header_data_block} is used"
                ));
            }
            header_data_block
        } else if let Some(d) = param_data_start.filter(|&d| usable_block(d)) {
            warnings.push(format!(
                "header word 9 (data start block) is {header_data_block}: POINT:DATA_START {d} is used"
            ));
            d
        } else {
            return Err(err_at(
                format!(
                    "C3D header word 9 (data start block) is {header_data_block} and \
                     POINT:DATA_START is {}: neither is a block after the parameter block \
                     {parameter_block} within the file ({} bytes)",
                    param_data_start.map_or("missing".to_string(), |d| d.to_string()),
                    bytes.len()
                ),
                16,
            ));
        };
        let dstart = (data_block - 1) * BLOCK;

        if let Some(used) = par
            .get("POINT", "USED")
            .and_then(|q| q.unsigned().first().copied())
        {
            if used as usize != points {
                warnings.push(format!(
                    "POINT:USED is {used} but the header (word 2) has {points} points: the header is used"
                ));
            }
        }

        // Frame range: the header; the TRIAL fields past 65 535 frames.
        let trial = |name: &str| {
            par.get("TRIAL", name).map(|q| {
                let v = q.unsigned();
                v.first().copied().unwrap_or(0.0) as usize
                    + 65536 * v.get(1).copied().unwrap_or(0.0) as usize
            })
        };
        let (first, last) = match (trial("ACTUAL_START_FIELD"), trial("ACTUAL_END_FIELD")) {
            (Some(s), Some(e)) if e >= s && s >= 1 && (last == 65535 || last < first) => {
                if last < first {
                    warnings.push(format!(
                        "header words 4–5 (frame range) {first}–{last} are reversed: \
                         TRIAL:ACTUAL_START_FIELD–ACTUAL_END_FIELD {s}–{e} is used"
                    ));
                }
                (s, e)
            }
            _ => (first, last),
        };
        if last < first {
            return Err(err_at(
                format!(
                    "C3D header words 4–5 (frame range): last frame {last} is before first frame {first}"
                ),
                6,
            ));
        }
        let frames = last - first + 1;

        // Scale and storage format.
        let param_scale = par.number("POINT", "SCALE");
        let scale = match param_scale {
            Some(s) if s.is_finite() && s != 0.0 => s,
            _ => {
                if header_scale.is_finite() && header_scale != 0.0 {
                    warnings.push(format!(
                        "POINT:SCALE is missing or 0: the header's scale {header_scale} is used"
                    ));
                    header_scale
                } else {
                    return Err(err_at(
                        format!(
                            "C3D POINT:SCALE is {} and header words 7–8 (scale) hold \
                             {header_scale}: the point scale is unknown",
                            param_scale.map_or("missing".to_string(), |s| s.to_string())
                        ),
                        12,
                    ));
                }
            }
        };
        let analog_alt = par
            .get("ANALOG", "USED")
            .and_then(|q| q.unsigned().first().copied())
            .map(|u| u as usize * header_analog_per_frame.max(1));
        let fits = |float: bool, analog_words: usize| {
            let w = if float { 4 } else { 2 };
            let frame_bytes = (points * 4 + analog_words) * w;
            frames
                .checked_mul(frame_bytes)
                .is_some_and(|n| n <= bytes.len().saturating_sub(dstart))
        };
        let mut float = scale < 0.0;
        let header_float = header_scale < 0.0;
        if header_float != float && header_scale.is_finite() && header_scale != 0.0 {
            if !fits(float, header_analog_words) && fits(header_float, header_analog_words) {
                warnings.push(format!(
                    "POINT:SCALE {scale} and the header's scale {header_scale} disagree on the \
                     storage: the file size fits the header's ({})",
                    if header_float { "REAL" } else { "INT" }
                ));
                float = header_float;
            } else {
                warnings.push(format!(
                    "POINT:SCALE {scale} and the header's scale {header_scale} disagree on the \
                     storage: POINT:SCALE's ({}) is used",
                    if float { "REAL" } else { "INT" }
                ));
            }
        }
        let mut analog_words = header_analog_words;
        if let Some(alt) = analog_alt.filter(|&a| a != header_analog_words) {
            if !fits(float, analog_words) && fits(float, alt) {
                warnings.push(format!(
                    "header word 3 ({header_analog_words} analog samples per frame) does not fit \
                     the file; ANALOG:USED × samples per frame = {alt} does and is used"
                ));
                analog_words = alt;
            }
        }

        // The data must hold every frame before anything is sized from the counts.
        let w = if float { 4 } else { 2 };
        let frame_bytes = (points * 4 + analog_words) * w;
        let available = bytes.len() - dstart;
        if let Some(complete) = available.checked_div(frame_bytes) {
            if complete < frames {
                return Err(IoError::new(format!(
                    "truncated C3D data: the header promises {frames} frames of {frame_bytes} \
                     bytes from block {data_block} but the data section holds {complete} complete frames"
                ))
                .at(Location::Frame(complete)));
            }
        }

        let point_rate = match par.number("POINT", "RATE") {
            Some(r) if r.is_finite() && r > 0.0 => {
                if header_rate.is_finite() && (header_rate - r).abs() > 1e-3 * r {
                    warnings.push(format!(
                        "POINT:RATE {r} Hz differs from the header's frame rate {header_rate} Hz: POINT:RATE is used"
                    ));
                }
                r
            }
            other => {
                if header_rate.is_finite() && header_rate > 0.0 {
                    warnings.push(format!(
                        "POINT:RATE is {}: the header's frame rate {header_rate} Hz is used",
                        other.map_or("missing".to_string(), |r| r.to_string())
                    ));
                    header_rate
                } else {
                    return Err(err_at(
                        format!(
                            "C3D POINT:RATE is {} and header words 11–12 (frame rate) hold \
                             {header_rate}: no valid point rate",
                            other.map_or("missing".to_string(), |r| r.to_string())
                        ),
                        20,
                    ));
                }
            }
        };

        let units = match par.get("POINT", "UNITS").map(Parameter::text) {
            Some(u) if !u.is_empty() => u,
            Some(_) => "mm".to_string(),
            None => {
                warnings.push("POINT:UNITS is missing: mm (the C3D default) is assumed".into());
                "mm".to_string()
            }
        };
        let unit = unit_to_metres(&units).ok_or_else(|| {
            IoError::new(format!(
                "unsupported C3D POINT:UNITS {units:?} (expected mm, cm, m or in)"
            ))
        })?;

        for group in ["POINT", "ANALOG"] {
            if let Some(d) = par.get(group, "DESCRIPTIONS") {
                if d.dimensions.first() == Some(&0) && d.dimensions.len() > 1 {
                    warnings.push(format!(
                        "{group}:DESCRIPTIONS has strings of length 0: the descriptions are empty"
                    ));
                }
            }
        }
        if let Some(o) = par.get("ANALOG", "OFFSET") {
            if matches!(o.data, ParameterData::Float(_)) {
                warnings.push("ANALOG:OFFSET is stored as REAL: read as numbers".into());
            }
        }

        let raw_labels = point_labels(&par, points, &mut warnings);
        let labels = bare_labels(&raw_labels);

        // The points.
        let n = points;
        let mut xyz = Vec::with_capacity(frames * n * 3);
        let mut residuals = Vec::with_capacity(frames * n);
        let mut camera_masks = Vec::with_capacity(frames * n);
        let coord_scale = if float { unit } else { unit * scale.abs() };
        let residual_scale = unit * scale.abs();
        let point_bytes = 4 * w;
        for k in (0..frames).take_while(|_| n > 0) {
            let at = dstart + k * frame_bytes;
            for pt in bytes[at..at + n * point_bytes].chunks_exact(point_bytes) {
                let (c, fourth) = if float {
                    let f = |i: usize| {
                        p.f32([pt[4 * i], pt[4 * i + 1], pt[4 * i + 2], pt[4 * i + 3]]) as f64
                    };
                    ([f(0), f(1), f(2)], f(3))
                } else {
                    let f = |i: usize| p.i16([pt[2 * i], pt[2 * i + 1]]) as f64;
                    ([f(0), f(1), f(2)], f(3))
                };
                if fourth.is_nan() || fourth < 0.0 || c.iter().any(|v| !v.is_finite()) {
                    xyz.extend_from_slice(&[f64::NAN; 3]);
                    residuals.push(f64::NAN);
                    camera_masks.push(0);
                } else {
                    let word = fourth.min(65535.0) as u32;
                    xyz.extend(c.iter().map(|v| v * coord_scale));
                    residuals.push((word & 0xff) as f64 * residual_scale);
                    camera_masks.push(((word >> 8) & 0x7f) as u8);
                }
            }
        }
        let markers = MarkerTrajectory::new(labels, point_rate, frames, xyz)?;

        let analog = analog_info(
            &par,
            header_analog_per_frame,
            analog_words,
            point_rate,
            &mut warnings,
        );
        let force_plates = force_plates(&par, unit);
        Ok(C3dFile {
            processor: p,
            float,
            markers,
            raw_labels,
            residuals,
            camera_masks,
            units,
            scale,
            first_frame: first,
            analog,
            force_plates,
            parameters: par,
            warnings,
        })
    }

    /// Number of frames.
    pub fn frames(&self) -> usize {
        self.markers.frames
    }

    /// Point rate in Hz.
    pub fn rate(&self) -> f64 {
        self.markers.rate
    }
}

/// `POINT:LABELS…` fitted to the point count, blanks named `POINT<n>`, repeats numbered.
fn point_labels(par: &Parameters, points: usize, warnings: &mut Vec<String>) -> Vec<String> {
    let mut raw = par.strings_continued("POINT", "LABELS");
    if raw.len() < points {
        if par.get("POINT", "LABELS").is_none() {
            warnings.push(format!(
                "POINT:LABELS is missing: the {points} points are called POINT1…"
            ));
        } else {
            warnings.push(format!(
                "POINT:LABELS names {} of the {points} points: the others are called POINT<n>",
                raw.len()
            ));
        }
    }
    raw.resize(points, String::new());
    let mut taken: HashSet<String> = HashSet::with_capacity(points);
    let mut repeated = Vec::new();
    let mut out = Vec::with_capacity(points);
    for (i, l) in raw.iter().enumerate() {
        let base = if l.is_empty() {
            format!("POINT{}", i + 1)
        } else {
            l.clone()
        };
        let mut name = base.clone();
        let mut k = 1;
        while taken.contains(&name) {
            k += 1;
            name = format!("{base}#{k}");
        }
        if k > 1 && repeated.len() < 20 && !repeated.contains(&base) {
            repeated.push(base);
        }
        taken.insert(name.clone());
        out.push(name);
    }
    if !repeated.is_empty() {
        warnings.push(format!(
            "POINT:LABELS repeats {}: the repeats are numbered #2, #3, …",
            repeated.join(", ")
        ));
    }
    out
}

/// Drops subject prefixes unless that makes two labels equal.
fn bare_labels(full: &[String]) -> Vec<String> {
    let bare: Vec<String> = full
        .iter()
        .map(|l| match l.rfind(':') {
            Some(i) if i + 1 < l.len() => l[i + 1..].trim().to_string(),
            _ => l.clone(),
        })
        .collect();
    let mut count: HashMap<&str, usize> = HashMap::new();
    for b in &bare {
        *count.entry(b.as_str()).or_insert(0) += 1;
    }
    bare.iter()
        .zip(full)
        .map(|(b, f)| {
            if count[b.as_str()] > 1 {
                f.clone()
            } else {
                b.clone()
            }
        })
        .collect()
}

fn analog_info(
    par: &Parameters,
    per_frame: usize,
    words: usize,
    point_rate: f64,
    warnings: &mut Vec<String>,
) -> AnalogInfo {
    let header_channels = words.checked_div(per_frame).unwrap_or(0);
    let used = par
        .get("ANALOG", "USED")
        .and_then(|q| q.unsigned().first().copied())
        .map(|u| u as usize);
    let n = match used {
        Some(u) => {
            if u != header_channels && (u > 0 || header_channels > 0) {
                warnings.push(format!(
                    "ANALOG:USED is {u} but the header has {header_channels} analog channels \
                     ({words} samples per frame, {per_frame} per channel)"
                ));
            }
            u
        }
        None => header_channels,
    };
    let labels = par.strings_continued("ANALOG", "LABELS");
    let descriptions = par.strings_continued("ANALOG", "DESCRIPTIONS");
    let units = par.strings_continued("ANALOG", "UNITS");
    let scales = par.numbers("ANALOG", "SCALE");
    let offsets = par.numbers("ANALOG", "OFFSET");
    let channels = (0..n)
        .map(|i| AnalogChannel {
            label: labels
                .get(i)
                .filter(|l| !l.is_empty())
                .cloned()
                .unwrap_or_else(|| format!("ANALOG{}", i + 1)),
            description: descriptions.get(i).cloned().unwrap_or_default(),
            units: units.get(i).cloned().unwrap_or_default(),
            scale: scales.get(i).copied().unwrap_or(1.0),
            offset: offsets.get(i).copied().unwrap_or(0.0),
        })
        .collect();
    let rate = match par.number("ANALOG", "RATE") {
        Some(r) if r.is_finite() && r > 0.0 => r,
        _ => per_frame as f64 * point_rate,
    };
    AnalogInfo {
        channels,
        rate,
        samples_per_frame: per_frame,
        gen_scale: par.number("ANALOG", "GEN_SCALE").unwrap_or(1.0),
    }
}

fn force_plates(par: &Parameters, unit: f64) -> Vec<ForcePlate> {
    const G: &str = "FORCE_PLATFORM";
    let types = par.numbers(G, "TYPE");
    let n = par
        .number(G, "USED")
        .map_or(types.len(), |u| u.max(0.0) as usize)
        .min(255);
    let channel = par.get(G, "CHANNEL");
    let per = channel
        .and_then(|c| c.dimensions.first().copied())
        .unwrap_or(0);
    let channels = channel.map(Parameter::numbers).unwrap_or_default();
    let corners = par.numbers(G, "CORNERS");
    let origins = par.numbers(G, "ORIGIN");
    (0..n)
        .map(|i| ForcePlate {
            kind: types.get(i).copied().unwrap_or(0.0) as i32,
            channels: (0..per)
                .filter_map(|j| channels.get(i * per + j))
                .map(|&c| c.max(0.0) as usize)
                .collect(),
            corners: (0..4)
                .filter_map(|c| {
                    let b = i * 12 + c * 3;
                    corners
                        .get(b..b + 3)
                        .map(|v| [v[0] * unit, v[1] * unit, v[2] * unit])
                })
                .collect(),
            origin: origins
                .get(i * 3..i * 3 + 3)
                .map_or([0.0; 3], |v| [v[0] * unit, v[1] * unit, v[2] * unit]),
        })
        .collect()
}
