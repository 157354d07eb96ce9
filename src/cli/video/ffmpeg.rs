//! The ffmpeg side of video: finding the system's `ffmpeg` and `ffprobe`, a clip's facts
//! (`probe`: size, frame count, a constant rate), the decoder process and the thread reading its
//! raw frames, the frames' layout on the pipes (RGB or the 4:2:0 planes), the muxer of an output.

use std::ffi::OsString;
use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdout, Command, ExitStatus, Stdio};
use std::sync::mpsc::{sync_channel, Receiver};

use image::{DynamicImage, ImageBuffer};

use super::{video_error, ClipResult};
use crate::cli::error::Cause;

/// `name` on the PATH, or an error that names the package.
pub(super) fn tool(name: &str) -> ClipResult<PathBuf> {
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
pub(super) fn file_arg(path: &Path) -> OsString {
    let mut s = OsString::from("file:");
    s.push(path.as_os_str());
    s
}

/// The facts of a clip's first video stream.
#[derive(Clone, Debug, PartialEq)]
pub(super) struct Probe {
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

pub(super) fn fraction(s: &str) -> Option<(u64, u64)> {
    let (a, b) = s.split_once('/')?;
    let (a, b) = (a.trim().parse().ok()?, b.trim().parse().ok()?);
    (a > 0 && b > 0).then_some((a, b))
}

/// ffprobe's reading of `path`.
pub(super) fn probe(path: &Path) -> ClipResult<Probe> {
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
pub(super) fn evenly_spaced(path: &Path, rate: f64) -> ClipResult<bool> {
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

/// How raw frames are laid out on the pipes: interleaved RGB, or the Y, U and V planes of 4:2:0
/// (U and V at half the width and height), 8 bits a sample or 16 (little-endian) for a deeper
/// source (10 significant bits in the planes).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) struct Layout {
    pub width: u32,
    pub height: u32,
    pub deep: bool,
    pub planar: bool,
}

impl Layout {
    /// ffmpeg's name of the pixel format.
    pub(super) fn pix_fmt(self) -> &'static str {
        match (self.planar, self.deep) {
            (false, false) => "rgb24",
            (false, true) => "rgb48le",
            (true, false) => "yuv420p",
            (true, true) => "yuv420p10le",
        }
    }

    /// Samples of the planes (one plane for RGB, three for 4:2:0), as (width, height, channels).
    pub(super) fn planes(self) -> Vec<(u32, u32, u32)> {
        let (w, h) = (self.width, self.height);
        if self.planar {
            vec![(w, h, 1), (w / 2, h / 2, 1), (w / 2, h / 2, 1)]
        } else {
            vec![(w, h, 3)]
        }
    }

    /// Bytes of one frame.
    pub(super) fn frame_bytes(self) -> usize {
        let samples: usize = self.planes().iter().map(|&(w, h, c)| w as usize * h as usize * c as usize).sum();
        samples * if self.deep { 2 } else { 1 }
    }

    /// A frame's bytes as pictures: the RGB picture, or the Y, U and V planes as grey ones.
    pub(super) fn pictures(self, buf: Vec<u8>) -> std::io::Result<Vec<DynamicImage>> {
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
pub(super) struct Decoder {
    child: Child,
    layout: Layout,
    pub frames: Receiver<std::io::Result<Vec<u8>>>,
    reader: std::thread::JoinHandle<()>,
}

impl Decoder {
    /// Decode `path` (only the frames `select` lists, when given), upright, to RGB.
    pub(super) fn start(path: &Path, p: &Probe, select: Option<&[u64]>) -> ClipResult<Decoder> {
        Self::start_as(path, Layout { width: p.width, height: p.height, deep: p.deep, planar: false }, select)
    }

    /// Decode `path` (only the frames `select` lists, when given), upright, in `layout`.
    pub(super) fn start_as(path: &Path, layout: Layout, select: Option<&[u64]>) -> ClipResult<Decoder> {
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
    pub(super) fn pictures(&self) -> impl Iterator<Item = std::io::Result<Vec<DynamicImage>>> + '_ {
        self.frames.iter().map(|f| f.and_then(|b| self.layout.pictures(b)))
    }

    /// Stop it now.
    pub(super) fn kill(mut self) {
        let _ = self.child.kill();
        drop(self.frames);
        let _ = self.child.wait();
        let _ = self.reader.join();
    }

    /// Wait for it to end; its error message if it failed.
    pub(super) fn finish(mut self) -> ClipResult<()> {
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

pub(super) fn check_status(what: &str, status: ExitStatus, stderr: &str) -> ClipResult<()> {
    if status.success() {
        Ok(())
    } else {
        let msg = stderr.lines().filter(|l| !l.trim().is_empty()).last().unwrap_or("").trim().to_string();
        Err(video_error(format!("ffmpeg failed {what} ({status}): {msg}")))
    }
}

/// Read whole frames of `bytes` bytes from `r` and hand each to `emit` (which returns false to
/// stop); a short last frame is an error (a truncated stream).
pub(super) fn read_frames(mut r: ChildStdout, bytes: usize, mut emit: impl FnMut(std::io::Result<Vec<u8>>) -> bool) {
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

/// ffmpeg's muxer for a file extension (the temporary file's own name says nothing).
pub(super) fn muxer(ext: &str) -> &'static str {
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
