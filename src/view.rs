//! `gigavoxels view`: a window on a scene with a fly camera. The window title shows the
//! streaming counters of the last frame (requests, bricks produced, evictions, upload and
//! readback bytes, resident nodes and bricks); F1 shows the volumes, F2 the tree level per
//! pixel, F3 residency (red: the ray asked for finer data), F4 switches the feedback mode.

use bevy::input::mouse::AccumulatedMouseMotion;
use bevy::prelude::*;

use crate::components::{VoxelCamera, VoxelVolume};
use crate::plugin::GigaVoxelsPlugin;
use crate::scene::SceneDesc;
use crate::scene::load::read_scene;

/// A simple fly camera: WASD to move, Q/E down/up, right mouse button to look, shift = fast.
#[derive(Component)]
pub struct FlyCamera {
    pub speed: f32,
    pub yaw: f32,
    pub pitch: f32,
}

/// Opens the window; returns when it closes.
pub fn run(scene: &str) -> Result<(), String> {
    let (desc, _) = read_scene(scene).map_err(|e| e.to_string())?;
    windowed_app(&desc, &format!("gigavoxels — {scene}"))?.run();
    Ok(())
}

/// A windowed app on `desc`: its camera as a fly camera, its volumes, the debug keys and the
/// streaming counters in the title. Add to it, then `run()`.
pub fn windowed_app(desc: &SceneDesc, title: &str) -> Result<App, String> {
    crate::render::device::find_adapter().map_err(|e| format!("{e}: a window needs a GPU (use `render --renderer cpu` without one)"))?;
    let mut app = App::new();
    app.add_plugins((
        DefaultPlugins
            .set(WindowPlugin { primary_window: Some(Window { title: title.to_string(), ..default() }), ..default() })
            .set(crate::materials::asset_plugin(true)),
        GigaVoxelsPlugin,
    ));
    app.insert_resource(crate::components::Residency::Streaming(desc.streaming.clone()));
    let cam = desc.camera;
    let bg = desc.settings.background;
    // The window's size sets the aspect ratio once it opens; the preload uses the live camera.
    let (projection, transform) = crate::components::bevy_camera(&cam, desc.settings.width, desc.settings.height);
    let (yaw, pitch, _) = transform.rotation.to_euler(EulerRot::YXZ);
    app.world_mut().spawn((
        Camera { clear_color: bevy::camera::ClearColorConfig::Custom(Color::linear_rgb(bg[0], bg[1], bg[2])), ..default() },
        Projection::Perspective(projection),
        transform,
        Msaa::Off,
        VoxelCamera::from(&desc.settings),
        FlyCamera { speed: 1.0, yaw, pitch },
    ));
    for v in &desc.volumes {
        let mut e = app.world_mut().spawn((VoxelVolume { producer: v.producer.clone() }, v.transform()));
        if let Some(pool) = v.pool {
            e.insert(crate::components::VolumePool(pool));
        }
    }
    app.add_systems(Update, (fly_camera, debug_keys, stream_overlay));
    Ok(app)
}

fn debug_keys(keys: Res<ButtonInput<KeyCode>>, mut cams: Query<&mut VoxelCamera>) {
    use crate::cache::FeedbackMode;
    use crate::reference::debug_view::DebugView;
    for mut cam in &mut cams {
        for (key, view) in [(KeyCode::F1, DebugView::Off), (KeyCode::F2, DebugView::Level), (KeyCode::F3, DebugView::Residency)] {
            if keys.just_pressed(key) {
                cam.debug = view;
            }
        }
        if keys.just_pressed(KeyCode::F4) {
            cam.feedback = if cam.feedback == FeedbackMode::UsageStamps { FeedbackMode::NodeLists } else { FeedbackMode::UsageStamps };
        }
    }
}

/// The streaming counters in the window title, refreshed twice a second.
fn stream_overlay(
    time: Res<Time>,
    stats: Res<crate::streaming::StreamStats>,
    cams: Query<&VoxelCamera>,
    mut windows: Query<&mut Window>,
    mut last: Local<f32>,
) {
    if time.elapsed_secs() - *last < 0.5 {
        return;
    }
    *last = time.elapsed_secs();
    let s = stats.0;
    let mode = cams.iter().next().map_or("", |c| if c.feedback == crate::cache::FeedbackMode::NodeLists { "node lists" } else { "usage stamps" });
    for mut w in &mut windows {
        w.title = format!(
            "gigavoxels — {mode}: {} req, {} produced, {} evicted, {} KiB up, {} KiB back, {} nodes / {} bricks resident",
            s.requests,
            s.produced,
            s.evicted,
            s.upload_bytes / 1024,
            s.readback_bytes / 1024,
            s.resident_nodes,
            s.resident_bricks
        );
    }
}

fn fly_camera(
    time: Res<Time>,
    keys: Res<ButtonInput<KeyCode>>,
    buttons: Res<ButtonInput<MouseButton>>,
    motion: Res<AccumulatedMouseMotion>,
    mut q: Query<(&mut Transform, &mut FlyCamera)>,
) {
    for (mut t, mut fly) in &mut q {
        if buttons.pressed(MouseButton::Right) {
            fly.yaw -= motion.delta.x * 0.003;
            fly.pitch = (fly.pitch - motion.delta.y * 0.003).clamp(-1.54, 1.54);
            t.rotation = Quat::from_euler(EulerRot::YXZ, fly.yaw, fly.pitch, 0.0);
        }
        let mut d = Vec3::ZERO;
        let (f, r) = (t.forward().as_vec3(), t.right().as_vec3());
        for (k, v) in [(KeyCode::KeyW, f), (KeyCode::KeyS, -f), (KeyCode::KeyD, r), (KeyCode::KeyA, -r), (KeyCode::KeyE, Vec3::Y), (KeyCode::KeyQ, -Vec3::Y)] {
            if keys.pressed(k) {
                d += v;
            }
        }
        let fast = if keys.pressed(KeyCode::ShiftLeft) { 4.0 } else { 1.0 };
        t.translation += d.normalize_or_zero() * fly.speed * fast * time.delta_secs();
    }
}
