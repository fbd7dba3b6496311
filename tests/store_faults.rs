//! Faults of a store's reads and writes (issue 17 §6, testing.md F3), on the brain scan
//! imported into a store read through an injected storage layer:
//!
//! * an **outage** (every chunk read fails for a while): the failed tiles are tried again
//!   with backoff, nothing is given up within the outage, and once reads recover the stream
//!   converges to the healthy store's picture, bit for bit;
//! * a level that **fails for good**: its tiles are given up after
//!   `MAX_TILE_ATTEMPTS` attempts, counted, drawn coarser, and never read again;
//! * **slow reads** through the Bevy stages (lavapipe in CI): reads run on the producer
//!   threads, so no frame waits for one;
//! * a **write error** during `gigavoxels import` (the file-size limit, `ulimit -f`, makes
//!   the kernel refuse a write as a full disk does): a clear error and no store left behind.

mod common;

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use gigavoxels::cache::retry::MAX_TILE_ATTEMPTS;
use gigavoxels::cache::stream::stream_cpu;
use gigavoxels::cache::{FeedbackMode, RamTier, StreamFrame, StreamedVolume};
use gigavoxels::reference::image::Image;
use gigavoxels::scene::{ProducerDesc, SceneDesc, StoreDesc};
use gigavoxels::store::{StoreLayout, StoreVolume};
use zarrs::storage::byte_range::ByteRangeIterator;
use zarrs::storage::{MaybeBytes, MaybeBytesIterator, ReadableStorageTraits, StorageError, StoreKey};

/// A store's storage with injected faults: a delay per chunk read, an outage of every chunk
/// read, and keys that fail for good. Metadata always reads.
struct Flaky {
    inner: Arc<dyn ReadableStorageTraits>,
    delay_ms: AtomicU64,
    down: AtomicBool,
    /// Keys starting with one of these fail for good.
    broken: Mutex<Vec<String>>,
    broken_reads: AtomicU64,
    chunk_reads: AtomicU64,
}

impl Flaky {
    fn new(root: &Path) -> Arc<Flaky> {
        Arc::new(Flaky {
            inner: Arc::new(zarrs::filesystem::FilesystemStore::new(root).unwrap()),
            delay_ms: 0.into(),
            down: false.into(),
            broken: Mutex::new(Vec::new()),
            broken_reads: 0.into(),
            chunk_reads: 0.into(),
        })
    }

    fn gate(&self, key: &StoreKey) -> Result<(), StorageError> {
        let k = key.as_str();
        if k.ends_with("zarr.json") || k.ends_with(".zattrs") || k.ends_with(".zarray") || k.ends_with(".zgroup") {
            return Ok(());
        }
        self.chunk_reads.fetch_add(1, Ordering::Relaxed);
        let delay = self.delay_ms.load(Ordering::Relaxed);
        if delay > 0 {
            std::thread::sleep(Duration::from_millis(delay));
        }
        let fail = |why: &str| Err(StorageError::IOError(Arc::new(std::io::Error::other(format!("{why} reading {k} (injected)")))));
        if self.broken.lock().unwrap().iter().any(|b| k.starts_with(b.as_str())) {
            self.broken_reads.fetch_add(1, Ordering::Relaxed);
            return fail("a bad sector");
        }
        if self.down.load(Ordering::Relaxed) {
            return fail("the store is unreachable");
        }
        Ok(())
    }
}

