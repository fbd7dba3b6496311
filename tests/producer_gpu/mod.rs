//! Test-side helpers of the GPU producer tests: a wgpu device for the shader's helper kernels
//! (`helpers.wgsl`: integer arithmetic, f16 rounding, layout echo, FMA probe), ulp
//! distances and agreement counts, and nodes on a cloud's surface.
#![allow(dead_code)]

pub mod scenes;

use std::time::{Duration, Instant};

use bevy::tasks::block_on;
use gigavoxels::production::BrickProducer;
use gigavoxels::production::noise::NoiseCloud;
use gigavoxels::structure::NodeKey;
use wgpu::util::DeviceExt;

pub struct Gpu {
    pub adapter: wgpu::Adapter,
    pub device: wgpu::Device,
    pub queue: wgpu::Queue,
}

impl Gpu {
    pub fn new() -> Gpu {
        let instance = wgpu::Instance::new(wgpu::InstanceDescriptor {
            backends: wgpu::Backends::from_env().unwrap_or(wgpu::Backends::VULKAN),
            ..wgpu::InstanceDescriptor::new_without_display_handle()
        });
        let adapter =
            block_on(instance.request_adapter(&wgpu::RequestAdapterOptions { power_preference: wgpu::PowerPreference::HighPerformance, ..Default::default() }))
                .unwrap_or_else(|e| panic!("no Vulkan adapter ({e}); set WGPU_BACKEND=vulkan with lavapipe installed"));
        let (device, queue) =
            block_on(adapter.request_device(&wgpu::DeviceDescriptor { label: Some("producer-test"), required_limits: adapter.limits(), ..Default::default() }))
                .expect("device");
        Gpu { adapter, device, queue }
    }

    pub fn adapter_name(&self) -> String {
        let i = self.adapter.get_info();
        format!("{} ({:?}, driver {} {})", i.name, i.backend, i.driver, i.driver_info)
    }

    pub fn pipeline(&self, source: &str, entry: &str) -> wgpu::ComputePipeline {
        let module = self.device.create_shader_module(wgpu::ShaderModuleDescriptor { label: Some(entry), source: wgpu::ShaderSource::Wgsl(source.into()) });
        self.device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some(entry),
            layout: None,
            module: &module,
            entry_point: Some(entry),
            compilation_options: Default::default(),
            cache: None,
        })
    }

    pub fn buffer(&self, bytes: &[u8], usage: wgpu::BufferUsages) -> wgpu::Buffer {
        self.device.create_buffer_init(&wgpu::util::BufferInitDescriptor { label: None, contents: bytes, usage })
    }

    pub fn zeroed(&self, size: u64, usage: wgpu::BufferUsages) -> wgpu::Buffer {
        self.device.create_buffer(&wgpu::BufferDescriptor { label: None, size, usage, mapped_at_creation: false })
    }

    pub fn bind(&self, pipeline: &wgpu::ComputePipeline, resources: &[(u32, wgpu::BindingResource)]) -> wgpu::BindGroup {
        let entries: Vec<wgpu::BindGroupEntry> = resources.iter().map(|(b, r)| wgpu::BindGroupEntry { binding: *b, resource: r.clone() }).collect();
        self.device.create_bind_group(&wgpu::BindGroupDescriptor { label: None, layout: &pipeline.get_bind_group_layout(0), entries: &entries })
    }

    /// Submits one dispatch and waits for it; returns the wall time of submit + wait.
    pub fn dispatch(&self, pipeline: &wgpu::ComputePipeline, group: &wgpu::BindGroup, workgroups: [u32; 3]) -> Duration {
        let mut encoder = self.device.create_command_encoder(&Default::default());
        {
            let mut pass = encoder.begin_compute_pass(&Default::default());
            pass.set_pipeline(pipeline);
            pass.set_bind_group(0, group, &[]);
            pass.dispatch_workgroups(workgroups[0], workgroups[1], workgroups[2]);
        }
        let commands = encoder.finish();
        let t = Instant::now();
        self.queue.submit([commands]);
        self.device.poll(wgpu::PollType::wait_indefinitely()).unwrap();
        t.elapsed()
    }

    pub fn read_buffer(&self, buffer: &wgpu::Buffer) -> Vec<u8> {
        let staging = self.zeroed(buffer.size(), wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST);
        let mut encoder = self.device.create_command_encoder(&Default::default());
        encoder.copy_buffer_to_buffer(buffer, 0, &staging, 0, buffer.size());
        self.queue.submit([encoder.finish()]);
        staging.slice(..).map_async(wgpu::MapMode::Read, |r| r.unwrap());
        self.device.poll(wgpu::PollType::wait_indefinitely()).unwrap();
        let bytes = staging.slice(..).get_mapped_range().to_vec();
        bytes
    }

    /// Reads an Rgba16Float 3D texture back as texels (x fastest, then y, then z).
    pub fn read_texture(&self, texture: &wgpu::Texture) -> Vec<[u16; 4]> {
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
        staging.slice(..).map_async(wgpu::MapMode::Read, |r| r.unwrap());
        self.device.poll(wgpu::PollType::wait_indefinitely()).unwrap();
        let bytes = staging.slice(..).get_mapped_range().to_vec();
        let mut texels = Vec::with_capacity((s.width * s.height * s.depth_or_array_layers) as usize);
        for z in 0..s.depth_or_array_layers {
            for y in 0..s.height {
                let start = ((z * s.height + y) * row) as usize;
                let line: &[[u16; 4]] = bytemuck::cast_slice(&bytes[start..start + (s.width * 8) as usize]);
                texels.extend_from_slice(line);
            }
        }
        texels
    }
}

