//! Gradient (pseudo-Phong) shading, paper §5.2: "pseudo-Phong lighting (using the density
//! gradient as the normal)".
//!
//! The normal is `−∇σ / |∇σ|`, computed in the volume's local space and taken to world
//! space by the inverse transpose of `world_from_volume`. Where `|∇σ|` is tiny (inside
//! homogeneous regions, at the centre of a sphere field) the sample is left unlit
//! (`inverseSqrt(max(|g|², 1e-20))` guards the normalisation, testing.md H12).

use bevy::math::{Mat3, Vec3};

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
/// it per unit of its brick's node, `scale = N^L`): only its direction is used, and at deep
/// levels the per-length gradient's square would overflow f32 (an overflowing `g2·scale²`
/// still compares as large).
pub fn shade(p: &ShadeParams, albedo: Vec3, scale: f32, gradient: impl FnOnce() -> Vec3) -> Vec3 {
    if !p.enabled {
        return albedo;
    }
    let g = p.normal_from_local * gradient();
    let g2 = g.length_squared();
    if !(g2 * (scale * scale) > MIN_GRADIENT2) {
        return albedo;
    }
    let nrm = -g / g2.sqrt();
    let diffuse = nrm.dot(p.light).max(0.0);
    let half = (p.light + p.view).normalize_or_zero();
    let spec = if diffuse > 0.0 { nrm.dot(half).max(0.0).powf(SHININESS) } else { 0.0 };
    albedo * (AMBIENT + DIFFUSE * diffuse) + Vec3::splat(SPECULAR * spec)
}
