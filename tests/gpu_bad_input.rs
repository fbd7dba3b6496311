//! T3, testing.md H13 through the Bevy path: NaN, infinite and zero-scale volume transforms,
//! degenerate cameras (NaN/inf position, NaN or zero-length forward, fov 0 or NaN, near ≤ 0,
//! NaN settings) and NaN material values, in a headless app on the system adapter (lavapipe in
//! CI). Each gives exactly one logged error (not one per frame), no panic, no NaN pixel; the
//! other volume draws exactly as without the broken one; a degenerate camera keeps drawing from
//! its last valid state. Errors are counted by a tracing layer that sees every ERROR event of
//! the process (the engine's, Bevy's and wgpu's through Bevy).

mod common;

use std::sync::{Mutex, Once};

use bevy::camera::Projection;
use bevy::log::tracing;
use bevy::log::tracing_subscriber::{self, Layer, layer::SubscriberExt};
use bevy::math::{DVec3, Quat, Vec3};
use bevy::prelude::{Entity, Transform};
use gigavoxels::components::{InvalidCamera, InvalidTransform, Residency, VoxelCamera};
use gigavoxels::headless::{GpuOptions, HeadlessSession};
use gigavoxels::production::hypertexture::{Ball, HypertextureMaterial, SdfShape};
use gigavoxels::production::menger::Menger;
use gigavoxels::production::noise::NoiseCloud;
use gigavoxels::production::shapes::Shape;
use gigavoxels::reference::image::Image;
use gigavoxels::reference::transfer::{TfPoint, TransferFunction};
use gigavoxels::scene::{HypertextureDesc, MaterialRef, ProducerDesc, SceneDesc, VolumeDesc};

static ERRORS: Mutex<Vec<String>> = Mutex::new(Vec::new());

/// Records every ERROR event's message.
struct Capture;

impl<S: tracing::Subscriber> Layer<S> for Capture {
    fn on_event(&self, event: &tracing::Event<'_>, _: tracing_subscriber::layer::Context<'_, S>) {
        if *event.metadata().level() == tracing::Level::ERROR {
            struct Message(String);
            impl tracing::field::Visit for Message {
                fn record_debug(&mut self, field: &tracing::field::Field, value: &dyn std::fmt::Debug) {
                    if field.name() == "message" {
                        self.0 = format!("{value:?}");
                    }
                }
            }
            let mut m = Message(String::new());
            event.record(&mut m);
            ERRORS.lock().unwrap().push(format!("{}: {}", event.metadata().target(), m.0));
        }
    }
}

fn capture_logs() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| tracing::subscriber::set_global_default(tracing_subscriber::registry().with(Capture)).expect("the test's subscriber is the first"));
}

fn take_errors() -> Vec<String> {
    std::mem::take(&mut *ERRORS.lock().unwrap())
}

const SIZE: u32 = 64;
/// Updates a broken input is kept for before the capture (the capture adds a few more): an
/// error logged per frame would show as several.
const BROKEN_FRAMES: u32 = 8;

fn scene(volumes: Vec<VolumeDesc>) -> SceneDesc {
    let mut desc = SceneDesc { volumes, ..SceneDesc::default() };
    desc.settings.width = SIZE;
    desc.settings.height = SIZE;
    desc.camera.position = [0.0, 0.3, 3.0];
    desc
}

/// The volume that stays valid (left) and the one that is broken (right): their cubes do not
/// overlap on screen, so neither hides the other.
fn fine() -> VolumeDesc {
    VolumeDesc { producer: ProducerDesc::Shape(Shape { max_level: 3, ..Shape::default() }), translation: [-0.6, 0.0, 0.0], ..VolumeDesc::default() }
}

fn other(producer: ProducerDesc) -> VolumeDesc {
    VolumeDesc { producer, translation: [0.6, 0.0, 0.0], ..VolumeDesc::default() }
}

