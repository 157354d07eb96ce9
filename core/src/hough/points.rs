//! Alg. 9–11 on the points of a Hough call: each edge point corrected by a model, its tangent's
//! orientation updated (Alg. 9), and the vote points of a slice (Alg. 11: the corrected point
//! relative to the slice's centre, with the angle cell of its corrected tangent), eight or four
//! points at a time in AVX-512 or AVX2 lanes where the CPU has them ([`Lanes`]), the same bits as
//! one by one.

use glam::DVec2;

use super::grid::{HoughGrid, VotePoint};
use crate::cpu::Lanes;
use crate::model::DistortionModel;

/// An edge point after the initial model of a Hough call (Alg. 10's `contours_modified`).
#[derive(Clone, Copy, Debug)]
pub(super) struct PreparedPoint {
    pub(super) original: DVec2,
    pub(super) tangent: DVec2,
    pub(super) corrected: DVec2,
    pub(super) corrected_tangent: DVec2,
}

/// Alg. 9: the orientation of a tangent `t` at `p` after correction by `model`.
pub fn orientation_update(model: &DistortionModel, p: DVec2, t: DVec2) -> DVec2 {
    let (ax, ay) = model.undistort(p.x, p.y);
    let (bx, by) = model.undistort(p.x + t.x, p.y + t.y);
    let d = DVec2::new(bx - ax, by - ay);
    let n2 = d.length_squared();
    if n2 > 0.0 && n2.is_finite() {
        d / n2.sqrt()
    } else {
        t
    }
}

/// Alg. 9–10 for one point: its position and tangent after correction by `model` (unchanged by
/// the identity, which every call's slice p = 0 is).
pub(super) fn correct_point(model: &DistortionModel, p: DVec2, t: DVec2) -> (DVec2, DVec2) {
    if model.is_identity() {
        (p, t)
    } else {
        let (x, y) = model.undistort(p.x, p.y);
        (DVec2::new(x, y), orientation_update(model, p, t))
    }
}

/// [`correct_point`] of the corrected positions and tangents of `pts` (Alg. 9–11 of one slice),
/// eight points at a time in AVX-512 vectors or four in AVX2 vectors where the CPU has them (at
/// most `width`): the same operations lane by
/// lane as [`DistortionModel::undistort`] and [`orientation_update`] (products, sums, quotients
/// and the square root, each correctly rounded, in their order; the branches as selections), so
/// the same bits (tested).
#[cfg(test)]
fn correct_points(model: &DistortionModel, pts: &[PreparedPoint], width: Lanes) -> Vec<(DVec2, DVec2)> {
    let mut out = Vec::with_capacity(pts.len());
    correct_points_each(model, pts, width, |c| match c {
        Corrected::Eight(eight) => out.extend(eight),
        Corrected::Four(four) => out.extend(four),
        Corrected::One(one) => out.push(one),
    });
    out
}

/// Points corrected by [`correct_points_each`]: a group of eight in AVX-512 lanes or of four in
/// AVX2 lanes (only where the CPU has them), or one.
#[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
enum Corrected {
    Eight([(DVec2, DVec2); 8]),
    Four([(DVec2, DVec2); 4]),
    One((DVec2, DVec2)),
}

