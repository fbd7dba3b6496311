// Kernel contract entry (testing.md T2): a batch of local rays traversed with the exact
// `raycast_volume` of the ray-cast pass, recording every visited node (GV_RECORD_VISITS).
// CPU twin: the same rays through src/reference/raycast.rs::raycast_volume.

#import gv::traverse::{raycast_volume, LocalRay, Accum, RayStats, Shade}
#import gv::shading::NO_FACES
#import gv::bindings::{params, volumes}
#import gv::view::{GpuViewParams, pixel_ray, volume_ray}

struct GpuContractRay {
    origin: vec3<f32>,
    t_start: f32,
    dir: vec3<f32>,
    t_end: f32,
    t_near: f32,
    slope: f32,
    // First entry of the ray's origin table in `origins`.
    table: u32,
    volume: u32,
}

struct GpuContractResult {
    colour: vec3<f32>,
    transmittance: f32,
    visited: u32,
    fetches: u32,
    samples: u32,
    cap_hits: u32,
    t_stop: f32,
    pad_a: u32,
    pad_b: u32,
    pad_c: u32,
}

@group(1) @binding(0) var<storage, read> rays: array<GpuContractRay>;
@group(1) @binding(3) var<storage, read_write> results: array<GpuContractResult>;

@compute @workgroup_size(#{GV_CONTRACT_WORKGROUP})
fn contract(@builtin(global_invocation_id) id: vec3<u32>) {
    let i = id.x;
    if i >= arrayLength(&rays) {
        return;
    }
    let r = rays[i];
    let ray = LocalRay(r.table, r.dir, r.t_start, r.t_end, r.t_near, r.slope);
    var acc = Accum(vec3(0.0), 1.0);
    var stats = RayStats(0u, 0u, 0u, 0u, 0u, 0u);
    let sh = Shade(normalize(params.light_dir), -r.dir, NO_FACES);
    let t = raycast_volume(r.volume, ray, sh, i, &acc, &stats);
    results[i] = GpuContractResult(acc.colour, acc.transmittance, stats.visited, stats.fetches, stats.samples, stats.cap_hits, t, 0u, 0u, 0u);
}

// Ray setup twin: the local ray of `view_volume` through every pixel of the view.
@group(1) @binding(4) var<uniform> view: GpuViewParams;
@group(1) @binding(5) var<storage, read_write> view_rays: array<GpuContractRay>;

@compute @workgroup_size(#{GV_CONTRACT_WORKGROUP})
fn view_rays_kernel(@builtin(global_invocation_id) id: vec3<u32>) {
    let w = u32(view.viewport.z);
    let h = u32(view.viewport.w);
    let vol_count = params.volume_count;
    let i = id.x;
    if i >= w * h * vol_count {
        return;
    }
    let pixel = i / vol_count;
    let vi = i % vol_count;
    let frag = vec2<f32>(f32(pixel % w) + 0.5, f32(pixel / w) + 0.5) + view.viewport.xy;
    let vr = volume_ray(view, vi, pixel_ray(view, frag), 3.0e38);
    let r = vr.ray;
    var flag = 0u;
    if vr.hit {
        flag = 1u;
    }
    let o = (volumes[vi].volume_from_world * vec4<f32>(pixel_ray(view, frag).origin, 1.0)).xyz;
    view_rays[i] = GpuContractRay(o, r.t_start, r.dir, r.t_end, r.t_near, r.slope, r.origin, flag);
}
