//! Signed distance field of a triangle mesh, robust for open meshes.
//!
//! A hypertexture producer (GigaVoxels, Crassin et al. 2009, §7 Example 3; hypertexture after
//! Perlin & Hoffert 1989) puts noise in a shell around a surface and needs its signed distance.
//!
//! * **Distance** is exact: a BVH over the triangles (median split of the centroids along the
//!   longest axis of the node's box, at most [`LEAF_SIZE`] triangles per leaf) is searched
//!   nearest-first, pruning subtrees whose box is no closer than the best triangle so far. The
//!   closest point on a triangle is Ericson's Voronoi-region method (*Real-Time Collision
//!   Detection*, 2005, §5.1.5); zero-area triangles fall back to their edges, so nothing is NaN.
//! * **Sign** comes from the generalised winding number (Jacobson, Kavan, Sorkine-Hornung,
//!   "Robust inside-outside segmentation using generalized winding numbers", SIGGRAPH 2013):
//!   w(p) = Σ Ω_t(p) / 4π, with the solid angle of each triangle from Van Oosterom & Strackee
//!   ("The solid angle of a plane triangle", IEEE TBME 1983) in its `atan2` form, which never
//!   divides by zero. For a closed, outward-oriented mesh w is 1 inside and 0 outside; for an
//!   open mesh it varies smoothly across the holes. It is accelerated as in Barill, Dickson,
//!   Schmidt, Levin, Jacobson, "Fast winding numbers for soups and clouds" (SIGGRAPH 2018):
//!   every node stores its area-weighted normal sum N, area-weighted centroid c and the radius
//!   r of a ball about c holding its triangles; when |c − p| > [`BETA`]·r the node contributes
//!   the dipole term (c − p)·N / (4π|c − p|³), otherwise it is opened; leaves are exact.
//! * **Policy**: inside ⇔ w ≥ 0.5; the signed distance is negative inside, 0 on the surface.
//!   For an open mesh the sign flips where w crosses 0.5 *away* from the surface (e.g. across a
//!   spout mouth): there the field jumps from +d to −d and is not 1-Lipschitz.
//! * **Non-finite queries** (NaN or ±∞ in any coordinate) give distance +∞ and winding number 0:
//!   a producer treats them as empty space.
//!
//! [`SdfGrid`] samples the field at cell centres of the unit cube and interpolates it
//! trilinearly in f32 (see [`SdfGrid::sample`] for the exact operation order).

use std::collections::HashMap;
use std::path::Path;
use std::sync::Mutex;

type V3 = [f64; 3];

/// Most triangles in a BVH leaf.
pub const LEAF_SIZE: usize = 4;
/// Far-field criterion of the fast winding number: dipole when |c − p| > BETA · radius. With the
/// dipole alone, BETA = 2 is within ~0.05 of the exact winding number on the bunny (enough for the
/// 0.5 threshold) and BETA = 4 within 0.01 at about 4× the cost; see [`MeshSdf::with_beta`].
pub const BETA: f64 = 2.0;

/// A triangle mesh: positions and 0-based vertex indices.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Mesh {
    pub positions: Vec<[f64; 3]>,
    pub triangles: Vec<[u32; 3]>,
}

/// What can go wrong reading an OBJ file. `path` is the name the caller gave; lines are 1-based.
#[derive(Debug, thiserror::Error)]
pub enum MeshError {
    #[error("{path}: cannot read the file: {source}")]
    Io { path: String, source: std::io::Error },
    #[error("{path}:{line}: {what}")]
    Parse { path: String, line: usize, what: String },
    #[error("{path}:{line}: vertex index {index} names none of the {count} vertices defined so far (1-based; negative counts back)")]
    BadIndex { path: String, line: usize, index: i64, count: usize },
    #[error("{path}: contains no triangles")]
    Empty { path: String },
    #[error("{path}:{line}: vertex coordinate is not finite")]
    NonFinite { path: String, line: usize },
}

