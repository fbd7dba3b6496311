//! T2 kernel contract: a batch of rays traversed by the real WGSL `raycast_volume` on the
//! system adapter (lavapipe in CI) records its visited node sequence, which must equal the
//! CPU mirror's; colour and transmittance agree within filtering precision.

mod common;
mod gpu;

use std::borrow::Cow;
use std::sync::Arc;

use bevy::math::{Affine3A, Vec3};
use common::Rng;
use gigavoxels::production::BrickProducer;
use gigavoxels::production::explicit::ExplicitVolume;
use gigavoxels::production::menger::Menger;
use gigavoxels::production::noise::NoiseCloud;
use gigavoxels::production::shapes::Shape;
use gigavoxels::production::volume_file::ScalarGrid;
use gigavoxels::reference::instance::VolumeInstance;
use gigavoxels::reference::origin::{ORIGIN_LEVELS, OriginLevel, origin_table};
use gigavoxels::reference::raycast::{Accum, LocalRay, RayStats, Visit, unit_box_interval};
use gigavoxels::reference::settings::RenderSettings;
use gigavoxels::reference::transfer::TransferFunction;
use gigavoxels::render::gpu_types::*;
use gigavoxels::render::pack::pack_scene;
use gigavoxels::render::shader_defs::{CONTRACT_MAX_VISITS, CONTRACT_WORKGROUP};
use gigavoxels::structure::f16::quantize_bricks_f16;
use gigavoxels::structure::{UpToLevel, VolumeTree};
use wgpu::util::DeviceExt;

fn volume(producer: Arc<dyn BrickProducer>, depth: u32) -> VolumeInstance {
    let mut tree = VolumeTree::build(producer.as_ref(), &UpToLevel(depth), common::big_limits()).unwrap();
    quantize_bricks_f16(&mut tree);
    VolumeInstance::new(Arc::new(tree), producer, Affine3A::IDENTITY)
}

fn scene() -> Vec<VolumeInstance> {
    let grid = ScalarGrid {
        dims: [24, 20, 16],
        spacing: [1.0; 3],
        data: (0..24 * 20 * 16).map(|i| ((i % 24) as f32 / 23.0 * (((i / 24) % 20) as f32 / 19.0)).clamp(0.0, 1.0)).collect(),
    };
    let scan = volume(Arc::new(ExplicitVolume::new(&grid, 2, 8, 1).unwrap()), 2).with_transfer(TransferFunction::default_scan());
    vec![
        volume(Arc::new(NoiseCloud { max_level: 3, ..NoiseCloud::default() }), 3),
        volume(Arc::new(Menger { max_level: 2, ..Menger::default() }), 2),
        volume(Arc::new(Shape { max_level: 3, ..Shape::default() }), 3),
        scan,
    ]
}

struct CpuRay {
    acc: Accum,
    stats: RayStats,
    visits: Vec<Visit>,
    t: f32,
}

fn cpu_trace(v: &VolumeInstance, ray: &LocalRay, settings: &RenderSettings) -> CpuRay {
    // The kernel lights along the local ray (`-r.dir`), as the contract entry does.
    let (mut acc, mut stats, mut visits) = (Accum::default(), RayStats::default(), Vec::new());
    let t = gigavoxels::reference::render::trace_volume(v, ray, -ray.dir, settings, &mut acc, &mut stats, |x| {
        visits.push(x);
        true
    });
    CpuRay { acc, stats, visits, t }
}

fn rays(rng: &mut Rng, volumes: usize) -> Vec<(usize, LocalRay)> {
    let mut out = Vec::new();
    for vol in 0..volumes {
        for _ in 0..96 {
            let target = Vec3::new(0.2 + 0.6 * rng.f32(), 0.2 + 0.6 * rng.f32(), 0.2 + 0.6 * rng.f32());
            let from = Vec3::new(rng.f32() - 0.5, rng.f32() - 0.5, rng.f32() - 0.5).normalize() * 1.7 + Vec3::splat(0.5);
            let dir = (target - from).normalize();
            let (t0, t1) = unit_box_interval(from.as_dvec3(), dir);
            // Pixel cones of 1/64 .. 1/512 per unit length: LOD stops at varied levels.
            let slope = [1.0 / 64.0, 1.0 / 128.0, 1.0 / 512.0][rng.below(3) as usize];
            out.push((vol, LocalRay { origin: from.as_dvec3(), dir, t_start: t0.max(0.0), t_end: t1, t_near: 0.05, slope }));
        }
    }
    out
}

