//! Host side of the GPU hypertexture producer (`shaders/produce_hypertexture.wgsl`): the
//! uniform struct, byte for byte the WGSL `HyperParams`, and the builders of it and of the
//! per-brick job (the lattice producers' shared `BrickJob`, [`GpuBrickJob`]). A builder answers `None` where the shader could not reproduce the CPU twin
//! (the brick path of `Hypertexture::produce`) bit for bit:
//! * the lattice of `r = M·N^L` voxels per axis must be a power of two (`2r = 2^k`,
//!   `k ≤ 63`, so voxel centres and noise fractions are shifts and masks);
//! * every kept octave's `(2r)·f_o` must stay below 2^64 (the shader's integers are 64-bit)
//!   and at most [`MAX_OCTAVES`] octaves may be kept;
//! * a ball union needs 1..=[`MAX_BALLS`] balls (they live in the uniform);
//! * a grid needs `values.len() == res³` (else the CPU answers +∞ everywhere) and
//!   `res ≤ 1024` (the shader's u32 indices); its values go to storage binding 4 as they are
//!   ([`grid_values`]).
//!
//! One dispatch fills many bricks of one hypertexture at one level: one
//! [`GpuHypertextureParams`] (uniform, binding 0) and one [`GpuBrickJob`] per brick
//! (storage array, binding 1); workgroups as [`super::gpu_noise::workgroups`]. The node's
//! classification (empty / constant core / brick) stays the caller's business (the f64
//! tests at the top of `Hypertexture::produce`); the shader fills a brick.

use bytemuck::{Pod, Zeroable};

use super::BrickProducer;
use super::gpu_noise::{GpuBrickJob, LevelLattice, brick_job, level_lattice, split};
use super::hypertexture::{Hypertexture, SdfField};
use super::perlin::MAX_OCTAVES;
use crate::structure::NodeKey;

/// The WGSL source, `produce_common.wgsl` followed by `produce_hypertexture.wgsl` (entries `produce_hypertexture_buffer`, `produce_hypertexture_atlas`).
pub const SHADER: &str = concat!(include_str!("../../shaders/produce_common.wgsl"), "\n", include_str!("../../shaders/produce_hypertexture.wgsl"));

/// Most balls of a union the uniform holds.
pub const MAX_BALLS: usize = 16;
/// `field[0]`: the distance is a union of balls (`balls[..field[1]]`).
pub const FIELD_BALLS: u32 = 0;
/// `field[0]`: the distance is the `SdfGrid` in storage binding 4 (`field[2]` samples per axis).
pub const FIELD_GRID: u32 = 1;
/// Largest grid resolution (`(k·res + j)·res + i` in u32).
pub const MAX_GRID_RES: u32 = 1024;

/// Per dispatch: one hypertexture at one level. WGSL `HyperParams` (uniform, binding 0),
/// 720 bytes:
///
/// | offset | WGSL                                        | Rust              | meaning |
/// |-------:|---------------------------------------------|-------------------|---------|
/// |      0 | `surface_sigma: vec4<f32>`                  | `[f32; 4]`        | surface colour rgb, sigma |
/// |     16 | `core_inv_shell: vec4<f32>`                 | `[f32; 4]`        | core colour rgb, `(1/shell) as f32` |
/// |     32 | `dims: vec4<u32>`                           | `[u32; 4]`        | m, side = m + 2·APRON, k (2r = 2^k), kept octaves |
/// |     48 | `last: vec4<u32>`                           | `[u32; 4]`        | r − 1 low word, high word, jobs, 0 |
/// |     64 | `field: vec4<u32>`                          | `[u32; 4]`        | [`FIELD_BALLS`] or [`FIELD_GRID`], balls, grid res, 0 |
/// |     80 | `octave: array<vec4<u32>, 24>` (stride 16)  | `[[u32; 4]; 24]`  | per kept octave: `(w_o·amp_o).to_bits()`, `seed + o`, `f_o` low, `f_o` high |
/// |    464 | `balls: array<vec4<f32>, 16>` (stride 16)   | `[[f32; 4]; 16]`  | per ball: `centre[a] as f32`, `radius as f32` |
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Pod, Zeroable)]
pub struct GpuHypertextureParams {
    pub surface_sigma: [f32; 4],
    pub core_inv_shell: [f32; 4],
    pub dims: [u32; 4],
    pub last: [u32; 4],
    pub field: [u32; 4],
    pub octave: [[u32; 4]; MAX_OCTAVES as usize],
    pub balls: [[f32; 4]; MAX_BALLS],
}

