//! The command line as a batch server sees it: every kind of bad input gets a one-line error
//! naming the file and the cause, the right exit status, no panic, and no partial output.

use std::path::Path;
use std::process::{Command, Output};

use image::{DynamicImage, ImageBuffer, Luma, Rgb, Rgba};

use crate::common::{gpu, render, Facade};
use straighten::model::{DistortionModel, ModelKind};

const BIN: &str = env!("CARGO_BIN_EXE_straighten");

struct Run {
    code: i32,
    stdout: String,
    stderr: String,
}

fn run_in(dir: &Path, args: &[&str], env: &[(&str, &str)]) -> Run {
    let mut cmd = Command::new(BIN);
    cmd.current_dir(dir).args(crate::common::ungated(args));
    for (k, v) in env {
        cmd.env(k, v);
    }
    let Output { status, stdout, stderr } = cmd.output().expect("run straighten");
    let r = Run { code: status.code().unwrap_or(-1), stdout: String::from_utf8_lossy(&stdout).into(), stderr: String::from_utf8_lossy(&stderr).into() };
    assert!(!r.stderr.contains("panicked") && !r.stderr.contains("RUST_BACKTRACE"), "no panic: {}", r.stderr);
    r
}

fn tempdir() -> tempfile::TempDir {
    tempfile::Builder::new().prefix("straighten-cli-").tempdir().unwrap()
}

/// A small distorted facade, the kind of image that has a model.
fn photo(seed: u64) -> DynamicImage {
    let truth = DistortionModel::from_normalized(ModelKind::Division, 0.6, 0.08, 165.0, 118.0, 320, 240);
    render(&Facade::new(320.0, 240.0, seed), &truth, 320, 240, seed)
}

fn files(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
    v.sort();
    v
}

fn save(img: &DynamicImage, path: &Path) {
    img.save(path).unwrap();
}

/// One failing input: exit 1, the error line names the file and contains `cause`, nothing is
/// written for it, and the summary says it failed.
fn assert_fails(dir: &Path, name: &str, cause: &str) {
    let before = files(dir);
    let r = run_in(dir, &["correct", name, "--json"], &[]);
    assert_eq!(r.code, 1, "{name}: {}", r.stderr);
    let line = r.stderr.lines().find(|l| l.starts_with(&format!("straighten: {name}: "))).unwrap_or_else(|| panic!("{name}: no error line in {:?}", r.stderr));
    assert!(line.to_lowercase().contains(&cause.to_lowercase()), "{name}: {line:?} should say {cause:?}");
    assert!(r.stderr.contains("0 corrected, 1 failed"), "{}", r.stderr);
    let json: serde_json::Value = serde_json::from_str(r.stdout.trim()).expect("one JSON line");
    assert_eq!(json["failed"], true);
    assert_eq!(json["input"], name);
    assert!(json["reason"].as_str().is_some_and(|s| !s.is_empty()));
    assert_eq!(files(dir), before, "{name}: nothing written");
}

#[test]
fn bad_files_fail_cleanly() {
    if gpu().is_none() {
        return;
    }
    let d = tempdir();
    let p = d.path();
    let good = photo(1);
    let mut png = Vec::new();
    good.write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png).unwrap();
    let mut jpg = Vec::new();
    DynamicImage::ImageRgb8(good.to_rgb8()).write_to(&mut std::io::Cursor::new(&mut jpg), image::ImageFormat::Jpeg).unwrap();
    std::fs::write(p.join("empty.png"), b"").unwrap();
    std::fs::write(p.join("text.png"), b"this is not an image\n").unwrap();
    std::fs::write(p.join("truncated.png"), &png[..png.len() / 2]).unwrap();
    std::fs::write(p.join("truncated.jpg"), &jpg[..jpg.len() / 3]).unwrap();
    std::fs::write(p.join("layers.psd"), b"8BPS\x00\x01\x00\x00\x00\x00\x00\x00\x00\x03").unwrap();
    std::fs::create_dir(p.join("nothing-here")).unwrap();

    assert_fails(p, "missing.png", "no such file");
    assert_fails(p, "empty.png", "empty file");
    assert_fails(p, "text.png", "not a PNG file");
    assert_fails(p, "truncated.png", "truncated PNG");
    assert_fails(p, "truncated.jpg", "JPEG");
    assert_fails(p, "layers.psd", "not an image this program can read");
    // A directory without images.
    let r = run_in(p, &["correct", "nothing-here"], &[]);
    assert_eq!(r.code, 1);
    assert!(r.stderr.contains("straighten: nothing-here: no images found"), "{}", r.stderr);
}

