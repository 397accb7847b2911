//! Proxies seen in the plate's colours (Debevec 1998 §3: the local scene's appearance taken
//! from the photograph). A proxy with `"appearance": "plate"` that a path meets after a
//! reflection or refraction (never a camera ray: those are the plate itself when compositing)
//! returns the plate's radiance where the plate's camera sees that point, divided by the
//! plate's exposure scale (so in the light's units), and ends the path there: the real
//! object's light, as photographed, is what a synthetic mirror shows of it. Where the plate's
//! camera does not see the point (its far side, or hidden behind other real surfaces) the
//! proxy keeps its material.
//!
//! Visibility from the plate's camera is a depth map of the local scene (ground and proxies,
//! no synthetic objects) traced once through every plate pixel, tested like a shadow map.

use std::sync::Arc;

use glam::{DVec2, Vec3};
use inlay_core::{Image, PinholeCamera, Rgb};

use crate::geometry::{DifferentialScene, RenderScene};
use crate::math::Ray;

/// A point is seen by the plate's camera when it is no farther than the depth map's surface by
/// this fraction of the distance (plus a small absolute margin, metres).
const DEPTH_TOLERANCE: f32 = 0.01;
const DEPTH_MARGIN_M: f32 = 1e-3;

/// The plate as a light source for proxies: its radiance in the light's units, the camera it
/// was taken with, and that camera's depth map of the local scene.
#[derive(Clone, Debug)]
pub struct PlateLookup {
    camera: PinholeCamera,
    center: Vec3,
    /// Plate radiance / exposure scale, at the camera's size.
    radiance: Arc<Image<Rgb>>,
    /// Distance from the camera centre to the first local-scene surface per pixel (∞: none).
    depth: Vec<f32>,
}

/// Why a plate cannot light the proxies.
#[derive(Debug, thiserror::Error)]
pub enum PlateError {
    /// The plate is not the camera's size.
    #[error("the plate is {0}x{1} but the camera is {2}x{3}")]
    Size(usize, usize, u32, u32),
    /// The scale is not a positive number.
    #[error("the plate's exposure scale must be finite and > 0, got {0}")]
    Scale(f32),
}

impl PlateLookup {
    /// The plate `plate` (its own units) taken by `camera`, with the exposure `scale` from the
    /// light's units to the plate's; `local` is the local scene (ground and proxies) whose
    /// depth map decides what the camera sees.
    pub fn new(
        camera: &PinholeCamera,
        plate: &Image<Rgb>,
        scale: f32,
        local: &RenderScene,
    ) -> Result<Self, PlateError> {
        if (plate.width, plate.height) != (camera.width as usize, camera.height as usize) {
            return Err(PlateError::Size(plate.width, plate.height, camera.width, camera.height));
        }
        if !(scale.is_finite() && scale > 0.0) {
            return Err(PlateError::Scale(scale));
        }
        let center = camera.center_world().as_vec3();
        let (w, h) = (plate.width, plate.height);
        let time = local.time0;
        let depth: Vec<f32> = {
            use rayon::prelude::*;
            (0..w * h)
                .into_par_iter()
                .map(|i| {
                    // The plate is the lens's (distorted) image: undistort its pixel first.
                    let px = DVec2::new((i % w) as f64, (i / w) as f64);
                    let n = camera.normalized_from_pixel(px);
                    let Some(n) = camera.dist.undistort(n) else { return f32::INFINITY };
                    let d =
                        camera.world_from_camera_dir(glam::DVec3::new(n.x, n.y, 1.0)).normalize().as_vec3();
                    let ray = Ray { o: center, d, time };
                    local.intersect(&ray, f32::INFINITY).map_or(f32::INFINITY, |(t, _)| t)
                })
                .collect()
        };
        let radiance = Arc::new(plate.map(|c| *c / scale));
        Ok(Self { camera: camera.clone(), center, radiance, depth })
    }

    /// The plate's radiance (light units) at world point `p`, when the plate's camera sees it.
    #[inline]
    pub fn radiance(&self, p: Vec3) -> Option<Vec3> {
        let px = self.camera.project(p.as_dvec3())?;
        let (w, h) = (self.radiance.width, self.radiance.height);
        if !(px.x >= -0.5 && px.y >= -0.5 && px.x < w as f64 - 0.5 && px.y < h as f64 - 0.5) {
            return None;
        }
        let (xi, yi) = ((px.x.round() as usize).min(w - 1), (px.y.round() as usize).min(h - 1));
        let dist = (p - self.center).length();
        let surface = self.depth[yi * w + xi];
        if dist > surface * (1.0 + DEPTH_TOLERANCE) + DEPTH_MARGIN_M {
            return None; // something real is in front of it
        }
        Some(self.radiance.sample_bilinear(px.x as f32, px.y as f32))
    }
}

impl RenderScene {
    /// Lights the proxies with `"appearance": "plate"` by the plate (see [`PlateLookup`]).
    pub fn with_plate(mut self, plate: Arc<PlateLookup>) -> Self {
        self.plate = Some(plate);
        self
    }

    /// True when some proxy is seen in the plate's colours.
    pub fn wants_plate(&self) -> bool {
        self.plate_seen.iter().any(|&b| b)
    }
}

impl DifferentialScene {
    /// Lights both scenes' plate-seen proxies by `plate` taken with `camera` at exposure
    /// `scale` (the depth map from the local scene).
    pub fn with_plate(
        mut self,
        camera: &PinholeCamera,
        plate: &Image<Rgb>,
        scale: f32,
    ) -> Result<Self, PlateError> {
        let lookup = Arc::new(PlateLookup::new(camera, plate, scale, &self.local)?);
        self.full.plate = Some(lookup.clone());
        self.local.plate = Some(lookup);
        Ok(self)
    }
}
