//! The façade of the whole method (Alg. 1): [`Corrector`] owns (or borrows) the device and the
//! pipelines, built and warmed up once (on a CPU adapter, whose stages run natively, at their
//! first use), and runs stage 1 (edges, on the device), stages 2–3
//! ([`crate::estimate`], on the CPU over a [`HoughVoter`]) and stage 4 (the remap, on the device)
//! for as many images as you like.

use std::sync::OnceLock;
use std::time::{Duration, Instant};

use image::DynamicImage;
use serde::{Deserialize, Serialize};

use crate::correct::{remap_banded, remap_native, RemapPlan, SourceMap};
pub use crate::edges::GreyImage;
use crate::edges::{self, Edges, RecursiveGaussian};
use crate::error::{Error, Result};
pub use crate::estimate::{estimate_from_edges, estimate_joint_from_edges, Estimate, EstimateReport, JointEstimate, Timings};
use crate::gpu::edges::EdgeKernels;
use crate::gpu::hough::GpuHough;
use crate::gpu::remap::RemapKernels;
use crate::gpu::{BackendChoice, GpuContext};
use crate::hough::{self, HoughVoter};
use crate::model::DistortionModel;
use crate::params::{CorrectParams, EstimateParams};

/// How many plans a [`Corrector`] remembers for the native correction (the source maps of those
/// that came back), and how many sources (8 bytes each) the maps may hold together beyond the
/// latest one.
const SOURCE_MAPS: usize = 4;
const SOURCE_MAP_POINTS: usize = 16 << 20;

static CPU_VOTER: hough::CpuVoter = hough::CpuVoter { max_chunk_cells: 0 };

/// Smallest image side the method accepts (the cleaning and the gradient need a few pixels).
pub use crate::edges::MIN_SIDE;

/// Estimates and corrects lens distortion with one device, created once.
///
/// ```no_run
/// # fn main() -> straighten::Result<()> {
/// let corrector = straighten::Corrector::new()?;
/// let img = image::open("examples/building.png").map_err(straighten::Error::Image)?;
/// let est = corrector.estimate(&img, &straighten::EstimateParams::default())?;
/// let fixed = corrector.correct(&img, &est.model, &straighten::CorrectParams::default())?;
/// # Ok(()) }
/// ```
#[derive(Debug)]
pub struct Corrector {
    /// The device; `None` for a corrector without one ([`Corrector::native`]), where every
    /// stage runs natively on the CPU.
    ctx: Option<GpuContext>,
    // The kernels, built at construction on a GPU and at their first use on a CPU adapter,
    // where every stage runs natively unless told otherwise (a cold Mesa shader cache costs
    // llvmpipe most of a second to compile them).
    edges: OnceLock<EdgeKernels>,
    hough: OnceLock<GpuHough>,
    remap: OnceLock<RemapKernels>,
    voter: VoterChoice,
    remap_choice: RemapChoice,
    gradient_choice: GradientChoice,
    /// The last few plans of the native correction, the latest first, with the source maps of
    /// those used more than once (a batch reuses one; a clip's frames, a luma and a chroma plan).
    source_maps: std::sync::Mutex<Vec<(RemapPlan, Option<std::sync::Arc<SourceMap>>)>>,
}

/// Where the correction (stage 4) runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum RemapChoice {
    /// The remap kernel on a GPU; on a CPU adapter (lavapipe, llvmpipe), the native CPU
    /// correction ([`crate::correct::remap_native`]), several times faster there than the
    /// emulated kernel and its copies, within one grey level of it.
    #[default]
    Auto,
    /// Always the remap kernel (`shaders/remap.wgsl`).
    Gpu,
    /// Always the native CPU correction.
    Cpu,
}

straighten_core::option_names!(RemapChoice, "remap", { Auto => "auto", Gpu => "gpu", Cpu => "cpu" });

/// Where the Gaussian and the gradient (stage 1's first two steps) run.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum GradientChoice {
    /// The kernels on a GPU; on a CPU adapter (lavapipe, llvmpipe), the native CPU path
    /// ([`crate::edges::smooth_gradient`]), several times faster there than the emulated
    /// kernels and their copies. The two agree to about 1e-3 of a grey level (the kernels may
    /// fuse a multiply and an add).
    #[default]
    Auto,
    /// Always the kernels (`shaders/gauss.wgsl`, `shaders/gradient.wgsl`).
    Gpu,
    /// Always the native CPU path.
    Cpu,
}

