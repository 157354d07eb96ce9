//! The work of each command, as tasks of the one scheduler: `correct`, `estimate` and `apply`
//! ([`images`]) run per image; `estimate --joint` ([`joint`]) over all images at once; `export`
//! ([`export`]) converts a model file. This module holds what they share: the exports, the batch
//! driver (skipping, the device, the summary) and the lines they print.

pub mod export;
pub mod images;
pub mod joint;

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use straighten::export::{ExportFormat, ExportOptions};
use straighten::{CorrectParams, DistortionModel, Estimate};

use super::engine::Devices;
use super::error::{Cause, Failure, Usage};
use super::names::Planned;
use super::report::{Collector, Log, Outcome};
use super::scheduler::{Content, Files, ImageTask, OutFile, Scheduler, Stages};
use super::stop;
use super::write::{remove_stale_temporaries, Protected};

/// The largest focal length accepted, in pixels, and in millimetres.
const MAX_FOCAL_PX: f64 = 1e6;
const MAX_FOCAL_MM: f64 = 1e4;

/// Refuse a model whose correction of this image would be larger than any useful one
/// ([`straighten::limits::check_correction`]), before any table is allocated for it.
pub fn check_table(model: &DistortionModel, w: u32, h: u32) -> Result<(), Cause> {
    straighten::limits::check_correction(model, w, h).map_err(Cause::Library)
}

/// The exports asked for (`--export`, `export --to`).
#[derive(Clone, Debug, Default)]
pub struct ExportSpec {
    /// The formats, in the order given.
    pub formats: Vec<ExportFormat>,
    /// `--focal`.
    pub focal_px: Option<f64>,
    /// `--focal-mm`.
    pub focal_mm: Option<f64>,
}

/// Validated exports, and where their warnings go.
pub struct Exports {
    formats: Vec<ExportFormat>,
    options: ExportOptions,
    log: Log,
}

impl Exports {
    /// Check the focal lengths; the warnings go to `log` (silenced by `-q`).
    pub fn new(spec: &ExportSpec, correct: CorrectParams, log: &Log) -> Result<Self, Usage> {
        for (name, v, max) in [("focal", spec.focal_px, MAX_FOCAL_PX), ("focal-mm", spec.focal_mm, MAX_FOCAL_MM)] {
            if let Some(value) = v {
                if !(value.is_finite() && value > 0.0) {
                    return Err(Usage::NotPositive { name, value });
                }
                if value > max {
                    return Err(Usage::Range {
                        name,
                        value: value.to_string(),
                        reason: if max == MAX_FOCAL_PX { "must be at most 1e6 pixels" } else { "must be at most 1e4 mm" },
                    });
                }
            }
        }
        Ok(Exports {
            formats: spec.formats.clone(),
            options: ExportOptions { focal_px: spec.focal_px, focal_mm: spec.focal_mm, correct, ..Default::default() },
            log: log.clone(),
        })
    }

    /// No export asked for.
    pub fn is_empty(&self) -> bool {
        self.formats.is_empty()
    }

    /// The model in every format, as files named after `p`, and each file's note (a warning, when
    /// the format holds the model only roughly, is also logged: on stderr unless `-q`).
    pub fn files(&self, model: &DistortionModel, w: u32, h: u32, p: &Planned) -> Result<(Vec<OutFile>, Vec<String>), Cause> {
        let mut files = Vec::new();
        let mut notes = Vec::new();
        if !self.formats.is_empty() {
            check_table(model, w, h)?;
        }
        // The Hugin project names the photo.
        let stem = p.with_suffix("").file_name().map(|n| n.to_string_lossy().into_owned());
        let options = ExportOptions { image: crate::cli::output::image_of(&p.input), stem, ..self.options.clone() };
        for &f in &self.formats {
            let e = straighten::export::export(model, w, h, f, &options)?;
            for file in e.files {
                let path = p.with_suffix(&file.suffix);
                if let Some(w) = &file.warning {
                    self.log.info(&format!("warning: {}: {w}", crate::cli::report::shown_path(&path)));
                }
                notes.push(file.note);
                files.push(OutFile { path, content: Content::Bytes(file.bytes) });
            }
        }
        Ok((files, notes))
    }
}

/// A batch of inputs, planned.
pub struct Batch {
    /// Where each input's outputs go.
    pub planned: Vec<Planned>,
    /// Every input of the batch (of every shard), which no output may replace.
    pub inputs: Protected,
    /// Directories that failed while listing the inputs.
    pub list_errors: Vec<Failure>,
    /// Inputs given again by another name, and the name they were first given by.
    pub duplicates: Vec<(PathBuf, PathBuf)>,
    /// `--json`.
    pub json: bool,
    /// `--skip-existing`.
    pub skip_existing: bool,
    /// The per-image line is the result (`estimate`): on stdout.
    pub results_on_stdout: bool,
    /// `corrected` or `estimated`, for the summary.
    pub verb: &'static str,
}

/// Run `task` over a batch, reading and writing files, and return the exit status.
pub fn run_batch(task: &dyn ImageTask, batch: Batch, devices: &dyn Devices, jobs: usize, log: &Log) -> ExitCode {
    run_batch_with(task, batch, devices, &Files, jobs, log)
}

