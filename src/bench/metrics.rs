//! Error and time statistics of the bench.
//!
//! Error is measured on the displayed picture (sRGB, 8 bits, as FLIP expects): RMSE and max
//! over the colour channels in [0, 1], PSNR in dB, and FLIP (nv-flip, default 67 pixels per
//! degree) mean and 95th percentile. Times are medians and 95th percentiles (nearest rank).
//! Host memory is the process's resident set ([`rss_bytes`], [`peak_rss_bytes`]): on a
//! software adapter (lavapipe) the GPU's memory is in it too.

use serde::{Deserialize, Serialize};

use crate::reference::image::Image;

/// Error of a picture against the oracle's.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ImageError {
    pub rmse: f64,
    pub max: f64,
    pub psnr: f64,
    pub flip_mean: f64,
    pub flip_p95: f64,
}

/// FLIP of `test` against `reference`: (mean, 95th percentile).
pub fn flip(reference: &Image, test: &Image) -> (f64, f64) {
    let r = nv_flip::FlipImageRgb8::with_data(reference.width, reference.height, &reference.to_srgb8());
    let t = nv_flip::FlipImageRgb8::with_data(test.width, test.height, &test.to_srgb8());
    let map = nv_flip::flip(r, t, nv_flip::DEFAULT_PIXELS_PER_DEGREE);
    let mut pool = nv_flip::FlipPool::from_image(&map);
    (pool.mean() as f64, pool.get_percentile(0.95, false) as f64)
}

/// Every error metric of `test` against `reference` (same size).
pub fn image_error(reference: &Image, test: &Image) -> ImageError {
    let (rmse, max) = test.srgb_error(reference);
    let (flip_mean, flip_p95) = flip(reference, test);
    ImageError { rmse, max, psnr: test.psnr(reference), flip_mean, flip_p95 }
}

/// Median and 95th percentile (nearest rank) of `values`; NaN for none.
pub fn median_p95(values: &[f64]) -> (f64, f64) {
    let mut v: Vec<f64> = values.iter().copied().filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    v.sort_by(f64::total_cmp);
    let rank = |q: f64| v[((q * v.len() as f64).ceil() as usize).clamp(1, v.len()) - 1];
    (rank(0.5), rank(0.95))
}

/// Indices of the points not dominated in (time, error): no other point is at least as fast
/// and at least as accurate, and strictly better in one. NaN points are never on the front.
pub fn pareto_front(points: &[(f64, f64)]) -> Vec<usize> {
    (0..points.len())
        .filter(|&i| {
            let (ti, ei) = points[i];
            ti.is_finite() && ei.is_finite() && !points.iter().enumerate().any(|(j, &(tj, ej))| j != i && tj <= ti && ej <= ei && (tj < ti || ej < ei))
        })
        .collect()
}

/// The process's resident set, bytes: `/proc/self/statm`'s second field (pages) times the
/// page size. `None` where there is no procfs.
pub fn rss_bytes() -> Option<u64> {
    let statm = std::fs::read_to_string("/proc/self/statm").ok()?;
    let pages: u64 = statm.split_whitespace().nth(1)?.parse().ok()?;
    Some(pages * page_size())
}

/// The page size from the auxiliary vector (`AT_PAGESZ`), else 4 KiB.
fn page_size() -> u64 {
    const AT_PAGESZ: u64 = 6;
    let word = std::mem::size_of::<usize>();
    let auxv = std::fs::read("/proc/self/auxv").unwrap_or_default();
    let read = |c: &[u8]| usize::from_ne_bytes(c.try_into().expect("one word")) as u64;
    auxv.chunks_exact(2 * word).find(|e| read(&e[..word]) == AT_PAGESZ).map_or(4096, |e| read(&e[word..]))
}

/// The resident set's high-water mark since the process started or the last
/// [`reset_peak_rss`], bytes (`VmHWM` of `/proc/self/status`).
pub fn peak_rss_bytes() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let kb: u64 = status.lines().find_map(|l| l.strip_prefix("VmHWM:"))?.trim().trim_end_matches("kB").trim().parse().ok()?;
    Some(kb << 10)
}

/// Resets [`peak_rss_bytes`] to the current resident set (writes 5 to `/proc/self/clear_refs`,
/// Linux 4.0 and later); false where that is refused.
pub fn reset_peak_rss() -> bool {
    std::fs::write("/proc/self/clear_refs", "5").is_ok()
}