fn shape() -> Shape {
    Shape { max_level: 3, colour: [0.3, 0.6, 1.0], ..Shape::default() }
}

fn session(desc: &SceneDesc, residency: &Residency) -> HeadlessSession {
    capture_logs();
    take_errors(); // an earlier test's
    let opts = GpuOptions { residency: residency.clone(), ..GpuOptions::default() };
    HeadlessSession::new(desc, &opts, |_| {}).expect("a GPU adapter (lavapipe in CI)")
}

/// Converges (preload: every volume built or refused; streaming: the rays stopped asking) and
/// captures.
fn settle(session: &mut HeadlessSession, what: &str) -> Image {
    let c = session.converge(400).unwrap_or_else(|e| panic!("{what}: {e}"));
    assert!(c.frames < 400 || c.pool_limited_at.is_some(), "{what}: did not converge");
    picture(session, what)
}

fn picture(session: &mut HeadlessSession, what: &str) -> Image {
    let image = session.capture().unwrap_or_else(|e| panic!("{what}: {e}"));
    assert!(image.pixels.iter().all(|p| p.iter().all(|c| c.is_finite())), "{what}: a pixel is not finite");
    image
}

fn steps(session: &mut HeadlessSession, n: u32, what: &str) {
    for _ in 0..n {
        session.step().unwrap_or_else(|e| panic!("{what}: {e}"));
    }
}

/// Pixels that differ (8-bit captures: any change is at least 1/255).
fn differing(a: &Image, b: &Image) -> usize {
    a.pixels.iter().zip(&b.pixels).filter(|(p, q)| p != q).count()
}

fn assert_one_error(what: &str, errors: &[String], needle: &str) {
    assert_eq!(errors.len(), 1, "{what}: expected one logged error, got {errors:#?}");
    assert!(errors[0].contains(needle), "{what}: the error should name {needle}: {}", errors[0]);
    println!("{what}: {}", errors[0]);
}

fn transform_cases() -> Vec<(&'static str, Transform)> {
    let base = Transform::from_xyz(0.6, 0.0, 0.0);
    vec![
        ("NaN translation", Transform { translation: Vec3::new(f32::NAN, 0.0, 0.0), ..base }),
        ("infinite translation", Transform { translation: Vec3::new(0.6, f32::INFINITY, 0.0), ..base }),
        ("NaN rotation", Transform { rotation: Quat::from_xyzw(f32::NAN, 0.0, 0.0, 1.0), ..base }),
        ("infinite scale", Transform { scale: Vec3::new(1.0, f32::INFINITY, 1.0), ..base }),
        ("zero scale", Transform { scale: Vec3::new(1.0, 0.0, 1.0), ..base }),
        ("all-zero scale", Transform { scale: Vec3::ZERO, ..base }),
    ]
}

fn set_transform(session: &mut HeadlessSession, e: Entity, xf: Transform) {
    *session.app_mut().world_mut().get_mut::<Transform>(e).expect("volume transform") = xf;
}

