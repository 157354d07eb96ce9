//! What users of lens tools expect from a batch tool: folders, lists, shards, resuming, one model
//! for many frames, joint estimates, framing, filters, metadata, exports.

use std::process::Command;

use image::DynamicImage;

use crate::common::{command, gpu, output_of, photo, photo_truth, render, run, straightness, tree, Facade, Run, BIN};
use straighten::model::DistortionModel;
use straighten::params::{Framing, Interpolation};
use straighten::{CorrectParams, EstimateParams, RemapPlan};

fn truth() -> DistortionModel {
    photo_truth()
}

#[test]
fn folders_lists_shards_and_resuming() {
    if gpu().is_none() {
        return;
    }
    let d = tempfile::tempdir().unwrap();
    let p = d.path();
    std::fs::create_dir_all(p.join("in/day1")).unwrap();
    std::fs::create_dir_all(p.join("in/day2")).unwrap();
    photo(1).save(p.join("in/day1/a.png")).unwrap();
    photo(2).save(p.join("in/day1/b.png")).unwrap();
    photo(3).save(p.join("in/day2/a.png")).unwrap();
    std::fs::write(p.join("in/notes.txt"), "not an image").unwrap();
    // Recursive into -o: the folders are mirrored, so the two a.png do not collide.
    let Run { code, stderr: err, .. } = run(p, &["correct", "-r", "in", "-o", "out"]);
    assert_eq!(code, Some(0), "{err}");
    assert_eq!(tree(&p.join("out")), ["day1/a.json", "day1/a_corrected.png", "day1/b.json", "day1/b_corrected.png", "day2/a.json", "day2/a_corrected.png"]);
    // Without -r, a folder of folders has no images.
    let Run { code, stderr: err, .. } = run(p, &["correct", "in"]);
    assert_eq!(code, Some(1));
    assert!(err.contains("no images found in this directory (use --recursive"), "{err}");
    // Two files with the same name into one folder: the second gets a suffix.
    let Run { code, stderr: err, .. } = run(p, &["correct", "in/day1/a.png", "in/day2/a.png", "-o", "flat"]);
    assert_eq!(code, Some(0), "{err}");
    assert_eq!(tree(&p.join("flat")), ["a-2.json", "a-2_corrected.png", "a.json", "a_corrected.png"]);
    // --skip-existing resumes: only what is missing is done.
    std::fs::remove_file(p.join("out/day1/b_corrected.png")).unwrap();
    std::fs::remove_file(p.join("out/day1/b.json")).unwrap();
    let Run { code, stderr: err, .. } = run(p, &["correct", "-r", "in", "-o", "out", "--skip-existing"]);
    assert_eq!(code, Some(0), "{err}");
    assert!(err.contains("1 corrected, 2 skipped, 0 failed"), "{err}");
    // --files-from, from a file and from standard input.
    std::fs::write(p.join("list.txt"), "in/day1/a.png\n\nin/day2/a.png\n").unwrap();
    let Run { code, stdout: out, .. } = run(p, &["estimate", "--json", "--files-from", "list.txt"]);
    assert_eq!(code, Some(0));
    assert_eq!(out.lines().count(), 2);
    let o = Command::new(BIN)
        .current_dir(p)
        .args(crate::common::ungated(&["estimate", "--json", "--files-from", "-"]))
        .stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .and_then(|mut c| {
            use std::io::Write;
            c.stdin.take().unwrap().write_all(b"in/day1/b.png\n")?;
            c.wait_with_output()
        })
        .unwrap();
    assert!(o.status.success());
    assert_eq!(String::from_utf8_lossy(&o.stdout).lines().count(), 1);
    // --shard K/N: the shards are disjoint and together hold every input, in order.
    let mut seen = Vec::new();
    for k in 1..=2 {
        let Run { code, stdout: out, .. } = run(p, &["estimate", "--json", "-r", "in", "--shard", &format!("{k}/2")]);
        assert_eq!(code, Some(0));
        for l in out.lines() {
            seen.push(serde_json::from_str::<serde_json::Value>(l).unwrap()["input"].as_str().unwrap().to_string());
        }
    }
    seen.sort();
    assert_eq!(seen, ["in/day1/a.png", "in/day1/b.png", "in/day2/a.png"]);
    assert_eq!(run(p, &["estimate", "in", "--shard", "3/2"]).code, Some(2));
}

