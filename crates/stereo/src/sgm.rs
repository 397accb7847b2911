//! Dense disparity by semi-global matching (Hirschmüller 2008, "Stereo processing by
//! semiglobal matching and mutual information", PAMI 30(2)), with a census matching cost
//! (Zabih and Woodfill 1994).
//!
//! # Steps
//! 1. **Census** 9×7 of both rectified grey images: one bit per neighbour darker than the
//!    centre (62 bits in a `u64`).
//! 2. **Cost volume** `C(x, y, d)` = Hamming distance of the left census at `x` and the right
//!    one at `x − d` (popcount) plus a small absolute grey difference (AD-census, Mei et al.
//!    2011), `u8`, `W × H × D`; disparities whose right pixel is outside the right photo cost
//!    the maximum.
//! 3. **Aggregation** along 8 paths (Hirschmüller eq. 13):
//!    `L_r(p, d) = C(p, d) + min(L_r(p−r, d), L_r(p−r, d±1) + P1, min_k L_r(p−r, k) + P2)
//!    − min_k L_r(p−r, k)`, in `u16`, with `P2` lowered across intensity edges
//!    (`P2 = P1 + (P2max − P1)·G/(G + |ΔI|)`). Two sweeps: top-to-bottom for the paths coming
//!    from the left, above, above-left and above-right, bottom-to-top for the four opposite
//!    ones; each keeps one row of path costs, and the two run in parallel. `S = Σ_r L_r`.
//! 4. **Winner-take-all** on `S`, a uniqueness measure from the best and second-best costs
//!    (outside ±1 of the best), **sub-pixel** refinement by a parabola through the raw costs
//!    `C(d−1, d, d+1)` summed over a 7×7 block (near its minimum the aggregated `S` is shaped
//!    mostly by `P1`, which halved the accuracy when the parabola was fitted to it).
//! 5. **Left–right check**: the right view's disparity from the same `S` (Hirschmüller §3.4,
//!    `D_r(x) = argmin_d S(x + d, d)`); a left disparity is kept when the right disparity at
//!    its match agrees within one pixel.
//!    Textureless left pixels (census window contrast below `min_contrast`) are not
//!    matched; a match whose census distance exceeds `max_cost` is dropped (not the same surface).
//! 6. **Speckle filter**: 4-connected regions of disparities differing by at most one pixel
//!    between neighbours, smaller than `speckle_px`, are removed.

use rayon::prelude::*;
use serde::Serialize;

/// Census window width (odd).
pub const CENSUS_W: usize = 9;
/// Census window height (odd).
pub const CENSUS_H: usize = 7;
/// The largest census Hamming distance (window size minus the centre).
pub const MAX_COST: u8 = (CENSUS_W * CENSUS_H - 1) as u8;
/// The absolute grey difference added to the census distance is divided by `2^AD_SHIFT`
/// (AD-census, Mei et al. 2011: the pixel term refines the cost curve for sub-pixel fits)...
const AD_SHIFT: u32 = 1;
/// ... and capped at this.
const MAX_AD: u8 = 32;
/// Half-size of the block of raw costs the sub-pixel parabola is fitted to.
const SUBPIXEL_RADIUS: usize = 3;

/// Matching parameters.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct SgmParams {
    /// Number of disparities searched, `0 .. disparities`.
    pub disparities: usize,
    /// Penalty of a one-pixel disparity change along a path.
    pub p1: u16,
    /// Penalty of a larger jump in textureless areas (lowered across intensity edges).
    pub p2: u16,
    /// Intensity step (grey levels) at which the jump penalty is halved towards `p1`.
    pub p2_gradient: u16,
    /// Largest left–right disagreement kept, pixels.
    pub lr_max_px: u32,
    /// Smallest kept region of similar disparities, pixels (0: no speckle filter).
    pub speckle_px: usize,
    /// Largest disparity step between neighbours of one region, pixels.
    pub speckle_step_px: f32,
    /// Smallest accepted uniqueness `(S2 − S1)/S2` (0: none).
    pub uniqueness: f32,
    /// Smallest contrast (grey levels over the census window) of a matched left pixel: flat
    /// areas match anywhere.
    pub min_contrast: u8,
    /// Largest census distance of a kept match (of [`MAX_COST`]; unrelated pixels differ in
    /// about half their bits).
    pub max_cost: u8,
}

