//! Transfer functions and pre-integrated segment lookup (paper §5.2: "accumulated with
//! pre-integrated transfer functions [EKE01]").
//!
//! References: K. Engel, M. Kraus, T. Ertl, *High-Quality Pre-Integrated Volume Rendering
//! Using Hardware-Accelerated Pixel Shading*, Graphics Hardware 2001 ([EKE01]); C. Crassin,
//! F. Neyret, S. Lefebvre, E. Eisemann, *GigaVoxels*, I3D 2009, §5.2.
//!
//! # Model
//!
//! A scalar volume stores `s ∈ [0,1]`. A [`TransferFunction`] maps `s` to a colour
//! `c(s) ∈ [0,1]^3` and an extinction `σ(s) ≥ 0` per unit length, piecewise linearly between
//! sorted control points and clamped (constant) outside them. Between two consecutive ray
//! samples the renderer assumes `s` varies linearly from `s_f` (front) to `s_b` (back) over a
//! segment of length `d`; the segment's opacity and premultiplied colour are
//!
//! ```text
//! α = 1 − exp(−∫_0^d σ(s(x)) dx)
//! C = ∫_0^d σ(s(x)) c(s(x)) exp(−∫_0^x σ(s(y)) dy) dx
//! ```
//!
//! composited front to back as `C_acc += T·C`, `T *= 1 − α`.
//!
//! # Algorithm ([`PreIntegratedTable::segment`])
//!
//! [EKE01] tabulates `(α, C)` over `(s_f, s_b)` for one fixed `d`; GigaVoxels' segment
//! lengths vary with tree level and with the clipped last step, so this table is instead
//! exact for *any* `d`:
//!
//! 1. **Pieces.** The table stores the TF's control points ("knots", completed with knots at
//!    0 and 1) so that between two consecutive knots `σ` and `c` are exactly linear in `s`.
//!    The segment `s_f → s_b` is split where it crosses knots; on each piece `σ` and `c` are
//!    linear in the distance `x` along the ray, so the optical depth `τ(x)` is a closed-form
//!    quadratic (a one-bin spike and a near-vertical step are therefore exact).
//! 2. **Colour by parts.** On a piece parametrised by `u ∈ [0,1]` with colour `c0 → c1`,
//!    `∫ c τ' e^{−τ} du = c0·Q + c1·(P − Q)` with `P = 1 − e^{−τ(1)}` (closed form) and
//!    `Q = ∫_0^1 (1 − e^{−τ(u)}) du`; both terms are non-negative and `P ≥ Q`, so there is no
//!    cancellation and `C ≤ α` channel-wise. `Q` is the only quadrature: a 5-point
//!    Gauss–Legendre rule on sub-pieces of optical depth ≤ 1 (the sub-piece ends are found by
//!    solving the quadratic `τ` in closed form), where its error is below 1e-9.
//! 3. **Early exit.** Once the transmittance inside the segment drops below 1e-12 the rest of
//!    the segment cannot contribute; opacity is `α = −expm1(−τ_total)` (exactly 0 for `σ = 0`,
//!    exactly 0 for `d = 0`, ≤ 1 and finite for any `d`).
//!
//! The diagonal `s_f == s_b` is the point sample `α = 1 − e^{−σ(s)d}`, `C = c(s)·α`, which is
//! also the limit of the general formula (no `0/0`: the split positions are only computed for
//! knots strictly between `s_f` and `s_b`, so a tiny `|s_b − s_f|` is harmless).
//!
//! **Cost per segment:** one O(1) bin lookup, then one piece per TF control point crossed
//! (at most the number of control points between `s_f` and `s_b`) plus one extra sub-piece
//! per unit of optical depth, capped near 28 by the early exit; each sub-piece costs 6
//! exponentials. Resolution does not affect accuracy, only the lookup: a bin holds the index
//! of the knot interval containing its left edge, so locating `s_f` scans only the knots
//! inside one bin.
//!
//! Inputs are sanitised: `s` is clamped to `[0,1]` (NaN → 0) *before* the linear segment is
//! formed; `d` NaN or ≤ 0 gives exactly zero, `d = ∞` is treated as `f32::MAX`. The table is
//! built in f64 and stored as f32 texels (like a GPU texture); `segment` does its arithmetic
//! in f64 on those f32 values (the WGSL twin does it in f32) so that no product `σ·d`
//! overflows.
//!
//! # Texel layout ([`PreIntegratedTable::texels`])
//!
//! One flat `[f32; 4]` buffer (an RGBA32F 1-D texture / storage buffer), `N` knots, `R` bins:
//!
//! ```text
//! texel 0                  header  [R, N, 0, 0]
//! texels 1 ..= R           bin i:  [j_i, 0, 0, 0]   j_i = knot interval containing s = i/R
//! texel 1 + R + 2k         knot k: [s_k, σ_k, Σ(s_k), 0]   Σ(s) = ∫_0^s σ (cumulative)
//! texel 2 + R + 2k         knot k: [r_k, g_k, b_k, 0]
//! ```
//!
//! Indices are stored as f32 (exact below 2^24). `Σ` is exact (trapezoid on linear pieces),
//! provided for consumers that only need an O(1) optical depth over long segments
//! (`τ ≈ d·(Σ(s_b) − Σ(s_f))/(s_b − s_f)`, subject to f32 cancellation for short ones);
//! `segment` itself does not use it.

