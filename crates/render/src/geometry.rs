//! The render-ready scene: a BVH over every mesh triangle, analytic spheres, the ground
//! square, materials, textures and lights, with closest-hit and occlusion queries.

use std::sync::Arc;

use glam::{Mat3, Vec2, Vec3};
use inlay_core::{Image, PinholeCamera, Rgb};

use crate::bsdf::Material;
use crate::bvh::{Aabb, Bvh};
use crate::envlight::EnvLight;
use crate::lights::{AreaLights, DistantLight, EmitterGeometry};
use crate::math::Ray;
use crate::motion::{CameraMotion, MotionTable};
use crate::prim::Prim;

/// Object index reported for the ground plane and for proxies of real objects: the local
/// scene, which the object mask does not count.
pub const GROUND_OBJECT: i32 = -1;

#[derive(Clone, Debug)]
pub(crate) struct MeshGeom {
    /// The lists of the loaded mesh where they are its own (shared, not copied).
    pub positions: Arc<Vec<Vec3>>,
    pub normals: Option<Arc<Vec<Vec3>>>,
    pub uvs: Option<Arc<Vec<Vec2>>>,
    pub indices: Arc<Vec<[u32; 3]>>,
    pub material: u32,
    pub object: i32,
    pub texture: Option<Arc<Image<Rgb>>>,
    /// The transform over the shutter when the mesh moves (its positions are then in object
    /// space and its triangles in an instance's own BVH).
    pub motion: Option<Arc<MotionTable>>,
    /// Where the vertices are one frame later when the mesh deforms under motion blur (its
    /// triangles are then in a deforming instance's BVH, interpolated per ray time).
    pub deform: Option<Arc<DeformGeom>>,
}

impl MeshGeom {
    /// Ray hit `(t, b1, b2)` on triangle `tri` of a deforming mesh at the ray's time.
    #[inline]
    fn deformed_hit(&self, tri: u32, ray: &Ray, t_max: f32) -> Option<(f32, f32, f32)> {
        let d = self.deform.as_ref()?;
        let s = d.s(ray.time);
        let [a, b, c] = self.indices[tri as usize]
            .map(|i| self.positions[i as usize].lerp(d.positions_end[i as usize], s));
        Bvh::intersect_tri(&crate::bvh::TriAccel::new(a, b, c), ray, t_max)
    }
}

/// A deforming mesh's vertices at the end of its interval: position = lerp(start, end, s),
/// s = (t − t0)·inv_span.
#[derive(Clone, Debug)]
pub(crate) struct DeformGeom {
    pub t0: f32,
    pub inv_span: f32,
    pub positions_end: Vec<Vec3>,
    pub normals_end: Option<Vec<Vec3>>,
}

impl DeformGeom {
    #[inline]
    pub(crate) fn s(&self, t: f32) -> f32 {
        ((t - self.t0) * self.inv_span).clamp(0.0, 1.0)
    }
}

#[derive(Clone, Debug)]
pub(crate) struct SphereGeom {
    pub center: Vec3,
    pub radius: f32,
    pub material: u32,
    pub object: i32,
    /// The transform over the shutter when the sphere moves (`center`, `radius` are then in
    /// object space; the scale is uniform).
    pub motion: Option<Arc<MotionTable>>,
}

impl SphereGeom {
    /// Centre and radius at time `t`.
    #[inline]
    pub fn at(&self, t: f32) -> (Vec3, f32) {
        match &self.motion {
            None => (self.center, self.radius),
            Some(m) => {
                let x = m.at(t);
                (x.point(self.center), self.radius * x.scale.x)
            }
        }
    }
}

/// The pinhole's `K⁻¹` in f32: normalised coordinates `y = (v − cy)/fy`,
/// `x = (u − cx − skew·y)/fx`.
#[derive(Clone, Copy, Debug)]
pub(crate) struct PixelToCamera {
    pub inv_fx: f32,
    pub inv_fy: f32,
    pub cx: f32,
    pub cy: f32,
    pub skew: f32,
}

