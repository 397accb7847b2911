//! Path splitting: several continuations and several light samples at a path's first diffuse
//! or glossy vertex, where the camera ray is shared, and how many to take.
//!
//! A sample's radiance is D + I: D what the path gathers up to and at its first scattering
//! vertex (emission, next-event estimation), I what its continuation brings back. Averaging n
//! continuations gives variance V_D + V_I / n at cost C_D + n·C_I, whose product is smallest
//! at n* = √((V_I / V_D) · (C_D / C_I)) (the efficiency-optimal splitting factor, as in
//! Vorba & Křivánek 2016, "Adjoint-Driven Russian Roulette and Splitting", §3, without the
//! adjoint). Caustics through mirrors, which next-event estimation cannot see, make V_I large;
//! a sunlit ground makes V_D large. Most of V_D is often the light sample's own (a shadow's
//! visibility: the ground beside an object under a sun or a sky), which m light samples at
//! the vertex divide by m at m − 1 more shadow rays; the choice of (n, m) minimises the product
//! over both (see `PilotStats::choose`). A pilot estimates the quantities per 16×16 block
//! from a few samples of a few pixels (per-sample variances, what stratified batches gain,
//! pairs of independent light samples, costs in rays traced), with the sample streams of the
//! render itself, so the choice is deterministic and a tile rendered alone makes the same one.

use inlay_core::color::luminance;
use rayon::prelude::*;

use crate::geometry::RenderScene;
use crate::integrator::SplitProbe;
use crate::pixels::{camera_ray, camera_sample, Region, TILE};
use crate::sampler::PixelSampler;

/// Most continuations the automatic choice makes.
const MAX_AUTO_SPLIT: u32 = 4;
/// Most light samples per first vertex the automatic choice takes.
const MAX_AUTO_LIGHTS: u32 = 4;
/// What one more light sample at a first vertex costs, in rays: its shadow ray and the light
/// sampling, choice and lookup around it, which on `sphere_sun` cost as much again (a second
/// light sample there made a 64-spp render 45 % slower, where its samples trace about three
/// rays each).
const LIGHT_SAMPLE_COST: f64 = 2.0;
/// What a sample costs besides its rays, in rays: its camera sample, sample streams and
/// pixel sums.
const SAMPLE_COST: f64 = 1.0;
/// The pilot's statistics are pooled over blocks within this many blocks (a 5×5 patch).
const POOL: usize = 2;
/// Pilot pixels per block edge (a 4×4 grid) and samples per pilot pixel: two batches of
/// four, each a stratified set of the Sobol sequence, whose means differ by the noise a
/// stratified estimate keeps (a smooth integrand's much less than a caustic's).
const PILOT_GRID: usize = 4;
const PILOT_SPP: u32 = 8;

/// What a path does at its first scattering vertex.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Split {
    /// Continuations traced from it (averaged).
    pub paths: u32,
    /// Light samples taken there (averaged).
    pub lights: u32,
}

/// Continuations and light samples per 16×16 block of the image (blocks on the render's tile
/// grid).
#[derive(Clone, Debug)]
pub struct SplitMap {
    blocks_x: usize,
    n: Vec<u8>,
    lights: Vec<u8>,
    /// The continuations and light samples a differential render takes (see
    /// [`Self::for_layers`]).
    n_differential: Vec<u8>,
    lights_differential: Vec<u8>,
    /// The continuations an adaptive differential render takes.
    n_adaptive: Vec<u8>,
}

/// The render a [`SplitMap`]'s choice is taken for ([`SplitMap::for_layers`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SplitUse {
    /// One layer: the full scene's radiance.
    Plain,
    /// Both layers of a differential render, every pixel the same samples.
    Differential,
    /// Both layers, sampled to a noise target.
    AdaptiveDifferential,
}

