// Mirrors src/reference/shading.rs: pseudo-Phong with the density gradient as the normal,
// weighted by the surface weight (one model for constant nodes, bricks and every level).
#define_import_path gv::shading

const AMBIENT: f32 = 0.25;
const DIFFUSE: f32 = 0.75;
const SPECULAR: f32 = 0.25;
const SHININESS: f32 = 32.0;
const MIN_GRADIENT2: f32 = 1e-20;
// shading.rs `Faces::NONE`: no unresolved faces, ramps met head-on.
const NO_FACES: vec4<f32> = vec4(1.0, 0.0, 0.0, 1.0);

// `gradient` is per unit of its brick's node, `scale` (N^L) times the per-length one.
// `depth` turns |gradient| into the one-voxel ramp's optical depth b (`surface_depth`),
// `rel` is finest voxel / level voxel (`surface_rel`), negative for a scalar sample (s = 1).
// `sigma_w` is the sample's optical depth over one voxel of its blend (`voxel_depth`, the
// surface gate's); `fill` is σ/σ_m of a binary volume; `faces` its unresolved faces for this
// ray (`unresolved_faces`: diffuse, specular, opacity, mean incidence c̄; opacity 0 off).
fn shade(enabled: bool, albedo: vec3<f32>, gradient: vec3<f32>, scale: f32, depth: f32, rel: f32, sigma_w: f32, fill: f32, faces: vec4<f32>, normal_from_local: mat3x3<f32>, light: vec3<f32>, view: vec3<f32>) -> vec3<f32> {
    if !enabled {
        return albedo;
    }
    let u0 = unresolved_share(faces.z, fill, rel);
    let g = normal_from_local * gradient;
    let g2 = dot(g, g);
    if !(g2 * (scale * scale) > MIN_GRADIENT2) {
        return albedo * ((1.0 - u0) + u0 * faces.x) + vec3(u0 * SPECULAR * faces.y);
    }
    let b = length(gradient) * depth;
    let s = surface_weight(b / faces.w, rel) * surface_gate(b, sigma_w, rel);
    let u = u0 * (1.0 - s);
    let nrm = -g * inverseSqrt(g2);
    let diffuse = max(dot(nrm, light), 0.0);
    let hv = light + view;
    let hl = dot(hv, hv);
    var spec = 0.0;
    if diffuse > 0.0 && hl > 0.0 {
        spec = pow(max(dot(nrm, hv * inverseSqrt(hl)), 0.0), SHININESS);
    }
    return albedo * ((1.0 - s - u) + s * (AMBIENT + DIFFUSE * diffuse) + u * faces.x) + vec3(s * SPECULAR * spec + u * SPECULAR * faces.y);
}

// shading.rs `Faces::new`: the lattice's axis faces that face the eye, weighted by projected
// area: (mean ambient + diffuse·n·l, mean specular, 1 − e^{−lit_depth/c̄}, c̄); (1, 0, 0, 1)
// when lit_depth is 0.
fn unresolved_faces(normal_from_local: mat3x3<f32>, light: vec3<f32>, view: vec3<f32>, lit_depth: f32) -> vec4<f32> {
    if !(lit_depth > 0.0) {
        return NO_FACES;
    }
    let hv = light + view;
    let hl = dot(hv, hv);
    var half = vec3(0.0);
    if hl > 0.0 {
        half = hv * inverseSqrt(hl);
    }
    var area = 0.0;
    var incidence = 0.0;
    var diffuse = 0.0;
    var specular = 0.0;
    for (var i = 0; i < 3; i++) {
        let axis = normal_from_local[i];
        let len = length(axis);
        if !(len > 0.0) {
            continue;
        }
        let c = dot(axis, view) / len;
        let n = select(axis / len, -axis / len, c < 0.0);
        let w = abs(c);
        let d = max(dot(n, light), 0.0);
        area += w;
        incidence += w * w;
        diffuse += w * (AMBIENT + DIFFUSE * d);
        if d > 0.0 {
            specular += w * pow(max(dot(n, half), 0.0), SHININESS);
        }
    }
    if !(incidence > 0.0) {
        return NO_FACES;
    }
    let c = incidence / area;
    return vec4(diffuse / area, specular / area, one_minus_exp(lit_depth / c), c);
}

