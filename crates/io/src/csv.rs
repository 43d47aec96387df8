//! CSV writers of estimated motion and filter statistics, and the IMU-sample CSV format.
//!
//! Comma-separated, one header line, one row per frame, `.` as decimal separator, `nan` for a
//! value that does not exist (occluded marker); `numpy.loadtxt(..., delimiter=",",
//! skiprows=1)`, pandas and spreadsheets read them as they are. Units are in the column names.
//!
//! | writer | columns after `time` (s) |
//! |---|---|
//! | [`JointAngleCsv`] | per joint of the Lie form: a floating base `<j>_tx_m, _ty_m, _tz_m` then three angles; a spherical joint three angles `<j>_r<axis>_deg` (its [`EulerSpec`] — names and axes — when it has one, else the writer's [`EulerOrder`]); a hinge `<j>_deg`; a slider `<j>_m` |
//! | [`RotationCsv`] | per rotating joint of the Lie form (hinge, ball, base): `<j>_qw, _qx, _qy, _qz`, the joint's motion rotation `joint_R_moving` (as [`Filter::joint_quaternions`](lgekf_core::filter::Filter::joint_quaternions)) |
//! | [`MarkerResidualCsv`] | per marker `<m>_res_mm` (‖measured − estimated‖, mm), `<m>_nis` (normalised innovation squared of the update), `<m>_flag` (0 used, 1 occluded, 2 rejected by the gate); then `used`, `occluded`, `rejected`, `gate_suspended` (0/1), `mean_res_mm` |
//!
//! Euler angles are degrees, `R = R_{a0}(q0)·R_{a1}(q1)·R_{a2}(q2)` with `q1 ∈ [−90°, 90°]` and
//! `q0, q2 ∈ (−180°, 180°]` (at gimbal lock `q2 = 0`), computed from the rotation whatever
//! representation the filter ran in. Quaternions are kept on the hemisphere of the previous row
//! (`q·q_prev ≥ 0`), so a column never flips sign between frames.
//!
//! Writers take configurations of the model they were built with, Lie or Euler form (an Euler
//! configuration is converted to the Lie form first, [`Model::configuration_to_lie`]).
//!
//! IMU samples ([`read_imu_csv`], [`ImuCsv`]): `time` (s, from the first marker frame) then per IMU
//! `<imu>_gx, _gy, _gz` (rad/s) and `<imu>_ax, _ay, _az` (m/s², specific force: acceleration
//! minus gravity, in the sensor frame), IMU names as in the model.

use std::borrow::Cow;
use std::io::Write;
use std::path::Path;

use super::{read_file_text, IoError, Location};
use lgekf_core::filter::MarkerStatus;
use lgekf_core::lie::{Element, Mat3};
use lgekf_core::model::{EulerOrder, EulerSpec, JointKind, Model, Representation};

/// The Lie form of a model and, for an Euler model, the model its configurations come from.
#[derive(Clone, Debug)]
pub(crate) struct LieForm {
    /// The Lie form.
    pub lie: Model,
    /// The Euler model configurations are given in, if any.
    euler: Option<Model>,
}

impl LieForm {
    pub fn new(model: &Model) -> Result<LieForm, IoError> {
        match model.representation {
            Representation::Lie => Ok(LieForm {
                lie: model.clone(),
                euler: None,
            }),
            Representation::Euler => {
                let lie = model
                    .try_lie()
                    .map_err(|e| IoError::new(format!("cannot form the Lie model: {e}")))?;
                Ok(LieForm {
                    lie,
                    euler: Some(model.clone()),
                })
            }
        }
    }

    /// `q` (of the model given to [`LieForm::new`]) as a configuration of [`LieForm::lie`].
    pub fn configuration<'a>(&self, q: &'a [Element]) -> Result<Cow<'a, [Element]>, IoError> {
        let bad = |e: lgekf_core::model::ModelError| IoError::new(format!("configuration: {e}"));
        match &self.euler {
            None => {
                if q.len() != self.lie.joints.len() {
                    return Err(IoError::new(format!(
                        "configuration has {} elements, the model has {} joints",
                        q.len(),
                        self.lie.joints.len()
                    )));
                }
                Ok(Cow::Borrowed(q))
            }
            Some(euler) => euler
                .try_configuration_to_lie(&self.lie, q)
                .map(Cow::Owned)
                .map_err(bad),
        }
    }
}

