//! Video clips through the system's ffmpeg (issue 21), as processes: clips made in the test with
//! ffmpeg from frames rendered with a known distortion, with an audio track; the joint estimate
//! against the truth, the corrected clip against `apply` on the extracted frames, what is kept
//! (frames, rate, audio and subtitle bytes; a rotated clip comes out upright), and the bad inputs (each: its message, exit status, nothing under
//! the final name). Skipped where ffmpeg is missing, except under CI (`.ci/run` installs it).

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use crate::accuracy::bench;
use crate::common::{command, gpu, output_of, run, tree, BIN};

/// Whether ffmpeg and ffprobe are there; under CI their absence is a failure.
fn have_ffmpeg() -> bool {
    let ok = ["ffmpeg", "ffprobe"].iter().all(|t| Command::new(t).arg("-version").stdout(Stdio::null()).stderr(Stdio::null()).status().is_ok_and(|s| s.success()));
    assert!(ok || std::env::var_os("CI").is_none(), "ffmpeg and ffprobe are needed under CI (apt-get install ffmpeg)");
    ok && gpu().is_some()
}

fn ffmpeg(dir: &Path, args: &[&str]) {
    let out = Command::new("ffmpeg").current_dir(dir).args(["-v", "error", "-nostdin", "-y"]).args(args).output().unwrap();
    assert!(out.status.success(), "ffmpeg {args:?}: {}", String::from_utf8_lossy(&out.stderr));
}

fn ffprobe(dir: &Path, file: &str, entries: &str) -> String {
    let out = Command::new("ffprobe").current_dir(dir).args(["-v", "error", "-count_frames", "-show_entries", entries, "-of", "csv=p=0", file]).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    String::from_utf8_lossy(&out.stdout).trim().to_string()
}

/// The MD5 of a clip's audio packets, as stored.
fn audio_md5(dir: &Path, file: &str) -> String {
    let out = Command::new("ffmpeg").current_dir(dir).args(["-v", "error", "-i", file, "-map", "0:a", "-c", "copy", "-f", "md5", "-"]).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    String::from_utf8_lossy(&out.stdout).trim().to_string()
}

/// A scene of the accuracy benchmark as `n` frames of a 10 frames/s clip with a 440 Hz tone.
fn clip_of(dir: &Path, scene: &str, n: usize, name: &str) -> bench::Rendered {
    let spec = bench::catalogue::all().into_iter().find(|s| s.name == scene).unwrap();
    let r = bench::render(&spec);
    for i in 0..n {
        r.image.save(dir.join(format!("frame{i:03}.png"))).unwrap();
    }
    ffmpeg(
        dir,
        &[
            "-framerate", "10", "-i", "frame%03d.png", "-f", "lavfi", "-i", "sine=frequency=440:sample_rate=48000", "-shortest", "-c:v", "libx264", "-crf", "10",
            "-pix_fmt", "yuv420p", "-c:a", "aac", name,
        ],
    );
    for i in 0..n {
        std::fs::remove_file(dir.join(format!("frame{i:03}.png"))).unwrap();
    }
    r
}

