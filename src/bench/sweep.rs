//! The knobs the bench sweeps, one at a time around a scene's own settings (testing.md:
//! "Sweep one knob at a time"), each only where the scene has it:
//!
//! | knob | values | where |
//! |---|---|---|
//! | `lod_bias` (cone scale) | 0.5, 2, 4 (scene: 1) | every scene |
//! | `step` (footprints) | 0.25, 1, 2 (scene: 0.5); 0.5, 1, 2 (`menger`: 0.25) | every scene |
//! | `opacity_threshold` τ | 0.9, 0.95, 1 (scene: 0.99) | every scene |
//! | `mip_filtering` | off | every scene |
//! | `preintegration` | off | scenes with a scalar (transfer-function) volume |
//! | `feedback` | node lists (scene: usage stamps) | every scene |
//! | `M` | half and double (≤ 64), the deepest level moved so the finest resolution stays; the streaming brick pool keeps its bytes | producers with a brick size: shapes, noise, scans; Menger 27 → 9 |
//! | `N` | 4 for N = 2 at an even depth (same finest resolution); 3 for scans | shapes, noise, scans |

use crate::cache::FeedbackMode;
use crate::scene::{ProducerDesc, SceneDesc};

/// One point of a sweep: the scene as changed, and the camera's feedback mode.
#[derive(Clone, Debug)]
pub struct SweepPoint {
    pub knob: &'static str,
    pub value: String,
    pub desc: SceneDesc,
    pub feedback: FeedbackMode,
    /// The volumes differ from the scene's (the streaming restarts from empty pools).
    pub new_volumes: bool,
}

fn setting(desc: &SceneDesc, knob: &'static str, value: String, f: impl FnOnce(&mut SceneDesc)) -> SweepPoint {
    let mut d = desc.clone();
    f(&mut d);
    SweepPoint { knob, value, desc: d, feedback: FeedbackMode::UsageStamps, new_volumes: false }
}

/// Brick size halved or doubled, the deepest level moved one the other way (N = 2).
fn remap(m: u32, level: u32, double: bool) -> Option<(u32, u32)> {
    if double { (level >= 1 && m * 2 <= 64).then(|| (m * 2, level - 1)) } else { (m >= 8 && m % 2 == 0).then(|| (m / 2, level + 1)) }
}

/// `p` with its brick size halved or doubled, keeping the finest resolution.
fn rescale_m(p: &ProducerDesc, double: bool) -> Option<ProducerDesc> {
    use crate::production::{menger::Menger, noise::NoiseCloud, shapes::Shape};
    match p {
        ProducerDesc::Shape(s) if s.n == 2 => remap(s.m, s.max_level, double).map(|(m, l)| ProducerDesc::Shape(Shape { m, max_level: l, ..s.clone() })),
        ProducerDesc::Noise(s) if s.n == 2 => remap(s.m, s.max_level, double).map(|(m, l)| ProducerDesc::Noise(NoiseCloud { m, max_level: l, ..s.clone() })),
        ProducerDesc::Hypertexture(h) if h.n == 2 => {
            remap(h.m, h.max_level, double).map(|(m, l)| ProducerDesc::Hypertexture(crate::scene::HypertextureDesc { m, max_level: l, ..h.clone() }))
        }
        // A scan's depth follows from its size and M.
        ProducerDesc::File(f) => Some(ProducerDesc::File(crate::scene::FileVolumeDesc { m: if double { f.m * 2 } else { (f.m / 2).max(4) }, ..f.clone() })),
        // 81^3 bricks would make the fixed streaming pool gigabytes: Menger only halves (27 → 9).
        ProducerDesc::Menger(g) if !double => {
            let bl = g.brick_levels.checked_sub(1).filter(|&b| b >= 1)?;
            Some(ProducerDesc::Menger(Menger { brick_levels: bl, max_level: g.max_level + 1, ..g.clone() }))
        }
        _ => None,
    }
}

/// `p` with N = 4 (from 2, at an even depth: the same finest resolution) or a scan with N = 3.
fn rearity(p: &ProducerDesc) -> Option<ProducerDesc> {
    use crate::production::{noise::NoiseCloud, shapes::Shape};
    match p {
        ProducerDesc::Shape(s) if s.n == 2 && s.max_level % 2 == 0 => Some(ProducerDesc::Shape(Shape { n: 4, max_level: s.max_level / 2, ..s.clone() })),
        ProducerDesc::Noise(s) if s.n == 2 && s.max_level % 2 == 0 => Some(ProducerDesc::Noise(NoiseCloud { n: 4, max_level: s.max_level / 2, ..s.clone() })),
        ProducerDesc::File(f) if f.n == 2 && f.tiling == 1 => Some(ProducerDesc::File(crate::scene::FileVolumeDesc { n: 3, ..f.clone() })),
        ProducerDesc::Hypertexture(h) if h.n == 2 && h.max_level % 2 == 0 => {
            Some(ProducerDesc::Hypertexture(crate::scene::HypertextureDesc { n: 4, max_level: h.max_level / 2, ..h.clone() }))
        }
        _ => None,
    }
}

