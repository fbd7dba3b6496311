//! Tests of `mesh_sdf` on hand-made meshes and on the real bunny (closed) and teapot (open).

use gigavoxels::production::mesh_sdf::{Mesh, MeshError, MeshSdf, SdfGrid, load_obj, parse_obj};
use std::path::Path;
use std::sync::OnceLock;

const BUNNY: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/assets/meshes/bunny.obj");
const TEAPOT: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/assets/meshes/teapot.obj");
const MARGIN: f64 = 0.1;

/// SplitMix64: a small deterministic generator.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }
    fn point(&mut self, lo: f64, hi: f64) -> [f64; 3] {
        std::array::from_fn(|_| lo + (hi - lo) * self.next())
    }
}

struct Fixture {
    mesh: Mesh,
    sdf: MeshSdf,
    grid: SdfGrid,
}

fn fixture(path: &str, res: u32) -> Fixture {
    let mesh = load_obj(Path::new(path)).expect("test mesh loads").normalised(MARGIN);
    let sdf = MeshSdf::new(&mesh);
    let grid = SdfGrid::build(&sdf, res);
    Fixture { mesh, sdf, grid }
}
fn bunny() -> &'static Fixture {
    static F: OnceLock<Fixture> = OnceLock::new();
    F.get_or_init(|| fixture(BUNNY, 32))
}
fn teapot() -> &'static Fixture {
    static F: OnceLock<Fixture> = OnceLock::new();
    F.get_or_init(|| fixture(TEAPOT, 48))
}

fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    (0..3).map(|i| (a[i] - b[i]).powi(2)).sum::<f64>().sqrt()
}
fn corners(mesh: &Mesh, t: [u32; 3]) -> [[f64; 3]; 3] {
    t.map(|i| mesh.positions[i as usize])
}
fn mix(a: [f64; 3], b: [f64; 3], s: f64) -> [f64; 3] {
    std::array::from_fn(|i| a[i] + s * (b[i] - a[i]))
}

/// Axis-aligned unit cube [0,1]³ as 12 outward-facing triangles.
fn unit_cube() -> Mesh {
    let positions = (0..8).map(|i| [(i & 1) as f64, (i >> 1 & 1) as f64, (i >> 2 & 1) as f64]).collect();
    let quads = [[0, 2, 3, 1], [4, 5, 7, 6], [0, 1, 5, 4], [2, 6, 7, 3], [0, 4, 6, 2], [1, 3, 7, 5]];
    let triangles = quads.iter().flat_map(|q| [[q[0], q[1], q[2]], [q[0], q[2], q[3]]]).collect();
    Mesh { positions, triangles }
}

/// Brute-force distance: the minimum over all triangles of the distance to a 1-triangle BVH.
fn brute_distance(mesh: &Mesh, p: [f64; 3]) -> f64 {
    let single = |t: &[u32; 3]| MeshSdf::new(&Mesh { positions: corners(mesh, *t).to_vec(), triangles: vec![[0, 1, 2]] });
    mesh.triangles.iter().map(|t| single(t).unsigned_distance(p)).fold(f64::INFINITY, f64::min)
}

/// Möller–Trumbore crossing count of the ray p + s·e_axis (s > 0) with the mesh, mod 2.
fn ray_parity_inside(mesh: &Mesh, p: [f64; 3], axis: usize) -> bool {
    let mut dir = [0.0; 3];
    dir[axis] = 1.0;
    let sub = |a: [f64; 3], b: [f64; 3]| [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
    let cross = |a: [f64; 3], b: [f64; 3]| [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]];
    let dot = |a: [f64; 3], b: [f64; 3]| a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
    let hits = mesh.triangles.iter().filter(|t| {
        let [a, b, c] = corners(mesh, **t);
        let (e1, e2) = (sub(b, a), sub(c, a));
        let h = cross(dir, e2);
        let det = dot(e1, h);
        if det.abs() < 1e-300 {
            return false;
        }
        let s = sub(p, a);
        let u = dot(s, h) / det;
        let q = cross(s, e1);
        let v = dot(dir, q) / det;
        u >= 0.0 && v >= 0.0 && u + v <= 1.0 && dot(e2, q) / det > 0.0
    });
    hits.count() % 2 == 1
}

