//! The tile loop: pixels in 16×16 tiles rendered in parallel; each pixel's samples depend only
//! on (seed, pixel, sample index, frame), so the image is the same at any thread count and a
//! region rendered alone equals that region of a full render.

use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

use glam::Vec3;
use rayon::prelude::*;

use crate::checkpoint::{Checkpoint, UnitData, WorkUnit};
use crate::geometry::{DifferentialScene, RenderScene};
use crate::integrator::FirstHit;
use crate::passes::Passes;
use crate::pixels::{camera_ray, camera_sample};
use crate::sampler::PixelSampler;
use crate::split::{Split, SplitMap, SplitUse};

pub use crate::pixels::{Region, TILE};

/// How to render.
pub struct RenderOptions<'a> {
    /// Samples per pixel.
    pub spp: u32,
    /// Seed of every sample stream.
    pub seed: u64,
    /// Frame number (selects the sample streams of a video frame).
    pub frame: u32,
    /// Worker threads (None: all cores).
    pub threads: Option<usize>,
    /// Render only this part of the image (the rest of the passes stays zero).
    pub region: Option<Region>,
    /// Called with the number of tiles finished so far.
    pub progress: Option<&'a (dyn Fn(usize, usize) + Sync)>,
    /// Set to stop early; unfinished tiles stay zero and the result says so.
    pub cancel: Option<&'a AtomicBool>,
    /// Keeps finished tiles (or adaptive rows) and gives back those of an earlier run.
    pub checkpoint: Option<&'a dyn Checkpoint>,
    /// Render only the pixels set here (row-major over the whole image; the rest of the passes
    /// stays zero, and tiles without one are not traced). A pixel rendered so equals the same
    /// pixel of a whole render.
    pub pixels: Option<&'a [bool]>,
    /// The splitting factors to use (None: the scene's `render.split`, or the pilot's choice,
    /// [`SplitMap::for_scene`]); another frame's, say, whose pilot need not run again.
    pub splits: Option<&'a SplitMap>,
    /// Index of the first sample: a later pass of a progressive render takes the `spp` samples
    /// after an earlier pass's, so that the passes' means, weighted by their counts, are the
    /// mean of one render of all their samples.
    pub first_sample: u32,
    /// With a differential render: the pixels whose local layer is rendered too (None: every
    /// rendered pixel). The others trace the full scene alone (their full layer equals a
    /// differential render's) and leave their local passes empty, for a caller that has the
    /// local layer there already (an adaptive render measures the full scene's noise alone
    /// there).
    pub local_pixels: Option<&'a [bool]>,
}

impl Default for RenderOptions<'_> {
    fn default() -> Self {
        Self {
            spp: 16,
            seed: 0,
            frame: 0,
            threads: None,
            region: None,
            progress: None,
            cancel: None,
            checkpoint: None,
            pixels: None,
            splits: None,
            first_sample: 0,
            local_pixels: None,
        }
    }
}

/// Errors of a render.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    /// The worker pool could not be created.
    #[error("cannot start {0} render threads: {1}")]
    Threads(usize, String),
    /// The region lies outside the image.
    #[error("region {0:?} is outside the {1}x{2} image")]
    Region(Region, usize, usize),
    /// The pixel selection does not cover the image.
    #[error("the pixel selection has {0} entries, but the {1}x{2} image has {3} pixels")]
    Pixels(usize, usize, usize, usize),
    /// The image or the sample count exceeds a resource limit.
    #[error(transparent)]
    Limit(#[from] inlay_core::LimitExceeded),
}

/// The region to render (the whole image by default), checked, and the pixel selection
/// checked against the image.
pub(crate) fn checked_region(opts: &RenderOptions, w: usize, h: usize) -> Result<Region, RenderError> {
    let region = opts.region.unwrap_or(Region { x0: 0, y0: 0, x1: w, y1: h });
    if region.x1 > w || region.y1 > h || region.x0 >= region.x1 || region.y0 >= region.y1 {
        return Err(RenderError::Region(region, w, h));
    }
    for p in [opts.pixels, opts.local_pixels].into_iter().flatten() {
        if p.len() != w * h {
            return Err(RenderError::Pixels(p.len(), w, h, w * h));
        }
    }
    Ok(region)
}

