//! Adaptive sampling of a differential render: samples go where the composite is noisy.
//!
//! In a differential composite `m·O + (1 − m)·(plate + O − L)` a pixel's noise is the noise of
//! `q = m·O + (1 − m)·D`, D = O − L the change. Where no path met a synthetic object D is
//! exactly zero for every sample, so those pixels need no more samples than it takes to know
//! that; the object and its shadow need them all. Two passes:
//! 1. every pixel takes `min_spp` samples; per pixel the sample variance of q (luminance) is
//!    estimated from running sums of O, O², D, D², O·D;
//! 2. the variance is dilated over the 3×3 neighbourhood (a pixel whose first samples all
//!    missed a rare contribution borrows its neighbours' estimate, which keeps the bias of
//!    stopping early small), and each pixel gets the smallest count `min_spp·2^k ≤ spp` whose
//!    standard error `sqrt(var / n)` is at most `threshold`, continuing its own sample
//!    sequence (indices `min_spp..n`, so its Sobol points stay a prefix of the full run's).
//!
//! Decisions depend only on pass-1 samples, which depend only on (seed, pixel, index, frame),
//! so the result is the same at any thread count; a region is rendered with a one-pixel
//! margin in pass 1, so it equals that region of a full render.

use std::sync::atomic::{AtomicUsize, Ordering};

use glam::Vec3;
use inlay_core::color::luminance;
use rayon::prelude::*;

use crate::checkpoint::{PixelState, UnitData, WorkUnit};
use crate::geometry::DifferentialScene;
use crate::passes::Passes;
use crate::render::{in_pool, trace_sample, PixelSums, Region, RenderError, RenderOptions};
use crate::sampler::PixelSampler;
use crate::split::SplitMap;

/// How an adaptive differential render spends its samples.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AdaptiveOptions {
    /// Samples every pixel takes first (a power of two is best for the Sobol points).
    pub min_spp: u32,
    /// Largest standard error of the composite's luminance a pixel may keep (linear radiance).
    pub threshold: f32,
}

/// One pixel's sums over the samples taken so far.
#[derive(Clone, Default)]
struct PixelStats {
    full: PixelSums,
    local: PixelSums,
    n: u32,
    o: f64,
    o2: f64,
    d: f64,
    d2: f64,
    od: f64,
}

impl PixelStats {
    fn add(&mut self, l: Vec3, first: &crate::FirstHit, ll: Vec3, lfirst: &crate::FirstHit) {
        self.full.add(l, first);
        self.local.add(ll, lfirst);
        let (o, d) = if l.is_finite() && ll.is_finite() {
            let o = luminance(l) as f64;
            (o, o - luminance(ll) as f64)
        } else {
            (0.0, 0.0)
        };
        self.n += 1;
        self.o += o;
        self.o2 += o * o;
        self.d += d;
        self.d2 += d * d;
        self.od += o * d;
    }

    fn to_state(&self) -> PixelState {
        PixelState {
            full: self.full.to_array(),
            local: self.local.to_array(),
            n: self.n,
            moments: [self.o, self.o2, self.d, self.d2, self.od],
        }
    }

    fn from_state(s: &PixelState) -> Self {
        let [o, o2, d, d2, od] = s.moments;
        Self {
            full: PixelSums::from_array(&s.full),
            local: PixelSums::from_array(&s.local),
            n: s.n,
            o,
            o2,
            d,
            d2,
            od,
        }
    }

    /// Per-sample variance of q = m·O + (1 − m)·D with the coverage m seen so far.
    fn variance(&self) -> f64 {
        if self.n < 2 {
            return f64::INFINITY;
        }
        let n = self.n as f64;
        let m = (self.full.mask as f64 / n).clamp(0.0, 1.0);
        let cov = |s: f64, s2: f64, t: f64| (s2 - s * t / n) / (n - 1.0);
        let var_o = cov(self.o, self.o2, self.o).max(0.0);
        let var_d = cov(self.d, self.d2, self.d).max(0.0);
        let cov_od = cov(self.o, self.od, self.d);
        (m * m * var_o + (1.0 - m) * (1.0 - m) * var_d + 2.0 * m * (1.0 - m) * cov_od).max(0.0)
    }
}

