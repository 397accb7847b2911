//! The local scene's outline on the table, as the page draws it: the clicked pixels
//! back-projected to the plane (undistorted through the calibrated lens, each ray met with
//! Z = z), and a metric grid inside the outline projected back into the photo through the
//! same lens, so its lines bend as the lens bends straight lines.

use glam::{DVec2, DVec3};
use inlay_core::PinholeCamera;
use serde::Serialize;

/// Samples along each grid line and outline edge (the lens bends them between the ends).
const SAMPLES_PER_LINE: usize = 96;
/// Lines the grid aims for across the outline's longer side.
const TARGET_LINES: f64 = 8.0;

/// The outline and its grid.
#[derive(Clone, Debug, Serialize)]
pub struct GroundOverlay {
    /// The outline's corners on the plane (x, y metres), counter-clockwise from above.
    pub outline_m: Vec<[f64; 2]>,
    /// The outline's edges as photo pixels (curved by the lens).
    pub outline_px: Vec<Vec<[f64; 2]>>,
    /// The grid's lines as photo pixels, broken where they leave the outline.
    pub grid_px: Vec<Vec<[f64; 2]>>,
    /// The grid's spacing (m).
    pub spacing_m: f64,
    /// The outline's area (m²).
    pub area_m2: f64,
}

/// A round spacing (1, 2 or 5 × 10ⁿ m) giving about [`TARGET_LINES`] lines over `extent_m`.
pub fn grid_spacing(extent_m: f64) -> f64 {
    let raw = (extent_m / TARGET_LINES).max(1e-6);
    let decade = 10f64.powf(raw.log10().floor());
    [1.0, 2.0, 5.0, 10.0].iter().map(|k| k * decade).find(|s| *s >= raw).unwrap_or(10.0 * decade)
}

/// Back-projects `pixels` (clicked on the photo, in order round the outline) to Z = `z`
/// through `camera` and lays the grid; a one-line reason when the outline is not usable.
pub fn ground_overlay(camera: &PinholeCamera, pixels: &[[f64; 2]], z: f64) -> Result<GroundOverlay, String> {
    let poly = inlay_scene::local::ground_from_pixels(camera, pixels, z).map_err(|e| e.to_string())?;
    let project = |p: DVec2| camera.project(DVec3::new(p.x, p.y, z)).map(|q| [q.x, q.y]);
    let pts = &poly.points;
    let (lo, hi) =
        pts.iter().fold((DVec2::splat(f64::INFINITY), DVec2::splat(f64::NEG_INFINITY)), |(l, h), p| {
            (l.min(*p), h.max(*p))
        });
    let spacing = grid_spacing((hi - lo).max_element());
    // One polyline per run of samples inside the outline.
    let mut grid = Vec::new();
    let line = |a: DVec2, b: DVec2, grid: &mut Vec<Vec<[f64; 2]>>| {
        let mut run: Vec<[f64; 2]> = Vec::new();
        for i in 0..=SAMPLES_PER_LINE {
            let p = a.lerp(b, i as f64 / SAMPLES_PER_LINE as f64);
            match (poly.contains(p), project(p)) {
                (true, Some(q)) => run.push(q),
                _ => {
                    if run.len() > 1 {
                        grid.push(std::mem::take(&mut run));
                    }
                    run.clear();
                }
            }
        }
        if run.len() > 1 {
            grid.push(run);
        }
    };
    let mut x = (lo.x / spacing).ceil() * spacing;
    while x <= hi.x {
        line(DVec2::new(x, lo.y), DVec2::new(x, hi.y), &mut grid);
        x += spacing;
    }
    let mut y = (lo.y / spacing).ceil() * spacing;
    while y <= hi.y {
        line(DVec2::new(lo.x, y), DVec2::new(hi.x, y), &mut grid);
        y += spacing;
    }
    let outline_px = (0..pts.len())
        .map(|i| {
            let (a, b) = (pts[i], pts[(i + 1) % pts.len()]);
            (0..=SAMPLES_PER_LINE)
                .filter_map(|k| project(a.lerp(b, k as f64 / SAMPLES_PER_LINE as f64)))
                .collect()
        })
        .collect();
    Ok(GroundOverlay {
        outline_m: pts.iter().map(|p| [p.x, p.y]).collect(),
        outline_px,
        grid_px: grid,
        spacing_m: spacing,
        area_m2: poly.signed_area().abs(),
    })
}

