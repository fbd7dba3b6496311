//! What an OME-Zarr store holds, read from its metadata and checked field by field.
//!
//! * **Group:** OME-Zarr 0.5 keeps `attributes.ome.multiscales` in the Zarr v3 `zarr.json`;
//!   0.4 keeps `multiscales` (with its `version`) in the Zarr v2 `.zattrs`. The first
//!   multiscale is read.
//! * **Axes:** `x`, `y` and `z` (space) must be there; a `channel` axis is read from
//!   channel 0, or as `(σr, σg, σb, σ)` where this engine's attribute says `material` and
//!   there are 4 channels; a `time` axis is read at `t = 0`. Without `axes` (OME 0.3), the
//!   last three dimensions are `z, y, x`.
//! * **Levels:** `datasets[k]` is level `k`, each halving the last: its spatial shape must
//!   be level 0's divided by `2^k`, rounded up or down (the octree is an `N = 2` tree whose
//!   level `max_level − k` is dataset `k`). Level 0's `scale` transform gives the spacing.
//! * **This engine's attribute** `gigavoxels` (optional, written by `gigavoxels import`):
//!   the brick size `brick`, the voxel `kind`, and `summary`: the prefix of one array per
//!   level holding the min and max of the finest voxels under each brick (shape
//!   `[bz, by, bx, 2·C]`), which makes empty and constant nodes known before any read.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use serde_json::{Map, Value};
use zarrs::array::{Array, ArrayShardedExt, ArrayShardedReadableExtCache};
use zarrs::group::Group;
use zarrs::storage::ReadableStorageTraits;
use zarrs::storage::storage_adapter::performance_metrics::PerformanceMetricsStorageAdapter;

use crate::structure::VoxelKind;

/// Shard indexes kept per level before the cache is emptied (a 512-subchunk index is 8 KiB:
/// at most 32 MiB per level).
pub const MAX_SHARD_INDEXES: usize = 4096;

/// The name of this engine's group attribute.
pub const ATTRIBUTE: &str = "gigavoxels";

/// Errors of opening or reading a store; each names the store and what is wrong.
#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    #[error("store {store}: {why}")]
    Open { store: PathBuf, why: String },
    #[error("{file}: field `{field}`: {why}")]
    Metadata { file: PathBuf, field: String, why: String },
    #[error("store {store}, array {array}: {why}")]
    Unsupported { store: PathBuf, array: String, why: String },
    #[error("store {store}, array {array}, voxels {lo:?}..{hi:?}: {why}")]
    Read { store: PathBuf, array: String, lo: [u64; 3], hi: [u64; 3], why: String },
    #[error("import {out}: {why}")]
    Import { out: PathBuf, why: String },
}

/// One level's array and where its axes are.
pub struct LevelArray {
    pub path: String,
    pub array: Array<dyn ReadableStorageTraits>,
    /// Spatial shape `(x, y, z)`.
    pub shape: [u64; 3],
    /// Index of `x`, `y`, `z` among the array's dimensions.
    pub spatial: [usize; 3],
    /// Index of the channel dimension, if any.
    pub channel: Option<usize>,
    /// A sharded array's shard indexes, kept once read ([`MAX_SHARD_INDEXES`] at most): a
    /// brick's read is then one range request per shard instead of two.
    pub shard_indexes: Option<ArrayShardedReadableExtCache>,
}

/// A store's levels, axes and this engine's attribute.
pub struct StoreLayout {
    pub root: PathBuf,
    /// The OME-Zarr version the metadata declares (`0.4`, `0.5`).
    pub version: String,
    /// Level 0 first.
    pub levels: Vec<LevelArray>,
    /// Channels the volume reads per voxel (1, or 4 for a material store).
    pub channels: usize,
    pub kind: VoxelKind,
    /// Physical size of a level-0 voxel `(x, y, z)`.
    pub spacing: [f32; 3],
    /// The brick size the store was written for, if it says.
    pub brick: Option<u32>,
    /// The min/max summary's array prefix, if the store has one.
    pub summary: Option<String>,
    /// Material stores: the extinction an RGBA8 constant's 255 stands for, and whether the
    /// levels hold band-limited steps (`VolumeInfo`'s fields of the producer it was baked
    /// from). Default 1 and false.
    pub sigma_scale: f32,
    pub surface_steps: bool,
    pub storage: Arc<dyn ReadableStorageTraits>,
    /// Bytes and reads the store has served (the storage wrapped in zarrs' metrics adapter).
    pub metrics: Arc<Metrics>,
}

