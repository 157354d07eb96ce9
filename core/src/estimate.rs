//! Stages 2 and 3 of Alg. 1 from cleaned edges, and what an estimate returns: the first Hough
//! call over every distortion slice (Alg. 4), then the iterative optimisation (Alg. 5, in
//! [`crate::optimise`]). Pure functions over a [`HoughVoter`]: no device here.

use std::time::{Duration, Instant};

use glam::DVec2;
use serde::{Deserialize, Serialize};

use crate::edges::{EdgePoint, Edges};
use crate::error::{Error, Result};
use crate::gate;
use crate::hough::{self, HoughCall, HoughResult, HoughVoter};
use crate::lines::LinePoints;
use crate::model::{image_centre, DistortionModel};
use crate::optimise;
use crate::params::{CentreStrategy, EstimateParams};
use crate::solver::{self, Unknowns};
use crate::uncertainty::{self, Uncertainty};

/// Wall time of each stage of an estimate.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Timings {
    /// Gaussian and gradient on the GPU, with upload and readback.
    pub gradient: Duration,
    /// Of which GPU time of the kernels (timestamp queries, where the device has them).
    pub gradient_gpu: Option<Duration>,
    /// Thresholds, non-maximum suppression and hysteresis.
    pub canny: Duration,
    /// Edge cleaning (Alg. 3).
    pub cleaning: Duration,
    /// The first Hough call, over every distortion slice.
    pub first_hough: Duration,
    /// The iterative optimisation (Alg. 5): minimisations and one-slice Hough calls.
    pub optimisation: Duration,
    /// Of which the one-slice Hough calls.
    pub refinement_hough: Duration,
}

/// How the estimate went, for diagnostics and reports.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct EstimateReport {
    /// Edge points found by Canny.
    pub canny_points: usize,
    /// Edge points left after cleaning.
    pub edge_points: usize,
    /// Normalised parameter of the best slice of the first Hough call.
    pub first_p: f64,
    /// v_i (eq. 4) of every slice of the first call.
    pub slice_scores: Vec<f64>,
    /// Lines and points after the first Hough call.
    pub first_lines: usize,
    /// Points after the first Hough call.
    pub first_points: usize,
    /// Rounds of Alg. 5 (minimisation + Hough).
    pub rounds: u32,
    /// Point count after each round.
    pub round_points: Vec<usize>,
    /// Whether the pincushion search voted the slices below p = 0 (`report.slice_scores` are
    /// then those slices' when one of them won).
    pub pincushion_searched: bool,
    /// The line evidence far beyond the searched range, when the default gate voted it
    /// ([`BeyondRange`]).
    pub beyond_range: Option<BeyondRange>,
    /// Alg. 5 run from the top of the range as well, when the first call's v_i is as high there
    /// as at its best slice ([`TopStart`]).
    pub top_start: Option<TopStart>,
    /// The model from the best slice was refused for its shape and Alg. 5's run from another
    /// start (the top of the range) was kept ([`RefusedStart`]).
    pub refused_start: Option<RefusedStart>,
    /// The centre held at Alg. 5's start because the optimised one was not significantly
    /// elsewhere ([`CentreFallback`]); `None` when the optimised centre was kept.
    pub centre_fallback: Option<CentreFallback>,
    /// The thin frame or band around the picture whose rim's edge points were dropped
    /// ([`crate::frame`]), when every image has the same one; `None` otherwise (none found, a
    /// circular fisheye's circle, which the model states, or frames that differ between the
    /// images of a joint estimate).
    pub frame: Option<crate::frame::FrameReport>,
    /// Each round of Alg. 5 in detail.
    pub round_details: Vec<RoundDetail>,
    /// Newton iterations over all minimisations.
    pub newton_iterations: u32,
    /// Stage timings.
    pub timings: Timings,
}

