//! The wgpu adapter outside Bevy: finding one before Bevy starts (Bevy panics without one),
//! why no GPU result came back, and [`GpuDevice`], the one compute harness that the GPU
//! producer ([`super::gpu_producer::GpuProducer`]) and the producer tests run on — device,
//! buffers, pipelines, bind groups, a timed dispatch and staging readback — so neither keeps
//! a copy of its own. Every step reports failure as a [`GpuError`]: wgpu's validation and
//! out-of-memory errors are caught in error scopes, not left to its panicking default handler.
//! A lost device (testing.md F5) is an error too: the device-lost callback is recorded and
//! every later step fails fast with it, and no wait on the GPU is unbounded ([`GPU_WAIT_LIMIT`]).

use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use bevy::tasks::block_on;
use wgpu::util::DeviceExt;

/// Why no GPU frame was produced.
#[derive(Debug, thiserror::Error)]
pub enum GpuError {
    #[error("no GPU adapter found ({0})")]
    NoAdapter(String),
    #[error("{0}")]
    Failed(String),
    /// The device was lost (driver reset, removal, `Device::destroy`): nothing more runs on it.
    #[error("GPU device lost: {0}")]
    DeviceLost(String),
}

/// The longest any wait for the GPU may take before it is reported as an error instead of
/// blocking the caller (a hung or lost device must not hang the process; testing.md F5).
/// Far above any one frame or dispatch of the tests on lavapipe.
pub const GPU_WAIT_LIMIT: Duration = Duration::from_secs(60);

/// The poll that waits for everything submitted, at most [`GPU_WAIT_LIMIT`].
pub fn bounded_wait() -> wgpu::PollType {
    wgpu::PollType::Wait { submission_index: None, timeout: Some(GPU_WAIT_LIMIT) }
}

/// The wgpu instance on the backends of `WGPU_BACKEND`, Vulkan where it is unset (lavapipe
/// in CI): one place, so the adapter [`find_adapter`] names is the one [`GpuDevice`] gets.
fn instance() -> wgpu::Instance {
    wgpu::Instance::new(wgpu::InstanceDescriptor {
        backends: wgpu::Backends::from_env().unwrap_or(wgpu::Backends::VULKAN),
        ..wgpu::InstanceDescriptor::new_without_display_handle()
    })
}

/// Checks for a wgpu adapter before starting Bevy (which would panic without one).
pub fn find_adapter() -> Result<String, GpuError> {
    let adapter = block_on(instance().request_adapter(&wgpu::RequestAdapterOptions::default())).map_err(|e| GpuError::NoAdapter(e.to_string()))?;
    Ok(adapter.get_info().name)
}

/// The compute pipeline of `entry` in the WGSL `source`, its bind group layouts taken from the
/// shader. Also used on Bevy's render device, where wgpu's own error handler reports failures.
pub fn compute_pipeline(device: &wgpu::Device, source: &str, entry: &str) -> wgpu::ComputePipeline {
    let module = device.create_shader_module(wgpu::ShaderModuleDescriptor { label: Some(entry), source: wgpu::ShaderSource::Wgsl(source.into()) });
    device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
        label: Some(entry),
        layout: None,
        module: &module,
        entry_point: Some(entry),
        compilation_options: Default::default(),
        cache: None,
    })
}

/// A device of its own on the system's adapter, for compute work outside Bevy.
pub struct GpuDevice {
    pub adapter: wgpu::Adapter,
    pub device: wgpu::Device,
    pub queue: wgpu::Queue,
    /// Why the device was lost, from wgpu's device-lost callback.
    lost: Arc<Mutex<Option<String>>>,
}

impl GpuDevice {
    /// A device on the high-performance adapter with all of the adapter's limits (the
    /// producer tests dispatch more workgroups and bind larger buffers than wgpu's defaults).
    pub fn new(label: &str) -> Result<GpuDevice, GpuError> {
        let options = wgpu::RequestAdapterOptions { power_preference: wgpu::PowerPreference::HighPerformance, ..Default::default() };
        let adapter = block_on(instance().request_adapter(&options)).map_err(|e| GpuError::NoAdapter(e.to_string()))?;
        let descriptor = wgpu::DeviceDescriptor { label: Some(label), required_limits: adapter.limits(), ..Default::default() };
        let (device, queue) = block_on(adapter.request_device(&descriptor)).map_err(|e| GpuError::Failed(format!("device: {e}")))?;
        let lost = Arc::new(Mutex::new(None));
        let record = lost.clone();
        device.set_device_lost_callback(move |reason, message| {
            *record.lock().unwrap_or_else(|p| p.into_inner()) = Some(format!("{reason:?}: {message}"));
        });
        Ok(GpuDevice { adapter, device, queue, lost })
    }

