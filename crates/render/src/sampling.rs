//! Warps from the unit square, discrete and piecewise-constant distributions, MIS weights.

use std::f32::consts::{FRAC_1_PI, PI, TAU};

use glam::{Vec2, Vec3};

/// Cosine-weighted hemisphere about +Z (Malley's method on Shirley's concentric disk).
#[inline]
pub fn cosine_hemisphere(u: Vec2) -> Vec3 {
    let d = concentric_disk(u);
    let z = (1.0 - d.length_squared()).max(0.0).sqrt();
    Vec3::new(d.x, d.y, z)
}

/// Density of [`cosine_hemisphere`] in solid angle.
#[inline]
pub fn cosine_hemisphere_pdf(cos_theta: f32) -> f32 {
    cos_theta.max(0.0) * FRAC_1_PI
}

/// Shirley–Chiu concentric map of the square onto the unit disk.
#[inline]
pub fn concentric_disk(u: Vec2) -> Vec2 {
    let o = 2.0 * u - Vec2::ONE;
    if o.x == 0.0 && o.y == 0.0 {
        return Vec2::ZERO;
    }
    let (r, theta) = if o.x.abs() > o.y.abs() {
        (o.x, std::f32::consts::FRAC_PI_4 * (o.y / o.x))
    } else {
        (o.y, std::f32::consts::FRAC_PI_2 - std::f32::consts::FRAC_PI_4 * (o.x / o.y))
    };
    let (s, c) = theta.sin_cos();
    Vec2::new(r * c, r * s)
}

/// Uniform direction on the unit sphere.
#[inline]
pub fn uniform_sphere(u: Vec2) -> Vec3 {
    let z = 1.0 - 2.0 * u.x;
    let r = (1.0 - z * z).max(0.0).sqrt();
    let (s, c) = (TAU * u.y).sin_cos();
    Vec3::new(r * c, r * s, z)
}

/// Density of [`uniform_sphere`].
pub const UNIFORM_SPHERE_PDF: f32 = 1.0 / (4.0 * PI);

/// Uniform direction in the cone of half-angle acos(`cos_max`) about +Z.
#[inline]
pub fn uniform_cone(u: Vec2, cos_max: f32) -> Vec3 {
    let z = 1.0 - u.x * (1.0 - cos_max);
    let r = (1.0 - z * z).max(0.0).sqrt();
    let (s, c) = (TAU * u.y).sin_cos();
    Vec3::new(r * c, r * s, z)
}

/// Uniform barycentrics on a triangle (Heitz 2019's low-distortion map).
#[inline]
pub fn uniform_triangle(u: Vec2) -> (f32, f32) {
    if u.y > u.x {
        let b0 = u.x / 2.0;
        (b0, u.y - b0)
    } else {
        let b1 = u.y / 2.0;
        (u.x - b1, b1)
    }
}

/// Veach's power heuristic (β = 2) for two strategies with one sample each.
#[inline]
pub fn power_heuristic(pdf_a: f32, pdf_b: f32) -> f32 {
    let a = pdf_a * pdf_a;
    let b = pdf_b * pdf_b;
    if a == 0.0 {
        0.0
    } else if a.is_infinite() {
        1.0
    } else {
        a / (a + b)
    }
}

/// A piecewise-constant distribution over `n` cells of [0, 1).
#[derive(Clone, Debug)]
pub struct Distribution1D {
    cdf: Vec<f32>,
    func: Vec<f32>,
    integral: f32,
}

impl Distribution1D {
    /// From non-negative cell weights; an all-zero weight vector becomes uniform.
    pub fn new(weights: &[f32]) -> Self {
        let n = weights.len().max(1);
        let mut func: Vec<f32> =
            weights.iter().map(|w| if w.is_finite() { w.max(0.0) } else { 0.0 }).collect();
        if func.is_empty() {
            func.push(1.0);
        }
        let mut cdf = vec![0.0f32; n + 1];
        let mut acc = 0.0f64;
        for i in 0..n {
            acc += func[i] as f64 / n as f64;
            cdf[i + 1] = acc as f32;
        }
        let mut integral = acc as f32;
        if integral <= 0.0 {
            func.iter_mut().for_each(|f| *f = 1.0);
            for (i, c) in cdf.iter_mut().enumerate() {
                *c = i as f32 / n as f32;
            }
            integral = 1.0;
        } else {
            for c in cdf.iter_mut() {
                *c /= acc as f32;
            }
        }
        cdf[n] = 1.0;
        Self { cdf, func, integral }
    }

    /// Number of cells.
    pub fn len(&self) -> usize {
        self.func.len()
    }

    /// True when there are no cells (never: an empty input becomes one cell).
    pub fn is_empty(&self) -> bool {
        self.func.is_empty()
    }

    /// ∫ f over [0, 1) with the cell weights as f.
    pub fn integral(&self) -> f32 {
        self.integral
    }

    /// Samples a cell: `(cell, offset within cell in [0,1), pmf of the cell)`.
    #[inline]
    pub fn sample_discrete(&self, u: f32) -> (usize, f32, f32) {
        let n = self.func.len();
        // Largest i with cdf[i] <= u.
        let mut lo = 0usize;
        let mut hi = n;
        while hi - lo > 1 {
            let mid = (lo + hi) / 2;
            if self.cdf[mid] <= u {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        let width = self.cdf[lo + 1] - self.cdf[lo];
        let off =
            if width > 0.0 { ((u - self.cdf[lo]) / width).clamp(0.0, crate::ONE_MINUS_EPSILON) } else { 0.5 };
        (lo, off, width)
    }

    /// The probability of cell `i`.
    #[inline]
    pub fn pmf(&self, i: usize) -> f32 {
        self.func[i] / (self.integral * self.func.len() as f32)
    }

    /// Density on [0, 1) of the continuous version at cell `i`.
    #[inline]
    pub fn pdf_cell(&self, i: usize) -> f32 {
        self.func[i] / self.integral
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn distribution1d_pmf_sums_to_one_and_samples_cells() {
        let d = Distribution1D::new(&[1.0, 0.0, 3.0, 4.0]);
        let s: f32 = (0..4).map(|i| d.pmf(i)).sum();
        assert!((s - 1.0).abs() < 1e-6);
        assert_eq!(d.sample_discrete(0.0).0, 0);
        assert_eq!(d.sample_discrete(0.2).0, 2);
        assert_eq!(d.sample_discrete(0.99).0, 3);
        let z = Distribution1D::new(&[0.0, 0.0]);
        assert!((z.pmf(0) - 0.5).abs() < 1e-6);
    }

    #[test]
    fn warps_land_where_they_should() {
        for i in 0..16 {
            for j in 0..16 {
                let u = Vec2::new((i as f32 + 0.5) / 16.0, (j as f32 + 0.5) / 16.0);
                assert!((cosine_hemisphere(u).length() - 1.0).abs() < 1e-5);
                assert!((uniform_sphere(u).length() - 1.0).abs() < 1e-5);
                assert!(uniform_cone(u, 0.9).z >= 0.9 - 1e-6);
                let (b0, b1) = uniform_triangle(u);
                assert!(b0 >= 0.0 && b1 >= 0.0 && b0 + b1 <= 1.0 + 1e-6);
            }
        }
    }
}
