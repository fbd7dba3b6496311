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

// Node-local bounds of a fetch: the centres of the outermost apron texels less
// FETCH_MARGIN texels (src/structure/brick_pool.rs `apron_bounds`, `FETCH_MARGIN`), so
// gradient samples ½ voxel past a face read the apron (testing.md H12) and no fetch reaches
// a neighbouring slot, even with the rounding of normalised coordinates.
fn apron_bounds(m: u32) -> vec2<f32> {
    let a = (f32(APRON) - 0.5 - bitcast<f32>(#{FETCH_MARGIN_BITS}u)) / f32(m);
    return vec2<f32>(-a, 1.0 + a);
}

// The atlas position of `slot`'s first interior texel: slot origin + APRON (a ray's mip
// queue keeps it per node, so no fetch repeats the integer divisions of slot_origin).
fn slot_texel(p: BrickPacking, slot: u32) -> vec3<f32> {
    return vec3<f32>(slot_origin(p, slot)) + f32(APRON);
}

// Normalised atlas coordinate of node-local u in the slot whose first interior texel is
// `texel` (slot_texel): texel + u·M (texel centres at +0.5), u clamped to apron_bounds; the
// twin of BrickPool::sample's index arithmetic.
fn atlas_uvw(texel: vec3<f32>, m: u32, u: vec3<f32>, atlas_size: vec3<f32>) -> vec3<f32> {
    let b = apron_bounds(m);
    return (texel + clamp(u, vec3(b.x), vec3(b.y)) * f32(m)) / atlas_size;
}
