//! Line selection in one distortion slice (Alg. 4's "the n lines with the highest score") and the
//! slice's reliability v_i (eq. 4). The paper does not say how the n best lines are chosen; we take
//! local maxima by decreasing score and skip the echoes of a line already taken (its
//! "butterfly", the cells its own points voted into).

use glam::DVec2;

use super::grid::{HoughGrid, Peak, VotePoint, DISTANCE_WINDOW, VOTE_SCALE};
#[cfg(target_arch = "x86_64")]
use crate::cpu::has_avx2_fma;
use crate::lines::LineEquation;
use crate::params::HoughParams;

/// A line chosen in one slice.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SelectedLine {
    /// Angle cell.
    pub angle: u32,
    /// Distance cell.
    pub distance: u32,
    /// Score s_j (eq. 4), in votes.
    pub score: f64,
}

impl SelectedLine {
    /// The line's equation in the slice's corrected image coordinates.
    pub fn equation(&self, grid: &HoughGrid, centre: DVec2) -> LineEquation {
        let theta = f64::from(self.angle) * grid.angle_step;
        let (s, c) = theta.sin_cos();
        let rho = (f64::from(self.distance) - f64::from(grid.centre_cell)) * grid.resolution;
        LineEquation { a: c, b: s, c: -rho - c * centre.x - s * centre.y }
    }
}

/// The points of one slice in increasing angle cell (as [`super::hough_votes`] passes them, or
/// sorted here), with the first point of every angle cell, so that the voters of a window of
/// angles are one or two runs of consecutive points.
struct AngleRuns<'a> {
    points: std::borrow::Cow<'a, [VotePoint]>,
    /// `start[a]..start[a + 1]`: the points of angle cell `a`.
    start: Vec<u32>,
}

impl<'a> AngleRuns<'a> {
    /// `points` by angle cell; points whose angle lies outside the `angle_cells` are left out
    /// (they vote for no cell).
    fn new(points: &'a [VotePoint], angle_cells: u32) -> Self {
        let sorted = points.windows(2).all(|w| w[0].angle <= w[1].angle) && points.iter().all(|p| p.angle < angle_cells);
        let points: std::borrow::Cow<'a, [VotePoint]> = if sorted {
            std::borrow::Cow::Borrowed(points)
        } else {
            std::borrow::Cow::Owned(super::sort_by_angle(&[points.iter().filter(|p| p.angle < angle_cells).copied().collect()], angle_cells))
        };
        let mut start = vec![0u32; angle_cells as usize + 1];
        for p in points.iter() {
            start[p.angle as usize + 1] += 1;
        }
        for i in 0..angle_cells as usize {
            start[i + 1] += start[i];
        }
        AngleRuns { points, start }
    }

    /// The points of angle cells `first..=last` (first <= last < the number of cells).
    fn cells(&self, first: u32, last: u32) -> &[VotePoint] {
        &self.points[self.start[first as usize] as usize..self.start[last as usize + 1] as usize]
    }
}

/// The region of Hough space a selected line's own points vote into (its "butterfly"): the
/// segment's end points, so that at any angle the interval of distances between their
/// projections, widened by a margin, holds the line's votes.
struct Butterfly {
    angle: u32,
    theta: f64,
    /// (cos θ, sin θ) of the line's own angle θ = `theta`.
    normal: DVec2,
    end1: DVec2,
    end2: DVec2,
}

