//! Hypertexture materials as Bevy assets that hot-reload.
//!
//! A [`VoxelVolume`] whose producer is a hypertexture with `material: file(PATH)` has its
//! material loaded through the [`AssetServer`] (`PATH` is an asset path, RON, loaded by
//! [`HypertextureMaterialLoader`]). Until it arrives the volume waits ([`AwaitingMaterial`]);
//! then its producer gets the loaded material. With the file watcher on (Bevy's
//! `file_watcher` feature, `AssetPlugin::watch_for_changes_override`), an edit of the file
//! reloads the asset; a material that differs replaces the volume's, which marks the
//! `VoxelVolume` changed: the streaming stages drop the volume's cache and the rays
//! re-request its bricks from the new producer, coarse first (the mesh's distance grid is
//! cached, so nothing but bricks is rebuilt). A malformed edit fails to load: it is logged
//! with the file and the parse error, recorded in [`MaterialReloads`], and the previous
//! material stays.

use bevy::asset::io::Reader;
use bevy::asset::{AssetLoadFailedEvent, AssetLoader, LoadContext};
use bevy::prelude::*;

use crate::components::{VolumeError, VoxelVolume};
use crate::production::hypertexture::HypertextureMaterial;
use crate::scene::{MaterialRef, ProducerDesc};

/// The folder Bevy reads assets from: `./assets` when the current folder has one (the
/// repository, as the README runs things), else the crate's `assets/` (Bevy's own default,
/// the executable's folder, holds none for `target/…` binaries).
pub fn asset_root() -> std::path::PathBuf {
    let here = std::path::Path::new("assets");
    if here.is_dir() {
        std::fs::canonicalize(here).unwrap_or_else(|_| here.to_path_buf())
    } else {
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("assets")
    }
}

/// Bevy's asset plugin on [`asset_root`], with the file watcher on or off.
pub fn asset_plugin(watch: bool) -> AssetPlugin {
    AssetPlugin { file_path: asset_root().to_string_lossy().into_owned(), watch_for_changes_override: Some(watch), ..default() }
}

/// Loads `*.hypertexture.ron` files.
#[derive(Default, TypePath)]
pub struct HypertextureMaterialLoader;

impl AssetLoader for HypertextureMaterialLoader {
    type Asset = HypertextureMaterial;
    type Settings = ();
    type Error = MaterialLoadError;

    async fn load(&self, reader: &mut dyn Reader, _: &(), ctx: &mut LoadContext<'_>) -> Result<HypertextureMaterial, MaterialLoadError> {
        let mut bytes = Vec::new();
        reader.read_to_end(&mut bytes).await.map_err(|e| MaterialLoadError(format!("{}: {e}", ctx.path())))?;
        let text = std::str::from_utf8(&bytes).map_err(|e| MaterialLoadError(format!("{}: not UTF-8: {e}", ctx.path())))?;
        HypertextureMaterial::from_ron(text).map_err(|e| MaterialLoadError(format!("{}: {e}", ctx.path())))
    }

    fn extensions(&self) -> &[&str] {
        &["hypertexture.ron"]
    }
}

/// Why a material file did not load (its path and the parse or validation error).
#[derive(Debug, thiserror::Error)]
#[error("hypertexture material {0}")]
pub struct MaterialLoadError(String);

/// The material asset a volume's producer follows.
#[derive(Component, Debug)]
pub struct MaterialWatch {
    pub handle: Handle<HypertextureMaterial>,
    pub path: String,
}

/// A volume whose material file has not loaded yet: not drawn, not streamed.
#[derive(Component, Debug)]
pub struct AwaitingMaterial;

/// What the material watcher did, for tools and tests.
#[derive(Resource, Debug, Default)]
pub struct MaterialReloads {
    /// Materials applied to volumes after an edit (first loads not counted).
    pub applied: u64,
    /// Frame counter value when the newest edit was applied.
    pub applied_at_update: u64,
    /// Loads that failed, newest last: the logged message.
    pub errors: Vec<String>,
    /// Updates seen (the watcher's own frame counter).
    pub updates: u64,
}

