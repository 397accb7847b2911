//! Smooth dielectric (glass): Fresnel-weighted choice between mirror reflection and Snell
//! refraction; radiance is scaled by 1/η² on refraction (non-symmetric scattering, Veach 1997
//! §5.2).

use glam::Vec3;

use super::BsdfSample;
use crate::math::{fresnel_dielectric, reflect_z, refract_z};

/// Samples reflection with probability F, refraction otherwise (both delta lobes).
#[inline]
pub fn sample(ior: f32, tint: Vec3, wi: Vec3, u: f32) -> Option<BsdfSample> {
    if wi.z == 0.0 {
        return None;
    }
    let (f, cos_t, eta_it) = fresnel_dielectric(wi.z, ior);
    if u < f {
        Some(BsdfSample { wo: reflect_z(wi), weight: Vec3::ONE, pdf: f, delta: true, glossy: Vec3::ONE })
    } else {
        let wo = refract_z(wi, cos_t, eta_it).normalize();
        Some(BsdfSample {
            wo,
            weight: tint / (eta_it * eta_it),
            pdf: 1.0 - f,
            delta: true,
            glossy: Vec3::ONE,
        })
    }
}
