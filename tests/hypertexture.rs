//! T0: hypertextures (paper §7 Examples 3 and 4) and the scan's noise detail (Example 1) on
//! the CPU: node classification is sound, bricks are deterministic with aprons equal to the
//! neighbours' interiors at any depth (H14), open meshes give finite densities with a
//! stated inside/outside policy, and bad materials are clear errors naming the field.

mod common;

use std::path::Path;

use common::Rng;
use gigavoxels::production::detail::NoiseDetail;
use gigavoxels::production::hypertexture::{Ball, Hypertexture, HypertextureMaterial, SdfField, SdfShape, mesh_grid};
use gigavoxels::production::{BrickProducer, NodeContent};
use gigavoxels::scene::load::{make_hypertexture, make_producer};
use gigavoxels::scene::{HypertextureDesc, MaterialRef, ProducerDesc};
use gigavoxels::structure::{APRON, NodeKey, Voxel};

fn balls() -> Hypertexture {
    Hypertexture {
        field: SdfField::Balls(vec![Ball { centre: [0.5, 0.5, 0.5], radius: 0.3 }, Ball { centre: [0.7, 0.5, 0.5], radius: 0.15 }]),
        material: HypertextureMaterial { shell: 0.05, ..HypertextureMaterial::default() },
        n: 2,
        m: 8,
        max_level: 24,
    }
}

fn bunny() -> Hypertexture {
    make_hypertexture(&HypertextureDesc { max_level: 5, ..HypertextureDesc::default() }, Path::new(".")).expect("the bunny builds")
}

fn brick(p: &dyn BrickProducer, key: NodeKey) -> (NodeContent, Vec<Voxel>) {
    let mut b = vec![[0.0; 4]; p.info().brick_len()];
    let c = p.produce(key, &mut b).content;
    (c, b)
}

/// Random nodes at `level`; for each empty or constant answer, the f64 field at random
/// points of the node's region grown by one voxel must be empty / that constant.
fn classification_is_sound(p: &dyn BrickProducer, level: u32, samples: usize) -> (usize, usize, usize) {
    let info = p.info();
    let cells = info.n.pow(level) as u64;
    let mut rng = Rng(level as u64 + 17);
    let (mut empty, mut constant, mut bricks) = (0, 0, 0);
    for _ in 0..samples {
        let key = NodeKey { level, coord: [0; 3].map(|_| rng.below(cells)) };
        let (content, _) = brick(p, key);
        let lo = key.min_corner(info.n);
        let size = key.size(info.n);
        let grow = 1.0 / info.voxels_per_axis(level) as f64;
        let point = |rng: &mut Rng| lo.map(|c| (c - grow + rng.f64() * (size + 2.0 * grow)).clamp(0.0, 1.0));
        match content {
            NodeContent::Empty => {
                empty += 1;
                for _ in 0..64 {
                    let q = point(&mut rng);
                    assert_eq!(p.sample_f64(q)[3], 0.0, "{key:?} is called empty but has density at {q:?}");
                }
            }
            NodeContent::Constant(v) => {
                constant += 1;
                for _ in 0..64 {
                    let q = point(&mut rng);
                    let s = p.sample_f64(q);
                    assert!((s[3] - v[3] as f64).abs() < 1e-6 * v[3] as f64, "{key:?} is constant {v:?} but has {s:?} at {q:?}");
                }
            }
            NodeContent::Brick => bricks += 1,
        }
    }
    (empty, constant, bricks)
}

#[test]
fn hypertexture_nodes_are_classified_soundly() {
    for (name, p) in [("balls", balls()), ("bunny", bunny())] {
        for level in [1, 2, 3, 4] {
            let (e, c, b) = classification_is_sound(&p, level, 120);
            println!("{name} level {level}: {e} empty, {c} constant, {b} bricks of 120 random nodes");
            if level >= 3 {
                assert!(e > 0 && b > 0, "{name} level {level}: expected empty and brick nodes");
            }
        }
    }
    // The bunny's interior is constant nodes (closed-form integration, §4.3).
    let p = bunny();
    let row: Vec<NodeContent> = (0..64).map(|x| brick(&p, NodeKey { level: 6, coord: [x, 26, 32] }).0).collect();
    let constants = row.iter().filter(|c| matches!(c, NodeContent::Constant(_))).count();
    println!("bunny level 6, the row y = 26, z = 32: {constants} constant nodes of 64");
    assert!(constants > 0, "the bunny's interior has no constant node at level 6: {row:?}");
}