/// One control point of a [`TransferFunction`].
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TfPoint {
    /// Scalar value in `[0,1]`.
    pub s: f32,
    /// Colour, each channel in `[0,1]` (not premultiplied).
    pub rgb: [f32; 3],
    /// Extinction per unit length, finite and `≥ 0`.
    pub sigma: f32,
}

/// A piecewise-linear transfer function over sorted control points with strictly increasing
/// `s`, clamped (constant) outside the first and last point.
///
/// A true step is not representable; use two points a tiny distance apart (e.g. `0.5` and
/// `0.5 + 1e-6`): the pre-integrated table is exact for such steep pieces.
///
/// Serialises as the bare list of points; deserialisation validates it.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(try_from = "Vec<TfPoint>", into = "Vec<TfPoint>")]
pub struct TransferFunction {
    points: Vec<TfPoint>,
}

/// Why a list of control points is not a valid [`TransferFunction`].
#[derive(Debug, thiserror::Error)]
pub enum TfError {
    #[error("transfer function has no control points")]
    Empty,
    #[error("transfer function point {index}: s = {s} is outside [0, 1]")]
    SOutOfRange { index: usize, s: f32 },
    #[error("transfer function point {index}: s = {s} is not greater than the previous point's s = {previous}; points must be sorted with distinct s")]
    NotIncreasing { index: usize, s: f32, previous: f32 },
    #[error("transfer function point {index}: sigma = {sigma} must be finite and >= 0")]
    BadSigma { index: usize, sigma: f32 },
    #[error("transfer function point {index}: rgb[{channel}] = {value} must be finite and >= 0")]
    BadColour { index: usize, channel: usize, value: f32 },
}

impl TransferFunction {
    /// Validates and wraps control points (sorted by strictly increasing `s ∈ [0,1]`,
    /// finite non-negative `sigma` and `rgb`).
    pub fn new(points: Vec<TfPoint>) -> Result<Self, TfError> {
        if points.is_empty() {
            return Err(TfError::Empty);
        }
        for (index, p) in points.iter().enumerate() {
            if !(0.0..=1.0).contains(&p.s) {
                return Err(TfError::SOutOfRange { index, s: p.s });
            }
            if index > 0 {
                let previous = points[index - 1].s;
                if p.s <= previous {
                    return Err(TfError::NotIncreasing { index, s: p.s, previous });
                }
            }
            if !(p.sigma.is_finite() && p.sigma >= 0.0) {
                return Err(TfError::BadSigma { index, sigma: p.sigma });
            }
            for (channel, &value) in p.rgb.iter().enumerate() {
                if !(value.is_finite() && value >= 0.0) {
                    return Err(TfError::BadColour { index, channel, value });
                }
            }
        }
        Ok(Self { points })
    }

