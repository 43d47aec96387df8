//! The paper's experiments as programs (`src/bin/`): the CMU protocol of Tables I–IV, the
//! side-by-side run against biorbd and the profiling loop. Not library API: the protocol lives
//! here so that the libraries carry neither its data paths nor `rand`.

pub mod cmu;
pub mod support;
