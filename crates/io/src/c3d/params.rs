//! The C3D parameter section: groups and typed parameters, read tolerantly.
//!
//! Record layout (C3D User Guide, "The parameter section"): `i8` name length (negative = locked),
//! `i8` group id (negative = a group, positive = a parameter of that group), the name, `i16`
//! offset from the offset field to the next record (0 = last record), then for a parameter `i8`
//! type (−1 char, 1 byte, 2 int16, 4 float), `u8` dimension count, the dimensions (`u8` each),
//! the data (column-major), and for both a `u8` description length and the description.
//!
//! Known vendor faults are read with a warning instead of an error: a record crossing the
//! section's declared block count, a backward or zero-size offset that ends the section early
//! (c3d.org sample18), an offset that points into garbage while the record's own length points to
//! a well-formed record (a wrong offset), a description length byte that is missing or runs past
//! the record (OptiTrack), parameters of a group that is never declared, and repeated parameters.

use super::Processor;

/// One typed parameter value array, as stored (column-major, dimensions in [`Parameter`]).
#[derive(Debug, Clone, PartialEq)]
pub enum ParameterData {
    /// Characters (type −1), one byte each.
    Char(Vec<u8>),
    /// Bytes (type 1).
    Byte(Vec<u8>),
    /// 16-bit integers (type 2), in the file's byte order decoded.
    Int(Vec<i16>),
    /// 32-bit floats (type 4), decoded from the file's processor format.
    Float(Vec<f32>),
}

/// One parameter of the section.
#[derive(Debug, Clone, PartialEq)]
pub struct Parameter {
    /// Group name, upper case as stored (`POINT`).
    pub group: String,
    /// Parameter name (`LABELS`).
    pub name: String,
    /// Dimensions, first varying fastest (`[label length, count]` for a string array).
    pub dimensions: Vec<usize>,
    /// The values.
    pub data: ParameterData,
    /// The parameter's description.
    pub description: String,
}

impl Parameter {
    /// Numeric values as `f64` (integers, bytes and floats alike; empty for characters), so that
    /// a parameter stored with an unexpected numeric type (PhoeniX's REAL `ANALOG:OFFSET`) reads.
    pub fn numbers(&self) -> Vec<f64> {
        match &self.data {
            ParameterData::Char(_) => Vec::new(),
            ParameterData::Byte(v) => v.iter().map(|&b| b as f64).collect(),
            ParameterData::Int(v) => v.iter().map(|&i| i as f64).collect(),
            ParameterData::Float(v) => v.iter().map(|&f| f as f64).collect(),
        }
    }

    /// The first numeric value, if any.
    pub fn number(&self) -> Option<f64> {
        self.numbers().first().copied()
    }

    /// Integer values read as unsigned 16-bit (C3D counts above 32 767 are stored that way).
    pub fn unsigned(&self) -> Vec<f64> {
        match &self.data {
            ParameterData::Int(v) => v.iter().map(|&i| i as u16 as f64).collect(),
            _ => self.numbers(),
        }
    }

    /// The strings of a character parameter (`[len]` = one string, `[len, n, …]` = n strings;
    /// trimmed of spaces and NULs; bytes above 0x7f read as Latin-1, control characters as `?`).
    /// Empty for numbers.
    pub fn strings(&self) -> Vec<String> {
        let ParameterData::Char(bytes) = &self.data else {
            return Vec::new();
        };
        let text = text_of;
        match self.dimensions.as_slice() {
            [] => vec![text(bytes)],
            [_] => vec![text(bytes)],
            [len, rest @ ..] => {
                // Zero-length strings hold no bytes: their count is capped at C3D's 65 535.
                let count = rest
                    .iter()
                    .try_fold(1usize, |n, &d| n.checked_mul(d))
                    .map_or(65_535, |n| n.min(65_535));
                if *len == 0 {
                    return vec![String::new(); count];
                }
                bytes.chunks(*len).take(count).map(text).collect()
            }
        }
    }

