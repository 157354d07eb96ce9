//! The options of the command line (clap): the commands, their arguments and help, and their
//! conversion to the library's parameters and the plain types of the rest of `cli/`. The only
//! module that knows clap; `main.rs` runs the parsed command.

use std::path::PathBuf;

use clap::{Args, Parser, Subcommand};

use straighten::export::ExportFormat;
use straighten::params::{Framing, HoughParams, Interpolation, SolverParams, VoteWeight};
use straighten::{BackendChoice, CorrectParams, EstimateParams, GradientChoice, ModelKind, RemapChoice, VoterChoice};

use super::error::Usage;
use super::inputs::InputSpec;
use super::tasks::ExportSpec;

pub(crate) const EXIT_CODES: &str = "\
Exit status:
  0  every input was processed
  1  at least one input failed (the others were processed; see the summary line)
  2  usage error (bad option or parameter value); nothing was processed
  130, 143  stopped by SIGINT or SIGTERM: the images in flight are finished, no new input is
     started, no temporary file is left (a second signal ends the process at once);
     --skip-existing resumes
  141  standard output was closed (a closed pipe, e.g. `| head -1`): stopped quietly

Inputs whose lines cannot be found are failures: no corrected image is written for them, and
with --json their line says \"failed\": true with the reason.";

/// Estimate and correct lens distortion from the straight lines of a photograph, on the GPU
/// (IPOL 2016.130, two-parameter division or polynomial model).
#[derive(Parser, Debug)]
#[command(name = "straighten", version, about, after_help = EXIT_CODES)]
pub(crate) struct Cli {
    #[command(subcommand)]
    pub(crate) command: Command,
    /// Say more: the adapter, each image's result (-vv: every stage's time).
    #[arg(short, long, action = clap::ArgAction::Count, global = true)]
    pub(crate) verbose: u8,
    /// Print nothing but errors and the JSON asked for.
    #[arg(short, long, global = true)]
    pub(crate) quiet: bool,
    /// Which wgpu backend to use (auto tries Vulkan/Metal/DX12, then GL; on a Linux machine
    /// without a GPU it opens no device and runs every stage natively on the CPU, as cpu does).
    /// Default: auto, or WGPU_BACKEND (vulkan, gl, metal, dx12) when set.
    #[arg(long, value_enum, global = true)]
    pub(crate) backend: Option<BackendChoice>,
    /// Print the wall time of each stage of each image on stderr.
    #[arg(long, global = true)]
    pub(crate) timings: bool,
    /// Where the Hough transform votes: auto (GPU kernels on a GPU, the native CPU voter on a
    /// CPU adapter such as lavapipe), gpu or cpu. All give the same result.
    #[arg(long, value_enum, default_value_t = VoterChoice::default(), global = true)]
    pub(crate) voter: VoterChoice,
    /// Where the correction runs: auto (the remap kernel on a GPU, the native CPU correction on a
    /// CPU adapter such as lavapipe), gpu or cpu. Within one grey level of each other.
    #[arg(long, value_enum, default_value_t = RemapChoice::default(), global = true)]
    pub(crate) remap: RemapChoice,
    /// Where the Gaussian and the gradient run: auto (the kernels on a GPU, the native CPU path
    /// on a CPU adapter such as lavapipe), gpu or cpu. Within about 1e-3 grey level of each other.
    #[arg(long, value_enum, default_value_t = GradientChoice::default(), global = true)]
    pub(crate) gradient: GradientChoice,
    /// Images processed at the same time (default 3; large images wait for room: at most about
    /// 26 megapixels are in flight).
    #[arg(short, long, global = true, value_parser = clap::value_parser!(u16).range(1..=64))]
    pub(crate) jobs: Option<u16>,
}

