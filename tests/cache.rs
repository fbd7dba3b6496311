//! The streaming caches against naive models (issue 4, item 9): the LRU of slots, and the
//! cache manager under random use/request/insert sequences with its invariants checked
//! after every step — no slot in two places, parents resident, nothing used in the current
//! frame evicted, reference counts of instanced bricks exact.

mod common;

use std::collections::HashMap;

use gigavoxels::cache::{Insert, Lru, VolumeCache, produce_children};
use gigavoxels::production::BrickProducer;
use gigavoxels::production::menger::Menger;
use gigavoxels::production::noise::NoiseCloud;
use gigavoxels::structure::{TreeLimits, UpToLevel};
use proptest::prelude::*;

#[derive(Clone, Debug)]
enum Op {
    Alloc,
    Touch(u32),
    Free(u32),
    NextFrame,
}

fn ops() -> impl Strategy<Value = Vec<Op>> {
    prop::collection::vec(
        prop_oneof![3 => Just(Op::Alloc), 4 => (0u32..12).prop_map(Op::Touch), 1 => (0u32..12).prop_map(Op::Free), 2 => Just(Op::NextFrame)],
        1..200,
    )
}

proptest! {
    /// The O(1) list agrees with a model that orders used slots by (frame, touch sequence).
    #[test]
    fn lru_matches_naive_model(ops in ops()) {
        let cap = 12u32;
        let mut lru = Lru::new(cap);
        let mut model: HashMap<u32, (u64, u64)> = HashMap::new();
        let (mut frame, mut seq) = (1u64, 0u64);
        for op in ops {
            seq += 1;
            match op {
                Op::Alloc => {
                    let got = lru.alloc(frame);
                    prop_assert_eq!(got.is_some(), model.len() < cap as usize);
                    if let Some(s) = got {
                        prop_assert!(!model.contains_key(&s), "slot {} handed out twice", s);
                        model.insert(s, (frame, seq));
                    }
                }
                Op::Touch(s) => {
                    lru.touch(s, frame);
                    if let Some(e) = model.get_mut(&s) {
                        *e = (frame, seq);
                    }
                }
                Op::Free(s) => {
                    lru.free(s);
                    model.remove(&s);
                }
                Op::NextFrame => frame += 1,
            }
            prop_assert_eq!(lru.len() as usize, model.len());
            let mut expect: Vec<(u64, u64, u32)> = model.iter().map(|(s, (f, q))| (*f, *q, *s)).collect();
            expect.sort();
            let oldest_first: Vec<u32> = expect.iter().filter(|e| e.0 < frame).map(|e| e.2).collect();
            let candidates: Vec<u32> = lru.candidates(frame).collect();
            prop_assert_eq!(candidates, oldest_first);
            let recent: Vec<u32> = lru.iter_recent().collect();
            prop_assert_eq!(recent, expect.iter().rev().map(|e| e.2).collect::<Vec<_>>());
        }
    }
}

#[derive(Clone, Debug)]
enum CacheOp {
    /// Use `k` random resident tiles (and request a random node of each).
    Use(u8),
    /// Produce and insert up to `k` pending requests.
    Produce(u8),
    NextFrame,
}

fn cache_ops() -> impl Strategy<Value = Vec<CacheOp>> {
    prop::collection::vec(prop_oneof![4 => (1u8..6).prop_map(CacheOp::Use), 3 => (1u8..4).prop_map(CacheOp::Produce), 2 => Just(CacheOp::NextFrame)], 1..120)
}

