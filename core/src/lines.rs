//! Lines and their points: total-least-squares fitting, and the CPU half of the improved Hough
//! transform after voting — line capture (Alg. 13), orientation consistency (Alg. 15–16),
//! removal and joining (Alg. 17–18) and the refit (Alg. 19).

use glam::DVec2;
use serde::{Deserialize, Serialize};

/// A line `a x + b y + c = 0` with (a, b) a unit normal.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct LineEquation {
    /// Normal, x component.
    pub a: f64,
    /// Normal, y component.
    pub b: f64,
    /// Offset.
    pub c: f64,
}

impl LineEquation {
    /// Signed distance from `p` to the line.
    #[inline]
    pub fn eval(&self, p: DVec2) -> f64 {
        self.a * p.x + self.b * p.y + self.c
    }

    /// Unit direction of the line, (b, −a).
    #[inline]
    pub fn direction(&self) -> DVec2 {
        DVec2::new(self.b, -self.a)
    }

    /// The total-least-squares line of `points` (orthogonal regression: the normal is the
    /// eigenvector of the smallest eigenvalue of the scatter matrix) and the sum of squared
    /// distances. `None` with fewer than two distinct points.
    pub fn fit(points: impl Iterator<Item = DVec2> + Clone) -> Option<(LineEquation, f64)> {
        Scatter::of(points)?.line()
    }

    /// [`fit`](Self::fit)'s sum of squared distances of each point set of `sets` (0 where it
    /// gives no line), the same bits: the sets' sums are accumulated four sets at a time, each
    /// in its own order (four independent chains of additions, where one set's chain waits on
    /// each addition's latency), the sets taken in order of length so that four run side by side
    /// for most of their points.
    pub fn residuals(sets: &[&[DVec2]]) -> Vec<f64> {
        let mut out = vec![0.0; sets.len()];
        let mut order: Vec<usize> = (0..sets.len()).collect();
        order.sort_by_key(|&i| sets[i].len());
        let mut groups = order.chunks_exact(4);
        for g in &mut groups {
            let scatters = Scatter::of_four([sets[g[0]], sets[g[1]], sets[g[2]], sets[g[3]]]);
            for (&i, sc) in g.iter().zip(scatters) {
                out[i] = sc.map_or(0.0, |sc| sc.residual());
            }
        }
        for &i in groups.remainder() {
            out[i] = Self::fit(sets[i].iter().copied()).map_or(0.0, |(_, ss)| ss);
        }
        out
    }
}

/// The sums of [`LineEquation::fit`]: the number of points, their mean and the centred second
/// moments (the scatter matrix [[sxx, sxy], [sxy, syy]]).
#[derive(Clone, Copy, Debug)]
pub(crate) struct Scatter {
    pub(crate) mean: DVec2,
    pub(crate) sxx: f64,
    pub(crate) sxy: f64,
    pub(crate) syy: f64,
}

impl Scatter {
    /// The sums of `points`, in their order; `None` with fewer than two.
    fn of(points: impl Iterator<Item = DVec2> + Clone) -> Option<Self> {
        let mut n = 0usize;
        let mut mean = DVec2::ZERO;
        for p in points.clone() {
            n += 1;
            mean += p;
        }
        if n < 2 {
            return None;
        }
        mean /= n as f64;
        let (mut sxx, mut sxy, mut syy) = (0.0, 0.0, 0.0);
        for p in points {
            let d = p - mean;
            sxx += d.x * d.x;
            sxy += d.x * d.y;
            syy += d.y * d.y;
        }
        Some(Scatter { mean, sxx, sxy, syy })
    }

