//! Ray-guided streaming in Bevy (paper §5.3, §6): the main-world stages, chained in
//! [`GigaVoxelsSystems`], that turn last frames' GPU feedback into this frame's uploads.
//!
//! ```text
//!  frame F (main world, PostUpdate, after transform propagation)
//!   ReadFeedback  compact lists that arrived (Bevy Readback of frame F−2…F−3) → decoded per volume
//!   UpdateLru     stamp used tiles and bricks with their frame; collect subdivision requests
//!   Request       dedupe, order (coarser, then screen centre), cap → producer tasks
//!                 on the engine's producer threads ([`producers`]); [`produce`] holds this stage and the next
//!   Produce       collect finished tasks (waiting at most the time budget); insert within the upload cap
//!                 (LRU eviction, subtree freed); chain: the inserted children the camera's LOD
//!                 refines are requested at once (`chain_levels` below a ray's request, free slots
//!                 only) and spawned while the budget lasts
//!   Upload        changed tiles and bricks (f16) → extracted to the render world
//!  render world F: write uploads (PrepareResources) → ray-cast pass with GV_FEEDBACK stamps →
//!   `compact` kernel → Readback copies the list → map_async → ReadbackComplete at F+2…
//! ```
//! Nothing waits for the GPU: feedback is tagged with its frame, so latency only delays
//! refinement; the picture is never missing data (coarser nodes stand in).

mod produce;
mod producers;

use std::sync::Arc;

use bevy::asset::RenderAssetUsages;
use bevy::diagnostic::{Diagnostic, DiagnosticPath, Diagnostics, RegisterDiagnostic};
use bevy::math::Affine3A;
use bevy::prelude::*;
use bevy::render::gpu_readback::{Readback, ReadbackComplete};
use bevy::render::renderer::RenderDevice;
use bevy::render::storage::ShaderBuffer;
use bevy::render::{ExtractSchedule, MainWorld, RenderApp};

use crate::cache::{NODE_LIST_WINDOW, ProducedTile, RamTier, StreamedVolume};
use crate::components::{GigaVoxelsSystems, InvalidTransform, PoolShrink, Residency, VolumeError, VolumePool, VolumeProducer, VoxelCamera, VoxelVolume};
use crate::reference::instance::{VolumeInstance, volume_frames};
use crate::render::feedback::{DecodedFeedback, VolumeUpload, decode};
use crate::render::pack::{LayoutVolume, PackError, PoolLayout, PoolLimits, brick_texels, layout_volumes};
use crate::render::pass::ExtractedStreams;
use crate::render::shader_defs::COMPACT_HEADER;
use crate::structure::VoxelKind;
use producers::Inbox;
pub use producers::ProducerThreads;

/// A volume's streaming state (main world).
#[derive(Component)]
pub struct VolumeStream {
    pub volume: StreamedVolume,
    tasks: Inbox,
    ready: Vec<ProducedTile>,
    id: u64,
    /// The producer's `bytes_read` when last counted.
    read: u64,
    /// Requests taken this frame (the rays' and the chained ones), capped by
    /// `StreamingConfig::max_requests`.
    taken: usize,
}

/// The streaming frame counter; the GPU stamps feedback with it.
#[derive(Resource, Default, Clone, Copy, Debug)]
pub struct StreamClock(pub u64);

/// Compact lists read back and not yet decoded.
#[derive(Resource, Default)]
struct FeedbackInbox(Vec<Vec<u32>>);

/// The buffer the compaction kernel writes and Bevy reads back.
#[derive(Resource, Clone)]
pub struct FeedbackReadback {
    pub buffer: Handle<ShaderBuffer>,
    entity: Entity,
    /// Words read back per frame (header + entries), adapted to the last frames' needs.
    pub range_words: u32,
    /// Words the buffer holds.
    pub capacity_words: u32,
}

/// Words of the compact-list buffer: up to 2^20 entries (4 MiB), far above what is read.
pub const FEEDBACK_CAPACITY_WORDS: u32 = (1 << 20) + COMPACT_HEADER;
const MIN_RANGE_WORDS: u32 = 256;

