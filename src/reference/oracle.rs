//! The f64 oracle: ground truth by brute force (testing.md, "Ground truth").
//!
//! No tree, no bricks, no LOD: every ray marches each volume's box with a tiny fixed step
//! (`1 / (oversample · voxels per axis at the finest level)`), samples the producer's
//! field ([`BrickProducer::sample_f64`]) at each step's midpoint in f64, and composites
//! with `α = 1 − e^{−σ·dt}` without early termination. Shading uses the same model as the
//! mirror with a central-difference gradient of the field (half a finest voxel `ℓ`).
//!
//! **The gradient of a step is taken at the data's scale.** Where the analytic field has
//! steps sharper than a voxel ([`crate::structure::VolumeInfo::binary`]: the Menger
//! sponge; the shapes' steps are band-limited to one voxel already) its gradient is that of
//! the field box-filtered over one finest voxel: `(mean over (p, p + ℓ) − mean over
//! (p − ℓ, p)) / ℓ` per axis, by the trapezoid rule on [`GRADIENT_TAPS`] intervals. The shading
//! model lights a sample in proportion to its surface weight, and only where the gradient is
//! non-zero; a plain difference at `±ℓ/2` saw a hard step over one voxel, lighting `σ·ℓ/2`
//! of optical depth, while the finest voxels (trilinear: a one-voxel ramp, seen over two)
//! light `σ·ℓ`. So the truth's lit share depended on the difference's width, not on the
//! geometry: at 64² the Menger sponge's finest voxels scored 0.12–0.25 FLIP against it at
//! the overview, inside and LOD-transition views, 0.08–0.14 filtered
//! (`results/menger-investigation.md` §2). Filtered, a voxel-aligned step's gradient is the
//! lattice's (to the taps' quadrature); a smooth field's is the plain difference's to `O(ℓ²)`.
//!
//! The field is the producer's analytic one ([`OracleField::Analytic`], the *area*
//! reference's truth) or its finest voxels reconstructed trilinearly as the bricks hold them
//! ([`OracleField::FinestLattice`], the *matched* reference, [`super::lattice`]).

use bevy::math::{DVec3, Vec3};

use super::camera::Camera;
use super::image::Image;
use super::instance::VolumeInstance;
use super::lattice::FinestLattice;
use super::raycast::{Accum, RayStats};
use super::render::{RenderError, for_each_pixel, volume_hits};
use super::settings::RenderSettings;
use super::shading::{Faces, ShadeParams, shade};
use crate::structure::VoxelKind;

/// Trapezoid intervals a side of a hard-stepped analytic field's filtered gradient.
pub const GRADIENT_TAPS: u32 = 4;

/// Which field the oracle integrates.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum OracleField {
    /// [`crate::production::BrickProducer::sample_f64`]: the producer's analytic field.
    Analytic,
    /// The finest level's voxels of that field, interpolated trilinearly ([`FinestLattice`]).
    FinestLattice,
}

/// Integrates one volume hit in f64 (the analytic field); returns the steps taken.
pub fn oracle_volume(v: &VolumeInstance, origin: DVec3, dir: DVec3, t0: f64, t1: f64, oversample: f64, shade_p: &ShadeParams, acc: &mut (DVec3, f64)) -> u64 {
    oracle_volume_in(v, None, origin, dir, t0, t1, oversample, shade_p, acc)
}

