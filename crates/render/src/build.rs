//! Building the render scene from a loaded scene: the shapes with their materials and motion,
//! the acceleration structures, the lights, and the ray-offset scale.

use std::sync::Arc;

use glam::Vec3;
use inlay_scene::{EnvironmentSource, LightSpec, LoadedScene, MaterialSpec, WorldMesh, WorldSphere};

use crate::bsdf::Material;
use crate::bvh::{Aabb, Bvh};
use crate::envlight::{EnvLight, MapLight};
use crate::geometry::{
    static_mesh_of, DeformGeom, DifferentialScene, GroundGeom, Instance, MeshGeom, PixelToCamera,
    RenderScene, SphereGeom, Visibility, GROUND_OBJECT,
};
use crate::lights::{AreaLights, DistantLight, EmitterRef};
use crate::motion::{CameraMotion, MotionTable};

impl DifferentialScene {
    /// Builds both scenes from a loaded scene (frame 0).
    pub fn build(scene: &LoadedScene) -> Self {
        Self::build_frame(scene, 0)
    }

    /// Builds both scenes as they are during frame `frame`'s exposure.
    pub fn build_frame(scene: &LoadedScene, frame: i64) -> Self {
        let full = RenderScene::build_frame(scene, Visibility::All, frame);
        // The environment's tables (up to ~100 MB for a 4K map) are built once for both.
        let mut local = RenderScene::build_with_env(scene, Visibility::LocalOnly, frame, full.env.clone());
        // One ray-offset scale for both, so that shared path prefixes stay bit-identical.
        local.scale = full.scale;
        let retrace_all = full.area_lights.len() != local.area_lights.len();
        Self { full, local, retrace_all }
    }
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

/// The exposure interval a scene is built for, in frame units.
#[derive(Clone, Copy)]
struct Exposure {
    /// Start (the frame number).
    time0: f64,
    /// Length (0: no motion blur).
    shutter: f64,
}

/// The shapes of a render scene with their materials: meshes first, then spheres, then the
/// ground, each material at the index its shape records.
#[derive(Default)]
struct Shapes {
    materials: Vec<Material>,
    one_sided: Vec<bool>,
    plate_seen: Vec<bool>,
    meshes: Vec<MeshGeom>,
    spheres: Vec<SphereGeom>,
    ground: Option<GroundGeom>,
}

impl Shapes {
    /// Adds a material; its index.
    fn material(&mut self, material: Material, two_sided: bool, plate_seen: bool) -> u32 {
        self.materials.push(material);
        self.one_sided.push(!two_sided);
        self.plate_seen.push(plate_seen);
        (self.materials.len() - 1) as u32
    }

    /// The visible shapes of `scene` placed for `exposure`.
    fn of(scene: &LoadedScene, visibility: Visibility, exposure: Exposure) -> Self {
        let mut shapes = Shapes::default();
        let with_objects = visibility == Visibility::All;
        let plate_seen = |object: usize| {
            scene
                .file
                .objects
                .get(object)
                .is_some_and(|o| o.proxy && o.appearance == inlay_scene::Appearance::Plate)
        };
        for m in scene.meshes.iter().filter(|m| with_objects || m.proxy) {
            let material = Material::from_spec(&m.material, m.texture.as_ref());
            let emissive = material.emission().max_element() > 0.0;
            let index = shapes.material(material, m.two_sided, plate_seen(m.object));
            shapes.meshes.push(mesh_geom(m, index, emissive, exposure));
        }
        for s in scene.spheres.iter().filter(|s| with_objects || s.proxy) {
            let material = Material::from_spec(&s.material, None);
            let emissive = material.emission().max_element() > 0.0;
            let index = shapes.material(material, s.two_sided, plate_seen(s.object));
            shapes.spheres.push(sphere_geom(s, index, emissive, exposure));
        }
        shapes.ground = scene.file.ground.as_ref().map(|g| {
            let spec = MaterialSpec::Diffuse { albedo: g.albedo, texture: None };
            let material = shapes.material(Material::from_spec(&spec, None), true, false);
            GroundGeom {
                z: g.z as f32,
                half: (g.size / 2.0) as f32,
                material,
                texture: scene.ground_texture.clone(),
            }
        });
        shapes
    }

