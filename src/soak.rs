//! `gigavoxels soak`: hours of play compressed into a camera path over every built-in scene,
//! with tiny pools and an upload cap of one tile per frame, so the LRU evicts all the time.
//!
//! The path ([`path_camera`]) orbits the scene, dollies into the volume and far out, jumps
//! between seeded random places inside and outside, and ends still at the scene's own view.
//! After every frame the soak checks the cache invariants of every volume (pointers name
//! resident slots, parents outlive children, reference counts exact: `VolumeCache::check`),
//! that nothing the frame's feedback used was evicted by that frame's insertions, and (CPU
//! twin) that no pixel is NaN. The close-ups do not fit the pools, so the LOD controller
//! (fault F4, `cache::lod_control`) coarsens them; the soak reports the largest scale. At the
//! end it lets the still camera converge — the scale back at 1, since that view fits — and
//! compares the picture with a preload of the same view (FLIP mean ≤ [`END_FLIP`]), and it
//! reports the process's resident memory at the start and the end.
//!
//! The GPU soak drives the Bevy stages in a `HeadlessSession` the same way; its pixels are
//! read only at the end (a capture per frame would double the frames, and the 8-bit
//! readback cannot show a NaN: the CPU twin checks those).

use std::collections::VecDeque;
use std::path::Path;

use bevy::math::DVec3;
use serde::Serialize;

use crate::bench::metrics::flip;
use crate::cache::stream::{StreamedVolume, apply_feedback, render_with_feedback};
use crate::cache::{FeedbackMode, RequestView, StreamingConfig, VolumeFeedback};
use crate::components::Residency;
use crate::headless::{GpuOptions, HeadlessSession};
use crate::reference::camera::Camera;
use crate::reference::image::Image;
use crate::reference::render::render_cpu;
use crate::scene::load::{build_scene, stream_scene};
use crate::scene::{SceneDesc, builtin};
use crate::structure::TreeLimits;

/// The tiny pools of the soak: the scenes' still views at the soak's size fit, the path's
/// close-ups do not, so the LRU keeps evicting. The views needed at most ~70 bricks at 32²
/// until the Menger sponge's bricks became one per level and apron mask
/// (`Menger::apron_mask`): the `menger_zoom` end view now takes 139 (preloaded, 32²), and
/// streamed it ended at LOD scale 4 with 128 slots and 2.8 with 160, so 192. The path
/// evicts less: over the CPU soak's 120 frames sphere 14 tiles, slab 0, cloud 21, brain 5,
/// bunny 23 (with 128: 24, 16, 28, 16, 32; the sponges' instanced bricks never left).
pub const SOAK_POOL: TreeLimits = TreeLimits { node_tiles: 256, brick_slots: 192 };
/// The converged end picture against a preload of the same view (the streaming tests' bound).
pub const END_FLIP: f64 = 0.01;
/// Frames before the start of the memory measurement.
pub const WARM_FRAMES: u32 = 30;
/// Frames the still camera at the end may take to converge.
const END_FRAMES: u32 = 200;

/// The camera of path frame `f` of `frames` around `base` (orbit, dolly in and out, seeded
/// jumps inside and outside the volumes, still at `base` for the last eighth).
pub fn path_camera(base: &Camera, f: u32, frames: u32) -> Camera {
    let t = f as f64 / frames.max(1) as f64;
    let target = DVec3::from(base.look_at);
    let offset = DVec3::from(base.position) - target;
    let dist = offset.length().max(1e-3);
    let dir = offset / dist;
    let orbit = |angle: f64, r: f64| {
        let (s, c) = angle.sin_cos();
        let d = DVec3::new(dir.x * c + dir.z * s, dir.y, -dir.x * s + dir.z * c);
        target + d * r
    };
    let position = if t < 0.25 {
        orbit(t / 0.25 * std::f64::consts::TAU, dist)
    } else if t < 0.45 {
        // Dolly: in to 0.1 of the distance (inside the volume), then out to 3×.
        let u = (t - 0.25) / 0.2;
        let r = if u < 0.5 { dist * (1.0 - 1.8 * u) } else { dist * (0.1 + 5.8 * (u - 0.5)) };
        target + dir * r
    } else if t < 0.7 {
        // Jumps every 8 frames to seeded places between 0.05× (inside) and 2× the distance.
        let k = (f / 8) as u64;
        let h = |i: u64| ((k.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ i.wrapping_mul(0xBF58_476D_1CE4_E5B9)) >> 11) as f64 / (1u64 << 53) as f64;
        let (a, b, r) = (h(1) * std::f64::consts::TAU, h(2) * 2.0 - 1.0, dist * (0.05 + 1.95 * h(3)));
        let s = (1.0 - b * b).sqrt();
        target + DVec3::new(s * a.cos(), b, s * a.sin()) * r
    } else if t < 0.875 {
        // Orbit inside, at 0.2 of the distance.
        orbit((t - 0.7) / 0.175 * std::f64::consts::TAU, 0.2 * dist)
    } else {
        DVec3::from(base.position)
    };
    Camera { position: position.to_array(), ..*base }
}

