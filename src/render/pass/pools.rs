//! The GPU pools (paper §4): the node pool (one storage buffer of `vec2<u32>` nodes), the
//! brick pool (one `Rgba16Float` 3D atlas, hardware trilinear), the volume table and the
//! transfer-function table; for streaming also the usage-stamp buffers.
//!
//! * Preload ([`prepare_pools`]): packed and uploaded when the set of working sets changes;
//!   per frame only the volume table (transforms) is written.
//! * Streaming ([`prepare_stream_pools`]): created empty at the layout's fixed capacity
//!   when the layout changes; each frame the GPU producer fills the bricks left to it, then
//!   the uploads are written tile by tile (`write_buffer`) and slot by slot (`write_texture`).

use bevy::prelude::*;
use bevy::render::render_resource::*;
use bevy::render::renderer::{RenderDevice, RenderQueue};

use super::extract::{ExtractedStreams, ExtractedVolumes};
use crate::reference::instance::VolumeInstance;
use crate::render::feedback::{GpuCompactParams, MarkLayout};
use crate::render::gpu_producer::AtlasProducer;
use crate::render::gpu_types::GpuVolume;
use crate::render::pack::{PackedScene, PoolLayout, PoolLimits, pack_scene, set_transform};
use crate::render::shader_defs::COMPACT_HEADER;

/// The usage-stamp feedback buffers of streaming pools.
pub(super) struct FeedbackPools {
    pub(super) tile_stamps: Buffer,
    pub(super) brick_stamps: Buffer,
    pub(super) request_stamps: Buffer,
    /// The stamped blocks and super-blocks of the three (`gv::marks`).
    pub(super) marks: Buffer,
    pub(super) compact_params: Buffer,
    pub(super) frame: u32,
}

/// The GPU pools of the current working sets (preload) or of the streaming layout.
#[derive(Resource)]
pub struct GpuPools {
    /// Which trees are packed (entity, tree pointer); empty for streaming pools.
    pub(super) key: Vec<(Entity, usize)>,
    /// Layout generation of streaming pools (0 for preload).
    pub(super) generation: u64,
    pub(super) atlas: Texture,
    pub(super) feedback: Option<FeedbackPools>,
    pub(super) nodes: Buffer,
    pub(super) volumes: Buffer,
    pub(super) volume_templates: Vec<GpuVolume>,
    /// `(N, world_from_volume)` per volume, for the views' origin tables (made in f64 from
    /// the f32 transform, as the CPU twin makes them, not from the f32 inverse above).
    pub(super) frames: Vec<(u32, bevy::math::DAffine3)>,
    pub(super) atlas_view: TextureView,
    pub(super) sampler: Sampler,
    pub(super) tf: Buffer,
}

pub(super) fn prepare_pools(
    mut commands: Commands,
    device: Res<RenderDevice>,
    queue: Res<RenderQueue>,
    extracted: Res<ExtractedVolumes>,
    pools: Option<ResMut<GpuPools>>,
) {
    if extracted.volumes.is_empty() {
        return;
    }
    let key: Vec<(Entity, usize)> = extracted.volumes.iter().map(|(e, v)| (*e, std::sync::Arc::as_ptr(&v.tree) as usize)).collect();
    let instances: Vec<VolumeInstance> = extracted.volumes.iter().map(|(_, v)| v.clone()).collect();
    if let Some(mut pools) = pools {
        if pools.generation != 0 {
            return; // streaming pools
        }
        if pools.key == key {
            // Same trees: only transforms may have moved.
            let mut table = pools.volume_templates.clone();
            for (g, v) in table.iter_mut().zip(&instances) {
                set_transform(g, v.world_from_volume);
            }
            queue.write_buffer(&pools.volumes, 0, bytemuck::cast_slice(&table));
            pools.volume_templates = table;
            pools.frames = instances.iter().map(|v| (v.tree.info.n, v.placement)).collect();
            return;
        }
    }
    let limits = device.limits();
    let pool_limits = PoolLimits { max_3d: limits.max_texture_dimension_3d, max_storage_binding: limits.max_storage_buffer_binding_size as u64 };
    let packed: PackedScene = match pack_scene(&instances, pool_limits) {
        Ok(p) => p,
        Err(e) => {
            error!("gigavoxels: {e}");
            return;
        }
    };
    let storage = |label: &str, bytes: &[u8]| {
        device.create_buffer_with_data(&BufferInitDescriptor { label: Some(label), contents: bytes, usage: BufferUsages::STORAGE | BufferUsages::COPY_DST })
    };
    let nodes = storage("gv_nodes", bytemuck::cast_slice(&packed.nodes));
    let volumes = storage("gv_volumes", bytemuck::cast_slice(&packed.volumes));
    let tf = storage("gv_transfer", bytemuck::cast_slice(&packed.tf_table));
    let atlas =
        device.create_texture_with_data(&queue, &atlas_descriptor(packed.atlas_size), TextureDataOrder::LayerMajor, bytemuck::cast_slice(&packed.atlas));
    let sampler = brick_sampler(&device);
    commands.insert_resource(GpuPools {
        key,
        generation: 0,
        atlas_view: atlas.create_view(&TextureViewDescriptor::default()),
        atlas,
        feedback: None,
        nodes,
        volumes,
        volume_templates: packed.volumes.clone(),
        frames: instances.iter().map(|v| (v.tree.info.n, v.placement)).collect(),
        sampler,
        tf,
    });
}