/// Runs random sequences against a cache with tiny pools; checks the invariants each step
/// and that no tile or brick stamped in the current frame is ever evicted.
fn run_cache(producer: &dyn BrickProducer, limits: TreeLimits, ops: Vec<CacheOp>, seed: u64) -> Result<(), TestCaseError> {
    let mut rng = common::Rng(seed);
    let mut cache = VolumeCache::new(producer, limits).expect("cache");
    // Chained requests (their tiles take only free slots) mixed with the rays' ones.
    cache.set_chain_levels((seed % 3) as u32);
    let tl = producer.info().n.pow(3);
    let mut frame = 1u64;
    cache.begin_frame(frame);
    let mut pending: Vec<(u32, gigavoxels::structure::NodeKey)> = Vec::new();
    for op in ops {
        match op {
            CacheOp::Use(k) => {
                let resident: Vec<u32> = (0..limits.node_tiles).filter(|t| cache.is_tile_resident(*t)).collect();
                for _ in 0..k {
                    let t = resident[rng.below(resident.len() as u64) as usize];
                    let c = if t == 0 { 0 } else { rng.below(tl as u64) as u32 };
                    cache.touch_node(t * tl + c);
                    cache.request(t * tl + c);
                }
                cache.chain(Some(&UpToLevel(3)));
                pending.extend(cache.take_requests(4, producer, |_| 0.0));
            }
            CacheOp::Produce(k) => {
                for _ in 0..k.min(pending.len() as u8) {
                    let (node, key) = pending.remove(0);
                    let current: Vec<(u32, u64)> = (0..limits.node_tiles)
                        .filter(|t| cache.is_tile_resident(*t) && cache.tile_stamp(*t) >= cache.frame())
                        .map(|t| (t, cache.tile_stamp(t)))
                        .collect();
                    let current_bricks: Vec<u32> =
                        (0..limits.brick_slots).filter(|s| cache.is_brick_resident(*s) && cache.brick_stamp(*s) >= cache.frame()).collect();
                    let produced = produce_children(producer, node, key);
                    let result = cache.insert(&produced, producer);
                    for (t, _) in &current {
                        prop_assert!(cache.is_tile_resident(*t), "tile {} used this frame was evicted ({:?})", t, result);
                    }
                    for s in &current_bricks {
                        prop_assert!(cache.is_brick_resident(*s), "brick {} used this frame was evicted ({:?})", s, result);
                    }
                    if let Insert::Inserted { tile, .. } = result {
                        prop_assert_eq!(cache.tile_parent(tile), Some(node));
                    }
                }
            }
            CacheOp::NextFrame => {
                frame += 1;
                cache.begin_frame(frame);
            }
        }
        if let Err(e) = cache.check() {
            return Err(TestCaseError::fail(e));
        }
        prop_assert!(cache.resident_tiles() <= limits.node_tiles && cache.resident_bricks() <= limits.brick_slots);
    }
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, ..ProptestConfig::default() })]
    /// Octree of noise bricks, pools of 6 tiles and 30 bricks (a few tiles' worth).
    #[test]
    fn cache_invariants_noise(ops in cache_ops(), seed in any::<u64>()) {
        let cloud = NoiseCloud { m: 4, max_level: 4, octaves: 2, ..NoiseCloud::default() };
        run_cache(&cloud, TreeLimits { node_tiles: 6, brick_slots: 30 }, ops, seed)?;
    }

    /// 27-tree with one instanced brick per level: reference counts, never evicted while used.
    #[test]
    fn cache_invariants_menger(ops in cache_ops(), seed in any::<u64>()) {
        let sponge = Menger { max_level: 3, ..Menger::default() };
        run_cache(&sponge, TreeLimits { node_tiles: 4, brick_slots: 28 }, ops, seed)?;
    }
}

/// A cache of 3 tiles over a noise cloud with the root's children inserted (frame 1),
/// chaining `chain_levels`; returns it and the children's tile.
fn root_children(cloud: &NoiseCloud, chain_levels: u32) -> (VolumeCache, u32) {
    let mut cache = VolumeCache::new(cloud, TreeLimits { node_tiles: 3, brick_slots: 64 }).unwrap();
    cache.set_chain_levels(chain_levels);
    cache.begin_frame(1);
    cache.request(0);
    let (node, key) = cache.take_requests(8, cloud, |_| 0.0)[0];
    match cache.insert(&produce_children(cloud, node, key), cloud) {
        Insert::Inserted { tile, .. } => (cache, tile),
        other => panic!("root's children not inserted: {other:?}"),
    }
}

