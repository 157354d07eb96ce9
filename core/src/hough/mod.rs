//! Stage 2, the improved Hough transform (§2.2, Alg. 4, 9–19).
//!
//! The distortion parameter is the third dimension of the Hough space: for every distortion
//! slice, each edge point is corrected by that slice's one-parameter model (Alg. 10–11) and votes
//! for the lines near it whose angle is within `max_angle` of its own orientation (Alg. 12). The
//! vote of a point for a line is 1/(1 + d), d its distance to the line. Voting and the search for
//! candidate cells (local maxima) run on the GPU ([`HoughVoter`]); this module prepares the
//! points, selects the lines of each slice, computes the reliability measure v_i (eq. 4), keeps
//! the best slice and hands its lines to line capture and joining ([`crate::lines`]).
//!
//! Cells: angle cell `a` holds the lines whose normal makes the angle a·Δθ with the x axis
//! (0 ≤ a·Δθ < 180°); distance cell `d` holds ρ = (d − centre_cell)·Δρ, ρ measured from the
//! slice's distortion centre: the line is `(x − c)·(cos θ, sin θ) = ρ`.
//!
//! One concern a file: [`grid`] (the cells and the structs shared with WGSL), [`twin`] (the CPU
//! twins of the kernels), [`points`] (Alg. 9–11 on the points: their corrections and a slice's
//! vote points), [`gather`] (the fast CPU voter), [`select`] (the lines of a slice and v_i); this
//! file runs a call of Alg. 4 (the points, the voter, the best slice, then capture and
//! joining).

mod gather;
mod grid;
mod points;
mod select;
mod twin;

pub use gather::{gather_chunk, CpuVoter};
pub use grid::{split_slice, Candidate, ChunkInfo, HoughGrid, Peak, VotePoint, DISTANCE_WINDOW, VOTE_SCALE};
pub use select::{select_lines, SelectedLine};
pub use points::orientation_update;
pub use twin::{peaks_chunk, vote_chunk};

use points::{correct_point, push_vote_points, PreparedPoint};

use glam::DVec2;

use crate::cpu::Lanes;
use crate::edges::EdgePoint;
use crate::error::Result;
use crate::lines::{self, CapturePoint, LineEquation, LinePoints};
use crate::model::{DistortionModel, ModelKind};
use crate::params::HoughParams;

/// Something that votes distortion slices and returns their candidate cells: the GPU
/// (`straighten::gpu::hough::GpuHough`) or the CPU twin ([`CpuVoter`]).
pub trait HoughVoter {
    /// Vote every slice (`slices[i]` holds the points of slice i) and return the peaks of each
    /// slice (`[i]`) with `score > min_score`, sorted by (angle, distance).
    fn vote(&self, grid: &HoughGrid, slices: &[Vec<VotePoint>], min_score: u32) -> Result<Vec<Vec<Peak>>>;
}

/// The fewest points a task of the per-point maps takes (the corrections of Alg. 9–11): below
/// it, a map stays on one thread.
const POINTS_A_TASK: usize = 2048;

/// The arguments of one call of the improved Hough transform (Alg. 4).
#[derive(Clone, Copy, Debug)]
pub struct HoughCall<'a> {
    /// The model the edge points are first corrected by (Alg. 10); its centre is the centre of
    /// every slice's model.
    pub initial: DistortionModel,
    /// The model family of the slices.
    pub kind: ModelKind,
    /// The normalised distortion parameters p of the slices (eq. 12–15).
    pub slices: &'a [f64],
    /// The discretisation and thresholds.
    pub params: &'a HoughParams,
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
}

/// What a Hough call returns.
#[derive(Clone, Debug)]
pub struct HoughResult {
    /// The lines of the best slice, after capture, consistency, joining and refitting, with
    /// their points in the input image and in the corrected space.
    pub lines: Vec<LinePoints>,
    /// Normalised parameter of the best slice.
    pub best_p: f64,
    /// Model of the best slice, applied after the call's initial model.
    pub slice_model: DistortionModel,
    /// v_i of every slice (eq. 4).
    pub scores: Vec<f64>,
    /// Number of edge points offered.
    pub points: usize,
}

impl HoughResult {
    /// Total number of points on the lines.
    pub fn point_count(&self) -> usize {
        self.lines.iter().map(|l| l.len()).sum()
    }
}

/// The voting half of a Hough call (Alg. 4 up to the choice of the slice): the points, the
/// slices' models and the lines selected in every slice with their reliability v_i.
pub struct HoughVotes {
    prepared: Vec<PreparedPoint>,
    grid: HoughGrid,
    centre: DVec2,
    slices: Vec<f64>,
    slice_models: Vec<DistortionModel>,
    selections: Vec<(Vec<SelectedLine>, f64)>,
    kind: ModelKind,
}

