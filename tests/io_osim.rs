//! The `.osim` reader against OpenSim itself: the shared scaled models load, and at the angles of
//! OpenSim's own IK (`*_ik.mot`) lgekf's forward kinematics puts the model markers where the
//! measured TRC markers are, no farther than OpenSim's IK residual.

mod common;

use std::collections::HashMap;

use lgekf_core::kinematics::{forward_kinematics, marker_positions, Data};
use lgekf_io::osim::read_ik_tasks;
use lgekf_io::{read_marker_set, read_mot, read_osim, read_trc, OsimModel};

/// `(model, trc, mot)` of a shared trial.
pub struct Trial {
    pub osim: OsimModel,
    pub trc: lgekf_io::MarkerTrajectory,
    pub mot: lgekf_io::JointAngleTable,
}

fn hamner(dir: &std::path::Path) -> Trial {
    Trial {
        osim: read_osim(
            dir.join(std::env::var("OSIM_H").unwrap_or("subject02_scaled.osim".into())),
        )
        .expect("Hamner model loads"),
        trc: {
            let mut t = read_trc(dir.join("subject02_running.trc")).expect("TRC");
            t.occlude_exact_zeros();
            t
        },
        mot: read_mot(dir.join("subject02_running_ik.mot")).expect("mot"),
    }
}

fn gait(dir: &std::path::Path) -> Trial {
    Trial {
        osim: read_osim(dir.join("subject01_simbody.osim")).expect("gait2392 model loads"),
        trc: read_trc(dir.join("subject01_walk1.trc")).expect("TRC"),
        mot: read_mot(dir.join("subject01_walk1_ik.mot")).expect("mot"),
    }
}

/// The coordinate values (rad, m) of row `r` of an IK table.
fn row_values(osim: &OsimModel, mot: &lgekf_io::JointAngleTable, r: usize) -> HashMap<String, f64> {
    let row = mot.row(r).unwrap();
    let mut out = HashMap::new();
    for c in &osim.coordinates {
        if let Some(k) = mot.column_index(&c.name) {
            let v = row[k];
            let v = if mot.in_degrees && !c.translational {
                v.to_radians()
            } else {
                v
            };
            out.insert(c.name.clone(), v);
        }
    }
    out
}

/// RMS (m) and worst per-marker RMS of FK markers at the IK angles against the TRC, over the
/// rows of the IK table that the TRC covers.
fn fk_rms(t: &Trial, only: Option<&[&str]>) -> (f64, f64, usize) {
    let model = &t.osim.model;
    let mut data = Data::new(model);
    let pairs: Vec<(usize, usize)> = model
        .markers
        .iter()
        .enumerate()
        .filter(|(_, m)| only.is_none_or(|o| o.contains(&m.name.as_str())))
        .filter_map(|(i, m)| t.trc.label_index(&m.name).map(|k| (i, k)))
        .collect();
    let (mut sum, mut n) = (0.0, 0usize);
    let mut per = vec![(0.0, 0usize); pairs.len()];
    for r in 0..t.mot.rows() {
        let time = t.mot.time[r];
        let k = ((time - t.trc.time(0)) * t.trc.rate).round()
            + std::env::var("OSIM_OFF")
                .ok()
                .and_then(|s| s.parse::<f64>().ok())
                .unwrap_or(0.0);
        if k < 0.0 || k as usize >= t.trc.frames {
            continue;
        }
        let q = t.osim.configuration_at(&row_values(&t.osim, &t.mot, r));
        forward_kinematics(model, &mut data, &q);
        marker_positions(model, &mut data);
        for (p, &(i, m)) in pairs.iter().enumerate() {
            let Some(x) = t.trc.point(k as usize, m) else {
                continue;
            };
            if x.iter().any(|v| !v.is_finite()) {
                continue;
            }
            let d = (data.marker_world[i] - nalgebra::Vector3::from(x)).norm_squared();
            sum += d;
            n += 1;
            per[p].0 += d;
            per[p].1 += 1;
        }
    }
    if std::env::var("OSIM_DEBUG").is_ok() {
        let missing: Vec<&str> = t
            .osim
            .coordinates
            .iter()
            .filter(|c| t.mot.column_index(&c.name).is_none())
            .map(|c| c.name.as_str())
            .collect();
        println!("coordinates not in the mot: {missing:?}");
        for c in &t.osim.coordinates {
            println!(
                "  {} {:?} k={} b={} tr={} locked={}",
                c.name, c.joint, c.slope, c.intercept, c.translational, c.locked
            );
        }
        for (p, &(i, _)) in pairs.iter().enumerate() {
            println!(
                "  {:20} {:.1} mm",
                model.markers[i].name,
                (per[p].0 / per[p].1.max(1) as f64).sqrt() * 1e3
            );
        }
    }
    let worst = per
        .iter()
        .filter(|p| p.1 > 0)
        .map(|p| (p.0 / p.1 as f64).sqrt())
        .fold(0.0, f64::max);
    ((sum / n as f64).sqrt(), worst, pairs.len())
}

