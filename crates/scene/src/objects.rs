//! Loading a scene's objects: spheres, and meshes with their files, transforms, motion
//! (keyframes or a glTF animation), deformation between frames of a mesh sequence, textures
//! and materials.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use glam::{DMat3, DMat4, DVec3, Vec2, Vec3};
use inlay_core::transform::mat4_from_rows;
use inlay_core::{Image, Rgb};
use inlay_io::gltf_anim::read_gltf_animations;
use inlay_io::mesh::{load_gltf_anchored, MeshFormat};
use inlay_io::{load_mesh, read_rgb, MeshData};

use crate::animation::{AnimationSpec, Motion};
use crate::ctx::{check_colour, LoadCtx};
use crate::error::SceneError;
use crate::loaded::{Deformation, WorldMesh, WorldSphere};
use crate::schema::{MaterialSpec, ObjectKind, ObjectSpec, RenderSpec};

/// The frame-number pattern of mesh sequences.
const FRAME_PATTERN: &str = "%04d";

/// A mesh file's part with its motion and the matrix baked into its vertices.
type Placed = (MeshData, Option<Arc<Motion>>, DMat4);

/// Textures loaded so far, so that objects sharing a file share the image.
#[derive(Default)]
struct TextureCache(Vec<(PathBuf, Arc<Image<Rgb>>)>);

impl TextureCache {
    /// The texture at `p` (as written at `key`), its resolved path, loaded once.
    fn get(&mut self, ctx: &LoadCtx, key: &str, p: &str) -> Result<(String, Arc<Image<Rgb>>), SceneError> {
        let tp = ctx.resolve(p);
        if let Some((_, t)) = self.0.iter().find(|(q, _)| *q == tp) {
            return Ok((tp.to_string_lossy().into_owned(), t.clone()));
        }
        let img = Arc::new(read_rgb(&tp).map_err(|e| ctx.asset(key, e))?);
        self.0.push((tp.clone(), img.clone()));
        Ok((tp.to_string_lossy().into_owned(), img))
    }
}

/// Validates and loads every object, resolving its paths in place.
pub(crate) fn load_objects(
    ctx: &LoadCtx,
    objects: &mut [ObjectSpec],
    render: &RenderSpec,
) -> Result<(Vec<WorldMesh>, Vec<WorldSphere>), SceneError> {
    let mut meshes = Vec::new();
    let mut spheres = Vec::new();
    let mut textures = TextureCache::default();
    for (i, obj) in objects.iter_mut().enumerate() {
        let key = format!("objects[{i}]");
        if let Some(m) = &obj.material {
            validate_material(m).map_err(|msg| ctx.invalid(&format!("{key}.material"), msg))?;
        }
        if obj.appearance == crate::schema::Appearance::Plate && !obj.proxy {
            return Err(ctx.invalid(
                &format!("{key}.appearance"),
                "\"plate\" is for proxies of real objects (\"proxy\": true): a synthetic object is not in the plate".into(),
            ));
        }
        let keyed_motion = keyed_motion(ctx, &key, obj)?;
        match obj.kind {
            ObjectKind::Sphere => spheres.push(load_sphere(ctx, &key, i, obj, keyed_motion)?),
            ObjectKind::Mesh => {
                meshes.extend(load_mesh_object(ctx, &key, i, obj, keyed_motion, render, &mut textures)?)
            }
        }
    }
    Ok((meshes, spheres))
}

/// The motion of an object animated by scene-file keys. The keys are the whole transform: a
/// static one besides them is ambiguous.
fn keyed_motion(ctx: &LoadCtx, key: &str, obj: &ObjectSpec) -> Result<Option<Arc<Motion>>, SceneError> {
    let Some(AnimationSpec::Keys(k)) = &obj.animation else { return Ok(None) };
    for (name, present) in [("transform", obj.transform.is_some()), ("to_world", obj.to_world.is_some())] {
        if present {
            return Err(ctx.invalid(
                &format!("{key}.{name}"),
                "an object with animation keys takes its transform from the keys: remove \
                 `transform`/`to_world` (or fold it into every key)"
                    .into(),
            ));
        }
    }
    Ok(Some(Arc::new(Motion::from_keys(k).map_err(|e| ctx.animation(key, e))?)))
}

