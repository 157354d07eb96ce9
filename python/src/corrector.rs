//! `straighten.Corrector` (one device, reused) and `straighten.Estimate`.

use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

use straighten::summary::EstimateSummary;
use straighten::{BackendChoice, GradientChoice, RemapChoice, VoterChoice};

use crate::errors;
use crate::image::{to_array, Source};
use crate::model::Model;
use crate::params::{correct_params, estimate_params};

/// The `input` of the JSON of an estimate made from an array (the CLI's is the file name).
const ARRAY_INPUT: &str = "<array>";

fn backend(name: &str) -> PyResult<BackendChoice> {
    // "auto" is the library's choice (WGPU_BACKEND included), as the CLI's.
    crate::params::choice("backend", name, BackendChoice::ALL)
}

fn voter(name: &str) -> PyResult<VoterChoice> {
    crate::params::choice("voter", name, VoterChoice::ALL)
}

/// Estimates and corrects lens distortion on one device (GPU, or lavapipe on the CPU), created
/// once and reused. Thread-safe: one Corrector may serve several Python threads at once; the
/// interpreter lock is released while it works.
#[pyclass(frozen, module = "straighten", name = "Corrector")]
pub struct Corrector {
    inner: straighten::Corrector,
}

/// The result of `Corrector.estimate`.
#[pyclass(frozen, module = "straighten", name = "Estimate")]
pub struct Estimate {
    inner: straighten::Estimate,
    input: Option<String>,
}

/// The model argument of `correct`: a `Model` or an `Estimate`.
fn model_arg(obj: &Bound<'_, PyAny>) -> PyResult<Model> {
    if let Ok(m) = obj.cast::<Model>() {
        return Ok(m.get().clone());
    }
    if let Ok(e) = obj.cast::<Estimate>() {
        return Ok(e.get().model());
    }
    Err(errors::InvalidModel::new_err("the model must be a straighten.Model or a straighten.Estimate (read CLI files with Model.load or Model.from_json)"))
}

#[pymethods]
impl Corrector {
    /// Corrector(backend="auto", voter="auto", remap="auto", gradient="auto")
    #[new]
    #[pyo3(signature = (backend="auto", voter="auto", remap="auto", gradient="auto"))]
    fn new(py: Python<'_>, backend: &str, voter: &str, remap: &str, gradient: &str) -> PyResult<Self> {
        let (choice, voter) = (self::backend(backend)?, self::voter(voter)?);
        let remap: RemapChoice = crate::params::choice("remap", remap, RemapChoice::ALL)?;
        let gradient: GradientChoice = crate::params::choice("gradient", gradient, GradientChoice::ALL)?;
        let inner = py.detach(|| {
            errors::guarded(|| {
                straighten::Corrector::with_choices(choice, voter, remap, gradient).map_err(errors::to_py)
            })
        })?;
        Ok(Corrector { inner })
    }

    /// The adapter, as `straighten -v` prints it ("none (no device: …)" without one).
    #[getter]
    fn adapter(&self) -> String {
        self.inner.describe()
    }

    /// True on a CPU adapter (lavapipe, llvmpipe, WARP) or without a device (`backend="cpu"`,
    /// or "auto" on a machine without a GPU).
    #[getter]
    fn is_cpu(&self) -> bool {
        self.inner.is_cpu()
    }

    /// True when the correction runs natively on the CPU (`remap="auto"` on a CPU adapter, or
    /// `remap="cpu"`).
    #[getter]
    fn native_remap(&self) -> bool {
        self.inner.native_remap()
    }

    /// True when the Gaussian and the gradient run natively on the CPU (`gradient="auto"` on a
    /// CPU adapter, or `gradient="cpu"`).
    #[getter]
    fn native_gradient(&self) -> bool {
        self.inner.native_gradient()
    }