/// A full pool of current data refuses the insertion; once the frame moves on, the oldest
/// tile (with its subtree) makes room and its parent loses the pointer.
#[test]
fn full_pool_refuses_then_evicts_oldest() {
    let cloud = NoiseCloud { m: 4, max_level: 6, octaves: 2, ..NoiseCloud::default() };
    let (mut cache, tile) = root_children(&cloud, 0);
    // Subdivide the first brick child of the root.
    let child = (0..8).map(|c| tile * 8 + c).find(|i| cache.tree.nodes.get(*i).brick_slot().is_some()).expect("a brick child");
    cache.request(child);
    let (node, key) = cache.take_requests(8, &cloud, |_| 0.0)[0];
    let second = match cache.insert(&produce_children(&cloud, node, key), &cloud) {
        Insert::Inserted { tile, .. } => tile,
        other => panic!("{other:?}"),
    };
    // Pools hold 3 tiles, all used in frame 1: a third insertion must be refused.
    let other = (0..8).map(|c| tile * 8 + c).find(|i| *i != child && cache.tree.nodes.get(*i).brick_slot().is_some()).expect("another brick child");
    cache.request(other);
    let (node, key) = cache.take_requests(8, &cloud, |_| 0.0)[0];
    let produced = produce_children(&cloud, node, key);
    assert_eq!(cache.insert(&produced, &cloud), Insert::PoolFull);
    // Next frame only the root's children are used: the grandchildren tile goes.
    cache.begin_frame(2);
    cache.touch_tile(tile);
    cache.request(other);
    let (node, key) = cache.take_requests(8, &cloud, |_| 0.0)[0];
    let produced = produce_children(&cloud, node, key);
    match cache.insert(&produced, &cloud) {
        Insert::Inserted { tile: t, evicted_tiles, .. } => {
            assert_eq!(t, second, "the oldest tile's slot is reused");
            assert_eq!(evicted_tiles, 1);
        }
        other => panic!("{other:?}"),
    }
    assert_eq!(cache.tree.nodes.get(child).child_tile(), 0, "evicted tile's parent loses its pointer");
    cache.check().unwrap();
}

/// Stale results (parent evicted or already subdivided) are dropped, not inserted twice.
#[test]
fn stale_production_is_dropped() {
    let cloud = NoiseCloud { m: 4, max_level: 4, octaves: 2, ..NoiseCloud::default() };
    let mut cache = VolumeCache::new(&cloud, TreeLimits { node_tiles: 8, brick_slots: 64 }).unwrap();
    cache.begin_frame(1);
    cache.request(0);
    let (node, key) = cache.take_requests(8, &cloud, |_| 0.0)[0];
    let produced = produce_children(&cloud, node, key);
    assert!(matches!(cache.insert(&produced, &cloud), Insert::Inserted { .. }));
    assert_eq!(cache.insert(&produced, &cloud), Insert::Stale);
    cache.request(0); // already has children: not a valid request
    assert!(cache.take_requests(8, &cloud, |_| 0.0).is_empty());
    cache.check().unwrap();
}