/// The pool layout of the streaming volumes, shared with the render world.
#[derive(Resource, Default, Clone)]
pub struct StreamLayout {
    /// (entity, stream id) of each laid-out volume, in layout order.
    pub key: Vec<(Entity, u64)>,
    pub layout: Option<Arc<PoolLayout>>,
    /// Changes whenever the layout does (the render world re-creates the pools).
    pub generation: u64,
    /// Feedback older than this frame refers to an earlier layout and is dropped.
    since_frame: u64,
}

/// Uploads of this frame, taken by the render world's extraction.
#[derive(Resource, Default)]
pub struct StreamUploads(pub Vec<VolumeUpload>);

/// Decoded feedback waiting for the LRU stage.
#[derive(Resource, Default)]
struct PendingFeedback(Vec<DecodedFeedback>);

/// Counters of one streaming frame (all volumes), as `gigavoxels render` reports them.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct StreamFrameStats {
    pub frame: u64,
    /// Frame of the newest feedback applied (0 = none yet).
    pub feedback_frame: u64,
    /// Valid subdivision requests the feedback carried.
    pub requests: u64,
    /// Bricks produced and inserted.
    pub produced: u64,
    /// Node tiles evicted (with their subtrees).
    pub evicted: u64,
    pub upload_bytes: u64,
    pub readback_bytes: u64,
    pub resident_nodes: u64,
    pub resident_bricks: u64,
    /// Production tasks still running.
    pub in_flight: u64,
    /// A feedback list was longer than what was read back (the range grows next frame).
    pub truncated: bool,
    /// Insertions refused because the pools held only current data.
    pub pool_full: u64,
    /// Tiles collected this frame that the RAM tier served, and that a producer made.
    pub ram_hits: u64,
    pub ram_misses: u64,
    /// Bytes the RAM tier holds (all volumes).
    pub ram_bytes: u64,
    /// Tiles whose production failed for good (a store's unreadable chunk): drawn coarser.
    pub failed: u64,
    /// Failed productions to be tried again, and the tiles waiting for that
    /// (`crate::cache::retry`; not converged while any wait).
    pub retried: u64,
    pub retrying: u64,
    /// Bytes the producers read from storage since the last frame (stores' chunks).
    pub read_bytes: u64,
    /// The largest LOD scale of the volumes (fault F4, [`crate::cache::lod_control`]).
    pub lod_scale: f32,
    /// Every volume's LOD scale is final for a still camera.
    pub lod_settled: bool,
    /// A volume refused insertions and no coarser LOD will be tried (the largest scale, or
    /// the exact mode, which keeps the camera's LOD).
    pub lod_capped: bool,
    /// The exact mode is stopping rays on missing data this frame.
    pub exact: bool,
}

#[derive(Default)]
struct ExactOff(bool);

/// This frame's counters.
#[derive(Resource, Default, Clone, Copy, Debug)]
pub struct StreamStats(pub StreamFrameStats);

pub const REQUESTS: DiagnosticPath = DiagnosticPath::const_new("gigavoxels/requests");
pub const PRODUCED: DiagnosticPath = DiagnosticPath::const_new("gigavoxels/bricks_produced");
pub const EVICTED: DiagnosticPath = DiagnosticPath::const_new("gigavoxels/tiles_evicted");
pub const UPLOAD_BYTES: DiagnosticPath = DiagnosticPath::const_new("gigavoxels/upload_bytes");
pub const READBACK_BYTES: DiagnosticPath = DiagnosticPath::const_new("gigavoxels/readback_bytes");
pub const RESIDENT_NODES: DiagnosticPath = DiagnosticPath::const_new("gigavoxels/resident_nodes");
pub const RESIDENT_BRICKS: DiagnosticPath = DiagnosticPath::const_new("gigavoxels/resident_bricks");
/// Tiles the RAM tier served this frame, tiles it did not hold, and the bytes it holds.
pub const RAM_HITS: DiagnosticPath = DiagnosticPath::const_new("gigavoxels/ram_tier_hits");
pub const RAM_MISSES: DiagnosticPath = DiagnosticPath::const_new("gigavoxels/ram_tier_misses");
pub const RAM_BYTES: DiagnosticPath = DiagnosticPath::const_new("gigavoxels/ram_tier_bytes");
/// Tiles whose production failed this frame (a store's unreadable chunk).
pub const FAILED: DiagnosticPath = DiagnosticPath::const_new("gigavoxels/tiles_failed");

