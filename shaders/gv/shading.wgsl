// Mirrors src/reference/shading.rs: pseudo-Phong with the density gradient as the normal.
#define_import_path gv::shading

const AMBIENT: f32 = 0.25;
const DIFFUSE: f32 = 0.75;
const SPECULAR: f32 = 0.25;
const SHININESS: f32 = 32.0;
const MIN_GRADIENT2: f32 = 1e-20;

// `gradient` is per unit of its brick's node, `scale` (N^L) times the per-length one.
fn shade(enabled: bool, albedo: vec3<f32>, gradient: vec3<f32>, scale: f32, normal_from_local: mat3x3<f32>, light: vec3<f32>, view: vec3<f32>) -> vec3<f32> {
    if !enabled {
        return albedo;
    }
    let g = normal_from_local * gradient;
    let g2 = dot(g, g);
    if !(g2 * (scale * scale) > MIN_GRADIENT2) {
        return albedo;
    }
    let nrm = -g * inverseSqrt(g2);
    let diffuse = max(dot(nrm, light), 0.0);
    let hv = light + view;
    let hl = dot(hv, hv);
    var spec = 0.0;
    if diffuse > 0.0 && hl > 0.0 {
        spec = pow(max(dot(nrm, hv * inverseSqrt(hl)), 0.0), SHININESS);
    }
    return albedo * (AMBIENT + DIFFUSE * diffuse) + vec3(SPECULAR * spec);
}
