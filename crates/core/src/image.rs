//! A dense, row-major image of any pixel type.

use crate::color::Rgb;

/// A row-major image: pixel (x, y) is `data[y * width + x]`, row 0 at the top.
#[derive(Clone, Debug, PartialEq)]
pub struct Image<T> {
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// Pixels, row by row from the top.
    pub data: Vec<T>,
}

impl<T: Clone> Image<T> {
    /// An image filled with `value`.
    pub fn new(width: usize, height: usize, value: T) -> Self {
        Self { width, height, data: vec![value; width * height] }
    }

    /// Wraps a pixel vector; `None` when its length is not `width * height`.
    pub fn from_vec(width: usize, height: usize, data: Vec<T>) -> Option<Self> {
        (data.len() == width * height).then_some(Self { width, height, data })
    }

    /// The pixel at column `x`, row `y`.
    #[inline]
    pub fn get(&self, x: usize, y: usize) -> &T {
        &self.data[y * self.width + x]
    }

    /// Mutable access to the pixel at column `x`, row `y`.
    #[inline]
    pub fn get_mut(&mut self, x: usize, y: usize) -> &mut T {
        &mut self.data[y * self.width + x]
    }

    /// Applies `f` to every pixel.
    pub fn map<U, F: Fn(&T) -> U>(&self, f: F) -> Image<U> {
        Image { width: self.width, height: self.height, data: self.data.iter().map(f).collect() }
    }

    /// Number of pixels.
    pub fn len(&self) -> usize {
        self.data.len()
    }

    /// True when the image has no pixels.
    pub fn is_empty(&self) -> bool {
        self.data.is_empty()
    }
}

/// The weights of a box (area) resampling of `n` samples to `m`: output sample `i` covers the
/// source interval `[i·n/m, (i+1)·n/m)`, and each source sample it overlaps weighs by the
/// overlap's length over the interval's (the weights of a row sum to 1).
fn area_weights(n: usize, m: usize) -> Vec<Vec<(usize, f64)>> {
    let step = n as f64 / m as f64;
    (0..m)
        .map(|i| {
            let (a, b) = (i as f64 * step, (i + 1) as f64 * step);
            let first = a.floor() as usize;
            let last = (b.ceil() as usize).min(n);
            (first..last)
                .filter_map(|j| {
                    let w = (b.min(j as f64 + 1.0) - a.max(j as f64)) / step;
                    (w > 0.0).then_some((j, w))
                })
                .collect()
        })
        .collect()
}

impl<T> Image<T>
where
    T: Copy + Default + std::ops::Add<Output = T> + std::ops::Mul<f32, Output = T>,
{
    /// Box (area-averaging) resampling to `width × height`, separable: each output pixel is the
    /// mean of the source area it covers, so a downscaled image keeps the mean radiance of every
    /// region. Pixel `(x', y')` covers source `[x'·w/width, (x'+1)·w/width)` (and likewise in
    /// y): the pixel-centre mapping `u' = (u + 0.5)·width/w − 0.5` of a rescaled camera.
    pub fn resample_area(&self, width: usize, height: usize) -> Image<T> {
        let (wx, wy) = (area_weights(self.width, width), area_weights(self.height, height));
        // Rows first: width' × h, then columns.
        let mut rows = vec![T::default(); width * self.height];
        for y in 0..self.height {
            let src = &self.data[y * self.width..(y + 1) * self.width];
            for (x, ws) in wx.iter().enumerate() {
                rows[y * width + x] = ws.iter().fold(T::default(), |acc, &(j, w)| acc + src[j] * w as f32);
            }
        }
        let mut data = vec![T::default(); width * height];
        for (y, ws) in wy.iter().enumerate() {
            for x in 0..width {
                data[y * width + x] =
                    ws.iter().fold(T::default(), |acc, &(j, w)| acc + rows[j * width + x] * w as f32);
            }
        }
        Image { width, height, data }
    }
}

impl Image<Rgb> {
    /// Mean colour over all pixels.
    pub fn mean(&self) -> Rgb {
        let mut s = glam::DVec3::ZERO;
        for p in &self.data {
            s += p.as_dvec3();
        }
        (s / self.data.len().max(1) as f64).as_vec3()
    }

    /// Bilinear sample at continuous pixel coordinates (pixel centres at integers), edges clamped.
    pub fn sample_bilinear(&self, x: f32, y: f32) -> Rgb {
        let xf = x.clamp(0.0, (self.width - 1) as f32);
        let yf = y.clamp(0.0, (self.height - 1) as f32);
        let x0 = xf.floor() as usize;
        let y0 = yf.floor() as usize;
        let x1 = (x0 + 1).min(self.width - 1);
        let y1 = (y0 + 1).min(self.height - 1);
        let fx = xf - x0 as f32;
        let fy = yf - y0 as f32;
        let a = *self.get(x0, y0) * (1.0 - fx) + *self.get(x1, y0) * fx;
        let b = *self.get(x0, y1) * (1.0 - fx) + *self.get(x1, y1) * fx;
        a * (1.0 - fy) + b * fy
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn area_resampling_keeps_region_means() {
        // 6×4 → 3×2 is a 2×2 box average; 5 → 2 splits the middle pixel between the two.
        let img = Image::from_vec(6, 4, (0..24).map(|i| Rgb::splat(i as f32)).collect()).unwrap();
        let half = img.resample_area(3, 2);
        assert_eq!(*half.get(0, 0), Rgb::splat((0.0 + 1.0 + 6.0 + 7.0) / 4.0));
        assert_eq!(*half.get(2, 1), Rgb::splat((16.0 + 17.0 + 22.0 + 23.0) / 4.0));
        let row = Image::from_vec(5, 1, vec![1.0f32, 2.0, 3.0, 4.0, 5.0]).unwrap();
        let two = row.resample_area(2, 1);
        assert!((two.data[0] - (1.0 + 2.0 + 0.5 * 3.0) / 2.5).abs() < 1e-6, "{:?}", two.data);
        assert!((two.data[1] - (0.5 * 3.0 + 4.0 + 5.0) / 2.5).abs() < 1e-6);
        // The mean is kept for any factor.
        let big = Image::from_vec(37, 23, (0..37 * 23).map(|i| ((i * 7919) % 101) as f32).collect()).unwrap();
        let small = big.resample_area(11, 7);
        let mean = |v: &[f32]| v.iter().map(|&x| x as f64).sum::<f64>() / v.len() as f64;
        assert!((mean(&big.data) - mean(&small.data)).abs() < 1e-3);
    }
}
