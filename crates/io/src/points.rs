//! Point clouds and PLY output: one reader of measured points (`x y z [nx ny nz] [red green
//! blue]`, ASCII or binary, as `inlay stereo` writes them or any scanner does) and one binary
//! PLY writer for points and triangle meshes (stereo clouds, visual hulls, fixtures).

use std::io::Write;
use std::path::Path;

use inlay_core::glam::DVec3;
use inlay_core::FileKind;

use crate::IoError;

/// Points in the world frame (metres) with optional unit normals and 8-bit colours.
#[derive(Clone, Debug, Default)]
pub struct PointCloud {
    /// Positions.
    pub points: Vec<DVec3>,
    /// Unit normals, one per point, when measured.
    pub normals: Option<Vec<DVec3>>,
    /// sRGB colours, one per point, when known.
    pub colours: Option<Vec<[u8; 3]>>,
}

/// Reads a PLY point cloud (ASCII or binary): the `vertex` element's `x y z` and, when all
/// three are present, `nx ny nz` and `red green blue`; other properties and faces are
/// ignored. Normals that are zero or not finite anywhere make the cloud's normals absent.
pub fn read_point_cloud(path: &Path) -> Result<PointCloud, IoError> {
    use ply_rs_bw::ply::DefaultElement;
    let bytes = crate::read_bytes(path, FileKind::Mesh)?;
    let parser = ply_rs_bw::parser::Parser::<DefaultElement>::new();
    let mut reader = ply_rs_bw::parser::Reader::new(std::io::Cursor::new(&bytes[..]));
    let header = parser.read_header(&mut reader).map_err(|e| IoError::decode(path, e))?;
    let vertex = header.elements.get("vertex").ok_or_else(|| IoError::decode(path, "no `vertex` element"))?;
    // Every vertex takes at least one byte per property: refuse counts the file cannot hold.
    let payload = (bytes.len() as u64).saturating_sub(reader.get_ref().position());
    if vertex.count as u64 > payload {
        return Err(IoError::decode(
            path,
            format!("truncated: the header declares {} vertices in {payload} bytes", vertex.count),
        ));
    }
    let payload = parser.read_payload(&mut reader, &header).map_err(|e| IoError::decode(path, e))?;
    let verts = payload.get("vertex").map(|v| v.as_slice()).unwrap_or(&[]);
    if verts.len() != vertex.count {
        return Err(IoError::decode(
            path,
            format!("truncated: the header declares {} vertices, found {}", vertex.count, verts.len()),
        ));
    }
    let has = |k: &str| vertex.properties.contains_key(k);
    let with_normals = has("nx") && has("ny") && has("nz");
    let with_colours = has("red") && has("green") && has("blue");
    let mut points = Vec::with_capacity(verts.len());
    let mut normals = with_normals.then(|| Vec::with_capacity(verts.len()));
    let mut colours = with_colours.then(|| Vec::with_capacity(verts.len()));
    for (i, el) in verts.iter().enumerate() {
        let get = |k: &str| -> Result<f64, IoError> {
            el.get(k)
                .and_then(crate::mesh::ply_scalar)
                .ok_or_else(|| IoError::decode(path, format!("vertex {i}: no scalar `{k}`")))
        };
        let p = DVec3::new(get("x")?, get("y")?, get("z")?);
        if !p.is_finite() {
            return Err(IoError::invalid(path, format!("vertex {i} is not finite")));
        }
        points.push(p);
        if let Some(ns) = normals.as_mut() {
            ns.push(DVec3::new(get("nx")?, get("ny")?, get("nz")?));
        }
        if let Some(cs) = colours.as_mut() {
            let c = |k: &str| get(k).map(|v| v.clamp(0.0, 255.0) as u8);
            cs.push([c("red")?, c("green")?, c("blue")?]);
        }
    }
    // Normals must be usable everywhere, else they are estimated.
    let normals = normals.and_then(|ns| {
        let ok = ns.iter().all(|n| n.is_finite() && n.length_squared() > 1e-12);
        ok.then(|| ns.into_iter().map(|n| n.normalize()).collect::<Vec<_>>())
    });
    Ok(PointCloud { points, normals, colours })
}

/// What [`write_ply`] writes: vertices with optional normals and colours, and triangles.
#[derive(Clone, Copy, Debug, Default)]
pub struct PlyOut<'a> {
    /// A `comment` line of the header (what wrote it, the frame).
    pub comment: &'a str,
    /// Vertex positions.
    pub positions: &'a [DVec3],
    /// Vertex normals (as many as positions).
    pub normals: Option<&'a [DVec3]>,
    /// Vertex colours (as many as positions).
    pub colours: Option<&'a [[u8; 3]]>,
    /// Triangles (vertex indices); empty for a point cloud.
    pub triangles: &'a [[u32; 3]],
}

