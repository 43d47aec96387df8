//! `lgekf`: the command line (demo, track, inspect, observability, convert).
//!
//! ```text
//! lgekf [demo]                 built-in model and synthetic motion through gimbal lock: LG-EKF vs Euler EKF
//! lgekf track --model M --markers trial.c3d|trc --out DIR
//! lgekf track --model M --markers DIR|FILE… [--jobs N] --out DIR   batch: one summary table
//! lgekf inspect FILE… [--json] labels, rates, frames, units, occlusion, analog, force plates
//! lgekf calibrate --model M --markers static.c3d|trial.c3d --out DIR   subject model + layout
//! lgekf observability --model M
//! lgekf convert --model M --out DIR
//! ```
//!
//! `lgekf help <command>` lists every option.
//!
//! Every command prints a human-readable report on standard output and returns exit code 0 on
//! success; an error prints `lgekf: <reason>` on standard error and returns 1 (2 for bad
//! arguments, from clap).
#![forbid(unsafe_code)]

/// `println!` that ends the process quietly (exit 0) when standard output is closed, e.g. by
/// `lgekf demo | head`, instead of panicking on the broken pipe.
macro_rules! outln {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        if let Err(e) = writeln!(std::io::stdout(), $($arg)*) {
            if e.kind() == std::io::ErrorKind::BrokenPipe {
                std::process::exit(0);
            }
        }
    }};
}

/// `print!` with the same broken-pipe handling as [`outln!`].
macro_rules! out {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        if let Err(e) = write!(std::io::stdout(), $($arg)*) {
            if e.kind() == std::io::ErrorKind::BrokenPipe {
                std::process::exit(0);
            }
        }
    }};
}

mod anatomical;
mod batch;
mod calibrate;
mod convert;
mod demo;
mod inspect;
mod markerset;
mod models;
mod observe;
mod plot;
mod stats;
mod track;

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Args, Parser, Subcommand, ValueEnum};

/// Errors of the commands: any error, reported as its message.
pub type CliResult<T> = Result<T, Box<dyn std::error::Error>>;

#[derive(Parser, Debug)]
#[command(
    name = "lgekf",
    version,
    about = "LG-EKF human motion estimation from mocap markers and IMUs (Joukov, Ćesić et al. 2020)",
    long_about = "LG-EKF human motion estimation from mocap markers and IMUs on matrix Lie groups.\n\
                  Without a command, runs `lgekf demo`: the built-in model through shoulder and \
                  pelvis gimbal lock, LG-EKF against the Euler-angle EKF."
)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Built-in model and synthetic motion through gimbal lock: LG-EKF vs Euler EKF (the default).
    Demo(DemoArgs),
    /// Track a marker recording (C3D or TRC, optional IMU CSV) and write CSV, BVH and plots;
    /// several files or a folder run as a batch with one summary table.
    Track(TrackArgs),
    /// What recordings hold: labels, rate, frames, units, occlusion, analog channels, force plates.
    Inspect(InspectArgs),
    /// Rank test of a model's marker set (eq. 24) at the zero pose and at random poses.
    Observability(ObservabilityArgs),
    /// Write a model (built-in, URDF, bioMod or ASF) as URDF + sensor-layout JSON.
    Convert(ConvertArgs),
    /// Fit the model's segment lengths, joint centres and marker positions to the subject of a
    /// recording; writes model.urdf + layout.json for `track`.
    Calibrate(CalibrateArgs),
}

#[derive(Args, Debug)]
pub struct CalibrateArgs {
    #[command(flatten)]
    pub model: ModelArgs,
    /// Static or motion recording (`.c3d` or `.trc`) of the subject.
    #[arg(long, value_name = "FILE")]
    pub markers: PathBuf,
    /// Vertical axis of the recording (`auto`: detected from the model's markers).
    #[arg(long, value_enum, default_value_t = Up::Auto)]
    pub up: Up,
    /// Start of the stretch used (s from the first frame).
    #[arg(long, default_value_t = 0.0)]
    pub from: f64,
    /// End of the stretch used (s; default: the end).
    #[arg(long)]
    pub to: Option<f64>,
    /// Frames used, spread evenly over the stretch (and the --motion trial).
    #[arg(long, default_value_t = 40)]
    pub frames: usize,
    /// A motion trial of the same subject whose frames join those of --markers: its range of
    /// motion places the joint centres (hip centres) that one static pose cannot.
    #[arg(long, value_name = "FILE")]
    pub motion: Option<PathBuf>,
    /// Prior σ (degrees) of each segment's marker cluster turning as a whole off the template
    /// (0: none); default 2 for an `.osim` model (its segment frames are where the generic markers
    /// put them, as in OpenSim's ScaleTool), none otherwise.
    #[arg(long, value_name = "DEG")]
    pub segment_rotation_prior: Option<f64>,
    /// Prior σ (mm) of each hip centre about the pelvis-marker regression (Harrington 2007;
    /// used where both ASIS and both PSIS or a sacral marker are in the layout; 0: none).
    #[arg(long, value_name = "MM", default_value_t = 10.0)]
    pub hip_prior: f64,
    /// Output directory.
    #[arg(long)]
    pub out: PathBuf,
}