/// The streaming stages; part of [`crate::plugin::GigaVoxelsCorePlugin`].
pub struct StreamingPlugin;

impl Plugin for StreamingPlugin {
    fn build(&self, app: &mut App) {
        use GigaVoxelsSystems::*;
        let streaming = |r: Res<Residency>| matches!(*r, Residency::Streaming(_));
        for path in [REQUESTS, PRODUCED, EVICTED, UPLOAD_BYTES, READBACK_BYTES, RESIDENT_NODES, RESIDENT_BRICKS, RAM_HITS, RAM_MISSES, RAM_BYTES, FAILED] {
            app.register_diagnostic(Diagnostic::new(path));
        }
        app.init_resource::<Residency>()
            .init_resource::<StreamClock>()
            .init_resource::<FeedbackInbox>()
            .init_resource::<PendingFeedback>()
            .init_resource::<StreamLayout>()
            .init_resource::<StreamUploads>()
            .init_resource::<StreamStats>()
            .init_resource::<RamTier>()
            .init_resource::<ProducerThreads>()
            .init_resource::<PoolShrink>()
            .add_systems(Startup, setup_readback)
            .add_systems(
                PostUpdate,
                (
                    (shrink_pools, init_streams, read_feedback).chain().in_set(ReadFeedback),
                    update_lru.in_set(UpdateLru),
                    produce::request_production.in_set(Request),
                    produce::collect_production.in_set(Produce),
                    upload.in_set(Upload),
                )
                    .run_if(streaming),
            );
        // The render world's side (`crate::render::pass`) reads the hand-off this layer fills.
        if let Some(render_app) = app.get_sub_app_mut(RenderApp) {
            render_app.add_systems(ExtractSchedule, extract_streams);
        }
    }
}

/// Hands this frame's layout, transforms, uploads, clock and readback buffer to the render
/// world (the pass's [`ExtractedStreams`]); with preloaded residency it stays empty.
fn extract_streams(mut main: ResMut<MainWorld>, out: Option<ResMut<ExtractedStreams>>) {
    let Some(mut out) = out else { return }; // no ray-cast pass in this app
    let Some(layout) = main.get_resource::<StreamLayout>().cloned() else { return };
    let streaming = matches!(main.get_resource::<Residency>(), Some(Residency::Streaming(_)));
    if !streaming || layout.layout.is_none() {
        out.layout = None;
        return;
    }
    out.generation = layout.generation;
    out.layout = layout.layout.clone();
    out.transforms = layout
        .key
        .iter()
        .map(|(e, _)| main.get::<GlobalTransform>(*e).map_or((Affine3A::IDENTITY, bevy::math::DAffine3::IDENTITY), |xf| volume_frames(xf.affine())))
        .collect();
    out.lod_scales = layout.key.iter().map(|(e, _)| main.get::<VolumeStream>(*e).map_or(1.0, |s| s.volume.lod.scale())).collect();
    out.uploads = std::mem::take(&mut main.resource_mut::<StreamUploads>().0);
    out.frame = main.resource::<StreamClock>().0 as u32;
    out.exact = main.resource::<StreamStats>().0.exact;
    if let Some(rb) = main.get_resource::<FeedbackReadback>() {
        out.readback = Some(rb.buffer.clone());
        out.readback_words = rb.capacity_words;
    }
    if let Some(g) = out.allocation_failed.filter(|g| *g == layout.generation) {
        main.resource_mut::<PoolShrink>().failed_generation = Some(g);
    }
}

/// Fault F6: the render world could not allocate the current layout's pools. Every volume's
/// pools are halved and its stream restarts (from the root) with them next frame; past
/// `PoolShrink::MAX_HALVINGS` the volumes get an error instead.
fn shrink_pools(mut commands: Commands, mut shrink: ResMut<PoolShrink>, mut layout: ResMut<StreamLayout>, streams: Query<Entity, With<VolumeStream>>) {
    let Some(generation) = shrink.failed_generation.take() else { return };
    if generation != layout.generation || layout.layout.is_none() {
        return; // already handled
    }
    let bytes = layout.layout.as_ref().map_or(0, |l| l.gpu_bytes());
    restart_smaller(&mut commands, &mut shrink, &mut layout, streams.iter(), &format!("{} MiB could not be allocated", bytes >> 20));
}