#[test]
fn gpu_traversal_visits_the_same_nodes_as_the_cpu_mirror() {
    let (adapter, device, queue) = gpu::device();
    println!("adapter: {}", adapter.get_info().name);
    let volumes = scene();
    let settings = RenderSettings { opacity_threshold: 1.0, ..RenderSettings::default() };
    let params = GpuRayParams::new(&gigavoxels::components::VoxelCamera::from(&settings), volumes.len() as u32);
    let mut rng = Rng(99);
    let batch = rays(&mut rng, volumes.len());

    let (visits, counts, results) = run_contract(&device, &queue, gpu::pool_limits(&adapter), &volumes, &batch, params);

    let (mut worst_t, mut worst_c, mut total_visits) = (0f32, 0f32, 0usize);
    for (i, (vol, ray)) in batch.iter().enumerate() {
        let cpu = cpu_trace(&volumes[*vol], ray, &settings);
        let g = &results[i];
        assert!(counts[i] as usize <= CONTRACT_MAX_VISITS as usize, "ray {i}: more visits than recorded");
        let gpu_seq: Vec<(u32, [u32; 3], u32)> =
            visits[i * CONTRACT_MAX_VISITS as usize..][..counts[i] as usize].iter().map(|v| (v.level, v.coord, v.index)).collect();
        let cpu_seq: Vec<(u32, [u32; 3], u32)> = cpu.visits.iter().map(|v| (v.key.level, v.key.coord.map(|c| c as u32), v.index)).collect();
        assert_eq!(gpu_seq, cpu_seq, "ray {i} (volume {vol}): node sequence differs");
        for (gv, cv) in visits[i * CONTRACT_MAX_VISITS as usize..][..counts[i] as usize].iter().zip(&cpu.visits) {
            // Same f32 operations on both sides: t lists agree to a few ulps.
            assert!((gv.t_in - cv.t0).abs() <= 4.0 * f32::EPSILON * cv.t0.abs().max(1.0), "ray {i}: t0 {} vs {}", gv.t_in, cv.t0);
            assert!((gv.t_out - cv.t1).abs() <= 4.0 * f32::EPSILON * cv.t1.abs().max(1.0), "ray {i}: t1 {} vs {}", gv.t_out, cv.t1);
        }
        assert_eq!((g.visited, g.cap_hits), (cpu.stats.nodes as u32, 0), "ray {i}");
        assert_eq!(g.samples, cpu.stats.samples as u32, "ray {i}: sample count");
        worst_t = worst_t.max((g.transmittance - cpu.acc.transmittance).abs());
        worst_c = worst_c.max((Vec3::from(g.colour) - cpu.acc.colour).abs().max_element());
        assert!((g.t_stop - cpu.t).abs() <= 4.0 * f32::EPSILON * cpu.t.abs().max(1.0), "ray {i}: stop {} vs {}", g.t_stop, cpu.t);
        total_visits += cpu.visits.len();
    }
    println!("{} rays, {total_visits} visits equal; worst |ΔT| {worst_t:.2e}, worst |Δcolour| {worst_c:.2e}", batch.len());
    // Colour and transmittance: the atlas holds the same f16 values the mirror reads; the
    // remaining difference is filtering precision and exp/log ulps. Calibrated on llvmpipe:
    // 1.3e-6 / 3.4e-6; budget 1e-4.
    assert!(worst_t <= 1e-4 && worst_c <= 1e-4, "ΔT {worst_t}, Δcolour {worst_c}");
}

