//! `gigavoxels render --renderer gpu`: a headless Bevy app (no window) that renders a scene
//! once with the GPU pass into an image target and captures it.
//!
//! The app runs without pipelined rendering, so frame N is rendered inside update N; the
//! screenshot is requested once every volume's working set exists, then delivered a few
//! frames later (asynchronous map). Frame time is the wall time of `update` with the device
//! polled to completion, median over the measured frames.

use std::time::Instant;

use bevy::app::{PluginGroup, ScheduleRunnerPlugin};
use bevy::camera::{ClearColorConfig, RenderTarget};
use bevy::core_pipeline::tonemapping::{DebandDither, Tonemapping};
use bevy::prelude::*;
use bevy::render::RenderPlugin;
use bevy::render::error_handler::{ErrorType, RenderErrorHandler, RenderErrorPolicy};
use bevy::render::render_resource::{TextureFormat, TextureUsages};
use bevy::render::renderer::{RenderAdapterInfo, RenderDevice};
use bevy::render::settings::{Backends, RenderCreation, WgpuSettings};
use bevy::render::view::screenshot::{Screenshot, ScreenshotCaptured};
use bevy::window::ExitCondition;

use crate::components::{InvalidTransform, Residency, VolumeError, VolumeWorkingSet, VoxelCamera, VoxelVolume};
use crate::plugin::GigaVoxelsPlugin;
use crate::reference::image::{Image as GvImage, srgb_to_linear};
use crate::render::device::{GpuError, bounded_wait, find_adapter};
use crate::scene::SceneDesc;
use crate::streaming::{StreamStats, VolumeStream};

/// A frame rendered on the GPU.
pub struct GpuFrame {
    pub image: GvImage,
    pub adapter: String,
    /// Median wall time of a frame (update + device poll), milliseconds.
    pub frame_ms: f64,
    /// Frames measured for `frame_ms`.
    pub frames: u32,
    /// Each volume's working set as the GPU drew it (spawn order): the preload's tree, or
    /// the resident tree of the streaming cache.
    pub working_sets: Vec<crate::reference::instance::VolumeInstance>,
    /// Streaming: every frame's counters, from the first.
    pub stream: Vec<crate::streaming::StreamFrameStats>,
    /// Streaming: the frame whose feedback first requested nothing after the last change.
    pub converged_at: Option<u64>,
    /// Streaming: the frame from which the pools refused what the rays asked for
    /// ([`Convergence::pool_limited_at`]).
    pub pool_limited_at: Option<u64>,
}

/// How a headless GPU render runs.
#[derive(Clone, Debug)]
pub struct GpuOptions {
    /// Frames timed after the capture.
    pub measure: u32,
    pub with_log: bool,
    pub residency: Residency,
    /// Most updates before giving up (streaming: before capturing unconverged).
    pub max_frames: u32,
    /// The camera's streaming feedback mode.
    pub feedback: crate::cache::FeedbackMode,
    /// The camera's debug view.
    pub debug: crate::reference::debug_view::DebugView,
    /// Bevy's asset folder (default [`crate::materials::asset_root`]).
    pub asset_root: Option<std::path::PathBuf>,
    /// Bevy's file watcher on the asset folder (hot-reloaded materials).
    pub watch_assets: bool,
}

impl Default for GpuOptions {
    fn default() -> Self {
        GpuOptions {
            measure: 0,
            with_log: false,
            residency: Residency::Preload,
            max_frames: 2000,
            feedback: Default::default(),
            debug: Default::default(),
            asset_root: None,
            watch_assets: false,
        }
    }
}

#[derive(Resource, Default)]
struct Captured(Option<bevy::image::Image>);

/// The first error Bevy's renderer reported (device lost, validation, out of memory), kept by
/// the session's [`RenderErrorHandler`]: the renderer stops, and every later step returns it
/// (testing.md F5) instead of waiting for frames that will never come.
#[derive(Resource, Clone)]
struct RenderFailure {
    device_lost: bool,
    message: String,
}

/// Bevy's default policy (stop rendering, ask the app to exit) without the assumption that
/// an app runner reads the exit: the session reads [`RenderFailure`].
fn stop_on_render_error(error: &bevy::render::error_handler::RenderError, main: &mut World, _render: &mut World) -> RenderErrorPolicy {
    if main.get_resource::<RenderFailure>().is_none() {
        let message = format!("{:?} error: {}", error.ty, error.description);
        main.insert_resource(RenderFailure { device_lost: error.ty == ErrorType::DeviceLost, message });
        main.write_message(AppExit::error());
    }
    RenderErrorPolicy::StopRendering
}

