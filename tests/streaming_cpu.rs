//! The streaming loop's CPU twin (issue 4): from empty pools (root only) the rays' feedback
//! converges to the preloaded picture, a still camera stops requesting, pools smaller than
//! the working set give a coarser picture without holes and recover, an opaque wall hides
//! what is behind it from production (H15), and the exact mode gives the preloaded image.

mod common;

use std::path::Path;

use common::flip;
use gigavoxels::cache::stream::{render_exact, stream_cpu};
use gigavoxels::cache::{FeedbackMode, StreamingConfig};
use gigavoxels::production::noise::NoiseCloud;
use gigavoxels::production::shapes::{Geometry, Shape};
use gigavoxels::reference::render::render_cpu;
use gigavoxels::scene::load::{build_scene, stream_scene};
use gigavoxels::scene::{ProducerDesc, SceneDesc, VolumeDesc, builtin};
use gigavoxels::structure::TreeLimits;

const SIZE: u32 = 48;
/// Frames a still camera may take to converge at SIZE² with 2 frames of feedback latency.
const MAX_FRAMES: u32 = 40;

fn small(name: &str) -> SceneDesc {
    let mut d = builtin::scene(name).unwrap();
    d.settings.width = SIZE;
    d.settings.height = SIZE;
    d.streaming = StreamingConfig { pool: TreeLimits { node_tiles: 4096, brick_slots: 4096 }, ..StreamingConfig::default() };
    d
}

fn preload_image(desc: &SceneDesc) -> gigavoxels::reference::image::Image {
    let scene = build_scene(desc.clone(), Path::new(".")).unwrap();
    render_cpu(&scene.volumes, &scene.desc.camera, &scene.desc.settings).unwrap().0
}

/// Every built-in scene converges from empty pools to the preloaded picture within
/// MAX_FRAMES in both feedback modes, then requests nothing more.
#[test]
fn converges_to_preload_for_every_builtin() {
    for (name, mode) in builtin::NAMES.iter().flat_map(|n| [(n, FeedbackMode::UsageStamps), (n, FeedbackMode::NodeLists)]) {
        let desc = small(name);
        let reference = preload_image(&desc);
        let mut volumes = stream_scene(&desc, Path::new(".")).unwrap();
        let (image, frames) = stream_cpu(&mut volumes, &desc.camera, &desc.settings, &desc.streaming, mode, MAX_FRAMES, 2);
        // Converged: the first feedback frame after which no frame requests anything.
        let converged = frames.iter().rposition(|f| f.requests > 0).map_or(Some(frames[0].frame), |i| frames.get(i + 1).map(|f| f.frame));
        let (mean, p95) = flip(&reference, &image);
        let produced: u64 = frames.iter().map(|f| f.produced).sum();
        let last = frames.last().unwrap();
        println!(
            "{name} {mode:?}: requests reached 0 at frame {converged:?}; FLIP {mean:.4}/{p95:.4}; produced {produced} bricks, resident {} bricks / {} nodes; max upload {} B/frame",
            last.resident_bricks,
            last.resident_nodes,
            frames.iter().map(|f| f.upload_bytes).max().unwrap()
        );
        assert!(converged.is_some(), "{name}: still requesting after {MAX_FRAMES} frames");
        assert!(mean <= 0.01, "{name}: converged picture differs from the preload: FLIP mean {mean}");
        assert!(frames.iter().rev().take(3).all(|f| f.requests == 0), "{name}: a still camera must reach 0 requests per frame");
        for v in &volumes {
            v.cache.check().unwrap();
        }
    }
}

