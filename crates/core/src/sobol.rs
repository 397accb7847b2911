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
const SOBOL_DIRECTIONS: [[u32; 32]; 4] = [
    van_der_corput(),
    directions(1, 0, [1, 0, 0]),
    directions(2, 1, [1, 3, 0]),
    directions(3, 1, [1, 3, 1]),
];

/// The unscrambled Sobol coordinate of point `index` in dimension `dim` (< 4), as 32 bits.
#[inline]
pub fn sobol_u32(mut index: u32, dim: usize) -> u32 {
    let v = &SOBOL_DIRECTIONS[dim];
    let mut x = 0u32;
    let mut bit = 0;
    while index != 0 {
        if index & 1 == 1 {
            x ^= v[bit];
        }
        index >>= 1;
        bit += 1;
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

/// Point `index` of the shuffled, Owen-scrambled 4-D Sobol sequence selected by `seed`.
#[inline]
pub fn owen_sobol_4d(index: u32, seed: u32) -> [f32; 4] {
    let shuffled = nested_uniform_scramble(index, crate::rng::hash_u32(seed));
    let mut out = [0.0; 4];
    for (dim, o) in out.iter_mut().enumerate() {
        let dim_seed = crate::rng::hash_u32(seed ^ (0x9e37_79b9u32.wrapping_mul(dim as u32 + 1)));
        let x = nested_uniform_scramble(sobol_u32(shuffled, dim), dim_seed);
        *o = (x as f32 * TO_UNIT).min(ONE_MINUS_EPSILON);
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
    fn dimension_two_follows_its_recurrence() {
        // Joe–Kuo dimension 3 (s = 2, a = 1, m = 1, 3): v1 = 1/2, v2 = 3/4,
        // v3 = v1 ^ v1/4 ^ v2 = 3/8; the points are XORs of those by the index bits.
        let got: Vec<f64> = (0..8).map(|i| sobol_u32(i, 2) as f64 / 4_294_967_296.0).collect();
        assert_eq!(got, vec![0.0, 0.5, 0.75, 0.25, 0.375, 0.875, 0.625, 0.125]);
    }
}
