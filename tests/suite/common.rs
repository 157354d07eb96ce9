//! Shared helpers: the GPU, seeded random numbers, synthetic scenes rendered through a known
//! distortion, and the command line run as a process.

use std::io::Read;
use std::path::Path;
use std::process::{Command, Stdio};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

use image::{DynamicImage, GrayImage, Luma};
use straighten::model::ModelKind;
use straighten::{Corrector, DistortionModel};

/// The corrector shared by the tests of this process, or `None` (test skipped) when there is no
/// adapter and `STRAIGHTEN_REQUIRE_GPU` is not set.
pub fn gpu() -> Option<&'static Corrector> {
    static GPU: OnceLock<Result<Corrector, String>> = OnceLock::new();
    let c = GPU.get_or_init(|| {
        // Mesa's software drivers complain on stderr without a runtime directory.
        if std::env::var_os("XDG_RUNTIME_DIR").is_none() {
            // One directory in the build tree, reused by every run (nothing left in /tmp).
            let dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("xdg-runtime");
            if std::fs::create_dir_all(&dir).is_ok() {
                use std::os::unix::fs::PermissionsExt;
                let _ = std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(0o700));
                // SAFETY: set once, before any thread of this test reads the environment.
                unsafe { std::env::set_var("XDG_RUNTIME_DIR", &dir) };
            }
        }
        Corrector::on_device(straighten::BackendChoice::Auto).map_err(|e| e.to_string())
    });
    match c {
        Ok(c) => Some(c),
        Err(e) => {
            if std::env::var("STRAIGHTEN_REQUIRE_GPU").is_ok_and(|v| v == "1") {
                panic!("STRAIGHTEN_REQUIRE_GPU=1 but no adapter: {e}");
            }
            eprintln!("skipped: no GPU adapter ({e})");
            None
        }
    }
}

pub use crate::rng::Rng;

/// A scene in undistorted coordinates: grey level at a point, and its straight lines (as pairs of
/// points) for measuring straightness.
pub trait Scene {
    fn value(&self, x: f64, y: f64) -> f64;
    fn lines(&self) -> Vec<([f64; 2], [f64; 2])>;
}

/// A checkerboard of `cell`-pixel squares over the whole plane, its edges the lines.
pub struct Checkerboard {
    pub cell: f64,
    pub origin: [f64; 2],
    pub extent: f64,
}

impl Scene for Checkerboard {
    fn value(&self, x: f64, y: f64) -> f64 {
        let i = ((x - self.origin[0]) / self.cell).floor() as i64;
        let j = ((y - self.origin[1]) / self.cell).floor() as i64;
        if (i + j).rem_euclid(2) == 0 {
            40.0
        } else {
            210.0
        }
    }
    fn lines(&self) -> Vec<([f64; 2], [f64; 2])> {
        let mut v = Vec::new();
        let n = (self.extent / self.cell).ceil() as i64;
        for k in -n..=n {
            let x = self.origin[0] + k as f64 * self.cell;
            let y = self.origin[1] + k as f64 * self.cell;
            v.push(([x, -self.extent], [x, self.extent]));
            v.push(([-self.extent, y], [self.extent, y]));
        }
        v
    }
}

/// A facade: rows of dark windows (rectangles) on a light wall, with a cornice, and clutter
/// (discs and random short strokes) that is not straight.
pub struct Facade {
    pub windows: Vec<[f64; 4]>,
    pub cornices: Vec<[f64; 4]>,
    pub discs: Vec<[f64; 3]>,
}

impl Facade {
    pub fn new(width: f64, height: f64, seed: u64) -> Self {
        let mut rng = Rng::new(seed);
        let mut windows = Vec::new();
        let (m, n) = (9, 6);
        let margin_x = -0.25 * width;
        let margin_y = -0.25 * height;
        let sx = 1.5 * width / m as f64;
        let sy = 1.5 * height / n as f64;
        for i in 0..m {
            for j in 0..n {
                let x0 = margin_x + i as f64 * sx + 0.2 * sx;
                let y0 = margin_y + j as f64 * sy + 0.25 * sy;
                windows.push([x0, y0, x0 + 0.55 * sx, y0 + 0.5 * sy]);
            }
        }
        let cornices = (0..n + 1)
            .map(|j| {
                let y = margin_y + j as f64 * sy + 0.05 * sy;
                [-width, y, 2.0 * width, y + 0.06 * sy]
            })
            .collect();
        let discs = (0..25).map(|_| [rng.range(0.0, width), rng.range(0.0, height), rng.range(4.0, 18.0)]).collect();
        Facade { windows, cornices, discs }
    }
}