/// The dispatch constants of `ht` at `level` for `jobs` bricks, or `None` where the GPU
/// cannot reproduce the CPU twin exactly (see the module doc).
pub fn level_params(ht: &Hypertexture, level: u32, jobs: u32) -> Option<GpuHypertextureParams> {
    let info = ht.info();
    let r = info.voxels_per_axis(level);
    let mat = &ht.material;
    let LevelLattice { k, octave, kept } = level_lattice(&mat.fbm(), r)?;
    let mut balls = [[0f32; 4]; MAX_BALLS];
    let field = match &ht.field {
        SdfField::Balls(list) => {
            if list.is_empty() || list.len() > MAX_BALLS {
                return None;
            }
            for (slot, b) in balls.iter_mut().zip(list) {
                // `distance_f32`: `b.centre.map(|x| x as f32)`, `b.radius as f32`.
                let c = b.centre.map(|x| x as f32);
                *slot = [c[0], c[1], c[2], b.radius as f32];
            }
            [FIELD_BALLS, list.len() as u32, 0, 0]
        }
        SdfField::Grid(g) => {
            let n = g.res as usize;
            if g.res == 0 || g.res > MAX_GRID_RES || g.values.len() != n * n * n {
                return None;
            }
            [FIELD_GRID, 0, g.res, 0]
        }
    };
    // `Hypertexture::alpha`: `(1.0 / shell) as f32`.
    let inv_shell = (1.0 / mat.shell) as f32;
    if !inv_shell.is_finite() {
        return None;
    }
    let (s, c) = (mat.surface_colour, mat.core_colour);
    let [last_lo, last_hi] = split(r - 1);
    Some(GpuHypertextureParams {
        surface_sigma: [s[0], s[1], s[2], mat.sigma],
        core_inv_shell: [c[0], c[1], c[2], inv_shell],
        dims: [ht.m, info.brick_side(), k, kept as u32],
        last: [last_lo, last_hi, jobs, 0],
        field,
        octave,
        balls,
    })
}

/// The job of node `key` (a node of `ht`'s tree, `coord < N^level`) whose brick goes to
/// atlas texel `slot` (ignored by `produce_hypertexture_buffer`).
pub fn job(ht: &Hypertexture, key: NodeKey, slot: [u32; 3]) -> GpuBrickJob {
    brick_job(ht.m, key, slot)
}

/// What storage binding 4 holds: the grid's values (res³ f32, x fastest), or one 0 for a
/// ball union (the binding must exist; the shader does not read it).
pub fn grid_values(ht: &Hypertexture) -> &[f32] {
    match &ht.field {
        SdfField::Grid(g) => &g.values,
        SdfField::Balls(_) => &[0.0],
    }
}

