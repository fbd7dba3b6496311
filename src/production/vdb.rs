//! OpenVDB grids (read with `vdb-rs`): a float fog volume becomes a [`ScalarGrid`] (a scan
//! like any other: the explicit producer, or `gigavoxels import` into a store); a float
//! level set becomes a signed distance grid the hypertexture producer can shell.
//!
//! * **Dense over the active bounding box.** Active voxels and active tiles (8^3 and
//!   128^3 blocks of one value) are written into a dense grid spanning their bounding box;
//!   everything else is the grid's background.
//! * **Level sets.** Only the narrow band (half-width `w`, the background) is active.
//!   Outside it the sign is `+` for voxels connected to the cube's border without crossing
//!   the band (a flood fill) and `−` for the enclosed rest, and the distance is the nearest
//!   band voxel's plus the exact Euclidean distance to it (Felzenszwalb–Huttenlocher's
//!   separable transform, carrying the nearest site), so a hypertexture's shell thicker
//!   than the band still finds empty space. The
//!   box is centred in a cube with `margin` on every side; voxels become unit-cube units.
//! * **Robust to bad files.** The reader panics on some inputs it does not support (a
//!   transform map it does not know); those become errors naming the file, as do files
//!   that are not VDB, grids that are not float, and boxes over [`MAX_DIM`] voxels.

use std::collections::VecDeque;
use std::path::Path;

use super::mesh_sdf::SdfGrid;
use super::volume_file::{MAX_DIM, ScalarGrid, VolumeError};

/// A float grid read densely over its active box.
struct Dense {
    dims: [usize; 3],
    values: Vec<f32>,
    /// Set where the file has an active value (voxel or tile).
    active: Vec<bool>,
    background: f32,
    voxel_size: [f64; 3],
}

fn err(path: &Path, message: impl Into<String>) -> VolumeError {
    VolumeError::Vdb { path: path.to_path_buf(), message: message.into() }
}

/// The first float grid of the file whose name is in `prefer`, else the first.
fn read_dense(path: &Path, prefer: &[&str]) -> Result<Dense, VolumeError> {
    let file = std::fs::File::open(path).map_err(|e| match e.kind() {
        std::io::ErrorKind::NotFound => VolumeError::Missing { path: path.to_path_buf() },
        _ => VolumeError::Io { path: path.to_path_buf(), source: e },
    })?;
    // vdb-rs panics (`panic!`, `todo!`) on some unsupported inputs: keep them errors.
    let read = std::panic::catch_unwind(std::panic::AssertUnwindSafe(move || -> Result<_, String> {
        let mut reader = vdb_rs::VdbReader::new(std::io::BufReader::new(file)).map_err(|e| e.to_string())?;
        let mut names = reader.available_grids();
        names.sort();
        let name = names.iter().find(|n| prefer.contains(&n.as_str())).or(names.first()).cloned().ok_or("the file holds no grid")?;
        let grid = reader.read_grid::<f32>(&name).map_err(|e| format!("grid `{name}`: {e}"))?;
        let voxel_size = match &grid.transform {
            vdb_rs::Map::UniformScaleMap { voxel_size, .. } | vdb_rs::Map::ScaleTranslateMap { voxel_size, .. } => [voxel_size.x, voxel_size.y, voxel_size.z],
        };
        let items: Vec<([i64; 3], f32, i64)> = grid
            .iter()
            .map(|(p, v, level)| {
                let side = match level {
                    vdb_rs::VdbLevel::Voxel => 1,
                    vdb_rs::VdbLevel::Node3 => 8,
                    vdb_rs::VdbLevel::Node4 => 128,
                };
                ([p.x as i64, p.y as i64, p.z as i64], v, side)
            })
            .collect();
        Ok((items, voxel_size))
    }));
    let (items, voxel_size) = match read {
        Ok(Ok(r)) => r,
        Ok(Err(e)) => return Err(err(path, e)),
        Err(_) => return Err(err(path, "the OpenVDB reader could not parse this file (an unsupported feature)")),
    };
    if items.is_empty() {
        return Err(err(path, "the grid has no active voxels"));
    }
    if let Some((_, v, _)) = items.iter().find(|(_, v, _)| !v.is_finite()) {
        return Err(err(path, format!("a value is not finite ({v})")));
    }
    let lo = [0, 1, 2].map(|a| items.iter().map(|(p, _, _)| p[a]).min().unwrap_or(0));
    let hi = [0, 1, 2].map(|a| items.iter().map(|(p, _, s)| p[a] + s).max().unwrap_or(1));
    let dims = [0, 1, 2].map(|a| (hi[a] - lo[a]) as usize);
    if let Some(a) = (0..3).find(|&a| dims[a] > MAX_DIM as usize) {
        return Err(err(path, format!("the active box is {} voxels on axis {a} (at most {MAX_DIM})", dims[a])));
    }
    if dims.iter().product::<usize>() > 1 << 30 {
        return Err(err(path, format!("the active box {dims:?} holds more than 2^30 voxels")));
    }
    // The band's half-width: the largest |value| (a level set's background).
    let background = items.iter().map(|(_, v, _)| v.abs()).fold(0f32, f32::max);
    let mut values = vec![0f32; dims.iter().product()];
    let mut active = vec![false; values.len()];
    for (p, v, side) in &items {
        for z in 0..*side {
            for y in 0..*side {
                for x in 0..*side {
                    let g = [p[0] + x - lo[0], p[1] + y - lo[1], p[2] + z - lo[2]].map(|c| c as usize);
                    let i = g[0] + dims[0] * (g[1] + dims[1] * g[2]);
                    values[i] = *v;
                    active[i] = true;
                }
            }
        }
    }
    Ok(Dense { dims, values, active, background, voxel_size })
}

