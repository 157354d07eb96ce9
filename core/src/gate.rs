//! The gate on an estimate (not in the paper): a model that is implausible is refused with the
//! test and the figure that failed, rather than returned, so that an unattended batch never
//! writes a grotesque correction. The tests, in order: every coefficient finite; the distortion
//! centre inside the image; then, unless the gate is off (`max_uncertainty_px` infinite):
//!
//! * the uncertainty ([`crate::uncertainty`]) defined;
//! * by default, **the correction determined** (issue 17): refused when the standard error of the
//!   corrected positions over the picture, after the best scale and shift (`field_px`), is more
//!   than half the correction itself (`correction_px`, how far the correction moves the picture
//!   after the same scale and shift) *and* more than 1 % of the image diagonal. The lines then do
//!   not tell which correction the picture needs, and one σ already reaches half the way to the
//!   benchmark's grotesque level (2 % of the diagonal). A weakly constrained centre, or a corner
//!   far out of a strong correction, is no reason in itself: the centre bound of the earlier gate
//!   (2 % of the diagonal) refused every view of a weak real lens and the edge bound (30 %) a
//!   fisheye view 0.85 px from its truth. Measured (`docs/accuracy.md`): on the rendered
//!   benchmark the good estimates have `field_px` at most 1.07 % of the diagonal or at most 0.10
//!   of their correction, the five grotesque ones 0.58–41 times their correction and 1.95 % of the
//!   diagonal or more; on seven real cameras the right estimates are at most 0.35 of their
//!   correction, or below 0.41 % of the diagonal;
//! * by default, **a circular fisheye corrected as one**: an estimate whose domain is an image
//!   circle (the black surround of a circular fisheye) and whose correction there is pincushion
//!   (the corrected rim closer to the centre than the rim itself) is refused: a lens that draws an
//!   image circle bends lines outwards, and on a real > 180° fisheye such estimates were 330–375 px
//!   from the truth;
//! * with a bound given (`max_uncertainty_px`, `--max-uncertainty PX`): the centre's and the
//!   edge's standard errors (`centre_px`, `edge_px`) each within it, as documented for that option.

use crate::error::{Error, Result};
use crate::model::DistortionModel;
use crate::params::EstimateParams;
use crate::uncertainty::Uncertainty;

/// The default gate refuses a correction whose uncertainty over the picture is more than this
/// fraction of the correction itself ...
pub const MAX_RELATIVE_FIELD_UNCERTAINTY: f64 = 0.5;
/// ... and more than this fraction of the image diagonal.
pub const MIN_REFUSED_FIELD_UNCERTAINTY: f64 = 0.01;

