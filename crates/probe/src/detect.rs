//! Finding the mirror ball's circle in a photo that holds other round things (a glass, a dark
//! sphere, a plate): circular candidates from a gradient-direction ("2-1") Hough transform
//! (Ballard 1981; Kimme, Ballard & Sklansky 1975), each refined by a consensus fit (the circle
//! most rays' edges agree on, in the spirit of RANSAC, Fischler & Bolles 1981) and a
//! least-squares circle fit (Kåsa 1976) to its edge points, then scored by how much the disc
//! looks like a mirror ball ([`MirrorStats`]); the best is kept when its confidence reaches
//! [`MIN_CONFIDENCE`].
//!
//! Steps: (1) log-luminance grey image, box-downsampled to at most [`DETECT_MAX_SIZE`] pixels
//! on its long side; (2) Sobel gradients, thinned edges above a contrast floor (`edges`);
//! (3) every edge votes for (centre, radius) along its gradient line at distances
//! `r_min..r_max` (both directions), each vote `1/(2πr)` so that a score measures how much of a
//! circle's outline is present; (4) after a 3×3×3 box blur, up to [`MAX_CANDIDATES`] maxima over
//! the centre at each radius, near-duplicates suppressed; (5) at full resolution, a first fit
//! of each (`coarse_fit`: the outermost strong edge on 720 rays, Kåsa with outlier rejection)
//! and its mirror score; the best [`MAX_REFITTED`] refitted by consensus (`consensus_fit`: the
//! circle most rays' real steps agree on, then least squares on them) and scored again
//! ([`score_circle`]); (6) the highest confidence wins; a circle inside another that scores
//! about as well (`CONTAINED_MARGIN`, 0.2) is a detail of its reflection and is dropped.
//!
//! # The mirror score
//! A chrome ball reflects the whole room: it is about as bright as the room's surfaces, holds
//! the reflections of every lamp and window (the brightest pixels of the photo, far above the
//! median), its outline is a sharp circle all round, and near its rim the reflection is squeezed
//! radially: the mirror-ball mapping `ρ = sin(θ/2)` stretches a feature tangentially by
//! `1/(1 − ρ²)` relative to radially, so image gradients there point along the radius. A dark
//! glass sphere shares the geometry but is dark; a textured disc (a plate, a print) shares the
//! outline and maybe the contrast, but its texture is isotropic; a wine glass has neither a
//! full outline nor a mirror's brightness. Five statistics, each mapped to [0, 1] by a linear
//! ramp between two documented bounds:
//! - `edge_fraction` → E: the fraction of 360 rays with a real step of log luminance (a change
//!   of at least 10 % across ±1 px) within [`EDGE_TOLERANCE_PX`] of the circle, its gradient
//!   within [`EDGE_MAX_ANGLE_DEG`] of the radius (texture edges cross a circle at random
//!   angles); ramp [`EDGE_RAMP`].
//! - `brightness_ratio` → B: median luminance inside the disc (ρ ≤ 0.9) over the photo's
//!   median; ramp on its log10, [`BRIGHTNESS_RAMP`].
//! - `rim_anisotropy` → C: over the rim annulus 0.6 ≤ ρ ≤ min(0.92, 1 − 3 px / R), the energy
//!   of the log-luminance gradient along the radius over that across it (1 for isotropic
//!   texture, ~25 at ρ = 0.9 for a mirror), in each of 16 sectors (a flat sector counts 1), the
//!   median over the sectors (a mirror is squeezed all round, a few straight edges crossing a
//!   disc are not); ramp on its log10, [`ANISOTROPY_RAMP`].
//! - `highlight_ratio` → H: the disc's 99.9th-percentile luminance (a lamp's reflection is
//!   small) over the photo's median; ramp on its log10, [`HIGHLIGHT_RAMP`].
//! - `dynamic_range` → D: log10 of the disc's 99th over its 5th percentile luminance; ramp
//!   [`RANGE_RAMP`].
//!
//! E, B and C are necessary (a product); H and D support it (a mirror in a room without lamps
//! has neither, so together they can lower the confidence by at most [`SUPPORT_WEIGHT`]):
//! `confidence = E · B · C · (1 − SUPPORT_WEIGHT + SUPPORT_WEIGHT · (H + D)/2)`, in [0, 1].

use inlay_core::color::luminance;
use inlay_core::{Image, Rgb};

