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
}

impl BackendChoice {
    fn backends(self) -> wgpu::Backends {
        match self {
            BackendChoice::Auto => wgpu::Backends::PRIMARY,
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
}

impl GpuContext {
    /// Find an adapter for `choice`, create a device with the adapter's own limits and return
    /// the context. With [`BackendChoice::Auto`], the GL backend is tried when no Vulkan, Metal
    /// or DX12 adapter exists.
    pub fn new(choice: BackendChoice) -> Result<Self> {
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
        let desc = wgpu::DeviceDescriptor {
            label: Some("straighten"),
            required_features: wgpu::Features::empty(),
            required_limits: limits.clone(),
            experimental_features: wgpu::ExperimentalFeatures::disabled(),
            memory_hints: wgpu::MemoryHints::Performance,
            trace: wgpu::Trace::Off,
        };
        let (device, queue) = adapter.request_device(&desc).await.map_err(|e| Error::DeviceCreation {
            adapter: info.name.clone(),
            reason: e.to_string(),
        })?;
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
        Ok(GpuContext { device, queue, adapter_info: Some(info), limits, lost })
    }

    /// Use a device and queue that the host application created. Its uncaptured-error handler
    /// and device-lost callback are left as the application set them; every operation of this
    /// crate runs inside its own error scopes.
    pub fn from_device(device: wgpu::Device, queue: wgpu::Queue) -> Self {
        let limits = device.limits();
        GpuContext { device, queue, adapter_info: None, limits, lost: Arc::new(std::sync::Mutex::new(None)) }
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
                let driver = [i.driver.as_str(), i.driver_info.as_str()]
                    .iter()
                    .filter(|s| !s.is_empty())
                    .copied()
                    .collect::<Vec<_>>()
                    .join(" ");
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
        let errors = [
            pollster::block_on(validation.pop()),
            pollster::block_on(oom.pop()),
            pollster::block_on(internal.pop()),
        ];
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
        self.device
            .poll(wgpu::PollType::wait_indefinitely())
            .map(|_| ())
            .map_err(|e| self.classify(stage, &e.to_string()))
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
            view[..len as usize].to_vec()
        };
        buffer.unmap();
        self.check_lost()?;
        Ok(out)
    }

    /// Build a compute pipeline from WGSL source with an automatic layout.
    pub(crate) fn compute_pipeline(
        &self,
        label: &'static str,
        source: &str,
        entry: &'static str,
        constants: &[(&str, f64)],
    ) -> Result<wgpu::ComputePipeline> {
        self.scoped("pipeline creation", || {
            let module = self.device.create_shader_module(wgpu::ShaderModuleDescriptor {
                label: Some(label),
                source: wgpu::ShaderSource::Wgsl(source.into()),
            });
            Ok(self.device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some(label),
                layout: None,
                module: &module,
                entry_point: Some(entry),
                compilation_options: wgpu::PipelineCompilationOptions { constants, ..Default::default() },
                cache: None,
            }))
        })
    }

    /// A bind group for group 0 of `pipeline` with the given resources at bindings 0, 1, 2, …
    pub(crate) fn bind(&self, label: &'static str, pipeline: &wgpu::ComputePipeline, resources: &[wgpu::BindingResource<'_>]) -> wgpu::BindGroup {
        let entries: Vec<wgpu::BindGroupEntry<'_>> = resources
            .iter()
            .enumerate()
            .map(|(i, r)| wgpu::BindGroupEntry { binding: i as u32, resource: r.clone() })
            .collect();
        self.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some(label),
            layout: &pipeline.get_bind_group_layout(0),
            entries: &entries,
        })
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
