//! The six published views of the bench (testing.md, "Speed against error"), derived from a
//! scene's camera and its first volume `v` (centre `c`, edge lengths `s`, largest edge `e`):
//!
//! | view | camera |
//! |---|---|
//! | `overview` | the scene's own camera |
//! | `grazing` | eye `c + (0, 0.45·s_y, 2.4·e)` looking at `c + (0, 0.3·s_y, 0)`: rays skim the upper part at a low angle |
//! | `inside` | eye `c + (0.1, 0.05, 0.15)·s`, looking at `c + (−0.3, −0.1, −0.5)·s`, FOV 70° |
//! | `deep_zoom` | eye `c + (0.08, 0.12, 0.9·e)`, looking at `c + (0.08, 0.12, 0)`, FOV 4°: voxels of the finest level cover many pixels |
//! | `far` | `overview` with camera and volumes moved by (4096, 4096, −4096) (f32 ulp there: 4.9e-4) |
//! | `lod_transition` | on the overview's line of sight at the distance where the LOD at `c` is half-way between two levels, `λ = L_max − 1.5` |
//!
//! `far` moves the volumes, so their streaming restarts from empty pools there and again at
//! `lod_transition` (moved back); every other view starts from the previous view's pools.

use crate::reference::camera::Camera;
use crate::scene::SceneDesc;

/// Names of the views, in the order the bench runs them (each after the previous: a jump).
pub const VIEW_NAMES: &[&str] = &["overview", "grazing", "inside", "deep_zoom", "far", "lod_transition"];

/// Translation of the `far` view.
pub const FAR_OFFSET: [f32; 3] = [4096.0, 4096.0, -4096.0];

/// One view of a scene: a camera, and a translation applied to camera and volumes alike.
#[derive(Clone, Debug, PartialEq)]
pub struct View {
    pub name: &'static str,
    pub camera: Camera,
    pub offset: [f32; 3],
}

impl View {
    /// `desc` seen from this view (camera replaced, volumes moved by the offset).
    pub fn apply(&self, desc: &SceneDesc) -> SceneDesc {
        let mut d = desc.clone();
        d.camera = self.camera.clone();
        for v in &mut d.volumes {
            for a in 0..3 {
                v.translation[a] += self.offset[a];
            }
        }
        d
    }
}

fn add(a: [f32; 3], b: [f32; 3]) -> [f32; 3] {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

fn mul(a: [f32; 3], b: [f32; 3]) -> [f32; 3] {
    [a[0] * b[0], a[1] * b[1], a[2] * b[2]]
}

/// The six views of `desc`, its first volume's tree (made from `scene_dir`) giving the levels.
pub fn scene_views(desc: &SceneDesc, scene_dir: &std::path::Path) -> Result<Vec<View>, String> {
    let first = desc.volumes.first().ok_or("the scene has no volume")?;
    let (p, _) = crate::scene::load::make_producer(&first.producer, scene_dir).map_err(|e| e.to_string())?;
    let info = p.info();
    Ok(views(desc, (info.n, info.m, info.max_level)))
}

/// The six views of `desc`; `levels` is `(N, M, deepest level)` of its first volume.
pub fn views(desc: &SceneDesc, levels: (u32, u32, u32)) -> Vec<View> {
    let base = desc.camera.clone();
    let Some(v) = desc.volumes.first() else {
        return vec![View { name: "overview", camera: base, offset: [0.0; 3] }];
    };
    let (c, s) = (v.translation, v.scale);
    let e = s.iter().cloned().fold(0.0f32, f32::max);
    let wide = |v: [f32; 3]| v.map(f64::from);
    let cam = |position: [f32; 3], look_at: [f32; 3], fov: f32| Camera { position: wide(position), look_at: wide(look_at), fov_y_degrees: fov, ..base.clone() };
    let grazing = cam(add(c, [0.0, 0.45 * s[1], 2.4 * e]), add(c, [0.0, 0.3 * s[1], 0.0]), base.fov_y_degrees);
    let inside = cam(add(c, mul(s, [0.1, 0.05, 0.15])), add(c, mul(s, [-0.3, -0.1, -0.5])), 70.0);
    let deep = cam(add(c, [0.08 * s[0], 0.12 * s[1], 0.9 * e]), add(c, [0.08 * s[0], 0.12 * s[1], 0.0]), 4.0);
    let shift = |p: [f64; 3]| std::array::from_fn(|a| p[a] + FAR_OFFSET[a] as f64);
    let far = Camera { position: shift(base.position), look_at: shift(base.look_at), ..base.clone() };
    // λ = L_max − 1.5 at the centre: voxel size e / (M·N^λ) equals the footprint slope·d.
    let (n, m, max_level) = levels;
    let lambda = (max_level as f32 - 1.5).max(0.5);
    let voxel = e / (m as f32 * (n as f32).powf(lambda));
    let slope = 2.0 * (base.fov_y_degrees.to_radians() * 0.5).tan() / desc.settings.height as f32 * desc.settings.lod_bias;
    let dist = (voxel / slope).max(0.8 * e);
    let towards = std::array::from_fn::<f32, 3, _>(|a| base.position[a] as f32 - c[a]);
    let len = (towards[0] * towards[0] + towards[1] * towards[1] + towards[2] * towards[2]).sqrt().max(1e-6);
    let lod = cam(add(c, towards.map(|x| x / len * dist)), c, base.fov_y_degrees);
    vec![
        View { name: "overview", camera: base.clone(), offset: [0.0; 3] },
        View { name: "grazing", camera: grazing, offset: [0.0; 3] },
        View { name: "inside", camera: inside, offset: [0.0; 3] },
        View { name: "deep_zoom", camera: deep, offset: [0.0; 3] },
        View { name: "far", camera: far, offset: FAR_OFFSET },
        View { name: "lod_transition", camera: lod, offset: [0.0; 3] },
    ]
}
