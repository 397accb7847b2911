//! Measured points: a PLY point cloud in the world frame (`x y z [nx ny nz] [red green blue]`),
//! voxel down-sampling and normals by local plane fits.

use std::io::Write;
use std::path::Path;

use glam::DVec3;
use inlay_core::FileKind;
use inlay_io::IoError;
use rayon::prelude::*;

use crate::kdtree::KdTree;

/// Points in the world frame (m) with optional unit normals.
#[derive(Clone, Debug, Default)]
pub struct PointCloud {
    /// Positions.
    pub points: Vec<DVec3>,
    /// Unit normals, one per point, when measured.
    pub normals: Option<Vec<DVec3>>,
}

/// Reads a PLY point cloud (ASCII or binary): the `vertex` element's `x y z` and, when all
/// three are present, `nx ny nz`; other properties (colours, faces) are ignored. Normals that
/// are zero or not finite make the cloud's normals absent (they are then estimated).
pub fn read_ply_points(path: &Path) -> Result<PointCloud, IoError> {
    use ply_rs_bw::ply::{DefaultElement, Property};
    let bytes = inlay_io::read_bytes(path, FileKind::Mesh)?;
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
    let scalar = |p: &Property| -> Option<f64> {
        Some(match *p {
            Property::Char(v) => v as f64,
            Property::UChar(v) => v as f64,
            Property::Short(v) => v as f64,
            Property::UShort(v) => v as f64,
            Property::Int(v) => v as f64,
            Property::UInt(v) => v as f64,
            Property::Float(v) => v as f64,
            Property::Double(v) => v,
            _ => return None,
        })
    };
    let has = |k: &str| vertex.properties.contains_key(k);
    let with_normals = has("nx") && has("ny") && has("nz");
    let mut points = Vec::with_capacity(verts.len());
    let mut normals = with_normals.then(|| Vec::with_capacity(verts.len()));
    for (i, el) in verts.iter().enumerate() {
        let get = |k: &str| -> Result<f64, IoError> {
            el.get(k)
                .and_then(scalar)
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
    }
    // Normals must be usable everywhere, else they are estimated.
    let normals = normals.and_then(|ns| {
        let ok = ns.iter().all(|n| n.is_finite() && n.length_squared() > 1e-12);
        ok.then(|| ns.into_iter().map(|n| n.normalize()).collect::<Vec<_>>())
    });
    Ok(PointCloud { points, normals })
}

/// Writes a binary little-endian PLY of `x y z` (float) and, when present, `nx ny nz`,
/// atomically (fixtures and the Open3D comparison read it).
pub fn write_ply_points(path: &Path, cloud: &PointCloud) -> Result<(), IoError> {
    inlay_io::write_atomic(path, |w| {
        let io = |e: std::io::Error| IoError::new(path, e);
        let mut head = format!(
            "ply\nformat binary_little_endian 1.0\nelement vertex {}\nproperty float x\nproperty float y\nproperty float z\n",
            cloud.points.len()
        );
        if cloud.normals.is_some() {
            head.push_str("property float nx\nproperty float ny\nproperty float nz\n");
        }
        head.push_str("end_header\n");
        w.write_all(head.as_bytes()).map_err(io)?;
        for (i, p) in cloud.points.iter().enumerate() {
            let mut vals = vec![p.x, p.y, p.z];
            if let Some(ns) = &cloud.normals {
                vals.extend([ns[i].x, ns[i].y, ns[i].z]);
            }
            for v in vals {
                w.write_all(&(v as f32).to_le_bytes()).map_err(io)?;
            }
        }
        Ok(())
    })
}

/// A voxel-grid down-sample: one point per occupied cell of side `voxel` (the mean of its
/// points, with the normalised mean normal), keeping only cells holding at least
/// `min_count` points (isolated outliers fall in cells of their own). Cells are visited in
/// order of first occurrence, so the output is deterministic.
pub fn voxel_downsample(
    points: &[DVec3],
    normals: Option<&[DVec3]>,
    voxel: f64,
    min_count: usize,
) -> (Vec<DVec3>, Vec<Option<DVec3>>, Vec<usize>) {
    use std::collections::HashMap;
    let mut cells: HashMap<(i64, i64, i64), usize> = HashMap::with_capacity(points.len() / 4 + 1);
    let mut acc: Vec<(DVec3, DVec3, usize)> = Vec::new();
    for (i, p) in points.iter().enumerate() {
        let key = ((p.x / voxel).floor() as i64, (p.y / voxel).floor() as i64, (p.z / voxel).floor() as i64);
        let k = *cells.entry(key).or_insert_with(|| {
            acc.push((DVec3::ZERO, DVec3::ZERO, 0));
            acc.len() - 1
        });
        let n = normals.map(|ns| ns[i]).unwrap_or(DVec3::ZERO);
        // Normals of one cell may disagree in sign only across a thin wall; add them as they are.
        acc[k].0 += *p;
        acc[k].1 += n;
        acc[k].2 += 1;
    }
    let mut out_p = Vec::new();
    let mut out_n = Vec::new();
    let mut counts = Vec::new();
    for (s, n, c) in acc {
        if c >= min_count {
            out_p.push(s / c as f64);
            out_n.push((normals.is_some() && n.length_squared() > 1e-12).then(|| n.normalize()));
            counts.push(c);
        }
    }
    (out_p, out_n, counts)
}

/// The unit normal of the plane fitted to the `k` nearest points of each point (PCA: the
/// eigenvector of the smallest eigenvalue of the neighbourhood's covariance; Hoppe et al.
/// 1992), turned toward `toward(p)` when the cloud has no measured normal there.
pub fn estimate_normals(
    points: &[DVec3],
    tree: &KdTree,
    k: usize,
    toward: impl Fn(DVec3) -> DVec3 + Sync,
) -> Vec<DVec3> {
    points
        .par_iter()
        .map_init(Vec::new, |nn, &p| {
            tree.knn(p, k, nn);
            let n = plane_normal(nn.iter().map(|&(_, i)| tree.points()[i as usize]));
            if n.dot(toward(p)) < 0.0 {
                -n
            } else {
                n
            }
        })
        .collect()
}

/// The normal of the least-squares plane through points.
pub fn plane_normal(pts: impl Iterator<Item = DVec3> + Clone) -> DVec3 {
    let (mut c, mut n) = (DVec3::ZERO, 0.0);
    for p in pts.clone() {
        c += p;
        n += 1.0;
    }
    if n < 3.0 {
        return DVec3::Z;
    }
    c /= n;
    let mut m = nalgebra::Matrix3::<f64>::zeros();
    for p in pts {
        let d = p - c;
        let v = nalgebra::Vector3::new(d.x, d.y, d.z);
        m += v * v.transpose();
    }
    let eig = m.symmetric_eigen();
    let i = eig.eigenvalues.imin();
    let v = eig.eigenvectors.column(i);
    DVec3::new(v[0], v[1], v[2]).normalize_or(DVec3::Z)
}
