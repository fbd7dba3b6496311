//! The bench's outputs: `bench.csv` (every row), `bench.md` (the tables) and
//! `plots/<scene>.png` (error against time, Pareto front marked).

use std::fmt::Write as _;
use std::path::Path;

use super::{BenchConfig, Row, SceneResult};

const COLUMNS: &[&str] = &[
    "scene",
    "renderer",
    "view",
    "knob",
    "value",
    "adapter",
    "width",
    "height",
    "frames_measured",
    "clock",
    "time_ms",
    "wall_median_ms",
    "wall_p95_ms",
    "gpu_median_ms",
    "gpu_p95_ms",
    "compact_median_ms",
    "cold_median_ms",
    "paired_reference_ms",
    "relative_time",
    "frames_to_converge",
    "converged",
    "upload_bytes_per_frame",
    "readback_bytes_per_frame",
    "bricks_produced",
    "bricks_resident",
    "bricks_used",
    "pool_bytes_in_use",
    "pool_bytes_allocated",
    "dense_finest_bytes",
    "rmse",
    "max_error",
    "psnr_db",
    "flip_mean",
    "flip_p95",
    "matched_rmse",
    "matched_psnr_db",
    "matched_flip_mean",
    "matched_flip_p95",
    "twin_flip_mean",
    "nodes_per_ray",
    "node_fetches_per_ray",
    "samples_per_ray",
    "iteration_cap_hits",
    "pareto",
];

fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n']) { format!("\"{}\"", s.replace('"', "\"\"")) } else { s.to_string() }
}

/// Every row as CSV, one header line.
pub fn csv(results: &[SceneResult]) -> String {
    let mut out = COLUMNS.join(",") + "\n";
    for r in results.iter().flat_map(|s| &s.rows) {
        let f = |x: f64| if x.is_finite() { format!("{x:.6}") } else { String::new() };
        let fields = [
            csv_field(&r.scene),
            r.renderer.clone(),
            r.view.clone(),
            r.knob.clone(),
            csv_field(&r.value),
            csv_field(&r.adapter),
            r.width.to_string(),
            r.height.to_string(),
            r.frames_measured.to_string(),
            r.clock().into(),
            f(r.time_ms()),
            f(r.wall_median_ms),
            f(r.wall_p95_ms),
            f(r.gpu_median_ms),
            f(r.gpu_p95_ms),
            f(r.compact_median_ms),
            f(r.cold_median_ms),
            f(r.paired_ms),
            f(r.relative()),
            r.frames_to_converge.map_or(String::new(), |x| x.to_string()),
            r.converged.to_string(),
            f(r.upload_bytes_per_frame),
            f(r.readback_bytes_per_frame),
            r.bricks_produced.to_string(),
            r.bricks_resident.to_string(),
            r.bricks_used.to_string(),
            r.pool_bytes_in_use.to_string(),
            r.pool_bytes_allocated.to_string(),
            r.dense_finest_bytes.to_string(),
            f(r.error.rmse),
            f(r.error.max),
            f(r.error.psnr),
            f(r.error.flip_mean),
            f(r.error.flip_p95),
            f(r.matched.rmse),
            f(r.matched.psnr),
            f(r.matched.flip_mean),
            f(r.matched.flip_p95),
            r.twin_flip.map_or(String::new(), f),
            r.counters.map_or(String::new(), |c| f(c.nodes)),
            r.counters.map_or(String::new(), |c| f(c.fetches)),
            r.counters.map_or(String::new(), |c| f(c.samples)),
            r.counters.map_or(String::new(), |c| c.cap_hits.to_string()),
            r.pareto.to_string(),
        ];
        out += &fields.join(",");
        out.push('\n');
    }
    out
}

fn mib(b: u64) -> String {
    if b >= 1 << 30 { format!("{:.2} GiB", b as f64 / (1u64 << 30) as f64) } else { format!("{:.2} MiB", b as f64 / (1u64 << 20) as f64) }
}

fn ms(x: f64) -> String {
    if x.is_finite() { format!("{x:.2}") } else { "–".into() }
}

/// The cheapest dense row at least as accurate (FLIP mean) as `target`, else the most accurate.
pub fn dense_at_equal_error<'a>(rows: &'a [Row], target: f64) -> (Option<&'a Row>, bool) {
    let dense: Vec<&Row> = rows.iter().filter(|r| r.renderer == "dense").collect();
    let equal = dense.iter().filter(|r| r.error.flip_mean <= target).min_by(|a, b| a.relative().total_cmp(&b.relative())).copied();
    match equal {
        Some(r) => (Some(r), true),
        None => (dense.iter().min_by(|a, b| a.error.flip_mean.total_cmp(&b.error.flip_mean)).copied(), false),
    }
}

