//! The lat-long (equirectangular) direction mapping of CONVENTIONS.md (Blender's convention).
//!
//! Continuous image coordinates s = (col + 0.5)/W, q = (row + 0.5)/H; azimuth
//! φ = π(1 − 2s) from +X toward +Y; polar angle θ = πq from +Z;
//! d = (sin θ cos φ, sin θ sin φ, cos θ).

use std::f64::consts::PI;

use glam::{DVec2, DVec3, Vec2, Vec3};

/// Unit direction for lat-long coordinates (s, q) in [0, 1]².
#[inline]
pub fn direction_from_st(s: f32, q: f32) -> Vec3 {
    let phi = std::f32::consts::PI * (1.0 - 2.0 * s);
    let theta = std::f32::consts::PI * q;
    let (st, ct) = theta.sin_cos();
    let (sp, cp) = phi.sin_cos();
    Vec3::new(st * cp, st * sp, ct)
}

/// Lat-long coordinates (s, q) in [0, 1) × [0, 1] of a direction (need not be unit).
#[inline]
pub fn st_from_direction(d: Vec3) -> Vec2 {
    let len = d.length();
    let phi = d.y.atan2(d.x);
    let theta = (d.z / len).clamp(-1.0, 1.0).acos();
    let mut s = 0.5 * (1.0 - phi * std::f32::consts::FRAC_1_PI);
    if s >= 1.0 {
        s -= 1.0;
    }
    if s < 0.0 {
        s += 1.0;
    }
    Vec2::new(s, theta * std::f32::consts::FRAC_1_PI)
}

/// Double-precision [`direction_from_st`].
pub fn direction_from_st_f64(s: f64, q: f64) -> DVec3 {
    let phi = PI * (1.0 - 2.0 * s);
    let theta = PI * q;
    DVec3::new(theta.sin() * phi.cos(), theta.sin() * phi.sin(), theta.cos())
}

/// Double-precision [`st_from_direction`].
pub fn st_from_direction_f64(d: DVec3) -> DVec2 {
    let d = d.normalize();
    let phi = d.y.atan2(d.x);
    let theta = d.z.clamp(-1.0, 1.0).acos();
    DVec2::new((0.5 * (1.0 - phi / PI)).rem_euclid(1.0), theta / PI)
}

/// Rotates a world direction about +Z by `-rotation` radians: the map direction that is seen
/// along world direction `d` when the map is turned by `rotation` (counter-clockwise from above).
#[inline]
pub fn map_from_world(d: Vec3, cos_rot: f32, sin_rot: f32) -> Vec3 {
    Vec3::new(cos_rot * d.x + sin_rot * d.y, -sin_rot * d.x + cos_rot * d.y, d.z)
}

/// Inverse of [`map_from_world`]: the world direction of map direction `d`.
#[inline]
pub fn world_from_map(d: Vec3, cos_rot: f32, sin_rot: f32) -> Vec3 {
    Vec3::new(cos_rot * d.x - sin_rot * d.y, sin_rot * d.x + cos_rot * d.y, d.z)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn convention_landmarks() {
        // Image centre looks toward +X, the left quarter toward +Y, the top row is the zenith.
        assert!((direction_from_st(0.5, 0.5) - Vec3::X).length() < 1e-6);
        assert!((direction_from_st(0.25, 0.5) - Vec3::Y).length() < 1e-6);
        assert!((direction_from_st(0.75, 0.5) + Vec3::Y).length() < 1e-6);
        assert!((direction_from_st(0.3, 0.0) - Vec3::Z).length() < 1e-6);
    }

    #[test]
    fn round_trip_direction_st() {
        for i in 0..64 {
            for j in 1..32 {
                let s = (i as f32 + 0.5) / 64.0;
                let q = j as f32 / 32.0;
                let st = st_from_direction(direction_from_st(s, q));
                assert!((st.x - s).abs() < 1e-5 && (st.y - q).abs() < 1e-5, "{s} {q} -> {st}");
                let d = direction_from_st_f64(s as f64, q as f64);
                let st2 = st_from_direction_f64(d);
                assert!((st2.x - s as f64).abs() < 1e-6 && (st2.y - q as f64).abs() < 1e-6);
            }
        }
    }

    #[test]
    fn rotation_moves_features_counter_clockwise() {
        // A feature at azimuth 0 (+X) appears at azimuth +90° (+Y) after a 90° turn.
        let (s, c) = std::f32::consts::FRAC_PI_2.sin_cos();
        let seen_along_y = map_from_world(Vec3::Y, c, s);
        assert!((seen_along_y - Vec3::X).length() < 1e-6);
        let back = world_from_map(seen_along_y, c, s);
        assert!((back - Vec3::Y).length() < 1e-6);
    }
}
