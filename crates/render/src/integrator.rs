//! The path tracer: next-event estimation towards the environment, distant and area lights,
//! combined with BSDF sampling by multiple importance sampling (Veach & Guibas 1995, power
//! heuristic), Russian roulette, and `max_depth` with Mitsuba's meaning (1 = emitters only,
//! 2 = direct lighting).
//!
//! MIS is applied per lobe for the lights that are sampled by their own radiance (lat-long
//! maps and distant disks): light those reflect off a diffuse lobe is estimated by light
//! sampling alone (weight 1; BSDF-sampled rays that reach them carry only the glossy part of
//! the BSDF), because a cosine lobe can only add variance there — on a diffuse ground under
//! an HDR probe the power heuristic is about 8× noisier in RMSE than light sampling alone.
//! Glossy lobes, constant environments and area lights (whose 1/r² sampling a cosine lobe
//! complements) keep full MIS. The weights of the two strategies sum to one for every
//! direction and lobe, so the estimator stays unbiased.

use glam::{Vec2, Vec3};

use crate::envlight::EnvLight;
use crate::geometry::{RenderScene, SurfaceHit, GROUND_OBJECT};
use crate::lights::LightSample;
use crate::math::{Frame, Ray};
use crate::sampler::PathSampler;
use crate::sampling::power_heuristic;

/// Paths this long (in segments) or longer may be ended by Russian roulette.
const RR_DEPTH: u32 = 4;
/// The survival probability is capped so that paths always can end.
const RR_MAX_SURVIVAL: f32 = 0.95;

/// What the camera ray saw first (for the auxiliary passes).
#[derive(Clone, Copy, Debug, Default)]
pub struct FirstHit {
    /// Whether it hit any geometry.
    pub hit: bool,
    /// Whether it hit a synthetic object (not the ground).
    pub object: bool,
    /// Camera-space depth (z) of the hit.
    pub depth: f32,
    /// World shading normal, facing the camera.
    pub normal: Vec3,
    /// Albedo at the hit.
    pub albedo: Vec3,
}

/// The lights NEE chooses among, with equal probability.
#[derive(Clone, Copy, Debug)]
enum LightGroup {
    Env,
    Area,
    Distant(usize),
}

impl RenderScene {
    fn light_groups(&self) -> usize {
        self.env.is_some() as usize + (!self.area_lights.is_empty()) as usize + self.distant.len()
    }

    fn pick_group(&self, u: f32) -> Option<(LightGroup, f32)> {
        let n = self.light_groups();
        if n == 0 {
            return None;
        }
        let mut k = ((u * n as f32) as usize).min(n - 1);
        let p = 1.0 / n as f32;
        if self.env.is_some() {
            if k == 0 {
                return Some((LightGroup::Env, p));
            }
            k -= 1;
        }
        if !self.area_lights.is_empty() {
            if k == 0 {
                return Some((LightGroup::Area, p));
            }
            k -= 1;
        }
        Some((LightGroup::Distant(k), p))
    }

    #[inline(always)]
    fn sample_light(&self, p: Vec3, u: [f32; 4]) -> Option<(LightSample, bool)> {
        let (group, p_sel) = self.pick_group(u[2])?;
        let uv = Vec2::new(u[0], u[1]);
        let mut s = match group {
            LightGroup::Env => match self.env.as_ref()? {
                EnvLight::Map(m) => {
                    let (dir, pdf, st) = m.sample_direction(uv)?;
                    LightSample { dir, dist: f32::INFINITY, radiance: Vec3::ZERO, pdf, env_st: Some(st) }
                }
                env => {
                    let e = env.sample(uv)?;
                    LightSample {
                        dir: e.dir,
                        dist: f32::INFINITY,
                        radiance: e.radiance,
                        pdf: e.pdf,
                        env_st: None,
                    }
                }
            },
            LightGroup::Area => self.area_lights.sample(self, p, u[3], uv)?,
            LightGroup::Distant(i) => self.distant[i].sample(uv),
        };
        s.pdf *= p_sel;
        (s.pdf > 0.0 && (s.env_st.is_some() || s.radiance.max_element() > 0.0))
            .then_some((s, self.diffuse_by_light_sampling(group)))
    }