/// The summary table (one line per scene) that the README shows.
pub fn summary_table(results: &[SceneResult]) -> String {
    let mut out = String::from(
        "| scene | gigavoxels ms | FLIP mean (area) | PSNR dB (matched) | dense at equal error | dense ms | time ratio gv/dense | pool in use | dense at finest level | frames to converge | Pareto front (overview sweep) |\n|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for s in results {
        let Some(gv) = s.rows.iter().find(|r| r.renderer == "gigavoxels" && r.view == "overview" && r.knob == "reference") else { continue };
        let (dense, equal) = dense_at_equal_error(&s.rows, gv.error.flip_mean);
        let (dlabel, dms, ratio) = match dense {
            Some(d) if equal => (format!("step {} (FLIP {:.4})", d.value, d.error.flip_mean), ms(d.time_ms()), format!("**{:.2}**", 1.0 / d.relative())),
            Some(d) => (format!("not reached; best step {} (FLIP {:.4})", d.value, d.error.flip_mean), ms(d.time_ms()), format!("< {:.2}", 1.0 / d.relative())),
            None => ("–".into(), "–".into(), "–".into()),
        };
        let front: Vec<String> = s
            .rows
            .iter()
            .filter(|r| r.pareto)
            .map(|r| if r.knob == "baseline" { "scene settings".to_string() } else { format!("{}={}", r.knob, r.value) })
            .collect();
        let _ = writeln!(
            out,
            "| {} | {} | {:.4} | {:.1} | {} | {} | {} | {} | {} | {} | {} |",
            s.scene,
            ms(gv.time_ms()),
            gv.error.flip_mean,
            gv.matched.psnr,
            dlabel,
            dms,
            ratio,
            mib(gv.pool_bytes_in_use),
            mib(gv.dense_finest_bytes),
            gv.frames_to_converge.map_or("–".into(), |f| f.to_string()),
            front.join(", ")
        );
    }
    out
}

/// GPU memory per scene: the fixed streaming pools, what the views kept resident, the dense
/// baseline that fitted, and a dense volume at the finest level; then the process's resident
/// set (host memory, which on a software adapter holds the GPU's too) before and after the
/// scene, and its peak during it.
pub fn memory_table(results: &[SceneResult]) -> String {
    let mut out = String::from(
        "| scene | streaming pools allocated | in use, overview | in use, largest view | dense baseline (finest that fits) | dense at the finest level | finest / in use (overview) | process RSS before → after (peak) |\n|---|---|---|---|---|---|---|---|\n",
    );
    for s in results {
        let gv = s.rows.iter().filter(|r| r.renderer == "gigavoxels" && r.knob == "baseline");
        let Some(overview) = s.rows.iter().find(|r| r.renderer == "gigavoxels" && r.knob == "reference") else { continue };
        let (largest, view) = gv.map(|r| (r.pool_bytes_in_use, r.view.as_str())).max().unwrap_or((0, "–"));
        let dense = s.rows.iter().filter(|r| r.renderer == "dense").map(|r| r.pool_bytes_in_use).max().unwrap_or(0);
        let _ = writeln!(
            out,
            "| {} | {} | {} | {} ({view}) | {} | {} | {:.0}× | {} |",
            s.scene,
            mib(overview.pool_bytes_allocated),
            mib(overview.pool_bytes_in_use),
            mib(largest),
            mib(dense),
            mib(overview.dense_finest_bytes),
            overview.dense_finest_bytes as f64 / overview.pool_bytes_in_use.max(1) as f64,
            rss(s)
        );
    }
    out
}

/// The scene's process RSS cell: "before → after (peak)", "–" where unmeasured.
fn rss(s: &SceneResult) -> String {
    if s.rss_before == 0 || s.rss_after == 0 {
        return "–".into();
    }
    let peak = s.rss_peak.map_or(String::new(), |p| format!(" ({})", mib(p)));
    format!("{} → {}{peak}", mib(s.rss_before), mib(s.rss_after))
}

fn detail_table(rows: &[&Row]) -> String {
    let mut out = String::from(
        "| renderer | view | knob | value | time ms (clock) | p95 ms | of it compaction ms | × reference | cold ms | frames to converge | upload B/frame | readback B/frame | produced / resident / used bricks | pool in use | RMSE | PSNR dB | FLIP mean | FLIP p95 | PSNR dB (matched) | FLIP mean (matched) | nodes / fetches / samples per ray | Pareto |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for r in rows {
        let p95 = if r.gpu_p95_ms.is_finite() { r.gpu_p95_ms } else { r.wall_p95_ms };
        let _ = writeln!(
            out,
            "| {} | {} | {} | {} | {} ({}) | {} | {} | {} | {} | {} | {:.0} | {:.0} | {} / {} / {} | {} | {:.4} | {:.1} | {:.4} | {:.4} | {:.1} | {:.4} | {} | {} |",
            r.renderer,
            r.view,
            r.knob,
            r.value,
            ms(r.time_ms()),
            r.clock(),
            ms(p95),
            if r.compact_median_ms.is_finite() { ms(r.compact_median_ms) } else { "–".into() },
            if r.knob == "reference" {
                "1".into()
            } else if r.paired_ms.is_finite() {
                format!("{:.2}", r.relative())
            } else {
                "–".into()
            },
            ms(r.cold_median_ms),
            r.frames_to_converge.map_or("–".into(), |f| if r.converged { f.to_string() } else { format!("> {f}") }),
            r.upload_bytes_per_frame,
            r.readback_bytes_per_frame,
            r.bricks_produced,
            r.bricks_resident,
            r.bricks_used,
            mib(r.pool_bytes_in_use),
            r.error.rmse,
            r.error.psnr,
            r.error.flip_mean,
            r.error.flip_p95,
            r.matched.psnr,
            r.matched.flip_mean,
            r.counters.map_or("–".into(), |c| format!("{:.1} / {:.1} / {:.1}", c.nodes, c.fetches, c.samples)),
            if r.pareto { "●" } else { "" }
        );
    }
    out
}

