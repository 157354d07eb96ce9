//! The `straighten` command line: argument parsing, and turning the parsed options into the
//! tasks of `cli/` (the batch machinery: one scheduler, decode → device → write, atomic writes,
//! ordered reporting), which never sees a clap type.

mod cli;

use std::collections::HashMap;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Mutex;

use clap::{Args, Parser, Subcommand};

use straighten::export::ExportFormat;
use straighten::params::{Framing, HoughParams, Interpolation, SolverParams, VoteWeight};
use straighten::summary::parse_model;
use straighten::{BackendChoice, CorrectParams, EstimateParams, GradientChoice, ModelKind, RemapChoice, VoterChoice};

use cli::engine::{Devices, Gpu};
use cli::error::{CliError, Usage};
use cli::inputs::{expand, keep_shard, InputSpec};
use cli::names::{plan, Planned};
use cli::report::Log;
use cli::tasks::images::{ApplyTask, CorrectTask, EstimateTask};
use cli::tasks::{export::ExportTask, joint::JointTask, run_batch, Batch, ExportSpec, Exports};
use cli::write::Protected;

const EXIT_CODES: &str = "\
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
struct Cli {
    #[command(subcommand)]
    command: Command,
    /// Say more: the adapter, each image's result (-vv: every stage's time).
    #[arg(short, long, action = clap::ArgAction::Count, global = true)]
    verbose: u8,
    /// Print nothing but errors and the JSON asked for.
    #[arg(short, long, global = true)]
    quiet: bool,
    /// Which wgpu backend to use (auto tries Vulkan/Metal/DX12, then GL; on a Linux machine
    /// without a GPU it opens no device and runs every stage natively on the CPU, as cpu does).
    /// Default: auto, or WGPU_BACKEND (vulkan, gl, metal, dx12) when set.
    #[arg(long, value_enum, global = true)]
    backend: Option<BackendChoice>,
    /// Print the wall time of each stage of each image on stderr.
    #[arg(long, global = true)]
    timings: bool,
    /// Where the Hough transform votes: auto (GPU kernels on a GPU, the native CPU voter on a
    /// CPU adapter such as lavapipe), gpu or cpu. All give the same result.
    #[arg(long, value_enum, default_value_t = VoterChoice::default(), global = true)]
    voter: VoterChoice,
    /// Where the correction runs: auto (the remap kernel on a GPU, the native CPU correction on a
    /// CPU adapter such as lavapipe), gpu or cpu. Within one grey level of each other.
    #[arg(long, value_enum, default_value_t = RemapChoice::default(), global = true)]
    remap: RemapChoice,
    /// Where the Gaussian and the gradient run: auto (the kernels on a GPU, the native CPU path
    /// on a CPU adapter such as lavapipe), gpu or cpu. Within about 1e-3 grey level of each other.
    #[arg(long, value_enum, default_value_t = GradientChoice::default(), global = true)]
    gradient: GradientChoice,
    /// Images processed at the same time (default 3; large images wait for room: at most about
    /// 26 megapixels are in flight).
    #[arg(short, long, global = true, value_parser = clap::value_parser!(u16).range(1..=64))]
    jobs: Option<u16>,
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
    /// Convert a model file for another tool (STMap, COLMAP, OpenCV, Lensfun, Hugin, ffmpeg).
    ///
    /// Writes <stem>_<format>.<ext> next to the model file (or in --output-dir) and prints how
    /// well the exported model reproduces ours.
    Export(ExportArgs),
}

#[derive(Args, Debug, Clone)]
struct ExportOpts {
    /// Also export the model for these tools (repeatable).
    #[arg(long = "export", value_enum, value_name = "FORMAT")]
    export: Vec<ExportFormat>,
    /// Focal length in pixels for the pinhole exports (default: 1.2 x the larger side).
    #[arg(long, value_name = "PX")]
    focal: Option<f64>,
    /// Focal length of the lens in millimetres, for the Lensfun entry.
    #[arg(long, value_name = "MM")]
    focal_mm: Option<f64>,
}

#[derive(Args, Debug)]
struct ExportArgs {
    /// The model: a JSON file written by `correct` or printed by `estimate --json` (it must
    /// record the image size).
    #[arg(value_name = "MODEL.json")]
    model: PathBuf,
    /// Target format (repeatable).
    #[arg(long = "to", value_enum, required = true, value_name = "FORMAT")]
    to: Vec<ExportFormat>,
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
    #[command(flatten)]
    stmap: StmapFrame,
}

