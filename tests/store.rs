//! OME-Zarr stores (issue 17): `gigavoxels import` writes what `StoreVolume` reads, the
//! bricks read from a store are the in-memory producer's bit for bit, third-party layouts
//! (Zarr v2 / OME 0.4 with gzip and big-endian uint16, Zarr v3 / OME 0.5 with blosc, chunks
//! unrelated to the bricks, no summary) read as they are, bit for bit, and the faults
//! (F1–F3): a corrupt chunk, malformed metadata, a failed import.

mod common;

use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use gigavoxels::production::explicit::ExplicitVolume;
use gigavoxels::production::volume_file::{Endian, RawSpec, SampleType, ScalarGrid, load_raw};
use gigavoxels::production::{BrickProducer, NodeContent, Produced};
use gigavoxels::store::import::{GridSource, ImportOptions, ProducerSource, RawSource, Source, import};
use gigavoxels::store::{StoreError, StoreVolume};
use gigavoxels::structure::addressing::NodeKey;
use gigavoxels::structure::{APRON, Voxel};

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("gv-store-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn quiet() -> ImportOptions {
    ImportOptions { brick: 16, progress: false, u8: false }
}

/// Deterministic xorshift in [0,1).
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f32 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        (self.0 >> 40) as f32 / (1u64 << 24) as f32
    }
}

/// 70×45×38: empty for x < 20, constant 0.5 for y > 30, noise elsewhere; not a multiple
/// of the brick on any axis.
fn scan() -> ScalarGrid {
    let dims = [70u32, 45, 38];
    let mut r = Rng(7);
    let mut data = Vec::new();
    for _z in 0..dims[2] {
        for y in 0..dims[1] {
            for x in 0..dims[0] {
                data.push(if x < 20 {
                    0.0
                } else if y > 30 {
                    0.5
                } else {
                    0.1 + 0.8 * r.next()
                });
            }
        }
    }
    ScalarGrid { dims, spacing: [0.5, 0.75, 1.0], data }
}

fn produce(p: &dyn BrickProducer, key: NodeKey) -> (Produced, Vec<Voxel>) {
    let mut b = vec![[0f32; 4]; p.info().brick_len()];
    let r = p.try_produce(key, &mut b).unwrap();
    (r, b)
}

fn keys(max_level: u32) -> impl Iterator<Item = NodeKey> {
    (0..=max_level).flat_map(|l| {
        let s = 1u64 << l;
        (0..s * s * s).map(move |i| NodeKey { level: l, coord: [i % s, (i / s) % s, i / (s * s)] })
    })
}

/// Every parent's tile read at once (`try_produce_children`, one region per tile) equals its
/// children produced one by one, bit for bit; returns the tiles compared.
fn tiles_equal_their_bricks(store: &StoreVolume) -> u32 {
    let (n, ml) = (store.info().n, store.info().max_level);
    let mut tiles = 0;
    for parent in keys(ml - 1) {
        let all = store.try_produce_children(parent).expect("a store reads tiles whole").unwrap();
        assert_eq!(all.len(), 8);
        for (c, (p, brick)) in all.iter().enumerate() {
            let key = parent.child(n, gigavoxels::structure::addressing::child_offset(n, c as u32));
            let (q, one) = produce(store, key);
            assert_eq!(*p, q, "{key:?}");
            if q.content == NodeContent::Brick {
                assert!(brick.iter().zip(&one).all(|(a, b)| a.map(f32::to_bits) == b.map(f32::to_bits)), "{key:?}: the tile's brick differs");
            }
        }
        tiles += 1;
    }
    tiles
}

