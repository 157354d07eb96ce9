//! The two-parameter radial distortion models of the paper (eq. 1–3), their normalisation
//! (eq. 12–15), the invertibility test (Alg. 6) and the inverse radial table used to correct an
//! image (§2.4, Alg. 8, 22–23).
//!
//! Conventions: pixel (column i, row j) has its centre at (x, y) = (i, j); row 0 is the first row
//! of the file. (x, y) is a distorted point, c = (cx, cy) the distortion centre and
//! r = |(x, y) − c| in pixels. A model maps a distorted point to its undistorted position:
//!
//! * division: `u = c + (x − c) / (1 + k1 r² + k2 r⁴)`
//! * polynomial: `u = c + (x − c) · (1 + k1 r² + k2 r⁴)`

use serde::{Deserialize, Serialize};

use crate::cpu::Lanes;
use crate::error::{Error, Result};

/// Which shape L(r) the model has (eq. 2 and 3).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum ModelKind {
    /// L(r) = 1 / (1 + k1 r² + k2 r⁴), eq. (3). Better for strong (wide-angle) distortion.
    #[default]
    Division,
    /// L(r) = 1 + k1 r² + k2 r⁴, eq. (2).
    Polynomial,
}

crate::option_names!(ModelKind, "model", { Division => "division", Polynomial => "polynomial" });

/// The image circle of a circular fisheye, in pixels of the input image: the part of the frame
/// that holds the picture ([`crate::frame`] finds it). A model that carries one is defined over
/// the circle only (its r₁, its invertibility, its correction), not over the black corners.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ImageCircle {
    /// Centre, x.
    pub x: f64,
    /// Centre, y.
    pub y: f64,
    /// Radius, pixels.
    pub r: f64,
}

/// A two-parameter radial distortion model with its centre, in pixels of the input image.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct DistortionModel {
    /// Division or polynomial.
    #[serde(rename = "type")]
    pub kind: ModelKind,
    /// Coefficient of r² (pixels⁻²).
    pub k1: f64,
    /// Coefficient of r⁴ (pixels⁻⁴).
    pub k2: f64,
    /// Distortion centre, x (column).
    pub cx: f64,
    /// Distortion centre, y (row).
    pub cy: f64,
    /// The image circle the model is defined over, for a circular fisheye; `None` (the whole
    /// frame) otherwise. Not in the paper, whose "image domain" is the whole frame.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub circle: Option<ImageCircle>,
}

/// The paper's r₁, "the distance from the center of distortion to the furthest point in the
/// image domain": the furthest corner of the frame ([`max_corner_distance`]) or, when the picture
/// is an image circle, the furthest point of that circle if it is nearer.
pub fn domain_radius(cx: f64, cy: f64, width: u32, height: u32, circle: Option<ImageCircle>) -> f64 {
    let corner = max_corner_distance(cx, cy, width, height);
    match circle {
        Some(c) => corner.min((cx - c.x).hypot(cy - c.y) + c.r),
        None => corner,
    }
}

/// Distance from `(cx, cy)` to the furthest corner of a `width`×`height` image: the paper's r₁
/// ("the distance from the center of distortion to the furthest point in the image domain").
/// The image domain is the rectangle of pixel centres, [0, w−1] × [0, h−1].
pub fn max_corner_distance(cx: f64, cy: f64, width: u32, height: u32) -> f64 {
    let (w, h) = (f64::from(width.max(1) - 1), f64::from(height.max(1) - 1));
    let dx = cx.abs().max((w - cx).abs());
    let dy = cy.abs().max((h - cy).abs());
    (dx * dx + dy * dy).sqrt()
}

/// The geometric centre of a `width`×`height` image in the pixel-centre convention.
pub fn image_centre(width: u32, height: u32) -> (f64, f64) {
    (f64::from(width.max(1) - 1) / 2.0, f64::from(height.max(1) - 1) / 2.0)
}

/// Is `a u² + b u + c > 0` for every u in [0, u_max]?
fn quadratic_positive_on(a: f64, b: f64, c: f64, u_max: f64) -> bool {
    let q = |u: f64| (a * u + b) * u + c;
    if !(q(0.0) > 0.0 && q(u_max) > 0.0) {
        return false;
    }
    if a > 0.0 {
        let vertex = -b / (2.0 * a);
        if vertex > 0.0 && vertex < u_max {
            return q(vertex) > 0.0;
        }
    }
    // a <= 0: q is concave (or linear), so positive at both ends means positive between.
    true
}