    /// [`Scatter::of`] of four point sets: the same additions, set by set in the same order,
    /// interleaved over the points the four have in common and then each set's rest.
    fn of_four(sets: [&[DVec2]; 4]) -> [Option<Self>; 4] {
        let common = sets.iter().map(|s| s.len()).min().unwrap_or(0);
        let heads = sets.map(|s| &s[..common]);
        let mut sums = [DVec2::ZERO; 4];
        for i in 0..common {
            for k in 0..4 {
                sums[k] += heads[k][i];
            }
        }
        for k in 0..4 {
            for &p in &sets[k][common..] {
                sums[k] += p;
            }
        }
        let means: [DVec2; 4] = std::array::from_fn(|k| sums[k] / sets[k].len() as f64);
        let mut moments = [[0.0f64; 3]; 4];
        let add = |m: &mut [f64; 3], d: DVec2| {
            m[0] += d.x * d.x;
            m[1] += d.x * d.y;
            m[2] += d.y * d.y;
        };
        for i in 0..common {
            for k in 0..4 {
                add(&mut moments[k], heads[k][i] - means[k]);
            }
        }
        for k in 0..4 {
            for &p in &sets[k][common..] {
                add(&mut moments[k], p - means[k]);
            }
        }
        std::array::from_fn(|k| (sets[k].len() >= 2).then_some(Scatter { mean: means[k], sxx: moments[k][0], sxy: moments[k][1], syy: moments[k][2] }))
    }

    /// The sum of squared distances of [`Scatter::line`], 0 where it gives no line: a set's
    /// residual in [`LineEquation::residuals`].
    pub(crate) fn residual(&self) -> f64 {
        self.line().map_or(0.0, |(_, ss)| ss)
    }

    /// The line and the sum of squared distances; `None` when the points all coincide.
    fn line(&self) -> Option<(LineEquation, f64)> {
        let Scatter { mean, sxx, sxy, syy } = *self;
        if sxx + syy <= 0.0 {
            return None;
        }
        // Smallest eigenvalue of [[sxx, sxy], [sxy, syy]] and its eigenvector.
        let half_diff = 0.5 * (sxx - syy);
        let root = half_diff.hypot(sxy);
        let lambda_min = 0.5 * (sxx + syy) - root;
        // The major direction is the eigenvector of the largest eigenvalue; the normal is
        // perpendicular to it. Pick the better-conditioned formula.
        let major = if half_diff >= 0.0 { DVec2::new(half_diff + root, sxy) } else { DVec2::new(sxy, -half_diff + root) };
        let major = major.normalize_or_zero();
        let normal = if major == DVec2::ZERO { DVec2::new(1.0, 0.0) } else { DVec2::new(-major.y, major.x) };
        let line = LineEquation { a: normal.x, b: normal.y, c: -normal.dot(mean) };
        Some((line, lambda_min.max(0.0)))
    }
}

/// A detected line with its points: in the input image (`original`) and as corrected by the
/// model of the Hough call that found them (`corrected`, the space where the line is straight).
#[derive(Clone, Debug, PartialEq, Default, Serialize, Deserialize)]
pub struct LinePoints {
    /// Line equation in the corrected space.
    pub equation: Option<LineEquation>,
    /// Points as found in the input image.
    pub original: Vec<DVec2>,
    /// The same points, corrected.
    pub corrected: Vec<DVec2>,
    /// Original unit tangent of each point's edge (with its polarity), for Alg. 16 and 18.
    #[serde(skip)]
    pub tangents: Vec<DVec2>,
}

impl LinePoints {
    /// Number of points.
    pub fn len(&self) -> usize {
        self.original.len()
    }

    /// True without points.
    pub fn is_empty(&self) -> bool {
        self.original.is_empty()
    }

    /// Alg. 19: refit the equation on the corrected points (with more than two points).
    pub fn refit(&mut self) {
        if self.corrected.len() > 2 {
            if let Some((l, _)) = LineEquation::fit(self.corrected.iter().copied()) {
                self.equation = Some(l);
            }
        }
    }
}

/// A point offered to line capture.
#[derive(Clone, Copy, Debug)]
pub struct CapturePoint {
    /// Position in the input image.
    pub original: DVec2,
    /// Original unit tangent (with polarity), for Alg. 15–16.
    pub tangent: DVec2,
    /// Position corrected by the Hough call's model.
    pub corrected: DVec2,
    /// Tangent corrected by the same model (Alg. 9).
    pub corrected_tangent: DVec2,
}

