//! Loading and validating a scene: parse, resolve paths, load the camera, maps and meshes.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use glam::{DMat3, DMat4, DVec3, Vec2, Vec3};
use inlay_core::transform::mat4_from_rows;
use inlay_core::{Image, PinholeCamera, Rgb};
use inlay_io::gltf_anim::read_gltf_animations;
use inlay_io::mesh::{load_gltf_anchored, MeshFormat};
use inlay_io::{load_mesh, read_rgb, MeshData};

use crate::animation::{AnimationError, AnimationSpec, Motion};
use crate::error::SceneError;
use crate::schema::{
    CameraSpec, EnvironmentSpec, LightSpec, LightsField, MaterialSpec, ObjectKind, SceneFile,
};

/// A triangle mesh with its material: in world coordinates, or, when `motion` is set, in
/// object coordinates with world = `motion.world_from_object(t)` · p.
#[derive(Clone, Debug)]
pub struct WorldMesh {
    /// Index of the scene object it belongs to.
    pub object: usize,
    /// World positions (object positions when `motion` is set).
    pub positions: Vec<Vec3>,
    /// World shading normals (unit), when the file has them and `face_normals` is off;
    /// otherwise the renderer computes smooth normals. Object-space normals when `motion` is
    /// set (transform them with the inverse transpose of `world_from_object(t)`).
    pub normals: Option<Vec<Vec3>>,
    /// True when the object asks for flat shading.
    pub face_normals: bool,
    /// True for a proxy of a real object (part of the local scene).
    pub proxy: bool,
    /// True when back faces are shaded like front faces (else they absorb).
    pub two_sided: bool,
    /// Texture coordinates.
    pub uvs: Option<Vec<Vec2>>,
    /// Triangles.
    pub indices: Vec<[u32; 3]>,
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
}

impl LoadedScene {
    /// The environment's settings, if any.
    pub fn environment_spec(&self) -> Option<&EnvironmentSpec> {
        self.file.environment.as_ref()
    }
}

#[derive(Clone, Copy)]
enum Syntax {
    Json,
    Toml,
}

/// Loads a scene file (`.json` or `.toml`) and every asset it names. A mesh `path` holding
/// the frame pattern `%04d` is an error here: load a frame with [`load_scene_frame`].
pub fn load_scene(path: &Path) -> Result<LoadedScene, SceneError> {
    load_file(path, None)
}

/// Loads a scene like [`load_scene`] for video frame `frame`: `%04d` in every object's mesh
/// `path` becomes the frame number zero-padded to four digits (CONVENTIONS.md; `-7` gives
/// `-007` like C's printf), so a per-frame mesh sequence (`cloth/frame_%04d.obj`) can be an
/// object.
pub fn load_scene_frame(path: &Path, frame: i64) -> Result<LoadedScene, SceneError> {
    load_file(path, Some(frame))
}

fn load_file(path: &Path, frame: Option<i64>) -> Result<LoadedScene, SceneError> {
    let text = std::fs::read_to_string(path).map_err(|e| SceneError::Asset {
        file: path.to_path_buf(),
        key: String::new(),
        source: inlay_io::IoError::new(path, e),
    })?;
    let base = path.parent().map(Path::to_path_buf).unwrap_or_default();
    let syntax = match path.extension().and_then(|e| e.to_str()).map(|e| e.to_ascii_lowercase()) {
        Some(e) if e == "toml" => Syntax::Toml,
        _ => Syntax::Json,
    };
    load_with(&text, syntax, &base, path, frame)
}

/// Loads a scene from text (`toml = true` for TOML); relative paths resolve against `base_dir`.
pub fn load_scene_str(text: &str, toml: bool, base_dir: &Path) -> Result<LoadedScene, SceneError> {
    let syntax = if toml { Syntax::Toml } else { Syntax::Json };
    load_with(
        text,
        syntax,
        base_dir,
        &base_dir.join(if toml { "<scene>.toml" } else { "<scene>.json" }),
        None,
    )
}

