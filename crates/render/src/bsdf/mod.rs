//! Materials and their BSDFs, one file per material. A new material is one file here, one
//! [`Material`] variant, one entry in [`Material::from_spec`], and an entry in the shared
//! sampling and furnace test lists (`tests/bsdf_sampling.rs`).
//!
//! Every BSDF works in the local shading frame (+Z = shading normal) and, as Mitsuba's,
//! returns `f · cos θo` from `eval`.

pub mod conductor;
pub mod dielectric;
pub mod diffuse;
pub mod microfacet;
pub mod roughplastic;

use std::sync::Arc;

use glam::{Vec2, Vec3};
use inlay_core::{Image, Rgb};
use inlay_scene::MaterialSpec;

use microfacet::Ggx;
use roughplastic::RoughPlastic;

/// A sampled scattering direction.
#[derive(Clone, Copy, Debug)]
pub struct BsdfSample {
    /// Outgoing direction (local).
    pub wo: Vec3,
    /// `f · |cos θo| / pdf`.
    pub weight: Vec3,
    /// Density in solid angle (for delta lobes: the discrete probability of the lobe).
    pub pdf: f32,
    /// True for a delta (specular) lobe: no MIS with light sampling.
    pub delta: bool,
    /// Per channel, the share of f at `wo` that is glossy or specular (the rest is diffuse);
    /// the integrator weights light hits of diffuse lobes by light sampling alone.
    pub glossy: Vec3,
}

/// A material with everything it precomputes.
#[derive(Clone, Debug)]
pub enum Material {
    /// Lambertian.
    Diffuse {
        /// Reflectance.
        albedo: Vec3,
    },
    /// Mitsuba's roughplastic.
    RoughPlastic {
        /// Diffuse reflectance.
        albedo: Vec3,
        /// Coating tables.
        model: Box<RoughPlastic>,
    },
    /// Ideal mirror.
    Mirror {
        /// Tint.
        albedo: Vec3,
    },
    /// GGX conductor with Schlick Fresnel.
    Conductor {
        /// Normal-incidence reflectance.
        f0: Vec3,
        /// Roughness.
        ggx: Ggx,
    },
    /// Smooth glass.
    Dielectric {
        /// Interior IOR.
        ior: f32,
        /// Transmission tint.
        tint: Vec3,
    },
    /// Black, one-sided area emitter.
    Emitter {
        /// Emitted radiance.
        radiance: Vec3,
    },
}

/// Below this roughness a conductor is treated as a mirror.
const MIN_CONDUCTOR_ALPHA: f32 = 1e-4;

impl Material {
    /// Builds a material from its scene description; `texture` (if any) is used for the
    /// sampling weights of roughplastic (its mean albedo).
    pub fn from_spec(spec: &MaterialSpec, texture: Option<&Arc<Image<Rgb>>>) -> Self {
        let albedo = |a: &[f32; 3]| Vec3::from_array(*a);
        match spec {
            MaterialSpec::Diffuse { albedo: a, .. } => Material::Diffuse { albedo: albedo(a) },
            MaterialSpec::Roughplastic { albedo: a, alpha, ior, .. } => {
                let mean = match texture {
                    Some(t) => t.mean().dot(Vec3::splat(1.0 / 3.0)),
                    None => albedo(a).dot(Vec3::splat(1.0 / 3.0)),
                };
                Material::RoughPlastic {
                    albedo: albedo(a),
                    model: Box::new(RoughPlastic::new(*alpha, *ior, mean)),
                }
            }
            MaterialSpec::Mirror { albedo: a } => Material::Mirror { albedo: albedo(a) },
            MaterialSpec::Conductor { albedo: a, alpha } => {
                if *alpha < MIN_CONDUCTOR_ALPHA {
                    Material::Mirror { albedo: albedo(a) }
                } else {
                    Material::Conductor { f0: albedo(a), ggx: Ggx { alpha: *alpha } }
                }
            }
            MaterialSpec::Dielectric { ior, tint } => Material::Dielectric { ior: *ior, tint: albedo(tint) },
            MaterialSpec::Emitter { radiance } => Material::Emitter { radiance: albedo(radiance) },
        }
    }

