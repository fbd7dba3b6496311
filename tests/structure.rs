//! T0: node encoding, addressing for N = 2, 3, 4, pools, producers' determinism and aprons.

mod common;

use common::Rng;
use gigavoxels::production::menger::Menger;
use gigavoxels::production::noise::NoiseCloud;
use gigavoxels::production::shapes::{Geometry, Shape};
use gigavoxels::production::{BrickProducer, NodeContent};
use gigavoxels::structure::addressing::{cells_per_axis, child_index, child_offset, digit, max_level_for};
use gigavoxels::structure::node::{MAX_POINTER, NODE_CONSTANT_BIT, NODE_TERMINAL_BIT};
use gigavoxels::structure::voxel::{decode_constant, encode_constant, material};
use gigavoxels::structure::{APRON, BrickPool, GpuNode, NodeKey, NodePool, VolumeInfo, VoxelKind};

#[test]
fn node_encoding_round_trips_every_field() {
    let mut rng = Rng(1);
    for _ in 0..10_000 {
        let child = (rng.next_u64() as u32) & MAX_POINTER;
        let brick = (rng.next_u64() as u32) & MAX_POINTER;
        let terminal = rng.below(2) == 1;
        let n = GpuNode::brick(brick, terminal).with_child_tile(child);
        assert_eq!((n.child_tile(), n.brick_pointer(), n.is_terminal(), n.is_constant()), (child, brick, terminal, false));
        assert_eq!(n.brick_slot(), brick.checked_sub(1));
        let rgba = rng.next_u64() as u32;
        let c = GpuNode::constant(rgba, terminal).with_child_tile(child);
        assert_eq!((c.child_tile(), c.constant_rgba8(), c.is_terminal(), c.is_constant(), c.brick_slot()), (child, rgba, terminal, true, None));
    }
    // The bit layout of paper Fig. 5: pointer in bits 0..29, terminal bit 30, constant bit 31.
    assert_eq!(GpuNode::constant(7, true), GpuNode { child: NODE_CONSTANT_BIT | NODE_TERMINAL_BIT, data: 7 });
    assert_eq!(GpuNode::brick(5, false).with_child_tile(3), GpuNode { child: 3, data: 5 });
    assert_eq!(std::mem::size_of::<GpuNode>(), 8);
}

#[test]
fn constants_round_trip_through_rgba8() {
    // Exactly representable values come back bitwise; others within half an 8-bit step.
    let v = material([1.0, 0.0, 0.2], 8.0);
    let d = decode_constant(encode_constant(v, VoxelKind::Material, 8.0), VoxelKind::Material, 8.0);
    assert_eq!(d[3], 8.0);
    assert_eq!(d[0], 8.0);
    assert!((d[2] / d[3] - 0.2).abs() <= 0.5 / 255.0 + 1e-6);
    let s = decode_constant(encode_constant([128.0 / 255.0, 0.0, 0.0, 0.0], VoxelKind::Scalar, 1.0), VoxelKind::Scalar, 1.0);
    assert_eq!(s, [128.0 / 255.0, 0.0, 0.0, 0.0]);
    assert_eq!(decode_constant(encode_constant([0.0; 4], VoxelKind::Material, 8.0), VoxelKind::Material, 8.0), [0.0; 4]);
}

#[test]
fn addressing_round_trips_for_n_2_3_4() {
    let mut rng = Rng(2);
    for n in [2u32, 3, 4] {
        for i in 0..n * n * n {
            assert_eq!(child_index(n, child_offset(n, i)), i);
        }
        let deepest = max_level_for(n, 8);
        for _ in 0..2000 {
            let level = 1 + rng.below(deepest.min(30) as u64) as u32;
            let r = cells_per_axis(n, level);
            let key = NodeKey { level, coord: [rng.below(r), rng.below(r), rng.below(r)] };
            assert!(key.is_valid(n));
            let parent = key.parent(n);
            assert_eq!(parent.child(n, key.offset_in_parent(n)), key);
            assert_eq!(key.ancestor(n, level - 1), parent);
            // Digits reassemble the coordinate, top level first.
            for a in 0..3 {
                let mut c = 0u64;
                for l in 1..=level {
                    c = c * n as u64 + digit(n, key.coord[a], level, l) as u64;
                }
                assert_eq!(c, key.coord[a]);
            }
            // The f64 corner of a node is inside its parent (where f64 holds the coordinates).
            if r < 1 << 52 {
                let (lo, plo, ps) = (key.min_corner(n), parent.min_corner(n), parent.size(n));
                assert!((0..3).all(|a| lo[a] >= plo[a] && lo[a] < plo[a] + ps), "{key:?}");
            }
        }
    }
    // u64 voxel coordinates: N = 2 reaches 60 levels with M = 8, N = 3 reaches 37.
    assert_eq!(max_level_for(2, 8), 60);
    assert_eq!(max_level_for(3, 27), 37);
}

