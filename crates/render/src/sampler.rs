//! The per-path sample source: Owen-scrambled Sobol points in 4-D blocks (see
//! `inlay_core::sobol`), selected only by (seed, pixel, sample index, frame): a tile or a frame
//! rendered alone draws exactly the samples a full run draws there.

use inlay_core::rng::{hash_u32, hash_u64};
use inlay_core::sobol::owen_sobol_4d;

/// Blocks drawn from the Owen-scrambled Sobol sequence: the camera sample and two bounces
/// (two blocks each: light sample, BSDF sample). Measured: 7 blocks gave the same RMSE on
/// the three bench scenes (±0.5 %) at a higher cost per sample.
pub const STRATIFIED_BLOCKS: u32 = 5;

/// Sample dimensions of one path, consumed in 4-D blocks.
#[derive(Clone, Debug)]
pub struct PathSampler {
    pixel_seed: u32,
    index: u32,
    block: u32,
}

impl PathSampler {
    /// The sampler of sample `index` of pixel (x, y) in frame `frame` under `seed`
    /// (distinct streams for x, y < 2²¹ and frames < 2²²).
    #[inline]
    pub fn new(seed: u64, x: u32, y: u32, frame: u32, index: u32) -> Self {
        let key = (x as u64) ^ ((y as u64) << 21) ^ ((frame as u64) << 42);
        let h = hash_u64(hash_u64(seed) ^ key);
        Self { pixel_seed: (h ^ (h >> 32)) as u32, index, block: 0 }
    }

    /// The stream of continuation `k` of `n` split at this point: from here on it draws the
    /// blocks of sample index `index·n + k`, so the pixel's `spp·n` continuations together
    /// are one stratified Sobol set.
    #[inline]
    pub fn fork(&self, k: u32, n: u32) -> Self {
        Self {
            pixel_seed: self.pixel_seed,
            index: self.index.wrapping_mul(n).wrapping_add(k),
            block: self.block,
        }
    }

    /// The next four dimensions: Owen-scrambled Sobol for the first [`STRATIFIED_BLOCKS`]
    /// blocks (the camera sample and the first bounces, where stratification pays), hashed
    /// independent numbers after that.
    #[inline]
    pub fn next_4d(&mut self) -> [f32; 4] {
        let seed = hash_u32(self.pixel_seed ^ self.block.wrapping_mul(0x68e3_1da5).wrapping_add(0x1b87_3593));
        self.block += 1;
        if self.block <= STRATIFIED_BLOCKS {
            owen_sobol_4d(self.index, seed)
        } else {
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
        let a: Vec<[f32; 4]> = (0..3).map(|_| PathSampler::new(7, 10, 20, 0, 5).next_4d()).collect();
        assert!(a.windows(2).all(|w| w[0] == w[1]));
        let mut s = PathSampler::new(7, 10, 20, 0, 5);
        let b0 = s.next_4d();
        let b1 = s.next_4d();
        assert_ne!(b0, b1);
        assert_ne!(PathSampler::new(7, 11, 20, 0, 5).next_4d(), b0);
        assert_ne!(PathSampler::new(8, 10, 20, 0, 5).next_4d(), b0);
    }

    #[test]
    fn pixel_dimensions_are_stratified_over_the_pixel_samples() {
        let n = 64;
        let mut cells = vec![0; 64];
        for i in 0..n {
            let p = PathSampler::new(3, 1, 2, 0, i).next_4d();
            cells[(p[0] * 8.0) as usize * 8 + (p[1] * 8.0) as usize] += 1;
        }
        assert!(cells.iter().all(|&c| c == 1), "{cells:?}");
    }
}
