//! Stage 3 of Alg. 1, the iterative optimisation (§2.3, Alg. 5): alternate the minimisation of E
//! (Alg. 7, [`crate::solver`]) and a one-slice Hough call (Alg. 4, [`crate::hough`]) with the new
//! model while the number of line points grows. A pure function over a [`HoughVoter`].

use std::time::Instant;

use crate::edges::Edges;
use crate::error::Result;
use crate::estimate::{EstimateReport, RoundDetail, Timings};
use crate::hough::{self, HoughCall, HoughResult, HoughVoter};
use crate::lines::LinePoints;
use crate::model::DistortionModel;
use crate::params::{CentreStrategy, EstimateParams, SolverParams};
use crate::solver::{self, Minimisation, Unknowns};

/// What Alg. 5 returns.
#[derive(Clone, Debug)]
pub struct Optimised {
    /// The model of the round with the most line points.
    pub model: DistortionModel,
    /// That round's lines, per image.
    pub lines: Vec<Vec<LinePoints>>,
    /// Rounds done (minimisation + Hough).
    pub rounds: u32,
    /// E (eq. 5) reached by the minimisation that gave `model` (the first Hough call's E when no
    /// round improved on it).
    pub energy: f64,
}

/// Alg. 5: alternate the minimisation of E (Alg. 7) and a one-slice Hough call with the new
/// model while the point count grows by more than TOL, allowing `max_fails` rounds without
/// growth; keep the model and lines of the round with the most points. With several images, E
/// and the point count are sums over them.
///
/// `first` holds the first Hough call's result for each image of `sets` (at least one); the
/// centre is optimised as `params.solver.centre` says.
pub fn iterative_optimisation(
    sets: &[&Edges],
    first: Vec<HoughResult>,
    params: &EstimateParams,
    voter: &dyn HoughVoter,
    report: &mut EstimateReport,
    timings: &mut Timings,
) -> Result<Optimised> {
    let (Some(first_set), Some(first_result)) = (sets.first(), first.first()) else {
        return Err(crate::error::Error::failed("no lines found"));
    };
    let (width, height) = (first_set.width, first_set.height);
    let s = &params.solver;
    // The one-parameter model of the best slice, k2 = 0, centre at the image centre.
    let mut previous_model = first_result.slice_model;
    let mut best_model = previous_model;
    let mut lines: Vec<Vec<LinePoints>> = first.into_iter().map(|f| f.lines).collect();
    let count = |l: &[Vec<LinePoints>]| l.iter().map(|x| solver::count_points(x)).sum::<usize>();
    let flat = |l: &[Vec<LinePoints>]| l.iter().flatten().cloned().collect::<Vec<LinePoints>>();
    let mut best_lines = lines.clone();
    let mut final_error = solver::energy(&flat(&lines), &previous_model);
    let mut num_points = count(&lines);
    // The most points any Hough call found (for the tolerance rule below).
    let mut most_points = num_points;
    let mut best_points = num_points;
    let mut next_points = num_points;
    // The count two rounds back (for the growth over two rounds below).
    let mut earlier_points = num_points;
    let mut fails = 0;
    let mut rounds = 0;
    // Whether a round's model was kept, and the first minimisation (of the first Hough call's
    // lines), for the fallback below.
    let mut kept_a_round = false;
    let mut first_minimisation: Option<Minimisation> = None;
    let grew = |now: usize, then: usize| now as f64 > then as f64 * (1.0 + s.growth_tolerance);
    // Alg. 5 goes on while the count grew by more than TOL in the last round, or fewer than
    // three rounds failed. The count of one round is noisy (a line is captured or not), so one
    // stalled round in a steady climb ended the paper's loop far from the optimum (a 2 MP
    // facade whose centre lies 99 px off the middle climbs by about 1 % a round for 20 rounds,
    // and the paper's rule stopped it at round 14 with p1 1.28 for 1.50). We also go on while
    // the count grew by more than TOL over the last two rounds. Not in the paper.
    while (grew(next_points, num_points) || (s.two_round_growth && grew(next_points, earlier_points)) || fails < s.max_fails) && rounds < s.max_rounds {
        rounds += 1;
        let energy_before = solver::energy(&flat(&lines), &previous_model);
        let m: Minimisation = minimise(&previous_model, &flat(&lines), width, height, s.centre, s);
        report.newton_iterations += m.iterations;
        previous_model = m.model;
        if first_minimisation.is_none() {
            first_minimisation = Some(m);
        }
        let t = Instant::now();
        let refinement = HoughCall { initial: previous_model, kind: params.model, slices: &[0.0], params: &params.hough, width, height };
        let found: Vec<Vec<LinePoints>> = sets.iter().map(|e| hough::hough(&e.points, &refinement, voter).map(|r| r.lines)).collect::<Result<_>>()?;
        timings.refinement_hough += t.elapsed();
        let local = count(&found);
        // Alg. 5 keeps a round only if its Hough call finds more points than any before. Once
        // the count saturates (at max_lines, or every line found), a better model finds about
        // as many, and Alg. 5 discards every later round: on chicago.png it returns the
        // one-parameter model of the first Hough call untouched. We also keep a round whose
        // count is within the growth tolerance (1 %) of the most found so far, so that the
        // later, more refined model of a saturated count wins. Not in the paper.
        let tie = local as f64 >= most_points as f64 * (1.0 - s.growth_tolerance);
        most_points = most_points.max(local);
        report.round_points.push(local);
        report.round_details.push(RoundDetail { model: m.model, energy_before, energy_after: m.energy, accepted: m.accepted, points: local });
        if (local > next_points && local > best_points) || tie {
            best_lines = found.clone();
            best_points = local;
            best_model = previous_model;
            final_error = m.energy;
            kept_a_round = true;
        }
        if local <= next_points {
            fails += 1;
        }
        earlier_points = num_points;
        num_points = next_points;
        next_points = local;
        lines = found;
    }
    // No round found more points than the first Hough call (whose count comes from another
    // selection of lines, over 31 slices): Alg. 5 returns that call's one-parameter slice model,
    // k2 = 0 and the centre at the image centre, fitted to nothing. We return the minimisation
    // of E over that call's lines instead, with those lines: the model those lines ask for. On
    // `wide1280/002.jpg` and `013.jpg` every round found 1–7 % fewer points than the first call
    // and both returned the same slice model, bit for bit. Not in the paper.
    if let (false, Some(m)) = (kept_a_round, first_minimisation) {
        if m.energy.is_finite() && m.energy < final_error {
            best_model = m.model;
            final_error = m.energy;
        }
    }
    if s.trim {
        let refined_lines = if s.subpixel_refinement && !params.edges.subpixel { at_subpixel_positions(&best_lines, sets) } else { best_lines.clone() };
        if let Some((model, lines, energy)) = trimmed_refinement(&best_model, &refined_lines, width, height, s) {
            return Ok(Optimised { model, lines, rounds, energy });
        }
    }
    Ok(Optimised { model: best_model, lines: best_lines, rounds, energy: final_error })
}

