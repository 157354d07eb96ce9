//! The batch pipeline. Decoding runs on a few threads ahead of the GPU, the GPU stage (one
//! device, pipelines built once) estimates and corrects one image at a time, and encoding and
//! writing run on other threads behind it; bounded channels keep at most a few images in memory.
//! Results are reported in input order.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::mpsc::{channel, sync_channel, Receiver, Sender};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use image::DynamicImage;

use straighten::diagnostics;
use straighten::io::{decode_file, Decoded, Metadata};
use straighten::summary::{parse_model, EstimateSummary, FailureSummary, ModelFile};
use straighten::{BackendChoice, CorrectParams, Corrector, Error, Estimate, EstimateParams, GreyImage, RemapPlan, VoterChoice};

use super::inputs::{expand, Input};
use super::output::{commit, encode, plan, stage, Planned};
use super::report::{Collector, Log, Outcome};
use crate::{ExportOpts, InputArgs, OutputArgs};

/// The exports asked for with `--export`.
pub struct Exports {
    formats: Vec<straighten::export::ExportFormat>,
    options: straighten::export::ExportOptions,
}

impl Exports {
    fn new(o: &ExportOpts, correct: CorrectParams) -> Result<Self, String> {
        for (name, v) in [("focal", o.focal), ("focal-mm", o.focal_mm)] {
            if let Some(v) = v {
                if !(v.is_finite() && v > 0.0) {
                    return Err(format!("invalid parameter {name} = {v}: must be a positive number"));
                }
            }
        }
        Ok(Exports {
            formats: o.export.iter().map(|f| f.format()).collect(),
            options: straighten::export::ExportOptions { focal_px: o.focal, focal_mm: o.focal_mm, correct, ..Default::default() },
        })
    }

    /// Export the model in every format; the files are staged next to the image's outputs.
    fn stage(
        &self,
        model: &straighten::DistortionModel,
        w: u32,
        h: u32,
        p: &Planned,
    ) -> Result<(Vec<super::output::Staged>, Vec<String>, Vec<String>), String> {
        let mut staged = Vec::new();
        let mut names = Vec::new();
        let mut notes = Vec::new();
        let options = straighten::export::ExportOptions { image: super::output::image_of(&p.input), ..self.options.clone() };
        for &f in &self.formats {
            let e = straighten::export::export(model, w, h, f, &options).map_err(|e| e.to_string())?;
            for file in &e.files {
                let path = p.dir.join(format!("{}{}", p.stem, file.suffix));
                refuse_overwriting_input(&path, &p.input)?;
                staged.push(stage(&path, &file.bytes)?);
                names.push(path.display().to_string());
                notes.push(file.note.clone());
                if let Some(w) = &file.warning {
                    eprintln!("straighten: warning: {}: {w}", path.display());
                }
            }
        }
        Ok((staged, names, notes))
    }
}