    /// The device-lost error, once wgpu reported the loss.
    pub fn check_lost(&self) -> Result<(), GpuError> {
        match self.lost.lock().unwrap_or_else(|p| p.into_inner()).as_ref() {
            Some(why) => Err(GpuError::DeviceLost(why.clone())),
            None => Ok(()),
        }
    }

    /// The adapter's name, as [`find_adapter`] gives it.
    pub fn adapter_name(&self) -> String {
        self.adapter.get_info().name
    }

    /// The adapter's name with its backend and driver (which Mesa runs a test, say).
    pub fn adapter_details(&self) -> String {
        let i = self.adapter.get_info();
        format!("{} ({:?}, driver {} {})", i.name, i.backend, i.driver, i.driver_info)
    }

    /// Runs `f` in validation, out-of-memory and internal error scopes: the first error
    /// caught, prefixed by `what`, instead of wgpu's uncaptured-error panic.
    fn scoped<T>(&self, what: &str, f: impl FnOnce() -> Result<T, GpuError>) -> Result<T, GpuError> {
        // A destroyed device reports its loss in a poll: find out before making anything on
        // it (some wgpu calls panic on a lost device, e.g. `create_buffer_init`'s mapping).
        let _ = self.device.poll(wgpu::PollType::Poll);
        self.check_lost()?;
        // Locals drop in reverse order: should `f` panic, the scopes still pop innermost first
        // (out of order, wgpu panics again while unwinding, which aborts the process).
        let validation = self.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let out_of_memory = self.device.push_error_scope(wgpu::ErrorFilter::OutOfMemory);
        let internal = self.device.push_error_scope(wgpu::ErrorFilter::Internal);
        let value = f();
        // Scopes pop innermost first; the error reported is the outermost one's (validation).
        let mut caught = block_on(internal.pop());
        caught = block_on(out_of_memory.pop()).or(caught);
        caught = block_on(validation.pop()).or(caught);
        // A loss explains whatever failed.
        if caught.is_some() {
            let _ = self.device.poll(wgpu::PollType::Poll);
        }
        self.check_lost()?;
        match caught {
            Some(e) => Err(GpuError::Failed(format!("{what}: {e}"))),
            None => value,
        }
    }

    /// A buffer holding `bytes`.
    pub fn buffer(&self, bytes: &[u8], usage: wgpu::BufferUsages) -> Result<wgpu::Buffer, GpuError> {
        self.scoped("buffer", || Ok(self.device.create_buffer_init(&wgpu::util::BufferInitDescriptor { label: None, contents: bytes, usage })))
    }

    /// A zero-filled buffer of `size` bytes (wgpu zero-initialises new buffers).
    pub fn zeroed(&self, size: u64, usage: wgpu::BufferUsages) -> Result<wgpu::Buffer, GpuError> {
        self.scoped("buffer", || Ok(self.device.create_buffer(&wgpu::BufferDescriptor { label: None, size, usage, mapped_at_creation: false })))
    }

    /// A 3D texture of `format` that a compute shader writes and [`Self::read_texture`] reads.
    pub fn storage_texture(&self, label: &str, [width, height, depth]: [u32; 3], format: wgpu::TextureFormat) -> Result<wgpu::Texture, GpuError> {
        self.scoped("texture", || {
            Ok(self.device.create_texture(&wgpu::TextureDescriptor {
                label: Some(label),
                size: wgpu::Extent3d { width, height, depth_or_array_layers: depth },
                mip_level_count: 1,
                sample_count: 1,
                dimension: wgpu::TextureDimension::D3,
                format,
                usage: wgpu::TextureUsages::STORAGE_BINDING | wgpu::TextureUsages::COPY_SRC,
                view_formats: &[],
            }))
        })
    }

    /// The compute pipeline of `entry` in the WGSL `source` (see [`compute_pipeline`]); a
    /// shader that does not compile is an error.
    pub fn compute_pipeline(&self, source: &str, entry: &str) -> Result<wgpu::ComputePipeline, GpuError> {
        self.scoped(&format!("pipeline {entry}"), || Ok(compute_pipeline(&self.device, source, entry)))
    }

    /// Bind group 0 of `pipeline` with `resources` at their binding numbers.
    pub fn bind(&self, pipeline: &wgpu::ComputePipeline, resources: &[(u32, wgpu::BindingResource)]) -> Result<wgpu::BindGroup, GpuError> {
        let entries: Vec<wgpu::BindGroupEntry> = resources.iter().map(|(b, r)| wgpu::BindGroupEntry { binding: *b, resource: r.clone() }).collect();
        self.scoped("bind group", || {
            Ok(self.device.create_bind_group(&wgpu::BindGroupDescriptor { label: None, layout: &pipeline.get_bind_group_layout(0), entries: &entries }))
        })
    }

