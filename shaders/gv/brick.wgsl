// Mirrors src/structure/brick_pool.rs: slot placement in the 3D atlas and the trilinear fetch.
#define_import_path gv::brick

const APRON: u32 = #{APRON}u;

// Per-volume brick packing: slots of `side`^3 texels, `per_x` × `per_y` per layer,
// layers stacked along z from `origin_z`.
struct BrickPacking {
    per_x: u32,
    per_y: u32,
    origin_z: u32,
    side: u32,
}

fn slot_origin(p: BrickPacking, slot: u32) -> vec3<u32> {
    let layer = p.per_x * p.per_y;
    return vec3<u32>(p.side * (slot % p.per_x), p.side * ((slot / p.per_x) % p.per_y), p.origin_z + p.side * (slot / layer));
}

// Normalised atlas coordinate of node-local u ∈ [0,1]^3 in `slot`: texel APRON + u·M
// (texel centres at +0.5), the twin of BrickPool::sample's index arithmetic.
fn atlas_uvw(p: BrickPacking, m: u32, slot: u32, u: vec3<f32>, atlas_size: vec3<f32>) -> vec3<f32> {
    let texel = vec3<f32>(slot_origin(p, slot)) + f32(APRON) + clamp(u, vec3(0.0), vec3(1.0)) * f32(m);
    return texel / atlas_size;
}