/// Whether any pixel of `t` is selected (every pixel is without a selection).
pub(crate) fn any_selected(pixels: Option<&[bool]>, w: usize, t: Region) -> bool {
    pixels.is_none_or(|p| (t.y0..t.y1).any(|y| p[y * w + t.x0..y * w + t.x1].iter().any(|&b| b)))
}

/// Renders the scene's camera view into passes.
pub fn render(scene: &RenderScene, opts: &RenderOptions) -> Result<Passes, RenderError> {
    render_layers(scene, None, opts).map(|(p, _)| p)
}

/// Renders both layers of a differential render: the full scene (`objects`) and the local
/// scene alone (`local`), with the same sample streams.
///
/// Every sample is traced once in the full scene; only a path that met a synthetic object (hit
/// one, or had a shadow ray blocked by one) is traced again in the local scene. Any other path
/// is, dimension for dimension, the path the local scene traces, so its radiance counts for both
/// layers. The result equals two separate renders of the two scenes with the same seed and a
/// fixed `render.split` (up to ties between equally close local surfaces), at a fraction of the
/// second render's cost. With the automatic split both layers take the full scene's choice, so
/// that their difference keeps its correlation.
pub fn render_differential(
    scene: &DifferentialScene,
    opts: &RenderOptions,
) -> Result<(Passes, Passes), RenderError> {
    let (full, local) = render_layers(&scene.full, Some(scene), opts)?;
    Ok((full, local.unwrap_or_else(|| Passes::new(0, 0, opts.spp))))
}

fn render_layers(
    scene: &RenderScene,
    diff: Option<&DifferentialScene>,
    opts: &RenderOptions,
) -> Result<(Passes, Option<Passes>), RenderError> {
    let (w, h) = (scene.camera.width as usize, scene.camera.height as usize);
    // The passes' buffers, per layer, before any is allocated.
    let limits = inlay_core::limits::current();
    let layers = if diff.is_some() { 2 } else { 1 };
    limits.check_image(w as u64, h as u64, layers * Passes::BYTES_PER_PIXEL)?;
    limits.check_samples("samples per pixel", opts.spp as u64)?;
    let region = checked_region(opts, w, h)?;
    let mut tiles = Vec::new();
    // Tiles are aligned to the full image's grid, so a region's tiles are a full run's tiles.
    let (tx0, ty0) = (region.x0 / TILE, region.y0 / TILE);
    let (tx1, ty1) = (region.x1.div_ceil(TILE), region.y1.div_ceil(TILE));
    for ty in ty0..ty1 {
        for tx in tx0..tx1 {
            let x0 = (tx * TILE).max(region.x0);
            let y0 = (ty * TILE).max(region.y0);
            let x1 = ((tx + 1) * TILE).min(region.x1);
            let y1 = ((ty + 1) * TILE).min(region.y1);
            let tile = Region { x0, y0, x1, y1 };
            if any_selected(opts.pixels, w, tile) {
                tiles.push(tile);
            }
        }
    }
    let done = AtomicUsize::new(0);
    let total = tiles.len();
    let work = || -> Vec<Option<(Region, Passes, Option<Passes>)>> {
        // How many continuations each block's paths trace (a pilot, unless the scene fixes it).
        let splits = match opts.splits {
            Some(m) => m.clone(),
            None => SplitMap::for_scene(scene, opts.seed, opts.frame, opts.spp, region, opts.pixels),
        }
        .for_layers(match diff {
            Some(_) => SplitUse::Differential,
            None => SplitUse::Plain,
        });
        tiles
            .par_iter()
            .map(|t| {
                if opts.cancel.is_some_and(|c| c.load(Ordering::Relaxed)) {
                    return None;
                }
                let unit = WorkUnit::Tile(*t);
                let (p, l) = match opts.checkpoint.and_then(|c| restored_tile(c, &unit, *t, diff.is_some())) {
                    Some(kept) => kept,
                    None => {
                        let (p, l) = render_tile(scene, diff, opts, *t, &splits);
                        if let Some(c) = opts.checkpoint {
                            // A tile's passes are small beside its samples: a copy is cheap.
                            c.finished(&unit, UnitData::Tile { full: p.clone(), local: l.clone() });
                        }
                        (p, l)
                    }
                };
                let n = done.fetch_add(1, Ordering::Relaxed) + 1;
                if let Some(cb) = opts.progress {
                    cb(n, total);
                }
                Some((*t, p, l))
            })
            .collect()
    };
    let results = in_pool(opts.threads, work)?;
    let mut passes = Passes::new(w, h, opts.spp);
    let mut local = diff.map(|_| Passes::new(w, h, opts.spp));
    let mut complete = true;
    for r in results {
        match r {
            Some((t, p, l)) => {
                passes.blit(&p, t.x0, t.y0);
                if let (Some(dst), Some(src)) = (local.as_mut(), l.as_ref()) {
                    dst.blit(src, t.x0, t.y0);
                }
            }
            None => complete = false,
        }
    }
    passes.complete = complete;
    if let Some(l) = local.as_mut() {
        l.complete = complete;
    }
    Ok((passes, local))
}

