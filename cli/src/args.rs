//! Command-line flags, kept apart from the validated settings they become.

use std::path::PathBuf;

use clap::{Args, Parser, Subcommand, ValueEnum};
use clothfit_cloth::dynamics::SimParams;
use clothfit_cloth::scene::PrintSettings;
use clothfit_coordinator::cli::CoordinatorArgs;
use clothfit_proto::health::HealthArgs;
use clothfit_proto::security_args::ClientSecurityArgs;
use clothfit_tracking::TrackerParams;

/// Fit a mass-spring cloth simulation to multi-camera silhouettes.
#[derive(Debug, Parser)]
#[command(name = "clothfit", version, about)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
    /// Log format on stderr (levels via RUST_LOG, default info).
    #[arg(long, global = true, value_enum, default_value_t = LogFormat::Text)]
    pub log_format: LogFormat,
}

pub use clothfit_proto::logging::LogFormat;

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Write a synthetic scene with ground truth.
    Synth(SynthArgs),
    /// Simulate a scene forward with given fabric and driven points, and score it.
    Simulate(SimulateArgs),
    /// Fit the fabric parameters and the driven points' motion to a scene's silhouettes.
    Fit(FitArgs),
    /// Benchmarks.
    #[command(subcommand)]
    Bench(BenchCommand),
    /// Run the coordinator service: fitting jobs, their store and the worker pool.
    Coordinator(CoordinatorArgs),
    /// Run a worker that evaluates candidate fabrics for a coordinator.
    Worker(clothfit_worker::cli::WorkerArgs),
    /// Submit a scene to a coordinator as a fitting job; prints the job id.
    Submit(SubmitArgs),
    /// Follow a job's progress until it finishes.
    Watch(JobArgs),
    /// Fetch a finished job's result into a result directory.
    Result(ResultArgs),
    /// List a coordinator's jobs.
    Jobs(ConnectArgs),
    /// Cancel a job; its best result so far stays available.
    Cancel(JobArgs),
    /// Synthesise the lift-corner scene and fit it with a local coordinator and worker
    /// processes, then report the accuracy against the truth.
    Demo(DemoArgs),
    /// Check that a coordinator or worker (default: this host's coordinator, port 50051) is
    /// serving; exits 0 only when it is. For container health checks.
    Health(HealthArgs),
    /// Track the cloth's printed pattern in the fit cameras' colour frames; writes the tracks
    /// (for a scene's `[tracking]` table) and plots of what each method tracked.
    Track(TrackArgs),
    /// Extract silhouettes (masks/) from a scene's colour frames (images/) by colour key, and
    /// with --prints the fit cameras' prints.
    Masks(MasksArgs),
}

/// Where `clothfit health` looks by default: a coordinator on its default port.
pub use clothfit_coordinator::cli::DEFAULT_COORDINATOR_URL;

/// Where the coordinator is.
#[derive(Debug, Args, Clone)]
pub struct ConnectArgs {
    /// The coordinator's URL.
    #[arg(
        long,
        env = "CLOTHFIT_COORDINATOR",
        default_value = "http://127.0.0.1:50051"
    )]
    pub coordinator: String,
    /// TLS (for https:// URLs) and the cluster token.
    #[command(flatten)]
    pub security: ClientSecurityArgs,
}

impl ConnectArgs {
    /// A plain-text connection without a token, as the in-process cluster on loopback takes.
    pub fn plain(coordinator: String) -> ConnectArgs {
        ConnectArgs {
            coordinator,
            security: ClientSecurityArgs::default(),
        }
    }
}

#[derive(Debug, Args)]
pub struct SubmitArgs {
    /// Scene directory (holding scene.toml).
    pub scene: PathBuf,
    #[command(flatten)]
    pub connect: ConnectArgs,
    /// Follow the job until it finishes.
    #[arg(long)]
    pub watch: bool,
    /// A label for listings.
    #[arg(long, default_value = "")]
    pub name: String,
    #[command(flatten)]
    pub job: JobOptionArgs,
}

#[derive(Debug, Args)]
pub struct JobArgs {
    /// The job's id (from `clothfit submit` or `clothfit jobs`).
    pub job: String,
    #[command(flatten)]
    pub connect: ConnectArgs,
}

#[derive(Debug, Args)]
pub struct ResultArgs {
    /// The job's id.
    pub job: String,
    #[command(flatten)]
    pub connect: ConnectArgs,
    /// Directory to write the result to (created if missing).
    #[arg(long)]
    pub out: PathBuf,
    /// The scene directory, when it holds a `truth/` to report the accuracy against.
    #[arg(long)]
    pub scene: Option<PathBuf>,
}