/// The corrected frame an STMap refers to (`export`, `estimate --export stmap`).
#[derive(Args, Debug, Clone, Copy)]
struct StmapFrame {
    /// Framing of the corrected image the STMaps refer to.
    #[arg(long, value_enum, default_value_t = CorrectParams::default().framing)]
    framing: Framing,
    /// Size of the corrected image the STMaps refer to, WxH (default: the input's).
    #[arg(long, value_name = "WxH")]
    output_size: Option<cli::inputs::Size>,
}

impl StmapFrame {
    fn correct_params(self) -> CorrectParams {
        let mut p = CorrectParams::default();
        p.framing = self.framing;
        p.output_size = self.output_size.map(|s| (s.width, s.height));
        p
    }
}

#[derive(Args, Debug, Clone)]
struct InputArgs {
    /// Image files or directories.
    #[arg(value_name = "IMG")]
    inputs: Vec<PathBuf>,
    /// Descend into subdirectories of directory inputs.
    #[arg(short = 'r', long)]
    recursive: bool,
    /// Read more input paths from this file, one per line ("-" for standard input).
    #[arg(long, value_name = "LIST")]
    files_from: Option<PathBuf>,
    /// Process only the K-th of N deterministic slices of the input list, to spread a batch over
    /// N machines. K is 1..=N or 0..N-1: it is taken modulo N (0/N is N/N), so both `seq N` and
    /// `seq 0 N-1` give every slice once. `auto` takes K and N from a Slurm job array
    /// (SLURM_ARRAY_TASK_ID, _MIN, _STEP, _COUNT); `auto/N` takes K from SLURM_ARRAY_TASK_ID or a
    /// Kubernetes Indexed Job's 0-based JOB_COMPLETION_INDEX.
    #[arg(long, value_name = "K/N|auto|auto/N")]
    shard: Option<ShardArg>,
}

#[derive(Args, Debug, Clone)]
struct EstimationArgs {
    /// Distortion model to estimate.
    #[arg(long = "model", value_enum, default_value_t = EstimateParams::default().model)]
    model: ModelKind,
    /// High Canny threshold, a percentile of the gradient norm in (0, 1).
    #[arg(long, default_value_t = 0.8, allow_negative_numbers = true)]
    canny_high: f64,
    /// Low Canny threshold, a percentile of the gradient norm in (0, canny-high].
    #[arg(long, default_value_t = 0.7, allow_negative_numbers = true)]
    canny_low: f64,
    /// Smallest normalised distortion parameter of the Hough transform.
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    p_min: f64,
    /// Largest normalised distortion parameter of the Hough transform.
    #[arg(long, default_value_t = 3.0, allow_negative_numbers = true)]
    p_max: f64,
    /// Maximum distance between a point and its line, in pixels.
    #[arg(long, default_value_t = 3.0, allow_negative_numbers = true)]
    max_distance: f64,
    /// Maximum difference between a point's orientation and its line's, in degrees, in (0, 90].
    #[arg(long, default_value_t = 10.0, allow_negative_numbers = true)]
    max_angle: f64,
    /// Keep the distortion centre at the image centre.
    #[arg(long = "no-centre-opt", visible_alias = "no-center-opt")]
    no_centre_opt: bool,
    /// Locate the edge points to a fraction of a pixel across their edge (default: at pixel
    /// centres, as the paper).
    #[arg(long)]
    subpixel: bool,
    /// Return the model of the iterative optimisation as the paper does (default: the points
    /// and lines that model does not straighten are then dropped and E minimised once more).
    #[arg(long)]
    no_trim: bool,
    /// Refine only from the first Hough call's best slice, as the paper (default: also from the
    /// top of its range when the lines are as straight there, keeping the straighter model).
    #[arg(long)]
    no_top_start: bool,
    /// Refuse an estimate whose model from the best slice has a shape no lens has, as the gate
    /// finds it (default: refine from the top of the range too, and keep that model where the
    /// gate accepts it and it straightens its lines better; the JSON's `refused_start` says so).
    #[arg(long)]
    no_refused_start: bool,
    /// Keep the optimised distortion centre however near the image centre it lies (default:
    /// where it is within 2 sigma of it and holding it there changes the correction by less than
    /// its uncertainty, the lines do not tell the two apart, and the centre is held at the image
    /// centre; the JSON's `centre_fallback` says so).
    #[arg(long, alias = "no-center-fallback")]
    no_centre_fallback: bool,
    /// In that last minimisation, keep the points at their pixel centres (default: each at the
    /// sub-pixel position of its edge; the lines are the same).
    #[arg(long)]
    no_subpixel_refinement: bool,
    /// Passes of that trimmed refinement: each trims the captured lines with the model of the
    /// pass before and minimises E again (1 to 100).
    #[arg(long, value_name = "N", default_value_t = SolverParams::default().trim_passes)]
    trim_passes: u32,
    /// Weight of a Hough vote: the authors' (distance and angle) or the paper's Alg. 12 (distance).
    #[arg(long, value_enum, default_value_t = HoughParams::default().vote_weight)]
    vote_weight: VoteWeight,
    /// Drop the edge points within PX pixels of the rim of a constant surround (a circular
    /// fisheye's black border, a letterbox, a thin frame on any side: the JSON's `frame`); 0
    /// keeps them, as the paper.
    #[arg(long, value_name = "PX", default_value_t = straighten::params::CleanParams::default().rim_margin_px, allow_negative_numbers = true)]
    rim_margin: f64,
    /// Refuse an estimate whose centre or edge uncertainty (one sigma, pixels) exceeds PX
    /// (default: refuse a correction whose uncertainty over the picture is over three quarters of
    /// the correction and over 1.5 % of the diagonal, a lens whose lines straighten only far beyond the
    /// Hough range, a pincushion that pulls points in to under half their radius, a pincushion
    /// near the centre inside a barrel of over 10 % at the rim, or a pincushion circular fisheye;
    /// `inf` disables the gate).
    #[arg(long, value_name = "PX", allow_negative_numbers = true)]
    max_uncertainty: Option<f64>,
}