/// Maps a write failure to [`IoError`].
pub(crate) fn write_err(e: std::io::Error) -> IoError {
    IoError::new(format!("cannot write: {e}"))
}

/// Writes `nan` for a non-finite value, else `v` with `decimals` digits.
fn num(out: &mut String, v: f64, decimals: usize) {
    use std::fmt::Write as _;
    if v.is_finite() {
        let _ = write!(out, ",{v:.decimals$}");
    } else {
        out.push_str(",nan");
    }
}

fn start_row(time: f64) -> String {
    format!("{time:.6}")
}

fn finish_row<W: Write>(out: &mut W, mut row: String) -> Result<(), IoError> {
    row.push('\n');
    out.write_all(row.as_bytes()).map_err(write_err)
}

/// Lower-case axis letter of a unit axis (`x`, `y`, `z`, `-x`, …) or `a<k>` for an oblique one.
fn axis_letter(a: &lgekf_core::lie::Vec3, k: usize) -> String {
    for (i, c) in ['x', 'y', 'z'].iter().enumerate() {
        if (a[i].abs() - 1.0).abs() < 1e-9 {
            return if a[i] > 0.0 {
                c.to_string()
            } else {
                format!("n{c}")
            };
        }
    }
    format!("a{k}")
}

/// How one Lie joint is written by [`JointAngleCsv`].
#[derive(Clone, Debug)]
enum AngleColumns {
    /// Nothing (fixed joint).
    None,
    /// One angle (deg).
    Hinge,
    /// One displacement (m).
    Slider,
    /// Three angles over `spec`'s rotation axes.
    Ball(EulerSpec),
    /// Translation along `spec`'s translation axes (m), then three angles.
    Base(EulerSpec),
}

/// Joint angles per frame as CSV (see the [module docs](self) for the columns).
#[derive(Debug)]
pub struct JointAngleCsv<W: Write> {
    out: W,
    form: LieForm,
    columns: Vec<AngleColumns>,
}

impl<W: Write> JointAngleCsv<W> {
    /// Writes the header for `model`; `order` is used for spherical and floating joints without
    /// an [`EulerSpec`].
    pub fn new(mut out: W, model: &Model, order: EulerOrder) -> Result<Self, IoError> {
        let form = LieForm::new(model)?;
        let order_axes = order.axes();
        let mut header = String::from("time");
        let mut columns = Vec::with_capacity(form.lie.joints.len());
        for j in &form.lie.joints {
            let default_spec = |n: usize| {
                let mut axes = Vec::new();
                if n == 6 {
                    axes.extend([
                        lgekf_core::lie::Vec3::x(),
                        lgekf_core::lie::Vec3::y(),
                        lgekf_core::lie::Vec3::z(),
                    ]);
                }
                axes.extend(order_axes);
                let names = axes
                    .iter()
                    .enumerate()
                    .map(|(k, a)| {
                        let t = if n == 6 && k < 3 { "t" } else { "r" };
                        format!("{}_{t}{}", j.name, axis_letter(a, k))
                    })
                    .collect();
                EulerSpec {
                    axes,
                    names,
                    limits: Vec::new(),
                }
            };
            let spec = |n: usize| match &j.euler {
                Some(s) if s.axes.len() == n && s.names.len() == n => s.clone(),
                _ => default_spec(n),
            };
            let col = match j.kind {
                JointKind::Fixed => AngleColumns::None,
                JointKind::Revolute { .. } => {
                    header.push_str(&format!(",{}_deg", j.name));
                    AngleColumns::Hinge
                }
                JointKind::Prismatic { .. } => {
                    header.push_str(&format!(",{}_m", j.name));
                    AngleColumns::Slider
                }
                JointKind::Spherical => {
                    let s = spec(3);
                    for n in &s.names {
                        header.push_str(&format!(",{n}_deg"));
                    }
                    AngleColumns::Ball(s)
                }
                JointKind::Floating => {
                    let s = spec(6);
                    for (k, n) in s.names.iter().enumerate() {
                        let unit = if k < 3 { "m" } else { "deg" };
                        header.push_str(&format!(",{n}_{unit}"));
                    }
                    AngleColumns::Base(s)
                }
            };
            columns.push(col);
        }
        header.push('\n');
        out.write_all(header.as_bytes()).map_err(write_err)?;
        Ok(JointAngleCsv { out, form, columns })
    }

