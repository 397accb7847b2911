//! One frame of cloth as a render mesh.

use glam::DVec3;
use serde::{Deserialize, Serialize};

/// The cloth at one frame: a triangle mesh with per-vertex normals and texture coordinates.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ClothFrame {
    /// Time in frames (the start of this frame's exposure interval).
    pub time: f64,
    /// Vertex positions, world, metres.
    pub positions: Vec<[f32; 3]>,
    /// Unit vertex normals (area-weighted face normals; the side the cloth's local +Z faced).
    pub normals: Vec<[f32; 3]>,
    /// Triangles, counter-clockwise seen from the normal side.
    pub indices: Vec<[u32; 3]>,
    /// Texture coordinates (u along local x, v along local y, v up), in [0, 1].
    pub uvs: Vec<[f32; 2]>,
}

impl ClothFrame {
    /// The mesh of an `nx × ny` grid of positions (vertex `j · nx + i`).
    pub fn from_grid(x: &[DVec3], nx: usize, ny: usize, time: f64) -> Self {
        let mut indices = Vec::with_capacity(2 * (nx - 1) * (ny - 1));
        for j in 0..ny - 1 {
            for i in 0..nx - 1 {
                let a = (j * nx + i) as u32;
                let b = a + 1;
                let c = a + 1 + nx as u32;
                let d = a + nx as u32;
                indices.push([a, b, c]);
                indices.push([a, c, d]);
            }
        }
        let mut n = vec![DVec3::ZERO; x.len()];
        for t in &indices {
            let [a, b, c] = t.map(|k| x[k as usize]);
            let fnorm = (b - a).cross(c - a); // length = twice the area: area weighting
            for &k in t {
                n[k as usize] += fnorm;
            }
        }
        let uvs = (0..ny)
            .flat_map(|j| (0..nx).map(move |i| [i as f32 / (nx - 1) as f32, j as f32 / (ny - 1) as f32]))
            .collect();
        Self {
            time,
            positions: x.iter().map(|p| p.as_vec3().to_array()).collect(),
            normals: n.iter().map(|v| v.normalize_or(DVec3::Z).as_vec3().to_array()).collect(),
            indices,
            uvs,
        }
    }

    /// True when every position and normal is finite (what a mesh file may hold).
    pub fn is_finite(&self) -> bool {
        self.positions.iter().chain(&self.normals).flatten().all(|v| v.is_finite())
    }

    /// The frame as mesh data for the renderer or an OBJ writer.
    pub fn to_mesh_data(&self) -> inlay_io::MeshData {
        inlay_io::MeshData {
            positions: self.positions.clone(),
            normals: Some(self.normals.clone()),
            uvs: Some(self.uvs.clone()),
            indices: self.indices.clone(),
            material: None,
            name: Some("cloth".into()),
        }
    }
}
