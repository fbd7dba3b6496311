// GPU brick producer of the Menger sponge (src/production/menger.rs): its brick of one
// level (`Menger::brick`, the level's pattern) written to each job's slot with the job's
// apron mask. Integer-only: stored voxel `local` is solid iff its clamped index
// v = clamp(local − apron, 0, m − 1), divided by the pattern's cell, keeps at each of the
// pattern's base-3 digits fewer than two digits equal to 1
// (`in_sponge(v / cell, pattern_levels(level))`) and the mask's bit of the neighbour its
// apron lies towards (`neighbour_bit`) is clear; the solid value is the
// host's `Menger::solid(level)`, so the bricks equal the CPU's bit for bit. Compiled
// after produce_common.wgsl (`f16_rounded`, `thread_voxel`).
//
// Bindings (group 0):
//   0: uniform MengerParams                         (both entries)
//   1: storage, read  array<MengerJob>              (both entries)
//   2, 3: produce_common.wgsl's `voxels` (produce_menger_buffer) and `atlas` (produce_menger_atlas)
// Dispatch: workgroups (ceil(side/4), ceil(side/4), jobs·ceil(side/4)), workgroup size 4³.

// 48 bytes, Rust `GpuMengerParams`.
struct MengerParams {
    // Menger::solid(level): a solid voxel of the batch's level.           offset 0
    solid: vec4<f32>,
    // x: m = 3^levels, y: side = m + 2·apron, z: levels, w: jobs.         offset 16
    dims: vec4<u32>,
    // x: Menger::pattern_levels(level), y: its cell in voxels, z, w: 0.   offset 32
    pattern: vec4<u32>,
}

// 16 bytes, Rust `GpuMengerJob`.
struct MengerJob {
    // Atlas texel of the brick's first stored voxel (apron included).    offset 0
    slot: vec3<u32>,
    // Menger::apron_mask of the brick's node.                            offset 12
    mask: u32,
}

@group(0) @binding(0) var<uniform> params: MengerParams;
@group(0) @binding(1) var<storage, read> jobs: array<MengerJob>;

// menger.rs `in_sponge(v, levels)`: no level with two or more base-3 digits equal to 1.
fn in_sponge(v: vec3<u32>, levels: u32) -> bool {
    var c = v;
    for (var l = 0u; l < levels; l = l + 1u) {
        let d = c % vec3<u32>(3u);
        if (u32(d.x == 1u) + u32(d.y == 1u) + u32(d.z == 1u) >= 2u) {
            return false;
        }
        c = c / vec3<u32>(3u);
    }
    return true;
}

// Stored voxel `local` of the brick whose node has apron mask `mask`.
fn menger_voxel(local: vec3<u32>, mask: u32) -> vec4<f32> {
    let m = params.dims.x;
    // clamp(local − 1, 0, m − 1) (APRON = 1).
    let v = min(max(local, vec3<u32>(1u)) - vec3<u32>(1u), vec3<u32>(m - 1u));
    // menger.rs `neighbour_bit`: per axis 0 below the interior, 1 in it, 2 above it.
    let o = select(select(vec3<u32>(1u), vec3<u32>(2u), local > vec3<u32>(m)), vec3<u32>(0u), local == vec3<u32>(0u));
    let removed = ((mask >> (o.x + 3u * o.y + 9u * o.z)) & 1u) != 0u;
    if (!removed && in_sponge(v / vec3<u32>(params.pattern.y), params.pattern.x)) {
        return params.solid;
    }
    return vec4<f32>(0.0);
}


// Contract-test output: voxel `local` of job j at voxels[j·side³ + (z·side + y)·side + x].
@compute @workgroup_size(4, 4, 4)
fn produce_menger_buffer(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>) {
    var j = 0u;
    var local = vec3<u32>(0u);
    if (!thread_voxel(wid, lid, params.dims.y, params.dims.w, &j, &local)) {
        return;
    }
    store_voxel(j, local, params.dims.y, menger_voxel(local, jobs[j].mask));
}

// The engine's path: into the brick atlas at jobs[j].slot + local, rounded to f16 by hand.
@compute @workgroup_size(4, 4, 4)
fn produce_menger_atlas(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>) {
    var j = 0u;
    var local = vec3<u32>(0u);
    if (!thread_voxel(wid, lid, params.dims.y, params.dims.w, &j, &local)) {
        return;
    }
    store_texel(jobs[j].slot + local, menger_voxel(local, jobs[j].mask));
}
