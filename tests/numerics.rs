//! T0: the hard numerical cases of testing.md on the CPU mirror — H1 (zero direction
//! components), H3 (faces, edges, corners; 10^5 rays to level 16), H4 (kd-restart progress), H5 (deep levels and
//! the precision cliff), H6 (camera inside), H13 (NaN/Inf input).

mod common;

use std::collections::HashSet;

use bevy::math::{DVec3, Vec3};
use common::{Rng, parallel_ray, trace, tree};
use gigavoxels::production::shapes::{Geometry, Shape};
use gigavoxels::reference::raycast::{LocalRay, MIN_DIR, Visit, unit_box_interval};
use gigavoxels::structure::addressing::cells_per_axis;
use gigavoxels::structure::{NodeKey, UpToLevel, VolumeTree};

/// Every node a brick, down to `depth` (uniform cube, M = 2: cheap bricks).
fn dense(n: u32, depth: u32) -> VolumeTree {
    let cube = Shape { geometry: Geometry::Slab { axis: 2, lo: 0.0, hi: 1.0 }, sigma: 1e-3, n, m: 2, max_level: depth, force_bricks: true, ..Shape::default() };
    tree(&cube, &UpToLevel(depth))
}

/// A tree refined only near `q`: nodes within `k` of their own cells from `q` get children.
fn refined_near(shape: &Shape, q: DVec3, k: f64) -> VolumeTree {
    let n = shape.n;
    let policy = move |key: NodeKey| {
        let lo = DVec3::from(key.min_corner(n));
        let s = key.size(n);
        let d = (q - q.clamp(lo, lo + DVec3::splat(s))).length();
        d <= k * s
    };
    tree(shape, &policy)
}

fn bits(v: &[Visit]) -> Vec<(NodeKey, u32, u32)> {
    v.iter().map(|v| (v.key, v.t0.to_bits(), v.t1.to_bits())).collect()
}

#[test]
fn h1_zero_and_tiny_direction_components_give_identical_traversals() {
    // Off-plane origins: all nine variants of the "zero" component clamp to ±2^-23 and must
    // give bitwise-equal node sequences and t lists, with no NaN.
    let t = dense(2, 3);
    let zeros = [0.0f32, -0.0, 1e-9, -1e-9, 2f32.powi(-24), -(2f32.powi(-24)), 2f32.powi(-30), -(2f32.powi(-30)), MIN_DIR * 0.5];
    let mut rng = Rng(11);
    for _ in 0..200 {
        let axis = rng.below(3) as usize;
        let sign = if rng.below(2) == 0 { 1.0 } else { -1.0 };
        let mut origin = Vec3::new(0.05 + 0.9 * rng.f32(), 0.05 + 0.9 * rng.f32(), 0.05 + 0.9 * rng.f32());
        origin[axis] = if sign > 0.0 { -0.25 } else { 1.25 };
        let mut reference = None;
        for &z0 in &zeros {
            for &z1 in &zeros {
                let mut d = Vec3::ZERO;
                d[axis] = sign;
                d[(axis + 1) % 3] = z0;
                d[(axis + 2) % 3] = z1;
                let ray = parallel_ray(origin, d);
                let (acc, stats, visits, _) = trace(&t, &ray, 0.5, 1.0);
                assert!(acc.colour.is_finite() && acc.transmittance.is_finite());
                assert_eq!(stats.cap_hits, 0);
                assert_eq!(visits.len(), 8, "one axis-aligned ray crosses 8 leaves at level 3");
                let b = bits(&visits);
                match &reference {
                    None => reference = Some(b),
                    Some(r) => assert_eq!(r, &b, "direction {d:?}"),
                }
            }
        }
    }
}

/// The ray's direction as the traversal sees it (H1): every component of magnitude below
/// `MIN_DIR` clamped to ±`MIN_DIR`, the side decided by `d < 0` (so ±0 moves up).
fn effective_dir(d: Vec3) -> DVec3 {
    DVec3::from_array(d.to_array().map(|x| if x < 0.0 { x.min(-MIN_DIR) } else { x.max(MIN_DIR) } as f64))
}

