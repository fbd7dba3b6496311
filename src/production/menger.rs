//! The Menger sponge with N = 3 and one instanced brick (paper §7 Example 2).
//!
//! A cell at level `L` is in the sponge iff at no level `1..=L` two or more of its three
//! base-3 digits equal 1 (those are the 7 sub-cubes removed from each cube). The sponge is
//! self-similar: every non-empty node holds the same pattern, so all bricks are one shared
//! brick of `M = 3^k` voxels per axis (the paper used 81^3, k = 4) — [`BrickProducer::brick_instance`]
//! returns the same id for every node and the pool stores it once.
//!
//! A brick voxel is solid iff its `k` further digits keep it in the sponge: each level of
//! detail is the sponge truncated at its voxel resolution (the classic rendering of the
//! fractal; the mass-conserving box filter of a measure-zero set would fade to nothing).
//! The shared brick's apron is clamp-to-edge: where the neighbour node exists its face
//! layer is the same Sierpinski carpet, so the apron equals the neighbour's voxels exactly;
//! where the neighbour is a removed cube the sponge ends with a crisp face.

use serde::{Deserialize, Serialize};

use super::{BrickProducer, NodeContent, Produced, VolumeInfo};
use crate::structure::addressing::{digit, pow_u64};
use crate::structure::voxel::material;
use crate::structure::{APRON, NodeKey, Voxel, VoxelKind};

/// The Menger sponge producer.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Menger {
    /// Levels of the pattern inside one brick: `M = 3^brick_levels`. Default 3 (M = 27).
    pub brick_levels: u32,
    /// Deepest tree level. Default 6.
    pub max_level: u32,
    /// Extinction of solid voxels per unit length. Default 600.
    pub sigma: f32,
    /// Colour. Default (0.85, 0.8, 0.7).
    pub colour: [f32; 3],
    /// `sigma` per unit of a node's size instead of local length: every level looks alike
    /// ([`VolumeInfo::scale_free`]), for the deep zoom. Default false.
    pub scale_free: bool,
}

impl Default for Menger {
    fn default() -> Self {
        Menger { brick_levels: 3, max_level: 6, sigma: 600.0, colour: [0.85, 0.8, 0.7], scale_free: false }
    }
}

/// True when cell `c` of level `level` (N = 3) survives every removal step.
pub fn in_sponge(c: [u64; 3], level: u32) -> bool {
    (1..=level).all(|l| c.iter().filter(|&&x| digit(3, x, level, l) == 1).count() < 2)
}

impl Menger {
    /// Finite, non-negative material (testing.md H13).
    pub fn validate(&self) -> Result<(), String> {
        super::check_material(self.sigma, self.colour)
    }

    /// Brick size, `3^brick_levels`.
    pub fn m(&self) -> u32 {
        3u32.pow(self.brick_levels)
    }

    /// The one shared brick.
    pub fn shared_brick(&self, brick: &mut [Voxel]) {
        let m = self.m() as i64;
        let side = m + 2 * APRON as i64;
        let solid = material(self.colour, self.sigma);
        let mut i = 0;
        for z in 0..side {
            for y in 0..side {
                for x in 0..side {
                    let v = [x, y, z].map(|c| (c - APRON as i64).clamp(0, m - 1) as u64);
                    brick[i] = if in_sponge(v, self.brick_levels) { solid } else { [0.0; 4] };
                    i += 1;
                }
            }
        }
    }
}

impl BrickProducer for Menger {
    fn info(&self) -> VolumeInfo {
        VolumeInfo { n: 3, m: self.m(), max_level: self.max_level, kind: VoxelKind::Material, sigma_scale: self.sigma, scale_free: self.scale_free }
    }

    fn produce(&self, key: NodeKey, brick: &mut [Voxel]) -> Produced {
        if !in_sponge(key.coord, key.level) {
            return Produced { content: NodeContent::Empty, terminal: true };
        }
        self.shared_brick(brick);
        Produced { content: NodeContent::Brick, terminal: key.level >= self.max_level }
    }

    fn brick_instance(&self, _key: NodeKey) -> Option<u64> {
        Some(0)
    }

    fn sample_f64(&self, p: [f64; 3]) -> [f64; 4] {
        let level = self.max_level + self.brick_levels;
        let r = pow_u64(3, level);
        let c = p.map(|x| ((x * r as f64).floor().max(0.0) as u64).min(r - 1));
        if in_sponge(c, level) {
            let s = self.sigma as f64;
            [self.colour[0] as f64 * s, self.colour[1] as f64 * s, self.colour[2] as f64 * s, s]
        } else {
            [0.0; 4]
        }
    }

    fn name(&self) -> String {
        format!("menger sponge (n=3, m={}, depth {})", self.m(), self.max_level)
    }
}
