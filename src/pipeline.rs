//! The whole method (Alg. 1): [`Corrector`] holds the device and the pipelines, built once, and
//! runs estimation and correction for as many images as you like.

use std::time::{Duration, Instant};

use image::DynamicImage;
use serde::{Deserialize, Serialize};

use crate::correct::RemapPlan;
use crate::edges::{self, EdgePoint, Edges, RecursiveGaussian};
use crate::error::{Error, Result};
use crate::gpu::edges::EdgeKernels;
use crate::gpu::hough::GpuHough;
use crate::gpu::remap::RemapKernels;
use crate::gpu::{BackendChoice, GpuContext};
use crate::hough::{self, HoughResult, HoughVoter};
use crate::lines::LinePoints;
use crate::model::{image_centre, DistortionModel};
use crate::params::{CorrectParams, EstimateParams};
use crate::solver::{self, Minimisation};

static CPU_VOTER: hough::CpuVoter = hough::CpuVoter { max_chunk_cells: 0 };

/// Smallest image side the method accepts (the cleaning and the gradient need a few pixels).
pub const MIN_SIDE: u32 = 8;

/// A grey-level image, 0–255 scale, row-major.
#[derive(Clone, Debug, PartialEq)]
pub struct GreyImage {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// `width × height` grey levels.
    pub data: Vec<f32>,
}

impl GreyImage {
    /// The grey levels of an image as the authors compute them, 0.3 R + 0.59 G + 0.11 B (alpha
    /// ignored), on a 0–255 scale whatever the bit depth.
    pub fn from_image(img: &DynamicImage) -> Self {
        let (width, height) = (img.width(), img.height());
        let data = match img {
            DynamicImage::ImageLuma8(g) => g.as_raw().iter().map(|&v| f32::from(v)).collect(),
            DynamicImage::ImageLumaA8(g) => g.as_raw().chunks_exact(2).map(|p| f32::from(p[0])).collect(),
            DynamicImage::ImageLuma16(g) => g.as_raw().iter().map(|&v| f32::from(v) / 257.0).collect(),
            DynamicImage::ImageLumaA16(g) => g.as_raw().chunks_exact(2).map(|p| f32::from(p[0]) / 257.0).collect(),
            DynamicImage::ImageRgb8(c) => c.as_raw().chunks_exact(3).map(|p| edges::grey(f32::from(p[0]), f32::from(p[1]), f32::from(p[2]))).collect(),
            DynamicImage::ImageRgba8(c) => c.as_raw().chunks_exact(4).map(|p| edges::grey(f32::from(p[0]), f32::from(p[1]), f32::from(p[2]))).collect(),
            DynamicImage::ImageRgb16(c) => c.as_raw().chunks_exact(3).map(|p| edges::grey(f32::from(p[0]), f32::from(p[1]), f32::from(p[2])) / 257.0).collect(),
            DynamicImage::ImageRgba16(c) => {
                c.as_raw().chunks_exact(4).map(|p| edges::grey(f32::from(p[0]), f32::from(p[1]), f32::from(p[2])) / 257.0).collect()
            }
            other => {
                let c = other.to_rgb32f();
                c.as_raw().chunks_exact(3).map(|p| edges::grey(p[0], p[1], p[2]) * 255.0).collect()
            }
        };
        GreyImage { width, height, data }
    }
}

/// Wall time of each stage of an estimate.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Timings {
    /// Gaussian and gradient on the GPU, with upload and readback.
    pub gradient: Duration,
    /// Of which GPU time of the kernels (timestamp queries, where the device has them).
    pub gradient_gpu: Option<Duration>,
    /// Thresholds, non-maximum suppression and hysteresis.
    pub canny: Duration,
    /// Edge cleaning (Alg. 3).
    pub cleaning: Duration,
    /// The first Hough call, over every distortion slice.
    pub first_hough: Duration,
    /// The iterative optimisation (Alg. 5): minimisations and one-slice Hough calls.
    pub optimisation: Duration,
    /// Of which the one-slice Hough calls.
    pub refinement_hough: Duration,
}

