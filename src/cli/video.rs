//! Video clips through the system's ffmpeg (issue 21): `estimate` fits one joint model to frames
//! sampled evenly across a clip; `correct` estimates so, then corrects every frame with one plan;
//! `apply --model` corrects every frame with a given model.
//!
//! Frames come from an `ffmpeg` decoder as raw RGB on a pipe (8 bits, or 16 for a deeper source)
//! and go to an `ffmpeg` encoder as raw RGB on a pipe, which muxes them with the source's audio and
//! subtitle streams copied as they are and its container metadata. The three run at once: the
//! decoder and the encoder are processes of their own, a thread reads the decoder's frames while
//! the device corrects the previous one. The clip is written to a locked temporary file in the
//! output folder (as the images are) and renamed into place when the encoder has finished; a
//! failure or a signal removes it, and nothing is ever left under the final name.
//!
//! What is kept: the frame count and the constant frame rate (a variable frame rate is refused),
//! the audio and subtitle streams bit for bit, the container's metadata. The source's rotation
//! is applied to the pixels (ffmpeg's default on decoding), so the corrected clip is upright with
//! no rotation flag. Nothing is downloaded: `ffmpeg` and `ffprobe` are the system's (Debian's
//! `ffmpeg` package); a missing one is an error that says so.

use std::ffi::OsString;
use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdout, Command, ExitStatus, Stdio};
use std::sync::mpsc::{sync_channel, Receiver};

use image::{DynamicImage, ImageBuffer};

use straighten::summary::{ModelFile, ModelSummary};
use straighten::{CorrectParams, DistortionModel, EstimateParams, RemapPlan, Uncertainty};

use super::engine::Devices;
use super::error::Cause;
use super::names::Planned;
use super::report::{shown_path, Log};
use super::stop;
use super::write::{commit, stage};

/// File extensions taken as video clips (explicitly named, or found in a directory).
pub const VIDEO_EXTENSIONS: &[&str] = &["mp4", "m4v", "mov", "mkv", "webm", "avi", "mts", "m2ts", "ts", "mpg", "mpeg", "wmv", "flv", "3gp"];

/// Whether `path` names a video clip (by its extension).
pub fn is_video(path: &Path) -> bool {
    path.extension().and_then(|e| e.to_str()).is_some_and(|e| VIDEO_EXTENSIONS.contains(&e.to_ascii_lowercase().as_str()))
}

/// The encoder's settings and the sampling of the estimate.
#[derive(Clone, Debug)]
pub struct VideoOptions {
    /// Frames sampled for the joint estimate.
    pub sample_frames: usize,
    /// ffmpeg's video encoder.
    pub codec: String,
    /// Constant rate factor.
    pub crf: u8,
    /// Encoder preset.
    pub preset: String,
}

impl Default for VideoOptions {
    fn default() -> Self {
        VideoOptions { sample_frames: DEFAULT_SAMPLE_FRAMES, codec: "libx264".into(), crf: 18, preset: "medium".into() }
    }
}

/// Frames sampled for a clip's joint estimate by default.
pub const DEFAULT_SAMPLE_FRAMES: usize = 24;

/// What is done to each clip.
pub enum ClipJob<'a> {
    /// The joint estimate only.
    Estimate,
    /// The joint estimate, then every frame corrected.
    Correct,
    /// Every frame corrected with this model.
    Apply(&'a ModelFile, &'a Path),
}

/// A failure of one clip: the message (the path is added by the caller).
type ClipResult<T> = Result<T, Cause>;

fn video_error(reason: impl Into<String>) -> Cause {
    Cause::Video { reason: reason.into() }
}

/// `name` on the PATH, or an error that names the package.
fn tool(name: &str) -> ClipResult<PathBuf> {
    let path = std::env::var_os("PATH").unwrap_or_default();
    for dir in std::env::split_paths(&path) {
        let candidate = dir.join(name);
        if candidate.is_file() {
            return Ok(candidate);
        }
    }
    Err(video_error(format!("{name} not found: video needs the system's ffmpeg (Debian: apt-get install ffmpeg), which provides ffmpeg and ffprobe")))
}

/// ffmpeg's name for a local file: the `file:` protocol, so that a name with a colon or a leading
/// dash is a file name.
fn file_arg(path: &Path) -> OsString {
    let mut s = OsString::from("file:");
    s.push(path.as_os_str());
    s
}

