//! A picture of a response curve, as in Debevec & Malik's Figure 2: code value (vertical, 0 at
//! the bottom) against log exposure `ln X` (horizontal), one curve per channel in its own
//! colour, with a grid, numbered ticks, axis titles and a legend.

use inlay_core::draw::{draw_text, draw_text_vertical, line, text_width, GLYPH_H};
use inlay_core::Image;

use crate::codes::{MERGE_MAX_CODE, MERGE_MIN_CODE};
use crate::response::{Response, LEVELS};

/// Room for the tick numbers and the vertical axis title, pixels.
const LEFT: usize = 74;
/// Room for the tick numbers and the horizontal axis title.
const BOTTOM: usize = 46;
/// Room for the title and legend.
const TOP: usize = 28;
const RIGHT: usize = 16;
/// Font pixels are drawn as squares of this many image pixels.
const FONT: usize = 2;
const BACKGROUND: [u8; 3] = [255, 255, 255];
const GRID: [u8; 3] = [220, 220, 220];
const AXIS: [u8; 3] = [60, 60, 60];
const CURVE_COLOURS: [[u8; 3]; 3] = [[220, 30, 30], [20, 160, 40], [30, 60, 220]];
/// The smallest picture the labels fit in.
const MIN_SIZE: (usize, usize) = (240, 160);

/// Draws `response` into a `width × height` RGB image (at least 240 × 160).
pub fn plot_response(response: &Response, width: usize, height: usize) -> Image<[u8; 3]> {
    let (width, height) = (width.max(MIN_SIZE.0), height.max(MIN_SIZE.1));
    let mut img = Image::new(width, height, BACKGROUND);
    // Horizontal range: g over the code values the merge uses, so that a steep extrapolated
    // tail (codes never observed) does not squash the curve.
    let (zlo, zhi) = (MERGE_MIN_CODE as usize, MERGE_MAX_CODE as usize);
    let vals = response.log_exposure.iter().flat_map(|g| g[zlo..=zhi].iter().copied());
    let (lo, hi) = vals.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)));
    let (lo, hi) = if lo.is_finite() && hi > lo { (lo.floor(), hi.ceil()) } else { (-1.0, 1.0) };
    let (pw, ph) = ((width - LEFT - RIGHT) as f64, (height - TOP - BOTTOM) as f64);
    let px = |g: f64| LEFT as f64 + (g - lo) / (hi - lo) * pw;
    let py = |z: f64| TOP as f64 + (1.0 - z / 255.0) * ph;
    // Ticks: every unit of ln X (every 2nd, 5th … when they would crowd), codes every 32.
    let units = (hi - lo) as usize;
    let room = (pw / (text_width("-00", FONT) as f64 + 8.0)).max(1.0) as usize;
    let step = [1usize, 2, 5, 10, 20, 50].into_iter().find(|s| units / s <= room).unwrap_or(100);
    let mut g = lo;
    while g <= hi + 1e-9 {
        line(&mut img, (px(g), py(0.0)), (px(g), py(255.0)), 1, GRID);
        if (g as i64).rem_euclid(step as i64) == 0 {
            let label = format!("{}", g as i64);
            let x = px(g) as i64 - text_width(&label, FONT) as i64 / 2;
            draw_text(&mut img, x, py(0.0) as i64 + 6, &label, FONT, AXIS);
            line(&mut img, (px(g), py(0.0)), (px(g), py(0.0) + 4.0), 1, AXIS);
        }
        g += 1.0;
    }
    for z in (0..=255).step_by(32).chain([255]) {
        let z = z as f64;
        line(&mut img, (px(lo), py(z)), (px(hi), py(z)), 1, GRID);
        let label = format!("{}", z as i64);
        let x = LEFT as i64 - 8 - text_width(&label, FONT) as i64;
        draw_text(&mut img, x, py(z) as i64 - (GLYPH_H * FONT) as i64 / 2, &label, FONT, AXIS);
    }
    // Axes.
    line(&mut img, (px(lo), py(0.0)), (px(hi), py(0.0)), 2, AXIS);
    line(&mut img, (px(lo), py(0.0)), (px(lo), py(255.0)), 2, AXIS);
    // Titles: the horizontal axis under its numbers, the vertical one turned, the legend on top.
    let xt = "LN EXPOSURE (LN X)";
    let x = LEFT as i64 + (pw as i64 - text_width(xt, FONT) as i64) / 2;
    draw_text(&mut img, x, height as i64 - (GLYPH_H * FONT) as i64 - 6, xt, FONT, AXIS);
    let yt = "CODE VALUE";
    let y = TOP as i64 + (ph as i64 + text_width(yt, FONT) as i64) / 2;
    draw_text_vertical(&mut img, 4, y, yt, FONT, AXIS);
    let title = format!("RESPONSE ({})", response.method.name());
    draw_text(&mut img, LEFT as i64, 8, &title, FONT, AXIS);
    let mut lx = width as i64 - RIGHT as i64 - 3 * (text_width("R", FONT) as i64 + 28);
    for (c, name) in ["R", "G", "B"].iter().enumerate() {
        line(&mut img, (lx as f64, 14.0), (lx as f64 + 14.0, 14.0), 3, CURVE_COLOURS[c]);
        draw_text(&mut img, lx + 18, 8, name, FONT, CURVE_COLOURS[c]);
        lx += text_width("R", FONT) as i64 + 28;
    }
    for (c, curve) in response.log_exposure.iter().enumerate() {
        for z in 1..LEVELS - 2 {
            if curve[z] < lo || curve[z + 1] > hi {
                continue; // outside the plotted range
            }
            let a = (px(curve[z]), py(z as f64));
            let b = (px(curve[z + 1]), py((z + 1) as f64));
            line(&mut img, a, b, 2, CURVE_COLOURS[c]);
        }
    }
    img
}
