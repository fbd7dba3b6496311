//! `raycast_volume`: the f32 CPU twin of the GPU traversal of one volume (paper §5.1–5.2).
//!
//! Per ray, in the volume's local cube `[0,1]^3`, in camera-relative coordinates
//! ([`super::origin`]): a node never sees a position, only where the ray origin is in its
//! own units, `Δ + offset`, and the point `(Δ + offset) + d·t·N^L`.
//!
//! 1. **kd-restart descent** (§5.1, [HSHH07]): from the root, child = `int(x·N)` of the
//!    point at `t` in the node's units, until the node is constant, terminal (or at the tree's
//!    deepest level, whatever a corrupt pointer says), not refined on the GPU, or fine
//!    enough: its voxel `N^-L/M` is no larger than the cone footprint
//!    `lod_bias·slope·max(t, t_near)`.
//!    The bricks of the last three nodes met on the way are kept in a 3-entry queue (§5.2).
//! 2. **Integrate the node's segment** up to its exit face: constant nodes in closed form
//!    (`α = 1 − e^{−σ·ℓ}`), bricks by ray marching with steps of `step · max(footprint,
//!    voxel)`, the last one clipped to the face, each sample quadrilinear: trilinear in the
//!    two mip levels around `λ = log_N(1 / (M·footprint))`, blended by `λ − ⌊λ⌋`; its
//!    shading normal is the same blend of the two levels' gradients ([`super::shading`]).
//! 3. **Restart** through the exit face in integer coordinates (testing.md H3/H4): the next
//!    descent follows the digits of the same-level neighbour cell (all tied axes stepped at
//!    once), so it can never land back in the node just left; floats choose only the digits
//!    below that level. The iteration cap ends rays on corrupt pools (F8) and is counted.
//!
//! Numerics: direction components are clamped to `|d| ≥ 2^-23` keeping their side, decided
//! by `d < 0` (H1); a point on a plane belongs to the child the ray moves into (H3).
//! Camera-relative coordinates remove the f32 precision cliff of unit-cube positions
//! (~level 20 for N = 2, the paper's 2^19 zoom): `tests/numerics.rs` and `tests/deep_zoom.rs`
//! check cells and pictures down to 2^-40.

use bevy::math::{DVec3, Vec3};

use super::origin::{DELTA_LIMIT, DESCENT_DELTA, ORIGIN_LEVELS, OriginLevel, child_delta, origin_table};
use super::shading::{ShadeParams, finest_inv, shade, surface_rel, surface_terms, voxel_depth};
use super::transfer::PreIntegratedTable;
use crate::structure::addressing::{child_index, digit};
use crate::structure::node::{BLUR_ALL, BLUR_RIM};
use crate::structure::voxel::decode_constant;
use crate::structure::{NodeKey, VolumeTree, Voxel, VoxelKind};

/// Smallest magnitude of a direction component (H1).
pub const MIN_DIR: f32 = 1.0 / 8_388_608.0; // 2^-23
/// A child coordinate within this many ulps of the terms that place it (the origin's offset
/// at the child level and the distance travelled) of an integer is on the plane (H3).
pub const ON_PLANE_ULPS: f32 = 4.0;
/// Most levels one descent walks (more than any tree the f32 floor allows); every loop of
/// the kernel is bounded, as GPU drivers may assume forward progress.
pub const MAX_DESCENT: u32 = 64;
/// Most ray-march steps in one brick node.
pub const MAX_BRICK_STEPS: u32 = 1 << 16;
/// The part of a quadrilinear sample's mip fraction `w` over which its shading gradient is
/// blended (issue 15): the normal goes from the coarser brick's gradient at `w = 0` to the
/// finer one's at `w = GRADIENT_BLEND`, and is the finer one's alone above, so half the lit
/// samples skip the coarser brick's six fetches. The normal is still continuous where the
/// LOD crosses a level. Measured on the CPU twin at 64² (`tests/popping.rs`, p99 of the
/// largest change between neighbouring biases, bound 0.05), at 1 (the whole fraction) →
/// 0.5 → 0.35: sphere 0.041 → 0.024 → 0.030, slab 0.021 → 0.017 → 0.016, cloud 0.022 →
/// 0.027 → 0.036, brain 0.027 → 0.039 → 0.047, menger 0.034 → 0.042 → 0.056; at 0 (the
/// finer gradient alone) brain 0.100 and menger 0.357.
pub const GRADIENT_BLEND: f32 = 0.5;
/// Entries of the mip queue (paper §5.2: "three levels are a must").
pub const MIP_QUEUE: usize = 3;