/// The f64 reference of H3: the leaves of `tree` the ray crosses with positive length, as
/// (key, pool index, entry t, exit t) in order — slab tests of the leaf boxes (f64 corners
/// `k/N^L`) along the effective direction, found by descending only into nodes the ray
/// crosses. Independent of the traversal's algorithm: no restarts, no tie rule (every
/// component moves, so a piece of positive length lies in exactly one leaf).
fn reference_pieces(tree: &VolumeTree, ray: &LocalRay) -> Vec<(NodeKey, u32, f64, f64)> {
    let n = tree.info.n;
    let (o, inv) = (ray.origin, DVec3::ONE / effective_dir(ray.dir));
    let (t_in, t_out) = (ray.t_start as f64, ray.t_end as f64);
    let mut out = Vec::new();
    let mut stack = vec![0u32];
    while let Some(i) = stack.pop() {
        let key = tree.keys[i as usize];
        let lo = DVec3::from(key.min_corner(n));
        let hi = DVec3::from_array(key.coord.map(|c| (c + 1) as f64)) / cells_per_axis(n, key.level) as f64;
        let (a, b) = ((lo - o) * inv, (hi - o) * inv);
        let (e, x) = (a.min(b).max_element().max(t_in), a.max(b).min_element().min(t_out));
        if !(x > e) {
            continue;
        }
        let tile = tree.nodes.get(i).child_tile();
        if tile == 0 {
            out.push((key, i, e, x));
        } else {
            stack.extend((0..n * n * n).map(|c| tile * n * n * n + c));
        }
    }
    out.sort_by(|p, q| p.2.total_cmp(&q.2));
    out
}

fn ulp32(t: f64) -> f64 {
    let t = (t.abs() as f32).max(f32::MIN_POSITIVE);
    (f32::from_bits(t.to_bits() + 1) - t) as f64
}

/// H3 worst numbers of a batch of rays: (rays, endpoint error in ulp(t), segments compared).
#[derive(Default)]
struct H3Stats {
    rays: usize,
    worst_ulps: f64,
    segments: usize,
    slivers: usize,
}

/// What the f64 origin itself leaves open, in t: it is the nearest f64 to a vertex (N = 3
/// vertices are not f64 numbers), up to 2^-53 off, and along an in-plane axis the
/// traversal moves at `MIN_DIR` = 2^-23 (H1), so which side of the plane the ray starts on
/// is decided within 2^-53 / 2^-23 ≈ 1e-9 of t = 0.
const ORIGIN_T: f64 = 1e-9;

