//! The scheduler run in-process with doubles of the device: a lost device is replaced and the
//! batch goes on; a panic or a failure fails only its image; outcomes come in input order.

use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicUsize;
use std::sync::Arc;
use std::time::Duration;

use image::DynamicImage;

use straighten::{BackendChoice, CorrectParams, Error, Estimate, EstimateParams, JointEstimate, RemapPlan, VoterChoice};

use super::engine::double::LosingDevices;
use super::engine::{Devices, Engine, Gpu};
use super::inputs::Input;
use super::names::plan;
use super::report::Log;
use super::tasks::images::{CorrectTask, EstimateTask};
use super::tasks::{run_batch, Batch, ExportSpec, Exports};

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
    let gpu = Gpu { backend: BackendChoice::Auto, voter: VoterChoice::Auto };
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
        // The second call to the device destroys it, as a driver reset would.
        let devices = LosingDevices { gpu, lose_at: 1, calls: Arc::new(AtomicUsize::new(0)) };
        let (log, printed) = Log::captured();
        let task = CorrectTask {
            // The gate is not what this test is about: the half-size example is uncertain at
            // its corners (25 % of the diagonal), near the default bound.
            params: EstimateParams { max_uncertainty_px: Some(f64::INFINITY), ..EstimateParams::default() },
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