impl HoughVotes {
    /// v_i (eq. 4) of every slice.
    pub fn scores(&self) -> Vec<f64> {
        self.selections.iter().map(|s| s.1).collect()
    }

    /// The slice with the largest v_i (the first on ties).
    pub fn best(&self) -> usize {
        best_of(&self.scores())
    }

    /// Alg. 4 after the choice of the slice: capture the points of slice `best`'s lines with its
    /// model (Alg. 13, 15), refit (Alg. 19), remove and join (Alg. 17–18).
    pub fn lines(&self, best: usize, params: &HoughParams) -> HoughResult {
        use rayon::prelude::*;
        let centre = self.centre;
        let model = self.slice_models.get(best).copied().unwrap_or_else(|| DistortionModel::identity(self.kind, centre.x, centre.y));
        let equations: Vec<LineEquation> = self.selections.get(best).map(|s| s.0.iter().map(|l| l.equation(&self.grid, centre)).collect()).unwrap_or_default();
        let capture_points: Vec<CapturePoint> = self
            .prepared
            .par_iter()
            .with_min_len(POINTS_A_TASK)
            .map(|pp| {
                let (corrected, corrected_tangent) = correct_point(&model, pp.corrected, pp.corrected_tangent);
                CapturePoint { original: pp.original, tangent: pp.tangent, corrected, corrected_tangent }
            })
            .collect();
        let mut found = lines::capture(&equations, &capture_points, params.max_distance_px, params.max_angle_deg);
        // Alg. 19, then Alg. 17–18 (which refits again).
        found.par_iter_mut().for_each(|l| l.refit());
        lines::remove_and_join(&mut found, params.max_distance_px, params.max_angle_deg);
        HoughResult {
            lines: found,
            best_p: self.slices.get(best).copied().unwrap_or(0.0),
            slice_model: model,
            scores: self.scores(),
            points: self.prepared.len(),
        }
    }
}

/// The index of the largest score, the first on ties.
pub fn best_of(scores: &[f64]) -> usize {
    let mut best = 0;
    for (i, s) in scores.iter().enumerate() {
        if *s > scores[best] {
            best = i;
        }
    }
    best
}

/// Alg. 4: one call of the improved Hough transform. The edge points are first corrected by
/// `call.initial` (Alg. 10); then each distortion slice `p` of `call.slices` corrects them again
/// with the one-parameter model of `call.kind` for `p`, centred at the initial model's centre,
/// and votes; the slice with the largest v_i gives the lines.
pub fn hough(edges: &[EdgePoint], call: &HoughCall<'_>, voter: &dyn HoughVoter) -> Result<HoughResult> {
    let votes = hough_votes(edges, call, voter)?;
    Ok(votes.lines(votes.best(), call.params))
}

/// The points of `parts`, one after the other, in increasing angle, those of one angle in their
/// order (a stable sort, as `sort_by_key` gives it), by counting: the angles are cells below
/// `cells`.
fn sort_by_angle(parts: &[Vec<VotePoint>], cells: u32) -> Vec<VotePoint> {
    let all = || parts.iter().flatten();
    if all().any(|p| p.angle >= cells) {
        let mut points: Vec<VotePoint> = all().copied().collect();
        points.sort_by_key(|p| p.angle);
        return points;
    }
    let mut next = vec![0usize; cells as usize + 1];
    for p in all() {
        next[p.angle as usize + 1] += 1;
    }
    for a in 0..cells as usize {
        next[a + 1] += next[a];
    }
    let mut out = vec![VotePoint { x: 0.0, y: 0.0, angle: 0, _pad: 0 }; parts.iter().map(Vec::len).sum()];
    for p in all() {
        let slot = &mut next[p.angle as usize];
        out[*slot] = *p;
        *slot += 1;
    }
    out
}

/// The voting half of [`hough`].
pub fn hough_votes(edges: &[EdgePoint], call: &HoughCall<'_>, voter: &dyn HoughVoter) -> Result<HoughVotes> {
    hough_votes_with_probe(edges, call, &[], voter).map(|(votes, _)| votes)
}