/// The store's read counters.
pub type Metrics = PerformanceMetricsStorageAdapter<dyn ReadableStorageTraits>;

/// The file holding the group's attributes (for error messages): Zarr v3's `zarr.json` where
/// the store has one, else v2's `.zattrs`.
pub fn group_file(root: &Path, storage: &dyn ReadableStorageTraits) -> PathBuf {
    let v3 = zarrs::storage::StoreKey::new("zarr.json").ok().and_then(|k| storage.size_key(&k).ok().flatten()).is_some();
    root.join(if v3 { "zarr.json" } else { ".zattrs" })
}

fn field_err(file: &Path, field: &str, why: impl Into<String>) -> StoreError {
    StoreError::Metadata { file: file.to_path_buf(), field: field.into(), why: why.into() }
}

impl StoreLayout {
    /// Opens the store at `root` on the local filesystem.
    pub fn open(root: &Path) -> Result<Self, StoreError> {
        let open_err = |why: String| StoreError::Open { store: root.to_path_buf(), why };
        if !root.is_dir() {
            return Err(open_err("no such directory".into()));
        }
        let fs = zarrs::filesystem::FilesystemStore::new(root).map_err(|e| open_err(e.to_string()))?;
        Self::open_storage(root, Arc::new(fs))
    }

    /// Opens the store at `s3://bucket/key` (`super::remote`), at `endpoint` if given.
    pub fn open_s3(address: &str, endpoint: Option<&str>) -> Result<Self, StoreError> {
        Self::open_storage(Path::new(address), super::remote::open_s3(address, endpoint)?)
    }

