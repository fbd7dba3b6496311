//! T3: every example runs headless on the system adapter (lavapipe in CI) as a user would
//! run it (`--frames N --screenshot out.png`), and the picture of each scene example matches
//! the CPU renderer on the same scene (preloaded to the camera's LOD, bricks rounded to f16
//! as the GPU stores them) within the GPU-vs-mirror budgets of the other image tests.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

use gigavoxels::reference::image::{Image, srgb_to_linear};
use gigavoxels::reference::render::render_cpu;
use gigavoxels::scene::builtin;
use gigavoxels::scene::load::build_scene;

const SIZE: u32 = 64;
/// Frames before the screenshot: every scene converges in fewer at 64² (streaming tests).
const FRAMES: u32 = 80;
/// FLIP budgets of the GPU-vs-mirror tests: mean ≤ 0.01, 95th percentile ≤ 0.05.
const MEAN: f32 = 0.01;
const P95: f32 = 0.05;

/// `target/<profile>/examples/<name>`: cargo builds the examples next to the test binaries.
fn example_binary(name: &str) -> PathBuf {
    let exe = std::env::current_exe().expect("test binary path");
    let profile_dir = exe.parent().and_then(Path::parent).expect("target/<profile>");
    let path = profile_dir.join("examples").join(name);
    assert!(path.is_file(), "{} is missing: the examples are built by `cargo test --all-targets`", path.display());
    path
}

/// Runs an example headless; returns its picture and its stdout.
fn run_example(name: &str, frames: u32) -> (Image, String) {
    run_example_with(name, frames, &[])
}

fn run_example_with(name: &str, frames: u32, extra: &[&str]) -> (Image, String) {
    let out = std::env::temp_dir().join(format!("gigavoxels-example-{name}-{}.png", std::process::id()));
    let result = Command::new(example_binary(name))
        .args(["--frames", &frames.to_string(), "--screenshot"])
        .arg(&out)
        .args(["--size", &format!("{SIZE}x{SIZE}")])
        .args(extra)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("example starts");
    let stdout = String::from_utf8_lossy(&result.stdout).into_owned();
    let stderr = String::from_utf8_lossy(&result.stderr).into_owned();
    assert!(result.status.success(), "{name} failed ({}):\n{stdout}\n{stderr}", result.status);
    assert!(!stderr.contains("ERROR"), "{name} logged an error:\n{stderr}");
    let png = image::open(&out).unwrap_or_else(|e| panic!("{name}: screenshot {}: {e}", out.display())).to_rgba8();
    let _ = std::fs::remove_file(&out);
    let mut img = Image::new(png.width(), png.height());
    for (i, p) in png.pixels().enumerate() {
        img.pixels[i] = [srgb_to_linear(p[0] as f32 / 255.0), srgb_to_linear(p[1] as f32 / 255.0), srgb_to_linear(p[2] as f32 / 255.0), 1.0];
    }
    (img, stdout)
}

fn cpu_picture(name: &str) -> Image {
    cpu_picture_of(builtin::scene(name).unwrap())
}

fn cpu_picture_of(mut desc: gigavoxels::scene::SceneDesc) -> Image {
    desc.settings.width = SIZE;
    desc.settings.height = SIZE;
    let scene = build_scene(desc, Path::new(".")).unwrap();
    let volumes: Vec<_> = scene.volumes.into_iter().map(|v| v.with_gpu_bricks()).collect();
    render_cpu(&volumes, &scene.desc.camera, &scene.desc.settings).unwrap().0
}

fn check_scene_example(name: &str) {
    let (gpu, stdout) = run_example(name, FRAMES);
    assert!(stdout.contains("last frame: 0 requests") && stdout.contains(", 0 in flight"), "{name} had not converged after {FRAMES} frames:\n{stdout}");
    let cpu = cpu_picture(name);
    let (mean, p95) = common::flip(&cpu, &gpu);
    println!("example {name}: FLIP against the CPU renderer mean {mean:.4}, p95 {p95:.4}");
    assert!(mean <= MEAN && p95 <= P95, "example {name}: FLIP mean {mean}, p95 {p95}");
}

#[test]
fn example_scan_matches_the_cpu_renderer() {
    check_scene_example("scan");
}

#[test]
fn example_bunny_matches_the_cpu_renderer() {
    check_scene_example("bunny");
}

#[test]
fn example_cumulus_matches_the_cpu_renderer() {
    check_scene_example("cumulus");
}

#[test]
fn example_menger_matches_the_cpu_renderer() {
    check_scene_example("menger");
}

