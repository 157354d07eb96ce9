//! The batch edge cases a hostile user finds (issue 11): names that collide across shards, kills
//! between renames, outputs over inputs, models that would allocate without bound, closed pipes,
//! symlink loops, FIFOs, odd file names, signals, huge files, long batches. Each test runs the
//! command line as a process.

use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use image::DynamicImage;

use crate::common::{gpu, photo, run, run_for, tree, BIN};

fn tempdir() -> tempfile::TempDir {
    tempfile::Builder::new().prefix("straighten-hostile-").tempdir().unwrap()
}

/// A process id that is not running (a child that has exited).
fn dead_pid() -> u32 {
    let mut c = Command::new("true").spawn().unwrap();
    let pid = c.id();
    c.wait().unwrap();
    pid
}

#[test]
fn output_names_do_not_depend_on_the_shard() {
    if gpu().is_none() {
        return;
    }
    let d = tempdir();
    let p = d.path();
    for dir in ["d1", "d2", "m"] {
        std::fs::create_dir(p.join(dir)).unwrap();
    }
    photo(1).save(p.join("d1/a.png")).unwrap();
    photo(2).save(p.join("d2/a.png")).unwrap();
    for k in ["1/2", "2/2"] {
        let r = run(p, &["correct", "d1/a.png", "d2/a.png", "-o", "o", "--skip-existing", "--shard", k]);
        assert_eq!(r.code, Some(0), "{k}: {}", r.stderr);
        assert!(r.stderr.contains("1 corrected, 0 failed"), "{k}: {}", r.stderr);
    }
    assert_eq!(tree(&p.join("o")), ["a-2.json", "a-2_corrected.png", "a.json", "a_corrected.png"]);
    // a.png and a.jpg in one folder, in two shards: each has its own model file.
    photo(3).save(p.join("m/a.png")).unwrap();
    DynamicImage::ImageRgb8(photo(4).to_rgb8()).save(p.join("m/a.jpg")).unwrap();
    for k in ["1/2", "2/2"] {
        let r = run(p, &["correct", "m", "--shard", k]);
        assert_eq!(r.code, Some(0), "{k}: {}", r.stderr);
    }
    assert_eq!(tree(&p.join("m")), ["a-2.json", "a-2_corrected.png", "a.jpg", "a.json", "a.png", "a_corrected.jpg"]);
}

#[test]
fn an_input_is_done_only_when_all_its_outputs_exist() {
    if gpu().is_none() {
        return;
    }
    let d = tempdir();
    let p = d.path();
    photo(5).save(p.join("img01.png")).unwrap();
    let r = run(p, &["correct", "img01.png", "-o", "o"]);
    assert_eq!(r.code, Some(0), "{}", r.stderr);
    let first = std::fs::read(p.join("o/img01_corrected.png")).unwrap();
    // A kill between the renames: the image is there, its model file (written last) is not, and
    // the temporary files of the killed run are left.
    std::fs::remove_file(p.join("o/img01.json")).unwrap();
    let stale = p.join(format!("o/.straighten-{}-abc123.tmp", dead_pid()));
    std::fs::write(&stale, b"half").unwrap();
    let r = run(p, &["correct", "img01.png", "-o", "o", "--skip-existing"]);
    assert_eq!(r.code, Some(0), "{}", r.stderr);
    assert!(r.stderr.contains("1 corrected, 0 failed"), "redone, not skipped: {}", r.stderr);
    assert_eq!(tree(&p.join("o")), ["img01.json", "img01_corrected.png"], "stale temporary removed");
    assert_eq!(std::fs::read(p.join("o/img01_corrected.png")).unwrap(), first);
}

