//! What a volume is and what a producer says about one of its nodes: the description
//! ([`VolumeInfo`]: N, M, depth, voxel kind) every tree carries, and a node's content
//! (empty, constant, or a brick; terminal or not, paper §4). The producers that fill them
//! live in `crate::production`.

use super::addressing::cells_per_axis;
use super::{APRON, Voxel, VoxelKind};

/// What a producer says about one node.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum NodeContent {
    /// Nothing here, at any depth below.
    Empty,
    /// The whole subtree is this one value (stored as an RGBA8 constant, integrated in
    /// closed form).
    Constant(Voxel),
    /// Detail: the brick buffer was filled.
    Brick,
}

/// A producer's answer for one node.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Produced {
    pub content: NodeContent,
    /// No finer data exists below this node (always true for empty and constant nodes).
    pub terminal: bool,
}

/// Fixed properties of a producer's volume.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct VolumeInfo {
    /// Tree arity per axis (2 = octree, 3 = 27-tree).
    pub n: u32,
    /// Interior voxels per brick axis.
    pub m: u32,
    /// Deepest level the producer has data for (nodes there are terminal).
    pub max_level: u32,
    pub kind: VoxelKind,
    /// Extinction that maps to 255 in an RGBA8 constant (materials).
    pub sigma_scale: f32,
    /// Materials: σ is per unit of the node's size, not of local length, so every level of
    /// detail looks alike however deep the camera goes (the Menger deep zoom: a 2^-40 cube
    /// is as opaque as the whole sponge). The traversal multiplies a level-L sample by N^L.
    pub scale_free: bool,
    /// Materials: every level holds unresolved steps band-limited to a one-voxel ramp (the
    /// shapes' `σ·clamp(0.5 − sd/voxel)`, the Menger sponge's filtered solid voxels), not a
    /// resolved field (noise, scans): a coarse level's gradient there is the filter's, and
    /// shading lights only the share the finest voxel would ([`crate::reference::shading`]).
    pub surface_steps: bool,
    /// Materials: the finest level is a binary medium, every voxel solid (`σ = sigma_scale`)
    /// or empty (the Menger sponge's cubes). The field's steps are then sharper than a finest
    /// voxel: the oracle takes its shading gradient of the field box-filtered over one
    /// (`reference::oracle`). And a coarser level's `σ/sigma_scale` is the solid's fill of its
    /// voxel, whose faces the level cannot resolve: shading lights them as the lattice's faces
    /// ([`crate::reference::shading`], unresolved faces).
    pub binary: bool,
}

impl VolumeInfo {
    /// Stored voxels per brick axis, `M + 2·APRON`.
    pub fn brick_side(&self) -> u32 {
        self.m + 2 * APRON
    }
    pub fn brick_len(&self) -> usize {
        (self.brick_side() as usize).pow(3)
    }
    /// Voxels per axis of the lattice at `level`, `M·N^L` (saturating).
    pub fn voxels_per_axis(&self, level: u32) -> u64 {
        cells_per_axis(self.n, level).saturating_mul(self.m as u64)
    }
}
