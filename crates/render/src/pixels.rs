//! Pixels: the tile size, pixel regions, and the camera sample and ray of a pixel (shared by
//! the tile loop and the splitting pilot, below both).

use glam::{Mat3, Vec3};

use crate::geometry::RenderScene;
use crate::math::Ray;
use crate::sampler::PathSampler;

/// Tile edge in pixels.
pub const TILE: usize = 16;

/// A pixel rectangle `[x0, x1) × [y0, y1)`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Region {
    /// First column.
    pub x0: usize,
    /// First row.
    pub y0: usize,
    /// One past the last column.
    pub x1: usize,
    /// One past the last row.
    pub y1: usize,
}

/// Draws a path's camera block: continuous coordinates of the sample in pixel (x, y) (a box
/// filter over the pixel) and, from the block's third dimension, its time in the shutter.
#[inline(always)]
pub(crate) fn camera_sample(
    scene: &RenderScene,
    x: usize,
    y: usize,
    sampler: &mut PathSampler,
) -> (f64, f64, f32) {
    let u = sampler.next_4d();
    (x as f64 - 0.5 + u[0] as f64, y as f64 - 0.5 + u[1] as f64, scene.time0 + scene.shutter * u[2])
}

/// The camera ray through continuous pixel coordinates (pixel centres at integers) at `time`
/// (where a moving camera is then).
#[inline(always)]
pub(crate) fn camera_ray(scene: &RenderScene, px: f64, py: f64, time: f32) -> Ray {
    camera_ray_posed(scene, camera_pose(scene, time), px, py, time)
}

/// The camera's rotation (world from camera) and centre at `time`.
#[inline(always)]
pub(crate) fn camera_pose(scene: &RenderScene, time: f32) -> (Mat3, Vec3) {
    match &scene.camera_motion {
        Some(m) => m.at(time),
        None => (scene.camera_world_from_camera, scene.camera_center),
    }
}

/// [`camera_ray`] with the camera's pose at `time` given ([`camera_pose`]): rays at one time
/// share it.
#[inline(always)]
pub(crate) fn camera_ray_posed(
    scene: &RenderScene,
    (world_from_camera, center): (Mat3, Vec3),
    px: f64,
    py: f64,
    time: f32,
) -> Ray {
    // K⁻¹ applied with the reciprocals precomputed (CameraMotion keeps K fixed).
    let k = &scene.pixel_to_camera;
    let y = (py as f32 - k.cy) * k.inv_fy;
    let x = (px as f32 - k.cx - k.skew * y) * k.inv_fx;
    let local = Vec3::new(x, y, 1.0);
    Ray { o: center, d: (world_from_camera * local).normalize(), time }
}
