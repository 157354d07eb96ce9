//! Fitting radial maps to our model and measuring how well they reproduce it, both ways.

use glam::DVec2;

use crate::model::DistortionModel;

/// Distorted radius (pixels) for an undistorted radius (pixels, our frame) under an exported model.
pub(super) type Radial<'a> = dyn Fn(f64) -> f64 + 'a;

/// Our undistorted radius for a distorted radius, as the other tool computes it; `None` where it
/// fails.
pub(super) type InverseRadial<'a> = dyn Fn(f64) -> Option<f64> + 'a;

/// Samples (r_u, r_d) of our model over the image: r_d on [0, r₁], r_u = r̂(r_d).
pub(super) fn samples(model: &DistortionModel, width: u32, height: u32) -> Vec<(f64, f64)> {
    let r1 = model.r_max(width, height);
    (1..=400)
        .map(|i| {
            let rd = r1 * f64::from(i) / 400.0;
            (model.radial(rd), rd)
        })
        .collect()
}

/// Least squares: find c minimising Σ (Σ_j c_j b_j(x) − y)² over the samples.
pub(super) fn least_squares(rows: &[(Vec<f64>, f64)]) -> Option<Vec<f64>> {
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

/// Fit r_d = r_u (1 + Σ_j k_j ρ^(2j)) with ρ = r_u / norm, j = 1..=terms.
pub(super) fn fit_even_polynomial(s: &[(f64, f64)], norm: f64, terms: usize) -> Option<Vec<f64>> {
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

/// r_u (1 + Σ_j k_j ρ^(2j)), ρ = r_u / norm.
pub(super) fn even_polynomial(k: Vec<f64>, norm: f64) -> impl Fn(f64) -> f64 {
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

/// Largest and root mean square error.
#[derive(Clone, Copy, Debug, Default)]
pub(super) struct Stats {
    pub max: f64,
    pub rms: f64,
}

#[derive(Default)]
struct Acc {
    max: f64,
    sum: f64,
    n: usize,
}

impl Acc {
    fn push(&mut self, e: f64) {
        if e.is_finite() {
            self.max = self.max.max(e);
            self.sum += e * e;
            self.n += 1;
        } else {
            self.max = f64::INFINITY;
        }
    }

    fn stats(&self) -> Stats {
        Stats { max: self.max, rms: (self.sum / self.n.max(1) as f64).sqrt() }
    }
}

/// A 61 × 41 grid over the image's pixel centres, inside the model's image circle if it has
/// one (the black surround of a circular fisheye is not part of the picture, and the model is
/// not defined there).
fn grid(model: &DistortionModel, width: u32, height: u32) -> impl Iterator<Item = DVec2> {
    let m = *model;
    frame_grid(width, height).filter(move |p| m.in_domain(p.x, p.y, 0.0))
}

/// A 61 × 41 grid over a `width`×`height` frame's pixel centres.
fn frame_grid(width: u32, height: u32) -> impl Iterator<Item = DVec2> {
    let (w, h) = (f64::from(width.max(1) - 1), f64::from(height.max(1) - 1));
    (0..=40).flat_map(move |j| (0..=60).map(move |i| DVec2::new(w * f64::from(i) / 60.0, h * f64::from(j) / 40.0)))
}

/// Apply a radial map about `centre` to `p`.
fn radially(p: DVec2, centre: DVec2, f: impl Fn(f64) -> Option<f64>) -> Option<DVec2> {
    let v = p - centre;
    let r = v.length();
    if r == 0.0 {
        return Some(centre);
    }
    f(r).map(|g| centre + v * (g / r))
}

/// The forward (distortion) direction, the one image remaps use (`initUndistortRectifyMap`,
/// `nona`, Lensfun's correction): for every undistorted point, where the exported model takes
/// it in the input, against ours, in input pixels. The points are (a) the undistorted positions
/// of a grid over the input and (b) the pixels of an output frame of the same size and camera
/// whose source, by our model, lies in the input.
pub(super) fn forward(model: &DistortionModel, width: u32, height: u32, centre: DVec2, distort: &Radial) -> Stats {
    let mut acc = Acc::default();
    for pd in grid(model, width, height) {
        let (ux, uy) = model.undistort(pd.x, pd.y);
        let back = radially(DVec2::new(ux, uy), centre, |r| Some(distort(r)));
        acc.push(back.map_or(f64::INFINITY, |b| (b - pd).length()));
    }
    let c = DVec2::new(model.cx, model.cy);
    let r1 = model.r_max(width, height);
    let (w, h) = (f64::from(width.max(1) - 1), f64::from(height.max(1) - 1));
    // Image remaps evaluate the map at whole output pixels.
    for u in frame_grid(width, height).map(|u| u.round()) {
        let Some(src) = radially(u, c, |r| model.inverse_radial(r, r, 0.0, r1)) else { continue };
        if !(src.x >= 0.0 && src.y >= 0.0 && src.x <= w && src.y <= h && model.in_domain(src.x, src.y, 0.0)) {
            continue;
        }
        let back = radially(u, centre, |r| Some(distort(r)));
        acc.push(back.map_or(f64::INFINITY, |b| (b - src).length()));
    }
    acc.stats()
}

/// The inverse (undistortion) direction, the one point undistortion uses (`undistortPoints`,
/// `cam_from_img`): for a grid of input pixels, the undistorted point the other tool computes
/// against ours, in pixels of the undistorted frame.
pub(super) fn inverse(model: &DistortionModel, width: u32, height: u32, centre: DVec2, undistort: &InverseRadial) -> Stats {
    inverse_many(model, width, height, centre, 1, &|rd| vec![undistort(rd)])[0]
}

/// [`inverse`] for `n` variants of the other tool's inverse at once (e.g. several iteration
/// counts): `undistort` gives the n results for one radius.
pub(super) fn inverse_many(
    model: &DistortionModel,
    width: u32,
    height: u32,
    centre: DVec2,
    n: usize,
    undistort: &dyn Fn(f64) -> Vec<Option<f64>>,
) -> Vec<Stats> {
    let mut acc: Vec<Acc> = (0..n).map(|_| Acc::default()).collect();
    for pd in grid(model, width, height) {
        let (ux, uy) = model.undistort(pd.x, pd.y);
        let ours = DVec2::new(ux, uy);
        let v = pd - centre;
        let r = v.length();
        let results = if r == 0.0 { vec![Some(0.0); n] } else { undistort(r) };
        for (a, res) in acc.iter_mut().zip(results) {
            let tool = res.map(|ru| if r == 0.0 { centre } else { centre + v * (ru / r) });
            a.push(tool.map_or(f64::INFINITY, |t| (t - ours).length()));
        }
    }
    acc.iter().map(Acc::stats).collect()
}

/// The distances from `centre` of the grid's points (inside the picture): the distorted radii
/// [`inverse`] evaluates a tool's inverse at.
pub(super) fn radii(model: &DistortionModel, width: u32, height: u32, centre: DVec2) -> Vec<f64> {
    grid(model, width, height).map(|p| (p - centre).length()).collect()
}

/// The largest undistorted radius about `centre` over the image, by our model.
pub(super) fn max_undistorted_radius(model: &DistortionModel, width: u32, height: u32, centre: DVec2) -> f64 {
    grid(model, width, height)
        .map(|p| {
            let (x, y) = model.undistort(p.x, p.y);
            (DVec2::new(x, y) - centre).length()
        })
        .fold(0.0, f64::max)
}

/// The exact inverse of an exported radial map, as a tool that iterates to convergence computes
/// it: the smallest r_u in [0, `limit`] with distort(r_u) = r_d (bracketed on a fine grid, then
/// bisected). `None` where the map does not reach r_d.
pub(super) fn exact_inverse<'a>(distort: &'a Radial<'a>, limit: f64) -> impl Fn(f64) -> Option<f64> + 'a {
    const STEPS: usize = 4096;
    let table: Vec<(f64, f64)> = (0..=STEPS)
        .map(|i| {
            let r = limit * i as f64 / STEPS as f64;
            (r, distort(r))
        })
        .collect();
    move |rd: f64| {
        let k = table.windows(2).position(|w| w[0].1 <= rd && rd <= w[1].1)?;
        let (mut lo, mut hi) = (table[k].0, table[k + 1].0);
        for _ in 0..80 {
            let mid = 0.5 * (lo + hi);
            if distort(mid) < rd {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        Some(0.5 * (lo + hi))
    }
}

/// Is `distort` increasing on [0, `limit`] (sampled finely)?
pub(super) fn increasing(distort: &Radial, limit: f64) -> bool {
    let mut prev = distort(0.0);
    (1..=4096).all(|i| {
        let v = distort(limit * f64::from(i) / 4096.0);
        let ok = v > prev;
        prev = v;
        ok
    })
}
