//! Test-side helpers of the GPU producer tests: a wgpu device for the shader's helper kernels
//! (`helpers.wgsl`: integer arithmetic, f16 rounding, layout echo, FMA probe), ulp
//! distances and agreement counts, and nodes on a cloud's surface.
#![allow(dead_code)]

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
            block_on(adapter.request_device(&wgpu::DeviceDescriptor { label: Some("gpunoise-test"), required_limits: adapter.limits(), ..Default::default() }))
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
