//! The soak's shortened form for CI (`gigavoxels soak` is the long one: 1000 CPU frames per
//! built-in scene, 200 GPU frames per scene). Tiny pools and one tile of uploads per frame
//! along a path that orbits, dollies in and out, jumps inside and outside and ends still:
//! the cache invariants and "nothing current evicted" hold after every frame, no pixel is
//! NaN (CPU twin), the still end view converges to the preload's picture and resident memory stays
//! flat (`SceneSoak::verdict`: FLIP mean ≤ `soak::END_FLIP`, growth ≤ the pools' + `soak::MEMORY_BOUND`).

use gigavoxels::scene::builtin;
use gigavoxels::soak::{SceneSoak, soak_cpu, soak_gpu};

fn check(r: &SceneSoak) {
    println!("{r}");
    r.verdict().unwrap_or_else(|e| panic!("{e}"));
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
