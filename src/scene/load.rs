//! Reading scene files and building their volumes' trees.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use bevy::math::Vec3;

use super::{FileVolumeDesc, HypertextureDesc, MaterialRef, ProducerDesc, SceneDesc, builtin};
use crate::production::BrickProducer;
use crate::production::detail::Detailed;
use crate::production::explicit::ExplicitVolume;
use crate::production::hypertexture::{Hypertexture, HypertextureMaterial, SdfField, SdfShape, mesh_grid};
use crate::production::volume_file::{VolumeError, load_volume};
use crate::reference::camera::CameraError;
use crate::reference::instance::{TransformError, VolumeInstance, placement, world_from_volume};
use crate::reference::preload::CameraLod;
use crate::reference::settings::SettingsError;
use crate::reference::transfer::TransferFunction;
use crate::structure::addressing::cells_per_axis;
use crate::structure::{TreeError, VolumeTree, VoxelKind};

/// Why a scene could not be loaded or built.
#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    #[error("scene `{0}` is neither a built-in scene ({list}) nor an existing file", list = builtin::NAMES.join(", "))]
    NotFound(String),
    #[error("scene file {path}: unsupported extension (use .ron or .toml)")]
    Extension { path: PathBuf },
    #[error("scene file {path}: {message}")]
    Parse { path: PathBuf, message: String },
    #[error("scene file {path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error("volume {index}: {source}")]
    Volume { index: usize, source: VolumeError },
    #[error("volume {index}: {source}")]
    Tree { index: usize, source: TreeError },
    #[error("volume {index}: {source}")]
    Transform { index: usize, source: TransformError },
    #[error("{0}")]
    Streaming(String),
    #[error("volume {index}: scalar volumes need a transfer function")]
    NoTransfer { index: usize },
    #[error("camera: {0}")]
    Camera(#[from] CameraError),
    #[error("settings: {0}")]
    Settings(#[from] SettingsError),
}

/// A scene with its volumes built for the camera.
pub struct Scene {
    pub desc: SceneDesc,
    pub volumes: Vec<VolumeInstance>,
}

/// Parses a scene: a built-in name, or a `.ron` / `.toml` file.
pub fn read_scene(name_or_path: &str) -> Result<(SceneDesc, PathBuf), SceneError> {
    if let Some(desc) = builtin::scene(name_or_path) {
        return Ok((desc, PathBuf::from(".")));
    }
    let path = PathBuf::from(name_or_path);
    if !path.is_file() {
        return Err(SceneError::NotFound(name_or_path.to_string()));
    }
    let text = std::fs::read_to_string(&path).map_err(|source| SceneError::Io { path: path.clone(), source })?;
    let desc = parse_scene(&text, &path)?;
    let dir = path.parent().map(Path::to_path_buf).unwrap_or_default();
    Ok((desc, dir))
}

/// Parses scene text; the extension of `path` picks RON or TOML.
pub fn parse_scene(text: &str, path: &Path) -> Result<SceneDesc, SceneError> {
    let parse = |message: String| SceneError::Parse { path: path.to_path_buf(), message };
    match path.extension().and_then(|e| e.to_str()) {
        Some("ron") => ron::from_str(text).map_err(|e| parse(e.to_string())),
        Some("toml") => toml::from_str(text).map_err(|e| parse(e.to_string())),
        _ => Err(SceneError::Extension { path: path.to_path_buf() }),
    }
}

/// Resolves a relative data path: the scene's folder, the current folder, `assets/` (Bevy's
/// asset folder, so asset paths work too), then the crate and its `assets/`.
pub fn resolve(path: &Path, scene_dir: &Path) -> PathBuf {
    if path.is_absolute() {
        return path.to_path_buf();
    }
    let crate_dir = Path::new(env!("CARGO_MANIFEST_DIR"));
    [scene_dir.join(path), path.to_path_buf(), Path::new("assets").join(path), crate_dir.join(path), crate_dir.join("assets").join(path)]
        .into_iter()
        .find(|p| p.exists())
        .unwrap_or_else(|| path.to_path_buf())
}

/// The producer of a volume description.
pub fn make_producer(desc: &ProducerDesc, scene_dir: &Path) -> Result<(Arc<dyn BrickProducer>, Option<TransferFunction>), VolumeError> {
    Ok(match desc {
        ProducerDesc::Shape(s) => {
            s.validate().map_err(VolumeError::Parameters)?;
            (Arc::new(s.clone()), None)
        }
        ProducerDesc::Menger(s) => {
            s.validate().map_err(VolumeError::Parameters)?;
            (Arc::new(s.clone()), None)
        }
        ProducerDesc::Noise(s) => {
            s.validate().map_err(VolumeError::Parameters)?;
            (Arc::new(s.clone()), None)
        }
        ProducerDesc::File(FileVolumeDesc { path, raw, n, m, tiling, transfer, detail }) => {
            let grid = load_volume(&resolve(path, scene_dir), raw.as_ref())?;
            let volume: Arc<dyn BrickProducer> = Arc::new(ExplicitVolume::new(&grid, *n, *m, *tiling)?);
            let volume = match detail {
                Some(d) => Arc::new(Detailed::new(volume, d).map_err(VolumeError::Detail)?),
                None => volume,
            };
            (volume, Some(transfer.clone().unwrap_or_else(TransferFunction::default_scan)))
        }
        ProducerDesc::Hypertexture(h) => (Arc::new(make_hypertexture(h, scene_dir).map_err(VolumeError::Hypertexture)?), None),
        ProducerDesc::Store(s) => {
            let s3 = s.path.to_str().filter(|p| p.starts_with("s3://"));
            let volume = match (s3, &s.endpoint) {
                (Some(address), endpoint) => crate::store::StoreVolume::open_s3(address, endpoint.as_deref()),
                (None, Some(e)) => {
                    return Err(VolumeError::Store(format!("store {}: `endpoint` ({e}) is for s3:// stores only", s.path.display())));
                }
                (None, None) => crate::store::StoreVolume::open(&resolve(&s.path, scene_dir)),
            }
            .map_err(|e| VolumeError::Store(e.to_string()))?;
            let tf = (volume.info().kind == crate::structure::VoxelKind::Scalar).then(|| s.transfer.clone().unwrap_or_else(TransferFunction::default_scan));
            (Arc::new(volume), tf)
        }
        ProducerDesc::Dense(d) => {
            let (inner, tf) = make_producer(&d.of, scene_dir)?;
            (Arc::new(crate::production::dense::Dense::new(inner, d.level)?), tf)
        }
    })
}

/// Reads a hypertexture material file (RON), naming the file in errors.
pub fn read_material(path: &Path) -> Result<HypertextureMaterial, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("material {}: {e}", path.display()))?;
    HypertextureMaterial::from_ron(&text).map_err(|e| format!("material {}: {e}", path.display()))
}

