//! The JSON form of an estimate (one object per image), and reading a model back from it.

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::estimate::{CentreFallback, Estimate, RefusedStart};
use crate::model::{DistortionModel, ImageCircle, ModelKind};
use crate::uncertainty::Uncertainty;

/// A model with its normalised parameters (eq. 12–15) for the image it belongs to.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ModelSummary {
    /// `"division"` or `"polynomial"`.
    #[serde(rename = "type")]
    pub kind: ModelKind,
    /// Coefficient of r² (pixels⁻²).
    pub k1: f64,
    /// Coefficient of r⁴ (pixels⁻⁴).
    pub k2: f64,
    /// Distortion centre x.
    pub cx: f64,
    /// Distortion centre y.
    pub cy: f64,
    /// Normalised parameter at the furthest point of the image domain (the furthest corner, or
    /// of the image circle).
    pub p1: f64,
    /// Normalised parameter at half that distance.
    pub p2: f64,
    /// The image circle the model is defined over (a circular fisheye); absent for the whole
    /// frame.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub circle: Option<ImageCircle>,
}

impl ModelSummary {
    /// Summarise `model` for a `width`×`height` image.
    pub fn new(model: &DistortionModel, width: u32, height: u32) -> Self {
        let (p1, p2) = model.normalized(width, height);
        ModelSummary { kind: model.kind, k1: model.k1, k2: model.k2, cx: model.cx, cy: model.cy, p1, p2, circle: model.circle }
    }

    /// The model itself.
    pub fn model(&self) -> DistortionModel {
        DistortionModel { kind: self.kind, k1: self.k1, k2: self.k2, cx: self.cx, cy: self.cy, circle: self.circle }
    }
}

/// One image's estimate, as `straighten estimate --json` prints it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EstimateSummary {
    /// The input file.
    pub input: String,
    /// Image width.
    pub width: u32,
    /// Image height.
    pub height: u32,
    /// The model.
    pub model: ModelSummary,
    /// Number of lines.
    pub lines: usize,
    /// Number of points on the lines.
    pub points: usize,
    /// Mean squared distance from the corrected points to their lines (Alg. 5).
    pub error: f64,
    /// One-sigma standard errors of the centre and of the farthest corner's corrected position,
    /// in pixels ([`crate::uncertainty`]); absent when undefined.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub uncertainty: Option<Uncertainty>,
    /// Normalised distortion parameter of the best slice of the first Hough call.
    pub hough_p: f64,
    /// The slice Alg. 5's model was refined from, when it is not `hough_p`: the top of the range,
    /// where the first call's v_i was as high ([`crate::estimate::TopStart`]), or where the model
    /// from `hough_p` was refused (`refused_start`).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub start_p: Option<f64>,
    /// The model refined from `hough_p` was refused for its shape, and the one from `start_p`
    /// kept: that refusal's test and figure ([`crate::estimate::RefusedStart`]); absent otherwise.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub refused_start: Option<RefusedStart>,
    /// Where the model's centre was held at the start of Alg. 5 (the image centre, or the image
    /// circle's) because the optimised centre was not significantly elsewhere: that centre and
    /// its significance ([`crate::estimate::CentreFallback`]); absent when the optimised centre
    /// was kept.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub centre_fallback: Option<CentreFallback>,
    /// The thin frame or band found around the picture, whose rim's edge points were dropped
    /// ([`crate::frame::FrameReport`]); absent when none was.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub frame: Option<crate::frame::FrameReport>,
    /// Rounds of the iterative optimisation.
    pub rounds: u32,
    /// Files written for this image, if any.
    #[serde(skip_serializing_if = "Vec::is_empty", default)]
    pub outputs: Vec<String>,
}

impl EstimateSummary {
    /// Summarise an estimate of `input`.
    pub fn new(input: &str, e: &Estimate) -> Self {
        EstimateSummary {
            input: input.to_string(),
            width: e.width,
            height: e.height,
            model: ModelSummary::new(&e.model, e.width, e.height),
            lines: e.lines.len(),
            points: e.point_count(),
            error: e.error,
            uncertainty: e.uncertainty,
            hough_p: e.report.first_p,
            start_p: e.report.start_p(),
            refused_start: e.report.refused_start.clone(),
            centre_fallback: e.report.centre_fallback,
            frame: e.report.frame.clone(),
            rounds: e.report.rounds,
            outputs: Vec::new(),
        }
    }
}

/// The JSON line of an image that failed.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FailureSummary {
    /// The input file.
    pub input: String,
    /// Always true.
    pub failed: bool,
    /// Why, in one line.
    pub reason: String,
}

/// A model read from a file: the model and, when the file says so, the image size it is for.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ModelFile {
    /// The model.
    pub model: DistortionModel,
    /// `(width, height)` of the image it was estimated on, if recorded.
    pub size: Option<(u32, u32)>,
}

#[derive(Deserialize)]
struct ModelOnly {
    #[serde(rename = "type")]
    kind: ModelKind,
    k1: f64,
    k2: f64,
    cx: f64,
    cy: f64,
    #[serde(default)]
    circle: Option<ImageCircle>,
}

/// The largest image side a model file may record, in pixels (the CLI's bound on sizes).
pub const MAX_SIDE: u32 = 65_535;

