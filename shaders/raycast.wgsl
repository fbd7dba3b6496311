// The single-pass ray-cast (paper §5.1–5.2) as a fullscreen pass in Bevy's Core3d schedule,
// after the opaque meshes: per pixel, every volume's box is entered in order, rays start
// at the near plane or the box and stop at the opaque depth, and the premultiplied result
// is blended over the view target (One, OneMinusSrcAlpha). CPU twin:
// src/reference/render.rs::trace_pixel (plus the depth clip, which the CPU scene lacks).

#import gv::traverse::{raycast_volume, unit_box_interval, LocalRay, Accum, RayStats, Shade, precision_floor}
#import gv::bindings::{params, volumes}

struct GpuViewParams {
    world_from_clip: mat4x4<f32>,
    clip_from_world: mat4x4<f32>,
    camera_position: vec3<f32>,
    slope: f32,
    forward: vec3<f32>,
    near: f32,
    viewport: vec4<f32>,
}

@group(1) @binding(0) var<uniform> view: GpuViewParams;
@group(1) @binding(1) var depth_texture: texture_depth_2d;

const MAX_VOLUMES: u32 = #{GV_MAX_VIEW_VOLUMES}u;

@vertex
fn vertex(@builtin(vertex_index) i: u32) -> @builtin(position) vec4<f32> {
    let uv = vec2<f32>(f32((i << 1u) & 2u), f32(i & 2u));
    return vec4<f32>(uv * 2.0 - 1.0, 0.0, 1.0);
}

fn unproject(ndc: vec2<f32>, z: f32) -> vec3<f32> {
    let h = view.world_from_clip * vec4<f32>(ndc, z, 1.0);
    return h.xyz / h.w;
}

@fragment
fn fragment(@builtin(position) frag: vec4<f32>) -> @location(0) vec4<f32> {
    let px = (frag.xy - view.viewport.xy) / view.viewport.zw;
    let ndc = vec2<f32>(px.x * 2.0 - 1.0, 1.0 - px.y * 2.0);
    let p_near = unproject(ndc, 1.0); // reverse-Z: the near plane is z = 1
    let dir = normalize(p_near - view.camera_position);
    let t_near = view.near / dot(dir, view.forward);
    // Opaque meshes already drawn: stop at their depth (0 = nothing, the far plane).
    let depth = textureLoad(depth_texture, vec2<i32>(frag.xy), 0);
    var t_mesh = 3.0e38;
    if depth > 0.0 {
        t_mesh = dot(unproject(ndc, depth) - view.camera_position, dir);
    }

    // Volume hits sorted by world entry (insertion sort).
    var order: array<u32, MAX_VOLUMES>;
    var entry: array<f32, MAX_VOLUMES>;
    var rays: array<LocalRay, MAX_VOLUMES>;
    var count = 0u;
    for (var vi = 0u; vi < min(params.volume_count, MAX_VOLUMES); vi++) {
        let m = volumes[vi].volume_from_world;
        let o = (m * vec4<f32>(view.camera_position, 1.0)).xyz;
        let dl = (m * vec4<f32>(dir, 0.0)).xyz;
        let k = length(dl);
        if !(k > 0.0) {
            continue;
        }
        let d = dl / k;
        let box = unit_box_interval(o, d);
        let tn = t_near * k;
        let t_start = max(box.x, tn);
        let t_end = min(box.y, t_mesh * k);
        if t_end > t_start {
            var j = count;
            let e = t_start / k;
            while j > 0u && entry[j - 1u] > e {
                order[j] = order[j - 1u];
                entry[j] = entry[j - 1u];
                rays[j] = rays[j - 1u];
                j -= 1u;
            }
            order[j] = vi;
            entry[j] = e;
            rays[j] = LocalRay(o, d, t_start, t_end, tn, view.slope * params.lod_bias, precision_floor());
            count += 1u;
        }
    }
    var acc = Accum(vec3(0.0), 1.0);
    var stats = RayStats(0u, 0u, 0u, 0u);
    let sh = Shade(normalize(params.light_dir), -dir);
    for (var h = 0u; h < count; h++) {
        raycast_volume(order[h], rays[h], sh, 0u, &acc, &stats);
        if 1.0 - acc.transmittance >= params.opacity_threshold {
            break;
        }
    }
    if count == 0u {
        discard;
    }
    return vec4<f32>(acc.colour, 1.0 - acc.transmittance);
}
