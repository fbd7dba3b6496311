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

use super::{FileVolumeDesc, ProducerDesc, SceneDesc, VolumeDesc};
use crate::production::menger::Menger;
use crate::production::noise::NoiseCloud;
use crate::production::shapes::{Geometry, Shape};
use crate::reference::camera::Camera;

/// Names of the built-in scenes.
pub const NAMES: &[&str] = &["default", "sphere", "slab", "menger", "cloud", "brain"];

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
        _ => return None,
    }
    Some(s)
}
