//! Adaptive sampling: samples go where the image is noisy, until a noise target is met.
//!
//! The target is relative, as Cycles' noise threshold is: a pixel stops once the estimated
//! error of its luminance is at most `noise · max(Y, Y_dark)`, Y the full scene's luminance
//! there and `Y_dark` = [`DARK_FRACTION`] of the environment's mean luminance (so that black
//! pixels do not ask for endless samples; [`DARK_FLOOR`] when the scene has no environment).
//!
//! A plain render measures the error of its radiance O. A differential composite
//! `m·O + (1 − m)·(plate + O − L)` is noisy where O is (the objects) and where the change
//! D = O − L is (their shadows and reflections); Y is then the brightness the composite shows,
//! on the render's scale. Where no path met a synthetic object D is exactly zero for every
//! sample: those pixels stop at the first pass. Where every first-pass sample of a pixel's 3×3
//! neighbourhood saw an object first, the composite is the objects' layer: later passes trace
//! the full scene alone there, and the local layer keeps its first-pass estimate.
//!
//! The error is estimated from two halves of a pixel's samples (Cycles; Rousselle, Knaus and
//! Zwicker 2012, "Adaptive sampling and reconstruction using greedy error minimization"):
//! the difference of their means sees the convergence of the Sobol points, which a sample
//! variance (that of independent samples) overstates several times. It is averaged over the
//! 3×3 neighbourhood (a one-degree-of-freedom estimate alone is too noisy, and a pixel whose
//! first samples all missed a rare contribution borrows its neighbours'), against the
//! darkest brightness of that neighbourhood. Passes:
//! 1. every pixel takes `min_spp` samples; in a differential render, a pixel where a sample
//!    saw an object first takes at least [`MIN_OBJECT_SPP`] whatever its estimate: halves of
//!    two samples each of a glossy surface's radiance are too few to stop on (on
//!    `insert_bunny` the object pixels that stopped at 4 samples held 2.4× the error per pixel
//!    of those that stopped at 16; taking them on lowered the object region's error from
//!    0.01933 to 0.01876 at the same time);
//! 2. … each pixel still at the last count whose estimate misses the target doubles its
//!    samples (up to `spp`), continuing its own sample sequence (indices `n..2n`, so its Sobol
//!    points stay a prefix of the full run's); its earlier samples become the first half.
//!
//! Decisions depend only on samples, which depend only on (seed, pixel, index, frame), so the
//! result is the same at any thread count; a region is rendered with a margin of a pixel per
//! decision, so it equals that region of a whole render.

use std::sync::atomic::{AtomicUsize, Ordering};

use glam::Vec3;
use inlay_core::color::luminance;
use rayon::prelude::*;

use crate::checkpoint::{PixelState, UnitData, WorkUnit};
use crate::geometry::{DifferentialScene, RenderScene};
use crate::passes::Passes;
use crate::render::{in_pool, trace_sample, PixelSums, Region, RenderError, RenderOptions};
use crate::sampler::PixelSampler;
use crate::split::{SplitMap, SplitUse};

/// The dark floor of the noise target as a fraction of the environment's mean luminance.
pub const DARK_FRACTION: f32 = 0.05;
/// The dark floor (linear radiance) of a scene without an environment.
pub const DARK_FLOOR: f32 = 1e-3;

/// The fewest samples a differential render's pixel takes where a sample saw an object first.
pub const MIN_OBJECT_SPP: u32 = 8;

/// How an adaptive render spends its samples.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AdaptiveOptions {
    /// Samples every pixel takes first (a power of two is best for the Sobol points).
    pub min_spp: u32,
    /// Largest estimated error of a pixel's luminance relative to that luminance (module docs).
    pub noise: f32,
}

/// The luminance below which the noise target is absolute (module docs).
pub fn dark_luminance(scene: &RenderScene) -> f32 {
    match scene.env.as_ref().map(|e| e.mean_luminance()) {
        Some(y) if y > 0.0 && y.is_finite() => DARK_FRACTION * y,
        _ => DARK_FLOOR,
    }
}

