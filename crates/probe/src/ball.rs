//! Unwrapping a photo of a mirrored ball (orthographic model, the ball's circle known).
//!
//! The circle is given in the photo's pixel convention of CONVENTIONS.md (the centre of the
//! top-left pixel is (0, 0)). A point of the ball at disc coordinates (a, b) (right, up, unit
//! radius) is at photo pixel `(cx + a·R, cy − b·R)`; its direction follows
//! [`Mapping::MirrorBall`]. The map is turned about +Z by `rotate_deg` (a feature at azimuth φ
//! in the ball's frame appears at φ + rotation, as the scene's `rotation_deg`).

use glam::Vec3;
use inlay_core::{Image, Rgb};
use rayon::prelude::*;

use crate::error::ProbeError;
use crate::mapping::Mapping;
use crate::resample::MAX_SUPERSAMPLE;

/// The ball's outline in the photo.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct BallCircle {
    /// Centre column (pixel centres at integers).
    pub cx: f64,
    /// Centre row.
    pub cy: f64,
    /// Radius, pixels.
    pub radius: f64,
}

impl std::str::FromStr for BallCircle {
    type Err = ProbeError;
    /// Parses `CX,CY,R`.
    fn from_str(s: &str) -> Result<Self, ProbeError> {
        let v: Vec<f64> =
            s.split(',').map(|t| t.trim().parse::<f64>()).collect::<Result<_, _>>().map_err(|_| {
                ProbeError::Invalid(format!("circle {s:?}: expected CX,CY,R (three numbers)"))
            })?;
        match v.as_slice() {
            [cx, cy, r] => Ok(BallCircle { cx: *cx, cy: *cy, radius: *r }),
            _ => Err(ProbeError::Invalid(format!("circle {s:?}: expected CX,CY,R (three numbers)"))),
        }
    }
}

/// Unwraps the ball of `photo` into a `w × h` image in mapping `to`, averaging
/// `supersample²` directions per pixel. Directions within the blind spot (straight behind the
/// ball) take the nearest rim value.
pub fn unwrap_ball(
    photo: &Image<Rgb>,
    circle: BallCircle,
    to: Mapping,
    w: usize,
    h: usize,
    rotate_deg: f64,
    supersample: usize,
) -> Result<Image<Rgb>, ProbeError> {
    crate::resample::check_target(to, w, h, supersample)?;
    if photo.width == 0 || photo.height == 0 {
        return Err(ProbeError::Invalid("empty photo".into()));
    }
    if !(circle.radius.is_finite() && circle.radius >= 2.0) {
        return Err(ProbeError::Invalid(format!("ball radius {} must be at least 2 pixels", circle.radius)));
    }
    let (pw, ph) = (photo.width as f64, photo.height as f64);
    if circle.cx - circle.radius < -0.5
        || circle.cy - circle.radius < -0.5
        || circle.cx + circle.radius > pw - 0.5
        || circle.cy + circle.radius > ph - 0.5
    {
        return Err(ProbeError::Invalid(format!(
            "ball circle ({}, {}, r {}) does not fit inside the {}x{} photo",
            circle.cx, circle.cy, circle.radius, photo.width, photo.height
        )));
    }
    let (sr, cr) = rotate_deg.to_radians().sin_cos();
    let (sr, cr) = (sr as f32, cr as f32);
    Ok(crate::resample::supersampled(to, w, h, supersample, |d_world| {
        let d_map = inlay_core::latlong::map_from_world(d_world, cr, sr);
        // Disc coordinates on a 2×2 "image": (a, b) = (p.x − 1, 1 − p.y).
        let p = Mapping::MirrorBall.pixel(d_map, 2, 2).unwrap_or(glam::Vec2::new(1.0, 2.0));
        let (a, b) = ((p.x - 1.0) as f64, (1.0 - p.y) as f64);
        Some(
            photo.sample_bilinear(
                (circle.cx + a * circle.radius) as f32,
                (circle.cy - b * circle.radius) as f32,
            ),
        )
    }))
}

/// Renders the photo an orthographic camera on +X would take of a mirrored ball in
/// environment `env` (lat-long): a `size × size` image with the ball filling the circle
/// `circle`, black outside. Used to test [`unwrap_ball`].
pub fn render_ball_photo(
    env: &Image<Rgb>,
    circle: BallCircle,
    width: usize,
    height: usize,
    supersample: usize,
) -> Image<Rgb> {
    let n = supersample.clamp(1, MAX_SUPERSAMPLE);
    let mut out = vec![Rgb::ZERO; width * height];
    out.par_chunks_mut(width).enumerate().for_each(|(row, line)| {
        for (col, px) in line.iter_mut().enumerate() {
            let mut sum = Rgb::ZERO;
            for sy in 0..n {
                for sx in 0..n {
                    let x = col as f64 - 0.5 + (sx as f64 + 0.5) / n as f64;
                    let y = row as f64 - 0.5 + (sy as f64 + 0.5) / n as f64;
                    let a = (x - circle.cx) / circle.radius;
                    let b = (circle.cy - y) / circle.radius;
                    if a * a + b * b > 1.0 {
                        continue;
                    }
                    // Disc (a, b) → continuous coordinates of a 2×2 mirror-ball image.
                    if let Some(d) = Mapping::MirrorBall.direction((a + 1.0) as f32, (1.0 - b) as f32, 2, 2) {
                        sum += crate::resample::sample(env, Mapping::LatLong, d).unwrap_or(Rgb::ZERO);
                    }
                }
            }
            *px = sum / (n * n) as f32;
        }
    });
    Image { width, height, data: out }
}

/// Direction seen at disc coordinates (a, b) of the ball (for callers locating features).
pub fn ball_direction(a: f64, b: f64) -> Option<Vec3> {
    Mapping::MirrorBall.direction((a + 1.0) as f32, (1.0 - b) as f32, 2, 2)
}
