//! Synthetic chessboard photographs with known camera, distortion and poses.
//!
//! The board follows inlay's calibration convention (CONVENTIONS.md): inner corner (i, j)
//! (i < cols along a row, j < rows) is at world `(i·s, −j·s, 0)`, Z out of the board; the
//! square between corners (0,0), (1,0), (0,1), (1,1) is dark. The board has `cols + 1` by
//! `rows + 1` squares, a one-square white margin, and a grey background beyond.
//!
//! Each pixel (centre of the top-left pixel at (0, 0)) is the box-filtered average of
//! `supersample²` sub-samples. The board-plane point seen through every pixel *corner* is
//! found exactly (undistort with the inverse of OpenCV's model, cast the ray, intersect Z = 0);
//! sub-samples interpolate those bilinearly, which is exact to well below 1e-4 px for any
//! smooth lens. Then optional Gaussian blur, an illumination gradient, Gaussian noise and
//! 8-bit quantisation.

use glam::{DVec2, DVec3};
use inlay_core::rng::Pcg32;
use inlay_core::{Distortion, Image, PinholeCamera};

pub use inlay_core::Chessboard;

/// Rendering options.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RenderOptions {
    /// Sub-samples per pixel side (box filter).
    pub supersample: usize,
    /// Gaussian blur σ in pixels (0 = none).
    pub blur_sigma: f64,
    /// Gaussian noise σ on the [0, 1] scale (0 = none).
    pub noise_sigma: f64,
    /// Brightness falls linearly by this fraction from the left to the right edge.
    pub illumination_gradient: f64,
    /// Dark square, white square and background values in [0, 1].
    pub levels: [f64; 3],
    /// Noise seed.
    pub seed: u64,
}

impl Default for RenderOptions {
    fn default() -> Self {
        Self {
            supersample: 4,
            blur_sigma: 0.0,
            noise_sigma: 0.0,
            illumination_gradient: 0.0,
            levels: [0.1, 0.9, 0.45],
            seed: 1,
        }
    }
}

/// A rendered view with its ground truth.
#[derive(Clone, Debug)]
pub struct SyntheticView {
    /// The 8-bit grey image.
    pub image: Image<u8>,
    /// The true camera (K, distortion, `camera_from_world` pose of this view).
    pub camera: PinholeCamera,
    /// True pixel positions of the inner corners, row by row.
    pub corners: Vec<DVec2>,
}

/// Board-plane (X, Y) seen through continuous pixel `px`, or `None` (behind, no inverse).
pub fn board_point(cam: &PinholeCamera, px: DVec2) -> Option<DVec2> {
    let nd = cam.normalized_from_pixel(px);
    let n = cam.dist.undistort(nd)?;
    let centre = cam.center_world();
    let d = cam.world_from_camera_dir(DVec3::new(n.x, n.y, 1.0));
    if d.z.abs() < 1e-12 {
        return None;
    }
    let lambda = -centre.z / d.z;
    (lambda > 0.0).then(|| {
        let p = centre + d * lambda;
        DVec2::new(p.x, p.y)
    })
}

fn shade(board: &Chessboard, levels: [f64; 3], p: Option<DVec2>) -> f64 {
    let Some(p) = p else { return levels[2] };
    let a = (p.x / board.square).floor() as i64;
    let b = (-p.y / board.square).floor() as i64;
    let (c, r) = (board.cols as i64, board.rows as i64);
    if a >= -1 && a < c && b >= -1 && b < r {
        if (a + b).rem_euclid(2) == 0 {
            levels[0]
        } else {
            levels[1]
        }
    } else if a >= -2 && a <= c && b >= -2 && b <= r {
        levels[1]
    } else {
        levels[2]
    }
}

fn blur(img: &mut [f64], w: usize, h: usize, sigma: f64) {
    let r = (3.0 * sigma).ceil() as isize;
    let k: Vec<f64> = (-r..=r).map(|i| (-(i * i) as f64 / (2.0 * sigma * sigma)).exp()).collect();
    let sum: f64 = k.iter().sum();
    let k: Vec<f64> = k.iter().map(|v| v / sum).collect();
    let mut tmp = vec![0.0; w * h];
    for y in 0..h {
        for x in 0..w {
            let mut s = 0.0;
            for (i, kv) in k.iter().enumerate() {
                let xx = (x as isize + i as isize - r).clamp(0, w as isize - 1) as usize;
                s += kv * img[y * w + xx];
            }
            tmp[y * w + x] = s;
        }
    }
    for y in 0..h {
        for x in 0..w {
            let mut s = 0.0;
            for (i, kv) in k.iter().enumerate() {
                let yy = (y as isize + i as isize - r).clamp(0, h as isize - 1) as usize;
                s += kv * tmp[yy * w + x];
            }
            img[y * w + x] = s;
        }
    }
}

