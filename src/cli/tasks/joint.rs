//! `straighten estimate --joint`: one model fitted to the lines of all the images (the same
//! lens, the same size), through the scheduler's decoders, device and writer.

use std::path::Path;
use std::process::ExitCode;

use image::DynamicImage;

use straighten::summary::ModelSummary;
use straighten::{CorrectParams, EstimateParams};

use super::super::engine::Devices;
use super::super::error::{CliError, Usage};
use super::super::inputs::{expand, keep_shard, InputSpec};
use super::super::names::{parent_or_dot, Planned};
use super::super::report::Log;
use super::super::scheduler::{write, Scheduler, WriteJob};
use super::super::stop;
use super::super::write::Protected;
use super::{internal, ExportSpec, Exports};

/// The JSON of a joint estimate, its keys in the order of `estimate`'s.
#[derive(serde::Serialize)]
struct JointSummary<'a> {
    inputs: &'a [String],
    width: u32,
    height: u32,
    model: ModelSummary,
    lines: usize,
    points: usize,
    error: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    uncertainty: Option<straighten::Uncertainty>,
    hough_p: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    start_p: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    refused_start: Option<straighten::estimate::RefusedStart>,
    #[serde(skip_serializing_if = "Option::is_none")]
    centre_fallback: Option<straighten::estimate::CentreFallback>,
    #[serde(skip_serializing_if = "Option::is_none")]
    frame: Option<straighten::frame::FrameReport>,
    rounds: u32,
    images: Vec<JointImage<'a>>,
    #[serde(skip_serializing_if = "Vec::is_empty")]
    outputs: Vec<String>,
}

/// One image of a joint estimate.
#[derive(serde::Serialize)]
struct JointImage<'a> {
    input: &'a str,
    lines: usize,
    points: usize,
}

/// The JSON of a failed joint estimate.
#[derive(serde::Serialize)]
struct JointFailure<'a> {
    inputs: &'a [String],
    failed: bool,
    reason: String,
}

/// What `estimate --joint` was asked.
pub struct JointTask<'a> {
    /// The inputs.
    pub input: &'a InputSpec,
    /// Estimation parameters.
    pub params: EstimateParams,
    /// `--json`.
    pub json: bool,
    /// `--export`.
    pub exports: &'a ExportSpec,
    /// The frame the STMaps refer to.
    pub correct: CorrectParams,
    /// `-o`.
    pub output_dir: Option<&'a Path>,
    /// `--force`.
    pub force: bool,
}

impl JointTask<'_> {
    /// Run and return the exit status.
    pub fn run(&self, devices: &dyn Devices, log: &Log) -> ExitCode {
        // A panic is a bug; it is reported as one, like a failed input of a batch.
        let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| self.try_run(devices, log)));
        match r.unwrap_or_else(|p| Err(internal(p.as_ref()))) {
            Ok(code) => code,
            Err(e) => {
                log.error(&e.to_string());
                ExitCode::from(e.exit_code())
            }
        }
    }

    fn try_run(&self, devices: &dyn Devices, log: &Log) -> Result<ExitCode, CliError> {
        self.params.validate().map_err(Usage::Parameter)?;
        let exports = Exports::new(self.exports, self.correct, log)?;
        let listed = expand(self.input, self.output_dir)?;
        for e in &listed.failures {
            log.error(&e.to_string());
        }
        let inputs = keep_shard(listed.inputs, self.input.shard);
        let sched = Scheduler::open(devices, 1, log).map_err(CliError::Device)?;
        let paths: Vec<&Path> = inputs.iter().map(|i| i.path.as_path()).collect();
        let mut images = Vec::new();
        let decoded = sched.decode_all(&paths);
        if let Some(signal) = stop::requested() {
            log.error(&format!("interrupted ({}) while decoding", stop::name(signal)));
            return Ok(ExitCode::from(128 + signal as u8));
        }
        for (path, decoded) in paths.iter().zip(decoded) {
            match decoded {
                Ok(d) => images.push(d.image),
                Err(cause) => return Err(super::super::error::Failure { path: path.to_path_buf(), cause }.into()),
            }
        }
        let protected = Protected::new(paths.iter().copied());
        let refs: Vec<&DynamicImage> = images.iter().collect();
        let names: Vec<String> = inputs.iter().map(|i| crate::cli::report::shown_path(&i.path)).collect();
        let e = match sched.on_device(&|c| c.estimate_joint(&refs, &self.params).map_err(Into::into), &|| ()) {
            Ok(e) => e,
            Err(err) => {
                log.error(&format!("{}: {err}", names.join(", ")));
                if self.json {
                    let failure = JointFailure { inputs: &names, failed: true, reason: err.to_string() };
                    log.json(&serde_json::to_string(&failure).unwrap_or_default());
                }
                return Ok(ExitCode::from(1));
            }
        };
        let mut outputs = Vec::new();
        let mut notes = Vec::new();
        if !exports.is_empty() {
            let first = &inputs[0];
            let dir = self.output_dir.map_or_else(|| parent_or_dot(&first.path), Path::to_path_buf);
            let stem = first.path.file_stem().map_or_else(
                || "joint".into(),
                |s| {
                    let mut j = s.to_os_string();
                    j.push("_joint");
                    j
                },
            );
            let p = Planned { input: first.path.clone(), dir, stem, format: image::ImageFormat::Png, ext: "png".into() };
            let done = exports.files(&e.model, e.width, e.height, &p).and_then(|(files, no)| {
                outputs = files.iter().map(|f| crate::cli::report::shown_path(&f.path)).collect();
                notes = no;
                write(&WriteJob { files, force: self.force, resumable: false, message: String::new(), json: String::new(), timings: None }, &protected)
            });
            if let Err(cause) = done {
                log.error(&cause.to_string());
                return Ok(ExitCode::from(1));
            }
        }
        let images: Vec<JointImage> =
            names.iter().zip(&e.lines).map(|(n, l)| JointImage { input: n, lines: l.len(), points: straighten::solver::count_points(l) }).collect();
        let lines: usize = e.lines.iter().map(Vec::len).sum();
        let points: usize = e.lines.iter().map(|l| straighten::solver::count_points(l)).sum();
        let obj = JointSummary {
            inputs: &names,
            width: e.width,
            height: e.height,
            model: ModelSummary::new(&e.model, e.width, e.height),
            lines,
            points,
            error: e.error,
            uncertainty: e.uncertainty,
            hough_p: e.report.first_p,
            start_p: e.report.start_p(),
            refused_start: e.report.refused_start.clone(),
            centre_fallback: e.report.centre_fallback,
            frame: e.report.frame.clone(),
            rounds: e.report.rounds,
            images,
            outputs,
        };
        let (p1, p2) = e.model.normalized(e.width, e.height);
        if self.json {
            log.json(&serde_json::to_string(&obj).unwrap_or_default());
        } else {
            log.out(&format!(
                "{} images: {lines} lines, {points} points, {} p1 = {p1:.4} p2 = {p2:.4}, centre ({:.1}, {:.1}), error {:.3}{}",
                names.len(),
                e.model.kind,
                e.model.cx,
                e.model.cy,
                e.error,
                if notes.is_empty() { String::new() } else { format!("; {}", notes.join("; ")) }
            ));
        }
        Ok(ExitCode::SUCCESS)
    }
}
