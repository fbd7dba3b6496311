// Mirrors src/structure/addressing.rs: the child index of a node's digits (x fastest). The
// traversal keeps digits per level, never whole coordinates (deep levels overflow u32).
#define_import_path gv::addressing

fn child_index(n: u32, o: vec3<u32>) -> u32 {
    return o.x + n * (o.y + n * o.z);
}
