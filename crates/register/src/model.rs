//! The model: a triangle mesh in metres, its size, and its surface sampled by area.

use glam::{DMat3, DMat4, DVec3};

use crate::rng::Rng;

/// A rigid pose `world_from_model`: `x_world = r · x_model + t`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pose {
    /// Rotation.
    pub r: DMat3,
    /// Translation in metres.
    pub t: DVec3,
}

impl Pose {
    /// The identity.
    pub const IDENTITY: Pose = Pose { r: DMat3::IDENTITY, t: DVec3::ZERO };

    /// A pose from a rotation and a translation.
    pub fn new(r: DMat3, t: DVec3) -> Self {
        Self { r, t }
    }

    /// Applies the pose to a point.
    pub fn apply(&self, p: DVec3) -> DVec3 {
        self.r * p + self.t
    }

    /// The inverse pose.
    pub fn inverse(&self) -> Pose {
        let rt = self.r.transpose();
        Pose { r: rt, t: -(rt * self.t) }
    }

    /// `self ∘ other` (apply `other` first).
    pub fn compose(&self, other: &Pose) -> Pose {
        Pose { r: self.r * other.r, t: self.r * other.t + self.t }
    }

    /// The 4×4 matrix.
    pub fn matrix(&self) -> DMat4 {
        DMat4::from_cols(
            self.r.x_axis.extend(0.0),
            self.r.y_axis.extend(0.0),
            self.r.z_axis.extend(0.0),
            self.t.extend(1.0),
        )
    }

    /// Rotation angle of `self⁻¹ ∘ other` in degrees and translation difference in metres.
    pub fn distance(&self, other: &Pose) -> (f64, f64) {
        let d = self.r.transpose() * other.r;
        let c = ((d.x_axis.x + d.y_axis.y + d.z_axis.z - 1.0) / 2.0).clamp(-1.0, 1.0);
        (c.acos().to_degrees(), (self.t - other.t).length())
    }
}

/// A rotation from an axis-angle vector (Rodrigues).
pub fn rotation_exp(w: DVec3) -> DMat3 {
    let a = w.length();
    if a < 1e-300 {
        return DMat3::IDENTITY;
    }
    DMat3::from_axis_angle(w / a, a)
}

/// Re-orthonormalises a rotation matrix (Gram–Schmidt on its columns).
pub fn orthonormalize(r: DMat3) -> DMat3 {
    let x = r.x_axis.normalize();
    let y = (r.y_axis - x * x.dot(r.y_axis)).normalize();
    DMat3::from_cols(x, y, x.cross(y))
}

/// A triangle mesh in the model's frame, in metres.
#[derive(Clone, Debug)]
pub struct Model {
    /// Vertex positions (m).
    pub positions: Vec<DVec3>,
    /// Triangles as vertex indices.
    pub triangles: Vec<[u32; 3]>,
}

/// Points on a surface with their unit normals.
#[derive(Clone, Debug, Default)]
pub struct Samples {
    /// Positions.
    pub points: Vec<DVec3>,
    /// Unit normals.
    pub normals: Vec<DVec3>,
}

impl Model {
    /// The axis-aligned bounds (min, max).
    pub fn bounds(&self) -> (DVec3, DVec3) {
        let mut lo = DVec3::splat(f64::INFINITY);
        let mut hi = DVec3::splat(f64::NEG_INFINITY);
        for &p in &self.positions {
            lo = lo.min(p);
            hi = hi.max(p);
        }
        (lo, hi)
    }

    /// The diagonal of the bounds in metres ("across").
    pub fn diameter(&self) -> f64 {
        let (lo, hi) = self.bounds();
        (hi - lo).length()
    }

    /// The total surface area (m²).
    pub fn area(&self) -> f64 {
        self.triangles.iter().map(|t| self.face_cross(t).length() * 0.5).sum()
    }

    fn face_cross(&self, t: &[u32; 3]) -> DVec3 {
        let [a, b, c] = t.map(|i| self.positions[i as usize]);
        (b - a).cross(c - a)
    }

