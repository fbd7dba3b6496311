//! Node-list feedback's twin (paper §6.1.1): which of its visits a ray records in a frame,
//! and the list it records them in (`shaders/gv/traverse.wgsl`, `GV_NODE_LISTS`).

/// Entries of a ray's node list in node-list feedback (3 Rgba32Uint targets × 4). Shared
/// by this twin, the GPU pass (shader def `GV_LIST_LEN`) and the list compaction.
pub const LIST_LEN: u32 = 12;

/// Windows of `LIST_LEN` uses a ray's node list shifts over (paper §6.1.1: "in the first
/// frame, we stop pushing after 48, in the second frame after 96"), one every 4 frames: a
/// 2×2 package reports up to `4·LIST_LEN·LIST_WINDOWS` visits. Shared with the GPU pass
/// (shader def `GV_LIST_WINDOWS`).
pub const LIST_WINDOWS: u32 = 2;

/// Frames of use that protect data in node-list mode: its slices rotate over 4 frames and
/// its windows over `LIST_WINDOWS` of those, so a visit is reported once in that many.
pub const NODE_LIST_WINDOW: u64 = 4 * LIST_WINDOWS as u64;

/// Which slice of its visits the ray of pixel `(x, y)` records in node-list mode at `frame`
/// (the 2×2 package position, rotated every frame: a temporal window of 4 frames).
pub fn list_slice(x: u32, y: u32, frame: u64) -> u32 {
    (((x & 1) + 2 * (y & 1)) as u64 + frame) as u32 % 4
}

/// The window of a node list at `frame` (shifted every 4 frames, over [`LIST_WINDOWS`]).
pub fn list_window(frame: u64) -> u32 {
    ((frame / 4) % LIST_WINDOWS as u64) as u32
}

/// The twin of a ray's node list (`shaders/gv/traverse.wgsl`, `GV_NODE_LISTS`): uses in a
/// FIFO over the entries the requests leave, pushed until `LIST_LEN·(window + 1)` of them;
/// requests from the last entry down. Entries are (volume, node, request).
pub(super) struct NodeList {
    pub entries: [Option<(usize, u32, bool)>; LIST_LEN as usize],
    uses: u32,
    stop: u32,
    requests: u32,
}

impl NodeList {
    pub fn new(window: u32) -> Self {
        NodeList { entries: [None; LIST_LEN as usize], uses: 0, stop: LIST_LEN * (window + 1), requests: 0 }
    }
    pub fn push_use(&mut self, e: (usize, u32, bool)) {
        if self.uses < self.stop {
            let ring = LIST_LEN - self.requests;
            if ring > 0 {
                self.entries[(self.uses % ring) as usize] = Some(e);
            }
            self.uses += 1;
        }
    }
    pub fn push_request(&mut self, e: (usize, u32, bool)) {
        if self.requests < LIST_LEN {
            self.entries[(LIST_LEN - 1 - self.requests) as usize] = Some(e);
            self.requests += 1;
        }
    }
}
