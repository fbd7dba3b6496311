// Shared by the GPU brick producers (produce_noise, produce_hypertexture, produce_menger),
// which the Rust side compiles as this file followed by theirs: exact 64-bit lattice
// integers in vec2<u32> (x = low word), the f32 helpers in the CPU's operation order with
// the FMA fence, improved Perlin noise, clamp-to-edge voxel indices, the correctly rounded
// square root, f16 rounding for the atlas store, the thread → stored voxel mapping, and the
// per-brick job and the two outputs (bindings 2 and 3) the producers share.
// Exactness notes: produce_noise.wgsl's header. The including shader sets `fence_bits`
// from its job (always 0) before using `rounded`.

var<private> fence_bits: u32;

// Per brick of the lattice producers (noise, hypertexture). 48 bytes, Rust `GpuBrickJob`.
struct BrickJob {
    // coord·M per axis (first interior voxel's global index), low words.  offset 0
    base_lo: vec3<u32>,
    // Must be 0: the FMA fence (see `rounded`).                           offset 12
    fence: u32,
    // coord·M, high words.                                                 offset 16
    base_hi: vec3<u32>,
    pad_a: u32,
    // Atlas texel of the brick's first stored voxel (apron included).      offset 32
    slot: vec3<u32>,
    pad_b: u32,
}

// Every producer's two outputs: the contract tests' f32 voxels (binding 2, the `_buffer`
// entries) and the brick atlas (binding 3, the `_atlas` entries, the engine's path).
@group(0) @binding(2) var<storage, read_write> voxels: array<vec4<f32>>;
@group(0) @binding(3) var atlas: texture_storage_3d<rgba16float, write>;

// Voxel `local` of job j at voxels[j·side³ + (z·side + y)·side + x].
fn store_voxel(j: u32, local: vec3<u32>, side: u32, v: vec4<f32>) {
    voxels[j * side * side * side + (local.z * side + local.y) * side + local.x] = v;
}

// `v` into the atlas at `texel`, rounded to f16 by hand first (the driver's own f32 → f16
// conversion is not RNE on lavapipe).
fn store_texel(texel: vec3<u32>, v: vec4<f32>) {
    textureStore(atlas, texel, vec4<f32>(f16_rounded(v.x), f16_rounded(v.y), f16_rounded(v.z), f16_rounded(v.w)));
}

// ---------------------------------------------------------------- 64-bit integers

// Full 32×32 → 64-bit product.
fn mul_wide(a: u32, b: u32) -> vec2<u32> {
    let al = a & 0xffffu;
    let ah = a >> 16u;
    let bl = b & 0xffffu;
    let bh = b >> 16u;
    let ll = al * bl;
    let lh = al * bh;
    let hl = ah * bl;
    let hh = ah * bh;
    let mid = (ll >> 16u) + (lh & 0xffffu) + (hl & 0xffffu);
    let lo = (ll & 0xffffu) | (mid << 16u);
    let hi = hh + (lh >> 16u) + (hl >> 16u) + (mid >> 16u);
    return vec2<u32>(lo, hi);
}

// Low 64 bits of a 64×64-bit product (wrapping, like u64::wrapping_mul).
fn mul_lo(a: vec2<u32>, b: vec2<u32>) -> vec2<u32> {
    let p = mul_wide(a.x, b.x);
    return vec2<u32>(p.x, p.y + a.x * b.y + a.y * b.x);
}

fn add_wide(a: vec2<u32>, b: vec2<u32>) -> vec2<u32> {
    let lo = a.x + b.x;
    return vec2<u32>(lo, a.y + b.y + select(0u, 1u, lo < a.x));
}

// a − 1 for a ≠ 0.
fn dec_wide(a: vec2<u32>) -> vec2<u32> {
    return vec2<u32>(a.x - 1u, a.y - select(0u, 1u, a.x == 0u));
}

fn less_wide(a: vec2<u32>, b: vec2<u32>) -> bool {
    return a.y < b.y || (a.y == b.y && a.x < b.x);
}

