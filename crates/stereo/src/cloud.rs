//! Depth from disparity, normals by local plane fits, and the world-frame point cloud.
//!
//! Depth along the left rectified camera's z: `Z = f·B/d` (f the rectified focal length in
//! pixels, B the baseline in metres). A pixel's camera point is `Z·((u − cx)/f, (v − cy)/f, 1)`,
//! its world point `c_left + R_rectᵀ·X`. The normal is the least-variance direction of the
//! camera points in a `(2r+1)²` window whose depth is within a fraction of the centre's (the
//! plane fit of principal component analysis; Hoppe et al. 1992), turned to face the camera.

use std::path::Path;

use glam::DVec3;
use rayon::prelude::*;

use crate::rectify::Rectification;

/// Half-size of the normal's plane-fit window, pixels.
pub const NORMAL_RADIUS: usize = 4;
/// Neighbours whose depth differs from the centre's by more than this fraction are not in
/// its plane fit.
pub const NORMAL_DEPTH_TOLERANCE: f64 = 0.02;
/// Fewest neighbours of a plane fit.
pub const NORMAL_MIN_POINTS: usize = 6;

/// A point of the cloud, world frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CloudPoint {
    /// Position, metres.
    pub position: [f32; 3],
    /// Unit normal, facing the left camera.
    pub normal: [f32; 3],
    /// sRGB colour from the left rectified photo.
    pub colour: [u8; 3],
    /// Pixel of the left rectified view.
    pub pixel: [u32; 2],
}

/// Depth in metres per pixel of the left rectified view (NaN where the disparity is).
pub fn depth_from_disparity(disparity: &[f32], rect: &Rectification) -> Vec<f32> {
    let fb = rect.focal_px * rect.baseline_m;
    disparity.par_iter().map(|&d| if d > 0.0 { (fb / d as f64) as f32 } else { f32::NAN }).collect()
}

/// The point of the left rectified camera at pixel (u, v) and depth z.
fn camera_point(rect: &Rectification, u: usize, v: usize, z: f64) -> DVec3 {
    DVec3::new((u as f64 - rect.cx) * z / rect.focal_px, (v as f64 - rect.cy) * z / rect.focal_px, z)
}

/// The unit eigenvector of the smallest eigenvalue of a symmetric 3×3 matrix `a` (rows),
/// closed form: the eigenvalue by the trigonometric solution of the characteristic cubic
/// (Smith 1961), the vector as the largest cross product of two rows of `a − λI`.
fn smallest_eigenvector(a: [[f64; 3]; 3]) -> Option<DVec3> {
    let p1 = a[0][1] * a[0][1] + a[0][2] * a[0][2] + a[1][2] * a[1][2];
    let q = (a[0][0] + a[1][1] + a[2][2]) / 3.0;
    let p2 = (a[0][0] - q).powi(2) + (a[1][1] - q).powi(2) + (a[2][2] - q).powi(2) + 2.0 * p1;
    let p = (p2 / 6.0).sqrt();
    if !(p > 0.0) {
        return None;
    }
    let b = |i: usize, j: usize| (a[i][j] - if i == j { q } else { 0.0 }) / p;
    let det = b(0, 0) * (b(1, 1) * b(2, 2) - b(1, 2) * b(2, 1))
        - b(0, 1) * (b(1, 0) * b(2, 2) - b(1, 2) * b(2, 0))
        + b(0, 2) * (b(1, 0) * b(2, 1) - b(1, 1) * b(2, 0));
    let phi = (det / 2.0).clamp(-1.0, 1.0).acos() / 3.0;
    // The smallest of q + 2p·cos(φ + 2πk/3).
    let lambda = q + 2.0 * p * (phi + 2.0 * std::f64::consts::PI / 3.0).cos();
    let r = |i: usize| {
        DVec3::new(a[i][0], a[i][1], a[i][2])
            - DVec3::from_array([0, 1, 2].map(|j| if i == j { lambda } else { 0.0 }))
    };
    let (r0, r1, r2) = (r(0), r(1), r(2));
    let c = [r0.cross(r1), r0.cross(r2), r1.cross(r2)];
    let best = c.iter().copied().max_by(|x, y| x.length_squared().total_cmp(&y.length_squared()))?;
    (best.length_squared() > 0.0).then(|| best.normalize())
}

