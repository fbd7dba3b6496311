//! One volume's cache manager: the resident tree mirrored on the CPU (paper §3) over a
//! fixed node pool and a fixed brick pool, each an [`Lru`] of slots.
//!
//! Residency unit: a **tile** (the `N^3` children of one node) enters with the bricks of all
//! its children, so every node a ray can reach has its data; a node without a child tile is
//! drawn with its own (coarser) brick — never a hole — and its subdivision is requested.
//!
//! * **Use** (feedback of frame `f`): [`VolumeCache::touch_tile`] stamps a tile and every
//!   ancestor tile (the parents of used nodes stay resident: mip filtering reads them);
//!   [`VolumeCache::touch_brick`] stamps a brick; [`VolumeCache::touch_node`] derives both
//!   from a node index (its tile, its brick and the two nearest ancestor bricks, the 3-entry
//!   mip queue a ray used there).
//! * **Request**: [`VolumeCache::request`] keeps valid subdivision requests (brick node, not
//!   terminal, no child tile, not already in production); [`VolumeCache::take_requests`]
//!   dedups, orders them coarser level first then by a caller's score (distance to the
//!   screen centre) and caps them.
//! * **Insert** ([`VolumeCache::insert`]): a produced child tile takes a free tile slot or
//!   evicts the least recently used tile that was not used in the current frame and is not
//!   an ancestor of the parent; its bricks take free brick slots or evict the least recently
//!   used brick, whose owner tile goes with it. Evicting a tile frees its subtree and clears
//!   its parent's child pointer. If the pools hold only current data the insertion is
//!   refused and the picture stays coarser.
//! * **Upload**: every changed tile and brick slot is recorded and drained each frame
//!   ([`VolumeCache::take_dirty`]), so the GPU sees each frame's changes together (a parent
//!   pointer never reaches the GPU before its child tile and bricks).
//!
//! Instanced bricks (the Menger sponge's one brick) are reference counted and never evicted
//! while a node uses them.

use std::collections::{BTreeSet, HashMap, HashSet};

mod chain;
mod check;

use super::lru::Lru;
use super::retry::Retries;
use crate::production::{BrickProducer, NodeContent, Produced, VolumeInfo};
use crate::structure::addressing::child_offset;
use crate::structure::blur;
use crate::structure::node::GpuNode;
use crate::structure::voxel::encode_constant;
use crate::structure::{NodeKey, TreeError, TreeLimits, VolumeTree, Voxel};

pub use super::produce::{ProducedTile, TileChildren, produce_children, produce_children_on};

const NONE: u32 = u32::MAX;

/// What one insertion did.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Insert {
    /// The tile is resident: bricks written and evictions made.
    Inserted { tile: u32, bricks: u32, evicted_tiles: u32 },
    /// The parent changed or left since the request: nothing done.
    Stale,
    /// Every evictable slot is in current use: nothing done.
    PoolFull,
    /// A chained tile (no ray asked for it yet) found no free slots: dropped, nothing
    /// evicted (`chain`).
    NoRoom,
    /// The producer failed: the tile is tried again later (`super::retry`).
    Retry,
    /// The producer failed for the last time: the parent is now terminal (drawn with its
    /// own, coarser brick, and never requested again while resident).
    Failed,
}

/// Counters since the cache was made.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct CacheCounters {
    pub tiles_inserted: u64,
    pub bricks_produced: u64,
    pub tiles_evicted: u64,
    pub bricks_evicted: u64,
    pub pool_full: u64,
    pub stale: u64,
    /// Tiles whose production failed for good.
    pub failed: u64,
    /// Failed productions to be tried again.
    pub retried: u64,
    /// Chained tiles dropped for want of free slots.
    pub chained_dropped: u64,
}

