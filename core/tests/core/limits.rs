//! The library's safety limits (`straighten_core::limits`), through the public API: a model,
//! a parameter or an image size that would make a caller allocate without bound is refused with
//! the library's error before anything is allocated.

use straighten::edges::{self, GreyImage};
use straighten::limits::{self, MAX_CORRECTED_RADIUS, MAX_PIXELS};
use straighten::model::{DistortionModel, ModelKind};
use straighten::{CorrectParams, Error, EstimateParams, RemapPlan, Timings};

fn model(kind: ModelKind, k1: f64, k2: f64, cx: f64, cy: f64) -> DistortionModel {
    DistortionModel { kind, k1, k2, cx, cy, circle: None }
}

/// Issue 11's near-singular model (the CLI says "the correction is too large"): the library
/// asked for 51 TB for its inverse table and aborted the Python interpreter.
#[test]
fn a_near_singular_model_is_refused_before_its_table_is_allocated() {
    let m = model(ModelKind::Division, -2.420484072367633e-06, 0.0, 535.5, 355.5);
    for result in [m.inverse_lut(1072, 712).map(|_| ()), RemapPlan::new(&m, 1072, 712, &CorrectParams::default()).map(|_| ())] {
        match result {
            Err(Error::CorrectionTooLarge { width: 1072, height: 712, radius, max, .. }) => {
                assert!(!(radius.abs() <= max), "radius {radius} within {max}");
                assert_eq!(max, MAX_CORRECTED_RADIUS);
            }
            other => panic!("expected CorrectionTooLarge, got {other:?}"),
        }
    }
    let text = limits::check_correction(&m, 1072, 712).unwrap_err().to_string();
    assert!(text.starts_with("the correction is too large for a 1072x712 image: the division model"), "{text}");
}

/// Issue 20, item 1: a polynomial model with k2 = 1 on a 64×48 image grew 240 MB/s; a division
/// model with k1 = −1/r² over an image circle of radius r asked for 2.4 EB.
#[test]
fn models_whose_table_would_be_unbounded_are_refused() {
    let poly = model(ModelKind::Polynomial, 0.0, 1.0, 0.0, 0.0);
    assert!(matches!(RemapPlan::new(&poly, 64, 48, &CorrectParams::default()), Err(Error::CorrectionTooLarge { .. })));
    let circle = straighten::ImageCircle { x: 320.0, y: 240.0, r: 300.0 };
    let div = DistortionModel { circle: Some(circle), ..model(ModelKind::Division, -1.0 / (300.0 * 300.0), 0.0, 320.0, 240.0) };
    assert!(RemapPlan::new(&div, 640, 480, &CorrectParams::default()).is_err());
    // A model well within the bound is planned.
    let mild = model(ModelKind::Division, -1e-7, 0.0, 320.0, 240.0);
    assert!(RemapPlan::new(&mild, 640, 480, &CorrectParams::default()).is_ok());
}

/// Issue 20, item 5: `--output-size 65535x65535` allocated 51.5 GB for an STMap and aborted.
#[test]
fn an_output_over_the_pixel_bound_is_refused() {
    let m = model(ModelKind::Division, -1e-7, 0.0, 320.0, 240.0);
    let mut huge = CorrectParams::default();
    huge.output_size = Some((65535, 65535));
    match RemapPlan::new(&m, 640, 480, &huge) {
        Err(Error::ImageTooLarge { width: 65535, height: 65535, pixels, max }) => assert!(pixels > max && max == MAX_PIXELS),
        other => panic!("expected ImageTooLarge, got {:?}", other.map(|p| p.out_size)),
    }
    let opts = straighten::export::ExportOptions { correct: huge, ..Default::default() };
    assert!(matches!(straighten::export::export(&m, 640, 480, straighten::export::ExportFormat::Stmap, &opts), Err(Error::ImageTooLarge { .. })));
    // The largest medium-format back's frame is taken; one pixel past the bound is not.
    let mut fine = CorrectParams::default();
    fine.output_size = Some((14204, 10652));
    assert!(limits::check_pixels(14204, 10652).is_ok() && RemapPlan::new(&m, 640, 480, &fine).is_ok());
    assert!(limits::check_pixels(16000, 10000).is_ok() && limits::check_pixels(16000, 10001).is_err());
}

/// Issue 20, item 2: `estimate(np.zeros((40000, 40000)))` allocated 6.4 GB, then aborted. Stage 1
/// refuses the size before its first buffer.
#[test]
fn an_image_over_the_pixel_bound_is_not_estimated() {
    let grey = GreyImage { width: 40_000, height: 40_000, data: Vec::new() };
    let mut t = Timings::default();
    assert!(matches!(edges::detect(&grey, &EstimateParams::default(), &mut t), Err(Error::ImageTooLarge { pixels: 1_600_000_000, .. })));
    assert!(matches!(straighten::estimate::estimate_cpu(&grey, &EstimateParams::default()), Err(Error::ImageTooLarge { .. })));
    assert!(matches!(edges::check_size(4, 400), Err(Error::TooSmall { .. })));
    // A grey image whose data does not match its size is an error, not a panic.
    let short = GreyImage { width: 64, height: 64, data: vec![0.0; 10] };
    assert!(matches!(edges::detect(&short, &EstimateParams::default(), &mut t), Err(Error::InvalidParameter { .. })));
}

/// A buffer the allocator cannot give is an error, not an abort (the fuzzer's Python
/// `correct` of a 16000 x 14000 output under `ulimit -v` aborted in the readback).
#[test]
fn an_allocation_that_cannot_be_made_is_an_error() {
    match limits::try_filled("a test buffer", usize::MAX / 4, 0u32) {
        Err(Error::OutOfMemory { what: "a test buffer", bytes }) => assert_eq!(bytes, (usize::MAX / 4) as u64 * 4),
        other => panic!("expected OutOfMemory, got {:?}", other.map(|v| v.len())),
    }
    assert_eq!(limits::try_filled("small", 3, 7u8).unwrap(), vec![7, 7, 7]);
}