// ---------------------------------------------------------------- OBJ parsing

#[test]
fn real_meshes_have_the_documented_counts() {
    let bunny = load_obj(Path::new(BUNNY)).unwrap();
    assert_eq!((bunny.positions.len(), bunny.triangles.len(), bunny.boundary_edges()), (1839, 3674, 0));
    let teapot = load_obj(Path::new(TEAPOT)).unwrap();
    assert_eq!((teapot.positions.len(), teapot.triangles.len(), teapot.boundary_edges()), (792, 992, 528));
}

fn parse_err(text: &str) -> MeshError {
    parse_obj(text, "bad.obj").expect_err("input is malformed")
}

#[test]
fn malformed_obj_gives_the_right_error_and_line() {
    let tri = "v 0 0 0\nv 1 0 0\nv 0 1 0\n";
    assert!(matches!(parse_err("v 0 0 0\nv 1 0.5e x\n"), MeshError::Parse { line: 2, .. }));
    assert!(matches!(parse_err("v 0 0\n"), MeshError::Parse { line: 1, .. }));
    assert!(matches!(parse_err(&format!("{tri}f 0 1 2\n")), MeshError::BadIndex { line: 4, index: 0, .. }));
    assert!(matches!(parse_err(&format!("{tri}# c\nf 1 2 4\n")), MeshError::BadIndex { line: 5, index: 4, .. }));
    assert!(matches!(parse_err(&format!("{tri}f -4 -2 -1\n")), MeshError::BadIndex { line: 4, index: -4, .. }));
    assert!(matches!(parse_err(&format!("{tri}f 1 2\n")), MeshError::Parse { line: 4, .. }));
    assert!(matches!(parse_err(&format!("{tri}f 1 x 3\n")), MeshError::Parse { line: 4, .. }));
    assert!(matches!(parse_err("v 0 0 nan\n"), MeshError::NonFinite { line: 1, .. }));
    assert!(matches!(parse_err(""), MeshError::Empty { .. }));
    assert!(matches!(parse_err(tri), MeshError::Empty { .. }));
    let message = parse_err(&format!("{tri}f 1 2 9\n")).to_string();
    assert!(message.starts_with("bad.obj:4:") && message.contains('9'), "{message}");
    let missing = load_obj(Path::new("/nonexistent/x.obj")).expect_err("no such file");
    assert!(matches!(&missing, MeshError::Io { path, .. } if path == "/nonexistent/x.obj"), "{missing}");
}

/// A generated OBJ file with the mesh it must parse to.
struct ObjCase {
    lines: Vec<String>,
    positions: Vec<[f64; 3]>,
    triangles: Vec<[u32; 3]>,
}

impl Rng {
    fn below(&mut self, n: usize) -> usize {
        ((self.next() * n as f64) as usize).min(n - 1)
    }
    fn pick<'a>(&mut self, items: &[&'a str]) -> &'a str {
        items[self.below(items.len())]
    }
}