#[derive(Subcommand, Debug)]
pub(crate) enum Command {
    /// Estimate the distortion of each image and write the corrected image and its model.
    ///
    /// Writes <stem>_corrected.<ext> and <stem>.json (and with --diagnostics <stem>_edges.png
    /// and <stem>_lines.png) next to each input, or in --output-dir.
    Correct(CorrectArgs),
    /// Estimate the distortion model of each image and print it.
    Estimate(EstimateArgs),
    /// Correct images with a model saved by `correct` or `estimate --json`.
    Apply(ApplyArgs),
    /// Convert a model file for another tool (STMap, COLMAP, OpenCV, Lensfun, Hugin, ffmpeg).
    ///
    /// Writes <stem>_<format>.<ext> next to the model file (or in --output-dir) and prints how
    /// well the exported model reproduces ours.
    Export(ExportArgs),
}

#[derive(Args, Debug, Clone)]
pub(crate) struct ExportOpts {
    /// Also export the model for these tools (repeatable).
    #[arg(long = "export", value_enum, value_name = "FORMAT")]
    pub(crate) export: Vec<ExportFormat>,
    /// Focal length in pixels for the pinhole exports (default: 1.2 x the larger side).
    #[arg(long, value_name = "PX")]
    pub(crate) focal: Option<f64>,
    /// Focal length of the lens in millimetres, for the Lensfun entry.
    #[arg(long, value_name = "MM")]
    pub(crate) focal_mm: Option<f64>,
}

#[derive(Args, Debug)]
pub(crate) struct ExportArgs {
    /// The model: a JSON file written by `correct` or printed by `estimate --json` (it must
    /// record the image size).
    #[arg(value_name = "MODEL.json")]
    pub(crate) model: PathBuf,
    /// Target format (repeatable).
    #[arg(long = "to", value_enum, required = true, value_name = "FORMAT")]
    pub(crate) to: Vec<ExportFormat>,
    /// Write the files in this directory instead of next to the model file.
    #[arg(short = 'o', long, value_name = "DIR")]
    pub(crate) output_dir: Option<PathBuf>,
    /// Overwrite existing files.
    #[arg(long)]
    pub(crate) force: bool,
    /// Focal length in pixels for the pinhole exports (default: 1.2 x the larger side).
    #[arg(long, value_name = "PX")]
    pub(crate) focal: Option<f64>,
    /// Focal length of the lens in millimetres, for the Lensfun entry.
    #[arg(long, value_name = "MM")]
    pub(crate) focal_mm: Option<f64>,
    #[command(flatten)]
    pub(crate) stmap: StmapFrame,
}

/// The corrected frame an STMap refers to (`export`, `estimate --export stmap`).
#[derive(Args, Debug, Clone, Copy)]
pub(crate) struct StmapFrame {
    /// Framing of the corrected image the STMaps refer to.
    #[arg(long, value_enum, default_value_t = CorrectParams::default().framing)]
    pub(crate) framing: Framing,
    /// Size of the corrected image the STMaps refer to, WxH (default: the input's).
    #[arg(long, value_name = "WxH")]
    pub(crate) output_size: Option<super::inputs::Size>,
}

impl StmapFrame {
    pub(crate) fn correct_params(self) -> CorrectParams {
        let mut p = CorrectParams::default();
        p.framing = self.framing;
        p.output_size = self.output_size.map(|s| (s.width, s.height));
        p
    }
}

#[derive(Args, Debug, Clone)]
pub(crate) struct InputArgs {
    /// Image files or directories.
    #[arg(value_name = "IMG")]
    pub(crate) inputs: Vec<PathBuf>,
    /// Descend into subdirectories of directory inputs.
    #[arg(short = 'r', long)]
    pub(crate) recursive: bool,
    /// Read more input paths from this file, one per line ("-" for standard input).
    #[arg(long, value_name = "LIST")]
    pub(crate) files_from: Option<PathBuf>,
    /// Process only the K-th of N deterministic slices of the input list, to spread a batch over
    /// N machines. K is 1..=N or 0..N-1: it is taken modulo N (0/N is N/N), so both `seq N` and
    /// `seq 0 N-1` give every slice once. `auto` takes K and N from a Slurm job array
    /// (SLURM_ARRAY_TASK_ID, _MIN, _STEP, _COUNT); `auto/N` takes K from SLURM_ARRAY_TASK_ID or a
    /// Kubernetes Indexed Job's 0-based JOB_COMPLETION_INDEX.
    #[arg(long, value_name = "K/N|auto|auto/N")]
    pub(crate) shard: Option<ShardArg>,
}

