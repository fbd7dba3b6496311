//! T0/T2: the hard cases of testing.md that `tests/numerics.rs` does not cover — H5's
//! translation invariance, H8 (early ray termination), H10 (mip blending and LOD choice),
//! H12 (normals at brick borders) and watertightness (CPU mirror and the WGSL kernel).
//! Each test states its tolerance and where it came from in its doc comment.

mod common;
mod gpu;

use bevy::math::{DVec3, Mat3, Vec3};
use common::{Rng, tree};
use gigavoxels::production::{BrickProducer, NodeContent, Produced, VolumeInfo, fill_brick, voxel_centre};
use gigavoxels::reference::raycast::{Accum, LocalRay, RayStats, VolumeMaterial, brick_gradient, raycast_volume, unit_box_interval};
use gigavoxels::reference::shading::{Faces, ShadeParams, shade};
use gigavoxels::structure::voxel::material;
use gigavoxels::structure::{NodeKey, VolumeTree, Voxel, VoxelKind};

// ---------------------------------------------------------------------------------------
// H12: normals at brick borders.

/// The sphere field `σ(p) = σ0·(1 − |p − c|²)`, c = the cube's centre: positive everywhere
/// in the cube, its normal `−∇σ/|∇σ|` is radial, and `∇σ = 0` at the centre. Trilinear
/// interpolation of a quadratic sampled on the lattice has *exact* ½-voxel central
/// differences (per axis the interpolant is piecewise linear and the mean slope over one
/// voxel is the derivative at its centre), so any angular error is the implementation's:
/// a seam, a missing apron, a half-texel shift.
struct SphereField {
    m: u32,
    max_level: u32,
    sigma0: f32,
}

const CENTRE: DVec3 = DVec3::splat(0.5);

impl SphereField {
    fn field(&self, p: [f64; 3]) -> f64 {
        self.sigma0 as f64 * (1.0 - (DVec3::from(p) - CENTRE).length_squared())
    }
}

impl BrickProducer for SphereField {
    fn info(&self) -> VolumeInfo {
        VolumeInfo {
            n: 2,
            m: self.m,
            max_level: self.max_level,
            kind: VoxelKind::Material,
            sigma_scale: self.sigma0,
            scale_free: false,
            surface_steps: false,
            binary: false,
        }
    }
    fn produce(&self, key: NodeKey, brick: &mut [Voxel]) -> Produced {
        let info = self.info();
        fill_brick(&info, key, brick, |g| material([1.0; 3], self.field(voxel_centre(&info, key.level, g)) as f32));
        Produced { content: NodeContent::Brick, terminal: key.level >= self.max_level }
    }
    fn sample_f64(&self, p: [f64; 3]) -> [f64; 4] {
        let s = self.field(p);
        [s, s, s, s]
    }
    fn name(&self) -> String {
        "sphere field".into()
    }
}

/// A tree refined (down to the producer's depth) only around `points`: nodes within one of
/// their sizes of a point get children.
fn refined_around(producer: &dyn BrickProducer, points: &[DVec3]) -> VolumeTree {
    let n = producer.info().n;
    let policy = |key: NodeKey| {
        let lo = DVec3::from(key.min_corner(n));
        let s = key.size(n);
        points.iter().any(|q| (*q - q.clamp(lo, lo + DVec3::splat(s))).length() <= s)
    };
    tree(producer, &policy)
}

fn angle_deg(a: Vec3, b: DVec3) -> f64 {
    let a = a.as_dvec3().normalize();
    a.dot(b.normalize()).clamp(-1.0, 1.0).acos().to_degrees()
}

/// Worst angular error (degrees) of the mirror's shading gradient (`brick_gradient`, the
/// function `march_brick` shades with) at brick-border samples of every brick node of
/// `tree`, and the number of samples: points within ½ voxel of an interior brick face, edge
/// or corner (so the ±½-voxel differences read the apron), farther than `r_min` voxels from
/// the centre.
fn border_gradient_error(tree: &VolumeTree, rng: &mut Rng, r_min: f64) -> (f64, usize, NodeKey) {
    let (m, n) = (tree.info.m, tree.info.n);
    let h = 0.5 / m as f64;
    let (mut worst, mut count, mut worst_key) = (0f64, 0usize, NodeKey::ROOT);
    for (i, key) in tree.keys.iter().enumerate() {
        if !(i == 0 || i >= tree.nodes.tile_len() as usize) {
            continue;
        }
        let Some(slot) = tree.nodes.get(i as u32).brick_slot() else { continue };
        let cells = gigavoxels::structure::addressing::cells_per_axis(n, key.level);
        let (lo, size) = (DVec3::from(key.min_corner(n)), key.size(n));
        let voxel = size / m as f64;
        for _ in 0..24 {
            // 1, 2 or 3 border axes, each on an interior face (not the cube's boundary,
            // whose clamp-to-edge apron is no neighbour); exactly on the face a quarter of
            // the time.
            let borders = 1 + rng.below(3) as usize;
            let first = rng.below(3) as usize;
            // The other axes keep both ±½-voxel samples between interior voxel centres.
            let mut u = DVec3::new(2.0 * h + (1.0 - 4.0 * h) * rng.f64(), 2.0 * h + (1.0 - 4.0 * h) * rng.f64(), 2.0 * h + (1.0 - 4.0 * h) * rng.f64());
            let mut ok = true;
            for k in 0..borders {
                let a = (first + k) % 3;
                let upper = rng.below(2) == 1;
                if (upper && key.coord[a] + 1 == cells) || (!upper && key.coord[a] == 0) {
                    ok = false;
                }
                let d = if rng.below(4) == 0 { 0.0 } else { h * rng.f64() };
                u[a] = if upper { 1.0 - d } else { d };
            }
            let p = lo + u * size;
            if !ok || (p - CENTRE).length() < r_min * voxel {
                continue;
            }
            let g = brick_gradient(tree, slot, u.as_vec3(), 3);
            let err = angle_deg(-g, p - CENTRE);
            count += 1;
            if err > worst {
                worst = err;
                worst_key = *key;
            }
        }
    }
    (worst, count, worst_key)
}