/// `straighten estimate --joint`: decode every image, find each one's edges, fit one model.
#[allow(clippy::too_many_arguments)]
pub fn joint_command(
    input: &InputArgs,
    params: EstimateParams,
    json: bool,
    exports: &ExportOpts,
    output_dir: Option<&Path>,
    force: bool,
    backend: BackendChoice,
    voter: VoterChoice,
    log: &Log,
) -> ExitCode {
    if let Err(e) = params.validate() {
        log.error(&e.to_string());
        return ExitCode::from(2);
    }
    let exports = match Exports::new(exports, CorrectParams::default()) {
        Ok(e) => e,
        Err(msg) => {
            log.error(&msg);
            return ExitCode::from(2);
        }
    };
    let (inputs, list_errors) = match expand(input) {
        Ok(x) => x,
        Err(msg) => {
            log.error(&msg);
            return ExitCode::from(2);
        }
    };
    for e in &list_errors {
        log.error(e);
    }
    let mut images = Vec::new();
    for i in &inputs {
        match decode_file(&i.path) {
            Ok(d) => images.push(d.image),
            Err(e) => {
                log.error(&format!("{}: {e}", i.path.display()));
                return ExitCode::from(1);
            }
        }
    }
    let c = match make_corrector(backend, voter) {
        Ok(c) => c,
        Err(e) => {
            log.error(&e.to_string());
            return ExitCode::from(1);
        }
    };
    log.verbose(&format!("adapter: {}", c.context().describe()));
    let refs: Vec<&DynamicImage> = images.iter().collect();
    let names: Vec<String> = inputs.iter().map(|i| display(&i.path)).collect();
    let e = match c.estimate_joint(&refs, &params) {
        Ok(e) => e,
        Err(err) => {
            log.error(&format!("{}: {err}", names.join(", ")));
            if json {
                println!("{}", serde_json::json!({"inputs": names, "failed": true, "reason": err.to_string()}));
            }
            return ExitCode::from(1);
        }
    };
    let mut outputs = Vec::new();
    let mut notes = Vec::new();
    if !exports.formats.is_empty() {
        let first = &inputs[0];
        let dir = output_dir
            .map(Path::to_path_buf)
            .unwrap_or_else(|| first.path.parent().filter(|p| !p.as_os_str().is_empty()).map_or_else(|| PathBuf::from("."), Path::to_path_buf));
        let stem = first.path.file_stem().map_or_else(|| "joint".to_string(), |s| format!("{}_joint", s.to_string_lossy()));
        let p = Planned { input: first.path.clone(), dir, stem, format: image::ImageFormat::Png, ext: "png".into() };
        match exports.stage(&e.model, e.width, e.height, &p).and_then(|(st, n, no)| commit(st, force).map(|_| (n, no))) {
            Ok((n, no)) => {
                outputs = n;
                notes = no;
            }
            Err(msg) => {
                log.error(&msg);
                return ExitCode::from(1);
            }
        }
    }
    let per_image: Vec<serde_json::Value> =
        names.iter().zip(&e.lines).map(|(n, l)| serde_json::json!({"input": n, "lines": l.len(), "points": straighten::solver::count_points(l)})).collect();
    let lines: usize = e.lines.iter().map(Vec::len).sum();
    let points: usize = e.lines.iter().map(|l| straighten::solver::count_points(l)).sum();
    let mut obj = serde_json::json!({
        "inputs": names,
        "width": e.width,
        "height": e.height,
        "model": straighten::summary::ModelSummary::new(&e.model, e.width, e.height),
        "lines": lines,
        "points": points,
        "error": e.error,
        "hough_p": e.report.first_p,
        "rounds": e.report.rounds,
        "images": per_image,
    });
    if !outputs.is_empty() {
        obj["outputs"] = serde_json::json!(outputs);
    }
    let (p1, p2) = e.model.normalized(e.width, e.height);
    if json {
        println!("{obj}");
    } else {
        println!(
            "{} images: {lines} lines, {points} points, {} p1 = {p1:.4} p2 = {p2:.4}, centre ({:.1}, {:.1}), error {:.3}{}",
            names.len(),
            e.model.kind,
            e.model.cx,
            e.model.cy,
            e.error,
            if notes.is_empty() { String::new() } else { format!("; {}", notes.join("; ")) }
        );
    }
    ExitCode::SUCCESS
}