    /// `(colour, sigma)` at `s`, linear between control points, clamped outside them;
    /// `s` is clamped to `[0,1]` and NaN reads as 0.
    pub fn eval(&self, s: f64) -> ([f64; 3], f64) {
        let s = sanitize_s(s);
        let p = &self.points;
        let first = &p[0];
        let last = &p[p.len() - 1];
        if s <= first.s as f64 {
            return (rgb64(first), first.sigma as f64);
        }
        if s >= last.s as f64 {
            return (rgb64(last), last.sigma as f64);
        }
        // First point with p.s > s; 1 ≤ hi ≤ len−1 here.
        let hi = p.partition_point(|q| (q.s as f64) <= s);
        let (a, b) = (&p[hi - 1], &p[hi]);
        let f = (s - a.s as f64) / (b.s as f64 - a.s as f64);
        let lerp = |x: f32, y: f32| x as f64 + (y as f64 - x as f64) * f;
        ([lerp(a.rgb[0], b.rgb[0]), lerp(a.rgb[1], b.rgb[1]), lerp(a.rgb[2], b.rgb[2])], lerp(a.sigma, b.sigma))
    }

    /// The validated control points.
    pub fn points(&self) -> &[TfPoint] {
        &self.points
    }

    /// A default transfer function for CT/MRI-style scans normalised to `s ∈ [0,1]`:
    /// a grey ramp (slightly warm in the upper half) that is fully transparent for
    /// `s ≤ 0.15` (air, background and acquisition noise), faint for soft tissue
    /// (`σ = 2` at `s = 0.4`) and increasingly bright and dense towards bone
    /// (`σ = 8` at 0.7, `σ = 16` at 1). `σ` is per unit length in the renderer's units
    /// (the volume's unit cube), so a full traversal of dense bone is nearly opaque.
    pub fn default_scan() -> Self {
        let p = |s: f32, rgb: [f32; 3], sigma: f32| TfPoint { s, rgb, sigma };
        Self::new(vec![
            p(0.0, [0.0, 0.0, 0.0], 0.0),
            p(0.15, [0.2, 0.2, 0.2], 0.0),
            p(0.4, [0.55, 0.52, 0.5], 2.0),
            p(0.7, [0.88, 0.85, 0.8], 8.0),
            p(1.0, [1.0, 1.0, 1.0], 16.0),
        ])
        .expect("default_scan control points are valid")
    }
}

impl TryFrom<Vec<TfPoint>> for TransferFunction {
    type Error = TfError;
    fn try_from(points: Vec<TfPoint>) -> Result<Self, TfError> {
        Self::new(points)
    }
}

impl From<TransferFunction> for Vec<TfPoint> {
    fn from(tf: TransferFunction) -> Self {
        tf.points
    }
}

fn rgb64(p: &TfPoint) -> [f64; 3] {
    [p.rgb[0] as f64, p.rgb[1] as f64, p.rgb[2] as f64]
}

fn sanitize_s(s: f64) -> f64 {
    if s.is_nan() { 0.0 } else { s.clamp(0.0, 1.0) }
}

/// Optical depth per sub-piece of the colour quadrature.
const SUB_DEPTH: f64 = 1.0;
/// Transmittance below which the rest of a segment is ignored.
const T_CUTOFF: f64 = 1e-12;
/// Safety cap on sub-pieces per piece (never reached: the early exit comes first).
const MAX_SUB: usize = 64;

/// 5-point Gauss–Legendre nodes and weights mapped to `[0,1]`.
const GL_X: [f64; 5] =
    [0.5 - 0.5 * 0.906_179_845_938_664, 0.5 - 0.5 * 0.538_469_310_105_683_1, 0.5, 0.5 + 0.5 * 0.538_469_310_105_683_1, 0.5 + 0.5 * 0.906_179_845_938_664];
const GL_W: [f64; 5] =
    [0.5 * 0.236_926_885_056_189_1, 0.5 * 0.478_628_670_499_366_5, 0.5 * 0.568_888_888_888_888_9, 0.5 * 0.478_628_670_499_366_5, 0.5 * 0.236_926_885_056_189_1];

/// Pre-integrated segment table for one [`TransferFunction`]; see the module docs for the
/// algorithm and the texel layout.
#[derive(Clone, Debug, PartialEq)]
pub struct PreIntegratedTable {
    resolution: u32,
    knot_s: Vec<f32>,
    knot_sigma: Vec<f32>,
    knot_rgb: Vec<[f32; 3]>,
    /// Per bin: index of the knot interval containing the bin's left edge.
    bin_start: Vec<u32>,
    texels: Vec<[f32; 4]>,
}

/// Segment accumulator: transmittance, optical depth and premultiplied colour so far.
struct Accum {
    t: f64,
    tau: f64,
    rgb: [f64; 3],
}

