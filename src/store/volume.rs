//! [`StoreVolume`]: an OME-Zarr store as a brick producer (paper §3, §7 Example 1 with the
//! data on disk instead of in memory).
//!
//! * **Levels.** The octree is an `N = 2` tree of `M^3` bricks (`M` from the store's
//!   attribute, else 16) whose finest level `max_level` has at least level 0's extent:
//!   `M·2^max_level ≥` the largest axis. Dataset `k` is tree level `max_level − k`; the
//!   data sits at the lattice's origin corner and the rest of the lattice is 0, as for
//!   [`crate::production::explicit::ExplicitVolume`].
//! * **Coarser than the store.** Tree levels above the coarsest dataset are the box filter
//!   of that dataset, computed once at open (it is read whole, so it must be small: at most
//!   [`MAX_RAM_LEVEL_VOXELS`] voxels, otherwise the error asks for more levels).
//! * **Bricks.** A brick with its apron is one read of the voxels it spans
//!   (`zarrs::Array::retrieve_array_subset`, which decodes only the chunks, or for sharded
//!   arrays the subchunks, it overlaps, the shard indexes kept once read),
//!   clamp-to-edge at the lattice border, 0 past the data. Integer samples are normalised
//!   by their type's range; floats are taken as they are.
//! * **Tiles.** The streaming stages ask for a node's `N^3` children at once
//!   (`BrickProducer::try_produce_children`): the children the summary does not settle are
//!   one read of the region they span together (a tile with its apron, `(2M+2)^3` voxels),
//!   so a tile costs one range request per shard it overlaps instead of one per brick and
//!   shard, and each subchunk is decoded once. The same bricks as brick by brick, bit for bit.
//! * **Empty and constant nodes.** With the store's min/max summary a node is constant iff
//!   every brick of its 3×3×3 neighbourhood has `min = max = v` (a superset of the node's
//!   region grown by one voxel, the test `ExplicitVolume` makes exactly), known before any
//!   read. Without a summary only a finest-level brick can be found constant, from the
//!   voxels it read (its apron is that grown region); coarser nodes are bricks.
//! * **Failures.** A read that fails (a checksum mismatch, a missing or truncated file) is
//!   an error for that tile: it is logged once per region with the store and the voxels,
//!   counted, and the parent keeps its coarser data (the tile is tried again, then given
//!   up: `crate::cache::retry`).

use std::collections::HashSet;
use std::path::Path;
use std::sync::Mutex;
use std::sync::atomic::{AtomicU64, Ordering};

use zarrs::array::{ArrayShardedReadableExt, ArraySubset, CodecOptions, data_type};

use super::layout::{LevelArray, MAX_SHARD_INDEXES, StoreError, StoreLayout};
use crate::production::{BrickProducer, NodeContent, Produced, VolumeInfo, fill_brick};
use crate::structure::addressing::NodeKey;
use crate::structure::{APRON, Voxel};

/// The brick size of a store that does not name one.
pub const DEFAULT_BRICK: u32 = 16;

/// Most voxels (times channels) of the coarsest dataset, read whole at open.
pub const MAX_RAM_LEVEL_VOXELS: u64 = 1 << 27;

/// An OME-Zarr store drawn brick by brick.
pub struct StoreVolume {
    layout: StoreLayout,
    info: VolumeInfo,
    /// Tree levels `0..first_store_level`: lattices of `C` floats per voxel, x fastest.
    coarse: Vec<Vec<f32>>,
    /// The tree level of the coarsest dataset read from the store.
    first_store_level: u32,
    /// Per tree level, when known: `2·C` floats per brick (min, max per channel), x fastest.
    summary: Vec<Option<Vec<f32>>>,
    failures: AtomicU64,
    logged: Mutex<HashSet<(u32, [u64; 3])>>,
}

fn idx(side: u64, g: [u64; 3]) -> usize {
    (g[0] + side * (g[1] + side * g[2])) as usize
}

