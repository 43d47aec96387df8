//! Real IMU recordings against optical truth (issue 20, item 4): the Xsens + Vicon walk of
//! `../shared/data/imu_vicon_neura_sparse_gaittoolbox` and the RING chain of
//! `../shared/data/imu_omc_ring_chain`.
//!
//! Pipeline, the same for both recordings (docs/imu.md, "Real recordings"):
//! 1. read the CSVs ([`Table`]) into a [`Recording`] (IMU samples, optical segment rotations
//!    `world_R_segment`, optical points);
//! 2. time alignment ([`estimate_lag`]): the lag `L` (optical time = IMU time + L) that maximises
//!    the correlation of the gyroscope magnitudes with the optical angular rates (R.1); the
//!    optical stream is then sampled on the IMU clock;
//! 3. sensor-to-segment alignment ([`estimate_alignment`]): Kabsch/Wahba on the first seconds,
//!    gyroscope vectors against the optical body rates (R.2) plus accelerometers against gravity in the segment frame (R.3); the lever arm of the
//!    sensor by linear least squares on the accelerometer (R.4) where the segment origin is known;
//! 4. the model: the lower body from the Vicon joint centres ([`neura_model`]), the chain from
//!    `arm.xml` ([`read_x_xy`], [`ring_model`]);
//! 5. the LG-EKF ([`run`]), IMU-only or IMU + optical points, started from the first optical
//!    frame (the whole-body heading and position are unobservable from IMUs: the start has to
//!    come from somewhere), metrics at every optical frame ([`Metrics`]).
//!
//! Equations:
//! - (R.1) `c(L) = corr(|g(tᵢ)|, |ω_opt(tᵢ + L)|)` over the IMUs, `L` on a 2.5 ms grid;
//! - (R.2) `ω_seg ≈ S·(g − b)`: `S = polar(Σ ω_seg (g − b)ᵀ/Nω + Σ f_seg aᵀ/Nf)` (each sum
//!   normalised by its squared magnitude, so both count alike), `b` from a still period;
//! - (R.3) `f_seg = segment_R_worldᵀ·(−g_world)`: the accelerometer's mean reading is gravity;
//! - (R.5) RING joint centres: `o_p + R_p·c_p = o_c + R_c·c_c` by least squares;
//! - (R.6) RING hinge axes: unit `a_p`, `a_c` with `parent_R_child·a_c ≈ a_p`; the link frames
//!   are the optical frames turned so that the XML axis is the fitted one;
//! - (R.4) `S·a − R̃ᵀ(p̈ − g) = ([α]× + [ω]×²)·r`, the origin's acceleration `p̈` and `α` by
//!   second/first differences over ±`h` frames, the IMU reading smoothed with the same kernel.
#![allow(non_snake_case)] // frame names `a_R_b` (crate conventions)

use std::path::Path;
use std::sync::Arc;

use lgekf_core::filter::{Filter, FilterConfig};
use lgekf_core::kinematics::{forward_kinematics, Data};
use lgekf_core::lie::{Element, Mat3, Vec3, SE3, SO2, SO3};
use lgekf_core::model::{ImuSpec, MarkerSpec, Model, SensorLayout, UrdfOptions};

/// `../shared/data/imu_vicon_neura_sparse_gaittoolbox` beside the checkout.
pub const NEURA_DATA: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../../../shared/data/imu_vicon_neura_sparse_gaittoolbox"
);
/// `../shared/data/imu_omc_ring_chain` beside the checkout.
pub const RING_DATA: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../../../shared/data/imu_omc_ring_chain"
);
/// Standard gravity (m/s²).
pub const G: f64 = 9.81;

/// A numeric CSV: comment lines (`//` or `#`), one header line, rows of numbers (empty = NaN).
#[derive(Clone, Debug)]
pub struct Table {
    /// Column names of the header.
    pub names: Vec<String>,
    /// Rows, each as long as `names`.
    pub rows: Vec<Vec<f64>>,
    /// The comment lines, without their `//` or `#`.
    pub comments: Vec<String>,
}

impl Table {
    /// Reads and parses a file ([`Table::parse`]).
    pub fn read(path: &Path) -> Result<Table, String> {
        let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
        Table::parse(&text).map_err(|e| format!("{}: {e}", path.display()))
    }

    /// Parses CSV text; a short row or a non-number is an error naming its line.
    pub fn parse(text: &str) -> Result<Table, String> {
        let mut comments = Vec::new();
        let mut names: Option<Vec<String>> = None;
        let mut rows = Vec::new();
        for (i, line) in text.lines().enumerate() {
            let line = line.trim();
            if line.is_empty() {
                continue;
            }
            if let Some(c) = line.strip_prefix("//").or_else(|| line.strip_prefix('#')) {
                comments.push(c.trim().to_string());
                continue;
            }
            let Some(header) = &names else {
                names = Some(line.split(',').map(|s| s.trim().to_string()).collect());
                continue;
            };
            let row: Vec<f64> = line
                .split(',')
                .map(|s| {
                    let s = s.trim();
                    if s.is_empty() {
                        Ok(f64::NAN)
                    } else {
                        s.parse::<f64>()
                    }
                })
                .collect::<Result<_, _>>()
                .map_err(|e| format!("line {}: {e}", i + 1))?;
            if row.len() != header.len() {
                return Err(format!(
                    "line {}: {} values, the header has {}",
                    i + 1,
                    row.len(),
                    header.len()
                ));
            }
            rows.push(row);
        }
        let names = names.ok_or("no header line")?;
        Ok(Table {
            names,
            rows,
            comments,
        })
    }

    /// The values of column `name`.
    pub fn column(&self, name: &str) -> Result<Vec<f64>, String> {
        let c = self
            .names
            .iter()
            .position(|n| n == name)
            .ok_or_else(|| format!("no column '{name}'"))?;
        Ok(self.rows.iter().map(|r| r[c]).collect())
    }

    /// Three columns as vectors.
    pub fn vec3(&self, names: [&str; 3]) -> Result<Vec<Vec3>, String> {
        let [x, y, z] = names.map(|n| self.column(n));
        let (x, y, z) = (x?, y?, z?);
        Ok((0..x.len()).map(|i| Vec3::new(x[i], y[i], z[i])).collect())
    }

    /// Four columns `(w, x, y, z)` as rotation matrices (normalised quaternions); a row with a
    /// non-finite or zero quaternion (an occluded frame) gives NaN, filled by [`fill_gaps`].
    pub fn rotations(&self, names: [&str; 4]) -> Result<Vec<Mat3>, String> {
        let cols: Vec<Vec<f64>> = names
            .iter()
            .map(|n| self.column(n))
            .collect::<Result<_, _>>()?;
        Ok((0..cols[0].len())
            .map(|i| {
                let q = [cols[0][i], cols[1][i], cols[2][i], cols[3][i]];
                if q.iter().any(|v| !v.is_finite()) || q.iter().all(|v| *v == 0.0) {
                    Mat3::from_element(f64::NAN)
                } else {
                    *SO3::from_quaternion_wxyz(&q).matrix()
                }
            })
            .collect())
    }

    /// The sampling rate from a comment `fs=100` or `sampling frequency: 40`.
    pub fn rate(&self) -> Option<f64> {
        self.comments.iter().find_map(|c| {
            let rest = c
                .split("fs=")
                .nth(1)
                .or_else(|| c.split("sampling frequency:").nth(1))?;
            rest.split_whitespace().next()?.parse().ok()
        })
    }
}

/// One IMU's samples.
#[derive(Clone, Debug)]
pub struct ImuSignal {
    /// IMU name.
    pub name: String,
    /// Index of its segment in [`Recording::segments`].
    pub segment: usize,
    /// Gyroscope (rad/s, sensor frame).
    pub gyro: Vec<Vec3>,
    /// Accelerometer (m/s², sensor frame).
    pub accel: Vec<Vec3>,
    /// The vendor's orientation `imuworld_R_sensor`, where the file has one.
    pub vendor: Option<Vec<Mat3>>,
}

/// IMU and optical streams of one trial, each on its own clock starting at 0.
#[derive(Clone, Debug)]
pub struct Recording {
    /// Trial name.
    pub name: String,
    /// IMU sampling rate (Hz).
    pub imu_rate: f64,
    /// The IMUs.
    pub imus: Vec<ImuSignal>,
    /// Optical sampling rate (Hz).
    pub optical_rate: f64,
    /// Segment names.
    pub segments: Vec<String>,
    /// `world_R_segment` per segment per optical frame.
    pub world_R_segment: Vec<Vec<Mat3>>,
    /// Optical points (joint centres or markers), name and position per frame (m).
    pub points: Vec<(String, Vec<Vec3>)>,
    /// Joints for the metrics: name, parent segment, child segment.
    pub joints: Vec<(String, usize, usize)>,
    /// Per optical frame: every segment rotation was measured (not filled by [`fill_gaps`]).
    pub valid: Vec<bool>,
}