// a >> k, k in [0, 63].
fn shr_wide(a: vec2<u32>, k: u32) -> vec2<u32> {
    if (k == 0u) {
        return a;
    }
    if (k >= 32u) {
        return vec2<u32>(a.y >> (k - 32u), 0u);
    }
    return vec2<u32>((a.x >> k) | (a.y << (32u - k)), a.y >> k);
}

// a << k, k in [0, 63].
fn shl_wide(a: vec2<u32>, k: u32) -> vec2<u32> {
    if (k == 0u) {
        return a;
    }
    if (k >= 32u) {
        return vec2<u32>(0u, a.x << (k - 32u));
    }
    return vec2<u32>(a.x << k, (a.y << k) | (a.x >> (32u - k)));
}

// a mod 2^k, k in [0, 63].
fn low_bits(a: vec2<u32>, k: u32) -> vec2<u32> {
    if (k >= 32u) {
        return vec2<u32>(a.x, a.y & ((1u << (k - 32u)) - 1u));
    }
    return vec2<u32>(a.x & ((1u << k) - 1u), 0u);
}

// RNE(a)·2^-k as f32, k in [0, 63], a < 2^64. With `via_double`, a is first rounded to 53
// significant bits (RNE), as `(a as f64 / 2^k as f64) as f32` does; without, one rounding,
// as `(a as f32) * 2^-k`. The result is built from its fields: no float op, no driver
// rounding mode involved.
fn to_f32_scaled(a: vec2<u32>, k: u32, via_double: bool) -> f32 {
    if (a.x == 0u && a.y == 0u) {
        return 0.0;
    }
    let lz = select(countLeadingZeros(a.y), 32u + countLeadingZeros(a.x), a.y == 0u);
    var msb = 63u - lz;
    // Normalised: bit 63 set.
    var n = shl_wide(a, lz);
    if (via_double) {
        // Keep bits 63..11: lsb bit 11, halfway bit 10, sticky bits 9..0.
        let lsb = (n.x >> 11u) & 1u;
        let halfway = (n.x >> 10u) & 1u;
        let sticky = n.x & 0x3ffu;
        let up = halfway == 1u && (sticky != 0u || lsb == 1u);
        n = vec2<u32>(n.x & 0xfffff800u, n.y);
        if (up) {
            n = add_wide(n, vec2<u32>(0x800u, 0u));
            if (n.y == 0u) {
                // Carried out of bit 63: 2^64 = 2^63 · 2.
                n = vec2<u32>(0u, 0x80000000u);
                msb = msb + 1u;
            }
        }
    }
    // Keep bits 63..40 (hi bits 31..8): lsb hi bit 8, halfway hi bit 7, sticky the rest.
    var m = n.y >> 8u;
    let lsb = m & 1u;
    let halfway = (n.y >> 7u) & 1u;
    let sticky = (n.y & 0x7fu) | n.x;
    if (halfway == 1u && (sticky != 0u || lsb == 1u)) {
        m = m + 1u;
        if (m == 0x1000000u) {
            m = 0x800000u;
            msb = msb + 1u;
        }
    }
    // value = m · 2^(msb − 23 − k); exponent field msb − k + 127 ∈ [64, 191].
    return bitcast<f32>(((msb + 127u - k) << 23u) | (m & 0x7fffffu));
}

// ---------------------------------------------------------------- f32, in the CPU's order

// x rounded to f32 as a separate operation: stops a driver fusing the product x into the
// addition it feeds (the fence is 0, unknown to the compiler).
fn rounded(x: f32) -> f32 {
    return bitcast<f32>(bitcast<u32>(x) ^ fence_bits);
}

fn pcg(v: u32) -> u32 {
    let state = v * 747796405u + 2891336453u;
    let word = ((state >> ((state >> 28u) + 4u)) ^ state) * 277803737u;
    return (word >> 22u) ^ word;
}

// perlin.rs `hash3`.
fn hash_cell(x: u32, y: u32, z: u32, seed: u32) -> u32 {
    return pcg(pcg(pcg(seed ^ x) + y) + z);
}

