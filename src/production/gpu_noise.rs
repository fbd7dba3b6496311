//! Host side of the GPU NoiseCloud producer (`shaders/produce_noise.wgsl`; paper §7: procedural
//! bricks are created on the GPU): the uniform and
//! per-brick job structs, byte for byte the WGSL `NoiseParams` / `BrickJob` (shared with the hypertexture), and their
//! builders. A builder answers `None` where the shader could not reproduce the CPU twin
//! (`NoiseCloud::voxel`) bit for bit: the lattice of `r = M·N^L` voxels per axis must be a
//! power of two (`2r = 2^k`, `k ≤ 63`, so the fraction is a shift and a mask), every kept
//! octave's `(2r)·f_o` must stay below 2^64 (the shader's integers are 64-bit), and at most
//! [`MAX_OCTAVES`] octaves may be kept.
//!
//! One dispatch fills many bricks of one cloud at one level: one [`GpuNoiseParams`]
//! (uniform, binding 0) and one [`GpuBrickJob`] per brick (storage array, binding 1).

use bytemuck::{Pod, Zeroable};

use super::BrickProducer;
use super::noise::NoiseCloud;
use super::perlin::{Fbm, MAX_OCTAVES};
use crate::structure::{APRON, NodeKey};

/// The WGSL source, `produce_common.wgsl` followed by `produce_noise.wgsl` (entries `produce_noise_buffer`, `produce_noise_atlas`).
pub const SHADER: &str = concat!(include_str!("../../shaders/produce_common.wgsl"), "\n", include_str!("../../shaders/produce_noise.wgsl"));

/// Threads per workgroup axis (`@workgroup_size(4, 4, 4)`).
pub const WORKGROUP: u32 = 4;

/// Per dispatch: one cloud at one level. WGSL `NoiseParams` (uniform, binding 0), 448 bytes:
///
/// | offset | WGSL                                   | Rust              | meaning |
/// |-------:|----------------------------------------|-------------------|---------|
/// |      0 | `colour_sigma: vec4<f32>`              | `[f32; 4]`        | colour rgb, sigma |
/// |     16 | `centre_inv_rsq: vec4<f32>`            | `[f32; 4]`        | `centre[a] as f32`, `(1/radius) as f32` |
/// |     32 | `dims: vec4<u32>`                      | `[u32; 4]`        | m, side = m + 2·APRON, k (2r = 2^k), kept octaves |
/// |     48 | `last: vec4<u32>`                      | `[u32; 4]`        | r − 1 low word, high word, jobs, 0 |
/// |     64 | `octave: array<vec4<u32>, 24>` (stride 16) | `[[u32; 4]; 24]` | per kept octave: `(w_o·amp_o).to_bits()`, `seed + o`, `f_o` low, `f_o` high |
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Pod, Zeroable)]
pub struct GpuNoiseParams {
    pub colour_sigma: [f32; 4],
    pub centre_inv_rsq: [f32; 4],
    pub dims: [u32; 4],
    pub last: [u32; 4],
    pub octave: [[u32; 4]; MAX_OCTAVES as usize],
}

/// Per brick of the lattice producers (noise and hypertexture). WGSL `BrickJob` of
/// `produce_common.wgsl` (element of `array<BrickJob>`, storage binding 1), 48 bytes:
///
/// | offset | WGSL                 | Rust       | meaning |
/// |-------:|----------------------|------------|---------|
/// |      0 | `base_lo: vec3<u32>` | `[u32; 3]` | `key.coord[a]·M` low words (global index of the first interior voxel) |
/// |     12 | `fence: u32`         | `u32`      | always 0: the FMA fence the shader xors products with |
/// |     16 | `base_hi: vec3<u32>` | `[u32; 3]` | `key.coord[a]·M` high words |
/// |     28 | `pad_a: u32`         | `u32`      | 0 |
/// |     32 | `slot: vec3<u32>`    | `[u32; 3]` | atlas texel of the brick's first stored voxel (apron included) |
/// |     44 | `pad_b: u32`         | `u32`      | 0 |
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Eq, Pod, Zeroable)]
pub struct GpuBrickJob {
    pub base_lo: [u32; 3],
    pub fence: u32,
    pub base_hi: [u32; 3],
    pub pad_a: u32,
    pub slot: [u32; 3],
    pub pad_b: u32,
}

