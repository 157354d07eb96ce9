//! The scheduler run in-process with doubles of the device and of its decoder and writer
//! stages: a lost device is replaced and the batch goes on; a panic on any thread or a failure
//! fails only its image; outcomes come in input order.

use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicUsize;
use std::sync::Arc;
use std::time::Duration;

use image::DynamicImage;

use straighten::{BackendChoice, CorrectParams, Error, Estimate, EstimateParams, JointEstimate, RemapPlan, VoterChoice};

use super::engine::double::LosingDevices;
use super::engine::{Devices, Engine, Gpu};
use super::error::Cause;
use super::inputs::Input;
use super::names::plan;
use super::report::Log;
use super::scheduler::{Files, Stages, WriteJob};
use super::tasks::images::{ApplyTask, CorrectTask, EstimateTask};
use super::tasks::{run_batch, run_batch_with, Batch, ExportSpec, Exports};
use super::write::{stage, Protected};

fn gpu() -> Option<Gpu> {
    // Mesa's software drivers complain on stderr without a runtime directory.
    if std::env::var_os("XDG_RUNTIME_DIR").is_none() {
        let dir = std::env::temp_dir().join("straighten-unit-tests-xdg");
        if std::fs::create_dir_all(&dir).is_ok() {
            use std::os::unix::fs::PermissionsExt;
            let _ = std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(0o700));
            std::env::set_var("XDG_RUNTIME_DIR", &dir);
        }
    }
    let gpu = Gpu { backend: BackendChoice::Auto, voter: VoterChoice::Auto, remap: straighten::RemapChoice::Auto, gradient: straighten::GradientChoice::Auto };
    match gpu.open() {
        Ok(_) => Some(gpu),
        Err(e) if std::env::var("STRAIGHTEN_REQUIRE_GPU").is_ok_and(|v| v == "1") => panic!("STRAIGHTEN_REQUIRE_GPU=1 but no adapter: {e}"),
        Err(e) => {
            eprintln!("skipped: no GPU adapter ({e})");
            None
        }
    }
}

fn inputs(paths: &[PathBuf]) -> Vec<Input> {
    paths.iter().map(|p| Input { path: p.clone(), relative_dir: PathBuf::new() }).collect()
}

fn batch(paths: &[PathBuf], json: bool, verb: &'static str) -> Batch {
    Batch {
        planned: plan(&inputs(paths), None),
        inputs: super::write::Protected::new(paths.iter().map(PathBuf::as_path)),
        list_errors: Vec::new(),
        duplicates: Vec::new(),
        json,
        skip_existing: false,
        results_on_stdout: false,
        verb,
    }
}

fn no_exports() -> Exports {
    Exports::new(&ExportSpec::default(), CorrectParams::default(), &Log::captured().0).unwrap()
}

/// The example photo at half size, saved `n` times in `dir`.
fn photos(dir: &Path, n: usize) -> Vec<PathBuf> {
    let img = image::open(concat!(env!("CARGO_MANIFEST_DIR"), "/examples/building.png")).unwrap();
    let small = img.resize_exact(img.width() / 2, img.height() / 2, image::imageops::FilterType::Triangle);
    (0..n)
        .map(|i| {
            let p = dir.join(format!("f{i}.png"));
            small.save(&p).unwrap();
            p
        })
        .collect()
}

#[test]
fn a_lost_device_is_replaced_and_the_batch_goes_on() {
    let Some(gpu) = gpu() else { return };
    let d = tempfile::tempdir().unwrap();
    let paths = photos(d.path(), 3);
    for jobs in [3, 1] {
        for i in 0..3 {
            let _ = std::fs::remove_file(d.path().join(format!("f{i}_corrected.png")));
            let _ = std::fs::remove_file(d.path().join(format!("f{i}.json")));
        }
        // The second call to the device destroys it, as a driver reset would. The kernels are
        // chosen, so that the device is used (a CPU adapter's native paths would not notice).
        let gpu = Gpu { remap: straighten::RemapChoice::Gpu, gradient: straighten::GradientChoice::Gpu, ..gpu };
        let devices = LosingDevices { gpu, lose_at: 1, calls: Arc::new(AtomicUsize::new(0)) };
        let (log, printed) = Log::captured();
        let task = CorrectTask {
            // The gate is not what this test is about: the half-size example is uncertain at
            // its corners (25 % of the diagonal), near the default bound.
            params: {
                let mut p = EstimateParams::default();
                p.max_uncertainty_px = Some(f64::INFINITY);
                p
            },
            correct: CorrectParams::default(),
            diagnostics: false,
            exports: no_exports(),
            force: false,
            quality: 95,
            timings: false,
        };
        let start = std::time::Instant::now();
        let code = run_batch(&task, batch(&paths, false, "corrected"), &devices, jobs, &log);
        assert!(start.elapsed().as_secs() < 120, "never hangs");
        let err = printed.lock().unwrap().err.clone();
        // The loss is reported, the images in flight are done again on a new device, and every
        // image is corrected.
        assert!(err.contains("the GPU device was lost; continuing on a new device"), "{err}");
        assert_eq!(format!("{code:?}"), format!("{:?}", std::process::ExitCode::SUCCESS), "{err}");
        assert!(err.contains("3 corrected, 0 failed"), "{err}");
        assert!((0..3).all(|i| d.path().join(format!("f{i}_corrected.png")).exists()));
    }
}

