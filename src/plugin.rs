//! Wires the engine into Bevy: volumes as entities, per-camera settings, the preload of each
//! volume's working set, and the GPU ray-cast pass.
//!
//! ```text
//!  main world (PostUpdate)                     render world
//!  ───────────────────                         ─────────────────────────────────────────
//!  VoxelVolume + Transform                     ExtractSchedule: extract_volumes, extract_cameras
//!    └─ preload_volumes (GigaVoxelsSystems::     Render/PrepareResources: prepare_pools (pack +
//!       Preload): tree down to the LOD the          upload once per tree set; transforms each frame)
//!       voxel camera needs → VolumeWorkingSet    Render/PrepareBindGroups: prepare_views
//!  VoxelCamera (+ Camera3d, Msaa::Off)         Core3d: voxel_raycast_pass after main_opaque_pass_3d
//! ```
//! With [`Residency::Streaming`] (the default) the preload is replaced by the streaming
//! stages of [`crate::streaming`] (`ReadFeedback → UpdateLru → Request → Produce → Upload`,
//! the same chained [`GigaVoxelsSystems`] set, frame timeline there); the render world
//! then extracts the uploads (`extract_streams`), writes them (`prepare_stream_pools`), and
//! the pass writes and compacts the rays' feedback.

use std::sync::Arc;

use bevy::camera::{Camera3dDepthTextureUsage, Projection};
use bevy::prelude::*;
use bevy::render::render_resource::TextureUsages;

use crate::production::BrickProducer;
use crate::reference::camera::CameraFrame;
use crate::reference::instance::VolumeInstance;
use crate::reference::preload::CameraLod;
use crate::reference::transfer::TransferFunction;
use crate::scene::ProducerDesc;
use crate::scene::load::make_producer;
use crate::structure::tree::TreeLimits;
use crate::structure::{VolumeTree, VoxelKind};

/// A volume in the scene: the unit cube centred on its `Transform`, filled by a producer.
#[derive(Component, Clone)]
#[require(Transform, Visibility)]
pub struct VoxelVolume {
    /// What fills the volume.
    pub producer: ProducerDesc,
}

/// The tree a volume currently draws from (the preload's working set).
#[derive(Component, Clone)]
pub struct VolumeWorkingSet(pub VolumeInstance);

/// Marks a camera that ray-casts volumes, with its settings. Requires `Msaa::Off` (the pass
/// reads the depth buffer as a single-sampled texture; an MSAA camera gets one logged error
/// and no volumes).
#[derive(Component, Clone, Copy, Debug)]
#[require(Camera3d)]
pub struct VoxelCamera {
    /// Cone scale: a voxel may cover `lod_bias` pixels. Default 1.
    pub lod_bias: f32,
    /// Ray-march step in footprints. Default 0.5.
    pub step: f32,
    /// Early ray termination opacity. Default 0.99.
    pub opacity_threshold: f32,
    /// Gradient shading. Default true.
    pub shading: bool,
    /// Quadrilinear mip filtering. Default true.
    pub mip_filtering: bool,
    /// Pre-integrated transfer functions (off: one classified point sample per step). Default true.
    pub preintegration: bool,
    /// Direction towards the light (world). Default (0.4, 0.8, 0.5).
    pub light_dir: Vec3,
    /// kd-restart iteration cap per ray and volume. Default 4096.
    pub max_iterations: u32,
    /// How this camera's rays report what they use and need when streaming. Default usage stamps.
    pub feedback: crate::cache::FeedbackMode,
    /// Colour pixels by tree level or residency instead of the volumes. Default off.
    pub debug: crate::reference::debug_view::DebugView,
    /// The eye in f64 world coordinates, for the volumes' rays, in place of the transform's
    /// f32 translation: a deep zoom (2^40) places the eye where f32 cannot. Keep the
    /// transform's translation near it (meshes are drawn from there). Default none.
    pub eye: Option<bevy::math::DVec3>,
}

impl Default for VoxelCamera {
    fn default() -> Self {
        VoxelCamera::from(&crate::reference::settings::RenderSettings::default())
    }
}