/// H12: the sphere field of [`SphereField`] at levels 0..=8 (M = 8, f32 bricks as the
/// mirror holds them): the shading gradient at brick-border samples is within 2° of the
/// analytic normal (testing.md's tolerance), and at the centre, where ∇σ = 0 (a corner of
/// a brick at every level), the gradient is ~0 and shading stays finite (unlit).
/// Samples within 4 voxels (of their level) of the centre are left out of the angle: there
/// the ½-voxel difference of σ is `2σ0·r·voxel` ≤ 8σ0·voxel², at level 8 ≈ 8e-6·σ0, while
/// the f32 samples of σ ≈ σ0 carry ~2^-24·σ0 each: about 1/k rad of direction at k voxels
/// (measured on the mirror: 2.10° at 2 voxels, 1.40° at 4, level 8). What they must give
/// there is a finite colour. Before the fix in `BrickPool::sample` (fetches clamped to the
/// brick's faces, so the +½ voxel sample past a face never read the apron) the worst
/// border sample was 19.9° off.
/// The same bricks through f16 (the GPU's `Rgba16Float` atlas) are reported, not gated:
/// f16 keeps 11 bits of σ, far too few for the gradient of a smooth field at depth.
#[test]
fn h12_gradients_at_brick_borders_follow_the_sphere_normal() {
    let field = SphereField { m: 8, max_level: 8, sigma0: 4.0 };
    let points = [CENTRE, DVec3::new(0.31, 0.62, 0.45), DVec3::new(0.625, 0.25, 0.75)];
    let tree = refined_around(&field, &points);
    let (worst, count, key) = border_gradient_error(&tree, &mut Rng(12), 4.0);
    let (worst_far, count_far, _) = border_gradient_error(&tree, &mut Rng(12), 16.0);
    let mut half = tree.clone();
    gigavoxels::structure::f16::quantize_bricks_f16(&mut half);
    let (worst16, _, key16) = border_gradient_error(&half, &mut Rng(12), 4.0);
    let (worst16_far, _, _) = border_gradient_error(&half, &mut Rng(12), 16.0);
    println!(
        "H12: {count} border samples in {} bricks (levels 0..={}): worst angle {worst:.4}° at {key:?} (r ≥ 4 voxels), {worst_far:.4}° over the \
         {count_far} at r ≥ 16 voxels; f16 bricks: {worst16:.3}° at {key16:?}, {worst16_far:.3}° at r ≥ 16 voxels",
        tree.bricks.slots(),
        tree.depth()
    );
    assert!(count > 10_000, "{count} samples");
    assert!(worst <= 2.0, "H12: gradient {worst}° off the sphere normal at a brick border ({key:?})");

    // The centre: a corner of 8 bricks at every level; ∇σ = 0 there.
    let shading =
        ShadeParams { enabled: true, light: Vec3::new(0.4, 0.8, 0.5).normalize(), view: Vec3::Z, normal_from_local: Mat3::IDENTITY, faces: Faces::NONE };
    let mut centre_bricks = 0;
    for (i, key) in tree.keys.iter().enumerate() {
        let Some(slot) = tree.nodes.get(i as u32).brick_slot() else { continue };
        if !(i == 0 || i >= tree.nodes.tile_len() as usize) {
            continue;
        }
        let (lo, size) = (DVec3::from(key.min_corner(2)), key.size(2));
        let u = (CENTRE - lo) / size;
        if u.min_element() < 0.0 || u.max_element() > 1.0 || !(u.x.fract() == 0.0 && u.y.fract() == 0.0 && u.z.fract() == 0.0) {
            continue;
        }
        centre_bricks += 1;
        let g = brick_gradient(&tree, slot, u.as_vec3(), 3);
        // Material, at the finest level (surface weight 1 wherever the gradient counts).
        let lit = shade(&shading, Vec3::ONE, (1u64 << key.level) as f32, 1.0, 1.0, 0.0, 1.0, || g);
        assert!(g.is_finite() && lit.is_finite(), "{key:?}: gradient {g:?}, lit {lit:?}");
        assert!(g.length() <= 1e-5 * field.sigma0, "{key:?}: gradient {g:?} at the centre");
    }
    assert!(centre_bricks >= 8 * 8, "{centre_bricks} bricks meet at the centre");
    // Shaded rays through the centre: finite colour, no NaN anywhere on the way.
    let mat = VolumeMaterial { kind: VoxelKind::Material, transfer: None, shade: shading, preintegrated: true };
    for d in [Vec3::X, Vec3::NEG_Y, Vec3::ONE, Vec3::new(0.3, -0.7, 0.2), Vec3::new(-1.0, 1.0, 0.0)] {
        let d = d.normalize();
        let origin = CENTRE - d.as_dvec3() * 0.7;
        let (t0, t1) = unit_box_interval(origin, d);
        let ray = LocalRay { origin, dir: d, t_start: t0.max(0.0), t_end: t1, t_near: 0.0, slope: 0.0 };
        for step in [0.5f32, 0.37] {
            let (mut acc, mut stats) = (Accum::default(), RayStats::default());
            raycast_volume(&tree, &mat, &ray, step, true, 1.0, 1 << 20, &mut acc, &mut stats, |_| true);
            assert!(acc.colour.is_finite() && acc.transmittance.is_finite() && stats.samples > 0, "dir {d:?}: {acc:?}");
        }
    }
}

// ---------------------------------------------------------------------------------------
// H8: early ray termination.

use gigavoxels::production::shapes::{Geometry, Shape};
use gigavoxels::reference::camera::Camera;
use gigavoxels::reference::image::Image;
use gigavoxels::reference::render::render_cpu;
use gigavoxels::scene::load::build_scene;
use gigavoxels::scene::{ProducerDesc, SceneDesc, VolumeDesc};

/// A homogeneous cube of optical depth `sd` along a local axis (ray-marched bricks, or one
/// constant node integrated in closed form).
fn slab_cube(sd: f32, colour: [f32; 3], force_bricks: bool) -> ProducerDesc {
    ProducerDesc::Shape(Shape { geometry: Geometry::Slab { axis: 2, lo: 0.0, hi: 1.0 }, sigma: sd, colour, n: 2, m: 8, max_level: 2, force_bricks })
}

/// The H8 scene: a cube of optical depth `sd` (the front; world z ∈ [0, 2]) filling the
/// view, optionally an opaque cube behind it (z ∈ [−2, 0]) of colour `back`, background
/// `bg`, unshaded (every radiance is an albedo, so L_max is the largest albedo or
/// background channel).
fn h8_scene(sd: f32, force_bricks: bool, back: Option<[f32; 3]>, bg: [f32; 3], tau: f32) -> SceneDesc {
    let mut d = SceneDesc::default();
    d.camera = Camera { position: [0.1, 0.2, 3.5], look_at: [0.0, 0.0, 0.0], fov_y_degrees: 40.0, ..Camera::default() };
    d.settings.width = 48;
    d.settings.height = 48;
    d.settings.shading = false;
    d.settings.background = bg;
    d.settings.opacity_threshold = tau;
    d.volumes.push(VolumeDesc {
        producer: slab_cube(sd, [0.2, 0.3, 0.4], force_bricks),
        translation: [0.0, 0.0, 1.0],
        scale: [2.0; 3],
        ..VolumeDesc::default()
    });
    if let Some(c) = back {
        d.volumes.push(VolumeDesc { producer: slab_cube(60.0, c, force_bricks), translation: [0.0, 0.0, -1.0], scale: [2.0; 3], ..VolumeDesc::default() });
    }
    d
}

fn render(desc: &SceneDesc) -> Image {
    let scene = build_scene(desc.clone(), std::path::Path::new(".")).unwrap();
    render_cpu(&scene.volumes, &scene.desc.camera, &scene.desc.settings).unwrap().0
}