/// Streams a still camera in chunks of 10 frames (feedback 1 frame late) until the rays ask
/// for nothing and the LOD controller has settled (3 quiet frames), at most `max` frames.
/// Returns the picture, the frames it took (None: not settled) and the last frame's counters.
fn settle(
    volumes: &mut [gigavoxels::cache::StreamedVolume],
    desc: &SceneDesc,
    max: u32,
) -> (gigavoxels::reference::image::Image, Option<u32>, gigavoxels::cache::StreamFrame) {
    let mut taken = 0;
    loop {
        let (image, frames) = stream_cpu(volumes, &desc.camera, &desc.settings, &desc.streaming, FeedbackMode::UsageStamps, 10, 1);
        taken += 10;
        let last = *frames.last().unwrap();
        if frames.iter().rev().take(3).all(|f| f.requests == 0 && f.produced == 0 && f.lod_settled) {
            return (image, Some(taken), last);
        }
        if taken >= max {
            return (image, None, last);
        }
    }
}

/// Fault F4 (testing.md): pools far smaller than the working set (4 node tiles and 25
/// bricks, where the view needs 6 tiles at 48²). Nothing current is evicted, the extra
/// requests are deferred, and the LOD controller (`cache::lod_control`) coarsens the cloud
/// until what the rays ask for fits: the stream settles (no requests, a final scale > 1) on
/// the picture of a preload whose camera LOD bias is that scale (FLIP mean ≤ 0.01) — coarser,
/// with no holes. Backing away, the scale walks back to 1 and the full picture returns.
#[test]
fn f4_working_set_larger_than_the_pools_coarsens_until_it_fits() {
    let mut desc = small("cloud");
    desc.streaming =
        StreamingConfig { pool: TreeLimits { node_tiles: 4, brick_slots: 25 }, max_requests: 4, max_upload_bytes: 512 << 10, ..StreamingConfig::default() };
    let mut volumes = stream_scene(&desc, Path::new(".")).unwrap();
    let (image, settled, last) = settle(&mut volumes, &desc, 300);
    let scale = volumes[0].lod.scale();
    let mut coarse = desc.clone();
    coarse.settings.lod_bias *= scale;
    let (mean, p95) = flip(&preload_image(&coarse), &image);
    let (full, _) = flip(&preload_image(&desc), &image);
    println!(
        "F4: settled after {settled:?} frames at LOD scale {scale:.3} ({} bricks resident of 25, {} refused in all); FLIP vs the preload at bias {:.3}: {mean:.4}/{p95:.4}, vs the camera's LOD {full:.4}",
        last.resident_bricks, volumes[0].cache.counters.pool_full, coarse.settings.lod_bias
    );
    assert!(settled.is_some(), "the controller did not settle within 300 frames");
    assert!(scale > 1.0, "a working set larger than the pools must coarsen the LOD");
    assert!(volumes[0].cache.counters.pool_full > 0, "the small pools must have refused requests");
    assert!(mean <= 0.01, "the settled picture is not the preload at LOD bias {scale}: FLIP mean {mean}");
    volumes[0].cache.check().unwrap();
    // Back away: the view fits at the camera's LOD again.
    let mut far = desc.clone();
    far.camera.position = [0.0, 1.2, 8.8];
    let (image, settled, _) = settle(&mut volumes, &far, 300);
    let (mean, _) = flip(&preload_image(&far), &image);
    println!("F4 backed away: settled after {settled:?} frames at LOD scale {}; FLIP vs the preload {mean:.4}", volumes[0].lod.scale());
    assert!(settled.is_some() && volumes[0].lod.scale() == 1.0, "backing away must bring the LOD scale back to 1");
    assert!(mean <= 0.01, "did not recover after backing away: FLIP {mean}");
}