fn parse(text: &str, syntax: Syntax, file: &Path) -> Result<SceneFile, SceneError> {
    let schema_err =
        |key: String, message: String| SceneError::Schema { file: file.to_path_buf(), key, message };
    match syntax {
        Syntax::Json => {
            let mut de = serde_json::Deserializer::from_str(text);
            serde_path_to_error::deserialize(&mut de).map_err(|e| {
                let key = e.path().to_string();
                schema_err(key, e.into_inner().to_string())
            })
        }
        Syntax::Toml => {
            let de = toml::Deserializer::new(text);
            serde_path_to_error::deserialize(de).map_err(|e| {
                let key = e.path().to_string();
                schema_err(key, e.into_inner().message().to_string())
            })
        }
    }
}

fn resolve(base: &Path, p: &str) -> PathBuf {
    let p = Path::new(p);
    if p.is_absolute() {
        p.to_path_buf()
    } else {
        base.join(p)
    }
}

/// A mesh file's part with its motion and the matrix baked into its vertices.
type Placed = (MeshData, Option<Arc<Motion>>, DMat4);

/// The frame-number pattern of mesh sequences.
/// Most continuations `render.split` may ask for.
pub const MAX_SPLIT: u32 = 8;

const FRAME_PATTERN: &str = "%04d";

