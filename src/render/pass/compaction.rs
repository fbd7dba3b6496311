//! Feedback compaction (paper §5.3): per view, the bind groups of what its rays write
//! besides colour (usage stamps in group 2 of the pass, or the 3 node-list targets), and
//! after the draw the one-workgroup kernel that compacts them into the list Bevy's
//! `Readback` copies to the main world (`shaders/compact.wgsl`, `shaders/compact_lists.wgsl`;
//! CPU twins in `crate::render::feedback`).

use bevy::prelude::*;
use bevy::render::render_asset::RenderAssets;
use bevy::render::render_resource::*;
use bevy::render::renderer::{RenderContext, RenderDevice, RenderQueue};
use bevy::render::storage::GpuShaderBuffer;

use super::extract::ExtractedStreams;
use super::pipeline::{PassFeedback, RaycastPipeline};
use super::pools::GpuPools;
use crate::cache::FeedbackMode;
use crate::render::shader_defs::COMPACT_HEADER;

/// Streaming work of a view after its ray-cast pass.
pub(super) enum ViewFeedback {
    None,
    /// The stamp buffers (group 2 of the pass) and the compaction's bind group.
    Stamps {
        stamps: BindGroup,
        compact: BindGroup,
        kernel: CachedComputePipelineId,
    },
    /// The 3 node-list targets of the pass and the list compaction's bind group.
    Lists {
        targets: [TextureView; 3],
        compact: BindGroup,
        kernel: CachedComputePipelineId,
    },
}

/// A view's stopped rays in the exact mode (one `ExactRay` of 32 B per viewport pixel).
#[derive(Component, Clone)]
pub(super) struct ExactRays {
    size: UVec2,
    buffer: Buffer,
}

/// A view's node-list targets (3 × Rgba32Uint) and the list compaction's uniform.
#[derive(Component, Clone)]
pub(super) struct NodeListTargets {
    size: UVec2,
    views: [TextureView; 3],
    params: Buffer,
}

/// What [`prepare_view_feedback`] needs of one view.
pub(super) struct ViewFeedbackInputs<'a> {
    pub entity: Entity,
    /// Viewport size (the exact mode's stopped rays, one per pixel).
    pub size: UVec2,
    /// Render target size (the node-list targets).
    pub target_size: UVec2,
    pub mode: FeedbackMode,
    pub lists: Option<&'a NodeListTargets>,
    pub exact: Option<&'a ExactRays>,
}