/// `straighten export`.
#[allow(clippy::too_many_arguments)]
pub fn export_command(
    model_path: &Path,
    formats: &[straighten::export::ExportFormat],
    output_dir: Option<&Path>,
    force: bool,
    focal: Option<f64>,
    focal_mm: Option<f64>,
    correct: CorrectParams,
    log: &Log,
) -> ExitCode {
    let fail = |msg: String, code: u8| {
        log.error(&msg);
        ExitCode::from(code)
    };
    let text = match std::fs::read_to_string(model_path) {
        Ok(t) => t,
        Err(e) => return fail(format!("{}: {}", model_path.display(), straighten::io::io_reason(&e)), 2),
    };
    let m = match parse_model(&text) {
        Ok(m) => m,
        Err(e) => return fail(format!("{}: {e}", model_path.display()), 2),
    };
    let Some((w, h)) = m.size else {
        return fail(format!("{}: the model file does not record the image size (width, height)", model_path.display()), 2);
    };
    let exports = match Exports::new(&ExportOpts { export: Vec::new(), focal, focal_mm }, correct) {
        Ok(mut e) => {
            e.formats = formats.to_vec();
            e
        }
        Err(msg) => return fail(msg, 2),
    };
    let dir = output_dir
        .map(Path::to_path_buf)
        .unwrap_or_else(|| model_path.parent().filter(|p| !p.as_os_str().is_empty()).map_or_else(|| PathBuf::from("."), Path::to_path_buf));
    let stem = model_path.file_stem().map_or_else(|| "model".to_string(), |s| s.to_string_lossy().into_owned());
    let p = Planned { input: model_path.to_path_buf(), dir, stem, format: image::ImageFormat::Png, ext: "png".into() };
    match exports.stage(&m.model, w, h, &p).and_then(|(staged, names, notes)| commit(staged, force).map(|_| (names, notes))) {
        Ok((names, notes)) => {
            for (n, note) in names.iter().zip(notes.iter().chain(std::iter::repeat(&String::new()))) {
                println!("{n}: {note}");
            }
            ExitCode::SUCCESS
        }
        Err(msg) => fail(format!("{}: {msg}", model_path.display()), 1),
    }
}

enum Mode {
    Correct { params: EstimateParams, correct: CorrectParams, diagnostics: bool, exports: Exports },
    Estimate { params: EstimateParams, exports: Exports, force: bool },
    Apply { model: ModelFile, model_path: PathBuf, correct: CorrectParams },
}

/// A validated command, ready to run.
pub struct Job {
    mode: Mode,
    json: bool,
    output: Option<OutputArgs>,
    planned: Vec<Planned>,
    list_errors: Vec<String>,
    timings: bool,
    jobs: usize,
}

fn prepare(input: &InputArgs, output: Option<&OutputArgs>) -> Result<(Vec<Planned>, Vec<String>), String> {
    let (inputs, errors): (Vec<Input>, Vec<String>) = expand(input)?;
    let planned = plan(&inputs, output.and_then(|o| o.output_dir.as_deref()));
    Ok((planned, errors))
}

impl Job {
    /// `straighten correct`.
    pub fn correct(input: InputArgs, params: EstimateParams, output: OutputArgs, diagnostics: bool, json: bool, exports: ExportOpts) -> Result<Job, String> {
        params.validate().map_err(|e| e.to_string())?;
        let correct = output.correct_params();
        let exports = Exports::new(&exports, correct)?;
        let (planned, list_errors) = prepare(&input, Some(&output))?;
        Ok(Job { mode: Mode::Correct { params, correct, diagnostics, exports }, json, output: Some(output), planned, list_errors, timings: false, jobs: 1 })
    }

    /// `straighten estimate`.
    pub fn estimate(
        input: InputArgs,
        params: EstimateParams,
        json: bool,
        exports: ExportOpts,
        output_dir: Option<PathBuf>,
        force: bool,
    ) -> Result<Job, String> {
        params.validate().map_err(|e| e.to_string())?;
        let exports = Exports::new(&exports, CorrectParams::default())?;
        let (inputs, list_errors) = expand(&input)?;
        let planned = plan(&inputs, output_dir.as_deref());
        Ok(Job { mode: Mode::Estimate { params, exports, force }, json, output: None, planned, list_errors, timings: false, jobs: 1 })
    }