fn max_abs(a: &Image, b: &Image) -> f32 {
    a.pixels.iter().zip(&b.pixels).map(|(p, q)| (0..3).map(|c| (p[c] - q[c]).abs()).fold(0.0, f32::max)).fold(0.0, f32::max)
}

/// H8: stopping at opacity τ loses at most (1−τ)·L_max: for τ ∈ {0.5, 0.9, 0.99, 0.999},
/// a front of opacity 1 − e^{−k·ln(1/(1−τ))·ℓ}, k ∈ {0.85, 0.95, 1, 1.05}, ℓ ∈ [1, 1.12]
/// (α around τ across the view), marched or closed-form, in front of (a) the bright
/// background, (b) a dark opaque cube (where the loss is nearly the whole bound) and (c) a
/// bright opaque cube over a dark background: every channel within (1−τ)·L_max + 1e-4 of
/// the τ = 1 render (testing.md's tolerance). And the compositor does not snap α to 1:
/// where rays stopped, the pixel's α is 1 − T ∈ [τ, 1), and the background still adds
/// exactly T·bg (renders with bg and with a black background differ by (1 − α)·bg).
#[test]
fn h8_early_termination_loses_at_most_the_remaining_transmittance() {
    let bright = [0.9, 0.95, 1.0];
    let cases: [(&str, Option<[f32; 3]>, [f32; 3]); 3] =
        [("bright background", None, bright), ("dark cube behind", Some([0.02, 0.01, 0.0]), bright), ("bright cube behind", Some([1.0, 0.9, 0.8]), [0.05; 3])];
    let mut worst_ratio = 0f32;
    for tau in [0.5f32, 0.9, 0.99, 0.999] {
        let depth = -(1.0 - tau).ln();
        for (name, back, bg) in cases {
            let l_max = back.unwrap_or([0.0; 3]).into_iter().chain(bg).chain([0.2, 0.3, 0.4]).fold(0.0, f32::max);
            let bound = (1.0 - tau) * l_max + 1e-4;
            for k in [0.85f32, 0.95, 1.0, 1.05] {
                for bricks in [true, false] {
                    let desc = h8_scene(k * depth, bricks, back, bg, tau);
                    let stopped = render(&desc);
                    let full = render(&h8_scene(k * depth, bricks, back, bg, 1.0));
                    let err = max_abs(&stopped, &full);
                    worst_ratio = worst_ratio.max((err - 1e-4).max(0.0) / ((1.0 - tau) * l_max));
                    assert!(err <= bound, "τ={tau} {name} k={k} bricks={bricks}: error {err} > (1−τ)·L_max + 1e-4 = {bound}");
                    // The loss is real (the test is not vacuous) where a dark cube hides behind.
                    if back == Some([0.02, 0.01, 0.0]) && k >= 1.0 {
                        assert!(err >= 0.3 * (1.0 - tau) * l_max, "τ={tau} k={k}: no ray stopped early ({err})");
                    }
                    // No snapping: α = 1 − T < 1, and the background adds T·bg.
                    let mut black = desc.clone();
                    black.settings.background = [0.0; 3];
                    let dark = render(&black);
                    for ((p, q), f) in stopped.pixels.iter().zip(&dark.pixels).zip(&full.pixels) {
                        if p[3] != f[3] {
                            assert!(p[3] >= tau && p[3] < 1.0, "τ={tau} {name}: a stopped ray's α is {}", p[3]);
                        }
                        for c in 0..3 {
                            let shown = p[c] - q[c];
                            assert!((shown - (1.0 - p[3]) * bg[c]).abs() <= 1e-6, "τ={tau} {name}: background adds {shown}, T·bg = {}", (1.0 - p[3]) * bg[c]);
                        }
                    }
                }
            }
        }
    }
    println!("H8: worst (error − 1e-4) / ((1−τ)·L_max) = {worst_ratio:.4} over 96 configurations (48² px each)");
}

/// H8 on the GPU pass (headless Bevy app on the system adapter): τ = 0.9 with a dark opaque
/// cube behind the front, where a compositor that snapped a stopped ray's α to 1 would drop
/// the background's T·bg ≈ 0.1 (linear). The GPU picture equals the mirror's (f16 bricks)
/// within 2/255 per sRGB channel (8-bit target; calibrated on llvmpipe: see the output).
#[test]
fn h8_gpu_pass_keeps_the_background_behind_stopped_rays() {
    let depth = -(0.1f32).ln();
    let desc = h8_scene(1.05 * depth, true, Some([0.02, 0.01, 0.0]), [0.9, 0.95, 1.0], 0.9);
    let gpu = gigavoxels::headless::render_gpu(&desc, 0, false).unwrap_or_else(|e| panic!("GPU: {e}"));
    let scene = build_scene(desc.clone(), std::path::Path::new(".")).unwrap();
    let volumes: Vec<_> = scene.volumes.into_iter().map(|v| v.with_gpu_bricks()).collect();
    let cpu = render_cpu(&volumes, &scene.desc.camera, &scene.desc.settings).unwrap().0;
    let (a, b) = (cpu.to_srgb8(), gpu.image.to_srgb8());
    let worst = a.iter().zip(&b).map(|(x, y)| (*x as i32 - *y as i32).abs()).max().unwrap();
    // What snapping would look like: the stopped mirror picture without the background.
    let mut black = desc.clone();
    black.settings.background = [0.0; 3];
    let snapped = render(&black).to_srgb8();
    let snap_gap = snapped.iter().zip(&a).map(|(x, y)| (*x as i32 - *y as i32).abs()).max().unwrap();
    println!("H8 GPU ({}): worst |Δ| {worst}/255 sRGB vs the mirror; a snapped α would differ by {snap_gap}/255", gpu.adapter);
    assert!(snap_gap > 20, "the check must be able to see snapping");
    assert!(worst <= 2, "GPU differs from the mirror by {worst}/255 (snapped α or lost background?)");
}

// ---------------------------------------------------------------------------------------
// Watertightness: a closed voxel shell, rays from inside.

use gigavoxels::reference::origin::{ORIGIN_LEVELS, OriginLevel, origin_table};
use gigavoxels::reference::raycast::Visit;
use gigavoxels::reference::settings::RenderSettings;
use gigavoxels::render::gpu_types::{GpuContractRay, GpuContractResult, GpuRayParams};

/// The shell of a box of level-`level` cells: the cells of `[lo − 1, lo + k + 1)^3` not in
/// the inner box `[lo, lo + k)^3`, as constant nodes of extinction 1 per cell (a scale-free
/// volume, so σ stays 1 in the f16 atlas at any level; the transmittance says how much
/// shell a ray crossed, ℓ = −ln T cells, and never underflows to 0 on the ≤ 12 cells a ray
/// can cross); every other node is empty or, where it straddles the shell, a brick node
/// refined further.
struct ShellBox {
    level: u32,
    lo: [u64; 3],
    k: u64,
}