/// Traces `ray` through `tree` and checks it against [`reference_pieces`]: no cap hit, no node
/// twice, the segments tile [t_in, t_out] (each starts where the last ended, within 4 ulp(t)),
/// and the same node sequence as the reference. Pieces shorter than 8 ulp(t) (+ ORIGIN_T/10)
/// on either side are slivers at an edge or corner and are left out; pieces up to 64
/// ulp(t) + ORIGIN_T may be missing on one side (where a sliver's end rounds); longer ones
/// must match, and their ends must agree with the f64 entry and exit within 4 ulp(t)
/// (beyond ORIGIN_T).
fn check_h3_ray(tree: &VolumeTree, ray: &LocalRay, stats: &mut H3Stats) -> Result<(), String> {
    let (_, rs, visits, _) = trace(tree, ray, 0.5, 1.0);
    if rs.cap_hits != 0 {
        return Err("cap hit".into());
    }
    let mut seen = HashSet::new();
    for v in &visits {
        if !seen.insert(v.index) {
            return Err(format!("node {:?} visited twice", v.key));
        }
    }
    let tol = |t: f64| 4.0 * ulp32(t);
    let (first, last) = (visits.first().ok_or("no visit")?, visits.last().unwrap());
    if (first.t0 as f64 - ray.t_start as f64).abs() > tol(ray.t_start as f64) || (last.t1 as f64 - ray.t_end as f64).abs() > tol(ray.t_end as f64) {
        return Err(format!("segments [{}, {}] do not cover [{}, {}]", first.t0, last.t1, ray.t_start, ray.t_end));
    }
    for w in visits.windows(2) {
        if (w[1].t0 as f64 - w[0].t1 as f64).abs() > tol(w[0].t1 as f64) || w[0].t1 < w[0].t0 {
            return Err(format!("gap or overlap between {:?} [{}, {}] and {:?} [{}, {}]", w[0].key, w[0].t0, w[0].t1, w[1].key, w[1].t0, w[1].t1));
        }
    }
    let reference = reference_pieces(tree, ray);
    let keep = |len: f64, t: f64| len > 8.0 * ulp32(t) + 0.1 * ORIGIN_T;
    let must = |len: f64, t: f64| len > 64.0 * ulp32(t) + ORIGIN_T;
    let m: Vec<&Visit> = visits.iter().filter(|v| keep((v.t1 - v.t0) as f64, v.t1 as f64)).collect();
    let r: Vec<&(NodeKey, u32, f64, f64)> = reference.iter().filter(|p| keep(p.3 - p.2, p.3)).collect();
    let (mut i, mut j) = (0, 0);
    while i < m.len() || j < r.len() {
        if i < m.len() && j < r.len() && m[i].index == r[j].1 {
            let (v, p) = (m[i], r[j]);
            if must(p.3 - p.2, p.3) {
                let off = |a: f64, b: f64| ((a - b).abs() - ORIGIN_T).max(0.0) / ulp32(b);
                let err = off(v.t0 as f64, p.2).max(off(v.t1 as f64, p.3));
                stats.worst_ulps = stats.worst_ulps.max(err);
                stats.segments += 1;
                if err > 4.0 {
                    return Err(format!("{:?}: segment [{}, {}] vs f64 [{}, {}] ({err:.1} ulp)", v.key, v.t0, v.t1, p.2, p.3));
                }
            }
            i += 1;
            j += 1;
        } else if i < m.len() && !must((m[i].t1 - m[i].t0) as f64, m[i].t1 as f64) {
            i += 1;
            stats.slivers += 1;
        } else if j < r.len() && !must(r[j].3 - r[j].2, r[j].3) {
            j += 1;
            stats.slivers += 1;
        } else {
            let ms: Vec<_> = m.iter().map(|v| (v.key.level, v.key.coord, v.t0, v.t1)).collect();
            let rs: Vec<_> = r.iter().map(|p| (p.0.level, p.0.coord, p.2, p.3)).collect();
            return Err(format!("sequence differs at mirror {i} / reference {j}:\n mirror    {ms:?}\n reference {rs:?}"));
        }
    }
    stats.rays += 1;
    Ok(())
}

/// An origin on a vertex, an edge centre or a face centre of a random node at `level`
/// (f64, exact for N = 2), and a direction: random, or with one or two components zero
/// (in-plane rays).
fn h3_ray(rng: &mut Rng, n: u32, level: u32) -> LocalRay {
    let r = cells_per_axis(n, level);
    let kind = rng.below(3) as usize;
    let mut c = DVec3::new(rng.below(r + 1) as f64, rng.below(r + 1) as f64, rng.below(r + 1) as f64);
    for a in 0..kind {
        c[a] = (c[a] + 0.5).min(r as f64);
    }
    let o = c / r as f64;
    loop {
        let mut d = Vec3::new(rng.f32() - 0.5, rng.f32() - 0.5, rng.f32() - 0.5);
        match rng.below(3) {
            0 => d[rng.below(3) as usize] = 0.0,
            1 => {
                let a = rng.below(3) as usize;
                d[(a + 1) % 3] = 0.0;
                d[(a + 2) % 3] = 0.0;
            }
            _ => {}
        }
        if d.length() < 1e-3 {
            continue;
        }
        let dir = d.normalize();
        let (t0, t1) = unit_box_interval(o, dir);
        return LocalRay { origin: o, dir, t_start: t0.max(0.0), t_end: t1, t_near: 0.0, slope: 0.0 };
    }
}