/// Parses Wavefront OBJ text. `v x y z [w]` adds a vertex (w and further numbers ignored);
/// `f a b c …` adds a polygon, fan-triangulated, whose corners may be written `i`, `i/t`, `i//n`
/// or `i/t/n` with 1-based or negative (relative) `i`, which must name a vertex defined above.
/// Every other line (`vn`, `vt`, `o`, `g`, `s`, `usemtl`, `mtllib`, comments) is ignored.
/// `name` is used in error messages.
pub fn parse_obj(text: &str, name: &str) -> Result<Mesh, MeshError> {
    let mut mesh = Mesh::default();
    for (n, raw) in text.lines().enumerate() {
        let line = n + 1;
        let mut tokens = raw.split('#').next().unwrap_or("").split_whitespace();
        match tokens.next() {
            Some("v") => mesh.positions.push(parse_vertex(tokens, name, line)?),
            Some("f") => {
                let corners = parse_face(tokens, mesh.positions.len(), name, line)?;
                mesh.triangles.extend(corners.windows(2).skip(1).map(|w| [corners[0], w[0], w[1]]));
            }
            _ => {}
        }
    }
    if mesh.triangles.is_empty() {
        return Err(MeshError::Empty { path: name.to_string() });
    }
    Ok(mesh)
}

/// Reads and parses an OBJ file; errors name `path`.
pub fn load_obj(path: &Path) -> Result<Mesh, MeshError> {
    let name = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|source| MeshError::Io { path: name.clone(), source })?;
    parse_obj(&text, &name)
}

fn parse_error(name: &str, line: usize, what: String) -> MeshError {
    MeshError::Parse { path: name.to_string(), line, what }
}

fn parse_vertex<'a>(mut tokens: impl Iterator<Item = &'a str>, name: &str, line: usize) -> Result<V3, MeshError> {
    let mut v = [0.0; 3];
    for (axis, c) in v.iter_mut().enumerate() {
        let tok = tokens.next().ok_or_else(|| parse_error(name, line, format!("vertex needs 3 coordinates, found {axis}")))?;
        *c = tok.parse::<f64>().map_err(|_| parse_error(name, line, format!("bad vertex coordinate `{tok}`")))?;
        if !c.is_finite() {
            return Err(MeshError::NonFinite { path: name.to_string(), line });
        }
    }
    Ok(v)
}

fn parse_face<'a>(tokens: impl Iterator<Item = &'a str>, count: usize, name: &str, line: usize) -> Result<Vec<u32>, MeshError> {
    let corners = tokens.map(|t| parse_corner(t, count, name, line)).collect::<Result<Vec<_>, _>>()?;
    if corners.len() < 3 {
        let what = format!("face has {} vertices, needs at least 3", corners.len());
        return Err(parse_error(name, line, what));
    }
    Ok(corners)
}

/// Resolves one `i[/t[/n]]` face corner against the `count` vertices read so far.
fn parse_corner(token: &str, count: usize, name: &str, line: usize) -> Result<u32, MeshError> {
    let text = token.split('/').next().unwrap_or("");
    let index: i64 = text.parse().map_err(|_| parse_error(name, line, format!("bad face vertex index `{token}`")))?;
    let resolved = if index < 0 { count as i64 + index } else { index - 1 };
    match u32::try_from(resolved) {
        Ok(i) if (i as usize) < count => Ok(i),
        _ => Err(MeshError::BadIndex { path: name.to_string(), line, index, count }),
    }
}

impl Mesh {
    /// Axis-aligned bounds (min, max) of the positions; zeros for a mesh without positions.
    pub fn bounds(&self) -> ([f64; 3], [f64; 3]) {
        if self.positions.is_empty() {
            return ([0.0; 3], [0.0; 3]);
        }
        let start = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
        self.positions.iter().fold(start, |(lo, hi), p| (vmin(lo, *p), vmax(hi, *p)))
    }

