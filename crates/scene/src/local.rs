//! The local scene of an insertion (Debevec 1998, §3: the part of the real scene near the
//! objects, modelled well enough to receive their shadows): the ground as a polygon clicked on
//! the plate and back-projected to the plane Z = z, or given as world points; and its material,
//! a uniform albedo or a per-pixel albedo measured from the plate.
//!
//! Schema (`local` key of a scene file; every field optional):
//! ```json
//! "local": {
//!   "ground_pixels": [[102.5, 400.0], [610.0, 395.0], [560.0, 250.0], [150.0, 255.0]],
//!   "albedo": "plate"
//! }
//! ```
//! `ground_pixels` are pixel coordinates on the plate as clicked (the lens's distorted image;
//! centre of the top-left pixel at (0, 0)); `ground_points` are `[x, y, z]` world points on the
//! ground plane instead. `albedo` is `uniform` (the `ground.albedo`) or `plate`.

use std::path::Path;

use glam::{DVec2, DVec3};
use inlay_core::{Image, PinholeCamera, Rgb};

use crate::error::SceneError;
use crate::loaded::LoadedScene;
pub use crate::schema::{AlbedoSource, LocalSpec};

/// A point of `ground_points` may lie this far (metres) off the ground plane.
pub const PLANE_TOLERANCE_M: f64 = 1e-3;
/// A polygon whose area is below this (square metres) is degenerate.
pub const MIN_POLYGON_AREA_M2: f64 = 1e-8;
/// Albedos measured from the plate are clamped to this (energy conservation of a Lambertian
/// surface; a larger value means the plate or the light is mis-scaled, reported by the count).
pub const MAX_ALBEDO: f32 = 1.0;
/// Rendered unit-albedo radiance below which the albedo is not measured (the fallback is used).
pub const MIN_UNIT_RADIANCE: f32 = 1e-5;
/// Ground coverage (the local render's alpha) needed to measure a pixel's albedo.
pub const MIN_GROUND_COVERAGE: f32 = 0.999;

/// What is wrong with a ground polygon (the caller names the file and key).
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum PolygonError {
    /// Fewer than three points.
    #[error("a polygon needs at least 3 points, got {0}")]
    TooFewPoints(usize),
    /// A coordinate is NaN or infinite.
    #[error("point {0} is not finite")]
    NonFinite(usize),
    /// A clicked pixel lies outside the image.
    #[error("point {index} ({x}, {y}) is off the {width}x{height} image")]
    OffImage {
        /// Which point.
        index: usize,
        /// Its column.
        x: f64,
        /// Its row.
        y: f64,
        /// Image width.
        width: u32,
        /// Image height.
        height: u32,
    },
    /// The camera is on or below the ground plane.
    #[error("the camera (at z = {camera_z:.4}) is not above the ground plane z = {plane_z}")]
    CameraBelowPlane {
        /// Camera centre height.
        camera_z: f64,
        /// Plane height.
        plane_z: f64,
    },
    /// No pixel of the image sees the ground plane.
    #[error("the camera looks away from the ground plane z = {0}: no pixel of the image sees it")]
    CameraLooksAway(f64),
    /// A clicked pixel's ray does not meet the plane in front of the camera.
    #[error("point {index} ({x}, {y}) looks above the horizon: its ray never meets the ground plane")]
    AboveHorizon {
        /// Which point.
        index: usize,
        /// Its column.
        x: f64,
        /// Its row.
        y: f64,
    },
    /// A world point is not on the ground plane.
    #[error("point {index} has z = {z}, not on the ground plane z = {plane_z}")]
    OffPlane {
        /// Which point.
        index: usize,
        /// Its height.
        z: f64,
        /// Plane height.
        plane_z: f64,
    },
    /// The polygon encloses no area.
    #[error("the polygon is degenerate (area {0:.3e} m²)")]
    Degenerate(f64),
    /// Two edges cross.
    #[error("the polygon's edges {0} and {1} cross (give the points in order around the outline)")]
    SelfIntersecting(usize, usize),
}

impl PolygonError {
    /// The index of the offending point, when there is one.
    pub fn point(&self) -> Option<usize> {
        match self {
            PolygonError::NonFinite(i) => Some(*i),
            PolygonError::OffImage { index, .. }
            | PolygonError::AboveHorizon { index, .. }
            | PolygonError::OffPlane { index, .. } => Some(*index),
            _ => None,
        }
    }
}