/// The brick atlas: an `Rgba16Float` 3D texture written by uploads.
fn atlas_descriptor([w, h, d]: [u32; 3]) -> TextureDescriptor<'static> {
    TextureDescriptor {
        label: Some("gv_brick_atlas"),
        size: Extent3d { width: w, height: h, depth_or_array_layers: d },
        mip_level_count: 1,
        sample_count: 1,
        dimension: TextureDimension::D3,
        format: TextureFormat::Rgba16Float,
        // Storage: the GPU producer writes bricks straight into it.
        usage: TextureUsages::TEXTURE_BINDING | TextureUsages::COPY_DST | TextureUsages::STORAGE_BINDING,
        view_formats: &[],
    }
}

fn brick_sampler(device: &RenderDevice) -> Sampler {
    device.create_sampler(&SamplerDescriptor {
        label: Some("gv_brick_sampler"),
        mag_filter: FilterMode::Linear,
        min_filter: FilterMode::Linear,
        address_mode_u: AddressMode::ClampToEdge,
        address_mode_v: AddressMode::ClampToEdge,
        address_mode_w: AddressMode::ClampToEdge,
        ..Default::default()
    })
}

/// Streaming pools: created empty at a layout's capacity when the layout changes, then
/// written tile by tile and slot by slot from the frame's uploads; the volume table and
/// the compaction's frame every frame.
pub(super) fn prepare_stream_pools(
    mut commands: Commands,
    device: Res<RenderDevice>,
    queue: Res<RenderQueue>,
    mut streams: ResMut<ExtractedStreams>,
    pools: Option<ResMut<GpuPools>>,
    mut producer: Local<Option<AtlasProducer>>,
) {
    let Some(layout) = streams.layout.clone() else {
        if pools.as_ref().is_some_and(|p| p.generation != 0) {
            commands.remove_resource::<GpuPools>();
        }
        return;
    };
    match pools {
        Some(mut p) if p.generation == streams.generation => {
            produce_on_gpu(&p, &device, &queue, &streams, &layout, &mut producer);
            write_stream_frame(&mut p, &queue, &mut streams, &layout);
        }
        _ => {
            if streams.allocation_failed == Some(streams.generation) {
                return; // this layout did not fit; the main world shrinks it (fault F6)
            }
            // Out-of-memory and validation errors (a texture over the adapter's limits) are
            // caught here instead of reaching Bevy's handler, which quits the app on OOM.
            let wgpu_device = device.wgpu_device();
            let oom = wgpu_device.push_error_scope(wgpu::ErrorFilter::OutOfMemory);
            let invalid = wgpu_device.push_error_scope(wgpu::ErrorFilter::Validation);
            let zeroed = |label: &str, bytes: u64, usage: BufferUsages| {
                device.create_buffer(&BufferDescriptor {
                    label: Some(label),
                    size: bytes.max(16),
                    usage: usage | BufferUsages::COPY_DST,
                    mapped_at_creation: false,
                })
            };
            let storage = BufferUsages::STORAGE;
            let atlas = device.create_texture(&atlas_descriptor(layout.atlas_size));
            let tf = device.create_buffer_with_data(&BufferInitDescriptor {
                label: Some("gv_transfer"),
                contents: bytemuck::cast_slice(&layout.tf_table),
                usage: BufferUsages::STORAGE | BufferUsages::COPY_DST,
            });
            let stamps = [("gv_tile_stamps", layout.tiles), ("gv_brick_stamps", layout.slots), ("gv_request_stamps", layout.nodes)]
                .map(|(label, n)| zeroed(label, n as u64 * 4, storage));
            // The marks cover the stamp arrays as the shaders see them (their buffers' words).
            let marks = MarkLayout::new(stamps.each_ref().map(|b| (b.size() / 4) as u32)).words();
            let [tile_stamps, brick_stamps, request_stamps] = stamps;
            let feedback = FeedbackPools {
                tile_stamps,
                brick_stamps,
                request_stamps,
                marks: zeroed("gv_feedback_marks", marks as u64 * 4, storage),
                compact_params: zeroed("gv_compact_params", std::mem::size_of::<GpuCompactParams>() as u64, BufferUsages::UNIFORM),
                frame: 0,
            };
            let mut fresh = GpuPools {
                key: Vec::new(),
                generation: streams.generation,
                atlas_view: atlas.create_view(&TextureViewDescriptor::default()),
                atlas,
                feedback: Some(feedback),
                nodes: zeroed("gv_nodes", layout.nodes as u64 * 8, storage),
                volumes: zeroed("gv_volumes", (layout.volumes.len().max(1) * std::mem::size_of::<GpuVolume>()) as u64, storage),
                volume_templates: layout.volumes.clone(),
                frames: Vec::new(),
                sampler: brick_sampler(&device),
                tf,
            };
            let failed = bevy::tasks::block_on(invalid.pop()).or(bevy::tasks::block_on(oom.pop()));
            if let Some(e) = failed {
                debug!("gigavoxels: streaming pools of layout {}: {e}", streams.generation);
                streams.allocation_failed = Some(streams.generation);
                return;
            }
            // The main world re-sent every tile and brick with the new layout.
            produce_on_gpu(&fresh, &device, &queue, &streams, &layout, &mut producer);
            write_stream_frame(&mut fresh, &queue, &mut streams, &layout);
            commands.insert_resource(fresh);
        }
    }
}