    /// Edges used by exactly one triangle (0 for a closed mesh). Edges are keyed by vertex
    /// *index*, so coincident but unwelded vertices count as distinct.
    pub fn boundary_edges(&self) -> usize {
        let mut uses: HashMap<(u32, u32), u32> = HashMap::new();
        for t in &self.triangles {
            for (a, b) in [(t[0], t[1]), (t[1], t[2]), (t[2], t[0])] {
                if a != b {
                    *uses.entry((a.min(b), a.max(b))).or_insert(0) += 1;
                }
            }
        }
        uses.values().filter(|&&n| n == 1).count()
    }

    /// The map p ↦ s·p + t that [`Mesh::normalised`] applies, as (s, t).
    pub fn normalising_transform(&self, margin: f64) -> (f64, [f64; 3]) {
        let (lo, hi) = self.bounds();
        let side = (0..3).map(|a| hi[a] - lo[a]).fold(0.0, f64::max);
        let s = if side > 0.0 { (1.0 - 2.0 * margin) / side } else { 1.0 };
        (s, std::array::from_fn(|a| 0.5 - s * 0.5 * (lo[a] + hi[a])))
    }

    /// The same mesh uniformly scaled and translated so its bounding box is centred in the unit
    /// cube and its longest side is `1 - 2*margin`.
    pub fn normalised(&self, margin: f64) -> Mesh {
        let (s, t) = self.normalising_transform(margin);
        let positions = self.positions.iter().map(|p| std::array::from_fn(|a| s * p[a] + t[a])).collect();
        Mesh { positions, triangles: self.triangles.clone() }
    }
}

/// A BVH node over the contiguous triangle range `start..end`; its left child is the next
/// node, `right` is the right child's index (0 marks a leaf, since the root is never a child).
#[derive(Clone, Debug)]
struct Node {
    lo: V3,
    hi: V3,
    start: usize,
    end: usize,
    right: usize,
    /// Σ area · unit normal = Σ ½ (b − a) × (c − a).
    normal: V3,
    /// Area-weighted centroid (box centre when the area is zero).
    centre: V3,
    /// Radius of the ball about `centre` holding every vertex of the node.
    radius: f64,
}

/// Exact distance and fast winding-number queries on a triangle mesh.
#[derive(Clone, Debug)]
pub struct MeshSdf {
    nodes: Vec<Node>,
    /// Triangles in BVH order.
    tris: Vec<[V3; 3]>,
    beta: f64,
}

impl MeshSdf {
    /// Builds the BVH with the far-field criterion [`BETA`]. Triangles whose indices do not name
    /// a position are skipped.
    pub fn new(mesh: &Mesh) -> MeshSdf {
        MeshSdf::with_beta(mesh, BETA)
    }

    /// As [`MeshSdf::new`] with another far-field criterion: larger is more exact and slower;
    /// `f64::INFINITY` makes the winding number exact (Σ Ω_t / 4π over every triangle).
    pub fn with_beta(mesh: &Mesh, beta: f64) -> MeshSdf {
        let corner = |i: u32| mesh.positions.get(i as usize).copied();
        let mut tris: Vec<[V3; 3]> = mesh.triangles.iter().filter_map(|t| Some([corner(t[0])?, corner(t[1])?, corner(t[2])?])).collect();
        let mut nodes = Vec::with_capacity(2 * tris.len() / LEAF_SIZE + 1);
        if !tris.is_empty() {
            let len = tris.len();
            build_node(&mut nodes, &mut tris, 0, len);
        }
        MeshSdf { nodes, tris, beta }
    }