straighten_core::option_names!(GradientChoice, "gradient", { Auto => "auto", Gpu => "gpu", Cpu => "cpu" });

/// Where the Hough transform votes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum VoterChoice {
    /// The GPU kernels on a GPU; the native CPU voter on a CPU adapter (lavapipe, llvmpipe,
    /// WARP), where emulated atomics are several times slower than plain CPU code (see the
    /// bench report). Both give the same integer sums.
    #[default]
    Auto,
    /// Always the GPU kernels (`hough_vote.wgsl`, `hough_peaks.wgsl`).
    Gpu,
    /// Always the native CPU voter ([`hough::gather_chunk`]).
    Cpu,
}

straighten_core::option_names!(VoterChoice, "voter", { Auto => "auto", Gpu => "gpu", Cpu => "cpu" });

impl Corrector {
    /// Find an adapter ([`BackendChoice::Auto`]) and build the pipelines; on a Linux machine
    /// without a GPU, no device at all ([`Corrector::native`]).
    pub fn new() -> Result<Self> {
        Self::with_backend(BackendChoice::Auto)
    }

    /// Use the given backends ([`BackendChoice::resolve`]: `Auto` on a Linux machine without a
    /// GPU, and [`BackendChoice::Cpu`], give a corrector without a device).
    pub fn with_backend(choice: BackendChoice) -> Result<Self> {
        Self::with_choices(choice, VoterChoice::Auto, RemapChoice::Auto, GradientChoice::Auto)
    }

    /// The corrector of a front end's four choices (the CLI's `--backend`, `--voter`, `--remap`
    /// and `--gradient`; the Python package's arguments): without a device when the backend
    /// resolves to [`BackendChoice::Cpu`] ([`BackendChoice::resolve`]; a stage asked to run on
    /// the GPU keeps `Auto`'s adapter search), else on the adapter found.
    pub fn with_choices(backend: BackendChoice, voter: VoterChoice, remap: RemapChoice, gradient: GradientChoice) -> Result<Self> {
        let device_stage = voter == VoterChoice::Gpu || remap == RemapChoice::Gpu || gradient == GradientChoice::Gpu;
        let c = match backend.resolve(device_stage) {
            BackendChoice::Cpu => Self::native(),
            b => Self::from_context(GpuContext::new(b)?)?,
        };
        Ok(c.with_voter(voter)?.with_remap(remap).with_gradient(gradient))
    }

    /// A corrector on a device always: the adapter search of [`GpuContext::new`] for `choice`
    /// (on a machine without a GPU, Mesa's lavapipe or llvmpipe), never the device-free
    /// corrector that [`with_backend`](Self::with_backend) makes there. For the GPU kernels
    /// themselves (tests against their CPU twins, benches).
    pub fn on_device(choice: BackendChoice) -> Result<Self> {
        Self::from_context(GpuContext::new(choice)?)
    }

    /// A corrector without a device: every stage (the Gaussian and the gradient, the Hough
    /// votes, the correction) runs natively on the CPU, as on a CPU adapter, with the same
    /// results and without the 50–130 ms of starting one. A stage asked of the GPU
    /// ([`VoterChoice::Gpu`], …) and [`correct_texture`](Self::correct_texture) give
    /// [`Error::NoDevice`].
    pub fn native() -> Self {
        Self::make(None)
    }

    fn make(ctx: Option<GpuContext>) -> Self {
        Corrector {
            edges: OnceLock::new(),
            hough: OnceLock::new(),
            remap: OnceLock::new(),
            voter: VoterChoice::Auto,
            remap_choice: RemapChoice::Auto,
            gradient_choice: GradientChoice::Auto,
            source_maps: std::sync::Mutex::new(Vec::new()),
            ctx,
        }
    }

    /// Share the host application's device and queue.
    pub fn from_device(device: wgpu::Device, queue: wgpu::Queue) -> Result<Self> {
        Self::from_context(GpuContext::from_device(device, queue))
    }

