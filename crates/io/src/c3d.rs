//! C3D motion-capture files: 3-D point (marker) trajectories.
//!
//! # What is read
//! The points only: labels, rate, units and every frame's coordinates; analog channels, events
//! and force platforms are skipped. The result is a [`MarkerTrajectory`] in metres with occluded
//! samples as `NaN`.
//!
//! - **Units**: `POINT:UNITS` (`mm`, `cm`, `m`, `in`; blank means the C3D default, mm) is
//!   converted to metres. Integer-format files are multiplied by `|POINT:SCALE|` first.
//! - **Labels**: `POINT:LABELS` (continued by `LABELS2`, `LABELS3`, … past 255 markers), trimmed.
//!   A subject prefix is dropped (`Male:LFHD` → `LFHD`, everything up to the last `:`), except
//!   where two labels would then be equal, in which case those keep their full names. A point
//!   without a label is called `POINT<n>` (1-based). Labels that are distinct in the file stay
//!   distinct and are not merged: CMU `01_01.c3d` has both `RBAC` and a second, mostly-empty
//!   track `RBAC-1`, and both are returned under those names.
//! - **Occlusion**: a sample is occluded (`NaN`) when its fourth word (camera mask and
//!   residual) is negative — the C3D specification's "invalid point" flag, usually written as −1
//!   — or when a coordinate is not finite.
//! - **Frames**: `last_frame − first_frame + 1` from the header (so at most 65 535 frames; the
//!   `TRIAL:ACTUAL_*_FIELD` / `POINT:LONG_FRAMES` extension for longer trials is not read).
//!   A data section too short for that many frames is an error, never a silent truncation.
//! - **Processors**: Intel (little endian), DEC (VAX floats) and SGI/MIPS (big endian).
//!
//! # How c3dio is used, and why not for everything
//! The header and parameter section are parsed by the `c3dio` crate (labels, units, rate,
//! scale, data format, with its rate/scale consistency checks). The point data are decoded here,
//! because `c3dio` 0.8 loses the invalid-point flag: it keeps only 7 bits of the camera byte and
//! reads the residual byte as signed, so CMU's occluded samples (fourth word −32748 = 0x8014) come
//! back as a valid point at (0, 0, 0) with residual +1.0, and ordinary residuals above 127 come
//! back negative.
//!
//! `c3dio` also sizes its buffers from header and parameter counts before checking them against
//! the file, and indexes its input without bounds checks. So this reader first checks the
//! header layout itself, then hands `c3dio` only the header and the parameter blocks plus one
//! empty data block, with the header's frame range and analog counts set to empty (so it cannot
//! allocate from untrusted counts), and runs it under [`std::panic::catch_unwind`] as a last
//! resort: a parameter section that makes `c3dio` panic becomes an [`IoError`] (the default
//! panic hook still prints the panic message to standard error). In a build with
//! `panic = "abort"` that last resort is gone; the layout checks still apply. A file with no 3-D
//! points (analog only) is an error.
//!
//! `c3dio` 0.8 also misreads parameters with a zero dimension (e.g. empty `ANALOG:LABELS`) as
//! holding bytes of the next record; none of those are used here.
//!
//! The CMU "analog-rate quirk" of `01_01.c3d` (header: 1 analog sample per frame with no analog
//! channels, `ANALOG:RATE` = 600 at 120 Hz, which python-c3d rejects) does not matter here: only
//! the header's analog word count per frame (0 in that file) enters the frame layout.

use super::{read_file_bytes, unit_to_metres, IoError, Location, MarkerTrajectory};
use c3dio::{C3d, DataFormat, ParameterData};
use std::collections::HashMap;
use std::path::Path;

const BLOCK: usize = 512;

/// Reads the 3-D points of a C3D file as a marker trajectory in metres (see the [module
/// docs](self) for units, labels and occlusion).
pub fn read_c3d(path: impl AsRef<Path>) -> Result<MarkerTrajectory, IoError> {
    let path = path.as_ref();
    let bytes = read_file_bytes(path)?;
    read_c3d_bytes(&bytes).map_err(|e| e.in_file(path))
}