impl Default for SgmParams {
    fn default() -> Self {
        Self {
            disparities: 128,
            p1: 8,
            p2: 96,
            p2_gradient: 16,
            lr_max_px: 1,
            speckle_px: 100,
            speckle_step_px: 1.0,
            uniqueness: 0.0,
            max_cost: 24,
            min_contrast: 3,
        }
    }
}

/// A disparity map of the left rectified view.
#[derive(Clone, Debug)]
pub struct DisparityMap {
    /// Width, pixels.
    pub width: usize,
    /// Height, pixels.
    pub height: usize,
    /// Sub-pixel disparity, pixels; NaN where invalid.
    pub disparity: Vec<f32>,
    /// Confidence in [0, 1] (0 where invalid): the uniqueness of the cost minimum, scaled, times
    /// the left–right agreement.
    pub confidence: Vec<f32>,
    /// Pixels removed by each filter.
    pub rejected: Rejected,
    /// How long each step took.
    pub timings: MatchTimings,
}

/// Timings of the matching steps, milliseconds.
#[derive(Clone, Copy, Debug, Default, Serialize)]
pub struct MatchTimings {
    /// Census and cost volume.
    pub cost_ms: f64,
    /// The 8-path aggregation.
    pub aggregation_ms: f64,
    /// Winner-take-all, sub-pixel, left–right check.
    pub disparity_ms: f64,
    /// Speckle filter.
    pub speckle_ms: f64,
}

/// How many pixels each filter removed.
#[derive(Clone, Copy, Debug, Default, Serialize)]
pub struct Rejected {
    /// Outside either photo.
    pub outside: usize,
    /// Failed the left–right check.
    pub left_right: usize,
    /// Not unique enough.
    pub uniqueness: usize,
    /// Textureless (window contrast below `min_contrast`).
    pub texture: usize,
    /// Census distance at the match above `max_cost` (not the same surface).
    pub cost: usize,
    /// Small regions (speckles).
    pub speckle: usize,
}

/// The 9×7 census transform of a grey image (edges clamped): bit `k` is set when neighbour
/// `k` (row-major over the window, centre skipped) is darker than the centre. Also returns
/// each window's contrast (largest minus smallest grey level).
pub fn census(gray: &[u8], width: usize, height: usize) -> (Vec<u64>, Vec<u8>) {
    let (rx, ry) = ((CENSUS_W / 2) as isize, (CENSUS_H / 2) as isize);
    let mut out = vec![(0u64, 0u8); width * height];
    out.par_chunks_mut(width).enumerate().for_each(|(y, row)| {
        let rows: Vec<&[u8]> = (-ry..=ry)
            .map(|dy| {
                let yy = (y as isize + dy).clamp(0, height as isize - 1) as usize;
                &gray[yy * width..(yy + 1) * width]
            })
            .collect();
        for (x, o) in row.iter_mut().enumerate() {
            let c = gray[y * width + x];
            let mut bits = 0u64;
            let (mut lo, mut hi) = (c, c);
            for (j, r) in rows.iter().enumerate() {
                for dx in -rx..=rx {
                    if j as isize == ry && dx == 0 {
                        continue;
                    }
                    let xx = (x as isize + dx).clamp(0, width as isize - 1) as usize;
                    let g = r[xx];
                    bits = (bits << 1) | u64::from(g < c);
                    lo = lo.min(g);
                    hi = hi.max(g);
                }
            }
            *o = (bits, hi - lo);
        }
    });
    out.into_iter().unzip()
}