/// Every node of the store against the in-memory explicit volume of the same grid: same
/// tree, bricks equal bit for bit; a node the summary finds constant is constant there
/// too (the summary's 3×3×3 bricks cover the explicit test's grown region).
fn same_as_explicit(store: &StoreVolume, grid: &ScalarGrid, tolerance: f32) -> (u32, u32) {
    let ex = ExplicitVolume::new(grid, 2, 16, 1).unwrap();
    let (si, ei) = (store.info(), ex.info());
    assert_eq!((si.n, si.m, si.max_level, si.kind), (ei.n, ei.m, ei.max_level, ei.kind));
    let (mut constant, mut bricks) = (0, 0);
    for key in keys(si.max_level) {
        let (ps, bs) = produce(store, key);
        let (pe, be) = produce(&ex, key);
        match (ps.content, pe.content) {
            (NodeContent::Brick, NodeContent::Brick) => {
                bricks += 1;
                for (i, (a, b)) in bs.iter().zip(&be).enumerate() {
                    assert!((a[0] - b[0]).abs() <= tolerance, "{key:?} voxel {i}: store {} explicit {}", a[0], b[0]);
                }
            }
            (NodeContent::Brick, c) => {
                let v = if let NodeContent::Constant(v) = c { v[0] } else { 0.0 };
                assert!(bs.iter().all(|x| (x[0] - v).abs() <= tolerance), "{key:?}: a brick where the explicit volume is constant {v}");
            }
            (s, e) => {
                constant += 1;
                let val = |c: NodeContent| if let NodeContent::Constant(v) = c { v[0] } else { 0.0 };
                assert!(e != NodeContent::Brick && (val(s) - val(e)).abs() <= tolerance, "{key:?}: store says {s:?}, explicit {e:?}");
            }
        }
    }
    (constant, bricks)
}

#[test]
fn imported_scan_reads_back_as_the_explicit_volume_bit_for_bit() {
    let dir = scratch("scan");
    let out = dir.join("scan.zarr");
    let grid = scan();
    let report = import(&GridSource(grid.clone()), &out, &quiet()).unwrap();
    println!("import: {report:?}");
    assert_eq!(report.levels, 4, "70 voxels: levels of 70, 35, 18, 9 (the last fits one brick)");
    assert!(!dir.join("scan.zarr.partial").exists());
    let store = StoreVolume::open(&out).unwrap();
    assert_eq!(store.spacing(), [0.5, 0.75, 1.0]);
    let (constant, bricks) = same_as_explicit(&store, &grid, 0.0);
    println!("{constant} nodes constant from the summary, {bricks} bricks equal bit for bit");
    assert!(constant > 0 && bricks > 0);
    println!("{} tiles read whole equal their bricks", tiles_equal_their_bricks(&store));
    // The store holds what the shape needs, and never overwrites.
    let again = import(&GridSource(grid), &out, &quiet());
    assert!(matches!(again, Err(StoreError::Import { .. })), "an existing store must not be overwritten: {again:?}");
    assert!(StoreVolume::open(&out).is_ok());
}

/// An 8-bit raw file is read in place and stored as uint8: the finest level is the raw
/// loader's `v / 255` exactly; the coarser levels are the means rounded to 8 bits.
#[test]
fn raw_u8_import_is_exact_at_the_finest_level() {
    let dir = scratch("raw");
    let dims = [37u32, 20, 50];
    let mut r = Rng(3);
    let bytes: Vec<u8> = (0..dims.iter().product::<u32>()).map(|i| if i % 7 == 0 { 0 } else { (r.next() * 255.0) as u8 }).collect();
    let raw = dir.join("v.raw");
    std::fs::write(&raw, &bytes).unwrap();
    let spec = RawSpec { dims, sample: SampleType::U8, endian: Endian::Little, spacing: [1.0; 3] };
    let src = RawSource::open(&raw, spec).unwrap();
    assert!(src.eight_bit());
    let out = dir.join("v.zarr");
    import(&src, &out, &quiet()).unwrap();
    let store = StoreVolume::open(&out).unwrap();
    let grid = load_raw(&raw, &spec).unwrap();
    let ex = ExplicitVolume::new(&grid, 2, 16, 1).unwrap();
    let ml = store.info().max_level;
    for key in keys(ml).filter(|k| k.level == ml) {
        let ((ps, bs), (pe, be)) = (produce(&store, key), produce(&ex, key));
        if ps.content == NodeContent::Brick && pe.content == NodeContent::Brick {
            assert!(bs.iter().zip(&be).all(|(a, b)| a[0].to_bits() == b[0].to_bits()), "{key:?}");
        }
    }
    // Coarser: each level rounds its mean once more to 8 bits.
    same_as_explicit(&store, &grid, 3.0 / 255.0);
}

