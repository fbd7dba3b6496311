//! H14 for the GPU producer (`shaders/produce_noise.wgsl`): on the system adapter (lavapipe
//! in CI) its bricks equal the CPU producer's (`NoiseCloud`) bit for bit — f32 from the
//! buffer entry, and f16 in the atlas entry against the engine's own f32→f16 packing — at
//! levels 0..6 and 20..23 for M = 8, 16, 32, with 20 octaves, at the volume's border and on
//! lattices up to 2r = 2^59, each set and level asserted on its own; its 64-bit integer
//! helpers and RNE conversions equal Rust's; the WGSL reads the Rust structs' layouts; and
//! whether the driver fuses multiply-adds.

mod producer_gpu;

use gigavoxels::production::gpu_noise::{self, GpuBrickJob, GpuNoiseParams};
use gigavoxels::production::noise::NoiseCloud;
use gigavoxels::render::gpu_producer::{GpuProducer, NoiseBatch};
use gigavoxels::structure::NodeKey;
use gigavoxels::structure::addressing::cells_per_axis;
use gigavoxels::structure::f16::{f16_bits_to_f32, f32_to_f16_bits};
use producer_gpu::{Agreement, Gpu, cpu_brick, is_empty, surface_keys, ulps_f16, ulps_f32};

#[derive(Default)]
struct Totals {
    buffer: Agreement,
    atlas: Agreement,
    /// The cases (set and level) whose own bricks disagreed: each is judged alone, so one bad
    /// level cannot hide in the totals.
    failures: Vec<String>,
}

/// One case: `keys` (at least one) of `cloud` at `level`, GPU against CPU; recorded in `t`,
/// a failure if any value of the case differs or its CPU bricks are all zero.
fn check(gpu: &GpuProducer, cloud: &NoiseCloud, level: u32, keys: &[NodeKey], t: &mut Totals, name: &str) {
    assert!(!keys.is_empty(), "{name} M={} L={level}: no non-empty node to compare", cloud.m);
    let batch = NoiseBatch::new(cloud, level, keys).unwrap_or_else(|| panic!("{name}: level {level} not reproducible on the GPU"));
    let cpu: Vec<_> = keys.iter().map(|&k| cpu_brick(cloud, k)).collect();
    let buffer = gpu.run_buffer(&batch).unwrap();
    let atlas = gpu.run_atlas(&batch).unwrap();
    let (mut a, mut c) = (Agreement::default(), Agreement::default());
    for j in 0..keys.len() {
        for (i, v) in cpu[j].iter().enumerate() {
            for ch in 0..4 {
                a.add(ulps_f32(buffer[j][i][ch], v[ch]));
                c.add(ulps_f16(atlas[j][i][ch], f32_to_f16_bits(v[ch])));
            }
        }
    }
    println!("{name} M={} L={level:>2} octaves={} bricks={}: buffer f32 {a} | atlas f16 {c}", cloud.m, batch.params.dims[3], keys.len());
    let case = format!("{name} M={} L={level}", cloud.m);
    if a.equal != a.values {
        t.failures.push(format!("{case}: buffer f32 {a}"));
    }
    if c.equal != c.values {
        t.failures.push(format!("{case}: atlas f16 {c}"));
    }
    if cpu.iter().flatten().all(|v| *v == [0.0; 4]) {
        t.failures.push(format!("{case}: the CPU bricks are all zero (nothing compared)"));
    }
    t.buffer.merge(a);
    t.atlas.merge(c);
}

#[test]
fn gpu_producer_equals_the_cpu_producer() {
    let gpu = GpuProducer::new().expect("a GPU adapter (lavapipe in CI)");
    let mut t = Totals::default();
    for m in [8, 16, 32] {
        let cloud = NoiseCloud { m, max_level: 23, ..NoiseCloud::default() };
        for level in (0..=6).chain(20..=23) {
            let keys = surface_keys(&cloud, level, if m == 32 { 3 } else { 6 });
            check(&gpu, &cloud, level, &keys, &mut t, "default");
        }
    }
    // 20 octaves (f up to 3·2^19: 2r·f ≈ 2^47, products use both words), odd frequency.
    let rich = NoiseCloud { m: 16, max_level: 23, seed: 0xdead_beef, base_frequency: 3, octaves: 20, roughness: 0.5, amplitude: 0.5, ..NoiseCloud::default() };
    for level in [2, 4, 6, 12, 20, 23] {
        check(&gpu, &rich, level, &surface_keys(&rich, level, 4), &mut t, "20-octave");
    }
    // A cloud over the whole cube: bricks at the corners clamp their aprons to the border.
    let big = NoiseCloud { m: 8, max_level: 21, radius: 0.9, centre: [0.3, 0.6, 0.5], ..NoiseCloud::default() };
    for level in [0, 1, 3, 5, 21] {
        let last = cells_per_axis(2, level) - 1;
        let mut keys: Vec<NodeKey> = [[0, 0, 0], [last, last, last], [0, last, last / 2], [last, 0, 0]]
            .into_iter()
            .map(|coord| NodeKey { level, coord })
            .filter(|&k| !is_empty(&big, k))
            .collect();
        keys.dedup();
        check(&gpu, &big, level, &keys, &mut t, "boundary");
    }
    // Very deep lattices: 2r = 2^44 .. 2^59, fractions ≥ 2^53 round through f64 on the CPU.
    let deep = NoiseCloud { m: 8, max_level: 55, octaves: 3, ..NoiseCloud::default() };
    for level in [40, 50, 53, 55] {
        check(&gpu, &deep, level, &surface_keys(&deep, level, 3), &mut t, "deep");
    }
    println!("adapter: {}", gpu.adapter_name());
    println!("TOTAL buffer (f32): {}", t.buffer);
    println!("TOTAL atlas (f16 vs the engine's packing): {}", t.atlas);
    assert!(t.buffer.values > 1_000_000, "too few voxels compared: {}", t.buffer.values);
    assert!(t.failures.is_empty(), "GPU bricks differ from the CPU producer (buffer) or the engine's f16 packing (atlas) in:\n  {}", t.failures.join("\n  "));
    assert_eq!(t.buffer.equal, t.buffer.values, "GPU voxels differ from the CPU producer");
    assert_eq!(t.atlas.equal, t.atlas.values, "GPU atlas texels differ from the engine's f16 packing of the CPU voxels");
}

