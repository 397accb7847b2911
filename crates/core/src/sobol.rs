//! Owen-scrambled, shuffled Sobol points in blocks of four dimensions
//! (Burley 2020, "Practical Hash-based Owen Scrambling", JCGT 9(4)).
//!
//! Each 4-D block uses Sobol dimensions 0–3 (direction numbers from Joe & Kuo 2008), with the
//! point index shuffled by a nested uniform scramble and every coordinate Owen-scrambled by a
//! hash seeded per block and dimension. Consecutive blocks are decorrelated by their seeds
//! ("padding"), so a path can draw as many dimensions as it needs while every 4-D block stays
//! stratified.

/// Direction numbers `v[i]` (bit i of the index toggles `v[i]`) for one Sobol dimension of
/// degree `s` with primitive-polynomial coefficients `a` and initial values `m`.
const fn directions(s: usize, a: u32, m: [u32; 3]) -> [u32; 32] {
    let mut v = [0u32; 32];
    let mut i = 0;
    while i < 32 {
        if i < s {
            v[i] = m[i] << (31 - i);
        } else {
            let mut x = v[i - s] ^ (v[i - s] >> s);
            let mut k = 1;
            while k < s {
                if (a >> (s - 1 - k)) & 1 == 1 {
                    x ^= v[i - k];
                }
                k += 1;
            }
            v[i] = x;
        }
        i += 1;
    }
    v
}

const fn van_der_corput() -> [u32; 32] {
    let mut v = [0u32; 32];
    let mut i = 0;
    while i < 32 {
        v[i] = 1 << (31 - i);
        i += 1;
    }
    v
}

/// Direction numbers of Sobol dimensions 0–3.
const SOBOL_DIRECTIONS: [[u32; 32]; 4] =
    [van_der_corput(), directions(1, 0, [1, 0, 0]), directions(2, 1, [1, 3, 0]), directions(3, 1, [1, 3, 1])];

/// Byte tables: `BYTE_TABLES[dim][k][b]` is the XOR of the direction numbers selected by byte
/// `b` at byte position `k` of the index, so a coordinate costs four lookups.
const BYTE_TABLES: [[[u32; 256]; 4]; 4] = byte_tables();

/// `table[b]` = XOR of the `words[bit]` whose bit is set in byte `b`.
const fn byte_table(words: [u32; 8]) -> [u32; 256] {
    let mut table = [0u32; 256];
    let mut b = 0;
    while b < 256 {
        let mut x = 0u32;
        let mut bit = 0;
        while bit < 8 {
            if (b >> bit) & 1 == 1 {
                x ^= words[bit];
            }
            bit += 1;
        }
        table[b] = x;
        b += 1;
    }
    table
}

const fn byte_tables() -> [[[u32; 256]; 4]; 4] {
    let mut t = [[[0u32; 256]; 4]; 4];
    let mut d = 0;
    while d < 4 {
        let mut k = 0;
        while k < 4 {
            let mut words = [0u32; 8];
            let mut bit = 0;
            while bit < 8 {
                words[bit] = SOBOL_DIRECTIONS[d][k * 8 + bit];
                bit += 1;
            }
            t[d][k] = byte_table(words);
            k += 1;
        }
        d += 1;
    }
    t
}

/// The unscrambled Sobol coordinate of point `index` in dimension `dim` (< 4), as 32 bits.
#[inline]
pub fn sobol_u32(index: u32, dim: usize) -> u32 {
    let t = &BYTE_TABLES[dim];
    t[0][(index & 0xff) as usize]
        ^ t[1][((index >> 8) & 0xff) as usize]
        ^ t[2][((index >> 16) & 0xff) as usize]
        ^ t[3][(index >> 24) as usize]
}

/// Reference implementation of [`sobol_u32`]: XOR of the direction numbers of the set bits.
pub fn sobol_u32_bitwise(mut index: u32, dim: usize) -> u32 {
    let v = &SOBOL_DIRECTIONS[dim];
    let mut x = 0u32;
    while index != 0 {
        let bit = index.trailing_zeros() as usize;
        x ^= v[bit];
        index &= index - 1;
    }
    x
}

/// Burley's hash-based Laine–Karras permutation (his equation with improved constants): a
/// nested uniform scramble of the bits of `x` ordered from least significant.
#[inline]
fn laine_karras_permutation(mut x: u32, seed: u32) -> u32 {
    x = x.wrapping_add(seed);
    x ^= x.wrapping_mul(0x6c50_b47c);
    x ^= x.wrapping_mul(0xb82f_1e52);
    x ^= x.wrapping_mul(0xc7af_e638);
    x ^= x.wrapping_mul(0x8d22_f6e6);
    x
}