    /// Number of columns (including `time`).
    pub fn width(&self) -> usize {
        1 + self
            .columns
            .iter()
            .map(|c| match c {
                AngleColumns::None => 0,
                AngleColumns::Hinge | AngleColumns::Slider => 1,
                AngleColumns::Ball(_) => 3,
                AngleColumns::Base(_) => 6,
            })
            .sum::<usize>()
    }

    /// Writes one row: `q` is a configuration of the model given to [`JointAngleCsv::new`].
    pub fn write_frame(&mut self, time: f64, q: &[Element]) -> Result<(), IoError> {
        let q = self.form.configuration(q)?;
        let mut row = start_row(time);
        for (col, e) in self.columns.iter().zip(q.iter()) {
            match (col, e) {
                (AngleColumns::Hinge, Element::SO2(r)) => num(&mut row, r.angle().to_degrees(), 6),
                (AngleColumns::Slider, Element::R(d)) => num(&mut row, *d, 6),
                (AngleColumns::Ball(s), Element::SO3(r)) => {
                    for a in s.angles_from_rotation(r.matrix()) {
                        num(&mut row, a.to_degrees(), 6);
                    }
                }
                (AngleColumns::Base(s), Element::SE3(x)) => {
                    for a in s.translation_axes() {
                        num(&mut row, a.dot(&x.t), 6);
                    }
                    for a in s.angles_from_rotation(x.rotation()) {
                        num(&mut row, a.to_degrees(), 6);
                    }
                }
                (AngleColumns::None, _) => {}
                _ => {
                    return Err(IoError::new(
                        "configuration element does not match its joint kind",
                    ))
                }
            }
        }
        finish_row(&mut self.out, row)
    }

    /// Flushes and returns the output.
    pub fn finish(mut self) -> Result<W, IoError> {
        self.out.flush().map_err(write_err)?;
        Ok(self.out)
    }
}

/// Motion rotation `joint_R_moving` of a rotating joint's element, if it rotates.
pub(crate) fn element_rotation(kind: &JointKind, e: &Element) -> Option<Mat3> {
    match (kind, e) {
        (JointKind::Revolute { axis }, Element::SO2(r)) => {
            Some(*lgekf_core::lie::SO3::from_axis_angle(axis, r.angle()).matrix())
        }
        (JointKind::Spherical, Element::SO3(r)) => Some(*r.matrix()),
        (JointKind::Floating, Element::SE3(x)) => Some(*x.rotation()),
        _ => None,
    }
}

/// Joint rotations as quaternions per frame as CSV (see the [module docs](self)).
#[derive(Debug)]
pub struct RotationCsv<W: Write> {
    out: W,
    form: LieForm,
    /// Joints written, in model order.
    joints: Vec<usize>,
    /// Previous row's quaternions (hemisphere continuity).
    prev: Vec<[f64; 4]>,
}

impl<W: Write> RotationCsv<W> {
    /// Writes the header for `model`.
    pub fn new(mut out: W, model: &Model) -> Result<Self, IoError> {
        let form = LieForm::new(model)?;
        let joints: Vec<usize> = form
            .lie
            .joints
            .iter()
            .enumerate()
            .filter(|(_, j)| {
                matches!(
                    j.kind,
                    JointKind::Revolute { .. } | JointKind::Spherical | JointKind::Floating
                )
            })
            .map(|(i, _)| i)
            .collect();
        let mut header = String::from("time");
        for &i in &joints {
            let n = &form.lie.joints[i].name;
            header.push_str(&format!(",{n}_qw,{n}_qx,{n}_qy,{n}_qz"));
        }
        header.push('\n');
        out.write_all(header.as_bytes()).map_err(write_err)?;
        let prev = vec![[1.0, 0.0, 0.0, 0.0]; joints.len()];
        Ok(RotationCsv {
            out,
            form,
            joints,
            prev,
        })
    }

