// The pools and tables every traversal reads: bind group 0, shared by the ray-cast pass and
// the contract-test kernel. Rust layout twins: src/render/gpu_types.rs.
#define_import_path gv::bindings

#import gv::brick::BrickPacking

struct GpuVolume {
    volume_from_world: mat4x4<f32>,
    normal_from_local: mat3x3<f32>,
    n: u32,
    m: u32,
    kind: u32,
    node_offset: u32,
    packing: BrickPacking,
    sigma_scale: f32,
    tf_offset: u32,
    tile_offset: u32,
    brick_offset: u32,
    scale_free: u32,
    max_level: u32,
    lod_scale: f32,
    // N^-max_level, 0 when scale-free (src/reference/shading.rs finest_inv).
    finest_inv: f32,
    // σ_m·ℓ of a binary volume's finest voxel, 0 otherwise (shading.rs lit_depth).
    lit_depth: f32,
    pad_a: u32,
    pad_b: u32,
    pad_c: u32,
}

struct GpuRayParams {
    light_dir: vec3<f32>,
    step: f32,
    lod_bias: f32,
    opacity_threshold: f32,
    max_iterations: u32,
    shading: u32,
    mip_filtering: u32,
    volume_count: u32,
    frame: u32,
    debug: u32,
    preintegration: u32,
    pad_a: u32,
    pad_b: u32,
    pad_c: u32,
}

// The ray origin at every level of a tree (src/reference/origin.rs): `offset` = o·N^L − cell_L
// in [−½, ½], `step` = cell_L − N·cell_{L−1}. The pass holds one table of ORIGIN_LEVELS per
// volume for its view's eye; the contract kernel one per ray.
struct OriginLevel {
    offset: vec3<f32>,
    step: vec3<i32>,
}

@group(0) @binding(0) var<uniform> params: GpuRayParams;
@group(0) @binding(1) var<storage, read> nodes: array<vec2<u32>>;
@group(0) @binding(2) var<storage, read> volumes: array<GpuVolume>;
@group(0) @binding(3) var atlas: texture_3d<f32>;
@group(0) @binding(4) var atlas_sampler: sampler;
@group(0) @binding(5) var<storage, read> tf_table: array<vec4<f32>>;
@group(0) @binding(6) var<storage, read> origins: array<OriginLevel>;
