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
//! a ramp in (a transfer function classifies them): their samples are lit fully (`s = 1`).
//! Where `|∇σ|` is tiny the sample is unlit (the guard also keeps the normalisation finite,
//! testing.md H12).
//!
//! **The surface gate.** A coarse level's gradient reaches past its ramp: the shading's
//! central difference of ½ voxel sees the ramp from half a voxel into the plateau, where
//! the density is the solid's and `b` is small. As a thin ramp that sample was lit by
//! `s → rel`. But the finest data's gradient ends one finest voxel `ℓ` past the step (its
//! ramp ℓ wide, the difference's ½ℓ), and a coarse ramp puts the step half-way up: every
//! sample more than `ℓ` past it lies where the finest data is unlit solid. A ray that never
//! crosses the step sees nothing else: one entering a wall through the volume's clipped box
//! face, or running down a wall. So on the sponge's outer faces, whose smallest holes are one
//! voxel wide at level 2 and put every solid voxel in some hole's reach, the whole face was
//! lit at `rel`, grey where the truth shows the unlit solid (`results/menger-investigation.md`,
//! stop 29). The position past the step is known from the lattice: with the difference of
//! ½ voxel, `ρ = |∇σ|·w/σ = b/(σ·w)` is `1 + w/2x` on the ramp's empty half (`x` from its
//! foot, ≥ 2), `(3/2 − x/w)/min(1, x/w)` past its middle (the step), 0 where the difference
//! leaves the ramp. One finest voxel past the step (`x = w(½ + rel)`) it is
//!
//! `ρ_ℓ = (1 − rel) / min(1, ½ + rel)`,
//!
//! and a sample is lit by `s·min(1, ρ/ρ_ℓ)` ([`surface_gate`]): all of `s` up to `ℓ` past
//! the step, falling to 0 where the coarse gradient is the difference's alone. `ρ_ℓ = 0` at
//! `rel = 1`, so the finest level is gated nowhere and lit as the oracles light it; the
//! unit test checks `ρ_ℓ` against the lattice's own ramp and difference.
//!
//! **Unresolved faces** ([`VolumeInfo::binary`]: the Menger sponge). A coarse level of a
//! binary medium (solid `σ_m` or empty at the finest level) holds its voxel's solid *fill*
//! `φ = σ/σ_m`. Where `φ < 1` the voxel holds faces its level cannot resolve, which the
//! gradient does not show (a homogeneous run of pattern cells, a constant node) or shows
//! only as one blurred ramp. The finest voxels light each of those faces over its first
//! voxel. So the share of a sample that [`surface_weight`] leaves unlit, `1 − s`, is lit as
//! those faces by the share
//!
//! `u = min(1, (1 − φ)/φ) · (1 − e^{−σ_m·ℓ/c̄})`
//!
//! - `(1 − φ)/φ`: along a ray a binary medium alternates solid and empty chords whose mean
//!   lengths are in the ratio `φ : 1 − φ`; with the holes as wide as the lit layer, that is
//!   the lit share of the solid path. 0 in a solid interior (`φ = 1`, unlit as the finest
//!   data's), all of it where the solid is the smaller part.
//! - `1 − e^{−σ_m·ℓ/c̄}`: the opacity of one finest voxel at the faces' mean incidence.
//! - The faces are the lattice's, axis-aligned ([`Faces`]): the three that face the eye,
//!   weighted by their projected area `|n_i·v|`, lit by their mean `ambient + diffuse·n·l`
//!   and specular, met at the mean incidence `c̄ = Σ|n_i·v|² / Σ|n_i·v|`.
//!
//! A binary volume's resolved faces are the lattice's too, so its ramps are crossed at the
//! same `c̄`: along the ray a ramp of normal depth `b` is `b/c̄` deep, and the finest voxel's
//! lit layer `b·rel/c̄`, so `s = surface_weight(b/c̄, rel)`. A tunnel's walls, met at grazing
//! incidence, are lit as deep as the finest voxels light them, not as a face met head-on.
//! `c̄` is per ray, so it adds no noise: the sample's own normal, whose direction is noise
//! where the blended gradient is weak, needed a floor on its incidence (¼: popping's largest
//! change 0.075 against `c̄`'s 0.058, and the overviews 0.01–0.02 FLIP worse), and the
//! lattice axis nearest that normal still jumped (0.124). Every other volume's ramps are met
//! head-on (`c̄ = 1`, [`Faces::NONE`]), as before.
//!
//! `u` is a closure with no fitted constant, and it is per sample: constant nodes and
//! bricks, every level, the same. It depends on the level only through `rel < 1`, so the
//! finest level is lit as before and as the oracles light it. Measured against two other
//! closures (`1 − φ`; `u` = the layer's opacity wherever `φ < ¾`) in
//! `results/menger-investigation.md` (stop 28).

