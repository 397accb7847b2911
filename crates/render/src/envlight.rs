//! The environment light: a lat-long radiance map (CONVENTIONS.md) looked up bilinearly, turned
//! about +Z and scaled, importance-sampled by a piecewise-constant 2-D distribution over its
//! bilinear patches that includes the sin θ of the mapping; or a constant radiance sampled
//! uniformly over the sphere.

use std::f32::consts::PI;
use std::sync::Arc;

use glam::{Vec2, Vec3};
use inlay_core::color::luminance;
use inlay_core::latlong::{direction_from_st, map_from_world, st_from_direction, world_from_map};
use inlay_core::{Image, Rgb};

use crate::sampling::{uniform_sphere, Distribution1D, UNIFORM_SPHERE_PDF};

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
///
/// The map is sampled in proportion to its bilinear interpolant (as Mitsuba's `envmap`
/// does), so that radiance / density is nearly constant even across a sun a few texels wide:
/// a patch between four texel centres is chosen with probability ∝ its mean luminance × its
/// (s, q) area × sin θ at its centre, then a point inside it from the bilinear density
/// (marginal in q, conditional in s, each linear; PBR 4th ed. §A.5.3).
#[derive(Clone, Debug)]
pub struct MapLight {
    image: Arc<Image<Rgb>>,
    lum: Vec<f32>,
    scale: f32,
    cos_rot: f32,
    sin_rot: f32,
    /// Patch rows: H + 1 (half-height rows at the poles).
    rows: Vec<Distribution1D>,
    marginal: Distribution1D,
    total: f64,
}

/// Samples x in [0, 1) with density ∝ lerp(x, a, b).
#[inline]
fn sample_linear(u: f32, a: f32, b: f32) -> f32 {
    if u == 0.0 && a == 0.0 {
        return 0.0;
    }
    let x = u * (a + b) / (a + (a * a * (1.0 - u) + b * b * u).sqrt());
    x.min(crate::ONE_MINUS_EPSILON)
}

impl MapLight {
    /// Prepares a map turned by `rotation_deg` about +Z and scaled by `intensity`.
    pub fn new(image: Arc<Image<Rgb>>, rotation_deg: f64, intensity: f64) -> Self {
        let (w, h) = (image.width, image.height);
        let lum: Vec<f32> = image.data.iter().map(|c| luminance(*c).max(0.0)).collect();
        let mut rows = Vec::with_capacity(h + 1);
        let mut row_weights = Vec::with_capacity(h + 1);
        let mut total = 0.0f64;
        let mut weights = vec![0.0f32; w];
        for j in 0..=h {
            let (q0, q1) = Self::patch_rows(j, h);
            let (r0, r1) = (j.saturating_sub(1), j.min(h - 1));
            let dq = q1 - q0;
            let sin_c = (PI * 0.5 * (q0 + q1)).sin();
            for (i, wt) in weights.iter_mut().enumerate() {
                let i1 = (i + 1) % w;
                let m = 0.25 * (lum[r0 * w + i] + lum[r0 * w + i1] + lum[r1 * w + i] + lum[r1 * w + i1]);
                *wt = m * dq * sin_c / w as f32;
            }
            let row_sum: f64 = weights.iter().map(|&v| v as f64).sum();
            total += row_sum;
            row_weights.push(row_sum as f32);
            rows.push(Distribution1D::new(&weights));
        }
        let (s, c) = (rotation_deg.to_radians() as f32).sin_cos();
        Self {
            marginal: Distribution1D::new(&row_weights),
            rows,
            lum,
            image,
            scale: intensity as f32,
            cos_rot: c,
            sin_rot: s,
            total,
        }
    }

    /// The q-extent of patch row `j` (0..=H): half rows at the poles, where the lookup clamps.
    #[inline]
    fn patch_rows(j: usize, h: usize) -> (f32, f32) {
        let hf = h as f32;
        let q0 = if j == 0 { 0.0 } else { (j as f32 - 0.5) / hf };
        let q1 = if j == h { 1.0 } else { (j as f32 + 0.5) / hf };
        (q0, q1)
    }

    /// Patch (column, row) containing lat-long point `st` and the local coordinates in it.
    #[inline]
    fn locate(&self, st: Vec2) -> (usize, usize, f32, f32) {
        let (w, h) = (self.image.width, self.image.height);
        let x = st.x * w as f32 - 0.5;
        let xf = x.floor();
        let i = (xf as isize).rem_euclid(w as isize) as usize;
        let fu = x - xf;
        let y = st.y * h as f32 + 0.5;
        let j = (y.floor().max(0.0) as usize).min(h);
        let (q0, q1) = Self::patch_rows(j, h);
        let fv = if q1 > q0 { ((st.y - q0) / (q1 - q0)).clamp(0.0, 1.0) } else { 0.0 };
        (i, j, fu, fv)
    }