struct Rng(u64);
impl Rng {
    fn next(&mut self) -> u64 {
        // splitmix64
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }
}

fn single(a: u64, k: u32) -> f32 {
    (a as f32) * f32::from_bits((127 - k) << 23)
}

fn via_f64(a: u64, k: u32) -> f32 {
    // The CPU twin's `((num % den) as f64 / den as f64) as f32` with den = 2^k.
    (a as f64 / (1u128 << k) as f64) as f32
}

fn helper_source() -> String {
    format!("{}\n{}", gpu_noise::SHADER, include_str!("producer_gpu/helpers.wgsl"))
}

#[test]
fn integer_helpers_equal_rust() {
    let mut values: Vec<u64> = vec![
        0,
        1,
        2,
        3,
        (1 << 24) - 1,
        1 << 24,
        (1 << 24) + 1,
        (1 << 24) + 2,
        (1 << 24) + 3,
        (1 << 25) + 1,
        (1 << 25) + 2,
        (1 << 25) + 3,
        (1 << 25) + 6,
        (1 << 25) - 1,
        u32::MAX as u64,
        1 << 32,
        (1 << 32) + 1,
        (1 << 53) - 1,
        1 << 53,
        (1 << 53) + 1,
        (1 << 53) + 3,
        (1 << 63) + (1 << 39) + 1, // single rounding goes up, through f64 it ties and goes down
        (1 << 63) + (1 << 39),
        (1 << 63) + (3 << 39),
        1 << 63,
        0xffff_ff80_0000_0000, // 24-bit tie on an odd significand: carries to 2^64
        0xffff_ff7f_ffff_ffff,
        0xffff_ffff_ffff_fc00, // f64 tie: carries to 2^64
        0xffff_ffff_ffff_fbff,
        u64::MAX,
    ];
    // Ties and near-ties of 24 and 53 bits at every magnitude.
    for s in 0..40 {
        for base in [(1u64 << 24) + 1, (1 << 24) + 3, (1 << 25) - 1, (1 << 25) + 3, (1 << 24) | 0x55_5555 << 1 | 1] {
            values.push(base << s);
            values.push((base << s) + 1);
            values.push((base << s).wrapping_sub(1));
        }
    }
    for s in 0..11 {
        values.push(((1u64 << 53) + 1) << s);
        values.push((((1u64 << 53) + 1) << s) + 1);
        values.push(((1u64 << 53) - 1) << s);
    }
    let ks = [0u32, 1, 5, 23, 24, 31, 32, 33, 40, 52, 53, 54, 55, 62, 63];
    let mut rng = Rng(99);
    let mut cases: Vec<(u64, u64, u32)> = Vec::new();
    for &a in &values {
        for &k in &ks {
            cases.push((a, rng.next(), k));
        }
        cases.push((a, a, 0));
        cases.push((a, 1, 0));
        cases.push((a, 0, 0));
    }
    for _ in 0..20000 {
        let width = (rng.next() % 65) as u32;
        let a = if width == 64 { rng.next() } else { rng.next() & ((1u64 << width) - 1) };
        let b = rng.next() >> (rng.next() % 64);
        cases.push((a, b, (rng.next() % 64) as u32));
    }

    let gpu = Gpu::new();
    let pipeline = gpu.pipeline(&helper_source(), "test_helpers");
    let input: Vec<[u32; 4]> = cases.iter().flat_map(|&(a, b, k)| [[a as u32, (a >> 32) as u32, b as u32, (b >> 32) as u32], [k, 0, 0, 0]]).collect();
    let cases_buf = gpu.buffer(bytemuck::cast_slice(&input), wgpu::BufferUsages::STORAGE);
    let results = gpu.zeroed(cases.len() as u64 * 48, wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC);
    let group = gpu.bind(&pipeline, &[(10, cases_buf.as_entire_binding()), (11, results.as_entire_binding())]);
    gpu.dispatch(&pipeline, &group, [(cases.len() as u32).div_ceil(64), 1, 1]);
    let bytes = gpu.read_buffer(&results);
    let out: &[[u32; 4]] = bytemuck::cast_slice(&bytes);

    let join = |lo: u32, hi: u32| lo as u64 | (hi as u64) << 32;
    let mut double_rounding_differs = 0;
    for (i, &(a, b, k)) in cases.iter().enumerate() {
        let [r0, r1, r2] = [out[3 * i], out[3 * i + 1], out[3 * i + 2]];
        let ctx = format!("case a={a:#x} b={b:#x} k={k}");
        assert_eq!(join(r0[0], r0[1]), (a as u32 as u64) * (b as u32 as u64), "mul_wide {ctx}");
        assert_eq!(join(r0[2], r0[3]), a.wrapping_mul(b), "mul_lo {ctx}");
        assert_eq!(join(r1[0], r1[1]), a >> k, "shr_wide {ctx}");
        assert_eq!(join(r1[2], r1[3]), a & ((1u64 << k) - 1), "low_bits {ctx}");
        assert_eq!(join(r2[2], r2[3]), a << k, "shl_wide {ctx}");
        assert_eq!(r2[0], single(a, k).to_bits(), "to_f32_scaled single {ctx}: gpu {} cpu {}", f32::from_bits(r2[0]), single(a, k));
        assert_eq!(r2[1], via_f64(a, k).to_bits(), "to_f32_scaled via f64 {ctx}: gpu {} cpu {}", f32::from_bits(r2[1]), via_f64(a, k));
        double_rounding_differs += (single(a, k) != via_f64(a, k)) as u32;
    }
    assert_ne!(single((1 << 63) + (1 << 39) + 1, 0), via_f64((1 << 63) + (1 << 39) + 1, 0));
    println!(
        "{} cases on {}: mul_wide, mul_lo, shr, shl, low_bits, RNE (single and through f64) all equal Rust; \
         {double_rounding_differs} cases where single rounding ≠ rounding through f64 (a ≥ 2^54)",
        cases.len(),
        gpu.adapter_details()
    );
}

