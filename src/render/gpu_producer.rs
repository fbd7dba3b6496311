//! Running the GPU brick producers. [`GpuProducer`]: the noise kernel
//! (`shaders/produce_noise.wgsl`, host side in [`crate::production::gpu_noise`]) on a
//! [`GpuDevice`] of its own, for the tests and the bench; [`Job`] and the `*_entry`
//! functions: any producer kernel's buffer and atlas entries on such a device (the tests run
//! the hypertexture and Menger kernels through them); [`AtlasProducer`]: the noise and
//! hypertexture kernels on the render device, for streaming. One dispatch fills a batch
//! of one level's bricks, into a storage buffer (f32, the contract tests' view) or into an
//! `Rgba16Float` 3D texture laid out like the engine's brick atlas. The tests compare both
//! with the CPU twin (`NoiseCloud::voxel`), and `gigavoxels bench-producers` times the
//! dispatch against the CPU producer on every thread, side by side.

use std::time::Duration;

use wgpu::util::DeviceExt;

use crate::production::GpuKernel;
use crate::production::gpu_hypertexture;
use crate::production::gpu_noise::{self, GpuBrickJob, GpuNoiseParams};
use crate::production::hypertexture::{Hypertexture, SdfField};
use crate::production::noise::NoiseCloud;
use crate::render::device::{GpuDevice, GpuError, compute_pipeline};
use crate::structure::{NodeKey, Voxel};

/// One dispatch of a producer entry: its uniform and brick jobs as bytes, storage buffers
/// bound beyond the shared ones (a hypertexture's grid at 4), `bricks` bricks of `side`.
pub struct Job<'a> {
    pub uniform: &'a [u8],
    pub jobs: &'a [u8],
    pub extra: &'a [(u32, &'a wgpu::Buffer)],
    pub bricks: usize,
    pub side: u32,
}

/// A batch's resources, bound and ready to dispatch (repeatedly, for timing).
pub struct Prepared {
    pub group: wgpu::BindGroup,
    pub workgroups: [u32; 3],
    pub out: Option<wgpu::Buffer>,
    pub atlas: Option<wgpu::Texture>,
}

/// The smallest cube of slots holding `bricks` bricks.
fn grid(bricks: usize) -> u32 {
    (1..).find(|g: &u32| (g * g * g) as usize >= bricks).unwrap_or(1)
}

/// Atlas slots (texel origins) for `bricks` bricks of `side` on a cubic grid, x fastest,
/// and the atlas size that holds them.
pub fn slots(bricks: usize, side: u32) -> (Vec<[u32; 3]>, [u32; 3]) {
    let g = grid(bricks);
    let s = (0..bricks as u32).map(|i| [i % g * side, i / g % g * side, i / (g * g) * side]).collect();
    (s, [g * side, g * side, (bricks as u32).div_ceil(g * g) * side])
}

/// The uniform (binding 0), jobs (1) and extra bindings of `j`, with `output` at its binding.
fn prepare(gpu: &GpuDevice, pipeline: &wgpu::ComputePipeline, j: &Job, output: (u32, wgpu::BindingResource)) -> Result<wgpu::BindGroup, GpuError> {
    let params = gpu.buffer(j.uniform, wgpu::BufferUsages::UNIFORM)?;
    let jobs = gpu.buffer(j.jobs, wgpu::BufferUsages::STORAGE)?;
    let mut res = vec![(0, params.as_entire_binding()), (1, jobs.as_entire_binding()), output];
    res.extend(j.extra.iter().map(|(b, buf)| (*b, buf.as_entire_binding())));
    gpu.bind(pipeline, &res)
}

/// A buffer entry's resources for `j`: the f32 voxels go to a storage buffer at binding 2.
pub fn prepare_buffer_entry(gpu: &GpuDevice, pipeline: &wgpu::ComputePipeline, j: &Job) -> Result<Prepared, GpuError> {
    let out = gpu.zeroed(j.bricks as u64 * (j.side as u64).pow(3) * 16, wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC)?;
    let group = prepare(gpu, pipeline, j, (2, out.as_entire_binding()))?;
    Ok(Prepared { group, workgroups: gpu_noise::workgroups(j.side, j.bricks as u32), out: Some(out), atlas: None })
}

/// An atlas entry's resources for `j`: an `Rgba16Float` 3D storage texture of `size` at
/// binding 3 (the jobs carry their slots).
pub fn prepare_atlas_entry(gpu: &GpuDevice, pipeline: &wgpu::ComputePipeline, j: &Job, size: [u32; 3]) -> Result<Prepared, GpuError> {
    let atlas = gpu.storage_texture("producer atlas", size, wgpu::TextureFormat::Rgba16Float)?;
    let view = atlas.create_view(&Default::default());
    let group = prepare(gpu, pipeline, j, (3, wgpu::BindingResource::TextureView(&view)))?;
    Ok(Prepared { group, workgroups: gpu_noise::workgroups(j.side, j.bricks as u32), out: None, atlas: Some(atlas) })
}