/// Alg. 13: give each point to the first line (in order of score) whose orientation is within
/// `max_angle` of the point's and which passes within `max_distance` of it, then Alg. 15: in
/// each line, drop the points whose edge polarity is the minority one.
pub fn capture(lines: &[LineEquation], points: &[CapturePoint], max_distance: f64, max_angle_deg: f64) -> Vec<LinePoints> {
    use rayon::prelude::*;
    let dot_min = max_angle_deg.to_radians().cos();
    let mut out: Vec<LinePoints> = lines.iter().map(|&l| LinePoints { equation: Some(l), ..Default::default() }).collect();
    // Each point's line, on every thread (points × lines tests: 1.3 M for the example), then the
    // points handed to their lines in their order, as one loop over them did.
    let tests = CaptureTests::new(lines, dot_min, max_distance);
    let chosen: Vec<Option<usize>> = points.par_iter().with_min_len(1024).map(|p| tests.first_line(p)).collect();
    for (p, k) in points.iter().zip(chosen) {
        if let Some(lp) = k.and_then(|k| out.get_mut(k)) {
            lp.original.push(p.original);
            lp.corrected.push(p.corrected);
            lp.tangents.push(p.tangent);
        }
    }
    for lp in &mut out {
        ensure_consistent_orientation(lp);
    }
    out
}

/// Alg. 13's test of a point against the lines in their order: within `max_angle` of its
/// orientation (`|direction · tangent| ≥ cos max_angle`; a NaN orientation passes, as the
/// paper's loop let it) and within `max_distance`. Four lines at a time in AVX2 lanes where the
/// CPU has them: the same products and sums in their order, so the same line (tested).
struct CaptureTests<'a> {
    lines: &'a [LineEquation],
    dot_min: f64,
    max_distance: f64,
    /// The lines' a, b and c, four lines a group (the last padded with NaN lines, which no
    /// point passes), where the CPU has AVX2.
    #[cfg(target_arch = "x86_64")]
    groups: Option<Vec<[[f64; 4]; 3]>>,
}

impl<'a> CaptureTests<'a> {
    fn new(lines: &'a [LineEquation], dot_min: f64, max_distance: f64) -> Self {
        #[cfg(target_arch = "x86_64")]
        let groups = crate::cpu::has_avx2_fma().then(|| {
            lines
                .chunks(4)
                .map(|four| {
                    let lane = |f: fn(&LineEquation) -> f64| std::array::from_fn(|i| four.get(i).map_or(f64::NAN, f));
                    [lane(|l| l.a), lane(|l| l.b), lane(|l| l.c)]
                })
                .collect()
        });
        CaptureTests {
            lines,
            dot_min,
            max_distance,
            #[cfg(target_arch = "x86_64")]
            groups,
        }
    }

    /// The first line that `p` passes.
    fn first_line(&self, p: &CapturePoint) -> Option<usize> {
        #[cfg(target_arch = "x86_64")]
        if let Some(groups) = &self.groups {
            // SAFETY: `groups` is made only where the CPU has AVX2.
            return unsafe { self.first_line_avx2(groups, p) };
        }
        self.first_line_scalar(p)
    }

    #[allow(clippy::neg_cmp_op_on_partial_ord)]
    fn first_line_scalar(&self, p: &CapturePoint) -> Option<usize> {
        self.lines.iter().position(|l| !(l.direction().dot(p.corrected_tangent).abs() < self.dot_min) && l.eval(p.corrected).abs() < self.max_distance)
    }

