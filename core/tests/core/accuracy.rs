//! The accuracy benchmark's scene generator and scorer (`tests/accuracy/`) against closed forms,
//! and its easy scenes on the CPU estimator (`estimate_cpu`: no device).

use crate::bench;
use crate::bench::catalogue::{self, named as spec, Category, EASY, KNOWN_HARD};
use crate::bench::scene;
use crate::bench::score::{self, Truth, FIELD_NX, FIELD_NY};
use straighten::{DistortionModel, GreyImage, ModelKind};

#[test]
fn catalogue_covers_the_issue() {
    let all = catalogue::all();
    assert!(all.len() >= 40, "{} scenes", all.len());
    let mut names: Vec<&str> = all.iter().map(|s| s.name).collect();
    names.sort_unstable();
    names.dedup();
    assert_eq!(names.len(), all.len(), "scene names are unique");
    for c in Category::ALL {
        assert!(all.iter().filter(|s| s.category == c).count() >= 4, "{} has at least 4 scenes", c.name());
    }
    for kind in [ModelKind::Division, ModelKind::Polynomial] {
        assert!(all.iter().filter(|s| s.kind == kind).count() >= 10, "{kind} truths");
    }
    assert!(all.iter().any(|s| (s.width, s.height) == (640, 480)) && all.iter().any(|s| (s.width, s.height) == (4000, 3000)));
    for s in &all {
        let t = s.truth();
        assert!(t.is_invertible(s.width, s.height), "{}: the true model is invertible", s.name);
        assert!(s.offset[0].hypot(s.offset[1]) <= 0.05 + 1e-12, "{}: centre within 5 % of the width", s.name);
        let (p1, _) = t.normalized(s.width, s.height);
        assert!((p1 - s.p1).abs() < 1e-9, "{}: p1 {p1}", s.name);
        assert_eq!(s.category == Category::Pincushion, s.p1 < 0.0, "{}", s.name);
        assert_eq!(s.category == Category::Fisheye, s.circle.is_some(), "{}", s.name);
    }
    assert!(all.iter().any(|s| s.category == Category::Offcentre && s.offset[0].hypot(s.offset[1]) > 0.049));
    for n in EASY.iter().chain(&KNOWN_HARD) {
        spec(n);
    }
    assert_eq!(catalogue::select(all.clone(), "sparse").len(), all.iter().filter(|s| s.category == Category::Sparse).count());
    assert_eq!(catalogue::select(all, "grid-div-mild-640,fisheye-div-720").len(), 2);
}

#[test]
fn the_true_model_scores_zero() {
    for name in ["checker-div-rot-1024", "facade-poly-mild-640", "sparse-div-mild-640", "fisheye-div-720", "pincushion-poly-640"] {
        let b = spec(name).build();
        let truth = Truth { model: b.truth, width: b.spec.width, height: b.spec.height, circle: b.render.circle };
        let s = score::score(b.scene.lines(), &truth, &b.truth);
        assert!(s.lines_scored >= 5, "{name}: {} lines in view", s.lines_scored);
        assert!(s.straightness < 1e-4, "{name}: straightness {}", s.straightness);
        assert!(s.field_rms < 1e-9 && s.field_max < 1e-9 && s.corner_error < 1e-9 && s.edge_error < 1e-9, "{name}: {s:?}");
        assert!((s.field_scale - 1.0).abs() < 1e-12 && s.centre_error == 0.0);
        assert_eq!(s.field_points, if b.render.circle.is_some() { s.field_points } else { FIELD_NX * FIELD_NY });
        // The uncorrected image is not straight: the score sees the distortion.
        let identity = DistortionModel::identity(b.truth.kind, b.truth.cx, b.truth.cy);
        let (before, _) = score::straightness(b.scene.lines(), &truth, &identity);
        assert!(before > 1.0, "{name}: straightness before correction {before}");
    }
}

