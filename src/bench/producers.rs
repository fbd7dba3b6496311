//! `gigavoxels bench-producers`: brick production speed of the GPU producer
//! (`shaders/produce_noise.wgsl`, one dispatch into an `Rgba16Float` atlas) against the CPU
//! producer (`NoiseCloud::produce` on every thread, and on one), for the same non-empty
//! nodes near the cloud's surface. Rounds interleave the three, so a load change on a
//! shared machine hits all of them; each figure is the median of the rounds. The GPU and
//! CPU bricks are the same bits (tests/gpu_producers.rs), so this is speed at equal error.

use std::time::{Duration, Instant};

use crate::production::noise::NoiseCloud;
use crate::production::{BrickProducer, NodeContent};
use crate::render::gpu_producer::{GpuProducer, NoiseBatch};
use crate::structure::NodeKey;
use crate::structure::addressing::cells_per_axis;

/// One measurement's result.
#[derive(Clone, Debug)]
pub struct ProducerSpeed {
    pub adapter: String,
    pub bricks: usize,
    pub m: u32,
    pub level: u32,
    pub threads: usize,
    pub gpu: Duration,
    pub cpu_all: Duration,
    pub cpu_one: Duration,
}

impl ProducerSpeed {
    /// A Markdown table: bricks per second and time, the adapter named.
    pub fn markdown(&self) -> String {
        let rate = |d: Duration| self.bricks as f64 / d.as_secs_f64();
        let row = |what: String, d: Duration| {
            format!("| {what} | {:.1} | {:.0} | {:.2}× |\n", d.as_secs_f64() * 1e3, rate(d), self.cpu_all.as_secs_f64() / d.as_secs_f64())
        };
        let mut s = format!(
            "{} bricks of M = {} at level {} (noise cloud, {} octaves stored as f16), median of the rounds:\n\n| producer | ms | bricks/s | speed vs CPU, all threads |\n|---|---|---|---|\n",
            self.bricks,
            self.m,
            self.level,
            NoiseCloud::default().octaves
        );
        s += &row(format!("GPU, one dispatch into the atlas [{}]", self.adapter), self.gpu);
        s += &row(format!("CPU, {} threads", self.threads), self.cpu_all);
        s += &row("CPU, 1 thread".into(), self.cpu_one);
        s
    }
}

/// Non-empty nodes at `level` whose centre lies within 1.5 node sizes of the ball's surface.
fn surface_nodes(cloud: &NoiseCloud, level: u32, bricks: usize) -> Vec<NodeKey> {
    let cells = cells_per_axis(cloud.n, level);
    let size = 1.0 / cells as f64;
    let mut brick = vec![[0.0; 4]; cloud.info().brick_len()];
    let mut all = Vec::new();
    for z in 0..cells {
        for y in 0..cells {
            for x in 0..cells {
                let c = [x, y, z].map(|v| (v as f64 + 0.5) * size);
                let d = (0..3).map(|a| (c[a] - cloud.centre[a]).powi(2)).sum::<f64>().sqrt();
                let key = NodeKey { level, coord: [x, y, z] };
                if (d - cloud.radius).abs() < 1.5 * size && cloud.produce(key, &mut brick).content == NodeContent::Brick {
                    all.push(key);
                }
            }
        }
    }
    (0..bricks.min(all.len())).map(|i| all[i * all.len() / bricks.min(all.len())]).collect()
}

fn cpu_time(cloud: &NoiseCloud, keys: &[NodeKey], threads: usize) -> Duration {
    let t = Instant::now();
    std::thread::scope(|s| {
        for th in 0..threads {
            s.spawn(move || {
                let mut brick = vec![[0.0; 4]; cloud.info().brick_len()];
                for key in keys.iter().skip(th).step_by(threads) {
                    std::hint::black_box(cloud.produce(*key, &mut brick));
                }
            });
        }
    });
    t.elapsed()
}

fn median(mut d: Vec<Duration>) -> Duration {
    d.sort();
    d[d.len() / 2]
}

/// Measures `bricks` bricks of a default noise cloud with brick size `m` at `level`.
pub fn measure(bricks: usize, m: u32, level: u32, rounds: usize) -> Result<ProducerSpeed, String> {
    let cloud = NoiseCloud { m, max_level: level.max(NoiseCloud::default().max_level), ..NoiseCloud::default() };
    let keys = surface_nodes(&cloud, level, bricks);
    if keys.is_empty() {
        return Err(format!("no brick near the surface at level {level}"));
    }
    let batch = NoiseBatch::new(&cloud, level, &keys)
        .ok_or_else(|| format!("M = {m}, level {level}: the GPU producer cannot reproduce this lattice (needs M·2^L a power of two)"))?;
    let gpu = GpuProducer::new().map_err(|e| e.to_string())?;
    let prepared = gpu.prepare_atlas(&batch).map_err(|e| e.to_string())?;
    gpu.dispatch(&gpu.atlas_pipeline, &prepared).map_err(|e| e.to_string())?;
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    let (mut g, mut a, mut o) = (Vec::new(), Vec::new(), Vec::new());
    for _ in 0..rounds.max(1) {
        g.push(gpu.dispatch(&gpu.atlas_pipeline, &prepared).map_err(|e| e.to_string())?);
        a.push(cpu_time(&cloud, &keys, threads));
        o.push(cpu_time(&cloud, &keys, 1));
    }
    Ok(ProducerSpeed { adapter: gpu.adapter_name(), bricks: keys.len(), m, level, threads, gpu: median(g), cpu_all: median(a), cpu_one: median(o) })
}

/// `gigavoxels bench-producers`: [`measure`]'s table on stdout, and into `out` if given.
pub fn run(bricks: usize, m: u32, level: u32, rounds: usize, out: Option<&std::path::Path>) -> Result<(), String> {
    super::print_table(&measure(bricks, m, level, rounds)?.markdown(), out)
}