/// A producer baked at one level: the store's finest bricks are the producer's lattice at
/// that level, voxel for voxel, all four material channels.
#[test]
fn baked_producer_matches_its_lattice() {
    let dir = scratch("bake");
    let desc = gigavoxels::scene::builtin::scene("cloud").unwrap();
    let (producer, _) = gigavoxels::scene::load::make_producer(&desc.volumes[0].producer, Path::new(".")).unwrap();
    let info = producer.info();
    let level = (0..=info.max_level).rev().find(|&l| info.voxels_per_axis(l) <= 64).unwrap();
    let src = ProducerSource { producer: producer.clone(), level };
    let side = info.voxels_per_axis(level);
    let lattice = src.read([0; 3], [side; 3]).unwrap();
    let out = dir.join("cloud.zarr");
    let report = import(&src, &out, &quiet()).unwrap();
    assert_eq!(report.channels, 4);
    let store = StoreVolume::open(&out).unwrap();
    let si = store.info();
    assert_eq!((si.kind, si.sigma_scale), (info.kind, info.sigma_scale));
    let m = si.m as u64;
    let last = si.voxels_per_axis(si.max_level) - 1;
    let bs = si.brick_side() as u64;
    for key in keys(si.max_level).filter(|k| k.level == si.max_level) {
        let (p, b) = produce(&store, key);
        for i in 0..b.len() as u64 {
            let v = [i % bs, (i / bs) % bs, i / (bs * bs)];
            let g = [0, 1, 2].map(|a| (key.coord[a] * m + v[a]).saturating_sub(APRON as u64).min(last));
            let want: [f32; 4] = if g.iter().any(|&x| x >= side) {
                [0.0; 4]
            } else {
                let o = ((g[0] + side * (g[1] + side * g[2])) * 4) as usize;
                [lattice[o], lattice[o + 1], lattice[o + 2], lattice[o + 3]]
            };
            let got = match p.content {
                NodeContent::Brick => b[i as usize],
                NodeContent::Constant(c) => c,
                NodeContent::Empty => [0.0; 4],
            };
            assert_eq!(got, want, "{key:?} voxel {v:?}");
        }
    }
}

