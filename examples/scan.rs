//! The `scan` scene: the MNI brain scan tiled 2×2×2 (512^3 virtual; `tiling: 8` in a scene file is the paper's 8×8×8) with Perlin-noise detail (paper §7 Example 1).
//!
//! `cargo run --example scan` opens a window (WASD, Q/E, right-drag to look; F1–F4 debug views);
//! `cargo run --example scan -- --frames 60 --screenshot scan.png` renders headless;
//! `-- --volume my_scan.nii.gz` shows another NIfTI file (a raw file needs a scene file with its layout).

use gigavoxels::scene::builtin;

fn main() -> std::process::ExitCode {
    let desc = builtin::scene("scan").expect("scan is a built-in scene");
    gigavoxels::example::run("scan", desc, |_| {})
}
