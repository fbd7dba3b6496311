//! Running the GPU brick producers. [`GpuProducer`]: the noise kernel
//! (`shaders/produce_noise.wgsl`, host side in [`crate::production::gpu_noise`]) on a wgpu
//! device of its own, for the tests and the bench; [`AtlasProducer`]: the noise and
//! hypertexture kernels on the render device, for streaming. One dispatch fills a batch
//! of one level's bricks, into a storage buffer (f32, the contract tests' view) or into an
//! `Rgba16Float` 3D texture laid out like the engine's brick atlas. The tests compare both
//! with the CPU twin (`NoiseCloud::voxel`), and `gigavoxels bench-producers` times the
//! dispatch against the CPU producer on every thread, side by side.

use std::time::{Duration, Instant};

use wgpu::util::DeviceExt;

use crate::production::GpuKernel;
use crate::production::gpu_hypertexture;
use crate::production::gpu_noise::{self, GpuBrickJob, GpuNoiseParams};
use crate::production::hypertexture::{Hypertexture, SdfField};
use crate::production::noise::NoiseCloud;
use crate::render::device::GpuError;
use crate::structure::{NodeKey, Voxel};

/// The compute pipeline of `entry` in the WGSL `source` (bind group layouts from the shader).
fn compute_pipeline(device: &wgpu::Device, source: &str, entry: &str) -> wgpu::ComputePipeline {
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

/// A device on the system's adapter with the producer's two pipelines.
pub struct GpuProducer {
    pub adapter: wgpu::Adapter,
    pub device: wgpu::Device,
    pub queue: wgpu::Queue,
    pub buffer_pipeline: wgpu::ComputePipeline,
    pub atlas_pipeline: wgpu::ComputePipeline,
}

/// One level's bricks of one cloud, with atlas slots on a cubic grid.
pub struct NoiseBatch {
    pub params: GpuNoiseParams,
    pub jobs: Vec<GpuBrickJob>,
    pub side: u32,
}

impl NoiseBatch {
    /// `None` where the GPU cannot reproduce the CPU (see [`gpu_noise::level_params`]).
    pub fn new(cloud: &NoiseCloud, level: u32, keys: &[NodeKey]) -> Option<NoiseBatch> {
        let side = gpu_noise::brick_side(cloud.m);
        let params = gpu_noise::level_params(cloud, level, keys.len() as u32)?;
        let g = grid(keys.len());
        let jobs = keys
            .iter()
            .enumerate()
            .map(|(i, &key)| {
                let i = i as u32;
                gpu_noise::job(cloud, key, [i % g * side, i / g % g * side, i / (g * g) * side])
            })
            .collect();
        keys.iter().all(|k| k.level == level).then_some(NoiseBatch { params, jobs, side })
    }

    /// Texels of the atlas the batch's slots fill.
    pub fn atlas_size(&self) -> [u32; 3] {
        let g = grid(self.jobs.len());
        [g * self.side, g * self.side, (self.jobs.len() as u32).div_ceil(g * g) * self.side]
    }
}

fn grid(jobs: usize) -> u32 {
    (1..).find(|g: &u32| (g * g * g) as usize >= jobs).unwrap_or(1)
}

/// A batch's resources, bound and ready to dispatch (repeatedly, for timing).
pub struct Prepared {
    pub group: wgpu::BindGroup,
    pub workgroups: [u32; 3],
    pub out: Option<wgpu::Buffer>,
    pub atlas: Option<wgpu::Texture>,
}

impl GpuProducer {
    pub fn new() -> Result<GpuProducer, GpuError> {
        let instance = wgpu::Instance::new(wgpu::InstanceDescriptor {
            backends: wgpu::Backends::from_env().unwrap_or(wgpu::Backends::VULKAN),
            ..wgpu::InstanceDescriptor::new_without_display_handle()
        });
        let adapter =
            bevy::tasks::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions::default())).map_err(|e| GpuError::NoAdapter(e.to_string()))?;
        let (device, queue) =
            bevy::tasks::block_on(adapter.request_device(&wgpu::DeviceDescriptor { label: Some("gigavoxels producer"), ..Default::default() }))
                .map_err(|e| GpuError::Failed(format!("device: {e}")))?;
        let (buffer_pipeline, atlas_pipeline) =
            (compute_pipeline(&device, gpu_noise::SHADER, "produce_noise_buffer"), compute_pipeline(&device, gpu_noise::SHADER, "produce_noise_atlas"));
        Ok(GpuProducer { adapter, device, queue, buffer_pipeline, atlas_pipeline })
    }

    pub fn adapter_name(&self) -> String {
        self.adapter.get_info().name
    }

    fn init(&self, bytes: &[u8], usage: wgpu::BufferUsages) -> wgpu::Buffer {
        self.device.create_buffer_init(&wgpu::util::BufferInitDescriptor { label: None, contents: bytes, usage })
    }

    fn zeroed(&self, size: u64, usage: wgpu::BufferUsages) -> wgpu::Buffer {
        self.device.create_buffer(&wgpu::BufferDescriptor { label: None, size, usage, mapped_at_creation: false })
    }

    fn bind(&self, pipeline: &wgpu::ComputePipeline, resources: &[(u32, wgpu::BindingResource)]) -> wgpu::BindGroup {
        let entries: Vec<wgpu::BindGroupEntry> = resources.iter().map(|(b, r)| wgpu::BindGroupEntry { binding: *b, resource: r.clone() }).collect();
        self.device.create_bind_group(&wgpu::BindGroupDescriptor { label: None, layout: &pipeline.get_bind_group_layout(0), entries: &entries })
    }

    /// The buffer entry's resources for `batch`.
    pub fn prepare_buffer(&self, batch: &NoiseBatch) -> Prepared {
        let params = self.init(bytemuck::bytes_of(&batch.params), wgpu::BufferUsages::UNIFORM);
        let jobs = self.init(bytemuck::cast_slice(&batch.jobs), wgpu::BufferUsages::STORAGE);
        let voxels = batch.jobs.len() as u64 * (batch.side as u64).pow(3);
        let out = self.zeroed(voxels * 16, wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC);
        let group = self.bind(&self.buffer_pipeline, &[(0, params.as_entire_binding()), (1, jobs.as_entire_binding()), (2, out.as_entire_binding())]);
        Prepared { group, workgroups: gpu_noise::workgroups(batch.side, batch.jobs.len() as u32), out: Some(out), atlas: None }
    }

    /// The atlas entry's resources for `batch` (an `Rgba16Float` 3D storage texture).
    pub fn prepare_atlas(&self, batch: &NoiseBatch) -> Prepared {
        let params = self.init(bytemuck::bytes_of(&batch.params), wgpu::BufferUsages::UNIFORM);
        let jobs = self.init(bytemuck::cast_slice(&batch.jobs), wgpu::BufferUsages::STORAGE);
        let [w, h, d] = batch.atlas_size();
        let atlas = self.device.create_texture(&wgpu::TextureDescriptor {
            label: Some("producer atlas"),
            size: wgpu::Extent3d { width: w, height: h, depth_or_array_layers: d },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D3,
            format: wgpu::TextureFormat::Rgba16Float,
            usage: wgpu::TextureUsages::STORAGE_BINDING | wgpu::TextureUsages::COPY_SRC,
            view_formats: &[],
        });
        let view = atlas.create_view(&Default::default());
        let group =
            self.bind(&self.atlas_pipeline, &[(0, params.as_entire_binding()), (1, jobs.as_entire_binding()), (3, wgpu::BindingResource::TextureView(&view))]);
        Prepared { group, workgroups: gpu_noise::workgroups(batch.side, batch.jobs.len() as u32), out: None, atlas: Some(atlas) }
    }

    /// Submits one dispatch and waits for it; the wall time of submit + wait.
    pub fn dispatch(&self, pipeline: &wgpu::ComputePipeline, p: &Prepared) -> Result<Duration, GpuError> {
        let mut encoder = self.device.create_command_encoder(&Default::default());
        {
            let mut pass = encoder.begin_compute_pass(&Default::default());
            pass.set_pipeline(pipeline);
            pass.set_bind_group(0, &p.group, &[]);
            pass.dispatch_workgroups(p.workgroups[0], p.workgroups[1], p.workgroups[2]);
        }
        let commands = encoder.finish();
        let t = Instant::now();
        self.queue.submit([commands]);
        self.device.poll(wgpu::PollType::wait_indefinitely()).map_err(|e| GpuError::Failed(format!("poll: {e}")))?;
        Ok(t.elapsed())
    }

    fn map(&self, staging: &wgpu::Buffer) -> Result<Vec<u8>, GpuError> {
        staging.slice(..).map_async(wgpu::MapMode::Read, |_| {});
        self.device.poll(wgpu::PollType::wait_indefinitely()).map_err(|e| GpuError::Failed(format!("poll: {e}")))?;
        let bytes = staging.slice(..).get_mapped_range().to_vec();
        Ok(bytes)
    }

    /// Runs the buffer entry once: per job, its stored voxels (x fastest).
    pub fn run_buffer(&self, batch: &NoiseBatch) -> Result<Vec<Vec<Voxel>>, GpuError> {
        let p = self.prepare_buffer(batch);
        self.dispatch(&self.buffer_pipeline, &p)?;
        let out = p.out.as_ref().ok_or_else(|| GpuError::Failed("no output buffer".into()))?;
        let staging = self.zeroed(out.size(), wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST);
        let mut encoder = self.device.create_command_encoder(&Default::default());
        encoder.copy_buffer_to_buffer(out, 0, &staging, 0, out.size());
        self.queue.submit([encoder.finish()]);
        let bytes = self.map(&staging)?;
        let all: &[Voxel] = bytemuck::cast_slice(&bytes);
        Ok(all.chunks((batch.side as usize).pow(3)).map(|c| c.to_vec()).collect())
    }

    /// Runs the atlas entry once: per job, its stored voxels as f16 bits read from its slot.
    pub fn run_atlas(&self, batch: &NoiseBatch) -> Result<Vec<Vec<[u16; 4]>>, GpuError> {
        let p = self.prepare_atlas(batch);
        self.dispatch(&self.atlas_pipeline, &p)?;
        let texture = p.atlas.as_ref().ok_or_else(|| GpuError::Failed("no atlas".into()))?;
        let s = texture.size();
        let row = (s.width * 8).div_ceil(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT) * wgpu::COPY_BYTES_PER_ROW_ALIGNMENT;
        let staging = self.zeroed((row * s.height * s.depth_or_array_layers) as u64, wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST);
        let mut encoder = self.device.create_command_encoder(&Default::default());
        encoder.copy_texture_to_buffer(
            wgpu::TexelCopyTextureInfo { texture, mip_level: 0, origin: wgpu::Origin3d::ZERO, aspect: wgpu::TextureAspect::All },
            wgpu::TexelCopyBufferInfo {
                buffer: &staging,
                layout: wgpu::TexelCopyBufferLayout { offset: 0, bytes_per_row: Some(row), rows_per_image: Some(s.height) },
            },
            s,
        );
        self.queue.submit([encoder.finish()]);
        let bytes = self.map(&staging)?;
        let texel = |x: u32, y: u32, z: u32| -> [u16; 4] {
            let at = ((z * s.height + y) * row + x * 8) as usize;
            bytemuck::pod_read_unaligned(&bytes[at..at + 8])
        };
        let side = batch.side;
        Ok(batch
            .jobs
            .iter()
            .map(|j| {
                let mut v = Vec::with_capacity((side * side * side) as usize);
                for z in 0..side {
                    for y in 0..side {
                        for x in 0..side {
                            v.push(texel(j.slot[0] + x, j.slot[1] + y, j.slot[2] + z));
                        }
                    }
                }
                v
            })
            .collect())
    }
}

