//! Camera-relative coordinates: the ray origin as seen from every level of the tree.
//!
//! The paper stops its Menger zoom at 2^19 (§7 Example 2) because positions are f32 in the
//! volume's unit cube: a cell of level `L` is `N^-L` wide, and below ~2^-20 an f32 position
//! can no longer say which child a point is in. The traversal therefore never forms a
//! position. Every node and brick knows the ray origin *in its own units*, relative to its
//! own corner, and a point of the ray is that plus `dir · t · N^L`:
//!
//! ```text
//!   cell_L   = round(o · N^L)                   the origin's nearest cell corner at level L
//!   offset_L = o · N^L − cell_L  ∈ [−½, ½]^3     f32, exact to 2^-24 of a level-L cell
//!   step_L   = cell_L − N · cell_{L−1}          a small integer (|step| ≤ ⌈N/2⌉)
//!   Δ_L      = cell_L − coord_L                 integer, per node: Δ_{L+1} = N·Δ_L + step_{L+1} − o_{L+1}
//!   (p − min_node) / size_node = (Δ_L + offset_L) + dir · (t · N^L)
//! ```
//!
//! `Δ` stays small wherever the descent goes: a ray stops descending where a voxel covers
//! its cone, so the node it stops in is a few hundred node sizes from the origin. Rays
//! without a cone (tests' parallel rays) stop at [`DESCENT_DELTA`] node sizes instead,
//! where `Δ + offset` in f32 still places a point to 2^-5 of the node (coarser but right);
//! the clamp at [`DELTA_LIMIT`] is never reached after that. Rounding to the *nearest* corner keeps both
//! faces of the origin's cell exact: a face at integer `b` is `(b − Δ) − offset` away, and
//! that is small exactly when the origin is near it. Ray parameters `t` are f32 lengths
//! from the origin, whose relative precision needs no help.
//!
//! The table is made once per ray origin on the CPU from an f64 position (the GPU pass
//! gets one per view and volume). f64 limits it: level `L` keeps `53 − L·log2 N` bits of
//! the origin's place in its cell, 12 bits at 2^41 (N = 3, level 26).

use bevy::math::DVec3;
use bytemuck::{Pod, Zeroable};

use super::raycast::MAX_DESCENT;

/// Levels of an origin table: every level a descent can reach, and the root.
pub const ORIGIN_LEVELS: usize = MAX_DESCENT as usize + 1;
/// Bound of the integer node offsets `Δ` (and of the root cell of far origins).
pub const DELTA_LIMIT: i32 = 1 << 24;
/// The descent does not refine a node more than this many of its sizes from the origin.
pub const DESCENT_DELTA: i32 = 1 << 18;

/// The origin at one level (`shaders/gv/bindings.wgsl` `OriginLevel`, 32 B).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct OriginLevel {
    /// `o·N^L − cell_L`, in `[−½, ½]` per axis.
    pub offset: [f32; 3],
    pub _pad0: u32,
    /// `cell_L − N·cell_{L−1}` (level 0: `cell_0`).
    pub step: [i32; 3],
    pub _pad1: i32,
}

/// The origin table of `origin` (volume-local) for an `n`-tree, all [`ORIGIN_LEVELS`].
pub fn origin_table(origin: DVec3, n: u32) -> Vec<OriginLevel> {
    origin_levels(origin, n, ORIGIN_LEVELS)
}

/// The first `levels` levels of the origin table (the same values as [`origin_table`]).
pub fn origin_levels(origin: DVec3, n: u32, levels: usize) -> Vec<OriginLevel> {
    let nf = n as f64;
    let lim = DELTA_LIMIT as f64;
    let o = origin.to_array().map(|x| if x.is_finite() { x.clamp(-lim, lim) } else { 0.0 });
    let mut table = Vec::with_capacity(levels.max(1));
    // Level 0: the nearest integer corner and the offset from it.
    let mut frac = [0.0f64; 3];
    let mut level = OriginLevel::default();
    for a in 0..3 {
        let cell = o[a].round();
        frac[a] = o[a] - cell;
        level.step[a] = cell as i32;
        level.offset[a] = frac[a] as f32;
    }
    table.push(level);
    for _ in 1..levels {
        let mut level = OriginLevel::default();
        for a in 0..3 {
            let x = frac[a] * nf; // |x| ≤ N/2: f64 keeps it to 2^-53 of the parent cell
            let step = x.round();
            frac[a] = x - step;
            level.step[a] = step as i32;
            level.offset[a] = frac[a] as f32;
        }
        table.push(level);
    }
    table
}

/// The next level's `Δ` of a node whose child digit is `o`, clamped to ±[`DELTA_LIMIT`].
pub fn child_delta(delta: i32, n: u32, step: i32, o: u32) -> i32 {
    (delta as i64 * n as i64 + step as i64 - o as i64).clamp(-(DELTA_LIMIT as i64), DELTA_LIMIT as i64) as i32
}
