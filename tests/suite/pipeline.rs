//! The whole pipeline on synthetic scenes whose lines are exactly straight, rendered through known
//! division and polynomial models, mild and strong, with the centre off the middle.

use crate::common::{gpu, render, straightness, Checkerboard, Facade, Scene};
use straighten::model::{DistortionModel, ModelKind};
use straighten::{CorrectParams, EstimateParams};

const W: u32 = 640;
const H: u32 = 480;

fn check(scene: &dyn Scene, kind: ModelKind, p1: f64, p2: f64, grid: bool, seed: u64) {
    let Some(c) = gpu() else { return };
    let truth = DistortionModel::from_normalized(kind, p1, p2, 0.53 * f64::from(W), 0.46 * f64::from(H), W, H);
    let img = render(scene, &truth, W, H, seed);
    let mut params = EstimateParams::default();
    params.model = kind;
    let e = c.estimate(&img, &params).unwrap_or_else(|err| panic!("{kind:?} p1 {p1}: {err}"));
    let (rms, lines) = straightness(scene, &truth, &e.model, W, H);
    let (rms_before, _) = straightness(scene, &truth, &DistortionModel::identity(kind, truth.cx, truth.cy), W, H);
    let dc = (e.model.cx - truth.cx).hypot(e.model.cy - truth.cy);
    let diag = f64::from(W).hypot(f64::from(H));
    eprintln!(
        "{kind:?} p1 {p1} p2 {p2}: {} lines found, rms {rms:.3} px over {lines} true lines (uncorrected {rms_before:.2}), centre off by {dc:.1} px, p {:?}",
        e.lines.len(),
        e.normalized()
    );
    assert!(lines >= 10, "the scene has lines in view");
    assert!(rms <= 0.5, "{kind:?} p1 {p1}: residual {rms} px");
    assert!(rms < rms_before / 4.0, "the correction straightens: {rms} vs {rms_before}");
    if grid {
        assert!(dc <= 0.02 * diag, "{kind:?} p1 {p1}: centre off by {dc} px");
    }
    // The corrected image has the input's size and colour type.
    let out = c.correct(&img, &e.model, &CorrectParams::default()).unwrap();
    assert_eq!((out.width(), out.height(), out.color()), (W, H, img.color()));
}

fn board() -> Checkerboard {
    Checkerboard { cell: 40.0, origin: [7.0, 3.0], extent: 3000.0 }
}

#[test]
fn checkerboard_division_mild() {
    check(&board(), ModelKind::Division, 0.3, 0.05, true, 1);
}

#[test]
fn checkerboard_division_strong() {
    check(&board(), ModelKind::Division, 2.0, 0.2, true, 2);
}

#[test]
fn checkerboard_polynomial_mild() {
    check(&board(), ModelKind::Polynomial, 0.25, 0.05, true, 3);
}

#[test]
fn checkerboard_polynomial_strong() {
    check(&board(), ModelKind::Polynomial, 1.0, 0.2, true, 4);
}

#[test]
fn facade_division_mild() {
    check(&Facade::new(f64::from(W), f64::from(H), 5), ModelKind::Division, 0.3, 0.05, false, 5);
}

#[test]
fn facade_division_strong() {
    check(&Facade::new(f64::from(W), f64::from(H), 6), ModelKind::Division, 2.0, 0.2, false, 6);
}

#[test]
fn facade_polynomial_mild() {
    check(&Facade::new(f64::from(W), f64::from(H), 7), ModelKind::Polynomial, 0.25, 0.05, false, 7);
}

#[test]
fn facade_polynomial_strong() {
    check(&Facade::new(f64::from(W), f64::from(H), 8), ModelKind::Polynomial, 1.0, 0.2, false, 8);
}

/// Issue 19: a corrector on the host's device knew nothing of its adapter, so on a host's
/// lavapipe device `VoterChoice::Auto` took the slow GPU voter. The device's own adapter
/// description is read now.
#[test]
fn a_corrector_on_the_hosts_device_knows_its_adapter() {
    if crate::common::gpu().is_none() {
        return;
    }
    let instance = wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle());
    let adapter = pollster::block_on(instance.request_adapter(&Default::default())).expect("an adapter (the suite's corrector found one)");
    let info = adapter.get_info();
    let (device, queue) = pollster::block_on(adapter.request_device(&Default::default())).unwrap();
    let c = straighten::Corrector::from_device(device, queue).unwrap();
    assert_eq!(c.context().unwrap().is_cpu(), info.device_type == wgpu::DeviceType::Cpu);
    assert!(c.context().unwrap().describe().starts_with(&info.name), "{}", c.context().unwrap().describe());
    // Choosing the GPU voter warms its kernels up and reports how that went.
    assert!(c.with_voter(straighten::VoterChoice::Gpu).is_ok());
}

/// The corrector without a device (what `auto` takes on a machine without a GPU) gives what a
/// device's corrector with every stage on the CPU gives, bit for bit: the same model, lines and
/// corrected pixels. A GPU stage asked of it is refused with a reason, not a panic.
#[test]
fn the_corrector_without_a_device_is_the_cpu_stages_of_one_with_a_device() {
    use straighten::{BackendChoice, Corrector, GradientChoice, RemapChoice, VoterChoice};
    let Some(_) = crate::common::gpu() else { return };
    let img = image::open(concat!(env!("CARGO_MANIFEST_DIR"), "/examples/building.png")).unwrap();
    let small = img.resize_exact(img.width() / 2, img.height() / 2, image::imageops::FilterType::Triangle);
    let native = Corrector::with_backend(BackendChoice::Cpu).unwrap();
    assert!(native.context().is_none() && native.is_cpu() && native.native_gradient() && native.native_remap());
    assert!(native.describe().contains("no device"), "{}", native.describe());
    let device = Corrector::on_device(BackendChoice::Auto).unwrap().with_voter(VoterChoice::Cpu).unwrap().with_remap(RemapChoice::Cpu).with_gradient(GradientChoice::Cpu);
    let mut p = straighten::EstimateParams::default();
    p.max_uncertainty_px = Some(f64::INFINITY);
    let (a, b) = (native.estimate(&small, &p).unwrap(), device.estimate(&small, &p).unwrap());
    assert_eq!(a.model, b.model);
    assert_eq!(a.lines.len(), b.lines.len());
    assert!(a.lines.len() > 10, "{} lines", a.lines.len());
    let params = straighten::CorrectParams::default();
    let (x, y) = (native.correct(&small, &a.model, &params).unwrap(), device.correct(&small, &b.model, &params).unwrap());
    assert_eq!(x.as_bytes(), y.as_bytes());
    // The GPU stages need the device it does not have.
    for err in [
        Corrector::native().with_voter(VoterChoice::Gpu).err(),
        Corrector::native().with_remap(RemapChoice::Gpu).correct(&small, &a.model, &params).err(),
        Corrector::native().with_gradient(GradientChoice::Gpu).estimate(&small, &p).err(),
    ] {
        assert!(matches!(err, Some(straighten::Error::NoDevice { .. })), "{err:?}");
    }
    // A stage asked of the GPU keeps the adapter search of `auto`.
    let asked = Corrector::with_choices(BackendChoice::Auto, VoterChoice::Auto, RemapChoice::Gpu, GradientChoice::Auto).unwrap();
    assert!(asked.context().is_some() && !asked.native_remap());
}
