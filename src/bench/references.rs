//! The bench's two f64 references (issue 14), cached on disk.
//!
//! - **Matched**: the oracle ([`crate::reference::oracle`]) with the renderers' own pixel
//!   sampling, one ray through each pixel centre. Against it the error is the engine's alone
//!   (integration, LOD, precision); a perfect renderer approaches it without bound as
//!   `lod_bias` and `step` shrink.
//! - **Area**: `k × k` oracle rays per pixel averaged in linear colour, the pixel's area,
//!   which the LOD's cone stands for: what anti-aliasing at a distance should reach. Its own
//!   convergence is measured as `k` against `2k` rays per axis.
//!
//! A reference is a pure function of the scene, the view, the size, the settings and the
//! oracle's parameters, so it is cached under a hash of all of them (the scene description
//! serialised as JSON, which holds view, size and settings) plus [`REFERENCE_VERSION`] and the
//! crate version; a rerun of the bench then costs only the engine's frames. The cache lives
//! in `$GIGAVOXELS_REFERENCE_CACHE`, else `$XDG_CACHE_HOME/gigavoxels/references`, else
//! `~/.cache/gigavoxels/references`; files are raw little-endian f32 RGBA behind a small
//! header, written to a temporary name and renamed, so an interrupted write is never read.

use std::path::{Path, PathBuf};

use crate::reference::image::Image;
use crate::reference::oracle::{OracleField, render_oracle_field};
use crate::scene::SceneDesc;

/// Bump when the oracle's output for the same inputs changes (a producer or shading fix).
pub const REFERENCE_VERSION: u32 = 3;

const MAGIC: &[u8; 8] = b"GVREF001";

/// Where cached references live (see the module docs).
pub fn cache_dir() -> Option<PathBuf> {
    if let Some(d) = std::env::var_os("GIGAVOXELS_REFERENCE_CACHE") {
        return Some(PathBuf::from(d));
    }
    let base = std::env::var_os("XDG_CACHE_HOME").map(PathBuf::from).or_else(|| std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".cache")))?;
    Some(base.join("gigavoxels").join("references"))
}

/// FNV-1a, 64 bits: stable across builds and platforms (std's hasher is not promised to be).
fn fnv1a(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, &b| (h ^ b as u64).wrapping_mul(0x0000_0100_0000_01b3))
}

/// The cache key of a reference of `desc` of `kind` rendered with `oversample` steps per
/// finest voxel and `rays`² rays per pixel.
pub fn key(kind: &str, desc: &SceneDesc, oversample: f64, rays: u32) -> Result<String, String> {
    let json = serde_json::to_string(desc).map_err(|e| format!("cannot describe the scene for the reference cache: {e}"))?;
    let text = format!("v{REFERENCE_VERSION} {} {kind} oversample={oversample} rays={rays} {json}", env!("CARGO_PKG_VERSION"));
    Ok(format!("{kind}-{:016x}", fnv1a(text.as_bytes())))
}

/// Both references of one view.
#[derive(Clone, Debug)]
pub struct Truth {
    pub area: Image,
    pub matched: Image,
}

/// The oracle's picture of `desc` in `field`, `rays`² rays per pixel on a regular grid
/// averaged in linear colour (1: the pixel centre); uncached.
pub fn oracle(desc: &SceneDesc, field: OracleField, oversample: f64, rays: u32) -> Result<Image, String> {
    let k = rays.max(1);
    // The oracle reads the producers only: build the trees for a 1-pixel camera.
    let mut tiny = desc.clone();
    (tiny.settings.width, tiny.settings.height) = (1, 1);
    let scene = crate::scene::load::build_scene(tiny, std::path::Path::new(".")).map_err(|e| e.to_string())?;
    let mut fine = desc.settings;
    (fine.width, fine.height) = (desc.settings.width * k, desc.settings.height * k);
    let fine = render_oracle_field(&scene.volumes, &desc.camera, &fine, oversample, field).map_err(|e| e.to_string())?;
    Ok(box_downsample(&fine, k))
}

/// The area reference of `desc` (analytic field, `rays`² rays per pixel), cached; and
/// whether it came from the cache.
pub fn area(desc: &SceneDesc, oversample: f64, rays: u32) -> Result<(Image, bool), String> {
    cached(&key("area", desc, oversample, rays)?, || oracle(desc, OracleField::Analytic, oversample, rays))
}

/// The matched reference of `desc` (finest voxels, one ray per pixel centre), cached.
pub fn matched(desc: &SceneDesc, oversample: f64) -> Result<(Image, bool), String> {
    cached(&key("matched", desc, oversample, 1)?, || oracle(desc, OracleField::FinestLattice, oversample, 1))
}

/// Both references of `desc`; whether both came from the cache.
pub fn truth(desc: &SceneDesc, oversample: f64, rays: u32) -> Result<(Truth, bool), String> {
    let (area, a) = area(desc, oversample, rays)?;
    let (matched, m) = matched(desc, oversample)?;
    Ok((Truth { area, matched }, a && m))
}

