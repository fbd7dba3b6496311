//! `gigavoxels bench --big`: the regime of the paper's claims (issue 15, item 4; paper §7).
//!
//! The six small scenes of [`super::SCENES`] all fit the dense budget at their finest level,
//! so there the engine's memory advantage never turns into time. The big group's finest
//! levels do not fit: the scan tiled 8×8×8 (2048^3, §7 Example 1), the bunny's shell
//! (1024^3, Example 3), the cumulus (2048^3, Example 4) and a Menger sponge of depth 6
//! (19683^3, Example 2). Per scene, at 256², at two of the bench's views ([`super::views`]):
//! the `overview` (the whole volume: a dense lattice of about one voxel per pixel already
//! fits) and `deep_zoom` (FOV 4°: the finest voxels cover pixels, where a dense lattice that
//! fits is far too coarse, the regime of the paper's claims), the second after the first (a
//! camera jump):
//!
//! 1. **Reference**: the area reference ([`super::references::area`]: the analytic field,
//!    `supersample²` rays per pixel, `oversample` steps per finest voxel), cached on disk.
//!    The matched reference (the finest lattice) is not made here: its lattice cache would
//!    hold every brick the rays cross at 1024^3–2048^3, tens of GiB.
//! 2. **gigavoxels** streams from empty pools to convergence. The bytes its pools hold for
//!    the view (node tiles and bricks in use) are the *equal memory* budget: the pools it
//!    allocates are a setting (the default 2048 slots hold 614 MiB of the cumulus' M = 32
//!    bricks), what it needs is what the view uses; both are in the table.
//! 3. **Dense** at two budgets: that equal memory, and the finest level that fits 512 MiB
//!    (`dense_budget`), each at steps 1 and ½ of the scene's. Every dense frame is paired
//!    with a gigavoxels frame ([`super::measure`]), so `relative_time` is dense ÷ gigavoxels
//!    per pair, immune to the machine's load.
//!
//! 4. **gigavoxels at a coarser LOD** (`lod_bias` × 4), paired with the last dense setting
//!    (512 MiB, the finer step): where no dense lattice that fits is as accurate as the
//!    engine, this is the engine traded down in error for time, against dense.
//!
//! The report ([`markdown`]) gives *time at equal error* (the cheapest dense row at least as
//! accurate as gigavoxels, FLIP mean against the area reference; the paper's claim is that
//! it is ≥ 3× slower) and *error at equal memory* (the best dense row within gigavoxels'
//! pool bytes).

use std::fmt::Write as _;

use super::{BenchConfig, Row, SceneResult, dense_bytes, dense_volumes, describe, measure, new_session, report};
use crate::cache::FeedbackMode;
use crate::components::Residency;
use crate::production::menger::Menger;
use crate::scene::{ProducerDesc, SceneDesc};

/// The big group's scenes, as `--scenes` names them with `--big`.
pub const BIG_SCENES: &[&str] = &["scan2048", "bunny", "cumulus", "menger6"];

/// A big scene by name: built-in scenes grown to where their finest level does not fit.
pub fn big_scene(name: &str) -> Option<SceneDesc> {
    let builtin = crate::scene::builtin::scene;
    match name {
        "scan2048" => {
            let mut s = builtin("scan")?;
            let ProducerDesc::File(f) = &mut s.volumes[0].producer else { return None };
            // The brain's 256^3 (padded) tiled 8×8×8: the paper's own tiling.
            f.tiling = 8;
            // At 256² the overview's rays ask for more than the default 2048 bricks (2041
            // resident there, pools full): 8192 slots of M = 16, 365 MiB.
            s.streaming.pool.brick_slots = 8192;
            Some(s)
        }
        "bunny" => {
            let mut s = builtin(name)?;
            // The built-in's 4096 slots are full at the 256² overview (4096 resident).
            s.streaming.pool.brick_slots = 8192;
            Some(s)
        }
        "cumulus" => builtin(name),
        "menger6" => {
            let mut s = builtin("menger")?;
            s.volumes[0].producer = ProducerDesc::Menger(Menger { max_level: 6, ..Menger::default() });
            Some(s)
        }
        _ => None,
    }
}

/// Dense step factors of the scene's step.
const STEPS: [f32; 2] = [1.0, 0.5];

/// The LOD bias factor of the coarser gigavoxels row (voxels up to 4 pixels wide: two tree
/// levels coarser for N = 2).
const COARSE_LOD: f32 = 4.0;

/// The views measured, by their names in [`super::views`].
const VIEWS: [&str; 2] = ["overview", "deep_zoom"];

