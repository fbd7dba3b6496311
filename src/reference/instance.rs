//! A volume placed in the world: its tree, producer, transform and material.
//!
//! The local cube `[0,1]^3` is mapped to the world by `world_from_volume`; an entity's
//! `Transform` places the cube centred on its translation (the unit cube `[-½,½]^3` of
//! Bevy's `Cuboid`), so `world_from_volume = transform · translate(−½)`.
//! Extinction is per unit of *local* length: scaling a volume scales it like any object,
//! so its look (optical depth along a local path) does not change with its size.

use std::sync::Arc;

use bevy::math::{Affine3A, DAffine3, DMat3, DVec3, Mat3, Vec3};

use super::transfer::{PreIntegratedTable, TransferFunction};
use crate::production::BrickProducer;
use crate::structure::tree::TreeLimits;
use crate::structure::{RefinePolicy, TreeError, VolumeTree};

/// Resolution of pre-integration tables.
pub const TRANSFER_RESOLUTION: u32 = 256;

/// A volume ready to render.
#[derive(Clone)]
pub struct VolumeInstance {
    pub tree: Arc<VolumeTree>,
    pub producer: Arc<dyn BrickProducer>,
    pub world_from_volume: Affine3A,
    /// Transfer function of scalar volumes, with its pre-integration table.
    pub transfer: Option<Arc<(TransferFunction, PreIntegratedTable)>>,
    /// `world_from_volume` in f64 with the unit cube's −½ corner applied in f64 to the entity's
    /// transform ([`placement_of_entity`]): the eye's local origin is taken through it, so a
    /// volume far from the world origin stays exact where the f32 corner rounds (an entity at
    /// 2^23 has no f32 corner at 2^23 − ½; testing.md H5).
    pub placement: DAffine3,
    /// Multiplies the cone slope of this volume's rays (1: the camera's LOD). The streaming
    /// caches raise it when the working set does not fit the pools (fault F4,
    /// [`crate::cache::lod_control`] — set there, read here and by WGSL `volume_ray`).
    pub lod_scale: f32,
}

/// Why a transform cannot be used (H13).
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum TransformError {
    #[error("volume transform is not finite")]
    NotFinite,
    #[error("volume transform is singular (a zero scale)")]
    Singular,
}

/// An f32 affine map in f64 (its f32 entries are exact in f64).
pub fn affine_f64(a: &Affine3A) -> DAffine3 {
    let m = a.matrix3;
    DAffine3::from_mat3_translation(DMat3::from_cols(m.x_axis.as_dvec3(), m.y_axis.as_dvec3(), m.z_axis.as_dvec3()), a.translation.as_dvec3())
}

/// The f64 placement of a volume whose entity transform is `world_from_entity`.
pub fn placement_of_entity(world_from_entity: Affine3A) -> DAffine3 {
    affine_f64(&world_from_entity) * DAffine3::from_translation(DVec3::splat(-0.5))
}

/// Both frames of a volume whose entity transform is `world_from_entity`: the f32
/// `world_from_volume` (the unit cube's −½ corner applied in f32, for ray directions and
/// normals) and the exact f64 [`placement_of_entity`] (for the eye's origin).
pub fn volume_frames(world_from_entity: Affine3A) -> (Affine3A, DAffine3) {
    (world_from_entity * Affine3A::from_translation(Vec3::splat(-0.5)), placement_of_entity(world_from_entity))
}

/// [`placement_of_entity`] for a transform given as translation, rotation and scale.
pub fn placement(translation: Vec3, rotation: bevy::math::Quat, scale: Vec3) -> DAffine3 {
    placement_of_entity(Affine3A::from_scale_rotation_translation(scale, rotation.normalize(), translation))
}

/// `world_from_volume` for an entity transform given as translation, rotation (quaternion
/// xyzw) and scale.
pub fn world_from_volume(translation: Vec3, rotation: bevy::math::Quat, scale: Vec3) -> Result<Affine3A, TransformError> {
    if !rotation.is_finite() {
        return Err(TransformError::NotFinite);
    }
    check_world_from_volume(Affine3A::from_scale_rotation_translation(scale, rotation.normalize(), translation) * Affine3A::from_translation(Vec3::splat(-0.5)))
}

/// `t` if it can place a volume: finite, with a linear part that is not singular (the
/// pass and the CPU twin take its inverse). One rule for scene files and Bevy transforms.
pub fn check_world_from_volume(t: Affine3A) -> Result<Affine3A, TransformError> {
    if !t.is_finite() {
        return Err(TransformError::NotFinite);
    }
    let det = t.matrix3.determinant();
    if !(det.abs() >= 1e-12) || !t.inverse().is_finite() {
        return Err(TransformError::Singular);
    }
    Ok(t)
}

impl VolumeInstance {
    /// `tree` of `producer` placed by `world_from_volume` (its f64 placement the same map),
    /// without a transfer function, at the camera's LOD.
    pub fn new(tree: Arc<VolumeTree>, producer: Arc<dyn BrickProducer>, world_from_volume: Affine3A) -> Self {
        VolumeInstance { tree, producer, world_from_volume, placement: affine_f64(&world_from_volume), transfer: None, lod_scale: 1.0 }
    }

    /// Places the volume by its entity's transform ([`volume_frames`]).
    pub fn place(&mut self, world_from_entity: Affine3A) {
        (self.world_from_volume, self.placement) = volume_frames(world_from_entity);
    }

    /// Builds the tree of `producer` refined where `policy` asks, placed by `world_from_volume`.
    pub fn build(producer: Arc<dyn BrickProducer>, world_from_volume: Affine3A, policy: &dyn RefinePolicy, limits: TreeLimits) -> Result<Self, TreeError> {
        let tree = VolumeTree::build(producer.as_ref(), policy, limits)?;
        Ok(VolumeInstance::new(Arc::new(tree), producer, world_from_volume))
    }

    /// Inverse transpose of the linear part, for normals.
    pub fn normal_from_local(&self) -> Mat3 {
        Mat3::from(self.world_from_volume.matrix3).inverse().transpose()
    }
    /// The same volume with its bricks rounded through f16, exactly as the GPU's
    /// `Rgba16Float` atlas holds them: the CPU twin of a GPU frame reads the same voxels.
    pub fn with_gpu_bricks(mut self) -> Self {
        let mut tree = (*self.tree).clone();
        crate::structure::f16::quantize_bricks_f16(&mut tree);
        self.tree = Arc::new(tree);
        self
    }

    pub fn with_transfer(mut self, tf: TransferFunction) -> Self {
        self.transfer = Self::with_transfer_table(tf);
        self
    }

    /// A transfer function with its pre-integration table, as volumes hold it.
    pub fn with_transfer_table(tf: TransferFunction) -> Option<Arc<(TransferFunction, PreIntegratedTable)>> {
        let table = PreIntegratedTable::build(&tf, TRANSFER_RESOLUTION);
        Some(Arc::new((tf, table)))
    }
}