/// The line evidence of the first Hough call's slices far beyond its range (not in the paper;
/// issue 17), which the default gate tests ([`crate::gate`]): the paper searches p in
/// [`HoughParams::p_min`](crate::params::HoughParams::p_min)–`p_max`, and Alg. 5 refines from the
/// best slice there; a lens whose lines straighten only far past `p_max` (a fisheye of 180° or
/// more: its image circle's rim is the horizon) leaves an estimate that corrects it a fraction.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct BeyondRange {
    /// The most reliable of the slices beyond the range ([`BEYOND_RANGE_FACTORS`] × `p_max`).
    pub p: f64,
    /// Its reliability v_i (eq. 4).
    pub score: f64,
    /// The reliability of the best slice within the range.
    pub range_score: f64,
    /// The top of the range, `p_max`.
    pub p_max: f64,
}

/// Alg. 5 from a second start (not in the paper; issue 17): when the first Hough call's v_i at the
/// top of the range is within [`FLAT_TO_TOP`] of its best slice's, far from it (at least
/// [`MIN_START_GAP`] of the range), the lines do not tell the two apart, and the best slice is the
/// line selection's noise on a plateau. Alg. 5 refines towards the nearest minimum of E from where
/// it starts, so it runs from both, and the model that makes the lines of both runs together the
/// straighter (the lower E of eq. 5 on their union) is kept.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct TopStart {
    /// The top slice, the second start.
    pub p: f64,
    /// E over the union of both runs' lines, with the model from the best slice.
    pub energy_best_start: f64,
    /// The same with the model from the top slice.
    pub energy_top_start: f64,
    /// Whether the top slice's model was kept.
    pub taken: bool,
}

/// The second start on refusal (not in the paper; issue 17): the model Alg. 5 reached from the
/// first Hough call's best slice was refused by a test of its shape (a model no lens has: a
/// pincushion near the centre inside a strong barrel, a pincushion that pulls points in to under
/// half their radius, a pincushion circular fisheye, a centre outside the image, a non-finite
/// model), not by one of what the lines determine ([`gate::EVIDENCE_TESTS`]). Such a model is
/// where the minimisations went from that start, bending the rim to a few lines, so Alg. 5 was
/// run from the top of the range (as [`TopStart`] does; or, where that run was the second
/// start's choice and was refused, the best slice's run), and its model was kept: the gate
/// accepts it, and it straightens its own lines better than the refused model did its (a lower
/// E per point). Otherwise the first refusal stands, its reason ending with what the second
/// start gave (its E per point against the first's, or the test that refused it too). Measured
/// on the real cameras (`docs/accuracy.md`, stop 34): of the two views under 180° that the gate
/// refused for their shape, it corrects `bumblebee2_left/left07` (3.23 px ungated to 1.73 px);
/// on `fisheye640`'s other one the second run is accepted by the gate but straightens its lines
/// worse (E per point 0.283 against 0.246) and is 11 px wrong, so that refusal stands.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RefusedStart {
    /// The slice the kept run started from: the top of the range (or the best slice, where the
    /// refused model was the top's).
    pub p: f64,
    /// The test that refused the model from the best slice ([`gate`]'s `TEST_*`).
    pub test: String,
    /// That test's figure.
    pub figure: f64,
}

/// What Alg. 5 from one start ends with: the model (after the centre fallback), its lines and
/// figures.
struct Finished {
    model: DistortionModel,
    lines: Vec<Vec<LinePoints>>,
    error: f64,
    uncertainty: Option<Uncertainty>,
    report: EstimateReport,
}

/// How close to the best slice's v_i the top of the range must be for Alg. 5 to start from it as
/// well ([`TopStart`]): v_i of neighbouring slices differ by up to 10 % on real views, so within 5 %
/// the lines do not choose. Measured: the real lenses under 180° other than the fisheye webcam
/// reach at most 0.88 at the top (`wide1280`), the rendered scenes at most 0.40; the fisheye
/// webcam's lens lies at the top of the range, where 11 of its 15 views are within 5 %.
pub const FLAT_TO_TOP: f64 = 0.95;
/// The least distance from the best slice to the top, as a fraction of the range (0.5 for the
/// paper's 0–3), for the second start: nearer, both starts reach the same minimum.
pub const MIN_START_GAP: f64 = 1.0 / 6.0;