#[test]
fn h3_rays_from_vertices_edges_and_faces_follow_the_f64_reference() {
    // testing.md H3: 10^5 rays from node vertices, edge and face centres at levels 1..16,
    // random and in-plane directions, through dense trees (N = 2 to depth 5, N = 3 to depth
    // 3) and through trees refined to level 16 around each origin (N = 2 and 3): segments
    // tile [t_in, t_out] within 4 ulp(t), no node twice, the f64 reference's sequence, and
    // every segment's ends within 4 ulp(t) of the f64 entry and exit of its node.
    // Before the mirror chose children from the child level's origin entry, an origin less
    // than 4 ulps (of N, at a coarse level) from a coarse plane was snapped onto it: N = 3
    // in-plane rays from f32 origins needed a skip here, and at level 15–20 rays started in
    // the cell across the plane (tests/hard_cases.rs watertightness: 5.6 cells of shell
    // over the f64 chord).
    let start = std::time::Instant::now();
    // Jobs of 1000 rays with their own seeds, on all cores: (label, N, tree depth, refined
    // around each origin, origins, rays per origin).
    let mut jobs = Vec::new();
    for j in 0..14u64 {
        jobs.push(("dense N=2 L5", 2u32, 5u32, false, 1000usize, 1usize, 100 + j));
        jobs.push(("dense N=3 L3", 3, 3, false, 1000, 1, 200 + j));
    }
    for j in 0..50u64 {
        jobs.push(("refined to L16 N=2", 2, 16, true, 20, 50, 300 + j));
    }
    for j in 0..24u64 {
        jobs.push(("refined to L16 N=3", 3, 16, true, 20, 50, 400 + j));
    }
    let dense_trees = [(2u32, dense(2, 5)), (3, dense(3, 3))];
    let next = std::sync::atomic::AtomicUsize::new(0);
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    let results: Vec<Vec<(&str, H3Stats)>> = std::thread::scope(|s| {
        let handles: Vec<_> = (0..threads)
            .map(|_| {
                s.spawn(|| {
                    let mut out = Vec::new();
                    while let Some(&(label, n, depth, refined, origins, per_origin, seed)) = jobs.get(next.fetch_add(1, std::sync::atomic::Ordering::Relaxed)) {
                        let mut rng = Rng(seed);
                        let mut stats = H3Stats::default();
                        let cube = Shape {
                            geometry: Geometry::Slab { axis: 2, lo: 0.0, hi: 1.0 },
                            sigma: 1e-3,
                            n,
                            m: 2,
                            max_level: depth,
                            force_bricks: true,
                            ..Shape::default()
                        };
                        for _ in 0..origins {
                            let level = 1 + rng.below(depth as u64) as u32;
                            let first = h3_ray(&mut rng, n, level);
                            let own;
                            let t = if refined {
                                own = refined_near(&cube, first.origin, 1.0);
                                &own
                            } else {
                                &dense_trees.iter().find(|d| d.0 == n).unwrap().1
                            };
                            let mut done = 0;
                            while done < per_origin {
                                // The same origin, rays leaving the cube at once not counted.
                                let dir = h3_ray(&mut rng, n, level).dir;
                                let (t0, t1) = unit_box_interval(first.origin, dir);
                                let ray = LocalRay { dir, t_start: t0.max(0.0), t_end: t1, ..first };
                                if !(ray.t_end > ray.t_start) {
                                    continue;
                                }
                                done += 1;
                                check_h3_ray(t, &ray, &mut stats).unwrap_or_else(|e| panic!("{label}, origin level {level}: {ray:?}: {e}"));
                            }
                        }
                        out.push((label, stats));
                    }
                    out
                })
            })
            .collect();
        handles.into_iter().map(|h| h.join().unwrap()).collect()
    });
    let mut by_label: Vec<(&str, H3Stats)> = Vec::new();
    for (label, st) in results.into_iter().flatten() {
        let e = match by_label.iter_mut().find(|e| e.0 == label) {
            Some(e) => e,
            None => {
                by_label.push((label, H3Stats::default()));
                by_label.last_mut().unwrap()
            }
        };
        e.1.rays += st.rays;
        e.1.segments += st.segments;
        e.1.slivers += st.slivers;
        e.1.worst_ulps = e.1.worst_ulps.max(st.worst_ulps);
    }
    let total: usize = by_label.iter().map(|e| e.1.rays).sum();
    let report: Vec<String> = by_label
        .iter()
        .map(|(l, st)| format!("{l}: {} rays, {} segments, worst end {:.2} ulp, {} slivers", st.rays, st.segments, st.worst_ulps, st.slivers))
        .collect();
    println!("H3: {total} rays in {:.1} s ({threads} threads); {}", start.elapsed().as_secs_f64(), report.join("; "));
    assert!(total >= 100_000, "{total} rays checked");
}

