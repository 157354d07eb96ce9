//! Scoring an estimated model against the true one: straightness of the true lines, centre
//! error, and the field error (the estimated correction against the true one after the best
//! scale and shift).

use serde::Serialize;
use straighten::DistortionModel;

use super::scene::{distort, ImageCircle, Segment};

/// Grid of the field error: `FIELD_NX` × `FIELD_NY` points spread evenly over the image,
/// corners included.
pub const FIELD_NX: usize = 32;
/// See [`FIELD_NX`].
pub const FIELD_NY: usize = 24;

/// The true geometry of one image.
#[derive(Clone, Copy, Debug)]
pub struct Truth {
    pub model: DistortionModel,
    pub width: u32,
    pub height: u32,
    /// A circular fisheye's image circle: only what lies inside it is scored.
    pub circle: Option<ImageCircle>,
}

impl Truth {
    /// Is a distorted point in the image (2 px from the border, inside the image circle)?
    pub fn visible(&self, p: [f64; 2]) -> bool {
        let (w, h) = (f64::from(self.width), f64::from(self.height));
        if !(p[0] >= 2.0 && p[1] >= 2.0 && p[0] <= w - 3.0 && p[1] <= h - 3.0) {
            return false;
        }
        self.circle.is_none_or(|c| (p[0] - c.centre[0]).hypot(p[1] - c.centre[1]) <= c.radius - 2.0)
    }

    /// The field grid: points of [0, w−1] × [0, h−1] (inside the image circle for a fisheye).
    pub fn field_grid(&self) -> Vec<[f64; 2]> {
        let (w, h) = (f64::from(self.width - 1), f64::from(self.height - 1));
        let mut v = Vec::with_capacity(FIELD_NX * FIELD_NY);
        for j in 0..FIELD_NY {
            for i in 0..FIELD_NX {
                let p = [w * i as f64 / (FIELD_NX - 1) as f64, h * j as f64 / (FIELD_NY - 1) as f64];
                if self.circle.is_none_or(|c| (p[0] - c.centre[0]).hypot(p[1] - c.centre[1]) <= c.radius) {
                    v.push(p);
                }
            }
        }
        v
    }

    /// The image diagonal.
    pub fn diagonal(&self) -> f64 {
        f64::from(self.width).hypot(f64::from(self.height))
    }
}

/// The figures of one estimate.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Score {
    /// RMS distance of the true lines' points, corrected by the estimate, to each line's best
    /// straight line (pixels of the estimate's corrected frame).
    pub straightness: f64,
    /// How many true lines had enough points in view (≥ 20) to be measured.
    pub lines_scored: usize,
    /// Distance between the estimated and the true distortion centre, in pixels.
    pub centre_error: f64,
    /// RMS over the field grid of |s·u_est + t − u_true| for the best s, t (pixels of the true
    /// corrected frame).
    pub field_rms: f64,
    /// The largest of those distances.
    pub field_max: f64,
    /// Points of the field grid.
    pub field_points: usize,
    /// The best scale s.
    pub field_scale: f64,
    /// The image corner farthest from the estimated centre.
    pub corner: [f64; 2],
    /// The field error there, after the grid's best s, t.
    pub corner_error: f64,
    /// |u_est − u_true| there, with no scale or shift.
    pub corner_error_raw: f64,
    /// The field error at the grid point farthest from the estimated centre, after the best
    /// s, t: the corner, except for a fisheye, where it is the farthest point inside the image
    /// circle (its corners lie in the black border).
    pub edge_error: f64,
    /// The factor that brings the true corrected field to the input's size (mean distance from
    /// the true centre over the grid, input over corrected), and `corner_error` so scaled: the
    /// units of the estimator's uncertainty σe.
    pub to_input: f64,
    pub corner_error_input: f64,
}

impl Score {
    /// Grotesque: the centre farther than 2 % of the diagonal from the truth, or a field error
    /// above 2 % of the diagonal somewhere (or a figure that is not finite).
    pub fn grotesque(&self, diagonal: f64) -> bool {
        !(self.centre_error <= 0.02 * diagonal && self.field_max <= 0.02 * diagonal)
    }
}