    fn selection_probability(&self) -> f32 {
        1.0 / self.light_groups().max(1) as f32
    }

    /// Radiance reaching the eye along a ray that left the scene, each light at infinity
    /// weighted against BSDF sampling (`bsdf_pdf = None` for camera rays and delta bounces).
    /// The caller scales the result by the glossy share of the last BSDF sample.
    #[inline(always)]
    fn escaped(&self, d: Vec3, bsdf_pdf: Option<f32>, glossy_share: Vec3) -> Vec3 {
        let p_sel = self.selection_probability();
        let mut l = Vec3::ZERO;
        if let Some(env) = &self.env {
            match bsdf_pdf {
                Some(pb) => {
                    let share = if env.light_sampling_only_for_diffuse() { glossy_share } else { Vec3::ONE };
                    if share.max_element() > 0.0 {
                        let (le, pl) = env.eval_pdf(d);
                        l += le * share * power_heuristic(pb, p_sel * pl);
                    }
                }
                None => l += env.eval(d),
            }
        }
        for dl in &self.distant {
            let le = dl.eval(d);
            if le.max_element() > 0.0 {
                l += match bsdf_pdf {
                    Some(pb) => le * glossy_share * power_heuristic(pb, p_sel * dl.pdf(d)),
                    None => le,
                };
            }
        }
        l
    }

    /// Whether a light group estimates diffuse reflection by light sampling alone.
    fn diffuse_by_light_sampling(&self, group: LightGroup) -> bool {
        match group {
            LightGroup::Env => self.env.as_ref().is_some_and(|e| e.light_sampling_only_for_diffuse()),
            LightGroup::Area => false,
            LightGroup::Distant(_) => true,
        }
    }

    /// Offsets a ray origin off the surface, to the side of `dir`.
    #[inline]
    fn spawn(&self, hit: &SurfaceHit, dir: Vec3, time: f32) -> Ray {
        let eps = self.epsilon(hit.p);
        let side = if dir.dot(hit.ng) >= 0.0 { hit.ng } else { -hit.ng };
        Ray { o: hit.p + side * eps, d: dir, time }
    }

