//! Rectification of a calibrated pair (Fusiello, Trucco and Verri 2000, "A compact algorithm
//! for rectification of stereo pairs"): both cameras keep their centres and are rotated to one
//! common orientation whose x axis is the baseline, with one shared pinhole `K`; then epipolar
//! lines are image rows and a point at depth `Z` appears at `x_right = x_left − f·B/Z`.
//!
//! # Steps
//! 1. New axes: `x` = the baseline `c_right − c_left` (unit), `y = z_mean × x` with `z_mean`
//!    the mean of the two optical axes, `z = x × y` (Fusiello's eq. 13, with the mean axis for
//!    symmetry). `rect_from_world` has these as rows.
//! 2. Shared intrinsics: focal `f = min(fx, fy)` of the camera, principal point placed so that
//!    the left camera's principal ray lands on the image centre (the depth map's frame keeps
//!    the left view's field).
//! 3. One remap per view: every rectified pixel's ray, turned into the original camera,
//!    distorted by the lens model and projected by the original `K`, gives the source pixel
//!    (sampled bilinearly).

use glam::{DMat3, DVec2, DVec3};
use inlay_core::{Image, PinholeCamera, Rgb};
use rayon::prelude::*;
use serde::Serialize;

use crate::StereoError;

/// Smallest accepted baseline, metres.
pub const MIN_BASELINE_M: f64 = 1e-6;
/// Largest accepted angle between the baseline and the left camera's x axis, degrees.
pub const MAX_BASELINE_ANGLE_DEG: f64 = 60.0;

/// One of the two views.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum View {
    /// The reference view (the depth map's).
    Left,
    /// The second view, to the right of the first along the baseline.
    Right,
}

/// A rectified pair's geometry.
#[derive(Clone, Debug, Serialize)]
pub struct Rectification {
    /// Rectified image width, pixels (the input's).
    pub width: usize,
    /// Rectified image height, pixels.
    pub height: usize,
    /// Shared focal length, pixels.
    pub focal_px: f64,
    /// Shared principal point x, pixels.
    pub cx: f64,
    /// Shared principal point y, pixels.
    pub cy: f64,
    /// Rotation from world to both rectified cameras, rows.
    pub rect_from_world: [[f64; 3]; 3],
    /// Left camera centre, world metres.
    pub left_center_world: [f64; 3],
    /// Right camera centre, world metres.
    pub right_center_world: [f64; 3],
    /// Distance between the centres, metres.
    pub baseline_m: f64,
    #[serde(skip)]
    left: PinholeCamera,
    #[serde(skip)]
    right: PinholeCamera,
}

/// For every rectified pixel, the source pixel in the original view (NaN where the ray leaves
/// the original image).
#[derive(Clone, Debug)]
pub struct RemapTable {
    /// Width, pixels.
    pub width: usize,
    /// Height, pixels.
    pub height: usize,
    /// Source (x, y) per rectified pixel, row-major.
    pub source: Vec<[f32; 2]>,
}

impl Rectification {
    /// The rectification of `left` and `right` (same image size; poses `camera_from_world`).
    pub fn new(left: &PinholeCamera, right: &PinholeCamera) -> Result<Self, StereoError> {
        if (left.width, left.height) != (right.width, right.height) {
            return Err(StereoError::SizeMismatch {
                left: (left.width as usize, left.height as usize),
                right: (right.width as usize, right.height as usize),
            });
        }
        let (cl, cr) = (left.center_world(), right.center_world());
        let base = cr - cl;
        let baseline_m = base.length();
        if !(baseline_m >= MIN_BASELINE_M) {
            return Err(StereoError::ZeroBaseline { baseline_m });
        }
        let rl = left.camera_from_world_rotation();
        let rr = right.camera_from_world_rotation();
        // 1. The common orientation.
        let x = base / baseline_m;
        let x_left = rl.row(0);
        let angle = x.dot(x_left).clamp(-1.0, 1.0).acos().to_degrees();
        if angle > 180.0 - MAX_BASELINE_ANGLE_DEG {
            return Err(StereoError::Swapped { angle_deg: angle });
        }
        if angle > MAX_BASELINE_ANGLE_DEG {
            return Err(StereoError::BaselineNotSideways { angle_deg: angle });
        }
        if rl.row(2).dot(rr.row(2)) <= 0.0 {
            return Err(StereoError::NoOverlap {
                what: "the two cameras look away from each other",
                percent: 0.0,
            });
        }
        let z_mean = rl.row(2) + rr.row(2);
        let y = z_mean.cross(x);
        if !(y.length() > 1e-9) {
            return Err(StereoError::BaselineNotSideways { angle_deg: 90.0 });
        }
        let y = y.normalize();
        let z = x.cross(y);
        let rect = DMat3::from_cols(x, y, z).transpose();
        // 2. Shared intrinsics, centred on the left camera's principal ray.
        let focal_px = left.k[0][0].min(left.k[1][1]);
        let axis = rect * rl.row(2);
        let (w, h) = (left.width as f64, left.height as f64);
        let cx = (w - 1.0) / 2.0 - focal_px * axis.x / axis.z;
        let cy = (h - 1.0) / 2.0 - focal_px * axis.y / axis.z;
        Ok(Self {
            width: left.width as usize,
            height: left.height as usize,
            focal_px,
            cx,
            cy,
            rect_from_world: rect.transpose().to_cols_array_2d(),
            left_center_world: cl.to_array(),
            right_center_world: cr.to_array(),
            baseline_m,
            left: left.clone(),
            right: right.clone(),
        })
    }