fn load_with(
    text: &str,
    syntax: Syntax,
    base: &Path,
    file: &Path,
    frame: Option<i64>,
) -> Result<LoadedScene, SceneError> {
    let mut sf = parse(text, syntax, file)?;
    let invalid = |key: &str, message: String| SceneError::Invalid {
        file: file.to_path_buf(),
        key: key.into(),
        message,
    };
    let asset = |key: &str, source: inlay_io::IoError| SceneError::Asset {
        file: file.to_path_buf(),
        key: key.into(),
        source,
    };

    // Camera: inline or from a file.
    let camera = match &sf.camera {
        CameraSpec::Inline(c) => c.clone(),
        CameraSpec::Path(p) => {
            let cp = resolve(base, p);
            let text =
                std::fs::read_to_string(&cp).map_err(|e| asset("camera", inlay_io::IoError::new(&cp, e)))?;
            let mut de = serde_json::Deserializer::from_str(&text);
            let cam: PinholeCamera =
                serde_path_to_error::deserialize(&mut de).map_err(|e| SceneError::Schema {
                    file: cp.clone(),
                    key: e.path().to_string(),
                    message: e.into_inner().to_string(),
                })?;
            sf.camera = CameraSpec::Path(cp.to_string_lossy().into_owned());
            cam
        }
    };
    camera.validate().map_err(|m| invalid("camera", m))?;

    // Render settings.
    if sf.render.spp == 0 {
        return Err(invalid("render.spp", "must be at least 1".into()));
    }
    if sf.render.max_depth == 0 {
        return Err(invalid("render.max_depth", "must be at least 1 (1 = emitters only)".into()));
    }
    let shutter = sf.render.shutter;
    if !(shutter.is_finite() && (0.0..=1.0).contains(&shutter)) {
        return Err(invalid(
            "render.shutter",
            format!("must be in [0, 1] frames (0 = no motion blur), got {shutter}"),
        ));
    }
    if !(sf.render.fps.is_finite() && sf.render.fps > 0.0) {
        return Err(invalid("render.fps", format!("must be a positive number, got {}", sf.render.fps)));
    }
    let fps = sf.render.fps;
    if let Some(n) = sf.render.split {
        if !(1..=MAX_SPLIT).contains(&n) {
            return Err(invalid(
                "render.split",
                format!("must be 1 to {MAX_SPLIT} continuations (absent = chosen per block), got {n}"),
            ));
        }
    }
    if let Some(a) = &sf.render.adaptive {
        if a.min_spp == 0 {
            return Err(invalid("render.adaptive.min_spp", "must be at least 1".into()));
        }
        if !(a.threshold.is_finite() && a.threshold > 0.0) {
            return Err(invalid(
                "render.adaptive.threshold",
                format!("must be a positive radiance, got {}", a.threshold),
            ));
        }
    }

    // Environment.
    let environment = match &mut sf.environment {
        None => None,
        Some(env) => {
            if !env.intensity.is_finite() || env.intensity < 0.0 {
                return Err(invalid(
                    "environment.intensity",
                    format!("must be finite and >= 0, got {}", env.intensity),
                ));
            }
            if !env.rotation_deg.is_finite() {
                return Err(invalid("environment.rotation_deg", "must be finite".into()));
            }
            match (&env.path, env.radiance) {
                (Some(p), None) => {
                    let pp = resolve(base, p);
                    let img = read_rgb(&pp).map_err(|e| asset("environment.path", e))?;
                    if img.data.iter().any(|c| !c.is_finite() || c.min_element() < 0.0) {
                        return Err(invalid(
                            "environment.path",
                            format!("{} has negative or non-finite radiance", pp.display()),
                        ));
                    }
                    env.path = Some(pp.to_string_lossy().into_owned());
                    Some(EnvironmentSource::Map(Arc::new(img)))
                }
                (None, Some(r)) => {
                    check_colour(&r, false).map_err(|m| invalid("environment.radiance", m))?;
                    Some(EnvironmentSource::Constant(Rgb::from_array(r)))
                }
                _ => return Err(invalid("environment", "give exactly one of `path` and `radiance`".into())),
            }
        }
    };

    // Ground.
    let mut ground_texture = None;
    if let Some(g) = &mut sf.ground {
        if !(g.size.is_finite() && g.size > 0.0) {
            return Err(invalid("ground.size", format!("must be a positive number, got {}", g.size)));
        }
        if !g.z.is_finite() {
            return Err(invalid("ground.z", "must be finite".into()));
        }
        check_colour(&g.albedo, true).map_err(|m| invalid("ground.albedo", m))?;
        if let Some(t) = &g.texture {
            let tp = resolve(base, t);
            ground_texture = Some(Arc::new(read_rgb(&tp).map_err(|e| asset("ground.texture", e))?));
            g.texture = Some(tp.to_string_lossy().into_owned());
        }
    }

    // Lights: inline, or from the file `inlay probe --lights` writes.
    if let LightsField::Path(lp) = &sf.lights {
        let path = resolve(base, lp);
        let text =
            std::fs::read_to_string(&path).map_err(|e| asset("lights", inlay_io::IoError::new(&path, e)))?;
        let mut de = serde_json::Deserializer::from_str(&text);
        let list: Vec<LightSpec> =
            serde_path_to_error::deserialize(&mut de).map_err(|e| SceneError::Schema {
                file: path.clone(),
                key: e.path().to_string(),
                message: e.into_inner().to_string(),
            })?;
        sf.lights = LightsField::List(list);
    }
    for (i, l) in sf.lights.list().iter().enumerate() {
        let LightSpec::Distant { direction, solid_angle_sr, radiance } = l;
        let key = format!("lights[{i}]");
        if DVec3::from_array(*direction).length() == 0.0 || direction.iter().any(|v| !v.is_finite()) {
            return Err(invalid(&format!("{key}.direction"), "must be a finite, non-zero vector".into()));
        }
        if !(*solid_angle_sr > 0.0 && *solid_angle_sr < std::f64::consts::TAU) {
            return Err(invalid(
                &format!("{key}.solid_angle_sr"),
                format!("must be in (0, 2π), got {solid_angle_sr}"),
            ));
        }
        check_colour(radiance, false).map_err(|m| invalid(&format!("{key}.radiance"), m))?;
    }

    // Objects.
    let mut meshes = Vec::new();
    let mut spheres = Vec::new();
    let mut textures: Vec<(PathBuf, Arc<Image<Rgb>>)> = Vec::new();
    let mut load_texture = |key: &str, p: &str| -> Result<(String, Arc<Image<Rgb>>), SceneError> {
        let tp = resolve(base, p);
        if let Some((_, t)) = textures.iter().find(|(q, _)| *q == tp) {
            return Ok((tp.to_string_lossy().into_owned(), t.clone()));
        }
        let img = Arc::new(read_rgb(&tp).map_err(|e| asset(key, e))?);
        textures.push((tp.clone(), img.clone()));
        Ok((tp.to_string_lossy().into_owned(), img))
    };
    let anim_err = |key: &str, e: AnimationError| {
        let rel = e.key();
        SceneError::Animation {
            file: file.to_path_buf(),
            key: if rel.is_empty() { format!("{key}.animation") } else { format!("{key}.animation.{rel}") },
            source: e,
        }
    };
    for (i, obj) in sf.objects.iter_mut().enumerate() {
        let key = format!("objects[{i}]");
        if let Some(m) = &obj.material {
            validate_material(m).map_err(|msg| invalid(&format!("{key}.material"), msg))?;
        }
        // Scene-file keys are the whole transform: a static one besides them is ambiguous.
        let keyed_motion = match &obj.animation {
            Some(AnimationSpec::Keys(k)) => {
                for (name, present) in
                    [("transform", obj.transform.is_some()), ("to_world", obj.to_world.is_some())]
                {
                    if present {
                        return Err(invalid(
                            &format!("{key}.{name}"),
                            "an object with animation keys takes its transform from the keys: remove \
                             `transform`/`to_world` (or fold it into every key)"
                                .into(),
                        ));
                    }
                }
                Some(Arc::new(Motion::from_keys(k).map_err(|e| anim_err(&key, e))?))
            }
            _ => None,
        };
        match obj.kind {
            ObjectKind::Sphere => {
                let (Some(center), Some(radius)) = (obj.center, obj.radius) else {
                    return Err(invalid(&key, "a sphere needs `center` and `radius`".into()));
                };
                if !(radius.is_finite() && radius > 0.0) || center.iter().any(|v| !v.is_finite()) {
                    return Err(invalid(&key, "sphere needs a finite center and a positive radius".into()));
                }
                match &obj.animation {
                    Some(AnimationSpec::Gltf) => {
                        return Err(invalid(
                            &format!("{key}.animation"),
                            "\"gltf\" takes the animation of a mesh's glTF file; animate a sphere with keys"
                                .into(),
                        ))
                    }
                    Some(AnimationSpec::Keys(k)) => {
                        let non_uniform = |s: DVec3| s.x != s.y || s.y != s.z;
                        if let Some(j) = k.keys.iter().position(|kk| non_uniform(kk.scale.as_vec())) {
                            return Err(invalid(
                                &format!("{key}.animation.keys[{j}].scale"),
                                "a sphere's animated scale must be uniform (one number)".into(),
                            ));
                        }
                    }
                    None => {}
                }
                spheres.push(WorldSphere {
                    object: i,
                    center: DVec3::from_array(center).as_vec3(),
                    radius: radius as f32,
                    material: obj.material.clone().unwrap_or_default(),
                    proxy: obj.proxy,
                    two_sided: obj.two_sided.unwrap_or(obj.proxy),
                    motion: keyed_motion,
                });
            }
            ObjectKind::Mesh => {
                let Some(path) = &obj.path else {
                    return Err(invalid(&key, "a mesh needs `path`".into()));
                };
                // The next frame's file of a mesh sequence, for deformation blur.
                let next_path = match frame {
                    Some(f) if path.contains(FRAME_PATTERN) && sf.render.shutter > 0.0 => {
                        Some(resolve(base, &path.replace(FRAME_PATTERN, &format!("{:04}", f + 1))))
                    }
                    _ => None,
                };
                let path = match frame {
                    Some(f) => path.replace(FRAME_PATTERN, &format!("{f:04}")),
                    None if path.contains(FRAME_PATTERN) => {
                        return Err(invalid(
                            &format!("{key}.path"),
                            format!(
                                "{path:?} holds the frame pattern {FRAME_PATTERN}: load a frame of the \
                                 sequence (load_scene_frame) to substitute the frame number"
                            ),
                        ))
                    }
                    None => path.clone(),
                };
                let mp = resolve(base, &path);
                let world_from_object = match (&obj.to_world, &obj.transform) {
                    (Some(rows), _) => mat4_from_rows(rows),
                    (None, Some(t)) => t.world_from_object(),
                    (None, None) => DMat4::IDENTITY,
                };
                if !world_from_object.is_finite() || world_from_object.determinant().abs() < 1e-18 {
                    return Err(invalid(
                        &format!("{key}.transform"),
                        "transform is singular or not finite".into(),
                    ));
                }
                // Each part with its motion and the matrix baked into its vertices.
                let placed: Vec<Placed> = match &obj.animation {
                    Some(AnimationSpec::Gltf) => {
                        gltf_motion_parts(file, &mp, fps, world_from_object, &key, &asset, &anim_err)?
                    }
                    _ => load_mesh(&mp)
                        .map_err(|e| asset(&format!("{key}.path"), e))?
                        .into_iter()
                        .map(|m| match &keyed_motion {
                            Some(mo) => (m, Some(mo.clone()), DMat4::IDENTITY),
                            None => (m, None, world_from_object),
                        })
                        .collect(),
                };
                obj.path = Some(mp.to_string_lossy().into_owned());
                // The next frame's parts when the sequence has one of the same topology
                // (absent at the sequence's end: the mesh then stands still).
                let next_parts: Option<Vec<inlay_io::MeshData>> = match (&next_path, &obj.animation) {
                    (Some(np), None) if np.is_file() => {
                        let parts = load_mesh(np).map_err(|e| asset(&format!("{key}.path"), e))?;
                        let same = parts.len() == placed.len()
                            && parts.iter().zip(&placed).all(|(a, (b, _, _))| {
                                a.positions.len() == b.positions.len() && a.indices == b.indices
                            });
                        same.then_some(parts)
                    }
                    _ => None,
                };
                let mut scene_texture = None;
                if let Some(
                    MaterialSpec::Diffuse { texture: Some(t), .. }
                    | MaterialSpec::Roughplastic { texture: Some(t), .. },
                ) = &mut obj.material
                {
                    let (resolved, img) = load_texture(&format!("{key}.material.texture"), t)?;
                    *t = resolved;
                    scene_texture = Some(img);
                }
                for (k, (part, motion, bake)) in placed.into_iter().enumerate() {
                    let normal_matrix = DMat3::from_mat4(bake).inverse().transpose();
                    let deformation = next_parts.as_ref().map(|parts| {
                        let next = &parts[k];
                        Arc::new(Deformation {
                            t0: frame.unwrap_or(0) as f64,
                            t1: frame.unwrap_or(0) as f64 + 1.0,
                            positions_end: next
                                .positions
                                .iter()
                                .map(|p| bake.transform_point3(DVec3::from_array(p.map(f64::from))).as_vec3())
                                .collect(),
                            normals_end: next.normals.as_ref().filter(|_| !obj.face_normals).map(|ns| {
                                ns.iter()
                                    .map(|n| {
                                        (normal_matrix * DVec3::from_array(n.map(f64::from)))
                                            .normalize_or_zero()
                                            .as_vec3()
                                    })
                                    .collect()
                            }),
                        })
                    });
                    if deformation.as_ref().is_some_and(|d| d.positions_end.iter().any(|p| !p.is_finite())) {
                        return Err(invalid(
                            &format!("{key}.path"),
                            "the next frame's vertex positions are not finite".into(),
                        ));
                    }
                    let positions: Vec<Vec3> = part
                        .positions
                        .iter()
                        .map(|p| bake.transform_point3(DVec3::from_array(p.map(f64::from))).as_vec3())
                        .collect();
                    if positions.iter().any(|p| !p.is_finite()) {
                        return Err(invalid(
                            &format!("{key}.path"),
                            format!("{}: vertex positions are not finite", mp.display()),
                        ));
                    }
                    let normals = if obj.face_normals {
                        None
                    } else {
                        part.normals.map(|ns| {
                            ns.iter()
                                .map(|n| {
                                    (normal_matrix * DVec3::from_array(n.map(f64::from)))
                                        .normalize_or_zero()
                                        .as_vec3()
                                })
                                .collect::<Vec<_>>()
                        })
                    };
                    // glTF's doubleSided stands in for `two_sided` when the object does not say.
                    let double_sided = part.material.as_ref().is_some_and(|m| m.double_sided);
                    let (mat, texture) = match &obj.material {
                        Some(m) => (m.clone(), scene_texture.clone()),
                        None => {
                            let fm = part.material.clone().unwrap_or_default();
                            let albedo = fm.base_color.map(|c| c.to_array()).unwrap_or([0.8; 3]);
                            (
                                MaterialSpec::Diffuse { albedo, texture: None },
                                fm.base_color_texture.map(Arc::new),
                            )
                        }
                    };
                    meshes.push(WorldMesh {
                        object: i,
                        positions,
                        normals,
                        face_normals: obj.face_normals,
                        proxy: obj.proxy,
                        two_sided: obj.two_sided.unwrap_or(obj.proxy || double_sided),
                        uvs: part.uvs.map(|uv| uv.into_iter().map(Vec2::from_array).collect()),
                        indices: part.indices,
                        material: mat,
                        texture,
                        motion,
                        deformation,
                    });
                }
            }
        }
    }

    if let Some(p) = &sf.plate {
        sf.plate = Some(resolve(base, p).to_string_lossy().into_owned());
    }

    Ok(LoadedScene {
        file: sf,
        source: file.to_path_buf(),
        camera,
        environment,
        ground_texture,
        meshes,
        spheres,
        camera_keys: Vec::new(),
    })
}