#[derive(Debug, Args)]
pub struct DemoArgs {
    /// Directory for the scene, the coordinator's store and the result.
    #[arg(long, default_value = "clothfit-demo")]
    pub out: PathBuf,
    /// Worker processes to start.
    #[arg(long, default_value_t = 2, value_parser = clap::value_parser!(u32).range(1..=64))]
    pub workers: u32,
    /// Particles along each side of the cloth.
    #[arg(long, default_value_t = 20)]
    pub resolution: usize,
    /// Frames of the clip (25 fps).
    #[arg(long, default_value_t = 100)]
    pub frames: u32,
    /// Most fabric candidates the outer search evaluates.
    #[arg(long, default_value_t = 40)]
    pub max_evaluations: u32,
}

#[derive(Debug, Subcommand)]
pub enum BenchCommand {
    /// Time the fit on a synthetic lift-corner scene, with each saving on and off, and score
    /// it against the truth.
    Fit(BenchFitArgs),
    /// Measure the distributed fit: evaluations per second with 1, 2, … in-process workers
    /// behind a loopback coordinator, and the share of time lost to RPC and serialisation.
    Service(BenchServiceArgs),
    /// Load the service: submit many small jobs at once to a coordinator process with worker
    /// processes on loopback, and report throughput and the coordinator's peak memory.
    Load(BenchLoadArgs),
    /// Fit a tracked scene with attraction springs of each law over a range of stiffnesses,
    /// for each tracking method, against the same fit without them.
    Attractors(BenchAttractorsArgs),
    /// Perturb the lift-corner scene's driven motion by a few millimetres and measure how far
    /// the cloth strays, for each number of substeps.
    Sensitivity(BenchSensitivityArgs),
}

#[derive(Debug, Args)]
pub struct BenchSensitivityArgs {
    /// Particles along each side of the cloth.
    #[arg(long, default_value_t = 20)]
    pub resolution: usize,
    /// Frames of the clip (25 fps; the motion spans the whole clip).
    #[arg(long, default_value_t = 100)]
    pub frames: u32,
    /// Substeps per frame to measure.
    #[arg(long, value_delimiter = ',', default_values_t = [4, 8],
          value_parser = clap::value_parser!(u32).range(1..=1024))]
    pub substeps: Vec<u32>,
    /// Standard deviations of the corner's noise, mm.
    #[arg(long, value_delimiter = ',', default_values_t = [1.0, 2.0, 5.0])]
    pub noise_mm: Vec<f64>,
    /// Conjugate-gradient tolerances to measure (`[simulation] cg_tolerance`).
    #[arg(long, value_delimiter = ',', default_values_t = [SimParams::default().cg_tolerance],
          value_parser = parse_cg_tolerance)]
    pub cg_tolerances: Vec<f64>,
    /// Noise draws per setting.
    #[arg(long, default_value_t = 5, value_parser = clap::value_parser!(u32).range(1..=1000))]
    pub seeds: u32,
    /// Also write every run as CSV here.
    #[arg(long)]
    pub csv: Option<std::path::PathBuf>,
}

#[derive(Debug, Args)]
pub struct BenchLoadArgs {
    /// Jobs submitted at once.
    #[arg(long, default_value_t = 50, value_parser = clap::value_parser!(u32).range(1..=10_000))]
    pub jobs: u32,
    /// Worker processes (one thread each).
    #[arg(long, default_value_t = 4, value_parser = clap::value_parser!(u32).range(1..=64))]
    pub workers: u32,
    /// Particles along each side of the cloth.
    #[arg(long, default_value_t = 8)]
    pub resolution: usize,
    /// Frames of the clip each job fits.
    #[arg(long, default_value_t = 5, value_parser = clap::value_parser!(u32).range(1..))]
    pub frames: u32,
    /// Most fabric candidates each job evaluates.
    #[arg(long, default_value_t = 4, value_parser = clap::value_parser!(u32).range(1..))]
    pub evaluations: u32,
}

