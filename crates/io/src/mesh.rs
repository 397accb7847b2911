//! Triangle meshes from OBJ (+ MTL), PLY (ASCII and binary) and glTF 2.0 (`.gltf`, `.glb`).
//!
//! Every loader produces [`MeshData`] with one index per vertex (positions, normals and uvs
//! aligned), triangles only, and texture coordinates with **v up** (OBJ and PLY store v up;
//! glTF stores v down and is flipped here). Every mesh passes the same validation
//! ([`validate`]): at least one triangle, finite coordinates, indices in range, attribute
//! arrays as long as the position array.

use std::path::Path;

use glam::{Mat3, Mat4, Vec3};
use inlay_core::color::srgb8_to_linear_table;
use inlay_core::{Image, NameTable, Rgb};

use crate::error::{IoError, IoErrorKind};

/// Material data a mesh file carries (OBJ's MTL `Kd`/`map_Kd`, glTF's base colour).
#[derive(Clone, Debug, Default)]
pub struct MeshMaterial {
    /// Diffuse / base colour, linear RGB.
    pub base_color: Option<Rgb>,
    /// Base-colour texture, decoded to linear RGB.
    pub base_color_texture: Option<Image<Rgb>>,
    /// glTF's `doubleSided`: both sides of a face are to be shaded (OBJ: false).
    pub double_sided: bool,
}

/// One triangle mesh in the file's coordinates (glTF: node transforms already applied).
#[derive(Clone, Debug, Default)]
pub struct MeshData {
    /// Vertex positions.
    pub positions: Vec<[f32; 3]>,
    /// Per-vertex shading normals, when the file has them (same length as `positions`).
    pub normals: Option<Vec<[f32; 3]>>,
    /// Per-vertex texture coordinates (u right, v up, OBJ/glTF conventions normalised to
    /// v up), when the file has them.
    pub uvs: Option<Vec<[f32; 2]>>,
    /// Triangles as vertex indices (polygons are fan-triangulated).
    pub indices: Vec<[u32; 3]>,
    /// The material the file assigns, if any.
    pub material: Option<MeshMaterial>,
    /// The name the file gives this mesh (OBJ object/group, glTF mesh or node), if any.
    pub name: Option<String>,
}

/// The mesh formats inlay reads.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MeshFormat {
    /// Wavefront OBJ with optional MTL materials.
    Obj,
    /// Stanford PLY, ASCII or binary (either endianness).
    Ply,
    /// glTF 2.0, JSON (`.gltf`) or binary (`.glb`).
    Gltf,
}

/// The one name table of [`MeshFormat`]: extensions, lower case.
const MESH_FORMAT_NAMES: NameTable<MeshFormat> = NameTable::new(
    "format",
    &[
        ("obj", MeshFormat::Obj),
        ("ply", MeshFormat::Ply),
        ("gltf", MeshFormat::Gltf),
        ("glb", MeshFormat::Gltf),
    ],
);

impl MeshFormat {
    /// The format named by a path's extension (case-insensitive); unknown extensions list the
    /// valid ones.
    pub fn from_path(path: &Path) -> Result<Self, IoError> {
        crate::error::format_from_path(&MESH_FORMAT_NAMES, path)
    }
}

/// Loads every triangle mesh in a file; the format follows the extension (`obj`, `ply`,
/// `gltf`, `glb`). Rejects NaN/infinite coordinates and out-of-range indices, naming the file.
///
/// - OBJ: one [`MeshData`] per OBJ model (object/group); a missing MTL file is not an error
///   (the materials are then absent), a missing `map_Kd` texture is.
/// - PLY: one [`MeshData`].
/// - glTF: one [`MeshData`] per triangle primitive reached from the default scene (the first
///   scene when none is marked default), with the node transforms applied.
pub fn load_mesh(path: &Path) -> Result<Vec<MeshData>, IoError> {
    // Open first so that a missing file is an OS error naming the path, whatever the format.
    std::fs::File::open(path).map_err(|e| IoError::new(path, e))?;
    let meshes = match MeshFormat::from_path(path)? {
        MeshFormat::Obj => load_obj(path)?,
        MeshFormat::Ply => vec![load_ply(path)?],
        MeshFormat::Gltf => load_gltf(path)?,
    };
    if meshes.is_empty() {
        return Err(IoError::invalid(path, "the file contains no triangle mesh"));
    }
    for (i, m) in meshes.iter().enumerate() {
        validate(path, m).map_err(|e| {
            if meshes.len() > 1 {
                IoError::invalid(path, format!("mesh {i}: {}", kind_message(&e.kind)))
            } else {
                e
            }
        })?;
    }
    Ok(meshes)
}