/// A simple polygon on the plane Z = z, counter-clockwise seen from above (+Z).
#[derive(Clone, Debug, PartialEq)]
pub struct GroundPolygon {
    /// Height of the plane.
    pub z: f64,
    /// Vertices (x, y) in world metres, counter-clockwise seen from above.
    pub points: Vec<DVec2>,
}

impl GroundPolygon {
    /// Builds and validates a polygon from (x, y) points: at least 3, finite, non-degenerate,
    /// not self-intersecting; reorders clockwise input to counter-clockwise.
    pub fn new(z: f64, points: Vec<DVec2>) -> Result<Self, PolygonError> {
        if points.len() < 3 {
            return Err(PolygonError::TooFewPoints(points.len()));
        }
        if let Some(i) = points.iter().position(|p| !p.is_finite()) {
            return Err(PolygonError::NonFinite(i));
        }
        let mut poly = Self { z, points };
        if let Some((a, b)) = poly.crossing_edges() {
            return Err(PolygonError::SelfIntersecting(a, b));
        }
        let area = poly.signed_area();
        if area.abs() < MIN_POLYGON_AREA_M2 {
            return Err(PolygonError::Degenerate(area.abs()));
        }
        if area < 0.0 {
            poly.points.reverse();
        }
        Ok(poly)
    }

    /// Signed area by the shoelace formula (positive = counter-clockwise seen from above).
    pub fn signed_area(&self) -> f64 {
        let n = self.points.len();
        (0..n).map(|i| self.points[i].perp_dot(self.points[(i + 1) % n])).sum::<f64>() / 2.0
    }

    /// The vertices as world points.
    pub fn world_points(&self) -> Vec<DVec3> {
        self.points.iter().map(|p| p.extend(self.z)).collect()
    }

    /// True when (x, y) lies inside (even–odd crossing rule).
    pub fn contains(&self, p: DVec2) -> bool {
        let n = self.points.len();
        let mut inside = false;
        for i in 0..n {
            let (a, b) = (self.points[i], self.points[(i + 1) % n]);
            if (a.y > p.y) != (b.y > p.y) {
                let x = a.x + (p.y - a.y) / (b.y - a.y) * (b.x - a.x);
                if p.x < x {
                    inside = !inside;
                }
            }
        }
        inside
    }

    /// The smallest half-size of an origin-centred, axis-aligned square holding the polygon
    /// (the shape of the schema's `ground` square).
    pub fn centred_half_extent(&self) -> f64 {
        self.points.iter().map(|p| p.x.abs().max(p.y.abs())).fold(0.0, f64::max)
    }

    /// Triangulates the polygon by ear clipping (Meisters 1975): repeatedly cut off a convex
    /// vertex whose triangle holds no other vertex. Indices into `points`, counter-clockwise.
    pub fn triangles(&self) -> Vec<[u32; 3]> {
        let mut idx: Vec<usize> = (0..self.points.len()).collect();
        let mut out = Vec::with_capacity(idx.len().saturating_sub(2));
        let p = &self.points;
        while idx.len() > 3 {
            let n = idx.len();
            let ear = (0..n).find(|&k| {
                let (a, b, c) = (p[idx[(k + n - 1) % n]], p[idx[k]], p[idx[(k + 1) % n]]);
                if (b - a).perp_dot(c - b) <= 0.0 {
                    return false; // reflex or flat vertex
                }
                idx.iter().all(|&j| {
                    j == idx[(k + n - 1) % n]
                        || j == idx[k]
                        || j == idx[(k + 1) % n]
                        || !in_triangle(p[j], a, b, c)
                })
            });
            // A simple polygon always has an ear (two, by Meisters' theorem); fall back to the
            // first vertex on rounding trouble so the loop ends.
            let k = ear.unwrap_or(0);
            out.push([idx[(k + n - 1) % n] as u32, idx[k] as u32, idx[(k + 1) % n] as u32]);
            idx.remove(k);
        }
        out.push([idx[0] as u32, idx[1] as u32, idx[2] as u32]);
        out
    }