/// `lines` with every point moved from its pixel centre to the sub-pixel position of its edge
/// point ([`crate::edges::EdgePoint::offset`]), found in its image's edges (`sets[i]` for
/// `lines[i]`; the points are in raster order); a point not found stays where it is. For
/// [`crate::params::SolverParams::subpixel_refinement`].
pub fn at_subpixel_positions(lines: &[Vec<LinePoints>], sets: &[&Edges]) -> Vec<Vec<LinePoints>> {
    lines
        .iter()
        .zip(sets)
        .map(|(set, edges)| {
            set.iter()
                .map(|l| {
                    let mut l = l.clone();
                    for p in &mut l.original {
                        let (x, y) = (p.x.round(), p.y.round());
                        if !(x >= 0.0 && y >= 0.0) {
                            continue;
                        }
                        let key = (y as u32, x as u32);
                        if let Ok(i) = edges.points.binary_search_by(|e| (e.y, e.x).cmp(&key)) {
                            let o = edges.points[i].offset;
                            *p = glam::DVec2::new(x + f64::from(o[0]), y + f64::from(o[1]));
                        }
                    }
                    l
                })
                .collect()
        })
        .collect()
}

/// Passes of [`trimmed_refinement`]. Three passes were measured too: a little better on the
/// real cameras (median 2.31 px against 2.42), but the centre of a sparse rendered scene
/// (sparse-div-1024, p1 2.5) drifted by 1.4 px, its field max 2.7 → 24 px.
const TRIM_PASSES: usize = 1;
/// A point further than this many robust standard deviations from its line is trimmed.
const TRIM_POINT_SIGMAS: f64 = 3.0;
/// A line whose RMS residual is over this many times the median line's is trimmed.
const TRIM_LINE_RATIO: f64 = 3.0;
/// A trimmed line keeps at least this many points (Alg. 17's MIN_POINTS_IN_LINE), or goes.
const TRIM_MIN_POINTS: usize = 20;

