//! `lgekf demo`: the built-in model through shoulder and pelvis gimbal lock, LG-EKF against the
//! Euler-angle EKF on the same markers from the same start.
//!
//! The synthetic motion (8 s; `--duration` cuts it) is smooth (quintic ramps and sines) and
//! built from rotations about the parent's axes, so the truth is exact on the group:
//! - 0.3–1.1 s both shoulders flex to 90° (arms forward: the middle XYZ angle reaches −90°, the
//!   Euler form's gimbal lock); 1.1–3.1 s the arms trace a figure-eight around the forward
//!   direction (±40° about the vertical, ±20° up and down), which crosses the lock at full speed
//!   with its angular velocity along the one direction the locked Euler chain cannot represent
//!   (the paper's §IV.A and §V.B situation); 3.1–3.9 s back down;
//! - 3.6–4.4 s the pelvis pitches 90° forward (the body horizontal, a dive: base lock); 4.4–6.4 s
//!   it turns ±60° about the vertical and rocks ±15° while horizontal, crossing the lock the same
//!   way; 6.4–7.2 s it comes back up, while the arms abduct;
//! - throughout: walking-like hips, knees and ankles, elbow and wrist flexion, lumbar and neck
//!   twists, base translation.
//!
//! Markers: the CMU 41-marker set, N(0, σ²) noise per coordinate (σ = `--noise-mm`, 1 mm). Both
//! filters use the default configuration with `marker_std` = the noise. The LG-EKF initialises
//! from the first frame ([`Filter::initialize_from_markers`]); the Euler EKF gets the same pose
//! (converted to Euler angles), zero velocity and the same covariance. Reported per 3-dof joint:
//! `D_F = ‖I − R_eᵀR_gt‖_F` (eq. 33) over all frames and inside the lock windows (middle XYZ angle
//! within 9° of ±90°), marker MAE against the measured markers, and the time per frame of
//! predict + marker update.

use std::sync::Arc;
use std::time::Instant;

use lgekf_core::analysis::{frobenius_rotation_error, marker_mae_mm};
use lgekf_core::filter::{Filter, FilterConfig};
use lgekf_core::kinematics::{forward_kinematics, marker_positions, Data};
use lgekf_core::lie::{Element, Mat3, Vec3, SE3, SO2, SO3};
use lgekf_core::model::{builtin, EulerOrder, EulerSpec, JointKind, Model};
use lgekf_io::bvh::{BvhOptions, BvhWriter};
use rand::rngs::StdRng;
use rand::SeedableRng;
use rand_distr::{Distribution, Normal};

use super::plot::{self, Panel, Series};
use super::stats::{fmt, max, mean, rms, table};
use super::{create_dir, CliResult, DemoArgs};

/// Quintic 0 → 1 on [t0, t1] (zero end velocity and acceleration).
fn ramp(t: f64, t0: f64, t1: f64) -> f64 {
    let s = ((t - t0) / (t1 - t0)).clamp(0.0, 1.0);
    s * s * s * (10.0 - 15.0 * s + 6.0 * s * s)
}

fn rot(axis: Vec3, angle: f64) -> SO3 {
    SO3::from_axis_angle(&axis, angle)
}

fn hinge(angle: f64) -> Element {
    Element::SO2(SO2::exp(angle))
}

