//! How far an estimate can be trusted (not in the paper, which gives no error bars): one-sigma
//! standard errors of the model from the Gauss–Newton covariance of the variables of Alg. 7,
//! d = (p1, p2, xc, yc), at the optimum of E (eq. 5).
//!
//! E is a sum of squared residuals: the signed distance of each corrected line point to the
//! total-least-squares line of its line, refitted for every d (the lines are profiled out, as E
//! itself does). With J the Jacobian of the residuals over the free variables (central
//! differences), the covariance is taken as the larger of
//!
//! * the classical σ²(JᵀJ)⁻¹, σ² = E / (N − n − 2L) (N points, n free variables, L lines of two
//!   parameters each), and
//! * the line-clustered sandwich (JᵀJ)⁻¹ (Σ_lines J_lᵀ r_l r_lᵀ J_l) (JᵀJ)⁻¹ · L/(L − 1), which stays
//!   honest when the points of a line are correlated (the Gaussian of stage 1 smooths over a few
//!   pixels) or when a line is not really straight (a curved decoy taken for a line).
//!
//! The figures derived from it, in pixels:
//!
//! * `centre_px`: √(var xc + var yc), the centre's standard error (0 when the centre is fixed);
//! * `edge_px`: the standard error of the corrected position of the image corner farthest from
//!   the centre (for a circular fisheye, the farthest point of its image circle: the corners are
//!   black), after removing from every perturbation of the field the best scale and shift
//!   (least squares over a grid of image points): what a user sees, since a corrected image is
//!   always rescaled and reframed. It is in pixels of the input: the corrected field is rescaled
//!   so that its mean distance from the centre over the image equals the input's (the corrected
//!   image shown at the input's size);
//! * `field_px`: the same standard error over the whole picture, the RMS over a grid of its
//!   points, which the gate ([`crate::gate`]) compares with `correction_px`, how far the
//!   correction moves those points after the same scale and shift (not a standard error).

use glam::DVec2;
use serde::{Deserialize, Serialize};

use crate::frame::ImageArea;
use crate::lines::{LineEquation, LinePoints};
use crate::model::DistortionModel;
use crate::solver::{self, Unknowns};

/// One-sigma standard errors of an estimate, in pixels (see the module documentation).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Uncertainty {
    /// Standard error of the distortion centre, √(var xc + var yc); 0 when it was fixed.
    pub centre_px: f64,
    /// Standard error of the corrected position of the farthest image corner, after the best
    /// scale and shift of the field, with the field at the input's size.
    pub edge_px: f64,
    /// The part of `edge_px` that the centre's uncertainty alone causes (the centre block of the
    /// covariance propagated to the same corrected position; 0 when the centre was fixed): what
    /// a weakly constrained centre does to the correction. A weak distortion hardly depends on
    /// its centre, so a centre uncertain by tens of pixels may move the corrected image by less
    /// than one (`opencv_left/`: centre σ 17–280 px, this figure below 8 px, the true field error
    /// 0.2–2.7 px). The gate tests this, not `centre_px`. Not in the JSON.
    #[serde(skip)]
    pub centre_field_px: f64,
    /// Standard error of the corrected positions over the whole picture (the RMS over a grid of
    /// its points), after the best scale and shift, in pixels of the input like `edge_px`.
    #[serde(default)]
    pub field_px: f64,
    /// How far the correction moves the picture: the RMS over the same grid of the distance
    /// between each point and its corrected position after the best scale and shift, in pixels
    /// of the input. `field_px` relative to it says how well the lines determine the correction.
    #[serde(default)]
    pub correction_px: f64,
    /// The covariance of the model's own (k1, k2, cx, cy), in the JSON model's units, inflated
    /// as the figures above (by [`INFLATION`]², the covariance of whichever of the classical and
    /// the line-clustered estimate gives the larger `edge_px`); the centre's rows and columns 0
    /// when it was fixed. With it the standard error of any corrected position, or of any figure
    /// of the model, follows by propagation (as `tests/realcam/score.py` does at the board's
    /// farthest corner).
    #[serde(default)]
    pub covariance: [[f64; 4]; 4],
}