/// Averages `k × k` pixel blocks (linear colour).
pub fn box_downsample(fine: &Image, k: u32) -> Image {
    let (w, h) = (fine.width / k, fine.height / k);
    let mut out = Image::new(w, h);
    for y in 0..h {
        for x in 0..w {
            let mut sum = [0.0f32; 4];
            for dy in 0..k {
                for dx in 0..k {
                    let p = fine.get(x * k + dx, y * k + dy);
                    for c in 0..4 {
                        sum[c] += p[c];
                    }
                }
            }
            out.pixels[(y * w + x) as usize] = sum.map(|s| s / (k * k) as f32);
        }
    }
    out
}

fn encode(image: &Image) -> Vec<u8> {
    let mut out = Vec::with_capacity(16 + image.pixels.len() * 16);
    out.extend_from_slice(MAGIC);
    out.extend_from_slice(&image.width.to_le_bytes());
    out.extend_from_slice(&image.height.to_le_bytes());
    for p in &image.pixels {
        for c in p {
            out.extend_from_slice(&c.to_le_bytes());
        }
    }
    out
}

fn decode(bytes: &[u8]) -> Option<Image> {
    let rest = bytes.strip_prefix(MAGIC.as_slice())?;
    let w = u32::from_le_bytes(rest.get(0..4)?.try_into().ok()?);
    let h = u32::from_le_bytes(rest.get(4..8)?.try_into().ok()?);
    let data = &rest[8..];
    if data.len() as u64 != w as u64 * h as u64 * 16 {
        return None;
    }
    let mut image = Image::new(w, h);
    for (p, chunk) in image.pixels.iter_mut().zip(data.chunks_exact(16)) {
        for (c, b) in p.iter_mut().zip(chunk.chunks_exact(4)) {
            *c = f32::from_le_bytes(b.try_into().ok()?);
        }
    }
    Some(image)
}

/// The cached picture under `key` in `dir`, if present and whole.
pub fn load(dir: &Path, key: &str) -> Option<Image> {
    decode(&std::fs::read(dir.join(format!("{key}.gvref"))).ok()?)
}

/// Stores `image` under `key` in `dir` (temporary name, then rename).
pub fn store(dir: &Path, key: &str, image: &Image) -> Result<(), String> {
    std::fs::create_dir_all(dir).map_err(|e| format!("cannot create the reference cache {}: {e}", dir.display()))?;
    let tmp = dir.join(format!("{key}.gvref.{}.tmp", std::process::id()));
    std::fs::write(&tmp, encode(image)).map_err(|e| format!("cannot write {}: {e}", tmp.display()))?;
    std::fs::rename(&tmp, dir.join(format!("{key}.gvref"))).map_err(|e| format!("cannot store the reference {key}: {e}"))
}

/// `render()`'s picture, from the cache when it holds `key`; a cache that cannot be written
/// is not an error (the picture is still returned). Returns whether it came from the cache.
pub fn cached(key: &str, render: impl FnOnce() -> Result<Image, String>) -> Result<(Image, bool), String> {
    let dir = cache_dir();
    if let Some(image) = dir.as_deref().and_then(|d| load(d, key)) {
        return Ok((image, true));
    }
    let image = render()?;
    if let Some(d) = dir.as_deref()
        && let Err(e) = store(d, key, &image)
    {
        eprintln!("gigavoxels bench: {e} (references are not cached)");
    }
    Ok((image, false))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_reference_round_trips_and_a_damaged_file_is_not_read() {
        let mut image = Image::new(3, 2);
        for (i, p) in image.pixels.iter_mut().enumerate() {
            *p = [i as f32 * 0.1, 1.0 / 3.0, f32::MIN_POSITIVE, 1.0];
        }
        let bytes = encode(&image);
        assert_eq!(decode(&bytes).unwrap().pixels, image.pixels);
        assert!(decode(&bytes[..bytes.len() - 1]).is_none(), "a truncated file must not decode");
        assert!(decode(b"GVREF002").is_none());
        let dir = std::env::temp_dir().join(format!("gv_ref_cache_{}", std::process::id()));
        store(&dir, "k", &image).unwrap();
        assert_eq!(load(&dir, "k").unwrap().pixels, image.pixels);
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn the_key_changes_with_the_view_and_the_oracle_parameters() {
        let a = crate::scene::builtin::scene("sphere").unwrap();
        let mut b = a.clone();
        b.camera.position[0] += 1e-3;
        let k = key("area", &a, 4.0, 1).unwrap();
        assert_eq!(k, key("area", &a.clone(), 4.0, 1).unwrap());
        assert_ne!(k, key("area", &b, 4.0, 1).unwrap());
        assert_ne!(k, key("area", &a, 2.0, 1).unwrap());
        assert_ne!(k, key("area", &a, 4.0, 3).unwrap());
        assert_ne!(k, key("matched", &a, 4.0, 1).unwrap());
    }
}
