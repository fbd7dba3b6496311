//! Gradient (pseudo-Phong) shading, paper §5.2: "pseudo-Phong lighting (using the density
//! gradient as the normal)".
//!
//! The normal is `−∇σ / |∇σ|`, computed in the volume's local space and taken to world
//! space by the inverse transpose of `world_from_volume`.
//!
//! **One model for every sample, at every level.** A material sample is lit as a surface in
//! proportion to its *surface weight* `s`: `albedo·((1 − s) + s·(ambient + diffuse·n·l)) +
//! s·specular`. A homogeneous medium (`∇σ = 0`: a constant node, a brick's interior)
//! scatters its albedo unshaded; a step of the finest data is a lit surface. `s` is what
//! keeps the *lit share* of a crossing independent of the LOD. A level whose voxel is `w`
//! (local length) holds a step as a ramp one voxel wide, of optical depth `b = |∇σ|·w²`;
//! in the finest data (voxel `ℓ ≤ w`) the same step is lit over its first `b·ℓ/w` of
//! optical depth. So the ramp is lit by the share that finest zone carries:
//!
//! `s = (1 − e^{−b·ℓ/w}) / (1 − e^{−b})`
//!
//! — `ℓ/w` for an optically thin ramp (the lit optical depth `σ·ℓ` whatever the level:
//! the sphere's soft shell), 1 for an opaque one (the Menger sponge's crisp faces), exactly
//! 1 at the finest level (`ℓ = w`, the model before this one and the oracles'). Lighting
//! every sample with a gradient fully (that older model at every level) lit a coarse ramp's
//! whole depth: the sphere's LOD bands showed as rings and its widened shell as a dark rim,
//! and constant nodes were bright next to their lit bricks.
//!
//! The ramp argument holds where a level's gradient *is* the filter of a finer step: the
//! producers of [`VolumeInfo::surface_steps`] (the shapes, the Menger sponge). A resolved
//! field (noise clouds, hypertextures, scans) has its own gradient at every level, which the
//! finest data has too: there `rel = 1` and `s = 1` wherever the gradient counts, as in the
//! finest data (treating a cloud's coarse gradient as a filtered step left it unlit: RMSE
//! 0.085 against the oracle instead of 0.023). Scalar volumes have no extinction to measure
//! a ramp in (a transfer function classifies them): their samples are lit fully (`s = 1`). Where `|∇σ|` is tiny the sample is unlit (the guard also keeps the
//! normalisation finite, testing.md H12).

use bevy::math::{Mat3, Vec3};

use crate::structure::VolumeInfo;

/// Lighting constants and the frame of one volume.
#[derive(Clone, Copy, Debug)]
pub struct ShadeParams {
    pub enabled: bool,
    /// Unit direction towards the light, world space.
    pub light: Vec3,
    /// Unit direction towards the eye, world space (per ray).
    pub view: Vec3,
    /// Inverse transpose of the local→world linear map.
    pub normal_from_local: Mat3,
}

/// Ambient, diffuse and specular weights; specular exponent.
pub const AMBIENT: f32 = 0.25;
pub const DIFFUSE: f32 = 0.75;
pub const SPECULAR: f32 = 0.25;
pub const SHININESS: f32 = 32.0;
/// Below this squared gradient magnitude (per unit length, local) a sample is unlit.
pub const MIN_GRADIENT2: f32 = 1e-20;