/// Reads `lo..hi` (x, y, z, inside the level's shape) of `level` as `channels` floats per
/// voxel, x fastest.
fn read_region(layout: &StoreLayout, level: &LevelArray, lo: [u64; 3], hi: [u64; 3]) -> Result<Vec<f32>, StoreError> {
    let c = layout.channels as u64;
    let dims = level.array.shape();
    let ranges: Vec<std::ops::Range<u64>> = (0..dims.len())
        .map(|i| match level.spatial.iter().position(|&s| s == i) {
            Some(a) => lo[a]..hi[a],
            None if Some(i) == level.channel => 0..c,
            None => 0..1,
        })
        .collect();
    let subset = ArraySubset::new_with_ranges(&ranges);
    let read_err = |why: String| StoreError::Read { store: layout.root.clone(), array: level.path.clone(), lo, hi, why };
    let array = &level.array;
    let dt = array.data_type();
    macro_rules! get {
        ($t:ty, $f:expr) => {{
            let v: Vec<$t> = match &level.shard_indexes {
                Some(cache) => {
                    if cache.len() > MAX_SHARD_INDEXES {
                        cache.clear();
                    }
                    array.retrieve_array_subset_sharded_opt(cache, &subset, &CodecOptions::default())
                }
                None => array.retrieve_array_subset(&subset),
            }
            .map_err(|e| read_err(e.to_string()))?;
            v.into_iter().map($f).collect::<Vec<f32>>()
        }};
    }
    let raw: Vec<f32> = if *dt == data_type::uint8() {
        get!(u8, |x| x as f32 / 255.0)
    } else if *dt == data_type::uint16() {
        get!(u16, |x| x as f32 / 65535.0)
    } else if *dt == data_type::int16() {
        get!(i16, |x| (x as f32 + 32768.0) / 65535.0)
    } else if *dt == data_type::float32() {
        get!(f32, |x| x)
    } else if *dt == data_type::float64() {
        get!(f64, |x| x as f32)
    } else {
        return Err(StoreError::Unsupported {
            store: layout.root.clone(),
            array: level.path.clone(),
            why: format!("data type {dt} (supported: uint8, uint16, int16, float32, float64)"),
        });
    };
    // C-order over the subset's extents → x fastest with the channels innermost.
    let ext: Vec<u64> = ranges.iter().map(|r| r.end - r.start).collect();
    let mut stride = vec![1u64; ext.len()];
    for i in (0..ext.len().saturating_sub(1)).rev() {
        stride[i] = stride[i + 1] * ext[i + 1];
    }
    let [sx, sy, sz] = level.spatial.map(|i| stride[i]);
    let sc = level.channel.map_or(0, |i| stride[i]);
    let n = [0, 1, 2].map(|a| hi[a] - lo[a]);
    let mut out = Vec::with_capacity((n[0] * n[1] * n[2] * c) as usize);
    for z in 0..n[2] {
        for y in 0..n[1] {
            for x in 0..n[0] {
                let base = x * sx + y * sy + z * sz;
                for ch in 0..c {
                    let v = raw[(base + ch * sc) as usize];
                    if !v.is_finite() {
                        return Err(read_err(format!("sample at {:?} is not finite", [lo[0] + x, lo[1] + y, lo[2] + z])));
                    }
                    out.push(v);
                }
            }
        }
    }
    Ok(out)
}

/// A node holding only `v`: empty for 0, else constant; terminal either way.
fn uniform(v: Voxel) -> Produced {
    Produced { content: if v == [0.0; 4] { NodeContent::Empty } else { NodeContent::Constant(v) }, terminal: true }
}

/// Box filter of a zero-padded `(2·side)^3` lattice of `c` channels into `side^3`.
fn halve(below: &[f32], side: u64, c: usize) -> Vec<f32> {
    let mut out = vec![0f32; (side * side * side) as usize * c];
    for z in 0..side {
        for y in 0..side {
            for x in 0..side {
                for ch in 0..c {
                    let mut sum = 0f64;
                    for o in 0..8u64 {
                        let g = [2 * x + (o & 1), 2 * y + ((o >> 1) & 1), 2 * z + (o >> 2)];
                        sum += below[idx(2 * side, g) * c + ch] as f64;
                    }
                    out[idx(side, [x, y, z]) * c + ch] = (sum / 8.0) as f32;
                }
            }
        }
    }
    out
}

