//! An LRU over a fixed set of slots with frame timestamps (paper §3: "the caches are
//! managed with an LRU scheme … using the timestamps of the last use").
//!
//! The paper sorts the pool's usage timestamps on the GPU each frame; here the CPU mirror
//! keeps the slots in an intrusive doubly linked list ordered by last use, so `touch`,
//! `alloc` and `free` are O(1) and the eviction candidates are read from the tail. Frames
//! only grow, so the list is also sorted by stamp: walking from the tail, the first slot
//! stamped with the current frame ends the candidates ("nothing used in the current frame
//! is evicted").
//!
//! ```text
//!  head (most recent) ⇄ … ⇄ tail (least recent)        free: stack of unused slots
//! ```

const NONE: u32 = u32::MAX;

/// Slots `0..capacity`, each free or in use with the frame of its last use.
#[derive(Clone, Debug)]
pub struct Lru {
    prev: Vec<u32>,
    next: Vec<u32>,
    stamp: Vec<u64>,
    used: Vec<bool>,
    head: u32,
    tail: u32,
    free: Vec<u32>,
    len: u32,
}

impl Lru {
    /// All `capacity` slots free; `alloc` hands out the lowest first.
    pub fn new(capacity: u32) -> Self {
        let c = capacity as usize;
        Lru {
            prev: vec![NONE; c],
            next: vec![NONE; c],
            stamp: vec![0; c],
            used: vec![false; c],
            head: NONE,
            tail: NONE,
            free: (0..capacity).rev().collect(),
            len: 0,
        }
    }

    pub fn capacity(&self) -> u32 {
        self.used.len() as u32
    }
    /// Slots in use.
    pub fn len(&self) -> u32 {
        self.len
    }
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }
    pub fn is_used(&self, slot: u32) -> bool {
        self.used.get(slot as usize).copied().unwrap_or(false)
    }
    /// Frame of the slot's last use (meaningless for free slots).
    pub fn stamp(&self, slot: u32) -> u64 {
        self.stamp[slot as usize]
    }

    /// Takes a free slot, stamped `frame` and most recent; `None` when every slot is in use.
    pub fn alloc(&mut self, frame: u64) -> Option<u32> {
        let slot = self.free.pop()?;
        self.used[slot as usize] = true;
        self.len += 1;
        self.stamp[slot as usize] = frame;
        self.push_head(slot);
        Some(slot)
    }

    /// Takes a specific free slot (reserved slots such as the root's); false if in use.
    pub fn alloc_at(&mut self, slot: u32, frame: u64) -> bool {
        if self.is_used(slot) || slot >= self.capacity() {
            return false;
        }
        self.free.retain(|&s| s != slot);
        self.used[slot as usize] = true;
        self.len += 1;
        self.stamp[slot as usize] = frame;
        self.push_head(slot);
        true
    }

    /// Marks a used slot as used at `frame` (the most recent); frames never go back.
    pub fn touch(&mut self, slot: u32, frame: u64) {
        if !self.is_used(slot) {
            return;
        }
        let s = slot as usize;
        self.stamp[s] = self.stamp[s].max(frame);
        if self.head != slot {
            self.unlink(slot);
            self.push_head(slot);
        }
    }

    /// Returns a used slot to the free list.
    pub fn free(&mut self, slot: u32) {
        if !self.is_used(slot) {
            return;
        }
        self.unlink(slot);
        self.used[slot as usize] = false;
        self.len -= 1;
        self.free.push(slot);
    }

    /// Used slots from the least recently used on, stopping at the first used in `frame`
    /// or later: the eviction candidates.
    pub fn candidates(&self, frame: u64) -> impl Iterator<Item = u32> + '_ {
        let mut at = self.tail;
        std::iter::from_fn(move || {
            if at == NONE || self.stamp[at as usize] >= frame {
                return None;
            }
            let s = at;
            at = self.prev[s as usize];
            Some(s)
        })
    }

    /// Used slots, most recent first.
    pub fn iter_recent(&self) -> impl Iterator<Item = u32> + '_ {
        let mut at = self.head;
        std::iter::from_fn(move || {
            if at == NONE {
                return None;
            }
            let s = at;
            at = self.next[s as usize];
            Some(s)
        })
    }

    fn push_head(&mut self, slot: u32) {
        let s = slot as usize;
        self.prev[s] = NONE;
        self.next[s] = self.head;
        if self.head != NONE {
            self.prev[self.head as usize] = slot;
        }
        self.head = slot;
        if self.tail == NONE {
            self.tail = slot;
        }
    }

    fn unlink(&mut self, slot: u32) {
        let s = slot as usize;
        let (p, n) = (self.prev[s], self.next[s]);
        if p != NONE {
            self.next[p as usize] = n;
        } else {
            self.head = n;
        }
        if n != NONE {
            self.prev[n as usize] = p;
        } else {
            self.tail = p;
        }
        self.prev[s] = NONE;
        self.next[s] = NONE;
    }
}
