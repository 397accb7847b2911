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
//! direction and lobe, so the estimator stays unbiased. At a path's first scattering vertex
//! the estimate may average several light samples and several continuations
//! ([`crate::split`]); each is unbiased with the same weights, so their mean is.

use glam::{Vec2, Vec3};
use inlay_core::color::luminance;

use crate::bsdf::Material;
use crate::envlight::{EnvLight, MapLight, UP_MIN_COS};
use crate::geometry::{RenderScene, SurfaceHit, GROUND_OBJECT};
use crate::lights::LightSample;
use crate::math::{Frame, Ray};
use crate::sampler::PathSampler;
use crate::sampling::power_heuristic;
use crate::split::Split;

/// The copy of the path kernel that the splitting pilot runs (it counts rays).
const PROBE: u8 = 3;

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

/// A path being traced: its next ray and what the estimator needs from the vertex before.
#[derive(Clone, Copy, Debug)]
pub(crate) struct PathState {
    ray: Ray,
    /// Throughput.
    beta: Vec3,
    /// Density of the BSDF sample that made `ray` (None: camera ray or delta bounce).
    prev_pdf: Option<f32>,
    /// The glossy share of that sample's f (what BSDF-sampled light hits may carry).
    prev_glossy: Vec3,
    prev_p: Vec3,
    /// Segments so far.
    depth: u32,
}

impl PathState {
    fn camera(ray: Ray) -> Self {
        Self { ray, beta: Vec3::ONE, prev_pdf: None, prev_glossy: Vec3::ONE, prev_p: ray.o, depth: 0 }
    }
}

/// What the splitting pilot measures of one sample (see [`crate::split`]).
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct SplitProbe {
    /// Radiance gathered up to and at the first scattering vertex.
    pub direct: Vec3,
    /// Radiance of the continuations (their mean).
    pub indirect: Vec3,
    /// Rays traced for each part.
    pub rays_direct: u32,
    pub rays_indirect: u32,
    /// Luminance of the difference of two independent light samples at the first scattering
    /// vertex (throughput included): half its square estimates the variance that more light
    /// samples there average away.
    pub nee_diff: f32,
    /// Whether the path reached a first scattering vertex (took a light sample there).
    pub reached: bool,
    /// Whether the camera ray hit a synthetic object first.
    pub object: bool,
    rays: u32,
}

/// The lights NEE chooses among, with equal probability.
#[derive(Clone, Copy, Debug)]
enum LightGroup {
    Env,
    Area,
    Distant(usize),
}

/// A scattering vertex: its material, albedo, hit and shading frame, and the direction the
/// path arrived from in that frame.
struct Vertex<'a> {
    material: &'a Material,
    albedo: Vec3,
    hit: &'a SurfaceHit,
    frame: &'a Frame,
    wi: Vec3,
}

/// The normal a vertex's light samples draw the map by: its shading normal when its BSDF is
/// diffuse alone, whose light from a map is estimated by light sampling alone (no BSDF sample
/// is weighed against the light samples' density). A glossy lobe keeps the map's own
/// distribution: with the cosine bound its MIS gained nothing on bunny_sky or insert_bunny.
#[inline(always)]
fn light_normal(material: &Material, hit: &SurfaceHit) -> Option<Vec3> {
    (!material.has_glossy() && !material.is_transmissive()).then_some(hit.ns)
}