use crate::ball::BallCircle;
use crate::error::ProbeError;

/// Long side of the image the Hough transform runs on, pixels.
pub const DETECT_MAX_SIZE: usize = 256;
/// Smallest accepted Hough score (summed over a 3×3×3 cell: about the fraction of an outline
/// present, times the ~2 edge pixels across a boundary).
const MIN_OUTLINE_SCORE: f32 = 0.5;
/// At most this fraction of the Hough image's pixels are edges (the strongest).
pub const EDGE_FRACTION: f64 = 0.25;
/// Smallest Sobel magnitude of an edge on log luminance: a sharp step of 5 % (a step Δ in
/// `ln Y` gives a magnitude of 4Δ).
pub const EDGE_MIN_SOBEL: f32 = 0.2;
/// Smallest ball radius searched, as a fraction of the image's short side.
pub const MIN_RADIUS_FRACTION: f64 = 0.04;
/// Largest ball radius searched, as a fraction of the image's short side.
pub const MAX_RADIUS_FRACTION: f64 = 0.55;
/// Half-width of the band around the Hough circle the first fit searches along each ray,
/// full-resolution pixels (at least twice the Hough image's pixel size).
pub const FIT_BAND_PX: f64 = 3.0;
/// Hough candidates given a first fit and scored.
pub const MAX_CANDIDATES: usize = 120;
/// The candidates refitted by consensus (the best after the first fit).
pub const MAX_REFITTED: usize = 16;
/// Two Hough peaks within this many cells in x, y and radius are one candidate.
const DUPLICATE_CELLS: f32 = 2.0;
/// Two refined circles closer than this in both centre and radius are one candidate, pixels.
const SAME_CIRCLE_PX: f64 = 0.5;
/// A circle counts as inside another when it pokes out by at most this fraction of the other's
/// radius.
const INSIDE_FRACTION: f64 = 0.05;
/// A circle inside another whose confidence is at most this much lower is dropped.
const CONTAINED_MARGIN: f64 = 0.2;
/// Smallest confidence accepted by [`detect_ball`].
pub const MIN_CONFIDENCE: f64 = 0.5;

/// A ray counts for `edge_fraction` when it has a real step (see [`RIM_MIN_STEP`]) within this
/// distance of the circle, pixels...
pub const EDGE_TOLERANCE_PX: f64 = 1.0;
/// ...whose gradient is within this angle of the radius, degrees.
pub const EDGE_MAX_ANGLE_DEG: f64 = 25.0;
/// Ramp of `edge_fraction` (0 at the first bound, 1 at the second).
pub const EDGE_RAMP: (f64, f64) = (0.4, 0.65);
/// Ramp of log10 `brightness_ratio`: a fifth of the photo's median or less scores 0, half of
/// it or more 1.
pub const BRIGHTNESS_RAMP: (f64, f64) = (-0.7, -0.3);
/// Ramp of log10 `rim_anisotropy`: 1.26 or less scores 0, 2.24 or more 1.
pub const ANISOTROPY_RAMP: (f64, f64) = (0.1, 0.35);
/// Ramp of log10 `highlight_ratio`: twice the median or less scores 0, ten times or more 1.
pub const HIGHLIGHT_RAMP: (f64, f64) = (0.3, 1.0);
/// Ramp of `dynamic_range` (decades): 2:1 scores 0, 20:1 or more 1.
pub const RANGE_RAMP: (f64, f64) = (0.3, 1.3);
/// How much the supporting statistics (highlights, dynamic range) weigh in the confidence.
pub const SUPPORT_WEIGHT: f64 = 0.4;

/// Angular sectors of the rim annulus, each measured alone.
const RIM_SECTORS: usize = 16;
/// A sector whose mean squared Sobel magnitude (log luminance) is below this is flat: about a
/// 2 % change per pixel, (4 · 0.02)².
const RIM_FLAT_ENERGY: f64 = 0.0064;
/// On each ray the first fit takes the outermost derivative peak above this fraction of the
/// ray's strongest one (the rim of a mirror ball shows squeezed, high-contrast detail just
/// inside).
const OUTERMOST_PEAK_FRACTION: f64 = 0.6;
/// First-fit points farther than this multiple of the median residual are dropped.
const OUTLIER_MAD_FACTOR: f64 = 3.0;
/// The consensus fit searches this far from the first fit, centre and radius, pixels.
const CONSENSUS_SEARCH_PX: f64 = 3.0;
/// Rays cast from the centre to fit the boundary.
const BOUNDARY_RAYS: usize = 720;
/// Rays cast to measure `edge_fraction`.
const EDGE_RAYS: usize = 360;
/// Step along a ray, pixels.
const RAY_STEP_PX: f64 = 0.25;
/// A real step on a ray: a derivative peak of at least this (log luminance per half pixel)...
const RIM_MIN_DERIVATIVE: f64 = 0.04;
/// ...across which log luminance changes by at least this (±1 px).
pub const RIM_MIN_STEP: f64 = 0.1;
/// A ray supports a circle when one of its real steps is this close to it, pixels.
const CONSENSUS_INLIER_PX: f64 = 0.4;

