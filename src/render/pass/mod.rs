//! The GPU ray-cast pass: pools in the render world, per-view bind groups, and
//! `voxel_raycast_pass`, a system in Bevy 0.19's `Core3d` schedule (its replacement for
//! render-graph nodes), ordered after the opaque pass so rays stop at mesh depth and the
//! volumes composite over what is behind them; transparent meshes draw afterwards.
//!
//! Pools: the node pool is one storage buffer of `vec2<u32>` nodes, the brick pool one
//! `Rgba16Float` 3D texture sampled with hardware trilinear filtering
//! ([`super::pack`]).
//!
//! * Preload: the pools are packed and uploaded when the set of working sets changes; per
//!   frame only the volume table (transforms) and per-view uniforms are written.
//! * Streaming ([`crate::streaming`]): the pools are created empty at the layout's fixed
//!   capacity, with the feedback buffers; each frame's uploads are written tile by tile
//!   (`write_buffer`) and slot by slot (`write_texture`). The pass is specialised on the
//!   camera's feedback mode: usage stamps (group 2, storage atomics) or node lists (3 extra
//!   `Rgba32Uint` colour targets); after it a one-workgroup compute pass compacts the
//!   feedback into the buffer Bevy's `Readback` copies (`shaders/compact*.wgsl`).
//!
//! One file per phase, in frame order:
//!
//! | file | phase | schedule |
//! |---|---|---|
//! | [`extract`] | the volumes, voxel cameras and streaming hand-off copied from the main world | `ExtractSchedule` |
//! | [`pools`] | the node pool, brick atlas, volume table and feedback buffers; uploads written, GPU producers run | `Render/PrepareResources` |
//! | [`pipeline`] | bind group layouts, the compaction kernels, the pass specialised per feedback mode | `RenderStartup`, on demand |
//! | [`views`] | per-view uniforms, origin tables and the pass's bind groups | `Render/PrepareBindGroups` |
//! | [`compaction`] | per-view feedback bind groups, and the compaction dispatch after the draw | `Render/PrepareBindGroups`, `Core3d` |
//! | [`draw`] | `voxel_raycast_pass`: the fullscreen ray-cast draw, then the compaction | `Core3d` |
//!
//! The compacted list is read back by Bevy's `Readback` (owned by `crate::streaming`, which
//! also extracts its hand-off into [`ExtractedStreams`]).

mod compaction;
mod draw;
mod extract;
mod pipeline;
mod pools;
mod views;

use bevy::core_pipeline::core_3d::{main_opaque_pass_3d, main_transparent_pass_3d};
use bevy::core_pipeline::{Core3d, Core3dSystems};
use bevy::prelude::*;
use bevy::render::render_resource::SpecializedRenderPipelines;
use bevy::render::{ExtractSchedule, Render, RenderApp, RenderStartup, RenderSystems};
use bevy::shader::Shader;

pub use draw::voxel_raycast_pass;
pub use extract::ExtractedStreams;
pub use pipeline::PassFeedback;
pub use pools::GpuPools;
pub use views::{ViewRaycast, eye_origins, pixel_ray_from_view, view_params};

/// WGSL sources, embedded so the plugin works from any working directory.
const LIBRARIES: &[(&str, &str)] = &[
    ("gv/node.wgsl", include_str!("../../../shaders/gv/node.wgsl")),
    ("gv/addressing.wgsl", include_str!("../../../shaders/gv/addressing.wgsl")),
    ("gv/brick.wgsl", include_str!("../../../shaders/gv/brick.wgsl")),
    ("gv/shading.wgsl", include_str!("../../../shaders/gv/shading.wgsl")),
    ("gv/bindings.wgsl", include_str!("../../../shaders/gv/bindings.wgsl")),
    ("gv/transfer.wgsl", include_str!("../../../shaders/gv/transfer.wgsl")),
    ("gv/marks.wgsl", include_str!("../../../shaders/gv/marks.wgsl")),
    ("gv/traverse.wgsl", include_str!("../../../shaders/gv/traverse.wgsl")),
    ("gv/view.wgsl", include_str!("../../../shaders/gv/view.wgsl")),
    ("gv/scan.wgsl", include_str!("../../../shaders/gv/scan.wgsl")),
];
const RAYCAST: &str = include_str!("../../../shaders/raycast.wgsl");
const COMPACT: &str = include_str!("../../../shaders/compact.wgsl");
const COMPACT_LISTS: &str = include_str!("../../../shaders/compact_lists.wgsl");

/// The ray-cast pass and its pools.
pub struct VoxelRaycastPlugin;

#[derive(Resource)]
/// Keeps the embedded shaders alive (imports resolve only while the libraries are loaded).
struct ShaderHandles {
    _libraries: Vec<Handle<Shader>>,
    _raycast: Handle<Shader>,
    _compact: Handle<Shader>,
    _compact_lists: Handle<Shader>,
}

impl Plugin for VoxelRaycastPlugin {
    fn build(&self, app: &mut App) {
        let mut shaders = app.world_mut().resource_mut::<Assets<Shader>>();
        let libraries = LIBRARIES.iter().map(|(path, src)| shaders.add(Shader::from_wgsl(*src, *path))).collect();
        let raycast = shaders.add(Shader::from_wgsl(RAYCAST, "raycast.wgsl"));
        let compact = shaders.add(Shader::from_wgsl(COMPACT, "compact.wgsl"));
        let compact_lists = shaders.add(Shader::from_wgsl(COMPACT_LISTS, "compact_lists.wgsl"));
        let handles = ShaderHandles { _libraries: libraries, _raycast: raycast.clone(), _compact: compact.clone(), _compact_lists: compact_lists.clone() };
        app.insert_resource(handles);
        let Some(render_app) = app.get_sub_app_mut(RenderApp) else { return };
        render_app
            .insert_resource(RaycastShader(raycast, compact, compact_lists))
            .init_resource::<extract::ExtractedVolumes>()
            .init_resource::<ExtractedStreams>()
            .init_resource::<SpecializedRenderPipelines<pipeline::RaycastPipeline>>()
            .add_systems(RenderStartup, pipeline::init_raycast_pipeline)
            .add_systems(ExtractSchedule, (extract::extract_volumes, extract::extract_voxel_cameras))
            .add_systems(
                Render,
                (
                    (pools::prepare_pools, pools::prepare_stream_pools).in_set(RenderSystems::PrepareResources),
                    views::prepare_views.in_set(RenderSystems::PrepareBindGroups),
                ),
            )
            .add_systems(Core3d, voxel_raycast_pass.after(main_opaque_pass_3d).before(main_transparent_pass_3d).in_set(Core3dSystems::MainPass));
    }
}

/// The pass's entry shaders: ray cast, stamp compaction, node-list compaction.
#[derive(Resource, Clone)]
struct RaycastShader(Handle<Shader>, Handle<Shader>, Handle<Shader>);