#[test]
fn gpu_reads_the_rust_layouts() {
    let gpu = Gpu::new();
    let pipeline = gpu.pipeline(&helper_source(), "echo_layout");
    // Every word distinct (as f32: normal numbers).
    let mut params: GpuNoiseParams = bytemuck::Zeroable::zeroed();
    for (i, w) in bytemuck::cast_slice_mut::<GpuNoiseParams, u32>(std::slice::from_mut(&mut params)).iter_mut().enumerate() {
        *w = 0x3f80_0000 + i as u32 * 7;
    }
    let mut jobs: [GpuBrickJob; 2] = bytemuck::Zeroable::zeroed();
    for (i, w) in bytemuck::cast_slice_mut::<GpuBrickJob, u32>(&mut jobs).iter_mut().enumerate() {
        *w = 0x4000_0000 + i as u32 * 13;
    }
    let p = gpu.buffer(bytemuck::bytes_of(&params), wgpu::BufferUsages::UNIFORM);
    let j = gpu.buffer(bytemuck::cast_slice(&jobs), wgpu::BufferUsages::STORAGE);
    let echo = gpu.zeroed(34 * 16, wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC);
    let group = gpu.bind(&pipeline, &[(0, p.as_entire_binding()), (1, j.as_entire_binding()), (12, echo.as_entire_binding())]);
    gpu.dispatch(&pipeline, &group, [1, 1, 1]);
    let got: Vec<u32> = bytemuck::cast_slice(&gpu.read_buffer(&echo)).to_vec();
    let mut want: Vec<u32> = bytemuck::cast_slice(bytemuck::bytes_of(&params)).to_vec();
    want.extend_from_slice(bytemuck::cast_slice(&jobs));
    assert_eq!(got, want, "WGSL NoiseParams/BrickJob field offsets differ from the Rust structs");
}

#[test]
fn f16_rounding_equals_the_engine_packer() {
    let mut rng = Rng(5);
    let mut bits: Vec<u32> = Vec::new();
    // Every f32 exponent from 2^-30 to 2^17 with edge mantissas, ties and random ones.
    for e in 96u32..=144 {
        for man in
            [0u32, 1, 0xfff, 0x1000, 0x1001, 0x1fff, 0x2000, 0x3000, 0x7f_e000, 0x7f_efff, 0x7f_f000, 0x7f_f001, 0x7f_ffff, 0x40_0000, 0x20_0000, 0x60_0000]
        {
            bits.push(e << 23 | man);
        }
        for _ in 0..200 {
            bits.push(e << 23 | (rng.next() as u32 & 0x7f_ffff));
        }
        // Exact ties at the subnormal f16 quanta.
        for s in 13..24 {
            bits.push(e << 23 | 1 << (s - 1));
            bits.push(e << 23 | 3 << (s - 1) & 0x7f_ffff);
        }
    }
    bits.extend([0, 0x7f80_0000, 0x477f_e000, 0x477f_efff, 0x477f_f000, 0x477f_f001, 0x3380_0000, 0x3300_0000, 0x3300_0001, 0x3280_0000]);
    for _ in 0..20000 {
        let b = rng.next() as u32 & 0x7fff_ffff;
        if b < 0x7f80_0000 {
            bits.push(b);
        }
    }
    let n = bits.len();
    bits.extend_from_within(..n);
    for b in &mut bits[n..] {
        *b |= 0x8000_0000;
    }
    let gpu = Gpu::new();
    let pipeline = gpu.pipeline(&helper_source(), "test_f16");
    let input = gpu.buffer(bytemuck::cast_slice(&bits), wgpu::BufferUsages::STORAGE);
    let out = gpu.zeroed(bits.len() as u64 * 4, wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC);
    let group = gpu.bind(&pipeline, &[(13, input.as_entire_binding()), (14, out.as_entire_binding())]);
    gpu.dispatch(&pipeline, &group, [(bits.len() as u32).div_ceil(64), 1, 1]);
    let got: Vec<u32> = bytemuck::cast_slice(&gpu.read_buffer(&out)).to_vec();
    for (i, &b) in bits.iter().enumerate() {
        let x = f32::from_bits(b);
        let want = f16_bits_to_f32(f32_to_f16_bits(x));
        assert_eq!(got[i], want.to_bits(), "f16_rounded({x:e} = {b:#x}): gpu {:e} ({:#x}), half {want:e}", f32::from_bits(got[i]), got[i]);
        // and the result is an f16 value: converts back without change
        assert_eq!(f16_bits_to_f32(f32_to_f16_bits(want)).to_bits(), want.to_bits());
    }
    println!("f16_rounded equals the engine packer (structure::f16::f32_to_f16_bits) on {} f32 values", bits.len());
}

/// The library's harness returns wgpu's errors instead of panicking in its handler: a shader
/// that does not compile, a bind group that does not fit the layout, a readback of a buffer
/// without `COPY_SRC`.
#[test]
fn device_errors_are_returned() {
    let gpu = Gpu::new();
    let device: &gigavoxels::render::device::GpuDevice = &gpu;
    assert!(device.compute_pipeline("fn broken(", "probe_fma").is_err());
    let pipeline = gpu.pipeline(&helper_source(), "probe_fma");
    assert!(device.bind(&pipeline, &[]).is_err());
    let input = gpu.buffer(&[0; 16], wgpu::BufferUsages::STORAGE);
    assert!(device.read_buffer(&input).is_err());
    // and the device still works afterwards
    let out = gpu.zeroed(16, wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC);
    let group = gpu.bind(&pipeline, &[(15, input.as_entire_binding()), (16, out.as_entire_binding())]);
    gpu.dispatch(&pipeline, &group, [1, 1, 1]);
    assert_eq!(gpu.read_buffer(&out).len(), 16);
}

