//! `gigavoxels bench-compaction`: the feedback compaction's GPU time against the size of the
//! pools, at a fixed view (issue 15). The compaction (`shaders/compact.wgsl`) visits the
//! super-blocks of the stamp arrays, then only the blocks and entries the rays marked
//! (`shaders/gv/marks.wgsl`), so at a fixed view its time should stay flat while the pools
//! grow; a kernel that walks the pools grows with them. Every pool size gets its own session
//! of the same scene and view; after each has converged, their frames are stepped in turn,
//! so a load change of the machine falls on all of them. GPU timestamps (the engine's
//! `compact` span); each figure is the median over the frames.

use crate::cache::FeedbackMode;
use crate::components::Residency;
use crate::headless::{GpuOptions, HeadlessSession};
use crate::scene::builtin;
use crate::structure::TreeLimits;

use super::metrics::median_p95;

/// One pool size's measurement.
#[derive(Clone, Debug)]
pub struct CompactionSpeed {
    pub adapter: String,
    pub tiles: u32,
    pub slots: u32,
    /// Stamp entries the pools hold (requests, one per node, then tiles, then slots).
    pub entries: u64,
    /// Tiles resident and bricks the last frame used, once converged.
    pub tiles_resident: u32,
    pub bricks_used: u32,
    pub compact_ms: f64,
    pub frame_ms: f64,
}

/// The compaction's time in pools of `tiles` node tiles each (and a quarter as many brick
/// slots), `scene` at `size`², `frames` interleaved frames after convergence.
pub fn measure(scene: &str, size: u32, tiles: &[u32], frames: u32) -> Result<Vec<CompactionSpeed>, String> {
    let mut base = builtin::scene(scene).ok_or_else(|| format!("no built-in scene {scene:?} (one of {})", builtin::NAMES.join(", ")))?;
    base.settings.width = size;
    base.settings.height = size;
    let mut sessions = Vec::new();
    for &t in tiles {
        let mut desc = base.clone();
        desc.streaming.pool = TreeLimits { node_tiles: t, brick_slots: (t / 4).max(64) };
        for v in &mut desc.volumes {
            v.pool = None;
        }
        let opts = GpuOptions { residency: Residency::Streaming(desc.streaming), feedback: FeedbackMode::UsageStamps, ..GpuOptions::default() };
        let mut session = HeadlessSession::new(&desc, &opts, |_| {}).map_err(|e| e.to_string())?;
        let conv = session.converge(400).map_err(|e| e.to_string())?;
        if conv.converged_at.is_none() {
            return Err(format!("{scene} with {t} tiles did not converge in {} frames", conv.frames));
        }
        sessions.push((t, desc.streaming.pool.brick_slots, session));
    }
    let mut times: Vec<(Vec<f64>, Vec<f64>)> = vec![(Vec::new(), Vec::new()); sessions.len()];
    for _ in 0..frames {
        for ((_, _, s), (compact, frame)) in sessions.iter_mut().zip(&mut times) {
            let sample = s.step().map_err(|e| e.to_string())?;
            compact.extend(sample.compact_ms);
            frame.extend(sample.gpu_ms);
        }
    }
    // One stamp per node (requests), per tile and per slot, in every volume's pools.
    let mut per_tile = 0u64;
    for v in &base.volumes {
        let (p, _) = crate::scene::load::make_producer(&v.producer, &super::scene_dir()).map_err(|e| e.to_string())?;
        per_tile += p.info().n.pow(3) as u64 + 1;
    }
    let mut out = Vec::new();
    for ((t, slots, s), (compact, frame)) in sessions.iter_mut().zip(&times) {
        let pools = s.pool_use();
        out.push(CompactionSpeed {
            adapter: s.adapter.clone(),
            tiles: *t,
            slots: *slots,
            entries: *t as u64 * per_tile + *slots as u64 * base.volumes.len() as u64,
            tiles_resident: pools.iter().map(|p| p.tiles).sum(),
            bricks_used: pools.iter().map(|p| p.bricks_used).sum(),
            compact_ms: median_p95(compact).0,
            frame_ms: median_p95(frame).0,
        });
    }
    Ok(out)
}

/// A Markdown table of `rows`, the adapter named.
pub fn markdown(scene: &str, size: u32, frames: u32, rows: &[CompactionSpeed]) -> String {
    let adapter = rows.first().map_or("?", |r| r.adapter.as_str());
    let mut s = format!(
        "Feedback compaction against pool size: `{scene}` at its overview, {size}², [{adapter}], median of {frames} interleaved frames (GPU timestamps).\n\n\
         | node tiles | brick slots | stamp entries | tiles resident | bricks used | compaction ms | frame ms |\n|---|---|---|---|---|---|---|\n"
    );
    for r in rows {
        s += &format!("| {} | {} | {} | {} | {} | {:.2} | {:.2} |\n", r.tiles, r.slots, r.entries, r.tiles_resident, r.bricks_used, r.compact_ms, r.frame_ms);
    }
    s
}

/// `gigavoxels bench-compaction`: measures, prints the table and writes it to `out`.
pub fn run(scene: &str, size: u32, tiles: &[u32], frames: u32, out: Option<&std::path::Path>) -> Result<(), String> {
    super::print_table(&markdown(scene, size, frames, &measure(scene, size, tiles, frames)?), out)
}