    /// Build the pipelines on an existing context, and run each once on a tiny input so that
    /// drivers which compile at the first dispatch do it now rather than on the first image. On
    /// a CPU adapter (lavapipe, llvmpipe), where every stage runs natively by default, they are
    /// built at their first use instead: choosing the GPU voter with
    /// [`with_voter`](Self::with_voter) builds and warms every kernel then; a GPU remap or
    /// gradient builds its kernels at the first image that needs them, which returns any error in
    /// building them.
    pub fn from_context(ctx: GpuContext) -> Result<Self> {
        let c = Self::make(Some(ctx));
        if !c.is_cpu() {
            c.warm_up(false)?;
        }
        Ok(c)
    }

    /// True when the stages run on the CPU by default: a CPU adapter (lavapipe, llvmpipe,
    /// WARP), or no device ([`Corrector::native`]).
    pub fn is_cpu(&self) -> bool {
        self.ctx.as_ref().is_none_or(GpuContext::is_cpu)
    }

    /// The adapter in one line (as `straighten -v` prints it), or that there is no device.
    pub fn describe(&self) -> String {
        match &self.ctx {
            Some(c) => c.describe(),
            None => "none (no device: every stage runs natively on the CPU)".to_string(),
        }
    }

    /// Whether the kernels of the edges, the Hough transform and the remap are built yet.
    pub fn kernels_built(&self) -> [bool; 3] {
        [self.edges.get().is_some(), self.hough.get().is_some(), self.remap.get().is_some()]
    }

    /// Choose where the Hough transform votes (default [`VoterChoice::Auto`]). Choosing the GPU
    /// warms its Hough kernels up; an error doing so (the device lost, a driver that cannot run
    /// them) is returned, not left for the first image.
    pub fn with_voter(mut self, voter: VoterChoice) -> Result<Self> {
        self.voter = voter;
        if voter == VoterChoice::Gpu {
            self.device("the GPU voter")?;
            self.warm_up(true)?;
        }
        Ok(self)
    }

    /// Choose where the correction runs (default [`RemapChoice::Auto`]).
    pub fn with_remap(mut self, remap: RemapChoice) -> Self {
        self.remap_choice = remap;
        self
    }

    /// Choose where the Gaussian and the gradient run (default [`GradientChoice::Auto`]).
    pub fn with_gradient(mut self, gradient: GradientChoice) -> Self {
        self.gradient_choice = gradient;
        self
    }

    /// Whether [`detect_edges`](Self::detect_edges) smooths and differentiates natively on the
    /// CPU.
    pub fn native_gradient(&self) -> bool {
        match self.gradient_choice {
            GradientChoice::Auto => self.is_cpu(),
            GradientChoice::Gpu => false,
            GradientChoice::Cpu => true,
        }
    }

    /// Whether [`estimate`](Self::estimate) votes with the native CPU voter.
    pub fn native_voter(&self) -> bool {
        match self.voter {
            VoterChoice::Auto => self.is_cpu(),
            VoterChoice::Gpu => false,
            VoterChoice::Cpu => true,
        }
    }

    /// Whether [`correct`](Self::correct) runs natively on the CPU.
    pub fn native_remap(&self) -> bool {
        match self.remap_choice {
            RemapChoice::Auto => self.is_cpu(),
            RemapChoice::Gpu => false,
            RemapChoice::Cpu => true,
        }
    }

    /// The source map of `plan` when the plan has been used before (made on its second use, then
    /// kept while it is among the last [`SOURCE_MAPS`]); `None` on its first use, when the
    /// correction maps a band of rows at a time instead ([`remap_banded`]: an estimate's own
    /// plan is used once, and its whole map, 16 bytes a pixel with the 8-bit taps, would be
    /// written and read once).
    fn source_map(&self, plan: &RemapPlan) -> Result<Option<std::sync::Arc<SourceMap>>> {
        let mut cache = self.source_maps.lock().unwrap_or_else(|e| e.into_inner());
        let map = match cache.iter().position(|(p, _)| p == plan) {
            Some(i) => {
                let (p, map) = cache.remove(i);
                let map = match map {
                    Some(map) => map,
                    None => std::sync::Arc::new(SourceMap::new(plan)?),
                };
                cache.insert(0, (p, Some(map.clone())));
                Some(map)
            }
            None => {
                cache.insert(0, (plan.clone(), None));
                None
            }
        };
        // The latest is always kept; older ones while they are few and their maps small together.
        let mut held = 0;
        let keep = cache.iter().take(SOURCE_MAPS).take_while(|(_, m)| {
            held += m.as_ref().map_or(0, |m| m.source.len());
            held <= SOURCE_MAP_POINTS
        });
        let keep = keep.count().max(1);
        cache.truncate(keep);
        Ok(map)
    }