/// How a model is named on the command line.
#[derive(Args, Debug, Clone)]
pub struct ModelArgs {
    /// `builtin` (the built-in skeleton with the marker set detected from the recording's labels:
    /// CMU 41, Plug-in Gait full or lower body, OpenSim running), `builtin:cmu`, `builtin:pig`,
    /// `builtin:pig-lower`, `builtin:opensim`, or a file: `.urdf` (with --layout), `.bioMod`,
    /// `.asf` (CMU markers placed), `.osim` (OpenSim 4 or 3.x, its MarkerSet; `track` then also writes
    /// `coordinates.mot`).
    #[arg(long, short = 'm', value_name = "M")]
    pub model: String,
    /// Sensor layout JSON: replaces the built-in layout, adds to a file model's sensors; with an
    /// `.osim` model an OpenSim marker-set `.xml` (e.g. gait2392_Scale_MarkerSet.xml) instead.
    #[arg(long, value_name = "L.json")]
    pub layout: Option<PathBuf>,
    /// Add a floating base above a URDF root: `auto` when the URDF has no floating joint.
    #[arg(long, value_enum, default_value_t = FloatingBase::Auto)]
    pub floating_base: FloatingBase,
    /// Recording label → model marker, many-to-one allowed: JSON `{"LABEL": "MARKER"}` or lines
    /// `LABEL MARKER`.
    #[arg(long, value_name = "MAP")]
    pub marker_map: Option<PathBuf>,
}

/// Whether to put a floating joint above a URDF's root link.
#[derive(ValueEnum, Debug, Clone, Copy, PartialEq, Eq)]
pub enum FloatingBase {
    /// When the URDF has no floating joint.
    Auto,
    /// Always.
    Yes,
    /// Never.
    No,
}

#[derive(Args, Debug)]
pub struct DemoArgs {
    /// Length of the synthetic motion (s); the full motion is 8 s, shorter values cut it.
    #[arg(long, default_value_t = 8.0)]
    pub duration: f64,
    /// Frame rate (Hz).
    #[arg(long, default_value_t = 120.0)]
    pub rate: f64,
    /// Marker noise standard deviation (mm).
    #[arg(long, default_value_t = 1.0)]
    pub noise_mm: f64,
    /// Random seed of the noise.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Output directory (plot, BVH).
    #[arg(long, default_value = "out")]
    pub out: PathBuf,
}

/// Which estimator `track` runs.
#[derive(ValueEnum, Debug, Clone, Copy, PartialEq, Eq)]
pub enum FilterKind {
    /// LG-EKF on the Lie form (SE(3) × SO(3) × SO(2)).
    Lie,
    /// EKF on the Euler form (revolute/prismatic only).
    Euler,
    /// UKF on the Euler form.
    Ukf,
}

/// Euler angle orders.
#[derive(ValueEnum, Debug, Clone, Copy, PartialEq, Eq)]
#[allow(clippy::upper_case_acronyms)]
pub enum Order {
    XYZ,
    XZY,
    YXZ,
    YZX,
    ZXY,
    ZYX,
}

impl Order {
    pub fn euler(self) -> lgekf_core::model::EulerOrder {
        use lgekf_core::model::EulerOrder as E;
        match self {
            Order::XYZ => E::XYZ,
            Order::XZY => E::XZY,
            Order::YXZ => E::YXZ,
            Order::YZX => E::YZX,
            Order::ZXY => E::ZXY,
            Order::ZYX => E::ZYX,
        }
    }
}

/// The vertical axis of a recording.
#[derive(ValueEnum, Debug, Clone, Copy, PartialEq, Eq)]
pub enum Up {
    /// Detect from the model's markers (head above feet) on the first full frame.
    Auto,
    #[value(name = "+x")]
    PosX,
    #[value(name = "-x")]
    NegX,
    #[value(name = "+y")]
    PosY,
    #[value(name = "-y")]
    NegY,
    #[value(name = "+z")]
    PosZ,
    #[value(name = "-z")]
    NegZ,
}

