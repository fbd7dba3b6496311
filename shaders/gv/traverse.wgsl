// `raycast_volume`: the GPU twin of src/reference/raycast.rs, line for line — kd-restart
// descent from the root (paper §5.1), LOD where a voxel covers ≤ lod_bias pixels, a 3-entry
// mip queue and quadrilinear blending (§5.2), constant nodes in closed form, opacity-
// corrected marching, early termination, gradient shading, and integer exit-face restarts.
#define_import_path gv::traverse

#import gv::node::{node_child_tile, node_is_terminal, node_is_constant, node_brick_pointer, decode_constant, VOXEL_KIND_MATERIAL}
#import gv::addressing::{child_index, pow_u32}
#import gv::brick::{BrickPacking, atlas_uvw}
#import gv::bindings::{params, nodes, volumes, atlas, atlas_sampler, GpuVolume}
#import gv::shading::shade
#import gv::transfer::segment

// Float constants travel as bit patterns (bitcast is not a WGSL constant expression).
fn min_dir() -> f32 {
    return bitcast<f32>(#{MIN_DIR_BITS}u);
}
fn precision_floor() -> f32 {
    return bitcast<f32>(#{PRECISION_FLOOR_BITS}u);
}
const ON_PLANE_ULPS: f32 = #{ON_PLANE_ULPS}.0;
// Every loop is bounded by construction: drivers may assume forward progress (LLVM does)
// and miscompile loops whose termination they cannot prove.
const MAX_DESCENT: u32 = #{GV_MAX_DESCENT}u;
const MAX_BRICK_STEPS: u32 = #{GV_MAX_BRICK_STEPS}u;
const F32_EPSILON: f32 = 1.1920929e-7;

struct LocalRay {
    origin: vec3<f32>,
    dir: vec3<f32>,
    t_start: f32,
    t_end: f32,
    t_near: f32,
    slope: f32,
    min_cell: f32,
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

struct QueueEntry {
    slot: u32,
    level: u32,
    min: vec3<f32>,
    size: f32,
    valid: bool,
}

#ifdef GV_FEEDBACK
// Streaming feedback (usage-stamp mode): the frame number is stored into the stamp of every
// node tile integrated, every brick of its mip queue, and the node a ray wants subdivided.
// CPU twin: the Visit fields `queue` and `request` (src/reference/raycast.rs), collected by
// src/cache/stream.rs::render_with_feedback.
@group(2) @binding(0) var<storage, read_write> tile_stamps: array<atomic<u32>>;
@group(2) @binding(1) var<storage, read_write> brick_stamps: array<atomic<u32>>;
@group(2) @binding(2) var<storage, read_write> request_stamps: array<atomic<u32>>;

fn stamp_brick(vol: GpuVolume, q: QueueEntry) {
    if q.valid {
        atomicStore(&brick_stamps[vol.brick_offset + q.slot], params.frame);
    }
}
#endif

#ifdef GV_NODE_LISTS
// Streaming feedback (node-list mode, paper §6.1.1): each ray keeps a list of LIST_LEN
// entries, `global node + 1` with bit 31 = "subdivide", written to 3 Rgba32Uint targets by
// the fragment entry. The rays of a 2×2 package record different slices of the nodes they
// traverse (visit k is kept by the ray whose slice is k mod 4); the slice rotates with the
// frame, a temporal window of 4 frames. CPU twin: src/cache/stream.rs (NodeLists).
const LIST_LEN: u32 = #{GV_LIST_LEN}u;
var<private> node_list: array<u32, LIST_LEN>;
var<private> node_list_len: u32;
var<private> list_slice: u32;
var<private> list_visits: u32;

fn list_push(e: u32) {
    if node_list_len < LIST_LEN {
        node_list[node_list_len] = e;
        node_list_len += 1u;
    } else if (e & 0x80000000u) != 0u {
        node_list[LIST_LEN - 1u] = e; // a request outranks a use
    }
}

fn begin_node_list(slice: u32) {
    node_list_len = 0u;
    list_visits = 0u;
    list_slice = slice;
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

fn unit_box_interval(origin: vec3<f32>, dir: vec3<f32>) -> vec2<f32> {
    let inv = safe_inverse(dir);
    let t0 = (vec3(0.0) - origin) * inv;
    let t1 = (vec3(1.0) - origin) * inv;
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

fn sample_entry(vol: GpuVolume, e: QueueEntry, p: vec3<f32>) -> vec4<f32> {
    let u = (p - e.min) / e.size;
    let size = vec3<f32>(textureDimensions(atlas));
    return textureSampleLevel(atlas, atlas_sampler, atlas_uvw(vol.packing, vol.m, e.slot, u, size), 0.0);
}

struct MipSample {
    v: vec4<f32>,
    entry: QueueEntry,
}

fn sample_mip(vol: GpuVolume, q0: QueueEntry, q1: QueueEntry, q2: QueueEntry, p: vec3<f32>, lambda: f32, mip: bool) -> MipSample {
    if !mip || lambda >= f32(q0.level) {
        return MipSample(sample_entry(vol, q0, p), q0);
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
        return MipSample(sample_entry(vol, last, p), last);
    }
    let w = clamp(lambda - f32(coarse_level), 0.0, 1.0);
    let a = sample_entry(vol, coarse, p);
    let b = sample_entry(vol, fine, p);
    return MipSample(a + (b - a) * w, fine);
}

fn gradient(vol: GpuVolume, e: QueueEntry, p: vec3<f32>, ch: u32) -> vec3<f32> {
    let h = 0.5 * e.size / f32(vol.m);
    let gx = sample_entry(vol, e, p + vec3(h, 0.0, 0.0))[ch] - sample_entry(vol, e, p - vec3(h, 0.0, 0.0))[ch];
    let gy = sample_entry(vol, e, p + vec3(0.0, h, 0.0))[ch] - sample_entry(vol, e, p - vec3(0.0, h, 0.0))[ch];
    let gz = sample_entry(vol, e, p + vec3(0.0, 0.0, h))[ch] - sample_entry(vol, e, p - vec3(0.0, 0.0, h))[ch];
    return vec3<f32>(gx, gy, gz) / (2.0 * h);
}

struct Shade {
    light: vec3<f32>,
    view: vec3<f32>,
}

fn integrate_constant(vol: GpuVolume, v: vec4<f32>, len: f32, acc: ptr<function, Accum>) {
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
        c = v.xyz / sigma * alpha;
    } else {
        let s = segment(vol.tf_offset, v.x, v.x, len);
        c = s.xyz;
        alpha = s.w;
    }
    (*acc).colour += (*acc).transmittance * c;
    (*acc).transmittance *= 1.0 - alpha;
}

// Ray-marches [t0, t1] in a brick node; returns where it stopped.
fn march_brick(vol: GpuVolume, ray: LocalRay, q0: QueueEntry, q1: QueueEntry, q2: QueueEntry, voxel: f32, t0: f32, t1: f32, sh: Shade, acc: ptr<function, Accum>, stats: ptr<function, RayStats>) -> f32 {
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
            let p = ray.origin + ray.dir * tm;
            let ms = sample_mip(vol, q0, q1, q2, p, mip_level(vol.n, vol.m, ray.slope * max(tm, ray.t_near)), mip);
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
                g = gradient(vol, ms.entry, p, 3u);
            }
            c = shade(shading, albedo, g, vol.normal_from_local, sh.light, sh.view) * alpha;
        } else if params.preintegration == 0u {
            // Post-classification: the midpoint's value over the whole step.
            let p = ray.origin + ray.dir * tm;
            let mm = sample_mip(vol, q0, q1, q2, p, mip_level(vol.n, vol.m, ray.slope * max(tm, ray.t_near)), mip);
            (*stats).samples += 1u;
            let seg = segment(vol.tf_offset, mm.v.x, mm.v.x, dt);
            var g = vec3(0.0);
            if shading {
                g = gradient(vol, mm.entry, p, 0u);
            }
            c = seg.xyz * shade(shading, vec3(1.0), g, vol.normal_from_local, sh.light, sh.view);
            alpha = seg.w;
        } else {
            if !have_front {
                let pf = ray.origin + ray.dir * t;
                s_front = sample_mip(vol, q0, q1, q2, pf, mip_level(vol.n, vol.m, ray.slope * max(t, ray.t_near)), mip).v.x;
                (*stats).samples += 1u;
                have_front = true;
            }
            let pb = ray.origin + ray.dir * t_sample;
            let mb = sample_mip(vol, q0, q1, q2, pb, mip_level(vol.n, vol.m, ray.slope * max(t_sample, ray.t_near)), mip);
            (*stats).samples += 1u;
            let seg = segment(vol.tf_offset, s_front, mb.v.x, dt);
            s_front = mb.v.x;
            let p = ray.origin + ray.dir * tm;
            var g = vec3(0.0);
            if shading {
                g = gradient(vol, mb.entry, p, 0u);
            }
            c = seg.xyz * shade(shading, vec3(1.0), g, vol.normal_from_local, sh.light, sh.view);
            alpha = seg.w;
        }
        (*acc).colour += (*acc).transmittance * c;
        (*acc).transmittance *= 1.0 - alpha;
        t += dt;
    }
    return min(t, t1);
}

fn empty_entry() -> QueueEntry {
    return QueueEntry(0u, 0u, vec3(0.0), 0.0, false);
}

// Integrates volume `vi` along `ray` into `acc`; returns the parameter where it stopped.
fn raycast_volume(vi: u32, ray: LocalRay, sh: Shade, ray_id: u32, acc: ptr<function, Accum>, stats: ptr<function, RayStats>) -> f32 {
    let vol = volumes[vi];
    let n = vol.n;
    let nf = f32(n);
    let m = f32(vol.m);
    let inv = safe_inverse(ray.dir);
    let neg = vec3<bool>(ray.dir.x < 0.0, ray.dir.y < 0.0, ray.dir.z < 0.0);
    var t = ray.t_start;
    var has_target = false;
    var target_level = 0u;
    var target_coord = vec3<u32>(0u);
    var iterations = 0u;
    var requested = false; // at most one subdivision request per ray
    var requested_stat = false;
    while t < ray.t_end && 1.0 - (*acc).transmittance < params.opacity_threshold {
        if iterations == params.max_iterations {
            (*stats).cap_hits += 1u;
            return t;
        }
        iterations += 1u;
        let p = clamp(ray.origin + ray.dir * t, vec3(0.0), vec3(1.0));
        let footprint = ray.slope * max(t, ray.t_near);

        // 1. kd-restart descent from the root.
        var level = 0u;
        var coord = vec3<u32>(0u);
        var index = 0u;
        var node = nodes[vol.node_offset];
        var size = 1.0;
        var minc = vec3(0.0);
        var q0 = empty_entry();
        var q1 = empty_entry();
        var q2 = empty_entry();
        var request = false;
        (*stats).fetches += 1u;
        // Digit divisor of the target cell for the next level: N^(target_level - level - 1).
        var divisor = 1u;
        if has_target && target_level > 0u {
            divisor = pow_u32(n, target_level - 1u);
        }
        for (var depth = 0u; depth < MAX_DESCENT; depth++) {
            let bp = node_brick_pointer(node);
            if !node_is_constant(node) && bp != 0u {
                q2 = q1;
                q1 = q0;
                q0 = QueueEntry(bp - 1u, level, minc, size, true);
            }
            if node_is_constant(node) || node_is_terminal(node) || size / m <= footprint || size / nf < ray.min_cell {
                break;
            }
            if node_child_tile(node) == 0u {
                request = true; // finer data wanted but not resident
                break;
            }
            var o: vec3<u32>;
            for (var a = 0; a < 3; a++) {
                if has_target && level < target_level {
                    o[a] = (target_coord[a] / divisor) % n;
                } else {
                    let x = (p[a] - minc[a]) / size * nf;
                    let r = round(x);
                    var c = floor(x);
                    if abs(x - r) <= ON_PLANE_ULPS * F32_EPSILON * nf {
                        if neg[a] { c = r - 1.0; } else { c = r; }
                    }
                    o[a] = u32(clamp(c, 0.0, nf - 1.0));
                }
            }
            if has_target && level < target_level && divisor > 1u {
                divisor /= n;
            }
            coord = coord * n + o;
            level += 1u;
            index = node_child_tile(node) * n * n * n + child_index(n, o);
            node = nodes[vol.node_offset + index];
            size /= nf;
            minc = vec3<f32>(coord) * size;
            (*stats).fetches += 1u;
        }

        // Exit face; every axis tied with the nearest steps at once.
        let far = select(minc + vec3(size), minc, neg);
        let t_axis = (far - ray.origin) * inv;
        let t_exit = min(min(t_axis.x, t_axis.y), t_axis.z);
        let tie = 4.0 * ulp(max(abs(t_exit), size));
        var next = coord;
        var leaves = false;
        let cells = pow_u32(n, level);
        for (var a = 0; a < 3; a++) {
            if t_axis[a] - t_exit <= tie {
                if neg[a] {
                    if coord[a] == 0u { leaves = true; } else { next[a] -= 1u; }
                } else if coord[a] + 1u >= cells {
                    leaves = true;
                } else {
                    next[a] += 1u;
                }
            }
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
        atomicStore(&tile_stamps[vol.tile_offset + index / (n * n * n)], params.frame);
        stamp_brick(vol, q0);
        stamp_brick(vol, q1);
        stamp_brick(vol, q2);
        if request && !requested {
            atomicStore(&request_stamps[vol.node_offset + index], params.frame);
            requested = true;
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
            list_push((vol.node_offset + index + 1u) | 0x80000000u);
            requested = true;
        }
        if list_visits % 4u == list_slice {
            list_push(vol.node_offset + index + 1u);
        }
        list_visits += 1u;
#endif

        // 2. Integrate [t, t1] in this node.
        if node_is_constant(node) {
            let v = decode_constant(node.y, vol.kind, vol.sigma_scale);
            integrate_constant(vol, v, t1 - t, acc);
        } else if q0.valid {
            let stop = march_brick(vol, ray, q0, q1, q2, size / m, t, t1, sh, acc, stats);
            if stop < t1 {
                return stop;
            }
        }
        if leaves {
            return t1;
        }
        has_target = true;
        target_level = level;
        target_coord = next;
        t = t1;
    }
    return t;
}