#[derive(Debug, Args)]
pub struct BenchServiceArgs {
    /// Worker counts to measure.
    #[arg(long, value_delimiter = ',', default_values_t = [1, 2])]
    pub workers: Vec<u32>,
    /// Frame steps each worker is sent beyond its thread, to measure (the coordinator's
    /// `--queued-steps`).
    #[arg(long, value_delimiter = ',', default_values_t = [1])]
    pub queued_steps: Vec<usize>,
    /// Particles along each side of the cloth.
    #[arg(long, default_value_t = 20)]
    pub resolution: usize,
    /// Frames of the clip.
    #[arg(long, default_value_t = 10)]
    pub frames: u32,
    /// Fabric candidates per run (each fitted through every frame, none abandoned).
    #[arg(long, default_value_t = 16)]
    pub evaluations: u32,
    /// Run the outer search in deterministic waves (as jobs do by default) instead of fully
    /// asynchronously; waves leave workers idle at each wave's end.
    #[arg(long)]
    pub deterministic: bool,
    /// Directory for the synthetic scene (default: a fresh one under the system's temp dir).
    #[arg(long)]
    pub scene: Option<PathBuf>,
    /// Also write the table as CSV here.
    #[arg(long)]
    pub csv: Option<PathBuf>,
    /// Send each fabric candidate to one worker as a whole inner fit, instead of running the
    /// inner fit here and each frame's trials through the worker pool.
    #[arg(long)]
    pub whole_trials: bool,
}

#[derive(Debug, Args)]
pub struct BenchFitArgs {
    /// Particles along each side of the cloth.
    #[arg(long, default_value_t = 20)]
    pub resolution: usize,
    /// Frames of the synthetic clip (25 fps; the motion spans the whole clip).
    #[arg(long, default_value_t = 100)]
    pub frames: u32,
    /// Threads evaluating fabric candidates.
    #[arg(long, default_value_t = 2, value_parser = clap::value_parser!(u32).range(1..=256))]
    pub threads: u32,
    /// Most fabric candidates per fit.
    #[arg(long, default_value_t = 40)]
    pub max_evaluations: u64,
    /// Estimate the first pose instead of giving it.
    #[arg(long)]
    pub estimate_pose: bool,
    /// Only the default configuration.
    #[arg(long)]
    pub quick: bool,
    /// Only these variants, by the names the table prints (e.g. `default,smoothness`).
    #[arg(long, value_delimiter = ',')]
    pub variants: Vec<String>,
    /// Also write the table as CSV here.
    #[arg(long)]
    pub csv: Option<PathBuf>,
    /// Instead of the savings, sweep the knobs that trade time for accuracy: fit the scene
    /// (made at --resolution with 4 substeps) at each of --resolutions × --substeps ×
    /// --cg-tolerances × --frame-tolerances-mm.
    #[arg(long)]
    pub sweep: bool,
    /// Simulation grids the sweep fits with (particles per side).
    #[arg(long, value_delimiter = ',', default_values_t = [8, 12, 16, 20])]
    pub resolutions: Vec<usize>,
    /// Substeps per frame the sweep fits with.
    #[arg(long, value_delimiter = ',', default_values_t = [2, 4])]
    pub substeps: Vec<u32>,
    /// Step tolerances of the frame searches the sweep fits with, mm.
    #[arg(long, value_delimiter = ',', default_values_t = [2.0], value_parser = parse_tolerance_mm)]
    pub frame_tolerances_mm: Vec<f64>,
    /// Conjugate-gradient tolerances the sweep fits with (`[simulation] cg_tolerance`).
    #[arg(long, value_delimiter = ',', default_values_t = [SimParams::default().cg_tolerance],
          value_parser = parse_cg_tolerance)]
    pub cg_tolerances: Vec<f64>,
    /// With --sweep: also plot wall time against validation IoU here (PNG).
    #[arg(long)]
    pub plot: Option<PathBuf>,
    /// With --sweep: also plot wall time against the mean vertex distance here (PNG).
    #[arg(long)]
    pub plot_vertex: Option<PathBuf>,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum Preset {
    /// A cloth lifted at one corner, swung and lowered across itself.
    LiftCorner,
}