/// The facts of a clip's first video stream.
#[derive(Clone, Debug, PartialEq)]
pub struct Probe {
    /// Width of the decoded (upright) frames.
    pub width: u32,
    /// Height of the decoded frames.
    pub height: u32,
    /// Frames (video packets) in the stream.
    pub frames: u64,
    /// The frame rate, as a fraction.
    pub rate: (u64, u64),
    /// More than 8 bits a sample.
    pub deep: bool,
}

fn fraction(s: &str) -> Option<(u64, u64)> {
    let (a, b) = s.split_once('/')?;
    let (a, b) = (a.trim().parse().ok()?, b.trim().parse().ok()?);
    (a > 0 && b > 0).then_some((a, b))
}

/// ffprobe's reading of `path`.
pub fn probe(path: &Path) -> ClipResult<Probe> {
    let out = Command::new(tool("ffprobe")?)
        .args(["-v", "error", "-select_streams", "v:0", "-count_packets", "-show_entries"])
        .arg("stream=width,height,r_frame_rate,avg_frame_rate,pix_fmt,nb_read_packets:stream_side_data=rotation")
        .args(["-of", "json"])
        .arg(file_arg(path))
        .stdin(Stdio::null())
        .output()
        .map_err(|e| video_error(format!("cannot run ffprobe: {e}")))?;
    let first_line = |b: &[u8]| String::from_utf8_lossy(b).lines().next().unwrap_or("").trim().to_string();
    if !out.status.success() {
        return Err(video_error(format!("not a video ffmpeg can read: {}", first_line(&out.stderr))));
    }
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).map_err(|e| video_error(format!("ffprobe's answer is not JSON: {e}")))?;
    let Some(s) = v["streams"].as_array().and_then(|a| a.first()) else {
        return Err(video_error("not a video: no video stream"));
    };
    let (Some(w), Some(h)) = (s["width"].as_u64(), s["height"].as_u64()) else {
        return Err(video_error("not a video: its video stream has no size"));
    };
    let frames = s["nb_read_packets"].as_str().and_then(|n| n.parse::<u64>().ok()).unwrap_or(0);
    if frames == 0 {
        return Err(video_error("the clip has no video frames"));
    }
    let rate = s["r_frame_rate"].as_str().and_then(fraction);
    let avg = s["avg_frame_rate"].as_str().and_then(fraction);
    let Some(rate) = rate else {
        return Err(video_error("the clip's frame rate is unknown"));
    };
    let avg = avg.unwrap_or(rate);
    let (r, a) = (rate.0 as f64 / rate.1 as f64, avg.0 as f64 / avg.1 as f64);
    // A variable frame rate: the average is not the nominal rate, or (a container that states
    // no average) the frames' own timestamps are not evenly spaced.
    let uneven = (r - a).abs() > 1e-3 * r || !evenly_spaced(path, r)?;
    if uneven {
        return Err(video_error(format!(
            "variable frame rate (nominal {}/{} frames/s, average {}/{}, or timestamps not evenly spaced): not supported; make it constant first (ffmpeg -i IN -fps_mode cfr -r {}/{} OUT)",
            rate.0, rate.1, avg.0, avg.1, rate.0, rate.1
        )));
    }
    let rotation = s["side_data_list"].as_array().into_iter().flatten().find_map(|d| d["rotation"].as_i64()).unwrap_or(0);
    let (width, height) = if rotation.rem_euclid(180) == 90 { (h, w) } else { (w, h) };
    let pix_fmt = s["pix_fmt"].as_str().unwrap_or("");
    let deep = ["10", "12", "14", "16"].iter().any(|d| pix_fmt.contains(d));
    let (width, height) = (u32::try_from(width).unwrap_or(u32::MAX), u32::try_from(height).unwrap_or(u32::MAX));
    straighten::limits::check_pixels(width.into(), height.into()).map_err(Cause::Library)?;
    Ok(Probe { width, height, frames, rate, deep })
}

