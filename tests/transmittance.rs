//! T0, testing.md H7: opacity correction against closed forms, through bricks and through
//! constant nodes.

mod common;

use bevy::math::Vec3;
use common::{parallel_ray, trace, tree};
use gigavoxels::production::shapes::{Geometry, Shape};
use gigavoxels::structure::UpToLevel;

/// A homogeneous cube: the slab `0 ≤ z ≤ 1` fills the whole unit cube, so with clamp-to-edge
/// aprons every brick sample is exactly σ and the closed form is `α = 1 − e^{−σ·D}`.
fn uniform_cube(sigma: f32, force_bricks: bool) -> Shape {
    Shape { geometry: Geometry::Slab { axis: 2, lo: 0.0, hi: 1.0 }, sigma, colour: [1.0; 3], n: 2, m: 8, max_level: 2, force_bricks }
}

#[test]
fn bricks_match_the_closed_form_for_every_sigma_and_step() {
    // H7: σD ∈ {0.01, 0.1, 1, 5, 20}, dt ∈ {2, 1, 1/2, 1/4, 1/8} voxels, |α − (1 − e^{−σD})| ≤ 1e-3.
    // D = 1 (the cube along z); finest voxel = 1/32.
    for sd in [0.01f32, 0.1, 1.0, 5.0, 20.0] {
        let t = tree(&uniform_cube(sd, true), &UpToLevel(2));
        assert!(t.bricks.slots() > 1, "bricks, not constants");
        for dt in [2.0f32, 1.0, 0.5, 0.25, 0.125] {
            for (x, y) in [(0.5f32, 0.5f32), (0.13, 0.77), (0.25, 0.25)] {
                let ray = parallel_ray(Vec3::new(x, y, -0.5), Vec3::Z);
                let (acc, stats, _, _) = trace(&t, &ray, dt, 1.0);
                let alpha = 1.0 - acc.transmittance;
                let exact = 1.0 - (-(sd as f64)).exp();
                assert!((alpha as f64 - exact).abs() <= 1e-3, "σD={sd} dt={dt}: α={alpha} exact={exact}");
                assert!(alpha.is_finite() && stats.samples > 0);
                // The colour is white: premultiplied colour equals α.
                assert!((acc.colour.x - alpha).abs() <= 1e-5, "colour {:?} vs α {alpha}", acc.colour);
            }
        }
    }
}

#[test]
fn zero_extinction_gives_exactly_zero_opacity() {
    let t = tree(&uniform_cube(0.0, true), &UpToLevel(2));
    for dt in [2.0f32, 0.125] {
        let (acc, _, _, _) = trace(&t, &parallel_ray(Vec3::new(0.4, 0.6, -1.0), Vec3::new(0.1, 0.05, 1.0)), dt, 1.0);
        assert_eq!(acc.transmittance, 1.0);
        assert_eq!(acc.colour, Vec3::ZERO);
    }
}

#[test]
fn constant_nodes_are_integrated_in_closed_form_exactly() {
    // The whole cube is one constant root node: the mirror must return exactly the f32
    // closed form e^{−σ·ℓ} over the segment it integrated, and ℓ must be the chord.
    for sd in [0.01f32, 0.1, 1.0, 5.0, 20.0] {
        let t = tree(&uniform_cube(sd, false), &UpToLevel(2));
        assert_eq!(t.bricks.slots(), 0, "constant detection turns the cube into one node");
        for dir in [Vec3::Z, Vec3::new(0.3, 0.2, 1.0), Vec3::new(-1.0, 0.5, 0.25)] {
            let ray = parallel_ray(Vec3::splat(0.5) - dir.normalize() * 2.0, dir);
            let (acc, stats, visits, _) = trace(&t, &ray, 0.5, 1.0);
            assert_eq!(stats.samples, 0, "no ray marching in a constant node");
            assert_eq!(visits.len(), 1);
            let len = visits[0].t1 - visits[0].t0;
            assert_eq!(acc.transmittance, 1.0 - (1.0 - (-sd * len).exp()), "σD={sd}");
            let chord = gigavoxels::production::shapes::Geometry::Slab { axis: 2, lo: 0.0, hi: 1.0 }.chord(
                ray.origin.to_array(),
                ray.dir.as_dvec3().to_array(),
                ray.t_start as f64,
                ray.t_end as f64,
            );
            assert!((len as f64 - chord).abs() <= 4.0 * f32::EPSILON as f64 * chord.max(1.0), "segment {len} vs chord {chord}");
        }
    }
}

#[test]
fn sphere_transmittance_matches_the_chord() {
    // A constant core with a bricked one-voxel-ramp shell. The trilinear ramp moves the
    // optical depth by at most σ·voxel/8 per surface crossing (derivation in the test
    // name's module docs: the interpolated clamp ramp differs from the true step by a
    // triangle of area ≤ voxel/8 on each side); so |τ − σ·chord| ≤ σ·voxel/4 + 1e-4.
    for sd in [0.01f32, 0.1, 1.0, 5.0, 20.0] {
        let radius = 0.35;
        let sigma = sd / (2.0 * radius as f32); // σD through the centre
        let shape = Shape { geometry: Geometry::Sphere { centre: [0.5; 3], radius }, sigma, m: 8, max_level: 4, ..Shape::default() };
        let t = tree(&shape, &UpToLevel(4));
        let voxel = 1.0 / 128.0f32;
        let mut rng = common::Rng(7);
        for _ in 0..50 {
            // Rays through the inner 60 % of the disc (no grazing: the bound assumes crossings at an angle).
            let (a, r) = (rng.f32() * std::f32::consts::TAU, 0.6 * radius as f32 * rng.f32().sqrt());
            let o = Vec3::new(0.5 + r * a.cos(), 0.5 + r * a.sin(), -0.5);
            let ray = parallel_ray(o, Vec3::Z);
            let dt = [2.0f32, 1.0, 0.5, 0.25, 0.125][rng.below(5) as usize];
            let (acc, _, _, _) = trace(&t, &ray, dt, 1.0);
            let chord = shape.geometry.chord(o.as_dvec3().to_array(), [0.0, 0.0, 1.0], ray.t_start as f64, ray.t_end as f64);
            let exact = sigma as f64 * chord;
            // H7's criterion on opacity, for every σD.
            let alpha = 1.0 - acc.transmittance as f64;
            assert!((alpha - (1.0 - (-exact).exp())).abs() <= 1e-3, "σD={sd} dt={dt}: α={alpha} exact τ={exact}");
            // The optical-depth bound where f32 transmittance still resolves τ (1 − T rounds
            // to 1 below T = 2^-24, which ends the ray: τ ≈ 16.6).
            if exact <= 10.0 {
                let tau = -(acc.transmittance as f64).ln();
                let bound = (sigma * voxel / 4.0) as f64 + 1e-4;
                assert!((tau - exact).abs() <= bound, "σD={sd}: τ={tau} exact={exact} bound={bound}");
            }
        }
    }
}