    /// The native CPU correction of `image`, in its own channels and depth (floats at 16 bits,
    /// as the kernel's path).
    fn correct_native(&self, image: &DynamicImage, plan: &RemapPlan) -> Result<DynamicImage> {
        use image::ImageBuffer;
        let map = self.source_map(plan)?;
        let (ow, oh) = plan.out_size;
        let wrong = || Error::InvalidParameter { name: "image data", value: "a buffer".into(), reason: "has the wrong size for the plan" };
        macro_rules! native {
            ($buf:expr, $channels:expr, $variant:ident) => {
                DynamicImage::$variant(
                    ImageBuffer::from_raw(
                        ow,
                        oh,
                        match &map {
                            Some(map) => remap_native(plan, map, $buf.as_raw(), $channels)?,
                            None => remap_banded(plan, $buf.as_raw(), $channels)?,
                        },
                    )
                    .ok_or_else(wrong)?,
                )
            };
        }
        Ok(match image {
            DynamicImage::ImageLuma8(b) => native!(b, 1, ImageLuma8),
            DynamicImage::ImageLumaA8(b) => native!(b, 2, ImageLumaA8),
            DynamicImage::ImageRgb8(b) => native!(b, 3, ImageRgb8),
            DynamicImage::ImageRgba8(b) => native!(b, 4, ImageRgba8),
            DynamicImage::ImageLuma16(b) => native!(b, 1, ImageLuma16),
            DynamicImage::ImageLumaA16(b) => native!(b, 2, ImageLumaA16),
            DynamicImage::ImageRgb16(b) => native!(b, 3, ImageRgb16),
            DynamicImage::ImageRgba16(b) => native!(b, 4, ImageRgba16),
            DynamicImage::ImageRgb32F(_) => DynamicImage::ImageRgb32F(native!(image.to_rgba16(), 4, ImageRgba16).to_rgb32f()),
            DynamicImage::ImageRgba32F(_) => DynamicImage::ImageRgba32F(native!(image.to_rgba16(), 4, ImageRgba16).to_rgba32f()),
            other => native!(other.to_rgba8(), 4, ImageRgba8),
        })
    }

    /// Dispatch every kernel once on a tiny input (the Hough kernels only when they will be
    /// used, or with `hough`).
    pub fn warm_up(&self, hough: bool) -> Result<()> {
        let (w, h) = (16u32, 16u32);
        let filter = RecursiveGaussian::new(2.0, 4);
        self.edge_kernels()?.run(self.device("the GPU kernels")?, &vec![0.0; (w * h) as usize], w, h, &filter, false)?;
        let plan = RemapPlan::new(&DistortionModel::identity(crate::ModelKind::Division, 7.5, 7.5), w, h, &CorrectParams::default())?;
        self.remap_kernels()?.remap_rgba(&plan, &vec![0u8; (w * h * 4) as usize])?;
        self.remap_kernels()?.remap_rgba(&plan, &vec![0u16; (w * h * 4) as usize])?;
        if hough || !self.native_voter() {
            let grid = hough::HoughGrid::new(&crate::HoughParams::default(), 20.0);
            let p = hough::VotePoint { x: 1.0, y: 2.0, angle: 3, _pad: 0 };
            self.hough_voter()?.vote(&grid, &[vec![p; 4]], 0)?;
        }
        Ok(())
    }

    /// The voter that [`estimate`](Self::estimate) uses (building the GPU kernels if they are
    /// not built yet).
    pub fn voter(&self) -> Result<&dyn HoughVoter> {
        Ok(if self.native_voter() { &CPU_VOTER } else { self.hough_voter()? })
    }

    /// The device context; `None` for a corrector without a device ([`Corrector::native`]).
    pub fn context(&self) -> Option<&GpuContext> {
        self.ctx.as_ref()
    }

    /// The device context, or [`Error::NoDevice`] naming `what` needed it.
    fn device(&self, what: &'static str) -> Result<&GpuContext> {
        self.ctx.as_ref().ok_or(Error::NoDevice { what })
    }

