//! Helpers shared by the integration tests.
#![allow(dead_code)]

use std::sync::Arc;

use bevy::math::{Affine3A, Vec3};
use gigavoxels::production::BrickProducer;
use gigavoxels::reference::instance::VolumeInstance;
use gigavoxels::reference::raycast::{Accum, LocalRay, RayStats, Visit, VolumeMaterial, raycast_volume, unit_box_interval};
use gigavoxels::reference::shading::{Faces, ShadeParams};
use gigavoxels::structure::{RefinePolicy, TreeLimits, VolumeTree, VoxelKind};

/// splitmix64: a tiny deterministic generator for test inputs.
pub struct Rng(pub u64);
impl Rng {
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    pub fn f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
    pub fn f32(&mut self) -> f32 {
        self.f64() as f32
    }
    pub fn below(&mut self, n: u64) -> u64 {
        self.next_u64() % n
    }
}

pub fn big_limits() -> TreeLimits {
    TreeLimits { node_tiles: 1 << 20, brick_slots: 1 << 20 }
}

pub fn tree(producer: &dyn BrickProducer, policy: &dyn RefinePolicy) -> VolumeTree {
    VolumeTree::build(producer, policy, big_limits()).expect("tree builds")
}

pub fn instance(producer: Arc<dyn BrickProducer>, world_from_volume: Affine3A, policy: &dyn RefinePolicy) -> VolumeInstance {
    VolumeInstance::build(producer, world_from_volume, policy, big_limits()).expect("tree builds")
}

/// Unshaded material of a material-kind tree.
pub fn unlit() -> VolumeMaterial<'static> {
    VolumeMaterial {
        kind: VoxelKind::Material,
        transfer: None,
        shade: ShadeParams { enabled: false, light: Vec3::Y, view: Vec3::Z, normal_from_local: bevy::math::Mat3::IDENTITY, faces: Faces::NONE },
        preintegrated: true,
    }
}

/// A parallel (zero-footprint, finest-LOD) ray through the unit cube in local space.
pub fn parallel_ray(origin: Vec3, dir: Vec3) -> LocalRay {
    let dir = dir.normalize();
    let (t0, t1) = unit_box_interval(origin.as_dvec3(), dir);
    LocalRay { origin: origin.as_dvec3(), dir, t_start: t0.max(0.0), t_end: t1, t_near: 0.0, slope: 0.0 }
}

/// Traces a local ray with step `step` (voxels); returns accumulation, stats, visits, final t.
pub fn trace(tree: &VolumeTree, ray: &LocalRay, step: f32, threshold: f32) -> (Accum, RayStats, Vec<Visit>, f32) {
    let mut acc = Accum::default();
    let mut stats = RayStats::default();
    let mut visits = Vec::new();
    let t = raycast_volume(tree, &unlit(), ray, step, true, threshold, 1 << 20, &mut acc, &mut stats, |v| {
        visits.push(v);
        true
    });
    (acc, stats, visits, t)
}

/// testing.md F8: a corrupt node pool with child-pointer loops. A slab filling the cube
/// (bricks everywhere, M = 2, arity `n`) built to level 2 of 20; then every level-2 node's
/// child tile is pointed back at tile 1, the level-1 tile holding its parent; with
/// `self_loop` every level-1 node's instead, at tile 1, the tile holding the node itself.
/// Descents never reach a terminal node: only the iteration cap (and the descent bounds)
/// end the rays.
pub fn child_loop_tree(n: u32, self_loop: bool) -> VolumeTree {
    use gigavoxels::production::shapes::{Geometry, Shape};
    let slab = Shape { geometry: Geometry::Slab { axis: 2, lo: 0.0, hi: 1.0 }, sigma: 1e-3, n, m: 2, max_level: 20, force_bricks: true, ..Shape::default() };
    let mut t = tree(&slab, &gigavoxels::structure::UpToLevel(2));
    let tile_len = n * n * n;
    for index in tile_len..t.nodes.nodes().len() as u32 {
        let node = t.nodes.get(index);
        let level = t.keys[index as usize].level;
        assert!(!node.is_constant() && !node.is_terminal(), "every node below the root is a brick node");
        match level {
            2 if !self_loop => t.nodes.set(index, node.with_child_tile(1)),
            1 if self_loop => t.nodes.set(index, node.with_child_tile(1)),
            _ => {}
        }
    }
    t
}

/// FLIP (nv-flip) of `test` against `reference`: (mean, 95th percentile); the bench's
/// metric, in the f32 the tests' budgets are written in (lossless: nv-flip computes in f32).
pub fn flip(reference: &gigavoxels::reference::image::Image, test: &gigavoxels::reference::image::Image) -> (f32, f32) {
    let (mean, p95) = gigavoxels::bench::metrics::flip(reference, test);
    (mean as f32, p95 as f32)
}

/// The brain scene at 48² and the brain scan imported into a store `dir/brain.zarr` (the
/// scene still reads the scan file).
pub fn brain_store(dir: &std::path::Path) -> (gigavoxels::scene::SceneDesc, std::path::PathBuf) {
    use gigavoxels::store::import::{GridSource, ImportOptions, import};
    let mut desc = gigavoxels::scene::builtin::scene("brain").unwrap();
    desc.settings.width = 48;
    desc.settings.height = 48;
    let gigavoxels::scene::ProducerDesc::File(f) = &desc.volumes[0].producer else { panic!("the brain scene reads a file") };
    let grid = gigavoxels::production::volume_file::load_volume(&f.path, f.raw.as_ref()).unwrap();
    let out = dir.join("brain.zarr");
    import(&GridSource(grid), &out, &ImportOptions { brick: 16, progress: false, u8: false }).unwrap();
    (desc, out)
}
