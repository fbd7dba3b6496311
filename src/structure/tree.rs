//! The CPU mirror of one volume's tree (paper §3: "the structure is mirrored on the CPU").
//!
//! A tree is its two pools (nodes in tiles of `N^3`, bricks in slots), the key of every
//! node, and the slots of shared bricks. `VolumeTree::build` (in `crate::production::build`,
//! which knows producers) fills one top-down for a preload; the streaming cache fills one
//! incrementally ([`VolumeTree::with_fixed_pools`]). [`RefinePolicy`] decides where a
//! build refines.

use std::collections::HashMap;

use super::addressing::NodeKey;
use super::brick_pool::BrickPool;
use super::content::VolumeInfo;
use super::node::MAX_POINTER;
use super::node_pool::NodePool;

/// Decides which brick nodes get children while building.
pub trait RefinePolicy: Sync {
    fn refine(&self, key: NodeKey) -> bool;
}

/// Refine every node down to a fixed level.
pub struct UpToLevel(pub u32);

impl RefinePolicy for UpToLevel {
    fn refine(&self, key: NodeKey) -> bool {
        key.level < self.0
    }
}

impl<F: Fn(NodeKey) -> bool + Sync> RefinePolicy for F {
    fn refine(&self, key: NodeKey) -> bool {
        self(key)
    }
}

/// Why a tree could not be built.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum TreeError {
    #[error("node pool full: the view needs more than {capacity} tiles of nodes (raise the node capacity or the LOD bias)")]
    NodePoolFull { capacity: u32 },
    #[error("brick pool full: the view needs more than {capacity} bricks (raise the brick capacity or the LOD bias)")]
    BrickPoolFull { capacity: u32 },
    #[error("invalid volume: {0}")]
    InvalidVolume(String),
}

/// Pool capacities of one volume (its working set). GPU cost: 8 B per node, i.e.
/// `node_tiles · N^3 · 8` B, and `(M+2)^3 · 8` B per brick slot (Rgba16Float).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TreeLimits {
    /// Node tiles per volume. Default 65536 (4 MiB of octree nodes).
    pub node_tiles: u32,
    /// Brick slots per volume. Default 16384 (128 MiB of 16^3 bricks).
    pub brick_slots: u32,
}

impl Default for TreeLimits {
    fn default() -> Self {
        TreeLimits { node_tiles: 1 << 16, brick_slots: 1 << 14 }
    }
}

/// One volume's node pool, brick pool, and the key of every node.
#[derive(Clone, Debug)]
pub struct VolumeTree {
    pub info: VolumeInfo,
    pub nodes: NodePool,
    pub bricks: BrickPool,
    /// Key of every node index (entries of unused tile slots are meaningless).
    pub keys: Vec<NodeKey>,
    /// Slot of each shared brick (paper §7 instancing), by the producer's instance id.
    pub(crate) instances: HashMap<u64, u32>,
}

impl VolumeTree {
    /// Checks a producer's description against the encoding's limits (fault F7).
    pub fn validate(info: &VolumeInfo) -> Result<(), TreeError> {
        if !(2..=8).contains(&info.n) {
            return Err(TreeError::InvalidVolume(format!("N = {} (supported: 2..=8)", info.n)));
        }
        // One brick of (M+2)^3 must fit a 3D texture (512 also holds the dense baseline).
        if !(1..=512).contains(&info.m) {
            return Err(TreeError::InvalidVolume(format!("M = {} (supported: 1..=512)", info.m)));
        }
        let deepest = super::addressing::max_level_for(info.n, info.m);
        if info.max_level > deepest {
            return Err(TreeError::InvalidVolume(format!(
                "max level {} is deeper than the {} levels a u64 voxel coordinate holds for N = {}, M = {}",
                info.max_level, deepest, info.n, info.m
            )));
        }
        Ok(())
    }

    /// An empty tree with fixed pools of `limits` capacity (every tile slot present, no
    /// bricks): the resident mirror the streaming cache fills (`crate::cache`).
    pub fn with_fixed_pools(info: VolumeInfo, limits: TreeLimits) -> Result<Self, TreeError> {
        Self::validate(&info)?;
        let nodes = NodePool::with_all_tiles(info.n, limits.node_tiles.min(MAX_POINTER));
        let len = nodes.nodes().len();
        Ok(VolumeTree {
            info,
            nodes,
            bricks: BrickPool::new(info.m, limits.brick_slots.min(MAX_POINTER - 1)),
            keys: vec![NodeKey::ROOT; len],
            instances: HashMap::new(),
        })
    }

    /// Number of nodes reachable from the root (the root included).
    pub fn node_count(&self) -> usize {
        1 + (self.nodes.tiles() as usize - 1) * self.nodes.tile_len() as usize
    }

    /// Deepest level present in the tree.
    pub fn depth(&self) -> u32 {
        self.keys.iter().map(|k| k.level).max().unwrap_or(0)
    }
}