#[test]
fn unreadable_files_fail_cleanly() {
    if gpu().is_none() {
        return;
    }
    use std::os::unix::fs::PermissionsExt;
    let d = tempdir();
    let p = d.path();
    save(&photo(2), &p.join("secret.png"));
    std::fs::set_permissions(p.join("secret.png"), std::fs::Permissions::from_mode(0o000)).unwrap();
    std::fs::set_permissions(p, std::fs::Permissions::from_mode(0o777)).unwrap();
    // Root reads anything: run as nobody (CI runs as root).
    let is_root = Command::new("id").arg("-u").output().is_ok_and(|o| String::from_utf8_lossy(&o.stdout).trim() == "0");
    let r = if is_root {
        let o = Command::new("setpriv")
            .args(["--reuid=65534", "--regid=65534", "--clear-groups", BIN, "correct", "secret.png"])
            .current_dir(p)
            .output()
            .expect("setpriv (util-linux) to run as nobody");
        Run { code: o.status.code().unwrap_or(-1), stdout: String::from_utf8_lossy(&o.stdout).into(), stderr: String::from_utf8_lossy(&o.stderr).into() }
    } else {
        run_in(p, &["correct", "secret.png"], &[])
    };
    assert_eq!(r.code, 1, "{}", r.stderr);
    assert!(r.stderr.contains("straighten: secret.png: permission denied"), "{}", r.stderr);
}

#[test]
fn degenerate_images_are_results_or_clear_failures() {
    if gpu().is_none() {
        return;
    }
    let d = tempdir();
    let p = d.path();
    save(&DynamicImage::ImageLuma8(ImageBuffer::from_pixel(1, 1, Luma([9]))), &p.join("dot.png"));
    save(&DynamicImage::ImageLuma8(ImageBuffer::from_pixel(1, 4000, Luma([9]))), &p.join("thread.png"));
    save(&DynamicImage::ImageLuma8(ImageBuffer::from_fn(8, 8, |x, y| Luma([((x * 31 + y * 17) % 256) as u8]))), &p.join("tiny.png"));
    save(&DynamicImage::ImageLuma8(ImageBuffer::from_pixel(300, 200, Luma([128]))), &p.join("flat.png"));
    let mut rng = crate::common::Rng::new(4);
    save(&DynamicImage::ImageLuma8(ImageBuffer::from_fn(300, 200, |_, _| Luma([(rng.next_u64() % 256) as u8]))), &p.join("noise.png"));
    assert_fails(p, "dot.png", "too small");
    assert_fails(p, "thread.png", "too small");
    assert_fails(p, "tiny.png", "no ");
    assert_fails(p, "flat.png", "no edges found");
    assert_fails(p, "noise.png", "no lines found");
}

#[test]
fn straight_scenes_give_no_distortion_and_one_line_does_not_crash() {
    if gpu().is_none() {
        return;
    }
    let d = tempdir();
    let p = d.path();
    let identity = DistortionModel::identity(ModelKind::Division, 160.0, 120.0);
    save(&render(&Facade::new(320.0, 240.0, 3), &identity, 320, 240, 3), &p.join("straight.png"));
    save(&DynamicImage::ImageLuma8(ImageBuffer::from_fn(320, 240, |x, y| Luma([if 3 * y + x < 500 { 40 } else { 200 }]))), &p.join("one-line.png"));
    let r = run_in(p, &["estimate", "--json", "straight.png", "one-line.png"], &[]);
    let lines: Vec<serde_json::Value> = r.stdout.lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    assert_eq!(lines.len(), 2, "{}", r.stdout);
    let p1 = lines[0]["model"]["p1"].as_f64().unwrap();
    assert!(p1.abs() < 0.05, "a straight scene needs no correction: p1 = {p1}");
    // One line: a model or a clear failure, never a crash; exit status agrees.
    assert!(lines[1].get("model").is_some() || lines[1]["failed"] == true);
    assert_eq!(r.code, if lines[1].get("model").is_some() { 0 } else { 1 });
}

#[test]
fn no_invertible_candidate_is_a_clear_failure() {
    if gpu().is_none() {
        return;
    }
    let d = tempdir();
    save(&photo(5), &d.path().join("a.png"));
    let r = run_in(d.path(), &["estimate", "a.png", "--p-min", "-0.9", "--p-max", "-0.6"], &[]);
    assert_eq!(r.code, 1);
    assert!(r.stderr.contains("a.png: no distortion slice"), "{}", r.stderr);
}