fn load_sphere(
    ctx: &LoadCtx,
    key: &str,
    object: usize,
    obj: &ObjectSpec,
    keyed_motion: Option<Arc<Motion>>,
) -> Result<WorldSphere, SceneError> {
    let (Some(center), Some(radius)) = (obj.center, obj.radius) else {
        return Err(ctx.invalid(key, "a sphere needs `center` and `radius`".into()));
    };
    if !(radius.is_finite() && radius > 0.0) || center.iter().any(|v| !v.is_finite()) {
        return Err(ctx.invalid(key, "sphere needs a finite center and a positive radius".into()));
    }
    match &obj.animation {
        Some(AnimationSpec::Gltf) => {
            return Err(ctx.invalid(
                &format!("{key}.animation"),
                "\"gltf\" takes the animation of a mesh's glTF file; animate a sphere with keys".into(),
            ))
        }
        Some(AnimationSpec::Keys(k)) => {
            let non_uniform = |s: DVec3| s.x != s.y || s.y != s.z;
            if let Some(j) = k.keys.iter().position(|kk| non_uniform(kk.scale.as_vec())) {
                return Err(ctx.invalid(
                    &format!("{key}.animation.keys[{j}].scale"),
                    "a sphere's animated scale must be uniform (one number)".into(),
                ));
            }
        }
        None => {}
    }
    Ok(WorldSphere {
        object,
        center: DVec3::from_array(center).as_vec3(),
        radius: radius as f32,
        material: obj.material.clone().unwrap_or_default(),
        proxy: obj.proxy,
        two_sided: obj.two_sided.unwrap_or(obj.proxy),
        motion: keyed_motion,
    })
}

/// The parts of a mesh object, each a [`WorldMesh`]; resolves the object's `path` and
/// texture in place.
fn load_mesh_object(
    ctx: &LoadCtx,
    key: &str,
    object: usize,
    obj: &mut ObjectSpec,
    keyed_motion: Option<Arc<Motion>>,
    render: &RenderSpec,
    textures: &mut TextureCache,
) -> Result<Vec<WorldMesh>, SceneError> {
    let (mp, next_path) = mesh_paths(ctx, key, obj, render.shutter)?;
    let world_from_object = match (&obj.to_world, &obj.transform) {
        (Some(rows), _) => mat4_from_rows(rows),
        (None, Some(t)) => t.world_from_object(),
        (None, None) => DMat4::IDENTITY,
    };
    if !world_from_object.is_finite() || world_from_object.determinant().abs() < 1e-18 {
        return Err(ctx.invalid(&format!("{key}.transform"), "transform is singular or not finite".into()));
    }
    // Each part with its motion and the matrix baked into its vertices.
    let placed: Vec<Placed> = match &obj.animation {
        Some(AnimationSpec::Gltf) => gltf_motion_parts(ctx, &mp, render.fps, world_from_object, key)?,
        _ => ctx
            .noted(&format!("{key}.path"), load_mesh(&mp).map_err(|e| ctx.asset(&format!("{key}.path"), e))?)
            .into_iter()
            .map(|m| match &keyed_motion {
                Some(mo) => (m, Some(mo.clone()), DMat4::IDENTITY),
                None => (m, None, world_from_object),
            })
            .collect(),
    };
    obj.path = Some(mp.to_string_lossy().into_owned());
    let next_parts = match (&next_path, &obj.animation) {
        (Some(np), None) => next_frame_parts(ctx, key, np, &placed)?,
        _ => None,
    };
    let mut scene_texture = None;
    if let Some(
        MaterialSpec::Diffuse { texture: Some(t), .. } | MaterialSpec::Roughplastic { texture: Some(t), .. },
    ) = &mut obj.material
    {
        let (resolved, img) = textures.get(ctx, &format!("{key}.material.texture"), t)?;
        *t = resolved;
        scene_texture = Some(img);
    }
    let mut meshes = Vec::with_capacity(placed.len());
    for (k, (part, motion, bake)) in placed.into_iter().enumerate() {
        let normal_matrix = DMat3::from_mat4(bake).inverse().transpose();
        let deformation = next_parts.as_ref().map(|parts| {
            let next = &parts[k];
            let t0 = ctx.frame.unwrap_or(0) as f64;
            Arc::new(Deformation {
                t0,
                t1: t0 + 1.0,
                positions_end: bake_points(bake, &next.positions),
                normals_end: next
                    .normals
                    .as_ref()
                    .filter(|_| !obj.face_normals)
                    .map(|ns| bake_normals(normal_matrix, ns)),
            })
        });
        if deformation.as_ref().is_some_and(|d| d.positions_end.iter().any(|p| !p.is_finite())) {
            return Err(ctx
                .invalid(&format!("{key}.path"), "the next frame's vertex positions are not finite".into()));
        }
        let positions = bake_points(bake, &part.positions);
        if positions.iter().any(|p| !p.is_finite()) {
            return Err(ctx.invalid(
                &format!("{key}.path"),
                format!("{}: vertex positions are not finite", mp.display()),
            ));
        }
        let normals = if obj.face_normals {
            None
        } else {
            part.normals.as_ref().map(|ns| bake_normals(normal_matrix, ns))
        };
        // glTF's doubleSided stands in for `two_sided` when the object does not say.
        let double_sided = part.material.as_ref().is_some_and(|m| m.double_sided);
        let (material, texture) = match &obj.material {
            Some(m) => (m.clone(), scene_texture.clone()),
            None => {
                let fm = part.material.clone().unwrap_or_default();
                let albedo = fm.base_color.map(|c| c.to_array()).unwrap_or([0.8; 3]);
                (MaterialSpec::Diffuse { albedo, texture: None }, fm.base_color_texture.map(Arc::new))
            }
        };
        meshes.push(WorldMesh {
            object,
            positions: Arc::new(positions),
            normals: normals.map(Arc::new),
            face_normals: obj.face_normals,
            proxy: obj.proxy,
            two_sided: obj.two_sided.unwrap_or(obj.proxy || double_sided),
            uvs: part.uvs.map(|uv| Arc::new(uv.into_iter().map(Vec2::from_array).collect())),
            indices: Arc::new(part.indices),
            material,
            texture,
            motion,
            deformation,
        });
    }
    Ok(meshes)
}

