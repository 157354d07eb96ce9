//! The hostile user's second round (issue 20) through the CLI, each test as a process: data of
//! fewer bits than their format, impossible model sizes, a file size limit, interrupted exports,
//! signals while the list of inputs is read, pipes closed early, temporary files of writers in
//! other PID namespaces, names that are not UTF-8.

use std::io::Read;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use image::DynamicImage;

use crate::common::{gpu, photo, run, tree, BIN};
use crate::hostile::tempdir;

/// A 16-bit PNG holding 12-bit data (0–4095, as raw converters write) is estimated like the same
/// picture at full 16-bit range (was "no edges found": the edge thresholds' floors, in grey
/// levels, assumed the full range).
#[test]
fn twelve_bit_data_in_a_sixteen_bit_png_are_estimated() {
    if gpu().is_none() {
        return;
    }
    let d = tempdir();
    let p = d.path();
    let grey = photo(5).to_luma8();
    let at = |bits: u32| -> DynamicImage {
        let max = f64::from((1u32 << bits) - 1);
        DynamicImage::ImageLuma16(image::ImageBuffer::from_fn(grey.width(), grey.height(), |x, y| {
            image::Luma([(f64::from(grey.get_pixel(x, y)[0]) / 255.0 * max).round() as u16])
        }))
    };
    at(12).save(p.join("twelve.png")).unwrap();
    at(16).save(p.join("sixteen.png")).unwrap();
    let r = run(p, &["estimate", "--json", "twelve.png", "sixteen.png"]);
    assert_eq!(r.code, Some(0), "{}", r.stderr);
    let lines: Vec<serde_json::Value> = r.stdout.lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    let (a, b) = (&lines[0], &lines[1]);
    assert!(a["lines"].as_u64().unwrap_or(0) >= 10, "{a}");
    assert!((a["model"]["k1"].as_f64().unwrap() / b["model"]["k1"].as_f64().unwrap() - 1.0).abs() < 0.05, "{a} against {b}");
}

/// A model file whose recorded size is not one (`"width": 0`, −5, 1.5, 2³⁷): `apply` and
/// `export` refuse it naming the key, exit 2, nothing written (export wrote `image_width: 0`
/// with exit 0; apply dropped the size check silently).
#[test]
fn a_model_file_with_an_impossible_size_is_refused() {
    let d = tempdir();
    let p = d.path();
    photo(6).save(p.join("a.png")).unwrap();
    for w in ["0", "-5", "1.5", "137438953472"] {
        let m = format!(r#"{{"width":{w},"height":240,"model":{{"type":"division","k1":-1e-7,"k2":0,"cx":160,"cy":120}}}}"#);
        std::fs::write(p.join("m.json"), m).unwrap();
        for args in [&["apply", "--model", "m.json", "a.png", "-o", "out"][..], &["export", "m.json", "--to", "opencv", "-o", "out"][..]] {
            let r = run(p, args);
            assert_eq!(r.code, Some(2), "{args:?} width {w}: {}", r.stderr);
            assert!(r.stderr.contains(&format!("width {w}")), "{args:?}: {}", r.stderr);
            assert!(!p.join("out").exists() || tree(&p.join("out")).is_empty(), "{:?}", tree(&p.join("out")));
        }
    }
}

/// Under a file size limit (`ulimit -f 100`: 100 KiB) a corrected image that does not fit is a
/// write error naming its file, exit 1, no temporary file left (was: killed by SIGXFSZ, exit
/// 153, nothing on stderr, a `.tmp` left).
#[test]
fn a_file_size_limit_is_a_write_error() {
    if gpu().is_none() {
        return;
    }
    let d = tempdir();
    let p = d.path();
    std::fs::copy(concat!(env!("CARGO_MANIFEST_DIR"), "/examples/building.png"), p.join("a.png")).unwrap();
    let script = format!("ulimit -f 100; exec '{}' correct a.png -o out --max-uncertainty inf", BIN);
    let out = Command::new("bash").arg("-c").arg(&script).current_dir(p).stdin(Stdio::null()).output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("a_corrected.png") && stderr.contains("File too large"), "{stderr}");
    assert!(tree(p).iter().all(|n| !n.ends_with(".tmp")), "{:?}", tree(p));
}