#[test]
fn one_model_applied_to_a_sequence() {
    if gpu().is_none() {
        return;
    }
    let d = tempfile::tempdir().unwrap();
    let p = d.path();
    std::fs::create_dir(p.join("frames")).unwrap();
    for i in 0..5 {
        photo(10 + i).save(p.join(format!("frames/f{i:03}.png"))).unwrap();
    }
    let Run { code, stdout: out, stderr: err } = run(p, &["estimate", "--json", "frames/f000.png"]);
    assert_eq!(code, Some(0), "{err}");
    std::fs::write(p.join("model.json"), out.trim()).unwrap();
    let Run { code, stdout: out, stderr: err } = run(p, &["apply", "--model", "model.json", "frames", "-o", "fixed", "--json"]);
    assert_eq!(code, Some(0), "{err}");
    assert!(err.contains("5 corrected, 0 failed"), "{err}");
    assert_eq!(out.lines().count(), 5);
    assert_eq!(tree(&p.join("fixed")).len(), 5);
    // The same model on every frame: the frames rendered through it come out straight.
    let m = straighten::summary::parse_model(&std::fs::read_to_string(p.join("model.json")).unwrap()).unwrap();
    let (rms, _) = straightness(&Facade::new(320.0, 240.0, 10), &truth(), &m.model, 320, 240);
    assert!(rms < 0.5, "{rms}");
    // A frame of another size is refused with the reason.
    image::DynamicImage::ImageLuma8(image::GrayImage::new(100, 80)).save(p.join("frames/small.png")).unwrap();
    let Run { code, stderr: err, .. } = run(p, &["apply", "--model", "model.json", "frames/small.png", "-o", "fixed"]);
    assert_eq!(code, Some(1));
    assert!(err.contains("was estimated on a 320x240 image, this one is 100x80"), "{err}");
}

#[test]
fn a_joint_estimate_shares_one_model_between_images() {
    let Some(c) = gpu() else { return };
    // Three sparse views of the same lens: a few windows each.
    let t = truth();
    let scenes: Vec<Facade> = (0..3)
        .map(|s| {
            let mut f = Facade::new(320.0, 240.0, 40 + s);
            f.windows = f.windows.into_iter().skip(s as usize * 7).step_by(4).take(8).collect();
            f
        })
        .collect();
    let imgs: Vec<DynamicImage> = scenes.iter().enumerate().map(|(i, s)| render(s, &t, 320, 240, 50 + i as u64)).collect();
    let refs: Vec<&DynamicImage> = imgs.iter().collect();
    let j = c.estimate_joint(&refs, &EstimateParams::default()).unwrap();
    assert_eq!(j.lines.len(), 3, "lines kept per image");
    assert!(j.lines.iter().all(|l| !l.is_empty()));
    for s in &scenes {
        let (rms, _) = straightness(s, &t, &j.model, 320, 240);
        assert!(rms < 0.5, "joint model straightens every view: {rms}");
    }
    // A joint estimate of one image is the plain estimate (with the gate off: one 320x240 view
    // alone leaves the centre too uncertain for the default gate, which three views satisfy).
    let mut ungated = EstimateParams::default();
    ungated.max_uncertainty_px = Some(f64::INFINITY);
    let single = c.estimate(&imgs[0], &ungated).unwrap();
    let alone = c.estimate_joint(&refs[..1], &ungated).unwrap();
    assert_eq!(single.model, alone.model);
    // Different sizes are refused.
    let small = DynamicImage::ImageLuma8(image::GrayImage::new(100, 80));
    assert!(c.estimate_joint(&[&imgs[0], &small], &EstimateParams::default()).is_err());
    // From the command line.
    let d = tempfile::tempdir().unwrap();
    for (i, img) in imgs.iter().enumerate() {
        img.save(d.path().join(format!("v{i}.png"))).unwrap();
    }
    let Run { code, stdout: out, stderr: err } = run(d.path(), &["estimate", "--joint", "--json", "v0.png", "v1.png", "v2.png", "--export", "colmap"]);
    assert_eq!(code, Some(0), "{err}");
    let v: serde_json::Value = serde_json::from_str(out.trim()).unwrap();
    assert_eq!(v["images"].as_array().unwrap().len(), 3);
    assert_eq!(v["model"]["k1"].as_f64().unwrap(), j.model.k1);
    assert!(d.path().join("v0_joint_cameras.txt").exists());
}

