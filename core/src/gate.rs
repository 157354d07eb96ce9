//! The gate on an estimate (not in the paper): a model that is implausible is refused with the
//! test and the figure that failed, rather than returned, so that an unattended batch never
//! writes a grotesque correction. The tests, in order: every coefficient finite; the distortion
//! centre inside the image; then, unless the gate is off (`max_uncertainty_px` infinite):
//!
//! * the uncertainty ([`crate::uncertainty`]) defined;
//! * by default, **the correction determined** (issue 17): refused when the standard error of the
//!   corrected positions over the picture, after the best scale and shift (`field_px`), is more
//!   than three quarters of the correction itself (`correction_px`, how far the correction moves
//!   the picture after the same scale and shift) *and* more than 1.5 % of the image diagonal:
//!   the statistical σ, before the [`INFLATION`] of 3, a quarter of the correction and 0.5 % of
//!   the diagonal (the bounds were set as half and 1 % of a σ inflated twofold, and scale with
//!   the inflation, so that calibrating it moves no decision). The lines then do not tell which
//!   correction the picture needs. (The figures below are of the twofold σ.) A weakly
//!   constrained centre, or a corner far out of a strong correction, is no reason in itself: the
//!   centre bound of the earlier gate (2 % of the diagonal) refused every view of a weak real lens
//!   and the edge bound (30 %) a fisheye view 0.85 px from its truth. Measured (`docs/accuracy.md`): on the rendered
//!   benchmark the good estimates have `field_px` at most 1.07 % of the diagonal or at most 0.10
//!   of their correction, the five grotesque ones 0.58–41 times their correction and 1.95 % of the
//!   diagonal or more; on seven real cameras the right estimates are at most 0.35 of their
//!   correction, or below 0.41 % of the diagonal;
//! * by default, **a circular fisheye corrected as one**: an estimate whose domain is an image
//!   circle (the black surround of a circular fisheye) and whose correction there is pincushion
//!   (the corrected rim closer to the centre than the rim itself) is refused: a lens that draws an
//!   image circle bends lines outwards, and on a real > 180° fisheye such estimates were 330–375 px
//!   from the truth;
//! * by default, **a lens beyond the searched range**: the first Hough call's slices far past its
//!   range ([`crate::estimate::BEYOND_RANGE_FACTORS`] × `p_max`) are voted too, and an estimate is
//!   refused when the best of them is more reliable (v_i, eq. 4) than the range's best by more
//!   than [`BEYOND_RANGE_MARGIN`]: the lines straighten only under a correction several times
//!   stronger than any the paper's range holds, so Alg. 5, which refines from the range's best,
//!   corrects the lens a fraction (a > 180° circular fisheye: strength 0.1–1.5 at the board
//!   against a true 25.7, 220–400 px wrong);
//! * by default, **a pincushion no lens has**: a correction that pulls points anywhere in its
//!   domain (sampled at 64 radii out to the farthest) in to less than [`MIN_PINCUSHION_RATIO`] of
//!   their radius (at the rim: p1 below −0.5, past the pincushion search's slices; the rendered
//!   pincushions reach −0.3, real lenses a few per cent) is refused: on a real > 180° fisheye such
//!   estimates were 360–400 px from the truth, among them a joint estimate pincushion at the
//!   boards (0.25 of the radius) and barrel at the rim;
//! * by default, **a pincushion inside a strong barrel**: a correction that is pincushion anywhere
//!   in its domain (the same 64 radii) and a barrel of more than [`STRONG_BARREL`] at the rim is
//!   refused. A lens that barrels strongly is barrel from its centre (the third-order term of every
//!   fisheye projection and of a wide angle is barrel; distortion that changes sign across the field,
//!   a moustache or its reverse, is a matter of a few per cent); a division model with k1 > 0 and
//!   k2 < 0 so bent has followed a few lines at the rim. On real views (a fisheye webcam, a > 180°
//!   fisheye) such estimates were 16 and 251 px wrong over the boards, strength 90 % short; the
//!   pincushion-cored models of the seven cameras' right estimates are a DSLR's, under 1 % at the
//!   rim;
//! * with a bound given (`max_uncertainty_px`, `--max-uncertainty PX`): the centre's and the
//!   edge's standard errors (`centre_px`, `edge_px`) each within it, as documented for that option.

