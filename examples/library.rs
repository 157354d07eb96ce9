//! The README's library example, compiled by `cargo test` and `cargo build --all-targets` (the
//! README quotes the body of `main` and `correct_frame` verbatim; a test checks that it does).
//!
//! `cargo run --release --example library -- examples/building.png`

use straighten::{CorrectParams, Corrector, EstimateParams, ModelKind, RemapPlan};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let path = std::env::args().nth(1).unwrap_or_else(|| "examples/building.png".into());
    let corrector = Corrector::new()?; // or Corrector::from_device(device, queue)
    let img = straighten::image::open(&path)?; // the `image` crate, re-exported
    let mut params = EstimateParams::default(); // #[non_exhaustive]: set the fields
    params.model = ModelKind::Division;
    let est = corrector.estimate(&img, &params)?; // model, lines, error, report with timings
    let fixed = corrector.correct(&img, &est.model, &CorrectParams::default())?; // same size and depth
    fixed.save("corrected.png")?;

    // For video: plan once, then correct every frame (here the same one twice) with the plan.
    let plan = RemapPlan::new(&est.model, img.width(), img.height(), &CorrectParams::default())?;
    let frames = vec![img.clone(), img.clone()];
    for frame in &frames {
        let _fixed = corrector.correct_with_plan(frame, &plan)?;
    }
    println!("{:?}: {} lines, error {:.3}", est.model, est.lines.len(), est.error);
    Ok(())
}

/// An application's own textures, corrected on its device (`Corrector::from_device` with the
/// app's device and queue): `frame` is sampled (TEXTURE_BINDING), `out` written (STORAGE_BINDING),
/// `plan.out_size` large.
#[allow(dead_code)]
fn correct_frame(corrector: &Corrector, plan: &RemapPlan, frame: &wgpu::TextureView, out: &wgpu::TextureView) -> straighten::Result<()> {
    let ctx = corrector.context().ok_or(straighten::Error::NoDevice { what: "correct_frame" })?;
    let mut encoder = ctx.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("app.correct") });
    let rgba = wgpu::TextureFormat::Rgba8Unorm;
    corrector.correct_texture(&mut encoder, plan, frame, rgba, out, rgba)?;
    ctx.queue.submit([encoder.finish()]);
    Ok(())
}
