//! The brick pool: slots of `(M + 2·APRON)^3` voxels (paper §4, Fig. 3).
//!
//! Each slot holds the `M^3` interior voxels of one node plus a one-voxel apron copied from
//! the same-level neighbours (or clamped at the volume's border), so trilinear filtering
//! anywhere inside the node reads only its own slot and is seamless across node faces.
//!
//! ```text
//!  slot voxel (x,y,z), x fastest:  index = x + S·(y + S·z),   S = M + 2·APRON
//!  stored voxel x  ↔  interior voxel x - APRON  ↔  global voxel c·M + x - APRON
//!  node-local u ∈ [0,1]  ↔  texel coordinate APRON + u·M   (voxel centres at +0.5)
//!
//!  GPU atlas (3D texture, Rgba16Float): per volume, slots of S^3 texels laid per_x × per_y
//!  per layer, layers stacked along z (crate::render::pack, GpuBrickPacking::slot_origin)
//! ```
//! The CPU keeps each slot contiguous (the same voxels in the same order as the atlas
//! block), and [`BrickPool::sample`] is the twin of the hardware trilinear fetch.

use super::voxel::Voxel;

/// Voxels of apron on each side of a brick.
pub const APRON: u32 = 1;

/// Texels a fetch keeps inside the centres of the outermost stored voxels. A fetch exactly
/// at such a centre gives the next slot's voxel weight 0 only in exact arithmetic: the GPU's
/// normalised coordinate `texel / atlas_size`, multiplied back by the sampler, is off by up
/// to `texel · 2^-23` (2.4e-4 texels at 2048), which on the wrong side gives the neighbouring
/// slot — whatever brick the LRU put there — a weight of that size, so a picture would depend
/// on slot placement. 1/256 texel is 16× that error and moves a gradient sample by 1/256 of
/// a voxel.
pub const FETCH_MARGIN: f32 = 1.0 / 256.0;

/// The node-local range of a brick fetch: `u` whose texel `APRON + u·M` lies between the
/// centres of the first and the last stored voxel, less [`FETCH_MARGIN`]:
/// `[(½ + margin − APRON)/M, 1 + (APRON − ½ − margin)/M]`
/// (shaders/gv/brick.wgsl `atlas_uvw` clamps to the same bounds).
pub fn apron_bounds(m: u32) -> (f32, f32) {
    let a = (APRON as f32 - 0.5 - FETCH_MARGIN) / m as f32;
    (-a, 1.0 + a)
}

/// Slots of `(M + 2·APRON)^3` voxels.
#[derive(Clone, Debug)]
pub struct BrickPool {
    m: u32,
    voxels: Vec<Voxel>,
    capacity_slots: u32,
}

impl BrickPool {
    pub fn new(m: u32, capacity_slots: u32) -> Self {
        BrickPool { m, voxels: Vec::new(), capacity_slots }
    }

    pub fn m(&self) -> u32 {
        self.m
    }
    /// Stored voxels per axis of a slot, `M + 2·APRON`.
    pub fn side(&self) -> u32 {
        self.m + 2 * APRON
    }
    pub fn slot_len(&self) -> usize {
        (self.side() as usize).pow(3)
    }
    pub fn slots(&self) -> u32 {
        (self.voxels.len() / self.slot_len()) as u32
    }
    pub fn capacity_slots(&self) -> u32 {
        self.capacity_slots
    }

    /// Appends a slot filled from `brick` (`slot_len()` voxels); `None` when full.
    pub fn push(&mut self, brick: &[Voxel]) -> Option<u32> {
        debug_assert_eq!(brick.len(), self.slot_len());
        let slot = self.slots();
        if slot >= self.capacity_slots {
            return None;
        }
        self.voxels.extend_from_slice(brick);
        Some(slot)
    }

    /// Writes `brick` into a fixed slot (the streaming cache), growing the storage up to it.
    pub fn write_slot(&mut self, slot: u32, brick: &[Voxel]) {
        debug_assert!(slot < self.capacity_slots);
        debug_assert_eq!(brick.len(), self.slot_len());
        let len = self.slot_len();
        let end = (slot as usize + 1) * len;
        if self.voxels.len() < end {
            self.voxels.resize(end, [0.0; 4]);
        }
        self.voxels[end - len..end].copy_from_slice(brick);
    }

    /// Every stored voxel, slot after slot (for in-place conversions such as f16 rounding).
    pub fn voxels_mut(&mut self) -> &mut [Voxel] {
        &mut self.voxels
    }

    /// The voxels of one slot.
    pub fn slot(&self, slot: u32) -> &[Voxel] {
        let len = self.slot_len();
        &self.voxels[slot as usize * len..(slot as usize + 1) * len]
    }

    /// Stored voxel `(x, y, z)` of a slot (apron included).
    pub fn voxel(&self, slot: u32, x: u32, y: u32, z: u32) -> Voxel {
        let s = self.side() as usize;
        self.voxels[slot as usize * self.slot_len() + x as usize + s * (y as usize + s * z as usize)]
    }

    /// Trilinear sample at node-local `u`, the twin of the GPU's hardware-filtered fetch at
    /// texel coordinate `APRON + u·M`. `u` is clamped to [`apron_bounds`], the centres of
    /// the outermost apron voxels, not to `[0,1]`: the shading gradient's ±½-voxel samples
    /// at a brick face must read the apron (testing.md H12; clamping at the face halved the
    /// gradient across it, 20° off a sphere's normal), while no fetch reaches another slot.
    pub fn sample(&self, slot: u32, u: [f32; 3]) -> Voxel {
        let m = self.m as f32;
        let side = self.side() as usize;
        let base = slot as usize * self.slot_len();
        let (lo, hi) = apron_bounds(self.m);
        let mut i0 = [0usize; 3];
        let mut f = [0f32; 3];
        for a in 0..3 {
            // Texel-space position of the sample, relative to stored voxel centres.
            let x = APRON as f32 + u[a].clamp(lo, hi) * m - 0.5;
            let fl = x.floor().clamp(0.0, (side - 2) as f32);
            i0[a] = fl as usize;
            f[a] = (x - fl).clamp(0.0, 1.0);
        }
        let at = |dx: usize, dy: usize, dz: usize| self.voxels[base + (i0[0] + dx) + side * ((i0[1] + dy) + side * (i0[2] + dz))];
        let mut out = [0f32; 4];
        for c in 0..4 {
            let l = |a: f32, b: f32, t: f32| a + (b - a) * t;
            let x00 = l(at(0, 0, 0)[c], at(1, 0, 0)[c], f[0]);
            let x10 = l(at(0, 1, 0)[c], at(1, 1, 0)[c], f[0]);
            let x01 = l(at(0, 0, 1)[c], at(1, 0, 1)[c], f[0]);
            let x11 = l(at(0, 1, 1)[c], at(1, 1, 1)[c], f[0]);
            out[c] = l(l(x00, x10, f[1]), l(x01, x11, f[1]), f[2]);
        }
        out
    }

    /// Bytes on the GPU at 8 bytes per voxel (Rgba16Float).
    pub fn gpu_bytes(&self) -> u64 {
        self.voxels.len() as u64 * 8
    }
}
