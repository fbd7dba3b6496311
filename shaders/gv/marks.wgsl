// Where the feedback compaction looks (paper §6.1.2), shared by the rays that stamp and the
// kernel that compacts: every stamp array entry has a place in one virtual sequence —
// requests (one per node), then tiles, then brick slots, the compact list's order — and
// that sequence is covered by blocks of MARK_BLOCK entries and super-blocks of
// MARK_BLOCK² entries. A ray that stamps an entry for the first time in a frame also
// stamps its block and super-block with the frame; the kernel then visits the super-blocks,
// only the blocks of those stamped, and only the entries of blocks stamped, so its work
// follows what the frame used (plus one word per MARK_BLOCK² entries of the pools), not
// the pools' size. CPU twin: src/render/feedback.rs (`MarkLayout`, `marks`).
//
// `lens` are the stamp arrays' lengths as bound (tiles, bricks, requests); the marks
// buffer holds `blocks` block words, then the super-block words.
#define_import_path gv::marks

const MARK_BLOCK: u32 = #{GV_COMPACT_WORKGROUP}u;

struct MarkLayout {
    // Virtual start of the tiles and of the bricks (requests start at 0).
    tiles_at: u32,
    bricks_at: u32,
    total: u32,
    blocks: u32,
    supers: u32,
}

fn mark_layout(lens: vec3<u32>) -> MarkLayout {
    let total = lens.z + lens.x + lens.y;
    let blocks = (total + MARK_BLOCK - 1u) / MARK_BLOCK;
    let supers = (blocks + MARK_BLOCK - 1u) / MARK_BLOCK;
    return MarkLayout(lens.z, lens.z + lens.x, total, blocks, supers);
}

// The virtual index of entry `i` of stamp array `kind` (0 tiles, 1 bricks, 2 requests).
fn mark_virtual(l: MarkLayout, kind: u32, i: u32) -> u32 {
    if kind == 0u { return l.tiles_at + i; }
    if kind == 1u { return l.bricks_at + i; }
    return i;
}

// The kind and index of virtual entry `v` (its inverse).
fn mark_entry(l: MarkLayout, v: u32) -> vec2<u32> {
    if v < l.tiles_at { return vec2(2u, v); }
    if v < l.bricks_at { return vec2(0u, v - l.tiles_at); }
    return vec2(1u, v - l.bricks_at);
}