/// The synthetic motion of the built-in model at time `t` (see the module docs).
pub fn motion(m: &Model, t: f64) -> Vec<Element> {
    let d = f64::to_radians;
    let (x, y, z) = (Vec3::x(), Vec3::y(), Vec3::z());
    let w = |period: f64| 2.0 * std::f64::consts::PI * t / period;
    let mut q = m.zero_configuration();
    let mut set = |name: &str, e: Element| {
        if let Some(j) = m.joint_index(name) {
            q[j] = e;
        }
    };
    // Base: pitch forward to the lock, then a figure-eight about it (turn ±60° about the
    // vertical, rock ±15°) that crosses the lock at full speed, then back up.
    let pi = std::f64::consts::PI;
    let eight = |t0: f64, t1: f64, edge: f64| {
        // Envelope (smooth start and end) and phase of one figure-eight over [t0, t1].
        let env = ramp(t, t0, t0 + edge) - ramp(t, t1 - edge, t1);
        let ph = 2.0 * pi * ((t - t0) / (t1 - t0)).clamp(0.0, 1.0);
        (env * ph.sin(), env * (2.0 * ph).sin())
    };
    let (b1, b2) = eight(4.4, 6.4, 0.3);
    let pitch = d(90.0) * (ramp(t, 3.6, 4.4) - ramp(t, 6.4, 7.2)) + d(15.0) * b2;
    let turn = d(60.0) * b1;
    let base_r = rot(z, turn).compose(&rot(y, pitch));
    let base_p = Vec3::new(
        0.4 * w(8.0).sin(),
        0.1 * w(4.0).sin(),
        1.0 + 0.03 * w(2.0).sin(),
    );
    set("pelvis", Element::SE3(SE3::new(base_r, base_p)));
    // Shoulders: flex to the lock (arms forward), a figure-eight around it, back down; abduct
    // during the base phase.
    let (s1, s2) = eight(1.1, 3.1, 0.3);
    let flex = -d(90.0) * (ramp(t, 0.3, 1.1) - ramp(t, 3.1, 3.9)) + d(20.0) * s2;
    let swing = d(40.0) * s1;
    let abduct = d(30.0) * (ramp(t, 4.0, 5.0) - ramp(t, 6.0, 7.0));
    for (side, s) in [("l", 1.0), ("r", -1.0)] {
        let r = rot(z, s * swing)
            .compose(&rot(y, flex))
            .compose(&rot(x, s * abduct));
        set(&format!("shoulder_{side}"), Element::SO3(r));
        let elbow = d(70.0) * (ramp(t, 0.6, 1.4) - ramp(t, 3.1, 3.9))
            + d(20.0) * (1.0 - (w(2.0) + s).cos()) / 2.0;
        set(&format!("elbow_{side}"), hinge(elbow));
        set(
            &format!("wrist_{side}"),
            hinge(d(20.0) * (w(1.5) + s).sin()),
        );
    }
    // Legs: walking-like, left and right half a cycle apart.
    for (side, phase) in [("l", 0.0), ("r", std::f64::consts::PI)] {
        let s = if side == "l" { 1.0 } else { -1.0 };
        let hip = rot(y, -d(25.0) * (w(2.0) + phase).sin())
            .compose(&rot(x, s * d(8.0) * (1.0 - w(4.0).cos()) / 2.0))
            .compose(&rot(z, s * d(10.0) * w(3.0).sin()));
        set(&format!("hip_{side}"), Element::SO3(hip));
        let knee = d(45.0) * (1.0 - (w(2.0) + phase).cos()) / 2.0;
        set(&format!("knee_{side}"), hinge(knee));
        set(
            &format!("ankle_{side}"),
            hinge(d(12.0) * (w(2.0) + phase + 1.0).sin()),
        );
    }
    let lumbar = rot(z, d(15.0) * w(3.0).sin())
        .compose(&rot(y, d(10.0) * w(4.0).sin()))
        .compose(&rot(x, d(5.0) * w(5.0).sin()));
    set("lumbar", Element::SO3(lumbar));
    let neck = rot(z, d(25.0) * w(2.5).sin()).compose(&rot(y, d(15.0) * w(3.5).sin()));
    set("neck", Element::SO3(neck));
    q
}

/// Motion rotation of every joint (Lie form), identity for non-rotating ones.
fn rotations_of(m: &Model, q: &[Element]) -> Vec<Mat3> {
    m.joints
        .iter()
        .zip(q)
        .map(|(j, e)| match (&j.kind, e) {
            (JointKind::Spherical, Element::SO3(r)) => *r.matrix(),
            (JointKind::Floating, Element::SE3(x)) => *x.rotation(),
            (JointKind::Revolute { axis }, Element::SO2(r)) => *rot(*axis, r.angle()).matrix(),
            _ => Mat3::identity(),
        })
        .collect()
}

