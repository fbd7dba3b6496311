//! Fault F4 (testing.md): a working set larger than the pools. The cache never evicts what
//! the last frame used and defers the requests it cannot take (`VolumeCache::insert` refuses
//! them, counted as `pool_full`); this controller then coarsens the volume's LOD until what
//! the rays ask for fits, so the picture gets coarser, never holey, and the requests stop.
//!
//! The volume's cone slope is multiplied by [`LodControl::scale`] (≥ 1; the twin's
//! `volume_hits` and WGSL `volume_ray` multiply by the same `lod_scale`):
//!
//! - **raise**: a frame whose insertions were refused multiplies the scale by [`STEP`] (√2:
//!   a voxel may cover √2 more pixels, about half the bricks of a surface), then holds for
//!   [`HOLD`] frames, the feedback latency, so the refusals of frames drawn at the old scale
//!   do not raise it again;
//! - **probe down**: after [`LodControl::wait`] calm frames it divides the scale by `STEP`.
//!   If that brings refusals back within `wait` frames the probe failed: the scale goes up
//!   again and the wait doubles (up to [`MAX_WAIT`]), so a view that fits only at the
//!   coarser scale settles there with rarer and rarer probes instead of oscillating every
//!   few frames. A probe that holds resets the wait, so a view that fits again (the camera
//!   moved away) walks back to scale 1 in about `HOLD + BASE_WAIT` frames per step.
//!
//! [`LodControl::settled`] says whether the scale is final for a still camera: 1, or a probe
//! from it has failed (the view provably does not fit one step finer), or it is the cap.

/// Factor of one raise or probe.
pub const STEP: f32 = std::f32::consts::SQRT_2;
/// Largest scale (a voxel may cover 256 × `lod_bias` pixels): past it the pools are
/// reported full (`pool_limited`).
pub const MAX_SCALE: f32 = 256.0;
/// Frames after a change in which refusals are ignored (feedback is 2–3 frames late).
pub const HOLD: u32 = 4;
/// Calm frames before the first probe down, and after a probe that held.
pub const BASE_WAIT: u32 = 8;
/// The longest wait between probes after repeated failures.
pub const MAX_WAIT: u32 = 64;

/// One volume's LOD coarsening under pool pressure.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LodControl {
    scale: f32,
    hold: u32,
    calm: u32,
    wait: u32,
    /// Frames left in which a refusal counts as the last probe's failure (0: no probe).
    probing: u32,
    /// The last probe from this scale failed.
    proven: bool,
    /// The camera (eye, forward) the proof was made for.
    view: Option<([f64; 3], [f32; 3])>,
}

impl Default for LodControl {
    fn default() -> Self {
        LodControl { scale: 1.0, hold: 0, calm: 0, wait: BASE_WAIT, probing: 0, proven: false, view: None }
    }
}

impl LodControl {
    /// The cone-slope multiplier of the volume (1: the camera's own LOD).
    pub fn scale(&self) -> f32 {
        self.scale
    }

    /// Frames between probes now.
    pub fn wait(&self) -> u32 {
        self.wait
    }

    /// The scale will not change while the view stays as it is (see the module docs).
    pub fn settled(&self) -> bool {
        self.hold == 0 && self.probing == 0 && (self.scale <= 1.0 || self.proven || self.scale >= MAX_SCALE)
    }

    /// The camera of this frame: a failed probe proves a scale only for the view it was made
    /// in, so a moved camera probes down again after the base wait (a stream that converges
    /// within a few frames of a move otherwise kept the last view's coarser scale).
    pub fn view(&mut self, eye: [f64; 3], forward: [f32; 3]) {
        if self.view.is_some_and(|v| v != (eye, forward)) {
            self.proven = false;
            self.wait = BASE_WAIT;
        }
        self.view = Some((eye, forward));
    }

    /// At the cap and still refusing: the pools cannot hold even the coarsest view allowed.
    pub fn at_cap(&self) -> bool {
        self.scale >= MAX_SCALE
    }