#[test]
fn node_pool_tiles_address_children_with_one_pointer() {
    for n in [2u32, 3] {
        let mut pool = NodePool::new(n, 3);
        assert_eq!(pool.get(0), GpuNode::EMPTY);
        let t1 = pool.alloc_tile().unwrap();
        let t2 = pool.alloc_tile().unwrap();
        assert_eq!((t1, t2), (1, 2));
        assert_eq!(pool.alloc_tile(), None, "capacity is enforced");
        assert_eq!(pool.child_node_index(t2, [n - 1, 0, 1]), 2 * n * n * n + (n - 1) + n * n);
        assert_eq!(pool.gpu_bytes(), 3 * (n * n * n) as u64 * 8);
    }
}

#[test]
fn brick_pool_atlas_and_capacity() {
    let mut pool = BrickPool::new(4, 2);
    let len = pool.slot_len();
    assert_eq!(len, 6 * 6 * 6);
    assert_eq!(pool.push(&vec![[1.0; 4]; len]), Some(0));
    assert_eq!(pool.push(&vec![[2.0; 4]; len]), Some(1));
    assert_eq!(pool.push(&vec![[3.0; 4]; len]), None);
    // Atlas placement (per-volume packing): slot 5 of 2 × 2 slots per layer is in layer 1.
    let packing = gigavoxels::render::gpu_types::GpuBrickPacking { per_x: 2, per_y: 2, origin_z: 12, side: pool.side() };
    assert_eq!(packing.slot_origin(1), [6, 0, 12]);
    assert_eq!(packing.slot_origin(5), [6, 0, 18]);
    assert_eq!(pool.sample(1, [0.3, 0.9, 0.0]), [2.0; 4]);
}

fn producers() -> Vec<Box<dyn BrickProducer>> {
    vec![
        Box::new(Shape::default()),
        Box::new(Shape { geometry: Geometry::Slab { axis: 0, lo: 0.2, hi: 0.7 }, ..Shape::default() }),
        Box::new(Menger::default()),
        Box::new(NoiseCloud { max_level: 24, ..NoiseCloud::default() }),
    ]
}

/// Random non-empty brick nodes of a producer and their +axis neighbours at the same level.
fn brick_pairs(p: &dyn BrickProducer, rng: &mut Rng, levels: std::ops::RangeInclusive<u32>) -> Vec<(NodeKey, NodeKey, usize)> {
    let info = p.info();
    let mut out = Vec::new();
    let mut buf = vec![[0f32; 4]; info.brick_len()];
    let mut tries = 0;
    while out.len() < 40 && tries < 20_000 {
        tries += 1;
        let level = *levels.start() + rng.below((*levels.end() - *levels.start() + 1) as u64) as u32;
        let level = level.min(info.max_level);
        let r = cells_per_axis(info.n, level);
        let c = [0, 1, 2].map(|_| rng.below(r));
        let axis = rng.below(3) as usize;
        let a = NodeKey { level, coord: c };
        let mut b = a;
        b.coord[axis] += 1;
        if b.coord[axis] >= r {
            continue;
        }
        if p.produce(a, &mut buf).content == NodeContent::Brick && p.produce(b, &mut buf).content == NodeContent::Brick {
            out.push((a, b, axis));
        }
    }
    out
}

#[test]
fn aprons_equal_neighbour_interiors_bitwise() {
    // H11/H14: the apron of a brick is its same-level neighbour's interior, bit for bit, at
    // shallow and deep levels (noise at L 20..23 included).
    let mut rng = Rng(3);
    for p in producers() {
        let info = p.info();
        let side = info.brick_side() as usize;
        let idx = |x: usize, y: usize, z: usize| x + side * (y + side * z);
        let (mut a_buf, mut b_buf) = (vec![[0f32; 4]; info.brick_len()], vec![[0f32; 4]; info.brick_len()]);
        let deep = if info.max_level >= 23 { 20..=23 } else { 1..=info.max_level };
        let pairs = brick_pairs(p.as_ref(), &mut rng, deep);
        assert!(!pairs.is_empty(), "{}: found no neighbouring bricks", p.name());
        for (a, b, axis) in pairs {
            p.produce(a, &mut a_buf);
            p.produce(b, &mut b_buf);
            let m = info.m as usize;
            let ap = APRON as usize;
            for u in 0..side {
                for v in 0..side {
                    // a's +axis apron layer (stored index m + ap) equals b's first interior layer (ap).
                    let (ia, ib) = match axis {
                        0 => (idx(m + ap, u, v), idx(ap, u, v)),
                        1 => (idx(u, m + ap, v), idx(u, ap, v)),
                        _ => (idx(u, v, m + ap), idx(u, v, ap)),
                    };
                    let (va, vb) = (a_buf[ia], b_buf[ib]);
                    assert_eq!(va.map(f32::to_bits), vb.map(f32::to_bits), "{}: {a:?} apron vs {b:?}", p.name());
                    // And b's -axis apron equals a's last interior layer.
                    let (ia, ib) = match axis {
                        0 => (idx(m + ap - 1, u, v), idx(0, u, v)),
                        1 => (idx(u, m + ap - 1, v), idx(u, 0, v)),
                        _ => (idx(u, v, m + ap - 1), idx(u, v, 0)),
                    };
                    assert_eq!(a_buf[ia].map(f32::to_bits), b_buf[ib].map(f32::to_bits), "{}: {b:?} apron vs {a:?}", p.name());
                }
            }
        }
    }
}