/// [`correct_points`] in vectors of at most `width` points (and at most the CPU's widest),
/// handed to `each` in the points' order: every group of eight as [`correct8_avx512`] corrects
/// them, then every group of four of the rest as [`correct4_avx2`] does (as they are for the
/// identity), then the points after the last group one by one.
#[inline(always)]
fn correct_points_each(model: &DistortionModel, pts: &[PreparedPoint], width: Lanes, mut each: impl FnMut(Corrected)) {
    let width = width.min(Lanes::widest());
    #[cfg(not(target_arch = "x86_64"))]
    let _ = width;
    #[allow(unused_mut)]
    let mut rest = pts;
    #[cfg(target_arch = "x86_64")]
    {
        let identity = model.is_identity();
        if width >= Lanes::Eight {
            for g in rest.chunks_exact(8) {
                each(Corrected::Eight(if identity {
                    std::array::from_fn(|i| (g[i].corrected, g[i].corrected_tangent))
                } else {
                    // SAFETY: eight lanes only where the CPU has AVX-512 (`Lanes::widest`); `g`
                    // holds eight points.
                    unsafe { correct8_avx512(model, std::array::from_fn(|i| &g[i])) }
                }));
            }
            rest = &rest[rest.len() / 8 * 8..];
        }
        if width >= Lanes::Four {
            for g in rest.chunks_exact(4) {
                each(Corrected::Four(if identity {
                    [0, 1, 2, 3].map(|i| (g[i].corrected, g[i].corrected_tangent))
                } else {
                    // SAFETY: four lanes only where the CPU has AVX2 (`Lanes::widest`); `g` holds
                    // four points.
                    unsafe { correct4_avx2(model, [&g[0], &g[1], &g[2], &g[3]]) }
                }));
            }
            rest = &rest[rest.len() / 4 * 4..];
        }
    }
    for pp in rest {
        each(Corrected::One(correct_point(model, pp.corrected, pp.corrected_tangent)));
    }
}

/// Alg. 11's vote points of one slice: `pts` corrected by the slice's `model` ([`correct_point`]),
/// relative to `centre`, each with the angle cell of its corrected tangent
/// ([`HoughGrid::angle_of_tangent`]), pushed to `out` in the points' order; eight at a time in
/// AVX-512 lanes or four in AVX2 lanes where the CPU has them (at most `width`;
/// [`correct_points_each`], [`HoughGrid::angles_of_tangents8_avx512`],
/// [`HoughGrid::angles_of_tangents4_avx2`]): the same bits (tested).
pub(super) fn push_vote_points(model: &DistortionModel, grid: &HoughGrid, centre: DVec2, pts: &[PreparedPoint], width: Lanes, out: &mut Vec<VotePoint>) {
    let vote_point = |q: DVec2, angle: u32| {
        let rel = q - centre;
        VotePoint { x: rel.x as f32, y: rel.y as f32, angle, _pad: 0 }
    };
    correct_points_each(model, pts, width, |c| match c {
        #[cfg(target_arch = "x86_64")]
        Corrected::Eight(eight) => {
            // SAFETY: groups of eight come only where the CPU has AVX-512 (`correct_points_each`).
            let angles = unsafe { grid.angles_of_tangents8_avx512(eight.map(|c| c.1)) };
            out.extend(eight.into_iter().zip(angles).map(|((q, _), angle)| vote_point(q, angle)));
        }
        #[cfg(not(target_arch = "x86_64"))]
        Corrected::Eight(eight) => out.extend(eight.into_iter().map(|(q, t)| vote_point(q, grid.angle_of_tangent(t)))),
        #[cfg(target_arch = "x86_64")]
        Corrected::Four(four) => {
            // SAFETY: groups of four come only where the CPU has AVX2 (`correct_points_each`).
            let angles = unsafe { grid.angles_of_tangents4_avx2(four.map(|c| c.1)) };
            out.extend(four.into_iter().zip(angles).map(|((q, _), angle)| vote_point(q, angle)));
        }
        #[cfg(not(target_arch = "x86_64"))]
        Corrected::Four(four) => out.extend(four.into_iter().map(|(q, t)| vote_point(q, grid.angle_of_tangent(t)))),
        Corrected::One((q, t)) => out.push(vote_point(q, grid.angle_of_tangent(t))),
    });
}

