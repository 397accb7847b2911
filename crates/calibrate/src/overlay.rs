//! Diagnostic overlays: detected corners, reprojected corners and, on the reference view,
//! the world axes, drawn into an 8-bit RGB photo.

use glam::{DVec2, DVec3};
use inlay_core::{Image, PinholeCamera};

use crate::calibration::Calibration;

/// Colour of detected corners (green crosses).
pub const DETECTED_COLOUR: [u8; 3] = [0, 230, 0];
/// Colour of reprojected corners (magenta circles).
pub const REPROJECTED_COLOUR: [u8; 3] = [255, 0, 255];
/// Colours of the world X, Y, Z axes.
pub const AXIS_COLOURS: [[u8; 3]; 3] = [[255, 40, 40], [40, 255, 40], [60, 120, 255]];
/// Length of the drawn axes in board squares.
pub const AXIS_SQUARES: f64 = 3.0;
/// Points per drawn axis (each is projected with distortion, so axes bend with the lens).
const AXIS_STEPS: usize = 64;

/// The camera of view `index` of a calibration (its own `camera_from_world`), if posed.
pub fn view_camera(cal: &Calibration, index: usize) -> Option<PinholeCamera> {
    let v = cal.views.get(index)?;
    Some(PinholeCamera { r: v.r?, t: v.t?, ..cal.camera.clone() })
}

/// The board corners of view `index` reprojected with the calibrated camera (for a partial
/// view, the corners it shows, in the frame of its own labelling).
pub fn reprojected_corners(cal: &Calibration, index: usize) -> Option<Vec<DVec2>> {
    let cam = view_camera(cal, index)?;
    let world = cal.board.world_points();
    match &cal.views[index].ids {
        Some(ids) => ids.iter().map(|&k| world.get(k).and_then(|p| cam.project(*p))).collect(),
        None => world.iter().map(|p| cam.project(*p)).collect(),
    }
}

fn put(img: &mut Image<[u8; 3]>, x: i64, y: i64, c: [u8; 3]) {
    if x >= 0 && y >= 0 && (x as usize) < img.width && (y as usize) < img.height {
        *img.get_mut(x as usize, y as usize) = c;
    }
}

/// Draws a line segment (`thickness` pixels wide, square brush).
pub fn draw_line(img: &mut Image<[u8; 3]>, a: DVec2, b: DVec2, c: [u8; 3], thickness: i64) {
    let n = ((b - a).abs().max_element().ceil() as usize).clamp(1, 100_000);
    let r = thickness / 2;
    for k in 0..=n {
        let p = a + (b - a) * (k as f64 / n as f64);
        let (x, y) = (p.x.round() as i64, p.y.round() as i64);
        for dy in -r..=r {
            for dx in -r..=r {
                put(img, x + dx, y + dy, c);
            }
        }
    }
}

/// Draws a circle outline of radius `r`.
pub fn draw_circle(img: &mut Image<[u8; 3]>, centre: DVec2, r: f64, c: [u8; 3]) {
    let n = ((r * 8.0).ceil() as usize).max(16);
    for k in 0..n {
        let th = std::f64::consts::TAU * k as f64 / n as f64;
        let p = centre + DVec2::new(th.cos(), th.sin()) * r;
        put(img, p.x.round() as i64, p.y.round() as i64, c);
    }
}

/// Draws the overlay of view `index`: crosses on detected corners (a larger one on corner 0),
/// circles on reprojected corners, and the world axes (X red, Y green, Z blue,
/// [`AXIS_SQUARES`] squares long) when `index` is the reference view.
pub fn draw_overlay(img: &mut Image<[u8; 3]>, cal: &Calibration, index: usize) {
    let scale = (img.width.max(img.height) as f64 / 640.0).max(1.0);
    let arm = 4.0 * scale;
    if let Some(corners) = cal.views.get(index).and_then(|v| v.corners.as_ref()) {
        for (k, p) in corners.iter().enumerate() {
            let a = if k == 0 { 2.5 * arm } else { arm };
            draw_line(img, *p - DVec2::new(a, 0.0), *p + DVec2::new(a, 0.0), DETECTED_COLOUR, 1);
            draw_line(img, *p - DVec2::new(0.0, a), *p + DVec2::new(0.0, a), DETECTED_COLOUR, 1);
        }
    }
    if let Some(rep) = reprojected_corners(cal, index) {
        for p in rep {
            draw_circle(img, p, 2.5 * scale, REPROJECTED_COLOUR);
        }
    }
    if index == cal.reference {
        if let Some(cam) = view_camera(cal, index) {
            let len = AXIS_SQUARES * cal.board.square;
            let thick = (2.0 * scale).round() as i64;
            for (axis, colour) in [DVec3::X, DVec3::Y, DVec3::Z].iter().zip(AXIS_COLOURS) {
                let pts: Vec<Option<DVec2>> = (0..=AXIS_STEPS)
                    .map(|k| cam.project(*axis * (len * k as f64 / AXIS_STEPS as f64)))
                    .collect();
                for w in pts.windows(2) {
                    if let (Some(a), Some(b)) = (w[0], w[1]) {
                        draw_line(img, a, b, colour, thick);
                    }
                }
            }
        }
    }
}
