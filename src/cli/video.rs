//! Video clips through the system's ffmpeg (issue 21): `estimate` fits one joint model to frames
//! sampled evenly across a clip; `correct` estimates so, then corrects every frame with one plan;
//! `apply --model` corrects every frame with a given model.
//!
//! Frames come from an `ffmpeg` decoder as raw video on a pipe and go to an `ffmpeg` encoder as
//! raw video on a pipe, which muxes them with the source's audio and subtitle streams copied as
//! they are and its container metadata. With even sides in and out (nearly every clip) they travel
//! as their own 4:2:0 planes (`yuv420p`, or `yuv420p10le` from a deeper source): the luma plane is
//! corrected with the plan and the chroma planes with its half-size twin
//! ([`RemapPlan::chroma_420`]), so there is no colour conversion on either side and half the
//! samples of RGB; otherwise as RGB (8 bits, or 16), which the encoder converts and pads. The
//! four run at once: the decoder and the encoder are processes of their own, a thread reads the
//! decoder's frames and another writes the encoder's while the previous frame is corrected. The clip is written to a locked temporary file in the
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

/// How raw frames are laid out on the pipes: interleaved RGB, or the Y, U and V planes of 4:2:0
/// (U and V at half the width and height), 8 bits a sample or 16 (little-endian) for a deeper
/// source (10 significant bits in the planes).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct Layout {
    width: u32,
    height: u32,
    deep: bool,
    planar: bool,
}

impl Layout {
    /// ffmpeg's name of the pixel format.
    fn pix_fmt(self) -> &'static str {
        match (self.planar, self.deep) {
            (false, false) => "rgb24",
            (false, true) => "rgb48le",
            (true, false) => "yuv420p",
            (true, true) => "yuv420p10le",
        }
    }

    /// Samples of the planes (one plane for RGB, three for 4:2:0), as (width, height, channels).
    fn planes(self) -> Vec<(u32, u32, u32)> {
        let (w, h) = (self.width, self.height);
        if self.planar {
            vec![(w, h, 1), (w / 2, h / 2, 1), (w / 2, h / 2, 1)]
        } else {
            vec![(w, h, 3)]
        }
    }

    /// Bytes of one frame.
    fn frame_bytes(self) -> usize {
        let samples: usize = self.planes().iter().map(|&(w, h, c)| w as usize * h as usize * c as usize).sum();
        samples * if self.deep { 2 } else { 1 }
    }

    /// A frame's bytes as pictures: the RGB picture, or the Y, U and V planes as grey ones.
    fn pictures(self, buf: Vec<u8>) -> std::io::Result<Vec<DynamicImage>> {
        let wrong = || std::io::Error::other("frame buffer of the wrong size");
        let mut out = Vec::new();
        let mut at = 0usize;
        for (w, h, c) in self.planes() {
            let n = w as usize * h as usize * c as usize;
            let img = if self.deep {
                let bytes = buf.get(2 * at..2 * (at + n)).ok_or_else(wrong)?;
                let samples: Vec<u16> = bytes.chunks_exact(2).map(|c| u16::from_le_bytes([c[0], c[1]])).collect();
                if c == 3 { ImageBuffer::from_raw(w, h, samples).map(DynamicImage::ImageRgb16) } else { ImageBuffer::from_raw(w, h, samples).map(DynamicImage::ImageLuma16) }
            } else {
                let bytes = buf.get(at..at + n).ok_or_else(wrong)?.to_vec();
                if c == 3 { ImageBuffer::from_raw(w, h, bytes).map(DynamicImage::ImageRgb8) } else { ImageBuffer::from_raw(w, h, bytes).map(DynamicImage::ImageLuma8) }
            };
            out.push(img.ok_or_else(wrong)?);
            at += n;
        }
        Ok(out)
    }
}

