//! What a frame between rendered key frames can take from them (`inlay insert --interpolate`,
//! render caching by reprojection as in Walter et al. 1999, "Interactive Rendering using the
//! Render Cache", and Nehab et al. 2007, "Accelerating Real-Time Shading with Reverse
//! Reprojection Caching"): the surface each pixel's centre sees, and a cheap estimate of how
//! much the moving objects change each pixel's radiance (their shadows, their reflections and
//! where they are seen).

use std::sync::atomic::{AtomicBool, Ordering};

use glam::{Mat3, Vec2, Vec3};
use rayon::prelude::*;

use crate::envlight::EnvLight;
use crate::geometry::RenderScene;
use crate::math::{Frame, Ray};
use crate::pixels::{camera_pose, camera_ray_posed};
use crate::render::{in_pool, RenderError};
use crate::sampler::PixelSampler;
use crate::sampling::cosine_hemisphere;

/// The object index of a pixel that sees no surface (the environment).
pub const NO_SURFACE: i32 = i32::MIN;

/// Sample streams of the influence estimate are the render's seed plus this (they must not be
/// the render's own, whose noise they would follow).
const INFLUENCE_SEED: u64 = 0x5EED_1F1E;

/// The surface each pixel's centre sees at the middle of the exposure.
#[derive(Clone, Debug)]
pub struct Surfaces {
    /// The camera at the middle of the exposure (the one the positions project through).
    pub camera: inlay_core::PinholeCamera,
    /// World position of the surface (for a pixel that sees the environment: the unit
    /// direction of its ray).
    pub position: Vec<Vec3>,
    /// Geometric normal, facing the camera (zero for the environment).
    pub normal: Vec<Vec3>,
    /// Distance from the camera centre to the surface (∞ for the environment).
    pub distance: Vec<f32>,
    /// Scene object index: −1 for the ground and proxies, [`NO_SURFACE`] for the environment.
    pub object: Vec<i32>,
    /// True where what the pixel sees depends on the direction it is seen from: a glossy,
    /// mirror or glass surface (only diffuse reflection is the same from every view).
    pub view_dependent: Vec<bool>,
}

impl Surfaces {
    /// Whether pixel `i` sees a surface (not the environment).
    pub fn hit(&self, i: usize) -> bool {
        self.object[i] != NO_SURFACE
    }
}

/// The mid-exposure time of a scene's frame.
fn mid_time(scene: &RenderScene) -> f32 {
    scene.time0 + 0.5 * scene.shutter
}

/// The scene's camera as it is at `time` (its pose follows a moving camera).
fn camera_at(scene: &RenderScene, time: f32) -> inlay_core::PinholeCamera {
    let mut camera = scene.camera.clone();
    if let Some(m) = &scene.camera_motion {
        let (world_from_camera, center) = m.at(time);
        let camera_from_world = world_from_camera.as_dmat3().transpose();
        camera.r = camera_from_world.transpose().to_cols_array_2d();
        camera.t = (-(camera_from_world * center.as_dvec3())).to_array();
    }
    camera
}

/// What a pixel centre's ray sees: position (or direction), normal, distance, object,
/// view-dependent.
type CentreHit = (Vec3, Vec3, f32, i32, bool);

/// What the ray through pixel (x, y)'s centre sees, the camera's `pose` at `time` given.
#[inline]
fn centre_hit(scene: &RenderScene, pose: (Mat3, Vec3), time: f32, x: usize, y: usize) -> CentreHit {
    let ray = camera_ray_posed(scene, pose, x as f64, y as f64, time);
    match scene.intersect(&ray, f32::INFINITY) {
        None => (ray.d, Vec3::ZERO, f32::INFINITY, NO_SURFACE, false),
        Some((t, prim)) => {
            let hit = scene.surface(&ray, t, prim);
            let m = scene.material(hit.material);
            let n = if hit.ng.dot(ray.d) > 0.0 { -hit.ng } else { hit.ng };
            let view = m.has_glossy() || m.is_delta() || m.is_transmissive();
            (hit.p, n, t, hit.object, view)
        }
    }
}

/// Traces one ray through each pixel's centre at the middle of the exposure.
pub fn surfaces(scene: &RenderScene, threads: Option<usize>) -> Result<Surfaces, RenderError> {
    let (w, h) = (scene.camera.width as usize, scene.camera.height as usize);
    let time = mid_time(scene);
    let pose = camera_pose(scene, time);
    let rows: Vec<Vec<CentreHit>> = in_pool(threads, || {
        (0..h)
            .into_par_iter()
            .map(|y| (0..w).map(|x| centre_hit(scene, pose, time, x, y)).collect())
            .collect()
    })?;
    let mut s = Surfaces {
        camera: camera_at(scene, time),
        position: Vec::with_capacity(w * h),
        normal: Vec::with_capacity(w * h),
        distance: Vec::with_capacity(w * h),
        object: Vec::with_capacity(w * h),
        view_dependent: Vec::with_capacity(w * h),
    };
    for (p, n, t, o, v) in rows.into_iter().flatten() {
        s.position.push(p);
        s.normal.push(n);
        s.distance.push(t);
        s.object.push(o);
        s.view_dependent.push(v);
    }
    Ok(s)
}

