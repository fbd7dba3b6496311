//! The streaming loop on the CPU: the twin of the GPU pipeline (feedback → LRU → request →
//! produce → upload) that defines what the Bevy stages must converge to, and the paper's
//! exact mode (§5.3).
//!
//! A frame: every ray reports, per volume, the tiles of the nodes it integrated, the brick
//! slots of their mip queues and a subdivision request for every node on its way that was
//! too coarse and had no children (node lists: the first only, as the paper's list has room
//! for few) — exactly what the GPU's feedback writes. One request per ray made a path
//! through `k` such nodes (inside a volume, behind a semi-transparent one) take `k`
//! feedback round trips. The caches then stamp the used slots, take the requests (coarser
//! first, then nearer the screen centre, capped per frame), produce them and insert them
//! within the frame's upload budget. Data is never missing: a ray without the children it wants uses
//! the node's own coarser brick.

use std::collections::BTreeSet;
use std::sync::{Arc, Mutex};
use std::time::Instant;

use bevy::math::{Affine3A, DAffine3, Vec3};

use super::lod_control::LodControl;
use super::node_list::NodeList;
pub use super::node_list::{LIST_LEN, LIST_WINDOWS, NODE_LIST_WINDOW, list_slice, list_window};
use super::ram_tier::{DEFAULT_RAM_TIER_BYTES, RamTier, next_volume_key, produce_tile};
use super::volume_cache::{Insert, ProducedTile, VolumeCache};
use crate::production::BrickProducer;
use crate::reference::camera::{Camera, CameraFrame};
use crate::reference::image::Image;
use crate::reference::instance::{VolumeInstance, affine_f64, volume_frames};
use crate::reference::preload::{CameraLod, CentreLod};
use crate::reference::raycast::{Accum, NO_SLOT, RayStats};
use crate::reference::render::{for_each_pixel, trace_volume, volume_hits};
use crate::reference::settings::RenderSettings;
use crate::reference::transfer::{PreIntegratedTable, TransferFunction};
use crate::structure::{NodeKey, RefinePolicy, TreeError, TreeLimits};

/// How much a frame may change.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct StreamingConfig {
    /// Fixed pools of each volume (all allocated on the GPU up front).
    pub pool: TreeLimits,
    /// Subdivision requests taken per volume and frame. Default 64.
    pub max_requests: usize,
    /// Bytes uploaded per volume and frame (node tiles + bricks). Default 8 MiB.
    pub max_upload_bytes: u64,
    /// Main-thread time per frame for production and insertion, milliseconds: producing
    /// on the CPU twin's synchronous path; in the Bevy stages, waiting for the tasks started
    /// this frame (at most this long, so fast producers' tiles land in the frame that asked),
    /// then inserting finished tiles (this long again). Default 8.
    pub produce_budget_ms: f64,
    /// The paper's exact mode for offline renders of a still camera (usage-stamp feedback):
    /// rays stop where data is missing and resume there once it is resident, so no frame
    /// shows coarser data; the picture is complete when the rays stop asking. The stopped
    /// rays are kept per pixel, so the camera must not move meanwhile. Default false.
    pub exact: bool,
    /// Bricks of producers with a GPU twin (the noise cloud) are written into the atlas by
    /// a compute shader (`shaders/produce_noise.wgsl`, the same bits as the CPU's) instead
    /// of being filled on the CPU and uploaded. Bevy stages only. Default false.
    pub gpu_producers: bool,
    /// Bytes of the RAM tier of decoded tiles between the producers and the GPU pools
    /// ([`super::ram_tier`]), one tier for all volumes; 0 turns it off. Default 1 GiB.
    pub ram_tier_bytes: u64,
    /// Offline and test renders: `produce_budget_ms` is ignored and the Bevy stages'
    /// Produce step waits for every task it started, so a scene, a camera and a frame count
    /// give the same pools, slot for slot, and the same pixels. Without it
    /// a tile lands in the first frame after its task ends, and where it lands in the atlas
    /// shifts the rounding of its texture coordinates (one pixel of the default scene at 64²
    /// moved by 6e-3 between two runs). Default false: a slow producer never holds a frame.
    pub deterministic: bool,
    /// Levels below a ray's request that are requested at once where the camera's LOD
    /// refines them (`super::volume_cache` `chain`): a view `D` levels deeper than what is
    /// resident converges in about `D / (1 + chain_levels)` feedback round trips instead of
    /// `D`. Chained tiles take only free slots. 0: one level per request, as the paper.
    /// Default 2.
    pub chain_levels: u32,
}