/// One pixel's sums over the samples taken so far.
#[derive(Clone, Default)]
struct PixelStats {
    full: PixelSums,
    local: PixelSums,
    n: u32,
    /// Σ of the full scene's luminance O.
    o: f64,
    /// Σ of the composite's luminance c (O where the sample's first hit is an object, the
    /// change D = O − L elsewhere; O in a plain render), over all samples and over the first
    /// `n_half`.
    c: f64,
    c_half: f64,
    n_half: u32,
    /// Samples of the local layer (fewer than `n` where it stopped: covered pixels).
    n_local: u32,
}

impl PixelStats {
    /// Adds a sample: the full scene's radiance and first hit, and the local scene's where
    /// that layer is rendered (D = 0 elsewhere).
    fn add(&mut self, l: Vec3, first: &crate::FirstHit, local: Option<(Vec3, crate::FirstHit)>) {
        self.full.add(l, first);
        let differential = local.is_some();
        let ll = match local {
            Some((ll, lfirst)) => {
                self.local.add(ll, &lfirst);
                self.n_local += 1;
                ll
            }
            None => l,
        };
        let (o, d) = if l.is_finite() && ll.is_finite() {
            let o = luminance(l) as f64;
            (o, o - luminance(ll) as f64)
        } else {
            (0.0, 0.0)
        };
        self.n += 1;
        self.o += o;
        self.c += if differential && !first.object { d } else { o };
    }

    /// Closes the first half: the samples so far.
    fn split_half(&mut self) {
        self.c_half = self.c;
        self.n_half = self.n;
    }

    /// Squared error of the mean composite estimated from the two halves' means A and B
    /// (Cycles' adaptive sampling, after Rousselle et al. 2012's dual buffers): with
    /// independent halves of n₁ and n₂ samples, E[(A − B)²] = σ²(1/n₁ + 1/n₂) while the mean
    /// of all n has σ²/n, so its squared error is (A − B)²·n₁n₂/n². Low-discrepancy points
    /// converge faster than σ²/n: the halves see that, a sample variance does not.
    fn half_error2(&self) -> f64 {
        let (n1, n2) = (self.n_half as f64, (self.n - self.n_half) as f64);
        if n1 < 1.0 || n2 < 1.0 {
            return f64::INFINITY;
        }
        let (a, b) = (self.c_half / n1, (self.c - self.c_half) / n2);
        let n = n1 + n2;
        (a - b) * (a - b) * n1 * n2 / (n * n)
    }

    /// Mean luminance of the full scene.
    fn brightness(&self) -> f64 {
        self.o / self.n.max(1) as f64
    }

    fn to_state(&self) -> PixelState {
        PixelState {
            full: self.full.to_array(),
            local: self.local.to_array(),
            n: self.n,
            moments: [self.o, self.c, self.c_half, self.n_half as f64, self.n_local as f64],
        }
    }

    fn from_state(s: &PixelState) -> Self {
        let [o, c, c_half, n_half, n_local] = s.moments;
        Self {
            full: PixelSums::from_array(&s.full),
            local: PixelSums::from_array(&s.local),
            n: s.n,
            o,
            c,
            c_half,
            n_half: n_half as u32,
            n_local: n_local as u32,
        }
    }
}

/// Renders a scene with adaptive sample counts (module docs): `opts.spp` is the most a pixel
/// takes. Returns the passes and the samples per pixel.
pub fn render_adaptive(
    scene: &RenderScene,
    opts: &RenderOptions,
    adaptive: &AdaptiveOptions,
) -> Result<(Passes, Vec<u32>), RenderError> {
    adaptive_layers(scene, None, opts, adaptive).map(|(full, _, samples)| (full, samples))
}

