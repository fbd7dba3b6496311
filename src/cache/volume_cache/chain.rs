//! Chained requests: one ray request refines several levels in one feedback round trip.
//!
//! The rays ask for one level at a time (paper §5.3: a node without children asks to be
//! subdivided), and every answer costs a readback round trip (2–3 frames), so a jump to a
//! view `D` levels deeper than what is resident converged in `2–3·D` frames. A ray's LOD
//! already says how deep the camera wants to go there, so once a requested node's tile is
//! resident its children that the camera's LOD refines
//! ([`crate::reference::preload::CentreLod`]: in the view cone, voxels larger than the
//! footprint at their centre) are requested at once, without
//! waiting for a ray to ask, and theirs after them, `chain_levels` levels below the node the
//! ray asked for. The producers make the missing ancestors first (a tile enters only under
//! its resident parent), then the nodes below, in the frame that asked when they are fast.
//!
//! What the rays did not ask for is speculative: a chained child may be hidden behind an
//! opaque one. So a chained tile takes only *free* slots: it is taken for production only
//! while the pools have free room for it besides what the requests in production will
//! take, it never evicts and it never counts as a refusal (the F4 LOD controller,
//! `super::super::lod_control`, reacts only to the rays' own needs); and a ray's request
//! for the same node makes it a ray request.
//! Unused, it ages out of the LRU like any tile. The rays then judge the guess: a chained
//! tile that a ray (or a ray below it) uses in the first feedback after its upload is a hit,
//! one unused or evicted first is a miss, and a volume chains only while its hit rate (a
//! moving average) is at least one half — behind opaque faces (the Menger sponge's holes)
//! most guesses miss, and the volume falls back to the rays' own requests, trying again as
//! the average relaxes. `chain_levels = 0` is the paper's one level per request.

use std::collections::HashMap;

use super::{ProducedTile, VolumeCache};
use crate::production::{BrickProducer, NodeContent};
use crate::structure::addressing::child_offset;
use crate::structure::{NodeKey, RefinePolicy};

/// A taken request: how many levels it may still chain below its own tile, and whether a
/// ray asked for it (`false`: chained, speculative).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) struct Pending {
    pub left: u32,
    pub asked: bool,
}

/// The chain's state in a cache.
#[derive(Clone, Debug)]
pub(super) struct Chain {
    /// Levels a ray request chains (`StreamingConfig::chain_levels`).
    pub levels: u32,
    /// Chained requests not taken yet: node, its key when chained, levels left. They are
    /// kept across frames (a ray request is made again by the rays; these are not).
    pub queue: Vec<(u32, NodeKey, u32)>,
    /// Tiles inserted since the last [`VolumeCache::chain`], with the levels they may chain.
    pub inserted: Vec<(u32, u32)>,
    /// Chained tiles not judged yet, with the frame they were inserted for.
    pub guesses: HashMap<u32, u64>,
    /// Moving average of the guesses' hits (1 = every chained tile used).
    pub hit_rate: f32,
}

impl Default for Chain {
    fn default() -> Self {
        Chain { levels: 0, queue: Vec::new(), inserted: Vec::new(), guesses: HashMap::new(), hit_rate: 1.0 }
    }
}

/// Weight of one judged guess in the moving hit rate, and how far it relaxes towards 1 in a
/// frame without judgements (so a volume that stopped chaining tries again).
const HIT_WEIGHT: f32 = 0.1;
const RELAX: f32 = 0.02;
/// The hit rate below which a volume does not chain.
const MIN_HIT_RATE: f32 = 0.5;

