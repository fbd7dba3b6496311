//! WHO fills bricks: the [`BrickProducer`] trait and the producers (paper §3, §7).
//!
//! A producer answers, for a node named by its level and integer coordinates, whether the
//! node is empty, constant, or needs a brick of `M^3` voxels (filled with its apron), and
//! whether finer detail exists below it (the terminal bit). A node's brick is the filtered
//! version of its subtree — the mip level of paper §5.2: explicit data is box-downsampled,
//! procedural data is evaluated band-limited at the voxel's scale.
//!
//! Producers are deterministic functions of `(level, integer voxel coordinates)` and are
//! `Send + Sync`, so bricks can be produced on any thread in any order and a brick's apron
//! equals its neighbours' interior voxels bitwise.

pub mod dense;
pub mod detail;
pub mod explicit;
pub mod gpu_hypertexture;
pub mod gpu_menger;
pub mod gpu_noise;
pub mod hypertexture;
pub mod menger;
pub mod mesh_sdf;
pub mod noise;
pub mod perlin;
pub mod shapes;
pub mod vdb;
pub mod volume_file;

pub mod build;

// The volume description and a producer's answers are data of the tree (`structure`),
// re-exported here next to the trait that produces them.
use crate::structure::addressing::NodeKey;
pub use crate::structure::content::{NodeContent, Produced, VolumeInfo};
use crate::structure::{APRON, Voxel};

/// Checks a producer's material parameters (testing.md H13): an extinction and a colour that
/// are finite and ≥ 0, so no NaN or infinity reaches a brick.
pub fn check_material(sigma: f32, colour: [f32; 3]) -> Result<(), String> {
    if !(sigma.is_finite() && sigma >= 0.0) {
        return Err(format!("sigma = {sigma} must be finite and >= 0"));
    }
    if let Some((i, c)) = colour.iter().enumerate().find(|(_, c)| !(c.is_finite() && **c >= 0.0)) {
        return Err(format!("colour[{i}] = {c} must be finite and >= 0"));
    }
    Ok(())
}

/// Fills volumes' bricks on demand. Deterministic and thread-safe.
pub trait BrickProducer: Send + Sync {
    fn info(&self) -> VolumeInfo;

    /// Classifies `key`; for [`NodeContent::Brick`] fills `brick` (`info().brick_len()`
    /// voxels, x fastest, apron included).
    fn produce(&self, key: NodeKey, brick: &mut [Voxel]) -> Produced;

    /// [`BrickProducer::produce`] for producers whose reads can fail (a store's corrupt
    /// chunk, a failing disk): the error names what failed. The streaming stages call this
    /// one; a failed tile's parent keeps its coarser data, and the tile is tried again a
    /// few times before it is given up (`crate::cache::retry`).
    fn try_produce(&self, key: NodeKey, brick: &mut [Voxel]) -> Result<Produced, String> {
        Ok(self.produce(key, brick))
    }

    /// All `N^3` children of `parent` at once (child-index order, each brick
    /// `info().brick_len()` voxels; a non-brick child's voxels are ignored), for producers that make
    /// a tile cheaper than its bricks one by one (a store reads the region once). `None`:
    /// produce them one by one with [`BrickProducer::try_produce`]. Must equal that, bit for bit.
    fn try_produce_children(&self, _parent: NodeKey) -> Option<Result<Vec<(Produced, Vec<Voxel>)>, String>> {
        None
    }

    /// Nodes that answer the same `Some(id)` share one brick slot (the paper's instancing,
    /// §7 Example 2). Asked only for nodes whose content is a brick.
    fn brick_instance(&self, _key: NodeKey) -> Option<u64> {
        None
    }

    /// The ground-truth field at local position `p ∈ [0,1]^3` at the finest resolution,
    /// in f64, for the oracle. Same channel meaning as the bricks.
    fn sample_f64(&self, p: [f64; 3]) -> [f64; 4];

    /// Bytes read from storage since the producer was made (a store's chunks); 0 for
    /// producers that compute their data or hold it in memory.
    fn bytes_read(&self) -> u64 {
        0
    }

    /// A short human-readable name for stats and errors.
    fn name(&self) -> String;

    /// The producer's GPU twin, if it has one: the kernel that reproduces its bricks bit for
    /// bit at the levels [`GpuKernel::reproduces`] allows.
    fn gpu_kernel(&self) -> Option<GpuKernel> {
        None
    }
}

/// A producer the streaming stages can leave to a compute shader writing the brick atlas:
/// the main world classifies a node ([`GpuKernel::classify`], f64, as the CPU producer
/// does) and the render world runs the kernel for its brick.
#[derive(Clone, Debug)]
pub enum GpuKernel {
    /// `shaders/produce_noise.wgsl` ([`gpu_noise`]).
    Noise(noise::NoiseCloud),
    /// `shaders/produce_hypertexture.wgsl` ([`gpu_hypertexture`]; mesh grids are shared, not copied).
    Hypertexture(hypertexture::Hypertexture),
}

impl GpuKernel {
    /// The kernel reproduces the CPU producer's bricks at `level`.
    pub fn reproduces(&self, level: u32) -> bool {
        match self {
            GpuKernel::Noise(c) => gpu_noise::level_params(c, level, 1).is_some(),
            GpuKernel::Hypertexture(h) => gpu_hypertexture::level_params(h, level, 1).is_some(),
        }
    }

    /// What `produce(key)` answers, without the brick's voxels.
    pub fn classify(&self, key: NodeKey) -> Produced {
        match self {
            GpuKernel::Noise(c) => c.classify(key),
            GpuKernel::Hypertexture(h) => h.classify(key),
        }
    }
}

/// Fills `brick` by evaluating `f(global voxel index)` for every stored voxel of `key`
/// (apron included, so aprons equal the neighbours' interiors bitwise). Indices outside the
/// lattice are clamped to the border voxel (clamp-to-edge at the volume boundary).
pub fn fill_brick(info: &VolumeInfo, key: NodeKey, brick: &mut [Voxel], mut f: impl FnMut([u64; 3]) -> Voxel) {
    let side = info.brick_side() as i64;
    let last = info.voxels_per_axis(key.level).saturating_sub(1) as i128;
    let m = info.m as i128;
    let base: [i128; 3] = [0, 1, 2].map(|a| key.coord[a] as i128 * m - APRON as i128);
    let mut i = 0;
    for z in 0..side {
        for y in 0..side {
            for x in 0..side {
                let v = [x, y, z];
                let g: [u64; 3] = [0, 1, 2].map(|a| (base[a] + v[a] as i128).clamp(0, last) as u64);
                brick[i] = f(g);
                i += 1;
            }
        }
    }
}

/// Centre of global voxel `g` at `level`, in the unit cube (f64).
pub fn voxel_centre(info: &VolumeInfo, level: u32, g: [u64; 3]) -> [f64; 3] {
    let r = info.voxels_per_axis(level) as f64;
    g.map(|c| (c as f64 + 0.5) / r)
}
