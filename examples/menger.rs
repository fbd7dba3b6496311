//! The `menger` scene: a Menger sponge, N = 3, one instanced 27^3 brick (paper §7 Example 2),
//! and its deep zoom past the paper's 2^19 with camera-relative coordinates.
//!
//! `cargo run --example menger` opens a window on the sponge (WASD, Q/E, right-drag to look;
//! F1–F4 debug views). `cargo run --example menger -- --zoom 0` flies the deep-zoom path
//! instead: from the sponge's centre towards a corner, one level of 3 every two seconds down
//! to 3^26 ≈ 2^41, then again; the eye is f64 (`VoxelCamera::eye`). Headless,
//! `--frames 60 --screenshot menger.png [--zoom K]` renders the sponge or depth `K`.

use bevy::prelude::*;
use gigavoxels::components::VoxelCamera;
use gigavoxels::example::ExampleArgs;
use gigavoxels::scene::builtin::{self, MENGER_ZOOM_LEVELS, menger_zoom};

/// Levels of 3 per second along the zoom path.
const ZOOM_RATE: f64 = 0.5;

#[derive(Resource)]
struct ZoomStart(f64);

fn main() -> std::process::ExitCode {
    // `run` parses (and reports) the arguments; here only the zoom picks the scene.
    let args = ExampleArgs::parse(std::env::args().skip(1)).unwrap_or_default();
    match args.zoom {
        None => gigavoxels::example::run("menger", builtin::scene("menger").expect("menger is a built-in scene"), |_| {}),
        Some(k) => gigavoxels::example::run("menger", menger_zoom(k), move |app| {
            if !args.headless() {
                app.insert_resource(ZoomStart(k)).add_systems(Update, fly_zoom);
            }
        }),
    }
}

/// Moves the eye along the zoom path: `menger_zoom(k)`'s camera, `k` growing with time.
fn fly_zoom(time: Res<Time>, start: Res<ZoomStart>, mut cams: Query<(&mut VoxelCamera, &mut Projection, &mut Transform)>) {
    let k = (start.0 + ZOOM_RATE * time.elapsed_secs_f64()) % MENGER_ZOOM_LEVELS as f64;
    let cam = menger_zoom(k).camera;
    for (mut vc, mut projection, mut transform) in &mut cams {
        vc.eye = Some(bevy::math::DVec3::from(cam.position));
        if let Projection::Perspective(p) = &mut *projection {
            p.near = cam.near;
        }
        // f32 translation for Bevy (meshes); the volumes' rays start at the f64 eye.
        let forward = (bevy::math::DVec3::from(cam.look_at) - bevy::math::DVec3::from(cam.position)).as_vec3();
        *transform = Transform::from_translation(Vec3::from(cam.position.map(|x| x as f32))).looking_to(forward, Vec3::Y);
    }
}