/// A robust end to Alg. 5 (not in the paper): the Hough transform captures every edge point
/// within 3 px of a line, and takes for lines some curves that are not straight in the world;
/// both pull E's minimum. Each pass ([`TRIM_PASSES`]) corrects the lines with the current model, drops the points
/// further than 3 robust σ (1.4826 · the median absolute residual) from their line's
/// total-least-squares fit and the lines whose RMS residual is over three times the median
/// line's, and minimises E again over what is left (the centre as `s.centre` says). `None`
/// when too little is left or a pass fails (the model of Alg. 5 then stands).
pub fn trimmed_refinement(model: &DistortionModel, lines: &[Vec<LinePoints>], width: u32, height: u32, s: &SolverParams) -> Option<(DistortionModel, Vec<Vec<LinePoints>>, f64)> {
    let mut model = *model;
    let mut kept: Vec<Vec<LinePoints>> = lines.to_vec();
    let mut energy = f64::NAN;
    for _ in 0..TRIM_PASSES {
        let trimmed = trim_lines(&kept, &model)?;
        let flat: Vec<LinePoints> = trimmed.iter().flatten().cloned().collect();
        if flat.len() < 2 {
            return None;
        }
        let m = minimise(&model, &flat, width, height, s.centre, s);
        if !m.energy.is_finite() || !m.model.is_invertible(width, height) {
            return None;
        }
        (model, energy) = (m.model, m.energy);
        kept = trimmed;
    }
    Some((model, kept, energy))
}

/// One trimming of [`trimmed_refinement`]: `lines` corrected with `model`, their outlying points
/// and curved lines dropped; the points kept are corrected again with `model`.
fn trim_lines(lines: &[Vec<LinePoints>], model: &DistortionModel) -> Option<Vec<Vec<LinePoints>>> {
    use crate::lines::LineEquation;
    use glam::DVec2;
    // Residuals of every line, as corrected by the model.
    let fitted: Vec<Vec<(Vec<f64>, f64)>> = lines
        .iter()
        .map(|set| {
            set.iter()
                .map(|l| {
                    let pts: Vec<DVec2> = l.original.iter().map(|p| DVec2::from(model.undistort(p.x, p.y))).collect();
                    match LineEquation::fit(pts.iter().copied()) {
                        Some((eq, _)) if pts.len() >= 3 => {
                            let r: Vec<f64> = pts.iter().map(|&p| eq.eval(p)).collect();
                            let rms = (r.iter().map(|v| v * v).sum::<f64>() / r.len() as f64).sqrt();
                            (r, rms)
                        }
                        _ => (Vec::new(), f64::INFINITY),
                    }
                })
                .collect()
        })
        .collect();
    let mut abs: Vec<f64> = fitted.iter().flatten().flat_map(|(r, _)| r.iter().map(|v| v.abs())).filter(|v| v.is_finite()).collect();
    let mut rms: Vec<f64> = fitted.iter().flatten().map(|&(_, q)| q).filter(|v| v.is_finite()).collect();
    if abs.is_empty() || rms.is_empty() {
        return None;
    }
    let median = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let point_bound = TRIM_POINT_SIGMAS * 1.4826 * median(&mut abs);
    let line_bound = TRIM_LINE_RATIO * median(&mut rms);
    let out: Vec<Vec<LinePoints>> = lines
        .iter()
        .zip(&fitted)
        .map(|(set, fits)| {
            set.iter()
                .zip(fits)
                .filter(|(_, (_, q))| *q <= line_bound)
                .filter_map(|(l, (r, _))| {
                    let keep: Vec<bool> = r.iter().map(|v| v.abs() <= point_bound).collect();
                    if keep.iter().filter(|&&k| k).count() < TRIM_MIN_POINTS {
                        return None;
                    }
                    let pick = |v: &[DVec2]| -> Vec<DVec2> { v.iter().zip(&keep).filter(|(_, &k)| k).map(|(p, _)| *p).collect() };
                    let original = pick(&l.original);
                    let tangents = if l.tangents.len() == keep.len() { pick(&l.tangents) } else { Vec::new() };
                    let corrected: Vec<DVec2> = original.iter().map(|p| DVec2::from(model.undistort(p.x, p.y))).collect();
                    let equation = LineEquation::fit(corrected.iter().copied()).map(|(e, _)| e);
                    Some(LinePoints { equation, original, corrected, tangents })
                })
                .collect()
        })
        .collect();
    Some(out)
}

