//! T2 kernel contract: a batch of rays traversed by the real WGSL `raycast_volume` on the
//! system adapter (lavapipe in CI) records its visited node sequence, which must equal the
//! CPU mirror's; colour and transmittance agree within filtering precision.

mod common;
mod gpu;

use std::borrow::Cow;
use std::sync::Arc;

use bevy::math::{Affine3A, Vec3};
use common::Rng;
use gigavoxels::production::explicit::ExplicitVolume;
use gigavoxels::production::menger::Menger;
use gigavoxels::production::noise::NoiseCloud;
use gigavoxels::production::shapes::Shape;
use gigavoxels::production::volume_file::ScalarGrid;
use gigavoxels::production::BrickProducer;
use gigavoxels::reference::instance::VolumeInstance;
use gigavoxels::reference::raycast::{raycast_volume, unit_box_interval, Accum, LocalRay, RayStats, Visit, VolumeMaterial, PRECISION_FLOOR};
use gigavoxels::reference::settings::RenderSettings;
use gigavoxels::reference::shading::ShadeParams;
use gigavoxels::reference::transfer::TransferFunction;
use gigavoxels::render::gpu_types::*;
use gigavoxels::render::pack::{pack_scene, quantize_bricks_f16};
use gigavoxels::render::shader_defs::{CONTRACT_MAX_VISITS, CONTRACT_WORKGROUP};
use gigavoxels::structure::{UpToLevel, VolumeTree};
use wgpu::util::DeviceExt;

fn volume(producer: Arc<dyn BrickProducer>, depth: u32) -> VolumeInstance {
    let mut tree = VolumeTree::build(producer.as_ref(), &UpToLevel(depth), common::big_limits()).unwrap();
    quantize_bricks_f16(&mut tree);
    VolumeInstance { tree: Arc::new(tree), producer, world_from_volume: Affine3A::IDENTITY, transfer: None }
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
    let mat = VolumeMaterial {
        kind: v.tree.info.kind,
        transfer: v.transfer.as_ref().map(|t| &t.1),
        shade: ShadeParams { enabled: settings.shading, light: Vec3::from(settings.light_dir).normalize(), view: -ray.dir, normal_from_local: v.normal_from_local() },
    };
    let (mut acc, mut stats, mut visits) = (Accum::default(), RayStats::default(), Vec::new());
    let t = raycast_volume(&v.tree, &mat, ray, settings.step, settings.mip_filtering, settings.opacity_threshold, settings.max_iterations, &mut acc, &mut stats, |x| visits.push(x));
    CpuRay { acc, stats, visits, t }
}

fn rays(rng: &mut Rng, volumes: usize) -> Vec<(usize, LocalRay)> {
    let mut out = Vec::new();
    for vol in 0..volumes {
        for _ in 0..96 {
            let target = Vec3::new(0.2 + 0.6 * rng.f32(), 0.2 + 0.6 * rng.f32(), 0.2 + 0.6 * rng.f32());
            let from = Vec3::new(rng.f32() - 0.5, rng.f32() - 0.5, rng.f32() - 0.5).normalize() * 1.7 + Vec3::splat(0.5);
            let dir = (target - from).normalize();
            let (t0, t1) = unit_box_interval(from, dir);
            // Pixel cones of 1/64 .. 1/512 per unit length: LOD stops at varied levels.
            let slope = [1.0 / 64.0, 1.0 / 128.0, 1.0 / 512.0][rng.below(3) as usize];
            out.push((vol, LocalRay { origin: from, dir, t_start: t0.max(0.0), t_end: t1, t_near: 0.05, slope, min_cell: PRECISION_FLOOR }));
        }
    }
    out
}

