//! The `menger` scene: a Menger sponge, N = 3, one instanced 27^3 brick (paper §7 Example 2).
//!
//! `cargo run --example menger` opens a window (WASD, Q/E, right-drag to look; F1–F4 debug views);
//! `cargo run --example menger -- --frames 60 --screenshot menger.png` renders headless.

use gigavoxels::scene::builtin;

fn main() -> std::process::ExitCode {
    let desc = builtin::scene("menger").expect("menger is a built-in scene");
    gigavoxels::example::run("menger", desc, |_| {})
}
