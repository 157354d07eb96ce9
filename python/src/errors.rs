//! The Python exceptions: one per kind of the library's `straighten::Error`, all subclasses of
//! `straighten.Error`, plus `InvalidImage` for arrays the bindings cannot take.

use pyo3::create_exception;
use pyo3::exceptions::PyException;
use pyo3::{PyErr, PyResult};

create_exception!(straighten, Error, PyException, "Base class of every error raised by straighten.");
create_exception!(straighten, NoAdapter, Error, "No GPU adapter (or software driver such as lavapipe) was found.");
create_exception!(straighten, DeviceError, Error, "The device could not be created from the adapter.");
create_exception!(straighten, GpuError, Error, "The GPU reported an error (validation, out of memory) while running a stage.");
create_exception!(straighten, DeviceLost, Error, "The GPU device was lost; create a new Corrector.");
create_exception!(straighten, TooLarge, Error, "The image exceeds a limit of the adapter.");
create_exception!(straighten, TooSmall, Error, "The image is too small to hold any line (at least 8x8 pixels are needed).");
create_exception!(straighten, InvalidParameter, Error, "A parameter is unknown, of the wrong type, or out of its range.");
create_exception!(straighten, EstimationFailed, Error, "The estimate could not be made: too few edges, lines or points.");
create_exception!(straighten, NoLinesFound, EstimationFailed, "No edges or no lines were found in the image (a subclass of EstimationFailed).");
create_exception!(
    straighten,
    Unreliable,
    EstimationFailed,
    "The estimate was made but the gate refused it (a subclass of EstimationFailed): the message names the test and the figure, as the CLI's."
);
create_exception!(straighten, NotInvertible, Error, "The model is not one-to-one over the image, so it cannot be inverted.");
create_exception!(straighten, InvalidModel, Error, "A model (JSON text, file or object) is invalid or does not fit the image.");
create_exception!(straighten, DecodeError, Error, "An image file could not be read or decoded (including a missing file).");
create_exception!(straighten, FileError, Error, "A file could not be read or written.");
create_exception!(
    straighten,
    InvalidImage,
    Error,
    "An array that is not an image straighten can take: wrong dtype, shape or memory layout, or non-finite pixels."
);

/// The Python exception of a library error. Kinds added to the library later (its error enum is
/// `#[non_exhaustive]`) become `straighten.Error` until they are given a class here.
pub fn to_py(e: straighten::Error) -> PyErr {
    prefixed(None, e)
}

/// [`to_py`], the message prefixed with the file it is about (as the CLI prints it).
pub fn prefixed(file: Option<&str>, e: straighten::Error) -> PyErr {
    use straighten::Error as E;
    let msg = match file {
        Some(f) => format!("{f}: {e}"),
        None => e.to_string(),
    };
    match &e {
        E::NoAdapter { .. } | E::NoDevice { .. } => NoAdapter::new_err(msg),
        E::DeviceCreation { .. } => DeviceError::new_err(msg),
        E::Gpu { .. } => GpuError::new_err(msg),
        E::DeviceLost { .. } => DeviceLost::new_err(msg),
        E::TooLarge { .. } | E::ImageTooLarge { .. } | E::CorrectionTooLarge { .. } | E::OutOfMemory { .. } => TooLarge::new_err(msg),
        E::TooSmall { .. } => TooSmall::new_err(msg),
        E::InvalidParameter { .. } => InvalidParameter::new_err(msg),
        E::EstimationFailed { reason } if reason == "no lines found" || reason == "no edges found" => NoLinesFound::new_err(msg),
        E::EstimationFailed { .. } => EstimationFailed::new_err(msg),
        E::Unreliable { .. } => Unreliable::new_err(msg),
        E::NotInvertible { .. } => NotInvertible::new_err(msg),
        E::InvalidModel { .. } => InvalidModel::new_err(msg),
        E::Decode { .. } | E::Image(_) => DecodeError::new_err(msg),
        E::Io { .. } | E::NotRegular { .. } | E::FileTooLarge { .. } => FileError::new_err(msg),
        _ => Error::new_err(msg),
    }
}

/// `straighten.InvalidParameter` with a message.
pub fn param(msg: impl Into<String>) -> PyErr {
    InvalidParameter::new_err(msg.into())
}

/// `straighten.InvalidImage` with a message.
pub fn image(msg: impl Into<String>) -> PyErr {
    InvalidImage::new_err(msg.into())
}

/// Run library work (with the interpreter detached), turning a panic, which would be a bug, into
/// `straighten.Error` rather than letting it reach Python as a `PanicException`. (A `PyErr` is
/// made lazily and needs no interpreter.)
pub fn guarded<T>(f: impl FnOnce() -> PyResult<T>) -> PyResult<T> {
    std::panic::catch_unwind(std::panic::AssertUnwindSafe(f)).unwrap_or_else(|p| {
        let what = p.downcast_ref::<&str>().map(|s| s.to_string()).or_else(|| p.downcast_ref::<String>().cloned()).unwrap_or_default();
        Err(Error::new_err(format!("internal error in straighten (please report): {what}")))
    })
}