impl Scene for Facade {
    fn value(&self, x: f64, y: f64) -> f64 {
        for d in &self.discs {
            if (x - d[0]).hypot(y - d[1]) < d[2] {
                return 120.0 + 60.0 * ((x * 0.3).sin() * (y * 0.2).cos());
            }
        }
        for w in &self.windows {
            if x >= w[0] && x < w[2] && y >= w[1] && y < w[3] {
                return 35.0;
            }
        }
        for c in &self.cornices {
            if y >= c[1] && y < c[3] {
                return 80.0;
            }
        }
        200.0
    }
    fn lines(&self) -> Vec<([f64; 2], [f64; 2])> {
        let mut v = Vec::new();
        for w in &self.windows {
            v.push(([w[0], w[1]], [w[2], w[1]]));
            v.push(([w[0], w[3]], [w[2], w[3]]));
            v.push(([w[0], w[1]], [w[0], w[3]]));
            v.push(([w[2], w[1]], [w[2], w[3]]));
        }
        for c in &self.cornices {
            v.push(([c[0], c[1]], [c[2], c[1]]));
            v.push(([c[0], c[3]], [c[2], c[3]]));
        }
        v
    }
}

/// The distorted position of an undistorted point (inverse of `model.undistort`), by Newton on
/// the radius.
pub fn distort(model: &DistortionModel, ux: f64, uy: f64, r_max: f64) -> Option<[f64; 2]> {
    let (dx, dy) = (ux - model.cx, uy - model.cy);
    let rh = dx.hypot(dy);
    if rh == 0.0 {
        return Some([ux, uy]);
    }
    let r = model.inverse_radial(rh, rh.min(r_max), 0.0, r_max + 2.0)?;
    let f = r / rh;
    Some([model.cx + dx * f, model.cy + dy * f])
}

/// Render `scene` as seen through `model` (the distorted image, which `model` corrects), with
/// 4×4 supersampling and a little seeded noise.
pub fn render(scene: &dyn Scene, model: &DistortionModel, width: u32, height: u32, seed: u64) -> DynamicImage {
    render_with(scene, model, width, height, seed, 4)
}

/// [`render`] with `S`×`S` supersampling.
pub fn render_with(scene: &dyn Scene, model: &DistortionModel, width: u32, height: u32, seed: u64, supersample: usize) -> DynamicImage {
    let mut rng = Rng::new(seed);
    let mut img = GrayImage::new(width, height);
    let s_ = supersample.max(1);
    #[allow(non_snake_case)]
    let S = s_;
    for y in 0..height {
        for x in 0..width {
            let mut acc = 0.0;
            for sy in 0..S {
                for sx in 0..S {
                    let px = x as f64 - 0.5 + (sx as f64 + 0.5) / S as f64;
                    let py = y as f64 - 0.5 + (sy as f64 + 0.5) / S as f64;
                    let (ux, uy) = model.undistort(px, py);
                    acc += scene.value(ux, uy);
                }
            }
            let v = acc / (S * S) as f64 + rng.range(-2.0, 2.0);
            img.put_pixel(x, y, Luma([v.round().clamp(0.0, 255.0) as u8]));
        }
    }
    DynamicImage::ImageLuma8(img)
}

/// How straight `estimate` makes the scene's true lines: sample each line, keep the samples whose
/// distorted position lies in the image, correct them with `estimate`, fit a line per true line
/// and return the RMS distance (in pixels of the estimate's undistorted frame) and the number of
/// lines measured.
pub fn straightness(scene: &dyn Scene, truth: &DistortionModel, estimate: &DistortionModel, width: u32, height: u32) -> (f64, usize) {
    let r_max = truth.r_max(width, height);
    let mut sum = 0.0;
    let mut count = 0usize;
    let mut lines = 0;
    for (a, b) in scene.lines() {
        let mut pts = Vec::new();
        let len = (b[0] - a[0]).hypot(b[1] - a[1]);
        let n = (len / 2.0).ceil() as usize;
        for i in 0..=n {
            let t = i as f64 / n as f64;
            let (ux, uy) = (a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1]));
            let Some(d) = distort(truth, ux, uy, r_max) else { continue };
            if d[0] < 2.0 || d[1] < 2.0 || d[0] > f64::from(width) - 3.0 || d[1] > f64::from(height) - 3.0 {
                continue;
            }
            let (cx, cy) = estimate.undistort(d[0], d[1]);
            pts.push(glam::DVec2::new(cx, cy));
        }
        if pts.len() < 20 {
            continue;
        }
        let (_, ss) = straighten::lines::LineEquation::fit(pts.iter().copied()).expect("fit");
        sum += ss;
        count += pts.len();
        lines += 1;
    }
    ((sum / count.max(1) as f64).sqrt(), lines)
}