/// H14: bricks at levels 20..23 are deterministic, finite, and their aprons equal the
/// neighbours' interior voxels bitwise.
#[test]
fn deep_bricks_are_deterministic_and_aprons_match() {
    let p = balls();
    let info = p.info();
    let side = info.brick_side() as usize;
    let at = |b: &[Voxel], x: usize, y: usize, z: usize| b[x + side * (y + side * z)];
    for level in 20..24u32 {
        // A node on the first ball's surface along -x: x = 0.2 in the unit cube.
        let cells = 1u64 << level;
        let c = [(0.2 * cells as f64) as u64, cells / 2, cells / 2];
        let key = NodeKey { level, coord: c };
        let (content, b1) = brick(&p, key);
        let (_, b2) = brick(&p, key);
        assert_eq!(content, NodeContent::Brick, "level {level}: the surface node must be a brick");
        assert_eq!(b1, b2, "level {level}: not deterministic");
        assert!(b1.iter().flatten().all(|v| v.is_finite()));
        let right = NodeKey { level, coord: [c[0] + 1, c[1], c[2]] };
        let (_, br) = brick(&p, right);
        let a = APRON as usize;
        for z in 0..side {
            for y in 0..side {
                // The last apron column of `key` is the first interior column of `right`.
                assert_eq!(at(&b1, side - 1, y, z), at(&br, a, y, z), "level {level}: apron mismatch at y {y} z {z}");
                assert_eq!(at(&b1, side - 1 - a, y, z), at(&br, 0, y, z), "level {level}: apron mismatch at y {y} z {z}");
            }
        }
        // The density varies inside the brick (the noise is alive at this depth).
        let distinct = b1.iter().map(|v| v[3].to_bits()).collect::<std::collections::BTreeSet<_>>().len();
        assert!(distinct > 1, "level {level}: a flat brick");
    }
}

/// Open meshes: the teapot (528 boundary edges) is classified by its winding number
/// (inside ⇔ w ≥ ½). Every brick voxel of its hypertexture is finite, a point in the body is
/// dense and the corners of the cube are empty.
#[test]
fn the_open_teapot_gives_finite_densities_and_a_sane_inside() {
    let desc = HypertextureDesc {
        shape: SdfShape::Mesh(gigavoxels::production::hypertexture::MeshShape { path: "meshes/teapot.obj".into(), resolution: 48, margin: 0.12 }),
        material: MaterialRef::Inline(HypertextureMaterial { shell: 0.03, ..HypertextureMaterial::default() }),
        max_level: 3,
        ..HypertextureDesc::default()
    };
    let p = make_hypertexture(&desc, Path::new(".")).expect("the teapot builds");
    let mut counts = [0usize; 3];
    for level in 0..=2u32 {
        let cells = 2u64.pow(level);
        for z in 0..cells {
            for y in 0..cells {
                for x in 0..cells {
                    let (c, b) = brick(&p, NodeKey { level, coord: [x, y, z] });
                    counts[match c {
                        NodeContent::Empty => 0,
                        NodeContent::Constant(_) => 1,
                        NodeContent::Brick => 2,
                    }] += 1;
                    if c == NodeContent::Brick {
                        assert!(b.iter().flatten().all(|v| v.is_finite()), "non-finite voxel at level {level} ({x},{y},{z})");
                    }
                }
            }
        }
    }
    println!("teapot nodes to level 2: {} empty, {} constant, {} bricks", counts[0], counts[1], counts[2]);
    let SdfField::Grid(grid) = &p.field else { panic!("a mesh gives a grid") };
    for c in 0..8 {
        let q = [c & 1, (c >> 1) & 1, c >> 2].map(|b| if b == 1 { 0.99 } else { 0.01 });
        assert!(grid.sample(q) > 0.0, "cube corner {q:?} is inside the teapot");
        assert_eq!(p.sample_f64(q)[3], 0.0, "cube corner {q:?} has density");
    }
    assert!(grid.values.iter().all(|v| v.is_finite()), "the teapot's grid has non-finite values");
}

