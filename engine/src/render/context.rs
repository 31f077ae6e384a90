//! The device: instance, adapter choice, device and queue, and the capture of
//! GPU errors so that a validation or out-of-memory error becomes an
//! [`EngineError`] naming what the engine was doing, not a silent log line.
//!
//! Backend order: `WGPU_BACKEND` when set; else DX12, Vulkan, GL on Windows;
//! Metal then Vulkan/GL on macOS; Vulkan then GL elsewhere. On Linux without a
//! GPU the same order finds Mesa's lavapipe (Vulkan) or llvmpipe (GL).

use std::sync::{Arc, Mutex};

use bevy_ecs::prelude::*;
use wgpu::Backends;
use wgpu::wgt::WgpuHasDisplayHandle;

use crate::error::EngineError;

/// GPU errors reported by wgpu's uncaptured-error handler, drained by
/// [`GpuContext::take_errors`].
#[derive(Debug, Clone, Default)]
pub struct GpuErrorLog(Arc<Mutex<Vec<String>>>);

impl GpuErrorLog {
    fn push(&self, message: String) {
        if let Ok(mut log) = self.0.lock() {
            log.push(message);
        }
    }

    fn take(&self) -> Vec<String> {
        self.0.lock().map(|mut l| std::mem::take(&mut *l)).unwrap_or_default()
    }
}

/// Everything needed to talk to the GPU. Cheap to clone (wgpu handles are shared).
#[derive(Resource, Clone)]
pub struct GpuContext {
    /// The instance the adapter came from.
    pub instance: wgpu::Instance,
    /// The chosen adapter.
    pub adapter: wgpu::Adapter,
    /// The device.
    pub device: wgpu::Device,
    /// Its queue.
    pub queue: wgpu::Queue,
    /// Adapter name, backend, driver.
    pub info: wgpu::AdapterInfo,
    errors: GpuErrorLog,
    lost: Arc<Mutex<Option<String>>>,
}

/// The platform's preferred backend order.
pub fn platform_backend_order() -> Vec<Backends> {
    if cfg!(windows) {
        vec![Backends::DX12, Backends::VULKAN, Backends::GL]
    } else if cfg!(target_os = "macos") {
        vec![Backends::METAL, Backends::VULKAN, Backends::GL]
    } else {
        vec![Backends::VULKAN, Backends::GL]
    }
}

/// The backend order to use: `WGPU_BACKEND` (e.g. `vulkan`, `gl`, `dx12,vulkan`) or the platform's.
pub fn backend_order() -> Vec<Backends> {
    match Backends::from_env() {
        // Set, but naming nothing this build knows: no backend, so the error says so.
        Some(chosen) if chosen.is_empty() => Vec::new(),
        Some(chosen) => platform_backend_order()
            .into_iter()
            .chain([Backends::METAL, Backends::DX12, Backends::BROWSER_WEBGPU])
            .filter(|b| chosen.contains(*b))
            .fold(Vec::new(), |mut v, b| {
                if !v.contains(&b) {
                    v.push(b);
                }
                v
            }),
        _ => platform_backend_order(),
    }
}

/// Names of backends, for messages: "Vulkan, GL".
pub fn backend_names(order: &[Backends]) -> String {
    let name = |b: &Backends| {
        [
            (Backends::VULKAN, "Vulkan"),
            (Backends::GL, "GL"),
            (Backends::DX12, "DX12"),
            (Backends::METAL, "Metal"),
            (Backends::BROWSER_WEBGPU, "WebGPU"),
        ]
        .iter()
        .filter(|(flag, _)| b.contains(*flag))
        .map(|(_, n)| *n)
        .collect::<Vec<_>>()
        .join("+")
    };
    let names: Vec<String> = order.iter().map(name).collect();
    if names.is_empty() {
        format!(
            "none: WGPU_BACKEND={:?} names no backend this build supports (use vulkan, gl, dx12 or metal)",
            std::env::var("WGPU_BACKEND").unwrap_or_default()
        )
    } else {
        names.join(", ")
    }
}

/// Ranks adapters: real GPUs before software ones.
fn device_type_rank(t: wgpu::DeviceType) -> u8 {
    match t {
        wgpu::DeviceType::DiscreteGpu => 0,
        wgpu::DeviceType::IntegratedGpu => 1,
        wgpu::DeviceType::VirtualGpu => 2,
        wgpu::DeviceType::Other => 3,
        wgpu::DeviceType::Cpu => 4,
    }
}

