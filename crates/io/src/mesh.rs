//! Triangle meshes from OBJ (+ MTL), PLY (ASCII and binary) and glTF 2.0 (`.gltf`, `.glb`).
//!
//! Every loader produces [`MeshData`] with one index per vertex (positions, normals and uvs
//! aligned), triangles only, and texture coordinates with **v up** (OBJ and PLY store v up;
//! glTF stores v down and is flipped here). Every mesh passes the same validation
//! ([`validate`]): at least one triangle, finite coordinates, indices in range, attribute
//! arrays as long as the position array.

use std::cell::RefCell;
use std::path::{Path, PathBuf};

use glam::{Mat3, Mat4, Vec3};
use inlay_core::{limits, FileKind, Image, NameTable, Rgb};

use crate::error::{IoError, IoErrorKind};
use crate::input::read_bytes;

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

/// The meshes of one file, with the notes its loader has for the user (an OBJ's `mtllib`
/// that does not exist, …): the load succeeded, but the caller should show them.
#[derive(Clone, Debug, Default)]
pub struct MeshFile {
    /// The triangle meshes, at least one.
    pub meshes: Vec<MeshData>,
    /// Warnings, one line each, naming the file.
    pub notes: Vec<String>,
}

/// Loads every triangle mesh in a file; the format follows the extension (`obj`, `ply`,
/// `gltf`, `glb`). Rejects NaN/infinite coordinates and out-of-range indices, naming the file.
/// Every file (the mesh, its MTL libraries, textures and glTF buffers) is read within the
/// limits of [`inlay_core::limits`]: regular files only, sizes checked before allocating.
///
/// - OBJ: one [`MeshData`] per OBJ model (object/group); a missing MTL file is a note (the
///   materials are then absent), an unreadable or broken one and a missing `map_Kd` texture
///   are errors.
/// - PLY: one [`MeshData`]; element counts larger than the file could hold are refused
///   before parsing.
/// - glTF: one [`MeshData`] per triangle primitive reached from the default scene (the first
///   scene when none is marked default), with the node transforms applied.
pub fn load_mesh(path: &Path) -> Result<MeshFile, IoError> {
    let format = MeshFormat::from_path(path)?;
    let mut notes = Vec::new();
    let meshes = match format {
        MeshFormat::Obj => load_obj(path, &mut notes)?,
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
    Ok(MeshFile { meshes, notes })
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

fn load_obj(path: &Path, notes: &mut Vec<String>) -> Result<Vec<MeshData>, IoError> {
    let bytes = read_bytes(path, FileKind::Mesh)?;
    let dir = path.parent().unwrap_or(Path::new("."));
    // tobj calls the loader once per `mtllib`; it keeps going after a failed one, so the
    // first error is kept here and returned after the parse.
    let mtl_error: RefCell<Option<IoError>> = RefCell::new(None);
    let mtl_notes: RefCell<Vec<String>> = RefCell::new(Vec::new());
    let load_mtl = |name: &Path| -> tobj::MTLLoadResult {
        let p = dir.join(name);
        match read_bytes(&p, FileKind::Text) {
            Ok(text) => match check_mtl(&text) {
                Err(msg) => {
                    mtl_error.borrow_mut().get_or_insert_with(|| IoError::decode(&p, format!("MTL: {msg}")));
                    Err(tobj::LoadError::MaterialParseError)
                }
                Ok(()) => tobj::load_mtl_buf(&mut &text[..]).inspect_err(|e| {
                    mtl_error.borrow_mut().get_or_insert_with(|| IoError::decode(&p, format!("MTL: {e}")));
                }),
            },
            Err(e) if matches!(&e.kind, IoErrorKind::Os(os) if os.kind() == std::io::ErrorKind::NotFound) => {
                mtl_notes.borrow_mut().push(format!(
                    "{}: material library {} (mtllib) not found; its materials are missing",
                    path.display(),
                    p.display()
                ));
                Err(tobj::LoadError::OpenFileFailed)
            }
            Err(e) => {
                mtl_error.borrow_mut().get_or_insert(e);
                Err(tobj::LoadError::OpenFileFailed)
            }
        }
    };
    // One index per vertex, polygons triangulated, points and lines dropped.
    let opts = tobj::GPU_LOAD_OPTIONS;
    let (models, materials) =
        tobj::load_obj_buf(&mut &bytes[..], &opts, load_mtl).map_err(|e| IoError::decode(path, e))?;
    if let Some(e) = mtl_error.into_inner() {
        return Err(e);
    }
    notes.extend(mtl_notes.into_inner());
    // The MTL errors were handled above; what is left is "no material library at all".
    let materials = materials.unwrap_or_default();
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

/// What tobj's MTL parser takes on trust: a colour line (`Ka`, `Kd`, `Ks`, `Ke`) with fewer
/// than three numbers makes it panic, so such lines are refused here first.
fn check_mtl(text: &[u8]) -> Result<(), String> {
    for (n, line) in text.split(|&b| b == b'\n').enumerate() {
        let line = String::from_utf8_lossy(line);
        let mut words = line.split_whitespace();
        if let Some(key @ ("Ka" | "Kd" | "Ks" | "Ke")) = words.next() {
            if words.count() < 3 {
                return Err(format!("line {}: `{key}` needs three numbers (r g b)", n + 1));
            }
        }
    }
    Ok(())
}

// ---------------------------------------------------------------------------------------------
// PLY
// ---------------------------------------------------------------------------------------------

/// Vertex property names for texture coordinates PLY writers use, in order of preference.
pub(crate) const PLY_UV_NAMES: &[(&str, &str)] = &[("u", "v"), ("s", "t"), ("texture_u", "texture_v")];
/// Face property names for the index list.
pub(crate) const PLY_INDEX_NAMES: &[&str] = &["vertex_indices", "vertex_index"];

/// A PLY scalar property as f64 (None for a list).
pub(crate) fn ply_scalar(p: &ply_rs_bw::ply::Property) -> Option<f64> {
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

/// Bytes the parser keeps per parsed element and per property (a map entry with its key):
/// an estimate, so that the memory a header asks for is checked before parsing.
const PLY_ELEMENT_BYTES: u64 = 64;
const PLY_PROPERTY_BYTES: u64 = 96;

/// Checks a PLY header's element counts before the payload is parsed: the payload (of
/// `payload_len` bytes) must be able to hold them (a binary scalar takes its size, a list at
/// least its count; an ASCII value at least two characters), and the parsed elements must fit
/// the allocation limit.
fn check_ply_header(path: &Path, header: &ply_rs_bw::ply::Header, payload_len: u64) -> Result<(), IoError> {
    use ply_rs_bw::ply::{Encoding, PropertyType, ScalarType};
    let scalar_size = |t: &ScalarType| -> u64 {
        match t {
            ScalarType::Char | ScalarType::UChar => 1,
            ScalarType::Short | ScalarType::UShort => 2,
            ScalarType::Int | ScalarType::UInt | ScalarType::Float => 4,
            ScalarType::Double => 8,
        }
    };
    let mut min_total = 0u64;
    let mut memory = 0u64;
    for el in header.elements.values() {
        let per_element: u64 = el
            .properties
            .values()
            .map(|p| match (&header.encoding, &p.data_type) {
                (Encoding::Ascii, _) => 2,
                (_, PropertyType::Scalar(t)) => scalar_size(t),
                (_, PropertyType::List(count, _)) => scalar_size(count),
            })
            .sum();
        let count = el.count as u64;
        min_total = min_total.saturating_add(count.saturating_mul(per_element.max(1)));
        let props = el.properties.len() as u64;
        memory = memory.saturating_add(count.saturating_mul(PLY_ELEMENT_BYTES + PLY_PROPERTY_BYTES * props));
        if min_total > payload_len {
            return Err(IoError::decode(
                path,
                format!(
                    "the header declares {count} `{}` elements; the {payload_len} bytes after it cannot \
                     hold them (truncated or corrupt)",
                    el.name
                ),
            ));
        }
    }
    limits::current()
        .check_alloc("PLY elements: parsed size in bytes", memory)
        .map_err(|e| IoError::new(path, e))
}

fn load_ply(path: &Path) -> Result<MeshData, IoError> {
    use ply_rs_bw::ply::{DefaultElement, Encoding};
    let bytes = read_bytes(path, FileKind::Mesh)?;
    let parser = ply_rs_bw::parser::Parser::<DefaultElement>::new();
    let mut reader = ply_rs_bw::parser::Reader::new(std::io::Cursor::new(&bytes[..]));
    let header = parser.read_header(&mut reader).map_err(|e| IoError::decode(path, e))?;
    let start = (reader.get_ref().position() as usize).min(bytes.len());
    let payload_len = (bytes.len() - start) as u64;
    check_ply_header(path, &header, payload_len)?;
    let tables = match header.encoding {
        Encoding::Ascii => {
            crate::ply_ascii::read_tables(path, &header, &bytes[start..], PLY_UV_NAMES, PLY_INDEX_NAMES)?
        }
        _ => ply_tables(
            path,
            &header,
            &parser.read_payload(&mut reader, &header).map_err(|e| IoError::decode(path, e))?,
        )?,
    };
    mesh_from_ply_tables(path, tables)
}

/// The mesh tables of a payload ply-rs parsed (binary PLYs; [`crate::ply_ascii`] reads ASCII).
pub(crate) fn ply_tables(
    path: &Path,
    header: &ply_rs_bw::ply::Header,
    payload: &ply_rs_bw::ply::Payload<ply_rs_bw::ply::DefaultElement>,
) -> Result<crate::ply_ascii::PlyTables, IoError> {
    use ply_rs_bw::ply::DefaultElement;
    // The parser reads as many elements as the header declares; check the counts anyway so a
    // short payload is always reported as truncation.
    for el in header.elements.values() {
        let got = payload.get(&el.name).map_or(0, |v| v.len());
        if got != el.count {
            return Err(IoError::decode(
                path,
                format!("truncated: header declares {} {} elements, found {got}", el.count, el.name),
            ));
        }
    }
    let vertices = payload.get("vertex").ok_or_else(|| IoError::decode(path, "no `vertex` element"))?;
    let faces = payload.get("face").map(|v| v.as_slice()).unwrap_or(&[]);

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

    let mut t = crate::ply_ascii::PlyTables {
        positions: Vec::with_capacity(vertices.len()),
        normals: has_normals.then(|| Vec::with_capacity(vertices.len())),
        uvs: uv_names.map(|_| Vec::with_capacity(vertices.len())),
        ..Default::default()
    };
    for (i, el) in vertices.iter().enumerate() {
        let mut p = [0.0f32; 3];
        for (c, key) in ["x", "y", "z"].iter().enumerate() {
            p[c] = scalar(el, i, key)?
                .ok_or_else(|| IoError::decode(path, format!("vertex {i} has no `{key}` property")))?;
        }
        t.positions.push(p);
        if let Some(normals) = t.normals.as_mut() {
            let mut n = [0.0f32; 3];
            for (c, key) in ["nx", "ny", "nz"].iter().enumerate() {
                n[c] = scalar(el, i, key)?
                    .ok_or_else(|| IoError::decode(path, format!("vertex {i} has no `{key}` property")))?;
            }
            normals.push(n);
        }
        if let (Some(uvs), Some((ku, kv))) = (t.uvs.as_mut(), uv_names) {
            let u = scalar(el, i, ku)?
                .ok_or_else(|| IoError::decode(path, format!("vertex {i} has no `{ku}`")))?;
            let v = scalar(el, i, kv)?
                .ok_or_else(|| IoError::decode(path, format!("vertex {i} has no `{kv}`")))?;
            uvs.push([u, v]);
        }
    }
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
        t.face_indices.extend(list);
        t.face_ends.push(t.face_indices.len());
    }
    Ok(t)
}

/// The mesh of a PLY's tables: every face checked (at least three vertices, indices in range)
/// and fan-triangulated.
fn mesh_from_ply_tables(path: &Path, t: crate::ply_ascii::PlyTables) -> Result<MeshData, IoError> {
    let n = t.positions.len() as i64;
    let mut indices = Vec::with_capacity(t.face_ends.len() * 2);
    let mut start = 0;
    for (f, &end) in t.face_ends.iter().enumerate() {
        let list = &t.face_indices[start..end];
        start = end;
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
    Ok(MeshData {
        positions: t.positions,
        normals: t.normals,
        uvs: t.uvs,
        indices,
        material: None,
        name: None,
    })
}

// ---------------------------------------------------------------------------------------------
// glTF 2.0
// ---------------------------------------------------------------------------------------------

/// Below this |det| a node's linear part is treated as singular (normals cannot be mapped).
const SINGULAR_DETERMINANT: f32 = 1e-12;

fn load_gltf(path: &Path) -> Result<Vec<MeshData>, IoError> {
    Ok(walk_gltf(path, &[])?.into_iter().map(|p| p.mesh).collect())
}

/// A glTF document and its buffers' bytes, every one read within the limits.
pub(crate) struct GltfSource {
    /// The validated document.
    pub doc: gltf::Document,
    /// The bytes of each buffer (at least its `byteLength`).
    pub buffers: Vec<Vec<u8>>,
    /// The folder relative URIs resolve against.
    pub base: PathBuf,
}

/// Reads a `.gltf` or `.glb` and its buffers: the file and every external buffer through the
/// bounded reader, each declared `byteLength` checked against the allocation limit first.
pub(crate) fn read_gltf(path: &Path) -> Result<GltfSource, IoError> {
    let bytes = read_bytes(path, FileKind::Mesh)?;
    let gltf::Gltf { document, mut blob } =
        gltf::Gltf::from_slice_without_validation(&bytes).map_err(|e| IoError::decode(path, e))?;
    drop(bytes);
    // gltf-json's validation indexes the accessors with each POSITION before checking it
    // (and panics on a bad one), so that index is checked first.
    let root = document.into_json();
    for (m, mesh) in root.meshes.iter().enumerate() {
        for (p, prim) in mesh.primitives.iter().enumerate() {
            let position = gltf::json::validation::Checked::Valid(gltf::Semantic::Positions);
            if let Some(i) = prim.attributes.get(&position) {
                if i.value() >= root.accessors.len() {
                    return Err(IoError::decode(
                        path,
                        format!(
                            "meshes[{m}].primitives[{p}]: POSITION accessor {} does not exist",
                            i.value()
                        ),
                    ));
                }
            }
        }
    }
    // Enumerations validation lets through as invalid, which gltf's accessors then unwrap.
    use gltf::json::validation::Checked;
    for (m, mesh) in root.meshes.iter().enumerate() {
        for (p, prim) in mesh.primitives.iter().enumerate() {
            if prim.mode == Checked::Invalid {
                return Err(IoError::decode(
                    path,
                    format!("meshes[{m}].primitives[{p}].mode is not a glTF mode"),
                ));
            }
        }
    }
    for (a, anim) in root.animations.iter().enumerate() {
        for (c, channel) in anim.channels.iter().enumerate() {
            // gltf-json validates a channel's sampler but not its target.
            if channel.target.node.value() >= root.nodes.len() {
                return Err(IoError::decode(
                    path,
                    format!(
                        "animations[{a}].channels[{c}].target.node {} does not exist",
                        channel.target.node.value()
                    ),
                ));
            }
            if channel.target.path == Checked::Invalid {
                return Err(IoError::decode(
                    path,
                    format!("animations[{a}].channels[{c}].target.path: valid: translation, rotation, scale, weights"),
                ));
            }
        }
        for (k, sampler) in anim.samplers.iter().enumerate() {
            if sampler.interpolation == Checked::Invalid {
                return Err(IoError::decode(
                    path,
                    format!("animations[{a}].samplers[{k}].interpolation: valid: LINEAR, STEP, CUBICSPLINE"),
                ));
            }
        }
    }
    // gltf's `Image::source` unwraps what validation does not check: a uri, or a bufferView
    // with its mimeType.
    for (i, image) in root.images.iter().enumerate() {
        let ok = match (&image.uri, &image.buffer_view) {
            (Some(_), None) => true,
            (None, Some(_)) => image.mime_type.is_some(),
            _ => false,
        };
        if !ok {
            return Err(IoError::decode(
                path,
                format!("images[{i}] needs a `uri`, or a `bufferView` with a `mimeType`"),
            ));
        }
    }
    let doc = gltf::Document::from_json(root).map_err(|e| IoError::decode(path, e))?;
    let base = path.parent().unwrap_or(Path::new(".")).to_path_buf();
    let mut buffers = Vec::with_capacity(doc.buffers().len());
    for b in doc.buffers() {
        let i = b.index();
        limits::current()
            .check_alloc(format!("glTF buffer {i}: byteLength"), b.length() as u64)
            .map_err(|e| IoError::new(path, e))?;
        let mut data = match b.source() {
            gltf::buffer::Source::Bin => blob.take().ok_or_else(|| {
                IoError::decode(path, format!("buffer {i} refers to a missing GLB binary chunk"))
            })?,
            gltf::buffer::Source::Uri(uri) => {
                read_uri(path, &base, uri, FileKind::Mesh, &format!("buffer {i}"))?
            }
        };
        if data.len() < b.length() {
            return Err(IoError::decode(
                path,
                format!("buffer {i} holds {} bytes, but its byteLength is {}", data.len(), b.length()),
            ));
        }
        while !data.len().is_multiple_of(4) {
            data.push(0);
        }
        buffers.push(data);
    }
    Ok(GltfSource { doc, buffers, base })
}

/// The bytes a glTF URI names: a base64 `data:` URI, or a file (`file:` or relative to `base`,
/// percent-decoded) read within the limits of `kind`.
fn read_uri(path: &Path, base: &Path, uri: &str, kind: FileKind, what: &str) -> Result<Vec<u8>, IoError> {
    if let Some(rest) = uri.strip_prefix("data:") {
        let data = rest.split_once(";base64,").map(|(_, d)| d).ok_or_else(|| {
            IoError::decode(path, format!("{what}: a data URI must be base64 (`data:…;base64,…`)"))
        })?;
        return base64::decode(data)
            .map_err(|e| IoError::decode(path, format!("{what}: the data URI is not valid base64 ({e})")));
    }
    let file = if let Some(p) = uri.strip_prefix("file://").or_else(|| uri.strip_prefix("file:")) {
        PathBuf::from(p)
    } else if uri.contains(':') {
        return Err(IoError::decode(
            path,
            format!("{what}: URI scheme of {uri:?} unsupported (data:, file: or a relative path)"),
        ));
    } else {
        let decoded = percent_decode(uri).ok_or_else(|| {
            IoError::decode(path, format!("{what}: URI {uri:?} is not valid percent-encoded UTF-8"))
        })?;
        base.join(decoded)
    };
    read_bytes(&file, kind)
}

/// Decodes `%XX` escapes; None for a malformed escape or a result that is not UTF-8.
fn percent_decode(s: &str) -> Option<String> {
    let b = s.as_bytes();
    let mut out = Vec::with_capacity(b.len());
    let mut i = 0;
    while i < b.len() {
        if b[i] == b'%' {
            let hex = std::str::from_utf8(b.get(i + 1..i + 3)?).ok()?;
            out.push(u8::from_str_radix(hex, 16).ok()?);
            i += 3;
        } else {
            out.push(b[i]);
            i += 1;
        }
    }
    String::from_utf8(out).ok()
}

/// The component types and shapes gltf's reader accepts for one use of an accessor (it
/// panics on any other); empty: any.
pub(crate) type AccessorTypes = &'static [(gltf::accessor::DataType, gltf::accessor::Dimensions)];

/// Accessor types of positions and normals, and of texture coordinates, indices and key times.
pub(crate) mod accessor_types {
    use super::AccessorTypes;
    use gltf::accessor::DataType::{F32, I16, I8, U16, U32, U8};
    use gltf::accessor::Dimensions::{Scalar, Vec2, Vec3, Vec4};
    /// POSITION, NORMAL, translation and scale keys.
    pub const VEC3_F32: AccessorTypes = &[(F32, Vec3)];
    /// TEXCOORD_n.
    pub const TEX_COORDS: AccessorTypes = &[(F32, Vec2), (U8, Vec2), (U16, Vec2)];
    /// Indices.
    pub const INDICES: AccessorTypes = &[(U8, Scalar), (U16, Scalar), (U32, Scalar)];
    /// Key times.
    pub const SCALAR_F32: AccessorTypes = &[(F32, Scalar)];
    /// Rotation keys.
    pub const ROTATIONS: AccessorTypes = &[(F32, Vec4), (I8, Vec4), (U8, Vec4), (I16, Vec4), (U16, Vec4)];
    /// Morph-target weight keys.
    pub const WEIGHTS: AccessorTypes =
        &[(F32, Scalar), (I8, Scalar), (U8, Scalar), (I16, Scalar), (U16, Scalar)];
}

/// Checks that an accessor's data lies inside its buffer views and buffers and that its
/// element count fits the allocation limit, so that reading it can neither fail silently
/// (gltf's reader returns fewer items) nor allocate what the file does not hold.
pub(crate) fn check_accessor(
    path: &Path,
    src: &GltfSource,
    acc: &gltf::Accessor,
    what: &str,
    types: AccessorTypes,
) -> Result<(), IoError> {
    let bad = |m: String| IoError::decode(path, format!("{what} (accessor {}): {m}", acc.index()));
    let shape = (acc.data_type(), acc.dimensions());
    if !types.is_empty() && !types.contains(&shape) {
        return Err(bad(format!(
            "a {:?} {:?} accessor cannot be read here (valid: {types:?})",
            shape.1, shape.0
        )));
    }
    let size = acc.size();
    let count = acc.count();
    if count == 0 {
        return Err(bad("count is 0".into()));
    }
    // The reader yields items of at most 16 bytes (a VEC4 of f32) widened to at most 32.
    limits::current()
        .check_alloc(format!("glTF accessor {}: bytes", acc.index()), (count as u64).saturating_mul(32))
        .map_err(|e| IoError::new(path, e))?;
    let span = |view: gltf::buffer::View, offset: usize, n: usize, item: usize| -> Result<(), IoError> {
        let stride = view.stride().unwrap_or(item);
        if stride < item {
            return Err(bad(format!("byteStride {stride} is less than the element size {item}")));
        }
        let end =
            (n - 1).checked_mul(stride).and_then(|x| x.checked_add(offset)).and_then(|x| x.checked_add(item));
        if end.is_none_or(|e| e > view.length()) {
            return Err(bad(format!(
                "{n} elements from offset {offset} overrun buffer view {}",
                view.index()
            )));
        }
        let buffer_len = src.buffers.get(view.buffer().index()).map_or(0, Vec::len);
        if view.offset().checked_add(view.length()).is_none_or(|e| e > buffer_len) {
            return Err(bad(format!(
                "buffer view {} overruns buffer {}",
                view.index(),
                view.buffer().index()
            )));
        }
        Ok(())
    };
    if let Some(view) = acc.view() {
        span(view, acc.offset(), count, size)?;
    }
    if let Some(sparse) = acc.sparse() {
        let n = sparse.count();
        if n == 0 || n > count {
            return Err(bad(format!("sparse count {n} must be 1 to {count}")));
        }
        span(sparse.indices().view(), sparse.indices().offset(), n, sparse.indices().index_type().size())?;
        span(sparse.values().view(), sparse.values().offset(), n, size)?;
    }
    Ok(())
}

fn gltf_primitive(
    path: &Path,
    src: &GltfSource,
    prim: &gltf::Primitive,
    world_from_node: Mat4,
) -> Result<MeshData, IoError> {
    let what = |s: &str| format!("primitive {} {s}", prim.index());
    for (semantic, acc) in prim.attributes() {
        use gltf::Semantic as S;
        let types = match semantic {
            S::Positions | S::Normals => accessor_types::VEC3_F32,
            S::TexCoords(0) => accessor_types::TEX_COORDS,
            _ => &[],
        };
        check_accessor(path, src, &acc, &what(&format!("{semantic:?}")), types)?;
    }
    if let Some(acc) = prim.indices() {
        check_accessor(path, src, &acc, &what("indices"), accessor_types::INDICES)?;
    }
    let reader = prim.reader(|b| src.buffers.get(b.index()).map(|d| &d[..]));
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
    src: &GltfSource,
    mat: &gltf::Material,
    cache: &mut [Option<Image<Rgb>>],
) -> Result<MeshMaterial, IoError> {
    let pbr = mat.pbr_metallic_roughness();
    let f = pbr.base_color_factor();
    let base_color = Some(Rgb::new(f[0], f[1], f[2]));
    let base_color_texture = match pbr.base_color_texture() {
        None => None,
        Some(info) => {
            let image = info.texture().source();
            let idx = image.index();
            let slot =
                cache.get_mut(idx).ok_or_else(|| IoError::decode(path, format!("image {idx} missing")))?;
            if slot.is_none() {
                *slot = Some(gltf_image(path, src, &image)?);
            }
            slot.clone()
        }
    };
    Ok(MeshMaterial { base_color, base_color_texture, double_sided: mat.double_sided() })
}

/// Decodes a glTF image (PNG or JPEG, sRGB-encoded, glTF 2.0 §3.9.2) to linear RGB, within
/// the limits: an external file through the bounded reader, its size checked before decoding.
fn gltf_image(path: &Path, src: &GltfSource, image: &gltf::Image) -> Result<Image<Rgb>, IoError> {
    let idx = image.index();
    let what = format!("image {idx}");
    let (bytes, name) = match image.source() {
        gltf::image::Source::View { view, .. } => {
            let buffer = src.buffers.get(view.buffer().index()).map_or(&[][..], |b| &b[..]);
            let bytes = view
                .offset()
                .checked_add(view.length())
                .and_then(|end| buffer.get(view.offset()..end))
                .ok_or_else(|| {
                    IoError::decode(path, format!("{what}: buffer view {} overruns its buffer", view.index()))
                })?;
            (bytes.to_vec(), path.to_path_buf())
        }
        gltf::image::Source::Uri { uri, .. } => {
            let bytes = read_uri(path, &src.base, uri, FileKind::Image, &what)?;
            let name = if uri.starts_with("data:") { path.to_path_buf() } else { src.base.join(uri) };
            (bytes, name)
        }
    };
    let img = crate::image_io::decode_8bit_bytes(&name, &bytes)
        .map_err(|e| IoError::decode(path, format!("{what}: {}", kind_message(&e.kind))))?;
    Ok(crate::image_io::srgb_to_linear_image(&img))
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
    let src = read_gltf(path)?;
    let doc = &src.doc;
    let scene = match doc.default_scene() {
        Some(s) => s,
        None => doc.scenes().next().ok_or_else(|| IoError::invalid(path, "the glTF file has no scene"))?,
    };
    let mut textures: Vec<Option<Image<Rgb>>> = vec![None; doc.images().len()];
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
                let mut m = gltf_primitive(path, &src, &prim, bake)?;
                m.name = mesh.name().or(node.name()).map(str::to_string);
                m.material = Some(gltf_material(path, &src, &prim.material(), &mut textures)?);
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
