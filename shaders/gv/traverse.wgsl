// `raycast_volume`: the GPU twin of src/reference/raycast.rs, line for line — kd-restart
// descent from the root (paper §5.1), LOD where a voxel covers ≤ lod_bias pixels, a 3-entry
// mip queue and quadrilinear blending (§5.2), constant nodes in closed form, opacity-
// corrected marching, early termination, gradient shading, and integer exit-face restarts.
// Camera-relative coordinates (src/reference/origin.rs): a node knows the ray origin in its
// own units, Δ + offset (Δ an exact small integer), and the point at t is that + dir·t·N^L,
// so no depth of the tree runs out of f32 bits. The restart target is kept as the path of
// child digits from the root (coordinates of deep nodes do not fit u32).
#define_import_path gv::traverse

#import gv::node::{node_child_tile, node_is_terminal, node_is_constant, node_brick_pointer, decode_constant, VOXEL_KIND_MATERIAL, BLUR_RIM, BLUR_ALL}
#import gv::addressing::child_index
#import gv::brick::{BrickPacking, atlas_uvw, slot_texel}
#import gv::bindings::{params, nodes, volumes, atlas, atlas_sampler, origins, GpuVolume, OriginLevel}
#import gv::shading::{shade, surface_rel, surface_terms, unresolved_faces, voxel_depth}
#import gv::transfer::segment
#ifdef GV_FEEDBACK
#import gv::marks::{MARK_BLOCK, mark_layout, mark_virtual}
#endif