impl SplitMap {
    /// The same factor everywhere.
    pub fn uniform(width: usize, height: usize, n: u32) -> Self {
        let (bx, by) = (width.div_ceil(TILE), height.div_ceil(TILE));
        let n = vec![n.clamp(1, 255) as u8; bx * by];
        let lights = vec![1; bx * by];
        Self {
            blocks_x: bx,
            n_differential: n.clone(),
            n_adaptive: n.clone(),
            n,
            lights_differential: lights.clone(),
            lights,
        }
    }

    /// The factors, one per 16×16 block, row by row.
    pub fn factors(&self) -> &[u8] {
        &self.n
    }

    /// The same choice everywhere.
    pub fn uniform_with(width: usize, height: usize, split: Split) -> Self {
        let mut m = Self::uniform(width, height, split.paths);
        m.lights.fill(split.lights.clamp(1, 255) as u8);
        m.lights_differential.clone_from(&m.lights);
        m
    }

    /// The choice a render of one or both layers takes. Where the objects do not cover a
    /// block, a differential render's error there is its change layer's (objects − local,
    /// both with the same samples), which the pilot does not measure: it takes one light
    /// sample per vertex (the layers share the light samples' noise, which the difference
    /// mostly cancels) and the continuations of the rule measured on insertions,
    /// n = √(√(spp / 4) · (V_I / V_D) · (C_D / C_I)) from the batch variances (on
    /// `insert_bunny` the full scene's choice took 10–15 % longer for the same errors). Where
    /// the objects cover most of the pilot's samples, the composite shows the objects layer
    /// and the full scene's choice stands.
    ///
    /// Sampled to a noise target, a differential render traces one continuation where the
    /// objects do not cover the block: there most pixels stop after the first pass (those no
    /// path of which met an object, and most others), for which the continuations are cost
    /// alone, and the pixels whose change is noisy take more samples, each with its own camera
    /// ray. On `insert_bunny` at the default target: 0.79× the time (three alternating rounds),
    /// errors all / non-object / shadow / object 0.00641 / 0.00391 / 0.0086 / 0.01933 against
    /// 0.00617 / 0.00372 / 0.00771 / 0.01871, time × error² lower in every region; with a fixed
    /// count (64 spp) the rule above took 0.79× as long for 1.18× the non-object and 1.16× the
    /// shadow error², so it stands there. A scene's fixed `render.split` is kept for all three.
    pub fn for_layers(mut self, layers: SplitUse) -> Self {
        match layers {
            SplitUse::Plain => {}
            SplitUse::Differential => {
                self.lights.clone_from(&self.lights_differential);
                self.n.clone_from(&self.n_differential);
            }
            SplitUse::AdaptiveDifferential => {
                self.lights.clone_from(&self.lights_differential);
                self.n.clone_from(&self.n_adaptive);
            }
        }
        self
    }

    /// The light samples per first vertex, one per 16×16 block, row by row.
    pub fn light_factors(&self) -> &[u8] {
        &self.lights
    }

    /// The choice at pixel (x, y).
    #[inline]
    pub fn at(&self, x: usize, y: usize) -> Split {
        let b = (y / TILE) * self.blocks_x + x / TILE;
        let get = |v: &[u8]| v.get(b).copied().unwrap_or(1) as u32;
        Split { paths: get(&self.n), lights: get(&self.lights) }
    }

    /// [`Self::for_scene`] over the whole image, on `threads` workers (None: the current
    /// pool): the factors a whole render chooses, to lend to other renders.
    pub fn for_image(
        scene: &RenderScene,
        seed: u64,
        frame: u32,
        spp: u32,
        threads: Option<usize>,
    ) -> Result<Self, crate::RenderError> {
        let (w, h) = (scene.camera.width as usize, scene.camera.height as usize);
        let whole = Region { x0: 0, y0: 0, x1: w, y1: h };
        crate::render::in_pool(threads, || Self::for_scene(scene, seed, frame, spp, whole, None))
    }