/// [`correct4_avx2`] of eight points in AVX-512 lanes: the same operations lane by lane.
///
/// # Safety
/// The CPU must have AVX-512 F ([`crate::cpu::has_avx512`]).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn correct8_avx512(model: &DistortionModel, pts: [&PreparedPoint; 8]) -> [(DVec2, DVec2); 8] {
    use std::arch::x86_64::*;
    let lane = |f: fn(&PreparedPoint) -> f64| _mm512_setr_pd(f(pts[0]), f(pts[1]), f(pts[2]), f(pts[3]), f(pts[4]), f(pts[5]), f(pts[6]), f(pts[7]));
    let (px, py) = (lane(|p| p.corrected.x), lane(|p| p.corrected.y));
    let (tx, ty) = (lane(|p| p.corrected_tangent.x), lane(|p| p.corrected_tangent.y));
    // SAFETY: the CPU has AVX-512 F (this function's own requirement).
    let undistort = |x: __m512d, y: __m512d| unsafe { crate::model::lanes::undistort8(model, x, y) };
    let (ax, ay) = undistort(px, py);
    // `orientation_update`, as in `correct4_avx2`.
    let (bx, by) = undistort(_mm512_add_pd(px, tx), _mm512_add_pd(py, ty));
    let (dx, dy) = (_mm512_sub_pd(bx, ax), _mm512_sub_pd(by, ay));
    let n2 = _mm512_add_pd(_mm512_mul_pd(dx, dx), _mm512_mul_pd(dy, dy));
    let ok = _mm512_cmp_pd_mask::<_CMP_GT_OQ>(n2, _mm512_setzero_pd()) & _mm512_cmp_pd_mask::<_CMP_LT_OQ>(n2, _mm512_set1_pd(f64::INFINITY));
    let len = _mm512_sqrt_pd(n2);
    let (nx, ny) = (_mm512_mask_blend_pd(ok, tx, _mm512_div_pd(dx, len)), _mm512_mask_blend_pd(ok, ty, _mm512_div_pd(dy, len)));
    let (mut v, mut out) = ([[0.0f64; 8]; 4], [(DVec2::ZERO, DVec2::ZERO); 8]);
    for (dst, src) in v.iter_mut().zip([ax, ay, nx, ny]) {
        // SAFETY: eight f64.
        unsafe { _mm512_storeu_pd(dst.as_mut_ptr(), src) };
    }
    for (i, o) in out.iter_mut().enumerate() {
        *o = (DVec2::new(v[0][i], v[1][i]), DVec2::new(v[2][i], v[3][i]));
    }
    out
}

