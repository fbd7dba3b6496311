//! The `bunny` scene: the hypertextured Stanford bunny: 8 octaves of Perlin noise in a shell around its distance field (paper §7 Example 3); edit assets/materials/bunny.hypertexture.ron while it runs.
//!
//! `cargo run --example bunny` opens a window (WASD, Q/E, right-drag to look; F1–F4 debug views);
//! `cargo run --example bunny -- --frames 60 --screenshot bunny.png` renders headless.

use gigavoxels::scene::builtin;

fn main() -> std::process::ExitCode {
    let desc = builtin::scene("bunny").expect("bunny is a built-in scene");
    gigavoxels::example::run("bunny", desc, |_| {})
}
