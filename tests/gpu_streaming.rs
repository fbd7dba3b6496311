//! Streaming on the GPU (issue 4), on the system adapter (lavapipe in CI): from empty pools
//! the Bevy stages and the WGSL feedback converge to the preloaded picture for every
//! built-in scene; the compact list read back is a small fraction of raw node lists; an
//! opaque mesh wall keeps what is behind it from being produced (H15); pools smaller than
//! the working set stay within their caps without panicking.

mod common;

use bevy::prelude::*;
use common::flip;
use gigavoxels::cache::{FeedbackMode, StreamingConfig};
use gigavoxels::components::Residency;
use gigavoxels::headless::{GpuFrame, GpuOptions, HeadlessSession, render_gpu_opts};
use gigavoxels::reference::render::render_cpu;
use gigavoxels::scene::load::build_scene;
use gigavoxels::scene::{SceneDesc, builtin};
use gigavoxels::structure::TreeLimits;

const SIZE: u32 = 64;
/// Frames a still camera may take to converge on lavapipe (feedback arrives 2–3 frames late).
const MAX_FRAMES: u32 = 150;

fn small(name: &str, size: u32) -> SceneDesc {
    let mut d = builtin::scene(name).unwrap();
    d.settings.width = size;
    d.settings.height = size;
    d.streaming = StreamingConfig { pool: TreeLimits { node_tiles: 2048, brick_slots: 1024 }, ..StreamingConfig::default() };
    d
}

fn stream(desc: &SceneDesc, setup: impl FnOnce(&mut World)) -> GpuFrame {
    stream_with(desc, FeedbackMode::UsageStamps, setup)
}

fn stream_with(desc: &SceneDesc, feedback: FeedbackMode, setup: impl FnOnce(&mut World)) -> GpuFrame {
    let opts = GpuOptions { residency: Residency::Streaming(desc.streaming), max_frames: MAX_FRAMES, feedback, ..GpuOptions::default() };
    render_gpu_opts(desc, &opts, setup).expect("a GPU adapter (lavapipe in CI) and a streamed frame")
}

/// The preload's picture from the CPU twin, bricks rounded to the atlas's f16.
fn preload_cpu(desc: &SceneDesc) -> gigavoxels::reference::image::Image {
    let scene = build_scene(desc.clone(), std::path::Path::new(".")).unwrap();
    let volumes: Vec<_> = scene.volumes.into_iter().map(|v| v.with_gpu_bricks()).collect();
    render_cpu(&volumes, &scene.desc.camera, &scene.desc.settings).unwrap().0
}

#[test]
fn converges_to_preload_for_every_builtin() {
    for (name, mode) in builtin::NAMES.iter().flat_map(|n| [(n, FeedbackMode::UsageStamps), (n, FeedbackMode::NodeLists)]) {
        let desc = small(name, SIZE);
        let frame = stream_with(&desc, mode, |_| {});
        let (mean, p95) = flip(&preload_cpu(&desc), &frame.image);
        let produced: u64 = frame.stream.iter().map(|f| f.produced).sum();
        let last = frame.stream.last().unwrap();
        let max_up = frame.stream.iter().map(|f| f.upload_bytes).max().unwrap_or(0);
        let rb: Vec<u64> = frame.stream.iter().map(|f| f.readback_bytes).filter(|b| *b > 0).collect();
        println!(
            "{name} {mode:?} ({}): converged at feedback frame {:?} ({} frames run); FLIP vs preload {mean:.4}/{p95:.4}; produced {produced} bricks, resident {} bricks / {} nodes; max upload {max_up} B/frame; readback {}..{} B/frame",
            frame.adapter,
            frame.converged_at,
            frame.stream.len(),
            last.resident_bricks,
            last.resident_nodes,
            rb.iter().min().unwrap_or(&0),
            rb.iter().max().unwrap_or(&0)
        );
        assert!(frame.converged_at.is_some(), "{name}: still requesting after {MAX_FRAMES} frames");
        assert!(mean <= 0.01, "{name}: streamed picture differs from the preload: FLIP mean {mean}");
        // The twin of the same resident tree agrees too (what was uploaded is what was drawn).
        let resident: Vec<_> = frame.working_sets.iter().map(|v| v.clone().with_gpu_bricks()).collect();
        let (twin, _) = render_cpu(&resident, &desc.camera, &desc.settings).unwrap();
        let (tm, _) = flip(&twin, &frame.image);
        assert!(tm <= 0.01, "{name}: GPU and CPU twin of the resident tree differ: FLIP {tm}");
    }
}

