//! Real IMU recordings against optical truth (issue 20, item 4; docs/imu.md "Real recordings"):
//! the Neura-sparse Xsens + Vicon walk and the RING chain, time and sensor-to-segment alignment
//! estimated, then the LG-EKF IMU-only and IMU + optical points.
//!
//! `cargo run --release -p lgekf-experiments --bin real_imu`. Prints Markdown.

use std::path::Path;

use lgekf_core::lie::Vec3;

use lgekf_experiments::real_imu::{
    angle, choose_quaternion_convention, fit_hinge_axis, hinge_floor, neura_model,
    read_calibration, read_neura, read_ring, read_x_xy, ring_model, rotation_between, run,
    still_bias, vendor_alignment, vendor_spread, Metrics, Recording, RunOptions, Setup, NEURA_DATA,
    RING_DATA,
};

fn print_setup(rec: &Recording, s: &Setup) {
    println!(
        "time alignment: lag {:+.4} s (optical = IMU + lag), correlation {:.3} (at 0: {:.3}); up {:.3?}\n",
        s.time.lag, s.time.correlation, s.time.correlation_at_zero, s.up.as_slice()
    );
    println!(
        "| offset | vector in parent frame (m) | length (m) | spread (m) |\n|---|---|---|---|"
    );
    for (n, v, sd) in &s.offsets {
        println!(
            "| {n} | {:.3?} | {:.3} | {:.4} |",
            v.as_slice(),
            v.norm(),
            sd
        );
    }
    println!("\n| IMU | segment | gyro fit RMS (rad/s) | rate RMS (rad/s) | gyro bias (rad/s) | lever arm (m) |\n|---|---|---|---|---|---|");
    for (imu, a) in rec.imus.iter().zip(&s.alignment) {
        println!(
            "| {} | {} | {:.3} | {:.3} | {:.4?} | {} |",
            imu.name,
            rec.segments[imu.segment],
            a.gyro_rms,
            a.rate_rms,
            a.gyro_bias.as_slice(),
            a.position
                .map_or("XML".into(), |p| format!("{:.3?}", p.as_slice()))
        );
    }
    println!();
}

fn print_runs(runs: &[(&str, Metrics)]) {
    let m0 = &runs[0].1;
    print!("| run |");
    for (j, _) in &m0.joints {
        print!(" {j} |");
    }
    println!(" joints RMS |");
    println!("|---|{}---|", "---|".repeat(m0.joints.len()));
    for (name, m) in runs {
        print!("| {name} |");
        for (_, e) in &m.joints {
            print!(" {e:.1} |");
        }
        println!(" {:.1} |", m.joint_rms());
    }
    println!("\nAbsolute segment orientation RMS (deg, one heading alignment per run; tilt in brackets):\n");
    print!("| run | heading ψ |");
    for (s, _) in &m0.segments {
        print!(" {s} |");
    }
    println!();
    println!("|---|---|{}", "---|".repeat(m0.segments.len()));
    for (name, m) in runs {
        print!("| {name} | {:.1} |", m.heading);
        for ((_, e), (_, t)) in m.segments.iter().zip(&m.tilt) {
            print!(" {e:.1} ({t:.1}) |");
        }
        println!();
    }
    println!();
}

