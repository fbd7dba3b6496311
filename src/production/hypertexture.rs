//! Hypertextures (Perlin & Hoffert 1989): fractal Perlin noise in a shell around a surface
//! given by a signed distance field — the paper's amplified mesh (§7 Example 3, the Stanford
//! bunny) and its noise-amplified cumulus (§7 Example 4, a union of balls).
//!
//! With `d(p)` the signed distance (negative inside, unit-cube units), `s` the shell
//! thickness and `n(p)` the band-limited fBm of [`Fbm`] (amplitudes in shell units):
//!
//! `α(p) = clamp(½ − d(p)/s + n(p), 0, 1)`, extinction `σ·α`, colour `mix(surface, core, α)`.
//!
//! Far outside (`d > s·(½ + B)`, `B` the noise bound) α is 0; deep inside (`d < −s·(½ + B)`)
//! it is exactly 1. A node is classified from the distance at its centre and a Lipschitz
//! bound `L` of the field over its region grown by one voxel (the apron): empty when even the
//! nearest point cannot reach α > 0, constant `(core, σ)` when even the farthest point has
//! α = 1 — so the bunny's interior is a few constant nodes integrated in closed form (§4.3)
//! and bricks exist only in the shell.
//!
//! Fields: [`SdfField::Grid`] (a mesh's [`SdfGrid`], built once per file and resolution and
//! shared, `L` its measured [`SdfGrid::lipschitz`]) and [`SdfField::Balls`] (exact, `L` = 1).
//! Open meshes get the winding-number policy of [`super::mesh_sdf`]: inside ⇔ w ≥ ½.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, OnceLock};

use serde::{Deserialize, Serialize};

use super::mesh_sdf::{MeshSdf, SdfGrid, load_obj};
use super::noise::centre_f32;
use super::perlin::{Fbm, MAX_OCTAVES};
use super::{BrickProducer, NodeContent, Produced, VolumeInfo, fill_brick};
use crate::structure::voxel::material;
use crate::structure::{NodeKey, Voxel, VoxelKind};

/// Slack on the noise bound for classification (improved Perlin noise peaks just above 1
/// for some gradient sets; a node is only called empty or constant with this margin).
const NOISE_BOUND_SLACK: f32 = 1.1;

/// The look of a hypertexture: its noise, shell and colours — a RON asset that hot-reloads.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, bevy::asset::Asset, bevy::reflect::TypePath)]
#[serde(default, deny_unknown_fields)]
pub struct HypertextureMaterial {
    /// Noise octaves (at least 8 for the bunny). Default 8.
    pub octaves: u32,
    /// Frequency of octave 0, noise cells per unit cube; octave o has `base_frequency·2^o`. Default 8.
    pub base_frequency: u64,
    /// Amplitude of octave 0, in shell thicknesses. Default 0.6.
    pub amplitude: f32,
    /// Octave o has amplitude `amplitude · 2^{-o·roughness}`. Default 0.8.
    pub roughness: f32,
    /// Noise seed. Default 7.
    pub seed: u32,
    /// Shell thickness around the surface, unit-cube units. Default 0.04.
    pub shell: f64,
    /// Peak extinction per unit length (unit cube). Default 80.
    pub sigma: f32,
    /// Colour where the density is thin (the shell's outside). Default (0.85, 0.55, 0.3).
    pub surface_colour: [f32; 3],
    /// Colour where it is whole (inside). Default (0.95, 0.9, 0.8).
    pub core_colour: [f32; 3],
}

impl Default for HypertextureMaterial {
    fn default() -> Self {
        HypertextureMaterial {
            octaves: 8,
            base_frequency: 8,
            amplitude: 0.6,
            roughness: 0.8,
            seed: 7,
            shell: 0.04,
            sigma: 80.0,
            surface_colour: [0.85, 0.55, 0.3],
            core_colour: [0.95, 0.9, 0.8],
        }
    }
}

impl HypertextureMaterial {
    /// The first thing wrong with the material, naming the field.
    pub fn validate(&self) -> Result<(), String> {
        let finite = |v: &[f32]| v.iter().all(|x| x.is_finite());
        if self.octaves > MAX_OCTAVES {
            return Err(format!("octaves = {} exceeds {MAX_OCTAVES}", self.octaves));
        }
        if self.base_frequency == 0 || self.base_frequency > 1 << 20 {
            return Err(format!("base_frequency = {} must be in 1..=2^20", self.base_frequency));
        }
        if !(self.shell.is_finite() && self.shell > 0.0 && self.shell <= 1.0) {
            return Err(format!("shell = {} must be in (0, 1]", self.shell));
        }
        if !(self.sigma.is_finite() && self.sigma > 0.0) {
            return Err(format!("sigma = {} must be finite and positive", self.sigma));
        }
        if !finite(&[self.amplitude, self.roughness]) {
            return Err("amplitude and roughness must be finite".into());
        }
        for (name, c) in [("surface_colour", self.surface_colour), ("core_colour", self.core_colour)] {
            if !c.iter().all(|x| x.is_finite() && (0.0..=1.0).contains(x)) {
                return Err(format!("{name} = {c:?} must be in [0, 1]"));
            }
        }
        Ok(())
    }

