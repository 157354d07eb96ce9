//! A small wgpu application that embeds straighten with its own device: it uploads a photo to a
//! texture, lets straighten estimate the lens model (from the image in memory) and correct the
//! texture into another texture on the same device, then reads the result back and saves it.
//!
//! `cargo run --release --example wgpu_app -- examples/building.png out.png`

use std::error::Error;

use straighten::{CorrectParams, Corrector, EstimateParams, RemapPlan};

fn main() -> Result<(), Box<dyn Error>> {
    let mut args = std::env::args().skip(1);
    let input = args.next().unwrap_or_else(|| "examples/building.png".into());
    let output = args.next().unwrap_or_else(|| "building_corrected_by_app.png".into());

    // The application's device and queue.
    let instance = wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle());
    let adapter = pollster::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions::default()))?;
    let (device, queue) =
        pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor { label: Some("app"), required_limits: adapter.limits(), ..Default::default() }))?;
    println!("app device: {}", adapter.get_info().name);

    // straighten shares them (Device and Queue are cheap handles).
    let corrector = Corrector::from_device(device.clone(), queue.clone())?;

    // The app's frame, in a texture.
    let img = image::open(&input)?;
    let rgba = img.to_rgba8();
    let (w, h) = rgba.dimensions();
    let size = wgpu::Extent3d { width: w, height: h, depth_or_array_layers: 1 };
    let make = |usage, label| {
        device.create_texture(&wgpu::TextureDescriptor {
            label: Some(label),
            size,
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: wgpu::TextureFormat::Rgba8Unorm,
            usage,
            view_formats: &[],
        })
    };
    let frame = make(wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST, "app.frame");
    queue.write_texture(
        wgpu::TexelCopyTextureInfo { texture: &frame, mip_level: 0, origin: wgpu::Origin3d::ZERO, aspect: wgpu::TextureAspect::All },
        rgba.as_raw(),
        wgpu::TexelCopyBufferLayout { offset: 0, bytes_per_row: Some(4 * w), rows_per_image: Some(h) },
        size,
    );

    // Estimate once (from the image in memory), then correct texture to texture.
    let estimate = corrector.estimate(&img, &EstimateParams::default())?;
    println!("model: {:?}, {} lines", estimate.model, estimate.lines.len());
    let plan = RemapPlan::new(&estimate.model, w, h, &CorrectParams::default())?;
    let fixed = make(wgpu::TextureUsages::STORAGE_BINDING | wgpu::TextureUsages::COPY_SRC, "app.fixed");
    let mut encoder = device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("app.frame") });
    corrector.correct_texture(
        &mut encoder,
        &plan,
        &frame.create_view(&Default::default()),
        wgpu::TextureFormat::Rgba8Unorm,
        &fixed.create_view(&Default::default()),
        wgpu::TextureFormat::Rgba8Unorm,
    )?;

    // The app would now render with `fixed`; here it reads it back and saves it.
    let row = (4 * w).next_multiple_of(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT);
    let readback = device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("app.readback"),
        size: u64::from(row) * u64::from(h),
        usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });
    encoder.copy_texture_to_buffer(
        wgpu::TexelCopyTextureInfo { texture: &fixed, mip_level: 0, origin: wgpu::Origin3d::ZERO, aspect: wgpu::TextureAspect::All },
        wgpu::TexelCopyBufferInfo { buffer: &readback, layout: wgpu::TexelCopyBufferLayout { offset: 0, bytes_per_row: Some(row), rows_per_image: Some(h) } },
        size,
    );
    queue.submit([encoder.finish()]);
    let slice = readback.slice(..);
    slice.map_async(wgpu::MapMode::Read, |_| {});
    device.poll(wgpu::PollType::wait_indefinitely())?;
    let data = slice.get_mapped_range()?;
    let mut pixels = Vec::with_capacity((4 * w * h) as usize);
    for y in 0..h as usize {
        pixels.extend_from_slice(&data[y * row as usize..][..(4 * w) as usize]);
    }
    let out = image::RgbaImage::from_raw(w, h, pixels).ok_or("readback size")?;
    image::DynamicImage::ImageRgba8(out).to_rgb8().save(&output)?;
    println!("wrote {output}");
    Ok(())
}