/// Reads the 3-D points of a C3D file held in memory (see [`read_c3d`]).
pub fn read_c3d_bytes(bytes: &[u8]) -> Result<MarkerTrajectory, IoError> {
    let layout = Layout::from_bytes(bytes)?;
    let params = parse_parameters_with_c3dio(bytes, &layout)?;
    decode_points(bytes, &layout, &params)
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Processor {
    Intel,
    Dec,
    Mips,
}

impl Processor {
    fn u16(self, b: [u8; 2]) -> u16 {
        match self {
            Processor::Intel | Processor::Dec => u16::from_le_bytes(b),
            Processor::Mips => u16::from_be_bytes(b),
        }
    }

    fn i16(self, b: [u8; 2]) -> i16 {
        match self {
            Processor::Intel | Processor::Dec => i16::from_le_bytes(b),
            Processor::Mips => i16::from_be_bytes(b),
        }
    }

    fn u16_bytes(self, v: u16) -> [u8; 2] {
        match self {
            Processor::Intel | Processor::Dec => v.to_le_bytes(),
            Processor::Mips => v.to_be_bytes(),
        }
    }

    fn f32(self, b: [u8; 4]) -> f32 {
        match self {
            Processor::Intel => f32::from_le_bytes(b),
            Processor::Mips => f32::from_be_bytes(b),
            // VAX F-floating: 16-bit words in little-endian order, most significant word first,
            // exponent bias 129 relative to IEEE's 127 → swap the words and divide by 4.
            Processor::Dec => f32::from_le_bytes([b[2], b[3], b[0], b[1]]) / 4.0,
        }
    }
}

/// Block layout from the 512-byte header, checked against the file size.
#[derive(Debug)]
struct Layout {
    processor: Processor,
    /// 1-based block number of the first parameter block.
    parameter_block: usize,
    /// 1-based block number of the first data block.
    data_block: usize,
    points: usize,
    /// Analog samples (all channels) stored after the points of each frame.
    analog_words_per_frame: usize,
    frames: usize,
}

fn header_err(problem: String, byte: usize) -> IoError {
    IoError::new(problem).at(Location::Byte(byte))
}

impl Layout {
    fn from_bytes(bytes: &[u8]) -> Result<Layout, IoError> {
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
            return Err(header_err(
                format!(
                    "not a C3D file: header byte 2 is 0x{:02x}, a C3D file has 0x50",
                    bytes[1]
                ),
                1,
            ));
        }
        let parameter_block = bytes[0] as usize;
        if parameter_block < 2 {
            return Err(header_err(
                format!("invalid C3D header: parameter section starts at block {parameter_block}"),
                0,
            ));
        }
        let pstart = (parameter_block - 1) * BLOCK;
        if bytes.len() < pstart + BLOCK {
            return Err(header_err(
                format!("truncated C3D file: the parameter section (block {parameter_block}) lies past the end"),
                pstart,
            ));
        }
        let processor = match bytes[pstart + 3] {
            0x54 => Processor::Intel,
            0x55 => Processor::Dec,
            0x56 => Processor::Mips,
            other => {
                return Err(header_err(
                    format!("invalid C3D parameter header: processor type 0x{other:02x} (expected 0x54, 0x55 or 0x56)"),
                    pstart + 3,
                ))
            }
        };
        let word = |i: usize| processor.u16([bytes[2 * i - 2], bytes[2 * i - 1]]) as usize;
        let points = word(2);
        let analog_words_per_frame = word(3);
        let first = word(4);
        let last = word(5);
        let data_block = word(9);
        if data_block <= parameter_block {
            return Err(header_err(
                format!("invalid C3D header: data start block {data_block} is not after the parameter block {parameter_block}"),
                16,
            ));
        }
        let dstart = (data_block - 1) * BLOCK;
        if bytes.len() < dstart {
            return Err(header_err(
                format!(
                    "truncated C3D file: {} bytes, but the parameter section runs to byte {dstart} (data block {data_block})",
                    bytes.len()
                ),
                bytes.len(),
            ));
        }
        if last < first {
            return Err(header_err(
                format!("invalid C3D header: last frame {last} is before first frame {first}"),
                6,
            ));
        }
        if points == 0 {
            return Err(header_err("C3D file holds no 3-D points".to_string(), 2));
        }
        Ok(Layout {
            processor,
            parameter_block,
            data_block,
            points,
            analog_words_per_frame,
            frames: last - first + 1,
        })
    }
}

