// Test kernels appended to produce_noise.wgsl: the integer helpers on a list of cases, and
// an echo of the uniform and jobs as the shader sees them (layout check).

// Per case: [2i] = (a.lo, a.hi, b.lo, b.hi), [2i+1] = (k, 0, 0, 0).
@group(0) @binding(10) var<storage, read> cases: array<vec4<u32>>;
// Per case: (mul_wide(a.lo, b.lo), mul_lo(a, b)), (shr_wide(a, k), low_bits(a, k)),
// (to_f32_scaled(a, k, false) bits, to_f32_scaled(a, k, true) bits, shl_wide(a, k)).
@group(0) @binding(11) var<storage, read_write> results: array<vec4<u32>>;

@compute @workgroup_size(64)
fn test_helpers(@builtin(global_invocation_id) id: vec3<u32>) {
    let i = id.x;
    if (2u * i >= arrayLength(&cases)) {
        return;
    }
    let ab = cases[2u * i];
    let k = cases[2u * i + 1u].x;
    let a = ab.xy;
    let b = ab.zw;
    results[3u * i] = vec4<u32>(mul_wide(a.x, b.x), mul_lo(a, b));
    results[3u * i + 1u] = vec4<u32>(shr_wide(a, k), low_bits(a, k));
    results[3u * i + 2u] = vec4<u32>(bitcast<u32>(to_f32_scaled(a, k, false)), bitcast<u32>(to_f32_scaled(a, k, true)), shl_wide(a, k));
}

@group(0) @binding(12) var<storage, read_write> echo: array<vec4<u32>>;

// Writes params (28 vec4) then jobs[0], jobs[1] (3 vec4 each), field by field.
@compute @workgroup_size(1)
fn echo_layout() {
    echo[0] = bitcast<vec4<u32>>(params.colour_sigma);
    echo[1] = bitcast<vec4<u32>>(params.centre_inv_rsq);
    echo[2] = params.dims;
    echo[3] = params.last;
    for (var o = 0u; o < MAX_OCTAVES; o = o + 1u) {
        echo[4u + o] = params.octave[o];
    }
    for (var j = 0u; j < 2u; j = j + 1u) {
        let job = jobs[j];
        echo[28u + 3u * j] = vec4<u32>(job.base_lo, job.fence);
        echo[29u + 3u * j] = vec4<u32>(job.base_hi, job.pad_a);
        echo[30u + 3u * j] = vec4<u32>(job.slot, job.pad_b);
    }
}

@group(0) @binding(13) var<storage, read> floats: array<u32>;
@group(0) @binding(14) var<storage, read_write> halves: array<u32>;

// f16_rounded on each f32 bit pattern.
@compute @workgroup_size(64)
fn test_f16(@builtin(global_invocation_id) id: vec3<u32>) {
    if (id.x >= arrayLength(&floats)) {
        return;
    }
    halves[id.x] = bitcast<u32>(f16_rounded(bitcast<f32>(floats[id.x])));
}

@group(0) @binding(15) var<storage, read> probe_in: array<f32>;
@group(0) @binding(16) var<storage, read_write> probe_out: array<f32>;

// Does the driver contract a * b + c? (inputs from memory: nothing to fold)
@compute @workgroup_size(1)
fn probe_fma() {
    let a = probe_in[0];
    let b = probe_in[1];
    let c = probe_in[2];
    fence_bits = bitcast<u32>(probe_in[3]);
    probe_out[0] = a * b + c;
    probe_out[1] = fma(a, b, c);
    probe_out[2] = rounded(a * b) + c;
    probe_out[3] = c + b * a;
}