/// Runs `$impl($args)` compiled for AVX2 and POPCNT when the CPU has them, otherwise for the
/// baseline x86-64 (or any other target): the same integer arithmetic, so the same result.
macro_rules! dispatch {
    ($fast:ident, $impl:ident, ($($arg:ident: $t:ty),*) -> $ret:ty) => {
        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = "avx2,popcnt")]
        fn $fast($($arg: $t),*) -> $ret {
            $impl($($arg),*)
        }
        #[allow(unreachable_code)]
        pub(super) fn dispatch_call($($arg: $t),*) -> $ret {
            #[cfg(target_arch = "x86_64")]
            if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("popcnt") {
                // SAFETY: the CPU has the features `$fast` is compiled for.
                return unsafe { $fast($($arg),*) };
            }
            $impl($($arg),*)
        }
    };
}

/// One row of the cost volume.
#[inline(always)]
fn cost_row_impl(l: &[u64], r: &[u64], gl: &[u8], gr: &[u8], v: &[bool], row: &mut [u8], nd: usize) {
    for (x, c) in row.chunks_exact_mut(nd).enumerate() {
        let dmax = nd.min(x + 1);
        let (lx, g) = (l[x], gl[x]);
        for (d, cd) in c[..dmax].iter_mut().enumerate() {
            let xr = x - d;
            if v[xr] {
                *cd = (lx ^ r[xr]).count_ones() as u8 + (g.abs_diff(gr[xr]) >> AD_SHIFT).min(MAX_AD);
            }
        }
    }
}

mod cost_row {
    use super::*;
    dispatch!(fast, cost_row_impl, (l: &[u64], r: &[u64], gl: &[u8], gr: &[u8], v: &[bool], row: &mut [u8], nd: usize) -> ());
    pub(super) use dispatch_call as run;
}

/// The cost volume `C[(y·W + x)·D + d]` (step 2).
#[allow(clippy::too_many_arguments)]
fn cost_volume(
    cl: &[u64],
    cr: &[u64],
    gl: &[u8],
    gr: &[u8],
    right_valid: &[bool],
    width: usize,
    height: usize,
    nd: usize,
) -> Vec<u8> {
    let mut cost = vec![MAX_COST + MAX_AD; width * height * nd];
    cost.par_chunks_mut(width * nd).enumerate().for_each(|(y, row)| {
        let span = y * width..(y + 1) * width;
        let (l, r) = (&cl[span.clone()], &cr[span.clone()]);
        cost_row::run(l, r, &gl[span.clone()], &gr[span.clone()], &right_valid[span], row, nd);
    });
    cost
}

/// Path costs are kept with one pad on each side of the disparity axis, so that `d ± 1`
/// needs no branch; the pads hold this (never written, never the minimum).
const PAD: i16 = 0x3fff;

/// One path step at one pixel (Hirschmüller eq. 13): `prev` and `out` are padded
/// (`D + 2`), `min_prev` the minimum of `prev`; adds the new costs into `sum`, returns their
/// minimum. Plain loops over `d` that the compiler vectorises; `i16` lanes (signed 16-bit
/// min and add exist in every x86-64 SIMD level). Path costs stay below `MAX_COST + P2`,
/// sums of eight below `8·(MAX_COST + P2)`, far from overflow for `P2 ≤ 2000`.
#[inline(always)]
fn step(cost: &[u8], prev: &[i16], min_prev: i16, out: &mut [i16], sum: &mut [i16], p1: i16, p2: i16) -> i16 {
    let nd = cost.len();
    let lo = &prev[..nd];
    let mid = &prev[1..nd + 1];
    let hi = &prev[2..nd + 2];
    let o = &mut out[1..nd + 1];
    let sum = &mut sum[..nd];
    let jump = min_prev + p2;
    let base = min_prev;
    let mut m = i16::MAX;
    for d in 0..nd {
        let v = mid[d].min(lo[d] + p1).min(hi[d] + p1).min(jump);
        let l = v - base + cost[d] as i16;
        o[d] = l;
        sum[d] += l;
        m = m.min(l);
    }
    m
}

/// Path-cost buffers of one row: `width` padded vectors for each of the three paths that
/// come from the previous row (vertical, and the two diagonals), with their minima.
struct RowPaths {
    l: Vec<i16>,
    min: Vec<i16>,
}