/// The slices the default gate votes beyond the range, as multiples of `p_max`: three to ten times
/// the range, where a lens the range was made for has its lines bent the other way (measured on
/// these three slices: v_i at most 0.78 of the range's best on five real lenses under 180°, at
/// most 0.76 on the rendered scenes with a barrel best, 0.78–1.06 on a fisheye webcam whose lens
/// lies at the range's top; 1.18–1.55 on seven accepted views of a > 180° circular fisheye,
/// 220–400 px from its truth; `docs/accuracy.md`).
pub const BEYOND_RANGE_FACTORS: [f64; 3] = [3.0, 6.0, 10.0];

/// The least significance ([`centre_significance`], in σ) of an optimised centre's distance from
/// its start for it to be kept as it is: nearer, the lines do not tell the centre from the start,
/// and the centre is held at the start where that changes the correction by less than its own σ
/// ([`CentreFallback`]). 2 σ: the start lies outside the centre's 86 % confidence ellipse (χ² of
/// two degrees of freedom). Measured on both benchmarks (`docs/accuracy.md`, stop 32).
pub const CENTRE_SIGNIFICANCE: f64 = 2.0;

/// The centre held where Alg. 5 starts it (not in the paper; issue 17): the optimised centre was
/// within [`CENTRE_SIGNIFICANCE`] σ of the start (the image centre, or the image circle's), so E
/// was minimised again over the same lines with the centre held there (p1, p2 free), and that
/// model was kept because it corrects the picture within the optimised model's field σ
/// ([`crate::uncertainty::Uncertainty::field_px`]) of it: two corrections the lines cannot tell
/// apart, of which the one with the centre the data supports. Its uncertainty is still over the
/// four unknowns: the centre is as uncertain as the lines leave it.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct CentreFallback {
    /// The optimised centre, x (pixels).
    pub cx: f64,
    /// The optimised centre, y (pixels).
    pub cy: f64,
    /// Its distance from the start in σ ([`centre_significance`]).
    pub significance: f64,
    /// The least significance kept, [`CENTRE_SIGNIFICANCE`].
    pub limit: f64,
}

/// One round of Alg. 5: the minimisation, then the one-slice Hough call with its model.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct RoundDetail {
    /// The model the minimisation reached.
    pub model: DistortionModel,
    /// E (eq. 5) on the round's lines before and after the minimisation.
    pub energy_before: f64,
    /// See `energy_before`.
    pub energy_after: f64,
    /// Newton steps accepted.
    pub accepted: u32,
    /// Points the Hough call then found.
    pub points: usize,
}

/// The result of an estimate.
#[derive(Clone, Debug)]
pub struct Estimate {
    /// The distortion model, in pixels of the input image.
    pub model: DistortionModel,
    /// Input width.
    pub width: u32,
    /// Input height.
    pub height: u32,
    /// The detected lines with their points (in the input image and corrected).
    pub lines: Vec<LinePoints>,
    /// The cleaned edge points the lines were searched in.
    pub edges: Vec<EdgePoint>,
    /// Mean squared distance from the corrected points to their lines (E of eq. 5 over the
    /// number of points) for the final model.
    pub error: f64,
    /// Standard errors of the model ([`crate::uncertainty`]); `None` when undefined, which only an
    /// estimate with the gate disabled can be.
    pub uncertainty: Option<Uncertainty>,
    /// How it went.
    pub report: EstimateReport,
}

impl EstimateReport {
    /// The slice Alg. 5's kept model was refined from, when it is not the best slice
    /// (`first_p`): the top of the range, as the second start ([`TopStart`]) or after a
    /// refusal ([`RefusedStart`]).
    pub fn start_p(&self) -> Option<f64> {
        match &self.refused_start {
            Some(r) => (r.p != self.first_p).then_some(r.p),
            None => self.top_start.filter(|t| t.taken).map(|t| t.p),
        }
    }
}

