//! Two-view stereo: depth and a point cloud with normals from two calibrated photos.
//!
//! The pipeline ([`reconstruct`]): [`rectify`] (Fusiello, Trucco and Verri 2000: both cameras
//! turned to one orientation with the baseline along x, one shared `K`, lens distortion
//! removed, one bilinear remap per view) → [`sgm`] (Hirschmüller 2008: census costs, 8 paths,
//! left–right check, sub-pixel parabola, speckle filter) → [`cloud`] (depth `Z = f·B/d`, normals
//! by plane fits on the depth map, points in the world frame) and [`colormap`] (the
//! disparity picture).
//!
//! # Conventions
//! `shared/docs/CONVENTIONS.md`: right-handed world, +Z up, metres; `X_cam = R·X_world + t`;
//! OpenCV's pinhole and lens model; the centre of the top-left pixel at (0, 0). The depth map
//! lies in the left rectified camera's frame ([`Rectification::rectified_camera`]).
#![deny(missing_docs)]

pub mod cloud;
pub mod colormap;
pub mod rectify;
pub mod sgm;

use std::time::Instant;

use inlay_core::color::{linear_to_srgb8, luminance};
use inlay_core::{Image, PinholeCamera, Rgb};
use serde::Serialize;

pub use cloud::{point_cloud, to_point_cloud, write_ply, CloudPoint};
pub use rectify::{Rectification, RectifiedView, RemapTable, View};
pub use sgm::{match_pair, DisparityMap, MatchTimings, Rejected, SgmParams};

/// The most disparities searched.
pub const MAX_DISPARITIES: usize = 1024;
/// Fewest disparities searched.
pub const MIN_DISPARITIES: usize = 8;
/// The smallest fraction of the left view that must find its match in the right one.
pub const MIN_OVERLAP: f64 = 0.05;

/// What goes wrong in stereo.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum StereoError {
    /// The two photos (or cameras) differ in size.
    #[error("the views differ in size: left {}x{}, right {}x{}", left.0, left.1, right.0, right.1)]
    SizeMismatch {
        /// Left width, height.
        left: (usize, usize),
        /// Right width, height.
        right: (usize, usize),
    },
    /// The camera centres coincide (the same photo twice, or the same pose).
    #[error("the two views have the same camera centre (baseline {baseline_m:.2e} m): stereo needs two viewpoints, not the same photo twice")]
    ZeroBaseline {
        /// The baseline, metres.
        baseline_m: f64,
    },
    /// The right camera is to the left of the left one.
    #[error("the second view is to the left of the first (baseline {angle_deg:.0} deg from the left camera's x axis): give them as LEFT RIGHT")]
    Swapped {
        /// Angle between the baseline and the left camera's x axis, degrees.
        angle_deg: f64,
    },
    /// The baseline is along the view direction or vertical.
    #[error("the baseline is {angle_deg:.0} deg from the left camera's x axis: rectified stereo needs the second view beside the first (within {} deg)", rectify::MAX_BASELINE_ANGLE_DEG)]
    BaselineNotSideways {
        /// Angle between the baseline and the left camera's x axis, degrees.
        angle_deg: f64,
    },
    /// Disparity count out of range.
    #[error("{0} disparities: must be a multiple of 8 from {MIN_DISPARITIES} to {MAX_DISPARITIES}")]
    Disparities(usize),
    /// Too little of the left view is seen by the right one.
    #[error("the views do not overlap: {what} ({percent:.1} % of the left view; at least {:.0} % needed)", MIN_OVERLAP * 100.0)]
    NoOverlap {
        /// Which test failed.
        what: &'static str,
        /// The overlapping or matched share of the left view, percent.
        percent: f64,
    },
}

/// Timings of the stages, milliseconds.
#[derive(Clone, Copy, Debug, Default, Serialize)]
pub struct Timings {
    /// Remap tables and resampling of both views.
    pub rectify_ms: f64,
    /// Census, costs, aggregation, disparity and filters.
    pub matching_ms: f64,
    /// Depth, normals and points.
    pub cloud_ms: f64,
}

/// A stereo reconstruction.
#[derive(Clone, Debug)]
pub struct Reconstruction {
    /// The rectification.
    pub rect: Rectification,
    /// The rectified left photo.
    pub left: RectifiedView,
    /// The rectified right photo.
    pub right: RectifiedView,
    /// Disparities and confidence of the left rectified view.
    pub disparity: DisparityMap,
    /// Depth along the left rectified camera's z, metres (NaN where invalid).
    pub depth: Vec<f32>,
    /// The points with normals, world frame.
    pub points: Vec<CloudPoint>,
    /// Share of the left view's textured pixels (inside the photo, window contrast at least
    /// `min_contrast`) with a depth.
    pub coverage: f64,
    /// How long each stage took.
    pub timings: Timings,
}

