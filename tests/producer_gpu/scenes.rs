//! The two hypertextures of the built-in scenes, from the asset files: the `cumulus` (7 balls of `scene/builtin.rs`,
//! `assets/materials/cumulus.hypertexture.ron`, N = 2, M = 32) and the `bunny`
//! (`assets/meshes/bunny.obj`, grid res 64, margin 0.12, `bunny.hypertexture.ron`, N = 2,
//! M = 16). `max_level` is raised to 23 (it only sets the terminal bit, not the voxels).
//! Near-surface nodes: rays from an inside point, bisected to the field's zero, plus points
//! half a shell inside and outside.

use std::path::PathBuf;

use gigavoxels::production::hypertexture::{Ball, Hypertexture, HypertextureMaterial, SdfField, mesh_grid};
use gigavoxels::production::{BrickProducer, NodeContent};
use gigavoxels::structure::addressing::cells_per_axis;
use gigavoxels::structure::{NodeKey, Voxel};

pub fn main_path(rel: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(rel)
}

fn material(name: &str) -> HypertextureMaterial {
    let path = main_path(&format!("assets/materials/{name}.hypertexture.ron"));
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    HypertextureMaterial::from_ron(&text).unwrap()
}

pub fn cumulus() -> Hypertexture {
    let b = |x: f64, y: f64, z: f64, radius: f64| Ball { centre: [x, y, z], radius };
    let balls = vec![
        b(0.5, 0.4, 0.5, 0.2),
        b(0.32, 0.4, 0.5, 0.15),
        b(0.68, 0.4, 0.48, 0.16),
        b(0.44, 0.56, 0.46, 0.16),
        b(0.6, 0.58, 0.54, 0.13),
        b(0.5, 0.45, 0.66, 0.13),
        b(0.52, 0.7, 0.5, 0.1),
    ];
    Hypertexture { field: SdfField::Balls(balls), material: material("cumulus"), n: 2, m: 32, max_level: 23 }
}

pub fn bunny() -> Hypertexture {
    let grid = mesh_grid(&main_path("assets/meshes/bunny.obj"), 64, 0.12).unwrap();
    Hypertexture { field: SdfField::Grid(grid), material: material("bunny"), n: 2, m: 16, max_level: 23 }
}

/// A point well inside the surface.
fn inside(ht: &Hypertexture) -> [f64; 3] {
    match &ht.field {
        SdfField::Balls(b) => b[0].centre,
        SdfField::Grid(g) => {
            let n = g.res as usize;
            let (i, _) = g.values.iter().enumerate().min_by(|a, b| a.1.total_cmp(b.1)).unwrap();
            [i % n, i / n % n, i / (n * n)].map(|c| (c as f64 + 0.5) / n as f64)
        }
    }
}

/// Points on the surface along 48 spiral directions, and half a shell in and out.
pub fn surface_points(ht: &Hypertexture) -> Vec<[f64; 3]> {
    let o = inside(ht);
    let shell = ht.material.shell;
    let mut points = Vec::new();
    let count = 48;
    for i in 0..count {
        // Fibonacci sphere.
        let z = 1.0 - (2.0 * i as f64 + 1.0) / count as f64;
        let rho = (1.0 - z * z).sqrt();
        let phi = i as f64 * 2.399_963_229_728_653;
        let d = [rho * phi.cos(), rho * phi.sin(), z];
        let at = |t: f64| [0, 1, 2].map(|a| o[a] + t * d[a]);
        let (mut lo, mut hi) = (0.0, 0.0);
        while hi < 1.0 && ht.field.distance(at(hi)) < 0.0 {
            lo = hi;
            hi += 0.005;
        }
        if ht.field.distance(at(hi)) < 0.0 {
            continue;
        }
        for _ in 0..40 {
            let mid = 0.5 * (lo + hi);
            if ht.field.distance(at(mid)) < 0.0 { lo = mid } else { hi = mid }
        }
        for t in [hi, hi - 0.5 * shell, hi + 0.5 * shell] {
            let p = at(t);
            if p.iter().all(|c| (0.0..1.0).contains(c)) {
                points.push(p);
            }
        }
    }
    points
}

/// Up to `limit` nodes of `level` holding one of `points` whose CPU answer is a brick, with
/// that brick (the CPU twin's `produce`).
pub fn surface_bricks(ht: &Hypertexture, level: u32, points: &[[f64; 3]], limit: usize) -> Vec<(NodeKey, Vec<Voxel>)> {
    let cells = cells_per_axis(ht.n, level);
    let mut out: Vec<(NodeKey, Vec<Voxel>)> = Vec::new();
    let mut tried = Vec::new();
    for p in points {
        if out.len() == limit {
            break;
        }
        let key = NodeKey { level, coord: p.map(|c| ((c * cells as f64) as u64).min(cells - 1)) };
        if tried.contains(&key) {
            continue;
        }
        tried.push(key);
        let mut brick = vec![[0.0; 4]; ht.info().brick_len()];
        if ht.produce(key, &mut brick).content == NodeContent::Brick {
            out.push((key, brick));
        }
    }
    out
}
