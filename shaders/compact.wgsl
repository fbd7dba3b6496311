// Compaction of the streaming feedback on the GPU (paper §6.1.2): the usage-stamp arrays
// the rays wrote (node tiles, bricks, subdivision requests) are reduced to one compact
// list of the entries stamped this frame, so only that list is read back.
//
// One workgroup walks each array in chunks of WORKGROUP entries: a selection mask (stamp ==
// frame), an inclusive prefix scan of the mask in workgroup memory (gv::scan), and a
// scatter to `base + rank`. The list keeps array order (deterministic), kinds one after the
// other: requests, tiles, bricks. CPU twin: src/render/feedback.rs::compact (same header, encoding and order).
//
//  out[0] frame   out[1] entries written   out[2..5] count per kind (tiles, bricks, requests)
//  out[5] capacity   out[6] 1 if the list overflowed   out[HEADER + i] = kind << 30 | index

#import gv::scan::{inclusive_scan, WORKGROUP}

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

var<workgroup> base: u32;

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

@compute @workgroup_size(WORKGROUP)
fn compact(@builtin(local_invocation_index) li: u32) {
    if li == 0u {
        base = 0u;
    }
    workgroupBarrier();
    // Requests first: a short readback range then cuts uses (LRU hints), never requests.
    for (var k = 0u; k < 3u; k++) {
        let kind = (k + 2u) % 3u;
        let start = workgroupUniformLoad(&base);
        let chunks = (stream_len(kind) + WORKGROUP - 1u) / WORKGROUP;
        for (var c = 0u; c < chunks; c++) {
            let i = c * WORKGROUP + li;
            var keep = 0u;
            if i < stream_len(kind) && stamp(kind, i) == cp.frame {
                keep = 1u;
            }
            let rank = inclusive_scan(li, keep);
            let b = workgroupUniformLoad(&base);
            let slot = b + rank - keep;
            if keep == 1u && slot < cp.capacity {
                out[HEADER + slot] = (kind << 30u) | i;
            }
            workgroupBarrier();
            if li == WORKGROUP - 1u {
                base = b + rank;
            }
            workgroupBarrier();
        }
        let end = workgroupUniformLoad(&base);
        if li == 0u {
            out[2u + kind] = end - start;
        }
    }
    let total = workgroupUniformLoad(&base);
    if li == 0u {
        out[0] = cp.frame;
        out[1] = min(total, cp.capacity);
        out[5] = cp.capacity;
        out[6] = select(0u, 1u, total > cp.capacity);
    }
}