    /// The first pair of non-adjacent edges that cross, if any (O(n²), polygons are small).
    fn crossing_edges(&self) -> Option<(usize, usize)> {
        let n = self.points.len();
        for i in 0..n {
            for j in i + 1..n {
                let adjacent = j == i + 1 || (i == 0 && j == n - 1);
                if adjacent {
                    continue;
                }
                let (a, b) = (self.points[i], self.points[(i + 1) % n]);
                let (c, d) = (self.points[j], self.points[(j + 1) % n]);
                if segments_cross(a, b, c, d) {
                    return Some((i, j));
                }
            }
        }
        None
    }
}

fn in_triangle(p: DVec2, a: DVec2, b: DVec2, c: DVec2) -> bool {
    let s1 = (b - a).perp_dot(p - a);
    let s2 = (c - b).perp_dot(p - b);
    let s3 = (a - c).perp_dot(p - c);
    s1 >= 0.0 && s2 >= 0.0 && s3 >= 0.0
}

fn segments_cross(a: DVec2, b: DVec2, c: DVec2, d: DVec2) -> bool {
    let o1 = (b - a).perp_dot(c - a);
    let o2 = (b - a).perp_dot(d - a);
    let o3 = (d - c).perp_dot(a - c);
    let o4 = (d - c).perp_dot(b - c);
    (o1 * o2 < 0.0) && (o3 * o4 < 0.0)
}

/// Sub-pixel samples per axis of [`GroundPolygon::pixel_coverage`].
const COVERAGE_SAMPLES: usize = 4;

impl GroundPolygon {
    /// The fraction of each pixel of the ideal pinhole image whose ray meets the plane inside
    /// the polygon (4×4 stratified sub-pixel rays); the render's size and geometry.
    pub fn pixel_coverage(&self, camera: &PinholeCamera) -> Image<f32> {
        let (w, h) = (camera.width as usize, camera.height as usize);
        let c = camera.center_world();
        let n = COVERAGE_SAMPLES;
        let mut out = Image::new(w, h, 0.0f32);
        for y in 0..h {
            for x in 0..w {
                let mut hits = 0;
                for sy in 0..n {
                    for sx in 0..n {
                        let px = DVec2::new(
                            x as f64 - 0.5 + (sx as f64 + 0.5) / n as f64,
                            y as f64 - 0.5 + (sy as f64 + 0.5) / n as f64,
                        );
                        let d = camera.ray_direction_world(px);
                        let t = (self.z - c.z) / d.z;
                        if d.z < 0.0 && t > 0.0 && self.contains((c + d * t).truncate()) {
                            hits += 1;
                        }
                    }
                }
                *out.get_mut(x, y) = hits as f32 / (n * n) as f32;
            }
        }
        out
    }
}

/// Checks that the camera is above the plane Z = z and that some pixel sees it.
pub fn check_camera_sees_plane(camera: &PinholeCamera, z: f64) -> Result<(), PolygonError> {
    let c = camera.center_world();
    if !(c.z > z) {
        return Err(PolygonError::CameraBelowPlane { camera_z: c.z, plane_z: z });
    }
    // The image is convex and the plane's visibility is linear in the ray direction, so some
    // pixel sees the plane iff one of the frame's corners looks down.
    let (w, h) = (camera.width as f64 - 0.5, camera.height as f64 - 0.5);
    let corners = [DVec2::new(-0.5, -0.5), DVec2::new(w, -0.5), DVec2::new(-0.5, h), DVec2::new(w, h)];
    if corners.iter().all(|p| camera.ray_direction_world(*p).z >= 0.0) {
        return Err(PolygonError::CameraLooksAway(z));
    }
    Ok(())
}

/// Back-projects pixels clicked on the plate to the plane Z = z: each pixel is undistorted with
/// the camera's lens model, its ray `C + t·d` meets the plane at `t = (z − C_z) / d_z`.
pub fn ground_from_pixels(
    camera: &PinholeCamera,
    pixels: &[[f64; 2]],
    z: f64,
) -> Result<GroundPolygon, PolygonError> {
    if pixels.len() < 3 {
        return Err(PolygonError::TooFewPoints(pixels.len()));
    }
    check_camera_sees_plane(camera, z)?;
    let mut points = Vec::with_capacity(pixels.len());
    for (index, &px) in pixels.iter().enumerate() {
        points.push(ground_point_from_pixel(camera, px, z, index)?);
    }
    GroundPolygon::new(z, points)
}

