//! T3: the headless Bevy app renders with the WGSL pass on the system adapter (lavapipe in
//! CI) and its pictures match the CPU mirror's (FLIP, nv-flip), for every built-in scene and
//! the hard-case cameras; meshes in front hide volumes, meshes behind show through.

mod common;

use bevy::math::Vec3;
use common::flip;
use gigavoxels::headless::{render_gpu, render_gpu_with};
use gigavoxels::reference::camera::Camera;
use gigavoxels::reference::render::{render_cpu, trace_pixel};
use gigavoxels::scene::load::build_scene;
use gigavoxels::scene::{SceneDesc, builtin};

const SIZE: u32 = 64;

fn small(name: &str) -> SceneDesc {
    let mut d = builtin::scene(name).unwrap();
    d.settings.width = SIZE;
    d.settings.height = SIZE;
    d
}

fn compare(label: &str, desc: SceneDesc) -> (f32, f32) {
    let gpu = render_gpu(&desc, 0, false).unwrap_or_else(|e| panic!("{label}: {e}"));
    let scene = build_scene(desc, std::path::Path::new(".")).unwrap();
    // The twin reads what the GPU reads: bricks rounded to the atlas's f16.
    let volumes: Vec<_> = scene.volumes.into_iter().map(|v| v.with_gpu_bricks()).collect();
    let (cpu, _) = render_cpu(&volumes, &scene.desc.camera, &scene.desc.settings).unwrap();
    let (mean, p95) = flip(&cpu, &gpu.image);
    println!("{label}: FLIP mean {mean:.4}, p95 {p95:.4} ({})", gpu.adapter);
    (mean, p95)
}

/// FLIP budgets of issue 3: mean ≤ 0.01, 95th percentile ≤ 0.05.
const MEAN: f32 = 0.01;
const P95: f32 = 0.05;

#[test]
fn gpu_matches_the_cpu_mirror_on_every_builtin_scene() {
    let results: Vec<_> = builtin::NAMES.iter().map(|name| (name, compare(name, small(name)))).collect();
    for (name, (mean, p95)) in results {
        assert!(mean <= MEAN && p95 <= P95, "{name}: FLIP mean {mean}, p95 {p95}");
    }
}

#[test]
fn gpu_matches_the_cpu_mirror_on_hard_case_cameras() {
    let cams = [
        // H1: exactly axis-aligned view rays through the centre (zero direction components).
        ("H1 axis", "sphere", Camera { position: [0.0, 0.0, 2.0], look_at: [0.0, 0.0, 0.0], ..Camera::default() }),
        // H3: eye on a face of the volume box and on a corner.
        ("H3 face", "cloud", Camera { position: [0.0, 0.0, 0.6], look_at: [0.0, 0.0, -1.0], fov_y_degrees: 60.0, ..Camera::default() }),
        ("H3 corner", "menger", Camera { position: [0.5, 0.5, 0.5], look_at: [0.0, 0.0, 0.0], fov_y_degrees: 60.0, ..Camera::default() }),
        // H5: close to the sponge surface, finest level in view.
        ("H5 zoom", "menger", Camera { position: [0.05, 0.05, 0.56], look_at: [0.05, 0.05, 0.0], fov_y_degrees: 30.0, ..Camera::default() }),
        // H6: inside the volume, wide field of view.
        ("H6 inside", "cloud", Camera { position: [0.05, 0.02, 0.01], look_at: [1.0, 0.3, 0.2], fov_y_degrees: 120.0, ..Camera::default() }),
    ];
    let results: Vec<_> = cams
        .into_iter()
        .map(|(label, scene, cam)| {
            let mut d = small(scene);
            d.camera = cam;
            (label, compare(label, d))
        })
        .collect();
    for (label, (mean, p95)) in results {
        assert!(mean <= MEAN && p95 <= P95, "{label}: FLIP mean {mean}, p95 {p95}");
    }
}

