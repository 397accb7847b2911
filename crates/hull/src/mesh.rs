//! The hull's triangle mesh: vertex normals, volume, bounds, and the binary little-endian PLY
//! writer (`x y z nx ny nz` as float, faces as `uchar int` lists), written atomically through
//! inlay_io (whose mesh writers write OBJ only) and read back by `inlay_io::load_mesh`.

use std::path::Path;

use inlay_core::glam::DVec3;

use crate::bounds::Aabb;
use crate::HullError;

/// A triangle mesh with outward vertex normals.
#[derive(Clone, Debug, Default)]
pub struct HullMesh {
    /// Vertex positions (world, m).
    pub positions: Vec<[f64; 3]>,
    /// Unit vertex normals (area-weighted means of the faces'), outward.
    pub normals: Vec<[f64; 3]>,
    /// Triangles, counter-clockwise seen from outside.
    pub triangles: Vec<[u32; 3]>,
}

impl HullMesh {
    /// A mesh from positions and triangles; the normals are computed.
    pub fn new(positions: Vec<[f64; 3]>, triangles: Vec<[u32; 3]>) -> Self {
        let mut acc = vec![DVec3::ZERO; positions.len()];
        for t in &triangles {
            let [a, b, c] = t.map(|i| DVec3::from_array(positions[i as usize]));
            // The cross product's length is twice the area: area weighting.
            let n = (b - a).cross(c - a);
            for &i in t {
                acc[i as usize] += n;
            }
        }
        let normals = acc.iter().map(|n| n.try_normalize().unwrap_or(DVec3::Z).to_array()).collect();
        Self { positions, normals, triangles }
    }

    /// The enclosed volume (m³; divergence theorem over the triangles).
    pub fn volume(&self) -> f64 {
        self.triangles
            .iter()
            .map(|t| {
                let [a, b, c] = t.map(|i| DVec3::from_array(self.positions[i as usize]));
                a.dot(b.cross(c)) / 6.0
            })
            .sum()
    }

    /// The bounding box of the vertices; `None` for an empty mesh.
    pub fn bounds(&self) -> Option<Aabb> {
        let first = DVec3::from_array(*self.positions.first()?);
        let (lo, hi) = self.positions.iter().fold((first, first), |(lo, hi), p| {
            let p = DVec3::from_array(*p);
            (lo.min(p), hi.max(p))
        });
        Some(Aabb { min: lo.to_array(), max: hi.to_array() })
    }

    /// True when every edge is shared by exactly two triangles, once in each direction
    /// (closed and consistently oriented).
    pub fn is_closed(&self) -> bool {
        self.edge_defects() == (0, 0)
    }

    /// Directed edges used twice, and directed edges whose reverse no triangle uses.
    pub fn edge_defects(&self) -> (usize, usize) {
        let mut e: Vec<(u32, u32)> =
            self.triangles.iter().flat_map(|t| [(t[0], t[1]), (t[1], t[2]), (t[2], t[0])]).collect();
        e.sort_unstable();
        let twice = e.windows(2).filter(|w| w[0] == w[1]).count();
        let lone = e.iter().filter(|&&(a, b)| e.binary_search(&(b, a)).is_err()).count();
        (twice, lone)
    }

    /// Writes the mesh as a binary little-endian PLY with vertex normals, atomically
    /// ([`inlay_io::write_ply`]).
    pub fn write_ply(&self, path: &Path) -> Result<(), HullError> {
        if self.triangles.is_empty() {
            return Err(HullError::Invalid(format!("{}: the hull has no triangles", path.display())));
        }
        let v = |a: &[f64; 3]| inlay_core::glam::DVec3::from_array(*a);
        let positions: Vec<_> = self.positions.iter().map(v).collect();
        let normals: Vec<_> = self.normals.iter().map(v).collect();
        let ply = inlay_io::PlyOut {
            comment: "visual hull written by inlay",
            positions: &positions,
            normals: Some(&normals),
            colours: None,
            triangles: &self.triangles,
        };
        inlay_io::write_ply(path, &ply)?;
        Ok(())
    }
}