/// A ray in a volume's local cube.
#[derive(Clone, Copy, Debug)]
pub struct LocalRay {
    /// Origin (local), in f64: the traversal sees it through its origin table.
    pub origin: DVec3,
    /// Unit direction in local space.
    pub dir: Vec3,
    /// Parameter interval to integrate (local lengths).
    pub t_start: f32,
    pub t_end: f32,
    /// Near-plane distance along the ray (local length), the cone's floor.
    pub t_near: f32,
    /// Cone spread per unit length (already scaled by the LOD bias).
    pub slope: f32,
}

/// Accumulated radiance and transmittance of a ray.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Accum {
    /// Premultiplied colour.
    pub colour: Vec3,
    pub transmittance: f32,
}

impl Default for Accum {
    fn default() -> Self {
        Accum { colour: Vec3::ZERO, transmittance: 1.0 }
    }
}

/// Per-ray counters.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct RayStats {
    /// Nodes whose segment was integrated (one per kd-restart).
    pub nodes: u64,
    /// Descent steps (node fetches).
    pub fetches: u64,
    pub samples: u64,
    pub cap_hits: u64,
}

/// One integrated node: its pool index, key and parameter interval, and the feedback a
/// ray gives about it (paper §5.3, §6.1): the brick slots of the mip queue it samples and
/// whether it wanted finer data that is not resident (a subdivision request).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Visit {
    pub index: u32,
    pub key: NodeKey,
    pub t0: f32,
    pub t1: f32,
    /// The node is not fine enough for the cone, has no child tile on the GPU, and is
    /// neither constant nor terminal: the ray uses it (coarser) and asks for its children.
    pub request: bool,
    /// Brick slots of the mip queue, finest first ([`NO_SLOT`] where empty).
    pub queue: [u32; MIP_QUEUE],
}

/// An empty mip-queue entry in [`Visit::queue`].
pub const NO_SLOT: u32 = u32::MAX;

/// What a volume's voxels mean and how to light them.
pub struct VolumeMaterial<'a> {
    pub kind: VoxelKind,
    pub transfer: Option<&'a PreIntegratedTable>,
    pub shade: ShadeParams,
    /// Scalar kind: pre-integrated segments (true) or one classified point sample per step.
    pub preintegrated: bool,
}

/// A brick of the mip queue: the ray origin in its node's units (`Δ + offset`) and the
/// node's scale `N^L`, so the brick coordinate of the point at `t` is `rel + d·t·scale`.
#[derive(Clone, Copy)]
struct QueueEntry {
    slot: u32,
    level: u32,
    rel: Vec3,
    scale: f32,
}

/// Ray-box interval of the unit cube, with the clamped inverse direction (H1).
pub fn unit_box_interval(origin: DVec3, dir: Vec3) -> (f32, f32) {
    box_interval(&super::origin::origin_levels(origin, 2, 1)[0], dir)
}

/// Ray-box interval of the unit cube from the root level of an origin table: face `b` is
/// `(b − cell_0) − offset_0` away along each axis, exact near the faces.
pub fn box_interval(root: &OriginLevel, dir: Vec3) -> (f32, f32) {
    let inv = safe_inverse(dir);
    let face = |b: i32| Vec3::from_array(std::array::from_fn(|a| (b - root.step[a]) as f32 - root.offset[a]));
    let t0 = face(0) * inv;
    let t1 = face(1) * inv;
    let lo = t0.min(t1);
    let hi = t0.max(t1);
    (lo.max_element(), hi.min_element())
}

/// `1/d` with each component's magnitude clamped to ≥ `MIN_DIR`, side by `d < 0`.
pub fn safe_inverse(d: Vec3) -> Vec3 {
    let c = |x: f32| if x < 0.0 { 1.0 / x.min(-MIN_DIR) } else { 1.0 / x.max(MIN_DIR) };
    Vec3::new(c(d.x), c(d.y), c(d.z))
}

