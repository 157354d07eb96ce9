//! The wgpu device and queue, how the adapter is chosen, and small helpers shared by the
//! pipelines (error scopes, uploads, readback).

use std::sync::mpsc;
use std::sync::Arc;

use crate::error::{Error, Result};

/// Which wgpu backends to try.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum BackendChoice {
    /// Vulkan, Metal or DX12 first; the GL backend if none of them has an adapter.
    #[default]
    Auto,
    /// Vulkan only (on a machine without a GPU: Mesa's lavapipe).
    Vulkan,
    /// OpenGL / GLES only (on a machine without a GPU: Mesa's llvmpipe).
    Gl,
    /// Metal only.
    Metal,
    /// DirectX 12 only.
    Dx12,
    /// No device at all: every stage runs natively on the CPU (the same results as on a CPU
    /// adapter, where every stage runs natively too, without the 50–130 ms of starting one).
    /// What [`Auto`](Self::Auto) takes for a [`Corrector`](crate::Corrector) on a Linux machine
    /// without a GPU ([`gpu_visible`]). Not a backend of [`GpuContext::new`].
    Cpu,
}

straighten_core::option_names!(BackendChoice, "backend", { Auto => "auto", Vulkan => "vulkan", Gl => "gl", Metal => "metal", Dx12 => "dx12", Cpu => "cpu" });

/// Whether this machine may have a GPU: false only on Linux when `/dev` lists no GPU device
/// (no `/dev/dri/renderD*` or `card*`, which every Mesa, AMD, Intel and virtual GPU has; no
/// `/dev/nvidia*`; no `/dev/kfd`, AMD's compute device; no `/dev/dxg`, the GPU of WSL). Then no
/// driver can reach a GPU, and looking for an adapter would only find a CPU one (lavapipe,
/// llvmpipe) after starting LLVM. True elsewhere, and when `/dev` cannot be read.
pub fn gpu_visible() -> bool {
    #[cfg(target_os = "linux")]
    {
        gpu_nodes_in(std::path::Path::new("/dev")).unwrap_or(true)
    }
    #[cfg(not(target_os = "linux"))]
    {
        true
    }
}

/// [`gpu_visible`] for a device directory `dev`: `None` when it cannot be read.
pub fn gpu_nodes_in(dev: &std::path::Path) -> Option<bool> {
    let names = |dir: &std::path::Path| -> Option<Vec<String>> {
        match std::fs::read_dir(dir) {
            Ok(rd) => Some(rd.filter_map(|e| e.ok()).filter_map(|e| e.file_name().into_string().ok()).collect()),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Some(Vec::new()),
            Err(_) => None,
        }
    };
    let top = names(dev)?;
    if top.is_empty() {
        // A /dev with nothing in it is not a machine's device directory.
        return None;
    }
    let dri = names(&dev.join("dri"))?;
    Some(top.iter().any(|n| n.starts_with("nvidia") || n == "kfd" || n == "dxg") || dri.iter().any(|n| n.starts_with("renderD") || n.starts_with("card")))
}

/// The backend `WGPU_BACKEND` names (wgpu's own variable: `cpu` is not one of its backends).
fn from_env() -> Option<BackendChoice> {
    std::env::var("WGPU_BACKEND").ok().and_then(|v| v.parse().ok()).filter(|b| !matches!(b, BackendChoice::Auto | BackendChoice::Cpu))
}

/// Whether every Vulkan/Metal/DX12 adapter is a CPU device (Mesa's lavapipe): there is one and
/// no GPU.
fn only_cpu_adapters() -> bool {
    let mut desc = wgpu::InstanceDescriptor::new_without_display_handle();
    desc.backends = wgpu::Backends::PRIMARY;
    let adapters = pollster::block_on(wgpu::Instance::new(desc).enumerate_adapters(wgpu::Backends::PRIMARY));
    !adapters.is_empty() && adapters.iter().all(|a| a.get_info().device_type == wgpu::DeviceType::Cpu)
}