    /// Opens a store through any readable storage; `root` names it in errors.
    pub fn open_storage(root: &Path, storage: Arc<dyn ReadableStorageTraits>) -> Result<Self, StoreError> {
        let metrics = Arc::new(PerformanceMetricsStorageAdapter::new(storage));
        let storage: Arc<dyn ReadableStorageTraits> = metrics.clone();
        let file = group_file(root, storage.as_ref());
        let group = Group::open(storage.clone(), "/").map_err(|e| field_err(&file, "(the group's metadata)", e.to_string()))?;
        let attrs = group.attributes();
        let (version, ms, prefix) = multiscale(attrs, &file)?;
        let get = |key: &str| ms.get(key);
        // Axes: names (and types) in order; OME 0.3 and plain arrays: ..., z, y, x.
        let axes: Option<Vec<(String, String)>> = match get("axes") {
            None => None,
            Some(Value::Array(list)) => Some(
                list.iter()
                    .enumerate()
                    .map(|(i, a)| match a {
                        Value::String(s) => Ok((s.to_lowercase(), String::new())),
                        Value::Object(o) => {
                            let name = o
                                .get("name")
                                .and_then(Value::as_str)
                                .ok_or_else(|| field_err(&file, &format!("{prefix}.axes[{i}].name"), "missing or not a string"))?;
                            Ok((name.to_lowercase(), o.get("type").and_then(Value::as_str).unwrap_or("").to_lowercase()))
                        }
                        _ => Err(field_err(&file, &format!("{prefix}.axes[{i}]"), "not an axis object")),
                    })
                    .collect::<Result<_, _>>()?,
            ),
            Some(_) => return Err(field_err(&file, &format!("{prefix}.axes"), "not a list")),
        };
        let datasets = match get("datasets") {
            Some(Value::Array(d)) if !d.is_empty() => d,
            Some(Value::Array(_)) => return Err(field_err(&file, &format!("{prefix}.datasets"), "empty: a store needs at least one level")),
            _ => return Err(field_err(&file, &format!("{prefix}.datasets"), "missing or not a list")),
        };
        let ours = attrs.get(ATTRIBUTE).and_then(Value::as_object);
        let brick = match ours.and_then(|o| o.get("brick")) {
            None => None,
            Some(v) => Some(
                v.as_u64().filter(|b| (2..=64).contains(b)).ok_or_else(|| field_err(&file, &format!("{ATTRIBUTE}.brick"), "must be an integer in 2..=64"))?
                    as u32,
            ),
        };
        let material = match ours.and_then(|o| o.get("kind")).map(|v| v.as_str()) {
            None | Some(Some("scalar")) => false,
            Some(Some("material")) => true,
            Some(_) => return Err(field_err(&file, &format!("{ATTRIBUTE}.kind"), "must be \"scalar\" or \"material\"")),
        };
        let summary = match ours.and_then(|o| o.get("summary")) {
            None => None,
            Some(v) => Some(v.as_str().ok_or_else(|| field_err(&file, &format!("{ATTRIBUTE}.summary"), "not a string"))?.to_string()),
        };
        let sigma_scale = match ours.and_then(|o| o.get("sigma_scale")) {
            None => 1.0,
            Some(v) => v
                .as_f64()
                .filter(|s| s.is_finite() && *s > 0.0)
                .ok_or_else(|| field_err(&file, &format!("{ATTRIBUTE}.sigma_scale"), "not a positive number"))? as f32,
        };
        let surface_steps = match ours.and_then(|o| o.get("surface_steps")) {
            None => false,
            Some(v) => v.as_bool().ok_or_else(|| field_err(&file, &format!("{ATTRIBUTE}.surface_steps"), "not a boolean"))?,
        };
        let mut levels: Vec<LevelArray> = Vec::new();
        let mut spacing = [1f32; 3];
        let mut channels = 1;
        for (k, d) in datasets.iter().enumerate() {
            let at = format!("{prefix}.datasets[{k}]");
            let path = d.get("path").and_then(Value::as_str).ok_or_else(|| field_err(&file, &format!("{at}.path"), "missing or not a string"))?.to_string();
            let array = Array::open(storage.clone(), &format!("/{}", path.trim_start_matches('/'))).map_err(|e| StoreError::Unsupported {
                store: root.to_path_buf(),
                array: path.clone(),
                why: e.to_string(),
            })?;
            let dims = array.shape().to_vec();
            let unsupported = |why: String| StoreError::Unsupported { store: root.to_path_buf(), array: path.clone(), why };
            let names: Vec<(String, String)> = match &axes {
                Some(a) if a.len() != dims.len() => return Err(unsupported(format!("{} dimensions, but {prefix}.axes names {}", dims.len(), a.len()))),
                Some(a) => a.clone(),
                None if dims.len() < 3 => return Err(unsupported(format!("{} dimensions: a volume needs z, y, x", dims.len()))),
                None => {
                    let lead = dims.len() - 3;
                    (0..lead)
                        .map(|i| (if i + 1 == lead { "c" } else { "t" }.to_string(), String::new()))
                        .chain(["z", "y", "x"].map(|n| (n.to_string(), String::new())))
                        .collect()
                }
            };
            let find = |n: &str| names.iter().position(|(name, _)| name == n);
            let (Some(x), Some(y), Some(z)) = (find("x"), find("y"), find("z")) else {
                return Err(field_err(&file, &format!("{prefix}.axes"), "a volume needs axes named x, y and z"));
            };
            let channel = names.iter().position(|(name, ty)| ty == "channel" || name == "c");
            for (i, (n, ty)) in names.iter().enumerate() {
                if ![x, y, z].contains(&i) && Some(i) != channel && ty != "time" && n != "t" {
                    return Err(field_err(&file, &format!("{prefix}.axes[{i}]"), format!("axis `{n}` is neither space, channel nor time")));
                }
            }
            let shape = [dims[x], dims[y], dims[z]];
            if shape.contains(&0) {
                return Err(unsupported(format!("spatial shape {shape:?} has a zero extent")));
            }
            let c = channel.map_or(1, |i| dims[i]);
            if k == 0 {
                channels = if material && c == 4 { 4 } else { 1 };
                if material && c != 4 {
                    return Err(unsupported(format!("{ATTRIBUTE}.kind is material but there are {c} channels, not 4")));
                }
                if let Some(t) = d.get("coordinateTransformations").and_then(Value::as_array) {
                    if let Some(s) =
                        t.iter().find(|t| t.get("type").and_then(Value::as_str) == Some("scale")).and_then(|t| t.get("scale")).and_then(Value::as_array)
                    {
                        if s.len() != dims.len() {
                            return Err(field_err(
                                &file,
                                &format!("{at}.coordinateTransformations.scale"),
                                format!("{} entries for {} dimensions", s.len(), dims.len()),
                            ));
                        }
                        for (a, i) in [x, y, z].into_iter().enumerate() {
                            spacing[a] = s[i]
                                .as_f64()
                                .filter(|v| v.is_finite() && *v > 0.0)
                                .ok_or_else(|| field_err(&file, &format!("{at}.coordinateTransformations.scale[{i}]"), "not a positive number"))?
                                as f32;
                        }
                    }
                }
            } else {
                let base = levels[0].shape;
                let ok = (0..3).all(|a| {
                    let f = 1u64 << k;
                    shape[a] == base[a].div_ceil(f).max(1) || shape[a] == (base[a] / f).max(1)
                });
                if !ok {
                    return Err(field_err(
                        &file,
                        &format!("{at}"),
                        format!("level {k}'s shape {shape:?} (x, y, z) is not level 0's {base:?} halved {k} times: the octree needs factor-2 levels"),
                    ));
                }
                let c0 = levels[0].channel.map_or(1, |i| levels[0].array.shape()[i]);
                if c != c0 {
                    return Err(unsupported(format!("{c} channels where level 0 has {c0}")));
                }
            }
            let shard_indexes = array.is_sharded().then(|| ArrayShardedReadableExtCache::new(&array));
            levels.push(LevelArray { path, array, shape, spatial: [x, y, z], channel, shard_indexes });
        }
        let kind = if channels == 4 { VoxelKind::Material } else { VoxelKind::Scalar };
        Ok(StoreLayout { root: root.to_path_buf(), version, levels, channels, kind, spacing, brick, summary, sigma_scale, surface_steps, storage, metrics })
    }
}

