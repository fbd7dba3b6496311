//! The producer's finest field as the engine reconstructs it: the f64 field sampled at the
//! centres of the finest level's voxels and interpolated trilinearly between them, with the
//! bricks' border rule (voxel centres clamped into the volume). The *matched* reference
//! (issue 14, `crate::bench::references`) integrates this field: at the finest level a
//! perfect renderer reads exactly these values, so its error against that reference falls
//! without bound as `lod_bias` and `step` shrink. The analytic field
//! ([`BrickProducer::sample_f64`]) differs from it by the finest level's reconstruction error
//! (a one-voxel density ramp is not trilinear), which is the producer's resolution, not the
//! engine's error; the *area* reference keeps the analytic field.
//!
//! Lattice values are computed on first use and kept in sharded maps (the oracle's threads
//! share them): a ray's steps and gradient taps revisit the same eight corners many times.
//! The maps are a bounded cache, not a copy of the lattice: a shard that reaches
//! [`SHARD_ENTRIES`] is cleared (at a 1024³ finest level a 128² picture touches ~10^8
//! corners, gigabytes if all were kept), so values are at worst computed again.

use std::collections::HashMap;
use std::sync::Mutex;

use crate::production::BrickProducer;

const SHARDS: usize = 64;
/// Entries one shard keeps before it is cleared: 64 × 2^16 corners, ≈ 230 MB at most.
pub const SHARD_ENTRIES: usize = 1 << 16;

/// The trilinear reconstruction of a producer's finest voxels, in f64.
pub struct FinestLattice<'a> {
    producer: &'a dyn BrickProducer,
    /// Voxels per axis at the finest level.
    res: u64,
    shards: Vec<Mutex<HashMap<[u64; 3], [f64; 4]>>>,
}

impl<'a> FinestLattice<'a> {
    pub fn new(producer: &'a dyn BrickProducer) -> Self {
        let info = producer.info();
        FinestLattice { producer, res: info.voxels_per_axis(info.max_level), shards: (0..SHARDS).map(|_| Mutex::new(HashMap::new())).collect() }
    }

    /// Voxels per axis of the lattice.
    pub fn resolution(&self) -> u64 {
        self.res
    }

    fn corner(&self, i: [u64; 3]) -> [f64; 4] {
        let shard = ((i[0].wrapping_mul(73_856_093) ^ i[1].wrapping_mul(19_349_663) ^ i[2].wrapping_mul(83_492_791)) as usize) % SHARDS;
        if let Some(v) = self.shards[shard].lock().unwrap_or_else(|e| e.into_inner()).get(&i) {
            return *v;
        }
        let r = self.res as f64;
        let v = self.producer.sample_f64(i.map(|c| (c as f64 + 0.5) / r));
        let mut map = self.shards[shard].lock().unwrap_or_else(|e| e.into_inner());
        if map.len() >= SHARD_ENTRIES {
            map.clear();
        }
        map.insert(i, v);
        v
    }

    /// The field at local `p` (outside `[0,1]^3` the border voxels continue, as in the bricks).
    pub fn sample(&self, p: [f64; 3]) -> [f64; 4] {
        let r = self.res as f64;
        let mut i0 = [0u64; 3];
        let mut f = [0f64; 3];
        for a in 0..3 {
            // Position relative to voxel centres, clamped to the first and last centre.
            let x = (p[a] * r - 0.5).clamp(0.0, r - 1.0);
            let i = (x.floor() as u64).min(self.res.saturating_sub(2));
            i0[a] = i;
            f[a] = x - i as f64;
        }
        let mut out = [0f64; 4];
        for corner in 0..8u32 {
            let d = [corner & 1, (corner >> 1) & 1, (corner >> 2) & 1].map(|b| b as u64);
            let w: f64 = (0..3).map(|a| if d[a] == 1 { f[a] } else { 1.0 - f[a] }).product();
            if w == 0.0 {
                continue;
            }
            let idx = [0, 1, 2].map(|a| (i0[a] + d[a]).min(self.res - 1));
            let v = self.corner(idx);
            for c in 0..4 {
                out[c] += w * v[c];
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::production::shapes::Shape;

    #[test]
    fn the_lattice_equals_the_field_at_voxel_centres_and_is_trilinear_between() {
        let s = Shape::default();
        let l = FinestLattice::new(&s);
        let r = l.resolution() as f64;
        let c = |i: f64| (i + 0.5) / r;
        let close = |x: [f64; 4], y: [f64; 4]| (0..4).all(|ch| (x[ch] - y[ch]).abs() <= 1e-12 * y[ch].abs().max(1.0));
        for p in [[c(10.0), c(64.0), c(63.0)], [c(51.0), c(64.0), c(20.0)]] {
            assert!(close(l.sample(p), s.sample_f64(p)));
        }
        // Halfway between two centres along x: the mean of both.
        let (a, b) = ([c(51.0), c(64.0), c(20.0)], [c(52.0), c(64.0), c(20.0)]);
        let mid = l.sample([(a[0] + b[0]) / 2.0, a[1], a[2]]);
        let (fa, fb) = (s.sample_f64(a), s.sample_f64(b));
        for ch in 0..4 {
            assert!((mid[ch] - 0.5 * (fa[ch] + fb[ch])).abs() <= 1e-12 * fa[ch].abs().max(1.0));
        }
        // Beyond the border the border voxels continue.
        assert!(close(l.sample([-0.5, c(64.0), c(64.0)]), s.sample_f64([c(0.0), c(64.0), c(64.0)])));
    }
}
