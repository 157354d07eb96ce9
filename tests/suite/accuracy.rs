//! The accuracy benchmark (`tests/accuracy/`, run whole by `cargo run --release --example
//! accuracy`, see `docs/accuracy.md`) on the device: the easy scenes that must be estimated
//! accurately, the grotesque ones the gate must refuse, a slow climb of Alg. 5. The scorer's own
//! tests and the same easy scenes on the CPU estimator are `straighten-core`'s
//! (`core/tests/accuracy.rs`).

#[path = "../accuracy/mod.rs"]
pub(crate) mod bench;

use bench::catalogue::{named as spec, KNOWN_HARD};
use straighten::{EstimateParams, ModelKind};

use crate::common::gpu;

/// The easy scenes through `Corrector::estimate`: every one accurate.
#[test]
fn easy_scenes_are_accurate() {
    let Some(c) = gpu() else { return };
    bench::assert_easy_scenes(&|img, p| c.estimate(img, p));
}

#[test]
fn grotesque_small_scenes_are_refused_by_the_gate() {
    let Some(c) = gpu() else { return };
    for name in KNOWN_HARD {
        let r = bench::render(&spec(name));
        let rec = bench::run(&|img, p| c.estimate(img, p), &r, r.built.spec.kind, &EstimateParams::default());
        eprintln!("{}", bench::report::line(&rec));
        let reason = rec.refused.unwrap_or_else(|| panic!("{name}: accepted (grotesque: {})", rec.grotesque));
        assert!(reason.starts_with("unreliable estimate: "), "{name}: {reason}");
    }
}

/// Alg. 5's growth over two rounds (`SolverParams::two_round_growth`, docs/accuracy.md): on a
/// 2 MP facade whose centre lies 99 px off the middle, the count climbs by about 1 % a round and
/// stalls once at round 14. The paper's rule stops there, confident and wrong (p1 1.28 for 1.50,
/// the centre 33 px off, field max 226 px); going on while the count grew over two rounds
/// reaches the truth.
#[test]
fn a_slow_climb_is_followed_to_the_optimum() {
    let Some(c) = gpu() else { return };
    let r = bench::render(&spec("facade-div-2000"));
    let diag = r.truth.diagonal();
    let mut paper = EstimateParams::default();
    paper.max_uncertainty_px = Some(f64::INFINITY);
    paper.solver.two_round_growth = false;
    let stopped = bench::run(&|img, p| c.estimate(img, p), &r, ModelKind::Division, &paper);
    eprintln!("paper's rule: {}", bench::report::line(&stopped));
    let s = stopped.score.expect("scored with the gate off");
    assert!(s.field_max > 0.02 * diag, "the paper's rule alone already reaches it: field max {} px", s.field_max);
    let followed = bench::run(&|img, p| c.estimate(img, p), &r, ModelKind::Division, &EstimateParams::default());
    eprintln!("two-round growth: {}", bench::report::line(&followed));
    let s = followed.score.unwrap_or_else(|| panic!("refused: {:?}", followed.refused));
    assert!(s.centre_error <= 0.005 * diag, "centre {} px off", s.centre_error);
    assert!(s.field_max <= 0.01 * diag && s.field_rms <= 2.5, "field RMS {} max {} px", s.field_rms, s.field_max);
    assert!(s.straightness <= 0.1, "straightness {}", s.straightness);
    assert!(!followed.grotesque);
}