impl StreamingConfig {
    /// Checks the caps (the pools are checked against each volume by [`VolumeCache::new`]).
    pub fn validate(&self) -> Result<(), String> {
        if self.max_requests == 0 {
            return Err("streaming max_requests is 0: nothing would ever be refined".into());
        }
        if !(self.produce_budget_ms.is_finite() && self.produce_budget_ms >= 0.0) {
            return Err(format!("streaming produce_budget_ms {} is not a finite time ≥ 0", self.produce_budget_ms));
        }
        Ok(())
    }
}

impl Default for StreamingConfig {
    fn default() -> Self {
        StreamingConfig {
            pool: TreeLimits { node_tiles: 8192, brick_slots: 2048 },
            max_requests: 64,
            max_upload_bytes: 8 << 20,
            produce_budget_ms: 8.0,
            exact: false,
            gpu_producers: false,
            ram_tier_bytes: DEFAULT_RAM_TIER_BYTES,
            deterministic: false,
            chain_levels: 2,
        }
    }
}

/// A volume drawn from a streaming cache.
#[derive(Clone)]
pub struct StreamedVolume {
    pub cache: VolumeCache,
    pub producer: Arc<dyn BrickProducer>,
    pub world_from_volume: Affine3A,
    /// `world_from_volume` in f64, exact ([`VolumeInstance::placement`]).
    pub placement: DAffine3,
    pub transfer: Option<Arc<(TransferFunction, PreIntegratedTable)>>,
    /// The LOD coarsening under pool pressure (fault F4), updated after each frame's
    /// insertions.
    pub lod: LodControl,
    /// The RAM tier its tiles go through (shared by the volumes of one app or scene) and
    /// its key there, fresh for every volume made. [`StreamedVolume::new`] gives it none (a
    /// tier of 0 bytes); the scene loader and the Bevy stages give it the configured one.
    pub ram: RamTier,
    pub ram_key: u64,
}

impl StreamedVolume {
    /// An empty cache (root only) for `producer`.
    pub fn new(producer: Arc<dyn BrickProducer>, world_from_volume: Affine3A, limits: TreeLimits) -> Result<Self, TreeError> {
        let cache = VolumeCache::new(producer.as_ref(), limits)?;
        Ok(StreamedVolume {
            cache,
            producer,
            world_from_volume,
            placement: affine_f64(&world_from_volume),
            transfer: None,
            lod: LodControl::default(),
            ram: RamTier::new(0),
            ram_key: next_volume_key(),
        })
    }
    /// Draws its tiles through `tier` (shared with other volumes).
    pub fn with_ram_tier(mut self, tier: RamTier) -> Self {
        self.ram = tier;
        self
    }
    /// The children of `key`, from the RAM tier or the producer.
    pub fn produce(&self, node: u32, key: NodeKey, gpu: bool) -> ProducedTile {
        produce_tile(&self.ram, self.ram_key, self.producer.as_ref(), node, key, gpu)
    }
    /// Places the volume by its entity's transform (f32 for the rays, exact f64 for the eye).
    pub fn place(&mut self, world_from_entity: Affine3A) {
        (self.world_from_volume, self.placement) = volume_frames(world_from_entity);
    }
    /// The same volume as the preload's instance type, drawing the resident tree.
    pub fn instance(&self) -> VolumeInstance {
        VolumeInstance {
            tree: self.cache.tree.clone(),
            producer: self.producer.clone(),
            world_from_volume: self.world_from_volume,
            placement: self.placement,
            transfer: self.transfer.clone(),
            lod_scale: self.lod.scale(),
        }
    }
}

/// How rays report what they used and need (selectable per camera; both feed the same
/// [`VolumeFeedback`] to the caches, so they can be compared).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub enum FeedbackMode {
    /// The authors' later library: the frame number is stamped into per-tile and per-brick
    /// usage arrays and per-node request flags.
    #[default]
    UsageStamps,
    /// The paper (§6.1.1): every ray writes up to 12 nodes (3 Rgba32Uint targets × 4), the
    /// rays of a 2×2 package recording different slices of what they traverse.
    NodeLists,
}