#[test]
fn every_format_and_depth_round_trips() {
    if gpu().is_none() {
        return;
    }
    let d = tempdir();
    let p = d.path();
    let base = photo(6);
    let (w, h) = (base.width(), base.height());
    let grey8 = base.to_luma8();
    let rgb8 = DynamicImage::ImageRgb8(ImageBuffer::from_fn(w, h, |x, y| {
        let v = grey8.get_pixel(x, y)[0];
        Rgb([v, v.saturating_sub(20), v / 2 + 60])
    }));
    let rgba8 = DynamicImage::ImageRgba8(ImageBuffer::from_fn(w, h, |x, y| {
        let v = grey8.get_pixel(x, y)[0];
        Rgba([v, v, v, if x < w / 2 { 255 } else { 100 }])
    }));
    let grey16 = DynamicImage::ImageLuma16(ImageBuffer::from_fn(w, h, |x, y| Luma([u16::from(grey8.get_pixel(x, y)[0]) * 257 + (x % 7) as u16])));
    let rgb16 = DynamicImage::ImageRgb16(rgb8.to_rgb16());
    let cases: Vec<(&str, DynamicImage)> = vec![
        ("grey8.png", DynamicImage::ImageLuma8(grey8.clone())),
        ("grey16.png", grey16.clone()),
        ("rgb8.png", rgb8.clone()),
        ("rgba8.png", rgba8.clone()),
        ("rgb16.png", rgb16.clone()),
        ("photo.jpg", rgb8.clone()),
        ("scan.tif", rgb16.clone()),
    ];
    for (name, img) in &cases {
        save(img, &p.join(name));
    }
    // A palette PNG, written with the png crate.
    {
        let f = std::fs::File::create(p.join("palette.png")).unwrap();
        let mut enc = png::Encoder::new(std::io::BufWriter::new(f), w, h);
        enc.set_color(png::ColorType::Indexed);
        enc.set_depth(png::BitDepth::Eight);
        enc.set_palette((0..=255u8).flat_map(|v| [v, v, v]).collect::<Vec<u8>>());
        let mut wr = enc.write_header().unwrap();
        wr.write_image_data(grey8.as_raw()).unwrap();
    }
    let mut names: Vec<&str> = cases.iter().map(|c| c.0).collect();
    names.push("palette.png");
    let mut args = vec!["correct", "--json", "-o", "out"];
    args.extend(&names);
    let r = run_in(p, &args, &[]);
    assert_eq!(r.code, 0, "{}", r.stderr);
    assert!(r.stderr.contains(&format!("{} corrected, 0 failed", names.len())), "{}", r.stderr);
    let open = |n: &str| image::open(p.join("out").join(n)).unwrap();
    assert!(matches!(open("grey8_corrected.png"), DynamicImage::ImageLuma8(_)));
    assert!(matches!(open("rgb8_corrected.png"), DynamicImage::ImageRgb8(_)));
    assert!(matches!(open("photo_corrected.jpg"), DynamicImage::ImageRgb8(_)));
    assert!(matches!(open("scan_corrected.tif"), DynamicImage::ImageRgb16(_)));
    // Alpha is remapped like the colour channels: the right half stays translucent.
    let a = open("rgba8_corrected.png").to_rgba8();
    assert_eq!(a.get_pixel(3 * w / 4, h / 2)[3], 100);
    assert_eq!(a.get_pixel(w / 4, h / 2)[3], 255);
    // 16 bits in, 16 bits out, with values that only 16 bits hold.
    let g16 = open("grey16_corrected.png");
    let DynamicImage::ImageLuma16(g16) = g16 else { panic!("16-bit grey expected") };
    assert!(g16.pixels().any(|p| p[0] % 257 != 0), "precision kept");
    assert!(matches!(open("rgb16_corrected.png"), DynamicImage::ImageRgb16(_)));
    // Every image got a model, the palette one too.
    assert_eq!(r.stdout.lines().count(), names.len());
    for l in r.stdout.lines() {
        let v: serde_json::Value = serde_json::from_str(l).unwrap();
        assert!(v["model"]["p1"].as_f64().unwrap() > 0.2, "{l}");
    }
}