#[test]
fn framing_size_and_filters() {
    let Some(c) = gpu() else { return };
    let img = DynamicImage::ImageRgba8(photo(60).to_rgba8());
    let m = truth();
    let (w, h) = (320, 240);
    let opaque = |o: &DynamicImage| o.to_rgba8().pixels().filter(|p| p[3] == 0).count();
    // fill: no empty pixel.
    let fill = c.correct(&img, &m, &{ let mut p = CorrectParams::default(); p.framing = Framing::Fill; p }).unwrap();
    assert_eq!(opaque(&fill), 0, "fill leaves no empty pixel");
    // fit: every input pixel visible: the input's border lands inside the frame.
    let plan = RemapPlan::new(&m, w, h, &{ let mut p = CorrectParams::default(); p.framing = Framing::Fit; p }).unwrap();
    for (x, y) in [(0.0, 0.0), (319.0, 0.0), (0.0, 239.0), (319.0, 239.0), (160.0, 0.0), (0.0, 120.0)] {
        let (ux, uy) = m.undistort(x, y);
        let o = plan.out_centre + (glam::DVec2::new(ux, uy) - plan.centre) / plan.scale;
        assert!(o.x >= -0.5 && o.y >= -0.5 && o.x <= 319.5 && o.y <= 239.5, "({x}, {y}) -> {o}");
    }
    let fit = c.correct(&img, &m, &{ let mut p = CorrectParams::default(); p.framing = Framing::Fit; p }).unwrap();
    assert!(opaque(&fit) > 0, "fit has empty corners");
    // same: scale 1 at the centre.
    let same = RemapPlan::new(&m, w, h, &{ let mut p = CorrectParams::default(); p.framing = Framing::Same; p }).unwrap();
    assert_eq!(same.scale, 1.0);
    // --output-size.
    let big = c.correct(&img, &m, &{ let mut p = CorrectParams::default(); p.output_size = Some((640, 480)); p }).unwrap();
    assert_eq!((big.width(), big.height()), (640, 480));
    // Filters: close to bilinear, not identical.
    let bil = c.correct(&img, &m, &CorrectParams::default()).unwrap().to_rgba8();
    for f in [Interpolation::Bicubic, Interpolation::Lanczos3, Interpolation::Nearest] {
        let o = c.correct(&img, &m, &{ let mut p = CorrectParams::default(); p.interpolation = f; p }).unwrap().to_rgba8();
        let diff: f64 =
            o.as_raw().iter().zip(bil.as_raw()).map(|(a, b)| f64::from((*a as i32 - *b as i32).unsigned_abs())).sum::<f64>() / bil.as_raw().len() as f64;
        assert!(diff > 0.01 && diff < 6.0, "{f:?}: mean difference {diff}");
    }
}