/// Min/max per brick of the level above: the reduction of 2×2×2 child bricks (absent
/// children, past the data, are 0); `grid_below` and `grid` bricks per axis (x, y, z).
/// The reader's levels above the store and the writer's summary levels both use it.
pub(super) fn halve_summary(below: &[f32], grid_below: [u64; 3], grid: [u64; 3], c: usize) -> Vec<f32> {
    let at = |g: [u64; 3], s: [u64; 3]| (g[0] + s[0] * (g[1] + s[1] * g[2])) as usize;
    let mut out = vec![0f32; grid.iter().product::<u64>() as usize * 2 * c];
    for z in 0..grid[2] {
        for y in 0..grid[1] {
            for x in 0..grid[0] {
                for ch in 0..c {
                    let (mut lo, mut hi) = (f32::INFINITY, f32::NEG_INFINITY);
                    for o in 0..8u64 {
                        let g = [2 * x + (o & 1), 2 * y + ((o >> 1) & 1), 2 * z + (o >> 2)];
                        let (a, b) = if (0..3).all(|a| g[a] < grid_below[a]) {
                            let i = at(g, grid_below) * 2 * c + 2 * ch;
                            (below[i], below[i + 1])
                        } else {
                            (0.0, 0.0)
                        };
                        lo = lo.min(a);
                        hi = hi.max(b);
                    }
                    let i = at([x, y, z], grid) * 2 * c + 2 * ch;
                    out[i] = lo;
                    out[i + 1] = hi;
                }
            }
        }
    }
    out
}

impl StoreVolume {
    /// Opens the OME-Zarr store at `root` (a directory).
    pub fn open(root: &Path) -> Result<Self, StoreError> {
        Self::from_layout(StoreLayout::open(root)?)
    }

    /// Opens the store at `s3://bucket/key` ([`super::remote`]), at `endpoint` if given.
    pub fn open_s3(address: &str, endpoint: Option<&str>) -> Result<Self, StoreError> {
        Self::from_layout(StoreLayout::open_s3(address, endpoint)?)
    }

