//! The paper's experiments as programs (`src/bin/`): the CMU protocol of Tables I–IV, the
//! side-by-side run against biorbd and the profiling loop. Not library API: the protocol lives
//! here so that the libraries carry neither its data paths nor `rand`.

pub mod cmu;
pub mod paper;
pub mod real_imu;
pub mod support;

/// `../shared/data/cmu_asf_amc` beside the checkout: the CMU skeletons (ASF) and motions (AMC).
pub const CMU_DATA: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../../../shared/data/cmu_asf_amc"
);

/// The value after the option `name` among the program's arguments (`--seeds 10` → `"10"`).
pub fn arg_value(args: &[String], name: &str) -> Option<String> {
    args.iter()
        .position(|a| a == name)
        .and_then(|i| args.get(i + 1).cloned())
}
