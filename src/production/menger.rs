//! The Menger sponge with N = 3 and one instanced brick per level (paper §7 Example 2).
//!
//! A cell at level `L` is in the sponge iff at no level `1..=L` two or more of its three
//! base-3 digits equal 1 (those are the 7 sub-cubes removed from each cube). The sponge is
//! self-similar: every non-empty node holds the same pattern, so the bricks of a level are
//! one brick of `M = 3^k` voxels per axis (the paper used 81^3, k = 4) up to their aprons —
//! [`BrickProducer::brick_instance`] returns the same id for the nodes of a level whose
//! removed neighbours are the same, and the pool stores it once.
//!
//! **The finest level resolves the sponge's smallest cubes.** The sponge is finite: its
//! smallest cubes are the cells of level `D = max_level + k − s`, each `cube_voxels = 3^s`
//! finest voxels per axis (default 3). With `s = 0` (the classic rendering) a smallest cube
//! is one voxel, and trilinear reconstruction turns it into a one-voxel blob. At 96² the
//! CPU twin's area FLIP on the `menger` scene went 0.146 → 0.059 at the overview and
//! 0.289 → 0.161 inside with `s = 1` (`results/menger-investigation.md` §1). A brick of
//! level `L` then holds `min(k, D − L)` levels of the pattern, each cell of the last one
//! `3^(k − min(k, D − L))` voxels wide ([`Menger::pattern_levels`]).
//!
//! **Coarse levels are the box filter of the finest** (paper §4–5.2: a level is the mip of
//! the one below). A level-`L` brick voxel (a cell of level `L + k`) is either outside the
//! sponge at its own resolution (empty) or in it, and then, by self-similarity, exactly
//! `(20/27)^max(0, D − L − k)` of its finest cells are solid: its filtered extinction is `σ`
//! times that fraction ([`Menger::fill`]). So every level's brick is the same pattern with
//! one density, and instancing survives (but see the apron below). Truncating instead (every in-sponge voxel at full
//! `σ`) made the far sponge too opaque: at level 0 of a depth-3 tree it carries 2.5× the mass
//! of the finest data.
//! The scale-free sponge of the deep zoom has no finest field to filter (its `σ` is per node
//! size, the same at every level by definition): it keeps one truncated brick.
//!
//! **The apron is the true neighbour's** ([`Menger::apron_mask`]). The pattern is mirror
//! symmetric on every axis (a base-3 digit `d ↦ 2 − d` keeps its 1s), so where a neighbour
//! node is in the sponge its voxels next to the shared face equal the brick's own edge
//! voxels: clamp-to-edge is exact there. Where the neighbour is a removed cube (inside the
//! volume, outside the sponge) the apron is zero, so the face gets its trilinear ramp and a
//! gradient, as the finest voxels have it. Clamping there too (before) left such faces solid
//! up to the node boundary, half a voxel too far out and unlit: the `default` scene's sponge,
//! turned 25°, met them at its deep zoom (results/menger-investigation.md §3). Past the
//! volume's box the apron is the clamped field's, as the oracle clamps it. So a brick is the
//! level's pattern plus a mask of removed neighbours, one instance per (level, mask): the
//! distinct masks of levels 0–4 number 1, 20, 192, 312 and 312, of 1, 20, 400, 8000 and
//! 160 000 nodes (counted by enumeration; levels 3 and 4 both have 312).

use serde::{Deserialize, Serialize};

use super::{BrickProducer, NodeContent, Produced, VolumeInfo};
use crate::structure::addressing::pow_u64;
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
    /// Voxels per axis of the sponge's smallest cube at the finest level: 1, 3, 9, … up to
    /// `M` (a power of 3). Default 3.
    pub cube_voxels: u32,
    /// Colour. Default (0.85, 0.8, 0.7).
    pub colour: [f32; 3],
    /// `sigma` per unit of a node's size instead of local length: every level looks alike
    /// ([`VolumeInfo::scale_free`]), for the deep zoom. Default false.
    pub scale_free: bool,
}