    pub fn from_layout(layout: StoreLayout) -> Result<Self, StoreError> {
        let m = layout.brick.unwrap_or(DEFAULT_BRICK);
        let largest = *layout.levels[0].shape.iter().max().expect("three axes");
        let mut max_level = 0;
        while (m as u64) << max_level < largest {
            max_level += 1;
        }
        if max_level > 24 {
            return Err(StoreError::Unsupported {
                store: layout.root.clone(),
                array: layout.levels[0].path.clone(),
                why: format!("{largest} voxels per axis is deeper than 2^24 bricks"),
            });
        }
        // Datasets coarser than one brick add nothing.
        let used = (layout.levels.len() as u32).min(max_level + 1);
        let first_store_level = max_level + 1 - used;
        let c = layout.channels;
        let coarsest = &layout.levels[(used - 1) as usize];
        // Tree levels above the store: the coarsest dataset, zero-padded, box-filtered.
        let mut coarse: Vec<Vec<f32>> = Vec::new();
        if first_store_level > 0 {
            let side = (m as u64) << first_store_level;
            if side.pow(3) * c as u64 > MAX_RAM_LEVEL_VOXELS {
                return Err(StoreError::Unsupported {
                    store: layout.root.clone(),
                    array: coarsest.path.clone(),
                    why: format!(
                        "the coarsest level is {:?} voxels; the levels above it are filtered in memory from it, which needs at most {MAX_RAM_LEVEL_VOXELS} voxels: add coarser levels (`gigavoxels import` writes them)",
                        coarsest.shape
                    ),
                });
            }
            let data = read_region(&layout, coarsest, [0; 3], coarsest.shape)?;
            let s = coarsest.shape;
            let mut lattice = vec![0f32; side.pow(3) as usize * c];
            for z in 0..s[2] {
                for y in 0..s[1] {
                    let src = (s[0] * (y + s[1] * z)) as usize * c;
                    let dst = idx(side, [0, y, z]) * c;
                    lattice[dst..dst + s[0] as usize * c].copy_from_slice(&data[src..src + s[0] as usize * c]);
                }
            }
            for l in (0..first_store_level).rev() {
                let next = halve(coarse.first().map_or(&lattice[..], |v| &v[..]), (m as u64) << l, c);
                coarse.insert(0, next);
            }
        }
        // The summary, per dataset, then reduced for the levels above the store.
        let mut summary: Vec<Option<Vec<f32>>> = vec![None; max_level as usize + 1];
        if let Some(prefix) = &layout.summary {
            for k in 0..used {
                let level = max_level - k;
                let path = format!("/{}/{k}", prefix.trim_matches('/'));
                let array = zarrs::array::Array::open(layout.storage.clone(), &path).map_err(|e| StoreError::Unsupported {
                    store: layout.root.clone(),
                    array: path.clone(),
                    why: format!("summary: {e}"),
                })?;
                let shape = layout.levels[k as usize].shape;
                let grid = shape.map(|s| s.div_ceil(m as u64));
                let want = vec![grid[2], grid[1], grid[0], 2 * c as u64];
                if array.shape() != want.as_slice() {
                    return Err(StoreError::Unsupported {
                        store: layout.root.clone(),
                        array: path,
                        why: format!("summary shape {:?}, expected {want:?}", array.shape()),
                    });
                }
                let v: Vec<f32> = array.retrieve_array_subset(&array.subset_all()).map_err(|e| StoreError::Read {
                    store: layout.root.clone(),
                    array: path.clone(),
                    lo: [0; 3],
                    hi: grid,
                    why: e.to_string(),
                })?;
                // Onto the full 2^level brick grid (bricks past the data are 0).
                let side = 1u64 << level;
                let mut full = vec![0f32; side.pow(3) as usize * 2 * c];
                for z in 0..grid[2] {
                    for y in 0..grid[1] {
                        for x in 0..grid[0] {
                            let src = (x + grid[0] * (y + grid[1] * z)) as usize * 2 * c;
                            let dst = idx(side, [x, y, z]) * 2 * c;
                            full[dst..dst + 2 * c].copy_from_slice(&v[src..src + 2 * c]);
                        }
                    }
                }
                summary[level as usize] = Some(full);
            }
            for l in (0..first_store_level).rev() {
                let below = summary[l as usize + 1].as_ref().expect("the level below has a summary");
                summary[l as usize] = Some(halve_summary(below, [1 << (l + 1); 3], [1 << l; 3], c));
            }
        }
        let info = VolumeInfo {
            n: 2,
            m,
            max_level,
            kind: layout.kind,
            sigma_scale: layout.sigma_scale,
            scale_free: false,
            surface_steps: layout.surface_steps,
            binary: false,
        };
        Ok(StoreVolume { layout, info, coarse, first_store_level, summary, failures: AtomicU64::new(0), logged: Mutex::new(HashSet::new()) })
    }

    /// Physical size of a level-0 voxel `(x, y, z)`.
    pub fn spacing(&self) -> [f32; 3] {
        self.layout.spacing
    }

    /// The spatial shape of dataset 0 `(x, y, z)`.
    pub fn dims(&self) -> [u64; 3] {
        self.layout.levels[0].shape
    }

    /// Reads that failed since the store was opened.
    pub fn failures(&self) -> u64 {
        self.failures.load(Ordering::Relaxed)
    }

    pub fn layout(&self) -> &StoreLayout {
        &self.layout
    }

    fn voxel(&self, v: &[f32]) -> Voxel {
        if self.layout.channels == 4 { [v[0], v[1], v[2], v[3]] } else { [v[0], 0.0, 0.0, 0.0] }
    }

    /// `Some(v)` iff the summary says every brick around `key` holds only `v`.
    fn constant_from_summary(&self, key: NodeKey) -> Option<Option<Voxel>> {
        let s = self.summary[key.level as usize].as_ref()?;
        let c = self.layout.channels;
        let side = 1u64 << key.level;
        let lo = key.coord.map(|x| x.saturating_sub(1));
        let hi = key.coord.map(|x| (x + 1).min(side - 1));
        let first = idx(side, key.coord) * 2 * c;
        let v: Vec<f32> = (0..c).map(|ch| s[first + 2 * ch]).collect();
        for z in lo[2]..=hi[2] {
            for y in lo[1]..=hi[1] {
                for x in lo[0]..=hi[0] {
                    let i = idx(side, [x, y, z]) * 2 * c;
                    if (0..c).any(|ch| s[i + 2 * ch] != v[ch] || s[i + 2 * ch + 1] != v[ch]) {
                        return Some(None);
                    }
                }
            }
        }
        Some(Some(self.voxel(&v)))
    }

