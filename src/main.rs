//! The `straighten` command line: argument parsing and the per-command drivers. The batch
//! machinery (decode → GPU → encode pipeline, atomic writes, ordered reporting) is in `cli/`.

mod cli;

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Args, Parser, Subcommand, ValueEnum};

use straighten::params::{Framing, Interpolation, VoteWeight};
use straighten::{BackendChoice, EstimateParams, ModelKind};

const EXIT_CODES: &str = "\
Exit status:
  0  every input was processed
  1  at least one input failed (the others were processed; see the summary line)
  2  usage error (bad option or parameter value); nothing was processed

Inputs whose lines cannot be found are failures: no corrected image is written for them, and
with --json their line says \"failed\": true with the reason.";

/// Estimate and correct lens distortion from the straight lines of a photograph, on the GPU
/// (IPOL 2016.130, two-parameter division or polynomial model).
#[derive(Parser, Debug)]
#[command(name = "straighten", version, about, after_help = EXIT_CODES)]
struct Cli {
    #[command(subcommand)]
    command: Command,
    /// Say more: the adapter, each image's result (-vv: every stage's time).
    #[arg(short, long, action = clap::ArgAction::Count, global = true)]
    verbose: u8,
    /// Print nothing but errors and the JSON asked for.
    #[arg(short, long, global = true)]
    quiet: bool,
    /// Which wgpu backend to use (auto tries Vulkan/Metal/DX12, then GL). Default: auto, or
    /// WGPU_BACKEND (vulkan, gl, metal, dx12) when set.
    #[arg(long, value_enum, global = true)]
    backend: Option<Backend>,
    /// Print the wall time of each stage of each image on stderr.
    #[arg(long, global = true)]
    timings: bool,
    /// Where the Hough transform votes: auto (GPU kernels on a GPU, the native CPU voter on a
    /// CPU adapter such as lavapipe), gpu or cpu. All give the same result.
    #[arg(long, value_enum, default_value_t = Voter::Auto, global = true)]
    voter: Voter,
    /// Images processed at the same time (default 3; large images wait for room: at most about
    /// 26 megapixels are in flight).
    #[arg(short, long, global = true, value_parser = clap::value_parser!(u16).range(1..=64))]
    jobs: Option<u16>,
}

#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
enum Voter {
    Auto,
    Gpu,
    Cpu,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Estimate the distortion of each image and write the corrected image and its model.
    ///
    /// Writes <stem>_corrected.<ext> and <stem>.json (and with --diagnostics <stem>_edges.png
    /// and <stem>_lines.png) next to each input, or in --output-dir.
    Correct(CorrectArgs),
    /// Estimate the distortion model of each image and print it.
    Estimate(EstimateArgs),
    /// Correct images with a model saved by `correct` or `estimate --json`.
    Apply(ApplyArgs),
    /// Convert a model file for another tool (STMap, COLMAP, OpenCV, Lensfun, Hugin).
    ///
    /// Writes <stem>_<format>.<ext> next to the model file (or in --output-dir) and prints how
    /// well the exported model reproduces ours.
    Export(ExportArgs),
}

#[derive(Args, Debug, Clone)]
pub struct ExportOpts {
    /// Also export the model for these tools (repeatable).
    #[arg(long = "export", value_enum, value_name = "FORMAT")]
    pub export: Vec<ExportFormatArg>,
    /// Focal length in pixels for the pinhole exports (default: 1.2 x the larger side).
    #[arg(long, value_name = "PX")]
    pub focal: Option<f64>,
    /// Focal length of the lens in millimetres, for the Lensfun entry.
    #[arg(long, value_name = "MM")]
    pub focal_mm: Option<f64>,
}

#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum ExportFormatArg {
    Stmap,
    Colmap,
    Opencv,
    OpencvFisheye,
    Lensfun,
    Hugin,
}