/// Distance in ulps between two f32 (ordered bit patterns; +0 and −0 are 1 apart).
pub fn ulps_f32(a: f32, b: f32) -> u64 {
    let o = |x: f32| {
        let b = x.to_bits() as i64;
        if b & 0x8000_0000 != 0 { -(b & 0x7fff_ffff) - 1 } else { b }
    };
    (o(a) - o(b)).unsigned_abs()
}

/// Distance in ulps between two f16 bit patterns.
pub fn ulps_f16(a: u16, b: u16) -> u64 {
    let o = |x: u16| {
        let b = x as i64;
        if b & 0x8000 != 0 { -(b & 0x7fff) - 1 } else { b }
    };
    (o(a) - o(b)).unsigned_abs()
}

#[derive(Default, Clone, Copy, Debug)]
pub struct Agreement {
    pub values: u64,
    pub equal: u64,
    pub max_ulps: u64,
}

impl Agreement {
    pub fn add(&mut self, ulps: u64) {
        self.values += 1;
        self.equal += (ulps == 0) as u64;
        self.max_ulps = self.max_ulps.max(ulps);
    }
    pub fn merge(&mut self, o: Agreement) {
        self.values += o.values;
        self.equal += o.equal;
        self.max_ulps = self.max_ulps.max(o.max_ulps);
    }
    pub fn fraction(&self) -> f64 {
        self.equal as f64 / self.values.max(1) as f64
    }
}

impl std::fmt::Display for Agreement {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{} bitwise equal ({:.6}), max {} ulp", self.equal, self.values, self.fraction(), self.max_ulps)
    }
}

/// Non-empty nodes of `cloud` at `level` where the ball's surface (and a shell just inside
/// and outside it) crosses a few fixed directions, deduplicated, at most `limit`.
pub fn surface_keys(cloud: &NoiseCloud, level: u32, limit: usize) -> Vec<NodeKey> {
    let cells = gigavoxels::structure::addressing::cells_per_axis(cloud.n, level);
    let mut keys = Vec::new();
    let dirs: [[f64; 3]; 10] = [
        [1.0, 0.0, 0.0],
        [0.0, -1.0, 0.0],
        [0.0, 0.0, 1.0],
        [0.577, 0.577, 0.577],
        [-0.577, 0.577, -0.577],
        [0.6, -0.8, 0.0],
        [0.267, 0.534, -0.802],
        [-0.9, 0.3, 0.316],
        [0.123, -0.456, 0.881],
        [-0.3, -0.3, -0.906],
    ];
    for s in [1.0, 0.93, 1.07] {
        for d in dirs {
            let norm = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
            let coord = [0, 1, 2].map(|a| {
                let p = (cloud.centre[a] + cloud.radius * s * d[a] / norm).clamp(0.0, 1.0);
                ((p * cells as f64) as u64).min(cells - 1)
            });
            let key = NodeKey { level, coord };
            if !keys.contains(&key) && !is_empty(cloud, key) && keys.len() < limit {
                keys.push(key);
            }
        }
    }
    keys
}

/// `NoiseCloud::produce` calls the node empty.
pub fn is_empty(cloud: &NoiseCloud, key: NodeKey) -> bool {
    let mut b = vec![[0.0; 4]; cloud.info().brick_len()];
    cloud.produce(key, &mut b).content == gigavoxels::production::NodeContent::Empty
}

/// The CPU producer's brick of a non-empty node (apron included, x fastest).
pub fn cpu_brick(cloud: &NoiseCloud, key: NodeKey) -> Vec<[f32; 4]> {
    let mut b = vec![[0.0; 4]; cloud.info().brick_len()];
    cloud.produce(key, &mut b);
    b
}

fn grid(jobs: usize) -> u32 {
    (1..).find(|g: &u32| (g * g * g) as usize >= jobs).unwrap()
}

