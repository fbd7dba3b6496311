//! The engine's public ECS types, owned here and imported from here by every other module:
//! the components a user puts on entities ([`VoxelVolume`] on a volume, [`VoxelCamera`] on a
//! camera), the resources that choose how data reaches the GPU ([`Residency`],
//! [`GigaVoxelsLimits`]), the chained stage set users order their systems against
//! ([`GigaVoxelsSystems`]), and the conversions between a Bevy camera and the CPU twin's
//! camera frame. The main-world stages (`crate::plugin`, `crate::streaming`) and the render
//! world (`crate::render`) both read them, so they sit below both.

use bevy::camera::Projection;
use bevy::prelude::*;

use std::sync::Arc;

use crate::cache::StreamingConfig;
use crate::production::BrickProducer;
use crate::reference::camera::CameraFrame;
use crate::reference::instance::VolumeInstance;
use crate::reference::transfer::TransferFunction;
use crate::scene::ProducerDesc;
use crate::structure::tree::TreeLimits;

/// A volume in the scene: the unit cube centred on its `Transform`, filled by a producer.
#[derive(Component, Clone)]
#[require(Transform, Visibility)]
pub struct VoxelVolume {
    /// What fills the volume.
    pub producer: ProducerDesc,
}

/// The application's own producer for a volume (a simulation's output, a store behind its
/// own reader): on a [`VoxelVolume`]'s entity it fills the volume in place of the
/// description. Inserting or replacing it starts the volume again from an empty cache.
#[derive(Component, Clone)]
pub struct VolumeProducer {
    pub producer: Arc<dyn BrickProducer>,
    /// A scalar producer's transfer function. Default: `TransferFunction::default_scan`.
    pub transfer: Option<TransferFunction>,
}

impl VoxelVolume {
    /// The producer that fills the volume: `custom` if the entity has one, else the one its
    /// description makes (paths relative to the working directory).
    pub fn make_producer(&self, custom: Option<&VolumeProducer>) -> Result<(Arc<dyn BrickProducer>, Option<TransferFunction>), String> {
        match custom {
            Some(c) => Ok((c.producer.clone(), c.transfer.clone())),
            None => crate::scene::load::make_producer(&self.producer, std::path::Path::new(".")).map_err(|e| e.to_string()),
        }
    }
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

/// A volume's own fixed streaming pools, in place of [`Residency::Streaming`]'s
/// `StreamingConfig::pool` (volumes of one scene can need very different pools: a brick slot
/// of M = 27 costs 25× one of M = 8). Optional; read when the volume's stream starts.
#[derive(Component, Clone, Copy, Debug, PartialEq)]
pub struct VolumePool(pub TreeLimits);

/// Streaming pools that did not fit the adapter (fault F6): a pool allocation that failed
/// (out of memory) or a layout over the adapter's limits halves every volume's pools and
/// restarts their streams, until they fit; the user is told once. Set by the engine.
#[derive(Resource, Clone, Copy, Debug, Default, PartialEq)]
pub struct PoolShrink {
    /// Halvings applied to every volume's configured pools (0: as configured).
    pub halvings: u32,
    /// The layout generation whose allocation the render world reported failed.
    pub failed_generation: Option<u64>,
    /// The user was told (once).
    told: bool,
}

impl PoolShrink {
    /// Most halvings (1/256 of the configured pools) before the failure is an error.
    pub const MAX_HALVINGS: u32 = 8;

    /// Records one more halving for `why`; false when [`Self::MAX_HALVINGS`] are used up.
    /// Logs a warning the first time.
    pub fn halve(&mut self, why: &str) -> bool {
        if self.halvings >= Self::MAX_HALVINGS {
            return false;
        }
        self.halvings += 1;
        if !self.told {
            warn!("gigavoxels: the streaming pools do not fit the adapter ({why}); halving every volume's pools until they fit");
            self.told = true;
        }
        true
    }