/// Renders `desc` on the GPU from preloaded trees; `measure` extra frames are timed after
/// the capture.
pub fn render_gpu(desc: &SceneDesc, measure: u32, with_log: bool) -> Result<GpuFrame, GpuError> {
    render_gpu_with(desc, measure, with_log, |_| {})
}

/// [`render_gpu`] with a hook that adds more to the world (meshes, lights) before the first frame.
pub fn render_gpu_with(desc: &SceneDesc, measure: u32, with_log: bool, setup: impl FnOnce(&mut World)) -> Result<GpuFrame, GpuError> {
    render_gpu_opts(desc, &GpuOptions { measure, with_log, ..GpuOptions::default() }, setup)
}

/// Renders `desc` on the GPU as `opts` says. Streaming starts from empty pools and captures
/// once the rays stopped asking (or after `max_frames`).
pub fn render_gpu_opts(desc: &SceneDesc, opts: &GpuOptions, setup: impl FnOnce(&mut World)) -> Result<GpuFrame, GpuError> {
    let mut session = HeadlessSession::new(desc, opts, setup)?;
    let converged = session.converge(opts.max_frames)?;
    let image = session.capture()?;
    let mut times: Vec<f64> = Vec::new();
    for _ in 0..opts.measure {
        times.push(session.step()?.wall_ms);
    }
    times.sort_by(f64::total_cmp);
    let frame_ms = times.get(times.len() / 2).copied().unwrap_or(f64::NAN);
    Ok(GpuFrame {
        image,
        adapter: session.adapter.clone(),
        frame_ms,
        frames: times.len() as u32,
        working_sets: session.working_sets(),
        stream: session.stream.clone(),
        converged_at: converged.converged_at,
        pool_limited_at: converged.pool_limited_at,
    })
}

/// One `update` of a [`HeadlessSession`].
#[derive(Clone, Copy, Debug)]
pub struct FrameSample {
    /// Wall time of `update` with the device polled to completion, milliseconds.
    pub wall_ms: f64,
    /// The newest GPU time of the engine's passes (ray cast + compaction) that arrived
    /// during this update (timestamp queries, a few frames late), when the adapter has them.
    pub gpu_ms: Option<f64>,
    /// The feedback compaction's part of `gpu_ms` (its own span), when it arrived with it.
    pub compact_ms: Option<f64>,
    /// Streaming counters of this update (zero when preloading).
    pub stream: crate::streaming::StreamFrameStats,
}

/// One streamed volume's pools at a moment.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct PoolUse {
    pub tiles: u32,
    pub bricks: u32,
    /// Resident bricks stamped by the newest feedback (what the last picture used).
    pub bricks_used: u32,
    /// Bricks produced since the volume was spawned.
    pub bricks_produced: u64,
    /// GPU bytes of the resident tiles and bricks.
    pub bytes_in_use: u64,
    /// GPU bytes of the fixed pools.
    pub bytes_allocated: u64,
}

/// How [`HeadlessSession::converge`] ended.
#[derive(Clone, Debug, Default)]
pub struct Convergence {
    /// Updates it ran.
    pub frames: u32,
    /// Each update's wall time, milliseconds (the cold frames, while data streams in).
    pub wall_ms: Vec<f64>,
    /// Streaming: the frame whose feedback first requested nothing after the last change;
    /// `None` if it stopped at the frame limit first.
    pub converged_at: Option<u64>,
    /// Streaming: the frame from which the pools held only current data and refused the
    /// rest at the coarsest LOD scale the F4 controller allows
    /// ([`POOL_LIMITED_FRAMES`] updates in a row inserted and evicted nothing): the
    /// picture can no longer change, so the loop stops there instead of at the frame limit.
    pub pool_limited_at: Option<u64>,
}

/// Updates in a row that must refuse insertions (pools full of current data) while
/// inserting and evicting nothing before [`HeadlessSession::converge`] calls the state
/// terminal: longer than the feedback's round trip (readback 2–3 frames, then a producer
/// task), so a brick that could still be inserted has arrived by then.
pub const POOL_LIMITED_FRAMES: u32 = 12;