/// How much a disc looks like a mirror ball (see the module docs for each statistic).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct MirrorStats {
    /// Fraction of rays with a sharp edge on the circle.
    pub edge_fraction: f64,
    /// Median luminance inside over the photo's median.
    pub brightness_ratio: f64,
    /// Radial over tangential gradient energy in the rim annulus.
    pub rim_anisotropy: f64,
    /// 99.9th-percentile luminance inside over the photo's median.
    pub highlight_ratio: f64,
    /// log10 of the 99th over the 5th percentile luminance inside.
    pub dynamic_range: f64,
    /// The combined score in [0, 1].
    pub confidence: f64,
}

/// 0 at `lo`, 1 at `hi`, linear between.
fn ramp(x: f64, (lo, hi): (f64, f64)) -> f64 {
    if x.is_nan() {
        return 0.0;
    }
    ((x - lo) / (hi - lo)).clamp(0.0, 1.0)
}

impl MirrorStats {
    /// The five terms (E, B, C, H, D) in [0, 1].
    pub fn terms(&self) -> [f64; 5] {
        [
            ramp(self.edge_fraction, EDGE_RAMP),
            ramp(self.brightness_ratio.log10(), BRIGHTNESS_RAMP),
            ramp(self.rim_anisotropy.log10(), ANISOTROPY_RAMP),
            ramp(self.highlight_ratio.log10(), HIGHLIGHT_RAMP),
            ramp(self.dynamic_range, RANGE_RAMP),
        ]
    }

    fn with_confidence(mut self) -> Self {
        let [e, b, c, h, d] = self.terms();
        self.confidence = e * b * c * (1.0 - SUPPORT_WEIGHT + SUPPORT_WEIGHT * (h + d) / 2.0);
        self
    }
}

/// The ball [`detect_ball`] found.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Detection {
    /// Its circle.
    pub circle: BallCircle,
    /// Its mirror statistics and confidence.
    pub stats: MirrorStats,
    /// The next best candidate's confidence (0 when there is none).
    pub runner_up_confidence: f64,
    /// Candidates scored.
    pub candidates: usize,
}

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

/// The log-luminance profile along the ray at angle `a` from the centre of `c`, radii
/// `c.2 − band ..= c.2 + band` every [`RAY_STEP_PX`], and its absolute central differences
/// (`der[i]` is at sample `i + 1`). None when the ray leaves the image.
fn ray_profile(g: &Grey, c: (f64, f64, f64), band: f64, a: f64) -> Option<(Vec<f64>, Vec<f64>)> {
    let n = (2.0 * band / RAY_STEP_PX).ceil() as usize + 1;
    let (ux, uy) = (a.cos(), a.sin());
    let prof: Vec<f64> = (0..n)
        .map(|i| c.2 - band + i as f64 * RAY_STEP_PX)
        .map(|r| bilinear(g, c.0 + r * ux, c.1 + r * uy))
        .collect::<Option<_>>()?;
    let der: Vec<f64> = (1..n - 1).map(|i| (prof[i + 1] - prof[i - 1]).abs()).collect();
    Some((prof, der))
}

/// The radius of derivative peak `i` refined by a parabola through it and its neighbours.
fn peak_radius(der: &[f64], i: usize, c: (f64, f64, f64), band: f64) -> f64 {
    let (l, m, r) = (der[i - 1], der[i], der[i + 1]);
    let denom = l - 2.0 * m + r;
    let off = if denom.abs() > 1e-12 { (0.5 * (l - r) / denom).clamp(-0.5, 0.5) } else { 0.0 };
    c.2 - band + (i as f64 + 1.0 + off) * RAY_STEP_PX
}