impl ShellBox {
    fn new(level: u32, lo: [u64; 3], k: u64) -> Self {
        ShellBox { level, lo, k }
    }
    fn in_shell(&self, c: [u64; 3]) -> bool {
        let outer = (0..3).all(|a| c[a] + 1 >= self.lo[a] && c[a] < self.lo[a] + self.k + 1);
        let inner = (0..3).all(|a| c[a] >= self.lo[a] && c[a] < self.lo[a] + self.k);
        outer && !inner
    }
    /// Local bounds of the inner and the outer box.
    fn boxes(&self) -> ((DVec3, DVec3), (DVec3, DVec3)) {
        let cell = 1.0 / (1u64 << self.level) as f64;
        let lo = DVec3::from_array(self.lo.map(|x| x as f64)) * cell;
        let hi = lo + DVec3::splat(self.k as f64 * cell);
        ((lo, hi), (lo - DVec3::splat(cell), hi + DVec3::splat(cell)))
    }
}

impl BrickProducer for ShellBox {
    fn info(&self) -> VolumeInfo {
        VolumeInfo { n: 2, m: 2, max_level: self.level, kind: VoxelKind::Material, sigma_scale: 1.0, scale_free: true, surface_steps: false, binary: false }
    }
    fn produce(&self, key: NodeKey, brick: &mut [Voxel]) -> Produced {
        let span = 1u64 << (self.level - key.level);
        let (c0, c1) = (key.coord.map(|c| c * span), key.coord.map(|c| (c + 1) * span)); // [c0, c1) in level cells
        let disjoint = (0..3).any(|a| c1[a] < self.lo[a] || c0[a] >= self.lo[a] + self.k + 1);
        let inside = (0..3).all(|a| c0[a] >= self.lo[a] && c1[a] <= self.lo[a] + self.k);
        if disjoint || inside {
            return Produced { content: NodeContent::Empty, terminal: true };
        }
        if key.level == self.level {
            return Produced { content: NodeContent::Constant(material([1.0; 3], 1.0)), terminal: true };
        }
        // A coarser view of the shell (never sampled by the zero-footprint rays here).
        let info = self.info();
        let r = (1u64 << self.level) as f64;
        fill_brick(&info, key, brick, |g| {
            let p = voxel_centre(&info, key.level, g);
            material([1.0; 3], if self.in_shell(p.map(|x| (x * r) as u64)) { 1.0 } else { 0.0 })
        });
        Produced { content: NodeContent::Brick, terminal: false }
    }
    fn sample_f64(&self, p: [f64; 3]) -> [f64; 4] {
        let r = (1u64 << self.level) as f64;
        let s = if self.in_shell(p.map(|x| (x * r) as u64)) { r } else { 0.0 };
        [s; 4]
    }
    fn name(&self) -> String {
        format!("shell at L{}", self.level)
    }
}

/// Exit parameter of the ray from inside the box `[lo, hi]` (f64).
fn exit_t(o: DVec3, d: DVec3, (lo, hi): (DVec3, DVec3)) -> f64 {
    (0..3).filter(|&a| d[a] != 0.0).map(|a| ((if d[a] > 0.0 { hi[a] } else { lo[a] }) - o[a]) / d[a]).fold(f64::INFINITY, f64::min)
}

/// Rays from inside the inner box of `shell`: `origins` origins (random points, interior
/// lattice vertices, edge and face centres), each with `per_origin` directions (random,
/// axis-aligned, in-plane, diagonal, and a third aimed at vertices of the shell's inner or
/// outer surface: its voxel corners). Returns the origins and `(origin index, ray)` pairs.
fn shell_rays(shell: &ShellBox, rng: &mut Rng, origins: usize, per_origin: usize) -> (Vec<DVec3>, Vec<(usize, LocalRay)>) {
    let cell = 1.0 / (1u64 << shell.level) as f64;
    let lo = DVec3::from_array(shell.lo.map(|x| x as f64));
    let k = shell.k as f64;
    let mut os = Vec::with_capacity(origins);
    for i in 0..origins {
        // In cells, relative to the inner box's corner.
        let mut c = DVec3::new(rng.f64(), rng.f64(), rng.f64()) * k;
        if i % 2 == 1 {
            // A lattice vertex strictly inside, then half a cell off on 0..2 axes.
            c = DVec3::new((1 + rng.below(shell.k - 1)) as f64, (1 + rng.below(shell.k - 1)) as f64, (1 + rng.below(shell.k - 1)) as f64);
            for a in 0..rng.below(3) as usize {
                c[a] += if c[a] + 0.5 < k { 0.5 } else { -0.5 };
            }
        }
        os.push((lo + c) * cell);
    }
    let mut rays = Vec::with_capacity(origins * per_origin);
    for (oi, &o) in os.iter().enumerate() {
        for j in 0..per_origin {
            let d: DVec3 = match j % 6 {
                0 | 1 => {
                    // A voxel corner of the shell: a lattice vertex on the inner or outer surface.
                    let (off, size) = if rng.below(2) == 0 { (0.0, k) } else { (-1.0, k + 2.0) };
                    let mut v = DVec3::new(rng.below(size as u64 + 1) as f64, rng.below(size as u64 + 1) as f64, rng.below(size as u64 + 1) as f64);
                    v[rng.below(3) as usize] = if rng.below(2) == 0 { 0.0 } else { size };
                    (lo + DVec3::splat(off) + v) * cell - o
                }
                2 => {
                    let mut d = DVec3::ZERO;
                    d[rng.below(3) as usize] = if rng.below(2) == 0 { 1.0 } else { -1.0 };
                    d
                }
                3 => {
                    let mut d = DVec3::new(rng.f64() - 0.5, rng.f64() - 0.5, rng.f64() - 0.5);
                    d[rng.below(3) as usize] = 0.0;
                    d
                }
                4 => DVec3::new(
                    if rng.below(2) == 0 { 1.0 } else { -1.0 },
                    if rng.below(2) == 0 { 1.0 } else { -1.0 },
                    if rng.below(2) == 0 { 1.0 } else { -1.0 },
                ),
                _ => DVec3::new(rng.f64() - 0.5, rng.f64() - 0.5, rng.f64() - 0.5),
            };
            if d.length() < 1e-12 {
                continue;
            }
            let dir = d.normalize().as_vec3();
            let (_, t1) = unit_box_interval(o, dir);
            rays.push((oi, LocalRay { origin: o, dir, t_start: 0.0, t_end: t1, t_near: 0.0, slope: 0.0 }));
        }
    }
    (os, rays)
}

/// The shells of the watertightness tests: per level, a box of 4 cells centred on the
/// cube's centre (its faces on the planes of every level) and a box of 5 shifted off it.
fn shells(level: u32, rng: &mut Rng) -> [ShellBox; 2] {
    let h = 1u64 << (level - 1);
    let shift = |rng: &mut Rng| h - 3 + rng.below(4);
    [ShellBox::new(level, [h - 2; 3], 4), ShellBox::new(level, [shift(rng), shift(rng), shift(rng)], 5)]
}

