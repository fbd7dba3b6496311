//! `gigavoxels bench`: speed against error (issue 6; method: testing.md, "Speed against
//! error").
//!
//! For every built-in scene, on the GPU pass in headless Bevy apps ([`HeadlessSession`]):
//! 0. **Reference.** gigavoxels at the overview with the scene's settings, converged from
//!    empty pools and then left there. Every later measurement steps its frames alternately
//!    with the reference's, and reports its time relative to the reference as the median of
//!    the frame pairs' ratios ([`Row::relative`]): on a shared or throttled machine (this
//!    one: 2 vCPUs, software Vulkan) the load changes between measurements by 3× and more,
//!    but within a pair it is the same.
//! 1. **Views.** The six published views ([`views`]) in order in a second app, the first from
//!    empty pools, each after the previous (a camera jump). Per view: the cold frames (wall
//!    time while data streams in), frames to converge, traffic per frame, then after a warm-up
//!    the frame time over `frames` frames (median, p95; GPU timestamps of the engine's passes
//!    where the adapter has them, else the synchronised wall time of the frame), the
//!    picture's error against the oracle, and pool bytes in use.
//! 2. **Sweeps** at the overview ([`sweep`]): one knob at a time, the same measurements; the
//!    Pareto front of (relative time, FLIP mean) over the sweep is marked.
//! 3. **Dense baseline** ([`crate::production::dense`]) at the overview: each volume's finest
//!    level that fits the dense budget and one coarser, at steps 2, 1, ½, ¼, in a third app;
//!    the cheapest dense setting at least as accurate (FLIP mean) as gigavoxels' reference
//!    gives the time ratio at equal error.
//! 4. **CPU** renderer (the f32 mirror, from the preload) per view, for comparison.
//!
//! Ground truth is the f64 oracle at `oversample` steps per finest voxel with
//! `supersample²` rays per pixel averaged (the pixel's area, which the LOD's cone stands
//! for); at the overview it is also rendered at half the steps and the difference reported
//! (the oracle's own error). `--quick` (CI) runs every scene and view at a small size with few
//! frames and one dense point, asserts the error budgets ([`check_budgets`]) and only
//! reports times.
//!
//! Every scene runs in the same process ([`bench_all`]), one after the other; the Markdown's
//! memory table reports the process's resident set before and after each scene (and its peak
//! during it), so growth that one scene leaves behind shows there. `--isolate-scenes` runs
//! each scene in a child process instead, for drivers whose memory grows per frame (Mesa
//! 22.3's lavapipe, which `scripts/setup.sh` falls back to: about 5 MB per frame).

pub mod big;
pub mod budgets;
pub mod compaction;
pub mod convergence;
pub mod counters;
pub mod mesh_sdf;
pub mod metrics;
pub mod plot;
pub mod producers;
pub mod references;
pub mod report;
pub mod sweep;
pub mod views;

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use crate::cache::FeedbackMode;
use crate::components::Residency;
use crate::headless::{GpuOptions, HeadlessSession};
use crate::reference::image::Image;
use crate::scene::{DenseDesc, ProducerDesc, SceneDesc, VolumeDesc};
pub use budgets::{BudgetFailure, QUICK_BUDGET, TWIN_MARGIN, check_budgets, matched_floor};
use metrics::{ImageError, image_error, median_p95};
pub use references::{Truth, box_downsample};

/// What a bench run measures.
#[derive(Clone, Debug)]
pub struct BenchConfig {
    pub scenes: Vec<String>,
    /// Image side in pixels.
    pub size: u32,
    /// Frames timed per measurement (after `warmup`).
    pub frames: u32,
    pub warmup: u32,
    /// Oracle steps per finest voxel.
    pub oversample: f64,
    /// Oracle rays per pixel and axis (box-filtered: the pixel's area, not its centre).
    pub supersample: u32,
    /// Most frames a streaming render may take to converge.
    pub max_frames: u32,
    /// GPU bytes the dense baseline may use for all of a scene's volumes.
    pub dense_budget: u64,
    /// CI mode: views and one dense point only, budgets asserted.
    pub quick: bool,
    pub out: PathBuf,
}

