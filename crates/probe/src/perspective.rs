//! The exact reflection mapping of a mirrored sphere seen by a pinhole camera (the photo's
//! intrinsics `fx, fy, cx, cy`, OpenCV convention; lens distortion already removed).
//!
//! Geometry in camera coordinates (x right, y down, z forward), ball radius 1: the circle's
//! centre pixel gives the direction `c` to the ball centre and the circle's angular radius α
//! its distance `D = 1 / sin α`, so the centre is `S = D·c`. A pixel's ray `v` meets the
//! sphere at `p = t v` (nearest root of `|t v − S| = 1`), normal `n = p − S`, and reflects to
//! `r = v − 2 (v·n) n`. The inverse (direction → pixel) has no closed form; the normal is the
//! fixed point of `n = normalize(r − v(n))` (from `v − r = 2 (v·n) n` with `v·n < 0`) with `v(n) = normalize(S + n)`, started from the
//! orthographic solution, which converges in a few steps because `v` barely changes over the
//! ball.
//!
//! Probe frame (as the orthographic model's): +X from the ball towards the camera, +Z the
//! image's up (−y) made orthogonal to +X, +Y = Z × X (image right).

use glam::{DMat3, DVec3, Mat3};
use inlay_core::{Image, Rgb};

use crate::ball::BallCircle;
pub use inlay_core::Intrinsics;

use crate::error::ProbeError;
use crate::mapping::Mapping;

/// Fixed-point iterations of the inverse mapping.
const INVERSE_ITERATIONS: usize = 12;
/// Directions closer than this (cosine distance) to straight behind the ball have no pixel.
const BLIND_SPOT_COS: f64 = 1e-9;

/// A ball seen in perspective: its centre and the probe frame, in camera coordinates.
#[derive(Clone, Copy, Debug)]
pub struct PerspectiveBall {
    /// Focal lengths, pixels.
    f: glam::DVec2,
    /// Principal point, pixels.
    c: glam::DVec2,
    centre: DVec3,
    /// Probe axes X (towards the camera), Y (image right), Z (image up) in camera coordinates.
    axes: [DVec3; 3],
}

impl PerspectiveBall {
    /// The ball whose outline is `circle` in a photo with intrinsics `k` (its lens distortion
    /// already removed: only K is used).
    pub fn new(k: &Intrinsics, circle: BallCircle) -> Result<Self, ProbeError> {
        let (f, pp) = (k.focal(), k.principal_point());
        if !(f.x > 0.0 && f.y > 0.0 && f.x.is_finite() && f.y.is_finite()) {
            return Err(ProbeError::Invalid(format!("focal lengths ({}, {}) must be positive", f.x, f.y)));
        }
        let ray = |u: f64, v: f64| DVec3::new((u - pp.x) / f.x, (v - pp.y) / f.y, 1.0).normalize();
        let c = ray(circle.cx, circle.cy);
        // Angular radius from the four extreme points of the circle (their mean angle).
        let alpha = [(1.0, 0.0), (-1.0, 0.0), (0.0, 1.0), (0.0, -1.0)]
            .iter()
            .map(|(a, b)| {
                c.dot(ray(circle.cx + a * circle.radius, circle.cy + b * circle.radius))
                    .clamp(-1.0, 1.0)
                    .acos()
            })
            .sum::<f64>()
            / 4.0;
        if !(alpha > 0.0 && alpha < std::f64::consts::FRAC_PI_2) {
            return Err(ProbeError::Invalid(format!(
                "ball circle radius {} gives no valid sphere",
                circle.radius
            )));
        }
        let centre = c / alpha.sin();
        let x = -c;
        let up = DVec3::new(0.0, -1.0, 0.0);
        let z = (up - x * up.dot(x)).normalize();
        let y = z.cross(x);
        Ok(Self { f, c: pp, centre, axes: [x, y, z] })
    }

    fn cam_from_probe(&self, d: DVec3) -> DVec3 {
        self.axes[0] * d.x + self.axes[1] * d.y + self.axes[2] * d.z
    }