    /// # Safety
    /// The CPU must have AVX2.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn first_line_avx2(&self, groups: &[[[f64; 4]; 3]], p: &CapturePoint) -> Option<usize> {
        use std::arch::x86_64::*;
        let set = _mm256_set1_pd;
        let (tx, ty, x, y) = (set(p.corrected_tangent.x), set(p.corrected_tangent.y), set(p.corrected.x), set(p.corrected.y));
        let (dot_min, max_distance, sign) = (set(self.dot_min), set(self.max_distance), set(-0.0));
        for (g, [a, b, c]) in groups.iter().enumerate() {
            // SAFETY: four f64 each.
            let (a, b, c) = unsafe { (_mm256_loadu_pd(a.as_ptr()), _mm256_loadu_pd(b.as_ptr()), _mm256_loadu_pd(c.as_ptr())) };
            // direction (b, −a) · tangent, then a·x + b·y + c, as `dot` and `eval` compute them.
            let along = _mm256_add_pd(_mm256_mul_pd(b, tx), _mm256_mul_pd(_mm256_xor_pd(a, sign), ty));
            let offset = _mm256_add_pd(_mm256_add_pd(_mm256_mul_pd(a, x), _mm256_mul_pd(b, y)), c);
            let angle_ok = _mm256_cmp_pd::<_CMP_NLT_UQ>(_mm256_andnot_pd(sign, along), dot_min);
            let near = _mm256_cmp_pd::<_CMP_LT_OQ>(_mm256_andnot_pd(sign, offset), max_distance);
            let passed = _mm256_movemask_pd(_mm256_and_pd(angle_ok, near));
            if passed != 0 {
                return Some(4 * g + passed.trailing_zeros() as usize);
            }
        }
        None
    }
}

/// Alg. 15–16: the polarity of a point is the sign of b·cos − a·sin, its original tangent
/// against the line's direction. If a line holds points of both polarities, keep the majority
/// (ties keep the negative ones, as the paper's `s ← −1` branch).
fn ensure_consistent_orientation(lp: &mut LinePoints) {
    let Some(e) = lp.equation else { return };
    let dir = e.direction();
    let polarity: Vec<f64> = lp.tangents.iter().map(|t| dir.dot(*t)).collect();
    let pos = polarity.iter().filter(|&&s| s > 0.0).count();
    let neg = polarity.iter().filter(|&&s| s < 0.0).count();
    if pos == 0 || neg == 0 {
        return;
    }
    let s = if pos > neg { 1.0 } else { -1.0 };
    let keep: Vec<bool> = polarity.iter().map(|&o| s * o >= 0.0).collect();
    retain_by(&mut lp.original, &keep);
    retain_by(&mut lp.corrected, &keep);
    retain_by(&mut lp.tangents, &keep);
}

fn retain_by<T>(v: &mut Vec<T>, keep: &[bool]) {
    let mut i = 0;
    v.retain(|_| {
        let k = keep[i];
        i += 1;
        k
    });
}

/// Constants of Alg. 17.
const MIN_POINTS_IN_LINE: f64 = 20.0;
const MAX_DISTANCE_BETWEEN_LINES: f64 = 10.0;

/// Alg. 17–18: remove lines with few points (fewer than max(20, 5 % of the first line's)) and
/// join pairs of lines that are nearly parallel (|cos| > max(0.95, cos 2·max_angle)), have the
/// same edge polarity, lie on each other (every point of one within 5·max_distance of the other,
/// mean distance under 20) but do not overlap (the mean distance from the projections of one
/// line's points to the nearest point of the other exceeds 10 px): the two pieces of a line the
/// transform split.
pub fn remove_and_join(lines: &mut Vec<LinePoints>, max_distance: f64, max_angle_deg: f64) {
    let dot_min = (2.0 * max_angle_deg).to_radians().cos().max(0.95);
    let min_points = match lines.first() {
        Some(l) => (0.05 * l.len() as f64).max(MIN_POINTS_IN_LINE),
        None => return,
    };
    let mut k = 0;
    while k < lines.len() {
        if (lines[k].len() as f64) < min_points || lines[k].equation.is_none() {
            lines.remove(k);
            continue;
        }
        let mut l = k + 1;
        while l < lines.len() {
            if should_join(&lines[k], &lines[l], dot_min, max_distance) {
                let other = lines.remove(l);
                let lk = &mut lines[k];
                lk.original.extend(other.original);
                lk.corrected.extend(other.corrected);
                lk.tangents.extend(other.tangents);
                continue;
            }
            l += 1;
        }
        k += 1;
    }
    {
        use rayon::prelude::*;
        lines.par_iter_mut().for_each(|lp| lp.refit());
    }
}

