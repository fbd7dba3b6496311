//! The GPU ray-cast pass: pools in the render world, per-view bind groups, and
//! `voxel_raycast_pass`, a system in Bevy 0.19's `Core3d` schedule (its replacement for
//! render-graph nodes), ordered after the opaque pass so rays stop at mesh depth and the
//! volumes composite over what is behind them; transparent meshes draw afterwards.
//!
//! Pools: the node pool is one storage buffer of `vec2<u32>` nodes, the brick pool one
//! `Rgba16Float` 3D texture sampled with hardware trilinear filtering
//! ([`super::pack`]). They are packed and uploaded when the set of working sets changes;
//! per frame only the volume table (transforms) and per-view uniforms are written.

use bevy::core_pipeline::core_3d::main_opaque_pass_3d;
use bevy::core_pipeline::core_3d::main_transparent_pass_3d;
use bevy::core_pipeline::{Core3d, Core3dSystems};
use bevy::math::{Affine3A, Mat4, Vec4Swizzles};
use bevy::prelude::*;
use bevy::render::camera::ExtractedCamera;
use bevy::render::render_resource::binding_types::{sampler, storage_buffer_read_only_sized, texture_3d, texture_depth_2d, uniform_buffer_sized};
use bevy::render::render_resource::*;
use bevy::render::renderer::{RenderContext, RenderDevice, RenderQueue, ViewQuery};
use bevy::render::sync_world::RenderEntity;
use bevy::render::view::{ExtractedView, Msaa, ViewDepthTexture, ViewTarget};
use bevy::render::{Extract, ExtractSchedule, Render, RenderApp, RenderStartup, RenderSystems};
use bevy::shader::{Shader, ShaderDefVal};

use super::gpu_types::{GpuRayParams, GpuViewParams, GpuVolume};
use super::pack::{PackedScene, PoolLimits, pack_scene, set_transform};
use super::shader_defs::shader_defs;
use crate::plugin::{VolumeWorkingSet, VoxelCamera};
use crate::reference::instance::VolumeInstance;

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
];
const RAYCAST: &str = include_str!("../../shaders/raycast.wgsl");

/// The ray-cast pass and its pools.
pub struct VoxelRaycastPlugin;

#[derive(Resource)]
/// Keeps the embedded shaders alive (imports resolve only while the libraries are loaded).
struct ShaderHandles {
    _libraries: Vec<Handle<Shader>>,
    _raycast: Handle<Shader>,
}

impl Plugin for VoxelRaycastPlugin {
    fn build(&self, app: &mut App) {
        let mut shaders = app.world_mut().resource_mut::<Assets<Shader>>();
        let libraries = LIBRARIES.iter().map(|(path, src)| shaders.add(Shader::from_wgsl(*src, *path))).collect();
        let raycast = shaders.add(Shader::from_wgsl(RAYCAST, "raycast.wgsl"));
        let handles = ShaderHandles { _libraries: libraries, _raycast: raycast.clone() };
        app.insert_resource(handles);
        let Some(render_app) = app.get_sub_app_mut(RenderApp) else { return };
        render_app
            .insert_resource(RaycastShader(raycast))
            .init_resource::<ExtractedVolumes>()
            .init_resource::<SpecializedRenderPipelines<RaycastPipeline>>()
            .add_systems(RenderStartup, init_raycast_pipeline)
            .add_systems(ExtractSchedule, (extract_volumes, extract_voxel_cameras))
            .add_systems(Render, (prepare_pools.in_set(RenderSystems::PrepareResources), prepare_views.in_set(RenderSystems::PrepareBindGroups)))
            .add_systems(Core3d, voxel_raycast_pass.after(main_opaque_pass_3d).before(main_transparent_pass_3d).in_set(Core3dSystems::MainPass));
    }
}

#[derive(Resource, Clone)]
struct RaycastShader(Handle<Shader>);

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

