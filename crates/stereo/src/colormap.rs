//! The coloured disparity picture: far (small disparity) dark blue → blue → green → yellow →
//! red near (large disparity), linear between [`STOPS`] over the 2nd–98th percentile of the
//! valid disparities; invalid pixels black. A legend strip below the map shows the scale with
//! its disparities (px) and depths (m) at both ends and in the middle.

use inlay_core::draw::{draw_text, text_width};
use inlay_core::Image;

/// The colour map's stops, from far (0) to near (1).
pub const STOPS: [[u8; 3]; 5] =
    [[20, 30, 110], [30, 120, 220], [40, 200, 120], [250, 200, 40], [220, 40, 30]];

/// Height of the legend strip, pixels.
pub const LEGEND_H: usize = 30;

/// The colour of `t` in [0, 1].
pub fn colour(t: f32) -> [u8; 3] {
    let t = t.clamp(0.0, 1.0) * (STOPS.len() - 1) as f32;
    let i = (t.floor() as usize).min(STOPS.len() - 2);
    let f = t - i as f32;
    let (a, b) = (STOPS[i], STOPS[i + 1]);
    [0, 1, 2].map(|c| (a[c] as f32 + (b[c] as f32 - a[c] as f32) * f).round() as u8)
}

/// The 2nd and 98th percentiles of the valid (non-NaN) disparities, if any.
pub fn disparity_range(disparity: &[f32]) -> Option<(f32, f32)> {
    let mut v: Vec<f32> = disparity.iter().copied().filter(|d| !d.is_nan()).collect();
    if v.is_empty() {
        return None;
    }
    v.sort_by(f32::total_cmp);
    let at = |q: f64| v[((v.len() - 1) as f64 * q).round() as usize];
    let (lo, hi) = (at(0.02), at(0.98));
    Some((lo, hi.max(lo + 1.0)))
}

/// The coloured disparity map with its legend; `fb` = focal × baseline (px·m) for the depths.
pub fn disparity_picture(disparity: &[f32], width: usize, height: usize, fb: f64) -> Image<[u8; 3]> {
    let (lo, hi) = disparity_range(disparity).unwrap_or((0.0, 1.0));
    let mut img = Image::new(width, height + LEGEND_H, [0u8; 3]);
    for (o, &d) in img.data.iter_mut().zip(disparity) {
        if !d.is_nan() {
            *o = colour((d - lo) / (hi - lo));
        }
    }
    // Legend: the bar, then labels under its ends and middle.
    let bar_y = height + 2;
    for x in 0..width {
        let c = colour(x as f32 / (width.max(2) - 1) as f32);
        for y in bar_y..bar_y + 10 {
            *img.get_mut(x, y) = c;
        }
    }
    let label = |d: f32| format!("{d:.1}PX {:.3}M", fb / d.max(1e-3) as f64);
    let white = [255u8; 3];
    let ty = (bar_y + 12) as i64;
    let (a, m, b) = (label(lo), label(0.5 * (lo + hi)), label(hi));
    // The largest text that keeps the labels apart on a narrow picture; the middle one goes
    // when even the smallest does not fit.
    let fits = |scale: usize, labels: &[&String]| {
        labels.iter().map(|l| text_width(l, scale)).sum::<usize>() + 8 * (labels.len() - 1) + 2 <= width
    };
    let (scale, middle) = if fits(2, &[&a, &m, &b]) {
        (2, true)
    } else if fits(1, &[&a, &m, &b]) {
        (1, true)
    } else {
        (1, false)
    };
    draw_text(&mut img, 1, ty, &a, scale, white);
    if middle {
        draw_text(&mut img, (width as i64 - text_width(&m, scale) as i64) / 2, ty, &m, scale, white);
    }
    draw_text(&mut img, width as i64 - text_width(&b, scale) as i64 - 1, ty, &b, scale, white);
    img
}
