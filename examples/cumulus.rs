//! The `cumulus` scene: a cumulus cloud: noise-amplified balls, N = 2, M = 32, 2048^3 virtual (paper §7 Example 4).
//!
//! `cargo run --example cumulus` opens a window (WASD, Q/E, right-drag to look; F1–F4 debug views);
//! `cargo run --example cumulus -- --frames 60 --screenshot cumulus.png` renders headless.

use gigavoxels::scene::builtin;

fn main() -> std::process::ExitCode {
    let desc = builtin::scene("cumulus").expect("cumulus is a built-in scene");
    gigavoxels::example::run("cumulus", desc, |_| {})
}