impl RowPaths {
    fn new(width: usize, nd: usize) -> Self {
        let mut l = vec![0i16; 3 * width * (nd + 2)];
        for v in l.chunks_mut(nd + 2) {
            v[0] = PAD;
            v[nd + 1] = PAD;
        }
        Self { l, min: vec![0; 3 * width] }
    }
}

/// One sweep over the image (step 3): `forward` goes top-to-bottom, left-to-right (paths from
/// the left, above, above-left, above-right), otherwise bottom-to-top, right-to-left. Writes
/// `Σ L_r` of its four paths into `sum`.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn sweep_impl(
    cost: &[u8],
    gray: &[u8],
    width: usize,
    height: usize,
    nd: usize,
    p1: i16,
    p2_lut: &[i16; 256],
    forward: bool,
    sum: &mut [i16],
) {
    let np = nd + 2;
    let mut prev = RowPaths::new(width, nd);
    let mut cur = RowPaths::new(width, nd);
    // A zero vector (padded): the start of a path (L = C).
    let mut zero = vec![0i16; np];
    zero[0] = PAD;
    zero[nd + 1] = PAD;
    let mut horiz = [zero.clone(), zero.clone()];
    let p2_of = |a: u8, b: u8| p2_lut[a.abs_diff(b) as usize];
    for step_y in 0..height {
        let y = if forward { step_y } else { height - 1 - step_y };
        let py = if forward { y.wrapping_sub(1) } else { y + 1 };
        let has_prev_row = step_y > 0;
        let mut hmin = 0i16;
        let mut hcur = 0usize;
        for step_x in 0..width {
            let x = if forward { step_x } else { width - 1 - step_x };
            let i = y * width + x;
            let c = &cost[i * nd..(i + 1) * nd];
            let s = &mut sum[i * nd..(i + 1) * nd];
            s.fill(0);
            let g = gray[i];
            // From the left (forward) or the right (backward), along the row.
            let (hprev, hout) = {
                let (a, b) = horiz.split_at_mut(1);
                if hcur == 0 {
                    (&a[0], &mut b[0])
                } else {
                    (&b[0], &mut a[0])
                }
            };
            let (hp, p2) = if step_x == 0 {
                (&zero[..], p2_lut[0])
            } else {
                let xp = if forward { x - 1 } else { x + 1 };
                (&hprev[..], p2_of(g, gray[y * width + xp]))
            };
            let hm = if step_x == 0 { 0 } else { hmin };
            hmin = step(c, hp, hm, hout, s, p1, p2);
            hcur ^= 1;
            // From the previous row: straight, and the two diagonals (k = 0, 1, 2 for
            // dx = 0, −1, +1 in the sweep's direction of x).
            for (k, dx) in [(0usize, 0isize), (1, -1), (2, 1)] {
                let xs = if forward { x as isize + dx } else { x as isize - dx };
                let from =
                    if has_prev_row && (0..width as isize).contains(&xs) { Some(xs as usize) } else { None };
                let (pl, pm, p2) = match from {
                    Some(xs) => {
                        let j = k * width + xs;
                        (&prev.l[j * np..(j + 1) * np], prev.min[j], p2_of(g, gray[py * width + xs]))
                    }
                    None => (&zero[..], 0, p2_lut[0]),
                };
                let j = k * width + x;
                let out = &mut cur.l[j * np..(j + 1) * np];
                cur.min[j] = step(c, pl, pm, out, s, p1, p2);
            }
        }
        std::mem::swap(&mut prev, &mut cur);
    }
}

#[allow(clippy::too_many_arguments)]
mod sweep {
    use super::*;
    dispatch!(fast, sweep_impl, (cost: &[u8], gray: &[u8], width: usize, height: usize, nd: usize, p1: i16, p2_lut: &[i16; 256], forward: bool, sum: &mut [i16]) -> ());
    pub(super) use dispatch_call as run;
}

/// The best cost of a pixel, its first disparity, and the best cost more than one disparity
/// away from it.
#[inline(always)]
fn best_two_impl(sv: &[i16]) -> (i16, usize, i16) {
    let b = sv.iter().copied().fold(i16::MAX, i16::min);
    let bd = sv.iter().position(|&v| v == b).unwrap_or(0);
    let outside = |r: &[i16]| r.iter().copied().fold(i16::MAX, i16::min);
    let second = outside(&sv[..bd.saturating_sub(1)]).min(outside(&sv[(bd + 2).min(sv.len())..]));
    (b, bd, second)
}

