//! Euclidean distance transforms (Felzenszwalb & Huttenlocher 2012, "Distance transforms of
//! sampled functions": the lower envelope of parabolas, exact, linear time per row and column)
//! and a silhouette's signed distance, sampled bilinearly at sub-pixel positions.

use inlay_core::glam::DVec2;
use rayon::prelude::*;

/// "Far" for the squared distance (any real distance in an image is far below).
const FAR: f64 = 1e12;

/// One-dimensional squared distance transform of `f` in place (`f[i]` = 0 at a feature, FAR
/// elsewhere); `v`, `z`, `out` are scratch.
fn edt_1d(f: &mut [f64], v: &mut Vec<usize>, z: &mut Vec<f64>, out: &mut Vec<f64>) {
    let n = f.len();
    if n == 0 {
        return;
    }
    v.clear();
    v.resize(n, 0);
    z.clear();
    z.resize(n + 1, 0.0);
    out.clear();
    let mut k = 0usize;
    z[0] = f64::NEG_INFINITY;
    z[1] = f64::INFINITY;
    for q in 1..n {
        // Pop the parabolas that q's lies below from where they start.
        let s = loop {
            let p = v[k];
            let s = ((f[q] + (q * q) as f64) - (f[p] + (p * p) as f64)) / (2.0 * (q - p) as f64);
            if s <= z[k] && k > 0 {
                k -= 1;
            } else {
                break s;
            }
        };
        if s <= z[k] {
            // k = 0 and q's parabola is lowest everywhere.
            v[0] = q;
            z[1] = f64::INFINITY;
            continue;
        }
        k += 1;
        v[k] = q;
        z[k] = s;
        z[k + 1] = f64::INFINITY;
    }
    let mut k = 0;
    for q in 0..n {
        while z[k + 1] < q as f64 {
            k += 1;
        }
        let d = q as f64 - v[k] as f64;
        out.push(d * d + f[v[k]]);
    }
    f.copy_from_slice(out);
}

/// Squared Euclidean distance (px²) from every pixel centre to the nearest pixel where
/// `feature` is true (above 1e11 where there is none).
pub fn squared_distance(width: usize, height: usize, feature: &[bool]) -> Vec<f64> {
    let mut d: Vec<f64> = feature.iter().map(|&b| if b { 0.0 } else { FAR }).collect();
    if width == 0 || height == 0 {
        return d;
    }
    // Rows, then columns (the transform separates).
    d.par_chunks_mut(width)
        .for_each_init(|| (Vec::new(), Vec::new(), Vec::new()), |(v, z, o), row| edt_1d(row, v, z, o));
    let mut cols: Vec<f64> = vec![0.0; width * height];
    for y in 0..height {
        for x in 0..width {
            cols[x * height + y] = d[y * width + x];
        }
    }
    cols.par_chunks_mut(height)
        .for_each_init(|| (Vec::new(), Vec::new(), Vec::new()), |(v, z, o), col| edt_1d(col, v, z, o));
    for y in 0..height {
        for x in 0..width {
            d[y * width + x] = cols[x * height + y];
        }
    }
    d
}

/// A silhouette's signed distance in pixels: positive inside, negative outside, zero on the
/// silhouette's outline (the boundary between inside and outside pixels). Outside the image is
/// outside the silhouette.
#[derive(Clone, Debug)]
pub struct SignedDistance {
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// Row-major values at pixel centres (px).
    pub values: Vec<f32>,
}

impl SignedDistance {
    /// The signed distance of a mask (`inside[y·w + x]`): at an inside pixel, the distance to
    /// the nearest outside pixel (the image's surround counts as outside) less half a pixel; at
    /// an outside pixel, minus the distance to the nearest inside pixel less half a pixel.
    pub fn of_mask(width: usize, height: usize, inside: &[bool]) -> Self {
        // Pad by one outside pixel so that the image border bounds the inside distance.
        let (pw, ph) = (width + 2, height + 2);
        let mut pad_in = vec![false; pw * ph];
        for y in 0..height {
            pad_in[(y + 1) * pw + 1..(y + 1) * pw + 1 + width]
                .copy_from_slice(&inside[y * width..(y + 1) * width]);
        }
        let pad_out: Vec<bool> = pad_in.iter().map(|&b| !b).collect();
        let to_in = squared_distance(pw, ph, &pad_in);
        let to_out = squared_distance(pw, ph, &pad_out);
        let mut values = vec![0f32; width * height];
        for y in 0..height {
            for x in 0..width {
                let i = (y + 1) * pw + x + 1;
                values[y * width + x] = if pad_in[i] {
                    (to_out[i].sqrt() - 0.5) as f32
                } else if to_in[i] > 1e11 {
                    -((width + height) as f32)
                } else {
                    -((to_in[i].sqrt() - 0.5) as f32)
                };
            }
        }
        Self { width, height, values }
    }

    /// The value at continuous pixel coordinates (bilinear between pixel centres); beyond the
    /// image, the border's value less the distance to it (so the value stays 1-Lipschitz-like).
    pub fn sample(&self, p: DVec2) -> f64 {
        let (w, h) = (self.width as f64, self.height as f64);
        if !(p.x.is_finite() && p.y.is_finite()) {
            return -(w + h);
        }
        let cx = p.x.clamp(0.0, w - 1.0);
        let cy = p.y.clamp(0.0, h - 1.0);
        let beyond = ((p.x - cx).powi(2) + (p.y - cy).powi(2)).sqrt();
        let x0 = (cx.floor() as usize).min(self.width.saturating_sub(2));
        let y0 = (cy.floor() as usize).min(self.height.saturating_sub(2));
        let x1 = (x0 + 1).min(self.width - 1);
        let y1 = (y0 + 1).min(self.height - 1);
        let (fx, fy) = (cx - x0 as f64, cy - y0 as f64);
        let v = |x: usize, y: usize| self.values[y * self.width + x] as f64;
        let top = v(x0, y0) * (1.0 - fx) + v(x1, y0) * fx;
        let bottom = v(x0, y1) * (1.0 - fx) + v(x1, y1) * fx;
        top * (1.0 - fy) + bottom * fy - beyond
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn distances_match_brute_force() {
        let (w, h) = (23, 17);
        let feature: Vec<bool> = (0..w * h).map(|i| (i * 7919 + 13) % 37 == 0).collect();
        let d = squared_distance(w, h, &feature);
        for y in 0..h {
            for x in 0..w {
                let mut best = f64::INFINITY;
                for (j, &f) in feature.iter().enumerate() {
                    if f {
                        let (fx, fy) = ((j % w) as f64, (j / w) as f64);
                        best = best.min((fx - x as f64).powi(2) + (fy - y as f64).powi(2));
                    }
                }
                assert_eq!(d[y * w + x], best, "({x},{y})");
            }
        }
    }

    #[test]
    fn a_disc_has_its_radius_as_signed_distance() {
        let (w, h, r) = (64, 48, 12.0);
        let c = DVec2::new(30.0, 22.0);
        let inside: Vec<bool> =
            (0..w * h).map(|i| DVec2::new((i % w) as f64, (i / w) as f64).distance(c) <= r).collect();
        let s = SignedDistance::of_mask(w, h, &inside);
        assert!((s.sample(c) - r).abs() < 0.8, "{}", s.sample(c));
        assert!((s.sample(c + DVec2::new(r + 10.0, 0.0)) + 10.0).abs() < 0.8);
        assert!(s.sample(DVec2::new(-20.0, 5.0)) < -20.0);
    }
}