/// A direction from the map for a vertex with light-sampling normal `normal`: in proportion to
/// the map's weight × cos θ for a normal facing +Z (within [`UP_MIN_COS`]; exact), × a bound on
/// the cosine per cell of the map for any other, by the weight alone without a normal.
#[inline(always)]
fn map_sample(m: &MapLight, normal: Option<Vec3>, u: Vec2) -> Option<(Vec3, f32, Vec2)> {
    match normal {
        Some(n) if n.z >= UP_MIN_COS => m.sample_up(u),
        Some(n) => m.sample_facing(n, u),
        None => m.sample_direction(u),
    }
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

    /// Samples a light for a shading point at `p`; `normal` is the shading normal when the
    /// point's BSDF is diffuse alone ([`light_normal`]), so that a map may be sampled in
    /// proportion to its sampling weight × the cosine (see [`map_sample`]). Returns the sample
    /// and whether diffuse reflection of its light is estimated by light sampling alone.
    #[inline(always)]
    pub(crate) fn sample_light(
        &self,
        p: Vec3,
        normal: Option<Vec3>,
        u: [f32; 4],
    ) -> Option<(LightSample, bool)> {
        let (group, p_sel) = self.pick_group(u[2])?;
        let uv = Vec2::new(u[0], u[1]);
        let mut s = match group {
            LightGroup::Env => match self.env.as_ref()? {
                EnvLight::Map(m) => {
                    let (dir, pdf, st) = map_sample(m, normal, uv)?;
                    // The radiance is read after the shadow ray: start its load now.
                    m.prefetch(st);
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
    #[inline(always)]
    pub(crate) fn li<const COPY: u8>(
        &self,
        camera_ray: Ray,
        sampler: &mut PathSampler,
        local: Option<&RenderScene>,
        split: Split,
    ) -> (Vec3, FirstHit, bool) {
        let mut touched = false;
        let mut first = FirstHit::default();
        let mut probe = SplitProbe::default();
        let l = self.trace::<COPY, true>(
            PathState::camera(camera_ray),
            sampler,
            local,
            &mut first,
            &mut touched,
            split.paths.max(1),
            split.lights.max(1),
            &mut probe,
        );
        (l, first, touched)
    }

    /// A sample's radiance split into what it gathers before and after its first scattering
    /// vertex, with the rays each part traced (the pilot of [`crate::split`]).
    pub(crate) fn li_probe(&self, camera_ray: Ray, sampler: &mut PathSampler, probe: &mut SplitProbe) {
        let (mut first, mut touched) = (FirstHit::default(), false);
        let l = self.trace::<PROBE, true>(
            PathState::camera(camera_ray),
            sampler,
            None,
            &mut first,
            &mut touched,
            1,
            1,
            probe,
        );
        if !probe.reached {
            probe.direct = l;
            probe.rays_direct = probe.rays;
        }
        probe.indirect = l - probe.direct;
        probe.rays_indirect = probe.rays - probe.rays_direct;
        probe.object = first.object;
    }

    /// Radiance carried back along the path `path` (its throughput included), continued
    /// with `sampler`. At the path's first diffuse or glossy vertex that continues, `split`
    /// ≥ 1 continuations are traced, each with its own sample stream (see
    /// [`PathSampler::fork`]), and averaged; their own paths do not split again (0).
    ///
    /// `SPLIT` compiles the splitting in (the continuations are traced by the copy without
    /// it), so that no copy is recursive and each inlines into its caller.
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn trace<const COPY: u8, const SPLIT: bool>(
        &self,
        mut path: PathState,
        sampler: &mut PathSampler,
        local: Option<&RenderScene>,
        first: &mut FirstHit,
        touched: &mut bool,
        mut split: u32,
        lights: u32,
        probe: &mut SplitProbe,
    ) -> Vec3 {
        let mut l = Vec3::ZERO;
        loop {
            let ray = path.ray;
            if COPY == PROBE {
                probe.rays += 1;
            }
            let Some((t, prim)) = self.intersect(&ray, f32::INFINITY) else {
                l += path.beta * self.escaped(ray.d, path.prev_pdf, path.prev_glossy);
                break;
            };
            let mut hit = self.surface(&ray, t, prim);
            *touched |= hit.object != GROUND_OBJECT;
            // A proxy seen indirectly in the plate's colours: the photographed light ends the
            // path (crate::plate).
            if path.depth > 0 && self.plate_seen[hit.material as usize] {
                if let Some(le) = self.plate.as_ref().and_then(|p| p.radiance(hit.p)) {
                    l += path.beta * le;
                    break;
                }
            }
            let material = self.material(hit.material);
            let front = ray.d.dot(hit.ng) < 0.0;
            // Emission (one-sided, front faces).
            let le = material.emission();
            if front && le.max_element() > 0.0 {
                let w = match path.prev_pdf {
                    Some(pb) => {
                        let pl = self.selection_probability()
                            * self.area_lights.pdf(prim, path.prev_p, hit.p, hit.ng);
                        power_heuristic(pb, pl)
                    }
                    None => 1.0,
                };
                l += path.beta * le * w;
            }
            // Opaque surfaces: look at the side the ray came from. A one-sided material's
            // back absorbs (after the first-hit passes are recorded).
            let back = !front && !material.is_transmissive();
            if back {
                hit.ng = -hit.ng;
                hit.ns = -hit.ns;
            }
            let albedo = self.albedo(&hit);
            if path.depth == 0 {
                *first = FirstHit {
                    hit: true,
                    object: hit.object != GROUND_OBJECT,
                    depth: t * ray.d.dot(self.camera_world_from_camera.z_axis),
                    normal: hit.ns,
                    albedo,
                };
            }
            if path.depth + 1 >= self.max_depth || (back && self.one_sided[hit.material as usize]) {
                break;
            }
            let frame = Frame::from_normal(hit.ns);
            let v = Vertex { material, albedo, hit: &hit, frame: &frame, wi: frame.to_local(-ray.d) };
            // Each 4-D block puts its 2-D direction sample on the block's first two
            // dimensions, whose projection is a (0, 2)-net; discrete choices use the rest.
            let light_streams = sampler.clone();
            let u_light = sampler.next_4d();

            // Next-event estimation: `lights` samples at the first scattering vertex (each from
            // the block's stream of sample index·lights + k, so the pixel's light samples are
            // one stratified set), one elsewhere.
            if !material.is_delta() {
                let n_light = if SPLIT && split > 0 { lights } else { 1 };
                let mut nee = Vec3::ZERO;
                for k in 0..n_light {
                    let u = if n_light == 1 { u_light } else { light_streams.fork(k, n_light).next_4d() };
                    nee += self.next_event::<COPY>(&v, ray.time, u, local, touched, probe);
                }
                l += path.beta * nee / n_light as f32;
                if COPY == PROBE && SPLIT && split > 0 {
                    // A second, independent light sample, for the pilot's estimate of the
                    // light sample's own variance (not counted in its rays or radiance).
                    let rays = probe.rays;
                    let other = self.next_event::<COPY>(
                        &v,
                        ray.time,
                        light_streams.independent_4d(),
                        local,
                        touched,
                        probe,
                    );
                    probe.rays = rays;
                    probe.nee_diff = luminance(path.beta * (nee - other));
                }
                // Splitting: several continuations from the first scattering vertex, where
                // the camera ray and the light sample are shared. One continues this loop.
                if SPLIT && split > 0 {
                    if COPY == PROBE {
                        probe.reached = true;
                        probe.direct = l;
                        probe.rays_direct = probe.rays;
                    }
                    if split > 1 {
                        let mut sum = Vec3::ZERO;
                        for k in 0..split {
                            let mut fork = sampler.fork(k, split);
                            let mut next = path;
                            if self.scatter(&v, fork.next_4d(), &mut next) {
                                sum +=
                                    self.continuation::<COPY>(next, &mut fork, local, first, touched, probe);
                            }
                        }
                        l += sum / split as f32;
                        break;
                    }
                    split = 0;
                }
            }
            if !self.scatter(&v, sampler.next_4d(), &mut path) {
                break;
            }
        }
        l
    }

    /// One light sample's contribution at `hit` (without the path's throughput): a light
    /// chosen and sampled with `u`, its shadow ray traced (and, for a differential render,
    /// whether the synthetic objects blocked it), weighted against BSDF sampling.
    #[inline(always)]
    fn next_event<const COPY: u8>(
        &self,
        v: &Vertex,
        time: f32,
        u: [f32; 4],
        local: Option<&RenderScene>,
        touched: &mut bool,
        probe: &mut SplitProbe,
    ) -> Vec3 {
        let &Vertex { material, albedo, hit, frame, wi } = v;
        let Some((ls, diffuse_by_light)) = self.sample_light(hit.p, light_normal(material, hit), u) else {
            return Vec3::ZERO;
        };
        let wo = frame.to_local(ls.dir);
        let (f_diffuse, f_glossy) = material.eval_split(albedo, wi, wo);
        if (f_diffuse + f_glossy).max_element() <= 0.0 {
            return Vec3::ZERO;
        }
        let shadow = self.spawn(hit, ls.dir, time);
        // Stop short of the light point, measured from the offset origin.
        let t_max = if ls.dist.is_finite() {
            (ls.dist - (shadow.o - hit.p).dot(ls.dir)) * (1.0 - 1e-4)
        } else {
            f32::INFINITY
        };
        if COPY == PROBE {
            probe.rays += 1;
        }
        let blocked = self.occluded(&shadow, t_max);
        if blocked && !*touched {
            if let Some(local) = local {
                *touched = !local.occluded(&shadow, t_max);
            }
        }
        if blocked {
            return Vec3::ZERO;
        }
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
        (f_diffuse * w_diffuse + f_glossy * w) * radiance / ls.pdf
    }

    /// One continuation of a split path: the kernel without splitting, kept out of line so
    /// that the unsplit path stays compact.
    #[inline(never)]
    fn continuation<const COPY: u8>(
        &self,
        path: PathState,
        sampler: &mut PathSampler,
        local: Option<&RenderScene>,
        first: &mut FirstHit,
        touched: &mut bool,
        probe: &mut SplitProbe,
    ) -> Vec3 {
        self.trace::<COPY, false>(path, sampler, local, first, touched, 0, 1, probe)
    }

    /// Continues `path` at `hit` by BSDF sampling with `u_bsdf` (direction, lobe choice,
    /// Russian roulette); false when the path ends.
    #[inline(always)]
    fn scatter(&self, v: &Vertex, u_bsdf: [f32; 4], path: &mut PathState) -> bool {
        let &Vertex { material, albedo, hit, frame, wi } = v;
        let Some(bs) = material.sample(albedo, wi, u_bsdf[2], Vec2::new(u_bsdf[0], u_bsdf[1])) else {
            return false;
        };
        let dir = frame.to_world(bs.wo);
        path.beta *= bs.weight;
        if !path.beta.is_finite() || path.beta.max_element() <= 0.0 {
            return false;
        }
        path.prev_pdf = if bs.delta { None } else { Some(bs.pdf) };
        path.prev_glossy = bs.glossy;
        path.prev_p = hit.p;
        path.ray = self.spawn(hit, dir, path.ray.time);
        path.depth += 1;
        // Russian roulette on the throughput.
        if path.depth >= RR_DEPTH {
            let q = path.beta.max_element().min(RR_MAX_SURVIVAL);
            if u_bsdf[3] >= q {
                return false;
            }
            path.beta /= q;
        }
        true
    }
}
