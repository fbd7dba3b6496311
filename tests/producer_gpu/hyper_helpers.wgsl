// Test kernels appended to produce_hypertexture.wgsl: sqrt against sqrt_rn, and an echo of
// the uniform and jobs as the shader sees them (layout check).

@group(0) @binding(20) var<storage, read> roots_in: array<f32>;
// Per input: (bits of sqrt(x), bits of sqrt_rn(x)).
@group(0) @binding(21) var<storage, read_write> roots_out: array<vec2<u32>>;

@compute @workgroup_size(64)
fn test_sqrt(@builtin(global_invocation_id) id: vec3<u32>) {
    if (id.x >= arrayLength(&roots_in)) {
        return;
    }
    let x = roots_in[id.x];
    roots_out[id.x] = vec2<u32>(bitcast<u32>(sqrt(x)), bitcast<u32>(sqrt_rn(x)));
}

@group(0) @binding(22) var<storage, read_write> echo: array<vec4<u32>>;

// Writes params (45 vec4) then jobs[0], jobs[1] (3 vec4 each), field by field.
@compute @workgroup_size(1)
fn echo_layout() {
    echo[0] = bitcast<vec4<u32>>(params.surface_sigma);
    echo[1] = bitcast<vec4<u32>>(params.core_inv_shell);
    echo[2] = params.dims;
    echo[3] = params.last;
    echo[4] = params.field;
    for (var o = 0u; o < MAX_OCTAVES; o = o + 1u) {
        echo[5u + o] = params.octave[o];
    }
    for (var b = 0u; b < MAX_BALLS; b = b + 1u) {
        echo[29u + b] = bitcast<vec4<u32>>(params.balls[b]);
    }
    for (var j = 0u; j < 2u; j = j + 1u) {
        let job = jobs[j];
        echo[45u + 3u * j] = vec4<u32>(job.base_lo, job.fence);
        echo[46u + 3u * j] = vec4<u32>(job.base_hi, job.pad_a);
        echo[47u + 3u * j] = vec4<u32>(job.slot, job.pad_b);
    }
    // Keep the grid binding alive in this entry's layout (bound like the producer's).
    if (params.field.w == 12345u) {
        echo[51] = vec4<u32>(bitcast<u32>(grid[0]));
    }
}
