//! Per-view resource preparation: the ray parameters, the view uniform (eye-relative
//! unprojection), the eye's origin table in every volume (f64, camera-relative traversal),
//! and the pass's two main bind groups, rebuilt only when what they bind changes. The
//! view's feedback bind groups come from [`super::compaction`].

use bevy::math::{Affine3A, Mat4, Vec4Swizzles};
use bevy::prelude::*;
use bevy::render::camera::ExtractedCamera;
use bevy::render::render_asset::RenderAssets;
use bevy::render::render_resource::*;
use bevy::render::renderer::{RenderDevice, RenderQueue};
use bevy::render::storage::GpuShaderBuffer;
use bevy::render::view::{ExtractedView, Msaa, ViewDepthTexture};

use super::compaction::{ExactRays, NodeListTargets, ViewFeedback, ViewFeedbackInputs, prepare_view_feedback};
use super::extract::{ExtractedStreams, ExtractedVolumes, ExtractedVoxelCamera};
use super::pipeline::RaycastPipeline;
use super::pools::GpuPools;
use crate::reference::camera::PixelRay;
use crate::reference::origin::{ORIGIN_LEVELS, OriginLevel, origin_table};
use crate::reference::render::local_origin;
use crate::render::gpu_types::{GpuRayParams, GpuViewParams};

/// Per-view buffers of the pass (ray params, view, the eye's origin table per volume), kept
/// across frames.
#[derive(Component, Clone)]
pub(super) struct RaycastUniforms {
    params: Buffer,
    view: Buffer,
    origins: Buffer,
}

/// Per-view pipeline and bind groups of the ray-cast pass.
#[derive(Component)]
pub struct ViewRaycast {
    pub(super) pipeline: CachedRenderPipelineId,
    pub(super) pools: BindGroup,
    pub(super) view: BindGroup,
    /// What `pools` and `view` bind: they are rebuilt only when one of these changes.
    pub(super) key: BindKey,
    pub(super) feedback: ViewFeedback,
}

/// The resources of a view's two main bind groups (uniforms, node and volume buffers,
/// transfer table; atlas and depth views).
#[derive(Clone, Copy, PartialEq)]
pub(super) struct BindKey([BufferId; 6], [TextureViewId; 2]);

pub(super) fn prepare_views(
    mut commands: Commands,
    device: Res<RenderDevice>,
    cache: Res<PipelineCache>,
    pipeline: Option<Res<RaycastPipeline>>,
    mut pipelines: ResMut<SpecializedRenderPipelines<RaycastPipeline>>,
    pools: Option<Res<GpuPools>>,
    extracted: Res<ExtractedVolumes>,
    queue: Res<RenderQueue>,
    views: Query<(
        Entity,
        &ExtractedView,
        &ExtractedCamera,
        &ViewDepthTexture,
        &Msaa,
        &ExtractedVoxelCamera,
        Option<&RaycastUniforms>,
        Option<&NodeListTargets>,
        Option<&ExactRays>,
        Option<&ViewRaycast>,
    )>,
    streams: Res<ExtractedStreams>,
    shader_buffers: Res<RenderAssets<GpuShaderBuffer>>,
    mut warned: Local<bool>,
) {
    let (Some(pipeline), Some(pools)) = (pipeline, pools) else { return };
    for (entity, view, camera, depth, msaa, settings, uniforms, lists, exact, previous) in &views {
        if *msaa != Msaa::Off {
            if !*warned {
                error!("gigavoxels: voxel cameras need `Msaa::Off` (the pass samples the depth buffer); this camera draws no volumes");
                *warned = true;
            }
            commands.entity(entity).remove::<ViewRaycast>();
            continue;
        }
        let Some(size) = camera.physical_viewport_size else { continue };
        // The camera's last usable state (testing.md H13), the same as `view` while usable.
        let valid = &settings.0;
        let mut params = GpuRayParams::new(&valid.settings, extracted.volumes.len() as u32);
        if let Some(fb) = &pools.feedback {
            params.volume_count = pools.volume_templates.len() as u32;
            params.frame = fb.frame;
        }
        let gv_view = view_params(valid.clip_from_view, valid.world_from_view, view.viewport, size);
        let eye = valid.settings.eye.unwrap_or_else(|| Vec3::from(valid.world_from_view.translation).as_dvec3());
        let origins = eye_origins(&pools.frames, pools.volume_templates.len(), eye);
        // Uniform buffers live with the view and are rewritten in place each frame.
        let uniforms = match uniforms.filter(|u| u.origins.size() >= origins.len() as u64) {
            Some(u) => {
                queue.write_buffer(&u.params, 0, bytemuck::bytes_of(&params));
                queue.write_buffer(&u.view, 0, bytemuck::bytes_of(&gv_view));
                queue.write_buffer(&u.origins, 0, &origins);
                u.clone()
            }
            None => {
                let uniform = |label: &str, bytes: &[u8]| {
                    device.create_buffer_with_data(&BufferInitDescriptor {
                        label: Some(label),
                        contents: bytes,
                        usage: BufferUsages::UNIFORM | BufferUsages::COPY_DST,
                    })
                };
                let origins = device.create_buffer_with_data(&BufferInitDescriptor {
                    label: Some("gv_origins"),
                    contents: &origins,
                    usage: BufferUsages::STORAGE | BufferUsages::COPY_DST,
                });
                let u = RaycastUniforms {
                    params: uniform("gv_params", bytemuck::bytes_of(&params)),
                    view: uniform("gv_view", bytemuck::bytes_of(&gv_view)),
                    origins,
                };
                commands.entity(entity).insert(u.clone());
                u
            }
        };
        let (params_buf, view_buf) = (&uniforms.params, &uniforms.view);
        let key = BindKey(
            [params_buf.id(), pools.nodes.id(), pools.volumes.id(), pools.tf.id(), view_buf.id(), uniforms.origins.id()],
            [pools.atlas_view.id(), depth.view().id()],
        );
        let (pools_group, view_group) = match previous.filter(|p| p.key == key) {
            Some(p) => (p.pools.clone(), p.view.clone()),
            None => make_main_groups(&device, &cache, &pipeline, &pools, &uniforms, depth),
        };
        let target_size = camera.physical_target_size.unwrap_or(size);
        let view_fb = ViewFeedbackInputs { entity, size, target_size, mode: valid.settings.feedback, lists, exact };
        let Some((feedback, mode)) = prepare_view_feedback(&mut commands, &device, &queue, &cache, &pipeline, &pools, &streams, &shader_buffers, view_fb)
        else {
            continue; // the readback buffer is not on the GPU yet
        };
        let id = pipelines.specialize(&cache, &pipeline, (view.target_format, mode));
        commands.entity(entity).insert(ViewRaycast { pipeline: id, pools: pools_group, view: view_group, key, feedback });
    }
}

