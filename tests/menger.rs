//! T0: a Menger sponge viewed along an axis lets light through exactly the holes its
//! construction predicts (the Sierpinski carpet), and nowhere else.

mod common;

use bevy::math::Vec3;
use common::{parallel_ray, trace, tree};
use gigavoxels::production::menger::{Menger, in_sponge};
use gigavoxels::structure::UpToLevel;

#[test]
fn axis_view_shows_light_exactly_through_the_carpet_holes() {
    // Depth 1 with M = 27: 81 voxels per axis. Holes of carpet levels 1..=3 are ≥ 3 voxels
    // wide, so a parallel ray through a hole's centre is ≥ 1 voxel from every solid voxel
    // centre: trilinear weights on solid voxels are exactly 0, so T must be exactly 1.
    // Columns through solid carpet cells cross ≥ 1 solid voxel (τ ≥ 600/81·½ ≈ 3.7): T < 0.05.
    let sponge = Menger { max_level: 1, ..Menger::default() };
    let t = tree(&sponge, &UpToLevel(1));
    let r = 81u64;
    let (mut holes, mut solid) = (0, 0);
    for axis in 0..3 {
        for i in 0..r {
            for j in 0..r {
                // Carpet cell (i, j) at resolution 81: a hole iff some level has both digits 1.
                let in_carpet = in_sponge([i, j, 0], 4);
                // A hole cell whose 8 neighbours are holes too: ≥ 1 voxel from any solid voxel.
                let hole = |a: i64, b: i64| a < 0 || b < 0 || a >= r as i64 || b >= r as i64 || !in_sponge([a as u64, b as u64, 0], 4);
                let deep_hole = (-1..=1).all(|da| (-1..=1).all(|db| hole(i as i64 + da, j as i64 + db)));
                let (u, v) = ((i as f32 + 0.5) / r as f32, (j as f32 + 0.5) / r as f32);
                let mut o = Vec3::splat(-0.5);
                let mut d = Vec3::ZERO;
                o[(axis + 1) % 3] = u;
                o[(axis + 2) % 3] = v;
                d[axis] = 1.0;
                // in_sponge([i, j, 0]) tests digits of the two transverse axes: z-digit 0 never
                // adds a 1, so it is exactly the carpet of the projection.
                let (acc, _, _, _) = trace(&t, &parallel_ray(o, d), 0.25, 1.0);
                match (in_carpet, deep_hole) {
                    (false, true) => {
                        holes += 1;
                        assert_eq!(acc.transmittance, 1.0, "axis {axis}: hole ({i},{j}) must be clear");
                    }
                    (true, _) => {
                        solid += 1;
                        assert!(acc.transmittance < 0.05, "axis {axis}: solid column ({i},{j}) lets through T={}", acc.transmittance);
                    }
                    _ => {} // hole voxels next to solid ones: blurred by trilinear filtering
                }
            }
        }
    }
    // The carpet of 4 levels keeps 8^4 = 4096 of 81² cells. Interior hole cells: the 27-wide
    // hole has 25², each of the 8 9-wide ones 7², each of the 64 3-wide ones 1².
    assert_eq!((solid, holes), (3 * 4096, 3 * (25 * 25 + 8 * 49 + 64)));
}
