//! The Request and Produce stages (paper §5.3, §6): the rays' requests and the chained
//! ones (`crate::cache::volume_cache`'s `chain`) become producer tasks; finished tiles are
//! inserted within the frame's caps, and what they chain is spawned in the same frame while
//! its time budget lasts, so a fast producer refines several levels per feedback round trip.

use bevy::prelude::*;

use super::{ProducerThreads, StreamStats, VolumeStream};
use crate::cache::stream::screen_score;
use crate::cache::{Insert, RequestView, produce_tile};
use crate::components::{InvalidTransform, Residency, ValidCamera};
use crate::reference::preload::CentreLod;
use crate::structure::RefinePolicy;

/// The active camera's last usable state as the requests see it (none yet: unordered,
/// unchained).
fn request_view(cameras: &Query<(&Camera, &ValidCamera)>) -> Option<RequestView> {
    let (c, v) = cameras.iter().find(|(c, _)| c.is_active)?;
    let size = c.physical_viewport_size()?;
    Some(RequestView { frame: v.frame, width: size.x, height: size.y, lod_bias: v.settings.lod_bias })
}

/// Spawns up to `room` of a volume's requests (the rays', then the chained ones) as
/// producer tasks; returns how many.
fn spawn_requests(s: &mut VolumeStream, room: usize, view: Option<&RequestView>, threads: &ProducerThreads, gpu: bool) -> usize {
    let (n, wfv) = (s.volume.cache.info().n, s.volume.world_from_volume);
    let taken = s.volume.cache.take_requests(room, s.volume.producer.as_ref(), |k| view.map_or(0.0, |v| screen_score(&v.frame, &wfv, n, k)));
    for &(node, key) in &taken {
        let (producer, tier, ram_key) = (s.volume.producer.clone(), s.volume.ram.clone(), s.volume.ram_key);
        s.tasks.spawn(threads, move || produce_tile(&tier, ram_key, producer.as_ref(), node, key, gpu));
    }
    s.taken += taken.len();
    taken.len()
}

pub(super) fn request_production(
    residency: Res<Residency>,
    cameras: Query<(&Camera, &ValidCamera)>,
    mut streams: Query<(&mut VolumeStream, &GlobalTransform), Without<InvalidTransform>>,
    mut stats: ResMut<StreamStats>,
    threads: Res<ProducerThreads>,
) {
    let Residency::Streaming(config) = &*residency else { return };
    let view = request_view(&cameras);
    for (mut s, xf) in &mut streams {
        s.volume.place(xf.affine());
        s.volume.cache.set_chain_levels(config.chain_levels);
        s.taken = 0;
        let room = config.max_requests.saturating_sub(s.tasks.in_flight + s.ready.len());
        stats.0.requests += spawn_requests(&mut s, room, view.as_ref(), &threads, config.gpu_producers) as u64;
    }
}

pub(super) fn collect_production(
    residency: Res<Residency>,
    cameras: Query<(&Camera, &ValidCamera)>,
    mut streams: Query<&mut VolumeStream>,
    mut stats: ResMut<StreamStats>,
    threads: Res<ProducerThreads>,
) {
    let Residency::Streaming(config) = &*residency else { return };
    (stats.0.lod_scale, stats.0.lod_settled) = (1.0, true);
    let view = request_view(&cameras);
    // The frame's time budget covers waiting for this frame's tasks, all volumes together.
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs_f64(config.produce_budget_ms * 1e-3);
    for mut s in &mut streams {
        let s = &mut *s;
        let before = s.volume.cache.counters;
        let lod = view.as_ref().map(|v| CentreLod(v.lod(&s.volume)));
        if let Some(v) = &view {
            s.volume.lod.view(v.frame.position.to_array(), v.frame.forward.to_array());
        }
        // The byte cap and the time budget bind from the second insertion on (a cap below
        // one tile still progresses). The budget bounds the waiting (`deadline`, shared by
        // all volumes) and, on its own, each round's inserting, counted from the wait's end:
        // a later round starts only before the deadline, so each volume inserts for at most
        // one budget past it. Counted from the frame's start instead, a frame whose wait spent
        // the budget on tasks still running inserted one finished tile and left the rest (a
        // full producer queue: the scan2048 overview at 256² landed one tile a frame, 63 of
        // 64 requests in flight or waiting).
        let mut budget = config.max_upload_bytes;
        let mut first = true;
        // Wait, insert, chain (`chain_levels`) and spawn the chained requests, until nothing
        // is chained, the frame's request cap is spent or the time budget is.
        loop {
            s.tasks.wait((!config.deterministic).then_some(deadline));
            for done in s.tasks.drain() {
                if done.from_ram {
                    stats.0.ram_hits += 1;
                } else {
                    stats.0.ram_misses += 1;
                }
                s.ready.push(done);
            }
            // Coarser first, as requested, then in key order (not the order the threads
            // finished in), popped from the back.
            s.ready.sort_by_key(|p| std::cmp::Reverse(p.parent_key));
            let start = std::time::Instant::now();
            while let Some(p) = s.ready.last() {
                let bytes = s.volume.cache.upload_bytes(p, s.volume.producer.as_ref());
                let over_time = !config.deterministic && start.elapsed().as_secs_f64() * 1e3 > config.produce_budget_ms;
                if (bytes > budget || over_time) && !first {
                    break;
                }
                first = false;
                let p = s.ready.pop().unwrap();
                if let Insert::Inserted { .. } = s.volume.cache.insert(&p, s.volume.producer.as_ref()) {
                    budget = budget.saturating_sub(bytes);
                }
            }
            let chained = s.volume.cache.chain(lod.as_ref().map(|l| l as &dyn RefinePolicy));
            let out_of_time = !config.deterministic && std::time::Instant::now() >= deadline;
            let room = config.max_requests.saturating_sub(s.taken.max(s.tasks.in_flight + s.ready.len()));
            if chained == 0 || out_of_time || room == 0 || !s.ready.is_empty() {
                if out_of_time {
                    // Guesses are for fast producers: what did not fit this frame is dropped.
                    s.volume.cache.drop_chained();
                }
                break;
            }
            let spawned = spawn_requests(s, room, view.as_ref(), &threads, config.gpu_producers);
            stats.0.requests += spawned as u64;
            if spawned == 0 {
                break;
            }
        }
        let after = s.volume.cache.counters;
        let refused = after.pool_full - before.pool_full;
        stats.0.pool_full += refused;
        // The exact mode has its own answer to full pools (it gives way to coarser data).
        if !config.exact {
            s.volume.lod.update(refused);
        }
        stats.0.lod_scale = stats.0.lod_scale.max(s.volume.lod.scale());
        stats.0.lod_settled &= s.volume.lod.settled();
        stats.0.lod_capped |= refused > 0 && (config.exact || s.volume.lod.at_cap());
        stats.0.produced += after.bricks_produced - before.bricks_produced;
        stats.0.evicted += after.tiles_evicted - before.tiles_evicted;
        stats.0.failed += after.failed - before.failed;
        stats.0.retried += after.retried - before.retried;
        stats.0.retrying += s.volume.cache.retrying();
        let read = s.volume.producer.bytes_read();
        stats.0.read_bytes += read.saturating_sub(s.read);
        s.read = read;
        stats.0.in_flight += (s.tasks.in_flight + s.ready.len()) as u64;
    }
}