/// Writes a binary little-endian PLY atomically: `float x y z`, then `float nx ny nz` and
/// `uchar red green blue` when given, then `list uchar int vertex_indices` faces. Refuses
/// non-finite values, mismatched lengths and out-of-range indices before writing.
pub fn write_ply(path: &Path, ply: &PlyOut) -> Result<(), IoError> {
    let n = ply.positions.len();
    if ply.normals.is_some_and(|v| v.len() != n) || ply.colours.is_some_and(|v| v.len() != n) {
        return Err(IoError::invalid(path, "normals or colours do not match the vertices (not written)"));
    }
    let bad = |v: &DVec3| !v.is_finite();
    if let Some(i) =
        ply.positions.iter().position(bad).or_else(|| ply.normals.and_then(|v| v.iter().position(bad)))
    {
        return Err(IoError::invalid(path, format!("vertex {i} is not finite (not written)")));
    }
    if let Some(t) =
        ply.triangles.iter().position(|t| t.iter().any(|&i| i as usize >= n || i > i32::MAX as u32))
    {
        return Err(IoError::invalid(
            path,
            format!("triangle {t} names a vertex that does not exist (not written)"),
        ));
    }
    crate::write_atomic(path, |w| {
        let os = |e: std::io::Error| IoError::new(path, e);
        let mut head = String::from("ply\nformat binary_little_endian 1.0\n");
        if !ply.comment.is_empty() {
            head += &format!("comment {}\n", ply.comment.replace('\n', " "));
        }
        head += &format!("element vertex {n}\nproperty float x\nproperty float y\nproperty float z\n");
        if ply.normals.is_some() {
            head += "property float nx\nproperty float ny\nproperty float nz\n";
        }
        if ply.colours.is_some() {
            head += "property uchar red\nproperty uchar green\nproperty uchar blue\n";
        }
        if !ply.triangles.is_empty() {
            head +=
                &format!("element face {}\nproperty list uchar int vertex_indices\n", ply.triangles.len());
        }
        head += "end_header\n";
        w.write_all(head.as_bytes()).map_err(os)?;
        let mut buf = Vec::with_capacity(n * 27 + ply.triangles.len() * 13);
        for i in 0..n {
            let p = ply.positions[i];
            for v in [p.x, p.y, p.z] {
                buf.extend_from_slice(&(v as f32).to_le_bytes());
            }
            if let Some(ns) = ply.normals {
                for v in [ns[i].x, ns[i].y, ns[i].z] {
                    buf.extend_from_slice(&(v as f32).to_le_bytes());
                }
            }
            if let Some(cs) = ply.colours {
                buf.extend_from_slice(&cs[i]);
            }
        }
        for t in ply.triangles {
            buf.push(3);
            for &i in t {
                buf.extend_from_slice(&(i as i32).to_le_bytes());
            }
        }
        w.write_all(&buf).map_err(os)
    })
}

/// Writes a point cloud ([`write_ply`] without faces).
pub fn write_point_cloud(path: &Path, cloud: &PointCloud, comment: &str) -> Result<(), IoError> {
    write_ply(
        path,
        &PlyOut {
            comment,
            positions: &cloud.points,
            normals: cloud.normals.as_deref(),
            colours: cloud.colours.as_deref(),
            triangles: &[],
        },
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clouds_and_meshes_round_trip() {
        let d = std::env::temp_dir().join(format!("inlay_io_points_{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        let cloud = PointCloud {
            points: vec![DVec3::new(0.5, -1.0, 2.0), DVec3::new(0.0, 0.25, 0.125)],
            normals: Some(vec![DVec3::Z, DVec3::X]),
            colours: Some(vec![[1, 2, 3], [250, 128, 0]]),
        };
        let p = d.join("c.ply");
        write_point_cloud(&p, &cloud, "test").unwrap();
        let back = read_point_cloud(&p).unwrap();
        assert_eq!(back.points, cloud.points);
        assert_eq!(back.normals, cloud.normals);
        assert_eq!(back.colours, cloud.colours);
        // A mesh reads back through the mesh loader with its faces.
        let m = d.join("m.ply");
        let tri = PlyOut {
            comment: "",
            positions: &cloud.points[..],
            triangles: &[[0, 1, 1]],
            ..Default::default()
        };
        write_ply(&m, &tri).unwrap();
        assert!(read_point_cloud(&m).unwrap().normals.is_none());
        // Refused before writing.
        let nan = PointCloud { points: vec![DVec3::NAN], ..Default::default() };
        assert!(write_point_cloud(&d.join("nan.ply"), &nan, "").is_err());
        let bad = PlyOut { positions: &cloud.points[..], triangles: &[[0, 1, 5]], ..Default::default() };
        assert!(write_ply(&d.join("bad.ply"), &bad).unwrap_err().to_string().contains("triangle 0"));
        assert!(!d.join("bad.ply").exists());
        let _ = std::fs::remove_dir_all(&d);
    }
}