/// Compaction: what is read back per frame is ≤ 1 % of the paper's raw node lists
/// (3 Rgba32Uint targets × 4 entries per pixel, 48 B/pixel) on the default scene at 128²
/// with usage stamps, whose picture matches the preload; node lists converge to it too, but
/// carry every ray's slice (deduplicated only against the left and upper neighbours), so
/// their list is longer: its fraction is reported.
#[test]
fn readback_is_a_small_fraction_of_raw_node_lists() {
    let size = 128;
    let mut desc = small("default", size);
    desc.streaming.pool.brick_slots = 2048; // the view needs 1346 bricks at 128²
    let frame = stream(&desc, |_| {});
    let raw = size as u64 * size as u64 * 48;
    let rb: Vec<u64> = frame.stream.iter().map(|f| f.readback_bytes).filter(|b| *b > 0).collect();
    let worst = *rb.iter().max().expect("feedback was read back");
    println!(
        "default {size}² usage stamps: readback {}..{worst} B/frame over {} readbacks; raw node lists {raw} B ({:.2} %)",
        rb.iter().min().unwrap(),
        rb.len(),
        100.0 * worst as f64 / raw as f64
    );
    assert!(frame.converged_at.is_some());
    assert!(worst * 100 <= raw, "readback {worst} B/frame is over 1 % of {raw} B");
    let reference = preload_cpu(&desc);
    let (mean, _) = flip(&reference, &frame.image);
    assert!(mean <= 0.01, "the 128² streamed picture differs from the preload: FLIP {mean}");
    let frame = stream_with(&desc, FeedbackMode::NodeLists, |_| {});
    let worst = frame.stream.iter().map(|f| f.readback_bytes).max().unwrap();
    let (lists_mean, _) = flip(&reference, &frame.image);
    println!(
        "default {size}² node lists: converged at {:?}, readback ≤ {worst} B/frame ({:.2} % of raw), FLIP vs preload {lists_mean:.4} (stamps {mean:.4})",
        frame.converged_at,
        100.0 * worst as f64 / raw as f64
    );
    assert!(frame.converged_at.is_some());
    assert!(lists_mean <= 0.01, "node lists at 128²: FLIP {lists_mean}");
    assert!(worst < raw, "the compacted node lists must be shorter than the raw lists");
}

/// H15: an opaque wall mesh in front of the cloud. The mesh reaches the depth buffer a frame
/// or two after the volume's root, and those first frames may ask for the root's children;
/// nothing after them may be produced, and the still camera requests nothing. With one level
/// per request (`chain_levels` 0) only the root and its children are resident; with chained
/// requests the first frames' request also chains what the camera's LOD would refine were
/// the wall not there — never more than the unobstructed view converges to. Deterministic
/// streaming: each frame waits for the tasks it started, so the chain's production ends in
/// the frames that asked for it whatever the machine's load (with the time budget it spread
/// over frames 3–5 in one run and 4–7 in another).
#[test]
fn mesh_wall_hides_what_is_behind_it() {
    let cloud = |chain_levels| {
        let mut desc = small("cloud", SIZE);
        desc.streaming.chain_levels = chain_levels;
        desc.streaming.deterministic = true;
        desc
    };
    let open = stream(&cloud(StreamingConfig::default().chain_levels), |_| {});
    let unobstructed = open.stream.last().unwrap().resident_bricks;
    for chain_levels in [0, StreamingConfig::default().chain_levels] {
        let desc = cloud(chain_levels);
        let frame = stream(&desc, |world| {
            let mesh = world.resource_mut::<Assets<Mesh>>().add(Cuboid::new(1.0, 1.0, 1.0));
            let grey =
                world.resource_mut::<Assets<StandardMaterial>>().add(StandardMaterial { base_color: Color::srgb(0.5, 0.5, 0.5), unlit: true, ..default() });
            // Between the camera (z = 2.2) and the cloud, covering the whole view.
            world.spawn((Mesh3d(mesh), MeshMaterial3d(grey), Transform::from_xyz(0.0, 0.3, 1.6).with_scale(Vec3::new(6.0, 6.0, 0.05))));
        });
        let last = frame.stream.last().unwrap();
        let producing: Vec<u64> = frame.stream.iter().filter(|f| f.produced > 0).map(|f| f.frame).collect();
        println!(
            "chain_levels {chain_levels}: behind the wall {} bricks, {} nodes resident ({unobstructed} bricks without it); converged at {:?}; frames that produced: {producing:?}",
            last.resident_bricks, last.resident_nodes, frame.converged_at
        );
        assert!(frame.converged_at.is_some());
        let bound = if chain_levels == 0 { 1 + 8 } else { unobstructed };
        assert!(last.resident_bricks <= bound, "chain_levels {chain_levels}: {} bricks resident behind the wall, over {bound}", last.resident_bricks);
        assert!(producing.iter().all(|f| *f <= 6), "production continued behind the wall: frames {producing:?}");
        assert!(frame.stream.iter().rev().take(3).all(|f| f.requests == 0));
    }
}