#[test]
fn producers_are_deterministic_across_threads() {
    // The same node produced on 4 threads gives the same bits as on this thread.
    let mut rng = Rng(4);
    for p in producers() {
        let info = p.info();
        let keys: Vec<NodeKey> = (0..32)
            .map(|_| {
                let level = rng.below(info.max_level.min(8) as u64 + 1) as u32;
                let r = cells_per_axis(info.n, level);
                NodeKey { level, coord: [rng.below(r), rng.below(r), rng.below(r)] }
            })
            .collect();
        let run = |keys: &[NodeKey]| {
            keys.iter()
                .map(|&k| {
                    let mut b = vec![[0f32; 4]; info.brick_len()];
                    let r = p.produce(k, &mut b);
                    (format!("{r:?}"), b.iter().flat_map(|v| v.map(f32::to_bits)).collect::<Vec<_>>())
                })
                .collect::<Vec<_>>()
        };
        let here = run(&keys);
        let there: Vec<_> = std::thread::scope(|s| {
            let hs: Vec<_> = keys.chunks(8).map(|c| s.spawn(move || run(c))).collect();
            hs.into_iter().flat_map(|h| h.join().unwrap()).collect()
        });
        assert_eq!(here, there, "{}", p.name());
    }
}

/// Instancing shares every brick that can be shared and nothing else: the tree's slots are
/// the distinct bricks its nodes produce, counted by content (per level 1, 20 and 192 —
/// a brick is the level's pattern and its node's removed neighbours, `Menger::apron_mask`).
#[test]
fn menger_shares_one_brick_per_apron_and_removes_seven_of_27() {
    let m = Menger { max_level: 2, ..Menger::default() };
    let t = common::tree(&m, &gigavoxels::structure::UpToLevel(2));
    let info = m.info();
    let mut distinct = [std::collections::HashSet::new(), Default::default(), Default::default()];
    for level in 0..=2u32 {
        let cells = cells_per_axis(3, level);
        for i in 0..cells.pow(3) {
            let key = NodeKey { level, coord: [i % cells, i / cells % cells, i / (cells * cells)] };
            let mut b = vec![[0.0f32; 4]; info.brick_len()];
            if m.produce(key, &mut b).content == NodeContent::Brick {
                distinct[level as usize].insert(b.iter().flat_map(|v| v.map(f32::to_bits)).collect::<Vec<_>>());
            }
        }
    }
    assert_eq!(distinct.each_ref().map(|d| d.len()), [1, 20, 192], "distinct bricks per level");
    assert_eq!(t.bricks.slots(), 1 + 20 + 192, "one instanced brick per distinct brick");
    let level1 = (0..27).filter(|&i| t.nodes.get(27 + i).brick_slot().is_some()).count();
    assert_eq!(level1, 20, "20 of 27 children survive");
    assert_eq!(t.node_count(), 1 + 27 + 20 * 27);
}

/// Paper §4–5.2: a coarse level is the box filter of the one below. Every voxel of the
/// sponge's level-`L` brick of a node equals the mean of the 27 voxels it covers in its
/// children's level-`L + 1` bricks (an empty child's voxels are 0), to f32 rounding, for
/// the root and a level-1 node; and the finest level holds the full `σ`.
#[test]
fn menger_coarse_levels_are_the_box_filter_of_the_finer() {
    // Smallest cubes of one finest voxel and of three (the default: the finest brick's
    // last pattern level is 3 voxels wide, and level 1's voxels are then the sponge's cells).
    for cube_voxels in [1, 3] {
        menger_box_filter(Menger { max_level: 2, brick_levels: 2, cube_voxels, ..Menger::default() });
    }
}