/// The parts of a glTF file animated by its first animation: parts under an animated node in
/// that node's coordinates with the node's motion placed by `world_from_object` and the node's
/// ancestors; the other parts baked to world like a static mesh.
fn gltf_motion_parts(
    file: &Path,
    mp: &Path,
    fps: f64,
    world_from_object: DMat4,
    key: &str,
    asset: &dyn Fn(&str, inlay_io::IoError) -> SceneError,
    anim_err: &dyn Fn(&str, AnimationError) -> SceneError,
) -> Result<Vec<Placed>, SceneError> {
    let akey = format!("{key}.animation");
    let invalid =
        |message: String| SceneError::Invalid { file: file.to_path_buf(), key: akey.clone(), message };
    if MeshFormat::from_path(mp).ok() != Some(MeshFormat::Gltf) {
        return Err(invalid(format!("\"gltf\" needs a .gltf or .glb mesh, got {}", mp.display())));
    }
    let animations = read_gltf_animations(mp).map_err(|e| asset(&format!("{key}.path"), e))?;
    let Some(first) = animations.into_iter().next() else {
        return Err(invalid(format!("{} has no animation", mp.display())));
    };
    let animated: Vec<usize> = first.nodes.iter().map(|n| n.node).collect();
    let parts = load_gltf_anchored(mp, &animated).map_err(|e| asset(&format!("{key}.path"), e))?;
    if parts.iter().all(|p| p.anchor.is_none()) {
        return Err(invalid(format!("the first animation of {} moves none of its meshes", mp.display())));
    }
    let mut motions: Vec<(usize, Arc<Motion>)> = Vec::new();
    let mut placed = Vec::with_capacity(parts.len());
    for part in parts {
        let Some(anchor) = part.anchor else {
            placed.push((part.mesh, None, world_from_object));
            continue;
        };
        let motion = match motions.iter().find(|(n, _)| *n == anchor) {
            Some((_, m)) => m.clone(),
            None => {
                let node = first
                    .nodes
                    .iter()
                    .find(|n| n.node == anchor)
                    .ok_or_else(|| invalid(format!("glTF node {anchor} is not animated")))?;
                let m = Motion::from_gltf(node, fps)
                    .map_err(|e| anim_err(key, e))?
                    .with_parent(world_from_object * part.scene_from_anchor_parent.as_dmat4());
                let m = Arc::new(m);
                motions.push((anchor, m.clone()));
                m
            }
        };
        placed.push((part.mesh, Some(motion), DMat4::IDENTITY));
    }
    Ok(placed)
}

