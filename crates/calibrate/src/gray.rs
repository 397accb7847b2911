//! Grey-level image helpers used by the detector: conversion to `f32`, separable Gaussian
//! blur, central-difference gradients and bilinear sampling.

use inlay_core::Image;

/// A single-channel `f32` image, values nominally in [0, 1].
pub type Gray = Image<f32>;

/// Converts an 8-bit grey image to `f32` in [0, 1].
pub fn to_f32(img: &Image<u8>) -> Gray {
    img.map(|&v| v as f32 / 255.0)
}

/// Gaussian kernel of standard deviation `sigma`, truncated at 3σ, normalised to sum 1.
fn gaussian_kernel(sigma: f32) -> Vec<f32> {
    let radius = (3.0 * sigma).ceil().max(1.0) as i32;
    let mut k: Vec<f32> =
        (-radius..=radius).map(|i| (-(i * i) as f32 / (2.0 * sigma * sigma)).exp()).collect();
    let sum: f32 = k.iter().sum();
    k.iter_mut().for_each(|v| *v /= sum);
    k
}

/// Separable Gaussian blur with clamped (replicated) borders. `sigma <= 0` returns a copy.
pub fn gaussian_blur(img: &Gray, sigma: f32) -> Gray {
    if sigma <= 0.0 || img.is_empty() {
        return img.clone();
    }
    let k = gaussian_kernel(sigma);
    let r = (k.len() / 2) as isize;
    let (w, h) = (img.width, img.height);
    let mut tmp = vec![0.0f32; w * h];
    for y in 0..h {
        let row = &img.data[y * w..(y + 1) * w];
        let out = &mut tmp[y * w..(y + 1) * w];
        let ru = r as usize;
        for (x, o) in out.iter_mut().enumerate() {
            if x >= ru && x + ru < w {
                // Interior: no clamping.
                let src = &row[x - ru..=x + ru];
                *o = src.iter().zip(&k).map(|(a, b)| a * b).sum();
            } else {
                let mut s = 0.0;
                for (i, &kv) in k.iter().enumerate() {
                    let xx = (x as isize + i as isize - r).clamp(0, w as isize - 1) as usize;
                    s += kv * row[xx];
                }
                *o = s;
            }
        }
    }
    let mut out = vec![0.0f32; w * h];
    for y in 0..h {
        let o = &mut out[y * w..(y + 1) * w];
        for (i, &kv) in k.iter().enumerate() {
            let yy = (y as isize + i as isize - r).clamp(0, h as isize - 1) as usize;
            let src = &tmp[yy * w..(yy + 1) * w];
            for (ov, &sv) in o.iter_mut().zip(src) {
                *ov += kv * sv;
            }
        }
    }
    Image { width: w, height: h, data: out }
}

/// Halves the resolution by averaging 2×2 blocks (an odd last row or column is dropped).
/// Pixel (x, y) of the result is centred on (2x + ½, 2y + ½) of the input.
pub fn downsample2(img: &Gray) -> Gray {
    let (w, h) = (img.width / 2, img.height / 2);
    let mut data = Vec::with_capacity(w * h);
    let sw = img.width;
    for y in 0..h {
        let r0 = &img.data[2 * y * sw..];
        let r1 = &img.data[(2 * y + 1) * sw..];
        for x in 0..w {
            data.push(0.25 * (r0[2 * x] + r0[2 * x + 1] + r1[2 * x] + r1[2 * x + 1]));
        }
    }
    Image { width: w, height: h, data }
}

/// Central-difference gradients `(∂I/∂x, ∂I/∂y)`; one-sided at the borders.
pub fn gradients(img: &Gray) -> (Gray, Gray) {
    let (w, h) = (img.width, img.height);
    let mut gx = vec![0.0f32; w * h];
    let mut gy = vec![0.0f32; w * h];
    if w < 2 || h < 2 {
        return (Image { width: w, height: h, data: gx }, Image { width: w, height: h, data: gy });
    }
    for y in 0..h {
        let ym = y.saturating_sub(1);
        let yp = (y + 1).min(h - 1);
        for x in 0..w {
            let xm = x.saturating_sub(1);
            let xp = (x + 1).min(w - 1);
            let d = &img.data;
            gx[y * w + x] = (d[y * w + xp] - d[y * w + xm]) / (xp - xm) as f32;
            gy[y * w + x] = (d[yp * w + x] - d[ym * w + x]) / (yp - ym) as f32;
        }
    }
    (Image { width: w, height: h, data: gx }, Image { width: w, height: h, data: gy })
}

/// Bilinear sample at continuous coordinates (pixel centres at integers), borders clamped.
#[inline]
pub fn sample(img: &Gray, x: f32, y: f32) -> f32 {
    let xf = x.clamp(0.0, (img.width - 1) as f32);
    let yf = y.clamp(0.0, (img.height - 1) as f32);
    let x0 = xf.floor() as usize;
    let y0 = yf.floor() as usize;
    let x1 = (x0 + 1).min(img.width - 1);
    let y1 = (y0 + 1).min(img.height - 1);
    let fx = xf - x0 as f32;
    let fy = yf - y0 as f32;
    let w = img.width;
    let d = &img.data;
    let a = d[y0 * w + x0] * (1.0 - fx) + d[y0 * w + x1] * fx;
    let b = d[y1 * w + x0] * (1.0 - fx) + d[y1 * w + x1] * fx;
    a * (1.0 - fy) + b * fy
}

/// [`sample`] with a fast path for points strictly inside the image.
#[inline]
pub fn sample_fast(img: &Gray, x: f32, y: f32) -> f32 {
    if x >= 0.0 && y >= 0.0 && x < (img.width - 1) as f32 && y < (img.height - 1) as f32 {
        let (x0, y0) = (x as usize, y as usize);
        let (fx, fy) = (x - x0 as f32, y - y0 as f32);
        let w = img.width;
        let i = y0 * w + x0;
        let d = &img.data;
        let a = d[i] + (d[i + 1] - d[i]) * fx;
        let b = d[i + w] + (d[i + w + 1] - d[i + w]) * fx;
        a + (b - a) * fy
    } else {
        sample(img, x, y)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn blur_preserves_constant_and_mass() {
        let img = Image::new(17, 9, 0.5f32);
        let b = gaussian_blur(&img, 2.0);
        assert!(b.data.iter().all(|v| (v - 0.5).abs() < 1e-6));
        let mut d = Image::new(31, 31, 0.0f32);
        *d.get_mut(15, 15) = 1.0;
        let b = gaussian_blur(&d, 1.5);
        let s: f32 = b.data.iter().sum();
        assert!((s - 1.0).abs() < 1e-5);
    }

    #[test]
    fn gradient_of_ramp_is_constant() {
        let img = Image::from_vec(8, 5, (0..40).map(|i| (i % 8) as f32 * 0.25).collect()).unwrap();
        let (gx, gy) = gradients(&img);
        assert!(gx.data.iter().all(|v| (v - 0.25).abs() < 1e-6));
        assert!(gy.data.iter().all(|v| v.abs() < 1e-6));
        assert!((sample(&img, 2.5, 1.0) - 0.625).abs() < 1e-6);
        assert!((sample_fast(&img, 2.5, 1.5) - 0.625).abs() < 1e-6);
        // Block average: pixel (1, 0) of the half image is centred on (2.5, 0.5).
        let half = downsample2(&img);
        assert_eq!((half.width, half.height), (4, 2));
        assert!((half.get(1, 0) - 0.625).abs() < 1e-6);
        assert!((sample_fast(&img, 7.5, 4.0) - sample(&img, 7.5, 4.0)).abs() < 1e-6);
    }
}