#[derive(Args, Debug, Clone)]
struct OutputArgs {
    /// Write the outputs in this directory instead of next to each input.
    #[arg(short = 'o', long, value_name = "DIR")]
    output_dir: Option<PathBuf>,
    /// Overwrite existing outputs.
    #[arg(long)]
    force: bool,
    /// Skip inputs whose corrected image already exists (to resume an interrupted batch).
    #[arg(long, conflicts_with = "force")]
    skip_existing: bool,
    /// How the corrected image fills the frame.
    #[arg(long, value_enum, default_value_t = CorrectParams::default().framing)]
    framing: Framing,
    /// Resampling filter.
    #[arg(long, value_enum, default_value_t = CorrectParams::default().interpolation)]
    interpolation: Interpolation,
    /// Size of the corrected image, WxH (default: the input's).
    #[arg(long, value_name = "WxH")]
    output_size: Option<cli::inputs::Size>,
    /// JPEG quality of JPEG outputs, 1–100.
    #[arg(long, default_value_t = 95, value_parser = clap::value_parser!(u8).range(1..=100))]
    quality: u8,
}

/// How a clip's joint estimate samples it.
#[derive(Args, Debug, Clone)]
struct SampleArgs {
    /// Video clips: frames sampled evenly across the clip for its joint estimate.
    #[arg(long, value_name = "N", default_value_t = 24, value_parser = clap::value_parser!(u16).range(1..=1000))]
    sample_frames: u16,
}

/// How a corrected clip is encoded (by the system's ffmpeg).
#[derive(Args, Debug, Clone)]
struct EncodeArgs {
    /// Video clips: ffmpeg's video encoder for the corrected clip.
    #[arg(long, value_name = "ENCODER", default_value = "libx264")]
    video_codec: String,
    /// Video clips: the encoder's constant rate factor.
    #[arg(long, default_value_t = 18, value_parser = clap::value_parser!(u8).range(0..=63))]
    crf: u8,
    /// Video clips: the encoder's preset.
    #[arg(long, default_value = "medium")]
    preset: String,
}

impl EncodeArgs {
    fn options(&self, sample_frames: usize) -> cli::video::VideoOptions {
        cli::video::VideoOptions { sample_frames, codec: self.video_codec.clone(), crf: self.crf, preset: self.preset.clone() }
    }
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
    #[command(flatten)]
    sample: SampleArgs,
    #[command(flatten)]
    encode: EncodeArgs,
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
    #[command(flatten)]
    stmap: StmapFrame,
    #[command(flatten)]
    sample: SampleArgs,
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
    #[command(flatten)]
    encode: EncodeArgs,
}