    /// The constant albedo (textures replace it per hit).
    pub fn albedo(&self) -> Vec3 {
        match self {
            Material::Diffuse { albedo }
            | Material::RoughPlastic { albedo, .. }
            | Material::Mirror { albedo } => *albedo,
            Material::Conductor { f0, .. } => *f0,
            Material::Dielectric { tint, .. } => *tint,
            Material::Emitter { .. } => Vec3::ZERO,
        }
    }

    /// True when every lobe is a delta (no light sampling helps).
    pub fn is_delta(&self) -> bool {
        matches!(self, Material::Mirror { .. } | Material::Dielectric { .. })
    }

    /// True when the material has a glossy (non-delta, non-diffuse) lobe.
    pub fn has_glossy(&self) -> bool {
        matches!(self, Material::RoughPlastic { .. } | Material::Conductor { .. })
    }

    /// True when the surface scatters light from both sides (transmits).
    pub fn is_transmissive(&self) -> bool {
        matches!(self, Material::Dielectric { .. })
    }

    /// Emitted radiance (front side).
    pub fn emission(&self) -> Vec3 {
        match self {
            Material::Emitter { radiance } => *radiance,
            _ => Vec3::ZERO,
        }
    }

    /// f·cos θo for local directions, with the hit's albedo.
    #[inline]
    pub fn eval(&self, albedo: Vec3, wi: Vec3, wo: Vec3) -> Vec3 {
        match self {
            Material::Diffuse { .. } => diffuse::eval(albedo, wi, wo),
            Material::RoughPlastic { model, .. } => model.eval(albedo, wi, wo),
            Material::Conductor { ggx, .. } => conductor::eval_rough(*ggx, albedo, wi, wo),
            Material::Mirror { .. } | Material::Dielectric { .. } | Material::Emitter { .. } => Vec3::ZERO,
        }
    }

    /// f·cos θo split into its diffuse and glossy parts. Light from the diffuse part is
    /// estimated by light sampling alone (which importance-samples the emitters better than
    /// a cosine lobe can), the glossy part by MIS of light and BSDF sampling.
    #[inline]
    pub fn eval_split(&self, albedo: Vec3, wi: Vec3, wo: Vec3) -> (Vec3, Vec3) {
        match self {
            Material::Diffuse { .. } => (diffuse::eval(albedo, wi, wo), Vec3::ZERO),
            Material::RoughPlastic { model, .. } => model.eval_split(albedo, wi, wo),
            Material::Conductor { ggx, .. } => (Vec3::ZERO, conductor::eval_rough(*ggx, albedo, wi, wo)),
            Material::Mirror { .. } | Material::Dielectric { .. } | Material::Emitter { .. } => {
                (Vec3::ZERO, Vec3::ZERO)
            }
        }
    }

    /// Density of [`Material::sample`] in solid angle (0 for delta lobes).
    #[inline]
    pub fn pdf(&self, wi: Vec3, wo: Vec3) -> f32 {
        match self {
            Material::Diffuse { .. } => diffuse::pdf(wi, wo),
            Material::RoughPlastic { model, .. } => model.pdf(wi, wo),
            Material::Conductor { ggx, .. } => conductor::pdf_rough(*ggx, wi, wo),
            Material::Mirror { .. } | Material::Dielectric { .. } | Material::Emitter { .. } => 0.0,
        }
    }

    /// Samples an outgoing direction from three uniform numbers (lobe choice, 2-D direction).
    #[inline]
    pub fn sample(&self, albedo: Vec3, wi: Vec3, u_lobe: f32, u: Vec2) -> Option<BsdfSample> {
        match self {
            Material::Diffuse { .. } => diffuse::sample(albedo, wi, u),
            Material::RoughPlastic { model, .. } => model.sample(albedo, wi, u_lobe, u),
            Material::Conductor { ggx, .. } => conductor::sample_rough(*ggx, albedo, wi, u),
            Material::Mirror { .. } => conductor::sample_mirror(albedo, wi),
            Material::Dielectric { ior, .. } => dielectric::sample(*ior, albedo, wi, u_lobe),
            Material::Emitter { .. } => None,
        }
    }
}