/// Integrates one volume along `ray` into `acc`, stopping at `1 − transmittance ≥ threshold`;
/// returns the parameter where it stopped.
/// `visit` sees every integrated node before it is integrated (the contract tests compare
/// these with the GPU's, streaming collects its feedback); returning `false` stops the ray
/// there, before that node (the exact mode of paper §5.3 stops rays on missing data and
/// resumes them at the returned parameter once it is loaded).
pub fn raycast_volume(
    tree: &VolumeTree,
    mat: &VolumeMaterial,
    ray: &LocalRay,
    settings_step: f32,
    mip_filtering: bool,
    opacity_threshold: f32,
    max_iterations: u32,
    acc: &mut Accum,
    stats: &mut RayStats,
    mut visit: impl FnMut(Visit) -> bool,
) -> f32 {
    let n = tree.info.n;
    let m = tree.info.m as f32;
    let nf = n as f32;
    let inv = safe_inverse(ray.dir);
    let neg = [ray.dir.x < 0.0, ray.dir.y < 0.0, ray.dir.z < 0.0];
    // The origin at every level the descent can reach (the root and MAX_DESCENT below it).
    let origin = origin_table(ray.origin, n);
    let mut t = ray.t_start;
    // Same-level neighbour the next descent must enter (level, coord), from the last exit.
    let mut target: Option<NodeKey> = None;
    let mut iterations = 0;
    while t < ray.t_end && 1.0 - acc.transmittance < opacity_threshold {
        if iterations == max_iterations {
            stats.cap_hits += 1;
            return t;
        }
        iterations += 1;
        let footprint = ray.slope * t.max(ray.t_near);

        // 1. kd-restart descent from the root, the origin in each node's units: Δ + offset.
        let mut key = NodeKey::ROOT;
        let mut index = 0u32;
        let mut node = tree.nodes.get(0);
        let mut size = 1.0f32;
        let mut scale = 1.0f32; // N^level
        let mut delta: [i32; 3] = origin[0].step;
        let mut rel = rel_origin(delta, &origin[0]);
        let mut queue: [Option<QueueEntry>; MIP_QUEUE] = [None; MIP_QUEUE];
        let mut request = false;
        stats.fetches += 1;
        for _ in 0..MAX_DESCENT {
            if let Some(slot) = node.brick_slot() {
                queue.rotate_right(1);
                queue[0] = Some(QueueEntry { slot, level: key.level, rel, scale });
            }
            let far = delta.iter().any(|d| d.abs() > DESCENT_DELTA);
            // A node at the deepest level is a leaf whatever its pointer says (a corrupt pool,
            // F8): keys and digits stay within the u64 coordinates of the tree's levels.
            let deepest = key.level >= tree.info.max_level;
            if node.is_constant() || node.is_terminal() || size / m <= footprint || far || key.level as usize + 1 >= ORIGIN_LEVELS || deepest {
                break;
            }
            if node.child_tile() == 0 {
                request = true; // finer data wanted but not resident
                break;
            }
            let ts = t * scale;
            let below = &origin[key.level as usize + 1];
            let o: [u32; 3] = std::array::from_fn(|a| match target {
                Some(tk) if key.level < tk.level => digit(n, tk.coord[a], tk.level, key.level + 1),
                _ => {
                    // The point in child units, x = (N·Δ + step') + (offset' + d·t·N^(L+1)),
                    // from the child level's origin entry: the integer part is exact and the
                    // fraction `y` is as precise as the table. (The node's own Δ + offset,
                    // times N, would round the origin to ulps of this level: near a coarse
                    // plane that is a large part of a deep cell.)
                    let whole = delta[a] * n as i32 + below.step[a];
                    let travel = ray.dir[a] * (ts * nf);
                    let y = below.offset[a] + travel;
                    // On a child plane within 4 ulps of y's terms (exactly, on an axis the
                    // ray does not move along): the point belongs to the child the ray moves into.
                    let r = y.round();
                    let on_plane = (y - r).abs() <= ON_PLANE_ULPS * f32::EPSILON * (below.offset[a].abs() + travel.abs());
                    let c = if on_plane { if neg[a] { r - 1.0 } else { r } } else { y.floor() };
                    (whole as f32 + c).clamp(0.0, nf - 1.0) as u32
                }
            });
            key = key.child(n, o);
            index = node.child_tile() * n * n * n + child_index(n, o);
            node = tree.nodes.get(index);
            size /= nf;
            scale *= nf;
            let level = &origin[key.level as usize];
            delta = std::array::from_fn(|a| child_delta(delta[a], n, level.step[a], o[a]));
            rel = rel_origin(delta, level);
            stats.fetches += 1;
        }

        // Exit face of the node, `(b − Δ) − offset` node units from the origin; every axis
        // tied with the nearest steps at once.
        let offset = origin[key.level as usize].offset;
        let t_axis = Vec3::from_array(std::array::from_fn(|a| {
            let b = if neg[a] { 0 } else { 1 };
            ((b - delta[a]) as f32 - offset[a]) / scale * inv[a]
        }));
        let t_exit = t_axis.min_element();
        let tie = 4.0 * ulp(t_exit.abs().max(size));
        let mut next = key;
        let mut leaves = false;
        let cells = crate::structure::addressing::cells_per_axis(n, key.level);
        for a in 0..3 {
            if t_axis[a] - t_exit <= tie {
                if neg[a] {
                    if key.coord[a] == 0 {
                        leaves = true;
                    } else {
                        next.coord[a] -= 1;
                    }
                } else if key.coord[a] + 1 >= cells {
                    leaves = true;
                } else {
                    next.coord[a] += 1;
                }
            }
        }
        let t1 = t_exit.min(ray.t_end).max(t);
        stats.nodes += 1;
        let slots = queue.map(|e| e.map_or(NO_SLOT, |e| e.slot));
        if !visit(Visit { index, key, t0: t, t1, request, queue: slots }) {
            return t;
        }

        // 2. Integrate [t, t1] in this node.
        if node.is_constant() {
            let rgba = node.constant_rgba8();
            if fades_into_parent(mat, rgba, &queue, key.level, mip_filtering, tree.info.n, tree.info.m, ray.slope * t1.max(ray.t_near)) {
                // Steps of the parent's voxel: the density marched is the parent's, only
                // where its blur reaches ([`blur_spans`]).
                let parent_voxel = size * tree.info.n as f32 / m;
                let h = 0.5 * tree.info.n as f32 / m;
                let planes = |face: [i32; 3], inward: f32| {
                    Vec3::from_array(std::array::from_fn(|a| {
                        let e = if neg[a] { -inward } else { inward };
                        ((face[a] - delta[a]) as f32 + e - offset[a]) / scale * inv[a]
                    }))
                };
                let t_in = planes(neg.map(i32::from), h).max_element();
                let t_out = planes(neg.map(|n| i32::from(!n)), -h).min_element();
                for [a, b] in blur_spans(rgba, t, t1, t_in, t_out) {
                    if a < b {
                        let stop =
                            march_brick(tree, mat, ray, &queue, key.level, parent_voxel, a, b, settings_step, mip_filtering, opacity_threshold, acc, stats);
                        if stop < b {
                            return stop;
                        }
                    }
                }
            } else {
                let v = decode_constant(rgba, mat.kind, tree.info.sigma_scale);
                let v = if tree.info.scale_free { v.map(|c| c * scale) } else { v };
                integrate_constant(mat, v, t1 - t, surface_rel(finest_inv(&tree.info), scale), tree.info.sigma_scale, acc);
            }
        } else if queue[0].is_some() {
            let stop = march_brick(tree, mat, ray, &queue, 0, size / m, t, t1, settings_step, mip_filtering, opacity_threshold, acc, stats);
            if stop < t1 {
                return stop; // early termination inside the brick
            }
        }
        if leaves {
            return t1;
        }
        target = Some(next);
        t = t1;
    }
    t
}