/// Renders the board as seen by `camera`.
pub fn render_view(camera: &PinholeCamera, board: &Chessboard, opts: &RenderOptions) -> SyntheticView {
    let (w, h) = (camera.width as usize, camera.height as usize);
    // Board points through the pixel corners (x − ½, y − ½), x ∈ 0..=w, y ∈ 0..=h.
    let lattice: Vec<Option<DVec2>> = (0..=h)
        .flat_map(|y| (0..=w).map(move |x| (x, y)))
        .map(|(x, y)| board_point(camera, DVec2::new(x as f64 - 0.5, y as f64 - 0.5)))
        .collect();
    let s = opts.supersample.max(1);
    let mut img = vec![0.0f64; w * h];
    for y in 0..h {
        for x in 0..w {
            let c00 = lattice[y * (w + 1) + x];
            let c10 = lattice[y * (w + 1) + x + 1];
            let c01 = lattice[(y + 1) * (w + 1) + x];
            let c11 = lattice[(y + 1) * (w + 1) + x + 1];
            let mut acc = 0.0;
            for sy in 0..s {
                let fy = (sy as f64 + 0.5) / s as f64;
                for sx in 0..s {
                    let fx = (sx as f64 + 0.5) / s as f64;
                    let p = match (c00, c10, c01, c11) {
                        (Some(a), Some(b), Some(c), Some(d)) => {
                            Some((a * (1.0 - fx) + b * fx) * (1.0 - fy) + (c * (1.0 - fx) + d * fx) * fy)
                        }
                        _ => board_point(camera, DVec2::new(x as f64 - 0.5 + fx, y as f64 - 0.5 + fy)),
                    };
                    acc += shade(board, opts.levels, p);
                }
            }
            img[y * w + x] = acc / (s * s) as f64;
        }
    }
    if opts.blur_sigma > 0.0 {
        blur(&mut img, w, h, opts.blur_sigma);
    }
    let mut rng = Pcg32::new(opts.seed, 0x5eed);
    let data = img
        .iter()
        .enumerate()
        .map(|(i, &v)| {
            let x = (i % w) as f64 / w as f64;
            let mut v = v * (1.0 - opts.illumination_gradient * x);
            if opts.noise_sigma > 0.0 {
                v += opts.noise_sigma * rng.next_gaussian();
            }
            (v * 255.0).round().clamp(0.0, 255.0) as u8
        })
        .collect();
    let corners = board.world_points().iter().map(|p| camera.project(*p).unwrap_or(DVec2::NAN)).collect();
    SyntheticView { image: Image { width: w, height: h, data }, camera: camera.clone(), corners }
}

/// Camera placement for [`random_cameras`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PoseRange {
    /// Camera-to-board-centre distance range (metres).
    pub distance: [f64; 2],
    /// Largest angle between the viewing direction and the board normal (degrees).
    pub max_tilt_deg: f64,
    /// Largest roll of the board in the image (degrees).
    pub max_roll_deg: f64,
    /// Every corner must be at least this many pixels inside the image.
    pub margin_px: f64,
}

/// `n` cameras with intrinsics `[fx, fy, cx, cy]` and distortion `dist`, looking at the board
/// from random seeded poses with every corner inside the image.
pub fn random_cameras(
    n: usize,
    size: [u32; 2],
    k: [f64; 4],
    dist: Distortion,
    board: &Chessboard,
    range: &PoseRange,
    seed: u64,
) -> Vec<PinholeCamera> {
    let mut rng = Pcg32::new(seed, 7);
    let mut out = Vec::with_capacity(n);
    let mut attempts = 0;
    while out.len() < n && attempts < 1000 * n.max(1) {
        attempts += 1;
        let d = range.distance[0] + (range.distance[1] - range.distance[0]) * rng.next_f64();
        let tilt = range.max_tilt_deg.to_radians() * rng.next_f64().sqrt();
        let az = std::f64::consts::TAU * rng.next_f64();
        let roll = range.max_roll_deg.to_radians() * (2.0 * rng.next_f64() - 1.0);
        let normal = DVec3::new(tilt.sin() * az.cos(), tilt.sin() * az.sin(), tilt.cos());
        // Aim near the centre, with a small random offset in the board plane.
        let off = DVec3::new(rng.next_f64() - 0.5, rng.next_f64() - 0.5, 0.0) * board.square * 2.0;
        let target = board.centre() + off;
        let eye = target + normal * d;
        let up = DVec3::new(roll.sin(), roll.cos(), 0.0);
        let mut cam = PinholeCamera::look_at(size[0], size[1], k[0], eye, target, up);
        cam.k = [[k[0], 0.0, k[2]], [0.0, k[1], k[3]], [0.0, 0.0, 1.0]];
        cam.dist = dist;
        let inside = board.world_points().iter().all(|p| {
            cam.project(*p).is_some_and(|q| {
                q.x >= range.margin_px
                    && q.y >= range.margin_px
                    && q.x <= size[0] as f64 - 1.0 - range.margin_px
                    && q.y <= size[1] as f64 - 1.0 - range.margin_px
            })
        });
        // The board's outer squares must be in view too, and the distortion invertible there.
        let s = board.square;
        let outer = [
            DVec3::new(-s, s, 0.0),
            DVec3::new(board.cols as f64 * s, s, 0.0),
            DVec3::new(-s, -(board.rows as f64) * s, 0.0),
            DVec3::new(board.cols as f64 * s, -(board.rows as f64) * s, 0.0),
        ];
        let outer_ok = outer.iter().all(|p| {
            cam.project(*p)
                .is_some_and(|q| q.x >= 0.0 && q.y >= 0.0 && q.x < size[0] as f64 && q.y < size[1] as f64)
        });
        if inside && outer_ok {
            out.push(cam);
        }
    }
    out
}

