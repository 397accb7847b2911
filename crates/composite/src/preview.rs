//! Pictures of linear images for a person to look at: every EXR an inlay command writes gets
//! one beside it, and `inlay view` makes one of any EXR.
//!
//! Radiance is multiplied by an exposure and sRGB-encoded (clipped at 1). The exposure is given
//! (for the layers of an insertion, the plate's scale, so they look as the plate does) or
//! automatic: Reinhard et al. 2002 ("Photographic tone reproduction for digital images", eq. 1
//! and 2) map the log-average luminance of the scene to the middle grey 0.18 (their key value).
//! A coverage layer is grey (white = covered); a signed difference is
//! [`difference_preview`](crate::difference_preview).

use inlay_core::color::{linear_to_srgb8, luminance};
use inlay_core::{Image, Rgb};

use crate::error::CompositeError;

/// The luminance the automatic exposure gives the log-average of the image (Reinhard et al.
/// 2002's key value for a normal-key scene).
pub const AUTO_KEY: f32 = 0.18;

/// The exposure of a preview.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum PreviewExposure {
    /// Radiance multiplied by this before sRGB encoding.
    Scale(f32),
    /// [`auto_exposure`] of the image.
    Auto,
}

impl PreviewExposure {
    /// Parses a number > 0 or `auto`; `key` names the setting in the message.
    pub fn parse(text: &str, key: &'static str) -> Result<Self, CompositeError> {
        let t = text.trim();
        if t.eq_ignore_ascii_case("auto") {
            return Ok(Self::Auto);
        }
        match t.parse::<f32>() {
            Ok(v) if v.is_finite() && v > 0.0 => Ok(Self::Scale(v)),
            _ => Err(CompositeError::InvalidParameter {
                name: key,
                requirement: "a finite number > 0 or `auto`",
                value: t.parse::<f64>().unwrap_or(f64::NAN),
            }),
        }
    }

    /// The multiplier for `img`.
    pub fn scale_for(self, img: &Image<Rgb>) -> f32 {
        match self {
            Self::Scale(s) => s,
            Self::Auto => auto_exposure(img),
        }
    }
}

/// Reinhard et al. 2002, eq. 1–2: `AUTO_KEY / exp(mean ln L)` over the pixels with a finite
/// luminance > 0 (black pixels — a probe's blind spot, an empty background — do not darken
/// the rest); 1 when there are none.
pub fn auto_exposure(img: &Image<Rgb>) -> f32 {
    let (mut sum, mut n) = (0.0f64, 0usize);
    for c in &img.data {
        let y = luminance(*c);
        if y.is_finite() && y > 0.0 {
            sum += (y as f64).ln();
            n += 1;
        }
    }
    if n == 0 {
        return 1.0;
    }
    let scale = AUTO_KEY as f64 / (sum / n as f64).exp();
    if scale.is_finite() && scale > 0.0 {
        scale as f32
    } else {
        1.0
    }
}

/// `scale · radiance`, sRGB-encoded and clipped (non-finite values are black).
pub fn tone_map(img: &Image<Rgb>, scale: f32) -> Image<[u8; 3]> {
    img.map(|c| (*c * scale).to_array().map(|v| if v.is_finite() { linear_to_srgb8(v) } else { 0 }))
}

/// A coverage or mask layer as grey, sRGB-encoded (white = 1).
pub fn coverage_preview(img: &Image<f32>) -> Image<[u8; 3]> {
    img.map(|m| [if m.is_finite() { linear_to_srgb8(*m) } else { 0 }; 3])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn auto_exposure_maps_the_log_average_to_middle_grey() {
        // Half the pixels at 2, half at 8, a few black: log-average 4 → scale 0.18 / 4.
        let mut data = vec![Rgb::splat(2.0); 50];
        data.extend(vec![Rgb::splat(8.0); 50]);
        data.extend(vec![Rgb::ZERO; 10]);
        let img = Image::from_vec(11, 10, data).unwrap();
        let s = auto_exposure(&img);
        assert!((s - 0.18 / 4.0).abs() < 1e-6, "{s}");
        // A uniform image lands on the key value exactly.
        let flat = Image::new(4, 4, Rgb::splat(1234.0));
        let t = tone_map(&flat, PreviewExposure::Auto.scale_for(&flat));
        assert_eq!(t.data[0], [linear_to_srgb8(AUTO_KEY); 3]);
        assert_eq!(auto_exposure(&Image::new(2, 2, Rgb::ZERO)), 1.0);
    }

    #[test]
    fn parse_and_tone_map() {
        assert_eq!(PreviewExposure::parse("auto", "--exposure").unwrap(), PreviewExposure::Auto);
        assert_eq!(PreviewExposure::parse(" 0.5 ", "--exposure").unwrap(), PreviewExposure::Scale(0.5));
        for bad in ["0", "-1", "nan", "inf", "x"] {
            let e = PreviewExposure::parse(bad, "--exposure").unwrap_err().to_string();
            assert!(e.contains("--exposure") && e.contains("auto"), "{e}");
        }
        let img =
            Image::from_vec(3, 1, vec![Rgb::splat(0.5), Rgb::splat(f32::NAN), Rgb::splat(4.0)]).unwrap();
        let t = tone_map(&img, 2.0);
        assert_eq!(t.data, vec![[255; 3], [0; 3], [255; 3]]);
        assert_eq!(tone_map(&img, 0.5).data[0], [linear_to_srgb8(0.25); 3]);
        let m = coverage_preview(&Image::from_vec(2, 1, vec![0.0, 1.0]).unwrap());
        assert_eq!(m.data, vec![[0; 3], [255; 3]]);
    }
}