/// The GPU pools of the current working sets.
#[derive(Resource)]
pub struct GpuPools {
    /// Which trees are packed (entity, tree pointer).
    key: Vec<(Entity, usize)>,
    nodes: Buffer,
    volumes: Buffer,
    volume_templates: Vec<GpuVolume>,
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
        if pools.key == key {
            // Same trees: only transforms may have moved.
            let mut table = pools.volume_templates.clone();
            for (g, v) in table.iter_mut().zip(&instances) {
                set_transform(g, v);
            }
            queue.write_buffer(&pools.volumes, 0, bytemuck::cast_slice(&table));
            pools.volume_templates = table;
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
    let [w, h, d] = packed.atlas_size;
    let atlas = device.create_texture_with_data(
        &queue,
        &TextureDescriptor {
            label: Some("gv_brick_atlas"),
            size: Extent3d { width: w, height: h, depth_or_array_layers: d },
            mip_level_count: 1,
            sample_count: 1,
            dimension: TextureDimension::D3,
            format: TextureFormat::Rgba16Float,
            usage: TextureUsages::TEXTURE_BINDING | TextureUsages::COPY_DST,
            view_formats: &[],
        },
        TextureDataOrder::LayerMajor,
        bytemuck::cast_slice(&packed.atlas),
    );
    let sampler = device.create_sampler(&SamplerDescriptor {
        label: Some("gv_brick_sampler"),
        mag_filter: FilterMode::Linear,
        min_filter: FilterMode::Linear,
        address_mode_u: AddressMode::ClampToEdge,
        address_mode_v: AddressMode::ClampToEdge,
        address_mode_w: AddressMode::ClampToEdge,
        ..Default::default()
    });
    commands.insert_resource(GpuPools {
        key,
        nodes,
        volumes,
        volume_templates: packed.volumes.clone(),
        atlas_view: atlas.create_view(&TextureViewDescriptor::default()),
        sampler,
        tf,
    });
}

#[derive(Resource)]
struct RaycastPipeline {
    pools_layout: BindGroupLayoutDescriptor,
    view_layout: BindGroupLayoutDescriptor,
    shader: Handle<Shader>,
}

fn init_raycast_pipeline(mut commands: Commands, shader: Res<RaycastShader>) {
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
            ),
        ),
    );
    let view_layout = BindGroupLayoutDescriptor::new(
        "gv_view",
        &BindGroupLayoutEntries::sequential(ShaderStages::FRAGMENT, (uniform_buffer_sized(false, None), texture_depth_2d())),
    );
    commands.insert_resource(RaycastPipeline { pools_layout, view_layout, shader: shader.0.clone() });
}

impl SpecializedRenderPipeline for RaycastPipeline {
    type Key = TextureFormat;

    fn specialize(&self, format: TextureFormat) -> RenderPipelineDescriptor {
        let shader_defs: Vec<ShaderDefVal> = shader_defs().into_iter().map(|(k, v)| ShaderDefVal::UInt(k.into(), v)).collect();
        RenderPipelineDescriptor {
            label: Some("gv_raycast".into()),
            layout: vec![self.pools_layout.clone(), self.view_layout.clone()],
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
                })],
            }),
            ..Default::default()
        }
    }
}

/// Per-view uniform buffers of the pass (ray params and view), kept across frames.
#[derive(Component, Clone)]
struct RaycastUniforms {
    params: Buffer,
    view: Buffer,
}