/// How the estimate went, for diagnostics and reports.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct EstimateReport {
    /// Edge points found by Canny.
    pub canny_points: usize,
    /// Edge points left after cleaning.
    pub edge_points: usize,
    /// Normalised parameter of the best slice of the first Hough call.
    pub first_p: f64,
    /// v_i (eq. 4) of every slice of the first call.
    pub slice_scores: Vec<f64>,
    /// Lines and points after the first Hough call.
    pub first_lines: usize,
    /// Points after the first Hough call.
    pub first_points: usize,
    /// Rounds of Alg. 5 (minimisation + Hough).
    pub rounds: u32,
    /// Point count after each round.
    pub round_points: Vec<usize>,
    /// Newton iterations over all minimisations.
    pub newton_iterations: u32,
    /// Stage timings.
    pub timings: Timings,
}

/// The result of an estimate.
#[derive(Clone, Debug)]
pub struct Estimate {
    /// The distortion model, in pixels of the input image.
    pub model: DistortionModel,
    /// Input width.
    pub width: u32,
    /// Input height.
    pub height: u32,
    /// The detected lines with their points (in the input image and corrected).
    pub lines: Vec<LinePoints>,
    /// The cleaned edge points the lines were searched in.
    pub edges: Vec<EdgePoint>,
    /// Mean squared distance from the corrected points to their lines (E of eq. 5 over the
    /// number of points) for the final model.
    pub error: f64,
    /// How it went.
    pub report: EstimateReport,
}

impl Estimate {
    /// Number of points on the lines.
    pub fn point_count(&self) -> usize {
        solver::count_points(&self.lines)
    }

    /// The normalised parameters (p1, p2) of the model (eq. 12–15).
    pub fn normalized(&self) -> (f64, f64) {
        self.model.normalized(self.width, self.height)
    }
}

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
    ctx: GpuContext,
    edges: EdgeKernels,
    hough: GpuHough,
    remap: RemapKernels,
    voter: VoterChoice,
}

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

impl Corrector {
    /// Find an adapter ([`BackendChoice::Auto`]) and build the pipelines.
    pub fn new() -> Result<Self> {
        Self::with_backend(BackendChoice::Auto)
    }

    /// Use the given backends.
    pub fn with_backend(choice: BackendChoice) -> Result<Self> {
        Self::from_context(GpuContext::new(choice)?)
    }

    /// Share the host application's device and queue.
    pub fn from_device(device: wgpu::Device, queue: wgpu::Queue) -> Result<Self> {
        Self::from_context(GpuContext::from_device(device, queue))
    }

    /// Build the pipelines on an existing context, and run each once on a tiny input so that
    /// drivers which compile at the first dispatch (llvmpipe) do it now rather than on the first
    /// image.
    pub fn from_context(ctx: GpuContext) -> Result<Self> {
        let c = Corrector { edges: EdgeKernels::new(&ctx)?, hough: GpuHough::new(&ctx, 0)?, remap: RemapKernels::new(&ctx)?, voter: VoterChoice::Auto, ctx };
        c.warm_up(false)?;
        Ok(c)
    }

    /// Choose where the Hough transform votes (default [`VoterChoice::Auto`]).
    pub fn with_voter(mut self, voter: VoterChoice) -> Self {
        self.voter = voter;
        if voter == VoterChoice::Gpu {
            let _ = self.warm_up(true);
        }
        self
    }

