use lgekf_core::filter::FilterConfig;
use lgekf_experiments::paper::*;
fn main() {
    let args: Vec<String> = std::env::args().collect();
    if args.get(1).map(String::as_str) == Some("sweep") {
        for jerk in [1e2, 1e4, 1e5, 1e6, 1e7] {
            for sigma in [1e-4, 1e-3, 1e-2] {
                let mut line = format!("jerk {jerk:.0e} σ {sigma:.0e}:");
                for b in Baseline::ALL {
                    let mut c = gimbal_config(Setting::Paper, b);
                    c.jerk_rotation = jerk;
                    c.marker_std = sigma;
                    let maxes: Vec<f64> = (0..20)
                        .map(|s| run_gimbal_with(c.clone(), b, s).max_df)
                        .collect();
                    let lost = maxes.iter().filter(|&&d| d > LOST_DF).count();
                    let mut m = maxes.clone();
                    m.sort_by(f64::total_cmp);
                    line += &format!(
                        "  {} lost {lost}/20 med {:.3} min {:.3}",
                        b.name(),
                        m[10],
                        m[0]
                    );
                }
                println!("{line}");
            }
        }
        let _ = FilterConfig::default();
    }
    if args.get(1).map(String::as_str) == Some("gdist") {
        for setting in [Setting::Paper, Setting::Project] {
            for b in Baseline::ALL {
                let mut m: Vec<f64> = (0..20).map(|s| run_gimbal(setting, b, s).max_df).collect();
                let lost = m.iter().filter(|&&d| d > LOST_DF).count();
                m.sort_by(f64::total_cmp);
                println!(
                    "{setting:?} {}: lost {lost}/20 sorted max D_F {:?}",
                    b.name(),
                    m.iter().map(|v| format!("{v:.2e}")).collect::<Vec<_>>()
                );
            }
        }
    }
    if args.get(1).map(String::as_str) == Some("obs2") {
        for jerk in [1.0] {
            for sigma in [1e-2] {
                let (mut c, _) = observability_config(Setting::Paper, 1);
                c.jerk_rotation = jerk;
                c.marker_std = sigma;
                let mut conv = 0;
                let mut conv10 = 0;
                for seed in 1..=30u64 {
                    let r = run_observability(
                        c.clone(),
                        0.0,
                        false,
                        &chain3_pose(seed, 0.0),
                        args[2].parse().unwrap(),
                    );
                    if r.converged(0.01) {
                        conv += 1;
                        if seed <= 10 {
                            conv10 += 1;
                        }
                    }
                }
                println!("jerk {jerk:.0e} σ {sigma:.0e}: {conv10}/10 {conv}/30");
            }
        }
    }
    if args.get(1).map(String::as_str) == Some("obs") {
        let secs: f64 = args[2].parse().unwrap();
        for setting in [Setting::Paper, Setting::Project] {
            for it in [1usize, 3] {
                let (c, noise) = observability_config(setting, it);
                let mut conv = 0;
                let mut line = String::new();
                for seed in 1..=30u64 {
                    let r =
                        run_observability(c.clone(), noise, false, &chain3_pose(seed, 0.0), secs);
                    if r.converged(0.01) {
                        conv += 1;
                    }
                    if seed <= 10 {
                        line += &format!(" {:.0e}", r.final_df.iter().copied().fold(0.0, f64::max));
                    }
                }
                println!("{setting:?} it {it}: {conv}/30 converged; first 10 max D_F:{line}");
            }
        }
    }
}