fn bad_transforms(residency: Residency, cases: &[(&'static str, Transform)]) {
    let label = if matches!(residency, Residency::Preload) { "preload" } else { "streaming" };
    let t0 = std::time::Instant::now();
    let mut s = session(&scene(vec![fine()]), &residency);
    let alone = settle(&mut s, "the fine volume alone");
    s.set_volumes(&[fine(), other(ProducerDesc::Shape(shape()))]);
    let both = settle(&mut s, "both volumes");
    assert!(differing(&alone, &both) > 50, "{label}: the second volume is not on screen");
    assert!(take_errors().is_empty(), "{label}: errors before any bad input");
    let broken = s.volume_entities()[1];
    for (name, xf) in cases {
        let what = format!("{label}, {name}");
        set_transform(&mut s, broken, *xf);
        steps(&mut s, BROKEN_FRAMES, &what);
        let pic = settle(&mut s, &what);
        assert_one_error(&what, &take_errors(), &format!("volume {broken}"));
        assert!(s.app_mut().world().get::<InvalidTransform>(broken).is_some(), "{what}: not marked");
        assert_eq!(differing(&pic, &alone), 0, "{what}: the fine volume must draw as without the broken one");
        // Fixed again: drawn again, nothing more logged as an error.
        set_transform(&mut s, broken, Transform::from_xyz(0.6, 0.0, 0.0));
        let again = settle(&mut s, &format!("{what}, fixed"));
        assert!(take_errors().is_empty(), "{what}: errors after the fix");
        assert_eq!(differing(&again, &both), 0, "{what}: the fixed volume must draw as before");
    }
    // Broken from its first frame: never built, one error.
    let mut nan = other(ProducerDesc::Shape(shape()));
    nan.scale = [0.0; 3];
    s.set_volumes(&[fine(), nan]);
    let pic = settle(&mut s, "zero scale from the start");
    assert_one_error(&format!("{label}, zero scale from the start"), &take_errors(), "volume");
    assert_eq!(differing(&pic, &alone), 0, "{label}: zero scale from the start");
    println!("{label}: {} cases in {:.1} s", cases.len() + 1, t0.elapsed().as_secs_f64());
}

#[test]
fn h13_bad_volume_transforms_hide_only_that_volume_preload() {
    bad_transforms(Residency::Preload, &transform_cases());
}

#[test]
fn h13_bad_volume_transforms_hide_only_that_volume_streaming() {
    let desc = scene(vec![]);
    let cases = transform_cases();
    bad_transforms(Residency::Streaming(desc.streaming), &[cases[0], cases[4]]);
}

type CameraEdit = fn(&mut Transform, &mut Projection, &mut VoxelCamera);

fn perspective(p: &mut Projection) -> &mut bevy::camera::PerspectiveProjection {
    match p {
        Projection::Perspective(p) => p,
        _ => unreachable!("the session's camera is perspective"),
    }
}

fn camera_cases() -> Vec<(&'static str, CameraEdit)> {
    vec![
        ("NaN position", |t, _, v| {
            t.translation.x = f32::NAN;
            v.eye = Some(DVec3::new(f64::NAN, 0.3, 3.0));
        }),
        ("infinite position", |t, _, v| {
            t.translation.z = f32::INFINITY;
            v.eye = Some(DVec3::new(0.0, 0.3, f64::INFINITY));
        }),
        ("NaN eye only", |_, _, v| v.eye = Some(DVec3::NAN)),
        ("NaN forward", |t, _, _| t.rotation = Quat::from_xyzw(f32::NAN, 0.0, 0.0, 1.0)),
        // (A zero quaternion is the identity rotation to Bevy: the view axis itself is scaled to 0.)
        ("zero-length forward", |t, _, _| t.scale.z = 0.0),
        ("zero scale", |t, _, _| t.scale = Vec3::ZERO),
        ("fov 0", |_, p, _| perspective(p).fov = 0.0),
        ("fov NaN", |_, p, _| perspective(p).fov = f32::NAN),
        ("fov infinite", |_, p, _| perspective(p).fov = f32::INFINITY),
        ("near 0", |_, p, _| perspective(p).near = 0.0),
        ("near negative", |_, p, _| perspective(p).near = -0.5),
        ("near NaN", |_, p, _| perspective(p).near = f32::NAN),
        ("lod_bias NaN", |_, _, v| v.lod_bias = f32::NAN),
        ("step infinite", |_, _, v| v.step = f32::INFINITY),
        ("step 0", |_, _, v| v.step = 0.0),
        ("opacity_threshold NaN", |_, _, v| v.opacity_threshold = f32::NAN),
        ("light_dir NaN", |_, _, v| v.light_dir = Vec3::NAN),
        ("light_dir zero", |_, _, v| v.light_dir = Vec3::ZERO),
    ]
}

#[test]
fn h13_a_degenerate_camera_keeps_its_last_valid_state() {
    let t0 = std::time::Instant::now();
    let desc = scene(vec![fine(), other(ProducerDesc::Shape(shape()))]);
    let mut s = session(&desc, &Residency::Preload);
    let before = settle(&mut s, "valid camera");
    assert!(take_errors().is_empty(), "errors before any bad input");
    let cam = s.camera_entity();
    let get = |s: &mut HeadlessSession| {
        let e = s.app_mut().world().entity(cam);
        (*e.get::<Transform>().unwrap(), e.get::<Projection>().unwrap().clone(), *e.get::<VoxelCamera>().unwrap())
    };
    let set = |s: &mut HeadlessSession, (t, p, v): (Transform, Projection, VoxelCamera)| {
        let mut e = s.app_mut().world_mut().entity_mut(cam);
        *e.get_mut::<Transform>().unwrap() = t;
        *e.get_mut::<Projection>().unwrap() = p;
        *e.get_mut::<VoxelCamera>().unwrap() = v;
    };
    let valid = get(&mut s);
    let cases = camera_cases();
    for (name, edit) in &cases {
        let (mut t, mut p, mut v) = valid.clone();
        edit(&mut t, &mut p, &mut v);
        set(&mut s, (t, p, v));
        steps(&mut s, BROKEN_FRAMES, name);
        let pic = picture(&mut s, name);
        assert_one_error(name, &take_errors(), "camera");
        assert!(s.app_mut().world().get::<InvalidCamera>(cam).is_some(), "{name}: not marked");
        assert_eq!(differing(&pic, &before), 0, "{name}: the volumes must be drawn from the last valid camera");
        set(&mut s, valid.clone());
        steps(&mut s, 3, name);
        assert!(s.app_mut().world().get::<InvalidCamera>(cam).is_none(), "{name}: still marked after the fix");
        assert!(take_errors().is_empty(), "{name}: errors after the fix");
    }
    // The last valid state is the newest: a moved camera, then broken, draws the moved view.
    let moved = {
        let (mut t, p, mut v) = valid.clone();
        t.translation.x += 0.2;
        v.eye = Some(t.translation.as_dvec3());
        (t, p, v)
    };
    set(&mut s, moved.clone());
    let moved_pic = picture(&mut s, "moved camera");
    assert!(differing(&moved_pic, &before) > 0, "the moved camera sees another picture");
    let (mut t, p, mut v) = moved;
    t.translation.y = f32::NAN;
    v.eye = Some(DVec3::NAN);
    set(&mut s, (t, p, v));
    steps(&mut s, BROKEN_FRAMES, "moved, then NaN");
    let pic = picture(&mut s, "moved, then NaN");
    assert_one_error("moved, then NaN", &take_errors(), "camera");
    assert_eq!(differing(&pic, &moved_pic), 0, "moved, then NaN: drawn from the moved camera");
    println!("{} camera cases in {:.1} s", cases.len() + 1, t0.elapsed().as_secs_f64());
}

#[test]
fn h13_a_camera_never_valid_draws_no_volumes_and_logs_once() {
    let mut desc = scene(vec![fine(), other(ProducerDesc::Shape(shape()))]);
    desc.camera.position = [f64::NAN, 0.0, 3.0];
    let mut s = session(&desc, &Residency::Preload);
    steps(&mut s, BROKEN_FRAMES, "NaN camera from the start");
    let pic = picture(&mut s, "NaN camera from the start");
    assert_one_error("NaN camera from the start", &take_errors(), "camera");
    let bg = desc.settings.background;
    let lsb = 1.0 / 255.0;
    for p in &pic.pixels {
        // The background through an 8-bit sRGB target (a few linear LSBs near 0.1).
        assert!((0..3).all(|c| (p[c] - bg[c]).abs() <= 3.0 * lsb), "a volume was drawn with no valid camera: {p:?} vs {bg:?}");
    }
}

#[test]
fn h13_nan_materials_are_refused_once_and_the_other_volume_draws() {
    let t0 = std::time::Instant::now();
    // Transfer functions cannot hold a NaN: refused where they are made (code and scene files).
    let nan_point = TfPoint { s: 0.5, rgb: [1.0, f32::NAN, 1.0], sigma: 1.0 };
    assert!(TransferFunction::new(vec![nan_point.clone()]).is_err());
    assert!(TransferFunction::new(vec![TfPoint { sigma: f32::NAN, ..nan_point }]).is_err());
    let text = r#"(volumes: [(producer: file((path: "x.raw", transfer: Some([(s: 0.0, rgb: (1.0, 1.0, 1.0), sigma: NaN)]))))])"#;
    let parsed = gigavoxels::scene::load::parse_scene(text, std::path::Path::new("bad.ron"));
    println!("NaN transfer function in a scene file: {}", parsed.as_ref().err().map(|e| e.to_string()).unwrap_or_default());
    assert!(parsed.as_ref().is_err_and(|e| e.to_string().contains("sigma")), "a NaN transfer function in a scene file must be refused");

    let balls = SdfShape::Balls(vec![Ball { centre: [0.5; 3], radius: 0.3 }]);
    let hyper = |material: HypertextureMaterial| {
        ProducerDesc::Hypertexture(HypertextureDesc { shape: balls.clone(), material: MaterialRef::Inline(material), n: 2, m: 8, max_level: 2 })
    };
    let cases: Vec<(&str, ProducerDesc)> = vec![
        ("shape sigma NaN", ProducerDesc::Shape(Shape { sigma: f32::NAN, ..shape() })),
        ("shape colour infinite", ProducerDesc::Shape(Shape { colour: [1.0, f32::INFINITY, 0.0], ..shape() })),
        (
            "shape radius NaN",
            ProducerDesc::Shape(Shape { geometry: gigavoxels::production::shapes::Geometry::Sphere { centre: [0.5; 3], radius: f64::NAN }, ..shape() }),
        ),
        ("noise sigma NaN", ProducerDesc::Noise(NoiseCloud { sigma: f32::NAN, max_level: 2, ..NoiseCloud::default() })),
        ("noise amplitude NaN", ProducerDesc::Noise(NoiseCloud { amplitude: f32::NAN, max_level: 2, ..NoiseCloud::default() })),
        ("menger sigma infinite", ProducerDesc::Menger(Menger { sigma: f32::INFINITY, max_level: 1, brick_levels: 1, ..Menger::default() })),
        ("menger cube_voxels not a power of 3", ProducerDesc::Menger(Menger { cube_voxels: 2, max_level: 1, brick_levels: 1, ..Menger::default() })),
        ("hypertexture sigma NaN", hyper(HypertextureMaterial { sigma: f32::NAN, ..HypertextureMaterial::default() })),
        ("hypertexture colour NaN", hyper(HypertextureMaterial { core_colour: [f32::NAN; 3], ..HypertextureMaterial::default() })),
    ];
    let mut s = session(&scene(vec![fine()]), &Residency::Preload);
    let alone = settle(&mut s, "the fine volume alone");
    assert!(take_errors().is_empty(), "errors before any bad input");
    for (name, producer) in &cases {
        s.set_volumes(&[fine(), other(producer.clone())]);
        steps(&mut s, BROKEN_FRAMES, name);
        let pic = settle(&mut s, name);
        assert_one_error(name, &take_errors(), &format!("volume {}", s.volume_entities()[1]));
        assert_eq!(differing(&pic, &alone), 0, "{name}: the fine volume must draw as without the broken one");
    }
    println!("{} material cases in {:.1} s", cases.len(), t0.elapsed().as_secs_f64());
}