/// Runs the contract kernel on `batch` over `volumes`; returns (visits, counts, results).
fn run_contract(
    device: &wgpu::Device,
    queue: &wgpu::Queue,
    limits: gigavoxels::render::pack::PoolLimits,
    volumes: &[VolumeInstance],
    batch: &[(usize, LocalRay)],
    params: GpuRayParams,
) -> (Vec<GpuVisit>, Vec<u32>, Vec<GpuContractResult>) {
    let packed = pack_scene(volumes, limits).unwrap();
    let gpu_rays: Vec<GpuContractRay> = batch
        .iter()
        .enumerate()
        .map(|(i, (v, r))| GpuContractRay {
            origin: r.origin.as_vec3().to_array(),
            t_start: r.t_start,
            dir: r.dir.to_array(),
            t_end: r.t_end,
            t_near: r.t_near,
            slope: r.slope,
            table: (i * ORIGIN_LEVELS) as u32,
            volume: *v as u32,
        })
        .collect();
    // One origin table per ray, made in f64 as the pass makes the eye's.
    let origins: Vec<OriginLevel> = batch.iter().flat_map(|(v, r)| origin_table(r.origin, volumes[*v].tree.info.n)).collect();
    let module = gpu::compose("raycast_contract.wgsl", &["GV_RECORD_VISITS"]).unwrap();
    let shader = device.create_shader_module(wgpu::ShaderModuleDescriptor { label: Some("contract"), source: wgpu::ShaderSource::Naga(Cow::Owned(module)) });
    let pipeline = device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
        label: Some("contract"),
        layout: None,
        module: &shader,
        entry_point: Some("contract"),
        compilation_options: Default::default(),
        cache: None,
    });
    let storage = |label: &str, bytes: &[u8]| {
        device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some(label),
            contents: bytes,
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
        })
    };
    let rays_buf = storage("rays", bytemuck::cast_slice(&gpu_rays));
    let n = gpu_rays.len();
    let visits_buf = storage("visits", &vec![0u8; n * CONTRACT_MAX_VISITS as usize * std::mem::size_of::<GpuVisit>()]);
    let counts_buf = storage("counts", &vec![0u8; n * 4]);
    let results_buf = storage("results", &vec![0u8; n * std::mem::size_of::<GpuContractResult>()]);
    let g0 = gpu::pools_bind_group(device, queue, &pipeline.get_bind_group_layout(0), &packed, &params, bytemuck::cast_slice(&origins));
    let g1 = device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some("contract"),
        layout: &pipeline.get_bind_group_layout(1),
        entries: &[
            wgpu::BindGroupEntry { binding: 0, resource: rays_buf.as_entire_binding() },
            wgpu::BindGroupEntry { binding: 1, resource: visits_buf.as_entire_binding() },
            wgpu::BindGroupEntry { binding: 2, resource: counts_buf.as_entire_binding() },
            wgpu::BindGroupEntry { binding: 3, resource: results_buf.as_entire_binding() },
        ],
    });
    let mut encoder = device.create_command_encoder(&Default::default());
    {
        let mut pass = encoder.begin_compute_pass(&Default::default());
        pass.set_pipeline(&pipeline);
        pass.set_bind_group(0, &g0, &[]);
        pass.set_bind_group(1, &g1, &[]);
        pass.dispatch_workgroups((n as u32).div_ceil(CONTRACT_WORKGROUP), 1, 1);
    }
    let read = |buf: &wgpu::Buffer, encoder: &mut wgpu::CommandEncoder| {
        let staging = device.create_buffer(&wgpu::BufferDescriptor {
            label: None,
            size: buf.size(),
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        encoder.copy_buffer_to_buffer(buf, 0, &staging, 0, buf.size());
        staging
    };
    let (sv, sc, sr) = (read(&visits_buf, &mut encoder), read(&counts_buf, &mut encoder), read(&results_buf, &mut encoder));
    queue.submit([encoder.finish()]);
    let fetch = |b: &wgpu::Buffer| {
        b.slice(..).map_async(wgpu::MapMode::Read, |r| r.unwrap());
        device.poll(wgpu::PollType::wait_indefinitely()).unwrap();
        b.slice(..).get_mapped_range().to_vec()
    };
    let visits: Vec<GpuVisit> = bytemuck::cast_slice(&fetch(&sv)).to_vec();
    let counts: Vec<u32> = bytemuck::cast_slice(&fetch(&sc)).to_vec();
    let results: Vec<GpuContractResult> = bytemuck::cast_slice(&fetch(&sr)).to_vec();

    (visits, counts, results)
}

/// Compares the kernel with the mirror on every pixel ray of a built-in scene at 64², over
/// the scene's preloaded (camera-LOD) trees, with the scene's own settings.
fn camera_contract(name: &str) -> (usize, f32, f32) {
    let (adapter, device, queue) = gpu::device();
    let mut desc = gigavoxels::scene::builtin::scene(name).unwrap();
    desc.settings.width = 64;
    desc.settings.height = 64;
    let scene = gigavoxels::scene::load::build_scene(desc, std::path::Path::new(".")).unwrap();
    let volumes: Vec<VolumeInstance> = scene.volumes.into_iter().map(|v| v.with_gpu_bricks()).collect();
    let s = scene.desc.settings;
    let frame = scene.desc.camera.frame().unwrap();
    let mut batch = Vec::new();
    for y in 0..s.height {
        for x in 0..s.width {
            let ray = frame.ray(x, y, s.width, s.height);
            for hit in gigavoxels::reference::render::volume_hits(&volumes, &ray, s.lod_bias) {
                batch.push((hit.volume, hit.ray));
            }
        }
    }
    let params = GpuRayParams::new(&gigavoxels::components::VoxelCamera::from(&s), volumes.len() as u32);
    let (_, _, results) = run_contract(&device, &queue, gpu::pool_limits(&adapter), &volumes, &batch, params);
    let (mut worst_t, mut worst_c, mut mismatched) = (0f32, 0f32, 0);
    for (i, (vol, ray)) in batch.iter().enumerate() {
        // Each volume separately from full transmittance: the per-volume kernel contract.
        let cpu = cpu_trace(&volumes[*vol], ray, &s);
        let g = &results[i];
        let dt = (g.transmittance - cpu.acc.transmittance).abs();
        let dc = (Vec3::from(g.colour) - cpu.acc.colour).abs().max_element();
        if dt > 1e-4 || dc > 1e-4 || g.visited as u64 != cpu.stats.nodes {
            mismatched += 1;
            if mismatched <= 3 {
                println!(
                    "{name} ray {i}: gpu T {} c {:?} visited {} samples {}; cpu T {} c {:?} visited {} samples {}",
                    g.transmittance, g.colour, g.visited, g.samples, cpu.acc.transmittance, cpu.acc.colour, cpu.stats.nodes, cpu.stats.samples
                );
            }
        }
        worst_t = worst_t.max(dt);
        worst_c = worst_c.max(dc);
    }
    println!("{name}: {} rays, {mismatched} mismatched, worst |ΔT| {worst_t:.2e}, |Δcolour| {worst_c:.2e}", batch.len());
    (mismatched, worst_t, worst_c)
}

/// Every pixel's rays of the six built-in scenes of the bench (64², preloaded trees, the
/// same local rays on both sides) match the mirror within 1e-4 in transmittance and colour
/// and visit the same nodes. Measured on llvmpipe (Mesa 25.0.7): worst |ΔT| ≤ 1.3e-6,
/// |Δcolour| ≤ 9.3e-6 (menger). The fragment pass's own rays (`tests/gpu_pass.rs`) are
/// unprojected by the GPU, an ulp off the CPU's, which the steep scenes amplify; here both
/// sides trace the identical ray, so all six are held to 1e-4.
#[test]
fn camera_rays_over_preloaded_trees_match_the_mirror() {
    for name in ["default", "sphere", "slab", "menger", "cloud", "brain"] {
        let (mismatched, worst_t, worst_c) = camera_contract(name);
        assert_eq!(mismatched, 0, "{name}: worst |ΔT| {worst_t}, |Δcolour| {worst_c}");
    }
}

#[test]
fn pass_ray_setup_matches_the_cpu_camera() {
    pass_ray_setup_matches_at([0.0; 3]);
}

/// The bench's `far` view: camera and volumes 4096 units from the origin. The eye-relative
/// unprojection keeps directions as exact as at the origin.
#[test]
fn pass_ray_setup_is_as_exact_far_from_the_origin() {
    pass_ray_setup_matches_at(gigavoxels::bench::views::FAR_OFFSET);
}

fn pass_ray_setup_matches_at(offset: [f32; 3]) {
    // The fragment pass builds rays by unprojecting Bevy's matrices; the CPU builds them from
    // the camera basis. Both must give the same local rays (origin, direction, interval,
    // near floor and cone slope) for every pixel and volume.
    use bevy::camera::CameraProjection;
    let (adapter, device, queue) = gpu::device();
    let base = gigavoxels::scene::builtin::scene("default").unwrap();
    let mut camera = base.camera.clone();
    camera.position = std::array::from_fn(|a| camera.position[a] + offset[a] as f64);
    camera.look_at = std::array::from_fn(|a| camera.look_at[a] + offset[a] as f64);
    let mut desc = gigavoxels::bench::views::View { name: "offset", camera, offset }.apply(&base);
    let (w, h) = (64u32, 64u32);
    desc.settings.width = w;
    desc.settings.height = h;
    let scene = gigavoxels::scene::load::build_scene(desc, std::path::Path::new(".")).unwrap();
    let cam = scene.desc.camera;
    let (projection, transform) = gigavoxels::components::bevy_camera(&cam, w, h);
    let view = gigavoxels::render::pass::view_params(
        projection.get_clip_from_view(),
        transform.compute_affine(),
        bevy::math::UVec4::new(0, 0, w, h),
        bevy::math::UVec2::new(w, h),
    );
    let volumes = &scene.volumes;
    let packed = pack_scene(volumes, gpu::pool_limits(&adapter)).unwrap();
    let s = scene.desc.settings;
    let params = GpuRayParams { lod_bias: s.lod_bias, volume_count: volumes.len() as u32, ..Default::default() };
    let module = gpu::compose("raycast_contract.wgsl", &["GV_RECORD_VISITS"]).unwrap();
    let shader = device.create_shader_module(wgpu::ShaderModuleDescriptor { label: None, source: wgpu::ShaderSource::Naga(Cow::Owned(module)) });
    let pipeline = device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
        label: None,
        layout: None,
        module: &shader,
        entry_point: Some("view_rays_kernel"),
        compilation_options: Default::default(),
        cache: None,
    });
    let n = (w * h) as usize * volumes.len();
    let uniform = |b: &[u8]| device.create_buffer_init(&wgpu::util::BufferInitDescriptor { label: None, contents: b, usage: wgpu::BufferUsages::UNIFORM });
    let storage = |b: &[u8]| {
        device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: None,
            contents: b,
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
        })
    };
    let (pb, vb) = (uniform(bytemuck::bytes_of(&params)), storage(bytemuck::cast_slice(&packed.volumes)));
    let (view_b, out) = (uniform(bytemuck::bytes_of(&view)), storage(&vec![0u8; n * std::mem::size_of::<GpuContractRay>()]));
    let frames: Vec<_> = volumes.iter().map(|v| (v.tree.info.n, v.placement)).collect();
    let ob = storage(&gigavoxels::render::pass::eye_origins(&frames, volumes.len(), bevy::math::DVec3::from(cam.position)));
    let g0 = device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: None,
        layout: &pipeline.get_bind_group_layout(0),
        entries: &[
            wgpu::BindGroupEntry { binding: 0, resource: pb.as_entire_binding() },
            wgpu::BindGroupEntry { binding: 2, resource: vb.as_entire_binding() },
            wgpu::BindGroupEntry { binding: 6, resource: ob.as_entire_binding() },
        ],
    });
    let g1 = device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: None,
        layout: &pipeline.get_bind_group_layout(1),
        entries: &[
            wgpu::BindGroupEntry { binding: 4, resource: view_b.as_entire_binding() },
            wgpu::BindGroupEntry { binding: 5, resource: out.as_entire_binding() },
        ],
    });
    let staging = device.create_buffer(&wgpu::BufferDescriptor {
        label: None,
        size: out.size(),
        usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });
    let mut enc = device.create_command_encoder(&Default::default());
    {
        let mut pass = enc.begin_compute_pass(&Default::default());
        pass.set_pipeline(&pipeline);
        pass.set_bind_group(0, &g0, &[]);
        pass.set_bind_group(1, &g1, &[]);
        pass.dispatch_workgroups((n as u32).div_ceil(CONTRACT_WORKGROUP), 1, 1);
    }
    enc.copy_buffer_to_buffer(&out, 0, &staging, 0, out.size());
    queue.submit([enc.finish()]);
    staging.slice(..).map_async(wgpu::MapMode::Read, |r| r.unwrap());
    device.poll(wgpu::PollType::wait_indefinitely()).unwrap();
    let gpu: Vec<GpuContractRay> = bytemuck::cast_slice(&staging.slice(..).get_mapped_range()).to_vec();
    let frame = cam.frame().unwrap();
    let (mut worst_dir, mut worst_slope, mut worst_near, mut hits) = (0f32, 0f32, 0f32, 0);
    for y in 0..h {
        for x in 0..w {
            let ray = frame.ray(x, y, w, h);
            let cpu_hits = gigavoxels::reference::render::volume_hits(volumes, &ray, s.lod_bias);
            for vi in 0..volumes.len() {
                let g = &gpu[(y * w + x) as usize * volumes.len() + vi];
                let c = cpu_hits.iter().find(|h| h.volume == vi);
                assert_eq!(g.volume == 1, c.is_some(), "pixel ({x},{y}) volume {vi}: hit disagreement");
                if let Some(c) = c {
                    hits += 1;
                    worst_dir = worst_dir.max((Vec3::from(g.dir) - c.ray.dir).abs().max_element());
                    worst_slope = worst_slope.max((g.slope / c.ray.slope - 1.0).abs());
                    worst_near = worst_near.max((g.t_near / c.ray.t_near - 1.0).abs());
                }
            }
        }
    }
    println!("{hits} volume rays: worst |Δdir| {worst_dir:.2e}, slope rel {worst_slope:.2e}, t_near rel {worst_near:.2e}");
    // f32 unprojection through relative_from_clip vs the camera basis. Calibrated on
    // llvmpipe: 2.1e-7 at the origin, 1.5e-7 at 4096 (unprojecting world points and
    // subtracting the eye gave 1.2e-5 at the origin and, analytically, ulp(4096)/near ≈ 2e-2
    // there). Slope is exact, t_near within 4e-7.
    assert!(worst_dir <= 1e-6 && worst_slope <= 1e-6 && worst_near <= 1e-6, "|Δdir| {worst_dir}, slope {worst_slope}, t_near {worst_near}");
}