/// The pass's bind groups 0 (pools) and 1 (view).
fn make_main_groups(
    device: &RenderDevice,
    cache: &PipelineCache,
    pipeline: &RaycastPipeline,
    pools: &GpuPools,
    uniforms: &RaycastUniforms,
    depth: &ViewDepthTexture,
) -> (BindGroup, BindGroup) {
    let (params_buf, view_buf) = (&uniforms.params, &uniforms.view);
    let pools_group = device.create_bind_group(
        "gv_pools",
        &cache.get_bind_group_layout(&pipeline.pools_layout),
        &BindGroupEntries::sequential((
            params_buf.as_entire_binding(),
            pools.nodes.as_entire_binding(),
            pools.volumes.as_entire_binding(),
            &pools.atlas_view,
            &pools.sampler,
            pools.tf.as_entire_binding(),
            uniforms.origins.as_entire_binding(),
        )),
    );
    let view_group = device.create_bind_group(
        "gv_view",
        &cache.get_bind_group_layout(&pipeline.view_layout),
        &BindGroupEntries::sequential((view_buf.as_entire_binding(), depth.view())),
    );
    (pools_group, view_group)
}

/// The eye's origin table in every volume (`ORIGIN_LEVELS` entries each, in volume order):
/// `eye` (world) taken into each volume by the f64 inverse of its `(N, placement)`,
/// as the CPU twin does ([`local_origin`]). At least `count`
/// tables (volumes without a frame yet get the root's), and at least one.
pub fn eye_origins(frames: &[(u32, bevy::math::DAffine3)], count: usize, eye: bevy::math::DVec3) -> Vec<u8> {
    let mut out = Vec::with_capacity(count.max(frames.len()).max(1) * ORIGIN_LEVELS * std::mem::size_of::<OriginLevel>());
    for (n, placement) in frames {
        let local = local_origin(placement, eye);
        out.extend_from_slice(bytemuck::cast_slice(&origin_table(local, *n)));
    }
    for _ in frames.len()..count.max(1) {
        out.extend_from_slice(bytemuck::cast_slice(&origin_table(bevy::math::DVec3::ZERO, 2)));
    }
    out
}

/// The per-view uniform of the pass from a camera's projection, transform and viewport
/// (perspective projections: `clip_from_view[1][1] = 1/tan(fov/2)`, near = `clip_from_view[3][2]`).
pub fn view_params(clip_from_view: Mat4, world_from_view: Affine3A, viewport: UVec4, size: UVec2) -> GpuViewParams {
    let clip_from_world = clip_from_view * Mat4::from(world_from_view.inverse());
    let (_, rotation, position) = world_from_view.to_scale_rotation_translation();
    let tan_half = 1.0 / clip_from_view.y_axis.y;
    let relative_from_view = Affine3A { translation: Default::default(), ..world_from_view };
    GpuViewParams {
        relative_from_clip: (Mat4::from(relative_from_view) * clip_from_view.inverse()).to_cols_array_2d(),
        clip_from_world: clip_from_world.to_cols_array_2d(),
        camera_position: position.to_array(),
        slope: 2.0 * tan_half / size.y as f32,
        forward: (rotation * Vec3::NEG_Z).to_array(),
        near: clip_from_view.w_axis.z,
        viewport: [viewport.x as f32, viewport.y as f32, viewport.z as f32, viewport.w as f32],
    }
}

/// CPU twin of `gv::view::pixel_ray`: the world ray the pass builds for pixel position
/// `frag` (pixel centres at +0.5) by unprojecting `relative_from_clip` (eye-relative, so
/// no cancellation against the camera's coordinates).
pub fn pixel_ray_from_view(view: &GpuViewParams, frag: Vec2) -> PixelRay {
    let relative_from_clip = Mat4::from_cols_array_2d(&view.relative_from_clip);
    let vp = Vec4::from(view.viewport);
    let px = (frag - vp.xy()) / vp.zw();
    let ndc = Vec2::new(px.x * 2.0 - 1.0, 1.0 - px.y * 2.0);
    let h = relative_from_clip * Vec4::new(ndc.x, ndc.y, 1.0, 1.0);
    let origin = Vec3::from(view.camera_position);
    let dir = (h.xyz() / h.w).normalize();
    PixelRay { origin: origin.as_dvec3(), dir, t_near: view.near / dir.dot(Vec3::from(view.forward)), slope: view.slope }
}