/// Refuse `model` (with its `uncertainty`) if it fails a test of the gate.
pub fn check(model: &DistortionModel, uncertainty: Option<&Uncertainty>, width: u32, height: u32, params: &EstimateParams) -> Result<()> {
    let refuse = |test: &'static str, figure: f64, reason: String| Err(Error::Unreliable { test, figure, reason, model: Box::new(*model), uncertainty: uncertainty.copied() });
    if ![model.k1, model.k2, model.cx, model.cy].iter().all(|v| v.is_finite()) {
        return refuse("non-finite model", f64::NAN, format!("non-finite model (k1 = {}, k2 = {}, centre ({}, {}))", model.k1, model.k2, model.cx, model.cy));
    }
    let (w, h) = (f64::from(width.max(1) - 1), f64::from(height.max(1) - 1));
    if !(0.0..=w).contains(&model.cx) || !(0.0..=h).contains(&model.cy) {
        return refuse("centre outside the image", f64::NAN, format!("centre ({:.1}, {:.1}) outside the {width}x{height} image", model.cx, model.cy));
    }
    if params.max_uncertainty_px.is_some_and(|b| b.is_infinite()) {
        return Ok(());
    }
    let Some(u) = uncertainty else {
        return refuse("uncertainty undefined", f64::NAN, "uncertainty undefined (the lines do not constrain the model)".into());
    };
    match params.max_uncertainty_px {
        None => {
            let floor = MIN_REFUSED_FIELD_UNCERTAINTY * f64::from(width).hypot(f64::from(height));
            if u.field_px > MAX_RELATIVE_FIELD_UNCERTAINTY * u.correction_px && u.field_px > floor {
                return refuse(
                    "field uncertainty",
                    u.field_px,
                    format!(
                        "field uncertainty {:.1} px is {:.2} of the correction ({:.1} px; limit {MAX_RELATIVE_FIELD_UNCERTAINTY} of it, or {floor:.1} px, 1 % of the diagonal): the lines do not determine the correction",
                        u.field_px,
                        u.field_px / u.correction_px,
                        u.correction_px
                    ),
                );
            }
            if let Some(circle) = model.circle {
                // The farthest point of the circle from the distortion centre (the paper's r₁).
                let rim = model.r_max(width, height);
                if model.radial(rim) < rim {
                    return refuse(
                        "pincushion fisheye",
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
                return refuse("centre uncertainty", u.centre_px, format!("centre uncertainty {:.1} px (limit {bound:.1} px)", u.centre_px));
            }
            if u.edge_px > bound {
                return refuse("edge uncertainty", u.edge_px, format!("edge uncertainty {:.1} px (limit {bound:.1} px)", u.edge_px));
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
    const H: u32 = 600; // diagonal 1000 px: the floor is 10 px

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
        assert_eq!(test_of(check(&m, Some(&u(5.0, 100.0)), W, H, &p)), None);
        // Over half the correction and over 1 % of the diagonal: refused, with the figure.
        assert_eq!(test_of(check(&m, Some(&u(60.0, 100.0)), W, H, &p)), Some("field uncertainty"));
        match check(&m, Some(&u(60.0, 100.0)), W, H, &p) {
            Err(Error::Unreliable { figure, reason, .. }) => {
                assert_eq!(figure, 60.0);
                assert!(reason.contains("60.0 px is 0.60 of the correction (100.0 px") && reason.contains("10.0 px, 1 % of the diagonal"), "{reason}");
            }
            other => panic!("{other:?}"),
        }
        // Either condition alone is not enough: a weak lens known to a pixel (over its
        // correction, under the floor), a strong one uncertain by 40 px that is 40 % of it.
        assert_eq!(test_of(check(&m, Some(&u(9.9, 1.0)), W, H, &p)), None);
        assert_eq!(test_of(check(&m, Some(&u(40.0, 100.0)), W, H, &p)), None);
        // No uncertainty: refused; the gate off: nothing but the model's own tests.
        assert_eq!(test_of(check(&m, None, W, H, &p)), Some("uncertainty undefined"));
        let off = EstimateParams { max_uncertainty_px: Some(f64::INFINITY), ..Default::default() };
        assert_eq!(test_of(check(&m, Some(&u(1e6, 1.0)), W, H, &off)), None);
        assert_eq!(test_of(check(&DistortionModel { cx: -1.0, ..m }, None, W, H, &off)), Some("centre outside the image"));
    }

    #[test]
    fn a_given_bound_is_on_the_centre_and_the_edge_themselves() {
        let p = EstimateParams { max_uncertainty_px: Some(450.0), ..Default::default() };
        assert_eq!(test_of(check(&barrel(), Some(&u(5.0, 100.0)), W, H, &p)), Some("centre uncertainty"));
        let p = EstimateParams { max_uncertainty_px: Some(600.0), ..Default::default() };
        assert_eq!(test_of(check(&barrel(), Some(&u(5.0, 100.0)), W, H, &p)), Some("edge uncertainty"));
        let p = EstimateParams { max_uncertainty_px: Some(1000.0), ..Default::default() };
        assert_eq!(test_of(check(&barrel(), Some(&u(900.0, 100.0)), W, H, &p)), None);
    }

    #[test]
    fn a_circular_fisheye_corrected_as_pincushion_is_refused() {
        let p = EstimateParams::default();
        let circle = Some(ImageCircle { x: 400.0, y: 300.0, r: 290.0 });
        let barrel = DistortionModel::from_normalized_within(ModelKind::Division, 2.0, 0.1, 400.0, 300.0, W, H, circle);
        let pincushion = DistortionModel::from_normalized_within(ModelKind::Division, -0.3, 0.0, 400.0, 300.0, W, H, circle);
        let r1 = pincushion.r_max(W, H);
        assert!(pincushion.radial(r1) < r1 && barrel.radial(r1) > r1);
        assert_eq!(test_of(check(&barrel, Some(&u(5.0, 100.0)), W, H, &p)), None);
        assert_eq!(test_of(check(&pincushion, Some(&u(5.0, 100.0)), W, H, &p)), Some("pincushion fisheye"));
        // The same pincushion model over the whole frame (no image circle) is a pincushion lens.
        assert_eq!(test_of(check(&DistortionModel { circle: None, ..pincushion }, Some(&u(5.0, 100.0)), W, H, &p)), None);
    }
}
