//! A noise-amplified density: a soft ball carved by fractal improved Perlin noise — the
//! paper's procedural amplification (§7 Examples 1 and 4) in its simplest form.
//!
//! `σ(p) = σ_max · clamp(1 − |p − c| / r + A · Σ_o w_o 2^{-o·h} noise(2^o f₀ p), 0, 1)`,
//! colour constant. Band limiting (the mip of a procedural volume, paper §5.2): at level
//! `L` the lattice has `R = M·N^L` voxels per axis; an octave of frequency `f_o` is kept
//! with weight `w_o = clamp(R / (2 f_o) − 1, 0, 1)` — whole when a noise cell spans ≥ 4
//! voxels, gone at 2 voxels (Nyquist). Perlin noise has zero mean, so a dropped octave is
//! replaced by its average, which is what box-filtering the finer level would give.
//!
//! Nodes whose region (grown by one voxel for the apron) cannot reach positive density
//! (`1 − d_min/r + A·Σ 2^{-o·h} ≤ 0`) are empty. The voxels are computed with f32 products, sums
//! and one correctly rounded square root, so the GPU producer reproduces them (H14).

use serde::{Deserialize, Serialize};

use super::perlin::Fbm;
use super::{BrickProducer, NodeContent, Produced, VolumeInfo, fill_brick};
use crate::structure::voxel::material;
use crate::structure::{NodeKey, Voxel, VoxelKind};

/// Parameters of a [`NoiseCloud`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct NoiseCloud {
    /// Tree arity. Default 2.
    pub n: u32,
    /// Brick size. Default 8.
    pub m: u32,
    /// Deepest level. Default 5.
    pub max_level: u32,
    /// Noise seed. Default 1.
    pub seed: u32,
    /// Frequency of octave 0, noise cells per unit cube (integer: the lattice stays exact). Default 4.
    pub base_frequency: u64,
    /// Number of octaves. Default 6.
    pub octaves: u32,
    /// Amplitude of octave 0 relative to the ball's falloff. Default 0.6.
    pub amplitude: f32,
    /// Roughness: octave o has amplitude `amplitude · 2^{-o·roughness}`. Default 1.0.
    pub roughness: f32,
    /// Ball centre in the unit cube. Default (0.5, 0.5, 0.5).
    pub centre: [f64; 3],
    /// Ball radius. Default 0.4.
    pub radius: f64,
    /// Peak extinction per unit length. Default 40.
    pub sigma: f32,
    /// Colour. Default (0.95, 0.95, 1.0).
    pub colour: [f32; 3],
}

impl Default for NoiseCloud {
    fn default() -> Self {
        NoiseCloud {
            n: 2,
            m: 8,
            max_level: 5,
            seed: 1,
            base_frequency: 4,
            octaves: 6,
            amplitude: 0.6,
            roughness: 1.0,
            centre: [0.5; 3],
            radius: 0.4,
            sigma: 40.0,
            colour: [0.95, 0.95, 1.0],
        }
    }
}

impl NoiseCloud {
    /// Finite, non-negative material and finite noise parameters (testing.md H13).
    pub fn validate(&self) -> Result<(), String> {
        super::check_material(self.sigma, self.colour)?;
        if !(self.amplitude.is_finite() && self.roughness.is_finite()) {
            return Err(format!("amplitude {} and roughness {} must be finite", self.amplitude, self.roughness));
        }
        if !(self.centre.iter().all(|c| c.is_finite()) && self.radius.is_finite() && self.radius >= 0.0) {
            return Err(format!("centre {:?} and radius {} must be finite (radius >= 0)", self.centre, self.radius));
        }
        Ok(())
    }

    /// The cloud's octaves as an [`Fbm`].
    pub fn fbm(&self) -> Fbm {
        Fbm { seed: self.seed, base_frequency: self.base_frequency, octaves: self.octaves, amplitude: self.amplitude, roughness: self.roughness }
    }

