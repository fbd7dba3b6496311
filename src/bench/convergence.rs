//! Convergence to the *matched* reference (issue 14): the f64 oracle with the renderers' own
//! pixel sampling (one ray through each pixel centre), the producer's finest voxels
//! reconstructed trilinearly as the bricks hold them (`OracleField::FinestLattice`), a tiny
//! step (8 per finest voxel) and the same shading model. Against it the error is the
//! engine's integration, LOD and precision error alone, so it must fall as `lod_bias` and
//! `step` shrink. `tests/convergence.rs` asserts it (CPU twin at 128², GPU pass at 64²);
//! `gigavoxels convergence` writes the curves as `plots/convergence-<scene>.png` and a
//! Markdown table.

use std::path::Path;

use image::{Rgb, RgbImage};

use crate::reference::image::Image;
use crate::reference::oracle::OracleField;
use crate::reference::render::render_cpu;
use crate::scene::load::build_scene;
use crate::scene::{SceneDesc, builtin};

/// The sweep, coarse to fine: (lod_bias, step).
pub const SWEEP: [(f32, f32); 4] = [(2.0, 1.0), (1.0, 0.5), (0.5, 0.25), (0.25, 0.125)];
/// The smooth scenes the issue names.
pub const SCENES: [&str; 4] = ["sphere", "slab", "cloud", "brain"];
/// Image sides: the CPU twin's and the GPU pass's.
pub const CPU_SIZE: u32 = 128;
pub const GPU_SIZE: u32 = 64;

/// A built-in scene at `size`², without early termination (an approximation of its own,
/// not the engine's error).
pub fn scene(name: &str, size: u32) -> Result<SceneDesc, String> {
    let mut desc = builtin::scene(name).ok_or_else(|| format!("unknown scene `{name}`"))?;
    desc.settings.width = size;
    desc.settings.height = size;
    desc.settings.opacity_threshold = 1.0;
    Ok(desc)
}

/// `desc` at one sweep point.
pub fn at_point(desc: &SceneDesc, (lod_bias, step): (f32, f32)) -> SceneDesc {
    let mut d = desc.clone();
    d.settings.lod_bias = lod_bias;
    d.settings.step = step;
    d
}

/// The matched reference at 8 steps per finest voxel, and its own convergence: PSNR of 4
/// against 8 steps. Uncached: the tests must not read pictures an older build cached.
pub fn matched(desc: &SceneDesc) -> Result<(Image, f64), String> {
    let at = |oversample| super::references::oracle(desc, OracleField::FinestLattice, oversample, 1);
    let (coarse, fine) = (at(4.0)?, at(8.0)?);
    let own = coarse.psnr(&fine);
    Ok((fine, own))
}

/// The CPU twin's PSNR against `truth` at every sweep point.
pub fn cpu_curve(desc: &SceneDesc, truth: &Image) -> Result<Vec<f64>, String> {
    SWEEP
        .iter()
        .map(|&point| {
            let d = at_point(desc, point);
            let scene = build_scene(d.clone(), Path::new(".")).map_err(|e| e.to_string())?;
            Ok(render_cpu(&scene.volumes, &d.camera, &d.settings).map_err(|e| e.to_string())?.0.psnr(truth))
        })
        .collect()
}

/// The GPU pass's PSNR against `truth` at every sweep point (preloaded, 8-bit capture), and
/// the adapter's name.
pub fn gpu_curve(desc: &SceneDesc, truth: &Image) -> Result<(Vec<f64>, String), String> {
    let mut adapter = String::new();
    let psnr = SWEEP
        .iter()
        .map(|&point| {
            let frame = crate::headless::render_gpu(&at_point(desc, point), 0, false).map_err(|e| format!("GPU: {e}"))?;
            adapter = frame.adapter.clone();
            Ok(frame.image.psnr(truth))
        })
        .collect::<Result<Vec<f64>, String>>()?;
    Ok((psnr, adapter))
}

/// One scene's curves.
pub struct Curves {
    pub scene: String,
    pub cpu: Vec<f64>,
    pub cpu_reference: f64,
    pub gpu: Vec<f64>,
    pub gpu_reference: f64,
    pub adapter: String,
}

/// Both curves of `name`.
pub fn measure(name: &str) -> Result<Curves, String> {
    let cpu_desc = scene(name, CPU_SIZE)?;
    let (truth, cpu_reference) = matched(&cpu_desc)?;
    let cpu = cpu_curve(&cpu_desc, &truth)?;
    let gpu_desc = scene(name, GPU_SIZE)?;
    let (truth, gpu_reference) = matched(&gpu_desc)?;
    let (gpu, adapter) = gpu_curve(&gpu_desc, &truth)?;
    Ok(Curves { scene: name.into(), cpu, cpu_reference, gpu, gpu_reference, adapter })
}