/// The game scene has meshes the CPU renderer does not draw: it must run clean, show both
/// meshes and volumes, and move (the orbiting sponge and sphere).
#[test]
fn example_menger_deep_zoom_matches_the_cpu_renderer() {
    // 3^26 ≈ 2^41: streamed from empty pools down 31 levels of the 27-tree.
    let k = gigavoxels::scene::builtin::MENGER_ZOOM_LEVELS;
    let (gpu, stdout) = run_example_with("menger", 160, &["--zoom", &k.to_string()]);
    assert!(stdout.contains("last frame: 0 requests") && stdout.contains(", 0 in flight"), "menger --zoom {k} had not converged:\n{stdout}");
    let cpu = cpu_picture_of(gigavoxels::scene::builtin::menger_zoom(k as f64));
    let (mean, p95) = common::flip(&cpu, &gpu);
    println!("example menger --zoom {k}: FLIP against the CPU renderer mean {mean:.4}, p95 {p95:.4}");
    assert!(mean <= MEAN && p95 <= P95, "menger --zoom {k}: FLIP mean {mean}, p95 {p95}");
}

#[test]
fn example_game_scene_renders_and_moves() {
    let (a, _) = run_example("game_scene", 20);
    let (b, _) = run_example("game_scene", 45);
    let distinct = |img: &Image| {
        let mut v: Vec<[u8; 3]> = img.pixels.iter().map(|p| [0, 1, 2].map(|c| (p[c] * 255.0) as u8)).collect();
        v.sort();
        v.dedup();
        v.len()
    };
    assert!(distinct(&a) > 200, "game scene picture has only {} colours", distinct(&a));
    let changed = a.pixels.iter().zip(&b.pixels).filter(|(p, q)| (0..3).any(|c| (p[c] - q[c]).abs() > 0.05)).count();
    println!("game scene: {} colours, {changed} of {} pixels changed between frames 20 and 45", distinct(&a), a.pixels.len());
    assert!(changed > 40, "the moving volume and sphere changed only {changed} pixels");
}

/// "Any NIfTI file the user names": the scan example on the big-endian int16 test volume.
#[test]
fn example_scan_shows_a_file_the_user_names() {
    let path = "assets/volumes/anatomical.nii";
    let (gpu, stdout) = run_example_with("scan", FRAMES, &["--volume", path]);
    assert!(stdout.contains("last frame: 0 requests"), "not converged:\n{stdout}");
    let mut desc = builtin::scene("scan").unwrap();
    let gigavoxels::scene::ProducerDesc::File(f) = &mut desc.volumes[0].producer else { panic!("scan has a file volume") };
    f.path = path.into();
    let (mean, p95) = common::flip(&cpu_picture_of(desc), &gpu);
    println!("example scan --volume {path}: FLIP against the CPU renderer mean {mean:.4}, p95 {p95:.4}");
    assert!(mean <= MEAN && p95 <= P95, "FLIP mean {mean}, p95 {p95}");
}

#[test]
fn example_arguments_are_checked() {
    use gigavoxels::example::ExampleArgs;
    let parse = |a: &[&str]| ExampleArgs::parse(a.iter().map(|s| s.to_string()));
    let ok = parse(&["--frames", "5", "--screenshot", "x.png", "--size", "32x16"]).unwrap();
    assert_eq!((ok.frames, ok.size), (Some(5), Some((32, 16))));
    assert!(ok.headless() && !parse(&[]).unwrap().headless());
    assert!(parse(&["--size", "32"]).unwrap_err().contains("WxH"));
    assert!(parse(&["--size", "0x9000"]).unwrap_err().contains("8192"));
    assert!(parse(&["--frames", "many"]).unwrap_err().contains("many"));
    assert!(parse(&["--frames"]).unwrap_err().contains("needs a value"));
    assert!(parse(&["--fast"]).unwrap_err().contains("--fast"));
    assert_eq!(parse(&["--zoom", "12.5"]).unwrap().zoom, Some(12.5));
    assert!(parse(&["--zoom", "27"]).unwrap_err().contains("0..=26"));
    assert!(parse(&["--zoom", "NaN"]).unwrap_err().contains("NaN"));
    // A missing file and a scene without a scan are errors with exit status 1, not panics.
    for (name, file) in [("scan", "nope.nii.gz"), ("bunny", "assets/volumes/anatomical.nii")] {
        let out = Command::new(example_binary(name)).args(["--frames", "1", "--volume", file]).current_dir(env!("CARGO_MANIFEST_DIR")).output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{name} --volume {file}: {err}");
        assert!(err.contains("--volume"), "{name}: {err}");
    }
}
