//! Calibration recovers a known subject: the built-in template with every joint centre moved
//! (segment lengths ×0.88–1.12, 1–2 cm across the bone) and every marker moved 1–2 cm, seen in
//! 40 random poses with 1 mm noise. Also: the URDF + layout a calibration writes read back to
//! the same forward kinematics (built-in and a CMU ASF skeleton, whose joints carry `post`
//! rotations).

mod common;

use lgekf_core::calibrate::{calibrate, CalibrationOptions};
use lgekf_core::kinematics::{forward_kinematics, marker_positions, Data};
use lgekf_core::lie::{Element, Vec3, SE3, SO2, SO3};
use lgekf_core::model::{builtin, JointKind, Model, UrdfOptions};
use rand::{Rng, SeedableRng};
use rand_distr::{Distribution, Normal};

fn random_pose(model: &Model, rng: &mut impl Rng) -> Vec<Element> {
    model
        .joints
        .iter()
        .map(|j| match j.kind {
            JointKind::Floating => Element::SE3(SE3::new(
                SO3::exp(&Vec3::new(0.0, 0.0, rng.gen_range(-3.0..3.0))),
                Vec3::new(rng.gen_range(-1.0..1.0), rng.gen_range(-1.0..1.0), 1.0),
            )),
            JointKind::Spherical => Element::SO3(SO3::exp(&Vec3::new(
                rng.gen_range(-0.6..0.6),
                rng.gen_range(-0.6..0.6),
                rng.gen_range(-0.6..0.6),
            ))),
            JointKind::Revolute { .. } => Element::SO2(SO2::exp(rng.gen_range(0.0..1.2))),
            _ => Element::R(0.0),
        })
        .collect()
}

fn markers(model: &Model, q: &[Element]) -> Vec<f64> {
    let mut data = Data::new(model);
    forward_kinematics(model, &mut data, q);
    marker_positions(model, &mut data);
    data.marker_world
        .iter()
        .flat_map(|p| [p.x, p.y, p.z])
        .collect()
}

#[test]
fn calibration_recovers_a_known_subject_from_noisy_random_poses() {
    let template = builtin::full_body();
    let mut rng = rand::rngs::StdRng::seed_from_u64(7);
    let mut subject = template.clone();
    for j in subject.joints.iter_mut() {
        let t = j.origin.t;
        if j.parent != 0 && t.norm() > 0.0 {
            let across = Vec3::new(
                rng.gen_range(-1.0..1.0),
                rng.gen_range(-1.0..1.0),
                rng.gen_range(-1.0..1.0),
            );
            let across = (across - t * (across.dot(&t) / t.norm_squared())).normalize()
                * rng.gen_range(0.01..0.02);
            j.origin.t = t * rng.gen_range(0.88..1.12) + across;
        }
    }
    for m in subject.markers.iter_mut() {
        let d = Vec3::new(
            rng.gen_range(-1.0..1.0),
            rng.gen_range(-1.0..1.0),
            rng.gen_range(-1.0..1.0),
        );
        m.position += d.normalize() * rng.gen_range(0.01..0.02);
    }
    let noise = Normal::new(0.0, 0.001).unwrap();
    let frames: Vec<Vec<f64>> = (0..40)
        .map(|_| {
            let q = random_pose(&subject, &mut rng);
            markers(&subject, &q)
                .into_iter()
                .map(|v| v + noise.sample(&mut rng))
                .collect()
        })
        .collect();
    let c = calibrate(&template, &frames, &CalibrationOptions::default()).unwrap();
    println!(
        "mean residual {:.2} → {:.2} mm in {} iterations",
        c.mean_before * 1e3,
        c.mean_after * 1e3,
        c.iterations
    );
    assert!(
        c.mean_before > 0.01,
        "the template fits the subject already: {}",
        c.mean_before
    );
    // The mean norm of 3-D N(0, 1 mm²) noise is 1.6 mm; a fit explains a little of it.
    assert!(
        c.mean_after < 0.0018,
        "calibrated residual {} m",
        c.mean_after
    );
    assert!(c.poorly_fitting.is_empty(), "{:?}", c.poorly_fitting);
    // Segment lengths (‖t_j‖, the bone up to each joint) come back; a hinge's centre along its
    // own axis does not (moving it moves the child's markers rigidly: a gauge freedom the
    // marker prior settles), so the positions themselves are only checked loosely.
    let mut worst_length = 0.0f64;
    let mut worst_centre = 0.0f64;
    for (j, joint) in c.model.joints.iter().enumerate() {
        if joint.parent == 0 || joint.origin.t.norm() == 0.0 {
            continue;
        }
        let truth = subject.joints[j].origin.t;
        let length = (joint.origin.t.norm() - truth.norm()).abs() / truth.norm();
        let centre = (joint.origin.t - truth).norm();
        println!(
            "{}: length {:.1} %, centre {:.1} mm",
            joint.name,
            length * 100.0,
            centre * 1e3
        );
        worst_length = worst_length.max(length);
        worst_centre = worst_centre.max(centre);
    }
    assert!(
        worst_length < 0.05,
        "a segment length is {:.1} % off",
        worst_length * 100.0
    );
    assert!(
        worst_centre < 0.03,
        "a joint centre is {worst_centre} m off"
    );
}

