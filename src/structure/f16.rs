//! The brick pool's precision: IEEE binary16, the `Rgba16Float` texels of the GPU atlas.
//! Shared by the GPU packer (`crate::render::pack`), the CPU twin (which reads its bricks
//! through the same rounding, `crate::reference::instance`) and the GPU producers' tests
//! (the kernels round in the shader because some drivers' f16 stores truncate).

use super::VolumeTree;

/// Largest finite f16.
pub const F16_MAX: f32 = 65504.0;

/// IEEE binary16 bits of `x`, round to nearest even (finite inputs within ±65504).
pub fn f32_to_f16_bits(x: f32) -> u16 {
    let b = x.to_bits();
    let sign = ((b >> 16) & 0x8000) as u16;
    let exp = ((b >> 23) & 0xff) as i32;
    let man = b & 0x7f_ffff;
    if exp == 0xff {
        return sign | 0x7c00 | if man != 0 { 0x200 } else { 0 };
    }
    let e = exp - 127 + 15;
    if e >= 0x1f {
        return sign | 0x7c00;
    }
    if e <= 0 {
        if e < -10 {
            return sign;
        }
        let m = man | 0x80_0000;
        let shift = (14 - e) as u32;
        let half = 1u32 << (shift - 1);
        let rest = m & ((1 << shift) - 1);
        let mut v = m >> shift;
        if rest > half || (rest == half && v & 1 == 1) {
            v += 1;
        }
        return sign | v as u16;
    }
    let mut v = ((e as u32) << 10) | (man >> 13);
    let rest = man & 0x1fff;
    if rest > 0x1000 || (rest == 0x1000 && v & 1 == 1) {
        v += 1;
    }
    sign | v as u16
}

/// f32 value of f16 bits.
pub fn f16_bits_to_f32(h: u16) -> f32 {
    let sign = if h & 0x8000 != 0 { -1.0 } else { 1.0 };
    let exp = ((h >> 10) & 0x1f) as i32;
    let man = (h & 0x3ff) as f32;
    match exp {
        0 => sign * man * 2f32.powi(-24),
        0x1f => {
            if man == 0.0 {
                sign * f32::INFINITY
            } else {
                f32::NAN
            }
        }
        _ => sign * (1.0 + man / 1024.0) * 2f32.powi(exp - 15),
    }
}

/// Rounds every brick voxel through f16, so the CPU mirror reads exactly the values the
/// GPU's `Rgba16Float` atlas holds (the contract tests compare the two bit for bit in
/// traversal and within filtering precision in colour).
pub fn quantize_bricks_f16(tree: &mut VolumeTree) {
    for v in tree.bricks.voxels_mut() {
        *v = v.map(|c| f16_bits_to_f32(f32_to_f16_bits(c)));
    }
}
