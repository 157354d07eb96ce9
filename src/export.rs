//! Exchanging the model with other tools: STMaps (Nuke, Natron, Resolve), COLMAP, OpenCV
//! (pinhole and fisheye), Lensfun and Hugin.
//!
//! Our model maps a distorted pixel to its undistorted position (unit scale at the centre).
//! Those tools map the other way, from undistorted (normalised) coordinates to distorted ones,
//! with their own normalisation. Where the target model can represent ours exactly it is
//! converted; otherwise it is fitted by least squares over the image's radii, and every export
//! reports its residual, measured on a grid of points over the whole image: each distorted pixel
//! is undistorted with our model and distorted again with the exported one.

use glam::DVec2;
use serde::Serialize;

use crate::correct::RemapPlan;
use crate::error::{Error, Result};
use crate::model::{DistortionModel, ModelKind};
use crate::params::CorrectParams;

/// Target of an export.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum ExportFormat {
    /// A pair of 32-bit float EXR maps of source coordinates: undistort and redistort.
    Stmap,
    /// A line of COLMAP's `cameras.txt`.
    Colmap,
    /// OpenCV camera matrix and distortion coefficients (k1, k2, p1, p2, k3, k4, k5, k6) as
    /// YAML for `cv::FileStorage`.
    Opencv,
    /// OpenCV's fisheye model (k1–k4) for a stated focal length, as YAML.
    OpencvFisheye,
    /// A Lensfun database entry (ptlens and poly5 models).
    Lensfun,
    /// Hugin's lens parameters a, b, c, d, e.
    Hugin,
}

/// Options of an export.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ExportOptions {
    /// Focal length in pixels for the pinhole models (COLMAP, OpenCV). Default: 1.2 × the larger
    /// image side, COLMAP's prior for an unknown camera. The distortion is exact or fitted for
    /// whatever focal length is given.
    pub focal_px: Option<f64>,
    /// Focal length of the lens in millimetres, recorded in the Lensfun entry.
    pub focal_mm: Option<f64>,
    /// Framing of the corrected image the STMaps refer to.
    pub correct: CorrectParams,
}

impl Default for ExportOptions {
    fn default() -> Self {
        ExportOptions { focal_px: None, focal_mm: None, correct: CorrectParams::default() }
    }
}

/// How well the exported model reproduces ours, in pixels of the distorted image.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Residual {
    /// Largest displacement.
    pub max_px: f64,
    /// Root mean square displacement.
    pub rms_px: f64,
    /// True when the conversion is exact (up to rounding).
    pub exact: bool,
}

/// One exported file.
#[derive(Clone, Debug, PartialEq)]
pub struct ExportFile {
    /// Suffix of the file name: `<stem><suffix>`.
    pub suffix: String,
    /// Contents.
    pub bytes: Vec<u8>,
}

/// The result of an export.
#[derive(Clone, Debug, PartialEq)]
pub struct Exported {
    /// The files to write.
    pub files: Vec<ExportFile>,
    /// How well they reproduce the model.
    pub residual: Residual,
    /// One line describing the result.
    pub summary: String,
}

/// Distorted radius (pixels) for an undistorted radius (pixels) under an exported model.
type Radial<'a> = dyn Fn(f64) -> f64 + 'a;

/// Samples (r_u, r_d) of our model over the image: r_d on [0, r₁], r_u = r̂(r_d).
fn samples(model: &DistortionModel, width: u32, height: u32) -> Vec<(f64, f64)> {
    let r1 = model.r_max(width, height);
    (1..=400)
        .map(|i| {
            let rd = r1 * f64::from(i) / 400.0;
            (model.radial(rd), rd)
        })
        .collect()
}

/// Least squares: find c minimising Σ (Σ_j c_j b_j(x) − y)² over the samples.
fn least_squares(rows: &[(Vec<f64>, f64)]) -> Option<Vec<f64>> {
    let n = rows.first()?.0.len();
    let mut a = vec![vec![0.0; n]; n];
    let mut b = vec![0.0; n];
    for (basis, y) in rows {
        for i in 0..n {
            b[i] += basis[i] * y;
            for j in 0..n {
                a[i][j] += basis[i] * basis[j];
            }
        }
    }
    crate::solver::solve_rows(&mut a, b)
}