fn kind_message(kind: &IoErrorKind) -> String {
    match kind {
        IoErrorKind::Invalid(s) | IoErrorKind::Decode(s) => s.clone(),
        other => other.to_string(),
    }
}

/// Checks a mesh's invariants: at least one vertex and one triangle, finite positions, normals
/// and uvs, attribute arrays as long as `positions`, and every index below the vertex count.
pub fn validate(path: &Path, m: &MeshData) -> Result<(), IoError> {
    let n = m.positions.len();
    if n == 0 || m.indices.is_empty() {
        return Err(IoError::invalid(
            path,
            format!("empty mesh ({n} vertices, {} triangles)", m.indices.len()),
        ));
    }
    if let Some(i) = m.positions.iter().position(|p| !p.iter().all(|c| c.is_finite())) {
        return Err(IoError::invalid(
            path,
            format!("vertex {i} has a non-finite position {:?}", m.positions[i]),
        ));
    }
    if let Some(normals) = &m.normals {
        if normals.len() != n {
            return Err(IoError::invalid(path, format!("{} normals for {n} vertices", normals.len())));
        }
        if let Some(i) = normals.iter().position(|p| !p.iter().all(|c| c.is_finite())) {
            return Err(IoError::invalid(
                path,
                format!("vertex {i} has a non-finite normal {:?}", normals[i]),
            ));
        }
    }
    if let Some(uvs) = &m.uvs {
        if uvs.len() != n {
            return Err(IoError::invalid(path, format!("{} uvs for {n} vertices", uvs.len())));
        }
        if let Some(i) = uvs.iter().position(|p| !p.iter().all(|c| c.is_finite())) {
            return Err(IoError::invalid(path, format!("vertex {i} has a non-finite uv {:?}", uvs[i])));
        }
    }
    for (t, tri) in m.indices.iter().enumerate() {
        if let Some(&bad) = tri.iter().find(|&&i| i as usize >= n) {
            return Err(IoError::invalid(
                path,
                format!("triangle {t} uses vertex index {bad}, but there are only {n} vertices"),
            ));
        }
    }
    Ok(())
}

// ---------------------------------------------------------------------------------------------
// OBJ
// ---------------------------------------------------------------------------------------------

fn chunk3(v: &[f32]) -> Vec<[f32; 3]> {
    v.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect()
}

fn load_obj(path: &Path) -> Result<Vec<MeshData>, IoError> {
    // One index per vertex, polygons triangulated, points and lines dropped.
    let opts = tobj::GPU_LOAD_OPTIONS;
    let (models, materials) = tobj::load_obj(path, &opts).map_err(|e| IoError::decode(path, e))?;
    // A missing or broken MTL leaves the meshes without colours rather than failing the load.
    let materials = materials.unwrap_or_default();
    let dir = path.parent().unwrap_or(Path::new("."));
    let mut converted: Vec<Option<MeshMaterial>> = Vec::with_capacity(materials.len());
    for mat in &materials {
        let base_color = mat.diffuse.map(|d| Rgb::new(d[0], d[1], d[2]));
        let base_color_texture = match &mat.diffuse_texture {
            Some(name) if !name.trim().is_empty() => Some(crate::read_rgb(&dir.join(name.trim()))?),
            _ => None,
        };
        converted.push(Some(MeshMaterial { base_color, base_color_texture, double_sided: false }));
    }
    let mut out = Vec::with_capacity(models.len());
    for model in models {
        let mesh = model.mesh;
        if mesh.positions.len() % 3 != 0 || mesh.indices.len() % 3 != 0 {
            return Err(IoError::decode(path, format!("model {:?}: ragged attribute arrays", model.name)));
        }
        let positions = chunk3(&mesh.positions);
        let n = positions.len();
        let normals = (mesh.normals.len() == 3 * n && n > 0).then(|| chunk3(&mesh.normals));
        let uvs = (mesh.texcoords.len() == 2 * n && n > 0)
            .then(|| mesh.texcoords.chunks_exact(2).map(|c| [c[0], c[1]]).collect());
        let indices = mesh.indices.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
        let material = mesh.material_id.and_then(|i| converted.get(i).cloned().flatten());
        let name = (!model.name.is_empty()).then_some(model.name);
        out.push(MeshData { positions, normals, uvs, indices, material, name });
    }
    // OBJ files often carry empty groups (a `g` line with no faces); drop them.
    out.retain(|m| !m.indices.is_empty());
    Ok(out)
}

