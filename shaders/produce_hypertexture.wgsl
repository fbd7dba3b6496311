// GPU brick producer of the hypertexture (src/production/hypertexture.rs), bit-compatible
// with its CPU twin: for stored voxel g (clamped like `fill_brick`) with centre
// p = centre_f32(g, r), distance d = field.distance_f32(p) (a union of balls or a mesh's
// trilinear `SdfGrid`), noise n = Fbm::at_voxel(g, r),
//   α = clamp(0.5 − d·inv_shell + n, 0, 1),
//   voxel = material(s + α·(c − s), σ·α)   (s: surface colour, c: core colour).
//
// Compiled after produce_common.wgsl (the helpers it shares with the other producers).
// Exactness (testing.md H14), as in produce_noise.wgsl:
// * lattice arithmetic in 64-bit integers held as vec2<u32>; fractions and voxel centres
//   rounded to f32 by hand (RNE); the host builds a job only when r is a power of two and
//   2r·f_o < 2^64 for every kept octave (src/gpu_hypertexture.rs);
// * f32 arithmetic in the CPU's order, every product that feeds an addition through
//   `rounded` (the FMA fence);
// * square roots through `sqrt_rn`: the driver's sqrt (WGSL and Vulkan only promise the
//   accuracy of 1/inverseSqrt, a few ulp) corrected to the correctly rounded value with an
//   exact integer test, so the result is Rust's `f32::sqrt` whatever the driver does, as long
//   as its estimate is within 7 ulp.
//
// Bindings (group 0):
//   0: uniform HyperParams                              (both entries)
//   1: storage, read  array<BrickJob>                   (both entries; produce_common.wgsl)
//   2, 3: produce_common.wgsl's `voxels` (produce_hypertexture_buffer) and `atlas` (produce_hypertexture_atlas)
//   4: storage, read  array<f32>: the SdfGrid's res³ values, x fastest, index (k·res + j)·res + i
//      (both entries; for a ball union bind any buffer of ≥ 4 bytes, it is not read)
// Dispatch: workgroups (ceil(side/4), ceil(side/4), jobs·ceil(side/4)), workgroup size 4³.

const MAX_OCTAVES: u32 = 24u;
const MAX_BALLS: u32 = 16u;
const FIELD_BALLS: u32 = 0u;
const FIELD_GRID: u32 = 1u;

// Per dispatch (one hypertexture, one level). 720 bytes, Rust `GpuHypertextureParams`.
struct HyperParams {
    // rgb: surface colour s, w: sigma (peak extinction).                   offset 0
    surface_sigma: vec4<f32>,
    // rgb: core colour c, w: inv_shell = (1/shell) as f32.                 offset 16
    core_inv_shell: vec4<f32>,
    // x: m, y: side = m + 2·apron, z: k (2r = 2^k), w: kept octaves.       offset 32
    dims: vec4<u32>,
    // x, y: r − 1 (low, high word), z: jobs in this dispatch, w: 0.         offset 48
    last: vec4<u32>,
    // x: FIELD_BALLS or FIELD_GRID, y: balls (1..=16), z: grid res, w: 0.   offset 64
    field: vec4<u32>,
    // Kept octaves (weight > 0), in order: x: bits of (w_o·amplitude_o) as f32, y: seed + o,
    // z, w: frequency base_frequency << o (low, high word).                 offset 80
    octave: array<vec4<u32>, MAX_OCTAVES>,
    // Balls of the union: xyz: centre as f32 (`c as f32`), w: radius as f32. offset 464
    balls: array<vec4<f32>, MAX_BALLS>,
}

@group(0) @binding(0) var<uniform> params: HyperParams;
@group(0) @binding(1) var<storage, read> jobs: array<BrickJob>;
@group(0) @binding(4) var<storage, read> grid: array<f32>;

// ---------------------------------------------------------------- the fields

// hypertexture.rs `SdfField::Balls` in `distance_f32`: min over balls of
// sqrt((dx·dx + dy·dy) + dz·dz) − r, folded from +inf (the first ball's value: min(inf, d) = d).
fn ball_distance(p: vec3<f32>) -> f32 {
    var d = 0.0;
    for (var b = 0u; b < MAX_BALLS; b = b + 1u) {
        if (b >= params.field.y) {
            break;
        }
        let ball = params.balls[b];
        let dx = p.x - ball.x;
        let dy = p.y - ball.y;
        let dz = p.z - ball.z;
        let db = sqrt_rn(rounded(dx * dx) + rounded(dy * dy) + rounded(dz * dz)) - ball.w;
        if (b == 0u) {
            d = db;
        } else {
            d = min(d, db);
        }
    }
    return d;
}

// mesh_sdf.rs `lattice_coordinate` for one axis of a grid of n samples.
struct GridAxis {
    i0: u32,
    i1: u32,
    t: f32,
}

fn lattice_coordinate(x: f32, n: u32) -> GridAxis {
    let r = f32(n);
    let g = min(max(rounded(x * r) - 0.5, 0.0), r - 1.0);
    let i0 = min(u32(floor(g)), max(n, 2u) - 2u);
    return GridAxis(i0, min(i0 + 1u, n - 1u), g - f32(i0));
}

// mesh_sdf.rs `lerp`: ((1 − t)·a) + (t·b).
fn grid_lerp(a: f32, b: f32, t: f32) -> f32 {
    return rounded((1.0 - t) * a) + rounded(t * b);
}

fn grid_value(i: u32, j: u32, k: u32, n: u32) -> f32 {
    return grid[(k * n + j) * n + i];
}