/// The residual of an exported radial map with centre `centre`, over a grid on the image.
fn residual(model: &DistortionModel, width: u32, height: u32, centre: DVec2, distort: &Radial, exact: bool) -> Residual {
    let (w, h) = (f64::from(width.max(1) - 1), f64::from(height.max(1) - 1));
    let (mut max, mut sum, mut n) = (0.0f64, 0.0, 0usize);
    for j in 0..=40 {
        for i in 0..=60 {
            let pd = DVec2::new(w * f64::from(i) / 60.0, h * f64::from(j) / 40.0);
            let (ux, uy) = model.undistort(pd.x, pd.y);
            let pu = DVec2::new(ux, uy);
            let v = pu - centre;
            let ru = v.length();
            let back = if ru == 0.0 { centre } else { centre + v * (distort(ru) / ru) };
            let e = (back - pd).length();
            if e.is_finite() {
                max = max.max(e);
                sum += e * e;
                n += 1;
            } else {
                max = f64::INFINITY;
            }
        }
    }
    Residual { max_px: max, rms_px: (sum / n.max(1) as f64).sqrt(), exact }
}

fn default_focal(width: u32, height: u32, opts: &ExportOptions) -> f64 {
    opts.focal_px.unwrap_or(1.2 * f64::from(width.max(height)))
}

/// Export `model` (for a `width`×`height` image) to `format`.
pub fn export(model: &DistortionModel, width: u32, height: u32, format: ExportFormat, opts: &ExportOptions) -> Result<Exported> {
    model.check_invertible(width, height)?;
    let c = DVec2::new(model.cx, model.cy);
    match format {
        ExportFormat::Stmap => stmap(model, width, height, opts),
        ExportFormat::Colmap => colmap(model, width, height, c, opts),
        ExportFormat::Opencv => opencv(model, width, height, c, opts),
        ExportFormat::OpencvFisheye => opencv_fisheye(model, width, height, c, opts),
        ExportFormat::Lensfun => lensfun(model, width, height, opts),
        ExportFormat::Hugin => hugin(model, width, height),
    }
}

fn fit_failed(what: &str) -> Error {
    Error::InvalidModel { reason: format!("the {what} fit is singular for this model") }
}

/// Fit r_d = r_u (1 + Σ_j k_j ρ^(2j)) with ρ = r_u / norm, j = 1..=terms.
fn fit_even_polynomial(s: &[(f64, f64)], norm: f64, terms: usize) -> Option<Vec<f64>> {
    let rows: Vec<(Vec<f64>, f64)> = s
        .iter()
        .map(|&(ru, rd)| {
            let rho = ru / norm;
            let basis = (1..=terms).map(|j| ru * rho.powi(2 * j as i32)).collect();
            (basis, rd - ru)
        })
        .collect();
    least_squares(&rows)
}

fn even_polynomial(k: Vec<f64>, norm: f64) -> impl Fn(f64) -> f64 {
    move |ru: f64| {
        let rho2 = (ru / norm).powi(2);
        let mut g = 1.0;
        let mut p = 1.0;
        for kj in &k {
            p *= rho2;
            g += kj * p;
        }
        ru * g
    }
}

