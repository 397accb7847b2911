//! Lens distortion of CG layers to the plate (CONVENTIONS.md: renders are ideal pinholes,
//! distortion is applied at compositing).
//!
//! For each plate pixel `u_d` (a pixel of the real, distorted lens):
//! 1. normalised distorted coordinates `n_d = K⁻¹ u_d`;
//! 2. undistort, `n = D⁻¹(n_d)` (Newton on OpenCV's Brown–Conrady model, `Distortion::undistort`);
//! 3. the ideal pinhole pixel `u = K n`, where the CG layers are sampled bilinearly.
//!
//! This is the inverse map, so every plate pixel gets exactly one value and nothing has holes.

use std::ops::{Add, Mul, Sub};

use inlay_core::glam::DVec2;
use inlay_core::{Image, PinholeCamera, Rgb};

use crate::error::CompositeError;

/// How far (pixels) outside the outermost pixel centres a sample may land and still be read
/// from the edge pixels: half a pixel, the edge of the pixel's footprint.
const EDGE_MARGIN_PX: f64 = 0.5;

/// A precomputed resampling map from a pinhole render to a distorted plate of the same size.
#[derive(Clone, Debug)]
pub struct DistortionWarp {
    width: usize,
    height: usize,
    /// Per plate pixel, the render pixel to sample (continuous coordinates), or `None` when the
    /// ray falls outside the render or the undistortion does not converge. Empty = identity.
    map: Vec<Option<[f32; 2]>>,
    outside: usize,
}

impl DistortionWarp {
    /// The map for `camera` (its `K`, `dist`, `width`, `height`): renders made with the ideal
    /// pinhole `K` become images as the real lens saw them.
    pub fn new(camera: &PinholeCamera) -> Result<Self, CompositeError> {
        let (width, height) = (camera.width as usize, camera.height as usize);
        if width == 0 || height == 0 {
            return Err(CompositeError::Empty { what: "camera image" });
        }
        if camera.dist.is_zero() {
            return Ok(Self { width, height, map: Vec::new(), outside: 0 });
        }
        let (wmax, hmax) = (width as f64 - 1.0 + EDGE_MARGIN_PX, height as f64 - 1.0 + EDGE_MARGIN_PX);
        let mut outside = 0;
        let mut map = Vec::with_capacity(width * height);
        for y in 0..height {
            for x in 0..width {
                // Steps 1–3 of the module docs.
                let n_d = camera.normalized_from_pixel(DVec2::new(x as f64, y as f64));
                let u = camera.dist.undistort(n_d).map(|n| camera.pixel_from_normalized(n));
                let inside = u.filter(|u| {
                    u.x >= -EDGE_MARGIN_PX && u.y >= -EDGE_MARGIN_PX && u.x <= wmax && u.y <= hmax
                });
                if inside.is_none() {
                    outside += 1;
                }
                map.push(inside.map(|u| [u.x as f32, u.y as f32]));
            }
        }
        Ok(Self { width, height, map, outside })
    }

    /// True when the lens has no distortion (warping returns its input).
    pub fn is_identity(&self) -> bool {
        self.map.is_empty()
    }

    /// Plate pixels whose ray leaves the rendered frame (they get the fill value).
    pub fn outside_pixels(&self) -> usize {
        self.outside
    }

    /// Warps a colour layer; `fill` where the render has no data.
    pub fn warp_rgb(&self, layer: &Image<Rgb>, fill: Rgb) -> Result<Image<Rgb>, CompositeError> {
        self.warp(layer, fill)
    }

    /// Warps a scalar layer (a mask); `fill` where the render has no data.
    pub fn warp_scalar(&self, layer: &Image<f32>, fill: f32) -> Result<Image<f32>, CompositeError> {
        self.warp(layer, fill)
    }

    fn warp<T>(&self, layer: &Image<T>, fill: T) -> Result<Image<T>, CompositeError>
    where
        T: Copy + Add<Output = T> + Sub<Output = T> + Mul<f32, Output = T>,
    {
        if (layer.width, layer.height) != (self.width, self.height) {
            return Err(CompositeError::SizeMismatch {
                what: "CG layer",
                reference: "camera",
                found_w: layer.width,
                found_h: layer.height,
                expected_w: self.width,
                expected_h: self.height,
            });
        }
        if self.is_identity() {
            return Ok(layer.clone());
        }
        let data = self.map.iter().map(|m| m.map_or(fill, |[x, y]| bilinear(layer, x, y))).collect();
        Ok(Image { width: self.width, height: self.height, data })
    }
}