#[test]
fn two_transformed_volumes_match_the_cpu_mirror() {
    // Translated, rotated and non-uniformly scaled volumes in one view.
    let mut d = small("default");
    d.volumes[0].scale = [0.8, 1.2, 0.9];
    d.volumes[1].rotation_degrees = [30.0, 10.0, -20.0];
    d.volumes[1].scale = [1.3, 0.7, 1.0];
    let (mean, p95) = compare("two volumes", d);
    assert!(mean <= MEAN && p95 <= P95, "FLIP mean {mean}, p95 {p95}");
}

fn with_cubes(front: bool, back: bool) -> impl FnOnce(&mut bevy::prelude::World) {
    use bevy::prelude::*;
    move |world: &mut World| {
        let mesh = world.resource_mut::<Assets<Mesh>>().add(Cuboid::new(1.0, 1.0, 1.0));
        let mut materials = world.resource_mut::<Assets<StandardMaterial>>();
        let red = materials.add(StandardMaterial { base_color: Color::linear_rgb(0.8, 0.1, 0.1), unlit: true, ..default() });
        let green = materials.add(StandardMaterial { base_color: Color::linear_rgb(0.1, 0.7, 0.2), unlit: true, ..default() });
        if front {
            world.spawn((Mesh3d(mesh.clone()), MeshMaterial3d(red), Transform::from_xyz(0.3, 0.1, 1.2).with_scale(Vec3::splat(0.3))));
        }
        if back {
            world.spawn((Mesh3d(mesh), MeshMaterial3d(green), Transform::from_xyz(-0.35, -0.1, -1.5).with_scale(Vec3::new(1.2, 1.2, 0.2))));
        }
    }
}

#[test]
fn meshes_in_front_hide_volumes_and_meshes_behind_show_through() {
    let desc = small("cloud");
    let bg = Vec3::from(desc.settings.background);
    let both = render_gpu_with(&desc, 0, false, with_cubes(true, true)).unwrap().image;
    let mut empty = desc.clone();
    empty.volumes.clear();
    let front_only = render_gpu_with(&empty, 0, false, with_cubes(true, false)).unwrap().image;
    let back_only = render_gpu_with(&empty, 0, false, with_cubes(false, true)).unwrap().image;
    let scene = build_scene(desc.clone(), std::path::Path::new(".")).unwrap();
    let frame = scene.desc.camera.frame().unwrap();
    let differs = |p: [f32; 4]| (Vec3::new(p[0], p[1], p[2]) - bg).abs().max_element() > 0.02;
    let (mut front_px, mut back_px, mut worst_front, mut worst_back) = (0, 0, 0f32, 0f32);
    for y in 0..SIZE {
        for x in 0..SIZE {
            let i = (y * SIZE + x) as usize;
            if differs(front_only.pixels[i]) {
                // The front cube covers this pixel: the volume behind it must not show.
                front_px += 1;
                let d = (0..3).map(|c| (both.pixels[i][c] - front_only.pixels[i][c]).abs()).fold(0f32, f32::max);
                worst_front = worst_front.max(d);
            } else if differs(back_only.pixels[i]) {
                // The back cube is behind the volume: the CPU's (C, T) composited over it.
                let (acc, _) = trace_pixel(&scene.volumes, &frame.ray(x, y, SIZE, SIZE), &scene.desc.settings);
                let behind = Vec3::new(back_only.pixels[i][0], back_only.pixels[i][1], back_only.pixels[i][2]);
                let expected = acc.colour + acc.transmittance * behind;
                let got = Vec3::new(both.pixels[i][0], both.pixels[i][1], both.pixels[i][2]);
                if acc.transmittance < 0.98 {
                    back_px += 1;
                }
                let srgb = gigavoxels::reference::image::linear_to_srgb;
                for c in 0..3 {
                    worst_back = worst_back.max((srgb(got[c]) - srgb(expected[c])).abs());
                }
            }
        }
    }
    println!("front cube pixels {front_px}, worst Δ {worst_front:.4}; back cube pixels seen through the cloud {back_px}, worst sRGB Δ {worst_back:.4}");
    assert!(front_px > 50 && back_px > 50, "test geometry covers too little: {front_px} / {back_px}");
    // Front: bitwise up to 8-bit rounding (the pass adds nothing where the mesh is nearer).
    assert!(worst_front <= 1.0 / 255.0 + 1e-6, "volume visible in front of the mesh: Δ {worst_front}");
    // Behind: volume over mesh within 3/255 in sRGB (f16 bricks and filtering vs the mirror).
    assert!(worst_back <= 3.0 / 255.0, "back mesh composited wrongly: Δ {worst_back}");
}