/// Tile `t` as a checkpoint kept it, when it has the tile's size and layers.
fn restored_tile(
    c: &dyn Checkpoint,
    unit: &WorkUnit,
    t: Region,
    differential: bool,
) -> Option<(Passes, Option<Passes>)> {
    let UnitData::Tile { full, local } = c.restore(unit)? else { return None };
    let fits = |p: &Passes| p.width == t.x1 - t.x0 && p.height == t.y1 - t.y0 && p.complete;
    (fits(&full) && local.as_ref().map_or(!differential, |l| differential && fits(l)))
        .then_some((full, local))
}

/// Runs `work` on a pool of `threads` workers (None: rayon's global pool, all cores).
pub(crate) fn in_pool<T: Send>(
    threads: Option<usize>,
    work: impl FnOnce() -> T + Send,
) -> Result<T, RenderError> {
    match threads {
        Some(n) => Ok(rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build()
            .map_err(|e| RenderError::Threads(n, e.to_string()))?
            .install(work)),
        None => Ok(work()),
    }
}

/// One pixel's running sums over its samples.
#[derive(Clone, Default)]
pub(crate) struct PixelSums {
    radiance: Vec3,
    alpha: f32,
    pub(crate) mask: f32,
    depth: f32,
    normal: Vec3,
    albedo: Vec3,
}

impl PixelSums {
    #[inline]
    pub(crate) fn add(&mut self, l: Vec3, first: &FirstHit) {
        if l.is_finite() {
            self.radiance += l;
        }
        if first.hit {
            self.alpha += 1.0;
            self.depth += first.depth;
            self.normal += first.normal;
            self.albedo += first.albedo;
            if first.object {
                self.mask += 1.0;
            }
        }
    }

    /// The sums as plain numbers (radiance, alpha, mask, depth, normal, albedo).
    pub(crate) fn to_array(&self) -> crate::checkpoint::LayerSums {
        let (r, n, a) = (self.radiance, self.normal, self.albedo);
        [r.x, r.y, r.z, self.alpha, self.mask, self.depth, n.x, n.y, n.z, a.x, a.y, a.z]
    }

    /// The sums from [`Self::to_array`]'s numbers.
    pub(crate) fn from_array(v: &crate::checkpoint::LayerSums) -> Self {
        Self {
            radiance: Vec3::new(v[0], v[1], v[2]),
            alpha: v[3],
            mask: v[4],
            depth: v[5],
            normal: Vec3::new(v[6], v[7], v[8]),
            albedo: Vec3::new(v[9], v[10], v[11]),
        }
    }