/// A headless Bevy app kept alive across renders: the bench moves its camera and changes
/// its settings and volumes between measurements instead of starting a new app each time.
pub struct HeadlessSession {
    app: App,
    target: Handle<bevy::image::Image>,
    camera: Entity,
    volumes: Vec<Entity>,
    size: (u32, u32),
    streaming: bool,
    /// The adapter's name.
    pub adapter: String,
    /// Updates run so far.
    pub updates: u64,
    /// Every update's streaming counters, from the first.
    pub stream: Vec<crate::streaming::StreamFrameStats>,
    /// Time of the last GPU measurement seen (to report each once).
    last_gpu: Option<std::time::Instant>,
    /// Why the device was lost, from wgpu's device-lost callback (testing.md F5).
    lost: std::sync::Arc<std::sync::Mutex<Option<String>>>,
    /// The error that ended the session (a lost device, a renderer error, a panic in an
    /// update): every later step returns it without touching the app again.
    dead: Option<String>,
}

/// Where Bevy's render diagnostics put the engine's GPU time.
pub const GPU_TIME_PATH: bevy::diagnostic::DiagnosticPath = bevy::diagnostic::DiagnosticPath::const_new("render/gigavoxels/elapsed_gpu");
/// Where the feedback compaction's part of it goes.
pub const COMPACT_TIME_PATH: bevy::diagnostic::DiagnosticPath = bevy::diagnostic::DiagnosticPath::const_new("render/gigavoxels/compact/elapsed_gpu");

impl HeadlessSession {
    /// Starts the app with `desc`'s camera, settings and volumes; `setup` adds more (meshes,
    /// lights) before the first frame.
    pub fn new(desc: &SceneDesc, opts: &GpuOptions, setup: impl FnOnce(&mut World)) -> Result<Self, GpuError> {
        find_adapter()?;
        let (w, h) = (desc.settings.width, desc.settings.height);
        let mut app = App::new();
        let mut plugins = DefaultPlugins
            .set(WindowPlugin { primary_window: None, exit_condition: ExitCondition::DontExit, ..default() })
            .set(RenderPlugin {
                render_creation: RenderCreation::Automatic(Box::new(WgpuSettings {
                    backends: Some(Backends::from_env().unwrap_or(Backends::VULKAN)),
                    ..default()
                })),
                synchronous_pipeline_compilation: true,
                ..default()
            })
            .set(bevy::asset::AssetPlugin {
                file_path: opts.asset_root.clone().unwrap_or_else(crate::materials::asset_root).to_string_lossy().into_owned(),
                watch_for_changes_override: Some(opts.watch_assets),
                ..default()
            })
            .disable::<bevy::winit::WinitPlugin>()
            .disable::<bevy::render::pipelined_rendering::PipelinedRenderingPlugin>();
        if !opts.with_log {
            plugins = plugins.disable::<bevy::log::LogPlugin>();
        }
        app.insert_resource(opts.residency.clone());
        app.add_plugins((plugins, ScheduleRunnerPlugin::default(), GigaVoxelsPlugin, bevy::render::diagnostic::RenderDiagnosticsPlugin))
            .init_resource::<Captured>()
            .insert_resource(RenderErrorHandler(stop_on_render_error));
        app.finish();
        app.cleanup();

        let mut target = bevy::image::Image::new_target_texture(w, h, TextureFormat::Rgba8UnormSrgb, None);
        target.texture_descriptor.usage |= TextureUsages::COPY_SRC;
        let target = app.world_mut().resource_mut::<Assets<bevy::image::Image>>().add(target);
        let (projection, transform) = crate::components::bevy_camera(&desc.camera, w, h);
        let bg = desc.settings.background;
        let s = &desc.settings;
        let camera = app
            .world_mut()
            .spawn((
                Camera { clear_color: ClearColorConfig::Custom(Color::linear_rgb(bg[0], bg[1], bg[2])), ..default() },
                RenderTarget::Image(target.clone().into()),
                Projection::Perspective(projection),
                transform,
                Msaa::Off,
                Tonemapping::None,
                DebandDither::Disabled,
                VoxelCamera { feedback: opts.feedback, debug: opts.debug, eye: Some(bevy::math::DVec3::from(desc.camera.position)), ..VoxelCamera::from(s) },
            ))
            .id();
        let mut session = HeadlessSession {
            app,
            target,
            camera,
            volumes: Vec::new(),
            size: (w, h),
            streaming: matches!(opts.residency, Residency::Streaming(_)),
            adapter: String::new(),
            updates: 0,
            stream: Vec::new(),
            last_gpu: None,
            lost: Default::default(),
            dead: None,
        };
        // The device's loss is recorded here (in place of Bevy's callback, which only reports
        // it at the next extraction, after the frame that fails): the next step returns it.
        let lost = session.lost.clone();
        session.app.world().resource::<RenderDevice>().wgpu_device().set_device_lost_callback(move |reason, message| {
            error!("gigavoxels: GPU device lost ({reason:?}) {message}");
            *lost.lock().unwrap_or_else(|p| p.into_inner()) = Some(format!("{reason:?} {message}"));
        });
        session.set_volumes(&desc.volumes);
        setup(session.app.world_mut());
        session.adapter = session.app.world().get_resource::<RenderAdapterInfo>().map(|a| a.0.name.clone()).unwrap_or_default();
        Ok(session)
    }