#[test]
fn hamner_model_markers_at_opensim_ik_angles_match_the_trc() {
    let Some(dir) = common::shared_or_skip("data/opensim_hamner_run") else {
        return;
    };
    let t = hamner(&dir);
    println!("warnings: {:#?}", t.osim.warnings);
    println!(
        "model: {} dof, {} joints, {} markers",
        t.osim.model.dof,
        t.osim.model.joints.len(),
        t.osim.model.markers.len()
    );
    let (rms, worst, n) = fk_rms(&t, None);
    println!(
        "Hamner: {n} markers, FK at IK angles vs TRC: RMS {:.1} mm, worst marker {:.1} mm",
        rms * 1e3,
        worst * 1e3
    );
    // The generic cluster markers are not placed on this subject: check the anatomical markers
    // OpenSim's IK weights most (50): pelvis and heels.
    let anat = ["R.ASIS", "L.ASIS", "V.Sacral", "R.Heel", "L.Heel"];
    let (rms, worst, n) = fk_rms(&t, Some(&anat));
    println!(
        "Hamner: {n} anatomical markers: RMS {:.1} mm, worst {:.1} mm",
        rms * 1e3,
        worst * 1e3
    );
    assert!(rms < 0.025, "RMS {rms}");
}

#[test]
fn gait2392_model_markers_at_opensim_ik_angles_match_the_trc() {
    let Some(dir) = common::shared_or_skip("data/opensim_gait2392_walk") else {
        return;
    };
    let t = gait(&dir);
    println!("warnings: {:#?}", t.osim.warnings);
    let (rms, worst, n) = fk_rms(&t, None);
    println!(
        "gait2392: {n} markers, FK at IK angles vs TRC: RMS {:.1} mm, worst marker {:.1} mm",
        rms * 1e3,
        worst * 1e3
    );
    // OpenSim's own IK on this trial leaves about this much (low-weight acromion and head
    // markers 6-8 cm); the weight-10 markers (pelvis, heels, toe tips) fit within about 1 cm.
    assert!(rms < 0.030, "RMS {rms}");
    let (rms10, _, _) = fk_rms(
        &t,
        Some(&[
            "R.ASIS",
            "L.ASIS",
            "V.Sacral",
            "R.Heel",
            "L.Heel",
            "R.Toe.Tip",
            "L.Toe.Tip",
        ]),
    );
    println!("gait2392 weight-10 markers: RMS {:.1} mm", rms10 * 1e3);
    assert!(rms10 < 0.012, "RMS {rms10}");
    let set = read_marker_set(dir.join("gait2392_Scale_MarkerSet.xml")).expect("marker set");
    assert_eq!(set.len(), 39);
}

/// The coupled knee (translation = spline of the angle): the analytic marker Jacobian, whose knee
/// column carries the extra linear velocity t′(q) (eq. C2), against central differences.
#[test]
fn coupled_knee_marker_jacobian_matches_central_differences() {
    let Some(dir) = common::shared_or_skip("data/opensim_gait2392_walk") else {
        return;
    };
    use lgekf_core::kinematics::marker_jacobians;
    let t = gait(&dir);
    let model = &t.osim.model;
    let knee = model.require_joint("knee_angle_r").unwrap();
    assert!(
        model.joints[knee].coupling.is_some(),
        "the knee carries its spline translation"
    );
    let mut values = HashMap::new();
    for (k, c) in t.osim.coordinates.iter().enumerate() {
        let mid = 0.5 * (c.range.lower + c.range.upper);
        values.insert(c.name.clone(), mid + 0.1 * (k as f64).sin());
    }
    let q = t.osim.configuration_at(&values);
    let mut data = Data::new(model);
    forward_kinematics(model, &mut data, &q);
    marker_positions(model, &mut data);
    marker_jacobians(model, &mut data);
    let mut scratch = Data::new(model);
    let h = 1e-6;
    let mut worst: f64 = 0.0;
    for (j, joint) in model.joints.iter().enumerate() {
        for k in 0..joint.dof() {
            let mut at = |s: f64| {
                let mut tau = vec![0.0; joint.dof()];
                tau[k] = s * h;
                let mut qq = q.clone();
                qq[j] = qq[j].rplus(&tau);
                forward_kinematics(model, &mut scratch, &qq);
                marker_positions(model, &mut scratch);
                scratch.marker_world.clone()
            };
            let (p, m) = (at(1.0), at(-1.0));
            for i in 0..model.markers.len() {
                let fd = (p[i] - m[i]) / (2.0 * h);
                for e in 0..3 {
                    let err = (fd[e] - data.marker_jac[(3 * i + e, joint.offset + k)]).abs();
                    worst = worst.max(err);
                }
            }
        }
    }
    println!("coupled knee model: worst |analytic − central difference| = {worst:.2e} m/rad");
    assert!(worst < 1e-7, "{worst}");
}