/// One scene's soak.
#[derive(Clone, Debug, Default, Serialize)]
pub struct SceneSoak {
    pub scene: String,
    pub frames: u32,
    /// Node tiles evicted along the path (with their subtrees).
    pub evicted: u64,
    pub produced: u64,
    /// Most bricks resident at once (all volumes).
    pub max_resident_bricks: u64,
    /// The largest LOD scale the pools forced along the path (fault F4), and the scale at
    /// the end (the still view fits the pools: 1).
    pub max_lod_scale: f32,
    pub end_lod_scale: f32,
    /// Frames the still camera took to converge at the end (`None`: not within the limit).
    pub end_converged_after: Option<u32>,
    /// FLIP mean / p95 of the end picture against a preload of the same view.
    pub end_flip: (f64, f64),
    /// Resident memory of the process after the first [`WARM_FRAMES`] frames (pipelines
    /// built, pools allocated) and at the end, bytes.
    pub rss_start: u64,
    pub rss_end: u64,
    /// Bytes of the CPU mirror of the pools when full (f32 bricks of every slot), and on the
    /// GPU soak the atlas's too (host memory on a software adapter): resident memory may
    /// grow by this much after the warm-up, as slots are first written.
    pub pool_bytes: u64,
    /// The RAM tier's budget ([`SOAK_RAM_TIER`]): it fills up too, by design.
    pub ram_tier_bytes: u64,
    /// What the RAM tier held at the end, and the tiles it served over the path.
    pub ram_tier_end: u64,
    pub ram_tier_hits: u64,
}

/// The soak's RAM tier: small, so the path's tiles cycle through it (its evictions are
/// soaked too) and its growth is a fixed, stated part of the memory bound.
pub const SOAK_RAM_TIER: u64 = 16 << 20;

/// The CPU mirror's bytes of `volumes`' pools at full capacity.
fn pool_bytes<'a>(caches: impl Iterator<Item = &'a crate::cache::VolumeCache>) -> u64 {
    caches
        .map(|c| {
            let (tiles, slots) = c.capacity();
            slots as u64 * c.info().brick_len() as u64 * 16 + tiles as u64 * c.info().n.pow(3) as u64 * (8 + 16)
        })
        .sum()
}

/// Resident-memory growth allowed from the end of the warm-up to the end of a scene's soak,
/// beyond the CPU mirror of the pools filling up ([`SceneSoak::pool_bytes`]): 32 MiB.
pub const MEMORY_BOUND: u64 = 32 << 20;