#[test]
fn exif_orientation_is_applied_before_estimating() {
    if gpu().is_none() {
        return;
    }
    let d = tempdir();
    let p = d.path();
    let img = photo(7);
    // The same photo stored rotated by 90 degrees with EXIF orientation 6 ("rotate 90 CW to
    // view"): after orientation it is the upright photo again.
    let stored = img.rotate270();
    let mut exif = vec![b'M', b'M', 0, 42, 0, 0, 0, 8, 0, 1, 0x01, 0x12, 0, 3, 0, 0, 0, 1, 0, 6, 0, 0, 0, 0, 0, 0];
    exif.truncate(26);
    {
        use image::ImageEncoder;
        let f = std::fs::File::create(p.join("rotated.png")).unwrap();
        let mut enc = image::codecs::png::PngEncoder::new(std::io::BufWriter::new(f));
        enc.set_exif_metadata(exif).unwrap();
        let g = stored.to_luma8();
        enc.write_image(g.as_raw(), g.width(), g.height(), image::ExtendedColorType::L8).unwrap();
    }
    save(&img, &p.join("upright.png"));
    let r = run_in(p, &["estimate", "--json", "upright.png", "rotated.png"], &[]);
    assert_eq!(r.code, 0, "{}", r.stderr);
    let v: Vec<serde_json::Value> = r.stdout.lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    assert_eq!((v[1]["width"].as_u64(), v[1]["height"].as_u64()), (Some(320), Some(240)), "oriented before estimating");
    assert_eq!(v[0]["model"], v[1]["model"]);
}

#[test]
fn bad_parameters_are_usage_errors_before_any_work() {
    let d = tempdir();
    save(&photo(8), &d.path().join("a.png"));
    for args in [
        vec!["--p-min", "2", "--p-max", "1"],
        vec!["--canny-high", "0"],
        vec!["--canny-high", "1"],
        vec!["--canny-high", "1.5"],
        vec!["--canny-high", "NaN"],
        vec!["--max-distance", "-1"],
        vec!["--max-distance", "0"],
        vec!["--max-distance", "NaN"],
        vec!["--max-angle", "0"],
        vec!["--max-angle", "91"],
        vec!["--max-angle", "-5"],
        vec!["--rim-margin", "-1"],
        vec!["--rim-margin", "NaN"],
        vec!["--rim-margin", "1001"],
        vec!["--p-max", "inf"],
        vec!["--output-size", "0x10"],
        vec!["--quality", "0"],
        vec!["--no-such-option"],
    ] {
        let mut a = vec!["correct", "a.png"];
        a.extend(&args);
        let r = run_in(d.path(), &a, &[]);
        assert_eq!(r.code, 2, "{args:?}: {}", r.stderr);
        assert!(!r.stderr.contains("corrected"), "{args:?}: nothing processed: {}", r.stderr);
        assert!(r.stderr.lines().count() <= 8, "{args:?}: short: {}", r.stderr);
    }
    assert_eq!(files(d.path()), vec!["a.png"]);
    // No inputs at all.
    assert_eq!(run_in(d.path(), &["correct"], &[]).code, 2);
}

