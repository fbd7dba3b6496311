//! The system-memory tier between the producers and the GPU pools (paper §3: the CPU keeps
//! a cache of bricks in system memory behind the GPU's; data a ray needs again after the
//! GPU evicted it does not go back to its source).
//!
//! * **Unit:** one produced tile, the `N^3` children of a node with their bricks decoded to
//!   voxels (apron included), exactly what [`VolumeCache::insert`] takes. The tile is the
//!   residency unit of the GPU pools too, so one request is one lookup.
//! * **Key:** the volume's tier key ([`next_volume_key`], fresh whenever a volume's
//!   producer is made, so a hot-reloaded material never sees its predecessor's bricks) and
//!   the parent node.
//! * **Budget:** bytes of voxels and entries held (`StreamingConfig::ram_tier_bytes`,
//!   default 1 GiB; 0 turns the tier off). The least recently used tile leaves first
//!   (moka's weighted cache with its LRU policy). One tier serves every volume of an app,
//!   so the budget is the process's, not each volume's.
//! * **Who uses it:** every producer, procedural or read from a store, through
//!   [`produce_tile`], on whatever thread production runs (the CPU twin's loop, Bevy's
//!   production tasks). Tiles whose bricks a GPU twin writes into the atlas carry no voxels
//!   and skip the tier.
//!
//! [`VolumeCache::insert`]: super::VolumeCache::insert

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

use moka::policy::EvictionPolicy;

use super::volume_cache::{ProducedTile, TileChildren, produce_children, produce_children_on};
use crate::production::BrickProducer;
use crate::structure::{NodeKey, Voxel};

/// The default budget: 1 GiB of decoded tiles.
pub const DEFAULT_RAM_TIER_BYTES: u64 = 1 << 30;

/// Bytes a tile entry is charged besides its voxels (the key, the children's headers and
/// the cache's own bookkeeping, rounded up).
const ENTRY_OVERHEAD: u64 = 256;

static NEXT_VOLUME_KEY: AtomicU64 = AtomicU64::new(1);

/// A key no other volume of this process has had.
pub fn next_volume_key() -> u64 {
    NEXT_VOLUME_KEY.fetch_add(1, Ordering::Relaxed)
}

/// Counters of a tier since it was made, and what it holds now.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct RamTierStats {
    /// Tiles served from RAM.
    pub hits: u64,
    /// Tiles the producer had to make (the tier held no copy).
    pub misses: u64,
    /// Tiles dropped to stay within the budget.
    pub evicted: u64,
    /// Bytes held now (voxels and entry overhead).
    pub bytes: u64,
    /// Tiles held now.
    pub tiles: u64,
    /// The byte budget.
    pub budget: u64,
}

struct Inner {
    cache: Option<moka::sync::Cache<(u64, NodeKey), TileChildren>>,
    budget: u64,
    hits: AtomicU64,
    misses: AtomicU64,
    evicted: Arc<AtomicU64>,
}

/// A shared, thread-safe tier of decoded tiles with a byte budget (a Bevy resource; clones
/// share one cache).
#[derive(Clone, bevy::prelude::Resource)]
pub struct RamTier(Arc<Inner>);

impl Default for RamTier {
    fn default() -> Self {
        RamTier::new(DEFAULT_RAM_TIER_BYTES)
    }
}

/// Bytes a tile is charged (a voxel buffer shared by instanced children once).
pub fn tile_bytes(children: &TileChildren) -> u64 {
    let mut seen: Vec<*const Voxel> = Vec::with_capacity(children.len());
    let mut voxels = 0u64;
    for (_, b) in children.iter() {
        if !seen.contains(&b.as_ptr()) {
            seen.push(b.as_ptr());
            voxels += std::mem::size_of_val(b.as_slice()) as u64;
        }
    }
    voxels + ENTRY_OVERHEAD + children.len() as u64 * 32
}