/// A device that panics on the image 41 pixels wide and fails the others.
struct Panicky;

impl Engine for Panicky {
    fn estimate(&self, image: &DynamicImage, _: &EstimateParams) -> Result<Estimate, Error> {
        if image.width() == 41 {
            panic!("double: boom");
        }
        Err(Error::EstimationFailed { reason: "double: no lines".into() })
    }
    fn estimate_joint(&self, _: &[&DynamicImage], _: &EstimateParams) -> Result<JointEstimate, Error> {
        Err(Error::EstimationFailed { reason: "double: no lines".into() })
    }
    fn correct(&self, _: &DynamicImage, _: &RemapPlan) -> Result<(DynamicImage, Option<Duration>), Error> {
        Err(Error::EstimationFailed { reason: "double: cannot correct".into() })
    }
    fn describe(&self) -> String {
        "double".into()
    }
}

struct PanickyDevices;

impl Devices for PanickyDevices {
    fn open(&self) -> Result<Arc<dyn Engine>, Error> {
        Ok(Arc::new(Panicky))
    }
}

#[test]
fn a_panic_fails_only_its_image_and_outcomes_keep_input_order() {
    let d = tempfile::tempdir().unwrap();
    let paths: Vec<PathBuf> = (0..4)
        .map(|i| {
            let p = d.path().join(format!("i{i}.png"));
            DynamicImage::ImageLuma8(image::GrayImage::new(40 + i, 30)).save(&p).unwrap();
            p
        })
        .collect();
    let (log, printed) = Log::captured();
    let task = EstimateTask { params: EstimateParams::default(), exports: no_exports(), force: false, timings: false };
    let code = run_batch(&task, batch(&paths, true, "estimated"), &PanickyDevices, 1, &log);
    assert_eq!(format!("{code:?}"), format!("{:?}", std::process::ExitCode::from(1)));
    let p = printed.lock().unwrap().clone();
    let lines: Vec<serde_json::Value> = p.out.lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    let shown: Vec<String> = paths.iter().map(|p| p.display().to_string()).collect();
    assert_eq!(lines.iter().map(|l| l["input"].as_str().unwrap().to_string()).collect::<Vec<_>>(), shown);
    assert!(lines.iter().all(|l| l["failed"] == true));
    assert!(lines[1]["reason"].as_str().unwrap().contains("internal error (please report): double: boom"), "{:?}", lines[1]);
    assert_eq!(lines[2]["reason"], "double: no lines");
    assert!(p.err.contains("0 estimated, 4 failed"), "{}", p.err);
}

/// A device whose correction gives the image back as it is.
struct Identity;

impl Engine for Identity {
    fn estimate(&self, _: &DynamicImage, _: &EstimateParams) -> Result<Estimate, Error> {
        Err(Error::EstimationFailed { reason: "double: no lines".into() })
    }
    fn estimate_joint(&self, _: &[&DynamicImage], _: &EstimateParams) -> Result<JointEstimate, Error> {
        Err(Error::EstimationFailed { reason: "double: no lines".into() })
    }
    fn correct(&self, image: &DynamicImage, _: &RemapPlan) -> Result<(DynamicImage, Option<Duration>), Error> {
        Ok((image.clone(), None))
    }
    fn describe(&self) -> String {
        "identity double".into()
    }
}

struct IdentityDevices;

