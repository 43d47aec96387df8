//! Acclaim AMC motions: per-frame dof values of the bones of an ASF skeleton.
//!
//! ```text
//! #!OML:ASF F:\VICON\USERDATA\INSTALL\rory3\rory3.ASF
//! :FULLY-SPECIFIED
//! :DEGREES
//! 1
//! root 9.5234 17.7534 -14.1142 3.52634 -37.477 -5.55485
//! lowerback 1.85717 -0.731567 -1.70699
//! …
//! 2
//! root …
//! ```
//!
//! A frame starts with a line holding only its frame number (consecutive integers); each
//! following line is a bone name and one value per dof of that bone, in the ASF `dof` (root:
//! `order`) order. `:DEGREES` / `:RADIANS` set the angle unit (default: the ASF's); other `:`
//! lines and `#` comments are skipped. Every frame must list the same bones as the first;
//! bones with dofs that no frame lists stay at zero. Values are converted to radians and
//! metres (the ASF length unit). AMC files carry no frame rate: CMU's are 120 Hz
//! ([`CMU_AMC_RATE`]).
//!
//! Errors: an unknown bone, a wrong number of values, a value that is not a finite number,
//! a frame that lists fewer bones than the first (e.g. a truncated file), a bone listed twice
//! in one frame, a non-consecutive frame number, values before the first frame number, or no
//! frame at all.

use std::collections::HashMap;
use std::path::Path;

use super::asf::{AsfDof, AsfSkeleton};
use super::{read_file_text, IoError, Location};
use lgekf_core::lie::{Element, Mat3, Vec3, SE3, SO2, SO3};
use lgekf_core::model::{JointKind, Model, ModelError};

/// Frame rate of the CMU database's AMC files (Hz); the files do not store it.
pub const CMU_AMC_RATE: f64 = 120.0;

/// The dofs of one bone (or the root) in a motion, in column order.
#[derive(Clone, Debug, PartialEq)]
pub struct AmcChannel {
    /// Bone name (`root` for the root).
    pub bone: String,
    /// Its dofs, in the order of the AMC values.
    pub dofs: Vec<AsfDof>,
}

/// A motion of an ASF skeleton: one row of dof values per frame, in radians and metres.
#[derive(Clone, Debug, PartialEq)]
pub struct AmcMotion {
    /// Frame rate (Hz): [`CMU_AMC_RATE`] on reading; set it for other sources.
    pub rate: f64,
    /// Number of frames.
    pub frames: usize,
    /// Frame number of the first frame as written in the file (CMU: 1).
    pub first_frame: i64,
    /// Columns: the root, then every ASF bone with dofs in file order.
    pub channels: Vec<AmcChannel>,
    /// `frames × width()` values, frame-major, radians and metres.
    pub values: Vec<f64>,
}

impl AmcMotion {
    /// Values per frame (the skeleton's dof count, 62 for CMU).
    pub fn width(&self) -> usize {
        self.channels.iter().map(|c| c.dofs.len()).sum()
    }

    /// Duration from the first to the last frame (s).
    pub fn duration(&self) -> f64 {
        self.frames.saturating_sub(1) as f64 / self.rate
    }

    /// The values of frame `k` (`None` out of range).
    pub fn frame(&self, k: usize) -> Option<&[f64]> {
        let w = self.width();
        (k < self.frames).then(|| &self.values[k * w..(k + 1) * w])
    }

    /// Column of `(bone, dof)`.
    pub fn column(&self, bone: &str, dof: AsfDof) -> Option<usize> {
        let mut col = 0;
        for c in &self.channels {
            if c.bone == bone {
                return c.dofs.iter().position(|&d| d == dof).map(|p| col + p);
            }
            col += c.dofs.len();
        }
        None
    }

    /// Value of `(bone, dof)` at frame `k` (rad or m).
    pub fn value(&self, k: usize, bone: &str, dof: AsfDof) -> Option<f64> {
        let c = self.column(bone, dof)?;
        self.frame(k).map(|f| f[c])
    }

