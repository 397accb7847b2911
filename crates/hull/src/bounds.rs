//! The box carving starts from: given, or the bounding box of the intersection of the
//! silhouettes' bounding cones (each view's mask bounding box seen from its camera: four
//! half-spaces through the camera centre) with the half-space Z ≥ 0. The intersection is a
//! convex polytope; its vertices are found among the intersections of every three of its
//! planes that satisfy all the others.

use inlay_core::glam::{DMat3, DVec2, DVec3};
use inlay_core::PinholeCamera;
use serde::Serialize;

use crate::mask::Mask;
use crate::HullError;

/// An axis-aligned box (world, metres).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Aabb {
    /// The low corner.
    pub min: [f64; 3],
    /// The high corner.
    pub max: [f64; 3],
}

impl Aabb {
    /// The box `[x0, y0, z0, x1, y1, z1]`; fails unless every side is positive and finite.
    pub fn new(min: [f64; 3], max: [f64; 3]) -> Result<Self, HullError> {
        if (0..3).any(|i| !(min[i].is_finite() && max[i].is_finite() && max[i] > min[i])) {
            return Err(HullError::Invalid(format!(
                "bounds {min:?}..{max:?}: every side must be positive and finite (x0,y0,z0,x1,y1,z1 with x0 < x1, …)"
            )));
        }
        Ok(Self { min, max })
    }

    /// The low corner as a vector.
    pub fn lo(&self) -> DVec3 {
        DVec3::from_array(self.min)
    }

    /// The high corner as a vector.
    pub fn hi(&self) -> DVec3 {
        DVec3::from_array(self.max)
    }

    /// Signed distance-like value: positive inside (distance to the nearest face), negative
    /// outside (minus the largest per-axis excess).
    pub fn inside_distance(&self, p: DVec3) -> f64 {
        let a = (p - self.lo()).min(self.hi() - p);
        a.x.min(a.y).min(a.z)
    }

    /// The box grown by `m` on every side.
    pub fn grown(&self, m: f64) -> Self {
        Self { min: (self.lo() - DVec3::splat(m)).to_array(), max: (self.hi() + DVec3::splat(m)).to_array() }
    }
}

/// A half-space `n·x + d ≥ 0`.
#[derive(Clone, Copy, Debug)]
struct Half {
    n: DVec3,
    d: f64,
}

/// The four half-spaces of a view's silhouette cone: the mask's bounding box, undistorted
/// (sampled along its sides) and grown by a pixel, in normalised coordinates.
fn cone(cam: &PinholeCamera, bbox: [usize; 4]) -> Vec<Half> {
    let (x0, y0) = (bbox[0] as f64 - 1.0, bbox[1] as f64 - 1.0);
    let (x1, y1) = (bbox[2] as f64 + 1.0, bbox[3] as f64 + 1.0);
    let mut lo = DVec2::splat(f64::INFINITY);
    let mut hi = DVec2::splat(f64::NEG_INFINITY);
    let steps = 32;
    for s in 0..=steps {
        let f = s as f64 / steps as f64;
        for px in [
            DVec2::new(x0 + (x1 - x0) * f, y0),
            DVec2::new(x0 + (x1 - x0) * f, y1),
            DVec2::new(x0, y0 + (y1 - y0) * f),
            DVec2::new(x1, y0 + (y1 - y0) * f),
        ] {
            let d = cam.normalized_from_pixel(px);
            let n = cam.dist.undistort(d).unwrap_or(d);
            lo = lo.min(n);
            hi = hi.max(n);
        }
    }
    // In the camera frame: x − lo.x·z ≥ 0, hi.x·z − x ≥ 0, and the same in y.
    let r = cam.camera_from_world_rotation();
    let t = cam.camera_from_world_translation();
    [
        DVec3::new(1.0, 0.0, -lo.x),
        DVec3::new(-1.0, 0.0, hi.x),
        DVec3::new(0.0, 1.0, -lo.y),
        DVec3::new(0.0, -1.0, hi.y),
    ]
    .into_iter()
    .map(|nc| {
        let n = r.transpose() * nc;
        let len = n.length();
        Half { n: n / len, d: nc.dot(t) / len }
    })
    .collect()
}

/// The bounding box of the silhouette cones' intersection with Z ≥ 0 (grown by 2 % of its
/// size). Fails when the cones do not meet, or meet in an unbounded region.
pub fn cone_bounds(cameras: &[PinholeCamera], masks: &[Mask]) -> Result<Aabb, HullError> {
    let mut halves = vec![Half { n: DVec3::Z, d: 0.0 }];
    let mut scale: f64 = 1.0;
    for (cam, m) in cameras.iter().zip(masks) {
        let Some(b) = m.bbox() else { return Err(HullError::Invalid("empty mask".into())) };
        halves.extend(cone(cam, b));
        scale = scale.max(cam.center_world().length());
    }
    // A far box: a vertex on it means the region is unbounded.
    let far = 1e3 * scale;
    for axis in [DVec3::X, DVec3::Y, DVec3::Z] {
        halves.push(Half { n: axis, d: far });
        halves.push(Half { n: -axis, d: far });
    }
    let tol = 1e-9 * scale;
    let mut lo = DVec3::splat(f64::INFINITY);
    let mut hi = DVec3::splat(f64::NEG_INFINITY);
    let mut found = false;
    let n = halves.len();
    for i in 0..n {
        for j in i + 1..n {
            for k in j + 1..n {
                let (a, b, c) = (halves[i], halves[j], halves[k]);
                let m = DMat3::from_cols(a.n, b.n, c.n).transpose();
                if m.determinant().abs() < 1e-12 {
                    continue;
                }
                let p = m.inverse() * DVec3::new(-a.d, -b.d, -c.d);
                if halves.iter().all(|h| h.n.dot(p) + h.d >= -tol) {
                    found = true;
                    lo = lo.min(p);
                    hi = hi.max(p);
                }
            }
        }
    }
    if !found {
        return Err(HullError::NoIntersection(String::new()));
    }
    if hi.max_element() > 0.5 * far || lo.min_element() < -0.5 * far {
        return Err(HullError::Unbounded);
    }
    let size = hi - lo;
    if size.min_element() <= 1e-9 * scale {
        return Err(HullError::NoIntersection(" (they meet in a flat or empty region)".into()));
    }
    let grow = 0.02 * size.max_element();
    Aabb::new(lo.to_array(), hi.to_array()).map(|b| b.grown(grow))
}