/// Writes a Zarr v2 / OME-Zarr 0.4 store by hand, as another pipeline would: `(c, z, y, x)`
/// with one channel, big-endian uint16, gzip, chunks of 20³ — nothing this engine chose.
fn third_party_v2(root: &Path, grid: &ScalarGrid, q: &[u16]) {
    let [dx, dy, dz] = grid.dims.map(|d| d as usize);
    std::fs::create_dir_all(root.join("0")).unwrap();
    std::fs::write(root.join(".zgroup"), r#"{"zarr_format": 2}"#).unwrap();
    let attrs = serde_json::json!({"multiscales": [{"version": "0.4", "axes": [
        {"name": "c", "type": "channel"}, {"name": "z", "type": "space"}, {"name": "y", "type": "space"}, {"name": "x", "type": "space"}],
        "datasets": [{"path": "0", "coordinateTransformations": [{"type": "scale", "scale": [1.0, 2.0, 2.0, 2.0]}]}]}]});
    std::fs::write(root.join(".zattrs"), attrs.to_string()).unwrap();
    let c = 20usize;
    let zarray = serde_json::json!({"zarr_format": 2, "shape": [1, dz, dy, dx], "chunks": [1, c, c, c], "dtype": ">u2",
        "compressor": {"id": "gzip", "level": 1}, "fill_value": 0, "order": "C", "filters": null, "dimension_separator": "."});
    std::fs::write(root.join("0/.zarray"), zarray.to_string()).unwrap();
    for cz in 0..dz.div_ceil(c) {
        for cy in 0..dy.div_ceil(c) {
            for cx in 0..dx.div_ceil(c) {
                let mut raw = Vec::with_capacity(c * c * c * 2);
                for z in 0..c {
                    for y in 0..c {
                        for x in 0..c {
                            let (gx, gy, gz) = (cx * c + x, cy * c + y, cz * c + z);
                            let v = if gx < dx && gy < dy && gz < dz { q[gx + dx * (gy + dy * gz)] } else { 0 };
                            raw.extend_from_slice(&v.to_be_bytes());
                        }
                    }
                }
                let mut enc = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
                enc.write_all(&raw).unwrap();
                std::fs::write(root.join(format!("0/0.{cz}.{cy}.{cx}")), enc.finish().unwrap()).unwrap();
            }
        }
    }
}

/// A third-party OME 0.4 store with one level, no summary: the coarse levels are filtered
/// in memory, the finest bricks are read chunk-crossing, and the picture data equals the
/// explicit volume of the same samples.
#[test]
fn third_party_zarr_v2_store_reads_as_it_is() {
    let dir = scratch("v2");
    let grid = scan();
    let q: Vec<u16> = grid.data.iter().map(|v| (v * 65535.0).round() as u16).collect();
    let root = dir.join("other.zarr");
    third_party_v2(&root, &grid, &q);
    let store = StoreVolume::open(&root).unwrap();
    assert_eq!(store.layout().version, "0.4");
    assert_eq!(store.spacing(), [2.0; 3]);
    let exact = ScalarGrid { data: q.iter().map(|&v| v as f32 / 65535.0).collect(), ..grid };
    // Bit for bit: the coarse levels are filtered in memory with the explicit volume's f64 means.
    let (constant, bricks) = same_as_explicit(&store, &exact, 0.0);
    println!("v2 store: {constant} constant nodes (finest level, from the reads), {bricks} bricks");
    assert!(constant > 0, "finest bricks that read one value must be found constant");
}

/// F2: malformed metadata is an error at open naming the file and the field.
#[test]
fn malformed_metadata_names_the_file_and_field() {
    let dir = scratch("meta");
    let good = dir.join("good.zarr");
    import(&GridSource(scan()), &good, &quiet()).unwrap();
    let copy = |name: &str| {
        let to = dir.join(name);
        let status = std::process::Command::new("cp").arg("-r").arg(&good).arg(&to).status().unwrap();
        assert!(status.success());
        to
    };
    let edit = |root: &Path, f: &dyn Fn(&mut serde_json::Value)| {
        let p = root.join("zarr.json");
        let mut v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&p).unwrap()).unwrap();
        f(&mut v);
        std::fs::write(&p, v.to_string()).unwrap();
    };
    let cases: Vec<(PathBuf, &str)> = vec![
        {
            let r = copy("truncated.zarr");
            let p = r.join("zarr.json");
            let text = std::fs::read_to_string(&p).unwrap();
            std::fs::write(&p, &text[..text.len() / 2]).unwrap();
            (r, "zarr.json")
        },
        {
            let r = copy("nomulti.zarr");
            edit(&r, &|v| {
                v["attributes"]["ome"].as_object_mut().unwrap().remove("multiscales");
            });
            (r, "ome.multiscales")
        },
        {
            let r = copy("noaxes.zarr");
            edit(&r, &|v| v["attributes"]["ome"]["multiscales"][0]["axes"] = serde_json::json!([{"name": "a"}, {"name": "b"}, {"name": "x"}]));
            (r, "axes")
        },
        {
            let r = copy("badpath.zarr");
            edit(&r, &|v| v["attributes"]["ome"]["multiscales"][0]["datasets"][1]["path"] = serde_json::json!(17));
            (r, "datasets[1].path")
        },
        {
            let r = copy("badbrick.zarr");
            edit(&r, &|v| v["attributes"]["gigavoxels"]["brick"] = serde_json::json!(1000));
            (r, "gigavoxels.brick")
        },
        {
            let r = copy("badlevel.zarr");
            edit(&r, &|v| {
                let d = v["attributes"]["ome"]["multiscales"][0]["datasets"].as_array_mut().unwrap();
                d.swap(1, 2);
            });
            (r, "datasets[1]")
        },
    ];
    for (root, field) in cases {
        let e = StoreVolume::open(&root).err().unwrap_or_else(|| panic!("{} opened", root.display())).to_string();
        println!("{e}");
        assert!(e.contains(&root.display().to_string()), "the error must name the store's file: {e}");
        assert!(e.contains(field), "the error must name `{field}`: {e}");
    }
    let missing = StoreVolume::open(&dir.join("nothing.zarr")).err().unwrap().to_string();
    assert!(missing.contains("nothing.zarr"), "{missing}");
}