#[test]
fn no_output_replaces_an_input_and_scans_skip_our_outputs() {
    if gpu().is_none() {
        return;
    }
    let d = tempdir();
    let p = d.path();
    photo(6).save(p.join("a.png")).unwrap();
    photo(7).save(p.join("a_corrected.png")).unwrap();
    let before = std::fs::read(p.join("a_corrected.png")).unwrap();
    let r = run(p, &["correct", "a.png", "a_corrected.png", "--force"]);
    assert_eq!(std::fs::read(p.join("a_corrected.png")).unwrap(), before, "the input a_corrected.png is intact: {}", r.stderr);
    assert!(r.stderr.contains("a.png: refusing to overwrite the input"), "{}", r.stderr);
    // In place, twice: the second scan does not take the first run's outputs as inputs.
    let f = tempdir();
    let q = f.path().join("photos");
    std::fs::create_dir(&q).unwrap();
    photo(8).save(q.join("b.png")).unwrap();
    for _ in 0..2 {
        let r = run(f.path(), &["correct", "photos", "--skip-existing", "--diagnostics", "--export", "stmap"]);
        assert_eq!(r.code, Some(0), "{}", r.stderr);
    }
    let names = tree(&q);
    assert!(!names.iter().any(|n| n.contains("_corrected_") || n.contains("_edges_") || n.contains("_stmap_undistort_")), "{names:?}");
}

