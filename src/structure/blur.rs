//! Which empty children a parent's brick blurs into (paper §5.2's quadrilinear mip, issue
//! 14's popping).
//!
//! A ray's descent stops at the first level whose voxel is under its footprint, `ceil(λ)`,
//! while the quadrilinear sample blends levels `floor(λ)` and `floor(λ) + 1`. So at an empty
//! child one level below a brick, the sample still weighs the parent's brick by `1 − w`,
//! and that brick's trilinear blur reaches into the child. Skipping the child cut the blur
//! away: a jump of the whole blurred density where λ crossed the child's level (the Menger
//! sponge's removed cubes, 0.116 in one pixel between biases 2^(1/16) apart,
//! `tests/popping.rs`). The traversal marches such a child with its parent's sample
//! (`fades_into_parent` in `crate::reference::raycast`), but only where the parent's blur is
//! non-zero: the node says so with its constant ([`empty_child`]).
//!
//! A trilinear sample anywhere in the child reads the parent's voxels whose centres lie
//! within one voxel, so the voxels that matter are those over the child and a ring of one
//! more. All zero: the child stays plain [`GpuNode::EMPTY`] (a band-limited field, whose empty
//! nodes keep a margin, the sphere's: marching every empty child cost it 76 % more samples
//! per ray at the overview for the same picture). Only the ring non-zero: [`BLUR_RIM`], the
//! blur reaches half a parent voxel into the child (the sponge's removed cubes, whose
//! parent voxels over them are zero: the box filter of nothing). Otherwise [`BLUR_ALL`].

use super::node::{BLUR_ALL, BLUR_RIM};
use super::{APRON, GpuNode, NodeKey, VolumeInfo, Voxel, VoxelKind};

/// The node of the empty node `key` whose parent's brick is `parent` (stored voxels, apron
/// included; `None` where it is not on the CPU, a brick made on the GPU). The root, and
/// every empty node of a scalar volume (whose constants decode the R channel, and whose
/// classification is the transfer function's, not a density's), is plain [`GpuNode::EMPTY`].
pub fn empty_child(info: &VolumeInfo, parent: Option<&[Voxel]>, key: NodeKey) -> GpuNode {
    if info.kind != VoxelKind::Material || key.level == 0 {
        return GpuNode::EMPTY;
    }
    let Some(brick) = parent else { return GpuNode::constant(BLUR_ALL, true) };
    let (n, m, side) = (info.n, info.m, info.brick_side());
    let child = key.coord.map(|c| (c % n as u64) as u32);
    // Interior voxels over the child: [⌊o·M/N⌋, ⌈(o+1)·M/N⌉); stored index + APRON.
    let over = child.map(|o| (o * m / n + APRON, ((o + 1) * m).div_ceil(n) + APRON));
    let voxel = |x: u32, y: u32, z: u32| brick[(x + side * (y + side * z)) as usize][3] > 0.0;
    let any = |lo: [u32; 3], hi: [u32; 3]| (lo[2]..hi[2]).any(|z| (lo[1]..hi[1]).any(|y| (lo[0]..hi[0]).any(|x| voxel(x, y, z))));
    if any(over.map(|r| r.0), over.map(|r| r.1)) {
        GpuNode::constant(BLUR_ALL, true)
    } else if any(over.map(|r| r.0 - 1), over.map(|r| (r.1 + 1).min(side))) {
        GpuNode::constant(BLUR_RIM, true)
    } else {
        GpuNode::EMPTY
    }
}