/// What one filter did over the run.
struct Run {
    name: &'static str,
    /// Per 3-dof joint, per frame: D_F (NaN after a failure).
    df: Vec<Vec<f64>>,
    /// Per frame: marker MAE (mm) against the measured markers.
    mae: Vec<f64>,
    /// Mean time of predict + update per frame (µs).
    us_per_frame: f64,
    /// Frame at which a filter call failed, if one did.
    failed_at: Option<(usize, String)>,
    /// Estimated configurations (the model's own form).
    estimates: Vec<Vec<Element>>,
}

fn run_filter(
    name: &'static str,
    mut f: Filter,
    z: &[Vec<f64>],
    truth_rot: &[Vec<Mat3>],
    ball_joints: &[usize],
    dt: f64,
) -> Run {
    let n = z.len();
    let nl = f.model().lie_joint_names.len();
    let mut rots = vec![Mat3::identity(); nl];
    let mut est = vec![0.0; z[0].len()];
    let mut df = vec![vec![f64::NAN; n]; ball_joints.len()];
    let mut mae = vec![f64::NAN; n];
    let mut estimates = Vec::with_capacity(n);
    let mut elapsed = 0.0;
    let mut failed_at = None;
    let mut record = |f: &mut Filter, k: usize, df: &mut Vec<Vec<f64>>, mae: &mut Vec<f64>| {
        if f.joint_rotations(&mut rots).is_ok() {
            for (c, &j) in ball_joints.iter().enumerate() {
                df[c][k] = frobenius_rotation_error(&rots[j], &truth_rot[k][j]);
            }
        }
        if f.predicted_markers(&mut est).is_ok() {
            mae[k] = marker_mae_mm(&est, &z[k]);
        }
    };
    record(&mut f, 0, &mut df, &mut mae);
    estimates.push(f.configuration().to_vec());
    for (k, zk) in z.iter().enumerate().skip(1) {
        let t0 = Instant::now();
        let r = f.predict(dt).and_then(|_| f.update_markers(zk));
        elapsed += t0.elapsed().as_secs_f64();
        if let Err(e) = r {
            failed_at = Some((k, e.to_string()));
            break;
        }
        record(&mut f, k, &mut df, &mut mae);
        estimates.push(f.configuration().to_vec());
    }
    Run {
        name,
        df,
        mae,
        us_per_frame: 1e6 * elapsed / (n.saturating_sub(1)).max(1) as f64,
        failed_at,
        estimates,
    }
}

/// One simulated run of both filters at one rate.
struct Sim {
    runs: [Run; 2],
    /// Indices of the 3-dof joints (Lie form).
    ball_joints: Vec<usize>,
    /// Per 3-dof joint, per frame: inside the Euler XYZ lock window.
    lock: Vec<Vec<bool>>,
    times: Vec<f64>,
    init: lgekf_core::filter::InitReport,
}

