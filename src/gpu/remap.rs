//! Stage 4 on the GPU: the inverse-table remap (`shaders/remap.wgsl`). Images from and back to
//! the CPU, 8 or 16 bits per channel, go through storage buffers (`remap_buffers.wgsl`), or
//! through textures where a buffer would exceed the storage-binding limit; the host
//! application's own textures are remapped texture to texture (`remap_textures.wgsl`).

use std::collections::HashMap;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Mutex;

use super::context::GpuContext;
use super::shaders;
use crate::correct::RemapPlan;
use crate::error::{Error, Result};
use crate::params::Interpolation;

/// Uniforms of `remap.wgsl`.
#[repr(C)]
#[derive(Clone, Copy, Debug, bytemuck::Pod, bytemuck::Zeroable)]
struct RemapParams {
    out_width: u32,
    out_height: u32,
    in_width: u32,
    in_height: u32,
    centre: [f32; 2],
    out_centre: [f32; 2],
    scale: f32,
    lut_len: u32,
    interpolation: u32,
    _pad: u32,
}
const _: () = assert!(std::mem::size_of::<RemapParams>() == 48);

/// How a texture format appears in the shader: its WGSL name, whether it is read as u32 or f32,
/// and the value of full scale.
fn format_info(format: wgpu::TextureFormat) -> Option<(&'static str, &'static str, f64)> {
    use wgpu::TextureFormat as F;
    Some(match format {
        F::Rgba8Uint => ("rgba8uint", "u32", 255.0),
        F::Rgba16Uint => ("rgba16uint", "u32", 65535.0),
        F::Rgba8Unorm => ("rgba8unorm", "f32", 1.0),
        F::Rgba8Snorm => ("rgba8snorm", "f32", 1.0),
        F::Rgba16Float => ("rgba16float", "f32", 1.0),
        F::Rgba32Float => ("rgba32float", "f32", 1.0),
        F::Bgra8Unorm => ("bgra8unorm", "f32", 1.0),
        F::Rgba8UnormSrgb | F::Bgra8UnormSrgb => ("", "f32", 1.0),
        F::R32Float => ("r32float", "f32", 1.0),
        _ => return None,
    })
}

fn texture(ctx: &GpuContext, label: &'static str, width: u32, height: u32, format: wgpu::TextureFormat, usage: wgpu::TextureUsages) -> wgpu::Texture {
    ctx.device.create_texture(&wgpu::TextureDescriptor {
        label: Some(label),
        size: wgpu::Extent3d { width, height, depth_or_array_layers: 1 },
        mip_level_count: 1,
        sample_count: 1,
        dimension: wgpu::TextureDimension::D2,
        format,
        usage,
        view_formats: &[],
    })
}

/// The remap pipelines, one per (input sample type, output format), built on first use.
#[derive(Debug)]
pub struct RemapKernels {
    ctx: GpuContext,
    pipelines: Mutex<HashMap<(&'static str, wgpu::TextureFormat), wgpu::ComputePipeline>>,
    /// The uniform and the inverse table of the last plan dispatched, uploaded once for the
    /// calls that follow with the same plan (a clip's frames, `correct_texture` every frame).
    plan_buffers: Mutex<Option<(RemapPlan, wgpu::Buffer, wgpu::Buffer)>>,
    /// The bind groups of the texture path for the last plan, most recent last: at most
    /// [`TEXTURE_BINDS`] pairs of views (a ring of frames reuses them, nothing made per frame).
    /// They hold their views, and so their textures, until evicted or the plan changes.
    texture_binds: Mutex<Vec<(TextureBind, wgpu::BindGroup)>>,
    /// Bind groups made so far ([`RemapKernels::bind_groups_made`]).
    bind_groups_made: AtomicU64,
}

/// Bind groups of the texture path kept for reuse (a triple-buffered ring of frames and one more).
const TEXTURE_BINDS: usize = 4;

/// What a bind group of the texture path binds: the plan's uniform (its inverse table goes with
/// it), the views and the pipeline's formats.
#[derive(Debug, PartialEq)]
struct TextureBind {
    params: wgpu::Buffer,
    src: wgpu::TextureView,
    dst: wgpu::TextureView,
    formats: (wgpu::TextureFormat, wgpu::TextureFormat),
}

impl RemapKernels {
    /// Build the pipelines for 8- and 16-bit images in buffers (those for textures are built on
    /// first use).
    pub fn new(ctx: &GpuContext) -> Result<Self> {
        let k = RemapKernels {
            ctx: ctx.clone(),
            pipelines: Mutex::new(HashMap::new()),
            plan_buffers: Mutex::new(None),
            texture_binds: Mutex::new(Vec::new()),
            bind_groups_made: AtomicU64::new(0),
        };
        k.buffer_pipeline(1)?;
        k.buffer_pipeline(2)?;
        Ok(k)
    }

