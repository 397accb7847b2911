//! A z-buffer rasteriser for a model seen through a camera: which triangle is nearest at each
//! pixel centre. It draws the overlays' outlines and makes the simulated scans of the tests.

use glam::{DVec2, DVec3};
use inlay_core::{Image, PinholeCamera};

use crate::cloud::PointCloud;
use crate::model::Model;
use crate::rng::Rng;

/// The nearest triangle per pixel (`u32::MAX` where none) and its camera depth.
#[derive(Clone, Debug)]
pub struct IdBuffer {
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// Triangle index per pixel, row-major.
    pub id: Vec<u32>,
    /// Camera-frame depth per pixel.
    pub depth: Vec<f64>,
}

/// Rasterises `model` (world coordinates) through `camera`; `distorted` projects the vertices
/// with the lens distortion (overlays on photos), else with the ideal pinhole.
pub fn rasterize(model: &Model, camera: &PinholeCamera, distorted: bool) -> IdBuffer {
    let (w, h) = (camera.width as usize, camera.height as usize);
    let mut buf =
        IdBuffer { width: w, height: h, id: vec![u32::MAX; w * h], depth: vec![f64::INFINITY; w * h] };
    let proj: Vec<Option<(DVec2, f64)>> = model
        .positions
        .iter()
        .map(|&p| {
            let z = camera.camera_from_world(p).z;
            if z <= 1e-6 {
                return None;
            }
            let px = if distorted { camera.project(p)? } else { camera.project_pinhole(p)? };
            Some((px, z))
        })
        .collect();
    for (ti, t) in model.triangles.iter().enumerate() {
        let (Some(a), Some(b), Some(c)) = (proj[t[0] as usize], proj[t[1] as usize], proj[t[2] as usize])
        else {
            continue;
        };
        let area = (b.0 - a.0).perp_dot(c.0 - a.0);
        if area.abs() < 1e-12 {
            continue;
        }
        let lo = a.0.min(b.0).min(c.0).ceil().max(DVec2::ZERO);
        let hi = a.0.max(b.0).max(c.0).floor().min(DVec2::new(w as f64 - 1.0, h as f64 - 1.0));
        if lo.x > hi.x || lo.y > hi.y {
            continue;
        }
        for y in lo.y as usize..=hi.y as usize {
            for x in lo.x as usize..=hi.x as usize {
                let p = DVec2::new(x as f64, y as f64);
                let w0 = (b.0 - p).perp_dot(c.0 - p) / area;
                let w1 = (c.0 - p).perp_dot(a.0 - p) / area;
                let w2 = 1.0 - w0 - w1;
                if w0 < 0.0 || w1 < 0.0 || w2 < 0.0 {
                    continue;
                }
                // Perspective-correct depth: 1/z is affine in the image.
                let z = 1.0 / (w0 / a.1 + w1 / b.1 + w2 / c.1);
                let k = y * w + x;
                if z < buf.depth[k] {
                    buf.depth[k] = z;
                    buf.id[k] = ti as u32;
                }
            }
        }
    }
    buf
}

/// A simulated range scan (a stereo or depth camera): the model's point under every pixel
/// centre that sees it (the pixel ray meets the nearest triangle: occlusion from the z-buffer),
/// with the face normal turned toward the camera; faces seen at grazing angles (|cos| < 0.1)
/// are left out, as a stereo matcher would. Then Gaussian noise of `noise_m` per axis.
pub fn simulate_scan(model: &Model, camera: &PinholeCamera, noise_m: f64, seed: u64) -> PointCloud {
    let buf = rasterize(model, camera, false);
    let eye = camera.center_world();
    let mut rng = Rng::new(seed);
    let mut points = Vec::new();
    let mut normals = Vec::new();
    for y in 0..buf.height {
        for x in 0..buf.width {
            let t = buf.id[y * buf.width + x];
            if t == u32::MAX {
                continue;
            }
            let [a, b, c] = model.triangles[t as usize].map(|i| model.positions[i as usize]);
            let mut n = (b - a).cross(c - a).normalize();
            let d = camera.ray_direction_world(DVec2::new(x as f64, y as f64));
            let cos = n.dot(d);
            if cos.abs() < 0.1 {
                continue;
            }
            if cos > 0.0 {
                n = -n;
            }
            let s = (a - eye).dot(n) / d.dot(n);
            let p = eye + d * s;
            let e = DVec3::new(rng.normal(), rng.normal(), rng.normal()) * noise_m;
            points.push(p + e);
            normals.push(n);
        }
    }
    PointCloud { points, normals: Some(normals), colours: None }
}

/// Draws the outline of `model` (world coordinates) seen through `camera` on `img`: the
/// silhouette's boundary pixels (2 px wide) in `color`, its inside tinted lightly.
pub fn draw_outline(img: &mut Image<[u8; 3]>, model: &Model, camera: &PinholeCamera, color: [u8; 3]) {
    let buf = rasterize(model, camera, true);
    let (w, h) = (buf.width.min(img.width), buf.height.min(img.height));
    let inside = |x: i64, y: i64| {
        x >= 0
            && y >= 0
            && (x as usize) < buf.width
            && (y as usize) < buf.height
            && buf.id[y as usize * buf.width + x as usize] != u32::MAX
    };
    for y in 0..h as i64 {
        for x in 0..w as i64 {
            let k = y as usize * img.width + x as usize;
            if inside(x, y) {
                let edge = [(-1, 0), (1, 0), (0, -1), (0, 1), (-2, 0), (2, 0), (0, -2), (0, 2)]
                    .iter()
                    .any(|&(dx, dy)| !inside(x + dx, y + dy));
                let px = &mut img.data[k];
                if edge {
                    *px = color;
                } else {
                    for c in 0..3 {
                        px[c] = ((px[c] as u32 * 3 + color[c] as u32) / 4) as u8;
                    }
                }
            }
        }
    }
}