pub struct Prepared {
    pub group: wgpu::BindGroup,
    pub workgroups: [u32; 3],
    pub out: Option<wgpu::Buffer>,
    pub atlas: Option<wgpu::Texture>,
}

// ---------------------------------------------------------------- any producer's entries

/// One dispatch of a producer entry: uniform, jobs, extra storage bindings, bricks of `side`.
pub struct Job<'a> {
    pub uniform: &'a [u8],
    pub jobs: &'a [u8],
    pub extra: &'a [(u32, &'a wgpu::Buffer)],
    pub bricks: usize,
    pub side: u32,
}

/// Atlas slots for `bricks` bricks of `side` on a cubic grid, and the atlas size.
pub fn slots(bricks: usize, side: u32) -> (Vec<[u32; 3]>, [u32; 3]) {
    let g = grid(bricks);
    let s = (0..bricks as u32).map(|i| [i % g * side, i / g % g * side, i / (g * g) * side]).collect();
    (s, [g * side, g * side, (bricks as u32).div_ceil(g * g) * side])
}

pub fn prepare_buffer_entry(gpu: &Gpu, pipeline: &wgpu::ComputePipeline, j: &Job) -> Prepared {
    let params = gpu.buffer(j.uniform, wgpu::BufferUsages::UNIFORM);
    let jobs = gpu.buffer(j.jobs, wgpu::BufferUsages::STORAGE);
    let out = gpu.zeroed(j.bricks as u64 * (j.side as u64).pow(3) * 16, wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC);
    let mut res = vec![(0, params.as_entire_binding()), (1, jobs.as_entire_binding()), (2, out.as_entire_binding())];
    res.extend(j.extra.iter().map(|(b, buf)| (*b, buf.as_entire_binding())));
    let group = gpu.bind(pipeline, &res);
    Prepared { group, workgroups: gigavoxels::production::gpu_noise::workgroups(j.side, j.bricks as u32), out: Some(out), atlas: None }
}

pub fn prepare_atlas_entry(gpu: &Gpu, pipeline: &wgpu::ComputePipeline, j: &Job, size: [u32; 3]) -> Prepared {
    let params = gpu.buffer(j.uniform, wgpu::BufferUsages::UNIFORM);
    let jobs = gpu.buffer(j.jobs, wgpu::BufferUsages::STORAGE);
    let atlas = gpu.device.create_texture(&wgpu::TextureDescriptor {
        label: Some("atlas"),
        size: wgpu::Extent3d { width: size[0], height: size[1], depth_or_array_layers: size[2] },
        mip_level_count: 1,
        sample_count: 1,
        dimension: wgpu::TextureDimension::D3,
        format: wgpu::TextureFormat::Rgba16Float,
        usage: wgpu::TextureUsages::STORAGE_BINDING | wgpu::TextureUsages::COPY_SRC,
        view_formats: &[],
    });
    let view = atlas.create_view(&Default::default());
    let mut res = vec![(0, params.as_entire_binding()), (1, jobs.as_entire_binding()), (3, wgpu::BindingResource::TextureView(&view))];
    res.extend(j.extra.iter().map(|(b, buf)| (*b, buf.as_entire_binding())));
    let group = gpu.bind(pipeline, &res);
    Prepared { group, workgroups: gigavoxels::production::gpu_noise::workgroups(j.side, j.bricks as u32), out: None, atlas: Some(atlas) }
}

/// Runs a buffer entry once: per job, its stored voxels (x fastest).
pub fn run_buffer_entry(gpu: &Gpu, pipeline: &wgpu::ComputePipeline, j: &Job) -> Vec<Vec<[f32; 4]>> {
    let p = prepare_buffer_entry(gpu, pipeline, j);
    gpu.dispatch(pipeline, &p.group, p.workgroups);
    let bytes = gpu.read_buffer(p.out.as_ref().unwrap());
    let all: &[[f32; 4]] = bytemuck::cast_slice(&bytes);
    all.chunks((j.side as usize).pow(3)).map(|c| c.to_vec()).collect()
}

/// Runs an atlas entry once (jobs' slots from [`slots`]): per job, its voxels as f16 bits.
pub fn run_atlas_entry(gpu: &Gpu, pipeline: &wgpu::ComputePipeline, j: &Job, slots: &[[u32; 3]], size: [u32; 3]) -> Vec<Vec<[u16; 4]>> {
    let p = prepare_atlas_entry(gpu, pipeline, j, size);
    gpu.dispatch(pipeline, &p.group, p.workgroups);
    let texels = gpu.read_texture(p.atlas.as_ref().unwrap());
    let [w, h, _] = size;
    let s = j.side;
    slots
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
        .collect()
}
