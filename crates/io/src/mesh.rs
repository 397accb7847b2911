//! Triangle meshes from OBJ (+ MTL), PLY (ASCII and binary) and glTF 2.0 (`.gltf`, `.glb`).

use std::path::Path;

use inlay_core::{Image, Rgb};

use crate::error::IoError;

/// Material data a mesh file carries (OBJ's MTL `Kd`/`map_Kd`, glTF's base colour).
#[derive(Clone, Debug, Default)]
pub struct MeshMaterial {
    /// Diffuse / base colour, linear RGB.
    pub base_color: Option<Rgb>,
    /// Base-colour texture, decoded to linear RGB.
    pub base_color_texture: Option<Image<Rgb>>,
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
}

/// Loads every triangle mesh in a file; the format follows the extension (`obj`, `ply`,
/// `gltf`, `glb`). Rejects NaN/infinite coordinates and out-of-range indices, naming the file.
pub fn load_mesh(path: &Path) -> Result<Vec<MeshData>, IoError> {
    let _ = path;
    Err(IoError::decode(path, "mesh loading is being written"))
}
