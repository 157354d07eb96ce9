//! The per-image tasks: `correct` (estimate, correct, write the image, its model and what else was
//! asked), `estimate` (estimate, print, export) and `apply` (correct with a saved model).

use std::collections::HashMap;
use std::path::PathBuf;
use std::sync::Mutex;
use std::time::{Duration, Instant};

use image::{DynamicImage, ImageFormat};

use straighten::diagnostics;
use straighten::io::{Decoded, Metadata};
use straighten::summary::{EstimateSummary, ModelFile, ModelSummary};
use straighten::{CorrectParams, EstimateParams, GreyImage, RemapPlan};

use super::super::engine::Engine;
use super::super::error::Cause;
use super::super::names::Planned;
use super::super::report::Outcome;
use super::super::scheduler::{Content, ImageTask, OutFile, Step, WriteJob};
use super::{apply_timings_line, check_table, describe, shown, timings_line, Exports};

/// `straighten correct`.
pub struct CorrectTask {
    /// Estimation parameters.
    pub params: EstimateParams,
    /// Framing, filter and size of the corrected image.
    pub correct: CorrectParams,
    /// Also write the edges and lines images.
    pub diagnostics: bool,
    /// `--export`.
    pub exports: Exports,
    /// `--force`.
    pub force: bool,
    /// JPEG quality.
    pub quality: u8,
    /// `--timings`.
    pub timings: bool,
}

impl ImageTask for CorrectTask {
    fn run(&self, c: &dyn Engine, p: &Planned, name: &str, decoded: &Decoded, decode_time: Duration) -> Result<Step, Cause> {
        let img = &decoded.image;
        let (w, h) = (img.width(), img.height());
        let e = c.estimate(img, &self.params)?;
        let t = Instant::now();
        check_table(&e.model, w, h)?;
        let plan = RemapPlan::new(&e.model, w, h, &self.correct)?;
        let (corrected, remap_gpu) = c.correct(img, &plan)?;
        let correct_time = (t.elapsed(), remap_gpu);
        let mut s = EstimateSummary::new(name, &e);
        let picture = |image: DynamicImage, format: ImageFormat, metadata: Metadata| Content::Image { image, format, quality: self.quality, metadata };
        let mut files = vec![OutFile { path: p.corrected(), content: picture(corrected, p.format, decoded.metadata.clone()) }];
        let json_at = files.len();
        if self.diagnostics {
            let grey = GreyImage::from_image(img);
            let edges = DynamicImage::ImageRgb8(diagnostics::edges_image(w, h, &e.edges));
            let lines = DynamicImage::ImageRgb8(diagnostics::lines_image(&grey, &e.lines));
            files.push(OutFile { path: p.edges(), content: picture(edges, ImageFormat::Png, Metadata::default()) });
            files.push(OutFile { path: p.lines(), content: picture(lines, ImageFormat::Png, Metadata::default()) });
        }
        let mut message = format!("{} -> {}", describe(&e), crate::cli::report::shown_path(&p.corrected()));
        if !self.exports.is_empty() {
            let (exported, notes) = self.exports.files(&e.model, w, h, p)?;
            files.extend(exported);
            message = format!("{message}; {}", notes.join("; "));
        }
        // The model file is listed second, and written last: it marks the input as done.
        let mut paths: Vec<PathBuf> = files.iter().map(|f| f.path.clone()).collect();
        paths.insert(json_at, p.json());
        s.outputs = shown(&paths);
        let json_file = serde_json::to_string_pretty(&s).unwrap_or_default() + "\n";
        files.push(OutFile { path: p.json(), content: Content::Bytes(json_file.into_bytes()) });
        Ok(Step::Write(WriteJob {
            files,
            force: self.force,
            resumable: true,
            message,
            json: serde_json::to_string(&s).unwrap_or_default(),
            timings: self.timings.then(|| timings_line(&e, decode_time, Some(correct_time))),
        }))
    }

    fn marker(&self, p: &Planned) -> Option<PathBuf> {
        Some(p.json())
    }

    fn force(&self) -> bool {
        self.force
    }
}

/// `straighten estimate`.
pub struct EstimateTask {
    /// Estimation parameters.
    pub params: EstimateParams,
    /// `--export`.
    pub exports: Exports,
    /// `--force`.
    pub force: bool,
    /// `--timings`.
    pub timings: bool,
}