/// Tracks the TRC with the scaled model (default filter settings; with `tasks`, OpenSim's IK
/// marker weights as filter weights) and returns the RMS (deg) of hip, knee and ankle flexion
/// against OpenSim's IK over the overlap, per coordinate.
fn track_against_ik(t: &Trial, tasks: Option<&lgekf_io::osim::IkTasks>) -> Vec<(String, f64)> {
    use lgekf_core::filter::{Filter, FilterConfig};
    let model = &t.osim.model;
    let names: Vec<&str> = model.markers.iter().map(|m| m.name.as_str()).collect();
    let traj = t.trc.select(&names);
    let mut filter =
        Filter::new(std::sync::Arc::new(model.clone()), FilterConfig::default()).unwrap();
    if let Some(tasks) = tasks {
        let w = tasks.marker_weights(names.iter().copied());
        filter.set_marker_weights(&w).unwrap();
    }
    let k0 = (0..traj.frames)
        .find(|&k| match filter.initialize_from_markers(traj.frame(k)) {
            Ok(r) => {
                println!("initialised on frame {k}: RMS {:.1} mm", r.rms * 1e3);
                true
            }
            Err(_) => false,
        })
        .expect("initialises");
    let dt = 1.0 / traj.rate;
    let wanted = [
        "hip_flexion_r",
        "knee_angle_r",
        "ankle_angle_r",
        "hip_flexion_l",
        "knee_angle_l",
        "ankle_angle_l",
    ];
    let idx: Vec<usize> = wanted
        .iter()
        .map(|w| {
            t.osim
                .coordinates
                .iter()
                .position(|c| &c.name == w)
                .unwrap()
        })
        .collect();
    let mut sums = vec![(0.0, 0usize); wanted.len()];
    let mut bias = vec![0.0; wanted.len()];
    for k in k0..traj.frames {
        if k > k0 {
            filter.predict(dt).unwrap();
        }
        filter.update_markers(traj.frame(k)).unwrap();
        let time = traj.time(k);
        let Some(r) = t
            .mot
            .time
            .iter()
            .position(|&x| (x - time).abs() < 0.25 * dt)
        else {
            continue;
        };
        let ours = t.osim.coordinates_of(filter.configuration());
        if std::env::var("OSIM_DEBUG").is_ok() && k % 100 == 0 {
            println!(
                "t={time:.2} ours {:?}",
                idx.iter()
                    .map(|&i| (ours[i].to_degrees() * 10.0).round() / 10.0)
                    .collect::<Vec<_>>()
            );
            let row = t.mot.row(r).unwrap();
            println!(
                "       theirs {:?}",
                wanted
                    .iter()
                    .map(|w| row[t.mot.column_index(w).unwrap()])
                    .collect::<Vec<_>>()
            );
        }
        let row = t.mot.row(r).unwrap();
        for (s, (&ci, w)) in sums.iter_mut().zip(idx.iter().zip(&wanted)) {
            let theirs = row[t.mot.column_index(w).unwrap()];
            let d = ours[ci].to_degrees() - theirs;
            s.0 += d * d;
            s.1 += 1;
        }
        for (b, (&ci, w)) in bias.iter_mut().zip(idx.iter().zip(&wanted)) {
            *b += ours[ci].to_degrees() - row[t.mot.column_index(w).unwrap()];
        }
    }
    if std::env::var("OSIM_DEBUG").is_ok() {
        let n = sums[0].1.max(1) as f64;
        println!(
            "mean differences (deg): {:?}",
            bias.iter()
                .map(|b| (b / n * 10.0).round() / 10.0)
                .collect::<Vec<_>>()
        );
    }
    wanted
        .iter()
        .zip(&sums)
        .map(|(w, s)| (w.to_string(), (s.0 / s.1.max(1) as f64).sqrt()))
        .collect()
}

/// The marker weights of the marker placer in OpenSim's scale setup of this subject
/// (`Pipelines/Hamner/Setup_Scale.xml` of opensim-models): anatomical landmarks only, the
/// clusters left out.
fn placer_weights() -> HashMap<String, f64> {
    let mut w = HashMap::new();
    for side in ["R", "L"] {
        for (m, v) in [
            ("ASIS", 100.0),
            ("Acromium", 50.0),
            ("Elbow", 50.0),
            ("Wrist.Med", 50.0),
            ("Wrist.Lat", 50.0),
            ("Knee.Lat", 50.0),
            ("Knee.Med", 50.0),
            ("Ankle.Lat", 50.0),
            ("Ankle.Med", 50.0),
            ("Heel", 10.0),
            ("Toe.Tip", 10.0),
        ] {
            w.insert(format!("{side}.{m}"), v);
        }
    }
    w.insert("V.Sacral".into(), 100.0);
    w.insert("Sternum".into(), 10.0);
    w
}

