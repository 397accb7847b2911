//! The render-ready scene: a BVH over every mesh triangle, analytic spheres, the ground
//! square, materials, textures and lights, with closest-hit and occlusion queries.

use std::sync::Arc;

use glam::{Mat3, Vec2, Vec3};
use inlay_core::{Image, PinholeCamera, Rgb};
use inlay_scene::{EnvironmentSource, LightSpec, LoadedScene, MaterialSpec};

use crate::bsdf::Material;
use crate::bvh::Bvh;
use crate::envlight::{EnvLight, MapLight};
use crate::lights::{AreaLights, DistantLight, EmitterRef};
use crate::math::Ray;

/// Object index reported for the ground plane and for proxies of real objects: the local
/// scene, which the object mask does not count.
pub const GROUND_OBJECT: i32 = -1;

#[derive(Clone, Debug)]
pub(crate) struct MeshGeom {
    pub positions: Vec<Vec3>,
    pub normals: Option<Vec<Vec3>>,
    pub uvs: Option<Vec<Vec2>>,
    pub indices: Vec<[u32; 3]>,
    pub material: u32,
    pub object: i32,
    pub texture: Option<Arc<Image<Rgb>>>,
}

#[derive(Clone, Debug)]
pub(crate) struct SphereGeom {
    pub center: Vec3,
    pub radius: f32,
    pub material: u32,
    pub object: i32,
}

#[derive(Clone, Debug)]
pub(crate) struct GroundGeom {
    pub z: f32,
    pub half: f32,
    pub material: u32,
    pub texture: Option<Arc<Image<Rgb>>>,
}

/// What a ray hit.
#[derive(Clone, Copy, Debug)]
pub(crate) enum Prim {
    Triangle { mesh: u32, tri: u32, b1: f32, b2: f32 },
    Sphere(u32),
    Ground,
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
    pub(crate) tri_refs: Vec<(u32, u32)>,
    pub(crate) meshes: Vec<MeshGeom>,
    pub(crate) spheres: Vec<SphereGeom>,
    pub(crate) ground: Option<GroundGeom>,
    pub(crate) materials: Vec<Material>,
    pub(crate) env: Option<EnvLight>,
    pub(crate) area_lights: AreaLights,
    pub(crate) distant: Vec<DistantLight>,
    /// Longest path in segments (Mitsuba's meaning).
    pub max_depth: u32,
    /// Samples per pixel.
    pub spp: u32,
    /// Seed.
    pub seed: u64,
    pub(crate) scale: f32,
}

/// Vertex normals weighted by the angle each face spans at the vertex (Thürmer & Wüthrich
/// 1998), as Mitsuba computes them for meshes without normals.
pub(crate) fn angle_weighted_normals(positions: &[Vec3], indices: &[[u32; 3]]) -> Vec<Vec3> {
    let mut n = vec![Vec3::ZERO; positions.len()];
    for tri in indices {
        let p = tri.map(|i| positions[i as usize]);
        let face = (p[1] - p[0]).cross(p[2] - p[0]);
        if face.length_squared() == 0.0 {
            continue;
        }
        let face = face.normalize();
        for k in 0..3 {
            let a = (p[(k + 1) % 3] - p[k]).normalize_or_zero();
            let b = (p[(k + 2) % 3] - p[k]).normalize_or_zero();
            let angle = a.dot(b).clamp(-1.0, 1.0).acos();
            n[tri[k] as usize] += face * angle;
        }
    }
    n.iter().map(|v| v.normalize_or_zero()).collect()
}

