//! The RAM tier (issue 17, paper §3): decoded tiles kept in system memory between the
//! producers and the GPU pools. A tile the GPU pools evicted comes back from RAM, not from
//! its producer, in the CPU twin's loop and through the Bevy stages on the GPU; the tier
//! stays within its byte budget, dropping the least recently used.

use std::collections::HashSet;
use std::path::Path;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};

use gigavoxels::cache::stream::stream_cpu;
use gigavoxels::cache::{FeedbackMode, RamTier, StreamedVolume, StreamingConfig, produce_children, produce_tile};
use gigavoxels::production::{BrickProducer, Produced, VolumeInfo};
use gigavoxels::reference::image::Image;
use gigavoxels::scene::load::stream_scene;
use gigavoxels::scene::{SceneDesc, builtin};
use gigavoxels::structure::{NodeKey, TreeLimits, Voxel};

/// A producer that counts the bricks it is asked for and remembers their keys.
struct Counting {
    inner: Arc<dyn BrickProducer>,
    calls: AtomicU64,
    keys: Mutex<Vec<NodeKey>>,
}

impl BrickProducer for Counting {
    fn info(&self) -> VolumeInfo {
        self.inner.info()
    }
    fn produce(&self, key: NodeKey, brick: &mut [Voxel]) -> Produced {
        self.calls.fetch_add(1, Ordering::Relaxed);
        self.keys.lock().unwrap().push(key);
        self.inner.produce(key, brick)
    }
    fn brick_instance(&self, key: NodeKey) -> Option<u64> {
        self.inner.brick_instance(key)
    }
    fn sample_f64(&self, p: [f64; 3]) -> [f64; 4] {
        self.inner.sample_f64(p)
    }
    fn name(&self) -> String {
        self.inner.name()
    }
}

/// The budget binds the memory the tier keeps alive, not only what it reports: after every
/// insertion of 40 tiles into a tier with room for three, at most three of them are still
/// alive anywhere (each is held by the tier alone once inserted). Before the insertion ran
/// the evictions it causes, moka's batched maintenance kept up to every tile inserted since
/// its last run alive, while its reported size, which runs them first, stayed within budget.
#[test]
fn tier_keeps_no_more_tiles_alive_than_its_budget() {
    let desc = cloud(16);
    let volumes = stream_scene(&desc, Path::new(".")).unwrap();
    let producer = volumes[0].producer.clone();
    let root = NodeKey { level: 0, coord: [0, 0, 0] };
    let one = gigavoxels::cache::ram_tier::tile_bytes(&produce_children(producer.as_ref(), 0, root).children);
    let tier = RamTier::new(3 * one + one / 2);
    let mut alive: Vec<std::sync::Weak<[(Produced, Arc<Vec<Voxel>>)]>> = Vec::new();
    let mut worst = 0;
    for i in 0..40u64 {
        let tile = produce_children(producer.as_ref(), 0, root).children;
        alive.push(Arc::downgrade(&tile));
        tier.insert(7, NodeKey { level: 6, coord: [i, 0, 0] }, tile);
        worst = worst.max(alive.iter().filter(|w| w.strong_count() > 0).count());
    }
    println!("at most {worst} of 40 tiles alive in a tier with room for 3");
    assert!(worst <= 3, "{worst} tiles kept alive by a tier with room for 3");
}

fn cloud(size: u32) -> SceneDesc {
    let mut d = builtin::scene("cloud").unwrap();
    d.settings.width = size;
    d.settings.height = size;
    d
}

/// The children of the cloud's root and of its first child, as tiles.
fn keys() -> Vec<NodeKey> {
    let root = NodeKey { level: 0, coord: [0, 0, 0] };
    (0..8u32).map(|c| root.child(2, [c & 1, (c >> 1) & 1, c >> 2])).chain([root]).collect()
}