impl DistortionModel {
    /// The identity model of the given kind, centred at `(cx, cy)`.
    pub fn identity(kind: ModelKind, cx: f64, cy: f64) -> Self {
        DistortionModel { kind, k1: 0.0, k2: 0.0, cx, cy, circle: None }
    }

    /// True when both coefficients are zero.
    pub fn is_identity(&self) -> bool {
        self.k1 == 0.0 && self.k2 == 0.0
    }

    /// The polynomial 1 + k1 r² + k2 r⁴ evaluated at r² = `r2`.
    #[inline]
    pub fn poly(&self, r2: f64) -> f64 {
        1.0 + r2 * (self.k1 + r2 * self.k2)
    }

    /// L(r) at r² = `r2` (eq. 2 or 3): undistorted radius over distorted radius.
    #[inline]
    pub fn factor(&self, r2: f64) -> f64 {
        match self.kind {
            ModelKind::Division => 1.0 / self.poly(r2),
            ModelKind::Polynomial => self.poly(r2),
        }
    }

    /// The radial function r̂(r) = r · L(r).
    #[inline]
    pub fn radial(&self, r: f64) -> f64 {
        r * self.factor(r * r)
    }

    /// dr̂/dr.
    pub fn radial_derivative(&self, r: f64) -> f64 {
        let u = r * r;
        match self.kind {
            ModelKind::Polynomial => 1.0 + u * (3.0 * self.k1 + 5.0 * self.k2 * u),
            ModelKind::Division => {
                let d = self.poly(u);
                (1.0 - u * (self.k1 + 3.0 * self.k2 * u)) / (d * d)
            }
        }
    }

    /// Map a distorted point to its undistorted position (eq. 1), as the paper's
    /// `ldm.evaluation`. A division model whose denominator vanishes leaves the point alone.
    #[inline]
    pub fn undistort(&self, x: f64, y: f64) -> (f64, f64) {
        let (dx, dy) = (x - self.cx, y - self.cy);
        let p = self.poly(dx * dx + dy * dy);
        match self.kind {
            ModelKind::Division => {
                if p == 0.0 {
                    (x, y)
                } else {
                    (self.cx + dx / p, self.cy + dy / p)
                }
            }
            ModelKind::Polynomial => (self.cx + dx * p, self.cy + dy * p),
        }
    }

    /// [`undistort`](Self::undistort) of every point of `points`, appended to `out` in their
    /// order: eight at a time in AVX-512 vectors, then four in AVX2 vectors, where the CPU has
    /// them, with the same operations
    /// lane by lane (each correctly rounded, in their order; the branch as a selection), so the
    /// same bits (tested).
    pub fn undistort_into(&self, points: &[glam::DVec2], out: &mut Vec<glam::DVec2>) {
        self.undistort_into_lanes(points, out, Lanes::widest());
    }

    /// [`undistort_into`](Self::undistort_into) in vectors of at most `width` points (and at most
    /// the CPU's widest): groups of eight (AVX-512), then of four (AVX2), then one by one.
    pub(crate) fn undistort_into_lanes(&self, points: &[glam::DVec2], out: &mut Vec<glam::DVec2>, width: Lanes) {
        let width = width.min(Lanes::widest());
        #[cfg(not(target_arch = "x86_64"))]
        let _ = width;
        let start = out.len();
        out.resize(start + points.len(), glam::DVec2::ZERO);
        let dst = &mut out[start..];
        #[allow(unused_mut)]
        let mut done = 0;
        #[cfg(target_arch = "x86_64")]
        {
            if width >= Lanes::Eight {
                // SAFETY: eight lanes only where the CPU has AVX-512 (`Lanes::widest`).
                unsafe { lanes::undistort_groups8(self, points, dst) };
                done = points.len() / 8 * 8;
            }
            if width >= Lanes::Four {
                // SAFETY: four lanes only where the CPU has AVX2 (`Lanes::widest`).
                unsafe { lanes::undistort_groups(self, &points[done..], &mut dst[done..]) };
                done += (points.len() - done) / 4 * 4;
            }
        }
        for (d, p) in dst[done..].iter_mut().zip(&points[done..]) {
            let (x, y) = self.undistort(p.x, p.y);
            *d = glam::DVec2::new(x, y);
        }
    }

    /// r₁ for this model's centre and the given image size: the distance to the furthest point
    /// of the image domain ([`domain_radius`]: the furthest corner, or of the image circle).
    pub fn r_max(&self, width: u32, height: u32) -> f64 {
        domain_radius(self.cx, self.cy, width, height, self.circle)
    }

    /// The same model, defined over `circle` (`None`: the whole frame).
    pub fn within(self, circle: Option<ImageCircle>) -> Self {
        DistortionModel { circle, ..self }
    }