    /// Waits until the queue is idle, at most [`GPU_WAIT_LIMIT`].
    fn wait(&self) -> Result<(), GpuError> {
        let polled = self.device.poll(bounded_wait());
        self.check_lost()?;
        polled.map(|_| ()).map_err(|e| GpuError::Failed(format!("poll: {e}")))
    }

    /// Submits one dispatch of `pipeline` with `group` and waits for it; the wall time of
    /// submit + wait (what the producer bench reports), encoding excluded.
    pub fn dispatch(&self, pipeline: &wgpu::ComputePipeline, group: &wgpu::BindGroup, [x, y, z]: [u32; 3]) -> Result<Duration, GpuError> {
        self.scoped("dispatch", || {
            let mut encoder = self.device.create_command_encoder(&Default::default());
            {
                let mut pass = encoder.begin_compute_pass(&Default::default());
                pass.set_pipeline(pipeline);
                pass.set_bind_group(0, group, &[]);
                pass.dispatch_workgroups(x, y, z);
            }
            let commands = encoder.finish();
            let t = Instant::now();
            self.queue.submit([commands]);
            self.wait()?;
            Ok(t.elapsed())
        })
    }

    /// Submits `copy` into a new mappable buffer of `size` bytes and returns its bytes.
    fn staged(&self, size: u64, copy: impl FnOnce(&mut wgpu::CommandEncoder, &wgpu::Buffer)) -> Result<Vec<u8>, GpuError> {
        let staging = self.scoped("readback", || {
            let staging = self.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("readback"),
                size,
                usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            });
            let mut encoder = self.device.create_command_encoder(&Default::default());
            copy(&mut encoder, &staging);
            self.queue.submit([encoder.finish()]);
            Ok(staging)
        })?;
        let (sent, mapped) = std::sync::mpsc::channel();
        // In a scope too: on a lost device the map fails as a validation error, which wgpu's
        // default handler would turn into a panic.
        self.scoped("map readback", || {
            staging.slice(..).map_async(wgpu::MapMode::Read, move |r| {
                // The receiver is alive until after the wait below; a failed send changes nothing.
                let _ = sent.send(r);
            });
            Ok(())
        })?;
        self.wait()?;
        self.check_lost()?;
        match mapped.try_recv() {
            Ok(Ok(())) => {}
            Ok(Err(e)) => return Err(GpuError::Failed(format!("map readback: {e}"))),
            Err(_) => return Err(GpuError::Failed("map readback: not mapped after the wait".into())),
        }
        let bytes = staging.slice(..).get_mapped_range().to_vec();
        staging.unmap();
        Ok(bytes)
    }

    /// The bytes of `buffer` (which needs `COPY_SRC`), through a staging buffer.
    pub fn read_buffer(&self, buffer: &wgpu::Buffer) -> Result<Vec<u8>, GpuError> {
        self.staged(buffer.size(), |encoder, staging| encoder.copy_buffer_to_buffer(buffer, 0, staging, 0, buffer.size()))
    }

    /// The texels of mip 0 of `texture` (which needs `COPY_SRC`), tightly packed: x fastest,
    /// then y, then z (the copy's row padding removed).
    pub fn read_texture(&self, texture: &wgpu::Texture) -> Result<Vec<u8>, GpuError> {
        let s = texture.size();
        let texel = texture.format().block_copy_size(None).ok_or_else(|| GpuError::Failed(format!("cannot read back {:?} texels", texture.format())))?;
        let line = s.width * texel;
        let row = line.div_ceil(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT) * wgpu::COPY_BYTES_PER_ROW_ALIGNMENT;
        let rows = s.height * s.depth_or_array_layers;
        let padded = self.staged(row as u64 * rows as u64, |encoder, staging| {
            encoder.copy_texture_to_buffer(
                wgpu::TexelCopyTextureInfo { texture, mip_level: 0, origin: wgpu::Origin3d::ZERO, aspect: wgpu::TextureAspect::All },
                wgpu::TexelCopyBufferInfo {
                    buffer: staging,
                    layout: wgpu::TexelCopyBufferLayout { offset: 0, bytes_per_row: Some(row), rows_per_image: Some(s.height) },
                },
                s,
            )
        })?;
        let mut texels = Vec::with_capacity((line * rows) as usize);
        for r in padded.chunks_exact(row as usize) {
            texels.extend_from_slice(&r[..line as usize]);
        }
        Ok(texels)
    }
}
