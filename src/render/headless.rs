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
use bevy::render::render_resource::{PollType, TextureFormat, TextureUsages};
use bevy::render::renderer::{RenderAdapterInfo, RenderDevice};
use bevy::render::settings::{Backends, RenderCreation, WgpuSettings};
use bevy::render::view::screenshot::{Screenshot, ScreenshotCaptured};
use bevy::window::ExitCondition;

use crate::plugin::{GigaVoxelsPlugin, Residency, VolumeWorkingSet, VoxelCamera, VoxelVolume};
use crate::reference::image::{Image as GvImage, srgb_to_linear};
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
}

impl Default for GpuOptions {
    fn default() -> Self {
        GpuOptions { measure: 0, with_log: false, residency: Residency::Preload, max_frames: 2000, feedback: Default::default(), debug: Default::default() }
    }
}

/// Why no GPU frame was produced.
#[derive(Debug, thiserror::Error)]
pub enum GpuError {
    #[error("no GPU adapter found ({0})")]
    NoAdapter(String),
    #[error("{0}")]
    Failed(String),
}

/// Checks for a wgpu adapter before starting Bevy (which would panic without one).
pub fn find_adapter() -> Result<String, GpuError> {
    let instance = wgpu::Instance::new(wgpu::InstanceDescriptor {
        backends: wgpu::Backends::from_env().unwrap_or(wgpu::Backends::VULKAN),
        ..wgpu::InstanceDescriptor::new_without_display_handle()
    });
    let adapter = bevy::tasks::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions::default())).map_err(|e| GpuError::NoAdapter(e.to_string()))?;
    Ok(adapter.get_info().name)
}

#[derive(Resource, Default)]
struct Captured(Option<bevy::image::Image>);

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
    let (measure, with_log) = (opts.measure, opts.with_log);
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
        .disable::<bevy::winit::WinitPlugin>()
        .disable::<bevy::render::pipelined_rendering::PipelinedRenderingPlugin>();
    if !with_log {
        plugins = plugins.disable::<bevy::log::LogPlugin>();
    }
    app.insert_resource(opts.residency.clone());
    app.add_plugins((plugins, ScheduleRunnerPlugin::default(), GigaVoxelsPlugin)).init_resource::<Captured>();
    app.finish();
    app.cleanup();

    let mut target = bevy::image::Image::new_target_texture(w, h, TextureFormat::Rgba8UnormSrgb, None);
    target.texture_descriptor.usage |= TextureUsages::COPY_SRC;
    let target = app.world_mut().resource_mut::<Assets<bevy::image::Image>>().add(target);
    let (projection, transform) = crate::plugin::bevy_camera(&desc.camera, w, h);
    let bg = desc.settings.background;
    let s = &desc.settings;
    app.world_mut().spawn((
        Camera { clear_color: ClearColorConfig::Custom(Color::linear_rgb(bg[0], bg[1], bg[2])), ..default() },
        RenderTarget::Image(target.clone().into()),
        Projection::Perspective(projection),
        transform,
        Msaa::Off,
        Tonemapping::None,
        DebandDither::Disabled,
        VoxelCamera { feedback: opts.feedback, debug: opts.debug, ..VoxelCamera::from(s) },
    ));
    for v in &desc.volumes {
        app.world_mut().spawn((VoxelVolume { producer: v.producer.clone() }, v.transform()));
    }
    setup(app.world_mut());
    let adapter = app.world().get_resource::<RenderAdapterInfo>().map(|a| a.0.name.clone()).unwrap_or_default();
    let streaming = matches!(opts.residency, Residency::Streaming(_));
    let mut requested = None;
    let mut times = Vec::new();
    let mut stream = Vec::new();
    let (mut last_change, mut converged_at) = (0u64, None);
    // A few frames beyond the limit deliver a capture requested at it.
    let updates = opts.max_frames + 32;
    for frame in 0..updates {
        let start = Instant::now();
        app.update();
        app.world().resource::<RenderDevice>().poll(PollType::wait_indefinitely()).map_err(|e| GpuError::Failed(format!("device poll: {e}")))?;
        let elapsed = start.elapsed().as_secs_f64() * 1e3;
        let ready = if streaming {
            let st = app.world().resource::<StreamStats>().0;
            stream.push(st);
            // A truncated list may have lost uses (never requests, which come first), but
            // do not call it converged on incomplete feedback.
            if st.requests > 0 || st.produced > 0 || st.in_flight > 0 || st.truncated {
                last_change = st.frame;
            } else if converged_at.is_none() && st.feedback_frame > last_change && st.feedback_frame > 0 {
                converged_at = Some(st.feedback_frame);
            }
            converged_at.is_some() || frame >= opts.max_frames
        } else {
            let world = app.world_mut();
            let mut q = world.query::<&VolumeWorkingSet>();
            q.iter(world).count() == desc.volumes.len()
        };
        if let Some(at) = requested {
            if frame > at + 1 && times.len() < measure as usize {
                times.push(elapsed);
            }
        }
        if ready && requested.is_none() && frame >= 2 {
            app.world_mut()
                .spawn(Screenshot::image(target.clone()))
                .observe(|ev: On<ScreenshotCaptured>, mut c: ResMut<Captured>| c.0 = Some(ev.image.clone()));
            requested = Some(frame);
        }
        let done = app.world().resource::<Captured>().0.is_some();
        if done && times.len() >= measure as usize {
            break;
        }
    }
    let working_sets: Vec<crate::reference::instance::VolumeInstance> = {
        let world = app.world_mut();
        let mut v: Vec<_> = if streaming {
            world.query::<(Entity, &VolumeStream)>().iter(world).map(|(e, s)| (e, s.volume.instance())).collect()
        } else {
            world.query::<(Entity, &VolumeWorkingSet)>().iter(world).map(|(e, w)| (e, w.0.clone())).collect()
        };
        v.sort_by_key(|(e, _)| *e);
        v.into_iter().map(|(_, w)| w).collect()
    };
    let captured =
        app.world_mut().resource_mut::<Captured>().0.take().ok_or_else(|| GpuError::Failed(format!("no frame was captured in {updates} updates")))?;
    let rgba = captured.try_into_dynamic().map_err(|e| GpuError::Failed(format!("captured image: {e}")))?.to_rgba8();
    let mut image = GvImage::new(w, h);
    for (i, p) in rgba.pixels().enumerate() {
        image.pixels[i] = [srgb_to_linear(p[0] as f32 / 255.0), srgb_to_linear(p[1] as f32 / 255.0), srgb_to_linear(p[2] as f32 / 255.0), 1.0];
    }
    times.sort_by(f64::total_cmp);
    let frame_ms = times.get(times.len() / 2).copied().unwrap_or(f64::NAN);
    Ok(GpuFrame { image, adapter, frame_ms, frames: times.len() as u32, working_sets, stream, converged_at })
}
