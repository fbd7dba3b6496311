//! Hypertexture materials hot-reload (Bevy's file watcher): an edit of the material file
//! re-produces the volume's bricks and changes the picture to the CPU renderer's picture of
//! the new material; a malformed edit is logged, recorded, and the picture stays.

mod common;

use std::path::Path;
use std::time::{Duration, Instant};

use gigavoxels::components::Residency;
use gigavoxels::headless::{GpuOptions, HeadlessSession};
use gigavoxels::materials::{AwaitingMaterial, MaterialReloads};
use gigavoxels::production::hypertexture::{Ball, HypertextureMaterial, SdfShape};
use gigavoxels::reference::image::Image;
use gigavoxels::reference::render::render_cpu;
use gigavoxels::scene::load::build_scene;
use gigavoxels::scene::{HypertextureDesc, MaterialRef, ProducerDesc, SceneDesc, VolumeDesc};

const SIZE: u32 = 64;
/// GPU-vs-mirror FLIP budgets of the image tests.
const MEAN: f32 = 0.01;
const P95: f32 = 0.05;

fn scene(material: MaterialRef) -> SceneDesc {
    let mut desc = SceneDesc::default();
    desc.camera.position = [0.0, 0.3, 2.0];
    desc.settings.width = SIZE;
    desc.settings.height = SIZE;
    let h = HypertextureDesc {
        shape: SdfShape::Balls(vec![Ball { centre: [0.5, 0.5, 0.5], radius: 0.25 }, Ball { centre: [0.65, 0.6, 0.5], radius: 0.15 }]),
        material,
        n: 2,
        m: 8,
        max_level: 3,
    };
    desc.volumes = vec![VolumeDesc { producer: ProducerDesc::Hypertexture(h), ..VolumeDesc::default() }];
    desc
}

fn cpu(material: &HypertextureMaterial) -> Image {
    let built = build_scene(scene(MaterialRef::Inline(material.clone())), Path::new(".")).unwrap();
    let volumes: Vec<_> = built.volumes.into_iter().map(|v| v.with_gpu_bricks()).collect();
    render_cpu(&volumes, &built.desc.camera, &built.desc.settings).unwrap().0
}

fn write(path: &Path, m: &HypertextureMaterial) {
    std::fs::write(path, ron::ser::to_string_pretty(m, Default::default()).unwrap()).unwrap();
}

/// Steps (with a short sleep, so the watcher's 300 ms debounce passes in real time) until
/// `done`; returns the updates it took.
fn step_until(session: &mut HeadlessSession, what: &str, mut done: impl FnMut(&mut HeadlessSession) -> bool) -> u32 {
    let start = Instant::now();
    let mut n = 0;
    while !done(session) {
        assert!(start.elapsed() < Duration::from_secs(20), "{what}: not within 20 s ({n} updates)");
        session.step().unwrap();
        std::thread::sleep(Duration::from_millis(10));
        n += 1;
    }
    n
}

fn reloads(session: &mut HeadlessSession) -> (u64, u64, Vec<String>) {
    let r = session.app_mut().world().resource::<MaterialReloads>();
    (r.applied, r.updates, r.errors.clone())
}

