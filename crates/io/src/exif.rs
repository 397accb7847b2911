//! Exposure settings from a photo's EXIF block (JPEG, TIFF, PNG, HEIF, WebP containers).
//!
//! The one exposure scale inlay uses for brackets is the **relative exposure**
//! `H = t · (ISO / 100) / N²` ([`ExifExposure::relative_exposure`]): shutter time `t` in
//! seconds, f-number `N`, ISO speed. A radiance map merged with these values is in units of
//! "code value per second at f/1, ISO 100", so brackets that vary aperture or ISO as well as the
//! shutter merge on one scale.

use std::path::Path;

use ::exif::{In, Tag, Value};

use crate::error::IoError;

/// The exposure fields read from EXIF; `None` when the tag is absent or blank.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ExifExposure {
    /// Shutter time in seconds (`ExposureTime`, 0x829a).
    pub exposure_time_s: Option<f64>,
    /// Aperture f-number (`FNumber`, 0x829d).
    pub f_number: Option<f64>,
    /// ISO speed (`PhotographicSensitivity`, formerly ISOSpeedRatings, 0x8827).
    pub iso: Option<f64>,
}

/// ISO speed at which the relative exposure equals the shutter time (at f/1).
pub const REFERENCE_ISO: f64 = 100.0;

impl ExifExposure {
    /// Relative exposure `t · (ISO/100) / N²`; a missing f-number counts as f/1 and a missing
    /// ISO as ISO 100 (callers that mix files with and without these tags must check
    /// themselves). `None` without an exposure time.
    pub fn relative_exposure(&self) -> Option<f64> {
        let t = self.exposure_time_s?;
        let n = self.f_number.unwrap_or(1.0);
        let iso = self.iso.unwrap_or(REFERENCE_ISO);
        Some(t * (iso / REFERENCE_ISO) / (n * n))
    }
}

fn rational(value: &Value) -> Option<f64> {
    match value {
        Value::Rational(v) => v.first().filter(|r| r.denom != 0).map(|r| r.to_f64()),
        Value::SRational(v) => v.first().filter(|r| r.denom != 0).map(|r| r.to_f64()),
        Value::Float(v) => v.first().map(|&x| x as f64),
        Value::Double(v) => v.first().copied(),
        other => other.get_uint(0).map(f64::from),
    }
}

/// Reads exposure time, f-number and ISO from `path`'s EXIF block. A file without EXIF or with a
/// corrupt block is an error naming the file; absent tags are `None`. Non-positive or
/// non-finite values are treated as absent.
pub fn read_exposure(path: &Path) -> Result<ExifExposure, IoError> {
    let (file, _) = crate::input::open_input(path, inlay_core::FileKind::Image)?;
    let limit = inlay_core::limits::current().file_limit(inlay_core::FileKind::Image);
    let mut reader = std::io::BufReader::new(std::io::Read::take(file, limit));
    let exif = ::exif::Reader::new()
        .read_from_container(&mut reader)
        .map_err(|e| IoError::decode(path, format!("no readable EXIF: {e}")))?;
    let get = |tag: Tag| {
        exif.get_field(tag, In::PRIMARY)
            .and_then(|f| rational(&f.value))
            .filter(|v| v.is_finite() && *v > 0.0)
    };
    Ok(ExifExposure {
        exposure_time_s: get(Tag::ExposureTime),
        f_number: get(Tag::FNumber),
        iso: get(Tag::PhotographicSensitivity),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn relative_exposure_scale() {
        let e = ExifExposure { exposure_time_s: Some(0.025), f_number: Some(5.6), iso: Some(1600.0) };
        let h = e.relative_exposure().unwrap();
        assert!((h - 0.025 * 16.0 / 31.36).abs() < 1e-12);
        assert_eq!(ExifExposure::default().relative_exposure(), None);
    }

    #[test]
    fn file_without_exif_is_an_error_naming_it() {
        let d = std::env::temp_dir().join(format!("inlay-io-exif-{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        let p = d.join("plain.png");
        crate::write_rgb8(&p, &inlay_core::Image::new(2, 2, [10u8, 20, 30])).unwrap();
        let e = read_exposure(&p).unwrap_err().to_string();
        assert!(e.contains("plain.png") && e.contains("EXIF"), "{e}");
    }

    #[test]
    fn shared_jpeg_exif() {
        let Some(p) =
            inlay_testkit::shared::find_or_skip("data/scenes/pietka_livingroom_mirrorball/raw1.jpg")
        else {
            return;
        };
        let e = read_exposure(&p).unwrap();
        assert_eq!(e.exposure_time_s, Some(0.1));
        assert_eq!(e.f_number, Some(5.6));
        assert_eq!(e.iso, Some(1600.0));
    }
}
