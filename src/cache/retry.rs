//! Tiles whose production failed, tried again later (fault F3: slow or failing reads).
//!
//! A store's read can fail for a while (a server restarting, a network outage the client's
//! own retries did not outlast) or for good (a corrupt chunk). A failed tile is therefore
//! not given up at once: its parent is held terminal (drawn with its own, coarser brick)
//! and released [`RETRY_FRAMES`] frames later, then after twice as many frames, and so on;
//! the [`MAX_TILE_ATTEMPTS`]-th failure gives it up for good. Holding the parent terminal
//! matters: a ray asks for one node per frame, the first it needs, so a parent that stayed
//! requestable would keep the rays behind it from asking for anything else until it was
//! given up. While a tile is held, and for [`RETRY_FRAMES`] frames after its release (the
//! feedback's round trip, in which its request comes back), the stream has not converged
//! ([`Retries::retrying`]). Attempts are counted in feedback frames, the cache's only clock,
//! so the CPU twin and the Bevy stages retry alike.

use std::collections::HashMap;

use crate::structure::NodeKey;

/// Failures that give a tile up.
pub const MAX_TILE_ATTEMPTS: u32 = 5;
/// Frames before the first retry; each later retry waits twice as long (4, 8, 16, 32: the
/// fifth attempt comes 60 frames after the first).
pub const RETRY_FRAMES: u64 = 4;

#[derive(Clone, Copy, Debug)]
struct Attempts {
    failed: u32,
    /// The frame the parent is released at.
    release: u64,
    /// The parent's node index while it is held terminal.
    held: Option<u32>,
}

/// The failed tiles of one volume, by parent key (a key keeps its history when its node is
/// evicted and made resident again).
#[derive(Clone, Debug, Default)]
pub struct Retries {
    tiles: HashMap<NodeKey, Attempts>,
}

impl Retries {
    /// Records a failure at `frame` of the tile under node `index` (key `key`); true when
    /// that gives the tile up. Otherwise the node is to be held terminal until released.
    pub fn failed(&mut self, key: NodeKey, index: u32, frame: u64) -> bool {
        let a = self.tiles.entry(key).or_insert(Attempts { failed: 0, release: 0, held: None });
        a.failed = a.failed.saturating_add(1);
        a.release = frame + (RETRY_FRAMES << (a.failed - 1).min(16));
        let given_up = a.failed >= MAX_TILE_ATTEMPTS;
        a.held = (!given_up).then_some(index);
        given_up
    }

    /// `key`'s tile is resident: its failures are forgotten.
    pub fn succeeded(&mut self, key: NodeKey) {
        if !self.tiles.is_empty() {
            self.tiles.remove(&key);
        }
    }

    /// The held nodes whose wait ends at `frame`: (key, node index), no longer held.
    pub fn release_due(&mut self, frame: u64) -> Vec<(NodeKey, u32)> {
        let mut due = Vec::new();
        for (k, a) in self.tiles.iter_mut() {
            if a.held.is_some() && frame >= a.release {
                due.push((*k, a.held.take().expect("held")));
            }
        }
        due
    }

    /// `key`'s tile failed and waits for its next attempt at `frame`.
    pub fn waiting(&self, key: NodeKey, frame: u64) -> bool {
        self.tiles.get(&key).is_some_and(|a| a.failed < MAX_TILE_ATTEMPTS && frame < a.release)
    }

    /// `key`'s tile was given up.
    pub fn given_up(&self, key: NodeKey) -> bool {
        self.tiles.get(&key).is_some_and(|a| a.failed >= MAX_TILE_ATTEMPTS)
    }

    /// Tiles held at `frame`, or released less than [`RETRY_FRAMES`] frames before it.
    pub fn retrying(&self, frame: u64) -> u64 {
        self.tiles.values().filter(|a| a.failed < MAX_TILE_ATTEMPTS && (a.held.is_some() || frame < a.release + RETRY_FRAMES)).count() as u64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn attempts_back_off_and_give_up() {
        let mut r = Retries::default();
        let k = NodeKey { level: 3, coord: [1, 2, 3] };
        let mut frame = 10;
        let mut waits = Vec::new();
        for attempt in 1..=MAX_TILE_ATTEMPTS {
            let gave_up = r.failed(k, 77, frame);
            assert_eq!(gave_up, attempt == MAX_TILE_ATTEMPTS);
            if gave_up {
                break;
            }
            let start = frame;
            loop {
                assert_eq!(r.retrying(frame), 1);
                let due = r.release_due(frame);
                if !due.is_empty() {
                    assert_eq!(due, vec![(k, 77)]);
                    break;
                }
                assert!(r.waiting(k, frame));
                frame += 1;
            }
            waits.push(frame - start);
        }
        assert_eq!(waits, vec![4, 8, 16, 32]);
        assert!(r.given_up(k) && !r.waiting(k, frame) && r.retrying(frame) == 0 && r.release_due(frame + 100).is_empty());
        r.succeeded(k);
        assert!(!r.given_up(k));
    }
}