/// Issue 15: at most 10 frames to converge after a camera jump, over the bench's six views
/// of every bench scene at the quick bench's 96², one session from empty pools through the
/// views in the bench's order (`gigavoxels bench`). What is counted is the round trips:
/// `deterministic` streaming waits for the producer tasks each frame started, so the
/// producers' speed does not count (on this VM two cores shared with lavapipe's rasteriser;
/// the bench, which waits at most `produce_budget_ms` a frame, takes up to 25 frames at some
/// views here). The byte cap does: a view whose bricks take `U` frames of
/// `max_upload_bytes` may take `U − 1` more. Measured (llvmpipe, 96²), frames: overviews
/// 6–9; inside the volume 6–8, brain 11 (734 bricks, 5 frames of the cap); the LOD-transition
/// views 6–8, cloud 12 (968 bricks, 6 frames of the cap). Before every node a ray wants
/// subdivided was flagged (a ray asked for the first one only), the slab's inside view took
/// 22, the cloud's and the brain's 16; before instanced bricks were counted once against
/// the byte cap and the free room, the Menger LOD-transition views took 23–24.
#[test]
fn round_trips_converge_within_ten_frames_after_every_jump() {
    const MAX_JUMP_FRAMES: u64 = 10;
    let mut failures = Vec::new();
    for name in gigavoxels::bench::SCENES {
        let mut desc = builtin::scene(name).unwrap();
        desc.settings.width = 96;
        desc.settings.height = 96;
        desc.streaming.deterministic = true;
        let cap = desc.streaming.max_upload_bytes;
        let views = gigavoxels::bench::views::scene_views(&desc, std::path::Path::new(".")).unwrap();
        let opts = GpuOptions { residency: Residency::Streaming(desc.streaming), feedback: FeedbackMode::UsageStamps, ..GpuOptions::default() };
        let mut session = HeadlessSession::new(&views[0].apply(&desc), &opts, |_| {}).expect("a GPU adapter (lavapipe in CI)");
        let mut offset = views[0].offset;
        let mut report = Vec::new();
        for v in &views {
            let d = v.apply(&desc);
            if v.offset != offset {
                session.set_volumes(&d.volumes);
                offset = v.offset;
            }
            session.set_view(&d.camera, &d.settings, FeedbackMode::UsageStamps);
            let before = session.stream.len();
            let conv = session.converge(MAX_FRAMES).unwrap();
            let frames = &session.stream[before..];
            let produced: u64 = frames.iter().map(|f| f.produced).sum();
            let upload_frames = frames.iter().map(|f| f.upload_bytes).sum::<u64>().div_ceil(cap);
            let bound = MAX_JUMP_FRAMES + upload_frames.saturating_sub(1);
            if conv.converged_at.is_none() || u64::from(conv.frames) > bound {
                failures.push(format!("{name}/{}: {} frames, bound {bound} (converged: {})", v.name, conv.frames, conv.converged_at.is_some()));
            }
            report.push(format!("{} {} ({produced} bricks, {upload_frames} frames of the byte cap)", v.name, conv.frames));
        }
        println!("{name} ({}), frames to converge, deterministic: {}", session.adapter, report.join(", "));
    }
    assert!(failures.is_empty(), "over the bound: {failures:?}");
}