    /// Whether the distorted point `(x, y)` is in the model's domain: inside its image circle
    /// (within `margin` pixels beyond the rim), or anywhere without one.
    pub fn in_domain(&self, x: f64, y: f64, margin: f64) -> bool {
        self.circle.is_none_or(|c| (x - c.x).hypot(y - c.y) <= c.r + margin)
    }

    /// Build a model from the normalised parameters (p1, p2) of eq. (13) (polynomial) or
    /// eq. (15) (division). r₁ is the distance from the centre to the furthest image corner and
    /// r₂ = r₁/2. For division, p1 and p2 must be greater than −1.
    pub fn from_normalized(kind: ModelKind, p1: f64, p2: f64, cx: f64, cy: f64, width: u32, height: u32) -> Self {
        Self::from_normalized_within(kind, p1, p2, cx, cy, width, height, None)
    }

    /// [`from_normalized`](Self::from_normalized) for a model defined over `circle`: r₁ is the
    /// [`domain_radius`].
    #[allow(clippy::too_many_arguments)]
    pub fn from_normalized_within(kind: ModelKind, p1: f64, p2: f64, cx: f64, cy: f64, width: u32, height: u32, circle: Option<ImageCircle>) -> Self {
        let r2 = domain_radius(cx, cy, width, height, circle) / 2.0;
        let r2s = r2 * r2;
        let (k1, k2) = match kind {
            ModelKind::Polynomial => {
                // eq. (13)
                ((p1 - 16.0 * p2) / (-12.0 * r2s), (4.0 * p2 - p1) / (-12.0 * r2s * r2s))
            }
            ModelKind::Division => {
                // eq. (15)
                let a1 = p1 / (1.0 + p1);
                let a2 = p2 / (1.0 + p2);
                ((-a1 + 16.0 * a2) / (-12.0 * r2s), (-4.0 * a2 + a1) / (-12.0 * r2s * r2s))
            }
        };
        DistortionModel { kind, k1, k2, cx, cy, circle }
    }

    /// The normalised parameters (p1, p2) of eq. (12) (polynomial) or eq. (14) (division) for
    /// an image of the given size. p1 is the relative correction at r₁, p2 at r₁/2.
    pub fn normalized(&self, width: u32, height: u32) -> (f64, f64) {
        let r1 = self.r_max(width, height);
        let r2 = r1 / 2.0;
        match self.kind {
            ModelKind::Polynomial => {
                let (a, b) = (r2 * r2, r2 * r2 * r2 * r2);
                // eq. (12)
                (self.k1 * 4.0 * a + self.k2 * 16.0 * b, self.k1 * a + self.k2 * b)
            }
            ModelKind::Division => {
                // eq. (14)
                (1.0 / self.poly(r1 * r1) - 1.0, 1.0 / self.poly(r2 * r2) - 1.0)
            }
        }
    }

    /// The one-parameter model whose normalised parameter is `p` (k2 = 0): the distortion slices
    /// of the improved Hough transform (§2.2). For division `1/(1 + k1 r₁²) = 1 + p`; for
    /// polynomial `k1 r₁² = p` (eq. 12 with k2 = 0). `r1` is the distance to the furthest corner.
    pub fn one_parameter(kind: ModelKind, p: f64, cx: f64, cy: f64, r1: f64) -> Self {
        let r1s = r1 * r1;
        let k1 = match kind {
            ModelKind::Division => -p / (r1s * (1.0 + p)),
            ModelKind::Polynomial => p / r1s,
        };
        DistortionModel { kind, k1, k2: 0.0, cx, cy, circle: None }
    }

    /// Algorithm 6: is the model one-to-one over the image? The test is exact: with u = r² on
    /// [0, r₁²], the polynomial model needs r̂'(r) = 1 + 3k1 u + 5k2 u² > 0; the division model
    /// needs its denominator 1 + k1 u + k2 u² > 0 and r̂'(r)·D² = 1 − k1 u − 3k2 u² > 0. Each is a
    /// quadratic in u, checked at the ends of the interval and at its vertex.
    pub fn is_invertible(&self, width: u32, height: u32) -> bool {
        if !(self.k1.is_finite() && self.k2.is_finite() && self.cx.is_finite() && self.cy.is_finite()) {
            return false;
        }
        let r1 = self.r_max(width, height);
        let u_max = r1 * r1;
        match self.kind {
            ModelKind::Polynomial => quadratic_positive_on(5.0 * self.k2, 3.0 * self.k1, 1.0, u_max),
            ModelKind::Division => quadratic_positive_on(self.k2, self.k1, 1.0, u_max) && quadratic_positive_on(-3.0 * self.k2, -self.k1, 1.0, u_max),
        }
    }