/// What the rays of one frame said about one volume (sorted, deduplicated).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct VolumeFeedback {
    /// Nodes integrated (node-list mode; their tiles, ancestors and mip-queue bricks are used).
    pub nodes: Vec<u32>,
    /// Tiles of integrated nodes.
    pub tiles: Vec<u32>,
    /// Brick slots of the mip queues used.
    pub bricks: Vec<u32>,
    /// Nodes asked to be subdivided (at most one per ray).
    pub requests: Vec<u32>,
}

#[derive(Default)]
struct FeedbackSets {
    nodes: BTreeSet<u32>,
    tiles: BTreeSet<u32>,
    bricks: BTreeSet<u32>,
    requests: BTreeSet<u32>,
}

/// Renders frame `frame_no` with the f32 mirror and collects the rays' feedback per volume,
/// as the GPU's `mode` records it: every use and request (usage stamps), or each ray's
/// slice of its visits and its first request per volume in a list of
/// [`LIST_LEN`] entries shared by all volumes (node lists).
pub fn render_with_feedback(
    volumes: &[VolumeInstance],
    frame: &CameraFrame,
    settings: &RenderSettings,
    mode: FeedbackMode,
    frame_no: u64,
) -> (Image, Vec<VolumeFeedback>, RayStats, usize) {
    let sets: Vec<Mutex<FeedbackSets>> = volumes.iter().map(|_| Mutex::new(FeedbackSets::default())).collect();
    let (image, ray_stats, threads) = for_each_pixel(frame, settings, |pixel, ray| {
        let mut acc = Accum::default();
        let mut stats = RayStats::default();
        let slice = list_slice(pixel % settings.width, pixel / settings.width, frame_no);
        let mut list = NodeList::new(list_window(frame_no));
        let mut visits = 0u32;
        for hit in volume_hits(volumes, ray, settings.lod_bias) {
            let v = &volumes[hit.volume];
            let tl = v.tree.info.n.pow(3);
            let mut local = FeedbackSets::default();
            let mut requested = false;
            trace_volume(v, &hit.ray, -ray.dir, settings, &mut acc, &mut stats, |visit| {
                match mode {
                    FeedbackMode::UsageStamps => {
                        local.tiles.insert(visit.index / tl);
                        local.bricks.extend(visit.queue.iter().copied().filter(|s| *s != NO_SLOT));
                        if visit.request {
                            local.requests.insert(visit.index);
                        }
                    }
                    FeedbackMode::NodeLists => {
                        if visit.request && !requested {
                            list.push_request((hit.volume, visit.index, true));
                            requested = true;
                        }
                        if visits % 4 == slice {
                            list.push_use((hit.volume, visit.index, false));
                        }
                        visits += 1;
                    }
                }
                true
            });
            let mut g = sets[hit.volume].lock().unwrap();
            g.tiles.extend(local.tiles);
            g.bricks.extend(local.bricks);
            g.requests.extend(local.requests);
            if 1.0 - acc.transmittance >= settings.opacity_threshold {
                break;
            }
        }
        for &(vi, index, request) in list.entries.iter().flatten() {
            let mut g = sets[vi].lock().unwrap();
            if request {
                g.requests.insert(index);
            } else {
                g.nodes.insert(index);
            }
        }
        (acc, stats)
    });
    let feedback = sets
        .into_iter()
        .map(|m| {
            let s = m.into_inner().unwrap();
            VolumeFeedback {
                nodes: s.nodes.into_iter().collect(),
                tiles: s.tiles.into_iter().collect(),
                bricks: s.bricks.into_iter().collect(),
                requests: s.requests.into_iter().collect(),
            }
        })
        .collect();
    (image, feedback, ray_stats, threads)
}