/// The surfaces `local` (a differential render's local scene, the full scene without its
/// synthetic objects) shows at the pixel centres, from the full scene's `full`: the pixels
/// `cast` selects are traced again in `local`, the others keep `full`'s surface (where the
/// full scene shows no synthetic object the two agree).
pub fn local_surfaces(
    local: &RenderScene,
    full: &Surfaces,
    cast: &[bool],
    threads: Option<usize>,
) -> Result<Surfaces, RenderError> {
    let w = local.camera.width as usize;
    let time = mid_time(local);
    let pose = camera_pose(local, time);
    let picked: Vec<usize> = (0..cast.len()).filter(|&i| cast[i]).collect();
    let hits: Vec<CentreHit> = in_pool(threads, || {
        picked.par_iter().map(|&i| centre_hit(local, pose, time, i % w, i / w)).collect()
    })?;
    let mut s = full.clone();
    for (&i, (p, n, t, o, v)) in picked.iter().zip(hits) {
        s.position[i] = p;
        s.normal[i] = n;
        s.distance[i] = t;
        s.object[i] = o;
        s.view_dependent[i] = v;
    }
    Ok(s)
}

/// How many rays the influence estimate traces per pixel.
#[derive(Clone, Copy, Debug)]
pub struct InfluenceOptions {
    /// Camera rays through each pixel's centre over the exposure, from its start to its end
    /// (where the moving objects are seen; at least 2).
    pub camera_rays: u32,
    /// Light directions (shadows): one set for the frame, drawn as next-event estimation
    /// draws them, so the estimate is smooth from pixel to pixel.
    pub light_samples: u32,
    /// Cosine-distributed directions about each normal (reflections and sky occlusion).
    pub hemisphere_samples: u32,
    /// Seed of the estimate's streams (the render's seed).
    pub seed: u64,
    /// Frame number (selects the streams of a video frame).
    pub frame: u32,
}

impl Default for InfluenceOptions {
    /// 64 light and 64 hemisphere directions: on `demo --video` (640 px, 24 frames, K = 4,
    /// 2026-12-21) they render the same 4.8 % of the in-between frames' pixels as 128 each, at
    /// a final-vs-truth error of 0.00957 against 0.00956.
    fn default() -> Self {
        Self { camera_rays: 2, light_samples: 64, hemisphere_samples: 64, seed: 0, frame: 0 }
    }
}

/// Shadows and reflections are estimated once per block, about this many blocks across.
const BLOCKS_ACROSS: usize = 80;

/// Times over the shutter at which the moving objects' bounds are taken.
const BOUND_TIMES: usize = 5;

/// A bounding sphere per moving shape over the exposure (centre, radius): rays that miss
/// them all are not traced.
fn moving_bounds(scene: &RenderScene, moving: &[bool]) -> Vec<(Vec3, f32)> {
    let moves = |object: i32| object >= 0 && moving.get(object as usize).copied().unwrap_or(false);
    let times: Vec<f32> =
        (0..BOUND_TIMES).map(|k| scene.time0 + scene.shutter * k as f32 / (BOUND_TIMES - 1) as f32).collect();
    let sphere_of = |points: &mut dyn Iterator<Item = Vec3>| -> Option<(Vec3, f32)> {
        let (mut lo, mut hi) = (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY));
        for p in points {
            lo = lo.min(p);
            hi = hi.max(p);
        }
        (lo.x <= hi.x).then(|| ((lo + hi) * 0.5, (hi - lo).length() * 0.5 * (1.0 + 1e-4) + 1e-5))
    };
    let mut out = Vec::new();
    for m in scene.meshes.iter().filter(|m| moves(m.object)) {
        let mut points: Box<dyn Iterator<Item = Vec3>> = match (&m.motion, &m.deform) {
            (Some(motion), _) => Box::new(times.iter().flat_map(move |&t| {
                let srt = motion.at(t);
                m.positions.iter().map(move |&p| srt.point(p))
            })),
            (None, Some(d)) => Box::new(m.positions.iter().chain(&d.positions_end).copied()),
            (None, None) => Box::new(m.positions.iter().copied()),
        };
        out.extend(sphere_of(&mut points));
    }
    for sp in scene.spheres.iter().filter(|s| moves(s.object)) {
        let mut points = times.iter().flat_map(|&t| {
            let (c, r) = sp.at(t);
            [c - Vec3::splat(r), c + Vec3::splat(r)]
        });
        out.extend(sphere_of(&mut points));
    }
    out
}

