//! Linear RGBA float images, their PNG output (sRGB-encoded) and error metrics.

use std::path::Path;

/// A linear-RGB image with coverage (`1 − transmittance`) in alpha, rows top to bottom.
#[derive(Clone, Debug, PartialEq)]
pub struct Image {
    pub width: u32,
    pub height: u32,
    pub pixels: Vec<[f32; 4]>,
}

/// The sRGB transfer curve.
pub fn linear_to_srgb(x: f32) -> f32 {
    let x = x.clamp(0.0, 1.0);
    if x <= 0.003_130_8 { 12.92 * x } else { 1.055 * x.powf(1.0 / 2.4) - 0.055 }
}

/// Inverse of [`linear_to_srgb`].
pub fn srgb_to_linear(x: f32) -> f32 {
    if x <= 0.040_45 { x / 12.92 } else { ((x + 0.055) / 1.055).powf(2.4) }
}

impl Image {
    pub fn new(width: u32, height: u32) -> Self {
        Image { width, height, pixels: vec![[0.0; 4]; (width * height) as usize] }
    }

    pub fn get(&self, x: u32, y: u32) -> [f32; 4] {
        self.pixels[(y * self.width + x) as usize]
    }

    /// sRGB-encoded 8-bit RGB bytes (the picture as a screen shows it).
    pub fn to_srgb8(&self) -> Vec<u8> {
        self.pixels.iter().flat_map(|p| [0, 1, 2].map(|c| (linear_to_srgb(p[c]) * 255.0).round() as u8)).collect()
    }

    /// Writes an sRGB PNG.
    pub fn save_png(&self, path: &Path) -> Result<(), image::ImageError> {
        image::save_buffer(path, &self.to_srgb8(), self.width, self.height, image::ExtendedColorType::Rgb8)
    }

    /// Root-mean-square and maximum difference of the sRGB-encoded colour in [0,1].
    pub fn srgb_error(&self, other: &Image) -> (f64, f64) {
        assert_eq!((self.width, self.height), (other.width, other.height));
        let (mut sum, mut max) = (0.0f64, 0.0f64);
        for (a, b) in self.pixels.iter().zip(&other.pixels) {
            for c in 0..3 {
                let d = (linear_to_srgb(a[c]) - linear_to_srgb(b[c])) as f64;
                sum += d * d;
                max = max.max(d.abs());
            }
        }
        ((sum / (self.pixels.len() * 3) as f64).sqrt(), max)
    }

    /// PSNR in dB of the sRGB colour against `reference`.
    pub fn psnr(&self, reference: &Image) -> f64 {
        let (rmse, _) = self.srgb_error(reference);
        if rmse == 0.0 { f64::INFINITY } else { 20.0 * (1.0 / rmse).log10() }
    }

    /// True when every channel of every pixel is finite.
    pub fn is_finite(&self) -> bool {
        self.pixels.iter().all(|p| p.iter().all(|x| x.is_finite()))
    }
}
