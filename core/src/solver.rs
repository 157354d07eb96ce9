//! Stage 3's inner step (§2.3): the energy E of eq. (5) and its minimisation over
//! (p1, p2, xc, yc) by a damped Newton method with finite differences (Alg. 7, 20, 21). The loop
//! of Alg. 5 that alternates minimisation and a one-slice Hough transform is in
//! [`crate::optimise`].

use glam::DVec2;
use serde::{Deserialize, Serialize};

use crate::cpu::Lanes;
use crate::lines::{LineEquation, LinePoints};
use crate::model::{DistortionModel, ImageCircle, ModelKind};
use crate::params::SolverParams;
use rayon::prelude::*;

#[cfg(target_arch = "x86_64")]
mod lanes;

/// Eq. (5): the sum over lines of the squared distances from the corrected points to the
/// total-least-squares line through them.
pub fn energy(lines: &[LinePoints], model: &DistortionModel) -> f64 {
    // Each point is corrected once (the fit reads its points twice), all lines into one buffer.
    let mut corrected: Vec<DVec2> = Vec::with_capacity(count_points(lines));
    for l in lines {
        model.undistort_into(&l.original, &mut corrected);
    }
    let mut rest = &corrected[..];
    let sets: Vec<&[DVec2]> = lines
        .iter()
        .map(|l| {
            let (set, tail) = rest.split_at(l.original.len());
            rest = tail;
            set
        })
        .collect();
    // The lines' residuals summed in the lines' order.
    LineEquation::residuals(&sets).into_iter().sum()
}

/// [`energy`] of each of `models`, the same bits as one by one: where the CPU has AVX2 or
/// AVX-512 and the models are of one kind, four or eight of them at a time, a model a lane (each
/// line's points read once for all of them); the lines (or else the models) on rayon.
pub fn energies(lines: &[LinePoints], models: &[DistortionModel]) -> Vec<f64> {
    energies_lanes(lines, models, Lanes::widest())
}

/// [`energies`] in vectors of at most `width` models (and at most the CPU's widest).
pub(crate) fn energies_lanes(lines: &[LinePoints], models: &[DistortionModel], width: Lanes) -> Vec<f64> {
    let width = width.min(Lanes::widest());
    #[cfg(not(target_arch = "x86_64"))]
    let _ = width;
    #[cfg(target_arch = "x86_64")]
    if width >= Lanes::Four && models.windows(2).all(|w| w[0].kind == w[1].kind) {
        return lanes::energies(lines, models, width);
    }
    models.par_iter().map(|m| energy(lines, m)).collect()
}

/// Number of points on `lines`.
pub fn count_points(lines: &[LinePoints]) -> usize {
    lines.iter().map(|l| l.len()).sum()
}

/// Why a minimisation stopped.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StopReason {
    /// The Newton step became smaller than TOL·(|d_i| + 1) in every component.
    Converged,
    /// The iteration limit was reached.
    MaxIterations,
    /// Nothing to minimise (no lines).
    NoLines,
}

/// The result of one minimisation (Alg. 7).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Minimisation {
    /// The optimised model (never worse than the input: a step is kept only if E decreases).
    pub model: DistortionModel,
    /// E at the optimised model.
    pub energy: f64,
    /// Newton iterations done.
    pub iterations: u32,
    /// Steps accepted.
    pub accepted: u32,
    /// Why it stopped.
    pub stop: StopReason,
}

/// The optimisation variables d = (p1, p2, xc, yc).
pub(crate) fn to_vars(model: &DistortionModel, w: u32, h: u32) -> [f64; 4] {
    let (p1, p2) = model.normalized(w, h);
    [p1, p2, model.cx, model.cy]
}