fn extreme_model(dir: &Path) -> PathBuf {
    let m = dir.join("m.json");
    std::fs::write(&m, br#"{"type":"division","k1":-2.420484072367633e-06,"k2":0,"cx":535.5,"cy":355.5}"#).unwrap();
    m
}

#[test]
fn a_model_that_would_need_a_gigantic_table_is_refused() {
    if gpu().is_none() {
        return;
    }
    let d = tempdir();
    let p = d.path();
    extreme_model(p);
    let img = DynamicImage::ImageLuma8(image::GrayImage::from_fn(1072, 712, |x, y| image::Luma([((x / 40 + y / 40) % 2 * 200) as u8])));
    img.save(p.join("a.png")).unwrap();
    img.save(p.join("b.png")).unwrap();
    let r = run(p, &["apply", "--model", "m.json", "a.png", "b.png"]);
    assert_eq!(r.code, Some(1), "{}", r.stderr);
    assert!(r.stderr.contains("0 corrected, 2 failed"), "every image reported: {}", r.stderr);
    assert!(r.stderr.contains("a.png: ") && r.stderr.contains("too large"), "{}", r.stderr);
    // export: the size comes from the model file.
    std::fs::write(
        p.join("sized.json"),
        br#"{"width":1072,"height":712,"model":{"type":"division","k1":-2.420484072367633e-06,"k2":0,"cx":535.5,"cy":355.5}}"#,
    )
    .unwrap();
    for to in ["stmap", "opencv"] {
        let r = run(p, &["export", "sized.json", "--to", to]);
        assert_eq!(r.code, Some(1), "{to}: {}", r.stderr);
        assert!(r.stderr.contains("too large"), "{to}: {}", r.stderr);
    }
}

/// Spawn with stdout closed before anything is printed (the read end of its pipe is dropped at
/// once; the program needs a device before it prints).
fn with_closed_stdout(dir: &Path, args: &[&str]) -> (Option<i32>, String) {
    let mut child = Command::new(BIN).current_dir(dir).args(crate::common::ungated(args)).stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().unwrap();
    drop(child.stdout.take());
    let o = child.wait_with_output().unwrap();
    (o.status.code(), String::from_utf8_lossy(&o.stderr).into_owned())
}

#[test]
fn a_closed_stdout_ends_the_program_quietly() {
    if gpu().is_none() {
        return;
    }
    let d = tempdir();
    let p = d.path();
    photo(9).save(p.join("a.png")).unwrap();
    photo(10).save(p.join("b.png")).unwrap();
    let r = run(p, &["estimate", "--json", "a.png"]);
    std::fs::write(p.join("m.json"), r.stdout.trim()).unwrap();
    for args in [
        vec!["estimate", "--joint", "--json", "a.png", "b.png"],
        vec!["estimate", "--json", "a.png", "b.png"],
        vec!["export", "--to", "colmap", "m.json"],
        vec!["correct", "--json", "a.png", "-o", "o"],
    ] {
        let (code, err) = with_closed_stdout(p, &args);
        assert!(!err.contains("panicked") && !err.contains("Broken pipe") && !err.contains("broken pipe"), "{args:?}: {err}");
        assert_ne!(code, Some(101), "{args:?}: {err}");
    }
    assert!(!tree(p).iter().any(|f| f.ends_with(".tmp")), "{:?}", tree(p));
}

#[test]
fn directory_links_are_not_followed_and_no_file_is_done_twice() {
    if gpu().is_none() {
        return;
    }
    let d = tempdir();
    let p = d.path();
    std::fs::create_dir(p.join("in")).unwrap();
    photo(11).save(p.join("in/a.png")).unwrap();
    std::os::unix::fs::symlink(".", p.join("in/loop1")).unwrap();
    std::os::unix::fs::symlink("..", p.join("in/loop2")).unwrap();
    let r = run_for(p, &["estimate", "--json", "-r", "in"], Duration::from_secs(60));
    assert_eq!(r.code, Some(0), "finishes: {}", r.stderr);
    assert_eq!(r.stdout.lines().count(), 1, "{}", r.stdout);
    // The same file twice, by two names: done once.
    let r = run(p, &["estimate", "--json", "in/a.png", "in/./a.png", "in/loop1/a.png"]);
    assert_eq!(r.stdout.lines().filter(|l| !l.contains("\"skipped\"")).count(), 1, "{}", r.stdout);
    assert!(r.stderr.contains("the same file as in/a.png"), "{}", r.stderr);
}

#[test]
fn a_fifo_is_refused_not_waited_for() {
    if gpu().is_none() {
        return;
    }
    let d = tempdir();
    let p = d.path();
    photo(12).save(p.join("a.png")).unwrap();
    assert!(Command::new("mkfifo").arg(p.join("pipe.png")).status().unwrap().success());
    let r = run_for(p, &["estimate", "--json", "pipe.png", "a.png"], Duration::from_secs(60));
    assert_eq!(r.code, Some(1), "does not block: {}", r.stderr);
    assert!(r.stderr.contains("pipe.png: not a regular file"), "{}", r.stderr);
    assert_eq!(r.stdout.lines().count(), 2, "{}", r.stdout);
}

#[test]
fn a_jpeg_cut_in_its_header_is_one_line_saying_truncated() {
    if gpu().is_none() {
        return;
    }
    let d = tempdir();
    let p = d.path();
    let mut jpg = Vec::new();
    DynamicImage::ImageRgb8(photo(13).to_rgb8()).write_to(&mut std::io::Cursor::new(&mut jpg), image::ImageFormat::Jpeg).unwrap();
    let sos = jpg.windows(2).position(|w| w == [0xFF, 0xDA]).unwrap();
    let mut names = Vec::new();
    for cut in (4..sos).step_by(7) {
        let n = format!("cut{cut:04}.jpg");
        std::fs::write(p.join(&n), &jpg[..cut]).unwrap();
        names.push(n);
    }
    let mut args = vec!["estimate"];
    args.extend(names.iter().map(String::as_str));
    let r = run(p, &args);
    for n in &names {
        let lines: Vec<&str> = r.stderr.lines().filter(|l| l.contains(n.as_str())).collect();
        assert_eq!(lines.len(), 1, "{n}: {}", r.stderr);
        assert!(lines[0].contains("truncated"), "{n}: {}", lines[0]);
    }
    assert!(r.stderr.lines().all(|l| l.starts_with("straighten: ")), "every line is a message of its own: {}", r.stderr);
}

#[test]
fn every_range_and_count_is_bounded_as_a_usage_error() {
    let d = tempdir();
    photo(14).save(d.path().join("a.png")).unwrap();
    for args in [
        vec!["estimate", "a.png", "--p-max", "1e20"],
        vec!["estimate", "a.png", "--p-min", "-1e20", "--model", "polynomial"],
        vec!["estimate", "a.png", "--p-max", "1e300"],
        // The joint estimate checks its parameters as every other command (it skipped them).
        vec!["estimate", "--joint", "a.png", "a.png", "--p-max", "1e20"],
        vec!["estimate", "--joint", "a.png", "a.png", "--canny-high", "2"],
        vec!["estimate", "a.png", "--export", "colmap", "--focal", "1e300"],
        vec!["estimate", "a.png", "--shard", "1/99999999999999999999"],
    ] {
        let r = run(d.path(), &args);
        assert_eq!(r.code, Some(2), "{args:?}: {}", r.stderr);
    }
}

fn wait_for(p: &Path, f: impl Fn(&[String]) -> bool) {
    let start = Instant::now();
    while !f(&tree(p)) && start.elapsed() < Duration::from_secs(60) {
        std::thread::sleep(Duration::from_millis(5));
    }
}

#[test]
fn a_signal_cleans_up_and_prints_the_summary() {
    if gpu().is_none() {
        return;
    }
    let d = tempdir();
    let p = d.path();
    let mut args = vec!["correct".to_string(), "-o".into(), "o".into()];
    for i in 0..12 {
        photo(20 + i).save(p.join(format!("s{i:02}.png"))).unwrap();
        args.push(format!("s{i:02}.png"));
    }
    for (signal, code) in [("-INT", 130), ("-TERM", 143)] {
        let _ = std::fs::remove_dir_all(p.join("o"));
        let child = Command::new(BIN).current_dir(p).args(crate::common::ungated(&args)).stdout(Stdio::null()).stderr(Stdio::piped()).spawn().unwrap();
        wait_for(&p.join("o"), |t| t.iter().any(|f| f.ends_with(".json")));
        assert!(Command::new("kill").arg(signal).arg(child.id().to_string()).status().unwrap().success());
        let o = child.wait_with_output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(code), "{err}");
        assert!(err.contains("corrected,") && err.contains("interrupted"), "the summary: {err}");
        let files = tree(&p.join("o"));
        assert!(!files.iter().any(|f| f.ends_with(".tmp")), "{files:?}");
        // Every image is complete or absent.
        for i in 0..12 {
            let (img, json) = (format!("s{i:02}_corrected.png"), format!("s{i:02}.json"));
            assert_eq!(files.contains(&img), files.contains(&json), "{i}: {files:?}");
        }
    }
}