impl RamTier {
    /// A tier holding at most `budget` bytes; 0 holds nothing (every request is a miss).
    pub fn new(budget: u64) -> Self {
        let evicted = Arc::new(AtomicU64::new(0));
        let cache = (budget > 0).then(|| {
            let count = evicted.clone();
            moka::sync::Cache::builder()
                .max_capacity(budget)
                .eviction_policy(EvictionPolicy::lru())
                .weigher(|_, v: &TileChildren| tile_bytes(v).min(u32::MAX as u64) as u32)
                .eviction_listener(move |_, _, cause| {
                    if cause.was_evicted() {
                        count.fetch_add(1, Ordering::Relaxed);
                    }
                })
                .build()
        });
        RamTier(Arc::new(Inner { cache, budget, hits: AtomicU64::new(0), misses: AtomicU64::new(0), evicted }))
    }

    pub fn budget(&self) -> u64 {
        self.0.budget
    }

    /// The tile of `parent` of volume `volume`, if held (and marks it recently used).
    pub fn get(&self, volume: u64, parent: NodeKey) -> Option<TileChildren> {
        let got = self.0.cache.as_ref().and_then(|c| c.get(&(volume, parent)));
        let counter = if got.is_some() { &self.0.hits } else { &self.0.misses };
        counter.fetch_add(1, Ordering::Relaxed);
        got
    }

    /// Keeps a tile; a tile larger than the whole budget is not kept. The evictions it
    /// causes run at once: moka batches them otherwise, and the tiles waiting for them stay
    /// alive (40 of 40 in `tests/ram_tier.rs`'s tier with room for 3). With the Menger
    /// sponge's tiles of up to 20 distinct bricks (7.8 MB) the CPU soak's default scene held
    /// about 60 MB over the tier's 16 MB that way (resident memory 47 → 165 MiB; 50 → 98 MiB
    /// with the evictions run here). Two rounds of maintenance: the first applies the
    /// insertion, the second drops what it evicted (one round left 5 of the 40 alive).
    pub fn insert(&self, volume: u64, parent: NodeKey, children: TileChildren) {
        if let Some(c) = &self.0.cache
            && tile_bytes(&children) <= self.0.budget
        {
            c.insert((volume, parent), children);
            c.run_pending_tasks();
            c.run_pending_tasks();
        }
    }

    /// Drops every tile of `volume` (its producer is gone).
    pub fn forget(&self, volume: u64) {
        if let Some(c) = &self.0.cache {
            // Bounded by the tier's size; only called when a volume leaves.
            let keys: Vec<_> = c.iter().map(|(k, _)| *k).filter(|k| k.0 == volume).collect();
            for k in keys {
                c.invalidate(&k);
            }
        }
    }

    /// The counters, after the cache's pending evictions have run (so `bytes ≤ budget`).
    pub fn stats(&self) -> RamTierStats {
        let (bytes, tiles) = match &self.0.cache {
            Some(c) => {
                c.run_pending_tasks();
                (c.weighted_size(), c.entry_count())
            }
            None => (0, 0),
        };
        RamTierStats {
            hits: self.0.hits.load(Ordering::Relaxed),
            misses: self.0.misses.load(Ordering::Relaxed),
            evicted: self.0.evicted.load(Ordering::Relaxed),
            bytes,
            tiles,
            budget: self.0.budget,
        }
    }
}

/// The children of `parent_key` for volume `volume`: from the tier when it holds them,
/// otherwise from the producer (then kept). With `gpu`, tiles whose bricks the producer's
/// GPU twin writes are classified only and skip the tier ([`produce_children_on`]).
pub fn produce_tile(tier: &RamTier, volume: u64, producer: &dyn BrickProducer, parent: u32, parent_key: NodeKey, gpu: bool) -> ProducedTile {
    if gpu && producer.gpu_kernel().is_some_and(|k| k.reproduces(parent_key.level + 1)) {
        return produce_children_on(producer, parent, parent_key, gpu);
    }
    if let Some(children) = tier.get(volume, parent_key) {
        return ProducedTile { parent, parent_key, children, from_ram: true, failed: None };
    }
    let tile = produce_children(producer, parent, parent_key);
    if tile.failed.is_none() {
        tier.insert(volume, parent_key, tile.children.clone());
    }
    tile
}
