//! Keyword arguments to the library's parameters, with the CLI's option names (snake_case) and
//! defaults, mapped as `src/main.rs` maps the options (`EstimationArgs::params`,
//! `OutputArgs::correct_params`).

use pyo3::prelude::*;
use pyo3::types::PyDict;

use straighten::params::{Framing, Interpolation, VoteWeight};
use straighten::{CorrectParams, EstimateParams};

use crate::errors;
use crate::model::parse_kind;

/// The estimation options of `straighten estimate` / `correct`, as keyword arguments.
pub const ESTIMATE_OPTIONS: &[&str] =
    &["canny_high", "canny_low", "p_min", "p_max", "max_distance", "max_angle", "no_centre_opt", "no_center_opt", "vote_weight", "max_uncertainty", "rim_margin"];

/// The library's value of an option from its name (the library's `FromStr`: one spelling for
/// the CLI, the package and the JSON), with the package's message naming every value.
pub fn choice<T: std::str::FromStr + std::fmt::Display>(param: &str, name: &str, all: &[T]) -> PyResult<T> {
    name.parse().map_err(|_| errors::param(format!("invalid parameter {param} = {name:?}: must be {}", straighten::names::quoted_choices(all))))
}

fn number(name: &str, v: &Bound<'_, PyAny>) -> PyResult<f64> {
    if v.is_instance_of::<pyo3::types::PyBool>() {
        return Err(errors::param(format!("invalid parameter {name} = {v}: must be a number")));
    }
    v.extract::<f64>()
        .map_err(|_| errors::param(format!("invalid parameter {name} = {}: must be a number", v.repr().map(|r| r.to_string()).unwrap_or_default())))
}

/// `EstimateParams` from `model` and the keyword arguments; unknown names are refused. Ranges
/// (and NaN) are checked by the library, which names the CLI option.
pub fn estimate_params(model: &str, kwargs: Option<&Bound<'_, PyDict>>) -> PyResult<EstimateParams> {
    let mut p = EstimateParams::default();
    p.model = parse_kind(model)?;
    let Some(kwargs) = kwargs else { return Ok(p) };
    for (k, v) in kwargs.iter() {
        let name: String = k.extract()?;
        match name.as_str() {
            "canny_high" => p.edges.canny_high = number(&name, &v)?,
            "canny_low" => p.edges.canny_low = number(&name, &v)?,
            "p_min" => p.hough.p_min = number(&name, &v)?,
            "p_max" => p.hough.p_max = number(&name, &v)?,
            "max_distance" => p.hough.max_distance_px = number(&name, &v)?,
            "max_angle" => p.hough.max_angle_deg = number(&name, &v)?,
            "no_centre_opt" | "no_center_opt" => {
                let b: bool = v.extract().map_err(|_| errors::param(format!("invalid parameter {name} = {v}: must be True or False")))?;
                if b {
                    p.solver.centre = straighten::CentreStrategy::Fixed;
                }
            }
            "max_uncertainty" => p.max_uncertainty_px = Some(number(&name, &v)?),
            "rim_margin" => p.clean.rim_margin_px = number(&name, &v)?,
            "vote_weight" => {
                let s: String = v.extract().map_err(|_| errors::param(format!("invalid parameter vote_weight = {v}: must be a string")))?;
                p.hough.vote_weight = choice("vote_weight", &s.replace('_', "-"), VoteWeight::ALL)?;
            }
            other => {
                return Err(errors::param(format!("unknown parameter {other:?}: the estimation options are model, {}", ESTIMATE_OPTIONS.join(", "))));
            }
        }
    }
    Ok(p)
}

/// `CorrectParams` from the options of `straighten apply`.
pub fn correct_params(framing: &str, output_size: Option<&Bound<'_, PyAny>>, interpolation: &str) -> PyResult<CorrectParams> {
    let framing = choice("framing", framing, Framing::ALL)?;
    let interpolation = choice("interpolation", interpolation, Interpolation::ALL)?;
    // As the CLI's --output-size WxH: 1x1 to 65535x65535.
    let size = |v: &Bound<'_, PyAny>| -> PyResult<(i64, i64)> {
        match v.extract::<Vec<i64>>() {
            Ok(s) if s.len() == 2 && !v.is_instance_of::<pyo3::types::PyString>() => Ok((s[0], s[1])),
            _ => Err(errors::param(format!("invalid parameter output_size = {v}: must be a (width, height) pair of integers"))),
        }
    };
    let output_size = match output_size.filter(|v| !v.is_none()).map(size).transpose()? {
        None => None,
        Some((w, h)) if (1..=65_535).contains(&w) && (1..=65_535).contains(&h) => Some((w as u32, h as u32)),
        Some((w, h)) => return Err(errors::param(format!("invalid parameter output_size = ({w}, {h}): must be (width, height) between 1 and 65535"))),
    };
    let mut p = CorrectParams::default();
    p.framing = framing;
    p.interpolation = interpolation;
    p.output_size = output_size;
    Ok(p)
}