impl Default for Menger {
    fn default() -> Self {
        Menger { brick_levels: 3, max_level: 6, sigma: 600.0, cube_voxels: 3, colour: [0.85, 0.8, 0.7], scale_free: false }
    }
}

/// True when cell `c` of level `level` (N = 3) survives every removal step.
pub fn in_sponge(c: [u64; 3], level: u32) -> bool {
    survives(c, None, level)
}

/// [`in_sponge`], base-3 digits from the least significant up (the WGSL kernel's order). With
/// `known`, a cell of the same level in the sponge: once `c` and `known` agree above some
/// digit, the rest are `known`'s and survive. A neighbour differs from its node only up to
/// its carry, so [`Menger::apron_mask`] reads a digit or two of each of its 26 instead of
/// all `level` (it runs in `brick_instance`, which the cache asks for every child of every
/// pending tile each frame: 7.5 µs a node at level 33 with every digit read, 0.5 µs so, at
/// any level).
fn survives(mut c: [u64; 3], mut known: Option<[u64; 3]>, level: u32) -> bool {
    for _ in 0..level {
        if known == Some(c) {
            return true;
        }
        if c.iter().filter(|&&x| x % 3 == 1).count() >= 2 {
            return false;
        }
        c = c.map(|x| x / 3);
        known = known.map(|k| k.map(|x| x / 3));
    }
    true
}

impl Menger {
    /// Finite, non-negative material (testing.md H13); `cube_voxels` a power of 3 within `M`.
    pub fn validate(&self) -> Result<(), String> {
        let c = self.cube_voxels;
        if c == 0 || 3u32.pow(c.ilog(3)) != c || c.ilog(3) > self.brick_levels {
            return Err(format!("menger: cube_voxels {c} must be a power of 3 from 1 to the brick size {}", self.m()));
        }
        super::check_material(self.sigma, self.colour)
    }

    /// `log3(cube_voxels)`: levels of the finest brick below the sponge's smallest cubes (0
    /// when scale-free: that sponge has no smallest cube).
    pub fn sub_levels(&self) -> u32 {
        if self.scale_free || self.cube_voxels == 0 { 0 } else { self.cube_voxels.ilog(3).min(self.brick_levels) }
    }

    /// Depth of the sponge: its smallest cubes are cells of this level, `max_level + brick_levels − sub_levels`.
    pub fn depth(&self) -> u32 {
        self.max_level + self.brick_levels - self.sub_levels()
    }

    /// Levels of the pattern a level-`level` brick holds: `brick_levels`, less where the
    /// sponge ends inside the brick (within `sub_levels` of the finest level).
    pub fn pattern_levels(&self, level: u32) -> u32 {
        self.depth().saturating_sub(level).min(self.brick_levels)
    }

    /// Voxels per axis of a cell of the last pattern level of a level-`level` brick:
    /// `3^(brick_levels − pattern_levels(level))` (1 above the sponge's last `sub_levels`).
    pub fn pattern_cell(&self, level: u32) -> u32 {
        3u32.pow(self.brick_levels - self.pattern_levels(level))
    }

    /// Brick size, `3^brick_levels`.
    pub fn m(&self) -> u32 {
        3u32.pow(self.brick_levels)
    }

    /// The fraction of a level-`level` voxel's finest cells that are solid when the voxel is
    /// in the sponge at its own resolution: `(20/27)^max(0, depth − level − brick_levels)`;
    /// 1 when scale-free.
    pub fn fill(&self, level: u32) -> f64 {
        if self.scale_free { 1.0 } else { (20.0f64 / 27.0).powi(self.depth().saturating_sub(level + self.brick_levels) as i32) }
    }

    /// A solid voxel of the level-`level` brick: `material(colour, σ · fill(level))`.
    pub fn solid(&self, level: u32) -> Voxel {
        material(self.colour, (self.sigma as f64 * self.fill(level)) as f32)
    }