/// The resident tree of one volume and its two LRU pools.
#[derive(Clone, Debug)]
pub struct VolumeCache {
    /// The resident mirror, in GPU layout (tile `t`'s nodes at `t·N^3..`, brick slot `s`).
    pub tree: std::sync::Arc<VolumeTree>,
    tiles: Lru,
    bricks: Lru,
    /// Node index pointing at each tile (`NONE` for free tiles and the root's tile 0).
    tile_parent: Vec<u32>,
    /// Node index owning each brick slot (`NONE` when free or shared by an instance).
    brick_owner: Vec<u32>,
    /// Slots whose voxels the GPU producer writes (the CPU mirror does not hold them).
    gpu_slots: Vec<bool>,
    brick_refs: Vec<u32>,
    instance_slot: HashMap<u64, u32>,
    slot_instance: HashMap<u32, u64>,
    /// Taken requests until inserted or dropped (`chain`: levels left, asked by a ray).
    pending: HashMap<u32, chain::Pending>,
    retries: Retries,
    requests: Vec<u32>,
    requested: HashSet<u32>,
    chain: chain::Chain,
    dirty_tiles: BTreeSet<u32>,
    dirty_slots: BTreeSet<u32>,
    frame: u64,
    /// The frame being built, ≥ `frame` when feedback lags (the GPU's readback): new tiles
    /// and bricks are stamped with it, so they are not evicted before any ray could use them.
    now: u64,
    /// Frames a use protects its data from eviction: 1 = only the current frame (usage
    /// stamps see every use); node lists see a slice of the uses per frame and rotate the
    /// slice over 4 frames, so they protect the last 4.
    window: u64,
    pub counters: CacheCounters,
}

impl VolumeCache {
    /// A cache holding only the root (produced now, its brick pinned in slot 0).
    pub fn new(producer: &dyn BrickProducer, limits: TreeLimits) -> Result<Self, TreeError> {
        let info = producer.info();
        if limits.node_tiles < 2 || limits.brick_slots < 1 + info.n.pow(3) {
            return Err(TreeError::InvalidVolume(format!(
                "streaming pools of {} tiles and {} bricks cannot hold the root and one tile of children (need ≥ 2 tiles and ≥ {} bricks)",
                limits.node_tiles,
                limits.brick_slots,
                1 + info.n.pow(3)
            )));
        }
        let tree = VolumeTree::with_fixed_pools(info, limits)?;
        let (tiles_cap, bricks_cap) = (tree.nodes.capacity_tiles(), tree.bricks.capacity_slots());
        let mut cache = VolumeCache {
            tree: std::sync::Arc::new(tree),
            tiles: Lru::new(tiles_cap),
            bricks: Lru::new(bricks_cap),
            tile_parent: vec![NONE; tiles_cap as usize],
            brick_owner: vec![NONE; bricks_cap as usize],
            gpu_slots: vec![false; bricks_cap as usize],
            brick_refs: vec![0; bricks_cap as usize],
            instance_slot: HashMap::new(),
            slot_instance: HashMap::new(),
            pending: HashMap::new(),
            retries: Retries::default(),
            requests: Vec::new(),
            requested: HashSet::new(),
            chain: chain::Chain::default(),
            dirty_tiles: BTreeSet::new(),
            dirty_slots: BTreeSet::new(),
            frame: 0,
            now: 0,
            window: 1,
            counters: CacheCounters::default(),
        };
        cache.tiles.alloc_at(0, 0);
        let mut brick = vec![[0f32; 4]; info.brick_len()];
        let root = producer.produce(NodeKey::ROOT, &mut brick);
        let node = cache.make_node(0, NodeKey::ROOT, root, &brick, None, producer).ok_or(TreeError::BrickPoolFull { capacity: bricks_cap })?;
        let tree = std::sync::Arc::make_mut(&mut cache.tree);
        tree.nodes.set(0, node);
        tree.keys[0] = NodeKey::ROOT;
        cache.dirty_tiles.insert(0);
        Ok(cache)
    }