#[test]
fn colour_profiles_are_carried_over_and_models_exported() {
    if gpu().is_none() {
        return;
    }
    use image::ImageEncoder;
    let d = tempfile::tempdir().unwrap();
    let p = d.path();
    let icc: Vec<u8> = (0..600u32).map(|i| (i * 7 % 251) as u8).collect();
    {
        let f = std::fs::File::create(p.join("a.png")).unwrap();
        let mut enc = image::codecs::png::PngEncoder::new(std::io::BufWriter::new(f));
        enc.set_icc_profile(icc.clone()).unwrap();
        let g = photo(70).to_rgb8();
        enc.write_image(g.as_raw(), 320, 240, image::ExtendedColorType::Rgb8).unwrap();
    }
    let Run { code, stderr: err, .. } = run(p, &["correct", "a.png", "--export", "opencv", "--export", "stmap"]);
    assert_eq!(code, Some(0), "{err}");
    let mut dec = image::ImageReader::open(p.join("a_corrected.png")).unwrap().into_decoder().unwrap();
    assert_eq!(image::ImageDecoder::icc_profile(&mut dec).unwrap(), Some(icc), "ICC profile kept");
    for f in ["a_opencv.yaml", "a_stmap_undistort.exr", "a_stmap_redistort.exr"] {
        assert!(p.join(f).exists(), "{f}");
    }
    let json: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(p.join("a.json")).unwrap()).unwrap();
    assert_eq!(json["outputs"].as_array().unwrap().len(), 5);
    // The export command on the saved model.
    let Run { code, stdout: out, stderr: err } = run(p, &["export", "a.json", "--to", "colmap", "--to", "hugin", "-o", "x"]);
    assert_eq!(code, Some(0), "{err}");
    assert!(out.contains("a_cameras.txt: COLMAP") && out.contains("a.pto: Hugin"), "{out}");
    assert!(p.join("x/a_cameras.txt").exists());
    assert_eq!(run(p, &["export", "a.json", "--to", "colmap", "-o", "x"]).code, Some(1), "no clobbering");
}

#[test]
fn jpeg_outputs_keep_the_profile_and_the_exif_block_and_follow_the_quality() {
    if gpu().is_none() {
        return;
    }
    use image::ImageEncoder;
    let d = tempfile::tempdir().unwrap();
    let p = d.path();
    let icc: Vec<u8> = (0..600u32).map(|i| (i * 7 % 251) as u8).collect();
    // A little-endian TIFF header with one IFD entry: Orientation = 1.
    let exif =
        vec![0x49, 0x49, 0x2A, 0x00, 0x08, 0x00, 0x00, 0x00, 0x01, 0x00, 0x12, 0x01, 0x03, 0x00, 0x01, 0x00, 0x00, 0x00, 0x01, 0x00, 0x00, 0x00, 0, 0, 0, 0];
    let g = photo(71).to_rgb8();
    {
        let f = std::fs::File::create(p.join("a.jpg")).unwrap();
        let mut enc = image::codecs::jpeg::JpegEncoder::new_with_quality(std::io::BufWriter::new(f), 95);
        enc.set_icc_profile(icc.clone()).unwrap();
        enc.set_exif_metadata(exif.clone()).unwrap();
        enc.write_image(g.as_raw(), 320, 240, image::ExtendedColorType::Rgb8).unwrap();
    }
    // The same pixels, losslessly: the model from it, and the correction to compare with.
    image::open(p.join("a.jpg")).unwrap().save(p.join("b.png")).unwrap();
    let Run { code, stderr: err, .. } = run(p, &["correct", "b.png", "-o", "o"]);
    assert_eq!(code, Some(0), "{err}");
    for (dir, quality) in [("q95", "95"), ("q50", "50")] {
        let Run { code, stderr: err, .. } = run(p, &["apply", "--model", "o/b.json", "a.jpg", "b.png", "-o", dir, "--quality", quality]);
        assert_eq!(code, Some(0), "{err}");
    }
    let bytes = |f: &str| std::fs::read(p.join(f)).unwrap();
    let (high, low) = (bytes("q95/a_corrected.jpg"), bytes("q50/a_corrected.jpg"));
    assert!(low.len() * 2 < high.len(), "quality 50: {} bytes, 95: {}", low.len(), high.len());
    let mut dec = image::codecs::jpeg::JpegDecoder::new(std::io::Cursor::new(&high)).unwrap();
    assert_eq!(image::ImageDecoder::icc_profile(&mut dec).unwrap(), Some(icc), "ICC profile kept");
    assert_eq!(image::ImageDecoder::exif_metadata(&mut dec).unwrap(), Some(exif), "EXIF block kept");
    // The JPEG holds the correction: against the PNG of the same pixels corrected by the same
    // model, at quality 95 and (further off) at 50.
    let png = image::open(p.join("q95/b_corrected.png")).unwrap().to_rgb8();
    for (jpeg, min_db) in [(&high, 38.0), (&low, 30.0)] {
        let j = image::load_from_memory(jpeg).unwrap().to_rgb8();
        assert_eq!(j.dimensions(), png.dimensions());
        let mse = j.as_raw().iter().zip(png.as_raw()).map(|(&a, &b)| (f64::from(a) - f64::from(b)).powi(2)).sum::<f64>() / png.as_raw().len() as f64;
        let db = 10.0 * (255.0f64.powi(2) / mse).log10();
        assert!(db > min_db, "{db:.1} dB");
    }
}