#[test]
fn tracking_reproduces_opensim_flexion_angles() {
    let (Some(h), Some(g)) = (
        common::shared_or_skip("data/opensim_hamner_run"),
        common::shared_or_skip("data/opensim_gait2392_walk"),
    ) else {
        return;
    };
    let g = gait(&g);
    let rms = track_against_ik(&g, None);
    println!("gait2392 walk: flexion RMS vs OpenSim IK (deg): {rms:.2?}");
    for (c, r) in &rms {
        assert!(*r <= 5.0, "gait2392: {c} RMS {r:.2}°");
    }
    let tasks = read_ik_tasks(h.join("../opensim_gait2392_walk/subject01_Setup_IK.xml")).unwrap();
    let rms = track_against_ik(&g, Some(&tasks));
    println!("gait2392 walk, its IK setup's marker weights: {rms:.2?}");
    for (c, r) in &rms {
        assert!(*r <= 5.0, "gait2392 weighted: {c} RMS {r:.2}°");
    }
    // The shared Hamner model's markers are the generic set, not placed on this subject (its IK
    // used another, registered model): place them from the static trial first, as OpenSim's
    // ScaleTool does (docs/opensim.md).
    let mut t = hamner(&h);
    let rms = track_against_ik(&t, None);
    println!("Hamner run, markers as in the file: {rms:.2?}");
    let mut st = read_trc(h.join("subject02_static.trc")).unwrap();
    st.occlude_exact_zeros();
    // OpenSim's marker-placer weights for this subject (anatomical landmarks, clusters out).
    let options = lgekf_io::osim::PlacementOptions {
        weights: placer_weights(),
        default_weight: 0.0,
        ..Default::default()
    };
    let (placed, report) = t.osim.place_markers(&st, &options).unwrap();
    println!(
        "Hamner marker placement: {} moved, static fit {:.1} mm (initial) / {:.1} mm (weighted), \
         {} iterations, largest move {:.1} mm",
        report.moved,
        report.rms[0] * 1e3,
        report.rms[1] * 1e3,
        report.iterations,
        report.largest_move * 1e3
    );
    t.osim = placed;
    let (fk, _, n) = fk_rms(&t, None);
    println!(
        "Hamner, placed markers: FK at IK angles vs TRC over {n} markers: RMS {:.1} mm",
        fk * 1e3
    );
    let rms = track_against_ik(&t, None);
    println!("Hamner run, placed markers: flexion RMS vs OpenSim IK (deg): {rms:.2?}");
    // Measured 4.55 / 4.59 (hips), 2.47 / 2.94 (knees), 2.59 / 2.89 (ankles).
    for (c, r) in &rms {
        assert!(*r <= 5.0, "Hamner: {c} RMS {r:.2}°");
    }
    // With the marker weights of the trial's own IK task set (Tasks_IK.xml), as OpenSim's IK ran.
    let tasks = read_ik_tasks(h.join("Tasks_IK.xml")).unwrap();
    let rms = track_against_ik(&t, Some(&tasks));
    println!("Hamner run, placed markers, Tasks_IK.xml weights: {rms:.2?}");
    // Measured 3.49 / 3.51 (hips), 2.40 / 2.60 (knees), 2.08 / 1.66 (ankles).
    for (c, r) in &rms {
        assert!(*r <= 4.0, "Hamner weighted: {c} RMS {r:.2}°");
    }
}

/// A `.mot` of tracked coordinates written by lgekf reads back identically through its reader.
#[test]
fn written_mot_reads_back_identically() {
    let Some(dir) = common::shared_or_skip("data/opensim_gait2392_walk") else {
        return;
    };
    let t = gait(&dir);
    let mut table = t.osim.mot_table();
    for r in (0..t.mot.rows()).step_by(7) {
        let q = t.osim.configuration_at(&row_values(&t.osim, &t.mot, r));
        t.osim.push_mot_row(&mut table, t.mot.time[r], &q);
    }
    let path = std::env::temp_dir().join(format!("lgekf_osim_{}.mot", std::process::id()));
    lgekf_io::write_mot(&table, &path).unwrap();
    let back = read_mot(&path).unwrap();
    let _ = std::fs::remove_file(&path);
    assert_eq!(back, table);
    // And the coordinates reproduce OpenSim's own table (a reader/writer/model round trip).
    let mut worst: f64 = 0.0;
    for (r, tm) in back.time.iter().enumerate() {
        let src = t.mot.time.iter().position(|x| x == tm).unwrap();
        for (c, name) in back.columns.iter().enumerate() {
            let theirs = t.mot.row(src).unwrap()[t.mot.column_index(name).unwrap()];
            let ours = back.row(r).unwrap()[c];
            if t.osim.coordinates[c].joint.is_some() {
                worst = worst.max((ours - theirs).abs());
            }
        }
    }
    println!("mot round trip through the model: worst coordinate difference {worst:.2e}");
    assert!(worst < 1e-6, "{worst}");
}