/// Nested uniform (Owen) scramble of a 32-bit fixed-point coordinate.
#[inline]
pub fn nested_uniform_scramble(x: u32, seed: u32) -> u32 {
    laine_karras_permutation(x.reverse_bits(), seed).reverse_bits()
}

const TO_UNIT: f32 = 1.0 / 4_294_967_296.0;
/// The largest f32 below 1.
pub const ONE_MINUS_EPSILON: f32 = 1.0 - f32::EPSILON / 2.0;

/// Byte tables for the fast path of [`owen_sobol_4d`]: indexed by the bytes of the
/// *bit-reversed* 16-bit index `r` (so no reversal is needed after shuffling) and returning
/// the *bit-reversed* Sobol coordinate (the form the Laine–Karras permutation works on):
/// `REVERSED[dim][k][b] = XOR over bits t of b of reverse(v[15 − (8k + t)])`.
const REVERSED: [[[u32; 256]; 2]; 4] = reversed_tables();

const fn reversed_tables() -> [[[u32; 256]; 2]; 4] {
    let mut t = [[[0u32; 256]; 2]; 4];
    let mut d = 0;
    while d < 4 {
        let mut k = 0;
        while k < 2 {
            let mut words = [0u32; 8];
            let mut bit = 0;
            while bit < 8 {
                words[bit] = SOBOL_DIRECTIONS[d][15 - (k * 8 + bit)].reverse_bits();
                bit += 1;
            }
            t[d][k] = byte_table(words);
            k += 1;
        }
        d += 1;
    }
    t
}

/// Point `index` of the shuffled, Owen-scrambled 4-D Sobol sequence selected by `seed`.
///
/// The index is shuffled by a nested uniform scramble of its low 16 bits (all 32 bits for
/// larger indices): the shuffled points of an aligned block of 2^k indices are again an
/// aligned block, so each 4-D block stays a (t, m, 4)-net whatever its shuffle.
#[inline]
pub fn owen_sobol_4d(index: u32, seed: u32) -> [f32; 4] {
    owen_sobol_4d_seeded(index, &Sobol4dSeeds::new(seed))
}

/// The scrambling seeds [`owen_sobol_4d`] derives from its `seed`: the index shuffle's and
/// one per dimension (a chain of hashes). They depend only on the seed, so a caller that
/// draws many points with one seed derives them once.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Sobol4dSeeds {
    index: u32,
    dims: [u32; 4],
}

impl Sobol4dSeeds {
    /// The seeds of `seed`.
    #[inline]
    pub fn new(seed: u32) -> Self {
        let mut dims = [0u32; 4];
        let mut dim_seed = seed;
        for d in &mut dims {
            dim_seed = crate::rng::hash_u32(dim_seed ^ 0x9e37_79b9);
            *d = dim_seed;
        }
        Self { index: crate::rng::hash_u32(seed), dims }
    }
}

/// [`owen_sobol_4d`] with its seeds derived beforehand.
///
/// On x86-64 CPUs with AVX2 the same integer steps run compiled for it (four-lane 32-bit
/// multiplies and byte shuffles for the bit reversals, where baseline SSE2 emulates both):
/// the same bits, chosen once per process.
#[inline]
pub fn owen_sobol_4d_seeded(index: u32, seeds: &Sobol4dSeeds) -> [f32; 4] {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU has the features `owen_sobol_4d_avx2` is compiled for.
        return unsafe { owen_sobol_4d_avx2(index, seeds) };
    }
    owen_sobol_4d_impl(index, seeds)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn owen_sobol_4d_avx2(index: u32, seeds: &Sobol4dSeeds) -> [f32; 4] {
    owen_sobol_4d_impl(index, seeds)
}

