//! Test-side helpers of the GPU producer tests: the library's device
//! ([`GpuDevice`]) for the shader's helper kernels (`helpers.wgsl`: integer arithmetic, f16
//! rounding, layout echo, FMA probe), failing the test where a step fails; ulp distances and
//! agreement counts, and nodes on a cloud's surface.
#![allow(dead_code)]

pub mod scenes;

use std::ops::Deref;
use std::time::Duration;

use gigavoxels::production::BrickProducer;
use gigavoxels::production::noise::NoiseCloud;
use gigavoxels::render::device::GpuDevice;
use gigavoxels::render::gpu_producer;
pub use gigavoxels::render::gpu_producer::{Job, slots};
use gigavoxels::structure::NodeKey;

/// [`GpuDevice`] whose steps panic instead of returning errors (the methods below shadow
/// the fallible ones of the same name); a missing adapter fails the test, never skips it.
pub struct Gpu(GpuDevice);

impl Deref for Gpu {
    type Target = GpuDevice;
    fn deref(&self) -> &GpuDevice {
        &self.0
    }
}

impl Gpu {
    pub fn new() -> Gpu {
        Gpu(GpuDevice::new("producer-test").unwrap_or_else(|e| panic!("{e}; set WGPU_BACKEND=vulkan with lavapipe installed")))
    }

    pub fn pipeline(&self, source: &str, entry: &str) -> wgpu::ComputePipeline {
        self.0.compute_pipeline(source, entry).unwrap()
    }

    pub fn buffer(&self, bytes: &[u8], usage: wgpu::BufferUsages) -> wgpu::Buffer {
        self.0.buffer(bytes, usage).unwrap()
    }

    pub fn zeroed(&self, size: u64, usage: wgpu::BufferUsages) -> wgpu::Buffer {
        self.0.zeroed(size, usage).unwrap()
    }

    pub fn bind(&self, pipeline: &wgpu::ComputePipeline, resources: &[(u32, wgpu::BindingResource)]) -> wgpu::BindGroup {
        self.0.bind(pipeline, resources).unwrap()
    }

    /// Submits one dispatch and waits for it; returns the wall time of submit + wait.
    pub fn dispatch(&self, pipeline: &wgpu::ComputePipeline, group: &wgpu::BindGroup, workgroups: [u32; 3]) -> Duration {
        self.0.dispatch(pipeline, group, workgroups).unwrap()
    }

    pub fn read_buffer(&self, buffer: &wgpu::Buffer) -> Vec<u8> {
        self.0.read_buffer(buffer).unwrap()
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

/// Runs a buffer entry once ([`gpu_producer::run_buffer_entry`]): per job, its voxels.
pub fn run_buffer_entry(gpu: &Gpu, pipeline: &wgpu::ComputePipeline, j: &Job) -> Vec<Vec<[f32; 4]>> {
    gpu_producer::run_buffer_entry(gpu, pipeline, j).unwrap()
}

/// Runs an atlas entry once (jobs' slots from [`slots`]): per job, its voxels as f16 bits.
pub fn run_atlas_entry(gpu: &Gpu, pipeline: &wgpu::ComputePipeline, j: &Job, slots: &[[u32; 3]], size: [u32; 3]) -> Vec<Vec<[u16; 4]>> {
    gpu_producer::run_atlas_entry(gpu, pipeline, j, slots, size).unwrap()
}