fn colmap(model: &DistortionModel, width: u32, height: u32, c: DVec2, opts: &ExportOptions) -> Result<Exported> {
    let f = default_focal(width, height, opts);
    // COLMAP puts the centre of the top-left pixel at (0.5, 0.5).
    let (px, py) = (c.x + 0.5, c.y + 0.5);
    if model.kind == ModelKind::Division && model.k2 == 0.0 {
        // Exact: COLMAP's division model undistorts x_u = x_d / (1 + k r_d²) in normalised
        // coordinates, i.e. k = k1 f².
        let k = model.k1 * f * f;
        let line = format!("1 SIMPLE_DIVISION {width} {height} {f:.10} {px:.10} {py:.10} {k:.12e}\n");
        let kk = model.k1 * f * f;
        let distort = move |ru: f64| {
            let rn = ru / f;
            if kk == 0.0 || rn == 0.0 {
                return ru;
            }
            let disc = 1.0 - 4.0 * kk * rn * rn;
            let rd = (1.0 - disc.sqrt()) / (2.0 * kk * rn);
            rd * f
        };
        let res = residual(model, width, height, c, &distort, true);
        let body = format!("# Camera list with one line of data per camera:\n#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]\n# straighten: exact conversion of a one-parameter division model (focal {f:.1} px)\n{line}");
        return Ok(Exported {
            files: vec![ExportFile { suffix: "_cameras.txt".into(), bytes: body.into_bytes() }],
            residual: res,
            summary: format!("COLMAP SIMPLE_DIVISION, exact (max {:.2e} px)", res.max_px),
        });
    }
    let s = samples(model, width, height);
    let k = fit_even_polynomial(&s, f, 2).ok_or_else(|| fit_failed("RADIAL"))?;
    let res = residual(model, width, height, c, &even_polynomial(k.clone(), f), false);
    let line = format!("1 RADIAL {width} {height} {f:.10} {px:.10} {py:.10} {:.12e} {:.12e}\n", k[0], k[1]);
    let body = format!(
        "# Camera list with one line of data per camera:\n#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]\n# straighten: least-squares RADIAL fit (focal {f:.1} px): max {:.3} px, RMS {:.3} px\n{line}",
        res.max_px, res.rms_px
    );
    Ok(Exported {
        files: vec![ExportFile { suffix: "_cameras.txt".into(), bytes: body.into_bytes() }],
        residual: res,
        summary: format!("COLMAP RADIAL fit: max {:.3} px, RMS {:.3} px", res.max_px, res.rms_px),
    })
}

fn opencv_yaml(width: u32, height: u32, f: f64, c: DVec2, coeffs: &[f64], model_name: &str, res: &Residual) -> String {
    let data: Vec<String> = coeffs.iter().map(|v| format!("{v:.12e}")).collect();
    format!(
        "%YAML:1.0\n---\n# straighten: {model_name}, least-squares fit over the image: max {:.4} px, RMS {:.4} px\nimage_width: {width}\nimage_height: {height}\ncamera_matrix: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ {f:.10}, 0., {:.10}, 0., {f:.10}, {:.10}, 0., 0., 1. ]\ndistortion_coefficients: !!opencv-matrix\n   rows: 1\n   cols: {}\n   dt: d\n   data: [ {} ]\nresidual_max_px: {:.6}\nresidual_rms_px: {:.6}\n",
        res.max_px,
        res.rms_px,
        c.x,
        c.y,
        coeffs.len(),
        data.join(", "),
        res.max_px,
        res.rms_px
    )
}

/// OpenCV's rational camera model fitted to ours: what `straighten export --to opencv` writes,
/// as numbers, for `cv2.undistort(img, camera_matrix, distortion)` and the like.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OpenCvCamera {
    /// The camera matrix `[[f, 0, cx], [0, f, cy], [0, 0, 1]]`, in pixels (OpenCV puts pixel
    /// centres at integer coordinates, as we do, so the principal point is our distortion centre).
    pub camera_matrix: [[f64; 3]; 3],
    /// Distortion coefficients in OpenCV's order (k1, k2, p1, p2, k3, k4, k5, k6); the
    /// tangential p1 and p2 are 0.
    pub distortion: [f64; 8],
    /// How well they reproduce the model.
    pub residual: Residual,
}

/// Fit OpenCV's rational model to `model` for a `width`×`height` image, with the focal length
/// `focal_px` (default: 1.2 × the larger side, as [`ExportOptions::focal_px`]). Fails when the
/// model is not invertible over the image, the focal length is not a positive number, or the
/// fit is singular.
pub fn opencv_camera(model: &DistortionModel, width: u32, height: u32, focal_px: Option<f64>) -> Result<OpenCvCamera> {
    model.check_invertible(width, height)?;
    if let Some(f) = focal_px {
        if !(f.is_finite() && f > 0.0) {
            return Err(Error::param("focal", f, "must be a positive number"));
        }
    }
    fit_opencv(model, width, height, &ExportOptions { focal_px, ..Default::default() })
}