use crate::error::{Error, Result};
use crate::estimate::BeyondRange;
use crate::model::DistortionModel;
use crate::params::EstimateParams;
use crate::uncertainty::{Uncertainty, INFLATION};

/// The default gate refuses a correction whose uncertainty over the picture is more than this
/// fraction of the correction itself (a quarter of it in the statistical σ) ...
pub const MAX_RELATIVE_FIELD_UNCERTAINTY: f64 = 0.25 * INFLATION;
/// ... and more than this fraction of the image diagonal (0.5 % in the statistical σ).
pub const MIN_REFUSED_FIELD_UNCERTAINTY: f64 = 0.005 * INFLATION;
/// The default gate refuses a correction that moves points of its domain to less than this
/// fraction of their radius (the pincushion search votes down to p = −0.5).
pub const MIN_PINCUSHION_RATIO: f64 = 0.5;
/// The default gate refuses a correction that is pincushion anywhere inside a barrel of more than
/// this fraction at the rim (the rim moved out to more than 1.1 times its radius).
pub const STRONG_BARREL: f64 = 0.1;
/// The default gate refuses an estimate when a slice far beyond the range is more reliable than
/// the range's best by more than this factor (15 % more line evidence; v_i of neighbouring slices
/// differ by up to 10 % on real views).
pub const BEYOND_RANGE_MARGIN: f64 = 1.15;

/// Radii at which the gate samples the correction for its strongest pincushion.
const PINCUSHION_SAMPLES: usize = 64;

/// The radius in (0, `rim`] where `model` pulls points in the most, and radial(r)/r there; `None`
/// for an empty domain.
fn strongest_pincushion(model: &DistortionModel, rim: f64) -> Option<(f64, f64)> {
    if !(rim > 0.0 && rim.is_finite()) {
        return None;
    }
    (1..=PINCUSHION_SAMPLES).map(|i| rim * i as f64 / PINCUSHION_SAMPLES as f64).map(|r| (r, model.radial(r) / r)).min_by(|a, b| a.1.total_cmp(&b.1))
}

/// The names of the gate's tests, as [`Error::Unreliable`]'s `test` gives them.
/// Refused because the model has a non-finite parameter.
pub const TEST_NON_FINITE: &str = "non-finite model";
/// Refused because its centre lies outside the image.
pub const TEST_CENTRE_OUTSIDE: &str = "centre outside the image";
/// Refused because the lines do not constrain the model.
pub const TEST_UNCERTAINTY_UNDEFINED: &str = "uncertainty undefined";
/// Refused because the correction is undetermined (default gate).
pub const TEST_FIELD_UNCERTAINTY: &str = "field uncertainty";
/// Refused because the lens lies beyond the searched range (default gate).
pub const TEST_BEYOND_RANGE: &str = "beyond the range";
/// Refused because a pincushion no lens has (default gate).
pub const TEST_IMPLAUSIBLE_PINCUSHION: &str = "implausible pincushion";
/// Refused because a pincushion inside a strong barrel (default gate).
pub const TEST_PINCUSHION_IN_BARREL: &str = "pincushion inside a barrel";
/// Refused because a circular fisheye corrected as a pincushion (default gate).
pub const TEST_PINCUSHION_FISHEYE: &str = "pincushion fisheye";
/// Refused because `centre_px` over `--max-uncertainty`.
pub const TEST_CENTRE_UNCERTAINTY: &str = "centre uncertainty";
/// Refused because `edge_px` over `--max-uncertainty`.
pub const TEST_EDGE_UNCERTAINTY: &str = "edge uncertainty";

/// The tests of [`check`] that judge what the lines tell (whether they determine the model, and
/// within the searched range), not the shape of the model: a refusal by one of them stands for any
/// model of the same lines, so no other model of them (the fixed-centre one of
/// [`crate::estimate::CentreFallback`]) is tried in its place.
pub const EVIDENCE_TESTS: [&str; 5] = [TEST_UNCERTAINTY_UNDEFINED, TEST_FIELD_UNCERTAINTY, TEST_CENTRE_UNCERTAINTY, TEST_EDGE_UNCERTAINTY, TEST_BEYOND_RANGE];

