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
        }
        if local <= next_points {
            fails += 1;
        }
        earlier_points = num_points;
        num_points = next_points;
        next_points = local;
        lines = found;
    }
    Ok(Optimised { model: best_model, lines: best_lines, rounds, energy: final_error })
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