impl ExportFormatArg {
    pub fn format(self) -> straighten::export::ExportFormat {
        use straighten::export::ExportFormat as F;
        match self {
            ExportFormatArg::Stmap => F::Stmap,
            ExportFormatArg::Colmap => F::Colmap,
            ExportFormatArg::Opencv => F::Opencv,
            ExportFormatArg::OpencvFisheye => F::OpencvFisheye,
            ExportFormatArg::Lensfun => F::Lensfun,
            ExportFormatArg::Hugin => F::Hugin,
        }
    }
}

#[derive(Args, Debug)]
struct ExportArgs {
    /// The model: a JSON file written by `correct` or printed by `estimate --json` (it must
    /// record the image size).
    #[arg(value_name = "MODEL.json")]
    model: PathBuf,
    /// Target format (repeatable).
    #[arg(long = "to", value_enum, required = true, value_name = "FORMAT")]
    to: Vec<ExportFormatArg>,
    /// Write the files in this directory instead of next to the model file.
    #[arg(short = 'o', long, value_name = "DIR")]
    output_dir: Option<PathBuf>,
    /// Overwrite existing files.
    #[arg(long)]
    force: bool,
    /// Focal length in pixels for the pinhole exports (default: 1.2 x the larger side).
    #[arg(long, value_name = "PX")]
    focal: Option<f64>,
    /// Focal length of the lens in millimetres, for the Lensfun entry.
    #[arg(long, value_name = "MM")]
    focal_mm: Option<f64>,
    /// Framing of the corrected image the STMaps refer to.
    #[arg(long, value_enum, default_value_t = FramingArg::Authors)]
    framing: FramingArg,
}

#[derive(Args, Debug, Clone)]
pub struct InputArgs {
    /// Image files or directories.
    #[arg(value_name = "IMG")]
    pub inputs: Vec<PathBuf>,
    /// Descend into subdirectories of directory inputs.
    #[arg(short = 'r', long)]
    pub recursive: bool,
    /// Read more input paths from this file, one per line ("-" for standard input).
    #[arg(long, value_name = "LIST")]
    pub files_from: Option<PathBuf>,
    /// Process only the K-th of N deterministic slices of the input list (K in 1..=N), to spread a
    /// batch over N machines.
    #[arg(long, value_name = "K/N")]
    pub shard: Option<cli::inputs::Shard>,
}

#[derive(Args, Debug, Clone)]
pub struct EstimationArgs {
    /// Distortion model to estimate.
    #[arg(long = "model", value_enum, default_value_t = ModelArg::Division)]
    pub model: ModelArg,
    /// High Canny threshold, a percentile of the gradient norm in (0, 1).
    #[arg(long, default_value_t = 0.8, allow_negative_numbers = true)]
    pub canny_high: f64,
    /// Low Canny threshold, a percentile of the gradient norm in (0, canny-high].
    #[arg(long, default_value_t = 0.7, allow_negative_numbers = true)]
    pub canny_low: f64,
    /// Smallest normalised distortion parameter of the Hough transform.
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    pub p_min: f64,
    /// Largest normalised distortion parameter of the Hough transform.
    #[arg(long, default_value_t = 3.0, allow_negative_numbers = true)]
    pub p_max: f64,
    /// Maximum distance between a point and its line, in pixels.
    #[arg(long, default_value_t = 3.0, allow_negative_numbers = true)]
    pub max_distance: f64,
    /// Maximum difference between a point's orientation and its line's, in degrees, in (0, 90].
    #[arg(long, default_value_t = 10.0, allow_negative_numbers = true)]
    pub max_angle: f64,
    /// Keep the distortion centre at the image centre.
    #[arg(long = "no-center-opt", visible_alias = "no-centre-opt")]
    pub no_centre_opt: bool,
    /// Weight of a Hough vote: the authors' (distance and angle) or the paper's Alg. 12 (distance).
    #[arg(long, value_enum, default_value_t = VoteWeightArg::DistanceAndAngle)]
    pub vote_weight: VoteWeightArg,
}