    /// Dispatch every kernel once on a tiny input (the Hough kernels only when they will be
    /// used, or with `hough`).
    pub fn warm_up(&self, hough: bool) -> Result<()> {
        let (w, h) = (16u32, 16u32);
        let filter = RecursiveGaussian::new(2.0, 4);
        self.edges.run(&self.ctx, &vec![0.0; (w * h) as usize], w, h, &filter, false)?;
        let plan = RemapPlan::new(&DistortionModel::identity(crate::ModelKind::Division, 7.5, 7.5), w, h, &CorrectParams::default())?;
        self.remap.remap_rgba(&plan, &vec![0u8; (w * h * 4) as usize])?;
        self.remap.remap_rgba(&plan, &vec![0u16; (w * h * 4) as usize])?;
        if hough || (self.voter == VoterChoice::Auto && !self.ctx.is_cpu()) || self.voter == VoterChoice::Gpu {
            let grid = hough::HoughGrid::new(&crate::HoughParams::default(), 20.0);
            let p = hough::VotePoint { x: 1.0, y: 2.0, angle: 3, _pad: 0 };
            self.hough.vote(&grid, &[vec![p; 4]], 0)?;
        }
        Ok(())
    }

    /// The voter that [`estimate`](Self::estimate) uses.
    pub fn voter(&self) -> &dyn HoughVoter {
        match self.voter {
            VoterChoice::Gpu => &self.hough,
            VoterChoice::Cpu => &CPU_VOTER,
            VoterChoice::Auto if self.ctx.is_cpu() => &CPU_VOTER,
            VoterChoice::Auto => &self.hough,
        }
    }

    /// The device context.
    pub fn context(&self) -> &GpuContext {
        &self.ctx
    }

    /// The Hough voter (for benches and tests).
    pub fn hough_voter(&self) -> &GpuHough {
        &self.hough
    }

    /// The edge kernels (for benches and tests).
    pub fn edge_kernels(&self) -> &EdgeKernels {
        &self.edges
    }

    /// The remap kernels (for benches, tests and texture-to-texture correction).
    pub fn remap_kernels(&self) -> &RemapKernels {
        &self.remap
    }

    fn check_image(width: u32, height: u32) -> Result<()> {
        if width < MIN_SIDE || height < MIN_SIDE {
            return Err(Error::TooSmall { width, height, min: MIN_SIDE });
        }
        Ok(())
    }

    /// Stage 1: Canny and cleaning.
    pub fn detect_edges(&self, grey: &GreyImage, params: &EstimateParams, timings: &mut Timings) -> Result<Edges> {
        Self::check_image(grey.width, grey.height)?;
        let t = Instant::now();
        let filter = RecursiveGaussian::new(params.edges.gaussian_sigma, params.edges.gaussian_iterations());
        let g = self.edges.run(&self.ctx, &grey.data, grey.width, grey.height, &filter, false)?;
        timings.gradient = t.elapsed();
        timings.gradient_gpu = g.gpu_time;
        let t = Instant::now();
        let mut e = edges::canny(&g.gx, &g.gy, grey.width as usize, grey.height as usize, &params.edges);
        timings.canny = t.elapsed();
        let t = Instant::now();
        edges::clean(&mut e, &params.clean);
        timings.cleaning = t.elapsed();
        Ok(e)
    }

    /// Estimate the distortion model of an image (stages 1–3).
    pub fn estimate(&self, image: &DynamicImage, params: &EstimateParams) -> Result<Estimate> {
        self.estimate_grey(&GreyImage::from_image(image), params)
    }

    /// One model for several images taken with the same lens and settings (each image's lines
    /// kept apart), for lenses where no single image has enough lines. The images must have the
    /// same size.
    pub fn estimate_joint(&self, images: &[&DynamicImage], params: &EstimateParams) -> Result<JointEstimate> {
        params.validate()?;
        let mut timings = Timings::default();
        let edges: Vec<Edges> = images.iter().map(|img| self.detect_edges(&GreyImage::from_image(img), params, &mut timings)).collect::<Result<_>>()?;
        let refs: Vec<&Edges> = edges.iter().collect();
        estimate_joint_from_edges(&refs, params, self.voter(), timings)
    }

