//! Path splitting: several continuations from a path's first diffuse or glossy vertex, where
//! the camera ray and the light sample are shared, and how many to trace.
//!
//! A sample's radiance is D + I: D what the path gathers up to and at its first scattering
//! vertex (emission, next-event estimation), I what its continuation brings back. Averaging n
//! continuations gives variance V_D + V_I / n at cost C_D + n·C_I, whose product is smallest
//! at n* = √((V_I / V_D) · (C_D / C_I)) (the efficiency-optimal splitting factor, as in
//! Vorba & Křivánek 2016, "Adjoint-Driven Russian Roulette and Splitting", §3, without the
//! adjoint). Caustics through mirrors, which next-event estimation cannot see, make V_I large;
//! a sunlit ground makes V_D large. A pilot estimates the four quantities per 16×16 block
//! from a few samples of a few pixels (variances of stratified batch means, costs in rays
//! traced), with the sample streams of the render itself, so the choice is deterministic and
//! a tile rendered alone makes the same one.

use glam::Vec3;
use inlay_core::color::luminance;
use rayon::prelude::*;

use crate::geometry::RenderScene;
use crate::integrator::SplitProbe;
use crate::pixels::{camera_ray, camera_sample, Region, TILE};
use crate::sampler::PixelSampler;

/// Most continuations the automatic choice makes.
const MAX_AUTO_SPLIT: u32 = 4;
/// The pilot's statistics are pooled over blocks within this many blocks (a 5×5 patch).
const POOL: usize = 2;
/// Pilot pixels per block edge (a 4×4 grid) and samples per pilot pixel: two batches of
/// four, each a stratified set of the Sobol sequence, whose means differ by the noise a
/// stratified estimate keeps (a smooth integrand's much less than a caustic's).
const PILOT_GRID: usize = 4;
const PILOT_SPP: u32 = 8;

/// Continuations per 16×16 block of the image (blocks on the render's tile grid).
#[derive(Clone, Debug)]
pub struct SplitMap {
    blocks_x: usize,
    n: Vec<u8>,
}

impl SplitMap {
    /// The same factor everywhere.
    pub fn uniform(width: usize, height: usize, n: u32) -> Self {
        let (bx, by) = (width.div_ceil(TILE), height.div_ceil(TILE));
        Self { blocks_x: bx, n: vec![n.clamp(1, 255) as u8; bx * by] }
    }

    /// The factors, one per 16×16 block, row by row.
    pub fn factors(&self) -> &[u8] {
        &self.n
    }

    /// The factor at pixel (x, y).
    #[inline]
    pub fn at(&self, x: usize, y: usize) -> u32 {
        self.n.get((y / TILE) * self.blocks_x + x / TILE).copied().unwrap_or(1) as u32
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
        if scene.max_depth <= 2 {
            // No continuation carries light.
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
        // The pilot's batches hold four samples; the render's estimate holds `spp`. The
        // direct part (a 2-D integrand over a stratified set) converges as n^-1.5 (Owen
        // 1997), the high-dimensional continuation as n^-1, so V_I / V_D grows by
        // (spp / 4)^0.5 from the pilot to the render.
        let growth = (spp.max(PILOT_SPP / 2) as f64 / (PILOT_SPP / 2) as f64).sqrt();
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
                map.n[by * map.blocks_x + bx] = pooled.split(growth) as u8;
            }
        }
        map
    }
}

/// A block's pilot sums: variances of D and I (summed over its pilot pixels) and the rays
/// each part traced.
#[derive(Clone, Copy, Debug, Default)]
struct PilotStats {
    v_d: f64,
    v_i: f64,
    c_d: u64,
    c_i: u64,
}

impl PilotStats {
    fn add(&mut self, o: &PilotStats) {
        self.v_d += o.v_d;
        self.v_i += o.v_i;
        self.c_d += o.c_d;
        self.c_i += o.c_i;
    }

    /// n* = √(growth · (V_I / V_D) · (C_D / C_I)), rounded, 1 ..= [`MAX_AUTO_SPLIT`].
    fn split(&self, growth: f64) -> u32 {
        if self.v_i <= 0.0 || self.c_i == 0 {
            return 1;
        }
        let ratio = if self.v_d > 0.0 {
            growth * (self.v_i / self.v_d) * (self.c_d.max(1) as f64 / self.c_i as f64)
        } else {
            f64::INFINITY
        };
        (ratio.sqrt().round().min(MAX_AUTO_SPLIT as f64) as u32).max(1)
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
    let (mut v_d, mut v_i, mut c_d, mut c_i) = (0.0f64, 0.0f64, 0u64, 0u64);
    let step = TILE / PILOT_GRID;
    for gy in 0..PILOT_GRID {
        for gx in 0..PILOT_GRID {
            let (x, y) = (x0 + gx * step + step / 2, y0 + gy * step + step / 2);
            if x >= w || y >= h {
                continue;
            }
            // Means of D and I over two stratified batches of the pixel's samples.
            let mut batch = [[0.0f64; 2]; 2];
            let pixel = PixelSampler::new(seed, x as u32, y as u32, frame);
            for i in 0..PILOT_SPP {
                let mut sampler = pixel.sample(i);
                let (px, py, time) = camera_sample(scene, x, y, &mut sampler);
                let mut probe = SplitProbe::default();
                scene.li_probe(camera_ray(scene, px, py, time), &mut sampler, &mut probe);
                let lum = |v: Vec3| {
                    let l = luminance(v) as f64;
                    if l.is_finite() {
                        l
                    } else {
                        0.0
                    }
                };
                let b = (i / (PILOT_SPP / 2)) as usize;
                batch[b][0] += lum(probe.direct) / (PILOT_SPP / 2) as f64;
                batch[b][1] += lum(probe.indirect) / (PILOT_SPP / 2) as f64;
                c_d += probe.rays_direct as u64;
                c_i += probe.rays_indirect as u64;
            }
            v_d += 0.5 * (batch[0][0] - batch[1][0]).powi(2);
            v_i += 0.5 * (batch[0][1] - batch[1][1]).powi(2);
        }
    }
    PilotStats { v_d, v_i, c_d, c_i }
}
