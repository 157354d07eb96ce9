//! The energies of eq. (5) of several models at once, a model a lane (AVX2: four, AVX-512:
//! eight): each line's points are read once for all the models, corrected in the lanes, and their
//! sums and moments accumulated lane by lane with the operations of [`crate::lines::Scatter`]'s,
//! in its order, so that every model's energy is the same bits as [`super::energy`]'s.

use std::arch::x86_64::*;

use glam::DVec2;
use rayon::prelude::*;

use crate::cpu::Lanes;
use crate::lines::{LinePoints, Scatter};
use crate::model::lanes::{undistort4_each, undistort8_each, Models4, Models8};
use crate::model::DistortionModel;

/// [`super::energies_lanes`] where the models are of one kind and `width` is four or eight lanes
/// (and the CPU has them): the models in groups of `width` (the last padded with copies of its
/// first), every line of every group a task on rayon, and each model's residuals summed in the
/// lines' order, as [`super::energy`] sums them.
pub(super) fn energies(lines: &[LinePoints], models: &[DistortionModel], width: Lanes) -> Vec<f64> {
    let Some(&first) = models.first() else { return Vec::new() };
    let (eight, w) = if width >= Lanes::Eight { (true, 8) } else { (false, 4) };
    let groups: Vec<[DistortionModel; 8]> = models.chunks(w).map(|g| std::array::from_fn(|i| g.get(i).copied().unwrap_or(g[0]))).collect();
    let kind = first.kind;
    let nl = lines.len();
    let residuals: Vec<[f64; 8]> = (0..groups.len() * nl)
        .into_par_iter()
        .map_init(
            || (Vec::new(), Vec::new()),
            |(scratch8, scratch4), t| {
                let (group, points) = (&groups[t / nl], &lines[t % nl].original);
                if eight {
                    // SAFETY: eight lanes only where the CPU has AVX-512 F (`Lanes::widest`, which
                    // the caller's width is capped at).
                    unsafe { line_residuals8(&Models8::each(kind, group), points, scratch8) }
                } else {
                    let four: [DistortionModel; 4] = std::array::from_fn(|i| group[i]);
                    // SAFETY: four lanes only where the CPU has AVX2 (as above).
                    let r = unsafe { line_residuals4(&Models4::each(kind, &four), points, scratch4) };
                    [r[0], r[1], r[2], r[3], 0.0, 0.0, 0.0, 0.0]
                }
            },
        )
        .collect();
    (0..models.len())
        .map(|m| {
            let (g, lane) = (m / w, m % w);
            residuals[g * nl..(g + 1) * nl].iter().map(|r| r[lane]).sum()
        })
        .collect()
}

/// The residual ([`Scatter::residual`]) of the points of one line corrected by each of the eight
/// models of `models`: [`Scatter::of`]'s sums (from zero, in the points' order), mean and centred
/// moments, lane by lane; 0 in every lane with fewer than two points. `scratch` keeps the
/// corrected points between the two passes.
///
/// # Safety
/// The CPU must have AVX-512 F.
#[target_feature(enable = "avx512f")]
unsafe fn line_residuals8(models: &Models8, points: &[DVec2], scratch: &mut Vec<[__m512d; 2]>) -> [f64; 8] {
    if points.len() < 2 {
        return [0.0; 8];
    }
    scratch.clear();
    let (mut sx, mut sy) = (_mm512_setzero_pd(), _mm512_setzero_pd());
    for p in points {
        // SAFETY: the CPU has AVX-512 F.
        let (x, y) = unsafe { undistort8_each(models, _mm512_set1_pd(p.x), _mm512_set1_pd(p.y)) };
        scratch.push([x, y]);
        sx = _mm512_add_pd(sx, x);
        sy = _mm512_add_pd(sy, y);
    }
    let n = _mm512_set1_pd(points.len() as f64);
    let (mx, my) = (_mm512_div_pd(sx, n), _mm512_div_pd(sy, n));
    let (mut sxx, mut sxy, mut syy) = (_mm512_setzero_pd(), _mm512_setzero_pd(), _mm512_setzero_pd());
    for &[x, y] in scratch.iter() {
        let (dx, dy) = (_mm512_sub_pd(x, mx), _mm512_sub_pd(y, my));
        sxx = _mm512_add_pd(sxx, _mm512_mul_pd(dx, dx));
        sxy = _mm512_add_pd(sxy, _mm512_mul_pd(dx, dy));
        syy = _mm512_add_pd(syy, _mm512_mul_pd(dy, dy));
    }
    let lanes = |v: __m512d| -> [f64; 8] {
        let mut a = [0.0; 8];
        // SAFETY: eight f64 stored to an array of eight; the CPU has AVX-512 F.
        unsafe { _mm512_storeu_pd(a.as_mut_ptr(), v) };
        a
    };
    let (mx, my, sxx, sxy, syy) = (lanes(mx), lanes(my), lanes(sxx), lanes(sxy), lanes(syy));
    std::array::from_fn(|k| Scatter { mean: DVec2::new(mx[k], my[k]), sxx: sxx[k], sxy: sxy[k], syy: syy[k] }.residual())
}

/// [`line_residuals8`] in AVX2 lanes: four models.
///
/// # Safety
/// The CPU must have AVX2.
#[target_feature(enable = "avx2")]
unsafe fn line_residuals4(models: &Models4, points: &[DVec2], scratch: &mut Vec<[__m256d; 2]>) -> [f64; 4] {
    if points.len() < 2 {
        return [0.0; 4];
    }
    scratch.clear();
    let (mut sx, mut sy) = (_mm256_setzero_pd(), _mm256_setzero_pd());
    for p in points {
        // SAFETY: the CPU has AVX2.
        let (x, y) = unsafe { undistort4_each(models, _mm256_set1_pd(p.x), _mm256_set1_pd(p.y)) };
        scratch.push([x, y]);
        sx = _mm256_add_pd(sx, x);
        sy = _mm256_add_pd(sy, y);
    }
    let n = _mm256_set1_pd(points.len() as f64);
    let (mx, my) = (_mm256_div_pd(sx, n), _mm256_div_pd(sy, n));
    let (mut sxx, mut sxy, mut syy) = (_mm256_setzero_pd(), _mm256_setzero_pd(), _mm256_setzero_pd());
    for &[x, y] in scratch.iter() {
        let (dx, dy) = (_mm256_sub_pd(x, mx), _mm256_sub_pd(y, my));
        sxx = _mm256_add_pd(sxx, _mm256_mul_pd(dx, dx));
        sxy = _mm256_add_pd(sxy, _mm256_mul_pd(dx, dy));
        syy = _mm256_add_pd(syy, _mm256_mul_pd(dy, dy));
    }
    let lanes = |v: __m256d| -> [f64; 4] {
        let mut a = [0.0; 4];
        // SAFETY: four f64 stored to an array of four; the CPU has AVX.
        unsafe { _mm256_storeu_pd(a.as_mut_ptr(), v) };
        a
    };
    let (mx, my, sxx, sxy, syy) = (lanes(mx), lanes(my), lanes(sxx), lanes(sxy), lanes(syy));
    std::array::from_fn(|k| Scatter { mean: DVec2::new(mx[k], my[k]), sxx: sxx[k], sxy: sxy[k], syy: syy[k] }.residual())
}