    /// The first string of a character parameter (`""` if none).
    pub fn text(&self) -> String {
        self.strings().into_iter().next().unwrap_or_default()
    }
}

/// One group of the section.
#[derive(Debug, Clone, PartialEq)]
pub struct Group {
    /// Group id (1–127).
    pub id: u8,
    /// Name, as stored (`POINT`).
    pub name: String,
    /// Description.
    pub description: String,
}

/// The parsed parameter section: groups and parameters in file order.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Parameters {
    /// Groups in file order.
    pub groups: Vec<Group>,
    /// Parameters in file order (the first of repeated `GROUP:NAME`s only).
    pub parameters: Vec<Parameter>,
}

impl Parameters {
    /// The parameter `group:name` (case-insensitive).
    pub fn get(&self, group: &str, name: &str) -> Option<&Parameter> {
        self.parameters
            .iter()
            .find(|p| p.group.eq_ignore_ascii_case(group) && p.name.eq_ignore_ascii_case(name))
    }

    /// The strings of `group:name` followed by those of `name2`, `name3`, … (C3D's way past
    /// 255 entries, e.g. `POINT:LABELS2`).
    pub fn strings_continued(&self, group: &str, name: &str) -> Vec<String> {
        let mut out = self
            .get(group, name)
            .map(Parameter::strings)
            .unwrap_or_default();
        for k in 2.. {
            match self.get(group, &format!("{name}{k}")) {
                Some(p) => out.extend(p.strings()),
                None => break,
            }
        }
        out
    }

    /// Numeric values of `group:name` (empty when absent or not numeric).
    pub fn numbers(&self, group: &str, name: &str) -> Vec<f64> {
        self.get(group, name)
            .map(Parameter::numbers)
            .unwrap_or_default()
    }

    /// First numeric value of `group:name`.
    pub fn number(&self, group: &str, name: &str) -> Option<f64> {
        self.get(group, name).and_then(Parameter::number)
    }
}

/// Whether `pos` starts something the parser can take as the next record: a terminator (zero
/// name length or group id) or a record with a plausible name that fits before `end`.
fn plausible_record(b: &[u8], pos: usize, end: usize) -> bool {
    if pos + 2 > end {
        return false;
    }
    let (len, id) = (b[pos] as i8, b[pos + 1] as i8);
    if len == 0 || id == 0 {
        return true;
    }
    let n = len.unsigned_abs() as usize;
    if pos + 4 + n > end {
        return false;
    }
    let name = &b[pos + 2..pos + 2 + n];
    (name[0].is_ascii_alphanumeric() || name[0] == b'_')
        && name
            .iter()
            .all(|&c| c.is_ascii_alphanumeric() || c == b'_' || c == b' ' || c == b'-')
}

/// Bytes as text: Latin-1, NULs dropped, other control characters shown as `?` (so that a
/// corrupt name cannot break a one-line message), trimmed.
fn text_of(b: &[u8]) -> String {
    b.iter()
        .filter(|&&c| c != 0)
        .map(|&c| match c {
            0x20..=0x7e | 0xa0..=0xff => c as char,
            _ => '?',
        })
        .collect::<String>()
        .trim()
        .to_string()
}

