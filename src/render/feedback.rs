//! Streaming feedback on the GPU (usage-stamp mode) and its CPU twins: the compact list the
//! compaction kernel (`shaders/compact.wgsl`) writes, how it is decoded into each volume's
//! [`VolumeFeedback`], and the uploads that carry changed tiles and bricks to the pools.
//!
//! ```text
//!  fragment (gv::traverse, GV_FEEDBACK)        compute `compact` (1 workgroup, prefix scan)
//!   tile_stamps[tile_offset + i/N^3]  = frame   ┐   out = [frame, written, n_tiles, n_bricks,
//!   brick_stamps[brick_offset + slot] = frame   ├─►        n_requests, capacity, overflow, 0,
//!   request_stamps[node_offset + i]   = frame   ┘          kind<<30 | index, …]
//!                                                    └─► Bevy Readback (range = header + entries
//!                                                        the last frame needed) → main world
//! ```

use super::gpu_types::GpuVolume;
use super::shader_defs::COMPACT_HEADER;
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

/// CPU twin of the `compact` kernel: the same header, encoding and order.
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
