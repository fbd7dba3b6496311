// Compaction of the node lists (paper §6.1.2): the 3 Rgba32Uint targets hold 12 entries per
// pixel (`global node + 1`, bit 31 = subdivide, 0 = empty). The selection mask keeps an
// entry unless the pixel to its left or above holds the same value at list position i−1, i
// or i+1 (neighbouring rays traverse the same nodes), then a prefix scan (gv::scan) scatters the
// kept entries, in pixel order, into the same compact list as the usage-stamp mode:
// kind 3 = node used, kind 2 = subdivision request (header as in compact.wgsl).
// CPU twin: src/render/feedback.rs::compact_lists.

#import gv::scan::{inclusive_scan, WORKGROUP}

const HEADER: u32 = #{GV_COMPACT_HEADER}u;
const LIST_LEN: u32 = #{GV_LIST_LEN}u;

struct ListParams {
    frame: u32,
    width: u32,
    height: u32,
    capacity: u32,
}

@group(0) @binding(0) var<uniform> lp: ListParams;
@group(0) @binding(1) var list_a: texture_2d<u32>;
@group(0) @binding(2) var list_b: texture_2d<u32>;
@group(0) @binding(3) var list_c: texture_2d<u32>;
@group(0) @binding(4) var<storage, read_write> out: array<u32>;

var<workgroup> base: u32;

fn list_entry(x: u32, y: u32, i: u32) -> u32 {
    let p = vec2<i32>(i32(x), i32(y));
    if i < 4u { return textureLoad(list_a, p, 0)[i]; }
    if i < 8u { return textureLoad(list_b, p, 0)[i - 4u]; }
    return textureLoad(list_c, p, 0)[i - 8u];
}

fn selected(j: u32) -> u32 {
    let pixel = j / LIST_LEN;
    let i = j % LIST_LEN;
    let x = pixel % lp.width;
    let y = pixel / lp.width;
    let e = list_entry(x, y, i);
    if e == 0u {
        return 0u;
    }
    for (var k = max(i, 1u) - 1u; k <= min(i + 1u, LIST_LEN - 1u); k++) {
        if (x > 0u && list_entry(x - 1u, y, k) == e) || (y > 0u && list_entry(x, y - 1u, k) == e) {
            return 0u;
        }
    }
    return 1u;
}

@compute @workgroup_size(WORKGROUP)
fn compact_lists(@builtin(local_invocation_index) li: u32) {
    if li == 0u {
        base = 0u;
    }
    workgroupBarrier();
    let len = lp.width * lp.height * LIST_LEN;
    let chunks = (len + WORKGROUP - 1u) / WORKGROUP;
    var requests = 0u;
    for (var c = 0u; c < chunks; c++) {
        let j = c * WORKGROUP + li;
        var keep = 0u;
        var e = 0u;
        if j < len {
            keep = selected(j);
            e = list_entry((j / LIST_LEN) % lp.width, (j / LIST_LEN) / lp.width, j % LIST_LEN);
        }
        let rank = inclusive_scan(li, keep);
        let b = workgroupUniformLoad(&base);
        let slot = b + rank - keep;
        if keep == 1u {
            let is_request = (e & 0x80000000u) != 0u;
            if is_request {
                requests += 1u;
            }
            if slot < lp.capacity {
                out[HEADER + slot] = (select(3u, 2u, is_request) << 30u) | ((e & 0x7fffffffu) - 1u);
            }
        }
        workgroupBarrier();
        if li == WORKGROUP - 1u {
            base = b + rank;
        }
        workgroupBarrier();
    }
    let total = workgroupUniformLoad(&base);
    let all_requests = inclusive_scan(li, requests);
    if li == WORKGROUP - 1u {
        out[0] = lp.frame;
        out[1] = min(total, lp.capacity);
        out[2] = 0u;
        out[3] = total - all_requests;
        out[4] = all_requests;
        out[5] = lp.capacity;
        out[6] = select(0u, 1u, total > lp.capacity);
        out[7] = 0u;
    }
}