#[test]
fn h4_deep_in_plane_and_diagonal_rays_always_progress() {
    // L 20..23, in-plane rays and (1,1,1) rays through a finest-cell corner, deeper than
    // unit-cube f32 positions can address: every ray ends, t never decreases,
    // 0 cap hits, visits ≤ 2 × (f64 count of leaves the segment crosses) + 16.
    for depth in [20u32, 21, 22, 23] {
        let cube =
            Shape { geometry: Geometry::Slab { axis: 2, lo: 0.0, hi: 1.0 }, sigma: 1e-3, m: 2, max_level: depth, force_bricks: true, ..Shape::default() };
        let cell = 1.0 / cells_per_axis(2, depth) as f64;
        let q = DVec3::new(0.5 + 3.0 * cell, 0.5 - 5.0 * cell, 0.5 + 2.0 * cell);
        let t = refined_near(&cube, q, 2.0);
        let leaves: Vec<(DVec3, f64)> = (0..t.nodes.nodes().len())
            .filter(|&i| i == 0 || i >= t.nodes.tile_len() as usize)
            .filter(|&i| t.nodes.get(i as u32).child_tile() == 0)
            .map(|i| (DVec3::from(t.keys[i].min_corner(2)), t.keys[i].size(2)))
            .collect();
        let dirs = [Vec3::X, Vec3::new(1.0, 1.0, 0.0), Vec3::new(0.0, -1.0, 1.0), Vec3::ONE, Vec3::new(-1.0, 1.0, 1.0), Vec3::new(1.0, 2.0, 0.0)];
        for d in dirs {
            let o = q.as_vec3() - d.normalize() * 0.25;
            let ray = parallel_ray(o, d);
            let (acc, stats, visits, t_end) = trace(&t, &ray, 0.5, 1.0);
            assert!(acc.transmittance.is_finite());
            assert_eq!(stats.cap_hits, 0, "depth {depth} dir {d:?}");
            assert!(t_end >= ray.t_end, "the ray reached the end of the cube");
            for w in visits.windows(2) {
                assert!(w[1].t0 >= w[0].t0 && w[0].t1 >= w[0].t0, "t decreased");
            }
            // f64 count of leaves the segment crosses with positive length.
            let (od, dd) = (ray.origin, ray.dir.as_dvec3());
            let crossed = leaves
                .iter()
                .filter(|(lo, s)| {
                    let inv = DVec3::ONE / dd;
                    let (a, b) = ((*lo - od) * inv, (*lo + DVec3::splat(*s) - od) * inv);
                    let (e, x) = (a.min(b).max_element().max(ray.t_start as f64), a.max(b).min_element().min(ray.t_end as f64));
                    x - e > 1e-12
                })
                .count();
            assert!(visits.len() <= 2 * crossed + 16, "depth {depth} dir {d:?}: {} visits, {crossed} leaves", visits.len());
        }
    }
}