/// The first multiscale entry, the OME version, and the field path it was found under.
fn multiscale<'a>(attrs: &'a Map<String, Value>, file: &Path) -> Result<(String, &'a Map<String, Value>, String), StoreError> {
    let (list, prefix, version) = if let Some(ome) = attrs.get("ome") {
        let ome = ome.as_object().ok_or_else(|| field_err(file, "ome", "not an object"))?;
        let v = ome.get("version").and_then(Value::as_str).ok_or_else(|| field_err(file, "ome.version", "missing or not a string"))?;
        (ome.get("multiscales"), "ome.multiscales[0]", Some(v.to_string()))
    } else {
        (attrs.get("multiscales"), "multiscales[0]", None)
    };
    let field = prefix.trim_end_matches("[0]");
    let first = match list {
        Some(Value::Array(l)) => l.first().ok_or_else(|| field_err(file, field, "empty list"))?,
        Some(_) => return Err(field_err(file, field, "not a list")),
        None => return Err(field_err(file, field, "missing: not an OME-Zarr multiscale image")),
    };
    let ms = first.as_object().ok_or_else(|| field_err(file, prefix, "not an object"))?;
    let version = match version {
        Some(v) => v,
        None => ms.get("version").and_then(Value::as_str).unwrap_or("0.4").to_string(),
    };
    Ok((version, ms, prefix.to_string()))
}
