//! Rigid motion over the shutter interval, for motion blur: an object's `world_from_object`
//! tabulated at uniform times as scale, rotation and translation, interpolated per ray
//! (linear translation and scale, normalised-lerp rotation between close samples), and the
//! camera's pose interpolated between its keys (linear centre, slerp rotation).

use glam::{Mat3, Quat, Vec3};

use crate::bvh::Aabb;
use crate::math::Ray;

/// Samples of the transform per shutter interval: 64 steps keep the rotation between two
/// samples under 1.5° for a full turn per frame, where nlerp and slerp differ by < 1e-4 rad.
const STEPS: usize = 64;

/// One rigid-plus-scale transform `p ↦ t + R·(s ⊙ p)`.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Srt {
    pub scale: Vec3,
    pub rotation: Quat,
    pub translation: Vec3,
}

impl Srt {
    /// World point of an object point.
    #[inline]
    pub fn point(&self, p: Vec3) -> Vec3 {
        self.translation + self.rotation * (self.scale * p)
    }

    /// Object-space ray of a world ray (the direction is not renormalised, so ray
    /// parameters are the same in both spaces).
    #[inline]
    pub fn ray_to_object(&self, ray: &Ray) -> Ray {
        let inv_r = self.rotation.conjugate();
        let inv_s = self.scale.recip();
        Ray { o: inv_s * (inv_r * (ray.o - self.translation)), d: inv_s * (inv_r * ray.d), time: ray.time }
    }

    /// World normal of an object normal (inverse transpose: R·(n / s)), unit length.
    #[inline]
    pub fn normal(&self, n: Vec3) -> Vec3 {
        (self.rotation * (n / self.scale)).normalize_or_zero()
    }
}

/// A transform tabulated over `[t0, t0 + span]`.
#[derive(Clone, Debug)]
pub(crate) struct MotionTable {
    t0: f32,
    span: f32,
    samples: Vec<Srt>,
}

impl MotionTable {
    /// Tabulates `world_from_object(t)` over `[t0, t0 + span]` (span > 0).
    pub fn new(world_from_object: &dyn Fn(f64) -> glam::DMat4, t0: f64, span: f64) -> Self {
        let mut samples: Vec<Srt> = (0..=STEPS)
            .map(|k| {
                let m = world_from_object(t0 + span * k as f64 / STEPS as f64);
                let (s, r, t) = m.to_scale_rotation_translation();
                Srt { scale: s.as_vec3(), rotation: r.as_quat().normalize(), translation: t.as_vec3() }
            })
            .collect();
        // Keep consecutive quaternions in one hemisphere so that nlerp takes the short way.
        for k in 1..samples.len() {
            if samples[k].rotation.dot(samples[k - 1].rotation) < 0.0 {
                samples[k].rotation = -samples[k].rotation;
            }
        }
        Self { t0: t0 as f32, span: span as f32, samples }
    }

    /// The transform at time `t` (clamped to the interval).
    #[inline]
    pub fn at(&self, t: f32) -> Srt {
        let x = ((t - self.t0) / self.span).clamp(0.0, 1.0) * STEPS as f32;
        let k = (x as usize).min(STEPS - 1);
        let f = x - k as f32;
        let (a, b) = (&self.samples[k], &self.samples[k + 1]);
        Srt {
            scale: a.scale.lerp(b.scale, f),
            rotation: a.rotation.lerp(b.rotation, f).normalize(),
            translation: a.translation.lerp(b.translation, f),
        }
    }

    /// World bounds of object bounds `b` over the whole interval: the union of the boxes at
    /// every sample, grown by the largest move between two samples (what the interpolated
    /// transforms between samples can add).
    pub fn world_bounds(&self, b: &Aabb) -> Aabb {
        let corners: Vec<Vec3> = (0..8)
            .map(|i| {
                Vec3::new(
                    if i & 1 == 0 { b.min.x } else { b.max.x },
                    if i & 2 == 0 { b.min.y } else { b.max.y },
                    if i & 4 == 0 { b.min.z } else { b.max.z },
                )
            })
            .collect();
        let mut out = Aabb::EMPTY;
        let mut step = 0.0f32;
        let mut prev: Option<Vec<Vec3>> = None;
        for s in &self.samples {
            let w: Vec<Vec3> = corners.iter().map(|&c| s.point(c)).collect();
            for &p in &w {
                out.grow(p);
            }
            if let Some(p) = &prev {
                step = p.iter().zip(&w).map(|(a, b)| a.distance(*b)).fold(step, f32::max);
            }
            prev = Some(w);
        }
        out.grow(out.min - Vec3::splat(step));
        out.grow(out.max + Vec3::splat(step));
        out
    }
}