/// `args` with the gate of the estimate disabled (`--max-uncertainty inf`) for `correct` and
/// `estimate`: the tests that use it are about the batch machinery, and their small synthetic
/// photos have centres the default gate finds too uncertain (the gate itself is tested in
/// `trust`).
pub fn ungated<S: AsRef<str>>(args: &[S]) -> Vec<String> {
    let mut v: Vec<String> = args.iter().map(|a| a.as_ref().to_string()).collect();
    if matches!(v.first().map(String::as_str), Some("correct" | "estimate")) && !v.iter().any(|a| a == "--max-uncertainty") {
        v.splice(1..1, ["--max-uncertainty".to_string(), "inf".to_string()]);
    }
    v
}

/// The command line under test.
pub const BIN: &str = env!("CARGO_BIN_EXE_straighten");

/// What a process printed, and its exit status (`None`: killed by a signal, or by [`run_for`]'s
/// limit).
pub struct Run {
    pub code: Option<i32>,
    pub stdout: String,
    pub stderr: String,
}

/// The command line with `args` (through [`ungated`]) in `dir`, standard input closed; more
/// environment can be set before it is given to [`output_of`].
pub fn command(dir: &Path, args: &[&str]) -> Command {
    let mut c = Command::new(BIN);
    c.current_dir(dir).args(ungated(args));
    c
}

/// Run `cmd` to its end, reading both streams as it runs; killed (and `code` None) after `limit`.
/// A panic message on stderr fails the test: no input may make the program panic.
pub fn output_of(mut cmd: Command, limit: Duration) -> Run {
    let mut child = cmd.stdin(Stdio::null()).stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().unwrap();
    let (mut out, mut err) = (child.stdout.take().unwrap(), child.stderr.take().unwrap());
    let o = std::thread::spawn(move || {
        let mut s = Vec::new();
        let _ = out.read_to_end(&mut s);
        s
    });
    let e = std::thread::spawn(move || {
        let mut s = Vec::new();
        let _ = err.read_to_end(&mut s);
        s
    });
    let start = Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break Some(s);
        }
        if start.elapsed() > limit {
            let _ = child.kill();
            let _ = child.wait();
            break None;
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    let r = Run {
        code: status.and_then(|s| s.code()),
        stdout: String::from_utf8_lossy(&o.join().unwrap()).into_owned(),
        stderr: String::from_utf8_lossy(&e.join().unwrap()).into_owned(),
    };
    assert!(!r.stderr.contains("panicked"), "no panic: {}", r.stderr);
    r
}

/// Run the command line in `dir`; killed (and `code` None) after `limit`.
pub fn run_for(dir: &Path, args: &[&str], limit: Duration) -> Run {
    output_of(command(dir, args), limit)
}

/// Run the command line in `dir`, killed if it hangs (5 minutes: far beyond any test's batch,
/// even on a loaded machine).
pub fn run(dir: &Path, args: &[&str]) -> Run {
    run_for(dir, args, Duration::from_secs(300))
}

/// The distortion of [`photo`]: a strong barrel, its centre off the image centre.
pub fn photo_truth() -> DistortionModel {
    DistortionModel::from_normalized(ModelKind::Division, 0.6, 0.08, 165.0, 118.0, 320, 240)
}

/// A small distorted facade (320×240), the kind of photo that has a model.
pub fn photo(seed: u64) -> DynamicImage {
    render(&Facade::new(320.0, 240.0, seed), &photo_truth(), 320, 240, seed)
}

/// Every file under `dir`, relative to it, sorted.
pub fn tree(dir: &Path) -> Vec<String> {
    let mut v = Vec::new();
    fn walk(base: &Path, d: &Path, v: &mut Vec<String>) {
        let Ok(entries) = std::fs::read_dir(d) else { return };
        for e in entries {
            let p = e.unwrap().path();
            if p.is_dir() {
                walk(base, &p, v);
            } else {
                v.push(p.strip_prefix(base).unwrap().display().to_string());
            }
        }
    }
    walk(dir, dir, &mut v);
    v.sort();
    v
}