/// The normal of each pixel in the left rectified camera's frame (None where there is no
/// depth or too few neighbours), facing the camera.
pub fn normals(depth: &[f32], rect: &Rectification) -> Vec<Option<DVec3>> {
    let (w, h) = (rect.width, rect.height);
    let r = NORMAL_RADIUS as isize;
    let pts: Vec<DVec3> =
        (0..w * h).into_par_iter().map(|i| camera_point(rect, i % w, i / w, depth[i] as f64)).collect();
    (0..w * h)
        .into_par_iter()
        .map(|i| {
            let (x, y) = ((i % w) as isize, (i / w) as isize);
            let zc = depth[i] as f64;
            if zc.is_nan() {
                return None;
            }
            // Moments of the camera points relative to the centre's (for precision).
            let pc = pts[i];
            let (mut n, mut s, mut ss) = (0usize, DVec3::ZERO, [[0.0f64; 3]; 3]);
            for yy in (y - r).max(0)..=(y + r).min(h as isize - 1) {
                for xx in (x - r).max(0)..=(x + r).min(w as isize - 1) {
                    let q = pts[yy as usize * w + xx as usize];
                    if (q.z - zc).abs() <= NORMAL_DEPTH_TOLERANCE * zc {
                        let d = q - pc;
                        n += 1;
                        s += d;
                        let v = d.to_array();
                        for (row, a) in ss.iter_mut().zip(v) {
                            for (e, b) in row.iter_mut().zip(v) {
                                *e += a * b;
                            }
                        }
                    }
                }
            }
            if n < NORMAL_MIN_POINTS {
                return None;
            }
            let m = s / n as f64;
            let mv = m.to_array();
            let mut cov = ss;
            for (i, row) in cov.iter_mut().enumerate() {
                for (j, e) in row.iter_mut().enumerate() {
                    *e = *e / n as f64 - mv[i] * mv[j];
                }
            }
            let nrm = smallest_eigenvector(cov)?;
            // Facing the camera: towards −X (the camera is at the origin).
            Some(if nrm.dot(pc) > 0.0 { -nrm } else { nrm })
        })
        .collect()
}

/// The world-frame cloud of every pixel with a depth and a normal, coloured from `colours`
/// (the left rectified view, sRGB 8-bit).
pub fn point_cloud(depth: &[f32], rect: &Rectification, colours: &[[u8; 3]]) -> Vec<CloudPoint> {
    let ns = normals(depth, rect);
    let r_t = rect.rotation().transpose();
    let c = DVec3::from_array(rect.left_center_world);
    let w = rect.width;
    (0..depth.len())
        .filter_map(|i| {
            let n = ns[i]?;
            let (u, v) = (i % w, i / w);
            let p = c + r_t * camera_point(rect, u, v, depth[i] as f64);
            let nw = r_t * n;
            Some(CloudPoint {
                position: p.as_vec3().to_array(),
                normal: nw.as_vec3().to_array(),
                colour: colours[i],
                pixel: [u as u32, v as u32],
            })
        })
        .collect()
}

/// The cloud as [`inlay_io::PointCloud`] (positions, normals, colours).
pub fn to_point_cloud(points: &[CloudPoint]) -> inlay_io::PointCloud {
    let v = |a: [f32; 3]| DVec3::new(a[0] as f64, a[1] as f64, a[2] as f64);
    inlay_io::PointCloud {
        points: points.iter().map(|p| v(p.position)).collect(),
        normals: Some(points.iter().map(|p| v(p.normal)).collect()),
        colours: Some(points.iter().map(|p| p.colour).collect()),
    }
}

/// Writes the cloud as a binary little-endian PLY (`float x y z nx ny nz`, `uchar red green
/// blue`) through [`inlay_io::write_point_cloud`], atomically.
pub fn write_ply(path: &Path, points: &[CloudPoint]) -> Result<(), inlay_io::IoError> {
    inlay_io::write_point_cloud(
        path,
        &to_point_cloud(points),
        "written by inlay stereo (world frame, metres)",
    )
}