/// The statistical covariance covers the noise of the edge points only, not the bias of their
/// localisation (Canny's on curved edges, JPEG, the pixel grid), lines not straight in the world
/// or a lens the model does not quite follow; every figure and the covariance are inflated by this
/// factor. Calibrated on real cameras (issue 17, item 5; `docs/accuracy.md`): with a factor of 2,
/// the true error at the farthest board corner exceeded 3σ there (`sigma_board` of
/// `tests/realcam`) on 19 of the 82 views of seven cameras that the default gate accepts; 2.86 is
/// the least factor within which 90 % lie, and 3 leaves 8 outside (74 of 82). On the rendered
/// benchmark 2 already covered every scene at the picture's farthest point.
pub const INFLATION: f64 = 3.0;

/// Central-difference steps for (p1, p2, xc, yc): small against any meaningful change, large
/// against rounding (E is smooth in d).
const STEPS: [f64; 4] = [1e-4, 1e-4, 1e-2, 1e-2];

/// Grid of image points (per side) over which the scale and shift of the field are removed.
const FIELD_GRID: usize = 9;

/// The residuals of `lines` under `model`, line by line: the signed distance of each corrected
/// point to its line's total-least-squares fit. `orient` holds, per line, a normal the fitted
/// normal is made to agree with (so that residual signs do not flip between nearby models);
/// lines with fewer than three points give none.
fn residuals(lines: &[LinePoints], model: &DistortionModel, orient: &[DVec2], out: &mut Vec<f64>) -> bool {
    out.clear();
    let mut pts: Vec<DVec2> = Vec::new();
    for (l, n) in lines.iter().zip(orient) {
        if l.original.len() < 3 {
            continue;
        }
        pts.clear();
        pts.extend(l.original.iter().map(|p| {
            let (x, y) = model.undistort(p.x, p.y);
            DVec2::new(x, y)
        }));
        let Some((mut eq, _)) = LineEquation::fit(pts.iter().copied()) else { return false };
        if DVec2::new(eq.a, eq.b).dot(*n) < 0.0 {
            eq = LineEquation { a: -eq.a, b: -eq.b, c: -eq.c };
        }
        out.extend(pts.iter().map(|&p| eq.eval(p)));
    }
    out.iter().all(|r| r.is_finite())
}

/// Invert a small symmetric positive definite matrix; `None` if singular.
fn invert(a: &[Vec<f64>]) -> Option<Vec<Vec<f64>>> {
    let n = a.len();
    let mut cols = Vec::with_capacity(n);
    for k in 0..n {
        let mut m = a.to_vec();
        let mut e = vec![0.0; n];
        e[k] = 1.0;
        cols.push(solver::solve_rows(&mut m, e)?);
    }
    Some((0..n).map(|i| (0..n).map(|j| cols[j][i]).collect()).collect())
}

