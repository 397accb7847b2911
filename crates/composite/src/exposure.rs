//! Exposure match between the plate and the renders (CONVENTIONS.md "Exposure": a scale is
//! estimated once and recorded, never silently renormalised).
//!
//! The estimate compares the plate with the local scene's render where the local scene is
//! modelled: with the ground's albedo known, `plate ≈ s · local` there, so
//! `s = median(Y(plate) / Y(local))` over those pixels (the median ignores unmodelled real
//! things on the ground and the render's noise outliers).
//!
//! [`estimate_board_exposure`] measures the scale from the printed chessboard instead
//! (Debevec 1998 §4: a known reflectance standard in the reference view): the white squares'
//! radiance in the reference view (the photo from the plate's viewpoint with the board lying
//! on the table) against the radiance the probe's light predicts for a surface of the squares'
//! known reflectance there. The prediction is a render of the local scene with the ground's
//! albedo set to that reflectance (made by the caller: this crate does not render), so it
//! carries the probe's light, the proxies' shadows and their interreflection.

use inlay_core::color::luminance;
use inlay_core::glam::{DVec2, DVec3};
use inlay_core::{Image, PinholeCamera, Rgb};

use crate::error::{check_same_size, CompositeError};

/// Pixels must be covered by the local scene at least this much to take part.
const MIN_WEIGHT: f32 = 0.999;
/// Rendered luminance below which a pixel says nothing about the scale.
const MIN_LOCAL_LUMINANCE: f32 = 1e-4;
/// At least this many pixels must take part.
const MIN_PIXELS: usize = 64;

/// A measured exposure scale.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ExposureEstimate {
    /// Multiply the renders by this to match the plate.
    pub scale: f32,
    /// How many pixels the median was taken over.
    pub pixels: usize,
}

/// `plate / local` (as `value` picks them from a plate and a local pixel) over the pixels
/// `weight` marks as modelled ground, leaving out plate pixels at or above `plate_clip`, locals
/// too dark to say anything, and ratios that are not finite and positive.
fn ground_ratios(
    plate: &Image<Rgb>,
    local: &Image<Rgb>,
    weight: &Image<f32>,
    plate_clip: f32,
    value: impl Fn(Rgb, Rgb) -> (f32, f32),
) -> Vec<f32> {
    plate
        .data
        .iter()
        .zip(&local.data)
        .zip(&weight.data)
        .filter(|((p, _), w)| **w >= MIN_WEIGHT && p.max_element() < plate_clip)
        .filter_map(|((p, l), _)| {
            let (vp, vl) = value(*p, *l);
            let r = vp / vl;
            (vl > MIN_LOCAL_LUMINANCE && r.is_finite() && r > 0.0).then_some(r)
        })
        .collect()
}

/// Estimates the scale from the plate to the local render over the pixels `weight` marks as
/// the local scene (1 = modelled ground). Plate pixels at or above `plate_clip` (the 8-bit
/// plate's white, for example) are left out.
pub fn estimate_exposure(
    plate: &Image<Rgb>,
    local: &Image<Rgb>,
    weight: &Image<f32>,
    plate_clip: f32,
) -> Result<ExposureEstimate, CompositeError> {
    check_same_size("local render", local, "plate", plate)?;
    check_same_size("local-scene weight", weight, "plate", plate)?;
    let mut ratios = ground_ratios(plate, local, weight, plate_clip, |p, l| (luminance(p), luminance(l)));
    if ratios.len() < MIN_PIXELS {
        return Err(CompositeError::InvalidParameter {
            name: "exposure estimate: pixels of the local scene",
            requirement: "at least 64",
            value: ratios.len() as f64,
        });
    }
    let k = ratios.len() / 2;
    let (_, m, _) = ratios.select_nth_unstable_by(k, f32::total_cmp);
    Ok(ExposureEstimate { scale: *m, pixels: ratios.len() })
}