/// A view's feedback bind groups and the pass specialisation they need; `None` while the
/// streaming readback buffer is not on the GPU yet (the view is skipped this frame).
#[allow(clippy::too_many_arguments)]
pub(super) fn prepare_view_feedback(
    commands: &mut Commands,
    device: &RenderDevice,
    queue: &RenderQueue,
    cache: &PipelineCache,
    pipeline: &RaycastPipeline,
    pools: &GpuPools,
    streams: &ExtractedStreams,
    shader_buffers: &RenderAssets<GpuShaderBuffer>,
    view: ViewFeedbackInputs,
) -> Option<(ViewFeedback, PassFeedback)> {
    let readback = streams.readback.as_ref().and_then(|h| shader_buffers.get(h));
    let capacity = streams.readback_words.saturating_sub(COMPACT_HEADER);
    Some(match (&pools.feedback, readback, view.mode) {
        (Some(_), None, _) => return None,
        (None, _, _) => (ViewFeedback::None, PassFeedback::None),
        (Some(fb), Some(out), FeedbackMode::UsageStamps) => {
            let stamps = if streams.exact {
                // Stopped rays per pixel of the viewport (32 B each), zero = not started.
                let rays = match view.exact {
                    Some(e) if e.size == view.size => e.clone(),
                    _ => {
                        let buffer = device.create_buffer(&BufferDescriptor {
                            label: Some("gv_exact_rays"),
                            size: view.size.x as u64 * view.size.y as u64 * 32,
                            usage: BufferUsages::STORAGE,
                            mapped_at_creation: false,
                        });
                        let e = ExactRays { size: view.size, buffer };
                        commands.entity(view.entity).insert(e.clone());
                        e
                    }
                };
                device.create_bind_group(
                    "gv_feedback_exact",
                    &cache.get_bind_group_layout(&pipeline.exact_layout),
                    &BindGroupEntries::sequential((
                        fb.tile_stamps.as_entire_binding(),
                        fb.brick_stamps.as_entire_binding(),
                        fb.request_stamps.as_entire_binding(),
                        fb.marks.as_entire_binding(),
                        rays.buffer.as_entire_binding(),
                    )),
                )
            } else {
                device.create_bind_group(
                    "gv_feedback",
                    &cache.get_bind_group_layout(&pipeline.feedback_layout),
                    &BindGroupEntries::sequential((
                        fb.tile_stamps.as_entire_binding(),
                        fb.brick_stamps.as_entire_binding(),
                        fb.request_stamps.as_entire_binding(),
                        fb.marks.as_entire_binding(),
                    )),
                )
            };
            let compact = device.create_bind_group(
                "gv_compact",
                &cache.get_bind_group_layout(&pipeline.compact_layout),
                &BindGroupEntries::sequential((
                    fb.compact_params.as_entire_binding(),
                    fb.tile_stamps.as_entire_binding(),
                    fb.brick_stamps.as_entire_binding(),
                    fb.request_stamps.as_entire_binding(),
                    out.buffer.as_entire_binding(),
                    fb.marks.as_entire_binding(),
                )),
            );
            let mode = if streams.exact { PassFeedback::StampsExact } else { PassFeedback::Stamps };
            (ViewFeedback::Stamps { stamps, compact, kernel: pipeline.compact }, mode)
        }
        (Some(fb), Some(out), FeedbackMode::NodeLists) => {
            let target_size = view.target_size;
            let targets = match view.lists {
                Some(t) if t.size == target_size => t.clone(),
                _ => {
                    let make = |label: &str| {
                        device
                            .create_texture(&TextureDescriptor {
                                label: Some(label),
                                size: Extent3d { width: target_size.x, height: target_size.y, depth_or_array_layers: 1 },
                                mip_level_count: 1,
                                sample_count: 1,
                                dimension: TextureDimension::D2,
                                format: TextureFormat::Rgba32Uint,
                                usage: TextureUsages::RENDER_ATTACHMENT | TextureUsages::TEXTURE_BINDING,
                                view_formats: &[],
                            })
                            .create_view(&TextureViewDescriptor::default())
                    };
                    let params = device.create_buffer(&BufferDescriptor {
                        label: Some("gv_list_params"),
                        size: 16,
                        usage: BufferUsages::UNIFORM | BufferUsages::COPY_DST,
                        mapped_at_creation: false,
                    });
                    let t = NodeListTargets { size: target_size, views: [make("gv_node_list_a"), make("gv_node_list_b"), make("gv_node_list_c")], params };
                    commands.entity(view.entity).insert(t.clone());
                    t
                }
            };
            queue.write_buffer(&targets.params, 0, bytemuck::cast_slice(&[fb.frame, target_size.x, target_size.y, capacity]));
            let compact = device.create_bind_group(
                "gv_compact_lists",
                &cache.get_bind_group_layout(&pipeline.lists_layout),
                &BindGroupEntries::sequential((
                    targets.params.as_entire_binding(),
                    &targets.views[0],
                    &targets.views[1],
                    &targets.views[2],
                    out.buffer.as_entire_binding(),
                )),
            );
            (ViewFeedback::Lists { targets: targets.views.clone(), compact, kernel: pipeline.compact_lists }, PassFeedback::Lists)
        }
    })
}

/// After the ray-cast draw: compact this frame's feedback into the list Bevy's Readback
/// copies after the graph (one workgroup, its work following the frame's marks; nothing
/// without streaming).
pub(super) fn encode_compaction(feedback: &ViewFeedback, cache: &PipelineCache, ctx: &mut RenderContext) {
    let (compact, kernel) = match feedback {
        ViewFeedback::None => return,
        ViewFeedback::Stamps { compact, kernel, .. } | ViewFeedback::Lists { compact, kernel, .. } => (compact, *kernel),
    };
    let Some(kernel) = cache.get_compute_pipeline(kernel) else { return };
    let mut cpass = ctx.command_encoder().begin_compute_pass(&ComputePassDescriptor { label: Some("gv_compact"), timestamp_writes: None });
    cpass.set_pipeline(kernel);
    cpass.set_bind_group(0, compact, &[]);
    cpass.dispatch_workgroups(1, 1, 1);
}
