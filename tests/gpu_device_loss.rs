//! testing.md F5: a lost device is surfaced as an error within a bounded time and nothing
//! hangs — on the compute harness ([`GpuDevice`], the GPU producers' device) and in a headless
//! Bevy app (Bevy's `RenderDevice`), the loss injected with wgpu's `Device::destroy()`. A
//! watchdog aborts the test process if a step blocks, so a hang fails instead of stalling CI.

use std::sync::mpsc;
use std::time::{Duration, Instant};

use gigavoxels::components::Residency;
use gigavoxels::headless::{GpuOptions, HeadlessSession};
use gigavoxels::production::shapes::Shape;
use gigavoxels::render::device::{GpuDevice, GpuError};
use gigavoxels::scene::{ProducerDesc, SceneDesc, VolumeDesc};

/// Aborts the process when dropped later than `limit` after it was made.
struct Watchdog(Option<mpsc::Sender<()>>);

fn watchdog(what: &'static str, limit: Duration) -> Watchdog {
    let (sent, done) = mpsc::channel();
    std::thread::spawn(move || {
        if let Err(mpsc::RecvTimeoutError::Timeout) = done.recv_timeout(limit) {
            eprintln!("{what}: still blocked after {limit:?}: a lost device hangs the process");
            std::process::abort();
        }
    });
    Watchdog(Some(sent))
}

impl Drop for Watchdog {
    fn drop(&mut self) {
        if let Some(s) = self.0.take() {
            let _ = s.send(());
        }
    }
}

/// What each call on a lost device may take at most (lavapipe answers in milliseconds).
const BOUND: Duration = Duration::from_secs(20);

const KERNEL: &str = "@group(0) @binding(0) var<storage, read_write> data: array<u32>;
@compute @workgroup_size(64) fn main(@builtin(global_invocation_id) id: vec3<u32>) { data[id.x] = data[id.x] + 1u; }";

#[test]
fn f5_a_lost_compute_device_fails_every_later_call_without_hanging() {
    let _dog = watchdog("GpuDevice", Duration::from_secs(120));
    type Call = fn(&GpuDevice, &Kit) -> Result<(), GpuError>;
    let calls: [(&str, Call); 5] = [
        ("dispatch", |g, k| g.dispatch(&k.pipeline, &k.group, [4, 1, 1]).map(|_| ())),
        ("read_buffer", |g, k| g.read_buffer(&k.data).map(|_| ())),
        ("buffer", |g, _| g.buffer(&[0u8; 64], wgpu::BufferUsages::STORAGE).map(|_| ())),
        ("compute_pipeline", |g, _| g.compute_pipeline(KERNEL, "main").map(|_| ())),
        ("storage_texture", |g, _| g.storage_texture("t", [4, 4, 4], wgpu::TextureFormat::Rgba16Float).map(|_| ())),
    ];
    // Each call first after the loss (on a device of its own), then every call after it.
    for (first, call) in calls {
        let gpu = GpuDevice::new("f5").expect("a GPU adapter (lavapipe in CI)");
        let kit = kit(&gpu);
        gpu.device.destroy();
        let t = Instant::now();
        let r = call(&gpu, &kit);
        let took = t.elapsed();
        println!("{first} first after destroy: {r:?} in {took:?}");
        assert!(matches!(r, Err(GpuError::DeviceLost(_))), "{first} on a destroyed device must report the loss: {r:?}");
        assert!(took < BOUND, "{first} took {took:?}");
        for (what, call) in calls {
            let t = Instant::now();
            let r = call(&gpu, &kit);
            assert!(matches!(r, Err(GpuError::DeviceLost(_))), "{what} after {first}: {r:?}");
            assert!(t.elapsed() < BOUND, "{what} after {first} took {:?}", t.elapsed());
        }
    }
}

/// A buffer, a kernel over it and its bind group, checked to work before the loss.
struct Kit {
    data: wgpu::Buffer,
    pipeline: wgpu::ComputePipeline,
    group: wgpu::BindGroup,
}

