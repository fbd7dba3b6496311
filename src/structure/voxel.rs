//! What one voxel holds.
//!
//! A voxel is four `f32` channels, read in one of two ways, fixed per volume by [`VoxelKind`]:
//!
//! * [`VoxelKind::Material`] (procedural materials): `(σ·r, σ·g, σ·b, σ)` — extinction σ per
//!   unit length of the volume's local cube, and the colour *weighted by extinction*. Storing
//!   `σ·colour` instead of `colour` makes every filter we apply linear in the quantities the
//!   emission–absorption integral uses: trilinear sampling, mip averaging of 2^3/3^3 children
//!   and the apron all give the colour of the extinction-weighted mixture, so a red voxel
//!   next to an empty one stays red instead of fading to the empty voxel's (meaningless)
//!   black. The colour of a sample is `rgb / σ` where σ > 0.
//! * [`VoxelKind::Scalar`] (scans): channel 0 holds a scalar `s ∈ [0,1]` (normalised
//!   intensity); channels 1–3 are zero. A transfer function maps `s` to colour and σ at
//!   render time, with pre-integration over each segment (paper §5.2).
//!
//! One representation for both keeps a single brick-pool format (`Rgba16Float` on the GPU,
//! which is filterable everywhere) and a single sampling path.
//!
//! Constant nodes carry an RGBA8 value ([`encode_constant`]): for materials the colour in
//! RGB and `σ / sigma_scale` in A; for scalars `s` in R. Producers report constants that are
//! exactly representable where they can (empty space is exactly 0).

/// Four channels; meaning given by the volume's [`VoxelKind`].
pub type Voxel = [f32; 4];

/// How a volume's voxels are read.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum VoxelKind {
    /// `(σ·rgb, σ)`: extinction-weighted colour and extinction.
    Material,
    /// A scalar in channel 0, mapped through a transfer function.
    Scalar,
}

fn unorm8(x: f32) -> u32 {
    (x.clamp(0.0, 1.0) * 255.0).round() as u32
}

/// Packs a voxel into the node's RGBA8 constant (R in the low byte).
pub fn encode_constant(v: Voxel, kind: VoxelKind, sigma_scale: f32) -> u32 {
    match kind {
        VoxelKind::Material => {
            let sigma = v[3];
            let (r, g, b) = if sigma > 0.0 { (v[0] / sigma, v[1] / sigma, v[2] / sigma) } else { (0.0, 0.0, 0.0) };
            let a = if sigma_scale > 0.0 { sigma / sigma_scale } else { 0.0 };
            unorm8(r) | unorm8(g) << 8 | unorm8(b) << 16 | unorm8(a) << 24
        }
        VoxelKind::Scalar => unorm8(v[0]),
    }
}

/// Unpacks an RGBA8 constant into a voxel of the same meaning as the bricks.
pub fn decode_constant(rgba8: u32, kind: VoxelKind, sigma_scale: f32) -> Voxel {
    let c = |i: u32| ((rgba8 >> (8 * i)) & 0xff) as f32 / 255.0;
    match kind {
        VoxelKind::Material => {
            let sigma = c(3) * sigma_scale;
            [c(0) * sigma, c(1) * sigma, c(2) * sigma, sigma]
        }
        VoxelKind::Scalar => [c(0), 0.0, 0.0, 0.0],
    }
}

/// The material voxel of colour `rgb` and extinction `sigma`.
pub fn material(rgb: [f32; 3], sigma: f32) -> Voxel {
    [rgb[0] * sigma, rgb[1] * sigma, rgb[2] * sigma, sigma]
}