/// Distance at which a ray from 4 cells outside a dense sphere (σ = 50 per cell, M = 8, so
/// the band-limited surface ramp is 1/8 cell wide) reaches 50 % opacity, compared with the
/// exact surface distance, in cells of `level`: the hit error.
fn hit_error(level: u32) -> f64 {
    let cell = 1.0 / cells_per_axis(2, level) as f64;
    let nrm = DVec3::new(0.3, 0.4, 0.866).normalize();
    let (c, r) = (DVec3::splat(0.5), 0.25);
    let shape =
        Shape { geometry: Geometry::Sphere { centre: c.to_array(), radius: r }, sigma: (50.0 / cell) as f32, m: 8, max_level: level, ..Shape::default() };
    let q = c + nrm * r;
    let t = refined_near(&shape, q, 1.0);
    let o = q + nrm * 4.0 * cell;
    let ray = LocalRay { origin: o, dir: (-nrm).as_vec3(), t_start: 0.0, t_end: 0.5, t_near: 0.0, slope: 0.0 };
    let (_, _, _, t_hit) = trace(&t, &ray, 0.125, 0.5);
    // Along the (f32-rounded) direction, the surface is this far.
    let expected = ray_sphere(o, ray.dir.as_dvec3(), c, r);
    ((t_hit as f64 - expected) / cell).abs()
}

/// First hit of the ray `o + t·d` (unit `d`) with the sphere `(c, r)`, in f64.
fn ray_sphere(o: DVec3, d: DVec3, c: DVec3, r: f64) -> f64 {
    let d = d.normalize();
    let b = (o - c).dot(d);
    let q = (o - c).length_squared() - r * r;
    -b - (b * b - q).sqrt()
}

#[test]
fn h5_no_precision_cliff_down_to_level_40() {
    // Hit error ≤ 0.25 cell at every level: camera-relative coordinates (src/reference/origin.rs)
    // give the mirror no f32 floor. With unit-cube f32 positions it was correct through L23
    // (0.18 cell) and garbage from L30; the LOD had to be clamped at 2^-20.
    let mut report = Vec::new();
    for level in [8u32, 12, 16, 19, 20, 23, 26, 30, 34, 40] {
        let err = hit_error(level);
        report.push(format!("L{level}: {err:.3} cells"));
        assert!(err <= 0.25, "L{level}: hit error {err} cells");
    }
    println!("H5 hit error (N = 2, f32 mirror, camera-relative): {}", report.join("; "));
}

#[test]
fn h13_non_finite_cameras_and_transforms_are_errors_not_panics() {
    use gigavoxels::reference::camera::{Camera, CameraError};
    use gigavoxels::reference::instance::world_from_volume;
    use gigavoxels::reference::render::{RenderError, render_cpu};
    use gigavoxels::reference::settings::RenderSettings;
    let settings = RenderSettings { width: 8, height: 8, ..RenderSettings::default() };
    for bad in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY] {
        let cams = [
            ("position", Camera { position: [bad as f64, 0.0, 3.0], ..Camera::default() }),
            ("look_at", Camera { look_at: [0.0, bad as f64, 0.0], ..Camera::default() }),
            ("up", Camera { up: [0.0, 1.0, bad], ..Camera::default() }),
            ("fov_y_degrees", Camera { fov_y_degrees: bad, ..Camera::default() }),
            ("near", Camera { near: bad, ..Camera::default() }),
        ];
        for (field, cam) in cams {
            assert_eq!(render_cpu(&[], &cam, &settings).unwrap_err(), RenderError::Camera(CameraError::NotFinite(field)));
        }
        let v = Vec3::new(bad, 0.0, 0.0);
        assert!(world_from_volume(v, bevy::math::Quat::IDENTITY, Vec3::ONE).is_err());
        assert!(world_from_volume(Vec3::ZERO, bevy::math::Quat::from_xyzw(bad, 0.0, 0.0, 1.0), Vec3::ONE).is_err());
        assert!(world_from_volume(Vec3::ZERO, bevy::math::Quat::IDENTITY, Vec3::new(1.0, bad, 1.0)).is_err());
    }
    assert!(world_from_volume(Vec3::ZERO, bevy::math::Quat::IDENTITY, Vec3::new(1.0, 0.0, 1.0)).is_err(), "zero scale is singular");
    // A scene file with a NaN camera is refused with the field named.
    let text = "(camera: (position: (NaN, 0.0, 3.0)), volumes: [])";
    let desc = gigavoxels::scene::load::parse_scene(text, std::path::Path::new("nan.ron")).unwrap();
    let err = gigavoxels::scene::load::build_scene(desc, std::path::Path::new(".")).err().unwrap().to_string();
    assert!(err.contains("position"), "{err}");
}

