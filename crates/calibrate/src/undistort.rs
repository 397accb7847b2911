//! Undistortion: remapping a plate to the ideal pinhole image, a new `K` that keeps every
//! pixel, and ST maps for compositing packages.
//!
//! ST maps follow the Nuke `STMap` / Blender "Map UV" convention: each pixel stores the
//! normalised position `(s, t)` in the *source* image to sample, with `s = (x + ½) / W`
//! left→right and `t = 1 − (y + ½) / H` bottom→top, so `(x, y)` is a pixel centre of the
//! source (centre of the top-left pixel at (0, 0)).

use glam::DVec2;
use inlay_core::{Image, PinholeCamera, Rgb};

/// Border samples per image side when finding the undistorted extent of the plate.
const BORDER_SAMPLES: usize = 64;

/// A 3×3 `K` (rows) with zero skew.
pub type Kmat = [[f64; 3]; 3];

fn apply_k(k: &Kmat, n: DVec2) -> DVec2 {
    DVec2::new(k[0][0] * n.x + k[0][2], k[1][1] * n.y + k[1][2])
}

fn inv_k(k: &Kmat, p: DVec2) -> DVec2 {
    DVec2::new((p.x - k[0][2]) / k[0][0], (p.y - k[1][2]) / k[1][1])
}