#[derive(Debug, Args)]
pub struct SynthArgs {
    /// Which synthetic scene.
    #[arg(long, value_enum, default_value_t = Preset::LiftCorner)]
    pub preset: Preset,
    /// Directory to write the scene to (created if missing).
    #[arg(long)]
    pub out: PathBuf,
    /// Particles along each side of the cloth.
    #[arg(long, default_value_t = 20)]
    pub resolution: usize,
    /// Number of frames (25 fps).
    #[arg(long, default_value_t = 100)]
    pub frames: u32,
    /// Seed of the corner path's variation.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Implicit-Euler substeps per frame, for the truth and in the written scene.toml
    /// (default: the simulator's 4). See `clothfit bench sensitivity` for what more buy.
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=1024))]
    pub substeps: Option<u32>,
    /// Write a `[silhouette_pull]` table with this rate (1/s², e.g. 1600) into scene.toml, so
    /// that fits of the scene pull strayed cloth back toward the silhouettes
    #[arg(long, value_name = "RATE")]
    pub silhouette_pull: Option<f64>,
    /// Image size as WIDTH,HEIGHT.
    #[arg(long, default_value = "640,480", value_parser = parse_size)]
    pub size: (u32, u32),
    /// Skip the textured colour frames (images/<camera>/<frame>.png); they take most of the
    /// time and disk, and the fit reads only the masks.
    #[arg(long)]
    pub no_images: bool,
    /// Also write each camera's colour frames as a lossless video, `<camera>.avi` (FFV1); with
    /// `--no-images` the video is the scene's only footage.
    #[arg(long)]
    pub video: bool,
    /// With colour frames, the fit cameras' prints go to prints/ and scene.toml gets a
    /// `[print]` table of this weight, so that fits score the print; 0 writes neither.
    #[arg(long, default_value_t = PrintSettings::SUGGESTED_WEIGHT)]
    pub print_weight: f64,
}

#[derive(Debug, Args)]
pub struct SimulateArgs {
    /// Scene directory (holding scene.toml).
    pub scene: PathBuf,
    /// Directory to write the result to (created if missing).
    #[arg(long)]
    pub out: PathBuf,
    /// Fabric parameters: `truth` (the scene's truth/fabric.toml) or NAME=VALUE pairs separated
    /// by commas (e.g. `stretch=800,bend=0.02`) over the scene's [fabric] values.
    #[arg(long)]
    pub fabric: Option<String>,
    /// Driven-point motion: `truth` (truth/driven.csv) or a CSV path (frame,index,x,y,z).
    /// Default: the scene's own trajectories, or the `--result`'s motion.
    #[arg(long)]
    pub driven: Option<String>,
    /// Replays a result (`result.json` as `clothfit fit` writes it): its fabric, first pose
    /// and driven motion, unless `--fabric` or `--driven` say otherwise.
    #[arg(long)]
    pub result: Option<PathBuf>,
}

#[derive(Debug, Args)]
pub struct FitArgs {
    /// Scene directory (holding scene.toml).
    pub scene: PathBuf,
    /// Directory to write the result to (created if missing).
    #[arg(long)]
    pub out: PathBuf,
    /// Threads that run the fit's trials (default: the machine's cores).
    #[arg(long, default_value_t = default_fit_threads(), value_parser = clap::value_parser!(u32).range(1..=256))]
    pub threads: u32,
    #[command(flatten)]
    pub job: JobOptionArgs,
}