    /// Reads and validates a material file (RON).
    pub fn from_ron(text: &str) -> Result<Self, String> {
        let m: HypertextureMaterial = ron::from_str(text).map_err(|e| e.to_string())?;
        m.validate()?;
        Ok(m)
    }

    pub fn fbm(&self) -> Fbm {
        Fbm { seed: self.seed, base_frequency: self.base_frequency, octaves: self.octaves, amplitude: self.amplitude, roughness: self.roughness }
    }
}

/// One ball of a union.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Ball {
    pub centre: [f64; 3],
    pub radius: f64,
}

/// The surface a hypertexture amplifies.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SdfShape {
    /// A triangle mesh (OBJ file).
    Mesh(MeshShape),
    /// A union of balls in the unit cube (exact distance).
    Balls(Vec<Ball>),
    /// An OpenVDB float level set ([`super::vdb::load_vdb_level_set`]): exact in its narrow
    /// band, clamped to the band's half-width beyond it.
    Vdb(VdbShape),
}

/// An OpenVDB level set centred in the unit cube with `margin` on every side.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct VdbShape {
    /// `.vdb` file (resolved against the scene's folder, then `assets/`). Required.
    pub path: PathBuf,
    /// Empty border around the band's bounding box, unit-cube units. Default 0.12.
    pub margin: f64,
}

impl Default for VdbShape {
    fn default() -> Self {
        VdbShape { path: PathBuf::new(), margin: 0.12 }
    }
}

/// A mesh scaled to fit the unit cube with `margin` on every side, its signed distance
/// sampled on a `resolution^3` grid.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MeshShape {
    /// OBJ file (resolved against the scene's folder, then `assets/`). Required.
    pub path: PathBuf,
    /// Distance samples per axis. Default 64.
    pub resolution: u32,
    /// Empty border around the mesh's bounding box, unit-cube units (room for the shell). Default 0.12.
    pub margin: f64,
}

impl Default for MeshShape {
    fn default() -> Self {
        MeshShape { path: PathBuf::new(), resolution: 64, margin: 0.12 }
    }
}

/// A signed distance field the producer evaluates.
#[derive(Clone, Debug)]
pub enum SdfField {
    Grid(Arc<SdfGrid>),
    Balls(Vec<Ball>),
}

impl SdfField {
    /// Signed distance at `p` (unit cube), f32 as the bricks store it.
    pub fn distance(&self, p: [f64; 3]) -> f32 {
        match self {
            SdfField::Grid(g) => g.sample(p),
            SdfField::Balls(balls) => {
                let d = balls.iter().map(|b| (0..3).map(|a| (p[a] - b.centre[a]).powi(2)).sum::<f64>().sqrt() - b.radius).fold(f64::INFINITY, f64::min);
                d as f32
            }
        }
    }

    /// Signed distance at an f32 point, f32 arithmetic only (the bricks' path; a GPU twin
    /// computes the same bits): the grid's trilinear sample, or the nearest ball's
    /// `sqrt((dx² + dy²) + dz²) − r`.
    pub fn distance_f32(&self, p: [f32; 3]) -> f32 {
        match self {
            SdfField::Grid(g) => g.sample_f32(p),
            SdfField::Balls(balls) => balls
                .iter()
                .map(|b| {
                    let c = b.centre.map(|x| x as f32);
                    let (dx, dy, dz) = (p[0] - c[0], p[1] - c[1], p[2] - c[2]);
                    (dx * dx + dy * dy + dz * dz).sqrt() - b.radius as f32
                })
                .fold(f32::INFINITY, f32::min),
        }
    }

    /// Bound on `|∇distance|`.
    pub fn lipschitz(&self) -> f32 {
        match self {
            SdfField::Grid(g) => g.lipschitz,
            SdfField::Balls(_) => 1.0,
        }
    }
}