impl SceneSoak {
    /// The end checks: the still view converged, its picture matches the preload (FLIP mean
    /// ≤ [`END_FLIP`]), resident memory within the pools' and the RAM tier's growth +
    /// [`MEMORY_BOUND`], the tier within its budget.
    pub fn verdict(&self) -> Result<(), String> {
        let mib = |b: u64| b as f64 / (1u64 << 20) as f64;
        if self.end_converged_after.is_none() {
            return Err(format!("{}: the still end view did not converge", self.scene));
        }
        if self.end_lod_scale != 1.0 {
            return Err(format!("{}: the still end view, which fits the pools, ended at LOD scale {}", self.scene, self.end_lod_scale));
        }
        if self.end_flip.0 > END_FLIP {
            return Err(format!("{}: end picture vs preload FLIP mean {:.4} > {END_FLIP}", self.scene, self.end_flip.0));
        }
        if self.ram_tier_end > self.ram_tier_bytes {
            return Err(format!("{}: the RAM tier holds {:.1} MiB over its {:.1} MiB budget", self.scene, mib(self.ram_tier_end), mib(self.ram_tier_bytes)));
        }
        if self.rss_end > self.rss_start + self.pool_bytes + self.ram_tier_bytes + MEMORY_BOUND {
            return Err(format!(
                "{}: resident memory {:.1} → {:.1} MiB (pools {:.1} MiB, RAM tier {:.1} MiB)",
                self.scene,
                mib(self.rss_start),
                mib(self.rss_end),
                mib(self.pool_bytes),
                mib(self.ram_tier_bytes)
            ));
        }
        Ok(())
    }
}

impl std::fmt::Display for SceneSoak {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let mib = |b: u64| b as f64 / (1u64 << 20) as f64;
        write!(
            f,
            "{}: {} frames, {} tiles evicted, {} produced, max {} bricks resident, LOD scale up to {} (end {}), end converged after {:?}, FLIP vs preload {:.4}/{:.4}, RSS {:.1} → {:.1} MiB (pools {:.1} MiB), RAM tier {} hits, {:.1} of {:.1} MiB",
            self.scene,
            self.frames,
            self.evicted,
            self.produced,
            self.max_resident_bricks,
            self.max_lod_scale,
            self.end_lod_scale,
            self.end_converged_after,
            self.end_flip.0,
            self.end_flip.1,
            mib(self.rss_start),
            mib(self.rss_end),
            mib(self.pool_bytes),
            self.ram_tier_hits,
            mib(self.ram_tier_end),
            mib(self.ram_tier_bytes)
        )
    }
}

/// Why a soak failed: the first broken check, with where.
#[derive(Debug, thiserror::Error)]
pub enum SoakError {
    #[error("{scene}: frame {frame}: {what}")]
    Check { scene: String, frame: u32, what: String },
    #[error("{0}")]
    Setup(String),
}

/// Resident set size of this process (`/proc/self/statm`), 0 where unavailable, read after
/// the allocator hands its free memory back to the system ([`release_free_memory`]): the
/// soak asks what the process holds, not what the allocator keeps for later.
pub fn rss_bytes() -> u64 {
    release_free_memory();
    crate::bench::metrics::rss_bytes().unwrap_or(0)
}

/// Returns the free pages of glibc's heaps to the kernel (`malloc_trim`). glibc keeps freed
/// chunks of its per-thread arenas resident, so without this the resident set counted them
/// as growth: the cumulus' CPU soak grew 110 MiB alone and 125 MiB after the other scenes in
/// one process (0.5 MiB over its bound), with the same pools and RAM tier.
#[cfg(all(target_os = "linux", target_env = "gnu"))]
fn release_free_memory() {
    unsafe extern "C" {
        fn malloc_trim(pad: usize) -> std::ffi::c_int;
    }
    // SAFETY: malloc_trim has no preconditions; it only releases free memory of the heaps.
    unsafe {
        malloc_trim(0);
    }
}

/// Other allocators: nothing to release here.
#[cfg(not(all(target_os = "linux", target_env = "gnu")))]
fn release_free_memory() {}

/// The scene as the soak runs it: `size`², tiny pools (no per-volume pools), one tile of
/// uploads per frame.
pub fn soak_scene(name: &str, size: u32) -> Result<SceneDesc, SoakError> {
    let mut d = builtin::scene(name).ok_or_else(|| SoakError::Setup(format!("unknown built-in scene {name}")))?;
    d.settings.width = size;
    d.settings.height = size;
    // A cap below one tile still inserts one tile per frame (the first insertion always goes).
    d.streaming = StreamingConfig { pool: SOAK_POOL, max_upload_bytes: 1, ram_tier_bytes: SOAK_RAM_TIER, ..StreamingConfig::default() };
    for v in &mut d.volumes {
        v.pool = None;
    }
    Ok(d)
}

