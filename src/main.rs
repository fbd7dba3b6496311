//! `gigavoxels`: render a scene to a PNG and print its stats.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand, ValueEnum};

use gigavoxels::reference::oracle::render_oracle;
use gigavoxels::reference::render::render_cpu;
use gigavoxels::scene::load::{build_scene, read_scene};

#[derive(Parser)]
#[command(name = "gigavoxels", version, about = "GigaVoxels: ray-guided streaming of sparse voxel N^3-trees")]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Subcommand)]
enum Command {
    /// Render a scene to a PNG and print its stats.
    Render(RenderArgs),
    /// Speed against error: every built-in scene over six views and one-knob sweeps, against
    /// a dense baseline in the same run; writes bench.csv, bench.md and plots/ to --out.
    Bench(BenchArgs),
    /// Brick production speed: the GPU producer (a compute shader writing the atlas) against
    /// the CPU producer on every thread, for the same bricks (equal bits).
    BenchProducers {
        /// Bricks to produce.
        #[arg(long, default_value_t = 512)]
        bricks: usize,
        /// Brick size M (a power of two).
        #[arg(long, default_value_t = 16)]
        m: u32,
        /// Tree level of the bricks.
        #[arg(long, default_value_t = 5)]
        level: u32,
        /// Interleaved rounds (median reported).
        #[arg(long, default_value_t = 5)]
        rounds: usize,
        /// Also write the Markdown table here.
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Reliability: a camera path (orbit, dolly, jumps, inside and out) over every built-in
    /// scene with tiny pools and one tile of uploads per frame; cache invariants and pixels
    /// checked after every frame, the end picture against a preload, memory at start and end.
    /// Exits 1 on the first broken check.
    Soak {
        /// The CPU twin (default) or the Bevy stages on the GPU.
        #[arg(long, value_enum, default_value = "cpu")]
        renderer: SoakRenderer,
        /// Path frames per scene (the CPU default covers 10,000 frames over the 10 scenes).
        #[arg(long, default_value_t = 1000)]
        frames: u32,
        /// Picture size (square).
        #[arg(long, default_value_t = 32)]
        size: u32,
        /// Comma-separated built-in scenes (default: all).
        #[arg(long, value_delimiter = ',')]
        scenes: Vec<String>,
        /// Also write the JSON report here.
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Feedback compaction against pool size: one scene's overview in pools of each size,
    /// the compaction's GPU time (flat when its work follows the frame's use).
    BenchCompaction {
        /// The built-in scene.
        #[arg(long, default_value = "sphere")]
        scene: String,
        /// Image side in pixels.
        #[arg(long, default_value_t = 96)]
        size: u32,
        /// Node tiles per volume, comma-separated.
        #[arg(long, value_delimiter = ',', default_values_t = [8192u32, 65536, 262144])]
        tiles: Vec<u32>,
        /// Interleaved frames timed per pool size (median reported).
        #[arg(long, default_value_t = 20)]
        frames: u32,
        /// Also write the Markdown table here.
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Mesh signed-distance speed on the built-in meshes (bunny, teapot): OBJ load, BVH
    /// build and a res³ distance grid on every thread.
    BenchMeshSdf {
        /// Grid resolution per axis.
        #[arg(long, default_value_t = 64)]
        res: u32,
        /// Rounds (median reported).
        #[arg(long, default_value_t = 3)]
        rounds: usize,
        /// Also write the Markdown table here.
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Convergence to the matched reference: PSNR of the CPU twin (128²) and the GPU pass
    /// (64²) over a lod_bias/step sweep on the smooth scenes; writes OUT/convergence.md and
    /// OUT/plots/convergence-<scene>.png.
    Convergence {
        #[arg(long, default_value = "results")]
        out: PathBuf,
    },
    /// Write an OME-Zarr store (sharded, zstd, crc32c, box-filtered levels, min/max
    /// summary) from a raw or NIfTI scan or a built-in producer baked at one level.
    Import(gigavoxels::importer::ImportArgs),
    /// Open a window on a scene with a fly camera (WASD, QE, right-drag to look).
    View {
        /// A built-in scene or a .ron/.toml file.
        #[arg(long, default_value = "default")]
        scene: String,
    },
}

#[derive(Clone, Copy, PartialEq, ValueEnum)]
enum SoakRenderer {
    Cpu,
    Gpu,
}

#[derive(clap::Args)]
struct BenchArgs {
    /// CI mode: small pictures, few frames, the views and one dense point; error budgets are
    /// asserted (exit status 1 if one fails), times only reported.
    #[arg(long)]
    quick: bool,
    /// The big group instead (scan2048, bunny, cumulus, menger6 at 256²): finest levels that
    /// do not fit, against dense at equal memory and at --dense-budget-mib; writes big.md
    /// and big.csv. Not in CI: on 2 CPU cores and lavapipe it takes about an hour.
    #[arg(long, conflicts_with = "quick")]
    big: bool,
    /// Results folder.
    #[arg(long, default_value = "results")]
    out: PathBuf,
    /// Only these scenes (comma-separated built-in names).
    #[arg(long, value_delimiter = ',')]
    scenes: Option<Vec<String>>,
    /// Image side in pixels (default: 128, quick 96).
    #[arg(long)]
    size: Option<u32>,
    /// Frames timed per measurement (default: 30, quick 3).
    #[arg(long)]
    frames: Option<u32>,
    /// Oracle steps per finest voxel (default: 4, quick 2).
    #[arg(long)]
    oversample: Option<f64>,
    /// GPU memory the dense baseline may use, MiB (default: 512, quick 64).
    #[arg(long)]
    dense_budget_mib: Option<u64>,
    /// Run each scene in its own child process instead of all in this one: for drivers whose
    /// memory grows with every frame (Mesa 22.3's lavapipe, about 5 MB per frame, which
    /// scripts/setup.sh falls back to where Mesa 25 cannot be installed), so one scene's
    /// growth is returned to the system before the next. Not needed on Mesa 25.
    #[arg(long)]
    isolate_scenes: bool,
    /// Internal (--isolate-scenes): bench the one scene of --scenes in this process and write
    /// its results as RON here.
    #[arg(long, hide = true)]
    scene_results: Option<PathBuf>,
}

fn bench(args: &BenchArgs) -> Result<(), String> {
    use gigavoxels::bench::{BenchConfig, bench_all, check_budgets, report};
    let mut cfg = if args.quick {
        BenchConfig::quick(args.out.clone())
    } else if args.big {
        BenchConfig::big(args.out.clone())
    } else {
        BenchConfig::full(args.out.clone())
    };
    if let Some(s) = &args.scenes {
        for name in s {
            if args.big && gigavoxels::bench::big::big_scene(name).is_none() {
                return Err(format!("unknown big scene `{name}` (big: {})", gigavoxels::bench::big::BIG_SCENES.join(", ")));
            }
            if !args.big && gigavoxels::scene::builtin::scene(name).is_none() {
                return Err(format!("unknown scene `{name}` (built-in: {})", gigavoxels::scene::builtin::NAMES.join(", ")));
            }
        }
        cfg.scenes = s.clone();
    }
    cfg.size = args.size.unwrap_or(cfg.size);
    cfg.frames = args.frames.unwrap_or(cfg.frames);
    cfg.oversample = args.oversample.unwrap_or(cfg.oversample);
    cfg.dense_budget = args.dense_budget_mib.map_or(cfg.dense_budget, |m| m << 20);
    if !(1..=1024).contains(&cfg.size) || cfg.frames == 0 || !(cfg.oversample.is_finite() && cfg.oversample >= 1.0) {
        return Err("bench: --size must be 1..=1024, --frames ≥ 1 and --oversample ≥ 1".into());
    }
    let adapter = gigavoxels::render::device::find_adapter().map_err(|e| format!("bench needs a GPU adapter: {e}"))?;
    eprintln!("gigavoxels bench on {adapter}: {} scenes at {}², results in {}", cfg.scenes.len(), cfg.size, cfg.out.display());
    let mut log = |line: &str| eprintln!("{line}");
    if args.big {
        let results = gigavoxels::bench::big::run(&cfg, &adapter, &mut log)?;
        println!("{}", gigavoxels::bench::big::markdown(&results, &cfg, &adapter));
        eprintln!("wrote {}", cfg.out.join("big.md").display());
        return Ok(());
    }
    if let Some(path) = &args.scene_results {
        let [_] = cfg.scenes.as_slice() else { return Err("--scene-results needs exactly one scene".into()) };
        let result = bench_all(&cfg, &mut log)?.pop().ok_or("the bench of one scene gave no result")?;
        // RON keeps NaN (an unmeasured time), which JSON cannot.
        let text = ron::to_string(&result).map_err(|e| e.to_string())?;
        return std::fs::write(path, text).map_err(|e| format!("cannot write {}: {e}", path.display()));
    }
    std::fs::create_dir_all(&cfg.out).map_err(|e| format!("cannot create {}: {e}", cfg.out.display()))?;
    let results = if args.isolate_scenes { bench_isolated(&cfg)? } else { bench_all(&cfg, &mut log)? };
    report::write_all(&results, &cfg, &adapter)?;
    println!("{}", report::summary_table(&results));
    eprintln!("wrote {}", cfg.out.join("bench.md").display());
    if cfg.quick {
        let failures = check_budgets(&results);
        if !failures.is_empty() {
            let lines: Vec<String> = failures.into_iter().map(|f| f.0).collect();
            return Err(format!("{} error budget(s) failed:\n  {}", lines.len(), lines.join("\n  ")));
        }
        eprintln!("all error budgets hold");
    }
    Ok(())
}

/// `bench --isolate-scenes`: every scene of `cfg` in a child process of this executable,
/// which writes its [`SceneResult`](gigavoxels::bench::SceneResult) as RON into `cfg.out`.
fn bench_isolated(cfg: &gigavoxels::bench::BenchConfig) -> Result<Vec<gigavoxels::bench::SceneResult>, String> {
    // /proc/self/exe runs this very file even after a rebuild replaced its path (the inode
    // stays while this process runs); current_exe() where there is no procfs.
    let proc_exe = std::path::Path::new("/proc/self/exe");
    let exe =
        if proc_exe.exists() { proc_exe.to_path_buf() } else { std::env::current_exe().map_err(|e| format!("cannot find the gigavoxels executable: {e}"))? };
    let mut results = Vec::new();
    for name in &cfg.scenes {
        let path = cfg.out.join(format!("{name}.ron"));
        let mut cmd = std::process::Command::new(&exe);
        cmd.args(["bench", "--scenes", name, "--size", &cfg.size.to_string(), "--frames", &cfg.frames.to_string()])
            .args(["--oversample", &cfg.oversample.to_string(), "--dense-budget-mib", &(cfg.dense_budget >> 20).to_string(), "--out"])
            .arg(&cfg.out)
            .arg("--scene-results")
            .arg(&path);
        if cfg.quick {
            cmd.arg("--quick");
        }
        let status = cmd.status().map_err(|e| format!("cannot run the bench of {name}: {e}"))?;
        if !status.success() {
            return Err(format!("the bench of scene {name} failed ({status})"));
        }
        let text = std::fs::read_to_string(&path).map_err(|e| format!("cannot read {}: {e}", path.display()))?;
        results.push(ron::from_str(&text).map_err(|e| format!("{}: {e}", path.display()))?);
        let _ = std::fs::remove_file(&path);
    }
    Ok(results)
}

#[derive(Clone, Copy, ValueEnum)]
enum Renderer {
    /// The WGSL ray-cast pass in a headless Bevy app; falls back to the CPU without an adapter.
    Gpu,
    /// The f32 CPU mirror of the GPU traversal.
    Cpu,
    /// The f64 brute-force ground truth (slow).
    Oracle,
}

#[derive(clap::Args)]
struct RenderArgs {
    /// A built-in scene (default, sphere, slab, menger, cloud, brain) or a .ron/.toml file.
    #[arg(long, default_value = "default")]
    scene: String,
    /// Output PNG.
    #[arg(long, short, default_value = "gigavoxels.png")]
    out: PathBuf,
    /// Also write the stats as JSON here.
    #[arg(long)]
    stats: Option<PathBuf>,
    #[arg(long, value_enum, default_value = "gpu")]
    renderer: Renderer,
    /// Override the scene's image width.
    #[arg(long)]
    width: Option<u32>,
    /// Override the scene's image height.
    #[arg(long)]
    height: Option<u32>,
    /// Override the LOD bias (cone scale).
    #[arg(long)]
    lod_bias: Option<f32>,
    /// Override the ray-march step (in footprints).
    #[arg(long)]
    step: Option<f32>,
    /// Override the early-termination opacity.
    #[arg(long)]
    opacity_threshold: Option<f32>,
    /// Oracle steps per finest voxel.
    #[arg(long, default_value_t = 8.0)]
    oversample: f64,
    /// How the GPU and CPU renderers get their data: ray-guided streaming from empty pools
    /// (rendered until the rays stop asking) or the preload of the camera's LOD.
    #[arg(long, value_enum, default_value = "streaming")]
    residency: ResidencyArg,
    /// The paper's exact mode: rays stop on missing data and resume after it is produced,
    /// pass after pass, until the frame is complete (GPU: usage-stamp feedback, one pass per
    /// frame; CPU: the twin, uncapped production between passes).
    #[arg(long)]
    exact: bool,
    /// Streaming on the GPU: the noise cloud's bricks are produced by a compute shader
    /// writing the brick atlas (the same bits as the CPU producer's) instead of uploaded.
    #[arg(long)]
    gpu_producers: bool,
    /// Most frames a streaming render runs before it captures.
    #[arg(long, default_value_t = 200)]
    max_frames: u32,
    /// Streaming feedback: frame stamps in usage arrays, or the paper's per-ray node lists.
    #[arg(long, value_enum, default_value = "usage-stamps")]
    feedback: FeedbackArg,
    /// Colour pixels by the deepest tree level their ray used, or by residency (green: all
    /// resident, red: asked for finer data). GPU renderer, and CPU with `--residency preload`.
    #[arg(long, value_enum)]
    debug_view: Option<DebugArg>,
}

#[derive(Clone, Copy, PartialEq, ValueEnum)]
enum DebugArg {
    Level,
    Residency,
}

fn debug_view(args: &RenderArgs) -> gigavoxels::reference::debug_view::DebugView {
    use gigavoxels::reference::debug_view::DebugView;
    match args.debug_view {
        None => DebugView::Off,
        Some(DebugArg::Level) => DebugView::Level,
        Some(DebugArg::Residency) => DebugView::Residency,
    }
}

#[derive(Clone, Copy, PartialEq, ValueEnum)]
enum FeedbackArg {
    UsageStamps,
    NodeLists,
}

#[derive(Clone, Copy, PartialEq, ValueEnum)]
enum ResidencyArg {
    Streaming,
    Preload,
}

impl Default for RenderArgs {
    fn default() -> Self {
        match Cli::parse_from(["gigavoxels", "render"]).command {
            Some(Command::Render(args)) => args,
            _ => unreachable!("`render` parses as the render command"),
        }
    }
}

fn render(args: &RenderArgs) -> Result<(), String> {
    let (mut desc, dir) = read_scene(&args.scene).map_err(|e| e.to_string())?;
    let s = &mut desc.settings;
    s.width = args.width.unwrap_or(s.width);
    s.height = args.height.unwrap_or(s.height);
    s.lod_bias = args.lod_bias.unwrap_or(s.lod_bias);
    s.step = args.step.unwrap_or(s.step);
    s.opacity_threshold = args.opacity_threshold.unwrap_or(s.opacity_threshold);
    let build_start = std::time::Instant::now();
    let scene = build_scene(desc, &dir).map_err(|e| e.to_string())?;
    let build_ms = build_start.elapsed().as_secs_f64() * 1e3;
    let mut adapter = None;
    let mut streaming = None;
    // Counters a renderer does not collect are reported as unknown (null), never as zero.
    let mut uncollected: &[&str] = &[];
    let (image, mut stats) = match args.renderer {
        Renderer::Gpu => match gigavoxels::headless::render_gpu_opts(&scene.desc, &gpu_options(args, &scene.desc), |_| {}) {
            Ok(frame) => {
                if args.residency == ResidencyArg::Streaming {
                    streaming = Some(serde_json::json!({
                        "feedback": if args.feedback == FeedbackArg::NodeLists { "node_lists" } else { "usage_stamps" },
                        "frames_to_converge": frame.converged_at.or(frame.pool_limited_at),
                        // "complete": the rays ask for nothing more; "pool_limited": the pools
                        // hold only current data and refuse the rest; null: the frame limit.
                        "converged": match (frame.converged_at, frame.pool_limited_at) {
                            (Some(_), _) => Some("complete"),
                            (None, Some(_)) => Some("pool_limited"),
                            _ => None,
                        },
                        // Fault F4: above 1, the pools could not hold the view at the camera's
                        // LOD and the volumes were drawn coarser until it fit.
                        "lod_scale": frame.stream.last().map(|s| s.lod_scale),
                        // The RAM tier between producers and GPU pools: tiles it served and
                        // tiles a producer made, over the run, and the bytes it holds at the end.
                        "ram_tier": {
                            "hits": frame.stream.iter().map(|s| s.ram_hits).sum::<u64>(),
                            "misses": frame.stream.iter().map(|s| s.ram_misses).sum::<u64>(),
                            "bytes": frame.stream.last().map(|s| s.ram_bytes),
                            // What the stores behind them read from disk, over the run.
                            "store_read_bytes": frame.stream.iter().map(|s| s.read_bytes).sum::<u64>(),
                        },
                        "per_frame": frame.stream,
                    }));
                }
                let mut st = gigavoxels::reference::render::FrameStats {
                    renderer: "gpu".into(),
                    width: frame.image.width,
                    height: frame.image.height,
                    ..Default::default()
                };
                st.rays = frame.image.width as u64 * frame.image.height as u64;
                st.time_ms = frame.frame_ms;
                st.rays_per_second = st.rays as f64 / (frame.frame_ms / 1e3);
                // The pass keeps no per-ray counters.
                uncollected = &["nodes_visited", "node_fetches", "samples", "iteration_cap_hits", "threads"];
                adapter = Some(frame.adapter);
                (frame.image, st)
            }
            Err(gigavoxels::render::device::GpuError::NoAdapter(why)) => {
                eprintln!("gigavoxels: no GPU adapter ({why}); falling back to the CPU renderer");
                render_cpu(&scene.volumes, &scene.desc.camera, &scene.desc.settings).map_err(|e| e.to_string())?
            }
            Err(e) => return Err(e.to_string()),
        },
        Renderer::Cpu if args.exact => {
            let start = std::time::Instant::now();
            let mut volumes = gigavoxels::scene::load::stream_scene(&scene.desc, &dir).map_err(|e| e.to_string())?;
            let d = &scene.desc;
            let (image, passes) = gigavoxels::cache::stream::render_exact(&mut volumes, &d.camera, &d.settings, 256);
            let produced: u64 = volumes.iter().map(|v| v.cache.counters.bricks_produced).sum();
            streaming = Some(serde_json::json!({ "exact": true, "passes": passes, "bricks_produced": produced }));
            let mut st = gigavoxels::reference::render::FrameStats { renderer: "cpu".into(), width: image.width, height: image.height, ..Default::default() };
            st.rays = image.width as u64 * image.height as u64;
            st.time_ms = start.elapsed().as_secs_f64() * 1e3;
            st.rays_per_second = st.rays as f64 / (st.time_ms / 1e3);
            // Its passes resume stopped rays: no per-ray counters of one picture.
            uncollected = &["nodes_visited", "node_fetches", "samples", "iteration_cap_hits", "threads"];
            (image, st)
        }
        Renderer::Cpu if args.residency == ResidencyArg::Streaming => {
            let start = std::time::Instant::now();
            let mut volumes = gigavoxels::scene::load::stream_scene(&scene.desc, &dir).map_err(|e| e.to_string())?;
            let d = &scene.desc;
            let (image, frames) =
                gigavoxels::cache::stream::stream_cpu(&mut volumes, &d.camera, &d.settings, &d.streaming, gpu_options(args, d).feedback, args.max_frames, 2);
            let converged =
                frames.iter().rposition(|f| f.requests > 0 || f.retrying > 0).map_or(frames.first().map(|f| f.frame), |i| frames.get(i + 1).map(|f| f.frame));
            streaming = Some(serde_json::json!({ "feedback": "cpu_twin", "frames_to_converge": converged, "per_frame": frames }));
            // The counters of the last frame reported (its rays cast the final picture's data).
            let last = frames.last().copied().unwrap_or_default();
            let mut st = gigavoxels::reference::render::FrameStats {
                renderer: "cpu".into(),
                width: image.width,
                height: image.height,
                nodes_visited: last.nodes_visited,
                node_fetches: last.node_fetches,
                samples: last.samples,
                iteration_cap_hits: last.iteration_cap_hits,
                threads: last.threads,
                ..Default::default()
            };
            st.rays = image.width as u64 * image.height as u64;
            st.time_ms = start.elapsed().as_secs_f64() * 1e3 / frames.len().max(1) as f64;
            st.rays_per_second = if last.render_ms > 0.0 { st.rays as f64 / (last.render_ms / 1e3) } else { f64::NAN };
            (image, st)
        }
        Renderer::Cpu if args.debug_view.is_some() => {
            let d = &scene.desc;
            let image = gigavoxels::reference::debug_view::render_debug_cpu(&scene.volumes, &d.camera, &d.settings, debug_view(args));
            let st = gigavoxels::reference::render::FrameStats { renderer: "cpu".into(), width: image.width, height: image.height, ..Default::default() };
            (image, st)
        }
        Renderer::Cpu => render_cpu(&scene.volumes, &scene.desc.camera, &scene.desc.settings).map_err(|e| e.to_string())?,
        Renderer::Oracle => {
            let start = std::time::Instant::now();
            let image = render_oracle(&scene.volumes, &scene.desc.camera, &scene.desc.settings, args.oversample).map_err(|e| e.to_string())?;
            let mut st =
                gigavoxels::reference::render::FrameStats { renderer: "oracle".into(), width: image.width, height: image.height, ..Default::default() };
            st.rays = image.width as u64 * image.height as u64;
            st.time_ms = start.elapsed().as_secs_f64() * 1e3;
            (image, st)
        }
    };
    if !image.is_finite() {
        return Err("the renderer produced non-finite pixels (a bug: please report the scene)".into());
    }
    image.save_png(&args.out).map_err(|e| format!("cannot write {}: {e}", args.out.display()))?;
    stats.threads = stats.threads.max(1);
    let volumes: Vec<_> = scene
        .volumes
        .iter()
        .map(|v| {
            serde_json::json!({
                "producer": v.producer.name(),
                "nodes": v.tree.node_count(),
                "bricks": v.tree.bricks.slots(),
                "depth": v.tree.depth(),
                "node_pool_bytes": v.tree.nodes.gpu_bytes(),
                "brick_pool_bytes": v.tree.bricks.gpu_bytes(),
            })
        })
        .collect();
    let mut frame = serde_json::to_value(&stats).map_err(|e| e.to_string())?;
    for key in uncollected {
        frame[*key] = serde_json::Value::Null;
    }
    if !stats.rays_per_second.is_finite() {
        frame["rays_per_second"] = serde_json::Value::Null;
    }
    let json = serde_json::json!({ "scene": args.scene, "frame": frame, "build_ms": build_ms, "volumes": volumes, "adapter": adapter, "streaming": streaming,
        // The process's resident high-water mark (Linux), bytes.
        "peak_rss_bytes": gigavoxels::bench::metrics::peak_rss_bytes() });
    println!("{}", serde_json::to_string_pretty(&json).unwrap());
    eprintln!("wrote {}", args.out.display());
    if let Some(path) = &args.stats {
        std::fs::write(path, serde_json::to_string_pretty(&json).unwrap()).map_err(|e| format!("cannot write {}: {e}", path.display()))?;
    }
    Ok(())
}

fn gpu_options(args: &RenderArgs, desc: &gigavoxels::scene::SceneDesc) -> gigavoxels::headless::GpuOptions {
    let residency = match args.residency {
        ResidencyArg::Streaming => gigavoxels::components::Residency::Streaming(gigavoxels::cache::StreamingConfig {
            exact: args.exact || desc.streaming.exact,
            gpu_producers: args.gpu_producers || desc.streaming.gpu_producers,
            ..desc.streaming
        }),
        ResidencyArg::Preload => gigavoxels::components::Residency::Preload,
    };
    let feedback = match args.feedback {
        FeedbackArg::UsageStamps => gigavoxels::cache::FeedbackMode::UsageStamps,
        FeedbackArg::NodeLists => gigavoxels::cache::FeedbackMode::NodeLists,
    };
    gigavoxels::headless::GpuOptions {
        measure: 10,
        with_log: true,
        residency,
        max_frames: args.max_frames,
        feedback,
        debug: debug_view(args),
        ..Default::default()
    }
}

fn soak(renderer: SoakRenderer, frames: u32, size: u32, scenes: &[String], out: Option<&std::path::Path>) -> Result<(), String> {
    let names: Vec<String> = if scenes.is_empty() { gigavoxels::scene::builtin::NAMES.iter().map(|s| s.to_string()).collect() } else { scenes.to_vec() };
    let start = std::time::Instant::now();
    let rss_start = gigavoxels::soak::rss_bytes();
    let mut reports = Vec::new();
    for name in &names {
        let r = match renderer {
            SoakRenderer::Cpu => gigavoxels::soak::soak_cpu(name, frames, size),
            SoakRenderer::Gpu => gigavoxels::soak::soak_gpu(name, frames, size),
        }
        .map_err(|e| e.to_string())?;
        eprintln!("{r}");
        r.verdict()?;
        reports.push(r);
    }
    let json = serde_json::json!({
        "renderer": if renderer == SoakRenderer::Gpu { "gpu" } else { "cpu" },
        "frames_per_scene": frames,
        "size": size,
        "seconds": start.elapsed().as_secs_f64(),
        "rss_start": rss_start,
        "rss_end": gigavoxels::soak::rss_bytes(),
        "scenes": reports,
    });
    println!("{}", serde_json::to_string_pretty(&json).unwrap());
    if let Some(path) = out {
        std::fs::write(path, serde_json::to_string_pretty(&json).unwrap()).map_err(|e| format!("cannot write {}: {e}", path.display()))?;
    }
    Ok(())
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match &cli.command {
        Some(Command::Render(args)) => render(args),
        Some(Command::Bench(args)) => bench(args),
        Some(Command::View { scene }) => gigavoxels::view::run(scene),
        Some(Command::Import(args)) => gigavoxels::importer::run(args).map(|_| ()),
        Some(Command::Convergence { out }) => gigavoxels::bench::convergence::run(out, &mut |l| eprintln!("{l}")).map(|_| ()),
        Some(Command::BenchProducers { bricks, m, level, rounds, out }) => gigavoxels::bench::producers::run(*bricks, *m, *level, *rounds, out.as_deref()),
        Some(Command::Soak { renderer, frames, size, scenes, out }) => soak(*renderer, *frames, *size, scenes, out.as_deref()),
        Some(Command::BenchMeshSdf { res, rounds, out }) => gigavoxels::bench::mesh_sdf::run(*res, *rounds, out.as_deref()),
        Some(Command::BenchCompaction { scene, size, tiles, frames, out }) => gigavoxels::bench::compaction::run(scene, *size, tiles, *frames, out.as_deref()),
        None => render(&RenderArgs::default()),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("gigavoxels: error: {e}");
            ExitCode::FAILURE
        }
    }
}