/// Structurally valid OBJ: 3–24 vertices (`v x y z [w]`, coordinates printed so they parse back
/// exactly) interleaved with 1+ faces of 3–6 corners naming only vertices defined above, in every
/// corner form (`i`, `-k`, `i/t`, `i//n`, `i/t/n`), among the lines the parser ignores.
fn valid_obj(rng: &mut Rng) -> ObjCase {
    let ignored = ["vn 0 0 1", "vt 0.5 0.25", "o part", "g group", "s off", "usemtl m", "mtllib m.mtl", "# a comment", "", "  \t "];
    let target = 3 + rng.below(22);
    let mut case = ObjCase { lines: Vec::new(), positions: Vec::new(), triangles: Vec::new() };
    while case.positions.len() < target || case.triangles.is_empty() {
        let count = case.positions.len();
        let r = rng.next();
        if r < 0.15 {
            case.lines.push(rng.pick(&ignored).to_string());
        } else if count < 3 || (r < 0.6 && count < target) {
            let p = rng.point(-10.0, 10.0).map(|c| if rng.next() < 0.2 { c.round() } else { c });
            let coord = |rng: &mut Rng, c: f64| if rng.next() < 0.3 { format!("{c:e}") } else { format!("{c}") };
            let (x, y, z) = (coord(rng, p[0]), coord(rng, p[1]), coord(rng, p[2]));
            let w = if rng.next() < 0.2 { " 1.0" } else { "" };
            let sep = rng.pick(&[" ", "  ", "\t"]);
            let tail = rng.pick(&["", "", " # vertex"]);
            case.lines.push(format!("v{sep}{x}{sep}{y}{sep}{z}{w}{tail}"));
            case.positions.push(p);
        } else {
            let corners: Vec<u32> = (0..3 + rng.below(4)).map(|_| rng.below(count) as u32).collect();
            let text: Vec<String> = corners
                .iter()
                .map(|&i| {
                    let index = if rng.next() < 0.3 { format!("-{}", count - i as usize) } else { format!("{}", i + 1) };
                    format!("{index}{}", rng.pick(&["", "/1", "//1", "/1/1"]))
                })
                .collect();
            case.lines.push(format!("f {}", text.join(" ")));
            case.triangles.extend(corners.windows(2).skip(1).map(|w| [corners[0], w[0], w[1]]));
        }
    }
    case
}

/// The OBJ text of `lines`, with `\n` or `\r\n` line ends.
fn obj_text(lines: &[String], rng: &mut Rng) -> String {
    let end = rng.pick(&["\n", "\r\n"]);
    lines.iter().map(|l| format!("{l}{end}")).collect()
}

/// A valid case with one defective line inserted: it must fail at that line with this error.
fn defective_obj(rng: &mut Rng) -> (String, usize, fn(&MeshError) -> bool) {
    let case = valid_obj(rng);
    let at = rng.below(case.lines.len() + 1);
    let count = case.lines[..at].iter().filter(|l| l.starts_with('v') && !l.starts_with("vn") && !l.starts_with("vt")).count();
    let (line, check): (String, fn(&MeshError) -> bool) = match rng.below(7) {
        0 => ("v 1 2 x".into(), |e| matches!(e, MeshError::Parse { .. })),
        1 => ("v 1 2".into(), |e| matches!(e, MeshError::Parse { .. })),
        2 => ((if count >= 2 { "f 1 -1" } else { "f" }).into(), |e| matches!(e, MeshError::Parse { .. })),
        3 => (format!("v 1 {} 2", rng.pick(&["nan", "inf", "1e400", "-inf"])), |e| matches!(e, MeshError::NonFinite { .. })),
        4 => (format!("f 1 1 {}", count + 1), |e| matches!(e, MeshError::BadIndex { .. })),
        5 => ("f 0 1 1".into(), |e| matches!(e, MeshError::BadIndex { index: 0, .. })),
        _ => (format!("f -{} -1 -1", count + 1), |e| matches!(e, MeshError::BadIndex { .. })),
    };
    let mut lines = case.lines;
    lines.insert(at, line);
    (obj_text(&lines, rng), at + 1, check)
}