/// The uncertainty of `model` fitted to `lines` on a `width`×`height` image, the centre free or
/// fixed as `unknowns` says. `None` when it is undefined: too few points or lines for the
/// variables, or a Jacobian without full rank (the lines do not constrain the model).
pub fn uncertainty(model: &DistortionModel, lines: &[LinePoints], width: u32, height: u32, area: &ImageArea, unknowns: Unknowns) -> Option<Uncertainty> {
    let active: &[usize] = match unknowns {
        Unknowns::Distortion => &[0, 1],
        Unknowns::DistortionAndCentre => &[0, 1, 2, 3],
    };
    let n = active.len();
    let d0 = solver::to_vars(model, width, height);
    let kind = model.kind;
    let at = |k: usize, s: f64| -> Option<DistortionModel> {
        let mut d = d0;
        d[k] += s;
        solver::from_vars(kind, &d, width, height, model.circle)
    };

    // Residuals at the optimum, with each line's normal as the reference orientation.
    let orient: Vec<DVec2> = lines
        .iter()
        .map(|l| {
            let pts: Vec<DVec2> = l.original.iter().map(|p| DVec2::from(model.undistort(p.x, p.y))).collect();
            LineEquation::fit(pts.into_iter()).map_or(DVec2::X, |(e, _)| DVec2::new(e.a, e.b))
        })
        .collect();
    let mut r0 = Vec::new();
    if !residuals(lines, model, &orient, &mut r0) {
        return None;
    }
    let sizes: Vec<usize> = lines.iter().map(|l| l.original.len()).filter(|&s| s >= 3).collect();
    let (points, line_count) = (r0.len(), sizes.len());
    if line_count < 2 || points <= n + 2 * line_count {
        return None;
    }

    // J, column by column (central differences).
    let mut jac: Vec<Vec<f64>> = Vec::with_capacity(n);
    let (mut plus, mut minus) = (Vec::new(), Vec::new());
    for &k in active {
        let h = STEPS[k];
        let (mp, mm) = (at(k, h)?, at(k, -h)?);
        if !residuals(lines, &mp, &orient, &mut plus) || !residuals(lines, &mm, &orient, &mut minus) || plus.len() != points || minus.len() != points {
            return None;
        }
        jac.push(plus.iter().zip(&minus).map(|(a, b)| (a - b) / (2.0 * h)).collect());
    }

    // Classical and line-clustered covariances.
    let jtj: Vec<Vec<f64>> = (0..n).map(|a| (0..n).map(|b| jac[a].iter().zip(&jac[b]).map(|(x, y)| x * y).sum()).collect()).collect();
    let inv = invert(&jtj)?;
    let energy: f64 = r0.iter().map(|r| r * r).sum();
    let sigma2 = energy / (points - n - 2 * line_count) as f64;
    let mut meat = vec![vec![0.0; n]; n];
    let mut start = 0;
    for &s in &sizes {
        let score: Vec<f64> = (0..n).map(|a| (start..start + s).map(|i| jac[a][i] * r0[i]).sum()).collect();
        for a in 0..n {
            for b in 0..n {
                meat[a][b] += score[a] * score[b];
            }
        }
        start += s;
    }
    let small_sample = line_count as f64 / (line_count as f64 - 1.0);
    let sandwich: Vec<Vec<f64>> = (0..n)
        .map(|a| (0..n).map(|b| small_sample * (0..n).map(|i| (0..n).map(|j| inv[a][i] * meat[i][j] * inv[j][b]).sum::<f64>()).sum::<f64>()).collect())
        .collect();

    // The point of the picture farthest from the centre (a corner, or on the rim of a
    // fisheye's image circle), and the field's perturbation by each variable with the best
    // scale and shift removed, over a grid of the picture.
    let (w, h) = (f64::from(width.max(1) - 1), f64::from(height.max(1) - 1));
    let c = DVec2::new(model.cx, model.cy);
    let corner = edge_point(area, w, h, c);
    let grid = picture_grid(w, h, area)?;
    let field = |m: &DistortionModel, p: DVec2| DVec2::from(m.undistort(p.x, p.y));
    let base: Vec<DVec2> = grid.iter().map(|&p| field(model, p)).collect();
    let mut aligned: Vec<DVec2> = Vec::with_capacity(n);
    let mut aligned_grid: Vec<Vec<DVec2>> = Vec::with_capacity(n);
    for &k in active {
        let step = STEPS[k];
        let (mp, mm) = (at(k, step)?, at(k, -step)?);
        let deriv = |p: DVec2| (field(&mp, p) - field(&mm, p)) / (2.0 * step);
        let d: Vec<DVec2> = grid.iter().map(|&p| deriv(p)).collect();
        let (s, t) = best_scale_shift(&base, &d)?;
        aligned.push(deriv(corner) - (field(model, corner) * s + t));
        aligned_grid.push(d.iter().zip(&base).map(|(&dp, &b)| dp - (b * s + t)).collect());
    }

    // Pixels of the input: the corrected field rescaled to the input's size (its mean distance
    // from the centre over the grid made equal to the input's).
    let (rin, rout) = grid.iter().zip(&base).fold((0.0, 0.0), |(a, b), (&p, &q)| (a + p.distance(c), b + q.distance(c)));
    let to_input = if rout > 0.0 { rin / rout } else { 1.0 };
    // The field's variance at the edge point from the variables `vars` (indices into `active`).
    let field_sd = |cov: &[Vec<f64>], vars: &[usize]| -> f64 {
        let mut var = 0.0;
        for &a in vars {
            for &b in vars {
                var += cov[a][b] * aligned[a].dot(aligned[b]);
            }
        }
        to_input * var.max(0.0).sqrt()
    };
    let all: Vec<usize> = (0..n).collect();
    let centre_vars: &[usize] = if n == 4 { &[2, 3] } else { &[] };
    // The RMS over the grid of the field's standard deviation (all variables).
    let grid_sd = |cov: &[Vec<f64>]| -> f64 {
        let mut total = 0.0;
        for i in 0..grid.len() {
            for a in 0..n {
                for b in 0..n {
                    total += cov[a][b] * aligned_grid[a][i].dot(aligned_grid[b][i]);
                }
            }
        }
        to_input * (total / grid.len() as f64).max(0.0).sqrt()
    };
    let spread = |cov: &[Vec<f64>]| -> (f64, f64, f64, f64) {
        let centre = if n == 4 { (cov[2][2] + cov[3][3]).max(0.0).sqrt() } else { 0.0 };
        (centre, field_sd(cov, &all), field_sd(cov, centre_vars), grid_sd(cov))
    };
    let classical: Vec<Vec<f64>> = inv.iter().map(|row| row.iter().map(|v| v * sigma2).collect()).collect();
    let (c1, e1, f1, g1) = spread(&classical);
    let (c2, e2, f2, g2) = spread(&sandwich);
    // How far the correction moves the picture, after the best scale and shift (input pixels).
    let correction_px = aligned_rms(&base, &grid)?;
    // The chosen covariance over d, in the model's (k1, k2, cx, cy): C_k = J C_d Jᵀ with J the
    // central differences of (k1, k2, cx, cy) over d (k1 and k2 depend on the centre through
    // the normalisation).
    let chosen = if e1 >= e2 { &classical } else { &sandwich };
    let mut cov_d = [[0.0; 4]; 4];
    for (a, &ka) in active.iter().enumerate() {
        for (b, &kb) in active.iter().enumerate() {
            cov_d[ka][kb] = INFLATION * INFLATION * chosen[a][b];
        }
    }
    let mut jac_k = [[0.0; 4]; 4];
    for k in 0..4 {
        let (mp, mm) = (at(k, STEPS[k])?, at(k, -STEPS[k])?);
        let (vp, vm) = ([mp.k1, mp.k2, mp.cx, mp.cy], [mm.k1, mm.k2, mm.cx, mm.cy]);
        for (row, (p, m)) in jac_k.iter_mut().zip(vp.iter().zip(&vm)) {
            row[k] = (p - m) / (2.0 * STEPS[k]);
        }
    }
    let mut covariance = [[0.0; 4]; 4];
    for (i, row) in covariance.iter_mut().enumerate() {
        for (j, v) in row.iter_mut().enumerate() {
            *v = (0..4).map(|a| (0..4).map(|b| jac_k[i][a] * cov_d[a][b] * jac_k[j][b]).sum::<f64>()).sum();
        }
    }
    let u = Uncertainty {
        covariance,
        correction_px,
        centre_px: INFLATION * c1.max(c2),
        edge_px: INFLATION * e1.max(e2),
        centre_field_px: INFLATION * f1.max(f2),
        field_px: INFLATION * g1.max(g2),
    };
    (u.centre_px.is_finite() && u.edge_px.is_finite() && u.centre_field_px.is_finite() && u.field_px.is_finite() && u.covariance.iter().flatten().all(|v| v.is_finite())).then_some(u)
}