fn should_join(k: &LinePoints, l: &LinePoints, dot_min: f64, max_distance: f64) -> bool {
    let (Some(ek), Some(el)) = (k.equation, l.equation) else { return false };
    if l.is_empty() || k.is_empty() || k.tangents.is_empty() || l.tangents.is_empty() {
        return false;
    }
    if (ek.a * el.a + ek.b * el.b).abs() <= dot_min {
        return false;
    }
    // Alg. 18: the first points of both lines must have the same polarity. The two lines are
    // nearly parallel, so both are measured against k's direction (a refitted normal has an
    // arbitrary sign, so each line's own would not compare).
    let dir = ek.direction();
    let (s1, s2) = (dir.dot(k.tangents[0]), dir.dot(l.tangents[0]));
    if !((s1 > 0.0 && s2 > 0.0) || (s1 < 0.0 && s2 < 0.0)) {
        return false;
    }
    // Every point of l close to line k, and close on average.
    let mut sum = 0.0;
    for p in &l.corrected {
        let d = ek.eval(*p).abs();
        if d > 5.0 * max_distance {
            return false;
        }
        sum += d;
    }
    if sum / l.len() as f64 >= MIN_POINTS_IN_LINE {
        return false;
    }
    // The projections of l's points onto k must be far from k's points: collinear pieces, not
    // two overlapping parallel edges.
    let mut gap = 0.0;
    for p in &l.corrected {
        let d = ek.eval(*p);
        let proj = *p - d * DVec2::new(ek.a, ek.b);
        gap += nearest_distance(&k.corrected, proj);
    }
    gap / l.len() as f64 > MAX_DISTANCE_BETWEEN_LINES
}