fn check_colour(c: &[f32; 3], reflectance: bool) -> Result<(), String> {
    if c.iter().any(|v| !v.is_finite() || *v < 0.0) {
        return Err(format!("{c:?} must be finite and non-negative"));
    }
    if reflectance && c.iter().any(|v| *v > 1.0) {
        return Err(format!("{c:?}: a reflectance above 1 creates energy"));
    }
    Ok(())
}

fn validate_material(m: &MaterialSpec) -> Result<(), String> {
    match m {
        MaterialSpec::Diffuse { albedo, .. } => check_colour(albedo, true),
        MaterialSpec::Roughplastic { albedo, alpha, ior, .. } => {
            check_colour(albedo, true)?;
            if !(alpha.is_finite() && *alpha > 0.0) {
                return Err(format!("alpha must be positive, got {alpha}"));
            }
            if !(ior.is_finite() && *ior > 0.0) || *ior == 1.0 {
                return Err(format!("ior must be positive and differ from 1, got {ior}"));
            }
            Ok(())
        }
        MaterialSpec::Mirror { albedo } => check_colour(albedo, true),
        MaterialSpec::Conductor { albedo, alpha } => {
            check_colour(albedo, true)?;
            if !(alpha.is_finite() && *alpha >= 0.0) {
                return Err(format!("alpha must be >= 0, got {alpha}"));
            }
            Ok(())
        }
        MaterialSpec::Dielectric { ior, tint } => {
            check_colour(tint, true)?;
            if !(ior.is_finite() && *ior > 0.0) || *ior == 1.0 {
                return Err(format!("ior must be positive and differ from 1, got {ior}"));
            }
            Ok(())
        }
        MaterialSpec::Emitter { radiance } => check_colour(radiance, false),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dir() -> PathBuf {
        let d = std::env::temp_dir().join(format!("inlay-scene-{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    const CAMERA: &str = r#""camera": {"width": 64, "height": 48, "K": [[60,0,31.5],[0,60,23.5],[0,0,1]],
        "R": [[1,0,0],[0,0,-1],[0,1,0]], "t": [0, 0.5, 4]}"#;

    #[test]
    fn minimal_scene_has_default_ground_and_render() {
        let s = load_scene_str(&format!("{{{CAMERA}}}"), false, &dir()).unwrap();
        assert!(s.file.ground.is_some());
        assert_eq!(s.file.render.spp, 64);
        assert_eq!(s.file.render.max_depth, 8);
    }

    #[test]
    fn null_ground_means_none() {
        let s = load_scene_str(&format!("{{{CAMERA}, \"ground\": null}}"), false, &dir()).unwrap();
        assert!(s.file.ground.is_none());
    }

    #[test]
    fn unknown_material_lists_valid_names_and_key() {
        let text = format!(
            "{{{CAMERA}, \"objects\": [{{\"type\": \"sphere\", \"center\": [0,0,1], \"radius\": 1, \"material\": {{\"type\": \"plastik\"}}}}]}}"
        );
        let e = load_scene_str(&text, false, &dir()).unwrap_err().to_string();
        assert!(e.contains("objects[0].material"), "{e}");
        assert!(e.contains("plastik") && e.contains("roughplastic") && e.contains("dielectric"), "{e}");
    }

    #[test]
    fn malformed_json_names_the_file() {
        let e = load_scene_str("{\"camera\": ", false, &dir()).unwrap_err().to_string();
        assert!(e.contains("<scene>.json"), "{e}");
    }

    #[test]
    fn missing_mesh_names_key_and_file() {
        let text = format!("{{{CAMERA}, \"objects\": [{{\"type\": \"mesh\", \"path\": \"nope.obj\"}}]}}");
        let e = load_scene_str(&text, false, &dir()).unwrap_err().to_string();
        assert!(e.contains("objects[0].path") && e.contains("nope.obj"), "{e}");
    }

    #[test]
    fn lights_load_from_a_file() {
        let d = dir();
        std::fs::write(
            d.join("lights.json"),
            r#"[{"type": "distant", "direction": [0, 0, 1], "solid_angle_sr": 0.001, "radiance": [5, 5, 5]}]"#,
        )
        .unwrap();
        let s = load_scene_str(&format!("{{{CAMERA}, \"lights\": \"lights.json\"}}"), false, &d).unwrap();
        assert_eq!(s.file.lights.list().len(), 1);
        let e = load_scene_str(&format!("{{{CAMERA}, \"lights\": \"none.json\"}}"), false, &d).unwrap_err();
        assert!(e.to_string().contains("none.json"), "{e}");
    }

    #[test]
    fn toml_scene_loads() {
        let text = r#"
            [camera]
            width = 32
            height = 24
            K = [[30.0, 0.0, 15.5], [0.0, 30.0, 11.5], [0.0, 0.0, 1.0]]
            R = [[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]]
            t = [0.0, 0.5, 4.0]
            [environment]
            radiance = [1.0, 1.0, 1.0]
            [[objects]]
            type = "sphere"
            center = [0.0, 0.0, 0.5]
            radius = 0.5
            [render]
            spp = 4
        "#;
        let s = load_scene_str(text, true, &dir()).unwrap();
        assert_eq!(s.spheres.len(), 1);
        assert_eq!(s.file.render.spp, 4);
        assert!(matches!(s.environment, Some(EnvironmentSource::Constant(_))));
    }

    #[test]
    fn bad_values_are_rejected_with_keys() {
        let text = format!("{{{CAMERA}, \"render\": {{\"spp\": 0}}}}");
        assert!(load_scene_str(&text, false, &dir()).unwrap_err().to_string().contains("render.spp"));
        let text = format!("{{{CAMERA}, \"ground\": {{\"albedo\": [0.5, 1.5, 0.5]}}}}");
        assert!(load_scene_str(&text, false, &dir()).unwrap_err().to_string().contains("ground.albedo"));
        let text = format!("{{{CAMERA}, \"render\": {{\"filter\": \"gaussian\"}}}}");
        let e = load_scene_str(&text, false, &dir()).unwrap_err().to_string();
        assert!(e.contains("render.filter") && e.contains("box"), "{e}");
    }
}