    /// Number of columns (including `time`).
    pub fn width(&self) -> usize {
        1 + 4 * self.joints.len()
    }

    /// Writes one row: `q` is a configuration of the model given to [`RotationCsv::new`].
    pub fn write_frame(&mut self, time: f64, q: &[Element]) -> Result<(), IoError> {
        let q = self.form.configuration(q)?;
        let mut row = start_row(time);
        for (k, &i) in self.joints.iter().enumerate() {
            let kind = &self.form.lie.joints[i].kind;
            let r = element_rotation(kind, &q[i]).ok_or_else(|| {
                IoError::new("configuration element does not match its joint kind")
            })?;
            let mut quat = lgekf_core::lie::SO3::from_matrix_unchecked(r).to_quaternion_wxyz();
            let p = self.prev[k];
            if quat.iter().zip(&p).map(|(a, b)| a * b).sum::<f64>() < 0.0 {
                quat.iter_mut().for_each(|v| *v = -*v);
            }
            self.prev[k] = quat;
            for v in quat {
                num(&mut row, v, 9);
            }
        }
        finish_row(&mut self.out, row)
    }

    /// Flushes and returns the output.
    pub fn finish(mut self) -> Result<W, IoError> {
        self.out.flush().map_err(write_err)?;
        Ok(self.out)
    }
}

/// One frame of marker statistics for [`MarkerResidualCsv`]: slices in model marker order.
#[derive(Clone, Copy, Debug)]
pub struct MarkerFrame<'a> {
    /// Time (s).
    pub time: f64,
    /// Measured positions, `3·markers` (m), NaN = occluded.
    pub measured: &'a [f64],
    /// Estimated positions after the update, `3·markers` (m).
    pub estimated: &'a [f64],
    /// Normalised innovation squared per marker ([`Filter::marker_nis`](lgekf_core::filter::Filter::marker_nis)).
    pub nis: &'a [f64],
    /// Status per marker ([`Filter::marker_status`](lgekf_core::filter::Filter::marker_status)).
    pub status: &'a [MarkerStatus],
    /// Whether the gate was suspended this frame.
    pub gate_suspended: bool,
}

/// Per-frame marker residuals, NIS and occlusion/rejection flags as CSV (see the
/// [module docs](self)).
#[derive(Debug)]
pub struct MarkerResidualCsv<W: Write> {
    out: W,
    markers: usize,
}

impl<W: Write> MarkerResidualCsv<W> {
    /// Writes the header for `model`'s markers.
    pub fn new(mut out: W, model: &Model) -> Result<Self, IoError> {
        let mut header = String::from("time");
        for m in &model.markers {
            let n = &m.name;
            header.push_str(&format!(",{n}_res_mm,{n}_nis,{n}_flag"));
        }
        header.push_str(",used,occluded,rejected,gate_suspended,mean_res_mm\n");
        out.write_all(header.as_bytes()).map_err(write_err)?;
        Ok(MarkerResidualCsv {
            out,
            markers: model.markers.len(),
        })
    }

    /// Number of columns (including `time`).
    pub fn width(&self) -> usize {
        1 + 3 * self.markers + 5
    }