    /// The scene's fixed `render.split`, or the pilot's choice for the blocks `region`
    /// touches (others stay 1), for sample streams `seed` / `frame`; with `pixels`, only for
    /// the blocks holding a selected pixel (each block's choice is the same as without). The
    /// pilot runs on the current rayon pool.
    pub fn for_scene(
        scene: &RenderScene,
        seed: u64,
        frame: u32,
        spp: u32,
        region: Region,
        pixels: Option<&[bool]>,
    ) -> Self {
        let (w, h) = (scene.camera.width as usize, scene.camera.height as usize);
        if let Some(n) = scene.split {
            return Self::uniform(w, h, n);
        }
        let mut map = Self::uniform(w, h, 1);
        if scene.max_depth <= 1 {
            // No light sample is taken.
            return map;
        }
        // Pilot statistics of the region's blocks and their neighbours within POOL blocks,
        // pooled over that neighbourhood: a few samples see a caustic's rare bright paths
        // only in some blocks, so one block alone would mostly miss them.
        let (bw, bh) = (w.div_ceil(TILE), h.div_ceil(TILE));
        let (bx0, by0) = ((region.x0 / TILE).saturating_sub(POOL), (region.y0 / TILE).saturating_sub(POOL));
        let (bx1, by1) =
            ((region.x1.div_ceil(TILE) + POOL).min(bw), (region.y1.div_ceil(TILE) + POOL).min(bh));
        let gw = bx1 - bx0;
        // The blocks that need a choice, and the blocks their pooling reads.
        let block = |bx: usize, by: usize| Region {
            x0: (bx * TILE).max(region.x0),
            y0: (by * TILE).max(region.y0),
            x1: ((bx + 1) * TILE).min(region.x1),
            y1: ((by + 1) * TILE).min(region.y1),
        };
        let needed = |bx: usize, by: usize| crate::render::any_selected(pixels, w, block(bx, by));
        let (rbx0, rby0, rbx1, rby1) =
            (region.x0 / TILE, region.y0 / TILE, region.x1.div_ceil(TILE), region.y1.div_ceil(TILE));
        let mut read = vec![pixels.is_none(); gw * (by1 - by0)];
        if pixels.is_some() {
            for by in rby0..rby1 {
                for bx in (rbx0..rbx1).filter(|&bx| needed(bx, by)) {
                    for ny in by.saturating_sub(POOL).max(by0)..(by + POOL + 1).min(by1) {
                        for nx in bx.saturating_sub(POOL).max(bx0)..(bx + POOL + 1).min(bx1) {
                            read[(ny - by0) * gw + (nx - bx0)] = true;
                        }
                    }
                }
            }
        }
        let blocks: Vec<(usize, usize)> =
            (by0..by1).flat_map(|by| (bx0..bx1).map(move |bx| (bx, by))).collect();
        let stats: Vec<PilotStats> = blocks
            .par_iter()
            .enumerate()
            .map(|(k, &(bx, by))| {
                if read[k] {
                    pilot_block(scene, seed, frame, bx * TILE, by * TILE, w, h)
                } else {
                    PilotStats::default()
                }
            })
            .collect();
        for by in rby0..rby1 {
            for bx in (rbx0..rbx1).filter(|&bx| pixels.is_none() || needed(bx, by)) {
                let mut pooled = PilotStats::default();
                for ny in by.saturating_sub(POOL).max(by0)..(by + POOL + 1).min(by1) {
                    for nx in bx.saturating_sub(POOL).max(bx0)..(bx + POOL + 1).min(bx1) {
                        pooled.add(&stats[(ny - by0) * gw + (nx - bx0)]);
                    }
                }
                let choice = pooled.choose(spp);
                let b = by * map.blocks_x + bx;
                map.n[b] = choice.paths as u8;
                map.lights[b] = choice.lights as u8;
                // A block the objects mostly cover shows the objects layer itself in an
                // insertion (the composite's mask), whose error the full scene's choice fits.
                if 2 * pooled.objects < pooled.samples {
                    map.n_differential[b] = pooled.differential_split(spp) as u8;
                    map.lights_differential[b] = 1;
                    map.n_adaptive[b] = 1;
                } else {
                    map.n_differential[b] = choice.paths as u8;
                    map.lights_differential[b] = choice.lights as u8;
                    map.n_adaptive[b] = choice.paths as u8;
                }
            }
        }
        map
    }
}

