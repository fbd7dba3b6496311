//! The resident tree's invariants, checked by the tests after every kind of change.

use super::{NONE, VolumeCache};

impl VolumeCache {
    /// Checks the cache's invariants (tests): every resident tile's parent is resident and
    /// points at it, every brick pointer is a resident slot, reference counts match.
    pub fn check(&self) -> Result<(), String> {
        let tl = self.tile_len();
        let mut refs = vec![0u32; self.brick_refs.len()];
        let mut pointed = vec![false; self.tile_parent.len()];
        for t in self.tiles.iter_recent() {
            let nodes = if t == 0 { 1 } else { tl };
            for c in 0..nodes {
                let node = self.tree.nodes.get(t * tl + c);
                if let Some(s) = node.brick_slot() {
                    if !self.bricks.is_used(s) {
                        return Err(format!("node {} points at free brick slot {s}", t * tl + c));
                    }
                    refs[s as usize] += 1;
                }
                let ct = node.child_tile();
                if ct != 0 {
                    if !self.tiles.is_used(ct) || self.tile_parent[ct as usize] != t * tl + c {
                        return Err(format!("node {} points at tile {ct}, which is not its child", t * tl + c));
                    }
                    if pointed[ct as usize] {
                        return Err(format!("tile {ct} has two parents"));
                    }
                    pointed[ct as usize] = true;
                }
            }
            if t != 0 {
                let p = self.tile_parent[t as usize];
                if p == NONE || !self.tiles.is_used(p / tl) || self.tree.nodes.get(p).child_tile() != t {
                    return Err(format!("tile {t} is resident but its parent does not point at it"));
                }
                if self.tiles.stamp(p / tl) < self.tiles.stamp(t) {
                    return Err(format!("tile {t} was used after its parent's tile {}", p / tl));
                }
            }
        }
        for s in 0..refs.len() {
            if refs[s] != self.brick_refs[s] || (refs[s] > 0) != self.bricks.is_used(s as u32) {
                return Err(format!("brick slot {s}: {} references, {} counted, used {}", refs[s], self.brick_refs[s], self.bricks.is_used(s as u32)));
            }
        }
        Ok(())
    }
}