/// One minimisation of Alg. 5 (Alg. 7), the centre handled as `strategy` says.
pub fn minimise(model: &DistortionModel, lines: &[LinePoints], width: u32, height: u32, strategy: CentreStrategy, s: &SolverParams) -> Minimisation {
    match strategy {
        CentreStrategy::Fixed => solver::minimise(model, lines, width, height, Unknowns::Distortion, s),
        CentreStrategy::Free => solver::minimise(model, lines, width, height, Unknowns::DistortionAndCentre, s),
        CentreStrategy::Guarded => {
            let fixed = solver::minimise(model, lines, width, height, Unknowns::Distortion, s);
            let free = solver::minimise(&fixed.model, lines, width, height, Unknowns::DistortionAndCentre, s);
            authors_guard(fixed, free, width, height)
        }
    }
}

/// The authors' guard on a minimisation with the centre free (their implementation, not the
/// paper): `free` was started from `fixed`, the result with the centre fixed; the fixed-centre
/// result stands if the free centre moved more than 0.2·W or 0.2·H from it, or if the free model
/// is not one-to-one over the image. Iterations are summed either way.
pub fn authors_guard(fixed: Minimisation, free: Minimisation, width: u32, height: u32) -> Minimisation {
    let iterations = fixed.iterations + free.iterations;
    let ran_off = (free.model.cx - fixed.model.cx).abs() > 0.2 * f64::from(width) || (free.model.cy - fixed.model.cy).abs() > 0.2 * f64::from(height);
    if ran_off || !free.model.is_invertible(width, height) {
        Minimisation { iterations, ..fixed }
    } else {
        Minimisation { iterations, accepted: fixed.accepted + free.accepted, ..free }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::edges::EdgePoint;
    use glam::DVec2;

    /// Each point of the lines moves from its pixel centre by its own edge point's sub-pixel
    /// offset, found in its own image's edges; a point with no edge point stays.
    #[test]
    fn the_refinement_points_take_their_edges_subpixel_offsets() {
        let edge = |x: u32, y: u32, o: [f32; 2]| EdgePoint { offset: o, ..EdgePoint::at(x, y, 1.0, 0.0) };
        // Raster order, as canny and the cleaning leave them.
        let a = Edges { width: 20, height: 10, points: vec![edge(3, 1, [0.25, -0.5]), edge(7, 1, [0.0, 0.125]), edge(2, 4, [-0.375, 0.0])], ..Default::default() };
        let b = Edges { width: 20, height: 10, points: vec![edge(3, 1, [0.5, 0.5])], ..Default::default() };
        let line = |pts: &[(f64, f64)]| LinePoints { original: pts.iter().map(|&(x, y)| DVec2::new(x, y)).collect(), ..Default::default() };
        let lines = vec![vec![line(&[(3.0, 1.0), (7.0, 1.0), (9.0, 9.0)]), line(&[(2.0, 4.0)])], vec![line(&[(3.0, 1.0)])]];
        let moved = at_subpixel_positions(&lines, &[&a, &b]);
        assert_eq!(moved[0][0].original, vec![DVec2::new(3.25, 0.5), DVec2::new(7.0, 1.125), DVec2::new(9.0, 9.0)]);
        assert_eq!(moved[0][1].original, vec![DVec2::new(1.625, 4.0)]);
        assert_eq!(moved[1][0].original, vec![DVec2::new(3.5, 1.5)]);
    }
}
