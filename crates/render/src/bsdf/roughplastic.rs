//! Mitsuba 3's `roughplastic`: a Lambertian base of reflectance ρ under a rough dielectric
//! coating (GGX, α; interior IOR η, exterior 1), in its linear form:
//!
//! f·cos θo = F(wi·h) D(h) G(wi, wo) / (4 cos θi)
//!          + ρ / (1 − R̄ᵢ) · (1/π) · η⁻² · cos θo · T(θi) T(θo)
//!
//! where T(μ) is the rough coating's directional transmittance from outside (the integral of
//! its microfacet BTDF, which loses the energy single scattering masks, so T < 1 − R) and
//! R̄ᵢ = 2∫R⁻(μ) μ dμ its hemispherical reflectance from inside (Weidlich & Wilkie 2007 style
//! layering as in Mitsuba's plugin). The tables are precomputed here by quadrature over
//! visible normals at Mitsuba's 64 cosines, so the two renderers agree.

use std::f32::consts::FRAC_1_PI;

use glam::{Vec2, Vec3};

use super::microfacet::Ggx;
use super::BsdfSample;
use crate::math::{fresnel_dielectric, reflect};
use crate::sampling::{cosine_hemisphere, cosine_hemisphere_pdf};

/// Number of tabulated cosines (Mitsuba's `MTS_ROUGH_TRANSMITTANCE_RES`).
const TABLE_SIZE: usize = 64;
/// Quadrature points per axis of the visible-normal square when tabulating.
const QUADRATURE: usize = 48;

/// Precomputed parameters of one roughplastic material.
#[derive(Clone, Debug)]
pub struct RoughPlastic {
    ggx: Ggx,
    eta: f32,
    inv_eta2: f32,
    external_transmittance: [f32; TABLE_SIZE],
    internal_reflectance: f32,
    specular_sampling_weight: f32,
}

/// Midpoint quadrature of `E_m[g(wi, m)]` over the visible normals of `ggx` for the incident
/// direction of cosine μ.
fn visible_normal_mean(ggx: Ggx, mu: f32, g: impl Fn(Vec3, Vec3) -> f32) -> f32 {
    let wi = Vec3::new((1.0 - mu * mu).max(0.0).sqrt(), 0.0, mu);
    let mut sum = 0.0f64;
    for i in 0..QUADRATURE {
        for j in 0..QUADRATURE {
            let u = Vec2::new((i as f32 + 0.5) / QUADRATURE as f32, (j as f32 + 0.5) / QUADRATURE as f32);
            sum += g(wi, ggx.sample_visible(wi, u)) as f64;
        }
    }
    (sum / (QUADRATURE * QUADRATURE) as f64) as f32
}

/// Directional reflectance R(μ) of the rough dielectric interface (reflection lobe only):
/// R = E_m[F(wi·m) G1(wo, m)], wo = reflect(wi, m).
fn rough_reflectance(ggx: Ggx, eta: f32, mu: f32) -> f32 {
    visible_normal_mean(ggx, mu, |wi, m| {
        let wo = reflect(wi, m);
        if wo.z <= 0.0 {
            return 0.0;
        }
        fresnel_dielectric(wi.dot(m), eta).0 * ggx.g1(wo, m)
    })
}

/// Directional transmittance T(μ) of the rough dielectric interface from outside:
/// T = E_m[(1 − F(wi·m)) G1(wt, m)], wt the refraction of wi about m (Walter et al. 2007).
fn rough_transmittance(ggx: Ggx, eta: f32, mu: f32) -> f32 {
    visible_normal_mean(ggx, mu, |wi, m| {
        let cos_i = wi.dot(m);
        if cos_i <= 0.0 {
            return 0.0;
        }
        let (f, cos_t, eta_it) = fresnel_dielectric(cos_i, eta);
        if f >= 1.0 {
            return 0.0;
        }
        // Refraction about m: cos_t is the (negative) cosine with m of the transmitted ray.
        let wt = -wi / eta_it + (cos_i / eta_it + cos_t) * m;
        (1.0 - f) * ggx.g1(wt, m)
    })
}