/// Counters of one streaming frame (summed over volumes).
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct StreamFrame {
    pub frame: u64,
    /// Valid subdivision requests the rays made.
    pub requests: u64,
    /// Bricks produced and inserted.
    pub produced: u64,
    /// Node tiles evicted (with their subtrees).
    pub evicted: u64,
    pub upload_bytes: u64,
    pub resident_nodes: u64,
    pub resident_bricks: u64,
    /// Insertions refused because the pools held only current data.
    pub pool_full: u64,
    /// Tiles served by the RAM tier and tiles its producer had to make.
    pub ram_hits: u64,
    pub ram_misses: u64,
    /// Tiles whose production failed for good (a store's unreadable chunk): drawn coarser.
    pub failed: u64,
    /// Failed productions of this frame that will be tried again ([`super::retry`]), and
    /// the tiles waiting for that after it (the stream has not converged while any wait).
    pub retried: u64,
    pub retrying: u64,
    /// The largest LOD scale of the volumes after this frame (fault F4; 1 = the camera's).
    pub lod_scale: f32,
    /// Every volume's LOD scale is final for a still camera ([`LodControl::settled`]).
    pub lod_settled: bool,
    /// A volume refused insertions at the largest LOD scale: the pools cannot hold the view.
    pub lod_capped: bool,
    /// The rays of the frame this feedback came from (`frame`): nodes integrated, node
    /// fetches, samples and iteration-cap hits, summed over all rays, and the CPU threads
    /// that cast them.
    pub nodes_visited: u64,
    pub node_fetches: u64,
    pub samples: u64,
    pub iteration_cap_hits: u64,
    pub threads: usize,
    /// Wall time of that frame's render, milliseconds.
    pub render_ms: f64,
}

/// A request's distance to the screen centre (radians off the view axis), the second key
/// of the production order.
pub fn screen_score(frame: &CameraFrame, world_from_volume: &Affine3A, n: u32, key: NodeKey) -> f32 {
    let size = key.size(n) as f32;
    let lo = key.min_corner(n).map(|x| x as f32);
    let centre = world_from_volume.transform_point3(Vec3::from(lo) + Vec3::splat(0.5 * size));
    let to = (centre - frame.position.as_vec3()).normalize_or_zero();
    to.dot(frame.forward).clamp(-1.0, 1.0).acos()
}

/// The camera as the streaming steps see it: its frame orders the requests
/// ([`screen_score`]); its pixel size and LOD bias chain them (the LOD each volume's
/// chained requests refine to, [`crate::reference::preload::CameraLod`]).
#[derive(Clone, Copy, Debug)]
pub struct RequestView {
    pub frame: CameraFrame,
    pub width: u32,
    pub height: u32,
    pub lod_bias: f32,
}

impl RequestView {
    pub fn new(frame: CameraFrame, settings: &RenderSettings) -> Self {
        RequestView { frame, width: settings.width, height: settings.height, lod_bias: settings.lod_bias }
    }

    /// The LOD the camera wants of `v`, at the volume's current LOD scale (fault F4).
    pub fn lod(&self, v: &StreamedVolume) -> CameraLod {
        let info = v.cache.info();
        CameraLod::new(self.frame, v.placement, self.width, self.height, self.lod_bias * v.lod.scale(), info.n, info.m)
    }
}

