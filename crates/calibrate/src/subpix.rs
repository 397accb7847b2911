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
//!
//! **Line gating** ([`refine_corner_on_lines`]). Any edge inside the window that does not pass
//! through the corner breaks that symmetry and pulls the estimate: the board's outline or a
//! fold just beyond a foreshortened outer row of squares, a clipboard's rim, background
//! clutter. When the two board lines through the corner are known (from the grid), every
//! pixel's weight is multiplied by how well it belongs to one of them, as in the corner
//! refinement of Geiger et al. (2012): a flat-topped function of its distance to the line
//! (half-width [`LINE_BAND_PX`]) times how nearly its gradient is normal to that line. Both factors
//! are point-symmetric about the corner, so the estimator stays unbiased on a clean junction,
//! and an edge parallel to a line a few pixels off it no longer counts. The band and the
//! orientation ramp were chosen on synthetic ground truth (crates/calibrate/BENCHMARKS.md,
//! "fx on opencv_stereo_9x6"): wider bands let a nearby edge back in, narrower ones and a
//! stricter orientation test cost accuracy on clean corners.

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
/// Half-width (pixels) of the band around a corner line: a pixel at distance `d` from the line
/// has weight `exp(−(d / LINE_BAND_PX)⁴ / 2)` (flat over a blurred edge's profile, 0.61 at the
/// half-width, 0.013 at 6 px, 2e-5 at 8 px).
pub const LINE_BAND_PX: f64 = 3.5;
/// A pixel gets no weight from a line when the cosine² between its gradient and the line's
/// normal is below this; the weight ramps up to 1 for a gradient along the normal.
const LINE_MIN_COS2: f64 = 0.7;

/// Refines `start` to sub-pixel accuracy using gradient images `gx`, `gy` and a square
/// window of half-width `half` pixels. Returns `None` if the normal equations are
/// degenerate (no corner structure) or the estimate leaves the window.
pub fn refine_corner(gx: &Gray, gy: &Gray, start: DVec2, half: usize) -> Option<DVec2> {
    refine(gx, gy, start, half, None)
}

/// [`refine_corner`] counting only pixels on the two board lines through the corner, whose
/// image directions are `dirs` (any length, either sign; see the module docs).
pub fn refine_corner_on_lines(
    gx: &Gray,
    gy: &Gray,
    start: DVec2,
    half: usize,
    dirs: [DVec2; 2],
) -> Option<DVec2> {
    let normals = dirs.map(|d| {
        let d = d.normalize_or_zero();
        DVec2::new(-d.y, d.x)
    });
    if normals.contains(&DVec2::ZERO) {
        return None;
    }
    refine(gx, gy, start, half, Some(normals))
}