impl Devices for IdentityDevices {
    fn open(&self) -> Result<Arc<dyn Engine>, Error> {
        Ok(Arc::new(Identity))
    }
}

/// The binary's stages, except that decoding `decoder_panics_on` panics, and writing the outputs
/// of an input whose files include `writer_panics_on` panics once they are staged (temporary
/// files on disk).
struct PanickyStages {
    decoder_panics_on: PathBuf,
    writer_panics_on: PathBuf,
}

impl Stages for PanickyStages {
    fn decode(&self, path: &Path) -> Result<straighten::io::Decoded, Cause> {
        if path == self.decoder_panics_on {
            panic!("double: decoder boom");
        }
        Files.decode(path)
    }
    fn write(&self, job: &WriteJob, inputs: &Protected) -> Result<Vec<PathBuf>, Cause> {
        if job.files.iter().any(|f| f.path == self.writer_panics_on) {
            let staged: Vec<_> = job.files.iter().map(|f| stage(&f.path, b"half written")).collect::<Result<_, _>>()?;
            assert!(!staged.is_empty());
            panic!("double: writer boom");
        }
        Files.write(job, inputs)
    }
}

#[test]
fn a_panic_on_a_decoder_or_a_writer_thread_fails_only_its_image() {
    let d = tempfile::tempdir().unwrap();
    let paths: Vec<PathBuf> = (0..6)
        .map(|i| {
            let p = d.path().join(format!("i{i}.png"));
            DynamicImage::ImageLuma8(image::GrayImage::from_fn(40, 30, |x, y| image::Luma([(x * 5 + y * 3 + i as u32) as u8]))).save(&p).unwrap();
            p
        })
        .collect();
    let stages = PanickyStages { decoder_panics_on: paths[1].clone(), writer_panics_on: d.path().join("i4_corrected.png") };
    for jobs in [1, 3] {
        for i in 0..6 {
            let _ = std::fs::remove_file(d.path().join(format!("i{i}_corrected.png")));
        }
        let (log, printed) = Log::captured();
        let model = straighten::DistortionModel::identity(straighten::ModelKind::Division, 19.5, 14.5);
        let task = ApplyTask {
            model: straighten::summary::ModelFile { model, size: None },
            model_path: d.path().join("m.json"),
            correct: CorrectParams::default(),
            force: false,
            quality: 95,
            timings: false,
            plans: std::sync::Mutex::new(std::collections::HashMap::new()),
        };
        let start = std::time::Instant::now();
        let code = run_batch_with(&task, batch(&paths, true, "corrected"), &IdentityDevices, &stages, jobs, &log);
        assert!(start.elapsed().as_secs() < 60, "never hangs");
        let p = printed.lock().unwrap().clone();
        assert_eq!(format!("{code:?}"), format!("{:?}", std::process::ExitCode::from(1)), "{}", p.err);
        // One line per input, in input order; the two panics are failures with their reason.
        let lines: Vec<serde_json::Value> = p.out.lines().map(|l| serde_json::from_str(l).unwrap()).collect();
        let shown: Vec<String> = paths.iter().map(|p| p.display().to_string()).collect();
        assert_eq!(lines.iter().map(|l| l["input"].as_str().unwrap().to_string()).collect::<Vec<_>>(), shown, "{}", p.err);
        for (i, l) in lines.iter().enumerate() {
            match i {
                1 => assert_eq!(l["reason"], "internal error (please report): double: decoder boom", "{l}"),
                4 => assert_eq!(l["reason"], "internal error (please report): double: writer boom", "{l}"),
                _ => assert!(l["failed"].is_null() && l["outputs"].is_array(), "{l}"),
            }
        }
        assert!(p.err.contains("i1.png: internal error (please report): double: decoder boom"), "{}", p.err);
        assert!(p.err.contains("i4.png: internal error (please report): double: writer boom"), "{}", p.err);
        assert!(p.err.contains("4 corrected, 2 failed"), "{}", p.err);
        // The other images are written, the panicking ones not, and no temporary file is left.
        let mut left: Vec<String> = std::fs::read_dir(d.path()).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
        left.sort();
        let mut want: Vec<String> = (0..6).map(|i| format!("i{i}.png")).chain([0, 2, 3, 5].map(|i| format!("i{i}_corrected.png"))).collect();
        want.sort();
        assert_eq!(left, want, "jobs {jobs}");
    }
}