/// Issue 20, item 8: SIGINT or SIGTERM during an export ended with exit 0, and an export killed
/// with SIGKILL left its `.straighten-*.tmp`, which no later export removed. Now: 130 or 143 and
/// nothing written; the next export in the folder removes what a dead one left.
#[test]
fn an_interrupted_export_writes_nothing_and_a_killed_ones_temporaries_are_removed() {
    let d = tempdir();
    let p = d.path();
    std::fs::write(p.join("m.json"), r#"{"width":1072,"height":712,"model":{"type":"division","k1":-1.5e-6,"k2":0,"cx":536,"cy":356}}"#).unwrap();
    // Large maps take seconds to make, which leaves time for the signal.
    let big = ["export", "m.json", "--to", "stmap", "--output-size", "5000x5000", "-q"];
    let temporaries = |p: &Path| tree(p).into_iter().filter(|f| f.contains(".straighten-")).collect::<Vec<_>>();
    for (signal, code) in [("-INT", 130), ("-TERM", 143)] {
        let child = Command::new(BIN).current_dir(p).args(big).stdout(Stdio::null()).stderr(Stdio::piped()).spawn().unwrap();
        std::thread::sleep(Duration::from_millis(300));
        assert!(Command::new("kill").arg(signal).arg(child.id().to_string()).status().unwrap().success());
        let o = child.wait_with_output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(code), "{signal}: {err}");
        assert!(err.contains("interrupted ("), "{err}");
        if err.contains("nothing written") {
            assert_eq!(tree(p), ["m.json"], "{signal}: nothing but the model");
        }
        assert!(temporaries(p).is_empty(), "{:?}", tree(p));
    }
    // SIGKILL while the maps are being written: a temporary file stays behind ...
    let mut child = Command::new(BIN).current_dir(p).args(big).arg("--force").stdout(Stdio::null()).stderr(Stdio::null()).spawn().unwrap();
    let start = Instant::now();
    while temporaries(p).is_empty() && start.elapsed() < Duration::from_secs(60) {
        std::thread::sleep(Duration::from_millis(2));
    }
    child.kill().unwrap();
    let _ = child.wait();
    if temporaries(p).is_empty() {
        eprintln!("the export finished before SIGKILL: nothing to clean up this time");
        return;
    }
    // ... and the next export in the folder removes it.
    let r = run(p, &["export", "m.json", "--to", "colmap", "-q", "--force"]);
    assert_eq!(r.code, Some(0), "{}", r.stderr);
    assert!(temporaries(p).is_empty(), "{:?}", tree(p));
}

/// Issue 20, items 10 and 13: while `--files-from -` waited for its list, SIGTERM was swallowed
/// (the process ended later with "no input images given", exit 2) and SIGINT had to be sent
/// twice; a list holding a name that is not UTF-8 failed whole; `/dev/zero` as a list aborted.
#[test]
fn reading_the_list_of_inputs_stops_on_a_signal_and_takes_any_name() {
    for (signal, code) in [("-TERM", 143), ("-INT", 130)] {
        let d = tempdir();
        let mut child = Command::new(BIN).current_dir(d.path()).args(["estimate", "--files-from", "-"]).stdin(Stdio::piped()).stdout(Stdio::null()).stderr(Stdio::piped()).spawn().unwrap();
        std::thread::sleep(Duration::from_millis(300));
        assert!(Command::new("kill").arg(signal).arg(child.id().to_string()).status().unwrap().success());
        let start = Instant::now();
        let status = loop {
            if let Some(s) = child.try_wait().unwrap() {
                break Some(s);
            }
            if start.elapsed() > Duration::from_secs(10) {
                break None;
            }
            std::thread::sleep(Duration::from_millis(10));
        };
        let _ = child.kill();
        let o = child.wait_with_output().unwrap();
        assert_eq!(status.and_then(|s| s.code()), Some(code), "{signal}: {}", String::from_utf8_lossy(&o.stderr));
        assert!(String::from_utf8_lossy(&o.stderr).contains("while reading the list of inputs"));
    }
    // Names that are not UTF-8, in a list: each is its own input (here: missing, so each fails
    // on its own, exit 1, rather than the whole list being refused, exit 2).
    let d = tempdir();
    std::fs::write(d.path().join("list"), b"x\xe9.png\nx\xe8.png\n\n").unwrap();
    let r = run(d.path(), &["estimate", "--files-from", "list"]);
    assert_eq!(r.code, Some(1), "{}", r.stderr);
    assert_eq!(r.stderr.lines().filter(|l| l.contains("no such file")).count(), 2, "{}", r.stderr);
    // An endless line is refused with its number, at once.
    let r = run(d.path(), &["estimate", "--files-from", "/dev/zero"]);
    assert_eq!(r.code, Some(2), "{}", r.stderr);
    assert!(r.stderr.contains("line 1 is longer than 4096 bytes"), "{}", r.stderr);
}

/// Issue 20, item 19: `estimate -j 1` of ten images into `| head -1` still printed per-image
/// lines and the summary on stderr, where the README documents a closed pipe as quiet.
#[test]
fn a_pipe_closed_after_the_first_line_leaves_stderr_empty() {
    if gpu().is_none() {
        return;
    }
    let d = tempdir();
    let p = d.path();
    let mut args = vec!["estimate".to_string(), "-j".into(), "1".into()];
    for i in 0..10 {
        photo(40 + i).save(p.join(format!("p{i}.png"))).unwrap();
        args.push(format!("p{i}.png"));
    }
    let mut child = Command::new(BIN).current_dir(p).args(crate::common::ungated(&args)).stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().unwrap();
    let mut first = [0u8; 1];
    let mut out = child.stdout.take().unwrap();
    // Read the first byte of the first line, then go away (as `head -1` does).
    out.read_exact(&mut first).unwrap();
    drop(out);
    let o = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(141), "{err}");
    assert!(err.trim().is_empty(), "stderr after the pipe closed: {err}");
}