    /// `straighten apply`.
    pub fn apply(input: InputArgs, model_path: PathBuf, output: OutputArgs, json: bool) -> Result<Job, String> {
        let text = std::fs::read_to_string(&model_path).map_err(|e| format!("{}: {e}", model_path.display()))?;
        let model = parse_model(&text).map_err(|e| format!("{}: {e}", model_path.display()))?;
        if let Some((w, h)) = model.size {
            model.model.check_invertible(w, h).map_err(|e| format!("{}: {e}", model_path.display()))?;
        }
        let correct = output.correct_params();
        let (planned, list_errors) = prepare(&input, Some(&output))?;
        Ok(Job { mode: Mode::Apply { model, model_path, correct }, json, output: Some(output), planned, list_errors, timings: false, jobs: 1 })
    }

    fn verb(&self) -> &'static str {
        match self.mode {
            Mode::Estimate { .. } => "estimated",
            _ => "corrected",
        }
    }

    /// Run every input and return the exit status.
    pub fn run(mut self, backend: BackendChoice, voter: VoterChoice, jobs: usize, log: &Log) -> ExitCode {
        self.timings = log.timings;
        self.jobs = jobs;
        let total = self.planned.len();
        let mut collector = Collector::new(log, self.json, total + self.list_errors.len());
        collector.results_on_stdout = matches!(self.mode, Mode::Estimate { .. });
        // Inputs that need no GPU work: unreadable directories, existing outputs.
        let mut todo: Vec<usize> = Vec::new();
        let skip = self.output.as_ref().is_some_and(|o| o.skip_existing);
        for (i, p) in self.planned.iter().enumerate() {
            if skip && p.corrected().exists() {
                collector.push(i, display(&p.input), Outcome::Skipped { message: format!("skipped, {} exists", p.corrected().display()) });
            } else {
                todo.push(i);
            }
        }
        let mut corrector = None;
        if !todo.is_empty() {
            let t = Instant::now();
            match make_corrector(backend, voter) {
                Ok(c) => {
                    log.verbose(&format!("adapter: {} (ready in {} ms)", c.context().describe(), t.elapsed().as_millis()));
                    corrector = Some(c);
                }
                Err(e) => {
                    log.error(&e.to_string());
                    return ExitCode::from(1);
                }
            }
        }
        if let Some(c) = corrector {
            collector = self.pipeline(c, backend, voter, &todo, collector, log);
        }
        for (k, e) in self.list_errors.iter().enumerate() {
            let name = e.split(": ").next().unwrap_or("").to_string();
            let reason = e.split_once(": ").map_or(e.as_str(), |x| x.1).to_string();
            collector.push(total + k, name.clone(), failed(&name, reason));
        }
        let (_, failures) = collector.finish(self.verb());
        if failures > 0 {
            ExitCode::from(1)
        } else {
            ExitCode::SUCCESS
        }
    }

    fn pipeline(&self, corrector: Corrector, backend: BackendChoice, voter: VoterChoice, todo: &[usize], mut collector: Collector, log: &Log) -> Collector {
        let decoders = std::thread::available_parallelism().map_or(2, |n| n.get()).clamp(1, 4);
        let writers = 2;
        let planned = &self.planned;
        std::thread::scope(|s| {
            let (dec_tx, dec_rx) = sync_channel::<(usize, Result<(Decoded, Duration), String>)>(decoders);
            let next = Arc::new(AtomicUsize::new(0));
            for _ in 0..decoders {
                let tx = dec_tx.clone();
                let next = next.clone();
                s.spawn(move || loop {
                    let k = next.fetch_add(1, Ordering::Relaxed);
                    let Some(&i) = todo.get(k) else { break };
                    let t = Instant::now();
                    let r = decode_file(&planned[i].input).map(|img| (img, t.elapsed())).map_err(|e| e.to_string());
                    if tx.send((i, r)).is_err() {
                        break;
                    }
                });
            }
            drop(dec_tx);

            let (out_tx, out_rx) = channel::<(usize, String, Outcome)>();
            let (wr_tx, wr_rx) = sync_channel::<WriteJob>(writers);
            let wr_rx = Arc::new(Mutex::new(wr_rx));
            let force = self.output.as_ref().is_some_and(|o| o.force);
            let quality = self.output.as_ref().map_or(95, |o| o.quality);
            let timings = log.timings;
            for _ in 0..writers {
                let rx = wr_rx.clone();
                let tx = out_tx.clone();
                s.spawn(move || writer(rx, tx, force, quality, timings));
            }
            let collect = s.spawn(move || {
                for (i, name, o) in out_rx {
                    collector.push(i, name, o);
                }
                collector
            });

            // Several images in flight on the GPU stage: the serial parts of one (Canny, the
            // Newton solver, line capture) overlap the parallel parts of another.
            let slot = Mutex::new((Some(Arc::new(corrector)), 0u64));
            let lose_device_after: Option<usize> = std::env::var("STRAIGHTEN_TEST_LOSE_DEVICE_AFTER").ok().and_then(|v| v.parse().ok());
            let processed = AtomicUsize::new(0);
            let plans: Mutex<HashMap<(u32, u32), Result<RemapPlan, String>>> = Mutex::new(HashMap::new());
            let dec_rx = Mutex::new(dec_rx);
            let workers = self.jobs.max(1);
            let budget = &PixelBudget::new(PIXELS_IN_FLIGHT);
            std::thread::scope(|gs| {
                for _ in 0..workers {
                    let (wr_tx, out_tx) = (wr_tx.clone(), out_tx.clone());
                    let (slot, processed, plans, dec_rx) = (&slot, &processed, &plans, &dec_rx);
                    gs.spawn(move || loop {
                        let next = dec_rx.lock().ok().and_then(|rx| rx.recv().ok());
                        let Some((i, decoded)) = next else { break };
                        let p = &planned[i];
                        let name = display(&p.input);
                        let (Decoded { image: img, metadata }, decode_time) = match decoded {
                            Ok(x) => x,
                            Err(reason) => {
                                let _ = out_tx.send((i, name.clone(), failed(&name, reason)));
                                continue;
                            }
                        };
                        // Bound the memory in flight: a large image waits until it has the
                        // pixel budget to itself, small ones share it.
                        let _permit = budget.acquire(u64::from(img.width()) * u64::from(img.height()));
                        // A lost device fails the images in flight; each is tried once more
                        // on the new device, which the first worker to see the loss creates.
                        let mut attempts = 0;
                        let step = loop {
                            attempts += 1;
                            let (current, generation) = match slot.lock() {
                                Ok(g) => (g.0.clone(), g.1),
                                Err(_) => (None, 0),
                            };
                            let Some(c) = current else {
                                break Err(Error::DeviceLost { reason: "no new device could be created".into() });
                            };
                            if lose_device_after.is_some() && lose_device_after == Some(processed.fetch_add(1, Ordering::SeqCst)) {
                                // Test hook (STRAIGHTEN_TEST_LOSE_DEVICE_AFTER): lose the device for real.
                                c.context().device.destroy();
                            }
                            // A panic is a bug, but a batch server must not lose the other images to it.
                            let step =
                                std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| self.process(&c, i, &name, &img, &metadata, decode_time, plans)))
                                    .unwrap_or_else(|p| {
                                        let what =
                                            p.downcast_ref::<&str>().map(|s| s.to_string()).or_else(|| p.downcast_ref::<String>().cloned()).unwrap_or_default();
                                        Err(Error::Gpu { stage: "internal error (please report)", reason: what })
                                    });
                            let lost = matches!(step, Err(Error::DeviceLost { .. }));
                            if !lost {
                                break step;
                            }
                            if let Ok(mut g) = slot.lock() {
                                if g.1 == generation {
                                    if let Ok(mut pl) = plans.lock() {
                                        pl.clear();
                                    }
                                    g.0 = make_corrector(backend, voter).ok().map(Arc::new);
                                    g.1 += 1;
                                    match &g.0 {
                                        Some(_) => log.info("the GPU device was lost; continuing on a new device"),
                                        None => log.error("the GPU device was lost and no new one could be created; the remaining images are not processed"),
                                    }
                                }
                            }
                            if attempts >= 2 {
                                break step;
                            }
                        };
                        match step {
                            Ok(Step::Write(job)) => {
                                let _ = wr_tx.send(job);
                            }
                            Ok(Step::Done(o)) => {
                                let _ = out_tx.send((i, name, o));
                            }
                            Err(e) => {
                                let _ = out_tx.send((i, name.clone(), failed(&name, e.to_string())));
                            }
                        }
                    });
                }
            });
            drop(wr_tx);
            drop(out_tx);
            collect.join().unwrap_or_else(|_| Collector::new(log, false, 0))
        })
    }

    fn process(
        &self,
        c: &Corrector,
        index: usize,
        name: &str,
        img: &DynamicImage,
        metadata: &Metadata,
        decode_time: Duration,
        plans: &Mutex<HashMap<(u32, u32), Result<RemapPlan, String>>>,
    ) -> Result<Step, Error> {
        let p = &self.planned[index];
        let (w, h) = (img.width(), img.height());
        match &self.mode {
            Mode::Estimate { params, exports, force } => {
                let e = c.estimate(img, params)?;
                let mut s = EstimateSummary::new(name, &e);
                let mut message = describe(&e);
                if !exports.formats.is_empty() {
                    let (staged, names, notes) = exports.stage(&e.model, w, h, p).map_err(|reason| Error::InvalidModel { reason })?;
                    commit(staged, *force).map_err(|reason| Error::InvalidModel { reason })?;
                    s.outputs = names;
                    message = format!("{message}; {}", notes.join("; "));
                }
                Ok(Step::Done(Outcome::Done {
                    message,
                    json: serde_json::to_string(&s).unwrap_or_default(),
                    timings: self.timings_line(&e, decode_time, None),
                }))
            }
            Mode::Correct { params, correct, diagnostics, exports } => {
                let e = c.estimate(img, params)?;
                let t = Instant::now();
                let plan = RemapPlan::new(&e.model, w, h, correct)?;
                let (corrected, remap_gpu) = c.correct_with_plan_timed(img, &plan)?;
                let correct_time = (t.elapsed(), remap_gpu);
                let mut s = EstimateSummary::new(name, &e);
                let mut files = vec![p.corrected(), p.json()];
                let mut extra = Vec::new();
                if *diagnostics {
                    let grey = GreyImage::from_image(img);
                    extra.push((p.edges(), DynamicImage::ImageRgb8(diagnostics::edges_image(w, h, &e.edges))));
                    extra.push((p.lines(), DynamicImage::ImageRgb8(diagnostics::lines_image(&grey, &e.lines))));
                    files.extend(extra.iter().map(|(f, _)| f.clone()));
                }
                let mut message = format!("{} -> {}", describe(&e), p.corrected().display());
                let mut staged_exports = Vec::new();
                if !exports.formats.is_empty() {
                    let (staged, names, notes) = exports.stage(&e.model, w, h, p).map_err(|reason| Error::InvalidModel { reason })?;
                    staged_exports = staged;
                    files.extend(names.iter().map(PathBuf::from));
                    message = format!("{message}; {}", notes.join("; "));
                }
                s.outputs = files.iter().map(|f| f.display().to_string()).collect();
                Ok(Step::Write(WriteJob {
                    staged: staged_exports,
                    index,
                    name: name.to_string(),
                    planned: p.clone(),
                    image: corrected,
                    metadata: metadata.clone(),
                    json_file: Some(serde_json::to_string_pretty(&s).unwrap_or_default() + "\n"),
                    json_line: serde_json::to_string(&s).unwrap_or_default(),
                    extra,
                    message,
                    timings: self.timings_line(&e, decode_time, Some(correct_time)),
                }))
            }
            Mode::Apply { model, model_path, correct } => {
                if let Some((mw, mh)) = model.size {
                    if (mw, mh) != (w, h) {
                        return Err(Error::InvalidModel {
                            reason: format!("{} was estimated on a {mw}x{mh} image, this one is {w}x{h}", model_path.display()),
                        });
                    }
                }
                // The inverse table and framing are made once per image size, for every frame.
                let plan = {
                    let mut cache = plans.lock().map_err(|_| Error::Gpu { stage: "apply", reason: "plan cache poisoned".into() })?;
                    cache.entry((w, h)).or_insert_with(|| RemapPlan::new(&model.model, w, h, correct).map_err(|e| e.to_string())).clone()
                }
                .map_err(|reason| Error::InvalidModel { reason })?;
                let t = Instant::now();
                let (corrected, remap_gpu) = c.correct_with_plan_timed(img, &plan)?;
                let correct_time = t.elapsed();
                let line = serde_json::json!({
                    "input": name,
                    "width": w,
                    "height": h,
                    "model": straighten::summary::ModelSummary::new(&model.model, w, h),
                    "outputs": [p.corrected().display().to_string()],
                });
                Ok(Step::Write(WriteJob {
                    staged: Vec::new(),
                    index,
                    name: name.to_string(),
                    planned: p.clone(),
                    image: corrected,
                    metadata: metadata.clone(),
                    json_file: None,
                    json_line: line.to_string(),
                    extra: Vec::new(),
                    message: format!("-> {}", p.corrected().display()),
                    timings: self.log_timings().then(|| {
                        let gpu = remap_gpu.map_or(String::new(), |g| format!(" (kernel {:.1} ms)", g.as_secs_f64() * 1e3));
                        format!("decode {:.1} ms, correct {:.1} ms{gpu}", decode_time.as_secs_f64() * 1e3, correct_time.as_secs_f64() * 1e3)
                    }),
                }))
            }
        }
    }

    fn log_timings(&self) -> bool {
        self.timings
    }

    fn timings_line(&self, e: &Estimate, decode: Duration, correct: Option<(Duration, Option<Duration>)>) -> Option<String> {
        if !self.log_timings() {
            return None;
        }
        let t = &e.report.timings;
        let ms = |d: Duration| format!("{:.1}", d.as_secs_f64() * 1e3);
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
        Some(s)
    }
}