fn menger_box_filter(g: Menger) {
    let info = g.info();
    let (m, side) = (g.m() as usize, info.brick_side() as usize);
    let brick = |key: NodeKey| {
        let mut b = vec![[0.0f32; 4]; info.brick_len()];
        let p = g.produce(key, &mut b);
        (p.content == NodeContent::Brick).then_some(b)
    };
    let at = |b: &[[f32; 4]], v: [usize; 3]| b[((v[2] + APRON as usize) * side + v[1] + APRON as usize) * side + v[0] + APRON as usize];
    for parent in [NodeKey::ROOT, NodeKey { level: 1, coord: [0, 2, 0] }] {
        let coarse = brick(parent).expect("a node in the sponge has a brick");
        let children: Vec<Option<Vec<[f32; 4]>>> = (0..27u32).map(|c| brick(parent.child(3, [c % 3, c / 3 % 3, c / 9]))).collect();
        let mut worst = 0.0f32;
        for z in 0..m {
            for y in 0..m {
                for x in 0..m {
                    let mut mean = [0.0f64; 4];
                    for dz in 0..3 {
                        for dy in 0..3 {
                            for dx in 0..3 {
                                let f = [3 * x + dx, 3 * y + dy, 3 * z + dz];
                                let c = f.map(|f| f / m);
                                if let Some(b) = &children[c[0] + 3 * c[1] + 9 * c[2]] {
                                    let v = at(b, f.map(|f| f % m));
                                    (0..4).for_each(|ch| mean[ch] += v[ch] as f64 / 27.0);
                                }
                            }
                        }
                    }
                    let v = at(&coarse, [x, y, z]);
                    for ch in 0..4 {
                        let err = (v[ch] as f64 - mean[ch]).abs() / g.sigma as f64;
                        worst = worst.max(err as f32);
                    }
                }
            }
        }
        assert!(worst <= 1e-6, "cube_voxels {}, {parent:?}: a coarse voxel differs from the mean of its 27 finer ones by {worst} σ", g.cube_voxels);
    }
    let finest = brick(NodeKey { level: 2, coord: [0, 0, 0] }).unwrap();
    assert_eq!(at(&finest, [0, 0, 0]), material(g.colour, g.sigma), "the finest level is the sponge itself");
}

/// The mip blend over empty children (`gigavoxels::structure::blur`): an empty child is
/// marked as its parent's brick blurs into it, read from the parent's voxels over it and
/// the ring of one more around them. The sponge's removed cubes (the box filter of nothing
/// over them, solid cubes next to them) are all [`BLUR_RIM`]; the sphere's empty nodes away
/// from its surface stay plain empty (its field keeps a margin), those the blur reaches are
/// marked, and a parent brick not on the CPU marks every empty child [`BLUR_ALL`].
#[test]
fn empty_children_say_how_far_their_parents_blur_reaches() {
    use gigavoxels::structure::blur::empty_child;
    use gigavoxels::structure::node::{BLUR_ALL, BLUR_RIM};
    let sponge = Menger { max_level: 2, ..Menger::default() };
    let t = common::tree(&sponge, &gigavoxels::structure::UpToLevel(2));
    let mut removed = Vec::new();
    for index in 0..t.nodes.nodes().len() as u32 {
        let (node, key) = (t.nodes.get(index), t.keys[index as usize]);
        if key.level > 0 && node.is_constant() {
            removed.push(node.constant_rgba8());
        }
    }
    assert_eq!(removed.len(), 7 + 20 * 7, "the sponge's removed cubes at levels 1 and 2");
    assert!(removed.iter().all(|&b| b == BLUR_RIM), "every removed cube is blurred at its rim: {removed:?}");

    let sphere = Shape::default();
    let t = common::tree(&sphere, &gigavoxels::structure::UpToLevel(3));
    let mut count = [0usize; 3];
    for index in 0..t.nodes.nodes().len() as u32 {
        let (node, key) = (t.nodes.get(index), t.keys[index as usize]);
        if key.level > 0 && node.is_constant() && node.child_tile() == 0 && decode_constant(node.constant_rgba8(), VoxelKind::Material, 1.0) == [0.0; 4] {
            count[node.constant_rgba8().min(2) as usize] += 1;
        }
    }
    println!("sphere's empty nodes at levels 1–3: {} plain, {} rim, {} all", count[0], count[1], count[2]);
    assert!(count[0] > 0 && count[1] + count[2] > 0, "sphere: some empty nodes plain and some blurred: {count:?}");

    let info = sphere.info();
    assert_eq!(empty_child(&info, None, NodeKey { level: 1, coord: [0, 0, 0] }).constant_rgba8(), BLUR_ALL, "a brick made on the GPU");
    let scalar = VolumeInfo { kind: VoxelKind::Scalar, ..info };
    assert_eq!(empty_child(&scalar, None, NodeKey { level: 1, coord: [0, 0, 0] }), GpuNode::EMPTY, "scalar volumes keep plain empty nodes");
}