/// A third of the inputs are valid OBJ and must parse to exactly the generated mesh (a parser
/// that always errors fails here); a third carry one defect and must give that error at its line;
/// a third are token soup, which must not panic and, where it parses, name defined vertices only.
#[test]
fn parser_reads_valid_obj_and_rejects_malformed_without_panicking() {
    let pieces = ["v", "f", "vt", "1", "-1", "0", "2/", "/3", "1//2", "-9999999999999999999", "1e400", "nan", "#", " ", "\t", "\n", "é", "\r\n"];
    let mut rng = Rng(11);
    let (mut parsed, mut soup_parsed, mut total) = (0, 0, 0);
    for i in 0..3000 {
        total += 1;
        match i % 3 {
            0 => {
                let case = valid_obj(&mut rng);
                let text = obj_text(&case.lines, &mut rng);
                let mesh = parse_obj(&text, "gen.obj").unwrap_or_else(|e| panic!("valid OBJ rejected: {e}\n{text}"));
                assert_eq!(mesh.positions, case.positions, "{text}");
                assert_eq!(mesh.triangles, case.triangles, "{text}");
                parsed += 1;
            }
            1 => {
                let (text, line, check) = defective_obj(&mut rng);
                let e = parse_obj(&text, "bad.obj").expect_err(&text);
                let at = match &e {
                    MeshError::Parse { line, .. } | MeshError::BadIndex { line, .. } | MeshError::NonFinite { line, .. } => *line,
                    _ => 0,
                };
                assert!(check(&e) && at == line, "expected the error at line {line}, got {e}\n{text}");
            }
            _ => {
                let text: String = (0..40).map(|_| rng.pick(&pieces)).collect::<Vec<_>>().join(" ");
                if let Ok(mesh) = parse_obj(&text, "fuzz.obj") {
                    assert!(mesh.triangles.iter().flatten().all(|&i| (i as usize) < mesh.positions.len()));
                    soup_parsed += 1;
                    parsed += 1;
                }
            }
        }
    }
    assert!(3 * parsed >= total, "only {parsed} of {total} inputs parsed ({soup_parsed} of them soup)");
}

#[test]
fn obj_face_forms_negative_indices_and_polygons() {
    let text = "# c\nmtllib m.mtl\no x\nv 0 0 0 1\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0 0\nvn 0 0 1\ns off\ng g\nusemtl m\n\n\
                f 1/1/1 2/1/1 3/1/1 4/1/1\nf -4//1 -3//1 -1//1\nf 1/1 3/1 4/1 # tail\nv 2 2 2\nf -1 1 2 3 4\n";
    let mesh = parse_obj(text, "forms.obj").unwrap();
    assert_eq!(mesh.positions.len(), 5);
    assert_eq!(mesh.positions[0], [0.0, 0.0, 0.0]);
    let expected = [[0, 1, 2], [0, 2, 3], [0, 1, 3], [0, 2, 3], [4, 0, 1], [4, 1, 2], [4, 2, 3]];
    assert_eq!(mesh.triangles, expected);
}

#[test]
fn normalised_mesh_is_centred_in_the_unit_cube() {
    let (lo, hi) = bunny().mesh.bounds();
    let longest = (0..3).map(|a| hi[a] - lo[a]).fold(0.0, f64::max);
    assert!((longest - (1.0 - 2.0 * MARGIN)).abs() < 1e-12);
    (0..3).for_each(|a| assert!((lo[a] + hi[a] - 1.0).abs() < 1e-12));
}

// ---------------------------------------------------------------- distance

#[test]
fn bvh_distance_equals_brute_force() {
    let f = bunny();
    let mut rng = Rng(1);
    for _ in 0..2000 {
        let p = rng.point(-0.1, 1.1);
        let (fast, slow) = (f.sdf.unsigned_distance(p), brute_distance(&f.mesh, p));
        assert!((fast - slow).abs() <= 1e-12, "{p:?}: bvh {fast} brute {slow}");
    }
}

#[test]
fn distance_vanishes_on_the_surface() {
    for f in [bunny(), teapot()] {
        for t in f.mesh.triangles.iter().step_by(7) {
            let [a, b, c] = corners(&f.mesh, *t);
            let centroid = std::array::from_fn(|i| (a[i] + b[i] + c[i]) / 3.0);
            for p in [a, mix(a, b, 0.5), centroid] {
                assert!(f.sdf.unsigned_distance(p) < 1e-12, "{p:?}");
                let sd = f.sdf.signed_distance(p);
                assert!(sd.abs() < 1e-9, "{p:?}: {sd}");
            }
        }
    }
}