/// A fog volume (float density, background 0) as a scan: samples in `[0,1]` are kept,
/// larger ranges are divided by the maximum. Spacing is the grid's voxel size.
pub fn load_vdb_fog(path: &Path) -> Result<ScalarGrid, VolumeError> {
    let d = read_dense(path, &["density"])?;
    let max = d.values.iter().copied().fold(0f32, f32::max);
    if d.values.iter().any(|v| *v < 0.0) {
        return Err(err(path, "negative densities: is this a level set? (use it as a hypertexture shape)"));
    }
    let scale = if max > 1.0 { 1.0 / max } else { 1.0 };
    let dims = d.dims.map(|x| x as u32);
    Ok(ScalarGrid { dims, spacing: d.voxel_size.map(|s| s as f32), data: d.values.iter().map(|v| v * scale).collect() })
}

/// A level set as a signed distance grid over the unit cube, its band's box centred with
/// `margin` (unit-cube units) on every side (see the module docs).
pub fn load_vdb_level_set(path: &Path, margin: f64) -> Result<SdfGrid, VolumeError> {
    if !(margin.is_finite() && (0.0..0.5).contains(&margin)) {
        return Err(err(path, format!("margin = {margin} must be in [0, 0.5)")));
    }
    let d = read_dense(path, &["surface", "ls_sphere", "level_set"])?;
    // Distances are in world units: voxels are `voxel_size` long (uniform in a level set).
    let vs = d.voxel_size[0];
    if !(vs.is_finite() && vs > 0.0) || d.voxel_size.iter().any(|s| (s - vs).abs() > 1e-6 * vs) {
        return Err(err(path, format!("voxel size {:?}: a level set needs one uniform, positive voxel size", d.voxel_size)));
    }
    let to_voxels = (1.0 / vs) as f32;
    let w = d.background * to_voxels;
    if !(w > 0.0) {
        return Err(err(path, "the level set's band is empty"));
    }
    let largest = d.dims.iter().max().copied().unwrap_or(1);
    let side = ((largest as f64 / (1.0 - 2.0 * margin)).ceil() as usize).max(largest + 2);
    if side > 256 {
        return Err(err(path, format!("the level set needs a {side}^3 grid (at most 256^3)")));
    }
    // The box, centred in the cube; outside the band unknown until the flood fill.
    let off = d.dims.map(|x| (side - x) / 2);
    let idx = |g: [usize; 3]| g[0] + side * (g[1] + side * g[2]);
    let mut v = vec![f32::NAN; side * side * side];
    let mut banded = vec![false; side * side * side];
    for z in 0..d.dims[2] {
        for y in 0..d.dims[1] {
            for x in 0..d.dims[0] {
                let i = x + d.dims[0] * (y + d.dims[1] * z);
                if d.active[i] {
                    let j = idx([x + off[0], y + off[1], z + off[2]]);
                    v[j] = d.values[i] * to_voxels;
                    banded[j] = true;
                }
            }
        }
    }
    // Outside: reachable from the cube's border without entering the band.
    let mut queue = VecDeque::new();
    for z in 0..side {
        for y in 0..side {
            for x in 0..side {
                let border = [x, y, z].iter().any(|&c| c == 0 || c == side - 1);
                if border && v[idx([x, y, z])].is_nan() {
                    v[idx([x, y, z])] = w;
                    queue.push_back([x, y, z]);
                }
            }
        }
    }
    while let Some(g) = queue.pop_front() {
        for a in 0..3 {
            for s in [-1i64, 1] {
                let c = g[a] as i64 + s;
                if c < 0 || c >= side as i64 {
                    continue;
                }
                let mut n = g;
                n[a] = c as usize;
                if v[idx(n)].is_nan() {
                    v[idx(n)] = w;
                    queue.push_back(n);
                }
            }
        }
    }
    // Off the band: w + the distance to the band; enclosed voxels (still unknown) inside.
    let (edt, nearest) = distance_to(&banded, side);
    // Off the band: the nearest band voxel's distance plus the way to it, then lowered to
    // the smallest `|d_j| + |i − j|` over the 26 neighbours (two chamfer sweeps), so no step
    // between neighbours exceeds their distance (the nearest band voxel is not always the
    // one through which the surface is nearest).
    let mut mag: Vec<f32> = (0..v.len()).map(|i| if banded[i] { v[i].abs() } else { v[nearest[i]].abs() + edt[i] }).collect();
    let offsets: Vec<([i64; 3], f32)> = (0..27)
        .map(|o| [o % 3 - 1, (o / 3) % 3 - 1, o / 9 - 1])
        .filter(|d| *d != [0, 0, 0])
        .map(|d| (d, ((d[0] * d[0] + d[1] * d[1] + d[2] * d[2]) as f32).sqrt()))
        .collect();
    let before = |d: &[i64; 3]| (d[2], d[1], d[0]) < (0, 0, 0);
    for forward in [true, false] {
        let half: Vec<_> = offsets.iter().filter(|(d, _)| before(d) == forward).collect();
        for step in 0..side * side * side {
            let i = if forward { step } else { side * side * side - 1 - step };
            if banded[i] {
                continue;
            }
            let g = [i % side, (i / side) % side, i / (side * side)].map(|c| c as i64);
            for (d, len) in &half {
                let n = [g[0] + d[0], g[1] + d[1], g[2] + d[2]];
                if n.iter().all(|&c| c >= 0 && c < side as i64) {
                    let j = idx(n.map(|c| c as usize));
                    mag[i] = mag[i].min(mag[j] + len);
                }
            }
        }
    }
    let unit = 1.0 / side as f32;
    let values = (0..v.len())
        .map(|i| {
            let d = if banded[i] {
                v[i]
            } else if v[i].is_nan() {
                -mag[i]
            } else {
                mag[i]
            };
            d * unit
        })
        .collect();
    Ok(SdfGrid::from_values(side as u32, values))
}