/// Renders both layers of a differential render with adaptive sample counts (module docs):
/// `opts.spp` is the most a pixel takes. Returns (objects, local, samples per pixel).
pub fn render_differential_adaptive(
    scene: &DifferentialScene,
    opts: &RenderOptions,
    adaptive: &AdaptiveOptions,
) -> Result<(Passes, Passes, Vec<u32>), RenderError> {
    let (w, h) = (scene.full.camera.width as usize, scene.full.camera.height as usize);
    let region = crate::render::checked_region(opts, w, h)?;
    if opts.local_pixels.is_some() {
        return Err(RenderError::AdaptiveLocalPixels);
    }
    // With a pixel selection: the selected pixels of the region, and (for pass 1's
    // neighbourhoods) those within a pixel of one.
    let selected = |x: usize, y: usize| {
        region.x0 <= x
            && x < region.x1
            && region.y0 <= y
            && y < region.y1
            && opts.pixels.is_none_or(|p| p[y * w + x])
    };
    let near_selected = |x: usize, y: usize| {
        opts.pixels.is_none()
            || (y.saturating_sub(1)..(y + 2).min(h))
                .any(|yy| (x.saturating_sub(1)..(x + 2).min(w)).any(|xx| selected(xx, yy)))
    };
    let min_spp = adaptive.min_spp.clamp(2, opts.spp.max(2));
    let first = opts.first_sample;
    // Pass 1 covers the region and a one-pixel margin (for the neighbourhood).
    let outer = Region {
        x0: region.x0.saturating_sub(1),
        y0: region.y0.saturating_sub(1),
        x1: (region.x1 + 1).min(w),
        y1: (region.y1 + 1).min(h),
    };
    let ow = outer.x1 - outer.x0;
    let rows = outer.y1 - outer.y0;
    let done = AtomicUsize::new(0);
    let total = 2 * rows;
    let tick = || {
        let n = done.fetch_add(1, Ordering::Relaxed) + 1;
        if let Some(cb) = opts.progress {
            cb(n, total);
        }
    };
    let cancelled = || opts.cancel.is_some_and(|c| c.load(Ordering::Relaxed));
    let near: Option<Vec<bool>> =
        opts.pixels.map(|_| (0..w * h).map(|i| near_selected(i % w, i / w)).collect());
    let splits = match opts.splits {
        Some(m) => m.clone(),
        None => in_pool(opts.threads, || {
            SplitMap::for_scene(&scene.full, opts.seed, opts.frame, opts.spp, outer, near.as_deref())
        })?,
    };
    let sample = |st: &mut PixelStats, pixel: &PixelSampler, x: usize, y: usize, i: u32| {
        let (l, first, local) = trace_sample(&scene.full, Some(scene), pixel, x, y, i, splits.at(x, y));
        let (ll, lfirst) = local.unwrap_or((l, first));
        st.add(l, &first, ll, &lfirst);
    };
    // A pixel's samples `range`, its streams derived once.
    let samples = |st: &mut PixelStats, x: usize, y: usize, range: std::ops::Range<u32>| {
        let pixel = PixelSampler::new(opts.seed, x as u32, y as u32, opts.frame);
        for i in range {
            sample(st, &pixel, x, y, i);
        }
    };
    // A row of pass `pass` as kept by the checkpoint, or rendered by `fill` (and kept).
    let row_of = |pass: u8, y: usize, fill: &dyn Fn() -> Vec<PixelStats>| -> Vec<PixelStats> {
        let unit = WorkUnit::AdaptiveRow { pass, y };
        let Some(c) = opts.checkpoint else { return fill() };
        if let Some(UnitData::Row(kept)) = c.restore(&unit) {
            if kept.len() == ow {
                return kept.iter().map(PixelStats::from_state).collect();
            }
        }
        let row = fill();
        c.finished(&unit, UnitData::Row(row.iter().map(PixelStats::to_state).collect()));
        row
    };
    let work = || -> Option<(Vec<PixelStats>, Vec<u32>)> {
        // Pass 1.
        let rows1: Vec<Option<Vec<PixelStats>>> = (outer.y0..outer.y1)
            .into_par_iter()
            .map(|y| {
                if cancelled() {
                    return None;
                }
                let row = row_of(1, y, &|| {
                    (outer.x0..outer.x1)
                        .map(|x| {
                            let mut st = PixelStats::default();
                            if near_selected(x, y) {
                                samples(&mut st, x, y, first..first + min_spp);
                            }
                            st
                        })
                        .collect()
                });
                tick();
                Some(row)
            })
            .collect();
        let mut stats: Vec<PixelStats> = Vec::with_capacity(ow * rows);
        for r in rows1 {
            stats.extend(r?);
        }
        // Sample counts from the dilated variance.
        let var: Vec<f64> = stats.iter().map(PixelStats::variance).collect();
        let target = (adaptive.threshold as f64).max(1e-12).powi(2);
        let counts: Vec<u32> = (0..ow * rows)
            .map(|k| {
                let (cx, cy) = (k % ow, k / ow);
                let mut v = 0.0f64;
                for yy in cy.saturating_sub(1)..(cy + 2).min(rows) {
                    for xx in cx.saturating_sub(1)..(cx + 2).min(ow) {
                        v = v.max(var[yy * ow + xx]);
                    }
                }
                if !selected(outer.x0 + cx, outer.y0 + cy) {
                    return 0;
                }
                let mut n = min_spp;
                while n < opts.spp && v / n as f64 > target {
                    n = (2 * n).min(opts.spp);
                }
                n
            })
            .collect();
        // Pass 2.
        let rows2: Vec<Option<Vec<PixelStats>>> = stats
            .par_chunks(ow)
            .enumerate()
            .map(|(r, row)| {
                if cancelled() {
                    return None;
                }
                let y = outer.y0 + r;
                let out = row_of(2, y, &|| {
                    row.iter()
                        .enumerate()
                        .map(|(c, st)| {
                            let mut st = st.clone();
                            let n = counts[r * ow + c];
                            if n > min_spp {
                                samples(&mut st, outer.x0 + c, y, first + min_spp..first + n);
                            }
                            st
                        })
                        .collect()
                });
                tick();
                Some(out)
            })
            .collect();
        let mut finished = Vec::with_capacity(ow * rows);
        for r in rows2 {
            finished.extend(r?);
        }
        Some((finished, counts))
    };
    let result = in_pool(opts.threads, work)?;
    let mut full = Passes::new(w, h, opts.spp);
    let mut local = Passes::new(w, h, opts.spp);
    let mut samples = vec![0u32; w * h];
    match result {
        None => {
            full.complete = false;
            local.complete = false;
        }
        Some((stats, counts)) => {
            for y in region.y0..region.y1 {
                for x in (region.x0..region.x1).filter(|&x| selected(x, y)) {
                    let k = (y - outer.y0) * ow + (x - outer.x0);
                    let st = &stats[k];
                    let i = y * w + x;
                    let inv = 1.0 / st.n.max(1) as f32;
                    st.full.store(&mut full, i, inv);
                    st.local.store(&mut local, i, inv);
                    samples[i] = counts[k];
                }
            }
        }
    }
    Ok((full, local, samples))
}