impl Estimate {
    /// Number of points on the lines.
    pub fn point_count(&self) -> usize {
        solver::count_points(&self.lines)
    }

    /// The normalised parameters (p1, p2) of the model (eq. 12–15).
    pub fn normalized(&self) -> (f64, f64) {
        self.model.normalized(self.width, self.height)
    }
}

/// Stages 2 and 3 from cleaned edges: the first Hough call over every slice, then Alg. 5.
pub fn estimate_from_edges(edges: &Edges, params: &EstimateParams, voter: &dyn HoughVoter, timings: Timings) -> Result<Estimate> {
    let mut j = estimate_joint_from_edges(&[edges], params, voter, timings)?;
    Ok(Estimate {
        model: j.model,
        width: j.width,
        height: j.height,
        lines: j.lines.pop().unwrap_or_default(),
        edges: edges.points.clone(),
        error: j.error,
        uncertainty: j.uncertainty,
        report: j.report,
    })
}

/// One model estimated from the lines of several images taken with the same lens and settings.
#[derive(Clone, Debug)]
pub struct JointEstimate {
    /// The shared model.
    pub model: DistortionModel,
    /// Width of every image.
    pub width: u32,
    /// Height of every image.
    pub height: u32,
    /// The lines of each image, kept apart.
    pub lines: Vec<Vec<LinePoints>>,
    /// Mean squared distance from the corrected points to their lines (Alg. 5), over all images.
    pub error: f64,
    /// Standard errors of the model ([`crate::uncertainty`]); `None` when undefined, which only an
    /// estimate with the gate disabled can be.
    pub uncertainty: Option<Uncertainty>,
    /// How it went (counts summed over the images).
    pub report: EstimateReport,
}

/// How many slices below p = 0 the pincushion search votes (p = −0.1 … −0.5 at the default step).
pub const PINCUSHION_SLICES: usize = 5;

