//! `lgekf`: the command line of the lgekf crate (built with the default feature `cli`).
//!
//! ```text
//! lgekf [demo]                 built-in model and synthetic motion through gimbal lock: LG-EKF vs Euler EKF
//! lgekf track --model M --markers trial.c3d|trc --out DIR
//! lgekf observability --model M
//! lgekf convert --model M --out DIR
//! ```
//!
//! `lgekf help <command>` lists every option. The code lives in `src/cli/` (declared here, not in
//! the library, so the library does not depend on clap, indicatif or plotters).
#![forbid(unsafe_code)]

#[path = "../cli/mod.rs"]
mod cli;

fn main() -> std::process::ExitCode {
    cli::main()
}