#[test]
fn control_characters_in_names_are_escaped() {
    if gpu().is_none() {
        return;
    }
    let d = tempdir();
    let p = d.path();
    for n in ["new\nline.png", "esc\x1b[31mred.png", "tab\there.png", "del\u{7f}c1\u{9b}.png"] {
        std::fs::write(p.join(n), b"broken").unwrap();
    }
    let r = run(p, &["estimate", "new\nline.png", "esc\x1b[31mred.png", "tab\there.png", "del\u{7f}c1\u{9b}.png", "--json"]);
    assert_eq!(r.code, Some(1));
    assert!(!r.stderr.contains('\x1b') && !r.stderr.contains('\t'), "{:?}", r.stderr);
    assert!(
        r.stderr.contains("straighten: new\\nline.png: ") && r.stderr.contains("esc\\x1b[31mred.png") && r.stderr.contains("tab\\there.png"),
        "{}",
        r.stderr
    );
    assert_eq!(r.stderr.lines().count(), 5, "four failures and the summary: {:?}", r.stderr);
    assert!(!r.stderr.contains('\u{7f}') && !r.stderr.contains('\u{9b}'), "{:?}", r.stderr);
    // JSON keeps the real name (escaped as JSON escapes it), and stays JSON.
    let v: Vec<serde_json::Value> = r.stdout.lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    assert_eq!(v[0]["input"], "new\nline.png");
    assert_eq!(v[3]["input"], "del\u{7f}c1\u{9b}.png");
    assert!(!r.stdout.contains('\u{9b}'), "no raw C1 control on stdout");
}

#[test]
fn a_path_with_a_colon_keeps_the_path_and_the_reason_apart() {
    let d = tempdir();
    let p = d.path();
    std::fs::create_dir_all(p.join("cd/x: y")).unwrap();
    let r = run(p, &["estimate", "--json", "cd/x: y"]);
    assert_eq!(r.code, Some(1), "{}", r.stderr);
    let v: serde_json::Value = serde_json::from_str(r.stdout.trim()).unwrap();
    assert_eq!(v["input"], "cd/x: y");
    assert!(v["reason"].as_str().unwrap().starts_with("no images found"), "{v}");
}

#[test]
fn existing_exports_say_what_to_do() {
    if gpu().is_none() {
        return;
    }
    let d = tempdir();
    let p = d.path();
    photo(15).save(p.join("a.png")).unwrap();
    let r = run(p, &["estimate", "a.png", "--json", "--export", "hugin"]);
    assert_eq!(r.code, Some(0), "{}", r.stderr);
    std::fs::write(p.join("m.json"), r.stdout.trim()).unwrap();
    for args in [vec!["estimate", "a.png", "--export", "hugin"], vec!["export", "m.json", "--to", "hugin", "-o", "."]] {
        let _ = run(p, &args);
        let r = run(p, &args);
        assert_eq!(r.code, Some(1), "{args:?}: {}", r.stderr);
        assert!(r.stderr.contains("exists (use --force to overwrite)"), "{args:?}: {}", r.stderr);
        assert!(!r.stderr.contains("invalid model") && !r.stderr.contains("--skip-existing"), "{args:?}: {}", r.stderr);
    }
}