    /// The emissive triangles and spheres.
    fn emitters(&self) -> Vec<EmitterRef> {
        let mut emitters = Vec::new();
        for (mi, m) in self.meshes.iter().enumerate() {
            let le = self.materials[m.material as usize].emission();
            if le.max_element() > 0.0 {
                for ti in 0..m.indices.len() {
                    emitters.push(EmitterRef::Triangle { mesh: mi as u32, tri: ti as u32 });
                }
            }
        }
        for (si, s) in self.spheres.iter().enumerate() {
            if self.materials[s.material as usize].emission().max_element() > 0.0 {
                emitters.push(EmitterRef::Sphere(si as u32));
            }
        }
        emitters
    }
}

/// A loaded mesh as the tracer holds it. A moving or deforming emitter stands where it is at
/// the exposure's start (area lights do not blur).
fn mesh_geom(m: &WorldMesh, material: u32, emissive: bool, exposure: Exposure) -> MeshGeom {
    let Exposure { time0, shutter } = exposure;
    let mut positions = m.positions.clone();
    let mut normals_in = m.normals.clone();
    let mut motion = None;
    let deform = match &m.deformation {
        Some(d) if shutter > 0.0 && !emissive && m.motion.is_none() && d.t1 > d.t0 => {
            Some(Arc::new(DeformGeom {
                t0: d.t0 as f32,
                inv_span: (1.0 / (d.t1 - d.t0)) as f32,
                normals_end: if m.face_normals {
                    None
                } else {
                    Some(
                        d.normals_end
                            .clone()
                            .unwrap_or_else(|| angle_weighted_normals(&d.positions_end, &m.indices)),
                    )
                },
                positions_end: d.positions_end.clone(),
            }))
        }
        _ => None,
    };
    if let Some(mo) = &m.motion {
        if shutter > 0.0 && !emissive {
            motion = Some(Arc::new(MotionTable::new(&|t| mo.world_from_object(t), time0, shutter)));
        } else {
            // Placed at the frame's start: world coordinates as for a static mesh.
            let w = mo.world_from_object(time0);
            let nm = glam::DMat3::from_mat4(w).inverse().transpose();
            positions =
                Arc::new(positions.iter().map(|p| w.transform_point3(p.as_dvec3()).as_vec3()).collect());
            normals_in = normals_in.map(|ns| {
                Arc::new(ns.iter().map(|n| (nm * n.as_dvec3()).normalize_or_zero().as_vec3()).collect())
            });
        }
    }
    let normals = if m.face_normals {
        None
    } else {
        Some(normals_in.unwrap_or_else(|| Arc::new(angle_weighted_normals(&positions, &m.indices))))
    };
    MeshGeom {
        positions,
        normals,
        uvs: m.uvs.clone(),
        indices: m.indices.clone(),
        material,
        object: if m.proxy { GROUND_OBJECT } else { m.object as i32 },
        texture: m.texture.clone(),
        motion,
        deform,
    }
}

/// A loaded sphere as the tracer holds it (a moving emitter placed at the exposure's start).
fn sphere_geom(s: &WorldSphere, material: u32, emissive: bool, exposure: Exposure) -> SphereGeom {
    let Exposure { time0, shutter } = exposure;
    let (mut center, mut radius, mut motion) = (s.center, s.radius, None);
    if let Some(mo) = &s.motion {
        if shutter > 0.0 && !emissive {
            motion = Some(Arc::new(MotionTable::new(&|t| mo.world_from_object(t), time0, shutter)));
        } else {
            let (c, r) = mo.sphere_at(time0, s.center.as_dvec3(), s.radius as f64);
            (center, radius) = (c.as_vec3(), r as f32);
        }
    }
    SphereGeom {
        center,
        radius,
        material,
        object: if s.proxy { GROUND_OBJECT } else { s.object as i32 },
        motion,
    }
}

/// The acceleration structures over the meshes: one BVH of the static triangles (numbered
/// mesh after mesh, read from the meshes without a copy), and an instance per moving and per
/// deforming mesh.
struct Accel {
    bvh: Bvh,
    static_meshes: Vec<(u32, u32)>,
    instances: Vec<Instance>,
    deforming: Vec<Instance>,
}

impl Accel {
    fn of(meshes: &[MeshGeom], exposure: Exposure) -> Self {
        let Exposure { time0, shutter } = exposure;
        let mut static_meshes = Vec::new();
        let mut static_count = 0usize;
        let mut instances = Vec::new();
        let mut deforming = Vec::new();
        let triangle = |m: &MeshGeom, i: usize| m.indices[i].map(|v| m.positions[v as usize]);
        for (mi, m) in meshes.iter().enumerate() {
            if let Some(d) = &m.deform {
                // Each triangle's box over the shutter: the vertices at its start and end
                // (linear motion stays inside their hull).
                let s1 = d.s(time0 as f32 + shutter as f32);
                let s0 = d.s(time0 as f32);
                let boxes: Vec<Aabb> = m
                    .indices
                    .iter()
                    .map(|t| {
                        let mut b = Aabb::EMPTY;
                        for &i in t {
                            let (a, e) = (m.positions[i as usize], d.positions_end[i as usize]);
                            b.grow(a.lerp(e, s0));
                            b.grow(a.lerp(e, s1));
                        }
                        b
                    })
                    .collect();
                let bvh = Bvh::build_boxes(&boxes);
                let bounds = bvh.bounds();
                deforming.push(Instance { mesh: mi as u32, bvh, bounds });
                continue;
            }
            match &m.motion {
                None => {
                    static_meshes.push((static_count as u32, mi as u32));
                    static_count += m.indices.len();
                }
                Some(motion) => {
                    let bvh = Bvh::build_with(m.indices.len(), |i| triangle(m, i));
                    let bounds = motion.world_bounds(&bvh.bounds());
                    instances.push(Instance { mesh: mi as u32, bvh, bounds });
                }
            }
        }
        let bvh = Bvh::build_with(static_count, |g| {
            let (first, mesh) = static_mesh_of(&static_meshes, g as u32);
            triangle(&meshes[mesh as usize], g - first as usize)
        });
        Self { bvh, static_meshes, instances, deforming }
    }