#[test]
fn a_clip_is_estimated_and_corrected_frame_by_frame_with_its_audio_kept() {
    if !have_ffmpeg() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let truth = clip_of(d, "checker-div-mild-640", 12, "clip.mp4");

    // The joint estimate of frames sampled across the clip, against the truth.
    let r = run(d, &["estimate", "clip.mp4", "--json", "--sample-frames", "6"]);
    assert_eq!(r.code, Some(0), "{}", r.stderr);
    let v: serde_json::Value = serde_json::from_str(r.stdout.trim()).unwrap();
    assert_eq!(v["frames"].as_array().map(Vec::len), Some(6), "{v}");
    assert_eq!(v["frame_count"], 12);
    let model: straighten::DistortionModel = serde_json::from_value(v["model"].clone()).unwrap();
    let score = bench::score::score(&truth.built.scene.lines(), &truth.truth, &model);
    // The benchmark's figure for this scene as a still: field RMS 0.15 px (docs/accuracy.md).
    assert!(score.field_rms < 0.6 && !score.grotesque(truth.truth.diagonal()), "field RMS {} px", score.field_rms);

    // Corrected: the same frames, rate and audio bytes; written with its model.
    let r = run(d, &["correct", "clip.mp4", "-o", "out", "--sample-frames", "6"]);
    assert_eq!(r.code, Some(0), "{}", r.stderr);
    assert_eq!(tree(&d.join("out")), ["clip.json", "clip_corrected.mp4"]);
    assert_eq!(ffprobe(d, "out/clip_corrected.mp4", "stream=codec_type,r_frame_rate,nb_read_frames"), ffprobe(d, "clip.mp4", "stream=codec_type,r_frame_rate,nb_read_frames"));
    assert_eq!(audio_md5(d, "out/clip_corrected.mp4"), audio_md5(d, "clip.mp4"));
    // Every frame's timestamp.
    let stamps = |f: &str| {
        let out = Command::new("ffprobe").current_dir(d).args(["-v", "error", "-select_streams", "v:0", "-show_entries", "frame=pts_time", "-of", "csv=p=0", f]).output().unwrap();
        // One line a frame (a frame with side data also prints an empty line and a comma).
        String::from_utf8_lossy(&out.stdout).lines().map(|l| l.trim().trim_end_matches(',').to_string()).filter(|l| !l.is_empty()).collect::<Vec<_>>()
    };
    assert_eq!(stamps("out/clip_corrected.mp4"), stamps("clip.mp4"));
    assert_eq!(stamps("clip.mp4").len(), 12);

    // Its frames are `apply` on the extracted frames, encoded with the same settings.
    std::fs::create_dir(d.join("src")).unwrap();
    ffmpeg(d, &["-i", "clip.mp4", "src/f%03d.png"]);
    let r = run(d, &["apply", "--model", "out/clip.json", "src", "-o", "ref", "-q"]);
    assert_eq!(r.code, Some(0), "{}", r.stderr);
    ffmpeg(d, &["-framerate", "10", "-i", "ref/f%03d_corrected.png", "-c:v", "libx264", "-crf", "18", "-preset", "medium", "-pix_fmt", "yuv420p", "ref.mp4"]);
    let out = Command::new("ffmpeg").current_dir(d).args(["-v", "info", "-i", "out/clip_corrected.mp4", "-i", "ref.mp4", "-lavfi", "psnr", "-f", "null", "-"]).output().unwrap();
    let log = String::from_utf8_lossy(&out.stderr);
    let psnr: f64 = log.split("average:").nth(1).and_then(|s| s.split_whitespace().next()).and_then(|s| s.parse().ok()).unwrap_or_else(|| if log.contains("average:inf") { f64::INFINITY } else { panic!("{log}") });
    assert!(psnr >= 45.0, "PSNR {psnr} dB\n{log}");

    // A folder may mix clips and images: each gets its outputs, one summary status.
    std::fs::create_dir(d.join("mixed")).unwrap();
    std::fs::rename(d.join("clip.mp4"), d.join("mixed/clip.mp4")).unwrap();
    truth.image.save(d.join("mixed/still.png")).unwrap();
    let r = run(d, &["correct", "mixed", "-o", "mixed-out", "--sample-frames", "3"]);
    assert_eq!(r.code, Some(0), "{}", r.stderr);
    assert_eq!(tree(&d.join("mixed-out")), ["clip.json", "clip_corrected.mp4", "still.json", "still_corrected.png"]);
}

#[test]
fn bad_clips_are_refused_with_their_reason_and_nothing_written() {
    if !have_ffmpeg() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    std::fs::write(d.join("text.mp4"), "not a video\n").unwrap();
    // Variable frame rate: the second half of the frames twice as long.
    ffmpeg(d, &["-f", "lavfi", "-i", "testsrc2=size=320x240:rate=10", "-t", "2", "-vf", "setpts='if(lt(N,10),N,2*N-10)/10/TB'", "-fps_mode", "vfr", "-c:v", "libx264", "-pix_fmt", "yuv420p", "vfr.mkv"]);
    // Cut in the middle of its frames (the index first, so that it still opens).
    clip_of(d, "checker-div-mild-640", 10, "whole.mp4");
    ffmpeg(d, &["-i", "whole.mp4", "-c", "copy", "-movflags", "+faststart", "fast.mp4"]);
    let bytes = std::fs::read(d.join("fast.mp4")).unwrap();
    std::fs::write(d.join("cut.mp4"), &bytes[..bytes.len() * 2 / 3]).unwrap();
    // A clip whose frames the gate refuses: curved decoys among a few true lines.
    clip_of(d, "sparse-div-strong-640", 4, "sparse.mp4");
    // Sound only: no video stream, no frame.
    ffmpeg(d, &["-f", "lavfi", "-i", "sine", "-t", "1", "-c:a", "aac", "sound.mp4"]);
    let cases: [(&str, &str); 5] = [
        ("text.mp4", "not a video ffmpeg can read"),
        ("vfr.mkv", "variable frame rate"),
        ("cut.mp4", "ffmpeg failed decoding"),
        ("sparse.mp4", "unreliable estimate: field uncertainty"),
        ("sound.mp4", "not a video: no video stream"),
    ];
    for (clip, reason) in cases {
        // The gate on: `run` would turn it off.
        let mut cmd = Command::new(BIN);
        cmd.current_dir(d).args(["correct", clip, "-o", "out", "--json", "--sample-frames", "4"]);
        let r = output_of(cmd, Duration::from_secs(300));
        assert_eq!(r.code, Some(1), "{clip}: {}", r.stderr);
        let v: serde_json::Value = serde_json::from_str(r.stdout.trim()).unwrap_or_else(|e| panic!("{clip}: {e}: {}", r.stdout));
        assert!(v["failed"] == true && v["reason"].as_str().unwrap_or("").contains(reason), "{clip}: {v}");
        assert!(r.stderr.contains(&format!("{clip}: ")), "{clip}: {}", r.stderr);
        assert!(tree(&d.join("out")).is_empty(), "{clip}: {:?}", tree(&d.join("out")));
    }
    // No ffmpeg on the PATH: the package is named.
    let mut cmd = command(d, &["estimate", "whole.mp4"]);
    cmd.env("PATH", d.join("nowhere"));
    let r = output_of(cmd, Duration::from_secs(60));
    assert_eq!(r.code, Some(1));
    assert!(r.stderr.contains("apt-get install ffmpeg"), "{}", r.stderr);
}