/// The positions of `keys` in a JSON line, to check their order.
fn key_order(line: &str, keys: &[&str]) -> Vec<usize> {
    keys.iter().map(|k| line.find(&format!("\"{k}\":")).unwrap_or_else(|| panic!("{k} in {line}"))).collect()
}

#[test]
fn skipped_lines_quiet_exports_stage_times_and_one_key_order() {
    if gpu().is_none() {
        return;
    }
    let d = tempfile::tempdir().unwrap();
    let p = d.path();
    photo(80).save(p.join("a.png")).unwrap();
    photo(81).save(p.join("b.png")).unwrap();
    let Run { code, stderr: err, .. } = run(p, &["correct", "a.png", "-o", "o"]);
    assert_eq!(code, Some(0), "{err}");
    // --skip-existing --json: a line for the skipped input too.
    let Run { code, stdout: out, stderr: err } = run(p, &["correct", "a.png", "-o", "o", "--skip-existing", "--json"]);
    assert_eq!(code, Some(0), "{err}");
    let v: serde_json::Value = serde_json::from_str(out.trim()).unwrap();
    assert_eq!(v, serde_json::json!({"input": "a.png", "skipped": true, "reason": "o/a.json exists"}));
    // -q silences the export command's lines.
    let Run { code, stdout: out, stderr: err } = run(p, &["-q", "export", "o/a.json", "--to", "colmap", "-o", "x"]);
    assert_eq!(code, Some(0), "{err}");
    assert_eq!(out, "", "quiet");
    assert!(p.join("x/a_cameras.txt").exists());
    // -vv prints every stage's time.
    let Run { stderr: err, .. } = run(p, &["-vv", "estimate", "a.png"]);
    assert!(err.contains("first hough") && err.contains("decode"), "{err}");
    // One key order: estimate's, for apply and --joint too.
    let Run { stdout: est, .. } = run(p, &["estimate", "--json", "a.png"]);
    let Run { code, stdout: app, stderr: err } = run(p, &["apply", "--json", "--model", "o/a.json", "b.png", "-o", "ap"]);
    assert_eq!(code, Some(0), "{err}");
    let Run { code, stdout: joint, stderr: err } = run(p, &["estimate", "--joint", "--json", "a.png", "b.png"]);
    assert_eq!(code, Some(0), "{err}");
    for (what, line) in [("estimate", &est), ("apply", &app), ("joint", &joint)] {
        let top: &[&str] = if what == "joint" { &["inputs", "width", "height", "model"] } else { &["input", "width", "height", "model"] };
        let at = key_order(line, top);
        assert!(at.windows(2).all(|w| w[0] < w[1]), "{what}: {line}");
        let model = key_order(line, &["type", "k1", "k2", "cx", "cy", "p1", "p2"]);
        assert!(model.windows(2).all(|w| w[0] < w[1]), "{what}: {line}");
    }
    assert!(key_order(&joint, &["lines", "points", "error", "hough_p", "rounds", "images"]).windows(2).all(|w| w[0] < w[1]), "{joint}");
}

