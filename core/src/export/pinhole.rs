//! The pinhole formats: COLMAP's `cameras.txt`, OpenCV's rational model and OpenCV's fisheye
//! model, each with both directions measured the way the tool computes them.

use glam::DVec2;

use super::fit::{self, Radial, Stats};
use super::{default_focal, fit_failed, px, ExportOptions, Exported, Residual};
use crate::error::{Error, Result};
use crate::model::{DistortionModel, ModelKind};

/// OpenCV's rational model, r_d / r_u = (1 + k1 ρ² + k2 ρ⁴ + k3 ρ⁶) / (1 + k4 ρ² + k5 ρ⁴ + k6 ρ⁶),
/// ρ = r_u / f. Returns [k1, k2, k3, k4, k5, k6]: the best, by the largest error in r_d over the
/// samples, of fits with several subsets of the terms (a strong model can put a pole of the full
/// fit inside the image), each fitted linearised as r_d (1 + k4 ρ² + …) = r_u (1 + k1 ρ² + …) and
/// reweighted by the last denominator (Sanathanan–Koerner) so that it minimises the error in r_d
/// itself, or in r_u (the error in r_d times the slope dr_u/dr_d of our model, `slope`: what
/// point undistortion sees). The pick minimises the sum of both largest errors. A fit whose
/// denominator vanishes over the image is discarded.
fn fit_rational(s: &[(f64, f64)], slope: &[f64], f: f64) -> Option<[f64; 6]> {
    const SUBSETS: [[bool; 6]; 7] = [
        [true, true, true, true, true, true],
        [true, true, true, true, true, false],
        [true, true, false, true, true, false],
        [true, true, true, true, false, false],
        [true, false, false, true, false, false],
        [true, true, true, false, false, false],
        [true, true, false, false, false, false],
    ];
    let rho_max = s.iter().map(|&(ru, _)| ru / f).fold(0.0, f64::max);
    let denominator_positive = |k: &[f64; 6]| {
        (0..=2000).all(|i| {
            let r2 = (rho_max * f64::from(i) / 2000.0).powi(2);
            1.0 + r2 * (k[3] + r2 * (k[4] + r2 * k[5])) > 0.0 && 1.0 + r2 * (k[0] + r2 * (k[1] + r2 * k[2])) > 0.0
        })
    };
    let worst = |k: &[f64; 6]| {
        let (mut fw, mut inv) = (0.0f64, 0.0f64);
        for (&(ru, rd), &d) in s.iter().zip(slope) {
            let e = (ru * rational_ratio(k, (ru / f).powi(2)) - rd).abs();
            fw = fw.max(e);
            inv = inv.max(e * d.abs());
        }
        fw + inv
    };
    let mut best: Option<([f64; 6], f64)> = None;
    for (mask, by_ru) in SUBSETS.iter().flat_map(|m| [(*m, false), (*m, true)]) {
        let mut k = [0.0; 6];
        for _ in 0..6 {
            let rows: Vec<(Vec<f64>, f64)> = s
                .iter()
                .zip(slope)
                .map(|(&(ru, rd), &sl)| {
                    let r2 = (ru / f).powi(2);
                    let d = 1.0 + r2 * (k[3] + r2 * (k[4] + r2 * k[5]));
                    let w = if d.abs() > 1e-12 { 1.0 / d.abs() } else { 1.0 } * if by_ru { sl.abs() } else { 1.0 };
                    let all = [ru * r2, ru * r2 * r2, ru * r2 * r2 * r2, -rd * r2, -rd * r2 * r2, -rd * r2 * r2 * r2];
                    let basis = all.iter().zip(mask).filter(|(_, m)| *m).map(|(b, _)| b * w).collect();
                    (basis, (rd - ru) * w)
                })
                .collect();
            let Some(v) = fit::least_squares(&rows) else { break };
            let mut it = v.into_iter();
            let next: [f64; 6] = std::array::from_fn(|j| if mask[j] { it.next().unwrap_or(0.0) } else { 0.0 });
            if !next.iter().all(|x| x.is_finite()) {
                break;
            }
            k = next;
        }
        if !denominator_positive(&k) {
            continue;
        }
        let e = worst(&k);
        if best.is_none_or(|(_, b)| e < b) {
            best = Some((k, e));
        }
    }
    best.map(|(k, _)| k)
}