/// Runs the big group's scene `name`; `log` gets a line per measurement.
pub fn bench_big_scene(name: &str, cfg: &BenchConfig, log: &mut dyn FnMut(&str)) -> Result<SceneResult, String> {
    let mut desc = big_scene(name).ok_or_else(|| format!("unknown big scene `{name}` (big: {})", BIG_SCENES.join(", ")))?;
    desc.settings.width = cfg.size;
    desc.settings.height = cfg.size;
    let dense_finest = super::dense_finest_bytes(&desc)?;
    let views: Vec<_> = super::views::scene_views(&desc, &super::scene_dir())?.into_iter().filter(|v| VIEWS.contains(&v.name)).collect();
    let base_row = |renderer: &str, view: &str, knob: &str, value: String| Row::new(name, cfg.size, dense_finest, [renderer, view, knob], value);
    let dir = cfg.out.join("big").join(name);
    std::fs::create_dir_all(&dir).map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
    let mut result = SceneResult { scene: name.to_string(), ..Default::default() };
    let mut engine = new_session(&views[0].apply(&desc), Residency::Streaming(desc.streaming))?;
    let mut dense = None::<crate::headless::HeadlessSession>;
    for view in &views {
        let d = view.apply(&desc);
        let mut last_dense = None::<String>;
        let v = view.name;
        let t = std::time::Instant::now();
        let (area, cached) = super::references::area(&d, cfg.oversample, cfg.supersample)?;
        log(&format!("{name}/{v}: area reference in {:.1} s{}", t.elapsed().as_secs_f64(), if cached { " (cached)" } else { "" }));
        area.save_png(&dir.join(format!("{v}-oracle.png"))).map_err(|e| e.to_string())?;

        engine.set_view(&d.camera, &d.settings, FeedbackMode::UsageStamps);
        let mut row = base_row("gigavoxels", v, "baseline", "scene".into());
        let image = measure(&mut engine, cfg, &area, None, &mut row, None)?;
        image.save_png(&dir.join(format!("{v}.png"))).map_err(|e| e.to_string())?;
        log(&describe(&row));
        let equal_memory = row.pool_bytes_in_use;
        result.rows.push(row);

        for (budget_name, budget) in [("equal memory", equal_memory), ("512 MiB", cfg.dense_budget)] {
            let mut dd = d.clone();
            dd.volumes = match dense_volumes(&d, budget, 0) {
                Ok(v) => v,
                Err(e) => {
                    log(&format!("{name}/{v}: no dense level at {budget_name}: {e}"));
                    continue;
                }
            };
            let level = match &dd.volumes[0].producer {
                ProducerDesc::Dense(x) => x.level,
                _ => unreachable!("dense_volumes makes dense volumes"),
            };
            match dense.as_mut() {
                Some(s) => s.set_volumes(&dd.volumes),
                None => dense = Some(new_session(&dd, Residency::Preload)?),
            }
            let s = dense.as_mut().expect("the dense session was just made");
            let bytes = dd.volumes.iter().map(dense_bytes).sum::<Result<u64, String>>()?;
            for f in STEPS {
                let mut ds = dd.settings;
                ds.step = desc.settings.step * f;
                s.set_view(&dd.camera, &ds, FeedbackMode::UsageStamps);
                let mut row = base_row("dense", v, budget_name, format!("L{level} step {}", ds.step));
                let image = measure(s, cfg, &area, None, &mut row, Some(&mut engine))?;
                image.save_png(&dir.join(format!("{v}-dense-L{level}-step{}.png", ds.step))).map_err(|e| e.to_string())?;
                (row.pool_bytes_in_use, row.pool_bytes_allocated) = (bytes, bytes);
                log(&describe(&row));
                last_dense = Some(row.value.clone());
                result.rows.push(row);
            }
        }
        // gigavoxels with a coarser LOD, paired with the last dense setting (the 512 MiB
        // level at the finer step): its time ÷ that dense march's, at its own error.
        if let (Some(s), Some(label)) = (dense.as_mut(), last_dense.take()) {
            let mut coarse = d.settings;
            coarse.lod_bias *= COARSE_LOD;
            engine.set_view(&d.camera, &coarse, FeedbackMode::UsageStamps);
            let mut row = base_row("gigavoxels", v, "lod_bias", format!("{} (× = ÷ dense 512 MiB {label})", coarse.lod_bias));
            let image = measure(&mut engine, cfg, &area, None, &mut row, Some(s))?;
            image.save_png(&dir.join(format!("{v}-lod_bias{}.png", coarse.lod_bias))).map_err(|e| e.to_string())?;
            log(&describe(&row));
            result.rows.push(row);
        }
    }
    Ok(result)
}

/// Runs every scene of `cfg.scenes` (big names) and writes `big.md` and `big.csv` to `cfg.out`.
pub fn run(cfg: &BenchConfig, adapter: &str, log: &mut dyn FnMut(&str)) -> Result<Vec<SceneResult>, String> {
    let mut results = Vec::new();
    for name in &cfg.scenes {
        let t = std::time::Instant::now();
        results.push(bench_big_scene(name, cfg, log)?);
        log(&format!("{name}: {:.1} s", t.elapsed().as_secs_f64()));
    }
    std::fs::create_dir_all(&cfg.out).map_err(|e| format!("cannot create {}: {e}", cfg.out.display()))?;
    let write = |file: &str, text: String| std::fs::write(cfg.out.join(file), text).map_err(|e| format!("cannot write {file}: {e}"));
    write("big.csv", report::csv(&results))?;
    write("big.md", markdown(&results, cfg, adapter))?;
    Ok(results)
}

