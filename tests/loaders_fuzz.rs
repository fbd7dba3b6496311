//! Every loader of user files, fed arbitrary and mutated bytes, returns a clear error or loads;
//! it never panics and never sizes an allocation by a header value alone.
//!
//! Loaders: NIfTI-1 (`load_nifti`, `load_volume`; `.nii` and `.nii.gz`), headerless raw
//! (`load_raw` / `load_volume` with a [`RawSpec`], absurd dims included), scene files
//! (`parse_scene` on text, `read_scene` on a file; RON and TOML), hypertexture materials
//! (`read_material`, RON) and Wavefront OBJ (`parse_obj`, `load_obj`).
//!
//! Inputs are valid seeds — the files in `assets/`, the README's RON scene, every built-in scene
//! written as RON and TOML, small NIfTI files built here in both byte orders with and without an
//! extension — changed by 1–8 edits: bit flips, byte sets, inserted random bytes or syntax tokens,
//! deletions, truncation and, for NIfTI, a header field (dims, datatype, bitpix, pixdim,
//! vox_offset, scaling, magic, extender, extension size) overwritten with a boundary or random
//! value. Plus fully arbitrary bytes. Loaders that read a path get the bytes in a uniquely named
//! file under `std::env::temp_dir()`.
//!
//! What each case checks:
//! * no panic (proptest reports and shrinks a panicking input), and for NIfTI not the loader's
//!   own catch-all for a panic inside the `nifti` crate either;
//! * an error names the file it is about;
//! * a load is consistent: `dims` in `1..=MAX_DIM`, one sample per voxel, samples in `[0,1]`;
//!   mesh indices name defined vertices and positions are finite;
//! * the largest single allocation the call requests (a counting global allocator, per thread;
//!   failed requests count) is bounded by the data: at most `16 × bytes + 1 MiB`, where a gzip
//!   file's bytes include what it inflates to. A header claiming 8192³ voxels, or a 1 MiB
//!   extension, in a 1 KiB file must be an error *before* anything of that size is reserved.
//!
//! Case counts (the whole file runs in 1–4 s on a shared 2-core machine, dev profile): NIfTI
//! 512 `.nii`, 256 `.nii.gz` from small seeds, 16 from the real 8.6 MB MNI scan, 256 arbitrary;
//! raw 512; scenes 512 text, 256 file; materials 256; OBJ 512 text, 128 file, 256 arbitrary.
//! Scene and material parsers also get 100 000 nested brackets (a recursion limit, no overflow).
//! `GIGAVOXELS_FUZZ_SCALE=k` multiplies every count (a longer hunt: k = 40 took about a minute).
//! Inputs that once broke a loader are kept below as plain regression tests.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

use gigavoxels::production::mesh_sdf::{MeshError, load_obj, parse_obj};
use gigavoxels::production::volume_file::{Endian, MAX_DIM, RawSpec, SampleType, ScalarGrid, VolumeError, load_nifti, load_raw, load_volume};
use gigavoxels::scene::builtin;
use gigavoxels::scene::load::{SceneError, parse_scene, read_material, read_scene};
use proptest::prelude::*;
use proptest::test_runner::Config;

/// `cases` proptest cases, times `GIGAVOXELS_FUZZ_SCALE` (default 1) for a longer hunt; failures
/// are not persisted (inputs worth keeping become regression tests below).
fn config(cases: u32) -> Config {
    let scale = std::env::var("GIGAVOXELS_FUZZ_SCALE").ok().and_then(|s| s.parse().ok()).unwrap_or(1);
    Config { cases: cases * scale, failure_persistence: None, ..Config::default() }
}

// ---------------------------------------------------------------- allocation probe

/// The system allocator, remembering per thread the largest single request since the last
/// [`largest_allocation`] reset (failed requests count: a `try_reserve` of 512 GiB is an attempt).
struct Probe;

thread_local! {
    static LARGEST: Cell<usize> = const { Cell::new(0) };
}

fn note(size: usize) {
    let _ = LARGEST.try_with(|m| m.set(m.get().max(size)));
}

