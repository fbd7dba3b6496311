//! Issue 14: popping. The LOD must change a picture continuously. As `lod_bias` sweeps one
//! octave in 16 equal ratios (2^(1/16)) every pixel's descent crosses exactly one level
//! switch, so a pop — a jump between the two levels on either side of a switch — shows as a
//! pixel whose change between two neighbouring biases is a large part of its change over
//! the whole octave. The measure per scene is the 99th percentile over pixels of that
//! largest neighbouring change (linear colour, largest channel), on the CPU twin at 64²
//! (the GPU pass equals it within 1e-4, `tests/gpu_contract.rs`).
//!
//! Measured (CPU twin, 64²), the gradient blended over the lower half of the mip fraction
//! (`GRADIENT_BLEND` = 0.5): sphere 0.024, slab 0.017, cloud 0.027, brain 0.039, menger 0.042;
//! blended over all of it: 0.041, 0.021, 0.022, 0.027, 0.034. The empty children a descent
//! reaches are marched where their parent's blur reaches them (`blur_spans` in
//! `src/reference/raycast.rs`): before, menger measured 0.042 with one pixel jumping 0.116
//! between neighbouring biases, the parent's blurred density cut away where λ crossed the
//! child's level; now 0.037 and 0.055 (the largest change of any pixel, bounded too: sphere
//! 0.034, slab 0.029, cloud 0.077, brain 0.077). With the sponge's smallest cubes 3 voxels
//! wide (`Menger::cube_voxels`) its two levels differ more: 0.0502 at the scene's old step
//! ½, where a ray that ends in one sample takes its colour from wherever the step, which
//! scales with the footprint, puts that sample on a lit rim; at the `menger` scene's step ¼,
//! 0.046 and 0.071; with the coarse levels' unresolved faces lit (`shading.rs`), 0.036 and
//! 0.068; with the surface gate and the sponge's ramps crossed at the lattice faces' mean
//! incidence (`shading.rs`, stop 29), sphere 0.014 and 0.019, slab 0.006 and 0.010, menger
//! 0.040 and 0.058, cloud and brain unchanged. The gate took most of the slab's dependence on
//! the LOD away: 199 of its 4096 pixels change by more than 0.01 over the octave (1000
//! before), so the guard that the sweep shows the LOD at work counts changes over 0.001
//! (1115 pixels; the other scenes 391–1616). Before the shading gradient was
//! blended across the two mip levels and the surface weight made continuous in the mip level,
//! brain 0.100 and menger 0.098: the finer brick's gradient alone gave the normal, and it
//! jumped where the finer level changed.

use std::path::Path;

use gigavoxels::reference::image::Image;
use gigavoxels::reference::render::render_cpu;
use gigavoxels::scene::builtin;
use gigavoxels::scene::load::build_scene;

const STEPS: u32 = 16;

fn pictures(name: &str, size: u32) -> Vec<Image> {
    let mut desc = builtin::scene(name).unwrap();
    desc.settings.width = size;
    desc.settings.height = size;
    (0..=STEPS)
        .map(|i| {
            let mut d = desc.clone();
            d.settings.lod_bias = 2f32.powf(i as f32 / STEPS as f32);
            let scene = build_scene(d.clone(), Path::new(".")).unwrap();
            render_cpu(&scene.volumes, &d.camera, &d.settings).unwrap().0
        })
        .collect()
}

fn px(a: &Image, b: &Image, i: usize) -> f32 {
    (0..3).map(|c| (a.pixels[i][c] - b.pixels[i][c]).abs()).fold(0.0f32, f32::max)
}

/// The bound on the 99th percentile of a pixel's largest change between neighbouring
/// biases (linear colour), every scene.
const POP_P99: f32 = 0.05;

/// The bound on any pixel's largest change between neighbouring biases: a jump of a level's
/// blurred density (0.116 on the sponge before empty children took their parent's blur)
/// fails it.
const POP_MAX: f32 = 0.08;

/// A pixel whose summed change over the octave exceeds this (linear colour) shows the LOD
/// at work; the test asks it of one pixel in 20, or the sweep measured nothing.
const VARYING: f32 = 0.001;

#[test]
fn lod_switches_do_not_pop() {
    let mut failures = Vec::new();
    for name in ["sphere", "slab", "cloud", "brain", "menger"] {
        let p = pictures(name, 64);
        let n = p[0].pixels.len();
        let mut step_max: Vec<f32> = (0..n).map(|i| p.windows(2).map(|w| px(&w[0], &w[1], i)).fold(0.0, f32::max)).collect();
        let total: Vec<f32> = (0..n).map(|i| p.windows(2).map(|w| px(&w[0], &w[1], i)).sum()).collect();
        let varying = total.iter().filter(|&&t| t > VARYING).count();
        step_max.sort_by(f32::total_cmp);
        let p99 = step_max[(n - 1) * 99 / 100];
        let max = step_max[n - 1];
        println!(
            "{name}: largest change between neighbouring biases p99 {p99:.4}, max {max:.4} ({varying} of {n} pixels change by > {VARYING} over the octave)"
        );
        assert!(varying > n / 20, "{name}: only {varying} pixels change with the LOD: the sweep does not cross a level");
        if !(p99 <= POP_P99) {
            failures.push(format!("{name}: p99 {p99:.4} > {POP_P99}"));
        }
        if !(max <= POP_MAX) {
            failures.push(format!("{name}: max {max:.4} > {POP_MAX}"));
        }
    }
    assert!(failures.is_empty(), "popping: {failures:?}");
}
