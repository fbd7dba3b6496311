//! The 64-bit node of paper §4.1, Fig. 5, stored as two `u32` (WGSL has no portable u64).
//!
//! ```text
//!  word 0 (child)                                   word 1 (data)
//!  31  30  29 ─────────────────────────── 0         31 ──────────────────────────── 0
//!  ┌───┬───┬───────────────────────────────┐        ┌───────────────────────────────┐
//!  │ C │ T │ child tile pointer (30 bits)  │        │ C=0: brick pointer (30 bits)  │
//!  └───┴───┴───────────────────────────────┘        │ C=1: RGBA8 constant (R low)   │
//!   C = constant bit, T = terminal bit               └───────────────────────────────┘
//! ```
//!
//! * child tile pointer: index of the tile of `N^3` children in the node pool; `0` = no child
//!   (tile 0 holds only the root, so no node ever points to it).
//! * terminal: the producer has no finer data below this node (refined to the maximum).
//! * constant: word 1 is an RGBA8 constant ([`crate::structure::voxel::encode_constant`]);
//!   otherwise it is a brick pointer, `slot + 1`, with `0` = brick not resident.

/// 30-bit pointer mask shared by child and brick pointers.
pub const NODE_POINTER_MASK: u32 = (1 << 30) - 1;
/// Bit 30 of word 0: no finer data exists below this node.
pub const NODE_TERMINAL_BIT: u32 = 1 << 30;
/// Bit 31 of word 0: word 1 is an RGBA8 constant, not a brick pointer.
pub const NODE_CONSTANT_BIT: u32 = 1 << 31;
/// Largest tile or brick pointer the encoding can hold.
pub const MAX_POINTER: u32 = NODE_POINTER_MASK;
/// The RGBA8 constant of an empty node of a material volume into which its parent's brick
/// blurs only within one parent voxel of its faces (the parent's voxels over it are zero,
/// some of the ring around them are not). R = 1/255 with A = 0 decodes to exactly the zero
/// voxel, so every reader sees an empty node; the traversal marches the parent's blur there
/// (`fades_into_parent` in `src/reference/raycast.rs`).
pub const BLUR_RIM: u32 = 1;
/// As [`BLUR_RIM`], where some of the parent's voxels over the node are non-zero, or its
/// brick is not on the CPU (made on the GPU): the parent's blur is marched through it all.
pub const BLUR_ALL: u32 = 2;

/// One node as the GPU sees it (`vec2<u32>` in WGSL).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub struct GpuNode {
    /// Child tile pointer | terminal bit | constant bit.
    pub child: u32,
    /// Brick pointer (slot + 1, 0 = none) or RGBA8 constant.
    pub data: u32,
}

impl GpuNode {
    /// An empty, terminal node: constant zero, nothing below.
    pub const EMPTY: GpuNode = GpuNode { child: NODE_CONSTANT_BIT | NODE_TERMINAL_BIT, data: 0 };

    /// A node holding a constant RGBA8 value.
    pub fn constant(rgba8: u32, terminal: bool) -> Self {
        GpuNode { child: NODE_CONSTANT_BIT | if terminal { NODE_TERMINAL_BIT } else { 0 }, data: rgba8 }
    }

    /// A node with a brick pointer (`slot + 1`, or 0 when not resident).
    pub fn brick(brick_pointer: u32, terminal: bool) -> Self {
        debug_assert!(brick_pointer <= MAX_POINTER);
        GpuNode { child: if terminal { NODE_TERMINAL_BIT } else { 0 }, data: brick_pointer & NODE_POINTER_MASK }
    }

    pub fn child_tile(self) -> u32 {
        self.child & NODE_POINTER_MASK
    }
    pub fn with_child_tile(mut self, tile: u32) -> Self {
        debug_assert!(tile <= MAX_POINTER);
        self.child = (self.child & !NODE_POINTER_MASK) | (tile & NODE_POINTER_MASK);
        self
    }
    pub fn is_terminal(self) -> bool {
        self.child & NODE_TERMINAL_BIT != 0
    }
    pub fn is_constant(self) -> bool {
        self.child & NODE_CONSTANT_BIT != 0
    }
    /// Brick pointer (`slot + 1`, 0 = none); meaningless for constant nodes.
    pub fn brick_pointer(self) -> u32 {
        self.data & NODE_POINTER_MASK
    }
    /// The brick slot, if this node has a resident brick.
    pub fn brick_slot(self) -> Option<u32> {
        if self.is_constant() || self.brick_pointer() == 0 { None } else { Some(self.brick_pointer() - 1) }
    }
    /// The RGBA8 constant; meaningless for brick nodes.
    pub fn constant_rgba8(self) -> u32 {
        self.data
    }
}