impl VolumeCache {
    /// This frame's valid requests, the rays' then the chained ones, each coarser levels
    /// first, then by `score` (lower first), at most `max`; they become pending until
    /// inserted or dropped.
    pub fn take_requests(&mut self, max: usize, producer: &dyn BrickProducer, score: impl Fn(NodeKey) -> f32) -> Vec<(u32, NodeKey)> {
        // The rays' requests, then the chained ones (`chain`) not asked for again.
        let chained = self.valid_chained();
        let mut list: Vec<(u32, NodeKey, f32, Option<u32>)> = self.requests.drain(..).map(|i| (i, self.tree.keys[i as usize], 0.0, None)).collect();
        self.requested.clear();
        list.extend(chained.into_iter().map(|(i, k, left)| (i, k, 0.0, Some(left))));
        for e in &mut list {
            e.2 = score(e.1);
        }
        // The rays' before the chained ones, coarser first in each.
        list.sort_by(|a, b| a.3.is_some().cmp(&b.3.is_some()).then(a.1.level.cmp(&b.1.level)).then(a.2.total_cmp(&b.2)).then(a.0.cmp(&b.0)));
        // Chained requests over the cap, or past the free room of the pools, wait for a later
        // frame (the rays ask again for theirs): a chained tile never evicts, so one taken
        // without room would be produced only to be dropped.
        let (mut tiles, mut bricks) = self.free_room(producer);
        let mut kept = Vec::with_capacity(list.len().min(max));
        for e in list {
            let need = if kept.len() < max { self.tile_bricks(e.1, producer) } else { 0 };
            let fits = kept.len() < max && (e.3.is_none() || (tiles > 0 && bricks >= need));
            if fits {
                // A ray's tile takes free slots first too (it evicts only without them).
                tiles = tiles.saturating_sub(1);
                bricks = bricks.saturating_sub(need);
            }
            match (fits, e.3) {
                (true, _) => kept.push(e),
                (false, Some(left)) => self.chain.queue.push((e.0, e.1, left)),
                (false, None) => {}
            }
        }
        let list = kept;
        for e in &list {
            let p = e.3.map_or(Pending { left: self.chain.levels, asked: true }, |left| Pending { left, asked: false });
            self.pending.insert(e.0, p);
        }
        list.into_iter().map(|(i, k, ..)| (i, k)).collect()
    }

    /// Sets how many levels below a ray's request are requested at once (0: none).
    pub fn set_chain_levels(&mut self, levels: u32) {
        self.chain.levels = levels;
    }

    /// Requests, as chained requests, the children of the tiles inserted since the last
    /// call that `lod` refines (the camera's `CentreLod`; none without a camera); returns
    /// how many it queued.
    pub fn chain(&mut self, lod: Option<&dyn RefinePolicy>) -> usize {
        let tl = self.tile_len();
        let mut queued = 0;
        let inserted = std::mem::take(&mut self.chain.inserted);
        let Some(lod) = lod.filter(|_| self.chain.hit_rate >= MIN_HIT_RATE) else { return 0 };
        for (tile, left) in inserted {
            if left == 0 || !self.tiles.is_used(tile) {
                continue;
            }
            for c in 0..tl {
                let index = tile * tl + c;
                let key = self.tree.keys[index as usize];
                let retrying = self.retries.given_up(key) || self.retries.waiting(key, self.frame);
                if self.can_request(index) && !retrying && lod.refine(key) {
                    self.chain.queue.push((index, key, left - 1));
                    queued += 1;
                }
            }
        }
        queued
    }

    /// The moving average of the chained tiles' hits.
    pub fn chain_hit_rate(&self) -> f32 {
        self.chain.hit_rate
    }

    fn judge(&mut self, hit: bool) {
        let h = &mut self.chain.hit_rate;
        *h += HIT_WEIGHT * (f32::from(hit as u8) - *h);
    }

    /// A ray used `tile`: a chained tile on its way to the root was a good guess.
    pub(super) fn chain_used(&mut self, tile: u32) {
        if self.chain.guesses.is_empty() {
            return;
        }
        let tl = self.tile_len();
        let mut t = tile;
        for _ in 0..crate::reference::raycast::MAX_DESCENT {
            if self.chain.guesses.remove(&t).is_some() {
                self.judge(true);
            }
            let Some(p) = self.tile_parent(t) else { return };
            t = p / tl;
        }
    }

    /// Feedback of `frame` is being applied: the chained tiles uploaded before it that no
    /// ray used in the frames since are misses; without any, the hit rate relaxes.
    pub(super) fn chain_judge(&mut self, frame: u64) {
        let missed: Vec<u32> = self.chain.guesses.iter().filter(|&(_, &at)| at < frame).map(|(&t, _)| t).collect();
        for t in &missed {
            self.chain.guesses.remove(t);
            self.judge(false);
        }
        if missed.is_empty() {
            self.chain.hit_rate += RELAX * (1.0 - self.chain.hit_rate);
        }
    }

    /// A chained tile was inserted (for the frame being built) or evicted (a miss if unjudged).
    pub(super) fn chain_guess(&mut self, tile: u32, now: u64) {
        self.chain.guesses.insert(tile, now);
    }
    pub(super) fn chain_evicted(&mut self, tile: u32) {
        if self.chain.guesses.remove(&tile).is_some() {
            self.judge(false);
        }
    }

    /// Forgets the chained requests not taken yet (a frame that ran out of time: a slow
    /// producer does not spend later frames on guesses; the rays ask for what they need).
    pub fn drop_chained(&mut self) {
        self.chain.queue.clear();
    }

    /// Chained requests waiting to be taken.
    pub fn chained(&self) -> usize {
        self.chain.queue.len()
    }