/// Parses the section whose 4-byte header starts at `start`. The declared block count (header
/// byte 3) bounds the section, but no further than `limit` (the data start, or the end of the
/// file); a record that crosses the declared end is still read up to `bytes.len()`, with a
/// warning. Never fails: what cannot be read ends the section with a warning; the caller then
/// reports the parameters it needs and did not get.
pub(super) fn parse(
    bytes: &[u8],
    start: usize,
    limit: usize,
    p: Processor,
    warnings: &mut Vec<String>,
) -> Parameters {
    let blocks = bytes.get(start + 2).copied().unwrap_or(0) as usize;
    let declared = start + blocks * super::BLOCK;
    let mut end = if blocks == 0 {
        warnings.push(format!(
            "parameter header byte {} (block count) is 0: the section is read up to byte {limit}",
            start + 3
        ));
        limit
    } else if declared > limit {
        warnings.push(format!(
            "the parameter section declares {blocks} blocks (to byte {declared}) but the data \
             start at byte {limit}: read up to there"
        ));
        limit
    } else {
        declared
    };
    let hard_end = bytes.len();
    let mut groups: Vec<Group> = Vec::new();
    // (group id, parameter) before the group names are known.
    let mut raw: Vec<(u8, Parameter, usize)> = Vec::new();
    let mut short_offsets = 0usize;
    let mut first_short: Option<(String, usize)> = None;
    let mut pos = start + 4;
    loop {
        if pos + 2 > end {
            if pos != end {
                warnings.push(format!(
                    "the parameter section ends at byte {end} without a last record (offset 0)"
                ));
            }
            break;
        }
        let (len, id) = (bytes[pos] as i8, bytes[pos + 1] as i8);
        if len == 0 || id == 0 {
            break;
        }
        let n = len.unsigned_abs() as usize;
        let off_pos = pos + 2 + n;
        if off_pos + 2 > hard_end {
            warnings.push(format!(
                "parameter record at byte {pos} runs past the end of the file: section read up to there"
            ));
            break;
        }
        let name = text_of(&bytes[pos + 2..off_pos]);
        let offset = p.i16([bytes[off_pos], bytes[off_pos + 1]]);
        let next = (offset != 0).then(|| off_pos as isize + offset as isize);
        let body = off_pos + 2;
        // Bound of this record's contents: its offset when that is forward, else the file.
        let record_end = match next {
            Some(nx) if nx > off_pos as isize => (nx as usize).min(hard_end),
            _ => hard_end,
        };
        let mut natural_end = None;
        if id < 0 {
            let (description, e) = description_at(bytes, body, record_end);
            natural_end = e;
            let gid = id.unsigned_abs();
            if groups.iter().any(|g| g.id == gid) {
                warnings.push(format!(
                    "group id {gid} declared twice (`{name}` at byte {pos}): the first is kept"
                ));
            } else {
                groups.push(Group {
                    id: gid,
                    name: name.clone(),
                    description,
                });
            }
        } else {
            match parameter_at(bytes, body, record_end, hard_end, p) {
                Ok((dimensions, data, description, e)) => {
                    natural_end = Some(e.1);
                    if e.0 > end {
                        warnings.push(format!(
                            "parameter `{name}` (group {id}) at byte {pos} runs past the \
                             parameter section's end (byte {end}): read from the bytes after it"
                        ));
                        end = if e.0 <= limit { limit } else { hard_end };
                    }
                    raw.push((
                        id as u8,
                        Parameter {
                            group: String::new(),
                            name: name.clone(),
                            dimensions,
                            data,
                            description,
                        },
                        pos,
                    ));
                }
                Err(why) => warnings.push(format!(
                    "parameter `{name}` (group {id}) at byte {pos} skipped: {why}"
                )),
            }
        }
        let Some(nx) = next else { break };
        if nx <= pos as isize {
            warnings.push(format!(
                "{} `{name}` at byte {pos} has offset {offset} (not forward): the parameter \
                 section is read up to there",
                if id < 0 { "group" } else { "parameter" }
            ));
            break;
        }
        let nx = nx as usize;
        if nx == end || plausible_record(bytes, nx, end) {
            if natural_end.is_some_and(|ne| ne > nx) {
                short_offsets += 1;
                first_short.get_or_insert((name.clone(), pos));
            }
            pos = nx;
            continue;
        }
        match natural_end.filter(|&ne| ne > pos && (ne == end || plausible_record(bytes, ne, end)))
        {
            Some(ne) => {
                warnings.push(format!(
                    "`{name}` at byte {pos}: offset {offset} points to byte {nx}, which holds no \
                     record; the record's own length (next record at byte {ne}) is used"
                ));
                pos = ne;
            }
            None => {
                warnings.push(format!(
                    "`{name}` at byte {pos}: offset {offset} points to byte {nx}, which holds no \
                     record: the parameter section is read up to there"
                ));
                break;
            }
        }
    }
    if let Some((name, at)) = first_short {
        warnings.push(format!(
            "{short_offsets} parameter record offset(s) are shorter than the record (first \
             `{name}` at byte {at}): the offsets are followed"
        ));
    }
    let mut out = Parameters {
        groups,
        parameters: Vec::with_capacity(raw.len()),
    };
    let mut orphan_warned: Vec<u8> = Vec::new();
    for (gid, mut par, at) in raw {
        par.group = match out.groups.iter().find(|g| g.id == gid) {
            Some(g) => g.name.clone(),
            None => {
                if !orphan_warned.contains(&gid) {
                    orphan_warned.push(gid);
                    warnings.push(format!(
                        "parameters of group id {gid} (first `{}` at byte {at}) have no group \
                         record: filed under `GROUP{gid}`",
                        par.name
                    ));
                }
                format!("GROUP{gid}")
            }
        };
        if out.get(&par.group, &par.name).is_some() {
            warnings.push(format!(
                "parameter {}:{} repeated at byte {at}: the first is kept",
                par.group, par.name
            ));
            continue;
        }
        out.parameters.push(par);
    }
    out
}