#[test]
fn a_material_edit_reproduces_the_bricks_and_a_broken_edit_keeps_the_old_material() {
    let dir = std::env::temp_dir().join(format!("gigavoxels-hot-reload-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("hot.hypertexture.ron");
    let a = HypertextureMaterial { octaves: 4, base_frequency: 4, shell: 0.08, sigma: 30.0, ..HypertextureMaterial::default() };
    let b = HypertextureMaterial { surface_colour: [0.2, 0.4, 0.9], core_colour: [0.1, 0.9, 0.3], sigma: 60.0, shell: 0.12, ..a.clone() };
    write(&file, &a);

    let desc = scene(MaterialRef::File("hot.hypertexture.ron".into()));
    let opts = GpuOptions { residency: Residency::Streaming(desc.streaming), asset_root: Some(dir.clone()), watch_assets: true, ..GpuOptions::default() };
    let mut session = HeadlessSession::new(&desc, &opts, |_| {}).unwrap();
    step_until(&mut session, "first material load", |s| {
        let w = s.app_mut().world_mut();
        w.query_filtered::<(), bevy::prelude::With<AwaitingMaterial>>().iter(w).count() == 0 && s.updates > 0
    });
    assert!(session.converge(400).unwrap().converged_at.is_some(), "material A did not converge");
    let pic_a = session.capture().unwrap();
    let (mean, p95) = common::flip(&cpu(&a), &pic_a);
    println!("material A: FLIP against the CPU renderer {mean:.4} / {p95:.4}");
    assert!(mean <= MEAN && p95 <= P95, "material A: FLIP {mean} / {p95}");
    let produced_a = session.pool_use()[0].bricks_produced;

    // Edit: the watcher reloads the asset, the volume's producer changes, bricks re-stream.
    let t0 = Instant::now();
    write(&file, &b);
    step_until(&mut session, "the edit to be applied", |s| reloads(s).0 == 1);
    let applied_ms = t0.elapsed().as_secs_f64() * 1e3;
    let applied_at = session.updates;
    let conv = session.converge(400).unwrap();
    assert!(conv.converged_at.is_some(), "material B did not converge");
    let pic_b = session.capture().unwrap();
    let (mean, p95) = common::flip(&cpu(&b), &pic_b);
    let (change, _) = common::flip(&pic_a, &pic_b);
    let produced_b = session.pool_use()[0].bricks_produced;
    println!(
        "edit applied {applied_ms:.0} ms after the write (watcher debounce 300 ms); converged {} updates later; \
         {produced_b} bricks re-produced (A: {produced_a}); FLIP B vs CPU {mean:.4} / {p95:.4}; A→B change {change:.3}",
        conv.frames
    );
    assert!(mean <= MEAN && p95 <= P95, "material B: FLIP {mean} / {p95}");
    assert!(change > 0.05, "the picture barely changed ({change})");
    assert!(produced_b > 0, "no brick was re-produced");
    assert!(session.updates > applied_at);

    // A malformed edit: logged and recorded with the file's name; the picture stays.
    std::fs::write(&file, "(octaves: 8, shell: ").unwrap();
    step_until(&mut session, "the broken edit to be reported", |s| !reloads(s).2.is_empty());
    let (applied, _, errors) = reloads(&mut session);
    println!("broken edit: {}", errors[0]);
    assert!(errors[0].contains("hot.hypertexture.ron") && errors[0].contains("keeping the previous material"), "{}", errors[0]);
    assert_eq!(applied, 1, "a broken file must not be applied");
    for _ in 0..10 {
        session.step().unwrap();
    }
    let pic_c = session.capture().unwrap();
    assert_eq!(pic_b.pixels, pic_c.pixels, "the picture changed after a broken edit");

    // Invalid values are errors too (validation names the field).
    write(&file, &HypertextureMaterial { shell: -1.0, ..b.clone() });
    step_until(&mut session, "the invalid edit to be reported", |s| reloads(s).2.iter().any(|e| e.contains("shell")));
    let (applied, _, errors) = reloads(&mut session);
    println!("invalid edit: {}", errors.last().unwrap());
    assert_eq!(applied, 1, "an invalid material must not be applied");
    let _ = std::fs::remove_dir_all(&dir);
}

/// A material file broken from the start: the volume is not drawn and the error names the
/// file; fixing the file brings the volume in.
#[test]
fn a_volume_whose_material_starts_broken_appears_once_the_file_is_fixed() {
    let dir = std::env::temp_dir().join(format!("gigavoxels-broken-material-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("late.hypertexture.ron");
    std::fs::write(&file, "(octaves: ").unwrap();
    let desc = scene(MaterialRef::File("late.hypertexture.ron".into()));
    let opts = GpuOptions { residency: Residency::Streaming(desc.streaming), asset_root: Some(dir.clone()), watch_assets: true, ..GpuOptions::default() };
    let mut session = HeadlessSession::new(&desc, &opts, |_| {}).unwrap();
    step_until(&mut session, "the broken first load to be reported", |s| !reloads(s).2.is_empty());
    let (_, _, errors) = reloads(&mut session);
    assert!(errors[0].contains("late.hypertexture.ron"), "{}", errors[0]);
    let count = |s: &mut HeadlessSession| {
        let w = s.app_mut().world_mut();
        let errors = w.query_filtered::<(), bevy::prelude::With<gigavoxels::components::VolumeError>>().iter(w).count();
        let streams = w.query_filtered::<(), bevy::prelude::With<gigavoxels::streaming::VolumeStream>>().iter(w).count();
        (errors, streams)
    };
    assert_eq!(count(&mut session), (1, 0), "a volume without its material is an error, not streamed");
    write(&file, &HypertextureMaterial::default());
    step_until(&mut session, "the fixed file to bring the volume in", |s| count(s) == (0, 1));
    assert!(session.converge(400).unwrap().converged_at.is_some());
    let _ = std::fs::remove_dir_all(&dir);
}