    /// Writes one row. Slices must have the model's marker count (×3 for positions).
    pub fn write_frame(&mut self, f: &MarkerFrame<'_>) -> Result<(), IoError> {
        let m = self.markers;
        if f.measured.len() != 3 * m
            || f.estimated.len() != 3 * m
            || f.nis.len() != m
            || f.status.len() != m
        {
            return Err(IoError::new(format!(
                "marker frame sizes {}/{}/{}/{} do not fit {m} markers",
                f.measured.len(),
                f.estimated.len(),
                f.nis.len(),
                f.status.len()
            )));
        }
        let mut row = start_row(f.time);
        let (mut used, mut occluded, mut rejected) = (0, 0, 0);
        let (mut sum, mut seen) = (0.0, 0usize);
        for i in 0..m {
            let res = marker_residual_mm(f.measured, f.estimated, i);
            if res.is_finite() {
                sum += res;
                seen += 1;
            }
            num(&mut row, res, 3);
            num(&mut row, f.nis[i], 4);
            let flag = match f.status[i] {
                MarkerStatus::Used => {
                    used += 1;
                    0
                }
                MarkerStatus::Occluded => {
                    occluded += 1;
                    1
                }
                MarkerStatus::Rejected => {
                    rejected += 1;
                    2
                }
            };
            row.push_str(&format!(",{flag}"));
        }
        row.push_str(&format!(
            ",{used},{occluded},{rejected},{}",
            u8::from(f.gate_suspended)
        ));
        num(
            &mut row,
            if seen > 0 {
                sum / seen as f64
            } else {
                f64::NAN
            },
            3,
        );
        finish_row(&mut self.out, row)
    }

    /// Flushes and returns the output.
    pub fn finish(mut self) -> Result<W, IoError> {
        self.out.flush().map_err(write_err)?;
        Ok(self.out)
    }
}

/// `‖measured_i − estimated_i‖` in millimetres, NaN when either is not finite.
pub fn marker_residual_mm(measured: &[f64], estimated: &[f64], i: usize) -> f64 {
    let (z, h) = (&measured[3 * i..3 * i + 3], &estimated[3 * i..3 * i + 3]);
    if z.iter().chain(h).all(|v| v.is_finite()) {
        1000.0 * ((z[0] - h[0]).powi(2) + (z[1] - h[1]).powi(2) + (z[2] - h[2]).powi(2)).sqrt()
    } else {
        f64::NAN
    }
}

/// IMU samples read by [`read_imu_csv`]: `time.len()` rows of `3·imus` gyroscope and accelerometer
/// values each, in the IMU order asked for; NaN where the file has no column for an IMU.
#[derive(Clone, Debug, PartialEq)]
pub struct ImuSamples {
    /// Sample times (s), non-decreasing.
    pub time: Vec<f64>,
    /// Gyroscope, `time.len() × 3·imus` (rad/s).
    pub gyro: Vec<f64>,
    /// Accelerometer, `time.len() × 3·imus` (m/s²).
    pub accel: Vec<f64>,
    /// Requested IMU names the file has no columns for.
    pub missing: Vec<String>,
}

impl ImuSamples {
    /// Gyroscope and accelerometer values of row `k`.
    pub fn row(&self, k: usize) -> Option<(&[f64], &[f64])> {
        let n = self.gyro.len().checked_div(self.time.len())?;
        Some((
            self.gyro.get(k * n..(k + 1) * n)?,
            self.accel.get(k * n..(k + 1) * n)?,
        ))
    }
}

const IMU_SUFFIXES: [&str; 6] = ["gx", "gy", "gz", "ax", "ay", "az"];

/// Reads an IMU-sample CSV (see the [module docs](self)) for the IMUs `names`.
pub fn read_imu_csv(path: impl AsRef<Path>, names: &[&str]) -> Result<ImuSamples, IoError> {
    let path = path.as_ref();
    let text = read_file_text(path)?;
    read_imu_csv_str(&text, names).map_err(|e| e.in_file(path))
}

