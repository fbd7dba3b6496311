//! Render settings shared by the CPU renderer, the oracle and (later) the GPU pass.

use serde::{Deserialize, Serialize};

/// Per-frame render settings.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RenderSettings {
    /// Image width in pixels. Default 256.
    pub width: u32,
    /// Image height in pixels. Default 256.
    pub height: u32,
    /// Cone scale: the descent stops where a voxel projects to at most `lod_bias` pixels
    /// (1 = the paper's rule; 2 = half the resolution). Default 1.
    pub lod_bias: f32,
    /// Ray-march step in units of the current footprint (≥ one voxel of the node). Default 0.5.
    pub step: f32,
    /// Early termination once the accumulated opacity reaches this. Default 0.99.
    pub opacity_threshold: f32,
    /// Gradient (Phong) shading on or off. Default on.
    pub shading: bool,
    /// Quadrilinear mip filtering (blend of two levels from the 3-entry queue); off samples
    /// only the node's own brick. Default on.
    pub mip_filtering: bool,
    /// Scalar volumes: integrate the transfer function over each step's linear segment
    /// (pre-integration, paper §5.2); off classifies one point sample per step
    /// (post-classification, `α = 1 − e^{−σ(s_mid)·dt}`). Default on.
    pub preintegration: bool,
    /// Linear background colour behind the volumes. Default (0.1, 0.12, 0.16).
    pub background: [f32; 3],
    /// Direction towards the light (world). Default (0.4, 0.8, 0.5).
    pub light_dir: [f32; 3],
    /// Cap on kd-restart iterations per ray per volume (testing.md H4). Default 4096.
    pub max_iterations: u32,
}

impl Default for RenderSettings {
    fn default() -> Self {
        RenderSettings {
            width: 256,
            height: 256,
            lod_bias: 1.0,
            step: 0.5,
            opacity_threshold: 0.99,
            shading: true,
            mip_filtering: true,
            preintegration: true,
            background: [0.1, 0.12, 0.16],
            light_dir: [0.4, 0.8, 0.5],
            max_iterations: 4096,
        }
    }
}

/// Why settings cannot be used.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum SettingsError {
    #[error("render size {0}×{1} is outside 1..=8192")]
    BadSize(u32, u32),
    #[error("setting `{0}` = {1} is out of range ({2})")]
    OutOfRange(&'static str, f32, &'static str),
}

impl RenderSettings {
    pub fn validate(&self) -> Result<(), SettingsError> {
        if !(1..=8192).contains(&self.width) || !(1..=8192).contains(&self.height) {
            return Err(SettingsError::BadSize(self.width, self.height));
        }
        if !(self.lod_bias.is_finite() && self.lod_bias > 0.0) {
            return Err(SettingsError::OutOfRange("lod_bias", self.lod_bias, "> 0"));
        }
        if !(self.step.is_finite() && self.step >= 1.0 / 64.0 && self.step <= 8.0) {
            return Err(SettingsError::OutOfRange("step", self.step, "1/64 ..= 8"));
        }
        if !(self.opacity_threshold > 0.0 && self.opacity_threshold <= 1.0) {
            return Err(SettingsError::OutOfRange("opacity_threshold", self.opacity_threshold, "(0, 1]"));
        }
        if self.max_iterations == 0 {
            return Err(SettingsError::OutOfRange("max_iterations", 0.0, "≥ 1"));
        }
        Ok(())
    }
}