#[test]
fn gpu_traversal_visits_the_same_nodes_as_the_cpu_mirror() {
    let (adapter, device, queue) = gpu::device();
    println!("adapter: {}", adapter.get_info().name);
    let volumes = scene();
    let packed = pack_scene(&volumes, adapter.limits().max_texture_dimension_3d).unwrap();
    let settings = RenderSettings { opacity_threshold: 1.0, ..RenderSettings::default() };
    let params = GpuRayParams {
        light_dir: settings.light_dir,
        step: settings.step,
        lod_bias: 1.0,
        opacity_threshold: settings.opacity_threshold,
        max_iterations: settings.max_iterations,
        shading: settings.shading as u32,
        mip_filtering: settings.mip_filtering as u32,
        volume_count: volumes.len() as u32,
        _pad: [0; 2],
    };
    let mut rng = Rng(99);
    let batch = rays(&mut rng, volumes.len());
    let gpu_rays: Vec<GpuContractRay> = batch
        .iter()
        .map(|(v, r)| GpuContractRay {
            origin: r.origin.to_array(),
            t_start: r.t_start,
            dir: r.dir.to_array(),
            t_end: r.t_end,
            t_near: r.t_near,
            slope: r.slope,
            min_cell: r.min_cell,
            volume: *v as u32,
        })
        .collect();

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
    let storage = |label: &str, bytes: &[u8]| device.create_buffer_init(&wgpu::util::BufferInitDescriptor { label: Some(label), contents: bytes, usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC });
    let params_buf = device.create_buffer_init(&wgpu::util::BufferInitDescriptor { label: Some("params"), contents: bytemuck::bytes_of(&params), usage: wgpu::BufferUsages::UNIFORM });
    let nodes_buf = storage("nodes", bytemuck::cast_slice(&packed.nodes));
    let volumes_buf = storage("volumes", bytemuck::cast_slice(&packed.volumes));
    let tf_buf = storage("tf", bytemuck::cast_slice(&packed.tf_table));
    let [w, h, d] = packed.atlas_size;
    let atlas = device.create_texture_with_data(
        &queue,
        &wgpu::TextureDescriptor {
            label: Some("atlas"),
            size: wgpu::Extent3d { width: w, height: h, depth_or_array_layers: d },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D3,
            format: wgpu::TextureFormat::Rgba16Float,
            usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
            view_formats: &[],
        },
        wgpu::util::TextureDataOrder::LayerMajor,
        bytemuck::cast_slice(&packed.atlas),
    );
    let atlas_view = atlas.create_view(&Default::default());
    let sampler = device.create_sampler(&wgpu::SamplerDescriptor {
        mag_filter: wgpu::FilterMode::Linear,
        min_filter: wgpu::FilterMode::Linear,
        address_mode_u: wgpu::AddressMode::ClampToEdge,
        address_mode_v: wgpu::AddressMode::ClampToEdge,
        address_mode_w: wgpu::AddressMode::ClampToEdge,
        ..Default::default()
    });
    let rays_buf = storage("rays", bytemuck::cast_slice(&gpu_rays));
    let n = gpu_rays.len();
    let visits_buf = storage("visits", &vec![0u8; n * CONTRACT_MAX_VISITS as usize * std::mem::size_of::<GpuVisit>()]);
    let counts_buf = storage("counts", &vec![0u8; n * 4]);
    let results_buf = storage("results", &vec![0u8; n * std::mem::size_of::<GpuContractResult>()]);
    let g0 = device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some("pools"),
        layout: &pipeline.get_bind_group_layout(0),
        entries: &[
            wgpu::BindGroupEntry { binding: 0, resource: params_buf.as_entire_binding() },
            wgpu::BindGroupEntry { binding: 1, resource: nodes_buf.as_entire_binding() },
            wgpu::BindGroupEntry { binding: 2, resource: volumes_buf.as_entire_binding() },
            wgpu::BindGroupEntry { binding: 3, resource: wgpu::BindingResource::TextureView(&atlas_view) },
            wgpu::BindGroupEntry { binding: 4, resource: wgpu::BindingResource::Sampler(&sampler) },
            wgpu::BindGroupEntry { binding: 5, resource: tf_buf.as_entire_binding() },
        ],
    });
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
        let staging = device.create_buffer(&wgpu::BufferDescriptor { label: None, size: buf.size(), usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST, mapped_at_creation: false });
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

    let (mut worst_t, mut worst_c, mut total_visits) = (0f32, 0f32, 0usize);
    for (i, (vol, ray)) in batch.iter().enumerate() {
        let cpu = cpu_trace(&volumes[*vol], ray, &settings);
        let g = &results[i];
        assert!(counts[i] as usize <= CONTRACT_MAX_VISITS as usize, "ray {i}: more visits than recorded");
        let gpu_seq: Vec<(u32, [u32; 3], u32)> = visits[i * CONTRACT_MAX_VISITS as usize..][..counts[i] as usize].iter().map(|v| (v.level, v.coord, v.index)).collect();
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
    // remaining difference is hardware filtering precision and exp/log ulps.
    assert!(worst_t <= 2e-3 && worst_c <= 2e-3, "ΔT {worst_t}, Δcolour {worst_c}");
}
