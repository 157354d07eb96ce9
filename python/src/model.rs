//! `straighten.Model`: a distortion model, its JSON (the CLI's files), the point maths on the CPU
//! and the OpenCV conversion.

use numpy::ndarray::Array2;
use numpy::{AllowTypeChange, IntoPyArray, PyArray2, PyArrayLikeDyn, PyUntypedArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyTuple;

use straighten::model::ImageCircle;
use straighten::summary::{parse_model, ModelSummary};
use straighten::{DistortionModel, ModelKind};

use crate::errors;

/// A two-parameter radial distortion model (division or polynomial) with its centre, in pixels
/// of the image it belongs to, and that image's size when known.
#[pyclass(frozen, module = "straighten", name = "Model")]
#[derive(Clone, Debug)]
pub struct Model {
    pub model: DistortionModel,
    pub size: Option<(u32, u32)>,
}

pub fn parse_kind(name: &str) -> PyResult<ModelKind> {
    crate::params::choice("model", name, ModelKind::ALL)
}

/// Smallest u > 0 with a u² + b u + 1 = 0 (infinity if none).
fn first_positive_root(a: f64, b: f64) -> f64 {
    if a == 0.0 {
        return if b < 0.0 { -1.0 / b } else { f64::INFINITY };
    }
    let disc = b * b - 4.0 * a;
    if disc < 0.0 {
        return f64::INFINITY;
    }
    let s = disc.sqrt();
    [(-b - s) / (2.0 * a), (-b + s) / (2.0 * a)].into_iter().filter(|&u| u > 0.0).fold(f64::INFINITY, f64::min)
}

/// The radius up to which r̂(r) = r L(r) increases from 0 (where the model is one-to-one): the
/// first zero of dr̂/dr, or for the division model of its denominator, whichever comes first.
/// With u = r², dr̂/dr is 1 + 3k1 u + 5k2 u² (polynomial) or (1 − k1 u − 3k2 u²)/D² with
/// D = 1 + k1 u + k2 u² (division); the same quadratics as Alg. 6.
fn monotonic_radius(m: &DistortionModel) -> f64 {
    let u = match m.kind {
        ModelKind::Polynomial => first_positive_root(5.0 * m.k2, 3.0 * m.k1),
        ModelKind::Division => first_positive_root(m.k2, m.k1).min(first_positive_root(-3.0 * m.k2, -m.k1)),
    };
    u.sqrt()
}

/// The distorted point whose undistorted position is (x, y): the inverse of
/// `DistortionModel::undistort`, on the branch of radii where the model is one-to-one. NaN where
/// no distorted point maps there.
fn distort(m: &DistortionModel, limit: f64, x: f64, y: f64) -> (f64, f64) {
    let (dx, dy) = (x - m.cx, y - m.cy);
    let ru = dx.hypot(dy);
    if !ru.is_finite() {
        return (f64::NAN, f64::NAN);
    }
    if ru == 0.0 {
        return (x, y);
    }
    let hi = if limit.is_finite() {
        // Just inside the first zero, where r̂ is still finite and increasing.
        limit * (1.0 - 1e-12)
    } else {
        let mut hi = ru.max(1.0);
        let mut doublings = 0;
        while m.radial(hi) < ru && doublings < 2000 {
            hi *= 2.0;
            doublings += 1;
        }
        hi
    };
    match m.inverse_radial(ru, ru.min(hi), 0.0, hi) {
        Some(rd) if rd.is_finite() => (m.cx + dx * rd / ru, m.cy + dy * rd / ru),
        _ => (f64::NAN, f64::NAN),
    }
}

fn points(obj: &Bound<'_, PyAny>) -> PyResult<Vec<[f64; 2]>> {
    let arr: PyArrayLikeDyn<'_, f64, AllowTypeChange> =
        obj.extract().map_err(|e: PyErr| errors::param(format!("points must be an N x 2 array of numbers ({e})")))?;
    let shape = arr.shape().to_vec();
    if shape.len() != 2 || shape[1] != 2 {
        return Err(errors::param(format!("points must be an N x 2 array, got shape {shape:?}")));
    }
    let view = arr.as_array();
    Ok(view.rows().into_iter().map(|r| [r[0], r[1]]).collect())
}

fn points_out(py: Python<'_>, pts: Vec<[f64; 2]>) -> PyResult<Bound<'_, PyArray2<f64>>> {
    let n = pts.len();
    let flat: Vec<f64> = pts.into_iter().flatten().collect();
    let a = Array2::from_shape_vec((n, 2), flat).map_err(|e| errors::Error::new_err(format!("internal error in straighten (please report): {e}")))?;
    Ok(a.into_pyarray(py))
}

impl Model {
    /// `{"width", "height", "model": {...}}` (the shape of the CLI's files, which `apply --model`
    /// and `export` read) when the size is known, else the bare model object.
    pub fn summary_json(&self) -> String {
        match self.size {
            Some((w, h)) => serde_json::json!({"width": w, "height": h, "model": ModelSummary::new(&self.model, w, h)}).to_string(),
            None => serde_json::to_string(&self.model).unwrap_or_default(),
        }
    }

    fn need_size(&self, what: &str) -> PyResult<(u32, u32)> {
        self.size.ok_or_else(|| errors::InvalidModel::new_err(format!("{what} needs the image size: give the model a width and a height")))
    }
}

#[pymethods]
impl Model {
    /// Model(type, k1, k2, cx, cy, width=None, height=None, circle=None)
    #[new]
    #[pyo3(signature = (r#type, k1, k2, cx, cy, width=None, height=None, circle=None))]
    #[allow(clippy::too_many_arguments)]
    fn new(r#type: &str, k1: f64, k2: f64, cx: f64, cy: f64, width: Option<u32>, height: Option<u32>, circle: Option<(f64, f64, f64)>) -> PyResult<Self> {
        let kind =
            parse_kind(r#type).map_err(|_| errors::InvalidModel::new_err(format!("invalid model type {type:?}: must be \"division\" or \"polynomial\"")))?;
        for (name, v) in [("k1", k1), ("k2", k2), ("cx", cx), ("cy", cy)] {
            if !v.is_finite() {
                return Err(errors::InvalidModel::new_err(format!("invalid model: {name} is not a finite number")));
            }
        }
        let size = match (width, height) {
            (Some(w), Some(h)) if w > 0 && h > 0 => Some((w, h)),
            (None, None) => None,
            _ => return Err(errors::InvalidModel::new_err("invalid model: give both width and height (positive), or neither")),
        };
        let circle = match circle {
            Some((x, y, r)) if x.is_finite() && y.is_finite() && r.is_finite() && r > 0.0 => Some(ImageCircle { x, y, r }),
            Some((x, y, r)) => {
                return Err(errors::InvalidModel::new_err(format!(
                    "invalid model: circle ({x}, {y}), radius {r}: expected finite numbers and a positive radius"
                )))
            }
            None => None,
        };
        Ok(Model { model: DistortionModel { kind, k1, k2, cx, cy, circle }, size })
    }

    /// Read a model from JSON text: a line of `straighten estimate --json`, a `<stem>.json` file
    /// written by `straighten correct`, or a bare model object {"type", "k1", "k2", "cx", "cy"}.
    #[staticmethod]
    fn from_json(text: &str) -> PyResult<Self> {
        let m = parse_model(text).map_err(errors::to_py)?;
        Ok(Model { model: m.model, size: m.size })
    }

    /// Read a model file written by the CLI (see `from_json`).
    #[staticmethod]
    fn load(path: std::path::PathBuf) -> PyResult<Self> {
        let name = path.display().to_string();
        // Bounded, and only a regular file (a FIFO would block, /dev/zero never end).
        let text = straighten::io::read_text_file(&path).map_err(|e| match e {
            straighten::Error::Io { source, .. } => errors::FileError::new_err(format!("{name}: {}", straighten::io::io_reason(&source))),
            other => errors::prefixed(Some(&name), other),
        })?;
        let m = parse_model(&text).map_err(|e| errors::prefixed(Some(&name), e))?;
        Ok(Model { model: m.model, size: m.size })
    }

    /// The model as JSON: {"width", "height", "model": {the CLI's model object, with p1 and p2}}
    /// when the size is known (a file `straighten apply --model` and `export` read), else a bare
    /// model object. `Model.from_json` reads either.
    fn to_json(&self) -> String {
        self.summary_json()
    }

    /// "division" or "polynomial".
    #[getter]
    fn r#type(&self) -> &'static str {
        self.model.kind.name()
    }
    /// Coefficient of r² (pixels⁻²).
    #[getter]
    fn k1(&self) -> f64 {
        self.model.k1
    }
    /// Coefficient of r⁴ (pixels⁻⁴).
    #[getter]
    fn k2(&self) -> f64 {
        self.model.k2
    }
    /// Distortion centre, x (column).
    #[getter]
    fn cx(&self) -> f64 {
        self.model.cx
    }
    /// Distortion centre, y (row).
    #[getter]
    fn cy(&self) -> f64 {
        self.model.cy
    }
    /// The image circle (x, y, r) the model is defined over (a circular fisheye), or None for
    /// the whole frame.
    #[getter]
    fn circle(&self) -> Option<(f64, f64, f64)> {
        self.model.circle.map(|c| (c.x, c.y, c.r))
    }
    /// Width of the image the model is for, or None.
    #[getter]
    fn width(&self) -> Option<u32> {
        self.size.map(|s| s.0)
    }
    /// Height of the image the model is for, or None.
    #[getter]
    fn height(&self) -> Option<u32> {
        self.size.map(|s| s.1)
    }
    /// Normalised parameter at the furthest point of the image domain (the furthest corner, or
    /// of the image circle; eq. 12/14), or None without the image size.
    #[getter]
    fn p1(&self) -> Option<f64> {
        self.size.map(|(w, h)| self.model.normalized(w, h).0)
    }
    /// Normalised parameter at half that distance, or None without the image size.
    #[getter]
    fn p2(&self) -> Option<f64> {
        self.size.map(|(w, h)| self.model.normalized(w, h).1)
    }

    /// Is the model one-to-one over a width x height image (default: its own size)?
    #[pyo3(signature = (width=None, height=None))]
    fn is_invertible(&self, width: Option<u32>, height: Option<u32>) -> PyResult<bool> {
        let (w, h) = match (width, height) {
            (Some(w), Some(h)) => (w, h),
            (None, None) => self.need_size("is_invertible()")?,
            _ => return Err(errors::param("give both width and height, or neither")),
        };
        Ok(self.model.is_invertible(w, h))
    }

    /// Undistort an N x 2 array of (x, y) pixel positions: where each distorted point lies in
    /// the corrected image's undistorted frame (u = c + (p − c)·L(|p − c|)). CPU, no device.
    fn undistort_points<'py>(&self, py: Python<'py>, pts: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let p = points(pts)?;
        let m = self.model;
        let out = py.detach(move || {
            p.into_iter()
                .map(|[x, y]| {
                    let (u, v) = m.undistort(x, y);
                    [u, v]
                })
                .collect::<Vec<_>>()
        });
        points_out(py, out)
    }

    /// The inverse of `undistort_points`: the distorted positions of undistorted points, on the
    /// range of radii where the model is one-to-one; NaN where no distorted point maps there.
    fn distort_points<'py>(&self, py: Python<'py>, pts: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let p = points(pts)?;
        let m = self.model;
        let out = py.detach(move || {
            let limit = monotonic_radius(&m);
            p.into_iter()
                .map(|[x, y]| {
                    let (u, v) = distort(&m, limit, x, y);
                    [u, v]
                })
                .collect::<Vec<_>>()
        });
        points_out(py, out)
    }

    /// OpenCV's rational model fitted to this one (what `straighten export --to opencv`
    /// writes): a tuple (K, dist) of a 3 x 3 camera matrix and 8 coefficients (k1, k2, p1, p2,
    /// k3, k4, k5, k6) for cv2.undistort(image, K, dist). `focal` in pixels defaults to 1.2 x
    /// the larger image side. Needs the image size.
    #[pyo3(signature = (focal=None))]
    fn to_opencv<'py>(&self, py: Python<'py>, focal: Option<f64>) -> PyResult<Bound<'py, PyTuple>> {
        let (w, h) = self.need_size("to_opencv()")?;
        let m = self.model;
        let cam = py.detach(move || straighten::export::opencv_camera(&m, w, h, focal)).map_err(errors::to_py)?;
        let k = Array2::from_shape_fn((3, 3), |(i, j)| cam.camera_matrix[i][j]).into_pyarray(py);
        let d = cam.distortion.to_vec().into_pyarray(py);
        PyTuple::new(py, [k.into_any(), d.into_any()])
    }

    fn __eq__(&self, other: &Bound<'_, PyAny>) -> bool {
        other.cast::<Model>().is_ok_and(|o| o.get().model == self.model && o.get().size == self.size)
    }

    fn __repr__(&self) -> String {
        let m = &self.model;
        let size = self.size.map_or(String::new(), |(w, h)| format!(", width={w}, height={h}"));
        format!("Model(type={:?}, k1={:e}, k2={:e}, cx={}, cy={}{size})", m.kind.name(), m.k1, m.k2, m.cx, m.cy)
    }
}
