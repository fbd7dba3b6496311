//! T0: the CPU mirror against the f64 oracle on every built-in scene, and H6 (cameras
//! inside a volume), with error budgets calibrated once on this implementation.

use gigavoxels::reference::camera::Camera;
use gigavoxels::reference::oracle::render_oracle;
use gigavoxels::reference::render::render_cpu;
use gigavoxels::scene::builtin;
use gigavoxels::scene::load::build_scene;

const SIZE: u32 = 48;
/// Oracle steps per finest voxel (testing.md asks for convergence; at 4 vs 8 the oracle's
/// sRGB RMSE changes by < 1e-3 on these scenes).
const OVERSAMPLE: f64 = 4.0;

fn errors(name: &str, camera: Option<Camera>) -> (f64, f64) {
    let mut desc = builtin::scene(name).unwrap();
    desc.settings.width = SIZE;
    desc.settings.height = SIZE;
    if let Some(c) = camera {
        desc.camera = c;
    }
    let scene = build_scene(desc, std::path::Path::new(".")).unwrap();
    let (mirror, stats) = render_cpu(&scene.volumes, &scene.desc.camera, &scene.desc.settings).unwrap();
    let oracle = render_oracle(&scene.volumes, &scene.desc.camera, &scene.desc.settings, OVERSAMPLE).unwrap();
    assert!(mirror.is_finite() && oracle.is_finite(), "{name}: non-finite pixels");
    assert_eq!(stats.iteration_cap_hits, 0, "{name}");
    // No black pixels: the background is not black, and volumes are lit with an ambient term.
    assert!(mirror.pixels.iter().all(|p| p[0] + p[1] + p[2] > 1e-3), "{name}: black pixel");
    let (rmse, max) = mirror.srgb_error(&oracle);
    println!("{name}: sRGB RMSE {rmse:.4}, max {max:.4}, PSNR {:.1} dB, {} samples", mirror.psnr(&oracle), stats.samples);
    (rmse, max)
}

/// Budgets per scene: sRGB RMSE of the mirror (LOD-filtered, mip-blended, τ = 0.99) against
/// the oracle (finest level, no termination). Calibrated once at 48² (measured: sphere
/// 0.053, slab 0.019, menger 0.136, cloud 0.023, default 0.113, brain 0.024) and set ~1.3×
/// above. The error is what the LOD costs at 48², not noise: the sphere's bricked shell is
/// lit but its constant core is not, so a 4× thicker LOD-2 shell shades differently; the
/// Menger sponge at LOD 0 is the sponge truncated at 27 voxels (far fewer holes than the
/// oracle's 6 digits). A change may lower these, never raise them.
#[test]
fn mirror_matches_the_oracle_on_every_builtin_scene() {
    for (name, budget) in [("sphere", 0.07), ("slab", 0.025), ("menger", 0.18), ("cloud", 0.03), ("default", 0.15), ("brain", 0.032)] {
        let (rmse, _) = errors(name, None);
        assert!(rmse <= budget, "{name}: RMSE {rmse} over budget {budget}");
    }
}

#[test]
fn h6_cameras_inside_the_volume() {
    // Inside a brick (the cloud's centre), on a level-1 node corner (the cube's centre) and on
    // a face, with FOV 60° and 120°: finite, no black pixels, RMSE vs oracle ≤ 0.03
    // (calibrated: worst measured 0.022, the 120° camera on the face).
    for fov in [60.0f32, 120.0] {
        for (position, look_at) in [([0.05, 0.02, 0.01], [1.0, 0.3, 0.2]), ([0.0, 0.0, 0.0], [0.0, 0.0, -1.0]), ([0.0, 0.0, 0.4], [0.0, 0.0, -1.0])] {
            let cam = Camera { position, look_at, fov_y_degrees: fov, near: 0.01, ..Camera::default() };
            let (rmse, _) = errors("cloud", Some(cam));
            assert!(rmse <= 0.03, "camera at {position:?}, fov {fov}: RMSE {rmse}");
        }
    }
}