/// Reports whether the driver fuses `a * b + c` (WGSL has no way to forbid it; the
/// producer's `rounded` fence does), on inputs where a fused result differs.
#[test]
fn probe_driver_contraction() {
    let gpu = Gpu::new();
    let pipeline = gpu.pipeline(&helper_source(), "probe_fma");
    let a = 1.0 + f32::EPSILON * 2048.0; // 1 + 2^-12
    // a·b = 1 + 2^-11 + 2^-24 exactly; minus 1: 2^-11 rounded first, 2^-11 + 2^-24 fused (both
    // non-zero, so an output the kernel never wrote cannot pass).
    let (b, c) = (a, -1.0f32);
    let input = gpu.buffer(bytemuck::cast_slice(&[a, b, c, 0.0]), wgpu::BufferUsages::STORAGE);
    let out = gpu.zeroed(16, wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC);
    let group = gpu.bind(&pipeline, &[(15, input.as_entire_binding()), (16, out.as_entire_binding())]);
    gpu.dispatch(&pipeline, &group, [1, 1, 1]);
    let got: Vec<f32> = bytemuck::cast_slice(&gpu.read_buffer(&out)).to_vec();
    let (unfused, fused) = (a * b + c, a.mul_add(b, c));
    assert_ne!(unfused, fused);
    println!(
        "{}: a*b + c = {:e} ({}), fma = {:e}, fenced = {:e}, c + b*a = {:e}; CPU unfused {unfused:e}, fused {fused:e}",
        gpu.adapter_details(),
        got[0],
        if got[0] == fused { "FUSED" } else { "not fused" },
        got[1],
        got[2],
        got[3]
    );
    // WGSL lets fma() round twice (its accuracy is that of e1 * e2 + e3): llvmpipe does.
    println!("WGSL fma() is {} on this adapter", if got[1] == fused { "fused" } else { "NOT fused (split into mul + add)" });
    assert_eq!(got[2], unfused, "the fence must keep the product rounded");
    for (what, g) in [("a*b + c", got[0]), ("fma", got[1]), ("c + b*a", got[3])] {
        assert!(g == unfused || g == fused, "{what} = {g:e} is neither the unfused {unfused:e} nor the fused {fused:e} result");
    }
}

// ---------------------------------------------------------------- hypertexture and Menger
//
// The hypertexture kernel (`shaders/produce_hypertexture.wgsl`) against the brick path of
// `Hypertexture::produce`: the cumulus (7 balls, M = 32) and the bunny (mesh SDF grid 64³ and
// 37³, M = 16), near-surface bricks at levels 0..6 and 20..23, f32 from the buffer entry as
// shipped (FMA fence, `sqrt_rn`), with the driver's plain `sqrt` and with the fence removed
// (both reported), and the atlas entry against the engine's f16 packing; WGSL `sqrt` and
// `sqrt_rn` against Rust's; the layouts; the helpers repeated from produce_noise.wgsl. And
// the Menger kernel (`shaders/produce_menger.wgsl`) for seven sponges that differ in M (3 to
// 81), cube size or material, many jobs each (its bricks do not depend on the node).

use gigavoxels::production::gpu_hypertexture::{self as ght, GpuHypertextureParams};
use gigavoxels::production::gpu_menger;
use gigavoxels::production::hypertexture::{Hypertexture, SdfField};
use gigavoxels::production::menger::Menger;
use gigavoxels::production::noise::centre_f32;
use gigavoxels::production::{BrickProducer, NodeContent};
use gigavoxels::structure::Voxel;
use producer_gpu::scenes::{bunny, cumulus, main_path, surface_bricks, surface_points};
use producer_gpu::{Job, run_atlas_entry, run_buffer_entry, slots};

/// The shader with the driver's `sqrt` in place of `sqrt_rn`.
fn plain_sqrt_source() -> String {
    let head = "fn sqrt_rn(x: f32) -> f32 {";
    assert!(ght::SHADER.contains(head));
    ght::SHADER.replace(head, "fn sqrt_rn(x: f32) -> f32 {\n    return sqrt(x);\n}\nfn sqrt_rn_unused(x: f32) -> f32 {")
}

/// The shader without the FMA fence (`rounded` is the identity).
fn unfenced_source() -> String {
    let fenced = "return bitcast<f32>(bitcast<u32>(x) ^ fence_bits);";
    assert!(ght::SHADER.contains(fenced));
    ght::SHADER.replace(fenced, "return x;")
}

#[derive(Default)]
struct HyperTotals {
    shipped: Agreement,
    plain_sqrt: Agreement,
    unfenced: Agreement,
    atlas: Agreement,
    /// Levels whose own shipped or atlas bricks disagreed (each judged alone).
    failures: Vec<String>,
}

struct Pipelines {
    shipped: wgpu::ComputePipeline,
    plain_sqrt: wgpu::ComputePipeline,
    unfenced: wgpu::ComputePipeline,
    atlas: wgpu::ComputePipeline,
}

fn check_hyper(
    gpu: &Gpu,
    p: &Pipelines,
    grid: &wgpu::Buffer,
    ht: &Hypertexture,
    level: u32,
    bricks: &[(NodeKey, Vec<Voxel>)],
    t: &mut HyperTotals,
    name: &str,
) {
    assert!(!bricks.is_empty(), "{name} L={level}: no brick node to compare");
    let side = ht.info().brick_side();
    let params: GpuHypertextureParams = ght::level_params(ht, level, bricks.len() as u32).unwrap_or_else(|| panic!("{name}: level {level} not reproducible"));
    let (slot, size) = slots(bricks.len(), side);
    let jobs: Vec<GpuBrickJob> = bricks.iter().zip(&slot).map(|((k, _), s)| ght::job(ht, *k, *s)).collect();
    let extra = [(4, grid)];
    let job = Job { uniform: bytemuck::bytes_of(&params), jobs: bytemuck::cast_slice(&jobs), extra: &extra, bricks: bricks.len(), side };
    let shipped = run_buffer_entry(gpu, &p.shipped, &job);
    let plain = run_buffer_entry(gpu, &p.plain_sqrt, &job);
    let unfenced = run_buffer_entry(gpu, &p.unfenced, &job);
    let atlas = run_atlas_entry(gpu, &p.atlas, &job, &slot, size);
    let (mut a, mut b, mut c, mut d) = (Agreement::default(), Agreement::default(), Agreement::default(), Agreement::default());
    let mut first = None;
    let mut first_plain = None;
    for (j, (key, cpu)) in bricks.iter().enumerate() {
        for (i, v) in cpu.iter().enumerate() {
            for ch in 0..4 {
                let u = ulps_f32(shipped[j][i][ch], v[ch]);
                if u > 0 && first.is_none() {
                    first = Some((*key, i, ch, shipped[j][i][ch], v[ch]));
                }
                a.add(u);
                let u = ulps_f32(plain[j][i][ch], v[ch]);
                if u > 0 && first_plain.is_none() {
                    first_plain = Some((*key, i, ch, plain[j][i][ch], v[ch]));
                }
                b.add(u);
                c.add(ulps_f32(unfenced[j][i][ch], v[ch]));
                d.add(ulps_f16(atlas[j][i][ch], f32_to_f16_bits(v[ch])));
            }
        }
    }
    println!(
        "{name} M={} L={level:>2} k={} octaves={} bricks={}: shipped f32 {a} | plain sqrt f32 {b} | unfenced f32 {c} | atlas f16 {d}",
        ht.m,
        params.dims[2],
        params.dims[3],
        bricks.len()
    );
    if let Some((key, i, ch, g, c)) = first {
        println!("  first shipped difference: {key:?} voxel {i} channel {ch}: gpu {g:e} cpu {c:e}");
    }
    if let Some((key, i, ch, g, c)) = first_plain {
        println!("  first plain-sqrt difference: {key:?} voxel {i} channel {ch}: gpu {g:e} cpu {c:e}");
    }
    // The shipped buffer and the atlas must agree at every level on its own; the plain-sqrt
    // and unfenced variants are reported only.
    if a.equal != a.values {
        t.failures.push(format!("{name} L={level}: shipped f32 {a}"));
    }
    if d.equal != d.values {
        t.failures.push(format!("{name} L={level}: atlas f16 {d}"));
    }
    if bricks.iter().flat_map(|(_, b)| b).all(|v| *v == [0.0; 4]) {
        t.failures.push(format!("{name} L={level}: the CPU bricks are all zero (nothing compared)"));
    }
    t.shipped.merge(a);
    t.plain_sqrt.merge(b);
    t.unfenced.merge(c);
    t.atlas.merge(d);
}