#[test]
fn f8_child_pointer_loops_end_at_the_iteration_cap_on_the_gpu_as_on_the_mirror() {
    // testing.md F8: a corrupt node pool (tests/common `child_loop_tree`, child tiles pointing
    // back up the tree). The kernel and the mirror must end every ray at the same place, count
    // the same cap hits (`GpuContractResult::cap_hits` = `RayStats::cap_hits`), and visit the
    // same nodes; the dispatch must return (no hang: every loop of the kernel is bounded).
    let (adapter, device, queue) = gpu::device();
    println!("adapter: {}", adapter.get_info().name);
    let settings = RenderSettings { opacity_threshold: 1.0, ..RenderSettings::default() };
    let cap = settings.max_iterations;
    let params = GpuRayParams::new(&gigavoxels::components::VoxelCamera::from(&settings), 1);
    let mut rng = Rng(1808);
    for (n, self_loop) in [(2, false), (2, true), (3, false)] {
        let mut tree = common::child_loop_tree(n, self_loop);
        quantize_bricks_f16(&mut tree);
        let producer: Arc<dyn BrickProducer> = Arc::new(Shape::default());
        let v = VolumeInstance::new(Arc::new(tree), producer, Affine3A::IDENTITY);
        let mut batch = rays(&mut rng, 1);
        for (i, (_, r)) in batch.iter_mut().enumerate() {
            // The pass's cones of 1/64 .. 1/512 per unit length, and finer ones (1e-5) that
            // cannot cross the cube in `cap` nodes of their level.
            if i % 2 == 0 {
                r.slope = 1e-5;
            }
        }
        let start = std::time::Instant::now();
        let (visits, counts, results) = run_contract(&device, &queue, gpu::pool_limits(&adapter), std::slice::from_ref(&v), &batch, params);
        let gpu_s = start.elapsed().as_secs_f64();
        let mut capped = 0;
        for (i, (_, ray)) in batch.iter().enumerate() {
            let cpu = cpu_trace(&v, ray, &settings);
            let g = &results[i];
            assert_eq!((g.cap_hits, g.visited), (cpu.stats.cap_hits as u32, cpu.stats.nodes as u32), "N = {n}, ray {i}: cap hits, visits");
            assert_eq!(counts[i] as usize, cpu.visits.len(), "N = {n}, ray {i}: recorded visits");
            let recorded = (counts[i] as usize).min(CONTRACT_MAX_VISITS as usize);
            let gpu_seq: Vec<(u32, [u32; 3], u32)> =
                visits[i * CONTRACT_MAX_VISITS as usize..][..recorded].iter().map(|v| (v.level, v.coord, v.index)).collect();
            let cpu_seq: Vec<(u32, [u32; 3], u32)> = cpu.visits[..recorded].iter().map(|v| (v.key.level, v.key.coord.map(|c| c as u32), v.index)).collect();
            assert_eq!(gpu_seq, cpu_seq, "N = {n}, ray {i}: node sequence differs");
            assert!((g.t_stop - cpu.t).abs() <= 4.0 * f32::EPSILON * cpu.t.abs().max(1.0), "N = {n}, ray {i}: stop {} vs {}", g.t_stop, cpu.t);
            assert!(g.transmittance.is_finite() && Vec3::from(g.colour).is_finite(), "N = {n}, ray {i}: not finite");
            if g.cap_hits == 1 {
                assert_eq!(g.visited, cap, "N = {n}, ray {i}: a capped ray integrated `cap` nodes");
            }
            capped += g.cap_hits;
        }
        println!("N = {n}, self loop {self_loop}: {capped} of {} rays capped on both; GPU {gpu_s:.2} s", batch.len());
        assert!(capped as usize >= batch.len() / 4, "N = {n}: only {capped} cap hits");
    }
}
