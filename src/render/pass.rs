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

use bevy::core_pipeline::core_3d::main_opaque_pass_3d;
use bevy::core_pipeline::core_3d::main_transparent_pass_3d;
use bevy::core_pipeline::{Core3d, Core3dSystems};
use bevy::math::{Affine3A, Mat4, Vec4Swizzles};
use bevy::prelude::*;
use bevy::render::camera::ExtractedCamera;
use bevy::render::diagnostic::RecordDiagnostics;
use bevy::render::render_asset::RenderAssets;
use bevy::render::render_resource::binding_types::{
    sampler, storage_buffer_read_only_sized, storage_buffer_sized, texture_2d, texture_3d, texture_depth_2d, uniform_buffer_sized,
};
use bevy::render::render_resource::*;
use bevy::render::renderer::{RenderContext, RenderDevice, RenderQueue, ViewQuery};
use bevy::render::storage::{GpuShaderBuffer, ShaderBuffer};
use bevy::render::sync_world::RenderEntity;
use bevy::render::view::{ExtractedView, Msaa, ViewDepthTexture, ViewTarget};
use bevy::render::{Extract, ExtractSchedule, MainWorld, Render, RenderApp, RenderStartup, RenderSystems};
use bevy::shader::{Shader, ShaderDefVal};

use super::feedback::{GpuCompactParams, VolumeUpload};
use super::gpu_types::{GpuRayParams, GpuViewParams, GpuVolume};
use super::pack::{PackedScene, PoolLayout, PoolLimits, pack_scene, set_transform};
use super::shader_defs::shader_defs;
use crate::cache::FeedbackMode;
use crate::plugin::{VolumeWorkingSet, VoxelCamera};
use crate::reference::instance::VolumeInstance;
use crate::reference::origin::{ORIGIN_LEVELS, OriginLevel, origin_table};

/// WGSL sources, embedded so the plugin works from any working directory.
const LIBRARIES: &[(&str, &str)] = &[
    ("gv/node.wgsl", include_str!("../../shaders/gv/node.wgsl")),
    ("gv/addressing.wgsl", include_str!("../../shaders/gv/addressing.wgsl")),
    ("gv/brick.wgsl", include_str!("../../shaders/gv/brick.wgsl")),
    ("gv/shading.wgsl", include_str!("../../shaders/gv/shading.wgsl")),
    ("gv/bindings.wgsl", include_str!("../../shaders/gv/bindings.wgsl")),
    ("gv/transfer.wgsl", include_str!("../../shaders/gv/transfer.wgsl")),
    ("gv/traverse.wgsl", include_str!("../../shaders/gv/traverse.wgsl")),
    ("gv/view.wgsl", include_str!("../../shaders/gv/view.wgsl")),
    ("gv/scan.wgsl", include_str!("../../shaders/gv/scan.wgsl")),
];
const RAYCAST: &str = include_str!("../../shaders/raycast.wgsl");
const COMPACT: &str = include_str!("../../shaders/compact.wgsl");
const COMPACT_LISTS: &str = include_str!("../../shaders/compact_lists.wgsl");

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
            .init_resource::<ExtractedVolumes>()
            .init_resource::<ExtractedStreams>()
            .init_resource::<SpecializedRenderPipelines<RaycastPipeline>>()
            .add_systems(RenderStartup, init_raycast_pipeline)
            .add_systems(ExtractSchedule, (extract_volumes, extract_voxel_cameras, extract_streams))
            .add_systems(
                Render,
                ((prepare_pools, prepare_stream_pools).in_set(RenderSystems::PrepareResources), prepare_views.in_set(RenderSystems::PrepareBindGroups)),
            )
            .add_systems(Core3d, voxel_raycast_pass.after(main_opaque_pass_3d).before(main_transparent_pass_3d).in_set(Core3dSystems::MainPass));
    }
}

#[derive(Resource, Clone)]
struct RaycastShader(Handle<Shader>, Handle<Shader>, Handle<Shader>);