/// Simulates `duration` s at `rate` Hz (noise σ `noise_mm`) and runs both filters from the
/// same start.
fn simulate(
    lie: &Arc<Model>,
    euler: &Arc<Model>,
    rate: f64,
    duration: f64,
    noise_mm: f64,
    seed: u64,
) -> CliResult<Sim> {
    let dt = 1.0 / rate;
    let n = (duration * rate).floor() as usize + 1;
    let times: Vec<f64> = (0..n).map(|k| k as f64 * dt).collect();
    // Truth and measurements.
    let truth: Vec<Vec<Element>> = times.iter().map(|&t| motion(lie, t)).collect();
    let truth_rot: Vec<Vec<Mat3>> = truth.iter().map(|q| rotations_of(lie, q)).collect();
    let mut data = Data::new(lie);
    let mut rng = StdRng::seed_from_u64(seed);
    let noise = Normal::new(0.0, noise_mm * 1e-3).map_err(|e| e.to_string())?;
    let z: Vec<Vec<f64>> = truth
        .iter()
        .map(|q| {
            forward_kinematics(lie, &mut data, q);
            marker_positions(lie, &mut data);
            data.marker_world
                .iter()
                .flat_map(|p| [p.x, p.y, p.z])
                .map(|v| v + noise.sample(&mut rng))
                .collect()
        })
        .collect();

    // Same start for both filters: the LG-EKF's initialisation from the first frame.
    let config = FilterConfig {
        marker_std: (noise_mm * 1e-3).max(1e-4),
        ..FilterConfig::default()
    };
    let mut lf = Filter::new(lie.clone(), config.clone())?;
    let init = lf.initialize_from_markers(&z[0])?;
    let mut ef = Filter::new(euler.clone(), config)?;
    let qe = lie.try_configuration_to_euler(euler, lf.configuration())?;
    let zeros = vec![0.0; lie.dof];
    ef.set_state(&qe, &zeros, &zeros, Some(lf.covariance()))?;

    let ball_joints: Vec<usize> = (0..lie.joints.len())
        .filter(|&j| {
            matches!(
                lie.joints[j].kind,
                JointKind::Spherical | JointKind::Floating
            )
        })
        .collect();
    let runs = [
        run_filter("LG-EKF", lf, &z, &truth_rot, &ball_joints, dt),
        run_filter("Euler EKF", ef, &z, &truth_rot, &ball_joints, dt),
    ];

    // Gimbal-lock windows of the Euler XYZ form: middle angle within 9° of ±90°.
    let xyz = EulerSpec {
        axes: EulerOrder::XYZ.axes().to_vec(),
        names: vec![String::new(); 3],
        limits: Vec::new(),
    };
    let lock: Vec<Vec<bool>> = ball_joints
        .iter()
        .map(|&j| {
            truth_rot
                .iter()
                .map(|r| {
                    let b = xyz.angles_from_rotation(&r[j])[1].to_degrees();
                    (b.abs() - 90.0).abs() < 9.0
                })
                .collect()
        })
        .collect();
    Ok(Sim {
        runs,
        ball_joints,
        lock,
        times,
        init,
    })
}

/// Error-over-time panels of a simulation: D_F of the pelvis, shoulders and left hip with the
/// lock windows shaded, and the marker MAE.
fn error_panels(lie: &Model, sim: &Sim, rate: f64) -> Vec<Panel> {
    let times = &sim.times;
    let bands = |c: usize| -> Vec<(f64, f64)> {
        let mut out = Vec::new();
        let mut start = None;
        for (k, &l) in sim.lock[c].iter().enumerate() {
            match (l, start) {
                (true, None) => start = Some(times[k]),
                (false, Some(s)) => {
                    out.push((s, times[k]));
                    start = None;
                }
                _ => {}
            }
        }
        if let (Some(s), Some(&last)) = (start, times.last()) {
            out.push((s, last));
        }
        out
    };
    let colors = [plot::C_BLUE, plot::C_RED];
    let series = |values: &dyn Fn(&Run) -> &Vec<f64>| -> Vec<Series> {
        sim.runs
            .iter()
            .zip(colors)
            .map(|(r, color)| Series {
                name: r.name.into(),
                color,
                dashed: false,
                points: times
                    .iter()
                    .copied()
                    .zip(values(r).iter().copied())
                    .collect(),
            })
            .collect()
    };
    let mut panels = Vec::new();
    for name in ["pelvis", "shoulder_l", "shoulder_r", "hip_l"] {
        let Some(c) = sim
            .ball_joints
            .iter()
            .position(|&j| lie.joints[j].name == name)
        else {
            continue;
        };
        panels.push(Panel {
            title: format!("{name} at {rate} Hz: rotation error D_F (grey: Euler XYZ gimbal lock)"),
            y_label: "D_F".into(),
            log_y: true,
            series: series(&|r: &Run| &r.df[c]),
            bands: bands(c),
        });
    }
    panels.push(Panel {
        title: format!("marker MAE against the measurements at {rate} Hz"),
        y_label: "mm".into(),
        log_y: true,
        series: series(&|r: &Run| &r.mae),
        bands: Vec::new(),
    });
    panels
}