impl BackendChoice {
    /// What a front end (the CLI, the Python package, [`crate::Corrector::with_backend`]) uses
    /// for this choice: [`Auto`](Self::Auto) becomes the backend named by `WGPU_BACKEND` when it
    /// is set to one, else [`Cpu`](Self::Cpu) where no GPU is visible ([`gpu_visible`]) and no
    /// stage is asked to run on the device (`device_stage`), else stays `Auto` (the adapter
    /// search of [`GpuContext::new`]). Other choices are kept.
    pub fn resolve(self, device_stage: bool) -> BackendChoice {
        match self {
            BackendChoice::Auto => match from_env() {
                Some(b) => b,
                None if !device_stage && !gpu_visible() => BackendChoice::Cpu,
                None => BackendChoice::Auto,
            },
            given => given,
        }
    }

    fn backends(self) -> wgpu::Backends {
        match self {
            BackendChoice::Auto | BackendChoice::Cpu => wgpu::Backends::PRIMARY,
            BackendChoice::Vulkan => wgpu::Backends::VULKAN,
            BackendChoice::Gl => wgpu::Backends::GL,
            BackendChoice::Metal => wgpu::Backends::METAL,
            BackendChoice::Dx12 => wgpu::Backends::DX12,
        }
    }
}

/// A device and queue with what the pipelines need to know about them.
///
/// Build one with [`GpuContext::new`] (it finds an adapter itself) or hand in the device and
/// queue of your application with [`GpuContext::from_device`]. `Device` and `Queue` are cheap
/// handles: clones share the same device.
#[derive(Clone, Debug)]
pub struct GpuContext {
    /// The device.
    pub device: wgpu::Device,
    /// Its queue.
    pub queue: wgpu::Queue,
    /// The adapter's description (name, backend, device type), when known.
    pub adapter_info: Option<wgpu::AdapterInfo>,
    /// The device's limits.
    pub limits: wgpu::Limits,
    lost: Arc<std::sync::Mutex<Option<String>>>,
    pipeline_cache: Option<wgpu::PipelineCache>,
}

impl GpuContext {
    /// Find an adapter for `choice`, create a device with the adapter's own limits and return
    /// the context: the one choice of every front end (the CLI, the Python package,
    /// [`crate::Corrector::new`]). [`BackendChoice::Auto`] takes `WGPU_BACKEND` when it is set to
    /// a backend's name; otherwise, on a machine whose only Vulkan adapter runs on the CPU
    /// (lavapipe), the GL backend on the same CPU (llvmpipe) when it is there (the same results,
    /// and memory that does not grow with every image: lavapipe keeps about 140 KB an image);
    /// otherwise Vulkan, Metal or DX12, and the GL backend when none of them has an adapter.
    ///
    /// [`BackendChoice::Cpu`] is no backend: it gives [`Error::NoDevice`].
    pub fn new(choice: BackendChoice) -> Result<Self> {
        let choice = match choice {
            BackendChoice::Auto => from_env().unwrap_or(BackendChoice::Auto),
            BackendChoice::Cpu => return Err(Error::NoDevice { what: "a device context" }),
            given => given,
        };
        if choice == BackendChoice::Auto && only_cpu_adapters() {
            if let Ok(gl) = pollster::block_on(Self::new_async(BackendChoice::Gl)) {
                if gl.is_cpu() {
                    return Ok(gl);
                }
            }
        }
        pollster::block_on(Self::new_async(choice))
    }

    async fn new_async(choice: BackendChoice) -> Result<Self> {
        let mut tried = vec![choice.backends()];
        if choice == BackendChoice::Auto {
            tried.push(wgpu::Backends::GL);
        }
        for backends in &tried {
            let mut desc = wgpu::InstanceDescriptor::new_without_display_handle();
            desc.backends = *backends;
            let instance = wgpu::Instance::new(desc);
            let options = wgpu::RequestAdapterOptions {
                power_preference: wgpu::PowerPreference::HighPerformance,
                force_fallback_adapter: false,
                compatible_surface: None,
                apply_limit_buckets: false,
            };
            let Ok(adapter) = instance.request_adapter(&options).await else { continue };
            return Self::from_adapter(&adapter).await;
        }
        let name = |b: &wgpu::Backends| match *b {
            wgpu::Backends::VULKAN => "Vulkan",
            wgpu::Backends::GL => "OpenGL",
            wgpu::Backends::METAL => "Metal",
            wgpu::Backends::DX12 => "DirectX 12",
            _ => "Vulkan/Metal/DirectX 12",
        };
        let names: Vec<&str> = tried.iter().map(name).collect();
        Err(Error::NoAdapter { backends: names.join(", then ") })
    }

