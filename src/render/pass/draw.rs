//! The ray-cast draw: `voxel_raycast_pass`, a system in Bevy 0.19's `Core3d` schedule after
//! the opaque pass (rays stop at mesh depth, volumes composite over what is behind them;
//! transparent meshes draw afterwards): one fullscreen triangle per voxel camera, then the
//! feedback compaction, in one diagnostics span.

use bevy::prelude::*;
use bevy::render::camera::ExtractedCamera;
use bevy::render::diagnostic::RecordDiagnostics;
use bevy::render::render_resource::*;
use bevy::render::renderer::{RenderContext, ViewQuery};
use bevy::render::view::ViewTarget;

use super::compaction::{ViewFeedback, encode_compaction};
use super::views::ViewRaycast;

/// The ray-cast pass: one fullscreen triangle per voxel camera, then the feedback
/// compaction. Both sit in one diagnostics time span, `render/gigavoxels/elapsed_gpu`
/// (GPU timestamps where the adapter has them), split into `render/gigavoxels/raycast` and
/// `render/gigavoxels/compact`; `gigavoxels bench` reads them.
pub fn voxel_raycast_pass(view: ViewQuery<(&ExtractedCamera, &ViewTarget, &ViewRaycast)>, cache: Res<PipelineCache>, mut ctx: RenderContext) {
    let (camera, target, raycast) = view.into_inner();
    let Some(pipeline) = cache.get_render_pipeline(raycast.pipeline) else { return };
    let diagnostics = ctx.diagnostic_recorder();
    let diagnostics = diagnostics.as_deref();
    let span = diagnostics.time_span(ctx.command_encoder(), "gigavoxels");
    let part = diagnostics.time_span(ctx.command_encoder(), "raycast");
    encode_raycast(camera, target, raycast, pipeline, &mut ctx);
    part.end(ctx.command_encoder());
    let part = diagnostics.time_span(ctx.command_encoder(), "compact");
    encode_compaction(&raycast.feedback, &cache, &mut ctx);
    part.end(ctx.command_encoder());
    span.end(ctx.command_encoder());
}

fn encode_raycast(camera: &ExtractedCamera, target: &ViewTarget, raycast: &ViewRaycast, pipeline: &RenderPipeline, ctx: &mut RenderContext) {
    let mut attachments = vec![Some(target.get_color_attachment())];
    if let ViewFeedback::Lists { targets, .. } = &raycast.feedback {
        for view in targets {
            let ops = Operations { load: LoadOp::Clear(Default::default()), store: StoreOp::Store };
            attachments.push(Some(RenderPassColorAttachment { view, depth_slice: None, resolve_target: None, ops }));
        }
    }
    let mut pass = ctx.begin_tracked_render_pass(RenderPassDescriptor {
        label: Some("gv_raycast"),
        color_attachments: &attachments,
        depth_stencil_attachment: None,
        timestamp_writes: None,
        occlusion_query_set: None,
        multiview_mask: None,
    });
    if let Some(viewport) = camera.viewport.as_ref() {
        pass.set_camera_viewport(viewport);
    }
    pass.set_render_pipeline(pipeline);
    pass.set_bind_group(0, &raycast.pools, &[]);
    pass.set_bind_group(1, &raycast.view, &[]);
    if let ViewFeedback::Stamps { stamps, .. } = &raycast.feedback {
        pass.set_bind_group(2, stamps, &[]);
    }
    pass.draw(0..3, 0..1);
}