    #[inline]
    fn corners(&self, i: usize, j: usize) -> [f32; 4] {
        let (w, h) = (self.image.width, self.image.height);
        let i1 = (i + 1) % w;
        let (r0, r1) = (j.saturating_sub(1), j.min(h - 1));
        [self.lum[r0 * w + i], self.lum[r0 * w + i1], self.lum[r1 * w + i], self.lum[r1 * w + i1]]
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

    /// Density in (s, q) of the patch sampling at `st`.
    #[inline]
    fn pdf_st(&self, st: Vec2) -> f32 {
        let (i, j, fu, fv) = self.locate(st);
        let c = self.corners(i, j);
        let mean = 0.25 * (c[0] + c[1] + c[2] + c[3]);
        if mean <= 0.0 {
            return 0.0;
        }
        let bil = (c[0] * (1.0 - fu) + c[1] * fu) * (1.0 - fv) + (c[2] * (1.0 - fu) + c[3] * fu) * fv;
        let (q0, q1) = Self::patch_rows(j, self.image.height);
        let area = (q1 - q0) / self.image.width as f32;
        self.marginal.pmf(j) * self.rows[j].pmf(i) * bil / (mean * area)
    }

    /// Radiance and density of [`MapLight::sample`] for one direction, sharing the mapping.
    #[inline]
    pub fn eval_pdf(&self, dir: Vec3) -> (Vec3, f32) {
        let d = map_from_world(dir, self.cos_rot, self.sin_rot);
        let st = st_from_direction(d);
        let sin_theta = (1.0 - (d.z / d.length()).powi(2)).max(0.0).sqrt();
        let pdf = if sin_theta > 0.0 { self.pdf_st(st) / (2.0 * PI * PI * sin_theta) } else { 0.0 };
        (self.lookup(st), pdf)
    }

    /// Density of [`MapLight::sample`] in solid angle.
    #[inline]
    pub fn pdf(&self, dir: Vec3) -> f32 {
        let d = map_from_world(dir, self.cos_rot, self.sin_rot);
        let sin_theta = (1.0 - (d.z / d.length()).powi(2)).max(0.0).sqrt();
        if sin_theta <= 0.0 {
            return 0.0;
        }
        self.pdf_st(st_from_direction(d)) / (2.0 * PI * PI * sin_theta)
    }

    /// Samples a direction with density ∝ the bilinear map's luminance.
    #[inline]
    pub fn sample(&self, u: Vec2) -> Option<EnvSample> {
        let (j, uy, pj) = self.marginal.sample_discrete(u.y);
        let (i, ux, pi) = self.rows[j].sample_discrete(u.x);
        let c = self.corners(i, j);
        let mean = 0.25 * (c[0] + c[1] + c[2] + c[3]);
        if pj <= 0.0 || pi <= 0.0 || mean <= 0.0 {
            return None;
        }
        // Marginal in v, then conditional in u, both linear.
        let fv = sample_linear(uy, c[0] + c[1], c[2] + c[3]);
        let fu = sample_linear(ux, c[0] * (1.0 - fv) + c[2] * fv, c[1] * (1.0 - fv) + c[3] * fv);
        let (w, h) = (self.image.width, self.image.height);
        let (q0, q1) = Self::patch_rows(j, h);
        let mut s = (i as f32 + 0.5 + fu) / w as f32;
        if s >= 1.0 {
            s -= 1.0;
        }
        let q = q0 + fv * (q1 - q0);
        let st = Vec2::new(s, q);
        let sin_theta = (PI * q).sin();
        let bil = (c[0] * (1.0 - fu) + c[1] * fu) * (1.0 - fv) + (c[2] * (1.0 - fu) + c[3] * fu) * fv;
        let area = (q1 - q0) / w as f32;
        let pdf_st = pj * pi * bil / (mean * area);
        if !(pdf_st > 0.0) || sin_theta <= 0.0 {
            return None;
        }
        let dir = world_from_map(direction_from_st(s, q), self.cos_rot, self.sin_rot);
        Some(EnvSample { dir, radiance: self.lookup(st), pdf: pdf_st / (2.0 * PI * PI * sin_theta) })
    }

    /// Mean radiance (luminance) over the sphere, approximately (for light selection).
    pub fn mean_radiance(&self) -> f32 {
        (self.total * std::f64::consts::PI / 2.0) as f32 * self.scale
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

    /// True when diffuse reflection of this light is best estimated by light sampling alone
    /// (a map, sampled by its radiance); a constant environment is better served by MIS with
    /// the cosine lobe.
    #[inline]
    pub fn light_sampling_only_for_diffuse(&self) -> bool {
        matches!(self, EnvLight::Map(_))
    }

    /// Radiance and density together.
    #[inline]
    pub fn eval_pdf(&self, dir: Vec3) -> (Vec3, f32) {
        match self {
            EnvLight::Map(m) => m.eval_pdf(dir),
            EnvLight::Constant(c) => (*c, UNIFORM_SPHERE_PDF),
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
            EnvLight::Constant(c) => {
                Some(EnvSample { dir: uniform_sphere(u), radiance: *c, pdf: UNIFORM_SPHERE_PDF })
            }
        }
    }
}