    /// The lattice voxels `key`'s brick reads (apron included, clamped), within the data;
    /// `None` when the brick lies wholly past the data.
    fn span(&self, key: NodeKey) -> Option<([u64; 3], [u64; 3])> {
        let level = &self.layout.levels[(self.info.max_level - key.level) as usize];
        let m = self.info.m as u64;
        let last = self.info.voxels_per_axis(key.level) - 1;
        let lo = key.coord.map(|x| (x * m).saturating_sub(APRON as u64));
        let hi = [0, 1, 2].map(|a| (key.coord[a] * m + m + APRON as u64).min(last + 1).min(level.shape[a]));
        (0..3).all(|a| lo[a] < hi[a]).then_some((lo, hi))
    }

    /// Fills `key`'s brick from `data`, the voxels `lo..hi` of its level (0 past the data).
    fn fill_from(&self, key: NodeKey, brick: &mut [Voxel], lo: [u64; 3], hi: [u64; 3], data: &[f32]) {
        let c = self.layout.channels;
        let n = [0, 1, 2].map(|a| hi[a] - lo[a]);
        fill_brick(&self.info, key, brick, |g| {
            if (0..3).any(|a| g[a] >= hi[a]) {
                [0.0; 4]
            } else {
                let l = [g[0] - lo[0], g[1] - lo[1], g[2] - lo[2]];
                self.voxel(&data[((l[0] + n[0] * (l[1] + n[1] * l[2])) as usize) * c..])
            }
        });
    }

    /// Fills the bricks of `keys` (one level, at or below the coarsest dataset) with one
    /// read of the region they span together.
    fn fill(&self, keys: &[NodeKey], bricks: &mut [&mut [Voxel]]) -> Result<(), StoreError> {
        let c = self.layout.channels;
        let level = keys[0].level;
        if level < self.first_store_level {
            let lattice = &self.coarse[level as usize];
            let side = self.info.voxels_per_axis(level);
            for (key, brick) in keys.iter().zip(bricks.iter_mut()) {
                fill_brick(&self.info, *key, brick, |g| self.voxel(&lattice[idx(side, g) * c..]));
            }
            return Ok(());
        }
        let spans: Vec<_> = keys.iter().map(|k| self.span(*k)).collect();
        let (mut lo, mut hi) = ([u64::MAX; 3], [0u64; 3]);
        for (l, h) in spans.iter().flatten() {
            for a in 0..3 {
                lo[a] = lo[a].min(l[a]);
                hi[a] = hi[a].max(h[a]);
            }
        }
        let data = if spans.iter().any(Option::is_some) {
            read_region(&self.layout, &self.layout.levels[(self.info.max_level - level) as usize], lo, hi)?
        } else {
            Vec::new()
        };
        for ((key, brick), span) in keys.iter().zip(bricks.iter_mut()).zip(&spans) {
            match span {
                Some(_) => self.fill_from(*key, brick, lo, hi, &data),
                None => brick.iter_mut().for_each(|v| *v = [0.0; 4]),
            }
        }
        Ok(())
    }

    /// What `key` is once its brick is filled: without a summary, a finest brick whose
    /// voxels (its grown region) are all one value is constant.
    fn classify_filled(&self, key: NodeKey, brick: &[Voxel]) -> Produced {
        let terminal = key.level >= self.info.max_level;
        if terminal && self.summary[key.level as usize].is_none() && brick.iter().all(|v| *v == brick[0]) {
            return uniform(brick[0]);
        }
        Produced { content: NodeContent::Brick, terminal }
    }

    /// A node the summary knows to be empty or constant, without a read.
    fn known(&self, key: NodeKey) -> Option<Produced> {
        Some(uniform(self.constant_from_summary(key)??))
    }

    fn report(&self, key: NodeKey, e: &StoreError) {
        self.failures.fetch_add(1, Ordering::Relaxed);
        if self.logged.lock().map(|mut l| l.insert((key.level, key.coord))).unwrap_or(false) {
            bevy::log::error!("gigavoxels: {e} (node level {} at {:?}; drawn coarser)", key.level, key.coord);
        }
    }
}

