//! Issue 14: convergence to the *matched* reference ([`gigavoxels::bench::convergence`]) —
//! the f64 oracle with the renderers' own pixel sampling, the producer's finest voxels
//! trilinear, 8 steps per finest voxel and the same shading model. Against it the error is
//! the engine's integration, LOD and precision error alone, so it must fall as `lod_bias`
//! and `step` shrink, on the CPU twin (128²) and on the GPU pass (64², lavapipe in CI).
//! `gigavoxels convergence` plots the same curves (`results/plots/convergence-<scene>.png`).
//!
//! Measured (CPU twin, 128², opacity threshold 1): PSNR along the sweep
//! sphere 32.7 → 47.0 → 67.5 → 70.5 dB, slab 41.0 → 55.1 → 74.3 → 74.8, cloud
//! 34.3 → 40.1 → 62.4 → 97.8, brain 36.0 → 43.2 → 52.6 → 71.2; the references' own
//! convergence (4 against 8 steps per voxel) 67.6, 73.3, 91.1 and 80.7 dB. Against the
//! analytic field instead the shaded sphere stalls at 37.4 dB: the one-voxel density ramp is
//! not trilinear, and where the analytic field is flat (gradient 0, unlit) the trilinear one
//! still has a gradient (lit) — the producer's resolution, not the engine's error.

use gigavoxels::bench::convergence::{CPU_SIZE, GPU_SIZE, SCENES, SWEEP, cpu_curve, gpu_curve, matched, scene};
use gigavoxels::reference::image::Image;
use gigavoxels::scene::SceneDesc;

/// The error may rise by this much from one sweep point to the next (PSNR noise of a picture
/// that has stopped improving, e.g. once the LOD reaches the finest level).
const NOISE_DB: f64 = 0.5;
/// The floor at the finest sweep point, on these smooth scenes.
const FINEST_PSNR: f64 = 40.0;
/// The matched reference's own convergence (4 against 8 steps per voxel) must be far finer
/// than what it measures.
const REFERENCE_PSNR: f64 = 60.0;

/// The matched reference of `desc`, checked to have converged itself.
fn truth(desc: &SceneDesc) -> Image {
    let (fine, own) = matched(desc).unwrap();
    println!("matched reference: 4 against 8 steps per voxel PSNR {own:.1} dB");
    assert!(own >= REFERENCE_PSNR, "the matched reference has not converged itself: {own} dB");
    fine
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
        let desc = scene(name, CPU_SIZE).unwrap();
        let psnr = cpu_curve(&desc, &truth(&desc)).unwrap();
        check_curve(&format!("{name} (CPU twin, {CPU_SIZE}²)"), &psnr);
    }
}

#[test]
fn gpu_pass_converges_to_the_matched_reference() {
    for name in SCENES {
        let desc = scene(name, GPU_SIZE).unwrap();
        let (psnr, adapter) = gpu_curve(&desc, &truth(&desc)).unwrap_or_else(|e| panic!("{e}"));
        check_curve(&format!("{name} (GPU {adapter}, {GPU_SIZE}², 8-bit capture)"), &psnr);
    }
}