    async fn from_adapter(adapter: &wgpu::Adapter) -> Result<Self> {
        let info = adapter.get_info();
        let limits = adapter.limits();
        // Compiled pipelines can be kept between runs where the backend allows it (Vulkan).
        let features = adapter.features() & (wgpu::Features::PIPELINE_CACHE | wgpu::Features::TIMESTAMP_QUERY);
        let desc = wgpu::DeviceDescriptor {
            label: Some("straighten"),
            required_features: features,
            required_limits: limits.clone(),
            experimental_features: wgpu::ExperimentalFeatures::disabled(),
            memory_hints: wgpu::MemoryHints::Performance,
            trace: wgpu::Trace::Off,
        };
        let (device, queue) = adapter.request_device(&desc).await.map_err(|e| Error::DeviceCreation { adapter: info.name.clone(), reason: e.to_string() })?;
        let lost = Arc::new(std::sync::Mutex::new(None));
        let slot = lost.clone();
        device.set_device_lost_callback(move |reason, message| {
            if let Ok(mut s) = slot.lock() {
                *s = Some(format!("{reason:?}: {message}"));
            }
        });
        // Errors inside our error scopes never reach this handler; anything else is recorded
        // instead of the default handler's panic.
        let slot = lost.clone();
        device.on_uncaptured_error(Arc::new(move |e: wgpu::Error| {
            if let Ok(mut s) = slot.lock() {
                if s.is_none() {
                    *s = Some(format!("uncaptured error: {e}"));
                }
            }
        }));
        let limits = device.limits();
        Ok(GpuContext { device, queue, adapter_info: Some(info), limits, lost, pipeline_cache: None })
    }

    /// Use a pipeline cache, seeded with `data` saved by an earlier run
    /// ([`pipeline_cache_data`](Self::pipeline_cache_data)), for the pipelines built from now
    /// on. Does nothing where the device lacks `Features::PIPELINE_CACHE`. Data from another
    /// adapter or driver version is detected and ignored by wgpu and the driver.
    pub fn use_pipeline_cache(&mut self, data: Option<&[u8]>) {
        if !self.device.features().contains(wgpu::Features::PIPELINE_CACHE) {
            return;
        }
        // SAFETY: wgpu checks the header of `data` (adapter and driver) and falls back to an
        // empty cache when it does not match (`fallback: true`); the data itself is only ever
        // what `get_data` of a cache on this kind of adapter returned.
        let cache = unsafe { self.device.create_pipeline_cache(&wgpu::PipelineCacheDescriptor { label: Some("straighten.pipelines"), data, fallback: true }) };
        self.pipeline_cache = Some(cache);
    }

    /// The pipeline cache's contents, to save for the next run.
    pub fn pipeline_cache_data(&self) -> Option<Vec<u8>> {
        self.pipeline_cache.as_ref().and_then(|c| c.get_data())
    }

    /// A file name for this adapter's pipeline cache (`None` where caching is not supported).
    pub fn pipeline_cache_key(&self) -> Option<String> {
        self.adapter_info.as_ref().and_then(wgpu::util::pipeline_cache_key)
    }

    /// Use a device and queue that the host application created. Its uncaptured-error handler
    /// and device-lost callback are left as the application set them; every operation of this
    /// crate runs inside its own error scopes.
    pub fn from_device(device: wgpu::Device, queue: wgpu::Queue) -> Self {
        let limits = device.limits();
        // The device knows its adapter: whether it is a CPU (lavapipe) decides the voter of
        // `VoterChoice::Auto` as for a context this crate made.
        let adapter_info = Some(device.adapter_info());
        GpuContext { device, queue, adapter_info, limits, lost: Arc::new(std::sync::Mutex::new(None)), pipeline_cache: None }
    }

    /// Like [`from_device`](Self::from_device), also recording the adapter's description.
    pub fn from_device_with_info(device: wgpu::Device, queue: wgpu::Queue, info: wgpu::AdapterInfo) -> Self {
        let mut c = Self::from_device(device, queue);
        c.adapter_info = Some(info);
        c
    }

