//! The accuracy benchmark with ground truth (issue 9): rendered scenes whose distortion is
//! known, estimated with the library's public API, and scored.
//!
//! One copy of the code, included by `examples/accuracy.rs` (the whole benchmark), by the test
//! suite's `accuracy` module (a fast subset on the device) and by `straighten-core`'s tests (the
//! scorer's tests and the subset on the CPU estimator), each with
//! `#[path = ".../tests/accuracy/mod.rs"] mod accuracy;`.
//!
//! * [`scene`]: exact shapes in undistorted coordinates, rendered through the true model by
//!   inverse mapping (4×4 supersampling), blurred, with seeded noise;
//! * [`catalogue`]: the scenes, by name and category;
//! * [`score`]: straightness, centre error, field error;
//! * [`report`]: per-scene lines, the per-category table, CSV and JSON.

// Each includer uses part of it.
#![allow(dead_code)]

pub mod catalogue;
pub mod report;
pub mod scene;
pub mod score;

use std::time::Instant;

use image::DynamicImage;
use serde::Serialize;
use straighten::{DistortionModel, Estimate, EstimateParams, ModelKind};

use catalogue::{Built, Spec};
use score::{Score, Truth};

/// A rendered scene.
pub struct Rendered {
    pub built: Built,
    pub image: DynamicImage,
    pub truth: Truth,
    /// Seconds spent rendering.
    pub render_s: f64,
}

/// Render a scene.
pub fn render(spec: &Spec) -> Rendered {
    let t = Instant::now();
    let built = spec.build();
    let image = scene::render(&built.scene, &built.truth, &built.render);
    let truth = Truth { model: built.truth, width: spec.width, height: spec.height, circle: built.render.circle };
    Rendered { built, image, truth, render_s: t.elapsed().as_secs_f64() }
}

/// A model as its figures.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct ModelFigures {
    #[serde(rename = "type")]
    pub kind: &'static str,
    pub p1: f64,
    pub p2: f64,
    pub k1: f64,
    pub k2: f64,
    pub cx: f64,
    pub cy: f64,
}

impl ModelFigures {
    pub fn new(m: &DistortionModel, width: u32, height: u32) -> Self {
        let (p1, p2) = m.normalized(width, height);
        ModelFigures { kind: m.kind.name(), p1, p2, k1: m.k1, k2: m.k2, cx: m.cx, cy: m.cy }
    }
}

/// What the estimator returned besides the model.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct EstimateFigures {
    pub model: ModelFigures,
    /// Lines found and their points.
    pub lines: usize,
    pub points: usize,
    /// Mean squared distance of the points to their lines (the estimator's own E / n).
    pub error: f64,
    /// Rounds of the optimisation.
    pub rounds: u32,
    /// The estimator's one-sigma uncertainties (centre, edge), pixels.
    pub uncertainty: Option<(f64, f64, f64, f64)>,
}

/// Every figure of one estimate of one scene.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Record {
    pub name: &'static str,
    pub category: &'static str,
    pub width: u32,
    pub height: u32,
    pub diagonal: f64,
    pub truth: ModelFigures,
    /// Distance of the true centre from the image centre, in pixels and in % of the width.
    pub centre_offset_px: f64,
    pub centre_offset_pct: f64,
    /// Circular fisheye: the image circle's radius.
    pub circle_radius: Option<f64>,
    /// The model family estimated.
    pub estimated_kind: &'static str,
    /// The estimate's error message, when it returned one.
    pub refused: Option<String>,
    pub estimate: Option<EstimateFigures>,
    pub score: Option<Score>,
    /// Straightness of the uncorrected image (identity model at the true centre).
    pub straightness_before: f64,
    pub grotesque: bool,
    pub render_s: f64,
    pub estimate_s: f64,
}

/// An estimator of one image: `straighten::Corrector::estimate` (the GPU path) or
/// `straighten_core::estimate::estimate_cpu` of its grey levels (the CPU path).
pub type Estimator<'a> = &'a dyn Fn(&DynamicImage, &EstimateParams) -> straighten::Result<Estimate>;

/// Estimate the distortion of a rendered scene with the given family and score it.
pub fn run(estimate: Estimator, r: &Rendered, kind: ModelKind, params: &EstimateParams) -> Record {
    let spec = &r.built.spec;
    let lines = r.built.scene.lines();
    let mut params = *params;
    params.model = kind;
    let t = Instant::now();
    let result = estimate(&r.image, &params);
    let estimate_s = t.elapsed().as_secs_f64();
    let truth = &r.truth;
    let (image_cx, image_cy) = straighten::model::image_centre(spec.width, spec.height);
    let offset = (truth.model.cx - image_cx).hypot(truth.model.cy - image_cy);
    let identity = DistortionModel::identity(kind, truth.model.cx, truth.model.cy);
    let (straightness_before, _) = score::straightness(lines, truth, &identity);
    let (refused, estimate, score) = match result {
        Ok(e) => {
            let figures = EstimateFigures {
                // p1, p2 where the truth's are (the estimate may be defined over a circle the
                // truth is not, or the other way round): comparable figures.
                model: ModelFigures::new(&e.model.within(truth.model.circle), spec.width, spec.height),
                lines: e.lines.len(),
                points: e.point_count(),
                error: e.error,
                rounds: e.report.rounds,
                uncertainty: e.uncertainty.map(|u| (u.centre_px, u.edge_px, u.field_px, u.correction_px)),
            };
            (None, Some(figures), Some(score::score(lines, truth, &e.model)))
        }
        Err(err) => (Some(err.to_string()), None, None),
    };
    let grotesque = score.as_ref().is_some_and(|s| s.grotesque(truth.diagonal()));
    Record {
        name: spec.name,
        category: spec.category.name(),
        width: spec.width,
        height: spec.height,
        diagonal: truth.diagonal(),
        truth: ModelFigures::new(&truth.model, spec.width, spec.height),
        centre_offset_px: offset,
        centre_offset_pct: 100.0 * offset / f64::from(spec.width),
        circle_radius: truth.circle.map(|c| c.radius),
        estimated_kind: kind.name(),
        refused,
        estimate,
        score,
        straightness_before,
        grotesque,
        render_s: r.render_s,
        estimate_s,
    }
}

/// The CI subsets' assertion (device and CPU): every scene of [`catalogue::EASY`] estimated by
/// `estimate` is accepted, with field RMS ≤ 1 px, field max and centre error ≤ 2 % of the
/// diagonal, and straightness ≤ 0.25 and a quarter of the uncorrected image's.
pub fn assert_easy_scenes(estimate: Estimator) {
    for name in catalogue::EASY {
        let r = render(&catalogue::named(name));
        let rec = run(estimate, &r, r.built.spec.kind, &EstimateParams::default());
        eprintln!("{}", report::line(&rec));
        let s = rec.score.unwrap_or_else(|| panic!("{name}: refused: {:?}", rec.refused));
        let diag = r.truth.diagonal();
        assert!(s.field_rms <= 1.0, "{name}: field RMS {} px", s.field_rms);
        assert!(s.field_max <= 0.02 * diag, "{name}: field max {} px", s.field_max);
        assert!(s.centre_error <= 0.02 * diag, "{name}: centre {} px off", s.centre_error);
        assert!(
            s.straightness <= 0.25 && s.straightness < rec.straightness_before / 4.0,
            "{name}: straightness {} (before {})",
            s.straightness,
            rec.straightness_before
        );
        assert!(!rec.grotesque);
    }
}