/// What the reader needs from the header and parameter section.
struct PointParams {
    labels: Vec<String>,
    rate: f64,
    /// Metres per stored unit, including `|POINT:SCALE|` for integer data.
    coord_scale: f64,
    float: bool,
}

/// Parses header + parameter section with c3dio on a copy that describes no data (see the
/// module docs for why), under `catch_unwind`.
fn parse_parameters_with_c3dio(bytes: &[u8], layout: &Layout) -> Result<PointParams, IoError> {
    let p = layout.processor;
    let param_bytes = &bytes[(layout.parameter_block - 1) * BLOCK..(layout.data_block - 1) * BLOCK];
    let param_blocks = param_bytes.len() / BLOCK;
    let new_data_block = 2 + param_blocks;
    let Ok(new_data_block) = u16::try_from(new_data_block) else {
        return Err(
            IoError::new("invalid C3D header: parameter section too long").at(Location::Byte(16)),
        );
    };
    let mut buf = Vec::with_capacity(BLOCK * (2 + param_blocks));
    buf.extend_from_slice(&bytes[..BLOCK]);
    buf[0] = 2; // parameters right after the header
    let set_word = |buf: &mut Vec<u8>, i: usize, v: u16| {
        let b = p.u16_bytes(v);
        buf[2 * i - 2] = b[0];
        buf[2 * i - 1] = b[1];
    };
    set_word(&mut buf, 3, 0); // no analog samples per frame
    set_word(&mut buf, 4, 1); // frame range 1..=1
    set_word(&mut buf, 5, 1);
    set_word(&mut buf, 9, new_data_block);
    set_word(&mut buf, 10, 0); // no analog samples per channel
    buf.extend_from_slice(param_bytes);
    buf.resize(BLOCK * new_data_block as usize, 0); // one empty data block

    let parsed = std::panic::catch_unwind(|| C3d::from_bytes(&buf).map_err(|e| format!("{e:?}")));
    let c3d = match parsed {
        Ok(Ok(c3d)) => c3d,
        Ok(Err(e)) => {
            return Err(
                IoError::new(format!("invalid C3D header or parameter section: {e}"))
                    .at(Location::Byte((layout.parameter_block - 1) * BLOCK)),
            )
        }
        Err(_) => {
            return Err(IoError::new(
                "malformed C3D parameter section (the c3dio parser panicked on it)",
            )
            .at(Location::Byte((layout.parameter_block - 1) * BLOCK)))
        }
    };

    let pts = &c3d.points;
    let rate = pts.frame_rate as f64;
    if !(rate.is_finite() && rate > 0.0) {
        return Err(
            IoError::new(format!("invalid C3D point rate {rate} Hz")).at(Location::Byte(20))
        );
    }
    let unit_text: String = pts.units.iter().filter(|c| **c != '\0').collect();
    let unit_text = unit_text.trim();
    let unit = if unit_text.is_empty() {
        1e-3
    } else {
        unit_to_metres(unit_text).ok_or_else(|| {
            IoError::new(format!(
                "unsupported C3D POINT:UNITS {unit_text:?} (expected mm, cm, m or in)"
            ))
        })?
    };
    let float = matches!(pts.format, DataFormat::Float);
    let scale = pts.scale_factor as f64;
    let coord_scale = if float { unit } else { unit * scale };
    if !(coord_scale.is_finite() && coord_scale > 0.0) {
        return Err(IoError::new(format!("invalid C3D POINT:SCALE {scale}")).at(Location::Byte(12)));
    }

    let mut raw: Vec<String> = pts.labels.clone();
    for k in 2.. {
        match c3d.parameters.get("POINT", &format!("LABELS{k}")) {
            Some(par) => raw.extend(strings_of(&par.data, &par.dimensions)),
            None => break,
        }
    }
    raw.truncate(layout.points);
    while raw.len() < layout.points {
        raw.push(String::new());
    }
    Ok(PointParams {
        labels: bare_labels(&raw),
        rate,
        coord_scale,
        float,
    })
}