/// Where the ray through a pixel of the plate (the lens's distorted image, pixel centres at
/// integers) meets the plane Z = z: (x, y) in world metres. `index` names the point in errors.
pub fn ground_point_from_pixel(
    camera: &PinholeCamera,
    [x, y]: [f64; 2],
    z: f64,
    index: usize,
) -> Result<DVec2, PolygonError> {
    let (w, h) = (camera.width as f64, camera.height as f64);
    if !(x.is_finite() && y.is_finite()) {
        return Err(PolygonError::NonFinite(index));
    }
    if x < -0.5 || y < -0.5 || x > w - 0.5 || y > h - 0.5 {
        return Err(PolygonError::OffImage { index, x, y, width: camera.width, height: camera.height });
    }
    // The clicked pixel is on the real (distorted) image: undistort to the pinhole ray.
    let center = camera.center_world();
    let n_d = camera.normalized_from_pixel(DVec2::new(x, y));
    let n = camera.dist.undistort(n_d).ok_or(PolygonError::NonFinite(index))?;
    let d = camera.world_from_camera_dir(DVec3::new(n.x, n.y, 1.0));
    let t = (z - center.z) / d.z;
    if !(d.z < 0.0 && t.is_finite() && t > 0.0) {
        return Err(PolygonError::AboveHorizon { index, x, y });
    }
    Ok((center + d * t).truncate())
}

/// A polygon from world points, each of which must lie on the plane Z = z.
pub fn ground_from_points(points: &[[f64; 3]], z: f64) -> Result<GroundPolygon, PolygonError> {
    if points.len() < 3 {
        return Err(PolygonError::TooFewPoints(points.len()));
    }
    for (index, p) in points.iter().enumerate() {
        if p.iter().any(|v| !v.is_finite()) {
            return Err(PolygonError::NonFinite(index));
        }
        if (p[2] - z).abs() > PLANE_TOLERANCE_M {
            return Err(PolygonError::OffPlane { index, z: p[2], plane_z: z });
        }
    }
    GroundPolygon::new(z, points.iter().map(|p| DVec2::new(p[0], p[1])).collect())
}

/// The scene's local ground polygon, if its `local` key gives one; errors name the scene file
/// and the key (e.g. `local.ground_pixels[2]`).
pub fn resolve_local_ground(scene: &LoadedScene) -> Result<Option<GroundPolygon>, SceneError> {
    let Some(local) = &scene.file.local else { return Ok(None) };
    let z = scene.file.ground.as_ref().map_or(0.0, |g| g.z);
    let invalid = |key: &str, e: PolygonError| SceneError::Invalid {
        file: scene.source.clone(),
        key: match e.point() {
            Some(i) => format!("{key}[{i}]"),
            None => key.to_string(),
        },
        message: e.to_string(),
    };
    match (&local.ground_pixels, &local.ground_points) {
        (Some(_), Some(_)) => Err(SceneError::Invalid {
            file: scene.source.clone(),
            key: "local".into(),
            message: "give ground_pixels or ground_points, not both".into(),
        }),
        (Some(px), None) => {
            ground_from_pixels(&scene.camera, px, z).map(Some).map_err(|e| invalid("local.ground_pixels", e))
        }
        (None, Some(pts)) => {
            ground_from_points(pts, z).map(Some).map_err(|e| invalid("local.ground_points", e))
        }
        (None, None) => Ok(None),
    }
}

