//! Conductors: the ideal mirror (Mitsuba's `conductor` with material "none": F = 1, tinted by
//! the specular reflectance) and a rough GGX conductor with Schlick's Fresnel.

use glam::{Vec2, Vec3};

use super::microfacet::{schlick, Ggx};
use super::BsdfSample;
use crate::math::{reflect, reflect_z};

/// Ideal mirror: a delta lobe with weight `albedo`.
#[inline]
pub fn sample_mirror(albedo: Vec3, wi: Vec3) -> Option<BsdfSample> {
    (wi.z > 0.0).then(|| BsdfSample {
        wo: reflect_z(wi),
        weight: albedo,
        pdf: 1.0,
        delta: true,
        glossy: Vec3::ONE,
    })
}

/// Rough conductor f·cos θo = F(wi·h) D G / (4 cos θi).
#[inline]
pub fn eval_rough(ggx: Ggx, f0: Vec3, wi: Vec3, wo: Vec3) -> Vec3 {
    if wi.z <= 0.0 || wo.z <= 0.0 {
        return Vec3::ZERO;
    }
    let h = (wi + wo).normalize();
    schlick(f0, wi.dot(h)) * (ggx.d(h) * ggx.g(wi, wo, h) / (4.0 * wi.z))
}

/// Density of [`sample_rough`].
#[inline]
pub fn pdf_rough(ggx: Ggx, wi: Vec3, wo: Vec3) -> f32 {
    if wi.z <= 0.0 || wo.z <= 0.0 {
        return 0.0;
    }
    let h = (wi + wo).normalize();
    ggx.d(h) * ggx.g1(wi, h) / (4.0 * wi.z)
}

/// Visible-normal sample; weight F · G1(wo).
#[inline]
pub fn sample_rough(ggx: Ggx, f0: Vec3, wi: Vec3, u: Vec2) -> Option<BsdfSample> {
    if wi.z <= 0.0 {
        return None;
    }
    let m = ggx.sample_visible(wi, u);
    let wo = reflect(wi, m);
    if wo.z <= 0.0 {
        return None;
    }
    let pdf = pdf_rough(ggx, wi, wo);
    if !(pdf > 0.0) {
        return None;
    }
    Some(BsdfSample { wo, weight: eval_rough(ggx, f0, wi, wo) / pdf, pdf, delta: false, glossy: Vec3::ONE })
}