/// Applies one frame's feedback to every cache: LRU update, requests, production (on the
/// calling thread, within the time budget) and insertion within the upload cap, then the
/// chained requests of what was inserted (`chain_levels`), produced in the same frame while
/// the caps allow; drains the changes as the upload would.
/// `frame_no` is the frame the feedback was rendered in, `now` the frame being built, `window`
/// how many recent frames of use protect data (1 for usage stamps,
/// [`NODE_LIST_WINDOW`] for node lists).
pub fn apply_feedback(
    volumes: &mut [StreamedVolume],
    feedback: &[VolumeFeedback],
    frame_no: u64,
    now: u64,
    window: u64,
    view: &RequestView,
    config: &StreamingConfig,
) -> StreamFrame {
    let mut out = StreamFrame { frame: frame_no, lod_scale: 1.0, lod_settled: true, ..Default::default() };
    for (v, fb) in volumes.iter_mut().zip(feedback) {
        let before = v.cache.counters;
        v.cache.begin_frame(frame_no);
        v.cache.set_now(now);
        v.cache.set_window(window);
        v.cache.set_chain_levels(config.chain_levels);
        v.lod.view(view.frame.position.to_array(), view.frame.forward.to_array());
        for &i in &fb.nodes {
            v.cache.touch_node(i);
        }
        for &t in &fb.tiles {
            v.cache.touch_tile(t);
        }
        for &b in &fb.bricks {
            v.cache.touch_brick(b);
        }
        for &r in &fb.requests {
            v.cache.request(r);
        }
        let (n, xf, lod) = (v.cache.info().n, v.world_from_volume, CentreLod(view.lod(v)));
        let start = Instant::now();
        let over_time = || !config.deterministic && start.elapsed().as_secs_f64() * 1e3 > config.produce_budget_ms;
        let mut budget = config.max_upload_bytes;
        let (mut room, mut first) = (config.max_requests, true);
        'frame: while room > 0 {
            let taken = v.cache.take_requests(room, v.producer.as_ref(), |k| screen_score(&view.frame, &xf, n, k));
            if taken.is_empty() {
                break;
            }
            room -= taken.len();
            out.requests += taken.len() as u64;
            for (i, &(node, key)) in taken.iter().enumerate() {
                let produced: ProducedTile = v.produce(node, key, false);
                if produced.from_ram {
                    out.ram_hits += 1;
                } else {
                    out.ram_misses += 1;
                }
                let bytes = v.cache.upload_bytes(&produced, v.producer.as_ref());
                // The caps bind from the second insertion on, so a cap below one tile still progresses.
                if !first && (bytes > budget || over_time()) {
                    for &(rest, _) in &taken[i..] {
                        v.cache.cancel(rest);
                    }
                    break 'frame;
                }
                first = false;
                if let Insert::Inserted { .. } = v.cache.insert(&produced, v.producer.as_ref()) {
                    budget = budget.saturating_sub(bytes);
                }
            }
            if v.cache.chain(Some(&lod as &dyn RefinePolicy)) == 0 || over_time() {
                break;
            }
        }
        v.cache.chain(Some(&lod as &dyn RefinePolicy));
        if over_time() {
            // Guesses are for fast producers: what did not fit this frame is dropped.
            v.cache.drop_chained();
        }
        let (tiles, slots) = v.cache.take_dirty();
        out.upload_bytes += tiles.len() as u64 * n.pow(3) as u64 * 8 + slots.len() as u64 * v.cache.brick_bytes();
        let after = v.cache.counters;
        out.produced += after.bricks_produced - before.bricks_produced;
        out.evicted += after.tiles_evicted - before.tiles_evicted;
        out.failed += after.failed - before.failed;
        out.retried += after.retried - before.retried;
        out.retrying += v.cache.retrying();
        let refused = after.pool_full - before.pool_full;
        out.pool_full += refused;
        v.lod.update(refused);
        out.lod_scale = out.lod_scale.max(v.lod.scale());
        out.lod_settled &= v.lod.settled();
        out.lod_capped |= refused > 0 && v.lod.at_cap();
        out.resident_nodes += v.cache.resident_tiles() as u64 * n.pow(3) as u64;
        out.resident_bricks += v.cache.resident_bricks() as u64;
    }
    out
}

/// Runs `frames` streaming frames of a still camera from the caches' current state; returns
/// the last image and every frame's counters. Feedback is applied `latency` frames late
/// (0 = the next frame sees this frame's requests), as the GPU readback delivers it.
/// Frames are numbered on from the caches' current frame, so a camera path made of several
/// calls ages its data like one run (numbering each call from 1 froze the LRU clock after
/// the first call: nothing old was ever evicted, and full pools refused every request).
pub fn stream_cpu(
    volumes: &mut [StreamedVolume],
    camera: &Camera,
    settings: &RenderSettings,
    config: &StreamingConfig,
    mode: FeedbackMode,
    frames: u32,
    latency: usize,
) -> (Image, Vec<StreamFrame>) {
    let frame = camera.frame().expect("valid camera");
    let mut queue: std::collections::VecDeque<(u64, Vec<VolumeFeedback>, RayStats, usize, f64)> = std::collections::VecDeque::new();
    let mut reports = Vec::new();
    let mut image = Image::new(settings.width, settings.height);
    let base = volumes.iter().map(|v| v.cache.frame()).max().unwrap_or(0);
    for f in base + 1..=base + frames as u64 {
        let start = std::time::Instant::now();
        let instances: Vec<VolumeInstance> = volumes.iter().map(|v| v.instance()).collect();
        let (img, fb, stats, threads) = render_with_feedback(&instances, &frame, settings, mode, f);
        drop(instances);
        image = img;
        queue.push_back((f, fb, stats, threads, start.elapsed().as_secs_f64() * 1e3));
        if queue.len() > latency {
            let (ff, fb, stats, threads, render_ms) = queue.pop_front().unwrap();
            let window = if mode == FeedbackMode::NodeLists { NODE_LIST_WINDOW } else { 1 };
            let report = apply_feedback(volumes, &fb, ff, f, window, &RequestView::new(frame, settings), config);
            reports.push(StreamFrame {
                nodes_visited: stats.nodes,
                node_fetches: stats.fetches,
                samples: stats.samples,
                iteration_cap_hits: stats.cap_hits,
                threads,
                render_ms,
                ..report
            });
        }
    }
    (image, reports)
}