/// The point of the picture farthest from `centre`: the farthest image corner, or for a
/// circular image area the farthest point of its rim inside the frame, or a rectangle's corner.
fn edge_point(area: &ImageArea, w: f64, h: f64, centre: DVec2) -> DVec2 {
    let candidates: Vec<DVec2> = match *area {
        ImageArea::Whole => vec![DVec2::ZERO, DVec2::new(w, 0.0), DVec2::new(0.0, h), DVec2::new(w, h)],
        ImageArea::Rectangle { x0, y0, x1, y1, .. } => vec![DVec2::new(x0, y0), DVec2::new(x1, y0), DVec2::new(x0, y1), DVec2::new(x1, y1)],
        ImageArea::Circle { cx, cy, radius } => (0..256)
            .map(|k| {
                let t = std::f64::consts::TAU * f64::from(k) / 256.0;
                DVec2::new(cx + (radius - 1.0) * t.cos(), cy + (radius - 1.0) * t.sin()).clamp(DVec2::ZERO, DVec2::new(w, h))
            })
            .collect(),
    };
    candidates.into_iter().max_by(|a, b| a.distance_squared(centre).total_cmp(&b.distance_squared(centre))).unwrap_or(DVec2::ZERO)
}

/// How far apart two corrections of the same picture are: the RMS over the grid of
/// [`uncertainty`]'s `field_px` of |s·A(p) + t − B(p)|, with the best scale s and shift t; in the
/// same units as `field_px` (input pixels). `None` where the grid is too small or the fields
/// are not finite.
pub fn field_difference(a: &DistortionModel, b: &DistortionModel, width: u32, height: u32, area: &ImageArea) -> Option<f64> {
    let grid = picture_grid(f64::from(width.max(1) - 1), f64::from(height.max(1) - 1), area)?;
    let fa: Vec<DVec2> = grid.iter().map(|p| DVec2::from(a.undistort(p.x, p.y))).collect();
    let fb: Vec<DVec2> = grid.iter().map(|p| DVec2::from(b.undistort(p.x, p.y))).collect();
    aligned_rms(&fa, &fb).filter(|d| d.is_finite())
}

