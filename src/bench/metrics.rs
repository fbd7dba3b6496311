//! Error and time statistics of the bench.
//!
//! Error is measured on the displayed picture (sRGB, 8 bits, as FLIP expects): RMSE and max
//! over the colour channels in [0, 1], PSNR in dB, and FLIP (nv-flip, default 67 pixels per
//! degree) mean and 95th percentile. Times are medians and 95th percentiles (nearest rank).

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