    /// The GPU Hough voter (for benches and tests), built at the first call on a CPU adapter.
    pub fn hough_voter(&self) -> Result<&GpuHough> {
        built(&self.hough, || GpuHough::new(self.device("the GPU voter")?, 0))
    }

    /// The edge kernels (for benches and tests), built at the first call on a CPU adapter.
    pub fn edge_kernels(&self) -> Result<&EdgeKernels> {
        built(&self.edges, || EdgeKernels::new(self.device("the GPU gradient")?))
    }

    /// The remap kernels (for benches, tests and texture-to-texture correction), built at the
    /// first call on a CPU adapter.
    pub fn remap_kernels(&self) -> Result<&RemapKernels> {
        built(&self.remap, || RemapKernels::new(self.device("the GPU correction")?))
    }

    /// Stage 1: Canny and cleaning.
    pub fn detect_edges(&self, grey: &GreyImage, params: &EstimateParams, timings: &mut Timings) -> Result<Edges> {
        edges::check_size(grey.width, grey.height)?;
        let t = Instant::now();
        let filter = RecursiveGaussian::new(params.edges.gaussian_sigma_px, params.edges.gaussian_iterations());
        let (w, h) = (grey.width as usize, grey.height as usize);
        if grey.data.len() != w * h {
            return Err(Error::param("grey image", grey.data.len(), "holds a number of grey levels other than width x height"));
        }
        let (gx, gy) = if self.native_gradient() {
            edges::smooth_gradient(&grey.data, w, h, &filter)
        } else {
            let g = self.edge_kernels()?.run(self.device("the GPU gradient")?, &grey.data, grey.width, grey.height, &filter, false)?;
            timings.gradient_gpu = g.gpu_time;
            (g.gx, g.gy)
        };
        timings.gradient = t.elapsed();
        Ok(edges::detect_from_gradient(grey, &gx, &gy, params, timings))
    }

    /// Estimate the distortion model of an image (stages 1–3).
    pub fn estimate(&self, image: &DynamicImage, params: &EstimateParams) -> Result<Estimate> {
        // The bounds first: the grey copy is four bytes a pixel.
        edges::check_size(image.width(), image.height())?;
        self.estimate_grey(&GreyImage::from_image(image), params)
    }

    /// One model for several images taken with the same lens and settings (each image's lines
    /// kept apart), for lenses where no single image has enough lines. The images must have the
    /// same size.
    pub fn estimate_joint(&self, images: &[&DynamicImage], params: &EstimateParams) -> Result<JointEstimate> {
        params.validate()?;
        self.on_pool(|| {
            let mut timings = Timings::default();
            let edges: Vec<Edges> = images
                .iter()
                .map(|img| {
                    edges::check_size(img.width(), img.height())?;
                    self.detect_edges(&GreyImage::from_image(img), params, &mut timings)
                })
                .collect::<Result<_>>()?;
            let refs: Vec<&Edges> = edges.iter().collect();
            estimate_joint_from_edges(&refs, params, self.voter()?, timings)
        })
    }

    /// Estimate from a grey image.
    pub fn estimate_grey(&self, grey: &GreyImage, params: &EstimateParams) -> Result<Estimate> {
        params.validate()?;
        self.on_pool(|| {
            let mut timings = Timings::default();
            let edges = self.detect_edges(grey, params, &mut timings)?;
            estimate_from_edges(&edges, params, self.voter()?, timings)
        })
    }

    /// `f` run on a thread of the rayon pool where the estimate runs on the CPU alone (the
    /// gradient and the voter native), so that its many parallel loops split their work there
    /// instead of each handing a job to the pool from outside and waiting for it (a sleep and a
    /// wake-up of the calling thread per loop); else on the calling thread, which may wait on
    /// the device without holding a thread of the pool.
    fn on_pool<R: Send>(&self, f: impl FnOnce() -> R + Send) -> R {
        if self.native_gradient() && self.native_voter() && rayon::current_thread_index().is_none() {
            rayon::join(f, || ()).0
        } else {
            f()
        }
    }

    /// Correct an image with a model (stage 4), keeping its colour type and bit depth.
    pub fn correct(&self, image: &DynamicImage, model: &DistortionModel, params: &CorrectParams) -> Result<DynamicImage> {
        let (w, h) = (image.width(), image.height());
        let plan = RemapPlan::new(model, w, h, params)?;
        self.correct_with_plan(image, &plan)
    }

