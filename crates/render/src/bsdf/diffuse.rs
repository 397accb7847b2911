//! Lambertian reflection: f = ρ/π, cosine-weighted sampling.

use std::f32::consts::FRAC_1_PI;

use glam::{Vec2, Vec3};

use super::BsdfSample;
use crate::sampling::{cosine_hemisphere, cosine_hemisphere_pdf};

/// f·cos θo.
#[inline]
pub fn eval(albedo: Vec3, wi: Vec3, wo: Vec3) -> Vec3 {
    if wi.z <= 0.0 || wo.z <= 0.0 {
        return Vec3::ZERO;
    }
    albedo * (FRAC_1_PI * wo.z)
}

/// Density of [`sample`].
#[inline]
pub fn pdf(wi: Vec3, wo: Vec3) -> f32 {
    if wi.z <= 0.0 {
        return 0.0;
    }
    cosine_hemisphere_pdf(wo.z)
}

/// Cosine-weighted sample; the weight f·cos/pdf is the albedo.
#[inline]
pub fn sample(albedo: Vec3, wi: Vec3, u: Vec2) -> Option<BsdfSample> {
    if wi.z <= 0.0 {
        return None;
    }
    let wo = cosine_hemisphere(u);
    let pdf = cosine_hemisphere_pdf(wo.z);
    (pdf > 0.0).then_some(BsdfSample { wo, weight: albedo, pdf, delta: false, glossy: Vec3::ZERO })
}