    /// Radiance along a camera ray, and what it hit first.
    ///
    /// With `local` (the same scene without its synthetic objects, see
    /// [`crate::DifferentialScene`]) the third value says whether the path met a synthetic
    /// object: hit one, or had a shadow ray blocked by one that the local scene leaves open.
    /// A path that did not is, sample for sample, the path the local scene traces.
    ///
    /// `COPY` only makes separate copies for the plain render, the tracked full-scene trace and
    /// the local re-trace, so that each has one call site and is inlined into its caller.
    pub(crate) fn li<const COPY: u8>(
        &self,
        camera_ray: Ray,
        sampler: &mut PathSampler,
        local: Option<&RenderScene>,
    ) -> (Vec3, FirstHit, bool) {
        let mut touched = false;
        let mut ray = camera_ray;
        let mut l = Vec3::ZERO;
        let mut beta = Vec3::ONE;
        let mut first = FirstHit::default();
        // Density of the BSDF sample that made `ray` (None: camera ray or delta bounce), and
        // the glossy share of that sample's f (what BSDF-sampled light hits may carry).
        let mut prev_pdf: Option<f32> = None;
        let mut prev_glossy = Vec3::ONE;
        let mut prev_p = ray.o;
        let mut depth = 0u32;
        loop {
            let Some((t, prim)) = self.intersect(&ray, f32::INFINITY) else {
                l += beta * self.escaped(ray.d, prev_pdf, prev_glossy);
                break;
            };
            let mut hit = self.surface(&ray, t, prim);
            touched |= hit.object != GROUND_OBJECT;
            let material = self.material(hit.material);
            let front = ray.d.dot(hit.ng) < 0.0;
            // Emission (one-sided, front faces).
            let le = material.emission();
            if front && le.max_element() > 0.0 {
                let w = match prev_pdf {
                    Some(pb) => {
                        let pl =
                            self.selection_probability() * self.area_lights.pdf(prim, prev_p, hit.p, hit.ng);
                        power_heuristic(pb, pl)
                    }
                    None => 1.0,
                };
                l += beta * le * w;
            }
            // Two-sided opaque surfaces: look at the side the ray came from.
            if !front && !material.is_transmissive() {
                hit.ng = -hit.ng;
                hit.ns = -hit.ns;
            }
            let albedo = self.albedo(&hit);
            if depth == 0 {
                first = FirstHit {
                    hit: true,
                    object: hit.object != GROUND_OBJECT,
                    depth: t * ray.d.dot(self.camera_world_from_camera.z_axis),
                    normal: hit.ns,
                    albedo,
                };
            }
            if depth + 1 >= self.max_depth {
                break;
            }
            let frame = Frame::from_normal(hit.ns);
            let wi = frame.to_local(-ray.d);
            // Each 4-D block puts its 2-D direction sample on the block's first two
            // dimensions, whose projection is a (0, 2)-net; discrete choices use the rest.
            let u_light = sampler.next_4d();
            let u_bsdf = sampler.next_4d();

            // Next-event estimation.
            if !material.is_delta() {
                if let Some((ls, diffuse_by_light)) = self.sample_light(hit.p, u_light) {
                    let wo = frame.to_local(ls.dir);
                    let (f_diffuse, f_glossy) = material.eval_split(albedo, wi, wo);
                    if (f_diffuse + f_glossy).max_element() > 0.0 {
                        let shadow = self.spawn(&hit, ls.dir, ray.time);
                        // Stop short of the light point, measured from the offset origin.
                        let t_max = if ls.dist.is_finite() {
                            (ls.dist - (shadow.o - hit.p).dot(ls.dir)) * (1.0 - 1e-4)
                        } else {
                            f32::INFINITY
                        };
                        let blocked = self.occluded(&shadow, t_max);
                        if blocked && !touched {
                            if let Some(local) = local {
                                touched = !local.occluded(&shadow, t_max);
                            }
                        }
                        if !blocked {
                            let radiance = match (ls.env_st, &self.env) {
                                (Some(st), Some(EnvLight::Map(m))) => m.radiance_at(st),
                                _ => ls.radiance,
                            };
                            let w = if diffuse_by_light && !material.has_glossy() {
                                1.0
                            } else {
                                power_heuristic(ls.pdf, material.pdf(wi, wo))
                            };
                            let w_diffuse = if diffuse_by_light { 1.0 } else { w };
                            l += beta * (f_diffuse * w_diffuse + f_glossy * w) * radiance / ls.pdf;
                        }
                    }
                }
            }

            // BSDF sampling.
            let Some(bs) = material.sample(albedo, wi, u_bsdf[2], Vec2::new(u_bsdf[0], u_bsdf[1])) else {
                break;
            };
            let dir = frame.to_world(bs.wo);
            beta *= bs.weight;
            if !beta.is_finite() || beta.max_element() <= 0.0 {
                break;
            }
            prev_pdf = if bs.delta { None } else { Some(bs.pdf) };
            prev_glossy = bs.glossy;
            prev_p = hit.p;
            ray = self.spawn(&hit, dir, ray.time);
            depth += 1;

            // Russian roulette on the throughput.
            if depth >= RR_DEPTH {
                let q = beta.max_element().min(RR_MAX_SURVIVAL);
                if u_bsdf[3] >= q {
                    break;
                }
                beta /= q;
            }
        }
        (l, first, touched)
    }
}
