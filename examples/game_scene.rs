//! Volumes in a game scene: PBR meshes (a ground, pillars, a sphere passing through), a sun
//! and a point light, a fly camera, and three volume entities — a noise cloud, the
//! hypertextured bunny and a Menger sponge that orbits and spins. The ray-cast pass runs after
//! the opaque meshes and stops at their depth, so meshes hide the volumes behind them and the
//! volumes composite over the meshes behind them.
//!
//! `cargo run --example game_scene` opens a window; `-- --frames 40 --screenshot game.png`
//! renders headless. Motion follows the frame count, so a headless frame is reproducible.

use bevy::prelude::*;
use gigavoxels::components::VoxelVolume;
use gigavoxels::scene::{ProducerDesc, VolumeDesc};

/// Moves a volume or mesh along a circle and spins it, by frame.
#[derive(Component)]
struct Orbit {
    centre: Vec3,
    radius: f32,
    per_frame: f32,
    spin: f32,
}

fn main() -> std::process::ExitCode {
    gigavoxels::example::run("game_scene", game_scene(), |app| {
        app.add_systems(Startup, spawn_world).add_systems(Update, (tag_sponge, orbit));
    })
}

/// The volumes and camera; the meshes and lights come from `spawn_world`.
fn game_scene() -> gigavoxels::scene::SceneDesc {
    use gigavoxels::production::{menger::Menger, noise::NoiseCloud};
    use gigavoxels::scene::HypertextureDesc;
    let mut desc = gigavoxels::scene::SceneDesc::default();
    desc.camera.position = [0.0, 1.6, 4.2];
    desc.camera.look_at = [0.0, 0.5, 0.0];
    desc.settings.background = [0.45, 0.6, 0.85];
    let cloud = NoiseCloud { m: 16, max_level: 4, sigma: 30.0, ..NoiseCloud::default() };
    desc.volumes = vec![
        VolumeDesc { producer: ProducerDesc::Noise(cloud), translation: [-1.3, 1.9, -1.0], scale: [1.8, 0.8, 1.2], ..VolumeDesc::default() },
        VolumeDesc {
            producer: ProducerDesc::Hypertexture(HypertextureDesc { max_level: 4, ..HypertextureDesc::default() }),
            translation: [1.1, 0.55, 0.0],
            scale: [1.1; 3],
            ..VolumeDesc::default()
        },
        VolumeDesc {
            producer: ProducerDesc::Menger(Menger { max_level: 2, ..Menger::default() }),
            translation: [0.0, 0.6, 0.8],
            scale: [0.7; 3],
            ..VolumeDesc::default()
        },
    ];
    desc
}

fn spawn_world(mut commands: Commands, mut meshes: ResMut<Assets<Mesh>>, mut materials: ResMut<Assets<StandardMaterial>>) {
    let ground = materials.add(StandardMaterial { base_color: Color::srgb(0.35, 0.5, 0.3), perceptual_roughness: 0.9, ..default() });
    let stone = materials.add(StandardMaterial { base_color: Color::srgb(0.6, 0.58, 0.55), perceptual_roughness: 0.7, ..default() });
    let metal = materials.add(StandardMaterial { base_color: Color::srgb(0.8, 0.2, 0.15), metallic: 0.6, perceptual_roughness: 0.3, ..default() });
    commands.spawn((Mesh3d(meshes.add(Plane3d::default().mesh().size(12.0, 12.0))), MeshMaterial3d(ground), Transform::default()));
    // Pillars: one in front of the sponge's orbit, one behind the bunny.
    for (x, z) in [(-0.5, 2.0), (1.6, -0.8), (-2.2, -0.5)] {
        commands.spawn((Mesh3d(meshes.add(Cuboid::new(0.25, 2.2, 0.25))), MeshMaterial3d(stone.clone()), Transform::from_xyz(x, 1.1, z)));
    }
    // A sphere orbiting through the volumes' boxes.
    commands.spawn((
        Mesh3d(meshes.add(Sphere::new(0.22).mesh().uv(32, 18))),
        MeshMaterial3d(metal),
        Transform::from_xyz(0.0, 0.6, 0.0),
        Orbit { centre: Vec3::new(0.3, 0.6, 0.3), radius: 1.2, per_frame: -0.05, spin: 0.0 },
    ));
    commands.spawn((
        DirectionalLight { illuminance: 8000.0, shadow_maps_enabled: false, ..default() },
        Transform::from_xyz(2.0, 4.0, 2.5).looking_at(Vec3::ZERO, Vec3::Y),
    ));
    commands.spawn((PointLight { intensity: 400_000.0, range: 12.0, ..default() }, Transform::from_xyz(-1.5, 2.5, 1.5)));
}

/// The sponge orbits the scene's centre and spins (the moving, rotating volume).
fn tag_sponge(mut commands: Commands, volumes: Query<(Entity, &VoxelVolume), Without<Orbit>>) {
    for (entity, v) in &volumes {
        if matches!(v.producer, ProducerDesc::Menger(_)) {
            commands.entity(entity).insert(Orbit { centre: Vec3::new(0.0, 0.6, 0.0), radius: 0.8, per_frame: 0.03, spin: 0.04 });
        }
    }
}

fn orbit(mut frame: Local<u32>, mut q: Query<(&mut Transform, &Orbit)>) {
    *frame += 1;
    let f = *frame as f32;
    for (mut t, o) in &mut q {
        let a = f * o.per_frame;
        t.translation = o.centre + o.radius * Vec3::new(a.cos(), 0.0, a.sin());
        t.rotation = Quat::from_rotation_y(f * o.spin) * Quat::from_rotation_x(0.4);
    }
}