// ---------------------------------------------------------------------------------------------
// PLY
// ---------------------------------------------------------------------------------------------

/// Vertex property names for texture coordinates PLY writers use, in order of preference.
const PLY_UV_NAMES: &[(&str, &str)] = &[("u", "v"), ("s", "t"), ("texture_u", "texture_v")];
/// Face property names for the index list.
const PLY_INDEX_NAMES: &[&str] = &["vertex_indices", "vertex_index"];

fn ply_scalar(p: &ply_rs_bw::ply::Property) -> Option<f64> {
    use ply_rs_bw::ply::Property as P;
    Some(match *p {
        P::Char(v) => v as f64,
        P::UChar(v) => v as f64,
        P::Short(v) => v as f64,
        P::UShort(v) => v as f64,
        P::Int(v) => v as f64,
        P::UInt(v) => v as f64,
        P::Float(v) => v as f64,
        P::Double(v) => v,
        _ => return None,
    })
}

fn ply_index_list(p: &ply_rs_bw::ply::Property) -> Option<Vec<i64>> {
    use ply_rs_bw::ply::Property as P;
    Some(match p {
        P::ListChar(v) => v.iter().map(|&x| x as i64).collect(),
        P::ListUChar(v) => v.iter().map(|&x| x as i64).collect(),
        P::ListShort(v) => v.iter().map(|&x| x as i64).collect(),
        P::ListUShort(v) => v.iter().map(|&x| x as i64).collect(),
        P::ListInt(v) => v.iter().map(|&x| x as i64).collect(),
        P::ListUInt(v) => v.iter().map(|&x| x as i64).collect(),
        _ => return None,
    })
}