/// r_d / r_u of the rational model at ρ² = `r2`.
fn rational_ratio(k: &[f64; 6], r2: f64) -> f64 {
    (1.0 + r2 * (k[0] + r2 * (k[1] + r2 * k[2]))) / (1.0 + r2 * (k[3] + r2 * (k[4] + r2 * k[5])))
}

/// The fit and how `cv2.undistortPoints` inverts it.
struct Rational {
    f: f64,
    k: [f64; 6],
    forward: Stats,
    /// The exact inverse (what COLMAP's iterative undistortion converges to).
    exact_inverse: Stats,
    /// `undistortPoints` with its default criteria (5 iterations).
    default_inverse: Stats,
    /// The iteration count to pass and the inverse it gives.
    iterations: u32,
    inverse: Stats,
}

/// `cv::undistortPoints` for a radial-only rational model, in normalised coordinates: the fixed
/// point x ← x₀ / (r_d / r_u)(x), stopped after `checkpoints` iterations. Returns the radius at
/// each checkpoint (`None` where OpenCV gives up and returns the distorted point).
fn undistort_points(k: &[f64; 6], r0: f64, checkpoints: &[u32]) -> Vec<Option<f64>> {
    let mut out = Vec::with_capacity(checkpoints.len());
    let mut r = r0;
    let mut done = 0u32;
    let mut fixed = false;
    for &n in checkpoints {
        while done < n && !fixed {
            let icdist = 1.0 / rational_ratio(k, r * r);
            if icdist < 0.0 {
                // OpenCV resets to the distorted point and stops.
                r = r0;
                fixed = true;
                break;
            }
            let next = r0 * icdist;
            if (next - r).abs() <= 1e-15 * r.abs() {
                // Converged to rounding: later iterations change nothing that matters.
                fixed = true;
            }
            r = next;
            done += 1;
        }
        out.push(Some(r));
    }
    out
}

const CHECKPOINTS: [u32; 13] = [5, 10, 20, 50, 100, 200, 500, 1000, 2000, 5000, 10_000, 20_000, 50_000];

fn rational(model: &DistortionModel, width: u32, height: u32, f: f64) -> Result<Rational> {
    let c = DVec2::new(model.cx, model.cy);
    let s = fit::samples(model, width, height);
    let slope: Vec<f64> = s.iter().map(|&(_, rd)| model.radial_derivative(rd)).collect();
    let k = fit_rational(&s, &slope, f).ok_or_else(|| fit_failed("OpenCV rational"))?;
    let distort = move |ru: f64| ru * rational_ratio(&k, (ru / f).powi(2));
    let forward = fit::forward(model, width, height, c, &distort);
    let limit = 1.5 * fit::max_undistorted_radius(model, width, height, c);
    let exact = fit::exact_inverse(&distort, limit);
    let exact_inverse = fit::inverse(model, width, height, c, &exact);
    // All checkpoints in one pass per point: radius at each checkpoint, in pixels.
    let per_checkpoint = fit::inverse_many(model, width, height, c, CHECKPOINTS.len(), &|rd: f64| {
        undistort_points(&k, rd / f, &CHECKPOINTS).into_iter().map(|r| r.map(|r| r * f)).collect()
    });
    let good_enough = |st: &Stats| st.max <= exact_inverse.max + (0.01 * exact_inverse.max).max(0.01);
    let pick = CHECKPOINTS
        .iter()
        .zip(&per_checkpoint)
        .find(|(_, st)| good_enough(st))
        .unwrap_or((&CHECKPOINTS[CHECKPOINTS.len() - 1], &per_checkpoint[CHECKPOINTS.len() - 1]));
    Ok(Rational { f, k, forward, exact_inverse, default_inverse: per_checkpoint[0], iterations: *pick.0, inverse: *pick.1 })
}