fn preload_image(desc: &SceneDesc) -> Result<Image, SoakError> {
    let scene = build_scene(desc.clone(), Path::new(".")).map_err(|e| SoakError::Setup(e.to_string()))?;
    render_cpu(&scene.volumes, &scene.desc.camera, &scene.desc.settings).map(|r| r.0).map_err(|e| SoakError::Setup(e.to_string()))
}

/// What the feedback used and was resident when it was applied: it must still be resident
/// after the frame's insertions (nothing current evicted). Used = the feedback's resident
/// tiles with their ancestors, and the resident bricks owned by nodes of those tiles. Slot
/// ids in a feedback are 2 frames old: a slot freed and given to another node since then is
/// touched too (harmlessly), but it is not what the rays used, so it is not checked.
fn current_set(volumes: &[StreamedVolume], fb: &[VolumeFeedback]) -> Vec<(Vec<u32>, Vec<u32>)> {
    volumes
        .iter()
        .zip(fb)
        .map(|(v, f)| {
            let c = &v.cache;
            let tl = c.info().n.pow(3);
            let mut tiles = std::collections::BTreeSet::new();
            for &t in f.tiles.iter().filter(|&&t| c.is_tile_resident(t)) {
                let mut at = Some(t);
                while let Some(t) = at.filter(|t| tiles.insert(*t)) {
                    at = c.tile_parent(t).map(|p| p / tl);
                }
            }
            let bricks = f.bricks.iter().copied().filter(|&b| c.is_brick_resident(b) && c.brick_owner(b).is_some_and(|o| tiles.contains(&(o / tl)))).collect();
            (tiles.into_iter().collect(), bricks)
        })
        .collect()
}

/// The CPU twin's soak of one scene: `frames` path frames with 2 frames of feedback latency,
/// every check after every frame, then the still end view.
pub fn soak_cpu(name: &str, frames: u32, size: u32) -> Result<SceneSoak, SoakError> {
    let desc = soak_scene(name, size)?;
    let mut report = SceneSoak { scene: name.to_string(), frames, ram_tier_bytes: desc.streaming.ram_tier_bytes, ..Default::default() };
    let mut volumes = stream_scene(&desc, Path::new(".")).map_err(|e| SoakError::Setup(e.to_string()))?;
    report.pool_bytes = pool_bytes(volumes.iter().map(|v| &v.cache));
    let config = desc.streaming.clone();
    let fail = |frame: u32, what: String| SoakError::Check { scene: name.to_string(), frame, what };
    let mut queue: VecDeque<(u64, Vec<VolumeFeedback>)> = VecDeque::new();
    let mut still = 0u32;
    let mut image = Image::new(size, size);
    for f in 1..=frames + END_FRAMES {
        if f == WARM_FRAMES.min(frames) {
            report.rss_start = rss_bytes();
        }
        let camera = if f <= frames { path_camera(&desc.camera, f, frames) } else { desc.camera };
        let frame = camera.frame().map_err(|e| fail(f, format!("path camera: {e}")))?;
        let instances: Vec<_> = volumes.iter().map(|v| v.instance()).collect();
        let (img, fb, _, _) = render_with_feedback(&instances, &frame, &desc.settings, FeedbackMode::UsageStamps, f as u64);
        drop(instances);
        if !img.is_finite() {
            return Err(fail(f, "a NaN or infinite pixel".into()));
        }
        image = img;
        queue.push_back((f as u64, fb));
        if queue.len() > 2 {
            let (ff, fb) = queue.pop_front().expect("queued");
            let current = current_set(&volumes, &fb);
            let st = apply_feedback(&mut volumes, &fb, ff, f as u64, 1, &RequestView::new(frame, &desc.settings), &config);
            for (i, (v, (tiles, bricks))) in volumes.iter().zip(&current).enumerate() {
                v.cache.check().map_err(|e| fail(f, format!("volume {i}: {e}")))?;
                if let Some(t) = tiles.iter().find(|&&t| !v.cache.is_tile_resident(t)) {
                    return Err(fail(f, format!("volume {i}: tile {t}, used by the applied feedback, was evicted")));
                }
                if let Some(b) = bricks.iter().find(|&&b| !v.cache.is_brick_resident(b)) {
                    return Err(fail(f, format!("volume {i}: brick slot {b}, used by the applied feedback, was evicted")));
                }
            }
            report.evicted += st.evicted;
            report.produced += st.produced;
            report.ram_tier_hits += st.ram_hits;
            report.max_resident_bricks = report.max_resident_bricks.max(st.resident_bricks);
            report.max_lod_scale = report.max_lod_scale.max(st.lod_scale);
            report.end_lod_scale = st.lod_scale;
            if f > frames {
                still = if st.requests == 0 && st.produced == 0 && st.retrying == 0 && st.lod_settled { still + 1 } else { 0 };
                if still >= 3 {
                    report.end_converged_after = Some(f - frames);
                    break;
                }
            }
        }
    }
    // Before the preload, which loads its own copy of the scene's data.
    report.rss_end = rss_bytes();
    report.ram_tier_end = volumes.first().map_or(0, |v| v.ram.stats().bytes);
    report.end_flip = flip(&preload_image(&desc)?, &image);
    Ok(report)
}