/// Markers removed for 0.5 s gaps come back within 10 mm RMS (issue 18), filled from their
/// segment's other markers (eq. G3) and else from the filter's predictions.
#[test]
fn gap_filled_trc_recovers_removed_markers() {
    let Some(dir) = common::shared_or_skip("data/opensim_gait2392_walk") else {
        return;
    };
    use lgekf_core::filter::{Filter, FilterConfig};
    let t = gait(&dir);
    let model = &t.osim.model;
    let names: Vec<&str> = model.markers.iter().map(|m| m.name.as_str()).collect();
    let truth = t.trc.select(&names);
    let mut gapped = truth.clone();
    let gap = (0.5 * truth.rate).round() as usize;
    let removed = [
        ("R.Shank.Front", 20),
        ("L.Thigh.Front", 50),
        ("R.Heel", 80),
        ("L.Toe.Tip", 35),
        ("R.Midfoot.Lat", 100),
        ("Sternum", 60),
    ];
    let nm = names.len();
    let mut gaps = Vec::new();
    for (name, start) in removed {
        let i = model.marker_index(name).unwrap();
        for k in start..(start + gap).min(truth.frames) {
            if truth.is_visible(k, i) {
                gaps.push((k, i));
            }
            gapped.xyz[3 * (k * nm + i)..3 * (k * nm + i) + 3].fill(f64::NAN);
        }
    }
    // One pass forward and one over the reversed recording: both predict every gap.
    let pass = |traj: &lgekf_io::MarkerTrajectory| {
        let mut filter =
            Filter::new(std::sync::Arc::new(model.clone()), FilterConfig::default()).unwrap();
        filter.initialize_from_markers(traj.frame(0)).unwrap();
        let mut predicted = traj.clone();
        let mut rotations = vec![lgekf_core::lie::Mat3::identity(); traj.frames * nm];
        let mut data = Data::new(model);
        let dt = 1.0 / traj.rate;
        for k in 0..traj.frames {
            if k > 0 {
                filter.predict(dt).unwrap();
            }
            filter.update_markers(traj.frame(k)).unwrap();
            filter
                .predicted_markers(&mut predicted.xyz[3 * k * nm..3 * (k + 1) * nm])
                .unwrap();
            forward_kinematics(model, &mut data, filter.configuration());
            for (i, m) in model.markers.iter().enumerate() {
                rotations[k * nm + i] = data.world_R_link[m.link];
            }
        }
        (predicted, rotations)
    };
    let (predicted, rotations) = pass(&gapped);
    let (back_pred, back_rot) = pass(&gapped.reversed());
    let (back_pred, back_rot) = (back_pred.reversed(), {
        let mut r = Vec::with_capacity(back_rot.len());
        for k in (0..truth.frames).rev() {
            r.extend_from_slice(&back_rot[k * nm..(k + 1) * nm]);
        }
        r
    });
    let rms_of = |t: &lgekf_io::MarkerTrajectory, only: Option<usize>| {
        let e: Vec<f64> = gaps
            .iter()
            .filter(|g| only.is_none_or(|i| g.1 == i))
            .map(|&(k, i)| {
                let (a, b) = (t.point(k, i).unwrap(), truth.point(k, i).unwrap());
                (0..3).map(|e| (a[e] - b[e]).powi(2)).sum::<f64>()
            })
            .collect();
        (e.iter().sum::<f64>() / e.len().max(1) as f64).sqrt()
    };
    let (fwd_only, _) = gapped
        .gap_filled_in_frames(&predicted, Some(&rotations))
        .unwrap();
    let (two_way, _) = gapped
        .gap_filled_two_way(&predicted, &back_pred, Some((&rotations, &back_rot)))
        .unwrap();
    // What the CLI writes: the marker's segment carries it (eq. G3), the forward pass elsewhere.
    let segments: Vec<usize> = model.markers.iter().map(|m| m.link).collect();
    let (filled, flags) = gapped
        .gap_filled_by_segments(&predicted, Some(&rotations), &segments)
        .unwrap();
    for (name, _) in removed {
        let i = model.marker_index(name).unwrap();
        let others = segments.iter().filter(|&&l| l == segments[i]).count() - 1;
        println!(
            "  {name} ({others} other markers on its segment): forward {:.1} mm, two-way {:.1} mm, segment {:.1} mm",
            rms_of(&fwd_only, Some(i)) * 1e3,
            rms_of(&two_way, Some(i)) * 1e3,
            rms_of(&filled, Some(i)) * 1e3
        );
    }
    println!(
        "gap filling RMS: forward pass {:.1} mm, two-way {:.1} mm, segment (CLI) {:.1} mm",
        rms_of(&fwd_only, None) * 1e3,
        rms_of(&two_way, None) * 1e3,
        rms_of(&filled, None) * 1e3
    );
    let path = std::env::temp_dir().join(format!("lgekf_gapfill_{}.trc", std::process::id()));
    lgekf_io::write_trc(&filled, &path).unwrap();
    let back = read_trc(&path).unwrap();
    let _ = std::fs::remove_file(&path);
    for &(k, i) in &gaps {
        assert!(flags[k * nm + i], "removed sample flagged as filled");
    }
    let rms = rms_of(&back, None);
    println!(
        "gap filling: {} removed samples (6 markers × 0.5 s), written and read back: RMS {:.1} mm",
        gaps.len(),
        rms * 1e3
    );
    assert!(rms <= 0.010, "RMS {rms}");
}

