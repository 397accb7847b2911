//! The isotropic GGX / Trowbridge–Reitz microfacet distribution with separable Smith masking
//! and visible-normal sampling (Walter et al. 2007; Heitz 2014; Heitz 2018, "Sampling the GGX
//! Distribution of Visible Normals"). All vectors are in the local frame (+Z = normal).

use std::f32::consts::PI;

use glam::{Vec2, Vec3};

/// GGX with roughness α.
#[derive(Clone, Copy, Debug)]
pub struct Ggx {
    /// Roughness α (the width parameter, not perceptual roughness).
    pub alpha: f32,
}

impl Ggx {
    /// The normal distribution D(m).
    #[inline]
    pub fn d(&self, m: Vec3) -> f32 {
        if m.z <= 0.0 {
            return 0.0;
        }
        let a2 = self.alpha * self.alpha;
        let c2 = m.z * m.z;
        let t = c2 * (a2 - 1.0) + 1.0;
        a2 / (PI * t * t)
    }

    /// Smith's Λ(v).
    #[inline]
    fn lambda(&self, v: Vec3) -> f32 {
        let c2 = v.z * v.z;
        if c2 <= 0.0 {
            return f32::INFINITY;
        }
        let t2 = ((1.0 - c2) / c2).max(0.0);
        0.5 * ((1.0 + self.alpha * self.alpha * t2).sqrt() - 1.0)
    }

    /// Smith's masking G1(v, m): zero when v and m are on opposite sides.
    #[inline]
    pub fn g1(&self, v: Vec3, m: Vec3) -> f32 {
        if v.dot(m) * v.z <= 0.0 {
            return 0.0;
        }
        1.0 / (1.0 + self.lambda(v))
    }

    /// Separable shadowing-masking G(wi, wo, m) = G1(wi, m) G1(wo, m), as Mitsuba uses.
    #[inline]
    pub fn g(&self, wi: Vec3, wo: Vec3, m: Vec3) -> f32 {
        self.g1(wi, m) * self.g1(wo, m)
    }

    /// Samples a visible normal for the view direction `wi` (wi.z > 0).
    #[inline]
    pub fn sample_visible(&self, wi: Vec3, u: Vec2) -> Vec3 {
        // 1. Stretch the view direction to the unit-roughness configuration.
        let vh = Vec3::new(self.alpha * wi.x, self.alpha * wi.y, wi.z).normalize();
        // 2. An orthonormal basis around it.
        let len2 = vh.x * vh.x + vh.y * vh.y;
        let t1 = if len2 > 0.0 { Vec3::new(-vh.y, vh.x, 0.0) / len2.sqrt() } else { Vec3::X };
        let t2 = vh.cross(t1);
        // 3. A point on the projected hemisphere: a disk warped towards the visible half.
        let r = u.x.sqrt();
        let phi = 2.0 * PI * u.y;
        let (s, c) = phi.sin_cos();
        let p1 = r * c;
        let mut p2 = r * s;
        let blend = 0.5 * (1.0 + vh.z);
        p2 = (1.0 - blend) * (1.0 - p1 * p1).max(0.0).sqrt() + blend * p2;
        // 4. Back onto the hemisphere, then un-stretch.
        let nh = p1 * t1 + p2 * t2 + (1.0 - p1 * p1 - p2 * p2).max(0.0).sqrt() * vh;
        Vec3::new(self.alpha * nh.x, self.alpha * nh.y, nh.z.max(1e-7)).normalize()
    }

    /// Density of [`Ggx::sample_visible`] over microfacet normals: G1(wi) max(0, wi·m) D(m) / wi.z.
    #[inline]
    pub fn pdf_visible(&self, wi: Vec3, m: Vec3) -> f32 {
        if wi.z <= 0.0 {
            return 0.0;
        }
        self.g1(wi, m) * wi.dot(m).max(0.0) * self.d(m) / wi.z
    }
}

/// Schlick's approximation of conductor Fresnel with normal-incidence reflectance `f0`.
#[inline]
pub fn schlick(f0: Vec3, cos: f32) -> Vec3 {
    let m = (1.0 - cos.clamp(0.0, 1.0)).powi(5);
    f0 + (Vec3::ONE - f0) * m
}
