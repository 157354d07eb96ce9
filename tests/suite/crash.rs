//! Crash consistency and long batches (issue 11): a batch killed with SIGKILL at any moment and
//! resumed with `--skip-existing` ends with exactly the outputs of an uninterrupted run; a long
//! batch on the default backend holds its memory.

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::Instant;

use crate::common::{gpu, photo, run, tree, BIN};
use crate::hostile::run_measured;

fn bytes_of(dir: &Path) -> Vec<(String, Vec<u8>)> {
    tree(dir).into_iter().map(|f| (f.clone(), std::fs::read(dir.join(&f)).unwrap())).collect()
}

#[test]
fn a_batch_killed_at_any_moment_resumes_to_the_uninterrupted_outputs() {
    if gpu().is_none() {
        return;
    }
    let d = tempfile::Builder::new().prefix("straighten-crash-").tempdir().unwrap();
    let p = d.path();
    let mut args: Vec<String> = vec!["correct".into(), "--diagnostics".into(), "--export".into(), "colmap".into(), "-o".into(), "out".into()];
    for i in 0..8 {
        photo(40 + i).save(p.join(format!("c{i}.png"))).unwrap();
        args.push(format!("c{i}.png"));
    }
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    // The uninterrupted run, twice, and how long it takes: the shorter of the two (the first
    // may pay for cold caches, or share the machine with other tests, and reads the output
    // through pipes), so that the kill moments below fall inside a run rather than after it:
    // since no device is opened on a machine without a GPU, a run is short (0.4–0.6 s), and
    // the first one's time spread the moments past the end of a third of the runs.
    let start = Instant::now();
    let r = run(p, &args);
    let first = start.elapsed();
    assert_eq!(r.code, Some(0), "{}", r.stderr);
    std::fs::rename(p.join("out"), p.join("reference")).unwrap();
    let reference = bytes_of(&p.join("reference"));
    assert_eq!(reference.len(), 8 * 5);
    // The second as the killed runs below are started (no pipes to read).
    let start = Instant::now();
    let status = Command::new(BIN).current_dir(p).args(crate::common::ungated(&args)).stdout(Stdio::null()).stderr(Stdio::null()).status().unwrap();
    let mut took = start.elapsed().min(first);
    assert!(status.success(), "{status:?}");
    assert!(bytes_of(&p.join("out")) == reference, "a second uninterrupted run gives the same outputs");
    let mut resume = args.clone();
    resume.push("--skip-existing");
    let moments = 32;
    let mut interrupted = 0;
    for k in 0..moments {
        let _ = std::fs::remove_dir_all(p.join("out"));
        // Kill moments spread over the whole run, from device set-up to the last rename.
        let at = took.mul_f64(k as f64 / moments as f64 * 1.1);
        let mut child = Command::new(BIN).current_dir(p).args(crate::common::ungated(&args)).stdout(Stdio::null()).stderr(Stdio::null()).spawn().unwrap();
        std::thread::sleep(at);
        let _ = child.kill();
        let status = child.wait().unwrap();
        if status.code().is_none() {
            interrupted += 1;
        } else {
            // The run ended before the kill: the machine is quicker now than when the run was
            // timed (other tests had loaded it then), so the later moments are drawn from a
            // shorter run, to fall inside one.
            took = took.min(at.mul_f64(0.9));
        }
        let r = run(p, &resume);
        assert_eq!(r.code, Some(0), "moment {k} ({at:?}): {}", r.stderr);
        let got = bytes_of(&p.join("out"));
        let names: Vec<&String> = got.iter().map(|(n, _)| n).collect();
        assert_eq!(got.len(), reference.len(), "moment {k} ({at:?}): {names:?}");
        for ((n, b), (rn, rb)) in got.iter().zip(&reference) {
            assert_eq!(n, rn, "moment {k}");
            assert!(b == rb, "moment {k}: {n} differs from the uninterrupted run");
        }
        for (n, b) in &got {
            if n.ends_with(".png") {
                assert!(image::load_from_memory(b).is_ok(), "moment {k}: {n} decodes");
            }
        }
    }
    assert!(interrupted >= moments * 2 / 3, "most runs were killed mid-way: {interrupted} of {moments}");
}

#[test]
fn a_long_batch_holds_its_memory_on_the_default_backend() {
    if gpu().is_none() {
        return;
    }
    let d = tempfile::Builder::new().prefix("straighten-rss-").tempdir().unwrap();
    let p = d.path();
    let small = image::imageops::resize(&photo(60).to_luma8(), 160, 120, image::imageops::FilterType::Triangle);
    let mut bytes = Vec::new();
    image::DynamicImage::ImageLuma8(small).write_to(&mut std::io::Cursor::new(&mut bytes), image::ImageFormat::Png).unwrap();
    let mut list = String::new();
    for i in 0..400 {
        let n = format!("i{i:03}.png");
        std::fs::write(p.join(&n), &bytes).unwrap();
        list += &n;
        list.push('\n');
        if i == 99 {
            std::fs::write(p.join("first100.txt"), &list).unwrap();
        }
    }
    std::fs::write(p.join("all400.txt"), &list).unwrap();
    let t = Instant::now();
    let (c100, e100, rss100) = run_measured(p, &["estimate", "--files-from", "first100.txt", "-q"]);
    let (c400, e400, rss400) = run_measured(p, &["estimate", "--files-from", "all400.txt", "-q"]);
    eprintln!("peak RSS: {rss100} kB after 100 images, {rss400} kB after 400 ({:?})", t.elapsed());
    // Each image is flat enough to fail or give a model; either way no crash, and memory holds.
    assert!(c100.is_some() && c400.is_some(), "{e100} {e400}");
    assert!((rss400 as f64) <= 1.10 * rss100 as f64, "peak RSS grows: {rss100} kB after 100 images, {rss400} kB after 400");
}