#[test]
fn shard_auto_takes_the_index_of_the_job_scheduler() {
    if gpu().is_none() {
        return;
    }
    let d = tempfile::tempdir().unwrap();
    let p = d.path();
    std::fs::create_dir(p.join("in")).unwrap();
    for i in 0..3 {
        photo(90 + i).save(p.join(format!("in/s{i}.png"))).unwrap();
    }
    let vars = ["SLURM_ARRAY_TASK_ID", "SLURM_ARRAY_TASK_MIN", "SLURM_ARRAY_TASK_STEP", "SLURM_ARRAY_TASK_COUNT", "JOB_COMPLETION_INDEX"];
    let with_env = |shard: &str, env: &[(&str, String)]| {
        let mut c = command(p, &["estimate", "--json", "in", "--shard", shard]);
        for v in vars {
            c.env_remove(v);
        }
        for (k, v) in env {
            c.env(k, v);
        }
        let r = output_of(c, std::time::Duration::from_secs(300));
        (r.code, r.stdout, r.stderr)
    };
    let inputs =
        |out: &str| out.lines().map(|l| serde_json::from_str::<serde_json::Value>(l).unwrap()["input"].as_str().unwrap().to_string()).collect::<Vec<_>>();
    // A Slurm array --array=5-9:2 (tasks 5, 7, 9), and a Kubernetes Indexed Job of 3 (0, 1, 2).
    let mut slurm = Vec::new();
    let mut k8s = Vec::new();
    for t in 0..3 {
        let env = [
            ("SLURM_ARRAY_TASK_ID", (5 + 2 * t).to_string()),
            ("SLURM_ARRAY_TASK_MIN", "5".into()),
            ("SLURM_ARRAY_TASK_STEP", "2".into()),
            ("SLURM_ARRAY_TASK_COUNT", "3".into()),
        ];
        let (code, out, err) = with_env("auto", &env);
        assert_eq!(code, Some(0), "{err}");
        slurm.extend(inputs(&out));
        let (code, out, err) = with_env("auto/3", &[("JOB_COMPLETION_INDEX", t.to_string())]);
        assert_eq!(code, Some(0), "{err}");
        k8s.extend(inputs(&out));
    }
    slurm.sort();
    k8s.sort();
    assert_eq!(slurm, ["in/s0.png", "in/s1.png", "in/s2.png"]);
    assert_eq!(k8s, slurm);
    // Without a scheduler's index, or with an index beyond the count: a usage error.
    let (code, _, err) = with_env("auto", &[]);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("--shard auto: neither SLURM_ARRAY_TASK_ID nor JOB_COMPLETION_INDEX"), "{err}");
    assert_eq!(with_env("auto", &[("JOB_COMPLETION_INDEX", "0".into())]).0, Some(2));
    assert_eq!(with_env("auto/3", &[("JOB_COMPLETION_INDEX", "3".into())]).0, Some(2));
}

#[test]
fn stmaps_take_the_framing_and_size_everywhere() {
    if gpu().is_none() {
        return;
    }
    let d = tempfile::tempdir().unwrap();
    let p = d.path();
    photo(95).save(p.join("a.png")).unwrap();
    let dims = |f: &str| {
        let i = image::open(p.join(f)).unwrap();
        (i.width(), i.height())
    };
    let Run { code, stdout: out, stderr: err } =
        run(p, &["estimate", "a.png", "--json", "--export", "stmap", "--framing", "fill", "--output-size", "200x100", "-o", "e"]);
    assert_eq!(code, Some(0), "{err}");
    std::fs::write(p.join("m.json"), out.trim()).unwrap();
    assert_eq!(dims("e/a_stmap_undistort.exr"), (200, 100));
    assert_eq!(dims("e/a_stmap_redistort.exr"), (320, 240));
    for (framing, dir) in [("fit", "fit"), ("authors", "authors")] {
        let Run { code, stderr: err, .. } = run(p, &["export", "m.json", "--to", "stmap", "--framing", framing, "--output-size", "640x480", "-o", dir]);
        assert_eq!(code, Some(0), "{err}");
        assert_eq!(dims(&format!("{dir}/m_stmap_undistort.exr")), (640, 480));
    }
    let map = |dir: &str| image::open(p.join(dir).join("m_stmap_undistort.exr")).unwrap().to_rgb32f();
    assert_ne!(map("fit"), map("authors"), "the framing changes the map");
}