/// A polynomial model (k2 = 0) centred in the image, estimated with the same k1 and its centre
/// moved by δ. The difference of the corrections is k1 (e|e|² − d|d|²) with d = x − c,
/// e = d − δ; to first order −k1 (|d|² I + 2 d dᵀ) δ, which is even in d while the true
/// correction is odd, so over the grid (symmetric about c) the best scale stays 1, the best shift
/// is minus the mean difference, and for δ = (δx, 0) the field RMS is
/// |k1 δx| √(9 (m4x − m2x²) + 4 m2x m2y + (m4y − m2y²)) with m2, m4 the grid's second and fourth
/// moments about c along each axis.
#[test]
fn a_shifted_centre_scores_the_closed_form() {
    let (w, h) = (640u32, 480u32);
    let (cx, cy) = ((f64::from(w) - 1.0) / 2.0, (f64::from(h) - 1.0) / 2.0);
    let r1 = straighten::model::max_corner_distance(cx, cy, w, h);
    let truth_model = DistortionModel::one_parameter(ModelKind::Polynomial, 0.3, cx, cy, r1);
    let k1 = truth_model.k1;
    let truth = Truth { model: truth_model, width: w, height: h, circle: None };
    let moments = |n: usize, len: u32| {
        let c = (f64::from(len) - 1.0) / 2.0;
        let d: Vec<f64> = (0..n).map(|i| (f64::from(len) - 1.0) * i as f64 / (n - 1) as f64 - c).collect();
        (d.iter().map(|v| v * v).sum::<f64>() / n as f64, d.iter().map(|v| v.powi(4)).sum::<f64>() / n as f64)
    };
    let (m2x, m4x) = moments(FIELD_NX, w);
    let (m2y, m4y) = moments(FIELD_NY, h);
    for (delta, along_x) in [(1.0, true), (-0.7, true), (1.0, false)] {
        let (dx, dy) = if along_x { (delta, 0.0) } else { (0.0, delta) };
        let est = DistortionModel { cx: cx + dx, cy: cy + dy, ..truth_model };
        let s = score::score(&[], &truth, &est);
        let (ma2, ma4, mb2, mb4) = if along_x { (m2x, m4x, m2y, m4y) } else { (m2y, m4y, m2x, m4x) };
        let predicted = (k1 * delta).abs() * (9.0 * (ma4 - ma2 * ma2) + 4.0 * ma2 * mb2 + (mb4 - mb2 * mb2)).sqrt();
        eprintln!("delta ({dx}, {dy}): field RMS {:.6} px, closed form {predicted:.6} px", s.field_rms);
        assert!((s.field_rms - predicted).abs() <= 0.02 * predicted, "delta {dx},{dy}: field RMS {} against {predicted}", s.field_rms);
        assert!((s.centre_error - delta.abs()).abs() < 1e-12);
        assert!((s.field_scale - 1.0).abs() < 1e-3, "scale {}", s.field_scale);
        assert_eq!(s.edge_error, s.corner_error, "the corner is a grid point");
        // At the corner, exactly (no fit): k1 (e|e|² − d|d|²).
        let d = [s.corner[0] - cx, s.corner[1] - cy];
        let e = [d[0] - dx, d[1] - dy];
        let (nd, ne) = (d[0] * d[0] + d[1] * d[1], e[0] * e[0] + e[1] * e[1]);
        let exact = k1 * (e[0] * ne - d[0] * nd).hypot(e[1] * ne - d[1] * nd);
        assert!((s.corner_error_raw - exact.abs()).abs() <= 1e-9 * exact.abs(), "corner {} against {exact}", s.corner_error_raw);
    }
    // A centre alone does not change an identity correction: no field error, only the centre's.
    let id = DistortionModel::identity(ModelKind::Division, cx, cy);
    let s = score::score(&[], &Truth { model: id, ..truth }, &DistortionModel { cx: cx + 30.0, ..id });
    assert!(s.field_max < 1e-9 && (s.centre_error - 30.0).abs() < 1e-12, "{s:?}");
}