    /// The node's removed neighbours: bit [`neighbour_bit`]`(o)` is set where the cell
    /// `key.coord + o` of `key`'s level, `o ∈ {−1, 0, 1}³`, clamped to the volume (as the
    /// oracle clamps its field), lies outside the sponge. Its apron voxels are zero in the
    /// node's brick. `key` is a node in the sponge (for another the mask means nothing).
    pub fn apron_mask(&self, key: NodeKey) -> u32 {
        let last = pow_u64(3, key.level) - 1;
        let mut mask = 0;
        // Bit b is the offset whose `neighbour_bit` is b; 13 is the node itself.
        for b in (0..27).filter(|&b| b != 13) {
            let o = [b % 3, b / 3 % 3, b / 9].map(|d| d as i64 - 1);
            let c = [0, 1, 2].map(|a| key.coord[a].saturating_add_signed(o[a]).min(last));
            if !survives(c, Some(key.coord), key.level) {
                mask |= 1 << b;
            }
        }
        mask
    }

    /// The brick of level `level` (of every level when scale-free) with apron mask `mask`
    /// ([`Menger::apron_mask`]): the pattern's voxel at the clamped index, zero in the
    /// apron towards a removed neighbour.
    pub fn brick(&self, level: u32, mask: u32, brick: &mut [Voxel]) {
        let m = self.m() as i64;
        let side = m + 2 * APRON as i64;
        let solid = self.solid(level);
        let offset = |c: i64| {
            if c < APRON as i64 {
                -1
            } else if c >= APRON as i64 + m {
                1
            } else {
                0
            }
        };
        let (levels, cell) = (self.pattern_levels(level), self.pattern_cell(level) as u64);
        let mut i = 0;
        for z in 0..side {
            for y in 0..side {
                for x in 0..side {
                    let removed = mask >> neighbour_bit([x, y, z].map(offset)) & 1 != 0;
                    let v = [x, y, z].map(|c| (c - APRON as i64).clamp(0, m - 1) as u64);
                    brick[i] = if !removed && in_sponge(v.map(|c| c / cell), levels) { solid } else { [0.0; 4] };
                    i += 1;
                }
            }
        }
    }
}

/// The bit of neighbour offset `o ∈ {−1, 0, 1}³` in an apron mask: `(o.x + 1) + 3·(o.y + 1)
/// + 9·(o.z + 1)`; bit 13, the node itself, is never set. `shaders/produce_menger.wgsl`'s
/// `menger_voxel` computes the same index.
pub fn neighbour_bit(o: [i64; 3]) -> u32 {
    let [x, y, z] = o.map(|c| (c + 1) as u32);
    x + 3 * y + 9 * z
}

impl BrickProducer for Menger {
    fn info(&self) -> VolumeInfo {
        VolumeInfo {
            n: 3,
            m: self.m(),
            max_level: self.max_level,
            kind: VoxelKind::Material,
            sigma_scale: self.sigma,
            scale_free: self.scale_free,
            surface_steps: true,
            binary: true,
        }
    }

    fn produce(&self, key: NodeKey, brick: &mut [Voxel]) -> Produced {
        if !in_sponge(key.coord, key.level) {
            return Produced { content: NodeContent::Empty, terminal: true };
        }
        self.brick(key.level, self.apron_mask(key), brick);
        Produced { content: NodeContent::Brick, terminal: key.level >= self.max_level }
    }

    /// One instance per level and apron mask (per mask alone when scale-free).
    fn brick_instance(&self, key: NodeKey) -> Option<u64> {
        let level = if self.scale_free { 0 } else { key.level as u64 };
        Some(level | (self.apron_mask(key) as u64) << 32)
    }

    fn sample_f64(&self, p: [f64; 3]) -> [f64; 4] {
        let level = self.depth();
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
        format!("menger sponge (n=3, m={}, depth {}, cubes of {} voxels)", self.m(), self.max_level, self.cube_voxels)
    }
}
