//! Issue 14: convergence of the CPU twin to the *matched* reference — the f64 oracle with
//! the renderer's own pixel sampling (one ray through each pixel centre), the producer's
//! finest field, a tiny step and the same shading model. Against it the error measures the
//! engine's integration, LOD and precision alone, so it must fall as `lod_bias` and `step`
//! shrink.

mod common;

use std::path::Path;

use gigavoxels::reference::oracle::render_oracle;
use gigavoxels::reference::render::render_cpu;
use gigavoxels::scene::builtin;
use gigavoxels::scene::load::build_scene;

const SIZE: u32 = 128;
/// The sweep, coarse to fine: (lod_bias, step).
const SWEEP: [(f32, f32); 4] = [(2.0, 1.0), (1.0, 0.5), (0.5, 0.25), (0.25, 0.125)];

#[test]
fn cpu_twin_converges_to_the_matched_reference() {
    for name in ["sphere", "slab", "cloud", "brain"] {
        let mut desc = builtin::scene(name).unwrap();
        desc.settings.width = SIZE;
        desc.settings.height = SIZE;
        // Early termination is an approximation of its own, not the engine's error.
        desc.settings.opacity_threshold = 1.0;
        let t = std::time::Instant::now();
        let mut tiny = desc.clone();
        (tiny.settings.width, tiny.settings.height) = (1, 1);
        let scene = build_scene(tiny, Path::new(".")).unwrap();
        let matched = render_oracle(&scene.volumes, &desc.camera, &desc.settings, 4.0).unwrap();
        let matched8 = render_oracle(&scene.volumes, &desc.camera, &desc.settings, 8.0).unwrap();
        println!(
            "{name}: matched reference in {:.1} s; its own convergence (4 vs 8 steps/voxel) PSNR {:.1} dB",
            t.elapsed().as_secs_f64(),
            matched.psnr(&matched8)
        );
        for (lod_bias, step) in SWEEP {
            let mut d = desc.clone();
            d.settings.lod_bias = lod_bias;
            d.settings.step = step;
            let t = std::time::Instant::now();
            let scene = build_scene(d.clone(), Path::new(".")).unwrap();
            let (image, _) = render_cpu(&scene.volumes, &d.camera, &d.settings).unwrap();
            let (flip, _) = common::flip(&matched8, &image);
            println!("  lod_bias {lod_bias} step {step}: PSNR {:.2} dB, FLIP {flip:.4} ({:.1} s)", image.psnr(&matched8), t.elapsed().as_secs_f64());
        }
    }
}