fn neura() -> Result<(), String> {
    let dir = Path::new(NEURA_DATA);
    let rec = read_neura(dir, "S02-Trial-Walk-1")?;
    println!(
        "## Neura-sparse S02-Trial-Walk-1 ({} IMU samples at {} Hz, {} Vicon frames at {} Hz)\n",
        rec.imu_samples(),
        rec.imu_rate,
        rec.optical_frames(),
        rec.optical_rate
    );
    let setup = neura_model(&rec, 5.0, false)?;
    print_setup(&rec, &setup);
    // Cross-check with the vendor: the Xsens orientation mapped by the calib/ yaw offsets.
    let w2v = read_calibration(&dir.join("calib/S02-Calib-SensorW2V.txt"))?;
    let yaw =
        read_calibration(&dir.join("calib/S02-Trial-Walk-1-Calib-SensorYawFixWorldFrame.txt"))?;
    println!("| IMU | vs vendor (W2V) (deg) | vs vendor (W2V·yaw fix) (deg) | vendor orientation on the Vicon segment: spread (deg) |\n|---|---|---|---|");
    for (k, imu) in rec.imus.iter().enumerate() {
        let find = |t: &[(String, lgekf_core::lie::Mat3)]| {
            t.iter()
                .find(|(n, _)| *n == imu.name)
                .map_or(lgekf_core::lie::Mat3::identity(), |x| x.1)
        };
        let (c1, c2) = (find(&w2v), find(&yaw));
        let ours = setup.alignment[k].segment_R_sensor;
        let d = |c: &lgekf_core::lie::Mat3| {
            vendor_alignment(&rec, k, c, setup.time.lag, 5.0)
                .map_or(f64::NAN, |v| angle(&(v.transpose() * ours)).to_degrees())
        };
        println!(
            "| {} | {:.1} | {:.1} | {:.1} |",
            imu.name,
            d(&c1),
            d(&(c2 * c1)),
            vendor_spread(&rec, k, setup.time.lag).unwrap_or(f64::NAN)
        );
    }
    println!();
    let (_, still) = still_bias(&rec);
    println!("still period for the gyro bias: {still:.2} s (none: bias 0, nothing removed)\n");
    let mut runs = Vec::new();
    runs.push(("IMU-only", run(&rec, &setup, &RunOptions::new(false))?));
    runs.push((
        "IMU + joint centres",
        run(&rec, &setup, &RunOptions::new(true))?,
    ));
    let hinge = neura_model(&rec, 5.0, true)?;
    runs.push((
        "IMU-only, hinge knees",
        run(&rec, &hinge, &RunOptions::new(false))?,
    ));
    runs.push((
        "IMU + joint centres, hinge knees",
        run(&rec, &hinge, &RunOptions::new(true))?,
    ));
    println!("Relative joint angle RMS (deg):\n");
    print_runs(&runs);
    // Sensitivity (not a tuning: the tables above use the a-priori settings of RunOptions::new).
    println!("Sensitivity, IMU-only: joints RMS / largest segment RMS (deg)\n");
    println!("| gyro σ | accel σ | window 5 s | whole trial |\n|---|---|---|---|");
    let whole = neura_model(&rec, 1e3, false)?;
    for gyro in [0.01, 0.05, 0.2] {
        for accel in [0.3, 1.0, 3.0] {
            let mut o = RunOptions::new(false);
            o.config.gyro_std = gyro;
            o.config.accel_std = accel;
            let (a, b) = (run(&rec, &setup, &o)?, run(&rec, &whole, &o)?);
            println!(
                "| {gyro} | {accel} | {:.1} / {:.1} | {:.1} / {:.1} |",
                a.joint_rms(),
                a.segment_max(),
                b.joint_rms(),
                b.segment_max()
            );
        }
    }
    println!();
    Ok(())
}

fn ring() -> Result<(), String> {
    let dir = Path::new(RING_DATA);
    let xml = std::fs::read_to_string(dir.join("arm.xml")).map_err(|e| e.to_string())?;
    let chain = read_x_xy(&xml)?;
    let direct = read_ring(dir, &chain, false)?;
    let (transpose, r_used, r_other) = choose_quaternion_convention(&direct, 10.0);
    let rec = if transpose {
        read_ring(dir, &chain, true)?
    } else {
        direct
    };
    println!(
        "## RING chain trial1 ({} IMU samples at {} Hz, {} OMC frames at {} Hz)\n",
        rec.imu_samples(),
        rec.imu_rate,
        rec.optical_frames(),
        rec.optical_rate
    );
    println!(
        "OMC quaternions read as {}: gyro fit {:.3} rad/s (the other reading {:.3})\n",
        if transpose {
            "segment_R_world"
        } else {
            "world_R_segment"
        },
        r_used,
        r_other
    );
    let setup = ring_model(&rec, &chain, 10.0)?;
    print_setup(&rec, &setup);
    for (name, p, c) in &rec.joints {
        let axis = match chain
            .iter()
            .find(|b| b.name == *name)
            .map(|b| b.joint.as_str())
        {
            Some("rx") => Vec3::x(),
            Some("ry") => Vec3::y(),
            Some("rz") => Vec3::z(),
            _ => continue,
        };
        let (ap, ac) = fit_hinge_axis(&rec, *p, *c, &axis);
        let mut moved = rec.clone();
        let (a, b) = (rotation_between(&axis, &ap), rotation_between(&axis, &ac));
        moved.world_R_segment[*p].iter_mut().for_each(|r| *r *= a);
        moved.world_R_segment[*c].iter_mut().for_each(|r| *r *= b);
        println!(
            "hinge {name}: OMC rotation off its axis {:.2}° RMS (the floor of a hinge model); fitted axis {:.3?} / {:.3?}: {:.2}°",
            hinge_floor(&rec, *p, *c, &axis), ap.as_slice(), ac.as_slice(), hinge_floor(&moved, *p, *c, &axis)
        );
    }
    println!();
    let (_, still) = still_bias(&rec);
    println!("still period for the gyro bias: {still:.2} s\n");
    let mut nb = RunOptions::new(false);
    nb.subtract_bias = false;
    let runs = vec![
        ("IMU-only", run(&rec, &setup, &RunOptions::new(false))?),
        ("IMU-only, no bias removal", run(&rec, &setup, &nb)?),
        ("IMU + markers", run(&rec, &setup, &RunOptions::new(true))?),
    ];
    println!("Relative joint angle RMS (deg):\n");
    print_runs(&runs);
    Ok(())
}

fn main() {
    for (name, f) in [
        ("neura", neura as fn() -> Result<(), String>),
        ("ring", ring),
    ] {
        if let Err(e) = f() {
            eprintln!("{name}: {e}");
            std::process::exit(1);
        }
    }
}