    /// `limits` after the halvings (at least 2 tiles and 1 slot).
    pub fn apply(&self, limits: TreeLimits) -> TreeLimits {
        TreeLimits { node_tiles: (limits.node_tiles >> self.halvings).max(2), brick_slots: (limits.brick_slots >> self.halvings).max(1) }
    }
}

/// Why a volume could not be prepared; logged once per volume.
#[derive(Component, Debug)]
pub struct VolumeError(pub String);

/// A volume whose transform cannot place it (NaN or infinite, or a zero scale: testing.md
/// H13): it is not preloaded, streamed or drawn while it has one, and the other volumes draw
/// as if it were absent. Added (with one logged error) when the transform becomes unusable,
/// removed when it is usable again.
#[derive(Component, Clone, Debug, PartialEq)]
pub struct InvalidTransform(pub String);

/// The last usable state of a voxel camera (testing.md H13), what the preload, the streaming
/// stages and the pass use: a camera whose transform, projection or settings become unusable
/// (NaN or infinite values, a zero-length forward, a field of view or near plane ≤ 0) keeps
/// drawing the volumes from here, with one logged error ([`InvalidCamera`]). A camera that
/// never had a usable state draws no volumes.
#[derive(Component, Clone, Copy, Debug)]
pub struct ValidCamera {
    /// The CPU twin's frame (the preload's LOD, the streaming requests' order).
    pub frame: CameraFrame,
    /// The transform and projection matrix the pass unprojects with (Bevy's extracted view
    /// of the same frame while the camera is usable).
    pub world_from_view: bevy::math::Affine3A,
    pub clip_from_view: Mat4,
    pub settings: VoxelCamera,
}

/// Why a voxel camera is unusable now; it draws from its [`ValidCamera`] meanwhile.
#[derive(Component, Clone, Debug, PartialEq)]
pub struct InvalidCamera(pub String);

/// The `world_from_volume` of a volume entity's transform (the unit cube centred on it), if it
/// can place the volume ([`crate::reference::instance::check_world_from_volume`]).
pub fn volume_transform(xf: &GlobalTransform) -> Result<bevy::math::Affine3A, crate::reference::instance::TransformError> {
    crate::reference::instance::check_world_from_volume(xf.affine() * bevy::math::Affine3A::from_translation(Vec3::splat(-0.5)))
}

/// Whether a camera transform gives a view: finite, with a unit forward, right and up (a NaN or
/// zero rotation or a zero scale does not). Bevy's own systems need one too (its frustum
/// update panics on a NaN direction in debug builds).
pub fn usable_view_transform(xf: &GlobalTransform) -> Result<(), String> {
    if !xf.affine().is_finite() {
        return Err("transform is not finite".into());
    }
    let (_, rotation, _) = xf.to_scale_rotation_translation();
    let unit = |v: Vec3| v.is_finite() && (v.length() - 1.0).abs() < 1e-3;
    let (forward, back) = (rotation * Vec3::NEG_Z, (xf.affine().matrix3 * Vec3::Z).normalize());
    if !(unit(forward) && unit(rotation * Vec3::X) && unit(rotation * Vec3::Y) && unit(back.into())) {
        return Err(format!("view direction {forward} is not a unit vector (rotation {rotation})"));
    }
    Ok(())
}

/// A voxel camera's state if every part the volumes' rays depend on is usable: a perspective
/// projection with a finite field of view in (0°, 179°], a finite near plane > 0 and aspect
/// ratio > 0, an invertible finite projection matrix, a finite transform with a unit forward,
/// a finite eye, and settings in range. Otherwise what is wrong.
pub fn validate_camera(camera: &Camera, xf: &GlobalTransform, projection: &Projection, settings: &VoxelCamera) -> Result<ValidCamera, String> {
    let Projection::Perspective(p) = projection else { return Err("voxel cameras must use a perspective projection".into()) };
    if !(p.fov.is_finite() && p.fov > 0.0 && p.fov <= 179f32.to_radians()) {
        return Err(format!("field of view {}° is outside (0°, 179°]", p.fov.to_degrees()));
    }
    if !(p.near.is_finite() && p.near > 0.0) {
        return Err(format!("near plane {} must be finite and > 0", p.near));
    }
    if !(p.aspect_ratio.is_finite() && p.aspect_ratio > 0.0) {
        return Err(format!("aspect ratio {} must be finite and > 0", p.aspect_ratio));
    }
    let clip_from_view = camera.clip_from_view();
    if !(clip_from_view.is_finite() && clip_from_view.inverse().is_finite()) {
        return Err("projection matrix is not finite or not invertible".into());
    }
    usable_view_transform(xf)?;
    if settings.eye.is_some_and(|e| !e.is_finite()) {
        return Err("eye is not finite".into());
    }
    let Some(frame) = camera_frame(xf, projection, settings.eye) else { unreachable!("perspective checked above") };
    let world_from_view = xf.affine();
    let s = settings;
    let range = |name: &str, v: f32, ok: bool, want: &str| if ok { Ok(()) } else { Err(format!("`{name}` = {v} must be {want}")) };
    range("lod_bias", s.lod_bias, s.lod_bias.is_finite() && s.lod_bias > 0.0, "finite and > 0")?;
    range("step", s.step, s.step.is_finite() && s.step > 0.0, "finite and > 0")?;
    range("opacity_threshold", s.opacity_threshold, s.opacity_threshold > 0.0 && s.opacity_threshold <= 1.0, "in (0, 1]")?;
    if !(s.light_dir.is_finite() && s.light_dir.length() > 0.0) {
        return Err(format!("`light_dir` = {} must be finite and not zero", s.light_dir));
    }
    range("max_iterations", 0.0, s.max_iterations > 0, "≥ 1")?;
    Ok(ValidCamera { frame, world_from_view, clip_from_view, settings: *settings })
}

/// How volumes get their data on the GPU.
#[derive(Resource, Clone, Debug, PartialEq)]
pub enum Residency {
    /// Each volume's tree is built once down to the camera's LOD and uploaded whole.
    Preload,
    /// Ray-guided streaming into fixed pools (the default).
    Streaming(StreamingConfig),
}

impl Default for Residency {
    fn default() -> Self {
        Residency::Streaming(StreamingConfig::default())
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
