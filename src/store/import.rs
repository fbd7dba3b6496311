//! `gigavoxels import`: writes an OME-Zarr 0.5 store (Zarr v3) that [`super::StoreVolume`]
//! reads, from a raw or NIfTI scan or a built-in producer baked at one level.
//!
//! * **Layout.** Dataset `k` is level 0 halved `k` times (2×2×2 means, 0 past the data:
//!   the same filter and padding as the tree's lattice, so every level is the box filter of
//!   the finest), down to the first level that fits one brick. Shards of `S^3` voxels hold
//!   `M^3` subchunks, each `bytes → zstd → crc32c`; the shard index has its own crc32c.
//!   Scalars are `uint8` when the source is 8-bit, `float32` otherwise; materials are 4
//!   `float32` channels `(σr, σg, σb, σ)` on a leading `c` axis.
//! * **Summary.** `gigavoxels_minmax/k` holds the min and max of the finest voxels under each
//!   `M^3` brick of dataset `k` (per channel), so the reader knows empty and constant nodes
//!   without reading them.
//! * **Bounded memory.** Level 0 is written shard by shard from the source's reads of that
//!   shard's region (a raw file is read row by row at its offsets, never whole); level
//!   `k + 1` is made shard by shard from `(2S)^3` regions of level `k` read back from the
//!   store being written. The peak is a few shards plus the summary (`2·C` floats per brick),
//!   whatever the input's size: [`peak_bytes`].
//! * **Safety.** Everything is written under `OUT.partial` and renamed to `OUT` at the
//!   end, so an interrupted or failed import never leaves a store that opens; an existing
//!   `OUT` is never overwritten.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use serde_json::json;
use zarrs::array::codec::{Crc32cCodec, ZstdCodec};
use zarrs::array::{Array, ArrayBuilder, ArraySubset, data_type};
use zarrs::filesystem::FilesystemStore;
use zarrs::group::GroupBuilder;

use super::layout::{ATTRIBUTE, StoreError};
pub use super::source::{GridSource, ProducerSource, RawSource, Source};
use crate::structure::VoxelKind;

/// The summary arrays' prefix.
pub const SUMMARY: &str = "gigavoxels_minmax";

/// What to write.
#[derive(Clone, Copy, Debug)]
pub struct ImportOptions {
    /// Brick size the store is written for (its subchunk side). Default 16.
    pub brick: u32,
    /// Show a progress bar on a terminal.
    pub progress: bool,
    /// Store a scalar source as `uint8` (`round(255·v)`) whatever its type: 4× smaller than
    /// `float32`, for scans whose 8 bits are all there is.
    pub u8: bool,
}

impl Default for ImportOptions {
    fn default() -> Self {
        ImportOptions { brick: 16, progress: true, u8: false }
    }
}

/// What an import wrote.
#[derive(Clone, Debug, serde::Serialize)]
pub struct ImportReport {
    pub out: PathBuf,
    pub dims: [u64; 3],
    pub channels: usize,
    pub levels: u32,
    /// Voxels read from the source (level 0).
    pub voxels: u64,
    /// Bytes of the finished store on disk.
    pub store_bytes: u64,
    pub seconds: f64,
    /// The memory the import's own buffers may take at most ([`peak_bytes`]) and the
    /// source's ([`Source::buffer_bytes`]).
    pub buffer_bound_bytes: u64,
    /// The process's resident high-water mark at the end (Linux), where the caller measures
    /// it: `gigavoxels import` does, since it runs nothing else.
    pub peak_rss_bytes: Option<u64>,
}

/// Shard side for `c` channels: `(2S)^3·c` f32 (the next level's source region) ≤ 64 MiB.
pub fn shard_side(c: usize, brick: u32) -> u64 {
    let s = if c > 1 { 64 } else { 128 };
    (s / brick as u64).max(1) * brick as u64
}