/// [`oracle_volume`] in the trilinear field of `lattice` where one is given.
#[allow(clippy::too_many_arguments)]
fn oracle_volume_in(
    v: &VolumeInstance,
    lattice: Option<&FinestLattice>,
    origin: DVec3,
    dir: DVec3,
    t0: f64,
    t1: f64,
    oversample: f64,
    shade_p: &ShadeParams,
    acc: &mut (DVec3, f64),
) -> u64 {
    let info = v.producer.info();
    let voxel = 1.0 / info.voxels_per_axis(info.max_level) as f64;
    let dt_max = voxel / oversample;
    let steps = ((t1 - t0) / dt_max).ceil().max(1.0) as u64;
    let dt = (t1 - t0) / steps as f64;
    let field = |p: DVec3| match lattice {
        Some(l) => l.sample(p.to_array()),
        None => v.producer.sample_f64(p.to_array()),
    };
    let channel = if info.kind == VoxelKind::Material { 3 } else { 0 };
    let filtered = lattice.is_none() && info.binary;
    let grad = |p: DVec3| {
        let s = |q: DVec3| field(q)[channel];
        if filtered {
            // (mean over (p, p + ℓ) − mean over (p − ℓ, p)) / ℓ per axis, the means by the
            // trapezoid rule on GRADIENT_TAPS intervals (the taps at p cancel): the central
            // difference of the field box-filtered over one finest voxel. The last taps sit
            // at ±ℓ, so a step is seen exactly where the trilinear lattice's is, within ℓ.
            let k = GRADIENT_TAPS as f64;
            let axis = |e: DVec3| {
                let tap = |i: u32| {
                    let u = i as f64 / k * voxel;
                    let w = if i == GRADIENT_TAPS { 0.5 } else { 1.0 };
                    w * (s(p + e * u) - s(p - e * u))
                };
                (1..=GRADIENT_TAPS).map(tap).sum::<f64>() / (k * voxel)
            };
            DVec3::new(axis(DVec3::X), axis(DVec3::Y), axis(DVec3::Z))
        } else {
            let h = 0.5 * voxel;
            DVec3::new(s(p + DVec3::X * h) - s(p - DVec3::X * h), s(p + DVec3::Y * h) - s(p - DVec3::Y * h), s(p + DVec3::Z * h) - s(p - DVec3::Z * h))
                / (2.0 * h)
        }
    };
    for i in 0..steps {
        let p = origin + dir * (t0 + (i as f64 + 0.5) * dt);
        let f = field(p);
        let (sigma, albedo) = match info.kind {
            VoxelKind::Material => {
                if f[3] <= 0.0 {
                    continue;
                }
                (f[3], DVec3::new(f[0], f[1], f[2]) / f[3])
            }
            VoxelKind::Scalar => match &v.transfer {
                Some(t) => {
                    let (c, s) = t.0.eval(f[0]);
                    (s, DVec3::from(c))
                }
                None => continue,
            },
        };
        if sigma <= 0.0 {
            continue;
        }
        let alpha = 1.0 - (-sigma * dt).exp();
        // The finest field: its voxel is ℓ, so a material sample's surface weight is 1
        // wherever it has a gradient (scalar: 1 by definition).
        let rel = if info.kind == VoxelKind::Material { 1.0 } else { -1.0 };
        let lit = shade(shade_p, albedo.as_vec3(), 1.0, (voxel * voxel) as f32, rel, 0.0, 1.0, || grad(p).as_vec3()).as_dvec3();
        acc.0 += acc.1 * alpha * lit;
        acc.1 *= 1.0 - alpha;
    }
    steps
}

/// Renders the ground truth of a frame: `oversample` steps per finest voxel, the analytic field.
pub fn render_oracle(volumes: &[VolumeInstance], camera: &Camera, settings: &RenderSettings, oversample: f64) -> Result<Image, RenderError> {
    render_oracle_field(volumes, camera, settings, oversample, OracleField::Analytic)
}

/// [`render_oracle`] integrating `field`.
pub fn render_oracle_field(
    volumes: &[VolumeInstance],
    camera: &Camera,
    settings: &RenderSettings,
    oversample: f64,
    field: OracleField,
) -> Result<Image, RenderError> {
    settings.validate()?;
    let lattices: Vec<FinestLattice> = match field {
        OracleField::Analytic => Vec::new(),
        OracleField::FinestLattice => volumes.iter().map(|v| FinestLattice::new(v.producer.as_ref())).collect(),
    };
    let frame = camera.frame()?;
    let light = Vec3::from(settings.light_dir).normalize_or_zero();
    let (image, _, _) = for_each_pixel(&frame, settings, |_, ray| {
        let mut acc = (DVec3::ZERO, 1.0f64);
        let mut stats = RayStats::default();
        for hit in volume_hits(volumes, ray, 1.0) {
            let v = &volumes[hit.volume];
            let sp = ShadeParams { enabled: settings.shading, light, view: -ray.dir, normal_from_local: v.normal_from_local(), faces: Faces::NONE };
            let r = &hit.ray;
            stats.samples +=
                oracle_volume_in(v, lattices.get(hit.volume), r.origin, r.dir.as_dvec3(), r.t_start as f64, r.t_end as f64, oversample, &sp, &mut acc);
        }
        (Accum { colour: acc.0.as_vec3(), transmittance: acc.1 as f32 }, stats)
    });
    Ok(image)
}
