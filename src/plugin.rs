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
//!
//! Bad input (testing.md H13) is checked first in the `Preload` set, every frame: a volume
//! whose transform cannot place it gets [`InvalidTransform`] (one error; not built, streamed
//! or drawn), a voxel camera keeps its last usable state in [`ValidCamera`] (one error and
//! [`InvalidCamera`] while it is unusable), which every later stage and the pass read.

use std::sync::Arc;

use bevy::camera::{Camera3dDepthTextureUsage, Projection};
use bevy::prelude::*;
use bevy::render::render_resource::TextureUsages;

use crate::components::{
    GigaVoxelsLimits, GigaVoxelsSystems, InvalidCamera, InvalidTransform, Residency, ValidCamera, VolumeError, VolumeProducer, VolumeWorkingSet, VoxelCamera,
    VoxelVolume, usable_view_transform, validate_camera, volume_transform,
};
use crate::production::BrickProducer;
use crate::reference::camera::CameraFrame;
use crate::reference::instance::VolumeInstance;
use crate::reference::preload::CameraLod;
use crate::reference::transfer::TransferFunction;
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
            // The cameras are checked after Bevy computed their projection matrices.
            .configure_sets(PostUpdate, Preload.after(bevy::camera::CameraUpdateSystems))
            .add_systems(
                PostUpdate,
                (
                    check_volume_transforms,
                    check_cameras.before(bevy::camera::visibility::VisibilitySystems::UpdateFrusta),
                    enable_depth_sampling,
                    reset_changed_working_sets,
                    preload_volumes.run_if(preload),
                )
                    .chain()
                    .in_set(Preload),
            )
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

/// Marks volumes whose transform cannot place them ([`InvalidTransform`]): one error when a
/// transform becomes unusable, not one per frame; the marker goes when it is usable again.
fn check_volume_transforms(mut commands: Commands, volumes: Query<(Entity, &GlobalTransform, Option<&InvalidTransform>), With<VoxelVolume>>) {
    for (entity, xf, marked) in &volumes {
        match (volume_transform(xf), marked) {
            (Err(e), None) => {
                error!("gigavoxels: volume {entity}: {e} ({:?}); it is not drawn until its transform is usable", xf.to_scale_rotation_translation());
                commands.entity(entity).insert(InvalidTransform(e.to_string()));
            }
            (Ok(_), Some(_)) => {
                info!("gigavoxels: volume {entity}: its transform is usable again");
                commands.entity(entity).remove::<InvalidTransform>();
            }
            _ => {}
        }
    }
}

/// Keeps each voxel camera's last usable state ([`ValidCamera`]); a camera that becomes
/// unusable gets one error and [`InvalidCamera`] until it is usable again. An unusable
/// transform is also replaced in the camera's `GlobalTransform` (not in the user's
/// `Transform`) by the last usable one, or the identity before there was one: Bevy's own
/// systems read it after this (its frustum update panics on a NaN direction in debug builds).
#[allow(clippy::type_complexity)]
fn check_cameras(
    mut commands: Commands,
    mut cameras: Query<(Entity, &Camera, &mut GlobalTransform, Option<&Transform>, &Projection, &VoxelCamera, Option<&InvalidCamera>, Option<&ValidCamera>)>,
) {
    for (entity, camera, mut xf, local, projection, settings, marked, last) in &mut cameras {
        if camera.physical_viewport_size().is_none() {
            continue; // no target yet: Bevy has not computed its projection matrix
        }
        // The user's own transform too: the global one may still be the substitute below.
        let checked =
            local.map_or(Ok(()), |t| usable_view_transform(&GlobalTransform::from(*t))).and_then(|_| validate_camera(camera, &xf, projection, settings));
        match checked {
            Ok(valid) => {
                let mut e = commands.entity(entity);
                e.insert(valid);
                if marked.is_some() {
                    info!("gigavoxels: camera {entity} is usable again");
                    e.remove::<InvalidCamera>();
                }
            }
            Err(why) => {
                if marked.is_none() {
                    error!("gigavoxels: camera {entity}: {why}; the volumes are drawn from its last usable state");
                    commands.entity(entity).insert(InvalidCamera(why));
                }
                if usable_view_transform(&xf).is_err() {
                    *xf = last.map_or(GlobalTransform::IDENTITY, |v| GlobalTransform::from(v.world_from_view));
                }
            }
        }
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
fn reset_changed_working_sets(mut commands: Commands, changed: Query<Entity, (Or<(Changed<VoxelVolume>, Changed<VolumeProducer>)>, With<VolumeWorkingSet>)>) {
    for entity in &changed {
        commands.entity(entity).remove::<VolumeWorkingSet>();
    }
}

fn preload_volumes(
    mut commands: Commands,
    limits: Res<GigaVoxelsLimits>,
    volumes: Query<
        (Entity, &VoxelVolume, &GlobalTransform, Option<&VolumeProducer>),
        (Without<VolumeWorkingSet>, Without<VolumeError>, Without<InvalidTransform>, Without<crate::materials::AwaitingMaterial>),
    >,
    cameras: Query<(&Camera, &ValidCamera)>,
) {
    // The active camera's last usable state (none yet: nothing to build for).
    let Some((camera, valid)) = cameras.iter().find(|(c, _)| c.is_active) else { return };
    let Some(size) = camera.physical_viewport_size() else { return };
    for (entity, volume, xf, custom) in &volumes {
        match volume.make_producer(custom).and_then(|made| build_working_set(made, xf.affine(), valid.frame, size, valid.settings.lod_bias, *limits)) {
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
    (producer, tf): (Arc<dyn BrickProducer>, Option<TransferFunction>),
    world_from_entity: bevy::math::Affine3A,
    frame: CameraFrame,
    size: UVec2,
    lod_bias: f32,
    limits: GigaVoxelsLimits,
) -> Result<VolumeInstance, String> {
    let (world_from_volume, placement) = crate::reference::instance::volume_frames(world_from_entity);
    let info = producer.info();
    let policy = CameraLod::new(frame, placement, size.x, size.y, lod_bias, info.n, info.m);
    let tree = VolumeTree::build(producer.as_ref(), &policy, limits.0).map_err(|e| e.to_string())?;
    let instance = VolumeInstance { placement, ..VolumeInstance::new(Arc::new(tree), producer, world_from_volume) };
    Ok(match (info.kind, tf) {
        (VoxelKind::Scalar, Some(tf)) => instance.with_transfer(tf),
        (VoxelKind::Scalar, None) => instance.with_transfer(TransferFunction::default_scan()),
        _ => instance,
    })
}