/// Strings of a character parameter with dimensions `[len, count]` (c3dio has dropped zero
/// dimensions).
fn strings_of(data: &ParameterData, dims: &[u8]) -> Vec<String> {
    let ParameterData::Char(chars) = data else {
        return Vec::new();
    };
    let len = dims.first().copied().unwrap_or(0) as usize;
    if len == 0 {
        return Vec::new();
    }
    chars
        .chunks(len)
        .map(|c| {
            c.iter()
                .filter(|c| **c != '\0')
                .collect::<String>()
                .trim()
                .to_string()
        })
        .collect()
}

/// Trims labels, drops subject prefixes unless that makes two labels equal, names blanks.
fn bare_labels(raw: &[String]) -> Vec<String> {
    let full: Vec<String> = raw
        .iter()
        .enumerate()
        .map(|(i, l)| {
            let l = l.trim();
            if l.is_empty() {
                format!("POINT{}", i + 1)
            } else {
                l.to_string()
            }
        })
        .collect();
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
        .zip(&full)
        .map(|(b, f)| {
            if count[b.as_str()] > 1 {
                f.clone()
            } else {
                b.clone()
            }
        })
        .collect()
}

fn decode_points(
    bytes: &[u8],
    layout: &Layout,
    params: &PointParams,
) -> Result<MarkerTrajectory, IoError> {
    let p = layout.processor;
    let word = if params.float { 4 } else { 2 };
    let point_bytes = 4 * word;
    let frame_bytes = layout.points * point_bytes + layout.analog_words_per_frame * word;
    let dstart = (layout.data_block - 1) * BLOCK;
    let available = bytes.len() - dstart;
    let complete = available / frame_bytes;
    if complete < layout.frames {
        return Err(IoError::new(format!(
            "truncated C3D data: the header promises {} frames of {} bytes but the data section holds {} complete frames",
            layout.frames, frame_bytes, complete
        ))
        .at(Location::Frame(complete)));
    }
    let n = layout.points;
    let mut xyz = Vec::with_capacity(layout.frames * n * 3);
    let s = params.coord_scale;
    for k in 0..layout.frames {
        let frame = &bytes[dstart + k * frame_bytes..dstart + k * frame_bytes + n * point_bytes];
        for pt in frame.chunks_exact(point_bytes) {
            let (c, invalid) = if params.float {
                let f = |i: usize| {
                    p.f32([pt[4 * i], pt[4 * i + 1], pt[4 * i + 2], pt[4 * i + 3]]) as f64
                };
                let w = f(3);
                ([f(0), f(1), f(2)], w.is_nan() || w < 0.0)
            } else {
                let f = |i: usize| p.i16([pt[2 * i], pt[2 * i + 1]]) as f64;
                ([f(0), f(1), f(2)], f(3) < 0.0)
            };
            if invalid || c.iter().any(|v| !v.is_finite()) {
                xyz.extend_from_slice(&[f64::NAN; 3]);
            } else {
                xyz.extend(c.iter().map(|v| v * s));
            }
        }
    }
    MarkerTrajectory::new(params.labels.clone(), params.rate, layout.frames, xyz)
}