    pub(crate) fn store(&self, p: &mut Passes, i: usize, inv: f32) {
        p.beauty[i] = self.radiance * inv;
        p.alpha[i] = self.alpha * inv;
        p.mask[i] = self.mask * inv;
        if self.alpha > 0.0 {
            p.depth[i] = self.depth / self.alpha;
            p.normal[i] = self.normal.normalize_or_zero();
            p.albedo[i] = self.albedo / self.alpha;
        }
    }
}

fn render_tile(
    scene: &RenderScene,
    diff: Option<&DifferentialScene>,
    opts: &RenderOptions,
    t: Region,
    splits: &SplitMap,
) -> (Passes, Option<Passes>) {
    let (tw, th) = (t.x1 - t.x0, t.y1 - t.y0);
    let mut p = Passes::new(tw, th, opts.spp);
    let mut lp = diff.map(|_| Passes::new(tw, th, opts.spp));
    let inv = 1.0 / opts.spp as f32;
    let w = scene.camera.width as usize;
    for y in t.y0..t.y1 {
        for x in t.x0..t.x1 {
            if opts.pixels.is_some_and(|p| !p[y * w + x]) {
                continue;
            }
            let mut sums = PixelSums::default();
            let mut local_sums = PixelSums::default();
            let split = splits.at(x, y);
            let pixel = PixelSampler::new(opts.seed, x as u32, y as u32, opts.frame);
            if diff.is_some() {
                // The full scene alone where the caller has the local layer.
                let diff = diff.filter(|_| opts.local_pixels.is_none_or(|p| p[y * w + x]));
                for i in opts.first_sample..opts.first_sample + opts.spp {
                    let (l, first, local) = trace_sample(scene, diff, &pixel, x, y, i, split);
                    sums.add(l, &first);
                    if let Some((ll, lfirst)) = local {
                        local_sums.add(ll, &lfirst);
                    }
                }
            } else {
                for i in opts.first_sample..opts.first_sample + opts.spp {
                    let mut sampler = pixel.sample(i);
                    let (px, py, time) = camera_sample(scene, x, y, &mut sampler);
                    let (l, first, _) =
                        scene.li::<0>(camera_ray(scene, px, py, time), &mut sampler, None, split);
                    sums.add(l, &first);
                }
            }
            let i = (y - t.y0) * tw + (x - t.x0);
            sums.store(&mut p, i, inv);
            if let Some(lp) = lp.as_mut() {
                local_sums.store(lp, i, inv);
            }
        }
    }
    (p, lp)
}

/// Sample `i` of pixel (x, y) (whose streams are `pixel`), with `split` continuations: the
/// full scene's radiance and first hit, and with `diff` the local scene's (the same path when
/// it met no synthetic object).
#[inline(never)]
pub(crate) fn trace_sample(
    scene: &RenderScene,
    diff: Option<&DifferentialScene>,
    pixel: &PixelSampler,
    x: usize,
    y: usize,
    i: u32,
    split: Split,
) -> (Vec3, FirstHit, Option<(Vec3, FirstHit)>) {
    // Paths are re-traced in the local scene only when they met an object, unless the two
    // scenes choose lights differently (a synthetic emitter), when every path is.
    let track = diff.filter(|d| !d.retrace_all).map(|d| &d.local);
    let mut sampler = pixel.sample(i);
    let (px, py, time) = camera_sample(scene, x, y, &mut sampler);
    let ray = camera_ray(scene, px, py, time);
    let (l, first, touched) = scene.li::<1>(ray, &mut sampler, track, split);
    let local = diff.map(|d| {
        if touched || d.retrace_all {
            let mut sampler = pixel.sample(i);
            sampler.next_4d();
            // The local scene has the full scene's camera: the same ray.
            let (ll, lfirst, _) = d.local.li::<2>(ray, &mut sampler, None, split);
            (ll, lfirst)
        } else {
            (l, first)
        }
    });
    (l, first, local)
}
