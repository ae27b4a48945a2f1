//! The wgpu context raypack runs on: a headless device it opens itself (adapter choice, the
//! adapter's own limits), or the caller's device ([`GpuContext::from_device`]).

use std::fmt;
use std::sync::Arc;

use crate::requirements::{
    DeviceRequirements, OPTIONAL_FEATURES, check_features, check_limits, log_fallbacks,
};
use crate::{GpuError, Result};

/// How to pick the adapter.
#[derive(Clone, Debug, Default)]
pub struct ContextOptions {
    /// Use the first adapter whose name contains this (case-insensitive). When `None`, the
    /// environment variable `RAYPACK_ADAPTER` is used if set; otherwise a discrete GPU is
    /// preferred over an integrated one, over a virtual one, over a CPU adapter (lavapipe).
    pub adapter: Option<String>,
    /// Refuse CPU (software) adapters.
    pub require_hardware: bool,
}

/// A device and queue on one adapter, with the features raypack uses enabled when present.
/// Cloning shares the device.
#[derive(Clone, Debug)]
pub struct GpuContext {
    /// The adapter, where raypack opened the device itself.
    pub(crate) adapter: Option<Arc<wgpu::Adapter>>,
    pub(crate) device: wgpu::Device,
    pub(crate) queue: wgpu::Queue,
    pub(crate) info: wgpu::AdapterInfo,
    /// The latest error no error scope captured (wgpu reports some only at submit).
    pub(crate) uncaptured: Arc<std::sync::Mutex<Option<String>>>,
}

/// What the adapter is and can do, for `raypack info`.
#[derive(Clone, Debug)]
pub struct AdapterInfoReport {
    pub name: String,
    pub driver: String,
    pub driver_info: String,
    pub backend: String,
    pub device_type: String,
    pub subgroup_min_size: u32,
    pub subgroup_max_size: u32,
    /// Features raypack cares about and whether the device has them enabled.
    pub features: Vec<(&'static str, bool)>,
    pub max_storage_buffer_binding_size: u64,
    pub max_buffer_size: u64,
    pub max_storage_buffers_per_shader_stage: u32,
    pub max_compute_workgroup_storage_size: u32,
    pub max_compute_invocations_per_workgroup: u32,
    pub max_compute_workgroups_per_dimension: u32,
}

impl fmt::Display for AdapterInfoReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "adapter:        {}", self.name)?;
        writeln!(f, "driver:         {} ({})", self.driver, self.driver_info)?;
        writeln!(f, "backend:        {}", self.backend)?;
        writeln!(f, "device type:    {}", self.device_type)?;
        writeln!(
            f,
            "subgroup size:  {}..={}",
            self.subgroup_min_size, self.subgroup_max_size
        )?;
        let feats: Vec<String> = self
            .features
            .iter()
            .map(|(n, on)| format!("{n}{}", if *on { "" } else { " (absent)" }))
            .collect();
        writeln!(f, "features:       {}", feats.join(", "))?;
        writeln!(f, "limits:")?;
        writeln!(
            f,
            "  max storage binding:       {} bytes",
            self.max_storage_buffer_binding_size
        )?;
        writeln!(
            f,
            "  max buffer:                {} bytes",
            self.max_buffer_size
        )?;
        writeln!(
            f,
            "  storage buffers per stage: {}",
            self.max_storage_buffers_per_shader_stage
        )?;
        writeln!(
            f,
            "  workgroup storage:         {} bytes",
            self.max_compute_workgroup_storage_size
        )?;
        writeln!(
            f,
            "  invocations per workgroup: {}",
            self.max_compute_invocations_per_workgroup
        )?;
        write!(
            f,
            "  workgroups per dimension:  {}",
            self.max_compute_workgroups_per_dimension
        )
    }
}

/// Preference order of device types (lower is better).
fn type_rank(t: wgpu::DeviceType) -> u8 {
    match t {
        wgpu::DeviceType::DiscreteGpu => 0,
        wgpu::DeviceType::IntegratedGpu => 1,
        wgpu::DeviceType::VirtualGpu => 2,
        wgpu::DeviceType::Other => 3,
        wgpu::DeviceType::Cpu => 4,
    }
}

impl GpuContext {
    /// Opens a headless Vulkan device (see [`ContextOptions`] for the adapter choice) with
    /// the adapter's own limits and the [`OPTIONAL_FEATURES`] it supports.
    pub fn new(opts: &ContextOptions) -> Result<Self> {
        pollster::block_on(Self::new_async(opts))
    }