#[test]
fn rendered_edges_lie_on_the_true_lines() {
    for name in ["checker-div-strong-640", "grid-poly-mild-640", "fisheye-div-720"] {
        let b = spec(name).build();
        let img = scene::render(&b.scene, &b.truth, &b.render).to_luma8();
        let (w, h) = img.dimensions();
        let grad = |x: u32, y: u32| {
            let p = |x: u32, y: u32| f64::from(img.get_pixel(x, y)[0]);
            (p(x + 1, y) - p(x - 1, y)).hypot(p(x, y + 1) - p(x, y - 1))
        };
        let truth = Truth { model: b.truth, width: w, height: h, circle: b.render.circle };
        let r_hi = b.truth.r_max(w, h);
        let (mut on, mut n_on) = (0.0, 0usize);
        for &(a, e) in b.scene.lines() {
            for i in 0..=200 {
                let t = f64::from(i) / 200.0;
                let Some(d) = scene::distort(&b.truth, [a[0] + t * (e[0] - a[0]), a[1] + t * (e[1] - a[1])], r_hi) else { continue };
                if truth.visible(d) {
                    on += grad(d[0].round() as u32, d[1].round() as u32);
                    n_on += 1;
                }
            }
        }
        let mut all = 0.0;
        for y in 1..h - 1 {
            for x in 1..w - 1 {
                all += grad(x, y);
            }
        }
        let (on, all) = (on / n_on as f64, all / f64::from((w - 2) * (h - 2)));
        eprintln!("{name}: gradient {on:.1} on the true lines, {all:.1} on average");
        assert!(n_on > 500 && on > 4.0 * all, "{name}: gradient {on:.1} on the true lines, {all:.1} on average ({n_on} points)");
    }
}

#[test]
fn adaptive_rendering_matches_full_supersampling() {
    for name in ["facade-div-strong-640", "sparse-div-strong-640", "checker-poly-strong-640"] {
        let b = spec(name).build();
        let exact = scene::RenderParams { adaptive: false, noise: 0.0, ..b.render };
        let fast = scene::RenderParams { adaptive: true, ..exact };
        let (a, f) = (scene::render(&b.scene, &b.truth, &exact).to_luma8(), scene::render(&b.scene, &b.truth, &fast).to_luma8());
        let diffs: Vec<i32> = a.pixels().zip(f.pixels()).map(|(p, q)| (i32::from(p[0]) - i32::from(q[0])).abs()).collect();
        let mean = diffs.iter().sum::<i32>() as f64 / diffs.len() as f64;
        let large = diffs.iter().filter(|&&d| d > 8).count();
        eprintln!("{name}: adaptive against full supersampling: mean difference {mean:.4}, {large} pixels differ by more than 8");
        assert!(mean < 0.1 && large * 2000 < diffs.len(), "{name}: mean difference {mean}, {large} pixels differ by more than 8");
        // Same parameters, same bytes.
        assert_eq!(f, scene::render(&b.scene, &b.truth, &fast).to_luma8());
    }
}

/// The easy scenes through the CPU estimator: every one accurate, as through the device.
#[test]
fn easy_scenes_are_accurate_on_the_cpu() {
    bench::assert_easy_scenes(&|img, p| straighten::estimate::estimate_cpu(&GreyImage::from_image(img), p));
}

#[test]
fn a_lens_stronger_than_the_hough_range_is_refused_by_the_default_gate() {
    // grid-div-strong-800 (p1 2.2; its first call picks p = 1.9 of the range 0–3): with the range
    // cut to 0–0.5 the lines are straighter at the far slices (1.5, 3, 5) than anywhere in it,
    // and the estimate is refused for it; with the paper's range it is kept and right.
    let estimate = |img: &image::DynamicImage, p: &straighten::EstimateParams| straighten::estimate::estimate_cpu(&GreyImage::from_image(img), p);
    let r = bench::render(&spec("grid-div-strong-800"));
    let default = straighten::EstimateParams::default();
    let kept = bench::run(&estimate, &r, r.built.spec.kind, &default);
    let s = kept.score.unwrap_or_else(|| panic!("refused: {:?}", kept.refused));
    assert!(s.field_max <= 0.01 * r.truth.diagonal(), "field max {} px", s.field_max);
    let mut short = default;
    short.hough.p_max = 0.5;
    let refused = bench::run(&estimate, &r, r.built.spec.kind, &short);
    let reason = refused.refused.unwrap_or_else(|| panic!("kept with the range 0-0.5: {:?}", refused.score));
    assert!(reason.contains("lens beyond the searched range") && reason.contains("p ≤ 0.5"), "{reason}");
    // The gate off: the same short range gives an estimate.
    short.max_uncertainty_px = Some(f64::INFINITY);
    assert!(bench::run(&estimate, &r, r.built.spec.kind, &short).refused.is_none());
}
