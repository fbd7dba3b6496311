//! Extraction: this frame's visible volumes (their working sets placed by their transforms)
//! and the voxel cameras' settings, copied from the main world; the streaming hand-off
//! ([`ExtractedStreams`]) is filled by `crate::streaming`.

use bevy::math::Affine3A;
use bevy::prelude::*;
use bevy::render::Extract;
use bevy::render::storage::ShaderBuffer;
use bevy::render::sync_world::RenderEntity;

use crate::components::{InvalidTransform, ValidCamera, VolumeWorkingSet, VoxelCamera};
use crate::reference::instance::VolumeInstance;
use crate::render::feedback::VolumeUpload;
use crate::render::pack::PoolLayout;

/// This frame's volumes, in entity order.
#[derive(Resource, Default)]
pub(super) struct ExtractedVolumes {
    pub(super) volumes: Vec<(Entity, VolumeInstance)>,
}

pub(super) fn extract_volumes(
    mut out: ResMut<ExtractedVolumes>,
    volumes: Extract<Query<(Entity, &VolumeWorkingSet, &GlobalTransform, &InheritedVisibility, Has<InvalidTransform>)>>,
) {
    out.volumes.clear();
    for (e, ws, xf, vis, invalid) in &volumes {
        if !vis.get() || invalid {
            continue; // hidden volumes and volumes without a usable transform are not drawn
        }
        let mut instance = ws.0.clone();
        instance.place(xf.affine());
        out.volumes.push((e, instance));
    }
    out.volumes.sort_by_key(|(e, _)| *e);
}

/// A voxel camera's last usable state in the render world: its settings, transform and
/// projection (the pass unprojects with these, not with Bevy's extracted view, which is the
/// camera as it is now, usable or not).
#[derive(Component, Clone, Copy)]
pub(super) struct ExtractedVoxelCamera(pub(super) ValidCamera);

pub(super) fn extract_voxel_cameras(mut commands: Commands, cameras: Extract<Query<(RenderEntity, Option<&ValidCamera>), With<VoxelCamera>>>) {
    for (e, valid) in &cameras {
        match valid {
            Some(valid) => {
                commands.entity(e).insert(ExtractedVoxelCamera(*valid));
            }
            // Never usable yet: no volumes drawn.
            None => {
                commands.entity(e).remove::<(ExtractedVoxelCamera, super::views::ViewRaycast)>();
            }
        }
    }
}

/// What the streaming stages hand the render world each frame. `crate::streaming` (the
/// layer above, which owns the main-world side) extracts into it; without streaming it stays
/// empty and the pools are the preload's.
#[derive(Resource, Default)]
pub struct ExtractedStreams {
    pub generation: u64,
    pub layout: Option<std::sync::Arc<PoolLayout>>,
    /// `world_from_volume` of each laid-out volume, and the same exact in f64
    /// ([`VolumeInstance::placement`]).
    pub transforms: Vec<(Affine3A, bevy::math::DAffine3)>,
    /// LOD scale of each laid-out volume (fault F4: coarsened while its pools overflow).
    pub lod_scales: Vec<f32>,
    pub uploads: Vec<VolumeUpload>,
    pub frame: u32,
    pub readback: Option<Handle<ShaderBuffer>>,
    pub readback_words: u32,
    /// The layout generation whose pools could not be allocated (out of memory, or over the
    /// adapter's limits): handed back to the main world, which shrinks the pools.
    pub allocation_failed: Option<u64>,
    /// The exact mode stops rays this frame.
    pub exact: bool,
}
