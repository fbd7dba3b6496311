//! The "preload" working set of a view: the tree down to the LOD the camera needs.
//!
//! A brick node is refined when it may be seen (its bounding sphere is inside the camera's
//! view cone) and its voxels are larger than the cone footprint at the node's nearest point:
//! `voxel_local · s_max > lod_bias · slope · max(distance, near)`, with `s_max` the largest
//! axis scale of `world_from_volume` (conservative: it refines at least as deep as any ray
//! of the mirror descends). Without streaming this is what the renderers draw; with it,
//! the same set is what the rays converge to.

use bevy::math::{DAffine3, DVec3};

use super::camera::CameraFrame;
use crate::structure::{NodeKey, RefinePolicy};

/// Refine what a camera sees, down to one voxel per `lod_bias` pixels.
pub struct CameraLod {
    pub frame: CameraFrame,
    /// The volume's f64 placement ([`super::instance::VolumeInstance::placement`]).
    pub placement: DAffine3,
    /// Cone spread per unit distance (`2·tan(fov/2)/height`) times the LOD bias.
    pub slope: f32,
    /// Half-angle of the cone around `forward` that contains the image (radians).
    pub half_angle: f32,
    pub n: u32,
    pub m: u32,
}

impl CameraLod {
    pub fn new(frame: CameraFrame, placement: DAffine3, width: u32, height: u32, lod_bias: f32, n: u32, m: u32) -> Self {
        let aspect = width as f32 / height as f32;
        let half_diag = (frame.tan_half * (1.0 + aspect * aspect).sqrt()).atan();
        CameraLod { frame, placement, slope: 2.0 * frame.tan_half / height as f32 * lod_bias, half_angle: half_diag, n, m }
    }
}

impl CameraLod {
    /// Whether the camera wants `key` refined: by the footprint at its nearest point (the
    /// preload's conservative test: at least as deep as any ray), or at its centre
    /// (`at_centre`: as deep as a typical ray through it).
    // In f64, like the camera: a deep zoom refines nodes 2^-40 wide next to the eye.
    pub fn wants(&self, key: NodeKey, at_centre: bool) -> bool {
        let size = key.size(self.n);
        let centre_local = DVec3::from(key.min_corner(self.n)) + DVec3::splat(0.5 * size);
        let m3 = self.placement.matrix3;
        let s_max = m3.x_axis.length().max(m3.y_axis.length()).max(m3.z_axis.length());
        let centre = self.placement.transform_point3(centre_local);
        let radius = 0.5 * size * 3f64.sqrt() * s_max;
        let to = centre - self.frame.position;
        let dist = to.length();
        if dist > radius {
            // Outside the view cone?
            let cos = to.dot(self.frame.forward.as_dvec3()) / dist;
            let angle = cos.clamp(-1.0, 1.0).acos();
            if angle - (radius / dist).clamp(-1.0, 1.0).asin() > self.half_angle as f64 {
                return false;
            }
        }
        let distance = if at_centre { dist } else { dist - radius };
        size / self.m as f64 * s_max > self.slope as f64 * distance.max(self.frame.near as f64)
    }
}

impl RefinePolicy for CameraLod {
    fn refine(&self, key: NodeKey) -> bool {
        self.wants(key, false)
    }
}

/// The camera's LOD at the node's centre: the chained requests' test
/// (`crate::cache::volume_cache`'s `chain`). The nearest point's test chains what the rays do
/// not reach: measured at 48² (CPU twin, 2 chained levels), the cloud's stream produced 72
/// bricks where its rays use 40; at the centre it produced 40, as did the sphere (120) and
/// the default scene (72) against their unchained streams.
pub struct CentreLod(pub CameraLod);

impl RefinePolicy for CentreLod {
    fn refine(&self, key: NodeKey) -> bool {
        self.0.wants(key, true)
    }
}