    /// One line naming the adapter and backend, for `-v`.
    pub fn describe(&self) -> String {
        match &self.adapter_info {
            Some(i) => {
                let driver = [i.driver.as_str(), i.driver_info.as_str()].iter().filter(|s| !s.is_empty()).copied().collect::<Vec<_>>().join(" ");
                if driver.is_empty() {
                    format!("{} ({:?}, {:?})", i.name, i.backend, i.device_type)
                } else {
                    format!("{} ({:?}, {:?}, {driver})", i.name, i.backend, i.device_type)
                }
            }
            None => "host-provided device".to_string(),
        }
    }

    /// True when the adapter is a CPU implementation (lavapipe, llvmpipe, WARP).
    pub fn is_cpu(&self) -> bool {
        self.adapter_info.as_ref().is_some_and(|i| i.device_type == wgpu::DeviceType::Cpu)
    }

    /// The largest storage buffer binding this device allows, in bytes.
    pub fn max_binding(&self) -> u64 {
        u64::from(self.limits.max_storage_buffer_binding_size).min(self.limits.max_buffer_size)
    }

    fn check_lost(&self) -> Result<()> {
        if let Ok(s) = self.lost.lock() {
            if let Some(reason) = s.as_ref() {
                return Err(Error::DeviceLost { reason: reason.clone() });
            }
        }
        Ok(())
    }

    /// Run `f` inside validation, out-of-memory and internal error scopes; any error it caused
    /// becomes [`Error::Gpu`] for `stage`.
    pub(crate) fn scoped<T>(&self, stage: &'static str, f: impl FnOnce() -> Result<T>) -> Result<T> {
        self.check_lost()?;
        let internal = self.device.push_error_scope(wgpu::ErrorFilter::Internal);
        let oom = self.device.push_error_scope(wgpu::ErrorFilter::OutOfMemory);
        let validation = self.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let out = f();
        let errors = [pollster::block_on(validation.pop()), pollster::block_on(oom.pop()), pollster::block_on(internal.pop())];
        if let Some(e) = errors.into_iter().flatten().next() {
            return Err(self.classify(stage, &e.to_string()));
        }
        self.check_lost()?;
        out
    }

    /// Turn a wgpu error into ours. A destroyed or lost device shows up first as validation
    /// errors on its resources; its lost callback runs only once its queue has drained, so give it
    /// a moment before deciding.
    pub(crate) fn classify(&self, stage: &'static str, text: &str) -> Error {
        let _ = self.device.poll(wgpu::PollType::Poll);
        if let Err(e) = self.check_lost() {
            return e;
        }
        if !self.alive() {
            return Error::DeviceLost { reason: format!("the device stopped working during {stage}") };
        }
        Error::Gpu { stage, reason: one_line(text) }
    }

    /// Can the device still create a resource? (A destroyed or lost device cannot, whether or
    /// not its lost callback has run yet.)
    pub fn alive(&self) -> bool {
        let internal = self.device.push_error_scope(wgpu::ErrorFilter::Internal);
        let oom = self.device.push_error_scope(wgpu::ErrorFilter::OutOfMemory);
        let validation = self.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let probe = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("straighten.alive"),
            size: 4,
            usage: wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        self.queue.write_buffer(&probe, 0, &[0; 4]);
        let errors = [pollster::block_on(validation.pop()), pollster::block_on(oom.pop()), pollster::block_on(internal.pop())];
        drop(probe);
        errors.iter().all(Option::is_none)
    }

    /// Wait for all submitted work.
    pub(crate) fn wait(&self, stage: &'static str) -> Result<()> {
        self.device.poll(wgpu::PollType::wait_indefinitely()).map(|_| ()).map_err(|e| self.classify(stage, &e.to_string()))
    }