fn load_ply(path: &Path) -> Result<MeshData, IoError> {
    use ply_rs_bw::ply::DefaultElement;
    let file = std::fs::File::open(path).map_err(|e| IoError::new(path, e))?;
    let mut reader = std::io::BufReader::new(file);
    let ply = ply_rs_bw::parser::Parser::<DefaultElement>::new()
        .read_ply(&mut reader)
        .map_err(|e| IoError::decode(path, e))?;
    // The parser reads as many elements as the header declares; check the counts anyway so a
    // short payload is always reported as truncation.
    for el in ply.header.elements.values() {
        let got = ply.payload.get(&el.name).map_or(0, |v| v.len());
        if got != el.count {
            return Err(IoError::decode(
                path,
                format!("truncated: header declares {} {} elements, found {got}", el.count, el.name),
            ));
        }
    }
    let vertices = ply.payload.get("vertex").ok_or_else(|| IoError::decode(path, "no `vertex` element"))?;
    let faces = ply.payload.get("face").map(|v| v.as_slice()).unwrap_or(&[]);

    let scalar = |el: &DefaultElement, i: usize, key: &str| -> Result<Option<f32>, IoError> {
        match el.get(key) {
            None => Ok(None),
            Some(p) => ply_scalar(p)
                .map(|v| Some(v as f32))
                .ok_or_else(|| IoError::decode(path, format!("vertex {i}: property `{key}` is a list"))),
        }
    };
    let first = vertices.first();
    let has = |k: &str| first.is_some_and(|el| el.contains_key(k));
    let has_normals = has("nx") && has("ny") && has("nz");
    let uv_names = PLY_UV_NAMES.iter().find(|(u, v)| has(u) && has(v)).copied();

    let mut positions = Vec::with_capacity(vertices.len());
    let mut normals = has_normals.then(|| Vec::with_capacity(vertices.len()));
    let mut uvs = uv_names.map(|_| Vec::with_capacity(vertices.len()));
    for (i, el) in vertices.iter().enumerate() {
        let mut p = [0.0f32; 3];
        for (c, key) in ["x", "y", "z"].iter().enumerate() {
            p[c] = scalar(el, i, key)?
                .ok_or_else(|| IoError::decode(path, format!("vertex {i} has no `{key}` property")))?;
        }
        positions.push(p);
        if let Some(normals) = normals.as_mut() {
            let mut n = [0.0f32; 3];
            for (c, key) in ["nx", "ny", "nz"].iter().enumerate() {
                n[c] = scalar(el, i, key)?
                    .ok_or_else(|| IoError::decode(path, format!("vertex {i} has no `{key}` property")))?;
            }
            normals.push(n);
        }
        if let (Some(uvs), Some((ku, kv))) = (uvs.as_mut(), uv_names) {
            let u = scalar(el, i, ku)?
                .ok_or_else(|| IoError::decode(path, format!("vertex {i} has no `{ku}`")))?;
            let v = scalar(el, i, kv)?
                .ok_or_else(|| IoError::decode(path, format!("vertex {i} has no `{kv}`")))?;
            uvs.push([u, v]);
        }
    }

    let n = positions.len() as i64;
    let mut indices = Vec::with_capacity(faces.len() * 2);
    for (f, el) in faces.iter().enumerate() {
        let list = PLY_INDEX_NAMES.iter().find_map(|k| el.get(*k)).ok_or_else(|| {
            IoError::decode(
                path,
                format!("face {f} has none of the properties {}", PLY_INDEX_NAMES.join(", ")),
            )
        })?;
        let list = ply_index_list(list).ok_or_else(|| {
            IoError::decode(path, format!("face {f}: the index list is not of an integer type"))
        })?;
        if list.len() < 3 {
            return Err(IoError::invalid(
                path,
                format!("face {f} has {} vertices (at least 3 needed)", list.len()),
            ));
        }
        if let Some(&bad) = list.iter().find(|&&i| i < 0 || i >= n) {
            return Err(IoError::invalid(
                path,
                format!("face {f} uses vertex index {bad}, but there are only {n} vertices"),
            ));
        }
        // Fan triangulation of the (assumed convex) polygon: (0, k, k + 1).
        for k in 1..list.len() - 1 {
            indices.push([list[0] as u32, list[k] as u32, list[k + 1] as u32]);
        }
    }
    Ok(MeshData { positions, normals, uvs, indices, material: None, name: None })
}

// ---------------------------------------------------------------------------------------------
// glTF 2.0
// ---------------------------------------------------------------------------------------------

/// Below this |det| a node's linear part is treated as singular (normals cannot be mapped).
const SINGULAR_DETERMINANT: f32 = 1e-12;

fn load_gltf(path: &Path) -> Result<Vec<MeshData>, IoError> {
    Ok(walk_gltf(path, &[])?.into_iter().map(|p| p.mesh).collect())
}

fn gltf_primitive(
    path: &Path,
    prim: &gltf::Primitive,
    buffers: &[gltf::buffer::Data],
    world_from_node: Mat4,
) -> Result<MeshData, IoError> {
    let reader = prim.reader(|b| buffers.get(b.index()).map(|d| &d.0[..]));
    let positions: Vec<[f32; 3]> = reader
        .read_positions()
        .ok_or_else(|| IoError::decode(path, format!("primitive {} has no POSITION", prim.index())))?
        .map(|p| world_from_node.transform_point3(Vec3::from_array(p)).to_array())
        .collect();
    let linear = Mat3::from_mat4(world_from_node);
    let det = linear.determinant();
    // Normals transform with the inverse transpose of the linear part, then are renormalised.
    let normals = match reader.read_normals() {
        Some(it) if det.abs() > SINGULAR_DETERMINANT => {
            let normal_from_node = linear.inverse().transpose();
            Some(
                it.map(|n| (normal_from_node * Vec3::from_array(n)).normalize_or_zero().to_array()).collect(),
            )
        }
        _ => None,
    };
    // glTF's v axis points down the image; MeshData's points up.
    let uvs = reader.read_tex_coords(0).map(|t| t.into_f32().map(|[u, v]| [u, 1.0 - v]).collect::<Vec<_>>());
    let flat: Vec<u32> = match reader.read_indices() {
        Some(ix) => ix.into_u32().collect(),
        None => (0..positions.len() as u32).collect(),
    };
    if !flat.len().is_multiple_of(3) {
        return Err(IoError::decode(
            path,
            format!("primitive {}: {} indices is not a multiple of 3", prim.index(), flat.len()),
        ));
    }
    // A mirroring transform (det < 0) flips the winding; swap two corners to keep it.
    let mirror = det < 0.0;
    let indices =
        flat.chunks_exact(3).map(|c| if mirror { [c[0], c[2], c[1]] } else { [c[0], c[1], c[2]] }).collect();
    Ok(MeshData { positions, normals, uvs, indices, material: None, name: None })
}