/// The mesh file of this frame, and for deformation blur the next frame's file of a mesh
/// sequence (a `%04d` path with the shutter open).
fn mesh_paths(
    ctx: &LoadCtx,
    key: &str,
    obj: &ObjectSpec,
    shutter: f64,
) -> Result<(PathBuf, Option<PathBuf>), SceneError> {
    let Some(path) = &obj.path else {
        return Err(ctx.invalid(key, "a mesh needs `path`".into()));
    };
    let next_path = match ctx.frame {
        Some(f) if path.contains(FRAME_PATTERN) && shutter > 0.0 => {
            Some(ctx.resolve(&path.replace(FRAME_PATTERN, &format!("{:04}", f + 1))))
        }
        _ => None,
    };
    let path = match ctx.frame {
        Some(f) => path.replace(FRAME_PATTERN, &format!("{f:04}")),
        None if path.contains(FRAME_PATTERN) => {
            return Err(ctx.invalid(
                &format!("{key}.path"),
                format!(
                    "{path:?} holds the frame pattern {FRAME_PATTERN}: load a frame of the \
                     sequence (load_scene_frame) to substitute the frame number"
                ),
            ))
        }
        None => path.clone(),
    };
    Ok((ctx.resolve(&path), next_path))
}

/// The next frame's parts when the sequence has them with the same topology (absent at the
/// sequence's end: the mesh then stands still).
fn next_frame_parts(
    ctx: &LoadCtx,
    key: &str,
    next_path: &Path,
    placed: &[Placed],
) -> Result<Option<Vec<MeshData>>, SceneError> {
    if !next_path.is_file() {
        return Ok(None);
    }
    let parts = ctx.noted(
        &format!("{key}.path"),
        load_mesh(next_path).map_err(|e| ctx.asset(&format!("{key}.path"), e))?,
    );
    let same = parts.len() == placed.len()
        && parts
            .iter()
            .zip(placed)
            .all(|(a, (b, _, _))| a.positions.len() == b.positions.len() && a.indices == b.indices);
    Ok(same.then_some(parts))
}

/// File positions carried to world (or object) coordinates by `bake`.
fn bake_points(bake: DMat4, positions: &[[f32; 3]]) -> Vec<Vec3> {
    positions.iter().map(|p| bake.transform_point3(DVec3::from_array(p.map(f64::from))).as_vec3()).collect()
}

/// File normals carried by the inverse transpose `normal_matrix` of the baked matrix.
fn bake_normals(normal_matrix: DMat3, normals: &[[f32; 3]]) -> Vec<Vec3> {
    normals
        .iter()
        .map(|n| (normal_matrix * DVec3::from_array(n.map(f64::from))).normalize_or_zero().as_vec3())
        .collect()
}

/// The parts of a glTF file animated by its first animation: parts under an animated node in
/// that node's coordinates with the node's motion placed by `world_from_object` and the node's
/// ancestors; the other parts baked to world like a static mesh.
fn gltf_motion_parts(
    ctx: &LoadCtx,
    mp: &Path,
    fps: f64,
    world_from_object: DMat4,
    key: &str,
) -> Result<Vec<Placed>, SceneError> {
    let akey = format!("{key}.animation");
    let invalid = |message: String| ctx.invalid(&akey, message);
    if MeshFormat::from_path(mp).ok() != Some(MeshFormat::Gltf) {
        return Err(invalid(format!("\"gltf\" needs a .gltf or .glb mesh, got {}", mp.display())));
    }
    let animations = read_gltf_animations(mp).map_err(|e| ctx.asset(&format!("{key}.path"), e))?;
    let Some(first) = animations.into_iter().next() else {
        return Err(invalid(format!("{} has no animation", mp.display())));
    };
    let animated: Vec<usize> = first.nodes.iter().map(|n| n.node).collect();
    let parts = load_gltf_anchored(mp, &animated).map_err(|e| ctx.asset(&format!("{key}.path"), e))?;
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
                    .map_err(|e| ctx.animation(key, e))?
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