/// Refuse `model` (with its `uncertainty`, and the first call's evidence `beyond` its range) if
/// it fails a test of the gate.
pub fn check(model: &DistortionModel, uncertainty: Option<&Uncertainty>, beyond: Option<&BeyondRange>, width: u32, height: u32, params: &EstimateParams) -> Result<()> {
    let refuse = |test: &'static str, figure: f64, reason: String| Err(Error::Unreliable { test, figure, reason, model: Box::new(*model), uncertainty: uncertainty.copied() });
    if ![model.k1, model.k2, model.cx, model.cy].iter().all(|v| v.is_finite()) {
        return refuse(TEST_NON_FINITE, f64::NAN, format!("non-finite model (k1 = {}, k2 = {}, centre ({}, {}))", model.k1, model.k2, model.cx, model.cy));
    }
    let (w, h) = (f64::from(width.max(1) - 1), f64::from(height.max(1) - 1));
    if !(0.0..=w).contains(&model.cx) || !(0.0..=h).contains(&model.cy) {
        return refuse(TEST_CENTRE_OUTSIDE, f64::NAN, format!("centre ({:.1}, {:.1}) outside the {width}x{height} image", model.cx, model.cy));
    }
    if params.max_uncertainty_px.is_some_and(|b| b.is_infinite()) {
        return Ok(());
    }
    let Some(u) = uncertainty else {
        return refuse(TEST_UNCERTAINTY_UNDEFINED, f64::NAN, "uncertainty undefined (the lines do not constrain the model)".into());
    };
    match params.max_uncertainty_px {
        None => {
            let floor = MIN_REFUSED_FIELD_UNCERTAINTY * f64::from(width).hypot(f64::from(height));
            if u.field_px > MAX_RELATIVE_FIELD_UNCERTAINTY * u.correction_px && u.field_px > floor {
                return refuse(
                    TEST_FIELD_UNCERTAINTY,
                    u.field_px,
                    format!(
                        "field uncertainty {:.1} px is {:.2} of the correction ({:.1} px; limit {MAX_RELATIVE_FIELD_UNCERTAINTY} of it, or {floor:.1} px, {:.1} % of the diagonal): the lines do not determine the correction",
                        u.field_px,
                        u.field_px / u.correction_px,
                        u.correction_px,
                        100.0 * MIN_REFUSED_FIELD_UNCERTAINTY
                    ),
                );
            }
            if let Some(b) = beyond.filter(|b| b.score > BEYOND_RANGE_MARGIN * b.range_score) {
                return refuse(
                    TEST_BEYOND_RANGE,
                    b.score / b.range_score,
                    format!(
                        "lens beyond the searched range: the lines are straighter at p = {:.1} than anywhere in p ≤ {:.1} (v_i {:.0} against {:.0}, {:.2} times; limit {BEYOND_RANGE_MARGIN}), so the correction found within the range corrects a stronger lens only in part (a fisheye of 180° or more, which a two-parameter model does not follow to its rim)",
                        b.p,
                        b.p_max,
                        b.score,
                        b.range_score,
                        b.score / b.range_score
                    ),
                );
            }
            // The farthest point of the domain from the distortion centre (the paper's r₁).
            let rim = model.r_max(width, height);
            if let Some((r, ratio)) = strongest_pincushion(model, rim).filter(|&(_, ratio)| ratio < MIN_PINCUSHION_RATIO) {
                return refuse(
                    TEST_IMPLAUSIBLE_PINCUSHION,
                    ratio,
                    format!(
                        "pincushion correction pulls the points at {:.0} px from the centre ({:.0} % of the farthest) in to {ratio:.2} of their radius (limit {MIN_PINCUSHION_RATIO}): no lens has such a pincushion, the lines ask for something else",
                        r,
                        100.0 * r / rim
                    ),
                );
            }
            // A lens that barrels strongly is barrel from its centre: the third-order term of
            // every fisheye projection (r = fθ, 2f·tan(θ/2), 2f·sin(θ/2), …) and of a wide angle
            // is barrel, and the shapes where distortion changes sign across the field (a
            // moustache, or its reverse) are corrections of a few per cent. A two-parameter model
            // that is pincushion near the centre and a strong barrel at the rim has bent its rim
            // to a few lines while its inside follows none (real views: 16 and 251 px wrong).
            let rim_ratio = model.radial(rim) / rim;
            if let Some((r, ratio)) = strongest_pincushion(model, rim).filter(|&(_, ratio)| ratio < 1.0 && rim_ratio > 1.0 + STRONG_BARREL) {
                return refuse(
                    TEST_PINCUSHION_IN_BARREL,
                    rim_ratio,
                    format!(
                        "the correction is pincushion near the centre (the points at {:.0} px, {:.0} % of the farthest, pulled in to {ratio:.4} of their radius) and a barrel of {:+.0} % at the rim (limit: pincushion nowhere inside a barrel of over {:.0} %): a lens that barrels strongly is barrel from its centre, the model bent its rim to a few lines",
                        r,
                        100.0 * r / rim,
                        100.0 * (rim_ratio - 1.0),
                        100.0 * STRONG_BARREL
                    ),
                );
            }
            if let Some(circle) = model.circle {
                if model.radial(rim) < rim {
                    return refuse(
                        TEST_PINCUSHION_FISHEYE,
                        model.radial(rim) / rim,
                        format!(
                            "pincushion correction ({:.2} at the rim) of a circular fisheye (image circle of radius {:.0} px): a lens that draws an image circle is barrel",
                            model.radial(rim) / rim,
                            circle.r
                        ),
                    );
                }
            }
        }
        Some(bound) => {
            if u.centre_px > bound {
                return refuse(TEST_CENTRE_UNCERTAINTY, u.centre_px, format!("centre uncertainty {:.1} px (limit {bound:.1} px)", u.centre_px));
            }
            if u.edge_px > bound {
                return refuse(TEST_EDGE_UNCERTAINTY, u.edge_px, format!("edge uncertainty {:.1} px (limit {bound:.1} px)", u.edge_px));
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{ImageCircle, ModelKind};

    const W: u32 = 800;
    const H: u32 = 600; // diagonal 1000 px: the floor is 15 px

    fn u(field_px: f64, correction_px: f64) -> Uncertainty {
        Uncertainty { centre_px: 500.0, edge_px: 900.0, centre_field_px: 400.0, field_px, correction_px, covariance: [[0.0; 4]; 4] }
    }

    fn barrel() -> DistortionModel {
        DistortionModel::from_normalized(ModelKind::Division, 1.0, 0.1, 400.0, 300.0, W, H)
    }

    fn test_of(r: Result<()>) -> Option<&'static str> {
        match r {
            Ok(()) => None,
            Err(Error::Unreliable { test, .. }) => Some(test),
            Err(e) => panic!("{e}"),
        }
    }

    #[test]
    fn the_default_gate_judges_the_correction_not_the_centre_or_the_corner() {
        let p = EstimateParams::default();
        let m = barrel();
        // A centre and a corner uncertain by hundreds of pixels, a correction known to 5 %: kept.
        assert_eq!(test_of(check(&m, Some(&u(5.0, 100.0)), None, W, H, &p)), None);
        // Over three quarters of the correction and over 1.5 % of the diagonal: refused, with the
        // figure.
        assert_eq!(test_of(check(&m, Some(&u(90.0, 100.0)), None, W, H, &p)), Some("field uncertainty"));
        match check(&m, Some(&u(90.0, 100.0)), None, W, H, &p) {
            Err(Error::Unreliable { figure, reason, .. }) => {
                assert_eq!(figure, 90.0);
                assert!(reason.contains("90.0 px is 0.90 of the correction (100.0 px; limit 0.75 of it") && reason.contains("15.0 px, 1.5 % of the diagonal"), "{reason}");
            }
            other => panic!("{other:?}"),
        }
        // Either condition alone is not enough: a weak lens known to a pixel (over its
        // correction, under the floor), a strong one uncertain by 70 px that is 70 % of it.
        assert_eq!(test_of(check(&m, Some(&u(14.9, 1.0)), None, W, H, &p)), None);
        assert_eq!(test_of(check(&m, Some(&u(70.0, 100.0)), None, W, H, &p)), None);
        // The bounds are those of the statistical σ times the inflation: the decision at a given
        // statistical σ does not depend on the inflation.
        assert_eq!(MAX_RELATIVE_FIELD_UNCERTAINTY / INFLATION, 0.25);
        assert_eq!(MIN_REFUSED_FIELD_UNCERTAINTY / INFLATION, 0.005);
        // No uncertainty: refused; the gate off: nothing but the model's own tests.
        assert_eq!(test_of(check(&m, None, None, W, H, &p)), Some("uncertainty undefined"));
        let off = EstimateParams { max_uncertainty_px: Some(f64::INFINITY), ..Default::default() };
        assert_eq!(test_of(check(&m, Some(&u(1e6, 1.0)), None, W, H, &off)), None);
        assert_eq!(test_of(check(&DistortionModel { cx: -1.0, ..m }, None, None, W, H, &off)), Some("centre outside the image"));
    }

    #[test]
    fn a_given_bound_is_on_the_centre_and_the_edge_themselves() {
        let p = EstimateParams { max_uncertainty_px: Some(450.0), ..Default::default() };
        assert_eq!(test_of(check(&barrel(), Some(&u(5.0, 100.0)), None, W, H, &p)), Some("centre uncertainty"));
        let p = EstimateParams { max_uncertainty_px: Some(600.0), ..Default::default() };
        assert_eq!(test_of(check(&barrel(), Some(&u(5.0, 100.0)), None, W, H, &p)), Some("edge uncertainty"));
        let p = EstimateParams { max_uncertainty_px: Some(1000.0), ..Default::default() };
        assert_eq!(test_of(check(&barrel(), Some(&u(900.0, 100.0)), None, W, H, &p)), None);
    }

    #[test]
    fn a_circular_fisheye_corrected_as_pincushion_is_refused() {
        let p = EstimateParams::default();
        let circle = Some(ImageCircle { x: 400.0, y: 300.0, r: 290.0 });
        let barrel = DistortionModel::from_normalized_within(ModelKind::Division, 2.0, 0.1, 400.0, 300.0, W, H, circle);
        let pincushion = DistortionModel::from_normalized_within(ModelKind::Division, -0.3, 0.0, 400.0, 300.0, W, H, circle);
        let r1 = pincushion.r_max(W, H);
        assert!(pincushion.radial(r1) < r1 && barrel.radial(r1) > r1);
        assert_eq!(test_of(check(&barrel, Some(&u(5.0, 100.0)), None, W, H, &p)), None);
        assert_eq!(test_of(check(&pincushion, Some(&u(5.0, 100.0)), None, W, H, &p)), Some("pincushion fisheye"));
        // The same pincushion over the whole frame (no image circle) is a pincushion lens.
        let lens = DistortionModel::from_normalized(ModelKind::Division, -0.3, 0.0, 400.0, 300.0, W, H);
        assert_eq!(test_of(check(&lens, Some(&u(5.0, 100.0)), None, W, H, &p)), None);
    }

    #[test]
    fn a_lens_whose_lines_straighten_beyond_the_range_is_refused() {
        let p = EstimateParams::default();
        let m = barrel();
        let beyond = |score: f64| BeyondRange { p: 18.0, score, range_score: 400.0, p_max: 3.0 };
        // Far beyond the range, the lines of a lens within it are bent the other way: kept.
        assert_eq!(test_of(check(&m, Some(&u(5.0, 100.0)), Some(&beyond(300.0)), W, H, &p)), None);
        // As reliable, or up to the margin more: kept (the v_i of neighbouring slices differ).
        assert_eq!(test_of(check(&m, Some(&u(5.0, 100.0)), Some(&beyond(400.0 * BEYOND_RANGE_MARGIN)), W, H, &p)), None);
        // Over it: refused, with the ratio as the figure and the slice in the reason.
        match check(&m, Some(&u(5.0, 100.0)), Some(&beyond(520.0)), W, H, &p) {
            Err(Error::Unreliable { test, figure, reason, .. }) => {
                assert_eq!(test, "beyond the range");
                assert!((figure - 1.3).abs() < 1e-12, "{figure}");
                assert!(reason.contains("p = 18.0") && reason.contains("p ≤ 3.0") && reason.contains("v_i 520 against 400, 1.30 times"), "{reason}");
            }
            other => panic!("{other:?}"),
        }
        // The gate off, or its bounds given instead of the default tests: not tested.
        let mut off = p;
        off.max_uncertainty_px = Some(f64::INFINITY);
        assert_eq!(test_of(check(&m, Some(&u(5.0, 100.0)), Some(&beyond(520.0)), W, H, &off)), None);
        off.max_uncertainty_px = Some(1000.0);
        assert_eq!(test_of(check(&m, Some(&u(5.0, 100.0)), Some(&beyond(520.0)), W, H, &off)), None);
    }

    #[test]
    fn a_pincushion_inside_a_strong_barrel_is_refused() {
        let p = EstimateParams::default();
        let base = barrel();
        let r1 = base.r_max(W, H);
        // radial(r)/r = 1 / (1 + a·t² + b·t⁴), t = r / r1.
        let shaped = |a: f64, b: f64| DistortionModel { k1: a / (r1 * r1), k2: b / (r1 * r1 * r1 * r1), ..base };
        // Pincushion out to a seventh of the radius (at most 0.02 %), +92 % at the rim: refused,
        // the rim's ratio as the figure.
        let bent = shaped(0.02, -0.5);
        let core = strongest_pincushion(&bent, r1).map(|(_, ratio)| ratio).unwrap_or(1.0);
        assert!(core < 1.0 && core > 0.999, "{core}");
        match check(&bent, Some(&u(5.0, 100.0)), None, W, H, &p) {
            Err(Error::Unreliable { test, figure, reason, .. }) => {
                assert_eq!(test, "pincushion inside a barrel");
                assert!((figure - bent.radial(r1) / r1).abs() < 1e-12 && (figure - 1.0 / 0.52).abs() < 1e-9, "{figure}");
                assert!(reason.contains("a barrel of +92 % at the rim") && reason.contains("over 10 %"), "{reason}");
            }
            other => panic!("{other:?}"),
        }
        // The same core under a barrel of +6 % (a mild lens's wave), a barrel everywhere, and a
        // moustache (barrel inside, pincushion at the rim): kept.
        for kept in [shaped(0.02, -0.08), shaped(-0.3, 0.0), shaped(-0.5, -0.2), shaped(-0.1, 0.3)] {
            assert_eq!(test_of(check(&kept, Some(&u(5.0, 100.0)), None, W, H, &p)), None, "{kept:?}");
        }
        // Just over and just under the limit at the rim.
        assert_eq!(test_of(check(&shaped(0.02, -0.02 - 0.1 / 1.1 - 1e-6), Some(&u(5.0, 100.0)), None, W, H, &p)), Some("pincushion inside a barrel"));
        assert_eq!(test_of(check(&shaped(0.02, -0.02 - 0.1 / 1.1 + 1e-6), Some(&u(5.0, 100.0)), None, W, H, &p)), None);
        // The gate off: kept.
        let off = EstimateParams { max_uncertainty_px: Some(f64::INFINITY), ..Default::default() };
        assert_eq!(test_of(check(&bent, Some(&u(5.0, 100.0)), None, W, H, &off)), None);
    }

    #[test]
    fn a_pincushion_that_no_lens_has_is_refused() {
        let p = EstimateParams::default();
        let kept = DistortionModel::from_normalized(ModelKind::Division, -0.45, 0.0, 400.0, 300.0, W, H);
        let refused = DistortionModel::from_normalized(ModelKind::Division, -0.67, 0.0, 400.0, 300.0, W, H);
        let r1 = refused.r_max(W, H);
        assert!(kept.radial(r1) > MIN_PINCUSHION_RATIO * r1 && refused.radial(r1) < MIN_PINCUSHION_RATIO * r1);
        assert_eq!(test_of(check(&kept, Some(&u(5.0, 100.0)), None, W, H, &p)), None);
        match check(&refused, Some(&u(5.0, 100.0)), None, W, H, &p) {
            Err(Error::Unreliable { test, figure, reason, .. }) => {
                assert_eq!(test, "implausible pincushion");
                assert!((figure - refused.radial(r1) / r1).abs() < 1e-12 && figure < 0.5, "{figure}");
                assert!(reason.contains(&format!("in to {figure:.2} of their radius")) && reason.contains("(100 % of the farthest)"), "{reason}");
            }
            other => panic!("{other:?}"),
        }
        // Pincushion inside and barrel at the rim (a real joint estimate's shape: 0.26 of the
        // radius at the boards, ×640 at the corner): refused for its inside.
        let inside = DistortionModel { k1: 6.0 / (r1 * r1), k2: -6.5 / (r1 * r1 * r1 * r1), ..refused };
        assert!(inside.radial(r1) > r1 && inside.radial(0.6 * r1) < 0.5 * 0.6 * r1);
        match check(&inside, Some(&u(5.0, 100.0)), None, W, H, &p) {
            Err(Error::Unreliable { test, figure, .. }) => assert!(test == "implausible pincushion" && figure < 0.5, "{test} {figure}"),
            other => panic!("{other:?}"),
        }
        let mut off = p;
        off.max_uncertainty_px = Some(f64::INFINITY);
        assert_eq!(test_of(check(&refused, Some(&u(5.0, 100.0)), None, W, H, &off)), None);
    }
}