/// This frame's volumes, in entity order.
#[derive(Resource, Default)]
struct ExtractedVolumes {
    volumes: Vec<(Entity, VolumeInstance)>,
}

fn extract_volumes(mut out: ResMut<ExtractedVolumes>, volumes: Extract<Query<(Entity, &VolumeWorkingSet, &GlobalTransform, &InheritedVisibility)>>) {
    out.volumes.clear();
    for (e, ws, xf, vis) in &volumes {
        if !vis.get() {
            continue; // hidden volumes are not drawn
        }
        let mut instance = ws.0.clone();
        instance.world_from_volume = xf.affine() * Affine3A::from_translation(Vec3::splat(-0.5));
        out.volumes.push((e, instance));
    }
    out.volumes.sort_by_key(|(e, _)| *e);
}

/// Settings of a voxel camera in the render world.
#[derive(Component, Clone, Copy)]
struct ExtractedVoxelCamera(VoxelCamera);

fn extract_voxel_cameras(mut commands: Commands, cameras: Extract<Query<(RenderEntity, &VoxelCamera)>>) {
    for (e, settings) in &cameras {
        commands.entity(e).insert(ExtractedVoxelCamera(*settings));
    }
}

/// What the streaming stages hand the render world each frame (taken from the main world).
#[derive(Resource, Default)]
struct ExtractedStreams {
    generation: u64,
    layout: Option<std::sync::Arc<PoolLayout>>,
    /// `world_from_volume` of each laid-out volume.
    transforms: Vec<Affine3A>,
    uploads: Vec<VolumeUpload>,
    frame: u32,
    readback: Option<Handle<ShaderBuffer>>,
    readback_words: u32,
    /// The exact mode stops rays this frame.
    exact: bool,
}

fn extract_streams(mut main: ResMut<MainWorld>, mut out: ResMut<ExtractedStreams>) {
    let Some(layout) = main.get_resource::<crate::streaming::StreamLayout>().cloned() else { return };
    let streaming = matches!(main.get_resource::<crate::streaming::Residency>(), Some(crate::streaming::Residency::Streaming(_)));
    if !streaming || layout.layout.is_none() {
        out.layout = None;
        return;
    }
    out.generation = layout.generation;
    out.layout = layout.layout.clone();
    out.transforms = layout
        .key
        .iter()
        .map(|(e, _)| main.get::<GlobalTransform>(*e).map_or(Affine3A::IDENTITY, |xf| xf.affine() * Affine3A::from_translation(Vec3::splat(-0.5))))
        .collect();
    out.uploads = std::mem::take(&mut main.resource_mut::<crate::streaming::StreamUploads>().0);
    out.frame = main.resource::<crate::streaming::StreamClock>().0 as u32;
    out.exact = main.resource::<crate::streaming::StreamStats>().0.exact;
    if let Some(rb) = main.get_resource::<crate::streaming::FeedbackReadback>() {
        out.readback = Some(rb.buffer.clone());
        out.readback_words = rb.capacity_words;
    }
}

/// The usage-stamp feedback buffers of streaming pools.
struct FeedbackPools {
    tile_stamps: Buffer,
    brick_stamps: Buffer,
    request_stamps: Buffer,
    compact_params: Buffer,
    frame: u32,
}

/// The GPU pools of the current working sets (preload) or of the streaming layout.
#[derive(Resource)]
pub struct GpuPools {
    /// Which trees are packed (entity, tree pointer); empty for streaming pools.
    key: Vec<(Entity, usize)>,
    /// Layout generation of streaming pools (0 for preload).
    generation: u64,
    atlas: Texture,
    feedback: Option<FeedbackPools>,
    nodes: Buffer,
    volumes: Buffer,
    volume_templates: Vec<GpuVolume>,
    /// `(N, world_from_volume)` per volume, for the views' origin tables (made in f64 from
    /// the f32 transform, as the CPU twin makes them, not from the f32 inverse above).
    frames: Vec<(u32, Affine3A)>,
    atlas_view: TextureView,
    sampler: Sampler,
    tf: Buffer,
}