    /// Exact Euclidean distance to the nearest triangle (BVH nearest query with box-distance
    /// pruning; closest point on triangle per Ericson §5.1.5). +∞ for a non-finite `p` or a
    /// mesh without triangles.
    pub fn unsigned_distance(&self, p: [f64; 3]) -> f64 {
        if !is_finite(p) || self.nodes.is_empty() {
            return f64::INFINITY;
        }
        let mut best = f64::INFINITY;
        let mut stack = Vec::with_capacity(64);
        stack.push(0);
        while let Some(i) = stack.pop() {
            let node = &self.nodes[i];
            if box_distance2(node, p) >= best {
                continue;
            }
            if node.right == 0 {
                for t in &self.tris[node.start..node.end] {
                    best = best.min(triangle_distance2(p, t));
                }
                continue;
            }
            let (a, b) = (i + 1, node.right);
            let a_first = box_distance2(&self.nodes[a], p) <= box_distance2(&self.nodes[b], p);
            stack.extend(if a_first { [b, a] } else { [a, b] });
        }
        best.sqrt()
    }

    /// Generalised winding number (Jacobson et al. 2013), accelerated as in Barill et al. 2018
    /// with the dipole far field (see the module doc). 0 for a non-finite `p`.
    pub fn winding_number(&self, p: [f64; 3]) -> f64 {
        if !is_finite(p) || self.nodes.is_empty() {
            return 0.0;
        }
        let mut omega = 0.0;
        let mut stack = Vec::with_capacity(64);
        stack.push(0);
        while let Some(i) = stack.pop() {
            let node = &self.nodes[i];
            let d = sub(node.centre, p);
            let r = norm(d);
            if node.right == 0 {
                omega += self.tris[node.start..node.end].iter().map(|t| solid_angle(p, t)).sum::<f64>();
            } else if r > self.beta * node.radius {
                omega += dot(d, node.normal) / (r * r * r);
            } else {
                stack.extend([node.right, i + 1]);
            }
        }
        omega / (4.0 * std::f64::consts::PI)
    }

    /// Signed distance: inside ⇔ winding number ≥ 0.5, negative inside, exactly 0 on the
    /// surface, finite for every finite `p` (when the mesh has triangles), +∞ for a non-finite `p`.
    pub fn signed_distance(&self, p: [f64; 3]) -> f64 {
        let d = self.unsigned_distance(p);
        if d == 0.0 || !d.is_finite() || self.winding_number(p) < 0.5 { d } else { -d }
    }
}

/// Appends the node for `tris[start..end]` and, unless it is a leaf, its subtrees.
fn build_node(nodes: &mut Vec<Node>, tris: &mut [[V3; 3]], start: usize, end: usize) -> usize {
    let index = nodes.len();
    nodes.push(node_summary(&tris[start..end], start, end));
    if end - start > LEAF_SIZE {
        let side = sub(nodes[index].hi, nodes[index].lo);
        let axis = (0..3).fold(0, |best, a| if side[a] > side[best] { a } else { best });
        let mid = start + (end - start) / 2;
        let key = |t: &[V3; 3]| t[0][axis] + t[1][axis] + t[2][axis];
        tris[start..end].select_nth_unstable_by(mid - start, |a, b| key(a).total_cmp(&key(b)));
        build_node(nodes, tris, start, mid);
        nodes[index].right = build_node(nodes, tris, mid, end);
    }
    index
}

/// Bounds and far-field data (area-weighted normal sum, centroid, radius) of a triangle range.
fn node_summary(tris: &[[V3; 3]], start: usize, end: usize) -> Node {
    let (mut lo, mut hi) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
    let (mut normal, mut weighted, mut area) = ([0.0; 3], [0.0; 3], 0.0);
    for t in tris {
        t.iter().for_each(|v| (lo, hi) = (vmin(lo, *v), vmax(hi, *v)));
        let n = scale(cross(sub(t[1], t[0]), sub(t[2], t[0])), 0.5);
        let a = norm(n);
        normal = add(normal, n);
        weighted = add(weighted, scale(centroid(t), a));
        area += a;
    }
    let centre = if area > 0.0 { scale(weighted, 1.0 / area) } else { scale(add(lo, hi), 0.5) };
    let radius = tris.iter().flatten().map(|v| norm(sub(*v, centre))).fold(0.0, f64::max);
    Node { lo, hi, start, end, right: 0, normal, centre, radius }
}

