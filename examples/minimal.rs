//! The README's Bevy example: one noise cloud and a voxel camera in a window.
//! `cargo run --example minimal` (needs a GPU or lavapipe and a display).

use bevy::prelude::*;
use gigavoxels::components::{VoxelCamera, VoxelVolume};
use gigavoxels::plugin::GigaVoxelsPlugin;
use gigavoxels::production::noise::NoiseCloud;
use gigavoxels::scene::ProducerDesc;

fn main() {
    App::new()
        .add_plugins((DefaultPlugins, GigaVoxelsPlugin))
        .add_systems(Startup, |mut commands: Commands| {
            // Voxel cameras need Msaa::Off (the pass samples the opaque depth).
            commands.spawn((VoxelCamera::default(), Msaa::Off, Transform::from_xyz(0.0, 0.5, 2.5).looking_at(Vec3::ZERO, Vec3::Y)));
            commands.spawn((VoxelVolume { producer: ProducerDesc::Noise(NoiseCloud::default()) }, Transform::from_scale(Vec3::new(1.5, 1.0, 1.5))));
        })
        .run();
}
