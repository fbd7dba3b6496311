//! Debug views of the ray cast (issue 4, "seeing it"): each pixel coloured by the deepest
//! tree level its ray integrated (the LOD the cone chose) or by residency (green: every
//! node the ray wanted was resident; red: it used a coarser node and asked for children).
//! The GPU twin is `debug_colour` in `shaders/raycast.wgsl`; palette and rule are the same.

use bevy::math::Vec3;

use super::camera::Camera;
use super::image::Image;
use super::instance::VolumeInstance;
use super::raycast::{Accum, RayStats};
use super::render::{for_each_pixel, trace_volume, volume_hits};
use super::settings::RenderSettings;

/// What a voxel camera shows instead of the volumes' colour.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub enum DebugView {
    #[default]
    Off,
    /// Deepest level integrated, [`LEVEL_PALETTE`] by level mod 8.
    Level,
    /// Green: all resident; red: the ray asked for a subdivision.
    Residency,
}

impl DebugView {
    /// The value the GPU's ray params carry.
    pub fn code(self) -> u32 {
        match self {
            DebugView::Off => 0,
            DebugView::Level => 1,
            DebugView::Residency => 2,
        }
    }
}

/// Linear colours of levels 0..7 (then repeating).
pub const LEVEL_PALETTE: [[f32; 3]; 8] =
    [[0.1, 0.1, 0.8], [0.1, 0.6, 0.9], [0.1, 0.8, 0.3], [0.7, 0.9, 0.1], [0.95, 0.75, 0.1], [0.95, 0.4, 0.1], [0.85, 0.1, 0.2], [0.8, 0.2, 0.8]];
pub const RESIDENT: [f32; 3] = [0.1, 0.8, 0.2];
pub const MISSING: [f32; 3] = [0.9, 0.1, 0.1];

/// The colour of a ray that integrated down to `deepest` and made `requests` requests.
pub fn debug_colour(view: DebugView, deepest: u32, requests: u32) -> [f32; 3] {
    match view {
        DebugView::Off => [0.0; 3],
        DebugView::Level => LEVEL_PALETTE[(deepest % 8) as usize],
        DebugView::Residency => {
            if requests > 0 {
                MISSING
            } else {
                RESIDENT
            }
        }
    }
}

/// The debug view rendered with the f32 mirror: opaque debug colour where a ray met a volume.
pub fn render_debug_cpu(volumes: &[VolumeInstance], camera: &Camera, settings: &RenderSettings, view: DebugView) -> Image {
    let frame = camera.frame().expect("valid camera");
    let (image, _, _) = for_each_pixel(&frame, settings, |_, ray| {
        let mut acc = Accum::default();
        let mut stats = RayStats::default();
        let (mut deepest, mut requests, mut hit) = (0u32, 0u32, false);
        for h in volume_hits(volumes, ray, settings.lod_bias) {
            hit = true;
            let mut requested = false;
            trace_volume(&volumes[h.volume], &h.ray, -ray.dir, settings, &mut acc, &mut stats, |v| {
                deepest = deepest.max(v.key.level);
                if v.request && !requested {
                    requests += 1;
                    requested = true;
                }
                true
            });
            if 1.0 - acc.transmittance >= settings.opacity_threshold {
                break;
            }
        }
        if !hit {
            return (Accum::default(), stats);
        }
        // An opaque pixel of the debug colour (the renderer adds the background by transmittance).
        (Accum { colour: Vec3::from(debug_colour(view, deepest, requests)), transmittance: 0.0 }, stats)
    });
    image
}
