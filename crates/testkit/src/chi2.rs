//! One chi-square goodness-of-fit harness for every direction sampler (after Mitsuba's
//! `chi2.py` and PBR's `bsdfs_test.cpp`): samples are binned over the sphere in (cos θ, φ)
//! cells, expected counts come from integrating the sampler's claimed density over each
//! cell, cells with small expectation are pooled, and Pearson's statistic is turned into a
//! p-value with the regularised incomplete gamma function.

use glam::{Vec2, Vec3};
use inlay_core::rng::Pcg32;

/// Cells in cos θ.
pub const THETA_CELLS: usize = 40;
/// Cells in φ.
pub const PHI_CELLS: usize = 80;
/// Quadrature points per cell edge when integrating the density.
const QUAD: usize = 10;
/// Cells expecting fewer samples than this are pooled.
const MIN_EXPECTED: f64 = 5.0;

/// Result of one chi-square test.
#[derive(Clone, Debug)]
pub struct Chi2Result {
    /// Pearson's statistic.
    pub statistic: f64,
    /// Degrees of freedom after pooling.
    pub dof: usize,
    /// Probability of a statistic at least this large if the density is right.
    pub p_value: f64,
    /// Fraction of samples the sampler returned (the rest were `None`).
    pub accepted: f64,
    /// Integral of the density over the sphere (should equal `accepted` for a sampler that
    /// fails only where it has no density).
    pub pdf_integral: f64,
}

fn cell_of(d: Vec3) -> usize {
    let ct = d.z.clamp(-1.0, 1.0);
    let i = (((ct + 1.0) * 0.5 * THETA_CELLS as f32) as usize).min(THETA_CELLS - 1);
    let mut phi = d.y.atan2(d.x);
    if phi < 0.0 {
        phi += std::f32::consts::TAU;
    }
    let j = ((phi / std::f32::consts::TAU * PHI_CELLS as f32) as usize).min(PHI_CELLS - 1);
    i * PHI_CELLS + j
}

/// Expected probability of each cell under `pdf` (solid-angle density over the sphere).
pub fn integrate_cells(pdf: &dyn Fn(Vec3) -> f64) -> Vec<f64> {
    let mut out = vec![0.0; THETA_CELLS * PHI_CELLS];
    let dz = 2.0 / THETA_CELLS as f64;
    let dphi = std::f64::consts::TAU / PHI_CELLS as f64;
    for i in 0..THETA_CELLS {
        for j in 0..PHI_CELLS {
            let mut acc = 0.0;
            for a in 0..QUAD {
                for b in 0..QUAD {
                    let z = -1.0 + (i as f64 + (a as f64 + 0.5) / QUAD as f64) * dz;
                    let phi = (j as f64 + (b as f64 + 0.5) / QUAD as f64) * dphi;
                    let r = (1.0 - z * z).max(0.0).sqrt();
                    let d = Vec3::new((r * phi.cos()) as f32, (r * phi.sin()) as f32, z as f32);
                    acc += pdf(d);
                }
            }
            // dω = dz dφ on the sphere.
            out[i * PHI_CELLS + j] = acc / (QUAD * QUAD) as f64 * dz * dphi;
        }
    }
    out
}

/// Runs the test with `n` samples drawn from `sample(u)` with three uniforms each.
pub fn chi2_test(
    n: usize,
    seed: u64,
    sample: &dyn Fn([f32; 3]) -> Option<Vec3>,
    pdf: &dyn Fn(Vec3) -> f64,
) -> Chi2Result {
    let mut rng = Pcg32::new(seed, 0x5eed);
    let mut counts = vec![0.0f64; THETA_CELLS * PHI_CELLS];
    let mut accepted = 0usize;
    for _ in 0..n {
        let u = [rng.next_f32(), rng.next_f32(), rng.next_f32()];
        if let Some(d) = sample(u) {
            if d.is_finite() && d.length_squared() > 0.0 {
                counts[cell_of(d.normalize())] += 1.0;
                accepted += 1;
            }
        }
    }
    let probs = integrate_cells(pdf);
    let pdf_integral: f64 = probs.iter().sum();
    let expected: Vec<f64> = probs.iter().map(|p| p * n as f64).collect();
    // Pool cells by increasing expectation until each pool expects MIN_EXPECTED.
    let mut order: Vec<usize> = (0..expected.len()).collect();
    order.sort_by(|&a, &b| expected[a].total_cmp(&expected[b]));
    let mut statistic = 0.0;
    let mut dof = 0usize;
    let (mut pool_e, mut pool_o) = (0.0, 0.0);
    for &k in &order {
        pool_e += expected[k];
        pool_o += counts[k];
        if pool_e >= MIN_EXPECTED {
            statistic += (pool_o - pool_e) * (pool_o - pool_e) / pool_e;
            dof += 1;
            pool_e = 0.0;
            pool_o = 0.0;
        }
    }
    if pool_e > 0.0 {
        statistic += (pool_o - pool_e) * (pool_o - pool_e) / pool_e.max(MIN_EXPECTED);
        dof += 1;
    } else if pool_o > 0.0 {
        // Samples where the density claims nothing: a definite failure.
        statistic = f64::INFINITY;
    }
    let dof = dof.saturating_sub(1).max(1);
    let p_value = 1.0 - regularized_gamma_p(dof as f64 / 2.0, statistic / 2.0);
    Chi2Result { statistic, dof, p_value, accepted: accepted as f64 / n as f64, pdf_integral }
}