const SHELL_LEVELS: std::ops::RangeInclusive<u32> = 4..=20;
/// Rays per shell: 2 shells × 17 levels × 29 500 ≈ 10^6.
const SHELL_ORIGINS: usize = 295;
const SHELL_DIRS: usize = 100;

/// A ray misses (leaks) when the shell it integrated, `−ln T` cells, falls short of the f64
/// chord through the shell (≥ 1 cell) by more than this many cells. f32 `1 − α` per
/// segment keeps `−ln T` to ~1e-2 cell over the longest chords (12 cells, T ≈ 6e-6).
const MISS_CELLS: f64 = 0.05;

/// The f64 chord (cells) through the shell of a ray from inside its inner box.
fn shell_chord(shell: &ShellBox, ray: &LocalRay) -> f64 {
    let (inner, outer) = shell.boxes();
    let (o, d) = (ray.origin, ray.dir.as_dvec3());
    (exit_t(o, d, outer) - exit_t(o, d, inner)) * (1u64 << shell.level) as f64
}

/// The ray leaked: it integrated less shell than its chord by more than [`MISS_CELLS`].
fn leaked(shell: &ShellBox, ray: &LocalRay, transmittance: f32) -> bool {
    !(-(transmittance as f64).ln() >= shell_chord(shell, ray) - MISS_CELLS)
}

/// Watertightness on the mirror: a closed shell of constant level-L cells for L = 4..20 (two
/// boxes per level) and ~10^6 rays from inside (a third aimed at the shell's voxel corners,
/// origins on lattice vertices, edge and face centres, axis-aligned and in-plane
/// directions): no ray misses (testing.md: none; a miss integrates less shell than its f64
/// chord by > [`MISS_CELLS`]), no cap hit, and the length each ray spends in shell cells
/// (its visits' t intervals) is the f64 chord within 1e-4 cell (f32 t of a ray ≤ 12 cells
/// long: a few ulp(t)). Runs on all cores.
#[test]
fn watertight_shells_on_the_mirror() {
    let start = std::time::Instant::now();
    let mut rng = Rng(2024);
    let (mut total, mut misses, mut worst_gap) = (0usize, 0usize, 0f64);
    for level in SHELL_LEVELS {
        for shell in shells(level, &mut rng) {
            let t = tree(&shell, &|_: NodeKey| true);
            let (_, rays) = shell_rays(&shell, &mut rng, SHELL_ORIGINS, SHELL_DIRS);
            let cell = 1.0 / (1u64 << level) as f64;
            let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
            let chunk = rays.len().div_ceil(threads);
            let results: Vec<(usize, f64, Option<String>)> = std::thread::scope(|s| {
                let handles: Vec<_> = rays
                    .chunks(chunk)
                    .map(|part| {
                        let (t, shell) = (&t, &shell);
                        s.spawn(move || {
                            let (mut miss, mut gap, mut first) = (0usize, 0f64, None);
                            for (_, ray) in part {
                                let (mut acc, mut stats, mut len) = (Accum::default(), RayStats::default(), 0f64);
                                raycast_volume(t, &common::unlit(), ray, 0.5, true, 1.0, 4096, &mut acc, &mut stats, |v: Visit| {
                                    if v.key.level == shell.level && shell.in_shell(v.key.coord) {
                                        len += (v.t1 - v.t0) as f64;
                                    }
                                    true
                                });
                                assert_eq!(stats.cap_hits, 0, "{ray:?}");
                                let chord = shell_chord(shell, ray);
                                let g = (chord - len / cell).abs();
                                gap = gap.max(g);
                                let leak = leaked(shell, ray, acc.transmittance);
                                if leak || g > 1e-4 {
                                    miss += leak as usize;
                                    first.get_or_insert(format!(
                                        "L{} {ray:?}: T {}, shell visits {} cells, f64 chord {chord} cells",
                                        shell.level,
                                        acc.transmittance,
                                        len / cell
                                    ));
                                }
                            }
                            (miss, gap, first)
                        })
                    })
                    .collect();
                handles.into_iter().map(|h| h.join().unwrap()).collect()
            });
            total += rays.len();
            for (m, g, first) in results {
                misses += m;
                worst_gap = worst_gap.max(g);
                if let Some(f) = first {
                    println!("{f}");
                }
            }
        }
    }
    println!(
        "watertight (mirror): {total} rays, L 4..20, {misses} misses, worst |shell length − f64 chord| {worst_gap:.2e} cell, {:.1} s",
        start.elapsed().as_secs_f64()
    );
    assert!(total >= 1_000_000, "{total} rays");
    assert_eq!(misses, 0, "rays leaked through the shell");
    assert!(worst_gap <= 1e-4, "shell length off the f64 chord by {worst_gap} cell");
}

/// Runs the contract kernel (`shaders/raycast_contract.wgsl`, the pass's `raycast_volume`,
/// visits not recorded) on `rays` over one packed volume; `tables` are the origin tables
/// the rays index. Returns the results and the kernel's wall time.
fn run_kernel(
    device: &wgpu::Device,
    queue: &wgpu::Queue,
    pipeline: &wgpu::ComputePipeline,
    packed: &gigavoxels::render::pack::PackedScene,
    params: &GpuRayParams,
    tables: &[OriginLevel],
    rays: &[GpuContractRay],
) -> (Vec<GpuContractResult>, f64) {
    use wgpu::util::DeviceExt;
    let storage = |bytes: &[u8]| {
        device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: None,
            contents: bytes,
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
        })
    };
    let rays_buf = storage(bytemuck::cast_slice(rays));
    let results = storage(&vec![0u8; std::mem::size_of_val(rays) / std::mem::size_of::<GpuContractRay>() * std::mem::size_of::<GpuContractResult>()]);
    let g0 = gpu::pools_bind_group(device, queue, &pipeline.get_bind_group_layout(0), packed, params, bytemuck::cast_slice(tables));
    let g1 = device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: None,
        layout: &pipeline.get_bind_group_layout(1),
        entries: &[
            wgpu::BindGroupEntry { binding: 0, resource: rays_buf.as_entire_binding() },
            wgpu::BindGroupEntry { binding: 3, resource: results.as_entire_binding() },
        ],
    });
    let staging = device.create_buffer(&wgpu::BufferDescriptor {
        label: None,
        size: results.size(),
        usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });
    let start = std::time::Instant::now();
    let mut enc = device.create_command_encoder(&Default::default());
    {
        let mut pass = enc.begin_compute_pass(&Default::default());
        pass.set_pipeline(pipeline);
        pass.set_bind_group(0, &g0, &[]);
        pass.set_bind_group(1, &g1, &[]);
        pass.dispatch_workgroups((rays.len() as u32).div_ceil(gigavoxels::render::shader_defs::CONTRACT_WORKGROUP), 1, 1);
    }
    enc.copy_buffer_to_buffer(&results, 0, &staging, 0, results.size());
    queue.submit([enc.finish()]);
    staging.slice(..).map_async(wgpu::MapMode::Read, |r| r.unwrap());
    device.poll(wgpu::PollType::wait_indefinitely()).unwrap();
    let secs = start.elapsed().as_secs_f64();
    let out = bytemuck::cast_slice(&staging.slice(..).get_mapped_range()).to_vec();
    (out, secs)
}

