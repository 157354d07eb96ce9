//! `straighten-core`'s integration tests, in one binary, with no device: the model maths against
//! closed forms and brute force, the framing, and the accuracy benchmark's scorer and easy scenes
//! on the CPU estimator. The code shared with the root crate's suite (the benchmark, the seeded
//! generator) names the library `straighten`, which is this crate here.

extern crate straighten_core as straighten;

#[path = "../../../tests/accuracy/mod.rs"]
pub(crate) mod bench;
#[path = "../../../tests/suite/rng.rs"]
mod rng;

mod common {
    pub use crate::rng::Rng;
}

mod accuracy;
mod framing;
mod limits;
mod maths;