/// Per-view pipeline and bind groups of the ray-cast pass.
#[derive(Component)]
pub struct ViewRaycast {
    pipeline: CachedRenderPipelineId,
    pools: BindGroup,
    view: BindGroup,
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
    views: Query<(Entity, &ExtractedView, &ExtractedCamera, &ViewDepthTexture, &Msaa, &ExtractedVoxelCamera, Option<&RaycastUniforms>)>,
    mut warned: Local<bool>,
) {
    let (Some(pipeline), Some(pools)) = (pipeline, pools) else { return };
    for (entity, view, camera, depth, msaa, settings, uniforms) in &views {
        if *msaa != Msaa::Off {
            if !*warned {
                error!("gigavoxels: voxel cameras need `Msaa::Off` (the pass samples the depth buffer); this camera draws no volumes");
                *warned = true;
            }
            commands.entity(entity).remove::<ViewRaycast>();
            continue;
        }
        let Some(size) = camera.physical_viewport_size else { continue };
        let params = GpuRayParams::new(&settings.0, extracted.volumes.len() as u32);
        let gv_view = view_params(view.clip_from_view, view.world_from_view.affine(), view.viewport, size);
        // Uniform buffers live with the view and are rewritten in place each frame.
        let uniforms = match uniforms {
            Some(u) => {
                queue.write_buffer(&u.params, 0, bytemuck::bytes_of(&params));
                queue.write_buffer(&u.view, 0, bytemuck::bytes_of(&gv_view));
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
                let u = RaycastUniforms { params: uniform("gv_params", bytemuck::bytes_of(&params)), view: uniform("gv_view", bytemuck::bytes_of(&gv_view)) };
                commands.entity(entity).insert(u.clone());
                u
            }
        };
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
            )),
        );
        let view_group = device.create_bind_group(
            "gv_view",
            &cache.get_bind_group_layout(&pipeline.view_layout),
            &BindGroupEntries::sequential((view_buf.as_entire_binding(), depth.view())),
        );
        let id = pipelines.specialize(&cache, &pipeline, view.target_format);
        commands.entity(entity).insert(ViewRaycast { pipeline: id, pools: pools_group, view: view_group });
    }
}

/// The per-view uniform of the pass from a camera's projection, transform and viewport
/// (perspective projections: `clip_from_view[1][1] = 1/tan(fov/2)`, near = `clip_from_view[3][2]`).
pub fn view_params(clip_from_view: Mat4, world_from_view: Affine3A, viewport: UVec4, size: UVec2) -> GpuViewParams {
    let clip_from_world = clip_from_view * Mat4::from(world_from_view.inverse());
    let (_, rotation, position) = world_from_view.to_scale_rotation_translation();
    let tan_half = 1.0 / clip_from_view.y_axis.y;
    GpuViewParams {
        world_from_clip: clip_from_world.inverse().to_cols_array_2d(),
        clip_from_world: clip_from_world.to_cols_array_2d(),
        camera_position: position.to_array(),
        slope: 2.0 * tan_half / size.y as f32,
        forward: (rotation * Vec3::NEG_Z).to_array(),
        near: clip_from_view.w_axis.z,
        viewport: [viewport.x as f32, viewport.y as f32, viewport.z as f32, viewport.w as f32],
    }
}

/// CPU twin of `gv::view::pixel_ray`: the world ray the pass builds for pixel position
/// `frag` (pixel centres at +0.5) by unprojecting `world_from_clip`.
pub fn pixel_ray_from_view(view: &GpuViewParams, frag: Vec2) -> crate::reference::camera::PixelRay {
    let world_from_clip = Mat4::from_cols_array_2d(&view.world_from_clip);
    let vp = Vec4::from(view.viewport);
    let px = (frag - vp.xy()) / vp.zw();
    let ndc = Vec2::new(px.x * 2.0 - 1.0, 1.0 - px.y * 2.0);
    let h = world_from_clip * Vec4::new(ndc.x, ndc.y, 1.0, 1.0);
    let origin = Vec3::from(view.camera_position);
    let dir = (h.xyz() / h.w - origin).normalize();
    crate::reference::camera::PixelRay { origin, dir, t_near: view.near / dir.dot(Vec3::from(view.forward)), slope: view.slope }
}

/// The ray-cast pass: one fullscreen triangle per voxel camera.
pub fn voxel_raycast_pass(view: ViewQuery<(&ExtractedCamera, &ViewTarget, &ViewRaycast)>, cache: Res<PipelineCache>, mut ctx: RenderContext) {
    let (camera, target, raycast) = view.into_inner();
    let Some(pipeline) = cache.get_render_pipeline(raycast.pipeline) else { return };
    let mut pass = ctx.begin_tracked_render_pass(RenderPassDescriptor {
        label: Some("gv_raycast"),
        color_attachments: &[Some(target.get_color_attachment())],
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
    pass.draw(0..3, 0..1);
}