unsafe impl GlobalAlloc for Probe {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        note(layout.size());
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        note(layout.size());
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        note(new_size);
        unsafe { System.realloc(ptr, layout, new_size) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static PROBE: Probe = Probe;

/// Runs `f`, returning its result and the largest single allocation it requested.
fn largest_allocation<T>(f: impl FnOnce() -> T) -> (T, usize) {
    LARGEST.with(|m| m.set(0));
    let r = f();
    (r, LARGEST.with(Cell::get))
}

const MIB: usize = 1 << 20;

fn bound(input: usize) -> usize {
    16 * input + MIB
}

/// A gzip file's data is what it inflates to.
fn gz_bound(gz: &[u8]) -> usize {
    bound(gz.len() + inflated_len(gz))
}

// ---------------------------------------------------------------- inputs

fn asset(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("assets").join(rel)
}

/// A fresh file under the temp folder holding `bytes`; removed on drop.
struct TempFile(PathBuf);

impl TempFile {
    fn new(name: &str, bytes: &[u8]) -> TempFile {
        static NEXT: AtomicUsize = AtomicUsize::new(0);
        let n = NEXT.fetch_add(1, Ordering::Relaxed);
        let dir = std::env::temp_dir().join(format!("gigavoxels-fuzz-{}-{n}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join(name);
        std::fs::write(&path, bytes).unwrap();
        TempFile(path)
    }
    fn name(&self) -> String {
        self.0.file_name().unwrap().to_string_lossy().into_owned()
    }
}

impl Drop for TempFile {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(self.0.parent().unwrap());
    }
}

/// Syntax pieces of RON, TOML and OBJ, and numbers at the edges of their types.
const TOKENS: &[&str] = &[
    "(",
    ")",
    "[",
    "]",
    "{",
    "}",
    ",",
    ":",
    "=",
    "\"",
    "'''",
    "Some(",
    "None",
    "true",
    "#",
    "\n",
    "\r\n",
    "v ",
    "f ",
    "/",
    "//",
    "-1",
    "0",
    "1e400",
    "nan",
    "inf",
    "-inf",
    "4294967296",
    "-9223372036854775809",
    "18446744073709551616",
    "é",
    "\u{0}",
    "[[volumes]]",
    "file(",
    "menger(",
    "max_level: 60",
];

/// One change to a byte string. Positions are taken modulo the length (plus one for inserts).
#[derive(Clone, Debug)]
enum Edit {
    Flip(usize, u8),
    Set(usize, u8),
    Insert(usize, Vec<u8>),
    Token(usize, usize),
    Delete(usize, usize),
    Truncate(usize),
    /// A NIfTI header field ([`FIELDS`] index) set to a value, in the seed's byte order or not.
    Field(usize, u32, bool),
}

/// NIfTI-1 header fields: (offset, width, is f32).
const FIELDS: &[(usize, usize, bool)] = &[
    (0, 4, false),   // sizeof_hdr
    (40, 2, false),  // dim[0]
    (42, 2, false),  // dim[1]
    (44, 2, false),  // dim[2]
    (46, 2, false),  // dim[3]
    (48, 2, false),  // dim[4]
    (54, 2, false),  // dim[7]
    (70, 2, false),  // datatype
    (72, 2, false),  // bitpix
    (80, 4, true),   // pixdim[1]
    (108, 4, true),  // vox_offset
    (112, 4, true),  // scl_slope
    (116, 4, true),  // scl_inter
    (344, 4, false), // magic
    (348, 4, false), // extender
    (352, 4, false), // first extension's esize
    (356, 4, false), // first extension's ecode
];

fn edge_int() -> impl Strategy<Value = u32> {
    prop_oneof![
        prop::sample::select(vec![
            0u32,
            1,
            2,
            3,
            4,
            7,
            8,
            9,
            16,
            32,
            64,
            255,
            256,
            352,
            368,
            8191,
            8192,
            8193,
            32767,
            32768,
            65535,
            0x7fff_ffff,
            0x8000_0000,
            0xffff_ffff,
            0x0031_2b6e, // "n+1\0" read little-endian
        ]),
        any::<u32>(),
    ]
}

fn edge_float() -> impl Strategy<Value = u32> {
    prop_oneof![
        prop::sample::select(vec![
            0.0f32,
            -0.0,
            1.0,
            -1.0,
            0.5,
            352.0,
            368.0,
            351.9,
            1e9,
            3e9,
            1e30,
            -1e30,
            f32::NAN,
            f32::INFINITY,
            f32::NEG_INFINITY,
            f32::MIN_POSITIVE
        ])
        .prop_map(f32::to_bits),
        any::<u32>(),
    ]
}

/// A position: mostly within the first 368 bytes (a NIfTI header and its first extension), or anywhere.
fn pos(head_bias: bool) -> BoxedStrategy<usize> {
    if head_bias { prop_oneof![3 => 0usize..368, 1 => any::<usize>()].boxed() } else { any::<usize>().boxed() }
}

fn edit(head_bias: bool, fields: bool) -> BoxedStrategy<Edit> {
    let bytes = prop_oneof![
        2 => (pos(head_bias), 0u8..8).prop_map(|(p, b)| Edit::Flip(p, b)),
        2 => (pos(head_bias), any::<u8>()).prop_map(|(p, v)| Edit::Set(p, v)),
        1 => (pos(head_bias), prop::collection::vec(any::<u8>(), 1..16)).prop_map(|(p, v)| Edit::Insert(p, v)),
        2 => (pos(head_bias), 0..TOKENS.len()).prop_map(|(p, t)| Edit::Token(p, t)),
        1 => (pos(head_bias), 1usize..64).prop_map(|(p, n)| Edit::Delete(p, n)),
        1 => pos(head_bias).prop_map(Edit::Truncate),
    ];
    if !fields {
        return bytes.boxed();
    }
    let field = (0..FIELDS.len()).prop_flat_map(|f| {
        let value = if FIELDS[f].2 { edge_float().boxed() } else { edge_int().boxed() };
        (Just(f), value, prop::bool::weighted(0.2))
    });
    prop_oneof![1 => bytes, 1 => field.prop_map(|(f, v, swap)| Edit::Field(f, v, swap))].boxed()
}

fn edits(head_bias: bool, fields: bool) -> impl Strategy<Value = Vec<Edit>> {
    prop::collection::vec(edit(head_bias, fields), 1..=8)
}

/// `seed` with `edits` applied in order; `big` is the seed's byte order (for header fields).
fn apply(seed: &[u8], edits: &[Edit], big: bool) -> Vec<u8> {
    let mut b = seed.to_vec();
    for e in edits {
        let at = |p: usize, b: &Vec<u8>| p % (b.len() + 1);
        match e {
            Edit::Flip(p, bit) if !b.is_empty() => {
                let i = p % b.len();
                b[i] ^= 1 << bit;
            }
            Edit::Set(p, v) if !b.is_empty() => {
                let i = p % b.len();
                b[i] = *v;
            }
            Edit::Insert(p, v) => {
                let i = at(*p, &b);
                b.splice(i..i, v.iter().copied());
            }
            Edit::Token(p, t) => {
                let i = at(*p, &b);
                b.splice(i..i, TOKENS[*t].bytes());
            }
            Edit::Delete(p, n) => {
                let i = at(*p, &b);
                let end = (i + n).min(b.len());
                b.drain(i..end);
            }
            Edit::Truncate(p) => {
                let i = at(*p, &b);
                b.truncate(i);
            }
            Edit::Field(f, v, swap) => {
                let (off, width, _) = FIELDS[*f];
                let bytes = if big != *swap { v.to_be_bytes()[4 - width..].to_vec() } else { v.to_le_bytes()[..width].to_vec() };
                if b.len() < off + width {
                    b.resize(off + width, 0);
                }
                b[off..off + width].copy_from_slice(&bytes);
            }
            _ => {}
        }
    }
    b
}

fn gzip(bytes: &[u8]) -> Vec<u8> {
    let mut e = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
    e.write_all(bytes).unwrap();
    e.finish().unwrap()
}

/// How many bytes a (possibly corrupt) gzip stream inflates to before its first error.
fn inflated_len(bytes: &[u8]) -> usize {
    let mut out = Vec::new();
    let _ = std::io::Read::read_to_end(&mut std::io::Read::take(flate2::read::GzDecoder::new(bytes), 1 << 28), &mut out);
    out.len()
}

// ---------------------------------------------------------------- NIfTI

/// A NIfTI-1 single file (`n+1`): `dims` of `datatype` (code, bytes per sample), optionally one
/// 16-byte extension, samples `data`, in either byte order.
fn nifti(dims: [u16; 3], datatype: i16, size: usize, extension: bool, big: bool, data: &[u8]) -> Vec<u8> {
    let mut h = vec![0u8; 352];
    let put = |h: &mut Vec<u8>, off: usize, b: &[u8]| h[off..off + b.len()].copy_from_slice(b);
    let i16b = |v: i16| if big { v.to_be_bytes() } else { v.to_le_bytes() };
    let f32b = |v: f32| if big { v.to_be_bytes() } else { v.to_le_bytes() };
    put(&mut h, 0, &if big { 348i32.to_be_bytes() } else { 348i32.to_le_bytes() });
    for (i, d) in [3, dims[0] as i16, dims[1] as i16, dims[2] as i16, 1, 1, 1, 1].into_iter().enumerate() {
        put(&mut h, 40 + 2 * i, &i16b(d));
    }
    put(&mut h, 70, &i16b(datatype));
    put(&mut h, 72, &i16b(8 * size as i16));
    for (i, s) in [1.0f32, 1.5, 2.0, 0.5].into_iter().enumerate() {
        put(&mut h, 76 + 4 * i, &f32b(s));
    }
    put(&mut h, 108, &f32b(if extension { 368.0 } else { 352.0 }));
    put(&mut h, 344, b"n+1\0");
    if extension {
        h[348] = 1;
        h.extend_from_slice(&if big { 16i32.to_be_bytes() } else { 16i32.to_le_bytes() });
        h.extend_from_slice(&[0; 12]);
    }
    assert_eq!(data.len(), dims.iter().map(|&d| d as usize).product::<usize>() * size);
    h.extend_from_slice(data);
    h
}

/// Valid NIfTI seeds: (bytes, big-endian).
fn nifti_seeds() -> Vec<(Vec<u8>, bool)> {
    let ramp = |n: usize| (0..n).map(|i| (i * 37 % 251) as u8).collect::<Vec<u8>>();
    let floats: Vec<u8> = (0..64).flat_map(|i| (i as f32 * 0.25 - 3.0).to_le_bytes()).collect();
    let floats_be: Vec<u8> = (0..64).flat_map(|i| (i as f32 * 0.25 - 3.0).to_be_bytes()).collect();
    vec![
        (std::fs::read(asset("volumes/anatomical.nii")).unwrap(), true),
        (nifti([8, 8, 8], 2, 1, false, false, &ramp(512)), false),
        (nifti([4, 4, 4], 16, 4, true, false, &floats), false),
        (nifti([4, 4, 4], 16, 4, true, true, &floats_be), true),
        (nifti([5, 3, 2], 512, 2, false, true, &ramp(60)), true),
    ]
}

fn check_grid(grid: &ScalarGrid) {
    assert!(grid.dims.iter().all(|&d| (1..=MAX_DIM).contains(&d)), "dims {:?}", grid.dims);
    assert_eq!(grid.data.len() as u64, grid.dims.iter().map(|&d| d as u64).product::<u64>());
    assert!(grid.data.iter().all(|s| (0.0..=1.0).contains(s)), "samples outside [0,1]");
    assert!(grid.spacing.iter().all(|s| s.is_finite() && *s > 0.0), "spacing {:?}", grid.spacing);
}

/// Loads `bytes` as a NIfTI file named `name` (through `load_volume` when `by_extension`) and
/// checks the outcome; `limit` bounds the largest allocation. True when it loaded.
fn nifti_case(name: &str, bytes: &[u8], by_extension: bool, limit: usize) -> bool {
    let file = TempFile::new(name, bytes);
    let (result, largest) = largest_allocation(|| if by_extension { load_volume(&file.0, None) } else { load_nifti(&file.0) });
    assert!(largest <= limit, "{name}: a {} byte file made a {largest} byte allocation ({result:?})", bytes.len());
    match result {
        Ok(grid) => {
            check_grid(&grid);
            true
        }
        Err(e) => {
            let msg = e.to_string();
            assert!(msg.contains(&file.name()), "error does not name the file: {msg}");
            assert!(!msg.contains("the NIfTI reader failed"), "the nifti crate panicked: {msg}");
            false
        }
    }
}

#[test]
fn nifti_seeds_load() {
    for (i, (seed, _)) in nifti_seeds().iter().enumerate() {
        assert!(nifti_case(&format!("seed{i}.nii"), seed, false, bound(seed.len())), "seed {i}");
        let gz = gzip(seed);
        assert!(nifti_case(&format!("seed{i}.nii.gz"), &gz, true, gz_bound(&gz)), "seed {i} gzipped");
    }
    let grid = load_nifti(&asset("volumes/anatomical.nii")).unwrap();
    assert_eq!(grid.dims, [33, 41, 25]);
}

proptest! {
    #![proptest_config(config(512))]

    #[test]
    fn nifti_mutated_never_panics(seed in 0usize..5, edits in edits(true, true), by_extension: bool) {
        let (bytes, big) = &nifti_seeds()[seed];
        let input = apply(bytes, &edits, *big);
        nifti_case("fuzz.nii", &input, by_extension, bound(input.len()));
    }
}

proptest! {
    #![proptest_config(config(256))]

    /// Mutations of the decompressed stream (re-gzipped) and of the gzip bytes themselves.
    #[test]
    fn nifti_gz_mutated_never_panics(seed in 0usize..5, edits in edits(true, true), compressed: bool) {
        let (bytes, big) = &nifti_seeds()[seed];
        let input = if compressed { apply(&gzip(bytes), &edits, *big) } else { gzip(&apply(bytes, &edits, *big)) };
        nifti_case("fuzz.nii.gz", &input, true, gz_bound(&input));
    }

    #[test]
    fn nifti_arbitrary_bytes_never_panic(bytes in prop::collection::vec(any::<u8>(), 0..1024), gz: bool) {
        nifti_case(if gz { "any.nii.gz" } else { "any.nii" }, &bytes, false, if gz { gz_bound(&bytes) } else { bound(bytes.len()) });
    }
}

proptest! {
    #![proptest_config(config(16))]

    /// The real 8.6 MB scan, its gzip bytes changed (cut, flipped, spliced).
    #[test]
    fn nifti_real_gz_mutated_never_panics(edits in edits(false, false)) {
        static MNI: std::sync::OnceLock<Vec<u8>> = std::sync::OnceLock::new();
        let seed = MNI.get_or_init(|| std::fs::read(asset("volumes/mni_icbm152_t1_tal_nlin_sym_09a_converted.nii.gz")).unwrap());
        let input = apply(seed, &edits, false);
        nifti_case("mni.nii.gz", &input, true, gz_bound(&input));
    }
}

// ---------------------------------------------------------------- raw

fn dim() -> impl Strategy<Value = u32> {
    prop_oneof![
        4 => 1u32..12,
        1 => prop::sample::select(vec![0u32, MAX_DIM, MAX_DIM + 1, 1 << 16, 1 << 21, 1 << 31, u32::MAX]),
        1 => any::<u32>(),
    ]
}

fn spec() -> impl Strategy<Value = RawSpec> {
    let sample = prop::sample::select(vec![SampleType::U8, SampleType::U16, SampleType::I16, SampleType::F32]);
    let endian = prop::sample::select(vec![Endian::Little, Endian::Big]);
    let spacing = prop::array::uniform3(edge_float().prop_map(f32::from_bits));
    (prop::array::uniform3(dim()), sample, endian, spacing).prop_map(|(dims, sample, endian, spacing)| RawSpec { dims, sample, endian, spacing })
}

proptest! {
    #![proptest_config(config(512))]

    /// Half the files have exactly the size the spec asks for (when it is small), so they load.
    #[test]
    fn raw_never_panics(spec in spec(), fill in any::<u8>(), exact: bool, len in 0usize..4096, bin: bool) {
        let want = spec.dims.iter().fold(spec.sample.size(), |n, &d| n.saturating_mul(d as u64));
        let len = if exact && want <= 1 << 16 { want as usize } else { len };
        let bytes: Vec<u8> = (0..len).map(|i| (i as u8).wrapping_mul(31) ^ fill).collect();
        let file = TempFile::new(if bin { "fuzz.bin" } else { "fuzz.raw" }, &bytes);
        let (result, largest) = largest_allocation(|| if bin { load_volume(&file.0, Some(&spec)) } else { load_raw(&file.0, &spec) });
        prop_assert!(largest <= bound(len), "{spec:?}: a {len} byte file made a {largest} byte allocation");
        match result {
            Ok(grid) => {
                check_grid(&grid);
                prop_assert_eq!(grid.dims, spec.dims);
            }
            Err(VolumeError::NonFinite { .. }) if spec.sample == SampleType::F32 => {}
            Err(e) => {
                prop_assert!(e.to_string().contains(&file.name()), "{e}");
                let fits = spec.dims.iter().all(|&d| (1..=MAX_DIM).contains(&d)) && want == len as u64;
                prop_assert!(!fits, "{spec:?} with {len} bytes should load: {e}");
            }
        }
    }
}

// ---------------------------------------------------------------- scenes and materials

/// Valid scene texts: (file name, text).
fn scene_seeds() -> Vec<(&'static str, String)> {
    let readme = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("README.md")).unwrap();
    let start = readme.find("```ron\n").expect("README has a RON example") + 7;
    let end = start + readme[start..].find("```").unwrap();
    let mut seeds = vec![("readme.ron", readme[start..end].to_string())];
    for name in builtin::NAMES {
        let desc = builtin::scene(name).unwrap();
        seeds.push(("builtin.ron", ron::ser::to_string_pretty(&desc, Default::default()).unwrap()));
        if let Ok(t) = toml::to_string(&desc) {
            seeds.push(("builtin.toml", t));
        }
    }
    seeds
}

fn scene_seeds_cached() -> &'static [(&'static str, String)] {
    static SEEDS: std::sync::OnceLock<Vec<(&'static str, String)>> = std::sync::OnceLock::new();
    SEEDS.get_or_init(scene_seeds)
}

#[test]
fn scene_seeds_parse() {
    let seeds = scene_seeds_cached();
    assert!(seeds.iter().filter(|s| s.0.ends_with(".toml")).count() >= 5, "built-in scenes write as TOML");
    for (name, text) in seeds {
        parse_scene(text, Path::new(name)).unwrap_or_else(|e| panic!("{name}: {e}\n{text}"));
    }
}

fn check_scene_error(e: &SceneError, name: &str) {
    let msg = e.to_string();
    assert!(msg.contains(name), "error does not name {name}: {msg}");
}

proptest! {
    #![proptest_config(config(512))]

    #[test]
    fn scene_text_never_panics(seed in any::<prop::sample::Index>(), edits in edits(false, false)) {
        let (name, text) = seed.get(scene_seeds_cached());
        let text = String::from_utf8_lossy(&apply(text.as_bytes(), &edits, false)).into_owned();
        let (result, largest) = largest_allocation(|| parse_scene(&text, Path::new(name)));
        prop_assert!(largest <= bound(text.len()), "a {} byte scene made a {largest} byte allocation", text.len());
        if let Err(e) = result {
            check_scene_error(&e, name);
        }
    }
}

proptest! {
    #![proptest_config(config(256))]

    /// Raw bytes on disk (invalid UTF-8 included) through `read_scene`.
    #[test]
    fn scene_file_never_panics(seed in any::<prop::sample::Index>(), edits in edits(false, false), arbitrary in prop::option::weighted(0.2, prop::collection::vec(any::<u8>(), 0..512))) {
        let (name, text) = seed.get(scene_seeds_cached());
        let bytes = arbitrary.unwrap_or_else(|| apply(text.as_bytes(), &edits, false));
        let file = TempFile::new(name, &bytes);
        let (result, largest) = largest_allocation(|| read_scene(file.0.to_str().unwrap()));
        prop_assert!(largest <= bound(bytes.len()), "a {} byte scene made a {largest} byte allocation", bytes.len());
        if let Err(e) = result {
            check_scene_error(&e, &file.name());
        }
    }

    #[test]
    fn material_never_panics(seed: bool, edits in edits(false, false), arbitrary in prop::option::weighted(0.2, prop::collection::vec(any::<u8>(), 0..512))) {
        let seed = asset(if seed { "materials/bunny.hypertexture.ron" } else { "materials/cumulus.hypertexture.ron" });
        let bytes = arbitrary.unwrap_or_else(|| apply(&std::fs::read(seed).unwrap(), &edits, false));
        let file = TempFile::new("fuzz.hypertexture.ron", &bytes);
        let (result, largest) = largest_allocation(|| read_material(&file.0));
        prop_assert!(largest <= bound(bytes.len()), "a {} byte material made a {largest} byte allocation", bytes.len());
        match result {
            Ok(m) => prop_assert!(m.validate().is_ok()),
            Err(e) => prop_assert!(e.contains(&file.name()), "{e}"),
        }
    }
}

#[test]
fn material_seeds_load() {
    for m in ["bunny", "cumulus"] {
        read_material(&asset(&format!("materials/{m}.hypertexture.ron"))).unwrap();
    }
}

// ---------------------------------------------------------------- OBJ

fn teapot() -> &'static str {
    static T: std::sync::OnceLock<String> = std::sync::OnceLock::new();
    T.get_or_init(|| std::fs::read_to_string(asset("meshes/teapot.obj")).unwrap())
}