/// The import's buffers at most: the next level's source region, one shard in and out
/// (twice, for the codec's copy) and the summary of level 0.
pub fn peak_bytes(dims: [u64; 3], c: usize, brick: u32) -> u64 {
    let s = shard_side(c, brick);
    let region = (2 * s).pow(3) * c as u64 * 4;
    let shard = s.pow(3) * c as u64 * 4;
    let summary: u64 = dims.iter().map(|d| d.div_ceil(brick as u64)).product::<u64>() * 2 * c as u64 * 4;
    region + 4 * shard + 2 * summary
}

fn dir_bytes(p: &Path) -> u64 {
    let mut total = 0;
    if let Ok(rd) = std::fs::read_dir(p) {
        for e in rd.flatten() {
            let path = e.path();
            total += if path.is_dir() { dir_bytes(&path) } else { e.metadata().map_or(0, |m| m.len()) };
        }
    }
    total
}

/// Writes `source` as an OME-Zarr store at `out` (which must not exist).
pub fn import(source: &dyn Source, out: &Path, opts: &ImportOptions) -> Result<ImportReport, StoreError> {
    let fail = |why: String| StoreError::Import { out: out.to_path_buf(), why };
    if !(2..=64).contains(&opts.brick) {
        return Err(fail(format!("brick {} must be in 2..=64", opts.brick)));
    }
    if out.exists() {
        return Err(fail("already exists; remove it or choose another --out (an import never overwrites)".into()));
    }
    let mut partial = out.as_os_str().to_owned();
    partial.push(".partial");
    let partial = PathBuf::from(partial);
    if partial.exists() {
        // An earlier import of the same name that did not finish: ours, never a valid store.
        std::fs::remove_dir_all(&partial).map_err(|e| fail(format!("removing the unfinished {}: {e}", partial.display())))?;
    }
    let start = std::time::Instant::now();
    let result = write_store(source, &partial, opts).map_err(fail);
    match result {
        Ok((levels, voxels)) => {
            std::fs::rename(&partial, out).map_err(|e| fail(format!("renaming {} to it: {e}", partial.display())))?;
            Ok(ImportReport {
                out: out.to_path_buf(),
                dims: source.dims(),
                channels: source.channels(),
                levels,
                voxels,
                store_bytes: dir_bytes(out),
                seconds: start.elapsed().as_secs_f64(),
                buffer_bound_bytes: peak_bytes(source.dims(), source.channels(), opts.brick) + source.buffer_bytes(shard_side(source.channels(), opts.brick)),
                peak_rss_bytes: None,
            })
        }
        Err(e) => {
            let _ = std::fs::remove_dir_all(&partial);
            Err(e)
        }
    }
}

type Store = Arc<FilesystemStore>;

fn zarr_err(e: impl std::fmt::Display) -> String {
    e.to_string()
}

/// Spatial shape of level `k`.
fn level_shape(dims: [u64; 3], k: u32) -> [u64; 3] {
    dims.map(|d| d.div_ceil(1 << k).max(1))
}

fn shape_of(s: [u64; 3], c: usize) -> Vec<u64> {
    let zyx = vec![s[2], s[1], s[0]];
    if c > 1 { [vec![c as u64], zyx].concat() } else { zyx }
}

fn create_level(store: &Store, k: u32, shape: [u64; 3], c: usize, s: u64, m: u64, eight_bit: bool) -> Result<Array<FilesystemStore>, String> {
    let chunk = shape_of([s; 3], c);
    let sub = shape_of([m; 3], c);
    let (dt, fill): (_, zarrs::array::FillValue) = if eight_bit { (data_type::uint8(), 0u8.into()) } else { (data_type::float32(), 0f32.into()) };
    let names: Vec<Option<String>> = if c > 1 {
        vec![Some("c".into()), Some("z".into()), Some("y".into()), Some("x".into())]
    } else {
        vec![Some("z".into()), Some("y".into()), Some("x".into())]
    };
    let array = ArrayBuilder::new(shape_of(shape, c), chunk, dt, fill)
        .subchunk_shape(sub)
        .bytes_to_bytes_codecs(vec![Arc::new(ZstdCodec::new(3, true)), Arc::new(Crc32cCodec::new())])
        .dimension_names(Some(names))
        .build(store.clone(), &format!("/{k}"))
        .map_err(zarr_err)?;
    array.store_metadata().map_err(zarr_err)?;
    Ok(array)
}