/// Fills the NaN rotations of a stream by geodesic interpolation between the nearest measured
/// frames (constant at the ends); returns the mask of measured frames.
pub fn fill_gaps(r: &mut [Mat3]) -> Vec<bool> {
    let valid: Vec<bool> = r.iter().map(|m| m.iter().all(|v| v.is_finite())).collect();
    let known: Vec<usize> = (0..r.len()).filter(|&j| valid[j]).collect();
    if known.is_empty() {
        return valid;
    }
    for j in 0..r.len() {
        if valid[j] {
            continue;
        }
        let after = known.partition_point(|&k| k < j);
        r[j] = match (after.checked_sub(1).map(|b| known[b]), known.get(after)) {
            (Some(a), Some(&b)) => {
                let (ra, rb) = (
                    SO3::from_matrix_unchecked(r[a]),
                    SO3::from_matrix_unchecked(r[b]),
                );
                let u = (j - a) as f64 / (b - a) as f64;
                *ra.rplus(&(rb.rminus(&ra) * u)).matrix()
            }
            (Some(a), None) => r[a],
            (None, Some(&b)) => r[b],
            (None, None) => unreachable!("known is not empty"),
        };
    }
    valid
}

fn fill_all(rots: &mut [Vec<Mat3>]) -> Vec<bool> {
    let n = rots.first().map_or(0, Vec::len);
    let mut all = vec![true; n];
    for r in rots.iter_mut() {
        for (a, v) in all.iter_mut().zip(fill_gaps(r)) {
            *a &= v;
        }
    }
    all
}

impl Recording {
    /// The optical point called `name`.
    pub fn point(&self, name: &str) -> Result<&[Vec3], String> {
        self.points
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, p)| p.as_slice())
            .ok_or_else(|| format!("no optical point '{name}'"))
    }

    /// Number of optical frames.
    pub fn optical_frames(&self) -> usize {
        self.world_R_segment.first().map_or(0, Vec::len)
    }

    /// Number of IMU samples.
    pub fn imu_samples(&self) -> usize {
        self.imus.first().map_or(0, |i| i.gyro.len())
    }
}

/// Neura-sparse segments: name, Vicon quaternion prefix, parent (for the joints).
const NEURA_SEGMENTS: [(&str, &str); 7] = [
    ("pelvis", "qRPV"),
    ("l_thigh", "qLTH"),
    ("r_thigh", "qRTH"),
    ("l_shank", "qLSK"),
    ("r_shank", "qRSK"),
    ("l_foot", "qLFT"),
    ("r_foot", "qRFT"),
];
/// Neura-sparse IMUs: file suffix and segment.
const NEURA_IMUS: [(&str, &str); 9] = [
    ("Pelvis", "pelvis"),
    ("L_UpLeg", "l_thigh"),
    ("R_UpLeg", "r_thigh"),
    ("L_LowLeg2", "l_shank"),
    ("R_LowLeg2", "r_shank"),
    ("L_LowLeg", "l_shank"),
    ("R_LowLeg", "r_shank"),
    ("L_Foot", "l_foot"),
    ("R_Foot", "r_foot"),
];
/// Neura-sparse joints: name, parent, child segment.
const NEURA_JOINTS: [(&str, &str, &str); 6] = [
    ("l_hip", "pelvis", "l_thigh"),
    ("r_hip", "pelvis", "r_thigh"),
    ("l_knee", "l_thigh", "l_shank"),
    ("r_knee", "r_thigh", "r_shank"),
    ("l_ankle", "l_shank", "l_foot"),
    ("r_ankle", "r_shank", "r_foot"),
];
/// Vicon points: pelvis origin, hip, knee, ankle joint centres, toe.
const NEURA_POINTS: [&str; 9] = [
    "PELV", "LFEP", "LFEO", "LTIO", "LTOE", "RFEP", "RFEO", "RTIO", "RTOE",
];

fn index_of(names: &[String], name: &str) -> usize {
    names.iter().position(|n| n == name).unwrap_or(usize::MAX)
}

/// Reads the Neura-sparse trial `trial` (e.g. `S02-Trial-Walk-1`) from `dir`.
pub fn read_neura(dir: &Path, trial: &str) -> Result<Recording, String> {
    let vicon = Table::read(&dir.join(format!("vicon/{trial}.csv")))?;
    let segments: Vec<String> = NEURA_SEGMENTS.iter().map(|s| s.0.to_string()).collect();
    let mut world_R_segment = NEURA_SEGMENTS
        .iter()
        .map(|(_, q)| {
            vicon.rotations(
                [1, 2, 3, 4]
                    .map(|k| format!("{q}_{k}"))
                    .each_ref()
                    .map(|s| s.as_str()),
            )
        })
        .collect::<Result<Vec<_>, _>>()?;
    let valid = fill_all(&mut world_R_segment);
    let points = NEURA_POINTS
        .iter()
        .map(|p| {
            let v = vicon.vec3(
                [1, 2, 3]
                    .map(|k| format!("{p}_{k}"))
                    .each_ref()
                    .map(|s| s.as_str()),
            )?;
            Ok((p.to_string(), v))
        })
        .collect::<Result<Vec<_>, String>>()?;
    let mut imus = Vec::new();
    let mut imu_rate = None;
    for (file, seg) in NEURA_IMUS {
        let t = Table::read(&dir.join(format!("imu/{trial}-{file}.csv")))?;
        imu_rate = imu_rate.or(t.rate());
        imus.push(ImuSignal {
            name: file.to_string(),
            segment: index_of(&segments, seg),
            gyro: t.vec3(["gyr_1", "gyr_2", "gyr_3"])?,
            accel: t.vec3(["acc_1", "acc_2", "acc_3"])?,
            vendor: Some(t.rotations(["ori_1", "ori_2", "ori_3", "ori_4"])?),
        });
    }
    let joints = NEURA_JOINTS
        .iter()
        .map(|(j, p, c)| {
            (
                j.to_string(),
                index_of(&segments, p),
                index_of(&segments, c),
            )
        })
        .collect();
    Ok(Recording {
        name: trial.to_string(),
        imu_rate: imu_rate.ok_or("IMU files carry no fs=")?,
        imus,
        optical_rate: vicon.rate().ok_or("Vicon file carries no fs=")?,
        segments,
        world_R_segment,
        points,
        joints,
        valid,
    })
}

/// Reads the RING trial (`imu_rigid.csv`, `omc.csv`) for the segments of `chain`.
/// `transpose` reads the OMC quaternions as `segment_R_world` instead of `world_R_segment`
/// ([`choose_quaternion_convention`] decides from the gyroscopes).
pub fn read_ring(dir: &Path, chain: &[XmlBody], transpose: bool) -> Result<Recording, String> {
    let imu = Table::read(&dir.join("imu_rigid.csv"))?;
    let omc = Table::read(&dir.join("omc.csv"))?;
    let segs: Vec<&XmlBody> = chain.iter().filter(|b| b.joint != "frozen").collect();
    let segments: Vec<String> = segs.iter().map(|b| b.name.clone()).collect();
    let mut world_R_segment = Vec::new();
    let mut points = Vec::new();
    for s in &segments {
        let mut r = omc.rotations(
            ["w", "x", "y", "z"]
                .map(|c| format!("{s}_quat_{c}"))
                .each_ref()
                .map(|s| s.as_str()),
        )?;
        if transpose {
            r.iter_mut().for_each(|m| *m = m.transpose());
        }
        world_R_segment.push(r);
        for k in 1..=4 {
            let name = format!("{s}_marker{k}");
            let v = omc.vec3(
                ["x", "y", "z"]
                    .map(|c| format!("{name}_{c}"))
                    .each_ref()
                    .map(|s| s.as_str()),
            )?;
            points.push((name, v));
        }
    }
    let mut imus = Vec::new();
    for b in chain.iter().filter(|b| b.joint == "frozen") {
        let parent = b.parent.ok_or("an IMU body without a parent")?;
        let seg = &chain[parent].name;
        let col = |q: &str| ["x", "y", "z"].map(|c| format!("{seg}_{q}_{c}"));
        imus.push(ImuSignal {
            name: b.name.clone(),
            segment: index_of(&segments, seg),
            gyro: imu.vec3(col("gyr").each_ref().map(|s| s.as_str()))?,
            accel: imu.vec3(col("acc").each_ref().map(|s| s.as_str()))?,
            vendor: None,
        });
    }
    let valid = fill_all(&mut world_R_segment);
    let joints = segs
        .iter()
        .filter_map(|b| {
            let p = b.parent?;
            Some((
                b.name.clone(),
                index_of(&segments, &chain[p].name),
                index_of(&segments, &b.name),
            ))
        })
        .collect();
    Ok(Recording {
        name: "ring trial1".into(),
        imu_rate: imu
            .rate()
            .ok_or("imu_rigid.csv carries no sampling frequency")?,
        imus,
        optical_rate: omc.rate().ok_or("omc.csv carries no sampling frequency")?,
        segments,
        world_R_segment,
        points,
        joints,
        valid,
    })
}

/// A body of an `x_xy` chain XML (`arm.xml`): its joint, placement and optical marker reference.
#[derive(Clone, Debug, PartialEq)]
pub struct XmlBody {
    /// Body name.
    pub name: String,
    /// Index of the parent body (`None` under `worldbody`).
    pub parent: Option<usize>,
    /// Joint type: `free`, `spherical`, `rx`/`ry`/`rz` (hinges), `frozen` (a rigid mount: here
    /// the IMU bodies).
    pub joint: String,
    /// Position in the parent body (m).
    pub pos: Vec3,
    /// `<omc>`: the optical segment name, the reference marker (1-based) and the body origin's
    /// offset `pos` from that marker in the body frame.
    pub omc: Option<(String, usize, Vec3)>,
}