impl PixelToCamera {
    pub(crate) fn of(camera: &PinholeCamera) -> Self {
        let k = &camera.k;
        Self {
            inv_fx: (1.0 / k[0][0]) as f32,
            inv_fy: (1.0 / k[1][1]) as f32,
            cx: k[0][2] as f32,
            cy: k[1][2] as f32,
            skew: k[0][1] as f32,
        }
    }
}

/// A moving mesh: its triangles in object space under their own BVH, placed per ray time.
#[derive(Clone, Debug)]
pub(crate) struct Instance {
    pub mesh: u32,
    pub bvh: Bvh,
    /// World bounds over the whole shutter interval.
    pub bounds: Aabb,
}

#[derive(Clone, Debug)]
pub(crate) struct GroundGeom {
    pub z: f32,
    pub half: f32,
    pub material: u32,
    pub texture: Option<Arc<Image<Rgb>>>,
}

/// The local geometry at a hit.
#[derive(Clone, Copy, Debug)]
pub struct SurfaceHit {
    /// Ray parameter of the hit.
    pub t: f32,
    /// Position.
    pub p: Vec3,
    /// Geometric normal, as stored (not flipped towards the ray).
    pub ng: Vec3,
    /// Shading normal, on the same side as `ng`.
    pub ns: Vec3,
    /// Texture coordinates.
    pub uv: Vec2,
    /// Material index.
    pub material: u32,
    /// Scene object index (−1 for the ground).
    pub object: i32,
    pub(crate) prim: Prim,
}

/// Which scene parts take part in a render (differential rendering renders the same scene
/// with and without the synthetic objects).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Visibility {
    /// Everything.
    All,
    /// The local scene only: the ground and the proxies of real objects, no synthetic objects.
    LocalOnly,
}

/// A scene ready for the path tracer.
#[derive(Clone, Debug)]
pub struct RenderScene {
    /// The camera (ideal pinhole).
    pub camera: PinholeCamera,
    pub(crate) camera_world_from_camera: Mat3,
    pub(crate) camera_center: Vec3,
    pub(crate) bvh: Bvh,
    /// The static meshes in the BVH's triangle numbering: `(first triangle, mesh)`, in order.
    pub(crate) static_meshes: Vec<(u32, u32)>,
    pub(crate) instances: Vec<Instance>,
    pub(crate) deforming: Vec<Instance>,
    /// Start of the exposure (frame units) and its length (0: no motion blur).
    pub(crate) time0: f32,
    pub(crate) shutter: f32,
    pub(crate) camera_motion: Option<CameraMotion>,
    pub(crate) pixel_to_camera: PixelToCamera,
    pub(crate) meshes: Vec<MeshGeom>,
    pub(crate) spheres: Vec<SphereGeom>,
    pub(crate) ground: Option<GroundGeom>,
    pub(crate) materials: Vec<Material>,
    /// Per material: true when back faces absorb (one-sided, Mitsuba's default).
    pub(crate) one_sided: Vec<bool>,
    /// Per material: true for a proxy seen in the plate's colours (`"appearance": "plate"`).
    pub(crate) plate_seen: Vec<bool>,
    /// The plate that lights those proxies ([`crate::plate`]); None: they keep their material.
    pub(crate) plate: Option<std::sync::Arc<crate::plate::PlateLookup>>,
    pub(crate) env: Option<EnvLight>,
    pub(crate) area_lights: AreaLights,
    pub(crate) distant: Vec<DistantLight>,
    /// Continuations traced from each path's first scattering vertex (`render.split`; None:
    /// chosen per block, see [`crate::split`]).
    pub(crate) split: Option<u32>,
    /// Longest path in segments (Mitsuba's meaning).
    pub max_depth: u32,
    pub(crate) scale: f32,
}

/// The `(first triangle, mesh)` of the static mesh that holds triangle `g` of the BVH's
/// numbering (`static_meshes` in order, the first starting at 0).
#[inline(always)]
pub(crate) fn static_mesh_of(static_meshes: &[(u32, u32)], g: u32) -> (u32, u32) {
    static_meshes[static_meshes.partition_point(|&(first, _)| first <= g) - 1]
}

