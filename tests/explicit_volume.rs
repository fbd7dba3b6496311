//! The explicit volume producer and the scan loaders (paper §7, Example 1).

use std::path::{Path, PathBuf};

use gigavoxels::production::explicit::ExplicitVolume;
use gigavoxels::production::volume_file::{Endian, RawSpec, SampleType, ScalarGrid, load_nifti, load_raw, load_volume};
use gigavoxels::production::{BrickProducer, NodeContent};
use gigavoxels::structure::addressing::{NodeKey, cells_per_axis};
use gigavoxels::structure::tree::{TreeLimits, UpToLevel};
use gigavoxels::structure::{APRON, BrickPool, VolumeTree};

/// Deterministic xorshift generator in [0,1).
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
}

fn grid(dims: [u32; 3], f: impl Fn(u32, u32, u32) -> f32) -> ScalarGrid {
    let mut data = Vec::new();
    for z in 0..dims[2] {
        for y in 0..dims[1] {
            for x in 0..dims[0] {
                data.push(f(x, y, z));
            }
        }
    }
    ScalarGrid { dims, spacing: [1.0; 3], data }
}

fn noise(dims: [u32; 3], seed: u64) -> ScalarGrid {
    let mut r = Rng(seed);
    let v: Vec<f32> = (0..dims.iter().product::<u32>()).map(|_| 0.1 + 0.8 * r.next() as f32).collect();
    ScalarGrid { dims, spacing: [1.0; 3], data: v }
}

fn assets(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/volumes").join(name)
}

fn produce(v: &ExplicitVolume, key: NodeKey) -> (NodeContent, bool, Vec<[f32; 4]>) {
    let mut brick = vec![[0f32; 4]; v.info().brick_len()];
    let p = v.produce(key, &mut brick);
    (p.content, p.terminal, brick)
}

#[test]
fn mip_levels_are_box_filters_of_their_children() {
    // Each level is the f64 mean of f32 children rounded once to f32: 1e-6 covers that rounding.
    let cases = [(noise([13, 9, 11], 1), 2, 4, 1), (noise([8, 8, 8], 2), 2, 4, 2), (noise([7, 5, 6], 3), 2, 2, 4), (noise([10, 4, 9], 4), 3, 4, 3)];
    for (g, n, m, t) in cases {
        let v = ExplicitVolume::new(&g, n, m, t).unwrap();
        let info = v.info();
        let nn = n as u64;
        for l in 0..info.max_level {
            let side = info.voxels_per_axis(l);
            for z in 0..side {
                for y in 0..side {
                    for x in 0..side {
                        let mut sum = 0f64;
                        for o in 0..nn * nn * nn {
                            let c = [x * nn + o % nn, y * nn + (o / nn) % nn, z * nn + o / (nn * nn)];
                            sum += v.voxel(l + 1, c) as f64;
                        }
                        let mean = sum / (nn * nn * nn) as f64;
                        let got = v.voxel(l, [x, y, z]) as f64;
                        assert!((got - mean).abs() <= 1e-6, "n={n} m={m} T={t} level {l} voxel {:?}: {got} vs {mean}", [x, y, z]);
                    }
                }
            }
        }
    }
}