/// The scenes a bench runs by default (`--scenes` names any built-in): the six of the
/// speed-against-error study. The paper's scenes (`scan`, `bunny`, `cumulus`) are left out
/// of the default run for now: on llvmpipe their oracles take 10–40 s per view and the
/// bunny's deep-zoom view needs ~100 frames of ~2 s to converge, which the CI's quick bench
/// cannot afford; their GPU pictures are tested against the CPU renderer instead.
pub const SCENES: &[&str] = &["default", "sphere", "slab", "menger", "cloud", "brain"];

impl BenchConfig {
    /// The full bench.
    pub fn full(out: PathBuf) -> Self {
        BenchConfig {
            scenes: SCENES.iter().map(|s| s.to_string()).collect(),
            size: 128,
            frames: 30,
            warmup: 5,
            oversample: 4.0,
            supersample: 3,
            max_frames: 200,
            dense_budget: 512 << 20,
            quick: false,
            out,
        }
    }

    /// The big group ([`big`]): 256², the overview, few frames, an area reference of 2² rays
    /// at one step per finest voxel (the analytic fields of 2048^3 scenes are costly).
    pub fn big(out: PathBuf) -> Self {
        BenchConfig {
            scenes: big::BIG_SCENES.iter().map(|s| s.to_string()).collect(),
            size: 256,
            frames: 5,
            warmup: 2,
            oversample: 1.0,
            supersample: 2,
            ..Self::full(out)
        }
    }

    /// The CI subset: every scene and view, small, few frames, one dense point.
    pub fn quick(out: PathBuf) -> Self {
        BenchConfig { size: 96, frames: 3, warmup: 2, oversample: 2.0, supersample: 3, dense_budget: 64 << 20, quick: true, ..Self::full(out) }
    }
}

/// One measurement: a renderer at one view and setting.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct Row {
    pub scene: String,
    /// `gigavoxels`, `dense` or `cpu`.
    pub renderer: String,
    pub view: String,
    pub knob: String,
    pub value: String,
    pub adapter: String,
    pub width: u32,
    pub height: u32,
    pub frames_measured: u32,
    pub wall_median_ms: f64,
    pub wall_p95_ms: f64,
    /// GPU time of the engine's passes (timestamp queries); NaN where the adapter has none.
    pub gpu_median_ms: f64,
    pub gpu_p95_ms: f64,
    /// The feedback compaction's part of `gpu_median_ms` (its own timestamp span); NaN
    /// where the adapter has none or nothing streams.
    pub compact_median_ms: f64,
    /// Median wall time of the frames before convergence (data streaming in).
    pub cold_median_ms: f64,
    /// Frames until the rays stopped asking (streaming), after this row's change.
    pub frames_to_converge: Option<u32>,
    pub converged: bool,
    pub upload_bytes_per_frame: f64,
    pub readback_bytes_per_frame: f64,
    /// Bricks produced while converging.
    pub bricks_produced: u64,
    pub bricks_resident: u64,
    /// Resident bricks the final frame's rays used.
    pub bricks_used: u64,
    pub pool_bytes_in_use: u64,
    pub pool_bytes_allocated: u64,
    /// A dense RGBA16F volume at every volume's finest level.
    pub dense_finest_bytes: u64,
    /// Error against the *area* reference (the pixel's area, [`references`]).
    pub error: ImageError,
    /// Error against the *matched* reference (the pixel centre, the finest voxels).
    pub matched: ImageError,
    /// The reference session's time (the overview at the scene's settings) over the same,
    /// interleaved frames; NaN when not paired.
    pub paired_ms: f64,
    /// Median over the interleaved frame pairs of (this row's time / the reference's); NaN
    /// when not paired.
    pub relative_time: f64,
    /// On the Pareto front of this scene's sweep (relative time, FLIP mean).
    pub pareto: bool,
    /// CPU rows: FLIP mean of the GPU's picture at the same view against the CPU twin's (this
    /// renderer with the bricks rounded through f16, as the atlas holds them) — a check on the
    /// pictures, both ways at once, not on their errors.
    pub twin_flip: Option<f64>,
    /// Per-ray work at this row's view and settings, counted by the CPU twin (gigavoxels and
    /// CPU rows; the dense march has no twin).
    pub counters: Option<counters::RayCounters>,
}