/// Whether the video packets' timestamps of `path`, in order, are `1 / rate` apart (within a
/// quarter of a frame; a missing timestamp is not judged).
fn evenly_spaced(path: &Path, rate: f64) -> ClipResult<bool> {
    let out = Command::new(tool("ffprobe")?)
        .args(["-v", "error", "-select_streams", "v:0", "-show_entries", "packet=pts_time", "-of", "csv=p=0"])
        .arg(file_arg(path))
        .stdin(Stdio::null())
        .output()
        .map_err(|e| video_error(format!("cannot run ffprobe: {e}")))?;
    let mut pts: Vec<f64> = String::from_utf8_lossy(&out.stdout).lines().filter_map(|l| l.trim().trim_end_matches(',').parse().ok()).collect();
    pts.sort_by(f64::total_cmp);
    let frame = 1.0 / rate;
    Ok(pts.windows(2).all(|w| ((w[1] - w[0]) - frame).abs() <= 0.25 * frame))
}

/// The frames `count` samples spread evenly over `total` frames: the middle of each of `count`
/// equal parts (all of them when there are fewer).
pub fn sampled(total: u64, count: usize) -> Vec<u64> {
    let n = count.max(1) as u64;
    if total <= n {
        return (0..total).collect();
    }
    (0..n).map(|i| (2 * i + 1) * total / (2 * n)).collect()
}

/// A running decoder: its frames, read by a thread, arrive on `frames`.
struct Decoder {
    child: Child,
    frames: Receiver<std::io::Result<DynamicImage>>,
    reader: std::thread::JoinHandle<()>,
}

impl Decoder {
    /// Decode `path` (only the frames `select` lists, when given), upright, to RGB.
    fn start(path: &Path, p: &Probe, select: Option<&[u64]>) -> ClipResult<Decoder> {
        let mut cmd = Command::new(tool("ffmpeg")?);
        cmd.args(["-v", "error", "-nostdin", "-i"]).arg(file_arg(path)).args(["-map", "0:v:0"]);
        if let Some(frames) = select {
            let expr: Vec<String> = frames.iter().map(|n| format!("eq(n\\,{n})")).collect();
            cmd.args(["-vf", &format!("select='{}'", expr.join("+")), "-fps_mode", "passthrough"]);
        }
        cmd.args(["-f", "rawvideo", "-pix_fmt", if p.deep { "rgb48le" } else { "rgb24" }, "pipe:1"]);
        let mut child = cmd
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .map_err(|e| video_error(format!("cannot run ffmpeg: {e}")))?;
        let Some(stdout) = child.stdout.take() else {
            return Err(video_error("ffmpeg's output is not a pipe"));
        };
        let (tx, frames) = sync_channel(3);
        let (w, h, deep) = (p.width, p.height, p.deep);
        let reader = std::thread::spawn(move || read_frames(stdout, w, h, deep, |f| tx.send(f).is_ok()));
        Ok(Decoder { child, frames, reader })
    }

    /// Stop it now.
    fn kill(mut self) {
        let _ = self.child.kill();
        drop(self.frames);
        let _ = self.child.wait();
        let _ = self.reader.join();
    }

    /// Wait for it to end; its error message if it failed.
    fn finish(mut self) -> ClipResult<()> {
        drop(self.frames);
        let _ = self.reader.join();
        let mut err = String::new();
        if let Some(mut e) = self.child.stderr.take() {
            let _ = e.read_to_string(&mut err);
        }
        let status = self.child.wait().map_err(|e| video_error(format!("ffmpeg (decoding): {e}")))?;
        check_status("decoding", status, &err)
    }
}

fn check_status(what: &str, status: ExitStatus, stderr: &str) -> ClipResult<()> {
    if status.success() {
        Ok(())
    } else {
        let msg = stderr.lines().filter(|l| !l.trim().is_empty()).last().unwrap_or("").trim().to_string();
        Err(video_error(format!("ffmpeg failed {what} ({status}): {msg}")))
    }
}

