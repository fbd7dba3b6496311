//! OpenVDB import (issue 17): the bunny's fog volume as a scan (in memory and through a
//! store), the sphere's level set as a distance field a hypertexture shells, and files the
//! reader cannot take as errors naming them, never panics.

use std::path::{Path, PathBuf};

use gigavoxels::production::explicit::ExplicitVolume;
use gigavoxels::production::hypertexture::{SdfShape, VdbShape};
use gigavoxels::production::vdb::{load_vdb_fog, load_vdb_level_set};
use gigavoxels::production::volume_file::load_volume;
use gigavoxels::production::{BrickProducer, NodeContent};
use gigavoxels::scene::HypertextureDesc;
use gigavoxels::store::StoreVolume;
use gigavoxels::store::import::{GridSource, ImportOptions, import};
use gigavoxels::structure::addressing::NodeKey;

fn asset(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/volumes").join(name)
}

/// The fog: a dense grid over the active box (the bunny at 128 voxels across), densities
/// in [0,1] with an interior of 1 and empty space around; `.vdb` loads like any scan, and
/// imports into a store that reads back the same.
#[test]
fn bunny_fog_loads_as_a_scan_and_imports_into_a_store() {
    let grid = load_vdb_fog(&asset("bunny_fog.vdb")).unwrap();
    let nonzero = grid.data.iter().filter(|v| **v > 0.0).count();
    let full = grid.data.iter().filter(|v| **v == 1.0).count();
    println!("bunny fog: {:?} voxels, spacing {:?}, {nonzero} non-zero, {full} at density 1", grid.dims, grid.spacing);
    assert!(grid.dims.iter().all(|&d| (64..=200).contains(&d)), "the d=128 bunny's box: {:?}", grid.dims);
    assert!(grid.data.iter().all(|v| (0.0..=1.0).contains(v)));
    assert!(full > 10_000 && nonzero < grid.data.len() / 2, "a solid interior in empty space");
    // The generic loader takes it by extension.
    assert_eq!(load_volume(&asset("bunny_fog.vdb"), None).unwrap(), grid);
    // Through a store: the finest bricks equal the in-memory volume's.
    let dir = std::env::temp_dir().join(format!("gv-vdb-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let out = dir.join("bunny.zarr");
    std::fs::create_dir_all(&dir).unwrap();
    import(&GridSource(grid.clone()), &out, &ImportOptions { brick: 16, progress: false, u8: false }).unwrap();
    let store = StoreVolume::open(&out).unwrap();
    let ex = ExplicitVolume::new(&grid, 2, 16, 1).unwrap();
    let ml = store.info().max_level;
    assert_eq!(ml, ex.info().max_level);
    let s = 1u64 << ml;
    let mut compared = 0;
    for i in 0..s * s * s {
        let key = NodeKey { level: ml, coord: [i % s, (i / s) % s, i / (s * s)] };
        let (mut a, mut b) = (vec![[0f32; 4]; store.info().brick_len()], vec![[0f32; 4]; ex.info().brick_len()]);
        let (pa, pb) = (store.try_produce(key, &mut a).unwrap(), ex.produce(key, &mut b));
        if pa.content == NodeContent::Brick && pb.content == NodeContent::Brick {
            assert_eq!(a, b, "{key:?}");
            compared += 1;
        }
    }
    assert!(compared > 0);
    let _ = std::fs::remove_dir_all(&dir);
}

/// The level set: negative inside, the band's half-width outside, zero on a sphere whose
/// crossings along the six axis directions agree within one voxel, slope 1 across it.
#[test]
fn sphere_level_set_is_a_signed_distance_field() {
    let g = load_vdb_level_set(&asset("sphere_ls.vdb"), 0.12).unwrap();
    let n = g.res as usize;
    let at = |x: usize, y: usize, z: usize| g.values[x + n * (y + n * z)];
    let c = n / 2;
    let corner = at(0, 0, 0);
    println!("sphere level set: {n}^3, centre {}, corner {corner}, lipschitz {}", at(c, c, c), g.lipschitz);
    assert!(at(c, c, c) < 0.0 && corner > 0.0, "inside negative, outside positive");
    assert!((g.lipschitz as f64) < 2.0, "a distance field: gradient bound {}", g.lipschitz);
    // Zero crossings from the centre along ±x, ±y, ±z (linear interpolation between samples).
    let crossing = |dir: [i64; 3]| -> f64 {
        let v = |k: i64| at((c as i64 + dir[0] * k) as usize, (c as i64 + dir[1] * k) as usize, (c as i64 + dir[2] * k) as usize) as f64;
        let k = (1..c as i64).find(|&k| v(k) >= 0.0).expect("the surface");
        (k - 1) as f64 + v(k - 1) / (v(k - 1) - v(k))
    };
    let r: Vec<f64> = [[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]].iter().map(|d| crossing(*d)).collect();
    let (lo, hi) = (r.iter().cloned().fold(f64::MAX, f64::min), r.iter().cloned().fold(0.0, f64::max));
    println!("radius in voxels along the axes: {r:?}");
    assert!(lo > 4.0 && hi - lo <= 1.0, "not a sphere: {r:?}");
    // Across the surface the distance changes by one voxel per voxel (unit-cube units).
    let slope = (at(c + lo.ceil() as usize + 1, c, c) - at(c + lo.floor() as usize - 1, c, c)) as f64 * n as f64 / (lo.ceil() - lo.floor() + 2.0);
    assert!((slope - 1.0).abs() < 0.1, "slope {slope} across the surface");
}

/// A hypertexture shells the level set: nodes the surface passes through hold bricks, and
/// the shell ends: far nodes are empty (the distance beyond the narrow band is extended, not
/// clamped, so emptiness can be proven there).
#[test]
fn a_hypertexture_shells_a_vdb_level_set() {
    let desc = HypertextureDesc { shape: SdfShape::Vdb(VdbShape { path: asset("sphere_ls.vdb"), margin: 0.2 }), max_level: 3, ..HypertextureDesc::default() };
    let h = gigavoxels::scene::load::make_hypertexture(&desc, Path::new(env!("CARGO_MANIFEST_DIR"))).unwrap();
    let info = h.info();
    let s = 1u64 << info.max_level;
    let size = 1.0 / s as f64;
    let (mut bricks, mut empty) = (0, 0);
    let mut b = vec![[0f32; 4]; info.brick_len()];
    for i in 0..s * s * s {
        let key = NodeKey { level: info.max_level, coord: [i % s, (i / s) % s, i / (s * s)] };
        let centre = key.coord.map(|c| (c as f64 + 0.5) * size);
        let on_surface = (h.field.distance(centre).abs() as f64) < 0.5 * size;
        match h.produce(key, &mut b).content {
            NodeContent::Brick => bricks += 1,
            NodeContent::Empty => {
                assert!(!on_surface, "{key:?}: the surface passes through an empty node");
                empty += 1;
            }
            NodeContent::Constant(_) => {}
        }
    }
    println!("shell of the VDB sphere at level {}: {bricks} bricks, {empty} empty of {}", info.max_level, s * s * s);
    assert!(bricks > 0 && empty > 0, "a shell: bricks on the surface, empty space beyond it");
}

/// Files the reader cannot take are errors naming them.
#[test]
fn bad_vdb_files_are_errors_not_panics() {
    let dir = std::env::temp_dir().join(format!("gv-vdb-bad-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let junk = dir.join("junk.vdb");
    std::fs::write(&junk, b"definitely not an OpenVDB file, but long enough to read a header from").unwrap();
    let bytes = std::fs::read(asset("bunny_fog.vdb")).unwrap();
    let cut = dir.join("cut.vdb");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    for path in [&junk, &cut] {
        let e = load_vdb_fog(path).unwrap_err().to_string();
        println!("{e}");
        assert!(e.contains(&path.display().to_string()), "{e}");
    }
    let e = load_vdb_fog(&asset("sphere_ls.vdb")).unwrap_err().to_string();
    assert!(e.contains("level set"), "a level set is not a fog volume: {e}");
    let e = load_vdb_level_set(&dir.join("missing.vdb"), 0.1).unwrap_err().to_string();
    assert!(e.contains("missing.vdb"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}