/// Runs the GPU producer for the bricks the main world left to it, before the frame's
/// passes read the atlas (one submission, ahead of the render graph's; its slots are not
/// among the texel writes that follow).
fn produce_on_gpu(
    pools: &GpuPools,
    device: &RenderDevice,
    queue: &RenderQueue,
    streams: &ExtractedStreams,
    layout: &PoolLayout,
    producer: &mut Option<AtlasProducer>,
) {
    if streams.uploads.iter().all(|u| u.gpu_jobs.is_empty()) {
        return;
    }
    let device = device.wgpu_device();
    let producer = producer.get_or_insert_with(|| AtlasProducer::new(device));
    let mut encoder = device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("gigavoxels produce") });
    for up in &streams.uploads {
        let (Some(kernel), Some(gpu)) = (&up.gpu_kernel, layout.volumes.get(up.volume)) else { continue };
        let jobs: Vec<_> = up.gpu_jobs.iter().map(|(slot, key)| (*key, gpu.packing.slot_origin(*slot))).collect();
        producer.encode(device, &mut encoder, &pools.atlas, kernel, &jobs);
    }
    queue.submit([encoder.finish()]);
}

fn write_stream_frame(pools: &mut GpuPools, queue: &RenderQueue, streams: &mut ExtractedStreams, layout: &PoolLayout) {
    let mut table = layout.volumes.clone();
    for (i, (g, (xf, _))) in table.iter_mut().zip(&streams.transforms).enumerate() {
        set_transform(g, *xf);
        g.lod_scale = streams.lod_scales.get(i).copied().unwrap_or(1.0);
    }
    queue.write_buffer(&pools.volumes, 0, bytemuck::cast_slice(&table));
    pools.frames = table.iter().zip(&streams.transforms).map(|(g, (_, exact))| (g.n, *exact)).collect();
    for up in streams.uploads.drain(..) {
        let Some(gpu) = layout.volumes.get(up.volume) else { continue };
        let tl = gpu.n.pow(3);
        for (tile, nodes) in &up.tiles {
            queue.write_buffer(&pools.nodes, (gpu.node_offset as u64 + (*tile * tl) as u64) * 8, bytemuck::cast_slice(nodes));
        }
        let side = gpu.packing.side;
        for (slot, texels) in &up.slots {
            let o = gpu.packing.slot_origin(*slot);
            queue.write_texture(
                TexelCopyTextureInfo { texture: &pools.atlas, mip_level: 0, origin: Origin3d { x: o[0], y: o[1], z: o[2] }, aspect: TextureAspect::All },
                bytemuck::cast_slice(texels),
                TexelCopyBufferLayout { offset: 0, bytes_per_row: Some(side * 8), rows_per_image: Some(side) },
                Extent3d { width: side, height: side, depth_or_array_layers: side },
            );
        }
    }
    let capacity = streams.readback_words.saturating_sub(COMPACT_HEADER);
    if let Some(fb) = pools.feedback.as_mut() {
        fb.frame = streams.frame;
        let cp = GpuCompactParams { frame: streams.frame, tiles: layout.tiles, bricks: layout.slots, nodes: layout.nodes, capacity, _pad: [0; 3] };
        queue.write_buffer(&fb.compact_params, 0, bytemuck::bytes_of(&cp));
    }
}