/// A running decoder: its frames' bytes, read by a thread, arrive on `frames`.
struct Decoder {
    child: Child,
    layout: Layout,
    frames: Receiver<std::io::Result<Vec<u8>>>,
    reader: std::thread::JoinHandle<()>,
}

impl Decoder {
    /// Decode `path` (only the frames `select` lists, when given), upright, to RGB.
    fn start(path: &Path, p: &Probe, select: Option<&[u64]>) -> ClipResult<Decoder> {
        Self::start_as(path, Layout { width: p.width, height: p.height, deep: p.deep, planar: false }, select)
    }

    /// Decode `path` (only the frames `select` lists, when given), upright, in `layout`.
    fn start_as(path: &Path, layout: Layout, select: Option<&[u64]>) -> ClipResult<Decoder> {
        let mut cmd = Command::new(tool("ffmpeg")?);
        cmd.args(["-v", "error", "-nostdin", "-i"]).arg(file_arg(path)).args(["-map", "0:v:0"]);
        if let Some(frames) = select {
            let expr: Vec<String> = frames.iter().map(|n| format!("eq(n\\,{n})")).collect();
            cmd.args(["-vf", &format!("select='{}'", expr.join("+")), "-fps_mode", "passthrough"]);
        }
        cmd.args(["-f", "rawvideo", "-pix_fmt", layout.pix_fmt(), "pipe:1"]);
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
        let bytes = layout.frame_bytes();
        let reader = std::thread::spawn(move || read_frames(stdout, bytes, |f| tx.send(f).is_ok()));
        Ok(Decoder { child, layout, frames, reader })
    }

