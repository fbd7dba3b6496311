// Kernel contract entry (testing.md T2): a batch of local rays traversed with the exact
// `raycast_volume` of the ray-cast pass, recording every visited node (GV_RECORD_VISITS).
// CPU twin: the same rays through src/reference/raycast.rs::raycast_volume.

#import gv::traverse::{raycast_volume, LocalRay, Accum, RayStats, Shade}
#import gv::bindings::params

struct GpuContractRay {
    origin: vec3<f32>,
    t_start: f32,
    dir: vec3<f32>,
    t_end: f32,
    t_near: f32,
    slope: f32,
    min_cell: f32,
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
    let ray = LocalRay(r.origin, r.dir, r.t_start, r.t_end, r.t_near, r.slope, r.min_cell);
    var acc = Accum(vec3(0.0), 1.0);
    var stats = RayStats(0u, 0u, 0u, 0u);
    let sh = Shade(normalize(params.light_dir), -r.dir);
    let t = raycast_volume(r.volume, ray, sh, i, &acc, &stats);
    results[i] = GpuContractResult(acc.colour, acc.transmittance, stats.visited, stats.fetches, stats.samples, stats.cap_hits, t, 0u, 0u, 0u);
}