/// On the ray at angle `a`: the radius of the outermost derivative peak above
/// [`OUTERMOST_PEAK_FRACTION`] of the ray's strongest within `band` of the circle. None when
/// the ray leaves the image or is flat.
fn ray_edge(g: &Grey, c: (f64, f64, f64), band: f64, a: f64) -> Option<f64> {
    let (_, der) = ray_profile(g, c, band, a)?;
    let peak = der.iter().copied().fold(0.0, f64::max);
    if peak <= 0.0 {
        return None;
    }
    let i = (1..der.len() - 1).rev().find(|&i| {
        der[i] >= OUTERMOST_PEAK_FRACTION * peak && der[i] >= der[i - 1] && der[i] >= der[i + 1]
    })?;
    Some(peak_radius(&der, i, c, band))
}

/// One boundary point per ray ([`ray_edge`] on [`BOUNDARY_RAYS`] rays).
fn boundary_points(g: &Grey, c: (f64, f64, f64), band: f64) -> Vec<(f64, f64)> {
    (0..BOUNDARY_RAYS)
        .filter_map(|k| {
            let a = std::f64::consts::TAU * k as f64 / BOUNDARY_RAYS as f64;
            ray_edge(g, c, band, a).map(|rr| (c.0 + rr * a.cos(), c.1 + rr * a.sin()))
        })
        .collect()
}

/// On the ray at angle `a`: the radii of every real step within `band` of the circle: a
/// derivative peak of at least [`RIM_MIN_DERIVATIVE`] across which log luminance changes by
/// [`RIM_MIN_STEP`] (±1 px), so that noise does not count, however faint next to others.
fn ray_steps(g: &Grey, c: (f64, f64, f64), band: f64, a: f64) -> Vec<f64> {
    let Some((prof, der)) = ray_profile(g, c, band, a) else { return Vec::new() };
    let (n, span) = (prof.len(), (1.0 / RAY_STEP_PX) as usize);
    let net = |i: usize| (prof[(i + 1 + span).min(n - 1)] - prof[(i + 1).saturating_sub(span)]).abs();
    (1..der.len() - 1)
        .filter(|&i| der[i] >= der[i - 1] && der[i] >= der[i + 1])
        .filter(|&i| der[i] >= RIM_MIN_DERIVATIVE && net(i) >= RIM_MIN_STEP)
        .map(|i| peak_radius(&der, i, c, band))
        .collect()
}

/// A log-luminance image (`ln(Y + 1e-4)`).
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

/// Sobel gradient (gx, gy) at an interior pixel.
fn sobel_at(g: &Grey, x: usize, y: usize) -> (f32, f32) {
    let at = |x: usize, y: usize| g.v[y * g.w + x];
    let gx = (at(x + 1, y - 1) + 2.0 * at(x + 1, y) + at(x + 1, y + 1))
        - (at(x - 1, y - 1) + 2.0 * at(x - 1, y) + at(x - 1, y + 1));
    let gy = (at(x - 1, y + 1) + 2.0 * at(x, y + 1) + at(x + 1, y + 1))
        - (at(x - 1, y - 1) + 2.0 * at(x, y - 1) + at(x + 1, y - 1));
    (gx, gy)
}