/// Halves the pools (or gives up with an error on every volume) and restarts the streams.
fn restart_smaller(commands: &mut Commands, shrink: &mut PoolShrink, layout: &mut StreamLayout, volumes: impl Iterator<Item = Entity>, why: &str) {
    let halved = shrink.halve(why);
    if !halved {
        error!("gigavoxels: the streaming pools do not fit the adapter even at 1/{} of their size ({why})", 1u32 << PoolShrink::MAX_HALVINGS);
    }
    for e in volumes {
        let mut e = commands.entity(e);
        e.remove::<VolumeStream>();
        if !halved {
            e.insert(VolumeError(format!("streaming pools do not fit the adapter ({why})")));
        }
    }
    layout.layout = None;
    layout.key.clear();
}

fn setup_readback(mut commands: Commands, mut buffers: ResMut<Assets<ShaderBuffer>>) {
    let buffer = buffers.add(ShaderBuffer::with_size(FEEDBACK_CAPACITY_WORDS as usize * 4, RenderAssetUsages::RENDER_WORLD));
    let range_words = MIN_RANGE_WORDS;
    let entity = commands
        .spawn(Readback::buffer_range(buffer.clone(), 0, range_words as u64 * 4))
        .observe(|ev: On<ReadbackComplete>, mut inbox: ResMut<FeedbackInbox>| {
            inbox.0.push(bytemuck::pod_collect_to_vec::<u8, u32>(&ev.data));
        })
        .id();
    commands.insert_resource(FeedbackReadback { buffer, entity, range_words, capacity_words: FEEDBACK_CAPACITY_WORDS });
}

fn init_streams(
    mut commands: Commands,
    residency: Res<Residency>,
    volumes: Query<
        (Entity, &VoxelVolume, &GlobalTransform, Option<&VolumePool>, Option<&VolumeProducer>),
        (Without<VolumeStream>, Without<VolumeError>, Without<InvalidTransform>, Without<crate::materials::AwaitingMaterial>),
    >,
    shrink: Res<PoolShrink>,
    changed: Query<(Entity, &VolumeStream), Or<(Changed<VoxelVolume>, Changed<VolumeProducer>)>>,
    mut next_id: Local<u64>,
    mut tier: ResMut<RamTier>,
) {
    let Residency::Streaming(config) = &*residency else { return };
    if tier.budget() != config.ram_tier_bytes {
        *tier = RamTier::new(config.ram_tier_bytes);
    }
    // A volume whose producer changed starts again from an empty cache (next frame); the
    // RAM tier drops its old tiles.
    for (entity, s) in &changed {
        tier.forget(s.volume.ram_key);
        commands.entity(entity).remove::<VolumeStream>();
    }
    for (entity, volume, xf, pool, custom) in &volumes {
        let made = volume.make_producer(custom).and_then(|(producer, tf)| {
            let kind = producer.info().kind;
            config.validate()?;
            let mut v = StreamedVolume::new(producer, Affine3A::IDENTITY, shrink.apply(pool.map_or(config.pool, |p| p.0)))
                .map_err(|e| e.to_string())?
                .with_ram_tier(tier.clone());
            v.place(xf.affine());
            if kind == VoxelKind::Scalar {
                v.transfer = VolumeInstance::with_transfer_table(tf.unwrap_or_else(crate::reference::transfer::TransferFunction::default_scan));
            }
            Ok(v)
        });
        match made {
            Ok(volume) => {
                *next_id += 1;
                commands.entity(entity).insert(VolumeStream { volume, tasks: Inbox::default(), ready: Vec::new(), id: *next_id, read: 0, taken: 0 });
            }
            Err(e) => {
                error!("gigavoxels: volume {entity}: {e}");
                commands.entity(entity).insert(VolumeError(e));
            }
        }
    }
}