pub fn run(a: &DemoArgs) -> CliResult<()> {
    if !(a.duration.is_finite() && a.duration > 0.0) {
        return Err(format!("--duration must be > 0 s, got {}", a.duration).into());
    }
    if !(a.rate.is_finite() && (10.0..=2000.0).contains(&a.rate)) {
        return Err(format!("--rate must be within 10–2000 Hz, got {}", a.rate).into());
    }
    if !(a.noise_mm.is_finite() && a.noise_mm >= 0.0) {
        return Err(format!("--noise-mm must be ≥ 0, got {}", a.noise_mm).into());
    }
    let started = Instant::now();
    let lie = Arc::new(builtin::full_body());
    let euler = Arc::new(lie.euler(EulerOrder::XYZ));
    let dt = 1.0 / a.rate;
    let sim = simulate(&lie, &euler, a.rate, a.duration, a.noise_mm, a.seed)?;
    let n = sim.times.len();
    outln!(
        "lgekf demo: built-in full body ({} dof, {} markers), {:.1} s at {} Hz ({} frames), \
         marker noise {} mm",
        lie.dof,
        lie.markers.len(),
        (n - 1) as f64 * dt,
        a.rate,
        n,
        a.noise_mm
    );
    let Sim {
        runs,
        ball_joints,
        lock,
        times,
        init,
    } = sim;

    let mut rows = Vec::new();
    for (c, &j) in ball_joints.iter().enumerate() {
        let in_lock = |v: &[f64]| -> Vec<f64> {
            v.iter()
                .zip(&lock[c])
                .filter(|(_, &l)| l)
                .map(|(x, _)| *x)
                .collect()
        };
        let nlock = lock[c].iter().filter(|&&l| l).count();
        let (l, e) = (&runs[0].df[c], &runs[1].df[c]);
        rows.push(vec![
            lie.joints[j].name.clone(),
            fmt(max(l), 4),
            fmt(rms(l), 4),
            fmt(max(e), 4),
            fmt(rms(e), 4),
            format!("{nlock}"),
            fmt(max(&in_lock(l)), 4),
            fmt(max(&in_lock(e)), 4),
        ]);
    }
    outln!(
        "\nRotation error D_F = ‖I − R_estᵀ·R_true‖_F per 3-dof joint (Euler form: XYZ; lock = \
         frames with the middle angle within 9° of ±90°):\n"
    );
    out!(
        "{}",
        table(
            &[
                "joint",
                "LG-EKF max",
                "LG-EKF RMS",
                "Euler max",
                "Euler RMS",
                "lock frames",
                "LG-EKF max in lock",
                "Euler max in lock",
            ],
            &rows
        )
    );
    let summary: Vec<Vec<String>> = vec![
        vec![
            "marker MAE (mm)".into(),
            fmt(mean(&runs[0].mae), 3),
            fmt(mean(&runs[1].mae), 3),
        ],
        vec![
            "marker MAE, worst frame (mm)".into(),
            fmt(max(&runs[0].mae), 3),
            fmt(max(&runs[1].mae), 3),
        ],
        vec![
            "mean D_F, all 3-dof joints".into(),
            fmt(mean(&runs[0].df.concat()), 4),
            fmt(mean(&runs[1].df.concat()), 4),
        ],
        vec![
            "µs per frame (predict + update)".into(),
            fmt(runs[0].us_per_frame, 1),
            fmt(runs[1].us_per_frame, 1),
        ],
    ];
    outln!();
    out!("{}", table(&["", "LG-EKF", "Euler EKF"], &summary));
    outln!(
        "\n(marker MAE is against the noisy measurements: {:.2} mm is the floor for σ = {} mm; \
         start: LG-EKF initialisation, {} iterations, RMS {:.2} mm)",
        a.noise_mm * (8.0 / std::f64::consts::PI).sqrt(),
        a.noise_mm,
        init.iterations,
        init.rms * 1e3
    );
    for r in &runs {
        if let Some((k, e)) = &r.failed_at {
            outln!("{}: stopped at frame {k}: {e}", r.name);
        }
    }

    // The same motion at lower frame rates (the paper's Table I question: how low can the rate
    // go before a filter loses track?). Lost: some 3-dof joint off by D_F > 0.5 (about 20°).
    let mut sweep = Vec::new();
    let mut lowest = [None::<f64>; 2];
    let mut tracking = [true; 2];
    let mut first_lost: Option<(f64, Sim)> = None;
    for rate in [120.0, 60.0, 40.0, 30.0, 20.0] {
        let s = simulate(&lie, &euler, rate, a.duration, a.noise_mm, a.seed)?;
        let worst = |r: &Run| max(&r.df.concat());
        let mut row = vec![format!("{rate}"), format!("{}", s.times.len())];
        for r in &s.runs {
            row.push(fmt(mean(&r.mae), 2));
        }
        for (i, r) in s.runs.iter().enumerate() {
            let w = worst(r);
            // NaN (no estimate) counts as lost.
            let lost = w.is_nan() || w >= 0.5 || r.failed_at.is_some();
            row.push(format!(
                "{}{}",
                fmt(w, 3),
                if lost { " (lost)" } else { "" }
            ));
            tracking[i] &= !lost;
            if tracking[i] {
                lowest[i] = Some(rate);
            }
        }
        sweep.push(row);
        // At the capture rate itself the loss is in `demo_error.svg` already (no copy of it).
        if !tracking[1] && tracking[0] && first_lost.is_none() && rate != a.rate {
            first_lost = Some((rate, s));
        }
    }
    outln!(
        "\nThe same motion at lower frame rates (lost: some 3-dof joint off by D_F > 0.5, about \
         20°):\n"
    );
    out!(
        "{}",
        table(
            &[
                "rate (Hz)",
                "frames",
                "LG-EKF MAE mm",
                "Euler MAE mm",
                "LG-EKF max D_F",
                "Euler max D_F",
            ],
            &sweep
        )
    );
    let low = |l: Option<f64>| l.map_or("none".to_string(), |r| format!("{r} Hz"));
    outln!(
        "tracks at every rate down to: LG-EKF {}, Euler EKF {}",
        low(lowest[0]),
        low(lowest[1])
    );

    // Plots and BVH.
    create_dir(&a.out)?;
    let sim = Sim {
        runs,
        ball_joints,
        lock,
        times,
        init,
    };
    let svg = a.out.join("demo_error.svg");
    plot::write_svg(&svg, "time (s)", &error_panels(&lie, &sim, a.rate))?;
    let mut written = vec![svg.display().to_string()];
    if let Some((rate, low)) = &first_lost {
        let p = a.out.join(format!("demo_error_{rate}hz.svg"));
        plot::write_svg(&p, "time (s)", &error_panels(&lie, low, *rate))?;
        written.push(p.display().to_string());
    }
    let runs = sim.runs;
    let mut bvh = BvhWriter::new(&lie, BvhOptions::default())?;
    for q in &runs[0].estimates {
        bvh.push_frame(q)?;
    }
    let bvh_path = a.out.join("demo_lgekf.bvh");
    bvh.write_file(&bvh_path, dt)?;
    let mut bvh_e = BvhWriter::new(&euler, BvhOptions::default())?;
    for q in &runs[1].estimates {
        bvh_e.push_frame(q)?;
    }
    let bvh_e_path = a.out.join("demo_euler_ekf.bvh");
    bvh_e.write_file(&bvh_e_path, dt)?;
    outln!(
        "\nwrote {} (error over time), {} and {} (estimated motion)",
        written.join(", "),
        bvh_path.display(),
        bvh_e_path.display()
    );
    outln!("done in {:.2} s", started.elapsed().as_secs_f64());
    Ok(())
}