impl RoughPlastic {
    /// Tabulates the coating for roughness `alpha`, interior IOR `ior` and the mean of the
    /// diffuse reflectance (which steers the choice of lobe when sampling).
    pub fn new(alpha: f32, ior: f32, mean_albedo: f32) -> Self {
        let ggx = Ggx { alpha };
        let mut external_transmittance = [0.0; TABLE_SIZE];
        let mut internal = 0.0f64;
        for (i, t) in external_transmittance.iter_mut().enumerate() {
            let mu = (i as f32 / (TABLE_SIZE - 1) as f32).max(1e-6);
            *t = rough_transmittance(ggx, ior, mu);
            internal += (rough_reflectance(ggx, 1.0 / ior, mu) * mu) as f64;
        }
        let internal_reflectance = (2.0 * internal / TABLE_SIZE as f64) as f32;
        Self {
            ggx,
            eta: ior,
            inv_eta2: 1.0 / (ior * ior),
            external_transmittance,
            internal_reflectance,
            specular_sampling_weight: 1.0 / (mean_albedo + 1.0),
        }
    }

    /// T(μ) by linear interpolation of the table.
    #[inline]
    fn transmittance(&self, mu: f32) -> f32 {
        let x = mu.clamp(0.0, 1.0) * (TABLE_SIZE - 1) as f32;
        let i = (x as usize).min(TABLE_SIZE - 2);
        let w = x - i as f32;
        self.external_transmittance[i] * (1.0 - w) + self.external_transmittance[i + 1] * w
    }

    #[inline]
    fn prob_specular(&self, t_i: f32) -> f32 {
        let ps = (1.0 - t_i) * self.specular_sampling_weight;
        let pd = t_i * (1.0 - self.specular_sampling_weight);
        ps / (ps + pd)
    }

    /// f·cos θo.
    #[inline]
    pub fn eval(&self, albedo: Vec3, wi: Vec3, wo: Vec3) -> Vec3 {
        let (d, s) = self.eval_split(albedo, wi, wo);
        d + s
    }

    /// f·cos θo as (diffuse base, specular coating).
    #[inline]
    pub fn eval_split(&self, albedo: Vec3, wi: Vec3, wo: Vec3) -> (Vec3, Vec3) {
        if wi.z <= 0.0 || wo.z <= 0.0 {
            return (Vec3::ZERO, Vec3::ZERO);
        }
        let h = (wi + wo).normalize();
        let spec =
            fresnel_dielectric(wi.dot(h), self.eta).0 * self.ggx.d(h) * self.ggx.g(wi, wo, h) / (4.0 * wi.z);
        let diff = albedo / (1.0 - self.internal_reflectance)
            * (FRAC_1_PI * self.inv_eta2 * wo.z * self.transmittance(wi.z) * self.transmittance(wo.z));
        (diff, Vec3::splat(spec))
    }

    /// Density of [`RoughPlastic::sample`].
    #[inline]
    pub fn pdf(&self, wi: Vec3, wo: Vec3) -> f32 {
        if wi.z <= 0.0 || wo.z <= 0.0 {
            return 0.0;
        }
        let ps = self.prob_specular(self.transmittance(wi.z));
        let h = (wi + wo).normalize();
        let spec = self.ggx.d(h) * self.ggx.g1(wi, h) / (4.0 * wi.z);
        ps * spec + (1.0 - ps) * cosine_hemisphere_pdf(wo.z)
    }

    /// Chooses the specular lobe with probability ∝ (1 − T(θi))·w_s, else the diffuse one.
    #[inline]
    pub fn sample(&self, albedo: Vec3, wi: Vec3, u_lobe: f32, u: Vec2) -> Option<BsdfSample> {
        if wi.z <= 0.0 {
            return None;
        }
        let ps = self.prob_specular(self.transmittance(wi.z));
        let wo = if u_lobe < ps { reflect(wi, self.ggx.sample_visible(wi, u)) } else { cosine_hemisphere(u) };
        if wo.z <= 0.0 {
            return None;
        }
        let pdf = self.pdf(wi, wo);
        if !(pdf > 0.0) {
            return None;
        }
        let (d, g) = self.eval_split(albedo, wi, wo);
        let f = d + g;
        let glossy = Vec3::select(f.cmpgt(Vec3::ZERO), g / f, Vec3::ZERO);
        Some(BsdfSample { wo, weight: f / pdf, pdf, delta: false, glossy })
    }
}