/// Pixels the GPU stage may hold at once across its workers (about 1 GB of working memory):
/// three 8-megapixel images, or one 24-megapixel image on its own.
const PIXELS_IN_FLIGHT: u64 = 26_000_000;

/// A counting semaphore over pixels. An image larger than the whole budget runs alone.
struct PixelBudget {
    used: Mutex<u64>,
    freed: std::sync::Condvar,
    total: u64,
}

struct Permit<'a> {
    budget: &'a PixelBudget,
    amount: u64,
}

impl PixelBudget {
    fn new(total: u64) -> Self {
        PixelBudget { used: Mutex::new(0), freed: std::sync::Condvar::new(), total }
    }

    fn acquire(&self, pixels: u64) -> Permit<'_> {
        let amount = pixels.min(self.total);
        let Ok(mut used) = self.used.lock() else {
            return Permit { budget: self, amount: 0 };
        };
        while *used > 0 && *used + amount > self.total {
            used = match self.freed.wait(used) {
                Ok(u) => u,
                Err(_) => return Permit { budget: self, amount: 0 },
            };
        }
        *used += amount;
        Permit { budget: self, amount }
    }
}

impl Drop for Permit<'_> {
    fn drop(&mut self) {
        if let Ok(mut used) = self.budget.used.lock() {
            *used -= self.amount;
        }
        self.budget.freed.notify_all();
    }
}