// shading.rs `unresolved_share`: min(1, (1 − φ)/φ)·opacity on a coarse level (0 ≤ rel < 1).
fn unresolved_share(opacity: f32, fill: f32, rel: f32) -> f32 {
    if opacity > 0.0 && rel >= 0.0 && rel < 1.0 && fill > 0.0 {
        return clamp((1.0 - fill) / fill, 0.0, 1.0) * opacity;
    }
    return 0.0;
}

// 1 − e^{−x}, by its series below 1e-3.
fn one_minus_exp(x: f32) -> f32 {
    if x < 1e-3 {
        return x - 0.5 * x * x;
    }
    return 1.0 - exp(-x);
}

// s = (1 − e^{−b·rel}) / (1 − e^{−G·b}), G = gated_share(rel); 1 when rel < 0 (scalar),
// rel/G where b underflows.
fn surface_weight(b: f32, rel: f32) -> f32 {
    if rel < 0.0 {
        return 1.0;
    }
    let g = gated_share(rel);
    if !(b > 0.0) {
        return min(rel / g, 1.0);
    }
    return min(one_minus_exp(b * rel) / one_minus_exp(b * g), 1.0);
}

// shading.rs `gated_share`: G = ¾(½ + rel) up to rel = ½, (1 + rel)/2 above, 1 from rel = 1.
fn gated_share(rel: f32) -> f32 {
    if rel >= 1.0 {
        return 1.0;
    }
    if rel <= 0.5 {
        return 0.75 * (0.5 + max(rel, 0.0));
    }
    return 0.5 * (1.0 + rel);
}

// shading.rs `surface_gate`: min(1, ρ/ρ_ℓ) on a coarse level (0 ≤ rel < 1; 1 elsewhere and
// where sigma_w is not positive), ρ = b/(σ·w), ρ_ℓ = (1 − rel)/min(1, ½ + rel).
fn surface_gate(b: f32, sigma_w: f32, rel: f32) -> f32 {
    if !(rel >= 0.0 && rel < 1.0) || !(sigma_w > 0.0) {
        return 1.0;
    }
    let rho_l = (1.0 - rel) / min(0.5 + rel, 1.0);
    return min(b / (sigma_w * rho_l), 1.0);
}

// shading.rs `voxel_depth`: σ·w with w = ℓ/rel, ℓ = finest_inv/m; 0 where rel ≤ 0.
fn voxel_depth(sigma: f32, finest_inv: f32, m: u32, rel: f32) -> f32 {
    if rel > 0.0 {
        return sigma * finest_inv / (f32(m) * rel);
    }
    return 0.0;
}

// ℓ/w of a level of scale `scale`: min(1, scale·finest_inv), 1 when scale-free (finest_inv 0).
fn surface_rel(finest_inv: f32, scale: f32) -> f32 {
    if finest_inv > 0.0 {
        return min(scale * finest_inv, 1.0);
    }
    return 1.0;
}

// shading.rs `surface_terms`: (depth, rel) of a blend whose finer entry has scale `scale`
// and weight `w`, its voxel w_f·N^(1−w).
fn surface_terms(finest_inv: f32, scale: f32, n: u32, m: u32, scale_free: bool, w: f32) -> vec2<f32> {
    var q = 1.0;
    if w < 1.0 && finest_inv > 0.0 {
        q = pow(f32(n), 1.0 - w);
    }
    return vec2(surface_depth(scale, m, scale_free) * (q * q), surface_rel(finest_inv, scale) / q);
}

// 1/(m²·scale), or 1/m² when scale-free: |gradient| times it is the ramp's optical depth.
fn surface_depth(scale: f32, m: u32, scale_free: bool) -> f32 {
    let m2 = f32(m * m);
    if scale_free {
        return 1.0 / m2;
    }
    return 1.0 / (m2 * scale);
}
