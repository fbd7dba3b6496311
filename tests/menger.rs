//! T0: a Menger sponge viewed along an axis lets light through exactly the holes its
//! construction predicts (the Sierpinski carpet), and nowhere else; a brick's apron holds its
//! true neighbours' voxels.

mod common;

use bevy::math::Vec3;
use common::{parallel_ray, trace, tree};
use gigavoxels::production::menger::{Menger, in_sponge};
use gigavoxels::production::{BrickProducer, NodeContent};
use gigavoxels::structure::{APRON, NodeKey, UpToLevel};

#[test]
fn axis_view_shows_light_exactly_through_the_carpet_holes() {
    // Smallest cubes of one voxel (4 carpet levels) and of three (the default: 3 levels of
    // 3-voxel cells). Both have the same holes ≥ 3 voxels wide; the finer carpet's extra
    // 1-voxel holes have no interior cell.
    for (cube_voxels, levels) in [(1u64, 4u32), (3, 3)] {
        axis_view(cube_voxels, levels);
    }
}

fn axis_view(cube: u64, levels: u32) {
    // Depth 1 with M = 27: 81 voxels per axis. Holes of carpet levels 1..=3 are ≥ 3 voxels
    // wide, so a parallel ray through a hole's centre is ≥ 1 voxel from every solid voxel
    // centre: trilinear weights on solid voxels are exactly 0, so T must be exactly 1.
    // Columns through solid carpet cells cross ≥ 1 solid voxel (τ ≥ 600/81·½ ≈ 3.7): T < 0.05.
    let sponge = Menger { max_level: 1, cube_voxels: cube as u32, ..Menger::default() };
    let t = tree(&sponge, &UpToLevel(1));
    let r = 81u64;
    let (mut holes, mut solid) = (0, 0);
    for axis in 0..3 {
        for i in 0..r {
            for j in 0..r {
                // Carpet cell (i, j) at resolution 81: a hole iff some level has both digits 1.
                let in_carpet = in_sponge([i / cube, j / cube, 0], levels);
                // A hole cell whose 8 neighbours are holes too: ≥ 1 voxel from any solid voxel.
                let hole = |a: i64, b: i64| a < 0 || b < 0 || a >= r as i64 || b >= r as i64 || !in_sponge([a as u64 / cube, b as u64 / cube, 0], levels);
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
    // The carpet keeps 8^levels of its cells, each cube² of the 81² voxel columns. Interior
    // hole cells: the 27-wide hole has 25², each of the 8 9-wide ones 7², each of the 64
    // 3-wide ones 1².
    let kept = 8u64.pow(levels) * cube * cube;
    assert_eq!((solid, holes), (3 * kept, 3 * (25 * 25 + 8 * 49 + 64)), "cubes of {cube} voxels");
}

/// Every apron voxel of every brick at level 2 (M = 9, so 27 nodes a side) is the voxel the
/// brick of the node it lies in holds there: the neighbour's interior voxel, zero where that
/// node is a removed cube, and outside the volume the brick's own edge voxel (clamped, as the
/// oracle clamps its field). The neighbours' bricks come from `produce` of their own keys,
/// so the mirror symmetry that lets a shared brick stand in for its neighbour's voxels is
/// checked, not assumed. Aprons towards removed cubes must occur, or the test tests nothing.
#[test]
fn every_apron_voxel_is_the_true_neighbours() {
    let sponge = Menger { brick_levels: 2, max_level: 3, ..Menger::default() };
    let info = sponge.info();
    let (m, side, level) = (sponge.m() as i64, info.brick_side() as i64, 2u32);
    let cells = 9i64;
    let produce = |c: [i64; 3]| {
        let mut b = vec![[f32::NAN; 4]; info.brick_len()];
        let key = NodeKey { level, coord: c.map(|x| x as u64) };
        (sponge.produce(key, &mut b).content == NodeContent::Brick).then_some(b)
    };
    let bricks: Vec<Option<Vec<[f32; 4]>>> = (0..cells.pow(3)).map(|i| produce([i % cells, i / cells % cells, i / (cells * cells)])).collect();
    let stored = |b: &[[f32; 4]], s: [i64; 3]| b[((s[2] * side + s[1]) * side + s[0]) as usize];
    let (mut checked, mut zeroed) = (0usize, 0usize);
    for (i, brick) in bricks.iter().enumerate() {
        let Some(brick) = brick else { continue };
        let i = i as i64;
        let node = [i % cells, i / cells % cells, i / (cells * cells)];
        for s in 0..side.pow(3) {
            let s = [s % side, s / side % side, s / (side * side)];
            let interior = s.map(|c| c - APRON as i64);
            if interior.iter().all(|&c| (0..m).contains(&c)) {
                continue;
            }
            // The global voxel this apron voxel stands for, clamped to the volume.
            let global = [0, 1, 2].map(|a| (node[a] * m + interior[a]).clamp(0, cells * m - 1));
            let owner = global.map(|g| g / m);
            let want = match &bricks[(owner[0] + cells * (owner[1] + cells * owner[2])) as usize] {
                Some(b) => stored(b, global.map(|g| g % m + APRON as i64)),
                None => [0.0; 4],
            };
            let got = stored(brick, s);
            assert_eq!(got, want, "node {node:?}, stored voxel {s:?} (global {global:?}, in node {owner:?})");
            checked += 1;
            zeroed += usize::from(want == [0.0; 4] && stored(brick, s.map(|c| c.clamp(APRON as i64, m))) != [0.0; 4]);
        }
    }
    assert!(zeroed > 1000, "only {zeroed} of {checked} apron voxels face a removed cube");
}