fn mib(b: u64) -> String {
    format!("{:.1} MiB", b as f64 / (1u64 << 20) as f64)
}

/// The big group's tables: every row, then time at equal error and error at equal memory.
pub fn markdown(results: &[SceneResult], cfg: &BenchConfig, adapter: &str) -> String {
    let mut out = format!(
        "# The big group: finest levels that do not fit\n\n{adapter}; {0}×{0}, the overview and deep_zoom views, {1} timed frames after {2}; error against the area reference \
         ({3}² rays per pixel, oracle step 1/{4} of a finest voxel). Times in × are medians of interleaved frame pairs: a dense row's is its time ÷ gigavoxels' at the scene's settings; the lod_bias row's is gigavoxels' ÷ the dense row it names.\n\n",
        cfg.size, cfg.frames, cfg.warmup, cfg.supersample, cfg.oversample
    );
    out += "| scene | view | renderer | budget | setting | ms | × | FLIP mean | PSNR dB | pool bytes in use (allocated) | finest dense would need | frames to converge |\n|---|---|---|---|---|---|---|---|---|---|---|---|\n";
    for r in results.iter().flat_map(|s| &s.rows) {
        let _ = writeln!(
            out,
            "| {} | {} | {} | {} | {} | {:.2} ({}) | {} | {:.4} | {:.1} | {} ({}) | {} | {} |",
            r.scene,
            r.view,
            r.renderer,
            if r.renderer == "dense" { r.knob.as_str() } else { "pools" },
            r.value,
            r.time_ms(),
            r.clock(),
            if r.relative().is_finite() { format!("{:.2}", r.relative()) } else { "1".into() },
            r.error.flip_mean,
            r.error.psnr,
            mib(r.pool_bytes_in_use),
            mib(r.pool_bytes_allocated),
            mib(r.dense_finest_bytes),
            r.frames_to_converge.map_or("–".into(), |f| if r.converged { f.to_string() } else { format!("{f} (not converged)") }),
        );
    }
    out += "\n| scene | view | gigavoxels FLIP | dense at equal error | its time ÷ gigavoxels' | best dense at equal memory | its FLIP | gigavoxels, lod_bias × 4: FLIP | its time ÷ dense 512 MiB, finer step |\n|---|---|---|---|---|---|---|---|---|\n";
    for s in results {
        for gv in s.rows.iter().filter(|r| r.renderer == "gigavoxels" && r.knob == "baseline") {
            let rows: Vec<Row> = s.rows.iter().filter(|r| r.view == gv.view).cloned().collect();
            let (eq, reached) = report::dense_at_equal_error(&rows, gv.error.flip_mean);
            let mem = rows.iter().filter(|r| r.renderer == "dense" && r.knob == "equal memory").min_by(|a, b| a.error.flip_mean.total_cmp(&b.error.flip_mean));
            let coarse = rows.iter().find(|r| r.renderer == "gigavoxels" && r.knob == "lod_bias");
            let _ = writeln!(
                out,
                "| {} | {} | {:.4} | {} | {} | {} | {} | {} | {} |",
                s.scene,
                gv.view,
                gv.error.flip_mean,
                eq.map_or("–".into(), |r| format!("{} {}{}", r.knob, r.value, if reached { "" } else { " (none as accurate: the most accurate)" })),
                eq.map_or("–".into(), |r| format!("{:.2}", r.relative())),
                mem.map_or("–".into(), |r| r.value.clone()),
                mem.map_or("–".into(), |r| format!("{:.4}", r.error.flip_mean)),
                coarse.map_or("–".into(), |r| format!("{:.4}", r.error.flip_mean)),
                coarse.map_or("–".into(), |r| format!("{:.2}", r.relative())),
            );
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The group's premise: every scene's finest level is the size the docs say, and a dense
    /// RGBA16F lattice of it would not fit the 512 MiB budget.
    #[test]
    fn every_big_scene_is_finer_than_the_dense_budget() {
        let path = std::path::Path::new(".");
        for (name, side) in BIG_SCENES.iter().zip([2048u64, 1024, 2048, 19683]) {
            let desc = big_scene(name).unwrap();
            let (p, _) = crate::scene::load::make_producer(&desc.volumes[0].producer, path).unwrap();
            let info = p.info();
            assert_eq!(info.voxels_per_axis(info.max_level), side, "{name}'s finest level");
            assert!(super::super::dense_finest_bytes(&desc).unwrap() > 512 << 20, "{name} fits the dense budget");
        }
        assert!(big_scene("sphere").is_none());
    }
}