/// The ground albedo the plate implies at an exposure `scale`: with `plate ≈ scale · local`
/// over the modelled ground and `local` rendered with the uniform albedo `albedo`, the real
/// ground's albedo is `albedo_c · median(plate_c / (scale · local_c))` per channel, over the
/// pixels `weight` marks as ground (plate pixels at or above `plate_clip` left out). A value
/// far from `albedo` (or above 1) says the exposure, or the light, does not match the plate.
/// `None` with too few pixels.
pub fn implied_albedo(
    plate: &Image<Rgb>,
    local: &Image<Rgb>,
    weight: &Image<f32>,
    plate_clip: f32,
    scale: f32,
    albedo: Rgb,
) -> Result<Option<Rgb>, CompositeError> {
    check_same_size("local render", local, "plate", plate)?;
    check_same_size("local-scene weight", weight, "plate", plate)?;
    let mut out = [0.0f32; 3];
    for (c, o) in out.iter_mut().enumerate() {
        let mut ratios = ground_ratios(plate, local, weight, plate_clip, |p, l| (p[c] / scale, l[c]));
        if ratios.len() < MIN_PIXELS {
            return Ok(None);
        }
        let k = ratios.len() / 2;
        let (_, m, _) = ratios.select_nth_unstable_by(k, f32::total_cmp);
        *o = albedo[c] * *m;
    }
    Ok(Some(Rgb::from_array(out)))
}

/// The default reflectance of the board's white squares (matte printer paper).
pub const DEFAULT_WHITE_REFLECTANCE: f32 = 0.85;
/// The default part of each square used, as a fraction of its side about its centre (the
/// central 50 % keeps the corners' blur and the pose's error out).
pub const DEFAULT_SQUARE_INTERIOR: f64 = 0.5;
/// At least this many white squares must be usable.
pub const MIN_BOARD_SQUARES: usize = 3;
/// The white squares' median ratio must exceed the dark squares' by this factor, or the
/// reference view does not show the board where the camera says it is.
pub const MIN_BOARD_CONTRAST: f32 = 2.0;
/// A square needs at least this many pixels in its interior to take part.
const MIN_SQUARE_PIXELS: usize = 4;
/// Pixels whose `ground` weight is below this are not the unoccluded board.
const MIN_GROUND_WEIGHT: f32 = 0.999;
/// A square whose interior is less than this fraction unoccluded board is left out.
const MIN_SQUARE_GROUND_FRACTION: f64 = 0.9;
/// The squares' outline is checked at this many points per side against the image.
const OUTLINE_POINTS_PER_SIDE: usize = 8;
/// Outline points must lie this far inside the image's pixel centres.
const OUTLINE_MARGIN_PX: f64 = 1.0;

/// The board measured: a printed chessboard lying on the ground plane Z = 0 in its own world
/// frame (CONVENTIONS.md): inner corner (i, j) at `(i·s, −j·s, 0)`, the square bounded by
/// corners 0, 1, `cols`, `cols + 1` dark. The board has `(cols + 1) × (rows + 1)` squares;
/// square (a, b) spans `u = x/s ∈ [a, a + 1]`, `v = −y/s ∈ [b, b + 1]` for `a ∈ −1..cols`,
/// `b ∈ −1..rows`, and is white when `a + b` is odd.
pub use inlay_core::Chessboard;

/// Settings of [`estimate_board_exposure`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BoardExposureOptions {
    /// Fraction of a square's side (about its centre) whose pixels are measured, in (0, 1].
    pub interior: f64,
    /// Reference pixels at or above this (in any channel) are clipped: a square holding one
    /// is left out (8-bit views clip at their white; `f32::INFINITY` for linear views).
    pub clip: f32,
    /// At least this many white squares must be usable.
    pub min_squares: usize,
}

impl Default for BoardExposureOptions {
    fn default() -> Self {
        Self { interior: DEFAULT_SQUARE_INTERIOR, clip: f32::INFINITY, min_squares: MIN_BOARD_SQUARES }
    }
}

/// One measured square.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SquareMeasure {
    /// The square's index (a, b) (see [`Chessboard`]).
    pub square: [i32; 2],
    /// True for a white square.
    pub white: bool,
    /// Pixels measured.
    pub pixels: usize,
    /// Mean luminance of the reference view over them.
    pub measured: f32,
    /// Mean luminance of the prediction over them.
    pub predicted: f32,
    /// `measured / predicted`.
    pub ratio: f32,
}