fn fit_opencv(model: &DistortionModel, width: u32, height: u32, opts: &ExportOptions) -> Result<OpenCvCamera> {
    let f = default_focal(width, height, opts);
    let c = DVec2::new(model.cx, model.cy);
    let s = samples(model, width, height);
    // Rational model: r_d / r_u = (1 + k1 ρ² + k2 ρ⁴ + k3 ρ⁶) / (1 + k4 ρ² + k5 ρ⁴ + k6 ρ⁶),
    // linearised as r_d (1 + k4 ρ² + …) = r_u (1 + k1 ρ² + …).
    let rows: Vec<(Vec<f64>, f64)> = s
        .iter()
        .map(|&(ru, rd)| {
            let r2 = (ru / f).powi(2);
            (vec![ru * r2, ru * r2 * r2, ru * r2 * r2 * r2, -rd * r2, -rd * r2 * r2, -rd * r2 * r2 * r2], rd - ru)
        })
        .collect();
    let k = least_squares(&rows).ok_or_else(|| fit_failed("OpenCV rational"))?;
    let kk = k.clone();
    let distort = move |ru: f64| {
        let r2 = (ru / f).powi(2);
        ru * (1.0 + kk[0] * r2 + kk[1] * r2 * r2 + kk[2] * r2 * r2 * r2) / (1.0 + kk[3] * r2 + kk[4] * r2 * r2 + kk[5] * r2 * r2 * r2)
    };
    let res = residual(model, width, height, c, &distort, false);
    Ok(OpenCvCamera {
        camera_matrix: [[f, 0.0, c.x], [0.0, f, c.y], [0.0, 0.0, 1.0]],
        // OpenCV's order: k1, k2, p1, p2, k3, k4, k5, k6.
        distortion: [k[0], k[1], 0.0, 0.0, k[2], k[3], k[4], k[5]],
        residual: res,
    })
}

fn opencv(model: &DistortionModel, width: u32, height: u32, c: DVec2, opts: &ExportOptions) -> Result<Exported> {
    let cam = fit_opencv(model, width, height, opts)?;
    let (f, res) = (cam.camera_matrix[0][0], cam.residual);
    let yaml = opencv_yaml(width, height, f, c, &cam.distortion, "OpenCV rational model (tangential p1 = p2 = 0)", &res);
    Ok(Exported {
        files: vec![ExportFile { suffix: "_opencv.yaml".into(), bytes: yaml.into_bytes() }],
        residual: res,
        summary: format!("OpenCV rational fit: max {:.3} px, RMS {:.3} px", res.max_px, res.rms_px),
    })
}

fn opencv_fisheye(model: &DistortionModel, width: u32, height: u32, c: DVec2, opts: &ExportOptions) -> Result<Exported> {
    let f = default_focal(width, height, opts);
    let s = samples(model, width, height);
    // θ = atan(r_u / f); r_d / f = θ (1 + k1 θ² + k2 θ⁴ + k3 θ⁶ + k4 θ⁸).
    let rows: Vec<(Vec<f64>, f64)> = s
        .iter()
        .map(|&(ru, rd)| {
            let th = (ru / f).atan();
            let t2 = th * th;
            (vec![th * t2, th * t2 * t2, th * t2.powi(3), th * t2.powi(4)], rd / f - th)
        })
        .collect();
    let k = least_squares(&rows).ok_or_else(|| fit_failed("OpenCV fisheye"))?;
    let kk = k.clone();
    let distort = move |ru: f64| {
        let th = (ru / f).atan();
        let t2 = th * th;
        f * th * (1.0 + kk[0] * t2 + kk[1] * t2 * t2 + kk[2] * t2.powi(3) + kk[3] * t2.powi(4))
    };
    let res = residual(model, width, height, c, &distort, false);
    let yaml = opencv_yaml(width, height, f, c, &k, &format!("OpenCV fisheye model for f = {f:.1} px"), &res);
    Ok(Exported {
        files: vec![ExportFile { suffix: "_opencv_fisheye.yaml".into(), bytes: yaml.into_bytes() }],
        residual: res,
        summary: format!("OpenCV fisheye fit (f = {f:.1} px): max {:.3} px, RMS {:.3} px", res.max_px, res.rms_px),
    })
}

