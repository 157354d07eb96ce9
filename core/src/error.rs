//! Errors returned by the library.

use std::path::PathBuf;

/// Result alias used throughout the crate.
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// Everything that can go wrong while estimating or correcting.
///
/// Each variant carries enough context to print a one-line message that names the cause; the
/// CLI prefixes it with the file it was working on.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// No wgpu adapter could be found for the requested backends.
    #[error(
        "no GPU adapter found (tried {backends}): install the GPU's driver, or Mesa's software \
         drivers, which run on the CPU: `apt-get install mesa-vulkan-drivers` (Vulkan) or \
         `apt-get install libegl1 libgl1-mesa-dri` (OpenGL, `--backend gl`)"
    )]
    NoAdapter {
        /// The backends that were searched, as text.
        backends: String,
    },
    /// A GPU stage was asked of a `straighten::Corrector` that has no device: one made without a backend (`BackendChoice::Cpu`, or `Auto` on a machine without a
    /// GPU), where every stage runs natively on the CPU.
    #[error(
        "{what} needs a device, and this corrector has none (every stage runs on the CPU): choose \
         a backend (`--backend vulkan` or `--backend gl` on a machine without a GPU, Mesa's \
         lavapipe or llvmpipe)"
    )]
    NoDevice {
        /// What needed the device.
        what: &'static str,
    },
    /// The device could not be created from the adapter.
    #[error("could not create a device on adapter {adapter}: {reason}")]
    DeviceCreation {
        /// Adapter name.
        adapter: String,
        /// What wgpu said.
        reason: String,
    },
    /// wgpu reported an error (validation, out of memory, device lost) while running a stage.
    #[error("GPU error during {stage}: {reason}")]
    Gpu {
        /// The stage that was running.
        stage: &'static str,
        /// What wgpu said.
        reason: String,
    },
    /// The GPU device was lost; the corrector must be recreated.
    #[error("the GPU device was lost ({reason})")]
    DeviceLost {
        /// What wgpu said.
        reason: String,
    },
    /// The image is larger than the adapter can hold in one texture or buffer.
    #[error(
        "image of {width}x{height} exceeds the adapter's limit {limit_name} = {limit} \
         (needs {needed})"
    )]
    TooLarge {
        /// Image width in pixels.
        width: u32,
        /// Image height in pixels.
        height: u32,
        /// The wgpu limit that is exceeded.
        limit_name: &'static str,
        /// The limit's value.
        limit: u64,
        /// What this image would need.
        needed: u64,
    },
    /// The image (or the corrected output) has more pixels than
    /// [`crate::limits::MAX_PIXELS`]: refused before anything of its size is allocated.
    #[error("image of {width}x{height} is too large ({pixels} pixels; at most {max})")]
    ImageTooLarge {
        /// Width in pixels.
        width: u64,
        /// Height in pixels.
        height: u64,
        /// Width × height.
        pixels: u64,
        /// The bound.
        max: u64,
    },
    /// A model whose inverse table (Alg. 8) over this image would be larger than any useful
    /// correction ([`crate::limits::check_correction`]): refused before anything is allocated.
    #[error("the correction is too large for a {width}x{height} image: the {kind} model (k1 = {k1:e}, k2 = {k2:e}) moves the furthest corner to a radius of {radius:.3e} pixels (at most {max})")]
    CorrectionTooLarge {
        /// Model type.
        kind: &'static str,
        /// First coefficient.
        k1: f64,
        /// Second coefficient.
        k2: f64,
        /// Image width.
        width: u32,
        /// Image height.
        height: u32,
        /// The undistorted radius of the furthest corner.
        radius: f64,
        /// The bound.
        max: f64,
    },
    /// A buffer whose size an image decides could not be allocated
    /// ([`crate::limits::try_filled`]).
    #[error("out of memory: {what} needs {bytes} bytes")]
    OutOfMemory {
        /// What the buffer is for.
        what: &'static str,
        /// Its size.
        bytes: u64,
    },
    /// A file to read is not a regular file (a FIFO would block, a device would never end).
    #[error("not a regular file ({kind})")]
    NotRegular {
        /// What it is: "a FIFO", "a socket", "a device", "not a file".
        kind: &'static str,
    },
    /// A file to read is larger than the bound for its kind ([`crate::limits`]).
    #[error("file too large ({bytes} bytes; at most {max})")]
    FileTooLarge {
        /// Its size.
        bytes: u64,
        /// The bound.
        max: u64,
    },
    /// The image is too small to hold any line.
    #[error("image of {width}x{height} is too small (at least {min}x{min} pixels are needed)")]
    TooSmall {
        /// Image width in pixels.
        width: u32,
        /// Image height in pixels.
        height: u32,
        /// Minimum side length.
        min: u32,
    },
    /// A parameter is out of its valid range.
    #[error("invalid parameter {name} = {value}: {reason}")]
    InvalidParameter {
        /// Parameter name, as the CLI spells it.
        name: &'static str,
        /// The offending value, as text.
        value: String,
        /// Which values are allowed.
        reason: &'static str,
    },
    /// The estimate could not be made: too few edges, lines or points.
    #[error("{reason}")]
    EstimationFailed {
        /// Why, in words (for example "no lines found").
        reason: String,
    },
    /// The estimate was made but fails a test of plausibility (the gate of
    /// [`crate::estimate`]): it is refused rather than returned.
    #[error("unreliable estimate: {reason}")]
    Unreliable {
        /// The test that failed: one of the `TEST_*` names of [`crate::gate`] (`"non-finite
        /// model"`, `"field uncertainty"`, `"beyond the range"`, `"centre uncertainty"`, …).
        test: &'static str,
        /// The figure that failed it (pixels for the uncertainties; NaN where there is none).
        figure: f64,
        /// The whole reason in words, with the figure and the bound.
        reason: String,
        /// The refused model itself, for a caller who wants to look at it (or use it at its own
        /// risk): boxed, so that every other error stays small.
        model: Box<crate::model::DistortionModel>,
        /// Its uncertainty, when defined.
        uncertainty: Option<crate::uncertainty::Uncertainty>,
    },
    /// The distortion model is not one-to-one over the image, so it cannot be inverted.
    #[error("the {kind} model (k1 = {k1:e}, k2 = {k2:e}) is not invertible over a {width}x{height} image")]
    NotInvertible {
        /// Model type.
        kind: &'static str,
        /// First coefficient.
        k1: f64,
        /// Second coefficient.
        k2: f64,
        /// Image width.
        width: u32,
        /// Image height.
        height: u32,
    },
    /// A model file could not be parsed.
    #[error("invalid model: {reason}")]
    InvalidModel {
        /// What is wrong with it.
        reason: String,
    },
    /// The image could not be decoded; the reason says why in words.
    #[error("{reason}")]
    Decode {
        /// For example "truncated PNG (unexpected end of file)".
        reason: String,
    },
    /// The image could not be decoded or encoded.
    #[error("{0}")]
    Image(#[from] image::ImageError),
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
}

impl Error {
    /// Shorthand for [`Error::InvalidParameter`].
    pub fn param(name: &'static str, value: impl ToString, reason: &'static str) -> Self {
        Error::InvalidParameter { name, value: value.to_string(), reason }
    }

    /// Shorthand for [`Error::EstimationFailed`].
    pub fn failed(reason: impl Into<String>) -> Self {
        Error::EstimationFailed { reason: reason.into() }
    }
}