#[derive(Args, Debug, Clone)]
pub(crate) struct EstimationArgs {
    /// Distortion model to estimate.
    #[arg(long = "model", value_enum, default_value_t = EstimateParams::default().model)]
    pub(crate) model: ModelKind,
    /// High Canny threshold, a percentile of the gradient norm in (0, 1).
    #[arg(long, default_value_t = 0.8, allow_negative_numbers = true)]
    pub(crate) canny_high: f64,
    /// Low Canny threshold, a percentile of the gradient norm in (0, canny-high].
    #[arg(long, default_value_t = 0.7, allow_negative_numbers = true)]
    pub(crate) canny_low: f64,
    /// Smallest normalised distortion parameter of the Hough transform.
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    pub(crate) p_min: f64,
    /// Largest normalised distortion parameter of the Hough transform.
    #[arg(long, default_value_t = 3.0, allow_negative_numbers = true)]
    pub(crate) p_max: f64,
    /// Maximum distance between a point and its line, in pixels.
    #[arg(long, default_value_t = 3.0, allow_negative_numbers = true)]
    pub(crate) max_distance: f64,
    /// Maximum difference between a point's orientation and its line's, in degrees, in (0, 90].
    #[arg(long, default_value_t = 10.0, allow_negative_numbers = true)]
    pub(crate) max_angle: f64,
    /// Keep the distortion centre at the image centre.
    #[arg(long = "no-centre-opt", visible_alias = "no-center-opt")]
    pub(crate) no_centre_opt: bool,
    /// Locate the edge points to a fraction of a pixel across their edge (default: at pixel
    /// centres, as the paper).
    #[arg(long)]
    pub(crate) subpixel: bool,
    /// Return the model of the iterative optimisation as the paper does (default: the points
    /// and lines that model does not straighten are then dropped and E minimised once more).
    #[arg(long)]
    pub(crate) no_trim: bool,
    /// Refine only from the first Hough call's best slice, as the paper (default: also from the
    /// top of its range when the lines are as straight there, keeping the straighter model).
    #[arg(long)]
    pub(crate) no_top_start: bool,
    /// Refuse an estimate whose model from the best slice has a shape no lens has, as the gate
    /// finds it (default: refine from the top of the range too, and keep that model where the
    /// gate accepts it and it straightens its lines better; the JSON's `refused_start` says so).
    #[arg(long)]
    pub(crate) no_refused_start: bool,
    /// Keep the optimised distortion centre however near the image centre it lies (default:
    /// where it is within 2 sigma of it and holding it there changes the correction by less than
    /// its uncertainty, the lines do not tell the two apart, and the centre is held at the image
    /// centre; the JSON's `centre_fallback` says so).
    #[arg(long, alias = "no-center-fallback")]
    pub(crate) no_centre_fallback: bool,
    /// In that last minimisation, keep the points at their pixel centres (default: each at the
    /// sub-pixel position of its edge; the lines are the same).
    #[arg(long)]
    pub(crate) no_subpixel_refinement: bool,
    /// Passes of that trimmed refinement: each trims the captured lines with the model of the
    /// pass before and minimises E again (1 to 100).
    #[arg(long, value_name = "N", default_value_t = SolverParams::default().trim_passes)]
    pub(crate) trim_passes: u32,
    /// Weight of a Hough vote: the authors' (distance and angle) or the paper's Alg. 12 (distance).
    #[arg(long, value_enum, default_value_t = HoughParams::default().vote_weight)]
    pub(crate) vote_weight: VoteWeight,
    /// Drop the edge points within PX pixels of the rim of a constant surround (a circular
    /// fisheye's black border, a letterbox, a thin frame on any side: the JSON's `frame`); 0
    /// keeps them, as the paper.
    #[arg(long, value_name = "PX", default_value_t = straighten::params::CleanParams::default().rim_margin_px, allow_negative_numbers = true)]
    pub(crate) rim_margin: f64,
    /// Refuse an estimate whose centre or edge uncertainty (one sigma, pixels) exceeds PX
    /// (default: refuse a correction whose uncertainty over the picture is over three quarters of
    /// the correction and over 1.5 % of the diagonal, a lens whose lines straighten only far beyond the
    /// Hough range, a pincushion that pulls points in to under half their radius, a pincushion
    /// near the centre inside a barrel of over 10 % at the rim, or a pincushion circular fisheye;
    /// `inf` disables the gate).
    #[arg(long, value_name = "PX", allow_negative_numbers = true)]
    pub(crate) max_uncertainty: Option<f64>,
}

