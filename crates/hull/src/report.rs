//! The hull seen again from every view: its silhouette (the mesh rasterised at pixel centres
//! through the view's camera, distortion included) against the view's mask, as the
//! intersection over union and the mean and largest distance between the two outlines (px),
//! and a picture of both outlines drawn on the photo.

use inlay_core::glam::DVec2;
use inlay_core::{Image, PinholeCamera};
use rayon::prelude::*;
use serde::Serialize;

use crate::carve::View;
use crate::distance::squared_distance;
use crate::mask::Mask;
use crate::mesh::HullMesh;

/// The colour of the mask's outline in the pictures (green).
pub const MASK_COLOUR: [u8; 3] = [40, 230, 60];
/// The colour of the hull's projected outline in the pictures (magenta).
pub const HULL_COLOUR: [u8; 3] = [255, 40, 220];

/// How well the hull's projection matches one view's silhouette.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct ViewReprojection {
    /// The view's name.
    pub view: String,
    /// Intersection over union of the hull's projected silhouette and the mask.
    pub iou: f64,
    /// Mean distance between the two outlines (px; both ways, every outline pixel of each to
    /// the nearest of the other).
    pub contour_mean_px: f64,
    /// Largest distance between the two outlines (px).
    pub contour_max_px: f64,
    /// Object pixels of the mask.
    pub mask_px: usize,
    /// Pixels the hull covers.
    pub hull_px: usize,
}

/// The mesh's silhouette in `cam`: pixels whose centre a triangle covers.
pub fn rasterize(mesh: &HullMesh, cam: &PinholeCamera) -> Mask {
    let (w, h) = (cam.width as usize, cam.height as usize);
    let projected: Vec<Option<DVec2>> =
        mesh.positions.par_iter().map(|p| cam.project(inlay_core::glam::DVec3::from_array(*p))).collect();
    // Rows of the image in bands, each filled by the triangles that reach it.
    let band = 16usize;
    let mut inside = vec![false; w * h];
    inside.par_chunks_mut(w * band).enumerate().for_each(|(bi, rows)| {
        let (y_lo, y_hi) = (bi * band, (bi * band + rows.len() / w).saturating_sub(1));
        for t in &mesh.triangles {
            let (Some(a), Some(b), Some(c)) =
                (projected[t[0] as usize], projected[t[1] as usize], projected[t[2] as usize])
            else {
                continue;
            };
            let ymin = a.y.min(b.y).min(c.y).ceil().max(y_lo as f64);
            let ymax = a.y.max(b.y).max(c.y).floor().min(y_hi as f64);
            if ymin > ymax {
                continue;
            }
            let xmin = a.x.min(b.x).min(c.x).ceil().max(0.0);
            let xmax = a.x.max(b.x).max(c.x).floor().min(w as f64 - 1.0);
            if xmin > xmax {
                continue;
            }
            let area = (b - a).perp_dot(c - a);
            if area == 0.0 {
                continue;
            }
            let s = area.signum();
            for y in ymin as usize..=ymax as usize {
                for x in xmin as usize..=xmax as usize {
                    let p = DVec2::new(x as f64, y as f64);
                    let e0 = s * (b - a).perp_dot(p - a);
                    let e1 = s * (c - b).perp_dot(p - b);
                    let e2 = s * (a - c).perp_dot(p - c);
                    if e0 >= 0.0 && e1 >= 0.0 && e2 >= 0.0 {
                        rows[(y - y_lo) * w + x] = true;
                    }
                }
            }
        }
    });
    Mask { width: w, height: h, inside }
}

/// Compares a silhouette with the mask of the same view.
pub fn compare(view: &str, mask: &Mask, hull: &Mask) -> ViewReprojection {
    let inter = mask.inside.iter().zip(&hull.inside).filter(|(a, b)| **a && **b).count();
    let union = mask.inside.iter().zip(&hull.inside).filter(|(a, b)| **a || **b).count();
    let (cm, ch) = (mask.contour(), hull.contour());
    let (dm, dh) =
        (squared_distance(mask.width, mask.height, &cm), squared_distance(hull.width, hull.height, &ch));
    let far = (mask.width + mask.height) as f64;
    let mut sum = 0.0;
    let mut max: f64 = 0.0;
    let mut n = 0usize;
    for (outline, other) in [(&cm, &dh), (&ch, &dm)] {
        for (i, &on) in outline.iter().enumerate() {
            if on {
                let d = if other[i] > 1e11 { far } else { other[i].sqrt() };
                sum += d;
                max = max.max(d);
                n += 1;
            }
        }
    }
    ViewReprojection {
        view: view.to_string(),
        iou: if union > 0 { inter as f64 / union as f64 } else { 0.0 },
        contour_mean_px: if n > 0 { sum / n as f64 } else { far },
        contour_max_px: max,
        mask_px: mask.area(),
        hull_px: hull.area(),
    }
}

/// Every view's reprojection of `mesh`, with the hull's silhouettes (in the order of `views`).
pub fn reproject(mesh: &HullMesh, views: &[View]) -> Vec<(ViewReprojection, Mask)> {
    views
        .iter()
        .map(|v| {
            let s = rasterize(mesh, &v.camera);
            (compare(&v.name, &v.mask, &s), s)
        })
        .collect()
}

/// The photo (dimmed a little) with the mask's outline in green, the hull's in magenta (white
/// where they coincide), and a caption with the numbers.
pub fn overlay(photo: &Image<[u8; 3]>, mask: &Mask, hull: &Mask, r: &ViewReprojection) -> Image<[u8; 3]> {
    let mut img = photo.map(|p| p.map(|c| (c as u16 * 3 / 4) as u8));
    for (i, (&m, &h)) in mask.contour().iter().zip(&hull.contour()).enumerate() {
        if h {
            img.data[i] = HULL_COLOUR;
        }
        if m {
            img.data[i] = if h { [255, 255, 255] } else { MASK_COLOUR };
        }
    }
    let scale = if img.width >= 480 { 2 } else { 1 };
    let text = format!("{}  IoU {:.4}  outline {:.2} px", r.view, r.iou, r.contour_mean_px);
    inlay_core::draw::draw_text(&mut img, 4, 4, &text, scale, [255, 255, 255]);
    let legend_y = 4 + 10 * scale as i64;
    inlay_core::draw::draw_text(&mut img, 4, legend_y, "mask", scale, MASK_COLOUR);
    let x = 4 + inlay_core::draw::text_width("mask ", scale) as i64;
    inlay_core::draw::draw_text(&mut img, x, legend_y, "hull", scale, HULL_COLOUR);
    let x = x + inlay_core::draw::text_width("hull ", scale) as i64;
    inlay_core::draw::draw_text(&mut img, x, legend_y, "both", scale, [255, 255, 255]);
    img
}