/// IMUs below the coupled knee: the analytic IMU Jacobian (θ, ω, α), with the coupled
/// translation's t″ and t‴ terms, against central differences.
#[test]
fn coupled_knee_imu_jacobian_matches_central_differences() {
    let Some(dir) = common::shared_or_skip("data/opensim_gait2392_walk") else {
        return;
    };
    use lgekf_core::kinematics::{forward_velocities, imu_jacobians, imu_predictions};
    use lgekf_core::lie::Vec3;
    use lgekf_core::model::SensorLayout;
    let t = gait(&dir);
    let layout = SensorLayout::from_json_str(
        r#"{"imus": [
            {"name": "shank", "link": "tibia_r", "position": [0.03, -0.2, 0.02], "rpy": [0.1, 0.2, 0.3]},
            {"name": "foot", "link": "calcn_r", "position": [0.1, 0.02, 0.0]}
        ]}"#,
    )
    .unwrap();
    let model = t.osim.model.clone().with_layout(&layout).unwrap();
    let mut values = HashMap::new();
    for (k, c) in t.osim.coordinates.iter().enumerate() {
        let mid = 0.5 * (c.range.lower + c.range.upper);
        values.insert(c.name.clone(), mid + 0.1 * (k as f64).sin());
    }
    let q = t.osim.configuration_at(&values);
    let p = model.dof;
    let w: Vec<f64> = (0..p).map(|i| 1.3 * (0.7 * i as f64).sin()).collect();
    let a: Vec<f64> = (0..p).map(|i| 4.0 * (1.1 * i as f64).cos()).collect();
    let g = Vec3::new(0.0, -9.81, 0.0);
    let eval = |data: &mut Data, q: &[lgekf_core::lie::Element], w: &[f64], a: &[f64]| {
        forward_kinematics(&model, data, q);
        forward_velocities(&model, data, q, w, a);
        imu_predictions(&model, data, &g);
        let mut out: Vec<f64> = Vec::new();
        for i in 0..model.imus.len() {
            out.extend(data.gyro[i].iter());
            out.extend(data.accel[i].iter());
        }
        out
    };
    let mut data = Data::new(&model);
    eval(&mut data, &q, &w, &a);
    imu_jacobians(&model, &mut data, &g);
    let mut s = Data::new(&model);
    let h = 1e-6;
    let mut worst: f64 = 0.0;
    for (j, joint) in model.joints.iter().enumerate() {
        for k in 0..joint.dof() {
            let col = joint.offset + k;
            let mut tau = vec![0.0; joint.dof()];
            let mut at = |sg: f64| {
                tau[k] = sg * h;
                let mut qq = q.clone();
                qq[j] = qq[j].rplus(&tau);
                eval(&mut s, &qq, &w, &a)
            };
            let (pl, mi) = (at(1.0), at(-1.0));
            for r in 0..pl.len() {
                let e = ((pl[r] - mi[r]) / (2.0 * h) - data.imu_jac[(r, col)]).abs();
                if e > 1e-5 {
                    println!("theta {} row {r}: {e:.2e}", joint.name);
                }
                worst = worst.max(e);
            }
            for (block, base) in [(1, &w), (2, &a)] {
                let mut at2 = |sg: f64| {
                    let mut v = base.clone();
                    v[col] += sg * h;
                    if block == 1 {
                        eval(&mut s, &q, &v, &a)
                    } else {
                        eval(&mut s, &q, &w, &v)
                    }
                };
                let (pl, mi) = (at2(1.0), at2(-1.0));
                for r in 0..pl.len() {
                    let fd = (pl[r] - mi[r]) / (2.0 * h);
                    let e = (fd - data.imu_jac[(r, block * p + col)]).abs();
                    if e > 1e-5 {
                        println!("block {block} {} row {r}: {e:.2e}", joint.name);
                    }
                    worst = worst.max(e);
                }
            }
        }
    }
    println!("coupled knee IMUs: worst |analytic − central difference| = {worst:.2e}");
    assert!(worst < 1e-5, "{worst}");
}

/// The scaled models through `OsimModel::calibrated_urdf` and back (the URDF + layout that
/// `lgekf calibrate` writes): the coupled knee translations (`<lgekf_coupling>`), the fused joints'
/// names, the floating pelvis and the coordinate table survive, and at random OpenSim coordinates
/// every marker lands where the source model puts it, to 1e-9 m.
#[test]
fn osim_model_round_trips_through_urdf_with_coupling_and_coordinates() {
    use lgekf_core::model::{Model, UrdfOptions};
    use rand::{Rng, SeedableRng};
    for (dir, file) in [
        ("data/opensim_gait2392_walk", "subject01_simbody.osim"),
        ("data/opensim_hamner_run", "subject02_scaled.osim"),
    ] {
        let Some(d) = common::shared_or_skip(dir) else {
            return;
        };
        let src = read_osim(d.join(file)).unwrap();
        let (urdf, layout) = src.calibrated_urdf(&src.model);
        assert!(
            urdf.contains("<lgekf_coupling"),
            "{file}: no coupling written"
        );
        let opts = UrdfOptions {
            floating_base: false,
            fuse: true,
        };
        let model = Model::from_urdf_str(&urdf, &opts)
            .unwrap()
            .with_layout(&layout)
            .unwrap();
        let back = lgekf_io::osim_from_urdf_str(&urdf, model)
            .unwrap()
            .expect("coordinates written");
        assert_eq!(back.coordinates, src.coordinates, "{file}: coordinates");
        let names = |m: &Model| m.joints.iter().map(|j| j.name.clone()).collect::<Vec<_>>();
        assert_eq!(names(&back.model), names(&src.model), "{file}: joints");
        assert_eq!(
            names(&back.euler),
            names(&src.euler),
            "{file}: Euler joints"
        );
        assert_eq!(back.model.dof, src.model.dof);
        let n_coupled = |m: &Model| m.joints.iter().filter(|j| j.coupling.is_some()).count();
        assert!(n_coupled(&src.model) >= 2);
        assert_eq!(n_coupled(&back.model), n_coupled(&src.model));
        let mut rng = rand::rngs::StdRng::seed_from_u64(19);
        let (mut da, mut db) = (Data::new(&src.model), Data::new(&back.model));
        let mut worst: f64 = 0.0;
        for _ in 0..20 {
            let values: HashMap<String, f64> = src
                .coordinates
                .iter()
                .map(|c| {
                    let (lo, hi) = (c.range.lower, c.range.upper);
                    (c.name.clone(), lo + (hi - lo) * rng.gen::<f64>())
                })
                .collect();
            let (qa, qb) = (
                src.configuration_at(&values),
                back.configuration_at(&values),
            );
            forward_kinematics(&src.model, &mut da, &qa);
            marker_positions(&src.model, &mut da);
            forward_kinematics(&back.model, &mut db, &qb);
            marker_positions(&back.model, &mut db);
            for (i, mk) in src.model.markers.iter().enumerate() {
                let k = back.model.marker_index(&mk.name).unwrap();
                worst = worst.max((da.marker_world[i] - db.marker_world[k]).norm());
            }
            let (ca, cb) = (src.coordinates_of(&qa), back.coordinates_of(&qb));
            for (a, b) in ca.iter().zip(&cb) {
                assert!((a - b).abs() < 1e-9, "{file}: coordinate {a} vs {b}");
            }
        }
        println!("{file}: URDF round trip, worst marker difference {worst:.1e} m");
        assert!(worst < 1e-9, "{file}: {worst} m");
    }
}

