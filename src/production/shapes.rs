//! Analytic shapes of constant density, for closed-form tests (testing.md H7).
//!
//! Both shapes are given by a signed distance `sd(p)` (negative inside). A brick voxel
//! holds `σ · clamp(0.5 − sd / voxel, 0, 1)`: the shape's occupancy band-limited to the
//! voxel's scale (a one-voxel ramp across the surface), so coarser levels are the filtered
//! version of finer ones. A node all of whose stored voxel centres (apron included) lie
//! inside (`sd ≤ −voxel/2`) is a constant node, integrated in closed form; all outside
//! (`sd ≥ voxel/2`), it is empty. Trilinear sampling inside the node reads only those
//! voxels, so the classification is exact. `force_bricks` turns constant
//! detection off so the same shape exercises the brick ray marcher.

use serde::{Deserialize, Serialize};

use super::{BrickProducer, NodeContent, Produced, VolumeInfo, fill_brick, voxel_centre};
use crate::structure::voxel::material;
use crate::structure::{NodeKey, Voxel, VoxelKind};

/// A shape of constant extinction.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Shape {
    /// The geometry. Default: a sphere of radius 0.4 at the cube's centre.
    pub geometry: Geometry,
    /// Extinction per unit length inside. Default 8.
    pub sigma: f32,
    /// Colour. Default (1.0, 0.6, 0.3).
    pub colour: [f32; 3],
    /// Tree arity. Default 2.
    pub n: u32,
    /// Brick size. Default 8.
    pub m: u32,
    /// Deepest level. Default 4.
    pub max_level: u32,
    /// Never emit constant nodes (every non-empty node gets a brick). Default false.
    pub force_bricks: bool,
}

/// Geometry of a [`Shape`], in the unit cube.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Geometry {
    Sphere {
        centre: [f64; 3],
        radius: f64,
    },
    /// The region `lo ≤ p[axis] ≤ hi` (the whole cube across the other two axes).
    Slab {
        axis: usize,
        lo: f64,
        hi: f64,
    },
}

impl Default for Shape {
    fn default() -> Self {
        Shape {
            geometry: Geometry::Sphere { centre: [0.5; 3], radius: 0.4 },
            sigma: 8.0,
            colour: [1.0, 0.6, 0.3],
            n: 2,
            m: 8,
            max_level: 4,
            force_bricks: false,
        }
    }
}

impl Shape {
    /// Finite, non-negative material and finite geometry (testing.md H13).
    pub fn validate(&self) -> Result<(), String> {
        super::check_material(self.sigma, self.colour)?;
        match &self.geometry {
            Geometry::Sphere { centre, radius } if !(centre.iter().all(|c| c.is_finite()) && radius.is_finite() && *radius >= 0.0) => {
                Err(format!("sphere: centre {centre:?} and radius {radius} must be finite (radius >= 0)"))
            }
            Geometry::Slab { axis, lo, hi } if !(*axis < 3 && lo.is_finite() && hi.is_finite()) => {
                Err(format!("slab: axis {axis} must be 0..=2 and lo {lo}, hi {hi} finite"))
            }
            _ => Ok(()),
        }
    }
}

impl Geometry {
    /// Signed distance (negative inside).
    pub fn sd(&self, p: [f64; 3]) -> f64 {
        match *self {
            Geometry::Sphere { centre, radius } => (0..3).map(|a| (p[a] - centre[a]).powi(2)).sum::<f64>().sqrt() - radius,
            Geometry::Slab { axis, lo, hi } => (lo - p[axis]).max(p[axis] - hi),
        }
    }

    /// Lower and upper bounds of `sd` over the box `[lo, hi]`.
    fn sd_bounds(&self, lo: [f64; 3], hi: [f64; 3]) -> (f64, f64) {
        match *self {
            Geometry::Sphere { centre, radius } => {
                let near = (0..3).map(|a| (centre[a] - centre[a].clamp(lo[a], hi[a])).powi(2)).sum::<f64>().sqrt();
                let far = (0..3).map(|a| (centre[a] - lo[a]).abs().max((centre[a] - hi[a]).abs()).powi(2)).sum::<f64>().sqrt();
                (near - radius, far - radius)
            }
            Geometry::Slab { axis, lo: l, hi: h } => {
                // sd is convex along the axis: max at an end of [lo, hi], min at the clamped middle.
                let (a, b) = (self.sd(with(lo, axis, lo[axis])), self.sd(with(lo, axis, hi[axis])));
                let mid = self.sd(with(lo, axis, ((l + h) / 2.0).clamp(lo[axis], hi[axis])));
                (mid, a.max(b))
            }
        }
    }

