//! Finding the mirror ball's circle in a photo: a gradient-direction ("2-1") Hough transform
//! (Ballard 1981; Kimme, Ballard & Sklansky 1975) followed by a least-squares circle fit
//! (Kåsa 1976) to the edge points on the found circle.
//!
//! Steps: (1) log-luminance grey image, box-downsampled to at most [`DETECT_MAX_SIZE`] pixels
//! on its long side; (2) Sobel gradients, edges = the strongest [`EDGE_FRACTION`] of pixels;
//! (3) every edge votes for (centre, radius) along its gradient line at distances
//! `r_min..r_max` (both directions), each vote `1/(2πr)` so that a score measures how much of a
//! circle's outline is present; (4) the best cell after a 3×3×3 box blur; (5) at full
//! resolution, on each of
//! 720 rays the outermost strong peak of the radial derivative within [`FIT_BAND_PX`] of the
//! circle (sub-pixel by a parabola), then a Kåsa fit with one round of outlier rejection,
//! iterated twice.

use inlay_core::color::luminance;
use inlay_core::{Image, Rgb};

use crate::ball::BallCircle;
use crate::error::ProbeError;

/// Long side of the image the Hough transform runs on, pixels.
pub const DETECT_MAX_SIZE: usize = 256;
/// Smallest accepted Hough score (summed over a 3×3×3 cell: about the fraction of an outline
/// present, times the ~2 edge pixels across a boundary).
const MIN_OUTLINE_SCORE: f32 = 0.5;
/// Fraction of pixels (strongest gradients) used as edges.
pub const EDGE_FRACTION: f64 = 0.08;
/// Smallest ball radius searched, as a fraction of the image's short side.
pub const MIN_RADIUS_FRACTION: f64 = 0.04;
/// Largest ball radius searched, as a fraction of the image's short side.
pub const MAX_RADIUS_FRACTION: f64 = 0.55;
/// Half-width of the band around the Hough circle searched along each ray, full-resolution
/// pixels (at least twice the Hough image's pixel size).
pub const FIT_BAND_PX: f64 = 3.0;

/// Rays cast from the centre to find the boundary.
const BOUNDARY_RAYS: usize = 720;
/// Step along a ray, pixels.
const RAY_STEP_PX: f64 = 0.25;
/// On each ray the boundary is the outermost derivative peak above this fraction of the ray's
/// strongest one (the rim of a mirror ball shows squeezed, high-contrast detail just inside).
const OUTERMOST_PEAK_FRACTION: f64 = 0.6;
/// Fit points farther from the first fit than this multiple of the median residual are dropped.
const OUTLIER_MAD_FACTOR: f64 = 3.0;

fn bilinear(g: &Grey, x: f64, y: f64) -> Option<f64> {
    if x < 0.0 || y < 0.0 || x > (g.w - 1) as f64 || y > (g.h - 1) as f64 {
        return None;
    }
    let (x0, y0) = (x.floor() as usize, y.floor() as usize);
    let (x1, y1) = ((x0 + 1).min(g.w - 1), (y0 + 1).min(g.h - 1));
    let (tx, ty) = (x - x0 as f64, y - y0 as f64);
    let v = |x: usize, y: usize| g.v[y * g.w + x] as f64;
    Some(
        (v(x0, y0) * (1.0 - tx) + v(x1, y0) * tx) * (1.0 - ty)
            + (v(x0, y1) * (1.0 - tx) + v(x1, y1) * tx) * ty,
    )
}

/// One boundary point per ray: the outermost strong radial-derivative peak within `band` of
/// the circle, refined to sub-sample precision by a parabola through the peak.
fn boundary_points(g: &Grey, c: (f64, f64, f64), band: f64) -> Vec<(f64, f64)> {
    let n = (2.0 * band / RAY_STEP_PX).ceil() as usize + 1;
    let mut out = Vec::with_capacity(BOUNDARY_RAYS);
    for k in 0..BOUNDARY_RAYS {
        let a = 2.0 * std::f64::consts::PI * k as f64 / BOUNDARY_RAYS as f64;
        let (ux, uy) = (a.cos(), a.sin());
        let prof: Option<Vec<f64>> = (0..n)
            .map(|i| c.2 - band + i as f64 * RAY_STEP_PX)
            .map(|r| bilinear(g, c.0 + r * ux, c.1 + r * uy))
            .collect();
        let Some(prof) = prof else { continue };
        let der: Vec<f64> = (1..n - 1).map(|i| (prof[i + 1] - prof[i - 1]).abs()).collect();
        let peak = der.iter().copied().fold(0.0, f64::max);
        if peak <= 0.0 {
            continue;
        }
        // Outermost local maximum above the fraction.
        let Some(i) = (1..der.len() - 1).rev().find(|&i| {
            der[i] >= OUTERMOST_PEAK_FRACTION * peak && der[i] >= der[i - 1] && der[i] >= der[i + 1]
        }) else {
            continue;
        };
        let (l, m, r) = (der[i - 1], der[i], der[i + 1]);
        let denom = l - 2.0 * m + r;
        let off = if denom.abs() > 1e-12 { (0.5 * (l - r) / denom).clamp(-0.5, 0.5) } else { 0.0 };
        let rr = c.2 - band + (i as f64 + 1.0 + off) * RAY_STEP_PX;
        out.push((c.0 + rr * ux, c.1 + rr * uy));
    }
    out
}