mod best_two {
    use super::*;
    dispatch!(fast, best_two_impl, (sv: &[i16]) -> (i16, usize, i16));
    pub(super) use dispatch_call as run;
}

/// The table `P2(|ΔI|)`.
fn p2_table(p: &SgmParams) -> [i16; 256] {
    let mut t = [0i16; 256];
    let (p1, p2, g) = (p.p1 as f64, p.p2.max(p.p1) as f64, p.p2_gradient.max(1) as f64);
    for (i, v) in t.iter_mut().enumerate() {
        *v = (p1 + (p2 - p1) * g / (g + i as f64)).round() as i16;
    }
    t
}

/// Semi-global matching of a rectified pair (grey levels, with the pixels each photo covers).
pub fn match_pair(
    left: &[u8],
    right: &[u8],
    left_valid: &[bool],
    right_valid: &[bool],
    width: usize,
    height: usize,
    p: &SgmParams,
) -> DisparityMap {
    let nd = p.disparities;
    let n = width * height;
    let clock = std::time::Instant::now();
    let mut lap = {
        let mut last = clock;
        move || {
            let now = std::time::Instant::now();
            let ms = (now - last).as_secs_f64() * 1e3;
            last = now;
            ms
        }
    };
    let mut timings = MatchTimings::default();
    // 1–2. Census and costs.
    let ((cl, contrast), (cr, _)) =
        rayon::join(|| census(left, width, height), || census(right, width, height));
    let cost = cost_volume(&cl, &cr, left, right, right_valid, width, height, nd);
    timings.cost_ms = lap();
    // 3. Two sweeps of four paths each, in parallel.
    let lut = p2_table(p);
    let mut sf = vec![0i16; n * nd];
    let mut sb = vec![0i16; n * nd];
    let p1 = p.p1 as i16;
    rayon::join(
        || sweep::run(&cost, left, width, height, nd, p1, &lut, true, &mut sf),
        || sweep::run(&cost, left, width, height, nd, p1, &lut, false, &mut sb),
    );
    // S = forward + backward, in place.
    sf.par_chunks_mut(nd * width).zip(sb.par_chunks(nd * width)).for_each(|(a, b)| {
        for (x, y) in a.iter_mut().zip(b) {
            *x += *y;
        }
    });
    drop(sb);
    let s = sf;
    timings.aggregation_ms = lap();
    // 5 (first half). The right view's integer disparity: argmin_d S(x + d, d).
    let right_disp: Vec<u16> = (0..height)
        .into_par_iter()
        .flat_map_iter(|y| {
            let s = &s;
            (0..width).map(move |xr| {
                let mut best = (i16::MAX, 0u16);
                for d in 0..nd.min(width - xr) {
                    let v = s[(y * width + xr + d) * nd + d];
                    if v < best.0 {
                        best = (v, d as u16);
                    }
                }
                best.1
            })
        })
        .collect();
    // 4–5. Winner-take-all, uniqueness, sub-pixel, left–right check.
    #[derive(Clone, Copy)]
    enum Px {
        Ok(f32, f32),
        Outside,
        LeftRight,
        Unique,
        Cost,
        Texture,
    }
    let px: Vec<Px> = (0..n)
        .into_par_iter()
        .map(|i| {
            let (x, y) = (i % width, i / width);
            if !left_valid[i] {
                return Px::Outside;
            }
            if contrast[i] < p.min_contrast {
                return Px::Texture;
            }
            let sv = &s[i * nd..i * nd + nd.min(x + 1)];
            let (b, bd, second) = best_two::run(sv);
            let uniq = if second == i16::MAX || second <= 0 {
                1.0
            } else {
                (second as f32 - b as f32) / second as f32
            };
            if uniq < p.uniqueness {
                return Px::Unique;
            }
            let xr = x - bd;
            if (cl[i] ^ cr[y * width + xr]).count_ones() > p.max_cost as u32 {
                return Px::Cost;
            }
            if !right_valid[y * width + xr]
                || (right_disp[y * width + xr] as i64 - bd as i64).unsigned_abs() > p.lr_max_px as u64
            {
                return Px::LeftRight;
            }
            let lr_agree = 1.0
                - (right_disp[y * width + xr] as f32 - bd as f32).abs() / (2.0 * p.lr_max_px.max(1) as f32);
            let mut d = bd as f32;
            if bd > 0 && bd + 1 < sv.len() {
                // Sub-pixel: a parabola through the raw costs at d − 1, d, d + 1 summed over a
                // block around the pixel (the aggregated costs' curvature near the minimum is
                // mostly the smoothness penalty P1).
                let r = SUBPIXEL_RADIUS as isize;
                let (mut a, mut c, mut e) = (0f32, 0f32, 0f32);
                for yy in (y as isize - r).max(0)..=(y as isize + r).min(height as isize - 1) {
                    for xx in (x as isize - r).max(bd as isize + 1)..=(x as isize + r).min(width as isize - 1)
                    {
                        let k = (yy as usize * width + xx as usize) * nd + bd;
                        a += cost[k - 1] as f32;
                        c += cost[k] as f32;
                        e += cost[k + 1] as f32;
                    }
                }
                let den = a - 2.0 * c + e;
                if den > 0.0 {
                    d += (0.5 * (a - e) / den).clamp(-0.5, 0.5);
                }
            }
            let conf = (uniq / 0.1).min(1.0) * lr_agree;
            Px::Ok(d, conf)
        })
        .collect();
    drop(cost);
    let mut rejected = Rejected::default();
    let mut disparity = vec![f32::NAN; n];
    let mut confidence = vec![0.0f32; n];
    for (i, v) in px.iter().enumerate() {
        match *v {
            Px::Ok(d, c) => {
                disparity[i] = d;
                confidence[i] = c;
            }
            Px::Outside => rejected.outside += 1,
            Px::LeftRight => rejected.left_right += 1,
            Px::Unique => rejected.uniqueness += 1,
            Px::Cost => rejected.cost += 1,
            Px::Texture => rejected.texture += 1,
        }
    }
    timings.disparity_ms = lap();
    // 6. Speckles.
    rejected.speckle = speckle_filter(&mut disparity, width, height, p.speckle_px, p.speckle_step_px);
    timings.speckle_ms = lap();
    for (c, d) in confidence.iter_mut().zip(&disparity) {
        if d.is_nan() {
            *c = 0.0;
        }
    }
    DisparityMap { width, height, disparity, confidence, rejected, timings }
}

