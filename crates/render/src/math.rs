//! Small geometric helpers in f32: rays, orthonormal frames, reflection and refraction.

use glam::Vec3;

/// A ray `o + t·d`, `t` in `(0, t_max)`.
#[derive(Clone, Copy, Debug)]
pub struct Ray {
    /// Origin.
    pub o: Vec3,
    /// Direction (unit for camera and scattered rays).
    pub d: Vec3,
    /// Time in frame units (where moving objects and the moving camera are).
    pub time: f32,
}

/// An orthonormal frame whose `n` is the local +Z axis.
#[derive(Clone, Copy, Debug)]
pub struct Frame {
    /// Local +X.
    pub s: Vec3,
    /// Local +Y.
    pub t: Vec3,
    /// Local +Z (the normal).
    pub n: Vec3,
}

impl Frame {
    /// A frame around unit `n` (Duff et al. 2017, "Building an Orthonormal Basis, Revisited").
    #[inline]
    pub fn from_normal(n: Vec3) -> Self {
        let sign = 1.0f32.copysign(n.z);
        let a = -1.0 / (sign + n.z);
        let b = n.x * n.y * a;
        let s = Vec3::new(1.0 + sign * n.x * n.x * a, sign * b, -sign * n.x);
        let t = Vec3::new(b, sign + n.y * n.y * a, -n.y);
        Self { s, t, n }
    }

    /// World vector to local coordinates.
    #[inline]
    pub fn to_local(&self, v: Vec3) -> Vec3 {
        Vec3::new(v.dot(self.s), v.dot(self.t), v.dot(self.n))
    }

    /// Local vector to world coordinates.
    #[inline]
    pub fn to_world(&self, v: Vec3) -> Vec3 {
        self.s * v.x + self.t * v.y + self.n * v.z
    }
}

/// Mirror reflection of `wi` about the local +Z axis.
#[inline]
pub fn reflect_z(wi: Vec3) -> Vec3 {
    Vec3::new(-wi.x, -wi.y, wi.z)
}

/// Mirror reflection of `wi` about unit `m` (both pointing away from the surface).
#[inline]
pub fn reflect(wi: Vec3, m: Vec3) -> Vec3 {
    2.0 * wi.dot(m) * m - wi
}

/// Unpolarised Fresnel reflectance of a dielectric interface with relative IOR `eta`
/// (interior / exterior) for incident cosine `cos_i` (negative = from inside).
/// Returns `(F, cos_t, eta_ti)`: reflectance, the (signed, opposite to cos_i) cosine of the
/// transmitted direction, and the relative IOR along the transmitted path.
#[inline]
pub fn fresnel_dielectric(cos_i: f32, eta: f32) -> (f32, f32, f32) {
    let (eta_it, cos_i_abs) = if cos_i >= 0.0 { (eta, cos_i) } else { (1.0 / eta, -cos_i) };
    let sin2_t = (1.0 - cos_i_abs * cos_i_abs).max(0.0) / (eta_it * eta_it);
    if sin2_t >= 1.0 {
        return (1.0, 0.0, eta_it);
    }
    let cos_t = (1.0 - sin2_t).sqrt();
    let rs = (cos_i_abs - eta_it * cos_t) / (cos_i_abs + eta_it * cos_t);
    let rp = (eta_it * cos_i_abs - cos_t) / (eta_it * cos_i_abs + cos_t);
    let f = 0.5 * (rs * rs + rp * rp);
    (f, if cos_i >= 0.0 { -cos_t } else { cos_t }, eta_it)
}

/// Refraction of local `wi` through the local +Z interface given the transmitted cosine and
/// relative IOR from [`fresnel_dielectric`].
#[inline]
pub fn refract_z(wi: Vec3, cos_t: f32, eta_it: f32) -> Vec3 {
    Vec3::new(-wi.x / eta_it, -wi.y / eta_it, cos_t)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frame_is_orthonormal() {
        for n in [
            Vec3::Z,
            -Vec3::Z,
            Vec3::new(0.3, -0.5, 0.81).normalize(),
            Vec3::new(0.0, -1.0, -1e-7).normalize(),
        ] {
            let f = Frame::from_normal(n);
            assert!((f.s.length() - 1.0).abs() < 1e-5 && (f.t.length() - 1.0).abs() < 1e-5);
            assert!(f.s.dot(f.t).abs() < 1e-5 && f.s.dot(n).abs() < 1e-5 && f.t.dot(n).abs() < 1e-5);
            let v = Vec3::new(0.2, 0.4, -0.7);
            assert!((f.to_world(f.to_local(v)) - v).length() < 1e-5);
        }
    }

    #[test]
    fn fresnel_known_values() {
        // Normal incidence on glass: ((1.5 - 1) / (1.5 + 1))^2 = 0.04.
        let (f, cos_t, _) = fresnel_dielectric(1.0, 1.5);
        assert!((f - 0.04).abs() < 1e-6 && (cos_t + 1.0).abs() < 1e-6);
        // Total internal reflection from inside beyond the critical angle.
        let (f, _, _) = fresnel_dielectric(-0.3, 1.5);
        assert_eq!(f, 1.0);
        // Reciprocity of transmittance across the interface.
        let (f1, cos_t, _) = fresnel_dielectric(0.6, 1.5);
        let (f2, _, _) = fresnel_dielectric(cos_t, 1.5);
        assert!((f1 - f2).abs() < 1e-5);
    }
}