/// Why squares were left out.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct SquareRejections {
    /// Not entirely inside the image (or behind the camera).
    pub outside: usize,
    /// Holding a clipped pixel.
    pub clipped: usize,
    /// Too little unoccluded board in the prediction (a proxy in front, the render's edge).
    pub occluded: usize,
    /// Too few pixels (the square is too small in the image).
    pub too_small: usize,
}

/// The exposure measured on the board.
#[derive(Clone, Debug, PartialEq)]
pub struct BoardExposure {
    /// Multiply the renders by this to match the reference view (and the plate shot with the
    /// same exposure): the median over the white squares of measured / predicted.
    pub scale: f32,
    /// White squares that took part.
    pub squares: usize,
    /// Pixels over them.
    pub pixels: usize,
    /// Robust relative spread of the white squares' ratios: 1.4826 · MAD / median (a
    /// standard deviation for normally distributed ratios).
    pub spread: f32,
    /// Mean of the white squares' ratios without the lowest and highest quarter.
    pub trimmed_mean: f32,
    /// Smallest and largest white-square ratio.
    pub range: [f32; 2],
    /// Median white ratio over median dark ratio: (white / dark reflectance) for a board
    /// where the camera says it is, about 1 for a view without it.
    pub contrast: f32,
    /// Every square measured (white and dark).
    pub measures: Vec<SquareMeasure>,
    /// Squares left out, by reason.
    pub rejected: SquareRejections,
}

/// What can go wrong measuring the exposure on the board.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum BoardExposureError {
    /// The reference view, the prediction or the ground weight disagree in size.
    #[error(transparent)]
    Image(#[from] CompositeError),
    /// The reference view's size is not the camera's.
    #[error("the reference view is {found_w}x{found_h} but the camera is {camera_w}x{camera_h}: it must be the photo the camera was calibrated for")]
    WrongSize {
        /// The reference view's width.
        found_w: usize,
        /// Its height.
        found_h: usize,
        /// The camera's width.
        camera_w: u32,
        /// Its height.
        camera_h: u32,
    },
    /// Not enough of the board is usable, or the view does not show it where the camera says.
    #[error("chessboard not found in the reference view: {reason}")]
    BoardNotFound {
        /// What was seen.
        reason: String,
    },
    /// A setting is out of range.
    #[error("{name} must be {requirement}, got {value}")]
    InvalidParameter {
        /// The setting.
        name: &'static str,
        /// What it must be.
        requirement: &'static str,
        /// The value given.
        value: f64,
    },
}

/// Sums over one square's interior.
#[derive(Clone, Copy, Default)]
struct SquareSum {
    measured: f64,
    predicted: f64,
    pixels: usize,
    covered: usize,
    clipped: bool,
}

fn median(sorted: &[f32]) -> f32 {
    let n = sorted.len();
    if n % 2 == 1 {
        sorted[n / 2]
    } else {
        0.5 * (sorted[n / 2 - 1] + sorted[n / 2])
    }
}

/// Where the pixel centre `px` of the (distorted) image sees the plane Z = 0, or `None`.
fn ground_point(camera: &PinholeCamera, px: DVec2) -> Option<DVec3> {
    let n = camera.dist.undistort(camera.normalized_from_pixel(px))?;
    let d = camera.world_from_camera_dir(DVec3::new(n.x, n.y, 1.0));
    let c = camera.center_world();
    let t = -c.z / d.z;
    (t.is_finite() && t > 0.0).then(|| c + t * d)
}

