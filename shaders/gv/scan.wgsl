// Workgroup prefix scan for stream compaction (paper §6.1.2): an inclusive Hillis–Steele
// scan of one value per invocation in workgroup memory. CPU twins of the kernels that use
// it: src/render/feedback.rs (`compact`, `compact_lists`).
#define_import_path gv::scan

const WORKGROUP: u32 = #{GV_COMPACT_WORKGROUP}u;

var<workgroup> scan_buf: array<u32, WORKGROUP>;

// Inclusive prefix sum of `value` over the workgroup's invocations (by local index `li`).
// Every invocation of the workgroup must call it (it holds barriers).
fn inclusive_scan(li: u32, value: u32) -> u32 {
    scan_buf[li] = value;
    workgroupBarrier();
    for (var offset = 1u; offset < WORKGROUP; offset <<= 1u) {
        var v = 0u;
        if li >= offset {
            v = scan_buf[li - offset];
        }
        workgroupBarrier();
        scan_buf[li] += v;
        workgroupBarrier();
    }
    let r = scan_buf[li];
    workgroupBarrier();
    return r;
}