/// The origin in a node's units relative to its corner: `Δ + offset` (f32; `Δ` is exact).
fn rel_origin(delta: [i32; 3], level: &OriginLevel) -> Vec3 {
    debug_assert!(delta.iter().all(|d| d.abs() <= DELTA_LIMIT));
    Vec3::from_array(std::array::from_fn(|a| delta[a] as f32 + level.offset[a]))
}

fn ulp(x: f32) -> f32 {
    f32::from_bits(x.to_bits() + 1) - x
}

/// A constant node in closed form. Its gradient is zero, so [`shade`] gives its albedo
/// unshaded (surface weight 0), as it does for a brick's homogeneous interior, but for the
/// unresolved faces of a binary volume's coarse level (`rel < 1`): one colour over the
/// whole segment, as the fill and the ray's faces are.
fn integrate_constant(mat: &VolumeMaterial, v: Voxel, len: f32, rel: f32, sigma_scale: f32, acc: &mut Accum) {
    if len <= 0.0 {
        return;
    }
    let (c, alpha) = match mat.kind {
        VoxelKind::Material => {
            let sigma = v[3];
            if sigma <= 0.0 {
                return;
            }
            let alpha = 1.0 - (-sigma * len).exp();
            let albedo = shade(&mat.shade, Vec3::new(v[0], v[1], v[2]) / sigma, 1.0, 0.0, rel, 0.0, sigma / sigma_scale, || Vec3::ZERO);
            (albedo * alpha, alpha)
        }
        VoxelKind::Scalar => match mat.transfer {
            Some(tf) => {
                let (c, a) = tf.segment(v[0], v[0], len);
                (Vec3::from(c), a)
            }
            None => return,
        },
    };
    acc.colour += acc.transmittance * c;
    acc.transmittance *= 1.0 - alpha;
}

