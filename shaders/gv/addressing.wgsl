// Mirrors src/structure/addressing.rs for the levels the f32 traversal reaches
// (cells ≥ PRECISION_FLOOR, so coordinates fit u32 for every supported N).
#define_import_path gv::addressing

fn child_index(n: u32, o: vec3<u32>) -> u32 {
    return o.x + n * (o.y + n * o.z);
}

// n^e in u32 (e small: levels are bounded by the precision floor).
fn pow_u32(n: u32, e: u32) -> u32 {
    var r = 1u;
    for (var i = 0u; i < e; i++) {
        r *= n;
    }
    return r;
}

// Digit of cell coordinate c (at cell_level) chosen when descending to `level`.
fn digit(n: u32, c: u32, cell_level: u32, level: u32) -> u32 {
    return (c / pow_u32(n, cell_level - level)) % n;
}