/// Writes one shard (`S^3` voxels at shard index `si`) from `data` (x fastest, `c` floats
/// per voxel, the shard's in-bounds region `n`), padded with 0.
fn store_shard(array: &Array<FilesystemStore>, si: [u64; 3], n: [u64; 3], data: &[f32], c: usize, s: u64, eight_bit: bool) -> Result<(), String> {
    let vox = (s * s * s) as usize;
    // Chunk layout: [c,] z, y, x, C-order.
    let mut f = vec![0f32; vox * c];
    for z in 0..n[2] {
        for y in 0..n[1] {
            for x in 0..n[0] {
                let src = ((x + n[0] * (y + n[1] * z)) as usize) * c;
                let dst = (x + s * (y + s * z)) as usize;
                for ch in 0..c {
                    f[ch * vox + dst] = data[src + ch];
                }
            }
        }
    }
    let idx = if c > 1 { vec![0, si[2], si[1], si[0]] } else { vec![si[2], si[1], si[0]] };
    if eight_bit {
        let b: Vec<u8> = f.iter().map(|v| (v.clamp(0.0, 1.0) * 255.0).round() as u8).collect();
        array.store_chunk(&idx, b).map_err(zarr_err)
    } else {
        array.store_chunk(&idx, f).map_err(zarr_err)
    }
}

/// Reads `lo..hi` of a level written so far, as the reader will see it (x fastest, `c`
/// floats per voxel).
fn read_back(array: &Array<FilesystemStore>, lo: [u64; 3], hi: [u64; 3], c: usize, eight_bit: bool) -> Result<Vec<f32>, String> {
    let mut ranges = vec![lo[2]..hi[2], lo[1]..hi[1], lo[0]..hi[0]];
    if c > 1 {
        ranges.insert(0, 0..c as u64);
    }
    let subset = ArraySubset::new_with_ranges(&ranges);
    let planar: Vec<f32> = if eight_bit {
        let v: Vec<u8> = array.retrieve_array_subset(&subset).map_err(zarr_err)?;
        v.into_iter().map(|x| x as f32 / 255.0).collect()
    } else {
        array.retrieve_array_subset(&subset).map_err(zarr_err)?
    };
    if c == 1 {
        return Ok(planar);
    }
    let vox = planar.len() / c;
    Ok((0..vox * c).map(|i| planar[(i % c) * vox + i / c]).collect())
}

/// Min and max per channel of every `m^3` brick of a shard's region of level 0 into
/// `summary` (`grid` bricks per axis). Shards are whole bricks, so each brick lies in one
/// region; a brick reaching past the data also holds the lattice's padding 0.
fn summarise(summary: &mut [f32], grid: [u64; 3], dims: [u64; 3], m: u64, lo: [u64; 3], n: [u64; 3], data: &[f32], c: usize) {
    let b0 = lo.map(|v| v / m);
    let b1 = [0, 1, 2].map(|a| (lo[a] + n[a]).div_ceil(m));
    for bz in b0[2]..b1[2] {
        for by in b0[1]..b1[1] {
            for bx in b0[0]..b1[0] {
                let b = [bx, by, bz];
                let at = ((bx + grid[0] * (by + grid[1] * bz)) as usize) * 2 * c;
                let padded = (0..3).any(|a| (b[a] + 1) * m > dims[a]);
                for ch in 0..c {
                    let (mut mn, mut mx) = if padded { (0f32, 0f32) } else { (f32::INFINITY, f32::NEG_INFINITY) };
                    for z in bz * m..((bz + 1) * m).min(lo[2] + n[2]) {
                        for y in by * m..((by + 1) * m).min(lo[1] + n[1]) {
                            for x in bx * m..((bx + 1) * m).min(lo[0] + n[0]) {
                                let v = data[(((x - lo[0]) + n[0] * ((y - lo[1]) + n[1] * (z - lo[2]))) as usize) * c + ch];
                                mn = mn.min(v);
                                mx = mx.max(v);
                            }
                        }
                    }
                    summary[at + 2 * ch] = mn;
                    summary[at + 2 * ch + 1] = mx;
                }
            }
        }
    }
}