fn run_scene(gpu: &Gpu, p: &Pipelines, ht: &Hypertexture, name: &str, per_level: usize) -> HyperTotals {
    let grid = gpu.buffer(bytemuck::cast_slice(ght::grid_values(ht)), wgpu::BufferUsages::STORAGE);
    let points = surface_points(ht);
    let mut t = HyperTotals::default();
    for level in (0..=6).chain(20..=23) {
        let bricks = surface_bricks(ht, level, &points, per_level);
        check_hyper(gpu, p, &grid, ht, level, &bricks, &mut t, name);
    }
    println!("{name} TOTAL shipped buffer (f32): {}", t.shipped);
    println!("{name} TOTAL plain-sqrt buffer (f32): {}", t.plain_sqrt);
    println!("{name} TOTAL unfenced buffer (f32): {}", t.unfenced);
    println!("{name} TOTAL atlas (f16 vs the engine's packing): {}", t.atlas);
    t
}

fn pipelines(gpu: &Gpu) -> Pipelines {
    Pipelines {
        shipped: gpu.pipeline(ght::SHADER, "produce_hypertexture_buffer"),
        plain_sqrt: gpu.pipeline(&plain_sqrt_source(), "produce_hypertexture_buffer"),
        unfenced: gpu.pipeline(&unfenced_source(), "produce_hypertexture_buffer"),
        atlas: gpu.pipeline(ght::SHADER, "produce_hypertexture_atlas"),
    }
}

#[test]
fn cumulus_gpu_equals_cpu_twin() {
    let gpu = Gpu::new();
    let t = run_scene(&gpu, &pipelines(&gpu), &cumulus(), "cumulus", 6);
    println!("adapter: {}", gpu.adapter_details());
    assert!(t.shipped.values > 0);
    assert!(t.failures.is_empty(), "levels that disagree:\n  {}", t.failures.join("\n  "));
    assert_eq!(t.atlas.equal, t.atlas.values, "atlas differs from the engine's f16 packing of the CPU voxels");
    assert_eq!(t.shipped.equal, t.shipped.values, "GPU voxels differ from the CPU twin");
}

#[test]
fn bunny_gpu_equals_cpu_twin() {
    let gpu = Gpu::new();
    let ht = bunny();
    let t = run_scene(&gpu, &pipelines(&gpu), &ht, "bunny", 8);
    println!("adapter: {}", gpu.adapter_details());
    assert!(t.shipped.values > 0);
    assert!(t.failures.is_empty(), "levels that disagree:\n  {}", t.failures.join("\n  "));
    assert_eq!(t.atlas.equal, t.atlas.values, "atlas differs from the engine's f16 packing of the CPU voxels");
    assert_eq!(t.shipped.equal, t.shipped.values, "GPU voxels differ from the CPU twin");
}

/// A grid whose resolution is not a power of two (37³): `x·res` is rounded there, so the
/// fenced product and the floor/clamp of `lattice_coordinate` are exercised off the lattice.
#[test]
fn odd_resolution_grid_gpu_equals_cpu_twin() {
    let gpu = Gpu::new();
    let mut ht = bunny();
    ht.field = SdfField::Grid(gigavoxels::production::hypertexture::mesh_grid(&main_path("assets/meshes/bunny.obj"), 37, 0.12).unwrap());
    let p = pipelines(&gpu);
    let grid = gpu.buffer(bytemuck::cast_slice(ght::grid_values(&ht)), wgpu::BufferUsages::STORAGE);
    let points = surface_points(&ht);
    let mut t = HyperTotals::default();
    for level in [0, 2, 5, 21] {
        let bricks = surface_bricks(&ht, level, &points, 4);
        check_hyper(&gpu, &p, &grid, &ht, level, &bricks, &mut t, "bunny-37");
    }
    println!("bunny-37 TOTAL shipped buffer (f32): {}; atlas {}", t.shipped, t.atlas);
    assert!(t.shipped.values > 0);
    assert!(t.failures.is_empty(), "levels that disagree:\n  {}", t.failures.join("\n  "));
    assert_eq!(t.atlas.equal, t.atlas.values);
    assert_eq!(t.shipped.equal, t.shipped.values);
}

