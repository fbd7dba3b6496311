//! The runner every example in `examples/` shares: a window with a fly camera, or headless
//! with `--frames N --screenshot out.png` (streaming from empty pools for `N` frames, then
//! one captured frame), which is how the tests smoke-run the examples on lavapipe and how
//! the README's pictures are made.
//!
//! ```text
//! cargo run --example bunny                                  # a window: WASD, Q/E, right-drag
//! cargo run --example bunny -- --frames 60 --screenshot bunny.png --size 256x256
//! ```

use std::path::PathBuf;
use std::process::ExitCode;

use bevy::prelude::*;

use crate::components::Residency;
use crate::headless::{GpuOptions, HeadlessSession};
use crate::scene::SceneDesc;

/// An example's command line.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ExampleArgs {
    /// Headless: frames to run before the screenshot.
    pub frames: Option<u32>,
    /// Headless: where the screenshot goes (PNG).
    pub screenshot: Option<PathBuf>,
    /// Image (headless) or initial window size.
    pub size: Option<(u32, u32)>,
    /// A scanned volume (`.nii`, `.nii.gz`) shown instead of the scene's own file.
    pub volume: Option<PathBuf>,
    /// The `menger` example's deep zoom: start `K` levels of 3 deep (0..=26).
    pub zoom: Option<f64>,
}

const USAGE: &str =
    "usage: [--frames N] [--screenshot OUT.png] [--size WxH] [--volume SCAN.nii.gz] [--zoom K (menger: 3^K deep)]  (--frames or --screenshot: headless)";

impl ExampleArgs {
    /// Parses `args` (without the program name).
    pub fn parse(args: impl IntoIterator<Item = String>) -> Result<Self, String> {
        let mut out = ExampleArgs::default();
        let mut it = args.into_iter();
        while let Some(a) = it.next() {
            let mut value = |name: &str| it.next().ok_or_else(|| format!("{name} needs a value; {USAGE}"));
            match a.as_str() {
                "--frames" => {
                    let v = value("--frames")?;
                    out.frames = Some(v.parse().map_err(|_| format!("--frames {v}: not a frame count"))?);
                }
                "--screenshot" => out.screenshot = Some(PathBuf::from(value("--screenshot")?)),
                "--volume" => out.volume = Some(PathBuf::from(value("--volume")?)),
                "--zoom" => {
                    let v = value("--zoom")?;
                    let max = crate::scene::builtin::MENGER_ZOOM_LEVELS as f64;
                    match v.parse::<f64>() {
                        Ok(k) if (0.0..=max).contains(&k) => out.zoom = Some(k),
                        _ => return Err(format!("--zoom {v}: expected a depth in levels of 3, 0..={max}")),
                    }
                }
                "--size" => {
                    let v = value("--size")?;
                    let bad = || format!("--size {v}: expected WxH, e.g. 256x256, each 1..=8192");
                    let (w, h) = v.split_once('x').ok_or_else(bad)?;
                    let (w, h): (u32, u32) = (w.parse().map_err(|_| bad())?, h.parse().map_err(|_| bad())?);
                    if !(1..=8192).contains(&w) || !(1..=8192).contains(&h) {
                        return Err(bad());
                    }
                    out.size = Some((w, h));
                }
                "-h" | "--help" => return Err(USAGE.into()),
                other => return Err(format!("unknown argument `{other}`; {USAGE}")),
            }
        }
        Ok(out)
    }

    pub fn headless(&self) -> bool {
        self.frames.is_some() || self.screenshot.is_some()
    }
}

/// Runs an example on `desc`; `setup` adds what the scene needs beyond its volumes (meshes,
/// lights, systems). Errors print one line and give exit status 1.
pub fn run(name: &str, mut desc: SceneDesc, setup: impl FnOnce(&mut App)) -> ExitCode {
    let result = ExampleArgs::parse(std::env::args().skip(1)).and_then(|args| {
        if let Some((w, h)) = args.size {
            desc.settings.width = w;
            desc.settings.height = h;
        }
        if let Some(path) = &args.volume {
            let file = desc.volumes.iter_mut().find_map(|v| match &mut v.producer {
                crate::scene::ProducerDesc::File(f) => Some(f),
                _ => None,
            });
            let file = file.ok_or_else(|| format!("--volume: the {name} scene has no scanned volume to replace"))?;
            if !path.is_file() {
                return Err(format!("--volume {}: file not found", path.display()));
            }
            file.path = std::fs::canonicalize(path).map_err(|e| format!("--volume {}: {e}", path.display()))?;
        }
        if args.headless() { run_headless(&desc, &args, setup) } else { run_windowed(name, &desc, setup) }
    });
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("{name}: {e}");
            ExitCode::FAILURE
        }
    }
}

fn run_windowed(name: &str, desc: &SceneDesc, setup: impl FnOnce(&mut App)) -> Result<(), String> {
    let mut app = crate::view::windowed_app(desc, &format!("gigavoxels — {name}"))?;
    setup(&mut app);
    app.run();
    Ok(())
}

fn run_headless(desc: &SceneDesc, args: &ExampleArgs, setup: impl FnOnce(&mut App)) -> Result<(), String> {
    let opts = GpuOptions { residency: Residency::Streaming(desc.streaming), with_log: true, ..GpuOptions::default() };
    let mut session = HeadlessSession::new(desc, &opts, |_| {}).map_err(|e| e.to_string())?;
    setup(session.app_mut());
    let frames = args.frames.unwrap_or(60);
    for _ in 0..frames {
        session.step().map_err(|e| e.to_string())?;
    }
    let image = session.capture().map_err(|e| e.to_string())?;
    if !image.is_finite() {
        return Err("the captured frame has non-finite pixels".into());
    }
    let last = session.stream.last().copied().unwrap_or_default();
    println!(
        "{} frames on {}; last frame: {} requests, {} resident bricks, {} in flight",
        session.updates, session.adapter, last.requests, last.resident_bricks, last.in_flight
    );
    if let Some(path) = &args.screenshot {
        image.save_png(path).map_err(|e| format!("{}: {e}", path.display()))?;
        println!("wrote {}", path.display());
    }
    Ok(())
}
