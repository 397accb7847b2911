//! Mesh writers: Wavefront OBJ (positions, optional normals and texture coordinates, one
//! index per vertex as [`MeshData`] stores them).

use std::io::Write;
use std::path::Path;

use crate::atomic::write_atomic;
use crate::error::IoError;
use crate::mesh::MeshData;

/// Writes `mesh` as an OBJ file (`v`, `vt`, `vn`, `f a/a/a`), atomically. Texture
/// coordinates are written v up, as OBJ stores them. Fails on an empty or inconsistent mesh.
pub fn write_obj(path: &Path, mesh: &MeshData) -> Result<(), IoError> {
    let n = mesh.positions.len();
    if mesh.indices.is_empty() {
        return Err(IoError::invalid(path, "mesh has no triangles"));
    }
    if mesh.indices.iter().flatten().any(|&i| i as usize >= n) {
        return Err(IoError::invalid(path, "triangle index out of range"));
    }
    let normals = mesh.normals.as_ref().filter(|v| v.len() == n);
    let uvs = mesh.uvs.as_ref().filter(|v| v.len() == n);
    if mesh.normals.is_some() != normals.is_some() || mesh.uvs.is_some() != uvs.is_some() {
        return Err(IoError::invalid(path, "attribute arrays differ in length from positions"));
    }
    // A non-finite vertex is a failed computation (a simulation that blew up): not written.
    let attrs = [("position", Some(&mesh.positions)), ("normal", normals)];
    for (what, values) in attrs {
        let bad = values.and_then(|v| v.iter().enumerate().find(|(_, p)| p.iter().any(|c| !c.is_finite())));
        if let Some((i, p)) = bad {
            return Err(IoError::invalid(
                path,
                format!("vertex {i} {what} {p:?} is not finite (not written)"),
            ));
        }
    }
    if let Some((i, t)) =
        uvs.and_then(|v| v.iter().enumerate().find(|(_, t)| t.iter().any(|c| !c.is_finite())))
    {
        return Err(IoError::invalid(
            path,
            format!("vertex {i} texture coordinate {t:?} is not finite (not written)"),
        ));
    }
    write_atomic(path, |w| {
        let os = |e: std::io::Error| IoError::new(path, e);
        writeln!(w, "# written by inlay").map_err(os)?;
        if let Some(name) = &mesh.name {
            writeln!(w, "o {name}").map_err(os)?;
        }
        for p in &mesh.positions {
            writeln!(w, "v {} {} {}", p[0], p[1], p[2]).map_err(os)?;
        }
        if let Some(uvs) = uvs {
            for t in uvs {
                writeln!(w, "vt {} {}", t[0], t[1]).map_err(os)?;
            }
        }
        if let Some(normals) = normals {
            for v in normals {
                writeln!(w, "vn {} {} {}", v[0], v[1], v[2]).map_err(os)?;
            }
        }
        for t in &mesh.indices {
            let [a, b, c] = t.map(|i| i + 1);
            match (uvs.is_some(), normals.is_some()) {
                (true, true) => writeln!(w, "f {a}/{a}/{a} {b}/{b}/{b} {c}/{c}/{c}"),
                (true, false) => writeln!(w, "f {a}/{a} {b}/{b} {c}/{c}"),
                (false, true) => writeln!(w, "f {a}//{a} {b}//{b} {c}//{c}"),
                (false, false) => writeln!(w, "f {a} {b} {c}"),
            }
            .map_err(os)?;
        }
        Ok(())
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn obj_round_trips_through_the_loader() {
        let mesh = MeshData {
            positions: vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 1.0, 0.5], [0.0, 1.0, 0.25]],
            normals: Some(vec![[0.0, 0.0, 1.0]; 4]),
            uvs: Some(vec![[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]),
            indices: vec![[0, 1, 2], [0, 2, 3]],
            material: None,
            name: Some("quad".into()),
        };
        let dir = std::env::temp_dir().join(format!("inlay_obj_write_{}", std::process::id()));
        let path = dir.join("quad.obj");
        write_obj(&path, &mesh).expect("write");
        let back = crate::mesh::load_mesh(&path).expect("read").meshes;
        let _ = std::fs::remove_dir_all(&dir);
        assert_eq!(back.len(), 1);
        let b = &back[0];
        assert_eq!(b.indices.len(), 2);
        assert_eq!(b.positions.len(), 4);
        // Vertex order may be rebuilt by the loader: compare triangles by their coordinates.
        for (ta, tb) in mesh.indices.iter().zip(&b.indices) {
            for (ia, ib) in ta.iter().zip(tb) {
                assert_eq!(mesh.positions[*ia as usize], b.positions[*ib as usize]);
                assert_eq!(mesh.uvs.as_ref().unwrap()[*ia as usize], b.uvs.as_ref().unwrap()[*ib as usize]);
            }
        }
        assert!(write_obj(&path, &MeshData::default()).is_err());
    }

    #[test]
    fn non_finite_vertices_are_not_written() {
        let dir = std::env::temp_dir().join(format!("inlay_obj_nan_{}", std::process::id()));
        let path = dir.join("cloth.obj");
        let mut mesh = MeshData {
            positions: vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
            indices: vec![[0, 1, 2]],
            ..Default::default()
        };
        mesh.positions[2][2] = f32::NEG_INFINITY;
        let e = write_obj(&path, &mesh).unwrap_err().to_string();
        assert!(e.contains("vertex 2 position") && e.contains("not finite"), "{e}");
        assert!(!path.exists());
        let _ = std::fs::remove_dir_all(&dir);
    }
}
