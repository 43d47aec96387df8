//! DESIGN §5.1 (paper IV.A, Figs. 3–4): one spherical joint driven through gimbal lock.
//! LG-EKF stays on the truth; the Euler EKF (and the UKF) lose track near the lock.
//!
//! The bounds come from the measured distribution over 20 marker layouts (seeds 0–19 of
//! `lgekf_experiments::paper::gimbal_markers`; `cargo run --release -p lgekf-experiments --bin
//! paper` prints it), with a margin of about 2× around the measured range: a baseline that
//! tracks better (the lock no longer matters) or worse (e.g. a wrong Jacobian sign, a lost reset)
//! fails them.

use lgekf_experiments::paper::{run_gimbal, Baseline, Setting, LOST_DF};

/// Max D_F of every seed, sorted, and how many lost track (D_F > 0.5 at some step).
fn distribution(setting: Setting, baseline: Baseline) -> (Vec<f64>, usize) {
    let mut m: Vec<f64> = (0..20)
        .map(|s| run_gimbal(setting, baseline, s).max_df)
        .collect();
    m.sort_by(f64::total_cmp);
    let lost = m.iter().filter(|&&d| d > LOST_DF).count();
    println!(
        "{setting:?} {}: lost {lost}/20, max D_F min {:.2e} median {:.2e} max {:.2e}",
        baseline.name(),
        m[0],
        m[10],
        m[19]
    );
    (m, lost)
}

/// Paper settings (noise-free markers, σ 0.01 m, P₀ = I, jerk 1e6, fixed noise, no gate).
/// Measured: LG-EKF 1.5e-4…1.05e-3; Euler EKF 6.7e-3…2.0e-2, never lost; UKF 2n+1 (κ = 4.5)
/// lost 4/20, median 0.32; UKF 2n lost 7/20, median 0.44. The paper's "the EKF is unable to
/// track" does not reproduce with noise-free markers (the Euler EKF crosses the exact lock with
/// D_F ≤ 0.02, 1.1°), nor "the UKF is better than the EKF" (it is worse here).
#[test]
fn paper_settings_lie_ekf_on_the_truth_euler_ekf_off_by_tens_ukf_loses_track() {
    let (lie, lie_lost) = distribution(Setting::Paper, Baseline::LieEkf);
    let (euler, euler_lost) = distribution(Setting::Paper, Baseline::EulerEkf);
    let (ukf, ukf_lost) = distribution(Setting::Paper, Baseline::EulerUkf2n1);
    let (ukf2n, ukf2n_lost) = distribution(Setting::Paper, Baseline::EulerUkf2n);
    assert_eq!(lie_lost, 0);
    assert!(lie[19] <= 2e-3, "LG-EKF worst max D_F {}", lie[19]);
    assert_eq!(euler_lost, 0, "Euler EKF lost track");
    assert!(
        euler[0] >= 3e-3 && euler[19] <= 4e-2,
        "Euler EKF max D_F outside [3e-3, 4e-2]: {:.2e}…{:.2e}",
        euler[0],
        euler[19]
    );
    assert!(
        euler[10] >= 10.0 * lie[10],
        "Euler EKF median {:.2e} not 10× LG-EKF median {:.2e}",
        euler[10],
        lie[10]
    );
    for (name, d, lost) in [("2n+1", &ukf, ukf_lost), ("2n", &ukf2n, ukf2n_lost)] {
        assert!(
            (2..=12).contains(&lost),
            "UKF {name} lost {lost}/20 (measured 4 and 7)"
        );
        assert!(
            d[10] >= 0.15 && d[10] <= 1.0,
            "UKF {name} median max D_F {:.3}",
            d[10]
        );
    }
}

/// The project's former test settings (σ 1e-4, jerk 1e4, P₀ = 1e-6·I, the library's adaptation,
/// gate and re-initialisation on). Measured: LG-EKF 6.7e-6…2.1e-4, Euler EKF 1.8e-3…4.9e-3,
/// UKF (either set) 1.7e-3…4.8e-3; nobody loses track.
#[test]
fn project_settings_euler_and_ukf_stay_within_a_band_ten_times_above_lie_ekf() {
    let (lie, _) = distribution(Setting::Project, Baseline::LieEkf);
    assert!(lie[19] <= 5e-4, "LG-EKF worst max D_F {}", lie[19]);
    for b in [
        Baseline::EulerEkf,
        Baseline::EulerUkf2n,
        Baseline::EulerUkf2n1,
    ] {
        let (d, lost) = distribution(Setting::Project, b);
        assert_eq!(lost, 0, "{} lost track", b.name());
        assert!(
            d[0] >= 9e-4 && d[19] <= 1e-2,
            "{} max D_F outside [9e-4, 1e-2]: {:.2e}…{:.2e}",
            b.name(),
            d[0],
            d[19]
        );
        assert!(
            d[10] >= 10.0 * lie[10],
            "{} median not 10× LG-EKF's",
            b.name()
        );
    }
}
