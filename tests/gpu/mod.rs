//! Test-side GPU helpers: composing the WGSL with naga_oil (the composer Bevy uses), and a
//! wgpu device on the system's adapter (lavapipe in CI).
#![allow(dead_code)]

use std::collections::HashMap;
use std::path::Path;

use gigavoxels::render::shader_defs::shader_defs;
use naga_oil::compose::{ComposableModuleDescriptor, Composer, NagaModuleDescriptor, ShaderDefValue, ShaderLanguage, ShaderType};

/// Import libraries in dependency order (each only imports earlier ones).
pub const LIBRARIES: &[&str] = &[
    "gv/node.wgsl",
    "gv/addressing.wgsl",
    "gv/brick.wgsl",
    "gv/shading.wgsl",
    "gv/bindings.wgsl",
    "gv/transfer.wgsl",
    "gv/marks.wgsl",
    "gv/traverse.wgsl",
    "gv/view.wgsl",
    "gv/scan.wgsl",
];
/// Entry shaders.
pub const ENTRIES: &[&str] = &["raycast.wgsl", "raycast_contract.wgsl", "compact.wgsl", "compact_lists.wgsl"];

pub fn shader_dir() -> &'static Path {
    Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/shaders"))
}

pub fn defs(extra: &[&str]) -> HashMap<String, ShaderDefValue> {
    let mut d: HashMap<String, ShaderDefValue> = shader_defs().into_iter().map(|(k, v)| (k.to_string(), ShaderDefValue::UInt(v))).collect();
    for e in extra {
        d.insert(e.to_string(), ShaderDefValue::Bool(true));
    }
    d
}

/// Composes `entry` with every library, as Bevy would with the same shader defs.
pub fn compose(entry: &str, extra_defs: &[&str]) -> Result<naga::Module, String> {
    let mut composer = Composer::default();
    let defs = defs(extra_defs);
    for lib in LIBRARIES {
        let path = shader_dir().join(lib);
        let source = std::fs::read_to_string(&path).map_err(|e| format!("{lib}: {e}"))?;
        let added = composer.add_composable_module(ComposableModuleDescriptor {
            source: &source,
            file_path: lib,
            language: ShaderLanguage::Wgsl,
            shader_defs: defs.clone(),
            ..Default::default()
        });
        if let Err(e) = added {
            return Err(format!("{lib}: {}", e.emit_to_string(&composer)));
        }
    }
    let source = std::fs::read_to_string(shader_dir().join(entry)).map_err(|e| format!("{entry}: {e}"))?;
    let made = composer.make_naga_module(NagaModuleDescriptor {
        source: &source,
        file_path: entry,
        shader_type: ShaderType::Wgsl,
        shader_defs: defs,
        ..Default::default()
    });
    made.map_err(|e| format!("{entry}: {}", e.emit_to_string(&composer)))
}

/// Validates a composed module.
pub fn validate(module: &naga::Module) -> Result<naga::valid::ModuleInfo, String> {
    naga::valid::Validator::new(naga::valid::ValidationFlags::all(), naga::valid::Capabilities::default()).validate(module).map_err(|e| format!("{e:?}"))
}

/// Byte offsets of the members of the struct whose (possibly naga_oil-decorated) name is `name`.
pub fn struct_layout(module: &naga::Module, name: &str) -> Option<(Vec<(String, u32)>, u32)> {
    for (_, ty) in module.types.iter() {
        let Some(ty_name) = &ty.name else { continue };
        let undecorated = ty_name.split("X_naga_oil").next().unwrap_or(ty_name);
        if undecorated != name {
            continue;
        }
        if let naga::TypeInner::Struct { members, span } = &ty.inner {
            let m = members.iter().map(|m| (m.name.clone().unwrap_or_default(), m.offset)).collect();
            return Some((m, *span));
        }
    }
    None
}

