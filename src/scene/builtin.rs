//! Built-in scenes, each a [`SceneDesc`] written in code.
//!
//! | name | what | tests it anchors |
//! |---|---|---|
//! | `default` | a Menger sponge (N = 3) beside a noise cloud (N = 2) | the README's first command |
//! | `sphere` | constant-density sphere, constant core + bricked shell | closed-form transmittance |
//! | `slab` | a rotated homogeneous slab | closed form, grazing rays |
//! | `menger` | Menger sponge, one instanced brick per level | holes along the axis |
//! | `cloud` | noise-amplified cloud, Perlin fBm | procedural bricks, mip blending |
//! | `brain` | MNI152 T1 scan, 197×233×189, N = 2, M = 16 | explicit volume, transfer function |
//! | `scan` | the brain tiled 2×2×2 (512^3) with Perlin detail (§7 Example 1) | tiling, procedural detail |
//! | `bunny` | the Stanford bunny's distance field, 8 octaves in a shell (§7 Example 3) | mesh SDF, hypertexture material |
//! | `cumulus` | noise-amplified balls, N = 2, M = 32, 2048^3 (§7 Example 4) | large bricks, soft density |
//! | `menger_zoom` | the sponge from its centre towards a corner; [`menger_zoom`] goes 3^k closer (§7 Example 2) | camera-relative coordinates to 2^41 |

use super::{FileVolumeDesc, HypertextureDesc, MaterialRef, ProducerDesc, SceneDesc, VolumeDesc};
use crate::production::detail::NoiseDetail;
use crate::production::hypertexture::{Ball, SdfShape};
use crate::production::menger::Menger;
use crate::production::noise::NoiseCloud;
use crate::production::shapes::{Geometry, Shape};
use crate::reference::camera::Camera;
use crate::structure::TreeLimits;

/// Names of the built-in scenes.
pub const NAMES: &[&str] = &["default", "sphere", "slab", "menger", "cloud", "brain", "scan", "bunny", "cumulus", "menger_zoom"];

/// Deepest zoom of [`menger_zoom`]: 3^26 ≈ 2^41.2, past the goal of 2^40 (f64 eye: 12 bits
/// of its place in a level-26 cell remain).
pub const MENGER_ZOOM_LEVELS: u32 = 26;

/// The Menger deep zoom (paper §7 Example 2, which stopped at 2^19): the eye at
/// `corner + 3^-k·(centre − corner)` looking at the corner, near plane `10^-3·3^-k`. The
/// sponge is self-similar about its corner (`S ∩ [0, 3^-k]^3 = 3^-k·S`) and every ray
/// leaves the volume through the corner's three faces, so **every depth `k` shows the same
/// picture** — what `tests/deep_zoom.rs` checks, level by level. The sponge is scale-free
/// (σ per node size): a 2^-40 cube is as opaque as the whole sponge. `k` may be fractional.
pub fn menger_zoom(k: f64) -> SceneDesc {
    let mut s = SceneDesc::default();
    let f = 3f64.powf(-k.clamp(0.0, MENGER_ZOOM_LEVELS as f64));
    // The volume's cube is [-½, ½]^3 in the world; its corner (0,0,0) is the world's (-½)^3.
    let corner = -0.5;
    s.camera = Camera { position: [corner + 0.5 * f; 3], look_at: [corner; 3], up: [0.0, 1.0, 0.0], fov_y_degrees: 30.0, near: (1e-3 * f) as f32 };
    // Levels below the eye's: a window of 1080 rows needs ~6 (a voxel per pixel at the walls).
    let sponge = Menger { max_level: MENGER_ZOOM_LEVELS + 7, sigma: 40.0, scale_free: true, ..Menger::default() };
    s.volumes = one(ProducerDesc::Menger(sponge));
    s
}

fn camera(position: [f32; 3]) -> Camera {
    Camera { position: position.map(f64::from), ..Camera::default() }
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
            // Pools sized for this view at the default 256²: the cloud's rays use 8977 bricks
            // of M = 8 there (measured on the cloud alone, streaming to convergence), so 12288
            // slots (96 MiB); the sponge's instanced bricks of M = 27 are one per level and apron
            // mask (`Menger::apron_mask`), 1 + 20 + 192 + 312 = 525 for its 4 levels, so 528 slots
            // (101 MiB; no view can fill them) instead of the default 2048 (400 MiB).
            s.volumes = vec![
                VolumeDesc {
                    producer: ProducerDesc::Menger(Menger { max_level: 3, ..Menger::default() }),
                    translation: [-0.6, 0.0, 0.0],
                    rotation_degrees: [0.0, 25.0, 0.0],
                    pool: Some(TreeLimits { node_tiles: 1024, brick_slots: 528 }),
                    ..VolumeDesc::default()
                },
                VolumeDesc {
                    producer: ProducerDesc::Noise(NoiseCloud::default()),
                    translation: [0.6, 0.0, 0.0],
                    pool: Some(TreeLimits { node_tiles: 12288, brick_slots: 12288 }),
                    ..VolumeDesc::default()
                },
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
            // Steps of ¼ footprint: the sponge's opaque faces (smallest cubes of 3 voxels) end
            // many rays in one sample at ½, and that sample's place on a lit rim moves with
            // the LOD (tests/popping.rs: p99 0.0502 at ½, 0.046 at ¼; samples per ray at the
            // overview 1.7 → 2.7, quick bench, llvmpipe).
            s.settings.step = 0.25;
            s.volumes = one(ProducerDesc::Menger(Menger { max_level: 3, ..Menger::default() }));
        }
        "menger_zoom" => return Some(menger_zoom(0.0)),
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
