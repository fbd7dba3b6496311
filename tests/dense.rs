//! The bench's dense baseline: one brick holding a producer's level-L lattice.

mod common;

use std::sync::Arc;

use gigavoxels::production::dense::{Dense, DenseError};
use gigavoxels::production::shapes::Shape;
use gigavoxels::production::{BrickProducer, NodeContent};
use gigavoxels::scene::{DenseDesc, ProducerDesc, VolumeDesc, builtin};
use gigavoxels::structure::APRON;
use gigavoxels::structure::addressing::NodeKey;

#[test]
fn dense_lattice_equals_the_producers_level_voxels() {
    let shape: Arc<dyn BrickProducer> = Arc::new(Shape::default());
    let info = shape.info();
    let level = 3;
    let dense = Dense::new(shape.clone(), level).unwrap();
    let r = info.voxels_per_axis(level) as usize;
    assert_eq!(dense.side() as usize, r);
    let dinfo = dense.info();
    assert_eq!((dinfo.m as usize, dinfo.max_level), (r, 0));
    let mut big = vec![[0.0f32; 4]; dinfo.brick_len()];
    assert_eq!(dense.produce(NodeKey::ROOT, &mut big).content, NodeContent::Brick);
    let (bs, ds) = (info.brick_side() as usize, dinfo.brick_side() as usize);
    let a = APRON as usize;
    let mut brick = vec![[0.0f32; 4]; info.brick_len()];
    let (mut constant, mut bricked) = (0, 0);
    let cells = r / info.m as usize;
    for cz in 0..cells {
        for cy in 0..cells {
            for cx in 0..cells {
                let produced = shape.produce(NodeKey { level, coord: [cx as u64, cy as u64, cz as u64] }, &mut brick);
                for z in 0..info.m as usize {
                    for y in 0..info.m as usize {
                        for x in 0..info.m as usize {
                            let want = match produced.content {
                                NodeContent::Empty => [0.0; 4],
                                NodeContent::Constant(v) => {
                                    constant += 1;
                                    v
                                }
                                NodeContent::Brick => {
                                    bricked += 1;
                                    brick[(x + a) + bs * ((y + a) + bs * (z + a))]
                                }
                            };
                            let g = [cx * info.m as usize + x + a, cy * info.m as usize + y + a, cz * info.m as usize + z + a];
                            assert_eq!(big[g[0] + ds * (g[1] + ds * g[2])], want, "voxel {g:?}");
                        }
                    }
                }
            }
        }
    }
    assert!(constant > 0 && bricked > 0, "the sphere has both constant and bricked nodes at level {level}");
}

#[test]
fn dense_levels_outside_the_producer_or_the_texture_are_errors() {
    let shape: Arc<dyn BrickProducer> = Arc::new(Shape::default());
    assert_eq!(Dense::new(shape.clone(), 9).err(), Some(DenseError::TooDeep { level: 9, max_level: 4 }));
    let fine: Arc<dyn BrickProducer> = Arc::new(Shape { max_level: 8, ..Shape::default() });
    assert_eq!(Dense::new(fine, 7).err(), Some(DenseError::TooLarge { level: 7, side: 1024 }));
}

/// At the finest level the dense brick holds the voxels the tree shows up close (a voxel
/// wider than two pixels, so the tree samples its finest level only): against the f64 oracle
/// the two pictures have the same error (within 0.003 FLIP), while a coarser dense level is
/// far worse. (Against each other they differ by FLIP ≈ 0.017: the shading of the one-voxel
/// shell, sampled at other positions.)
#[test]
fn dense_finest_level_is_as_accurate_as_the_tree() {
    let mut desc = builtin::scene("sphere").unwrap();
    desc.settings.width = 96;
    desc.settings.height = 96;
    desc.camera.position = [0.0, 0.2, 0.8];
    let tree = gigavoxels::scene::load::build_scene(desc.clone(), std::path::Path::new(".")).unwrap();
    let oracle = gigavoxels::reference::oracle::render_oracle(&tree.volumes, &desc.camera, &desc.settings, 4.0).unwrap();
    let (tree_image, _) = gigavoxels::reference::render::render_cpu(&tree.volumes, &desc.camera, &desc.settings).unwrap();
    let (tree_error, _) = common::flip(&oracle, &tree_image);
    let mut errors = Vec::new();
    for level in [4, 1] {
        let mut d = desc.clone();
        let of = Box::new(d.volumes[0].producer.clone());
        d.volumes = vec![VolumeDesc { producer: ProducerDesc::Dense(DenseDesc { of, level }), ..d.volumes[0].clone() }];
        let scene = gigavoxels::scene::load::build_scene(d.clone(), std::path::Path::new(".")).unwrap();
        assert_eq!(scene.volumes[0].tree.node_count(), 1, "one node: no tree");
        let (image, _) = gigavoxels::reference::render::render_cpu(&scene.volumes, &d.camera, &d.settings).unwrap();
        let (mean, _) = common::flip(&oracle, &image);
        println!("dense level {level}: FLIP mean {mean:.4} against the oracle (tree: {tree_error:.4})");
        errors.push(mean);
    }
    assert!((errors[0] - tree_error).abs() <= 0.003, "dense finest level: FLIP {} vs the tree's {tree_error}", errors[0]);
    assert!(errors[1] > 2.0 * tree_error, "a coarser dense level should be worse: {errors:?}");
}