struct Grey {
    w: usize,
    h: usize,
    v: Vec<f32>,
}

fn grey(photo: &Image<Rgb>, step: usize) -> Grey {
    let (w, h) = (photo.width / step, photo.height / step);
    let mut v = vec![0.0f32; w * h];
    for y in 0..h {
        for x in 0..w {
            let mut s = 0.0;
            for dy in 0..step {
                for dx in 0..step {
                    s += luminance(*photo.get(x * step + dx, y * step + dy)).max(0.0);
                }
            }
            v[y * w + x] = (s / (step * step) as f32 + 1e-4).ln();
        }
    }
    Grey { w, h, v }
}

/// Sobel gradients (gx, gy) at interior pixels; zero on the border.
fn sobel(g: &Grey) -> (Vec<f32>, Vec<f32>) {
    let (w, h) = (g.w, g.h);
    let mut gx = vec![0.0f32; w * h];
    let mut gy = vec![0.0f32; w * h];
    let at = |x: usize, y: usize| g.v[y * w + x];
    for y in 1..h.saturating_sub(1) {
        for x in 1..w.saturating_sub(1) {
            gx[y * w + x] = (at(x + 1, y - 1) + 2.0 * at(x + 1, y) + at(x + 1, y + 1))
                - (at(x - 1, y - 1) + 2.0 * at(x - 1, y) + at(x - 1, y + 1));
            gy[y * w + x] = (at(x - 1, y + 1) + 2.0 * at(x, y + 1) + at(x + 1, y + 1))
                - (at(x - 1, y - 1) + 2.0 * at(x, y - 1) + at(x + 1, y - 1));
        }
    }
    (gx, gy)
}

/// Edge points (x, y, unit gradient, magnitude) of the strongest [`EDGE_FRACTION`].
fn edges(g: &Grey) -> Vec<(f32, f32, f32, f32, f32)> {
    let (gx, gy) = sobel(g);
    let mag: Vec<f32> = gx.iter().zip(&gy).map(|(a, b)| (a * a + b * b).sqrt()).collect();
    let mut sorted = mag.clone();
    sorted.sort_by(f32::total_cmp);
    let t = sorted[((1.0 - EDGE_FRACTION) * (sorted.len() - 1) as f64) as usize].max(1e-6);
    (0..g.w * g.h)
        .filter(|&i| mag[i] > t)
        .map(|i| ((i % g.w) as f32, (i / g.w) as f32, gx[i] / mag[i], gy[i] / mag[i], mag[i]))
        .collect()
}

/// Kåsa's algebraic circle fit: minimise Σ (x² + y² + D x + E y + F)².
fn kasa(points: &[(f64, f64)]) -> Option<(f64, f64, f64)> {
    if points.len() < 3 {
        return None;
    }
    let (mut sxx, mut sxy, mut syy, mut sx, mut sy, n) = (0.0, 0.0, 0.0, 0.0, 0.0, points.len() as f64);
    let (mut sxz, mut syz, mut sz) = (0.0, 0.0, 0.0);
    for &(x, y) in points {
        let z = x * x + y * y;
        sxx += x * x;
        sxy += x * y;
        syy += y * y;
        sx += x;
        sy += y;
        sxz += x * z;
        syz += y * z;
        sz += z;
    }
    // Normal equations [Σxx Σxy Σx; Σxy Σyy Σy; Σx Σy n] [D E F]ᵀ = −[Σxz Σyz Σz]ᵀ (Cramer).
    let m = [[sxx, sxy, sx], [sxy, syy, sy], [sx, sy, n]];
    let b = [-sxz, -syz, -sz];
    let det3 = |m: [[f64; 3]; 3]| {
        m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1]) - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
            + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])
    };
    let d = det3(m);
    if d.abs() < 1e-12 {
        return None;
    }
    let mut sol = [0.0; 3];
    for (k, s) in sol.iter_mut().enumerate() {
        let mut mk = m;
        for r in 0..3 {
            mk[r][k] = b[r];
        }
        *s = det3(mk) / d;
    }
    let (cx, cy) = (-sol[0] / 2.0, -sol[1] / 2.0);
    let r2 = cx * cx + cy * cy - sol[2];
    (r2 > 0.0).then(|| (cx, cy, r2.sqrt()))
}