    /// Estimate the distortion model of an image.
    ///
    /// `image`: a numpy array (H x W grey, H x W x 2 grey and alpha, H x W x 3 RGB or H x W x 4
    /// RGBA; uint8, uint16 or float32 in [0, 1]; C-contiguous) or a path. `model`: "division" or
    /// "polynomial". `params`: the CLI's estimation options with their defaults, canny_high=0.8,
    /// canny_low=0.7, p_min=0.0, p_max=3.0, max_distance=3.0, max_angle=10.0,
    /// no_center_opt=False, vote_weight="distance-and-angle".
    #[pyo3(signature = (image, model="division", **params))]
    fn estimate(&self, py: Python<'_>, image: &Bound<'_, PyAny>, model: &str, params: Option<&Bound<'_, PyDict>>) -> PyResult<Estimate> {
        let p = estimate_params(model, params)?;
        let src = Source::from_py(image)?;
        let input = src.name();
        let name = input.clone();
        let inner = &self.inner;
        let e = py.detach(move || {
            errors::guarded(move || {
                let (img, _) = src.decode()?;
                inner.estimate(&img, &p).map_err(|e| errors::prefixed(name.as_deref(), e))
            })
        })?;
        Ok(Estimate { inner: e, input })
    }

    /// Correct an image with a model (a Model or an Estimate), as `straighten apply`: the result
    /// has the input's dtype, channels and shape (float32 is resampled at 16 bits). `framing`:
    /// "authors", "same", "fit" or "fill"; `output_size`: (width, height), default the input's;
    /// `interpolation`: "bilinear", "bicubic", "lanczos3" or "nearest".
    #[pyo3(signature = (image, model, framing="authors", output_size=None, interpolation="bilinear"))]
    fn correct<'py>(
        &self,
        py: Python<'py>,
        image: &Bound<'py, PyAny>,
        model: &Bound<'py, PyAny>,
        framing: &str,
        output_size: Option<&Bound<'py, PyAny>>,
        interpolation: &str,
    ) -> PyResult<Bound<'py, PyAny>> {
        let m = model_arg(model)?;
        let params = correct_params(framing, output_size, interpolation)?;
        let src = Source::from_py(image)?;
        let name = src.name();
        let inner = &self.inner;
        let (out, layout) = py.detach(move || {
            errors::guarded(move || {
                let (img, layout) = src.decode()?;
                let (w, h) = (img.width(), img.height());
                if let Some((mw, mh)) = m.size {
                    if (mw, mh) != (w, h) {
                        let what = name.as_deref().map_or(String::new(), |n| format!("{n}: "));
                        return Err(errors::InvalidModel::new_err(format!("{what}the model was estimated on a {mw}x{mh} image, this one is {w}x{h}")));
                    }
                }
                let out = inner.correct(&img, &m.model, &params).map_err(|e| errors::prefixed(name.as_deref(), e))?;
                Ok((out, layout))
            })
        })?;
        to_array(py, out, layout)
    }

    fn __repr__(&self) -> String {
        format!("Corrector(adapter={:?})", self.adapter())
    }
}

impl Estimate {
    fn model(&self) -> Model {
        Model { model: self.inner.model, size: Some((self.inner.width, self.inner.height)) }
    }

    fn json(&self, input: Option<&str>) -> String {
        let name = input.or(self.input.as_deref()).unwrap_or(ARRAY_INPUT);
        serde_json::to_string(&EstimateSummary::new(name, &self.inner)).unwrap_or_default()
    }

    fn dict<'py>(&self, py: Python<'py>, input: Option<&str>) -> PyResult<Bound<'py, PyAny>> {
        py.import("json")?.call_method1("loads", (self.json(input),))
    }

    /// The JSON's object `key`, or None where the JSON leaves it out.
    fn json_field<'py>(&self, py: Python<'py>, key: &str) -> PyResult<Option<Bound<'py, PyAny>>> {
        Ok(self.dict(py, None)?.get_item(key).ok().filter(|v| !v.is_none()))
    }
}