/// The iteration; `normals`: unit normals of the two corner lines, for line gating.
fn refine(gx: &Gray, gy: &Gray, start: DVec2, half: usize, normals: Option<[DVec2; 2]>) -> Option<DVec2> {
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
                let mut wq = (-(dx * dx + dy * dy) * inv_two_sigma2).exp();
                let i = row + x as usize;
                let g1 = gx.data[i] as f64;
                let g2 = gy.data[i] as f64;
                if let Some(ns) = &normals {
                    wq *= line_weight(ns, DVec2::new(dx, dy), DVec2::new(g1, g2));
                    if wq == 0.0 {
                        continue;
                    }
                }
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

/// How much a pixel at offset `v` from the corner with gradient `g` belongs to one of the
/// lines with unit normals `ns`: the larger over both lines of a super-Gaussian in the distance
/// `|n·v|` times a ramp from 0 (gradient [`LINE_MIN_COS2`] off the normal) to 1 (along it).
/// Unchanged by `v → −v`, `g → −g`: point symmetry is kept.
#[inline]
fn line_weight(ns: &[DVec2; 2], v: DVec2, g: DVec2) -> f64 {
    let g2 = g.length_squared();
    if g2 == 0.0 {
        return 0.0;
    }
    let inv_band2 = 1.0 / (LINE_BAND_PX * LINE_BAND_PX);
    ns.iter()
        .map(|n| {
            let cos2 = n.dot(g).powi(2) / g2;
            let u = n.dot(v).powi(2) * inv_band2;
            // Beyond 2.5 half-widths the band weight is below 3e-9: skip the exponential.
            if cos2 <= LINE_MIN_COS2 || u > 6.25 {
                return 0.0;
            }
            (-0.5 * u * u).exp() * (cos2 - LINE_MIN_COS2) / (1.0 - LINE_MIN_COS2)
        })
        .fold(0.0, f64::max)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gray;
    use inlay_core::Image;

    /// A blurred X-junction at `c` whose lines run along `d1`, `d2`; with `rim`, everything
    /// more than `rim` pixels beyond line 1 (on the bright side's far end) is dark, like a
    /// clipboard edge next to a board's outer row. Returns the gradient images.
    fn junction(c: DVec2, d1: DVec2, d2: DVec2, rim: Option<f64>) -> (Gray, Gray) {
        let (w, h) = (64usize, 64usize);
        let n1 = DVec2::new(-d1.y, d1.x).normalize();
        let n2 = DVec2::new(-d2.y, d2.x).normalize();
        let mut data = Vec::with_capacity(w * h);
        for y in 0..h {
            for x in 0..w {
                let mut acc = 0.0;
                for s in 0..16 {
                    let p = DVec2::new(
                        x as f64 - 0.375 + 0.25 * (s % 4) as f64,
                        y as f64 - 0.375 + 0.25 * (s / 4) as f64,
                    );
                    let (a, b) = (n1.dot(p - c), n2.dot(p - c));
                    acc += if rim.is_some_and(|r| a > r) {
                        0.15
                    } else if (a > 0.0) == (b > 0.0) {
                        0.9
                    } else {
                        0.1
                    };
                }
                data.push((acc / 16.0) as f32);
            }
        }
        let img = gray::gaussian_blur(&Image { width: w, height: h, data }, 0.8);
        gray::gradients(&gray::gaussian_blur(&img, 1.0))
    }

    #[test]
    fn line_gating_ignores_an_edge_beside_the_corner_and_keeps_a_clean_corner() {
        let c = DVec2::new(31.3, 32.6);
        // Lines 75° apart, as under perspective.
        let (d1, d2) = (DVec2::new(1.0, 0.2), DVec2::new(0.1, 1.0));
        let start = c + DVec2::new(0.6, -0.4);
        let half = 10;
        // Clean junction: both estimators are on the corner.
        let (gx, gy) = junction(c, d1, d2, None);
        let plain = refine_corner(&gx, &gy, start, half).expect("clean, plain");
        let gated = refine_corner_on_lines(&gx, &gy, start, half, [d1, -d2]).expect("clean, gated");
        assert!((plain - c).length() < 0.05 && (gated - c).length() < 0.05, "{plain} {gated} vs {c}");
        // A dark rim 9 px beyond line 1, inside the window (left02's clipboard edge is ~10 px
        // off): the plain estimate is pulled towards it, the gated one hardly.
        let (gx, gy) = junction(c, d1, d2, Some(9.0));
        let plain = refine_corner(&gx, &gy, start, half).expect("rim, plain");
        let gated = refine_corner_on_lines(&gx, &gy, start, half, [d1, d2]).expect("rim, gated");
        println!("rim: plain error {:.3} px, gated {:.3} px", (plain - c).length(), (gated - c).length());
        // What is left (0.15 px) comes from line 2 ending at the rim on one side only.
        assert!((plain - c).length() > 1.0, "plain {plain} vs {c}");
        assert!((gated - c).length() < 0.2, "gated {gated} vs {c}");
        assert!((gated - c).length() < 0.1 * (plain - c).length());
        // Degenerate directions are refused.
        assert!(refine_corner_on_lines(&gx, &gy, start, half, [d1, DVec2::ZERO]).is_none());
    }
}
