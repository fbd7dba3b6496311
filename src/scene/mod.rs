//! Scenes: a camera, render settings and volumes with transforms and producers, from a
//! built-in name ([`builtin`]) or a RON/TOML file.
//!
//! ```ron
//! (
//!     camera: (position: (0.0, 0.5, 2.5), look_at: (0.0, 0.0, 0.0), fov_y_degrees: 45.0),
//!     settings: (width: 256, height: 256, lod_bias: 1.0, step: 0.5, opacity_threshold: 0.99),
//!     volumes: [
//!         (producer: menger((max_level: 3)), translation: (-0.6, 0.0, 0.0)),
//!         (producer: noise((octaves: 6)), translation: (0.6, 0.0, 0.0), scale: (1.0, 0.6, 1.0)),
//!         (producer: file((path: "assets/volumes/brain.nii.gz", m: 16))),
//!     ],
//! )
//! ```
//! Every field has a default (see each struct); unknown fields are errors. Relative file
//! paths resolve against the scene file's folder, then the current folder, then the crate.

pub mod builtin;
pub mod load;

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use crate::production::detail::NoiseDetail;
use crate::production::hypertexture::{HypertextureMaterial, MeshShape, SdfShape};
use crate::production::menger::Menger;
use crate::production::noise::NoiseCloud;
use crate::production::shapes::Shape;
use crate::production::volume_file::RawSpec;
use crate::reference::camera::Camera;
use crate::reference::settings::RenderSettings;
use crate::reference::transfer::TransferFunction;
use crate::structure::TreeLimits;

/// A whole scene as written in a file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SceneDesc {
    pub camera: Camera,
    pub settings: RenderSettings,
    pub volumes: Vec<VolumeDesc>,
    /// Pool capacities for the preload build.
    pub limits: TreeLimits,
    /// Fixed pools and per-frame caps of ray-guided streaming.
    pub streaming: crate::cache::StreamingConfig,
}

impl Default for SceneDesc {
    fn default() -> Self {
        SceneDesc {
            camera: Camera::default(),
            settings: RenderSettings::default(),
            volumes: Vec::new(),
            limits: TreeLimits::default(),
            streaming: Default::default(),
        }
    }
}

/// One volume: where it is and what fills it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct VolumeDesc {
    pub producer: ProducerDesc,
    /// Centre of the volume's cube. Default origin.
    pub translation: [f32; 3],
    /// Rotation as XYZ Euler angles in degrees. Default none.
    pub rotation_degrees: [f32; 3],
    /// Edge lengths of the cube. Default (1, 1, 1).
    pub scale: [f32; 3],
    /// This volume's fixed streaming pools, in place of the scene's `streaming.pool`: the
    /// volumes of one scene can need very different pools (a brick slot of M = 27 costs 25×
    /// one of M = 8). Default none (the scene's).
    pub pool: Option<crate::structure::TreeLimits>,
}

impl VolumeDesc {
    /// The rotation as a quaternion (XYZ Euler degrees).
    pub fn rotation(&self) -> bevy::math::Quat {
        let r = self.rotation_degrees.map(f32::to_radians);
        bevy::math::Quat::from_euler(bevy::math::EulerRot::XYZ, r[0], r[1], r[2])
    }

    /// The entity transform of the volume's cube.
    pub fn transform(&self) -> bevy::prelude::Transform {
        bevy::prelude::Transform { translation: self.translation.into(), rotation: self.rotation(), scale: self.scale.into() }
    }
}

impl Default for VolumeDesc {
    fn default() -> Self {
        VolumeDesc { producer: ProducerDesc::Shape(Shape::default()), translation: [0.0; 3], rotation_degrees: [0.0; 3], scale: [1.0; 3], pool: None }
    }
}

/// Which producer fills a volume.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ProducerDesc {
    Shape(Shape),
    Menger(Menger),
    Noise(NoiseCloud),
    File(FileVolumeDesc),
    /// Perlin noise in a shell around a mesh or a union of balls
    /// ([`crate::production::hypertexture`]).
    Hypertexture(HypertextureDesc),
    /// The bench's dense baseline: another producer's level-`level` lattice as one 3D
    /// texture, marched without a tree ([`crate::production::dense`]).
    Dense(DenseDesc),
    /// An OME-Zarr store read brick by brick ([`crate::store`]).
    Store(StoreDesc),
}

/// An OME-Zarr store on the local filesystem or in an object store.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct StoreDesc {
    /// The store's directory (`….zarr`), relative to the scene file, or `s3://bucket/key`
    /// ([`crate::store::remote`]). Required.
    pub path: PathBuf,
    /// The S3 endpoint of an `s3://` store (`http://127.0.0.1:8333` for a server on
    /// loopback). Default: `AWS_ENDPOINT_URL`, else AWS.
    pub endpoint: Option<String>,
    /// Transfer function of a scalar store. Default [`TransferFunction::default_scan`].
    pub transfer: Option<TransferFunction>,
}

/// A hypertexture: the surface it amplifies, its material, and the tree.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct HypertextureDesc {
    /// Default: the Stanford bunny (`meshes/bunny.obj`).
    pub shape: SdfShape,
    /// Default: `file("materials/bunny.hypertexture.ron")`.
    pub material: MaterialRef,
    /// Tree arity. Default 2.
    pub n: u32,
    /// Brick size. Default 16.
    pub m: u32,
    /// Deepest level. Default 6 (1024^3 with M = 16, the paper's bunny).
    pub max_level: u32,
}

impl Default for HypertextureDesc {
    fn default() -> Self {
        HypertextureDesc {
            shape: SdfShape::Mesh(MeshShape { path: "meshes/bunny.obj".into(), ..MeshShape::default() }),
            material: MaterialRef::File("materials/bunny.hypertexture.ron".into()),
            n: 2,
            m: 16,
            max_level: 6,
        }
    }
}

/// Where a hypertexture's material comes from.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MaterialRef {
    /// A RON material file (resolved against the scene's folder, then `assets/`; in a Bevy
    /// app an asset path, watched for changes).
    File(PathBuf),
    /// The material itself.
    Inline(HypertextureMaterial),
}

/// A dense resampling of another producer.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DenseDesc {
    /// The producer resampled.
    pub of: Box<ProducerDesc>,
    /// Its level whose lattice (`M·N^level` voxels per axis) is stored.
    pub level: u32,
}

/// A scanned volume from a file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FileVolumeDesc {
    /// `.nii`, `.nii.gz`, or `.raw`/`.bin` with `raw`. Required.
    pub path: PathBuf,
    /// Layout of a raw file. Default none.
    pub raw: Option<RawSpec>,
    /// Tree arity. Default 2.
    pub n: u32,
    /// Brick size. Default 16 (the paper's scan).
    pub m: u32,
    /// Copies per axis (a power of `n`; the paper's 8 simulates 8192^3). Default 1.
    pub tiling: u32,
    /// Transfer function. Default [`TransferFunction::default_scan`].
    pub transfer: Option<TransferFunction>,
    /// Perlin-noise detail added on top (paper §7 Example 1). Default none.
    pub detail: Option<NoiseDetail>,
}

impl Default for FileVolumeDesc {
    fn default() -> Self {
        FileVolumeDesc { path: PathBuf::new(), raw: None, n: 2, m: 16, tiling: 1, transfer: None, detail: None }
    }
}
