//! The device the tasks run on. [`Engine`] is what a task asks of the GPU stage; [`Devices`] opens
//! one (the first, and a new one after a device loss). The scheduler only sees these traits, so
//! tests put a double in place of the device (one that loses itself after a number of calls)
//! without any switch in the shipped binary.

use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;

use image::DynamicImage;

use straighten::{BackendChoice, Corrector, Error, Estimate, EstimateParams, GradientChoice, JointEstimate, RemapChoice, RemapPlan, VoterChoice};

use super::write::{commit, stage};

/// The GPU stage's work on one device.
pub trait Engine: Send + Sync {
    /// Estimate the distortion of one image (Alg. 1 to 5 of the paper).
    fn estimate(&self, image: &DynamicImage, params: &EstimateParams) -> Result<Estimate, Error>;
    /// Fit one model to the lines of several images.
    fn estimate_joint(&self, images: &[&DynamicImage], params: &EstimateParams) -> Result<JointEstimate, Error>;
    /// Correct an image through a plan; the kernel's time when the device measures it.
    fn correct(&self, image: &DynamicImage, plan: &RemapPlan) -> Result<(DynamicImage, Option<Duration>), Error>;
    /// The adapter, in words.
    fn describe(&self) -> String;
}

impl Engine for Corrector {
    fn estimate(&self, image: &DynamicImage, params: &EstimateParams) -> Result<Estimate, Error> {
        Corrector::estimate(self, image, params)
    }
    fn estimate_joint(&self, images: &[&DynamicImage], params: &EstimateParams) -> Result<JointEstimate, Error> {
        Corrector::estimate_joint(self, images, params)
    }
    fn correct(&self, image: &DynamicImage, plan: &RemapPlan) -> Result<(DynamicImage, Option<Duration>), Error> {
        self.correct_with_plan_timed(image, plan)
    }
    fn describe(&self) -> String {
        Corrector::describe(self)
    }
}

/// Opens devices.
pub trait Devices: Sync {
    /// A new device, its pipelines built.
    fn open(&self) -> Result<Arc<dyn Engine>, Error>;
}

/// The real GPU (or CPU adapter) chosen on the command line.
#[derive(Clone, Copy, Debug)]
pub struct Gpu {
    /// The wgpu backend.
    pub backend: BackendChoice,
    /// Where the Hough transform votes.
    pub voter: VoterChoice,
    /// Where the correction runs.
    pub remap: RemapChoice,
    /// Where the Gaussian and the gradient run.
    pub gradient: GradientChoice,
}

impl Devices for Gpu {
    fn open(&self) -> Result<Arc<dyn Engine>, Error> {
        Ok(Arc::new(make_corrector(self)?))
    }
}

/// Where compiled pipelines are kept between runs: `$XDG_CACHE_HOME/straighten` or
/// `~/.cache/straighten`.
fn cache_file(ctx: &straighten::GpuContext) -> Option<PathBuf> {
    let key = ctx.pipeline_cache_key()?;
    let base = std::env::var_os("XDG_CACHE_HOME")
        .map(PathBuf::from)
        .filter(|p| p.is_absolute())
        .or_else(|| std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".cache")))?;
    Some(base.join("straighten").join(format!("{key}.bin")))
}

/// The corrector of the command line's choices ([`Corrector::with_choices`]): without a device
/// where the backend resolves to `cpu` (`auto` on a machine without a GPU), else on the adapter
/// found, its pipelines built through the cache of earlier runs.
pub fn make_corrector(gpu: &Gpu) -> Result<Corrector, Error> {
    let device_stage = gpu.voter == VoterChoice::Gpu || gpu.remap == RemapChoice::Gpu || gpu.gradient == GradientChoice::Gpu;
    let backend = gpu.backend.resolve(device_stage);
    if backend == BackendChoice::Cpu {
        return Corrector::with_choices(backend, gpu.voter, gpu.remap, gpu.gradient);
    }
    let mut ctx = straighten::GpuContext::new(backend)?;
    let file = cache_file(&ctx);
    let data = file.as_ref().and_then(|f| std::fs::read(f).ok());
    ctx.use_pipeline_cache(data.as_deref());
    let c = Corrector::from_context(ctx)?.with_voter(gpu.voter)?.with_remap(gpu.remap).with_gradient(gpu.gradient);
    // Save what the cache holds now (the pipelines are built); a failure only costs time later.
    if let (Some(f), Some(now)) = (file, c.context().and_then(|c| c.pipeline_cache_data())) {
        if data.as_deref() != Some(now.as_slice()) {
            if let Ok(st) = stage(&f, &now) {
                let _ = commit(vec![st], true, false);
            }
        }
    }
    Ok(c)
}

/// Test doubles of the device.
#[cfg(test)]
pub mod double {
    use std::sync::atomic::{AtomicUsize, Ordering};

    use super::*;

    /// Real devices, but the `lose_at`-th call to any of them (counted from 0 over every device
    /// it opened) first destroys its device for real, as a driver reset would.
    pub struct LosingDevices {
        /// The real devices.
        pub gpu: Gpu,
        /// Which call loses its device.
        pub lose_at: usize,
        /// Calls so far, shared by every device opened.
        pub calls: Arc<AtomicUsize>,
    }

    struct Losing {
        inner: Corrector,
        lose_at: usize,
        calls: Arc<AtomicUsize>,
    }

    impl Losing {
        fn tick(&self) {
            if self.calls.fetch_add(1, Ordering::SeqCst) == self.lose_at {
                if let Some(c) = self.inner.context() {
                    c.device.destroy();
                }
            }
        }
    }

    impl Engine for Losing {
        fn estimate(&self, image: &DynamicImage, params: &EstimateParams) -> Result<Estimate, Error> {
            self.tick();
            self.inner.estimate(image, params)
        }
        fn estimate_joint(&self, images: &[&DynamicImage], params: &EstimateParams) -> Result<JointEstimate, Error> {
            self.tick();
            self.inner.estimate_joint(images, params)
        }
        fn correct(&self, image: &DynamicImage, plan: &RemapPlan) -> Result<(DynamicImage, Option<Duration>), Error> {
            self.tick();
            self.inner.correct_with_plan_timed(image, plan)
        }
        fn describe(&self) -> String {
            self.inner.describe()
        }
    }

    impl Devices for LosingDevices {
        fn open(&self) -> Result<Arc<dyn Engine>, Error> {
            let inner = make_corrector(&self.gpu)?;
            Ok(Arc::new(Losing { inner, lose_at: self.lose_at, calls: self.calls.clone() }))
        }
    }
}
