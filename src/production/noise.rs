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
//! (`1 − d_min/r + A·Σ 2^{-o·h} ≤ 0`) are empty.

use serde::{Deserialize, Serialize};

use super::perlin::{lattice_point, lattice_point_f64, perlin3};
use super::{BrickProducer, NodeContent, Produced, VolumeInfo, fill_brick, voxel_centre};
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
    fn octave_amplitude(&self, o: u32) -> f32 {
        self.amplitude * (2f32).powf(-(o as f32) * self.roughness)
    }

    /// Band-limiting weight of octave `o` on a lattice of `r` voxels per axis.
    pub fn octave_weight(&self, o: u32, r: u64) -> f32 {
        let f = (self.base_frequency << o) as f64;
        ((r as f64 / (2.0 * f)) - 1.0).clamp(0.0, 1.0) as f32
    }

    fn density(&self, falloff: f32, noise: f32) -> f32 {
        self.sigma * (falloff + noise).clamp(0.0, 1.0)
    }

    /// Density of global voxel `g` on the lattice of `r` voxels per axis.
    fn voxel(&self, g: [u64; 3], r: u64, centre: [f64; 3]) -> Voxel {
        let mut noise = 0.0;
        for o in 0..self.octaves {
            let w = self.octave_weight(o, r);
            if w > 0.0 {
                let (c, f) = lattice_point(g, r, self.base_frequency << o);
                noise += w * self.octave_amplitude(o) * perlin3(c, f, self.seed.wrapping_add(o));
            }
        }
        material(self.colour, self.density(self.falloff(centre), noise))
    }

    fn falloff(&self, p: [f64; 3]) -> f32 {
        let d = ((0..3).map(|a| (p[a] - self.centre[a]).powi(2)).sum::<f64>()).sqrt();
        (1.0 - d / self.radius) as f32
    }
}

impl BrickProducer for NoiseCloud {
    fn info(&self) -> VolumeInfo {
        VolumeInfo { n: self.n, m: self.m, max_level: self.max_level, kind: VoxelKind::Material, sigma_scale: self.sigma }
    }

    fn produce(&self, key: NodeKey, brick: &mut [Voxel]) -> Produced {
        let info = self.info();
        let r = info.voxels_per_axis(key.level);
        // Region of the node grown by one voxel (its apron), distance to the ball centre.
        let lo = key.min_corner(self.n);
        let size = key.size(self.n);
        let grow = 1.0 / r as f64;
        let d_min = (0..3)
            .map(|a| {
                let (a0, a1) = (lo[a] - grow, lo[a] + size + grow);
                (self.centre[a] - self.centre[a].clamp(a0, a1)).powi(2)
            })
            .sum::<f64>()
            .sqrt();
        let max_noise: f32 = (0..self.octaves).map(|o| self.octave_amplitude(o)).sum();
        if (1.0 - d_min / self.radius) as f32 + max_noise <= 0.0 {
            return Produced { content: NodeContent::Empty, terminal: true };
        }
        fill_brick(&info, key, brick, |g| self.voxel(g, r, voxel_centre(&info, key.level, g)));
        Produced { content: NodeContent::Brick, terminal: key.level >= self.max_level }
    }

    fn sample_f64(&self, p: [f64; 3]) -> [f64; 4] {
        let r = self.info().voxels_per_axis(self.max_level);
        let mut noise = 0.0;
        for o in 0..self.octaves {
            let w = self.octave_weight(o, r);
            if w > 0.0 {
                let (c, f) = lattice_point_f64(p, self.base_frequency << o);
                noise += w * self.octave_amplitude(o) * perlin3(c, f, self.seed.wrapping_add(o));
            }
        }
        let v = material(self.colour, self.density(self.falloff(p), noise));
        v.map(|x| x as f64)
    }

    fn name(&self) -> String {
        format!("noise cloud (n={}, m={}, depth {}, {} octaves)", self.n, self.m, self.max_level, self.octaves)
    }
}