    /// Configuration of `model` at frame `k`: one element per joint, for a model built by
    /// [`AsfSkeleton::euler_model`] or [`AsfSkeleton::lie_model`] of the skeleton this motion
    /// was read with (sensors may have been added).
    ///
    /// Each revolute or prismatic joint `<bone>_<dof>` takes its value; a spherical or floating
    /// joint is composed from its Euler decomposition's parts the same way: `R = R_{a0}(q0)·
    /// R_{a1}(q1)·R_{a2}(q2)`, `t = Σ d_k·a_k`. Both forms therefore give the same link poses; the
    /// Euler angles wind past ±180° as the file's do, the rotations do not care.
    ///
    /// Errors ([`ModelError::ConfigurationMismatch`]): `k` out of range, a joint that is not
    /// named after an ASF dof of this motion.
    pub fn configuration(&self, model: &Model, k: usize) -> Result<Vec<Element>, ModelError> {
        let frame = self
            .frame(k)
            .ok_or_else(|| ModelError::ConfigurationMismatch {
                message: format!("frame {k} is out of range (the motion has {})", self.frames),
            })?;
        let value = |joint: &str| -> Result<f64, ModelError> {
            joint
                .rsplit_once('_')
                .and_then(|(bone, dof)| self.column(bone, AsfDof::parse(dof)?))
                .map(|c| frame[c])
                .ok_or_else(|| ModelError::ConfigurationMismatch {
                    message: format!(
                        "joint '{joint}' of model '{}' is not an ASF dof `<bone>_<dof>` of this \
                         motion",
                        model.name
                    ),
                })
        };
        let spec_values = |joint: &str, names: &[String]| -> Result<Vec<f64>, ModelError> {
            if names.is_empty() {
                return Err(ModelError::ConfigurationMismatch {
                    message: format!("joint '{joint}' has no Euler decomposition"),
                });
            }
            names.iter().map(|n| value(n)).collect()
        };
        let mut q = Vec::with_capacity(model.joints.len());
        for j in &model.joints {
            let empty = Vec::new();
            let names = j.euler.as_ref().map_or(&empty, |s| &s.names);
            q.push(match &j.kind {
                JointKind::Fixed => Element::R(0.0),
                JointKind::Revolute { .. } => Element::SO2(SO2::exp(value(&j.name)?)),
                JointKind::Prismatic { .. } => Element::R(value(&j.name)?),
                JointKind::Spherical => {
                    let v = spec_values(&j.name, names)?;
                    let spec = j.euler.as_ref().filter(|_| v.len() == 3).ok_or_else(|| {
                        ModelError::ConfigurationMismatch {
                            message: format!("spherical joint '{}' needs 3 Euler parts", j.name),
                        }
                    })?;
                    let r = spec.rotation_from_angles(&[v[0], v[1], v[2]]);
                    Element::SO3(SO3::from_matrix_unchecked(r))
                }
                JointKind::Floating => {
                    let v = spec_values(&j.name, names)?;
                    let spec = j
                        .euler
                        .as_ref()
                        .filter(|s| v.len() == 6 && s.axes.len() == 6)
                        .ok_or_else(|| ModelError::ConfigurationMismatch {
                            message: format!("floating joint '{}' needs 6 Euler parts", j.name),
                        })?;
                    let t: Vec3 = (0..3).map(|p| spec.axes[p] * v[p]).sum();
                    let r: Mat3 = spec.rotation_from_angles(&[v[3], v[4], v[5]]);
                    Element::SE3(SE3::new(SO3::from_matrix_unchecked(r), t))
                }
            });
        }
        Ok(q)
    }
}

/// Reads an AMC motion of the skeleton `asf` (see the module docs).
pub fn read_amc(path: impl AsRef<Path>, asf: &AsfSkeleton) -> Result<AmcMotion, IoError> {
    let path = path.as_ref();
    let text = read_file_text(path)?;
    read_amc_str(&text, asf).map_err(|e| e.in_file(path))
}

fn err(line: usize, problem: impl Into<String>) -> IoError {
    IoError::new(problem).at(Location::Line(line))
}

/// Checks the frame that ends here against the first frame's bone set.
fn close_frame(
    seen: &[bool],
    first: &mut Option<Vec<bool>>,
    frame_no: i64,
    line: usize,
    channels: &[AmcChannel],
) -> Result<(), IoError> {
    match first {
        None => {
            *first = Some(seen.to_vec());
            Ok(())
        }
        Some(f) => {
            let missing: Vec<&str> = (0..seen.len())
                .filter(|&c| f[c] && !seen[c])
                .map(|c| channels[c].bone.as_str())
                .collect();
            let extra: Vec<&str> = (0..seen.len())
                .filter(|&c| !f[c] && seen[c])
                .map(|c| channels[c].bone.as_str())
                .collect();
            if missing.is_empty() && extra.is_empty() {
                return Ok(());
            }
            let listed = f.iter().filter(|&&x| x).count();
            let have = seen.iter().filter(|&&x| x).count();
            Err(err(
                line,
                format!(
                    "frame {frame_no} lists {have} bones, the first frame {listed} (missing: {}; \
                     not in the first frame: {}){}",
                    if missing.is_empty() {
                        "-".to_string()
                    } else {
                        missing.join(" ")
                    },
                    if extra.is_empty() {
                        "-".to_string()
                    } else {
                        extra.join(" ")
                    },
                    if extra.is_empty() {
                        " — truncated file?"
                    } else {
                        ""
                    }
                ),
            ))
        }
    }
}