/// Stages 2 and 3 for several images of one lens: in the first Hough call the reliability v_i of
/// a slice is summed over the images and the best slice is common; every image keeps its own
/// lines, and Alg. 5 minimises the sum of their energies with one model, running the one-slice
/// Hough call on every image each round.
pub fn estimate_joint_from_edges(sets: &[&Edges], params: &EstimateParams, voter: &dyn HoughVoter, mut timings: Timings) -> Result<JointEstimate> {
    let Some(first_set) = sets.first() else { return Err(Error::failed("no images")) };
    let (width, height) = (first_set.width, first_set.height);
    if let Some(other) = sets.iter().find(|e| (e.width, e.height) != (width, height)) {
        return Err(Error::param(
            "joint",
            format!("{}x{} and {}x{}", width, height, other.width, other.height),
            "the images of a joint estimate must have the same size",
        ));
    }
    let kind = params.model;
    // A circular fisheye (every image has an image circle, [`crate::frame`]): the model is
    // defined over the first image's circle (its r₁, its invertibility), and its centre starts
    // at the circle's centre, where a fisheye's optical axis meets the sensor. Otherwise the
    // image centre, as the paper.
    let circle = if sets.iter().all(|e| e.area.circle().is_some()) { first_set.area.circle() } else { None };
    let (cx, cy) = circle.map_or_else(|| image_centre(width, height), |c| (c.x, c.y));
    let mut report =
        EstimateReport { canny_points: sets.iter().map(|e| e.canny_count).sum(), edge_points: sets.iter().map(|e| e.points.len()).sum(), ..Default::default() };
    if report.edge_points == 0 {
        return Err(Error::failed("no edges found"));
    }
    if sets.iter().all(|e| e.area == first_set.area) {
        report.frame = crate::frame::FrameReport::new(&first_set.area, sets.iter().map(|e| e.rim_points).sum());
    }

    // Stage 2: the improved Hough transform over every distortion slice.
    let t = Instant::now();
    let identity = DistortionModel::identity(kind, cx, cy).within(circle);
    let slices = params.hough.slices();
    // The v_i of every slice summed over the images, and of the `probe` slices voted with them
    // (`None` where an image has no one-to-one probe slice).
    let vote = |slices: &[f64], probe: &[f64]| -> Result<(Vec<hough::HoughVotes>, Vec<f64>, Option<Vec<f64>>)> {
        let call = HoughCall { initial: identity, kind, slices, params: &params.hough, width, height };
        let mut votes = Vec::with_capacity(sets.len());
        let mut total = vec![0.0; slices.len()];
        let mut probe_total = Some(vec![0.0; probe.len()]);
        for e in sets {
            let (v, probe_scores) = hough::hough_votes_with_probe(&e.points, &call, probe, voter)?;
            for (t, s) in total.iter_mut().zip(v.scores()) {
                *t += s;
            }
            probe_total = probe_total.zip(probe_scores).map(|(mut t, p)| {
                t.iter_mut().zip(p).for_each(|(t, s)| *t += s);
                t
            });
            votes.push(v);
        }
        Ok((votes, total, probe_total))
    };
    // The slices far beyond the range, for the default gate only (it alone tests them), and only
    // when the range's best is a barrel slice of a range that has a top (tested below): voted
    // with the range's slices, in the same voter call (as a call of their own they took 15–20 %
    // of the first call's time on two cores, for 10 % of its slices).
    let far: Vec<f64> =
        if params.max_uncertainty_px.is_none() && params.hough.p_max > 0.0 { BEYOND_RANGE_FACTORS.iter().map(|f| f * params.hough.p_max).collect() } else { Vec::new() };
    let (mut votes, mut total, far_total) = vote(&slices, &far)?;
    let mut slices = slices;
    // Pincushion search (not in the paper, whose range starts at p = 0): when v_i still rises
    // towards p = 0, the data asks for p < 0, and the slices below 0 are voted too; they win if
    // one of them is more reliable than every slice of the range.
    if params.hough.search_pincushion && params.hough.p_min == 0.0 && params.hough.p_step > 0.0 && total.len() >= 2 && total[0] >= total[1] {
        let below: Vec<f64> = (1..=PINCUSHION_SLICES).rev().map(|k| -(k as f64) * params.hough.p_step).collect();
        let (neg_votes, neg_total, _) = vote(&below, &[])?;
        let best_here = total[hough::best_of(&total)];
        let best_below = neg_total[hough::best_of(&neg_total)];
        report.pincushion_searched = true;
        if best_below > best_here {
            (votes, total, slices) = (neg_votes, neg_total, below);
        }
    }
    let best = hough::best_of(&total);
    let firsts: Vec<HoughResult> = votes.iter().map(|v| v.lines(best, &params.hough)).collect();
    // The second start (`TopStart`): the top of the paper's range, as high as the best slice.
    let top = slices.len().saturating_sub(1);
    let range = params.hough.p_max - params.hough.p_min;
    let flat_to_top = params.solver.top_start && slices.get(top).zip(slices.get(best)).is_some_and(|(&pt, &pb)| {
        (pt - params.hough.p_max).abs() <= 0.5 * params.hough.p_step && range > 0.0 && pt - pb >= MIN_START_GAP * range && total[top] >= FLAT_TO_TOP * total[best]
    });
    let tops: Option<Vec<HoughResult>> = flat_to_top.then(|| votes.iter().map(|v| v.lines(top, &params.hough)).collect());
    let top_p = slices.get(top).copied().unwrap_or(params.hough.p_max);
    // Whether the top of the paper's range is another start than the best slice: for the second
    // start on refusal ([`RefusedStart`]).
    let top_is_another_start = top != best && slices.get(top).is_some_and(|&pt| (pt - params.hough.p_max).abs() <= 0.5 * params.hough.p_step);
    // The far slices' evidence, where the range's best is a barrel slice. A probe that could not
    // be voted (no far slice one-to-one for this image) tests nothing: it never fails the
    // estimate.
    report.first_p = slices.get(best).copied().unwrap_or(0.0);
    if report.first_p >= 0.0 {
        if let Some(far_total) = far_total.filter(|t| !t.is_empty()) {
            let i = hough::best_of(&far_total);
            report.beyond_range = Some(BeyondRange { p: far[i], score: far_total[i], range_score: total[best], p_max: params.hough.p_max });
        }
    }
    timings.first_hough = t.elapsed();
    report.slice_scores = total;
    report.first_lines = firsts.iter().map(|f| f.lines.len()).sum();
    report.first_points = firsts.iter().map(|f| f.point_count()).sum();
    if report.first_lines == 0 {
        return Err(Error::failed("no lines found"));
    }

    // Stage 3: Alg. 5.
    let t = Instant::now();
    let start_report = report.clone();
    let top_report = tops.as_ref().map(|_| report.clone());
    let mut from_best = optimise::iterative_optimisation(sets, firsts, params, voter, &mut report, &mut timings)?;
    // The run of Alg. 5 that the second start did not keep, and the slice it started from, for
    // the second start on refusal.
    let mut not_taken: Option<(optimise::Optimised, EstimateReport, f64)> = None;
    if let (Some(tops), Some(mut top_report)) = (tops, top_report) {
        let mut from_top = optimise::iterative_optimisation(sets, tops, params, voter, &mut top_report, &mut timings)?;
        let union: Vec<LinePoints> = from_best.lines.iter().flatten().chain(from_top.lines.iter().flatten()).cloned().collect();
        let (energy_best_start, energy_top_start) = (solver::energy(&union, &from_best.model), solver::energy(&union, &from_top.model));
        let taken = energy_top_start < energy_best_start;
        let mut other_p = top_p;
        if taken {
            std::mem::swap(&mut from_best, &mut from_top);
            std::mem::swap(&mut report, &mut top_report);
            other_p = report.first_p;
        }
        let top_start = TopStart { p: top_p, energy_best_start, energy_top_start, taken };
        report.top_start = Some(top_start);
        top_report.top_start = Some(TopStart { taken: !taken, ..top_start });
        not_taken = Some((from_top, top_report, other_p));
    }
    let unknowns = if params.solver.centre == CentreStrategy::Fixed { Unknowns::Distortion } else { Unknowns::DistortionAndCentre };
    let finish = |from: optimise::Optimised, mut report: EstimateReport| -> Result<Finished> {
        report.rounds = from.rounds;
        // E per point (Alg. 5: the energy reached by the minimisation that gave the best model,
        // over the number of points of its lines) and the uncertainty of a model of these lines.
        let all: Vec<LinePoints> = from.lines.iter().flatten().cloned().collect();
        let points = all.iter().map(|l| l.len()).sum::<usize>();
        if points == 0 {
            return Err(Error::failed("too few points to estimate"));
        }
        let figures = |model: &DistortionModel, energy: f64| (energy / points as f64, uncertainty::uncertainty(model, &all, width, height, &first_set.area, unknowns));
        let optimise::Optimised { mut model, lines, energy, .. } = from;
        let (mut error, mut uncertainty) = figures(&model, energy);
        // The centre the data supports (not in the paper; issue 17): where the optimised centre
        // lies within CENTRE_SIGNIFICANCE σ of Alg. 5's start, the lines do not tell it from the
        // start; E is minimised again over the same lines with the centre held there, and that
        // model is kept where it corrects the picture within the optimised model's own σ of it.
        // Not where the gate refuses the optimised model for what the lines tell
        // ([`gate::EVIDENCE_TESTS`]): that refusal stands for any model of them.
        if let (true, Some(u)) = (params.solver.centre == CentreStrategy::Guarded && params.solver.centre_fallback, uncertainty) {
            let significance = centre_significance(&model, &u, DVec2::new(cx, cy));
            let refused_for_the_lines = || {
                matches!(
                    gate::check(&model, Some(&u), report.beyond_range.as_ref(), width, height, params),
                    Err(Error::Unreliable { test, .. }) if gate::EVIDENCE_TESTS.contains(&test)
                )
            };
            if significance < CENTRE_SIGNIFICANCE && !refused_for_the_lines() {
                let held = solver::minimise(&DistortionModel { cx, cy, ..model }, &all, width, height, Unknowns::Distortion, &params.solver);
                if uncertainty::field_difference(&model, &held.model, width, height, &first_set.area).is_some_and(|d| d <= u.field_px) {
                    report.centre_fallback = Some(CentreFallback { cx: model.cx, cy: model.cy, significance, limit: CENTRE_SIGNIFICANCE });
                    model = held.model;
                    (error, uncertainty) = figures(&model, held.energy);
                }
            }
        }
        Ok(Finished { model, lines, error, uncertainty, report })
    };
    let verdict = |f: &Finished, params: &EstimateParams| gate::check(&f.model, f.uncertainty.as_ref(), f.report.beyond_range.as_ref(), width, height, params);
    let mut done = finish(from_best, report)?;
    // The second start on refusal (not in the paper; issue 17): a model refused for its shape
    // (one no lens has) is where Alg. 5 went from the best slice, not what the lines say; the
    // run from the top of the range is tried, and kept if the gate accepts it and it straightens
    // its own lines better (E per point) than the refused model did its.
    // The default gate's tests of shape decide it whatever gate the caller asked for, so that
    // turning the gate off or bounding the uncertainty never gives a model the default gate
    // would have replaced.
    let default_gate = EstimateParams { max_uncertainty_px: None, ..*params };
    let refused_for_its_shape = match verdict(&done, &default_gate) {
        Err(Error::Unreliable { test, figure, .. }) if params.solver.refused_start && !gate::EVIDENCE_TESTS.contains(&test) => Some((test, figure)),
        _ => None,
    };
    // What the second start gave where it was not kept: the first refusal's test, and words.
    let mut second_start: Option<(&'static str, String)> = None;
    if let Some((test, figure)) = refused_for_its_shape {
        let other = match not_taken {
            Some(run) => Some(run),
            None if top_is_another_start => {
                let tops: Vec<HoughResult> = votes.iter().map(|v| v.lines(top, &params.hough)).collect();
                let mut top_report = start_report;
                optimise::iterative_optimisation(sets, tops, params, voter, &mut top_report, &mut timings).ok().map(|run| (run, top_report, top_p))
            }
            None => None,
        };
        if let Some((run, mut other_report, p)) = other {
            other_report.refused_start = Some(RefusedStart { p, test: test.to_string(), figure });
            if let Ok(second) = finish(run, other_report) {
                match verdict(&second, &default_gate) {
                    Ok(()) if second.error < done.error => done = second,
                    Ok(()) => {
                        second_start = Some((test, format!("refined again from p = {p:.1}, the model straightens its own lines less (E per point {:.3} against {:.3} px²)", second.error, done.error)))
                    }
                    Err(Error::Unreliable { test: second_test, .. }) => second_start = Some((test, format!("refined again from p = {p:.1}, the model is refused too ({second_test})"))),
                    Err(_) => {}
                }
            }
        }
    }
    drop(votes);
    timings.optimisation = t.elapsed();
    // A refusal that the second start did not lift says what that start gave.
    match (verdict(&done, params), second_start) {
        (Err(Error::Unreliable { test, figure, reason, model, uncertainty }), Some((first_test, gave))) if test == first_test => {
            return Err(Error::Unreliable { test, figure, reason: format!("{reason}; {gave}"), model, uncertainty });
        }
        (v, _) => v?,
    }
    let Finished { model, lines, error, uncertainty, mut report } = done;
    report.timings = timings;
    Ok(JointEstimate { model, width, height, lines, error, uncertainty, report })
}

/// How far the optimised centre lies from where Alg. 5 started it (the image centre, or the
/// image circle's), in units of its uncertainty: the Mahalanobis distance √(Δᵀ C⁻¹ Δ), C the
/// centre's 2×2 block of the (inflated) covariance. Under the hypothesis that the centre is at
/// the start, its square follows a χ² law of two degrees of freedom. Infinite where C is not
/// positive definite.
pub fn centre_significance(model: &DistortionModel, u: &Uncertainty, start: DVec2) -> f64 {
    let (a, b, d) = (u.covariance[2][2], u.covariance[2][3], u.covariance[3][3]);
    let det = a * d - b * b;
    if !(a > 0.0 && det > 0.0) {
        return f64::INFINITY;
    }
    let (x, y) = (model.cx - start.x, model.cy - start.y);
    ((d * x * x - 2.0 * b * x * y + a * y * y) / det).sqrt()
}

/// Stages 1–3 of Alg. 1 on the CPU alone, no device: [`crate::edges::detect`] (the CPU twins of
/// the edge kernels), then [`estimate_from_edges`] with the CPU voter. The same stages and
/// parameters as `straighten::Corrector::estimate`; its figures may differ from the GPU path's in
/// the last bits of the gradient.
pub fn estimate_cpu(grey: &crate::edges::GreyImage, params: &EstimateParams) -> Result<Estimate> {
    params.validate()?;
    let mut timings = Timings::default();
    let edges = crate::edges::detect(grey, params, &mut timings)?;
    estimate_from_edges(&edges, params, &hough::CpuVoter::default(), timings)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::ModelKind;

    fn with_centre_covariance(a: f64, b: f64, d: f64) -> Uncertainty {
        let mut covariance = [[0.0; 4]; 4];
        covariance[0][0] = 1e-14;
        covariance[1][1] = 1e-26;
        (covariance[2][2], covariance[2][3], covariance[3][2], covariance[3][3]) = (a, b, b, d);
        Uncertainty { covariance, correction_px: 10.0, centre_px: a.max(d).sqrt(), edge_px: 5.0, centre_field_px: 1.0, field_px: 1.0 }
    }

    #[test]
    fn the_centre_significance_is_the_mahalanobis_distance() {
        let m = |cx, cy| DistortionModel { kind: ModelKind::Division, k1: -1e-7, k2: 0.0, cx, cy, circle: None };
        let start = DVec2::new(100.0, 80.0);
        // Uncorrelated: (dx/σx)² + (dy/σy)².
        let u = with_centre_covariance(4.0, 0.0, 25.0);
        assert!((centre_significance(&m(106.0, 80.0), &u, start) - 3.0).abs() < 1e-12);
        assert!((centre_significance(&m(100.0, 70.0), &u, start) - 2.0).abs() < 1e-12);
        assert!((centre_significance(&m(106.0, 70.0), &u, start) - 13f64.sqrt()).abs() < 1e-12);
        assert_eq!(centre_significance(&m(100.0, 80.0), &u, start), 0.0);
        // Correlated: against Δᵀ C⁻¹ Δ with the inverse written out, on seeded random draws.
        let mut next = crate::testing::xorshift(17);
        let mut uniform = || (next() % 1_000_000) as f64 / 1e6;
        for _ in 0..200 {
            let (sx, sy, rho) = (0.5 + 20.0 * uniform(), 0.5 + 20.0 * uniform(), 1.8 * uniform() - 0.9);
            let (a, b, d) = (sx * sx, rho * sx * sy, sy * sy);
            let (dx, dy) = (60.0 * uniform() - 30.0, 60.0 * uniform() - 30.0);
            let det = a * d - b * b;
            let inv = [[d / det, -b / det], [-b / det, a / det]];
            let want = (dx * (inv[0][0] * dx + inv[0][1] * dy) + dy * (inv[1][0] * dx + inv[1][1] * dy)).sqrt();
            let got = centre_significance(&m(start.x + dx, start.y + dy), &with_centre_covariance(a, b, d), start);
            assert!((got - want).abs() <= 1e-9 * want.max(1.0), "{got} {want}");
        }
        // A covariance that is not positive definite gives no significance to hold the centre.
        assert_eq!(centre_significance(&m(101.0, 80.0), &with_centre_covariance(4.0, 4.0, 4.0), start), f64::INFINITY);
        assert_eq!(centre_significance(&m(101.0, 80.0), &with_centre_covariance(0.0, 0.0, 4.0), start), f64::INFINITY);
    }
}