    /// A storage buffer holding `data`.
    pub(crate) fn storage_with<T: bytemuck::Pod>(&self, label: &'static str, data: &[T], extra: wgpu::BufferUsages) -> wgpu::Buffer {
        let bytes: &[u8] = bytemuck::cast_slice(data);
        let size = (bytes.len() as u64).max(16).next_multiple_of(4);
        let buffer = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some(label),
            size,
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST | extra,
            mapped_at_creation: false,
        });
        if !bytes.is_empty() {
            self.queue.write_buffer(&buffer, 0, bytes);
        }
        buffer
    }

    /// An uninitialised storage buffer of `size` bytes.
    pub(crate) fn storage(&self, label: &'static str, size: u64, extra: wgpu::BufferUsages) -> wgpu::Buffer {
        self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some(label),
            size: size.max(16).next_multiple_of(4),
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST | extra,
            mapped_at_creation: false,
        })
    }

    /// A uniform buffer holding `value`.
    pub(crate) fn uniform<T: bytemuck::Pod>(&self, label: &'static str, value: &T) -> wgpu::Buffer {
        let buffer = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some(label),
            size: std::mem::size_of::<T>() as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        self.queue.write_buffer(&buffer, 0, bytemuck::bytes_of(value));
        buffer
    }

    /// A buffer to copy results into and map for reading.
    pub(crate) fn readback(&self, label: &'static str, size: u64) -> wgpu::Buffer {
        self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some(label),
            size: size.max(16).next_multiple_of(4),
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        })
    }

    /// Map `buffer` (already holding the results of submitted work), copy `len` bytes out and
    /// unmap it.
    pub(crate) fn read(&self, stage: &'static str, buffer: &wgpu::Buffer, len: u64) -> Result<Vec<u8>> {
        if len == 0 {
            return Ok(Vec::new());
        }
        let slice = buffer.slice(..len.next_multiple_of(4));
        let (tx, rx) = mpsc::channel();
        slice.map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        self.wait(stage)?;
        match rx.recv() {
            Ok(Ok(())) => {}
            Ok(Err(e)) => return Err(self.classify(stage, &e.to_string())),
            Err(_) => return Err(self.classify(stage, "buffer mapping was cancelled")),
        }
        let out = {
            let view = slice.get_mapped_range().map_err(|e| self.classify(stage, &e.to_string()))?;
            let mut out = crate::limits::try_filled(stage, len as usize, 0u8)?;
            out.copy_from_slice(&view[..len as usize]);
            out
        };
        buffer.unmap();
        self.check_lost()?;
        Ok(out)
    }

    /// Build a compute pipeline from WGSL source with an automatic layout.
    pub(crate) fn compute_pipeline(&self, label: &'static str, source: &str, entry: &'static str, constants: &[(&str, f64)]) -> Result<wgpu::ComputePipeline> {
        self.scoped("pipeline creation", || {
            let module = self.device.create_shader_module(wgpu::ShaderModuleDescriptor { label: Some(label), source: wgpu::ShaderSource::Wgsl(source.into()) });
            Ok(self.device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some(label),
                layout: None,
                module: &module,
                entry_point: Some(entry),
                compilation_options: wgpu::PipelineCompilationOptions { constants, ..Default::default() },
                cache: self.pipeline_cache.as_ref(),
            }))
        })
    }

    /// A bind group for group 0 of `pipeline` with the given resources at bindings 0, 1, 2, …
    pub(crate) fn bind(&self, label: &'static str, pipeline: &wgpu::ComputePipeline, resources: &[wgpu::BindingResource<'_>]) -> wgpu::BindGroup {
        let entries: Vec<wgpu::BindGroupEntry<'_>> =
            resources.iter().enumerate().map(|(i, r)| wgpu::BindGroupEntry { binding: i as u32, resource: r.clone() }).collect();
        self.device.create_bind_group(&wgpu::BindGroupDescriptor { label: Some(label), layout: &pipeline.get_bind_group_layout(0), entries: &entries })
    }
}

/// GPU time of one compute pass, from timestamp queries, where the device has them.
pub(crate) struct PassTimer {
    set: wgpu::QuerySet,
    resolve: wgpu::Buffer,
    readback: wgpu::Buffer,
    period_ns: f32,
}