/// Debevec 1998 §5: the local scene's per-pixel albedo, so that rendering it reproduces the
/// plate. `unit` is the local scene rendered with albedo 1 (radiance = irradiance / π for a
/// Lambertian ground, which does not see itself), `coverage` its ground coverage (alpha), both
/// at the plate's geometry; then `albedo = plate / unit`, clamped to [0, MAX_ALBEDO]. Pixels not
/// fully on the ground or too dark to measure get `fallback`. Returns the albedo image and the
/// number of pixels clamped at [`MAX_ALBEDO`].
pub fn albedo_from_plate(
    plate: &Image<Rgb>,
    unit: &Image<Rgb>,
    coverage: &Image<f32>,
    fallback: Rgb,
    file: &Path,
) -> Result<(Image<Rgb>, usize), SceneError> {
    let size = |i: &Image<Rgb>| (i.width, i.height);
    if size(plate) != size(unit) || (coverage.width, coverage.height) != size(unit) {
        return Err(SceneError::Invalid {
            file: file.to_path_buf(),
            key: "local.albedo".into(),
            message: format!(
                "plate {}x{}, unit-albedo render {}x{} and coverage {}x{} must have one size",
                plate.width, plate.height, unit.width, unit.height, coverage.width, coverage.height
            ),
        });
    }
    let mut clamped = 0;
    let data = plate
        .data
        .iter()
        .zip(&unit.data)
        .zip(&coverage.data)
        .map(|((p, u), a)| {
            if !(*a >= MIN_GROUND_COVERAGE) || !(u.min_element() > MIN_UNIT_RADIANCE) {
                return fallback;
            }
            let rho = *p / *u;
            if !rho.is_finite() {
                return fallback;
            }
            if rho.max_element() > MAX_ALBEDO {
                clamped += 1;
            }
            rho.clamp(Rgb::ZERO, Rgb::splat(MAX_ALBEDO))
        })
        .collect();
    Ok((Image { width: plate.width, height: plate.height, data }, clamped))
}

/// Resamples a per-pixel albedo (at the plate's geometry) into a texture over the schema's
/// origin-centred ground square of half-size `half` at height `z`: each texel's centre is
/// projected into the plate with the camera (lens distortion included) and the albedo is read
/// there bilinearly; texels the camera does not see get `fallback`. Texel (col, row) covers
/// x = −half + (col + ½)·2·half/res, y = half − (row + ½)·2·half/res (row 0 at +Y, as the
/// renderer's ground texture is laid out).
pub fn ground_texture_from_pixels(
    camera: &PinholeCamera,
    albedo: &Image<Rgb>,
    z: f64,
    half: f64,
    resolution: usize,
    fallback: Rgb,
) -> Image<Rgb> {
    let res = resolution.max(1);
    let step = 2.0 * half / res as f64;
    let (w, h) = (albedo.width as f64, albedo.height as f64);
    let mut tex = Image::new(res, res, fallback);
    for row in 0..res {
        for col in 0..res {
            let p = DVec3::new(-half + (col as f64 + 0.5) * step, half - (row as f64 + 0.5) * step, z);
            let Some(px) = camera.project(p) else { continue };
            if px.x < -0.5 || px.y < -0.5 || px.x > w - 0.5 || px.y > h - 0.5 {
                continue;
            }
            *tex.get_mut(col, row) = albedo.sample_bilinear(px.x as f32, px.y as f32);
        }
    }
    tex
}

#[cfg(test)]
mod tests {
    use super::*;

    fn camera() -> PinholeCamera {
        PinholeCamera::look_at(
            640,
            480,
            600.0,
            DVec3::new(0.0, -4.0, 1.6),
            DVec3::new(0.0, 0.0, 0.0),
            DVec3::Z,
        )
    }

    #[test]
    fn clicked_pixels_back_project_to_the_world_points() {
        let cam = camera();
        let world = [
            DVec3::new(-1.0, -1.0, 0.0),
            DVec3::new(1.2, -0.8, 0.0),
            DVec3::new(0.9, 1.5, 0.0),
            DVec3::new(-1.1, 1.0, 0.0),
        ];
        let px: Vec<[f64; 2]> = world.iter().map(|p| cam.project(*p).unwrap().to_array()).collect();
        let poly = ground_from_pixels(&cam, &px, 0.0).unwrap();
        for (a, b) in poly.world_points().iter().zip(&world) {
            assert!((*a - *b).length() < 1e-9, "{a} vs {b}");
        }
        assert!(poly.signed_area() > 0.0);
        assert!(poly.contains(DVec2::ZERO) && !poly.contains(DVec2::new(3.0, 0.0)));
        // Clockwise input is reordered.
        let mut rev = px.clone();
        rev.reverse();
        assert!(ground_from_pixels(&cam, &rev, 0.0).unwrap().signed_area() > 0.0);
    }