fn check_mesh(result: Result<gigavoxels::production::mesh_sdf::Mesh, MeshError>, name: &str) {
    match result {
        Ok(mesh) => {
            assert!(!mesh.triangles.is_empty());
            assert!(mesh.triangles.iter().flatten().all(|&i| (i as usize) < mesh.positions.len()), "index past the vertices");
            assert!(mesh.positions.iter().flatten().all(|c| c.is_finite()), "non-finite position");
        }
        Err(e) => assert!(e.to_string().contains(name), "error does not name {name}: {e}"),
    }
}

proptest! {
    #![proptest_config(config(512))]

    #[test]
    fn obj_text_never_panics(edits in edits(false, false)) {
        let text = String::from_utf8_lossy(&apply(teapot().as_bytes(), &edits, false)).into_owned();
        let (result, largest) = largest_allocation(|| parse_obj(&text, "fuzz.obj"));
        prop_assert!(largest <= bound(text.len()), "a {} byte OBJ made a {largest} byte allocation", text.len());
        check_mesh(result, "fuzz.obj");
    }
}

proptest! {
    #![proptest_config(config(256))]

    #[test]
    fn obj_arbitrary_text_never_panics(text in "[vf0-9 ./#eE+-]{0,256}(\n[vf0-9 ./#eE+-]{0,64}){0,32}") {
        let (result, largest) = largest_allocation(|| parse_obj(&text, "any.obj"));
        prop_assert!(largest <= bound(text.len()));
        check_mesh(result, "any.obj");
    }
}