/// Fault F4 on the Bevy path: pools far smaller than the working set coarsen the cloud's
/// LOD (`cache::lod_control`, the scale sent to WGSL as `GpuVolume::lod_scale`) until what
/// the rays ask for fits; the stream then converges ("complete", not "pool_limited") on the
/// picture of a CPU preload whose LOD bias is the final scale (FLIP mean ≤ 0.01).
#[test]
fn f4_gpu_pools_too_small_coarsen_the_lod_until_the_view_fits() {
    let mut desc = small("cloud", SIZE);
    desc.streaming =
        StreamingConfig { pool: TreeLimits { node_tiles: 6, brick_slots: 41 }, max_requests: 4, max_upload_bytes: 512 << 10, ..StreamingConfig::default() };
    let opts = GpuOptions { residency: Residency::Streaming(desc.streaming), max_frames: 300, ..GpuOptions::default() };
    let frame = render_gpu_opts(&desc, &opts, |_| {}).expect("a GPU adapter");
    let last = frame.stream.last().unwrap();
    let refused: u64 = frame.stream.iter().map(|f| f.pool_full).sum();
    let mut coarse = desc.clone();
    coarse.settings.lod_bias *= last.lod_scale;
    let (mean, p95) = flip(&preload_cpu(&coarse), &frame.image);
    println!(
        "F4 GPU ({}): converged at {:?} (pool limited {:?}) after {} frames at LOD scale {:.3}, {refused} refused; FLIP vs the preload at bias {:.3}: {mean:.4}/{p95:.4}",
        frame.adapter,
        frame.converged_at,
        frame.pool_limited_at,
        frame.stream.len(),
        last.lod_scale,
        coarse.settings.lod_bias
    );
    assert!(refused > 0, "the small pools must refuse requests");
    assert!(frame.converged_at.is_some(), "the coarsened view must converge");
    assert!(last.lod_scale > 1.0 && last.lod_settled, "the LOD scale must rise and settle: {last:?}");
    assert!(mean <= 0.01, "the converged picture is not the preload at LOD bias {}: FLIP mean {mean}", coarse.settings.lod_bias);
}

/// Pools far smaller than the working set: no panic, uploads within the cap (beyond the
/// first insertion of a frame), residency within the pools, and a picture.
#[test]
fn small_pools_stay_within_caps() {
    let mut desc = small("cloud", SIZE);
    // The view needs 10 tiles and 73 bricks (see the convergence test): give it 6 and 41.
    desc.streaming =
        StreamingConfig { pool: TreeLimits { node_tiles: 6, brick_slots: 41 }, max_requests: 4, max_upload_bytes: 512 << 10, ..StreamingConfig::default() };
    let opts = GpuOptions { residency: Residency::Streaming(desc.streaming), max_frames: 40, ..GpuOptions::default() };
    let frame = render_gpu_opts(&desc, &opts, |_| {}).expect("a GPU adapter");
    let one_tile = 8 * 18u64.pow(3) * 8 + 2 * 8 * 8;
    for f in &frame.stream {
        assert!(
            f.upload_bytes <= (desc.streaming.max_upload_bytes.max(one_tile)).max(if f.frame <= 2 { u64::MAX } else { 0 }),
            "frame {}: {} B",
            f.frame,
            f.upload_bytes
        );
        assert!(f.resident_bricks <= 41 && f.resident_nodes <= 6 * 8);
    }
    let evicted: u64 = frame.stream.iter().map(|f| f.evicted).sum();
    let opaque = frame.image.pixels.iter().filter(|p| p[3] > 0.0).count();
    let last = frame.stream.last().unwrap();
    println!(
        "small pools: {evicted} tiles evicted over {} frames; resident {} bricks, {} nodes; converged {:?}",
        frame.stream.len(),
        last.resident_bricks,
        last.resident_nodes,
        frame.converged_at
    );
    assert!(opaque > 0);
    assert!(last.resident_nodes > 8, "the small pools must refine beyond the root");
    // No holes: the resident tree drawn by the CPU twin gives the same picture.
    let resident: Vec<_> = frame.working_sets.iter().map(|v| v.clone().with_gpu_bricks()).collect();
    let (twin, _) = render_cpu(&resident, &desc.camera, &desc.settings).unwrap();
    let (tm, _) = flip(&twin, &frame.image);
    assert!(tm <= 0.01, "GPU and the CPU twin of the resident tree differ: FLIP {tm}");
}