/// The continuous mip level of a footprint: `λ = log_N(1 / (M·f))`.
pub fn mip_level(n: u32, m: u32, footprint: f32) -> f32 {
    -(m as f32 * footprint).ln() / (n as f32).ln()
}

/// The brick coordinate of the point at `t` of `dir` in entry `e`, shifted by `du` (brick units).
fn sample_entry(tree: &VolumeTree, e: &QueueEntry, dir: Vec3, t: f32, du: Vec3) -> Voxel {
    let u = e.rel + dir * (t * e.scale) + du;
    tree.bricks.sample(e.slot, u.to_array())
}

/// The queue entries a quadrilinear sample blended: `coarse` weighs `1 − w`, `entry` (the
/// finer) weighs `w`; `w = 1` for a sample of one entry.
#[derive(Clone, Copy)]
struct MipPick {
    entry: QueueEntry,
    coarse: QueueEntry,
    w: f32,
}

impl MipPick {
    fn one(e: QueueEntry) -> Self {
        MipPick { entry: e, coarse: e, w: 1.0 }
    }
}

/// An empty node of a material volume that its parent's brick blurs into
/// ([`crate::structure::blur`]: its constant is [`BLUR_RIM`] or [`BLUR_ALL`]) is marched, not
/// skipped, where a quadrilinear sample still weighs that brick: the descent stops at the
/// first level whose voxel is under the footprint, `ceil(λ)`, while the blend takes
/// `floor(λ)` and `floor(λ) + 1`. Skipping it cut the parent's trilinear blur away, a jump of
/// the whole blurred density where λ crossed the child's level (`tests/popping.rs`,
/// `results/menger-investigation.md` §4). So when the queue's finest entry is the parent's
/// and `λ` at the node's exit (its smallest) is under the node's level, the node is marched
/// with [`sample_mip`]'s `fade` = its level: the parent's sample weighted `1 − w`, 0 where
/// `λ` reaches the level. WGSL twin: `fades_into_parent`.
#[allow(clippy::too_many_arguments)]
fn fades_into_parent(
    mat: &VolumeMaterial,
    blur: u32,
    queue: &[Option<QueueEntry>; MIP_QUEUE],
    level: u32,
    mip: bool,
    n: u32,
    m: u32,
    exit_footprint: f32,
) -> bool {
    let blurred = blur == BLUR_RIM || blur == BLUR_ALL;
    mip && mat.kind == VoxelKind::Material && blurred && queue[0].is_some_and(|e| e.level + 1 == level) && mip_level(n, m, exit_footprint) < level as f32
}

/// The parts of an empty child's `[t, t1]` that its parent's trilinear blur reaches: all of
/// it for [`BLUR_ALL`]. For [`BLUR_RIM`] the parent's voxels over the child are zero, and a
/// trilinear sample reads voxel centres within one voxel, so the blur of the ring's voxels,
/// whose centres lie half a parent voxel outside the child's faces, reaches half a parent
/// voxel in. `[t_in, t_out]` is the ray in the child's box shrunk by that on every side: the
/// spans are `[t, t1]` before and after it (the whole of `[t, t1]` when the ray misses it).
/// WGSL twin: `blur_spans`.
fn blur_spans(blur: u32, t: f32, t1: f32, t_in: f32, t_out: f32) -> [[f32; 2]; 2] {
    if blur == BLUR_RIM && t_in < t_out { [[t, t_in.max(t).min(t1)], [t_out.min(t1).max(t), t1]] } else { [[t, t1], [t1, t1]] }
}