/// The GPU soak of one scene: the Bevy stages on the system adapter, `frames` path frames,
/// the caches checked after every update, the still end view converged and compared.
pub fn soak_gpu(name: &str, frames: u32, size: u32) -> Result<SceneSoak, SoakError> {
    let desc = soak_scene(name, size)?;
    let opts = GpuOptions { residency: Residency::Streaming(desc.streaming.clone()), ..Default::default() };
    let mut session = HeadlessSession::new(&desc, &opts, |_| {}).map_err(|e| SoakError::Setup(e.to_string()))?;
    let mut report = SceneSoak { scene: name.to_string(), frames, ram_tier_bytes: desc.streaming.ram_tier_bytes, ..Default::default() };
    let fail = |frame: u32, what: String| SoakError::Check { scene: name.to_string(), frame, what };
    for f in 1..=frames {
        session.set_view(&path_camera(&desc.camera, f, frames), &desc.settings, FeedbackMode::UsageStamps);
        let st = session.step().map_err(|e| fail(f, e.to_string()))?.stream;
        session.check_caches().map_err(|e| fail(f, e))?;
        if f == WARM_FRAMES.min(frames) {
            report.rss_start = rss_bytes();
        }
        report.evicted += st.evicted;
        report.produced += st.produced;
        report.ram_tier_hits += st.ram_hits;
        report.max_resident_bricks = report.max_resident_bricks.max(st.resident_bricks);
        report.max_lod_scale = report.max_lod_scale.max(st.lod_scale);
    }
    // The pools' GPU bytes (f16 bricks) once for the atlas, which a software adapter keeps in
    // host memory, and twice for the CPU mirror's f32 bricks. Counted twice in all, the
    // sponge's pool, now filled by its instanced bricks (one per level and apron mask), grew
    // the `menger` soak by 126 MiB against 71.6 + 16 + 32 allowed (llvmpipe, Mesa 25.0.7).
    report.pool_bytes = session.pool_use().iter().map(|p| p.bytes_allocated * 3).sum();
    session.set_view(&desc.camera, &desc.settings, FeedbackMode::UsageStamps);
    let conv = session.converge(END_FRAMES).map_err(|e| fail(frames, e.to_string()))?;
    session.check_caches().map_err(|e| fail(frames + conv.frames, e))?;
    report.end_converged_after = conv.converged_at.map(|_| conv.frames);
    report.end_lod_scale = session.stream.last().map_or(1.0, |s| s.lod_scale);
    let image = session.capture().map_err(|e| fail(frames + conv.frames, e.to_string()))?;
    // Before the preload, which loads its own copy of the scene's data.
    report.rss_end = rss_bytes();
    report.ram_tier_end = session.stream.last().map_or(0, |s| s.ram_bytes);
    report.end_flip = flip(&preload_image(&desc)?, &image);
    Ok(report)
}