#[derive(Args, Debug, Clone)]
pub struct OutputArgs {
    /// Write the outputs in this directory instead of next to each input.
    #[arg(short = 'o', long, value_name = "DIR")]
    pub output_dir: Option<PathBuf>,
    /// Overwrite existing outputs.
    #[arg(long)]
    pub force: bool,
    /// Skip inputs whose corrected image already exists (to resume an interrupted batch).
    #[arg(long, conflicts_with = "force")]
    pub skip_existing: bool,
    /// How the corrected image fills the frame.
    #[arg(long, value_enum, default_value_t = FramingArg::Authors)]
    pub framing: FramingArg,
    /// Resampling filter.
    #[arg(long, value_enum, default_value_t = InterpolationArg::Bilinear)]
    pub interpolation: InterpolationArg,
    /// Size of the corrected image, WxH (default: the input's).
    #[arg(long, value_name = "WxH")]
    pub output_size: Option<cli::inputs::Size>,
    /// JPEG quality of JPEG outputs, 1–100.
    #[arg(long, default_value_t = 95, value_parser = clap::value_parser!(u8).range(1..=100))]
    pub quality: u8,
}

#[derive(Args, Debug)]
struct CorrectArgs {
    #[command(flatten)]
    input: InputArgs,
    #[command(flatten)]
    estimation: EstimationArgs,
    #[command(flatten)]
    output: OutputArgs,
    /// Also write <stem>_edges.png (the cleaned edges) and <stem>_lines.png (the lines found).
    #[arg(long)]
    diagnostics: bool,
    /// Print one JSON object per image on stdout.
    #[arg(long)]
    json: bool,
    #[command(flatten)]
    exports: ExportOpts,
}

#[derive(Args, Debug)]
struct EstimateArgs {
    #[command(flatten)]
    input: InputArgs,
    #[command(flatten)]
    estimation: EstimationArgs,
    /// Print one JSON object per image on stdout (one per line).
    #[arg(long)]
    json: bool,
    #[command(flatten)]
    exports: ExportOpts,
    /// Where --export writes (default: next to each input).
    #[arg(short = 'o', long, value_name = "DIR")]
    output_dir: Option<PathBuf>,
    /// Fit one model to the lines of all the images (the same lens and settings, the same
    /// size), for lenses where no single image has enough lines.
    #[arg(long)]
    joint: bool,
    /// Overwrite existing exported files.
    #[arg(long)]
    force: bool,
}

#[derive(Args, Debug)]
struct ApplyArgs {
    /// The model: a JSON file written by `correct`, or printed by `estimate --json`.
    #[arg(long = "model", value_name = "FILE.json")]
    model: PathBuf,
    #[command(flatten)]
    input: InputArgs,
    #[command(flatten)]
    output: OutputArgs,
    /// Print one JSON object per image on stdout.
    #[arg(long)]
    json: bool,
}

#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
enum Backend {
    Auto,
    Vulkan,
    Gl,
    Metal,
    Dx12,
}

#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum ModelArg {
    Division,
    Polynomial,
}

#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum VoteWeightArg {
    DistanceAndAngle,
    Distance,
}

#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum FramingArg {
    Authors,
    Same,
    Fit,
    Fill,
}

#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum InterpolationArg {
    Bilinear,
    Bicubic,
    Lanczos3,
}

impl EstimationArgs {
    pub fn params(&self) -> EstimateParams {
        let mut p = EstimateParams::default();
        p.model = match self.model {
            ModelArg::Division => ModelKind::Division,
            ModelArg::Polynomial => ModelKind::Polynomial,
        };
        p.edges.canny_high = self.canny_high;
        p.edges.canny_low = self.canny_low;
        p.hough.p_min = self.p_min;
        p.hough.p_max = self.p_max;
        p.hough.max_distance_px = self.max_distance;
        p.hough.max_angle_deg = self.max_angle;
        p.hough.vote_weight = match self.vote_weight {
            VoteWeightArg::DistanceAndAngle => VoteWeight::DistanceAndAngle,
            VoteWeightArg::Distance => VoteWeight::Distance,
        };
        if self.no_centre_opt {
            p.solver.centre = straighten::CentreStrategy::Fixed;
        }
        p
    }
}