// t * t * t * (t * (t * 6.0 - 15.0) + 10.0)
fn fade(t: f32) -> f32 {
    return t * t * t * (rounded(t * (rounded(t * 6.0) - 15.0)) + 10.0);
}

fn grad(hash: u32, x: f32, y: f32, z: f32) -> f32 {
    let h = hash & 15u;
    var u = y;
    if (h < 8u) {
        u = x;
    }
    var v = z;
    if (h < 4u) {
        v = y;
    } else if (h == 12u || h == 14u) {
        v = x;
    }
    var su = -u;
    if ((h & 1u) == 0u) {
        su = u;
    }
    var sv = -v;
    if ((h & 2u) == 0u) {
        sv = v;
    }
    return su + sv;
}

// a + t * (b - a)
fn lerp(a: f32, b: f32, t: f32) -> f32 {
    return a + rounded(t * (b - a));
}

// Gradient term of corner c + d: grad(hash3(c + d), f − d).
fn corner(c: vec3<u32>, f: vec3<f32>, d: vec3<u32>, seed: u32) -> f32 {
    let h = hash_cell(c.x + d.x, c.y + d.y, c.z + d.z, seed);
    return grad(h, f.x - f32(d.x), f.y - f32(d.y), f.z - f32(d.z));
}

// perlin.rs `perlin3`.
fn perlin_noise(c: vec3<u32>, f: vec3<f32>, seed: u32) -> f32 {
    let u = fade(f.x);
    let v = fade(f.y);
    let w = fade(f.z);
    let glll = corner(c, f, vec3<u32>(0u, 0u, 0u), seed);
    let ghll = corner(c, f, vec3<u32>(1u, 0u, 0u), seed);
    let glhl = corner(c, f, vec3<u32>(0u, 1u, 0u), seed);
    let ghhl = corner(c, f, vec3<u32>(1u, 1u, 0u), seed);
    let gllh = corner(c, f, vec3<u32>(0u, 0u, 1u), seed);
    let ghlh = corner(c, f, vec3<u32>(1u, 0u, 1u), seed);
    let glhh = corner(c, f, vec3<u32>(0u, 1u, 1u), seed);
    let ghhh = corner(c, f, vec3<u32>(1u, 1u, 1u), seed);
    return lerp(
        lerp(lerp(glll, ghll, u), lerp(glhl, ghhl, u), v),
        lerp(lerp(gllh, ghlh, u), lerp(glhh, ghhh, u), v),
        w,
    );
}

// Global index of stored voxel `local` along one axis: clamp(base + local − apron, 0, r − 1).
fn global_index(base: vec2<u32>, local: u32, last: vec2<u32>) -> vec2<u32> {
    let s = add_wide(base, vec2<u32>(local, 0u));
    if (s.x == 0u && s.y == 0u) {
        return s;
    }
    let g = dec_wide(s);
    if (less_wide(last, g)) {
        return last;
    }
    return g;
}

// ---------------------------------------------------------------- square root