/// The Markdown table of every scene's curves.
pub fn markdown(curves: &[Curves]) -> String {
    let mut s = String::from("# Convergence to the matched reference\n\n");
    let adapter = curves.first().map_or("", |c| c.adapter.as_str());
    s += &format!(
        "PSNR (dB) against the matched reference (f64, one ray per pixel centre, the finest voxels trilinear, 8 steps per finest voxel, no early termination). CPU twin at {CPU_SIZE}², GPU pass at {GPU_SIZE}² on **{adapter}** (8-bit capture). `reference` is the reference's own convergence, 4 against 8 steps per voxel.\n\n"
    );
    s += "| scene | renderer | reference |";
    for (b, st) in SWEEP {
        s += &format!(" lod_bias {b}, step {st} |");
    }
    s += "\n|---|---|---|";
    s += &"---|".repeat(SWEEP.len());
    s += "\n";
    for c in curves {
        for (r, own, v) in [("cpu", c.cpu_reference, &c.cpu), ("gpu", c.gpu_reference, &c.gpu)] {
            s += &format!("| {} | {r} | {own:.1} |", c.scene);
            for p in v {
                s += &format!(" {p:.1} |");
            }
            s += "\n";
        }
    }
    s
}

/// PSNR against the sweep point, CPU twin in blue and GPU pass in orange.
pub fn plot(c: &Curves) -> RgbImage {
    use super::plot::{AXIS, BG, FRONT, GRID, SWEEP as BLUE, dot, line, text, text_width};
    let (w, h, left, right, top, bottom) = (640i32, 400i32, 70, 20, 40, 60);
    let mut img = RgbImage::from_pixel(w as u32, h as u32, BG);
    let (pw, ph) = (w - left - right, h - top - bottom);
    let all = c.cpu.iter().chain(&c.gpu).copied().filter(|p| p.is_finite());
    let hi = all.clone().fold(0.0f64, f64::max).max(40.0);
    let hi = (hi / 10.0).ceil() * 10.0;
    let lo = (all.fold(f64::INFINITY, f64::min).min(40.0) / 10.0).floor() * 10.0;
    let to_px = |i: usize, p: f64| -> (i32, i32) {
        let x = left + 30 + (i as f64 / (SWEEP.len() - 1) as f64 * (pw - 60) as f64).round() as i32;
        let y = top + ph - ((p.clamp(lo, hi) - lo) / (hi - lo) * ph as f64).round() as i32;
        (x, y)
    };
    let mut db = lo;
    while db <= hi + 1e-9 {
        let (_, y) = to_px(0, db);
        line(&mut img, (left, y), (left + pw, y), if db == 40.0 { Rgb([200, 120, 120]) } else { GRID });
        let label = format!("{db:.0}");
        text(&mut img, left - 6 - text_width(&label), y - 5, &label, AXIS);
        db += 10.0;
    }
    for (i, (b, st)) in SWEEP.iter().enumerate() {
        let (x, _) = to_px(i, lo);
        let label = format!("{b}/{st}");
        text(&mut img, x - text_width(&label) / 2, top + ph + 8, &label, AXIS);
    }
    line(&mut img, (left, top + ph), (left + pw, top + ph), AXIS);
    line(&mut img, (left, top), (left, top + ph), AXIS);
    text(&mut img, left + pw / 2 - text_width("lod_bias/step") / 2, h - 36, "lod_bias/step", AXIS);
    text(&mut img, 8, 8, &format!("{}: psnr db vs matched reference", c.scene), AXIS);
    let legend = [(format!("cpu twin {CPU_SIZE}"), BLUE), (format!("gpu {GPU_SIZE}"), FRONT)];
    let mut lx = left + 8;
    for (name, col) in &legend {
        dot(&mut img, (lx, top - 12), 3, *col, false);
        text(&mut img, lx + 8, top - 17, name, AXIS);
        lx += 16 + text_width(name) + 12;
    }
    let short: String = c.adapter.chars().take(40).collect();
    text(&mut img, w - right - text_width(&short), h - 18, &short, AXIS);
    for (v, col) in [(&c.cpu, BLUE), (&c.gpu, FRONT)] {
        for i in 1..v.len() {
            line(&mut img, to_px(i - 1, v[i - 1]), to_px(i, v[i]), col);
        }
        for (i, p) in v.iter().enumerate() {
            dot(&mut img, to_px(i, *p), 4, col, false);
        }
    }
    img
}

/// `gigavoxels convergence`: measures every scene of [`SCENES`] and writes
/// `out/plots/convergence-<scene>.png` and `out/convergence.md`.
pub fn run(out: &Path, log: &mut dyn FnMut(&str)) -> Result<Vec<Curves>, String> {
    let plots = out.join("plots");
    std::fs::create_dir_all(&plots).map_err(|e| format!("{}: {e}", plots.display()))?;
    let mut curves = Vec::new();
    for name in SCENES {
        let c = measure(name)?;
        let fmt = |v: &[f64]| v.iter().map(|p| format!("{p:.1}")).collect::<Vec<_>>().join(" → ");
        log(&format!("{name}: PSNR against the matched reference, CPU twin {} dB; GPU {} dB", fmt(&c.cpu), fmt(&c.gpu)));
        let path = plots.join(format!("convergence-{name}.png"));
        plot(&c).save(&path).map_err(|e| format!("{}: {e}", path.display()))?;
        curves.push(c);
    }
    let md = out.join("convergence.md");
    std::fs::write(&md, markdown(&curves)).map_err(|e| format!("{}: {e}", md.display()))?;
    Ok(curves)
}
