//! Stage 3 of Alg. 1, the iterative optimisation (§2.3, Alg. 5): alternate the minimisation of E
//! (Alg. 7, [`crate::solver`]) and a one-slice Hough call (Alg. 4, [`crate::hough`]) with the new
//! model while the number of line points grows. A pure function over a [`HoughVoter`].

use std::time::Instant;

use crate::edges::Edges;
use crate::error::Result;
use crate::estimate::{EstimateReport, Timings};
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
    let mut best_points = num_points;
    let mut next_points = num_points;
    let mut fails = 0;
    let mut rounds = 0;
    while (next_points as f64 > num_points as f64 * (1.0 + s.growth_tolerance) || fails < s.max_fails) && rounds < s.max_rounds {
        rounds += 1;
        let m: Minimisation = minimise(&previous_model, &flat(&lines), width, height, s.centre, s);
        report.newton_iterations += m.iterations;
        previous_model = m.model;
        let t = Instant::now();
        let refinement = HoughCall { initial: previous_model, kind: params.model, slices: &[0.0], params: &params.hough, width, height };
        let found: Vec<Vec<LinePoints>> = sets.iter().map(|e| hough::hough(&e.points, &refinement, voter).map(|r| r.lines)).collect::<Result<_>>()?;
        timings.refinement_hough += t.elapsed();
        let local = count(&found);
        report.round_points.push(local);
        if local > next_points {
            if local > best_points {
                best_lines = found.clone();
                best_points = local;
                best_model = previous_model;
                final_error = m.energy;
            }
        } else {
            fails += 1;
        }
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
    }
}
