//! The loaded scene: the resolved file plus every asset it names, ready for a renderer.

use std::path::PathBuf;
use std::sync::Arc;

use glam::{Vec2, Vec3};
use inlay_core::{Image, PinholeCamera, Rgb};

use crate::animation::Motion;
use crate::schema::{EnvironmentSpec, MaterialSpec, SceneFile};

/// A triangle mesh with its material: in world coordinates, or, when `motion` is set, in
/// object coordinates with world = `motion.world_from_object(t)` · p.
#[derive(Clone, Debug)]
pub struct WorldMesh {
    /// Index of the scene object it belongs to.
    pub object: usize,
    /// World positions (object positions when `motion` is set). The vertex and triangle
    /// lists are shared (`Arc`), so that the renderer reads them without a copy.
    pub positions: Arc<Vec<Vec3>>,
    /// World shading normals (unit), when the file has them and `face_normals` is off;
    /// otherwise the renderer computes smooth normals. Object-space normals when `motion` is
    /// set (transform them with the inverse transpose of `world_from_object(t)`).
    pub normals: Option<Arc<Vec<Vec3>>>,
    /// True when the object asks for flat shading.
    pub face_normals: bool,
    /// True for a proxy of a real object (part of the local scene).
    pub proxy: bool,
    /// True when back faces are shaded like front faces (else they absorb).
    pub two_sided: bool,
    /// Texture coordinates.
    pub uvs: Option<Arc<Vec<Vec2>>>,
    /// Triangles.
    pub indices: Arc<Vec<[u32; 3]>>,
    /// The material.
    pub material: MaterialSpec,
    /// The albedo texture, if any.
    pub texture: Option<Arc<Image<Rgb>>>,
    /// The object's motion: `None` for a static mesh (positions and normals in world
    /// coordinates); otherwise positions and normals are in object coordinates (glTF node
    /// transforms that are not animated are baked into them) and
    /// world = `motion.world_from_object(t)` · p at time `t` in frame units.
    pub motion: Option<Arc<Motion>>,
    /// A deforming mesh sequence (a `%04d` path, e.g. a simulated cloth) under motion blur:
    /// the vertices of the next frame's mesh, where `positions` (at frame f) has moved by
    /// frame f + 1; the renderer interpolates between them over the shutter.
    pub deformation: Option<Arc<Deformation>>,
}

/// Where a deforming mesh's vertices are one frame later (same topology).
#[derive(Clone, Debug)]
pub struct Deformation {
    /// Time of `positions` in frame units (the frame the mesh was loaded for).
    pub t0: f64,
    /// Time of `positions_end` (t0 + 1).
    pub t1: f64,
    /// World positions at `t1`.
    pub positions_end: Vec<Vec3>,
    /// World shading normals at `t1` (when the mesh has normals).
    pub normals_end: Option<Vec<Vec3>>,
}

/// An analytic sphere with its material.
#[derive(Clone, Debug)]
pub struct WorldSphere {
    /// Index of the scene object.
    pub object: usize,
    /// Centre (world, or object coordinates when `motion` is set).
    pub center: Vec3,
    /// Radius (world, or object units when `motion` is set).
    pub radius: f32,
    /// Material.
    pub material: MaterialSpec,
    /// True for a proxy of a real object (part of the local scene).
    pub proxy: bool,
    /// True when back faces are shaded like front faces (else they absorb).
    pub two_sided: bool,
    /// The sphere's motion (uniform scale only): `None` for a static sphere; otherwise the
    /// world centre at time `t` is `motion.world_from_object(t)` · `center` and the radius is
    /// `radius` times that matrix's scale ([`Motion::sphere_at`]).
    pub motion: Option<Arc<Motion>>,
}

/// The lat-long map or constant radiance of the distant scene.
#[derive(Clone, Debug)]
pub enum EnvironmentSource {
    /// A lat-long radiance map.
    Map(Arc<Image<Rgb>>),
    /// The same radiance in every direction.
    Constant(Rgb),
}

/// A scene ready to render: the resolved file plus every asset it names, loaded.
#[derive(Clone, Debug)]
pub struct LoadedScene {
    /// The scene file with relative paths resolved against its folder.
    pub file: SceneFile,
    /// Where the scene came from (for messages).
    pub source: PathBuf,
    /// The camera.
    pub camera: PinholeCamera,
    /// The environment's radiance source (before rotation and intensity).
    pub environment: Option<EnvironmentSource>,
    /// The ground's albedo texture.
    pub ground_texture: Option<Arc<Image<Rgb>>>,
    /// Meshes in world coordinates.
    pub meshes: Vec<WorldMesh>,
    /// Spheres.
    pub spheres: Vec<WorldSphere>,
    /// Camera keyframes `(frame, camera)` for a moving camera, in increasing frame order;
    /// empty (the default) means the static `camera`. The renderer interpolates between keys
    /// at ray times; the loader never fills it (the sequence code does, per video frame).
    pub camera_keys: Vec<(f64, PinholeCamera)>,
    /// Warnings found while loading, one line each naming the scene file and key (a mesh's
    /// `mtllib` that does not exist, …): the scene loaded, but the caller should show them.
    pub notes: Vec<String>,
}

impl LoadedScene {
    /// The environment's settings, if any.
    pub fn environment_spec(&self) -> Option<&EnvironmentSpec> {
        self.file.environment.as_ref()
    }
}