fn parse_vec3(s: &str) -> Result<Vec3, String> {
    let v: Vec<f64> = s
        .split_whitespace()
        .map(|t| t.parse::<f64>().map_err(|e| format!("'{s}': {e}")))
        .collect::<Result<_, _>>()?;
    match v[..] {
        [x, y, z] if v.iter().all(|x| x.is_finite()) => Ok(Vec3::new(x, y, z)),
        _ => Err(format!("'{s}': expected three finite numbers")),
    }
}

/// Reads the bodies of an `x_xy` XML (the RING `arm.xml`), parents first.
pub fn read_x_xy(text: &str) -> Result<Vec<XmlBody>, String> {
    use quick_xml::events::Event;
    let mut reader = quick_xml::Reader::from_str(text);
    let mut bodies: Vec<XmlBody> = Vec::new();
    let mut stack: Vec<usize> = Vec::new();
    loop {
        let event = reader.read_event().map_err(|e| format!("arm.xml: {e}"))?;
        let (e, empty) = match &event {
            Event::Start(e) => (e, false),
            Event::Empty(e) => (e, true),
            Event::End(e) => {
                if e.name().as_ref() == b"body" {
                    stack.pop();
                }
                continue;
            }
            Event::Eof => break,
            _ => continue,
        };
        let attr = |key: &str| -> Option<String> {
            e.attributes()
                .flatten()
                .find(|a| a.key.as_ref() == key.as_bytes())
                .and_then(|a| a.unescape_value().ok().map(|v| v.to_string()))
        };
        match e.name().as_ref() {
            b"body" => {
                let name = attr("name").ok_or("a <body> without a name")?;
                let joint = attr("joint").ok_or_else(|| format!("body '{name}' has no joint"))?;
                if !["free", "spherical", "rx", "ry", "rz", "frozen"].contains(&joint.as_str()) {
                    return Err(format!("body '{name}': joint '{joint}' is not supported"));
                }
                let pos = attr("pos").map_or(Ok(Vec3::zeros()), |p| parse_vec3(&p))?;
                bodies.push(XmlBody {
                    name,
                    parent: stack.last().copied(),
                    joint,
                    pos,
                    omc: None,
                });
                if !empty {
                    stack.push(bodies.len() - 1);
                }
            }
            b"omc" => {
                let Some(&b) = stack.last() else { continue };
                let seg = attr("name").ok_or("an <omc> without a name")?;
                let m: usize = attr("pos_marker")
                    .ok_or("an <omc> without pos_marker")?
                    .parse()
                    .map_err(|e| format!("pos_marker: {e}"))?;
                let pos = attr("pos").map_or(Ok(Vec3::zeros()), |p| parse_vec3(&p))?;
                if bodies[b].omc.is_none() {
                    bodies[b].omc = Some((seg, m, pos));
                }
            }
            _ => {}
        }
    }
    if bodies.is_empty() {
        return Err("arm.xml: no <body>".into());
    }
    Ok(bodies)
}

/// The samples `j, j + 1` around time `t` (s) of a stream of `len` samples at `rate`, and the
/// fraction `u` of the way from `j`; `None` outside the stream or with fewer than two samples.
fn bracket(len: usize, rate: f64, t: f64) -> Option<(usize, f64)> {
    let x = t * rate;
    if len < 2 || !(0.0..=(len - 1) as f64).contains(&x) {
        return None;
    }
    let j = (x.floor() as usize).min(len - 2);
    Some((j, x - j as f64))
}

/// The rotation at time `t` (s) of a stream sampled at `rate`, by geodesic interpolation;
/// `None` outside the stream.
pub fn sample_rotation(r: &[Mat3], rate: f64, t: f64) -> Option<Mat3> {
    let (j, u) = bracket(r.len(), rate, t)?;
    let (a, b) = (
        SO3::from_matrix_unchecked(r[j]),
        SO3::from_matrix_unchecked(r[j + 1]),
    );
    Some(*a.rplus(&(b.rminus(&a) * u)).matrix())
}

/// The vector at time `t` (s) of a stream sampled at `rate`, by linear interpolation.
pub fn sample_vec(v: &[Vec3], rate: f64, t: f64) -> Option<Vec3> {
    let (j, u) = bracket(v.len(), rate, t)?;
    Some(v[j] * (1.0 - u) + v[j + 1] * u)
}

/// Body-frame angular rates of a rotation stream, central differences over ±`h` samples.
pub fn body_rates(r: &[Mat3], rate: f64, h: usize) -> Vec<Vec3> {
    let n = r.len();
    (0..n)
        .map(|j| {
            let (a, b) = (j.saturating_sub(h), (j + h).min(n - 1));
            if a == b {
                return Vec3::zeros();
            }
            let d = SO3::from_matrix_unchecked(r[b]).rminus(&SO3::from_matrix_unchecked(r[a]));
            // Log(R_a⁻¹R_b) ≈ ω·Δt expressed at the middle frame; rotate from a's frame to j's.
            let mid = r[j].transpose() * r[a];
            mid * d * rate / (b - a) as f64
        })
        .collect()
}

/// Result of the time alignment (R.1).
#[derive(Clone, Copy, Debug)]
pub struct TimeAlignment {
    /// Lag `L` (s): optical time = IMU time + L.
    pub lag: f64,
    /// Correlation of the magnitudes at that lag.
    pub correlation: f64,
    /// Correlation at zero lag.
    pub correlation_at_zero: f64,
}

/// Pearson correlation of two equally long series.
fn correlation(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len() as f64;
    let (ma, mb) = (a.iter().sum::<f64>() / n, b.iter().sum::<f64>() / n);
    let (mut sab, mut saa, mut sbb) = (0.0, 0.0, 0.0);
    for (x, y) in a.iter().zip(b) {
        sab += (x - ma) * (y - mb);
        saa += (x - ma).powi(2);
        sbb += (y - mb).powi(2);
    }
    sab / (saa * sbb).sqrt().max(1e-300)
}

/// Estimates the lag of the optical clock (R.1) within ±`max_lag` seconds.
pub fn estimate_lag(rec: &Recording, max_lag: f64) -> TimeAlignment {
    let rates: Vec<Vec<Vec3>> = rec
        .world_R_segment
        .iter()
        .map(|r| body_rates(r, rec.optical_rate, rate_half_width(rec.optical_rate)))
        .collect();
    let corr_at = |lag: f64| {
        let (mut a, mut b) = (Vec::new(), Vec::new());
        for imu in &rec.imus {
            for (i, g) in imu.gyro.iter().enumerate() {
                let t = i as f64 / rec.imu_rate + lag;
                if let Some(w) = sample_vec(&rates[imu.segment], rec.optical_rate, t) {
                    a.push(g.norm());
                    b.push(w.norm());
                }
            }
        }
        correlation(&a, &b)
    };
    let steps = (max_lag / 0.0025).round() as i64;
    let (mut best, mut best_c) = (0.0, f64::NEG_INFINITY);
    for s in -steps..=steps {
        let lag = s as f64 * 0.0025;
        let c = corr_at(lag);
        if c > best_c {
            (best, best_c) = (lag, c);
        }
    }
    TimeAlignment {
        lag: best,
        correlation: best_c,
        correlation_at_zero: corr_at(0.0),
    }
}

/// Picks the reading of the OMC quaternions (`world_R_segment` or its transpose) whose body
/// rates a fixed sensor rotation explains best: returns `(transpose, residual, other residual)`
/// with the gyro Wahba residuals (rad/s) of the two readings at zero lag.
pub fn choose_quaternion_convention(rec: &Recording, window: f64) -> (bool, f64, f64) {
    let res = |r: &Recording| {
        let a = estimate_alignment(r, 0.0, window, None, &[]);
        a.iter().map(|x| x.gyro_rms).sum::<f64>() / a.len() as f64
    };
    let mut t = rec.clone();
    for r in &mut t.world_R_segment {
        r.iter_mut().for_each(|m| *m = m.transpose());
    }
    let (direct, transposed) = (res(rec), res(&t));
    if transposed < direct {
        (true, transposed, direct)
    } else {
        (false, direct, transposed)
    }
}

/// One IMU's estimated placement on its segment (R.2–R.4).
#[derive(Clone, Debug)]
pub struct SensorAlignment {
    /// `segment_R_sensor`.
    pub segment_R_sensor: Mat3,
    /// Gyroscope bias (rad/s, sensor frame) from [`still_bias`].
    pub gyro_bias: Vec3,
    /// RMS of `ω_seg − S·(g − b)` over the window (rad/s).
    pub gyro_rms: f64,
    /// RMS of the optical body rate over the window (rad/s), for scale.
    pub rate_rms: f64,
    /// Sensor origin in the segment frame (m), if estimated (R.4).
    pub position: Option<Vec3>,
}

/// Half-width (optical frames) of the differences of the optical body rates: ±30 ms at 100 Hz.
pub fn rate_half_width(rate: f64) -> usize {
    ((0.03 * rate).round() as usize).max(1)
}