/// Whether the ray from `o` along unit `d` (up to `t_max`) passes through any of `bounds`.
#[inline]
fn meets_bounds(bounds: &[(Vec3, f32)], o: Vec3, d: Vec3, t_max: f32) -> bool {
    bounds.iter().any(|&(c, r)| {
        let oc = c - o;
        let along = oc.dot(d);
        let off2 = oc.length_squared() - along * along;
        off2 <= r * r && along + r >= 0.0 && along - r <= t_max
    })
}

/// For each pixel, an estimate of the share of its radiance that the moving objects (the
/// objects of `scene` that `moving` marks, by object index) change: 1 where a camera ray over the pixel and
/// the exposure meets one before the surface `at` records; elsewhere (once per block of about
/// 1/80 of the width) the larger of the share
/// of the light (from `lights`' lights, in directions drawn once for the frame as next-event
/// estimation draws them) they block at the pixel's surface and the cosine-weighted share of
/// its hemisphere they cover (what they reflect onto it and the sky they hide). Surfaces are
/// taken as diffuse (a view-dependent one is rendered anyway); a ray counts when it meets a
/// moving object and escapes past it (what a standing surface stops changes little). Only rays that pass through a
/// moving object's bounding sphere over the exposure are traced. `None` when cancelled.
pub fn moving_influence(
    lights: &RenderScene,
    moving: &[bool],
    at: &Surfaces,
    opts: &InfluenceOptions,
    threads: Option<usize>,
    cancel: Option<&AtomicBool>,
) -> Result<Option<Vec<f32>>, RenderError> {
    let (w, h) = (lights.camera.width as usize, lights.camera.height as usize);
    let bounds = moving_bounds(lights, moving);
    if bounds.is_empty() {
        return Ok(Some(vec![0.0; w * h]));
    }
    // The frame's light directions with their weights L / pdf (the cosine is per pixel),
    // and its cosine-distributed directions about +Z, each with a time in the shutter.
    let stream = PixelSampler::new(opts.seed.wrapping_add(INFLUENCE_SEED), 0, 0, opts.frame);
    let lights_set: Vec<(Vec3, f32, f32)> = (0..opts.light_samples)
        .filter_map(|i| {
            let u = stream.sample(i).next_4d();
            // Lights at infinity (the environment, distant lights) are the same direction
            // from every point; an area light's share is left to the hemisphere's.
            let (ls, _) = lights.sample_light(Vec3::ZERO, None, u)?;
            if ls.dist.is_finite() {
                return None;
            }
            let radiance = match (ls.env_st, &lights.env) {
                (Some(st), Some(EnvLight::Map(m))) => m.radiance_at(st),
                _ => ls.radiance,
            };
            let c = inlay_core::color::luminance(radiance) / ls.pdf;
            (c.is_finite() && c > 0.0).then_some((ls.dir, c, lights.time0 + lights.shutter * u[3]))
        })
        .collect();
    let hemi_set: Vec<(Vec3, f32)> = (0..opts.hemisphere_samples)
        .map(|i| {
            let u = stream.sample(opts.light_samples + i).next_4d();
            (cosine_hemisphere(Vec2::new(u[0], u[1])), lights.time0 + lights.shutter * u[3])
        })
        .collect();
    let n = opts.camera_rays.max(2);
    let camera = (0..n)
        .map(|k| {
            let time = lights.time0 + lights.shutter * k as f32 / (n - 1) as f32;
            (camera_pose(lights, time), time)
        })
        .collect();
    let sets = Sets { bounds, moving, lights: lights_set, hemisphere: hemi_set, camera };
    // Shadows and reflections vary slowly: they are estimated at the surface of each
    // block's first pixel (about BLOCKS_ACROSS blocks across the image), where the moving
    // objects are seen at every pixel.
    let coarse = (w / BLOCKS_ACROSS).clamp(1, 16);
    let (bw, bh) = (w.div_ceil(coarse), h.div_ceil(coarse));
    let rows: Vec<Option<Vec<f32>>> = in_pool(threads, || {
        (0..bh)
            .into_par_iter()
            .map(|by| {
                if cancel.is_some_and(|c| c.load(Ordering::Relaxed)) {
                    return None;
                }
                Some(
                    (0..bw)
                        .map(|bx| lit_influence(lights, at, &sets, (by * coarse) * w + bx * coarse))
                        .collect(),
                )
            })
            .collect()
    })?;
    let mut lit = Vec::with_capacity(bw * bh);
    for r in rows {
        let Some(r) = r else { return Ok(None) };
        lit.extend(r);
    }
    let out: Vec<f32> = in_pool(threads, || {
        (0..w * h)
            .into_par_iter()
            .map(|i| {
                let (x, y) = (i % w, i / w);
                if seen(lights, at, &sets, x, y) {
                    1.0
                } else if at.hit(i) {
                    lit[(y / coarse) * bw + x / coarse]
                } else {
                    0.0
                }
            })
            .collect()
    })?;
    Ok(Some(out))
}