fn gltf_material(
    path: &Path,
    mat: &gltf::Material,
    images: &[gltf::image::Data],
    cache: &mut [Option<Image<Rgb>>],
) -> Result<MeshMaterial, IoError> {
    let pbr = mat.pbr_metallic_roughness();
    let f = pbr.base_color_factor();
    let base_color = Some(Rgb::new(f[0], f[1], f[2]));
    let base_color_texture = match pbr.base_color_texture() {
        None => None,
        Some(info) => {
            let idx = info.texture().source().index();
            let slot =
                cache.get_mut(idx).ok_or_else(|| IoError::decode(path, format!("image {idx} missing")))?;
            if slot.is_none() {
                let data =
                    images.get(idx).ok_or_else(|| IoError::decode(path, format!("image {idx} missing")))?;
                *slot = Some(gltf_image_to_linear(path, idx, data)?);
            }
            slot.clone()
        }
    };
    Ok(MeshMaterial { base_color, base_color_texture, double_sided: mat.double_sided() })
}

/// Decodes a glTF image (sRGB-encoded, glTF 2.0 §3.9.2) to linear RGB.
fn gltf_image_to_linear(path: &Path, idx: usize, data: &gltf::image::Data) -> Result<Image<Rgb>, IoError> {
    use gltf::image::Format;
    let channels = match data.format {
        Format::R8 => 1,
        Format::R8G8 => 2,
        Format::R8G8B8 => 3,
        Format::R8G8B8A8 => 4,
        other => {
            return Err(IoError::decode(
                path,
                format!(
                    "image {idx}: pixel format {other:?} unsupported (valid: R8, R8G8, R8G8B8, R8G8B8A8)"
                ),
            ))
        }
    };
    let (w, h) = (data.width as usize, data.height as usize);
    if w == 0 || h == 0 || data.pixels.len() != w * h * channels {
        return Err(IoError::decode(
            path,
            format!("image {idx}: {} bytes for {w}x{h}x{channels}", data.pixels.len()),
        ));
    }
    let table = srgb8_to_linear_table();
    let px = data
        .pixels
        .chunks_exact(channels)
        .map(|c| match channels {
            1 | 2 => Rgb::splat(table[c[0] as usize]),
            _ => Rgb::new(table[c[0] as usize], table[c[1] as usize], table[c[2] as usize]),
        })
        .collect();
    Image::from_vec(w, h, px).ok_or_else(|| IoError::decode(path, format!("image {idx}: size mismatch")))
}

/// A glTF triangle primitive placed relative to the one animated node above it, if any
/// ([`load_gltf_anchored`]).
#[derive(Clone, Debug)]
pub struct GltfPart {
    /// The primitive. With an `anchor`, in the anchor node's coordinates (the transforms of
    /// the nodes below the anchor down to the mesh's node applied); without, in the scene's
    /// coordinates like [`load_mesh`].
    pub mesh: MeshData,
    /// The animated node the primitive hangs under (the mesh's own node or an ancestor).
    pub anchor: Option<usize>,
    /// The product of the local transforms of the anchor's ancestors (`scene_from_parent`);
    /// identity without an anchor.
    pub scene_from_anchor_parent: Mat4,
}