/// The gyroscope bias (rad/s, per IMU) from the longest still period (every gyroscope below
/// 0.1 rad/s for at least 0.5 s), and the period's length (s); zero bias without one.
pub fn still_bias(rec: &Recording) -> (Vec<Vec3>, f64) {
    let n = rec.imu_samples();
    let still: Vec<bool> = (0..n)
        .map(|i| rec.imus.iter().all(|m| m.gyro[i].norm() < 0.1))
        .collect();
    let (mut best, mut start) = ((0, 0), None);
    for (i, &now) in still.iter().chain([&false]).enumerate() {
        match (now, start) {
            (true, None) => start = Some(i),
            (false, Some(s)) => {
                if i - s > best.1 - best.0 {
                    best = (s, i);
                }
                start = None;
            }
            _ => {}
        }
    }
    let len = (best.1 - best.0) as f64 / rec.imu_rate;
    if len < 0.5 {
        return (vec![Vec3::zeros(); rec.imus.len()], 0.0);
    }
    let bias = rec
        .imus
        .iter()
        .map(|m| m.gyro[best.0..best.1].iter().sum::<Vec3>() / (best.1 - best.0) as f64)
        .collect();
    (bias, len)
}

/// Estimates every IMU's alignment from the first `window` seconds (R.2, R.3 with `up`, the
/// world's unit up vector, if given). `origins[s]`, if given, is the optical trajectory of the
/// origin of segment `s`: then the lever arm is estimated too (R.4, over the whole recording).
/// Optical rates by differences over ±[`rate_half_width`], the gyroscope averaged over the same
/// span; the gyro bias from [`still_bias`].
pub fn estimate_alignment(
    rec: &Recording,
    lag: f64,
    window: f64,
    up: Option<Vec3>,
    origins: &[Option<Vec<Vec3>>],
) -> Vec<SensorAlignment> {
    let h = rate_half_width(rec.optical_rate);
    let span = h as f64 / rec.optical_rate;
    let rates: Vec<Vec<Vec3>> = rec
        .world_R_segment
        .iter()
        .map(|r| body_rates(r, rec.optical_rate, h))
        .collect();
    let (biases, _) = still_bias(rec);
    let nf = rec.optical_frames();
    rec.imus
        .iter()
        .zip(&biases)
        .map(|(imu, bias)| {
            let (mut w_seg, mut g_s, mut f_seg, mut a_s) = (vec![], vec![], vec![], vec![]);
            let half = (span * rec.imu_rate).round() as usize;
            for i in half..imu.gyro.len().saturating_sub(half) {
                let t = i as f64 / rec.imu_rate;
                if t > window {
                    break;
                }
                let to = t + lag;
                let j = (to * rec.optical_rate).round();
                if j < h as f64 || j as usize + h >= nf {
                    continue;
                }
                let j = j as usize;
                if !rec.valid[j - h..=j + h].iter().all(|v| *v) {
                    continue;
                }
                let (Some(w), Some(r)) = (
                    sample_vec(&rates[imu.segment], rec.optical_rate, to),
                    sample_rotation(&rec.world_R_segment[imu.segment], rec.optical_rate, to),
                ) else {
                    continue;
                };
                let g = imu.gyro[i - half..=i + half].iter().sum::<Vec3>() / (2 * half + 1) as f64;
                w_seg.push(w);
                g_s.push(g - bias);
                if let Some(u) = up {
                    f_seg.push(r.transpose() * u * G);
                    a_s.push(imu.accel[i]);
                }
            }
            let n = w_seg.len().max(1) as f64;
            let mut bw = Mat3::zeros();
            let mut sw = 0.0;
            for (w, g) in w_seg.iter().zip(&g_s) {
                bw += w * g.transpose();
                sw += w.norm_squared();
            }
            let mut b = bw / sw.max(1e-12);
            if !f_seg.is_empty() {
                let mut ba = Mat3::zeros();
                let mut sa = 0.0;
                for (f, a) in f_seg.iter().zip(&a_s) {
                    ba += f * a.transpose();
                    sa += f.norm_squared();
                }
                b += ba / sa;
            }
            let s = *SO3::from_matrix(&b).matrix();
            let gyro_rms = (w_seg
                .iter()
                .zip(&g_s)
                .map(|(w, g)| (w - s * g).norm_squared())
                .sum::<f64>()
                / n)
                .sqrt();
            let rate_rms = (w_seg.iter().map(|w| w.norm_squared()).sum::<f64>() / n).sqrt();
            let position = match (up, origins.get(imu.segment)) {
                (Some(u), Some(Some(o))) => lever_arm(rec, imu, lag, &s, o, u),
                _ => None,
            };
            SensorAlignment {
                segment_R_sensor: s,
                gyro_bias: *bias,
                gyro_rms,
                rate_rms,
                position,
            }
        })
        .collect()
}

/// Lever arm of `imu` on its segment (R.4): least squares over every optical frame with
/// differences over ±5 frames (50 ms at 100 Hz).
fn lever_arm(
    rec: &Recording,
    imu: &ImuSignal,
    lag: f64,
    S: &Mat3,
    origin: &[Vec3],
    up: Vec3,
) -> Option<Vec3> {
    let h = 5usize;
    let rot = &rec.world_R_segment[imu.segment];
    let fo = rec.optical_rate;
    let dt = h as f64 / fo;
    let w = body_rates(rot, fo, 1);
    let (mut ata, mut atb) = (Mat3::zeros(), Vec3::zeros());
    for j in h..origin.len().saturating_sub(h) {
        let acc = (origin[j + h] - 2.0 * origin[j] + origin[j - h]) / (dt * dt);
        let alpha = (w[j + h] - w[j - h]) / (2.0 * dt);
        // The IMU reading smoothed with the triangular kernel of the second difference.
        let mut a_s = Vec3::zeros();
        let mut wsum = 0.0;
        for k in -(h as i64)..=h as i64 {
            let wk = (h as i64 + 1 - k.abs()) as f64;
            let t = (j as f64 + k as f64) / fo - lag;
            let Some(a) = sample_vec(&imu.accel, rec.imu_rate, t) else {
                continue;
            };
            a_s += a * wk;
            wsum += wk;
        }
        let a_s = S * a_s / wsum;
        let wj = w[j];
        let A = lgekf_core::lie::so3::hat(&alpha)
            + lgekf_core::lie::so3::hat(&wj) * lgekf_core::lie::so3::hat(&wj);
        if wsum == 0.0 || !rec.valid[j - h..=j + h].iter().all(|v| *v) {
            continue;
        }
        let rhs = a_s - rot[j].transpose() * (acc + up * G);
        ata += A.transpose() * A;
        atb += A.transpose() * rhs;
    }
    ata.try_inverse().map(|m| m * atb)
}

/// Unit up vector of the optical world from the aligned accelerometers: the mean of
/// `world_R_segment·S·a` over all samples (the specific force averages to `−g`).
pub fn estimate_up(rec: &Recording, lag: f64, align: &[SensorAlignment]) -> Vec3 {
    let mut sum = Vec3::zeros();
    for (imu, al) in rec.imus.iter().zip(align) {
        for (i, a) in imu.accel.iter().enumerate() {
            let t = i as f64 / rec.imu_rate + lag;
            if let Some(r) = sample_rotation(&rec.world_R_segment[imu.segment], rec.optical_rate, t)
            {
                sum += r * al.segment_R_sensor * a;
            }
        }
    }
    sum.normalize()
}

/// Angle of a rotation (rad).
pub fn angle(r: &Mat3) -> f64 {
    ((r.trace() - 1.0) / 2.0).clamp(-1.0, 1.0).acos()
}

/// The vendor's implied `segment_R_sensor` over the first `window` seconds: the chordal mean
/// of `world_R_segmentᵀ·C·imuworld_R_sensor` (`C` maps the IMU world into the optical world).
pub fn vendor_alignment(
    rec: &Recording,
    imu: usize,
    C: &Mat3,
    lag: f64,
    window: f64,
) -> Option<Mat3> {
    let s = &rec.imus[imu];
    let v = s.vendor.as_ref()?;
    let mut sum = Mat3::zeros();
    for (i, r) in v.iter().enumerate() {
        let t = i as f64 / rec.imu_rate;
        if t > window {
            break;
        }
        if let Some(seg) =
            sample_rotation(&rec.world_R_segment[s.segment], rec.optical_rate, t + lag)
        {
            sum += seg.transpose() * C * r;
        }
    }
    Some(*SO3::from_matrix(&sum).matrix())
}

/// Reads a vendor calibration file (`name,q_ori_1..4` rows) into name → rotation.
pub fn read_calibration(path: &Path) -> Result<Vec<(String, Mat3)>, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    text.lines()
        .skip(1)
        .filter(|l| !l.trim().is_empty())
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            if f.len() != 5 {
                return Err(format!("{}: bad row '{l}'", path.display()));
            }
            let q: Vec<f64> = f[1..]
                .iter()
                .map(|s| s.trim().parse::<f64>().map_err(|e| e.to_string()))
                .collect::<Result<_, _>>()?;
            Ok((
                f[0].to_string(),
                *SO3::from_quaternion_wxyz(&[q[0], q[1], q[2], q[3]]).matrix(),
            ))
        })
        .collect()
}