impl Butterfly {
    /// Whether a candidate at distance `rho` (in the butterfly line's frame: negated past the
    /// seam) and `delta` angle cells from the line lies within `margin` of the projections of the
    /// segment on the candidate's normal, at θ = `theta + delta·Δθ` — the interval of distances
    /// the line's own points voted into.
    ///
    /// `turn` holds (cos, sin) of `delta·Δθ`: the normal is first found by the angle-addition
    /// formula from the line's own (cos, sin), within 1e-14 of the library's cos and sin of θ (a
    /// few units in the last place of each of the six values; the test below bounds it), and the
    /// projections from it. Wherever `rho` lies farther than [`Self::TOLERANCE`] (relative to the
    /// magnitudes involved) from either end of the interval, that decides; nearer, and wherever a
    /// value is not finite, the library's cos and sin of θ do, as the definition says. So the
    /// answer is always the definition's, at a fraction of a sine and a cosine per test.
    #[inline]
    fn covers(&self, rho: f64, delta: i64, turn: DVec2, angle_step: f64, margin: f64) -> bool {
        let n = DVec2::new(self.normal.x * turn.x - self.normal.y * turn.y, self.normal.y * turn.x + self.normal.x * turn.y);
        let (e1, e2) = (self.end1.dot(n), self.end2.dot(n));
        let (lo, hi) = (e1.min(e2) - margin, e1.max(e2) + margin);
        let scale = 1.0 + self.end1.abs().element_sum() + self.end2.abs().element_sum() + margin.abs() + rho.abs();
        let tolerance = Self::TOLERANCE * scale;
        if (rho - lo).abs() > tolerance && (rho - hi).abs() > tolerance {
            return rho >= lo && rho <= hi;
        }
        self.covers_by_definition(rho, delta, angle_step, margin)
    }

    /// [`Self::covers`] with the library's cos and sin of θ.
    #[inline]
    fn covers_by_definition(&self, rho: f64, delta: i64, angle_step: f64, margin: f64) -> bool {
        let theta = self.theta + delta as f64 * angle_step;
        let n = DVec2::new(theta.cos(), theta.sin());
        let (e1, e2) = (self.end1.dot(n), self.end2.dot(n));
        rho >= e1.min(e2) - margin && rho <= e1.max(e2) + margin
    }

    /// How near the end of the interval (relative to the sum of the magnitudes of the segment's
    /// coordinates, the margin and the distance, plus one) [`Self::covers`] asks the definition:
    /// 10⁴ times its normal's bound of 1e-14, far beyond the rounding of the projections too.
    const TOLERANCE: f64 = 1e-10;
}

/// Select up to `max_lines` lines of one slice from its candidates (Alg. 4's "n lines with the
/// highest score"): take candidates by decreasing score and skip those inside the butterfly of a
/// line already taken — the cells its own points voted into, at angles within the vote window
/// and distances within `max_distance + 2·Δρ` of the segment's projections — since they are
/// echoes of that line, not new lines. Returns the lines and v_i (eq. 4): the sum of the scores of
/// the lines that score at least `min_line_score`.
pub fn select_lines(grid: &HoughGrid, points: &[VotePoint], candidates: &[Peak], params: &HoughParams) -> (Vec<SelectedLine>, f64) {
    let mut order: Vec<&Peak> = candidates.iter().collect();
    order.sort_by(|a, b| b.score.cmp(&a.score).then(a.angle.cmp(&b.angle)).then(a.distance.cmp(&b.distance)));
    let runs = AngleRuns::new(points, grid.angle_cells);
    let margin = params.max_distance_px + 2.0 * grid.resolution;
    let a_cells = grid.angle_cells as i64;
    let half = a_cells / 2;
    // (cos, sin) of the angle offsets of the window (−window ..= window), for
    // `Butterfly::covers`: each found where a candidate first needs it (NaN until then), so that
    // a fine grid's wide window costs only the offsets its candidates meet.
    let mut turns = vec![DVec2::NAN; 2 * grid.window as usize + 1];
    let mut taken: Vec<(SelectedLine, Butterfly)> = Vec::new();
    let mut v = 0.0;
    for c in order {
        if taken.len() >= params.max_lines as usize {
            break;
        }
        let rho_c = (f64::from(c.distance) - f64::from(grid.centre_cell)) * grid.resolution;
        let suppressed = taken.iter().any(|(_, b)| {
            let mut delta = i64::from(c.angle) - i64::from(b.angle);
            delta = (delta + half).rem_euclid(a_cells) - half;
            if delta.unsigned_abs() > u64::from(grid.window) {
                return false;
            }
            let unwrapped = i64::from(b.angle) + delta;
            let rho = if (0..a_cells).contains(&unwrapped) { rho_c } else { -rho_c };
            match turns.get_mut((delta + i64::from(grid.window)) as usize) {
                Some(turn) => {
                    if turn.x.is_nan() {
                        let a = delta as f64 * grid.angle_step;
                        *turn = DVec2::new(a.cos(), a.sin());
                    }
                    b.covers(rho, delta, *turn, grid.angle_step, margin)
                }
                None => b.covers_by_definition(rho, delta, grid.angle_step, margin),
            }
        });
        if suppressed {
            continue;
        }
        let line = SelectedLine { angle: c.angle, distance: c.distance, score: f64::from(c.score) / f64::from(VOTE_SCALE) };
        let Some(b) = butterfly(grid, &runs, &line) else {
            continue;
        };
        if line.score >= params.min_line_score {
            v += line.score;
        }
        taken.push((line, b));
    }
    (taken.into_iter().map(|(l, _)| l).collect(), v)
}