#[test]
fn constant_and_empty_nodes_follow_the_grown_region_rule() {
    // Classification is exact (value equality), so the expected map is computed exactly too.
    let c = 128.0 / 255.0;
    let mut r = Rng(7);
    let mut g = grid([32, 32, 32], |x, y, z| if x < 16 && y < 16 && z < 16 { c } else { 0.0 });
    for z in 24..32 {
        for y in 24..32 {
            for x in 24..32 {
                g.data[x + 32 * (y + 32 * z)] = 0.1 + 0.8 * r.next() as f32;
            }
        }
    }
    let v = ExplicitVolume::new(&g, 2, 4, 1).unwrap();
    assert_eq!(v.info().max_level, 3);
    let kind = |l: u32, c: [u64; 3]| produce(&v, NodeKey { level: l, coord: c }).0;
    // Its own region is all `c`, but its one-voxel growth reaches the zeros at x = 16..20.
    assert_eq!(kind(1, [0, 0, 0]), NodeContent::Brick);
    assert_eq!(kind(2, [0, 0, 0]), NodeContent::Constant([c, 0.0, 0.0, 0.0]));
    assert_eq!(kind(3, [2, 2, 2]), NodeContent::Constant([c, 0.0, 0.0, 0.0]));
    assert_eq!(kind(2, [3, 0, 0]), NodeContent::Empty);
    // Only the growth's corner (x, y ∈ 14..16) touches the constant block: still a brick.
    assert_eq!(kind(2, [2, 2, 0]), NodeContent::Brick);
    assert_eq!(kind(3, [4, 4, 4]), NodeContent::Brick);
    assert_eq!(kind(3, [3, 3, 3]), NodeContent::Brick);
    // Brute force over every node of every level.
    for l in 0..=3u32 {
        let cells = cells_per_axis(2, l);
        let (w, e) = (32 / cells as i64, 8 / cells as i64);
        for k in 0..cells.pow(3) {
            let key = NodeKey { level: l, coord: [k % cells, (k / cells) % cells, k / (cells * cells)] };
            let lo = key.coord.map(|q| (q as i64 * w - e).max(0) as usize);
            let hi = key.coord.map(|q| ((q as i64 + 1) * w + e).min(32) as usize);
            let first = g.data[lo[0] + 32 * (lo[1] + 32 * lo[2])];
            let uniform = (lo[2]..hi[2]).all(|z| (lo[1]..hi[1]).all(|y| (lo[0]..hi[0]).all(|x| g.data[x + 32 * (y + 32 * z)] == first)));
            let want = match (uniform, first == 0.0) {
                (false, _) => NodeContent::Brick,
                (true, true) => NodeContent::Empty,
                (true, false) => NodeContent::Constant([first, 0.0, 0.0, 0.0]),
            };
            let (got, terminal, _) = produce(&v, key);
            assert_eq!(got, want, "{key:?}");
            assert_eq!(terminal, got != NodeContent::Brick || l == 3, "{key:?}");
        }
    }
}

#[test]
fn aprons_equal_neighbour_interiors_bitwise() {
    // Aprons are read from the same deterministic level arrays, so equality must be bitwise.
    for (v, levels) in
        [(ExplicitVolume::new(&noise([20, 17, 19], 11), 2, 4, 1).unwrap(), 1..=3u32), (ExplicitVolume::new(&noise([8, 8, 8], 12), 2, 4, 2).unwrap(), 1..=2)]
    {
        let info = v.info();
        let (m, s) = (info.m, info.brick_side());
        let at = |b: &[[f32; 4]], p: [u32; 3]| b[(p[0] + s * (p[1] + s * p[2])) as usize][0].to_bits();
        let mut r = Rng(99);
        for l in levels {
            let cells = cells_per_axis(info.n, l);
            for _ in 0..12 {
                let mut c = [0u64; 3].map(|_| (r.next() * cells as f64) as u64);
                let axis = (r.next() * 3.0) as usize;
                c[axis] = c[axis].min(cells - 2);
                let mut d = c;
                d[axis] += 1;
                let (ka, kb) = (NodeKey { level: l, coord: c }, NodeKey { level: l, coord: d });
                let ((ca, _, a), (cb, _, b)) = (produce(&v, ka), produce(&v, kb));
                if ca != NodeContent::Brick || cb != NodeContent::Brick {
                    continue;
                }
                for i in 0..s {
                    for j in 0..s {
                        let put = |w: u32| {
                            let mut p = [i, j, i];
                            p[axis] = w;
                            p[(axis + 1) % 3] = i;
                            p[(axis + 2) % 3] = j;
                            p
                        };
                        assert_eq!(at(&a, put(m + APRON)), at(&b, put(APRON)), "{ka:?} apron vs {kb:?} interior");
                        assert_eq!(at(&b, put(0)), at(&a, put(m)), "{kb:?} apron vs {ka:?} interior");
                    }
                }
            }
        }
    }
}

#[test]
fn linear_field_is_reproduced_by_brick_sampling() {
    // A box filter of a linear field is the field at the voxel centre and trilinear
    // interpolation is exact for it: what is left is f32 rounding, far below 1e-5 of the range.
    let f = |p: [f64; 3]| 0.1 + 0.3 * p[0] + 0.2 * p[1] + 0.25 * p[2];
    let side = 64u32;
    let g = grid([side; 3], |x, y, z| f([x, y, z].map(|i| (i as f64 + 0.5) / side as f64)) as f32);
    let v = ExplicitVolume::new(&g, 2, 8, 1).unwrap();
    let info = v.info();
    assert_eq!(info.max_level, 3);
    let range = 0.75;
    let mut r = Rng(5);
    let pick = |r: &mut Rng| match (r.next() * 4.0) as u32 {
        0 => 0.0,
        1 => 1.0,
        _ => r.next(),
    };
    for l in 1..=3u32 {
        let cells = cells_per_axis(2, l);
        for c0 in 1..cells - 1 {
            let key = NodeKey { level: l, coord: [c0, cells - 1 - c0, (c0 * 7) % (cells - 2) + 1] };
            let (content, _, brick) = produce(&v, key);
            assert_eq!(content, NodeContent::Brick);
            let mut pool = BrickPool::new(info.m, 16);
            let slot = pool.push(&brick).unwrap();
            let (o, size) = (key.min_corner(2), key.size(2));
            for _ in 0..200 {
                let u = [pick(&mut r), pick(&mut r), pick(&mut r)];
                let got = pool.sample(slot, u.map(|x| x as f32))[0] as f64;
                let want = f([0, 1, 2].map(|a| o[a] + u[a] * size));
                assert!((got - want).abs() <= 1e-5 * range, "{key:?} u={u:?}: {got} vs {want}");
            }
        }
    }
    // The oracle agrees too (f64 trilinear of the finest level), away from the border.
    for _ in 0..200 {
        let p = [0.02 + 0.96 * r.next(), 0.02 + 0.96 * r.next(), 0.02 + 0.96 * r.next()];
        assert!((v.sample_f64(p)[0] - f(p)).abs() <= 1e-6, "{p:?}");
    }
}

