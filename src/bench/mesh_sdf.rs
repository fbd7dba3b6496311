//! `gigavoxels bench-mesh-sdf`: speed of the mesh signed-distance pipeline
//! ([`crate::production::mesh_sdf`]) on the two built-in meshes, the bunny (closed) and the
//! teapot (open): reading and normalising the OBJ, building the distance and winding BVH
//! ([`MeshSdf::new`]), and sampling a res³ grid on every thread ([`SdfGrid::build`], what
//! a mesh hypertexture does at load). Each figure is the median of the rounds. Was an
//! ignored timing test in `tests/mesh_sdf.rs`; the grid's correctness is tested there.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use crate::production::mesh_sdf::{MeshSdf, SdfGrid, load_obj};

/// The margin the tests and the bunny scene normalise the meshes with.
pub const MARGIN: f64 = 0.1;

/// One mesh's timings.
#[derive(Clone, Debug)]
pub struct MeshSdfSpeed {
    pub mesh: String,
    pub triangles: usize,
    pub res: u32,
    pub threads: usize,
    /// Reading, parsing and normalising the OBJ.
    pub load: Duration,
    /// [`MeshSdf::new`]: the BVH and the winding-number clusters.
    pub bvh: Duration,
    /// [`SdfGrid::build`] of res³ values.
    pub grid: Duration,
}

impl MeshSdfSpeed {
    /// Grid values per second.
    pub fn values_per_second(&self) -> f64 {
        (self.res as f64).powi(3) / self.grid.as_secs_f64()
    }
}

/// The built-in meshes, from the asset folder ([`crate::materials::asset_root`]).
pub fn meshes() -> Vec<PathBuf> {
    let root = crate::materials::asset_root().join("meshes");
    ["bunny.obj", "teapot.obj"].iter().map(|m| root.join(m)).collect()
}

fn median(mut d: Vec<Duration>) -> Duration {
    d.sort();
    d[d.len() / 2]
}

/// Times `mesh`: `rounds` loads, BVH builds and res³ grid builds (medians).
pub fn measure_mesh(mesh: &Path, res: u32, rounds: usize) -> Result<MeshSdfSpeed, String> {
    let (mut load, mut bvh, mut grid) = (Vec::new(), Vec::new(), Vec::new());
    let mut triangles = 0;
    for _ in 0..rounds.max(1) {
        let t = Instant::now();
        let m = load_obj(mesh).map_err(|e| e.to_string())?.normalised(MARGIN);
        load.push(t.elapsed());
        triangles = m.triangles.len();
        let t = Instant::now();
        let sdf = MeshSdf::new(&m);
        bvh.push(t.elapsed());
        let t = Instant::now();
        let g = SdfGrid::build(&sdf, res);
        grid.push(t.elapsed());
        if g.values.len() != (res.max(1) as usize).pow(3) || !g.values.iter().all(|v| v.is_finite()) {
            return Err(format!("{}: the {res}³ grid is incomplete or not finite", mesh.display()));
        }
    }
    Ok(MeshSdfSpeed {
        mesh: mesh.file_name().map_or_else(|| mesh.display().to_string(), |n| n.to_string_lossy().into_owned()),
        triangles,
        res: res.max(1),
        threads: std::thread::available_parallelism().map_or(1, |n| n.get()),
        load: median(load),
        bvh: median(bvh),
        grid: median(grid),
    })
}

/// Times every built-in mesh.
pub fn measure(res: u32, rounds: usize) -> Result<Vec<MeshSdfSpeed>, String> {
    meshes().iter().map(|m| measure_mesh(m, res, rounds)).collect()
}

/// A Markdown table, one line per mesh.
pub fn markdown(rows: &[MeshSdfSpeed], rounds: usize) -> String {
    let ms = |d: Duration| d.as_secs_f64() * 1e3;
    let mut s = format!(
        "Mesh SDF on the CPU, median of {} rounds:\n\n| mesh | triangles | load + normalise ms | BVH ms | grid | threads | grid ms | values/s |\n|---|---|---|---|---|---|---|---|\n",
        rounds.max(1)
    );
    for r in rows {
        s += &format!(
            "| {} | {} | {:.1} | {:.1} | {}³ | {} | {:.1} | {:.0} |\n",
            r.mesh,
            r.triangles,
            ms(r.load),
            ms(r.bvh),
            r.res,
            r.threads,
            ms(r.grid),
            r.values_per_second()
        );
    }
    s
}

/// `gigavoxels bench-mesh-sdf`: [`measure`]'s table on stdout, and into `out` if given.
pub fn run(res: u32, rounds: usize, out: Option<&std::path::Path>) -> Result<(), String> {
    super::print_table(&markdown(&measure(res, rounds)?, rounds), out)
}