/// An instance for one backend (or a set), with the window system's display
/// connection when a window will present (GL needs it; others ignore it).
pub fn create_instance(backends: Backends, display: Option<Box<dyn WgpuHasDisplayHandle>>) -> wgpu::Instance {
    let mut desc = match display {
        Some(display) => wgpu::InstanceDescriptor::new_with_display_handle(display),
        None => wgpu::InstanceDescriptor::new_without_display_handle(),
    };
    desc.backends = backends;
    desc.flags = wgpu::InstanceFlags::from_build_config().with_env();
    wgpu::Instance::new(desc)
}

impl GpuContext {
    /// The optional shader features this device has, which the modules are composed for.
    pub fn shader_features(&self) -> super::shaders::ShaderFeatures {
        super::shaders::ShaderFeatures::of(&self.device, self.info.backend)
    }

    /// A context with no surface (headless rendering). Each backend gets its
    /// own instance, tried in order, so a machine with Vulkan never
    /// initialises GL (and its EGL probing) at all.
    pub fn new_headless() -> Result<Self, EngineError> {
        Self::new_headless_on(&backend_order())
    }

    /// A headless context on the first of `order` that has an adapter.
    pub fn new_headless_on(order: &[Backends]) -> Result<Self, EngineError> {
        if order.is_empty() {
            return Err(EngineError::UnknownBackend(
                std::env::var("WGPU_BACKEND").unwrap_or_default(),
            ));
        }
        for backend in order {
            let instance = create_instance(*backend, None);
            match pollster::block_on(Self::from_instance(instance, &[*backend], None)) {
                Err(EngineError::NoAdapter { .. }) => continue,
                other => return other,
            }
        }
        Err(EngineError::NoAdapter {
            tried: backend_names(order),
        })
    }

    /// Chooses an adapter from `instance`, backend by backend in `order`, that
    /// can present to `surface` if given, and creates its device.
    pub async fn from_instance(
        instance: wgpu::Instance,
        order: &[Backends],
        surface: Option<&wgpu::Surface<'_>>,
    ) -> Result<Self, EngineError> {
        let mut chosen = None;
        for backend in order {
            let mut adapters: Vec<wgpu::Adapter> = instance
                .enumerate_adapters(*backend)
                .await
                .into_iter()
                .filter(|a| surface.is_none_or(|s| a.is_surface_supported(s)))
                .filter(|a| {
                    // Instancing reads the objects storage buffer in the vertex stage.
                    let ok = a
                        .get_downlevel_capabilities()
                        .flags
                        .contains(wgpu::DownlevelFlags::VERTEX_STORAGE);
                    if !ok {
                        log::warn!(
                            "adapter {} skipped: it has no storage buffers in vertex shaders, which instancing needs",
                            a.get_info().name
                        );
                    }
                    ok
                })
                .collect();
            adapters.sort_by_key(|a| device_type_rank(a.get_info().device_type));
            if let Some(a) = adapters.into_iter().next() {
                chosen = Some(a);
                break;
            }
        }
        let adapter = chosen.ok_or_else(|| EngineError::NoAdapter {
            tried: backend_names(order),
        })?;
        let info = adapter.get_info();
        log::info!(
            "adapter: {} ({:?}, {:?}, driver {} {})",
            info.name,
            info.backend,
            info.device_type,
            info.driver,
            info.driver_info
        );
        let (device, queue) = adapter
            .request_device(&wgpu::DeviceDescriptor {
                label: Some("engine device"),
                // Pass timings, the adapter's own MSAA sample counts (8× on most
                // desktop GPUs) and conservative depth for the exact spheres
                // (`render::shaders::ShaderFeatures`), when the adapter has them;
                // nothing else optional.
                required_features: adapter.features()
                    & (wgpu::Features::TIMESTAMP_QUERY
                        | wgpu::Features::TEXTURE_ADAPTER_SPECIFIC_FORMAT_FEATURES
                        | wgpu::Features::SHADER_EARLY_DEPTH_TEST),
                required_limits: adapter.limits(),
                ..Default::default()
            })
            .await
            .map_err(|source| EngineError::RequestDevice {
                adapter: format!("{} ({:?})", info.name, info.backend),
                source,
            })?;
        let errors = GpuErrorLog::default();
        let sink = errors.clone();
        device.on_uncaptured_error(Arc::new(move |e: wgpu::Error| {
            log::error!("GPU error: {e}");
            sink.push(e.to_string());
        }));
        let lost = Arc::new(Mutex::new(None));
        let lost_sink = lost.clone();
        device.set_device_lost_callback(move |reason, message| {
            if let Ok(mut l) = lost_sink.lock() {
                *l = Some(format!("{reason:?}: {message}"));
            }
        });
        Ok(Self {
            instance,
            adapter,
            device,
            queue,
            info,
            errors,
            lost,
        })
    }