/// COLMAP's division model: x_u = x_d / (1 + k r_d²) in normalised coordinates; the distorted
/// radius for an undistorted one solves k r_u r_d² − r_d + r_u = 0.
fn division_distort(k: f64, f: f64) -> impl Fn(f64) -> f64 {
    move |ru: f64| {
        let rn = ru / f;
        if k == 0.0 || rn == 0.0 {
            return ru;
        }
        let disc = 1.0 - 4.0 * k * rn * rn;
        f * (1.0 - disc.sqrt()) / (2.0 * k * rn)
    }
}

const COLMAP_HEADER: &str = "# Camera list with one line of data per camera:\n#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]\n";

pub(super) fn colmap(model: &DistortionModel, width: u32, height: u32, opts: &ExportOptions) -> Result<Exported> {
    let f = default_focal(width, height, opts);
    let c = DVec2::new(model.cx, model.cy);
    // COLMAP puts the centre of the top-left pixel at (0.5, 0.5).
    let (px0, py0) = (c.x + 0.5, c.y + 0.5);
    let exact = model.kind == ModelKind::Division && model.k2 == 0.0;
    // SIMPLE_DIVISION: exact for a one-parameter division model (k = k1 f²); otherwise k fitted
    // to 1 / L(r) − 1 = k (r / f)² over the image. COLMAP undistorts it in closed form.
    let k_div = if exact {
        model.k1 * f * f
    } else {
        let s = fit::samples(model, width, height);
        let rows: Vec<(Vec<f64>, f64)> = s.iter().map(|&(ru, rd)| (vec![(rd / f).powi(2)], rd / ru - 1.0)).collect();
        fit::least_squares(&rows).ok_or_else(|| fit_failed("SIMPLE_DIVISION"))?[0]
    };
    let div_forward = fit::forward(model, width, height, c, &division_distort(k_div, f));
    let div_inverse = fit::inverse(model, width, height, c, &|rd: f64| Some(rd / (1.0 + k_div * (rd / f).powi(2))));
    let div = Residual::new(div_forward, div_inverse, exact);
    let div_line = format!("1 SIMPLE_DIVISION {width} {height} {f:.10} {px0:.10} {py0:.10} {k_div:.12e}\n");
    if exact {
        let summary = format!("COLMAP SIMPLE_DIVISION, exact ({})", div.describe());
        let body = format!("{COLMAP_HEADER}# straighten: exact conversion of a one-parameter division model (focal {f:.1} px): {}\n{div_line}", div.describe());
        return Ok(Exported::single("_cameras.txt", body.into_bytes(), div, summary));
    }
    let r = rational(model, width, height, f)?;
    let full = Residual::new(r.forward, r.exact_inverse, false);
    let (name, res, line, other) = if full.max_px < div.max_px {
        let k = r.k;
        let line = format!(
            "1 FULL_OPENCV {width} {height} {f:.10} {f:.10} {px0:.10} {py0:.10} {:.12e} {:.12e} 0 0 {:.12e} {:.12e} {:.12e} {:.12e}\n",
            k[0], k[1], k[2], k[3], k[4], k[5]
        );
        (format!("FULL_OPENCV (the OpenCV rational fit, focal {f:.1} px)"), full, line, format!("SIMPLE_DIVISION would give forward max {} px", px(div.max_px)))
    } else {
        (format!("SIMPLE_DIVISION (k fitted, focal {f:.1} px)"), div, div_line, format!("FULL_OPENCV would give forward max {} px", px(full.max_px)))
    };
    let summary = format!("COLMAP {name}, least-squares fit: {}", res.describe());
    let body = format!(
        "{COLMAP_HEADER}# straighten: {name}, least-squares fit of the {} model over the image ({other}).\n#   forward (img_from_cam, undistortion maps): max {} px, RMS {} px\n#   inverse (cam_from_img, iterated to convergence): max {} px, RMS {} px\n{line}",
        model.kind,
        px(res.max_px),
        px(res.rms_px),
        px(res.inverse_max_px),
        px(res.inverse_rms_px)
    );
    Ok(Exported::single("_cameras.txt", body.into_bytes(), res, summary))
}