enum Step {
    Write(WriteJob),
    Done(Outcome),
}

struct WriteJob {
    /// Files already staged (exports).
    staged: Vec<super::output::Staged>,
    index: usize,
    name: String,
    planned: Planned,
    image: DynamicImage,
    metadata: Metadata,
    json_file: Option<String>,
    json_line: String,
    extra: Vec<(PathBuf, DynamicImage)>,
    message: String,
    timings: Option<String>,
}

fn writer(rx: Arc<Mutex<Receiver<WriteJob>>>, tx: Sender<(usize, String, Outcome)>, force: bool, quality: u8, timings: bool) {
    loop {
        let job = {
            let Ok(guard) = rx.lock() else { return };
            match guard.recv() {
                Ok(j) => j,
                Err(_) => return,
            }
        };
        let t = Instant::now();
        let mut job = job;
        let r = write_job(&mut job, force, quality);
        let outcome = match r {
            Ok(()) => Outcome::Done {
                message: job.message.clone(),
                json: job.json_line.clone(),
                timings: job.timings.clone().map(|s| if timings { format!("{s}, encode+write {} ms", t.elapsed().as_millis()) } else { s }),
            },
            Err(reason) => failed(&job.name, reason),
        };
        if tx.send((job.index, job.name.clone(), outcome)).is_err() {
            return;
        }
    }
}