/// The options of a fit job, the same for `clothfit fit` and `clothfit submit`; one left out
/// is the coordinator's default.
#[derive(Debug, Args)]
pub struct JobOptionArgs {
    /// Fit only the first N frames.
    #[arg(long)]
    pub frames: Option<u32>,
    /// Most fabric candidates the outer search evaluates (default 40).
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..))]
    pub max_evaluations: Option<u32>,
    /// Estimate the first pose from frame 0 even when the scene gives it.
    #[arg(long)]
    pub estimate_pose: bool,
    /// Evaluate every fabric candidate to the end (no early abandonment).
    #[arg(long)]
    pub no_early_abandon: bool,
    /// Fit the fabric to every frame at once, instead of to the first 40 and then as far as
    /// the best fabric's fit follows the cloth.
    #[arg(long)]
    pub no_continuation: bool,
    /// Start each frame's search where the points are, not where their motion predicts.
    #[arg(long)]
    pub no_warm_start: bool,
    /// Start each frame's search with a step sized by how far the last frame's search
    /// corrected its prediction, instead of the full first step.
    #[arg(long)]
    pub adaptive_step: bool,
    /// Start every fabric candidate's frame searches where the motion predicts, instead of
    /// at one motion fitted for the whole stage (a pilot fit of the start fabric first).
    #[arg(long)]
    pub no_guide: bool,
    /// Send each fabric candidate to one worker as a whole inner fit, instead of running the
    /// inner fit here and each frame's trials through the worker pool.
    #[arg(long)]
    pub whole_trials: bool,
    /// Look-ahead weights of the inner fit that gives the result: one fit over every frame
    /// per weight, the one with the lowest error kept (default 0.5,1,2,3).
    #[arg(long, value_delimiter = ',', num_args = 1.., value_parser = parse_weight)]
    pub lookaheads: Vec<f64>,
    /// Particles along a side of the cloth the outer search simulates, when fewer than the
    /// scene's (the fits that give the result use the scene's grid); default: the scene's.
    #[arg(long, value_parser = parse_search_resolution)]
    pub search_resolution: Option<u32>,
    /// Trials per wave of each frame's search (default 2); 0 runs one per direction, six per
    /// driven point, at once.
    #[arg(long)]
    pub frame_wave: Option<u32>,
    /// Step tolerance of each frame's search, mm (default 2): larger runs fewer trials per
    /// frame and fits the driven points more coarsely.
    #[arg(long, value_parser = parse_tolerance_mm)]
    pub frame_tolerance_mm: Option<f64>,
    /// Step tolerance, mm, of the frame searches that only rank fabrics (the pose trials,
    /// the pilot and the fabric candidates); the fits over every frame, which give the
    /// result, keep the frame tolerance. Default: the frame tolerance throughout.
    #[arg(long, value_parser = parse_tolerance_mm)]
    pub search_frame_tolerance_mm: Option<f64>,
    /// Evaluate every trial of every search, even at a point evaluated before (to measure
    /// what the cache saves).
    #[arg(long)]
    pub no_cache: bool,
    /// Simulate every frame step a trial asks, even one another trial of the same fabric ran
    /// (to measure what the memo of steps saves; the result is the same).
    #[arg(long)]
    pub no_memo: bool,
    /// Run the fits over every frame side by side, one per look-ahead weight, and after each
    /// frame let one that lost the cloth go on from the best that follows it.
    #[arg(long)]
    pub rescue: bool,
    /// Rank fabrics and poses by the silhouettes alone: the outer search's trials run
    /// without the scene's `[tracking]` pull, the fits over every frame that give the result
    /// with it.
    #[arg(long)]
    pub untracked_search: bool,
    /// Score the trials that rank fabrics (pose trials, pilot, candidates) with the scene's
    /// `[print]` too, not only the fits over every frame.
    #[arg(long)]
    pub print_search: bool,
    /// Weight of the driven points' squared acceleration (per m², in m per frame²) added to
    /// each frame's search, which keeps a point the silhouettes hardly see on a smooth path
    /// (default 0 in the search and 0,10 in the fits over every frame; given, it holds for
    /// both unless `--search-smoothness` or `--result-smoothness` says otherwise).
    #[arg(long, value_parser = parse_weight)]
    pub smoothness: Option<f64>,
    /// Smoothness weight of the frame searches that only rank fabrics (the pose trials, the
    /// pilot and the fabric candidates); the fits over every frame, which give the result,
    /// follow `--smoothness` and `--result-smoothness`. Default: `--smoothness`.
    #[arg(long, value_parser = parse_weight)]
    pub search_smoothness: Option<f64>,
    /// Smoothness weights of the fits over every frame that give the result, each run with
    /// every look-ahead weight, the one with the lowest error kept (default `--smoothness`
    /// when given, else 0,10; one weight runs half as many fits).
    #[arg(long, value_delimiter = ',', num_args = 1.., value_parser = parse_weight)]
    pub result_smoothness: Vec<f64>,
}

/// `clothfit fit`'s threads: one per core. Three workers on 2 cores took 10 % less time than
/// two while the trials ran through the service, whose round trips left cores idle; in process
/// three threads took 10 % more (README, Core use).
fn default_fit_threads() -> u32 {
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    u32::try_from(cores).map_or(256, |n| n.min(256))
}

/// Parses a search resolution: 0 (the scene's grid) or at least 2 particles.
fn parse_search_resolution(text: &str) -> Result<u32, String> {
    match text.parse::<u32>() {
        Ok(1) => Err("must be 0 (the scene's grid) or >= 2, got 1".into()),
        Ok(n) => Ok(n),
        Err(e) => Err(format!("{text:?}: {e}")),
    }
}

/// Parses a step tolerance in millimetres: finite and above 0.
fn parse_tolerance_mm(text: &str) -> Result<f64, String> {
    let t: f64 = text.parse().map_err(|e| format!("{text:?}: {e}"))?;
    if t.is_finite() && t > 0.0 {
        Ok(t)
    } else {
        Err(format!("{text}: must be finite and > 0"))
    }
}