#[derive(Args, Debug, Clone)]
pub(crate) struct OutputArgs {
    /// Write the outputs in this directory instead of next to each input.
    #[arg(short = 'o', long, value_name = "DIR")]
    pub(crate) output_dir: Option<PathBuf>,
    /// Overwrite existing outputs.
    #[arg(long)]
    pub(crate) force: bool,
    /// Skip inputs whose corrected image already exists (to resume an interrupted batch).
    #[arg(long, conflicts_with = "force")]
    pub(crate) skip_existing: bool,
    /// How the corrected image fills the frame.
    #[arg(long, value_enum, default_value_t = CorrectParams::default().framing)]
    pub(crate) framing: Framing,
    /// Resampling filter.
    #[arg(long, value_enum, default_value_t = CorrectParams::default().interpolation)]
    pub(crate) interpolation: Interpolation,
    /// Size of the corrected image, WxH (default: the input's).
    #[arg(long, value_name = "WxH")]
    pub(crate) output_size: Option<super::inputs::Size>,
    /// JPEG quality of JPEG outputs, 1–100.
    #[arg(long, default_value_t = 95, value_parser = clap::value_parser!(u8).range(1..=100))]
    pub(crate) quality: u8,
}

/// How a clip's joint estimate samples it.
#[derive(Args, Debug, Clone)]
pub(crate) struct SampleArgs {
    /// Video clips: frames sampled evenly across the clip for its joint estimate.
    #[arg(long, value_name = "N", default_value_t = 24, value_parser = clap::value_parser!(u16).range(1..=1000))]
    pub(crate) sample_frames: u16,
}

/// How a corrected clip is encoded (by the system's ffmpeg).
#[derive(Args, Debug, Clone)]
pub(crate) struct EncodeArgs {
    /// Video clips: ffmpeg's video encoder for the corrected clip.
    #[arg(long, value_name = "ENCODER", default_value = "libx264")]
    pub(crate) video_codec: String,
    /// Video clips: the encoder's constant rate factor.
    #[arg(long, default_value_t = 18, value_parser = clap::value_parser!(u8).range(0..=63))]
    pub(crate) crf: u8,
    /// Video clips: the encoder's preset.
    #[arg(long, default_value = "medium")]
    pub(crate) preset: String,
}

impl EncodeArgs {
    pub(crate) fn options(&self, sample_frames: usize) -> super::video::VideoOptions {
        super::video::VideoOptions { sample_frames, codec: self.video_codec.clone(), crf: self.crf, preset: self.preset.clone() }
    }
}

#[derive(Args, Debug)]
pub(crate) struct CorrectArgs {
    #[command(flatten)]
    pub(crate) input: InputArgs,
    #[command(flatten)]
    pub(crate) estimation: EstimationArgs,
    #[command(flatten)]
    pub(crate) output: OutputArgs,
    /// Also write <stem>_edges.png (the cleaned edges) and <stem>_lines.png (the lines found).
    #[arg(long)]
    pub(crate) diagnostics: bool,
    /// Print one JSON object per image on stdout.
    #[arg(long)]
    pub(crate) json: bool,
    #[command(flatten)]
    pub(crate) exports: ExportOpts,
    #[command(flatten)]
    pub(crate) sample: SampleArgs,
    #[command(flatten)]
    pub(crate) encode: EncodeArgs,
}