/// Finds the most prominent circle (the mirror ball) in `photo`.
pub fn detect_ball(photo: &Image<Rgb>) -> Result<BallCircle, ProbeError> {
    let (pw, ph) = (photo.width, photo.height);
    if pw < 16 || ph < 16 {
        return Err(ProbeError::Invalid(format!("photo {pw}x{ph} is too small to find a ball in")));
    }
    let step = pw.max(ph).div_ceil(DETECT_MAX_SIZE).max(1);
    let g = grey(photo, step);
    let pts = edges(&g);
    let short = g.w.min(g.h) as f32;
    let (r_min, r_max) = ((MIN_RADIUS_FRACTION as f32 * short).max(3.0), MAX_RADIUS_FRACTION as f32 * short);
    // (3) Votes for (centre, radius) along each edge's gradient line, 1/(2πr) each, so a score
    // is the fraction of a circle's outline present (large clutter circles are not favoured).
    let nr = (r_max - r_min).floor() as usize + 1;
    let mut acc = vec![0.0f32; g.w * g.h * nr];
    for &(x, y, ux, uy, _) in &pts {
        for sign in [-1.0f32, 1.0] {
            for ri in 0..nr {
                let r = r_min + ri as f32;
                let (cx, cy) = ((x + sign * r * ux).round(), (y + sign * r * uy).round());
                if cx >= 0.0 && cy >= 0.0 && (cx as usize) < g.w && (cy as usize) < g.h {
                    acc[(cy as usize * g.w + cx as usize) * nr + ri] += 1.0 / (std::f32::consts::TAU * r);
                }
            }
        }
    }
    // (4) The best (centre, radius) after a 3×3×3 box blur (votes scatter by rounding).
    let mut best = (0usize, 0usize, 0usize, f32::MIN);
    for y in 1..g.h - 1 {
        for x in 1..g.w - 1 {
            for ri in 1..nr.saturating_sub(1) {
                let mut sum = 0.0;
                for dy in 0..3 {
                    let row = (y + dy - 1) * g.w;
                    for dx in 0..3 {
                        let base = (row + x + dx - 1) * nr + ri;
                        sum += acc[base - 1] + acc[base] + acc[base + 1];
                    }
                }
                if sum > best.3 {
                    best = (x, y, ri, sum);
                }
            }
        }
    }
    let (cx, cy) = (best.0 as f32, best.1 as f32);
    let r0 = (r_min + best.2 as f32) as f64;
    if best.3 < MIN_OUTLINE_SCORE {
        return Err(ProbeError::Invalid("no circular ball outline found; give --circle CX,CY,R".into()));
    }
    // (5) Boundary points along rays at full resolution, then a Kåsa fit with one round of
    // outlier rejection.
    let s = step as f64;
    let to_full = |v: f64| v * s + (s - 1.0) / 2.0;
    let mut circle = (to_full(cx as f64), to_full(cy as f64), r0 * s);
    let fg = grey(photo, 1);
    let band = FIT_BAND_PX.max(2.0 * s);
    for _ in 0..2 {
        let pts = boundary_points(&fg, circle, band);
        let Some(c) = kasa(&pts) else { break };
        let mut res: Vec<f64> =
            pts.iter().map(|&(x, y)| (((x - c.0).powi(2) + (y - c.1).powi(2)).sqrt() - c.2).abs()).collect();
        let mut sorted = res.clone();
        sorted.sort_by(f64::total_cmp);
        let limit = (OUTLIER_MAD_FACTOR * sorted[sorted.len() / 2]).max(0.25);
        let kept: Vec<(f64, f64)> =
            pts.iter().zip(res.drain(..)).filter(|(_, r)| *r <= limit).map(|(p, _)| *p).collect();
        circle = kasa(&kept).unwrap_or(c);
    }
    Ok(BallCircle { cx: circle.0, cy: circle.1, radius: circle.2 })
}
