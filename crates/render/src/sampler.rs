//! The per-path sample source: Owen-scrambled Sobol points in 4-D blocks (see
//! `inlay_core::sobol`), selected only by (seed, pixel, sample index, frame): a tile or a frame
//! rendered alone draws exactly the samples a full run draws there.

use inlay_core::rng::{hash_u32, hash_u64};
use inlay_core::sobol::{owen_sobol_4d_seeded, Sobol4dSeeds};

/// Blocks drawn from the Owen-scrambled Sobol sequence: the camera sample and two bounces
/// (two blocks each: light sample, BSDF sample). Measured: 7 blocks gave the same RMSE on
/// the three bench scenes (±0.5 %) at a higher cost per sample.
pub const STRATIFIED_BLOCKS: u32 = 5;

/// The part of the sample streams shared by all of a pixel's samples: its seed and the
/// scrambling seeds of its stratified blocks, derived once per pixel.
#[derive(Clone, Debug)]
pub struct PixelSampler {
    pixel_seed: u32,
    blocks: [Sobol4dSeeds; STRATIFIED_BLOCKS as usize],
}

impl PixelSampler {
    /// The streams of pixel (x, y) in frame `frame` under `seed` (distinct for x, y < 2²¹
    /// and frames < 2²²).
    #[inline]
    pub fn new(seed: u64, x: u32, y: u32, frame: u32) -> Self {
        let key = (x as u64) ^ ((y as u64) << 21) ^ ((frame as u64) << 42);
        let h = hash_u64(hash_u64(seed) ^ key);
        let pixel_seed = (h ^ (h >> 32)) as u32;
        let mut blocks = [Sobol4dSeeds::default(); STRATIFIED_BLOCKS as usize];
        for (b, seeds) in blocks.iter_mut().enumerate() {
            *seeds = Sobol4dSeeds::new(block_seed(pixel_seed, b as u32));
        }
        Self { pixel_seed, blocks }
    }

    /// The sampler of sample `index`.
    #[inline]
    pub fn sample(&self, index: u32) -> PathSampler<'_> {
        PathSampler { pixel: self, index, block: 0 }
    }
}

/// The seed of block `block` of a pixel's paths.
#[inline]
fn block_seed(pixel_seed: u32, block: u32) -> u32 {
    hash_u32(pixel_seed ^ block.wrapping_mul(0x68e3_1da5).wrapping_add(0x1b87_3593))
}

/// Sample dimensions of one path, consumed in 4-D blocks.
#[derive(Clone, Debug)]
pub struct PathSampler<'a> {
    pixel: &'a PixelSampler,
    index: u32,
    block: u32,
}

impl PathSampler<'_> {
    /// The stream of continuation `k` of `n` split at this point: from here on it draws the
    /// blocks of sample index `index·n + k`, so the pixel's `spp·n` continuations together
    /// are one stratified Sobol set.
    #[inline]
    pub fn fork(&self, k: u32, n: u32) -> Self {
        Self { pixel: self.pixel, index: self.index.wrapping_mul(n).wrapping_add(k), block: self.block }
    }

    /// The four dimensions the next [`Self::next_4d`] gives, from an independent scramble of
    /// the same points (without drawing them): a second estimate beside the first, as
    /// stratified over the pixel's samples and independent of it.
    pub fn independent_4d(&self) -> [f32; 4] {
        let seed = block_seed(self.pixel.pixel_seed ^ 0x2545_f491, self.block);
        inlay_core::sobol::owen_sobol_4d(self.index, seed)
    }

    /// The next four dimensions: Owen-scrambled Sobol for the first [`STRATIFIED_BLOCKS`]
    /// blocks (the camera sample and the first bounces, where stratification pays), hashed
    /// independent numbers after that.
    #[inline]
    pub fn next_4d(&mut self) -> [f32; 4] {
        let block = self.block;
        self.block += 1;
        if let Some(seeds) = self.pixel.blocks.get(block as usize) {
            owen_sobol_4d_seeded(self.index, seeds)
        } else {
            let seed = block_seed(self.pixel.pixel_seed, block);
            let mut h = hash_u32(seed ^ self.index.wrapping_mul(0x9e37_79b9));
            let mut out = [0.0; 4];
            for o in &mut out {
                h = hash_u32(h.wrapping_add(0x6a09_e667));
                *o = (h >> 8) as f32 * (1.0 / 16_777_216.0);
            }
            out
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn streams_depend_only_on_their_indices() {
        let a: Vec<[f32; 4]> = (0..3).map(|_| PixelSampler::new(7, 10, 20, 0).sample(5).next_4d()).collect();
        assert!(a.windows(2).all(|w| w[0] == w[1]));
        let pixel = PixelSampler::new(7, 10, 20, 0);
        let mut s = pixel.sample(5);
        let b0 = s.next_4d();
        let b1 = s.next_4d();
        assert_ne!(b0, b1);
        assert_ne!(PixelSampler::new(7, 11, 20, 0).sample(5).next_4d(), b0);
        assert_ne!(PixelSampler::new(8, 10, 20, 0).sample(5).next_4d(), b0);
    }

    /// The per-pixel seeds give exactly the points of the seed chain written out: block b's
    /// points are `owen_sobol_4d(index, hash(pixel_seed ^ (b·K + C)))`.
    #[test]
    fn cached_block_seeds_equal_the_plain_streams() {
        let pixel = PixelSampler::new(42, 3, 9, 1);
        for index in [0u32, 1, 17, 63, 4095, 70_000] {
            let mut s = pixel.sample(index);
            for b in 0..STRATIFIED_BLOCKS {
                let want = inlay_core::sobol::owen_sobol_4d(index, block_seed(pixel.pixel_seed, b));
                assert_eq!(s.next_4d(), want, "index {index} block {b}");
            }
        }
    }

    #[test]
    fn pixel_dimensions_are_stratified_over_the_pixel_samples() {
        let n = 64;
        let mut cells = vec![0; 64];
        for i in 0..n {
            let p = PixelSampler::new(3, 1, 2, 0).sample(i).next_4d();
            cells[(p[0] * 8.0) as usize * 8 + (p[1] * 8.0) as usize] += 1;
        }
        assert!(cells.iter().all(|&c| c == 1), "{cells:?}");
    }
}
