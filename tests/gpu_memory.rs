//! A headless app drawing volumes runs for hours in a game: its resident memory must not grow
//! per frame. The default scene streams at 64² on the system adapter (lavapipe in CI); the
//! resident set after 300 frames must be within [`GROWTH_BOUND`] of its value after 30
//! (warm-up: pipelines compiled, pools allocated, the working set streamed in).

use gigavoxels::bench::metrics::rss_bytes;
use gigavoxels::cache::FeedbackMode;
use gigavoxels::components::Residency;
use gigavoxels::headless::{GpuOptions, HeadlessSession};
use gigavoxels::scene::builtin;

/// Allowed growth from frame 30 to frame 300: 24 MiB, ≈ 90 KiB per frame. Mesa 22.3.6's
/// lavapipe grew by about 5 MB per frame here (a compiled shader variant per draw); a leak
/// of ours of one brick or one bind group per frame would also exceed it.
const GROWTH_BOUND: u64 = 24 << 20;

#[test]
fn resident_memory_is_flat_over_300_frames() {
    let mut desc = builtin::scene("default").expect("built-in default scene");
    desc.settings.width = 64;
    desc.settings.height = 64;
    let opts = GpuOptions { residency: Residency::Streaming(desc.streaming.clone()), feedback: FeedbackMode::UsageStamps, ..Default::default() };
    let mut session = HeadlessSession::new(&desc, &opts, |_| {}).expect("a GPU adapter (lavapipe: WGPU_BACKEND=vulkan)");
    let mut at = Vec::new();
    for frame in 1..=300u32 {
        session.step().expect("frame");
        if frame == 30 || frame % 90 == 0 || frame == 300 {
            at.push((frame, rss_bytes().expect("the resident set (/proc/self/statm)")));
        }
    }
    let (r30, r300) = (at[0].1, at.last().unwrap().1);
    let mib = |b: u64| b as f64 / (1 << 20) as f64;
    println!(
        "{}: resident {}; {:+.1} MiB from frame 30 to 300 ({:+.1} KiB/frame)",
        session.adapter,
        at.iter().map(|(f, r)| format!("{:.1} MiB at {f}", mib(*r))).collect::<Vec<_>>().join(", "),
        mib(r300) - mib(r30),
        (r300 as f64 - r30 as f64) / 270.0 / 1024.0
    );
    assert!(r300 <= r30 + GROWTH_BOUND, "resident memory grew from {:.1} MiB to {:.1} MiB over 270 frames", mib(r30), mib(r300));
}