    pub fn info(&self) -> VolumeInfo {
        self.tree.info
    }
    fn tile_len(&self) -> u32 {
        self.tree.info.n.pow(3)
    }
    /// The frame of the latest feedback applied ("the current frame").
    pub fn frame(&self) -> u64 {
        self.frame
    }
    /// Starts applying the feedback of `frame` (frames only grow).
    pub fn begin_frame(&mut self, frame: u64) {
        if frame > self.frame {
            // The previous feedback frame's touches are in: judge the guesses uploaded before it.
            self.chain_judge(self.frame);
        }
        self.frame = self.frame.max(frame);
        self.now = self.now.max(self.frame);
        self.requests.clear();
        self.requested.clear();
        // Parents held terminal after a failed tile (`super::retry`) may be asked again.
        for (key, index) in self.retries.release_due(self.frame) {
            let n = self.tree.nodes.get(index);
            if self.tiles.is_used(index / self.tile_len()) && self.tree.keys[index as usize] == key && n.is_terminal() && n.child_tile() == 0 {
                std::sync::Arc::make_mut(&mut self.tree).nodes.set(index, GpuNode::brick(n.data, false));
                self.dirty_tiles.insert(index / self.tile_len());
            }
        }
    }
    /// Sets the frame being built (`≥` the feedback frame): the stamp of new data.
    pub fn set_now(&mut self, now: u64) {
        self.now = now.max(self.frame);
    }
    /// Sets how many recent frames of use protect data from eviction (≥ 1).
    pub fn set_window(&mut self, frames: u64) {
        self.window = frames.max(1);
    }
    /// Data stamped at or after this frame is not evicted.
    fn protected_from(&self) -> u64 {
        (self.frame + 1).saturating_sub(self.window)
    }
    fn new_stamp(&self) -> u64 {
        self.now.max(self.frame)
    }
    pub fn resident_tiles(&self) -> u32 {
        self.tiles.len()
    }
    pub fn resident_bricks(&self) -> u32 {
        self.bricks.len()
    }
    /// Node tiles and brick slots of the pools.
    pub fn capacity(&self) -> (u32, u32) {
        (self.tiles.capacity(), self.bricks.capacity())
    }
    pub fn is_tile_resident(&self, tile: u32) -> bool {
        self.tiles.is_used(tile)
    }
    pub fn is_brick_resident(&self, slot: u32) -> bool {
        self.bricks.is_used(slot)
    }
    pub fn tile_stamp(&self, tile: u32) -> u64 {
        self.tiles.stamp(tile)
    }
    pub fn brick_stamp(&self, slot: u32) -> u64 {
        self.bricks.stamp(slot)
    }
    /// The node pointing at a tile (`None` for the root's tile and free tiles).
    pub fn tile_parent(&self, tile: u32) -> Option<u32> {
        let p = self.tile_parent[tile as usize];
        (p != NONE).then_some(p)
    }
    /// Owner node of a brick slot (`None` if free or shared by an instance).
    pub fn brick_owner(&self, slot: u32) -> Option<u32> {
        let o = self.brick_owner[slot as usize];
        (o != NONE).then_some(o)
    }
    pub fn pending(&self) -> usize {
        self.pending.len()
    }

    /// Stamps `tile` and all its ancestor tiles with the current frame.
    pub fn touch_tile(&mut self, tile: u32) {
        self.chain_used(tile);
        self.touch_tile_at(tile, self.frame);
    }

    fn touch_tile_at(&mut self, tile: u32, frame: u64) {
        let mut t = tile;
        for _ in 0..=self.tiles.capacity() {
            if !self.tiles.is_used(t) {
                return;
            }
            if self.tiles.stamp(t) >= frame && t != tile {
                return; // this ancestor and its own ancestors are already stamped
            }
            self.tiles.touch(t, frame);
            let p = self.tile_parent[t as usize];
            if p == NONE {
                return;
            }
            t = p / self.tile_len();
        }
    }

    /// Stamps a brick slot with the current frame.
    pub fn touch_brick(&mut self, slot: u32) {
        self.bricks.touch(slot, self.frame);
    }

