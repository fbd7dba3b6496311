//! T2: the ray-cast *fragment* entry, driven directly by wgpu into an Rgba32Float target
//! (no Bevy, no blending, no 8-bit output), against the CPU mirror pixel by pixel.

mod common;
mod gpu;

use std::borrow::Cow;

use bevy::camera::CameraProjection;
use gigavoxels::reference::render::trace_pixel;
use gigavoxels::render::gpu_types::GpuRayParams;
use gigavoxels::render::pack::pack_scene;
use wgpu::util::DeviceExt;

fn fragment_image(name: &str, size: u32, tweak: impl Fn(&mut gigavoxels::reference::settings::RenderSettings)) -> (Vec<[f32; 4]>, Vec<[f32; 4]>) {
    let (adapter, device, queue) = gpu::device();
    let mut desc = gigavoxels::scene::builtin::scene(name).unwrap();
    desc.settings.width = size;
    desc.settings.height = size;
    tweak(&mut desc.settings);
    let scene = gigavoxels::scene::load::build_scene(desc, std::path::Path::new(".")).unwrap();
    let volumes: Vec<_> = scene.volumes.into_iter().map(|v| v.with_gpu_bricks()).collect();
    let s = scene.desc.settings;
    let cam = scene.desc.camera;
    let (projection, transform) = gigavoxels::components::bevy_camera(&cam, size, size);
    let view = gigavoxels::render::pass::view_params(
        projection.get_clip_from_view(),
        transform.compute_affine(),
        bevy::math::UVec4::new(0, 0, size, size),
        bevy::math::UVec2::new(size, size),
    );
    let packed = pack_scene(&volumes, gpu::pool_limits(&adapter)).unwrap();
    let params = GpuRayParams::new(&gigavoxels::components::VoxelCamera::from(&s), volumes.len() as u32);
    let module = gpu::compose("raycast.wgsl", &[]).unwrap();
    // Compiled as Bevy compiles shaders by default: no runtime checks (no bounds checks, no
    // forced loop bounding). Unbounded loops once miscompiled here on llvmpipe: every loop
    // of the kernel is now bounded by construction, and this test holds it to that.
    let desc_sm = wgpu::ShaderModuleDescriptor { label: None, source: wgpu::ShaderSource::Naga(Cow::Owned(module)) };
    // SAFETY: the module was validated by naga; all loops are bounded and all indexing is
    // in range by construction (the contract tests check the traversal against the mirror).
    let shader = unsafe { device.create_shader_module_trusted(desc_sm, wgpu::ShaderRuntimeChecks::unchecked()) };
    let pipeline = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
        label: None,
        layout: None,
        vertex: wgpu::VertexState { module: &shader, entry_point: Some("vertex"), compilation_options: Default::default(), buffers: &[] },
        fragment: Some(wgpu::FragmentState {
            module: &shader,
            entry_point: Some("fragment"),
            compilation_options: Default::default(),
            targets: &[Some(wgpu::ColorTargetState { format: wgpu::TextureFormat::Rgba32Float, blend: None, write_mask: wgpu::ColorWrites::ALL })],
        }),
        primitive: Default::default(),
        depth_stencil: None,
        multisample: Default::default(),
        multiview_mask: None,
        cache: None,
    });
    let ext = |w, h, d| wgpu::Extent3d { width: w, height: h, depth_or_array_layers: d };
    let uniform = |b: &[u8]| device.create_buffer_init(&wgpu::util::BufferInitDescriptor { label: None, contents: b, usage: wgpu::BufferUsages::UNIFORM });
    let depth = device.create_texture(&wgpu::TextureDescriptor {
        label: None,
        size: ext(size, size, 1),
        mip_level_count: 1,
        sample_count: 1,
        dimension: wgpu::TextureDimension::D2,
        format: wgpu::TextureFormat::Depth32Float,
        usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::RENDER_ATTACHMENT,
        view_formats: &[],
    });
    let target = device.create_texture(&wgpu::TextureDescriptor {
        label: None,
        size: ext(size, size, 1),
        mip_level_count: 1,
        sample_count: 1,
        dimension: wgpu::TextureDimension::D2,
        format: wgpu::TextureFormat::Rgba32Float,
        usage: wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
        view_formats: &[],
    });
    let (depth_view, target_view) = (depth.create_view(&Default::default()), target.create_view(&Default::default()));
    let viewb = uniform(bytemuck::bytes_of(&view));
    let frames: Vec<_> = volumes.iter().map(|v| (v.tree.info.n, v.placement)).collect();
    let origins = gigavoxels::render::pass::eye_origins(&frames, volumes.len(), bevy::math::DVec3::from(cam.position));
    let g0 = gpu::pools_bind_group(&device, &queue, &pipeline.get_bind_group_layout(0), &packed, &params, &origins);
    let g1 = device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: None,
        layout: &pipeline.get_bind_group_layout(1),
        entries: &[
            wgpu::BindGroupEntry { binding: 0, resource: viewb.as_entire_binding() },
            wgpu::BindGroupEntry { binding: 1, resource: wgpu::BindingResource::TextureView(&depth_view) },
        ],
    });
    let row = (size * 16).next_multiple_of(256);
    let staging = device.create_buffer(&wgpu::BufferDescriptor {
        label: None,
        size: (row * size) as u64,
        usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });
    let mut enc = device.create_command_encoder(&Default::default());
    {
        // Clear the depth to the far plane (0, reverse-Z), as the opaque pass leaves it with no meshes.
        enc.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: None,
            color_attachments: &[],
            depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                view: &depth_view,
                depth_ops: Some(wgpu::Operations { load: wgpu::LoadOp::Clear(0.0), store: wgpu::StoreOp::Store }),
                stencil_ops: None,
            }),
            timestamp_writes: None,
            occlusion_query_set: None,
            multiview_mask: None,
        });
    }
    {
        let mut pass = enc.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: None,
            color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                view: &target_view,
                depth_slice: None,
                resolve_target: None,
                ops: wgpu::Operations { load: wgpu::LoadOp::Clear(wgpu::Color::TRANSPARENT), store: wgpu::StoreOp::Store },
            })],
            depth_stencil_attachment: None,
            timestamp_writes: None,
            occlusion_query_set: None,
            multiview_mask: None,
        });
        pass.set_pipeline(&pipeline);
        pass.set_bind_group(0, &g0, &[]);
        pass.set_bind_group(1, &g1, &[]);
        pass.draw(0..3, 0..1);
    }
    enc.copy_texture_to_buffer(
        wgpu::TexelCopyTextureInfo { texture: &target, mip_level: 0, origin: wgpu::Origin3d::ZERO, aspect: wgpu::TextureAspect::All },
        wgpu::TexelCopyBufferInfo { buffer: &staging, layout: wgpu::TexelCopyBufferLayout { offset: 0, bytes_per_row: Some(row), rows_per_image: Some(size) } },
        ext(size, size, 1),
    );
    queue.submit([enc.finish()]);
    staging.slice(..).map_async(wgpu::MapMode::Read, |r| r.unwrap());
    device.poll(wgpu::PollType::wait_indefinitely()).unwrap();
    let bytes = staging.slice(..).get_mapped_range().to_vec();
    let mut gpu = Vec::new();
    for y in 0..size {
        let line: &[[f32; 4]] = bytemuck::cast_slice(&bytes[(y * row) as usize..(y * row + size * 16) as usize]);
        gpu.extend_from_slice(line);
    }
    // The CPU twin traces the rays the pass builds (its unprojection, in Rust), so the
    // comparison isolates the kernel; camera-basis rays are compared in gpu_contract.
    let mut cpu = Vec::new();
    for y in 0..size {
        for x in 0..size {
            let ray = gigavoxels::render::pass::pixel_ray_from_view(&view, bevy::math::Vec2::new(x as f32 + 0.5, y as f32 + 0.5));
            let (acc, _) = trace_pixel(&volumes, &ray, &s);
            cpu.push([acc.colour.x, acc.colour.y, acc.colour.z, 1.0 - acc.transmittance]);
        }
    }
    (gpu, cpu)
}

