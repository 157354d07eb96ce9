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

pub(crate) fn tempdir() -> tempfile::TempDir {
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