fn prepare_pools(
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
            pools.frames = instances.iter().map(|v| (v.tree.info.n, v.world_from_volume)).collect();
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
        frames: instances.iter().map(|v| (v.tree.info.n, v.world_from_volume)).collect(),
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
fn prepare_stream_pools(
    mut commands: Commands,
    device: Res<RenderDevice>,
    queue: Res<RenderQueue>,
    mut streams: ResMut<ExtractedStreams>,
    pools: Option<ResMut<GpuPools>>,
    mut producer: Local<Option<super::gpu_producer::AtlasProducer>>,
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
            let feedback = FeedbackPools {
                tile_stamps: zeroed("gv_tile_stamps", layout.tiles as u64 * 4, storage),
                brick_stamps: zeroed("gv_brick_stamps", layout.slots as u64 * 4, storage),
                request_stamps: zeroed("gv_request_stamps", layout.nodes as u64 * 4, storage),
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
    producer: &mut Option<super::gpu_producer::AtlasProducer>,
) {
    if streams.uploads.iter().all(|u| u.gpu_jobs.is_empty()) {
        return;
    }
    let device = device.wgpu_device();
    let producer = producer.get_or_insert_with(|| super::gpu_producer::AtlasProducer::new(device));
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
    for (g, xf) in table.iter_mut().zip(&streams.transforms) {
        set_transform(g, *xf);
    }
    queue.write_buffer(&pools.volumes, 0, bytemuck::cast_slice(&table));
    pools.frames = table.iter().zip(&streams.transforms).map(|(g, xf)| (g.n, *xf)).collect();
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
    let capacity = streams.readback_words.saturating_sub(super::shader_defs::COMPACT_HEADER);
    if let Some(fb) = pools.feedback.as_mut() {
        fb.frame = streams.frame;
        let cp = GpuCompactParams { frame: streams.frame, tiles: layout.tiles, bricks: layout.slots, nodes: layout.nodes, capacity, _pad: [0; 3] };
        queue.write_buffer(&fb.compact_params, 0, bytemuck::bytes_of(&cp));
    }
}

#[derive(Resource)]
struct RaycastPipeline {
    pools_layout: BindGroupLayoutDescriptor,
    view_layout: BindGroupLayoutDescriptor,
    feedback_layout: BindGroupLayoutDescriptor,
    exact_layout: BindGroupLayoutDescriptor,
    compact_layout: BindGroupLayoutDescriptor,
    compact: CachedComputePipelineId,
    lists_layout: BindGroupLayoutDescriptor,
    compact_lists: CachedComputePipelineId,
    shader: Handle<Shader>,
}

/// What a view's rays write besides colour.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum PassFeedback {
    None,
    Stamps,
    /// Usage stamps, rays stopped on missing data and resumed (the exact mode).
    StampsExact,
    Lists,
}

fn init_raycast_pipeline(mut commands: Commands, shader: Res<RaycastShader>, cache: Res<PipelineCache>) {
    let pools_layout = BindGroupLayoutDescriptor::new(
        "gv_pools",
        &BindGroupLayoutEntries::sequential(
            ShaderStages::FRAGMENT | ShaderStages::COMPUTE,
            (
                uniform_buffer_sized(false, None),
                storage_buffer_read_only_sized(false, None),
                storage_buffer_read_only_sized(false, None),
                texture_3d(TextureSampleType::Float { filterable: true }),
                sampler(SamplerBindingType::Filtering),
                storage_buffer_read_only_sized(false, None),
                storage_buffer_read_only_sized(false, None),
            ),
        ),
    );
    let view_layout = BindGroupLayoutDescriptor::new(
        "gv_view",
        &BindGroupLayoutEntries::sequential(ShaderStages::FRAGMENT, (uniform_buffer_sized(false, None), texture_depth_2d())),
    );
    let feedback_layout = BindGroupLayoutDescriptor::new(
        "gv_feedback",
        &BindGroupLayoutEntries::sequential(
            ShaderStages::FRAGMENT,
            (storage_buffer_sized(false, None), storage_buffer_sized(false, None), storage_buffer_sized(false, None)),
        ),
    );
    let exact_layout = BindGroupLayoutDescriptor::new(
        "gv_feedback_exact",
        &BindGroupLayoutEntries::sequential(
            ShaderStages::FRAGMENT,
            (storage_buffer_sized(false, None), storage_buffer_sized(false, None), storage_buffer_sized(false, None), storage_buffer_sized(false, None)),
        ),
    );
    let compact_layout = BindGroupLayoutDescriptor::new(
        "gv_compact",
        &BindGroupLayoutEntries::sequential(
            ShaderStages::COMPUTE,
            (
                uniform_buffer_sized(false, None),
                storage_buffer_read_only_sized(false, None),
                storage_buffer_read_only_sized(false, None),
                storage_buffer_read_only_sized(false, None),
                storage_buffer_sized(false, None),
            ),
        ),
    );
    // A one-workgroup compaction kernel, labelled `gv_<entry point>`.
    let kernel = |entry: &'static str, layout: &BindGroupLayoutDescriptor, shader: &Handle<Shader>| {
        cache.queue_compute_pipeline(ComputePipelineDescriptor {
            label: Some(format!("gv_{entry}").into()),
            layout: vec![layout.clone()],
            shader: shader.clone(),
            shader_defs: defs(PassFeedback::None),
            entry_point: Some(entry.into()),
            ..Default::default()
        })
    };
    let compact = kernel("compact", &compact_layout, &shader.1);
    let uint_texture = || texture_2d(TextureSampleType::Uint);
    let lists_layout = BindGroupLayoutDescriptor::new(
        "gv_compact_lists",
        &BindGroupLayoutEntries::sequential(
            ShaderStages::COMPUTE,
            (uniform_buffer_sized(false, None), uint_texture(), uint_texture(), uint_texture(), storage_buffer_sized(false, None)),
        ),
    );
    let compact_lists = kernel("compact_lists", &lists_layout, &shader.2);
    commands.insert_resource(RaycastPipeline {
        pools_layout,
        view_layout,
        feedback_layout,
        exact_layout,
        compact_layout,
        compact,
        lists_layout,
        compact_lists,
        shader: shader.0.clone(),
    });
}