/// The signed distance grid of a mesh file, built once per (file, resolution, margin) and
/// shared by every producer that names it (a material edit does not rebuild it).
pub fn mesh_grid(path: &Path, resolution: u32, margin: f64) -> Result<Arc<SdfGrid>, String> {
    static CACHE: OnceLock<Mutex<HashMap<(PathBuf, u32, u64), Arc<SdfGrid>>>> = OnceLock::new();
    if !(4..=256).contains(&resolution) {
        return Err(format!("mesh {}: resolution = {resolution} must be in 4..=256", path.display()));
    }
    if !(margin.is_finite() && (0.0..0.5).contains(&margin)) {
        return Err(format!("mesh {}: margin = {margin} must be in [0, 0.5)", path.display()));
    }
    let key = (path.to_path_buf(), resolution, margin.to_bits());
    let cache = CACHE.get_or_init(Default::default);
    if let Some(g) = cache.lock().map_err(|_| "mesh grid cache poisoned")?.get(&key) {
        return Ok(g.clone());
    }
    let mesh = load_obj(path).map_err(|e| e.to_string())?.normalised(margin);
    let grid = Arc::new(SdfGrid::build(&MeshSdf::new(&mesh), resolution));
    cache.lock().map_err(|_| "mesh grid cache poisoned")?.insert(key, grid.clone());
    Ok(grid)
}

/// A hypertexture as a [`BrickProducer`] (material voxels).
#[derive(Clone, Debug)]
pub struct Hypertexture {
    pub field: SdfField,
    pub material: HypertextureMaterial,
    pub n: u32,
    pub m: u32,
    pub max_level: u32,
}

impl Hypertexture {
    /// What `produce` answers for `key` without filling a brick: empty or the constant core
    /// where the grown node's distance bounds prove it (f64), a brick otherwise.
    pub fn classify(&self, key: NodeKey) -> Produced {
        let r = self.info().voxels_per_axis(key.level);
        let lo = key.min_corner(self.n);
        let size = key.size(self.n);
        let centre = lo.map(|c| c + 0.5 * size);
        // Half-diagonal of the node grown by one voxel of its level (the apron).
        let half = 3f64.sqrt() * (0.5 * size + 1.0 / r as f64);
        let reach = self.field.lipschitz() * half as f32;
        let d = self.field.distance(centre);
        let bound = NOISE_BOUND_SLACK * self.material.fbm().bound();
        let shell = self.material.shell as f32;
        // The largest α anywhere in the grown region cannot be positive: empty.
        if 0.5 - (d - reach) / shell + bound <= 0.0 {
            return Produced { content: NodeContent::Empty, terminal: true };
        }
        // The smallest α there is still 1: the constant core.
        if 0.5 - (d + reach) / shell - bound >= 1.0 {
            return Produced { content: NodeContent::Constant(self.voxel(1.0)), terminal: true };
        }
        Produced { content: NodeContent::Brick, terminal: key.level >= self.max_level }
    }

    /// α at a point whose distance is `d` and noise `noise`.
    fn alpha(&self, d: f32, noise: f32) -> f32 {
        let inv_shell = (1.0 / self.material.shell) as f32;
        (0.5 - d * inv_shell + noise).clamp(0.0, 1.0)
    }

    fn voxel(&self, alpha: f32) -> Voxel {
        let (s, c) = (self.material.surface_colour, self.material.core_colour);
        let colour = [0, 1, 2].map(|i| s[i] + alpha * (c[i] - s[i]));
        material(colour, self.material.sigma * alpha)
    }
}

impl BrickProducer for Hypertexture {
    fn info(&self) -> VolumeInfo {
        VolumeInfo {
            n: self.n,
            m: self.m,
            max_level: self.max_level,
            kind: VoxelKind::Material,
            sigma_scale: self.material.sigma,
            scale_free: false,
            surface_steps: false,
            binary: false,
        }
    }

    fn produce(&self, key: NodeKey, brick: &mut [Voxel]) -> Produced {
        let produced = self.classify(key);
        if produced.content == NodeContent::Brick {
            let info = self.info();
            let r = info.voxels_per_axis(key.level);
            let fbm = self.material.fbm();
            fill_brick(&info, key, brick, |g| {
                let p = g.map(|c| centre_f32(c, r));
                self.voxel(self.alpha(self.field.distance_f32(p), fbm.at_voxel(g, r)))
            });
        }
        produced
    }

    fn gpu_kernel(&self) -> Option<super::GpuKernel> {
        Some(super::GpuKernel::Hypertexture(self.clone()))
    }

    fn sample_f64(&self, p: [f64; 3]) -> [f64; 4] {
        let r = self.info().voxels_per_axis(self.max_level);
        self.voxel(self.alpha(self.field.distance(p), self.material.fbm().at_point(p, r))).map(|x| x as f64)
    }

    fn name(&self) -> String {
        let what = match &self.field {
            SdfField::Grid(g) => format!("mesh SDF {}^3", g.res),
            SdfField::Balls(b) => format!("{} balls", b.len()),
        };
        format!("hypertexture of {what} (n={}, m={}, depth {}, {} octaves)", self.n, self.m, self.max_level, self.material.octaves)
    }
}
