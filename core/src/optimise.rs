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

/// A point further than this many robust standard deviations from its line is trimmed.
const TRIM_POINT_SIGMAS: f64 = 3.0;
/// A line whose RMS residual is over this many times the median line's is trimmed.
const TRIM_LINE_RATIO: f64 = 3.0;
/// A trimmed line keeps at least this many points (Alg. 17's MIN_POINTS_IN_LINE), or goes.
const TRIM_MIN_POINTS: usize = 20;

/// A robust end to Alg. 5 (not in the paper): the Hough transform captures every edge point
/// within 3 px of a line (clutter, the other side of a rod, a crossing edge), and takes for
/// lines some curves that are not straight in the world; both pull E's minimum. Each of the
/// `s.trim_passes` passes trims the lines Alg. 5 captured (`lines`, always those: a point trimmed
/// by a poor model comes back once the model has improved) with the current model
/// ([`trim_lines`]: points further than 3 robust σ from their line, in image pixels, and lines
/// whose RMS residual is over three times the median line's) and minimises E again over what is
/// left (the centre as `s.centre` says), from the current model. `None` when too little is left
/// or a pass fails (the model of Alg. 5 then stands).
pub fn trimmed_refinement(
    model: &DistortionModel,
    lines: &[Vec<LinePoints>],
    width: u32,
    height: u32,
    s: &SolverParams,
) -> Option<(DistortionModel, Vec<Vec<LinePoints>>, f64)> {
    let mut model = *model;
    let mut kept: Vec<Vec<LinePoints>> = Vec::new();
    let mut energy = f64::NAN;
    for _ in 0..s.trim_passes.max(1) {
        let trimmed = trim_lines(lines, &model)?;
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
///
/// A point's residual (its distance from its line's total-least-squares fit, in corrected
/// coordinates) is divided by the model's local stretch across the line, |Jᵀn| (J the Jacobian
/// of the undistortion at the point, n the line's normal): the distance in image pixels the
/// point would have to move to lie on the line. Edge noise is a matter of image pixels; in
/// corrected coordinates a strong barrel model magnifies the residuals towards the corners, where
/// one bound for all would trim the points that determine the distortion best.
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
                            let normal = DVec2::new(eq.a, eq.b);
                            let in_pixels = l.original.iter().zip(&r).map(|(p, &v)| v / stretch_across(model, *p, normal)).collect();
                            (in_pixels, rms)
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

/// |Jᵀn|: how far a point of the corrected line moves along `normal` per pixel the image point
/// `p` moves (at most, over directions), J the undistortion's Jacobian at `p` by central
/// differences of half a pixel. 1 where the model is degenerate there, so the residual stands.
fn stretch_across(model: &DistortionModel, p: glam::DVec2, normal: glam::DVec2) -> f64 {
    use glam::DVec2;
    const H: f64 = 0.5;
    let u = |x: f64, y: f64| DVec2::from(model.undistort(x, y));
    let jx = (u(p.x + H, p.y) - u(p.x - H, p.y)) / (2.0 * H);
    let jy = (u(p.x, p.y + H) - u(p.x, p.y - H)) / (2.0 * H);
    let g = DVec2::new(normal.dot(jx), normal.dot(jy)).length();
    if g.is_finite() && g > 1e-9 {
        g
    } else {
        1.0
    }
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
    use crate::model::ModelKind;
    use crate::params::CentreStrategy;
    use glam::DVec2;

    /// Each point of the lines moves from its pixel centre by its own edge point's sub-pixel
    /// offset, found in its own image's edges; a point with no edge point stays.
    #[test]
    fn the_refinement_points_take_their_edges_subpixel_offsets() {
        let edge = |x: u32, y: u32, o: [f32; 2]| EdgePoint { offset: o, ..EdgePoint::at(x, y, 1.0, 0.0) };
        // Raster order, as canny and the cleaning leave them.
        let a =
            Edges { width: 20, height: 10, points: vec![edge(3, 1, [0.25, -0.5]), edge(7, 1, [0.0, 0.125]), edge(2, 4, [-0.375, 0.0])], ..Default::default() };
        let b = Edges { width: 20, height: 10, points: vec![edge(3, 1, [0.5, 0.5])], ..Default::default() };
        let line = |pts: &[(f64, f64)]| LinePoints { original: pts.iter().map(|&(x, y)| DVec2::new(x, y)).collect(), ..Default::default() };
        let lines = vec![vec![line(&[(3.0, 1.0), (7.0, 1.0), (9.0, 9.0)]), line(&[(2.0, 4.0)])], vec![line(&[(3.0, 1.0)])]];
        let moved = at_subpixel_positions(&lines, &[&a, &b]);
        assert_eq!(moved[0][0].original, vec![DVec2::new(3.25, 0.5), DVec2::new(7.0, 1.125), DVec2::new(9.0, 9.0)]);
        assert_eq!(moved[0][1].original, vec![DVec2::new(1.625, 4.0)]);
        assert_eq!(moved[1][0].original, vec![DVec2::new(3.5, 1.5)]);
    }

    /// |Jᵀn| against the closed forms: across a radius the stretch is dr̂/dr, along it
    /// (across a line through the centre) L(r); 1 for the identity.
    #[test]
    fn the_stretch_across_a_line_is_the_models_radial_and_tangential_scale() {
        let m = DistortionModel { k1: -1.2e-6, k2: 3e-13, ..DistortionModel::identity(ModelKind::Division, 500.0, 400.0) };
        for r in [50.0, 300.0, 560.0] {
            let p = DVec2::new(500.0 + r, 400.0);
            let radial = stretch_across(&m, p, DVec2::X);
            let tangential = stretch_across(&m, p, DVec2::Y);
            assert!((radial / m.radial_derivative(r) - 1.0).abs() < 1e-5, "r {r}: {radial} vs {}", m.radial_derivative(r));
            assert!((tangential / m.factor(r * r) - 1.0).abs() < 1e-5, "r {r}: {tangential} vs {}", m.factor(r * r));
            assert!(radial > 1.2 && tangential > 1.0 || r < 100.0);
        }
        let id = DistortionModel::identity(ModelKind::Division, 500.0, 400.0);
        assert!((stretch_across(&id, DVec2::new(900.0, 10.0), DVec2::new(0.6, 0.8)) - 1.0).abs() < 1e-12);
    }

    /// Straight world lines seen through a barrel, edge noise of ±0.1 px, and a start at the
    /// identity: the first trimming, by the residuals the poor model leaves, drops points; every
    /// later pass trims the captured lines again with the better model, and they come back.
    /// (Trimming what the pass before kept could only lose more.)
    #[test]
    fn points_trimmed_by_a_poor_model_come_back_in_the_next_pass() {
        let (w, h) = (1000u32, 800u32);
        let truth = DistortionModel { k1: -8e-7, ..DistortionModel::identity(ModelKind::Division, 500.0, 400.0) };
        let mut seed = crate::testing::xorshift(0x9e37_79b9_7f4a_7c15);
        let mut noise = || ((seed() >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 0.2;
        let r_max = truth.r_max(w, h);
        let mut lines = Vec::new();
        for k in 0..12 {
            // Horizontal and vertical world lines, seen inside the frame.
            let offset = -330.0 + 60.0 * f64::from(k);
            let mut original = Vec::new();
            for t in -500..=500 {
                let u = if k % 2 == 0 {
                    DVec2::new(500.0 + 1.3 * f64::from(t), 400.0 + offset)
                } else {
                    DVec2::new(500.0 + offset * 1.2, 400.0 + 1.3 * f64::from(t))
                };
                let ru = (u - DVec2::new(500.0, 400.0)).length();
                let Some(rd) = truth.inverse_radial(ru, ru.min(r_max), 0.0, r_max) else { continue };
                let d = DVec2::new(500.0, 400.0) + (u - DVec2::new(500.0, 400.0)) * (rd / ru.max(1e-12));
                if d.x >= 0.0 && d.y >= 0.0 && d.x <= f64::from(w - 1) && d.y <= f64::from(h - 1) {
                    original.push(d + DVec2::new(noise(), noise()));
                }
            }
            assert!(original.len() > 300);
            lines.push(LinePoints { original, ..Default::default() });
        }
        let total: usize = lines.iter().map(|l| l.original.len()).sum();
        let start = DistortionModel { k1: 0.0, ..truth };
        let run = |passes: u32| {
            let s = SolverParams { centre: CentreStrategy::Fixed, trim_passes: passes, ..SolverParams::default() };
            trimmed_refinement(&start, &[lines.clone()], w, h, &s).expect("the refinement runs")
        };
        let kept = |l: &[Vec<LinePoints>]| l.iter().flatten().map(|l| l.original.len()).sum::<usize>();
        let (one, one_lines, _) = run(1);
        let (three, three_lines, _) = run(3);
        // The trimming by the identity drops the points of the most bent stretches (83 here);
        // once the model is right, the noise is uniform within ±0.1 px and every point is kept.
        assert!(kept(&one_lines) + 50 < total, "one pass kept {} of {total}", kept(&one_lines));
        assert_eq!(kept(&three_lines), total);
        for m in [one, three] {
            assert!((m.k1 / truth.k1 - 1.0).abs() < 0.01, "k1 {} for {}", m.k1, truth.k1);
        }
    }
}