/// The GPU camera of a scene's render settings (the CPU renderer's settings, same meaning).
impl From<&crate::reference::settings::RenderSettings> for VoxelCamera {
    fn from(s: &crate::reference::settings::RenderSettings) -> Self {
        VoxelCamera {
            lod_bias: s.lod_bias,
            step: s.step,
            opacity_threshold: s.opacity_threshold,
            shading: s.shading,
            mip_filtering: s.mip_filtering,
            preintegration: s.preintegration,
            light_dir: Vec3::from(s.light_dir),
            max_iterations: s.max_iterations,
            feedback: crate::cache::FeedbackMode::default(),
            debug: Default::default(),
            eye: None,
        }
    }
}

/// Pool capacities per volume for the preload (their VRAM cost: [`TreeLimits`]).
#[derive(Resource, Clone, Copy, Debug, Default)]
pub struct GigaVoxelsLimits(pub TreeLimits);

/// The engine's main-world stages in `PostUpdate`, chained in this order after transform
/// propagation; order your systems against them (timeline: [`crate::streaming`]).
#[derive(SystemSet, Debug, Clone, PartialEq, Eq, Hash)]
pub enum GigaVoxelsSystems {
    /// Builds each new volume's working set for the voxel camera ([`Residency::Preload`]).
    Preload,
    /// Streaming: new volumes get an empty cache; compact feedback lists that arrived are decoded.
    ReadFeedback,
    /// Streaming: used tiles and bricks are stamped; subdivision requests collected.
    UpdateLru,
    /// Streaming: requests deduplicated, ordered, capped, handed to producer tasks.
    Request,
    /// Streaming: finished tasks collected without blocking and inserted (LRU eviction).
    Produce,
    /// Streaming: changed tiles and bricks prepared for the render world.
    Upload,
}

pub use crate::streaming::Residency;

/// Why a volume could not be prepared; logged once per volume.
#[derive(Component, Debug)]
pub struct VolumeError(pub String);

/// The main-world half of the engine: components, limits and the preload stage.
pub struct GigaVoxelsCorePlugin;

impl Plugin for GigaVoxelsCorePlugin {
    fn build(&self, app: &mut App) {
        // After transform propagation: the preload needs this frame's GlobalTransforms.
        use GigaVoxelsSystems::*;
        let preload = |r: Res<Residency>| matches!(*r, Residency::Preload);
        app.init_resource::<GigaVoxelsLimits>()
            .configure_sets(
                PostUpdate,
                (Preload, ReadFeedback, UpdateLru, Request, Produce, Upload).chain().after(bevy::transform::TransformSystems::Propagate),
            )
            .add_systems(PostUpdate, (enable_depth_sampling, reset_changed_working_sets, preload_volumes.run_if(preload)).chain().in_set(Preload))
            .add_plugins((crate::streaming::StreamingPlugin, crate::materials::HypertextureMaterialPlugin));
    }
}

/// The whole engine: the core plugin and the GPU ray-cast pass; each part can be swapped.
pub struct GigaVoxelsPlugin;

impl PluginGroup for GigaVoxelsPlugin {
    fn build(self) -> bevy::app::PluginGroupBuilder {
        bevy::app::PluginGroupBuilder::start::<Self>().add(GigaVoxelsCorePlugin).add(crate::render::pass::VoxelRaycastPlugin)
    }
}

/// The pass samples the opaque depth: voxel cameras need `TEXTURE_BINDING` on it.
fn enable_depth_sampling(mut cameras: Query<&mut Camera3d, Added<VoxelCamera>>) {
    for mut cam in &mut cameras {
        let usage = TextureUsages::from(cam.depth_texture_usages) | TextureUsages::TEXTURE_BINDING;
        cam.depth_texture_usages = Camera3dDepthTextureUsage::from(usage);
    }
}