/// A description (`u8` length + text) at `at`, if it fits before `bound`; with the position
/// after it.
fn description_at(bytes: &[u8], at: usize, bound: usize) -> (String, Option<usize>) {
    let Some(&n) = bytes.get(at) else {
        return (String::new(), None);
    };
    let e = at + 1 + n as usize;
    if e > bound || e > bytes.len() {
        return (String::new(), Some(at + 1));
    }
    (text_of(&bytes[at + 1..e]), Some(e))
}

type Parsed = (Vec<usize>, ParameterData, String, (usize, usize));

/// A parameter's type, dimensions, data and description from `at`. The data must fit in the
/// file; the description may be cut by the record's offset (`record_end`). Returns the end of
/// the data and the end of the description (the record's own length).
fn parameter_at(
    bytes: &[u8],
    at: usize,
    record_end: usize,
    hard_end: usize,
    p: Processor,
) -> Result<Parsed, String> {
    let header = bytes
        .get(at..at + 2)
        .ok_or("its type and dimension count lie past the end of the file")?;
    let (kind, ndims) = (header[0] as i8, header[1] as usize);
    let size = match kind {
        -1 | 1 => 1,
        2 => 2,
        4 => 4,
        other => return Err(format!("data type {other} is not one of -1, 1, 2, 4")),
    };
    let dims_at = at + 2;
    let dims: Vec<usize> = bytes
        .get(dims_at..dims_at + ndims)
        .ok_or("its dimensions lie past the end of the file")?
        .iter()
        .map(|&d| d as usize)
        .collect();
    let data_at = dims_at + ndims;
    let past = || format!("its dimensions {dims:?} run past the end of the file (byte {hard_end})");
    let count = dims
        .iter()
        .try_fold(1usize, |n, &d| n.checked_mul(d).filter(|&n| n <= hard_end))
        .ok_or_else(past)?;
    let data_end = data_at + count * size;
    let raw = bytes.get(data_at..data_end).ok_or_else(past)?;
    let data = match kind {
        -1 => ParameterData::Char(raw.to_vec()),
        1 => ParameterData::Byte(raw.to_vec()),
        2 => ParameterData::Int(raw.chunks_exact(2).map(|c| p.i16([c[0], c[1]])).collect()),
        _ => ParameterData::Float(
            raw.chunks_exact(4)
                .map(|c| p.f32([c[0], c[1], c[2], c[3]]))
                .collect(),
        ),
    };
    let (description, desc_end) = description_at(bytes, data_end, record_end.max(data_end));
    Ok((
        dims,
        data,
        description,
        (data_end, desc_end.unwrap_or(data_end)),
    ))
}
