//! Line selection in one distortion slice (Alg. 4's "the n lines with the highest score") and the
//! slice's reliability v_i (eq. 4). The paper does not say how the n best lines are chosen; we take
//! local maxima by decreasing score and skip the echoes of a line already taken (its
//! "butterfly", the cells its own points voted into).

use glam::DVec2;

use super::gather::has_fma;
use super::grid::{HoughGrid, Peak, VotePoint, DISTANCE_WINDOW, VOTE_SCALE};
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

/// The points of one slice bucketed by angle cell, to find the voters of a cell quickly.
struct AngleBuckets {
    order: Vec<u32>,
    start: Vec<u32>,
}

impl AngleBuckets {
    fn new(points: &[VotePoint], angle_cells: u32) -> Self {
        let mut start = vec![0u32; angle_cells as usize + 1];
        for p in points {
            start[p.angle as usize + 1] += 1;
        }
        for i in 0..angle_cells as usize {
            start[i + 1] += start[i];
        }
        let mut fill = start.clone();
        let mut order = vec![0u32; points.len()];
        for (i, p) in points.iter().enumerate() {
            order[fill[p.angle as usize] as usize] = i as u32;
            fill[p.angle as usize] += 1;
        }
        AngleBuckets { order, start }
    }

    fn cell(&self, a: u32) -> &[u32] {
        &self.order[self.start[a as usize] as usize..self.start[a as usize + 1] as usize]
    }
}

/// The region of Hough space a selected line's own points vote into (its "butterfly"): the
/// segment's end points, so that at any angle the interval of distances between their
/// projections, widened by a margin, holds the line's votes.
struct Butterfly {
    angle: u32,
    theta: f64,
    end1: DVec2,
    end2: DVec2,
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
    let buckets = AngleBuckets::new(points, grid.angle_cells);
    let margin = params.max_distance_px + 2.0 * grid.resolution;
    let a_cells = grid.angle_cells as i64;
    let half = a_cells / 2;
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
            let theta = b.theta + delta as f64 * grid.angle_step;
            let n = DVec2::new(theta.cos(), theta.sin());
            let (e1, e2) = (b.end1.dot(n), b.end2.dot(n));
            rho >= e1.min(e2) - margin && rho <= e1.max(e2) + margin
        });
        if suppressed {
            continue;
        }
        let line = SelectedLine { angle: c.angle, distance: c.distance, score: f64::from(c.score) / f64::from(VOTE_SCALE) };
        let Some(b) = butterfly(grid, points, &buckets, &line) else {
            continue;
        };
        if line.score >= params.min_line_score {
            v += line.score;
        }
        taken.push((line, b));
    }
    (taken.into_iter().map(|(l, _)| l).collect(), v)
}

/// The end points of the segment formed by the points that voted for `line`'s cell.
fn butterfly(grid: &HoughGrid, points: &[VotePoint], buckets: &AngleBuckets, line: &SelectedLine) -> Option<Butterfly> {
    #[cfg(target_arch = "x86_64")]
    if has_fma() {
        #[target_feature(enable = "fma,sse4.1,avx2")]
        unsafe fn fast(grid: &HoughGrid, points: &[VotePoint], buckets: &AngleBuckets, line: &SelectedLine) -> Option<Butterfly> {
            butterfly_generic(grid, points, buckets, line)
        }
        // SAFETY: as in `gather_chunk`.
        return unsafe { fast(grid, points, buckets, line) };
    }
    butterfly_generic(grid, points, buckets, line)
}

#[inline(always)]
fn butterfly_generic(grid: &HoughGrid, points: &[VotePoint], buckets: &AngleBuckets, line: &SelectedLine) -> Option<Butterfly> {
    let a_cells = grid.angle_cells;
    let theta = f64::from(line.angle) * grid.angle_step;
    let n = DVec2::new(theta.cos(), theta.sin());
    let t = DVec2::new(-n.y, n.x);
    let cell = line.distance as i64 - i64::from(grid.centre_cell);
    let rho = cell as f64 * grid.resolution;
    let (mut smin, mut smax) = (f64::INFINITY, f64::NEG_INFINITY);
    for k in 0..=2 * grid.window {
        let a = (line.angle + a_cells - grid.window + k) % a_cells;
        for &i in buckets.cell(a) {
            let p = &points[i as usize];
            let rb = grid.rho_cells(p, line.angle).round_ties_even() as i64;
            if (rb - cell).abs() > i64::from(DISTANCE_WINDOW) {
                continue;
            }
            let s = DVec2::new(f64::from(p.x), f64::from(p.y)).dot(t);
            smin = smin.min(s);
            smax = smax.max(s);
        }
    }
    if smin > smax {
        return None;
    }
    Some(Butterfly { angle: line.angle, theta, end1: n * rho + t * smin, end2: n * rho + t * smax })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::hough::grid::grid;
    use crate::hough::{CpuVoter, HoughVoter};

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
