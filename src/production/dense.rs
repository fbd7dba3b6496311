//! The dense baseline of `gigavoxels bench` (issue 6): what a user does without this engine
//! (the naive approach of paper §3, and of Bevy's `FogVolume`) — the whole volume resampled
//! at one resolution into one 3D texture and ray-marched with a fixed step: no tree, no LOD,
//! no mip levels, no empty-space skipping, no constant nodes.
//!
//! It is a producer whose root is one terminal brick of `R = M·N^L` voxels per axis: the
//! wrapped producer's level-`L` lattice, assembled from that producer's own bricks (so the
//! voxels are the ones the tree would show at level `L`). The same pass then marches that one
//! brick at `step · max(footprint, 1/R)`, so the comparison measures the data structure, not
//! a different shader.

use std::sync::Arc;

use super::{BrickProducer, NodeContent, Produced, VolumeInfo, fill_brick};
use crate::structure::addressing::{NodeKey, cells_per_axis};
use crate::structure::{APRON, Voxel};

/// Largest dense side accepted (one brick of the pool's 3D texture).
pub const MAX_DENSE_SIDE: u64 = 512;

/// Why a dense resampling cannot be built.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum DenseError {
    #[error("dense level {level} is deeper than the producer's deepest level {max_level}")]
    TooDeep { level: u32, max_level: u32 },
    #[error("dense level {level} gives {side}^3 voxels; at most {MAX_DENSE_SIDE}^3 fit one 3D texture brick")]
    TooLarge { level: u32, side: u64 },
}

/// A producer's level-`L` lattice as one dense brick.
pub struct Dense {
    inner: Arc<dyn BrickProducer>,
    level: u32,
    side: u32,
    /// `side^3` voxels, x fastest.
    lattice: Vec<Voxel>,
}

impl Dense {
    /// Resamples `inner` at `level` (all of its level-`level` nodes produced once, on every core).
    pub fn new(inner: Arc<dyn BrickProducer>, level: u32) -> Result<Self, DenseError> {
        let info = inner.info();
        if level > info.max_level {
            return Err(DenseError::TooDeep { level, max_level: info.max_level });
        }
        let side = info.voxels_per_axis(level);
        if side > MAX_DENSE_SIDE {
            return Err(DenseError::TooLarge { level, side });
        }
        let (r, m) = (side as usize, info.m as usize);
        let cells = cells_per_axis(info.n, level);
        let mut lattice = vec![[0.0f32; 4]; r * r * r];
        // One slab of `m` z-rows per node layer; layers are shared out over the threads.
        let mut slabs: Vec<(u64, &mut [Voxel])> = lattice.chunks_mut(r * r * m).enumerate().map(|(z, s)| (z as u64, s)).collect();
        let threads = std::thread::available_parallelism().map_or(1, |t| t.get()).min(slabs.len().max(1));
        let per = slabs.len().div_ceil(threads);
        std::thread::scope(|scope| {
            while !slabs.is_empty() {
                let group: Vec<_> = slabs.drain(..per.min(slabs.len())).collect();
                let inner = inner.as_ref();
                scope.spawn(move || {
                    let bs = info.brick_side() as usize;
                    let mut brick = vec![[0.0f32; 4]; info.brick_len()];
                    for (cz, slab) in group {
                        for cy in 0..cells {
                            for cx in 0..cells {
                                let key = NodeKey { level, coord: [cx, cy, cz] };
                                let produced = inner.produce(key, &mut brick);
                                let value = |x: usize, y: usize, z: usize| match produced.content {
                                    NodeContent::Empty => [0.0; 4],
                                    NodeContent::Constant(v) => v,
                                    NodeContent::Brick => {
                                        let a = APRON as usize;
                                        brick[(x + a) + bs * ((y + a) + bs * (z + a))]
                                    }
                                };
                                for z in 0..m {
                                    for y in 0..m {
                                        let row = (cy as usize * m + y) * r + (z * r * r);
                                        for x in 0..m {
                                            slab[row + cx as usize * m + x] = value(x, y, z);
                                        }
                                    }
                                }
                            }
                        }
                    }
                });
            }
        });
        Ok(Dense { inner, level, side: side as u32, lattice })
    }

    /// Voxels per axis.
    pub fn side(&self) -> u32 {
        self.side
    }

    /// The wrapped producer's level this lattice samples.
    pub fn level(&self) -> u32 {
        self.level
    }
}

impl BrickProducer for Dense {
    fn info(&self) -> VolumeInfo {
        let inner = self.inner.info();
        VolumeInfo {
            n: 2,
            m: self.side,
            max_level: 0,
            kind: inner.kind,
            sigma_scale: inner.sigma_scale,
            scale_free: inner.scale_free,
            surface_steps: inner.surface_steps,
            binary: inner.binary,
        }
    }

    fn produce(&self, key: NodeKey, brick: &mut [Voxel]) -> Produced {
        if key != NodeKey::ROOT {
            return Produced { content: NodeContent::Empty, terminal: true };
        }
        let info = self.info();
        let r = self.side as usize;
        fill_brick(&info, key, brick, |g| self.lattice[g[0] as usize + r * (g[1] as usize + r * g[2] as usize)]);
        Produced { content: NodeContent::Brick, terminal: true }
    }

    fn sample_f64(&self, p: [f64; 3]) -> [f64; 4] {
        self.inner.sample_f64(p)
    }

    fn name(&self) -> String {
        format!("dense {}^3 (level {}) of {}", self.side, self.level, self.inner.name())
    }
}