impl Row {
    /// A row of `scene` at `size`² for `[renderer, view, knob]` = `value`, nothing measured
    /// yet (times NaN).
    fn new(scene: &str, size: u32, dense_finest_bytes: u64, [renderer, view, knob]: [&str; 3], value: String) -> Row {
        Row {
            scene: scene.to_string(),
            renderer: renderer.into(),
            view: view.into(),
            knob: knob.into(),
            value,
            width: size,
            height: size,
            dense_finest_bytes,
            gpu_median_ms: f64::NAN,
            gpu_p95_ms: f64::NAN,
            compact_median_ms: f64::NAN,
            paired_ms: f64::NAN,
            relative_time: f64::NAN,
            ..Row::default()
        }
    }

    /// The time the comparisons use: GPU timestamps where present, else wall time.
    pub fn time_ms(&self) -> f64 {
        if self.gpu_median_ms.is_finite() { self.gpu_median_ms } else { self.wall_median_ms }
    }
    /// Time relative to the reference measured in the same frames (1 = the scene's baseline);
    /// immune to the machine's load changing between measurements.
    pub fn relative(&self) -> f64 {
        self.relative_time
    }
    /// Which clock [`Row::time_ms`] read.
    pub fn clock(&self) -> &'static str {
        if self.gpu_median_ms.is_finite() { "gpu" } else { "wall" }
    }
}

/// Everything measured for one scene.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct SceneResult {
    pub scene: String,
    pub rows: Vec<Row>,
    /// RMSE between the overview's oracle at `oversample` and at half of it.
    pub oracle_self_rmse: f64,
    /// The area reference's own convergence at the overview: FLIP mean of `supersample`
    /// against `2·supersample` rays per axis (full mode; `None` in quick mode).
    pub area_self_flip: Option<f64>,
    /// Per view, the matched reference's FLIP mean against the area one: how far the
    /// producer's finest voxels, integrated exactly, are from the analytic field's pixel
    /// areas. Where it exceeds a gate, no LOD of those voxels is sure to reach the gate.
    pub matched_vs_area: Vec<(String, f64)>,
    /// The process's resident set before and after the scene ([`bench_all`]), and its peak
    /// during the scene where the kernel lets it be reset; bytes, 0 where unknown. All
    /// scenes run in one process: after − before is what the scene left behind.
    pub rss_before: u64,
    pub rss_after: u64,
    pub rss_peak: Option<u64>,
}

fn scene_dir() -> PathBuf {
    PathBuf::from(".")
}

/// Bytes of a dense RGBA16F volume at each volume's finest level.
fn dense_finest_bytes(desc: &SceneDesc) -> Result<u64, String> {
    let mut total = 0u64;
    for v in &desc.volumes {
        let (p, _) = crate::scene::load::make_producer(&v.producer, &scene_dir()).map_err(|e| e.to_string())?;
        let info = p.info();
        total = total.saturating_add(info.voxels_per_axis(info.max_level).saturating_pow(3).saturating_mul(8));
    }
    Ok(total)
}

/// The error against a reference not made (NaN: the report shows a dash).
const NO_ERROR: ImageError = ImageError { rmse: f64::NAN, max: f64::NAN, psnr: f64::NAN, flip_mean: f64::NAN, flip_p95: f64::NAN };