    /// Like [`is_invertible`](Self::is_invertible) but returns a typed error.
    pub fn check_invertible(&self, width: u32, height: u32) -> Result<()> {
        if self.is_invertible(width, height) {
            Ok(())
        } else {
            Err(Error::NotInvertible { kind: self.kind.name(), k1: self.k1, k2: self.k2, width, height })
        }
    }

    /// Solve r̂(r) = `target` for r by Newton's method from `r0`, keeping r in [lo, hi] where
    /// r̂ is increasing (bisection safeguard). Returns `None` when `target` is outside r̂([lo, hi]).
    pub fn inverse_radial(&self, target: f64, r0: f64, lo: f64, hi: f64) -> Option<f64> {
        let (mut lo, mut hi) = (lo, hi);
        if target < self.radial(lo) - 1e-12 || target > self.radial(hi) + 1e-9 {
            return None;
        }
        let mut r = r0.clamp(lo, hi);
        for _ in 0..100 {
            let f = self.radial(r) - target;
            if f.abs() <= 1e-12 * target.abs().max(1.0) {
                return Some(r);
            }
            if f > 0.0 {
                hi = r;
            } else {
                lo = r;
            }
            let d = self.radial_derivative(r);
            let mut next = if d > 0.0 { r - f / d } else { f64::NAN };
            if !(next > lo && next < hi) {
                next = 0.5 * (lo + hi);
            }
            if (next - r).abs() <= 1e-13 * r.abs().max(1.0) {
                return Some(next);
            }
            r = next;
        }
        Some(r)
    }

    /// The inverse radial table of §2.4 (Alg. 8, 22–23): entry m holds r/m where r̂(r) = m, for
    /// m = 0, 1, …, ⌈r̂(r₁)⌉ + 1 (entry 0 holds the limit 1/L(0) = 1). The source point of an
    /// undistorted point u is `c + (u − c)·ratio(|u − c|)`, with the ratio linearly interpolated.
    ///
    /// Fails when the model is not invertible over the image.
    pub fn inverse_lut(&self, width: u32, height: u32) -> Result<InverseLut> {
        crate::limits::check_correction(self, width, height)?;
        self.check_invertible(width, height)?;
        let r1 = self.r_max(width, height);
        let r_hat_max = self.radial(r1);
        if !(r_hat_max.is_finite() && r_hat_max > 0.0) {
            return Err(Error::NotInvertible { kind: self.kind.name(), k1: self.k1, k2: self.k2, width, height });
        }
        // Up to the first integer at or past r̂(r₁), plus one, so that interpolation covers every
        // pixel up to the furthest corner; entries past r₁ exist only while r̂ still increases.
        let n = r_hat_max.ceil() as usize + 1;
        let mut ratio = Vec::with_capacity(n + 1);
        ratio.push(1.0f64);
        let mut prev = 0.0;
        let hi = 2.0 * r1;
        for m in 1..=n {
            let target = m as f64;
            let guess = if prev > 0.0 { prev * target / (target - 1.0) } else { target };
            let limit = if target <= r_hat_max { r1 } else { hi };
            let root = self.inverse_radial(target, guess, prev, limit).filter(|&r| target <= r_hat_max || self.radial_derivative(r) > 0.0);
            let Some(r) = root else {
                // r̂ stops increasing just past r₁: extend the last interval linearly so that the
                // corner's last fraction of a pixel is still covered.
                if ratio.len() >= 2 && (ratio.len() as f64) < r_hat_max + 2.0 {
                    let k = ratio.len();
                    ratio.push(2.0 * ratio[k - 1] - ratio[k - 2]);
                }
                break;
            };
            ratio.push(r / target);
            prev = r;
        }
        Ok(InverseLut { ratio })
    }
}

/// Samples of r/r̂ at r̂ = 0, 1, 2, … (see [`DistortionModel::inverse_lut`]).
#[derive(Clone, Debug, PartialEq)]
pub struct InverseLut {
    /// `ratio[m]` = r/m where r̂(r) = m.
    pub ratio: Vec<f64>,
}

impl InverseLut {
    /// Linear interpolation of the table at undistorted radius `r_hat`, as Alg. 8. `None` beyond
    /// the last full interval.
    #[inline]
    pub fn ratio_at(&self, r_hat: f64) -> Option<f64> {
        let index = r_hat.floor();
        if !(index >= 0.0) {
            return None;
        }
        let i = index as usize;
        if i + 1 >= self.ratio.len() {
            return None;
        }
        let w = r_hat - index;
        Some((1.0 - w) * self.ratio[i] + w * self.ratio[i + 1])
    }