    /// Replaces every volume entity by `volumes` (spawn order is the working sets' order).
    pub fn set_volumes(&mut self, volumes: &[crate::scene::VolumeDesc]) {
        for e in self.volumes.drain(..) {
            self.app.world_mut().despawn(e);
        }
        for v in volumes {
            let mut e = self.app.world_mut().spawn((VoxelVolume { producer: v.producer.clone() }, v.transform()));
            if let Some(pool) = v.pool {
                e.insert(crate::components::VolumePool(pool));
            }
            let e = e.id();
            self.volumes.push(e);
        }
    }

    /// Replaces the streaming configuration; volumes spawned afterwards get its pools.
    pub fn set_streaming(&mut self, config: crate::cache::StreamingConfig) {
        if self.streaming {
            self.app.world_mut().insert_resource(Residency::Streaming(config));
        }
    }

    /// Moves the camera and replaces its settings (the image size stays the session's).
    pub fn set_view(
        &mut self,
        camera: &crate::reference::camera::Camera,
        settings: &crate::reference::settings::RenderSettings,
        feedback: crate::cache::FeedbackMode,
    ) {
        let (w, h) = self.size;
        let (projection, transform) = crate::components::bevy_camera(camera, w, h);
        let mut e = self.app.world_mut().entity_mut(self.camera);
        *e.get_mut::<Projection>().expect("the session's camera has a projection") = Projection::Perspective(projection);
        *e.get_mut::<Transform>().expect("the session's camera has a transform") = transform;
        let mut vc = e.get_mut::<VoxelCamera>().expect("the session's camera is a voxel camera");
        *vc = VoxelCamera { feedback, debug: vc.debug, eye: Some(bevy::math::DVec3::from(camera.position)), ..VoxelCamera::from(settings) };
    }

    /// The renderer's error, once it reported one: a lost device, or a validation or
    /// out-of-memory error that stopped it.
    pub fn render_error(&self) -> Result<(), GpuError> {
        if let Some(why) = self.lost.lock().unwrap_or_else(|p| p.into_inner()).as_ref() {
            return Err(GpuError::DeviceLost(why.clone()));
        }
        if let Some(why) = &self.dead {
            return Err(GpuError::Failed(why.clone()));
        }
        match self.app.world().get_resource::<RenderFailure>() {
            Some(f) if f.device_lost => Err(GpuError::DeviceLost(f.message.clone())),
            Some(f) => Err(GpuError::Failed(format!("the renderer stopped: {}", f.message))),
            None => Ok(()),
        }
    }