/// Loads a glTF file's triangle primitives like [`load_mesh`] (default scene, same validation),
/// except that a primitive under one of the `animated` nodes is left in that node's
/// coordinates, so that the animated node's transform can be applied per time. A primitive
/// under two or more animated nodes (an animated node inside another) is an error naming
/// both: only one animated node per primitive is supported.
pub fn load_gltf_anchored(path: &Path, animated: &[usize]) -> Result<Vec<GltfPart>, IoError> {
    if MeshFormat::from_path(path)? != MeshFormat::Gltf {
        return Err(IoError::invalid(path, "not a glTF file (.gltf, .glb)"));
    }
    let out = walk_gltf(path, animated)?;
    if out.is_empty() {
        return Err(IoError::invalid(path, "the file contains no triangle mesh"));
    }
    for p in &out {
        validate(path, &p.mesh)?;
    }
    Ok(out)
}

/// Depth-first walk of the default scene's node hierarchy (world_from_node = parent · local,
/// glTF 2.0 §3.5.3): every triangle primitive, placed relative to the one `animated` node
/// above it if any (see [`load_gltf_anchored`]), else in scene coordinates.
fn walk_gltf(path: &Path, animated: &[usize]) -> Result<Vec<GltfPart>, IoError> {
    let (doc, buffers, images) = gltf::import(path).map_err(|e| IoError::decode(path, e))?;
    let scene = match doc.default_scene() {
        Some(s) => s,
        None => doc.scenes().next().ok_or_else(|| IoError::invalid(path, "the glTF file has no scene"))?,
    };
    let mut textures: Vec<Option<Image<Rgb>>> = vec![None; images.len()];
    let mut out = Vec::new();
    // (node, scene_from_parent, anchor, anchor_from_parent, nested animated nodes), where
    // anchor = (animated node, scene_from_anchor_parent).
    type Anchor = Option<(usize, Mat4)>;
    type Walk<'a> = (gltf::Node<'a>, Mat4, Anchor, Mat4, Option<(usize, usize)>);
    let mut stack: Vec<Walk> =
        scene.nodes().map(|n| (n, Mat4::IDENTITY, None, Mat4::IDENTITY, None)).collect();
    stack.reverse();
    let mut visited = 0usize;
    while let Some((node, parent, anchor, anchor_from_parent, mut nested)) = stack.pop() {
        visited += 1;
        if visited > doc.nodes().len() * 64 + 64 {
            return Err(IoError::invalid(path, "the node hierarchy is cyclic"));
        }
        let local = Mat4::from_cols_array_2d(&node.transform().matrix());
        let scene_from_node = parent * local;
        let (anchor, anchor_from_node) = if animated.contains(&node.index()) {
            if let Some((outer, _)) = anchor {
                nested = nested.or(Some((outer, node.index())));
            }
            (Some((node.index(), parent)), Mat4::IDENTITY)
        } else {
            (anchor, anchor_from_parent * local)
        };
        if let Some(mesh) = node.mesh() {
            if let Some((outer, inner)) = nested {
                return Err(IoError::invalid(
                    path,
                    format!(
                        "mesh {} hangs under animated node {inner} inside animated node {outer}: only \
                         one animated node above a mesh is supported",
                        mesh.index()
                    ),
                ));
            }
            let bake = if anchor.is_some() { anchor_from_node } else { scene_from_node };
            for prim in mesh.primitives() {
                if prim.mode() != gltf::mesh::Mode::Triangles {
                    continue;
                }
                let mut m = gltf_primitive(path, &prim, &buffers, bake)?;
                m.name = mesh.name().or(node.name()).map(str::to_string);
                m.material = Some(gltf_material(path, &prim.material(), &images, &mut textures)?);
                out.push(GltfPart {
                    mesh: m,
                    anchor: anchor.map(|(a, _)| a),
                    scene_from_anchor_parent: anchor.map_or(Mat4::IDENTITY, |(_, p)| p),
                });
            }
        }
        let children: Vec<_> = node.children().collect();
        for child in children.into_iter().rev() {
            stack.push((child, scene_from_node, anchor, anchor_from_node, nested));
        }
    }
    Ok(out)
}