pub fn split(v: u64) -> [u32; 2] {
    [v as u32, (v >> 32) as u32]
}

/// What every producer kernel with noise needs of a lattice of `r` voxels per axis.
pub struct LevelLattice {
    /// `2r = 2^k`.
    pub k: u32,
    /// Kept octaves in order: bits of `w_o·amplitude_o`, `seed + o`, frequency low and high word.
    pub octave: [[u32; 4]; MAX_OCTAVES as usize],
    pub kept: usize,
}

/// The lattice and the kept octaves of `fbm` on `r` voxels per axis, or `None` where the GPU
/// cannot reproduce the CPU: `r` not a power of two (or above 2^62), a kept octave with
/// `(2r)·f_o ≥ 2^64` (or a frequency that overflows u64), more than [`MAX_OCTAVES`] kept.
pub fn level_lattice(fbm: &Fbm, r: u64) -> Option<LevelLattice> {
    if !r.is_power_of_two() || r > 1 << 62 {
        return None;
    }
    let mut octave = [[0u32; 4]; MAX_OCTAVES as usize];
    let mut kept = 0usize;
    for o in 0..fbm.octaves {
        // Exactly the CPU's `Fbm::at_voxel`: skip w = 0, weight·amplitude as one f32 product.
        let w = fbm.octave_weight(o, r);
        if w > 0.0 {
            let freq = fbm.base_frequency.checked_shl(o).filter(|f| f >> o == fbm.base_frequency)?;
            if kept == MAX_OCTAVES as usize || (2 * r as u128) * freq as u128 >= 1 << 64 {
                return None;
            }
            let wa = w * fbm.octave_amplitude(o);
            let [lo, hi] = split(freq);
            octave[kept] = [wa.to_bits(), fbm.seed.wrapping_add(o), lo, hi];
            kept += 1;
        }
    }
    Some(LevelLattice { k: r.trailing_zeros() + 1, octave, kept })
}

/// The dispatch constants of `cloud` at `level` for `jobs` bricks, or `None` where the GPU
/// cannot reproduce the CPU twin exactly (see the module doc).
pub fn level_params(cloud: &NoiseCloud, level: u32, jobs: u32) -> Option<GpuNoiseParams> {
    let info = cloud.info();
    let r = info.voxels_per_axis(level);
    let LevelLattice { k, octave, kept } = level_lattice(&cloud.fbm(), r)?;
    let c = cloud.centre.map(|x| x as f32);
    let inv_r = (1.0 / cloud.radius) as f32;
    let [last_lo, last_hi] = split(r - 1);
    Some(GpuNoiseParams {
        colour_sigma: [cloud.colour[0], cloud.colour[1], cloud.colour[2], cloud.sigma],
        centre_inv_rsq: [c[0], c[1], c[2], inv_r],
        dims: [cloud.m, info.brick_side(), k, kept as u32],
        last: [last_lo, last_hi, jobs, 0],
        octave,
    })
}

/// The job of node `key` (a node of `cloud`'s tree, `coord < N^level`) whose brick goes to
/// atlas texel `slot` (ignored by `produce_noise_buffer`).
pub fn job(cloud: &NoiseCloud, key: NodeKey, slot: [u32; 3]) -> GpuBrickJob {
    brick_job(cloud.m, key, slot)
}

/// The job of node `key` of a tree of `m`-voxel bricks whose brick goes to atlas texel `slot`.
pub fn brick_job(m: u32, key: NodeKey, slot: [u32; 3]) -> GpuBrickJob {
    let base = key.coord.map(|c| split(c * m as u64));
    GpuBrickJob { base_lo: base.map(|b| b[0]), fence: 0, base_hi: base.map(|b| b[1]), pad_a: 0, slot, pad_b: 0 }
}

/// Uniform and job for one brick of `key`, or `None` where the GPU cannot reproduce the CPU
/// twin exactly (the node's emptiness is the caller's business: `NoiseCloud::produce`).
pub fn build(cloud: &NoiseCloud, key: NodeKey, slot: [u32; 3]) -> Option<(GpuNoiseParams, GpuBrickJob)> {
    Some((level_params(cloud, key.level, 1)?, job(cloud, key, slot)))
}