/// Chained requests (`StreamingConfig::chain_levels`): the children of an inserted tile that
/// the LOD refines are requested without a ray asking, and their tiles take only free slots:
/// a chained request is taken only while the pools have room for it, one whose room a ray's
/// tile took meanwhile is dropped — never evicting, never counted as a refusal — and a ray's
/// request for one makes it the rays' (it may evict then).
#[test]
fn chained_tiles_take_only_free_slots() {
    let cloud = NoiseCloud { m: 4, max_level: 6, octaves: 2, ..NoiseCloud::default() };
    let (mut cache, tile) = root_children(&cloud, 2);
    let bricks = (0..8).filter(|c| cache.tree.nodes.get(tile * 8 + c).brick_slot().is_some()).count();
    assert!(bricks >= 2, "the test needs two brick children, found {bricks}");
    assert_eq!(cache.chain(Some(&UpToLevel(0))), 0, "a policy that refines nothing chains nothing");
    assert_eq!(cache.chain(Some(&UpToLevel(6))), 0, "each inserted tile chains once");
    let (mut cache, tile) = root_children(&cloud, 2);
    assert_eq!(cache.chain(Some(&UpToLevel(6))), bricks, "every brick child of the root is chained");
    assert_eq!(cache.chained(), bricks);
    // The first chained tile takes the last free tile slot.
    let (a, ka) = cache.take_requests(1, &cloud, |_| 0.0)[0];
    assert!(matches!(cache.insert(&produce_children(&cloud, a, ka), &cloud), Insert::Inserted { .. }));
    assert_eq!(cache.chained(), bricks - 1, "chained requests over the cap wait");
    // The pools are full: a frame later nothing is protected, yet no chained request is
    // taken (it would be produced only to be dropped); they wait in the queue.
    cache.begin_frame(2);
    cache.touch_tile(tile);
    assert!(cache.take_requests(8, &cloud, |_| 0.0).is_empty(), "a chained request is taken only while the pools have free room");
    assert_eq!(cache.chained(), bricks - 1, "chained requests without room wait");
    cache.check().unwrap();

    // Another brick child of the root than `not`, for a ray to ask for.
    let other = |cache: &VolumeCache, not: u32| (0..8).map(|c| tile * 8 + c).find(|&i| i != not && cache.tree.nodes.get(i).brick_slot().is_some()).unwrap();
    // A chained request taken while there was room, whose room a ray's tile takes before it
    // is inserted, is dropped: it neither evicts nor counts as a refusal.
    let (mut cache, tile2) = root_children(&cloud, 2);
    assert_eq!(tile2, tile);
    cache.chain(Some(&UpToLevel(6)));
    let (b, kb) = cache.take_requests(1, &cloud, |_| 0.0)[0];
    let ray = other(&cache, b);
    cache.request(ray);
    let [(r, kr)] = cache.take_requests(8, &cloud, |_| 0.0)[..] else { panic!("only the ray's request fits the room left") };
    assert_eq!(r, ray);
    assert!(matches!(cache.insert(&produce_children(&cloud, r, kr), &cloud), Insert::Inserted { .. }));
    cache.begin_frame(2);
    cache.touch_tile(tile);
    let before = cache.counters;
    assert_eq!(cache.insert(&produce_children(&cloud, b, kb), &cloud), Insert::NoRoom);
    assert_eq!(
        (cache.counters.tiles_evicted, cache.counters.pool_full),
        (before.tiles_evicted, before.pool_full),
        "a chained tile neither evicts nor counts as a refusal"
    );
    assert_eq!(cache.counters.chained_dropped, before.chained_dropped + 1);
    cache.check().unwrap();

    // A chained request in production that a ray then asks for is the rays': it evicts.
    let (mut cache, _) = root_children(&cloud, 2);
    cache.chain(Some(&UpToLevel(6)));
    let (c, kc) = cache.take_requests(1, &cloud, |_| 0.0)[0];
    let ray = other(&cache, c);
    cache.request(ray);
    let [(r, kr)] = cache.take_requests(8, &cloud, |_| 0.0)[..] else { panic!("only the ray's request fits the room left") };
    assert!(matches!(cache.insert(&produce_children(&cloud, r, kr), &cloud), Insert::Inserted { .. }));
    cache.begin_frame(2);
    cache.touch_tile(tile);
    cache.request(c);
    match cache.insert(&produce_children(&cloud, c, kc), &cloud) {
        Insert::Inserted { evicted_tiles, .. } => assert_eq!(evicted_tiles, 1, "the rays' request evicts the unused tile"),
        other => panic!("a ray's request must be inserted: {other:?}"),
    }
    cache.check().unwrap();
}
