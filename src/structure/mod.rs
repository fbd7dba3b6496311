//! WHAT the data is: the paper's N^3-tree of M^3 bricks (GigaVoxels §4).
//!
//! A volume occupies the local unit cube `[0,1]^3`. Level `L` of the tree cuts it into
//! `N^L` cells per axis; a node is named by its level and integer cell coordinates
//! ([`NodeKey`]), never by a float position, so addressing stays exact at any depth.
//!
//! ```text
//!  node pool (storage buffer of vec2<u32>)        brick pool (3D atlas of slots)
//!  ┌────────── tile 0 ──────────┐                 ┌──────┬──────┬──────┐
//!  │ root │ (unused N^3-1)      │                 │slot 0│slot 1│slot 2│ each slot holds
//!  ├────────── tile 1 ──────────┤                 ├──────┼──────┼──────┤ (M+2)^3 voxels:
//!  │ c000 │ c100 │ … │ c(N-1)^3 │ ◀─ one child    │slot 3│  …   │      │ M^3 interior + a
//!  ├────────── tile 2 ──────────┤    pointer      └──────┴──────┴──────┘ 1-voxel apron
//!  │  …                         │    reaches all
//!  └────────────────────────────┘    N^3 children
//! ```
//!
//! * [`node`]: the 64-bit node of paper Fig. 5 and its bit layout.
//! * [`addressing`]: child offsets, digits of integer coordinates, voxel lattice of a level.
//! * [`node_pool`]: tiles of `N^3` sibling nodes.
//! * [`brick_pool`]: slots of `(M + 2·APRON)^3` voxels, their atlas placement, trilinear sampling.
//! * [`blur`]: which empty children their parent's brick blurs into (the mip blend over them).
//! * [`voxel`]: what a voxel holds (extinction-weighted colour, or a scalar for a transfer function).
//! * [`f16`]: the atlas's binary16 rounding, shared by the GPU packer and the CPU twin.
//! * [`content`]: what a volume is ([`VolumeInfo`]) and what a node holds ([`NodeContent`]).
//! * [`tree`]: the CPU mirror of one volume's tree (paper §3); `crate::production::build`
//!   builds one from a producer.

pub mod addressing;
pub mod blur;
pub mod brick_pool;
pub mod content;
pub mod f16;
pub mod node;
pub mod node_pool;
pub mod tree;
pub mod voxel;

pub use addressing::NodeKey;
pub use brick_pool::{APRON, BrickPool};
pub use content::{NodeContent, Produced, VolumeInfo};
pub use node::GpuNode;
pub use node_pool::NodePool;
pub use tree::{RefinePolicy, TreeError, TreeLimits, UpToLevel, VolumeTree};
pub use voxel::{Voxel, VoxelKind};