/// Quadrilinear sample at `p`: the two queue levels around `λ`, or the finest one.
/// Returns the voxel and the entries blended, for the gradient. `fade` > 0 is the level of
/// an empty child of the finest entry's node being marched ([`fades_into_parent`]): the
/// finest entry weighted `1 − (λ − its level)`, nothing from `λ ≥ fade` on.
fn sample_mip(tree: &VolumeTree, queue: &[Option<QueueEntry>; MIP_QUEUE], dir: Vec3, t: f32, lambda: f32, mip: bool, fade: u32) -> (Voxel, MipPick) {
    let finest = queue[0].unwrap();
    // Scale-free volumes: a level-L voxel's σ (and premultiplied colour) is per node size.
    let at = |e: &QueueEntry| {
        let v = sample_entry(tree, e, dir, t, Vec3::ZERO);
        if tree.info.scale_free { v.map(|c| c * e.scale) } else { v }
    };
    if fade > 0 && lambda >= finest.level as f32 {
        let keep = 1.0 - (lambda - finest.level as f32).min(1.0);
        return (at(&finest).map(|c| c * keep), MipPick::one(finest));
    }
    if !mip || lambda >= finest.level as f32 {
        return (at(&finest), MipPick::one(finest));
    }
    // Entry for level ℓ sits at queue index finest.level - ℓ, when present.
    let coarse_level = lambda.floor().max(0.0) as u32;
    let pick = |level: u32| queue.iter().flatten().find(|e| e.level == level).copied();
    let (Some(fine), Some(coarse)) = (pick(coarse_level + 1), pick(coarse_level)) else {
        // Beyond the queue: the coarsest entry we hold.
        let e = queue.iter().flatten().last().copied().unwrap();
        return (at(&e), MipPick::one(e));
    };
    let w = (lambda - coarse_level as f32).clamp(0.0, 1.0);
    let a = at(&coarse);
    let b = at(&fine);
    (std::array::from_fn(|c| a[c] + (b[c] - a[c]) * w), MipPick { entry: fine, coarse, w })
}

/// Ray-marches `[t0, t1]` in a brick node, or in an empty child fading into its parent's
/// brick (`fade` its level, [`fades_into_parent`]; 0 otherwise); returns where it stopped
/// (`t1` unless the ray terminated early).
#[allow(clippy::too_many_arguments)]
fn march_brick(
    tree: &VolumeTree,
    mat: &VolumeMaterial,
    ray: &LocalRay,
    queue: &[Option<QueueEntry>; MIP_QUEUE],
    fade: u32,
    voxel: f32,
    t0: f32,
    t1: f32,
    step: f32,
    mip: bool,
    threshold: f32,
    acc: &mut Accum,
    stats: &mut RayStats,
) -> f32 {
    let (n, m) = (tree.info.n, tree.info.m);
    let finest = finest_inv(&tree.info);
    let mut t = t0;
    let mut s_front: Option<f32> = None;
    let mut steps = 0;
    while steps < MAX_BRICK_STEPS && t < t1 && 1.0 - acc.transmittance < threshold {
        steps += 1;
        let footprint = ray.slope * t.max(ray.t_near);
        let dt = (step * footprint.max(voxel)).min(t1 - t);
        let (tm, t_sample) = (t + 0.5 * dt, t + dt);
        let (c, alpha) = match mat.kind {
            VoxelKind::Material => {
                let (v, e) = sample_mip(tree, queue, ray.dir, tm, mip_level(n, m, ray.slope * tm.max(ray.t_near)), mip, fade);
                stats.samples += 1;
                let sigma = v[3];
                if sigma <= 0.0 {
                    t += dt;
                    continue;
                }
                let alpha = 1.0 - (-sigma * dt).exp();
                let albedo = Vec3::new(v[0], v[1], v[2]) / sigma;
                let (depth, rel) = surface_terms(finest, e.entry.scale, n, m, tree.info.scale_free, e.w);
                let sigma_w = voxel_depth(sigma, finest, m, rel);
                let lit = shade(&mat.shade, albedo, e.entry.scale, depth, rel, sigma_w, sigma / tree.info.sigma_scale, || gradient(tree, &e, ray.dir, tm, 3));
                (lit * alpha, alpha)
            }
            VoxelKind::Scalar => {
                let Some(tf) = mat.transfer else { return t1 };
                let scalar = |tt: f32| sample_mip(tree, queue, ray.dir, tt, mip_level(n, m, ray.slope * tt.max(ray.t_near)), mip, 0);
                if !mat.preintegrated {
                    // Post-classification: the midpoint's value over the whole step.
                    let (vm, e) = scalar(tm);
                    stats.samples += 1;
                    let (c, alpha) = tf.segment(vm[0], vm[0], dt);
                    let lit = if transparent(c, alpha) {
                        Vec3::ONE
                    } else {
                        shade(&mat.shade, Vec3::ONE, e.entry.scale, 0.0, -1.0, 0.0, 0.0, || gradient(tree, &e, ray.dir, tm, 0))
                    };
                    acc.colour += acc.transmittance * Vec3::from(c) * lit;
                    acc.transmittance *= 1.0 - alpha;
                    t += dt;
                    continue;
                }
                let sf = match s_front {
                    Some(s) => s,
                    None => {
                        stats.samples += 1;
                        scalar(t).0[0]
                    }
                };
                let (vb, e) = scalar(t_sample);
                stats.samples += 1;
                s_front = Some(vb[0]);
                let (c, alpha) = tf.segment(sf, vb[0], dt);
                let lit = if transparent(c, alpha) {
                    Vec3::ONE
                } else {
                    shade(&mat.shade, Vec3::ONE, e.entry.scale, 0.0, -1.0, 0.0, 0.0, || gradient(tree, &e, ray.dir, tm, 0))
                };
                (Vec3::from(c) * lit, alpha)
            }
        };
        acc.colour += acc.transmittance * c;
        acc.transmittance *= 1.0 - alpha;
        t += dt;
    }
    if t < t1 { t } else { t1 }
}

