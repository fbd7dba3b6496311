//! The explicit volume producer: a scanned grid, mipmapped and analysed for constant regions
//! (paper §7, Example 1: "mipmaps were precomputed and analysed for constant density"; the
//! mip levels are the node bricks of §5.2).
//!
//! * **Embedding.** The grid sits at the origin corner of the smallest cubic lattice of side
//!   `S = M·N^L0 ≥ max(dims)`, padded with 0. Level `l` of this *copy* has `M·N^l` voxels per
//!   axis, so level 0 is exactly one `M^3` brick of the whole cube.
//! * **Mipmaps.** Copy level `l-1` is the box filter of level `l`: each voxel is the mean of
//!   its `N^3` children, accumulated in f64, stored as a dense f32 array per level.
//! * **Tiling** (the paper's 1024^3 bone copied 8×8×8 to simulate 8192^3). With `T = N^t`
//!   the virtual volume is `T^3` copies and `max_level = L0 + t`. Nothing is copied: a
//!   virtual level `l ≥ t` reads copy level `l - t` with coordinates modulo the copy side.
//!   A coarser virtual voxel covers whole copy-level-0 voxels, so the box filter of the level
//!   below is periodic with period `M` per axis; each level `l < t` is stored as an `M^3`
//!   periodic array built by box-filtering level `l+1` (once a voxel spans whole copies this
//!   is the copy's mean). Every virtual voxel is thus exactly the box filter of its children.
//! * **Constant detection.** A min/max pyramid over the finest level. A node is constant `v`
//!   (`Empty` when `v = 0`) iff every finest voxel of its region, grown by one voxel of the
//!   node's own level on every side (clamped at the lattice border), equals `v`. The grown
//!   region holds every voxel any brick of the subtree reads, apron included, so a constant
//!   node's subtree would have been that constant everywhere. The growth is whole voxels of
//!   the node's level, so the test reads `(M+2)^3` min/max entries of that level. A node at
//!   a level `< t` spans whole copies: it is constant iff the copy is.
//! * **Bricks** are filled with [`fill_brick`] from the level's array (aprons from the
//!   same-level neighbours, clamp-to-edge at the lattice border), so aprons equal the
//!   neighbours' interiors bitwise.

use super::volume_file::{ScalarGrid, VolumeError};
use super::{BrickProducer, NodeContent, Produced, VolumeInfo, fill_brick};
use crate::structure::addressing::{NodeKey, pow_u64};
use crate::structure::{Voxel, VoxelKind};

/// Most voxels of one copy's finest level (8 GiB of f32).
const MAX_LATTICE_VOXELS: u64 = 1 << 31;

/// A scanned scalar volume as a [`BrickProducer`] (voxels `[s, 0, 0, 0]`).
#[derive(Clone, Debug)]
pub struct ExplicitVolume {
    info: VolumeInfo,
    dims: [u32; 3],
    spacing: [f32; 3],
    tiling: u32,
    /// `t = log_N(T)`.
    tile_levels: u32,
    /// Finest copy level `L0`.
    copy_levels: u32,
    /// Copy level `l`: `(M·N^l)^3` voxels, x fastest.
    mip: Vec<Vec<f32>>,
    /// Min and max of the finest voxels under each voxel of copy level `l < L0`.
    lo: Vec<Vec<f32>>,
    hi: Vec<Vec<f32>>,
    /// Virtual level `l < t`: `M^3` voxels, periodic with period `M`.
    coarse: Vec<Vec<f32>>,
    copy_min: f32,
    copy_max: f32,
}

fn index(side: u64, g: [u64; 3]) -> usize {
    (g[0] + side * (g[1] + side * g[2])) as usize
}

/// Box filter (mean of `n^3` children, f64) of a `(side·n)^3` level, reading children
/// through `child` so periodic levels can wrap.
fn box_filter(side: u64, n: u64, child: impl Fn([u64; 3]) -> f32) -> Vec<f32> {
    let mut out = Vec::with_capacity((side * side * side) as usize);
    let inv = 1.0 / (n * n * n) as f64;
    for z in 0..side {
        for y in 0..side {
            for x in 0..side {
                let mut sum = 0f64;
                for oz in 0..n {
                    for oy in 0..n {
                        for ox in 0..n {
                            sum += child([x * n + ox, y * n + oy, z * n + oz]) as f64;
                        }
                    }
                }
                out.push((sum * inv) as f32);
            }
        }
    }
    out
}

/// Min or max of `n^3` children.
fn reduce(side: u64, n: u64, child: impl Fn(usize) -> f32, pick: fn(f32, f32) -> f32) -> Vec<f32> {
    let cs = side * n;
    let mut out = Vec::with_capacity((side * side * side) as usize);
    for z in 0..side {
        for y in 0..side {
            for x in 0..side {
                let mut acc = child(index(cs, [x * n, y * n, z * n]));
                for o in 1..n * n * n {
                    let g = [x * n + o % n, y * n + (o / n) % n, z * n + o / (n * n)];
                    acc = pick(acc, child(index(cs, g)));
                }
                out.push(acc);
            }
        }
    }
    out
}