// Float constants travel as bit patterns (bitcast is not a WGSL constant expression).
fn min_dir() -> f32 {
    return bitcast<f32>(#{MIN_DIR_BITS}u);
}
// The part of the mip fraction over which the shading gradient is blended (raycast.rs
// GRADIENT_BLEND).
fn gradient_blend() -> f32 {
    return bitcast<f32>(#{GRADIENT_BLEND_BITS}u);
}
const ON_PLANE_ULPS: f32 = #{ON_PLANE_ULPS}.0;
// Every loop is bounded by construction: drivers may assume forward progress (LLVM does)
// and miscompile loops whose termination they cannot prove.
const MAX_DESCENT: u32 = #{GV_MAX_DESCENT}u;
const MAX_BRICK_STEPS: u32 = #{GV_MAX_BRICK_STEPS}u;
const ORIGIN_LEVELS: u32 = #{GV_ORIGIN_LEVELS}u;
const DELTA_LIMIT: i32 = #{GV_DELTA_LIMIT};
const DESCENT_DELTA: i32 = #{GV_DESCENT_DELTA};
const F32_EPSILON: f32 = 1.1920929e-7;

struct LocalRay {
    // First entry of the origin's table in `origins` (ORIGIN_LEVELS entries).
    origin: u32,
    dir: vec3<f32>,
    t_start: f32,
    t_end: f32,
    t_near: f32,
    slope: f32,
}

struct Accum {
    colour: vec3<f32>,
    transmittance: f32,
}

struct RayStats {
    visited: u32,
    fetches: u32,
    samples: u32,
    cap_hits: u32,
    // Debug views: deepest level integrated and subdivision requests made.
    deepest: u32,
    requests: u32,
}

// A brick of the mip queue: the origin in its node's units (Δ + offset) and N^level, and
// its slot's first interior texel in the atlas (slot origin + APRON, gv::brick
// `slot_texel`), found once per node rather than once per fetch.
struct QueueEntry {
    slot: u32,
    level: u32,
    rel: vec3<f32>,
    scale: f32,
    valid: bool,
    texel: vec3<f32>,
}

#ifdef GV_FEEDBACK
// Streaming feedback (usage-stamp mode): the frame number is stored into the stamp of every
// node tile integrated, every brick of its mip queue, and every node a ray wants subdivided.
// CPU twin: the Visit fields `queue` and `request` (src/reference/raycast.rs), collected by
// src/cache/stream.rs::render_with_feedback.
// An entry stamped for the first time this frame also stamps its block and super-block of
// gv::marks, so the compaction visits only those. Stamps are loaded before they are stored:
// the coarse tiles every ray crosses are written once a frame, not once a ray.
@group(2) @binding(0) var<storage, read_write> tile_stamps: array<atomic<u32>>;
@group(2) @binding(1) var<storage, read_write> brick_stamps: array<atomic<u32>>;
@group(2) @binding(2) var<storage, read_write> request_stamps: array<atomic<u32>>;
@group(2) @binding(3) var<storage, read_write> marks: array<atomic<u32>>;

fn stamp_mark(w: u32) {
    if atomicLoad(&marks[w]) != params.frame {
        atomicStore(&marks[w], params.frame);
    }
}

fn stamp_marks(kind: u32, i: u32) {
    let l = mark_layout(vec3(arrayLength(&tile_stamps), arrayLength(&brick_stamps), arrayLength(&request_stamps)));
    let v = mark_virtual(l, kind, i);
    stamp_mark(v / MARK_BLOCK);
    stamp_mark(l.blocks + v / (MARK_BLOCK * MARK_BLOCK));
}

fn stamp_tile(i: u32) {
    if atomicLoad(&tile_stamps[i]) != params.frame {
        atomicStore(&tile_stamps[i], params.frame);
        stamp_marks(0u, i);
    }
}

fn stamp_request(i: u32) {
    if atomicLoad(&request_stamps[i]) != params.frame {
        atomicStore(&request_stamps[i], params.frame);
        stamp_marks(2u, i);
    }
}

fn stamp_brick(vol: GpuVolume, q: QueueEntry) {
    let i = vol.brick_offset + q.slot;
    if q.valid && atomicLoad(&brick_stamps[i]) != params.frame {
        atomicStore(&brick_stamps[i], params.frame);
        stamp_marks(1u, i);
    }
}
#endif

#ifdef GV_NODE_LISTS
// Streaming feedback (node-list mode, paper §6.1.1): each ray keeps a list of LIST_LEN
// entries, `global node + 1` with bit 31 = "subdivide", written to 3 Rgba32Uint targets by
// the fragment entry. The rays of a 2×2 package record different slices of the nodes they
// traverse (visit k is kept by the ray whose slice is k mod 4); the slice rotates with the
// frame, a temporal window of 4 frames. The uses go into a FIFO (a ring over the entries
// the requests leave) and the ray stops pushing after LIST_LEN·(window + 1) of them: in
// window 0 it keeps its first LIST_LEN, in window w the LIST_LEN before that bound, so a
// ray of more than 4·LIST_LEN visits reports its later nodes in later frames, and a
// shorter one still reports its last ones (the window shifts every 4 frames over
// LIST_WINDOWS). Requests fill the entries from the last one down, outranking uses.
// CPU twin: src/cache/stream.rs (`NodeList`).
const LIST_LEN: u32 = #{GV_LIST_LEN}u;
var<private> node_list: array<u32, LIST_LEN>;
var<private> list_slice: u32;
var<private> list_visits: u32;
// Uses pushed, the bound on them, and requests written.
var<private> list_uses: u32;
var<private> list_stop: u32;
var<private> list_requests: u32;

fn list_push_use(e: u32) {
    if list_uses < list_stop {
        let ring = LIST_LEN - list_requests;
        if ring > 0u {
            node_list[list_uses % ring] = e;
        }
        list_uses += 1u;
    }
}

fn list_push_request(e: u32) {
    if list_requests < LIST_LEN {
        node_list[LIST_LEN - 1u - list_requests] = e;
        list_requests += 1u;
    }
}

fn begin_node_list(slice: u32, window: u32) {
    list_visits = 0u;
    list_slice = slice;
    list_uses = 0u;
    list_stop = LIST_LEN * (window + 1u);
    list_requests = 0u;
    for (var i = 0u; i < LIST_LEN; i++) {
        node_list[i] = 0u;
    }
}
#endif

#ifdef GV_RECORD_VISITS
// Contract tests: every integrated node, per ray.
struct GpuVisit {
    index: u32,
    level: u32,
    coord: vec3<u32>,
    t_in: f32,
    t_out: f32,
}
@group(1) @binding(1) var<storage, read_write> visits: array<GpuVisit>;
@group(1) @binding(2) var<storage, read_write> visit_counts: array<u32>;
const MAX_VISITS: u32 = #{GV_MAX_VISITS}u;
#endif

fn safe_inverse(d: vec3<f32>) -> vec3<f32> {
    var r: vec3<f32>;
    for (var a = 0; a < 3; a++) {
        if d[a] < 0.0 {
            r[a] = 1.0 / min(d[a], -min_dir());
        } else {
            r[a] = 1.0 / max(d[a], min_dir());
        }
    }
    return r;
}

// Ray-box interval of the unit cube from the origin's root level: face b is
// (b − cell_0) − offset_0 away, exact near the faces.
fn box_interval(root: OriginLevel, dir: vec3<f32>) -> vec2<f32> {
    let inv = safe_inverse(dir);
    let t0 = (vec3<f32>(-root.step) - root.offset) * inv;
    let t1 = (vec3<f32>(vec3<i32>(1) - root.step) - root.offset) * inv;
    let lo = min(t0, t1);
    let hi = max(t0, t1);
    return vec2<f32>(max(max(lo.x, lo.y), lo.z), min(min(hi.x, hi.y), hi.z));
}

fn ulp(x: f32) -> f32 {
    return bitcast<f32>(bitcast<u32>(x) + 1u) - x;
}

fn mip_level(n: u32, m: u32, footprint: f32) -> f32 {
    return -log(f32(m) * footprint) / log(f32(n));
}

// The brick coordinate of the point at `t` in entry `e`, shifted by `du` (brick units).
fn sample_entry(vol: GpuVolume, e: QueueEntry, dir: vec3<f32>, t: f32, du: vec3<f32>) -> vec4<f32> {
    let u = e.rel + dir * (t * e.scale) + du;
    let size = vec3<f32>(textureDimensions(atlas));
    return textureSampleLevel(atlas, atlas_sampler, atlas_uvw(e.texel, vol.m, u, size), 0.0);
}

// raycast.rs `MipPick` with the value: `coarse` weighs 1 − w, `entry` (the finer) w; w = 1
// for a sample of one entry.
struct MipSample {
    v: vec4<f32>,
    entry: QueueEntry,
    coarse: QueueEntry,
    w: f32,
}

// Scale-free volumes: a level-L voxel's σ (and premultiplied colour) is per node size.
fn sample_scaled(vol: GpuVolume, e: QueueEntry, dir: vec3<f32>, t: f32) -> vec4<f32> {
    let v = sample_entry(vol, e, dir, t, vec3(0.0));
    if vol.scale_free != 0u {
        return v * e.scale;
    }
    return v;
}

// raycast.rs `sample_mip`; `fade` > 0: the level of an empty child of q0's node being
// marched (`fades_into_parent`): q0 weighted 1 − (λ − its level), nothing from λ ≥ fade on.
fn sample_mip(vol: GpuVolume, q0: QueueEntry, q1: QueueEntry, q2: QueueEntry, dir: vec3<f32>, t: f32, lambda: f32, mip: bool, fade: u32) -> MipSample {
    if fade > 0u && lambda >= f32(q0.level) {
        let keep = 1.0 - min(lambda - f32(q0.level), 1.0);
        return MipSample(sample_scaled(vol, q0, dir, t) * keep, q0, q0, 1.0);
    }
    if !mip || lambda >= f32(q0.level) {
        return MipSample(sample_scaled(vol, q0, dir, t), q0, q0, 1.0);
    }
    let coarse_level = u32(max(floor(lambda), 0.0));
    var fine = q0;
    var coarse = q0;
    var have_fine = false;
    var have_coarse = false;
    // Queue order is finest first; pick entries by level.
    if q0.valid && q0.level == coarse_level + 1u { fine = q0; have_fine = true; }
    if q1.valid && q1.level == coarse_level + 1u { fine = q1; have_fine = true; }
    if q2.valid && q2.level == coarse_level + 1u { fine = q2; have_fine = true; }
    if q0.valid && q0.level == coarse_level { coarse = q0; have_coarse = true; }
    if q1.valid && q1.level == coarse_level { coarse = q1; have_coarse = true; }
    if q2.valid && q2.level == coarse_level { coarse = q2; have_coarse = true; }
    if !(have_fine && have_coarse) {
        var last = q0;
        if q1.valid { last = q1; }
        if q2.valid { last = q2; }
        return MipSample(sample_scaled(vol, last, dir, t), last, last, 1.0);
    }
    let w = clamp(lambda - f32(coarse_level), 0.0, 1.0);
    let a = sample_scaled(vol, coarse, dir, t);
    let b = sample_scaled(vol, fine, dir, t);
    return MipSample(a + (b - a) * w, fine, coarse, w);
}

// Central differences at the point at `t`, ½ voxel, per unit of the brick's node (e.scale
// times smaller than per unit of local length; `shade` takes both).
fn entry_gradient(vol: GpuVolume, e: QueueEntry, dir: vec3<f32>, t: f32, ch: u32) -> vec3<f32> {
    let h = 0.5 / f32(vol.m);
    let gx = sample_entry(vol, e, dir, t, vec3(h, 0.0, 0.0))[ch] - sample_entry(vol, e, dir, t, vec3(-h, 0.0, 0.0))[ch];
    let gy = sample_entry(vol, e, dir, t, vec3(0.0, h, 0.0))[ch] - sample_entry(vol, e, dir, t, vec3(0.0, -h, 0.0))[ch];
    let gz = sample_entry(vol, e, dir, t, vec3(0.0, 0.0, h))[ch] - sample_entry(vol, e, dir, t, vec3(0.0, 0.0, -h))[ch];
    return vec3<f32>(gx, gy, gz) / (2.0 * h);
}

// raycast.rs `gradient`: the blended bricks' gradients with weight w / GRADIENT_BLEND (the
// finer one's alone above it), per unit of the finer brick's node (the coarser one's scaled
// by scale_c / scale_f, squared when scale-free), so the normal is continuous where the LOD
// crosses a level.
fn gradient(vol: GpuVolume, ms: MipSample, dir: vec3<f32>, t: f32, ch: u32) -> vec3<f32> {
    let fine = entry_gradient(vol, ms.entry, dir, t, ch);
    let w = min(ms.w / gradient_blend(), 1.0);
    if w >= 1.0 {
        return fine;
    }
    var k = ms.coarse.scale / ms.entry.scale;
    if vol.scale_free != 0u {
        k = k * k;
    }
    let coarse = entry_gradient(vol, ms.coarse, dir, t, ch) * k;
    return coarse + (fine - coarse) * w;
}

struct Shade {
    light: vec3<f32>,
    view: vec3<f32>,
    // A binary volume's unresolved faces for this ray (shading.wgsl `unresolved_faces`),
    // set per volume by raycast_volume; NO_FACES (1, 0, 0, 1) off.
    faces: vec4<f32>,
}

// raycast.rs `integrate_constant`: one colour over the segment, the unresolved faces' light
// included on a binary volume's coarse level (`rel` < 1).
fn integrate_constant(vol: GpuVolume, v: vec4<f32>, len: f32, rel: f32, sh: Shade, acc: ptr<function, Accum>) {
    if len <= 0.0 {
        return;
    }
    var c: vec3<f32>;
    var alpha: f32;
    if vol.kind == VOXEL_KIND_MATERIAL {
        let sigma = v.w;
        if sigma <= 0.0 {
            return;
        }
        alpha = 1.0 - exp(-sigma * len);
        c = shade(params.shading != 0u, v.xyz / sigma, vec3(0.0), 1.0, 0.0, rel, 0.0, sigma / vol.sigma_scale, sh.faces, vol.normal_from_local, sh.light, sh.view) * alpha;
    } else {
        let s = segment(vol.tf_offset, v.x, v.x, len);
        c = s.xyz;
        alpha = s.w;
    }
    (*acc).colour += (*acc).transmittance * c;
    (*acc).transmittance *= 1.0 - alpha;
}

// raycast.rs `fades_into_parent`: an empty node its parent's brick blurs into (constant
// BLUR_RIM or BLUR_ALL, src/structure/blur.rs) is marched where a quadrilinear sample still
// weighs that brick (q0 one level up, λ at the node's exit under its level).
fn fades_into_parent(vol: GpuVolume, blur: u32, q0: QueueEntry, level: u32, exit_footprint: f32) -> bool {
    return params.mip_filtering != 0u && vol.kind == VOXEL_KIND_MATERIAL && (blur == BLUR_RIM || blur == BLUR_ALL) && q0.valid
        && q0.level + 1u == level && mip_level(vol.n, vol.m, exit_footprint) < f32(level);
}

// raycast.rs `blur_spans`: all of [t, t1] for BLUR_ALL; for BLUR_RIM the parts outside
// [t_in, t_out], the ray in the child's box shrunk by half a parent voxel.
fn blur_spans(blur: u32, t: f32, t1: f32, t_in: f32, t_out: f32) -> array<vec2<f32>, 2> {
    if blur == BLUR_RIM && t_in < t_out {
        return array(vec2(t, min(max(t_in, t), t1)), vec2(max(min(t_out, t1), t), t1));
    }
    return array(vec2(t, t1), vec2(t1, t1));
}

// Ray-marches [t0, t1] in a brick node, or in an empty child fading into its parent's
// brick (`fade` its level; 0 otherwise); returns where it stopped.
fn march_brick(vol: GpuVolume, ray: LocalRay, q0: QueueEntry, q1: QueueEntry, q2: QueueEntry, fade: u32, voxel: f32, t0: f32, t1: f32, sh: Shade, acc: ptr<function, Accum>, stats: ptr<function, RayStats>) -> f32 {
    let mip = params.mip_filtering != 0u;
    let shading = params.shading != 0u;
    var t = t0;
    var s_front = 0.0;
    var have_front = false;
    for (var steps = 0u; steps < MAX_BRICK_STEPS && t < t1 && 1.0 - (*acc).transmittance < params.opacity_threshold; steps++) {
        let footprint = ray.slope * max(t, ray.t_near);
        let dt = min(params.step * max(footprint, voxel), t1 - t);
        let tm = t + 0.5 * dt;
        let t_sample = t + dt;
        var c: vec3<f32>;
        var alpha: f32;
        if vol.kind == VOXEL_KIND_MATERIAL {
            let ms = sample_mip(vol, q0, q1, q2, ray.dir, tm, mip_level(vol.n, vol.m, ray.slope * max(tm, ray.t_near)), mip, fade);
            (*stats).samples += 1u;
            let sigma = ms.v.w;
            if sigma <= 0.0 {
                t += dt;
                continue;
            }
            alpha = 1.0 - exp(-sigma * dt);
            let albedo = ms.v.xyz / sigma;
            var g = vec3(0.0);
            if shading {
                g = gradient(vol, ms, ray.dir, tm, 3u);
            }
            let terms = surface_terms(vol.finest_inv, ms.entry.scale, vol.n, vol.m, vol.scale_free != 0u, ms.w);
            let sigma_w = voxel_depth(sigma, vol.finest_inv, vol.m, terms.y);
            c = shade(shading, albedo, g, ms.entry.scale, terms.x, terms.y, sigma_w, sigma / vol.sigma_scale, sh.faces, vol.normal_from_local, sh.light, sh.view) * alpha;
        } else if params.preintegration == 0u {
            // Post-classification: the midpoint's value over the whole step.
            let mm = sample_mip(vol, q0, q1, q2, ray.dir, tm, mip_level(vol.n, vol.m, ray.slope * max(tm, ray.t_near)), mip, 0u);
            (*stats).samples += 1u;
            let seg = segment(vol.tf_offset, mm.v.x, mm.v.x, dt);
            var g = vec3(0.0);
            // Where the segment adds nothing its lit colour is multiplied by zero: no gradient.
            if shading && any(seg != vec4(0.0)) {
                g = gradient(vol, mm, ray.dir, tm, 0u);
            }
            c = seg.xyz * shade(shading, vec3(1.0), g, mm.entry.scale, 0.0, -1.0, 0.0, 0.0, sh.faces, vol.normal_from_local, sh.light, sh.view);
            alpha = seg.w;
        } else {
            if !have_front {
                s_front = sample_mip(vol, q0, q1, q2, ray.dir, t, mip_level(vol.n, vol.m, ray.slope * max(t, ray.t_near)), mip, 0u).v.x;
                (*stats).samples += 1u;
                have_front = true;
            }
            let mb = sample_mip(vol, q0, q1, q2, ray.dir, t_sample, mip_level(vol.n, vol.m, ray.slope * max(t_sample, ray.t_near)), mip, 0u);
            (*stats).samples += 1u;
            let seg = segment(vol.tf_offset, s_front, mb.v.x, dt);
            s_front = mb.v.x;
            var g = vec3(0.0);
            if shading && any(seg != vec4(0.0)) {
                g = gradient(vol, mb, ray.dir, tm, 0u);
            }
            c = seg.xyz * shade(shading, vec3(1.0), g, mb.entry.scale, 0.0, -1.0, 0.0, 0.0, sh.faces, vol.normal_from_local, sh.light, sh.view);
            alpha = seg.w;
        }
        (*acc).colour += (*acc).transmittance * c;
        (*acc).transmittance *= 1.0 - alpha;
        t += dt;
    }
    return min(t, t1);
}

fn empty_entry() -> QueueEntry {
    return QueueEntry(0u, 0u, vec3(0.0), 0.0, false, vec3(0.0));
}

// The child digits of the current node, one child index per level (path[l] = digits of level
// l + 1); after an exit they become the neighbour's, which the next descent follows.
var<private> path: array<u32, MAX_DESCENT>;

fn digits_of(n: u32, c: u32) -> vec3<u32> {
    return vec3<u32>(c % n, (c / n) % n, c / (n * n));
}

// Steps the path of a level-`level` node to its neighbour along axis `a` (towards −a when
// `down`), carrying through the levels above; false when the neighbour is outside the volume.
fn step_path(n: u32, level: u32, a: i32, down: bool) -> bool {
    var l = level;
    for (var i = 0u; i < MAX_DESCENT && l > 0u; i++) {
        var o = digits_of(n, path[l - 1u]);
        if down {
            if o[a] > 0u {
                o[a] -= 1u;
                path[l - 1u] = child_index(n, o);
                return true;
            }
            o[a] = n - 1u;
        } else {
            if o[a] + 1u < n {
                o[a] += 1u;
                path[l - 1u] = child_index(n, o);
                return true;
            }
            o[a] = 0u;
        }
        path[l - 1u] = child_index(n, o);
        l -= 1u;
    }
    return false;
}

// The next level's Δ of a child with digit `o`, clamped to ±DELTA_LIMIT (src/reference/origin.rs
// `child_delta`; the products stay below 2^31: |Δ| ≤ 2^24, N ≤ 64).
fn child_delta(delta: vec3<i32>, n: u32, step: vec3<i32>, o: vec3<u32>) -> vec3<i32> {
    return clamp(delta * i32(n) + step - vec3<i32>(o), vec3<i32>(-DELTA_LIMIT), vec3<i32>(DELTA_LIMIT));
}

// Integrates volume `vi` along `ray` into `acc`; returns the parameter where it stopped.
fn raycast_volume(vi: u32, ray: LocalRay, sh_ray: Shade, ray_id: u32, acc: ptr<function, Accum>, stats: ptr<function, RayStats>) -> f32 {
    let vol = volumes[vi];
    var sh = sh_ray;
    if params.shading != 0u {
        sh.faces = unresolved_faces(vol.normal_from_local, sh.light, sh.view, vol.lit_depth);
    }
    let n = vol.n;
    let nf = f32(n);
    let m = f32(vol.m);
    let inv = safe_inverse(ray.dir);
    let neg = vec3<bool>(ray.dir.x < 0.0, ray.dir.y < 0.0, ray.dir.z < 0.0);
    var t = ray.t_start;
    // The next descent follows `path` down to target_level (the neighbour of the last exit).
    var target_level = 0u;
    var iterations = 0u;
    var requested = false; // node lists: at most one subdivision request per ray
    var requested_stat = false;
    while t < ray.t_end && 1.0 - (*acc).transmittance < params.opacity_threshold {
        if iterations == params.max_iterations {
            (*stats).cap_hits += 1u;
            return t;
        }
        iterations += 1u;
        let footprint = ray.slope * max(t, ray.t_near);

        // 1. kd-restart descent from the root, the origin in each node's units: Δ + offset.
        var level = 0u;
        var coord = vec3<u32>(0u); // low 32 bits, for the contract's visit records only
        var index = 0u;
        var node = nodes[vol.node_offset];
        var size = 1.0;
        var scale = 1.0; // N^level
        var ol = origins[ray.origin];
        var delta = ol.step;
        var rel = vec3<f32>(delta) + ol.offset;
        var q0 = empty_entry();
        var q1 = empty_entry();
        var q2 = empty_entry();
        var request = false;
        (*stats).fetches += 1u;
        for (var depth = 0u; depth < MAX_DESCENT; depth++) {
            let bp = node_brick_pointer(node);
            if !node_is_constant(node) && bp != 0u {
                q2 = q1;
                q1 = q0;
                q0 = QueueEntry(bp - 1u, level, rel, scale, true, slot_texel(vol.packing, bp - 1u));
            }
            let far = any(abs(delta) > vec3<i32>(DESCENT_DELTA));
            // A node at the deepest level is a leaf whatever its pointer says (a corrupt pool,
            // F8): keys and digits stay within the u64 coordinates of the tree's levels.
            let deepest = level >= vol.max_level;
            if node_is_constant(node) || node_is_terminal(node) || size / m <= footprint || far || level + 1u >= ORIGIN_LEVELS || deepest {
                break;
            }
            if node_child_tile(node) == 0u {
                request = true; // finer data wanted but not resident
                break;
            }
            var o: vec3<u32>;
            if level < target_level {
                o = digits_of(n, path[level]);
            } else {
                let ts = t * scale;
                // The point in child units from the child level's origin entry: the integer
                // part N·Δ + step' exact, the fraction y = offset' + d·t·N^(L+1).
                let below = origins[ray.origin + level + 1u];
                for (var a = 0; a < 3; a++) {
                    let whole = delta[a] * i32(n) + below.step[a];
                    let travel = ray.dir[a] * (ts * nf);
                    let y = below.offset[a] + travel;
                    let r = round(y);
                    var c = floor(y);
                    if abs(y - r) <= ON_PLANE_ULPS * F32_EPSILON * (abs(below.offset[a]) + abs(travel)) {
                        if neg[a] { c = r - 1.0; } else { c = r; }
                    }
                    o[a] = u32(clamp(f32(whole) + c, 0.0, nf - 1.0));
                }
                path[level] = child_index(n, o);
            }
            coord = coord * n + o;
            level += 1u;
            index = node_child_tile(node) * n * n * n + child_index(n, o);
            node = nodes[vol.node_offset + index];
            size /= nf;
            scale *= nf;
            ol = origins[ray.origin + level];
            delta = child_delta(delta, n, ol.step, o);
            rel = vec3<f32>(delta) + ol.offset;
            (*stats).fetches += 1u;
        }

        // Exit face, (b − Δ) − offset node units from the origin; every axis tied with the
        // nearest steps at once.
        let far_face = select(vec3<i32>(1), vec3<i32>(0), neg);
        let t_axis = (vec3<f32>(far_face - delta) - ol.offset) / scale * inv;
        let t_exit = min(min(t_axis.x, t_axis.y), t_axis.z);
        let tie = 4.0 * ulp(max(abs(t_exit), size));
        var leaves = false;
        var tied = vec3<bool>(false);
        for (var a = 0; a < 3; a++) {
            tied[a] = t_axis[a] - t_exit <= tie;
        }
        let t1 = max(min(t_exit, ray.t_end), t);
        (*stats).visited += 1u;
        (*stats).deepest = max((*stats).deepest, level);
        if request && !requested_stat {
            (*stats).requests += 1u;
            requested_stat = true;
        }
#ifdef GV_RECORD_VISITS
        let k = visit_counts[ray_id];
        if k < MAX_VISITS {
            visits[ray_id * MAX_VISITS + k] = GpuVisit(index, level, coord, t, t1);
        }
        visit_counts[ray_id] = k + 1u;
#endif
#ifdef GV_FEEDBACK
        stamp_tile(vol.tile_offset + index / (n * n * n));
        stamp_brick(vol, q0);
        stamp_brick(vol, q1);
        stamp_brick(vol, q2);
        // Every node on the ray's way that wants finer data is flagged, not only the first:
        // a path through k such nodes would otherwise take k feedback round trips.
        if request {
            stamp_request(vol.node_offset + index);
        }
#ifdef GV_EXACT
        // Exact mode (paper §5.3): stop before a node whose finer data is missing; the
        // fragment stores the ray and resumes it here once the data is resident.
        if request {
            return t;
        }
#endif
#endif
#ifdef GV_NODE_LISTS
        if request && !requested {
            list_push_request((vol.node_offset + index + 1u) | 0x80000000u);
            requested = true;
        }
        if list_visits % 4u == list_slice {
            list_push_use(vol.node_offset + index + 1u);
        }
        list_visits += 1u;
#endif

        // 2. Integrate [t, t1] in this node.
        if node_is_constant(node) {
            var v = decode_constant(node.y, vol.kind, vol.sigma_scale);
            if vol.scale_free != 0u {
                v *= scale;
            }
            if fades_into_parent(vol, node.y, q0, level, ray.slope * max(t1, ray.t_near)) {
                // Steps of the parent's voxel, where its blur reaches (raycast.rs `blur_spans`).
                let h = 0.5 * f32(n) / m;
                let near_face = select(vec3<i32>(0), vec3<i32>(1), neg);
                let t_in_axis = (vec3<f32>(near_face - delta) + select(vec3(h), vec3(-h), neg) - ol.offset) / scale * inv;
                let t_out_axis = (vec3<f32>(far_face - delta) + select(vec3(-h), vec3(h), neg) - ol.offset) / scale * inv;
                var spans = blur_spans(node.y, t, t1, max(max(t_in_axis.x, t_in_axis.y), t_in_axis.z), min(min(t_out_axis.x, t_out_axis.y), t_out_axis.z));
                for (var k = 0; k < 2; k++) {
                    if spans[k].x < spans[k].y {
                        let stop = march_brick(vol, ray, q0, q1, q2, level, size * f32(n) / m, spans[k].x, spans[k].y, sh, acc, stats);
                        if stop < spans[k].y {
                            return stop;
                        }
                    }
                }
            } else {
                integrate_constant(vol, v, t1 - t, surface_rel(vol.finest_inv, scale), sh, acc);
            }
        } else if q0.valid {
            let stop = march_brick(vol, ray, q0, q1, q2, 0u, size / m, t, t1, sh, acc, stats);
            if stop < t1 {
                return stop;
            }
        }
        // The neighbour through the exit face (the path of the next descent).
        for (var a = 0; a < 3; a++) {
            if tied[a] && !step_path(n, level, a, neg[a]) {
                leaves = true;
            }
        }
        if leaves {
            return t1;
        }
        target_level = level;
        t = t1;
    }
    return t;
}