#[test]
fn single_triangle_matches_closed_forms() {
    let mesh = Mesh { positions: vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]], triangles: vec![[0, 1, 2]] };
    let sdf = MeshSdf::new(&mesh);
    let cases = [
        ([0.25, 0.25, 0.7], 0.7),                 // face
        ([0.25, 0.25, -2.0], 2.0),                // face, other side
        ([-1.0, -1.0, 0.0], 2f64.sqrt()),         // vertex a
        ([3.0, -1.0, 1.0], 6f64.sqrt()),          // vertex b: (2, -1, 1)
        ([0.5, -2.0, 3.0], 13f64.sqrt()),         // edge ab
        ([-0.5, 0.3, 0.0], 0.5),                  // edge ac
        ([2.0, 2.0, 0.0], 1.5 * 2f64.sqrt()),     // edge bc
        ([1.0, 1.0, 1.0], (0.5f64 + 1.0).sqrt()), // edge bc, off plane
    ];
    for (p, d) in cases {
        assert!((sdf.unsigned_distance(p) - d).abs() < 1e-12, "{p:?}");
    }
}

#[test]
fn unit_cube_distance_matches_closed_form() {
    let sdf = MeshSdf::new(&unit_cube());
    let mut rng = Rng(2);
    for _ in 0..2000 {
        let p = rng.point(-1.0, 2.0);
        let inside = p.iter().all(|&c| c > 0.0 && c < 1.0);
        let expected = if inside { -p.iter().map(|&c| c.min(1.0 - c)).fold(f64::INFINITY, f64::min) } else { dist(p, p.map(|c| c.clamp(0.0, 1.0))) };
        assert!((sdf.signed_distance(p) - expected).abs() < 1e-12, "{p:?}");
    }
}

// ---------------------------------------------------------------- winding number

#[test]
fn unit_cube_winding_is_one_inside_zero_outside() {
    let (sdf, exact) = (MeshSdf::new(&unit_cube()), MeshSdf::with_beta(&unit_cube(), f64::INFINITY));
    let mut rng = Rng(3);
    let (mut checked_in, mut checked_out) = (0, 0);
    for n in 0..2000 {
        let p = if n % 4 == 0 { rng.point(0.0, 1.0) } else { rng.point(-3.0, 4.0) };
        let expected = if p.iter().all(|&c| c > 0.0 && c < 1.0) { 1.0 } else { 0.0 };
        if p.iter().any(|&c| c.abs() < 1e-6 || (c - 1.0).abs() < 1e-6) {
            continue;
        }
        assert!((exact.winding_number(p) - expected).abs() < 1e-9, "{p:?}");
        assert!((sdf.winding_number(p) - expected).abs() < 1e-9, "{p:?}: fast {}", sdf.winding_number(p));
        if expected == 1.0 { checked_in += 1 } else { checked_out += 1 }
    }
    assert!(checked_in > 400 && checked_out > 1000);
}

/// Largest |fast − exact| winding number of `sdf` at 1000 random points around the bunny.
fn worst_winding_error(sdf: &MeshSdf) -> f64 {
    let mut rng = Rng(4);
    let exact = MeshSdf::with_beta(&bunny().mesh, f64::INFINITY);
    (0..1000).map(|_| rng.point(-0.2, 1.2)).map(|p| (sdf.winding_number(p) - exact.winding_number(p)).abs()).fold(0.0, f64::max)
}

#[test]
fn fast_winding_matches_exact_on_the_bunny() {
    // The dipole-only far field at BETA = 2 errs most deep inside, where every node is "just far
    // enough": measured 4.7e-2 here (5.0e-2 over 20,000 points), harmless for the 0.5 threshold.
    let default = worst_winding_error(&bunny().sdf);
    let tight = worst_winding_error(&MeshSdf::with_beta(&bunny().mesh, 4.0));
    eprintln!("bunny: max |fast - exact| winding number over 1000 points: {default:.3e} (BETA 2), {tight:.3e} (BETA 4)");
    assert!(default < 6e-2, "{default}");
    assert!(tight < 1e-2, "{tight}");
}