#[test]
fn a_clip_stopped_mid_way_leaves_nothing() {
    if !have_ffmpeg() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    clip_of(d, "checker-div-mild-640", 300, "long.mp4");
    let out = d.join("out");
    for (signal, code) in [("-TERM", 143), ("-INT", 130)] {
        let mut child = command(d, &["correct", "long.mp4", "-o", "out", "--sample-frames", "2"]).stdout(Stdio::null()).stderr(Stdio::null()).spawn().unwrap();
        // Once the corrected clip is being written (its temporary file exists).
        let start = Instant::now();
        while !tree(&out).iter().any(|f| f.ends_with(".tmp")) {
            assert!(start.elapsed() < Duration::from_secs(120), "no temporary file: {:?}", tree(&out));
            assert!(child.try_wait().unwrap().is_none(), "finished before the signal");
            std::thread::sleep(Duration::from_millis(20));
        }
        std::thread::sleep(Duration::from_millis(300));
        assert!(Command::new("kill").arg(signal).arg(child.id().to_string()).status().unwrap().success());
        let status = child.wait().unwrap();
        assert_eq!(status.code(), Some(code));
        assert!(tree(&out).is_empty(), "{:?}", tree(&out));
    }
}

#[test]
fn an_odd_sized_clip_is_padded_to_even_sides_for_4_2_0() {
    if !have_ffmpeg() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    // 321x241 frames (4:4:4 holds odd sides), corrected with a mild model of that size.
    ffmpeg(d, &["-f", "lavfi", "-i", "testsrc2=size=400x300:rate=10", "-t", "1", "-vf", "format=yuv444p,crop=321:241:0:0", "-c:v", "libx264", "-pix_fmt", "yuv444p", "odd.mkv"]);
    assert_eq!(ffprobe(d, "odd.mkv", "stream=width,height"), "321,241");
    let model = serde_json::json!({"input": "odd.mkv", "width": 321, "height": 241, "model": {"type": "division", "k1": -1e-6, "k2": 0.0, "cx": 160.0, "cy": 120.0}});
    std::fs::write(d.join("m.json"), model.to_string()).unwrap();
    let r = run(d, &["apply", "--model", "m.json", "odd.mkv", "-o", "out"]);
    assert_eq!(r.code, Some(0), "{}", r.stderr);
    assert_eq!(ffprobe(d, "out/odd_corrected.mkv", "stream=width,height,pix_fmt,nb_read_frames"), "322,242,yuv420p,10");
}

/// The PSNR of each plane (Y, U, V) of clip `a` against clip `b`, as ffmpeg's filter gives it.
fn plane_psnr(dir: &Path, a: &str, b: &str) -> [f64; 3] {
    let out = Command::new("ffmpeg").current_dir(dir).args(["-v", "info", "-i", a, "-i", b, "-lavfi", "psnr", "-f", "null", "-"]).output().unwrap();
    let log = String::from_utf8_lossy(&out.stderr);
    let line = log.lines().find(|l| l.contains("PSNR y:")).unwrap_or_else(|| panic!("{log}")).to_string();
    let db = |plane: &str| -> f64 {
        let v = line.split(plane).nth(1).and_then(|s| s.split_whitespace().next()).unwrap_or_else(|| panic!("{line}"));
        if v == "inf" { f64::INFINITY } else { v.parse().unwrap_or_else(|_| panic!("{line}")) }
    };
    [db("y:"), db("u:"), db("v:")]
}