impl ReadableStorageTraits for Flaky {
    fn get(&self, key: &StoreKey) -> Result<MaybeBytes, StorageError> {
        self.gate(key)?;
        self.inner.get(key)
    }
    fn get_partial_many<'a>(&'a self, key: &StoreKey, byte_ranges: ByteRangeIterator<'a>) -> Result<MaybeBytesIterator<'a>, StorageError> {
        self.gate(key)?;
        self.inner.get_partial_many(key, byte_ranges)
    }
    fn size_key(&self, key: &StoreKey) -> Result<Option<u64>, StorageError> {
        self.gate(key)?;
        self.inner.size_key(key)
    }
    fn supports_get_partial(&self) -> bool {
        self.inner.supports_get_partial()
    }
}

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("gv-faults-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// The brain scene drawing the brain scan from a store (imported into `dir`).
fn brain_on_store(dir: &Path) -> (SceneDesc, PathBuf) {
    let (mut desc, out) = common::brain_store(dir);
    desc.volumes[0].producer = ProducerDesc::Store(StoreDesc { path: out.clone(), ..StoreDesc::default() });
    (desc, out)
}

/// The scene's volume, read through `storage` (placed and classified as the scene says).
fn streamed_through(desc: &SceneDesc, root: &Path, storage: Arc<Flaky>) -> Vec<StreamedVolume> {
    let like = gigavoxels::scene::load::stream_scene(desc, Path::new(".")).unwrap().remove(0);
    let volume = StoreVolume::from_layout(StoreLayout::open_storage(root, storage).unwrap()).unwrap();
    let mut v =
        StreamedVolume::new(Arc::new(volume), like.world_from_volume, desc.streaming.pool).unwrap().with_ram_tier(RamTier::new(desc.streaming.ram_tier_bytes));
    v.placement = like.placement;
    v.transfer = like.transfer.clone();
    vec![v]
}

fn run(volumes: &mut [StreamedVolume], desc: &SceneDesc, frames: u32) -> (Image, Vec<StreamFrame>) {
    stream_cpu(volumes, &desc.camera, &desc.settings, &desc.streaming, FeedbackMode::UsageStamps, frames, 0)
}

/// Frames until nothing is requested or waits for a retry (two quiet frames in a row).
fn converge(volumes: &mut [StreamedVolume], desc: &SceneDesc, max: u32) -> (Image, Vec<StreamFrame>, bool) {
    let mut all = Vec::new();
    let mut quiet = 0;
    let mut image = None;
    while all.len() < max as usize {
        let (img, frames) = run(volumes, desc, 1);
        image = Some(img);
        quiet = if frames.iter().all(|f| f.requests == 0 && f.retrying == 0) { quiet + 1 } else { 0 };
        all.extend(frames);
        if quiet >= 2 {
            break;
        }
    }
    (image.expect("a frame"), all, quiet >= 2)
}

fn sum(frames: &[StreamFrame], f: impl Fn(&StreamFrame) -> u64) -> u64 {
    frames.iter().map(f).sum()
}

#[test]
fn an_outage_is_retried_and_the_stream_converges_once_reads_recover() {
    let dir = scratch("outage");
    let (desc, root) = brain_on_store(&dir);
    let mut healthy = streamed_through(&desc, &root, Flaky::new(&root));
    let (want, frames, done) = converge(&mut healthy, &desc, 200);
    assert!(done, "the healthy store did not converge in 200 frames");
    let healthy_frames = frames.len();

    let flaky = Flaky::new(&root);
    let mut volumes = streamed_through(&desc, &root, flaky.clone());
    flaky.down.store(true, Ordering::Relaxed);
    let (image, during) = run(&mut volumes, &desc, 20);
    let (retried, failed) = (sum(&during, |f| f.retried), sum(&during, |f| f.failed));
    println!("outage of 20 frames: {retried} failed attempts to retry, {failed} given up, {} waiting at its end", during.last().unwrap().retrying);
    assert!(retried > 0, "reads failed during the outage, so tiles must wait for a retry");
    assert_eq!(failed, 0, "20 frames of outage are within the retry window: nothing may be given up");
    assert!(during.last().unwrap().retrying > 0);
    assert!(image.pixels.iter().all(|p| p.iter().all(|c| c.is_finite())));

    flaky.down.store(false, Ordering::Relaxed);
    let (image, after, done) = converge(&mut volumes, &desc, 200);
    println!("after the outage: converged in {} frames (healthy: {healthy_frames}), {} given up", after.len(), sum(&after, |f| f.failed));
    assert!(done, "the stream did not converge after reads recovered");
    assert_eq!(sum(&after, |f| f.failed), 0);
    assert!(image.pixels == want.pixels, "once reads recover the picture must be the healthy store's");
    volumes[0].cache.check().unwrap();
}

#[test]
fn a_level_that_fails_for_good_is_given_up_and_not_read_again() {
    let dir = scratch("broken");
    let (mut desc, root) = brain_on_store(&dir);
    // Close to the data, so the finest level (dataset 0) is asked for.
    desc.camera.position = [-0.23, -0.32, 0.25];
    desc.camera.look_at = [-0.23, -0.32, -0.35];
    // The rays' own requests only: a chained request (a guess) whose read fails is held back
    // like any other, but the rays may never ask for that tile again, so it is retried fewer
    // than MAX_TILE_ATTEMPTS times and never given up, and the counters below could not tell
    // its attempts from those of the given-up tiles (measured with 2 chained levels: 129
    // retried attempts for 30 tiles given up, 9 more than 30·3).
    desc.streaming.chain_levels = 0;
    let flaky = Flaky::new(&root);
    let mut volumes = streamed_through(&desc, &root, flaky.clone());
    flaky.broken.lock().unwrap().push("0/c/".into());
    let (image, frames, done) = converge(&mut volumes, &desc, 300);
    let (retried, failed) = (sum(&frames, |f| f.retried), sum(&frames, |f| f.failed));
    println!(
        "dataset 0 broken: {failed} tiles given up after {retried} retried attempts, settled after {} frames; {} broken reads",
        frames.len(),
        flaky.broken_reads.load(Ordering::Relaxed)
    );
    assert!(done, "the stream must settle with the broken tiles given up");
    assert!(failed > 0, "the finest level's tiles must fail");
    assert_eq!(retried, failed * (MAX_TILE_ATTEMPTS as u64 - 1), "each given-up tile is tried exactly MAX_TILE_ATTEMPTS times");
    assert!(image.pixels.iter().all(|p| p.iter().all(|c| c.is_finite())));
    let reads = flaky.broken_reads.load(Ordering::Relaxed);
    let (_, later) = run(&mut volumes, &desc, 30);
    assert_eq!(flaky.broken_reads.load(Ordering::Relaxed), reads, "a read that failed for good must not be tried again");
    assert!(later.iter().all(|f| f.requests == 0 && f.retrying == 0 && f.failed == 0));
    volumes[0].cache.check().unwrap();
}

/// The per-read delay of the slow store, milliseconds: a tile takes at least one read, so a
/// frame that waited for one would take at least this long (lavapipe draws this view in
/// about 45 ms).
const SLOW_MS: u64 = 200;

#[test]
fn gpu_frames_do_not_wait_for_slow_reads() {
    use gigavoxels::components::{Residency, VolumeProducer, VoxelVolume};
    use gigavoxels::headless::{GpuOptions, HeadlessSession};
    let dir = scratch("slow");
    let (desc, root) = brain_on_store(&dir);
    let flaky = Flaky::new(&root);
    let volume: Arc<dyn gigavoxels::production::BrickProducer> =
        Arc::new(StoreVolume::from_layout(StoreLayout::open_storage(&root, flaky.clone()).unwrap()).unwrap());
    flaky.delay_ms.store(SLOW_MS, Ordering::Relaxed);
    let opts = GpuOptions { residency: Residency::Streaming(desc.streaming), ..GpuOptions::default() };
    let mut session = HeadlessSession::new(&desc, &opts, |world| {
        let e = world.query_filtered::<bevy::prelude::Entity, bevy::prelude::With<VoxelVolume>>().single(world).expect("one volume");
        world.entity_mut(e).insert(VolumeProducer { producer: volume.clone(), transfer: None });
    })
    .expect("a GPU adapter (lavapipe in CI)");
    let converged = session.converge(1000).unwrap();
    let image = session.capture().unwrap();
    // The first frames compile pipelines; after them, every frame with reads in flight.
    let mut streaming_ms: Vec<f64> = converged.wall_ms.iter().zip(&session.stream).skip(5).filter(|(_, st)| st.in_flight > 0).map(|(ms, _)| *ms).collect();
    streaming_ms.sort_by(f64::total_cmp);
    let p = |q: f64| streaming_ms.get(((streaming_ms.len() as f64 - 1.0) * q) as usize).copied().unwrap_or(f64::NAN);
    let reads = flaky.chunk_reads.load(Ordering::Relaxed);
    println!(
        "{} ({SLOW_MS} ms per read, {reads} reads): {} frames with reads in flight, wall median {:.1} ms, p90 {:.1} ms, max {:.1} ms; converged at {:?}",
        session.adapter,
        streaming_ms.len(),
        p(0.5),
        p(0.9),
        p(1.0),
        converged.converged_at
    );
    assert!(streaming_ms.len() >= 5, "the slow store must keep reads in flight over several frames");
    assert!(p(0.9) < SLOW_MS as f64, "frames waited for reads: p90 {:.1} ms ≥ one read ({SLOW_MS} ms)", p(0.9));
    assert!(converged.converged_at.is_some(), "the slow store must still converge");
    // The picture is the healthy store's (the CPU twin's stream of it).
    let mut healthy = gigavoxels::scene::load::stream_scene(&desc, Path::new(".")).unwrap();
    let (want, _, done) = converge(&mut healthy, &desc, 200);
    assert!(done);
    let (mean, _) = common::flip(&want, &image);
    println!("FLIP against the CPU twin's healthy stream: {mean:.4}");
    assert!(mean <= 0.01, "FLIP {mean}");
}

/// A write the kernel refuses midway (`ulimit -f` sets the file-size limit; with SIGXFSZ
/// ignored the write fails with EFBIG, as a full disk fails with ENOSPC): the import ends
/// with an error naming the store and the cause, and leaves nothing that opens.
#[test]
fn an_import_whose_writes_fail_leaves_no_store() {
    let dir = scratch("write");
    let out = dir.join("full.zarr");
    let bin = env!("CARGO_BIN_EXE_gigavoxels");
    let output = std::process::Command::new("sh")
        .arg("-c")
        .arg("trap '' XFSZ; ulimit -f 64; exec \"$0\" \"$@\"")
        .arg(bin)
        .args(["import", "--from-scene", "cloud", "--level", "4", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr);
    println!("exit {:?}: {}", output.status.code(), stderr.trim());
    assert!(!output.status.success(), "an import past the file-size limit must fail");
    assert!(stderr.contains("full.zarr") && stderr.contains("File too large"), "the error must name the store and the cause: {stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert!(!out.exists() && !dir.join("full.zarr.partial").exists(), "a failed import must leave nothing behind");
    assert!(StoreVolume::open(&out).is_err());
}