/// Bilinear interpolation at continuous pixel coordinates (centres at integers), edges clamped.
/// Written as `a + (b − a)·t` so that equal neighbours give their value exactly (an unchanged
/// neighbourhood of the change layer stays exactly "no change").
fn bilinear<T>(img: &Image<T>, x: f32, y: f32) -> T
where
    T: Copy + Add<Output = T> + Sub<Output = T> + Mul<f32, Output = T>,
{
    let xf = x.clamp(0.0, (img.width - 1) as f32);
    let yf = y.clamp(0.0, (img.height - 1) as f32);
    let (x0, y0) = (xf.floor() as usize, yf.floor() as usize);
    let (x1, y1) = ((x0 + 1).min(img.width - 1), (y0 + 1).min(img.height - 1));
    let (tx, ty) = (xf - x0 as f32, yf - y0 as f32);
    let lerp = |a: T, b: T, t: f32| a + (b - a) * t;
    let top = lerp(*img.get(x0, y0), *img.get(x1, y0), tx);
    let bottom = lerp(*img.get(x0, y1), *img.get(x1, y1), tx);
    lerp(top, bottom, ty)
}

#[cfg(test)]
mod tests {
    use super::*;
    use inlay_core::glam::DVec3;
    use inlay_core::Distortion;

    fn camera(dist: [f64; 5]) -> PinholeCamera {
        let mut c = PinholeCamera::look_at(80, 60, 70.0, DVec3::new(0.0, -3.0, 1.0), DVec3::ZERO, DVec3::Z);
        c.dist = Distortion(dist);
        c
    }

    #[test]
    fn zero_distortion_is_identity() {
        let w = DistortionWarp::new(&camera([0.0; 5])).unwrap();
        assert!(w.is_identity());
        let img = Image { width: 80, height: 60, data: (0..4800).map(|i| i as f32).collect() };
        assert_eq!(w.warp_scalar(&img, -1.0).unwrap(), img);
    }

    #[test]
    fn a_lit_pixel_lands_where_the_lens_projects_it() {
        // One bright pixel of the ideal pinhole render (near a corner, where the lens bends
        // most); after warping it must sit where OpenCV's distortion puts that pixel's ray.
        let cam = camera([-0.4, 0.06, 0.001, -0.0005, 0.0]);
        let (ix, iy) = (66usize, 48usize);
        let mut layer = Image::new(80, 60, 0.0f32);
        *layer.get_mut(ix, iy) = 1.0;
        let warp = DistortionWarp::new(&cam).unwrap();
        let out = warp.warp_scalar(&layer, 0.0).unwrap();
        // Weighted centroid of the warped spot, compared with the distorted projection of the
        // pixel centre that was lit.
        let lit = cam.dist.distort(cam.normalized_from_pixel(DVec2::new(ix as f64, iy as f64)));
        let expect = cam.pixel_from_normalized(lit);
        let (mut sx, mut sy, mut s) = (0.0, 0.0, 0.0);
        for y in 0..60 {
            for x in 0..80 {
                let v = *out.get(x, y) as f64;
                sx += v * x as f64;
                sy += v * y as f64;
                s += v;
            }
        }
        assert!(s > 0.0);
        assert!(
            (expect - DVec2::new(ix as f64, iy as f64)).length() > 2.0,
            "the test needs visible distortion"
        );
        let c = DVec2::new(sx / s, sy / s);
        assert!((c - expect).length() < 0.35, "centroid {c} vs {expect}");
    }

    #[test]
    fn uniform_layer_stays_exact_and_barrel_corners_fall_outside() {
        let cam = camera([-0.3, 0.0, 0.0, 0.0, 0.0]);
        let warp = DistortionWarp::new(&cam).unwrap();
        let ones = Image::new(80, 60, Rgb::splat(1.0));
        let out = warp.warp_rgb(&ones, Rgb::splat(1.0)).unwrap();
        assert!(out.data.iter().all(|c| *c == Rgb::splat(1.0)));
        // Pincushion (k1 > 0): distorted corners are further out, so their undistorted rays are
        // inside; barrel (k1 < 0) pulls the image in: plate corners see beyond the render.
        assert!(warp.outside_pixels() > 0);
        let pin = DistortionWarp::new(&camera([0.3, 0.0, 0.0, 0.0, 0.0])).unwrap();
        assert_eq!(pin.outside_pixels(), 0);
        let e = warp.warp_rgb(&Image::new(8, 8, Rgb::ZERO), Rgb::ZERO).unwrap_err();
        assert!(e.to_string().contains("8x8"));
    }
}
