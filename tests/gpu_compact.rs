//! The compaction kernel (`shaders/compact.wgsl`, paper §6.1.2) against its CPU twin
//! `render::feedback::compact` on the system adapter (lavapipe in CI): same header, same
//! entries in the same order, bit for bit — including arrays that are not a multiple of the
//! workgroup, an empty kind, a list that overflows its capacity, and sparse use of pools
//! of up to 256k tiles, where the kernel visits only the blocks the rays marked. Then the decoder
//! splits a list back into volumes by their offsets.

mod common;
mod gpu;

use std::borrow::Cow;

use gigavoxels::render::feedback::{GpuCompactParams, MarkLayout, compact, decode, stamp_marks};
use gigavoxels::render::gpu_types::GpuVolume;
use gigavoxels::render::shader_defs::COMPACT_HEADER;
use wgpu::util::DeviceExt;

/// The marks the rays leave with `stamps` (the twin's `stamp_marks` for every entry stamped
/// `frame`) over `lens` as bound, plus `stale` block and super-block words stamped `frame`
/// with no entry of the frame in them (rays never leave those; the kernel must not care).
fn marks_of(frame: u32, stamps: [&[u32]; 3], lens: [u32; 3], stale: &[usize]) -> Vec<u32> {
    let layout = MarkLayout::new(lens);
    let mut marks = vec![0u32; layout.words() as usize];
    for (kind, a) in [(0, stamps[0]), (1, stamps[1]), (2, stamps[2])] {
        for (i, &s) in a.iter().enumerate() {
            if s == frame {
                stamp_marks(&mut marks, &layout, frame, kind, i as u32);
            }
        }
    }
    for &w in stale {
        let w = w % marks.len();
        marks[w] = frame;
    }
    marks
}

fn run_gpu(device: &wgpu::Device, queue: &wgpu::Queue, frame: u32, stamps: [&[u32]; 3], capacity: u32, stale: &[usize]) -> Vec<u32> {
    let storage = |bytes: &[u8], usage: wgpu::BufferUsages| {
        let padded: Vec<u8> = if bytes.is_empty() { vec![0; 4] } else { bytes.to_vec() };
        device.create_buffer_init(&wgpu::util::BufferInitDescriptor { label: None, contents: &padded, usage })
    };
    let params =
        GpuCompactParams { frame, tiles: stamps[0].len() as u32, bricks: stamps[1].len() as u32, nodes: stamps[2].len() as u32, capacity, _pad: [0; 3] };
    let p = storage(bytemuck::bytes_of(&params), wgpu::BufferUsages::UNIFORM);
    let s: Vec<wgpu::Buffer> = stamps.iter().map(|a| storage(bytemuck::cast_slice(a), wgpu::BufferUsages::STORAGE)).collect();
    // As bound: an empty array is one padding word.
    let lens = stamps.map(|a| a.len().max(1) as u32);
    let marks = storage(bytemuck::cast_slice(&marks_of(frame, stamps, lens, stale)), wgpu::BufferUsages::STORAGE);
    let out = output_buffer(device, capacity);
    let resources = [
        p.as_entire_binding(),
        s[0].as_entire_binding(),
        s[1].as_entire_binding(),
        s[2].as_entire_binding(),
        out.as_entire_binding(),
        marks.as_entire_binding(),
    ];
    dispatch(device, queue, "compact.wgsl", "compact", &resources, &out)
}

/// Builds the kernel `entry` of `file`, binds `resources` to group 0 in order, runs one
/// workgroup and reads `out` back.
fn dispatch(device: &wgpu::Device, queue: &wgpu::Queue, file: &str, entry: &str, resources: &[wgpu::BindingResource], out: &wgpu::Buffer) -> Vec<u32> {
    let module = gpu::compose(file, &[]).unwrap();
    let shader = device.create_shader_module(wgpu::ShaderModuleDescriptor { label: Some(entry), source: wgpu::ShaderSource::Naga(Cow::Owned(module)) });
    let pipeline = device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
        label: Some(entry),
        layout: None,
        module: &shader,
        entry_point: Some(entry),
        compilation_options: Default::default(),
        cache: None,
    });
    let entries: Vec<wgpu::BindGroupEntry> =
        resources.iter().enumerate().map(|(i, r)| wgpu::BindGroupEntry { binding: i as u32, resource: r.clone() }).collect();
    let group = device.create_bind_group(&wgpu::BindGroupDescriptor { label: None, layout: &pipeline.get_bind_group_layout(0), entries: &entries });
    let staging = device.create_buffer(&wgpu::BufferDescriptor {
        label: None,
        size: out.size(),
        usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });
    let mut encoder = device.create_command_encoder(&Default::default());
    {
        let mut pass = encoder.begin_compute_pass(&Default::default());
        pass.set_pipeline(&pipeline);
        pass.set_bind_group(0, &group, &[]);
        pass.dispatch_workgroups(1, 1, 1);
    }
    encoder.copy_buffer_to_buffer(out, 0, &staging, 0, out.size());
    queue.submit([encoder.finish()]);
    staging.slice(..).map_async(wgpu::MapMode::Read, |r| r.unwrap());
    device.poll(wgpu::PollType::wait_indefinitely()).unwrap();
    let words: Vec<u32> = bytemuck::cast_slice(&staging.slice(..).get_mapped_range()).to_vec();
    words
}