fn write_store(source: &dyn Source, root: &Path, opts: &ImportOptions) -> Result<(u32, u64), String> {
    std::fs::create_dir_all(root).map_err(|e| format!("creating {}: {e}", root.display()))?;
    let store: Store = Arc::new(FilesystemStore::new(root).map_err(zarr_err)?);
    let dims = source.dims();
    let c = source.channels();
    let m = opts.brick as u64;
    let s = shard_side(c, opts.brick);
    if opts.u8 && c != 1 {
        return Err(format!("8-bit storage is for scalar volumes; this source has {c} channels"));
    }
    let eight = (source.eight_bit() || opts.u8) && c == 1;
    // Levels down to the first that fits one brick.
    let mut levels = 1;
    while level_shape(dims, levels - 1).iter().any(|&d| d > m) {
        levels += 1;
    }
    let shards_of = |sh: [u64; 3]| sh.map(|d| d.div_ceil(s));
    let total: u64 = (0..levels).map(|k| shards_of(level_shape(dims, k)).iter().product::<u64>()).sum();
    let bar = if opts.progress { indicatif::ProgressBar::new(total) } else { indicatif::ProgressBar::hidden() };
    bar.set_style(indicatif::ProgressStyle::with_template("{msg} [{bar:40}] {pos}/{len} shards, {elapsed} (eta {eta})").map_err(zarr_err)?);
    // Level 0 from the source, with the summary of its bricks.
    let grid0 = dims.map(|d| d.div_ceil(m));
    let mut summary = vec![0f32; grid0.iter().product::<u64>() as usize * 2 * c];
    let level0 = create_level(&store, 0, dims, c, s, m, eight)?;
    bar.set_message("level 0");
    let mut voxels = 0;
    let g = shards_of(dims);
    for sz in 0..g[2] {
        for sy in 0..g[1] {
            for sx in 0..g[0] {
                let lo = [sx * s, sy * s, sz * s];
                let hi = [0, 1, 2].map(|a| (lo[a] + s).min(dims[a]));
                let n = [0, 1, 2].map(|a| hi[a] - lo[a]);
                let mut data = source.read(lo, hi)?;
                if eight {
                    // What the store will hold, exactly (the summary must match the reads).
                    data.iter_mut().for_each(|v| *v = (v.clamp(0.0, 1.0) * 255.0).round() / 255.0);
                }
                if let Some(i) = data.iter().position(|v| !v.is_finite()) {
                    return Err(format!("source voxel {} of region {lo:?}..{hi:?} is not finite", i / c));
                }
                summarise(&mut summary, grid0, dims, m, lo, n, &data, c);
                store_shard(&level0, [sx, sy, sz], n, &data, c, s, eight)?;
                voxels += n.iter().product::<u64>();
                bar.inc(1);
            }
        }
    }
    let mut summaries = vec![(grid0, summary)];
    // Coarser levels from the level below, read back.
    let mut below = level0;
    for k in 1..levels {
        let (shape_b, shape) = (level_shape(dims, k - 1), level_shape(dims, k));
        let array = create_level(&store, k, shape, c, s, m, eight)?;
        bar.set_message(format!("level {k}"));
        let g = shards_of(shape);
        for sz in 0..g[2] {
            for sy in 0..g[1] {
                for sx in 0..g[0] {
                    let lo = [sx * s, sy * s, sz * s];
                    let hi = [0, 1, 2].map(|a| (lo[a] + s).min(shape[a]));
                    let n = [0, 1, 2].map(|a| hi[a] - lo[a]);
                    let (blo, bhi) = (lo.map(|v| 2 * v), [0, 1, 2].map(|a| (2 * hi[a]).min(shape_b[a])));
                    let src = read_back(&below, blo, bhi, c, eight)?;
                    let bn = [0, 1, 2].map(|a| bhi[a] - blo[a]);
                    let mut data = vec![0f32; (n[0] * n[1] * n[2]) as usize * c];
                    for z in 0..n[2] {
                        for y in 0..n[1] {
                            for x in 0..n[0] {
                                for ch in 0..c {
                                    let mut sum = 0f64;
                                    for o in 0..8u64 {
                                        let q = [2 * x + (o & 1), 2 * y + ((o >> 1) & 1), 2 * z + (o >> 2)];
                                        if q[0] < bn[0] && q[1] < bn[1] && q[2] < bn[2] {
                                            sum += src[((q[0] + bn[0] * (q[1] + bn[1] * q[2])) as usize) * c + ch] as f64;
                                        }
                                    }
                                    let v = (sum / 8.0) as f32;
                                    data[((x + n[0] * (y + n[1] * z)) as usize) * c + ch] = if eight { (v * 255.0).round() / 255.0 } else { v };
                                }
                            }
                        }
                    }
                    store_shard(&array, [sx, sy, sz], n, &data, c, s, eight)?;
                    bar.inc(1);
                }
            }
        }
        // The summary of level k: the reduction of level k-1's.
        let (gb, sb) = summaries.last().expect("level 0's summary");
        let grid = gb.map(|d| d.div_ceil(2));
        let sum = super::volume::halve_summary(sb, *gb, grid, c);
        summaries.push((grid, sum));
        below = array;
    }
    // The summary arrays.
    GroupBuilder::new().build(store.clone(), &format!("/{SUMMARY}")).map_err(zarr_err)?.store_metadata().map_err(zarr_err)?;
    for (k, (grid, sum)) in summaries.iter().enumerate() {
        let shape = vec![grid[2], grid[1], grid[0], 2 * c as u64];
        let chunk = vec![grid[2].min(64), grid[1].min(64), grid[0].min(64), 2 * c as u64];
        let array = ArrayBuilder::new(shape, chunk, data_type::float32(), 0f32)
            .bytes_to_bytes_codecs(vec![Arc::new(ZstdCodec::new(3, true)), Arc::new(Crc32cCodec::new())])
            .build(store.clone(), &format!("/{SUMMARY}/{k}"))
            .map_err(zarr_err)?;
        array.store_metadata().map_err(zarr_err)?;
        array.store_array_subset(&array.subset_all(), sum.as_slice()).map_err(zarr_err)?;
    }
    // The group, last: a store without it does not open.
    let (kind, sigma_scale, surface_steps) = source.kind();
    let sp = source.spacing();
    let space = |n: &str| json!({"name": n, "type": "space"});
    let mut axes = vec![space("z"), space("y"), space("x")];
    let mut scale0 = vec![sp[2] as f64, sp[1] as f64, sp[0] as f64];
    if c > 1 {
        axes.insert(0, json!({"name": "c", "type": "channel"}));
        scale0.insert(0, 1.0);
    }
    let datasets: Vec<_> = (0..levels)
        .map(|k| {
            let f = (1u64 << k) as f64;
            let sc: Vec<f64> = scale0.iter().enumerate().map(|(i, v)| if c > 1 && i == 0 { *v } else { v * f }).collect();
            json!({"path": k.to_string(), "coordinateTransformations": [{"type": "scale", "scale": sc}]})
        })
        .collect();
    let attrs = json!({
        "ome": {"version": "0.5", "multiscales": [{"name": "gigavoxels", "axes": axes, "datasets": datasets, "type": "mean",
            "metadata": {"method": "2x2x2 mean, zero past the data (gigavoxels import)"}}]},
        ATTRIBUTE: {
            "brick": opts.brick,
            "kind": if kind == VoxelKind::Material { "material" } else { "scalar" },
            "summary": SUMMARY,
            "sigma_scale": sigma_scale,
            "surface_steps": surface_steps,
        },
    });
    let mut group = GroupBuilder::new().build(store.clone(), "/").map_err(zarr_err)?;
    if let serde_json::Value::Object(map) = attrs {
        group.attributes_mut().extend(map);
    }
    group.store_metadata().map_err(zarr_err)?;
    bar.finish_and_clear();
    Ok((levels, voxels))
}