impl PreIntegratedTable {
    /// Builds the table (in f64, stored as f32). `resolution` is the number of lookup bins
    /// over `[0,1]` (0 is treated as 1); it bounds the knot scan, not the accuracy.
    pub fn build(tf: &TransferFunction, resolution: u32) -> Self {
        let resolution = resolution.max(1);
        let pts = tf.points();
        let mut knots: Vec<f32> = Vec::with_capacity(pts.len() + 2);
        if pts[0].s > 0.0 {
            knots.push(0.0);
        }
        knots.extend(pts.iter().map(|p| p.s));
        if pts[pts.len() - 1].s < 1.0 {
            knots.push(1.0);
        }
        let n = knots.len();
        let mut knot_sigma = Vec::with_capacity(n);
        let mut knot_rgb = Vec::with_capacity(n);
        let mut cumulative = Vec::with_capacity(n);
        let mut big_sigma = 0.0f64;
        for (k, &s) in knots.iter().enumerate() {
            let (c, sigma) = tf.eval(s as f64);
            if k > 0 {
                let prev = knots[k - 1] as f64;
                let prev_sigma = knot_sigma[k - 1] as f64;
                big_sigma += (s as f64 - prev) * 0.5 * (prev_sigma + sigma);
            }
            knot_sigma.push(sigma as f32);
            knot_rgb.push([c[0] as f32, c[1] as f32, c[2] as f32]);
            cumulative.push(big_sigma as f32);
        }
        let last_interval = n - 2;
        let bin_start: Vec<u32> = (0..resolution)
            .map(|i| {
                let edge = i as f64 / resolution as f64;
                let j = knots.partition_point(|&k| (k as f64) <= edge);
                (j.saturating_sub(1)).min(last_interval) as u32
            })
            .collect();

        let mut texels = Vec::with_capacity(1 + resolution as usize + 2 * n);
        texels.push([resolution as f32, n as f32, 0.0, 0.0]);
        texels.extend(bin_start.iter().map(|&j| [j as f32, 0.0, 0.0, 0.0]));
        for k in 0..n {
            texels.push([knots[k], knot_sigma[k], cumulative[k], 0.0]);
            let c = knot_rgb[k];
            texels.push([c[0], c[1], c[2], 0.0]);
        }
        Self { resolution, knot_s: knots, knot_sigma, knot_rgb, bin_start, texels }
    }

    /// Number of lookup bins over `[0,1]`.
    pub fn resolution(&self) -> u32 {
        self.resolution
    }

    /// Raw table texels in GPU upload order; layout in the module docs.
    pub fn texels(&self) -> &[[f32; 4]] {
        &self.texels
    }

    /// Index `j` of the knot interval `[s_j, s_{j+1}]` containing `s ∈ [0,1]`.
    fn interval(&self, s: f64) -> usize {
        let last = self.knot_s.len() - 2;
        let bin = ((s * self.resolution as f64) as usize).min(self.resolution as usize - 1);
        let mut j = self.bin_start[bin] as usize;
        while j < last && (self.knot_s[j + 1] as f64) <= s {
            j += 1;
        }
        while j > 0 && (self.knot_s[j] as f64) > s {
            j -= 1;
        }
        j
    }

    /// `(colour, sigma)` at `s` inside knot interval `j` (linear, fraction clamped).
    fn eval_in(&self, j: usize, s: f64) -> ([f64; 3], f64) {
        let (s0, s1) = (self.knot_s[j] as f64, self.knot_s[j + 1] as f64);
        let f = ((s - s0) / (s1 - s0)).clamp(0.0, 1.0);
        let lerp = |a: f32, b: f32| a as f64 + (b as f64 - a as f64) * f;
        let (c0, c1) = (self.knot_rgb[j], self.knot_rgb[j + 1]);
        ([lerp(c0[0], c1[0]), lerp(c0[1], c1[1]), lerp(c0[2], c1[2])], lerp(self.knot_sigma[j], self.knot_sigma[j + 1]))
    }