/// The pixel where board corner `p` is seen by `cam`, when it is inside the image at least
/// `margin_px` from the border and truly visible there (the pixel's ray, undistorted as the
/// renderer does, comes back to `p`: beyond a strong barrel lens's fold a point can project
/// into the image without being seen there).
pub fn visible_corner(cam: &PinholeCamera, p: DVec3, margin_px: f64) -> Option<DVec2> {
    let q = cam.project(p)?;
    let (w, h) = (cam.width as f64, cam.height as f64);
    let inside =
        q.x >= margin_px && q.y >= margin_px && q.x <= w - 1.0 - margin_px && q.y <= h - 1.0 - margin_px;
    let back = board_point(cam, q)?;
    (inside && back.distance(DVec2::new(p.x, p.y)) < 1e-6).then_some(q)
}

/// `n` cameras like [`random_cameras`] but aimed off the board's centre so that it leaves the
/// frame: between `visible[0]` and `visible[1]` of its inner corners are visible
/// ([`visible_corner`] with `range.margin_px`), and at least one is not.
#[allow(clippy::too_many_arguments)]
pub fn cropped_cameras(
    n: usize,
    size: [u32; 2],
    k: [f64; 4],
    dist: Distortion,
    board: &Chessboard,
    range: &PoseRange,
    visible: [usize; 2],
    seed: u64,
) -> Vec<PinholeCamera> {
    let mut rng = Pcg32::new(seed, 11);
    let mut out = Vec::with_capacity(n);
    let mut attempts = 0;
    let total = board.cols * board.rows;
    let (half_w, half_h) = (board.cols as f64 * board.square / 2.0, board.rows as f64 * board.square / 2.0);
    while out.len() < n && attempts < 1000 * n.max(1) {
        attempts += 1;
        let d = range.distance[0] + (range.distance[1] - range.distance[0]) * rng.next_f64();
        let tilt = range.max_tilt_deg.to_radians() * rng.next_f64().sqrt();
        let az = std::f64::consts::TAU * rng.next_f64();
        let roll = range.max_roll_deg.to_radians() * (2.0 * rng.next_f64() - 1.0);
        let normal = DVec3::new(tilt.sin() * az.cos(), tilt.sin() * az.sin(), tilt.cos());
        // Aim at a point between halfway to the board's edge and well beyond it.
        let off =
            DVec3::new((2.0 * rng.next_f64() - 1.0) * half_w, (2.0 * rng.next_f64() - 1.0) * half_h, 0.0)
                * 1.6;
        let target = board.centre() + off;
        let eye = target + normal * d;
        let up = DVec3::new(roll.sin(), roll.cos(), 0.0);
        let mut cam = PinholeCamera::look_at(size[0], size[1], k[0], eye, target, up);
        cam.k = [[k[0], 0.0, k[2]], [0.0, k[1], k[3]], [0.0, 0.0, 1.0]];
        cam.dist = dist;
        let seen = board
            .world_points()
            .iter()
            .filter(|p| visible_corner(&cam, **p, range.margin_px).is_some())
            .count();
        if seen >= visible[0] && seen <= visible[1] && seen < total {
            out.push(cam);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn corners_project_where_the_checker_changes() {
        let board = Chessboard { cols: 5, rows: 4, square: 0.03 };
        let range =
            PoseRange { distance: [0.35, 0.4], max_tilt_deg: 20.0, max_roll_deg: 10.0, margin_px: 20.0 };
        let cams = random_cameras(
            1,
            [320, 240],
            [300.0, 300.0, 160.0, 120.0],
            Distortion::default(),
            &board,
            &range,
            3,
        );
        assert_eq!(cams.len(), 1);
        let v = render_view(&cams[0], &board, &RenderOptions::default());
        // Square (0.5, 0.5) is dark, its neighbour (1.5, 0.5) light.
        let c = (v.corners[0] + v.corners[1] + v.corners[5] + v.corners[6]) * 0.25;
        let c2 = (v.corners[1] + v.corners[2] + v.corners[6] + v.corners[7]) * 0.25;
        let dark = *v.image.get(c.x.round() as usize, c.y.round() as usize);
        let light = *v.image.get(c2.x.round() as usize, c2.y.round() as usize);
        assert!(dark < 60 && light > 200, "dark {dark} light {light}");
    }
}