impl EstimationArgs {
    fn params(&self) -> EstimateParams {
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
    fn correct_params(&self) -> CorrectParams {
        let mut p = CorrectParams::default();
        p.framing = self.framing;
        p.interpolation = self.interpolation;
        p.output_size = self.output_size.map(|s| (s.width, s.height));
        p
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

/// `--shard`: given, or from the job scheduler.
#[derive(Clone, Copy, Debug)]
enum ShardArg {
    Given(cli::inputs::Shard),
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
    fn spec(&self) -> Result<InputSpec, Usage> {
        let shard = match self.shard {
            None => None,
            Some(ShardArg::Given(s)) => Some(s),
            Some(ShardArg::Auto(n)) => Some(cli::inputs::scheduler_shard(n, |k| std::env::var(k).ok())?),
        };
        Ok(InputSpec { inputs: self.inputs.clone(), recursive: self.recursive, files_from: self.files_from.clone(), shard })
    }
}

impl ExportOpts {
    fn spec(&self) -> ExportSpec {
        ExportSpec { formats: self.export.clone(), focal_px: self.focal, focal_mm: self.focal_mm }
    }
}

/// The inputs, listed, their outputs planned (over the whole list), and this shard's kept.
fn batch(input: &InputArgs, output_dir: Option<&std::path::Path>, json: bool, skip_existing: bool, verb: &'static str) -> Result<Batch, Usage> {
    if let Some(dir) = output_dir.filter(|d| d.exists() && !d.is_dir()) {
        return Err(Usage::OutputNotADirectory(dir.to_path_buf()));
    }
    let spec = input.spec()?;
    let listed = expand(&spec, output_dir)?;
    // No output may replace an input of the whole batch, this shard's or another's.
    let inputs = Protected::new(listed.inputs.iter().map(|i| i.path.as_path()));
    let planned: Vec<Planned> = keep_shard(plan(&listed.inputs, output_dir), spec.shard);
    Ok(Batch { planned, inputs, list_errors: listed.failures, duplicates: listed.duplicates, json, skip_existing, results_on_stdout: false, verb })
}

/// The estimation parameters of the options, checked by the library (every front end the same).
fn validated(e: &EstimationArgs) -> Result<EstimateParams, Usage> {
    let p = e.params();
    p.validate().map_err(Usage::Parameter)?;
    Ok(p)
}

/// The video clips of a batch, taken out of it (they are run one after another, by
/// `cli::video`, before the images).
fn split_clips(mut batch: Batch) -> (Batch, Vec<Planned>) {
    let (clips, images): (Vec<Planned>, Vec<Planned>) = batch.planned.into_iter().partition(|p| cli::video::is_video(&p.input));
    batch.planned = images;
    (batch, clips)
}

/// The exit status of a batch whose clips gave `(done, failed)`: the images' batch when there
/// are images (or nothing at all, for its own messages), else the clips' alone, with a summary.
fn with_clips(batch: Batch, (done, failed): (usize, usize), verb: &str, log: &Log, images: impl FnOnce(Batch) -> ExitCode) -> ExitCode {
    let clips = done + failed;
    if clips > 0 && (done > 1 || failed > 0 || batch.planned.is_empty()) {
        log.info(&format!("{done} clip{} {verb}, {failed} failed", if done == 1 { "" } else { "s" }));
    }
    if clips > 0 && batch.planned.is_empty() && batch.list_errors.is_empty() {
        if let Some(signal) = cli::stop::requested() {
            return ExitCode::from(u8::try_from(128 + signal).unwrap_or(1));
        }
        return if failed > 0 { ExitCode::from(1) } else { ExitCode::SUCCESS };
    }
    let code = images(batch);
    if failed > 0 && code == ExitCode::SUCCESS {
        ExitCode::from(1)
    } else {
        code
    }
}

/// Run one command.
fn run(command: Command, devices: &dyn Devices, jobs: usize, log: &Log) -> Result<ExitCode, CliError> {
    let timings = log.timings;
    Ok(match command {
        Command::Correct(a) => {
            let params = validated(&a.estimation)?;
            let correct = a.output.correct_params();
            let exports = Exports::new(&a.exports.spec(), correct, log)?;
            let o = &a.output;
            let batch = batch(&a.input, o.output_dir.as_deref(), a.json, o.skip_existing, "corrected")?;
            // Resuming replaces what an interrupted run left of an input without its marker.
            let force = o.force || o.skip_existing;
            let (batch, clips) = split_clips(batch);
            let opts = a.encode.options(usize::from(a.sample.sample_frames));
            let clips = cli::video::run_clips(&clips, &cli::video::ClipJob::Correct, &params, &correct, &opts, a.json, o.force, devices, log);
            let task = CorrectTask { params, correct, diagnostics: a.diagnostics, exports, force, quality: o.quality, timings };
            with_clips(batch, clips, "corrected", log, |b| run_batch(&task, b, devices, jobs, log))
        }
        Command::Estimate(a) if a.joint => {
            let input = a.input.spec()?;
            let exports = a.exports.spec();
            let task = JointTask {
                input: &input,
                params: validated(&a.estimation)?,
                json: a.json,
                exports: &exports,
                correct: a.stmap.correct_params(),
                output_dir: a.output_dir.as_deref(),
                force: a.force,
            };
            task.run(devices, log)
        }
        Command::Estimate(a) => {
            let params = validated(&a.estimation)?;
            let exports = Exports::new(&a.exports.spec(), a.stmap.correct_params(), log)?;
            let batch = Batch { results_on_stdout: true, ..batch(&a.input, a.output_dir.as_deref(), a.json, false, "estimated")? };
            let (batch, clips) = split_clips(batch);
            let opts = cli::video::VideoOptions { sample_frames: usize::from(a.sample.sample_frames), ..Default::default() };
            let clips = cli::video::run_clips(&clips, &cli::video::ClipJob::Estimate, &params, &CorrectParams::default(), &opts, a.json, a.force, devices, log);
            let task = EstimateTask { params, exports, force: a.force, timings };
            with_clips(batch, clips, "estimated", log, |b| run_batch(&task, b, devices, jobs, log))
        }
        Command::Apply(a) => {
            let path = a.model.clone();
            // Bounded, and only a regular file (a FIFO would block, /dev/zero never end).
            let text = straighten::io::read_text_file(&path).map_err(|e| Usage::ModelUnreadable {
                path: path.clone(),
                reason: match e {
                    straighten::Error::Io { source, .. } => source.to_string(),
                    other => other.to_string(),
                },
            })?;
            let model = parse_model(&text).map_err(|cause| Usage::Model { path: path.clone(), cause })?;
            if let Some((w, h)) = model.size {
                model.model.check_invertible(w, h).map_err(|cause| Usage::Model { path: path.clone(), cause })?;
            }
            let o = &a.output;
            let batch = batch(&a.input, o.output_dir.as_deref(), a.json, o.skip_existing, "corrected")?;
            let (batch, clips) = split_clips(batch);
            let opts = a.encode.options(cli::video::DEFAULT_SAMPLE_FRAMES);
            let job = cli::video::ClipJob::Apply(&model, &path);
            let clips = cli::video::run_clips(&clips, &job, &EstimateParams::default(), &o.correct_params(), &opts, a.json, o.force, devices, log);
            let task = ApplyTask {
                model,
                model_path: path,
                correct: o.correct_params(),
                force: o.force,
                quality: o.quality,
                timings,
                plans: Mutex::new(HashMap::new()),
            };
            with_clips(batch, clips, "corrected", log, |b| run_batch(&task, b, devices, jobs, log))
        }
        Command::Export(a) => {
            let correct = a.stmap.correct_params();
            let exports = ExportSpec { formats: a.to.clone(), focal_px: a.focal, focal_mm: a.focal_mm };
            ExportTask { model: &a.model, exports: &exports, output_dir: a.output_dir.as_deref(), force: a.force, correct, interrupted: Default::default() }
                .run(log)
        }
    })
}

/// Keep freed memory for the next image: a batch allocates the same few buffers for every image,
/// and glibc otherwise returns them to the system and faults the pages in again each time.
fn keep_freed_memory() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: mallopt only sets glibc's allocator parameters; called before any other thread.
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, 32 << 20);
        libc::mallopt(libc::M_TRIM_THRESHOLD, 128 << 20);
    }
}

fn main() -> ExitCode {
    // Parsed first: clap exits the process on --help and usage errors, before any drop.
    let cli = Cli::parse();
    keep_freed_memory();
    let _runtime_dir = quiet_mesa_runtime_dir();
    cli::stop::install();
    // -vv: every stage's time, as --timings.
    let log = Log::new(cli.verbose, cli.quiet, cli.timings || cli.verbose >= 2);
    // `auto` (the default) is the library's choice, WGPU_BACKEND included.
    let choice = cli.backend.unwrap_or_default();
    let (voter, remap, gradient) = (cli.voter, cli.remap, cli.gradient);
    let jobs = cli.jobs.map_or(3, usize::from);
    match run(cli.command, &Gpu { backend: choice, voter, remap, gradient }, jobs, &log) {
        Ok(code) => code,
        Err(e) => {
            log.error(&e.to_string());
            ExitCode::from(e.exit_code())
        }
    }
}
