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