    /// Correct a texture of the host application into another, on the device, without a trip
    /// through the CPU: the remap is recorded into `encoder`, which the host submits. `src` is
    /// a view of a 2-D texture with `TEXTURE_BINDING` usage in one of `Rgba8Unorm`,
    /// `Rgba8UnormSrgb`, `Bgra8Unorm(Srgb)`, `Rgba16Float`, `Rgba32Float`, `Rgba8Uint`,
    /// `Rgba16Uint`; `dst` a view of a texture of `plan.out_size` with `STORAGE_BINDING` usage in
    /// `Rgba8Unorm`, `Rgba16Float`, `Rgba32Float`, `Rgba8Uint` or `Rgba16Uint`. (An sRGB source is
    /// read as linear values, which a unorm destination stores as they are; use `Rgba16Float` to
    /// keep them.) The plan can be made once per video and reused for every frame.
    ///
    /// ```
    /// # fn main() -> Result<(), Box<dyn std::error::Error>> {
    /// use straighten::{Corrector, CorrectParams, DistortionModel, ModelKind, RemapPlan};
    /// // The application's own device (here: any adapter; the example does nothing without one).
    /// let instance = wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle());
    /// let Ok(adapter) = pollster::block_on(instance.request_adapter(&Default::default())) else { return Ok(()) };
    /// let (device, queue) = pollster::block_on(adapter.request_device(&Default::default()))?;
    /// let corrector = Corrector::from_device(device.clone(), queue.clone())?;
    ///
    /// let (w, h) = (64, 48);
    /// let texture = |usage| device.create_texture(&wgpu::TextureDescriptor {
    ///     label: None,
    ///     size: wgpu::Extent3d { width: w, height: h, depth_or_array_layers: 1 },
    ///     mip_level_count: 1,
    ///     sample_count: 1,
    ///     dimension: wgpu::TextureDimension::D2,
    ///     format: wgpu::TextureFormat::Rgba8Unorm,
    ///     usage,
    ///     view_formats: &[],
    /// });
    /// let frame = texture(wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST);
    /// let fixed = texture(wgpu::TextureUsages::STORAGE_BINDING | wgpu::TextureUsages::COPY_SRC);
    ///
    /// let model = DistortionModel { kind: ModelKind::Division, k1: -2e-4, k2: 0.0, cx: 31.5, cy: 23.5, circle: None };
    /// let plan = RemapPlan::new(&model, w, h, &CorrectParams::default())?;
    /// let mut encoder = device.create_command_encoder(&Default::default());
    /// corrector.correct_texture(
    ///     &mut encoder,
    ///     &plan,
    ///     &frame.create_view(&Default::default()),
    ///     wgpu::TextureFormat::Rgba8Unorm,
    ///     &fixed.create_view(&Default::default()),
    ///     wgpu::TextureFormat::Rgba8Unorm,
    /// )?;
    /// queue.submit([encoder.finish()]);
    /// # Ok(()) }
    /// ```
    pub fn correct_texture(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        plan: &RemapPlan,
        src: &wgpu::TextureView,
        src_format: wgpu::TextureFormat,
        dst: &wgpu::TextureView,
        dst_format: wgpu::TextureFormat,
    ) -> Result<()> {
        self.remap_kernels()?.encode(encoder, plan, src, src_format, dst, dst_format)
    }

    /// Correct an image with a plan made beforehand (to reuse it for many frames).
    pub fn correct_with_plan(&self, image: &DynamicImage, plan: &RemapPlan) -> Result<DynamicImage> {
        self.correct_with_plan_timed(image, plan).map(|r| r.0)
    }

