//! Colour: linear Rec. 709 RGB, sRGB transfer functions, luminance.

/// A linear Rec. 709 RGB triple (scene-referred radiance or reflectance).
pub type Rgb = glam::Vec3;

/// Rec. 709 luminance weights (Y of linear RGB).
pub const LUMINANCE_WEIGHTS: [f32; 3] = [0.2126, 0.7152, 0.0722];

/// Luminance Y of a linear Rec. 709 colour.
#[inline]
pub fn luminance(c: Rgb) -> f32 {
    LUMINANCE_WEIGHTS[0] * c.x + LUMINANCE_WEIGHTS[1] * c.y + LUMINANCE_WEIGHTS[2] * c.z
}

/// sRGB electro-optical transfer: encoded value in [0, 1] to linear (IEC 61966-2-1).
#[inline]
pub fn srgb_to_linear(v: f32) -> f32 {
    if v <= 0.04045 {
        v / 12.92
    } else {
        ((v + 0.055) / 1.055).powf(2.4)
    }
}

/// Inverse sRGB transfer: linear value to encoded value in [0, 1] (clipped).
#[inline]
pub fn linear_to_srgb(v: f32) -> f32 {
    let v = if v.is_nan() { 0.0 } else { v.clamp(0.0, 1.0) };
    if v <= 0.003_130_8 {
        12.92 * v
    } else {
        1.055 * v.powf(1.0 / 2.4) - 0.055
    }
}

/// Encodes a linear value as an 8-bit sRGB code value (rounded, clipped).
#[inline]
pub fn linear_to_srgb8(v: f32) -> u8 {
    (linear_to_srgb(v) * 255.0 + 0.5) as u8
}

/// Lookup table from 8-bit sRGB code values to linear values.
pub fn srgb8_to_linear_table() -> [f32; 256] {
    let mut t = [0.0; 256];
    for (i, v) in t.iter_mut().enumerate() {
        *v = srgb_to_linear(i as f32 / 255.0);
    }
    t
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn srgb_round_trip() {
        for i in 0..=255u32 {
            let lin = srgb_to_linear(i as f32 / 255.0);
            assert_eq!(linear_to_srgb8(lin), i as u8);
        }
    }

    #[test]
    fn luminance_of_white_is_one() {
        assert!((luminance(Rgb::ONE) - 1.0).abs() < 1e-6);
    }
}