fn output_buffer(device: &wgpu::Device, capacity: u32) -> wgpu::Buffer {
    let words = (COMPACT_HEADER + capacity) as usize;
    device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
        label: None,
        contents: &vec![0u8; words * 4],
        usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
    })
}

fn stamps(rng: &mut common::Rng, len: usize, frame: u32, p_current: f64) -> Vec<u32> {
    (0..len)
        .map(|_| {
            let r = rng.f64();
            if r < p_current {
                frame
            } else if r < 0.7 {
                0
            } else {
                frame - 1 - rng.below(5) as u32
            }
        })
        .collect()
}

#[test]
fn compaction_kernel_equals_cpu_twin() {
    let (_, device, queue) = gpu::device();
    let mut rng = common::Rng(7);
    let frame = 41;
    for (tiles, bricks, nodes, p, capacity) in
        [(1000, 3001, 7777, 0.2, 1 << 16), (256, 0, 513, 0.5, 1 << 12), (5, 7, 9, 1.0, 1 << 8), (4096, 4096, 4096, 0.3, 1000), (300, 301, 302, 0.0, 64)]
    {
        let t = stamps(&mut rng, tiles, frame, p);
        let b = stamps(&mut rng, bricks, frame, p);
        let n = stamps(&mut rng, nodes, frame, p * 0.1);
        let cpu = compact(frame, &t, &b, &n, capacity);
        let stale: Vec<usize> = (0..4).map(|_| rng.below(1 << 20) as usize).collect();
        let gpu_words = run_gpu(&device, &queue, frame, [&t, &b, &n], capacity, &stale);
        let written = cpu[1] as usize;
        println!("{tiles}/{bricks}/{nodes} stamps, capacity {capacity}: {written} entries, overflow {}", cpu[6]);
        assert_eq!(&gpu_words[..7], &cpu[..7], "header");
        assert_eq!(&gpu_words[COMPACT_HEADER as usize..COMPACT_HEADER as usize + written], &cpu[COMPACT_HEADER as usize..], "entries");
    }
}

/// Pools of 8k, 64k and 256k tiles (8 nodes each, a brick slot per 4 tiles) with what one
/// view uses: a few hundred tiles and bricks, a few dozen requests, spread over the pools.
/// The kernel visits only the marked blocks, and still gives the twin's list bit for bit —
/// entries at the first and last index of every array included.
#[test]
fn compaction_of_sparse_use_in_large_pools_equals_cpu_twin() {
    let (_, device, queue) = gpu::device();
    let mut rng = common::Rng(11);
    let frame = 9;
    for tiles in [8 << 10, 64 << 10, 256 << 10] {
        let (bricks, nodes) = (tiles / 4, tiles * 8);
        let sparse = |rng: &mut common::Rng, len: usize, used: usize| {
            let mut a: Vec<u32> = (0..len).map(|_| if rng.f64() < 0.3 { frame - 1 - rng.below(4) as u32 } else { 0 }).collect();
            for _ in 0..used {
                a[rng.below(len as u64) as usize] = frame;
            }
            (a[0], a[len - 1]) = (frame, frame);
            a
        };
        let (t, b, n) = (sparse(&mut rng, tiles, 400), sparse(&mut rng, bricks, 300), sparse(&mut rng, nodes, 40));
        let capacity = 1 << 12;
        let cpu = compact(frame, &t, &b, &n, capacity);
        let gpu_words = run_gpu(&device, &queue, frame, [&t, &b, &n], capacity, &[]);
        let written = cpu[1] as usize;
        let marked = MarkLayout::new([tiles, bricks, nodes].map(|x| x as u32));
        println!("{tiles} tiles, {bricks} slots, {nodes} nodes ({} blocks, {} super-blocks): {written} entries", marked.blocks, marked.supers);
        assert!(written > 700 && cpu[6] == 0, "the case must use entries of every kind and fit: {written}");
        assert_eq!(&gpu_words[..7], &cpu[..7], "header");
        assert_eq!(&gpu_words[COMPACT_HEADER as usize..COMPACT_HEADER as usize + written], &cpu[COMPACT_HEADER as usize..], "entries");
    }
}