/// WGSL `sqrt` and the shader's `sqrt_rn` against Rust's `f32::sqrt` (IEEE, correctly rounded):
/// (a) the cumulus's own radicands (dx² + dy² + dz² of every voxel of its level-3 and level-21
/// surface bricks, every ball), (b) random normal f32 over every exponent, (c) values next to
/// the squares of midpoints (the hardest cases), (d) subnormals (reported only: the producer
/// never takes their root, and a driver may flush them).
#[test]
fn sqrt_against_rust() {
    let ht = cumulus();
    let SdfField::Balls(balls) = &ht.field else { unreachable!() };
    let points = surface_points(&ht);
    let mut workload = Vec::new();
    for level in [3, 21] {
        let r = ht.info().voxels_per_axis(level);
        for (key, _) in surface_bricks(&ht, level, &points, 2) {
            let side = ht.info().brick_side() as u64;
            for z in 0..side {
                for y in 0..side {
                    for x in 0..side {
                        // fill_brick's clamped global index (APRON = 1), its centre.
                        let v = [x, y, z];
                        let p: [f32; 3] = [0, 1, 2].map(|a| centre_f32((key.coord[a] * ht.m as u64 + v[a]).saturating_sub(1).min(r - 1), r));
                        for b in balls {
                            let c = b.centre.map(|x| x as f32);
                            let (dx, dy, dz) = (p[0] - c[0], p[1] - c[1], p[2] - c[2]);
                            workload.push(dx * dx + dy * dy + dz * dz);
                        }
                    }
                }
            }
        }
    }
    let mut rng = Rng(11);
    let random: Vec<f32> = (0..200_000).map(|_| f32::from_bits(((rng.next() % 253 + 1) as u32) << 23 | (rng.next() as u32 & 0x7f_ffff))).collect();
    // x = m² ± 1 ulp around the square of a midpoint m = (2s+1)/2 of consecutive f32 roots.
    let mut hard = Vec::new();
    for _ in 0..50_000 {
        let s = f32::from_bits((((rng.next() % 120) as u32 + 67) << 23) | (rng.next() as u32 & 0x7f_ffff));
        let mid = (s as f64 + f32::from_bits(s.to_bits() + 1) as f64) / 2.0;
        let x = (mid * mid) as f32;
        hard.extend([f32::from_bits(x.to_bits() - 1), x, f32::from_bits(x.to_bits() + 1)]);
    }
    let subnormal: Vec<f32> = (0..20_000).map(|_| f32::from_bits((rng.next() as u32 & 0x7f_ffff).max(1))).collect();

    let gpu = Gpu::new();
    let pipeline = gpu.pipeline(&format!("{}\n{}", ght::SHADER, include_str!("producer_gpu/hyper_helpers.wgsl")), "test_sqrt");
    let run = |xs: &[f32]| -> Vec<[u32; 2]> {
        let input = gpu.buffer(bytemuck::cast_slice(xs), wgpu::BufferUsages::STORAGE);
        let out = gpu.zeroed(xs.len() as u64 * 8, wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC);
        let group = gpu.bind(&pipeline, &[(20, input.as_entire_binding()), (21, out.as_entire_binding())]);
        gpu.dispatch(&pipeline, &group, [(xs.len() as u32).div_ceil(64), 1, 1]);
        bytemuck::cast_slice(&gpu.read_buffer(&out)).to_vec()
    };
    let mut failures = Vec::new();
    for (what, xs, assert_rn) in
        [("cumulus radicands", &workload, true), ("random normal", &random, true), ("near midpoint squares", &hard, true), ("subnormal", &subnormal, false)]
    {
        let got = run(xs);
        let (mut plain, mut rn) = (Agreement::default(), Agreement::default());
        for (x, g) in xs.iter().zip(&got) {
            let want = x.sqrt();
            plain.add(ulps_f32(f32::from_bits(g[0]), want));
            rn.add(ulps_f32(f32::from_bits(g[1]), want));
        }
        println!("sqrt, {what} ({} values): WGSL sqrt {plain} | sqrt_rn {rn}", xs.len());
        if assert_rn && rn.equal != rn.values {
            failures.push(what);
        }
    }
    // The correction itself, which a correctly rounding driver never exercises: the estimate
    // moved by −7..=7 ulp (and across binades: roots next to powers of two), then corrected.
    let mut edge: Vec<f32> = Vec::new();
    for e in [-100i32, -40, -2, 0, 1, 2, 3, 30, 100] {
        let p = 2f32.powi(e);
        for d in -8i32..=8 {
            let x = f32::from_bits((p.to_bits() as i32 + d) as u32);
            edge.push(x);
            edge.push(f32::from_bits((x.to_bits() as i32 - 0x0040_0000 * d.signum()) as u32));
        }
    }
    let mixed: Vec<f32> = workload.iter().step_by(7).chain(&random).chain(&hard).chain(&edge).copied().collect();
    for offset in (-7i32..=7).filter(|&o| o != 0) {
        let source = format!("{}\n{}", ght::SHADER, include_str!("producer_gpu/hyper_helpers.wgsl"))
            .replace("    var s = sqrt(x);\n", &format!("    var s = bitcast<f32>(u32(i32(bitcast<u32>(sqrt(x))) + ({offset})));\n"));
        assert!(source.contains(&format!("+ ({offset})")));
        let pipeline = gpu.pipeline(&source, "test_sqrt");
        let input = gpu.buffer(bytemuck::cast_slice(&mixed), wgpu::BufferUsages::STORAGE);
        let out = gpu.zeroed(mixed.len() as u64 * 8, wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC);
        let group = gpu.bind(&pipeline, &[(20, input.as_entire_binding()), (21, out.as_entire_binding())]);
        gpu.dispatch(&pipeline, &group, [(mixed.len() as u32).div_ceil(64), 1, 1]);
        let got: Vec<[u32; 2]> = bytemuck::cast_slice(&gpu.read_buffer(&out)).to_vec();
        let mut rn = Agreement::default();
        for (x, g) in mixed.iter().zip(&got) {
            rn.add(ulps_f32(f32::from_bits(g[1]), x.sqrt()));
        }
        if rn.equal != rn.values {
            failures.push("perturbed estimate");
            println!("sqrt_rn from an estimate {offset:+} ulp off: {rn}");
        }
    }
    println!("sqrt_rn from estimates −7..=7 ulp off ({} values each): checked", mixed.len());
    println!("adapter: {}", gpu.adapter_details());
    assert!(failures.is_empty(), "sqrt_rn differs from f32::sqrt on {failures:?}");
}