/// [`run_batch`], reading and writing through `stages`.
pub fn run_batch_with(task: &dyn ImageTask, batch: Batch, devices: &dyn Devices, stages: &dyn Stages, jobs: usize, log: &Log) -> ExitCode {
    let total = batch.planned.len();
    let all = total + batch.duplicates.len() + batch.list_errors.len();
    let mut collector = Collector::new(log, batch.json, all);
    collector.results_on_stdout = batch.results_on_stdout;
    // What a run killed while writing left in these directories.
    remove_stale_temporaries(batch.planned.iter().map(|p| p.dir.as_path()));
    // Inputs that need no device: done before (their completion marker exists), skipped with
    // --skip-existing; without it or --force, failed at once, as their outputs would be after
    // the work (a rerun over a finished batch says so in a moment, not after estimating it all).
    let mut todo: Vec<usize> = Vec::new();
    for (i, p) in batch.planned.iter().enumerate() {
        match task.marker(p).filter(|m| (batch.skip_existing || !task.force()) && m.exists()) {
            Some(m) => {
                let name = crate::cli::report::shown_path(&p.input);
                let outcome = if batch.skip_existing {
                    Outcome::skipped(&name, format!("{} exists", crate::cli::report::shown_path(&m)))
                } else {
                    Outcome::failed(&name, &Cause::Exists { path: m, resumable: true })
                };
                collector.push(i, name.clone(), outcome)
            }
            None => todo.push(i),
        }
    }
    if !todo.is_empty() {
        match Scheduler::open_with(devices, stages, jobs, log) {
            Ok(s) => collector = s.each(task, &batch.planned, &todo, &batch.inputs, collector),
            Err(e) => {
                log.error(&e.to_string());
                return ExitCode::from(1);
            }
        }
    }
    for (k, (path, first)) in batch.duplicates.iter().enumerate() {
        let name = crate::cli::report::shown_path(&path);
        collector.push(total + k, name.clone(), Outcome::skipped(&name, format!("the same file as {}", crate::cli::report::shown_path(first))));
    }
    for (k, f) in batch.list_errors.iter().enumerate() {
        let name = crate::cli::report::shown_path(&f.path);
        collector.push(total + batch.duplicates.len() + k, name.clone(), Outcome::failed(&name, &f.cause));
    }
    let reported = collector.done + collector.skipped + collector.failed + collector.pending();
    let (_, failures) = collector.finish(batch.verb);
    if let Some(signal) = stop::requested() {
        if signal != stop::CLOSED_PIPE {
            log.error(&format!("interrupted ({}): {} inputs not processed", stop::name(signal), all.saturating_sub(reported)));
        }
        return ExitCode::from(128 + signal as u8);
    }
    if failures > 0 {
        ExitCode::from(1)
    } else {
        ExitCode::SUCCESS
    }
}

/// A panic of a single-result command, as its error.
pub fn internal(p: &(dyn std::any::Any + Send)) -> super::error::CliError {
    super::error::CliError::Internal(Cause::Internal { what: super::scheduler::panic_message(p) })
}

/// The one-line result of an estimate.
pub fn describe(e: &Estimate) -> String {
    let (p1, p2) = e.normalized();
    format!(
        "{} lines, {} points, {} p1 = {:.4} p2 = {:.4}, centre ({:.1}, {:.1}), error {:.3}",
        e.lines.len(),
        e.point_count(),
        e.model.kind,
        p1,
        p2,
        e.model.cx,
        e.model.cy,
        e.error
    )
}

fn ms(d: Duration) -> String {
    format!("{:.1}", d.as_secs_f64() * 1e3)
}

/// The `--timings` line of an estimate (and of its correction).
pub fn timings_line(e: &Estimate, decode: Duration, correct: Option<(Duration, Option<Duration>)>) -> String {
    let t = &e.report.timings;
    let kernel = |g: Option<Duration>| g.map_or(String::new(), |g| format!(" (kernels {} ms)", ms(g)));
    let mut s = format!(
        "decode {} ms, gradient {} ms{}, canny {} ms ({} edge points), cleaning {} ms ({} left), first hough {} ms, optimisation {} ms (of which hough {} ms)",
        ms(decode),
        ms(t.gradient),
        kernel(t.gradient_gpu),
        ms(t.canny),
        e.report.canny_points,
        ms(t.cleaning),
        e.report.edge_points,
        ms(t.first_hough),
        ms(t.optimisation),
        ms(t.refinement_hough)
    );
    if let Some((c, g)) = correct {
        s += &format!(", correct {} ms{}", ms(c), kernel(g));
    }
    s
}

/// The `--timings` line of `apply`.
pub fn apply_timings_line(decode: Duration, correct: Duration, kernel: Option<Duration>) -> String {
    let gpu = kernel.map_or(String::new(), |g| format!(" (kernel {:.1} ms)", g.as_secs_f64() * 1e3));
    format!("decode {} ms, correct {} ms{gpu}", ms(decode), ms(correct))
}

/// Paths as printed.
pub fn shown(paths: &[PathBuf]) -> Vec<String> {
    paths.iter().map(|p| crate::cli::report::shown_path(p)).collect()
}