#[test]
fn f8_a_child_pointer_loop_is_ended_by_the_iteration_cap() {
    // A corrupt pool (tests/common `child_loop_tree`): every descent meets nodes that point
    // back up the tree, so the tree looks infinitely deep. The iteration cap must end every
    // ray, count one cap hit, and leave finite results; the descent bounds (LOD footprint,
    // the origin's far limit, ORIGIN_LEVELS) end every descent.
    use gigavoxels::reference::raycast::{Accum, RayStats, raycast_volume};
    const CAP: u32 = 4096; // RenderSettings::default().max_iterations
    let mut rng = Rng(8);
    let start = std::time::Instant::now();
    for (n, self_loop) in [(2, false), (2, true), (3, false), (3, true)] {
        let t = common::child_loop_tree(n, self_loop);
        let (mut rays, mut capped) = (0, 0);
        for i in 0..120 {
            // Outside (camera rays) and inside the cube (a camera in the volume), with the
            // cones of a few pixel sizes, 1/64 down to 1e-6 per unit length, and slope 0.
            let inside = i % 2 == 1;
            let from = if inside {
                Vec3::new(0.1 + 0.8 * rng.f32(), 0.1 + 0.8 * rng.f32(), 0.1 + 0.8 * rng.f32())
            } else {
                Vec3::new(rng.f32() - 0.5, rng.f32() - 0.5, rng.f32() - 0.5).normalize() * 1.7 + Vec3::splat(0.5)
            };
            let target = Vec3::new(0.2 + 0.6 * rng.f32(), 0.2 + 0.6 * rng.f32(), 0.2 + 0.6 * rng.f32());
            let mut ray = parallel_ray(from, target - from + Vec3::splat(1e-3));
            ray.slope = [1.0 / 64.0, 1e-4, 1e-6, 0.0][i % 4];
            ray.t_near = if inside { 0.01 } else { 0.0 };
            let (mut acc, mut stats) = (Accum::default(), RayStats::default());
            let mut visits = 0u32;
            let stop = raycast_volume(&t, &common::unlit(), &ray, 0.5, true, 1.0, CAP, &mut acc, &mut stats, |_| {
                visits += 1;
                true
            });
            assert!(acc.colour.is_finite() && acc.transmittance.is_finite() && stop.is_finite(), "N = {n}, ray {i}: not finite");
            assert!(stats.cap_hits <= 1 && visits <= CAP, "N = {n}, ray {i}: {} visits, {} cap hits", visits, stats.cap_hits);
            if stats.cap_hits == 1 {
                assert_eq!(visits, CAP, "N = {n}, ray {i}: a capped ray integrated CAP nodes");
                assert!(stop < ray.t_end, "N = {n}, ray {i}: a capped ray stops before its end");
            }
            rays += 1;
            capped += stats.cap_hits;
        }
        println!("N = {n}, self loop {self_loop}: {capped} of {rays} rays capped");
        // The fine cones cannot cross the cube in CAP nodes of their level.
        assert!(capped >= rays / 4, "N = {n}: only {capped} cap hits");
    }
    println!("in {:.2} s", start.elapsed().as_secs_f64());
}