proptest! {
    #![proptest_config(config(128))]

    /// Raw bytes on disk (invalid UTF-8 included) through `load_obj`.
    #[test]
    fn obj_file_never_panics(edits in edits(false, false)) {
        let bytes = apply(teapot().as_bytes(), &edits, false);
        let file = TempFile::new("fuzz.obj", &bytes);
        let (result, largest) = largest_allocation(|| load_obj(&file.0));
        prop_assert!(largest <= bound(bytes.len()));
        check_mesh(result, &file.name());
    }
}

// ---------------------------------------------------------------- regressions

/// Loads `bytes` as `name`, expecting an error that names the file and contains `needle`, with
/// no allocation beyond the data's bound.
fn nifti_rejects(name: &str, bytes: &[u8], needle: &str) {
    let file = TempFile::new(name, bytes);
    let limit = if name.ends_with(".gz") { gz_bound(bytes) } else { bound(bytes.len()) };
    let (result, largest) = largest_allocation(|| load_nifti(&file.0));
    let msg = result.expect_err("a corrupt header loads").to_string();
    assert!(msg.contains(name) && msg.contains(needle), "{msg}");
    assert!(largest <= limit, "{name}: a {} byte file made a {largest} byte allocation ({msg})", bytes.len());
}

/// Found by `nifti_mutated_never_panics`: the `nifti` crate reserves an extension's declared
/// size before reading it (up to 2 GiB from one header field; a negative size wrapped to
/// `usize::MAX`), so a 624 byte file reserved 1 MiB (16 MiB with the size byte-swapped).
#[test]
fn nifti_extension_sizes_are_checked_before_anything_is_reserved() {
    let (seed, _) = &nifti_seeds()[2];
    for (esize, needle) in [(1_058_569u32, "size 1058569"), (1 << 24, "size 16777216"), (u32::MAX, "size -1"), (4, "size 4")] {
        let bytes = apply(seed, &[Edit::Field(15, esize, false)], false);
        nifti_rejects("ext.nii", &bytes, needle);
        nifti_rejects("ext.nii.gz", &gzip(&bytes), needle);
    }
}