// sqrt(x) rounded to nearest f32, ties impossible (a midpoint between f32s has 25
// significant bits, its square ≥ 49, x has 24): the driver's estimate s is stepped by one
// ulp until (s − ½ulp⁻)² < x < (s + ½ulp)², tested exactly in 64-bit integers. x = +0, +inf,
// NaN and negatives are left to the driver (the producer only takes roots of sums of squares,
// where +0 is exact).
fn sqrt_rn(x: f32) -> f32 {
    let bx = bitcast<u32>(x);
    if (bx == 0u || bx >= 0x7f800000u) {
        return sqrt(x);
    }
    // x = mx · 2^ex with mx ∈ [2^23, 2^24) (subnormals normalised).
    var mx = bx & 0x7fffffu;
    var ex = i32(bx >> 23u) - 150;
    if ((bx >> 23u) == 0u) {
        let z = countLeadingZeros(mx) - 8u;
        mx = mx << z;
        ex = -149 - i32(z);
    } else {
        mx = mx | 0x800000u;
    }
    var s = sqrt(x);
    for (var i = 0u; i < 8u; i = i + 1u) {
        let bs = bitcast<u32>(s);
        // s = ms · 2^es, ms ∈ [2^23, 2^24).
        let ms = (bs & 0x7fffffu) | 0x800000u;
        let es = i32(bs >> 23u) - 150;
        // (s ± ½ulp)² = (2ms ± 1)² · 2^(2es − 2), against x = (mx · 2^sh) · 2^(2es − 2).
        // For s within a factor 2 of √x, mx·2^sh ≈ 4ms² ∈ [2^47, 2^51): sh ∈ [23, 28].
        let sh = ex - 2 * es + 2;
        if ((bs >> 23u) == 0u || sh < 20 || sh > 31) {
            break;
        }
        let xs = shl_wide(vec2<u32>(mx, 0u), u32(sh));
        if (!less_wide(xs, mul_wide(2u * ms + 1u, 2u * ms + 1u))) {
            // x ≥ (s + ½ulp)²: s is too small.
            s = bitcast<f32>(bs + 1u);
            continue;
        }
        // The midpoint below s: at ms = 2^23 the ulp below is half as large,
        // (s − ¼ulp)² = (4ms − 1)² · 2^(2es − 4).
        var below = false;
        if (ms == 0x800000u) {
            below = less_wide(shl_wide(xs, 2u), mul_wide(4u * ms - 1u, 4u * ms - 1u));
        } else {
            below = less_wide(xs, mul_wide(2u * ms - 1u, 2u * ms - 1u));
        }
        if (below) {
            s = bitcast<f32>(bs - 1u);
            continue;
        }
        break;
    }
    return s;
}

// x rounded to the nearest binary16 value (ties to even, f16 subnormals kept), as f32, so
// the rgba16float store converts exactly whatever rounding the driver's f32 → f16 uses
// (lavapipe's is not round-to-nearest-even). Equals the engine's `pack::f32_to_f16_bits`
// and `half::f16::from_f32`; |x| ≥ 65520 gives ±inf (the CPU packer refuses > 65504).
fn f16_rounded(x: f32) -> f32 {
    let b = bitcast<u32>(x);
    let sign = b & 0x80000000u;
    let a = b & 0x7fffffffu;
    let e = a >> 23u;
    if (e == 255u) {
        return x;
    }
    if (e < 102u) {
        // Below 2^-25: ±0.
        return bitcast<f32>(sign);
    }
    if (e == 102u) {
        // [2^-25, 2^-24): the tie 2^-25 goes to 0 (even), the rest to 2^-24.
        if ((a & 0x7fffffu) == 0u) {
            return bitcast<f32>(sign);
        }
        return bitcast<f32>(sign | 0x33800000u);
    }
    // Bits of the f32 pattern below the f16 quantum: 13 for f16 normals (e ≥ 113), up to
    // 23 for f16 subnormals (quantum 2^-24). Rounding the pattern carries into the exponent.
    let drop = 13u + select(0u, 113u - e, e < 113u);
    let unit = 1u << drop;
    let rest = a & (unit - 1u);
    var r = a - rest;
    let halfway = unit >> 1u;
    if (rest > halfway || (rest == halfway && (r & unit) != 0u)) {
        r = r + unit;
    }
    if (r >= 0x47800000u) {
        // 65536 and beyond: the f16 infinity.
        r = 0x7f800000u;
    }
    return bitcast<f32>(sign | r);
}

// Stored voxel of the thread (bricks of `side` stored voxels, `jobs` of them in the
// dispatch, workgroups as the Rust `gpu_noise::workgroups`), or false outside them.
fn thread_voxel(wid: vec3<u32>, lid: vec3<u32>, side: u32, jobs: u32, job_index: ptr<function, u32>, local: ptr<function, vec3<u32>>) -> bool {
    let blocks = (side + 3u) / 4u;
    *job_index = wid.z / blocks;
    *local = vec3<u32>(wid.x * 4u + lid.x, wid.y * 4u + lid.y, (wid.z % blocks) * 4u + lid.z);
    return *job_index < jobs && all(*local < vec3<u32>(side));
}