/// Run to the end, reading the child's high-water mark of resident memory (kB) as it runs.
pub fn run_measured(dir: &Path, args: &[&str]) -> (Option<i32>, String, u64) {
    let mut child = Command::new(BIN)
        .current_dir(dir)
        .args(crate::common::ungated(args))
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut err = child.stderr.take().unwrap();
    let e = std::thread::spawn(move || {
        let mut s = Vec::new();
        let _ = err.read_to_end(&mut s);
        s
    });
    let status_file = format!("/proc/{}/status", child.id());
    let mut peak = 0;
    let status = loop {
        if let Ok(s) = std::fs::read_to_string(&status_file) {
            if let Some(kb) = s.lines().find_map(|l| l.strip_prefix("VmHWM:")).and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<u64>().ok()) {
                peak = peak.max(kb);
            }
        }
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        std::thread::sleep(Duration::from_millis(5));
    };
    (status.code(), String::from_utf8_lossy(&e.join().unwrap()).into_owned(), peak)
}

#[test]
fn a_huge_file_is_refused_without_reading_it() {
    let d = tempdir();
    let p = d.path();
    // 4 GB of nothing, and a PNG header followed by 3 GB of nothing (both sparse).
    std::fs::File::create(p.join("zeros.png")).unwrap().set_len(4 << 30).unwrap();
    let mut png = Vec::new();
    photo(16).write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png).unwrap();
    std::fs::write(p.join("big.png"), &png).unwrap();
    std::fs::OpenOptions::new().write(true).open(p.join("big.png")).unwrap().set_len(3 << 30).unwrap();
    let (code, err, peak) = run_measured(p, &["estimate", "zeros.png", "big.png"]);
    assert_eq!(code, Some(1), "{err}");
    assert!(err.contains("zeros.png: not a PNG file"), "{err}");
    assert!(err.contains("big.png: file too large"), "{err}");
    assert!(peak < 1_000_000, "read whole: {peak} kB");
}

/// `-o FILE` where FILE is a regular file: a usage error that says so (was "File exists (os
/// error 17)" per image), before any image is read; the file is left as it was.
#[test]
fn an_output_directory_that_is_a_file_is_a_usage_error() {
    let d = tempdir();
    let p = d.path();
    photo(3).save(p.join("a.png")).unwrap();
    std::fs::write(p.join("out"), b"not a directory").unwrap();
    std::fs::write(p.join("m.json"), br#"{"type":"division","k1":-1e-7,"k2":0,"cx":100,"cy":80}"#).unwrap();
    for args in [&["correct", "a.png", "-o", "out"][..], &["apply", "--model", "m.json", "a.png", "-o", "out"][..]] {
        let r = run(p, args);
        assert_eq!(r.code, Some(2), "{args:?}: {}", r.stderr);
        assert!(r.stderr.contains("-o out: exists and is not a directory"), "{args:?}: {}", r.stderr);
        assert_eq!(std::fs::read(p.join("out")).unwrap(), b"not a directory");
    }
}

/// `correct -r . -o fixed --skip-existing`, run three times in a folder: the output directory,
/// inside the scanned tree, is not scanned (it made fixed/fixed/fixed/a_corrected_corrected_corrected.png).
#[test]
fn an_output_directory_inside_the_scanned_tree_is_not_scanned() {
    if gpu().is_none() {
        return;
    }
    let d = tempdir();
    let p = d.path();
    photo(4).save(p.join("a.png")).unwrap();
    for _ in 0..3 {
        let r = run(p, &["correct", "-r", ".", "-o", "fixed", "--skip-existing"]);
        assert_eq!(r.code, Some(0), "{}", r.stderr);
    }
    let names = tree(p);
    assert!(names.iter().any(|n| n.ends_with("fixed/a_corrected.png")), "{names:?}");
    assert!(!names.iter().any(|n| n.contains("fixed/fixed") || n.contains("_corrected_corrected")), "{names:?}");
}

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