    #[test]
    fn distorted_clicks_are_undistorted_first() {
        let mut cam = camera();
        cam.dist = inlay_core::Distortion([-0.2, 0.05, 0.0, 0.0, 0.0]);
        let world = [DVec3::new(-1.5, -1.2, 0.0), DVec3::new(1.5, -1.2, 0.0), DVec3::new(0.0, 2.0, 0.0)];
        let px: Vec<[f64; 2]> = world.iter().map(|p| cam.project(*p).unwrap().to_array()).collect();
        let poly = ground_from_pixels(&cam, &px, 0.0).unwrap();
        for (a, b) in poly.world_points().iter().zip(&world) {
            assert!((*a - *b).length() < 1e-7, "{a} vs {b}");
        }
    }

    #[test]
    fn bad_polygons_and_cameras_are_refused() {
        let cam = camera();
        assert_eq!(
            ground_from_pixels(&cam, &[[1.0, 400.0], [5.0, 400.0]], 0.0),
            Err(PolygonError::TooFewPoints(2))
        );
        let off =
            ground_from_pixels(&cam, &[[10.0, 400.0], [700.0, 400.0], [300.0, 300.0]], 0.0).unwrap_err();
        assert!(matches!(off, PolygonError::OffImage { index: 1, .. }), "{off}");
        // A row above the horizon: a camera looking down 8.5° with a ±22° field of view.
        let level = PinholeCamera::look_at(
            640,
            480,
            600.0,
            DVec3::new(0.0, -4.0, 1.6),
            DVec3::new(0.0, 0.0, 1.0),
            DVec3::Z,
        );
        let up = ground_from_pixels(&level, &[[10.0, 400.0], [600.0, 400.0], [300.0, 0.0]], 0.0);
        assert!(matches!(up, Err(PolygonError::AboveHorizon { index: 2, .. })), "{up:?}");
        // A camera looking up at the sky never sees the plane.
        let sky = PinholeCamera::look_at(
            640,
            480,
            600.0,
            DVec3::new(0.0, -4.0, 1.6),
            DVec3::new(0.0, 0.0, 8.0),
            DVec3::Z,
        );
        let e = ground_from_pixels(&sky, &[[10.0, 400.0], [600.0, 400.0], [300.0, 300.0]], 0.0).unwrap_err();
        assert_eq!(e, PolygonError::CameraLooksAway(0.0));
        assert!(e.to_string().contains("looks away"));
        // Below the plane.
        assert!(matches!(check_camera_sees_plane(&cam, 2.0), Err(PolygonError::CameraBelowPlane { .. })));
        // Self-intersecting bow tie and a degenerate line.
        let bow = [DVec2::new(0.0, 0.0), DVec2::new(1.0, 1.0), DVec2::new(1.0, 0.0), DVec2::new(0.0, 1.0)];
        assert!(matches!(GroundPolygon::new(0.0, bow.to_vec()), Err(PolygonError::SelfIntersecting(..))));
        let line = [DVec2::ZERO, DVec2::X, DVec2::X * 2.0];
        assert!(matches!(GroundPolygon::new(0.0, line.to_vec()), Err(PolygonError::Degenerate(_))));
        assert!(matches!(
            ground_from_points(&[[0.0, 0.0, 0.0], [1.0, 0.0, 0.5], [0.0, 1.0, 0.0]], 0.0),
            Err(PolygonError::OffPlane { index: 1, .. })
        ));
    }

    #[test]
    fn coverage_is_one_inside_zero_outside() {
        let cam = camera();
        let sq = [[-1.0, -1.0, 0.0], [1.0, -1.0, 0.0], [1.0, 1.0, 0.0], [-1.0, 1.0, 0.0]];
        let poly = ground_from_points(&sq, 0.0).unwrap();
        let cov = poly.pixel_coverage(&cam);
        let centre = cam.project(DVec3::ZERO).unwrap();
        assert_eq!(*cov.get(centre.x as usize, centre.y as usize), 1.0);
        assert_eq!(*cov.get(5, 5), 0.0);
        assert!(cov.data.iter().any(|v| *v > 0.0 && *v < 1.0), "partial pixels at the edge");
    }

