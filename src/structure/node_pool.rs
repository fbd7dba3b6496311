//! The node pool: tiles of `N^3` sibling nodes (paper §4.1).
//!
//! ```text
//!  index:  0 .. N^3-1        N^3 .. 2N^3-1          k·N^3 .. (k+1)·N^3-1
//!         [root, unused…]   [children of tile 1]   [children of tile k]
//!  node index of child o of a node whose child pointer is k:  k·N^3 + o.x + N·(o.y + N·o.z)
//! ```
//! Tile 0 holds only the root, so a child pointer of 0 means "no children". One `vec2<u32>`
//! per node; a tile of an octree is 64 bytes, of a 27-tree 216 bytes.

use super::addressing::child_index;
use super::node::{GpuNode, MAX_POINTER};

/// Tiles of `N^3` nodes; tile 0 is the root's.
#[derive(Clone, Debug)]
pub struct NodePool {
    n: u32,
    nodes: Vec<GpuNode>,
    capacity_tiles: u32,
}

impl NodePool {
    /// A pool of `capacity_tiles` tiles (including the root's), holding an empty root.
    pub fn new(n: u32, capacity_tiles: u32) -> Self {
        let capacity_tiles = capacity_tiles.clamp(1, MAX_POINTER);
        let mut nodes = vec![GpuNode::default(); (n * n * n) as usize];
        nodes[0] = GpuNode::EMPTY;
        NodePool { n, nodes, capacity_tiles }
    }

    pub fn n(&self) -> u32 {
        self.n
    }
    pub fn tile_len(&self) -> u32 {
        self.n * self.n * self.n
    }
    /// Tiles in use, including the root's.
    pub fn tiles(&self) -> u32 {
        self.nodes.len() as u32 / self.tile_len()
    }
    pub fn capacity_tiles(&self) -> u32 {
        self.capacity_tiles
    }
    pub fn nodes(&self) -> &[GpuNode] {
        &self.nodes
    }
    pub fn get(&self, index: u32) -> GpuNode {
        self.nodes[index as usize]
    }
    pub fn set(&mut self, index: u32, node: GpuNode) {
        self.nodes[index as usize] = node;
    }

    /// A pool with every one of its `capacity_tiles` tiles present (empty nodes): the fixed
    /// slots of the streaming cache, laid out exactly as on the GPU.
    pub fn with_all_tiles(n: u32, capacity_tiles: u32) -> Self {
        let mut pool = NodePool::new(n, capacity_tiles);
        let len = pool.capacity_tiles as usize * pool.tile_len() as usize;
        pool.nodes.resize(len, GpuNode::EMPTY);
        pool
    }

    /// Appends a tile of empty nodes; `None` when the pool is full.
    pub fn alloc_tile(&mut self) -> Option<u32> {
        let tile = self.tiles();
        if tile >= self.capacity_tiles {
            return None;
        }
        self.nodes.extend(std::iter::repeat_n(GpuNode::EMPTY, self.tile_len() as usize));
        Some(tile)
    }

    /// Node index of child `o` in tile `tile`.
    pub fn child_node_index(&self, tile: u32, o: [u32; 3]) -> u32 {
        tile * self.tile_len() + child_index(self.n, o)
    }

    /// Bytes the pool occupies on the GPU (8 per node).
    pub fn gpu_bytes(&self) -> u64 {
        self.nodes.len() as u64 * 8
    }
}