/// Every file under `root`, largest first.
fn files(root: &Path) -> Vec<(u64, PathBuf)> {
    let mut out = Vec::new();
    let mut stack = vec![root.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap().flatten() {
            let p = e.path();
            if p.is_dir() {
                stack.push(p);
            } else if p.file_name().is_some_and(|n| n != "zarr.json") {
                out.push((e.metadata().unwrap().len(), p));
            }
        }
    }
    out.sort_by(|a, b| b.cmp(a));
    out
}

/// F1: flipped bits in a chunk fail its crc32c; the bricks that read it fail with an error
/// naming the store, are counted, and a stream over the store settles with them drawn
/// coarser (nothing asked for again), every pixel finite.
#[test]
fn corrupt_chunk_fails_its_checksum_and_is_drawn_coarser() {
    let dir = scratch("corrupt");
    let out = dir.join("c.zarr");
    import(&GridSource(scan()), &out, &quiet()).unwrap();
    // Flip 8 bytes a third into the largest shard of datasets 0 and 1.
    let mut shard = PathBuf::new();
    for level in ["0", "1"] {
        let (len, path) = files(&out.join(level)).remove(0);
        let mut bytes = std::fs::read(&path).unwrap();
        for b in &mut bytes[len as usize / 3..len as usize / 3 + 8] {
            *b ^= 0x5a;
        }
        std::fs::write(&path, &bytes).unwrap();
        shard = path;
    }
    let store = Arc::new(StoreVolume::open(&out).unwrap());
    let ml = store.info().max_level;
    let mut errors = Vec::new();
    for key in keys(ml).filter(|k| k.level == ml) {
        let mut b = vec![[0f32; 4]; store.info().brick_len()];
        if let Err(e) = store.try_produce(key, &mut b) {
            errors.push(e);
        }
    }
    println!("{} finest bricks failed; first: {:?}", errors.len(), errors.first());
    assert!(!errors.is_empty(), "flipped bits in {} must fail a checksum", shard.display());
    assert!(errors.iter().all(|e| e.contains(&out.display().to_string())), "errors must name the store");
    assert_eq!(store.failures(), errors.len() as u64);
    // Streamed: the failed tiles are tried again, then given up (their parents terminal);
    // the stream settles.
    let mut desc = gigavoxels::scene::builtin::scene("brain").unwrap();
    desc.settings.width = 48;
    desc.settings.height = 48;
    // Close to the data, which fills the lattice's low corner (70×45×38 of 128^3).
    desc.camera.position = [-0.23, -0.32, 0.25];
    desc.camera.look_at = [-0.23, -0.32, -0.35];
    desc.volumes[0].producer = gigavoxels::scene::ProducerDesc::Store(gigavoxels::scene::StoreDesc { path: out.clone(), ..Default::default() });
    let mut volumes = gigavoxels::scene::load::stream_scene(&desc, Path::new(".")).unwrap();
    let mut failed = 0;
    let mut quiet_frames = 0;
    for _ in 0..30 {
        let (image, frames) = gigavoxels::cache::stream::stream_cpu(
            &mut volumes,
            &desc.camera,
            &desc.settings,
            &desc.streaming,
            gigavoxels::cache::FeedbackMode::UsageStamps,
            5,
            1,
        );
        failed += frames.iter().map(|f| f.failed).sum::<u64>();
        assert!(image.pixels.iter().all(|p| p.iter().all(|c| c.is_finite())));
        // Settled: nothing asked for, and no failed tile waiting to be tried again.
        quiet_frames = if frames.iter().all(|f| f.requests == 0 && f.retrying == 0) { quiet_frames + 1 } else { 0 };
        if quiet_frames >= 2 {
            break;
        }
    }
    println!("streamed: {failed} tiles failed; settled: {}; resident {} tiles", quiet_frames >= 2, volumes[0].cache.resident_tiles());
    assert!(failed > 0, "the corrupt chunk must fail tiles in the stream");
    assert!(quiet_frames >= 2, "a failed read must not be asked for forever");
    volumes[0].cache.check().unwrap();
}