/// Read whole frames of `w`×`h` RGB from `r` and hand each to `emit` (which returns false to
/// stop); a short last frame is an error (a truncated stream).
fn read_frames(mut r: ChildStdout, w: u32, h: u32, deep: bool, mut emit: impl FnMut(std::io::Result<DynamicImage>) -> bool) {
    let bytes = w as usize * h as usize * 3 * if deep { 2 } else { 1 };
    loop {
        let mut buf = vec![0u8; bytes];
        let mut got = 0;
        while got < bytes {
            match r.read(&mut buf[got..]) {
                Ok(0) => break,
                Ok(n) => got += n,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
                Err(e) => {
                    emit(Err(e));
                    return;
                }
            }
        }
        if got == 0 {
            return;
        }
        if got < bytes {
            emit(Err(std::io::Error::new(std::io::ErrorKind::UnexpectedEof, format!("a frame of {got} bytes, not {bytes}"))));
            return;
        }
        let img = if deep {
            let samples: Vec<u16> = buf.chunks_exact(2).map(|c| u16::from_le_bytes([c[0], c[1]])).collect();
            ImageBuffer::from_raw(w, h, samples).map(DynamicImage::ImageRgb16)
        } else {
            ImageBuffer::from_raw(w, h, buf).map(DynamicImage::ImageRgb8)
        };
        let Some(img) = img else {
            emit(Err(std::io::Error::other("frame buffer of the wrong size")));
            return;
        };
        if !emit(Ok(img)) {
            return;
        }
    }
}

/// The stop the user asked for, as an error.
fn interrupted() -> ClipResult<()> {
    match stop::requested() {
        Some(s) => Err(video_error(format!("interrupted ({})", stop::name(s)))),
        None => Ok(()),
    }
}

/// The JSON of a clip.
#[derive(serde::Serialize)]
struct ClipSummary {
    input: String,
    width: u32,
    height: u32,
    model: ModelSummary,
    #[serde(skip_serializing_if = "Option::is_none")]
    lines: Option<usize>,
    #[serde(skip_serializing_if = "Option::is_none")]
    points: Option<usize>,
    #[serde(skip_serializing_if = "Option::is_none")]
    error: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    uncertainty: Option<Uncertainty>,
    #[serde(skip_serializing_if = "Option::is_none")]
    hough_p: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    rounds: Option<u32>,
    /// The frames the estimate was fitted to (0-based), and how many the clip has.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    frames: Vec<u64>,
    frame_count: u64,
    #[serde(skip_serializing_if = "Vec::is_empty")]
    outputs: Vec<String>,
}

/// The clips of a batch, one after the other (each uses the whole device and several cores
/// already): what is printed for each, and the number that failed.
pub fn run_clips(clips: &[Planned], job: &ClipJob, params: &EstimateParams, correct: &CorrectParams, opts: &VideoOptions, json: bool, force: bool, devices: &dyn Devices, log: &Log) -> (usize, usize) {
    let (mut done, mut failed) = (0, 0);
    for p in clips {
        if stop::requested().is_some() {
            break;
        }
        match run_clip(p, job, params, correct, opts, force, devices, log) {
            Ok(summary) => {
                done += 1;
                match serde_json::to_string(&summary) {
                    Ok(line) if json => log.json(&line),
                    _ => {}
                }
                if !json {
                    log.verbose(&format!("{}: {}", shown_path(&p.input), describe(&summary)));
                }
            }
            Err(cause) => {
                failed += 1;
                if json {
                    let line = serde_json::json!({ "input": shown_path(&p.input), "failed": true, "reason": cause.to_string() });
                    log.json(&line.to_string());
                }
                log.error(&format!("{}: {cause}", shown_path(&p.input)));
            }
        }
    }
    (done, failed)
}

fn describe(s: &ClipSummary) -> String {
    let m = &s.model;
    let head = format!("{}x{}, {} frames, {} k1 {:e} k2 {:e} centre ({:.1}, {:.1})", s.width, s.height, s.frame_count, m.kind, m.k1, m.k2, m.cx, m.cy);
    if s.outputs.is_empty() {
        format!("{head}, from {} sampled frames", s.frames.len())
    } else {
        format!("{head} -> {}", s.outputs.join(", "))
    }
}