    /// The frames as pictures (see [`Layout::pictures`]).
    fn pictures(&self) -> impl Iterator<Item = std::io::Result<Vec<DynamicImage>>> + '_ {
        self.frames.iter().map(|f| f.and_then(|b| self.layout.pictures(b)))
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

/// Read whole frames of `bytes` bytes from `r` and hand each to `emit` (which returns false to
/// stop); a short last frame is an error (a truncated stream).
fn read_frames(mut r: ChildStdout, bytes: usize, mut emit: impl FnMut(std::io::Result<Vec<u8>>) -> bool) {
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
        if !emit(Ok(buf)) {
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
                .pictures()
                .map(|f| {
                    interrupted()?;
                    let mut rgb = f.map_err(|e| video_error(format!("reading the decoded frames: {e}")))?;
                    rgb.pop().ok_or_else(|| video_error("an empty frame"))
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
    // With even sides in and out, the frames' own 4:2:0 planes are corrected (the luma with the
    // plan, the chroma with its half-size twin): no colour conversion on either side, half the
    // samples of RGB. Otherwise interleaved RGB, and the encoder converts (and pads an odd side).
    let planar = info.width % 2 == 0 && info.height % 2 == 0 && ow % 2 == 0 && oh % 2 == 0;
    let layout = Layout { width: info.width, height: info.height, deep: info.deep, planar };
    let plans = if planar {
        let chroma = plan.chroma_420().map_err(Cause::Library)?;
        vec![plan.clone(), chroma.clone(), chroma]
    } else {
        vec![plan.clone()]
    };
    let blanks = if planar { blank_pixels(engine.as_ref(), &plans, info.deep)? } else { Vec::new() };
    // Written under a locked temporary name in the output folder, renamed when complete.
    let staged = stage(&target, &[])?;
    let mut enc = Command::new(tool("ffmpeg")?);
    enc.args(["-v", "error", "-nostdin", "-y", "-f", "rawvideo", "-pix_fmt", layout.pix_fmt()])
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
    let decoder = Decoder::start_as(&p.input, layout, None)?;
    let bar = progress(log, info.frames, &p.input);
    let result = (|| -> ClipResult<u64> {
        let Some(mut stdin) = encoder.stdin.take() else {
            return Err(video_error("ffmpeg's input is not a pipe"));
        };
        // A thread writes to the encoder, so that the next frame is corrected while this one
        // waits on the pipe.
        let (tx, rx) = sync_channel::<Vec<u8>>(2);
        let writer = std::thread::spawn(move || -> std::io::Result<()> {
            for bytes in rx {
                stdin.write_all(&bytes)?;
            }
            Ok(())
        });
        let written = |writer: std::thread::JoinHandle<std::io::Result<()>>| match writer.join() {
            Ok(Ok(())) => Ok(()),
            Ok(Err(e)) => Err(video_error(format!("writing to the encoder: {e}"))),
            Err(_) => Err(video_error("the encoder's writer failed")),
        };
        let mut n = 0u64;
        for frame in decoder.pictures() {
            interrupted()?;
            let pictures = frame.map_err(|e| video_error(format!("reading the decoded frames: {e}")))?;
            let mut bytes = Vec::with_capacity(Layout { width: ow, height: oh, ..layout }.frame_bytes());
            for (k, picture) in pictures.iter().enumerate() {
                let (out, _) = engine.correct(picture, &plans[k]).map_err(Cause::Library)?;
                put_samples(&mut bytes, out, info.deep, blanks.get(k));
            }
            if tx.send(bytes).is_err() {
                // The writer ended early: its error.
                drop(tx);
                written(writer)?;
                return Err(video_error("writing to the encoder: it stopped"));
            }
            n += 1;
            if let Some(b) = &bar {
                b.inc(1);
            }
        }
        drop(tx);
        written(writer)?;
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

/// The output pixels that `plans` give no source (a fisheye's corners, `fit`'s border), per
/// plane, with the value that makes them black in limited-range 4:2:0 (Y 16, U and V 128, at 8
/// bits; 64 and 512 at 10), as the RGB path's black becomes in the encoder: found once per clip
/// by correcting a white plane, whose every pixel with a source stays white.
fn blank_pixels(engine: &dyn super::engine::Engine, plans: &[RemapPlan], deep: bool) -> ClipResult<Vec<(Vec<usize>, u16)>> {
    plans
        .iter()
        .enumerate()
        .map(|(k, plan)| {
            let (w, h) = plan.in_size;
            let white = DynamicImage::ImageLuma8(image::GrayImage::from_pixel(w, h, image::Luma([255])));
            let (out, _) = engine.correct(&white, plan).map_err(Cause::Library)?;
            let blank = out.as_bytes().iter().enumerate().filter(|&(_, &v)| v < 128).map(|(i, _)| i).collect();
            let black = match (k, deep) {
                (0, false) => 16,
                (0, true) => 64,
                (_, false) => 128,
                (_, true) => 512,
            };
            Ok((blank, black))
        })
        .collect()
}

/// Append a corrected picture's samples to a frame for the encoder, in the pipe's layout (16-bit
/// little-endian for a deep source), its pixels without a source set to `blank`'s value.
fn put_samples(bytes: &mut Vec<u8>, out: DynamicImage, deep: bool, blank: Option<&(Vec<usize>, u16)>) {
    match out {
        DynamicImage::ImageLuma16(b) => {
            let mut v = b.into_raw();
            if let Some((at, black)) = blank {
                at.iter().for_each(|&i| v[i] = *black);
            }
            bytes.extend(v.iter().flat_map(|s| s.to_le_bytes()));
        }
        DynamicImage::ImageLuma8(b) => {
            let mut v = b.into_raw();
            if let Some((at, black)) = blank {
                at.iter().for_each(|&i| v[i] = *black as u8);
            }
            bytes.extend_from_slice(&v);
        }
        DynamicImage::ImageRgb16(b) => bytes.extend(b.as_raw().iter().flat_map(|v| v.to_le_bytes())),
        other if deep => bytes.extend(other.to_rgb16().as_raw().iter().flat_map(|v| v.to_le_bytes())),
        DynamicImage::ImageRgb8(b) => bytes.extend_from_slice(b.as_raw()),
        other => bytes.extend_from_slice(other.to_rgb8().as_raw()),
    }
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