/// The whole Markdown report.
pub fn markdown(results: &[SceneResult], cfg: &BenchConfig, adapter: &str) -> String {
    let mut out = String::new();
    let _ = writeln!(out, "# gigavoxels bench{}\n", if cfg.quick { " (quick)" } else { "" });
    let _ = writeln!(
        out,
        "Adapter: **{adapter}**. {}×{} pixels, {} frames timed after {} warm-up frames; oracle: f64, {} steps per finest voxel, {}×{} rays per pixel (box filter). \
         Times are GPU timestamps of the engine's passes where the adapter has them (`gpu`), else the synchronised wall time of a frame (`wall`); \
         compare them only as ratios within this run: every measurement after the first steps its frames alternately with a reference session \
         (gigavoxels at the overview with the scene's settings), and `× reference` is the ratio over those same frames, so a change of the machine's load \
         between measurements cancels. Errors are on the 8-bit sRGB picture, against two f64 references: the *area* one (the analytic field, \
         {}×{} rays per pixel: what the LOD's anti-aliasing aims at; RMSE, PSNR and FLIP columns without a suffix) and the *matched* one (the \
         producer's finest voxels reconstructed trilinearly, one ray through each pixel centre, as the renderers sample: the engine's own error).\n",
        cfg.size, cfg.size, cfg.frames, cfg.warmup, cfg.oversample, cfg.supersample, cfg.supersample, cfg.supersample, cfg.supersample
    );
    out += "## Summary (overview view)\n\n";
    out += &summary_table(results);
    out += "\n## Memory\n\n";
    out += &memory_table(results);
    for s in results {
        let _ = writeln!(
            out,
            "\n## {}\n\nOracle self-check: RMSE {:.5} between {} and {} steps per voxel at the overview.{}\n",
            s.scene,
            s.oracle_self_rmse,
            cfg.oversample / 2.0,
            cfg.oversample,
            s.area_self_flip.map_or(String::new(), |f| format!(
                " Area reference's own convergence: FLIP mean {f:.4} between {}×{} and {}×{} rays per pixel.",
                cfg.supersample,
                cfg.supersample,
                2 * cfg.supersample,
                2 * cfg.supersample
            ))
        );
        if !s.matched_vs_area.is_empty() {
            let floors: Vec<String> = s.matched_vs_area.iter().map(|(v, f)| format!("{v} {f:.4}")).collect();
            let _ = writeln!(out, "The finest voxels against the area reference (the matched reference's FLIP mean): {}.\n", floors.join(", "));
        }
        let views: Vec<&Row> = s.rows.iter().filter(|r| r.knob == "baseline" || r.knob == "reference").collect();
        out += "### Views\n\n";
        out += &detail_table(&views);
        let sweeps: Vec<&Row> = s.rows.iter().filter(|r| r.renderer == "gigavoxels" && r.view == "overview" && r.knob != "reference").collect();
        if sweeps.len() > 1 {
            out += "\n### Sweeps (overview)\n\n";
            out += &detail_table(&sweeps);
        }
        let dense: Vec<&Row> = s.rows.iter().filter(|r| r.renderer == "dense").collect();
        out += "\n### Dense baseline (overview)\n\n";
        out += &detail_table(&dense);
        let _ = writeln!(out, "\n![error against time, {}](plots/{}.png)", s.scene, s.scene);
    }
    out
}

/// Writes `bench.csv`, `bench.md` and the plots into `cfg.out`.
pub fn write_all(results: &[SceneResult], cfg: &BenchConfig, adapter: &str) -> Result<(), String> {
    let out: &Path = &cfg.out;
    let err = |p: &Path, e: std::io::Error| format!("cannot write {}: {e}", p.display());
    std::fs::create_dir_all(out.join("plots")).map_err(|e| err(&out.join("plots"), e))?;
    let p = out.join("bench.csv");
    std::fs::write(&p, csv(results)).map_err(|e| err(&p, e))?;
    let p = out.join("bench.md");
    std::fs::write(&p, markdown(results, cfg, adapter)).map_err(|e| err(&p, e))?;
    for s in results {
        let p = out.join("plots").join(format!("{}.png", s.scene));
        super::plot::error_vs_time(s, adapter).save(&p).map_err(|e| format!("cannot write {}: {e}", p.display()))?;
    }
    Ok(())
}