/// What [`butterfly`] measures of a run of points: which are the line's voters (their cell
/// `round_ties_even((x·c + y·s)·inv)` in `lo..=hi`, a cell of NaN counting as 0, as a cast to an
/// integer gives it) and their position along it (`x·t.x + y·t.y` in f64).
struct Along {
    c: f32,
    s: f32,
    inv: f32,
    lo: f32,
    hi: f32,
    t: DVec2,
}

impl Along {
    /// The least and the largest position of the voters among `pts` (±∞ when there are none).
    #[inline(always)]
    fn extent(&self, pts: &[VotePoint]) -> (f64, f64) {
        let (mut smin, mut smax) = (f64::INFINITY, f64::NEG_INFINITY);
        for p in pts {
            let r = (p.x.mul_add(self.c, p.y * self.s) * self.inv).round_ties_even();
            let r = if r.is_nan() { 0.0 } else { r };
            if r >= self.lo && r <= self.hi {
                let along = f64::from(p.x) * self.t.x + f64::from(p.y) * self.t.y;
                smin = smin.min(along);
                smax = smax.max(along);
            }
        }
        (smin, smax)
    }

    /// [`Along::extent`] of the points of `pts` in groups of eight, in AVX2 vectors (the same
    /// operations lane by lane: an FMA and a product in f32, the rounding to even, the products
    /// and the sum in f64; the minimum and maximum ignore NaN as `f64::min` does), and the points
    /// left over.
    ///
    /// # Safety
    /// The CPU must have AVX2 and FMA.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn extent_avx2<'p>(&self, pts: &'p [VotePoint]) -> ((f64, f64), &'p [VotePoint]) {
        use std::arch::x86_64::*;
        let groups = pts.len() / 8;
        let (c, s, inv) = (_mm256_set1_ps(self.c), _mm256_set1_ps(self.s), _mm256_set1_ps(self.inv));
        let (lo, hi) = (_mm256_set1_ps(self.lo), _mm256_set1_ps(self.hi));
        let (tx, ty) = (_mm256_set1_pd(self.t.x), _mm256_set1_pd(self.t.y));
        let (mut vmin, mut vmax) = (_mm256_set1_pd(f64::INFINITY), _mm256_set1_pd(f64::NEG_INFINITY));
        let base = pts.as_ptr().cast::<f32>();
        for g in 0..groups {
            // SAFETY: points 8g..8g + 8 exist; a VotePoint is four 32-bit words (x, y, angle,
            // padding), two points a 256-bit load.
            let (v0, v1, v2, v3) = unsafe {
                let q = base.add(32 * g);
                (_mm256_loadu_ps(q), _mm256_loadu_ps(q.add(8)), _mm256_loadu_ps(q.add(16)), _mm256_loadu_ps(q.add(24)))
            };
            // [x0 y0 x2 y2 | x1 y1 x3 y3] and [x4 y4 x6 y6 | x5 y5 x7 y7], then the x and the y
            // of the eight points in the same lanes.
            let t0 = _mm256_shuffle_ps::<0b01_00_01_00>(v0, v1);
            let t1 = _mm256_shuffle_ps::<0b01_00_01_00>(v2, v3);
            let x = _mm256_shuffle_ps::<0b10_00_10_00>(t0, t1);
            let y = _mm256_shuffle_ps::<0b11_01_11_01>(t0, t1);
            let r = _mm256_round_ps::<{ _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC }>(_mm256_mul_ps(_mm256_fmadd_ps(x, c, _mm256_mul_ps(y, s)), inv));
            let r = _mm256_and_ps(r, _mm256_cmp_ps::<_CMP_ORD_Q>(r, r));
            let inside = _mm256_castps_si256(_mm256_and_ps(_mm256_cmp_ps::<_CMP_GE_OQ>(r, lo), _mm256_cmp_ps::<_CMP_LE_OQ>(r, hi)));
            for half in 0..2 {
                let (xh, yh, mh) = if half == 0 {
                    (_mm256_castps256_ps128(x), _mm256_castps256_ps128(y), _mm256_castsi256_si128(inside))
                } else {
                    (_mm256_extractf128_ps::<1>(x), _mm256_extractf128_ps::<1>(y), _mm256_extracti128_si256::<1>(inside))
                };
                let along = _mm256_add_pd(_mm256_mul_pd(_mm256_cvtps_pd(xh), tx), _mm256_mul_pd(_mm256_cvtps_pd(yh), ty));
                let m = _mm256_castsi256_pd(_mm256_cvtepi32_epi64(mh));
                // `min_pd(a, b)` is b where either is NaN: a NaN position leaves the extent.
                vmin = _mm256_blendv_pd(vmin, _mm256_min_pd(along, vmin), m);
                vmax = _mm256_blendv_pd(vmax, _mm256_max_pd(along, vmax), m);
            }
        }
        let (mut lmin, mut lmax) = ([0.0f64; 4], [0.0f64; 4]);
        // SAFETY: four f64 each.
        unsafe {
            _mm256_storeu_pd(lmin.as_mut_ptr(), vmin);
            _mm256_storeu_pd(lmax.as_mut_ptr(), vmax);
        }
        let smin = lmin.iter().fold(f64::INFINITY, |m, &v| m.min(v));
        let smax = lmax.iter().fold(f64::NEG_INFINITY, |m, &v| m.max(v));
        ((smin, smax), &pts[8 * groups..])
    }
}