/// Watertightness on the GPU: the mirror test's shells and rays (L 4..20, ~10^6 rays from
/// inside, a third aimed at voxel corners) through the contract kernel on the system
/// adapter: at most 2e-5 of the rays miss (testing.md), no cap hits. A miss is a ray whose
/// transmittance says it crossed less shell than its f64 chord by more than [`MISS_CELLS`].
#[test]
fn watertight_shells_on_the_gpu_kernel() {
    let (adapter, device, queue) = gpu::device();
    let adapter_name = adapter.get_info().name;
    let settings = RenderSettings { opacity_threshold: 1.0, shading: false, ..RenderSettings::default() };
    let params = GpuRayParams::new(&gigavoxels::components::VoxelCamera::from(&settings), 1);
    let module = gpu::compose("raycast_contract.wgsl", &[]).unwrap();
    let shader = device.create_shader_module(wgpu::ShaderModuleDescriptor { label: None, source: wgpu::ShaderSource::Naga(std::borrow::Cow::Owned(module)) });
    let pipeline = device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
        label: Some("contract"),
        layout: None,
        module: &shader,
        entry_point: Some("contract"),
        compilation_options: Default::default(),
        cache: None,
    });
    let start = std::time::Instant::now();
    let (mut total, mut misses, mut cap_hits, mut kernel_s) = (0usize, 0usize, 0u32, 0f64);
    let mut rng = Rng(2024);
    for level in SHELL_LEVELS {
        for shell in shells(level, &mut rng) {
            let shell = std::sync::Arc::new(shell);
            let t = tree(shell.as_ref(), &|_: NodeKey| true);
            let (origins, rays) = shell_rays(&shell, &mut rng, SHELL_ORIGINS, SHELL_DIRS);
            let volume =
                gigavoxels::reference::instance::VolumeInstance::new(std::sync::Arc::new(t), shell.clone(), bevy::math::Affine3A::IDENTITY).with_gpu_bricks();
            let packed = gigavoxels::render::pack::pack_scene(&[volume], gpu::pool_limits(&adapter)).unwrap();
            let tables: Vec<OriginLevel> = origins.iter().flat_map(|o| origin_table(*o, 2)).collect();
            let gpu_rays: Vec<GpuContractRay> = rays
                .iter()
                .map(|(oi, r)| GpuContractRay {
                    origin: r.origin.as_vec3().to_array(),
                    t_start: r.t_start,
                    dir: r.dir.to_array(),
                    t_end: r.t_end,
                    t_near: r.t_near,
                    slope: r.slope,
                    table: (oi * ORIGIN_LEVELS) as u32,
                    volume: 0,
                })
                .collect();
            let (results, secs) = run_kernel(&device, &queue, &pipeline, &packed, &params, &tables, &gpu_rays);
            kernel_s += secs;
            for ((_, ray), g) in rays.iter().zip(&results) {
                cap_hits += g.cap_hits;
                if leaked(&shell, ray, g.transmittance) {
                    misses += 1;
                    if misses <= 5 {
                        println!("GPU miss L{level}: {ray:?}: T {} (chord {} cells)", g.transmittance, shell_chord(&shell, ray));
                    }
                }
            }
            total += rays.len();
        }
    }
    let rate = misses as f64 / total as f64;
    println!(
        "watertight (GPU, {adapter_name}): {total} rays, L 4..20, {misses} misses (rate {rate:.1e}), {cap_hits} cap hits; kernel {kernel_s:.1} s, test {:.1} s",
        start.elapsed().as_secs_f64()
    );
    assert!(total >= 1_000_000);
    assert_eq!(cap_hits, 0);
    assert!(rate <= 2e-5, "GPU miss rate {rate} > 2e-5");
}

// ---------------------------------------------------------------------------------------
// H10: mip blending and LOD choice.

use gigavoxels::cache::stream::stream_cpu;
use gigavoxels::cache::{FeedbackMode, StreamedVolume, StreamingConfig};
use gigavoxels::production::noise::NoiseCloud;
use gigavoxels::reference::instance::VolumeInstance;
use gigavoxels::reference::preload::CameraLod;
use gigavoxels::structure::{RefinePolicy, TreeLimits};

/// A mip pyramid with detail at every level: an opaque cube (σ = 2000 per unit, a few
/// voxels deep at any level) whose grey albedo is `0.5 + Σ_{ℓ ≤ L} ±amp`, the sign the
/// parity of the level-ℓ voxel: level L's bricks hold exactly the box filter of the finest
/// (a finer checker averages to 0 over a coarser voxel), and every level adds contrast of
/// its own, so a level switch without blending is a pop.
struct MipChecker {
    max_level: u32,
    amp: f32,
}

impl MipChecker {
    fn albedo(&self, level: u32, p: [f64; 3]) -> f32 {
        let mut c = 0.5;
        for l in 0..=level {
            let r = (8u64 << l) as f64;
            let parity = p.iter().map(|x| (x * r).floor() as i64).sum::<i64>() & 1;
            c += if parity == 0 { self.amp } else { -self.amp };
        }
        c
    }
}

impl BrickProducer for MipChecker {
    fn info(&self) -> VolumeInfo {
        VolumeInfo {
            n: 2,
            m: 8,
            max_level: self.max_level,
            kind: VoxelKind::Material,
            sigma_scale: 2000.0,
            scale_free: false,
            surface_steps: false,
            binary: false,
        }
    }
    fn produce(&self, key: NodeKey, brick: &mut [Voxel]) -> Produced {
        let info = self.info();
        fill_brick(&info, key, brick, |g| material([self.albedo(key.level, voxel_centre(&info, key.level, g)); 3], 2000.0));
        Produced { content: NodeContent::Brick, terminal: key.level >= self.max_level }
    }
    fn sample_f64(&self, p: [f64; 3]) -> [f64; 4] {
        let a = self.albedo(self.max_level, p) as f64 * 2000.0;
        [a, a, a, 2000.0]
    }
    fn name(&self) -> String {
        "mip checker".into()
    }
}