/// Eq. G3 on a rigid body (no data needed): a marker removed for 20 frames comes back exactly
/// from three markers of its segment (Kabsch) and from two with the segment's rotation, while the
/// filter's prediction is 5 cm off; a marker alone on its segment takes the prediction with its
/// edge offsets (eq. G1).
#[test]
fn segment_gap_filling_is_exact_on_a_rigid_body() {
    use lgekf_core::lie::{Mat3, Vec3};
    let body = [
        Vec3::new(0.1, 0.0, 0.0),
        Vec3::new(0.0, 0.12, 0.0),
        Vec3::new(-0.05, 0.0, 0.08),
        Vec3::new(0.03, -0.04, 0.02),
        Vec3::new(0.0, 0.0, 0.3),
    ];
    let segments = [0, 0, 0, 0, 1];
    let frames = 60;
    let rot = |k: usize| {
        let a = 0.05 * k as f64;
        nalgebra::Rotation3::from_euler_angles(0.3 * a, -0.2 * a, a).into_inner()
    };
    let pos = |k: usize, i: usize| rot(k) * body[i] + Vec3::new(0.01 * k as f64, 0.5, 1.0);
    let mut truth = lgekf_io::MarkerTrajectory {
        labels: (0..5).map(|i| format!("m{i}")).collect(),
        rate: 100.0,
        frames,
        xyz: Vec::new(),
    };
    for k in 0..frames {
        for i in 0..5 {
            truth.xyz.extend_from_slice(pos(k, i).as_slice());
        }
    }
    // The prediction 5 cm off each marker, fixed in the segment (a misplaced model marker).
    let mut predicted = truth.clone();
    for k in 0..frames {
        for i in 0..5 {
            // Marker 3's prediction also wanders (the filter lagging): only eq. G3 is exact there.
            let wander = if i == 3 {
                0.02 * (0.3 * k as f64).sin()
            } else {
                0.0
            };
            let p = pos(k, i) + rot(k) * Vec3::new(0.05 + wander, -0.03, 0.02);
            predicted.xyz[3 * (k * 5 + i)..3 * (k * 5 + i) + 3].copy_from_slice(p.as_slice());
        }
    }
    let rotations: Vec<Mat3> = (0..frames).flat_map(|k| [rot(k); 5]).collect();
    for donors_hidden in [None, Some(1usize)] {
        let mut gapped = truth.clone();
        for k in 20..40 {
            for i in std::iter::once(3).chain(donors_hidden).chain([4]) {
                gapped.xyz[3 * (k * 5 + i)..3 * (k * 5 + i) + 3].fill(f64::NAN);
            }
        }
        // Hiding donor 1 in the gap leaves two: the segment's rotation completes them.
        let (filled, flags) = gapped
            .gap_filled_by_segments(&predicted, Some(&rotations), &segments)
            .unwrap();
        for k in 20..40 {
            assert!(flags[k * 5 + 3] && flags[k * 5 + 4]);
            let err = (Vec3::from(filled.point(k, 3).unwrap()) - pos(k, 3)).norm();
            assert!(err < 1e-9, "frame {k}: {err} m");
            // Alone on its segment: the prediction plus its (constant) edge offset, eq. G1.
            let err4 = (Vec3::from(filled.point(k, 4).unwrap()) - pos(k, 4)).norm();
            assert!(err4 < 1e-9, "frame {k}, lone marker: {err4} m");
        }
    }
    assert!(truth
        .gap_filled_by_segments(&predicted, None, &segments[..4])
        .is_err());
}

