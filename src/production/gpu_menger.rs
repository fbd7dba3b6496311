//! Host side of the GPU Menger-sponge producer (`shaders/produce_menger.wgsl`): the sponge's
//! brick of one level (`Menger::brick`, the level's pattern with each node's apron mask,
//! `Menger::apron_mask`) written to a batch of slots. Occupancy is integer-only (the base-3 digits of
//! the clamped voxel index) and the solid voxel is the CPU's own `Menger::solid(level)`,
//! computed here on the host, so the GPU bricks equal the CPU's bit for bit by construction.
//! Which nodes are non-empty (`in_sponge(key.coord, key.level)`) stays the caller's business.
//!
//! One dispatch: one [`GpuMengerParams`] (uniform, binding 0) and one [`GpuMengerJob`] per
//! brick (storage, binding 1); workgroups as [`super::gpu_noise::workgroups`].

use bytemuck::{Pod, Zeroable};

use super::menger::Menger;
use crate::structure::APRON;

/// The WGSL source, `produce_common.wgsl` followed by `produce_menger.wgsl` (entries `produce_menger_buffer`, `produce_menger_atlas`).
pub const SHADER: &str = concat!(include_str!("../../shaders/produce_common.wgsl"), "\n", include_str!("../../shaders/produce_menger.wgsl"));

/// Largest `brick_levels`: `3^levels + 2·APRON` stored voxels per axis must stay far inside
/// u32 (and a 3D texture holds 2048 at most anyway).
pub const MAX_BRICK_LEVELS: u32 = 19;

/// WGSL `MengerParams` (uniform, binding 0), 48 bytes:
///
/// | offset | WGSL                 | Rust       | meaning |
/// |-------:|----------------------|------------|---------|
/// |      0 | `solid: vec4<f32>`   | `[f32; 4]` | `Menger::solid(level)`: a solid voxel of the batch's level |
/// |     16 | `dims: vec4<u32>`    | `[u32; 4]` | m = 3^brick_levels, side = m + 2·APRON, brick_levels, jobs |
/// |     32 | `pattern: vec4<u32>` | `[u32; 4]` | `Menger::pattern_levels(level)`, `Menger::pattern_cell(level)`, 0, 0 |
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Pod, Zeroable)]
pub struct GpuMengerParams {
    pub solid: [f32; 4],
    pub dims: [u32; 4],
    pub pattern: [u32; 4],
}

/// WGSL `MengerJob` (element of `array<MengerJob>`, storage binding 1), 16 bytes:
///
/// | offset | WGSL              | Rust       | meaning |
/// |-------:|-------------------|------------|---------|
/// |      0 | `slot: vec3<u32>` | `[u32; 3]` | atlas texel of the brick's first stored voxel (apron included) |
/// |     12 | `mask: u32`       | `u32`      | `Menger::apron_mask` of the brick's node |
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Eq, Pod, Zeroable)]
pub struct GpuMengerJob {
    pub slot: [u32; 3],
    pub mask: u32,
}

/// The dispatch constants for `jobs` copies of `menger`'s shared brick of level `level`, or
/// `None` when `brick_levels` exceeds [`MAX_BRICK_LEVELS`].
pub fn params(menger: &Menger, level: u32, jobs: u32) -> Option<GpuMengerParams> {
    if menger.brick_levels > MAX_BRICK_LEVELS {
        return None;
    }
    let m = menger.m();
    let pattern = [menger.pattern_levels(level), menger.pattern_cell(level), 0, 0];
    Some(GpuMengerParams { solid: menger.solid(level), dims: [m, m + 2 * APRON, menger.brick_levels, jobs], pattern })
}

/// The job of the brick at atlas texel `slot` of the node whose apron mask is `mask`.
pub fn job(slot: [u32; 3], mask: u32) -> GpuMengerJob {
    GpuMengerJob { slot, mask }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::mem::{offset_of, size_of};

    #[test]
    fn layouts_match_wgsl() {
        assert_eq!(size_of::<GpuMengerParams>(), 48);
        assert_eq!(offset_of!(GpuMengerParams, solid), 0);
        assert_eq!(offset_of!(GpuMengerParams, dims), 16);
        assert_eq!(offset_of!(GpuMengerParams, pattern), 32);
        assert_eq!(size_of::<GpuMengerJob>(), 16);
        assert_eq!(offset_of!(GpuMengerJob, slot), 0);
        assert_eq!(offset_of!(GpuMengerJob, mask), 12);
        let p = params(&Menger::default(), 2, 5).unwrap();
        assert_eq!(p.dims, [27, 29, 3, 5]);
        assert_eq!(p.pattern, [3, 1, 0, 0]);
        assert_eq!(p.solid, Menger::default().solid(2));
        // The finest level of cubes of 3 voxels: two pattern levels of 3-voxel cells.
        assert_eq!(params(&Menger::default(), 6, 1).unwrap().pattern, [2, 3, 0, 0]);
        assert_eq!(params(&Menger { cube_voxels: 9, ..Menger::default() }, 5, 1).unwrap().pattern, [2, 3, 0, 0]);
        assert!(params(&Menger { brick_levels: 20, ..Menger::default() }, 0, 1).is_none());
    }
}