#[derive(Args, Debug)]
pub(crate) struct EstimateArgs {
    #[command(flatten)]
    pub(crate) input: InputArgs,
    #[command(flatten)]
    pub(crate) estimation: EstimationArgs,
    /// Print one JSON object per image on stdout (one per line).
    #[arg(long)]
    pub(crate) json: bool,
    #[command(flatten)]
    pub(crate) exports: ExportOpts,
    /// Where --export writes (default: next to each input).
    #[arg(short = 'o', long, value_name = "DIR")]
    pub(crate) output_dir: Option<PathBuf>,
    /// Fit one model to the lines of all the images (the same lens and settings, the same
    /// size), for lenses where no single image has enough lines.
    #[arg(long)]
    pub(crate) joint: bool,
    /// Overwrite existing exported files.
    #[arg(long)]
    pub(crate) force: bool,
    #[command(flatten)]
    pub(crate) stmap: StmapFrame,
    #[command(flatten)]
    pub(crate) sample: SampleArgs,
}

#[derive(Args, Debug)]
pub(crate) struct ApplyArgs {
    /// The model: a JSON file written by `correct`, or printed by `estimate --json`.
    #[arg(long = "model", value_name = "FILE.json")]
    pub(crate) model: PathBuf,
    #[command(flatten)]
    pub(crate) input: InputArgs,
    #[command(flatten)]
    pub(crate) output: OutputArgs,
    /// Print one JSON object per image on stdout.
    #[arg(long)]
    pub(crate) json: bool,
    #[command(flatten)]
    pub(crate) encode: EncodeArgs,
}

impl EstimationArgs {
    pub(crate) fn params(&self) -> EstimateParams {
        let mut p = EstimateParams::default();
        p.model = self.model;
        p.edges.canny_high = self.canny_high;
        p.edges.canny_low = self.canny_low;
        p.hough.p_min = self.p_min;
        p.hough.p_max = self.p_max;
        p.hough.max_distance_px = self.max_distance;
        p.hough.max_angle_deg = self.max_angle;
        p.hough.vote_weight = self.vote_weight;
        p.clean.rim_margin_px = self.rim_margin;
        if self.no_centre_opt {
            p.solver.centre = straighten::CentreStrategy::Fixed;
        }
        if self.subpixel {
            p.edges.subpixel = true;
        }
        if self.no_trim {
            p.solver.trim = false;
        }
        if self.no_top_start {
            p.solver.top_start = false;
        }
        if self.no_refused_start {
            p.solver.refused_start = false;
        }
        if self.no_centre_fallback {
            p.solver.centre_fallback = false;
        }
        if self.no_subpixel_refinement {
            p.solver.subpixel_refinement = false;
        }
        p.solver.trim_passes = self.trim_passes;
        p.max_uncertainty_px = self.max_uncertainty;
        p
    }
}

impl OutputArgs {
    pub(crate) fn correct_params(&self) -> CorrectParams {
        let mut p = CorrectParams::default();
        p.framing = self.framing;
        p.interpolation = self.interpolation;
        p.output_size = self.output_size.map(|s| (s.width, s.height));
        p
    }
}

/// `--shard`: given, or from the job scheduler.
#[derive(Clone, Copy, Debug)]
pub(crate) enum ShardArg {
    Given(super::inputs::Shard),
    Auto(Option<usize>),
}

impl std::str::FromStr for ShardArg {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s.trim().strip_prefix("auto") {
            Some("") => Ok(ShardArg::Auto(None)),
            Some(rest) => {
                let n = rest.strip_prefix('/').and_then(|n| n.trim().parse::<usize>().ok()).filter(|&n| n > 0);
                n.map(|n| ShardArg::Auto(Some(n))).ok_or_else(|| format!("expected auto or auto/N, got {s:?}"))
            }
            None => s.parse().map(ShardArg::Given),
        }
    }
}

impl InputArgs {
    pub(crate) fn spec(&self) -> Result<InputSpec, Usage> {
        let shard = match self.shard {
            None => None,
            Some(ShardArg::Given(s)) => Some(s),
            Some(ShardArg::Auto(n)) => Some(super::inputs::scheduler_shard(n, |k| std::env::var(k).ok())?),
        };
        Ok(InputSpec { inputs: self.inputs.clone(), recursive: self.recursive, files_from: self.files_from.clone(), shard })
    }
}

impl ExportOpts {
    pub(crate) fn spec(&self) -> ExportSpec {
        ExportSpec { formats: self.export.clone(), focal_px: self.focal, focal_mm: self.focal_mm }
    }
}