/// The RMS of |s·a + t − b| over paired points, s and t the best scale and shift
/// ([`best_scale_shift`]): what is left of b after the reframing of a nearest to it.
fn aligned_rms(a: &[DVec2], b: &[DVec2]) -> Option<f64> {
    let (s, t) = best_scale_shift(a, b)?;
    Some((b.iter().zip(a).map(|(&y, &x)| (y - (x * s + t)).length_squared()).sum::<f64>() / a.len() as f64).sqrt())
}

/// The FIELD_GRID × FIELD_GRID points where the field's figures are taken: spread over the
/// picture, corners included ([0, w] × [0, h], or a rectangular area's own bounds), those of a
/// circular area inside its circle; `None` if fewer than four.
fn picture_grid(w: f64, h: f64, area: &ImageArea) -> Option<Vec<DVec2>> {
    let (x0, y0, x1, y1) = match *area {
        ImageArea::Rectangle { x0, y0, x1, y1, .. } => (x0, y0, x1, y1),
        _ => (0.0, 0.0, w, h),
    };
    let step = |a: f64, b: f64, i: usize| a + (b - a) * i as f64 / (FIELD_GRID - 1) as f64;
    let grid: Vec<DVec2> = (0..FIELD_GRID)
        .flat_map(|j| (0..FIELD_GRID).map(move |i| DVec2::new(step(x0, x1, i), step(y0, y1, j))))
        .filter(|p| matches!(area, ImageArea::Rectangle { .. }) || !area.near_rim(p.x, p.y, 0.0))
        .collect();
    (grid.len() >= 4).then_some(grid)
}