/// True when square (a, b)'s outline projects entirely inside the image (with distortion).
fn square_inside(camera: &PinholeCamera, board: &Chessboard, a: i32, b: i32) -> bool {
    let (w, h) = (camera.width as f64, camera.height as f64);
    let s = board.square;
    let n = OUTLINE_POINTS_PER_SIDE;
    (0..4 * n).all(|k| {
        let (side, f) = (k / n, (k % n) as f64 / n as f64);
        let (du, dv) = match side {
            0 => (f, 0.0),
            1 => (1.0, f),
            2 => (1.0 - f, 1.0),
            _ => (0.0, 1.0 - f),
        };
        let p = DVec3::new((a as f64 + du) * s, -(b as f64 + dv) * s, 0.0);
        camera.project(p).is_some_and(|q| {
            q.x >= OUTLINE_MARGIN_PX
                && q.y >= OUTLINE_MARGIN_PX
                && q.x <= w - 1.0 - OUTLINE_MARGIN_PX
                && q.y <= h - 1.0 - OUTLINE_MARGIN_PX
        })
    })
}

/// Measures the exposure scale on the chessboard of the reference view.
///
/// * `reference`: the reference view as linear radiance (8-bit views decoded through sRGB or
///   their response), with `camera`'s lens;
/// * `predicted`: what the probe's light gives there for the board's white reflectance: the
///   local scene rendered from `camera` with the ground's albedo set to the white squares'
///   reflectance (and no texture), warped to the lens like the reference;
/// * `ground`: per pixel, 1 where `predicted` sees the ground plane unoccluded (0 where a
///   proxy covers it or the render has no data);
/// * `camera`: the calibrated camera; its pose is the reference view's (the board's frame is
///   the world).
///
/// Every square lying entirely inside the image is measured over the pixels whose centres
/// fall in its central `interior` part: one ratio per square of mean measured luminance over
/// mean predicted luminance. The scale is the white squares' median ratio. The dark squares'
/// median ratio checks that the board is where the camera says: the white ones must be
/// [`MIN_BOARD_CONTRAST`] times higher.
pub fn estimate_board_exposure(
    reference: &Image<Rgb>,
    predicted: &Image<Rgb>,
    ground: &Image<f32>,
    camera: &PinholeCamera,
    board: &Chessboard,
    opts: &BoardExposureOptions,
) -> Result<BoardExposure, BoardExposureError> {
    if (reference.width, reference.height) != (camera.width as usize, camera.height as usize) {
        return Err(BoardExposureError::WrongSize {
            found_w: reference.width,
            found_h: reference.height,
            camera_w: camera.width,
            camera_h: camera.height,
        });
    }
    check_same_size("predicted board radiance", predicted, "reference view", reference)?;
    check_same_size("board ground weight", ground, "reference view", reference)?;
    let bad = |name, requirement, value: f64| {
        Err(BoardExposureError::InvalidParameter { name, requirement, value })
    };
    if !(opts.interior > 0.0 && opts.interior <= 1.0) {
        return bad("board square interior", "in (0, 1]", opts.interior);
    }
    if board.cols < 2 || board.rows < 2 {
        return bad("board inner corners", "at least 2 per side", board.cols.min(board.rows) as f64);
    }
    if !(board.square.is_finite() && board.square > 0.0) {
        return bad("board square side", "finite and > 0", board.square);
    }
    if opts.min_squares == 0 {
        return bad("minimum board squares", "at least 1", 0.0);
    }
    let (na, nb) = (board.cols + 1, board.rows + 1);
    let mut sums = vec![SquareSum::default(); na * nb];
    let half = 0.5 * opts.interior;
    for y in 0..reference.height {
        for x in 0..reference.width {
            let Some(p) = ground_point(camera, DVec2::new(x as f64, y as f64)) else { continue };
            let (u, v) = (p.x / board.square, -p.y / board.square);
            let (a, b) = (u.floor(), v.floor());
            if a < -1.0 || b < -1.0 || a >= board.cols as f64 || b >= board.rows as f64 {
                continue;
            }
            if (u - a - 0.5).abs() > half || (v - b - 0.5).abs() > half {
                continue;
            }
            let s = &mut sums[(b as i64 + 1) as usize * na + (a as i64 + 1) as usize];
            let i = y * reference.width + x;
            let m = reference.data[i];
            s.pixels += 1;
            if m.max_element() >= opts.clip {
                s.clipped = true;
            }
            if ground.data[i] >= MIN_GROUND_WEIGHT {
                s.covered += 1;
                s.measured += luminance(m) as f64;
                s.predicted += luminance(predicted.data[i]) as f64;
            }
        }
    }
    let mut rejected = SquareRejections::default();
    let mut measures = Vec::new();
    for bi in 0..nb {
        for ai in 0..na {
            let (a, b) = (ai as i32 - 1, bi as i32 - 1);
            let s = sums[bi * na + ai];
            if !square_inside(camera, board, a, b) {
                rejected.outside += 1;
                continue;
            }
            if s.pixels < MIN_SQUARE_PIXELS {
                rejected.too_small += 1;
                continue;
            }
            if s.clipped {
                rejected.clipped += 1;
                continue;
            }
            if (s.covered as f64) < MIN_SQUARE_GROUND_FRACTION * s.pixels as f64 || s.predicted <= 0.0 {
                rejected.occluded += 1;
                continue;
            }
            let ratio = (s.measured / s.predicted) as f32;
            if !ratio.is_finite() {
                rejected.occluded += 1;
                continue;
            }
            measures.push(SquareMeasure {
                square: [a, b],
                white: (a + b).rem_euclid(2) == 1,
                pixels: s.covered,
                measured: (s.measured / s.covered as f64) as f32,
                predicted: (s.predicted / s.covered as f64) as f32,
                ratio,
            });
        }
    }
    let sorted = |white: bool| {
        let mut v: Vec<f32> = measures.iter().filter(|m| m.white == white).map(|m| m.ratio).collect();
        v.sort_by(f32::total_cmp);
        v
    };
    let (whites, darks) = (sorted(true), sorted(false));
    if whites.len() < opts.min_squares {
        return Err(BoardExposureError::BoardNotFound {
            reason: format!(
                "{} usable white squares, need {} (left out: {} outside the image, {} clipped, {} occluded, {} too small)",
                whites.len(),
                opts.min_squares,
                rejected.outside,
                rejected.clipped,
                rejected.occluded,
                rejected.too_small
            ),
        });
    }
    if darks.is_empty() {
        return Err(BoardExposureError::BoardNotFound {
            reason: "no dark square is usable, so the board's contrast cannot be checked".into(),
        });
    }
    let scale = median(&whites);
    let dark = median(&darks);
    let contrast = if dark > 0.0 { scale / dark } else { f32::INFINITY };
    if !(scale > 0.0) || contrast < MIN_BOARD_CONTRAST {
        return Err(BoardExposureError::BoardNotFound {
            reason: format!(
                "the white squares are only {contrast:.2}x brighter than the dark ones (need {MIN_BOARD_CONTRAST}):                  the view does not show the board where the camera's pose puts it"
            ),
        });
    }
    let mut dev: Vec<f32> = whites.iter().map(|r| (r - scale).abs()).collect();
    dev.sort_by(f32::total_cmp);
    let spread = 1.4826 * median(&dev) / scale;
    let q = whites.len() / 4;
    let kept = &whites[q..whites.len() - q];
    let trimmed_mean = kept.iter().sum::<f32>() / kept.len() as f32;
    let pixels = measures.iter().filter(|m| m.white).map(|m| m.pixels).sum();
    Ok(BoardExposure {
        scale,
        squares: whites.len(),
        pixels,
        spread,
        trimmed_mean,
        range: [whites[0], whites[whites.len() - 1]],
        contrast,
        measures,
        rejected,
    })
}