/// The mean and RMS spread over the frames of `frame_R_worldᵀ·(p − o)`: a point in a moving frame.
fn mean_local(r: &[Mat3], o: &[Vec3], p: &[Vec3]) -> (Vec3, f64) {
    let local: Vec<Vec3> = r
        .iter()
        .zip(o)
        .zip(p)
        .map(|((r, o), p)| r.transpose() * (p - o))
        .collect();
    let n = local.len() as f64;
    let m = local.iter().sum::<Vec3>() / n;
    let sd = (local.iter().map(|l| (l - m).norm_squared()).sum::<f64>() / n).sqrt();
    (m, sd)
}

/// A model with its optical correspondences, ready to run.
#[derive(Clone, Debug)]
pub struct Setup {
    /// The model with IMUs (and markers for the fused run).
    pub model: Arc<Model>,
    /// The same skeleton and IMUs without markers (IMU-only runs).
    pub imu_model: Arc<Model>,
    /// Model link index of every recording segment.
    pub segment_link: Vec<usize>,
    /// Model marker order → optical point index in [`Recording::points`].
    pub marker_point: Vec<usize>,
    /// Segment lengths / offsets for the report: name, vector in the parent frame (m), spread (m).
    pub offsets: Vec<(String, Vec3, f64)>,
    /// Estimated alignment per IMU.
    pub alignment: Vec<SensorAlignment>,
    /// Time alignment.
    pub time: TimeAlignment,
    /// Unit up vector of the optical world.
    pub up: Vec3,
    /// `optical_R_link` per segment: the link frames turned onto the fitted hinge axes (R.6;
    /// identity for the Neura model).
    pub optical_R_link: Vec<Mat3>,
}

impl Setup {
    /// The recording with every segment rotation in its link frame (`world_R_link`).
    pub fn framed(&self, rec: &Recording) -> Recording {
        let mut out = rec.clone();
        for (r, c) in out.world_R_segment.iter_mut().zip(&self.optical_R_link) {
            r.iter_mut().for_each(|m| *m *= c);
        }
        out
    }
}

fn urdf_joint(
    name: &str,
    kind: &str,
    parent: &str,
    child: &str,
    xyz: &Vec3,
    axis: Option<&Vec3>,
) -> String {
    let axis = axis.map_or(String::new(), |a| {
        format!("<axis xyz=\"{} {} {}\"/>", a.x, a.y, a.z)
    });
    format!(
        "<joint name=\"{name}\" type=\"{kind}\"><origin xyz=\"{} {} {}\" rpy=\"0 0 0\"/><parent link=\"{parent}\"/><child link=\"{child}\"/>{axis}</joint>\n",
        xyz.x, xyz.y, xyz.z
    )
}

fn build(
    urdf: &str,
    imus: Vec<ImuSpec>,
    markers: Vec<MarkerSpec>,
) -> Result<(Model, Model), String> {
    let base = Model::from_urdf_str(urdf, &UrdfOptions::default()).map_err(|e| e.to_string())?;
    let imu_only = base
        .clone()
        .with_layout(&SensorLayout {
            markers: vec![],
            imus: imus.clone(),
        })
        .map_err(|e| e.to_string())?;
    let full = base
        .with_layout(&SensorLayout { markers, imus })
        .map_err(|e| e.to_string())?;
    Ok((full, imu_only))
}

fn imu_specs(rec: &Recording, align: &[SensorAlignment], default_pos: &[Vec3]) -> Vec<ImuSpec> {
    rec.imus
        .iter()
        .zip(align)
        .zip(default_pos)
        .map(|((imu, al), p)| {
            let p = al.position.unwrap_or(*p);
            ImuSpec {
                name: imu.name.clone(),
                link: rec.segments[imu.segment].clone(),
                position: [p.x, p.y, p.z],
                rpy: None,
                quaternion_wxyz: Some(SO3::from_matrix(&al.segment_R_sensor).to_quaternion_wxyz()),
            }
        })
        .collect()
}

/// The Neura-sparse lower body: pelvis SE(3) (origin at Vicon's PELV), hips, knees and ankles
/// SO(3) at the Vicon joint centres (offsets = mean over the trial in the parent segment frame),
/// link frames = the Vicon segment frames; markers = the joint centres and toes; the IMUs with
/// the estimated alignment and lever arm. `window` (s): the alignment window. With
/// `knee_hinge` the knees are hinges about the flexion axis fitted in the Vicon thigh and shank
/// frames (R.6, nominal y; the link frames turned onto it).
pub fn neura_model(rec: &Recording, window: f64, knee_hinge: bool) -> Result<Setup, String> {
    if !knee_hinge {
        return neura_model_framed(rec, window, false);
    }
    let knees: Vec<(usize, Vec3)> = (0..rec.joints.len())
        .filter(|&j| rec.joints[j].0.ends_with("knee"))
        .map(|j| (j, Vec3::y()))
        .collect();
    let frames = hinge_frames_for(rec, &knees);
    let mut framed = rec.clone();
    for (r, c) in framed.world_R_segment.iter_mut().zip(&frames) {
        r.iter_mut().for_each(|m| *m *= c);
    }
    let mut setup = neura_model_framed(&framed, window, true)?;
    setup.optical_R_link = frames;
    Ok(setup)
}

fn neura_model_framed(rec: &Recording, window: f64, knee_hinge: bool) -> Result<Setup, String> {
    let time = estimate_lag(rec, 0.5);
    let up = Vec3::z(); // Vicon world: z up (pelvis 0.90–0.98 m above the floor).
    let seg = |n: &str| index_of(&rec.segments, n);
    let r = |n: &str| &rec.world_R_segment[seg(n)];
    let mut offsets = Vec::new();
    let mut origins: Vec<Option<Vec<Vec3>>> = vec![None; rec.segments.len()];
    origins[seg("pelvis")] = Some(rec.point("PELV")?.to_vec());
    let mut urdf = String::from("<robot name=\"neura_lower_body\"><link name=\"world\"/>");
    for s in &rec.segments {
        urdf += &format!("<link name=\"{s}\"/>");
    }
    urdf += "<joint name=\"pelvis\" type=\"floating\"><parent link=\"world\"/><child link=\"pelvis\"/></joint>\n";
    let mut markers = vec![MarkerSpec {
        name: "PELV".into(),
        link: "pelvis".into(),
        position: [0.0; 3],
    }];
    for side in ["l", "r"] {
        let up_s = side.to_uppercase();
        let (hip, knee, ankle, toe) = (
            rec.point(&format!("{up_s}FEP"))?,
            rec.point(&format!("{up_s}FEO"))?,
            rec.point(&format!("{up_s}TIO"))?,
            rec.point(&format!("{up_s}TOE"))?,
        );
        let pel = rec.point("PELV")?;
        let chain = [
            (
                "hip",
                "pelvis".to_string(),
                format!("{side}_thigh"),
                pel,
                hip,
            ),
            (
                "knee",
                format!("{side}_thigh"),
                format!("{side}_shank"),
                hip,
                knee,
            ),
            (
                "ankle",
                format!("{side}_shank"),
                format!("{side}_foot"),
                knee,
                ankle,
            ),
        ];
        for (j, parent, child, o, p) in chain {
            let (m, sd) = mean_local(r(&parent), o, p);
            offsets.push((format!("{side}_{j}"), m, sd));
            let hinge = knee_hinge && j == "knee";
            urdf += &urdf_joint(
                &format!("{side}_{j}"),
                if hinge { "continuous" } else { "spherical" },
                &parent,
                &child,
                &m,
                hinge.then_some(&Vec3::y()),
            );
            origins[seg(&child)] = Some(p.to_vec());
            markers.push(MarkerSpec {
                name: format!(
                    "{up_s}{}",
                    match j {
                        "hip" => "FEP",
                        "knee" => "FEO",
                        _ => "TIO",
                    }
                ),
                link: child.clone(),
                position: [0.0; 3],
            });
        }
        let (m, sd) = mean_local(r(&format!("{side}_foot")), ankle, toe);
        offsets.push((format!("{side}_toe"), m, sd));
        markers.push(MarkerSpec {
            name: format!("{up_s}TOE"),
            link: format!("{side}_foot"),
            position: [m.x, m.y, m.z],
        });
    }
    urdf += "</robot>";
    let alignment = estimate_alignment(rec, time.lag, window, Some(up), &origins);
    let zero = vec![Vec3::zeros(); rec.imus.len()];
    let imus = imu_specs(rec, &alignment, &zero);
    finish(rec, &urdf, imus, markers, offsets, alignment, time, up)
}

#[allow(clippy::too_many_arguments)]
fn finish(
    rec: &Recording,
    urdf: &str,
    imus: Vec<ImuSpec>,
    markers: Vec<MarkerSpec>,
    offsets: Vec<(String, Vec3, f64)>,
    alignment: Vec<SensorAlignment>,
    time: TimeAlignment,
    up: Vec3,
) -> Result<Setup, String> {
    let marker_point = markers
        .iter()
        .map(|m| {
            rec.points
                .iter()
                .position(|(n, _)| *n == m.name)
                .ok_or_else(|| format!("no optical point for marker '{}'", m.name))
        })
        .collect::<Result<_, _>>()?;
    let (full, imu_only) = build(urdf, imus, markers)?;
    let segment_link = rec
        .segments
        .iter()
        .map(|s| full.link_index(s).ok_or_else(|| format!("no link '{s}'")))
        .collect::<Result<_, _>>()?;
    Ok(Setup {
        model: Arc::new(full),
        imu_model: Arc::new(imu_only),
        segment_link,
        marker_point,
        offsets,
        alignment,
        time,
        up,
        optical_R_link: vec![Mat3::identity(); rec.segments.len()],
    })
}

