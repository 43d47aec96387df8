use lgekf_core::filter::{Filter, FilterConfig, MarkerStatus};
use lgekf_experiments::cmu::{simulate_markers, start_velocity, SEQUENCES};
use lgekf_io::{cmu_marker_layout, read_amc, read_asf};
use std::sync::Arc;
const DATA: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../../../shared/data/cmu_asf_amc"
);
fn main() {
    let a: Vec<String> = std::env::args().collect();
    let k: usize = a[1].parse().unwrap();
    let step: usize = a[2].parse().unwrap();
    let seed: u64 = a[3].parse().unwrap();
    let (_, asf, amc) = SEQUENCES[k];
    let skel = read_asf(format!("{DATA}/{asf}")).unwrap();
    let motion = read_amc(format!("{DATA}/{amc}"), &skel).unwrap();
    let layout = cmu_marker_layout(&skel).unwrap();
    let lie = Arc::new(skel.lie_model().unwrap().with_layout(&layout).unwrap());
    let truth: Vec<_> = (0..motion.frames)
        .map(|k| motion.configuration(&lie, k).unwrap())
        .collect();
    let w0 = start_velocity(&lie, &truth, motion.rate);
    let (t, z) = simulate_markers(&lie, &truth, 0.001, seed).unwrap();
    let mut f = Filter::new(
        lie.clone(),
        FilterConfig {
            marker_std: 0.001,
            ..Default::default()
        },
    )
    .unwrap();
    f.set_state(&truth[0], &w0, &vec![0.0; lie.dof], None)
        .unwrap();
    let m = lie.markers.len();
    let mut pred = vec![0.0; 3 * m];
    for kk in (0..z.len()).step_by(step) {
        if kk > 0 {
            f.predict(step as f64 / motion.rate).unwrap();
        }
        let used = f.update_markers(&z[kk]).unwrap();
        f.predicted_markers(&mut pred).unwrap();
        let mae: f64 = (0..m)
            .map(|i| {
                ((0..3)
                    .map(|e| (pred[3 * i + e] - t[kk][3 * i + e]).powi(2))
                    .sum::<f64>())
                .sqrt()
            })
            .sum::<f64>()
            / m as f64
            * 1000.0;
        let rej: Vec<&str> = (0..m)
            .filter(|&i| f.marker_status()[i] == MarkerStatus::Rejected)
            .map(|i| lie.markers[i].name.as_str())
            .collect();
        let maxnis = f.marker_nis().iter().cloned().fold(0.0, f64::max);
        println!(
            "{kk} used {used} mae {mae:.2} maxnis {maxnis:.1} rel {} nf {:?} rej {:?}",
            f.gate_suspended(),
            f.noise_factors(),
            rej
        );
    }
}