#[cfg(test)]
mod tests {

    #[test]
    fn implied_albedo_recovers_the_real_grounds() {
        // Rendered with albedo 0.5 under light L; the real ground is 0.3, 0.4, 0.6 and the plate
        // is at scale 2: the implied albedo is the real one at scale 2, doubled at scale 1.
        let (w, h) = (16, 16);
        let irradiance = Rgb::new(1.0, 0.9, 0.8);
        let local = Image::new(w, h, irradiance * 0.5);
        let real = Rgb::new(0.3, 0.4, 0.6);
        let plate = Image::new(w, h, irradiance * real * 2.0);
        let weight = Image::new(w, h, 1.0);
        let a =
            implied_albedo(&plate, &local, &weight, f32::INFINITY, 2.0, Rgb::splat(0.5)).unwrap().unwrap();
        assert!((a - real).abs().max_element() < 1e-6, "{a}");
        let b =
            implied_albedo(&plate, &local, &weight, f32::INFINITY, 1.0, Rgb::splat(0.5)).unwrap().unwrap();
        assert!((b - real * 2.0).abs().max_element() < 1e-6, "{b}");
        let none =
            implied_albedo(&plate, &local, &Image::new(w, h, 0.0), f32::INFINITY, 1.0, Rgb::splat(0.5));
        assert_eq!(none.unwrap(), None);
    }