/// [`hough_votes`], and the reliability v_i of the slices `probe` voted with the call's own (in
/// the same voter call, so that they share its points and its threads), which are no candidates
/// for the call's best slice: for the default gate's slices far beyond the range
/// ([`crate::estimate::BEYOND_RANGE_FACTORS`]). `None` when no probe slice gives a one-to-one
/// model for the image (or `probe` is empty), where [`hough_votes`] of the probe alone would fail.
/// The call's own slices and their results are those of [`hough_votes`].
pub fn hough_votes_with_probe(edges: &[EdgePoint], call: &HoughCall<'_>, probe: &[f64], voter: &dyn HoughVoter) -> Result<(HoughVotes, Option<Vec<f64>>)> {
    let HoughCall { initial, kind, slices: own, params, width, height } = *call;
    let slices: Vec<f64> = own.iter().chain(probe).copied().collect();
    let n = own.len();
    let centre = DVec2::new(initial.cx, initial.cy);
    let r1 = initial.r_max(width, height);
    let diagonal = f64::from(width.max(1) - 1).hypot(f64::from(height.max(1) - 1));
    let grid = HoughGrid::new(params, diagonal);

    use rayon::prelude::*;
    // Alg. 10: correct positions and orientations with the initial model (on every thread, in
    // the points' order).
    let prepared: Vec<PreparedPoint> = edges
        .par_iter()
        .with_min_len(POINTS_A_TASK)
        .map(|e| {
            let p = e.position();
            let t = DVec2::new(f64::from(e.tx), f64::from(e.ty));
            let (corrected, mut ct) = correct_point(&initial, p, t);
            if ct.y < 0.0 {
                ct = -ct;
            }
            PreparedPoint { original: p, tangent: t, corrected, corrected_tangent: ct }
        })
        .filter(|p| p.corrected.is_finite() && p.corrected_tangent.is_finite())
        .collect();

    // Slices whose model folds the image (not one-to-one, Alg. 6) are not candidates: their
    // corrected points are meaningless. They keep v_i = 0.
    let slice_models: Vec<DistortionModel> =
        slices.iter().map(|&p| DistortionModel::one_parameter(kind, p, centre.x, centre.y, r1).within(initial.circle)).collect();
    let usable: Vec<bool> = slice_models.iter().map(|m| m.is_invertible(width, height)).collect();
    if !usable[..n].iter().any(|&u| u) {
        return Err(crate::error::Error::failed(format!(
            "no distortion slice in p = [{}, {}] gives a one-to-one {} model for this image",
            own.first().copied().unwrap_or(0.0),
            own.last().copied().unwrap_or(0.0),
            kind
        )));
    }

    // Alg. 11: each slice's points, corrected by the slice's model (in parts of the points, on
    // every thread, put together by the sort below).
    let slice_points = |m: &DistortionModel| -> Vec<Vec<VotePoint>> {
        prepared
            .par_chunks(POINTS_A_TASK)
            .map(|chunk| {
                let mut part = Vec::with_capacity(chunk.len());
                push_vote_points(m, &grid, centre, chunk, Lanes::widest(), &mut part);
                part
            })
            .collect()
    };
    // Sorted by angle: neighbouring points vote into neighbouring columns (cache locality on
    // CPUs, fewer conflicting atomics on GPUs). The integer sums do not depend on the order.
    let all_points: Vec<Vec<VotePoint>> = slice_models
        .par_iter()
        .zip(usable.par_iter())
        .map(|(m, &ok)| {
            if !ok {
                return Vec::new();
            }
            sort_by_angle(&slice_points(m), grid.angle_cells)
        })
        .collect();

    let min_score = (params.min_peak_score * f64::from(VOTE_SCALE)).floor().max(0.0) as u32;
    let candidates = if prepared.is_empty() { vec![Vec::new(); slices.len()] } else { voter.vote(&grid, &all_points, min_score)? };
    let mut selections: Vec<(Vec<SelectedLine>, f64)> =
        candidates.par_iter().zip(all_points.par_iter()).map(|(c, pts)| select_lines(&grid, pts, c, params)).collect();
    let probe_scores = usable[n..].iter().any(|&u| u).then(|| selections[n..].iter().map(|s| s.1).collect());
    selections.truncate(n);
    let mut slice_models = slice_models;
    slice_models.truncate(n);
    Ok((HoughVotes { prepared, grid, centre, slices: own.to_vec(), slice_models, selections, kind }, probe_scores))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::edges::EdgePoint;

    /// Edge points along a grid of straight lines bent by a division model's correction with
    /// p = −1.5 (a barrel, which the slices p > 0 straighten), on 400×300.
    fn bent_grid() -> (Vec<EdgePoint>, DistortionModel) {
        let (w, h) = (400u32, 300u32);
        let truth = DistortionModel::one_parameter(ModelKind::Division, -1.5, 200.0, 150.0, DistortionModel::identity(ModelKind::Division, 200.0, 150.0).r_max(w, h));
        let mut edges = Vec::new();
        let mut add = |a: DVec2, b: DVec2| {
            for i in 0..=400 {
                let u = a + (b - a) * (f64::from(i) / 400.0);
                let (x, y) = truth.undistort(u.x, u.y);
                let (x2, y2) = truth.undistort(u.x + (b - a).x * 1e-3, u.y + (b - a).y * 1e-3);
                let t = DVec2::new(x2 - x, y2 - y).normalize();
                if x >= 0.0 && y >= 0.0 && x < f64::from(w) && y < f64::from(h) {
                    edges.push(EdgePoint::at(x.round() as u32, y.round() as u32, t.x as f32, t.y as f32));
                }
            }
        };
        for k in 0..7 {
            let v = 40.0 + 50.0 * f64::from(k);
            add(DVec2::new(v, -60.0), DVec2::new(v, 360.0));
            add(DVec2::new(-60.0, 25.0 + 40.0 * f64::from(k)), DVec2::new(460.0, 25.0 + 40.0 * f64::from(k)));
        }
        (edges, DistortionModel::identity(ModelKind::Division, 200.0, 150.0))
    }

    #[test]
    fn slices_voted_as_a_probe_are_those_voted_alone() {
        let (edges, identity) = bent_grid();
        let params = HoughParams::default();
        let call = |slices: &'static [f64]| HoughCall { initial: identity, kind: ModelKind::Division, slices, params: &params, width: 400, height: 300 };
        let (own, probe): (&[f64], &[f64]) = (&[0.0, 0.5, 1.0, 1.5, 2.0], &[9.0, 18.0, 30.0]);
        let voter = CpuVoter::default();
        let (with, probe_scores) = hough_votes_with_probe(&edges, &call(own), probe, &voter).unwrap();
        let alone = hough_votes(&edges, &call(own), &voter).unwrap();
        assert_eq!(with.scores(), alone.scores());
        assert_eq!(with.best(), alone.best());
        assert!(with.scores()[with.best()] > 0.0);
        let (a, b) = (with.lines(with.best(), &params), alone.lines(alone.best(), &params));
        assert_eq!((a.best_p, a.slice_model, a.point_count(), a.lines.len()), (b.best_p, b.slice_model, b.point_count(), b.lines.len()));
        let probe_alone = hough_votes(&edges, &call(probe), &voter).unwrap().scores();
        assert_eq!(probe_scores, Some(probe_alone));
        // No probe, or none of it one-to-one for the image: no scores.
        assert_eq!(hough_votes_with_probe(&edges, &call(own), &[], &voter).unwrap().1, None);
        assert!(hough_votes(&edges, &call(&[-0.9]), &voter).is_err(), "p = -0.9 is one-to-one");
        assert_eq!(hough_votes_with_probe(&edges, &call(own), &[-0.9], &voter).unwrap().1, None);
        // The call's own slices must have one that is one-to-one, whatever the probe.
        let err = hough_votes_with_probe(&edges, &call(&[-0.9]), &[0.0], &voter).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(err.contains("no distortion slice in p = [-0.9, -0.9]"), "{err}");
    }

    #[test]
    fn sorting_by_angle_is_the_stable_sort() {
        let mut rnd = crate::testing::xorshift(2024);
        for (n, cells) in [(0usize, 1800u32), (1, 1800), (5000, 1800), (3000, 7), (200, 1)] {
            // Many points share an angle; their x tells them apart, so the order within one is checked.
            let pts: Vec<VotePoint> = (0..n).map(|i| VotePoint { x: i as f32, y: 0.0, angle: (rnd() % u64::from(cells)) as u32, _pad: 0 }).collect();
            let mut want = pts.clone();
            want.sort_by_key(|p| p.angle);
            // Whole, and cut into parts of uneven sizes (an empty one too) taken one after the other.
            assert_eq!(sort_by_angle(std::slice::from_ref(&pts), cells), want, "{n} points, {cells} cells");
            let cuts = [0, n / 7, n / 7, n / 2, n];
            let parts: Vec<Vec<VotePoint>> = cuts.windows(2).map(|w| pts[w[0]..w[1]].to_vec()).collect();
            assert_eq!(sort_by_angle(&parts, cells), want, "{n} points in parts, {cells} cells");
        }
        // An angle outside the cells: the comparison sort, the same order.
        let parts = vec![vec![VotePoint { x: 0.0, y: 0.0, angle: 9, _pad: 0 }], vec![VotePoint { x: 1.0, y: 0.0, angle: 2, _pad: 0 }]];
        assert_eq!(sort_by_angle(&parts, 5).iter().map(|p| p.angle).collect::<Vec<_>>(), [2, 9]);
    }
}
