//! Improved Perlin noise (Perlin 2002) on an integer lattice, hashed with integer ops.
//!
//! Every evaluation point is given as an integer lattice cell plus a fraction, never as a
//! float position: a voxel centre at level `L` is `(2g + 1) / (2R)` with `R = M·N^L`, so at
//! noise frequency `f` (cells per unit cube) its cell is `⌊(2g+1)·f / 2R⌋` and its
//! fraction `((2g+1)·f mod 2R) / 2R`, both exact in u128. Noise at level 30 is therefore as
//! precise as at level 0 (testing.md H14), and a WGSL twin computing the same integer
//! cell (low 32 bits) and the same f32 fraction returns the same bits.
//!
//! The permutation table of the reference implementation is replaced by [`hash3`], a PCG
//! hash of the cell's low 32 bits per axis (period 2^32 cells), so the GPU needs no table.

/// PCG-RXS-M-XS 32-bit hash step (Jarzynski & Olano 2020, "Hash functions for GPU rendering").
pub fn pcg(v: u32) -> u32 {
    let state = v.wrapping_mul(747_796_405).wrapping_add(2_891_336_453);
    let word = ((state >> ((state >> 28) + 4)) ^ state).wrapping_mul(277_803_737);
    (word >> 22) ^ word
}

/// Hash of a lattice cell and a seed.
pub fn hash3(x: u32, y: u32, z: u32, seed: u32) -> u32 {
    pcg(pcg(pcg(seed ^ x).wrapping_add(y)).wrapping_add(z))
}

/// Quintic fade `6t^5 − 15t^4 + 10t^3`.
pub fn fade(t: f32) -> f32 {
    t * t * t * (t * (t * 6.0 - 15.0) + 10.0)
}

/// Perlin's gradient dot product for the 12 edge directions (16 cases, 4 repeated).
pub fn grad(hash: u32, x: f32, y: f32, z: f32) -> f32 {
    let h = hash & 15;
    let u = if h < 8 { x } else { y };
    let v = if h < 4 {
        y
    } else if h == 12 || h == 14 {
        x
    } else {
        z
    };
    (if h & 1 == 0 { u } else { -u }) + (if h & 2 == 0 { v } else { -v })
}

fn lerp(a: f32, b: f32, t: f32) -> f32 {
    a + t * (b - a)
}

/// Improved Perlin noise in cell `c` at fraction `f ∈ [0,1)^3`; range about ±1.
pub fn perlin3(c: [u32; 3], f: [f32; 3], seed: u32) -> f32 {
    let [x, y, z] = f;
    let (u, v, w) = (fade(x), fade(y), fade(z));
    let h = |dx: u32, dy: u32, dz: u32| hash3(c[0].wrapping_add(dx), c[1].wrapping_add(dy), c[2].wrapping_add(dz), seed);
    let g = |dx: u32, dy: u32, dz: u32| grad(h(dx, dy, dz), x - dx as f32, y - dy as f32, z - dz as f32);
    lerp(
        lerp(lerp(g(0, 0, 0), g(1, 0, 0), u), lerp(g(0, 1, 0), g(1, 1, 0), u), v),
        lerp(lerp(g(0, 0, 1), g(1, 0, 1), u), lerp(g(0, 1, 1), g(1, 1, 1), u), v),
        w,
    )
}

/// Lattice cell and fraction of the centre of global voxel `g` (lattice of `r` voxels per
/// axis) at noise frequency `freq` cells per unit cube — exact integer arithmetic.
pub fn lattice_point(g: [u64; 3], r: u64, freq: u64) -> ([u32; 3], [f32; 3]) {
    let den = 2 * r as u128;
    let mut cell = [0u32; 3];
    let mut frac = [0f32; 3];
    for a in 0..3 {
        let num = (2 * g[a] as u128 + 1) * freq as u128;
        cell[a] = (num / den) as u32;
        frac[a] = ((num % den) as f64 / den as f64) as f32;
    }
    (cell, frac)
}

/// Lattice cell and fraction of a continuous point `p ∈ [0,1]^3` (f64) at `freq`; used by
/// the oracle, which samples between voxel centres.
pub fn lattice_point_f64(p: [f64; 3], freq: u64) -> ([u32; 3], [f32; 3]) {
    let mut cell = [0u32; 3];
    let mut frac = [0f32; 3];
    for a in 0..3 {
        let x = p[a] * freq as f64;
        let fl = x.floor();
        cell[a] = fl as i64 as u32;
        frac[a] = (x - fl) as f32;
    }
    (cell, frac)
}

/// Fractal sum of improved Perlin noise octaves on the exact lattice, band-limited per
/// level (the mip of a procedural volume, paper §5.2): octave `o` has frequency
/// `base_frequency · 2^o` cells per unit cube, amplitude `amplitude · 2^{-o·roughness}` and
/// seed `seed + o`; on a lattice of `r` voxels per axis it is kept with weight
/// `clamp(r / (2 f_o) − 1, 0, 1)` — whole when a noise cell spans ≥ 4 voxels, gone at 2
/// (Nyquist). Perlin noise has zero mean, so a dropped octave is replaced by its average,
/// which is what box-filtering the finer level would give.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Fbm {
    pub seed: u32,
    pub base_frequency: u64,
    pub octaves: u32,
    pub amplitude: f32,
    pub roughness: f32,
}

/// Most octaves of an [`Fbm`]: octave frequencies `f₀·2^o` stay exact in the u128 lattice
/// arithmetic and the cell index in 32 bits for any level a tree can have.
pub const MAX_OCTAVES: u32 = 24;

impl Fbm {
    pub fn octave_amplitude(&self, o: u32) -> f32 {
        self.amplitude * (2f32).powf(-(o as f32) * self.roughness)
    }

    /// Band-limiting weight of octave `o` on a lattice of `r` voxels per axis.
    pub fn octave_weight(&self, o: u32, r: u64) -> f32 {
        let f = (self.base_frequency << o) as f64;
        ((r as f64 / (2.0 * f)) - 1.0).clamp(0.0, 1.0) as f32
    }

    /// Largest |sum| over any point and lattice: `Σ_o |amplitude_o|` (improved Perlin noise
    /// stays within ±1 for these gradients).
    pub fn bound(&self) -> f32 {
        (0..self.octaves).map(|o| self.octave_amplitude(o).abs()).sum()
    }

    /// The sum at the centre of global voxel `g` of the lattice of `r` voxels per axis.
    pub fn at_voxel(&self, g: [u64; 3], r: u64) -> f32 {
        let mut noise = 0.0;
        for o in 0..self.octaves {
            let w = self.octave_weight(o, r);
            if w > 0.0 {
                let (c, f) = lattice_point(g, r, self.base_frequency << o);
                noise += w * self.octave_amplitude(o) * perlin3(c, f, self.seed.wrapping_add(o));
            }
        }
        noise
    }

    /// The sum at a continuous point, band-limited for a lattice of `r` voxels per axis (the oracle).
    pub fn at_point(&self, p: [f64; 3], r: u64) -> f32 {
        let mut noise = 0.0;
        for o in 0..self.octaves {
            let w = self.octave_weight(o, r);
            if w > 0.0 {
                let (c, f) = lattice_point_f64(p, self.base_frequency << o);
                noise += w * self.octave_amplitude(o) * perlin3(c, f, self.seed.wrapping_add(o));
            }
        }
        noise
    }
}