/// Least recently used first, within the byte budget: with room for three tiles, a fourth
/// evicts the one not read since, and the bytes never exceed the budget.
#[test]
fn tier_keeps_the_recently_used_tiles_within_its_budget() {
    let desc = cloud(16);
    let volumes = stream_scene(&desc, Path::new(".")).unwrap();
    let producer = volumes[0].producer.clone();
    let ks = keys();
    let one = gigavoxels::cache::ram_tier::tile_bytes(&produce_children(producer.as_ref(), 0, ks[0]).children);
    let tier = RamTier::new(3 * one + one / 2);
    let fill = |k: NodeKey| produce_tile(&tier, 7, producer.as_ref(), 0, k, false);
    for &k in &ks[..3] {
        assert!(!fill(k).from_ram, "a first request cannot come from RAM");
    }
    assert_eq!(tier.stats().tiles, 3);
    // Read the first two again: the third is now the least recently used.
    assert!(fill(ks[0]).from_ram && fill(ks[1]).from_ram);
    tier.stats();
    fill(ks[3]);
    let st = tier.stats();
    println!("tier after a fourth tile: {st:?} (one tile {one} B)");
    assert!(st.bytes <= st.budget, "{} B held over the {} B budget", st.bytes, st.budget);
    assert_eq!(st.tiles, 3);
    assert_eq!(st.evicted, 1);
    assert!(tier.get(7, ks[2]).is_none(), "the least recently used tile must have left");
    assert!(tier.get(7, ks[0]).is_some() && tier.get(7, ks[3]).is_some());
    // The voxels served are the producer's, bit for bit.
    let fresh = produce_children(producer.as_ref(), 0, ks[0]);
    let served = fill(ks[0]);
    assert!(served.from_ram);
    for ((a, va), (b, vb)) in fresh.children.iter().zip(served.children.iter()) {
        assert_eq!(a, b);
        assert!(va.iter().zip(vb.iter()).all(|(x, y)| x.map(f32::to_bits) == y.map(f32::to_bits)));
    }
    // Another volume's key misses; a tier of 0 bytes keeps nothing.
    assert!(tier.get(8, ks[0]).is_none());
    let off = RamTier::new(0);
    produce_tile(&off, 7, producer.as_ref(), 0, ks[0], false);
    assert!(!produce_tile(&off, 7, producer.as_ref(), 0, ks[0], false).from_ram);
    assert_eq!(off.stats().bytes, 0);
}

/// Streams a still camera until the rays ask for nothing (3 quiet frames), at most 200 frames.
fn settle(volumes: &mut [StreamedVolume], desc: &SceneDesc) -> (Image, Vec<gigavoxels::cache::StreamFrame>) {
    let mut all = Vec::new();
    for _ in 0..20 {
        let (image, frames) = stream_cpu(volumes, &desc.camera, &desc.settings, &desc.streaming, FeedbackMode::UsageStamps, 10, 1);
        all.extend(frames);
        if all.iter().rev().take(3).all(|f| f.requests == 0 && f.produced == 0 && f.lod_settled) {
            return (image, all);
        }
    }
    panic!("did not settle in 200 frames");
}

/// Resident tiles and bricks a view settles on with pools that hold everything.
fn working_set(desc: &SceneDesc) -> (u32, u32) {
    let mut volumes = stream_scene(desc, Path::new(".")).unwrap();
    settle(&mut volumes, desc);
    (volumes[0].cache.resident_tiles(), volumes[0].cache.resident_bricks())
}

struct Path3 {
    first: Image,
    back: Image,
    /// Producer calls while returning to the first view for bricks produced before (on the
    /// first visit or away): each is an evicted tile that did not come back from RAM. Other
    /// calls are bricks no view asked for before (chained guesses can differ between visits:
    /// the pools are full on the return, and the hit-rate gate is in another state).
    reproduced_back: u64,
    /// RAM hits on the return.
    hits_back: u64,
    evicted_away: u64,
}

/// Close-ups of opposite sides of the cloud (their working sets share only the coarse
/// levels), streamed with pools that hold each view but not both and a RAM tier of `ram`
/// bytes; the pools are measured from each view's working set with large pools.
fn opposite_close_ups(ram: u64) -> (SceneDesc, SceneDesc, TreeLimits) {
    let (mut a, mut b) = (cloud(32), cloud(32));
    a.camera.position = [0.45, 0.0, 0.75];
    a.camera.look_at = [0.45, 0.0, 0.0];
    b.camera.position = [-0.45, 0.0, 0.75];
    b.camera.look_at = [-0.45, 0.0, 0.0];
    let big = StreamingConfig { pool: TreeLimits { node_tiles: 4096, brick_slots: 4096 }, ..StreamingConfig::default() };
    (a.streaming, b.streaming) = (big, big);
    let ((ta, ba), (tb, bb)) = (working_set(&a), working_set(&b));
    let pool = TreeLimits { node_tiles: ta.max(tb) + 2, brick_slots: ba.max(bb) + 16 };
    // Deterministic: a frame over its time budget would drop chained guesses depending on
    // the machine's load, and the visits would then produce different bricks.
    let config = StreamingConfig { pool, ram_tier_bytes: ram, deterministic: true, ..StreamingConfig::default() };
    (a.streaming, b.streaming) = (config, config);
    (a, b, pool)
}