/// The scale s and shift t that best explain a perturbation `d` of the field `base` as
/// `s·base + t` (least squares): the part of a perturbation that reframing removes.
fn best_scale_shift(base: &[DVec2], d: &[DVec2]) -> Option<(f64, DVec2)> {
    let n = base.len() as f64;
    let mean_b = base.iter().copied().sum::<DVec2>() / n;
    let mean_d = d.iter().copied().sum::<DVec2>() / n;
    let (mut num, mut den) = (0.0, 0.0);
    for (b, x) in base.iter().zip(d) {
        let cb = *b - mean_b;
        num += cb.dot(*x - mean_d);
        den += cb.length_squared();
    }
    if !(den > 0.0) {
        return None;
    }
    let s = num / den;
    Some((s, mean_d - mean_b * s))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::ModelKind;

    fn division(k1: f64, cx: f64, cy: f64) -> DistortionModel {
        DistortionModel { kind: ModelKind::Division, k1, k2: 0.0, cx, cy, circle: None }
    }

    #[test]
    fn the_grid_of_a_framed_picture_reaches_its_corners() {
        // The picture inside a one-pixel frame: the whole grid, corners included, over the
        // rectangle (before, the grid over the frame lost its outer ring to the frame, and with
        // it the corners, where a correction is largest and least certain).
        let framed = ImageArea::Rectangle { x0: 1.0, y0: 1.0, x1: 638.0, y1: 478.0, rim: [true; 4] };
        let grid = picture_grid(639.0, 479.0, &framed).unwrap_or_default();
        assert_eq!(grid.len(), FIELD_GRID * FIELD_GRID);
        for corner in [DVec2::new(1.0, 1.0), DVec2::new(638.0, 1.0), DVec2::new(1.0, 478.0), DVec2::new(638.0, 478.0)] {
            assert!(grid.contains(&corner), "{corner}");
        }
        assert!(grid.iter().all(|p| (1.0..=638.0).contains(&p.x) && (1.0..=478.0).contains(&p.y)));
        // The whole image, and a circle: the points inside it only.
        assert_eq!(picture_grid(639.0, 479.0, &ImageArea::Whole).map(|g| g.len()), Some(FIELD_GRID * FIELD_GRID));
        let circle = ImageArea::Circle { cx: 319.5, cy: 239.5, radius: 200.0 };
        let inside = picture_grid(639.0, 479.0, &circle).unwrap_or_default();
        assert!(!inside.is_empty() && inside.len() < FIELD_GRID * FIELD_GRID && inside.iter().all(|p| p.distance(DVec2::new(319.5, 239.5)) < 200.0));
    }

    #[test]
    fn the_field_difference_is_zero_up_to_scale_and_shift_and_measures_a_correction() {
        let (w, h) = (640, 480);
        let area = ImageArea::Whole;
        // No correction is no correction, wherever its centre.
        assert!(field_difference(&division(0.0, 100.0, 50.0), &division(0.0, 400.0, 300.0), w, h, &area).is_some_and(|d| d < 1e-9));
        let m = division(-1e-6, 330.0, 230.0);
        assert_eq!(field_difference(&m, &m, w, h, &area), Some(0.0));
        // Against no correction: the size of the correction after the best scale and shift, by
        // brute force over the same grid.
        let grid: Vec<DVec2> = (0..FIELD_GRID)
            .flat_map(|j| (0..FIELD_GRID).map(move |i| DVec2::new(639.0 * i as f64 / (FIELD_GRID - 1) as f64, 479.0 * j as f64 / (FIELD_GRID - 1) as f64)))
            .collect();
        let f: Vec<DVec2> = grid.iter().map(|p| DVec2::from(m.undistort(p.x, p.y))).collect();
        let n = grid.len() as f64;
        let (mf, mg) = (f.iter().sum::<DVec2>() / n, grid.iter().sum::<DVec2>() / n);
        let s = f.iter().zip(&grid).map(|(&a, &b)| (a - mf).dot(b - mg)).sum::<f64>() / f.iter().map(|&a| (a - mf).length_squared()).sum::<f64>();
        let want = (f.iter().zip(&grid).map(|(&a, &b)| (b - (mg + (a - mf) * s)).length_squared()).sum::<f64>() / n).sqrt();
        let got = field_difference(&m, &division(0.0, 0.0, 0.0), w, h, &area).unwrap_or(f64::NAN);
        assert!(want > 1.0 && (got - want).abs() < 1e-9 * want, "{got} {want}");
        // A centre moved by 20 px moves this correction by a few pixels, and more for a stronger one.
        let moved = field_difference(&m, &division(-1e-6, 350.0, 230.0), w, h, &area).unwrap_or(f64::NAN);
        let stronger = field_difference(&division(-2e-6, 330.0, 230.0), &division(-2e-6, 350.0, 230.0), w, h, &area).unwrap_or(f64::NAN);
        assert!(moved > 0.1 && moved < want && stronger > 1.5 * moved, "{moved} {stronger}");
    }
}
