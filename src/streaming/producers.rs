//! The threads that producer tasks run on, and the hand-off of their tiles to the frame.
//!
//! Producer tasks run on the engine's own thread pool, not on Bevy's `AsyncComputeTaskPool`:
//! a producer may block (a store's read waits on a disk or a network, `crate::store`), and
//! Bevy finishes its own work on that pool (screenshots, pipeline compilation). Measured: a
//! store slowed to 40 ms per read held a screenshot back for more than 32 frames there
//! (`tests/store_faults.rs`). Finished tiles land in a per-volume inbox the `Produce` stage
//! drains, waiting for the frame's tasks at most its time budget (all of them when
//! `StreamingConfig::deterministic`); a volume that goes away cancels its tasks that have
//! not started.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Condvar, Mutex};

use bevy::prelude::Resource;

use crate::cache::ProducedTile;

/// The producer threads: half the cores, at least 2 (a blocked read leaves one running).
#[derive(Resource, Clone)]
pub struct ProducerThreads(Arc<rayon::ThreadPool>);

impl Default for ProducerThreads {
    fn default() -> Self {
        let cores = std::thread::available_parallelism().map_or(2, |n| n.get());
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads((cores / 2).max(2))
            .thread_name(|i| format!("gigavoxels-produce-{i}"))
            .build()
            .expect("the producer threads");
        ProducerThreads(Arc::new(pool))
    }
}

/// One volume's tasks: how many are out, the tiles they finished (with the signal of each
/// arrival), and the flag that cancels those not started yet (set when the volume's stream is
/// dropped).
#[derive(Default)]
pub struct Inbox {
    done: Arc<(Mutex<Vec<ProducedTile>>, Condvar)>,
    cancelled: Arc<AtomicBool>,
    pub in_flight: usize,
}

impl Inbox {
    /// Runs `task` on `threads`; its tile arrives in [`Inbox::drain`].
    pub fn spawn(&mut self, threads: &ProducerThreads, task: impl FnOnce() -> ProducedTile + Send + 'static) {
        let (done, cancelled) = (self.done.clone(), self.cancelled.clone());
        self.in_flight += 1;
        threads.0.spawn(move || {
            if cancelled.load(Ordering::Relaxed) {
                return;
            }
            let tile = task();
            done.0.lock().unwrap_or_else(|p| p.into_inner()).push(tile);
            done.1.notify_all();
        });
    }

    /// Blocks until every task spawned has finished, or `deadline` has passed: the Produce
    /// stage spends its time budget waiting, so a tile whose task ends within it lands in
    /// this frame rather than the next (one frame less per tree level to converge). With no
    /// deadline (`StreamingConfig::deterministic`) it waits for all: a task cannot vanish
    /// while its inbox lives (only a dropped inbox cancels, and a task that panics aborts
    /// the process: the pool has no panic handler).
    pub fn wait(&self, deadline: Option<std::time::Instant>) {
        let (done, arrived) = &*self.done;
        let mut tiles = done.lock().unwrap_or_else(|p| p.into_inner());
        while tiles.len() < self.in_flight {
            tiles = match deadline {
                None => arrived.wait(tiles).unwrap_or_else(|p| p.into_inner()),
                Some(d) => {
                    let Some(left) = d.checked_duration_since(std::time::Instant::now()).filter(|l| !l.is_zero()) else { return };
                    arrived.wait_timeout(tiles, left).unwrap_or_else(|p| p.into_inner()).0
                }
            };
        }
    }

    /// The tiles finished since the last call.
    pub fn drain(&mut self) -> Vec<ProducedTile> {
        let tiles = std::mem::take(&mut *self.done.0.lock().unwrap_or_else(|p| p.into_inner()));
        self.in_flight -= tiles.len();
        tiles
    }
}

impl Drop for Inbox {
    fn drop(&mut self) {
        self.cancelled.store(true, Ordering::Relaxed);
    }
}
