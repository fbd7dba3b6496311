//! The CPU mirror of one volume's tree (paper §3: "the structure is mirrored on the CPU").
//!
//! [`VolumeTree::build`] produces the tree top-down, breadth first: the root, then the
//! children of every brick node that is not terminal and that the [`RefinePolicy`] wants
//! refined. Each level's nodes are produced in parallel on all cores; the result is
//! identical to a sequential build (producers are deterministic, slots are assigned in
//! breadth-first order). This is the "preload" working set of a view; the streaming cache
//! later builds the same structure incrementally from the rays' requests.

use std::collections::HashMap;

use super::addressing::{NodeKey, child_offset};
use super::brick_pool::BrickPool;
use super::node::{GpuNode, MAX_POINTER};
use super::node_pool::NodePool;
use super::voxel::{Voxel, encode_constant};
use crate::production::{BrickProducer, NodeContent, Produced, VolumeInfo};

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
    instances: HashMap<u64, u32>,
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

    /// Builds the tree of `producer`, refining where `policy` asks.
    pub fn build(producer: &dyn BrickProducer, policy: &dyn RefinePolicy, limits: TreeLimits) -> Result<Self, TreeError> {
        let info = producer.info();
        Self::validate(&info)?;
        let capacity_tiles = limits.node_tiles.min(MAX_POINTER);
        let mut tree = VolumeTree {
            info,
            nodes: NodePool::new(info.n, capacity_tiles),
            bricks: BrickPool::new(info.m, limits.brick_slots.min(MAX_POINTER - 1)),
            keys: vec![NodeKey::ROOT; (info.n * info.n * info.n) as usize],
            instances: HashMap::new(),
        };
        let mut level_nodes = vec![(0u32, NodeKey::ROOT)];
        let results = produce_all(producer, &[NodeKey::ROOT]);
        tree.store(0, NodeKey::ROOT, &results[0], producer)?;
        while !level_nodes.is_empty() {
            // Children of every refinable brick node of this level.
            let mut parents = Vec::new();
            for &(index, key) in &level_nodes {
                let node = tree.nodes.get(index);
                if !node.is_constant() && !node.is_terminal() && key.level < info.max_level && policy.refine(key) {
                    parents.push((index, key));
                }
            }
            let mut child_keys = Vec::with_capacity(parents.len() * tree.nodes.tile_len() as usize);
            for &(_, key) in &parents {
                for c in 0..tree.nodes.tile_len() {
                    child_keys.push(key.child(info.n, child_offset(info.n, c)));
                }
            }
            let produced = produce_all(producer, &child_keys);
            let mut next = Vec::with_capacity(child_keys.len());
            for (p, &(parent_index, _)) in parents.iter().enumerate() {
                let tile = tree.nodes.alloc_tile().ok_or(TreeError::NodePoolFull { capacity: capacity_tiles })?;
                tree.keys.resize(tree.nodes.nodes().len(), NodeKey::ROOT);
                let parent = tree.nodes.get(parent_index).with_child_tile(tile);
                tree.nodes.set(parent_index, parent);
                for c in 0..tree.nodes.tile_len() {
                    let k = p * tree.nodes.tile_len() as usize + c as usize;
                    let index = tile * tree.nodes.tile_len() + c;
                    tree.store(index, child_keys[k], &produced[k], producer)?;
                    next.push((index, child_keys[k]));
                }
            }
            level_nodes = next;
        }
        Ok(tree)
    }

    fn store(&mut self, index: u32, key: NodeKey, (produced, brick): &(Produced, Vec<Voxel>), producer: &dyn BrickProducer) -> Result<(), TreeError> {
        self.keys[index as usize] = key;
        let node = match produced.content {
            NodeContent::Empty => GpuNode::EMPTY,
            NodeContent::Constant(v) => GpuNode::constant(encode_constant(v, self.info.kind, self.info.sigma_scale), true),
            NodeContent::Brick => {
                let instance = producer.brick_instance(key);
                let slot = match instance.and_then(|id| self.instances.get(&id).copied()) {
                    Some(slot) => slot,
                    None => {
                        let slot = self.bricks.push(brick).ok_or(TreeError::BrickPoolFull { capacity: self.bricks.capacity_slots() })?;
                        if let Some(id) = instance {
                            self.instances.insert(id, slot);
                        }
                        slot
                    }
                };
                GpuNode::brick(slot + 1, produced.terminal || key.level >= self.info.max_level)
            }
        };
        self.nodes.set(index, node);
        Ok(())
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

/// Produces `keys` on all cores; results in the order of `keys`.
pub fn produce_all(producer: &dyn BrickProducer, keys: &[NodeKey]) -> Vec<(Produced, Vec<Voxel>)> {
    let len = producer.info().brick_len();
    let one = |key: &NodeKey| {
        let mut brick = vec![[0f32; 4]; len];
        let p = producer.produce(*key, &mut brick);
        if p.content != NodeContent::Brick {
            brick = Vec::new();
        }
        (p, brick)
    };
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    if keys.len() < 2 || threads == 1 {
        return keys.iter().map(one).collect();
    }
    let chunk = keys.len().div_ceil(threads);
    std::thread::scope(|s| {
        let handles: Vec<_> = keys.chunks(chunk).map(|c| s.spawn(move || c.iter().map(one).collect::<Vec<_>>())).collect();
        handles.into_iter().flat_map(|h| h.join().expect("producer thread panicked")).collect()
    })
}
