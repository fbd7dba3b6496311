//! Larger than the RAM tier (issue 17, the CI size): the `scan` scene (the brain tiled
//! 2×2×2 with Perlin detail) baked by `gigavoxels import` into a real 512^3 store of 8-bit
//! samples, then drawn by `gigavoxels render` through the Bevy stages (lavapipe in CI) with
//! a 64 MiB RAM tier and small GPU pools. Both run as their own processes, so each reports
//! its own peak resident memory, which must stay within a stated bound.

use std::path::Path;
use std::process::Command;

use gigavoxels::cache::StreamingConfig;
use gigavoxels::scene::{ProducerDesc, StoreDesc, builtin};
use gigavoxels::structure::TreeLimits;

const MIB: u64 = 1 << 20;

fn gv(args: &[&str]) -> serde_json::Value {
    let out = Command::new(env!("CARGO_BIN_EXE_gigavoxels")).args(args).output().expect("running gigavoxels");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "gigavoxels {args:?} failed:\n{stdout}\n{}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_str(&stdout).unwrap_or_else(|e| panic!("gigavoxels {args:?}: no JSON report ({e}):\n{stdout}"))
}

fn mib(v: &serde_json::Value) -> f64 {
    v.as_u64().unwrap_or_else(|| panic!("{v} is not a byte count")) as f64 / MIB as f64
}

#[test]
fn a_512_cubed_store_renders_through_a_64_mib_ram_tier() {
    let dir = std::env::temp_dir().join(format!("gv-ooc-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let store = dir.join("scan512.zarr");
    // Level 5 of the scan scene: 512 voxels per axis.
    let r = gv(&["import", "--from-scene", "scan", "--level", "5", "--u8", "--out", store.to_str().unwrap()]);
    let (voxels, seconds) = (r["voxels"].as_u64().unwrap(), r["seconds"].as_f64().unwrap());
    println!(
        "import 512^3 u8: {seconds:.1} s ({:.1} Mvoxel/s), {} levels, {:.1} MiB on disk; peak RSS {:.0} MiB (buffers at most {:.0} MiB)",
        voxels as f64 / seconds / 1e6,
        r["levels"],
        mib(&r["store_bytes"]),
        mib(&r["peak_rss_bytes"]),
        mib(&r["buffer_bound_bytes"])
    );
    assert_eq!(voxels, 512u64.pow(3));
    // The import's buffers, plus the scan producer's own data (the brain's 256^3 f32 mip and
    // min/max pyramids, about 110 MiB) and 64 MiB of process.
    let bound = r["buffer_bound_bytes"].as_u64().unwrap() + 176 * MIB;
    assert!(r["peak_rss_bytes"].as_u64().unwrap() <= bound, "import peak RSS over {} MiB", bound / MIB);
    // The scene: the store in place of the scan, 64 MiB of RAM tier, 1024-brick pools.
    let mut desc = builtin::scene("scan").unwrap();
    desc.volumes[0].producer = ProducerDesc::Store(StoreDesc { path: store.clone(), ..StoreDesc::default() });
    desc.settings.width = 128;
    desc.settings.height = 128;
    let ram = 64 * MIB;
    desc.streaming = StreamingConfig { pool: TreeLimits { node_tiles: 1024, brick_slots: 1024 }, ram_tier_bytes: ram, ..StreamingConfig::default() };
    let scene = dir.join("scan512.ron");
    std::fs::write(&scene, ron::to_string(&desc).unwrap()).unwrap();
    let png = dir.join("scan512.png");
    let j = gv(&["render", "--scene", scene.to_str().unwrap(), "--out", png.to_str().unwrap(), "--max-frames", "300"]);
    let s = &j["streaming"];
    println!(
        "render 128² on {}: {} after {} frames; RAM tier {} hits, {} misses, {:.1} of 64 MiB; peak RSS {:.0} MiB",
        j["adapter"],
        s["converged"],
        s["frames_to_converge"],
        s["ram_tier"]["hits"],
        s["ram_tier"]["misses"],
        mib(&s["ram_tier"]["bytes"]),
        mib(&j["peak_rss_bytes"])
    );
    assert_eq!(s["converged"], "complete", "the store did not converge within 300 frames");
    assert!(s["ram_tier"]["bytes"].as_u64().unwrap() <= ram);
    assert!(s["ram_tier"]["misses"].as_u64().unwrap() > 0);
    // The renderer's process (Bevy, the driver's ~400 MiB on lavapipe), the tier, the pools'
    // CPU mirror and GPU copy (1024 bricks of 18^3 texels: 95 + 48 MiB): 1 GiB, where the
    // data takes 2 GiB decoded.
    let peak = j["peak_rss_bytes"].as_u64().unwrap();
    assert!(peak <= 1024 * MIB, "render peak RSS {} MiB over 1 GiB", peak / MIB);
    assert!(Path::new(&png).exists());
    let _ = std::fs::remove_dir_all(&dir);
}
