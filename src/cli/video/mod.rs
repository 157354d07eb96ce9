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

use std::io::{Read, Write};
use std::path::Path;
use std::process::{Command, Stdio};
use std::sync::mpsc::sync_channel;

use image::DynamicImage;

use straighten::summary::{ModelFile, ModelSummary};
use straighten::{CorrectParams, DistortionModel, EstimateParams, RemapPlan, Uncertainty};

mod ffmpeg;

use ffmpeg::{check_status, file_arg, muxer, probe, tool, Decoder, Layout};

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
pub(super) type ClipResult<T> = Result<T, Cause>;

pub(super) fn video_error(reason: impl Into<String>) -> Cause {
    Cause::Video { reason: reason.into() }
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
    use super::ffmpeg::fraction;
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