    /// The WGSL of the remap kernel for these formats.
    pub fn source(src: wgpu::TextureFormat, dst: wgpu::TextureFormat) -> Result<String> {
        let unsupported = |f: wgpu::TextureFormat| Error::InvalidParameter {
            name: "texture format",
            value: format!("{f:?}"),
            reason: "is not supported by the remap kernel (use rgba8unorm, rgba8uint, rgba16uint, rgba16float, rgba32float, bgra8unorm or r32float)",
        };
        let (_, in_sample, _) = format_info(src).ok_or_else(|| unsupported(src))?;
        let (out_name, out_sample, _) = format_info(dst).ok_or_else(|| unsupported(dst))?;
        if out_name.is_empty() {
            return Err(unsupported(dst));
        }
        let source = format!("{}\n{}", shaders::REMAP_TEXTURES, shaders::REMAP);
        Ok(source.replace("IN_SAMPLE", in_sample).replace("OUT_SAMPLE", out_sample).replace("OUT_FORMAT", out_name))
    }

    /// The WGSL of the remap kernel for packed RGBA images in storage buffers (the number of
    /// words per pixel is the override `WORDS`).
    pub fn buffer_source() -> String {
        format!("{}\n{}", shaders::REMAP_BUFFERS, shaders::REMAP).replace("IN_SAMPLE", "u32").replace("OUT_SAMPLE", "u32")
    }

    /// The buffer pipeline for `bpc` bytes per channel (1 or 2).
    fn buffer_pipeline(&self, bpc: u32) -> Result<wgpu::ComputePipeline> {
        let (key, scale) = match bpc {
            1 => (wgpu::TextureFormat::Rgba8Uint, 255.0),
            2 => (wgpu::TextureFormat::Rgba16Uint, 65535.0),
            _ => return Err(Error::Gpu { stage: "remap", reason: "only 8- and 16-bit channels".into() }),
        };
        let mut cache = self.pipelines.lock().map_err(|_| Error::Gpu { stage: "remap", reason: "pipeline cache poisoned".into() })?;
        if let Some(p) = cache.get(&("buffer", key)) {
            return Ok(p.clone());
        }
        let constants = [("IN_SCALE", scale), ("OUT_SCALE", scale), ("OUT_INTEGER", 1.0), ("WORDS", f64::from(bpc))];
        let p = self.ctx.compute_pipeline("remap.buffers", &Self::buffer_source(), "main", &constants)?;
        cache.insert(("buffer", key), p.clone());
        Ok(p)
    }

