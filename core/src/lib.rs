//! # straighten-core
//!
//! The device-free part of [straighten](https://github.com/): everything of Santana-Cedrés et
//! al., *An Iterative Optimization Algorithm for Lens Distortion Correction Using Two-Parameter
//! Models*, IPOL 2016 (doi:10.5201/ipol.2016.130), that needs no GPU, with no wgpu and no image
//! codec among its dependencies. The `straighten` crate adds the WGSL kernels, the device and the
//! CLI on top of it, and re-exports every module here under the same path
//! (`straighten::model` is `straighten_core::model`).
//!
//! The four stages of Alg. 1 and where they live:
//!
//! 1. **Edges** ([`smoothing`], [`edges`], [`frame`]): recursive Gaussian, the paper's
//!    rotation-invariant gradient (CPU twins of the kernels, and the native path), Canny with percentile thresholds, the edge cleaning of
//!    Alg. 3 and the image circle of a fisheye; [`edges::detect`] runs all of it.
//! 2. **Improved Hough transform** ([`hough`], [`lines`]): the distortion parameter as a third
//!    Hough dimension, behind [`hough::HoughVoter`] (the CPU voter [`hough::CpuVoter`] here, the
//!    GPU's in `straighten`).
//! 3. **Iterative optimisation** ([`optimise`], [`solver`]): the damped Newton method on
//!    (p1, p2, xc, yc) alternated with one-slice Hough calls; then the [`uncertainty`] and the
//!    [`gate`].
//! 4. **Correction** ([`correct`]): the inverse radial table, the remap plan and its CPU remap;
//!    [`export`] writes the model for other tools.
//!
//! [`estimate::estimate_cpu`] is a complete estimator on the CPU:
//!
//! ```
//! use straighten_core::{EstimateParams, GreyImage};
//! // A 64x64 image with no edge: a clear error, not a model.
//! let grey = GreyImage { width: 64, height: 64, data: vec![0.5; 64 * 64] };
//! assert!(straighten_core::estimate::estimate_cpu(&grey, &EstimateParams::default()).is_err());
//! ```
#![deny(missing_docs)]

pub mod correct;
mod cpu;
pub mod diagnostics;
pub mod edges;
pub mod error;
pub mod estimate;
pub mod export;
pub mod frame;
pub mod gate;
pub mod hough;
pub mod limits;
pub mod lines;
pub mod model;
pub mod names;
pub mod optimise;
pub mod params;
pub mod smoothing;
pub mod solver;
pub mod summary;
pub mod uncertainty;

#[cfg(test)]
mod testing;

/// The `image` crate this library takes and returns images of (the same version, re-exported).
pub use image;

pub use correct::RemapPlan;
pub use edges::GreyImage;
pub use error::{Error, Result};
pub use estimate::{Estimate, EstimateReport, JointEstimate, Timings};
pub use model::{DistortionModel, ImageCircle, ModelKind};
pub use params::{CentreStrategy, CleanParams, CorrectParams, EdgeParams, EstimateParams, Framing, HoughParams, Interpolation, SolverParams, VoteWeight};
pub use uncertainty::Uncertainty;