#[pymethods]
impl Estimate {
    /// The distortion model (with the image size).
    #[getter(model)]
    fn get_model(&self) -> Model {
        self.model()
    }
    /// Image width.
    #[getter]
    fn width(&self) -> u32 {
        self.inner.width
    }
    /// Image height.
    #[getter]
    fn height(&self) -> u32 {
        self.inner.height
    }
    /// The detected lines: one N x 2 float64 array of (x, y) points in the input image per line.
    #[getter]
    fn lines<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyList>> {
        let arrays = self
            .inner
            .lines
            .iter()
            .map(|l| {
                let flat: Vec<f64> = l.original.iter().flat_map(|p| [p.x, p.y]).collect();
                numpy::ndarray::Array2::from_shape_vec((l.original.len(), 2), flat)
                    .map(|a| numpy::IntoPyArray::into_pyarray(a, py))
                    .map_err(|e| errors::Error::new_err(format!("internal error in straighten (please report): {e}")))
            })
            .collect::<PyResult<Vec<_>>>()?;
        PyList::new(py, arrays)
    }
    /// Number of points on the lines.
    #[getter]
    fn points(&self) -> usize {
        self.inner.point_count()
    }
    /// Mean squared distance from the corrected points to their lines (Alg. 5), pixels².
    #[getter]
    fn error(&self) -> f64 {
        self.inner.error
    }
    /// Normalised distortion parameter of the best slice of the first Hough call.
    #[getter]
    fn hough_p(&self) -> f64 {
        self.inner.report.first_p
    }
    /// The slice the model was refined from when it is not `hough_p` (the top of the range, where
    /// the first call's v_i was as high), else None: the JSON's `start_p`.
    #[getter]
    fn start_p(&self) -> Option<f64> {
        self.inner.report.start_p()
    }
    /// Where the model from the best slice was refused for its shape and the one from `start_p`
    /// kept: the JSON's `refused_start` (the first model's `test` and `figure`, and `p`), else
    /// None.
    #[getter]
    fn refused_start<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyAny>>> {
        self.json_field(py, "refused_start")
    }
    /// Where the model's centre was held at the image centre (or the image circle's) because the
    /// optimised one was not significantly elsewhere: the JSON's `centre_fallback` (the optimised
    /// centre `cx`, `cy`, its distance `significance` in sigma and the `limit`), else None.
    #[getter]
    fn centre_fallback<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyAny>>> {
        self.json_field(py, "centre_fallback")
    }
    /// The thin frame or band found around the picture, whose rim's edge points were dropped:
    /// the JSON's `frame` (the picture's `x0`, `y0`, `x1`, `y1`, its framed `sides` and the
    /// `dropped_points`), else None.
    #[getter]
    fn frame<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyAny>>> {
        self.json_field(py, "frame")
    }
    /// Rounds of the iterative optimisation.
    #[getter]
    fn rounds(&self) -> u32 {
        self.inner.report.rounds
    }
    /// The file the estimate was made from, or None for an array.
    #[getter]
    fn input(&self) -> Option<String> {
        self.input.clone()
    }
    /// The "uncertainty" object of the CLI's JSON where the library computes one, else None.
    #[getter]
    fn uncertainty<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyAny>>> {
        self.json_field(py, "uncertainty")
    }

    /// The JSON of `straighten estimate --json` for this image, through the same library code;
    /// `input` (default: the path given, or "<array>") is its "input" field.
    #[pyo3(signature = (input=None))]
    fn to_json(&self, input: Option<&str>) -> String {
        self.json(input)
    }

    /// `to_json()` as a dict.
    #[pyo3(signature = (input=None))]
    fn to_dict<'py>(&self, py: Python<'py>, input: Option<&str>) -> PyResult<Bound<'py, PyAny>> {
        self.dict(py, input)
    }

    fn __repr__(&self) -> String {
        let (p1, p2) = self.inner.normalized();
        format!(
            "Estimate({} lines, {} points, {} p1={:.4} p2={:.4}, centre=({:.1}, {:.1}), error={:.3})",
            self.inner.lines.len(),
            self.inner.point_count(),
            self.inner.model.kind,
            p1,
            p2,
            self.inner.model.cx,
            self.inner.model.cy,
            self.inner.error
        )
    }
}
