//! The gate on an estimate (not in the paper): a model that is implausible is refused with the
//! test and the figure that failed, rather than returned, so that an unattended batch never
//! writes a grotesque correction. The tests, in order: every coefficient finite; the distortion
//! centre inside the image; the uncertainty ([`crate::uncertainty`]) defined, and its centre and
//! edge figures within `max_uncertainty_px`, by default 2 % of the image diagonal for the centre
//! and 30 % for the edge. By default the centre is refused only when its uncertainty also moves
//! the corrected edge by more than its bound (`Uncertainty::centre_field_px`): the 13 views of
//! a real 640×480 camera with a weak distortion (`opencv_left/`) have centres uncertain by
//! 17–280 px that move the correction by less than 8 px, and true field errors of 0.2–2.7 px;
//! the centre bound alone refused all of them. The edge's default is wider because strong corrections are uncertain
//! at the corners without being wrong: `examples/building.png`, whose corners move ninefold, has
//! an edge uncertainty of 12 % of its diagonal (25 % at half its size) and a centre within 1 px of
//! the authors'. On the
//! accuracy benchmark (`docs/accuracy.md`) these defaults refuse every sparse scene whose estimate
//! is grotesque.

use crate::error::{Error, Result};
use crate::model::DistortionModel;
use crate::params::EstimateParams;
use crate::uncertainty::Uncertainty;

/// The default bound on the centre's uncertainty, as a fraction of the image diagonal.
pub const DEFAULT_MAX_CENTRE_UNCERTAINTY: f64 = 0.02;
/// The default bound on the edge's uncertainty, as a fraction of the image diagonal.
pub const DEFAULT_MAX_EDGE_UNCERTAINTY: f64 = 0.3;

/// The bounds (centre, edge) on the uncertainties for a `width`×`height` image, in pixels.
pub fn max_uncertainty_px(params: &EstimateParams, width: u32, height: u32) -> (f64, f64) {
    let diagonal = f64::from(width).hypot(f64::from(height));
    match params.max_uncertainty_px {
        Some(b) => (b, b),
        None => (DEFAULT_MAX_CENTRE_UNCERTAINTY * diagonal, DEFAULT_MAX_EDGE_UNCERTAINTY * diagonal),
    }
}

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
    let (centre_bound, edge_bound) = max_uncertainty_px(params, width, height);
    if centre_bound.is_infinite() && edge_bound.is_infinite() {
        return Ok(());
    }
    let Some(u) = uncertainty else {
        return refuse("uncertainty undefined", f64::NAN, "uncertainty undefined (the lines do not constrain the model)".into());
    };
    // By default a centre is refused as uncertain only if its uncertainty also moves the
    // correction by more than the bound: a weak distortion hardly depends on its centre. A bound
    // the caller gives is on the centre itself, as documented for --max-uncertainty.
    if params.max_uncertainty_px.is_none() {
        if u.centre_px > centre_bound && u.centre_field_px > centre_bound {
            return refuse(
                "centre uncertainty",
                u.centre_field_px,
                format!("centre uncertainty {:.1} px moves the correction by {:.1} px (limit {centre_bound:.1} px)", u.centre_px, u.centre_field_px),
            );
        }
    } else if u.centre_px > centre_bound {
        return refuse("centre uncertainty", u.centre_px, format!("centre uncertainty {:.1} px (limit {centre_bound:.1} px)", u.centre_px));
    }
    if u.edge_px > edge_bound {
        return refuse("edge uncertainty", u.edge_px, format!("edge uncertainty {:.1} px (limit {edge_bound:.1} px)", u.edge_px));
    }
    Ok(())
}