/// Lit colour of a sample of albedo `albedo`; `gradient` is only evaluated when shading.
/// The gradient is `scale` times smaller than per unit of local length (the traversal gives
/// it per unit of its brick's node, `scale = N^L`): its direction gives the normal, and at
/// deep levels the per-length gradient's square would overflow f32 (an overflowing
/// `g2·scale²` still compares as large). `depth` turns `|gradient|` into the ramp's optical
/// depth `b` ([`surface_depth`]); `rel` is `ℓ/w` ([`surface_rel`]), negative for a scalar
/// sample (`s = 1`).
pub fn shade(p: &ShadeParams, albedo: Vec3, scale: f32, depth: f32, rel: f32, gradient: impl FnOnce() -> Vec3) -> Vec3 {
    if !p.enabled {
        return albedo;
    }
    let local = gradient();
    let g = p.normal_from_local * local;
    let g2 = g.length_squared();
    if !(g2 * (scale * scale) > MIN_GRADIENT2) {
        return albedo;
    }
    let s = surface_weight(local.length() * depth, rel);
    let nrm = -g / g2.sqrt();
    let diffuse = nrm.dot(p.light).max(0.0);
    let half = (p.light + p.view).normalize_or_zero();
    let spec = if diffuse > 0.0 { nrm.dot(half).max(0.0).powf(SHININESS) } else { 0.0 };
    albedo * ((1.0 - s) + s * (AMBIENT + DIFFUSE * diffuse)) + Vec3::splat(s * SPECULAR * spec)
}

/// `1 − e^{−x}`, by its series below 10^-3 (where the subtraction would cancel).
pub fn one_minus_exp(x: f32) -> f32 {
    if x < 1e-3 { x - 0.5 * x * x } else { 1.0 - (-x).exp() }
}

/// The surface weight `s = (1 − e^{−b·rel}) / (1 − e^{−b})` of a ramp of optical depth `b`
/// whose finest zone is `rel` of it; 1 for a scalar sample (`rel < 0`), `rel` where `b`
/// underflows (the thin limit).
pub fn surface_weight(b: f32, rel: f32) -> f32 {
    if rel < 0.0 {
        return 1.0;
    }
    if !(b > 0.0) {
        return rel;
    }
    (one_minus_exp(b * rel) / one_minus_exp(b)).min(1.0)
}

/// `N^-max_level`, the root's scale relative to the finest level's, for a volume of
/// [`VolumeInfo::surface_steps`] (the GPU reads it as `GpuVolume::finest_inv`); 0 otherwise,
/// which makes `rel = 1` at every level: a resolved field's gradient is its own at every
/// level, and a scale-free volume's every level is its own finest (σ per node size).
pub fn finest_inv(info: &VolumeInfo) -> f32 {
    if info.surface_steps && !info.scale_free { (info.n as f32).powi(-(info.max_level as i32)) } else { 0.0 }
}

/// `ℓ/w` of a level of scale `scale = N^L`: `min(1, scale·finest_inv)`, 1 when scale-free.
pub fn surface_rel(finest_inv: f32, scale: f32) -> f32 {
    if finest_inv > 0.0 { (scale * finest_inv).min(1.0) } else { 1.0 }
}

/// `shade`'s `(depth, rel)` for a quadrilinear sample whose finer entry has scale `scale`
/// and weight `w` (1: one entry). The blend's voxel is `w_f·N^(1−w)`, continuous in the
/// mip level: at a level switch the finer entry changes but the product does not, so the
/// surface weight does not jump there (`tests/popping.rs`). Without surface steps
/// (`finest_inv = 0`) `rel` stays 1 at every blend.
pub fn surface_terms(finest_inv: f32, scale: f32, n: u32, m: u32, scale_free: bool, w: f32) -> (f32, f32) {
    let q = if w < 1.0 && finest_inv > 0.0 { (n as f32).powf(1.0 - w) } else { 1.0 };
    (surface_depth(scale, m, scale_free) * (q * q), surface_rel(finest_inv, scale) / q)
}

/// The factor that turns a gradient per unit of a node of scale `scale` in a tree of brick
/// size `m` into the optical depth of a one-voxel ramp: `b = |∇σ|·w²` with `w = 1/(m·scale)`
/// and `|∇σ| = scale·|gradient|`, so `1/(m²·scale)`. A scale-free volume's gradient is of
/// its stored values and its σ is `scale` times those: `1/m²`.
pub fn surface_depth(scale: f32, m: u32, scale_free: bool) -> f32 {
    let m2 = (m * m) as f32;
    if scale_free { 1.0 / m2 } else { 1.0 / (m2 * scale) }
}