    /// raypack on the caller's device: its buffers can be passed to raypack's `*_into` calls
    /// and an `Accel`'s traversal bound in the caller's own shaders. The device must meet
    /// [`REQUIRED_LIMITS`](crate::REQUIRED_LIMITS) (an error names the first it misses);
    /// request it with [`DeviceRequirements::for_adapter`] to get the adapter's own limits and
    /// the [`OPTIONAL_FEATURES`] it has. Each optional feature the device lacks is logged once
    /// (`log::info!`) with what raypack does instead (its hits stay the same). The adapter
    /// information is the device's own (`Device::adapter_info`).
    ///
    /// raypack reports its own errors through error scopes and leaves the device's
    /// uncaptured-error handler to the caller.
    pub fn from_device(device: &wgpu::Device, queue: &wgpu::Queue) -> Result<Self> {
        let info = device.adapter_info();
        check_limits(&info.name, &device.limits())?;
        check_features(&info.name, device.features())?;
        log_fallbacks(&info.name, device.features());
        Ok(Self {
            adapter: None,
            device: device.clone(),
            queue: queue.clone(),
            info,
            uncaptured: Arc::new(std::sync::Mutex::new(None)),
        })
    }

    /// Opens a device on `adapter` with [`DeviceRequirements::for_adapter`], raypack's
    /// handler for uncaptured errors installed (as [`GpuContext::new`] does): for callers that
    /// choose the adapter themselves, e.g. one compatible with a window's surface.
    pub fn from_adapter(adapter: wgpu::Adapter) -> Result<Self> {
        pollster::block_on(Self::open(adapter))
    }

    async fn new_async(opts: &ContextOptions) -> Result<Self> {
        let instance = wgpu::Instance::new(wgpu::InstanceDescriptor {
            backends: wgpu::Backends::VULKAN,
            ..wgpu::InstanceDescriptor::new_without_display_handle()
        });
        let adapters = instance.enumerate_adapters(wgpu::Backends::VULKAN).await;
        if adapters.is_empty() {
            return Err(GpuError::NoAdapter {
                reason: "the Vulkan backend reports no adapters (is a Vulkan driver installed? \
                         Debian: mesa-vulkan-drivers for lavapipe)"
                    .into(),
            });
        }
        let wanted = opts.adapter.clone().or_else(|| {
            std::env::var("RAYPACK_ADAPTER")
                .ok()
                .filter(|s| !s.is_empty())
        });
        let names: Vec<String> = adapters.iter().map(|a| a.get_info().name).collect();
        let mut candidates: Vec<wgpu::Adapter> = adapters
            .into_iter()
            .filter(|a| !opts.require_hardware || a.get_info().device_type != wgpu::DeviceType::Cpu)
            .collect();
        if let Some(w) = &wanted {
            let lw = w.to_lowercase();
            candidates.retain(|a| a.get_info().name.to_lowercase().contains(&lw));
            if candidates.is_empty() {
                return Err(GpuError::AdapterNotFound {
                    wanted: w.clone(),
                    available: names,
                });
            }
        }
        candidates.sort_by_key(|a| type_rank(a.get_info().device_type));
        let Some(adapter) = candidates.into_iter().next() else {
            return Err(GpuError::NoAdapter {
                reason: format!("only CPU adapters are present ({})", names.join(", ")),
            });
        };
        Self::open(adapter).await
    }

    async fn open(adapter: wgpu::Adapter) -> Result<Self> {
        let info = adapter.get_info();
        let req = DeviceRequirements::for_adapter(&adapter)?;
        let (device, queue) = adapter
            .request_device(&req.descriptor(Some("raypack")))
            .await
            .map_err(|e| GpuError::RequestDevice {
                adapter: info.name.clone(),
                reason: e.to_string(),
            })?;
        // Errors are captured by error scopes around each operation; anything else is logged
        // instead of wgpu's default panic.
        let uncaptured = Arc::new(std::sync::Mutex::new(None));
        let slot = uncaptured.clone();
        device.on_uncaptured_error(Arc::new(move |e: wgpu::Error| {
            log::error!("uncaptured wgpu error: {e}");
            if let Ok(mut s) = slot.lock() {
                *s = Some(e.to_string());
            }
        }));
        log::info!(
            "GPU adapter: {} ({:?}, {})",
            info.name,
            info.device_type,
            info.driver
        );
        log_fallbacks(&info.name, device.features());
        Ok(Self {
            adapter: Some(Arc::new(adapter)),
            device,
            queue,
            info,
            uncaptured,
        })
    }

    pub fn device(&self) -> &wgpu::Device {
        &self.device
    }

    pub fn queue(&self) -> &wgpu::Queue {
        &self.queue
    }

    /// The adapter, where raypack opened the device ([`GpuContext::new`],
    /// [`GpuContext::from_adapter`]); `None` on a caller's device.
    pub fn adapter(&self) -> Option<&wgpu::Adapter> {
        self.adapter.as_deref()
    }

    pub fn adapter_info(&self) -> &wgpu::AdapterInfo {
        &self.info
    }

    /// The adapter's name.
    pub fn name(&self) -> &str {
        &self.info.name
    }

    /// True when the device has subgroup operations (the packet kernel's subgroup path).
    pub fn has_subgroups(&self) -> bool {
        self.device.features().contains(wgpu::Features::SUBGROUP)
    }