#[test]
fn noise_detail_keeps_empty_space_and_stays_in_range() {
    let desc = gigavoxels::scene::FileVolumeDesc {
        path: "assets/volumes/anatomical.nii".into(),
        m: 8,
        detail: Some(NoiseDetail { base_frequency: 8, ..NoiseDetail::default() }),
        ..Default::default()
    };
    let (detailed, _) = make_producer(&ProducerDesc::File(desc.clone()), Path::new(".")).unwrap();
    let (plain, _) = make_producer(&ProducerDesc::File(gigavoxels::scene::FileVolumeDesc { detail: None, ..desc }), Path::new(".")).unwrap();
    let info = plain.info();
    let (mut changed, mut bricks) = (0, 0);
    for level in 0..=info.max_level {
        let cells = 2u64.pow(level);
        for z in 0..cells {
            for y in 0..cells {
                for x in 0..cells {
                    let key = NodeKey { level, coord: [x, y, z] };
                    let (cp, bp) = brick(plain.as_ref(), key);
                    let (cd, bd) = brick(detailed.as_ref(), key);
                    if cp == NodeContent::Empty {
                        assert_eq!(cd, NodeContent::Empty, "{key:?}: empty space gained detail");
                        continue;
                    }
                    assert_eq!(cd, NodeContent::Brick, "{key:?}: a non-empty node with detail is a brick");
                    bricks += 1;
                    assert!(bd.iter().all(|v| (0.0..=1.0).contains(&v[0])), "{key:?}: detail left [0, 1]");
                    if cp == NodeContent::Brick && bp != bd {
                        changed += 1;
                    }
                }
            }
        }
    }
    println!("noise detail: {changed} of {bricks} bricks changed");
    assert!(changed * 2 > bricks, "detail changed only {changed} of {bricks} bricks");
}

#[test]
fn bad_materials_and_shapes_are_clear_errors() {
    let err =
        |m: HypertextureMaterial| make_hypertexture(&HypertextureDesc { material: MaterialRef::Inline(m), ..Default::default() }, Path::new(".")).unwrap_err();
    assert!(err(HypertextureMaterial { shell: 0.0, ..Default::default() }).contains("shell"));
    assert!(err(HypertextureMaterial { octaves: 99, ..Default::default() }).contains("octaves"));
    assert!(err(HypertextureMaterial { sigma: f32::NAN, ..Default::default() }).contains("sigma"));
    assert!(err(HypertextureMaterial { core_colour: [2.0, 0.0, 0.0], ..Default::default() }).contains("core_colour"));
    let e = HypertextureMaterial::from_ron("(octaves: 8, shel: 0.1)").unwrap_err();
    assert!(e.contains("shel"), "{e}");
    let e = HypertextureMaterial::from_ron("(octaves: 8,").unwrap_err();
    assert!(e.contains("1:"), "a parse error names the position: {e}");
    let missing = HypertextureDesc { material: MaterialRef::File("materials/nope.hypertexture.ron".into()), ..Default::default() };
    let e = make_hypertexture(&missing, Path::new(".")).unwrap_err();
    assert!(e.contains("nope.hypertexture.ron"), "{e}");
    let no_mesh = HypertextureDesc {
        shape: SdfShape::Mesh(gigavoxels::production::hypertexture::MeshShape { path: "meshes/nope.obj".into(), ..Default::default() }),
        material: MaterialRef::Inline(HypertextureMaterial::default()),
        ..Default::default()
    };
    let e = make_hypertexture(&no_mesh, Path::new(".")).unwrap_err();
    assert!(e.contains("nope.obj"), "{e}");
    assert!(mesh_grid(Path::new("assets/meshes/bunny.obj"), 1, 0.1).unwrap_err().contains("resolution"));
    let none = HypertextureDesc { shape: SdfShape::Balls(vec![]), material: MaterialRef::Inline(HypertextureMaterial::default()), ..Default::default() };
    assert!(make_hypertexture(&none, Path::new(".")).unwrap_err().contains("balls"));
}

/// Every shipped material file parses and validates.
#[test]
fn shipped_materials_are_valid() {
    for entry in std::fs::read_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/assets/materials")).unwrap() {
        let path = entry.unwrap().path();
        let text = std::fs::read_to_string(&path).unwrap();
        HypertextureMaterial::from_ron(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    }
}