impl OutputArgs {
    pub fn correct_params(&self) -> straighten::CorrectParams {
        straighten::CorrectParams {
            framing: match self.framing {
                FramingArg::Authors => Framing::Authors,
                FramingArg::Same => Framing::Same,
                FramingArg::Fit => Framing::Fit,
                FramingArg::Fill => Framing::Fill,
            },
            interpolation: match self.interpolation {
                InterpolationArg::Bilinear => Interpolation::Bilinear,
                InterpolationArg::Bicubic => Interpolation::Bicubic,
                InterpolationArg::Lanczos3 => Interpolation::Lanczos3,
            },
            output_size: self.output_size.map(|s| (s.width, s.height)),
        }
    }
}

fn backend(b: Backend) -> BackendChoice {
    match b {
        Backend::Auto => BackendChoice::Auto,
        Backend::Vulkan => BackendChoice::Vulkan,
        Backend::Gl => BackendChoice::Gl,
        Backend::Metal => BackendChoice::Metal,
        Backend::Dx12 => BackendChoice::Dx12,
    }
}

/// Mesa's software drivers print `error: XDG_RUNTIME_DIR is invalid or not set` when the
/// variable is missing (typical on servers and in containers). It is harmless; give them a
/// private directory for the run so that users are not left wondering.
fn quiet_mesa_runtime_dir() -> Option<tempfile::TempDir> {
    let ok = std::env::var_os("XDG_RUNTIME_DIR").is_some_and(|d| std::path::Path::new(&d).is_dir());
    if ok {
        return None;
    }
    let dir = tempfile::Builder::new().prefix("straighten-runtime-").tempdir().ok()?;
    std::env::set_var("XDG_RUNTIME_DIR", dir.path());
    Some(dir)
}

fn main() -> ExitCode {
    // Parsed first: clap exits the process on --help and usage errors, before any drop.
    let cli = Cli::parse();
    let _runtime_dir = quiet_mesa_runtime_dir();
    let log = cli::report::Log::new(cli.verbose, cli.quiet, cli.timings);
    let from_env = std::env::var("WGPU_BACKEND").ok().and_then(|v| Backend::from_str(v.trim(), true).ok());
    let choice = backend(cli.backend.or(from_env).unwrap_or(Backend::Auto));
    let voter = match cli.voter {
        Voter::Auto => straighten::VoterChoice::Auto,
        Voter::Gpu => straighten::VoterChoice::Gpu,
        Voter::Cpu => straighten::VoterChoice::Cpu,
    };
    let run = match cli.command {
        Command::Correct(a) => cli::batch::Job::correct(a.input, a.estimation.params(), a.output, a.diagnostics, a.json, a.exports),
        Command::Estimate(a) if a.joint => {
            return cli::batch::joint_command(&a.input, a.estimation.params(), a.json, &a.exports, a.output_dir.as_deref(), a.force, choice, voter, &log);
        }
        Command::Estimate(a) => cli::batch::Job::estimate(a.input, a.estimation.params(), a.json, a.exports, a.output_dir, a.force),
        Command::Apply(a) => cli::batch::Job::apply(a.input, a.model, a.output, a.json),
        Command::Export(a) => {
            let framing = OutputArgs {
                output_dir: None,
                force: false,
                skip_existing: false,
                framing: a.framing,
                interpolation: InterpolationArg::Bilinear,
                output_size: None,
                quality: 95,
            }
            .correct_params();
            let formats: Vec<_> = a.to.iter().map(|f| f.format()).collect();
            return cli::batch::export_command(&a.model, &formats, a.output_dir.as_deref(), a.force, a.focal, a.focal_mm, framing, &log);
        }
    };
    match run {
        Ok(job) => {
            let jobs = cli.jobs.map_or(3, usize::from);
            job.run(choice, voter, jobs, &log)
        }
        Err(usage) => {
            log.error(&usage);
            ExitCode::from(2)
        }
    }
}