/// The hypertexture producer of a description (the mesh's distance grid is built once per
/// file and shared).
pub fn make_hypertexture(h: &HypertextureDesc, scene_dir: &Path) -> Result<Hypertexture, String> {
    if !(2..=4).contains(&h.n) || !(2..=64).contains(&h.m) {
        return Err(format!("n = {} must be in 2..=4 and m = {} in 2..=64", h.n, h.m));
    }
    if cells_per_axis(h.n, h.max_level).checked_mul(h.m as u64).is_none_or(|r| r > 1 << 40) {
        return Err(format!("max_level = {} is deeper than 2^40 voxels per axis", h.max_level));
    }
    let material = match &h.material {
        MaterialRef::File(p) => read_material(&resolve(p, scene_dir))?,
        MaterialRef::Inline(m) => {
            m.validate().map_err(|e| format!("material: {e}"))?;
            m.clone()
        }
    };
    let field = match &h.shape {
        SdfShape::Mesh(mesh) => SdfField::Grid(mesh_grid(&resolve(&mesh.path, scene_dir), mesh.resolution, mesh.margin)?),
        SdfShape::Vdb(v) => {
            SdfField::Grid(std::sync::Arc::new(crate::production::vdb::load_vdb_level_set(&resolve(&v.path, scene_dir), v.margin).map_err(|e| e.to_string())?))
        }
        SdfShape::Balls(balls) => {
            if balls.is_empty() || balls.iter().any(|b| !(b.radius.is_finite() && b.radius > 0.0 && b.centre.iter().all(|c| c.is_finite()))) {
                return Err("balls: need at least one, each with a finite centre and a positive radius".into());
            }
            SdfField::Balls(balls.clone())
        }
    };
    Ok(Hypertexture { field, material, n: h.n, m: h.m, max_level: h.max_level })
}