#[test]
fn tiling_wraps_fine_levels_and_box_filters_coarse_ones() {
    // Fine levels read the same stored arrays (exact); coarse ones are f32 means (1e-6).
    let g = noise([16, 11, 13], 21);
    let one = ExplicitVolume::new(&g, 2, 4, 1).unwrap();
    let two = ExplicitVolume::new(&g, 2, 4, 2).unwrap();
    assert_eq!(two.info().max_level, one.info().max_level + 1);
    for l in 1..=two.info().max_level {
        let (side, copy) = (two.info().voxels_per_axis(l), one.info().voxels_per_axis(l - 1));
        for k in 0..side.pow(3) {
            let gv = [k % side, (k / side) % side, k / (side * side)];
            assert_eq!(two.voxel(l, gv), one.voxel(l - 1, gv.map(|c| c % copy)), "level {l} {gv:?}");
        }
    }
    for k in 0..64u64 {
        let gv = [k % 4, (k / 4) % 4, k / 16];
        let mean: f64 = (0..8u64).map(|o| two.voxel(1, [0, 1, 2].map(|a| gv[a] * 2 + (o >> a) % 2)) as f64).sum::<f64>() / 8.0;
        assert!((two.voxel(0, gv) as f64 - mean).abs() <= 1e-6);
    }
    // The oracle wraps too: the same point in the second copy.
    // (1e-9: the two positions round differently in f64.)
    for p in [[0.05, 0.1, 0.15], [0.185, 0.025, 0.22]] {
        let (a, b) = (two.sample_f64(p)[0], two.sample_f64([p[0] + 0.5, p[1], p[2] + 0.5])[0]);
        assert!((a - b).abs() <= 1e-9, "{p:?}: {a} vs {b}");
    }
    // A constant copy stays constant at every level, spanning copies included.
    let c = ExplicitVolume::new(&grid([8, 8, 8], |_, _, _| 64.0 / 255.0), 2, 4, 4).unwrap();
    for l in 0..=c.info().max_level {
        assert_eq!(produce(&c, NodeKey { level: l, coord: [0; 3] }).0, NodeContent::Constant([64.0 / 255.0, 0.0, 0.0, 0.0]));
    }
    assert_eq!(produce(&two, NodeKey::ROOT).0, NodeContent::Brick);
    assert!(two.name().contains("16x11x13") && two.name().contains("n=2, m=4"));
    assert_eq!(one.data_extent(), [1.0, 11.0 / 16.0, 13.0 / 16.0]);
}