    /// A node may be asked to subdivide: resident, a brick, not terminal, without a child
    /// tile and not in production.
    pub(super) fn can_request(&self, index: u32) -> bool {
        let tl = self.tile_len();
        if index as usize >= self.tree.nodes.nodes().len() || !self.tiles.is_used(index / tl) || (index % tl != 0 && index / tl == 0) {
            return false;
        }
        let node = self.tree.nodes.get(index);
        !(node.is_constant() || node.is_terminal() || node.child_tile() != 0 || self.pending.contains_key(&index))
    }

    /// The chained requests still valid (their node unchanged) and not asked for by a ray,
    /// once each, as (node, key, left).
    pub(super) fn valid_chained(&mut self) -> Vec<(u32, NodeKey, u32)> {
        let mut queue = std::mem::take(&mut self.chain.queue);
        queue.sort_by_key(|q| (q.0, std::cmp::Reverse(q.2)));
        queue.dedup_by_key(|q| q.0);
        queue.retain(|&(i, k, _)| self.tree.keys[i as usize] == k && self.can_request(i) && !self.requested.contains(&i));
        queue
    }

    /// A ray asks for a node in production as a chained request: it is the rays' now.
    pub(super) fn promote(&mut self, index: u32) {
        let levels = self.chain.levels;
        if let Some(p) = self.pending.get_mut(&index) {
            if !p.asked {
                *p = Pending { left: levels, asked: true };
            }
        }
    }

    /// A dropped production is no longer pending; a chained one waits in the queue again
    /// (the rays would not ask for it).
    pub(super) fn requeue_chained(&mut self, index: u32) {
        if let Some(p) = self.pending.remove(&index).filter(|p| !p.asked) {
            self.chain.queue.push((index, self.tree.keys[index as usize], p.left));
        }
    }

    /// The pools' free tile and brick slots, less what the requests in production will take
    /// (chained or the rays': both take free slots first).
    fn free_room(&self, producer: &dyn BrickProducer) -> (usize, usize) {
        let taken: usize = self.pending.keys().map(|&i| self.tile_bricks(self.tree.keys[i as usize], producer)).sum();
        let tiles = self.tiles.capacity().saturating_sub(self.tiles.len()) as usize;
        let bricks = self.bricks.capacity().saturating_sub(self.bricks.len()) as usize;
        (tiles.saturating_sub(self.pending.len()), bricks.saturating_sub(taken))
    }

    /// At most how many brick slots the tile of `key`'s children takes (their content is not
    /// known before production: each may be a brick).
    fn tile_bricks(&self, key: NodeKey, producer: &dyn BrickProducer) -> usize {
        let n = self.tree.info.n;
        self.new_brick_slots((0..self.tile_len()).map(|c| key.child(n, child_offset(n, c))), producer)
    }

    /// Brick slots that bricks at `keys` take: one each, but an instanced brick
    /// ([`BrickProducer::brick_instance`]) one per instance not resident yet. The Menger
    /// sponge's 20 brick children of a tile share one slot: counted as 20, its 64 slots in the
    /// default scene left room for 2 chained tiles, and the byte cap let 2 tiles a frame in.
    pub(super) fn new_brick_slots(&self, keys: impl Iterator<Item = NodeKey>, producer: &dyn BrickProducer) -> usize {
        let mut instances = Vec::new();
        let mut slots = 0;
        for key in keys {
            match producer.brick_instance(key) {
                Some(id) if self.instance_slot.contains_key(&id) || instances.contains(&id) => {}
                Some(id) => {
                    instances.push(id);
                    slots += 1;
                }
                None => slots += 1,
            }
        }
        slots
    }

    /// Brick slots a produced tile's brick children take ([`Self::new_brick_slots`]): what
    /// its upload counts and what a chained tile needs free.
    pub(super) fn produced_brick_slots(&self, produced: &ProducedTile, producer: &dyn BrickProducer) -> usize {
        let n = self.tree.info.n;
        let bricks = produced.children.iter().enumerate().filter(|(_, (p, _))| p.content == NodeContent::Brick);
        self.new_brick_slots(bricks.map(|(c, _)| produced.parent_key.child(n, child_offset(n, c as u32))), producer)
    }

    /// Whether the pools lack the free slots for a chained tile's children (a chained tile
    /// never evicts), counted as `take_requests` counts its room.
    pub(super) fn no_room_for_chained(&self, produced: &ProducedTile, producer: &dyn BrickProducer) -> bool {
        let free = self.bricks.capacity().saturating_sub(self.bricks.len()) as usize;
        self.tiles.len() >= self.tiles.capacity() || free < self.produced_brick_slots(produced, producer)
    }
}
