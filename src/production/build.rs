//! Building a tree from a producer: the preload's working set of a view.
//!
//! [`VolumeTree::build`] produces the tree top-down, breadth first: the root, then the
//! children of every brick node that is not terminal and that the [`RefinePolicy`] wants
//! refined. Each level's nodes are produced in parallel on all cores ([`produce_all`]); the
//! result is identical to a sequential build (producers are deterministic, slots are
//! assigned in breadth-first order). The streaming cache (`crate::cache`) later builds the
//! same structure incrementally from the rays' requests.

use std::collections::HashMap;

use super::BrickProducer;
use crate::structure::addressing::{NodeKey, child_offset};
use crate::structure::blur;
use crate::structure::node::{GpuNode, MAX_POINTER};
use crate::structure::voxel::encode_constant;
use crate::structure::{BrickPool, NodeContent, NodePool, Produced, RefinePolicy, TreeError, TreeLimits, VolumeTree, Voxel};

impl VolumeTree {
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
        tree.store(0, NodeKey::ROOT, None, &results[0], producer)?;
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
                    tree.store(index, child_keys[k], Some(parent_index), &produced[k], producer)?;
                    next.push((index, child_keys[k]));
                }
            }
            level_nodes = next;
        }
        Ok(tree)
    }

    /// Stores a produced node at `index`; `parent`: the index of its parent (`None` for the
    /// root), whose brick an empty child's blur is read from ([`crate::structure::blur`]).
    fn store(
        &mut self,
        index: u32,
        key: NodeKey,
        parent: Option<u32>,
        (produced, brick): &(Produced, Vec<Voxel>),
        producer: &dyn BrickProducer,
    ) -> Result<(), TreeError> {
        self.keys[index as usize] = key;
        let node = match produced.content {
            NodeContent::Empty => {
                let slot = parent.and_then(|p| self.nodes.get(p).brick_slot());
                blur::empty_child(&self.info, slot.map(|s| self.bricks.slot(s)), key)
            }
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