/// A segment that adds nothing (no colour, no opacity): its shading is skipped, not its
/// result — the lit colour would be multiplied by zero (`shade` is finite) — so the six
/// gradient fetches are saved where the transfer function is transparent. WGSL twin: the
/// `any(seg != vec4(0.0))` guards of `march_brick`.
fn transparent(c: [f32; 3], alpha: f32) -> bool {
    c == [0.0; 3] && alpha == 0.0
}

/// Central-difference gradient of channel `ch` at the point at `t` of a quadrilinear sample:
/// each blended brick's, step ½ voxel (stays inside the one-voxel apron, testing.md H12),
/// blended with weight `w / GRADIENT_BLEND` (clamped to 1: the finer brick's alone above
/// [`GRADIENT_BLEND`]), per unit of the finer brick's node (`pick.entry.scale` times smaller
/// than per unit of local length; [`shade`] takes both). Blending keeps the normal
/// continuous where the LOD crosses a level (the finer brick's gradient alone jumped there:
/// the popping of `tests/popping.rs`). The coarser brick's gradient is per unit of a
/// node `N` times larger, so it is scaled by `scale_c / scale_f` into the finer units, and
/// once more for a scale-free volume, whose values are `scale` times the stored ones.
fn gradient(tree: &VolumeTree, pick: &MipPick, dir: Vec3, t: f32, ch: usize) -> Vec3 {
    let at = |e: &QueueEntry| brick_gradient(tree, e.slot, e.rel + dir * (t * e.scale), ch);
    let fine = at(&pick.entry);
    let w = (pick.w / GRADIENT_BLEND).min(1.0);
    if w >= 1.0 {
        return fine;
    }
    let k = pick.coarse.scale / pick.entry.scale;
    let k = if tree.info.scale_free { k * k } else { k };
    let coarse = at(&pick.coarse) * k;
    coarse + (fine - coarse) * w
}

/// The shading gradient of channel `ch` at node-local brick coordinate `u` of brick `slot`:
/// central differences of ½ voxel (the same samples as [`sample_entry`] at `u ± h`), per
/// unit of the brick's node. Public for the H12 tests.
pub fn brick_gradient(tree: &VolumeTree, slot: u32, u: Vec3, ch: usize) -> Vec3 {
    let h = 0.5 / tree.info.m as f32; // brick units
    let s = |du: Vec3| tree.bricks.sample(slot, (u + du).to_array())[ch];
    Vec3::new(s(Vec3::X * h) - s(-Vec3::X * h), s(Vec3::Y * h) - s(-Vec3::Y * h), s(Vec3::Z * h) - s(-Vec3::Z * h)) / (2.0 * h)
}
