//! The debug views (issue 4, "seeing it") on the system adapter (lavapipe in CI): the level
//! view of the GPU equals its CPU twin pixel for pixel (up to LOD ties), and the residency
//! view is red where rays still ask for data early in streaming and all green once converged.

use gigavoxels::cache::StreamingConfig;
use gigavoxels::components::Residency;
use gigavoxels::headless::{GpuOptions, render_gpu_opts};
use gigavoxels::reference::debug_view::{DebugView, MISSING, RESIDENT, render_debug_cpu};
use gigavoxels::reference::image::Image;
use gigavoxels::scene::builtin;
use gigavoxels::structure::TreeLimits;

fn near(a: [f32; 4], b: [f32; 3]) -> bool {
    (0..3).all(|c| (a[c] - b[c]).abs() < 0.02)
}

fn count(image: &Image, colour: [f32; 3]) -> usize {
    image.pixels.iter().filter(|p| near(**p, colour)).count()
}

#[test]
fn level_view_matches_cpu_twin() {
    for name in ["default", "brain"] {
        let mut desc = builtin::scene(name).unwrap();
        desc.settings.width = 64;
        desc.settings.height = 64;
        let opts = GpuOptions { debug: DebugView::Level, ..GpuOptions::default() };
        let gpu = render_gpu_opts(&desc, &opts, |_| {}).expect("a GPU adapter (lavapipe in CI)");
        let volumes: Vec<_> = gpu.working_sets.iter().cloned().map(|v| v.with_gpu_bricks()).collect();
        let cpu = render_debug_cpu(&volumes, &desc.camera, &desc.settings, DebugView::Level);
        // 8-bit sRGB capture: compare within a quantisation step.
        let same = gpu.image.pixels.iter().zip(&cpu.pixels).filter(|(g, c)| (0..3).all(|k| (g[k] - c[k]).abs() < 0.02)).count();
        let fraction = same as f64 / cpu.pixels.len() as f64;
        println!("{name}: level view, {:.2} % of pixels equal to the CPU twin", 100.0 * fraction);
        assert!(fraction >= 0.99, "{name}: level view differs from the CPU twin on {:.2} % of pixels", 100.0 * (1.0 - fraction));
    }
}

#[test]
fn residency_view_shows_missing_data_until_converged() {
    let mut desc = builtin::scene("cloud").unwrap();
    desc.settings.width = 64;
    desc.settings.height = 64;
    desc.streaming = StreamingConfig { pool: TreeLimits { node_tiles: 2048, brick_slots: 1024 }, ..StreamingConfig::default() };
    // One frame: its feedback has not come back yet (2–3 frames late), so only the root is
    // resident. After 3 frames the cloud's whole view can be (every node a ray wants is
    // requested at once, and chained): the early picture would be all green.
    let early = GpuOptions { residency: Residency::Streaming(desc.streaming), max_frames: 1, debug: DebugView::Residency, ..GpuOptions::default() };
    let frame = render_gpu_opts(&desc, &early, |_| {}).expect("a GPU adapter");
    let (red, green) = (count(&frame.image, MISSING), count(&frame.image, RESIDENT));
    println!("early (1 frame): {red} red, {green} green pixels");
    assert!(red > 100, "early in streaming most rays must still ask for data");
    let late = GpuOptions { max_frames: 150, ..early };
    let frame = render_gpu_opts(&desc, &late, |_| {}).expect("a GPU adapter");
    let (red, green) = (count(&frame.image, MISSING), count(&frame.image, RESIDENT));
    println!("converged at {:?}: {red} red, {green} green pixels", frame.converged_at);
    assert!(frame.converged_at.is_some());
    assert_eq!(red, 0, "after convergence no ray asks for data");
    assert!(green > 100);
}