#[test]
fn bad_frames_are_refused_with_a_clear_error() {
    let template = builtin::full_body();
    let m = template.markers.len();
    let err = calibrate(
        &template,
        &[vec![0.0; 3 * m - 1]],
        &CalibrationOptions::default(),
    )
    .unwrap_err();
    assert!(err.to_string().contains("expected"), "{err}");
    let err = calibrate(
        &template,
        &[vec![f64::INFINITY; 3 * m]],
        &CalibrationOptions::default(),
    )
    .unwrap_err();
    assert!(err.to_string().contains("inf"), "{err}");
    let err = calibrate(
        &template,
        &[vec![f64::NAN; 3 * m]],
        &CalibrationOptions::default(),
    )
    .unwrap_err();
    assert!(err.to_string().contains("frames show"), "{err}");
    let bad = CalibrationOptions {
        huber: -1.0,
        ..CalibrationOptions::default()
    };
    let err = calibrate(&template, &[vec![0.0; 3 * m]], &bad).unwrap_err();
    assert!(err.to_string().contains("huber"), "{err}");
    let bad = CalibrationOptions {
        cluster_rotation_prior: 0.0,
        ..CalibrationOptions::default()
    };
    let err = calibrate(&template, &[vec![0.0; 3 * m]], &bad).unwrap_err();
    assert!(err.to_string().contains("cluster_rotation_prior"), "{err}");
    let err =
        lgekf_core::calibrate::calibrate_trials(&template, &[], &Default::default()).unwrap_err();
    assert!(err.to_string().contains("frames show"), "{err}");
}

fn round_trip(model: &Model) {
    let (urdf, layout) = model.to_urdf();
    let back = Model::from_urdf_str(&urdf, &UrdfOptions::default())
        .unwrap()
        .with_layout(&layout)
        .unwrap();
    assert_eq!(back.dof, model.dof);
    let mut rng = rand::rngs::StdRng::seed_from_u64(3);
    // Same joint order and kinds (extra fixed `__post` joints aside): map by name.
    for _ in 0..5 {
        let q = random_pose(model, &mut rng);
        let qb: Vec<Element> = back
            .joints
            .iter()
            .map(|j| match model.joint_index(&j.name) {
                Some(i) => q[i],
                None => Element::R(0.0),
            })
            .collect();
        let (a, b) = (markers(model, &q), markers(&back, &qb));
        let err = a
            .iter()
            .zip(&b)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f64::max);
        assert!(
            err < 1e-9,
            "{}: URDF round trip moves a marker by {err} m",
            model.name
        );
    }
}

#[test]
fn written_urdf_and_layout_read_back_to_the_same_kinematics() {
    round_trip(&builtin::full_body());
    let Some(dir) = common::shared_or_skip("data/cmu_asf_amc") else {
        return;
    };
    let skel = lgekf_io::read_asf(dir.join("terryum_athletic/10.asf")).unwrap();
    let layout = lgekf_io::cmu_marker_layout(&skel).unwrap();
    round_trip(&skel.lie_model().unwrap().with_layout(&layout).unwrap());
}