fn opencv_yaml((width, height): (u32, u32), f: f64, c: DVec2, coeffs: &[f64], comment: &str, extra: &str, res: &Residual) -> String {
    let data: Vec<String> = coeffs.iter().map(|v| format!("{v:.12e}")).collect();
    format!(
        "%YAML:1.0\n---\n{comment}image_width: {width}\nimage_height: {height}\ncamera_matrix: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ {f:.10}, 0., {:.10}, 0., {f:.10}, {:.10}, 0., 0., 1. ]\ndistortion_coefficients: !!opencv-matrix\n   rows: 1\n   cols: {}\n   dt: d\n   data: [ {} ]\n{extra}residual_max_px: {:.6}\nresidual_rms_px: {:.6}\ninverse_residual_max_px: {:.6}\ninverse_residual_rms_px: {:.6}\n",
        c.x,
        c.y,
        coeffs.len(),
        data.join(", "),
        res.max_px,
        res.rms_px,
        res.inverse_max_px,
        res.inverse_rms_px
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
    /// How well they reproduce the model, both directions (the inverse as `undistortPoints`
    /// computes it with the iteration count the YAML states).
    pub residual: Residual,
}

/// Fit OpenCV's rational model to `model` for a `width`×`height` image, with the focal length
/// `focal_px` (default: 1.2 × the larger side, as [`ExportOptions::focal_px`]): the numbers of
/// the `opencv` export. Fails when the model is not invertible over the image, the focal length
/// is not a positive number, or the fit is singular.
pub fn opencv_camera(model: &DistortionModel, width: u32, height: u32, focal_px: Option<f64>) -> Result<OpenCvCamera> {
    model.check_invertible(width, height)?;
    if let Some(f) = focal_px {
        if !(f.is_finite() && f > 0.0) {
            return Err(Error::param("focal", f, "must be a positive number"));
        }
    }
    let f = default_focal(width, height, &ExportOptions { focal_px, ..Default::default() });
    let r = rational(model, width, height, f)?;
    let k = r.k;
    Ok(OpenCvCamera {
        camera_matrix: [[f, 0.0, model.cx], [0.0, f, model.cy], [0.0, 0.0, 1.0]],
        distortion: [k[0], k[1], 0.0, 0.0, k[2], k[3], k[4], k[5]],
        residual: Residual::new(r.forward, r.inverse, false),
    })
}

pub(super) fn opencv(model: &DistortionModel, width: u32, height: u32, opts: &ExportOptions) -> Result<Exported> {
    let f = default_focal(width, height, opts);
    let c = DVec2::new(model.cx, model.cy);
    let r = rational(model, width, height, f)?;
    let res = Residual::new(r.forward, r.inverse, false);
    let n = r.iterations;
    let comment = format!(
        "# straighten: OpenCV rational model (CALIB_RATIONAL_MODEL, tangential p1 = p2 = 0), least-squares fit of the {} model over the image.\n\
         #   forward (projectPoints; initUndistortRectifyMap with newCameraMatrix = camera_matrix, then remap): max {} px, RMS {} px\n\
         #   inverse (undistortPoints) with criteria = (cv2.TERM_CRITERIA_COUNT, {n}, 0): max {} px, RMS {} px\n\
         #   inverse with the default criteria (5 iterations): max {} px, RMS {} px; iterated to convergence: max {} px\n\
         #   pass: cv2.undistortPoints(pts, K, D, P=K, criteria=(cv2.TERM_CRITERIA_COUNT, {n}, 0))\n",
        model.kind,
        px(res.max_px),
        px(res.rms_px),
        px(res.inverse_max_px),
        px(res.inverse_rms_px),
        px(r.default_inverse.max),
        px(r.default_inverse.rms),
        px(r.exact_inverse.max)
    );
    let k = r.k;
    let coeffs = [k[0], k[1], 0.0, 0.0, k[2], k[3], k[4], k[5]];
    let extra = format!("undistort_points_iterations: {n}\n");
    let yaml = opencv_yaml((width, height), r.f, c, &coeffs, &comment, &extra, &res);
    let summary = format!("OpenCV rational fit: {}; undistortPoints needs criteria (COUNT, {n}, 0)", res.describe());
    Ok(Exported::single("_opencv.yaml", yaml.into_bytes(), res, summary))
}

/// `cv::fisheye::undistortPoints` on one radius θ_d (normalised): Newton on θ from θ_d with
/// OpenCV's clamp of θ_d to π/2 and its convergence and sign checks. `None` where OpenCV returns
/// its (−10⁶, −10⁶) failure point. Gives θ.
fn fisheye_theta(k: &[f64], theta_d: f64, max_iter: u32, eps: f64) -> Option<f64> {
    let theta_d = theta_d.clamp(-std::f64::consts::FRAC_PI_2, std::f64::consts::FRAC_PI_2);
    if theta_d.abs() <= eps {
        return Some(theta_d);
    }
    let mut theta = theta_d;
    for _ in 0..max_iter {
        let t2 = theta * theta;
        let (t4, t6, t8) = (t2 * t2, t2 * t2 * t2, t2 * t2 * t2 * t2);
        let fix = (theta * (1.0 + k[0] * t2 + k[1] * t4 + k[2] * t6 + k[3] * t8) - theta_d)
            / (1.0 + 3.0 * k[0] * t2 + 5.0 * k[1] * t4 + 7.0 * k[2] * t6 + 9.0 * k[3] * t8);
        theta -= fix;
        if fix.abs() < eps {
            let flipped = (theta_d < 0.0 && theta > 0.0) || (theta_d > 0.0 && theta < 0.0);
            return (!flipped && theta.is_finite()).then_some(theta);
        }
    }
    None
}

/// The fisheye export at the focal length the user gave, or else at the one, among a range from
/// just above the π/2 limit to the pinhole default, at which the fit holds the model best (the
/// fisheye model suits short focal lengths; a long one leaves its curve folding back).
pub(super) fn opencv_fisheye(model: &DistortionModel, width: u32, height: u32, opts: &ExportOptions) -> Result<Exported> {
    if let Some(f) = opts.focal_px {
        return fisheye_at(model, width, height, f, "given with --focal");
    }
    let lowest = 1.02 * model.r_max(width, height) / std::f64::consts::FRAC_PI_2;
    let default = default_focal(width, height, opts);
    let mut best: Option<Exported> = None;
    let mut first_error = None;
    for i in 0..=24 {
        let f = lowest * (default / lowest).max(1.0).powf(f64::from(i) / 24.0);
        match fisheye_at(model, width, height, f, "chosen where the fit holds best; --focal sets it") {
            Ok(e) => {
                let key = |e: &Exported| e.residual.max_px + e.residual.inverse_max_px;
                if best.as_ref().is_none_or(|b| key(&e) < key(b)) {
                    best = Some(e);
                }
            }
            Err(e) => {
                first_error.get_or_insert(e);
            }
        }
    }
    match (best, first_error) {
        (Some(b), _) => Ok(b),
        (None, Some(e)) => Err(e),
        (None, None) => Err(fit_failed("OpenCV fisheye")),
    }
}

fn fisheye_at(model: &DistortionModel, width: u32, height: u32, f: f64, how: &str) -> Result<Exported> {
    let c = DVec2::new(model.cx, model.cy);
    let cannot = |why: String| Error::InvalidModel { reason: format!("OpenCV's fisheye model cannot hold this model at f = {f:.1} px: {why}") };
    let r1 = model.r_max(width, height);
    if r1 / f >= std::f64::consts::FRAC_PI_2 {
        return Err(cannot(format!(
            "the furthest corner is at θ_d = r/f = {:.3} rad, and cv2.fisheye clamps θ_d to π/2; pass a focal length above {:.0} px (--focal)",
            r1 / f,
            r1 / std::f64::consts::FRAC_PI_2
        )));
    }
    let s = fit::samples(model, width, height);
    // θ = atan(r_u / f); r_d / f = θ (1 + k1 θ² + k2 θ⁴ + k3 θ⁶ + k4 θ⁸).
    let rows: Vec<(Vec<f64>, f64)> = s
        .iter()
        .map(|&(ru, rd)| {
            let th = (ru / f).atan();
            let t2 = th * th;
            (vec![th * t2, th * t2 * t2, th * t2.powi(3), th * t2.powi(4)], rd / f - th)
        })
        .collect();
    let k = fit::least_squares(&rows).ok_or_else(|| fit_failed("OpenCV fisheye"))?;
    let kk = k.clone();
    let theta_d = move |th: f64| {
        let t2 = th * th;
        th * (1.0 + kk[0] * t2 + kk[1] * t2 * t2 + kk[2] * t2.powi(3) + kk[3] * t2.powi(4))
    };
    let distort = |ru: f64| f * theta_d((ru / f).atan());
    let theta_max = (fit::max_undistorted_radius(model, width, height, c) / f).atan();
    let curve: &Radial = &theta_d;
    if !fit::increasing(curve, theta_max) {
        return Err(cannot(format!(
            "the fitted curve θ_d(θ) is not increasing over the image's θ in [0, {theta_max:.3}] rad, so cv2.fisheye.undistortPoints cannot invert it; a shorter --focal may hold it (not below {:.0} px)",
            1.02 * r1 / std::f64::consts::FRAC_PI_2
        )));
    }
    let forward = fit::forward(model, width, height, c, &distort);
    let inverse_with = |iters: u32| fit::inverse(model, width, height, c, &|rd: f64| fisheye_theta(&k, rd / f, iters, 1e-8).map(|t| f * t.tan()));
    let default_inverse = inverse_with(10);
    let Some((iters, inverse)) = [10u32, 20, 50, 100].into_iter().map(|n| (n, inverse_with(n))).find(|(_, st)| st.max.is_finite()) else {
        return Err(cannot("cv2.fisheye.undistortPoints does not converge within 100 iterations over the image".into()));
    };
    let res = Residual::new(forward, inverse, false);
    let criteria = if iters == 10 {
        "the default criteria (COUNT + EPS, 10, 1e-8)".to_string()
    } else {
        format!("criteria = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, {iters}, 1e-8)")
    };
    let comment = format!(
        "# straighten: OpenCV fisheye model for f = {f:.1} px ({how}), least-squares fit of the {} model over the image.\n\
         #   forward (fisheye.distortPoints; fisheye.initUndistortRectifyMap with P = camera_matrix, then remap): max {} px, RMS {} px\n\
         #   inverse (fisheye.undistortPoints with {criteria}): max {} px, RMS {} px (default criteria: max {} px)\n",
        model.kind,
        px(res.max_px),
        px(res.rms_px),
        px(res.inverse_max_px),
        px(res.inverse_rms_px),
        px(default_inverse.max)
    );
    let extra = format!("undistort_points_iterations: {iters}\n");
    let yaml = opencv_yaml((width, height), f, c, &k, &comment, &extra, &res);
    let summary = format!("OpenCV fisheye fit (f = {f:.1} px): {}", res.describe());
    Ok(Exported::single("_opencv_fisheye.yaml", yaml.into_bytes(), res, summary))
}