    fn pipeline(&self, src: wgpu::TextureFormat, dst: wgpu::TextureFormat) -> Result<wgpu::ComputePipeline> {
        let (_, in_sample, in_scale) = format_info(src).ok_or_else(|| Error::InvalidParameter {
            name: "texture format",
            value: format!("{src:?}"),
            reason: "is not supported by the remap kernel",
        })?;
        let out_scale = format_info(dst).map_or(1.0, |f| f.2);
        let mut cache = self.pipelines.lock().map_err(|_| Error::Gpu { stage: "remap", reason: "pipeline cache poisoned".into() })?;
        if let Some(p) = cache.get(&(in_sample, dst)) {
            return Ok(p.clone());
        }
        let source = Self::source(src, dst)?;
        let constants = [("IN_SCALE", in_scale), ("OUT_SCALE", out_scale), ("OUT_INTEGER", if out_scale > 1.0 { 1.0 } else { 0.0 })];
        let p = self.ctx.compute_pipeline("remap", &source, "main", &constants)?;
        cache.insert((in_sample, dst), p.clone());
        Ok(p)
    }

    fn params(plan: &RemapPlan) -> RemapParams {
        RemapParams {
            out_width: plan.out_size.0,
            out_height: plan.out_size.1,
            in_width: plan.in_size.0,
            in_height: plan.in_size.1,
            centre: [plan.centre.x as f32, plan.centre.y as f32],
            out_centre: [plan.out_centre.x as f32, plan.out_centre.y as f32],
            scale: plan.scale as f32,
            lut_len: plan.lut.ratio.len() as u32,
            interpolation: match plan.interpolation {
                Interpolation::Bilinear => 0,
                Interpolation::Bicubic => 1,
                Interpolation::Lanczos3 => 2,
                Interpolation::Nearest => 3,
            },
            _pad: 0,
        }
    }

    /// Refuse a texture side beyond the device's `max_texture_dimension_2d`.
    pub(crate) fn check_size(&self, w: u32, h: u32) -> Result<()> {
        let limit = self.ctx.limits.max_texture_dimension_2d;
        if w > limit || h > limit {
            return Err(Error::TooLarge { width: w, height: h, limit_name: "max_texture_dimension_2d", limit: u64::from(limit), needed: u64::from(w.max(h)) });
        }
        Ok(())
    }

    /// Record the remap of `src` into `dst` (views of 2-D textures of the given formats; `dst`
    /// needs `STORAGE_BINDING`) into `encoder`. The host submits it. An output larger than the
    /// device's texture limit is refused here, as by `Corrector::correct_texture`.
    pub fn encode(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        plan: &RemapPlan,
        src: &wgpu::TextureView,
        src_format: wgpu::TextureFormat,
        dst: &wgpu::TextureView,
        dst_format: wgpu::TextureFormat,
    ) -> Result<()> {
        self.check_size(plan.out_size.0, plan.out_size.1)?;
        self.encode_timed(encoder, plan, src, src_format, dst, dst_format, None)
    }

    #[allow(clippy::too_many_arguments)]
    fn encode_timed(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        plan: &RemapPlan,
        src: &wgpu::TextureView,
        src_format: wgpu::TextureFormat,
        dst: &wgpu::TextureView,
        dst_format: wgpu::TextureFormat,
        timer: Option<&super::context::PassTimer>,
    ) -> Result<()> {
        let pipeline = self.pipeline(src_format, dst_format)?;
        self.ctx.scoped("remap", || {
            let (params, lut) = self.plan_buffers(plan);
            let key = TextureBind { params: params.clone(), src: src.clone(), dst: dst.clone(), formats: (src_format, dst_format) };
            let bg = {
                let mut cache = self.texture_binds.lock().unwrap_or_else(|e| e.into_inner());
                // Those of an earlier plan bind its old buffers: never used again.
                cache.retain(|(k, _)| k.params == params);
                if let Some(i) = cache.iter().position(|(k, _)| *k == key) {
                    let hit = cache.remove(i);
                    let bg = hit.1.clone();
                    cache.push(hit);
                    bg
                } else {
                    let bg = self.bind(&pipeline, &params, &lut, wgpu::BindingResource::TextureView(src), wgpu::BindingResource::TextureView(dst));
                    if cache.len() == TEXTURE_BINDS {
                        cache.remove(0);
                    }
                    cache.push((key, bg.clone()));
                    bg
                }
            };
            Self::record(encoder, plan, &pipeline, &bg, timer);
            Ok(())
        })
    }