#[derive(Args, Debug)]
pub struct TrackArgs {
    #[command(flatten)]
    pub model: ModelArgs,
    /// Marker recording: `.c3d` or `.trc`; several files and/or folders (their `.c3d`/`.trc`
    /// files) run as a batch, each trial into `OUT/<file stem>/`, with `OUT/batch_summary.csv`.
    #[arg(long, value_name = "FILE", num_args = 1.., required = true)]
    pub markers: Vec<PathBuf>,
    /// Batch: trials run at the same time (default: the number of cores).
    #[arg(long, value_name = "N")]
    pub jobs: Option<usize>,
    /// Run as a batch (`OUT/<trial>/`, `OUT/batch_summary.csv`) even for one file.
    #[arg(long)]
    pub batch: bool,
    /// IMU samples CSV (`time`, then `<imu>_gx,_gy,_gz,_ax,_ay,_az` per IMU; rad/s, m/s²).
    #[arg(long, value_name = "FILE")]
    pub imu: Option<PathBuf>,
    /// Resample the markers to this rate (Hz) before tracking.
    #[arg(long, value_name = "HZ")]
    pub rate: Option<f64>,
    /// Estimator.
    #[arg(long, value_enum, default_value_t = FilterKind::Lie)]
    pub filter: FilterKind,
    /// Euler order of the Euler/UKF model and of the CSV joint angles.
    #[arg(long, value_enum, default_value_t = Order::XYZ)]
    pub euler_order: Order,
    /// Marker noise σ (mm), including soft tissue and model mismatch. Default: 20 for the
    /// built-in template skeleton (it fits a real subject to about 30 mm RMS), 5 for a file model.
    #[arg(long)]
    pub marker_std_mm: Option<f64>,
    /// Gauss–Newton iterations of the marker update (1 = the paper's EKF).
    #[arg(long, default_value_t = 1)]
    pub iterations: usize,
    /// White-jerk intensity of rotations ((rad/s³)²·s); raise for fast motion or low rates.
    #[arg(long, default_value_t = 1e4)]
    pub jerk_rotation: f64,
    /// White-jerk intensity of translations ((m/s³)²·s).
    #[arg(long, default_value_t = 1e3)]
    pub jerk_translation: f64,
    /// Chi-square gate on a marker's NIS (3 dof); `inf` disables gating.
    #[arg(long, default_value_t = 16.27)]
    pub gate_chi2: f64,
    /// Per-marker weights (σᵢ = σ/√wᵢ): an OpenSim IK task set (`.xml`: Tasks_IK.xml or an IK
    /// setup) or lines `MARKER WEIGHT`; relative to the median listed weight, unlisted markers
    /// weigh 1 on that scale, 0 ignores a marker.
    #[arg(long, value_name = "FILE")]
    pub marker_weights: Option<PathBuf>,
    /// Vertical axis of the recording; the data are rotated so that it becomes +z.
    #[arg(long, value_enum, default_value_t = Up::Auto)]
    pub up: Up,
    /// Track at most this many frames.
    #[arg(long)]
    pub max_frames: Option<usize>,
    /// Output directory (CSV, BVH, SVG, summary).
    #[arg(long, default_value = "out/track")]
    pub out: PathBuf,
    /// No progress bar.
    #[arg(long)]
    pub no_progress: bool,
}

#[derive(Args, Debug)]
pub struct InspectArgs {
    /// C3D or TRC files.
    #[arg(required = true, value_name = "FILE")]
    pub files: Vec<PathBuf>,
    /// One JSON array (an object per file) instead of text.
    #[arg(long)]
    pub json: bool,
}

#[derive(Args, Debug)]
pub struct ObservabilityArgs {
    #[command(flatten)]
    pub model: ModelArgs,
    /// Number of random poses.
    #[arg(long, default_value_t = 100)]
    pub random: usize,
    /// Largest rotation of a random pose per joint (degrees).
    #[arg(long, default_value_t = 90.0)]
    pub max_angle_deg: f64,
    /// Random seed.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
}

#[derive(Args, Debug)]
pub struct ConvertArgs {
    #[command(flatten)]
    pub model: ModelArgs,
    /// Output directory: `<name>.urdf` and `<name>_layout.json`.
    #[arg(long, default_value = "out/convert")]
    pub out: PathBuf,
}

/// Parses the arguments and runs the command.
fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        None => demo::run(&DemoArgs {
            duration: 8.0,
            rate: 120.0,
            noise_mm: 1.0,
            seed: 1,
            out: PathBuf::from("out"),
        }),
        Some(Command::Demo(a)) => demo::run(&a),
        Some(Command::Track(a)) => track::run(&a),
        Some(Command::Inspect(a)) => inspect::run(&a),
        Some(Command::Observability(a)) => observe::run(&a),
        Some(Command::Convert(a)) => convert::run(&a),
        Some(Command::Calibrate(a)) => calibrate::run(&a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("lgekf: {e}");
            ExitCode::FAILURE
        }
    }
}

/// Creates `dir` (and parents).
pub fn create_dir(dir: &std::path::Path) -> CliResult<()> {
    std::fs::create_dir_all(dir)
        .map_err(|e| format!("cannot create the output directory {}: {e}", dir.display()).into())
}