/// Parses a conjugate-gradient tolerance: a relative residual in (0, 1).
fn parse_cg_tolerance(text: &str) -> Result<f64, String> {
    let t: f64 = text.parse().map_err(|e| format!("{text:?}: {e}"))?;
    if t.is_finite() && t > 0.0 && t < 1.0 {
        Ok(t)
    } else {
        Err(format!("{text}: must be a relative residual in (0, 1)"))
    }
}

/// Parses a look-ahead weight: finite and at least 0.
fn parse_weight(text: &str) -> Result<f64, String> {
    let w: f64 = text.parse().map_err(|e| format!("{text:?}: {e}"))?;
    if w.is_finite() && w >= 0.0 {
        Ok(w)
    } else {
        Err(format!("{text}: must be finite and >= 0"))
    }
}

/// Parses `W,H` with both at least 1.
fn parse_size(text: &str) -> Result<(u32, u32), String> {
    let (w, h) = text
        .split_once(',')
        .ok_or_else(|| format!("expected WIDTH,HEIGHT, got `{text}`"))?;
    let parse = |s: &str| -> Result<u32, String> {
        match s.trim().parse::<u32>() {
            Ok(v) if v >= 1 => Ok(v),
            _ => Err(format!("`{s}` is not a positive pixel count")),
        }
    };
    Ok((parse(w)?, parse(h)?))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(args: &[&str]) -> Result<Cli, clap::Error> {
        Cli::try_parse_from(std::iter::once("clothfit").chain(args.iter().copied()))
    }

    #[test]
    fn synth_defaults() {
        let Command::Synth(s) = parse(&["synth", "--out", "d"]).unwrap().command else {
            panic!("not synth")
        };
        assert_eq!(
            (s.resolution, s.frames, s.seed, s.size),
            (20, 100, 1, (640, 480))
        );
        assert_eq!(s.preset, Preset::LiftCorner);
        assert!(!s.no_images);
    }

    #[test]
    fn synth_images_can_be_skipped() {
        let Command::Synth(s) = parse(&["synth", "--out", "d", "--no-images"])
            .unwrap()
            .command
        else {
            panic!("not synth")
        };
        assert!(s.no_images);
        assert!(parse(&["synth", "--out", "d", "--no-images=yes"]).is_err());
    }

    #[test]
    fn synth_size_is_checked() {
        let Command::Synth(s) = parse(&["synth", "--out", "d", "--size", "320,240"])
            .unwrap()
            .command
        else {
            panic!("not synth")
        };
        assert_eq!(s.size, (320, 240));
        assert!(parse(&["synth", "--out", "d", "--size", "320x240"]).is_err());
        assert!(parse(&["synth", "--out", "d", "--size", "0,240"]).is_err());
        assert!(parse(&["synth", "--out", "d", "--preset", "drop"]).is_err());
    }

    #[test]
    fn simulate_takes_a_scene_and_options() {
        let cli = parse(&[
            "simulate", "s", "--out", "o", "--fabric", "bend=0.1", "--driven", "truth",
        ]);
        let Command::Simulate(s) = cli.unwrap().command else {
            panic!("not simulate")
        };
        assert_eq!(s.scene, PathBuf::from("s"));
        assert_eq!(s.fabric.as_deref(), Some("bend=0.1"));
        assert_eq!(s.driven.as_deref(), Some("truth"));
        assert_eq!(s.result, None);
        assert!(parse(&["simulate", "s"]).is_err(), "--out is required");
        let cli = parse(&["simulate", "s", "--out", "o", "--result", "r/result.json"]);
        let Command::Simulate(s) = cli.unwrap().command else {
            panic!("not simulate")
        };
        assert_eq!(s.result, Some(PathBuf::from("r/result.json")));
    }

    #[test]
    fn fit_flags() {
        let Command::Fit(f) = parse(&["fit", "s", "--out", "o"]).unwrap().command else {
            panic!("not fit")
        };
        assert_eq!(
            (f.threads, f.job.max_evaluations, f.job.frames),
            (default_fit_threads(), None, None)
        );
        assert!(f.threads >= 1, "one per core");
        assert!(!f.job.estimate_pose && !f.job.no_early_abandon && !f.job.no_warm_start);
        let cli = parse(&[
            "fit",
            "s",
            "--out",
            "o",
            "--threads",
            "8",
            "--frames",
            "10",
            "--no-early-abandon",
        ]);
        let Command::Fit(f) = cli.unwrap().command else {
            panic!("not fit")
        };
        assert_eq!(
            (f.threads, f.job.frames, f.job.no_early_abandon),
            (8, Some(10), true)
        );
        assert!(parse(&["fit", "s", "--out", "o", "--threads", "0"]).is_err());
        assert!(parse(&["fit", "s", "--out", "o", "--max-evaluations", "0"]).is_err());
    }

    #[test]
    fn bench_fit_flags() {
        let cli = parse(&[
            "bench",
            "fit",
            "--resolution",
            "10",
            "--frames",
            "40",
            "--quick",
        ]);
        let Command::Bench(BenchCommand::Fit(b)) = cli.unwrap().command else {
            panic!("not bench fit")
        };
        assert_eq!(
            (b.resolution, b.frames, b.threads, b.quick),
            (10, 40, 2, true)
        );
        assert!(parse(&["bench", "fit", "--threads", "0"]).is_err());
        let cli = parse(&[
            "bench",
            "fit",
            "--sweep",
            "--resolutions",
            "6,10",
            "--substeps",
            "1",
        ]);
        let Command::Bench(BenchCommand::Fit(b)) = cli.unwrap().command else {
            panic!("not bench fit")
        };
        assert_eq!(
            (b.sweep, b.resolutions, b.substeps, b.frame_tolerances_mm),
            (true, vec![6, 10], vec![1], vec![2.0])
        );
        let tolerances = ["bench", "fit", "--sweep", "--frame-tolerances-mm", "1,4.5"];
        let Command::Bench(BenchCommand::Fit(b)) = parse(&tolerances).unwrap().command else {
            panic!("not bench fit")
        };
        assert_eq!(b.frame_tolerances_mm, vec![1.0, 4.5]);
        for bad in ["0", "-1", "nan", "inf"] {
            let sweep = ["bench", "fit", "--sweep", "--frame-tolerances-mm", bad];
            assert!(parse(&sweep).is_err(), "{bad}");
            let fit = ["fit", "s", "--out", "o", "--frame-tolerance-mm", bad];
            assert!(parse(&fit).is_err(), "{bad}");
        }
    }

    #[test]
    fn solver_tolerances_default_to_the_scenes_and_must_be_relative_residuals() {
        let Command::Bench(BenchCommand::Fit(b)) =
            parse(&["bench", "fit", "--sweep"]).unwrap().command
        else {
            panic!("not bench fit")
        };
        assert_eq!(b.cg_tolerances, vec![SimParams::default().cg_tolerance]);
        let given = ["bench", "sensitivity", "--cg-tolerances", "1e-5,1e-4"];
        let Command::Bench(BenchCommand::Sensitivity(s)) = parse(&given).unwrap().command else {
            panic!("not bench sensitivity")
        };
        assert_eq!(s.cg_tolerances, vec![1e-5, 1e-4]);
        for bad in ["0", "1", "-1e-5", "nan", "inf"] {
            for command in ["fit", "sensitivity"] {
                let args = ["bench", command, "--cg-tolerances", bad];
                assert!(parse(&args).is_err(), "{command} {bad}");
            }
        }
    }

    #[test]
    fn health_flags() {
        let Command::Health(h) = parse(&["health"]).unwrap().command else {
            panic!("not health")
        };
        assert_eq!((h.url, h.timeout_ms), (None, 3000));
        let cli = parse(&["health", "http://coord:50051", "--timeout-ms", "250"]);
        let Command::Health(h) = cli.unwrap().command else {
            panic!("not health")
        };
        assert_eq!(
            (h.url.as_deref(), h.timeout_ms),
            (Some("http://coord:50051"), 250)
        );
        assert!(parse(&["health", "a", "b"]).is_err());
    }

    #[test]
    fn coordinator_takes_the_coordinator_binarys_flags() {
        let cli = parse(&["coordinator", "--data", "d", "--max-jobs", "2"]);
        let Command::Coordinator(c) = cli.unwrap().command else {
            panic!("not coordinator")
        };
        assert_eq!((c.data, c.max_jobs), (Some(PathBuf::from("d")), 2));
        assert!(parse(&["coordinator", "--data", "d", "--max-jobs", "0"]).is_err());
        assert!(parse(&["coordinator"]).is_err(), "--data is required");
    }

    #[test]
    fn bench_load_flags() {
        let Command::Bench(BenchCommand::Load(b)) = parse(&["bench", "load"]).unwrap().command
        else {
            panic!("not bench load")
        };
        assert_eq!(
            (b.jobs, b.workers, b.resolution, b.frames, b.evaluations),
            (50, 4, 8, 5, 4)
        );
        let cli = parse(&["bench", "load", "--jobs", "3", "--workers", "1"]);
        let Command::Bench(BenchCommand::Load(b)) = cli.unwrap().command else {
            panic!("not bench load")
        };
        assert_eq!((b.jobs, b.workers), (3, 1));
        assert!(parse(&["bench", "load", "--jobs", "0"]).is_err());
        assert!(parse(&["bench", "load", "--evaluations", "0"]).is_err());
    }

    #[test]
    fn log_format_is_global() {
        let cli = parse(&["synth", "--out", "d", "--log-format", "json"]).unwrap();
        assert_eq!(cli.log_format, LogFormat::Json);
    }
}