/// The steps of [`owen_sobol_4d_seeded`], compiled into each of its variants.
#[inline(always)]
fn owen_sobol_4d_impl(index: u32, seeds: &Sobol4dSeeds) -> [f32; 4] {
    let index_seed = seeds.index;
    let mut out = [0.0; 4];
    if index < 1 << 16 {
        // Fast path: r = LK(reverse16(index)) holds the shuffled index bit-reversed in its
        // low 16 bits; the tables turn it straight into reversed Sobol coordinates.
        let r = laine_karras_permutation(index.reverse_bits() >> 16, index_seed) & 0xffff;
        let (lo, hi) = ((r & 0xff) as usize, (r >> 8) as usize);
        // The four dimensions lane by lane, each step over all four, so that the compiler
        // keeps them in one SIMD register (the same operations as one at a time).
        let mut x: [u32; 4] = std::array::from_fn(|dim| REVERSED[dim][0][lo] ^ REVERSED[dim][1][hi]);
        for (v, s) in x.iter_mut().zip(seeds.dims) {
            *v = v.wrapping_add(s);
        }
        for k in [0x6c50_b47c_u32, 0xb82f_1e52, 0xc7af_e638, 0x8d22_f6e6] {
            for v in &mut x {
                *v ^= v.wrapping_mul(k);
            }
        }
        for (o, v) in out.iter_mut().zip(x) {
            *o = (v.reverse_bits() as f32 * TO_UNIT).min(ONE_MINUS_EPSILON);
        }
    } else {
        let shuffled = nested_uniform_scramble(index, index_seed);
        for (dim, o) in out.iter_mut().enumerate() {
            let x = nested_uniform_scramble(sobol_u32(shuffled, dim), seeds.dims[dim]);
            *o = (x as f32 * TO_UNIT).min(ONE_MINUS_EPSILON);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every pair of the first two dimensions forms a (0, m, 2)-net: each elementary interval
    /// of area 2^-m holds exactly one of the first 2^m points.
    #[test]
    fn first_two_dimensions_form_a_zero_net() {
        let m = 8u32;
        let n = 1u32 << m;
        for split in 0..=m {
            let (bx, by) = (split, m - split);
            let mut seen = vec![false; n as usize];
            for i in 0..n {
                let x = sobol_u32(i, 0) >> (32 - bx).min(31) >> if bx == 0 { 1 } else { 0 };
                let y = sobol_u32(i, 1) >> (32 - by).min(31) >> if by == 0 { 1 } else { 0 };
                let cell = ((x << by) | y) as usize;
                assert!(!seen[cell], "split {bx}/{by}: cell {cell} twice");
                seen[cell] = true;
            }
        }
    }

    #[test]
    fn each_dimension_is_stratified_after_scrambling() {
        let n = 64u32;
        for seed in [1u32, 77, 12345] {
            let mut cells = vec![[0u32; 4]; n as usize];
            for i in 0..n {
                let p = owen_sobol_4d(i, seed);
                for d in 0..4 {
                    assert!((0.0..1.0).contains(&p[d]));
                    cells[(p[d] * n as f32) as usize][d] += 1;
                }
            }
            assert!(cells.iter().all(|c| c.iter().all(|&k| k == 1)), "seed {seed}");
        }
    }

    #[test]
    fn fast_path_equals_the_definition() {
        // The fast path must equal shuffle → Sobol → Owen scramble written out plainly.
        for seed in [1u32, 99, 0xdead_beef] {
            let index_seed = crate::rng::hash_u32(seed);
            for index in [0u32, 1, 2, 63, 64, 1000, 65_535] {
                let shuffled = nested_uniform_scramble(index << 16, index_seed) >> 16;
                let mut dim_seed = seed;
                let got = owen_sobol_4d(index, seed);
                for (dim, g) in got.iter().enumerate() {
                    dim_seed = crate::rng::hash_u32(dim_seed ^ 0x9e37_79b9);
                    let x = nested_uniform_scramble(sobol_u32(shuffled, dim), dim_seed);
                    assert_eq!(*g, (x as f32 * TO_UNIT).min(ONE_MINUS_EPSILON), "index {index} dim {dim}");
                }
            }
        }
    }

    #[test]
    fn the_avx2_variant_gives_the_baseline_bits() {
        let mut r = crate::rng::Pcg32::new(3, 5);
        for _ in 0..20_000 {
            let seeds = Sobol4dSeeds::new(r.next_u32());
            let index = r.next_u32() >> (r.next_u32() % 32);
            let base = owen_sobol_4d_impl(index, &seeds);
            assert_eq!(
                owen_sobol_4d_seeded(index, &seeds).map(f32::to_bits),
                base.map(f32::to_bits),
                "index {index}"
            );
            #[cfg(target_arch = "x86_64")]
            if std::arch::is_x86_feature_detected!("avx2") {
                // SAFETY: the CPU has AVX2.
                let fast = unsafe { owen_sobol_4d_avx2(index, &seeds) };
                assert_eq!(fast.map(f32::to_bits), base.map(f32::to_bits), "index {index}");
            }
        }
    }

    #[test]
    fn byte_tables_match_the_bitwise_definition() {
        let mut r = crate::rng::Pcg32::new(9, 9);
        for _ in 0..10_000 {
            let i = r.next_u32();
            for d in 0..4 {
                assert_eq!(sobol_u32(i, d), sobol_u32_bitwise(i, d));
            }
        }
    }

    #[test]
    fn dimension_two_follows_its_recurrence() {
        // Joe–Kuo dimension 3 (s = 2, a = 1, m = 1, 3): v1 = 1/2, v2 = 3/4,
        // v3 = v1 ^ v1/4 ^ v2 = 3/8; the points are XORs of those by the index bits.
        let got: Vec<f64> = (0..8).map(|i| sobol_u32(i, 2) as f64 / 4_294_967_296.0).collect();
        assert_eq!(got, vec![0.0, 0.5, 0.75, 0.25, 0.375, 0.875, 0.625, 0.125]);
    }
}