impl ExplicitVolume {
    /// Mipmaps and analyses `grid` for an `n^3`-tree of `m^3` bricks, tiled `tiling^3` times.
    /// `n ∈ 2..=4`, `m ∈ 2..=64`, `tiling` a power of `n` (1 = no tiling).
    pub fn new(grid: &ScalarGrid, n: u32, m: u32, tiling: u32) -> Result<Self, VolumeError> {
        let bad = |s: String| Err(VolumeError::BadParameters(s));
        if !(2..=4).contains(&n) {
            return bad(format!("N = {n} (supported: 2..=4)"));
        }
        if !(2..=64).contains(&m) {
            return bad(format!("M = {m} (supported: 2..=64)"));
        }
        let mut tile_levels = 0;
        let mut t = 1u64;
        while t < tiling as u64 {
            t *= n as u64;
            tile_levels += 1;
        }
        if tiling == 0 || t != tiling as u64 {
            return bad(format!("tiling = {tiling} (must be a power of N = {n})"));
        }
        let dims = grid.dims;
        let count = dims.iter().map(|&d| d as u64).product::<u64>();
        if dims.contains(&0) || count != grid.data.len() as u64 {
            return bad(format!("grid of {dims:?} voxels holds {} samples", grid.data.len()));
        }
        if let Some(i) = grid.data.iter().position(|v| !v.is_finite()) {
            return bad(format!("grid sample {i} is not finite"));
        }
        let (n64, m64) = (n as u64, m as u64);
        let largest = *dims.iter().max().unwrap_or(&1) as u64;
        let mut copy_levels = 0;
        while m64 * pow_u64(n, copy_levels) < largest {
            copy_levels += 1;
        }
        let side = m64 * pow_u64(n, copy_levels);
        if side.checked_pow(3).is_none_or(|v| v > MAX_LATTICE_VOXELS) {
            return bad(format!("a {side}^3 lattice is too large (at most {MAX_LATTICE_VOXELS} voxels)"));
        }
        // Finest level: the grid at the origin corner, zero padding.
        let mut finest = vec![0f32; (side * side * side) as usize];
        let [dx, dy, dz] = dims.map(|d| d as usize);
        for z in 0..dz {
            for y in 0..dy {
                let src = dx * (y + dy * z);
                let dst = index(side, [0, y as u64, z as u64]);
                finest[dst..dst + dx].copy_from_slice(&grid.data[src..src + dx]);
            }
        }
        let copy_min = finest.iter().copied().fold(f32::INFINITY, f32::min);
        let copy_max = finest.iter().copied().fold(f32::NEG_INFINITY, f32::max);
        // Pyramids, finest first, then reversed so index = level.
        let mut mip = vec![finest];
        let (mut lo, mut hi): (Vec<Vec<f32>>, Vec<Vec<f32>>) = (Vec::new(), Vec::new());
        for l in (0..copy_levels).rev() {
            let s = m64 * pow_u64(n, l);
            let below = mip.last().expect("finest level");
            let next = box_filter(s, n64, |g| below[index(s * n64, g)]);
            let (clo, chi) = match (lo.last(), hi.last()) {
                (Some(a), Some(b)) => (reduce(s, n64, |i| a[i], f32::min), reduce(s, n64, |i| b[i], f32::max)),
                _ => (reduce(s, n64, |i| below[i], f32::min), reduce(s, n64, |i| below[i], f32::max)),
            };
            mip.push(next);
            lo.push(clo);
            hi.push(chi);
        }
        mip.reverse();
        lo.reverse();
        hi.reverse();
        // Virtual levels coarser than the copies: M^3 periodic arrays.
        let mut coarse: Vec<Vec<f32>> = Vec::new();
        for _ in 0..tile_levels {
            let below = coarse.last().unwrap_or(&mip[0]);
            let next = box_filter(m64, n64, |g| below[index(m64, g.map(|c| c % m64))]);
            coarse.push(next);
        }
        coarse.reverse();
        let info = VolumeInfo {
            n,
            m,
            max_level: copy_levels + tile_levels,
            kind: VoxelKind::Scalar,
            sigma_scale: 1.0,
            scale_free: false,
            surface_steps: false,
            binary: false,
        };
        Ok(ExplicitVolume { info, dims, spacing: grid.spacing, tiling, tile_levels, copy_levels, mip, lo, hi, coarse, copy_min, copy_max })
    }

    /// Voxels per axis of one copy's finest level, `M·N^L0`.
    pub fn copy_side(&self) -> u64 {
        self.info.m as u64 * pow_u64(self.info.n, self.copy_levels)
    }

    /// Copies per axis, `T`.
    pub fn tiling(&self) -> u32 {
        self.tiling
    }