fn nearest_distance(points: &[DVec2], p: DVec2) -> f64 {
    points.iter().map(|q| q.distance_squared(p)).fold(f64::INFINITY, f64::min).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn residuals_of_many_sets_are_those_of_each_fit() {
        // Sets of every size from 0 to 40 points and a few long ones, in shuffled order (so that
        // the groups of four mix lengths and the common part of a group is short), points on and
        // near lines, coincident points (no line: 0), and a NaN.
        let mut rnd = crate::testing::xorshift(4242);
        let mut unit = move || (rnd() % 1_000_000) as f64 / 1_000_000.0;
        let mut sets: Vec<Vec<DVec2>> = (0..41usize)
            .chain([200, 513, 77, 1000])
            .map(|n| {
                let (a, b, c) = (unit() * 6.0, unit() * 900.0, unit() * 600.0);
                (0..n).map(|i| DVec2::new(b + i as f64 * a.cos() + unit() - 0.5, c + i as f64 * a.sin() + unit() * 0.1)).collect()
            })
            .collect();
        sets.push(vec![DVec2::new(3.0, 4.0); 9]);
        sets.push(vec![DVec2::new(1.0, 2.0), DVec2::new(f64::NAN, 0.0), DVec2::new(2.0, 5.0)]);
        let mut order: Vec<usize> = (0..sets.len()).collect();
        for i in (1..order.len()).rev() {
            order.swap(i, (unit() * (i + 1) as f64) as usize % (i + 1));
        }
        let sets: Vec<&[DVec2]> = order.iter().map(|&i| &sets[i][..]).collect();
        let each: Vec<u64> = sets.iter().map(|s| LineEquation::fit(s.iter().copied()).map_or(0.0, |(_, ss)| ss).to_bits()).collect();
        let many: Vec<u64> = LineEquation::residuals(&sets).into_iter().map(f64::to_bits).collect();
        assert_eq!(many, each);
        assert!(each.iter().filter(|&&b| b == 0).count() >= 3, "the sets of 0 and 1 point and the coincident ones have no line");
        assert!(LineEquation::residuals(&[]).is_empty());
    }

    #[test]
    fn tls_fit_recovers_a_line_and_its_residual() {
        // Points on 0.6x - 0.8y + 2 = 0, two at each position, 0.5 px on either side: the fit is
        // the line itself and the sum of squared distances is n * 0.25.
        let n = DVec2::new(0.6, -0.8);
        let mut pts = Vec::new();
        for i in 0..40 {
            let on = DVec2::new(0.8, 0.6) * (i as f64 * 3.0 - 50.0) - n * 2.0;
            pts.push(on + n * 0.5);
            pts.push(on - n * 0.5);
        }
        let (l, ss) = LineEquation::fit(pts.iter().copied()).unwrap();
        let s = l.a.signum();
        assert!((l.a * s - 0.6).abs() < 1e-9 && (l.b * s + 0.8).abs() < 1e-9, "{l:?}");
        assert!((l.c * s - 2.0).abs() < 1e-9, "{l:?}");
        assert!((ss - 80.0 * 0.25).abs() < 1e-6, "{ss}");
    }

    #[test]
    fn tls_fit_handles_axis_aligned_lines() {
        let v: Vec<DVec2> = (0..10).map(|i| DVec2::new(5.0, i as f64)).collect();
        let (l, ss) = LineEquation::fit(v.iter().copied()).unwrap();
        assert!((l.a.abs() - 1.0).abs() < 1e-12 && l.b.abs() < 1e-12 && ss < 1e-12);
        let h: Vec<DVec2> = (0..10).map(|i| DVec2::new(i as f64, -2.0)).collect();
        let (l, _) = LineEquation::fit(h.iter().copied()).unwrap();
        assert!((l.b.abs() - 1.0).abs() < 1e-12 && (l.eval(DVec2::new(3.0, -2.0))).abs() < 1e-12);
        assert!(LineEquation::fit([DVec2::ONE, DVec2::ONE].into_iter()).is_none());
    }

    fn segment(y: f64, x0: f64, x1: f64, polarity: f64) -> LinePoints {
        let t = DVec2::new(polarity, 0.0);
        let pts: Vec<DVec2> = (0..).map(|i| x0 + i as f64 * 2.0).take_while(|&x| x <= x1).map(|x| DVec2::new(x, y)).collect();
        let mut lp = LinePoints { equation: Some(LineEquation { a: 0.0, b: 1.0, c: -y }), original: pts.clone(), corrected: pts, tangents: vec![] };
        lp.tangents = vec![t; lp.len()];
        lp.refit();
        lp
    }

    #[test]
    fn collinear_pieces_join_and_parallel_edges_do_not() {
        // Two pieces of y = 10 with a gap: joined.
        let mut lines = vec![segment(10.0, 0.0, 100.0, 1.0), segment(10.5, 160.0, 260.0, 1.0)];
        remove_and_join(&mut lines, 3.0, 10.0);
        assert_eq!(lines.len(), 1);
        assert_eq!(lines[0].len(), 51 + 51);
        // Two overlapping parallel edges 4 px apart: kept apart.
        let mut lines = vec![segment(10.0, 0.0, 100.0, 1.0), segment(14.0, 0.0, 100.0, 1.0)];
        remove_and_join(&mut lines, 3.0, 10.0);
        assert_eq!(lines.len(), 2);
        // Opposite polarity: kept apart.
        let mut lines = vec![segment(10.0, 0.0, 100.0, 1.0), segment(10.0, 160.0, 260.0, -1.0)];
        remove_and_join(&mut lines, 3.0, 10.0);
        assert_eq!(lines.len(), 2);
        // Short lines are removed.
        let mut lines = vec![segment(10.0, 0.0, 100.0, 1.0), segment(50.0, 0.0, 20.0, 1.0)];
        remove_and_join(&mut lines, 3.0, 10.0);
        assert_eq!(lines.len(), 1);
    }

    #[test]
    fn capture_takes_the_first_matching_line_and_drops_minority_polarity() {
        let lines = [LineEquation { a: 0.0, b: 1.0, c: -10.0 }, LineEquation { a: 0.0, b: 1.0, c: -12.0 }];
        let mut pts = Vec::new();
        for i in 0..30 {
            let p = DVec2::new(i as f64, 11.0);
            // Tangent along +x: polarity b*cos - a*sin = +1 for the first 20, -1 for the rest.
            let t = if i < 20 { DVec2::X } else { -DVec2::X };
            pts.push(CapturePoint { original: p, tangent: t, corrected: p, corrected_tangent: t });
        }
        // A point with the wrong orientation is not captured.
        let p = DVec2::new(3.0, 10.0);
        pts.push(CapturePoint { original: p, tangent: DVec2::Y, corrected: p, corrected_tangent: DVec2::Y });
        let out = capture(&lines, &pts, 3.5, 10.0);
        assert_eq!(out[0].len(), 20);
        assert_eq!(out[1].len(), 0);
    }

    #[test]
    fn the_lines_tested_four_at_a_time_give_each_point_the_first_line_it_passes() {
        // Random lines (7, 8 and 9 of them: the last group full or padded) and points near
        // them, distances and angles on both sides of the limits and exactly at them, NaN and
        // infinite tangents and positions; every point's line as the one-by-one test gives it.
        let mut next = crate::testing::xorshift(1913);
        let mut unit = move || (next() % 1_000_003) as f64 / 1_000_003.0;
        for n in [1usize, 4, 7, 8, 9] {
            let lines: Vec<LineEquation> = (0..n)
                .map(|_| {
                    let t = unit() * std::f64::consts::TAU;
                    LineEquation { a: t.cos(), b: t.sin(), c: -(unit() * 200.0) }
                })
                .collect();
            let dot_min = 10f64.to_radians().cos();
            let mut pts: Vec<CapturePoint> = (0..4000)
                .map(|i| {
                    let l = lines[i % n];
                    let along = DVec2::new(l.b, -l.a);
                    let foot = DVec2::new(l.a, l.b) * -l.c + along * (unit() * 300.0 - 150.0);
                    let p = foot + DVec2::new(l.a, l.b) * (unit() * 8.0 - 4.0);
                    let turn = (unit() * 24.0 - 12.0).to_radians();
                    let t = DVec2::new(along.x * turn.cos() - along.y * turn.sin(), along.x * turn.sin() + along.y * turn.cos());
                    CapturePoint { original: p, tangent: t, corrected: p, corrected_tangent: t }
                })
                .collect();
            for (i, bad) in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY].into_iter().enumerate() {
                pts[i].corrected_tangent.x = bad;
                pts[10 + i].corrected.y = bad;
            }
            // A NaN orientation on a line passes the angle test.
            let l = lines[0];
            let on = DVec2::new(l.a, l.b) * -l.c;
            pts.push(CapturePoint { original: on, tangent: DVec2::NAN, corrected: on, corrected_tangent: DVec2::new(f64::NAN, 1.0) });
            // Exactly at the distance limit (not within it).
            let at = DVec2::new(l.a, l.b) * (3.0 - l.c);
            pts.push(CapturePoint { original: at, tangent: DVec2::new(l.b, -l.a), corrected: at, corrected_tangent: DVec2::new(l.b, -l.a) });
            let tests = CaptureTests::new(&lines, dot_min, 3.0);
            let want: Vec<Option<usize>> = pts.iter().map(|p| tests.first_line_scalar(p)).collect();
            let got: Vec<Option<usize>> = pts.iter().map(|p| tests.first_line(p)).collect();
            assert_eq!(got, want, "{n} lines");
            let taken = want.iter().filter(|k| k.is_some()).count();
            assert!(taken > 1000 && taken < 3900, "{taken} of {} points taken: the limits are not tested", pts.len());
            assert!(n == 1 || want.iter().any(|k| *k == Some(n - 1)), "the last line takes no point");
        }
    }
}
