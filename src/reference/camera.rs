//! Pinhole camera and the per-pixel ray cone (paper §5.2: a pixel integrates a cone).
//!
//! A pixel's cone has a spread of `slope = 2·tan(fov_y/2) / height` per unit distance.
//! Rays start at the near plane, whose distance is measured along the view axis, so along
//! a ray it is `near / dot(dir, forward)` (testing.md H6); the cone footprint at distance
//! `t` is `slope · max(t, t_near)`, which floors it so a camera inside a volume does not
//! ask for infinite detail at its eye.
//!
//! Positions are f64: a deep zoom puts the eye 2^-40 from a surface, where f32 world
//! coordinates cannot tell the eye from what it looks at. Directions are f32.

use bevy::math::{DVec3, Vec3};
use serde::{Deserialize, Serialize};

/// A perspective camera.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Camera {
    /// Eye position (world). Default (0, 0, 3).
    pub position: [f64; 3],
    /// Point looked at (world). Default origin.
    pub look_at: [f64; 3],
    /// Up direction. Default +y.
    pub up: [f32; 3],
    /// Vertical field of view in degrees. Default 45.
    pub fov_y_degrees: f32,
    /// Near plane distance along the view axis. Default 0.01.
    pub near: f32,
}

impl Default for Camera {
    fn default() -> Self {
        Camera { position: [0.0, 0.0, 3.0], look_at: [0.0; 3], up: [0.0, 1.0, 0.0], fov_y_degrees: 45.0, near: 0.01 }
    }
}

/// Why a camera cannot be used (testing.md H13).
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum CameraError {
    #[error("camera field `{0}` is not finite")]
    NotFinite(&'static str),
    #[error("camera looks at its own position or along its up vector")]
    Degenerate,
    #[error("camera field of view {0}° is outside (0, 179]")]
    BadFov(f32),
    #[error("camera near plane {0} must be positive")]
    BadNear(f32),
}

/// A world-space ray through one pixel.
#[derive(Clone, Copy, Debug)]
pub struct PixelRay {
    pub origin: DVec3,
    /// Unit direction.
    pub dir: Vec3,
    /// Distance along the ray to the near plane.
    pub t_near: f32,
    /// Cone spread per unit distance.
    pub slope: f32,
}

/// Camera basis, validated.
#[derive(Clone, Copy, Debug)]
pub struct CameraFrame {
    pub position: DVec3,
    pub forward: Vec3,
    pub right: Vec3,
    pub up: Vec3,
    pub tan_half: f32,
    pub near: f32,
}

impl Camera {
    /// Validates the camera and computes its basis.
    pub fn frame(&self) -> Result<CameraFrame, CameraError> {
        let finite = |v: [f64; 3]| v.iter().all(|x| x.is_finite());
        if !finite(self.position) {
            return Err(CameraError::NotFinite("position"));
        }
        if !finite(self.look_at) {
            return Err(CameraError::NotFinite("look_at"));
        }
        if !self.up.iter().all(|x| x.is_finite()) {
            return Err(CameraError::NotFinite("up"));
        }
        if !self.fov_y_degrees.is_finite() {
            return Err(CameraError::NotFinite("fov_y_degrees"));
        }
        if !self.near.is_finite() {
            return Err(CameraError::NotFinite("near"));
        }
        if !(self.fov_y_degrees > 0.0 && self.fov_y_degrees <= 179.0) {
            return Err(CameraError::BadFov(self.fov_y_degrees));
        }
        if self.near <= 0.0 {
            return Err(CameraError::BadNear(self.near));
        }
        let position = DVec3::from(self.position);
        let forward = (DVec3::from(self.look_at) - position).normalize_or_zero().as_vec3();
        let right = forward.cross(Vec3::from(self.up)).normalize_or_zero();
        if forward == Vec3::ZERO || right == Vec3::ZERO {
            return Err(CameraError::Degenerate);
        }
        let up = right.cross(forward);
        Ok(CameraFrame { position, forward, right, up, tan_half: (self.fov_y_degrees.to_radians() * 0.5).tan(), near: self.near })
    }
}

impl CameraFrame {
    /// The ray through the centre of pixel `(x, y)` (y down) of a `width × height` image.
    pub fn ray(&self, x: u32, y: u32, width: u32, height: u32) -> PixelRay {
        let aspect = width as f32 / height as f32;
        let u = ((x as f32 + 0.5) / width as f32 * 2.0 - 1.0) * self.tan_half * aspect;
        let v = (1.0 - (y as f32 + 0.5) / height as f32 * 2.0) * self.tan_half;
        let dir = (self.forward + self.right * u + self.up * v).normalize();
        PixelRay { origin: self.position, dir, t_near: self.near / dir.dot(self.forward), slope: 2.0 * self.tan_half / height as f32 }
    }
}