/// Radius normalisation of PanoTools, Hugin and Lensfun: 1 is half the shorter image side.
fn panotools_norm(width: u32, height: u32) -> f64 {
    f64::from(width.min(height)) / 2.0
}

/// The PanoTools polynomial r_d = r'(a ρ³ + b ρ² + c ρ + 1 − a − b − c), ρ = r'/n, keeps the
/// radius n (half the shorter side) fixed rather than the scale at the centre: its undistorted
/// frame is ours scaled by s = n / r̂(n) about the centre (r' = s·r_u). Returns (a, b, c, s).
fn fit_ptlens(model: &DistortionModel, samples: &[(f64, f64)], n: f64) -> Option<([f64; 3], f64)> {
    let scale = n / model.radial(n);
    if !(scale.is_finite() && scale > 0.0) {
        return None;
    }
    let rows: Vec<(Vec<f64>, f64)> = samples
        .iter()
        .map(|&(ru, rd)| {
            let r = scale * ru;
            let rho = r / n;
            (vec![r * (rho.powi(3) - 1.0), r * (rho * rho - 1.0), r * (rho - 1.0)], rd - r)
        })
        .collect();
    let v = least_squares(&rows)?;
    Some(([v[0], v[1], v[2]], scale))
}

/// The PanoTools map, taking our undistorted radius.
fn ptlens(abc: [f64; 3], n: f64, scale: f64) -> impl Fn(f64) -> f64 {
    move |ru: f64| {
        let r = scale * ru;
        let rho = r / n;
        r * (abc[0] * rho.powi(3) + abc[1] * rho * rho + abc[2] * rho + 1.0 - abc[0] - abc[1] - abc[2])
    }
}

fn lensfun(model: &DistortionModel, width: u32, height: u32, opts: &ExportOptions) -> Result<Exported> {
    let n = panotools_norm(width, height);
    let s = samples(model, width, height);
    // Lensfun assumes the distortion centre at the image centre.
    let ic = DVec2::new(f64::from(width.max(1) - 1) / 2.0, f64::from(height.max(1) - 1) / 2.0);
    let (abc, scale) = fit_ptlens(model, &s, n).ok_or_else(|| fit_failed("ptlens"))?;
    let k = fit_even_polynomial(&s, n, 2).ok_or_else(|| fit_failed("poly5"))?;
    let res_pt = residual(model, width, height, ic, &ptlens(abc, n, scale), false);
    let res_p5 = residual(model, width, height, ic, &even_polynomial(k.clone(), n), false);
    let focal = opts.focal_mm.unwrap_or(0.0);
    let g = gcd(width, height);
    let xml = format!(
        "<lensdatabase version=\"2\">\n    <!-- straighten: fitted over the image (r = 1 at half the shorter side, centre at the image centre;\n         the estimated centre is ({:.1}, {:.1}); ptlens's corrected frame is straighten's scaled by {scale:.6}).\n         ptlens: max {:.3} px, RMS {:.3} px; poly5: max {:.3} px, RMS {:.3} px. -->\n    <lens>\n        <maker>Unknown</maker>\n        <model>straighten estimate</model>\n        <mount>Generic</mount>\n        <cropfactor>1</cropfactor>\n        <aspect-ratio>{}:{}</aspect-ratio>\n        <calibration>\n            <distortion model=\"ptlens\" focal=\"{focal}\" a=\"{:.8}\" b=\"{:.8}\" c=\"{:.8}\" />\n            <!-- <distortion model=\"poly5\" focal=\"{focal}\" k1=\"{:.8}\" k2=\"{:.8}\" /> -->\n        </calibration>\n    </lens>\n</lensdatabase>\n",
        model.cx, model.cy, res_pt.max_px, res_pt.rms_px, res_p5.max_px, res_p5.rms_px,
        width / g, height / g, abc[0], abc[1], abc[2], k[0], k[1]
    );
    Ok(Exported {
        files: vec![ExportFile { suffix: "_lensfun.xml".into(), bytes: xml.into_bytes() }],
        residual: res_pt,
        summary: format!("Lensfun ptlens fit: max {:.3} px, RMS {:.3} px (poly5: max {:.3} px)", res_pt.max_px, res_pt.rms_px, res_p5.max_px),
    })
}