    fn probe_from_cam(&self, c: DVec3) -> DVec3 {
        DVec3::new(c.dot(self.axes[0]), c.dot(self.axes[1]), c.dot(self.axes[2]))
    }

    /// The rotation taking probe-frame directions to camera directions.
    pub fn cam_from_probe_matrix(&self) -> DMat3 {
        DMat3::from_cols(self.axes[0], self.axes[1], self.axes[2])
    }

    /// The rotation taking probe-frame directions to world directions, for a calibrated photo
    /// whose `camera_from_world` rotation is `camera_from_world` (CONVENTIONS.md): the probe's
    /// orientation in the world, tilt included, with no angle to measure by hand.
    pub fn world_from_probe(&self, camera_from_world: DMat3) -> DMat3 {
        camera_from_world.transpose() * self.cam_from_probe_matrix()
    }

    /// The probe-frame direction reflected at photo pixel (u, v) (pixel centres at integers);
    /// `None` off the ball.
    pub fn direction(&self, u: f64, v: f64) -> Option<DVec3> {
        let ray = DVec3::new((u - self.c.x) / self.f.x, (v - self.c.y) / self.f.y, 1.0).normalize();
        let b = ray.dot(self.centre);
        let disc = b * b - self.centre.length_squared() + 1.0;
        if disc < 0.0 {
            return None;
        }
        let p = ray * (b - disc.sqrt());
        let n = p - self.centre;
        let r = ray - 2.0 * ray.dot(n) * n;
        Some(self.probe_from_cam(r).normalize())
    }

    /// The photo pixel (pixel centres at integers) whose reflection is probe-frame direction
    /// `d`; `None` in the blind spot.
    pub fn pixel(&self, d: DVec3) -> Option<(f64, f64)> {
        let r = self.cam_from_probe(d.normalize());
        let c = self.centre.normalize();
        let mut n = (r - c).try_normalize()?;
        for _ in 0..INVERSE_ITERATIONS {
            let v = (self.centre + n).normalize();
            let next = r - v;
            if next.length_squared() < BLIND_SPOT_COS {
                return None;
            }
            n = next.normalize();
        }
        let p = self.centre + n;
        Some((self.c.x + self.f.x * p.x / p.z, self.c.y + self.f.y * p.y / p.z))
    }
}

/// [`crate::ball::unwrap_ball`] with the exact perspective model; the map is turned about +Z
/// by `rotate_deg`.
pub fn unwrap_ball_perspective(
    photo: &Image<Rgb>,
    ball: &PerspectiveBall,
    to: Mapping,
    w: usize,
    h: usize,
    rotate_deg: f64,
    supersample: usize,
) -> Result<Image<Rgb>, ProbeError> {
    // Turning the map by θ about +Z: probe direction = R_z(−θ) · world direction.
    let world_from_probe = DMat3::from_rotation_z(rotate_deg.to_radians());
    unwrap_ball_oriented(photo, ball, world_from_probe, to, w, h, supersample)
}

/// Unwraps the ball into a map in the world frame given the probe's orientation
/// `world_from_probe` (e.g. [`PerspectiveBall::world_from_probe`] of a calibrated photo).
pub fn unwrap_ball_oriented(
    photo: &Image<Rgb>,
    ball: &PerspectiveBall,
    world_from_probe: DMat3,
    to: Mapping,
    w: usize,
    h: usize,
    supersample: usize,
) -> Result<Image<Rgb>, ProbeError> {
    crate::resample::check_target(to, w, h, supersample)?;
    if photo.width == 0 || photo.height == 0 {
        return Err(ProbeError::Invalid("empty photo".into()));
    }
    let probe_from_world: Mat3 = world_from_probe.transpose().as_mat3();
    Ok(crate::resample::supersampled(to, w, h, supersample, |d_world| {
        let d_probe = probe_from_world * d_world;
        ball.pixel(d_probe.as_dvec3()).map(|(u, v)| photo.sample_bilinear(u as f32, v as f32))
    }))
}