/// Removes 4-connected regions (neighbours within `step` of each other) smaller than
/// `min_size` pixels (set to NaN); returns how many pixels were removed.
pub fn speckle_filter(disp: &mut [f32], width: usize, height: usize, min_size: usize, step: f32) -> usize {
    if min_size == 0 {
        return 0;
    }
    let n = width * height;
    let mut label = vec![u32::MAX; n];
    let mut stack = Vec::new();
    let mut region = Vec::new();
    let mut removed = 0;
    for start in 0..n {
        if label[start] != u32::MAX || disp[start].is_nan() {
            continue;
        }
        label[start] = start as u32;
        stack.push(start);
        region.clear();
        while let Some(i) = stack.pop() {
            region.push(i);
            let (x, y) = (i % width, i / width);
            let d = disp[i];
            let mut visit = |j: usize| {
                if label[j] == u32::MAX && !disp[j].is_nan() && (disp[j] - d).abs() <= step {
                    label[j] = start as u32;
                    stack.push(j);
                }
            };
            if x > 0 {
                visit(i - 1);
            }
            if x + 1 < width {
                visit(i + 1);
            }
            if y > 0 {
                visit(i - width);
            }
            if y + 1 < height {
                visit(i + width);
            }
        }
        if region.len() < min_size {
            for &i in &region {
                disp[i] = f32::NAN;
            }
            removed += region.len();
        }
    }
    removed
}