    use super::*;

    #[test]
    fn recovers_a_known_scale_despite_an_unmodelled_object_and_clipping() {
        let (w, h) = (40, 30);
        let local = Image {
            width: w,
            height: h,
            data: (0..w * h).map(|i| Rgb::splat(0.1 + (i % 7) as f32 * 0.05)).collect(),
        };
        let mut plate = local.map(|c| *c * 2.5);
        // A real object the local scene does not model (a tenth of the pixels) and clipped sky.
        for i in 0..w * h / 10 {
            plate.data[i] = Rgb::splat(0.02);
        }
        for i in w * h - 40..w * h {
            plate.data[i] = Rgb::splat(5.0);
        }
        let weight = Image::new(w, h, 1.0f32);
        let e = estimate_exposure(&plate, &local, &weight, 5.0).unwrap();
        assert!((e.scale - 2.5).abs() < 1e-5, "{e:?}");
        assert_eq!(e.pixels, w * h - 40);
        let none = Image::new(w, h, 0.0f32);
        assert!(estimate_exposure(&plate, &local, &none, 1.0).is_err());
    }
    /// A camera looking down at the board's middle from 0.7 m, 40° up, with barrel
    /// distortion (the reference view's kind of lens).
    fn board_camera() -> (PinholeCamera, Chessboard) {
        let board = Chessboard { cols: 9, rows: 6, square: 0.03 };
        let target = DVec3::new(0.12, -0.075, 0.0);
        let (az, el) = ((-60f64).to_radians(), 40f64.to_radians());
        let eye = target + 0.7 * DVec3::new(el.cos() * az.cos(), el.cos() * az.sin(), el.sin());
        let mut cam = PinholeCamera::look_at(320, 240, 300.0, eye, target, DVec3::Z);
        cam.dist = inlay_core::Distortion([-0.1, 0.02, 0.0, 0.0, 0.0]);
        (cam, board)
    }

    /// Reflectance of the printed board (white 0.85, dark 0.04, a white margin) at a ground
    /// point, and the table's 0.3 elsewhere.
    fn albedo(board: &Chessboard, p: DVec3) -> f32 {
        let (u, v) = (p.x / board.square, -p.y / board.square);
        if u < -1.5 || v < -1.5 || u >= board.cols as f64 + 0.5 || v >= board.rows as f64 + 0.5 {
            return 0.3;
        }
        if u < -1.0 || v < -1.0 || u >= board.cols as f64 || v >= board.rows as f64 {
            return 0.85;
        }
        if (u.floor() as i64 + v.floor() as i64).rem_euclid(2) == 1 {
            0.85
        } else {
            0.04
        }
    }

    /// The reference view (`scale` · albedo · E/π, E varying over the table) and the
    /// prediction for a white ground (0.85 · E/π, with ±3 % pseudo-random noise).
    fn synthetic_views(cam: &PinholeCamera, board: &Chessboard, scale: f32) -> (Image<Rgb>, Image<Rgb>) {
        let (w, h) = (cam.width as usize, cam.height as usize);
        let mut reference = Image::new(w, h, Rgb::ZERO);
        let mut predicted = Image::new(w, h, Rgb::ZERO);
        for y in 0..h {
            for x in 0..w {
                let Some(p) = ground_point(cam, DVec2::new(x as f64, y as f64)) else { continue };
                let e = (2.0 + 3.0 * p.x + 1.5 * p.y) as f32;
                let l = Rgb::new(1.0, 0.9, 0.8) * (e / std::f32::consts::PI);
                *reference.get_mut(x, y) = l * (scale * albedo(board, p));
                let noise = ((x * 7919 + y * 104_729) % 61) as f32 / 60.0 - 0.5;
                *predicted.get_mut(x, y) = l * (0.85 * (1.0 + 0.06 * noise));
            }
        }
        (reference, predicted)
    }