impl RenderScene {
    /// Builds the render scene from a loaded scene.
    pub fn build(scene: &LoadedScene, visibility: Visibility) -> Self {
        let mut materials = Vec::new();
        let mut meshes = Vec::new();
        let mut spheres = Vec::new();
        let with_objects = visibility == Visibility::All;
        {
            for m in scene.meshes.iter().filter(|m| with_objects || m.proxy) {
                materials.push(Material::from_spec(&m.material, m.texture.as_ref()));
                let normals = if m.face_normals {
                    None
                } else {
                    Some(
                        m.normals.clone().unwrap_or_else(|| angle_weighted_normals(&m.positions, &m.indices)),
                    )
                };
                meshes.push(MeshGeom {
                    positions: m.positions.clone(),
                    normals,
                    uvs: m.uvs.clone(),
                    indices: m.indices.clone(),
                    material: (materials.len() - 1) as u32,
                    object: if m.proxy { GROUND_OBJECT } else { m.object as i32 },
                    texture: m.texture.clone(),
                });
            }
            for s in scene.spheres.iter().filter(|s| with_objects || s.proxy) {
                materials.push(Material::from_spec(&s.material, None));
                spheres.push(SphereGeom {
                    center: s.center,
                    radius: s.radius,
                    material: (materials.len() - 1) as u32,
                    object: if s.proxy { GROUND_OBJECT } else { s.object as i32 },
                });
            }
        }
        let ground = scene.file.ground.as_ref().map(|g| {
            materials
                .push(Material::from_spec(&MaterialSpec::Diffuse { albedo: g.albedo, texture: None }, None));
            GroundGeom {
                z: g.z as f32,
                half: (g.size / 2.0) as f32,
                material: (materials.len() - 1) as u32,
                texture: scene.ground_texture.clone(),
            }
        });
        let mut tris = Vec::new();
        let mut tri_refs = Vec::new();
        for (mi, m) in meshes.iter().enumerate() {
            for (ti, t) in m.indices.iter().enumerate() {
                tris.push(t.map(|i| m.positions[i as usize]));
                tri_refs.push((mi as u32, ti as u32));
            }
        }
        let bvh = Bvh::build(&tris);
        let env = scene.environment.as_ref().map(|src| {
            let spec = scene.environment_spec();
            let (rot, intensity) = spec.map(|e| (e.rotation_deg, e.intensity)).unwrap_or((0.0, 1.0));
            match src {
                EnvironmentSource::Map(img) => EnvLight::Map(MapLight::new(img.clone(), rot, intensity)),
                EnvironmentSource::Constant(c) => EnvLight::Constant(*c * intensity as f32),
            }
        });
        let distant = scene
            .file
            .lights
            .list()
            .iter()
            .map(|l| match l {
                LightSpec::Distant { direction, solid_angle_sr, radiance } => DistantLight::new(
                    glam::DVec3::from_array(*direction).normalize().as_vec3(),
                    *solid_angle_sr as f32,
                    Vec3::from_array(*radiance),
                ),
            })
            .collect();
        let mut emitters = Vec::new();
        for (mi, m) in meshes.iter().enumerate() {
            let le = materials[m.material as usize].emission();
            if le.max_element() > 0.0 {
                for ti in 0..m.indices.len() {
                    emitters.push(EmitterRef::Triangle { mesh: mi as u32, tri: ti as u32 });
                }
            }
        }
        for (si, s) in spheres.iter().enumerate() {
            if materials[s.material as usize].emission().max_element() > 0.0 {
                emitters.push(EmitterRef::Sphere(si as u32));
            }
        }
        let mut bounds = bvh.bounds();
        for s in &spheres {
            bounds.grow(s.center - Vec3::splat(s.radius));
            bounds.grow(s.center + Vec3::splat(s.radius));
        }
        let cam = &scene.camera;
        let camera_center = cam.center_world().as_vec3();
        bounds.grow(camera_center);
        let scale =
            if bounds.min.is_finite() { (bounds.max - bounds.min).max_element().max(1.0) } else { 1.0 };
        let mut rs = RenderScene {
            camera: cam.clone(),
            camera_world_from_camera: cam.camera_from_world_rotation().transpose().as_mat3(),
            camera_center,
            bvh,
            tri_refs,
            meshes,
            spheres,
            ground,
            materials,
            env,
            area_lights: AreaLights::default(),
            distant,
            max_depth: scene.file.render.max_depth,
            spp: scene.file.render.spp,
            seed: scene.file.render.seed,
            scale,
        };
        rs.area_lights = AreaLights::new(&rs, emitters);
        rs
    }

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
    pub(crate) fn intersect(&self, ray: &Ray, t_max: f32) -> Option<(f32, Prim)> {
        let mut best: Option<(f32, Prim)> = None;
        let mut t_max = t_max;
        if let Some(h) = self.bvh.intersect(ray, t_max) {
            let (mesh, tri) = self.tri_refs[h.prim as usize];
            t_max = h.t;
            best = Some((h.t, Prim::Triangle { mesh, tri, b1: h.b1, b2: h.b2 }));
        }
        for (i, s) in self.spheres.iter().enumerate() {
            if let Some(t) = intersect_sphere(s.center, s.radius, ray, t_max) {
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
    pub(crate) fn occluded(&self, ray: &Ray, t_max: f32) -> bool {
        if let Some(g) = &self.ground {
            if intersect_ground(g, ray, t_max).is_some() {
                return true;
            }
        }
        if self.spheres.iter().any(|s| intersect_sphere(s.center, s.radius, ray, t_max).is_some()) {
            return true;
        }
        self.bvh.occluded(ray, t_max)
    }

    /// Local geometry at a hit.
    pub(crate) fn surface(&self, ray: &Ray, t: f32, prim: Prim) -> SurfaceHit {
        match prim {
            Prim::Triangle { mesh, tri, b1, b2 } => {
                let m = &self.meshes[mesh as usize];
                let idx = m.indices[tri as usize];
                let [p0, p1, p2] = idx.map(|i| m.positions[i as usize]);
                let b0 = 1.0 - b1 - b2;
                let p = p0 * b0 + p1 * b1 + p2 * b2;
                let ng = (p1 - p0).cross(p2 - p0).normalize_or_zero();
                let ns = match &m.normals {
                    Some(n) => {
                        let v = n[idx[0] as usize] * b0 + n[idx[1] as usize] * b1 + n[idx[2] as usize] * b2;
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
                SurfaceHit { t, p, ng, ns, uv, material: m.material, object: m.object, prim }
            }
            Prim::Sphere(i) => {
                let s = &self.spheres[i as usize];
                let p = ray.o + ray.d * t;
                let n = (p - s.center).normalize();
                let p = s.center + n * s.radius;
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