impl PassTimer {
    /// A timer, if the device has `TIMESTAMP_QUERY`.
    pub(crate) fn new(ctx: &GpuContext) -> Option<Self> {
        if !ctx.device.features().contains(wgpu::Features::TIMESTAMP_QUERY) {
            return None;
        }
        let set = ctx.device.create_query_set(&wgpu::QuerySetDescriptor { label: Some("straighten.timestamps"), ty: wgpu::QueryType::Timestamp, count: 2 });
        let resolve = ctx.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("straighten.timestamps.resolve"),
            size: 16,
            usage: wgpu::BufferUsages::QUERY_RESOLVE | wgpu::BufferUsages::COPY_SRC,
            mapped_at_creation: false,
        });
        let readback = ctx.readback("straighten.timestamps.readback", 16);
        Some(PassTimer { set, resolve, readback, period_ns: ctx.queue.get_timestamp_period() })
    }

    /// The writes to give the pass.
    pub(crate) fn writes(&self) -> wgpu::ComputePassTimestampWrites<'_> {
        wgpu::ComputePassTimestampWrites { query_set: &self.set, beginning_of_pass_write_index: Some(0), end_of_pass_write_index: Some(1) }
    }

    /// Record the copy of the results, after the pass.
    pub(crate) fn resolve(&self, enc: &mut wgpu::CommandEncoder) {
        enc.resolve_query_set(&self.set, 0..2, &self.resolve, 0);
        enc.copy_buffer_to_buffer(&self.resolve, 0, &self.readback, 0, 16);
    }

    /// The pass's GPU time, once the submission is done.
    pub(crate) fn read(&self, ctx: &GpuContext) -> Option<std::time::Duration> {
        let bytes = ctx.read("timestamps", &self.readback, 16).ok()?;
        let t: Vec<u64> = bytemuck::pod_collect_to_vec(&bytes);
        let ticks = t.get(1)?.checked_sub(*t.first()?)?;
        Some(std::time::Duration::from_nanos((ticks as f64 * f64::from(self.period_ns)) as u64))
    }
}

/// wgpu's messages span several lines ("Caused by: ..."); ours are one line.
pub(crate) fn one_line(text: &str) -> String {
    text.lines().map(str::trim).filter(|l| !l.is_empty() && *l != "Caused by:").collect::<Vec<_>>().join(": ")
}

/// Split `groups` workgroups into a 2-D dispatch that respects the 65 535 per-dimension limit.
pub(crate) fn dispatch_2d(groups: u32, max_per_dim: u32) -> (u32, u32) {
    let max = max_per_dim.max(1);
    if groups <= max {
        (groups.max(1), 1)
    } else {
        let y = groups.div_ceil(max);
        (groups.div_ceil(y), y)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A device directory with these entries (a name ending in `/` is a directory).
    fn dev(entries: &[&str]) -> tempfile::TempDir {
        let d = tempfile::tempdir().unwrap();
        for e in entries {
            let p = d.path().join(e.trim_end_matches('/'));
            if let Some(parent) = p.parent() {
                std::fs::create_dir_all(parent).unwrap();
            }
            if e.ends_with('/') {
                std::fs::create_dir_all(&p).unwrap();
            } else {
                std::fs::write(&p, b"").unwrap();
            }
        }
        d
    }

    #[test]
    fn a_gpu_is_visible_by_its_device_nodes() {
        // A container without a GPU: no DRM node, no NVIDIA, AMD compute or WSL device.
        assert_eq!(gpu_nodes_in(dev(&["null", "zero", "urandom", "shm/"]).path()), Some(false));
        // DRM without a render or card node (only its by-path links' directory) is no GPU.
        assert_eq!(gpu_nodes_in(dev(&["null", "dri/by-path/"]).path()), Some(false));
        for gpu in ["dri/renderD128", "dri/card0", "nvidia0", "nvidiactl", "kfd", "dxg"] {
            assert_eq!(gpu_nodes_in(dev(&["null", gpu]).path()), Some(true), "{gpu}");
        }
        // Nothing to go by: a directory that is missing, or empty, is not taken for a machine
        // without a GPU.
        assert_eq!(gpu_nodes_in(&std::path::Path::new("/nonexistent-straighten-dev")), None);
        assert_eq!(gpu_nodes_in(dev(&[]).path()), None);
    }

    #[test]
    fn only_auto_without_a_device_stage_may_resolve_to_no_device() {
        for given in [BackendChoice::Vulkan, BackendChoice::Gl, BackendChoice::Metal, BackendChoice::Dx12, BackendChoice::Cpu] {
            assert_eq!(given.resolve(false), given);
            assert_eq!(given.resolve(true), given);
        }
        // A stage asked of the device keeps the adapter search, whatever the machine.
        assert_ne!(BackendChoice::Auto.resolve(true), BackendChoice::Cpu);
        if std::env::var_os("WGPU_BACKEND").is_none() {
            let expect = if gpu_visible() { BackendChoice::Auto } else { BackendChoice::Cpu };
            assert_eq!(BackendChoice::Auto.resolve(false), expect);
        }
        assert!(matches!(GpuContext::new(BackendChoice::Cpu), Err(Error::NoDevice { .. })));
    }
}