/// Runs a buffer entry once: per job, its stored voxels (x fastest).
pub fn run_buffer_entry(gpu: &GpuDevice, pipeline: &wgpu::ComputePipeline, j: &Job) -> Result<Vec<Vec<Voxel>>, GpuError> {
    let p = prepare_buffer_entry(gpu, pipeline, j)?;
    gpu.dispatch(pipeline, &p.group, p.workgroups)?;
    let out = p.out.as_ref().ok_or_else(|| GpuError::Failed("no output buffer".into()))?;
    // Collected, not cast: the staging bytes need not be aligned for f32.
    let all: Vec<Voxel> = bytemuck::pod_collect_to_vec(&gpu.read_buffer(out)?);
    Ok(all.chunks((j.side as usize).pow(3)).map(|c| c.to_vec()).collect())
}

/// Runs an atlas entry once (the jobs' slots are `slots`, the atlas `size`): per job, its
/// stored voxels as f16 bits read from its slot (x fastest).
pub fn run_atlas_entry(gpu: &GpuDevice, pipeline: &wgpu::ComputePipeline, j: &Job, slots: &[[u32; 3]], size: [u32; 3]) -> Result<Vec<Vec<[u16; 4]>>, GpuError> {
    let p = prepare_atlas_entry(gpu, pipeline, j, size)?;
    gpu.dispatch(pipeline, &p.group, p.workgroups)?;
    let atlas = p.atlas.as_ref().ok_or_else(|| GpuError::Failed("no atlas".into()))?;
    let texels: Vec<[u16; 4]> = bytemuck::pod_collect_to_vec(&gpu.read_texture(atlas)?);
    let [w, h, _] = size;
    let s = j.side;
    Ok(slots
        .iter()
        .map(|slot| {
            let mut v = Vec::with_capacity((s * s * s) as usize);
            for z in 0..s {
                for y in 0..s {
                    for x in 0..s {
                        v.push(texels[(((slot[2] + z) * h + slot[1] + y) * w + slot[0] + x) as usize]);
                    }
                }
            }
            v
        })
        .collect())
}

/// One level's bricks of one cloud, with atlas slots on a cubic grid ([`slots`]).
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
        let (slot, _) = slots(keys.len(), side);
        let jobs = keys.iter().zip(slot).map(|(&key, s)| gpu_noise::job(cloud, key, s)).collect();
        keys.iter().all(|k| k.level == level).then_some(NoiseBatch { params, jobs, side })
    }

    /// Texels of the atlas the batch's slots fill.
    pub fn atlas_size(&self) -> [u32; 3] {
        slots(self.jobs.len(), self.side).1
    }

    /// The batch as a producer entry's dispatch.
    fn job(&self) -> Job<'_> {
        Job { uniform: bytemuck::bytes_of(&self.params), jobs: bytemuck::cast_slice(&self.jobs), extra: &[], bricks: self.jobs.len(), side: self.side }
    }
}

/// The noise kernel's two pipelines on a [`GpuDevice`] of their own.
pub struct GpuProducer {
    pub gpu: GpuDevice,
    pub buffer_pipeline: wgpu::ComputePipeline,
    pub atlas_pipeline: wgpu::ComputePipeline,
}

impl GpuProducer {
    pub fn new() -> Result<GpuProducer, GpuError> {
        let gpu = GpuDevice::new("gigavoxels producer")?;
        let buffer_pipeline = gpu.compute_pipeline(gpu_noise::SHADER, "produce_noise_buffer")?;
        let atlas_pipeline = gpu.compute_pipeline(gpu_noise::SHADER, "produce_noise_atlas")?;
        Ok(GpuProducer { gpu, buffer_pipeline, atlas_pipeline })
    }

    pub fn adapter_name(&self) -> String {
        self.gpu.adapter_name()
    }

    /// The buffer entry's resources for `batch`.
    pub fn prepare_buffer(&self, batch: &NoiseBatch) -> Result<Prepared, GpuError> {
        prepare_buffer_entry(&self.gpu, &self.buffer_pipeline, &batch.job())
    }

    /// The atlas entry's resources for `batch` (an `Rgba16Float` 3D storage texture).
    pub fn prepare_atlas(&self, batch: &NoiseBatch) -> Result<Prepared, GpuError> {
        prepare_atlas_entry(&self.gpu, &self.atlas_pipeline, &batch.job(), batch.atlas_size())
    }

    /// Submits one dispatch and waits for it; the wall time of submit + wait.
    pub fn dispatch(&self, pipeline: &wgpu::ComputePipeline, p: &Prepared) -> Result<Duration, GpuError> {
        self.gpu.dispatch(pipeline, &p.group, p.workgroups)
    }

    /// Runs the buffer entry once: per job, its stored voxels (x fastest).
    pub fn run_buffer(&self, batch: &NoiseBatch) -> Result<Vec<Vec<Voxel>>, GpuError> {
        run_buffer_entry(&self.gpu, &self.buffer_pipeline, &batch.job())
    }

    /// Runs the atlas entry once: per job, its stored voxels as f16 bits read from its slot.
    pub fn run_atlas(&self, batch: &NoiseBatch) -> Result<Vec<Vec<[u16; 4]>>, GpuError> {
        let slots: Vec<[u32; 3]> = batch.jobs.iter().map(|j| j.slot).collect();
        run_atlas_entry(&self.gpu, &self.atlas_pipeline, &batch.job(), &slots, batch.atlas_size())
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