/// A camera pose over the shutter: world-from-camera rotation and centre at key times.
#[derive(Clone, Debug)]
pub(crate) struct CameraMotion {
    keys: Vec<(f32, Quat, Vec3)>,
}

impl CameraMotion {
    /// From (time, world_from_camera rotation, centre) keys sorted by time.
    pub fn new(mut keys: Vec<(f32, Mat3, Vec3)>) -> Option<Self> {
        keys.retain(|k| k.0.is_finite());
        keys.sort_by(|a, b| a.0.total_cmp(&b.0));
        if keys.len() < 2 {
            return None;
        }
        let mut out: Vec<(f32, Quat, Vec3)> =
            keys.iter().map(|(t, r, c)| (*t, Quat::from_mat3(r).normalize(), *c)).collect();
        for k in 1..out.len() {
            if out[k].1.dot(out[k - 1].1) < 0.0 {
                out[k].1 = -out[k].1;
            }
        }
        Some(Self { keys: out })
    }

    /// Rotation (world from camera) and centre at time `t`, clamped to the keys.
    #[inline]
    pub fn at(&self, t: f32) -> (Mat3, Vec3) {
        let n = self.keys.len();
        let i = self.keys.partition_point(|k| k.0 <= t).clamp(1, n - 1);
        let (a, b) = (&self.keys[i - 1], &self.keys[i]);
        let f = if b.0 > a.0 { ((t - a.0) / (b.0 - a.0)).clamp(0.0, 1.0) } else { 0.0 };
        (Mat3::from_quat(a.1.slerp(b.1, f)), a.2.lerp(b.2, f))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::{DMat4, DQuat, DVec3};

    #[test]
    fn table_reproduces_a_turning_moving_transform_between_samples() {
        let f = |t: f64| {
            DMat4::from_scale_rotation_translation(
                DVec3::splat(1.0 + 0.1 * t),
                DQuat::from_rotation_z(t * std::f64::consts::PI),
                DVec3::new(2.0 * t, 0.0, 1.0),
            )
        };
        let m = MotionTable::new(&f, 0.0, 1.0);
        for k in 0..=37 {
            let t = k as f64 / 37.0;
            let p = Vec3::new(0.3, -0.2, 0.5);
            let want = f(t).transform_point3(p.as_dvec3()).as_vec3();
            let got = m.at(t as f32).point(p);
            assert!(got.distance(want) < 2e-4, "t {t}: {got} vs {want}");
            let r = Ray { o: Vec3::new(1.0, 2.0, 3.0), d: Vec3::new(0.0, 0.6, -0.8), time: t as f32 };
            let o = m.at(t as f32).ray_to_object(&r);
            let back = m.at(t as f32).point(o.o + o.d * 1.7);
            assert!(back.distance(r.o + r.d * 1.7) < 1e-4);
        }
        let b = Aabb { min: Vec3::splat(-1.0), max: Vec3::splat(1.0) };
        let wb = m.world_bounds(&b);
        for k in 0..=100 {
            let s = m.at(k as f32 / 100.0);
            for c in [Vec3::new(1.0, 1.0, 1.0), Vec3::new(-1.0, 1.0, -1.0)] {
                let p = s.point(c);
                assert!(p.cmpge(wb.min).all() && p.cmple(wb.max).all());
            }
        }
    }

    #[test]
    fn camera_motion_interpolates_centre_and_rotation() {
        let r0 = Mat3::IDENTITY;
        let r1 = Mat3::from_rotation_z(std::f32::consts::FRAC_PI_2);
        let c = CameraMotion::new(vec![(1.0, r1, Vec3::X), (0.0, r0, Vec3::ZERO)]).unwrap();
        let (r, p) = c.at(0.5);
        assert!(p.distance(Vec3::new(0.5, 0.0, 0.0)) < 1e-6);
        let want = Mat3::from_rotation_z(std::f32::consts::FRAC_PI_4);
        assert!((r * Vec3::X).distance(want * Vec3::X) < 1e-5);
        assert!(c.at(-3.0).1 == Vec3::ZERO && c.at(9.0).1 == Vec3::X);
    }
}