/// Score `estimate` against `truth` for a scene with the given true lines.
pub fn score(lines: &[Segment], truth: &Truth, estimate: &DistortionModel) -> Score {
    let (straightness, lines_scored) = straightness(lines, truth, estimate);
    let centre_error = (estimate.cx - truth.model.cx).hypot(estimate.cy - truth.model.cy);
    let grid = truth.field_grid();
    let pairs: Vec<([f64; 2], [f64; 2])> = grid.iter().map(|p| (undistort(estimate, *p), undistort(&truth.model, *p))).collect();
    let (s, t) = best_similarity(&pairs);
    let err = |e: [f64; 2], u: [f64; 2]| (s * e[0] + t[0] - u[0]).hypot(s * e[1] + t[1] - u[1]);
    let d: Vec<f64> = pairs.iter().map(|(e, u)| err(*e, *u)).collect();
    let field_rms = finite_or_inf((d.iter().map(|v| v * v).sum::<f64>() / d.len().max(1) as f64).sqrt());
    let field_max = finite_or_inf(d.iter().fold(0.0f64, |m, v| if v.is_finite() { m.max(*v) } else { f64::INFINITY }));
    let (w, h) = (f64::from(truth.width - 1), f64::from(truth.height - 1));
    let corner = [[0.0, 0.0], [w, 0.0], [0.0, h], [w, h]]
        .into_iter()
        .max_by(|a, b| (a[0] - estimate.cx).hypot(a[1] - estimate.cy).total_cmp(&(b[0] - estimate.cx).hypot(b[1] - estimate.cy)))
        .unwrap_or([w, h]);
    let (ce, cu) = (undistort(estimate, corner), undistort(&truth.model, corner));
    let far = |p: &[f64; 2]| (p[0] - estimate.cx).hypot(p[1] - estimate.cy);
    let edge_error = grid.iter().zip(&d).max_by(|a, b| far(a.0).total_cmp(&far(b.0))).map_or(f64::NAN, |(_, e)| *e);
    let tc = [truth.model.cx, truth.model.cy];
    let r = |p: [f64; 2]| (p[0] - tc[0]).hypot(p[1] - tc[1]);
    let (rin, rout) = pairs.iter().zip(&grid).fold((0.0, 0.0), |(a, b), ((_, u), p)| (a + r(*p), b + r(*u)));
    let to_input = if rout > 0.0 { rin / rout } else { 1.0 };
    Score {
        to_input,
        corner_error_input: finite_or_inf(to_input * err(ce, cu)),
        straightness,
        lines_scored,
        centre_error: finite_or_inf(centre_error),
        field_rms,
        field_max,
        field_points: d.len(),
        field_scale: s,
        corner,
        corner_error: finite_or_inf(err(ce, cu)),
        corner_error_raw: finite_or_inf((ce[0] - cu[0]).hypot(ce[1] - cu[1])),
        edge_error: finite_or_inf(edge_error),
    }
}

fn finite_or_inf(v: f64) -> f64 {
    if v.is_finite() {
        v
    } else {
        f64::INFINITY
    }
}

fn undistort(m: &DistortionModel, p: [f64; 2]) -> [f64; 2] {
    let (x, y) = m.undistort(p[0], p[1]);
    [x, y]
}

/// The scale s and shift t minimising Σ |s·e + t − u|² over the pairs (e, u), in closed form:
/// s = Σ (e − ē)·(u − ū) / Σ |e − ē|², t = ū − s ē.
pub fn best_similarity(pairs: &[([f64; 2], [f64; 2])]) -> (f64, [f64; 2]) {
    let n = pairs.len().max(1) as f64;
    let (mut me, mut mu) = ([0.0; 2], [0.0; 2]);
    for (e, u) in pairs {
        for k in 0..2 {
            me[k] += e[k] / n;
            mu[k] += u[k] / n;
        }
    }
    let (mut num, mut den) = (0.0, 0.0);
    for (e, u) in pairs {
        for k in 0..2 {
            num += (e[k] - me[k]) * (u[k] - mu[k]);
            den += (e[k] - me[k]) * (e[k] - me[k]);
        }
    }
    let s = if den > 0.0 { num / den } else { 1.0 };
    (s, [mu[0] - s * me[0], mu[1] - s * me[1]])
}

/// The RMS distance of the true lines' points, as `model` corrects them, to each line's total
/// least-squares fit, over every line with at least 20 points in view (samples every 2 px of the
/// undistorted line, mapped into the image with the true model's inverse). With the true model
/// it is zero up to rounding. Returns the RMS and the number of lines measured.
pub fn straightness(lines: &[Segment], truth: &Truth, model: &DistortionModel) -> (f64, usize) {
    let r_hi = truth.model.r_max(truth.width, truth.height);
    let (mut sum, mut count, mut measured) = (0.0, 0usize, 0usize);
    let mut pts = Vec::new();
    for &(a, b) in lines {
        pts.clear();
        let len = (b[0] - a[0]).hypot(b[1] - a[1]);
        let n = (len / 2.0).ceil().max(1.0) as usize;
        for i in 0..=n {
            let t = i as f64 / n as f64;
            let u = [a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])];
            let Some(d) = distort(&truth.model, u, r_hi) else { continue };
            if truth.visible(d) {
                pts.push(undistort(model, d));
            }
        }
        if pts.len() < 20 {
            continue;
        }
        sum += line_residual(&pts);
        count += pts.len();
        measured += 1;
    }
    (finite_or_inf((sum / count.max(1) as f64).sqrt()), measured)
}

/// Sum of squared distances of the points to their total least-squares line (the smaller
/// eigenvalue of their scatter matrix).
fn line_residual(pts: &[[f64; 2]]) -> f64 {
    let n = pts.len() as f64;
    let m = pts.iter().fold([0.0; 2], |m, p| [m[0] + p[0] / n, m[1] + p[1] / n]);
    let (mut sxx, mut sxy, mut syy) = (0.0, 0.0, 0.0);
    for p in pts {
        let (dx, dy) = (p[0] - m[0], p[1] - m[1]);
        sxx += dx * dx;
        sxy += dx * dy;
        syy += dy * dy;
    }
    (0.5 * (sxx + syy) - (0.5 * (sxx - syy)).hypot(sxy)).max(0.0)
}
