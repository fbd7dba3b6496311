//! Streaming feedback on the GPU (usage-stamp mode) and its CPU twins: the compact list the
//! compaction kernel (`shaders/compact.wgsl`) writes, how it is decoded into each volume's
//! [`VolumeFeedback`], and the uploads that carry changed tiles and bricks to the pools.
//!
//! ```text
//!  fragment (gv::traverse, GV_FEEDBACK)        compute `compact` (1 workgroup, prefix scans
//!   tile_stamps[tile_offset + i/N^3]  = frame   ┐  over the stamped super-blocks, blocks, entries)
//!   brick_stamps[brick_offset + slot] = frame   ├─► out = [frame, written, n_tiles, n_bricks,
//!   request_stamps[node_offset + i]   = frame   ┘          n_requests, capacity, overflow, 0,
//!   marks[block], marks[super-block]  = frame              kind<<30 | index, …]
//!     (first stamp of the frame only)                └─► Bevy Readback (range = header + entries
//!                                                        the last frame needed) → main world
//! ```
//!
//! The marks (`shaders/gv/marks.wgsl`, [`MarkLayout`]) let the kernel skip every block of
//! [`MARK_BLOCK`] entries no ray stamped: its work follows the frame's use, not the pools'.

use super::gpu_types::GpuVolume;
use super::shader_defs::{COMPACT_HEADER, COMPACT_WORKGROUP};
use crate::cache::LIST_LEN;
use crate::cache::VolumeFeedback;

/// Kinds of compact entries (top two bits).
pub const KIND_TILE: u32 = 0;
pub const KIND_BRICK: u32 = 1;
pub const KIND_REQUEST: u32 = 2;
/// A node used (node-list mode).
pub const KIND_NODE: u32 = 3;
const INDEX_MASK: u32 = (1 << 30) - 1;

/// Uniform of the compaction kernel (`CompactParams` in WGSL).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct GpuCompactParams {
    pub frame: u32,
    pub tiles: u32,
    pub bricks: u32,
    pub nodes: u32,
    pub capacity: u32,
    pub _pad: [u32; 3],
}

/// Entries per block of marks, and blocks per super-block (`gv::marks::MARK_BLOCK`: one
/// compaction workgroup's width).
pub const MARK_BLOCK: u32 = COMPACT_WORKGROUP;

/// `gv::marks::MarkLayout`: the stamp arrays as one virtual sequence (requests, tiles,
/// bricks) and its blocks and super-blocks. `lens` are the arrays' lengths *as bound*
/// (tiles, bricks, requests; WGSL's `arrayLength`, so the buffers' sizes in words).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct MarkLayout {
    pub tiles_at: u32,
    pub bricks_at: u32,
    pub total: u32,
    pub blocks: u32,
    pub supers: u32,
}

impl MarkLayout {
    pub fn new(lens: [u32; 3]) -> Self {
        let total = lens[2] + lens[0] + lens[1];
        let blocks = total.div_ceil(MARK_BLOCK);
        MarkLayout { tiles_at: lens[2], bricks_at: lens[2] + lens[0], total, blocks, supers: blocks.div_ceil(MARK_BLOCK) }
    }
    /// Words of the marks buffer: the blocks, then the super-blocks.
    pub fn words(&self) -> u32 {
        self.blocks + self.supers
    }
    /// `mark_virtual`: where entry `i` of stamp array `kind` sits in the sequence.
    pub fn virtual_index(&self, kind: u32, i: u32) -> u32 {
        match kind {
            KIND_TILE => self.tiles_at + i,
            KIND_BRICK => self.bricks_at + i,
            _ => i,
        }
    }
}

/// CPU twin of `stamp_marks` in gv::traverse: the block and super-block words a ray stamps
/// with `frame` when it stamps entry `i` of `kind` for the first time in the frame.
pub fn stamp_marks(marks: &mut [u32], layout: &MarkLayout, frame: u32, kind: u32, i: u32) {
    let v = layout.virtual_index(kind, i);
    marks[(v / MARK_BLOCK) as usize] = frame;
    marks[(layout.blocks + v / (MARK_BLOCK * MARK_BLOCK)) as usize] = frame;
}

/// CPU twin of the `compact` kernel: the same header, encoding and order (the kernel reads
/// the marks only to skip what holds no stamp of the frame).
pub fn compact(frame: u32, tile_stamps: &[u32], brick_stamps: &[u32], request_stamps: &[u32], capacity: u32) -> Vec<u32> {
    let mut out = vec![0u32; COMPACT_HEADER as usize];
    let mut total = 0u32;
    // Requests first, as the kernel: a short readback range cuts uses, never requests.
    for (kind, stamps) in [(2, request_stamps), (0, tile_stamps), (1, brick_stamps)] {
        let start = total;
        for (i, &s) in stamps.iter().enumerate() {
            if s == frame {
                if total < capacity {
                    out.push((kind as u32) << 30 | i as u32);
                }
                total += 1;
            }
        }
        out[2 + kind] = total - start;
    }
    out[0] = frame;
    out[1] = total.min(capacity);
    out[5] = capacity;
    out[6] = (total > capacity) as u32;
    out
}

