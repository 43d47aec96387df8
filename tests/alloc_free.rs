//! The hot path allocates nothing: forward kinematics with every Jacobian, and the filter's
//! predict + marker update + IMU update in steady state, counted by a global allocator.

mod common;

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;

use common::*;
use lgekf_core::filter::FilterConfig;
use lgekf_core::kinematics::*;
use lgekf_core::lie::Vec3;
use lgekf_core::model::{EulerOrder, Model};

struct Counting;

static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::SeqCst);
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::SeqCst);
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// Allocations made by `f`.
fn count(f: impl FnOnce()) -> usize {
    let before = ALLOCATIONS.load(Ordering::SeqCst);
    f();
    ALLOCATIONS.load(Ordering::SeqCst) - before
}

/// The 48-dof human with a floating base, its IMUs, and one marker per link.
fn human() -> Model {
    human48_with_markers(&[[0.03, 0.04, 0.05]])
}

#[test]
fn kinematics_and_filter_steps_allocate_nothing() {
    let Some(_) = common::shared_or_skip("data/human_urdf_robotology") else {
        return;
    };
    for model in [human(), human().euler(EulerOrder::XYZ)] {
        let model = Arc::new(model);
        let mut data = Data::new(&model);
        let q = model.zero_configuration();
        let (w, a) = (vec![0.1; model.dof], vec![0.2; model.dof]);
        let g = Vec3::new(0.0, 0.0, -9.81);
        let n = count(|| {
            forward_kinematics(&model, &mut data, &q);
            marker_positions(&model, &mut data);
            marker_jacobians(&model, &mut data);
            forward_velocities(&model, &mut data, &q, &w, &a);
            imu_predictions(&model, &mut data, &g);
            imu_jacobians(&model, &mut data, &g);
        });
        assert_eq!(n, 0, "kinematics allocated {n} times");

        for iterations in [1, 3] {
            let mut f = filter(
                &model,
                FilterConfig {
                    marker_iterations: iterations,
                    ..FilterConfig::default()
                },
            );
            let mut z = markers_at(&model, &q);
            z[0] = f64::NAN; // an occluded marker is part of the steady state
            let gyro = vec![0.0; 3 * model.imus.len()];
            let accel: Vec<f64> = (0..model.imus.len())
                .flat_map(|_| [0.0, 0.0, 9.81])
                .collect();
            for _ in 0..3 {
                f.predict(0.01).unwrap();
                f.update_markers(&z).unwrap();
                f.update_imu(&gyro, &accel).unwrap();
            }
            let mut out = vec![0.0; z.len()];
            let mut rots = vec![lgekf_core::lie::Mat3::identity(); model.lie_joint_names.len()];
            let n = count(|| {
                for _ in 0..10 {
                    f.predict(0.01).unwrap();
                    f.update_markers(&z).unwrap();
                    f.update_imu(&gyro, &accel).unwrap();
                    f.predicted_markers(&mut out).unwrap();
                    f.joint_rotations(&mut rots).unwrap();
                }
            });
            println!(
                "{:?} model ({} dof, {} markers, {} IMUs), {iterations} marker iteration(s): {n} allocations in 10 steady-state frames",
                model.representation,
                model.dof,
                model.markers.len(),
                model.imus.len()
            );
            assert_eq!(n, 0, "filter frames allocated {n} times");
        }
    }
}