    /// The signed volume (divergence theorem); positive for a closed mesh wound
    /// counter-clockwise seen from outside.
    pub fn signed_volume(&self) -> f64 {
        self.triangles
            .iter()
            .map(|t| {
                let [a, b, c] = t.map(|i| self.positions[i as usize]);
                a.dot(b.cross(c)) / 6.0
            })
            .sum()
    }

    /// `n` points sampled uniformly by area (a triangle chosen with probability ∝ its area,
    /// then a uniform point in it: Turk 1990's √r₁ mapping), with the face normals, turned
    /// outward when the mesh is wound inward (negative volume). Deterministic for a seed.
    pub fn sample_surface(&self, n: usize, seed: u64) -> Samples {
        let flip = if self.signed_volume() < 0.0 { -1.0 } else { 1.0 };
        let mut cdf = Vec::with_capacity(self.triangles.len());
        let mut acc = 0.0;
        for t in &self.triangles {
            acc += self.face_cross(t).length();
            cdf.push(acc);
        }
        let mut rng = Rng::new(seed);
        let mut out = Samples { points: Vec::with_capacity(n), normals: Vec::with_capacity(n) };
        if acc <= 0.0 {
            return out;
        }
        for _ in 0..n {
            let u = rng.f64() * acc;
            let k = cdf.partition_point(|&c| c <= u).min(self.triangles.len() - 1);
            let t = &self.triangles[k];
            let [a, b, c] = t.map(|i| self.positions[i as usize]);
            let (r1, r2) = (rng.f64().sqrt(), rng.f64());
            let p = a * (1.0 - r1) + b * (r1 * (1.0 - r2)) + c * (r1 * r2);
            let nrm = (b - a).cross(c - a).normalize_or_zero() * flip;
            if nrm != DVec3::ZERO {
                out.points.push(p);
                out.normals.push(nrm);
            }
        }
        out
    }

    /// The model with every vertex moved by `pose` (for fixtures and overlays).
    pub fn transformed(&self, pose: &Pose) -> Model {
        Model {
            positions: self.positions.iter().map(|&p| pose.apply(p)).collect(),
            triangles: self.triangles.clone(),
        }
    }

    /// A box `[lo, hi]`, 12 triangles wound outward.
    pub fn cuboid(lo: DVec3, hi: DVec3) -> Model {
        let c = |i: u32| {
            DVec3::new(
                if i & 1 == 0 { lo.x } else { hi.x },
                if i & 2 == 0 { lo.y } else { hi.y },
                if i & 4 == 0 { lo.z } else { hi.z },
            )
        };
        let positions = (0..8).map(c).collect();
        let quads = [[0u32, 2, 3, 1], [4, 5, 7, 6], [0, 1, 5, 4], [2, 6, 7, 3], [0, 4, 6, 2], [1, 3, 7, 5]];
        let triangles = quads.iter().flat_map(|q| [[q[0], q[1], q[2]], [q[0], q[2], q[3]]]).collect();
        Model { positions, triangles }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cuboid_is_closed_outward_and_sampled_on_its_faces() {
        let m = Model::cuboid(DVec3::ZERO, DVec3::new(0.3, 0.2, 0.1));
        assert!((m.signed_volume() - 0.006).abs() < 1e-12);
        assert!((m.area() - 2.0 * (0.06 + 0.03 + 0.02)).abs() < 1e-12);
        let s = m.sample_surface(2000, 1);
        let centre = DVec3::new(0.15, 0.1, 0.05);
        for (p, n) in s.points.iter().zip(&s.normals) {
            assert!(n.dot(*p - centre) > 0.0, "normal points outward");
        }
        // Area weighting: the two 0.3 × 0.2 faces hold 0.06 / 0.11 of the samples.
        let top = s.points.iter().filter(|p| p.z > 0.1 - 1e-12 || p.z < 1e-12).count() as f64 / 2000.0;
        assert!((top - 0.06 / 0.11).abs() < 0.04, "{top}");
    }
}