fn write_job(job: &mut WriteJob, force: bool, quality: u8) -> Result<(), String> {
    let p = &job.planned;
    let target = p.corrected();
    refuse_overwriting_input(&target, &p.input)?;
    let mut staged = vec![stage(&target, &encode(&job.image, p.format, quality, &job.metadata)?)?];
    if let Some(j) = &job.json_file {
        refuse_overwriting_input(&p.json(), &p.input)?;
        staged.push(stage(&p.json(), j.as_bytes())?);
    }
    for (path, img) in &job.extra {
        refuse_overwriting_input(path, &p.input)?;
        staged.push(stage(path, &encode(img, image::ImageFormat::Png, quality, &Metadata::default())?)?);
    }
    staged.append(&mut job.staged);
    commit(staged, force).map(|_| ())
}

fn refuse_overwriting_input(output: &Path, input: &Path) -> Result<(), String> {
    let same = match (std::fs::canonicalize(output), std::fs::canonicalize(input)) {
        (Ok(a), Ok(b)) => a == b,
        _ => output == input,
    };
    if same {
        Err(format!("refusing to overwrite the input with the output {}", output.display()))
    } else {
        Ok(())
    }
}

/// Where compiled pipelines are kept between runs: `$XDG_CACHE_HOME/straighten` or
/// `~/.cache/straighten`.
fn cache_file(ctx: &straighten::GpuContext) -> Option<PathBuf> {
    let key = ctx.pipeline_cache_key()?;
    let base = std::env::var_os("XDG_CACHE_HOME")
        .map(PathBuf::from)
        .filter(|p| p.is_absolute())
        .or_else(|| std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".cache")))?;
    Some(base.join("straighten").join(format!("{key}.bin")))
}

/// A corrector on `backend`, its pipelines built through the cache of earlier runs.
pub fn make_corrector(backend: BackendChoice, voter: VoterChoice) -> Result<Corrector, Error> {
    let mut ctx = straighten::GpuContext::new(backend)?;
    let file = cache_file(&ctx);
    let data = file.as_ref().and_then(|f| std::fs::read(f).ok());
    ctx.use_pipeline_cache(data.as_deref());
    let c = Corrector::from_context(ctx)?.with_voter(voter);
    // Save what the cache holds now (the pipelines are built); a failure only costs time later.
    if let (Some(f), Some(now)) = (file, c.context().pipeline_cache_data()) {
        if data.as_deref() != Some(now.as_slice()) {
            if let Ok(st) = super::output::stage(&f, &now) {
                let _ = super::output::commit(vec![st], true);
            }
        }
    }
    Ok(c)
}

fn failed(name: &str, reason: String) -> Outcome {
    let json = serde_json::to_string(&FailureSummary { input: name.to_string(), failed: true, reason: reason.clone() }).unwrap_or_default();
    Outcome::Failed { reason, json }
}

fn display(p: &Path) -> String {
    p.display().to_string()
}

fn describe(e: &Estimate) -> String {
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