fn defs(feedback: PassFeedback) -> Vec<ShaderDefVal> {
    let mut d: Vec<ShaderDefVal> = shader_defs().into_iter().map(|(k, v)| ShaderDefVal::UInt(k.into(), v)).collect();
    match feedback {
        PassFeedback::None => {}
        PassFeedback::Stamps => d.push(ShaderDefVal::Bool("GV_FEEDBACK".into(), true)),
        PassFeedback::StampsExact => {
            d.push(ShaderDefVal::Bool("GV_FEEDBACK".into(), true));
            d.push(ShaderDefVal::Bool("GV_EXACT".into(), true));
        }
        PassFeedback::Lists => d.push(ShaderDefVal::Bool("GV_NODE_LISTS".into(), true)),
    }
    d
}

impl SpecializedRenderPipeline for RaycastPipeline {
    /// Target format, and whether the rays write streaming feedback.
    type Key = (TextureFormat, PassFeedback);

    fn specialize(&self, (format, feedback): (TextureFormat, PassFeedback)) -> RenderPipelineDescriptor {
        let shader_defs = defs(feedback);
        let mut layout = vec![self.pools_layout.clone(), self.view_layout.clone()];
        match feedback {
            PassFeedback::Stamps => layout.push(self.feedback_layout.clone()),
            PassFeedback::StampsExact => layout.push(self.exact_layout.clone()),
            _ => {}
        }
        let list_target = Some(ColorTargetState { format: TextureFormat::Rgba32Uint, blend: None, write_mask: ColorWrites::ALL });
        RenderPipelineDescriptor {
            label: Some("gv_raycast".into()),
            layout,
            vertex: VertexState { shader: self.shader.clone(), shader_defs: shader_defs.clone(), entry_point: Some("vertex".into()), buffers: vec![] },
            fragment: Some(FragmentState {
                shader: self.shader.clone(),
                shader_defs,
                entry_point: Some("fragment".into()),
                targets: vec![Some(ColorTargetState {
                    format,
                    // Premultiplied volume colour over what the opaque pass drew.
                    blend: Some(BlendState {
                        color: BlendComponent { src_factor: BlendFactor::One, dst_factor: BlendFactor::OneMinusSrcAlpha, operation: BlendOperation::Add },
                        alpha: BlendComponent { src_factor: BlendFactor::One, dst_factor: BlendFactor::OneMinusSrcAlpha, operation: BlendOperation::Add },
                    }),
                    write_mask: ColorWrites::ALL,
                })]
                .into_iter()
                .chain(if feedback == PassFeedback::Lists { vec![list_target.clone(); 3] } else { vec![] })
                .collect(),
            }),
            ..Default::default()
        }
    }
}