/// A block's pilot sums, over its pilot pixels: the variances of D and I between the two
/// stratified batches and per sample, the light sample's own variance at the first vertex,
/// and the rays each part traced.
#[derive(Clone, Copy, Debug, Default)]
struct PilotStats {
    /// Variances of the batch means of D and I.
    v_d: f64,
    v_i: f64,
    /// Per-sample variances of D and I.
    s_d: f64,
    s_i: f64,
    /// The per-sample variance of the first vertex's light sample given the vertex
    /// (E[Var(N | x)], from pairs of independent light samples).
    v_light: f64,
    c_d: u64,
    c_i: u64,
    /// Pilot samples that took a light sample at a first scattering vertex.
    reached: u64,
    samples: u64,
    /// Pilot samples whose camera ray hit a synthetic object first.
    objects: u64,
}

impl PilotStats {
    fn add(&mut self, o: &PilotStats) {
        self.v_d += o.v_d;
        self.v_i += o.v_i;
        self.s_d += o.s_d;
        self.s_i += o.s_i;
        self.v_light += o.v_light;
        self.c_d += o.c_d;
        self.c_i += o.c_i;
        self.reached += o.reached;
        self.samples += o.samples;
        self.objects += o.objects;
    }

    /// The continuations of a differential render ([`SplitMap::for_layers`]): the direct part
    /// taken to converge as n^-1.5, the continuation as n^-1, so V_I / V_D grows by
    /// (spp / 4)^0.5 from the pilot's batches to the render; rounded, 1 ..= [`MAX_AUTO_SPLIT`].
    fn differential_split(&self, spp: u32) -> u32 {
        if self.v_i <= 0.0 || self.c_i == 0 {
            return 1;
        }
        let growth = (spp.max(PILOT_SPP / 2) as f64 / (PILOT_SPP / 2) as f64).sqrt();
        let ratio = if self.v_d > 0.0 {
            growth * (self.v_i / self.v_d) * (self.c_d.max(1) as f64 / self.c_i as f64)
        } else {
            f64::INFINITY
        };
        (ratio.sqrt().round().min(MAX_AUTO_SPLIT as f64) as u32).max(1)
    }

    /// The (continuations n, light samples m) of least variance × cost for an estimate of
    /// `spp` samples, over 1 ..= [`MAX_AUTO_SPLIT`] and 1 ..= [`MAX_AUTO_LIGHTS`].
    ///
    /// Each part's variance at `spp` samples is extrapolated from its batches of four: a batch
    /// gains k = per-sample variance / (4 × batch variance) over independent samples, taken in
    /// [1, 2] (1: none, as for a high-dimensional continuation; 2: the n^-1.5 of a smooth 2-D
    /// integrand over a net, Owen 1997), and n samples gain n^(α − 1) = k^(log₄ n), so
    /// V(spp) = V(4) · (4 / spp) / k^(log₄ spp − 1). With a share f of D's per-sample variance
    /// that is the light sample's own, V = V_D·(1 − f + f/m) + V_I/n at cost
    /// C_D + (m − 1)·C_L + n·C_I + C_0, in rays ([`LIGHT_SAMPLE_COST`] per sample that reached
    /// a first vertex, [`SAMPLE_COST`] per sample). With m = 1 the best n is
    /// √((V_I / V_D) · (C_D + C_0) / C_I) (the module's formula), taken at the nearer integer
    /// of the product.
    fn choose(&self, spp: u32) -> Split {
        let batch = (PILOT_SPP / 2) as f64;
        let spp = spp.max(1) as f64;
        let extrapolated = |s: f64, v: f64| {
            let k = if s > 0.0 && v > 0.0 { (s / (batch * v)).clamp(1.0, 2.0) } else { 1.0 };
            v * (batch / spp) / k.powf(spp.ln() / batch.ln() - 1.0)
        };
        let v_d = extrapolated(self.s_d, self.v_d);
        let v_i = if self.c_i == 0 { 0.0 } else { extrapolated(self.s_i, self.v_i) };
        let share = if self.s_d > 0.0 { (self.v_light / self.s_d).clamp(0.0, 1.0) } else { 0.0 };
        let c_light = LIGHT_SAMPLE_COST * self.reached as f64;
        let (c_d, c_i) = (self.c_d as f64 + SAMPLE_COST * self.samples as f64, self.c_i as f64);
        let mut best = (Split { paths: 1, lights: 1 }, f64::INFINITY);
        for lights in 1..=MAX_AUTO_LIGHTS {
            for paths in 1..=MAX_AUTO_SPLIT {
                let (m, n) = (lights as f64, paths as f64);
                let v = v_d * (1.0 - share + share / m) + v_i / n;
                let c = c_d.max(1.0) + (m - 1.0) * c_light + n * c_i;
                // Ties keep the fewer rays.
                if v * c < best.1 * (1.0 - 1e-9) {
                    best = (Split { paths, lights }, v * c);
                }
            }
        }
        best.0
    }
}

