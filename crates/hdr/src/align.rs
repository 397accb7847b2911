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
//! percentile, moved away from 50 % when the median of either frame is too close to black or
//! white (Ward §4 suggests other percentiles for such frames). Because the response is
//! monotonic, a common percentile thresholds both frames at the same scene radiance.

use rayon::prelude::*;

use crate::bracket::Bracket;

/// Pixels within this many grey levels of the threshold are excluded from the comparison.
pub const MTB_NOISE: u8 = 4;
/// Pyramid levels (the search reaches ±(2^levels − 1) pixels).
pub const MTB_MAX_LEVELS: usize = 6;
/// Pyramid levels stop when either side would drop below this many pixels.
pub const MTB_MIN_LEVEL_SIZE: usize = 16;
/// A threshold is usable when it lies in [MTB_MIN_THRESHOLD, 255 − MTB_MIN_THRESHOLD].
pub const MTB_MIN_THRESHOLD: u8 = 2 * MTB_NOISE + 2;
/// Percentiles tried for a pair, in order of preference.
const PERCENTILES: [f64; 9] = [0.5, 0.4, 0.6, 0.3, 0.7, 0.2, 0.8, 0.1, 0.9];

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

    fn percentile(&self, p: f64) -> u8 {
        let mut hist = [0usize; 256];
        for &g in &self.v {
            hist[g as usize] += 1;
        }
        let target = (p * self.v.len() as f64) as usize;
        let mut acc = 0;
        for (g, &n) in hist.iter().enumerate() {
            acc += n;
            if acc > target {
                return g as u8;
            }
        }
        255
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

/// Threshold and exclusion bitmaps (one byte per pixel: bit 0 threshold, bit 1 kept).
fn bitmaps(g: &Grey, t: u8) -> Vec<u8> {
    g.v.iter()
        .map(|&v| ((v > t) as u8) | (((v as i32 - t as i32).unsigned_abs() > MTB_NOISE as u32) as u8) << 1)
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
    // One percentile for both frames, as close to the median as both allow.
    let ok = |t: u8| (MTB_MIN_THRESHOLD..=255 - MTB_MIN_THRESHOLD).contains(&t);
    let (ta, tb) = PERCENTILES
        .iter()
        .map(|&p| (a[0].percentile(p), b[0].percentile(p)))
        .find(|&(ta, tb)| ok(ta) && ok(tb))
        .unwrap_or_else(|| (a[0].percentile(0.5), b[0].percentile(0.5)));
    let levels = a.len().min(b.len());
    let mut shift = (0i32, 0i32);
    for l in (0..levels).rev() {
        let (ga, gb) = (&a[l], &b[l]);
        let (ba, bb) = (bitmaps(ga, ta), bitmaps(gb, tb));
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
