//! Exposure match between the plate and the renders (CONVENTIONS.md "Exposure": a scale is
//! estimated once and recorded, never silently renormalised).
//!
//! The estimate compares the plate with the local scene's render where the local scene is
//! modelled: with the ground's albedo known, `plate ≈ s · local` there, so
//! `s = median(Y(plate) / Y(local))` over those pixels (the median ignores unmodelled real
//! things on the ground and the render's noise outliers).

use inlay_core::color::luminance;
use inlay_core::{Image, Rgb};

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
    let mut ratios: Vec<f32> = plate
        .data
        .iter()
        .zip(&local.data)
        .zip(&weight.data)
        .filter(|((p, _), w)| **w >= MIN_WEIGHT && p.max_element() < plate_clip)
        .filter_map(|((p, l), _)| {
            let yl = luminance(*l);
            let r = luminance(*p) / yl;
            (yl > MIN_LOCAL_LUMINANCE && r.is_finite() && r > 0.0).then_some(r)
        })
        .collect();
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

#[cfg(test)]
mod tests {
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
}