/// The RING chain of `arm.xml` (`chain`): seg1 floating, seg2 spherical, hinges about the
/// axes the XML names, placed at the XML positions; IMUs at the XML positions with the
/// estimated rotation; the four markers of every segment at their mean position in the segment
/// frame. Segment origins: the reference marker of `<omc>` moved by its `pos` (body frame).
pub fn ring_model(rec: &Recording, chain: &[XmlBody], window: f64) -> Result<Setup, String> {
    let frames = hinge_frames(rec, chain);
    let mut framed = rec.clone();
    for (r, c) in framed.world_R_segment.iter_mut().zip(&frames) {
        r.iter_mut().for_each(|m| *m *= c);
    }
    let mut setup = ring_model_framed(&framed, chain, window)?;
    setup.optical_R_link = frames;
    Ok(setup)
}

/// Per segment, `optical_R_link` turning the XML hinge axes onto the axes fitted in the optical
/// frames (R.6; Wahba over the hinges that touch the segment, identity without one).
pub fn hinge_frames(rec: &Recording, chain: &[XmlBody]) -> Vec<Mat3> {
    let hinges: Vec<(usize, Vec3)> = (0..rec.joints.len())
        .filter_map(|j| {
            let name = &rec.joints[j].0;
            match chain
                .iter()
                .find(|b| b.name == *name)
                .map(|b| b.joint.as_str())
            {
                Some("rx") => Some((j, Vec3::x())),
                Some("ry") => Some((j, Vec3::y())),
                Some("rz") => Some((j, Vec3::z())),
                _ => None,
            }
        })
        .collect();
    hinge_frames_for(rec, &hinges)
}

/// [`hinge_frames`] for the hinges `(index in Recording::joints, nominal axis)`.
pub fn hinge_frames_for(rec: &Recording, hinges: &[(usize, Vec3)]) -> Vec<Mat3> {
    let mut pairs: Vec<Vec<(Vec3, Vec3)>> = vec![Vec::new(); rec.segments.len()];
    for (j, axis) in hinges {
        let (_, p, c) = &rec.joints[*j];
        let (ap, ac) = fit_hinge_axis(rec, *p, *c, axis);
        pairs[*p].push((*axis, ap));
        pairs[*c].push((*axis, ac));
    }
    pairs
        .iter()
        .map(|v| match v.as_slice() {
            [] => Mat3::identity(),
            [(n, f)] => rotation_between(n, f),
            _ => {
                *SO3::from_matrix(&v.iter().map(|(n, f)| f * n.transpose()).sum::<Mat3>()).matrix()
            }
        })
        .collect()
}

fn ring_model_framed(rec: &Recording, chain: &[XmlBody], window: f64) -> Result<Setup, String> {
    let time = estimate_lag(rec, 1.0);
    // Up: gyro-only alignment first, then the mean specific force (estimate_up).
    let gyro_only = estimate_alignment(rec, time.lag, window, None, &[]);
    let up = estimate_up(rec, time.lag, &gyro_only);
    let alignment = estimate_alignment(rec, time.lag, window, Some(up), &[]);
    let mut urdf = String::from("<robot name=\"ring_chain\"><link name=\"world\"/>");
    let segs: Vec<&XmlBody> = chain.iter().filter(|b| b.joint != "frozen").collect();
    for b in &segs {
        urdf += &format!("<link name=\"{}\"/>", b.name);
    }
    // Segment origins per the XML `<omc>`: the reference marker moved by `pos` (body frame).
    let mut origins = Vec::new();
    for (si, b) in segs.iter().enumerate() {
        let (_, m_ref, pos) = b
            .omc
            .clone()
            .ok_or_else(|| format!("body '{}' has no <omc>", b.name))?;
        let reference = rec.point(&format!("{}_marker{m_ref}", b.name))?;
        let rot = &rec.world_R_segment[si];
        origins.push(
            rot.iter()
                .zip(reference)
                .map(|(r, p)| p + r * pos)
                .collect::<Vec<Vec3>>(),
        );
    }
    // Joint centres (R.5): o_p + R_p·c_p = o_c + R_c·c_c over the valid frames, a ridge of
    // 1e-3 per frame towards the XML placement (c_p = pos, c_c = 0) fixes a hinge's free axis.
    let seg_of = |i: usize| segs.iter().position(|b| std::ptr::eq(*b, &chain[i]));
    let mut shift = vec![Vec3::zeros(); segs.len()];
    let mut joint_pos = vec![Vec3::zeros(); segs.len()];
    for (ci, b) in segs.iter().enumerate() {
        let Some(pi) = b.parent.and_then(seg_of) else {
            continue;
        };
        let (mut ata, mut atb) = (
            nalgebra::Matrix6::<f64>::zeros(),
            nalgebra::Vector6::<f64>::zeros(),
        );
        let mut n = 0.0;
        for j in (0..rec.optical_frames()).filter(|&j| rec.valid[j]) {
            let (rp, rc) = (rec.world_R_segment[pi][j], rec.world_R_segment[ci][j]);
            let mut a = nalgebra::Matrix3x6::<f64>::zeros();
            a.fixed_view_mut::<3, 3>(0, 0).copy_from(&rp);
            a.fixed_view_mut::<3, 3>(0, 3).copy_from(&(-rc));
            let y = origins[ci][j] - origins[pi][j];
            ata += a.transpose() * a;
            atb += a.transpose() * y;
            n += 1.0;
        }
        let lambda = 1e-3 * n;
        let prior = nalgebra::Vector6::new(b.pos.x, b.pos.y, b.pos.z, 0.0, 0.0, 0.0);
        ata += nalgebra::Matrix6::identity() * lambda;
        atb += prior * lambda;
        let x = ata
            .try_inverse()
            .ok_or("joint centre: singular normal equations")?
            * atb;
        joint_pos[ci] = Vec3::new(x[0], x[1], x[2]);
        shift[ci] = Vec3::new(x[3], x[4], x[5]);
    }
    let mut markers = Vec::new();
    let mut offsets = Vec::new();
    for (si, b) in segs.iter().enumerate() {
        let parent = b
            .parent
            .map_or("world".to_string(), |p| chain[p].name.clone());
        let (kind, axis) = match b.joint.as_str() {
            "free" => ("floating", None),
            "spherical" => ("spherical", None),
            "rx" => ("continuous", Some(Vec3::x())),
            "ry" => ("continuous", Some(Vec3::y())),
            _ => ("continuous", Some(Vec3::z())),
        };
        let place = match b.parent.and_then(seg_of) {
            Some(pi) => joint_pos[si] - shift[pi],
            None => Vec3::zeros(),
        };
        if b.parent.is_some() {
            offsets.push((
                format!("{} joint (XML {:.3?})", b.name, b.pos.as_slice()),
                place,
                0.0,
            ));
        }
        urdf += &urdf_joint(&b.name, kind, &parent, &b.name, &place, axis.as_ref());
        let rot = &rec.world_R_segment[si];
        let origin: Vec<Vec3> = rot
            .iter()
            .zip(&origins[si])
            .map(|(r, o)| o + r * shift[si])
            .collect();
        for k in 1..=4 {
            let name = format!("{}_marker{k}", b.name);
            let (m, sd) = mean_local(rot, &origin, rec.point(&name)?);
            offsets.push((name.clone(), m, sd));
            markers.push(MarkerSpec {
                name,
                link: b.name.clone(),
                position: [m.x, m.y, m.z],
            });
        }
    }
    urdf += "</robot>";
    let shift_of = |b: &XmlBody| {
        b.parent
            .and_then(seg_of)
            .map_or(Vec3::zeros(), |s| shift[s])
    };
    let pos: Vec<Vec3> = chain
        .iter()
        .filter(|b| b.joint == "frozen")
        .map(|b| b.pos - shift_of(b))
        .collect();
    let imus = imu_specs(rec, &alignment, &pos);
    finish(rec, &urdf, imus, markers, offsets, alignment, time, up)
}

/// Per-segment and per-joint errors of one run (degrees).
#[derive(Clone, Debug, Default)]
pub struct Metrics {
    /// Joint name and RMS of the angle of `(parent_R_child)_estᵀ·(parent_R_child)_optical`.
    pub joints: Vec<(String, f64)>,
    /// Segment name and RMS of the angle of `R_estᵀ·Rz(ψ)ᵀ·R_optical` with one heading ψ for the
    /// whole run and all segments.
    pub segments: Vec<(String, f64)>,
    /// The heading ψ of the alignment (deg).
    pub heading: f64,
    /// Segment name and RMS tilt error (angle between the estimated and optical up in the
    /// segment frame).
    pub tilt: Vec<(String, f64)>,
    /// Number of optical frames compared.
    pub frames: usize,
}

impl Metrics {
    /// RMS over the joints of their RMS.
    pub fn joint_rms(&self) -> f64 {
        rms(self.joints.iter().map(|j| j.1))
    }
    /// Largest joint RMS.
    pub fn joint_max(&self) -> f64 {
        self.joints.iter().map(|j| j.1).fold(0.0, f64::max)
    }
    /// Largest segment RMS.
    pub fn segment_max(&self) -> f64 {
        self.segments.iter().map(|j| j.1).fold(0.0, f64::max)
    }
}