#[allow(clippy::too_many_arguments)]
fn run_clip(p: &Planned, job: &ClipJob, params: &EstimateParams, correct: &CorrectParams, opts: &VideoOptions, force: bool, devices: &dyn Devices, log: &Log) -> ClipResult<ClipSummary> {
    let info = probe(&p.input)?;
    let engine = devices.open().map_err(Cause::Library)?;
    let ext = p.input.extension().and_then(|e| e.to_str()).unwrap_or("mp4").to_ascii_lowercase();
    let target = p.with_suffix(&format!("_corrected.{ext}"));
    let json_path = p.json();
    // An existing output: refused before any work, as for the images.
    if !force {
        for t in [&target, &json_path] {
            if t.exists() && !matches!(job, ClipJob::Estimate) {
                return Err(Cause::Exists { path: t.clone(), resumable: false });
            }
        }
    }
    let mut summary = ClipSummary {
        input: shown_path(&p.input),
        width: info.width,
        height: info.height,
        model: ModelSummary::new(&DistortionModel::identity(params.model, 0.0, 0.0), info.width, info.height),
        lines: None,
        points: None,
        error: None,
        uncertainty: None,
        hough_p: None,
        rounds: None,
        frames: Vec::new(),
        frame_count: info.frames,
        outputs: Vec::new(),
    };
    let model = match job {
        ClipJob::Apply(file, path) => {
            if let Some((w, h)) = file.size.filter(|&s| s != (info.width, info.height)) {
                return Err(Cause::SizeMismatch { model: path.to_path_buf(), model_size: (w, h), image_size: (info.width, info.height) });
            }
            file.model
        }
        ClipJob::Estimate | ClipJob::Correct => {
            let frames = sampled(info.frames, opts.sample_frames);
            log.verbose(&format!("{}: estimating from frames {frames:?}", shown_path(&p.input)));
            let decoder = Decoder::start(&p.input, &info, Some(&frames))?;
            let images: ClipResult<Vec<DynamicImage>> = decoder
                .frames
                .iter()
                .map(|f| {
                    interrupted()?;
                    f.map_err(|e| video_error(format!("reading the decoded frames: {e}")))
                })
                .collect();
            // A stop or a bad frame: the decoder is not needed any more (killed and reaped).
            let images = match images {
                Ok(images) => {
                    decoder.finish()?;
                    images
                }
                Err(e) => {
                    decoder.kill();
                    return Err(e);
                }
            };
            if images.is_empty() {
                return Err(video_error("no frame could be decoded"));
            }
            let refs: Vec<&DynamicImage> = images.iter().collect();
            let e = engine.estimate_joint(&refs, params).map_err(Cause::Library)?;
            summary.lines = Some(e.lines.iter().map(Vec::len).sum());
            summary.points = Some(e.lines.iter().flatten().map(|l| l.len()).sum());
            summary.error = Some(e.error);
            summary.uncertainty = e.uncertainty;
            summary.hough_p = Some(e.report.first_p);
            summary.rounds = Some(e.report.rounds);
            summary.frames = frames.into_iter().take(images.len()).collect();
            e.model
        }
    };
    summary.model = ModelSummary::new(&model, info.width, info.height);
    if matches!(job, ClipJob::Estimate) {
        return Ok(summary);
    }
    let plan = RemapPlan::new(&model, info.width, info.height, correct).map_err(Cause::Library)?;
    let (ow, oh) = plan.out_size;
    // Written under a locked temporary name in the output folder, renamed when complete.
    let staged = stage(&target, &[])?;
    let mut enc = Command::new(tool("ffmpeg")?);
    enc.args(["-v", "error", "-nostdin", "-y", "-f", "rawvideo", "-pix_fmt", if info.deep { "rgb48le" } else { "rgb24" }])
        .args(["-s", &format!("{ow}x{oh}"), "-framerate", &format!("{}/{}", info.rate.0, info.rate.1), "-i", "pipe:0", "-i"])
        .arg(file_arg(&p.input))
        .args(["-map", "0:v:0", "-map", "1:a?", "-map", "1:s?", "-map_metadata", "1", "-c:a", "copy", "-c:s", "copy"])
        .args(["-c:v", &opts.codec, "-crf", &opts.crf.to_string(), "-preset", &opts.preset]);
    // 4:2:0 needs even sides: an odd one gets one black column or row.
    if ow % 2 == 1 || oh % 2 == 1 {
        enc.args(["-vf", "pad=ceil(iw/2)*2:ceil(ih/2)*2"]);
    }
    enc.args(["-pix_fmt", if info.deep { "yuv420p10le" } else { "yuv420p" }, "-f", muxer(&ext)]).arg(file_arg(staged.path()));
    let mut encoder = enc
        .stdin(Stdio::piped())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .map_err(|e| video_error(format!("cannot run ffmpeg: {e}")))?;
    let encoder_err = encoder.stderr.take().map(|mut e| {
        std::thread::spawn(move || {
            let mut s = String::new();
            let _ = e.read_to_string(&mut s);
            s
        })
    });
    let decoder = Decoder::start(&p.input, &info, None)?;
    let bar = progress(log, info.frames, &p.input);
    let result = (|| -> ClipResult<u64> {
        let Some(mut stdin) = encoder.stdin.take() else {
            return Err(video_error("ffmpeg's input is not a pipe"));
        };
        let mut n = 0u64;
        for frame in decoder.frames.iter() {
            interrupted()?;
            let frame = frame.map_err(|e| video_error(format!("reading the decoded frames: {e}")))?;
            let (out, _) = engine.correct(&frame, &plan).map_err(Cause::Library)?;
            let bytes = match &out {
                DynamicImage::ImageRgb16(b) => b.as_raw().iter().flat_map(|v| v.to_le_bytes()).collect::<Vec<u8>>(),
                other if info.deep => other.to_rgb16().as_raw().iter().flat_map(|v| v.to_le_bytes()).collect(),
                DynamicImage::ImageRgb8(b) => b.as_raw().clone(),
                other => other.to_rgb8().into_raw(),
            };
            stdin.write_all(&bytes).map_err(|e| video_error(format!("writing to the encoder: {e}")))?;
            n += 1;
            if let Some(b) = &bar {
                b.inc(1);
            }
        }
        Ok(n)
    })();
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    let frames_written = match result {
        Ok(n) => {
            decoder.finish()?;
            n
        }
        Err(e) => {
            decoder.kill();
            let _ = encoder.kill();
            let _ = encoder.wait();
            return Err(e);
        }
    };
    let status = encoder.wait().map_err(|e| video_error(format!("ffmpeg (encoding): {e}")))?;
    let err = encoder_err.and_then(|t| t.join().ok()).unwrap_or_default();
    check_status("encoding", status, &err)?;
    interrupted()?;
    if frames_written == 0 {
        return Err(video_error("no frame could be decoded"));
    }
    summary.frame_count = frames_written;
    summary.outputs = vec![shown_path(&target), shown_path(&json_path)];
    let line = serde_json::to_string(&summary).map_err(|e| video_error(format!("the JSON: {e}")))?;
    let json_file = stage(&json_path, format!("{line}\n").as_bytes())?;
    // The clip first, the JSON (the marker of a complete output) last.
    commit(vec![staged, json_file], force, false)?;
    Ok(summary)
}

