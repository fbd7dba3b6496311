//! Pipelines and specialisation: the bind group layouts (group 0 pools, 1 view, 2 usage
//! stamps; the compaction kernels' own), the two one-workgroup compaction kernels, and the
//! ray-cast pipeline specialised per target format and feedback mode ([`PassFeedback`]:
//! shader defs `GV_FEEDBACK`, `GV_EXACT`, `GV_NODE_LISTS`; node lists add 3 `Rgba32Uint`
//! colour targets). Every constant the WGSL uses arrives as a shader def
//! (`crate::render::shader_defs`).

use bevy::prelude::*;
use bevy::render::render_resource::binding_types::{
    sampler, storage_buffer_read_only_sized, storage_buffer_sized, texture_2d, texture_3d, texture_depth_2d, uniform_buffer_sized,
};
use bevy::render::render_resource::*;
use bevy::shader::{Shader, ShaderDefVal};

use super::RaycastShader;
use crate::render::shader_defs::shader_defs;

/// Bind group layouts of the pass and the compaction kernels, the kernels, and the pass's shader.
#[derive(Resource)]
pub(super) struct RaycastPipeline {
    pub(super) pools_layout: BindGroupLayoutDescriptor,
    pub(super) view_layout: BindGroupLayoutDescriptor,
    pub(super) feedback_layout: BindGroupLayoutDescriptor,
    pub(super) exact_layout: BindGroupLayoutDescriptor,
    pub(super) compact_layout: BindGroupLayoutDescriptor,
    pub(super) compact: CachedComputePipelineId,
    pub(super) lists_layout: BindGroupLayoutDescriptor,
    pub(super) compact_lists: CachedComputePipelineId,
    pub(super) shader: Handle<Shader>,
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

pub(super) fn init_raycast_pipeline(mut commands: Commands, shader: Res<RaycastShader>, cache: Res<PipelineCache>) {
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
            (storage_buffer_sized(false, None), storage_buffer_sized(false, None), storage_buffer_sized(false, None), storage_buffer_sized(false, None)),
        ),
    );
    let exact_layout = BindGroupLayoutDescriptor::new(
        "gv_feedback_exact",
        &BindGroupLayoutEntries::sequential(
            ShaderStages::FRAGMENT,
            (
                storage_buffer_sized(false, None),
                storage_buffer_sized(false, None),
                storage_buffer_sized(false, None),
                storage_buffer_sized(false, None),
                storage_buffer_sized(false, None),
            ),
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
                storage_buffer_read_only_sized(false, None),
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