impl ImageTask for EstimateTask {
    fn run(&self, c: &dyn Engine, p: &Planned, name: &str, decoded: &Decoded, decode_time: Duration) -> Result<Step, Cause> {
        let img = &decoded.image;
        let e = c.estimate(img, &self.params)?;
        let mut s = EstimateSummary::new(name, &e);
        let timings = self.timings.then(|| timings_line(&e, decode_time, None));
        if self.exports.is_empty() {
            return Ok(Step::Done(Outcome::Done { message: describe(&e), json: serde_json::to_string(&s).unwrap_or_default(), timings }));
        }
        let (files, notes) = self.exports.files(&e.model, img.width(), img.height(), p)?;
        s.outputs = files.iter().map(|f| crate::cli::report::shown_path(&f.path)).collect();
        Ok(Step::Write(WriteJob {
            files,
            force: self.force,
            resumable: false,
            message: format!("{}; {}", describe(&e), notes.join("; ")),
            json: serde_json::to_string(&s).unwrap_or_default(),
            timings,
        }))
    }
}

/// The JSON line of `apply`, its keys in the order of `estimate`'s.
#[derive(serde::Serialize)]
struct ApplySummary<'a> {
    input: &'a str,
    width: u32,
    height: u32,
    model: ModelSummary,
    outputs: Vec<String>,
}

/// `straighten apply`.
pub struct ApplyTask {
    /// The model.
    pub model: ModelFile,
    /// Where it was read from.
    pub model_path: PathBuf,
    /// Framing, filter and size of the corrected image.
    pub correct: CorrectParams,
    /// `--force`.
    pub force: bool,
    /// JPEG quality.
    pub quality: u8,
    /// `--timings`.
    pub timings: bool,
    /// The inverse table and framing, made once per image size for every frame.
    pub plans: Mutex<HashMap<(u32, u32), RemapPlan>>,
}

impl ApplyTask {
    fn plan(&self, w: u32, h: u32) -> Result<RemapPlan, Cause> {
        if let Some(plan) = self.plans.lock().ok().and_then(|c| c.get(&(w, h)).cloned()) {
            return Ok(plan);
        }
        check_table(&self.model.model, w, h)?;
        let plan = RemapPlan::new(&self.model.model, w, h, &self.correct)?;
        if let Ok(mut c) = self.plans.lock() {
            c.insert((w, h), plan.clone());
        }
        Ok(plan)
    }
}

impl ImageTask for ApplyTask {
    fn run(&self, c: &dyn Engine, p: &Planned, name: &str, decoded: &Decoded, decode_time: Duration) -> Result<Step, Cause> {
        let img = &decoded.image;
        let (w, h) = (img.width(), img.height());
        if let Some(model_size) = self.model.size {
            if model_size != (w, h) {
                return Err(Cause::SizeMismatch { model: self.model_path.clone(), model_size, image_size: (w, h) });
            }
        }
        let plan = self.plan(w, h)?;
        let t = Instant::now();
        let (corrected, remap_gpu) = c.correct(img, &plan)?;
        let correct_time = t.elapsed();
        let line = ApplySummary {
            input: name,
            width: w,
            height: h,
            model: ModelSummary::new(&self.model.model, w, h),
            outputs: vec![crate::cli::report::shown_path(&p.corrected())],
        };
        let content = Content::Image { image: corrected, format: p.format, quality: self.quality, metadata: decoded.metadata.clone() };
        Ok(Step::Write(WriteJob {
            files: vec![OutFile { path: p.corrected(), content }],
            force: self.force,
            resumable: true,
            message: format!("-> {}", crate::cli::report::shown_path(&p.corrected())),
            json: serde_json::to_string(&line).unwrap_or_default(),
            timings: self.timings.then(|| apply_timings_line(decode_time, correct_time, remap_gpu)),
        }))
    }

    fn device_replaced(&self) {
        if let Ok(mut c) = self.plans.lock() {
            c.clear();
        }
    }

    fn marker(&self, p: &Planned) -> Option<PathBuf> {
        Some(p.corrected())
    }

    fn force(&self) -> bool {
        self.force
    }
}
