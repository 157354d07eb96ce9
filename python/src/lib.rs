//! Python bindings of straighten (PyO3): the native module `straighten._straighten`, which the
//! package `straighten` re-exports. Everything goes through the library's public API, so the
//! numbers and pixels are the CLI's.

mod corrector;
mod errors;
mod image;
mod model;
mod params;

use pyo3::prelude::*;

/// Read an image file as the CLI reads it (EXIF orientation applied) into a numpy array of its
/// own type: H x W (grey), H x W x 2 (grey and alpha), x 3 (RGB) or x 4 (RGBA); uint8, uint16 or
/// float32.
#[pyfunction]
fn read_image<'py>(py: Python<'py>, path: std::path::PathBuf) -> PyResult<Bound<'py, PyAny>> {
    let (img, _) = py.detach(move || errors::guarded(move || image::Source::Path(path).decode()))?;
    image::to_array(py, img, None)
}

#[pymodule]
#[pyo3(name = "_straighten")]
fn straighten_module(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add_class::<corrector::Corrector>()?;
    m.add_class::<corrector::Estimate>()?;
    m.add_class::<model::Model>()?;
    m.add_function(wrap_pyfunction!(read_image, m)?)?;
    m.add("Error", py.get_type::<errors::Error>())?;
    m.add("NoAdapter", py.get_type::<errors::NoAdapter>())?;
    m.add("DeviceError", py.get_type::<errors::DeviceError>())?;
    m.add("GpuError", py.get_type::<errors::GpuError>())?;
    m.add("DeviceLost", py.get_type::<errors::DeviceLost>())?;
    m.add("TooLarge", py.get_type::<errors::TooLarge>())?;
    m.add("TooSmall", py.get_type::<errors::TooSmall>())?;
    m.add("InvalidParameter", py.get_type::<errors::InvalidParameter>())?;
    m.add("EstimationFailed", py.get_type::<errors::EstimationFailed>())?;
    m.add("NoLinesFound", py.get_type::<errors::NoLinesFound>())?;
    m.add("Unreliable", py.get_type::<errors::Unreliable>())?;
    m.add("NotInvertible", py.get_type::<errors::NotInvertible>())?;
    m.add("InvalidModel", py.get_type::<errors::InvalidModel>())?;
    m.add("DecodeError", py.get_type::<errors::DecodeError>())?;
    m.add("FileError", py.get_type::<errors::FileError>())?;
    m.add("InvalidImage", py.get_type::<errors::InvalidImage>())?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