/// The frame's shared sets of [`moving_influence`].
struct Sets<'a> {
    bounds: Vec<(Vec3, f32)>,
    /// Which objects move, by index.
    moving: &'a [bool],
    /// Direction, L / pdf (luminance), time.
    lights: Vec<(Vec3, f32, f32)>,
    /// Direction about +Z, time.
    hemisphere: Vec<(Vec3, f32)>,
    /// The camera's pose at each time of [`seen`]'s rays over the exposure.
    camera: Vec<((Mat3, Vec3), f32)>,
}

/// Whether a moving object is seen in pixel (x, y): at its centre in the middle of the
/// exposure (the surfaces pass), or by the centre's rays at the exposure's start and end that
/// meet one before the surface the centre sees (the caller grows the set by a pixel for what
/// covers the pixel's edge).
fn seen(lights: &RenderScene, at: &Surfaces, sets: &Sets, x: usize, y: usize) -> bool {
    let i = y * lights.camera.width as usize + x;
    if moves(sets, at.object[i]) {
        return true;
    }
    let t_seen = at.distance[i] * 1.02;
    sets.camera.iter().any(|&(pose, time)| {
        let ray = camera_ray_posed(lights, pose, x as f64, y as f64, time);
        meets_bounds(&sets.bounds, ray.o, ray.d, t_seen) && meets_moving(lights, sets, &ray, t_seen)
    })
}

/// Whether the first thing `ray` meets before `t_max` is a moving object (one behind a
/// standing surface is hidden by it).
#[inline]
fn meets_moving(scene: &RenderScene, sets: &Sets, ray: &Ray, t_max: f32) -> bool {
    scene.intersect(ray, t_max).is_some_and(|(t, prim)| moves(sets, scene.surface(ray, t, prim).object))
}

fn moves(sets: &Sets, object: i32) -> bool {
    object >= 0 && sets.moving.get(object as usize).copied().unwrap_or(false)
}

/// Most moving surfaces a ray is followed through.
const MAX_CROSSINGS: usize = 8;

/// Whether the moving objects change what `ray` brings back from the lights at infinity: it
/// meets one, and past them it escapes (a ray a standing surface stops is stopped with or
/// without them: a cloth lying on a box hides nothing the box does not).
fn escapes_past_moving(scene: &RenderScene, sets: &Sets, ray: &Ray) -> bool {
    let mut r = *ray;
    let mut met = false;
    for _ in 0..MAX_CROSSINGS {
        let Some((t, prim)) = scene.intersect(&r, f32::INFINITY) else { return met };
        let hit = scene.surface(&r, t, prim);
        if !moves(sets, hit.object) {
            return false;
        }
        met = true;
        let eps = scene.epsilon(hit.p);
        r.o = hit.p + r.d * eps * 4.0;
    }
    met
}

/// The share of the light at pixel `i`'s surface that the moving objects block, or of its
/// hemisphere they cover, whichever is larger (0 for the environment).
fn lit_influence(lights: &RenderScene, at: &Surfaces, sets: &Sets, i: usize) -> f32 {
    if !at.hit(i) {
        return 0.0;
    }
    let (p, n) = (at.position[i], at.normal[i]);
    let origin = p + n * lights.epsilon(p);
    // Shadows: the share of the light's contribution that the moving objects block.
    let (mut total, mut blocked) = (0.0f32, 0.0f32);
    for &(d, c, time) in &sets.lights {
        let cos = n.dot(d);
        if cos <= 0.0 {
            continue;
        }
        total += c * cos;
        let ray = Ray { o: origin, d, time };
        if meets_bounds(&sets.bounds, origin, d, f32::INFINITY) && escapes_past_moving(lights, sets, &ray) {
            blocked += c * cos;
        }
    }
    let shadow = if total > 0.0 { blocked / total } else { 0.0 };
    // Reflections and sky occlusion: the cosine-weighted share of the hemisphere they cover.
    let frame = Frame::from_normal(n);
    let covered = sets
        .hemisphere
        .iter()
        .filter(|&&(local, time)| {
            let d = frame.to_world(local);
            meets_bounds(&sets.bounds, origin, d, f32::INFINITY)
                && escapes_past_moving(lights, sets, &Ray { o: origin, d, time })
        })
        .count();
    let hemisphere = covered as f32 / sets.hemisphere.len().max(1) as f32;
    shadow.max(hemisphere)
}
