//! # straighten
//!
//! Automatic estimation and correction of radial lens distortion from a single image, after
//! Santana-Cedrés et al., *An Iterative Optimization Algorithm for Lens Distortion Correction
//! Using Two-Parameter Models*, IPOL 2016 (doi:10.5201/ipol.2016.130).
//!
//! The device-free stages are the [`straighten_core`] crate's, re-exported here under the same
//! paths. The method (Alg. 1 of the paper) has four stages:
//!
//! 1. **Edges** ([`edges`], GPU kernels in [`gpu::edges`]): recursive Gaussian, the paper's
//!    rotation-invariant gradient, Canny with percentile thresholds, and the edge cleaning of
//!    Alg. 3.
//! 2. **Improved Hough transform** ([`hough`], [`lines`], GPU voting in [`gpu::hough`]): the
//!    distortion parameter is a third Hough dimension; the best slice gives a one-parameter model
//!    and a set of lines.
//! 3. **Iterative optimisation** ([`optimise`], [`solver`]): a damped Newton method on
//!    (p1, p2, xc, yc) alternated with one-slice Hough calls until the lines stop growing.
//! 4. **Correction** ([`correct`], GPU remap in [`gpu::remap`]): the inverse radial table and
//!    resampling.
//!
//! [`Corrector`] creates (or borrows) a wgpu device once and runs all of it:
//!
//! ```no_run
//! use straighten::{Corrector, CorrectParams, EstimateParams};
//! # fn main() -> straighten::Result<()> {
//! let corrector = Corrector::new()?; // or Corrector::from_device(device, queue)
//! let img = image::open("examples/building.png")?;
//! let estimate = corrector.estimate(&img, &EstimateParams::default())?;
//! println!("{:?}, {} lines", estimate.model, estimate.lines.len());
//! let corrected = corrector.correct(&img, &estimate.model, &CorrectParams::default())?;
//! corrected.save("building_corrected.png")?;
//! # Ok(()) }
//! ```
#![deny(missing_docs)]

pub mod gpu;
pub mod io;
pub mod pipeline;

// The device-free modules are the `straighten-core` crate's, here under the same paths
// (`straighten::model` is `straighten_core::model`).
pub use straighten_core::{correct, diagnostics, edges, error, estimate, export, frame, gate, hough, limits, lines, model, names, optimise, params, smoothing, solver, summary, uncertainty};

/// The `image` crate this library takes and returns images of (the same version, re-exported).
pub use image;
/// The `wgpu` crate of [`Corrector::from_device`] and [`Corrector::correct_texture`].
pub use wgpu;

pub use correct::RemapPlan;
pub use edges::GreyImage;
pub use error::{Error, Result};
pub use estimate::{Estimate, EstimateReport, JointEstimate, Timings};
pub use gpu::{BackendChoice, GpuContext};
pub use model::{DistortionModel, ImageCircle, ModelKind};
pub use params::{CentreStrategy, CleanParams, CorrectParams, EdgeParams, EstimateParams, Framing, HoughParams, Interpolation, SolverParams, VoteWeight};
pub use pipeline::{Corrector, GradientChoice, RemapChoice, VoterChoice};
pub use uncertainty::Uncertainty;