/// Registers the asset, its loader and the watcher systems (in `Update`, so a change reaches
/// the streaming stages in `PostUpdate` of the same frame).
pub struct HypertextureMaterialPlugin;

impl Plugin for HypertextureMaterialPlugin {
    fn build(&self, app: &mut App) {
        app.init_asset::<HypertextureMaterial>()
            .init_asset_loader::<HypertextureMaterialLoader>()
            .init_resource::<MaterialReloads>()
            .add_systems(Update, (watch_new_volumes, apply_materials).chain());
    }
}

fn material_file(volume: &VoxelVolume) -> Option<String> {
    match &volume.producer {
        ProducerDesc::Hypertexture(h) => match &h.material {
            MaterialRef::File(p) => Some(p.to_string_lossy().replace('\\', "/")),
            MaterialRef::Inline(_) => None,
        },
        _ => None,
    }
}

fn watch_new_volumes(mut commands: Commands, server: Res<AssetServer>, volumes: Query<(Entity, &VoxelVolume), Without<MaterialWatch>>) {
    for (entity, volume) in &volumes {
        if let Some(path) = material_file(volume) {
            let handle = server.load::<HypertextureMaterial>(path.clone());
            commands.entity(entity).insert((MaterialWatch { handle, path }, AwaitingMaterial));
        }
    }
}

fn apply_materials(
    mut commands: Commands,
    mut events: MessageReader<AssetEvent<HypertextureMaterial>>,
    mut failures: MessageReader<AssetLoadFailedEvent<HypertextureMaterial>>,
    assets: Res<Assets<HypertextureMaterial>>,
    mut volumes: Query<(Entity, &MaterialWatch, &mut VoxelVolume, Has<AwaitingMaterial>)>,
    mut reloads: ResMut<MaterialReloads>,
) {
    reloads.updates += 1;
    for event in events.read() {
        let (AssetEvent::Added { id } | AssetEvent::Modified { id } | AssetEvent::LoadedWithDependencies { id }) = *event else { continue };
        let Some(material) = assets.get(id) else { continue };
        for (entity, watch, mut volume, awaiting) in &mut volumes {
            if watch.handle.id() != id {
                continue;
            }
            // Compare before writing: only a real change marks the volume changed.
            let same = matches!(&volume.producer, ProducerDesc::Hypertexture(h) if matches!(&h.material, MaterialRef::Inline(m) if m == material));
            if !same {
                // Written only when it differs: the write marks the volume changed.
                if let ProducerDesc::Hypertexture(h) = &mut volume.producer {
                    h.material = MaterialRef::Inline(material.clone());
                }
                if !awaiting {
                    reloads.applied += 1;
                    reloads.applied_at_update = reloads.updates;
                    info!("gigavoxels: hypertexture material {} changed: volume {entity} re-produces its bricks", watch.path);
                }
            }
            if awaiting {
                // A first load that failed left a VolumeError: a fixed file clears it.
                commands.entity(entity).remove::<(AwaitingMaterial, VolumeError)>();
            }
        }
    }
    for failure in failures.read() {
        for (entity, watch, _, awaiting) in &volumes {
            if watch.handle.id() != failure.id {
                continue;
            }
            // The loader's error is the first line (a captured backtrace may follow).
            let error = failure.error.to_string();
            let error = error.lines().next().unwrap_or_default().trim_end_matches(':').to_string();
            let message = if awaiting {
                commands.entity(entity).insert(VolumeError(error.clone()));
                format!("gigavoxels: volume {entity}: {error}")
            } else {
                format!("gigavoxels: {error}; keeping the previous material")
            };
            error!("{message}");
            reloads.errors.push(message);
        }
    }
}