/// Parse a model file: either the JSON of an estimate (with a `"model"` object, and `"width"`
/// and `"height"`) or a bare model object `{"type", "k1", "k2", "cx", "cy"}`, with the image
/// circle `"circle": {"x", "y", "r"}` of a circular fisheye if the model has one. p1 and p2, if
/// present, are ignored (k1 and k2 define the model).
pub fn parse_model(text: &str) -> Result<ModelFile> {
    let bad = |reason: String| Error::InvalidModel { reason };
    let value: serde_json::Value = serde_json::from_str(text).map_err(|e| bad(format!("not JSON ({e})")))?;
    let obj = value.as_object().ok_or_else(|| bad("expected a JSON object".into()))?;
    if obj.get("failed").and_then(|v| v.as_bool()) == Some(true) {
        return Err(bad("the file records a failed estimate".into()));
    }
    let (model_value, size) = match obj.get("model") {
        Some(m) => {
            // The image size, when recorded, must be one: a whole number of pixels from 1 to
            // MAX_SIDE each (a width of 0, −5, 1.5 or 2³⁷ was dropped silently by `apply` and
            // exported as `image_width: 0`).
            let side = |name: &str| -> Result<Option<u32>> {
                match obj.get(name) {
                    None => Ok(None),
                    Some(v) => v.as_u64().filter(|n| (1..=u64::from(MAX_SIDE)).contains(n)).map(|n| Some(n as u32)).ok_or_else(|| {
                        bad(format!("{name} {v}: expected a whole number of pixels from 1 to {MAX_SIDE}"))
                    }),
                }
            };
            let (w, h) = (side("width")?, side("height")?);
            if w.is_some() != h.is_some() {
                return Err(bad("width and height: expected both or neither".into()));
            }
            (m.clone(), w.zip(h))
        }
        None => (value.clone(), None),
    };
    let m: ModelOnly = serde_json::from_value(model_value).map_err(|e| bad(e.to_string()))?;
    for (name, v) in [("k1", m.k1), ("k2", m.k2), ("cx", m.cx), ("cy", m.cy)] {
        if !v.is_finite() {
            return Err(bad(format!("{name} is not a finite number")));
        }
    }
    if let Some(c) = m.circle {
        if !(c.x.is_finite() && c.y.is_finite() && c.r.is_finite() && c.r > 0.0) {
            return Err(bad(format!("circle ({}, {}), radius {}: expected finite numbers and a positive radius", c.x, c.y, c.r)));
        }
    }
    Ok(ModelFile { model: DistortionModel { kind: m.kind, k1: m.k1, k2: m.k2, cx: m.cx, cy: m.cy, circle: m.circle }, size })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A recorded image size must be one (issue 20, item 14): 0, a negative, a fraction or more
    /// than 65535 pixels is an error naming the key, as is a width without a height.
    #[test]
    fn a_recorded_size_must_be_a_size() {
        let file = |w: &str, h: &str| format!(r#"{{"width": {w}, "height": {h}, "model": {{"type": "division", "k1": -1e-7, "k2": 0, "cx": 50, "cy": 25}}}}"#);
        assert_eq!(parse_model(&file("100", "50")).map(|m| m.size).ok(), Some(Some((100, 50))));
        for (w, h, key) in [("0", "50", "width 0"), ("-5", "50", "width -5"), ("1.5", "50", "width 1.5"), ("137438953472", "50", "width 137438953472"), ("100", "65536", "height 65536")] {
            let e = parse_model(&file(w, h)).err().map(|e| e.to_string()).unwrap_or_default();
            assert!(e.contains(key) && e.contains("from 1 to 65535"), "{w}x{h}: {e}");
        }
        let one = r#"{"width": 100, "model": {"type": "division", "k1": -1e-7, "k2": 0, "cx": 50, "cy": 25}}"#;
        assert!(parse_model(one).is_err());
    }

    #[test]
    fn model_files_parse_both_shapes_and_reject_bad_ones() {
        let bare = r#"{"type": "division", "k1": -1e-6, "k2": 0.0, "cx": 10, "cy": 20}"#;
        let m = parse_model(bare).unwrap();
        assert_eq!(m.model.kind, ModelKind::Division);
        assert_eq!(m.size, None);
        let full = r#"{"input": "a.png", "width": 100, "height": 50, "model": {"type": "polynomial", "k1": 1e-7, "k2": 1e-12, "cx": 50, "cy": 25, "p1": 0.1, "p2": 0.01}, "lines": 3, "points": 100, "error": 0.5}"#;
        let m = parse_model(full).unwrap();
        assert_eq!(m.model.kind, ModelKind::Polynomial);
        assert_eq!(m.size, Some((100, 50)));
        for bad in [
            "",
            "[]",
            "{",
            r#"{"type": "fisheye", "k1": 0, "k2": 0, "cx": 0, "cy": 0}"#,
            r#"{"type": "division", "k1": "x", "k2": 0, "cx": 0, "cy": 0}"#,
            r#"{"type": "division", "k2": 0, "cx": 0, "cy": 0}"#,
            r#"{"input": "a.png", "failed": true, "reason": "no lines found"}"#,
            r#"{"type": "division", "k1": 1e999, "k2": 0, "cx": 0, "cy": 0}"#,
        ] {
            assert!(matches!(parse_model(bad), Err(Error::InvalidModel { .. })), "{bad}");
        }
    }
}