/// [`read_imu_csv`] on text in memory. Errors: no `time` column, a column of an IMU only in
/// part, a row with another number of fields than the header, a field that is not a number,
/// or times that decrease.
pub fn read_imu_csv_str(text: &str, names: &[&str]) -> Result<ImuSamples, IoError> {
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let mut lines = text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty());
    let Some((_, header)) = lines.next() else {
        return Err(IoError::new("empty IMU CSV: no header line").at(Location::Line(1)));
    };
    let cols: Vec<&str> = header.split(',').map(str::trim).collect();
    let find = |name: &str| cols.iter().position(|c| *c == name);
    let time_col = find("time")
        .ok_or_else(|| IoError::new("IMU CSV has no `time` column").at(Location::Line(1)))?;
    let mut map: Vec<Option<[usize; 6]>> = Vec::with_capacity(names.len());
    let mut missing = Vec::new();
    for n in names {
        let found: Vec<Option<usize>> = IMU_SUFFIXES
            .iter()
            .map(|s| find(&format!("{n}_{s}")))
            .collect();
        match found.iter().filter(|c| c.is_some()).count() {
            0 => {
                missing.push(n.to_string());
                map.push(None);
            }
            6 => {
                let mut idx = [0; 6];
                for (k, c) in found.iter().enumerate() {
                    idx[k] = c.unwrap_or(0);
                }
                map.push(Some(idx));
            }
            _ => {
                return Err(IoError::new(format!(
                    "IMU `{n}` has only some of its columns (need {n}_gx … {n}_az)"
                ))
                .at(Location::Line(1)))
            }
        }
    }
    let k = names.len();
    let (mut time, mut gyro, mut accel) = (Vec::new(), Vec::new(), Vec::new());
    for (i, line) in lines {
        let fields: Vec<&str> = line.split(',').map(str::trim).collect();
        let at = Location::Line(i + 1);
        if fields.len() != cols.len() {
            return Err(IoError::new(format!(
                "expected {} fields, found {}",
                cols.len(),
                fields.len()
            ))
            .at(at));
        }
        let parse = |c: usize| -> Result<f64, IoError> {
            let f = fields[c];
            if f.is_empty() || f.eq_ignore_ascii_case("nan") {
                return Ok(f64::NAN);
            }
            f.parse::<f64>()
                .map_err(|_| IoError::new(format!("`{f}` is not a number")).at(at))
        };
        let t = parse(time_col)?;
        if !t.is_finite() || time.last().is_some_and(|&p: &f64| t < p) {
            return Err(IoError::new(format!("time {t} is not finite or decreases")).at(at));
        }
        time.push(t);
        for m in map.iter().take(k) {
            for s in 0..6 {
                let v = match m {
                    Some(idx) => parse(idx[s])?,
                    None => f64::NAN,
                };
                if v.is_infinite() {
                    return Err(IoError::new("infinite IMU value").at(at));
                }
                if s < 3 {
                    gyro.push(v);
                } else {
                    accel.push(v);
                }
            }
        }
    }
    Ok(ImuSamples {
        time,
        gyro,
        accel,
        missing,
    })
}

/// IMU samples as CSV in the format [`read_imu_csv`] reads.
#[derive(Debug)]
pub struct ImuCsv<W: Write> {
    out: W,
    imus: usize,
}

impl<W: Write> ImuCsv<W> {
    /// Writes the header for `model`'s IMUs.
    pub fn new(mut out: W, model: &Model) -> Result<Self, IoError> {
        let mut header = String::from("time");
        for imu in &model.imus {
            for s in IMU_SUFFIXES {
                header.push_str(&format!(",{}_{s}", imu.name));
            }
        }
        header.push('\n');
        out.write_all(header.as_bytes()).map_err(write_err)?;
        Ok(ImuCsv {
            out,
            imus: model.imus.len(),
        })
    }

    /// Writes one row of `3·imus` gyroscope and accelerometer values.
    pub fn write_frame(&mut self, time: f64, gyro: &[f64], accel: &[f64]) -> Result<(), IoError> {
        if gyro.len() != 3 * self.imus || accel.len() != 3 * self.imus {
            return Err(IoError::new(format!(
                "IMU sample sizes {}/{} do not fit {} IMUs",
                gyro.len(),
                accel.len(),
                self.imus
            )));
        }
        let mut row = start_row(time);
        for i in 0..self.imus {
            for v in gyro[3 * i..3 * i + 3]
                .iter()
                .chain(&accel[3 * i..3 * i + 3])
            {
                num(&mut row, *v, 9);
            }
        }
        finish_row(&mut self.out, row)
    }

    /// Flushes and returns the output.
    pub fn finish(mut self) -> Result<W, IoError> {
        self.out.flush().map_err(write_err)?;
        Ok(self.out)
    }
}