/// Euclidean distance (voxels) from every voxel of a `side^3` grid to the nearest `site`,
/// and that site's index: the squared distance transform of Felzenszwalb and Huttenlocher
/// (2012), one axis after the other, carrying the nearest site along.
fn distance_to(site: &[bool], side: usize) -> (Vec<f32>, Vec<usize>) {
    const FAR: f64 = 1e20;
    let mut d: Vec<f64> = site.iter().map(|&s| if s { 0.0 } else { FAR }).collect();
    let mut id: Vec<usize> = (0..site.len()).collect();
    let (mut line, mut line_id) = (vec![0f64; side], vec![0usize; side]);
    let (mut out, mut out_id) = (vec![0f64; side], vec![0usize; side]);
    let stride = [1, side, side * side];
    for a in 0..3 {
        let (s1, s2) = (stride[(a + 1) % 3], stride[(a + 2) % 3]);
        for j in 0..side {
            for k in 0..side {
                let base = j * s1 + k * s2;
                for q in 0..side {
                    line[q] = d[base + q * stride[a]];
                    line_id[q] = id[base + q * stride[a]];
                }
                lower_envelope(&line, &mut out, &mut |q, p| out_id[q] = line_id[p]);
                for q in 0..side {
                    d[base + q * stride[a]] = out[q];
                    id[base + q * stride[a]] = out_id[q];
                }
            }
        }
    }
    (d.into_iter().map(|x| x.sqrt() as f32).collect(), id)
}

/// `out[q] = min_p (q − p)² + f[p]`, the lower envelope of parabolas rooted at `f`; `pick(q,
/// p)` is told the minimising `p` of each `q`.
fn lower_envelope(f: &[f64], out: &mut [f64], pick: &mut impl FnMut(usize, usize)) {
    let n = f.len();
    let (mut v, mut z) = (vec![0usize; n], vec![0f64; n + 1]);
    let mut k = 0;
    z[0] = f64::NEG_INFINITY;
    z[1] = f64::INFINITY;
    for q in 1..n {
        let mut s;
        loop {
            let p = v[k];
            s = ((f[q] + (q * q) as f64) - (f[p] + (p * p) as f64)) / (2.0 * (q as f64 - p as f64));
            if s <= z[k] && k > 0 {
                k -= 1;
            } else {
                break;
            }
        }
        k += 1;
        v[k] = q;
        z[k] = s;
        z[k + 1] = f64::INFINITY;
    }
    let mut k = 0;
    for (q, o) in out.iter_mut().enumerate() {
        while z[k + 1] < q as f64 {
            k += 1;
        }
        let p = v[k];
        *o = (q as f64 - p as f64).powi(2) + f[p];
        pick(q, p);
    }
}