    /// True when the device takes SPIR-V modules as they are (`Features::PASSTHROUGH_SHADERS`,
    /// which the uninitialised stack of `TraceConfig::uninit_stack` needs).
    pub fn has_passthrough(&self) -> bool {
        self.device
            .features()
            .contains(wgpu::Features::PASSTHROUGH_SHADERS)
    }

    /// True when the device has GPU timestamp queries.
    pub fn has_timestamps(&self) -> bool {
        self.device
            .features()
            .contains(wgpu::Features::TIMESTAMP_QUERY)
    }

    /// True when the adapter is a CPU (software) implementation such as lavapipe.
    pub fn is_cpu(&self) -> bool {
        self.info.device_type == wgpu::DeviceType::Cpu
    }

    /// Adapter, driver, subgroup sizes, features and key limits.
    pub fn info(&self) -> AdapterInfoReport {
        let l = self.device.limits();
        let f = self.device.features();
        AdapterInfoReport {
            name: self.info.name.clone(),
            driver: self.info.driver.clone(),
            driver_info: self.info.driver_info.clone(),
            backend: format!("{:?}", self.info.backend),
            device_type: format!("{:?}", self.info.device_type),
            subgroup_min_size: self.info.subgroup_min_size,
            subgroup_max_size: self.info.subgroup_max_size,
            features: OPTIONAL_FEATURES
                .iter()
                .map(|(n, x, _)| (*n, f.contains(*x)))
                .collect(),
            max_storage_buffer_binding_size: l.max_storage_buffer_binding_size,
            max_buffer_size: l.max_buffer_size,
            max_storage_buffers_per_shader_stage: l.max_storage_buffers_per_shader_stage,
            max_compute_workgroup_storage_size: l.max_compute_workgroup_storage_size,
            max_compute_invocations_per_workgroup: l.max_compute_invocations_per_workgroup,
            max_compute_workgroups_per_dimension: l.max_compute_workgroups_per_dimension,
        }
    }

    /// Runs `f` inside a validation + out-of-memory error scope and turns a captured error
    /// into [`GpuError::Wgpu`].
    pub(crate) fn scoped<T>(&self, during: &'static str, f: impl FnOnce() -> T) -> Result<T> {
        let oom = self.device.push_error_scope(wgpu::ErrorFilter::OutOfMemory);
        let val = self.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let out = f();
        let v = pollster::block_on(val.pop());
        let o = pollster::block_on(oom.pop());
        if let Some(e) = v.or(o) {
            return Err(GpuError::Wgpu {
                during,
                message: e.to_string(),
            });
        }
        Ok(out)
    }

    /// A uniform buffer holding `value` (one dispatch's parameters).
    pub(crate) fn uniform<T: bytemuck::Pod>(&self, label: &str, value: &T) -> wgpu::Buffer {
        use wgpu::util::DeviceExt as _;
        self.device
            .create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some(label),
                contents: bytemuck::bytes_of(value),
                usage: wgpu::BufferUsages::UNIFORM,
            })
    }

    /// Submits `cmd`, turning any error wgpu reports for it into [`GpuError::Wgpu`].
    pub(crate) fn submit(&self, cmd: wgpu::CommandBuffer) -> Result<()> {
        self.scoped("queue submit", || {
            self.queue.submit([cmd]);
        })?;
        self.take_uncaptured("queue submit")
    }

    /// An error wgpu reported outside any error scope since the last call.
    pub(crate) fn take_uncaptured(&self, during: &'static str) -> Result<()> {
        match self.uncaptured.lock().ok().and_then(|mut s| s.take()) {
            Some(message) => Err(GpuError::Wgpu { during, message }),
            None => Ok(()),
        }
    }

    /// Blocks until the queue is idle.
    pub fn wait(&self) -> Result<()> {
        self.device
            .poll(wgpu::PollType::wait_indefinitely())
            .map(|_| ())
            .map_err(|e| GpuError::Readback {
                reason: e.to_string(),
            })
    }

    /// Copies `size` bytes of `src` (COPY_SRC) to the CPU.
    pub fn read_buffer(&self, src: &wgpu::Buffer, size: u64) -> Result<Vec<u8>> {
        if size == 0 {
            return Ok(Vec::new());
        }
        let staging = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("raypack readback"),
            size,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let mut enc = self.device.create_command_encoder(&Default::default());
        enc.copy_buffer_to_buffer(src, 0, &staging, 0, size);
        self.submit(enc.finish())?;
        let (tx, rx) = std::sync::mpsc::channel();
        staging.slice(..).map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        self.wait()?;
        rx.recv()
            .map_err(|e| GpuError::Readback {
                reason: e.to_string(),
            })?
            .map_err(|e| GpuError::Readback {
                reason: e.to_string(),
            })?;
        let data = staging
            .slice(..)
            .get_mapped_range()
            .map_err(|e| GpuError::Readback {
                reason: e.to_string(),
            })?
            .to_vec();
        staging.unmap();
        Ok(data)
    }
}