/// The atlas entries as the streaming stages run them on the render device: the bricks the
/// main world left to the GPU (`StreamingConfig::gpu_producers`) are written straight into
/// the brick atlas, one dispatch per volume, level and kernel, before the frame's passes.
/// Mesh distance grids are uploaded once per grid and kept while their producer lives.
pub struct AtlasProducer {
    noise: wgpu::ComputePipeline,
    hypertexture: wgpu::ComputePipeline,
    /// Storage copies of the hypertextures' distance grids, by grid (the `Arc` keeps the
    /// address from being reused while the entry lives).
    grids: Vec<(std::sync::Arc<crate::production::mesh_sdf::SdfGrid>, wgpu::Buffer)>,
    /// The one-value grid binding of ball unions (the shader reads binding 4 statically).
    no_grid: wgpu::Buffer,
}

impl AtlasProducer {
    pub fn new(device: &wgpu::Device) -> AtlasProducer {
        AtlasProducer {
            noise: compute_pipeline(device, gpu_noise::SHADER, "produce_noise_atlas"),
            hypertexture: compute_pipeline(device, gpu_hypertexture::SHADER, "produce_hypertexture_atlas"),
            grids: Vec::new(),
            no_grid: device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("gv_no_grid"),
                contents: bytemuck::cast_slice(&[0f32]),
                usage: wgpu::BufferUsages::STORAGE,
            }),
        }
    }

    /// Encodes the dispatches that fill `jobs` — (node, texel origin of its slot) — of
    /// `kernel` into `atlas`. Returns how many bricks were encoded; levels the kernel cannot
    /// reproduce are skipped (the main world never leaves those to the GPU).
    pub fn encode(
        &mut self,
        device: &wgpu::Device,
        encoder: &mut wgpu::CommandEncoder,
        atlas: &wgpu::Texture,
        kernel: &GpuKernel,
        jobs: &[(NodeKey, [u32; 3])],
    ) -> usize {
        let mut levels: Vec<u32> = jobs.iter().map(|(k, _)| k.level).collect();
        levels.sort_unstable();
        levels.dedup();
        let view = atlas.create_view(&Default::default());
        let m = match kernel {
            GpuKernel::Noise(c) => c.m,
            GpuKernel::Hypertexture(h) => h.m,
        };
        let side = gpu_noise::brick_side(m);
        let per_dispatch = (device.limits().max_compute_workgroups_per_dimension / side.div_ceil(gpu_noise::WORKGROUP)).max(1) as usize;
        let grid = match kernel {
            GpuKernel::Hypertexture(h) => Some(self.grid_buffer(device, h)),
            GpuKernel::Noise(_) => None,
        };
        let init = |bytes: &[u8], usage| device.create_buffer_init(&wgpu::util::BufferInitDescriptor { label: None, contents: bytes, usage });
        let mut encoded = 0;
        for level in levels {
            let at_level: Vec<(NodeKey, [u32; 3])> = jobs.iter().filter(|(k, _)| k.level == level).copied().collect();
            for chunk in at_level.chunks(per_dispatch) {
                let count = chunk.len() as u32;
                // (params, jobs) bytes of this kernel, or None where it cannot reproduce the level.
                let bytes = match kernel {
                    GpuKernel::Noise(c) => gpu_noise::level_params(c, level, count).map(|p| {
                        let jobs: Vec<GpuBrickJob> = chunk.iter().map(|(k, o)| gpu_noise::job(c, *k, *o)).collect();
                        (bytemuck::bytes_of(&p).to_vec(), bytemuck::cast_slice(&jobs).to_vec())
                    }),
                    GpuKernel::Hypertexture(h) => gpu_hypertexture::level_params(h, level, count).map(|p| {
                        let jobs: Vec<_> = chunk.iter().map(|(k, o)| gpu_hypertexture::job(h, *k, *o)).collect();
                        (bytemuck::bytes_of(&p).to_vec(), bytemuck::cast_slice(&jobs).to_vec())
                    }),
                };
                let Some((params, job_bytes)) = bytes else { continue };
                let params = init(&params, wgpu::BufferUsages::UNIFORM);
                let job_buffer = init(&job_bytes, wgpu::BufferUsages::STORAGE);
                let pipeline = if grid.is_some() { &self.hypertexture } else { &self.noise };
                let mut entries = vec![
                    wgpu::BindGroupEntry { binding: 0, resource: params.as_entire_binding() },
                    wgpu::BindGroupEntry { binding: 1, resource: job_buffer.as_entire_binding() },
                    wgpu::BindGroupEntry { binding: 3, resource: wgpu::BindingResource::TextureView(&view) },
                ];
                if let Some(g) = &grid {
                    entries.push(wgpu::BindGroupEntry { binding: 4, resource: g.as_entire_binding() });
                }
                let group = device.create_bind_group(&wgpu::BindGroupDescriptor {
                    label: Some("gv_produce_atlas"),
                    layout: &pipeline.get_bind_group_layout(0),
                    entries: &entries,
                });
                let [x, y, z] = gpu_noise::workgroups(side, count);
                let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("gigavoxels produce"), timestamp_writes: None });
                pass.set_pipeline(pipeline);
                pass.set_bind_group(0, &group, &[]);
                pass.dispatch_workgroups(x, y, z);
                encoded += chunk.len();
            }
        }
        encoded
    }

    /// The storage copy of a hypertexture's distance grid (uploaded on first use).
    fn grid_buffer(&mut self, device: &wgpu::Device, h: &Hypertexture) -> wgpu::Buffer {
        let SdfField::Grid(g) = &h.field else { return self.no_grid.clone() };
        // Grids no producer holds any more are dropped (only this cache refers to them).
        self.grids.retain(|(held, _)| std::sync::Arc::strong_count(held) > 1 || std::sync::Arc::ptr_eq(held, g));
        if let Some((_, b)) = self.grids.iter().find(|(held, _)| std::sync::Arc::ptr_eq(held, g)) {
            return b.clone();
        }
        let b = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("gv_sdf_grid"),
            contents: bytemuck::cast_slice(gpu_hypertexture::grid_values(h)),
            usage: wgpu::BufferUsages::STORAGE,
        });
        self.grids.push((g.clone(), b.clone()));
        b
    }
}
