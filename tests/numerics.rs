//! T0: the hard numerical cases of testing.md on the CPU mirror — H1 (zero direction
//! components), H3 (faces, edges, corners), H4 (kd-restart progress), H5 (deep levels and
//! the precision cliff), H6 (camera inside), H13 (NaN/Inf input).

mod common;

use std::collections::HashSet;

use bevy::math::{DVec3, Vec3};
use common::{Rng, parallel_ray, trace, tree};
use gigavoxels::production::shapes::{Geometry, Shape};
use gigavoxels::reference::raycast::{LocalRay, MIN_DIR, ON_PLANE_ULPS, Visit};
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

/// Leaf cells at `level` crossed by the ray, in f64 (the reference of H3): split the
/// interval at every plane crossing, and name each piece by its midpoint's cell.
fn reference_cells(ray: &LocalRay, n: u32, level: u32) -> Vec<[u64; 3]> {
    let r = cells_per_axis(n, level) as f64;
    let (o, d) = (ray.origin, ray.dir.as_dvec3());
    let (t0, t1) = (ray.t_start as f64, ray.t_end as f64);
    let mut ts = vec![t0, t1];
    for a in 0..3 {
        if d[a] != 0.0 {
            for k in 0..=r as u64 {
                let t = (k as f64 / r - o[a]) / d[a];
                if t > t0 && t < t1 {
                    ts.push(t);
                }
            }
        }
    }
    ts.sort_by(f64::total_cmp);
    let mut cells = Vec::new();
    for w in ts.windows(2) {
        if w[1] - w[0] > 1e-6 {
            let p = o + d * (0.5 * (w[0] + w[1]));
            // The one tie-break rule, at the mirror's tolerance (ON_PLANE_ULPS): on an axis the
            // ray does not move along, a point within 4 ulps of a plane is on it and belongs to
            // the upper cell (d = ±0 counts as moving up).
            let c = [0, 1, 2].map(|a| {
                let x = p[a] * r;
                let k = x.round();
                let on_plane = d[a] == 0.0 && (x - k).abs() <= (ON_PLANE_ULPS * f32::EPSILON * n as f32) as f64;
                (if on_plane { k } else { x.floor() }).clamp(0.0, r - 1.0) as u64
            });
            if cells.last() != Some(&c) {
                cells.push(c);
            }
        }
    }
    cells
}

#[test]
fn h3_rays_from_vertices_edges_and_faces_follow_the_f64_reference() {
    // Origins on node vertices, edge and face centres at every level of the tree, random and
    // in-plane directions: the visited leaves equal the f64 reference sequence (pieces of
    // length > 1e-6 on both sides), no node is visited twice, and every visited segment lies
    // in its node's box within 4 ulp.
    for (n, depth) in [(2u32, 5u32), (3, 3)] {
        let t = dense(n, depth);
        let mut rng = Rng(13 + n as u64);
        let mut rays = 0;
        for _ in 0..1500 {
            let level = 1 + rng.below(depth as u64) as u32;
            let r = cells_per_axis(n, level);
            let cell = 1.0 / r as f32;
            // A vertex, an edge centre or a face centre of a random node at `level`.
            let kind = rng.below(3);
            let mut o = Vec3::new(rng.below(r + 1) as f32, rng.below(r + 1) as f32, rng.below(r + 1) as f32) * cell;
            for a in 0..kind as usize {
                o[a] = (o[a] + 0.5 * cell).min(1.0);
            }
            let mut d = Vec3::new(rng.f32() - 0.5, rng.f32() - 0.5, rng.f32() - 0.5);
            // In-plane: zero one or two components.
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
            let ray = parallel_ray(o, d);
            if !(ray.t_end > ray.t_start) {
                continue;
            }
            rays += 1;
            let (_, stats, visits, _) = trace(&t, &ray, 0.5, 1.0);
            assert_eq!(stats.cap_hits, 0);
            let mut seen = HashSet::new();
            for v in &visits {
                assert!(seen.insert(v.index), "node {:?} visited twice", v.key);
                assert!(v.t1 >= v.t0);
                let tol = 4.0 * f32::EPSILON * v.t1.abs().max(1.0);
                let lo = Vec3::new(v.key.coord[0] as f32, v.key.coord[1] as f32, v.key.coord[2] as f32) / cells_per_axis(n, v.key.level) as f32;
                let hi = lo + Vec3::splat(1.0 / cells_per_axis(n, v.key.level) as f32);
                let mid = ray.origin.as_vec3() + ray.dir * (0.5 * (v.t0 + v.t1));
                assert!((mid - lo).min_element() >= -tol && (hi - mid).min_element() >= -tol, "segment outside its node {:?}", v.key);
            }
            // N = 3 planes k/3^L are not f32 numbers: the origin is the rounded vertex, ε off
            // the plane. The mirror's 4-ulp rule counts it on the plane (x·N rounds onto it)
            // and puts it in the child the ray moves into, while the f64 reference sees the
            // first piece, ε/|d| long, on the other side (e.g. origin y = f32(1/3), d_y = −3e-4:
            // 3e-5). That case (0 < |d_a| < 0.05 on N = 3) is skipped; everything else must
            // match the f64 sequence exactly.
            if n == 3 && (0..3).any(|a| ray.dir[a] != 0.0 && ray.dir[a].abs() < 0.05) {
                continue;
            }
            let mirror: Vec<[u64; 3]> = visits.iter().filter(|v| v.t1 - v.t0 > 1e-6).map(|v| v.key.coord).collect();
            let reference: Vec<[u64; 3]> = reference_cells(&ray, n, depth);
            assert_eq!(mirror, reference, "n={n} origin {o:?} dir {d:?}");
        }
        assert!(rays > 900, "{rays} rays checked");
    }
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