    /// [`correct_with_plan`](Self::correct_with_plan), with the remap kernel's GPU time where the
    /// device has timestamp queries.
    pub fn correct_with_plan_timed(&self, image: &DynamicImage, plan: &RemapPlan) -> Result<(DynamicImage, Option<Duration>)> {
        if (image.width(), image.height()) != plan.in_size {
            return Err(Error::param("image size", format!("{}x{}", image.width(), image.height()), "differs from the size the correction was planned for"));
        }
        if self.native_remap() {
            return self.correct_native(image, plan).map(|i| (i, None));
        }
        let (ow, oh) = plan.out_size;
        let sixteen = matches!(
            image,
            DynamicImage::ImageLuma16(_)
                | DynamicImage::ImageLumaA16(_)
                | DynamicImage::ImageRgb16(_)
                | DynamicImage::ImageRgba16(_)
                | DynamicImage::ImageRgb32F(_)
                | DynamicImage::ImageRgba32F(_)
        );
        let (out, gpu) = if sixteen {
            let rgba = image.to_rgba16();
            let (data, t) = self.remap_kernels()?.remap_rgba_timed(plan, rgba.as_raw())?;
            let buf = image::ImageBuffer::<image::Rgba<u16>, _>::from_raw(ow, oh, data)
                .ok_or_else(|| Error::Gpu { stage: "remap", reason: "readback has the wrong size".into() })?;
            (DynamicImage::ImageRgba16(buf), t)
        } else {
            let rgba = image.to_rgba8();
            let (data, t) = self.remap_kernels()?.remap_rgba_timed(plan, rgba.as_raw())?;
            let buf = image::ImageBuffer::<image::Rgba<u8>, _>::from_raw(ow, oh, data)
                .ok_or_else(|| Error::Gpu { stage: "remap", reason: "readback has the wrong size".into() })?;
            (DynamicImage::ImageRgba8(buf), t)
        };
        Ok((
            match image {
                DynamicImage::ImageLuma8(_) => DynamicImage::ImageLuma8(out.to_luma8()),
                DynamicImage::ImageLumaA8(_) => DynamicImage::ImageLumaA8(out.to_luma_alpha8()),
                DynamicImage::ImageRgb8(_) => DynamicImage::ImageRgb8(out.to_rgb8()),
                DynamicImage::ImageLuma16(_) => DynamicImage::ImageLuma16(out.to_luma16()),
                DynamicImage::ImageLumaA16(_) => DynamicImage::ImageLumaA16(out.to_luma_alpha16()),
                DynamicImage::ImageRgb16(_) => DynamicImage::ImageRgb16(out.to_rgb16()),
                DynamicImage::ImageRgb32F(_) => DynamicImage::ImageRgb32F(out.to_rgb32f()),
                DynamicImage::ImageRgba32F(_) => DynamicImage::ImageRgba32F(out.to_rgba32f()),
                _ => out,
            },
            gpu,
        ))
    }
}

/// The value of `cell`, made by `make` if it is not there yet. Two threads may both make it; the
/// first one stored is kept (the same pipelines either way).
fn built<'a, T>(cell: &'a OnceLock<T>, make: impl FnOnce() -> Result<T>) -> Result<&'a T> {
    if let Some(v) = cell.get() {
        return Ok(v);
    }
    let _ = cell.set(make()?);
    cell.get().ok_or_else(|| Error::Gpu { stage: "pipelines", reason: "a pipeline was built but not kept".into() })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_native_estimate_runs_on_the_pool_and_one_that_may_wait_on_a_device_does_not() {
        // On a thread of the pool, the estimate's parallel loops split there instead of each
        // being handed over from outside and waited for.
        let on_pool = |c: &Corrector| c.on_pool(|| rayon::current_thread_index().is_some());
        assert!(on_pool(&Corrector::native()));
        // Already on the pool: run where it is (no job handed over).
        let here = rayon::scope(|_| (rayon::current_thread_index(), Corrector::native().on_pool(rayon::current_thread_index)));
        assert_eq!(here.0, here.1);
        assert!(here.0.is_some());
        // A stage on the GPU waits on the device: on the calling thread.
        let mut gpu_voter = Corrector::native();
        gpu_voter.voter = VoterChoice::Gpu;
        assert!(!on_pool(&gpu_voter));
        assert!(!on_pool(&Corrector::native().with_gradient(GradientChoice::Gpu)));
        // The estimate itself, on the pool, is the one made from its edges on this thread.
        let img = image::open(concat!(env!("CARGO_MANIFEST_DIR"), "/examples/building.png")).unwrap();
        let p = EstimateParams::default();
        let c = Corrector::native();
        let mut timings = Timings::default();
        let edges = c.detect_edges(&GreyImage::from_image(&img), &p, &mut timings).unwrap();
        let direct = estimate_from_edges(&edges, &p, c.voter().unwrap(), timings).unwrap();
        assert_eq!(c.estimate(&img, &p).unwrap().model, direct.model);
    }
}