    /// Non-blocking polls, at most `polls`, until a lost device has reported itself (its
    /// callback runs in a poll, after the failed maps, whose callbacks in Bevy may panic).
    fn poll_for_loss(&self, polls: u32) {
        let device = self.app.world().resource::<RenderDevice>();
        for _ in 0..polls {
            if self.lost.lock().unwrap_or_else(|p| p.into_inner()).is_some() {
                break;
            }
            let _ = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| device.poll(bevy::render::render_resource::PollType::Poll)));
        }
    }

    /// One update with the device polled to completion (at most
    /// [`crate::render::device::GPU_WAIT_LIMIT`]); an error once the renderer reported one.
    pub fn step(&mut self) -> Result<FrameSample, GpuError> {
        // A device destroyed or lost since the last step is found before the app runs on it.
        self.poll_for_loss(1);
        self.render_error()?;
        let start = Instant::now();
        // Bevy's readbacks panic when a map fails, which a lost device makes every pending
        // map do (in the update or in the poll that runs their callbacks): the panic ends the
        // session with an error, the loss's when the device was lost.
        let app = &mut self.app;
        let ran = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            app.update();
            app.world().resource::<RenderDevice>().poll(bounded_wait())
        }));
        let polled = match ran {
            Ok(polled) => polled,
            Err(panic) => {
                let what = panic.downcast_ref::<String>().cloned().or_else(|| panic.downcast_ref::<&str>().map(|s| s.to_string())).unwrap_or_default();
                self.dead = Some(format!("the app panicked in an update: {what}"));
                self.poll_for_loss(4);
                return Err(self.render_error().expect_err("the session is dead"));
            }
        };
        // A loss or renderer error explains whatever else failed.
        self.render_error()?;
        polled.map_err(|e| GpuError::Failed(format!("device poll: {e}")))?;
        let wall_ms = start.elapsed().as_secs_f64() * 1e3;
        self.updates += 1;
        let stream = if self.streaming { self.app.world().resource::<StreamStats>().0 } else { Default::default() };
        if self.streaming {
            self.stream.push(stream);
        }
        let (mut gpu_ms, mut compact_ms) = (None, None);
        let store = self.app.world().get_resource::<bevy::diagnostic::DiagnosticsStore>();
        if let Some(m) = store.and_then(|d| d.get(&GPU_TIME_PATH)).and_then(|d| d.measurement())
            && self.last_gpu != Some(m.time)
        {
            self.last_gpu = Some(m.time);
            gpu_ms = Some(m.value);
            // Both spans of a frame are read back together: the same measurement time.
            compact_ms = store.and_then(|d| d.get(&COMPACT_TIME_PATH)).and_then(|d| d.measurement()).filter(|c| c.time == m.time).map(|c| c.value);
        }
        Ok(FrameSample { wall_ms, gpu_ms, compact_ms, stream })
    }

    /// Runs updates until every volume's working set exists (preload) or the rays stopped
    /// asking after the last change (streaming), at most `max_frames`.
    pub fn converge(&mut self, max_frames: u32) -> Result<Convergence, GpuError> {
        // Feedback counts only from a frame after this call began (and after the last change).
        let mut last_change = self.stream.last().map_or(0, |s| s.frame);
        let mut wall_ms = Vec::new();
        let (mut stuck, mut stuck_since) = (0u32, 0u64);
        for frame in 0..max_frames.max(1) {
            let sample = self.step()?;
            wall_ms.push(sample.wall_ms);
            let world = self.app.world_mut();
            let awaiting = world.query_filtered::<(), With<crate::materials::AwaitingMaterial>>().iter(world).count() > 0;
            let ready = if self.streaming {
                let st = sample.stream;
                if awaiting {
                    // A volume still waits for its material file: nothing to converge yet.
                    last_change = st.frame;
                }
                // A truncated list may have lost uses (never requests, which come first), but
                // do not call it converged on incomplete feedback.
                // Refusals while the LOD still coarsens (fault F4) are not terminal.
                if st.pool_full > 0 && st.produced == 0 && st.evicted == 0 && st.lod_capped && !awaiting {
                    if stuck == 0 {
                        stuck_since = st.frame;
                    }
                    stuck += 1;
                    if stuck >= POOL_LIMITED_FRAMES {
                        return Ok(Convergence { frames: frame + 1, wall_ms, converged_at: None, pool_limited_at: Some(stuck_since) });
                    }
                } else {
                    stuck = 0;
                }
                if st.requests > 0 || st.produced > 0 || st.in_flight > 0 || st.retrying > 0 || st.truncated || !st.lod_settled {
                    last_change = st.frame;
                } else if st.feedback_frame > last_change {
                    return Ok(Convergence { frames: frame + 1, wall_ms, converged_at: Some(st.feedback_frame), pool_limited_at: None });
                }
                false
            } else {
                // A volume that cannot be built (its error logged) or placed is settled too.
                let world = self.app.world_mut();
                let mut q = world.query_filtered::<(), Or<(With<VolumeWorkingSet>, With<VolumeError>, With<InvalidTransform>)>>();
                q.iter(world).count() == self.volumes.len()
            };
            if ready && frame >= 2 {
                return Ok(Convergence { frames: frame + 1, wall_ms, ..Default::default() });
            }
        }
        Ok(Convergence { frames: max_frames, wall_ms, ..Default::default() })
    }

    /// Captures the next rendered frame (a few updates: the copy is mapped asynchronously).
    pub fn capture(&mut self) -> Result<GvImage, GpuError> {
        self.app.world_mut().resource_mut::<Captured>().0 = None;
        self.app
            .world_mut()
            .spawn(Screenshot::image(self.target.clone()))
            .observe(|ev: On<ScreenshotCaptured>, mut c: ResMut<Captured>| c.0 = Some(ev.image.clone()));
        for _ in 0..32 {
            self.step()?;
            if let Some(captured) = self.app.world_mut().resource_mut::<Captured>().0.take() {
                let rgba = captured.try_into_dynamic().map_err(|e| GpuError::Failed(format!("captured image: {e}")))?.to_rgba8();
                let (w, h) = self.size;
                let mut image = GvImage::new(w, h);
                for (i, p) in rgba.pixels().enumerate() {
                    image.pixels[i] = [srgb_to_linear(p[0] as f32 / 255.0), srgb_to_linear(p[1] as f32 / 255.0), srgb_to_linear(p[2] as f32 / 255.0), 1.0];
                }
                return Ok(image);
            }
        }
        Err(GpuError::Failed("no frame was captured in 32 updates".into()))
    }

    /// Each volume's working set as the GPU draws it (spawn order): the preload's tree, or the
    /// resident tree of the streaming cache.
    pub fn working_sets(&mut self) -> Vec<crate::reference::instance::VolumeInstance> {
        let world = self.app.world_mut();
        let mut v: Vec<_> = if self.streaming {
            world.query::<(Entity, &VolumeStream)>().iter(world).map(|(e, s)| (e, s.volume.instance())).collect()
        } else {
            world.query::<(Entity, &VolumeWorkingSet)>().iter(world).map(|(e, w)| (e, w.0.clone())).collect()
        };
        v.sort_by_key(|(e, _)| *e);
        v.into_iter().map(|(_, w)| w).collect()
    }

    /// Each streamed volume's pool occupancy (spawn order).
    pub fn pool_use(&mut self) -> Vec<PoolUse> {
        let world = self.app.world_mut();
        let mut v: Vec<_> = world
            .query::<(Entity, &VolumeStream)>()
            .iter(world)
            .map(|(e, s)| {
                let c = &s.volume.cache;
                let (tile_cap, brick_cap) = c.capacity();
                let used = (0..brick_cap).filter(|&b| c.is_brick_resident(b) && c.brick_stamp(b) >= c.frame()).count() as u32;
                let tile_bytes = c.info().n.pow(3) as u64 * 8;
                (
                    e,
                    PoolUse {
                        tiles: c.resident_tiles(),
                        bricks: c.resident_bricks(),
                        bricks_used: used,
                        bricks_produced: c.counters.bricks_produced,
                        bytes_in_use: c.resident_tiles() as u64 * tile_bytes + c.resident_bricks() as u64 * c.brick_bytes(),
                        bytes_allocated: tile_cap as u64 * tile_bytes + brick_cap as u64 * c.brick_bytes(),
                    },
                )
            })
            .collect();
        v.sort_by_key(|(e, _)| *e);
        v.into_iter().map(|(_, s)| s).collect()
    }

    /// Checks every streamed volume's cache invariants (`VolumeCache::check`); the first
    /// broken one, naming the volume entity.
    pub fn check_caches(&mut self) -> Result<(), String> {
        let world = self.app.world_mut();
        for (e, s) in world.query::<(Entity, &VolumeStream)>().iter(world) {
            s.volume.cache.check().map_err(|why| format!("volume {e}: {why}"))?;
        }
        Ok(())
    }

    /// The volume entities, in spawn order.
    pub fn volume_entities(&self) -> &[Entity] {
        &self.volumes
    }

    /// The voxel camera's entity.
    pub fn camera_entity(&self) -> Entity {
        self.camera
    }

    /// The app, for tests and tools that reach into the world.
    pub fn app_mut(&mut self) -> &mut App {
        &mut self.app
    }
}