    /// The rotation from world to the rectified cameras.
    pub fn rotation(&self) -> DMat3 {
        DMat3::from_cols_array_2d(&self.rect_from_world).transpose()
    }

    fn original(&self, view: View) -> &PinholeCamera {
        match view {
            View::Left => &self.left,
            View::Right => &self.right,
        }
    }

    /// The rectified (ideal pinhole) camera of a view, in the world frame.
    pub fn rectified_camera(&self, view: View) -> PinholeCamera {
        let c = DVec3::from_array(match view {
            View::Left => self.left_center_world,
            View::Right => self.right_center_world,
        });
        let r = self.rotation();
        let t = -(r * c);
        PinholeCamera {
            width: self.width as u32,
            height: self.height as u32,
            k: [[self.focal_px, 0.0, self.cx], [0.0, self.focal_px, self.cy], [0.0, 0.0, 1.0]],
            r: r.transpose().to_cols_array_2d(),
            t: t.to_array(),
            dist: Default::default(),
        }
    }

    /// The source pixel (distorted, in the original photo) of rectified pixel `p`, if the ray
    /// is in front of the original camera.
    pub fn original_from_rectified(&self, view: View, p: DVec2) -> Option<DVec2> {
        let cam = self.original(view);
        let ray = DVec3::new((p.x - self.cx) / self.focal_px, (p.y - self.cy) / self.focal_px, 1.0);
        let c = cam.camera_from_world_rotation() * (self.rotation().transpose() * ray);
        if !(c.z > 0.0) {
            return None;
        }
        let n = cam.dist.distort(DVec2::new(c.x / c.z, c.y / c.z));
        Some(cam.pixel_from_normalized(n))
    }

    /// The rectified pixel of a pixel of the original photo (undistorted through the lens
    /// model), if it maps in front of the rectified camera.
    pub fn rectified_from_original(&self, view: View, p: DVec2) -> Option<DVec2> {
        let cam = self.original(view);
        let n = cam.dist.undistort(cam.normalized_from_pixel(p))?;
        let world_dir = cam.world_from_camera_dir(DVec3::new(n.x, n.y, 1.0));
        let q = self.rotation() * world_dir;
        (q.z > 0.0)
            .then(|| DVec2::new(self.focal_px * q.x / q.z + self.cx, self.focal_px * q.y / q.z + self.cy))
    }

    /// The remap table of a view (step 3).
    pub fn remap_table(&self, view: View) -> RemapTable {
        let (w, h) = (self.width, self.height);
        let (wmax, hmax) = ((w - 1) as f64, (h - 1) as f64);
        let source = (0..h)
            .into_par_iter()
            .flat_map_iter(|y| {
                (0..w).map(move |x| {
                    match self.original_from_rectified(view, DVec2::new(x as f64, y as f64)) {
                        Some(s) if (0.0..=wmax).contains(&s.x) && (0.0..=hmax).contains(&s.y) => {
                            [s.x as f32, s.y as f32]
                        }
                        _ => [f32::NAN; 2],
                    }
                })
            })
            .collect();
        RemapTable { width: w, height: h, source }
    }
}

/// A rectified view: the remapped colours (black outside the original) and which pixels the
/// original covers.
#[derive(Clone, Debug)]
pub struct RectifiedView {
    /// Linear RGB, bilinear samples of the original.
    pub image: Image<Rgb>,
    /// True where the original photo covers the pixel.
    pub valid: Vec<bool>,
}

/// Resamples `img` through `table` (bilinear).
pub fn remap(img: &Image<Rgb>, table: &RemapTable) -> RectifiedView {
    let data: Vec<(Rgb, bool)> = table
        .source
        .par_iter()
        .map(|s| if s[0].is_nan() { (Rgb::ZERO, false) } else { (img.sample_bilinear(s[0], s[1]), true) })
        .collect();
    let (px, valid): (Vec<Rgb>, Vec<bool>) = data.into_iter().unzip();
    RectifiedView { image: Image { width: table.width, height: table.height, data: px }, valid }
}