    /// Opacity and premultiplied colour of the linear segment `s_f → s_b` of length `d`
    /// (`d ≥ 0`), returned as `(rgb, alpha)`. Exact up to f32 storage for any `d`.
    pub fn segment(&self, s_f: f32, s_b: f32, d: f32) -> ([f32; 3], f32) {
        if d.is_nan() || d <= 0.0 {
            return ([0.0; 3], 0.0);
        }
        let d = d.min(f32::MAX) as f64;
        let sf = sanitize_s(s_f as f64);
        let sb = sanitize_s(s_b as f64);
        if sf == sb {
            let (c, sigma) = self.eval_in(self.interval(sf), sf);
            let alpha = -(-sigma * d).exp_m1();
            return ([(c[0] * alpha) as f32, (c[1] * alpha) as f32, (c[2] * alpha) as f32], alpha as f32);
        }
        let ds = sb - sf;
        let mut acc = Accum { t: 1.0, tau: 0.0, rgb: [0.0; 3] };
        let mut j = self.interval(sf);
        let mut s0 = sf;
        let mut t0 = 0.0f64;
        loop {
            // End of the piece inside interval j, in traversal order.
            let (s1, done) = if ds > 0.0 {
                let edge = self.knot_s[j + 1] as f64;
                if edge >= sb || j + 2 == self.knot_s.len() { (sb, true) } else { (edge, false) }
            } else {
                let edge = self.knot_s[j] as f64;
                if edge <= sb || j == 0 { (sb, true) } else { (edge, false) }
            };
            let t1 = if done { 1.0 } else { (s1 - sf) / ds };
            let length = d * (t1 - t0);
            if length > 0.0 {
                let (c0, sig0) = self.eval_in(j, s0);
                let (c1, sig1) = self.eval_in(j, s1);
                if !piece(&mut acc, length * sig0, length * sig1, c0, c1) {
                    break;
                }
            }
            if done {
                break;
            }
            s0 = s1;
            t0 = t1;
            if ds > 0.0 {
                j += 1;
            } else {
                j -= 1;
            }
        }
        let alpha = -(-acc.tau).exp_m1();
        ([acc.rgb[0] as f32, acc.rgb[1] as f32, acc.rgb[2] as f32], alpha as f32)
    }
}

/// Accumulates one piece on which `σ` and `c` are linear, parametrised by `u ∈ [0,1]`,
/// with optical-depth rates `a = L·σ(0)`, `b = L·σ(1)`. Returns false once the segment's
/// transmittance is below [`T_CUTOFF`].
fn piece(acc: &mut Accum, a: f64, b: f64, c0: [f64; 3], c1: [f64; 3]) -> bool {
    if a == 0.0 && b == 0.0 {
        return true;
    }
    let k = b - a; // τ(u) = a u + k u²/2, τ'(u) = a + k u
    let mut u0 = 0.0f64;
    for step in 0..MAX_SUB {
        let r0 = a + k * u0;
        let remaining = (1.0 - u0) * 0.5 * (r0 + b);
        let u1 = if remaining <= SUB_DEPTH || step + 1 == MAX_SUB {
            1.0
        } else {
            // Solve r0·Δ + k·Δ²/2 = SUB_DEPTH (stable root).
            let disc = (r0 * r0 + 2.0 * k * SUB_DEPTH).max(0.0);
            let delta = 2.0 * SUB_DEPTH / (r0 + disc.sqrt());
            let u1 = u0 + delta;
            if u1 > u0 && u1 < 1.0 { u1 } else { 1.0 }
        };
        let w = u1 - u0;
        let sa = w * r0;
        let sb = w * (a + k * u1);
        let tau = 0.5 * (sa + sb);
        if tau > 0.0 {
            let p = -(-tau).exp_m1();
            let mut q = 0.0;
            for (x, wt) in GL_X.iter().zip(GL_W) {
                q += wt * -(-(sa * x + 0.5 * (sb - sa) * x * x)).exp_m1();
            }
            let pq = (p - q).max(0.0);
            for ch in 0..3 {
                let ca = c0[ch] + (c1[ch] - c0[ch]) * u0;
                let cb = c0[ch] + (c1[ch] - c0[ch]) * u1;
                acc.rgb[ch] += acc.t * (ca * q + cb * pq);
            }
            acc.t *= (-tau).exp();
            acc.tau += tau;
            if acc.t < T_CUTOFF {
                return false;
            }
        }
        if u1 >= 1.0 {
            break;
        }
        u0 = u1;
    }
    true
}