    /// A one-line description: adapter name and backend.
    pub fn describe(&self) -> String {
        format!(
            "{} ({:?}, {:?})",
            self.info.name, self.info.backend, self.info.device_type
        )
    }

    /// Errors reported since the last call, as one [`EngineError`] naming `doing`.
    pub fn take_errors(&self, doing: &str) -> Result<(), EngineError> {
        if let Some(reason) = self.lost.lock().ok().and_then(|l| l.clone()) {
            return Err(EngineError::DeviceLost(reason));
        }
        let errors = self.errors.take();
        if errors.is_empty() {
            Ok(())
        } else {
            Err(EngineError::Gpu {
                doing: doing.to_string(),
                message: errors.join("; "),
            })
        }
    }

    /// Runs `create` inside an out-of-memory error scope; an allocation the GPU
    /// could not make becomes an error naming `doing`.
    pub fn allocating<T>(&self, doing: &str, create: impl FnOnce() -> T) -> Result<T, EngineError> {
        let scope = self.device.push_error_scope(wgpu::ErrorFilter::OutOfMemory);
        let value = create();
        match pollster::block_on(scope.pop()) {
            None => Ok(value),
            Some(e) => Err(EngineError::Gpu {
                doing: doing.to_string(),
                message: e.to_string(),
            }),
        }
    }

    /// Records an error for the next [`GpuContext::take_errors`] (from systems, which can't return one).
    pub fn report(&self, doing: &str, error: &EngineError) {
        self.errors.push(format!("{doing}: {error}"));
    }

    /// Whether the adapter can render `format` with `samples` per pixel.
    pub fn supports_samples(&self, format: wgpu::TextureFormat, samples: u32) -> bool {
        let features = self.device.features();
        // Without the adapter-specific feature only WebGPU's guaranteed counts may be used.
        let flags = if features.contains(wgpu::Features::TEXTURE_ADAPTER_SPECIFIC_FORMAT_FEATURES) {
            self.adapter.get_texture_format_features(format).flags
        } else {
            format.guaranteed_format_features(features).flags
        };
        samples == 1 || flags.sample_count_supported(samples)
    }

    /// Live GPU buffers and textures, from wgpu's internal counters.
    /// wgpu-hal 30's Vulkan backend decrements the texture count on destroy
    /// but never increments it on create, so there only the memory figure
    /// ([`GpuContext::live_memory`]) is reliable for textures.
    pub fn live_resources(&self) -> (isize, isize) {
        let c = self.device.get_internal_counters();
        (c.hal.buffers.read(), c.hal.textures.read())
    }

    /// Bytes of live GPU buffer and texture memory (as far as the backend tracks them).
    pub fn live_memory(&self) -> (isize, isize) {
        let c = self.device.get_internal_counters();
        (c.hal.buffer_memory.read(), c.hal.texture_memory.read())
    }

    /// Destroys the device, as a driver reset would: for testing that loss is
    /// detected and reported.
    pub fn lose_device(&self) {
        self.device.destroy();
    }

    /// `Err(DeviceLost)` once the device is gone, checked before any GPU work.
    pub fn check_device(&self) -> Result<(), EngineError> {
        let _ = self.device.poll(wgpu::PollType::Poll);
        match self.lost.lock().ok().and_then(|l| l.clone()) {
            Some(reason) => Err(EngineError::DeviceLost(reason)),
            None => Ok(()),
        }
    }

    /// Whether compute shaders are available (always, except on old GL).
    pub fn supports_compute(&self) -> bool {
        self.adapter
            .get_downlevel_capabilities()
            .flags
            .contains(wgpu::DownlevelFlags::COMPUTE_SHADERS)
    }
}