/// The model of the unknowns `d` = (p1, p2, xc, yc), defined over `circle` as the model it
/// came from.
pub(crate) fn from_vars(kind: ModelKind, d: &[f64; 4], w: u32, h: u32, circle: Option<ImageCircle>) -> Option<DistortionModel> {
    if kind == ModelKind::Division && (d[0] <= -1.0 || d[1] <= -1.0) {
        return None;
    }
    let m = DistortionModel::from_normalized_within(kind, d[0], d[1], d[2], d[3], w, h, circle);
    (m.k1.is_finite() && m.k2.is_finite()).then_some(m)
}

/// Solve `a x = b` by Gaussian elimination with partial pivoting; `None` if singular.
pub fn solve<const N: usize>(a: [[f64; N]; N], b: [f64; N]) -> Option<[f64; N]> {
    let mut rows: Vec<Vec<f64>> = a.iter().map(|r| r.to_vec()).collect();
    let x = solve_rows(&mut rows, b.to_vec())?;
    let mut out = [0.0; N];
    out.copy_from_slice(&x);
    Some(out)
}

/// [`solve`] for a system of any size (`a` is overwritten); `None` if singular.
pub fn solve_rows(a: &mut [Vec<f64>], mut b: Vec<f64>) -> Option<Vec<f64>> {
    let n = b.len();
    for col in 0..n {
        let pivot = (col..n).max_by(|&i, &j| a[i][col].abs().total_cmp(&a[j][col].abs()))?;
        if !(a[pivot][col].abs() > 1e-300) {
            return None;
        }
        a.swap(col, pivot);
        b.swap(col, pivot);
        for row in col + 1..n {
            let f = a[row][col] / a[col][col];
            for k in col..n {
                a[row][k] -= f * a[col][k];
            }
            b[row] -= f * b[col];
        }
    }
    let mut x = vec![0.0; n];
    for row in (0..n).rev() {
        let mut s = b[row];
        for k in row + 1..n {
            s -= a[row][k] * x[k];
        }
        x[row] = s / a[row][row];
    }
    x.iter().all(|v| v.is_finite()).then_some(x)
}

/// The variables a minimisation (Alg. 7) moves.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Unknowns {
    /// p1 and p2, the centre fixed.
    Distortion,
    /// p1, p2 and the centre (xc, yc).
    DistortionAndCentre,
}