#[test]
fn fragment_pass_matches_the_mirror_per_pixel() {
    // Pixel by pixel against the mirror on the pass's own rays (unprojected on the CPU the
    // same way): same kernel, same f16 bricks. Calibrated on llvmpipe: cloud 1.5e-6, sphere
    // 1.2e-5; budget 1e-4. Smooth fields only: in the brain (steep transfer function) and the
    // Menger sponge (crisp voxels, gradient normals) an ulp of ray direction moves colour by
    // up to 2e-3 / 2e-2 at a few pixels, and the slab's tilted faces put rays within an ulp
    // of node planes (2e-3); those scenes are compared by FLIP in tests/gpu_images.rs.
    for (name, shading, mip) in [("cloud", true, true), ("cloud", false, true), ("cloud", true, false), ("sphere", true, true)] {
        let (gpu, cpu) = fragment_image(name, 64, |s| {
            s.shading = shading;
            s.mip_filtering = mip;
        });
        let (mut worst, mut at) = (0f32, 0);
        for (i, (g, c)) in gpu.iter().zip(&cpu).enumerate() {
            let d = (0..4).map(|k| (g[k] - c[k]).abs()).fold(0f32, f32::max);
            if d > worst {
                worst = d;
                at = i;
            }
        }
        println!("{name} (shading {shading}, mip {mip}): worst |Δ| {worst:.2e} at pixel ({}, {})", at % 64, at / 64);
        assert!(
            worst <= 1e-4,
            "{name} (shading {shading}, mip {mip}): worst |Δ| {worst} at pixel ({}, {}): gpu {:?} cpu {:?}",
            at % 64,
            at / 64,
            gpu[at],
            cpu[at]
        );
    }
}
