//! The integration tests, in one binary (one build of wgpu). GPU tests run on whatever adapter
//! wgpu finds (lavapipe in CI); without one they are skipped, unless `STRAIGHTEN_REQUIRE_GPU=1`
//! (set by `.ci/run`), in which case a missing adapter fails them.

mod common;
mod rng;

mod accuracy;
mod batch;
mod cli;
mod crash;
mod export;
mod fuzz;
mod hostile;
mod hostile_cli;
mod kernels;
mod limits;
mod pipeline;
mod readme;
mod reference;
mod shaders;
mod tiff_io;
mod trust;
mod video;