/// A colour clip with even sides is corrected in its own 4:2:0 planes (the luma with the plan, the
/// chroma with its half-size twin, no colour conversion), at 8 bits and at 10 (kept 10-bit):
/// under the identity model every plane comes back as it was (through RGB, the chroma lost 7 dB
/// here: 42 dB against 49); under a strong model the same pictures as `apply` on its frames
/// through RGB, every plane; and the pixels without a source are black (Y 16, U = V 128 at 8
/// bits; 64 and 512 at 10), not green.
#[test]
fn a_colour_clip_is_corrected_in_its_own_planes_at_8_and_10_bits() {
    if !have_ffmpeg() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let model = |k1: f64, cx: f64, cy: f64, w: u32, h: u32| serde_json::json!({"width": w, "height": h, "model": {"type": "division", "k1": k1, "k2": 0.0, "cx": cx, "cy": cy}}).to_string();
    std::fs::write(d.join("identity.json"), model(0.0, 159.5, 119.5, 320, 240)).unwrap();
    std::fs::write(d.join("strong.json"), model(-1.3e-5, 156.0, 104.0, 320, 212)).unwrap();
    let example = concat!(env!("CARGO_MANIFEST_DIR"), "/examples/building.png");
    for (fmt, png, black) in [("yuv420p", "rgb24", [16u16, 128, 128]), ("yuv420p10le", "rgb48be", [64, 512, 512])] {
        // Identity on a test pattern of saturated colours.
        let pattern = format!("pattern-{fmt}.mp4");
        ffmpeg(d, &["-f", "lavfi", "-i", "testsrc2=size=320x240:rate=10", "-t", "1", "-c:v", "libx264", "-crf", "10", "-pix_fmt", fmt, &pattern]);
        let r = run(d, &["apply", "--model", "identity.json", "--framing", "same", &pattern, "-o", "out", "-q"]);
        assert_eq!(r.code, Some(0), "{}", r.stderr);
        let same = format!("out/pattern-{fmt}_corrected.mp4");
        assert_eq!(ffprobe(d, &same, "stream=width,height,pix_fmt,nb_read_frames"), format!("320,240,{fmt},10"));
        let db = plane_psnr(d, &same, &pattern);
        assert!(db.iter().all(|&v| v >= 45.0), "{fmt}: identity gives {db:?} dB (Y, U, V)");

        // A strong model on a photograph, against the frames through RGB PNGs and `apply`.
        let clip = format!("photo-{fmt}.mp4");
        ffmpeg(d, &["-loop", "1", "-i", example, "-vf", "scale=320:212", "-t", "1", "-r", "10", "-c:v", "libx264", "-crf", "10", "-pix_fmt", fmt, &clip]);
        let r = run(d, &["apply", "--model", "strong.json", "--framing", "fit", &clip, "-o", "out", "-q"]);
        assert_eq!(r.code, Some(0), "{}", r.stderr);
        let corrected = format!("out/photo-{fmt}_corrected.mp4");
        let (src, refs) = (format!("src-{fmt}"), format!("ref-{fmt}"));
        std::fs::create_dir(d.join(&src)).unwrap();
        ffmpeg(d, &["-i", &clip, "-pix_fmt", png, &format!("{src}/f%03d.png")]);
        let r = run(d, &["apply", "--model", "strong.json", "--framing", "fit", &src, "-o", &refs, "-q"]);
        assert_eq!(r.code, Some(0), "{}", r.stderr);
        let reference = format!("photo-{fmt}-ref.mp4");
        ffmpeg(d, &["-framerate", "10", "-i", &format!("{refs}/f%03d_corrected.png"), "-c:v", "libx264", "-crf", "18", "-pix_fmt", fmt, &reference]);
        let db = plane_psnr(d, &corrected, &reference);
        assert!(db.iter().all(|&v| v >= 40.0), "{fmt}: against the RGB path {db:?} dB (Y, U, V)");
        // The top-left pixel has no source under `fit`: black in every plane.
        let raw = Command::new("ffmpeg").current_dir(d).args(["-v", "error", "-i", &corrected, "-frames:v", "1", "-f", "rawvideo", "-pix_fmt", fmt, "-"]).output().unwrap();
        let sample = |i: usize| if fmt == "yuv420p" { u16::from(raw.stdout[i]) } else { u16::from_le_bytes([raw.stdout[2 * i], raw.stdout[2 * i + 1]]) };
        let (luma, chroma) = (320 * 212, 160 * 106);
        let got = [sample(0), sample(luma), sample(luma + chroma)];
        for (g, b) in got.iter().zip(black) {
            assert!(g.abs_diff(b) <= 2, "{fmt}: the corner is {got:?}, not black {black:?}");
        }
    }
}