/// The two scenes of a differential render (Debevec 1998): the full scene and the local scene
/// alone, built so that a path that never meets a synthetic object is traced identically in
/// both (the same ray offsets, the same light choices).
#[derive(Clone, Debug)]
pub struct DifferentialScene {
    /// The local scene with the synthetic objects.
    pub full: RenderScene,
    /// The local scene alone (ground and proxies).
    pub local: RenderScene,
    /// True when the two scenes' lights differ (a synthetic emitter): then every path is traced
    /// in both.
    pub(crate) retrace_all: bool,
}

impl RenderScene {
    /// The environment light, if any.
    pub fn environment(&self) -> Option<&EnvLight> {
        self.env.as_ref()
    }

    /// Ray offset that avoids self-intersection at `p`.
    #[inline]
    pub(crate) fn epsilon(&self, p: Vec3) -> f32 {
        1e-4 * (self.scale.min(10.0) + p.abs().max_element() * 0.1)
    }

    /// The closest hit along `ray` before `t_max`.
    #[inline(always)]
    pub(crate) fn intersect(&self, ray: &Ray, t_max: f32) -> Option<(f32, Prim)> {
        let mut best: Option<(f32, Prim)> = None;
        let mut t_max = t_max;
        if let Some(h) = self.bvh.intersect(ray, t_max) {
            let (first, mesh) = static_mesh_of(&self.static_meshes, h.prim);
            t_max = h.t;
            best = Some((h.t, Prim::Triangle { mesh, tri: h.prim - first, b1: h.b1, b2: h.b2 }));
        }
        for inst in &self.instances {
            if !inst.bounds.hit(ray, t_max) {
                continue;
            }
            let Some(motion) = &self.meshes[inst.mesh as usize].motion else { continue };
            let local = motion.at(ray.time).ray_to_object(ray);
            if let Some(h) = inst.bvh.intersect(&local, t_max) {
                t_max = h.t;
                best = Some((h.t, Prim::Triangle { mesh: inst.mesh, tri: h.prim, b1: h.b1, b2: h.b2 }));
            }
        }
        for inst in &self.deforming {
            if !inst.bounds.hit(ray, t_max) {
                continue;
            }
            let m = &self.meshes[inst.mesh as usize];
            if let Some(h) = inst.bvh.intersect_prims(ray, t_max, |tri, tm| m.deformed_hit(tri, ray, tm)) {
                t_max = h.t;
                best = Some((h.t, Prim::Triangle { mesh: inst.mesh, tri: h.prim, b1: h.b1, b2: h.b2 }));
            }
        }
        for (i, s) in self.spheres.iter().enumerate() {
            let (c, r) = s.at(ray.time);
            if let Some(t) = intersect_sphere(c, r, ray, t_max) {
                t_max = t;
                best = Some((t, Prim::Sphere(i as u32)));
            }
        }
        if let Some(g) = &self.ground {
            if let Some(t) = intersect_ground(g, ray, t_max) {
                best = Some((t, Prim::Ground));
            }
        }
        best
    }

    /// True when something blocks `ray` before `t_max`.
    #[inline(always)]
    pub(crate) fn occluded(&self, ray: &Ray, t_max: f32) -> bool {
        if let Some(g) = &self.ground {
            if intersect_ground(g, ray, t_max).is_some() {
                return true;
            }
        }
        if self.spheres.iter().any(|s| {
            let (c, r) = s.at(ray.time);
            intersect_sphere(c, r, ray, t_max).is_some()
        }) {
            return true;
        }
        if self.bvh.occluded(ray, t_max) {
            return true;
        }
        if self.deforming.iter().any(|inst| {
            let m = &self.meshes[inst.mesh as usize];
            inst.bounds.hit(ray, t_max)
                && inst.bvh.occluded_prims(ray, t_max, |tri, tm| m.deformed_hit(tri, ray, tm))
        }) {
            return true;
        }
        self.instances.iter().any(|inst| {
            inst.bounds.hit(ray, t_max)
                && self.meshes[inst.mesh as usize]
                    .motion
                    .as_ref()
                    .is_some_and(|m| inst.bvh.occluded(&m.at(ray.time).ray_to_object(ray), t_max))
        })
    }

