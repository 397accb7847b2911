//! Filtered resampling of environment images between mappings.
//!
//! Each destination pixel averages `n × n` stratified sub-pixel directions (a box filter over
//! the destination pixel), each looked up bilinearly in the source (lat-long wraps in azimuth;
//! cube faces and discs clamp at their edges).

use glam::Vec3;
use inlay_core::{Image, Rgb};
use rayon::prelude::*;

use crate::error::ProbeError;
use crate::mapping::Mapping;

/// Default sub-pixel samples per axis for [`convert`].
pub const DEFAULT_SUPERSAMPLE: usize = 3;
/// Most sub-pixel samples per axis [`convert`] accepts.
pub const MAX_SUPERSAMPLE: usize = 16;

/// Checks a resampling target: the output size for `to`, and the supersampling factor.
pub(crate) fn check_target(to: Mapping, w: usize, h: usize, supersample: usize) -> Result<(), ProbeError> {
    to.check_size(w, h)?;
    if supersample == 0 || supersample > MAX_SUPERSAMPLE {
        return Err(ProbeError::Invalid(format!(
            "supersample {supersample} must be in 1..={MAX_SUPERSAMPLE}"
        )));
    }
    Ok(())
}

/// Bilinear lookup at continuous pixel coordinates (centres at +0.5), x wrapped or clamped to
/// `[x_lo, x_hi)`.
fn bilinear(img: &Image<Rgb>, x: f32, y: f32, x_lo: usize, x_hi: usize, wrap: bool) -> Rgb {
    let span = (x_hi - x_lo) as i64;
    let fx = x - 0.5;
    let fy = (y - 0.5).clamp(0.0, (img.height - 1) as f32);
    let x0 = fx.floor();
    let tx = fx - x0;
    let y0 = fy.floor() as usize;
    let y1 = (y0 + 1).min(img.height - 1);
    let ty = fy - y0 as f32;
    let col = |i: i64| -> usize {
        if wrap {
            (x_lo as i64 + (i - x_lo as i64).rem_euclid(span)) as usize
        } else {
            i.clamp(x_lo as i64, x_hi as i64 - 1) as usize
        }
    };
    let (c0, c1) = (col(x0 as i64), col(x0 as i64 + 1));
    let a = *img.get(c0, y0) * (1.0 - tx) + *img.get(c1, y0) * tx;
    let b = *img.get(c0, y1) * (1.0 - tx) + *img.get(c1, y1) * tx;
    a * (1.0 - ty) + b * ty
}

/// The radiance an environment image shows in direction `d` (bilinear); `None` where the
/// mapping has no pixel (the mirror ball's blind spot).
pub fn sample(img: &Image<Rgb>, mapping: Mapping, d: Vec3) -> Option<Rgb> {
    let p = mapping.pixel(d, img.width, img.height)?;
    Some(match mapping {
        Mapping::LatLong => bilinear(img, p.x, p.y, 0, img.width, true),
        Mapping::Cube => {
            let n = img.height;
            let face = ((p.x / n as f32).floor() as usize).min(5);
            bilinear(img, p.x, p.y, face * n, (face + 1) * n, false)
        }
        Mapping::Angular | Mapping::MirrorBall => bilinear(img, p.x, p.y, 0, img.width, false),
    })
}

/// A `w × h` image in mapping `to` whose pixels are the mean of `n × n` stratified samples of
/// `value` at their directions; samples outside the mapping's domain (or where `value` gives
/// `None`) are left out, so pixels on the rim of a disc keep the mean of their inside samples.
pub fn supersampled(
    to: Mapping,
    w: usize,
    h: usize,
    n: usize,
    value: impl Fn(glam::Vec3) -> Option<Rgb> + Sync,
) -> Image<Rgb> {
    let mut out = vec![Rgb::ZERO; w * h];
    out.par_chunks_mut(w).enumerate().for_each(|(row, line)| {
        for (col, px) in line.iter_mut().enumerate() {
            let mut sum = Rgb::ZERO;
            let mut count = 0u32;
            for sy in 0..n {
                for sx in 0..n {
                    let x = col as f32 + (sx as f32 + 0.5) / n as f32;
                    let y = row as f32 + (sy as f32 + 0.5) / n as f32;
                    if let Some(v) = to.direction(x, y, w, h).and_then(&value) {
                        sum += v;
                        count += 1;
                    }
                }
            }
            if count > 0 {
                *px = sum / count as f32;
            }
        }
    });
    Image { width: w, height: h, data: out }
}

/// Resamples `src` (in mapping `from`) into a `w × h` image in mapping `to`, averaging
/// `supersample²` sub-pixel directions per pixel. Pixels outside the destination's disc are 0.
pub fn convert(
    src: &Image<Rgb>,
    from: Mapping,
    to: Mapping,
    w: usize,
    h: usize,
    supersample: usize,
) -> Result<Image<Rgb>, ProbeError> {
    from.check_size(src.width, src.height)?;
    check_target(to, w, h, supersample)?;
    Ok(supersampled(to, w, h, supersample, |d| sample(src, from, d)))
}
