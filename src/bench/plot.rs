//! PNG plots of the bench, drawn directly into an RGB image (no plotting dependency): FLIP
//! mean against time relative to the interleaved reference (log scale) per scene — gigavoxels' sweep points in blue, its Pareto
//! front joined in orange, the baseline setting in green, the dense baseline in red — with
//! tick labels in a 3×5 pixel font.

use image::{Rgb, RgbImage};

use super::SceneResult;
use super::metrics::pareto_front;

const W: u32 = 640;
const H: u32 = 400;
const LEFT: i32 = 70;
const RIGHT: i32 = 20;
const TOP: i32 = 40;
const BOTTOM: i32 = 50;
const SCALE: i32 = 2;

pub const BG: Rgb<u8> = Rgb([255, 255, 255]);
pub const AXIS: Rgb<u8> = Rgb([40, 40, 40]);
pub const GRID: Rgb<u8> = Rgb([225, 225, 225]);
pub const SWEEP: Rgb<u8> = Rgb([40, 90, 200]);
pub const FRONT: Rgb<u8> = Rgb([240, 140, 20]);
const BASE: Rgb<u8> = Rgb([30, 160, 60]);
const DENSE: Rgb<u8> = Rgb([210, 40, 40]);

/// 3×5 glyphs, rows top to bottom, 3 bits each (MSB left).
fn glyph(c: char) -> [u8; 5] {
    match c.to_ascii_lowercase() {
        '0' => [7, 5, 5, 5, 7],
        '1' => [2, 6, 2, 2, 7],
        '2' => [7, 1, 7, 4, 7],
        '3' => [7, 1, 7, 1, 7],
        '4' => [5, 5, 7, 1, 1],
        '5' => [7, 4, 7, 1, 7],
        '6' => [7, 4, 7, 5, 7],
        '7' => [7, 1, 1, 2, 2],
        '8' => [7, 5, 7, 5, 7],
        '9' => [7, 5, 7, 1, 7],
        '.' => [0, 0, 0, 0, 2],
        ',' => [0, 0, 0, 2, 4],
        '-' => [0, 0, 7, 0, 0],
        '/' => [1, 1, 2, 4, 4],
        ':' => [0, 2, 0, 2, 0],
        '(' => [2, 4, 4, 4, 2],
        ')' => [2, 1, 1, 1, 2],
        '=' => [0, 7, 0, 7, 0],
        '_' => [0, 0, 0, 0, 7],
        '%' => [5, 1, 2, 4, 5],
        'a' => [2, 5, 7, 5, 5],
        'b' => [6, 5, 6, 5, 6],
        'c' => [3, 4, 4, 4, 3],
        'd' => [6, 5, 5, 5, 6],
        'e' => [7, 4, 6, 4, 7],
        'f' => [7, 4, 6, 4, 4],
        'g' => [3, 4, 5, 5, 3],
        'h' => [5, 5, 7, 5, 5],
        'i' => [7, 2, 2, 2, 7],
        'j' => [1, 1, 1, 5, 2],
        'k' => [5, 5, 6, 5, 5],
        'l' => [4, 4, 4, 4, 7],
        'm' => [5, 7, 7, 5, 5],
        'n' => [6, 5, 5, 5, 5],
        'o' => [2, 5, 5, 5, 2],
        'p' => [6, 5, 6, 4, 4],
        'q' => [2, 5, 5, 6, 3],
        'r' => [6, 5, 6, 5, 5],
        's' => [3, 4, 2, 1, 6],
        't' => [7, 2, 2, 2, 2],
        'u' => [5, 5, 5, 5, 7],
        'v' => [5, 5, 5, 5, 2],
        'w' => [5, 5, 7, 7, 5],
        'x' => [5, 5, 2, 5, 5],
        'y' => [5, 5, 2, 2, 2],
        'z' => [7, 1, 2, 4, 7],
        _ => [0; 5],
    }
}

fn put(img: &mut RgbImage, x: i32, y: i32, c: Rgb<u8>) {
    if x >= 0 && y >= 0 && (x as u32) < img.width() && (y as u32) < img.height() {
        img.put_pixel(x as u32, y as u32, c);
    }
}

/// Text with its top-left corner at (x, y).
pub fn text(img: &mut RgbImage, x: i32, y: i32, s: &str, c: Rgb<u8>) {
    for (i, ch) in s.chars().enumerate() {
        let g = glyph(ch);
        for (row, bits) in g.iter().enumerate() {
            for col in 0..3 {
                if bits & (4 >> col) != 0 {
                    for dy in 0..SCALE {
                        for dx in 0..SCALE {
                            put(img, x + (i as i32 * 4 + col) * SCALE + dx, y + row as i32 * SCALE + dy, c);
                        }
                    }
                }
            }
        }
    }
}

pub fn text_width(s: &str) -> i32 {
    s.chars().count() as i32 * 4 * SCALE
}

