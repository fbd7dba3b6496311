//! Procedural detail on a scanned volume (paper §7 Example 1: "we also added scales of
//! Perlin noise to increase richness"): every scalar voxel is modulated by band-limited fBm,
//! `s' = clamp(s · (1 + n(p)), 0, 1)`, with `n` the [`Fbm`] of the voxel's exact lattice point
//! at the node's level (so the detail is filtered per level like the procedural volumes, and
//! aprons equal the neighbours' interiors bitwise).
//!
//! The modulation is multiplicative: empty nodes of the scan stay empty (skipped), while a
//! constant non-zero node becomes a brick, since the noise varies inside it.

use std::sync::Arc;

use serde::{Deserialize, Serialize};

use super::perlin::{Fbm, MAX_OCTAVES};
use super::{BrickProducer, NodeContent, Produced, VolumeInfo, fill_brick};
use crate::structure::{NodeKey, Voxel, VoxelKind};

/// Noise octaves added to a scan.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct NoiseDetail {
    /// Default 5.
    pub octaves: u32,
    /// Frequency of octave 0, cells per unit cube of the (tiled) volume. Default 64.
    pub base_frequency: u64,
    /// Relative amplitude of octave 0. Default 0.35.
    pub amplitude: f32,
    /// Octave o has amplitude `amplitude · 2^{-o·roughness}`. Default 1.
    pub roughness: f32,
    /// Default 3.
    pub seed: u32,
}

impl Default for NoiseDetail {
    fn default() -> Self {
        NoiseDetail { octaves: 5, base_frequency: 64, amplitude: 0.35, roughness: 1.0, seed: 3 }
    }
}

impl NoiseDetail {
    pub fn fbm(&self) -> Fbm {
        Fbm { seed: self.seed, base_frequency: self.base_frequency, octaves: self.octaves, amplitude: self.amplitude, roughness: self.roughness }
    }

    /// The first thing wrong, naming the field.
    pub fn validate(&self) -> Result<(), String> {
        if self.octaves > MAX_OCTAVES {
            return Err(format!("octaves = {} exceeds {MAX_OCTAVES}", self.octaves));
        }
        if self.base_frequency == 0 || self.base_frequency > 1 << 24 {
            return Err(format!("base_frequency = {} must be in 1..=2^24", self.base_frequency));
        }
        if !(self.amplitude.is_finite() && self.roughness.is_finite()) {
            return Err("amplitude and roughness must be finite".into());
        }
        Ok(())
    }
}

/// A scalar producer with [`NoiseDetail`] on top.
pub struct Detailed {
    inner: Arc<dyn BrickProducer>,
    fbm: Fbm,
}

impl Detailed {
    pub fn new(inner: Arc<dyn BrickProducer>, detail: &NoiseDetail) -> Result<Self, String> {
        detail.validate()?;
        if inner.info().kind != VoxelKind::Scalar {
            return Err(format!("{} is not a scalar volume", inner.name()));
        }
        Ok(Detailed { inner, fbm: detail.fbm() })
    }

    fn modulate(&self, s: f32, noise: f32) -> f32 {
        (s * (1.0 + noise)).clamp(0.0, 1.0)
    }
}

impl BrickProducer for Detailed {
    fn info(&self) -> VolumeInfo {
        self.inner.info()
    }

    fn produce(&self, key: NodeKey, brick: &mut [Voxel]) -> Produced {
        let info = self.info();
        let produced = self.inner.produce(key, brick);
        let scan: Vec<f32> = match produced.content {
            NodeContent::Empty => return produced,
            NodeContent::Constant(v) => vec![v[0]; info.brick_len()],
            NodeContent::Brick => brick.iter().map(|v| v[0]).collect(),
        };
        let r = info.voxels_per_axis(key.level);
        // fill_brick visits the stored voxels in index order.
        let mut i = 0;
        fill_brick(&info, key, brick, |g| {
            let s = scan[i];
            i += 1;
            [self.modulate(s, self.fbm.at_voxel(g, r)), 0.0, 0.0, 0.0]
        });
        Produced { content: NodeContent::Brick, terminal: key.level >= info.max_level }
    }

    fn sample_f64(&self, p: [f64; 3]) -> [f64; 4] {
        let r = self.info().voxels_per_axis(self.info().max_level);
        let s = self.inner.sample_f64(p)[0];
        [self.modulate(s as f32, self.fbm.at_point(p, r)) as f64, 0.0, 0.0, 0.0]
    }

    fn name(&self) -> String {
        format!("{} + {} noise octaves", self.inner.name(), self.fbm.octaves)
    }
}
