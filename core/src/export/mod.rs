//! Exchanging the model with other tools: STMaps (Nuke, Natron, Resolve), COLMAP, OpenCV
//! (pinhole and fisheye), Lensfun, Hugin and ffmpeg.
//!
//! Our model maps a distorted pixel to its undistorted position (unit scale at the centre).
//! Those tools map the other way, from undistorted (normalised) coordinates to distorted ones,
//! with their own normalisation. Where the target model can represent ours exactly it is
//! converted; otherwise it is fitted by least squares over the image's radii. Every export
//! measures its residual in both directions on grids over the whole image ([`Residual`]): the
//! forward map that image remaps use, and the inverse that point undistortion uses, computed the
//! way the other tool computes it with the settings the export states. Both are written into the
//! file and into each file's [`ExportFile::note`]; beyond [`TOLERANCE_PX`] the file still comes,
//! with a [`ExportFile::warning`], and a format that cannot hold the model at all (OpenCV's
//! fisheye curve folding back, or corners beyond its θ_d = π/2 clamp) is refused with an error.

mod ffmpeg;
mod fit;
mod panotools;
mod pinhole;
mod stmap;

pub use pinhole::{opencv_camera, OpenCvCamera};

use serde::Serialize;

use crate::error::Result;
use crate::model::DistortionModel;
use crate::params::CorrectParams;

/// Target of an export.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum ExportFormat {
    /// A pair of 32-bit float EXR maps of source coordinates: undistort and redistort.
    Stmap,
    /// A line of COLMAP's `cameras.txt`.
    Colmap,
    /// OpenCV camera matrix and distortion coefficients (k1, k2, p1, p2, k3, k4, k5, k6) as
    /// YAML for `cv::FileStorage`.
    Opencv,
    /// OpenCV's fisheye model (k1–k4) for a stated focal length, as YAML.
    OpencvFisheye,
    /// A Lensfun database entry (ptlens and poly5 models).
    Lensfun,
    /// A Hugin project (`.pto`): the image, its lens (a, b, c, d, e) and a rectilinear output.
    Hugin,
    /// 16-bit PGM maps for ffmpeg's `remap` filter and a text file with the command lines (and
    /// the `lenscorrection` fit where it can hold the model).
    Ffmpeg,
}

crate::option_names!(ExportFormat, "to", {
    Stmap => "stmap",
    Colmap => "colmap",
    Opencv => "opencv",
    OpencvFisheye => "opencv-fisheye",
    Lensfun => "lensfun",
    Hugin => "hugin",
    Ffmpeg => "ffmpeg",
});

/// Options of an export.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct ExportOptions {
    /// Focal length in pixels for the pinhole models (COLMAP, OpenCV, the Hugin project's field
    /// of view). Default: 1.2 × the larger image side, COLMAP's prior for an unknown camera. The
    /// distortion is exact or fitted for whatever focal length is given.
    pub focal_px: Option<f64>,
    /// Focal length of the lens in millimetres, recorded in the Lensfun entry.
    pub focal_mm: Option<f64>,
    /// Framing of the corrected image the STMaps and the Hugin project's output refer to.
    pub correct: CorrectParams,
    /// The image file the model was estimated on, as the Hugin project names it (its `i` line);
    /// without it the project names `image.png` and `nona` needs the image on its command line.
    pub image: Option<String>,
    /// The stem the files are written under (`<stem><suffix>`), as the ffmpeg command lines name
    /// the maps; default `image`.
    pub stem: Option<String>,
}

/// Beyond this many pixels (either direction, largest error) an export carries a warning.
pub const TOLERANCE_PX: f64 = 1.0;

/// How well the exported model reproduces ours, both ways.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Residual {
    /// Forward map (undistorted → distorted, what image remaps evaluate): largest error, in
    /// pixels of the input.
    pub max_px: f64,
    /// Forward map: root mean square error, input pixels.
    pub rms_px: f64,
    /// Inverse map (distorted → undistorted, point undistortion, computed as the other tool does
    /// with the settings the export states): largest error, in pixels of the undistorted frame.
    pub inverse_max_px: f64,
    /// Inverse map: root mean square error, pixels of the undistorted frame.
    pub inverse_rms_px: f64,
    /// True when the conversion is exact (up to rounding).
    pub exact: bool,
}