/// The f64 ground truth of a segment, `(rgb, alpha)`, by fine adaptive quadrature of the
/// two integrals directly on [`TransferFunction::eval`] (no table). The ray is split where
/// `s(x)` crosses TF control points; on each piece the optical-depth integral of the linear
/// `σ` is evaluated exactly (trapezoid), and the colour integrand `σ·c·e^{−τ}` by recursive
/// bisection of a 5-point Gauss–Legendre rule to an absolute tolerance near 1e-13
/// (per-interval tolerance floored at 1e-17 absolute and 1e-13 relative, depth ≤ 60).
/// Inputs are sanitised exactly as in [`PreIntegratedTable::segment`].
pub fn segment_reference(tf: &TransferFunction, s_f: f64, s_b: f64, d: f64) -> ([f64; 3], f64) {
    if d.is_nan() || d <= 0.0 {
        return ([0.0; 3], 0.0);
    }
    let d = d.min(f32::MAX as f64);
    let sf = sanitize_s(s_f);
    let sb = sanitize_s(s_b);
    // Split positions x ∈ [0, d] where s(x) crosses a control point.
    let mut cuts = vec![0.0f64];
    let (lo, hi) = (sf.min(sb), sf.max(sb));
    let mut inner: Vec<f64> = tf.points().iter().map(|p| p.s as f64).filter(|&s| s > lo && s < hi).map(|s| d * (s - sf) / (sb - sf)).collect();
    inner.sort_by(f64::total_cmp);
    cuts.extend(inner);
    cuts.push(d);

    let s_at = |x: f64| sf + (sb - sf) * (x / d);
    let mut tau = 0.0f64;
    let mut rgb = [0.0f64; 3];
    for w in cuts.windows(2) {
        let (x0, x1) = (w[0], w[1]);
        if x1 <= x0 {
            continue;
        }
        let sig0 = tf.eval(s_at(x0)).1;
        let tau0 = tau;
        let integrand = |x: f64| -> [f64; 3] {
            let (c, sig) = tf.eval(s_at(x));
            let t = (-(tau0 + (x - x0) * 0.5 * (sig0 + sig))).exp();
            [sig * c[0] * t, sig * c[1] * t, sig * c[2] * t]
        };
        if tau0 < 745.0 {
            let parts = 8;
            for i in 0..parts {
                let a = x0 + (x1 - x0) * i as f64 / parts as f64;
                let b = x0 + (x1 - x0) * (i + 1) as f64 / parts as f64;
                let whole = gl5(&integrand, a, b);
                let r = adaptive(&integrand, a, b, whole, 1e-13 / parts as f64, 0);
                for ch in 0..3 {
                    rgb[ch] += r[ch];
                }
            }
        }
        let sig1 = tf.eval(s_at(x1)).1;
        tau += (x1 - x0) * 0.5 * (sig0 + sig1);
    }
    (rgb, -(-tau).exp_m1())
}

fn gl5(f: &impl Fn(f64) -> [f64; 3], a: f64, b: f64) -> [f64; 3] {
    let mut r = [0.0; 3];
    for (x, w) in GL_X.iter().zip(GL_W) {
        let v = f(a + (b - a) * x);
        for ch in 0..3 {
            r[ch] += w * (b - a) * v[ch];
        }
    }
    r
}

fn adaptive(f: &impl Fn(f64) -> [f64; 3], a: f64, b: f64, whole: [f64; 3], tol: f64, depth: u32) -> [f64; 3] {
    let m = 0.5 * (a + b);
    let left = gl5(f, a, m);
    let right = gl5(f, m, b);
    let mut err = 0.0f64;
    let mut sum = [0.0; 3];
    for ch in 0..3 {
        sum[ch] = left[ch] + right[ch];
        err = err.max((sum[ch] - whole[ch]).abs());
    }
    // The relative floor stops recursion driven by rounding noise (huge σ·d).
    let mag = sum.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    if err <= tol.max(1e-13 * mag) || depth >= 60 || !(m > a && m < b) {
        return sum;
    }
    let tol = (0.5 * tol).max(1e-17);
    let l = adaptive(f, a, m, left, tol, depth + 1);
    let r = adaptive(f, m, b, right, tol, depth + 1);
    [l[0] + r[0], l[1] + r[1], l[2] + r[2]]
}