/// The end points of the segment formed by the points that voted for `line`'s cell.
fn butterfly(grid: &HoughGrid, runs: &AngleRuns<'_>, line: &SelectedLine) -> Option<Butterfly> {
    #[cfg(target_arch = "x86_64")]
    if has_avx2_fma() {
        #[target_feature(enable = "fma,sse4.1,avx2")]
        unsafe fn fast(grid: &HoughGrid, runs: &AngleRuns<'_>, line: &SelectedLine) -> Option<Butterfly> {
            butterfly_generic(grid, runs, line)
        }
        // SAFETY: as in `gather_chunk`.
        return unsafe { fast(grid, runs, line) };
    }
    butterfly_generic(grid, runs, line)
}

/// [`butterfly`]: the extent along the line of the points within the vote window of its angle
/// whose own cell at the line's angle is within [`DISTANCE_WINDOW`] of the line's (the cells
/// they voted into). The extent is a minimum and a maximum, which do not depend on the order of
/// the points, so the window's points are taken as the one or two runs of consecutive points
/// they form (split at the seam of the angles), in lanes of eight.
#[inline(always)]
fn butterfly_generic(grid: &HoughGrid, runs: &AngleRuns<'_>, line: &SelectedLine) -> Option<Butterfly> {
    let a_cells = i64::from(grid.angle_cells);
    let theta = f64::from(line.angle) * grid.angle_step;
    let n = DVec2::new(theta.cos(), theta.sin());
    let t = DVec2::new(-n.y, n.x);
    let cell = line.distance as i64 - i64::from(grid.centre_cell);
    let rho = cell as f64 * grid.resolution;
    // The point's cell at the line's angle, as `grid.rho_cells(p, line.angle)` rounded to even
    // and cast to an integer (NaN casts to 0), compared as floats: the cells are integers far
    // below 2^24, exact in f32.
    let [c, s] = grid.trig[line.angle as usize];
    let inv = 1.0 / grid.resolution as f32;
    let (lo, hi) = ((cell - i64::from(DISTANCE_WINDOW)) as f32, (cell + i64::from(DISTANCE_WINDOW)) as f32);
    // The window's angle cells as one or two runs (split at the seam); an empty run is (1, 0).
    let (first, last) = (i64::from(line.angle) - i64::from(grid.window), i64::from(line.angle) + i64::from(grid.window));
    let windows = if first < 0 {
        [(first + a_cells, a_cells - 1), (0, last)]
    } else if last >= a_cells {
        [(first, a_cells - 1), (0, last - a_cells)]
    } else {
        [(first, last), (1, 0)]
    };
    let (mut smin, mut smax) = (f64::INFINITY, f64::NEG_INFINITY);
    let along = Along { c, s, inv, lo, hi, t };
    for (a, b) in windows {
        if a > b {
            continue;
        }
        let pts = runs.cells(a as u32, b as u32);
        #[cfg(target_arch = "x86_64")]
        let pts = if has_avx2_fma() {
            // SAFETY: the CPU has AVX2 and FMA.
            let (lanes, rest) = unsafe { along.extent_avx2(pts) };
            (smin, smax) = (smin.min(lanes.0), smax.max(lanes.1));
            rest
        } else {
            pts
        };
        let (e0, e1) = along.extent(pts);
        (smin, smax) = (smin.min(e0), smax.max(e1));
    }
    if smin > smax {
        return None;
    }
    Some(Butterfly { angle: line.angle, theta, normal: n, end1: n * rho + t * smin, end2: n * rho + t * smax })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::hough::grid::grid;
    use crate::hough::{CpuVoter, HoughVoter};

    #[test]
    fn the_suppression_test_by_angle_addition_answers_as_the_definition() {
        let g = grid();
        let turns: Vec<DVec2> = (-i64::from(g.window)..=i64::from(g.window))
            .map(|d| {
                let a = d as f64 * g.angle_step;
                DVec2::new(a.cos(), a.sin())
            })
            .collect();
        // The normal by angle addition within 1e-14 of the library's, at every line angle and
        // every offset of the window (the bound `covers` relies on).
        let mut worst = 0.0f64;
        for angle in 0..g.angle_cells {
            let theta = f64::from(angle) * g.angle_step;
            let normal = DVec2::new(theta.cos(), theta.sin());
            for (k, turn) in turns.iter().enumerate() {
                let delta = k as i64 - i64::from(g.window);
                let t = theta + delta as f64 * g.angle_step;
                let fast = DVec2::new(normal.x * turn.x - normal.y * turn.y, normal.y * turn.x + normal.x * turn.y);
                worst = worst.max((fast - DVec2::new(t.cos(), t.sin())).abs().max_element());
            }
        }
        assert!(worst < 1e-14, "{worst:e}");
        // Butterflies of every size and place, candidates anywhere and exactly at the ends of the
        // definition's interval (and an ulp either side), where the normal's last bits decide.
        let mut next = crate::testing::xorshift(2718);
        let mut unit = move || (next() % 1_000_003) as f64 / 1_000_003.0;
        let (mut fallbacks, mut tests, mut covered) = (0usize, 0usize, 0usize);
        for _ in 0..4000 {
            let angle = (unit() * f64::from(g.angle_cells)) as u32 % g.angle_cells;
            let theta = f64::from(angle) * g.angle_step;
            let normal = DVec2::new(theta.cos(), theta.sin());
            let scale = [10.0, 700.0, 5000.0][(unit() * 3.0) as usize % 3];
            let b = Butterfly {
                angle,
                theta,
                normal,
                end1: DVec2::new(unit() - 0.5, unit() - 0.5) * 2.0 * scale,
                end2: DVec2::new(unit() - 0.5, unit() - 0.5) * 2.0 * scale,
            };
            let margin = 3.0 + unit();
            for _ in 0..8 {
                let delta = (unit() * f64::from(2 * g.window + 1)) as i64 - i64::from(g.window);
                let turn = turns[(delta + i64::from(g.window)) as usize];
                let t = theta + delta as f64 * g.angle_step;
                let n = DVec2::new(t.cos(), t.sin());
                let (e1, e2) = (b.end1.dot(n), b.end2.dot(n));
                let (lo, hi) = (e1.min(e2) - margin, e1.max(e2) + margin);
                let anywhere = lo + (hi - lo) * (unit() * 1.4 - 0.2);
                for rho in [anywhere, lo, hi, lo.next_down(), lo.next_up(), hi.next_down(), hi.next_up(), -anywhere] {
                    let (fast, exact) = (b.covers(rho, delta, turn, g.angle_step, margin), b.covers_by_definition(rho, delta, g.angle_step, margin));
                    assert_eq!(fast, exact, "rho {rho} delta {delta} {:?} {:?} margin {margin}", b.end1, b.end2);
                    tests += 1;
                    covered += usize::from(exact);
                    let scale = 1.0 + b.end1.abs().element_sum() + b.end2.abs().element_sum() + margin + rho.abs();
                    fallbacks += usize::from((rho - lo).abs() <= 2.0 * Butterfly::TOLERANCE * scale || (rho - hi).abs() <= 2.0 * Butterfly::TOLERANCE * scale);
                }
            }
        }
        // Both answers occur, and the ends (three in four of the candidates above sit at or
        // next to them) go to the definition.
        assert!(covered > tests / 4 && covered < tests * 3 / 4, "{covered} of {tests}");
        assert!(fallbacks >= tests / 2, "{fallbacks} of {tests}");
        // Not finite: the definition decides.
        for (end1, rho) in
            [(DVec2::new(f64::NAN, 0.0), 0.0), (DVec2::new(f64::INFINITY, 1.0), 2.0), (DVec2::new(1.0, 2.0), f64::NAN), (DVec2::new(-1e300, 1e300), 5.0)]
        {
            let b = Butterfly { angle: 0, theta: 0.0, normal: DVec2::X, end1, end2: DVec2::new(1.0, 1.0) };
            let turn = turns[(3 + g.window) as usize];
            assert_eq!(b.covers(rho, 3, turn, g.angle_step, 3.0), b.covers_by_definition(rho, 3, g.angle_step, 3.0), "{end1:?} {rho}");
        }
    }

    /// The butterfly as its definition says, point by point over every point of the slice: the
    /// extent along the line of the points within the vote window whose cell at the line's angle
    /// is within two of the line's.
    fn butterfly_by_definition(g: &HoughGrid, points: &[VotePoint], line: &SelectedLine) -> Option<(f64, f64)> {
        let theta = f64::from(line.angle) * g.angle_step;
        let n = DVec2::new(theta.cos(), theta.sin());
        let t = DVec2::new(-n.y, n.x);
        let cell = line.distance as i64 - i64::from(g.centre_cell);
        let (mut smin, mut smax) = (f64::INFINITY, f64::NEG_INFINITY);
        for p in points {
            let d = (i64::from(p.angle) - i64::from(line.angle)).rem_euclid(i64::from(g.angle_cells));
            if d.min(i64::from(g.angle_cells) - d) > i64::from(g.window) {
                continue;
            }
            // In i128: a cell cast from an infinite distance is far from every line's (the
            // vote kernels give such a point no vote).
            let rb = g.rho_cells(p, line.angle).round_ties_even() as i64;
            if (i128::from(rb) - i128::from(cell)).abs() > i128::from(DISTANCE_WINDOW) {
                continue;
            }
            let s = DVec2::new(f64::from(p.x), f64::from(p.y)).dot(t);
            smin = smin.min(s);
            smax = smax.max(s);
        }
        (smin <= smax).then_some((smin, smax))
    }

    #[test]
    fn the_butterfly_over_runs_of_points_is_its_definition() {
        let g = grid();
        let mut rnd = crate::testing::xorshift(77);
        let mut unit = move || (rnd() % 1_000_000) as f32 / 1_000_000.0;
        // Random points in any order, a line of them near every angle (the seam included), a
        // point whose position is not a number (its cell casts to 0, next to the centre cell).
        let mut pts: Vec<VotePoint> =
            (0..4000).map(|_| VotePoint { x: unit() * 160.0 - 80.0, y: unit() * 120.0 - 60.0, angle: (unit() * 1799.99) as u32, _pad: 0 }).collect();
        for a in [0u32, 3, 450, 900, 1796, 1799] {
            let th = f64::from(a) * g.angle_step;
            let (n, t) = (DVec2::new(th.cos(), th.sin()), DVec2::new(-th.sin(), th.cos()));
            pts.extend((-30i32..30).map(|i| {
                let q = n * 17.0 + t * f64::from(i);
                VotePoint { x: q.x as f32, y: q.y as f32, angle: (a + (i.unsigned_abs() % 5)) % g.angle_cells, _pad: 0 }
            }));
        }
        pts.push(VotePoint { x: f32::NAN, y: 1.0, angle: 2, _pad: 0 });
        pts.push(VotePoint { x: f32::INFINITY, y: 1.0, angle: 2, _pad: 0 });
        let runs = AngleRuns::new(&pts, g.angle_cells);
        assert!(matches!(runs.points, std::borrow::Cow::Owned(_)), "the points were not in angle order");
        let mut checked = 0;
        for a in [0u32, 1, 3, 99, 100, 101, 450, 900, 1699, 1700, 1701, 1796, 1799] {
            for d in [-19i64, -17, -16, 0, 1, 2, 15, 17, 19, 40] {
                let line = SelectedLine { angle: a, distance: (i64::from(g.centre_cell) + d) as u32, score: 0.0 };
                let want = butterfly_by_definition(&g, &pts, &line);
                let got = butterfly(&g, &runs, &line);
                assert_eq!(got.is_some(), want.is_some(), "angle {a}, distance {d}");
                if let (Some(b), Some((smin, smax))) = (got, want) {
                    let theta = f64::from(a) * g.angle_step;
                    let n = DVec2::new(theta.cos(), theta.sin());
                    let t = DVec2::new(-n.y, n.x);
                    let rho = d as f64 * g.resolution;
                    assert_eq!((b.end1, b.end2), (n * rho + t * smin, n * rho + t * smax), "angle {a}, distance {d}");
                    checked += 1;
                }
            }
        }
        assert!(checked > 60, "{checked} butterflies with points");
        // Already in angle order: the points are taken as they are.
        let mut sorted = pts.clone();
        sorted.sort_by_key(|p| p.angle);
        assert!(matches!(AngleRuns::new(&sorted, g.angle_cells).points, std::borrow::Cow::Borrowed(_)));
    }

    #[test]
    fn a_straight_line_gives_one_line_at_its_cell() {
        let g = grid();
        let params = HoughParams::default();
        // Points on the horizontal line y = 20 (relative to the centre).
        let pts: Vec<VotePoint> = (-40..=40).map(|i| VotePoint { x: i as f32 * 1.5, y: 20.0, angle: 900, _pad: 0 }).collect();
        let cand = CpuVoter::default().vote(&g, &[pts.clone()], params.min_peak_score as u32 * VOTE_SCALE).unwrap();
        let (lines, v) = select_lines(&g, &pts, &cand[0], &params);
        assert!(!lines.is_empty());
        assert_eq!(lines[0].angle, 900);
        assert_eq!(lines[0].distance, g.centre_cell + 20);
        assert!((lines[0].score - 81.0).abs() < 0.1, "{}", lines[0].score);
        // Its echoes at neighbouring angles are suppressed: one line only.
        assert_eq!(lines.len(), 1, "{lines:?}");
        assert!((v - lines[0].score).abs() < 1e-9);
    }
}