/// Close-up A, then a close-up B of the other side that evicts part of A, then A again.
fn a_b_a(ram: u64) -> Path3 {
    let (a, b, pool) = opposite_close_ups(ram);
    let mut volumes = stream_scene(&a, Path::new(".")).unwrap();
    let counting = Arc::new(Counting { inner: volumes[0].producer.clone(), calls: AtomicU64::new(0), keys: Mutex::new(Vec::new()) });
    volumes[0].producer = counting.clone();
    let (first, _) = settle(&mut volumes, &a);
    let (_, away) = settle(&mut volumes, &b);
    let before = counting.calls.load(Ordering::Relaxed);
    let seen: HashSet<NodeKey> = counting.keys.lock().unwrap().iter().copied().collect();
    let (back, frames) = settle(&mut volumes, &a);
    let reproduced_back = counting.keys.lock().unwrap()[before as usize..].iter().filter(|k| seen.contains(k)).count() as u64;
    volumes[0].cache.check().unwrap();
    assert_eq!(volumes[0].lod.scale(), 1.0, "the pools hold each view: no LOD coarsening");
    let evicted_away = away.iter().map(|f| f.evicted).sum();
    println!(
        "ram {ram} B: pools {pool:?} (each view fits, both do not); away evicted {evicted_away} tiles; back: {} producer calls ({reproduced_back} for bricks made before), {} RAM hits, {} misses; tier {:?}",
        counting.calls.load(Ordering::Relaxed) - before,
        frames.iter().map(|f| f.ram_hits).sum::<u64>(),
        frames.iter().map(|f| f.ram_misses).sum::<u64>(),
        volumes[0].ram.stats()
    );
    Path3 { first, back, reproduced_back, hits_back: frames.iter().map(|f| f.ram_hits).sum(), evicted_away }
}

/// The GPU pools evict part of view A while the camera looks elsewhere; back at A, every
/// tile comes from the RAM tier: the producer is not called once for a brick it made before,
/// and the picture is the first visit's bit for bit. Without the tier the same path calls the
/// producer again for bricks it made before.
#[test]
fn evicted_tiles_come_back_from_ram_not_from_the_producer() {
    let with = a_b_a(64 << 20);
    assert!(with.evicted_away > 0, "the close-up must evict part of the first view (the premise)");
    assert!(with.hits_back > 0, "returning must refill evicted tiles from RAM");
    assert_eq!(with.reproduced_back, 0, "a tile the GPU evicted must come back from RAM, not from the producer");
    let diff = with.first.pixels.iter().zip(&with.back.pixels).flat_map(|(a, b)| (0..4).map(move |c| (a[c] - b[c]).abs())).fold(0f32, f32::max);
    assert_eq!(diff, 0.0, "the picture after the return differs from the first visit by {diff}");
    let without = a_b_a(0);
    assert!(without.reproduced_back > 0, "without a tier the evicted tiles must be produced again");
}

/// The same path through the Bevy stages on the GPU (lavapipe in CI): back at A after B
/// evicted part of it, the production tasks take every tile from the RAM tier (hits, no
/// misses), and the picture converges again.
#[test]
fn bevy_stages_refill_evicted_tiles_from_ram() {
    use gigavoxels::components::Residency;
    use gigavoxels::headless::{GpuOptions, HeadlessSession};
    let (a, b, pool) = opposite_close_ups(64 << 20);
    let opts = GpuOptions { residency: Residency::Streaming(a.streaming), ..GpuOptions::default() };
    let mut session = HeadlessSession::new(&a, &opts, |_| {}).expect("a GPU adapter (lavapipe in CI)");
    let first = session.converge(150).unwrap();
    assert!(first.converged_at.is_some(), "A did not converge");
    session.set_view(&b.camera, &b.settings, FeedbackMode::UsageStamps);
    let at_b = session.stream.len();
    assert!(session.converge(150).unwrap().converged_at.is_some(), "B did not converge");
    let evicted: u64 = session.stream[at_b..].iter().map(|s| s.evicted).sum();
    session.set_view(&a.camera, &a.settings, FeedbackMode::UsageStamps);
    let at_back = session.stream.len();
    let back = session.converge(150).unwrap();
    let frames = &session.stream[at_back..];
    let (hits, misses): (u64, u64) = (frames.iter().map(|s| s.ram_hits).sum(), frames.iter().map(|s| s.ram_misses).sum());
    println!("GPU path: pools {pool:?}; B evicted {evicted} tiles; back at A: {hits} RAM hits, {misses} misses, converged {:?}", back.converged_at);
    assert!(evicted > 0, "B must evict part of A (the premise)");
    assert!(back.converged_at.is_some(), "A did not converge again");
    assert!(hits > 0, "evicted tiles must come back from the RAM tier");
    assert_eq!(misses, 0, "every tile A needs again was made before: none may go back to the producer");
    session.check_caches().unwrap();
}