/// Pools far smaller than the working set (4 of the 6 tiles the view needs at 48²): no panic,
/// invariants hold, every frame's upload within its cap, the picture coarser but never with
/// holes; backing the camera away recovers the full picture (the LOD scale walking back to 1,
/// 13 frames a step, hence up to 100 frames).
#[test]
fn small_pools_degrade_and_recover() {
    let mut desc = small("cloud");
    desc.streaming =
        StreamingConfig { pool: TreeLimits { node_tiles: 4, brick_slots: 25 }, max_requests: 4, max_upload_bytes: 512 << 10, ..StreamingConfig::default() };
    // One tile of the cloud (8 bricks of 18^3 f16 texels plus two node tiles): the most a
    // frame may upload beyond the cap, since the first insertion of a frame always goes.
    let one_tile = 8 * 18u64.pow(3) * 8 + 2 * 8 * 8;
    let reference = preload_image(&desc);
    let mut volumes = stream_scene(&desc, Path::new(".")).unwrap();
    let root_only = {
        let v = volumes.clone();
        let inst: Vec<_> = v.iter().map(|v| v.instance()).collect();
        render_cpu(&inst, &desc.camera, &desc.settings).unwrap().0
    };
    let (image, frames) = stream_cpu(&mut volumes, &desc.camera, &desc.settings, &desc.streaming, FeedbackMode::UsageStamps, 30, 1);
    for f in &frames {
        assert!(f.upload_bytes <= desc.streaming.max_upload_bytes.max(one_tile), "frame {}: {} B uploaded over the cap", f.frame, f.upload_bytes);
        assert!(f.resident_bricks <= 25);
    }
    volumes[0].cache.check().unwrap();
    let (mean_small, _) = flip(&reference, &image);
    let (mean_root, _) = flip(&reference, &root_only);
    println!("small pools: FLIP {mean_small:.4} vs preload (root only: {mean_root:.4}), evicted {} tiles", frames.iter().map(|f| f.evicted).sum::<u64>());
    assert!(mean_small < mean_root, "the small pools must refine beyond the root");
    // No holes: every brick pointer of the resident tree names a resident slot, every
    // resident tile hangs under a resident parent (rays only ever meet resident data).
    volumes[0].cache.check().unwrap();
    // Back away: the view needs fewer bricks and the small pools converge to its preload.
    let mut far = desc.clone();
    far.camera.position = [0.0, 1.2, 8.8];
    let far_reference = preload_image(&far);
    let (image, frames) = stream_cpu(&mut volumes, &far.camera, &far.settings, &far.streaming, FeedbackMode::UsageStamps, 100, 1);
    let (mean, _) = flip(&far_reference, &image);
    println!("backed away: FLIP {mean:.4}, requests in the last frame {}", frames.last().unwrap().requests);
    assert!(mean <= 0.01, "did not recover after backing away: FLIP {mean}");
    volumes[0].cache.check().unwrap();
    // Close up on another side: the full pools must evict what this view does not use.
    let mut side = desc.clone();
    side.camera.position = [0.45, 0.0, 0.75];
    side.camera.look_at = [0.45, 0.0, 0.0];
    let (_, frames) = stream_cpu(&mut volumes, &side.camera, &side.settings, &side.streaming, FeedbackMode::UsageStamps, 20, 1);
    let evicted: u64 = frames.iter().map(|f| f.evicted).sum();
    println!("close up on the side: {evicted} tiles evicted, {} refused (pools full of current data)", frames.iter().map(|f| f.pool_full).sum::<u64>());
    assert!(evicted > 0, "a new view with full pools must evict");
    volumes[0].cache.check().unwrap();
}

/// H15: an opaque slab in front of a cloud. After convergence nothing behind the slab is
/// resident beyond the root's tile, and a still camera makes no requests.
#[test]
fn wall_hides_what_is_behind_it() {
    let mut desc = small("cloud");
    desc.camera.position = [0.0, 0.0, 3.0];
    desc.camera.look_at = [0.0, 0.0, 0.0];
    let wall = Shape { geometry: Geometry::Slab { axis: 2, lo: 0.4, hi: 0.6 }, sigma: 400.0, colour: [0.8, 0.8, 0.8], ..Shape::default() };
    // The wall covers the whole view of the cloud.
    desc.volumes.push(VolumeDesc { producer: ProducerDesc::Shape(wall), translation: [0.0, 0.0, 1.5], scale: [4.0, 4.0, 0.5], ..VolumeDesc::default() });
    let mut volumes = stream_scene(&desc, Path::new(".")).unwrap();
    let (_, frames) = stream_cpu(&mut volumes, &desc.camera, &desc.settings, &desc.streaming, FeedbackMode::UsageStamps, MAX_FRAMES, 2);
    assert!(frames.iter().rev().take(3).all(|f| f.requests == 0), "a still camera must reach 0 requests: {:?}", frames.last());
    let cloud = &volumes[0].cache;
    println!(
        "behind the wall: {} tiles, {} bricks resident; the wall: {} bricks",
        cloud.resident_tiles(),
        cloud.resident_bricks(),
        volumes[1].cache.resident_bricks()
    );
    assert_eq!(cloud.resident_tiles(), 1, "nothing behind the wall may be refined");
    assert_eq!(cloud.resident_bricks(), 1, "only the cloud's root brick (pinned) may be resident");
}