#[derive(Debug, Args)]
pub struct TrackArgs {
    /// Scene directory (holding scene.toml and images/).
    pub scene: PathBuf,
    /// Tracking methods, comma-separated, or `all`: markers, reference, frame-to-frame,
    /// multi-reference, lk, uvless, lk-uvless.
    #[arg(long, default_value = "all", value_delimiter = ',')]
    pub method: Vec<String>,
    /// Directory for `<method>.json`, `report.csv` and `plots/tracked.png` (default: the
    /// scene's `tracks/`).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Track only the first N frames.
    #[arg(long)]
    pub frames: Option<u32>,
    /// Lowe's ratio for descriptor matches.
    #[arg(long, default_value_t = TrackerParams::default().ratio)]
    pub ratio: f32,
    /// Largest image motion of a feature per frame, px.
    #[arg(long, default_value_t = TrackerParams::default().max_motion_px)]
    pub max_motion_px: f32,
}

#[derive(Debug, Args)]
pub struct MasksArgs {
    /// Scene directory (holding scene.toml and images/).
    pub scene: PathBuf,
    /// Background colour as R,G,B (default: the median colour of each frame's border).
    #[arg(long, value_delimiter = ',', num_args = 3)]
    pub background: Option<Vec<u8>>,
    /// A pixel this far (8-bit levels, any channel) from the background is cloth.
    #[arg(long, default_value_t = 20)]
    pub threshold: u8,
    /// A pixel whose hue is this far from the background's is cloth, however dark.
    #[arg(long, default_value_t = 6)]
    pub chroma_threshold: u8,
    /// Also write each fit camera's print masks into this directory of the scene
    /// (`<DIR>/<camera>/NNNNNN.png`, for a `[print]` table): the silhouette's pixels of
    /// saturated colour.
    #[arg(long, value_name = "DIR")]
    pub prints: Option<PathBuf>,
    /// A pixel is print where (max − min) / max of its channels exceeds this.
    #[arg(long, default_value_t = PrintSettings::SATURATION)]
    pub saturation: f64,
    /// Replace masks that are already there.
    #[arg(long)]
    pub force: bool,
}