/// The system's wgpu adapter and device. Under `CI=true` a missing adapter fails the test
/// (lavapipe is the adapter there); elsewhere too, since tests never silently skip.
pub fn device() -> (wgpu::Adapter, wgpu::Device, wgpu::Queue) {
    let instance = wgpu::Instance::new(wgpu::InstanceDescriptor { backends: wgpu::Backends::VULKAN, ..wgpu::InstanceDescriptor::new_without_display_handle() });
    let adapter = bevy::tasks::block_on(
        instance.request_adapter(&wgpu::RequestAdapterOptions { power_preference: wgpu::PowerPreference::HighPerformance, ..Default::default() }),
    )
    .unwrap_or_else(|e| panic!("no Vulkan adapter ({e}); install mesa-vulkan-drivers (scripts/test.sh does)"));
    let limits = adapter.limits();
    let (device, queue) = bevy::tasks::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
        label: Some("gigavoxels-test"),
        required_limits: limits,
        ..Default::default()
    }))
    .expect("device");
    (adapter, device, queue)
}

/// The pool limits of an adapter, as the plugin reads them from Bevy's device.
pub fn pool_limits(adapter: &wgpu::Adapter) -> gigavoxels::render::pack::PoolLimits {
    let l = adapter.limits();
    gigavoxels::render::pack::PoolLimits { max_3d: l.max_texture_dimension_3d, max_storage_binding: l.max_storage_buffer_binding_size as u64 }
}

/// Uploads a packed scene's pools (params, nodes, volume table, f16 atlas, trilinear
/// sampler, transfer tables) and the origin tables (raw `OriginLevel` bytes) and binds them as
/// group 0 for `layout` — the layout every traversal entry shares (`shaders/gv/bindings.wgsl`).
pub fn pools_bind_group(
    device: &wgpu::Device,
    queue: &wgpu::Queue,
    layout: &wgpu::BindGroupLayout,
    packed: &gigavoxels::render::pack::PackedScene,
    params: &gigavoxels::render::gpu_types::GpuRayParams,
    origins: &[u8],
) -> wgpu::BindGroup {
    use wgpu::util::DeviceExt;
    let buffer = |bytes: &[u8], usage| device.create_buffer_init(&wgpu::util::BufferInitDescriptor { label: None, contents: bytes, usage });
    let storage = wgpu::BufferUsages::STORAGE;
    let params = buffer(bytemuck::bytes_of(params), wgpu::BufferUsages::UNIFORM);
    let nodes = buffer(bytemuck::cast_slice(&packed.nodes), storage);
    let volumes = buffer(bytemuck::cast_slice(&packed.volumes), storage);
    let tf = buffer(bytemuck::cast_slice(&packed.tf_table), storage);
    let origins = buffer(origins, storage);
    let [w, h, d] = packed.atlas_size;
    let atlas = device.create_texture_with_data(
        queue,
        &wgpu::TextureDescriptor {
            label: Some("atlas"),
            size: wgpu::Extent3d { width: w, height: h, depth_or_array_layers: d },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D3,
            format: wgpu::TextureFormat::Rgba16Float,
            usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
            view_formats: &[],
        },
        wgpu::util::TextureDataOrder::LayerMajor,
        bytemuck::cast_slice(&packed.atlas),
    );
    let atlas_view = atlas.create_view(&Default::default());
    let sampler = device.create_sampler(&wgpu::SamplerDescriptor {
        mag_filter: wgpu::FilterMode::Linear,
        min_filter: wgpu::FilterMode::Linear,
        address_mode_u: wgpu::AddressMode::ClampToEdge,
        address_mode_v: wgpu::AddressMode::ClampToEdge,
        address_mode_w: wgpu::AddressMode::ClampToEdge,
        ..Default::default()
    });
    device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some("pools"),
        layout,
        entries: &[
            wgpu::BindGroupEntry { binding: 0, resource: params.as_entire_binding() },
            wgpu::BindGroupEntry { binding: 1, resource: nodes.as_entire_binding() },
            wgpu::BindGroupEntry { binding: 2, resource: volumes.as_entire_binding() },
            wgpu::BindGroupEntry { binding: 3, resource: wgpu::BindingResource::TextureView(&atlas_view) },
            wgpu::BindGroupEntry { binding: 4, resource: wgpu::BindingResource::Sampler(&sampler) },
            wgpu::BindGroupEntry { binding: 5, resource: tf.as_entire_binding() },
            wgpu::BindGroupEntry { binding: 6, resource: origins.as_entire_binding() },
        ],
    })
}