    /// Estimate from a grey image.
    pub fn estimate_grey(&self, grey: &GreyImage, params: &EstimateParams) -> Result<Estimate> {
        params.validate()?;
        let mut timings = Timings::default();
        let edges = self.detect_edges(grey, params, &mut timings)?;
        estimate_from_edges(&edges, params, self.voter(), timings)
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
    /// let model = DistortionModel { kind: ModelKind::Division, k1: -2e-4, k2: 0.0, cx: 31.5, cy: 23.5 };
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
        self.remap.check_size(plan.out_size.0, plan.out_size.1)?;
        self.remap.encode(encoder, plan, src, src_format, dst, dst_format)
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
            let (data, t) = self.remap.remap_rgba_timed(plan, rgba.as_raw())?;
            let buf = image::ImageBuffer::<image::Rgba<u16>, _>::from_raw(ow, oh, data)
                .ok_or_else(|| Error::Gpu { stage: "remap", reason: "readback has the wrong size".into() })?;
            (DynamicImage::ImageRgba16(buf), t)
        } else {
            let rgba = image.to_rgba8();
            let (data, t) = self.remap.remap_rgba_timed(plan, rgba.as_raw())?;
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

/// Stages 2 and 3 from cleaned edges: the first Hough call over every slice, then Alg. 5.
pub fn estimate_from_edges(edges: &Edges, params: &EstimateParams, voter: &dyn HoughVoter, timings: Timings) -> Result<Estimate> {
    let mut j = estimate_joint_from_edges(&[edges], params, voter, timings)?;
    Ok(Estimate {
        model: j.model,
        width: j.width,
        height: j.height,
        lines: j.lines.pop().unwrap_or_default(),
        edges: edges.points.clone(),
        error: j.error,
        report: j.report,
    })
}

/// One model estimated from the lines of several images taken with the same lens and settings.
#[derive(Clone, Debug)]
pub struct JointEstimate {
    /// The shared model.
    pub model: DistortionModel,
    /// Width of every image.
    pub width: u32,
    /// Height of every image.
    pub height: u32,
    /// The lines of each image, kept apart.
    pub lines: Vec<Vec<LinePoints>>,
    /// Mean squared distance from the corrected points to their lines (Alg. 5), over all images.
    pub error: f64,
    /// How it went (counts summed over the images).
    pub report: EstimateReport,
}

/// Stages 2 and 3 for several images of one lens: in the first Hough call the reliability v_i of
/// a slice is summed over the images and the best slice is common; every image keeps its own
/// lines, and Alg. 5 minimises the sum of their energies with one model, running the one-slice
/// Hough call on every image each round.
pub fn estimate_joint_from_edges(sets: &[&Edges], params: &EstimateParams, voter: &dyn HoughVoter, mut timings: Timings) -> Result<JointEstimate> {
    let Some(first_set) = sets.first() else { return Err(Error::failed("no images")) };
    let (width, height) = (first_set.width, first_set.height);
    if let Some(other) = sets.iter().find(|e| (e.width, e.height) != (width, height)) {
        return Err(Error::param(
            "joint",
            format!("{}x{} and {}x{}", width, height, other.width, other.height),
            "the images of a joint estimate must have the same size",
        ));
    }
    let kind = params.model;
    let (cx, cy) = image_centre(width, height);
    let mut report =
        EstimateReport { canny_points: sets.iter().map(|e| e.canny_count).sum(), edge_points: sets.iter().map(|e| e.points.len()).sum(), ..Default::default() };
    if report.edge_points == 0 {
        return Err(Error::failed("no edges found"));
    }

    // Stage 2: the improved Hough transform over every distortion slice.
    let t = Instant::now();
    let identity = DistortionModel::identity(kind, cx, cy);
    let slices = params.hough.slices();
    let votes: Vec<hough::HoughVotes> =
        sets.iter().map(|e| hough::hough_votes(&e.points, &identity, kind, &slices, &params.hough, width, height, voter)).collect::<Result<_>>()?;
    let mut total = vec![0.0; slices.len()];
    for v in &votes {
        for (t, s) in total.iter_mut().zip(v.scores()) {
            *t += s;
        }
    }
    let best = hough::best_of(&total);
    let firsts: Vec<HoughResult> = votes.iter().map(|v| v.lines(best, &params.hough)).collect();
    drop(votes);
    timings.first_hough = t.elapsed();
    report.first_p = slices.get(best).copied().unwrap_or(0.0);
    report.slice_scores = total;
    report.first_lines = firsts.iter().map(|f| f.lines.len()).sum();
    report.first_points = firsts.iter().map(|f| f.point_count()).sum();
    if report.first_lines == 0 {
        return Err(Error::failed("no lines found"));
    }

    // Stage 3: Alg. 5.
    let t = Instant::now();
    let (model, lines, rounds, final_error) = iterative_optimisation(sets, firsts, params, voter, &mut report, &mut timings)?;
    timings.optimisation = t.elapsed();
    report.rounds = rounds;
    let points: usize = lines.iter().map(|l| solver::count_points(l)).sum();
    if points == 0 {
        return Err(Error::failed("too few points to estimate"));
    }
    // Alg. 5: the energy reached by the minimisation that gave the best model, over the number
    // of points of its lines.
    let error = final_error / points as f64;
    report.timings = timings;
    Ok(JointEstimate { model, width, height, lines, error, report })
}

/// Alg. 5: alternate the minimisation of E (Alg. 7) and a one-slice Hough call with the new
/// model while the point count grows by more than TOL, allowing `max_fails` rounds without
/// growth; keep the model and lines of the round with the most points. With several images, E
/// and the point count are sums over them.
fn iterative_optimisation(
    sets: &[&Edges],
    first: Vec<HoughResult>,
    params: &EstimateParams,
    voter: &dyn HoughVoter,
    report: &mut EstimateReport,
    timings: &mut Timings,
) -> Result<(DistortionModel, Vec<Vec<LinePoints>>, u32, f64)> {
    let (width, height) = (sets[0].width, sets[0].height);
    let s = &params.solver;
    // The one-parameter model of the best slice, k2 = 0, centre at the image centre.
    let mut previous_model = first[0].slice_model;
    let mut best_model = previous_model;
    let mut lines: Vec<Vec<LinePoints>> = first.into_iter().map(|f| f.lines).collect();
    let count = |l: &[Vec<LinePoints>]| l.iter().map(|x| solver::count_points(x)).sum::<usize>();
    let flat = |l: &[Vec<LinePoints>]| l.iter().flatten().cloned().collect::<Vec<LinePoints>>();
    let mut best_lines = lines.clone();
    let mut final_error = solver::energy(&flat(&lines), &previous_model);
    let mut num_points = count(&lines);
    let mut best_points = num_points;
    let mut next_points = num_points;
    let mut fails = 0;
    let mut rounds = 0;
    while (next_points as f64 > num_points as f64 * (1.0 + s.growth_tolerance) || fails < s.max_fails) && rounds < s.max_rounds {
        rounds += 1;
        let m: Minimisation = solver::minimise(&previous_model, &flat(&lines), width, height, s);
        report.newton_iterations += m.iterations;
        previous_model = m.model;
        let t = Instant::now();
        let found: Vec<Vec<LinePoints>> = sets
            .iter()
            .map(|e| hough::hough(&e.points, &previous_model, params.model, &[0.0], &params.hough, width, height, voter).map(|r| r.lines))
            .collect::<Result<_>>()?;
        timings.refinement_hough += t.elapsed();
        let local = count(&found);
        report.round_points.push(local);
        if local > next_points {
            if local > best_points {
                best_lines = found.clone();
                best_points = local;
                best_model = previous_model;
                final_error = m.energy;
            }
        } else {
            fails += 1;
        }
        num_points = next_points;
        next_points = local;
        lines = found;
    }
    Ok((best_model, best_lines, rounds, final_error))
}
