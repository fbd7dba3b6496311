// Per-view ray setup of the ray-cast pass: the twin of CameraFrame::ray + volume_hits
// (src/reference/camera.rs, src/reference/render.rs). The contract kernel checks it.
#define_import_path gv::view

#import gv::traverse::{box_interval, LocalRay, ORIGIN_LEVELS}
#import gv::bindings::{params, volumes, origins}

struct GpuViewParams {
    // world_from_clip without the camera translation: eye-relative positions.
    relative_from_clip: mat4x4<f32>,
    clip_from_world: mat4x4<f32>,
    camera_position: vec3<f32>,
    slope: f32,
    forward: vec3<f32>,
    near: f32,
    viewport: vec4<f32>,
}

struct PixelRay {
    origin: vec3<f32>,
    dir: vec3<f32>,
    t_near: f32,
    ndc: vec2<f32>,
}

// The point at clip depth `z` under `ndc`, relative to the eye (no cancellation against the
// camera's coordinates far from the origin).
fn unproject_relative(view: GpuViewParams, ndc: vec2<f32>, z: f32) -> vec3<f32> {
    let h = view.relative_from_clip * vec4<f32>(ndc, z, 1.0);
    return h.xyz / h.w;
}

// The world ray through pixel position `frag` (pixel centres at +0.5).
fn pixel_ray(view: GpuViewParams, frag: vec2<f32>) -> PixelRay {
    let px = (frag - view.viewport.xy) / view.viewport.zw;
    let ndc = vec2<f32>(px.x * 2.0 - 1.0, 1.0 - px.y * 2.0);
    let dir = normalize(unproject_relative(view, ndc, 1.0)); // reverse-Z: the near plane is z = 1
    return PixelRay(view.camera_position, dir, view.near / dot(dir, view.forward), ndc);
}

// The local ray of volume `vi` for a world ray clipped at `t_max` (world); `t_end ≤ t_start`
// when the box is missed. Returns the world entry distance in `entry`. The eye is the view's
// origin table of the volume (made in f64 on the CPU), not `pr.origin`: the box interval and
// the traversal are exact however close the eye is to what it sees.
struct VolumeRay {
    ray: LocalRay,
    entry: f32,
    hit: bool,
}

fn volume_ray(view: GpuViewParams, vi: u32, pr: PixelRay, t_max: f32) -> VolumeRay {
    let m = volumes[vi].volume_from_world;
    let dl = (m * vec4<f32>(pr.dir, 0.0)).xyz;
    let k = length(dl);
    var out: VolumeRay;
    out.hit = false;
    if !(k > 0.0) {
        return out;
    }
    let d = dl / k;
    let table = vi * ORIGIN_LEVELS;
    let box = box_interval(origins[table], d);
    let tn = pr.t_near * k;
    let t_start = max(box.x, tn);
    let t_end = min(box.y, t_max * k);
    out.ray = LocalRay(table, d, t_start, t_end, tn, view.slope * params.lod_bias * volumes[vi].lod_scale);
    out.entry = t_start / k;
    out.hit = t_end > t_start;
    return out;
}