#[test]
fn gpu_reads_the_hypertexture_layouts() {
    let gpu = Gpu::new();
    let pipeline = gpu.pipeline(&format!("{}\n{}", ght::SHADER, include_str!("producer_gpu/hyper_helpers.wgsl")), "echo_layout");
    let mut params: GpuHypertextureParams = bytemuck::Zeroable::zeroed();
    for (i, w) in bytemuck::cast_slice_mut::<GpuHypertextureParams, u32>(std::slice::from_mut(&mut params)).iter_mut().enumerate() {
        *w = 0x3f80_0000 + i as u32 * 7;
    }
    let mut jobs: [GpuBrickJob; 2] = bytemuck::Zeroable::zeroed();
    for (i, w) in bytemuck::cast_slice_mut::<GpuBrickJob, u32>(&mut jobs).iter_mut().enumerate() {
        *w = 0x4000_0000 + i as u32 * 13;
    }
    let p = gpu.buffer(bytemuck::bytes_of(&params), wgpu::BufferUsages::UNIFORM);
    let j = gpu.buffer(bytemuck::cast_slice(&jobs), wgpu::BufferUsages::STORAGE);
    let g = gpu.buffer(bytemuck::cast_slice(&[0f32]), wgpu::BufferUsages::STORAGE);
    let echo = gpu.zeroed(52 * 16, wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC);
    let group = gpu.bind(&pipeline, &[(0, p.as_entire_binding()), (1, j.as_entire_binding()), (4, g.as_entire_binding()), (22, echo.as_entire_binding())]);
    gpu.dispatch(&pipeline, &group, [1, 1, 1]);
    let got: Vec<u32> = bytemuck::cast_slice(&gpu.read_buffer(&echo)).to_vec();
    let mut want: Vec<u32> = bytemuck::cast_slice(bytemuck::bytes_of(&params)).to_vec();
    want.extend_from_slice(bytemuck::cast_slice(&jobs));
    assert_eq!(&got[..want.len()], &want[..], "WGSL HyperParams/BrickJob field offsets differ from the Rust structs");
}

/// The three producer shaders share one copy of the helpers (produce_common.wgsl): each
/// compiled source defines each shared function exactly once, and none of the producers'
/// own files repeats one.
#[test]
fn producers_share_one_copy_of_the_helpers() {
    let common = include_str!("../shaders/produce_common.wgsl");
    let names = [
        "mul_wide",
        "mul_lo",
        "add_wide",
        "dec_wide",
        "less_wide",
        "shr_wide",
        "shl_wide",
        "low_bits",
        "to_f32_scaled",
        "rounded",
        "pcg",
        "hash_cell",
        "fade",
        "grad",
        "lerp",
        "corner",
        "perlin_noise",
        "global_index",
        "sqrt_rn",
        "f16_rounded",
        "thread_voxel",
    ];
    for (shader, source) in [("noise", gpu_noise::SHADER), ("hypertexture", ght::SHADER), ("menger", gigavoxels::production::gpu_menger::SHADER)] {
        assert!(source.starts_with(common), "{shader}: not compiled after produce_common.wgsl");
        for name in names {
            assert_eq!(source.matches(&format!("\nfn {name}(")).count(), 1, "{shader}: fn {name} defined more than once");
        }
    }
    assert!(ght::SHADER.contains("const MAX_OCTAVES: u32 = 24u;") && gpu_noise::SHADER.contains("const MAX_OCTAVES: u32 = 24u;"));
    assert_eq!(ght::MAX_BALLS, 16);
    assert!(ght::SHADER.contains("const MAX_BALLS: u32 = 16u;"));
}

/// Distinct non-empty nodes of a sponge at `level`, at most `count`.
fn sponge_keys(level: u32, count: usize) -> Vec<NodeKey> {
    let mut keys = Vec::new();
    let cells = cells_per_axis(3, level);
    for z in 0..cells {
        for y in 0..cells {
            for x in 0..cells {
                if keys.len() == count {
                    return keys;
                }
                if gigavoxels::production::menger::in_sponge([x, y, z], level) {
                    keys.push(NodeKey { level, coord: [x, y, z] });
                }
            }
        }
    }
    keys
}

/// What one Menger configuration's dispatch gave.
struct MengerRun {
    f32s: Agreement,
    f16s: Agreement,
    /// The GPU's brick of job 0 (buffer entry).
    brick: Vec<[f32; 4]>,
    /// Distinct apron masks among the jobs' nodes.
    masks: usize,
}