#[derive(Debug, Args)]
pub struct BenchAttractorsArgs {
    /// A synthetic scene directory with colour frames and truth (from `clothfit synth`).
    pub scene: PathBuf,
    /// Tracking methods whose tracks pull on the cloth (tracked first when the scene's
    /// `tracks/<method>.json` is missing).
    #[arg(
        long,
        default_value = "markers,reference,uvless",
        value_delimiter = ','
    )]
    pub methods: Vec<String>,
    /// Attraction laws: linear, reciprocal, inverse-square.
    #[arg(
        long,
        default_value = "linear,reciprocal,inverse-square",
        value_delimiter = ','
    )]
    pub laws: Vec<String>,
    /// Stiffnesses k of the law (N/m, N·m or N·m²).
    #[arg(long, default_value = "0.01,0.1,1,10,100,1000", value_delimiter = ',')]
    pub stiffness: Vec<f64>,
    /// Largest pull of one attractor, N (`inf`: none).
    #[arg(long, default_value_t = clothfit_cloth::tracks::AttractorSettings::DEFAULT_MAX_FORCE)]
    pub max_force: f64,
    /// Fit only the first N frames.
    #[arg(long, default_value_t = 30)]
    pub frames: u32,
    /// Fabric candidates per fit (1: the scene's start fabric, so that only the attractors
    /// change between fits).
    #[arg(long, default_value_t = 1)]
    pub max_evaluations: u64,
    /// Threads per fit.
    #[arg(long, default_value_t = 2, value_parser = clap::value_parser!(u32).range(1..=256))]
    pub threads: u32,
    /// Directory for attractors.csv and plots (default: bench-attractors).
    #[arg(long, default_value = "bench-attractors")]
    pub out: PathBuf,
}