    /// How many bind groups the kernel has made (a diagnostic: `correct_texture` over a ring of
    /// frames with one plan makes one per pair of views, once).
    pub fn bind_groups_made(&self) -> u64 {
        self.bind_groups_made.load(Ordering::Relaxed)
    }

    /// The bind group of one remap: uniform, source, inverse table, target.
    fn bind(&self, pipeline: &wgpu::ComputePipeline, params: &wgpu::Buffer, lut: &wgpu::Buffer, src: wgpu::BindingResource<'_>, dst: wgpu::BindingResource<'_>) -> wgpu::BindGroup {
        self.bind_groups_made.fetch_add(1, Ordering::Relaxed);
        self.ctx.bind("remap", pipeline, &[params.as_entire_binding(), src, lut.as_entire_binding(), dst])
    }

    /// Record one remap pass with `pipeline` and its bind group.
    fn record(encoder: &mut wgpu::CommandEncoder, plan: &RemapPlan, pipeline: &wgpu::ComputePipeline, bg: &wgpu::BindGroup, timer: Option<&super::context::PassTimer>) {
        let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("remap"), timestamp_writes: timer.map(|t| t.writes()) });
        pass.set_pipeline(pipeline);
        pass.set_bind_group(0, bg, &[]);
        pass.dispatch_workgroups(plan.out_size.0.div_ceil(16), plan.out_size.1.div_ceil(16), 1);
    }

    /// The uniform and the inverse table of `plan`: the cached ones when the plan is the last
    /// one's, else uploaded now (and cached).
    fn plan_buffers(&self, plan: &RemapPlan) -> (wgpu::Buffer, wgpu::Buffer) {
        let mut cache = self.plan_buffers.lock().unwrap_or_else(|e| e.into_inner());
        if let Some((p, params, lut)) = cache.as_ref() {
            if p == plan {
                return (params.clone(), lut.clone());
            }
        }
        let params = self.ctx.uniform("remap.params", &Self::params(plan));
        let lut = self.ctx.storage_with("remap.lut", &plan.lut.to_f32(), wgpu::BufferUsages::empty());
        *cache = Some((plan.clone(), params.clone(), lut.clone()));
        (params, lut)
    }

    /// Record one remap pass with `pipeline` from `src` (binding 1) into `dst` (binding 3).
    fn dispatch(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        plan: &RemapPlan,
        pipeline: &wgpu::ComputePipeline,
        src: wgpu::BindingResource<'_>,
        dst: wgpu::BindingResource<'_>,
        timer: Option<&super::context::PassTimer>,
    ) -> Result<()> {
        let ctx = &self.ctx;
        ctx.scoped("remap", || {
            let (params, lut) = self.plan_buffers(plan);
            let bg = self.bind(pipeline, &params, &lut, src, dst);
            Self::record(encoder, plan, pipeline, &bg, timer);
            Ok(())
        })
    }

    /// Remap an interleaved RGBA image with 1 (`u8`) or 2 (`u16`) bytes per channel and read the
    /// result back.
    pub fn remap_rgba<T: bytemuck::Pod + Default>(&self, plan: &RemapPlan, data: &[T]) -> Result<Vec<T>> {
        self.remap_rgba_timed(plan, data).map(|r| r.0)
    }

    /// [`remap_rgba`](Self::remap_rgba), with the kernel's GPU time where the device has
    /// timestamp queries.
    pub fn remap_rgba_timed<T: bytemuck::Pod + Default>(&self, plan: &RemapPlan, data: &[T]) -> Result<(Vec<T>, Option<std::time::Duration>)> {
        self.remap_rgba_via(plan, data, RemapIo::Auto)
    }

    /// [`remap_rgba_timed`](Self::remap_rgba_timed) through the given kind of GPU resource.
    /// Both give the same output; [`RemapIo::Buffers`] fails with [`Error::TooLarge`] where an
    /// image exceeds the storage-binding limit.
    pub fn remap_rgba_via<T: bytemuck::Pod + Default>(&self, plan: &RemapPlan, data: &[T], io: RemapIo) -> Result<(Vec<T>, Option<std::time::Duration>)> {
        let bpc = std::mem::size_of::<T>() as u32;
        let (iw, ih) = plan.in_size;
        let (ow, oh) = plan.out_size;
        let expected = u64::from(iw) * u64::from(ih) * 4;
        if data.len() as u64 != expected {
            return Err(Error::InvalidParameter {
                name: "image data",
                value: format!("{} values", data.len()),
                reason: "must hold 4 channels per pixel of the plan's input size",
            });
        }
        // One invocation per output pixel, in 16×16 workgroups.
        let groups = self.ctx.limits.max_compute_workgroups_per_dimension;
        if ow.div_ceil(16) > groups || oh.div_ceil(16) > groups {
            let needed = u64::from(ow.div_ceil(16).max(oh.div_ceil(16)));
            return Err(Error::TooLarge { width: ow, height: oh, limit_name: "max_compute_workgroups_per_dimension", limit: u64::from(groups), needed });
        }
        let (in_bytes, out_bytes) = (expected * u64::from(bpc), u64::from(ow) * u64::from(oh) * 4 * u64::from(bpc));
        let limit = self.ctx.max_binding();
        let fits = in_bytes.max(out_bytes) <= limit;
        match io {
            RemapIo::Textures => self.remap_rgba_textures(plan, data),
            RemapIo::Auto if !fits => self.remap_rgba_textures(plan, data),
            RemapIo::Buffers if !fits => {
                let (w, h) = if in_bytes >= out_bytes { (iw, ih) } else { (ow, oh) };
                Err(Error::TooLarge { width: w, height: h, limit_name: "max_storage_buffer_binding_size", limit, needed: in_bytes.max(out_bytes) })
            }
            RemapIo::Auto | RemapIo::Buffers => self.remap_rgba_buffers(plan, data, out_bytes),
        }
    }

    fn remap_rgba_buffers<T: bytemuck::Pod + Default>(&self, plan: &RemapPlan, data: &[T], out_bytes: u64) -> Result<(Vec<T>, Option<std::time::Duration>)> {
        let bpc = std::mem::size_of::<T>() as u32;
        let pipeline = self.buffer_pipeline(bpc)?;
        let ctx = &self.ctx;
        let (src, dst, rb) = ctx.scoped("remap", || {
            let src = ctx.storage_with("remap.src", data, wgpu::BufferUsages::empty());
            let dst = ctx.storage("remap.dst", out_bytes, wgpu::BufferUsages::COPY_SRC);
            let rb = ctx.readback("remap.readback", out_bytes);
            Ok((src, dst, rb))
        })?;
        let mut enc = ctx.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("remap") });
        let timer = super::context::PassTimer::new(ctx);
        self.dispatch(&mut enc, plan, &pipeline, src.as_entire_binding(), dst.as_entire_binding(), timer.as_ref())?;
        if let Some(t) = &timer {
            t.resolve(&mut enc);
        }
        ctx.scoped("remap", || {
            enc.copy_buffer_to_buffer(&dst, 0, &rb, 0, out_bytes);
            ctx.queue.submit([enc.finish()]);
            Ok(())
        })?;
        let out: Vec<T> = bytemuck::pod_collect_to_vec(&ctx.read("remap readback", &rb, out_bytes)?);
        drop((src, dst));
        let gpu = timer.as_ref().and_then(|t| t.read(ctx));
        Ok((out, gpu))
    }

    fn remap_rgba_textures<T: bytemuck::Pod + Default>(&self, plan: &RemapPlan, data: &[T]) -> Result<(Vec<T>, Option<std::time::Duration>)> {
        let bpc = std::mem::size_of::<T>() as u32;
        let format = match bpc {
            1 => wgpu::TextureFormat::Rgba8Uint,
            2 => wgpu::TextureFormat::Rgba16Uint,
            _ => return Err(Error::Gpu { stage: "remap", reason: "only 8- and 16-bit channels".into() }),
        };
        let (iw, ih) = plan.in_size;
        let (ow, oh) = plan.out_size;
        self.check_size(iw, ih)?;
        self.check_size(ow, oh)?;
        let ctx = &self.ctx;
        let texel = 4 * bpc;
        let row = ow * texel;
        let padded = row.next_multiple_of(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT);
        let rb_bytes = u64::from(padded) * u64::from(oh);
        if rb_bytes > ctx.limits.max_buffer_size {
            return Err(Error::TooLarge { width: ow, height: oh, limit_name: "max_buffer_size", limit: ctx.limits.max_buffer_size, needed: rb_bytes });
        }
        let (src, dst, rb) = ctx.scoped("remap", || {
            let src = texture(ctx, "remap.src", iw, ih, format, wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST);
            ctx.queue.write_texture(
                wgpu::TexelCopyTextureInfo { texture: &src, mip_level: 0, origin: wgpu::Origin3d::ZERO, aspect: wgpu::TextureAspect::All },
                bytemuck::cast_slice(data),
                wgpu::TexelCopyBufferLayout { offset: 0, bytes_per_row: Some(iw * texel), rows_per_image: Some(ih) },
                wgpu::Extent3d { width: iw, height: ih, depth_or_array_layers: 1 },
            );
            let dst = texture(ctx, "remap.dst", ow, oh, format, wgpu::TextureUsages::STORAGE_BINDING | wgpu::TextureUsages::COPY_SRC);
            let rb = ctx.readback("remap.readback", rb_bytes);
            Ok((src, dst, rb))
        })?;
        let mut enc = ctx.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("remap") });
        let sv = src.create_view(&wgpu::TextureViewDescriptor::default());
        let dv = dst.create_view(&wgpu::TextureViewDescriptor::default());
        let timer = super::context::PassTimer::new(ctx);
        self.encode_timed(&mut enc, plan, &sv, format, &dv, format, timer.as_ref())?;
        if let Some(t) = &timer {
            t.resolve(&mut enc);
        }
        ctx.scoped("remap", || {
            enc.copy_texture_to_buffer(
                wgpu::TexelCopyTextureInfo { texture: &dst, mip_level: 0, origin: wgpu::Origin3d::ZERO, aspect: wgpu::TextureAspect::All },
                wgpu::TexelCopyBufferInfo {
                    buffer: &rb,
                    layout: wgpu::TexelCopyBufferLayout { offset: 0, bytes_per_row: Some(padded), rows_per_image: Some(oh) },
                },
                wgpu::Extent3d { width: ow, height: oh, depth_or_array_layers: 1 },
            );
            ctx.queue.submit([enc.finish()]);
            Ok(())
        })?;
        let bytes = ctx.read("remap readback", &rb, rb_bytes)?;
        let mut out: Vec<T> = crate::limits::try_filled("the corrected image", (ow as usize) * (oh as usize) * 4, T::default())?;
        let out_bytes: &mut [u8] = bytemuck::cast_slice_mut(&mut out);
        for y in 0..oh as usize {
            let s = y * padded as usize;
            out_bytes[y * row as usize..(y + 1) * row as usize].copy_from_slice(&bytes[s..s + row as usize]);
        }
        let gpu = timer.as_ref().and_then(|t| t.read(ctx));
        Ok((out, gpu))
    }
}

/// Which GPU resources carry an image through [`RemapKernels::remap_rgba_via`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum RemapIo {
    /// Storage buffers where the image fits the storage-binding limit, textures otherwise.
    #[default]
    Auto,
    /// Packed RGBA in storage buffers (`remap_buffers.wgsl`).
    Buffers,
    /// A sampled texture in, a storage texture out (`remap_textures.wgsl`).
    Textures,
}