fn rms(v: impl Iterator<Item = f64>) -> f64 {
    let (mut s, mut n) = (0.0, 0.0_f64);
    for x in v {
        s += x * x;
        n += 1.0;
    }
    (s / n.max(1.0)).sqrt()
}

/// How to run the filter on a recording.
#[derive(Clone, Debug)]
pub struct RunOptions {
    /// Filter settings (gravity is set from [`Setup::up`]).
    pub config: FilterConfig,
    /// Fuse the optical points as markers.
    pub markers: bool,
    /// Subtract the estimated gyro bias (no bias state in the filter yet).
    pub subtract_bias: bool,
}

impl RunOptions {
    /// The settings of the tables: gyro σ 0.05 rad/s and accelerometer σ 1 m/s² (sensor noise
    /// plus soft tissue and lever-arm error), marker σ 5 mm, initial σ 0.05 rad/m, 0.5 rad/s,
    /// 5 rad/s²; no noise adaptation (IMU-only it has no marker innovations to adapt on).
    pub fn new(markers: bool) -> RunOptions {
        RunOptions {
            config: FilterConfig {
                gyro_std: 0.05,
                accel_std: 1.0,
                marker_std: 0.005,
                initial_position_std: 0.05,
                initial_velocity_std: 0.5,
                initial_acceleration_std: 5.0,
                adapt_noise: false,
                ..FilterConfig::default()
            },
            markers,
            subtract_bias: true,
        }
    }
}

/// The state of optical frame `j` as the filter's configuration and velocities.
fn optical_state(
    rec: &Recording,
    setup: &Setup,
    j: usize,
) -> Result<(Vec<Element>, Vec<f64>), String> {
    let model = &setup.imu_model;
    let mut q = Vec::new();
    let mut omega = vec![0.0; model.dof];
    let fo = rec.optical_rate;
    let j1 = (j + 1).min(rec.optical_frames() - 1);
    for joint in &model.joints {
        let child = rec
            .segments
            .iter()
            .position(|s| model.links[joint.child].name == *s)
            .ok_or("a link without a segment")?;
        let parent = rec
            .segments
            .iter()
            .position(|s| model.links[joint.parent].name == *s);
        let rel = |k: usize| match parent {
            Some(p) => rec.world_R_segment[p][k].transpose() * rec.world_R_segment[child][k],
            None => rec.world_R_segment[child][k],
        };
        let (r0, r1) = (rel(j), rel(j1));
        let w = SO3::from_matrix(&r1).rminus(&SO3::from_matrix(&r0)) * fo;
        let o = joint.offset;
        match &joint.kind {
            lgekf_core::model::JointKind::Floating => {
                // The root's origin: the optical point that the root's markers put at zero.
                let p = root_origin(rec, setup)?;
                let v = r0.transpose() * (p[j1] - p[j]) * fo;
                q.push(Element::SE3(SE3::new(SO3::from_matrix(&r0), p[j])));
                omega[o..o + 3].copy_from_slice(v.as_slice());
                omega[o + 3..o + 6].copy_from_slice(w.as_slice());
            }
            lgekf_core::model::JointKind::Spherical => {
                q.push(Element::SO3(SO3::from_matrix(&r0)));
                omega[o..o + 3].copy_from_slice(w.as_slice());
            }
            lgekf_core::model::JointKind::Revolute { axis } => {
                let th = SO3::from_matrix(&r0).log().dot(axis);
                q.push(Element::SO2(SO2::exp(th)));
                omega[o] = w.dot(axis);
            }
            _ => return Err(format!("joint '{}': unsupported kind", joint.name)),
        }
    }
    Ok((q, omega))
}

/// Trajectory of the root link's origin: the first marker of the full model at the root's
/// origin, or the root's markers moved by their offsets.
fn root_origin(rec: &Recording, setup: &Setup) -> Result<Vec<Vec3>, String> {
    let model = &setup.model;
    let root_link = model.joints[0].child;
    let seg = rec
        .segments
        .iter()
        .position(|s| model.links[root_link].name == *s)
        .ok_or("no root segment")?;
    let (mi, m) = model
        .markers
        .iter()
        .enumerate()
        .find(|(_, m)| m.link == root_link)
        .ok_or("no marker on the root")?;
    let p = &rec.points[setup.marker_point[mi]].1;
    Ok(rec.world_R_segment[seg]
        .iter()
        .zip(p)
        .map(|(r, p)| p - r * m.position)
        .collect())
}

/// Runs the filter over the recording; metrics at every optical frame inside the IMU stream.
pub fn run(rec: &Recording, setup: &Setup, opts: &RunOptions) -> Result<Metrics, String> {
    let model = if opts.markers {
        setup.model.clone()
    } else {
        setup.imu_model.clone()
    };
    let mut config = opts.config.clone();
    config.gravity = -setup.up * G;
    let mut f = Filter::new(model.clone(), config).map_err(|e| e.to_string())?;
    let lag = setup.time.lag;
    // Optical frame j is at IMU time j/fo − lag; start at the first optical frame ≥ IMU time 0.
    let fo = rec.optical_rate;
    let j0 = (lag * fo).ceil().max(0.0) as usize;
    let t0 = j0 as f64 / fo - lag;
    let framed = setup.framed(rec);
    let (q0, w0) = optical_state(&framed, setup, j0)?;
    f.set_state(&q0, &w0, &vec![0.0; model.dof], None)
        .map_err(|e| e.to_string())?;
    let mut data = Data::new(&model);
    let k = rec.imus.len();
    let (mut gyro, mut accel) = (vec![0.0; 3 * k], vec![0.0; 3 * k]);
    let mut z = vec![0.0; 3 * model.markers.len()];
    let (mut est, mut opt) = (Vec::new(), Vec::new());
    let mut t = t0;
    let mut i = (t0 * rec.imu_rate).ceil() as usize;
    let mut j = j0 + 1;
    let n_imu = rec.imu_samples();
    let n_opt = rec.optical_frames();
    while i < n_imu && j < n_opt {
        let (ti, tj) = (i as f64 / rec.imu_rate, j as f64 / fo - lag);
        let next = ti.min(tj);
        if next > t {
            f.predict(next - t).map_err(|e| e.to_string())?;
            t = next;
        }
        if ti <= tj {
            for (s, (imu, al)) in rec.imus.iter().zip(&setup.alignment).enumerate() {
                let b = if opts.subtract_bias {
                    al.gyro_bias
                } else {
                    Vec3::zeros()
                };
                gyro[3 * s..3 * s + 3].copy_from_slice((imu.gyro[i] - b).as_slice());
                accel[3 * s..3 * s + 3].copy_from_slice(imu.accel[i].as_slice());
            }
            f.update_imu(&gyro, &accel)
                .map_err(|e| format!("IMU sample {i}: {e}"))?;
            i += 1;
        } else {
            if opts.markers {
                for (m, &p) in setup.marker_point.iter().enumerate() {
                    z[3 * m..3 * m + 3].copy_from_slice(rec.points[p].1[j].as_slice());
                }
                f.update_markers(&z)
                    .map_err(|e| format!("optical frame {j}: {e}"))?;
            }
            if !rec.valid[j] {
                j += 1;
                continue;
            }
            forward_kinematics(&model, &mut data, f.configuration());
            est.push(
                setup
                    .segment_link
                    .iter()
                    .zip(&setup.optical_R_link)
                    .map(|(&l, c)| data.world_R_link[l] * c.transpose())
                    .collect::<Vec<_>>(),
            );
            opt.push(rec.world_R_segment.iter().map(|r| r[j]).collect::<Vec<_>>());
            j += 1;
        }
    }
    Ok(metrics(rec, setup.up, &est, &opt))
}

/// Metrics of estimated vs optical segment rotations ([`Metrics`]).
pub fn metrics(rec: &Recording, up: Vec3, est: &[Vec<Mat3>], opt: &[Vec<Mat3>]) -> Metrics {
    let ns = rec.segments.len();
    let joints = rec
        .joints
        .iter()
        .map(|(name, p, c)| {
            let e = rms(est.iter().zip(opt).map(|(e, o)| {
                let re = e[*p].transpose() * e[*c];
                let ro = o[*p].transpose() * o[*c];
                angle(&(re.transpose() * ro)).to_degrees()
            }));
            (name.clone(), e)
        })
        .collect();
    // One heading ψ about `up`: maximise Σ tr(R_o R_eᵀ Rψᵀ)… θ = atan2(tr(K N), −tr(K² N)),
    // N = Σ R_e R_oᵀ, Rψ = I + sinψ K + (1 − cosψ) K² (Rodrigues).
    let K = lgekf_core::lie::so3::hat(&up);
    let mut N = Mat3::zeros();
    for (e, o) in est.iter().zip(opt) {
        for s in 0..ns {
            N += e[s] * o[s].transpose();
        }
    }
    let psi = (K * N).trace().atan2(-(K * K * N).trace());
    let Rpsi = Mat3::identity() + K * psi.sin() + K * K * (1.0 - psi.cos());
    let segments = (0..ns)
        .map(|s| {
            let e = rms(est
                .iter()
                .zip(opt)
                .map(|(e, o)| angle(&((Rpsi * e[s]).transpose() * o[s])).to_degrees()));
            (rec.segments[s].clone(), e)
        })
        .collect();
    let tilt = (0..ns)
        .map(|s| {
            let e = rms(est.iter().zip(opt).map(|(e, o)| {
                (e[s].transpose() * up)
                    .angle(&(o[s].transpose() * up))
                    .to_degrees()
            }));
            (rec.segments[s].clone(), e)
        })
        .collect();
    Metrics {
        joints,
        segments,
        heading: psi.to_degrees(),
        tilt,
        frames: est.len(),
    }
}