/// Squared distance from `p` to the node's box (0 inside).
fn box_distance2(node: &Node, p: V3) -> f64 {
    (0..3).map(|a| (node.lo[a] - p[a]).max(p[a] - node.hi[a]).max(0.0).powi(2)).sum()
}

/// Squared distance from `p` to triangle `t` (Ericson §5.1.5, Voronoi regions of the corners,
/// edges and face); zero-area triangles use their edges.
fn triangle_distance2(p: V3, t: &[V3; 3]) -> f64 {
    let [a, b, c] = *t;
    let (ab, ac, ap) = (sub(b, a), sub(c, a), sub(p, a));
    let n = cross(ab, ac);
    if dot(n, n) <= f64::EPSILON * f64::EPSILON * dot(ab, ab) * dot(ac, ac) {
        return [(a, b), (b, c), (c, a)].iter().map(|&(u, v)| segment_distance2(p, u, v)).fold(f64::INFINITY, f64::min);
    }
    let (d1, d2) = (dot(ab, ap), dot(ac, ap));
    if d1 <= 0.0 && d2 <= 0.0 {
        return dist2(p, a);
    }
    let (d3, d4) = (dot(ab, sub(p, b)), dot(ac, sub(p, b)));
    if d3 >= 0.0 && d4 <= d3 {
        return dist2(p, b);
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        return dist2(p, add(a, scale(ab, d1 / (d1 - d3))));
    }
    let (d5, d6) = (dot(ab, sub(p, c)), dot(ac, sub(p, c)));
    if d6 >= 0.0 && d5 <= d6 {
        return dist2(p, c);
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        return dist2(p, add(a, scale(ac, d2 / (d2 - d6))));
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && d4 - d3 >= 0.0 && d5 - d6 >= 0.0 {
        return dist2(p, add(b, scale(sub(c, b), (d4 - d3) / ((d4 - d3) + (d5 - d6)))));
    }
    let denom = 1.0 / (va + vb + vc);
    dist2(p, add(a, add(scale(ab, vb * denom), scale(ac, vc * denom))))
}

/// Squared distance from `p` to segment `u v` (a point when u = v).
fn segment_distance2(p: V3, u: V3, v: V3) -> f64 {
    let (uv, up) = (sub(v, u), sub(p, u));
    let len2 = dot(uv, uv);
    let s = if len2 > 0.0 { (dot(up, uv) / len2).clamp(0.0, 1.0) } else { 0.0 };
    dist2(p, add(u, scale(uv, s)))
}

/// Signed solid angle of triangle `t` seen from `p` (Van Oosterom & Strackee 1983), in
/// (−2π, 2π]; positive when `p` is behind the triangle's counter-clockwise face.
fn solid_angle(p: V3, t: &[V3; 3]) -> f64 {
    let (a, b, c) = (sub(t[0], p), sub(t[1], p), sub(t[2], p));
    let (la, lb, lc) = (norm(a), norm(b), norm(c));
    let num = dot(a, cross(b, c));
    let den = la * lb * lc + dot(a, b) * lc + dot(a, c) * lb + dot(b, c) * la;
    2.0 * num.atan2(den)
}

/// A signed distance grid over the unit cube, sampled at cell centres: value (i, j, k) is the
/// field at ((i + 0.5)/res, (j + 0.5)/res, (k + 0.5)/res), stored at index (k·res + j)·res + i.
#[derive(Clone, Debug, PartialEq)]
pub struct SdfGrid {
    pub res: u32,
    pub values: Vec<f32>,
    /// A bound on `|∇sample|` inside the unit cube, measured at build: `√3 ·` the largest
    /// difference of neighbouring samples per cell (at least 1), rounded up. √3 for a
    /// 1-Lipschitz field (closed meshes); larger where an open mesh's sign flips off the
    /// surface (the teapot's spout mouth), so a producer's empty/constant proofs stay sound.
    pub lipschitz: f32,
}

impl SdfGrid {
    /// A grid of `res^3` samples at the cell centres (x fastest), with its gradient bound
    /// measured as [`SdfGrid::build`] does.
    pub fn from_values(res: u32, values: Vec<f32>) -> SdfGrid {
        let res = res.max(1);
        assert_eq!(values.len(), (res as usize).pow(3), "res^3 samples");
        let lipschitz = neighbour_slope(&values, res as usize).max(1.0) * 1.732_051 * (1.0 + 1e-5);
        SdfGrid { res, values, lipschitz: lipschitz as f32 }
    }

    /// Samples `sdf` at the res³ cell centres (`res` 0 is taken as 1), in parallel with
    /// `std::thread::scope`: `available_parallelism` workers take z-slices from a shared queue.
    pub fn build(sdf: &MeshSdf, res: u32) -> SdfGrid {
        let res = res.max(1);
        let n = res as usize;
        let mut values = vec![0.0f32; n * n * n];
        let workers = std::thread::available_parallelism().map_or(1, |t| t.get()).min(n);
        let queue = Mutex::new(values.chunks_mut(n * n).enumerate());
        std::thread::scope(|scope| {
            for _ in 0..workers {
                scope.spawn(|| fill_slices(sdf, res, &queue));
            }
        });
        let lipschitz = neighbour_slope(&values, n).max(1.0) * 1.732_051 * (1.0 + 1e-5);
        SdfGrid { res, values, lipschitz: lipschitz as f32 }
    }

    /// Trilinear interpolation, in f32, of the cell-centre samples, plus the distance from `p`
    /// to the unit cube. Non-finite `p` (or values.len() ≠ res³) gives +∞. The exact order,
    /// with every step one IEEE f32 operation rounded to nearest and nothing fused:
    /// 1. `x = p as f32` per axis; `r = res as f32`.
    /// 2. per axis: `g = x*r; g = g - 0.5; g = min(max(g, 0.0), r - 1.0)`;
    ///    `i0 = min(floor(g) as integer, res - 2)` (0 when res = 1), `i1 = min(i0 + 1, res - 1)`,
    ///    `t = g - (i0 as f32)`.
    /// 3. `lerp(a, b, t) = ((1.0 - t) * a) + (t * b)` (exact at t = 0 and t = 1), applied along x
    ///    to the corner pairs (j, k) = (0,0), (1,0), (0,1), (1,1) giving c00 c10 c01 c11, then
    ///    `c0 = lerp(c00, c10, ty)`, `c1 = lerp(c01, c11, ty)`, `v = lerp(c0, c1, tz)`.
    /// 4. per axis `o = max(max(-x, x - 1.0), 0.0)`; `d = sqrt((ox*ox + oy*oy) + oz*oz)`.
    /// 5. result `v + d`.
    ///
    /// At a cell centre `t` is 0 or 1, so the stored value comes back bitwise, whenever
    /// `((i + 0.5)/res) as f32 * r - 0.5` is exactly i: true for every power-of-two res and 48.
    pub fn sample(&self, p: [f64; 3]) -> f32 {
        if !is_finite(p) {
            return f32::INFINITY;
        }
        self.sample_f32(p.map(|c| c as f32))
    }

    /// [`Self::sample`] from step 2 on, at an f32 point (the bricks' path).
    pub fn sample_f32(&self, x: [f32; 3]) -> f32 {
        let n = self.res as usize;
        let expected = n.checked_mul(n).and_then(|m| m.checked_mul(n));
        if !x.iter().all(|c| c.is_finite()) || n == 0 || expected != Some(self.values.len()) {
            return f32::INFINITY;
        }
        let cells: [(usize, usize, f32); 3] = std::array::from_fn(|a| lattice_coordinate(x[a], n));
        let ([i0, j0, k0], [i1, j1, k1]) = (cells.map(|c| c.0), cells.map(|c| c.1));
        let [tx, ty, tz] = cells.map(|c| c.2);
        let v = |i: usize, j: usize, k: usize| self.values[(k * n + j) * n + i];
        let c00 = lerp(v(i0, j0, k0), v(i1, j0, k0), tx);
        let c10 = lerp(v(i0, j1, k0), v(i1, j1, k0), tx);
        let c01 = lerp(v(i0, j0, k1), v(i1, j0, k1), tx);
        let c11 = lerp(v(i0, j1, k1), v(i1, j1, k1), tx);
        let inner = lerp(lerp(c00, c10, ty), lerp(c01, c11, ty), tz);
        let o = x.map(|c| (-c).max(c - 1.0).max(0.0));
        inner + ((o[0] * o[0] + o[1] * o[1]) + o[2] * o[2]).sqrt()
    }
}

/// Largest |difference| of neighbouring samples along an axis, in cells (slope per cell width).
fn neighbour_slope(values: &[f32], n: usize) -> f64 {
    let h = 1.0 / n as f64;
    let mut worst = 0f64;
    for k in 0..n {
        for j in 0..n {
            for i in 0..n {
                let v = values[(k * n + j) * n + i] as f64;
                for (di, dj, dk) in [(1, 0, 0), (0, 1, 0), (0, 0, 1)] {
                    let (a, b, c) = (i + di, j + dj, k + dk);
                    if a < n && b < n && c < n {
                        worst = worst.max((values[(c * n + b) * n + a] as f64 - v).abs() / h);
                    }
                }
            }
        }
    }
    worst
}

/// Fills z-slices taken from `queue` until it is empty.
fn fill_slices<'a>(sdf: &MeshSdf, res: u32, queue: &Mutex<impl Iterator<Item = (usize, &'a mut [f32])>>) {
    loop {
        let next = queue.lock().unwrap_or_else(|poisoned| poisoned.into_inner()).next();
        let Some((k, slice)) = next else { return };
        let centre = |i: usize| (i as f64 + 0.5) / res as f64;
        for (index, value) in slice.iter_mut().enumerate() {
            let (i, j) = (index % res as usize, index / res as usize);
            *value = sdf.signed_distance([centre(i), centre(j), centre(k)]) as f32;
        }
    }
}