    /// The table as f32, for the GPU.
    pub fn to_f32(&self) -> Vec<f32> {
        self.ratio.iter().map(|&v| v as f32).collect()
    }
}

// `DistortionModel::undistort` in AVX2 and AVX-512 lanes (model/lanes.rs).
#[cfg(target_arch = "x86_64")]
pub(crate) mod lanes;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn undistorting_many_points_is_undistorting_each() {
        // Both kinds, strong and mild coefficients of both signs, points where the division's
        // denominator vanishes (on the circle 1 + k1 r^2 = 0 of a negative k1, and the centre of a
        // model whose denominator is 0 there), NaN and infinite points, and every count of points
        // up to two groups of four past a multiple of four (the rest done one by one).
        let bits = |p: glam::DVec2| (p.x.to_bits(), p.y.to_bits());
        let mut rnd = crate::testing::xorshift(77);
        let mut unit = move || (rnd() % 1_000_000) as f64 / 1_000_000.0;
        let mut pts: Vec<glam::DVec2> = (0..203).map(|_| glam::DVec2::new(unit() * 1000.0 - 100.0, unit() * 700.0 - 50.0)).collect();
        let (cx, cy, k1) = (400.0, 300.0, -1.0 / 250.0f64.powi(2));
        let special =
            [glam::DVec2::new(cx + 250.0, cy), glam::DVec2::new(cx, cy - 250.0), glam::DVec2::new(f64::NAN, 3.0), glam::DVec2::new(f64::INFINITY, 1.0)];
        // At the end (one by one, or in the last group of four), and among the first eight (in
        // the first group of eight, or of four).
        pts.extend(special);
        for (i, p) in special.into_iter().enumerate() {
            pts[2 * i + 1] = p;
        }
        let models = [
            DistortionModel { kind: ModelKind::Division, k1, k2: 0.0, cx, cy, circle: None },
            DistortionModel { kind: ModelKind::Division, k1: 3e-7, k2: -2e-13, cx, cy, circle: None },
            DistortionModel { kind: ModelKind::Polynomial, k1: -4e-7, k2: 5e-13, cx, cy, circle: None },
            DistortionModel { kind: ModelKind::Polynomial, k1: 2e-6, k2: 0.0, cx: 10.5, cy: -3.25, circle: None },
        ];
        let mut out = Vec::new();
        for m in &models {
            for n in (0..=20).chain([pts.len()]) {
                let one: Vec<_> = pts[..n].iter().map(|p| m.undistort(p.x, p.y)).map(|(x, y)| bits(glam::DVec2::new(x, y))).collect();
                for width in Lanes::all() {
                    out.clear();
                    m.undistort_into_lanes(&pts[..n], &mut out, width);
                    assert_eq!(out.iter().map(|&p| bits(p)).collect::<Vec<_>>(), one, "{m:?}, {n} points, {width:?}");
                }
                out.clear();
                m.undistort_into(&pts[..n], &mut out);
                assert_eq!(out.iter().map(|&p| bits(p)).collect::<Vec<_>>(), one, "{m:?}, {n} points");
            }
        }
        // A denominator of exactly 0 gives the point itself in both.
        let flat = DistortionModel { kind: ModelKind::Division, k1: -1.0, k2: 0.0, cx: 0.0, cy: 0.0, circle: None };
        out.clear();
        flat.undistort_into(&[glam::DVec2::new(1.0, 0.0); 5], &mut out);
        assert_eq!(out, vec![glam::DVec2::new(1.0, 0.0); 5]);
    }

    #[test]
    fn corner_distance_uses_pixel_centres() {
        let (cx, cy) = image_centre(101, 51);
        assert_eq!((cx, cy), (50.0, 25.0));
        assert!((max_corner_distance(cx, cy, 101, 51) - (50f64.hypot(25.0))).abs() < 1e-12);
        assert!((max_corner_distance(0.0, 0.0, 101, 51) - (100f64.hypot(50.0))).abs() < 1e-12);
    }

    #[test]
    fn quadratic_positivity_matches_sampling() {
        let cases = [(1.0, -3.0, 2.1, 4.0), (1.0, -3.0, 2.3, 4.0), (-1.0, 1.0, 0.5, 2.0), (0.0, -1.0, 1.0, 0.9)];
        for &(a, b, c, u) in &cases {
            let sampled = (0..=10_000).all(|i| {
                let x = u * i as f64 / 10_000.0;
                (a * x + b) * x + c > 0.0
            });
            assert_eq!(quadratic_positive_on(a, b, c, u), sampled, "{a} {b} {c} {u}");
        }
    }
}
