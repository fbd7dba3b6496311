//! The Menger deep zoom (paper §7 Example 2, which stopped at 2^19 for float precision): the
//! eye goes 3^k closer to the sponge's corner, k = 0..=26 (3^26 ≈ 2^41.2). The sponge is
//! self-similar about the corner and every ray leaves through the corner's faces, so the
//! picture at every depth must be the picture at depth 0 — which only holds if nothing in
//! the traversal runs out of precision (camera-relative coordinates, src/reference/origin.rs).

mod common;

use common::flip;
use gigavoxels::headless::render_gpu;
use gigavoxels::reference::image::Image;
use gigavoxels::reference::render::{render_cpu, world_point};
use gigavoxels::scene::SceneDesc;
use gigavoxels::scene::builtin::{MENGER_ZOOM_LEVELS, menger_zoom};
use gigavoxels::scene::load::build_scene;

const SIZE: u32 = 48;

fn zoom(k: f64) -> SceneDesc {
    let mut d = menger_zoom(k);
    d.settings.width = SIZE;
    d.settings.height = SIZE;
    d
}

/// Depth `k` with the sponge rotated, scaled by 1.3 and moved (no transform entry is exact
/// in f32 or dyadic), the eye and target carried along in f64: the eye must reach each
/// volume through the f64 inverse of its f32 transform on both twins.
fn placed(k: f64) -> SceneDesc {
    let mut d = zoom(k);
    let v = &mut d.volumes[0];
    (v.translation, v.rotation_degrees, v.scale) = ([0.3, -0.2, 0.1], [10.0, 35.0, 0.0], [1.3; 3]);
    let xf = v.transform().compute_affine() * bevy::math::Affine3A::from_translation(bevy::math::Vec3::splat(-0.5));
    // Unplaced, local = world + ½.
    let carry = |p: [f64; 3]| world_point(&xf, bevy::math::DVec3::from(p) + 0.5).to_array();
    (d.camera.position, d.camera.look_at) = (carry(d.camera.position), carry(d.camera.look_at));
    d.camera.near *= 1.3;
    d
}

/// The CPU twin's picture at depth `k`, with bricks rounded to the GPU atlas's f16.
fn cpu(desc: SceneDesc) -> Image {
    let scene = build_scene(desc, std::path::Path::new(".")).unwrap();
    let volumes: Vec<_> = scene.volumes.into_iter().map(|v| v.with_gpu_bricks()).collect();
    render_cpu(&volumes, &scene.desc.camera, &scene.desc.settings).unwrap().0
}

/// Standard deviation of the pixels' luminance: the picture is not flat (the holes show).
fn contrast(img: &Image) -> f32 {
    let lum: Vec<f32> = img.pixels.iter().map(|p| 0.2126 * p[0] + 0.7152 * p[1] + 0.0722 * p[2]).collect();
    let mean = lum.iter().sum::<f32>() / lum.len() as f32;
    (lum.iter().map(|l| (l - mean) * (l - mean)).sum::<f32>() / lum.len() as f32).sqrt()
}

/// The depth-0 scene whose eye is depth `k`'s eye as f64 really holds it, scaled by 3^k
/// about the corner: at 2^41 the world's f64 (ulp 2^-54 at ½) holds the eye's offset from
/// the corner to ~3·10^-4 of itself, so depth `k` must show *this* picture, exactly.
fn depth_0_twin(deep: &SceneDesc, k: u32) -> SceneDesc {
    let mut d = zoom(0.0);
    let s = 3f64.powi(k as i32);
    let corner = d.camera.look_at;
    d.camera.position = std::array::from_fn(|a| corner[a] + (deep.camera.position[a] - corner[a]) * s);
    d.camera.near = (deep.camera.near as f64 * s) as f32;
    d
}

#[test]
fn every_depth_to_3_pow_26_shows_the_depth_0_picture() {
    let base = cpu(zoom(0.0));
    let c = contrast(&base);
    assert!(c > 0.05, "depth 0 shows the sponge's walls and holes: luminance deviation {c}");
    let (mut report, mut drift, mut results) = (Vec::new(), Vec::new(), Vec::new());
    for k in 1..=MENGER_ZOOM_LEVELS {
        let deep = zoom(k as f64);
        let twin = cpu(depth_0_twin(&deep, k));
        let img = cpu(deep);
        let (mean, p95) = flip(&twin, &img);
        report.push(format!("k{k}: {mean:.4}/{p95:.4}"));
        drift.push(format!("k{k}: {:.4}", flip(&base, &img).0));
        results.push((k, mean, p95));
    }
    println!("deep zoom, CPU twin at depth 3^k vs its depth-0 twin (FLIP mean/p95; contrast {c:.3}): {}", report.join(", "));
    println!("the f64 eye's own drift, depth 3^k vs the exact depth-0 eye (FLIP mean): {}", drift.join(", "));
    for (k, mean, p95) in results {
        // Budget: f32 rounding of t·N^L and node scales only (same LOD, same samples in node
        // units); a tenth of the issue-3 GPU budget (0.01 / 0.05).
        assert!(mean <= 0.001 && p95 <= 0.005, "depth 3^{k}: FLIP against its depth-0 twin mean {mean}, p95 {p95}");
    }
}

#[test]
fn gpu_deep_zoom_matches_the_cpu_twin_past_the_papers_2_pow_19() {
    // 3^12 ≈ 2^19 (the paper's limit), 3^13 just past it, 3^20 ≈ 2^31.7, 3^26 ≈ 2^41.2.
    let mut report = Vec::new();
    for k in [0u32, 12, 13, 20, MENGER_ZOOM_LEVELS] {
        let desc = zoom(k as f64);
        let gpu = render_gpu(&desc, 0, false).unwrap_or_else(|e| panic!("depth 3^{k}: {e}"));
        let (mean, p95) = flip(&cpu(desc), &gpu.image);
        report.push(format!("k{k}: {mean:.4}/{p95:.4} ({})", gpu.adapter));
        assert!(mean <= 0.01 && p95 <= 0.05, "depth 3^{k}: GPU vs CPU FLIP mean {mean}, p95 {p95}");
    }
    for k in [20u32, MENGER_ZOOM_LEVELS] {
        let desc = placed(k as f64);
        let gpu = render_gpu(&desc, 0, false).unwrap_or_else(|e| panic!("placed, depth 3^{k}: {e}"));
        let (mean, p95) = flip(&cpu(desc), &gpu.image);
        report.push(format!("placed k{k}: {mean:.4}/{p95:.4}"));
        assert!(mean <= 0.01 && p95 <= 0.05, "placed sponge, depth 3^{k}: GPU vs CPU FLIP mean {mean}, p95 {p95}");
    }
    println!("deep zoom, GPU vs CPU twin (FLIP mean/p95): {}", report.join(", "));
}