    /// The fraction of the unit cube the data spans per axis: `dims / S` untiled, and
    /// `((T-1)·S + dims) / (T·S)` tiled (the last copy's data ends there).
    pub fn data_extent(&self) -> [f32; 3] {
        let (s, t) = (self.copy_side() as f64, self.tiling as f64);
        self.dims.map(|d| (((t - 1.0) * s + d as f64) / (t * s)) as f32)
    }

    /// Physical size of the region [`Self::data_extent`] spans: `dims × spacing` untiled,
    /// `((T-1)·S + dims) × spacing` tiled.
    pub fn physical_size(&self) -> [f32; 3] {
        let lead = (self.tiling as f64 - 1.0) * self.copy_side() as f64;
        [0, 1, 2].map(|a| ((lead + self.dims[a] as f64) * self.spacing[a] as f64) as f32)
    }

    /// The value of voxel `g` of the virtual lattice at `level` (`g` inside `[0, M·N^level)^3`).
    pub fn voxel(&self, level: u32, g: [u64; 3]) -> f32 {
        let m = self.info.m as u64;
        if level < self.tile_levels {
            return self.coarse[level as usize][index(m, g.map(|c| c % m))];
        }
        let lc = level - self.tile_levels;
        let s = m * pow_u64(self.info.n, lc);
        self.mip[lc as usize][index(s, g.map(|c| c % s))]
    }

    /// `Some(v)` iff every finest voxel under the node's region, grown by one voxel of its
    /// level (clamped), equals `v`.
    fn constant_value(&self, key: NodeKey) -> Option<f32> {
        if key.level < self.tile_levels {
            return (self.copy_min == self.copy_max).then_some(self.copy_min);
        }
        let lc = key.level - self.tile_levels;
        let m = self.info.m as u64;
        let last = self.info.voxels_per_axis(key.level) - 1;
        let s = m * pow_u64(self.info.n, lc);
        let lo_g = key.coord.map(|c| (c * m).saturating_sub(1));
        let hi_g = key.coord.map(|c| (c * m + m).min(last));
        let range = |i: usize| -> (f32, f32) {
            if lc == self.copy_levels {
                let v = self.mip[lc as usize][i];
                (v, v)
            } else {
                (self.lo[lc as usize][i], self.hi[lc as usize][i])
            }
        };
        let v = range(index(s, lo_g.map(|c| c % s))).0;
        for z in lo_g[2]..=hi_g[2] {
            for y in lo_g[1]..=hi_g[1] {
                for x in lo_g[0]..=hi_g[0] {
                    let (a, b) = range(index(s, [x % s, y % s, z % s]));
                    if a != v || b != v {
                        return None;
                    }
                }
            }
        }
        Some(v)
    }
}

impl BrickProducer for ExplicitVolume {
    fn info(&self) -> VolumeInfo {
        self.info
    }

    fn produce(&self, key: NodeKey, brick: &mut [Voxel]) -> Produced {
        if let Some(v) = self.constant_value(key) {
            let content = if v == 0.0 { NodeContent::Empty } else { NodeContent::Constant([v, 0.0, 0.0, 0.0]) };
            return Produced { content, terminal: true };
        }
        fill_brick(&self.info, key, brick, |g| [self.voxel(key.level, g), 0.0, 0.0, 0.0]);
        Produced { content: NodeContent::Brick, terminal: key.level >= self.info.max_level }
    }

    fn sample_f64(&self, p: [f64; 3]) -> [f64; 4] {
        let s = self.copy_side();
        let virt = s * self.tiling as u64;
        let finest = &self.mip[self.copy_levels as usize];
        let mut i = [[0u64; 2]; 3];
        let mut f = [0f64; 3];
        for a in 0..3 {
            let x = p[a] * virt as f64 - 0.5;
            let fl = x.floor();
            f[a] = (x - fl).clamp(0.0, 1.0);
            let clamp = |v: f64| (v.max(0.0) as u64).min(virt - 1) % s;
            i[a] = [clamp(fl), clamp(fl + 1.0)];
        }
        let mut out = 0f64;
        for c in 0..8usize {
            let d = [c & 1, (c >> 1) & 1, c >> 2];
            let w: f64 = (0..3).map(|a| if d[a] == 1 { f[a] } else { 1.0 - f[a] }).product();
            if w != 0.0 {
                out += w * finest[index(s, [i[0][d[0]], i[1][d[1]], i[2][d[2]]])] as f64;
            }
        }
        [out, 0.0, 0.0, 0.0]
    }

    fn name(&self) -> String {
        let [x, y, z] = self.dims;
        let tiled = if self.tiling > 1 { format!(" tiled {t}x{t}x{t}", t = self.tiling) } else { String::new() };
        format!("explicit {x}x{y}x{z}{tiled} (n={}, m={})", self.info.n, self.info.m)
    }
}
