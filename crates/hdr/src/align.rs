//! Translational alignment of hand-held brackets by median threshold bitmaps (Ward 2003,
//! "Fast, Robust Image Registration for Compositing High Dynamic Range Photographs from
//! Hand-Held Exposures", J. Graphics Tools 8(2)).
//!
//! Steps (Ward §2–3): (1) grey image `(54 R + 183 G + 19 B) / 256`; (2) a threshold bitmap at a
//! percentile of the grey levels (the median in the paper) and an exclusion bitmap masking
//! pixels within [`MTB_NOISE`] of the threshold; (3) an image pyramid; (4) from the coarsest
//! level, test the nine shifts around twice the previous level's shift and keep the one with
//! the fewest differing, non-excluded bits.
//!
//! Robustness to very dark and very bright frames: each frame is aligned to its *neighbour*
//! in exposure (already aligned, starting from the reference), and each pair uses one common
//! percentile, moved away from 50 % when either frame has too few pixels clearly on one side of
//! its threshold — a dark frame whose pixels crowd at the black level would otherwise be
//! excluded almost entirely (Ward §4 suggests other percentiles for such frames). Because the response is
//! monotonic, a common percentile thresholds both frames at the same scene radiance.

use rayon::prelude::*;

use crate::bracket::Bracket;

/// Pixels within this many grey levels of the threshold are excluded from the comparison.
pub const MTB_NOISE: u8 = 4;
/// Pyramid levels (the search reaches ±(2^levels − 1) pixels).
pub const MTB_MAX_LEVELS: usize = 6;
/// Pyramid levels stop when either side would drop below this many pixels.
pub const MTB_MIN_LEVEL_SIZE: usize = 16;
/// A threshold is usable when at least this fraction of the frame's pixels lies clearly above
/// it and the same fraction clearly below (outside the ±[`MTB_NOISE`] exclusion band).
pub const MTB_MIN_SIDE_FRACTION: f64 = 0.1;
/// The exclusion band is at most (10–90 % grey spread) / this, and at least 1 level.
pub const MTB_SPREAD_PER_NOISE: u8 = 8;
/// Percentiles tried for a pair, in order of preference.
const PERCENTILES: [f64; 13] = [0.5, 0.4, 0.6, 0.3, 0.7, 0.2, 0.8, 0.15, 0.85, 0.1, 0.9, 0.05, 0.95];

/// A grey image.
#[derive(Clone)]
struct Grey {
    w: usize,
    h: usize,
    v: Vec<u8>,
}

impl Grey {
    fn downsample(&self) -> Grey {
        let (w, h) = (self.w / 2, self.h / 2);
        let mut v = vec![0u8; w * h];
        for y in 0..h {
            for x in 0..w {
                let s = self.v[2 * y * self.w + 2 * x] as u32
                    + self.v[2 * y * self.w + 2 * x + 1] as u32
                    + self.v[(2 * y + 1) * self.w + 2 * x] as u32
                    + self.v[(2 * y + 1) * self.w + 2 * x + 1] as u32;
                v[y * w + x] = ((s + 2) / 4) as u8;
            }
        }
        Grey { w, h, v }
    }
}

fn pyramid(g: Grey, levels: usize) -> Vec<Grey> {
    let mut out = vec![g];
    while out.len() < levels {
        let last = &out[out.len() - 1];
        if last.w / 2 < MTB_MIN_LEVEL_SIZE || last.h / 2 < MTB_MIN_LEVEL_SIZE {
            break;
        }
        let next = last.downsample();
        out.push(next);
    }
    out
}

/// Threshold and exclusion bitmaps (one byte per pixel: bit 0 threshold, bit 1 kept) with an
/// exclusion band of ±`noise` grey levels.
fn bitmaps(g: &Grey, t: u8, noise: u8) -> Vec<u8> {
    g.v.iter()
        .map(|&v| ((v > t) as u8) | (((v as i32 - t as i32).unsigned_abs() > noise as u32) as u8) << 1)
        .collect()
}

/// Differing, non-excluded bits between `a` at p and `b` at p + s.
fn error(a: &[u8], b: &[u8], w: usize, h: usize, s: (i32, i32)) -> u64 {
    let (sx, sy) = s;
    let x0 = (-sx).max(0) as usize;
    let x1 = (w as i32 - sx.max(0)).max(0) as usize;
    let y0 = (-sy).max(0) as usize;
    let y1 = (h as i32 - sy.max(0)).max(0) as usize;
    let mut e = 0u64;
    for y in y0..y1 {
        let ra = &a[y * w..(y + 1) * w];
        let yb = (y as i32 + sy) as usize;
        let rb = &b[yb * w..(yb + 1) * w];
        for x in x0..x1 {
            let pa = ra[x];
            let pb = rb[(x as i32 + sx) as usize];
            // (threshold xor) & kept_a & kept_b
            e += (((pa ^ pb) & 1) & (pa >> 1) & (pb >> 1)) as u64;
        }
    }
    e
}