/// A source that fails after some reads: a disk that fills up, a file cut short.
struct Failing {
    inner: GridSource,
    left: std::sync::atomic::AtomicU32,
}

impl Source for Failing {
    fn dims(&self) -> [u64; 3] {
        self.inner.dims()
    }
    fn channels(&self) -> usize {
        1
    }
    fn read(&self, lo: [u64; 3], hi: [u64; 3]) -> Result<Vec<f32>, String> {
        if self.left.fetch_sub(1, std::sync::atomic::Ordering::Relaxed) == 0 {
            return Err("No space left on device (injected)".into());
        }
        self.inner.read(lo, hi)
    }
}

/// F3: an import that fails midway leaves no store that opens, and says why.
#[test]
fn failed_import_leaves_no_valid_looking_store() {
    let dir = scratch("fail");
    let out = dir.join("f.zarr");
    let big = ScalarGrid { dims: [300, 20, 20], spacing: [1.0; 3], data: vec![0.25; 300 * 400] };
    let src = Failing { inner: GridSource(big), left: 1.into() };
    let e = import(&src, &out, &quiet()).unwrap_err().to_string();
    println!("{e}");
    assert!(e.contains("f.zarr") && e.contains("No space left"), "{e}");
    assert!(!out.exists(), "a failed import must not leave the store");
    assert!(!dir.join("f.zarr.partial").exists(), "nor its partial directory");
    // A write that cannot happen (the parent is a file): a clear error, nothing left.
    let blocked = dir.join("file");
    std::fs::write(&blocked, b"x").unwrap();
    let e = import(&GridSource(scan()), &blocked.join("s.zarr"), &quiet()).unwrap_err().to_string();
    assert!(e.contains("s.zarr"), "{e}");
}

