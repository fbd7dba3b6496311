// GPU brick producer of the NoiseCloud (src/production/noise.rs), bit-compatible with its
// CPU twin: a soft ball carved by band-limited fractal improved Perlin noise on the exact
// integer lattice (src/production/perlin.rs). Compiled after produce_common.wgsl, which
// holds the helpers named below.
//
// Exactness (testing.md H14):
// * The lattice arithmetic is done in 64-bit integers held as vec2<u32> (x = low word,
//   y = high word). A voxel centre at frequency f is (2g+1)·f / 2r with 2r = 2^k; its cell
//   is the low 32 bits of (2g+1)·f >> k and its fraction the low k bits, rounded to f32 by
//   hand (RNE, and through 53 bits first, as the CPU's `as f64 ... as f32` does), then
//   scaled by 2^-k exactly (built into the exponent field). The host only builds a job when
//   r is a power of two and 2r·f < 2^64 for every kept octave (src/production/gpu_noise.rs).
// * The f32 arithmetic follows the CPU's operation order. Every product whose result feeds
//   an addition goes through `rounded`, an xor with a zero the compiler cannot see (the
//   job's `fence`, always 0), so the driver cannot contract it into a fused multiply-add
//   (WGSL has no `precise`; SPIR-V from naga carries no NoContraction).
//
// Bindings (group 0):
//   0: uniform NoiseParams       (both entries)
//   1: storage, read  array<BrickJob>                 (produce_common.wgsl)
//   2, 3: produce_common.wgsl's `voxels` (produce_noise_buffer) and `atlas` (produce_noise_atlas)
// Dispatch: workgroups (ceil(side/4), ceil(side/4), jobs·ceil(side/4)), workgroup size 4³.

const MAX_OCTAVES: u32 = 24u;

// Per dispatch (one cloud, one level). 448 bytes, Rust `GpuNoiseParams`.
struct NoiseParams {
    // rgb: colour, w: sigma (peak extinction).                             offset 0
    colour_sigma: vec4<f32>,
    // xyz: ball centre as f32 (`c as f32`), w: inv_r = (1/radius) as f32.  offset 16
    centre_inv_rsq: vec4<f32>,
    // x: m, y: side = m + 2·apron, z: k (2r = 2^k), w: kept octaves.     offset 32
    dims: vec4<u32>,
    // x, y: r − 1 (low, high word), z: jobs in this dispatch, w: 0.       offset 48
    last: vec4<u32>,
    // Kept octaves (weight > 0), in order: x: bits of (w_o·amplitude_o) as f32, y: seed + o,
    // z, w: frequency base_frequency << o (low, high word).               offset 64
    octave: array<vec4<u32>, MAX_OCTAVES>,
}

@group(0) @binding(0) var<uniform> params: NoiseParams;
@group(0) @binding(1) var<storage, read> jobs: array<BrickJob>;

// The CPU twin's `NoiseCloud::voxel(g, r)` for stored voxel `local` of `job`.
fn noise_voxel(job: BrickJob, local: vec3<u32>) -> vec4<f32> {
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

    // falloff_f32: 1 − sqrt((dx·dx + dy·dy) + dz·dz) · inv_r, p = centre_f32(g, r).
    let c = params.centre_inv_rsq;
    let dx = to_f32_scaled(ox, k, false) - c.x;
    let dy = to_f32_scaled(oy, k, false) - c.y;
    let dz = to_f32_scaled(oz, k, false) - c.z;
    let dist_sq = rounded(dx * dx) + rounded(dy * dy) + rounded(dz * dz);
    let falloff = 1.0 - rounded(sqrt_rn(dist_sq) * c.w);

    // Fbm::at_voxel over the kept octaves.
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

    // density: sigma · clamp(falloff + noise, 0, 1) (f32::clamp's comparisons).
    var s = falloff + noise;
    if (s < 0.0) {
        s = 0.0;
    }
    if (s > 1.0) {
        s = 1.0;
    }
    let sigma = params.colour_sigma.w * s;
    // material(rgb, sigma)
    return vec4<f32>(params.colour_sigma.x * sigma, params.colour_sigma.y * sigma, params.colour_sigma.z * sigma, sigma);
}

// Contract-test output: voxel `local` of job j at voxels[j·side³ + (z·side + y)·side + x].
@compute @workgroup_size(4, 4, 4)
fn produce_noise_buffer(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>) {
    var j = 0u;
    var local = vec3<u32>(0u);
    if (!thread_voxel(wid, lid, params.dims.y, params.last.z, &j, &local)) {
        return;
    }
    store_voxel(j, local, params.dims.y, noise_voxel(jobs[j], local));
}

// The engine's path: voxel `local` of job j into the brick atlas at jobs[j].slot + local,
// rounded to f16 by hand first.
@compute @workgroup_size(4, 4, 4)
fn produce_noise_atlas(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>) {
    var j = 0u;
    var local = vec3<u32>(0u);
    if (!thread_voxel(wid, lid, params.dims.y, params.last.z, &j, &local)) {
        return;
    }
    let job = jobs[j];
    store_texel(job.slot + local, noise_voxel(job, local));
}