fn kit(gpu: &GpuDevice) -> Kit {
    let usage = wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC;
    let data = gpu.buffer(bytemuck::cast_slice(&[7u32; 256]), usage).unwrap();
    let pipeline = gpu.compute_pipeline(KERNEL, "main").unwrap();
    let group = gpu.bind(&pipeline, &[(0, data.as_entire_binding())]).unwrap();
    gpu.dispatch(&pipeline, &group, [4, 1, 1]).unwrap();
    assert_eq!(bytemuck::pod_collect_to_vec::<u8, u32>(&gpu.read_buffer(&data).unwrap()), vec![8u32; 256]);
    gpu.check_lost().expect("not lost yet");
    Kit { data, pipeline, group }
}

fn scene(residency_streaming: bool) -> (SceneDesc, GpuOptions) {
    let mut desc = SceneDesc {
        volumes: vec![VolumeDesc { producer: ProducerDesc::Shape(Shape { max_level: 3, ..Shape::default() }), ..VolumeDesc::default() }],
        ..SceneDesc::default()
    };
    desc.settings.width = 64;
    desc.settings.height = 64;
    let residency = if residency_streaming { Residency::Streaming(desc.streaming) } else { Residency::Preload };
    (desc, GpuOptions { residency, ..GpuOptions::default() })
}

/// Destroys Bevy's device from inside an update (main world, `Last`): that frame's
/// extraction and render then run on the destroyed device.
#[derive(bevy::prelude::Resource)]
struct DestroyInUpdate(bool);

fn destroy_in_update(mut arm: bevy::prelude::ResMut<DestroyInUpdate>, device: bevy::prelude::Res<bevy::render::renderer::RenderDevice>) {
    if std::mem::take(&mut arm.0) {
        device.wgpu_device().destroy();
    }
}

fn lose_in_session(streaming: bool, mid_frame: bool) {
    let label = match (streaming, mid_frame) {
        (false, false) => "preload, between steps",
        (true, false) => "streaming, between steps",
        (false, true) => "preload, inside an update",
        (true, true) => "streaming, inside an update",
    };
    let _dog = watchdog(label, Duration::from_secs(300));
    let (desc, opts) = scene(streaming);
    let mut s = HeadlessSession::new(&desc, &opts, |_| {}).expect("a GPU adapter (lavapipe in CI)");
    s.app_mut().insert_resource(DestroyInUpdate(false)).add_systems(bevy::app::Last, destroy_in_update);
    s.converge(200).unwrap();
    s.capture().expect("a frame before the loss");
    s.render_error().expect("no renderer error before the loss");

    if mid_frame {
        s.app_mut().world_mut().resource_mut::<DestroyInUpdate>().0 = true;
    } else {
        s.app_mut().world().resource::<bevy::render::renderer::RenderDevice>().wgpu_device().destroy();
    }
    let t = Instant::now();
    // The loss reaches the session through wgpu's device-lost callback, in a poll.
    let mut first = None;
    for i in 0..8 {
        match s.step() {
            Ok(_) => println!("{label}: step {i} after destroy: Ok"),
            Err(e) => {
                first = Some(e);
                break;
            }
        }
    }
    let took = t.elapsed();
    let first = first.unwrap_or_else(|| panic!("{label}: no step reported the lost device"));
    println!("{label}: {first} after {took:?}");
    assert!(matches!(first, GpuError::DeviceLost(_)), "{label}: {first:?}");
    assert!(took < BOUND, "{label}: the loss took {took:?} to surface");
    // Every later call fails fast with the same error.
    let t = Instant::now();
    assert!(matches!(s.step(), Err(GpuError::DeviceLost(_))), "{label}: step after the loss");
    assert!(matches!(s.capture(), Err(GpuError::DeviceLost(_))), "{label}: capture after the loss");
    assert!(matches!(s.converge(50), Err(GpuError::DeviceLost(_))), "{label}: converge after the loss");
    assert!(t.elapsed() < BOUND, "{label}: calls after the loss took {:?}", t.elapsed());
}

#[test]
fn f5_a_lost_render_device_stops_the_headless_session_with_an_error_preload() {
    lose_in_session(false, false);
    lose_in_session(false, true);
}

#[test]
fn f5_a_lost_render_device_stops_the_headless_session_with_an_error_streaming() {
    lose_in_session(true, false);
    lose_in_session(true, true);
}
