//! Fault F6 (testing.md): streaming pools that cannot be allocated, or exceed the adapter's
//! limits, are caught; the pools shrink to what fits (every volume's halved, streams
//! restarted), the user is told once, and the scene still converges to its picture. Before,
//! wgpu's out-of-memory error reached Bevy's handler, which quit the app.

mod common;

use std::path::Path;

use common::flip;
use gigavoxels::cache::FeedbackMode;
use gigavoxels::components::{PoolShrink, Residency};
use gigavoxels::headless::{GpuOptions, HeadlessSession};
use gigavoxels::reference::render::render_cpu;
use gigavoxels::scene::builtin;
use gigavoxels::scene::load::build_scene;
use gigavoxels::structure::TreeLimits;

#[test]
fn pools_that_do_not_fit_shrink_and_the_scene_still_converges() {
    let mut desc = builtin::scene("menger").expect("built-in menger");
    desc.settings.width = 64;
    desc.settings.height = 64;
    let reference = {
        let scene = build_scene(desc.clone(), Path::new(".")).expect("preload");
        render_cpu(&scene.volumes, &scene.desc.camera, &scene.desc.settings).expect("cpu render").0
    };
    // 2^20 slots of (27 + 2)^3 Rgba16Float texels: a 200 GB atlas, over every adapter's
    // memory or 3D-texture limit. 1/256 of it (4096 slots, 800 MB) fits lavapipe.
    desc.streaming.pool = TreeLimits { node_tiles: 1 << 12, brick_slots: 1 << 20 };
    let opts = GpuOptions { residency: Residency::Streaming(desc.streaming.clone()), feedback: FeedbackMode::UsageStamps, ..Default::default() };
    let mut session = HeadlessSession::new(&desc, &opts, |_| {}).expect("a GPU adapter (lavapipe: WGPU_BACKEND=vulkan)");
    let conv = session.converge(300).expect("frames");
    let shrink = *session.app_mut().world().resource::<PoolShrink>();
    let image = session.capture().expect("capture");
    let (mean, p95) = flip(&reference, &image);
    println!(
        "{}: halved {} times (slots {}), converged at {:?} after {} updates, FLIP vs CPU preload {mean:.4}/{p95:.4}",
        session.adapter,
        shrink.halvings,
        shrink.apply(desc.streaming.pool).brick_slots,
        conv.converged_at,
        conv.frames
    );
    assert!(shrink.halvings >= 1, "a 200 GB pool cannot have been allocated");
    assert!(shrink.halvings <= PoolShrink::MAX_HALVINGS);
    assert!(conv.converged_at.is_some(), "the shrunk pools must still converge");
    // The GPU-vs-CPU budget of the other image tests.
    assert!(mean <= 0.01 && p95 <= 0.05, "FLIP {mean}/{p95}");
}