use bevy::math::{Mat3, Vec3};

use crate::structure::{VolumeInfo, VoxelKind};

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
    /// The unresolved faces of a binary volume as this ray sees them ([`Faces::NONE`]:
    /// every other volume).
    pub faces: Faces,
}

/// The lattice's axis-aligned faces that face the eye, as one ray sees them: the terms of
/// the unresolved faces' light (module docs). `opacity` 0 turns the model off.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Faces {
    /// Mean `ambient + diffuse·n·l`, weighted by projected area.
    pub diffuse: f32,
    /// Mean `(n·h)^shininess` where `n·l > 0`, weighted alike.
    pub specular: f32,
    /// `1 − e^{−σ_m·ℓ/c̄}`: one finest voxel at the faces' mean incidence.
    pub opacity: f32,
    /// `c̄ = Σ|n_i·v|² / Σ|n_i·v|`, the faces' mean incidence: a coarse ramp of the lattice is
    /// crossed at it ([`surface_weight`] takes `b/c̄`). 1 (head-on) for [`Faces::NONE`].
    pub incidence: f32,
}

impl Faces {
    pub const NONE: Faces = Faces { diffuse: 1.0, specular: 0.0, opacity: 0.0, incidence: 1.0 };

    /// The faces of a volume whose finest voxel has optical depth `lit_depth` ([`lit_depth`];
    /// 0: [`Faces::NONE`]) under `light` and `view` (world, unit).
    pub fn new(light: Vec3, view: Vec3, normal_from_local: Mat3, lit_depth: f32) -> Faces {
        if !(lit_depth > 0.0) {
            return Faces::NONE;
        }
        let half = (light + view).normalize_or_zero();
        let (mut area, mut incidence, mut diffuse, mut specular) = (0.0f32, 0.0f32, 0.0f32, 0.0f32);
        for axis in [normal_from_local.x_axis, normal_from_local.y_axis, normal_from_local.z_axis] {
            let len = axis.length();
            if !(len > 0.0) {
                continue;
            }
            let c = axis.dot(view) / len;
            // The face of this axis that faces the eye.
            let n = if c < 0.0 { -axis / len } else { axis / len };
            let w = c.abs();
            let d = n.dot(light).max(0.0);
            area += w;
            incidence += w * w;
            diffuse += w * (AMBIENT + DIFFUSE * d);
            specular += w * if d > 0.0 { n.dot(half).max(0.0).powf(SHININESS) } else { 0.0 };
        }
        if !(incidence > 0.0) {
            return Faces::NONE;
        }
        let incidence = incidence / area;
        Faces { diffuse: diffuse / area, specular: specular / area, opacity: one_minus_exp(lit_depth / incidence), incidence }
    }
}

/// `σ_m·ℓ`, the optical depth of a finest voxel of a binary volume ([`VolumeInfo::binary`],
/// not scale-free: σ per local length); 0 otherwise, which turns the unresolved faces off.
pub fn lit_depth(info: &VolumeInfo) -> f32 {
    if info.binary && !info.scale_free && info.kind == VoxelKind::Material { info.sigma_scale * finest_inv(info) / info.m as f32 } else { 0.0 }
}