    /// Local geometry at a hit.
    #[inline(always)]
    pub(crate) fn surface(&self, ray: &Ray, t: f32, prim: Prim) -> SurfaceHit {
        match prim {
            Prim::Triangle { mesh, tri, b1, b2 } => {
                let m = &self.meshes[mesh as usize];
                let idx = m.indices[tri as usize];
                let [p0, p1, p2] = match &m.deform {
                    None => idx.map(|i| m.positions[i as usize]),
                    Some(d) => {
                        let s = d.s(ray.time);
                        idx.map(|i| m.positions[i as usize].lerp(d.positions_end[i as usize], s))
                    }
                };
                let b0 = 1.0 - b1 - b2;
                let p = p0 * b0 + p1 * b1 + p2 * b2;
                let ng = (p1 - p0).cross(p2 - p0).normalize_or_zero();
                let ns = match &m.normals {
                    Some(n) => {
                        let v = n[idx[0] as usize] * b0 + n[idx[1] as usize] * b1 + n[idx[2] as usize] * b2;
                        let v = match m.deform.as_ref().and_then(|d| d.normals_end.as_ref().map(|e| (d, e))) {
                            None => v,
                            Some((d, e)) => v.lerp(
                                e[idx[0] as usize] * b0 + e[idx[1] as usize] * b1 + e[idx[2] as usize] * b2,
                                d.s(ray.time),
                            ),
                        };
                        // Where the file's normals oppose the winding, the normals win and the
                        // geometric normal is flipped to their side below.
                        let v = v.normalize_or_zero();
                        if v == Vec3::ZERO {
                            ng
                        } else {
                            v
                        }
                    }
                    None => ng,
                };
                // Keep the geometric normal on the shading normal's side.
                let ng = if ns.dot(ng) < 0.0 { -ng } else { ng };
                let uv = match &m.uvs {
                    Some(uv) => {
                        uv[idx[0] as usize] * b0 + uv[idx[1] as usize] * b1 + uv[idx[2] as usize] * b2
                    }
                    None => Vec2::new(b1, b2),
                };
                let (p, ng, ns) = match &m.motion {
                    None => (p, ng, ns),
                    Some(motion) => {
                        let x = motion.at(ray.time);
                        (x.point(p), x.normal(ng), x.normal(ns))
                    }
                };
                SurfaceHit { t, p, ng, ns, uv, material: m.material, object: m.object, prim }
            }
            Prim::Sphere(i) => {
                let s = &self.spheres[i as usize];
                let (center, radius) = s.at(ray.time);
                let p = ray.o + ray.d * t;
                let n = (p - center).normalize();
                let p = center + n * radius;
                let uv = Vec2::new(
                    0.5 + n.y.atan2(n.x) / std::f32::consts::TAU,
                    1.0 - n.z.clamp(-1.0, 1.0).acos() / std::f32::consts::PI,
                );
                SurfaceHit { t, p, ng: n, ns: n, uv, material: s.material, object: s.object, prim }
            }
            Prim::Ground => {
                let g = self.ground.as_ref().expect("ground hit without ground");
                let mut p = ray.o + ray.d * t;
                p.z = g.z;
                let uv = Vec2::new((p.x + g.half) / (2.0 * g.half), (p.y + g.half) / (2.0 * g.half));
                SurfaceHit {
                    t,
                    p,
                    ng: Vec3::Z,
                    ns: Vec3::Z,
                    uv,
                    material: g.material,
                    object: GROUND_OBJECT,
                    prim,
                }
            }
        }
    }