/// Reads AMC text held in memory (see [`read_amc`]).
pub fn read_amc_str(text: &str, asf: &AsfSkeleton) -> Result<AmcMotion, IoError> {
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let mut channels = vec![AmcChannel {
        bone: "root".into(),
        dofs: asf.root.order.clone(),
    }];
    for b in asf.bones.iter().filter(|b| !b.dofs.is_empty()) {
        channels.push(AmcChannel {
            bone: b.name.clone(),
            dofs: b.dofs.clone(),
        });
    }
    let mut start = Vec::with_capacity(channels.len());
    let mut width = 0;
    let mut index: HashMap<&str, usize> = HashMap::new();
    for (c, ch) in channels.iter().enumerate() {
        start.push(width);
        width += ch.dofs.len();
        index.insert(ch.bone.as_str(), c);
    }

    let metres = asf.units.metres_per_unit();
    let mut degrees = asf.units.degrees;
    let mut values: Vec<f64> = Vec::new();
    let mut frames = 0usize;
    let mut first_frame = 0i64;
    let mut frame_no = 0i64;
    let mut frame_line = 0usize;
    let mut seen = vec![false; channels.len()];
    let mut first_set: Option<Vec<bool>> = None;

    for (i, raw) in text.lines().enumerate() {
        let ln = i + 1;
        let line = raw.split('#').next().unwrap_or("");
        let tokens: Vec<&str> = line.split_whitespace().collect();
        let Some(&head) = tokens.first() else {
            continue;
        };
        if let Some(flag) = head.strip_prefix(':') {
            match flag.to_ascii_uppercase().as_str() {
                "DEGREES" => degrees = true,
                "RADIANS" => degrees = false,
                _ => {}
            }
            continue;
        }
        if tokens.len() == 1 && head.bytes().all(|b| b.is_ascii_digit() || b == b'-') {
            let n: i64 = head
                .parse()
                .map_err(|_| err(ln, format!("frame number `{head}` is not an integer")))?;
            if frames > 0 {
                close_frame(&seen, &mut first_set, frame_no, frame_line, &channels)?;
                if frame_no.checked_add(1) != Some(n) {
                    return Err(err(
                        ln,
                        format!("frame number {n} does not follow frame {frame_no}"),
                    ));
                }
            } else {
                first_frame = n;
            }
            frames += 1;
            frame_no = n;
            frame_line = ln;
            seen.iter_mut().for_each(|s| *s = false);
            values.resize(frames * width, 0.0);
            continue;
        }
        if frames == 0 {
            return Err(err(ln, format!("`{head}` before the first frame number")));
        }
        let Some(&c) = index.get(head) else {
            if asf.bone_index(head).is_some() && tokens.len() == 1 {
                continue; // a bone without dofs, listed with no values
            }
            return Err(err(
                ln,
                format!("frame {frame_no}: `{head}` is not a bone with dofs in the ASF skeleton"),
            ));
        };
        let ch = &channels[c];
        let given = &tokens[1..];
        if given.len() != ch.dofs.len() {
            return Err(err(
                ln,
                format!(
                    "frame {frame_no}: bone `{head}` has {} values, the ASF gives it {} dofs",
                    given.len(),
                    ch.dofs.len()
                ),
            ));
        }
        if seen[c] {
            return Err(err(
                ln,
                format!("frame {frame_no}: bone `{head}` is listed twice"),
            ));
        }
        seen[c] = true;
        let row = (frames - 1) * width + start[c];
        for (p, (s, d)) in given.iter().zip(&ch.dofs).enumerate() {
            let x: f64 = s
                .parse()
                .ok()
                .filter(|x: &f64| x.is_finite())
                .ok_or_else(|| {
                    err(
                        ln,
                        format!("frame {frame_no}: bone `{head}`: `{s}` is not a finite number"),
                    )
                })?;
            let scale = if d.is_rotation() {
                if degrees {
                    std::f64::consts::PI / 180.0
                } else {
                    1.0
                }
            } else {
                metres
            };
            values[row + p] = x * scale;
        }
    }
    if frames == 0 {
        return Err(IoError::new("no frames in the AMC motion"));
    }
    close_frame(&seen, &mut first_set, frame_no, frame_line, &channels)?;
    Ok(AmcMotion {
        rate: CMU_AMC_RATE,
        frames,
        first_frame,
        channels,
        values,
    })
}