/// The unresolved faces' share `u` of a sample of fill `fill` (`σ/σ_m`) at `rel` (`ℓ/w`):
/// `min(1, (1 − φ)/φ)·opacity` on a coarse level (`0 ≤ rel < 1`), else 0.
pub fn unresolved_share(opacity: f32, fill: f32, rel: f32) -> f32 {
    if opacity > 0.0 && (0.0..1.0).contains(&rel) && fill > 0.0 { ((1.0 - fill) / fill).clamp(0.0, 1.0) * opacity } else { 0.0 }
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
/// sample (`s = 1`); `sigma_w` is the sample's optical depth over one voxel of its blend,
/// `σ·w` ([`surface_gate`]; read only where `0 ≤ rel < 1`); `fill` is `σ/σ_m`, the solid's
/// fill of a binary volume's voxel (read only where `p.faces` is on, [`unresolved_share`]).
#[allow(clippy::too_many_arguments)]
pub fn shade(p: &ShadeParams, albedo: Vec3, scale: f32, depth: f32, rel: f32, sigma_w: f32, fill: f32, gradient: impl FnOnce() -> Vec3) -> Vec3 {
    if !p.enabled {
        return albedo;
    }
    let f = p.faces;
    let u = unresolved_share(f.opacity, fill, rel);
    let local = gradient();
    let g = p.normal_from_local * local;
    let g2 = g.length_squared();
    if !(g2 * (scale * scale) > MIN_GRADIENT2) {
        return albedo * ((1.0 - u) + u * f.diffuse) + Vec3::splat(u * SPECULAR * f.specular);
    }
    let b = local.length() * depth;
    let s = surface_weight(b / f.incidence, rel) * surface_gate(b, sigma_w, rel);
    let u = u * (1.0 - s);
    let nrm = -g / g2.sqrt();
    let diffuse = nrm.dot(p.light).max(0.0);
    let half = (p.light + p.view).normalize_or_zero();
    let spec = if diffuse > 0.0 { nrm.dot(half).max(0.0).powf(SHININESS) } else { 0.0 };
    albedo * ((1.0 - s - u) + s * (AMBIENT + DIFFUSE * diffuse) + u * f.diffuse) + Vec3::splat(s * SPECULAR * spec + u * SPECULAR * f.specular)
}

/// `1 − e^{−x}`, by its series below 10^-3 (where the subtraction would cancel).
pub fn one_minus_exp(x: f32) -> f32 {
    if x < 1e-3 { x - 0.5 * x * x } else { 1.0 - (-x).exp() }
}

/// The surface weight `s = (1 − e^{−b·rel}) / (1 − e^{−G·b})` of a ramp of optical depth `b`
/// whose finest zone is `rel` of it and whose [`surface_gate`] passes `G = gated_share(rel)`
/// of it; 1 for a scalar sample (`rel < 0`), `rel/G` where `b` underflows (the thin limit).
pub fn surface_weight(b: f32, rel: f32) -> f32 {
    if rel < 0.0 {
        return 1.0;
    }
    let g = gated_share(rel);
    if !(b > 0.0) {
        return (rel / g).min(1.0);
    }
    (one_minus_exp(b * rel) / one_minus_exp(b * g)).min(1.0)
}

/// `G`, the share of a coarse ramp's optical depth `b` (the ramp and the plateau its
/// gradient reaches, [`surface_gate`]) that the gate passes, weighted by the gate:
/// `∫ min(1, ρ/ρ_ℓ)·σ / ∫ σ` over the lattice's profile, `¾(½ + rel)` up to `rel = ½` and
/// `(1 + rel)/2` above; 1 on the finest level. It keeps a crossing ray's lit light the
/// finest data's, `1 − e^{−b·rel}`, where the gate takes the plateau's light away.
pub fn gated_share(rel: f32) -> f32 {
    if rel >= 1.0 {
        1.0
    } else if rel <= 0.5 {
        0.75 * (0.5 + rel.max(0.0))
    } else {
        0.5 * (1.0 + rel)
    }
}

/// The surface gate `min(1, ρ/ρ_ℓ)` of a sample on a coarse level (`0 ≤ rel < 1`; 1
/// elsewhere, and where `sigma_w` is not positive): `ρ = b/(σ·w)` is the density's change over
/// one voxel relative to the density, and `ρ_ℓ = (1 − rel)/min(1, ½ + rel)` its value one
/// finest voxel `ℓ` past the step, where the finest data's gradient ends (module docs).
pub fn surface_gate(b: f32, sigma_w: f32, rel: f32) -> f32 {
    if !(0.0..1.0).contains(&rel) || !(sigma_w > 0.0) {
        return 1.0;
    }
    let rho_l = (1.0 - rel) / (0.5 + rel).min(1.0);
    (b / (sigma_w * rho_l)).min(1.0)
}

/// `σ·w`, the optical depth over one voxel `w = ℓ/rel` of a sample of density `sigma` at
/// `rel` in a volume whose finest voxel is `ℓ = finest_inv/m`: [`shade`]'s `sigma_w`; 0 where
/// `rel` is not positive.
pub fn voxel_depth(sigma: f32, finest_inv: f32, m: u32, rel: f32) -> f32 {
    if rel > 0.0 { sigma * finest_inv / (m as f32 * rel) } else { 0.0 }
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

#[cfg(test)]
mod tests {
    use super::*;

    fn params(view: Vec3, faces: Faces) -> ShadeParams {
        ShadeParams { enabled: true, light: Vec3::new(0.4, 0.8, 0.5).normalize(), view, normal_from_local: Mat3::IDENTITY, faces }
    }

    /// The faces' terms against an f64 evaluation of their definition: the three axis faces
    /// that face the eye, weighted by `|n·v|`.
    fn faces_f64(light: Vec3, view: Vec3, lit_depth: f64) -> (f64, f64, f64, f64) {
        let (l, v) = (light.as_dvec3(), view.as_dvec3());
        let h = (l + v).normalize();
        let (mut area, mut inc, mut dif, mut spec) = (0.0, 0.0, 0.0, 0.0);
        for i in 0..3 {
            let mut n = bevy::math::DVec3::ZERO;
            n[i] = v[i].signum();
            let w = v[i].abs();
            let d = n.dot(l).max(0.0);
            area += w;
            inc += w * w;
            dif += w * (AMBIENT as f64 + DIFFUSE as f64 * d);
            spec += w * if d > 0.0 { n.dot(h).max(0.0).powf(SHININESS as f64) } else { 0.0 };
        }
        (dif / area, spec / area, 1.0 - (-lit_depth * area / inc).exp(), inc / area)
    }

    #[test]
    fn faces_are_the_axis_faces_that_face_the_eye() {
        let light = Vec3::new(0.4, 0.8, 0.5).normalize();
        for view in [Vec3::Z, -Vec3::X, Vec3::new(1.0, 1.0, 1.0).normalize(), Vec3::new(-0.3, 0.9, -0.2).normalize()] {
            let f = Faces::new(light, view, Mat3::IDENTITY, 0.82);
            let (d, s, o, c) = faces_f64(light, view, 0.82);
            assert!(
                (f.diffuse as f64 - d).abs() < 1e-6
                    && (f.specular as f64 - s).abs() < 1e-5
                    && (f.opacity as f64 - o).abs() < 1e-6
                    && (f.incidence as f64 - c).abs() < 1e-6,
                "{view}: {f:?} vs ({d}, {s}, {o}, {c})"
            );
        }
        // Head-on, one face at incidence 1: one finest voxel's opacity.
        let f = Faces::new(light, Vec3::Z, Mat3::IDENTITY, 0.82);
        assert!((f.opacity - (1.0 - (-0.82f32).exp())).abs() < 1e-6);
        assert_eq!(f.incidence, 1.0);
        assert_eq!(Faces::new(light, Vec3::Z, Mat3::IDENTITY, 0.0), Faces::NONE);
    }

    #[test]
    fn unresolved_share_vanishes_in_a_solid_and_on_the_finest_level() {
        let o = 0.6;
        assert_eq!(unresolved_share(o, 1.0, 0.5), 0.0, "solid interior");
        assert_eq!(unresolved_share(o, 0.5, 0.5), o, "half fill");
        assert_eq!(unresolved_share(o, 0.2, 0.5), o, "solid the smaller part");
        assert!((unresolved_share(o, 0.8, 0.5) - 0.25 * o).abs() < 1e-6, "(1 − φ)/φ");
        assert_eq!(unresolved_share(o, 0.5, 1.0), 0.0, "finest level");
        assert_eq!(unresolved_share(o, 0.5, -1.0), 0.0, "scalar sample");
        assert_eq!(unresolved_share(0.0, 0.5, 0.5), 0.0, "not a binary volume");
        assert_eq!(unresolved_share(o, 1.001, 0.5), 0.0, "fill rounded over 1");
    }

    /// Without faces (every volume but a binary one) the model is the surface weight's alone,
    /// to the bit; with them, a homogeneous sample takes `u` of the faces' light, and a lit
    /// ramp, crossed at the faces' mean incidence, only `u·(1 − s)`.
    #[test]
    fn faces_light_only_what_the_surface_weight_leaves() {
        let albedo = Vec3::new(0.85, 0.8, 0.7);
        let view = Vec3::new(0.3, 0.4, 0.866).normalize();
        let g = Vec3::new(0.0, -3.0, -1.0);
        let plain = params(view, Faces::NONE);
        let (b, rel) = (g.length() * 0.5, 0.25);
        let s = surface_weight(b, rel);
        let nrm = -g.normalize();
        let d = nrm.dot(plain.light).max(0.0);
        let spec = nrm.dot((plain.light + view).normalize()).max(0.0).powf(SHININESS);
        let old = albedo * ((1.0 - s) + s * (AMBIENT + DIFFUSE * d)) + Vec3::splat(s * SPECULAR * spec);
        assert_eq!(shade(&plain, albedo, 1.0, 0.5, rel, 0.0, 0.5, || g), old);
        assert_eq!(shade(&plain, albedo, 1.0, 0.5, rel, 0.0, 0.5, || Vec3::ZERO), albedo);

        let faces = Faces::new(plain.light, view, Mat3::IDENTITY, 0.82);
        let lit = params(view, faces);
        let u = unresolved_share(faces.opacity, 0.5, rel);
        let flat = albedo * ((1.0 - u) + u * faces.diffuse) + Vec3::splat(u * SPECULAR * faces.specular);
        assert!((shade(&lit, albedo, 1.0, 0.5, rel, 0.0, 0.5, || Vec3::ZERO) - flat).abs().max_element() < 1e-6);
        // The lattice's ramp is crossed at the faces' mean incidence.
        let s = surface_weight(b / faces.incidence, rel);
        let u = u * (1.0 - s);
        let ramp =
            albedo * ((1.0 - s - u) + s * (AMBIENT + DIFFUSE * d) + u * faces.diffuse) + Vec3::splat(s * SPECULAR * spec + u * SPECULAR * faces.specular);
        assert!((shade(&lit, albedo, 1.0, 0.5, rel, 0.0, 0.5, || g) - ramp).abs().max_element() < 1e-6);
        // The finest level is lit as the oracles light it.
        assert_eq!(shade(&lit, albedo, 1.0, 0.5, 1.0, 0.0, 0.5, || g), shade(&plain, albedo, 1.0, 0.5, 1.0, 0.0, 0.5, || g));
    }

    /// The gate's `ρ_ℓ` against its derivation, on the lattice itself: a step of the finest
    /// data held by a level of voxel `w` as the bricks hold it (voxel values 0 and σ_m, linear
    /// between centres: a ramp one voxel wide), its gradient the shading's central difference
    /// of ½ voxel. The finest data's gradient (its ramp ℓ wide and the difference's ½ℓ) ends
    /// ℓ past the step, which lies half-way up the ramp. So the gate must be 1 on the whole
    /// ramp's empty side and up to ℓ past the step, and fall below 1 beyond it, to 0 where
    /// the difference leaves the ramp. At `rel = 1` (the finest level) it is 1 everywhere.
    #[test]
    fn surface_gate_ends_where_the_finest_gradient_ends() {
        let (sigma_m, w) = (600.0f64, 1.0f64);
        // Voxel centres at 0 (empty) and w (solid); empty below, solid above.
        let field = |x: f64| sigma_m * (x / w).clamp(0.0, 1.0);
        let grad = |x: f64| (field(x + 0.5 * w) - field(x - 0.5 * w)) / w;
        for rel in [0.05f32, 1.0 / 9.0, 0.2, 1.0 / 3.0, 0.5, 0.7, 0.9] {
            let edge = 0.5 * w + rel as f64 * w; // ℓ past the step
            for i in 1..300 {
                let x = 1.5 * w * i as f64 / 300.0;
                let (sigma, b) = (field(x), grad(x) * w * w);
                let g = surface_gate(b as f32, (sigma * w) as f32, rel);
                if x <= edge - 1e-9 {
                    assert!(g >= 1.0 - 1e-5, "rel {rel}: x {x:.3} before the edge {edge:.3}: gate {g}");
                } else if x >= edge + 1e-3 && x < 1.5 * w {
                    assert!(g < 1.0 && g > 0.0, "rel {rel}: x {x:.3} past the edge {edge:.3}: gate {g}");
                }
            }
        }
        // G, the gated share of the ramp's depth, against the same profile integrated.
        for rel in [0.05f32, 1.0 / 9.0, 0.2, 1.0 / 3.0, 0.5, 0.7, 0.9, 1.0] {
            let k = 30000;
            let (mut gated, mut all) = (0.0f64, 0.0f64);
            for i in 0..k {
                let x = 1.5 * w * (i as f64 + 0.5) / k as f64;
                let (sigma, b) = (field(x), grad(x) * w * w);
                gated += surface_gate(b as f32, (sigma * w) as f32, rel) as f64 * sigma;
                all += sigma;
            }
            let g = gated / all;
            assert!((gated_share(rel) as f64 - g).abs() < 1e-4, "rel {rel}: G {} against the profile's {g}", gated_share(rel));
        }
        // So a crossing ray's lit light is the finest data's in the thin limit: rel·b.
        assert!((surface_weight(1e-6, 1.0 / 3.0) * gated_share(1.0 / 3.0) - 1.0 / 3.0).abs() < 1e-4);
        assert_eq!(surface_weight(5.0, 1.0), 1.0, "finest level");
        assert_eq!(surface_gate(0.01, 600.0, 1.0), 1.0, "finest level");
        assert_eq!(surface_gate(0.01, 600.0, -1.0), 1.0, "scalar sample");
        assert_eq!(surface_gate(0.01, 0.0, 0.5), 1.0, "no density");
        // One voxel's depth through the helper: the sponge's level 2 (N = 3, M = 27, 4
        // levels: ℓ = 1/729, rel 1/3) has w = 1/243.
        assert!((voxel_depth(600.0, 1.0 / 27.0, 27, 1.0 / 3.0) - 600.0 / 243.0).abs() < 1e-4);
        assert_eq!(voxel_depth(600.0, 1.0 / 27.0, 27, -1.0), 0.0);
    }
}