/// Step 2 of [`SdfGrid::sample`] for one axis: (i0, i1, t).
fn lattice_coordinate(x: f32, n: usize) -> (usize, usize, f32) {
    let r = n as f32;
    let g = (x * r - 0.5).max(0.0).min(r - 1.0);
    let i0 = (g.floor() as usize).min(n.saturating_sub(2));
    (i0, (i0 + 1).min(n - 1), g - i0 as f32)
}

/// `((1 - t)·a) + (t·b)`, evaluated in that order.
fn lerp(a: f32, b: f32, t: f32) -> f32 {
    (1.0 - t) * a + t * b
}

fn is_finite(p: V3) -> bool {
    p.iter().all(|c| c.is_finite())
}
fn add(a: V3, b: V3) -> V3 {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}
fn sub(a: V3, b: V3) -> V3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
fn scale(a: V3, s: f64) -> V3 {
    [a[0] * s, a[1] * s, a[2] * s]
}
fn dot(a: V3, b: V3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
fn cross(a: V3, b: V3) -> V3 {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}
fn norm(a: V3) -> f64 {
    dot(a, a).sqrt()
}
fn dist2(a: V3, b: V3) -> f64 {
    dot(sub(a, b), sub(a, b))
}
fn vmin(a: V3, b: V3) -> V3 {
    std::array::from_fn(|i| a[i].min(b[i]))
}
fn vmax(a: V3, b: V3) -> V3 {
    std::array::from_fn(|i| a[i].max(b[i]))
}
fn centroid(t: &[V3; 3]) -> V3 {
    scale(add(add(t[0], t[1]), t[2]), 1.0 / 3.0)
}