    /// One frame of insertions, `refused` of them refused because the pools held only
    /// current data. Returns whether the scale changed.
    pub fn update(&mut self, refused: u64) -> bool {
        if self.hold > 0 {
            self.hold -= 1;
            return false;
        }
        if refused > 0 {
            self.calm = 0;
            if self.probing > 0 {
                // The probe brought the overflow back: this scale is the finest that fits.
                self.probing = 0;
                self.wait = (self.wait * 2).min(MAX_WAIT);
                self.proven = true;
            } else {
                self.proven = false;
            }
            if self.scale < MAX_SCALE {
                self.scale = (self.scale * STEP).min(MAX_SCALE);
                self.hold = HOLD;
                return true;
            }
            return false;
        }
        self.calm += 1;
        if self.probing > 0 {
            self.probing -= 1;
            if self.probing > 0 {
                return false;
            }
            // The probe held: probe the next step down now (its frames were calm).
            self.wait = BASE_WAIT;
        }
        if self.scale > 1.0 && self.calm >= self.wait {
            self.scale = (self.scale / STEP).max(1.0);
            if self.scale < 1.0 + 1e-4 {
                self.scale = 1.0;
            }
            self.hold = HOLD;
            self.calm = 0;
            self.probing = self.wait;
            self.proven = false;
            return true;
        }
        false
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A model pool: the working set at scale `s` is `need / s²` bricks (a surface).
    fn run(need: f64, capacity: f64, frames: u32) -> (LodControl, Vec<f32>) {
        let mut c = LodControl::default();
        let mut scales = Vec::new();
        // Feedback 2 frames late: the refusals of frame f come from the scale of frame f − 2.
        let mut history = vec![1.0f32; 2];
        for _ in 0..frames {
            let seen = history[history.len() - 2];
            let refused = if need / (seen as f64).powi(2) > capacity { 1 } else { 0 };
            c.update(refused);
            history.push(c.scale());
            scales.push(c.scale());
        }
        (c, scales)
    }

    #[test]
    fn a_view_that_fits_never_coarsens() {
        let (c, scales) = run(100.0, 128.0, 500);
        assert!(scales.iter().all(|&s| s == 1.0));
        assert!(c.settled());
    }

    #[test]
    fn an_overflow_raises_the_scale_until_it_fits_and_settles_without_oscillating() {
        // Needs 1000 bricks at scale 1, holds 128: fits from scale √(1000/128) ≈ 2.8, so
        // 2√2 (three steps) is the finest that fits.
        let (c, scales) = run(1000.0, 128.0, 2000);
        assert!((c.scale() - 2.0 * STEP).abs() < 1e-4, "settled at {}", c.scale());
        assert!(c.settled());
        // Probes (one step down and back) get rarer: in the last 1000 frames at most
        // 1000 / MAX_WAIT of them.
        let changes = scales[1000..].windows(2).filter(|w| w[0] != w[1]).count();
        assert!(changes <= 2 * (1000 / MAX_WAIT as usize) + 2, "{changes} changes in 1000 frames");
    }

    #[test]
    fn when_the_view_fits_again_the_scale_walks_back_to_one() {
        let mut c = LodControl::default();
        for _ in 0..200 {
            c.update(1);
        }
        assert!(c.at_cap());
        let mut frames = 0;
        // Until the last probe (to 1) has held.
        while c.scale() > 1.0 || !c.settled() {
            c.update(0);
            frames += 1;
            assert!(frames < 16 * (BASE_WAIT + HOLD + MAX_WAIT), "no way back");
        }
        // 16 steps from 256, the first after at most MAX_WAIT calm frames.
        assert!(frames <= MAX_WAIT + 16 * (BASE_WAIT + HOLD + 1), "{frames} frames back to 1");
        assert_eq!(c.scale(), 1.0);
    }
}