/// [`correct_point`] (not the identity) of four points in AVX2 lanes.
///
/// # Safety
/// The CPU must have AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn correct4_avx2(model: &DistortionModel, pts: [&PreparedPoint; 4]) -> [(DVec2, DVec2); 4] {
    use std::arch::x86_64::*;
    let lane = |f: fn(&PreparedPoint) -> f64| _mm256_setr_pd(f(pts[0]), f(pts[1]), f(pts[2]), f(pts[3]));
    let (px, py) = (lane(|p| p.corrected.x), lane(|p| p.corrected.y));
    let (tx, ty) = (lane(|p| p.corrected_tangent.x), lane(|p| p.corrected_tangent.y));
    // SAFETY: the CPU has AVX2 (this function's own requirement).
    let undistort = |x: __m256d, y: __m256d| unsafe { crate::model::lanes::undistort4(model, x, y) };
    let (ax, ay) = undistort(px, py);
    // `orientation_update`: the difference of the corrected ends of the tangent, over its length
    // where that is positive and finite, else the tangent.
    let (bx, by) = undistort(_mm256_add_pd(px, tx), _mm256_add_pd(py, ty));
    let (dx, dy) = (_mm256_sub_pd(bx, ax), _mm256_sub_pd(by, ay));
    let n2 = _mm256_add_pd(_mm256_mul_pd(dx, dx), _mm256_mul_pd(dy, dy));
    let ok = _mm256_and_pd(_mm256_cmp_pd::<_CMP_GT_OQ>(n2, _mm256_setzero_pd()), _mm256_cmp_pd::<_CMP_LT_OQ>(n2, _mm256_set1_pd(f64::INFINITY)));
    let len = _mm256_sqrt_pd(n2);
    let (nx, ny) = (_mm256_blendv_pd(tx, _mm256_div_pd(dx, len), ok), _mm256_blendv_pd(ty, _mm256_div_pd(dy, len), ok));
    let (mut v, mut out) = ([[0.0f64; 4]; 4], [(DVec2::ZERO, DVec2::ZERO); 4]);
    for (dst, src) in v.iter_mut().zip([ax, ay, nx, ny]) {
        // SAFETY: four f64.
        unsafe { _mm256_storeu_pd(dst.as_mut_ptr(), src) };
    }
    for (i, o) in out.iter_mut().enumerate() {
        *o = (DVec2::new(v[0][i], v[1][i]), DVec2::new(v[2][i], v[3][i]));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::ModelKind;
    use crate::params::HoughParams;

    #[test]
    fn the_points_corrected_in_lanes_are_those_corrected_one_by_one() {
        let mut next = crate::testing::xorshift(5150);
        let mut unit = move || (next() % 1_000_003) as f64 / 1_000_003.0;
        let mut pts: Vec<PreparedPoint> = (0..1007)
            .map(|_| {
                let p = DVec2::new(unit() * 800.0 - 100.0, unit() * 600.0 - 100.0);
                let a = unit() * std::f64::consts::TAU;
                PreparedPoint { original: p, tangent: DVec2::ZERO, corrected: p, corrected_tangent: DVec2::new(a.cos(), a.sin()) }
            })
            .collect();
        // The centre itself, a point where the division's denominator vanishes (r² = 1/−k1 for
        // k1 < 0), non-finite inputs.
        let (cx, cy) = (300.0, 200.0);
        let k1 = -1.0 / 250.0f64.powi(2);
        pts[0].corrected = DVec2::new(cx, cy);
        pts[1].corrected = DVec2::new(cx + 250.0, cy);
        pts[2].corrected = DVec2::new(f64::NAN, 1.0);
        pts[3].corrected_tangent = DVec2::new(f64::INFINITY, 0.0);
        pts[4].corrected_tangent = DVec2::ZERO;
        for m in [
            DistortionModel { kind: ModelKind::Division, k1: 3e-7, k2: -2e-13, cx, cy, circle: None },
            DistortionModel { kind: ModelKind::Division, k1, k2: 0.0, cx, cy, circle: None },
            DistortionModel { kind: ModelKind::Polynomial, k1: -4e-7, k2: 1e-13, cx, cy, circle: None },
            DistortionModel::identity(ModelKind::Division, cx, cy),
        ] {
            let bits = |v: DVec2| (v.x.to_bits(), v.y.to_bits());
            let one: Vec<_> = pts.iter().map(|p| correct_point(&m, p.corrected, p.corrected_tangent)).map(|(q, t)| (bits(q), bits(t))).collect();
            for width in Lanes::all() {
                // 1007 points: at the widest, eight at a time, then four, then three one by one.
                let fast: Vec<_> = correct_points(&m, &pts, width).into_iter().map(|(q, t)| (bits(q), bits(t))).collect();
                assert_eq!(fast, one, "{m:?} {width:?}");
            }
            // The vote points (eight or four at a time where the CPU has the vectors) are each
            // point's own.
            let grid = HoughGrid::new(&HoughParams::default(), 1000.0);
            let centre = DVec2::new(cx, cy);
            let each: Vec<VotePoint> = pts
                .iter()
                .map(|p| {
                    let (q, t) = correct_point(&m, p.corrected, p.corrected_tangent);
                    VotePoint { x: (q.x - cx) as f32, y: (q.y - cy) as f32, angle: grid.angle_of_tangent(t), _pad: 0 }
                })
                .collect();
            let key = |v: &VotePoint| (v.x.to_bits(), v.y.to_bits(), v.angle);
            for width in Lanes::all() {
                let mut votes = Vec::new();
                push_vote_points(&m, &grid, centre, &pts, width, &mut votes);
                assert_eq!(votes.iter().map(key).collect::<Vec<_>>(), each.iter().map(key).collect::<Vec<_>>(), "{m:?} {width:?}");
            }
        }
    }
}