/// Builds every volume's tree down to the LOD the scene's camera needs (preload).
pub fn build_scene(desc: SceneDesc, scene_dir: &Path) -> Result<Scene, SceneError> {
    desc.settings.validate()?;
    let frame = desc.camera.frame()?;
    let mut volumes = Vec::new();
    for (index, v) in desc.volumes.iter().enumerate() {
        let (producer, tf) = make_producer(&v.producer, scene_dir).map_err(|source| SceneError::Volume { index, source })?;
        let world_from_volume =
            world_from_volume(Vec3::from(v.translation), v.rotation(), Vec3::from(v.scale)).map_err(|source| SceneError::Transform { index, source })?;
        let placement = placement(Vec3::from(v.translation), v.rotation(), Vec3::from(v.scale));
        let info = producer.info();
        let s = &desc.settings;
        let policy = CameraLod::new(frame, placement, s.width, s.height, s.lod_bias, info.n, info.m);
        let limits = desc.limits;
        let tree = VolumeTree::build(producer.as_ref(), &policy, limits).map_err(|source| SceneError::Tree { index, source })?;
        let instance = VolumeInstance { placement, ..VolumeInstance::new(Arc::new(tree), producer, world_from_volume) };
        let instance = match (info.kind, tf) {
            (VoxelKind::Scalar, Some(tf)) => instance.with_transfer(tf),
            (VoxelKind::Scalar, None) => return Err(SceneError::NoTransfer { index }),
            (VoxelKind::Material, _) => instance,
        };
        volumes.push(instance);
    }
    Ok(Scene { desc, volumes })
}

/// Every volume of a scene as an empty streaming cache (root only) with the scene's
/// streaming pools: what the rays then fill (`crate::cache::stream`).
pub fn stream_scene(desc: &SceneDesc, scene_dir: &Path) -> Result<Vec<crate::cache::StreamedVolume>, SceneError> {
    desc.settings.validate()?;
    desc.streaming.validate().map_err(SceneError::Streaming)?;
    let mut volumes = Vec::new();
    // One RAM tier for the scene's volumes, as the Bevy stages share one.
    let tier = crate::cache::RamTier::new(desc.streaming.ram_tier_bytes);
    for (index, v) in desc.volumes.iter().enumerate() {
        let (producer, tf) = make_producer(&v.producer, scene_dir).map_err(|source| SceneError::Volume { index, source })?;
        let world_from_volume =
            world_from_volume(Vec3::from(v.translation), v.rotation(), Vec3::from(v.scale)).map_err(|source| SceneError::Transform { index, source })?;
        let kind = producer.info().kind;
        let mut sv = crate::cache::StreamedVolume::new(producer, world_from_volume, v.pool.unwrap_or(desc.streaming.pool))
            .map_err(|source| SceneError::Tree { index, source })?
            .with_ram_tier(tier.clone());
        sv.placement = placement(Vec3::from(v.translation), v.rotation(), Vec3::from(v.scale));
        match (kind, tf) {
            (VoxelKind::Scalar, Some(tf)) => sv.transfer = VolumeInstance::with_transfer_table(tf),
            (VoxelKind::Scalar, None) => return Err(SceneError::NoTransfer { index }),
            (VoxelKind::Material, _) => {}
        }
        volumes.push(sv);
    }
    Ok(volumes)
}

/// Reads and builds a scene in one step.
pub fn load_scene(name_or_path: &str) -> Result<Scene, SceneError> {
    let (desc, dir) = read_scene(name_or_path)?;
    build_scene(desc, &dir)
}
