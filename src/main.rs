//! The `straighten` command line: the options parsed (`cli/args.rs`, the only module that knows
//! clap) and turned into the tasks of `cli/` (the batch machinery: one scheduler, decode → device
//! → write, atomic writes, ordered reporting), which never sees a clap type.

mod cli;

use std::collections::HashMap;
use std::process::ExitCode;
use std::sync::Mutex;

use clap::Parser;

use straighten::summary::parse_model;
use straighten::{CorrectParams, EstimateParams};

use cli::args::{Cli, Command, EstimationArgs, InputArgs};
use cli::engine::{Devices, Gpu};
use cli::error::{CliError, Usage};
use cli::inputs::{expand, keep_shard};
use cli::names::{plan, Planned};
use cli::report::Log;
use cli::tasks::images::{ApplyTask, CorrectTask, EstimateTask};
use cli::tasks::{export::ExportTask, joint::JointTask, run_batch, Batch, ExportSpec, Exports};
use cli::write::Protected;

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
