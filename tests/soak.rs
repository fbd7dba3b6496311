//! The soak's shortened form for CI (`gigavoxels soak` is the long one: 1000 CPU frames per
//! built-in scene, 200 GPU frames per scene). Tiny pools and one tile of uploads per frame
//! along a path that orbits, dollies in and out, jumps inside and outside and ends still:
//! the cache invariants and "nothing current evicted" hold after every frame, no pixel is
//! NaN (CPU twin), the still end view converges to the preload's picture (FLIP mean ≤
//! `soak::END_FLIP`), and resident memory stays within [`MEMORY_BOUND`] of its value after
//! the warm-up frames.

use gigavoxels::scene::builtin;
use gigavoxels::soak::{END_FLIP, SceneSoak, soak_cpu, soak_gpu};

/// Growth allowed from the end of the warm-up to the end of a scene's soak, beyond the CPU
/// mirror of the pools filling up (`SceneSoak::pool_bytes`): 32 MiB.
const MEMORY_BOUND: u64 = 32 << 20;

fn check(r: &SceneSoak) {
    let mib = |b: u64| b as f64 / (1u64 << 20) as f64;
    println!(
        "{}: {} frames, {} tiles evicted, {} produced, max {} bricks resident, end converged after {:?}, FLIP {:.4}/{:.4}, RSS {:.1} → {:.1} MiB (pools {:.1} MiB)",
        r.scene,
        r.frames,
        r.evicted,
        r.produced,
        r.max_resident_bricks,
        r.end_converged_after,
        r.end_flip.0,
        r.end_flip.1,
        mib(r.rss_start),
        mib(r.rss_end),
        mib(r.pool_bytes)
    );
    assert!(r.end_converged_after.is_some(), "{}: the still end view did not converge", r.scene);
    assert!(r.end_flip.0 <= END_FLIP, "{}: end picture vs preload FLIP mean {}", r.scene, r.end_flip.0);
    assert!(
        r.rss_end <= r.rss_start + r.pool_bytes + MEMORY_BOUND,
        "{}: resident memory {:.1} → {:.1} MiB (pools {:.1} MiB)",
        r.scene,
        mib(r.rss_start),
        mib(r.rss_end),
        mib(r.pool_bytes)
    );
}

#[test]
fn cpu_soak_over_every_builtin_scene() {
    let mut evicted = 0;
    for name in builtin::NAMES {
        let r = soak_cpu(name, 120, 32).unwrap_or_else(|e| panic!("{e}"));
        check(&r);
        evicted += r.evicted;
    }
    // The path must exercise the LRU, or the checks above prove little.
    assert!(evicted > 50, "only {evicted} tiles evicted over the path: the pools are not tiny");
}

#[test]
fn gpu_soak_default_cloud_and_menger() {
    let mut evicted = 0;
    for name in ["default", "cloud", "menger"] {
        let r = soak_gpu(name, 150, 32).unwrap_or_else(|e| panic!("{e}"));
        check(&r);
        evicted += r.evicted;
    }
    assert!(evicted > 20, "only {evicted} tiles evicted over the path: the pools are not tiny");
}