/// Renders both layers of a differential render with adaptive sample counts (module docs):
/// `opts.spp` is the most a pixel takes. Returns (objects, local, samples per pixel).
pub fn render_differential_adaptive(
    scene: &DifferentialScene,
    opts: &RenderOptions,
    adaptive: &AdaptiveOptions,
) -> Result<(Passes, Passes, Vec<u32>), RenderError> {
    adaptive_layers(&scene.full, Some(scene), opts, adaptive)
}

/// The two passes for a plain render (`diff` None: the local layer is the full one) or a
/// differential one.
fn adaptive_layers(
    full_scene: &RenderScene,
    diff: Option<&DifferentialScene>,
    opts: &RenderOptions,
    adaptive: &AdaptiveOptions,
) -> Result<(Passes, Passes, Vec<u32>), RenderError> {
    let (w, h) = (full_scene.camera.width as usize, full_scene.camera.height as usize);
    // Both layers' passes and a pixel's running sums, before any is allocated.
    let limits = inlay_core::limits::current();
    let per_pixel = 2 * Passes::BYTES_PER_PIXEL + std::mem::size_of::<PixelStats>() as u64;
    limits.check_image(w as u64, h as u64, per_pixel)?;
    limits.check_samples("samples per pixel", opts.spp as u64)?;
    let region = crate::render::checked_region(opts, w, h)?;
    // The pixels whose result is asked for: the region's, or its selected ones.
    let selected = |x: usize, y: usize| {
        region.x0 <= x
            && x < region.x1
            && region.y0 <= y
            && y < region.y1
            && opts.pixels.is_none_or(|p| p[y * w + x])
    };

    let min_spp = adaptive.min_spp.clamp(2, opts.spp.max(2));
    let dark = dark_luminance(full_scene) as f64;
    let first = opts.first_sample;
    // The sample counts a pixel passes through: min_spp, doubling, up to spp.
    let mut levels = vec![min_spp];
    while *levels.last().unwrap_or(&min_spp) < opts.spp {
        levels.push((2 * levels[levels.len() - 1]).min(opts.spp));
    }
    // A decision reads the 3×3 neighbourhood, whose samples came from theirs: the work covers
    // the region and a margin of one pixel per decision, so a region equals that region of a
    // whole render.
    let margin = (levels.len() - 1).max(1);
    let outer = Region {
        x0: region.x0.saturating_sub(margin),
        y0: region.y0.saturating_sub(margin),
        x1: (region.x1 + margin).min(w),
        y1: (region.y1 + margin).min(h),
    };
    let ow = outer.x1 - outer.x0;
    let rows = outer.y1 - outer.y0;
    let done = AtomicUsize::new(0);
    let total = levels.len() * rows;
    let tick = || {
        let n = done.fetch_add(1, Ordering::Relaxed) + 1;
        if let Some(cb) = opts.progress {
            cb(n, total);
        }
    };
    // The local layer where it is rendered (`opts.local_pixels`: elsewhere the caller has
    // it, and the composite is the full scene's, whose noise is measured alone).
    let local_at = |x: usize, y: usize| diff.filter(|_| opts.local_pixels.is_none_or(|p| p[y * w + x]));
    let cancelled = || opts.cancel.is_some_and(|c| c.load(Ordering::Relaxed));
    // With a pixel selection: the selected pixels and those within the margin of one.
    let near: Option<Vec<bool>> = opts.pixels.map(|_| {
        let mut rows_near = vec![false; w * h];
        for y in 0..h {
            for x in 0..w {
                rows_near[y * w + x] =
                    (x.saturating_sub(margin)..(x + margin + 1).min(w)).any(|xx| selected(xx, y));
            }
        }
        (0..w * h)
            .map(|i| {
                let (x, y) = (i % w, i / w);
                (y.saturating_sub(margin)..(y + margin + 1).min(h)).any(|yy| rows_near[yy * w + x])
            })
            .collect()
    });
    let near_selected = |x: usize, y: usize| near.as_ref().is_none_or(|n| n[y * w + x]);
    // Which pixels (of the work) at `level` samples miss the target: the two-halves error
    // averaged and the brightness eroded over their 3×3 neighbourhoods (pixels without
    // samples left out).
    let noise2 = (adaptive.noise as f64).max(1e-9).powi(2);
    let needs_more = |stats: &[PixelStats], level: u32| -> Vec<bool> {
        let err2: Vec<f64> = stats.iter().map(PixelStats::half_error2).collect();
        let bright: Vec<f64> = stats.iter().map(|s| s.brightness().max(dark)).collect();
        (0..ow * rows)
            .into_par_iter()
            .map(|k| {
                if stats[k].n != level {
                    return false;
                }
                // The objects' own pixels take at least MIN_OBJECT_SPP (module docs).
                if diff.is_some() && level < MIN_OBJECT_SPP && stats[k].full.mask > 0.0 {
                    return true;
                }
                let (cx, cy) = (k % ow, k / ow);
                let (mut e2, mut m, mut y) = (0.0f64, 0.0f64, f64::INFINITY);
                for yy in cy.saturating_sub(1)..(cy + 2).min(rows) {
                    for xx in cx.saturating_sub(1)..(cx + 2).min(ow) {
                        let j = yy * ow + xx;
                        if stats[j].n > 0 {
                            e2 += err2[j];
                            m += 1.0;
                            y = y.min(bright[j]);
                        }
                    }
                }
                e2 / m > noise2 * y * y
            })
            .collect()
    };
    // The splitting pilot chooses for the samples most pixels take. In a plain render that is
    // the first pass's: most pixels stop there (three alternating rounds at the default
    // target: sphere_sun 0.91×, bunny_sky 0.89× the time at the same or lower RMSE,
    // teapot_mirror 1.02×). A differential render's covered blocks go on (MIN_OBJECT_SPP, the
    // objects' own noise) and keep the choice for `spp`; its other blocks take one
    // continuation (`SplitUse::AdaptiveDifferential`).
    let pilot_spp = if diff.is_some() { opts.spp } else { min_spp };
    let splits = match opts.splits {
        Some(m) => m.clone(),
        None => in_pool(opts.threads, || {
            SplitMap::for_scene(full_scene, opts.seed, opts.frame, pilot_spp, outer, near.as_deref())
        })?,
    }
    .for_layers(match diff {
        Some(_) => SplitUse::AdaptiveDifferential,
        None => SplitUse::Plain,
    });
    // A pixel's samples `range`, its streams derived once; the local layer too if `local`.
    let samples = |st: &mut PixelStats, x: usize, y: usize, range: std::ops::Range<u32>, local: bool| {
        let pixel = PixelSampler::new(opts.seed, x as u32, y as u32, opts.frame);
        let diff = local_at(x, y).filter(|_| local);
        for i in range {
            let (l, first, local) = trace_sample(full_scene, diff, &pixel, x, y, i, splits.at(x, y));
            st.add(l, &first, local);
        }
    };
    // A row of pass `pass` as kept by the checkpoint, or rendered by `fill` (and kept, unless
    // `fill` takes no samples: then it costs nothing to redo). A later pass (`later`: the
    // previous pass's row and which of its pixels this pass samples) keeps only the pixels it
    // samples; the others are the previous pass's.
    let row_of = |pass: u8,
                  y: usize,
                  later: Option<(&[PixelStats], &[bool])>,
                  fill: &dyn Fn() -> Vec<PixelStats>|
     -> Vec<PixelStats> {
        let unit = WorkUnit::AdaptiveRow { pass, y };
        let kept_count = later.map_or(ow, |(_, more)| more.iter().filter(|&&m| m).count());
        let Some(c) = opts.checkpoint.filter(|_| kept_count > 0) else { return fill() };
        if let Some(UnitData::Row(kept)) = c.restore(&unit) {
            if kept.len() == kept_count {
                return match later {
                    None => kept.iter().map(PixelStats::from_state).collect(),
                    Some((prev, more)) => {
                        let mut kept = kept.iter();
                        prev.iter()
                            .zip(more)
                            .map(|(st, &m)| match m {
                                true => kept.next().map_or_else(|| st.clone(), PixelStats::from_state),
                                false => st.clone(),
                            })
                            .collect()
                    }
                };
            }
        }
        let row = fill();
        let states = match later {
            None => row.iter().map(PixelStats::to_state).collect(),
            Some((_, more)) => {
                row.iter().zip(more).filter(|(_, &m)| m).map(|(st, _)| st.to_state()).collect()
            }
        };
        c.finished(&unit, UnitData::Row(states));
        row
    };
    let work = || -> Option<Vec<PixelStats>> {
        // Pass 1: every pixel near the work takes the first samples.
        let rows1: Vec<Option<Vec<PixelStats>>> = (outer.y0..outer.y1)
            .into_par_iter()
            .map(|y| {
                if cancelled() {
                    return None;
                }
                let row = row_of(1, y, None, &|| {
                    (outer.x0..outer.x1)
                        .map(|x| {
                            let mut st = PixelStats::default();
                            if near_selected(x, y) {
                                let half = first + min_spp / 2;
                                samples(&mut st, x, y, first..half, true);
                                st.split_half();
                                samples(&mut st, x, y, half..first + min_spp, true);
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
        // Covered pixels: every first-pass sample of theirs and of their 3×3 neighbourhood saw a
        // synthetic object first. There the composite is the objects' layer (m = 1) and the
        // local layer keeps its first-pass samples: later passes trace the full scene alone.
        let object_only = |st: &PixelStats| st.n > 0 && st.full.mask as u32 == st.n;
        let covered: Vec<bool> = (0..ow * rows)
            .map(|k| {
                let (cx, cy) = (k % ow, k / ow);
                diff.is_some()
                    && (cy.saturating_sub(1)..(cy + 2).min(rows)).all(|yy| {
                        (cx.saturating_sub(1)..(cx + 2).min(ow)).all(|xx| object_only(&stats[yy * ow + xx]))
                    })
            })
            .collect();
        // Passes 2…: each pixel still at the last level that misses the target doubles.
        for (round, pair) in levels.windows(2).enumerate() {
            let (from, to) = (pair[0], pair[1]);
            let more = needs_more(&stats, from);
            // Rows none of whose pixels take more samples stay as they are (no copy, nothing
            // to keep); the others are rendered (or restored) and written back in place.
            stats
                .par_chunks_mut(ow)
                .enumerate()
                .map(|(r, row)| {
                    if cancelled() {
                        return None;
                    }
                    let y = outer.y0 + r;
                    let row_more = &more[r * ow..(r + 1) * ow];
                    if row_more.iter().any(|&m| m) {
                        let prev: &[PixelStats] = row;
                        let out = row_of(round as u8 + 2, y, Some((prev, row_more)), &|| {
                            prev.iter()
                                .enumerate()
                                .map(|(c, st)| {
                                    let mut st = st.clone();
                                    if row_more[c] {
                                        st.split_half();
                                        let local = !covered[r * ow + c];
                                        samples(&mut st, outer.x0 + c, y, first + from..first + to, local);
                                    }
                                    st
                                })
                                .collect()
                        });
                        for (dst, src) in row.iter_mut().zip(out) {
                            *dst = src;
                        }
                    }
                    tick();
                    Some(())
                })
                .collect::<Option<()>>()?;
        }
        Some(stats)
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
        Some(stats) => {
            for y in region.y0..region.y1 {
                for x in (region.x0..region.x1).filter(|&x| selected(x, y)) {
                    let k = (y - outer.y0) * ow + (x - outer.x0);
                    let st = &stats[k];
                    let i = y * w + x;
                    st.full.store(&mut full, i, 1.0 / st.n.max(1) as f32);
                    st.local.store(&mut local, i, 1.0 / st.n_local.max(1) as f32);
                    samples[i] = st.n;
                }
            }
        }
    }
    Ok((full, local, samples))
}