pub fn line(img: &mut RgbImage, (x0, y0): (i32, i32), (x1, y1): (i32, i32), c: Rgb<u8>) {
    let n = (x1 - x0).abs().max((y1 - y0).abs()).max(1);
    for i in 0..=n {
        let t = i as f64 / n as f64;
        let (x, y) = ((x0 as f64 + t * (x1 - x0) as f64).round() as i32, (y0 as f64 + t * (y1 - y0) as f64).round() as i32);
        put(img, x, y, c);
        put(img, x, y + 1, c);
    }
}

pub fn dot(img: &mut RgbImage, (x, y): (i32, i32), r: i32, c: Rgb<u8>, square: bool) {
    for dy in -r..=r {
        for dx in -r..=r {
            if square || dx * dx + dy * dy <= r * r {
                put(img, x + dx, y + dy, c);
            }
        }
    }
}

/// FLIP mean against time for one scene's overview measurements.
pub fn error_vs_time(s: &SceneResult, adapter: &str) -> RgbImage {
    let mut img = RgbImage::from_pixel(W, H, BG);
    let rows: Vec<_> = s.rows.iter().filter(|r| r.view == "overview" && r.renderer != "cpu" && r.relative() > 0.0 && r.error.flip_mean.is_finite()).collect();
    let (pw, ph) = (W as i32 - LEFT - RIGHT, H as i32 - TOP - BOTTOM);
    let tmin = rows.iter().map(|r| r.relative()).fold(f64::INFINITY, f64::min);
    let tmax = rows.iter().map(|r| r.relative()).fold(0.0f64, f64::max);
    let (lo, hi) = if tmin.is_finite() && tmax > 0.0 { ((tmin * 0.8).log10().floor(), (tmax * 1.25).log10().ceil()) } else { (0.0, 1.0) };
    let hi = if hi <= lo { lo + 1.0 } else { hi };
    let emax = rows.iter().map(|r| r.error.flip_mean).fold(0.0f64, f64::max).max(1e-3) * 1.15;
    let to_px = |t: f64, e: f64| -> (i32, i32) {
        let x = LEFT + ((t.log10() - lo) / (hi - lo) * pw as f64).round() as i32;
        let y = TOP + ph - (e / emax * ph as f64).round() as i32;
        (x, y)
    };
    // Grid and ticks: decades (and 2, 5) on x, five steps on y.
    let mut d = lo;
    while d <= hi + 1e-9 {
        for k in [1.0, 2.0, 5.0] {
            let t = 10f64.powf(d) * k;
            if t.log10() > hi + 1e-9 {
                continue;
            }
            let (x, _) = to_px(t, 0.0);
            line(&mut img, (x, TOP), (x, TOP + ph), GRID);
            let label = if t >= 1.0 { format!("{t:.0}") } else { format!("{t:.2}") };
            text(&mut img, x - text_width(&label) / 2, TOP + ph + 8, &label, AXIS);
        }
        d += 1.0;
    }
    for i in 0..=5 {
        let e = emax * i as f64 / 5.0;
        let (_, y) = to_px(10f64.powf(lo), e);
        line(&mut img, (LEFT, y), (LEFT + pw, y), GRID);
        let label = format!("{e:.3}");
        text(&mut img, LEFT - 6 - text_width(&label), y - 5, &label, AXIS);
    }
    line(&mut img, (LEFT, TOP + ph), (LEFT + pw, TOP + ph), AXIS);
    line(&mut img, (LEFT, TOP), (LEFT, TOP + ph), AXIS);
    text(&mut img, LEFT + pw / 2 - text_width("time / reference (log)") / 2, H as i32 - 18, "time / reference (log)", AXIS);
    text(&mut img, 8, 8, &format!("{}: flip mean vs time", s.scene), AXIS);
    let short: String = adapter.chars().take(40).collect();
    text(&mut img, W as i32 - RIGHT - text_width(&short), 8, &short, AXIS);
    // Legend.
    let legend = [("gigavoxels", SWEEP), ("pareto front", FRONT), ("baseline", BASE), ("dense", DENSE)];
    let mut lx = LEFT + 8;
    for (name, c) in legend {
        dot(&mut img, (lx, TOP - 12), 3, c, name == "dense");
        text(&mut img, lx + 8, TOP - 17, name, AXIS);
        lx += 16 + text_width(name) + 12;
    }
    // The front, joined in time order.
    let gv: Vec<_> = rows.iter().filter(|r| r.renderer == "gigavoxels").collect();
    let pts: Vec<(f64, f64)> = gv.iter().map(|r| (r.relative(), r.error.flip_mean)).collect();
    let mut front: Vec<(f64, f64)> = pareto_front(&pts).into_iter().map(|i| pts[i]).collect();
    front.sort_by(|a, b| a.0.total_cmp(&b.0));
    for w in front.windows(2) {
        line(&mut img, to_px(w[0].0, w[0].1), to_px(w[1].0, w[1].1), FRONT);
    }
    for r in &rows {
        let p = to_px(r.relative(), r.error.flip_mean);
        match (r.renderer.as_str(), r.knob.as_str()) {
            ("dense", _) => dot(&mut img, p, 4, DENSE, true),
            (_, "baseline") => dot(&mut img, p, 5, BASE, false),
            _ => dot(&mut img, p, 4, if r.pareto { FRONT } else { SWEEP }, false),
        }
    }
    img
}