/// A new pinhole `K` for an undistorted image of the same size that contains every pixel of
/// the plate (OpenCV's `getOptimalNewCameraMatrix` with α = 1, keeping fx / fy): the plate's
/// border is undistorted, and its bounding box is scaled and centred into the frame.
/// `None` if the distortion cannot be inverted along the border.
pub fn keep_all_k(cam: &PinholeCamera) -> Option<Kmat> {
    let (w, h) = (cam.width as f64, cam.height as f64);
    let (mut x0, mut x1, mut y0, mut y1) =
        (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
    for k in 0..=BORDER_SAMPLES {
        let f = k as f64 / BORDER_SAMPLES as f64;
        let pts = [
            DVec2::new(f * (w - 1.0), 0.0),
            DVec2::new(f * (w - 1.0), h - 1.0),
            DVec2::new(0.0, f * (h - 1.0)),
            DVec2::new(w - 1.0, f * (h - 1.0)),
        ];
        for p in pts {
            let n = cam.dist.undistort(cam.normalized_from_pixel(p))?;
            x0 = x0.min(n.x);
            x1 = x1.max(n.x);
            y0 = y0.min(n.y);
            y1 = y1.max(n.y);
        }
    }
    let (fx, fy) = (cam.k[0][0], cam.k[1][1]);
    let a = ((w - 1.0) / ((x1 - x0) * fx)).min((h - 1.0) / ((y1 - y0) * fy));
    let (nfx, nfy) = (a * fx, a * fy);
    let cx = (w - 1.0) / 2.0 - nfx * (x0 + x1) / 2.0;
    let cy = (h - 1.0) / 2.0 - nfy * (y0 + y1) / 2.0;
    let k = [[nfx, 0.0, cx], [0.0, nfy, cy], [0.0, 0.0, 1.0]];
    k.iter().flatten().all(|v| v.is_finite()).then_some(k)
}

/// The plate pixel seen by pixel `p` of the undistorted image with intrinsics `new_k`.
pub fn distorted_from_undistorted(cam: &PinholeCamera, new_k: &Kmat, p: DVec2) -> DVec2 {
    apply_k(&cam.k, cam.dist.distort(inv_k(new_k, p)))
}

/// The undistorted-image pixel (intrinsics `new_k`) seen by plate pixel `p`, if the
/// distortion can be inverted there.
pub fn undistorted_from_distorted(cam: &PinholeCamera, new_k: &Kmat, p: DVec2) -> Option<DVec2> {
    let n = cam.dist.undistort(cam.normalized_from_pixel(p))?;
    Some(apply_k(new_k, n))
}

/// Remaps a plate (linear RGB) to the ideal pinhole image with intrinsics `new_k`, same size,
/// by bilinear interpolation; pixels that see outside the plate are black.
pub fn undistort_image(plate: &Image<Rgb>, cam: &PinholeCamera, new_k: &Kmat) -> Image<Rgb> {
    let (w, h) = (plate.width, plate.height);
    let mut out = Image::new(w, h, Rgb::ZERO);
    for y in 0..h {
        for x in 0..w {
            let s = distorted_from_undistorted(cam, new_k, DVec2::new(x as f64, y as f64));
            if s.x >= -0.5 && s.y >= -0.5 && s.x <= w as f64 - 0.5 && s.y <= h as f64 - 0.5 {
                *out.get_mut(x, y) = plate.sample_bilinear(s.x as f32, s.y as f32);
            }
        }
    }
    out
}

fn st(p: DVec2, w: f64, h: f64) -> [f32; 2] {
    [((p.x + 0.5) / w) as f32, (1.0 - (p.y + 0.5) / h) as f32]
}

/// ST maps of the lens, both `width × height` of the camera:
/// * `undistort`: per pixel of the undistorted image (`new_k`), where to sample the plate;
///   applying it to the plate gives the pinhole image.
/// * `distort`: per plate pixel, where to sample the undistorted image; applying it to a
///   pinhole render (made with `new_k`) gives the lens's distortion, to match the plate.
///   Pixels whose distortion cannot be inverted hold NaN.
pub fn st_maps(cam: &PinholeCamera, new_k: &Kmat) -> (Image<[f32; 2]>, Image<[f32; 2]>) {
    let (w, h) = (cam.width as usize, cam.height as usize);
    let (wf, hf) = (w as f64, h as f64);
    let mut und = Image::new(w, h, [0.0f32; 2]);
    let mut dis = Image::new(w, h, [f32::NAN; 2]);
    for y in 0..h {
        for x in 0..w {
            let p = DVec2::new(x as f64, y as f64);
            *und.get_mut(x, y) = st(distorted_from_undistorted(cam, new_k, p), wf, hf);
            if let Some(q) = undistorted_from_distorted(cam, new_k, p) {
                *dis.get_mut(x, y) = st(q, wf, hf);
            }
        }
    }
    (und, dis)
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::DVec3;
    use inlay_core::Distortion;

    fn camera() -> PinholeCamera {
        let mut c =
            PinholeCamera::look_at(160, 120, 150.0, DVec3::new(0.0, -1.0, 0.0), DVec3::ZERO, DVec3::Z);
        c.dist = Distortion([-0.3, 0.08, 0.001, -0.001, 0.0]);
        c
    }

    #[test]
    fn keep_all_k_contains_every_plate_pixel() {
        let cam = camera();
        let k = keep_all_k(&cam).expect("invertible");
        for &(x, y) in &[(0.0, 0.0), (159.0, 0.0), (0.0, 119.0), (159.0, 119.0), (80.0, 0.0), (0.0, 60.0)] {
            let q = undistorted_from_distorted(&cam, &k, DVec2::new(x, y)).expect("inverts");
            assert!(q.x > -0.51 && q.y > -0.51 && q.x < 159.51 && q.y < 119.51, "({x}, {y}) -> {q}");
        }
        // Barrel distortion: keeping every pixel needs a shorter focal length.
        assert!(k[0][0] < cam.k[0][0]);
    }

    #[test]
    fn st_maps_invert_each_other() {
        let cam = camera();
        let k = cam.k;
        let (und, dis) = st_maps(&cam, &k);
        // Follow a plate pixel into the undistorted image and back.
        let (w, h) = (160.0, 120.0);
        for &(x, y) in &[(40usize, 30usize), (100, 90), (80, 60)] {
            let [s, t] = *dis.get(x, y);
            let (ux, uy) = (s as f64 * w - 0.5, (1.0 - t as f64) * h - 0.5);
            let back = distorted_from_undistorted(&cam, &k, DVec2::new(ux, uy));
            assert!((back - DVec2::new(x as f64, y as f64)).length() < 1e-3, "{back}");
        }
        // The centre pixel's undistort entry points near itself (small distortion there).
        let [s, t] = *und.get(80, 60);
        assert!((s - 80.5 / 160.0).abs() < 0.01 && (t - (1.0 - 60.5 / 120.0)).abs() < 0.01);
    }

    #[test]
    fn undistorting_a_distorted_render_straightens_it() {
        // A plate that is the distortion of a known pinhole image comes back to it.
        let cam = camera();
        let k = cam.k;
        let pinhole = |p: DVec2| Rgb::splat(((p.x * 0.05).sin() * 0.5 + 0.5) as f32);
        let mut plate = Image::new(160, 120, Rgb::ZERO);
        for y in 0..120 {
            for x in 0..160 {
                let q =
                    undistorted_from_distorted(&cam, &k, DVec2::new(x as f64, y as f64)).expect("inverts");
                *plate.get_mut(x, y) = pinhole(q);
            }
        }
        let out = undistort_image(&plate, &cam, &k);
        let mut err = 0.0f32;
        for y in 30..90 {
            for x in 40..120 {
                err = err.max((out.get(x, y).x - pinhole(DVec2::new(x as f64, y as f64)).x).abs());
            }
        }
        assert!(err < 0.01, "max error {err}");
    }
}