/// The MD5 of the packets of the streams `map` selects (as `0:s`), as stored.
fn packets_md5(dir: &Path, file: &str, map: &str) -> String {
    let out = Command::new("ffmpeg").current_dir(dir).args(["-v", "error", "-nostdin", "-i", file, "-map", map, "-c", "copy", "-f", "md5", "-"]).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    String::from_utf8_lossy(&out.stdout).trim().to_string()
}

/// A clip filmed on its side (a rotation flag of 90°) with a subtitle track: the rotation is
/// applied on decoding, as ffmpeg does by default, so the estimate is of the upright frames
/// (its JSON 480×640), the corrected clip is upright with no rotation flag (a player would
/// otherwise turn it twice), its first frame is `apply` on ffmpeg's upright first frame (and not
/// that frame turned the other way), and the subtitle packets are copied bit for bit.
#[test]
fn a_rotated_clip_comes_out_upright_with_its_subtitles_kept() {
    if !have_ffmpeg() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    clip_of(d, "checker-div-mild-640", 6, "flat.mp4");
    std::fs::write(d.join("subs.srt"), "1\n00:00:00,000 --> 00:00:00,300\nfirst\n\n2\n00:00:00,300 --> 00:00:00,600\nsecond\n").unwrap();
    ffmpeg(d, &["-i", "flat.mp4", "-i", "subs.srt", "-map", "0", "-map", "1", "-c", "copy", "-c:s", "mov_text", "-metadata:s:v:0", "rotate=90", "clip.mp4"]);
    // The premise: the flag, stored 640x480 frames, a subtitle stream.
    assert!(ffprobe(d, "clip.mp4", "stream_side_data=rotation").contains("90"));
    assert!(ffprobe(d, "clip.mp4", "stream=codec_type,width,height").starts_with("video,640,480"));

    let r = run(d, &["correct", "clip.mp4", "-o", "out", "--sample-frames", "3"]);
    assert_eq!(r.code, Some(0), "{}", r.stderr);
    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(d.join("out/clip.json")).unwrap()).unwrap();
    assert_eq!((v["width"].as_u64(), v["height"].as_u64()), (Some(480), Some(640)), "{v}");
    let streams = ffprobe(d, "out/clip_corrected.mp4", "stream=codec_type,width,height,nb_read_frames");
    assert!(streams.starts_with("video,480,640,6") && streams.contains("subtitle"), "{streams}");
    let flag = ffprobe(d, "out/clip_corrected.mp4", "stream_side_data=rotation");
    assert!(!flag.chars().any(|c| c.is_ascii_digit()), "a rotation flag is left: {flag:?}");
    assert_eq!(packets_md5(d, "out/clip_corrected.mp4", "0:s"), packets_md5(d, "clip.mp4", "0:s"));

    ffmpeg(d, &["-i", "clip.mp4", "-frames:v", "1", "up.png"]);
    let r = run(d, &["apply", "--model", "out/clip.json", "up.png", "-o", "ref", "-q"]);
    assert_eq!(r.code, Some(0), "{}", r.stderr);
    ffmpeg(d, &["-i", "out/clip_corrected.mp4", "-frames:v", "1", "got.png"]);
    ffmpeg(d, &["-i", "ref/up_corrected.png", "-vf", "hflip,vflip", "turned.png"]);
    let psnr = |a: &str, b: &str| {
        let (a, b) = (image::open(d.join(a)).unwrap().to_rgb8(), image::open(d.join(b)).unwrap().to_rgb8());
        assert_eq!(a.dimensions(), b.dimensions());
        let mse = a.as_raw().iter().zip(b.as_raw()).map(|(&x, &y)| (f64::from(x) - f64::from(y)).powi(2)).sum::<f64>() / a.as_raw().len() as f64;
        10.0 * (255.0f64 * 255.0 / mse).log10()
    };
    let (y, turned) = (psnr("got.png", "ref/up_corrected.png"), psnr("got.png", "turned.png"));
    assert!(y >= 35.0 && turned < 0.6 * y, "PSNR against apply {y} dB, against it turned {turned} dB");
}