/// Per-view buffers of the pass (ray params, view, the eye's origin table per volume), kept
/// across frames.
#[derive(Component, Clone)]
struct RaycastUniforms {
    params: Buffer,
    view: Buffer,
    origins: Buffer,
}

/// Per-view pipeline and bind groups of the ray-cast pass.
#[derive(Component)]
pub struct ViewRaycast {
    pipeline: CachedRenderPipelineId,
    pools: BindGroup,
    view: BindGroup,
    /// What `pools` and `view` bind: they are rebuilt only when one of these changes.
    key: BindKey,
    feedback: ViewFeedback,
}

/// The resources of a view's two main bind groups (uniforms, node and volume buffers,
/// transfer table; atlas and depth views).
#[derive(Clone, Copy, PartialEq)]
struct BindKey([BufferId; 6], [TextureViewId; 2]);

/// Streaming work of a view after its ray-cast pass.
enum ViewFeedback {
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
struct ExactRays {
    size: UVec2,
    buffer: Buffer,
}

/// A view's node-list targets (3 × Rgba32Uint) and the list compaction's uniform.
#[derive(Component, Clone)]
struct NodeListTargets {
    size: UVec2,
    views: [TextureView; 3],
    params: Buffer,
}

fn prepare_views(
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
        let mut params = GpuRayParams::new(&settings.0, extracted.volumes.len() as u32);
        if let Some(fb) = &pools.feedback {
            params.volume_count = pools.volume_templates.len() as u32;
            params.frame = fb.frame;
        }
        let gv_view = view_params(view.clip_from_view, view.world_from_view.affine(), view.viewport, size);
        let eye = settings.0.eye.unwrap_or_else(|| view.world_from_view.translation().as_dvec3());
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
        let readback = streams.readback.as_ref().and_then(|h| shader_buffers.get(h));
        let capacity = streams.readback_words.saturating_sub(super::shader_defs::COMPACT_HEADER);
        let (feedback, mode) = match (&pools.feedback, readback, settings.0.feedback) {
            (Some(_), None, _) => continue, // the readback buffer is not on the GPU yet
            (None, _, _) => (ViewFeedback::None, PassFeedback::None),
            (Some(fb), Some(out), FeedbackMode::UsageStamps) => {
                let stamps = if streams.exact {
                    // Stopped rays per pixel of the viewport (32 B each), zero = not started.
                    let rays = match exact {
                        Some(e) if e.size == size => e.clone(),
                        _ => {
                            let buffer = device.create_buffer(&BufferDescriptor {
                                label: Some("gv_exact_rays"),
                                size: size.x as u64 * size.y as u64 * 32,
                                usage: BufferUsages::STORAGE,
                                mapped_at_creation: false,
                            });
                            let e = ExactRays { size, buffer };
                            commands.entity(entity).insert(e.clone());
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
                    )),
                );
                let mode = if streams.exact { PassFeedback::StampsExact } else { PassFeedback::Stamps };
                (ViewFeedback::Stamps { stamps, compact, kernel: pipeline.compact }, mode)
            }
            (Some(fb), Some(out), FeedbackMode::NodeLists) => {
                let target_size = camera.physical_target_size.unwrap_or(size);
                let targets = match lists {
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
                        commands.entity(entity).insert(t.clone());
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
/// `eye` (world) taken into each volume by the f64 inverse of its `(N, world_from_volume)`,
/// as the CPU twin does ([`crate::reference::render::local_origin`]). At least `count`
/// tables (volumes without a frame yet get the root's), and at least one.
pub fn eye_origins(frames: &[(u32, Affine3A)], count: usize, eye: bevy::math::DVec3) -> Vec<u8> {
    let mut out = Vec::with_capacity(count.max(frames.len()).max(1) * ORIGIN_LEVELS * std::mem::size_of::<OriginLevel>());
    for (n, world_from_volume) in frames {
        let local = crate::reference::render::local_origin(world_from_volume, eye);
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
pub fn pixel_ray_from_view(view: &GpuViewParams, frag: Vec2) -> crate::reference::camera::PixelRay {
    let relative_from_clip = Mat4::from_cols_array_2d(&view.relative_from_clip);
    let vp = Vec4::from(view.viewport);
    let px = (frag - vp.xy()) / vp.zw();
    let ndc = Vec2::new(px.x * 2.0 - 1.0, 1.0 - px.y * 2.0);
    let h = relative_from_clip * Vec4::new(ndc.x, ndc.y, 1.0, 1.0);
    let origin = Vec3::from(view.camera_position);
    let dir = (h.xyz() / h.w).normalize();
    crate::reference::camera::PixelRay { origin: origin.as_dvec3(), dir, t_near: view.near / dir.dot(Vec3::from(view.forward)), slope: view.slope }
}

/// The ray-cast pass: one fullscreen triangle per voxel camera, then the feedback
/// compaction. Both sit in one diagnostics time span, `render/gigavoxels/elapsed_gpu`
/// (GPU timestamps where the adapter has them), read by `gigavoxels bench`.
pub fn voxel_raycast_pass(view: ViewQuery<(&ExtractedCamera, &ViewTarget, &ViewRaycast)>, cache: Res<PipelineCache>, mut ctx: RenderContext) {
    let (camera, target, raycast) = view.into_inner();
    let Some(pipeline) = cache.get_render_pipeline(raycast.pipeline) else { return };
    let diagnostics = ctx.diagnostic_recorder();
    let diagnostics = diagnostics.as_deref();
    let span = diagnostics.time_span(ctx.command_encoder(), "gigavoxels");
    encode_raycast(camera, target, raycast, pipeline, &cache, &mut ctx);
    span.end(ctx.command_encoder());
}

fn encode_raycast(
    camera: &ExtractedCamera,
    target: &ViewTarget,
    raycast: &ViewRaycast,
    pipeline: &RenderPipeline,
    cache: &PipelineCache,
    ctx: &mut RenderContext,
) {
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
    drop(pass);
    // Streaming: compact this frame's feedback into the list Bevy's Readback copies after the graph.
    let (compact, kernel) = match &raycast.feedback {
        ViewFeedback::None => return,
        ViewFeedback::Stamps { compact, kernel, .. } | ViewFeedback::Lists { compact, kernel, .. } => (compact, *kernel),
    };
    let Some(kernel) = cache.get_compute_pipeline(kernel) else { return };
    let mut cpass = ctx.command_encoder().begin_compute_pass(&ComputePassDescriptor { label: Some("gv_compact"), timestamp_writes: None });
    cpass.set_pipeline(kernel);
    cpass.set_bind_group(0, compact, &[]);
    cpass.dispatch_workgroups(1, 1, 1);
}
