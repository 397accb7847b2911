//! A picture of a response curve: code value (vertical, 0 at the bottom) against log exposure
//! (horizontal), as in Debevec & Malik's Figure 2, one curve per channel in its own colour,
//! with a grid line at every unit of `ln X`.

use inlay_core::Image;

use crate::codes::{MERGE_MAX_CODE, MERGE_MIN_CODE};
use crate::response::{Response, LEVELS};

/// Margin around the plot area, pixels.
const MARGIN: usize = 24;
const BACKGROUND: [u8; 3] = [255, 255, 255];
const GRID: [u8; 3] = [220, 220, 220];
const AXIS: [u8; 3] = [60, 60, 60];
const CURVE_COLOURS: [[u8; 3]; 3] = [[220, 30, 30], [20, 160, 40], [30, 60, 220]];

fn put(img: &mut Image<[u8; 3]>, x: i64, y: i64, c: [u8; 3]) {
    if x >= 0 && y >= 0 && (x as usize) < img.width && (y as usize) < img.height {
        *img.get_mut(x as usize, y as usize) = c;
    }
}

/// A line 2 pixels thick from (x0, y0) to (x1, y1) (DDA).
fn line(img: &mut Image<[u8; 3]>, (x0, y0): (f64, f64), (x1, y1): (f64, f64), c: [u8; 3]) {
    let steps = (x1 - x0).abs().max((y1 - y0).abs()).ceil().max(1.0) as usize;
    for s in 0..=steps {
        let t = s as f64 / steps as f64;
        let (x, y) = (x0 + (x1 - x0) * t, y0 + (y1 - y0) * t);
        let (xi, yi) = (x.round() as i64, y.round() as i64);
        for (dx, dy) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
            put(img, xi + dx, yi + dy, c);
        }
    }
}

/// Draws `response` into a `width × height` RGB image (at least 64 × 64).
pub fn plot_response(response: &Response, width: usize, height: usize) -> Image<[u8; 3]> {
    let (width, height) = (width.max(64), height.max(64));
    let mut img = Image::new(width, height, BACKGROUND);
    // Horizontal range: g over the code values the merge uses, so that a steep extrapolated
    // tail (codes never observed) does not squash the curve.
    let (zlo, zhi) = (MERGE_MIN_CODE as usize, MERGE_MAX_CODE as usize);
    let vals = response.log_exposure.iter().flat_map(|g| g[zlo..=zhi].iter().copied());
    let (lo, hi) = vals.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)));
    let (lo, hi) = if lo.is_finite() && hi > lo { (lo.floor(), hi.ceil()) } else { (-1.0, 1.0) };
    let (pw, ph) = ((width - 2 * MARGIN) as f64, (height - 2 * MARGIN) as f64);
    let px = |g: f64| MARGIN as f64 + (g - lo) / (hi - lo) * pw;
    let py = |z: f64| MARGIN as f64 + (1.0 - z / 255.0) * ph;
    // Grid: every unit of ln X, and code values every 32.
    let mut g = lo;
    while g <= hi {
        line(&mut img, (px(g), py(0.0)), (px(g), py(255.0)), GRID);
        g += 1.0;
    }
    for z in (0..=255).step_by(32) {
        line(&mut img, (px(lo), py(z as f64)), (px(hi), py(z as f64)), GRID);
    }
    // Axes, with ln X = 0 marked.
    line(&mut img, (px(lo), py(0.0)), (px(hi), py(0.0)), AXIS);
    line(&mut img, (px(lo), py(0.0)), (px(lo), py(255.0)), AXIS);
    if lo < 0.0 && hi > 0.0 {
        line(&mut img, (px(0.0), py(0.0)), (px(0.0), py(8.0)), AXIS);
    }
    for (c, curve) in response.log_exposure.iter().enumerate() {
        for z in 1..LEVELS - 2 {
            if curve[z] < lo || curve[z + 1] > hi {
                continue; // outside the plotted range
            }
            let a = (px(curve[z]), py(z as f64));
            let b = (px(curve[z + 1]), py((z + 1) as f64));
            line(&mut img, a, b, CURVE_COLOURS[c]);
        }
    }
    img
}