/// The floor of a hinge model on the optical truth: RMS (deg) over the valid frames of the angle
/// between `parent_R_child` and its nearest rotation about `axis` (the part a hinge cannot
/// follow: marker noise plus the misalignment of the optical frames with the real axis).
pub fn hinge_floor(rec: &Recording, parent: usize, child: usize, axis: &Vec3) -> f64 {
    rms((0..rec.optical_frames())
        .filter(|&j| rec.valid[j])
        .map(|j| {
            let rel = rec.world_R_segment[parent][j].transpose() * rec.world_R_segment[child][j];
            // Nearest rotation about the axis: θ = atan2(tr(K·Rᵀ)…) as in the heading fit.
            let K = lgekf_core::lie::so3::hat(axis);
            let th = (K * rel.transpose())
                .trace()
                .atan2(-(K * K * rel.transpose()).trace());
            let h = Mat3::identity() + K * th.sin() + K * K * (1.0 - th.cos());
            angle(&(h.transpose() * rel)).to_degrees()
        }))
}

/// How far the vendor's sensor orientation moves on its optical segment: the RMS angle (deg)
/// of `world_R_segment(t)ᵀ·imuworld_R_sensor(t)` about its chordal mean over the whole trial
/// (independent of the constant map between the two worlds). The floor of any constant
/// sensor-to-segment rotation against this optical truth: soft tissue, optical segment-frame
/// noise and the vendor fusion's own error together.
pub fn vendor_spread(rec: &Recording, imu: usize, lag: f64) -> Option<f64> {
    let s = &rec.imus[imu];
    let v = s.vendor.as_ref()?;
    let rel: Vec<Mat3> = v
        .iter()
        .enumerate()
        .filter_map(|(i, r)| {
            let t = i as f64 / rec.imu_rate + lag;
            let j = (t * rec.optical_rate).round();
            if j < 0.0 || j as usize >= rec.optical_frames() || !rec.valid[j as usize] {
                return None;
            }
            let seg = sample_rotation(&rec.world_R_segment[s.segment], rec.optical_rate, t)?;
            Some(seg.transpose() * r)
        })
        .collect();
    let mean = *SO3::from_matrix(&rel.iter().sum::<Mat3>()).matrix();
    Some(rms(rel
        .iter()
        .map(|r| angle(&(mean.transpose() * r)).to_degrees())))
}

/// Rotation taking `from` to `to` (unit vectors), about their common normal.
pub fn rotation_between(from: &Vec3, to: &Vec3) -> Mat3 {
    let c = from.cross(to);
    let (s, d) = (c.norm(), from.dot(to));
    if s < 1e-12 {
        return Mat3::identity();
    }
    *SO3::from_axis_angle(&(c / s), s.atan2(d)).matrix()
}

/// The hinge axis seen from both optical frames (R.6): unit `a_p` (parent frame) and `a_c`
/// (child frame) with `parent_R_child·a_c = a_p` in the least-squares sense, by alternating
/// means from `nominal`; returns `(a_p, a_c)`.
pub fn fit_hinge_axis(
    rec: &Recording,
    parent: usize,
    child: usize,
    nominal: &Vec3,
) -> (Vec3, Vec3) {
    let rel: Vec<Mat3> = (0..rec.optical_frames())
        .filter(|&j| rec.valid[j])
        .map(|j| rec.world_R_segment[parent][j].transpose() * rec.world_R_segment[child][j])
        .collect();
    let (mut ap, mut ac) = (*nominal, *nominal);
    for _ in 0..50 {
        ap = rel.iter().map(|r| r * ac).sum::<Vec3>().normalize();
        ac = rel
            .iter()
            .map(|r| r.transpose() * ap)
            .sum::<Vec3>()
            .normalize();
    }
    (ap, ac)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn table_reads_comments_header_and_empty_cells_and_names_a_bad_line() {
        let t = Table::parse("// fs=100 nSamples=2\n# x\na,b\n1,2\n3,\n").unwrap();
        assert_eq!(t.rate(), Some(100.0));
        assert_eq!(t.column("a").unwrap(), vec![1.0, 3.0]);
        assert!(t.column("b").unwrap()[1].is_nan());
        assert!(Table::parse("a,b\n1\n").unwrap_err().contains("line 2"));
        assert!(Table::parse("a,b\n1,x\n").unwrap_err().contains("line 2"));
        assert!(t.column("c").is_err());
    }

    #[test]
    fn x_xy_reader_keeps_the_tree_and_refuses_unknown_joints() {
        let xml = r#"<x_xy><worldbody><body name="a" joint="free"><omc name="a" pos_marker="2" pos="0 0 -.02"/>
            <body name="i" joint="frozen" pos="0.1 0 0.03"/><body name="b" joint="ry" pos="0.2 0 0"/></body></worldbody></x_xy>"#;
        let b = read_x_xy(xml).unwrap();
        assert_eq!(b.len(), 3);
        assert_eq!(
            (b[1].parent, b[2].parent, b[2].joint.as_str()),
            (Some(0), Some(0), "ry")
        );
        assert_eq!(b[0].omc.as_ref().unwrap().1, 2);
        assert!(read_x_xy(&xml.replace("\"ry\"", "\"px\""))
            .unwrap_err()
            .contains("px"));
        assert!(read_x_xy(&xml.replace("0.2 0 0", "0.2 0")).is_err());
    }

    /// One segment turning about a varying axis after a 1 s rest; the IMU rotated by `S` with
    /// a constant gyro bias, the optical clock 40 ms ahead.
    fn synthetic(S: &Mat3, bias: Vec3, lag: f64) -> Recording {
        let rate = 100.0;
        let n = 1000;
        let w = |t: f64| {
            if t < 1.0 {
                Vec3::zeros()
            } else {
                Vec3::new(
                    (1.3 * t).sin(),
                    (0.7 * t).cos() - 0.5,
                    0.8 * (2.1 * t).sin(),
                ) * 2.0
            }
        };
        // Orientation by integrating the body rate finely; optical frame j at IMU time j/rate − lag.
        let orient = |t_end: f64| {
            let mut r = SO3::identity();
            let steps = (t_end.max(0.0) * 2000.0) as usize;
            for k in 0..steps {
                r = r.rplus(&(w((k as f64 + 0.5) / 2000.0) / 2000.0));
            }
            *r.matrix()
        };
        let world: Vec<Mat3> = (0..n).map(|j| orient(j as f64 / rate - lag)).collect();
        let gyro = (0..n)
            .map(|i| S.transpose() * w(i as f64 / rate) + bias)
            .collect();
        let accel = (0..n)
            .map(|i| S.transpose() * orient(i as f64 / rate).transpose() * Vec3::z() * G)
            .collect();
        Recording {
            name: "synthetic".into(),
            imu_rate: rate,
            imus: vec![ImuSignal {
                name: "imu".into(),
                segment: 0,
                gyro,
                accel,
                vendor: None,
            }],
            optical_rate: rate,
            segments: vec!["body".into()],
            world_R_segment: vec![world],
            points: vec![],
            joints: vec![],
            valid: vec![true; n],
        }
    }

    #[test]
    fn lag_rotation_and_bias_are_recovered_on_a_synthetic_recording() {
        let S = *SO3::from_rpy(0.4, -1.1, 2.5).matrix();
        let bias = Vec3::new(0.01, -0.02, 0.005);
        let rec = synthetic(&S, bias, 0.04);
        let time = estimate_lag(&rec, 0.2);
        // Within one sample (measured 45 ms: the rest-to-motion step and the bias skew the magnitudes).
        assert!((time.lag - 0.04).abs() <= 0.0076, "{time:?}");
        let a = &estimate_alignment(&rec, time.lag, 10.0, Some(Vec3::z()), &[])[0];
        assert!((a.gyro_bias - bias).norm() < 1e-9, "{:?}", a.gyro_bias);
        let err = angle(&(a.segment_R_sensor.transpose() * S)).to_degrees();
        assert!(err < 0.3, "alignment error {err}°");
        assert!(a.gyro_rms < 0.02 * a.rate_rms, "{a:?}");
    }

    #[test]
    fn gaps_are_filled_along_the_geodesic() {
        let r = |a: f64| *SO3::from_axis_angle(&Vec3::z(), a).matrix();
        let mut s = vec![
            r(0.0),
            Mat3::from_element(f64::NAN),
            r(0.4),
            Mat3::from_element(f64::NAN),
        ];
        assert_eq!(fill_gaps(&mut s), vec![true, false, true, false]);
        assert!((s[1] - r(0.2)).norm() < 1e-12 && (s[3] - r(0.4)).norm() < 1e-12);
    }
}