/// Through the Bevy stages on the GPU (lavapipe in CI): the brain scan imported into a
/// store streams from empty pools to its preload, every brick read through the RAM tier
/// (which the diagnostics report).
#[test]
fn gpu_streams_a_store_to_its_preload() {
    use gigavoxels::cache::StreamingConfig;
    use gigavoxels::components::Residency;
    use gigavoxels::headless::{GpuOptions, render_gpu_opts};
    use gigavoxels::scene::{ProducerDesc, StoreDesc};
    let dir = scratch("gpu");
    let mut desc = gigavoxels::scene::builtin::scene("brain").unwrap();
    let ProducerDesc::File(f) = &desc.volumes[0].producer else { panic!("the brain scene reads a file") };
    let grid = gigavoxels::production::volume_file::load_volume(&f.path, f.raw.as_ref()).unwrap();
    let out = dir.join("brain.zarr");
    let report = import(&GridSource(grid), &out, &quiet()).unwrap();
    println!("brain import: {report:?}");
    desc.volumes[0].producer = ProducerDesc::Store(StoreDesc { path: out, ..StoreDesc::default() });
    desc.settings.width = 64;
    desc.settings.height = 64;
    desc.streaming = StreamingConfig { pool: gigavoxels::structure::TreeLimits { node_tiles: 2048, brick_slots: 1024 }, ..StreamingConfig::default() };
    let opts = GpuOptions { residency: Residency::Streaming(desc.streaming), max_frames: 150, ..GpuOptions::default() };
    let frame = render_gpu_opts(&desc, &opts, |_| {}).expect("a GPU adapter (lavapipe in CI) and a streamed frame");
    let scene = gigavoxels::scene::load::build_scene(desc.clone(), Path::new(".")).unwrap();
    let volumes: Vec<_> = scene.volumes.into_iter().map(|v| v.with_gpu_bricks()).collect();
    let preload = gigavoxels::reference::render::render_cpu(&volumes, &desc.camera, &desc.settings).unwrap().0;
    let (mean, p95) = common::flip(&preload, &frame.image);
    let misses: u64 = frame.stream.iter().map(|s| s.ram_misses).sum();
    let hits: u64 = frame.stream.iter().map(|s| s.ram_hits).sum();
    let bytes = frame.stream.last().unwrap().ram_bytes;
    println!(
        "store on {}: converged at {:?}; FLIP vs preload {mean:.4}/{p95:.4}; RAM tier {misses} misses, {hits} hits, {bytes} B",
        frame.adapter, frame.converged_at
    );
    assert!(frame.converged_at.is_some(), "still requesting after 150 frames");
    assert!(mean <= 0.01, "the streamed store differs from its preload: FLIP {mean}");
    assert!(misses > 0 && bytes > 0, "the tiles must pass through the RAM tier");
}

/// A Zarr v3 / OME 0.5 store another writer made: blosc (BloscLZ, byte shuffle), 24³
/// chunks unrelated to the bricks, no sharding, no summary. It reads as the explicit volume.
#[test]
fn third_party_zarr_v3_blosc_store_reads_as_it_is() {
    use zarrs::array::codec::{BloscCodec, BloscCompressionLevel, BloscCompressor, BloscShuffleMode};
    let dir = scratch("blosc");
    let root = dir.join("blosc.zarr");
    std::fs::create_dir_all(&root).unwrap();
    let store = Arc::new(zarrs::filesystem::FilesystemStore::new(&root).unwrap());
    let grid = scan();
    let [x, y, z] = grid.dims.map(|d| d as u64);
    let blosc = BloscCodec::new(BloscCompressor::BloscLZ, BloscCompressionLevel::try_from(5u8).unwrap(), None, BloscShuffleMode::Shuffle, Some(4)).unwrap();
    let array = zarrs::array::ArrayBuilder::new(vec![z, y, x], vec![24u64, 24, 24], zarrs::array::data_type::float32(), 0f32)
        .bytes_to_bytes_codecs(vec![Arc::new(blosc)])
        .build(store.clone(), "/s0")
        .unwrap();
    array.store_metadata().unwrap();
    array.store_array_subset(&array.subset_all(), grid.data.as_slice()).unwrap();
    let mut group = zarrs::group::GroupBuilder::new().build(store.clone(), "/").unwrap();
    let attrs = serde_json::json!({"ome": {"version": "0.5", "multiscales": [{"axes": [
        {"name": "z", "type": "space"}, {"name": "y", "type": "space"}, {"name": "x", "type": "space"}],
        "datasets": [{"path": "s0", "coordinateTransformations": [{"type": "scale", "scale": [1.0, 0.75, 0.5]}]}]}]}});
    group.attributes_mut().extend(attrs.as_object().unwrap().clone());
    group.store_metadata().unwrap();
    let volume = StoreVolume::open(&root).unwrap();
    assert_eq!(volume.layout().version, "0.5");
    assert_eq!(volume.spacing(), [0.5, 0.75, 1.0]);
    let (constant, bricks) = same_as_explicit(&volume, &grid, 0.0);
    println!("blosc v3 store: {constant} constant nodes, {bricks} bricks; {} tiles read whole equal their bricks", tiles_equal_their_bricks(&volume));
    assert!(bricks > 0);
}