    fn density(&self, falloff: f32, noise: f32) -> f32 {
        self.sigma * (falloff + noise).clamp(0.0, 1.0)
    }

    /// Density of global voxel `g` on the lattice of `r` voxels per axis — f32 arithmetic
    /// only (products, sums, one correctly rounded square root, no division), so the GPU producer
    /// (`shaders/produce_noise.wgsl`) computes the same bits, up to fused multiply-adds.
    pub fn voxel(&self, g: [u64; 3], r: u64) -> Voxel {
        let p = g.map(|c| centre_f32(c, r));
        material(self.colour, self.density(self.falloff_f32(p), self.fbm().at_voxel(g, r)))
    }

    /// What [`BrickProducer::produce`] answers for `key`, without filling the brick:
    /// empty when the node's region (grown by one voxel for the apron) cannot reach positive
    /// density, else a brick (the GPU producer fills it).
    pub fn classify(&self, key: NodeKey) -> Produced {
        let r = self.info().voxels_per_axis(key.level);
        let lo = key.min_corner(self.n);
        let size = key.size(self.n);
        let grow = 1.0 / r as f64;
        let d2_min: f64 = (0..3)
            .map(|a| {
                let (a0, a1) = (lo[a] - grow, lo[a] + size + grow);
                (self.centre[a] - self.centre[a].clamp(a0, a1)).powi(2)
            })
            .sum();
        // f32 rounding of the voxels' falloff is far below this margin.
        let max_falloff = 1.0 - d2_min.sqrt() / self.radius + 1e-5;
        if max_falloff as f32 + self.fbm().bound() <= 0.0 {
            return Produced { content: NodeContent::Empty, terminal: true };
        }
        Produced { content: NodeContent::Brick, terminal: key.level >= self.max_level }
    }

    /// `1 − |p − c| / radius`, f32 in a fixed order (the square root correctly rounded,
    /// which the GPU's `sqrt_rn` reproduces).
    pub fn falloff_f32(&self, p: [f32; 3]) -> f32 {
        let c = self.centre.map(|x| x as f32);
        let inv_r = (1.0 / self.radius) as f32;
        let (dx, dy, dz) = (p[0] - c[0], p[1] - c[1], p[2] - c[2]);
        1.0 - (dx * dx + dy * dy + dz * dz).sqrt() * inv_r
    }

    fn falloff_f64(&self, p: [f64; 3]) -> f64 {
        1.0 - (0..3).map(|a| (p[a] - self.centre[a]).powi(2)).sum::<f64>().sqrt() / self.radius
    }
}

/// Centre of voxel `g` of a lattice of `r` voxels, `(2g + 1) · (1 / 2r)` in f32: the integer
/// rounded once, the reciprocal rounded once (exact when `r` is a power of two), one product.
pub fn centre_f32(g: u64, r: u64) -> f32 {
    ((2 * g + 1) as f32) * ((0.5 / r as f64) as f32)
}

impl BrickProducer for NoiseCloud {
    fn info(&self) -> VolumeInfo {
        VolumeInfo {
            n: self.n,
            m: self.m,
            max_level: self.max_level,
            kind: VoxelKind::Material,
            sigma_scale: self.sigma,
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
            fill_brick(&info, key, brick, |g| self.voxel(g, r));
        }
        produced
    }

    fn gpu_kernel(&self) -> Option<super::GpuKernel> {
        Some(super::GpuKernel::Noise(self.clone()))
    }

    fn sample_f64(&self, p: [f64; 3]) -> [f64; 4] {
        let r = self.info().voxels_per_axis(self.max_level);
        let v = material(self.colour, self.density(self.falloff_f64(p) as f32, self.fbm().at_point(p, r)));
        v.map(|x| x as f64)
    }

    fn name(&self) -> String {
        format!("noise cloud (n={}, m={}, depth {}, {} octaves)", self.n, self.m, self.max_level, self.octaves)
    }
}