/// `gigavoxels render` streams by default and reports the per-frame counters and the frame
/// at which requests reached zero; `--exact` on the CPU reports its passes.
#[test]
fn cli_reports_streaming_counters() {
    let dir = std::env::temp_dir().join(format!("gv_cli_stream_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let run = |args: &[&str], name: &str| -> serde_json::Value {
        let json = dir.join(format!("{name}.json"));
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_gigavoxels"))
            .args(["render", "--scene", "cloud", "--width", "32", "--height", "32", "--out"])
            .arg(dir.join(format!("{name}.png")))
            .args(args)
            .arg("--stats")
            .arg(&json)
            .output()
            .unwrap();
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap()
    };
    for feedback in ["usage-stamps", "node-lists"] {
        let stats = run(&["--feedback", feedback], feedback);
        let s = &stats["streaming"];
        assert!(s["frames_to_converge"].as_u64().is_some(), "{feedback}: no convergence frame: {s}");
        let frames = s["per_frame"].as_array().unwrap();
        for key in ["requests", "produced", "evicted", "upload_bytes", "readback_bytes", "resident_nodes", "resident_bricks"] {
            assert!(frames.iter().all(|f| f[key].is_u64()), "{feedback}: per-frame {key} missing");
        }
        assert!(frames.iter().map(|f| f["produced"].as_u64().unwrap()).sum::<u64>() > 0);
        assert!(frames.iter().any(|f| f["readback_bytes"].as_u64().unwrap() > 0));
    }
    let exact = run(&["--renderer", "cpu", "--exact"], "exact");
    assert!(exact["streaming"]["passes"].as_u64().unwrap() >= 2, "{exact}");
    std::fs::remove_dir_all(&dir).ok();
}

/// The exact mode on the GPU (paper §5.3): rays stop where data is missing and resume there
/// in later passes; the finished picture equals the preload's, and the first passes show
/// rays stopped (not coarser data).
#[test]
fn exact_mode_gives_the_preloaded_image() {
    for name in ["cloud", "default"] {
        let mut desc = small(name, SIZE);
        desc.streaming.exact = true;
        let frame = stream(&desc, |_| {});
        let (mean, p95) = flip(&preload_cpu(&desc), &frame.image);
        println!("{name}: exact mode converged at {:?} ({} passes), FLIP vs preload {mean:.4}/{p95:.4}", frame.converged_at, frame.stream.len());
        assert!(frame.converged_at.is_some());
        assert!(frame.stream.iter().all(|f| f.exact), "{name}: the exact mode gave way");
        assert!(mean <= 0.01, "{name}: exact-mode picture differs from the preload: FLIP {mean}");
    }
    // After one frame rays are still stopped on missing data: its feedback has not come back
    // (it is 2–3 frames late), so only the root is resident and the picture is not yet the
    // finished one. After 3 frames the cloud's whole view can be resident (every node a ray
    // wants is requested at once, and chained): CI measured 0 pixels differing then.
    let mut desc = small("cloud", SIZE);
    desc.streaming.exact = true;
    let opts = GpuOptions { residency: Residency::Streaming(desc.streaming), max_frames: 1, ..GpuOptions::default() };
    let early = render_gpu_opts(&desc, &opts, |_| {}).unwrap();
    let finished = preload_cpu(&desc);
    let lum = |p: &[f32; 4]| p[0] + p[1] + p[2];
    // A stopped ray misses the light of the missing node and beyond, and adds none: over the dark
    // background every pixel that differs is darker (measured: 774 darker, 0 brighter of
    // 4096). Coarser data instead, the non-exact mode's first frame, differs both ways
    // (301 darker, 330 brighter).
    let darker = early.image.pixels.iter().zip(&finished.pixels).filter(|(e, f)| lum(e) < lum(f) - 0.05).count();
    let brighter = early.image.pixels.iter().zip(&finished.pixels).filter(|(e, f)| lum(e) > lum(f) + 0.05).count();
    println!("exact mode after 1 frame: {darker} pixels darker, {brighter} brighter than the finished picture");
    assert!(darker > 100, "after one frame rays must still be stopped on missing data");
    assert_eq!(brighter, 0, "a stopped ray showed light the finished picture does not have (coarser data?)");
}

/// `StreamingConfig::gpu_producers`: the noise cloud's bricks are written into the atlas by
/// the compute shader instead of being filled on the CPU and uploaded. The kernel's bricks
/// are the CPU's bits, so the streamed picture is the same picture, pixel for pixel, while
/// the bytes sent per frame drop to the nodes and the 48-byte jobs: at least 90 % of the
/// voxel bytes of the kernel volumes' bricks are saved (the default scene's sponge has no
/// kernel: its bricks are sent in both runs). Both runs are
/// `deterministic`: otherwise the frame a tile lands in, and so its atlas slot, follows the
/// producer threads' timing, and the slot alone moved one pixel of the default scene.
#[test]
fn gpu_produced_bricks_give_the_same_picture() {
    gpu_producers_keep_the_picture(&["cloud", "default"]);
}

/// The same for the hypertexture kernel: a union of balls (the cumulus) and a mesh's
/// distance grid in a storage buffer (the bunny, its 64³ grid uploaded once).
#[test]
fn gpu_produced_hypertexture_bricks_give_the_same_picture() {
    gpu_producers_keep_the_picture(&["cumulus", "bunny"]);
}

fn gpu_producers_keep_the_picture(names: &[&str]) {
    for &name in names {
        let mut cpu_desc = small(name, SIZE);
        cpu_desc.streaming.deterministic = true;
        let gpu_desc = SceneDesc { streaming: StreamingConfig { gpu_producers: true, ..cpu_desc.streaming }, ..cpu_desc.clone() };
        let cpu = stream_with(&cpu_desc, FeedbackMode::UsageStamps, |_| {});
        let gpu = stream_with(&gpu_desc, FeedbackMode::UsageStamps, |_| {});
        let bytes = |f: &GpuFrame| f.stream.iter().map(|s| s.upload_bytes).sum::<u64>();
        let produced = |f: &GpuFrame| f.stream.iter().map(|s| s.produced).sum::<u64>();
        let differing = cpu.image.pixels.iter().zip(&gpu.image.pixels).filter(|(a, b)| a != b).count();
        let max_diff = cpu.image.pixels.iter().zip(&gpu.image.pixels).flat_map(|(a, b)| (0..4).map(move |c| (a[c] - b[c]).abs())).fold(0.0f32, f32::max);
        println!(
            "{name} ({}): CPU-produced {} bricks, {} B uploaded; GPU-produced {} bricks, {} B uploaded ({:.1} %); converged at {:?} / {:?}; {differing} pixels differ (max {max_diff:.2e})",
            gpu.adapter,
            produced(&cpu),
            bytes(&cpu),
            produced(&gpu),
            bytes(&gpu),
            100.0 * bytes(&gpu) as f64 / bytes(&cpu) as f64,
            cpu.converged_at,
            gpu.converged_at
        );
        assert!(cpu.converged_at.is_some() && gpu.converged_at.is_some(), "{name}: both must converge");
        assert_eq!(differing, 0, "{name}: GPU-produced bricks changed the picture");
        // The voxels of the bricks a kernel made (counted where the CPU run left them
        // resident) are not sent; the rest (nodes, jobs, a CPU-produced volume's bricks:
        // the default scene's sponge, 5.1 MB of its 6.8) is the same in both runs.
        let kernel_bytes: u64 = cpu
            .working_sets
            .iter()
            .filter(|v| v.producer.gpu_kernel().is_some())
            .map(|v| {
                let slots: std::collections::HashSet<u32> = v.tree.nodes.nodes().iter().filter_map(|n| n.brick_slot()).collect();
                slots.len() as u64 * (v.tree.info.brick_side() as u64).pow(3) * 8
            })
            .sum();
        let saved = bytes(&cpu).saturating_sub(bytes(&gpu));
        println!("{name}: {saved} B saved, the kernel volumes' resident bricks hold {kernel_bytes} B");
        assert!(kernel_bytes > 0 && saved * 10 >= kernel_bytes * 9, "{name}: the GPU producer saved {saved} B of the {kernel_bytes} B its bricks hold");
    }
}
