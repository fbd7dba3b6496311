//! H14 for the GPU producer (`shaders/produce_noise.wgsl`): on the system adapter (lavapipe
//! in CI) its bricks equal the CPU producer's (`NoiseCloud`) bit for bit — f32 from the
//! buffer entry, and f16 in the atlas entry against the engine's own f32→f16 packing — at
//! levels 0..6 and 20..23 for M = 8, 16, 32, with 20 octaves, at the volume's border and on
//! lattices up to 2r = 2^59; its 64-bit integer helpers and RNE conversions equal Rust's;
//! the WGSL reads the Rust structs' layouts; and whether the driver fuses multiply-adds.

mod producer_gpu;

use gigavoxels::production::gpu_noise::{self, GpuNoiseJob, GpuNoiseParams};
use gigavoxels::production::noise::NoiseCloud;
use gigavoxels::render::gpu_producer::{GpuProducer, NoiseBatch};
use gigavoxels::render::pack::{f16_bits_to_f32, f32_to_f16_bits};
use gigavoxels::structure::NodeKey;
use gigavoxels::structure::addressing::cells_per_axis;
use producer_gpu::{Agreement, Gpu, cpu_brick, is_empty, surface_keys, ulps_f16, ulps_f32};

#[derive(Default)]
struct Totals {
    buffer: Agreement,
    atlas: Agreement,
}

fn check(gpu: &GpuProducer, cloud: &NoiseCloud, level: u32, keys: &[NodeKey], t: &mut Totals, name: &str) {
    if keys.is_empty() {
        return;
    }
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
        gpu.adapter_name()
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
    let mut jobs: [GpuNoiseJob; 2] = bytemuck::Zeroable::zeroed();
    for (i, w) in bytemuck::cast_slice_mut::<GpuNoiseJob, u32>(&mut jobs).iter_mut().enumerate() {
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
    assert_eq!(got, want, "WGSL NoiseParams/NoiseJob field offsets differ from the Rust structs");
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
    println!("f16_rounded equals the engine packer (pack::f32_to_f16_bits) on {} f32 values", bits.len());
}

/// Reports whether the driver fuses `a * b + c` (WGSL has no way to forbid it; the
/// producer's `rounded` fence does), on inputs where a fused result differs.
#[test]
fn probe_driver_contraction() {
    let gpu = Gpu::new();
    let pipeline = gpu.pipeline(&helper_source(), "probe_fma");
    let a = 1.0 + f32::EPSILON * 2048.0; // 1 + 2^-12
    let (b, c) = (a, -(1.0 + f32::EPSILON * 4096.0)); // a·b = 1 + 2^-11 + 2^-24 exactly
    let input = gpu.buffer(bytemuck::cast_slice(&[a, b, c, 0.0]), wgpu::BufferUsages::STORAGE);
    let out = gpu.zeroed(16, wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC);
    let group = gpu.bind(&pipeline, &[(15, input.as_entire_binding()), (16, out.as_entire_binding())]);
    gpu.dispatch(&pipeline, &group, [1, 1, 1]);
    let got: Vec<f32> = bytemuck::cast_slice(&gpu.read_buffer(&out)).to_vec();
    let (unfused, fused) = (a * b + c, a.mul_add(b, c));
    assert_ne!(unfused, fused);
    println!(
        "{}: a*b + c = {:e} ({}), fma = {:e}, fenced = {:e}, c + b*a = {:e}; CPU unfused {unfused:e}, fused {fused:e}",
        gpu.adapter_name(),
        got[0],
        if got[0] == fused { "FUSED" } else { "not fused" },
        got[1],
        got[2],
        got[3]
    );
    // WGSL lets fma() round twice (its accuracy is that of e1 * e2 + e3): llvmpipe does.
    println!("WGSL fma() is {} on this adapter", if got[1] == fused { "fused" } else { "NOT fused (split into mul + add)" });
    assert_eq!(got[2], unfused, "the fence must keep the product rounded");
}