#[test]
fn render_command_writes_png_and_stats_naming_the_adapter() {
    let dir = std::env::temp_dir().join(format!("gigavoxels-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (png, json) = (dir.join("sphere.png"), dir.join("sphere.json"));
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_gigavoxels"))
        .args(["render", "--renderer", "gpu", "--scene", "sphere", "--width", "32", "--height", "32", "--out"])
        .arg(&png)
        .arg("--stats")
        .arg(&json)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let stats: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let adapter = stats["adapter"].as_str().unwrap_or_default();
    assert!(!adapter.is_empty(), "stats name no adapter: {stats}");
    assert_eq!(stats["frame"]["renderer"], "gpu");
    assert_eq!(image::open(&png).unwrap().width(), 32);
}

#[test]
fn overlapping_volumes_follow_the_entry_order_policy() {
    // Documented policy (src/reference/render.rs, shaders/raycast.wgsl): overlapping boxes are
    // composited whole, in the order their boxes are entered along each ray. The GPU must
    // follow the same order as the mirror.
    let mut d = small("default");
    d.volumes[0].translation = [-0.2, 0.0, 0.0];
    d.volumes[1].translation = [0.25, 0.1, 0.2];
    let (mean, p95) = compare("overlapping", d);
    assert!(mean <= MEAN && p95 <= P95, "FLIP mean {mean}, p95 {p95}");
}

#[test]
fn hdr_cameras_render_the_same_picture() {
    // An Hdr camera renders into Rgba16Float; the pass specialises on the view's format.
    let desc = small("cloud");
    let hdr = render_gpu_with(&desc, 0, false, |world| {
        let mut q = world.query_filtered::<bevy::prelude::Entity, bevy::prelude::With<gigavoxels::components::VoxelCamera>>();
        let cams: Vec<_> = q.iter(world).collect();
        for e in cams {
            world.entity_mut(e).insert(bevy::camera::Hdr);
        }
    })
    .unwrap();
    let scene = build_scene(desc, std::path::Path::new(".")).unwrap();
    let volumes: Vec<_> = scene.volumes.into_iter().map(|v| v.with_gpu_bricks()).collect();
    let (cpu, _) = render_cpu(&volumes, &scene.desc.camera, &scene.desc.settings).unwrap();
    let (mean, p95) = flip(&cpu, &hdr.image);
    println!("hdr: FLIP mean {mean:.4}, p95 {p95:.4}");
    assert!(mean <= MEAN && p95 <= P95, "hdr: FLIP mean {mean}, p95 {p95}");
}

/// Pre-integration off (one classified sample per step) on the scalar brain: the GPU
/// matches its CPU twin, and the switch changes the picture (it is not ignored).
#[test]
fn post_classification_matches_the_cpu_mirror() {
    let mut desc = small("brain");
    desc.settings.preintegration = false;
    desc.settings.step = 1.0;
    let (mean, p95) = compare("brain, post-classified", desc.clone());
    assert!(mean <= MEAN && p95 <= P95, "post-classified brain: FLIP mean {mean}, p95 {p95}");
    let scene = build_scene(desc.clone(), std::path::Path::new(".")).unwrap();
    let (off, _) = render_cpu(&scene.volumes, &scene.desc.camera, &scene.desc.settings).unwrap();
    desc.settings.preintegration = true;
    let scene = build_scene(desc, std::path::Path::new(".")).unwrap();
    let (on, _) = render_cpu(&scene.volumes, &scene.desc.camera, &scene.desc.settings).unwrap();
    let differ = on.pixels.iter().zip(&off.pixels).filter(|(a, b)| (0..3).any(|c| (a[c] - b[c]).abs() > 1e-3)).count();
    println!("pre-integration on vs off: {differ} pixels differ by > 1e-3");
    assert!(differ > 50, "pre-integration on and off gave nearly the same picture ({differ} pixels differ)");
}
