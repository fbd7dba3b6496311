//! Built-in scenes, each a [`SceneDesc`] written in code.
//!
//! | name | what | tests it anchors |
//! |---|---|---|
//! | `default` | a Menger sponge (N = 3) beside a noise cloud (N = 2) | the README's first command |
//! | `sphere` | constant-density sphere, constant core + bricked shell | closed-form transmittance |
//! | `slab` | a rotated homogeneous slab | closed form, grazing rays |
//! | `menger` | Menger sponge, one instanced brick | holes along the axis |
//! | `cloud` | noise-amplified cloud, Perlin fBm | procedural bricks, mip blending |
//! | `brain` | MNI152 T1 scan, 197×233×189, N = 2, M = 16 | explicit volume, transfer function |
//! | `scan` | the brain tiled 2×2×2 (512^3) with Perlin detail (§7 Example 1) | tiling, procedural detail |
//! | `bunny` | the Stanford bunny's distance field, 8 octaves in a shell (§7 Example 3) | mesh SDF, hypertexture material |
//! | `cumulus` | noise-amplified balls, N = 2, M = 32, 2048^3 (§7 Example 4) | large bricks, soft density |

use super::{FileVolumeDesc, HypertextureDesc, MaterialRef, ProducerDesc, SceneDesc, VolumeDesc};
use crate::production::detail::NoiseDetail;
use crate::production::hypertexture::{Ball, SdfShape};
use crate::production::menger::Menger;
use crate::production::noise::NoiseCloud;
use crate::production::shapes::{Geometry, Shape};
use crate::reference::camera::Camera;

/// Names of the built-in scenes.
pub const NAMES: &[&str] = &["default", "sphere", "slab", "menger", "cloud", "brain", "scan", "bunny", "cumulus"];

fn camera(position: [f32; 3]) -> Camera {
    Camera { position, ..Camera::default() }
}

fn one(producer: ProducerDesc) -> Vec<VolumeDesc> {
    vec![VolumeDesc { producer, ..VolumeDesc::default() }]
}

/// The built-in scene called `name`.
pub fn scene(name: &str) -> Option<SceneDesc> {
    let mut s = SceneDesc::default();
    match name {
        "default" => {
            s.camera = camera([0.4, 0.9, 2.6]);
            s.volumes = vec![
                VolumeDesc {
                    producer: ProducerDesc::Menger(Menger { max_level: 3, ..Menger::default() }),
                    translation: [-0.6, 0.0, 0.0],
                    rotation_degrees: [0.0, 25.0, 0.0],
                    ..VolumeDesc::default()
                },
                VolumeDesc { producer: ProducerDesc::Noise(NoiseCloud::default()), translation: [0.6, 0.0, 0.0], ..VolumeDesc::default() },
            ];
        }
        "sphere" => {
            s.camera = camera([0.0, 0.0, 2.2]);
            s.volumes = one(ProducerDesc::Shape(Shape::default()));
        }
        "slab" => {
            s.camera = camera([0.3, 0.5, 2.2]);
            let slab = Shape { geometry: Geometry::Slab { axis: 1, lo: 0.3, hi: 0.55 }, sigma: 4.0, colour: [0.4, 0.7, 1.0], ..Shape::default() };
            s.volumes = vec![VolumeDesc { producer: ProducerDesc::Shape(slab), rotation_degrees: [20.0, 0.0, 10.0], ..VolumeDesc::default() }];
        }
        "menger" => {
            s.camera = camera([1.3, 1.0, 1.9]);
            s.volumes = one(ProducerDesc::Menger(Menger { max_level: 3, ..Menger::default() }));
        }
        "cloud" => {
            s.camera = camera([0.0, 0.3, 2.2]);
            let cloud = NoiseCloud { m: 16, max_level: 4, octaves: 6, sigma: 30.0, ..NoiseCloud::default() };
            s.volumes = vec![VolumeDesc { producer: ProducerDesc::Noise(cloud), scale: [1.2, 0.8, 1.2], ..VolumeDesc::default() }];
        }
        "brain" => {
            s.camera = camera([1.2, 0.6, 1.6]);
            let file = FileVolumeDesc { path: "assets/volumes/mni_icbm152_t1_tal_nlin_sym_09a_converted.nii.gz".into(), ..FileVolumeDesc::default() };
            s.volumes = one(ProducerDesc::File(file));
        }
        "scan" => {
            // Paper §7 Example 1: the scan tiled (here 2×2×2, 512^3 virtual; `tiling: 8` is
            // the paper's 8×8×8), two scales of Perlin noise on top.
            s.camera = camera([1.1, 0.7, 1.5]);
            let file = FileVolumeDesc {
                path: "assets/volumes/mni_icbm152_t1_tal_nlin_sym_09a_converted.nii.gz".into(),
                tiling: 2,
                detail: Some(NoiseDetail::default()),
                ..FileVolumeDesc::default()
            };
            s.volumes = one(ProducerDesc::File(file));
        }
        "bunny" => {
            s.camera = camera([0.0, 0.15, 1.35]);
            s.volumes = one(ProducerDesc::Hypertexture(HypertextureDesc::default()));
            // The shell at 256² needs more than the default 2048 brick slots (190 MB at M = 16).
            s.streaming.pool.brick_slots = 4096;
        }
        "cumulus" => {
            s.camera = camera([0.0, 0.1, 2.2]);
            let b = |x: f64, y: f64, z: f64, radius: f64| Ball { centre: [x, y, z], radius };
            let cumulus = HypertextureDesc {
                shape: SdfShape::Balls(vec![
                    b(0.5, 0.4, 0.5, 0.2),
                    b(0.32, 0.4, 0.5, 0.15),
                    b(0.68, 0.4, 0.48, 0.16),
                    b(0.44, 0.56, 0.46, 0.16),
                    b(0.6, 0.58, 0.54, 0.13),
                    b(0.5, 0.45, 0.66, 0.13),
                    b(0.52, 0.7, 0.5, 0.1),
                ]),
                material: MaterialRef::File("materials/cumulus.hypertexture.ron".into()),
                n: 2,
                m: 32,
                max_level: 6,
            };
            s.volumes = vec![VolumeDesc { producer: ProducerDesc::Hypertexture(cumulus), scale: [1.4; 3], ..VolumeDesc::default() }];
        }
        _ => return None,
    }
    Some(s)
}