// mesh_sdf.rs `SdfGrid::sample_f32` (p is finite and the grid has res³ values: the host
// checks the length).
fn grid_distance(p: vec3<f32>) -> f32 {
    let n = params.field.z;
    let ax = lattice_coordinate(p.x, n);
    let ay = lattice_coordinate(p.y, n);
    let az = lattice_coordinate(p.z, n);
    let c00 = grid_lerp(grid_value(ax.i0, ay.i0, az.i0, n), grid_value(ax.i1, ay.i0, az.i0, n), ax.t);
    let c10 = grid_lerp(grid_value(ax.i0, ay.i1, az.i0, n), grid_value(ax.i1, ay.i1, az.i0, n), ax.t);
    let c01 = grid_lerp(grid_value(ax.i0, ay.i0, az.i1, n), grid_value(ax.i1, ay.i0, az.i1, n), ax.t);
    let c11 = grid_lerp(grid_value(ax.i0, ay.i1, az.i1, n), grid_value(ax.i1, ay.i1, az.i1, n), ax.t);
    let inner = grid_lerp(grid_lerp(c00, c10, ay.t), grid_lerp(c01, c11, ay.t), az.t);
    let ox = max(max(-p.x, p.x - 1.0), 0.0);
    let oy = max(max(-p.y, p.y - 1.0), 0.0);
    let oz = max(max(-p.z, p.z - 1.0), 0.0);
    return inner + sqrt_rn(rounded(ox * ox) + rounded(oy * oy) + rounded(oz * oz));
}

// ---------------------------------------------------------------- the voxel

// perlin.rs `Fbm::at_voxel` over the kept octaves, from 2g + 1 per axis.
fn fbm_at_voxel(ox: vec2<u32>, oy: vec2<u32>, oz: vec2<u32>) -> f32 {
    let k = params.dims.z;
    var noise = 0.0;
    for (var o = 0u; o < MAX_OCTAVES; o = o + 1u) {
        if (o >= params.dims.w) {
            break;
        }
        let oct = params.octave[o];
        let freq = oct.zw;
        let nx = mul_lo(ox, freq);
        let ny = mul_lo(oy, freq);
        let nz = mul_lo(oz, freq);
        let cell = vec3<u32>(shr_wide(nx, k).x, shr_wide(ny, k).x, shr_wide(nz, k).x);
        let frac = vec3<f32>(
            to_f32_scaled(low_bits(nx, k), k, true),
            to_f32_scaled(low_bits(ny, k), k, true),
            to_f32_scaled(low_bits(nz, k), k, true),
        );
        noise = noise + rounded(bitcast<f32>(oct.x) * perlin_noise(cell, frac, oct.y));
    }
    return noise;
}

// The CPU twin's voxel of global index g (fill_brick's closure in `Hypertexture::produce`)
// for stored voxel `local` of `job`.
fn hypertexture_voxel(job: BrickJob, local: vec3<u32>) -> vec4<f32> {
    fence_bits = job.fence;
    let k = params.dims.z;
    let last = params.last.xy;
    // 2g + 1 per axis.
    let gx = global_index(vec2<u32>(job.base_lo.x, job.base_hi.x), local.x, last);
    let gy = global_index(vec2<u32>(job.base_lo.y, job.base_hi.y), local.y, last);
    let gz = global_index(vec2<u32>(job.base_lo.z, job.base_hi.z), local.z, last);
    let ox = shl_wide(gx, 1u) | vec2<u32>(1u, 0u);
    let oy = shl_wide(gy, 1u) | vec2<u32>(1u, 0u);
    let oz = shl_wide(gz, 1u) | vec2<u32>(1u, 0u);

    // p = centre_f32(g, r) per axis; d = field.distance_f32(p).
    let p = vec3<f32>(to_f32_scaled(ox, k, false), to_f32_scaled(oy, k, false), to_f32_scaled(oz, k, false));
    var d = 0.0;
    if (params.field.x == FIELD_GRID) {
        d = grid_distance(p);
    } else {
        d = ball_distance(p);
    }
    let noise = fbm_at_voxel(ox, oy, oz);

    // alpha: clamp(0.5 − d·inv_shell + noise, 0, 1) (f32::clamp's comparisons).
    var alpha = 0.5 - rounded(d * params.core_inv_shell.w) + noise;
    if (alpha < 0.0) {
        alpha = 0.0;
    }
    if (alpha > 1.0) {
        alpha = 1.0;
    }
    // voxel: material(s + α·(c − s), σ·α).
    let s = params.surface_sigma;
    let c = params.core_inv_shell;
    let r = s.x + rounded(alpha * (c.x - s.x));
    let g = s.y + rounded(alpha * (c.y - s.y));
    let b = s.z + rounded(alpha * (c.z - s.z));
    let sigma = s.w * alpha;
    return vec4<f32>(r * sigma, g * sigma, b * sigma, sigma);
}

// ---------------------------------------------------------------- entries

// Contract-test output: voxel `local` of job j at voxels[j·side³ + (z·side + y)·side + x].
@compute @workgroup_size(4, 4, 4)
fn produce_hypertexture_buffer(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>) {
    var j = 0u;
    var local = vec3<u32>(0u);
    if (!thread_voxel(wid, lid, params.dims.y, params.last.z, &j, &local)) {
        return;
    }
    store_voxel(j, local, params.dims.y, hypertexture_voxel(jobs[j], local));
}

// The engine's path: voxel `local` of job j into the brick atlas at jobs[j].slot + local,
// rounded to f16 by hand first (the driver's own f32 → f16 conversion is not RNE on lavapipe).
@compute @workgroup_size(4, 4, 4)
fn produce_hypertexture_atlas(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>) {
    var j = 0u;
    var local = vec3<u32>(0u);
    if (!thread_voxel(wid, lid, params.dims.y, params.last.z, &j, &local)) {
        return;
    }
    let job = jobs[j];
    store_texel(job.slot + local, hypertexture_voxel(job, local));
}