/// The Bevy projection and transform of a scene camera rendering `width × height`.
pub fn bevy_camera(cam: &crate::reference::camera::Camera, width: u32, height: u32) -> (PerspectiveProjection, Transform) {
    let projection =
        PerspectiveProjection { fov: cam.fov_y_degrees.to_radians(), near: cam.near, far: 1000.0, aspect_ratio: width as f32 / height as f32, ..default() };
    // The view direction in f64: far from the origin (or 2^-40 from a surface) the f32
    // difference of the two points would be off by their ulps.
    let forward = (bevy::math::DVec3::from(cam.look_at) - bevy::math::DVec3::from(cam.position)).as_vec3();
    let transform = Transform::from_translation(Vec3::from(cam.position.map(|x| x as f32))).looking_to(forward, Vec3::from(cam.up));
    (projection, transform)
}

/// The CPU camera frame of a Bevy camera (perspective only), at `eye` when given (f64).
pub fn camera_frame(transform: &GlobalTransform, projection: &Projection, eye: Option<bevy::math::DVec3>) -> Option<CameraFrame> {
    let Projection::Perspective(p) = projection else { return None };
    let (_, rotation, position) = transform.to_scale_rotation_translation();
    Some(CameraFrame {
        position: eye.unwrap_or(position.as_dvec3()),
        forward: rotation * Vec3::NEG_Z,
        right: rotation * Vec3::X,
        up: rotation * Vec3::Y,
        tan_half: (p.fov * 0.5).tan(),
        near: p.near,
    })
}

/// A volume whose producer changed (e.g. a reloaded material) is preloaded again.
fn reset_changed_working_sets(mut commands: Commands, changed: Query<Entity, (Changed<VoxelVolume>, With<VolumeWorkingSet>)>) {
    for entity in &changed {
        commands.entity(entity).remove::<VolumeWorkingSet>();
    }
}

fn preload_volumes(
    mut commands: Commands,
    limits: Res<GigaVoxelsLimits>,
    volumes: Query<(Entity, &VoxelVolume, &GlobalTransform), (Without<VolumeWorkingSet>, Without<VolumeError>, Without<crate::materials::AwaitingMaterial>)>,
    cameras: Query<(&Camera, &GlobalTransform, &Projection, &VoxelCamera)>,
) {
    let Some((camera, cam_xf, projection, settings)) = cameras.iter().find(|(c, ..)| c.is_active) else { return };
    let Some(size) = camera.physical_viewport_size() else { return };
    let Some(frame) = camera_frame(cam_xf, projection, settings.eye) else {
        error!("gigavoxels: voxel cameras must use a perspective projection");
        return;
    };
    for (entity, volume, xf) in &volumes {
        match build_working_set(&volume.producer, xf.affine(), frame, size, settings.lod_bias, *limits) {
            Ok(ws) => {
                commands.entity(entity).insert(VolumeWorkingSet(ws));
            }
            Err(e) => {
                error!("gigavoxels: volume {entity}: {e}");
                commands.entity(entity).insert(VolumeError(e));
            }
        }
    }
}

/// Produces a volume's tree down to the LOD a camera needs.
pub fn build_working_set(
    producer: &ProducerDesc,
    world_from_entity: bevy::math::Affine3A,
    frame: CameraFrame,
    size: UVec2,
    lod_bias: f32,
    limits: GigaVoxelsLimits,
) -> Result<VolumeInstance, String> {
    let (producer, tf): (Arc<dyn BrickProducer>, Option<TransferFunction>) = make_producer(producer, std::path::Path::new(".")).map_err(|e| e.to_string())?;
    let world_from_volume = world_from_entity * bevy::math::Affine3A::from_translation(Vec3::splat(-0.5));
    let info = producer.info();
    let policy = CameraLod::new(frame, world_from_volume, size.x, size.y, lod_bias, info.n, info.m);
    let tree = VolumeTree::build(producer.as_ref(), &policy, limits.0).map_err(|e| e.to_string())?;
    let instance = VolumeInstance { tree: Arc::new(tree), producer, world_from_volume, transfer: None };
    Ok(match (info.kind, tf) {
        (VoxelKind::Scalar, Some(tf)) => instance.with_transfer(tf),
        (VoxelKind::Scalar, None) => instance.with_transfer(TransferFunction::default_scan()),
        _ => instance,
    })
}