fn read_feedback(
    mut commands: Commands,
    mut clock: ResMut<StreamClock>,
    mut inbox: ResMut<FeedbackInbox>,
    mut pending: ResMut<PendingFeedback>,
    layout: Res<StreamLayout>,
    readback: Option<ResMut<FeedbackReadback>>,
    mut stats: ResMut<StreamStats>,
) {
    clock.0 += 1;
    stats.0 = StreamFrameStats { frame: clock.0, ..default() };
    let Some(mut readback) = readback else { return };
    let Some(pl) = layout.layout.as_ref() else {
        inbox.0.clear();
        return;
    };
    let mut needed = 0u32;
    for words in inbox.0.drain(..) {
        stats.0.readback_bytes += words.len() as u64 * 4;
        let Some(d) = decode(&words, &pl.volumes, pl.tiles, pl.slots, pl.nodes) else { continue };
        needed = needed.max(COMPACT_HEADER + d.total);
        if (d.frame as u64) < layout.since_frame || d.frame == 0 {
            continue; // an earlier layout's feedback
        }
        stats.0.truncated |= d.truncated;
        pending.0.push(d);
    }
    pending.0.sort_by_key(|d| d.frame);
    // Read back what the last list needed, with headroom; shrink slowly.
    if needed > 0 {
        let want = (needed + needed / 4 + 64).next_multiple_of(64).clamp(MIN_RANGE_WORDS, readback.capacity_words);
        if want > readback.range_words || want * 4 < readback.range_words {
            readback.range_words = want;
            commands.entity(readback.entity).insert(Readback::buffer_range(readback.buffer.clone(), 0, want as u64 * 4));
        }
    }
}

fn update_lru(
    clock: Res<StreamClock>,
    layout: Res<StreamLayout>,
    cameras: Query<(&Camera, &VoxelCamera)>,
    mut pending: ResMut<PendingFeedback>,
    mut streams: Query<&mut VolumeStream>,
    mut stats: ResMut<StreamStats>,
) {
    let lists = cameras.iter().any(|(c, v)| c.is_active && v.feedback == crate::cache::FeedbackMode::NodeLists);
    let window = if lists { NODE_LIST_WINDOW } else { 1 };
    for d in pending.0.drain(..) {
        stats.0.feedback_frame = stats.0.feedback_frame.max(d.frame as u64);
        for ((entity, id), fb) in layout.key.iter().zip(&d.volumes) {
            let Ok(mut s) = streams.get_mut(*entity) else { continue };
            if s.id != *id {
                continue;
            }
            let cache = &mut s.volume.cache;
            cache.begin_frame(d.frame as u64);
            cache.set_now(clock.0);
            cache.set_window(window);
            for &i in &fb.nodes {
                cache.touch_node(i);
            }
            for &t in &fb.tiles {
                cache.touch_tile(t);
            }
            for &b in &fb.bricks {
                cache.touch_brick(b);
            }
            for &r in &fb.requests {
                cache.request(r);
            }
        }
    }
}