    /// The albedo at a hit (texture or constant).
    #[inline]
    pub(crate) fn albedo(&self, hit: &SurfaceHit) -> Vec3 {
        let tex = match hit.prim {
            Prim::Triangle { mesh, .. } => self.meshes[mesh as usize].texture.as_deref(),
            Prim::Ground => self.ground.as_ref().and_then(|g| g.texture.as_deref()),
            Prim::Sphere(_) => None,
        };
        match tex {
            Some(img) => sample_texture(img, hit.uv),
            None => self.materials[hit.material as usize].albedo(),
        }
    }

    pub(crate) fn material(&self, i: u32) -> &Material {
        &self.materials[i as usize]
    }
}

impl EmitterGeometry for RenderScene {
    fn mesh_count(&self) -> usize {
        self.meshes.len()
    }
    fn sphere_count(&self) -> usize {
        self.spheres.len()
    }
    fn triangle(&self, mesh: u32, tri: u32) -> ([Vec3; 3], u32) {
        let m = &self.meshes[mesh as usize];
        (m.indices[tri as usize].map(|k| m.positions[k as usize]), m.material)
    }
    fn sphere(&self, s: u32) -> (Vec3, f32, u32) {
        let sp = &self.spheres[s as usize];
        (sp.center, sp.radius, sp.material)
    }
    fn emission(&self, m: u32) -> Vec3 {
        self.material(m).emission()
    }
}

/// Bilinear texture lookup with wrapping; v = 0 is the bottom row (OBJ/glTF after loading).
#[inline]
pub(crate) fn sample_texture(img: &Image<Rgb>, uv: Vec2) -> Vec3 {
    let u = uv.x - uv.x.floor();
    let v = uv.y - uv.y.floor();
    let x = u * img.width as f32 - 0.5;
    let y = (1.0 - v) * img.height as f32 - 0.5;
    let x0f = x.floor();
    let y0f = y.floor();
    let (fx, fy) = (x - x0f, y - y0f);
    let wrap = |a: f32, n: usize| (a as isize).rem_euclid(n as isize) as usize;
    let (x0, x1) = (wrap(x0f, img.width), wrap(x0f + 1.0, img.width));
    let (y0, y1) = (wrap(y0f, img.height), wrap(y0f + 1.0, img.height));
    let a = *img.get(x0, y0) * (1.0 - fx) + *img.get(x1, y0) * fx;
    let b = *img.get(x0, y1) * (1.0 - fx) + *img.get(x1, y1) * fx;
    a * (1.0 - fy) + b * fy
}

/// Ray–sphere intersection (the numerically careful form of Hearn & Baker via PBR §6.2).
#[inline]
pub(crate) fn intersect_sphere(c: Vec3, r: f32, ray: &Ray, t_max: f32) -> Option<f32> {
    let oc = ray.o - c;
    let a = ray.d.length_squared();
    let b = oc.dot(ray.d);
    // Discriminant from the perpendicular distance, more robust than b² − ac.
    let perp = oc - ray.d * (b / a);
    let disc = r * r - perp.length_squared();
    if disc < 0.0 {
        return None;
    }
    let q = -b - b.signum() * (a * disc).sqrt();
    let (t0, t1) = {
        let x = q / a;
        let y = if q != 0.0 { (oc.length_squared() - r * r) / q } else { x };
        if x < y {
            (x, y)
        } else {
            (y, x)
        }
    };
    let eps = 1e-5 * r.max(1e-3);
    if t0 > eps && t0 < t_max {
        Some(t0)
    } else if t1 > eps && t1 < t_max {
        Some(t1)
    } else {
        None
    }
}

#[inline]
fn intersect_ground(g: &GroundGeom, ray: &Ray, t_max: f32) -> Option<f32> {
    if ray.d.z == 0.0 {
        return None;
    }
    let t = (g.z - ray.o.z) / ray.d.z;
    if !(t > 0.0 && t < t_max) {
        return None;
    }
    let p = ray.o + ray.d * t;
    (p.x.abs() <= g.half && p.y.abs() <= g.half).then_some(t)
}