#[test]
fn bunny_winding_sign_matches_ray_parity() {
    let f = bunny();
    let mut rng = Rng(5);
    let (mut tested, mut inside) = (0, 0);
    while tested < 1000 {
        let p = rng.point(0.05, 0.95);
        if f.sdf.unsigned_distance(p) < 1e-3 {
            continue;
        }
        let votes = (0..3).filter(|&axis| ray_parity_inside(&f.mesh, p, axis)).count();
        let by_winding = f.sdf.winding_number(p) >= 0.5;
        assert_eq!(by_winding, votes >= 2, "{p:?}: winding {}", f.sdf.winding_number(p));
        assert_eq!(by_winding, f.sdf.signed_distance(p) < 0.0);
        tested += 1;
        inside += by_winding as usize;
    }
    assert!(inside > 100, "only {inside} inside points");
}

// ---------------------------------------------------------------- open mesh policy (teapot)

#[test]
fn teapot_grid_is_finite_and_positive_outside() {
    let f = teapot();
    assert!(f.grid.values.iter().all(|v| v.is_finite()));
    let n = 48usize;
    for (i, j, k) in (0..8).map(|c| ((c & 1) * (n - 1), (c >> 1 & 1) * (n - 1), (c >> 2 & 1) * (n - 1))) {
        assert!(f.grid.values[(k * n + j) * n + i] > 0.0);
    }
    let (lo, hi) = f.mesh.bounds();
    let mut rng = Rng(6);
    let mut tested = 0;
    while tested < 1000 {
        let p = rng.point(-0.5, 1.5);
        if (0..3).all(|a| p[a] >= lo[a] && p[a] <= hi[a]) {
            continue;
        }
        assert!(f.sdf.signed_distance(p) > 0.0 && f.grid.sample(p) > 0.0, "{p:?}");
        tested += 1;
    }
}

#[test]
fn teapot_body_centre_is_inside() {
    // Raw file coordinates: the body's axis is x = -1.0703, z = 0 (rim vertices at x = -8.07 and
    // 5.93, y = 4.125); the body spans y = -7.875 (bottom) to 4.125 (rim).
    let raw = load_obj(Path::new(TEAPOT)).unwrap();
    let (s, t) = raw.normalising_transform(MARGIN);
    let f = teapot();
    for q in [[-1.0703, -1.875, 0.0], [-1.0703, -5.0, 2.0], [-4.0, 0.0, -3.0]] {
        let p = std::array::from_fn(|a| s * q[a] + t[a]);
        let w = f.sdf.winding_number(p);
        eprintln!("teapot body {q:?}: winding {w:.4}, sd {:.4}", f.sdf.signed_distance(p));
        assert!(w > 0.9 && f.sdf.signed_distance(p) < -0.05 && f.grid.sample(p) < -0.05, "{q:?}: {w}");
    }
}

#[test]
fn teapot_sign_field_is_coherent() {
    let f = teapot();
    let n = 48usize;
    let v = |i: usize, j: usize, k: usize| f.grid.values[(k * n + j) * n + i] < 0.0;
    let (mut lonely, mut total, mut inside) = (0, 0, 0);
    for k in 1..n - 1 {
        for j in 1..n - 1 {
            for i in 1..n - 1 {
                let neighbours = [v(i - 1, j, k), v(i + 1, j, k), v(i, j - 1, k), v(i, j + 1, k), v(i, j, k - 1), v(i, j, k + 1)];
                let negative = neighbours.iter().filter(|&&b| b).count();
                let majority = match negative {
                    0..=2 => Some(false),
                    4..=6 => Some(true),
                    _ => None,
                };
                lonely += (majority.is_some_and(|m| m != v(i, j, k))) as usize;
                total += 1;
                inside += v(i, j, k) as usize;
            }
        }
    }
    let fraction = lonely as f64 / total as f64;
    eprintln!("teapot 48^3: {lonely} of {total} samples ({fraction:.2e}) disagree with their 6-neighbour majority; {inside} inside");
    assert!(fraction < 1e-3, "{fraction}");
    assert!(inside > 1000);
}

