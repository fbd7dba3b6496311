//! Per-ray work of a bench row, counted by the CPU twin (issue 15): the GPU pass keeps no
//! per-ray counters, but the twin runs the same traversal and march step for step, so its
//! counts at the row's view and settings are the kernel's.

use serde::{Deserialize, Serialize};

use crate::scene::SceneDesc;

/// Mean work per pixel ray (over every pixel, hits or not).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct RayCounters {
    /// Nodes integrated: one per kd-restart (paper §5.1).
    pub nodes: f64,
    /// Node fetches of the descents.
    pub fetches: f64,
    /// Ray-march samples (each a brick fetch, eight taps; lit ones add six more).
    pub samples: f64,
    /// Rays ended by the iteration cap (testing.md F8), in all.
    pub cap_hits: u64,
}

/// The twin's counters for `desc` (its camera, settings and preloaded trees).
pub fn twin_counters(desc: &SceneDesc) -> Result<RayCounters, String> {
    let scene = crate::scene::load::build_scene(desc.clone(), std::path::Path::new(".")).map_err(|e| e.to_string())?;
    scene_counters(&scene, &scene.desc.settings)
}

/// The twin's counters for a built scene rendered with `settings` (one build serves the
/// dense baseline's steps).
pub fn scene_counters(scene: &crate::scene::load::Scene, settings: &crate::reference::settings::RenderSettings) -> Result<RayCounters, String> {
    let (_, stats) = crate::reference::render::render_cpu(&scene.volumes, &scene.desc.camera, settings).map_err(|e| e.to_string())?;
    Ok(from_frame(&stats))
}

/// Per-ray means of a frame's totals.
pub fn from_frame(stats: &crate::reference::render::FrameStats) -> RayCounters {
    let rays = stats.rays.max(1) as f64;
    RayCounters {
        nodes: stats.nodes_visited as f64 / rays,
        fetches: stats.node_fetches as f64 / rays,
        samples: stats.samples as f64 / rays,
        cap_hits: stats.iteration_cap_hits,
    }
}