    /// Stamps what a ray integrating node `index` used: the node's tile (and ancestors), its
    /// brick and the bricks of its two nearest brick ancestors (the mip queue).
    pub fn touch_node(&mut self, index: u32) {
        let tl = self.tile_len();
        if !self.tiles.is_used(index / tl) {
            return;
        }
        self.touch_tile(index / tl);
        let mut at = index;
        let mut found = 0;
        for _ in 0..crate::reference::raycast::MAX_DESCENT {
            if let Some(slot) = self.tree.nodes.get(at).brick_slot() {
                self.touch_brick(slot);
                found += 1;
                if found == crate::reference::raycast::MIP_QUEUE {
                    return;
                }
            }
            let p = self.tile_parent[(at / tl) as usize];
            if p == NONE {
                return;
            }
            at = p;
        }
    }

    /// Records a subdivision request for node `index`; ignored unless the node is resident,
    /// holds a brick, is not terminal, has no child tile and is not in production.
    pub fn request(&mut self, index: u32) {
        if self.pending.contains_key(&index) {
            self.promote(index);
            return;
        }
        if !self.can_request(index) {
            return;
        }
        let key = self.tree.keys[index as usize];
        if self.retries.given_up(key) {
            // Given up before its node was evicted: terminal again, without another read.
            self.make_terminal(index);
            return;
        }
        if self.retries.waiting(key, self.frame) {
            return;
        }
        if self.requested.insert(index) {
            self.requests.push(index);
        }
    }

    /// Tiles whose production failed and waits for another attempt.
    pub fn retrying(&self) -> u64 {
        self.retries.retrying(self.frame)
    }

    /// Node `index` keeps its brick and gets no children.
    fn make_terminal(&mut self, index: u32) {
        let node = self.tree.nodes.get(index);
        std::sync::Arc::make_mut(&mut self.tree).nodes.set(index, GpuNode::brick(node.data, true));
        self.dirty_tiles.insert(index / self.tile_len());
    }

    /// Forgets a pending request without inserting (a dropped production).
    pub fn cancel(&mut self, index: u32) {
        self.requeue_chained(index);
    }

    /// Bytes a produced tile uploads: its nodes, its new bricks (an instanced one only while
    /// not resident) and the parent's tile.
    pub fn upload_bytes(&self, produced: &ProducedTile, producer: &dyn BrickProducer) -> u64 {
        2 * self.tile_len() as u64 * 8 + self.produced_brick_slots(produced, producer) as u64 * self.brick_bytes()
    }
    /// GPU bytes of one brick slot (Rgba16Float).
    pub fn brick_bytes(&self) -> u64 {
        (self.tree.info.brick_side() as u64).pow(3) * 8
    }

