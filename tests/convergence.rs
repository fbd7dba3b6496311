//! Issue 14: convergence to the *matched* reference — the f64 oracle with the renderers' own
//! pixel sampling (one ray through each pixel centre), the producer's finest voxels
//! reconstructed trilinearly as the bricks hold them (`OracleField::FinestLattice`), a tiny
//! step (8 per finest voxel) and the same shading model. Against it the error is the
//! engine's integration, LOD and precision error alone, so it must fall as `lod_bias` and
//! `step` shrink, on the CPU twin (128²) and on the GPU pass (64², lavapipe in CI).
//!
//! Measured (CPU twin, 128², opacity threshold 1): PSNR along the sweep
//! sphere 32.7 → 47.0 → 67.5 → 70.5 dB, slab 41.0 → 55.1 → 74.3 → 74.8, cloud
//! 34.3 → 40.1 → 62.4 → 97.8, brain 36.0 → 43.2 → 52.6 → 71.2; the references' own
//! convergence (4 against 8 steps per voxel) 67.6, 73.3, 91.1 and 80.7 dB. Against the
//! analytic field instead the shaded sphere stalls at 37.4 dB: the one-voxel density ramp is
//! not trilinear, and where the analytic field is flat (gradient 0, unlit) the trilinear one
//! still has a gradient (lit) — the producer's resolution, not the engine's error.

mod common;

use std::path::Path;

use gigavoxels::reference::image::Image;
use gigavoxels::reference::oracle::{OracleField, render_oracle_field};
use gigavoxels::reference::render::render_cpu;
use gigavoxels::scene::load::build_scene;
use gigavoxels::scene::{SceneDesc, builtin};

/// The sweep, coarse to fine: (lod_bias, step).
const SWEEP: [(f32, f32); 4] = [(2.0, 1.0), (1.0, 0.5), (0.5, 0.25), (0.25, 0.125)];
/// The error may rise by this much from one sweep point to the next (PSNR noise of a picture
/// that has stopped improving, e.g. once the LOD reaches the finest level).
const NOISE_DB: f64 = 0.5;
/// The floor at the finest sweep point, on these smooth scenes.
const FINEST_PSNR: f64 = 40.0;
/// The matched reference's own convergence (4 against 8 steps per voxel) must be far finer
/// than what it measures.
const REFERENCE_PSNR: f64 = 60.0;
const SCENES: [&str; 4] = ["sphere", "slab", "cloud", "brain"];

fn scene(name: &str, size: u32) -> SceneDesc {
    let mut desc = builtin::scene(name).unwrap();
    desc.settings.width = size;
    desc.settings.height = size;
    // Early termination is an approximation of its own, not the engine's error.
    desc.settings.opacity_threshold = 1.0;
    desc
}

/// The matched reference at 8 steps per finest voxel; prints its own convergence.
fn matched(desc: &SceneDesc) -> Image {
    let mut tiny = desc.clone();
    (tiny.settings.width, tiny.settings.height) = (1, 1);
    let scene = build_scene(tiny, Path::new(".")).unwrap();
    let at = |oversample| render_oracle_field(&scene.volumes, &desc.camera, &desc.settings, oversample, OracleField::FinestLattice).unwrap();
    let (coarse, fine) = (at(4.0), at(8.0));
    let own = coarse.psnr(&fine);
    println!("matched reference: 4 against 8 steps per voxel PSNR {own:.1} dB");
    assert!(own >= REFERENCE_PSNR, "the matched reference has not converged itself: {own} dB");
    fine
}

fn sweep_desc(desc: &SceneDesc, (lod_bias, step): (f32, f32)) -> SceneDesc {
    let mut d = desc.clone();
    d.settings.lod_bias = lod_bias;
    d.settings.step = step;
    d
}

fn check_curve(label: &str, psnr: &[f64]) {
    println!("{label}: PSNR along the sweep {}", psnr.iter().map(|p| format!("{p:.2}")).collect::<Vec<_>>().join(" → "));
    for (i, w) in psnr.windows(2).enumerate() {
        assert!(w[1] >= w[0] - NOISE_DB, "{label}: the error rose from {:?} to {:?}: {:.2} → {:.2} dB", SWEEP[i], SWEEP[i + 1], w[0], w[1]);
    }
    let last = *psnr.last().unwrap();
    assert!(last >= FINEST_PSNR, "{label}: {last:.2} dB at the finest setting {:?}, below {FINEST_PSNR}", SWEEP[3]);
}

#[test]
fn cpu_twin_converges_to_the_matched_reference() {
    for name in SCENES {
        let desc = scene(name, 128);
        let truth = matched(&desc);
        let psnr: Vec<f64> = SWEEP
            .iter()
            .map(|&point| {
                let d = sweep_desc(&desc, point);
                let scene = build_scene(d.clone(), Path::new(".")).unwrap();
                render_cpu(&scene.volumes, &d.camera, &d.settings).unwrap().0.psnr(&truth)
            })
            .collect();
        check_curve(&format!("{name} (CPU twin, 128²)"), &psnr);
    }
}

#[test]
fn gpu_pass_converges_to_the_matched_reference() {
    for name in SCENES {
        let desc = scene(name, 64);
        let truth = matched(&desc);
        let mut adapter = String::new();
        let psnr: Vec<f64> = SWEEP
            .iter()
            .map(|&point| {
                let frame = gigavoxels::headless::render_gpu(&sweep_desc(&desc, point), 0, false).unwrap_or_else(|e| panic!("GPU: {e}"));
                adapter = frame.adapter.clone();
                frame.image.psnr(&truth)
            })
            .collect();
        check_curve(&format!("{name} (GPU {adapter}, 64², 8-bit capture)"), &psnr);
    }
}