/// The paper's exact mode (§5.3): rays stop where data is missing, the requests of the pass
/// are produced (no per-frame caps), and the stopped rays resume where they stopped, pass
/// after pass, until every ray has finished. If a pass cannot insert anything (pools full of
/// current data), the remaining rays finish with the coarser data. Returns the image and
/// the number of passes.
pub fn render_exact(volumes: &mut [StreamedVolume], camera: &Camera, settings: &RenderSettings, max_passes: u32) -> (Image, u32) {
    let frame = camera.frame().expect("valid camera");
    let (w, h) = (settings.width, settings.height);
    struct Px {
        acc: Accum,
        hit: usize,
        t: Option<f32>,
        done: bool,
    }
    let mut px: Vec<Px> = (0..w * h).map(|_| Px { acc: Accum::default(), hit: 0, t: None, done: false }).collect();
    let mut passes = 0;
    let mut allow_stop = true;
    let mut frame_no = volumes.iter().map(|v| v.cache.frame()).max().unwrap_or(0);
    while passes < max_passes && px.iter().any(|p| !p.done) {
        passes += 1;
        frame_no += 1;
        let instances: Vec<VolumeInstance> = volumes.iter().map(|v| v.instance()).collect();
        let mut requests: Vec<BTreeSet<u32>> = volumes.iter().map(|_| BTreeSet::new()).collect();
        for (i, p) in px.iter_mut().enumerate().filter(|(_, p)| !p.done) {
            let ray = frame.ray(i as u32 % w, i as u32 / w, w, h);
            let hits = volume_hits(&instances, &ray, settings.lod_bias);
            let mut stats = RayStats::default();
            p.done = true;
            while p.hit < hits.len() && 1.0 - p.acc.transmittance < settings.opacity_threshold {
                let hit = &hits[p.hit];
                let v = &instances[hit.volume];
                let mut local = hit.ray;
                if let Some(t) = p.t {
                    local.t_start = t;
                }
                let mut stopped = None;
                let t = trace_volume(v, &local, -ray.dir, settings, &mut p.acc, &mut stats, |visit| {
                    if visit.request && allow_stop {
                        stopped = Some(visit.index);
                        return false;
                    }
                    true
                });
                if let Some(node) = stopped {
                    requests[hit.volume].insert(node);
                    p.t = Some(t);
                    p.done = false;
                    break;
                }
                p.hit += 1;
                p.t = None;
            }
        }
        drop(instances);
        let mut inserted = 0;
        for (v, req) in volumes.iter_mut().zip(&requests) {
            v.cache.begin_frame(frame_no);
            for &r in req {
                v.cache.request(r);
            }
            for (node, key) in v.cache.take_requests(usize::MAX, v.producer.as_ref(), |_| 0.0) {
                let produced = v.produce(node, key, false);
                if let Insert::Inserted { .. } = v.cache.insert(&produced, v.producer.as_ref()) {
                    inserted += 1;
                }
            }
            v.cache.take_dirty();
        }
        if inserted == 0 {
            allow_stop = false; // nothing more fits or exists: finish with what is resident
        }
    }
    let bg = Vec3::from(settings.background);
    let mut image = Image::new(w, h);
    for (out, p) in image.pixels.iter_mut().zip(&px) {
        let c = p.acc.colour + p.acc.transmittance * bg;
        *out = [c.x, c.y, c.z, 1.0 - p.acc.transmittance];
    }
    (image, passes)
}