impl BrickProducer for StoreVolume {
    fn info(&self) -> VolumeInfo {
        self.info
    }

    fn produce(&self, key: NodeKey, brick: &mut [Voxel]) -> Produced {
        // The infallible form (the oracle, preloads): an unreadable brick is drawn empty.
        self.try_produce(key, brick).unwrap_or(Produced { content: NodeContent::Empty, terminal: true })
    }

    fn try_produce(&self, key: NodeKey, brick: &mut [Voxel]) -> Result<Produced, String> {
        if let Some(p) = self.known(key) {
            return Ok(p);
        }
        if let Err(e) = self.fill(&[key], &mut [&mut *brick]) {
            self.report(key, &e);
            return Err(e.to_string());
        }
        Ok(self.classify_filled(key, brick))
    }

    /// One read for the children the summary does not settle (the region they span
    /// together): a tile costs one range request per shard instead of one per brick and
    /// shard, and each subchunk is decoded once. Bit for bit [`Self::try_produce`] per child.
    fn try_produce_children(&self, parent: NodeKey) -> Option<Result<Vec<(Produced, Vec<Voxel>)>, String>> {
        let n = self.info.n;
        let keys: Vec<NodeKey> = (0..n.pow(3)).map(|c| parent.child(n, crate::structure::addressing::child_offset(n, c))).collect();
        let known: Vec<Option<Produced>> = keys.iter().map(|k| self.known(*k)).collect();
        let mut bricks: Vec<Vec<Voxel>> = known.iter().map(|k| if k.is_some() { Vec::new() } else { vec![[0f32; 4]; self.info.brick_len()] }).collect();
        let read: Vec<NodeKey> = keys.iter().zip(&known).filter(|(_, k)| k.is_none()).map(|(key, _)| *key).collect();
        if !read.is_empty() {
            let mut slots: Vec<&mut [Voxel]> = bricks.iter_mut().filter(|b| !b.is_empty()).map(|b| b.as_mut_slice()).collect();
            if let Err(e) = self.fill(&read, &mut slots) {
                self.report(read[0], &e);
                return Some(Err(e.to_string()));
            }
        }
        Some(Ok(keys
            .iter()
            .zip(known)
            .zip(bricks)
            .map(|((key, k), brick)| match k {
                Some(p) => (p, brick),
                None => (self.classify_filled(*key, &brick), brick),
            })
            .collect()))
    }

    fn sample_f64(&self, p: [f64; 3]) -> [f64; 4] {
        // Trilinear over dataset 0, read around the point (the oracle's few samples).
        let level = &self.layout.levels[0];
        let side = self.info.voxels_per_axis(self.info.max_level);
        let mut i = [[0u64; 2]; 3];
        let mut f = [0f64; 3];
        for a in 0..3 {
            let x = p[a] * side as f64 - 0.5;
            let fl = x.floor();
            f[a] = (x - fl).clamp(0.0, 1.0);
            let clamp = |v: f64| (v.max(0.0) as u64).min(side - 1);
            i[a] = [clamp(fl), clamp(fl + 1.0)];
        }
        let mut out = [0f64; 4];
        for corner in 0..8usize {
            let d = [corner & 1, (corner >> 1) & 1, corner >> 2];
            let w: f64 = (0..3).map(|a| if d[a] == 1 { f[a] } else { 1.0 - f[a] }).product();
            let g = [i[0][d[0]], i[1][d[1]], i[2][d[2]]];
            if w == 0.0 || (0..3).any(|a| g[a] >= level.shape[a]) {
                continue;
            }
            if let Ok(v) = read_region(&self.layout, level, g, g.map(|x| x + 1)) {
                let v = self.voxel(&v);
                for ch in 0..4 {
                    out[ch] += w * v[ch] as f64;
                }
            }
        }
        out
    }

    /// Bytes read from the store since it was opened (chunks, shard indices, metadata).
    fn bytes_read(&self) -> u64 {
        self.layout.metrics.bytes_read() as u64
    }

    fn name(&self) -> String {
        let [x, y, z] = self.dims();
        format!("OME-Zarr {} {x}x{y}x{z} ({} levels, m={})", self.layout.root.display(), self.layout.levels.len(), self.info.m)
    }
}