/// A header claiming more samples than the file holds (8192³ u8 = 512 GiB in an 864 byte
/// file) is an error before the samples are reserved, `.nii` and `.nii.gz` alike.
#[test]
fn nifti_dims_beyond_the_data_are_an_error_before_anything_is_reserved() {
    let (seed, _) = &nifti_seeds()[1];
    let huge = apply(seed, &[Edit::Field(2, 8192, false), Edit::Field(3, 8192, false), Edit::Field(4, 8192, false)], false);
    nifti_rejects("huge.nii", &huge, "549755813888 bytes of samples");
    nifti_rejects("huge.nii.gz", &gzip(&huge), "549755813888 bytes of samples");
    // One voxel short.
    nifti_rejects("short.nii", &seed[..seed.len() - 1], "512 bytes of samples from byte 352, the file ends at byte 863");
    nifti_rejects("short.nii.gz", &gzip(&seed[..seed.len() - 1]), "the decompressed file ends at byte 863");
}

/// The crate sizes the samples by bitpix, not by the datatype: bitpix 32767 on 8³ u8 samples
/// reserved 2 MiB for an 864 byte file. A mismatch is now an error naming both.
#[test]
fn nifti_bitpix_must_match_the_datatype() {
    let (seed, _) = &nifti_seeds()[1];
    for bitpix in [32767u32, 0, 16, 0x8000] {
        let bytes = apply(seed, &[Edit::Field(8, bitpix, false)], false);
        nifti_rejects("bitpix.nii", &bytes, "does not match datatype Uint8 (8 bits)");
    }
}

/// Deep nesting is an error of the parser's recursion limit, not a stack overflow (which would
/// abort the process): 100 000 open brackets in RON and TOML, scenes and materials.
#[test]
fn deeply_nested_scenes_are_errors() {
    for (name, open) in [("deep.ron", "("), ("deep.ron", "["), ("deep.ron", "{"), ("deep.toml", "a = "), ("deep.toml", "["), ("deep.toml", "{a = ")] {
        let nest = open.repeat(100_000);
        let text = if name.ends_with(".ron") { format!("(volumes: {nest}") } else { nest };
        let e = parse_scene(&text, Path::new(name)).expect_err("100 000 brackets parse");
        check_scene_error(&e, name);
    }
    let file = TempFile::new("deep.hypertexture.ron", "(octaves: ".repeat(100_000).as_bytes());
    assert!(read_material(&file.0).is_err());
}