    /// The scene's extent (at least 1; 1 when empty) for the ray offsets: every shape and the
    /// camera centre.
    fn ray_offset_scale(&self, spheres: &[SphereGeom], time0: f32, camera_center: Vec3) -> f32 {
        let mut bounds = self.bvh.bounds();
        for s in spheres {
            let (c, r) = s.at(time0);
            bounds.grow(c - Vec3::splat(r));
            bounds.grow(c + Vec3::splat(r));
        }
        for inst in self.instances.iter().chain(&self.deforming) {
            bounds.union(&inst.bounds);
        }
        bounds.grow(camera_center);
        if bounds.min.is_finite() {
            (bounds.max - bounds.min).max_element().max(1.0)
        } else {
            1.0
        }
    }
}

/// The environment light of `scene` (rotated and scaled), if it has one.
fn env_light(scene: &LoadedScene) -> Option<EnvLight> {
    scene.environment.as_ref().map(|src| {
        let spec = scene.environment_spec();
        let (rot, intensity) = spec.map(|e| (e.rotation_deg, e.intensity)).unwrap_or((0.0, 1.0));
        match src {
            EnvironmentSource::Map(img) => {
                EnvLight::Map(Arc::new(MapLight::new(img.clone(), rot, intensity)))
            }
            EnvironmentSource::Constant(c) => EnvLight::Constant(*c * intensity as f32),
        }
    })
}

/// The scene's distant lights.
fn distant_lights(scene: &LoadedScene) -> Vec<DistantLight> {
    scene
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
        .collect()
}

/// The moving camera over the shutter, when the scene has camera keys and the shutter is open.
fn camera_motion(scene: &LoadedScene, shutter: f64) -> Option<CameraMotion> {
    (shutter > 0.0)
        .then(|| {
            CameraMotion::new(
                scene
                    .camera_keys
                    .iter()
                    .map(|(t, c)| {
                        (
                            *t as f32,
                            c.camera_from_world_rotation().transpose().as_mat3(),
                            c.center_world().as_vec3(),
                        )
                    })
                    .collect(),
            )
        })
        .flatten()
}

impl RenderScene {
    /// Builds the render scene from a loaded scene, as it is at frame 0.
    pub fn build(scene: &LoadedScene, visibility: Visibility) -> Self {
        Self::build_frame(scene, visibility, 0)
    }

    /// Builds the render scene as it is during frame `frame`'s exposure, `[frame, frame +
    /// render.shutter)` in frame units (CONVENTIONS.md "Time (video)"): animated objects and
    /// a camera with `camera_keys` move over that interval (motion blur); with no shutter
    /// they stand where they are at the frame's start. Emitters are placed at the frame's
    /// start (area lights do not blur).
    pub fn build_frame(scene: &LoadedScene, visibility: Visibility, frame: i64) -> Self {
        Self::build_with_env(scene, visibility, frame, None)
    }

    /// [`RenderScene::build_frame`] with the environment light already built (shared by the
    /// two scenes of a differential render) or, with `None`, built here.
    fn build_with_env(
        scene: &LoadedScene,
        visibility: Visibility,
        frame: i64,
        env: Option<EnvLight>,
    ) -> Self {
        let exposure = Exposure { time0: frame as f64, shutter: scene.file.render.shutter.max(0.0) };
        let shapes = Shapes::of(scene, visibility, exposure);
        let accel = Accel::of(&shapes.meshes, exposure);
        let emitters = shapes.emitters();
        let cam = &scene.camera;
        let camera_center = cam.center_world().as_vec3();
        let scale = accel.ray_offset_scale(&shapes.spheres, exposure.time0 as f32, camera_center);
        let Accel { bvh, static_meshes, instances, deforming } = accel;
        let mut rs = RenderScene {
            camera: cam.clone(),
            camera_world_from_camera: cam.camera_from_world_rotation().transpose().as_mat3(),
            camera_center,
            bvh,
            static_meshes,
            instances,
            deforming,
            pixel_to_camera: PixelToCamera::of(cam),
            time0: exposure.time0 as f32,
            shutter: exposure.shutter as f32,
            camera_motion: camera_motion(scene, exposure.shutter),
            meshes: shapes.meshes,
            spheres: shapes.spheres,
            ground: shapes.ground,
            materials: shapes.materials,
            one_sided: shapes.one_sided,
            plate_seen: shapes.plate_seen,
            plate: None,
            env: env.or_else(|| env_light(scene)),
            area_lights: AreaLights::default(),
            distant: distant_lights(scene),
            split: scene.file.render.split,
            max_depth: scene.file.render.max_depth,
            scale,
        };
        rs.area_lights = AreaLights::new(&rs, emitters);
        rs
    }
}
