//! The CPU renderer: one ray per pixel through every volume, on all cores.
//!
//! Per pixel, each volume's box is intersected in its local space; volumes are integrated
//! front to back in the order their boxes are entered (overlapping boxes are composited in
//! entry order, not interleaved — the same documented policy as the GPU pass), and the
//! background shows through the remaining transmittance.

use std::time::Instant;

use bevy::math::Vec3;

use super::camera::{Camera, CameraError, CameraFrame, PixelRay};
use super::image::Image;
use super::instance::VolumeInstance;
use super::raycast::{Accum, LocalRay, RayStats, VolumeMaterial, raycast_volume, unit_box_interval};
use super::settings::{RenderSettings, SettingsError};
use super::shading::{Faces, ShadeParams, lit_depth};

/// Per-frame counters of a render (CPU or GPU), written to the stats JSON.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct FrameStats {
    pub renderer: String,
    pub width: u32,
    pub height: u32,
    pub rays: u64,
    /// Nodes integrated (one per kd-restart).
    pub nodes_visited: u64,
    /// Node fetches during descents.
    pub node_fetches: u64,
    pub samples: u64,
    pub iteration_cap_hits: u64,
    pub time_ms: f64,
    pub rays_per_second: f64,
    pub threads: usize,
}

/// Why a frame could not be rendered.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum RenderError {
    #[error(transparent)]
    Camera(#[from] CameraError),
    #[error(transparent)]
    Settings(#[from] SettingsError),
}

/// A volume's ray in local space, with its world entry distance.
pub struct VolumeHit {
    pub volume: usize,
    pub world_entry: f32,
    pub ray: LocalRay,
}

/// The local rays of every volume a pixel ray crosses, sorted by entry.
pub fn volume_hits(volumes: &[VolumeInstance], ray: &PixelRay, lod_bias: f32) -> Vec<VolumeHit> {
    let mut hits = Vec::with_capacity(volumes.len());
    for (i, v) in volumes.iter().enumerate() {
        let volume_from_world = v.world_from_volume.inverse();
        let o = local_origin(&v.placement, ray.origin);
        let d = volume_from_world.transform_vector3(ray.dir);
        let k = d.length();
        if !(k > 0.0 && k.is_finite()) {
            continue;
        }
        let d = d / k;
        let (t0, t1) = unit_box_interval(o, d);
        let t_near = ray.t_near * k;
        let t_start = t0.max(t_near);
        if t1 > t_start {
            hits.push(VolumeHit {
                volume: i,
                world_entry: t_start / k,
                ray: LocalRay { origin: o, dir: d, t_start, t_end: t1, t_near, slope: ray.slope * lod_bias * v.lod_scale },
            });
        }
    }
    hits.sort_by(|a, b| a.world_entry.total_cmp(&b.world_entry));
    hits
}

use super::instance::affine_f64;

/// A world point in a volume's local coordinates, in f64 through its f64 placement
/// ([`VolumeInstance::placement`]; the camera of a deep zoom, a scene far from the origin).
pub fn local_origin(placement: &bevy::math::DAffine3, p: bevy::math::DVec3) -> bevy::math::DVec3 {
    placement.inverse().transform_point3(p)
}

/// A local point in world coordinates, in f64.
pub fn world_point(world_from_volume: &bevy::math::Affine3A, p: bevy::math::DVec3) -> bevy::math::DVec3 {
    affine_f64(world_from_volume).transform_point3(p)
}

/// Traces one volume's local ray with the f32 mirror, lit as seen along `view_dir` (world,
/// towards the eye); `visit` sees every integrated node. Returns where the ray stopped.
pub fn trace_volume(
    v: &VolumeInstance,
    ray: &LocalRay,
    view_dir: Vec3,
    settings: &RenderSettings,
    acc: &mut Accum,
    stats: &mut RayStats,
    visit: impl FnMut(super::raycast::Visit) -> bool,
) -> f32 {
    let light = Vec3::from(settings.light_dir).normalize_or_zero();
    let normal_from_local = v.normal_from_local();
    let mat = VolumeMaterial {
        kind: v.tree.info.kind,
        transfer: v.transfer.as_ref().map(|t| &t.1),
        shade: ShadeParams {
            enabled: settings.shading,
            light,
            view: view_dir,
            normal_from_local,
            faces: if settings.shading { Faces::new(light, view_dir, normal_from_local, lit_depth(&v.tree.info)) } else { Faces::NONE },
        },
        preintegrated: settings.preintegration,
    };
    raycast_volume(&v.tree, &mat, ray, settings.step, settings.mip_filtering, settings.opacity_threshold, settings.max_iterations, acc, stats, visit)
}

/// Traces one pixel's ray through all volumes with the f32 mirror.
pub fn trace_pixel(volumes: &[VolumeInstance], ray: &PixelRay, settings: &RenderSettings) -> (Accum, RayStats) {
    let mut acc = Accum::default();
    let mut stats = RayStats::default();
    for hit in volume_hits(volumes, ray, settings.lod_bias) {
        trace_volume(&volumes[hit.volume], &hit.ray, -ray.dir, settings, &mut acc, &mut stats, |_| true);
        if 1.0 - acc.transmittance >= settings.opacity_threshold {
            break;
        }
    }
    (acc, stats)
}

/// Runs `f(pixel index, ray)` for every pixel (row-major) on all cores; returns the image and summed stats.
pub fn for_each_pixel(frame: &CameraFrame, settings: &RenderSettings, f: impl Fn(u32, &PixelRay) -> (Accum, RayStats) + Sync) -> (Image, RayStats, usize) {
    let (w, h) = (settings.width, settings.height);
    let bg = Vec3::from(settings.background);
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    let mut image = Image::new(w, h);
    let rows_per_chunk = (h as usize).div_ceil(threads * 8).max(1);
    let next = std::sync::atomic::AtomicUsize::new(0);
    let chunks: Vec<_> = image.pixels.chunks_mut(rows_per_chunk * w as usize).enumerate().map(|(i, c)| std::sync::Mutex::new((i, c))).collect();
    let total = std::thread::scope(|s| {
        let handles: Vec<_> = (0..threads)
            .map(|_| {
                s.spawn(|| {
                    let mut stats = RayStats::default();
                    loop {
                        let i = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                        let Some(chunk) = chunks.get(i) else { break };
                        let mut guard = chunk.lock().unwrap();
                        let (ci, px) = &mut *guard;
                        for (j, out) in px.iter_mut().enumerate() {
                            let idx = *ci * rows_per_chunk * w as usize + j;
                            let ray = frame.ray(idx as u32 % w, idx as u32 / w, w, h);
                            let (acc, rs) = f(idx as u32, &ray);
                            let c = acc.colour + acc.transmittance * bg;
                            *out = [c.x, c.y, c.z, 1.0 - acc.transmittance];
                            stats.nodes += rs.nodes;
                            stats.fetches += rs.fetches;
                            stats.samples += rs.samples;
                            stats.cap_hits += rs.cap_hits;
                        }
                    }
                    stats
                })
            })
            .collect();
        let mut total = RayStats::default();
        for h in handles {
            let s = h.join().expect("render thread panicked");
            total.nodes += s.nodes;
            total.fetches += s.fetches;
            total.samples += s.samples;
            total.cap_hits += s.cap_hits;
        }
        total
    });
    drop(chunks);
    (image, total, threads)
}

/// Renders a frame with the CPU mirror.
pub fn render_cpu(volumes: &[VolumeInstance], camera: &Camera, settings: &RenderSettings) -> Result<(Image, FrameStats), RenderError> {
    settings.validate()?;
    let frame = camera.frame()?;
    let start = Instant::now();
    let (image, rs, threads) = for_each_pixel(&frame, settings, |_, ray| trace_pixel(volumes, ray, settings));
    let secs = start.elapsed().as_secs_f64();
    let rays = settings.width as u64 * settings.height as u64;
    let stats = FrameStats {
        renderer: "cpu".into(),
        width: settings.width,
        height: settings.height,
        rays,
        nodes_visited: rs.nodes,
        node_fetches: rs.fetches,
        samples: rs.samples,
        iteration_cap_hits: rs.cap_hits,
        time_ms: secs * 1e3,
        rays_per_second: rays as f64 / secs.max(1e-9),
        threads,
    };
    Ok((image, stats))
}
