//! Exposure settings and the lens's focal length from a photo's EXIF block (JPEG, TIFF, PNG,
//! HEIF, WebP containers).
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

/// `path`'s EXIF block (read through the bounded input), as a lookup of a primary-image tag's
/// first value: `None` when absent, non-positive or non-finite. A file without EXIF or with a
/// corrupt block is an error naming the file.
fn read_tags(path: &Path) -> Result<impl Fn(Tag) -> Option<f64>, IoError> {
    let (file, _) = crate::input::open_input(path, inlay_core::FileKind::Image)?;
    let limit = inlay_core::limits::current().file_limit(inlay_core::FileKind::Image);
    let mut reader = std::io::BufReader::new(std::io::Read::take(file, limit));
    let exif = ::exif::Reader::new()
        .read_from_container(&mut reader)
        .map_err(|e| IoError::decode(path, format!("no readable EXIF: {e}")))?;
    Ok(move |tag: Tag| {
        exif.get_field(tag, In::PRIMARY)
            .and_then(|f| rational(&f.value))
            .filter(|v| v.is_finite() && *v > 0.0)
    })
}

/// Reads exposure time, f-number and ISO from `path`'s EXIF block. A file without EXIF or with a
/// corrupt block is an error naming the file; absent tags are `None`. Non-positive or
/// non-finite values are treated as absent.
pub fn read_exposure(path: &Path) -> Result<ExifExposure, IoError> {
    let get = read_tags(path)?;
    Ok(ExifExposure {
        exposure_time_s: get(Tag::ExposureTime),
        f_number: get(Tag::FNumber),
        iso: get(Tag::PhotographicSensitivity),
    })
}

/// Diagonal of the 35 mm film frame (36 × 24 mm), millimetres.
pub const FILM_35MM_DIAGONAL_MM: f64 = 43.266_615_305_567_87;

/// The focal-length fields read from EXIF; `None` when the tag is absent, blank or not
/// positive.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ExifLens {
    /// Focal length in millimetres (`FocalLength`, 0x920a).
    pub focal_length_mm: Option<f64>,
    /// 35 mm equivalent focal length in millimetres (`FocalLengthIn35mmFilm`, 0xa405).
    pub focal_length_35mm: Option<f64>,
    /// Sensor pixels per resolution unit along the image width (`FocalPlaneXResolution`,
    /// 0xa20e).
    pub focal_plane_x_resolution: Option<f64>,
    /// Millimetres per resolution unit (`FocalPlaneResolutionUnit`, 0xa210: 2 inch, the
    /// default, 3 cm; 4 mm and 5 µm as some cameras write).
    pub focal_plane_unit_mm: f64,
    /// Image width the focal-plane resolution refers to (`PixelXDimension`, 0xa002).
    pub pixel_x_dimension: Option<f64>,
}

/// Where a focal length in pixels came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LensSource {
    /// `FocalLength` with the sensor width from `FocalPlaneXResolution`.
    FocalPlane,
    /// `FocalLengthIn35mmFilm`, diagonal crop factor.
    Equivalent35mm,
}

impl ExifLens {
    /// The sensor width in millimetres: the width the tags refer to (`PixelXDimension`, else
    /// `image_width_px`) over `FocalPlaneXResolution`, in the resolution unit.
    pub fn sensor_width_mm(&self, image_width_px: u32) -> Option<f64> {
        let res = self.focal_plane_x_resolution?;
        let width = self.pixel_x_dimension.unwrap_or(image_width_px as f64);
        Some(width / res * self.focal_plane_unit_mm).filter(|w| w.is_finite() && *w > 0.0)
    }

    /// The focal length in pixels of a `width`×`height` image: `FocalLength` over the sensor
    /// width times the image width when the focal-plane tags are present; otherwise the 35 mm
    /// equivalent with the standard diagonal crop factor (CIPA DC-008: the image diagonal
    /// corresponds to the 43.27 mm diagonal of the 36 × 24 mm frame), so
    /// `f_px = f35 · √(W² + H²) / 43.27`.
    pub fn focal_px(&self, width: u32, height: u32) -> Option<(f64, LensSource)> {
        if let (Some(f), Some(sensor)) = (self.focal_length_mm, self.sensor_width_mm(width)) {
            return Some((f / sensor * width as f64, LensSource::FocalPlane));
        }
        let f35 = self.focal_length_35mm?;
        let diagonal = (width as f64).hypot(height as f64);
        Some((f35 * diagonal / FILM_35MM_DIAGONAL_MM, LensSource::Equivalent35mm))
    }
}

/// Reads the focal length, its 35 mm equivalent and the focal-plane resolution from `path`'s
/// EXIF block. A file without EXIF or with a corrupt block is an error naming the file;
/// absent tags are `None`.
pub fn read_lens(path: &Path) -> Result<ExifLens, IoError> {
    let get = read_tags(path)?;
    let unit_mm = match get(Tag::FocalPlaneResolutionUnit).map(|u| u.round() as u32) {
        Some(3) => 10.0,
        Some(4) => 1.0,
        Some(5) => 1e-3,
        _ => 25.4,
    };
    Ok(ExifLens {
        focal_length_mm: get(Tag::FocalLength),
        focal_length_35mm: get(Tag::FocalLengthIn35mmFilm),
        focal_plane_x_resolution: get(Tag::FocalPlaneXResolution),
        focal_plane_unit_mm: unit_mm,
        pixel_x_dimension: get(Tag::PixelXDimension),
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

    #[test]
    fn lens_focal_in_pixels() {
        // A Sony APS-C: 19.8 mm, sensor 23.5 mm over 6000 px (FocalPlaneXResolution in cm).
        let lens = ExifLens {
            focal_length_mm: Some(19.8),
            focal_length_35mm: Some(30.0),
            focal_plane_x_resolution: Some(6000.0 / 2.35),
            focal_plane_unit_mm: 10.0,
            pixel_x_dimension: Some(6000.0),
        };
        assert!((lens.sensor_width_mm(1500).unwrap() - 23.5).abs() < 1e-9);
        let (f, src) = lens.focal_px(1500, 1000).unwrap();
        assert_eq!(src, LensSource::FocalPlane);
        assert!((f - 19.8 / 23.5 * 1500.0).abs() < 1e-9, "{f}");
        // Only the 35 mm equivalent: a 3:2 image's diagonal is the film's, so 36 mm ↔ W.
        let eq = ExifLens { focal_length_35mm: Some(30.0), focal_plane_unit_mm: 25.4, ..Default::default() };
        let (f, src) = eq.focal_px(1500, 1000).unwrap();
        assert_eq!(src, LensSource::Equivalent35mm);
        assert!((f - 30.0 / 36.0 * 1500.0).abs() < 1e-9, "{f}");
        assert_eq!(ExifLens::default().focal_px(1500, 1000), None);
    }

    #[test]
    fn shared_jpeg_lens() {
        let Some(p) =
            inlay_testkit::shared::find_or_skip("data/scenes/pietka_livingroom_mirrorball/raw1.jpg")
        else {
            return;
        };
        let lens = read_lens(&p).unwrap();
        println!("{lens:?}");
        assert!(lens.focal_length_mm.is_some_and(|f| f > 1.0 && f < 1000.0), "{lens:?}");
    }
}