fn gcd(a: u32, b: u32) -> u32 {
    if b == 0 {
        a.max(1)
    } else {
        gcd(b, a % b)
    }
}

fn hugin(model: &DistortionModel, width: u32, height: u32) -> Result<Exported> {
    let n = panotools_norm(width, height);
    let s = samples(model, width, height);
    let (abc, scale) = fit_ptlens(model, &s, n).ok_or_else(|| fit_failed("Hugin"))?;
    // Hugin's d, e: shift of the distortion centre from the image centre, in pixels.
    let ic = DVec2::new(f64::from(width.max(1) - 1) / 2.0, f64::from(height.max(1) - 1) / 2.0);
    let (d, e) = (model.cx - ic.x, model.cy - ic.y);
    let res = residual(model, width, height, DVec2::new(model.cx, model.cy), &ptlens(abc, n, scale), false);
    let text = format!(
        "# straighten: Hugin / PanoTools lens parameters (r = 1 at half the shorter side), fitted over the image: max {:.3} px, RMS {:.3} px\n# a, b, c: radial polynomial; d, e: centre shift in pixels; Hugin's corrected frame is straighten's scaled by {scale:.6}\na={:.8} b={:.8} c={:.8} d={:.3} e={:.3}\n",
        res.max_px, res.rms_px, abc[0], abc[1], abc[2], d, e
    );
    Ok(Exported {
        files: vec![ExportFile { suffix: "_hugin.txt".into(), bytes: text.into_bytes() }],
        residual: res,
        summary: format!("Hugin a, b, c fit: max {:.3} px, RMS {:.3} px", res.max_px, res.rms_px),
    })
}

fn stmap(model: &DistortionModel, width: u32, height: u32, opts: &ExportOptions) -> Result<Exported> {
    let plan = RemapPlan::new(model, width, height, &opts.correct)?;
    let (ow, oh) = plan.out_size;
    // Nuke's convention: s = (x + 0.5) / width, t = 1 − (y + 0.5) / height (origin bottom left).
    let st = |p: DVec2, w: u32, h: u32| [((p.x + 0.5) / f64::from(w)) as f32, (1.0 - (p.y + 0.5) / f64::from(h)) as f32];
    let mut undistort = image::Rgb32FImage::new(ow, oh);
    for (x, y, px) in undistort.enumerate_pixels_mut() {
        let s = plan.source(DVec2::new(f64::from(x), f64::from(y)));
        *px = match s {
            Some(p) => {
                let [a, b] = st(p, width, height);
                image::Rgb([a, b, 0.0])
            }
            None => image::Rgb([-1.0, -1.0, 0.0]),
        };
    }
    // Redistort: for each pixel of the original (distorted) frame, where it is in the corrected
    // image.
    let mut redistort = image::Rgb32FImage::new(width, height);
    for (x, y, px) in redistort.enumerate_pixels_mut() {
        let (ux, uy) = model.undistort(f64::from(x), f64::from(y));
        let out = plan.out_centre + (DVec2::new(ux, uy) - plan.centre) / plan.scale;
        let [a, b] = st(out, ow, oh);
        *px = image::Rgb([a, b, 0.0]);
    }
    let enc = |img: &image::Rgb32FImage| -> Result<Vec<u8>> {
        let mut v = Vec::new();
        image::DynamicImage::ImageRgb32F(img.clone()).write_to(&mut std::io::Cursor::new(&mut v), image::ImageFormat::OpenExr)?;
        Ok(v)
    };
    Ok(Exported {
        files: vec![
            ExportFile { suffix: "_stmap_undistort.exr".into(), bytes: enc(&undistort)? },
            ExportFile { suffix: "_stmap_redistort.exr".into(), bytes: enc(&redistort)? },
        ],
        residual: Residual { max_px: 0.0, rms_px: 0.0, exact: true },
        summary: "STMaps (undistort, redistort), exact".into(),
    })
}