    /// Makes a produced tile resident under its parent, evicting as needed.
    pub fn insert(&mut self, produced: &ProducedTile, producer: &dyn BrickProducer) -> Insert {
        let chain = self.pending.remove(&produced.parent);
        let tl = self.tile_len();
        let parent = produced.parent;
        let parent_tile = parent / tl;
        let valid = (parent as usize) < self.tree.keys.len()
            && self.tiles.is_used(parent_tile)
            && self.tree.keys[parent as usize] == produced.parent_key
            && self.tree.nodes.get(parent).child_tile() == 0
            && !self.tree.nodes.get(parent).is_terminal()
            && !self.tree.nodes.get(parent).is_constant()
            && (produced.failed.is_some() || produced.children.len() == tl as usize);
        if !valid {
            self.counters.stale += 1;
            return Insert::Stale;
        }
        if produced.failed.is_some() {
            if !self.retries.failed(produced.parent_key, parent, self.frame) {
                self.counters.retried += 1;
                self.make_terminal(parent);
                return Insert::Retry;
            }
            self.counters.failed += 1;
            self.make_terminal(parent);
            return Insert::Failed;
        }
        if chain.is_some_and(|c| !c.asked) && self.no_room_for_chained(produced, producer) {
            self.counters.chained_dropped += 1;
            return Insert::NoRoom;
        }
        let ancestors = self.ancestor_tiles(parent_tile);
        // The tile slot.
        let mut evicted = 0;
        let tile = match self.tiles.alloc(self.new_stamp()) {
            Some(t) => t,
            None => {
                let victim = self.tiles.candidates(self.protected_from()).find(|t| *t != 0 && !ancestors.contains(t));
                let Some(v) = victim else {
                    self.counters.pool_full += 1;
                    return Insert::PoolFull;
                };
                evicted += self.evict_tile(v);
                self.tiles.alloc(self.new_stamp()).expect("a tile was just freed")
            }
        };
        self.tile_parent[tile as usize] = parent;
        // Bricks of the children; each may evict the owner tile of an old brick.
        let mut nodes = Vec::with_capacity(tl as usize);
        let mut bricks = 0;
        let parent_slot = self.tree.nodes.get(parent).brick_slot().filter(|&s| !self.gpu_slots[s as usize]);
        for (c, (p, brick)) in produced.children.iter().enumerate() {
            let key = produced.parent_key.child(self.tree.info.n, child_offset(self.tree.info.n, c as u32));
            let index = tile * tl + c as u32;
            let node = match self.make_node(index, key, *p, brick, parent_slot, producer) {
                Some(n) => n,
                None => {
                    let protect: Vec<u32> = ancestors.iter().copied().chain([tile]).collect();
                    let victim = self.bricks.candidates(self.protected_from()).find(|s| {
                        let o = self.brick_owner[*s as usize];
                        o != NONE && self.tiles.stamp(o / tl) < self.protected_from() && !protect.contains(&(o / tl))
                    });
                    match victim {
                        Some(s) => {
                            evicted += self.evict_tile(self.brick_owner[s as usize] / tl);
                            match self.make_node(index, key, *p, brick, parent_slot, producer) {
                                Some(n) => n,
                                None => return self.abort_insert(tile, &nodes),
                            }
                        }
                        None => return self.abort_insert(tile, &nodes),
                    }
                }
            };
            if p.content == NodeContent::Brick {
                bricks += 1;
            }
            nodes.push((index, key, node));
        }
        let tree = std::sync::Arc::make_mut(&mut self.tree);
        for &(index, key, node) in &nodes {
            tree.nodes.set(index, node);
            tree.keys[index as usize] = key;
        }
        let pnode = tree.nodes.get(parent).with_child_tile(tile);
        tree.nodes.set(parent, pnode);
        self.dirty_tiles.insert(tile);
        self.dirty_tiles.insert(parent_tile);
        self.touch_tile_at(tile, self.new_stamp());
        self.counters.tiles_inserted += 1;
        self.counters.bricks_produced += bricks as u64;
        self.retries.succeeded(produced.parent_key);
        if let Some(c) = chain {
            if !c.asked {
                self.chain_guess(tile, self.new_stamp());
            }
            if c.left > 0 {
                self.chain.inserted.push((tile, c.left));
            }
        }
        Insert::Inserted { tile, bricks, evicted_tiles: evicted }
    }

    /// Undoes a partial insertion (brick pool full of current data).
    fn abort_insert(&mut self, tile: u32, nodes: &[(u32, NodeKey, GpuNode)]) -> Insert {
        for &(_, _, node) in nodes {
            if let Some(slot) = node.brick_slot() {
                self.release_brick(slot);
            }
        }
        self.tile_parent[tile as usize] = NONE;
        self.tiles.free(tile);
        self.counters.pool_full += 1;
        Insert::PoolFull
    }

    /// The node for a produced child, with its brick written into a slot; `None` if the
    /// brick pool has no free slot. `parent_slot`: the parent's brick slot where its voxels
    /// are on the CPU, for an empty child's blur ([`crate::structure::blur`]).
    fn make_node(&mut self, index: u32, key: NodeKey, p: Produced, brick: &[Voxel], parent_slot: Option<u32>, producer: &dyn BrickProducer) -> Option<GpuNode> {
        let info = self.tree.info;
        Some(match p.content {
            NodeContent::Empty => blur::empty_child(&info, parent_slot.map(|s| self.tree.bricks.slot(s)), key),
            NodeContent::Constant(v) => GpuNode::constant(encode_constant(v, info.kind, info.sigma_scale), true),
            NodeContent::Brick => {
                let instance = producer.brick_instance(key);
                let shared = instance.and_then(|id| self.instance_slot.get(&id).copied());
                let slot = match shared {
                    Some(s) => s,
                    None => {
                        let s = self.bricks.alloc(self.new_stamp())?;
                        // An empty brick is filled on the GPU (`produce_children_on`).
                        self.gpu_slots[s as usize] = brick.is_empty();
                        if !brick.is_empty() {
                            std::sync::Arc::make_mut(&mut self.tree).bricks.write_slot(s, brick);
                        }
                        self.dirty_slots.insert(s);
                        if let Some(id) = instance {
                            self.instance_slot.insert(id, s);
                            self.slot_instance.insert(s, id);
                        }
                        s
                    }
                };
                self.brick_refs[slot as usize] += 1;
                self.brick_owner[slot as usize] = if self.brick_refs[slot as usize] == 1 && instance.is_none() { index } else { NONE };
                self.bricks.touch(slot, self.new_stamp());
                GpuNode::brick(slot + 1, p.terminal || key.level >= info.max_level)
            }
        })
    }