/// OpenSim IK task sets: marker weights (0 where not applied) and coordinate tasks; bad task
/// sets are clear errors.
#[test]
fn ik_task_sets_read_weights_and_coordinate_tasks() {
    use lgekf_io::osim::read_ik_tasks;
    let Some(h) = common::shared_or_skip("data/opensim_hamner_run") else {
        return;
    };
    let t = read_ik_tasks(h.join("Tasks_IK.xml")).unwrap();
    assert_eq!(t.markers.len(), 38);
    assert_eq!(t.markers["R.ASIS"], 50.0);
    assert_eq!(t.markers["Sternum"], 1.0);
    assert!(t.coordinates.is_empty());
    let dir = std::env::temp_dir().join(format!("lgekf-iktasks-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let write = |name: &str, body: &str| {
        let p = dir.join(name);
        std::fs::write(
            &p,
            format!("<IKTaskSet><objects>{body}</objects></IKTaskSet>"),
        )
        .unwrap();
        p
    };
    let ok = write(
        "ok.xml",
        "<IKMarkerTask name=\"A\"><apply>false</apply><weight>7</weight></IKMarkerTask>\
         <IKCoordinateTask name=\"knee\"><apply>true</apply><weight>5</weight>\
         <value_type>manual_value</value_type><value>0.25</value></IKCoordinateTask>\
         <IKCoordinateTask name=\"hip\"><weight>2</weight></IKCoordinateTask>\
         <IKCoordinateTask name=\"off\"><apply>false</apply></IKCoordinateTask>",
    );
    let t = read_ik_tasks(&ok).unwrap();
    assert_eq!(t.markers["A"], 0.0);
    assert_eq!(t.coordinates["knee"], (5.0, Some(0.25)));
    assert_eq!(t.coordinates["hip"], (2.0, None));
    assert!(!t.coordinates.contains_key("off"));
    for (name, body, needle) in [
        (
            "file.xml",
            "<IKCoordinateTask name=\"k\"><value_type>from_file</value_type></IKCoordinateTask>",
            "from_file",
        ),
        (
            "neg.xml",
            "<IKMarkerTask name=\"A\"><weight>-1</weight></IKMarkerTask>",
            "negative weight",
        ),
        ("empty.xml", "", "no <IKMarkerTask>"),
    ] {
        let e = read_ik_tasks(write(name, body)).unwrap_err().to_string();
        assert!(e.contains(needle), "{e}");
    }
    std::fs::remove_dir_all(&dir).ok();
}

/// Marker placement solves the static pose with the markers as they are (the weight-0 ones left
/// out) and only then moves the markers: on a synthetic static of the gait2392 model with two
/// markers displaced, the pose comes back and exactly those two markers move, by their offsets.
#[test]
fn marker_placement_solves_the_pose_then_moves_the_markers() {
    let Some(g) = common::shared_or_skip("data/opensim_gait2392_walk") else {
        return;
    };
    let osim = read_osim(g.join("subject01_simbody.osim")).unwrap();
    let truth: HashMap<String, f64> = [
        ("pelvis_rotation", 0.4),
        ("pelvis_tilt", -0.05),
        ("pelvis_tx", 0.5),
        ("pelvis_ty", 0.95),
        ("hip_flexion_r", 0.15),
        ("knee_angle_r", -0.3),
        ("hip_flexion_l", -0.1),
        ("ankle_angle_l", 0.1),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_string(), v))
    .collect();
    let q = osim.configuration_at(&truth);
    let model = &osim.model;
    let mut data = Data::new(model);
    forward_kinematics(model, &mut data, &q);
    marker_positions(model, &mut data);
    let shift: HashMap<&str, nalgebra::Vector3<f64>> = HashMap::from([
        ("R.Thigh.Front", nalgebra::Vector3::new(0.03, 0.0, 0.0)),
        ("L.Shank.Front", nalgebra::Vector3::new(0.0, 0.02, 0.01)),
    ]);
    let mut xyz = Vec::new();
    for (m, p) in model.markers.iter().zip(&data.marker_world) {
        let p = p + shift.get(m.name.as_str()).copied().unwrap_or_default();
        xyz.extend_from_slice(&[p.x, p.y, p.z]);
    }
    let labels = model.markers.iter().map(|m| m.name.clone()).collect();
    let st = lgekf_io::MarkerTrajectory::new(labels, 100.0, 1, xyz).unwrap();
    let options = lgekf_io::osim::PlacementOptions {
        weights: shift.keys().map(|k| (k.to_string(), 0.0)).collect(),
        prior_weight: 0.0,
        ..Default::default()
    };
    let (placed, report) = osim.place_markers(&st, &options).unwrap();
    println!(
        "synthetic placement: {} moved, fit {:.2e} m, {} iterations",
        report.moved, report.rms[1], report.iterations
    );
    for (c, v) in osim.coordinates.iter().zip(&report.pose) {
        let want = truth.get(&c.name).copied().unwrap_or(c.default);
        assert!((v - want).abs() < 1e-6, "{}: {v} vs {want}", c.name);
    }
    for (a, b) in placed.model.markers.iter().zip(&model.markers) {
        let moved = (a.position - b.position).norm();
        let want = shift.get(a.name.as_str()).map_or(0.0, |s| s.norm());
        assert!(
            (moved - want).abs() < 1e-6,
            "{} moved {moved} m, want {want}",
            a.name
        );
    }
    assert!((report.largest_move - 0.03).abs() < 1e-6);
    let bad = lgekf_io::osim::PlacementOptions {
        huber: 0.0,
        ..Default::default()
    };
    assert!(osim.place_markers(&st, &bad).is_err());
    let bad = lgekf_io::osim::PlacementOptions {
        coordinate_tasks: HashMap::from([("nope".to_string(), (1.0, None))]),
        ..Default::default()
    };
    let e = osim.place_markers(&st, &bad).unwrap_err().to_string();
    assert!(e.contains("'nope'"), "{e}");
}
