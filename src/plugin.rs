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

use crate::components::{GigaVoxelsLimits, GigaVoxelsSystems, Residency, VolumeError, VolumeWorkingSet, VoxelCamera, VoxelVolume, camera_frame};
use crate::production::BrickProducer;
use crate::reference::camera::CameraFrame;
use crate::reference::instance::VolumeInstance;
use crate::reference::preload::CameraLod;
use crate::reference::transfer::TransferFunction;
use crate::scene::ProducerDesc;
use crate::scene::load::make_producer;
use crate::structure::{VolumeTree, VoxelKind};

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