/// The exact mode (§5.3): rays stop on missing data and resume after it is produced; the
/// frame equals the preloaded render.
#[test]
fn exact_mode_gives_the_preloaded_image() {
    for name in ["cloud", "default", "brain"] {
        let desc = small(name);
        let reference = preload_image(&desc);
        let mut volumes = stream_scene(&desc, Path::new(".")).unwrap();
        let (image, passes) = render_exact(&mut volumes, &desc.camera, &desc.settings, 64);
        let (mean, p95) = flip(&reference, &image);
        let worst = image.pixels.iter().zip(&reference.pixels).map(|(a, b)| (0..3).map(|c| (a[c] - b[c]).abs()).fold(0.0f32, f32::max)).fold(0.0f32, f32::max);
        println!("{name}: exact mode in {passes} passes, FLIP {mean:.5}/{p95:.5}, worst |Δ| {worst:.2e}");
        assert!(mean <= 0.002, "{name}: exact-mode image differs from the preload: FLIP {mean}");
    }
}

/// Chained requests (issue 15, `StreamingConfig::chain_levels`): the children of a tile a ray
/// asked for that the camera's LOD refines are requested at once, so a still camera starting
/// from empty pools converges in fewer feedback round trips, to the same picture (what is
/// chained beyond the rays' needs is never drawn: at convergence every ray stops by its LOD).
#[test]
fn chained_requests_converge_sooner_to_the_same_picture() {
    for name in ["sphere", "cloud", "default"] {
        let mut runs = Vec::new();
        for levels in [0, 2] {
            let mut desc = small(name);
            desc.streaming.chain_levels = levels;
            // No time budget: a frame produces all it takes (a frame over budget drops its
            // leftover guesses, which would make this depend on the machine's speed).
            desc.streaming.deterministic = true;
            let mut volumes = stream_scene(&desc, Path::new(".")).unwrap();
            let (image, frames) = stream_cpu(&mut volumes, &desc.camera, &desc.settings, &desc.streaming, FeedbackMode::UsageStamps, MAX_FRAMES, 2);
            let converged = frames.iter().rposition(|f| f.requests > 0 || f.produced > 0).and_then(|i| frames.get(i + 1).map(|f| f.frame));
            let produced: u64 = frames.iter().map(|f| f.produced).sum();
            for v in &volumes {
                v.cache.check().unwrap();
            }
            runs.push((image, converged, produced));
        }
        let ((plain, f0, p0), (chained, f2, p2)) = (&runs[0], &runs[1]);
        let (mean, _) = flip(plain, chained);
        let diff = plain.pixels.iter().zip(&chained.pixels).map(|(a, b)| (0..4).map(|c| (a[c] - b[c]).abs()).fold(0f32, f32::max)).fold(0f32, f32::max);
        println!(
            "{name}: converged at frame {f0:?} → {f2:?} with 2 chained levels; bricks produced {p0} → {p2}; largest pixel difference {diff:.2e}, FLIP {mean:.5}"
        );
        let (f0, f2) = (f0.expect("converges unchained"), f2.expect("converges chained"));
        assert!(f2 < f0, "{name}: chaining must converge sooner ({f2} vs {f0} frames)");
        assert!(diff <= 1e-6, "{name}: the chained stream converged to another picture (largest difference {diff})");
        // What is chained beyond the rays' needs: measured none here (120, 40, 72 bricks both ways).
        assert!(*p2 as f64 <= *p0 as f64 * 1.1, "{name}: chaining produced {p2} bricks where the rays' own requests made {p0}");
    }
}

