//! The environment light: a lat-long radiance map (CONVENTIONS.md) looked up bilinearly, turned
//! about +Z and scaled, importance-sampled by a piecewise-constant 2-D distribution over its
//! texels that includes the sin θ of the mapping (Pharr, Jakob, Humphreys, PBR §12.5); or a
//! constant radiance sampled uniformly over the sphere.

use std::f32::consts::PI;
use std::sync::Arc;

use glam::{Vec2, Vec3};
use inlay_core::color::luminance;
use inlay_core::latlong::{direction_from_st, map_from_world, st_from_direction, world_from_map};
use inlay_core::{Image, Rgb};

use crate::sampling::{uniform_sphere, Distribution2D, UNIFORM_SPHERE_PDF};

/// A sampled direction towards the environment.
#[derive(Clone, Copy, Debug)]
pub struct EnvSample {
    /// World direction (unit).
    pub dir: Vec3,
    /// Radiance arriving from it.
    pub radiance: Vec3,
    /// Density in solid angle.
    pub pdf: f32,
}

/// The distant light at infinity.
#[derive(Clone, Debug)]
pub enum EnvLight {
    /// A lat-long map.
    Map(MapLight),
    /// Constant radiance.
    Constant(Vec3),
}

/// A lat-long map with its sampling distribution.
#[derive(Clone, Debug)]
pub struct MapLight {
    image: Arc<Image<Rgb>>,
    scale: f32,
    cos_rot: f32,
    sin_rot: f32,
    dist: Distribution2D,
}

impl MapLight {
    /// Prepares a map turned by `rotation_deg` about +Z and scaled by `intensity`.
    pub fn new(image: Arc<Image<Rgb>>, rotation_deg: f64, intensity: f64) -> Self {
        let (w, h) = (image.width, image.height);
        // Weight of a texel's cell: the mean of the bilinear interpolant over the cell (the
        // separable (1, 6, 1)/8 filter of the texel and its neighbours), times sin θ at the
        // cell centre. The interpolant is non-zero only where some weight is, so light
        // sampling covers every direction the map can return radiance from.
        let lum: Vec<f32> = image.data.iter().map(|c| luminance(*c).max(0.0)).collect();
        let at = |x: isize, y: isize| -> f32 {
            let xx = x.rem_euclid(w as isize) as usize;
            let yy = y.clamp(0, h as isize - 1) as usize;
            lum[yy * w + xx]
        };
        let mut weights = vec![0.0f32; w * h];
        for y in 0..h {
            let sin_theta = (PI * (y as f32 + 0.5) / h as f32).sin();
            for x in 0..w {
                let (xi, yi) = (x as isize, y as isize);
                let mut acc = 0.0;
                for (dy, wy) in [(-1isize, 1.0f32), (0, 6.0), (1, 1.0)] {
                    for (dx, wx) in [(-1isize, 1.0f32), (0, 6.0), (1, 1.0)] {
                        acc += wx * wy * at(xi + dx, yi + dy);
                    }
                }
                weights[y * w + x] = acc / 64.0 * sin_theta;
            }
        }
        let (s, c) = (rotation_deg.to_radians() as f32).sin_cos();
        Self { dist: Distribution2D::new(&weights, w, h), image, scale: intensity as f32, cos_rot: c, sin_rot: s }
    }

    /// Bilinear lookup at lat-long coordinates (texel centres at (i + 0.5)/W, wrapping in s,
    /// clamped in q).
    #[inline]
    fn lookup(&self, st: Vec2) -> Vec3 {
        let (w, h) = (self.image.width, self.image.height);
        let x = st.x * w as f32 - 0.5;
        let y = (st.y * h as f32 - 0.5).clamp(0.0, (h - 1) as f32);
        let x0f = x.floor();
        let fx = x - x0f;
        let x0 = (x0f as isize).rem_euclid(w as isize) as usize;
        let x1 = (x0 + 1) % w;
        let y0 = y.floor() as usize;
        let y1 = (y0 + 1).min(h - 1);
        let fy = y - y0 as f32;
        let d = &self.image.data;
        let a = d[y0 * w + x0] * (1.0 - fx) + d[y0 * w + x1] * fx;
        let b = d[y1 * w + x0] * (1.0 - fx) + d[y1 * w + x1] * fx;
        (a * (1.0 - fy) + b * fy) * self.scale
    }

    /// Radiance arriving along world direction `-dir` from direction `dir`.
    #[inline]
    pub fn eval(&self, dir: Vec3) -> Vec3 {
        self.lookup(st_from_direction(map_from_world(dir, self.cos_rot, self.sin_rot)))
    }

    /// Density of [`MapLight::sample`] in solid angle.
    #[inline]
    pub fn pdf(&self, dir: Vec3) -> f32 {
        let d = map_from_world(dir, self.cos_rot, self.sin_rot);
        let st = st_from_direction(d);
        let sin_theta = (1.0 - (d.z / d.length()).powi(2)).max(0.0).sqrt();
        if sin_theta <= 0.0 {
            return 0.0;
        }
        self.dist.pdf(st) / (2.0 * PI * PI * sin_theta)
    }

    /// Samples a direction with density ∝ the map's luminance.
    #[inline]
    pub fn sample(&self, u: Vec2) -> Option<EnvSample> {
        let (st, pdf_st) = self.dist.sample(u);
        let d = direction_from_st(st.x, st.y);
        let sin_theta = (PI * st.y).sin();
        if pdf_st <= 0.0 || sin_theta <= 0.0 {
            return None;
        }
        let dir = world_from_map(d, self.cos_rot, self.sin_rot);
        Some(EnvSample { dir, radiance: self.lookup(st), pdf: pdf_st / (2.0 * PI * PI * sin_theta) })
    }

    /// Mean radiance over the sphere (for light selection).
    pub fn mean_radiance(&self) -> f32 {
        self.dist.integral() * PI / 2.0 * self.scale
    }
}

impl EnvLight {
    /// Radiance from direction `dir`.
    #[inline]
    pub fn eval(&self, dir: Vec3) -> Vec3 {
        match self {
            EnvLight::Map(m) => m.eval(dir),
            EnvLight::Constant(c) => *c,
        }
    }

    /// Density of [`EnvLight::sample`].
    #[inline]
    pub fn pdf(&self, dir: Vec3) -> f32 {
        match self {
            EnvLight::Map(m) => m.pdf(dir),
            EnvLight::Constant(_) => UNIFORM_SPHERE_PDF,
        }
    }

    /// Samples a direction.
    #[inline]
    pub fn sample(&self, u: Vec2) -> Option<EnvSample> {
        match self {
            EnvLight::Map(m) => m.sample(u),
            EnvLight::Constant(c) => Some(EnvSample { dir: uniform_sphere(u), radiance: *c, pdf: UNIFORM_SPHERE_PDF }),
        }
    }
}
