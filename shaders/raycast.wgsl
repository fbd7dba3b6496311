// The single-pass ray-cast (paper §5.1–5.2) as a fullscreen pass in Bevy's Core3d schedule,
// after the opaque meshes: per pixel, every volume's box is entered in order, rays start
// at the near plane or the box and stop at the opaque depth, and the premultiplied result
// is blended over the view target (One, OneMinusSrcAlpha). CPU twin:
// src/reference/render.rs::trace_pixel (plus the depth clip, which the CPU scene lacks).

#import gv::traverse::{raycast_volume, LocalRay, Accum, RayStats, Shade}
#import gv::shading::NO_FACES
#ifdef GV_NODE_LISTS
#import gv::traverse::{begin_node_list, node_list}
#endif
#import gv::bindings::params
#import gv::view::{GpuViewParams, pixel_ray, volume_ray, unproject_relative}

@group(1) @binding(0) var<uniform> view: GpuViewParams;
@group(1) @binding(1) var depth_texture: texture_depth_2d;

const MAX_VOLUMES: u32 = #{GV_MAX_VIEW_VOLUMES}u;

#ifdef GV_EXACT
// A stopped ray of the exact mode: what it accumulated, where to resume (volume hit and
// parameter), and its state (0 = not started, 1 = stopped on missing data, 2 = done).
// CPU twin: the per-pixel state of src/cache/stream.rs::render_exact.
struct ExactRay {
    colour: vec3<f32>,
    transmittance: f32,
    t: f32,
    hit: u32,
    state: u32,
    pad_a: u32,
}
@group(2) @binding(4) var<storage, read_write> exact_rays: array<ExactRay>;
#endif

@vertex
fn vertex(@builtin(vertex_index) i: u32) -> @builtin(position) vec4<f32> {
    let uv = vec2<f32>(f32((i << 1u) & 2u), f32(i & 2u));
    return vec4<f32>(uv * 2.0 - 1.0, 0.0, 1.0);
}

#ifdef GV_NODE_LISTS
struct FragOut {
    @location(0) colour: vec4<f32>,
    @location(1) list_a: vec4<u32>,
    @location(2) list_b: vec4<u32>,
    @location(3) list_c: vec4<u32>,
}

@fragment
fn fragment(@builtin(position) frag: vec4<f32>) -> FragOut {
    let px = vec2<u32>(frag.xy);
    begin_node_list(((px.x & 1u) + 2u * (px.y & 1u) + params.frame) % 4u, (params.frame / 4u) % #{GV_LIST_WINDOWS}u);
#else
@fragment
fn fragment(@builtin(position) frag: vec4<f32>) -> @location(0) vec4<f32> {
#endif
    let pr = pixel_ray(view, frag.xy);
    // Opaque meshes already drawn: stop at their depth (0 = nothing, the far plane).
    let depth = textureLoad(depth_texture, vec2<i32>(frag.xy), 0);
    var t_mesh = 3.0e38;
    if depth > 0.0 {
        t_mesh = dot(unproject_relative(view, pr.ndc, depth), pr.dir);
    }

    // Volume hits sorted by world entry (insertion sort).
    var order: array<u32, MAX_VOLUMES>;
    var entry: array<f32, MAX_VOLUMES>;
    var rays: array<LocalRay, MAX_VOLUMES>;
    var count = 0u;
    for (var vi = 0u; vi < min(params.volume_count, MAX_VOLUMES); vi++) {
        let vr = volume_ray(view, vi, pr, t_mesh);
        if vr.hit {
            var j = count;
            while j > 0u && entry[j - 1u] > vr.entry {
                order[j] = order[j - 1u];
                entry[j] = entry[j - 1u];
                rays[j] = rays[j - 1u];
                j -= 1u;
            }
            order[j] = vi;
            entry[j] = vr.entry;
            rays[j] = vr.ray;
            count += 1u;
        }
    }
    if count == 0u {
        discard;
    }
    var acc = Accum(vec3(0.0), 1.0);
    var stats = RayStats(0u, 0u, 0u, 0u, 0u, 0u);
    let sh = Shade(normalize(params.light_dir), -pr.dir, NO_FACES);
#ifdef GV_EXACT
    let pix = u32(frag.y - view.viewport.y) * u32(view.viewport.z) + u32(frag.x - view.viewport.x);
    let er = exact_rays[pix];
    if er.state == 2u {
        return vec4<f32>(er.colour, 1.0 - er.transmittance);
    }
    var first = 0u;
    if er.state == 1u {
        acc = Accum(er.colour, er.transmittance);
        first = er.hit;
    }
    for (var h = first; h < count; h++) {
        var r = rays[h];
        if er.state == 1u && h == first {
            r.t_start = er.t;
        }
        let before = stats.requests;
        let t = raycast_volume(order[h], r, sh, 0u, &acc, &stats);
        if stats.requests > before {
            exact_rays[pix] = ExactRay(acc.colour, acc.transmittance, t, h, 1u, 0u);
            return vec4<f32>(acc.colour, 1.0 - acc.transmittance);
        }
        if 1.0 - acc.transmittance >= params.opacity_threshold {
            break;
        }
    }
    exact_rays[pix] = ExactRay(acc.colour, acc.transmittance, 0.0, 0u, 2u, 0u);
#else
    for (var h = 0u; h < count; h++) {
        raycast_volume(order[h], rays[h], sh, 0u, &acc, &stats);
        if 1.0 - acc.transmittance >= params.opacity_threshold {
            break;
        }
    }
#endif
    var colour = vec4<f32>(acc.colour, 1.0 - acc.transmittance);
    if params.debug != 0u {
        colour = vec4<f32>(debug_colour(params.debug, stats.deepest, stats.requests), 1.0);
    }
#ifdef GV_NODE_LISTS
    let l = node_list;
    return FragOut(colour, vec4(l[0], l[1], l[2], l[3]), vec4(l[4], l[5], l[6], l[7]), vec4(l[8], l[9], l[10], l[11]));
#else
    return colour;
#endif
}

// Twin of src/reference/debug_view.rs::debug_colour (same palette).
fn debug_colour(view_mode: u32, deepest: u32, requests: u32) -> vec3<f32> {
    if view_mode == 2u {
        if requests > 0u {
            return vec3(0.9, 0.1, 0.1);
        }
        return vec3(0.1, 0.8, 0.2);
    }
    var palette = array<vec3<f32>, 8>(
        vec3(0.1, 0.1, 0.8), vec3(0.1, 0.6, 0.9), vec3(0.1, 0.8, 0.3), vec3(0.7, 0.9, 0.1),
        vec3(0.95, 0.75, 0.1), vec3(0.95, 0.4, 0.1), vec3(0.85, 0.1, 0.2), vec3(0.8, 0.2, 0.8),
    );
    return palette[deepest % 8u];
}