/// The shift s with `b(p + s) ≈ a(p)`.
fn pair_shift(a: &[Grey], b: &[Grey]) -> (i32, i32) {
    // Grey-level histograms of the full-resolution frames: percentiles and side counts.
    let hist = |g: &Grey| {
        let mut h = [0usize; 256];
        g.v.iter().for_each(|&v| h[v as usize] += 1);
        h
    };
    let (ha, hb) = (hist(&a[0]), hist(&b[0]));
    let pct = |h: &[usize; 256], p: f64| {
        let n: usize = h.iter().sum();
        let target = (p * n as f64) as usize;
        let mut acc = 0;
        for (g, &c) in h.iter().enumerate() {
            acc += c;
            if acc > target {
                return g as u8;
            }
        }
        255
    };
    // The exclusion band: Ward's ±MTB_NOISE, narrowed for frames whose grey levels span only a
    // few codes (a very dark frame crowding at the black level), so that they keep pixels.
    let spread = |h: &[usize; 256]| pct(h, 0.9).saturating_sub(pct(h, 0.1));
    let noise = (spread(&ha).min(spread(&hb)) / MTB_SPREAD_PER_NOISE).clamp(1, MTB_NOISE);
    // One percentile for both frames, as close to the median as both allow: each frame must
    // keep at least MTB_MIN_SIDE_FRACTION of its pixels clearly on each side of the threshold
    // (outside the exclusion band), or its bitmap carries no structure.
    let usable = |h: &[usize; 256], t: u8| {
        let (t, n) = (t as usize, noise as usize);
        let total: usize = h.iter().sum();
        let above: usize = h[(t + n + 1).min(256)..].iter().sum();
        let below: usize = h[..t.saturating_sub(n)].iter().sum();
        let min = (MTB_MIN_SIDE_FRACTION * total as f64) as usize;
        above >= min && below >= min
    };
    let (ta, tb) = PERCENTILES
        .iter()
        .map(|&p| (pct(&ha, p), pct(&hb, p)))
        .find(|&(ta, tb)| usable(&ha, ta) && usable(&hb, tb))
        .unwrap_or_else(|| (pct(&ha, 0.5), pct(&hb, 0.5)));
    let levels = a.len().min(b.len());
    let mut shift = (0i32, 0i32);
    for l in (0..levels).rev() {
        let (ga, gb) = (&a[l], &b[l]);
        let (ba, bb) = (bitmaps(ga, ta, noise), bitmaps(gb, tb, noise));
        let base = if l + 1 == levels { (0, 0) } else { (shift.0 * 2, shift.1 * 2) };
        let mut best = (u64::MAX, base);
        for dy in -1..=1 {
            for dx in -1..=1 {
                let s = (base.0 + dx, base.1 + dy);
                let e = error(&ba, &bb, ga.w, ga.h, s);
                // Ties keep the smaller shift (visited first: the centre is tested in order).
                if e < best.0 || (e == best.0 && s.0.abs() + s.1.abs() < best.1 .0.abs() + best.1 .1.abs()) {
                    best = (e, s);
                }
            }
        }
        shift = best.1;
    }
    shift
}

/// Offsets of every frame (sorted order) relative to frame `reference`, which gets (0, 0):
/// reference pixel (x, y) lies at (x + dx, y + dy) in the frame. Frames further from the
/// reference are aligned to their already aligned neighbour and the shifts are chained.
pub fn align_mtb(bracket: &Bracket, reference: usize) -> Vec<(i32, i32)> {
    let n = bracket.len();
    let reference = reference.min(n.saturating_sub(1));
    let pyramids: Vec<Vec<Grey>> = bracket
        .frames
        .par_iter()
        .map(|f| {
            let img = &f.exposure.image;
            let v = img
                .data
                .iter()
                .map(|p| ((54 * p[0] as u32 + 183 * p[1] as u32 + 19 * p[2] as u32) >> 8) as u8)
                .collect();
            pyramid(Grey { w: img.width, h: img.height, v }, MTB_MAX_LEVELS)
        })
        .collect();
    // Pairwise shifts between neighbours, computed in parallel, then chained outward.
    let pairs: Vec<(usize, usize)> = (0..n)
        .filter(|&j| j != reference)
        .map(|j| if j < reference { (j + 1, j) } else { (j - 1, j) })
        .collect();
    let shifts: Vec<(i32, i32)> =
        pairs.par_iter().map(|&(a, b)| pair_shift(&pyramids[a], &pyramids[b])).collect();
    let mut offsets = vec![(0i32, 0i32); n];
    let mut rel = vec![(0i32, 0i32); n];
    for (&(_, b), &s) in pairs.iter().zip(&shifts) {
        rel[b] = s;
    }
    for j in (0..reference).rev() {
        offsets[j] = (offsets[j + 1].0 + rel[j].0, offsets[j + 1].1 + rel[j].1);
    }
    for j in reference + 1..n {
        offsets[j] = (offsets[j - 1].0 + rel[j].0, offsets[j - 1].1 + rel[j].1);
    }
    offsets
}

impl Bracket {
    /// Aligns the bracket in place by [`align_mtb`] to the middle exposure and returns the
    /// offsets (sorted order).
    pub fn align(&mut self) -> Vec<(i32, i32)> {
        let offsets = align_mtb(self, self.middle());
        for (f, &o) in self.frames.iter_mut().zip(&offsets) {
            f.offset = o;
        }
        offsets
    }
}
