// Compaction of the streaming feedback on the GPU (paper §6.1.2): the usage-stamp arrays
// the rays wrote (node tiles, bricks, subdivision requests) are reduced to one compact
// list of the entries stamped this frame, so only that list is read back.
//
// One workgroup walks the marks of gv::marks: a chunk of WORKGROUP super-block words, the
// super-blocks stamped this frame, then for each of them its WORKGROUP block words, the
// blocks stamped, and for each of those its WORKGROUP entries. Each step selects with a
// mask (stamp == frame), ranks with an inclusive prefix scan in workgroup memory (gv::scan)
// and keeps the order, so the list is in virtual order (deterministic): requests, tiles,
// bricks, each in array order. The work is one step per chunk of super-blocks, per stamped
// super-block and per stamped block: it follows the frame's use, not the pools' size.
// CPU twin: src/render/feedback.rs::compact (same header, encoding and order).
//
//  out[0] frame   out[1] entries written   out[2..5] count per kind (tiles, bricks, requests)
//  out[5] capacity   out[6] 1 if the list overflowed   out[HEADER + i] = kind << 30 | index

#import gv::scan::{inclusive_scan, WORKGROUP}
#import gv::marks::{mark_layout, mark_entry}

const HEADER: u32 = #{GV_COMPACT_HEADER}u;

struct CompactParams {
    frame: u32,
    tiles: u32,
    bricks: u32,
    nodes: u32,
    capacity: u32,
    pad_a: u32,
    pad_b: u32,
    pad_c: u32,
}

@group(0) @binding(0) var<uniform> cp: CompactParams;
@group(0) @binding(1) var<storage, read> tile_stamps: array<u32>;
@group(0) @binding(2) var<storage, read> brick_stamps: array<u32>;
@group(0) @binding(3) var<storage, read> request_stamps: array<u32>;
@group(0) @binding(4) var<storage, read_write> out: array<u32>;
@group(0) @binding(5) var<storage, read> marks: array<u32>;

var<workgroup> base: u32;
var<workgroup> kind_counts: array<atomic<u32>, 3>;
// The stamped super-blocks of the current chunk (level 0) and the stamped blocks of the
// current super-block (level 1), in order, and how many of each.
var<workgroup> found: array<u32, 2 * WORKGROUP>;
var<workgroup> found_count: array<u32, 2>;

fn stream_len(kind: u32) -> u32 {
    if kind == 0u { return cp.tiles; }
    if kind == 1u { return cp.bricks; }
    return cp.nodes;
}

fn stamp(kind: u32, i: u32) -> u32 {
    if kind == 0u { return tile_stamps[i]; }
    if kind == 1u { return brick_stamps[i]; }
    return request_stamps[i];
}

// Gathers, in order, the mark words w = first + li (of the `count` at `at` in `marks`)
// stamped this frame into found[level]; returns how many (uniform). Every invocation must
// call it (it holds barriers).
fn gather_marked(li: u32, first: u32, count: u32, at: u32, level: u32) -> u32 {
    let w = first + li;
    var keep = 0u;
    if w < count && marks[at + w] == cp.frame {
        keep = 1u;
    }
    let rank = inclusive_scan(li, keep);
    if keep == 1u {
        found[level * WORKGROUP + rank - 1u] = w;
    }
    if li == WORKGROUP - 1u {
        found_count[level] = rank;
    }
    return workgroupUniformLoad(&found_count[level]);
}

@compute @workgroup_size(WORKGROUP)
fn compact(@builtin(local_invocation_index) li: u32) {
    if li == 0u {
        base = 0u;
    }
    if li < 3u {
        atomicStore(&kind_counts[li], 0u);
    }
    workgroupBarrier();
    let l = mark_layout(vec3(arrayLength(&tile_stamps), arrayLength(&brick_stamps), arrayLength(&request_stamps)));
    let chunks = (l.supers + WORKGROUP - 1u) / WORKGROUP;
    for (var c = 0u; c < chunks; c++) {
        let ns = gather_marked(li, c * WORKGROUP, l.supers, l.blocks, 0u);
        for (var si = 0u; si < ns; si++) {
            let nb = gather_marked(li, found[si] * WORKGROUP, l.blocks, 0u, 1u);
            for (var bi = 0u; bi < nb; bi++) {
                let v = found[WORKGROUP + bi] * WORKGROUP + li;
                var keep = 0u;
                var code = 0u;
                if v < l.total {
                    let e = mark_entry(l, v);
                    if e.y < stream_len(e.x) && stamp(e.x, e.y) == cp.frame {
                        keep = 1u;
                        code = (e.x << 30u) | e.y;
                        atomicAdd(&kind_counts[e.x], 1u);
                    }
                }
                let rank = inclusive_scan(li, keep);
                let at = workgroupUniformLoad(&base);
                let slot = at + rank - keep;
                if keep == 1u && slot < cp.capacity {
                    out[HEADER + slot] = code;
                }
                workgroupBarrier();
                if li == WORKGROUP - 1u {
                    base = at + rank;
                }
                workgroupBarrier();
            }
        }
    }
    let total = workgroupUniformLoad(&base);
    if li < 3u {
        out[2u + li] = atomicLoad(&kind_counts[li]);
    }
    if li == 0u {
        out[0] = cp.frame;
        out[1] = min(total, cp.capacity);
        out[5] = cp.capacity;
        out[6] = select(0u, 1u, total > cp.capacity);
    }
}