#[test]
fn decode_splits_volumes_by_offsets() {
    let vol = |tile_offset, brick_offset, node_offset| GpuVolume { tile_offset, brick_offset, node_offset, ..GpuVolume::default() };
    let layout = [vol(0, 0, 0), vol(10, 20, 80)];
    // tiles 3 (vol 0) and 12 (vol 1, tile 2); bricks 19 (vol 0) and 25 (vol 1, slot 5); request node 81 (vol 1, node 1).
    let mut t = vec![0u32; 16];
    t[3] = 5;
    t[12] = 5;
    let mut b = vec![0u32; 30];
    b[19] = 5;
    b[25] = 5;
    let mut n = vec![0u32; 100];
    n[81] = 5;
    let words = compact(5, &t, &b, &n, 64);
    let d = decode(&words, &layout, 16, 30, 100).unwrap();
    assert_eq!(d.frame, 5);
    assert!(!d.truncated);
    assert_eq!((d.volumes[0].tiles.clone(), d.volumes[0].bricks.clone(), d.volumes[0].requests.clone()), (vec![3], vec![19], vec![]));
    assert_eq!((d.volumes[1].tiles.clone(), d.volumes[1].bricks.clone(), d.volumes[1].requests.clone()), (vec![2], vec![5], vec![1]));
    // A prefix of the list (a short readback range) is decoded as truncated.
    let d = decode(&words[..COMPACT_HEADER as usize + 2], &layout, 16, 30, 100).unwrap();
    assert!(d.truncated);
    assert_eq!(d.volumes[0].tiles, vec![3]);
}

/// The node-list compaction kernel against its CPU twin on synthetic lists: runs of equal
/// lists (neighbours that traverse the same nodes), shifted lists, requests, empty pixels.
#[test]
fn list_compaction_kernel_equals_cpu_twin() {
    use gigavoxels::cache::LIST_LEN;
    use gigavoxels::render::feedback::compact_lists;
    let (_, device, queue) = gpu::device();
    let mut rng = common::Rng(11);
    let (w, h) = (37u32, 9u32);
    let mut lists = vec![[0u32; LIST_LEN as usize]; (w * h) as usize];
    for p in 0..lists.len() {
        let kind = rng.below(4);
        lists[p] = match kind {
            0 if p > 0 => lists[p - 1],
            1 if p > 0 => {
                let mut l = [0u32; LIST_LEN as usize];
                l[1..].copy_from_slice(&lists[p - 1][..LIST_LEN as usize - 1]);
                l
            }
            _ => std::array::from_fn(|i| if rng.below(3) == 0 { 0 } else { 1 + rng.below(40) as u32 | if i == 0 && rng.below(4) == 0 { 1 << 31 } else { 0 } }),
        };
    }
    for capacity in [1u32 << 14, 50] {
        let cpu = compact_lists(9, &lists, w, capacity);
        let gpu_words = run_lists_gpu(&device, &queue, 9, &lists, w, h, capacity);
        let written = cpu[1] as usize;
        println!("{w}×{h} lists, capacity {capacity}: {written} entries kept of {}", lists.iter().flatten().filter(|e| **e != 0).count());
        assert_eq!(&gpu_words[..7], &cpu[..7], "header");
        assert_eq!(&gpu_words[COMPACT_HEADER as usize..COMPACT_HEADER as usize + written], &cpu[COMPACT_HEADER as usize..], "entries");
    }
}

fn run_lists_gpu(device: &wgpu::Device, queue: &wgpu::Queue, frame: u32, lists: &[[u32; 12]], w: u32, h: u32, capacity: u32) -> Vec<u32> {
    let textures: Vec<wgpu::TextureView> = (0..3)
        .map(|t| {
            let texels: Vec<u32> = lists.iter().flat_map(|l| l[t * 4..t * 4 + 4].to_vec()).collect();
            device
                .create_texture_with_data(
                    queue,
                    &wgpu::TextureDescriptor {
                        label: None,
                        size: wgpu::Extent3d { width: w, height: h, depth_or_array_layers: 1 },
                        mip_level_count: 1,
                        sample_count: 1,
                        dimension: wgpu::TextureDimension::D2,
                        format: wgpu::TextureFormat::Rgba32Uint,
                        usage: wgpu::TextureUsages::TEXTURE_BINDING,
                        view_formats: &[],
                    },
                    wgpu::util::TextureDataOrder::LayerMajor,
                    bytemuck::cast_slice(&texels),
                )
                .create_view(&Default::default())
        })
        .collect();
    let params = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
        label: None,
        contents: bytemuck::cast_slice(&[frame, w, h, capacity]),
        usage: wgpu::BufferUsages::UNIFORM,
    });
    let out = output_buffer(device, capacity);
    let resources = [
        params.as_entire_binding(),
        wgpu::BindingResource::TextureView(&textures[0]),
        wgpu::BindingResource::TextureView(&textures[1]),
        wgpu::BindingResource::TextureView(&textures[2]),
        out.as_entire_binding(),
    ];
    dispatch(device, queue, "compact_lists.wgsl", "compact_lists", &resources, &out)
}