/// 8-bit sRGB-encoded luminance of a linear image (what the census reads).
pub fn gray8(img: &Image<Rgb>) -> Vec<u8> {
    img.data.iter().map(|c| linear_to_srgb8(luminance(*c))).collect()
}

/// The share of left rectified pixels whose row, within the disparity range to their left,
/// holds a pixel the right photo covers (the geometric overlap of the two rectified views).
fn geometric_overlap(left: &[bool], right: &[bool], width: usize, nd: usize) -> f64 {
    let mut covered = 0usize;
    let mut total = 0usize;
    for (l, r) in left.chunks(width).zip(right.chunks(width)) {
        // Prefix counts of valid right pixels.
        let mut prefix = vec![0usize; width + 1];
        for x in 0..width {
            prefix[x + 1] = prefix[x] + usize::from(r[x]);
        }
        for x in 0..width {
            if l[x] {
                total += 1;
                let lo = (x + 1).saturating_sub(nd);
                if prefix[x + 1] > prefix[lo] {
                    covered += 1;
                }
            }
        }
    }
    if total == 0 {
        0.0
    } else {
        covered as f64 / total as f64
    }
}

/// Rectifies the two photos taken by `left_camera` and `right_camera`, matches them and
/// builds the depth map and the point cloud.
pub fn reconstruct(
    left: &Image<Rgb>,
    right: &Image<Rgb>,
    left_camera: &PinholeCamera,
    right_camera: &PinholeCamera,
    params: &SgmParams,
) -> Result<Reconstruction, StereoError> {
    let nd = params.disparities;
    if !(MIN_DISPARITIES..=MAX_DISPARITIES).contains(&nd) || !nd.is_multiple_of(8) {
        return Err(StereoError::Disparities(nd));
    }
    if (left.width, left.height) != (right.width, right.height) {
        return Err(StereoError::SizeMismatch {
            left: (left.width, left.height),
            right: (right.width, right.height),
        });
    }
    let cam_size = |c: &PinholeCamera| (c.width as usize, c.height as usize);
    for (img, cam) in [(left, left_camera), (right, right_camera)] {
        if (img.width, img.height) != cam_size(cam) {
            return Err(StereoError::SizeMismatch { left: (img.width, img.height), right: cam_size(cam) });
        }
    }
    let t0 = Instant::now();
    let rect = Rectification::new(left_camera, right_camera)?;
    let (tl, tr) = rayon::join(|| rect.remap_table(View::Left), || rect.remap_table(View::Right));
    let (lv, rv) = rayon::join(|| rectify::remap(left, &tl), || rectify::remap(right, &tr));
    let (w, h) = (rect.width, rect.height);
    let overlap = geometric_overlap(&lv.valid, &rv.valid, w, nd);
    if overlap < MIN_OVERLAP {
        return Err(StereoError::NoOverlap {
            what: "the right camera sees none of the left view's rows within the disparity range",
            percent: overlap * 100.0,
        });
    }
    let t1 = Instant::now();
    let (gl, gr) = (gray8(&lv.image), gray8(&rv.image));
    let disparity = match_pair(&gl, &gr, &lv.valid, &rv.valid, w, h, params);
    let t2 = Instant::now();
    // Textured left pixels inside the photo: those that can match.
    let valid_left =
        lv.valid.iter().filter(|v| **v).count().saturating_sub(disparity.rejected.texture).max(1);
    let matched = disparity.disparity.iter().filter(|d| !d.is_nan()).count();
    let coverage = matched as f64 / valid_left as f64;
    if coverage < MIN_OVERLAP {
        return Err(StereoError::NoOverlap {
            what: "no consistent matches between the two photos",
            percent: coverage * 100.0,
        });
    }
    let depth = cloud::depth_from_disparity(&disparity.disparity, &rect);
    let colours: Vec<[u8; 3]> = lv.image.data.iter().map(|c| c.to_array().map(linear_to_srgb8)).collect();
    let points = point_cloud(&depth, &rect, &colours);
    let t3 = Instant::now();
    let ms = |a: Instant, b: Instant| (b - a).as_secs_f64() * 1e3;
    Ok(Reconstruction {
        rect,
        left: lv,
        right: rv,
        disparity,
        depth,
        points,
        coverage,
        timings: Timings { rectify_ms: ms(t0, t1), matching_ms: ms(t1, t2), cloud_ms: ms(t2, t3) },
    })
}

/// A rectified view as 8-bit sRGB with a horizontal line every `spacing` rows (so that a
/// person sees the rows of the two views align).
pub fn with_row_lines(view: &RectifiedView, spacing: usize) -> Image<[u8; 3]> {
    let mut img = view.image.map(|c| c.to_array().map(linear_to_srgb8));
    let spacing = spacing.max(2);
    let colours = [[0u8, 255, 0], [255, 0, 255]];
    for (k, y) in (spacing / 2..img.height).step_by(spacing).enumerate() {
        for x in 0..img.width {
            *img.get_mut(x, y) = colours[k % 2];
        }
    }
    img
}