/// Edge points (x, y, unit gradient): pixels whose Sobel magnitude is a local maximum along
/// the gradient (Canny's non-maximum suppression) and at least [`EDGE_MIN_SOBEL`], or, when
/// that leaves more, the strongest [`EDGE_FRACTION`] of all pixels among them.
fn edges(g: &Grey) -> Vec<(f32, f32, f32, f32)> {
    let (w, h) = (g.w, g.h);
    let mut grad = vec![(0.0f32, 0.0f32, 0.0f32); w * h];
    for y in 1..h.saturating_sub(1) {
        for x in 1..w.saturating_sub(1) {
            let (gx, gy) = sobel_at(g, x, y);
            grad[y * w + x] = (gx, gy, (gx * gx + gy * gy).sqrt());
        }
    }
    let mut thin: Vec<usize> = Vec::new();
    for y in 2..h.saturating_sub(2) {
        for x in 2..w.saturating_sub(2) {
            let (gx, gy, m) = grad[y * w + x];
            if m < EDGE_MIN_SOBEL {
                continue;
            }
            // The neighbours along the gradient, quantised to one of 8 directions.
            let (dx, dy) = ((gx / m).round() as isize, (gy / m).round() as isize);
            let at =
                |dx: isize, dy: isize| grad[(y as isize + dy) as usize * w + (x as isize + dx) as usize].2;
            if m >= at(dx, dy) && m >= at(-dx, -dy) {
                thin.push(y * w + x);
            }
        }
    }
    let cap = (EDGE_FRACTION * (w * h) as f64) as usize;
    if thin.len() > cap {
        thin.select_nth_unstable_by(cap, |a, b| grad[*b].2.total_cmp(&grad[*a].2));
        thin.truncate(cap);
    }
    thin.iter()
        .map(|&i| ((i % w) as f32, (i / w) as f32, grad[i].0 / grad[i].2, grad[i].1 / grad[i].2))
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

/// (3)–(4): Hough peaks (x, y, r in `g`'s pixels), strongest first, near-duplicates dropped.
fn hough_candidates(g: &Grey) -> Vec<(f32, f32, f32)> {
    let pts = edges(g);
    let short = g.w.min(g.h) as f32;
    let (r_min, r_max) = ((MIN_RADIUS_FRACTION as f32 * short).max(3.0), MAX_RADIUS_FRACTION as f32 * short);
    // Votes for (centre, radius) along each edge's gradient line, 1/(2πr) each, so a score is
    // the fraction of a circle's outline present (large clutter circles are not favoured).
    let nr = (r_max - r_min).floor() as usize + 1;
    if nr < 3 {
        return Vec::new();
    }
    let mut acc = vec![0.0f32; g.w * g.h * nr];
    for &(x, y, ux, uy) in &pts {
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
    // 3×3×3 box blur (votes scatter by rounding), interior cells only.
    let mut blur = vec![0.0f32; acc.len()];
    for y in 1..g.h - 1 {
        for x in 1..g.w - 1 {
            for ri in 1..nr - 1 {
                let mut sum = 0.0;
                for dy in 0..3 {
                    let row = (y + dy - 1) * g.w;
                    for dx in 0..3 {
                        let base = (row + x + dx - 1) * nr + ri;
                        sum += acc[base - 1] + acc[base] + acc[base + 1];
                    }
                }
                blur[(y * g.w + x) * nr + ri] = sum;
            }
        }
    }
    // Local maxima (over the centre) of the blurred votes above the outline threshold.
    let mut peaks = Vec::new();
    for y in 2..g.h.saturating_sub(2) {
        for x in 2..g.w.saturating_sub(2) {
            for ri in 1..nr - 1 {
                let v = blur[(y * g.w + x) * nr + ri];
                if v < MIN_OUTLINE_SCORE {
                    continue;
                }
                // A maximum over the centre in its radius's plane (a faint outline next to a
                // stronger concentric ring lies on that ring's ridge in radius).
                let is_max = (0..9).all(|k| {
                    let (dx, dy) = (k % 3, k / 3);
                    blur[((y + dy - 1) * g.w + x + dx - 1) * nr + ri] <= v
                });
                if is_max {
                    peaks.push((x as f32, y as f32, r_min + ri as f32, v));
                }
            }
        }
    }
    peaks.sort_by(|a, b| b.3.total_cmp(&a.3));
    let mut kept: Vec<(f32, f32, f32)> = Vec::new();
    for (x, y, r, _) in peaks {
        let duplicate = kept.iter().any(|&(kx, ky, kr)| {
            (x - kx).abs() <= DUPLICATE_CELLS
                && (y - ky).abs() <= DUPLICATE_CELLS
                && (r - kr).abs() <= DUPLICATE_CELLS
        });
        if !duplicate {
            kept.push((x, y, r));
            if kept.len() == MAX_CANDIDATES {
                break;
            }
        }
    }
    kept
}

/// (5a) A first fit: on each ray the outermost strong radial-derivative peak within `band`,
/// a Kåsa fit with one round of outlier rejection, twice.
fn coarse_fit(fg: &Grey, mut circle: (f64, f64, f64), band: f64) -> (f64, f64, f64) {
    for _ in 0..2 {
        let pts = boundary_points(fg, circle, band);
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
    circle
}

/// (5b) The consensus fit of every real step of log luminance near `c`: the circle within
/// `search` pixels of `c` (centre and radius) on which the most rays have a real step
/// ([`ray_steps`]) close to it, by grid searches of 1 and 1/4 px (a ray supports a circle when
/// a step is within half the grid, at least [`CONSENSUS_INLIER_PX`]), then least squares
/// (Kåsa) on the step nearest the circle on each supporting ray. Every step counts, however
/// faint, so the rim of a mirror ball (which shows what is right behind the ball, and differs
/// from it mostly by the chrome's reflectance) beats the squeezed reflection just inside it
/// that only some rays show, and a thing touching the ball (a glass under it) is outvoted.
fn consensus_fit(fg: &Grey, c: (f64, f64, f64), search: f64) -> (f64, f64, f64) {
    let band = search + 1.0;
    // All real steps, as points, per ray.
    let rays: Vec<Vec<(f64, f64)>> = (0..BOUNDARY_RAYS)
        .map(|k| {
            let a = std::f64::consts::TAU * k as f64 / BOUNDARY_RAYS as f64;
            ray_steps(fg, c, band, a).into_iter().map(|rr| (c.0 + rr * a.cos(), c.1 + rr * a.sin())).collect()
        })
        .collect();
    let support = |h: (f64, f64, f64), tol: f64| {
        rays.iter()
            .filter(|pts| pts.iter().any(|&(x, y)| ((x - h.0).hypot(y - h.1) - h.2).abs() <= tol))
            .count()
    };
    let mut best = c;
    for (grid, reach) in [(1.0, search.ceil() as i32), (0.25, 4)] {
        let tol = (grid / 2.0f64).max(CONSENSUS_INLIER_PX);
        let centre = best;
        let mut top = (centre, support(centre, tol));
        for i in -reach..=reach {
            for j in -reach..=reach {
                for k in -reach..=reach {
                    let h =
                        (centre.0 + i as f64 * grid, centre.1 + j as f64 * grid, centre.2 + k as f64 * grid);
                    let n = support(h, tol);
                    if n > top.1 {
                        top = (h, n);
                    }
                }
            }
        }
        best = top.0;
    }
    // Least squares on the step nearest the circle on each supporting ray, the tolerance
    // narrowing so that a ring of the reflection just inside the rim drops out.
    let mut h = best;
    for tol in [CONSENSUS_INLIER_PX, 0.3] {
        let inliers: Vec<(f64, f64)> = rays
            .iter()
            .filter_map(|pts| {
                pts.iter()
                    .map(|&(x, y)| ((x, y), ((x - h.0).hypot(y - h.1) - h.2).abs()))
                    .filter(|p| p.1 <= tol)
                    .min_by(|a, b| a.1.total_cmp(&b.1))
                    .map(|p| p.0)
            })
            .collect();
        match kasa(&inliers) {
            Some(f) if (f.0 - best.0).hypot(f.1 - best.1) + (f.2 - best.2).abs() < 1.0 => h = f,
            _ => break,
        }
    }
    h
}

/// The full-resolution photo as the scorer needs it.
struct FullRes {
    /// Log luminance.
    log: Grey,
    /// Linear luminance.
    lin: Vec<f32>,
    /// The photo's median luminance (floored, see [`photo_median`]).
    median: f64,
}

/// The `q`-quantile of `v` (reordered).
fn quantile(v: &mut [f32], q: f64) -> f64 {
    let i = ((v.len() - 1) as f64 * q).round() as usize;
    *v.select_nth_unstable_by(i, f32::total_cmp).1 as f64
}

/// The photo's median luminance over at most ~2²⁰ evenly strided pixels, floored at 1 % of
/// the mean and at 1e-6 (a photo mostly black would otherwise make every ratio infinite).
fn photo_median(lin: &[f32]) -> f64 {
    let stride = lin.len().div_ceil(1 << 20).max(1);
    let mut s: Vec<f32> = lin.iter().step_by(stride).copied().collect();
    let mean = s.iter().map(|&v| v as f64).sum::<f64>() / s.len() as f64;
    quantile(&mut s, 0.5).max(0.01 * mean).max(1e-6)
}

impl FullRes {
    fn new(photo: &Image<Rgb>) -> Self {
        let lin: Vec<f32> = photo.data.iter().map(|p| luminance(*p).max(0.0)).collect();
        let median = photo_median(&lin);
        Self { log: grey(photo, 1), lin, median }
    }
}

/// (6): the mirror statistics of `c` (see the module docs).
fn stats_of(f: &FullRes, c: (f64, f64, f64)) -> MirrorStats {
    let (w, h) = (f.log.w, f.log.h);
    // Edge all round: rays with a real step on the circle whose gradient points along the
    // radius (an outline, not texture crossing it).
    let mut on_edge = 0usize;
    let cos_max = EDGE_MAX_ANGLE_DEG.to_radians().cos();
    for k in 0..EDGE_RAYS {
        let a = std::f64::consts::TAU * k as f64 / EDGE_RAYS as f64;
        let (ux, uy) = (a.cos(), a.sin());
        let hit = ray_steps(&f.log, c, EDGE_TOLERANCE_PX + 1.0, a).into_iter().any(|rr| {
            let (px, py) = ((c.0 + rr * ux).round() as usize, (c.1 + rr * uy).round() as usize);
            if (rr - c.2).abs() > EDGE_TOLERANCE_PX || px < 1 || py < 1 || px + 1 >= w || py + 1 >= h {
                return false;
            }
            let (gx, gy) = sobel_at(&f.log, px, py);
            let (gx, gy) = (gx as f64, gy as f64);
            (gx * ux + gy * uy).abs() >= cos_max * gx.hypot(gy)
        });
        if hit {
            on_edge += 1;
        }
    }
    // The disc's luminances, and the rim annulus's gradient energy along and across the
    // radius in each of RIM_SECTORS sectors.
    let rim_outer = (1.0 - 3.0 / c.2).min(0.92);
    let mut inside = Vec::new();
    let mut sectors = [(0.0f64, 0.0f64, 0usize); RIM_SECTORS];
    let (x0, x1) = ((c.0 - c.2).floor().max(1.0) as usize, ((c.0 + c.2).ceil() as usize).min(w - 2));
    let (y0, y1) = ((c.1 - c.2).floor().max(1.0) as usize, ((c.1 + c.2).ceil() as usize).min(h - 2));
    for y in y0..=y1 {
        for x in x0..=x1 {
            let (dx, dy) = (x as f64 - c.0, y as f64 - c.1);
            let d = (dx * dx + dy * dy).sqrt();
            let rho = d / c.2;
            if rho <= 0.9 {
                inside.push(f.lin[y * w + x]);
            }
            if (0.6..=rim_outer).contains(&rho) {
                let (gx, gy) = sobel_at(&f.log, x, y);
                let (gx, gy) = (gx as f64, gy as f64);
                let (ux, uy) = (dx / d, dy / d);
                let k = ((dy.atan2(dx) / std::f64::consts::TAU + 0.5) * RIM_SECTORS as f64) as usize;
                let s = &mut sectors[k.min(RIM_SECTORS - 1)];
                s.0 += (gx * ux + gy * uy).powi(2);
                s.1 += (gy * ux - gx * uy).powi(2);
                s.2 += 1;
            }
        }
    }
    // Per sector: radial over tangential energy; a flat sector is no evidence (1). The median
    // over sectors: a mirror is squeezed all round, a few straight edges are not.
    let mut ratios: Vec<f64> = sectors
        .iter()
        .map(
            |&(r, t, n)| {
                if n == 0 || (r + t) / (n as f64) < RIM_FLAT_ENERGY {
                    1.0
                } else {
                    r / t.max(1e-12)
                }
            },
        )
        .collect();
    ratios.sort_by(f64::total_cmp);
    let rim_anisotropy = 0.5 * (ratios[RIM_SECTORS / 2 - 1] + ratios[RIM_SECTORS / 2]);
    let (median_in, p999, p99, p05) = if inside.is_empty() {
        (0.0, 0.0, 0.0, 0.0)
    } else {
        (
            quantile(&mut inside, 0.5),
            quantile(&mut inside, 0.999),
            quantile(&mut inside, 0.99),
            quantile(&mut inside, 0.05),
        )
    };
    MirrorStats {
        edge_fraction: on_edge as f64 / EDGE_RAYS as f64,
        brightness_ratio: median_in / f.median,
        rim_anisotropy,
        highlight_ratio: p999 / f.median,
        dynamic_range: if p99 > 0.0 { (p99 / p05.max(1e-4 * p99)).log10() } else { 0.0 },
        confidence: 0.0,
    }
    .with_confidence()
}

/// Whether circle `c` lies inside a `w × h` photo (as [`crate::unwrap_ball`] needs).
fn fits(c: (f64, f64, f64), w: usize, h: usize) -> bool {
    c.2 >= 2.0
        && c.0 - c.2 >= -0.5
        && c.1 - c.2 >= -0.5
        && c.0 + c.2 <= w as f64 - 0.5
        && c.1 + c.2 <= h as f64 - 0.5
}

/// The mirror statistics and confidence of a given circle (e.g. one the user gave).
pub fn score_circle(photo: &Image<Rgb>, circle: BallCircle) -> MirrorStats {
    stats_of(&FullRes::new(photo), (circle.cx, circle.cy, circle.radius))
}

/// Scores every circular candidate of `photo` (see the module docs), best first.
pub fn ball_candidates(photo: &Image<Rgb>) -> Result<Vec<(BallCircle, MirrorStats)>, ProbeError> {
    let (pw, ph) = (photo.width, photo.height);
    if pw < 16 || ph < 16 {
        return Err(ProbeError::Invalid(format!("photo {pw}x{ph} is too small to find a ball in")));
    }
    let step = pw.max(ph).div_ceil(DETECT_MAX_SIZE).max(1);
    let g = grey(photo, step);
    let s = step as f64;
    let to_full = |v: f64| v * s + (s - 1.0) / 2.0;
    let full = FullRes::new(photo);
    let band = FIT_BAND_PX.max(2.0 * s);
    let mut scored: Vec<(BallCircle, MirrorStats)> = Vec::new();
    // The first fit of every Hough candidate, scored; the best ones refitted by consensus
    // and scored again.
    let mut first: Vec<((f64, f64, f64), f64)> = Vec::new();
    for (x, y, r) in hough_candidates(&g) {
        let c = coarse_fit(&full.log, (to_full(x as f64), to_full(y as f64), r as f64 * s), band);
        if c.0.is_finite() && c.1.is_finite() && c.2.is_finite() && fits(c, pw, ph) {
            first.push((c, stats_of(&full, c).confidence));
        }
    }
    first.sort_by(|a, b| b.1.total_cmp(&a.1));
    for &(c, _) in first.iter().take(MAX_REFITTED) {
        let c = consensus_fit(&full.log, c, CONSENSUS_SEARCH_PX);
        if fits(c, pw, ph) {
            scored.push((BallCircle { cx: c.0, cy: c.1, radius: c.2 }, stats_of(&full, c)));
        }
    }
    scored.sort_by(|a, b| b.1.confidence.total_cmp(&a.1.confidence));
    // Candidates that refined onto the same circle count once.
    let mut unique: Vec<(BallCircle, MirrorStats)> = Vec::new();
    for (c, st) in scored {
        let same = unique.iter().any(|(u, _)| {
            (c.cx - u.cx).hypot(c.cy - u.cy) < SAME_CIRCLE_PX && (c.radius - u.radius).abs() < SAME_CIRCLE_PX
        });
        if !same {
            unique.push((c, st));
        }
    }
    // A circle inside another that scores about as well (or better) is a detail of its
    // reflection (the squeezed rings near a mirror's rim look like a mirror ball too).
    let inside = |c: &BallCircle, u: &BallCircle| {
        (c.cx - u.cx).hypot(c.cy - u.cy) + c.radius <= u.radius + INSIDE_FRACTION * u.radius
            && u.radius > c.radius
    };
    let all = unique.clone();
    unique.retain(|(c, st)| {
        !all.iter().any(|(u, su)| inside(c, u) && su.confidence >= st.confidence - CONTAINED_MARGIN)
    });
    Ok(unique)
}

/// Finds the mirror ball in `photo`: the candidate with the highest mirror confidence, refused
/// ([`ProbeError::NoBall`], naming the best candidate) below [`MIN_CONFIDENCE`].
pub fn detect_ball(photo: &Image<Rgb>) -> Result<Detection, ProbeError> {
    let scored = ball_candidates(photo)?;
    let Some(&(circle, stats)) = scored.first() else {
        return Err(ProbeError::NoBall { best: None });
    };
    if stats.confidence < MIN_CONFIDENCE {
        return Err(ProbeError::NoBall { best: Some((circle, stats.confidence)) });
    }
    Ok(Detection {
        circle,
        stats,
        runner_up_confidence: scored.get(1).map_or(0.0, |s| s.1.confidence),
        candidates: scored.len(),
    })
}
