//! The two hypertextures of the built-in scenes, built as the scenes build them: the
//! `cumulus` (7 balls, `cumulus.hypertexture.ron`, N = 2, M = 32) and the `bunny`
//! (`meshes/bunny.obj`, grid res 64, margin 0.12, `bunny.hypertexture.ron`, N = 2, M = 16). `max_level` is raised to 23 (it only sets the terminal bit, not the voxels).
//! Near-surface nodes: rays from an inside point, bisected to the field's zero, plus points
//! half a shell inside and outside.

use std::path::{Path, PathBuf};

use gigavoxels::production::hypertexture::{Hypertexture, SdfField};
use gigavoxels::production::{BrickProducer, NodeContent};
use gigavoxels::scene::load::make_hypertexture;
use gigavoxels::scene::{HypertextureDesc, ProducerDesc};
use gigavoxels::structure::addressing::cells_per_axis;
use gigavoxels::structure::{NodeKey, Voxel};

pub fn main_path(rel: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(rel)
}

/// A built-in scene's hypertexture, `max_level` raised to 23 (it only sets the terminal bit).
fn builtin_hypertexture(name: &str) -> Hypertexture {
    let desc = gigavoxels::scene::builtin::scene(name).unwrap();
    let ProducerDesc::Hypertexture(h) = &desc.volumes[0].producer else { panic!("{name} is a hypertexture scene") };
    make_hypertexture(&HypertextureDesc { max_level: 23, ..h.clone() }, Path::new(env!("CARGO_MANIFEST_DIR"))).unwrap()
}

pub fn cumulus() -> Hypertexture {
    builtin_hypertexture("cumulus")
}

pub fn bunny() -> Hypertexture {
    builtin_hypertexture("bunny")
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