/// The H10 volume: the [`MipChecker`] as a cube of edge 4 at the origin (front face z = 2),
/// unshaded, 32² with a 10° field of view (λ nearly uniform over the image: a level switch
/// is one frame's change, not spread over many) and LOD bias 4 (a voxel covers up to 4
/// pixels: the frame-to-frame change of a dolly is then the motion of detail 4 pixels wide,
/// not the aliasing of pixel-sized detail, which would hide a pop). λ at the face is
/// log2(22.9 / distance).
fn h10_volume() -> (std::sync::Arc<dyn BrickProducer>, bevy::math::Affine3A, RenderSettings) {
    let xf = gigavoxels::reference::instance::world_from_volume(Vec3::ZERO, bevy::math::Quat::IDENTITY, Vec3::splat(4.0)).unwrap();
    let settings = RenderSettings { width: 32, height: 32, shading: false, lod_bias: 4.0, ..RenderSettings::default() };
    (std::sync::Arc::new(MipChecker { max_level: 7, amp: 0.06 }), xf, settings)
}

/// Camera `d` in front of the face, looking at it with the H10 field of view.
fn h10_camera(d: f64) -> Camera {
    Camera { position: [0.05, 0.03, 2.0 + d], look_at: [0.05, 0.03, 0.0], fov_y_degrees: 10.0, ..Camera::default() }
}

/// The dolly: `frames` cameras from 2.86 to 0.357 in front of the face, geometric steps (λ
/// at the face moves from 3 to 6 by the same amount per frame).
fn dolly(k: usize, frames: usize) -> Camera {
    h10_camera(2.86 * 8f64.powf(-(k as f64) / (frames - 1) as f64))
}

/// RMS difference of two images (linear RGB).
fn rms(a: &Image, b: &Image) -> f64 {
    let s: f64 = a.pixels.iter().zip(&b.pixels).map(|(p, q)| (0..3).map(|c| ((p[c] - q[c]) as f64).powi(2)).sum::<f64>()).sum();
    (s / (3 * a.pixels.len()) as f64).sqrt()
}

/// H10 (a): a 200-frame dolly across 3 levels with quadrilinear mip blending: no
/// frame-to-frame jump (RMS difference of consecutive frames) above 3× the median jump
/// (testing.md's tolerance). The same dolly with mip filtering off (each sample from its
/// node's brick alone) is reported, to show the measure sees LOD pops. And the LOD does not
/// depend on what else is resident: a frame of the dolly (drawn from the tree refined for
/// all 200 cameras) equals, bitwise, the same camera drawn from a tree refined for it alone.
#[test]
fn h10_dolly_across_three_levels_has_no_lod_pops() {
    const FRAMES: usize = 200;
    let (cloud, xf, settings) = h10_volume();
    let info = cloud.info();
    let lods: Vec<CameraLod> = (0..FRAMES)
        .map(|k| CameraLod::new(dolly(k, FRAMES).frame().unwrap(), gigavoxels::reference::instance::affine_f64(&xf), 32, 32, settings.lod_bias, info.n, info.m))
        .collect();
    let all = |key: NodeKey| lods.iter().any(|l| l.refine(key));
    let volume = common::instance(cloud.clone(), xf, &all);
    let jumps = |mip: bool| -> (Vec<f64>, Vec<Image>) {
        let s = RenderSettings { mip_filtering: mip, ..settings };
        let images: Vec<Image> = (0..FRAMES).map(|k| render_cpu(std::slice::from_ref(&volume), &dolly(k, FRAMES), &s).unwrap().0).collect();
        (images.windows(2).map(|w| rms(&w[0], &w[1])).collect(), images)
    };
    let ratio = |j: &[f64]| {
        let mut s = j.to_vec();
        s.sort_by(f64::total_cmp);
        let median = s[s.len() / 2];
        let (worst, at) = j.iter().enumerate().map(|(i, x)| (*x, i)).fold((0.0, 0), |a, b| if b.0 > a.0 { b } else { a });
        (worst / median, median, at)
    };
    let (blended, images) = jumps(true);
    let (r, median, at) = ratio(&blended);
    let (r_off, median_off, at_off) = ratio(&jumps(false).0);
    println!(
        "H10 dolly ({FRAMES} frames, {} bricks): max jump / median = {r:.2} (median RMS {median:.2e}, worst at frame {at}); mip filtering off: {r_off:.2} (median {median_off:.2e}, at {at_off})",
        volume.tree.bricks.slots()
    );
    assert!(r <= 3.0, "H10: a frame-to-frame jump of {r:.2}× the median at frame {at}");
    assert!(r_off > 3.0, "without blending the dolly must pop ({r_off:.2}), or the measure sees nothing");
    // History independence of the LOD: frame 120 from a tree refined for it alone.
    let k = 120;
    let own = common::instance(cloud.clone(), xf, &lods[k]);
    let alone = render_cpu(std::slice::from_ref(&own), &dolly(k, FRAMES), &settings).unwrap().0;
    assert!(
        alone.pixels.iter().flatten().zip(images[k].pixels.iter().flatten()).all(|(a, b)| a.to_bits() == b.to_bits()),
        "frame {k} depends on what else is resident"
    );
}

/// Streams the cloud with the CPU twin at `camera` until a frame neither requests nor
/// produces anything (3 in a row), at most `max` frames; returns the frames it took.
fn converge(volumes: &mut [StreamedVolume], camera: &Camera, settings: &RenderSettings, config: &StreamingConfig, max: u32) -> Option<u32> {
    let mut quiet = 0;
    for f in 1..=max {
        let (_, frames) = stream_cpu(volumes, camera, settings, config, FeedbackMode::UsageStamps, 1, 0);
        let fr = frames.last().unwrap();
        quiet = if fr.requests == 0 && fr.produced == 0 && fr.lod_settled { quiet + 1 } else { 0 };
        if quiet == 3 {
            return Some(f);
        }
    }
    None
}

