//! Stage 1 on the GPU: the recursive Gaussian (`shaders/gauss.wgsl`) and the gradient
//! (`shaders/gradient.wgsl`).

use super::context::{dispatch_2d, GpuContext};
use super::shaders;
use crate::edges::{RecursiveGaussian, GRADIENT_CENTRE, GRADIENT_CORNER};
use crate::error::{Error, Result};

/// Uniforms of `gauss.wgsl`.
#[repr(C)]
#[derive(Clone, Copy, Debug, bytemuck::Pod, bytemuck::Zeroable)]
struct GaussParams {
    width: u32,
    height: u32,
    iterations: u32,
    _pad0: u32,
    lambda: f32,
    boundary: f32,
    gain: f32,
    _pad1: f32,
}
const _: () = assert!(std::mem::size_of::<GaussParams>() == 32);

/// Uniforms of `gradient.wgsl`.
#[repr(C)]
#[derive(Clone, Copy, Debug, bytemuck::Pod, bytemuck::Zeroable)]
struct GradientParams {
    width: u32,
    height: u32,
    _pad: [u32; 2],
}
const _: () = assert!(std::mem::size_of::<GradientParams>() == 16);

/// The Gaussian and gradient pipelines.
#[derive(Debug)]
pub struct EdgeKernels {
    rows: wgpu::ComputePipeline,
    cols: wgpu::ComputePipeline,
    gradient: wgpu::ComputePipeline,
}

/// The gradient of an image, read back.
#[derive(Clone, Debug, PartialEq)]
pub struct Gradient {
    /// ∂I/∂x per pixel.
    pub gx: Vec<f32>,
    /// ∂I/∂y per pixel.
    pub gy: Vec<f32>,
    /// GPU time of the kernels, where the device has timestamp queries.
    pub gpu_time: Option<std::time::Duration>,
}

impl EdgeKernels {
    /// Build the pipelines.
    pub fn new(ctx: &GpuContext) -> Result<Self> {
        Ok(EdgeKernels {
            rows: ctx.compute_pipeline("gauss.rows", shaders::GAUSS, "rows", &[])?,
            cols: ctx.compute_pipeline("gauss.cols", shaders::GAUSS, "cols", &[])?,
            gradient: ctx.compute_pipeline(
                "gradient",
                shaders::GRADIENT,
                "main",
                &[("CENTRE", f64::from(GRADIENT_CENTRE)), ("CORNER", f64::from(GRADIENT_CORNER))],
            )?,
        })
    }

    /// Check that a `width`×`height` grey image fits the device's buffers.
    pub fn check_size(ctx: &GpuContext, width: u32, height: u32) -> Result<()> {
        let bytes = u64::from(width) * u64::from(height) * 4;
        let limit = ctx.max_binding();
        if bytes > limit {
            return Err(Error::TooLarge { width, height, limit_name: "max_storage_buffer_binding_size", limit, needed: bytes });
        }
        Ok(())
    }

    /// Smooth `grey` with the recursive Gaussian and return its gradient. With `smooth_only`,
    /// the smoothed image is returned in `gx` (for tests) and `gy` is empty.
    pub fn run(&self, ctx: &GpuContext, grey: &[f32], width: u32, height: u32, filter: &RecursiveGaussian, smooth_only: bool) -> Result<Gradient> {
        Self::check_size(ctx, width, height)?;
        let n = u64::from(width) * u64::from(height);
        let bytes = n * 4;
        let timer = super::context::PassTimer::new(ctx);
        let (img, gx, gy, rb_x, rb_y) = ctx.scoped("edges", || {
            let img = ctx.storage_with("edges.grey", grey, wgpu::BufferUsages::COPY_SRC);
            let gauss = ctx.uniform(
                "edges.gauss.params",
                &GaussParams {
                    width,
                    height,
                    iterations: filter.iterations,
                    _pad0: 0,
                    lambda: filter.lambda,
                    boundary: filter.boundary,
                    gain: filter.gain,
                    _pad1: 0.0,
                },
            );
            let grad = ctx.uniform("edges.gradient.params", &GradientParams { width, height, _pad: [0; 2] });
            let gx = ctx.storage("edges.gx", bytes, wgpu::BufferUsages::COPY_SRC);
            let gy = ctx.storage("edges.gy", bytes, wgpu::BufferUsages::COPY_SRC);
            let rb_x = ctx.readback("edges.readback.x", bytes);
            let rb_y = ctx.readback("edges.readback.y", if smooth_only { 16 } else { bytes });
            let bg_rows = ctx.bind("gauss.rows", &self.rows, &[gauss.as_entire_binding(), img.as_entire_binding()]);
            let bg_cols = ctx.bind("gauss.cols", &self.cols, &[gauss.as_entire_binding(), img.as_entire_binding()]);
            let bg_grad =
                ctx.bind("gradient", &self.gradient, &[grad.as_entire_binding(), img.as_entire_binding(), gx.as_entire_binding(), gy.as_entire_binding()]);
            let max = ctx.limits.max_compute_workgroups_per_dimension;
            let mut enc = ctx.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("edges") });
            {
                let mut pass =
                    enc.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("edges"), timestamp_writes: timer.as_ref().map(|t| t.writes()) });
                pass.set_pipeline(&self.rows);
                pass.set_bind_group(0, &bg_rows, &[]);
                pass.dispatch_workgroups(height.div_ceil(64).min(max), 1, 1);
                pass.set_pipeline(&self.cols);
                pass.set_bind_group(0, &bg_cols, &[]);
                pass.dispatch_workgroups(width.div_ceil(64).min(max), 1, 1);
                if !smooth_only {
                    let (x, _) = dispatch_2d(width.div_ceil(16), max);
                    let (y, _) = dispatch_2d(height.div_ceil(16), max);
                    pass.set_pipeline(&self.gradient);
                    pass.set_bind_group(0, &bg_grad, &[]);
                    pass.dispatch_workgroups(x, y, 1);
                }
            }
            if let Some(t) = &timer {
                t.resolve(&mut enc);
            }
            if smooth_only {
                enc.copy_buffer_to_buffer(&img, 0, &rb_x, 0, bytes);
            } else {
                enc.copy_buffer_to_buffer(&gx, 0, &rb_x, 0, bytes);
                enc.copy_buffer_to_buffer(&gy, 0, &rb_y, 0, bytes);
            }
            ctx.queue.submit([enc.finish()]);
            Ok((img, gx, gy, rb_x, rb_y))
        })?;
        let gxv: Vec<f32> = bytemuck::pod_collect_to_vec(&ctx.read("edges readback", &rb_x, bytes)?);
        let gyv: Vec<f32> = if smooth_only { Vec::new() } else { bytemuck::pod_collect_to_vec(&ctx.read("edges readback", &rb_y, bytes)?) };
        drop((img, gx, gy));
        let gpu_time = timer.as_ref().and_then(|t| t.read(ctx));
        Ok(Gradient { gx: gxv, gy: gyv, gpu_time })
    }
}