/// Alg. 7: minimise E over (p1, p2) and, with [`Unknowns::DistortionAndCentre`], the centre (xc, yc), by the
/// damped Newton iteration of eq. (11), d ← d + (∇²E + γI)⁻¹(−∇E), with the gradient by forward
/// differences (Alg. 20) and the Hessian by second differences (Alg. 21). A step is accepted only
/// if it lowers E and the model stays one-to-one over the image (Alg. 6); γ is then divided by
/// 10, otherwise multiplied by 10. Stops when every component of the step is below
/// TOL·(|d_i| + 1), or after `max_iterations`.
pub fn minimise(model: &DistortionModel, lines: &[LinePoints], width: u32, height: u32, unknowns: Unknowns, params: &SolverParams) -> Minimisation {
    let kind = model.kind;
    let mut d = to_vars(model, width, height);
    let mut current = *model;
    let mut e0 = energy(lines, &current);
    if lines.is_empty() {
        return Minimisation { model: current, energy: e0, iterations: 0, accepted: 0, stop: StopReason::NoLines };
    }
    let active: Vec<usize> = match unknowns {
        Unknowns::DistortionAndCentre => vec![0, 1, 2, 3],
        Unknowns::Distortion => vec![0, 1],
    };
    let step = [params.h_p, params.h_p, params.h_centre_px, params.h_centre_px];
    let tol = params.tolerance;
    let mut gamma = params.gamma;
    let mut last_step = [0.0f64; 4];
    for i in 0..4 {
        last_step[i] = tol * (d[i].abs() + 2.0);
    }
    let mut iterations = 0;
    let mut accepted = 0;
    let converged = |s: &[f64; 4], d: &[f64; 4]| active.iter().all(|&i| s[i].abs() <= tol * (d[i].abs() + 1.0));
    while !converged(&last_step, &d) && iterations <= params.max_iterations {
        iterations += 1;
        // Alg. 20 and 21.
        let shifted = |i: usize, s: f64| {
            let mut v = d;
            v[i] += s * step[i];
            v
        };
        // The energies of the finite differences (Alg. 20 and 21): every shifted model at once
        // (`energies`: a model a lane, the lines on rayon), each the same bits as alone and put
        // back in its place; a shift that leaves the models' domain costs nothing and is ∞.
        let n = active.len();
        let mut probes: Vec<[f64; 4]> = Vec::with_capacity(2 * n + n * (n - 1) / 2);
        for &i in &active {
            probes.push(shifted(i, 1.0));
            probes.push(shifted(i, -1.0));
        }
        for (a, &i) in active.iter().enumerate() {
            for &j in active.iter().skip(a + 1) {
                let mut v = shifted(i, 1.0);
                v[j] += step[j];
                probes.push(v);
            }
        }
        let models: Vec<Option<DistortionModel>> = probes.iter().map(|v| from_vars(kind, v, width, height, model.circle)).collect();
        let valid: Vec<DistortionModel> = models.iter().flatten().copied().collect();
        let mut valid_energies = energies(lines, &valid).into_iter();
        let energies: Vec<f64> = models.iter().map(|m| m.map_or(f64::INFINITY, |_| valid_energies.next().unwrap_or(f64::INFINITY))).collect();
        let mut e_plus = [0.0; 4];
        let mut e_minus = [0.0; 4];
        for (a, &i) in active.iter().enumerate() {
            e_plus[i] = energies[2 * a];
            e_minus[i] = energies[2 * a + 1];
        }
        let mut hess = [[0.0f64; 4]; 4];
        let mut rhs = [0.0f64; 4];
        let mut next_pair = 2 * n;
        for (a, &i) in active.iter().enumerate() {
            rhs[a] = -(e_plus[i] - e0) / step[i];
            hess[a][a] = (e_plus[i] + e_minus[i] - 2.0 * e0) / (step[i] * step[i]) + gamma;
            for (b, &j) in active.iter().enumerate().skip(a + 1) {
                let e_ij = energies[next_pair];
                next_pair += 1;
                let h = ((e_ij - e_plus[i]) / step[j] - (e_plus[j] - e0) / step[j]) / step[i];
                hess[a][b] = h;
                hess[b][a] = h;
            }
        }
        for a in n..4 {
            hess[a][a] = 1.0;
        }
        let z = solve(hess, rhs).filter(|z| z.iter().all(|v| v.is_finite()));
        let Some(z) = z else {
            gamma *= 10.0;
            continue;
        };
        let mut full = [0.0f64; 4];
        for (a, &i) in active.iter().enumerate() {
            full[i] = z[a];
        }
        last_step = full;
        let mut next = d;
        for i in 0..4 {
            next[i] += full[i];
        }
        let candidate = from_vars(kind, &next, width, height, model.circle);
        let e1 = candidate.map_or(f64::INFINITY, |m| energy(lines, &m));
        match candidate {
            Some(m) if e1 < e0 && m.is_invertible(width, height) => {
                d = next;
                current = m;
                e0 = e1;
                gamma /= 10.0;
                accepted += 1;
            }
            _ => gamma *= 10.0,
        }
        if !gamma.is_finite() {
            break;
        }
    }
    let stop = if converged(&last_step, &d) { StopReason::Converged } else { StopReason::MaxIterations };
    Minimisation { model: current, energy: e0, iterations, accepted, stop }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn energies_of_many_models_are_each_models_energy() {
        // Lines of 0 to 513 points near straight lines, coincident points (no line), a NaN, and a
        // point where the first division model's denominator is 0 (the point itself); models of
        // both kinds with mild and strong coefficients of both signs and centres off the image's,
        // every count up to a group of eight and a group of four past two groups of eight (the
        // last group padded), and models of both kinds mixed (model by model).
        let mut rnd = crate::testing::xorshift(9191);
        let mut unit = move || (rnd() % 1_000_000) as f64 / 1_000_000.0;
        let (cx, cy) = (400.0, 300.0);
        let mut lines: Vec<LinePoints> = [0usize, 1, 2, 3, 5, 17, 40, 200, 513, 64]
            .iter()
            .map(|&n| {
                let (a, b, c) = (unit() * 6.0, unit() * 700.0, unit() * 500.0);
                let original = (0..n).map(|i| DVec2::new(b + i as f64 * a.cos() + unit() - 0.5, c + i as f64 * a.sin() + unit() * 0.2)).collect();
                LinePoints { original, ..Default::default() }
            })
            .collect();
        lines.push(LinePoints { original: vec![DVec2::new(3.0, 4.0); 9], ..Default::default() });
        lines.push(LinePoints { original: vec![DVec2::new(1.0, 2.0), DVec2::new(f64::NAN, 0.0), DVec2::new(2.0, 5.0)], ..Default::default() });
        lines[7].original[3] = DVec2::new(cx + 250.0, cy);
        let mut models = |kind: ModelKind, n: usize| -> Vec<DistortionModel> {
            (0..n)
                .map(|i| {
                    let scale = [1e-7, 1e-6, 4e-6][i % 3];
                    let (k1, k2) = ((unit() - 0.5) * scale, (unit() - 0.5) * scale * 1e-6);
                    DistortionModel { kind, k1, k2, cx: cx + (unit() - 0.5) * 80.0, cy: cy + (unit() - 0.5) * 60.0, circle: None }
                })
                .collect()
        };
        let bits = |v: &[f64]| v.iter().map(|e| e.to_bits()).collect::<Vec<_>>();
        for kind in [ModelKind::Division, ModelKind::Polynomial] {
            for n in (0..=9).chain([16, 17, 20]) {
                let mut ms = models(kind, n);
                if kind == ModelKind::Division && n > 0 {
                    ms[0] = DistortionModel { kind, k1: -1.0 / 250.0f64.powi(2), k2: 0.0, cx, cy, circle: None };
                }
                let each: Vec<f64> = ms.iter().map(|m| energy(&lines, m)).collect();
                assert!(each.iter().all(|e| !e.is_nan()), "{each:?}");
                for width in Lanes::all() {
                    assert_eq!(bits(&energies_lanes(&lines, &ms, width)), bits(&each), "{kind:?}, {n} models, {width:?}");
                }
            }
        }
        let mut mixed = models(ModelKind::Division, 5);
        mixed.extend(models(ModelKind::Polynomial, 6));
        let each: Vec<f64> = mixed.iter().map(|m| energy(&lines, m)).collect();
        assert_eq!(bits(&energies(&lines, &mixed)), bits(&each));
        assert_eq!(bits(&energies(&[], &mixed[..3])), bits(&[energy(&[], &mixed[0]); 3]));
    }

    #[test]
    fn gauss_solves_a_4x4_system() {
        let a = [[4.0, 1.0, 0.5, 0.0], [1.0, 3.0, 0.0, 0.2], [0.5, 0.0, 2.0, 0.1], [0.0, 0.2, 0.1, 1.0]];
        let x = [1.0, -2.0, 0.5, 3.0];
        let mut b = [0.0; 4];
        for i in 0..4 {
            for j in 0..4 {
                b[i] += a[i][j] * x[j];
            }
        }
        let y = solve(a, b).unwrap();
        for i in 0..4 {
            assert!((x[i] - y[i]).abs() < 1e-12);
        }
        assert!(solve([[1.0, 2.0], [2.0, 4.0]], [1.0, 2.0]).is_none());
    }
}