// ---------------------------------------------------------------- grid

#[test]
fn grid_sample_returns_stored_values_at_cell_centres() {
    for (f, n) in [(bunny(), 32u32), (teapot(), 48)] {
        let c = |i: u32| (i as f64 + 0.5) / n as f64;
        for k in 0..n {
            for j in 0..n {
                for i in 0..n {
                    let stored = f.grid.values[((k * n + j) * n + i) as usize];
                    assert_eq!(f.grid.sample([c(i), c(j), c(k)]).to_bits(), stored.to_bits(), "{i} {j} {k}");
                }
            }
        }
    }
}

/// The 8 stored corner values of the lattice cell holding p (p inside the unit cube).
fn cell_corners(grid: &SdfGrid, p: [f64; 3]) -> Vec<f32> {
    let n = grid.res as usize;
    let i: [usize; 3] = p.map(|c| ((c * n as f64 - 0.5).max(0.0).floor() as usize).min(n - 2));
    (0..8).map(|c| grid.values[((i[2] + (c >> 2 & 1)) * n + i[1] + (c >> 1 & 1)) * n + i[0] + (c & 1)]).collect()
}

#[test]
fn grid_interpolates_within_a_cell_diagonal() {
    // The closed bunny's field is 1-Lipschitz everywhere, so every point is tested; the open
    // teapot's sign may flip off the surface, so points whose cell changes sign are skipped.
    for (f, seed, closed) in [(bunny(), 7, true), (teapot(), 8, false)] {
        let h = 1.0 / f.grid.res as f64;
        let mut rng = Rng(seed);
        let (mut tested, mut skipped, mut worst) = (0, 0, 0.0f64);
        for _ in 0..3000 {
            let p = rng.point(0.0, 1.0);
            let exact = f.sdf.signed_distance(p);
            if !closed && cell_corners(&f.grid, p).iter().any(|&v| (v < 0.0) != (exact < 0.0) && v != 0.0) {
                skipped += 1;
                continue;
            }
            let err = (f.grid.sample(p) as f64 - exact).abs();
            worst = worst.max(err / h);
            assert!(err <= 3f64.sqrt() * h + 1e-6, "{p:?}: err {err}");
            tested += 1;
        }
        eprintln!("res {}: {tested} points, {skipped} skipped at sign changes, worst error {worst:.3} cells", f.grid.res);
    }
}

#[test]
fn grid_neighbours_differ_by_at_most_one_cell() {
    // Per-axis slopes ≤ 1 are what makes |∇sample| ≤ √3. The teapot passes at 48³ only because
    // its holes are narrower than a cell: at 128³ its spout mouth gives slopes up to 2.6.
    for f in [bunny(), teapot()] {
        let (n, h) = (f.grid.res as usize, 1.0 / f.grid.res as f32);
        let at = |i: usize, j: usize, k: usize| f.grid.values[(k * n + j) * n + i];
        for (k, j, i) in (0..n).flat_map(|k| (0..n).flat_map(move |j| (0..n - 1).map(move |i| (k, j, i)))) {
            for (a, b) in [(at(i, j, k), at(i + 1, j, k)), (at(j, i, k), at(j, i + 1, k)), (at(j, k, i), at(j, k, i + 1))] {
                assert!((a - b).abs() <= h * (1.0 + 1e-5), "res {n}: {a} {b} at {i} {j} {k}");
            }
        }
    }
}

#[test]
fn grid_respects_its_lipschitz_bound() {
    // At 64^3 the teapot's spout mouth has neighbours steeper than 1 (the off-surface sign
    // flip): its measured bound must exceed √3 and still hold.
    let fine = fixture(TEAPOT, 64);
    println!("measured Lipschitz bounds: bunny 32^3 {}, teapot 48^3 {}, teapot 64^3 {}", bunny().grid.lipschitz, teapot().grid.lipschitz, fine.grid.lipschitz);
    assert!(fine.grid.lipschitz > 1.7321, "the teapot's 64^3 grid should measure a slope above 1");
    for f in [bunny(), teapot(), &fine] {
        let mut rng = Rng(9);
        for n in 0..20000 {
            let p = rng.point(-0.5, 1.5);
            let step = 10f64.powf(-3.0 + 3.0 * rng.next()) * (1 + n % 3) as f64;
            let q = std::array::from_fn(|a| p[a] + step * (rng.next() - 0.5));
            let (sp, sq) = (f.grid.sample(p), f.grid.sample(q));
            assert!((sp - sq).abs() as f64 <= f.grid.lipschitz as f64 * dist(p, q) + 1e-6, "{p:?} {q:?}");
        }
    }
}