/// Uniform and job for one brick of `key`, or `None` where the GPU cannot reproduce the CPU
/// twin exactly.
pub fn build(ht: &Hypertexture, key: NodeKey, slot: [u32; 3]) -> Option<(GpuHypertextureParams, GpuBrickJob)> {
    Some((level_params(ht, key.level, 1)?, job(ht, key, slot)))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::production::hypertexture::{Ball, HypertextureMaterial};
    use crate::production::mesh_sdf::SdfGrid;
    use std::mem::{offset_of, size_of};
    use std::sync::Arc;

    #[test]
    fn layouts_match_wgsl() {
        assert_eq!(size_of::<GpuHypertextureParams>(), 720);
        assert_eq!(offset_of!(GpuHypertextureParams, surface_sigma), 0);
        assert_eq!(offset_of!(GpuHypertextureParams, core_inv_shell), 16);
        assert_eq!(offset_of!(GpuHypertextureParams, dims), 32);
        assert_eq!(offset_of!(GpuHypertextureParams, last), 48);
        assert_eq!(offset_of!(GpuHypertextureParams, field), 64);
        assert_eq!(offset_of!(GpuHypertextureParams, octave), 80);
        assert_eq!(offset_of!(GpuHypertextureParams, balls), 464);
    }

    fn balls(n: usize) -> Hypertexture {
        let b = Ball { centre: [0.5, 0.5, 0.5], radius: 0.3 };
        Hypertexture { field: SdfField::Balls(vec![b; n]), material: HypertextureMaterial::default(), n: 2, m: 16, max_level: 10 }
    }

    #[test]
    fn refuses_what_it_cannot_reproduce() {
        let ht = balls(3);
        assert!(level_params(&ht, 5, 1).is_some());
        assert_eq!(level_params(&ht, 5, 1).unwrap().field, [FIELD_BALLS, 3, 0, 0]);
        // r = 12·2^L is not a power of two; N = 3 neither.
        assert!(level_params(&Hypertexture { m: 12, ..balls(3) }, 3, 1).is_none());
        assert!(level_params(&Hypertexture { n: 3, ..balls(3) }, 2, 1).is_none());
        // Balls: 1..=16.
        assert!(level_params(&balls(16), 5, 1).is_some());
        assert!(level_params(&balls(17), 5, 1).is_none());
        assert!(level_params(&balls(0), 5, 1).is_none());
        // 2r·f ≥ 2^64: M = 16, 8 octaves from f = 8: level 50 → 2r = 2^55, f_7 = 2^10.
        let deep = Hypertexture { max_level: 60, ..balls(1) };
        assert!(level_params(&deep, 45, 1).is_some());
        assert!(level_params(&deep, 50, 1).is_none());
        // More than 24 kept octaves (octaves > 24 is refused by the material's validate too).
        let mut many = balls(1);
        many.material.octaves = 25;
        many.material.base_frequency = 1;
        assert!(level_params(&many, 30, 1).is_none());
        many.material.octaves = 24;
        assert!(level_params(&many, 30, 1).is_some());
        // A grid whose values are not res³ (the CPU answers +∞).
        let grid = |res: u32, len: usize| Hypertexture { field: SdfField::Grid(Arc::new(SdfGrid { res, values: vec![0.0; len], lipschitz: 1.0 })), ..balls(1) };
        assert!(level_params(&grid(8, 512), 4, 1).is_some());
        assert_eq!(level_params(&grid(8, 512), 4, 1).unwrap().field, [FIELD_GRID, 0, 8, 0]);
        assert!(level_params(&grid(8, 511), 4, 1).is_none());
        assert!(level_params(&grid(0, 0), 4, 1).is_none());
    }

    #[test]
    fn keeps_the_cpus_octaves() {
        // Default material: 8 octaves from f = 8. M = 16, level 2: r = 64: w_o = 64/(16·2^o) − 1
        // → f = 8, 16 kept (w = 3 → 1, 1), f = 32 gone.
        let p = level_params(&balls(1), 2, 1).unwrap();
        assert_eq!(p.dims, [16, 18, 7, 2]);
        assert_eq!(p.octave[1][2], 16);
        let fbm = balls(1).material.fbm();
        assert_eq!(f32::from_bits(p.octave[1][0]), 1.0 * fbm.octave_amplitude(1));
        assert_eq!(p.core_inv_shell[3], 25.0);
    }
}