    /// The node whose brick the GPU producer writes into `slot`, if it does.
    pub fn gpu_slot_key(&self, slot: u32) -> Option<NodeKey> {
        let owner = self.brick_owner[slot as usize];
        (self.gpu_slots[slot as usize] && owner != NONE).then(|| self.tree.keys[owner as usize])
    }

    /// Drops one reference to a brick slot; true when the slot was freed.
    fn release_brick(&mut self, slot: u32) -> bool {
        let r = &mut self.brick_refs[slot as usize];
        *r = r.saturating_sub(1);
        if *r != 0 {
            return false;
        }
        self.bricks.free(slot);
        self.brick_owner[slot as usize] = NONE;
        if let Some(id) = self.slot_instance.remove(&slot) {
            self.instance_slot.remove(&id);
        }
        true
    }

    /// Tiles from `tile` up to the root's.
    fn ancestor_tiles(&self, tile: u32) -> Vec<u32> {
        let mut out = vec![tile];
        let mut t = tile;
        while self.tile_parent[t as usize] != NONE && out.len() <= self.tiles.capacity() as usize {
            t = self.tile_parent[t as usize] / self.tile_len();
            out.push(t);
        }
        out
    }

    /// Frees `tile` and its subtree; its parent loses the child pointer. Returns tiles freed.
    fn evict_tile(&mut self, tile: u32) -> u32 {
        let tl = self.tile_len();
        let parent = self.tile_parent[tile as usize];
        if parent != NONE {
            let tree = std::sync::Arc::make_mut(&mut self.tree);
            let p = tree.nodes.get(parent).with_child_tile(0);
            tree.nodes.set(parent, p);
            self.dirty_tiles.insert(parent / tl);
        }
        let mut stack = vec![tile];
        let mut freed = 0;
        while let Some(t) = stack.pop() {
            self.chain_evicted(t);
            for c in 0..tl {
                let index = t * tl + c;
                let node = self.tree.nodes.get(index);
                if node.child_tile() != 0 {
                    stack.push(node.child_tile());
                }
                if let Some(slot) = node.brick_slot() {
                    if self.release_brick(slot) {
                        self.counters.bricks_evicted += 1;
                    }
                }
                self.pending.remove(&index);
                std::sync::Arc::make_mut(&mut self.tree).nodes.set(index, GpuNode::EMPTY);
            }
            self.tile_parent[t as usize] = NONE;
            self.tiles.free(t);
            self.dirty_tiles.insert(t);
            freed += 1;
        }
        self.counters.tiles_evicted += freed as u64;
        freed
    }

    /// Marks every tile and brick as changed (the GPU pools were re-created).
    pub fn mark_all_dirty(&mut self) {
        self.dirty_tiles.extend(0..self.tiles.capacity());
        self.dirty_slots.extend(self.bricks.iter_recent());
    }

    /// The tiles and brick slots changed since the last call.
    pub fn take_dirty(&mut self) -> (Vec<u32>, Vec<u32>) {
        let tiles = std::mem::take(&mut self.dirty_tiles).into_iter().collect();
        let slots = std::mem::take(&mut self.dirty_slots).into_iter().filter(|s| self.bricks.is_used(*s)).collect();
        (tiles, slots)
    }
}