/// CPU twin of the `compact_lists` kernel over per-pixel node lists (row-major, `width`
/// pixels a row; entries `global node + 1`, bit 31 = subdivide, 0 = empty): an entry is
/// kept unless the left or upper neighbour holds it at position i−1, i or i+1.
pub fn compact_lists(frame: u32, lists: &[[u32; LIST_LEN as usize]], width: u32, capacity: u32) -> Vec<u32> {
    let mut out = vec![0u32; COMPACT_HEADER as usize];
    let (mut total, mut requests) = (0u32, 0u32);
    let len = LIST_LEN as usize;
    for (p, list) in lists.iter().enumerate() {
        for (i, &e) in list.iter().enumerate() {
            if e == 0 {
                continue;
            }
            let near = |q: &[u32; LIST_LEN as usize]| (i.saturating_sub(1)..=(i + 1).min(len - 1)).any(|k| q[k] == e);
            if (p as u32 % width > 0 && near(&lists[p - 1])) || (p >= width as usize && near(&lists[p - width as usize])) {
                continue;
            }
            let request = e & 0x8000_0000 != 0;
            requests += request as u32;
            if total < capacity {
                out.push(if request { KIND_REQUEST } else { KIND_NODE } << 30 | ((e & 0x7fff_ffff) - 1));
            }
            total += 1;
        }
    }
    out[0] = frame;
    out[1] = total.min(capacity);
    out[3] = total - requests;
    out[4] = requests;
    out[5] = capacity;
    out[6] = (total > capacity) as u32;
    out
}

/// One frame's compact list, decoded.
#[derive(Clone, Debug, PartialEq)]
pub struct DecodedFeedback {
    pub frame: u32,
    /// Entries the frame produced (may exceed what was read back).
    pub total: u32,
    /// The list did not fit the buffer or the range read back: some uses are missing.
    pub truncated: bool,
    /// Per volume, in layout order.
    pub volumes: Vec<VolumeFeedback>,
}

/// Splits a compact list (`words`, as read back; possibly only a prefix) into the volumes
/// of `layout` by their tile, brick and node offsets.
pub fn decode(words: &[u32], layout: &[GpuVolume], total_tiles: u32, total_slots: u32, total_nodes: u32) -> Option<DecodedFeedback> {
    let h = COMPACT_HEADER as usize;
    if words.len() < h {
        return None;
    }
    let (frame, written) = (words[0], words[1]);
    let total = words[2] + words[3] + words[4];
    let available = (words.len() - h).min(written as usize);
    let mut volumes: Vec<VolumeFeedback> = layout.iter().map(|_| VolumeFeedback::default()).collect();
    let find = |global: u32, offset: fn(&GpuVolume) -> u32, end: u32| -> Option<(usize, u32)> {
        let i = layout.iter().rposition(|v| offset(v) <= global)?;
        let next = layout.get(i + 1).map_or(end, offset);
        (global < next).then(|| (i, global - offset(&layout[i])))
    };
    for &e in &words[h..h + available] {
        let (kind, index) = (e >> 30, e & INDEX_MASK);
        let (offset, end): (fn(&GpuVolume) -> u32, u32) = match kind {
            KIND_TILE => (|g| g.tile_offset, total_tiles),
            KIND_BRICK => (|g| g.brick_offset, total_slots),
            _ => (|g| g.node_offset, total_nodes),
        };
        if let Some((v, local)) = find(index, offset, end) {
            let fb = &mut volumes[v];
            match kind {
                KIND_TILE => fb.tiles.push(local),
                KIND_BRICK => fb.bricks.push(local),
                KIND_REQUEST => fb.requests.push(local),
                _ => fb.nodes.push(local),
            }
        }
    }
    Some(DecodedFeedback { frame, total, truncated: words[6] != 0 || available < total as usize, volumes })
}

/// Changed tiles and brick slots of one volume, ready to write into the pools.
#[derive(Clone, Debug, Default)]
pub struct VolumeUpload {
    /// Index of the volume in the layout.
    pub volume: usize,
    /// (tile, its `N^3` nodes as `[child, data]`).
    pub tiles: Vec<(u32, Vec<[u32; 2]>)>,
    /// (slot, its `(M+2)^3` texels as f16 bits, x fastest).
    pub slots: Vec<(u32, Vec<[u16; 4]>)>,
    /// (slot, node) whose brick the GPU producer writes (`StreamingConfig::gpu_producers`).
    pub gpu_jobs: Vec<(u32, crate::structure::NodeKey)>,
    /// The kernel those jobs run (the volume's producer's twin).
    pub gpu_kernel: Option<crate::production::GpuKernel>,
}

impl VolumeUpload {
    pub fn bytes(&self) -> u64 {
        let jobs = self.gpu_jobs.len() as u64 * std::mem::size_of::<crate::production::gpu_noise::GpuBrickJob>() as u64;
        self.tiles.iter().map(|(_, n)| n.len() as u64 * 8).sum::<u64>() + self.slots.iter().map(|(_, t)| t.len() as u64 * 8).sum::<u64>() + jobs
    }
}