#[test]
fn open_mesh_sign_jumps_across_the_spout_mouth() {
    // A documented limitation: the teapot's spout ends in an open rim at y = 4.125 around
    // (14.08, 0) (raw units). Just below it the winding number is > 0.5, just above < 0.5, so the
    // signed distance jumps from about -d to +d off the surface (d ≈ the mouth's half-width); the
    // fast winding number crosses 0.5 near y = 4.10 (the exact one near 4.11).
    let raw = load_obj(Path::new(TEAPOT)).unwrap();
    let (s, t) = raw.normalising_transform(MARGIN);
    let at = |y: f64| teapot().sdf.signed_distance(std::array::from_fn(|a| s * [14.08, y, 0.0][a] + t[a]));
    let (below, above) = (at(4.125 - 0.05), at(4.125 + 0.05));
    eprintln!("spout mouth: sd {below:.5} below, {above:.5} above, {:.5} apart", 0.1 * s);
    assert!(below < -0.005 && above > 0.005, "{below} {above}");
    assert!(above - below > 5.0 * 0.1 * s, "a jump, not a slope");
}

// ---------------------------------------------------------------- robustness

#[test]
fn non_finite_queries_are_empty_space() {
    let f = bunny();
    for p in [[f64::NAN, 0.5, 0.5], [0.5, f64::INFINITY, 0.5], [0.5, 0.5, f64::NEG_INFINITY]] {
        assert_eq!(f.sdf.unsigned_distance(p), f64::INFINITY);
        assert_eq!(f.sdf.signed_distance(p), f64::INFINITY);
        assert_eq!(f.sdf.winding_number(p), 0.0);
        assert_eq!(f.grid.sample(p), f32::INFINITY);
    }
    assert!(f.grid.sample([1e300, -1e300, 0.5]).is_infinite());
    let empty = MeshSdf::new(&Mesh::default());
    assert_eq!(empty.signed_distance([0.5; 3]), f64::INFINITY);
    assert_eq!(SdfGrid { res: 4, values: vec![0.0; 3], lipschitz: 1.0 }.sample([0.5; 3]), f32::INFINITY);
}

#[test]
fn degenerate_triangles_produce_no_nan() {
    let text = "v 0 0 0\nv 1 0 0\nv 2 0 0\nv 0 1 0\nf 1 2 3\nf 1 1 4\nf 4 4 4\nf 1 2 4\n";
    let mesh = parse_obj(text, "degenerate.obj").unwrap();
    assert_eq!(mesh.triangles.len(), 4);
    let sdf = MeshSdf::new(&mesh);
    let mut rng = Rng(10);
    for p in (0..500).map(|_| rng.point(-1.0, 3.0)).chain(mesh.positions.iter().copied()).chain([[0.5, 0.0, 0.0], [1.5, 0.0, 0.0]]) {
        let (d, w, s) = (sdf.unsigned_distance(p), sdf.winding_number(p), sdf.signed_distance(p));
        assert!(d.is_finite() && w.is_finite() && s.is_finite(), "{p:?}: {d} {w} {s}");
    }
    assert_eq!(sdf.unsigned_distance([1.5, 0.0, 0.0]), 0.0);
    assert!((sdf.unsigned_distance([3.0, 0.0, 1.0]) - 2f64.sqrt()).abs() < 1e-12);
    assert!(SdfGrid::build(&sdf, 8).values.iter().all(|v| v.is_finite()));
}