/// Measures one converged setting of a session: converge, capture, warm up, time. With
/// `paired` (the reference session, converged at the overview's baseline) the two are
/// stepped alternately frame by frame, so both see the same machine load; the row keeps the
/// reference's median of those frames in `paired_ms`.
fn measure(
    session: &mut HeadlessSession,
    cfg: &BenchConfig,
    area: &Image,
    matched: Option<&Image>,
    row: &mut Row,
    mut paired: Option<&mut HeadlessSession>,
) -> Result<Image, String> {
    let before = session.stream.len();
    let conv = session.converge(cfg.max_frames).map_err(|e| e.to_string())?;
    let frames = &session.stream[before..];
    let n = frames.len().max(1) as f64;
    row.upload_bytes_per_frame = frames.iter().map(|f| f.upload_bytes as f64).sum::<f64>() / n;
    row.readback_bytes_per_frame = frames.iter().map(|f| f.readback_bytes as f64).sum::<f64>() / n;
    row.bricks_produced = frames.iter().map(|f| f.produced as u64).sum();
    row.cold_median_ms = median_p95(&conv.wall_ms).0;
    let streaming = !session.stream.is_empty();
    row.converged = !streaming || conv.converged_at.is_some();
    row.frames_to_converge = streaming.then_some(conv.frames);
    let image = session.capture().map_err(|e| e.to_string())?;
    for _ in 0..cfg.warmup {
        session.step().map_err(|e| e.to_string())?;
        if let Some(p) = paired.as_deref_mut() {
            p.step().map_err(|e| e.to_string())?;
        }
    }
    let (mut wall, mut gpu, mut compact, mut pwall, mut pgpu) = (Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for _ in 0..cfg.frames {
        let s = session.step().map_err(|e| e.to_string())?;
        wall.push(s.wall_ms);
        gpu.extend(s.gpu_ms);
        compact.extend(s.compact_ms.filter(|_| streaming));
        if let Some(p) = paired.as_deref_mut() {
            let s = p.step().map_err(|e| e.to_string())?;
            pwall.push(s.wall_ms);
            pgpu.extend(s.gpu_ms);
        }
    }
    row.frames_measured = cfg.frames;
    (row.wall_median_ms, row.wall_p95_ms) = median_p95(&wall);
    (row.gpu_median_ms, row.gpu_p95_ms) = median_p95(&gpu);
    row.compact_median_ms = median_p95(&compact).0;
    if paired.is_some() {
        // The same clock as the row's time; the ratio is the median of frame-pair ratios
        // (the i-th GPU times of both arrive equally late), so load shared by a pair cancels.
        let (mine, theirs) = if row.gpu_median_ms.is_finite() && !pgpu.is_empty() { (&gpu, &pgpu) } else { (&wall, &pwall) };
        row.paired_ms = median_p95(theirs).0;
        let ratios: Vec<f64> = mine.iter().zip(theirs.iter()).map(|(a, b)| a / b).collect();
        row.relative_time = median_p95(&ratios).0;
    }
    let pools = session.pool_use();
    row.bricks_resident = pools.iter().map(|p| p.bricks as u64).sum();
    row.bricks_used = pools.iter().map(|p| p.bricks_used as u64).sum();
    row.pool_bytes_in_use = pools.iter().map(|p| p.bytes_in_use).sum();
    row.pool_bytes_allocated = pools.iter().map(|p| p.bytes_allocated).sum();
    row.adapter = session.adapter.clone();
    row.error = image_error(area, &image);
    row.matched = matched.map_or(NO_ERROR, |m| image_error(m, &image));
    Ok(image)
}

/// Each volume's deepest level whose dense lattice fits `budget / volumes` bytes (and one
/// 3D-texture brick), minus `coarser`.
fn dense_volumes(desc: &SceneDesc, budget: u64, coarser: u32) -> Result<Vec<VolumeDesc>, String> {
    let share = budget / desc.volumes.len().max(1) as u64;
    let mut out = Vec::new();
    for v in &desc.volumes {
        let (p, _) = crate::scene::load::make_producer(&v.producer, &scene_dir()).map_err(|e| e.to_string())?;
        let info = p.info();
        let fits = |l: u32| {
            let side = info.voxels_per_axis(l);
            side <= crate::production::dense::MAX_DENSE_SIDE && (side + 2).pow(3) * 8 <= share
        };
        let level = (0..=info.max_level).rev().find(|&l| fits(l)).ok_or_else(|| format!("no dense level of {} fits {share} bytes", p.name()))?;
        let level = level.saturating_sub(coarser);
        out.push(VolumeDesc { producer: ProducerDesc::Dense(DenseDesc { of: Box::new(v.producer.clone()), level }), ..v.clone() });
    }
    Ok(out)
}

/// Prints a Markdown `table` and writes it to `out` if given.
fn print_table(table: &str, out: Option<&std::path::Path>) -> Result<(), String> {
    print!("{table}");
    match out {
        Some(path) => std::fs::write(path, table).map_err(|e| format!("{}: {e}", path.display())),
        None => Ok(()),
    }
}

fn new_session(desc: &SceneDesc, residency: Residency) -> Result<HeadlessSession, String> {
    let opts = GpuOptions { residency, feedback: FeedbackMode::UsageStamps, ..GpuOptions::default() };
    HeadlessSession::new(desc, &opts, |_| {}).map_err(|e| e.to_string())
}

/// Runs [`bench_scene`] for every scene of `cfg` in this process, one after the other (each
/// scene's sessions are dropped before the next starts), recording the process's resident set
/// around each; `log` gets a line per measurement and one per scene's memory.
pub fn bench_all(cfg: &BenchConfig, log: &mut dyn FnMut(&str)) -> Result<Vec<SceneResult>, String> {
    let mut results = Vec::new();
    for name in &cfg.scenes {
        let before = metrics::rss_bytes().unwrap_or(0);
        let peak_reset = metrics::reset_peak_rss();
        let t = std::time::Instant::now();
        let mut result = bench_scene(name, cfg, log)?;
        result.rss_before = before;
        result.rss_after = metrics::rss_bytes().unwrap_or(0);
        result.rss_peak = metrics::peak_rss_bytes().filter(|_| peak_reset);
        let mib = |b: u64| b as f64 / (1u64 << 20) as f64;
        log(&format!(
            "{name}: {:.1} s; process RSS {:.0} MiB before, {:.0} MiB after ({:+.0} MiB), peak {}",
            t.elapsed().as_secs_f64(),
            mib(result.rss_before),
            mib(result.rss_after),
            mib(result.rss_after) - mib(result.rss_before),
            result.rss_peak.map_or("unknown".into(), |p| format!("{:.0} MiB", mib(p)))
        ));
        results.push(result);
    }
    Ok(results)
}

/// Runs the bench for one scene; `log` gets a line per measurement.
pub fn bench_scene(name: &str, cfg: &BenchConfig, log: &mut dyn FnMut(&str)) -> Result<SceneResult, String> {
    let (mut desc, _) = crate::scene::load::read_scene(name).map_err(|e| e.to_string())?;
    desc.settings.width = cfg.size;
    desc.settings.height = cfg.size;
    let views = views::scene_views(&desc, &scene_dir()).map_err(|e| format!("scene {name}: {e}"))?;
    let dense_finest = dense_finest_bytes(&desc)?;
    let mut result = SceneResult { scene: name.to_string(), ..Default::default() };
    let base_row = |renderer: &str, view: &str, knob: &str, value: String| Row::new(name, cfg.size, dense_finest, [renderer, view, knob], value);

    // Ground truth per view.
    let mut truth = Vec::new();
    for v in &views {
        let t = std::time::Instant::now();
        let (t_, cached) = references::truth(&v.apply(&desc), cfg.oversample, cfg.supersample)?;
        result.matched_vs_area.push((v.name.to_string(), metrics::flip(&t_.area, &t_.matched).0));
        truth.push(t_);
        log(&format!("{name}/{}: references in {:.1} s{}", v.name, t.elapsed().as_secs_f64(), if cached { " (cached)" } else { "" }));
    }
    let (half, _) = references::area(&views[0].apply(&desc), cfg.oversample / 2.0, cfg.supersample)?;
    result.oracle_self_rmse = half.srgb_error(&truth[0].area).0;
    if !cfg.quick {
        let (double, _) = references::area(&views[0].apply(&desc), cfg.oversample, 2 * cfg.supersample)?;
        result.area_self_flip = Some(metrics::flip(&double, &truth[0].area).0);
    }
    let dir = cfg.out.join(name);
    std::fs::create_dir_all(&dir).map_err(|e| format!("cannot create {}: {e}", dir.display()))?;

    // The reference: gigavoxels at the overview with the scene's settings, converged from
    // empty pools, then kept there; every later measurement interleaves its frames with it.
    let overview = views[0].apply(&desc);
    let mut reference_session = new_session(&overview, Residency::Streaming(desc.streaming))?;
    let mut row = base_row("gigavoxels", "overview", "reference", "scene".into());
    measure(&mut reference_session, cfg, &truth[0].area, Some(&truth[0].matched), &mut row, None)?;
    log(&describe(&row));
    result.rows.push(row);

    // gigavoxels over the views (the first again from empty pools), then the sweeps at the overview.
    let mut session = new_session(&overview, Residency::Streaming(desc.streaming))?;
    let mut offset = views[0].offset;
    let mut gpu_images = Vec::new();
    for (v, reference) in views.iter().zip(&truth) {
        let d = v.apply(&desc);
        if v.offset != offset {
            session.set_volumes(&d.volumes);
            offset = v.offset;
        }
        session.set_view(&d.camera, &d.settings, FeedbackMode::UsageStamps);
        let mut row = base_row("gigavoxels", v.name, "baseline", "scene".into());
        let image = measure(&mut session, cfg, &reference.area, Some(&reference.matched), &mut row, Some(&mut reference_session))?;
        image.save_png(&dir.join(format!("{}.png", v.name))).map_err(|e| e.to_string())?;
        gpu_images.push(image);
        reference.area.save_png(&dir.join(format!("{}-oracle.png", v.name))).map_err(|e| e.to_string())?;
        reference.matched.save_png(&dir.join(format!("{}-matched.png", v.name))).map_err(|e| e.to_string())?;
        log(&describe(&row));
        result.rows.push(row);
    }
    if offset != views[0].offset {
        session.set_volumes(&overview.volumes);
    }
    if !cfg.quick {
        let mut volumes_changed = false;
        for point in sweep::sweep(&overview).into_iter().skip(1) {
            if point.new_volumes || volumes_changed {
                session.set_streaming(point.desc.streaming);
                session.set_volumes(&point.desc.volumes);
            }
            volumes_changed = point.new_volumes;
            session.set_view(&point.desc.camera, &point.desc.settings, point.feedback);
            let mut row = base_row("gigavoxels", "overview", point.knob, point.value.clone());
            measure(&mut session, cfg, &truth[0].area, Some(&truth[0].matched), &mut row, Some(&mut reference_session))?;
            row.counters = Some(counters::twin_counters(&point.desc)?);
            log(&describe(&row));
            result.rows.push(row);
        }
    }
    drop(session);

    // The dense baseline at the overview.
    let (levels, steps): (&[u32], &[f32]) = if cfg.quick { (&[0], &[1.0]) } else { (&[0, 1], &[2.0, 1.0, 0.5, 0.25]) };
    let mut dense = None::<HeadlessSession>;
    for &coarser in levels {
        let mut d = overview.clone();
        d.volumes = dense_volumes(&overview, cfg.dense_budget, coarser)?;
        let label: Vec<String> = d
            .volumes
            .iter()
            .map(|v| match &v.producer {
                ProducerDesc::Dense(x) => format!("L{}", x.level),
                _ => String::new(),
            })
            .collect();
        match dense.as_mut() {
            Some(s) => s.set_volumes(&d.volumes),
            None => dense = Some(new_session(&d, Residency::Preload)?),
        }
        let s = dense.as_mut().expect("the dense session was just made");
        let dense_pool_bytes = d.volumes.iter().map(dense_bytes).sum::<Result<u64, String>>()?;
        // The dense march is the same traversal on one brick: the twin counts its samples
        // (one build of the lattice for every step).
        let twin = crate::scene::load::build_scene(d.clone(), &scene_dir()).map_err(|e| e.to_string())?;
        for &step in steps {
            let mut ds = d.settings;
            ds.step = step;
            s.set_view(&d.camera, &ds, FeedbackMode::UsageStamps);
            let mut row = base_row("dense", "overview", "step", format!("{step} @ {}", label.join(",")));
            measure(s, cfg, &truth[0].area, Some(&truth[0].matched), &mut row, Some(&mut reference_session))?;
            row.pool_bytes_in_use = dense_pool_bytes;
            row.pool_bytes_allocated = row.pool_bytes_in_use;
            row.counters = Some(counters::scene_counters(&twin, &ds)?);
            log(&describe(&row));
            result.rows.push(row);
        }
    }
    drop(dense);
    drop(reference_session);

    // The CPU mirror per view (from the preload), for comparison.
    for ((v, reference), gpu) in views.iter().zip(&truth).zip(&gpu_images) {
        let d = v.apply(&desc);
        let scene = crate::scene::load::build_scene(d, &scene_dir()).map_err(|e| e.to_string())?;
        let (image, stats) = crate::reference::render::render_cpu(&scene.volumes, &scene.desc.camera, &scene.desc.settings).map_err(|e| e.to_string())?;
        let mut row = base_row("cpu", v.name, "baseline", "scene".into());
        row.adapter = format!("CPU, {} threads", stats.threads);
        row.wall_median_ms = stats.time_ms;
        row.wall_p95_ms = stats.time_ms;
        row.frames_measured = 1;
        row.converged = true;
        row.error = image_error(&reference.area, &image);
        row.matched = image_error(&reference.matched, &image);
        // The twin of the GPU frame reads the bricks through f16, as the atlas holds them.
        let twin: Vec<_> = scene.volumes.iter().map(|v| v.clone().with_gpu_bricks()).collect();
        let (twin, _) = crate::reference::render::render_cpu(&twin, &scene.desc.camera, &scene.desc.settings).map_err(|e| e.to_string())?;
        row.twin_flip = Some(metrics::flip(&twin, gpu).0);
        row.counters = Some(counters::from_frame(&stats));
        // The gigavoxels rows at this view and the scene's settings (the reference at the
        // overview, each view's baseline) run the same traversal: the twin's counts are theirs.
        for g in result.rows.iter_mut().filter(|g| g.renderer == "gigavoxels" && g.view == v.name && (g.knob == "baseline" || g.knob == "reference")) {
            g.counters = row.counters;
        }
        log(&describe(&row));
        result.rows.push(row);
    }
    mark_pareto(&mut result.rows);
    Ok(result)
}

/// GPU bytes of a dense volume's one brick (RGBA16F with its apron).
/// Read from the wrapped producer's lattice size: building the dense lattice itself would
/// produce every brick of its level just to measure it.
fn dense_bytes(v: &VolumeDesc) -> Result<u64, String> {
    let ProducerDesc::Dense(d) = &v.producer else { return Err("dense_bytes of a volume that is not dense".into()) };
    let (inner, _) = crate::scene::load::make_producer(&d.of, &scene_dir()).map_err(|e| e.to_string())?;
    let side = inner.info().voxels_per_axis(d.level) + 2 * crate::structure::APRON as u64;
    Ok(side.pow(3) * 8)
}

/// Marks the Pareto front of the gigavoxels overview rows (baseline and sweeps).
fn mark_pareto(rows: &mut [Row]) {
    let idx: Vec<usize> = (0..rows.len()).filter(|&i| rows[i].renderer == "gigavoxels" && rows[i].view == "overview" && rows[i].knob != "reference").collect();
    let points: Vec<(f64, f64)> = idx.iter().map(|&i| (rows[i].relative(), rows[i].error.flip_mean)).collect();
    for k in metrics::pareto_front(&points) {
        rows[idx[k]].pareto = true;
    }
}

fn describe(r: &Row) -> String {
    format!(
        "{}/{} {} {}={}: {:.2} ms ({}, ×{:.2} of the reference), area FLIP {:.4}/{:.4}, PSNR {:.1} dB; matched FLIP {:.4}, PSNR {:.1} dB; {} frames to converge, {} bricks resident",
        r.scene,
        r.view,
        r.renderer,
        r.knob,
        r.value,
        r.time_ms(),
        r.clock(),
        r.relative(),
        r.error.flip_mean,
        r.error.flip_p95,
        r.error.psnr,
        r.matched.flip_mean,
        r.matched.psnr,
        r.frames_to_converge.map_or("-".into(), |f| f.to_string()),
        r.bricks_resident
    )
}
