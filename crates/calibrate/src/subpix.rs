//! Sub-pixel refinement of chessboard (X-junction) corners.
//!
//! The estimator is the gradient-orthogonality one of Förstner & Gülch (1987), the same
//! principle OpenCV's `cornerSubPix` uses: for every pixel `q` near the corner `c`, the
//! image gradient `g(q)` is orthogonal to `q − c` (on an edge through `c` the gradient is
//! normal to the edge; in flat regions it is zero). Minimising
//! `Σ w(q) (g(q)ᵀ (q − c))²` over `c` gives the 2×2 normal equations
//! `(Σ w g gᵀ) c = Σ w g gᵀ q`, solved repeatedly with the Gaussian weight window
//! re-centred on the new estimate.
//!
//! Smoothing before the gradients does not bias the result: an X-junction is
//! point-symmetric about its centre (`I(c + v) = I(c − v)`), a Gaussian keeps that symmetry,
//! and the contributions of `c + v` and `c − v` cancel at the true centre.

use crate::gray::Gray;
use glam::DVec2;

/// Stop iterating when the estimate moves less than this (pixels).
const CONVERGENCE_PX: f64 = 1e-3;
/// Maximum number of re-centring iterations.
const MAX_ITERATIONS: usize = 30;
/// The Gaussian weight's standard deviation as a fraction of the window half-width.
pub const WEIGHT_SIGMA_FRACTION: f64 = 0.6;
/// Smallest acceptable ratio of the normal matrix's eigenvalues (rejects a single edge).
const MIN_EIGEN_RATIO: f64 = 0.02;

/// Refines `start` to sub-pixel accuracy using gradient images `gx`, `gy` and a square
/// window of half-width `half` pixels. Returns `None` if the normal equations are
/// degenerate (no corner structure) or the estimate leaves the window.
pub fn refine_corner(gx: &Gray, gy: &Gray, start: DVec2, half: usize) -> Option<DVec2> {
    let (w, h) = (gx.width as i64, gx.height as i64);
    let half_i = half as i64;
    let sigma = (half as f64 * WEIGHT_SIGMA_FRACTION).max(1.0);
    let inv_two_sigma2 = 1.0 / (2.0 * sigma * sigma);
    let mut c = start;
    for _ in 0..MAX_ITERATIONS {
        let cx = c.x.round() as i64;
        let cy = c.y.round() as i64;
        if cx - half_i < 0 || cy - half_i < 0 || cx + half_i >= w || cy + half_i >= h {
            return None;
        }
        let (mut a11, mut a12, mut a22, mut b1, mut b2) = (0.0f64, 0.0f64, 0.0f64, 0.0f64, 0.0f64);
        for y in (cy - half_i)..=(cy + half_i) {
            let dy = y as f64 - c.y;
            let row = (y * w) as usize;
            for x in (cx - half_i)..=(cx + half_i) {
                let dx = x as f64 - c.x;
                let wq = (-(dx * dx + dy * dy) * inv_two_sigma2).exp();
                let i = row + x as usize;
                let g1 = gx.data[i] as f64;
                let g2 = gy.data[i] as f64;
                let (p11, p12, p22) = (wq * g1 * g1, wq * g1 * g2, wq * g2 * g2);
                a11 += p11;
                a12 += p12;
                a22 += p22;
                // Right-hand side Σ w g gᵀ q with q relative to the current estimate.
                b1 += p11 * dx + p12 * dy;
                b2 += p12 * dx + p22 * dy;
            }
        }
        let det = a11 * a22 - a12 * a12;
        let tr = a11 + a22;
        if det.is_nan() || det <= 0.0 || tr <= 0.0 {
            return None;
        }
        // Eigenvalue ratio of the structure tensor: both directions must carry edges.
        let disc = ((a11 - a22) * (a11 - a22) + 4.0 * a12 * a12).sqrt();
        let (l_max, l_min) = ((tr + disc) / 2.0, (tr - disc) / 2.0);
        if l_min < MIN_EIGEN_RATIO * l_max {
            return None;
        }
        let step = DVec2::new((a22 * b1 - a12 * b2) / det, (a11 * b2 - a12 * b1) / det);
        c += step;
        if (c - start).length() > half as f64 {
            return None;
        }
        if step.length() < CONVERGENCE_PX {
            break;
        }
    }
    c.is_finite().then_some(c)
}
