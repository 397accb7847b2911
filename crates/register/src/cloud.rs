//! Measured points ([`inlay_io::PointCloud`], read by [`inlay_io::read_point_cloud`]): voxel
//! down-sampling and normals by local plane fits.

use glam::DVec3;
use rayon::prelude::*;

use crate::kdtree::KdTree;

pub use inlay_io::PointCloud;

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
    let mut cells: HashMap<(i64, i64, i64), usize, std::hash::BuildHasherDefault<CellHasher>> =
        HashMap::with_capacity_and_hasher(points.len() / 4 + 1, Default::default());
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

/// A fast hash of cell keys (multiply and rotate, as rustc's FxHash); no defence against
/// chosen keys is needed here. Only lookups use it: cells keep their order of first
/// occurrence.
#[derive(Default)]
struct CellHasher(u64);

impl std::hash::Hasher for CellHasher {
    fn finish(&self) -> u64 {
        self.0
    }

    fn write(&mut self, bytes: &[u8]) {
        for b in bytes {
            self.write_u64(*b as u64);
        }
    }

    fn write_u64(&mut self, v: u64) {
        self.0 = (self.0.rotate_left(5) ^ v).wrapping_mul(0x51_7c_c1_b7_27_22_0a_95);
    }

    fn write_i64(&mut self, v: i64) {
        self.write_u64(v as u64);
    }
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