impl Residual {
    fn new(forward: fit::Stats, inverse: fit::Stats, exact: bool) -> Self {
        Residual { max_px: forward.max, rms_px: forward.rms, inverse_max_px: inverse.max, inverse_rms_px: inverse.rms, exact }
    }

    /// True when both directions are within [`TOLERANCE_PX`].
    pub fn within_tolerance(&self) -> bool {
        self.max_px <= TOLERANCE_PX && self.inverse_max_px <= TOLERANCE_PX
    }

    /// "forward max … px, RMS … px; inverse max … px, RMS … px".
    pub fn describe(&self) -> String {
        format!(
            "forward max {} px, RMS {} px; inverse max {} px, RMS {} px",
            px(self.max_px),
            px(self.rms_px),
            px(self.inverse_max_px),
            px(self.inverse_rms_px)
        )
    }
}

/// A residual in pixels, in a width that says what it is: 3 decimals, or scientific for tiny or
/// huge ones.
fn px(v: f64) -> String {
    if !v.is_finite() {
        "inf".into()
    } else if v != 0.0 && !(1e-3..1e5).contains(&v) {
        format!("{v:.2e}")
    } else {
        format!("{v:.3}")
    }
}

/// One exported file.
#[derive(Clone, Debug, PartialEq)]
pub struct ExportFile {
    /// Suffix of the file name: `<stem><suffix>`.
    pub suffix: String,
    /// Contents.
    pub bytes: Vec<u8>,
    /// One line about this file: what it holds, exact or fitted, its residual both ways and
    /// what to pass to the other tool.
    pub note: String,
    /// Set when the residual exceeds [`TOLERANCE_PX`]: the file is written, and this says so.
    pub warning: Option<String>,
}

/// The result of an export.
#[derive(Clone, Debug, PartialEq)]
pub struct Exported {
    /// The files to write, each with its own note.
    pub files: Vec<ExportFile>,
    /// How well they reproduce the model.
    pub residual: Residual,
    /// One line describing the result.
    pub summary: String,
}

impl Exported {
    /// One file with its note; the warning is set from the residual.
    fn single(suffix: &str, bytes: Vec<u8>, residual: Residual, summary: String) -> Self {
        let warning = (!residual.within_tolerance()).then(|| format!("{summary}: beyond {TOLERANCE_PX} px, see the file's comment"));
        Exported { files: vec![ExportFile { suffix: suffix.into(), bytes, note: summary.clone(), warning }], residual, summary }
    }
}

fn default_focal(width: u32, height: u32, opts: &ExportOptions) -> f64 {
    opts.focal_px.unwrap_or(1.2 * f64::from(width.max(height)))
}

/// Export `model` (for a `width`×`height` image) to `format`.
pub fn export(model: &DistortionModel, width: u32, height: u32, format: ExportFormat, opts: &ExportOptions) -> Result<Exported> {
    model.check_invertible(width, height)?;
    match format {
        ExportFormat::Stmap => stmap::stmap(model, width, height, opts),
        ExportFormat::Colmap => pinhole::colmap(model, width, height, opts),
        ExportFormat::Opencv => pinhole::opencv(model, width, height, opts),
        ExportFormat::OpencvFisheye => pinhole::opencv_fisheye(model, width, height, opts),
        ExportFormat::Lensfun => panotools::lensfun(model, width, height, opts),
        ExportFormat::Hugin => panotools::hugin(model, width, height, opts),
        ExportFormat::Ffmpeg => ffmpeg::ffmpeg(model, width, height, opts),
    }
}

fn fit_failed(what: &str) -> crate::error::Error {
    crate::error::Error::InvalidModel { reason: format!("the {what} fit is singular for this model") }
}