/// `jobs` copies of `menger`'s brick of `level`, one per distinct non-empty node of that
/// level, at distinct slots: every job's f32 buffer output and f16 atlas slot against the
/// CPU's `produce` of its node. Panics unless the GPU brick is the sponge itself: of the m³
/// voxels inside the apron exactly 20^p·c³ solid (p pattern levels of cells c voxels wide;
/// each `material(colour, σ·(20/27)^(depth − level − k))`, the box filter of the finest
/// cells, non-zero) and the rest empty.
fn menger_run(gpu: &Gpu, p: &[wgpu::ComputePipeline; 2], menger: &Menger, level: u32, jobs: usize) -> MengerRun {
    let info = menger.info();
    let (side, m) = (info.brick_side(), menger.m() as usize);
    let keys = sponge_keys(level, jobs);
    assert_eq!(keys.len(), jobs, "M = {m}: not enough non-empty nodes");
    let cpu: Vec<Vec<[f32; 4]>> = keys
        .iter()
        .map(|&k| {
            let mut b = vec![[f32::NAN; 4]; info.brick_len()];
            assert_eq!(menger.produce(k, &mut b).content, NodeContent::Brick, "{k:?}");
            b
        })
        .collect();
    let params = gpu_menger::params(menger, level, jobs as u32).unwrap();
    let (slot, size) = slots(jobs, side);
    let masks: Vec<u32> = keys.iter().map(|&k| menger.apron_mask(k)).collect();
    let gpu_jobs: Vec<_> = slot.iter().zip(&masks).map(|(&s, &mask)| gpu_menger::job(s, mask)).collect();
    let job = Job { uniform: bytemuck::bytes_of(&params), jobs: bytemuck::cast_slice(&gpu_jobs), extra: &[], bricks: jobs, side };
    let buffer = run_buffer_entry(gpu, &p[0], &job);
    let atlas = run_atlas_entry(gpu, &p[1], &job, &slot, size);
    let (mut f32s, mut f16s) = (Agreement::default(), Agreement::default());
    for j in 0..jobs {
        for (i, v) in cpu[j].iter().enumerate() {
            for ch in 0..4 {
                f32s.add(ulps_f32(buffer[j][i][ch], v[ch]));
                f16s.add(ulps_f16(atlas[j][i][ch], f32_to_f16_bits(v[ch])));
            }
        }
    }
    // The sponge, independently of the CPU twin: its smallest cubes are cells of level
    // `depth` (`cube_voxels` finest voxels wide); 20 of every 27 sub-cubes kept at each of
    // the brick's levels above that depth (cells of `cell` voxels below it), each solid voxel
    // holding the solid fraction of its finest cells, 20/27 per sponge level below it.
    let sub = (0..).find(|&s| 3u32.pow(s) == menger.cube_voxels).expect("cube_voxels is a power of 3");
    let depth = menger.max_level + menger.brick_levels - sub;
    let pattern = (depth - level).min(menger.brick_levels);
    let cell = 3usize.pow(menger.brick_levels - pattern);
    let fill = (20.0f64 / 27.0).powi(depth.saturating_sub(level + menger.brick_levels) as i32);
    let solid = gigavoxels::structure::voxel::material(menger.colour, (menger.sigma as f64 * fill) as f32);
    assert!(solid.iter().all(|&c| c > 0.0), "M = {m}: a solid voxel must be non-zero: {solid:?}");
    let s = side as usize;
    let inside = |i: usize| [i % s, i / s % s, i / (s * s)].iter().all(|&c| (1..=m).contains(&c));
    let (mut full, mut empty) = (0usize, 0usize);
    for (i, v) in buffer[0].iter().enumerate().filter(|(i, _)| inside(*i)) {
        if *v == solid {
            full += 1;
        } else if *v == [0.0; 4] {
            empty += 1;
        } else {
            panic!("M = {m}: voxel {i} is {v:?}, neither solid {solid:?} nor empty");
        }
    }
    let kept = 20usize.pow(pattern) * cell.pow(3);
    assert_eq!((full, empty), (kept, m.pow(3) - kept), "M = {m}: solid and empty voxels inside the apron");
    let mut distinct = masks.clone();
    distinct.sort_unstable();
    distinct.dedup();
    let brick = buffer.into_iter().next().unwrap();
    MengerRun { f32s, f16s, brick, masks: distinct.len() }
}

/// The Menger kernel reads the sponge's configuration — M = 3^brick_levels, the level's
/// solid voxel `Menger::solid(level)` and its pattern (`Menger::pattern_levels`: fewer levels
/// of wider cells where the smallest cubes span `cube_voxels` > 1) — and each job's slot and
/// apron mask (the node's removed neighbours, `Menger::apron_mask`; the key itself is not an
/// input). So: seven configurations that differ in M (3, 9, 27, 81: the paper's), in cube
/// size, or, at equal M, in material or level, each dispatched for many jobs at distinct
/// slots (8192 at M = 3, several workgroup rows) against the CPU brick of a distinct node;
/// the nodes of every configuration above level 0 must have at least two distinct masks,
/// each GPU brick must be the filtered sponge inside its apron (non-empty, [`menger_run`]),
/// and the bricks of job 0 must differ from one another.
#[test]
fn gpu_menger_equals_cpu_twin() {
    let gpu = Gpu::new();
    let p = [gpu.pipeline(gpu_menger::SHADER, "produce_menger_buffer"), gpu.pipeline(gpu_menger::SHADER, "produce_menger_atlas")];
    let configs = [
        (Menger { brick_levels: 1, max_level: 4, cube_voxels: 1, ..Menger::default() }, 4, 8192),
        (Menger { brick_levels: 2, max_level: 3, ..Menger::default() }, 2, 400),
        // The finest level, its smallest cubes 3 and 9 voxels wide (2 and 1 pattern levels).
        (Menger { brick_levels: 3, max_level: 2, ..Menger::default() }, 2, 64),
        (Menger { brick_levels: 3, max_level: 3, cube_voxels: 9, colour: [0.3, 0.8, 0.5], ..Menger::default() }, 3, 64),
        (Menger { brick_levels: 2, max_level: 3, colour: [0.2, 0.45, 0.9], sigma: 37.5, ..Menger::default() }, 3, 400),
        (Menger { brick_levels: 3, max_level: 2, colour: [0.6, 0.3, 0.1], sigma: 900.0, ..Menger::default() }, 2, 64),
        (Menger { brick_levels: 4, max_level: 1, colour: [0.9, 0.9, 0.85], sigma: 1200.0, ..Menger::default() }, 1, 6),
    ];
    let mut bricks: Vec<(String, Vec<[f32; 4]>)> = Vec::new();
    let mut failures = Vec::new();
    for (menger, level, jobs) in &configs {
        let run = menger_run(&gpu, &p, menger, *level, *jobs);
        let name = format!("M={} colour={:?} sigma={} level {level}", menger.m(), menger.colour, menger.sigma);
        println!("menger {name}: {jobs} jobs at distinct slots, {} apron masks: buffer f32 {} | atlas f16 {}", run.masks, run.f32s, run.f16s);
        assert!(*level == 0 || run.masks >= 2, "{name}: the nodes' apron masks are all alike, the masks go untested");
        if run.f32s.equal != run.f32s.values || run.f16s.equal != run.f16s.values {
            failures.push(name.clone());
        }
        bricks.push((name, run.brick));
    }
    for (i, (a, ba)) in bricks.iter().enumerate() {
        for (b, bb) in &bricks[i + 1..] {
            assert_ne!(ba, bb, "the GPU bricks of {a} and {b} are the same");
        }
    }
    println!("{} distinct bricks compared; adapter: {}", bricks.len(), gpu.adapter_details());
    assert!(failures.is_empty(), "GPU Menger bricks differ from the CPU twin (f32 buffer or f16 atlas) for {failures:?}");
}