/// Workgroups for `jobs` bricks of `side` stored voxels per axis: z spans jobs × ⌈side/4⌉,
/// so one dispatch takes at most `max_compute_workgroups_per_dimension / ⌈side/4⌉` jobs
/// (65535: 21845 bricks of M = 8, 13107 of M = 16, 7281 of M = 32).
pub fn workgroups(side: u32, jobs: u32) -> [u32; 3] {
    let b = side.div_ceil(WORKGROUP);
    [b, b, jobs * b]
}

/// Stored voxels per brick axis, `M + 2·APRON`.
pub fn brick_side(m: u32) -> u32 {
    m + 2 * APRON
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::mem::{offset_of, size_of};

    #[test]
    fn layouts_match_wgsl() {
        assert_eq!(size_of::<GpuNoiseParams>(), 448);
        assert_eq!(offset_of!(GpuNoiseParams, colour_sigma), 0);
        assert_eq!(offset_of!(GpuNoiseParams, centre_inv_rsq), 16);
        assert_eq!(offset_of!(GpuNoiseParams, dims), 32);
        assert_eq!(offset_of!(GpuNoiseParams, last), 48);
        assert_eq!(offset_of!(GpuNoiseParams, octave), 64);
        assert_eq!(size_of::<[u32; 4]>(), 16, "array<vec4<u32>> stride");
        assert_eq!(size_of::<GpuBrickJob>(), 48);
        assert_eq!(offset_of!(GpuBrickJob, base_lo), 0);
        assert_eq!(offset_of!(GpuBrickJob, fence), 12);
        assert_eq!(offset_of!(GpuBrickJob, base_hi), 16);
        assert_eq!(offset_of!(GpuBrickJob, pad_a), 28);
        assert_eq!(offset_of!(GpuBrickJob, slot), 32);
        assert_eq!(offset_of!(GpuBrickJob, pad_b), 44);
    }

    #[test]
    fn refuses_what_it_cannot_reproduce() {
        let cloud = NoiseCloud::default();
        assert!(level_params(&cloud, 5, 1).is_some());
        // r = 12·2^L is not a power of two.
        assert!(level_params(&NoiseCloud { m: 12, ..cloud.clone() }, 3, 1).is_none());
        // N = 3.
        assert!(level_params(&NoiseCloud { n: 3, ..cloud.clone() }, 2, 1).is_none());
        // 2r·f ≥ 2^64: M = 8, level 58 → 2r = 2^62, f_0 = 4.
        assert!(level_params(&cloud, 58, 1).is_none());
        assert!(level_params(&NoiseCloud { base_frequency: 3, octaves: 1, ..cloud.clone() }, 58, 1).is_some());
        assert!(level_params(&NoiseCloud { base_frequency: 3, octaves: 2, ..cloud.clone() }, 58, 1).is_none());
        // r = 2^63: 2r overflows.
        assert!(level_params(&NoiseCloud { base_frequency: 1, octaves: 1, ..cloud.clone() }, 60, 1).is_none());
        // More than 24 kept octaves.
        assert!(level_params(&NoiseCloud { base_frequency: 1, octaves: 25, ..cloud.clone() }, 30, 1).is_none());
        assert!(level_params(&NoiseCloud { base_frequency: 1, octaves: 24, ..cloud.clone() }, 30, 1).is_some());
    }

    #[test]
    fn keeps_the_cpus_octaves() {
        let cloud = NoiseCloud { octaves: 10, ..NoiseCloud::default() };
        // Level 0, M = 8: r = 8, w_o = clamp(8/(2·4·2^o) − 1) = 0 for every o: none kept.
        assert_eq!(level_params(&cloud, 0, 1).unwrap().dims[3], 0);
        // Level 3: r = 64: f = 4, 8, 16 kept (w = 7, 3, 1 → 1, 1, 1), 32 gone.
        let p = level_params(&cloud, 3, 1).unwrap();
        assert_eq!(p.dims, [8, 10, 7, 3]);
        assert_eq!(p.octave[2][2], 16);
        assert_eq!(f32::from_bits(p.octave[1][0]), 1.0 * cloud.fbm().octave_amplitude(1));
    }
}