    #[test]
    fn ear_clipping_covers_a_concave_polygon() {
        // An L shape: area 3, five triangles' worth of vertices → 4 triangles.
        let l = [(0.0, 0.0), (2.0, 0.0), (2.0, 1.0), (1.0, 1.0), (1.0, 2.0), (0.0, 2.0)];
        let poly = GroundPolygon::new(0.0, l.iter().map(|&(x, y)| DVec2::new(x, y)).collect()).unwrap();
        let tris = poly.triangles();
        assert_eq!(tris.len(), 4);
        let area: f64 = tris
            .iter()
            .map(|t| {
                let [a, b, c] = t.map(|i| poly.points[i as usize]);
                (b - a).perp_dot(c - a) / 2.0
            })
            .sum();
        assert!(
            (area - 3.0).abs() < 1e-12
                && tris.iter().all(|t| {
                    let [a, b, c] = t.map(|i| poly.points[i as usize]);
                    (b - a).perp_dot(c - a) > 0.0
                })
        );
        assert_eq!(poly.centred_half_extent(), 2.0);
    }

    #[test]
    fn albedo_is_plate_over_unit_render_and_projects_to_a_texture() {
        let cam = camera();
        let (w, h) = (640, 480);
        let plate = Image::new(w, h, Rgb::new(0.2, 0.3, 0.9));
        let unit = Image::new(w, h, Rgb::splat(0.5));
        let mut cov = Image::new(w, h, 1.0f32);
        *cov.get_mut(0, 0) = 0.5;
        let (rho, clamped) =
            albedo_from_plate(&plate, &unit, &cov, Rgb::splat(0.5), Path::new("s.json")).unwrap();
        assert!((*rho.get(10, 10) - Rgb::new(0.4, 0.6, 1.0)).abs().max_element() < 1e-6);
        assert_eq!(clamped, w * h - 1, "blue 1.8 is clamped to 1");
        assert_eq!(*rho.get(0, 0), Rgb::splat(0.5), "partly covered pixel gets the fallback");
        let e = albedo_from_plate(&plate, &Image::new(4, 4, Rgb::ONE), &cov, Rgb::ONE, Path::new("s.json"));
        assert!(e.unwrap_err().to_string().contains("local.albedo"));
        // The texel under the image centre reads the albedo; a texel behind the camera the fallback.
        let tex = ground_texture_from_pixels(&cam, &rho, 0.0, 5.0, 10, Rgb::ZERO);
        assert!((*tex.get(5, 4) - Rgb::new(0.4, 0.6, 1.0)).abs().max_element() < 1e-6);
        assert_eq!(*tex.get(5, 9), Rgb::ZERO, "y = -4.5 is behind the camera at y = -4");
    }

    #[test]
    fn the_local_key_loads_and_errors_name_the_key() {
        let scene = |local: &str| {
            format!(
                r#"{{"camera": {{"width": 640, "height": 480, "K": [[600, 0, 319.5], [0, 600, 239.5], [0, 0, 1]],
                   "R": [[1, 0, 0], [0, -0.3713906763541037, -0.9284766908852594],
                         [0, 0.9284766908852594, -0.3713906763541037]],
                   "t": [0, 0, 4.308131845707603]}}, {local}}}"#
            )
        };
        let load = |local: &str| crate::load_scene_str(&scene(local), false, Path::new("/tmp")).unwrap();
        assert!(resolve_local_ground(&load(r#""render": {}"#)).unwrap().is_none());
        let ok =
            load(r#""local": {"ground_pixels": [[10, 470], [630, 470], [320, 300]], "albedo": "plate"}"#);
        assert_eq!(ok.file.local.as_ref().unwrap().albedo, AlbedoSource::Plate);
        let poly = resolve_local_ground(&ok).unwrap().unwrap();
        assert_eq!(poly.points.len(), 3);
        let off = load(r#""local": {"ground_pixels": [[10, 470], [630, 470], [320, 900]]}"#);
        let e = resolve_local_ground(&off).unwrap_err().to_string();
        assert!(e.contains("local.ground_pixels[2]") && e.contains("off the 640x480 image"), "{e}");
        let few = load(r#""local": {"ground_points": [[0, 0, 0], [1, 0, 0]]}"#);
        let e = resolve_local_ground(&few).unwrap_err().to_string();
        assert!(e.contains("local.ground_points") && e.contains("at least 3"), "{e}");
        let bad =
            crate::load_scene_str(&scene(r#""local": {"albedo": "texture"}"#), false, Path::new("/tmp"));
        let e = bad.unwrap_err().to_string();
        assert!(e.contains("local.albedo") && e.contains("uniform") && e.contains("plate"), "{e}");
    }
}