/// Node lists (paper §6.1.1): a ray reports at most LIST_LEN uses a frame, a 2×2 package
/// 4·LIST_LEN; the window of uses shifts every 4 frames over LIST_WINDOWS, so within
/// 4·LIST_WINDOWS frames every node among the first 4·LIST_LEN·LIST_WINDOWS visits of every
/// ray is reported — before, visits past the first 48 of a package never were.
#[test]
fn node_lists_report_later_visits_in_later_frames() {
    use gigavoxels::cache::stream::render_with_feedback;
    use gigavoxels::cache::{LIST_LEN, LIST_WINDOWS};
    use gigavoxels::reference::render::{for_each_pixel, trace_volume, volume_hits};
    use std::sync::Mutex;
    // A thin cloud refined to 64 leaves a side: rays cross more than 4·LIST_LEN nodes.
    let mut desc = small("cloud");
    let thin = NoiseCloud { m: 4, max_level: 6, octaves: 2, sigma: 0.5, ..NoiseCloud::default() };
    desc.volumes[0].producer = ProducerDesc::Noise(thin);
    (desc.settings.width, desc.settings.height, desc.settings.lod_bias) = (16, 16, 0.4);
    desc.camera.fov_y_degrees = 2.0;
    let scene = build_scene(desc.clone(), Path::new(".")).unwrap();
    let (frame, settings) = (desc.camera.frame().unwrap(), &desc.settings);
    let visits: Vec<Mutex<Vec<(usize, u32)>>> = (0..settings.width * settings.height).map(|_| Mutex::new(Vec::new())).collect();
    for_each_pixel(&frame, settings, |pixel, ray| {
        let mut acc = gigavoxels::reference::raycast::Accum::default();
        let mut stats = gigavoxels::reference::raycast::RayStats::default();
        let mut list = visits[pixel as usize].lock().unwrap();
        for hit in volume_hits(&scene.volumes, ray, settings.lod_bias) {
            trace_volume(&scene.volumes[hit.volume], &hit.ray, -ray.dir, settings, &mut acc, &mut stats, |v| {
                list.push((hit.volume, v.index));
                true
            });
            if 1.0 - acc.transmittance >= settings.opacity_threshold {
                break;
            }
        }
        (acc, stats)
    });
    let visits: Vec<Vec<(usize, u32)>> = visits.into_iter().map(|m| m.into_inner().unwrap()).collect();
    let frames = 4 * LIST_WINDOWS as u64;
    let mut reported: Vec<std::collections::BTreeSet<u32>> = vec![Default::default(); scene.volumes.len()];
    for f in 0..frames {
        let (_, fb, ..) = render_with_feedback(&scene.volumes, &frame, settings, FeedbackMode::NodeLists, f);
        for (r, v) in reported.iter_mut().zip(&fb) {
            assert!(v.requests.is_empty(), "the preloaded tree is refined to the camera's LOD: no requests");
            r.extend(&v.nodes);
        }
    }
    let first = 4 * LIST_LEN as usize;
    let covered = first * LIST_WINDOWS as usize;
    let later: usize = visits.iter().map(|v| v.len().clamp(first, covered) - first).sum();
    let longest = visits.iter().map(Vec::len).max().unwrap();
    println!(
        "longest ray {longest} visits; {later} visits past the first {first} of a ray; {} nodes reported in {frames} frames",
        reported.iter().map(|r| r.len()).sum::<usize>()
    );
    assert!(later > 0, "the view must have rays of more than {first} visits (longest {longest})");
    for (p, v) in visits.iter().enumerate() {
        for (k, &(vol, index)) in v.iter().take(covered).enumerate() {
            assert!(reported[vol].contains(&index), "pixel {p}: visit {k} (volume {vol} node {index}) was never reported in {frames} frames");
        }
    }
}