    #[test]
    fn board_recovers_a_known_exposure_with_an_occluder_and_clipping() {
        let (cam, board) = board_camera();
        let (mut reference, predicted) = synthetic_views(&cam, &board, 0.37);
        let mut ground = Image::new(reference.width, reference.height, 1.0f32);
        // A proxy hides part of the board in the prediction (and something else in the view).
        for y in 100..140 {
            for x in 150..190 {
                *ground.get_mut(x, y) = 0.0;
                *reference.get_mut(x, y) = Rgb::splat(0.01);
            }
        }
        let opts = BoardExposureOptions::default();
        let e = estimate_board_exposure(&reference, &predicted, &ground, &cam, &board, &opts).unwrap();
        assert!((e.scale - 0.37).abs() < 0.37 * 0.01, "{e:?}");
        assert!(e.squares >= 20 && e.spread < 0.03, "{} squares, spread {}", e.squares, e.spread);
        assert!(e.rejected.occluded >= 1, "{:?}", e.rejected);
        assert!((e.contrast - 0.85 / 0.04).abs() < 2.0, "contrast {}", e.contrast);
        // Clipping at the white squares' level removes the squares brighter than it.
        let whites: Vec<f32> = e.measures.iter().filter(|m| m.white).map(|m| m.measured).collect();
        let clip = whites.iter().copied().fold(0.0f32, f32::max) * 0.97;
        let clipped = estimate_board_exposure(
            &reference,
            &predicted,
            &ground,
            &cam,
            &board,
            &BoardExposureOptions { clip, ..opts },
        )
        .unwrap();
        assert!(clipped.rejected.clipped >= 1 && clipped.squares < e.squares);
        assert!((clipped.scale - 0.37).abs() < 0.37 * 0.01, "{clipped:?}");
    }

    #[test]
    fn board_bad_input_is_a_typed_error() {
        let (cam, board) = board_camera();
        let (reference, predicted) = synthetic_views(&cam, &board, 0.5);
        let ground = Image::new(reference.width, reference.height, 1.0f32);
        let opts = BoardExposureOptions::default();
        // A reference of the wrong size.
        let small = Image::new(160, 120, Rgb::ONE);
        assert!(matches!(
            estimate_board_exposure(&small, &predicted, &ground, &cam, &board, &opts),
            Err(BoardExposureError::WrongSize { found_w: 160, found_h: 120, camera_w: 320, camera_h: 240 })
        ));
        // A prediction of the wrong size.
        assert!(matches!(
            estimate_board_exposure(&reference, &small, &ground, &cam, &board, &opts),
            Err(BoardExposureError::Image(CompositeError::SizeMismatch { .. }))
        ));
        // A view without the board (the plate): no contrast between the squares.
        let plate = predicted.map(|c| *c * 0.4);
        let err = estimate_board_exposure(&plate, &predicted, &ground, &cam, &board, &opts).unwrap_err();
        assert!(matches!(err, BoardExposureError::BoardNotFound { .. }), "{err}");
        assert!(err.to_string().contains("brighter than the dark"), "{err}");
        // A camera looking away from the board.
        let mut away = cam.clone();
        away.r = [[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]];
        away.t = [0.0, 0.0, -0.5];
        let err = estimate_board_exposure(&reference, &predicted, &ground, &away, &board, &opts).unwrap_err();
        assert!(matches!(err, BoardExposureError::BoardNotFound { .. }), "{err}");
        // Settings out of range.
        let bad = BoardExposureOptions { interior: 0.0, ..opts };
        assert!(matches!(
            estimate_board_exposure(&reference, &predicted, &ground, &cam, &board, &bad),
            Err(BoardExposureError::InvalidParameter { .. })
        ));
    }
}
