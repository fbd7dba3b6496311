// Mirrors PreIntegratedTable::segment (src/reference/transfer.rs): exact per-knot pieces,
// colour by parts with a 5-point Gauss–Legendre rule for Q, early exit at T < 1e-12.
// Texel layout at `base` in tf_table: [R, N, 0, 0], R bins [j, 0, 0, 0], then per knot
// [s, σ, Σ, 0] and [r, g, b, 0].
#define_import_path gv::transfer

#import gv::bindings::tf_table

const SUB_DEPTH: f32 = 1.0;
const T_CUTOFF: f32 = 1e-12;
const MAX_SUB: u32 = 64u;

struct SegAccum {
    t: f32,
    tau: f32,
    rgb: vec3<f32>,
}

fn knot_s(base: u32, r: u32, k: u32) -> f32 {
    return tf_table[base + 1u + r + 2u * k].x;
}
fn knot_sigma(base: u32, r: u32, k: u32) -> f32 {
    return tf_table[base + 1u + r + 2u * k].y;
}
fn knot_rgb(base: u32, r: u32, k: u32) -> vec3<f32> {
    return tf_table[base + 2u + r + 2u * k].xyz;
}

fn interval(base: u32, s: f32) -> u32 {
    let header = tf_table[base];
    let r = u32(header.x);
    let last = u32(header.y) - 2u;
    let bin = min(u32(s * f32(r)), r - 1u);
    var j = u32(tf_table[base + 1u + bin].x);
    while j < last && knot_s(base, r, j + 1u) <= s {
        j += 1u;
    }
    while j > 0u && knot_s(base, r, j) > s {
        j -= 1u;
    }
    return j;
}

// (rgb, sigma) at s inside knot interval j.
fn eval_in(base: u32, j: u32, s: f32) -> vec4<f32> {
    let r = u32(tf_table[base].x);
    let s0 = knot_s(base, r, j);
    let s1 = knot_s(base, r, j + 1u);
    let f = clamp((s - s0) / (s1 - s0), 0.0, 1.0);
    let c = mix(knot_rgb(base, r, j), knot_rgb(base, r, j + 1u), f);
    let sigma = mix(knot_sigma(base, r, j), knot_sigma(base, r, j + 1u), f);
    return vec4<f32>(c, sigma);
}

fn gl_x(i: u32) -> f32 {
    switch i {
        case 0u: { return 0.5 - 0.5 * 0.906179845938664; }
        case 1u: { return 0.5 - 0.5 * 0.5384693101056831; }
        case 2u: { return 0.5; }
        case 3u: { return 0.5 + 0.5 * 0.5384693101056831; }
        default: { return 0.5 + 0.5 * 0.906179845938664; }
    }
}
fn gl_w(i: u32) -> f32 {
    switch i {
        case 0u, 4u: { return 0.5 * 0.2369268850561891; }
        case 1u, 3u: { return 0.5 * 0.4786286704993665; }
        default: { return 0.5 * 0.5688888888888889; }
    }
}

// One piece with optical-depth rates a = L·σ(0), b = L·σ(1); false once T < cutoff.
fn piece(acc: ptr<function, SegAccum>, a: f32, b: f32, c0: vec3<f32>, c1: vec3<f32>) -> bool {
    if a == 0.0 && b == 0.0 {
        return true;
    }
    let k = b - a;
    var u0 = 0.0;
    for (var step = 0u; step < MAX_SUB; step++) {
        let r0 = a + k * u0;
        let remaining = (1.0 - u0) * 0.5 * (r0 + b);
        var u1 = 1.0;
        if !(remaining <= SUB_DEPTH || step + 1u == MAX_SUB) {
            let disc = max(r0 * r0 + 2.0 * k * SUB_DEPTH, 0.0);
            let delta = 2.0 * SUB_DEPTH / (r0 + sqrt(disc));
            let v = u0 + delta;
            if v > u0 && v < 1.0 {
                u1 = v;
            }
        }
        let w = u1 - u0;
        let sa = w * r0;
        let sb = w * (a + k * u1);
        let tau = 0.5 * (sa + sb);
        if tau > 0.0 {
            let p = 1.0 - exp(-tau);
            var q = 0.0;
            for (var i = 0u; i < 5u; i++) {
                let x = gl_x(i);
                q += gl_w(i) * (1.0 - exp(-(sa * x + 0.5 * (sb - sa) * x * x)));
            }
            let pq = max(p - q, 0.0);
            let ca = mix(c0, c1, u0);
            let cb = mix(c0, c1, u1);
            (*acc).rgb += (*acc).t * (ca * q + cb * pq);
            (*acc).t *= exp(-tau);
            (*acc).tau += tau;
            if (*acc).t < T_CUTOFF {
                return false;
            }
        }
        if u1 >= 1.0 {
            break;
        }
        u0 = u1;
    }
    return true;
}

// Premultiplied colour (xyz) and opacity (w) of the linear segment s_f → s_b of length d.
fn segment(base: u32, s_f_in: f32, s_b_in: f32, d: f32) -> vec4<f32> {
    if !(d > 0.0) {
        return vec4(0.0);
    }
    let sf = clamp(s_f_in, 0.0, 1.0);
    let sb = clamp(s_b_in, 0.0, 1.0);
    if sf == sb {
        let cs = eval_in(base, interval(base, sf), sf);
        let alpha = 1.0 - exp(-cs.w * d);
        return vec4<f32>(cs.xyz * alpha, alpha);
    }
    let r = u32(tf_table[base].x);
    let knots = u32(tf_table[base].y);
    let ds = sb - sf;
    var acc = SegAccum(1.0, 0.0, vec3(0.0));
    var j = interval(base, sf);
    var s0 = sf;
    var t0 = 0.0;
    // j moves monotonically through at most `knots` intervals (bounded for the driver).
    for (var it = 0u; it <= knots; it++) {
        var s1 = sb;
        var done = true;
        if ds > 0.0 {
            let edge = knot_s(base, r, j + 1u);
            if !(edge >= sb || j + 2u == knots) {
                s1 = edge;
                done = false;
            }
        } else {
            let edge = knot_s(base, r, j);
            if !(edge <= sb || j == 0u) {
                s1 = edge;
                done = false;
            }
        }
        var t1 = 1.0;
        if !done {
            t1 = (s1 - sf) / ds;
        }
        let length = d * (t1 - t0);
        if length > 0.0 {
            let e0 = eval_in(base, j, s0);
            let e1 = eval_in(base, j, s1);
            if !piece(&acc, length * e0.w, length * e1.w, e0.xyz, e1.xyz) {
                break;
            }
        }
        if done {
            break;
        }
        s0 = s1;
        t0 = t1;
        if ds > 0.0 {
            j += 1u;
        } else {
            j -= 1u;
        }
    }
    let alpha = 1.0 - exp(-acc.tau);
    return vec4<f32>(acc.rgb, alpha);
}