#[test]
fn nifti_files_load_with_dims_values_and_exact_u8() {
    // Expected voxels read independently with Python's struct module from the raw files.
    let a = load_volume(&assets("anatomical.nii"), None).unwrap();
    assert_eq!(a.dims, [33, 41, 25]);
    assert_eq!(a.spacing, [2.0, 2.0, 2.0]);
    // Big-endian int16, min -610, max 30393: s = (v + 610) / 31003 (f32 rounding only: 1e-6).
    for (p, raw) in [([0, 0, 0], 10712.0), ([16, 20, 12], 11881.0), ([10, 20, 12], 10872.0)] {
        let want = (raw + 610.0) / 31003.0;
        assert!((a.get(p[0], p[1], p[2]) as f64 - want).abs() < 1e-6, "{p:?}");
    }
    assert_eq!(a.data.iter().copied().fold(f32::INFINITY, f32::min), 0.0);
    assert_eq!(a.data.iter().copied().fold(0.0, f32::max), 1.0);
    let b = load_nifti(&assets("mni_icbm152_t1_tal_nlin_sym_09a_converted.nii.gz")).unwrap();
    assert_eq!(b.dims, [197, 233, 189]);
    assert_eq!(b.spacing, [1.0, 1.0, 1.0]);
    // u8 must be exactly v/255 (bitwise), so constants survive the RGBA8 encoding.
    assert_eq!(b.get(98, 116, 94), 198.0 / 255.0);
    assert_eq!(b.get(60, 100, 80), 219.0 / 255.0);
    assert_eq!(b.get(0, 0, 0), 0.0);
    assert!(b.data.iter().all(|&s| s == (s * 255.0).round() / 255.0));
    let v = ExplicitVolume::new(&b, 2, 16, 1).unwrap();
    assert_eq!(v.info().max_level, 4);
    assert_eq!(v.name(), "explicit 197x233x189 (n=2, m=16)");
    assert_eq!(v.physical_size(), [197.0, 233.0, 189.0]);
    // It builds as a tree (the brain's bounding region refines, the padding stays empty).
    let tree = VolumeTree::build(&v, &UpToLevel(2), TreeLimits::default()).unwrap();
    assert_eq!(tree.depth(), 2);
    // The far corner is zero padding: empty.
    assert_eq!(produce(&v, NodeKey { level: 4, coord: [15; 3] }).0, NodeContent::Empty);
}

#[test]
fn user_errors_are_errors_naming_the_file() {
    let dir = std::env::temp_dir().join(format!("gigavoxels_explicit_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let named = |e: String, name: &str| assert!(e.contains(name), "{e:?} should name {name}");
    let missing = dir.join("no_such_scan.nii");
    named(load_volume(&missing, None).unwrap_err().to_string(), "no_such_scan.nii");
    let spec = RawSpec { dims: [8, 8, 8], sample: SampleType::U8, endian: Endian::Little, spacing: [1.0; 3] };
    let short = dir.join("short_scan.raw");
    std::fs::write(&short, [7u8; 100]).unwrap();
    let e = load_volume(&short, Some(&spec)).unwrap_err().to_string();
    named(e.clone(), "short_scan.raw");
    assert!(e.contains("512") && e.contains("100"), "{e}");
    named(load_volume(&short, None).unwrap_err().to_string(), "short_scan.raw");
    named(load_volume(&dir.join("scan.xyz"), None).unwrap_err().to_string(), "scan.xyz");
    let gz = std::fs::read(assets("mni_icbm152_t1_tal_nlin_sym_09a_converted.nii.gz")).unwrap();
    let corrupt = dir.join("corrupt_scan.nii.gz");
    std::fs::write(&corrupt, &gz[..gz.len() / 2]).unwrap();
    named(load_volume(&corrupt, None).unwrap_err().to_string(), "corrupt_scan.nii.gz");
    let tiny = dir.join("tiny_scan.nii.gz");
    std::fs::write(&tiny, &gz[..40]).unwrap();
    named(load_volume(&tiny, None).unwrap_err().to_string(), "tiny_scan.nii.gz");
    let zero = RawSpec { dims: [0, 8, 8], ..spec };
    named(load_raw(&short, &zero).unwrap_err().to_string(), "short_scan.raw");
    let nan = dir.join("nan_scan.bin");
    let floats: Vec<u8> = [1.0f32, f32::NAN].iter().flat_map(|f| f.to_le_bytes()).collect();
    std::fs::write(&nan, floats).unwrap();
    let fspec = RawSpec { dims: [2, 1, 1], sample: SampleType::F32, endian: Endian::Little, spacing: [1.0; 3] };
    named(load_raw(&nan, &fspec).unwrap_err().to_string(), "nan_scan.bin");
    // Raw round trip: big-endian i16, min..max normalised.
    let be = dir.join("be_scan.raw");
    std::fs::write(&be, [-2i16, 0, 6].iter().flat_map(|v| v.to_be_bytes()).collect::<Vec<u8>>()).unwrap();
    let ispec = RawSpec { dims: [3, 1, 1], sample: SampleType::I16, endian: Endian::Big, spacing: [0.5, 1.0, 2.0] };
    assert_eq!(load_raw(&be, &ispec).unwrap().data, vec![0.0, 0.25, 1.0]);
    // Bad producer parameters.
    let g = noise([4, 4, 4], 1);
    assert!(ExplicitVolume::new(&g, 5, 4, 1).is_err());
    assert!(ExplicitVolume::new(&g, 2, 1, 1).is_err());
    assert!(ExplicitVolume::new(&g, 2, 4, 3).is_err());
    assert!(ExplicitVolume::new(&g, 2, 4, 0).is_err());
    let _ = std::fs::remove_dir_all(&dir);
}