/// H10 (b): the same camera gives a bitwise-identical picture regardless of history, with
/// the streaming CPU twin (`src/cache/stream.rs`): after the dolly in (2.86 → 0.357 from
/// the face, panning 2.4 across it, 20 steps of 3 frames) and back to 1 in front of the
/// centre, streamed to convergence, the picture
/// equals bitwise the one streamed to convergence from a fresh start at 1 — with pools
/// large enough to keep everything, and with pools so small that the dolly evicts.
#[test]
fn h10_streamed_view_is_bitwise_independent_of_history() {
    let (cloud, xf, settings) = h10_volume();
    let target = h10_camera(1.0);
    for (label, pool) in [("large pools", TreeLimits { node_tiles: 4096, brick_slots: 8192 }), ("small pools", TreeLimits { node_tiles: 40, brick_slots: 145 })]
    {
        let config = StreamingConfig { pool, max_requests: 32, ..StreamingConfig::default() };
        let fresh_image = |volumes: &[StreamedVolume]| {
            let inst: Vec<VolumeInstance> = volumes.iter().map(|v| v.instance()).collect();
            render_cpu(&inst, &target, &settings).unwrap().0
        };
        let mut fresh = vec![StreamedVolume::new(cloud.clone(), xf, pool).unwrap()];
        let f_fresh = converge(&mut fresh, &target, &settings, &config, 200).expect("fresh start converges");
        let mut moved = vec![StreamedVolume::new(cloud.clone(), xf, pool).unwrap()];
        let (mut evicted, mut produced) = (0u64, 0u64);
        for k in 0..20 {
            // Dolly in while panning across the face (−1.15 → 1.25), so the views need new bricks.
            let mut cam = dolly(k * 10, 200);
            cam.position[0] += 1.2 * (k as f64 / 9.5 - 1.0);
            cam.look_at[0] = cam.position[0];
            let (_, frames) = stream_cpu(&mut moved, &cam, &settings, &config, FeedbackMode::UsageStamps, 3, 1);
            evicted += frames.iter().map(|f| f.evicted).sum::<u64>();
            produced += frames.iter().map(|f| f.produced).sum::<u64>();
        }
        let f_moved = converge(&mut moved, &target, &settings, &config, 200).expect("after the dolly it converges");
        let (a, b) = (fresh_image(&fresh), fresh_image(&moved));
        let differing = a.pixels.iter().zip(&b.pixels).filter(|(p, q)| p.iter().zip(q.iter()).any(|(x, y)| x.to_bits() != y.to_bits())).count();
        println!(
            "H10 history ({label}): fresh start converged in {f_fresh} frames ({} bricks, {} tiles); after the dolly ({produced} bricks produced, {evicted} tiles evicted) in {f_moved} frames ({} bricks, {} tiles); {differing} pixels differ",
            fresh[0].cache.resident_bricks(),
            fresh[0].cache.resident_tiles(),
            moved[0].cache.resident_bricks(),
            moved[0].cache.resident_tiles()
        );
        if label == "small pools" {
            assert!(evicted > 0, "the small pools must evict during the dolly");
        }
        assert_eq!(differing, 0, "{label}: the converged picture depends on the camera's history");
        for v in fresh.iter().chain(&moved) {
            v.cache.check().unwrap();
        }
    }
}

// ---------------------------------------------------------------------------------------
// H5: translation invariance far from the origin.

/// `desc` with its volumes and its (f64) camera moved by `offset`.
fn translated(desc: &SceneDesc, offset: [f64; 3]) -> SceneDesc {
    let mut d = desc.clone();
    for v in &mut d.volumes {
        for a in 0..3 {
            let t = v.translation[a] as f64 + offset[a];
            assert_eq!(t as f32 as f64, t, "the entity translation must be an f32 at {offset:?}");
            v.translation[a] = t as f32;
        }
    }
    for a in 0..3 {
        d.camera.position[a] += offset[a];
        d.camera.look_at[a] += offset[a];
    }
    d
}

/// The H5 scenes: a cloud and a sphere of edge 4 whose corners and centres lie on even
/// integers (so at every offset up to 2^24, where f32 steps by 2, even the f32 volume
/// transforms hold them exactly), and a unit cube at the origin, whose corner −½ − 2^k (z is
/// moved by −2^k) is an f32 up to 2^22 only: past it only the f64 placement
/// (`VolumeInstance::placement`) keeps the cube where its entity is.
fn h5_scenes() -> [(&'static str, SceneDesc); 2] {
    let mut grid = SceneDesc::default();
    grid.camera = Camera { position: [0.3, 1.7, 11.1], look_at: [0.1, 0.2, 0.0], fov_y_degrees: 40.0, ..Camera::default() };
    grid.settings.width = 64;
    grid.settings.height = 64;
    grid.volumes.push(VolumeDesc {
        producer: ProducerDesc::Noise(NoiseCloud::default()),
        translation: [-2.0, 0.0, 0.0],
        scale: [4.0; 3],
        ..VolumeDesc::default()
    });
    grid.volumes.push(VolumeDesc { producer: ProducerDesc::Shape(Shape::default()), translation: [2.0, 0.0, -2.0], scale: [4.0; 3], ..VolumeDesc::default() });
    let mut unit = SceneDesc::default();
    unit.camera = Camera { position: [0.2, 0.5, 1.6], look_at: [0.0, 0.0, 0.0], ..Camera::default() };
    unit.settings.width = 64;
    unit.settings.height = 64;
    unit.volumes.push(VolumeDesc { producer: ProducerDesc::Noise(NoiseCloud::default()), ..VolumeDesc::default() });
    [("grid scene", grid), ("unit cube", unit)]
}

/// H5 (testing.md): scene and camera translated together by 2^10 … 2^24 (f64 camera, f32
/// entity translations, the volumes' placement in f64): the mirror's picture does not
/// change, FLIP mean ≤ 0.001 against the untranslated one at every offset. Before the f64
/// placement the unit cube moved by ½ past 2^22 (its −½ corner was baked into an f32
/// `world_from_volume`, and −2^23 − ½ is no f32).
#[test]
fn h5_translating_scene_and_camera_together_changes_nothing() {
    for (name, desc) in h5_scenes() {
        let base = render(&desc);
        let mut report = Vec::new();
        for k in 10..=24 {
            let o = 2f64.powi(k as i32);
            let moved = render(&translated(&desc, [o, o, -o]));
            let (mean, _) = common::flip(&base, &moved);
            report.push(format!("2^{k}: {mean:.1e}/{:.0e}", max_abs(&base, &moved)));
            assert!(mean <= 0.001, "{name} moved by 2^{k}: FLIP mean {mean}");
        }
        println!("H5 {name} (FLIP mean / max |Δ| vs the untranslated picture): {}", report.join(", "));
    }
}

/// H5 on the GPU pass (headless Bevy app, f64 eye, the pass's origin tables from the f64
/// placement): both scenes moved by 2^24 draw the same picture as at the origin, FLIP mean
/// ≤ 0.001 (8-bit target) — the unit cube too, whose f32 corner does not exist there.
#[test]
fn h5_gpu_pass_is_translation_invariant_at_2_pow_24() {
    let o = 2f64.powi(24);
    for (name, desc) in h5_scenes() {
        let base = gigavoxels::headless::render_gpu(&desc, 0, false).unwrap_or_else(|e| panic!("GPU: {e}"));
        let moved = gigavoxels::headless::render_gpu(&translated(&desc, [o, o, -o]), 0, false).unwrap();
        let (mean, p95) = common::flip(&base.image, &moved.image);
        println!(
            "H5 GPU ({}): {name} at 2^24 vs the origin: FLIP mean {mean:.1e}, p95 {p95:.1e}, max |Δ| {:.1e}",
            base.adapter,
            max_abs(&base.image, &moved.image)
        );
        let bg = base.image.pixels[0];
        let drawn = base.image.pixels.iter().filter(|p| (0..3).any(|c| (p[c] - bg[c]).abs() > 0.05)).count();
        assert!(drawn > 500, "{name}: only {drawn} pixels show a volume");
        assert!(mean <= 0.001, "{name}: GPU picture moved by 2^24 differs: FLIP mean {mean}");
    }
}