/// Issue 20, item 6: liveness was `kill(pid, 0)` on the local machine, so a batch in one
/// container (PID namespace) had its temporary files deleted by another resuming on the same
/// folder ("cannot write …: No such file or directory"). A writer now holds a lock on its
/// temporary file, whose name says its PID namespace; another namespace's files are judged by
/// the lock. Here the writer runs in a new PID namespace (`unshare -pf`) as PID 40000, which no
/// process has in ours.
#[test]
fn a_temporary_file_being_written_in_another_pid_namespace_is_left_alone() {
    let ok = Command::new("unshare").args(["-pf", "--mount-proc", "true"]).stderr(Stdio::null()).status().is_ok_and(|s| s.success());
    if !ok || std::path::Path::new("/proc/40000").exists() {
        assert!(std::env::var_os("CI").is_none(), "CI runs as root: unshare -pf must work and PID 40000 be free");
        eprintln!("unshare -pf not available here (or PID 40000 taken): skipped");
        return;
    }
    let d = tempdir();
    let p = d.path();
    std::fs::write(p.join("m.json"), r#"{"width":1072,"height":712,"model":{"type":"division","k1":-1.5e-6,"k2":0,"cx":536,"cy":356}}"#).unwrap();
    let script = format!("echo 39999 > /proc/sys/kernel/ns_last_pid; {BIN} export m.json --to stmap --output-size 6000x6000 -q");
    let writer = Command::new("unshare").args(["-pf", "--mount-proc", "sh", "-c", &script]).current_dir(p).stdout(Stdio::null()).stderr(Stdio::piped()).spawn().unwrap();
    let start = Instant::now();
    let theirs = |p: &Path| tree(p).into_iter().filter(|f| f.starts_with(".straighten-40000")).collect::<Vec<_>>();
    while theirs(p).is_empty() && start.elapsed() < Duration::from_secs(60) {
        std::thread::sleep(Duration::from_millis(2));
    }
    let seen = theirs(p);
    // Another run on the folder, in our namespace, while the other writes.
    let r = run(p, &["export", "m.json", "--to", "colmap", "-q", "--force"]);
    assert_eq!(r.code, Some(0), "{}", r.stderr);
    let o = writer.wait_with_output().unwrap();
    assert_eq!(o.status.code(), Some(0), "the writer in the other namespace: {}", String::from_utf8_lossy(&o.stderr));
    assert!(!seen.is_empty(), "the writer's temporary file was never seen: {:?}", tree(p));
    assert!(p.join("m_stmap_undistort.exr").is_file() && p.join("m_stmap_redistort.exr").is_file(), "{:?}", tree(p));
    assert!(tree(p).iter().all(|f| !f.ends_with(".tmp")), "{:?}", tree(p));
}

/// Issue 20, item 13: `x\xe9.png` and `x\xe8.png` both printed, and appeared in the JSON `input`,
/// as `x�.png`, and their outputs were named from that. Now each byte that is not UTF-8 is shown
/// as `\xNN`, and the outputs keep the input's bytes.
#[test]
fn names_that_are_not_utf8_stay_apart() {
    use std::os::unix::ffi::OsStrExt;
    if gpu().is_none() {
        return;
    }
    let d = tempdir();
    let p = d.path();
    let names = [&b"x\xe9.png"[..], &b"x\xe8.png"[..]];
    for (i, n) in names.iter().enumerate() {
        photo(60 + i as u64).save(p.join(std::ffi::OsStr::from_bytes(n))).unwrap();
    }
    let inputs: Vec<String> = ["x\\xe9.png", "x\\xe8.png"].iter().map(|s| s.to_string()).collect();
    let out = Command::new(BIN)
        .current_dir(p)
        .args(crate::common::ungated(&["correct", "--json", "-o", "out"]))
        .args(names.iter().map(|n| std::ffi::OsStr::from_bytes(n)))
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert_eq!(out.status.code(), Some(0), "{}", String::from_utf8_lossy(&out.stderr));
    let shown: Vec<String> = stdout.lines().map(|l| serde_json::from_str::<serde_json::Value>(l).unwrap()["input"].as_str().unwrap_or_default().to_string()).collect();
    assert_eq!(shown, inputs, "{stdout}");
    for n in names {
        let mut stem = n[..n.len() - 4].to_vec();
        stem.extend_from_slice(b"_corrected.png");
        assert!(p.join("out").join(std::ffi::OsStr::from_bytes(&stem)).is_file(), "{:?}", std::fs::read_dir(p.join("out")).unwrap().map(|e| e.unwrap().file_name()).collect::<Vec<_>>());
    }
}