/// A volume list's brick sizes or arities, e.g. `16` or `9,8`.
fn label(desc: &SceneDesc, what: &str) -> String {
    let values: Vec<String> = desc
        .volumes
        .iter()
        .map(|v| match (&v.producer, what) {
            (ProducerDesc::Shape(s), "M") => s.m.to_string(),
            (ProducerDesc::Noise(s), "M") => s.m.to_string(),
            (ProducerDesc::File(f), "M") => f.m.to_string(),
            (ProducerDesc::Menger(g), "M") => 3u32.pow(g.brick_levels).to_string(),
            (ProducerDesc::Shape(s), _) => s.n.to_string(),
            (ProducerDesc::Noise(s), _) => s.n.to_string(),
            (ProducerDesc::File(f), _) => f.n.to_string(),
            (ProducerDesc::Menger(_), _) => "3".into(),
            (ProducerDesc::Hypertexture(h), "M") => h.m.to_string(),
            (ProducerDesc::Hypertexture(h), _) => h.n.to_string(),
            (ProducerDesc::Dense(_) | ProducerDesc::Store(_), _) => "-".into(),
        })
        .collect();
    values.join(",")
}

/// Volumes changed by `f`, if it changes at least one.
fn volumes_point(desc: &SceneDesc, knob: &'static str, f: impl Fn(&ProducerDesc) -> Option<ProducerDesc>) -> Option<SweepPoint> {
    let mut d = desc.clone();
    let mut changed = false;
    for v in &mut d.volumes {
        if let Some(p) = f(&v.producer) {
            v.producer = p;
            changed = true;
        }
    }
    // The fixed brick pool keeps its bytes: larger bricks, fewer slots.
    let side = |v: &crate::scene::VolumeDesc| {
        crate::scene::load::make_producer(&v.producer, std::path::Path::new(".")).map_or(1.0, |(p, _)| (p.info().brick_side() as f64).powi(3))
    };
    let (before, after) = (desc.volumes.iter().map(side).fold(0.0, f64::max), d.volumes.iter().map(side).fold(0.0, f64::max));
    let slots = (desc.streaming.pool.brick_slots as f64 * before / after).round() as u32;
    d.streaming.pool.brick_slots = slots.clamp(64, desc.streaming.pool.brick_slots.max(64));
    changed.then(|| SweepPoint { knob, value: label(&d, knob), desc: d, feedback: FeedbackMode::UsageStamps, new_volumes: true })
}

/// The baseline (the scene as it is) followed by every sweep point of `desc`.
pub fn sweep(desc: &SceneDesc) -> Vec<SweepPoint> {
    let mut points = vec![setting(desc, "baseline", "scene".into(), |_| {})];
    for v in [0.5f32, 2.0, 4.0] {
        points.push(setting(desc, "lod_bias", format!("{v}"), |d| d.settings.lod_bias = v));
    }
    // Three of these, the scene's own step left out (most scenes step ½, `menger` ¼).
    for v in [0.25f32, 0.5, 1.0, 2.0].into_iter().filter(|&v| v != desc.settings.step).take(3) {
        points.push(setting(desc, "step", format!("{v}"), |d| d.settings.step = v));
    }
    for v in [0.9f32, 0.95, 1.0] {
        points.push(setting(desc, "opacity_threshold", format!("{v}"), |d| d.settings.opacity_threshold = v));
    }
    points.push(setting(desc, "mip_filtering", "off".into(), |d| d.settings.mip_filtering = false));
    if desc.volumes.iter().any(|v| matches!(v.producer, ProducerDesc::File(_))) {
        points.push(setting(desc, "preintegration", "off".into(), |d| d.settings.preintegration = false));
    }
    let mut lists = setting(desc, "feedback", "node_lists".into(), |_| {});
    lists.feedback = FeedbackMode::NodeLists;
    points.push(lists);
    points.extend(volumes_point(desc, "M", |p| rescale_m(p, false)));
    points.extend(volumes_point(desc, "M", |p| rescale_m(p, true)));
    points.extend(volumes_point(desc, "N", rearity));
    points
}