/// The inputs named by the JSON lines of a run.
fn json_inputs(out: &str) -> Vec<String> {
    out.lines().map(|l| serde_json::from_str::<serde_json::Value>(l).unwrap()["input"].as_str().unwrap().to_string()).collect()
}

#[test]
fn shard_k_is_taken_modulo_n_so_both_countings_give_every_input_once() {
    if gpu().is_none() {
        return;
    }
    let d = tempfile::tempdir().unwrap();
    let p = d.path();
    std::fs::create_dir(p.join("in")).unwrap();
    // Blank images: no lines, each fails at once, and its JSON line names it.
    let names: Vec<String> = (0..5).map(|i| format!("in/b{i}.png")).collect();
    for n in &names {
        DynamicImage::ImageLuma8(image::GrayImage::new(48, 32)).save(p.join(n)).unwrap();
    }
    let shard = |s: &str| {
        let r = run(p, &["estimate", "--json", "in", "--shard", s]);
        assert_eq!(r.code, Some(1), "--shard {s}: {}", r.stderr);
        json_inputs(&r.stdout)
    };
    // 0/N is N/N: `seq 0 N-1` and `seq N` both enumerate every slice once.
    assert_eq!(shard("0/3"), shard("3/3"));
    for ks in [0..=2, 1..=3] {
        let mut seen: Vec<String> = ks.clone().flat_map(|k| shard(&format!("{k}/3"))).collect();
        seen.sort();
        assert_eq!(seen, names, "--shard K/3 for K in {ks:?}");
    }
    // K beyond N and N = 0 are usage errors.
    for bad in ["4/3", "0/0", "1/0"] {
        let r = run(p, &["estimate", "in", "--shard", bad]);
        assert_eq!(r.code, Some(2), "--shard {bad}: {}", r.stderr);
        assert!(r.stderr.contains("--shard"), "{}", r.stderr);
    }
}

fn bytes_of(dir: &std::path::Path) -> Vec<(String, Vec<u8>)> {
    tree(dir).into_iter().map(|f| (f.clone(), std::fs::read(dir.join(&f)).unwrap())).collect()
}

