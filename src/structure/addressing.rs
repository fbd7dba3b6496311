//! Integer addressing in an N^3-tree (paper §5.1: child = int(x·N)).
//!
//! A node at level `L` has integer coordinates `c ∈ [0, N^L)^3`. Its child with offset
//! `o ∈ [0,N)^3` has coordinates `c·N + o`; inside the child tile that child sits at index
//! `o.x + N·(o.y + N·o.z)`. The voxel lattice of level `L` has `M·N^L` voxels per axis;
//! interior voxel `i` of node `c` is global voxel `c·M + i`, whose centre is at
//! `(c·M + i + 0.5) / (M·N^L)` in the unit cube. Everything is `u64`, so `N = 2` reaches
//! level 63 and `N = 3` level 40 before the encoding overflows ([`max_level_for`]).

/// A node of one volume's tree: its level and integer cell coordinates at that level.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, serde::Serialize, serde::Deserialize)]
pub struct NodeKey {
    pub level: u32,
    pub coord: [u64; 3],
}

impl NodeKey {
    pub const ROOT: NodeKey = NodeKey { level: 0, coord: [0; 3] };

    /// The child with per-axis offset `o ∈ [0,N)^3`.
    pub fn child(self, n: u32, o: [u32; 3]) -> NodeKey {
        let n = n as u64;
        NodeKey { level: self.level + 1, coord: [self.coord[0] * n + o[0] as u64, self.coord[1] * n + o[1] as u64, self.coord[2] * n + o[2] as u64] }
    }

    /// The parent (the root is its own parent).
    pub fn parent(self, n: u32) -> NodeKey {
        if self.level == 0 {
            return self;
        }
        let n = n as u64;
        NodeKey { level: self.level - 1, coord: [self.coord[0] / n, self.coord[1] / n, self.coord[2] / n] }
    }

    /// Offset of this node inside its parent's tile of children.
    pub fn offset_in_parent(self, n: u32) -> [u32; 3] {
        let n = n as u64;
        [(self.coord[0] % n) as u32, (self.coord[1] % n) as u32, (self.coord[2] % n) as u32]
    }

    /// The ancestor at `level ≤ self.level`.
    pub fn ancestor(self, n: u32, level: u32) -> NodeKey {
        let d = pow_u64(n, self.level - level);
        NodeKey { level, coord: [self.coord[0] / d, self.coord[1] / d, self.coord[2] / d] }
    }

    /// Edge length of this node in the unit cube, `N^-L` (f64).
    pub fn size(self, n: u32) -> f64 {
        (n as f64).powi(-(self.level as i32))
    }

    /// Lower corner of this node in the unit cube (f64), `c / N^L` correctly rounded, so
    /// corners are monotone in `c` and a child's corner never falls below its parent's
    /// (`c · N^-L` would break that for N = 3, whose `N^-L` is inexact).
    pub fn min_corner(self, n: u32) -> [f64; 3] {
        let r = cells_per_axis(n, self.level) as f64;
        [self.coord[0] as f64 / r, self.coord[1] as f64 / r, self.coord[2] as f64 / r]
    }

    /// True when the coordinates are inside `[0, N^L)^3`.
    pub fn is_valid(self, n: u32) -> bool {
        let r = cells_per_axis(n, self.level);
        self.coord.iter().all(|&c| c < r)
    }
}

/// Index of child offset `o` inside a tile: `o.x + N·(o.y + N·o.z)`.
pub fn child_index(n: u32, o: [u32; 3]) -> u32 {
    o[0] + n * (o[1] + n * o[2])
}

/// Inverse of [`child_index`].
pub fn child_offset(n: u32, index: u32) -> [u32; 3] {
    [index % n, (index / n) % n, index / (n * n)]
}

/// `N^L` cells per axis at level `L` (saturating).
pub fn cells_per_axis(n: u32, level: u32) -> u64 {
    pow_u64(n, level)
}

/// `n^e` in u64, saturating at `u64::MAX`.
pub fn pow_u64(n: u32, e: u32) -> u64 {
    (n as u64).checked_pow(e).unwrap_or(u64::MAX)
}

/// The deepest level whose voxel lattice (`M·N^L` per axis) still fits a u64 coordinate.
pub fn max_level_for(n: u32, m: u32) -> u32 {
    let mut level = 0;
    while (m as u128) * (n as u128).pow(level + 1) < (u64::MAX as u128) {
        level += 1;
    }
    level
}

/// The child digit at `level` (1-based: the offset chosen when descending from `level-1`)
/// of a cell at `cell_level ≥ level`: `(c / N^(cell_level-level)) mod N`.
pub fn digit(n: u32, c: u64, cell_level: u32, level: u32) -> u32 {
    ((c / pow_u64(n, cell_level - level)) % n as u64) as u32
}