#[test]
fn bad_model_files_are_rejected() {
    let d = tempdir();
    let p = d.path();
    save(&photo(9), &p.join("a.png"));
    std::fs::write(p.join("garbage.json"), b"{not json").unwrap();
    std::fs::write(p.join("fisheye.json"), br#"{"type":"fisheye","k1":0,"k2":0,"cx":1,"cy":1}"#).unwrap();
    std::fs::write(p.join("folded.json"), br#"{"width":320,"height":240,"model":{"type":"polynomial","k1":-1e-4,"k2":0,"cx":160,"cy":120}}"#).unwrap();
    std::fs::write(p.join("folded-bare.json"), br#"{"type":"polynomial","k1":-1e-4,"k2":0,"cx":160,"cy":120}"#).unwrap();
    for (f, why) in [("garbage.json", "not JSON"), ("fisheye.json", "unknown variant"), ("folded.json", "not invertible"), ("missing.json", "No such file")] {
        let r = run_in(p, &["apply", "--model", f, "a.png"], &[]);
        assert_eq!(r.code, 2, "{f}: {}", r.stderr);
        assert!(r.stderr.contains(f) && r.stderr.contains(why), "{f}: {}", r.stderr);
    }
    if gpu().is_some() {
        // Without a recorded size, invertibility is known per image: that image fails.
        let r = run_in(p, &["apply", "--model", "folded-bare.json", "a.png"], &[]);
        assert_eq!(r.code, 1, "{}", r.stderr);
        assert!(r.stderr.contains("a.png: ") && r.stderr.contains("not invertible"), "{}", r.stderr);
    }
    assert!(!files(p).iter().any(|f| f.contains("corrected")));
}

#[test]
fn a_rerun_over_finished_outputs_fails_before_reading_its_inputs() {
    if gpu().is_none() {
        return;
    }
    let d = tempdir();
    let p = d.path();
    save(&photo(10), &p.join("a.png"));
    let r = run_in(p, &["correct", "a.png"], &[]);
    assert_eq!(r.code, 0, "{}", r.stderr);
    let before = std::fs::read(p.join("a_corrected.png")).unwrap();
    // The input is now unreadable: a rerun that read (or estimated) it first would fail for that.
    std::fs::write(p.join("a.png"), b"not a png").unwrap();
    let r = run_in(p, &["correct", "--json", "a.png"], &[]);
    assert_eq!(r.code, 1, "{}", r.stderr);
    assert!(r.stdout.contains("a.json exists (use --force to overwrite, --skip-existing to skip)"), "{}", r.stdout);
    assert_eq!(std::fs::read(p.join("a_corrected.png")).unwrap(), before);
    // --skip-existing skips it, and --force reads it (and fails for what it is).
    let r = run_in(p, &["correct", "--skip-existing", "a.png"], &[]);
    assert_eq!(r.code, 0, "{}", r.stderr);
    let r = run_in(p, &["correct", "--force", "a.png"], &[]);
    assert_eq!(r.code, 1);
    assert!(!r.stderr.contains("exists"), "{}", r.stderr);
    assert_eq!(std::fs::read(p.join("a_corrected.png")).unwrap(), before);
}

#[test]
fn outputs_are_atomic_never_clobbered_and_never_the_input() {
    if gpu().is_none() {
        return;
    }
    let d = tempdir();
    let p = d.path();
    save(&photo(10), &p.join("a.png"));
    let r = run_in(p, &["correct", "a.png", "--diagnostics"], &[]);
    assert_eq!(r.code, 0, "{}", r.stderr);
    assert_eq!(files(p), vec!["a.json", "a.png", "a_corrected.png", "a_edges.png", "a_lines.png"]);
    let first = std::fs::read(p.join("a_corrected.png")).unwrap();
    // Again: the outputs exist, so this input fails and nothing changes.
    std::fs::write(p.join("a_corrected.png"), b"keep me").unwrap();
    let r = run_in(p, &["correct", "a.png"], &[]);
    assert_eq!(r.code, 1);
    assert!(r.stderr.contains("exists (use --force"), "{}", r.stderr);
    assert_eq!(std::fs::read(p.join("a_corrected.png")).unwrap(), b"keep me");
    // --force replaces them, byte-identical to the first run.
    let r = run_in(p, &["correct", "a.png", "--force"], &[]);
    assert_eq!(r.code, 0, "{}", r.stderr);
    assert_eq!(std::fs::read(p.join("a_corrected.png")).unwrap(), first);
    // No temporary file is left behind.
    assert!(!files(p).iter().any(|f| f.starts_with(".straighten-")), "{:?}", files(p));
    // An output that is the input (here through a link) is refused, even with --force.
    std::fs::remove_file(p.join("a_corrected.png")).unwrap();
    std::os::unix::fs::symlink("a.png", p.join("a_corrected.png")).unwrap();
    let r = run_in(p, &["correct", "a.png", "--force"], &[]);
    assert_eq!(r.code, 1);
    assert!(r.stderr.contains("refusing to overwrite the input"), "{}", r.stderr);
    assert!(image::open(p.join("a.png")).is_ok(), "input intact");
}

#[test]
fn a_batch_goes_on_after_failures_and_reports_in_order() {
    if gpu().is_none() {
        return;
    }
    let d = tempdir();
    let p = d.path();
    for i in 0..4 {
        save(&photo(20 + i), &p.join(format!("img{i}.png")));
    }
    std::fs::write(p.join("img1.png"), b"broken").unwrap();
    let r = run_in(p, &["correct", "--json", "img0.png", "img1.png", "img2.png", "img3.png", "missing.png"], &[]);
    assert_eq!(r.code, 1);
    assert!(r.stderr.contains("3 corrected, 2 failed"), "{}", r.stderr);
    let inputs: Vec<String> = r.stdout.lines().map(|l| serde_json::from_str::<serde_json::Value>(l).unwrap()["input"].as_str().unwrap().to_string()).collect();
    assert_eq!(inputs, ["img0.png", "img1.png", "img2.png", "img3.png", "missing.png"]);
}

#[test]
fn no_adapter_says_how_to_get_one() {
    let d = tempdir();
    save(&photo(11), &d.path().join("a.png"));
    let hide = [
        ("VK_ICD_FILENAMES", "/nonexistent.json"),
        ("VK_DRIVER_FILES", "/nonexistent.json"),
        ("__EGL_VENDOR_LIBRARY_FILENAMES", "/nonexistent.json"),
        ("WGPU_BACKEND", ""),
    ];
    // A device asked for (here a stage on the GPU; `auto` on a machine without a GPU needs none).
    let r = run_in(d.path(), &["correct", "a.png", "--voter", "gpu"], &hide);
    assert_eq!(r.code, 1, "{}", r.stderr);
    assert!(r.stderr.contains("no GPU adapter found") && r.stderr.contains("mesa-vulkan-drivers"), "{}", r.stderr);
    assert_eq!(files(d.path()), vec!["a.png"]);
    // Without a GPU, `auto` needs no driver at all: every stage runs on the CPU.
    if !straighten::gpu::gpu_visible() {
        let r = run_in(d.path(), &["correct", "-v", "a.png"], &hide);
        assert_eq!(r.code, 0, "{}", r.stderr);
        assert!(r.stderr.contains("adapter: none (no device"), "{}", r.stderr);
        assert_eq!(files(d.path()), vec!["a.json", "a.png", "a_corrected.png"]);
    }
}

/// `--backend cpu`: no device, every stage on the CPU, the same model as the CPU stages on a
/// device; a stage asked of the GPU with it is refused before any work, with the reason and no
/// output.
#[test]
fn the_cpu_backend_runs_without_a_device() {
    let Some(_) = gpu() else { return };
    let d = tempdir();
    save(&photo(12), &d.path().join("a.png"));
    let cpu = run_in(d.path(), &["estimate", "-v", "--json", "--backend", "cpu", "a.png"], &[]);
    assert_eq!(cpu.code, 0, "{}", cpu.stderr);
    assert!(cpu.stderr.contains("adapter: none (no device: every stage runs natively on the CPU)"), "{}", cpu.stderr);
    // Every stage on the CPU under `auto` (on a device where this machine has a GPU).
    let device = run_in(d.path(), &["estimate", "--json", "--voter", "cpu", "--remap", "cpu", "--gradient", "cpu", "a.png"], &[("WGPU_BACKEND", "")]);
    assert_eq!(device.code, 0, "{}", device.stderr);
    let model = |s: &str| serde_json::from_str::<serde_json::Value>(s.trim()).unwrap()["model"].clone();
    assert_eq!(model(&cpu.stdout), model(&device.stdout));
    let r = run_in(d.path(), &["correct", "--backend", "cpu", "--voter", "gpu", "a.png"], &[]);
    assert_eq!(r.code, 1, "{}", r.stderr);
    assert!(r.stderr.contains("needs a device, and this corrector has none"), "{}", r.stderr);
    assert_eq!(files(d.path()), vec!["a.png"]);
}

#[test]
fn help_documents_the_exit_status() {
    let d = tempdir();
    let r = run_in(d.path(), &["--help"], &[]);
    assert_eq!(r.code, 0);
    assert!(r.stdout.contains("Exit status") && r.stdout.contains("usage error") && r.stdout.contains("130, 143") && r.stdout.contains("141"), "{}", r.stdout);
}

/// Without XDG_RUNTIME_DIR the CLI gives Mesa a private runtime directory for the run; it must
/// be gone afterwards however the run ends (help and usage errors exit inside clap).
#[test]
fn no_run_leaves_a_runtime_directory_behind() {
    let d = tempdir();
    let tmp = tempdir();
    for (args, code) in [(vec!["--help"], 0), (vec!["correct", "a.png", "--p-min", "2", "--p-max", "1"], 2), (vec!["estimate", "missing.png"], 1)] {
        let o = Command::new(BIN).current_dir(d.path()).args(&args).env_remove("XDG_RUNTIME_DIR").env("TMPDIR", tmp.path()).output().unwrap();
        assert_eq!(o.status.code(), Some(code), "{args:?}: {}", String::from_utf8_lossy(&o.stderr));
        assert_eq!(files(tmp.path()), Vec::<String>::new(), "{args:?} left a directory in TMPDIR");
    }
}