#[allow(clippy::too_many_arguments)]
fn upload(
    mut commands: Commands,
    clock: Res<StreamClock>,
    device: Option<Res<RenderDevice>>,
    mut layout: ResMut<StreamLayout>,
    mut uploads: ResMut<StreamUploads>,
    mut streams: Query<(Entity, &mut VolumeStream, &InheritedVisibility, Has<InvalidTransform>)>,
    mut stats: ResMut<StreamStats>,
    mut diagnostics: Diagnostics,
    residency: Res<Residency>,
    mut exact_off: Local<ExactOff>,
    mut shrink: ResMut<PoolShrink>,
    tier: Res<RamTier>,
) {
    // A volume without a usable transform is laid out as if it were absent.
    let mut visible: Vec<(Entity, u64)> = streams.iter().filter(|(_, _, v, bad)| v.get() && !bad).map(|(e, s, ..)| (e, s.id)).collect();
    visible.sort();
    if visible != layout.key {
        let limits = device.map_or(PoolLimits { max_3d: 2048, max_storage_binding: 128 << 20 }, |d| PoolLimits {
            max_3d: d.limits().max_texture_dimension_3d,
            max_storage_binding: d.limits().max_storage_buffer_binding_size as u64,
        });
        let mut inputs = Vec::new();
        for (e, _) in &visible {
            let (_, s, ..) = streams.get(*e).unwrap();
            let (tiles, slots) = s.volume.cache.capacity();
            inputs.push((s.volume.cache.info(), tiles, slots, s.volume.transfer.clone()));
        }
        let layout_in: Vec<LayoutVolume> = inputs
            .iter()
            .map(|(info, tiles, slots, tf)| LayoutVolume { info: *info, tiles: *tiles, slots: *slots, transfer: tf.as_ref().map(|t| &t.1) })
            .collect();
        match layout_volumes(&layout_in, limits) {
            Ok(l) => {
                layout.layout = Some(Arc::new(l));
                layout.key = visible.clone();
                layout.generation += 1;
                layout.since_frame = clock.0;
                for (e, _) in &visible {
                    streams.get_mut(*e).unwrap().1.volume.cache.mark_all_dirty();
                }
            }
            // Over the adapter's limits: smaller pools may fit (fault F6).
            Err(e @ (PackError::AtlasTooDeep { .. } | PackError::NodePoolTooLarge { .. })) => {
                restart_smaller(&mut commands, &mut shrink, &mut layout, visible.iter().map(|(e, _)| *e), &e.to_string());
                return;
            }
            Err(e) => {
                error!("gigavoxels: streaming pools: {e}");
                for (e, _) in &visible {
                    commands.entity(*e).insert(VolumeError(e.to_string()));
                }
                layout.layout = None;
                layout.key.clear();
                return;
            }
        }
    }
    uploads.0.clear();
    for (i, (e, _)) in layout.key.iter().enumerate() {
        let Ok((_, mut s, ..)) = streams.get_mut(*e) else { continue };
        let volume = &mut s.volume;
        let cache = &mut volume.cache;
        let (tiles, slots) = cache.take_dirty();
        let tl = cache.info().n.pow(3);
        let tree = &cache.tree;
        let mut up = VolumeUpload { volume: i, ..default() };
        for t in tiles {
            up.tiles.push((t, tree.nodes.nodes()[(t * tl) as usize..((t + 1) * tl) as usize].iter().map(|n| [n.child, n.data]).collect()));
        }
        for slot in slots {
            if let Some(key) = cache.gpu_slot_key(slot) {
                up.gpu_jobs.push((slot, key));
                continue;
            }
            match brick_texels(tree.bricks.slot(slot), i) {
                Ok(texels) => up.slots.push((slot, texels)),
                Err(err) => error!("gigavoxels: volume {e}: {err}"),
            }
        }
        if !up.gpu_jobs.is_empty() {
            up.gpu_kernel = volume.producer.gpu_kernel(); // a copy only in frames that need one
        }
        stats.0.upload_bytes += up.bytes();
        stats.0.resident_nodes += cache.resident_tiles() as u64 * tl as u64;
        stats.0.resident_bricks += cache.resident_bricks() as u64;
        uploads.0.push(up);
    }
    // The exact mode stops rays on missing data; once the pools cannot take what they ask
    // for, it gives way for good and the rays finish with coarser data.
    if let Residency::Streaming(config) = &*residency {
        if config.exact && stats.0.pool_full > 0 && !exact_off.0 {
            warn!("gigavoxels: the exact mode needs more than the streaming pools hold; rays now finish with coarser data");
            exact_off.0 = true;
        }
        stats.0.exact = config.exact && !exact_off.0;
    }
    stats.0.ram_bytes = tier.stats().bytes;
    let st = stats.0;
    diagnostics.add_measurement(&RAM_HITS, || st.ram_hits as f64);
    diagnostics.add_measurement(&RAM_MISSES, || st.ram_misses as f64);
    diagnostics.add_measurement(&RAM_BYTES, || st.ram_bytes as f64);
    diagnostics.add_measurement(&FAILED, || st.failed as f64);
    diagnostics.add_measurement(&REQUESTS, || st.requests as f64);
    diagnostics.add_measurement(&PRODUCED, || st.produced as f64);
    diagnostics.add_measurement(&EVICTED, || st.evicted as f64);
    diagnostics.add_measurement(&UPLOAD_BYTES, || st.upload_bytes as f64);
    diagnostics.add_measurement(&READBACK_BYTES, || st.readback_bytes as f64);
    diagnostics.add_measurement(&RESIDENT_NODES, || st.resident_nodes as f64);
    diagnostics.add_measurement(&RESIDENT_BRICKS, || st.resident_bricks as f64);
}