/// Šidák-corrected significance level for one of `tests` tests at overall level `alpha`.
pub fn sidak(alpha: f64, tests: usize) -> f64 {
    1.0 - (1.0 - alpha).powf(1.0 / tests.max(1) as f64)
}

/// Regularised lower incomplete gamma P(a, x): series for x < a + 1, Lentz's continued
/// fraction for the complement otherwise (Press et al., Numerical Recipes §6.2).
pub fn regularized_gamma_p(a: f64, x: f64) -> f64 {
    if x.is_infinite() {
        return 1.0;
    }
    if x <= 0.0 {
        return 0.0;
    }
    let gln = ln_gamma(a);
    if x < a + 1.0 {
        let mut ap = a;
        let mut sum = 1.0 / a;
        let mut del = sum;
        for _ in 0..10_000 {
            ap += 1.0;
            del *= x / ap;
            sum += del;
            if del.abs() < sum.abs() * 1e-15 {
                break;
            }
        }
        (sum * (-x + a * x.ln() - gln).exp()).min(1.0)
    } else {
        let tiny = 1e-300;
        let mut b = x + 1.0 - a;
        let mut c = 1.0 / tiny;
        let mut d = 1.0 / b;
        let mut h = d;
        for i in 1..10_000 {
            let an = -(i as f64) * (i as f64 - a);
            b += 2.0;
            d = an * d + b;
            if d.abs() < tiny {
                d = tiny;
            }
            c = b + an / c;
            if c.abs() < tiny {
                c = tiny;
            }
            d = 1.0 / d;
            let del = d * c;
            h *= del;
            if (del - 1.0).abs() < 1e-15 {
                break;
            }
        }
        1.0 - (-x + a * x.ln() - gln).exp() * h
    }
}

/// ln Γ(x) by the Lanczos approximation (g = 7, n = 9).
pub fn ln_gamma(x: f64) -> f64 {
    const G: [f64; 9] = [
        0.999_999_999_999_809_9,
        676.520_368_121_885_1,
        -1_259.139_216_722_402_8,
        771.323_428_777_653_1,
        -176.615_029_162_140_6,
        12.507_343_278_686_905,
        -0.138_571_095_265_720_12,
        9.984_369_578_019_572e-6,
        1.505_632_735_149_311_6e-7,
    ];
    if x < 0.5 {
        return (std::f64::consts::PI / (std::f64::consts::PI * x).sin()).ln() - ln_gamma(1.0 - x);
    }
    let x = x - 1.0;
    let mut a = G[0];
    let t = x + 7.5;
    for (i, g) in G.iter().enumerate().skip(1) {
        a += g / (x + i as f64);
    }
    0.5 * (std::f64::consts::TAU).ln() + (x + 0.5) * t.ln() - t + a.ln()
}

/// A uniform 2-D point from the first two of three uniforms.
pub fn uv(u: [f32; 3]) -> Vec2 {
    Vec2::new(u[1], u[2])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gamma_function_known_values() {
        assert!((ln_gamma(5.0) - 24f64.ln()).abs() < 1e-12);
        assert!((ln_gamma(0.5) - std::f64::consts::PI.sqrt().ln()).abs() < 1e-12);
        // Chi-square with 2 dof: P(x) = 1 - exp(-x/2).
        for x in [0.5, 2.0, 7.0, 30.0] {
            assert!((regularized_gamma_p(1.0, x / 2.0) - (1.0 - (-x / 2.0f64).exp())).abs() < 1e-12);
        }
    }

    fn uniform_sphere(u: [f32; 3]) -> Option<Vec3> {
        let z = 1.0 - 2.0 * u[0];
        let r = (1.0 - z * z).max(0.0).sqrt();
        let phi = std::f32::consts::TAU * u[1];
        Some(Vec3::new(r * phi.cos(), r * phi.sin(), z))
    }

    #[test]
    fn accepts_a_correct_sampler_and_rejects_a_wrong_density() {
        let good = chi2_test(200_000, 1, &uniform_sphere, &|_| 1.0 / (4.0 * std::f64::consts::PI));
        assert!(good.p_value > 0.01, "{good:?}");
        assert!((good.pdf_integral - 1.0).abs() < 1e-3);
        // Claim a cosine-weighted upper hemisphere for a uniform sphere sampler.
        let bad = chi2_test(200_000, 1, &uniform_sphere, &|d| (d.z.max(0.0) as f64) / std::f64::consts::PI);
        assert!(bad.p_value < 1e-6, "{bad:?}");
    }
}
