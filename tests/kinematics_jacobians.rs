//! Analytic Jacobians of kinematics/ (markers, gyroscope, accelerometer w.r.t. θ, ω, α) against
//! central differences on the group, on the 48-dof robotology human (its 34 `<sensor>` frames as
//! 17 IMUs plus one marker per link) in its fused Lie form and its Euler form; and Lie/Euler
//! agreement of the same motion.

mod common;

use common::*;
use lgekf_core::kinematics::*;
use lgekf_core::lie::{Element, Vec3, SE3, SO2, SO3};
use lgekf_core::model::{EulerOrder, JointKind, Model, SensorLayout, UrdfOptions};
use nalgebra::DMatrix;
use rand::rngs::StdRng;
use rand::Rng;

const GRAVITY: [f64; 3] = [0.0, 0.0, -9.81];

/// The 48-dof human with a floating base, fused, plus one marker per link at a fixed offset.
fn human_lie() -> Model {
    let path = data_path("human_urdf_robotology/humanSubject01_48dof.urdf");
    let opts = UrdfOptions {
        floating_base: true,
        fuse: true,
    };
    let model = Model::from_urdf_file(&path, &opts).expect("48-dof URDF loads");
    let markers: Vec<String> = model
        .links
        .iter()
        .skip(1)
        .enumerate()
        .map(|(i, l)| {
            let s = (i as f64 * 0.7).sin();
            format!(
                r#"{{"name": "M_{}", "link": "{}", "position": [{:.4}, {:.4}, {:.4}]}}"#,
                l.name,
                l.name,
                0.05 * s,
                0.04,
                0.03 + 0.02 * s
            )
        })
        .collect();
    let layout =
        SensorLayout::from_json_str(&format!(r#"{{"markers": [{}]}}"#, markers.join(","))).unwrap();
    model.with_layout(&layout).expect("markers apply")
}

/// Random element of a factor; `scale` sets the rotation angle (near π when `near_pi`).
fn element(kind: &JointKind, r: &mut StdRng, scale: f64, near_pi: bool) -> Element {
    let unit = |r: &mut StdRng| {
        Vec3::new(
            r.gen_range(-1.0..1.0),
            r.gen_range(-1.0..1.0),
            r.gen_range(-1.0..1.0),
        )
        .normalize()
    };
    let angle = |r: &mut StdRng| {
        if near_pi {
            std::f64::consts::PI - 1e-7
        } else {
            scale * r.gen_range(-1.0..1.0)
        }
    };
    match kind {
        JointKind::Fixed => Element::R(0.0),
        JointKind::Revolute { .. } => Element::SO2(SO2::exp(angle(r))),
        JointKind::Prismatic { .. } => Element::R(scale * r.gen_range(-1.0..1.0)),
        JointKind::Spherical => Element::SO3(SO3::exp(&(unit(r) * angle(r)))),
        JointKind::Floating => {
            let t = Vec3::new(
                r.gen_range(-1.0..1.0),
                r.gen_range(-1.0..1.0),
                r.gen_range(-1.0..1.0),
            ) * scale.min(1.0);
            Element::SE3(SE3::new(SO3::exp(&(unit(r) * angle(r))), t))
        }
    }
}

/// A state: configuration, ω, α.
struct State {
    q: Vec<Element>,
    w: Vec<f64>,
    a: Vec<f64>,
}

fn state(model: &Model, seed: u64, scale: f64, near_pi: bool) -> State {
    let mut r = rng(seed);
    let q = model
        .joints
        .iter()
        .map(|j| element(&j.kind, &mut r, scale, near_pi))
        .collect();
    let vel_scale = 1.0;
    let w = (0..model.dof)
        .map(|_| vel_scale * r.gen_range(-1.5..1.5))
        .collect();
    let a = (0..model.dof)
        .map(|_| vel_scale * r.gen_range(-5.0..5.0))
        .collect();
    State { q, w, a }
}

/// Stacked outputs [markers; gyro/accel per IMU] and the analytic Jacobians.
fn evaluate(model: &Model, data: &mut Data, s: &State) -> Vec<f64> {
    let g = Vec3::from(GRAVITY);
    forward_kinematics(model, data, &s.q);
    marker_positions(model, data);
    forward_velocities(model, data, &s.q, &s.w, &s.a);
    imu_predictions(model, data, &g);
    let mut out: Vec<f64> = data
        .marker_world
        .iter()
        .flat_map(|p| [p.x, p.y, p.z])
        .collect();
    for i in 0..model.imus.len() {
        out.extend(data.gyro[i].iter());
        out.extend(data.accel[i].iter());
    }
    out
}

/// Checks analytic against central-difference Jacobians; returns the worst relative error.
fn check(model: &Model, s: &State, label: &str) -> f64 {
    let p = model.dof;
    let (nm, ni) = (3 * model.markers.len(), 6 * model.imus.len());
    let mut data = Data::new(model);
    evaluate(model, &mut data, s);
    marker_jacobians(model, &mut data);
    imu_jacobians(model, &mut data, &Vec3::from(GRAVITY));
    let h = 1e-6;
    let mut fd_marker = DMatrix::zeros(nm, p);
    let mut fd_imu = DMatrix::zeros(ni, 3 * p);
    let mut scratch = Data::new(model);
    for (j, joint) in model.joints.iter().enumerate() {
        for k in 0..joint.dof() {
            let col = joint.offset + k;
            let mut tau = vec![0.0; joint.dof()];
            let mut eval_at = |sign: f64| {
                tau[k] = sign * h;
                let mut q = s.q.clone();
                q[j] = q[j].rplus(&tau);
                evaluate(
                    model,
                    &mut scratch,
                    &State {
                        q,
                        w: s.w.clone(),
                        a: s.a.clone(),
                    },
                )
            };
            let (plus, minus) = (eval_at(1.0), eval_at(-1.0));
            for r in 0..nm {
                fd_marker[(r, col)] = (plus[r] - minus[r]) / (2.0 * h);
            }
            for r in 0..ni {
                fd_imu[(r, col)] = (plus[nm + r] - minus[nm + r]) / (2.0 * h);
            }
        }
    }
    for block in 1..3 {
        for c in 0..p {
            let eval_at = |sign: f64, scratch: &mut Data| {
                let mut st = State {
                    q: s.q.clone(),
                    w: s.w.clone(),
                    a: s.a.clone(),
                };
                if block == 1 {
                    st.w[c] += sign * h
                } else {
                    st.a[c] += sign * h
                }
                evaluate(model, scratch, &st)
            };
            let (plus, minus) = (eval_at(1.0, &mut scratch), eval_at(-1.0, &mut scratch));
            for r in 0..ni {
                fd_imu[(r, block * p + c)] = (plus[nm + r] - minus[nm + r]) / (2.0 * h);
            }
        }
    }
    let rel = |a: &DMatrix<f64>, b: &DMatrix<f64>| (a - b).amax() / a.amax().max(1.0);
    let (em, ei) = (
        rel(&data.marker_jac, &fd_marker),
        rel(&data.imu_jac, &fd_imu),
    );
    println!("{label}: marker Jacobian rel. error {em:.2e}, IMU Jacobian rel. error {ei:.2e}");
    em.max(ei)
}

fn check_all_states(model: &Model, name: &str) {
    let cases = [
        ("identity", 0.0, false),
        ("angles ~1e-8", 1e-8, false),
        ("within 1e-7 of pi", 1.0, true),
        ("random", std::f64::consts::PI, false),
    ];
    for (seed, (label, scale, near_pi)) in cases.iter().enumerate() {
        for rep in 0..2 {
            let s = state(model, 100 * seed as u64 + rep, *scale, *near_pi);
            let err = check(model, &s, &format!("{name}, {label} #{rep}"));
            assert!(err <= 1e-6, "{name} {label}: relative error {err}");
        }
    }
}

#[test]
fn jacobians_match_central_differences_on_the_lie_form() {
    let Some(_) = common::shared_or_skip("data/human_urdf_robotology") else {
        return;
    };
    let model = human_lie();
    assert_eq!(model.imus.len(), 17);
    check_all_states(&model, "48-dof Lie");
}

#[test]
fn jacobians_match_central_differences_on_the_euler_form() {
    let Some(_) = common::shared_or_skip("data/human_urdf_robotology") else {
        return;
    };
    let model = human_lie().euler(EulerOrder::XYZ);
    check_all_states(&model, "48-dof Euler");
}

/// Lie-form state with the same motion as an Euler-form state, read off the Euler kinematics:
/// for each Lie joint with parent P and child C and moving frame `R_F = R_C·postᵀ`,
/// `ω = R_Fᵀ(w_C − w_P)`, `α = R_Fᵀ(ẇ_C − ẇ_P − w_P × (w_C − w_P))`; floating joints also get
/// `v = R_Fᵀ·V` and `v̇ = R_Fᵀ·A − w × v` from the relative linear velocity/acceleration.
fn lie_state_from_euler(lie: &Model, euler: &Model, s: &State) -> State {
    let mut d = Data::new(euler);
    forward_kinematics(euler, &mut d, &s.q);
    forward_velocities(euler, &mut d, &s.q, &s.w, &s.a);
    let q = euler.configuration_to_lie(lie, &s.q);
    let (mut w, mut a) = (vec![0.0; lie.dof], vec![0.0; lie.dof]);
    for joint in &lie.joints {
        let pl = euler.link_index(&lie.links[joint.parent].name).unwrap();
        let cl = euler.link_index(&lie.links[joint.child].name).unwrap();
        let rf = d.world_R_link[cl] * joint.post.transpose();
        let (wp, wc) = (d.link_w[pl], d.link_w[cl]);
        let rel_w = wc - wp;
        let rel_dw = d.link_dw[cl] - d.link_dw[pl] - wp.cross(&rel_w);
        let o = joint.offset;
        match &joint.kind {
            JointKind::Revolute { axis } => {
                let u = rf * axis;
                w[o] = u.dot(&rel_w);
                a[o] = u.dot(&rel_dw);
            }
            JointKind::Spherical => {
                let (bw, ba) = (rf.transpose() * rel_w, rf.transpose() * rel_dw);
                w[o..o + 3].copy_from_slice(bw.as_slice());
                a[o..o + 3].copy_from_slice(ba.as_slice());
            }
            JointKind::Floating => {
                let r = d.world_p_link[cl] - d.world_p_link[pl];
                let vrel = d.link_v[cl] - d.link_v[pl] - wp.cross(&r);
                let arel = d.link_a[cl]
                    - d.link_a[pl]
                    - d.link_dw[pl].cross(&r)
                    - wp.cross(&wp.cross(&r))
                    - 2.0 * wp.cross(&vrel);
                let (bw, ba) = (rf.transpose() * rel_w, rf.transpose() * rel_dw);
                let bv = rf.transpose() * vrel;
                let bdv = rf.transpose() * arel - bw.cross(&bv);
                w[o..o + 3].copy_from_slice(bv.as_slice());
                w[o + 3..o + 6].copy_from_slice(bw.as_slice());
                a[o..o + 3].copy_from_slice(bdv.as_slice());
                a[o + 3..o + 6].copy_from_slice(ba.as_slice());
            }
            JointKind::Prismatic { .. } | JointKind::Fixed => {}
        }
    }
    State { q, w, a }
}

#[test]
fn lie_and_euler_forms_predict_the_same_markers_and_imus() {
    let Some(_) = common::shared_or_skip("data/human_urdf_robotology") else {
        return;
    };
    let lie = human_lie();
    let euler = lie.euler(EulerOrder::XYZ);
    for seed in 0..5 {
        let se = state(&euler, 900 + seed, 1.2, false);
        let sl = lie_state_from_euler(&lie, &euler, &se);
        let (mut de, mut dl) = (Data::new(&euler), Data::new(&lie));
        let (oe, ol) = (evaluate(&euler, &mut de, &se), evaluate(&lie, &mut dl, &sl));
        let nm = 3 * lie.markers.len();
        let dm = (0..nm).map(|i| (oe[i] - ol[i]).abs()).fold(0.0, f64::max);
        let di = (nm..oe.len())
            .map(|i| (oe[i] - ol[i]).abs())
            .fold(0.0, f64::max);
        println!("seed {seed}: max marker difference {dm:.2e} m, max IMU difference {di:.2e} (rad/s, m/s²)");
        assert!(dm <= 1e-12, "markers differ by {dm}");
        assert!(di <= 1e-10, "IMU predictions differ by {di}");
    }
}