/// The floor grid through `camera`: lines every `spacing_m` over ±`cells` cells of the origin
/// on Z = 0, as photo pixels (each line broken where it passes behind the camera).
pub fn floor_grid(camera: &PinholeCamera, spacing_m: f64, cells: i32) -> Vec<Vec<[f64; 2]>> {
    let half = spacing_m * cells as f64;
    let mut lines = Vec::new();
    for k in -cells..=cells {
        let c = k as f64 * spacing_m;
        for (a, b) in
            [(DVec2::new(c, -half), DVec2::new(c, half)), (DVec2::new(-half, c), DVec2::new(half, c))]
        {
            let mut run = Vec::new();
            for i in 0..=SAMPLES_PER_LINE {
                let p = a.lerp(b, i as f64 / SAMPLES_PER_LINE as f64);
                match camera.project(DVec3::new(p.x, p.y, 0.0)) {
                    Some(q) => run.push([q.x, q.y]),
                    None if run.len() > 1 => lines.push(std::mem::take(&mut run)),
                    None => run.clear(),
                }
            }
            if run.len() > 1 {
                lines.push(run);
            }
        }
    }
    lines
}

/// The horizon: the image of the floor's directions at infinity (the vanishing line), as
/// photo pixels where it is in front of the camera.
pub fn horizon(camera: &PinholeCamera) -> Vec<[f64; 2]> {
    let far = 1e6;
    let c = camera.center_world();
    (0..=720)
        .filter_map(|k| {
            let a = k as f64 / 720.0 * std::f64::consts::TAU;
            let q = camera.project(DVec3::new(c.x + far * a.cos(), c.y + far * a.sin(), c.z))?;
            let inside =
                q.x >= -0.5 && q.y >= -0.5 && q.x <= camera.width as f64 && q.y <= camera.height as f64;
            inside.then_some([q.x, q.y])
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spacings_are_round() {
        assert_eq!(grid_spacing(0.8), 0.1);
        assert_eq!(grid_spacing(1.2), 0.2);
        assert!((grid_spacing(0.3) - 0.05).abs() < 1e-12);
    }

    /// A known square on the table, clicked at its projected corners: its corners come back
    /// to the millimetre, the grid's points project onto the table inside it, and its area is
    /// the square's.
    #[test]
    fn a_clicked_square_comes_back_with_its_grid() {
        let mut cam =
            PinholeCamera::look_at(640, 480, 600.0, DVec3::new(0.3, -1.2, 0.9), DVec3::ZERO, DVec3::Z);
        cam.dist = inlay_core::Distortion([-0.1, 0.02, 0.0, 0.0, 0.0]);
        let square = [[-0.2, -0.2], [0.2, -0.2], [0.2, 0.2], [-0.2, 0.2]];
        let pixels: Vec<[f64; 2]> = square
            .iter()
            .map(|p| {
                let q = cam.project(DVec3::new(p[0], p[1], 0.0)).unwrap();
                [q.x, q.y]
            })
            .collect();
        let o = ground_overlay(&cam, &pixels, 0.0).unwrap();
        for (a, b) in o.outline_m.iter().zip(&square) {
            assert!((a[0] - b[0]).abs() < 1e-6 && (a[1] - b[1]).abs() < 1e-6, "{a:?} vs {b:?}");
        }
        assert!((o.area_m2 - 0.16).abs() < 1e-9);
        assert_eq!(o.spacing_m, 0.05);
        // 7 inner lines each way (x, y = -0.15 … 0.15), the boundary lines sit on the outline.
        assert!(o.grid_px.len() >= 14, "{}", o.grid_px.len());
        for line in &o.grid_px {
            for q in line {
                let ray = cam.normalized_from_pixel(DVec2::new(q[0], q[1]));
                let n = cam.dist.undistort(ray).unwrap();
                let d = cam.world_from_camera_dir(DVec3::new(n.x, n.y, 1.0));
                let c = cam.center_world();
                let t = -c.z / d.z;
                let w = c + d * t;
                assert!(w.x.abs() <= 0.2 + 1e-6 && w.y.abs() <= 0.2 + 1e-6, "{w:?}");
            }
        }
    }
}