/// ffmpeg's muxer for a file extension (the temporary file's own name says nothing).
fn muxer(ext: &str) -> &'static str {
    match ext {
        "mov" => "mov",
        "mkv" => "matroska",
        "webm" => "webm",
        "avi" => "avi",
        "mts" | "m2ts" | "ts" => "mpegts",
        "mpg" | "mpeg" => "mpeg",
        "wmv" => "asf",
        "flv" => "flv",
        "3gp" => "3gp",
        _ => "mp4",
    }
}

/// A progress bar in frames and frames a second, on a terminal unless `-q`.
fn progress(log: &Log, frames: u64, input: &Path) -> Option<indicatif::ProgressBar> {
    if log.quiet || !log.tty {
        return None;
    }
    let bar = indicatif::ProgressBar::new(frames);
    if let Ok(style) = indicatif::ProgressStyle::with_template("{msg} {bar:30} {pos}/{len} frames, {per_sec}, {eta} left") {
        bar.set_style(style);
    }
    bar.set_message(shown_path(input));
    Some(bar)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn samples_are_spread_evenly_and_never_repeat() {
        assert_eq!(sampled(5, 24), vec![0, 1, 2, 3, 4]);
        assert_eq!(sampled(100, 4), vec![12, 37, 62, 87]);
        let s = sampled(1000, 24);
        assert_eq!(s.len(), 24);
        assert!(s.windows(2).all(|w| w[0] < w[1]) && *s.last().unwrap_or(&0) < 1000);
        assert_eq!(sampled(0, 24), Vec::<u64>::new());
    }

    #[test]
    fn clips_are_known_by_their_extension() {
        assert!(is_video(Path::new("a/b.MP4")) && is_video(Path::new("x.mkv")));
        assert!(!is_video(Path::new("a.png")) && !is_video(Path::new("mp4")));
        assert_eq!(fraction("30000/1001"), Some((30000, 1001)));
        assert_eq!(fraction("0/0"), None);
        assert_eq!(muxer("mkv"), "matroska");
    }
}