/// The README's recipe for one machine, for real: GNU parallel runs the shards of one folder at
/// once, counted as `seq N` gives (1..N) or as a 0-based index (0..N-1); every image is
/// corrected exactly once, and the outputs are an unsharded run's, byte for byte.
#[test]
fn gnu_parallel_runs_the_shards_of_one_folder_each_image_once() {
    if gpu().is_none() {
        return;
    }
    let found = Command::new("parallel").arg("--version").stdout(std::process::Stdio::null()).stderr(std::process::Stdio::null()).status();
    if !found.is_ok_and(|s| s.success()) {
        assert!(std::env::var_os("CI").is_none(), "GNU parallel is not installed (apt-get install parallel): CI must run the README's recipe with it");
        eprintln!("skipped: GNU parallel is not installed (apt-get install parallel)");
        return;
    }
    let d = tempfile::tempdir().unwrap();
    // One folder per run, each with the same in/ and writing out/, so that the models' JSON
    // (which names the input and the outputs) can be compared byte for byte.
    let names: Vec<String> = (0..8).map(|i| format!("in/p{i}.png")).collect();
    let runs = ["whole", "1-based", "0-based"];
    for r in runs {
        std::fs::create_dir_all(d.path().join(r).join("in")).unwrap();
        for (i, n) in names.iter().enumerate() {
            photo(120 + i as u64).save(d.path().join(r).join(n)).unwrap();
        }
    }
    let whole = d.path().join("whole");
    let r = run(&whole, &["correct", "-r", "in", "-o", "out"]);
    assert_eq!(r.code, Some(0), "{}", r.stderr);
    let want = bytes_of(&whole.join("out"));
    assert_eq!(want.len(), 16, "{:?}", want.iter().map(|w| &w.0).collect::<Vec<_>>());
    for (what, ks) in [("1-based", ["1", "2", "3", "4"]), ("0-based", ["0", "1", "2", "3"])] {
        let p = d.path().join(what);
        let mut c = Command::new("parallel");
        let args = crate::common::ungated(&["correct", "-r", "in", "-o", "out", "--skip-existing", "--json", "--shard", "{}/4"]);
        c.current_dir(&p).arg(BIN).args(args).arg(":::").args(ks);
        let r = output_of(c, std::time::Duration::from_secs(600));
        assert_eq!(r.code, Some(0), "{what}: {}", r.stderr);
        // One JSON line per image over all the shards: each corrected once, none skipped.
        let lines: Vec<serde_json::Value> = r.stdout.lines().map(|l| serde_json::from_str(l).unwrap()).collect();
        assert!(lines.iter().all(|l| l.get("skipped").is_none() && l.get("failed").is_none()), "{what}: {}", r.stdout);
        let mut done = json_inputs(&r.stdout);
        done.sort();
        assert_eq!(done, names, "{what}");
        // The unsharded run's files, byte for byte: none twice (no `-2`), no temporary left.
        assert!(bytes_of(&p.join("out")) == want, "{what}: {:?}", tree(&p.join("out")));
    }
}

#[test]
fn quiet_silences_the_export_warnings_but_not_the_errors() {
    let d = tempfile::tempdir().unwrap();
    let p = d.path();
    // A strong barrel that Lensfun's and Hugin's polynomials hold only roughly: each export warns.
    let model = r#"{"width":1072,"height":712,"model":{"type":"division","k1":-1e-6,"k2":0,"cx":535.5,"cy":355.5}}"#;
    std::fs::write(p.join("m.json"), model).unwrap();
    let export = |dir: &str, quiet: bool| {
        let args = ["export", "m.json", "--to", "lensfun", "--to", "hugin", "-o", dir, "-q"];
        run(p, &args[..args.len() - usize::from(!quiet)])
    };
    let loud = export("loud", false);
    assert_eq!(loud.code, Some(0), "{}", loud.stderr);
    assert!(loud.stderr.contains("warning: loud/m_lensfun.xml") && loud.stderr.contains("warning: loud/m.pto"), "{}", loud.stderr);
    let quiet = export("quiet", true);
    assert_eq!(quiet.code, Some(0), "{}", quiet.stderr);
    assert_eq!((quiet.stdout.as_str(), quiet.stderr.as_str()), ("", ""), "-q prints nothing");
    assert!(p.join("quiet/m_lensfun.xml").exists() && p.join("quiet/m.pto").exists());
    // Errors still print.
    let again = export("quiet", true);
    assert_eq!(again.code, Some(1));
    assert!(again.stderr.contains("quiet/m_lensfun.xml exists"), "{}", again.stderr);
    // The same through a batch command's --export.
    if gpu().is_none() {
        return;
    }
    photo(86).save(p.join("a.png")).unwrap();
    let estimate = |dir: &str, quiet: bool| {
        let args = ["estimate", "a.png", "--export", "lensfun", "--export", "hugin", "-o", dir, "-q"];
        run(p, &args[..args.len() - usize::from(!quiet)])
    };
    let loud = estimate("e-loud", false);
    assert_eq!(loud.code, Some(0), "{}", loud.stderr);
    assert!(loud.stderr.contains("warning: e-loud/a_lensfun.xml"), "{}", loud.stderr);
    let quiet = estimate("e-quiet", true);
    assert_eq!(quiet.code, Some(0), "{}", quiet.stderr);
    assert_eq!(quiet.stderr, "", "-q: no warning");
    assert!(p.join("e-quiet/a_lensfun.xml").exists());
}