    /// Length of the segment `o + t·d, t ∈ [t0, t1]` inside the shape (closed form, f64).
    pub fn chord(&self, o: [f64; 3], d: [f64; 3], t0: f64, t1: f64) -> f64 {
        match *self {
            Geometry::Sphere { centre, radius } => {
                let oc = [o[0] - centre[0], o[1] - centre[1], o[2] - centre[2]];
                let a = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
                let b = oc[0] * d[0] + oc[1] * d[1] + oc[2] * d[2];
                let c = oc[0] * oc[0] + oc[1] * oc[1] + oc[2] * oc[2] - radius * radius;
                let disc = b * b - a * c;
                if disc <= 0.0 {
                    return 0.0;
                }
                let s = disc.sqrt();
                let (e, x) = ((-b - s) / a, (-b + s) / a);
                (x.min(t1) - e.max(t0)).max(0.0) * a.sqrt()
            }
            Geometry::Slab { axis, lo, hi } => {
                if d[axis] == 0.0 {
                    return if (lo..=hi).contains(&o[axis]) { (t1 - t0) * norm(d) } else { 0.0 };
                }
                let (mut e, mut x) = ((lo - o[axis]) / d[axis], (hi - o[axis]) / d[axis]);
                if e > x {
                    std::mem::swap(&mut e, &mut x);
                }
                (x.min(t1) - e.max(t0)).max(0.0) * norm(d)
            }
        }
    }
}

fn with(mut p: [f64; 3], axis: usize, v: f64) -> [f64; 3] {
    p[axis] = v;
    p
}

fn norm(d: [f64; 3]) -> f64 {
    (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt()
}

impl BrickProducer for Shape {
    fn info(&self) -> VolumeInfo {
        VolumeInfo {
            n: self.n,
            m: self.m,
            max_level: self.max_level,
            kind: VoxelKind::Material,
            sigma_scale: self.sigma,
            scale_free: false,
            surface_steps: true,
            binary: false,
        }
    }

    fn produce(&self, key: NodeKey, brick: &mut [Voxel]) -> Produced {
        let info = self.info();
        let r = info.voxels_per_axis(key.level);
        let voxel = 1.0 / r as f64;
        // Centres of every voxel the brick stores (apron included, clamped at the border).
        let corner = key.min_corner(self.n);
        let lo = corner.map(|x| (x - 0.5 * voxel).max(0.5 * voxel));
        let hi = corner.map(|x| (x + key.size(self.n) + 0.5 * voxel).min(1.0 - 0.5 * voxel));
        let (sd_min, sd_max) = self.geometry.sd_bounds(lo, hi);
        if sd_min >= 0.5 * voxel {
            return Produced { content: NodeContent::Empty, terminal: true };
        }
        if sd_max <= -0.5 * voxel && !self.force_bricks {
            return Produced { content: NodeContent::Constant(material(self.colour, self.sigma)), terminal: true };
        }
        fill_brick(&info, key, brick, |g| {
            let sd = self.geometry.sd(voxel_centre(&info, key.level, g));
            material(self.colour, self.sigma * (0.5 - sd / voxel).clamp(0.0, 1.0) as f32)
        });
        Produced { content: NodeContent::Brick, terminal: key.level >= self.max_level }
    }

    /// The shape at the finest level's band limit: the same one-voxel ramp as the bricks,
    /// evaluated at any point (the closed-form tests use [`Geometry::chord`] instead).
    fn sample_f64(&self, p: [f64; 3]) -> [f64; 4] {
        let voxel = 1.0 / self.info().voxels_per_axis(self.max_level) as f64;
        let s = self.sigma as f64 * (0.5 - self.geometry.sd(p) / voxel).clamp(0.0, 1.0);
        let c = self.colour.map(|c| c as f64);
        [c[0] * s, c[1] * s, c[2] * s, s]
    }

    fn name(&self) -> String {
        let g = match self.geometry {
            Geometry::Sphere { .. } => "sphere",
            Geometry::Slab { .. } => "slab",
        };
        format!("{g} (σ={}, n={}, m={}, depth {})", self.sigma, self.n, self.m, self.max_level)
    }
}