/// The pilot statistics of the block whose corner is (x0, y0).
fn pilot_block(
    scene: &RenderScene,
    seed: u64,
    frame: u32,
    x0: usize,
    y0: usize,
    w: usize,
    h: usize,
) -> PilotStats {
    let mut stats = PilotStats::default();
    let step = TILE / PILOT_GRID;
    for gy in 0..PILOT_GRID {
        for gx in 0..PILOT_GRID {
            let (x, y) = (x0 + gx * step + step / 2, y0 + gy * step + step / 2);
            if x >= w || y >= h {
                continue;
            }
            // Means of D and I over two stratified batches of the pixel's samples; D's sum of
            // squares and the light samples' squared differences.
            let mut batch = [[0.0f64; 2]; 2];
            let (mut d2, mut i2) = (0.0f64, 0.0f64);
            let mut light2 = 0.0f64;
            let pixel = PixelSampler::new(seed, x as u32, y as u32, frame);
            for i in 0..PILOT_SPP {
                let mut sampler = pixel.sample(i);
                let (px, py, time) = camera_sample(scene, x, y, &mut sampler);
                let mut probe = SplitProbe::default();
                scene.li_probe(camera_ray(scene, px, py, time), &mut sampler, &mut probe);
                let finite = |l: f32| if l.is_finite() { l as f64 } else { 0.0 };
                let b = (i / (PILOT_SPP / 2)) as usize;
                let d = finite(luminance(probe.direct));
                batch[b][0] += d / (PILOT_SPP / 2) as f64;
                let ind = finite(luminance(probe.indirect));
                batch[b][1] += ind / (PILOT_SPP / 2) as f64;
                d2 += d * d;
                i2 += ind * ind;
                light2 += 0.5 * finite(probe.nee_diff).powi(2);
                stats.c_d += probe.rays_direct as u64;
                stats.c_i += probe.rays_indirect as u64;
                stats.reached += probe.reached as u64;
                stats.samples += 1;
                stats.objects += probe.object as u64;
            }
            stats.v_d += 0.5 * (batch[0][0] - batch[1][0]).powi(2);
            stats.v_i += 0.5 * (batch[0][1] - batch[1][1]).powi(2);
            // Per-sample variances (unbiased sample variances over the eight samples).
            let n = PILOT_SPP as f64;
            let sample_variance = |sq: f64, mean: f64| ((sq - n * mean * mean) / (n - 1.0)).max(0.0);
            stats.s_d += sample_variance(d2, 0.5 * (batch[0][0] + batch[1][0]));
            stats.s_i += sample_variance(i2, 0.5 * (batch[0][1] + batch[1][1]));
            stats.v_light += light2 / n;
        }
    }
    stats
}
